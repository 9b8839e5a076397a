"""Train the shape understanding module (:mod:`zptlib.models.shape`) on humans + stylized characters.

Usage::

    python -m zptlib.train.train_shape --preset full --out checkpoints/shape.pt
    torchrun --nproc_per_node 2 -m zptlib.train.train_shape --preset full --out /tmp/shape.pt   # 2 processes
    python -m zptlib.train.train_shape --preset full --no-inverse --out checkpoints/shape_wo_inv.pt
    python -m zptlib.train.train_shape --preset full --part-supervision humans --out checkpoints/shape_humans_parts.pt
    python -m zptlib.train.train_shape --evaluate --preset full [--sets stylized-val] [--checkpoints NAME=PATH ...]
    python -m zptlib.train.train_shape --preset full --skeleton quadruped --out checkpoints/shape_quadruped_stylized.pt

Quadrupeds (issue (H)): ``--train-sets quadrupeds`` trains the same module on the training animals
(``--skeleton quadruped``, read from the set's characters when not given): ``P`` learns the 17 parts
of :data:`zptlib.core.skeleton.QUADRUPED` from the animals' rigs (every animal is labelled, the set
being the first, "human" group of the sampler), and the grid box is :data:`QUADRUPED_GRID_BOUNDS`
(points stay normalised by the rest height, so a 1 m long animal is 1.1 to 2.3 heights long).

Data: the training humans (occupancy and part labels) and ``stylized-train`` (occupancy, and part
labels from their own rigs with ``part_supervision="all"``; occupancy only with ``"humans"``, like the
paper's unrigged RigNet characters), both read with :mod:`zptlib.io.datasets`.
Every step draws ``shapes_per_step`` characters (a fixed share of humans, so the part head sees
human labels in every step) and for each of them ``occ_points`` occupancy
queries plus ``surface_points`` surface samples:

- ``L_O`` on the occupancy queries of every character, plus ``far_points`` uniform queries over
  the whole normalised grid box (outside the character's bounding box they are outside for
  free; inside it they are labelled by winding numbers when the pools are loaded);
- ``L_P`` on the queries and surface samples of the humans (labels from their rigs), or of every
  character with ``part_supervision="all"`` (the stylized rigs label their points too);
- ``L_Q`` on all points of every character (if ``use_inverse``);
- the DeepSDF code prior on the codes of the batch (and the DeepLS prior on their local grids).

``L = L_O + w_part L_P + w_inverse L_Q + w_code L_s + w_local L_z``.

Augmentation of the labelled humans (``human_warps``): each human also enters training as
``human_warps`` copies bent by a random invertible "height-band" warp of the normalised frame
(:func:`height_band_warp`: bands of the height stretched or shrunk, the cross-section scaled
band by band), with its own code; points, occupancy and part labels move with the warp, so no
label is recomputed. The paper supervises ``P`` on unaugmented SMPL humans; this kit's 40 Anny humans vary less in
proportions than its stylized test set, and the warps teach ``P`` that a part's place in the
height varies.

The checkpoint (:mod:`zptlib.io.checkpoint`, kind ``"shape"``) holds ``config`` (model + training),
``state_dict`` (decoder and code table), ``names``, ``data_manifest_hash`` (one per set),
``command``, ``final_losses``, ``history`` (loss curve) and ``train_seconds``; it is rewritten
atomically every ``checkpoint_every`` steps so an interrupted run leaves a usable file.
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
from torch import nn

from tqdm.auto import tqdm

from zptlib import REPO_ROOT
from zptlib.io import checkpoint as ckpt_io
from zptlib.pipeline.cli import name_value
from zptlib.train import distributed
from zptlib.io.datasets import load_character_set, manifest_hash
from zptlib.evaluation.evaluate import evaluate_sets
from zptlib.core.presets import PRESETS, preset_name, train_overrides
from zptlib.core.sampling import SurfaceSamples, occupancy
from zptlib.core.skeleton import CREATURE, HUMAN, QUADRUPED
from zptlib.core.skeleton import get as get_skeleton
from zptlib.models.shape import (
    ShapeAutoDecoder,
    COMMITTED_CHECKPOINTS,
    ShapeConfig,
    code_regularization,
    denormalize_points,
    inverse_loss,
    local_regularization,
    normalize_points,
    occupancy_loss,
    part_loss,
)


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (the presets: :func:`train_config`).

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
    train_sets : the sets read, the labelled humans first (e.g. ``("humans", "stylized-train")``).
    part_supervision : which characters supervise ``P``: ``"all"`` (the committed recipe: the
        stylized training characters' own rigs label their points too -- possible because our
        synthetic characters carry exact rigs) or ``"humans"`` (the paper's recipe, the reference:
        labels on the humans only, the stylized rigs unused, like RigNet's unrigged shapes).
    max_minutes : wall-time guard: stop early (and save) past it.
    checkpoint_every : steps between checkpoint writes.
    log_every : steps averaged into one point of the loss history.
    seed : seeds the code table, the initial weights, the pools and the batches.
    far_points, far_pool : uniform queries over the grid box per character and step, and their
        pool size per character.
    local_lr, w_local : learning rate (SparseAdam) and prior weight of the local latent grids.
    human_warps : warped copies of each training human (0 = none).
    stylized_warps : warped copies of each stylized training character (0 = none): with
        ``part_supervision="all"`` their labels move along, so ``P`` also sees stylized bodies
        whose parts sit at other heights.
    warp_stretch, warp_widen : ranges of :func:`height_band_warp`.
    model : decoder sizes (``model.num_parts`` is the skeleton's part count).
    skeleton : the rig of every training character (``"human"`` or ``"quadruped"``): its parts table
        labels ``P``'s targets; a character on another rig is an error.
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
    far_points: int = 128
    far_pool: int = 8192
    local_lr: float = 1e-2
    w_local: float = 1e-2
    human_warps: int = 3
    stylized_warps: int = 0
    part_supervision: str = "all"
    train_sets: tuple[str, ...] = ("humans", "stylized-train")
    warp_stretch: tuple[float, float] = (0.6, 1.7)
    warp_widen: tuple[float, float] = (0.75, 1.5)
    model: ShapeConfig = field(default_factory=lambda: ShapeConfig(local_resolution=16, local_channels=8))
    skeleton: str = HUMAN.name

    @property
    def warps(self) -> WarpConfig:
        """The warp augmentation of the run (``human_warps``, ``stylized_warps``, ``warp_stretch``,
        ``warp_widen``)."""
        return WarpConfig(self.human_warps, self.stylized_warps, self.warp_stretch, self.warp_widen)


#: Half extents (x, y, z) of the quadruped module's grid box in the unit-height frame: the training
#: animals reach z = -1.02 (a cat's tail) to 0.83 (a cow's nose), the hippos (test only, short legs)
#: -1.22 to 1.15, and x = +-0.5; y is +-0.5 for every character.
QUADRUPED_GRID_BOUNDS = (0.6, 0.55, 1.3)
#: The creature module's box: the long tails reach z = -1.86 (a raptor's; -2.01 on the test range),
#: the snouts 0.73, the widest bodies x = +-0.29 (24 creatures per split, seeds 900-903).
CREATURE_GRID_BOUNDS = (0.45, 0.55, 2.15)
#: The grid box of each animal skeleton's module.
GRID_BOUNDS = {QUADRUPED.name: QUADRUPED_GRID_BOUNDS, CREATURE.name: CREATURE_GRID_BOUNDS}
#: Per skeleton, the fields :func:`train_config` sets (the model's changes apart).
SKELETON_OVERRIDES: dict[str, dict] = {
    HUMAN.name: dict(),
    QUADRUPED.name: dict(train_sets=("quadrupeds", "quadruped-stylized"), skeleton=QUADRUPED.name),
    CREATURE.name: dict(train_sets=("creatures",), skeleton=CREATURE.name),
}


#: Who supervises the part head (see ``TrainConfig.part_supervision``).
PART_SUPERVISION = ("humans", "all")


def train_config(preset: str | None = None, skeleton: str = HUMAN.name) -> TrainConfig:
    """The :class:`TrainConfig` of a preset (default: the one in force; sizes in
    :data:`zptlib.core.presets.TRAIN_OVERRIDES`) and a skeleton (:data:`SKELETON_OVERRIDES`; for the
    quadruped also the grid box :data:`QUADRUPED_GRID_BOUNDS` and its part count)."""
    if skeleton not in SKELETON_OVERRIDES:
        raise ValueError(f"unknown skeleton {skeleton!r}; choose one of {sorted(SKELETON_OVERRIDES)}")
    cfg = replace(TrainConfig(), **SKELETON_OVERRIDES[skeleton], **train_overrides("shape", preset))
    if skeleton != HUMAN.name:
        model = replace(
            cfg.model, num_parts=get_skeleton(skeleton).num_parts, grid_bounds=GRID_BOUNDS[skeleton]
        )
        cfg = replace(cfg, model=model)
    return cfg


def set_skeleton(name: str, preset: str | None = None) -> str:
    """The skeleton of a built character set (that of its first character file)."""
    from zptlib.core.character import Character
    from zptlib.io.datasets import load_manifest, set_dir

    load_manifest(name, preset)  # a clear error when the set is not built
    files = sorted((set_dir(name, preset) / "characters").glob("*.npz"))
    if not files:
        raise ValueError(f"set {name!r} ({preset_name(preset)}) holds no characters")
    return Character.load(files[0]).skeleton.name


@dataclass
class TrainingData:
    """Per-character point pools as tensors (normalised unit-height frame).

    Attributes
    ----------
    names : C character names; humans first.
    is_human : (C,) bool.
    occ_x : (C, M, 3) float32 occupancy queries; occ_in (C, M) bool; occ_part (C, M) int8.
    surf_x : (C, S, 3) float32 surface samples; surf_part (C, S) int8 (meaningful for humans).
    far_x : (C, Mf, 3) float32 uniform queries over the grid box; far_in (C, Mf) bool.
    heights : (C,) float64 rest heights (metres).
    manifest_hashes : set name -> manifest hash.
    n_base_humans : the unaugmented humans, rows ``[0, n_base_humans)``.
    """

    names: list[str]
    is_human: torch.Tensor
    occ_x: torch.Tensor
    occ_in: torch.Tensor
    occ_part: torch.Tensor
    surf_x: torch.Tensor
    surf_part: torch.Tensor
    far_x: torch.Tensor
    far_in: torch.Tensor
    heights: np.ndarray
    manifest_hashes: dict[str, str]
    n_base_humans: int


def height_band_warp(x: np.ndarray, rng: np.random.Generator, bands: int = 6,
                     stretch: tuple[float, float] = (0.6, 1.7), widen: tuple[float, float] = (0.75, 1.5)) -> np.ndarray:  # fmt: skip
    """A random smooth invertible warp of normalised points (unit height, centred): ``(N, 3) -> (N, 3)``.

    ``y' = g(y)``, ``g`` piecewise linear and increasing with ``g(-1/2) = -1/2``, ``g(1/2) = 1/2``
    (each of ``bands`` equal bands of the height gets a length drawn from ``stretch``, then all
    are rescaled to sum to 1; slope 1 beyond the ends); ``(x', z') = (x w_x(y), z w_z(y))``, the
    ``w`` linear between knots drawn from ``widen``. Every factor is positive, so the warp is a
    bijection and inside points stay inside: occupancy and part labels carry over (the variants
    measured against it: docs/design_notes.md, "Height-band warps").
    """
    knots = np.linspace(-0.5, 0.5, bands + 1)
    lengths = rng.uniform(*stretch, size=bands)
    new_knots = np.concatenate([[-0.5], -0.5 + np.cumsum(lengths / lengths.sum())])
    y = x[:, 1]
    yy = np.where((y < -0.5) | (y > 0.5), y, np.interp(y, knots, new_knots))
    wx = np.interp(y, knots, rng.uniform(*widen, size=bands + 1))
    wz = np.interp(y, knots, rng.uniform(*widen, size=bands + 1))
    return np.stack([x[:, 0] * wx, yy, x[:, 2] * wz], axis=1).astype(x.dtype)


@dataclass(frozen=True)
class WarpConfig:
    """The height-band warp augmentation of :func:`load_training_data` (default: none).

    Attributes
    ----------
    human_warps : warped copies of each character of the first set (the labelled humans; 0: none).
    stylized_warps : warped copies of each character of the other sets (0: none).
    stretch : (2,) range of the band lengths of :func:`height_band_warp`.
    widen : (2,) range of its cross-section scale factors.
    """

    human_warps: int = 0
    stylized_warps: int = 0
    stretch: tuple[float, float] = (0.6, 1.7)
    widen: tuple[float, float] = (0.75, 1.5)


def _far_pool(c, n: int, bounds, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` uniform points over the normalised grid box and their occupancy."""
    b = np.asarray(bounds, dtype=np.float64)
    xn = rng.uniform(-b, b, size=(n, 3))
    x = denormalize_points(xn, c.height)
    lo, hi = c.vertices.min(0), c.vertices.max(0)
    inside = np.zeros(n, dtype=bool)
    box = np.all((x >= lo) & (x <= hi), axis=1)  # outside the bounding box: outside the mesh
    if box.any():
        inside[box] = occupancy(c.vertices, c.faces, x[box])
    return xn.astype(np.float32), inside


def load_training_data(preset: str, pool_size: int, seed: int, sets: tuple[str, ...] = ("humans", "stylized-train"),
                       *, far_pool: int = 8192, bounds=ShapeConfig().grid_bounds,
                       warps: WarpConfig = WarpConfig(), progress: bool = True,
                       skeleton: str = HUMAN.name) -> TrainingData:  # fmt: skip
    """Load ``sets`` (the first is the labelled humans, or the animals) into point pools.

    Every character must be on ``skeleton`` (its part labels are that rig's parts).

    Row order: the humans, then their ``warps.human_warps`` warped copies each
    (:func:`height_band_warp`), then the other sets, then their ``warps.stylized_warps`` copies each.

    Parameters
    ----------
    preset : data preset of the sets.
    pool_size : occupancy queries kept per character (a subset drawn with ``seed``).
    seed : seeds the subsets, the far queries and the warps.
    sets : the sets read, the labelled humans (or animals) first.
    far_pool : uniform queries over the grid box per character.
    bounds : (3,) half extents of the normalised grid box that the far queries fill.
    warps : the warp augmentation (default: none).
    progress : show a progress bar per set.
    skeleton : the rig of every character.
    """
    rng = np.random.default_rng(seed)
    rows: list[dict] = []
    hashes = {}
    for k, set_name in enumerate(sets):
        chars, smp, manifest = load_character_set(set_name, preset)
        if smp is None:
            raise ValueError(f"set {set_name!r} ({preset}) has no samples.npz")
        hashes[set_name] = manifest_hash(manifest)
        wrong = [c.name for c in chars if c.skeleton.name != skeleton]
        if wrong:
            raise ValueError(
                f"set {set_name!r} holds {len(wrong)} characters not on the {skeleton} skeleton (e.g. "
                f"{wrong[0]!r} on {chars[[c.name for c in chars].index(wrong[0])].skeleton.name!r}): "
                "train each skeleton on its own sets (--skeleton)"
            )
        for i, c in enumerate(tqdm(chars, desc=f"pools {set_name}", disable=not progress, leave=False)):
            h = c.height
            m = smp["occ_points"].shape[1]
            keep = rng.choice(m, size=min(pool_size, m), replace=False)
            surf = SurfaceSamples(smp["surface_face"][i].astype(np.int64), smp["surface_bary"][i])
            fx, fi = _far_pool(c, far_pool, bounds, rng)
            rows.append(dict(
                name=c.name, human=k == 0, height=h,
                ox=normalize_points(smp["occ_points"][i][keep].astype(np.float32), h), oi=smp["occ_inside"][i][keep],
                op=smp["occ_part"][i][keep].astype(np.int8),  # int8: 17 parts, a quarter of the memory
                sx=normalize_points(surf.points(c.vertices, c.faces).astype(np.float32), h),
                sp=smp["surface_part"][i].astype(np.int8), fx=fx, fi=fi,
            ))  # fmt: skip
    n_base = sum(r["human"] for r in rows)

    def warped(group, copies):
        out = []
        for r in group:
            for w in range(copies):
                # One seed per copy: the same warp moves its occupancy, surface and far points.
                ws = int(rng.integers(2**31))

                def warp(x, ws=ws):
                    return height_band_warp(
                        x, np.random.default_rng(ws), stretch=warps.stretch, widen=warps.widen
                    )

                out.append(
                    dict(r, name=f"{r['name']}~warp{w}", ox=warp(r["ox"]), sx=warp(r["sx"]), fx=warp(r["fx"]))
                )
        return out

    rows = (
        rows[:n_base]
        + warped(rows[:n_base], warps.human_warps)
        + rows[n_base:]
        + warped(rows[n_base:], warps.stylized_warps)
    )

    # Sets of different presets store different counts: keep the common number of points.
    def st(key):
        m = min(len(r[key]) for r in rows)
        return torch.from_numpy(np.stack([r[key][:m] for r in rows]))

    return TrainingData([r["name"] for r in rows], torch.tensor([r["human"] for r in rows]), st("ox"), st("oi"),
                        st("op"), st("sx"), st("sp"), st("fx"), st("fi"), np.array([r["height"] for r in rows]),
                        hashes, n_base)  # fmt: skip


@dataclass
class Batch:
    """One training step's points, ``B`` characters (the first ``n_h`` humans).

    Attributes
    ----------
    idx : (B,) int64 character rows.
    n_h : humans among them (the first rows).
    x : (B, No + Ns + Nf, 3) float32 points: occupancy queries, surface samples, far queries.
    inside : (B, No + Nf) bool occupancy of the occupancy and far queries.
    parts : (B, No + Ns) int64 part labels of the occupancy queries and surface samples.
    n_occ, n_surf : No and Ns.
    """

    idx: torch.Tensor
    n_h: int
    x: torch.Tensor
    inside: torch.Tensor
    parts: torch.Tensor
    n_occ: int
    n_surf: int

    def to(self, device) -> "Batch":
        return replace(self, idx=self.idx.to(device), x=self.x.to(device), inside=self.inside.to(device),
                       parts=self.parts.to(device))  # fmt: skip


def _batch(
    data: TrainingData,
    cfg: TrainConfig,
    gen: torch.Generator,
    owned: torch.Tensor | None = None,
    world_size: int = 1,
) -> Batch:
    """One step's batch for this rank: ``shapes_per_step / world_size`` of the characters it owns
    (``owned``, (C,) bool; default all), as many of them humans as its share of
    ``human_shapes_per_step``."""
    own = torch.ones(len(data.names), dtype=torch.bool) if owned is None else owned
    humans = torch.nonzero(data.is_human & own)[:, 0]
    others = torch.nonzero(~data.is_human & own)[:, 0]
    n_shapes = cfg.shapes_per_step // world_size
    n_h = cfg.human_shapes_per_step // world_size if len(others) else n_shapes
    n_h = min(n_h, n_shapes)
    pick_h = humans[torch.randint(len(humans), (n_h,), generator=gen)]
    pick_o = (
        others[torch.randint(len(others), (n_shapes - n_h,), generator=gen)] if len(others) else others[:0]
    )
    idx = torch.cat([pick_h, pick_o])
    B = len(idx)
    oq = torch.randint(data.occ_x.shape[1], (B, cfg.occ_points), generator=gen)
    sq = torch.randint(data.surf_x.shape[1], (B, cfg.surface_points), generator=gen)
    n_far = cfg.far_points if data.far_x.shape[1] else 0
    fq = torch.randint(max(data.far_x.shape[1], 1), (B, n_far), generator=gen)
    rows = idx[:, None]
    x = torch.cat([data.occ_x[rows, oq], data.surf_x[rows, sq], data.far_x[rows, fq]], dim=1)
    inside = torch.cat([data.occ_in[rows, oq], data.far_in[rows, fq]], dim=1)
    parts = torch.cat([data.occ_part[rows, oq], data.surf_part[rows, sq]], dim=1).long()
    return Batch(idx, n_h, x, inside, parts, cfg.occ_points, cfg.surface_points)


class TrainingStep(nn.Module):
    """The forward pass of one training step, as one module (so that ``DistributedDataParallel``
    can wrap it): the shared decoder and the global code table; the local grids come in as an
    input, because each rank owns and updates (SparseAdam) only its own characters' grids.
    """

    def __init__(self, model: ShapeAutoDecoder):
        super().__init__()
        self.decoder = model.decoder
        self.codes = model.codes

    def forward(self, x, idx, local, n_labelled: int, n_labelled_points: int):
        """Codes (B, d), the decoder outputs and the part logits of the first ``n_labelled`` rows."""
        codes = self.codes(idx)
        out = self.decoder(x, codes, local, parts=False, inverse=True)
        return codes, out, self.decoder.part_head(out.embedding[:n_labelled, :n_labelled_points])


def training_losses(
    model: ShapeAutoDecoder, batch: Batch, cfg: TrainConfig, net=None
) -> dict[str, torch.Tensor]:
    """All loss terms of one batch (see the module docstring); ``"total"`` is the weighted sum.

    ``net`` runs the forward pass: a :class:`TrainingStep` of ``model`` (default), or one wrapped
    in ``DistributedDataParallel``."""
    idx, n_h, x = batch.idx, batch.n_h, batch.x
    local = model.local(idx)
    no, ns = batch.n_occ, batch.n_surf
    # P on the humans' rows (the paper), or on every row when the stylized rigs supervise it too.
    n_lab = n_h if cfg.part_supervision == "humans" else len(idx)
    codes, out, part_logits = (net or TrainingStep(model))(x, idx, local, n_lab, no + ns)
    occ_logits = torch.cat([out.occupancy_logits[:, :no], out.occupancy_logits[:, no + ns :]], dim=1)
    losses = {"occ": occupancy_loss(occ_logits, batch.inside)}
    losses["part"] = part_loss(part_logits, batch.parts[:n_lab])
    losses["code"] = code_regularization(codes, model.config.code_sigma)
    total = losses["occ"] + cfg.w_part * losses["part"] + cfg.w_code * losses["code"]
    if local is not None:
        losses["local"] = local_regularization(local, model.config.code_sigma)
        total = total + cfg.w_local * losses["local"]
    if out.inverse is not None:
        losses["inverse"] = inverse_loss(out.inverse, x)
        total = total + cfg.w_inverse * losses["inverse"]
    with torch.no_grad():
        losses["occ_acc"] = ((occ_logits > 0) == batch.inside).float().mean()
    losses["total"] = total
    return losses


def _save(out, model, cfg, data, history, command, t_train, step, done, dist, owned) -> dict:
    final = {k: v[-1] for k, v in history.items() if v and k != "step"}
    if model.local_codes is not None and dist.world_size > 1:
        # Each rank updated only the grids of the characters it owns: assemble the table.
        with torch.no_grad():
            w = model.local_codes.weight
            w.copy_(distributed.all_sum(w * owned.to(w.device)[:, None].to(w.dtype)))
    model.update_local_mean()
    state = dict(model.state_dict())
    if "local_codes.weight" in state:
        # Keep the unaugmented humans' local grids only (the first rows): with all 760 the
        # file would be ~100 MB; the mean grid (the fit's warm start) is kept as `local_mean`.
        state["local_codes.weight"] = state["local_codes.weight"][: data.n_base_humans].clone()
    ckpt = ckpt_io.make_checkpoint(
        kind="shape",
        config={"train": {k: v for k, v in asdict(cfg).items() if k != "model"}, "model": asdict(cfg.model)},
        state_dict=state,
        data_manifest_hash=data.manifest_hashes,
        command=command,
        final_losses=final,
        history=history,
        names=data.names,
        is_human=data.is_human.tolist(),
        heights=data.heights.tolist(),
        train_seconds=round(t_train, 1),
        steps_done=step,
        finished=done,
        torch_version=torch.__version__,
        world_size=dist.world_size,
        device=dist.device.type,
    )
    if dist.is_main:  # every rank holds the same weights; one writes them
        ckpt_io.write_checkpoint(out, ckpt)
    return ckpt


def train(cfg: TrainConfig, out: Path, *, device: str = "cpu", command: str = "",
          data: TrainingData | None = None, progress: bool = True) -> dict:  # fmt: skip
    """Train and save to ``out``; returns the checkpoint dict (on every rank; rank 0 writes it).

    Runs unchanged under ``torchrun --nproc_per_node N`` (:mod:`zptlib.train.distributed`): the
    characters are split over the ranks (character ``i`` belongs to rank ``i mod N``), each rank
    draws its share of every step's batch from its own characters, DDP averages the gradients of
    the decoder and of the global code table (a code only receives gradient on its owner rank),
    and each rank's SparseAdam updates its own characters' local grids, which are assembled
    before every save. The learning-rate schedule and the wall-time guard use the slowest rank's
    clock, so every rank takes the same steps.
    """
    from torch.nn.parallel import DistributedDataParallel as DDP

    if cfg.human_shapes_per_step > cfg.shapes_per_step or cfg.steps < 1:
        raise ValueError("need steps >= 1 and human_shapes_per_step <= shapes_per_step")
    if cfg.part_supervision not in PART_SUPERVISION:
        raise ValueError(f"part_supervision must be one of {PART_SUPERVISION}, got {cfg.part_supervision!r}")
    skel = get_skeleton(cfg.skeleton)
    if cfg.model.num_parts != skel.num_parts:
        raise ValueError(
            f"model.num_parts={cfg.model.num_parts} but the {skel.name} skeleton has {skel.num_parts} parts"
        )
    dist = distributed.setup(str(device))
    distributed.split_batch(cfg.shapes_per_step, dist, "shapes_per_step")
    distributed.split_batch(cfg.human_shapes_per_step, dist, "human_shapes_per_step")
    torch.manual_seed(cfg.seed)
    if data is None:
        data = load_training_data(cfg.preset, cfg.pool_size, cfg.seed, sets=tuple(cfg.train_sets), far_pool=cfg.far_pool,
                                  bounds=cfg.model.grid_bounds, warps=cfg.warps,
                                  progress=progress and dist.is_main, skeleton=skel.name)  # fmt: skip
    dev = dist.device
    gen = torch.Generator().manual_seed(cfg.seed)
    model = ShapeAutoDecoder(len(data.names), cfg.model, names=data.names, generator=gen).to(dev)
    if dist.rank:  # the same initial weights everywhere, then each rank its own batches
        gen.manual_seed(cfg.seed + 7919 * dist.rank)
    owned = torch.zeros(len(data.names), dtype=torch.bool)
    owned[torch.as_tensor(distributed.shard(len(data.names), dist))] = True
    net = DDP(TrainingStep(model), device_ids=[dist.local_rank] if dev.type == "cuda" else None)
    grid_ids = {id(p) for p in model.decoder.encoding.grids.parameters()}
    mlp = [p for p in model.decoder.parameters() if id(p) not in grid_ids]
    opt = torch.optim.Adam([{"params": mlp, "lr": cfg.lr},
                            {"params": list(model.decoder.encoding.grids.parameters()), "lr": cfg.grid_lr},
                            {"params": model.codes.parameters(), "lr": cfg.code_lr}])  # fmt: skip
    opts = [(opt, [cfg.lr, cfg.grid_lr, cfg.code_lr])]
    if model.local_codes is not None:
        opts.append(
            (torch.optim.SparseAdam(list(model.local_codes.parameters()), lr=cfg.local_lr), [cfg.local_lr])
        )
    history: dict[str, list[float]] = {"step": []}
    acc: dict[str, list[float]] = {}
    t0 = time.time()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    bar = tqdm(range(cfg.steps), desc="shape", disable=not progress or not dist.is_main, mininterval=5.0)
    step = 0
    for step in bar:
        elapsed = (time.time() - t0) if dist.world_size == 1 else distributed.all_max(time.time() - t0)
        # The cosine follows whichever is further along, steps or wall time, so a run stopped by
        # the wall-time guard on a busy machine still ends with a decayed learning rate.
        frac = min(1.0, max(step / max(cfg.steps - 1, 1), elapsed / 60 / cfg.max_minutes))
        for o, base in opts:
            for g, lr0 in zip(o.param_groups, base):
                g["lr"] = lr0 * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * frac)))
        batch = _batch(data, cfg, gen, owned, dist.world_size).to(dev)
        losses = training_losses(model, batch, cfg, net=net)
        for o, _ in opts:
            o.zero_grad(set_to_none=True)
        losses["total"].backward()
        for o, _ in opts:
            o.step()
        for k, v in losses.items():
            acc.setdefault(k, []).append(float(v.detach()))
        if (step + 1) % cfg.log_every == 0:
            history["step"].append(step + 1)
            for k, v in acc.items():
                history.setdefault(k, []).append(float(np.mean(v)))
            acc = {}
            bar.set_postfix(occ=f"{history['occ'][-1]:.4f}", part=f"{history['part'][-1]:.3f}", refresh=False)
        timeout = elapsed / 60 > cfg.max_minutes
        if (step + 1) % cfg.checkpoint_every == 0 or timeout:
            _save(out, model, cfg, data, history, command, time.time() - t0, step + 1, False, dist, owned)
        if timeout:
            if dist.is_main:
                print(f"[shape] wall-time guard: stopping after {step + 1} steps", file=sys.stderr)
            break
    if acc:  # the last, partial averaging window
        history["step"].append(step + 1)
        for k, v in acc.items():
            history.setdefault(k, []).append(float(np.mean(v)))
    ckpt = _save(out, model, cfg, data, history, command, time.time() - t0, step + 1, True, dist, owned)
    distributed.barrier()
    return ckpt


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zptlib.train.train_shape", description=__doc__.split("\n")[0])
    p.add_argument(
        "--preset", choices=PRESETS, default=None, help="fast or full (default: $ZPT_PRESET, else fast)"
    )
    p.add_argument(
        "--out", default=None, help="checkpoint path (default checkpoints/shape[_wo_inv][_fast].pt)"
    )
    p.add_argument("--no-inverse", action="store_true", help='the "w/o inv" ablation: no Q, no L_Q')
    p.add_argument("--train-sets", nargs="+", default=None,
                   help="sets to train on, the humans first (default: humans stylized-train; quadrupeds for animals)")  # fmt: skip
    p.add_argument("--skeleton", choices=sorted(SKELETON_OVERRIDES), default=None,
                   help="the rig of the training characters (default: that of the first --train-sets set, else human)")  # fmt: skip
    p.add_argument("--part-supervision", choices=PART_SUPERVISION, default=None,
                   help="P supervised on the stylized rigs too (all, default) or on the humans only (the paper)")  # fmt: skip
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--max-minutes", type=float, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--human-warps", type=int, default=None, help="warped copies of each human (augmentation)")
    p.add_argument(
        "--stylized-warps", type=int, default=None, help="warped copies of each stylized character"
    )
    p.add_argument(
        "--warp-range",
        type=float,
        nargs=4,
        default=None,
        metavar=("S0", "S1", "W0", "W1"),
        help="height-band warp ranges: stretch S0 S1, widen W0 W1",
    )
    p.add_argument(
        "--local-resolution",
        type=int,
        default=None,
        help="local latent grid cells per axis (0: global code only)",
    )
    p.add_argument("--threads", type=int, default=1, help="torch threads (the machine is shared)")
    p.add_argument("--device", choices=distributed.DEVICES, default="cpu", help="cpu (gloo) or cuda (nccl)")
    p.add_argument(
        "--evaluate",
        action="store_true",
        help="evaluate the committed shape checkpoints (or --checkpoints) on the test sets of --preset instead",
    )
    p.add_argument(
        "--checkpoints",
        nargs="+",
        default=None,
        metavar="NAME=PATH",
        type=name_value,
        help="with --evaluate: these checkpoints instead of the committed ones",
    )
    p.add_argument(
        "--sets",
        nargs="+",
        default=["stylized-test", "clothed-test"],
        help="with --evaluate: the test sets (per style family where the set has them)",
    )
    a = p.parse_args(argv)
    a.preset = preset_name(a.preset)
    torch.set_num_threads(a.threads)
    if a.evaluate:
        ck = {k: REPO_ROOT / "checkpoints" / f for k, f in COMMITTED_CHECKPOINTS.items()}
        for name, path in a.checkpoints or []:
            ck[name] = Path(path)
        if a.checkpoints:
            ck = {k: v for k, v in ck.items() if k in dict(a.checkpoints)}
        missing = [str(v) for v in ck.values() if not Path(v).exists()]
        if missing:
            p.error(f"checkpoints not found: {missing}")
        rows = evaluate_sets(ck, sets=tuple(a.sets), preset=a.preset, seed=a.seed or 0)
        print(f"{'set':15s} {'method':14s} {'parts %':>8s} {'raw %':>6s} {'IoU':>6s} {'fit s':>6s}")
        for r in rows:
            print(
                f"{r.set:15s} {r.method:14s} {100 * r.part_accuracy:8.1f} {100 * r.raw_part_accuracy:6.1f} {r.iou:6.3f} {r.fit_seconds:6.2f}"
            )
        for set_name in a.sets:
            families = [
                c.meta.get("style_family")
                for c in load_character_set(set_name, a.preset, samples=False).characters
            ]
            if not any(families):
                continue
            for r in (r for r in rows if r.set == set_name):
                per: dict[str, list[float]] = {}
                for f, acc in zip(families, r.per_character):
                    per.setdefault(f, []).append(acc)
                print(
                    f"{set_name} {r.method}: "
                    + ", ".join(f"{f} {100 * np.mean(v):.1f}%" for f, v in per.items())
                )
        return 0
    skeleton = a.skeleton
    if skeleton is None:
        skeleton = set_skeleton(a.train_sets[0], a.preset) if a.train_sets else HUMAN.name
    cfg = train_config(a.preset, skeleton)
    if a.no_inverse:
        cfg = replace(cfg, model=replace(cfg.model, use_inverse=False))
    if a.part_supervision is not None:
        cfg = replace(cfg, part_supervision=a.part_supervision)
    if a.train_sets is not None:
        cfg = replace(cfg, train_sets=tuple(a.train_sets))
    if a.steps is not None:
        cfg = replace(cfg, steps=a.steps)
    if a.max_minutes is not None:
        cfg = replace(cfg, max_minutes=a.max_minutes)
    if a.seed is not None:
        cfg = replace(cfg, seed=a.seed)
    if a.human_warps is not None:
        cfg = replace(cfg, human_warps=a.human_warps)
    if a.stylized_warps is not None:
        cfg = replace(cfg, stylized_warps=a.stylized_warps)
    if a.warp_range is not None:
        cfg = replace(cfg, warp_stretch=tuple(a.warp_range[:2]), warp_widen=tuple(a.warp_range[2:]))
    if a.local_resolution is not None:
        cfg = replace(cfg, model=replace(cfg.model, local_resolution=a.local_resolution))
    name = ("shape" + ("" if skeleton == HUMAN.name else f"_{skeleton}")
            + ("_humans_parts" if cfg.part_supervision == "humans" else "") + ("_wo_inv" if a.no_inverse else "")
            + ("_fast" if a.preset == "fast" else ""))  # fmt: skip
    out = Path(a.out) if a.out else REPO_ROOT / "checkpoints" / f"{name}.pt"
    command = "python -m zptlib.train.train_shape " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        ckpt = train(cfg, out, device=a.device, command=command)
        if distributed.setup(a.device).is_main:
            print(f"[shape] saved {out} after {ckpt['steps_done']} steps in {ckpt['train_seconds']} s; "
                  f"final losses {ckpt['final_losses']}")  # fmt: skip
    finally:
        distributed.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
