"""Fine-tune the shape module's part head ``P`` on the embeddings of fitted codes.

Usage::

    python -m zptlib.train.train_parts --preset full [--from checkpoints/shape.pt] [--points 2048]
        [--steps 6000] [--lr 1e-3] [--real-sets real-train] [--real-warps 16] [--real-weight 2]
        [--fuse-weight W] [--keep-head checkpoints/shape_synthetic_parts.pt] [--out checkpoints/shape.pt]

``P`` is trained with ``F``'s embeddings of the training codes ``s_i`` the auto-decoder learns
jointly with the decoder, but an unseen character is labelled with the code (and local grid) that
:func:`zptlib.fitting.shape_fit.fit_shape_code` finds for it, which sits elsewhere: on the training
characters themselves ``P`` labels fewer vertices right from fitted codes than from their trained
codes (docs/design_notes.md, "Part head on fitted codes"). This module freezes ``F`` (and ``O``, ``Q``: nothing the fit reads changes, so fitted codes stay
valid) and fine-tunes ``P`` alone by the cross-entropy ``L_P`` (paper Eq. 2) on the embeddings
``e = F(x, s_fit, z_fit)`` of each training character's vertices, read with its fitted code, and its
rig's labels: the head learns the embeddings it is given at test time. The characters are those
that supervised ``P`` in training (``part_supervision``: every character of the training sets, or
the humans only). The fits come from :func:`zptlib.train.train_joints.fitted_codes` (cached under
``data/<preset>/shape_fits/``). Deterministic by ``--seed``. The gain, measured on ``stylized-val``,
is why the registration prior is off by default (:mod:`zptlib.fitting.part_registration`;
docs/design_notes.md, "Part head on fitted codes").

Beyond the paper (issue (X)): ``--real-sets real-train`` adds real rigged characters (the openly
licensed training split of :mod:`zptlib.evaluation.real_eval`, disjoint from real-val and real-test)
with their rigs' labels, each with ``--real-warps`` height-band warped copies
(:func:`zptlib.train.train_shape.height_band_warp`, re-fitted like any character) and its embeddings
counted ``--real-weight`` times. Only characters of a human body plan are used (the human part head
has no right answer on a spider). ``--real-sets`` with no name gives the synthetic-only recipe.
``--fuse-weight`` stores the fusion weight chosen for the new head (``part_fuse_weight``, read by
:func:`zptlib.fitting.shape_fit.predict_parts`; ``benchmarks/choose_part_head.py`` chooses it on real-val),
and ``--keep-head PATH`` first writes the head ``--from`` holds as a small part-head variant
(:func:`zptlib.models.shape.part_head_variant`), so the module before the fine-tune stays a table row.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as nnf

from zptlib import REPO_ROOT
from zptlib.io import checkpoint as ckpt_io
from zptlib.core import mesh as meshlib
from zptlib.core.presets import PRESETS
from zptlib.models.shape import ShapeAutoDecoder, denormalize_points, normalize_points, part_head_variant


@dataclass
class PartEmbeddings:
    """The fine-tune's data: every character's sampled vertices as ``F`` embeds them.

    Attributes
    ----------
    embeddings : (C, N, E) float32 ``F(x, s_fit, z_fit)`` at N vertices of each of C characters.
    labels : (C, N) int64 the vertices' parts by their rigs.
    names : C character names.
    """

    embeddings: torch.Tensor
    labels: torch.Tensor
    names: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class PartCharacter:
    """A rest mesh with part labels, as :func:`part_embeddings` and the shape fit read it.

    Attributes
    ----------
    name : unique name (the fit cache's key); vertices : (V, 3) float32 canonical metres;
    faces : (F, 3) int64; labels : (V,) int64 parts of the skeleton.
    """

    name: str
    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    labels: np.ndarray = field(repr=False)

    @property
    def height(self) -> float:
        return float(meshlib.height(self.vertices))

    def part_labels(self) -> np.ndarray:
        return self.labels


#: Real classes whose characters have a human body plan (the human part head's training characters).
REAL_PART_CLASSES = ("stylized", "realistic")


def warped_characters(characters, copies: int, *, seed: int = 0) -> list[PartCharacter]:
    """Each character followed by ``copies`` height-band warped copies of it.

    The warp (:func:`zptlib.train.train_shape.height_band_warp`, drawn with ``(seed, i, k)`` for copy
    ``k`` of character ``i``, so adding characters or copies leaves the others' warps unchanged) is a
    bijection of the unit-height frame that keeps inside points inside: the labels carry over. A copy
    is put back on the floor (lowest point at y = 0) and named ``<name>~warp<k>``.
    """
    from zptlib.train.train_shape import height_band_warp

    if copies < 0:
        raise ValueError(f"copies must be >= 0, got {copies}")
    out = []
    for i, c in enumerate(characters):
        v = np.asarray(c.vertices, dtype=np.float64)
        faces, labels, h = np.asarray(c.faces), np.asarray(c.part_labels()), meshlib.height(v)
        out.append(PartCharacter(c.name, v.astype(np.float32), faces, labels))
        for k in range(copies):
            x = height_band_warp(normalize_points(v, h), np.random.default_rng([seed, i, k]))
            w = denormalize_points(x, h)
            w[:, 1] -= w[:, 1].min()
            out.append(PartCharacter(f"{c.name}~warp{k}", w.astype(np.float32), faces, labels))
    return out


@torch.no_grad()
def part_embeddings(model: ShapeAutoDecoder, characters, codes: torch.Tensor, local: torch.Tensor | None, *,
                    points: int = 2048, seed: int = 0) -> PartEmbeddings:  # fmt: skip
    """Embed ``points`` vertices of each character (drawn uniformly over its vertices with ``seed``,
    with replacement only when it has fewer) with its code ``codes[i]`` (C, d) and local grid
    ``local[i]`` (C, Cl, R, R, R) or None."""
    if points < 1:
        raise ValueError(f"points must be >= 1, got {points}")
    if len(codes) != len(characters) or (local is not None and len(local) != len(characters)):
        raise ValueError("one code (and local grid) per character")
    rng = np.random.default_rng(seed)
    dec = model.decoder.eval()
    emb, lab = [], []
    for i, c in enumerate(characters):
        v = np.asarray(c.vertices, dtype=np.float32)
        idx = rng.choice(len(v), size=points, replace=len(v) < points)
        x = torch.as_tensor(normalize_points(v[idx], meshlib.height(v)))[None]
        z = None if local is None else local[i][None].float()
        emb.append(dec.embed(x, codes[i][None].float(), z)[0])
        lab.append(torch.as_tensor(c.part_labels()[idx]))
    return PartEmbeddings(torch.stack(emb), torch.stack(lab), [c.name for c in characters])


def finetune_part_head(model: ShapeAutoDecoder, data: PartEmbeddings, steps: int, *, batch: int = 8192,
                       lr: float = 1e-3, seed: int = 0, progress: bool = False) -> list[float]:  # fmt: skip
    """Fine-tune ``model.decoder.part_head`` in place by ``L_P = -mean log softmax(P(e))_c`` (paper
    Eq. 2) over ``batch`` embeddings drawn per step from all characters' (``seed``); Adam, ``lr``
    cosine-decayed to 1 %. Only ``P``'s parameters change. Returns every step's loss."""
    from tqdm.auto import tqdm

    from zptlib.train.train_joints import cosine_lr

    if steps < 0 or batch < 1:
        raise ValueError("steps must be >= 0 and batch >= 1")
    head = model.decoder.part_head
    e = data.embeddings.reshape(-1, data.embeddings.shape[-1])
    y = data.labels.reshape(-1)
    opt = torch.optim.Adam(head.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    losses = []
    head.train()
    for step in tqdm(range(steps), desc="part head", disable=not progress, mininterval=5.0):
        for g in opt.param_groups:
            g["lr"] = cosine_lr(lr, step, steps)
        i = torch.randint(len(e), (batch,), generator=gen)
        loss = nnf.cross_entropy(head(e[i]), y[i])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    head.eval()
    return losses


@torch.no_grad()
def head_accuracy(model: ShapeAutoDecoder, data: PartEmbeddings) -> float:
    """Fraction of ``data``'s embeddings that ``P`` labels as their rigs do (argmax, no smoothing)."""
    e = data.embeddings.reshape(-1, data.embeddings.shape[-1])
    pred = torch.cat([model.decoder.part_head(e[i : i + 65536]).argmax(-1) for i in range(0, len(e), 65536)])
    return float((pred == data.labels.reshape(-1)).float().mean())


def main(argv: list[str] | None = None) -> int:
    from zptlib.io import datasets
    from zptlib.models.shape import load_shape_model
    from zptlib.train.train_joints import fitted_codes

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--preset", choices=PRESETS, default="full")
    p.add_argument("--from", dest="base", default=str(REPO_ROOT / "checkpoints" / "shape.pt"))
    p.add_argument("--points", type=int, default=2048, help="vertices per character")
    p.add_argument("--steps", type=int, default=6000)
    p.add_argument("--batch", type=int, default=8192)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0, help="the fits', the vertices' and the batches' seed")
    p.add_argument("--real-sets", nargs="*", default=["real-train"],
                   help="real rigged sets added to the fine-tune (none: the synthetic-only recipe)")  # fmt: skip
    p.add_argument("--real-warps", type=int, default=16, help="warped copies of each real character")
    p.add_argument("--real-weight", type=int, default=2, help="each real embedding counted this many times")
    p.add_argument("--fuse-weight", type=float, default=None,
                   help="the new head's fusion weight (default: keep --from's)")  # fmt: skip
    p.add_argument("--keep-head", default=None, metavar="PATH",
                   help="first write --from's head as a part-head variant at PATH")  # fmt: skip
    p.add_argument("--out", default=None, help="default: over --from")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    t0 = time.time()
    model, ck = load_shape_model(a.base)
    if ck.get("part_head_of"):
        raise SystemExit(f"{a.base} is a part-head variant: fine-tune its base, {ck['part_head_of']}")
    if a.fuse_weight is not None and not 0.0 <= a.fuse_weight <= 1.0:
        raise SystemExit(f"--fuse-weight must be in [0, 1], got {a.fuse_weight}")
    if a.keep_head:
        variant = part_head_variant(a.base, model, ck, head_command=f"kept by {' '.join(sys.argv)}")
        ckpt_io.write_checkpoint(a.keep_head, variant)
        print(f"[parts] kept {a.base}'s head as {a.keep_head}")
    if ck.get("part_finetune"):
        # Start again from the head training left, so the same command gives the same module.
        model.decoder.part_head.load_state_dict(ck["part_finetune"]["trained_part_head"])
    trained_head = {k: v.detach().clone() for k, v in model.decoder.part_head.state_dict().items()}
    train = ck["config"]["train"]
    # With part_supervision "humans" only the first set (the labelled humans) supervised P.
    sets = (
        train["train_sets"][:1] if train.get("part_supervision", "all") == "humans" else train["train_sets"]
    )
    chars = []
    for name in sets:
        cs, _, _ = datasets.load_character_set(name, a.preset, samples=False)
        chars += list(cs)
    table = fitted_codes(model, chars, seed=a.seed, cache_dir=REPO_ROOT / "data" / a.preset / "shape_fits",
                         progress=not a.no_progress)  # fmt: skip
    data = part_embeddings(model, chars, table.codes, table.local, points=a.points, seed=a.seed)
    real_names = []
    if a.real_sets:
        from zptlib.evaluation.real_eval import validation_targets

        if a.real_weight < 1:
            raise SystemExit(f"--real-weight must be >= 1, got {a.real_weight}")
        real = []
        for name in a.real_sets:
            if not name.startswith("real-") or name in ("real-val", "real-test"):
                raise SystemExit(f"{name}: --real-sets takes real training sets (real-train), not {name}")
            real += [t for t in validation_targets(a.preset, name.removeprefix("real-"))
                     if t.cls in REAL_PART_CLASSES]  # fmt: skip
        real_names = [t.id for t in real]
        rchars = warped_characters(real, a.real_warps, seed=a.seed)
        rtable = fitted_codes(model, rchars, seed=a.seed, cache_dir=REPO_ROOT / "data" / a.preset / "shape_fits",
                              progress=not a.no_progress)  # fmt: skip
        rdata = part_embeddings(model, rchars, rtable.codes, rtable.local, points=a.points, seed=a.seed)
        data = PartEmbeddings(
            torch.cat([data.embeddings] + [rdata.embeddings] * a.real_weight),
            torch.cat([data.labels] + [rdata.labels] * a.real_weight),
            data.names + rdata.names * a.real_weight,
        )
    before = head_accuracy(model, data)
    losses = finetune_part_head(model, data, a.steps, batch=a.batch, lr=a.lr, seed=a.seed,
                                progress=not a.no_progress)  # fmt: skip
    after = head_accuracy(model, data)
    command = "python -m zptlib.train.train_parts " + " ".join(sys.argv[1:] if argv is None else argv)
    ck = {
        **ck,
        "part_fuse_weight": model.part_fuse_weight if a.fuse_weight is None else a.fuse_weight,
        "state_dict": model.state_dict(),
        "part_finetune": {
            "command": command.strip(), "characters": len(chars), "real_sets": list(a.real_sets),
            "real_characters": real_names, "real_warps": a.real_warps, "real_weight": a.real_weight,
            "points": a.points, "steps": a.steps,
            "batch": a.batch, "lr": a.lr, "seed": a.seed, "loss_first": float(np.mean(losses[:50])),
            "loss_last": float(np.mean(losses[-50:])), "train_accuracy_before": before,
            "train_accuracy_after": after, "seconds": round(time.time() - t0, 1),
            "trained_part_head": trained_head,
        },
    }  # fmt: skip
    out = Path(a.out or a.base)
    ckpt_io.write_checkpoint(out, ck)
    print(f"[parts] {len(chars)} synthetic + {len(real_names)} real characters: P on fitted codes {before:.1%} -> {after:.1%} of their vertices; "
          f"wrote {out} in {ck['part_finetune']['seconds']:.0f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
