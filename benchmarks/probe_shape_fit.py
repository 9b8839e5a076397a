"""Where part accuracy is lost: the shape-code fit, probed on training and validation characters.

Usage: ``python benchmarks/probe_shape_fit.py [--set stylized-val] [--preset full] [--step 1]
[--variants default local1 multistart ...] [--checkpoint checkpoints/shape.pt]``

Every ``--step``-th character of ``--set`` is fitted (:func:`zptlib.fitting.shape_fit.fit_shape_code`) in
several ways and scored by vertex part accuracy against its own rig (:func:`predict_parts`, the
committed post-processing) and volumetric IoU. Variants:

- ``default``: the committed fit (mean code and mean local grid as the start, the training priors);
- ``local0.1``, ``local1``, ``local10``: the local-grid prior weight ``local_weight`` x10, x100, x1000
  (the fit must then explain more of the shape with the global code ``s``, which ``P`` reads);
- ``multistart``: starts at the mean code and at the centres of a 6-means clustering of the trained
  codes (seeded), 30 iterations from each, the start with the lowest occupancy loss on 8,192 fixed
  queries continued as a full fit;
- ``no-local``: the global code only (local grid frozen at the mean);
- on a set whose characters were trained (``stylized-train``, ``humans``): ``trained s`` (the trained
  global code with the mean grid) and ``trained s, fit z`` (only the local grid fitted).

Printed per character and as means (per family too). Nothing here is a test set (a test set is
refused); the committed fit is not changed by this script.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("WARP_LOG_LEVEL", "error")

#: The local-prior variants and their ``local_weight`` (the committed fit: 1e-2).
LOCAL_WEIGHTS = {"local0.1": 0.1, "local1": 1.0, "local10": 10.0}
VARIANTS = (
    "default",
    "local0.1",
    "local1",
    "local10",
    "multistart",
    "no-local",
    "trained s",
    "trained s, fit z",
)


def kmeans_codes(codes, k: int, seed: int = 0, iterations: int = 50):
    """``k`` centres (k, d) of the trained codes (N, d) by Lloyd's algorithm from a seeded draw."""
    import torch

    g = torch.Generator().manual_seed(seed)
    cent = codes[torch.randperm(len(codes), generator=g)[:k]].clone()
    for _ in range(iterations):
        a = torch.cdist(codes, cent).argmin(1)
        cent = torch.stack([codes[a == j].mean(0) if (a == j).any() else cent[j] for j in range(k)])
    return cent


def main() -> None:
    import numpy as np
    import torch

    from zptlib import REPO_ROOT
    from zptlib.io.datasets import load_character_set
    from zptlib.evaluation.evaluate import character_family
    from zptlib.core.sampling import occupancy, sample_occupancy_queries
    from zptlib.models.shape import load_shape_model, normalize_points, occupancy_loss
    from zptlib.fitting.shape_fit import ShapeFitConfig, fit_shape_code, predict_parts, volumetric_iou

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=str(REPO_ROOT / "checkpoints" / "shape.pt"))
    ap.add_argument("--set", default="stylized-val")
    ap.add_argument("--preset", default=None)
    ap.add_argument("--step", type=int, default=1, help="every step-th character")
    ap.add_argument("--variants", nargs="*", default=["default", "local1", "multistart"], choices=VARIANTS)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    if args.set.endswith("-test"):
        raise SystemExit(f"{args.set} is a test set: probe on a training or validation set")
    torch.set_num_threads(args.threads)
    model, ck = load_shape_model(args.checkpoint)
    names = list(ck.get("names", []))
    chars = load_character_set(args.set, args.preset, samples=False).characters[:: args.step]
    starts = [model.mean_code(), *kmeans_codes(model.codes.weight.detach(), 6)]

    def probe_loss(c, fit) -> float:
        q = sample_occupancy_queries(c.vertices, c.faces, 8192, seed=123)
        o = torch.as_tensor(occupancy(c.vertices, c.faces, q), dtype=torch.float32)
        x = torch.as_tensor(normalize_points(q, fit.height), dtype=torch.float32)
        with torch.no_grad():
            out = model.decoder(x[None], fit.code[None], fit.local[None], parts=False, inverse=False)
        return float(occupancy_loss(out.occupancy_logits[0], o))

    def fit(c, variant):
        if variant == "default":
            return fit_shape_code(model, c, seed=0)
        if variant in LOCAL_WEIGHTS:
            return fit_shape_code(model, c, ShapeFitConfig(local_weight=LOCAL_WEIGHTS[variant]), seed=0)
        if variant == "multistart":
            losses = [
                probe_loss(c, fit_shape_code(model, c, ShapeFitConfig(max_iterations=30), seed=0, init=s))
                for s in starts
            ]
            return fit_shape_code(model, c, seed=0, init=starts[int(np.argmin(losses))])
        if variant == "no-local":
            return fit_shape_code(model, c, ShapeFitConfig(local_lr=0.0), seed=0)
        if c.name not in names:
            return None
        s = model.codes.weight[names.index(c.name)].detach()
        return (
            s if variant == "trained s" else fit_shape_code(model, c, ShapeFitConfig(lr=0.0), seed=0, init=s)
        )

    rows = []
    for c in chars:
        row = {"family": character_family(c, args.set)}
        for v in args.variants:
            t0 = time.perf_counter()
            f = fit(c, v)
            if f is None:
                continue
            sec = time.perf_counter() - t0
            pred = predict_parts(model, c, f, height=c.height)
            acc = 100 * float(np.mean(pred.labels == c.part_labels()))
            iou = volumetric_iou(model, c, f) if not isinstance(f, torch.Tensor) else float("nan")
            row[v] = (acc, iou, sec)
        rows.append(row)
        print(c.name, {k: (f"{a[0]:.1f} %", f"IoU {a[1]:.3f}", f"{a[2]:.1f} s") if k != "family" else a
                       for k, a in row.items()}, flush=True)  # fmt: skip
    print(f"{args.set} ({len(rows)} characters), part accuracy / IoU / fit seconds:")
    for v in args.variants:
        got = [r[v] for r in rows if v in r]
        if got:
            ious = [g[1] for g in got if g[1] == g[1]]
            iou = f"{np.mean(ious):.4f}" if ious else "  -   "
            print(f"{v:>18}: {np.mean([g[0] for g in got]):6.2f} %  IoU {iou}  "
                  f"{np.mean([g[2] for g in got]):5.1f} s")  # fmt: skip
    for fam in sorted({r["family"] for r in rows}):
        cells = [f"{v} {np.mean([r[v][0] for r in rows if r['family'] == fam and v in r]):.1f}" for v in args.variants
                 if any(v in r for r in rows if r["family"] == fam)]  # fmt: skip
        print(f"{fam:>18}: " + ", ".join(cells))


if __name__ == "__main__":
    main()
