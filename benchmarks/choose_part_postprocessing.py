"""Choose the part post-processing of :func:`zptlib.fitting.shape_fit.predict_parts` on a validation set.

Usage: ``python benchmarks/choose_part_postprocessing.py [--checkpoint checkpoints/shape.pt]
[--set stylized-val] [--preset full] [--fuse checkpoints/pose_kinematic.pt]``

Fits every character of the set once (:func:`zptlib.fitting.shape_fit.fit_shape_code`), then scores each
combination of smoothing radius (a fraction of the height) and component-vote share (:func:`zptlib.core.mesh.component_vote`)
by vertex part accuracy against the characters' own rigs: the mean over characters and the worst
family mean. The defaults in ``zptlib/fitting/shape_fit.py`` (``PART_SMOOTHING_RADIUS``, ``PART_COMPONENT_VOTE``) are
set from this table on ``stylized-val`` (the training families, another seed), never on a test set.
``--real`` (the default) prints the same grid on the real validation characters (``real-val``, coarse
parts against their own rigs, :mod:`zptlib.evaluation.real_eval`); where the two disagree, real wins.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("WARP_LOG_LEVEL", "error")

RADII = (0.0, 0.01, 0.02, 0.03, 0.05)
VOTES = (2.0, 0.8, 0.65, 0.5)


def main() -> None:
    import numpy as np
    import torch
    from tqdm.auto import tqdm

    from zptlib import REPO_ROOT
    from zptlib.io.datasets import load_character_set
    from zptlib.evaluation.metrics import part_accuracy
    from zptlib.models.shape import load_shape_model
    from zptlib.fitting.shape_fit import PartOptions, fit_shape_code, predict_parts

    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", default=str(REPO_ROOT / "checkpoints" / "shape.pt"))
    ap.add_argument("--set", default="stylized-val")
    ap.add_argument("--preset", default=None, help="fast (default, or $ZPT_PRESET) or full")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--fuse",
        default=None,
        metavar="POSE_CHECKPOINT",
        help="fuse P with this pose module's blend weights (predict_parts(fuse=)); it must read --checkpoint's codes",
    )
    ap.add_argument("--real", action=argparse.BooleanOptionalAction, default=True,
                    help="also report the real validation characters (real-val; real wins where they disagree)")  # fmt: skip
    args = ap.parse_args()
    if args.set.endswith("-test"):
        raise SystemExit(f"{args.set} is a test set: choose post-processing on a validation set")
    torch.set_num_threads(args.threads)
    model, _ = load_shape_model(args.checkpoint)
    fuse = None
    if args.fuse:
        from zptlib.models.pose_deform import load_pose_deform

        fuse, ck = load_pose_deform(args.fuse)
        if (REPO_ROOT / ck["config"]["shape_checkpoint"]).resolve() != Path(args.checkpoint).resolve():
            raise SystemExit(
                f"{args.fuse} reads {ck['config']['shape_checkpoint']}'s codes, not {args.checkpoint}'s"
            )
    chars, _, _ = load_character_set(args.set, args.preset, samples=False)
    fits = [fit_shape_code(model, c, seed=args.seed) for c in tqdm(chars, desc="fit")]
    families = [c.meta.get("style_family", "all") for c in chars]
    print(f"{args.set}: {len(chars)} characters; mean / worst family part accuracy (%)")
    per_family = {}
    print("radius " + " ".join(f"{'off' if v > 1 else f'vote {v}':>14s}" for v in VOTES))
    for s in RADII:
        cells = []
        for v in VOTES:
            acc = np.array(
                [
                    part_accuracy(
                        predict_parts(
                            model, c, f, fuse=fuse, options=PartOptions(smooth_radius=s, component_vote=v)
                        ).labels,
                        c.part_labels(),
                    ).accuracy
                    for c, f in zip(chars, fits)
                ]
            )
            per = {fam: acc[[f == fam for f in families]].mean() for fam in dict.fromkeys(families)}
            per_family[(s, v)] = per
            cells.append(f"{100 * acc.mean():6.1f} / {100 * min(per.values()):5.1f}")
        print(f"{s:6.3f} " + " ".join(f"{c:>14s}" for c in cells))
    print("per family (%):")
    for (s, v), per in per_family.items():
        print(
            f"radius {s:.3f} {'off' if v > 1 else f'vote {v}':>9s}: "
            + ", ".join(f"{k} {100 * a:.1f}" for k, a in per.items())
        )
    if args.real:
        # The same grid on real characters (coarse parts against their own rigs): where it disagrees
        # with the synthetic one, the real validation split decides.
        from zptlib.evaluation.real_eval import parts_report, validation_targets

        targets = validation_targets(args.preset)
        rfits = [fit_shape_code(model, t, seed=args.seed) for t in tqdm(targets, desc="fit real-val")]
        acc = {
            f"radius {s:.3f} {'off' if v > 1 else f'vote {v}'}": [
                t.accuracy(
                    predict_parts(
                        model, t, f, fuse=fuse, options=PartOptions(smooth_radius=s, component_vote=v)
                    ).labels
                )
                for t, f in zip(targets, rfits)
            ]
            for s in RADII
            for v in VOTES
        }
        print(f"real-val ({len(targets)} bipeds and creatures): coarse part accuracy")
        print(parts_report(acc, targets))


if __name__ == "__main__":
    main()
