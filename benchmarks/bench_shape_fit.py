"""Shape-code fitting of unseen characters: time per character and IoU of the reconstruction.

Usage: ``python benchmarks/bench_shape_fit.py [--checkpoint checkpoints/shape.pt] [--set stylized-test]
[--preset fast] [--limit 4] [--threads 1] [--points-per-iteration N [N ...]] [--max-iterations N] [--patience N]
[--schedule plateau|cosine] [--average-last N] [--against N [N ...]]``

For each character of the set, :func:`zptlib.evaluation.evaluate.evaluate_characters` (the loop the result
tables use): :func:`zptlib.fitting.shape_fit.fit_shape_code` (decoder frozen, code from the mean training
code, occupancy samples computed inside the timed call), then the volumetric IoU on 100,000 uniform
points in the padded bounding box and the part accuracy against the character's own rig. Prints one line per character, the median / max fit time against the target (median <= 2 s on
one thread), the IoU against its target (>= 0.85) and the part accuracy. The fit settings can be
varied to choose them (on ``stylized-val``, not on a test set); ``--against N [N ...]`` times a second
setting in alternation with the first, character by character, so that the comparison does not
depend on how busy the machine was during each run.
The paper: 2.35 s for the samples plus 3.41 s for 2,000 iterations on an RTX 3060.
"""

from __future__ import annotations

import argparse
import os
import statistics

os.environ.setdefault("WARP_LOG_LEVEL", "error")


def main() -> None:
    import torch

    from zptlib import REPO_ROOT
    from zptlib.io.datasets import load_character_set
    from zptlib.evaluation.evaluate import evaluate_characters
    from zptlib.models.shape import load_shape_model
    from zptlib.fitting.shape_fit import ShapeFitConfig, fit_shape_code

    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", default=str(REPO_ROOT / "checkpoints" / "shape.pt"))
    ap.add_argument("--set", default="stylized-test")
    ap.add_argument("--preset", default=None, help="fast (default, or $ZPT_PRESET) or full")
    ap.add_argument("--limit", type=int, default=0, help="first N characters only (0 = all)")
    ap.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (2 oversubscribe a shared machine: 5-10x slower)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--points-per-iteration",
        type=int,
        nargs="+",
        default=None,
        help="fit_shape_code setting (default: its own); several sizes: a batch grown at each plateau",
    )
    ap.add_argument(
        "--max-iterations", type=int, default=None, help="fit_shape_code setting (default: its own)"
    )
    ap.add_argument("--patience", type=int, default=None, help="fit_shape_code setting (default: its own)")
    ap.add_argument("--schedule", choices=("plateau", "cosine"), default=None, help="fit_shape_code setting")
    ap.add_argument(
        "--average-last", type=int, default=None, help="fit_shape_code setting (default: its own)"
    )
    ap.add_argument(
        "--against",
        type=int,
        nargs="+",
        default=None,
        metavar="N",
        help="also time fits with this points_per_iteration (schedule), alternating with the fit "
        "above character by character: a machine whose speed drifts slows both alike",
    )
    args = ap.parse_args()
    keys = ("points_per_iteration", "max_iterations", "patience", "schedule", "average_last")
    fit_kw = {k: getattr(args, k) for k in keys if getattr(args, k) is not None}
    if "points_per_iteration" in fit_kw:
        fit_kw["points_per_iteration"] = tuple(fit_kw["points_per_iteration"])
    torch.set_num_threads(args.threads)

    model, ckpt = load_shape_model(args.checkpoint)
    chars, _, _ = load_character_set(args.set, args.preset, samples=False)
    if args.limit:
        chars = chars[: args.limit]
    fit_shape_code(
        model, chars[0], ShapeFitConfig(max_iterations=3), seed=args.seed
    )  # warm-up (library loads)
    print(
        f"checkpoint {args.checkpoint} ({ckpt['steps_done']} steps); set {args.set}, {len(chars)} characters"
    )
    rows = evaluate_characters(
        model, chars, seed=args.seed, progress=False, fit_config=ShapeFitConfig(**fit_kw)
    )
    for c, e in zip(chars, rows):
        f = e.fit
        print(f"{c.name:28s} fit {f.seconds:5.2f} s (samples {f.sample_seconds:4.2f} s, "
              f"{f.iterations:3d} it, {f.stopped}), IoU {e.iou:.3f}, parts {100 * e.part_accuracy:.1f}%")  # fmt: skip
    times, ious = [e.fit_seconds for e in rows], [e.iou for e in rows]
    med = statistics.median(times)
    print(
        f"fit time: median {med:.2f} s (target <= 2 s: {'met' if med <= 2 else 'NOT met'}), max {max(times):.2f} s"
    )
    print(f"IoU: mean {statistics.mean(ious):.3f}, min {min(ious):.3f} (target >= 0.85: "
          f"{'met' if statistics.mean(ious) >= 0.85 else 'NOT met'})")  # fmt: skip
    accs = [e.part_accuracy for e in rows]
    print(f"part accuracy: mean {100 * statistics.mean(accs):.1f}%, min {100 * min(accs):.1f}%")
    if args.against:
        other = dict(fit_kw, points_per_iteration=tuple(args.against))
        pairs = []
        for c in chars:  # alternate: each pair of fits sees the same machine
            a = fit_shape_code(model, c, ShapeFitConfig(**fit_kw), seed=args.seed)
            b = fit_shape_code(model, c, ShapeFitConfig(**other), seed=args.seed)
            pairs.append((a.seconds, b.seconds, a.iterations, b.iterations))
        ta, tb, ia, ib = zip(*pairs)
        print(f"interleaved: median {statistics.median(ta):.2f} s ({sum(ia) / len(ia):.0f} it) with "
              f"{fit_kw.get('points_per_iteration', 'the default')}, {statistics.median(tb):.2f} s "
              f"({sum(ib) / len(ib):.0f} it) with {other['points_per_iteration']}")  # fmt: skip


if __name__ == "__main__":
    main()
