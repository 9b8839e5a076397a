"""Train the shape understanding module (:mod:`zptlib.shape`) on humans + stylized characters.

Usage::

    python -m zptlib.train_shape --preset full --out checkpoints/shape.pt
    python -m zptlib.train_shape --preset full --no-inverse --out checkpoints/shape_wo_inv.pt

Data: the training humans (occupancy and part labels) and ``stylized-train`` (occupancy only,
like the paper's unrigged RigNet characters), both in the :mod:`data_gen.charset` layout.
Every step draws ``shapes_per_step`` characters (a fixed share of humans, so the part head, which
only humans supervise, sees labels in every step) and for each of them ``occ_points`` occupancy
queries plus ``surface_points`` surface samples:

- ``L_O`` on the occupancy queries of every character;
- ``L_P`` on the queries and surface samples of the humans (labels from their rigs);
- ``L_Q`` on all points of every character (if ``use_inverse``);
- the DeepSDF code prior on the codes of the batch.

``L = L_O + w_part L_P + w_inverse L_Q + w_code L_s``.

The checkpoint (``torch.save`` dict) holds ``config`` (model + training), ``state_dict``
(decoder and code table), ``names``, ``data_manifest_hash`` (one per set), ``command``,
``final_losses``, ``history`` (loss curve) and ``train_seconds``; it is rewritten every
``checkpoint_every`` steps so an interrupted run leaves a usable file.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from zptlib import REPO_ROOT
from zptlib.shape import (
    ShapeAutoDecoder,
    ShapeConfig,
    code_regularization,
    inverse_loss,
    normalize_points,
    occupancy_loss,
    part_loss,
)


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (two presets: :data:`TRAIN_PRESETS`).

    Attributes
    ----------
    preset : data preset of the sets read.
    steps : optimisation steps.
    shapes_per_step : characters per step; ``human_shapes_per_step`` of them humans.
    occ_points, surface_points : points per character and step.
    pool_size : occupancy queries kept per character (a random subset of the stored ones, to
        bound memory: 640 characters x 100,000 points would take 1.5 GB).
    lr, grid_lr, code_lr : Adam learning rates of the MLPs, of the feature grids and of the codes
        (cosine decay to 5 %).
        Higher than the paper's 1e-4: a few thousand steps instead of its many epochs.
    w_part, w_inverse, w_code : loss weights.
    max_minutes : wall-time guard: stop early (and save) past it.
    checkpoint_every : steps between checkpoint writes.
    log_every : steps averaged into one point of the loss history.
    seed : seeds the code table, the initial weights, the pools and the batches.
    model : decoder sizes.
    """

    preset: str = "full"
    steps: int = 2500
    shapes_per_step: int = 32
    human_shapes_per_step: int = 8
    occ_points: int = 768
    surface_points: int = 256
    pool_size: int = 50000
    lr: float = 3e-3
    grid_lr: float = 1e-2
    code_lr: float = 1e-2
    w_part: float = 0.5
    w_inverse: float = 1.0
    w_code: float = 1e-3
    max_minutes: float = 55.0
    checkpoint_every: int = 250
    log_every: int = 25
    seed: int = 0
    model: ShapeConfig = field(default_factory=ShapeConfig)


TRAIN_PRESETS: dict[str, TrainConfig] = {
    "fast": TrainConfig(preset="fast", steps=300, shapes_per_step=8, human_shapes_per_step=4, pool_size=20000,
                        max_minutes=10.0, checkpoint_every=100, log_every=10),
    "full": TrainConfig(),
}  # fmt: skip


@dataclass
class TrainingData:
    """Per-character point pools as tensors (normalised unit-height frame).

    Attributes
    ----------
    names : C character names; humans first.
    is_human : (C,) bool.
    occ_x : (C, M, 3) float32 occupancy queries; occ_in (C, M) bool; occ_part (C, M) int8.
    surf_x : (C, S, 3) float32 surface samples; surf_part (C, S) int8 (meaningful for humans).
    heights : (C,) float64 rest heights (metres).
    manifest_hashes : set name -> manifest hash.
    """

    names: list[str]
    is_human: torch.Tensor
    occ_x: torch.Tensor
    occ_in: torch.Tensor
    occ_part: torch.Tensor
    surf_x: torch.Tensor
    surf_part: torch.Tensor
    heights: np.ndarray
    manifest_hashes: dict[str, str]


def load_training_data(preset: str, pool_size: int, seed: int, sets: tuple[str, ...] = ("humans", "stylized-train")) -> TrainingData:
    """Load ``sets`` (the first is the labelled humans) into point pools."""
    from data_gen.build import manifest_hash
    from data_gen.charset import load_character_set
    from zptlib.sampling import SurfaceSamples

    rng = np.random.default_rng(seed)
    names, human, ox, oi, op, sx, sp, hs = [], [], [], [], [], [], [], []
    hashes = {}
    for k, set_name in enumerate(sets):
        chars, smp, manifest = load_character_set(set_name, preset)
        if smp is None:
            raise ValueError(f"set {set_name!r} ({preset}) has no samples.npz")
        hashes[set_name] = manifest_hash(manifest)
        for i, c in enumerate(chars):
            h = c.height
            m = smp["occ_points"].shape[1]
            keep = rng.choice(m, size=min(pool_size, m), replace=False)
            ox.append(normalize_points(smp["occ_points"][i][keep].astype(np.float32), h))
            oi.append(smp["occ_inside"][i][keep])
            op.append(smp["occ_part"][i][keep].astype(np.int8))  # int8: 17 parts, a quarter of the memory
            surf = SurfaceSamples(smp["surface_face"][i].astype(np.int64), smp["surface_bary"][i])
            sx.append(normalize_points(surf.points(c.vertices, c.faces).astype(np.float32), h))
            sp.append(smp["surface_part"][i].astype(np.int8))
            names.append(c.name)
            human.append(k == 0)
            hs.append(h)
    # Sets of different presets store different counts: keep the common number of points.
    m_occ, m_surf = min(len(a) for a in ox), min(len(a) for a in sx)
    st = lambda arrs, m: torch.from_numpy(np.stack([a[:m] for a in arrs]))  # noqa: E731
    return TrainingData(names, torch.tensor(human), st(ox, m_occ), st(oi, m_occ), st(op, m_occ),
                        st(sx, m_surf), st(sp, m_surf), np.array(hs), hashes)  # fmt: skip


def _batch(data: TrainingData, cfg: TrainConfig, gen: torch.Generator):
    humans = torch.nonzero(data.is_human)[:, 0]
    others = torch.nonzero(~data.is_human)[:, 0]
    n_h = cfg.human_shapes_per_step if len(others) else cfg.shapes_per_step
    n_h = min(n_h, cfg.shapes_per_step)
    pick_h = humans[torch.randint(len(humans), (n_h,), generator=gen)]
    pick_o = others[torch.randint(len(others), (cfg.shapes_per_step - n_h,), generator=gen)] if len(others) else others[:0]
    idx = torch.cat([pick_h, pick_o])
    B = len(idx)
    oq = torch.randint(data.occ_x.shape[1], (B, cfg.occ_points), generator=gen)
    sq = torch.randint(data.surf_x.shape[1], (B, cfg.surface_points), generator=gen)
    rows = idx[:, None]
    x = torch.cat([data.occ_x[rows, oq], data.surf_x[rows, sq]], dim=1)
    inside = data.occ_in[rows, oq]
    parts = torch.cat([data.occ_part[rows, oq], data.surf_part[rows, sq]], dim=1).long()
    return idx, n_h, x, inside, parts


def training_losses(model: ShapeAutoDecoder, idx, n_h: int, x, inside, parts, cfg: TrainConfig) -> dict[str, torch.Tensor]:
    """All loss terms of one batch (see the module docstring); ``"total"`` is the weighted sum."""
    codes = model.codes(idx)
    out = model.decoder(x, codes, parts=False, inverse=True)
    n_occ = inside.shape[1]
    losses = {"occ": occupancy_loss(out.occupancy_logits[:, :n_occ], inside)}
    # P only on the humans' rows: stylized characters carry no part labels.
    losses["part"] = part_loss(model.decoder.part_head(out.embedding[:n_h]), parts[:n_h])
    losses["code"] = code_regularization(codes, model.config.code_sigma)
    total = losses["occ"] + cfg.w_part * losses["part"] + cfg.w_code * losses["code"]
    if out.inverse is not None:
        losses["inverse"] = inverse_loss(out.inverse, x)
        total = total + cfg.w_inverse * losses["inverse"]
    with torch.no_grad():
        pred = out.occupancy_logits[:, :n_occ] > 0
        losses["occ_acc"] = (pred == inside).float().mean()
    losses["total"] = total
    return losses


def _checkpoint(model, cfg, data, history, command, t_train, step, done) -> dict:
    final = {k: v[-1] for k, v in history.items() if v and k != "step"}
    return {
        "config": {"train": {k: v for k, v in asdict(cfg).items() if k != "model"}, "model": asdict(cfg.model)},
        "state_dict": model.state_dict(),
        "names": data.names,
        "is_human": data.is_human.tolist(),
        "heights": data.heights.tolist(),
        "data_manifest_hash": data.manifest_hashes,
        "command": command,
        "final_losses": final,
        "history": history,
        "train_seconds": round(t_train, 1),
        "steps_done": step,
        "finished": done,
        "torch_version": torch.__version__,
    }


def train(cfg: TrainConfig, out: Path, *, device: str | torch.device = "cpu", command: str = "",
          data: TrainingData | None = None, progress: bool = True) -> dict:  # fmt: skip
    """Train and save to ``out``; returns the checkpoint dict."""
    from tqdm.auto import tqdm

    if cfg.human_shapes_per_step > cfg.shapes_per_step or cfg.steps < 1:
        raise ValueError("need steps >= 1 and human_shapes_per_step <= shapes_per_step")
    torch.manual_seed(cfg.seed)
    if data is None:
        data = load_training_data(cfg.preset, cfg.pool_size, cfg.seed)
    dev = torch.device(device)
    gen = torch.Generator().manual_seed(cfg.seed)
    model = ShapeAutoDecoder(len(data.names), cfg.model, names=data.names, generator=gen).to(dev)
    grid_ids = {id(p) for p in model.decoder.encoding.grids.parameters()}
    mlp = [p for p in model.decoder.parameters() if id(p) not in grid_ids]
    opt = torch.optim.Adam([{"params": mlp, "lr": cfg.lr},
                            {"params": list(model.decoder.encoding.grids.parameters()), "lr": cfg.grid_lr},
                            {"params": model.codes.parameters(), "lr": cfg.code_lr}])  # fmt: skip
    base = [cfg.lr, cfg.grid_lr, cfg.code_lr]
    history: dict[str, list[float]] = {"step": []}
    acc: dict[str, list[float]] = {}
    t0 = time.time()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    bar = tqdm(range(cfg.steps), desc="shape", disable=not progress, mininterval=5.0)
    step = 0
    for step in bar:
        # The cosine follows whichever is further along, steps or wall time, so a run stopped by
        # the wall-time guard on a busy machine still ends with a decayed learning rate.
        frac = min(1.0, max(step / max(cfg.steps - 1, 1), (time.time() - t0) / 60 / cfg.max_minutes))
        for g, lr0 in zip(opt.param_groups, base):
            g["lr"] = lr0 * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * frac)))
        idx, n_h, x, inside, parts = _batch(data, cfg, gen)
        losses = training_losses(model, idx.to(dev), n_h, x.to(dev), inside.to(dev), parts.to(dev), cfg)
        opt.zero_grad(set_to_none=True)
        losses["total"].backward()
        opt.step()
        for k, v in losses.items():
            acc.setdefault(k, []).append(float(v.detach()))
        if (step + 1) % cfg.log_every == 0:
            history["step"].append(step + 1)
            for k, v in acc.items():
                history.setdefault(k, []).append(float(np.mean(v)))
            acc = {}
            bar.set_postfix(occ=f"{history['occ'][-1]:.4f}", part=f"{history['part'][-1]:.3f}", refresh=False)
        timeout = (time.time() - t0) / 60 > cfg.max_minutes
        if (step + 1) % cfg.checkpoint_every == 0 or timeout:
            torch.save(_checkpoint(model, cfg, data, history, command, time.time() - t0, step + 1, False), out)
        if timeout:
            print(f"[shape] wall-time guard: stopping after {step + 1} steps", file=sys.stderr)
            break
    if acc:  # the last, partial averaging window
        history["step"].append(step + 1)
        for k, v in acc.items():
            history.setdefault(k, []).append(float(np.mean(v)))
    ckpt = _checkpoint(model, cfg, data, history, command, time.time() - t0, step + 1, True)
    torch.save(ckpt, out)
    return ckpt


@dataclass
class EvaluationRow:
    """One line of the part-accuracy table (means over a test set's characters).

    Attributes
    ----------
    set : test set name.
    method : ``"nearest-point"``, ``"w/o inv"`` or ``"full"``.
    part_accuracy : mean vertex part accuracy (fraction).
    iou : mean volumetric IoU of the fitted reconstruction (NaN for the baseline).
    fit_seconds : mean fit time (NaN for the baseline).
    characters : characters evaluated.
    per_character : per-character accuracy, in set order.
    evaluations : the per-character :class:`~zptlib.shape.CharacterEvaluation` (empty for the
        baseline).
    """

    set: str
    method: str
    part_accuracy: float
    iou: float
    fit_seconds: float
    characters: int
    per_character: list[float] = field(repr=False)
    evaluations: list = field(default_factory=list, repr=False)


def evaluate_sets(checkpoints: dict[str, str | Path], sets: tuple[str, ...] = ("stylized-test", "clothed-test"),
                  preset: str | None = None, *, seed: int = 0, iou_points: int = 100_000,
                  progress: bool = True) -> list[EvaluationRow]:  # fmt: skip
    """Part accuracy (and IoU) of the nearest-point baseline and of each checkpoint on test sets.

    Parameters
    ----------
    checkpoints : method name -> checkpoint path, e.g. ``{"w/o inv": ..., "full": ...}``.
    sets : test sets (their ground truth: each character's own rig, ``Character.part_labels()``).
    preset : data preset of the test sets.
    seed : seeds every fit and IoU sample: same seed, same table.
    """
    from data_gen.charset import load_character_set
    from zptlib.baselines import nearest_point_parts
    from zptlib.metrics import part_accuracy
    from zptlib.shape import evaluate_characters, load_shape_model

    models = {k: load_shape_model(p)[0] for k, p in checkpoints.items()}
    rows = []
    for set_name in sets:
        chars, _, _ = load_character_set(set_name, preset, samples=False)
        base = [part_accuracy(nearest_point_parts(c).labels, c.part_labels()).accuracy for c in chars]
        rows.append(EvaluationRow(set_name, "nearest-point", float(np.mean(base)), float("nan"), float("nan"), len(chars), base))
        for method, model in models.items():
            ev = evaluate_characters(model, chars, seed=seed, iou_points=iou_points, progress=progress)
            accs = [e.part_accuracy for e in ev]
            rows.append(EvaluationRow(set_name, method, float(np.mean(accs)), float(np.mean([e.iou for e in ev])),
                                      float(np.mean([e.fit_seconds for e in ev])), len(chars), accs, ev))  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zptlib.train_shape", description=__doc__.split("\n")[0])
    p.add_argument("--preset", choices=tuple(TRAIN_PRESETS), default="fast")
    p.add_argument("--out", default=None, help="checkpoint path (default checkpoints/shape[_wo_inv][_fast].pt)")
    p.add_argument("--no-inverse", action="store_true", help='the "w/o inv" ablation: no Q, no L_Q')
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--max-minutes", type=float, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--threads", type=int, default=1, help="torch threads (the machine is shared)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--evaluate", action="store_true",
                   help="evaluate checkpoints/shape.pt and shape_wo_inv.pt on the test sets of --preset instead")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    if a.evaluate:
        ck = {"w/o inv": REPO_ROOT / "checkpoints" / "shape_wo_inv.pt", "full": REPO_ROOT / "checkpoints" / "shape.pt"}
        rows = evaluate_sets(ck, preset=a.preset, seed=a.seed or 0)
        print(f"{'set':15s} {'method':14s} {'parts %':>8s} {'IoU':>6s} {'fit s':>6s}")
        for r in rows:
            print(f"{r.set:15s} {r.method:14s} {100 * r.part_accuracy:8.1f} {r.iou:6.3f} {r.fit_seconds:6.2f}")
        return 0
    cfg = TRAIN_PRESETS[a.preset]
    if a.no_inverse:
        cfg = replace(cfg, model=replace(cfg.model, use_inverse=False))
    if a.steps is not None:
        cfg = replace(cfg, steps=a.steps)
    if a.max_minutes is not None:
        cfg = replace(cfg, max_minutes=a.max_minutes)
    if a.seed is not None:
        cfg = replace(cfg, seed=a.seed)
    name = "shape" + ("_wo_inv" if a.no_inverse else "") + ("_fast" if a.preset == "fast" else "")
    out = Path(a.out) if a.out else REPO_ROOT / "checkpoints" / f"{name}.pt"
    command = "python -m zptlib.train_shape " + " ".join(sys.argv[1:] if argv is None else argv)
    ckpt = train(cfg, out, device=a.device, command=command)
    print(f"[shape] saved {out} after {ckpt['steps_done']} steps in {ckpt['train_seconds']} s; "
          f"final losses {ckpt['final_losses']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
