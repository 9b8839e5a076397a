"""Choose the part head and its fusion weight on the real validation characters (issue (X)).

Usage: ``python benchmarks/choose_part_head.py [CHECKPOINT ...] [--preset fast] [--weights 0 0.25 0.35 0.5]``

Every checkpoint given (default: ``checkpoints/shape.pt``) must share the committed module's ``F`` and
``O`` (a part-head fine-tune, :mod:`zptlib.train.train_parts`, changes ``P`` alone), so each real-val
character is fitted once, with the committed module, and every head labels the same fit. For each
head and each fusion weight ``w`` (:class:`zptlib.fitting.shape_fit.PartOptions` ``fuse_weight``:
``p ~ P^(1-w) q^w`` with ``q`` the committed pose module's blend weights; 0 is ``P`` alone), it prints
the coarse part accuracy against each character's own rig per class (:mod:`zptlib.evaluation.real_eval`),
the stylized characters outside the chibi family apart (real-train holds four of Kenney's minis, so
real-val's six minis flatter a head trained with them), and the rule's score: the smallest margin of
the stylized and realistic classes to the issue's targets (85 % and 90 %). The weight with the largest
score is the one committed (``PART_FUSE_WEIGHT``). Never run on ``real-test``.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("WARP_LOG_LEVEL", "error")

#: The issue's targets per class (coarse part accuracy, %), which the rule's margins are taken to.
TARGETS = {"stylized": 85.0, "realistic": 90.0}


def main() -> None:
    import numpy as np
    import torch
    from tqdm.auto import tqdm

    from zptlib import REPO_ROOT
    from zptlib.evaluation.real_eval import validation_targets
    from zptlib.fitting.shape_fit import PartOptions, fit_key, fit_shape_code, predict_parts
    from zptlib.models.deform_mesh import blend_part_probabilities
    from zptlib.models.fitted_character import FittedCharacter
    from zptlib.models.pose_deform import load_pose_deform
    from zptlib.models.shape import load_shape_model

    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoints", nargs="*", default=[str(REPO_ROOT / "checkpoints" / "shape.pt")])
    ap.add_argument("--preset", default=None, help="fast (default, or $ZPT_PRESET) or full")
    ap.add_argument("--weights", type=float, nargs="+", default=[0.0, 0.25, 0.35, 0.5])
    ap.add_argument("--pose", default=str(REPO_ROOT / "checkpoints" / "pose_kinematic.pt"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    base, _ = load_shape_model(REPO_ROOT / "checkpoints" / "shape.pt")
    pose, _ = load_pose_deform(args.pose)
    targets = validation_targets(args.preset, "val")
    fits = [fit_shape_code(base, t, seed=args.seed) for t in tqdm(targets, desc="fit real-val")]
    q = [
        blend_part_probabilities(
            pose,
            FittedCharacter(t.vertices, t.faces, f.code, local=f.local, height=f.height),
            shape_model=base,
        )
        for t, f in zip(targets, fits)
    ]
    classes = list(dict.fromkeys(t.cls for t in targets))
    groups = {c: [t.cls == c for t in targets] for c in classes}
    groups["stylized, not chibi"] = [t.cls == "stylized" and t.family != "chibi" for t in targets]
    print(
        f"real-val: {len(targets)} characters; coarse part accuracy (%) per class; score = min margin to {TARGETS}"
    )
    print(f"{'head':>28} {'w':>5}  " + "  ".join(f"{g:>19}" for g in groups) + f"  {'score':>6}")
    best = None
    for path in args.checkpoints:
        model, _ = load_shape_model(path)
        if fit_key(model) != fit_key(base):
            raise SystemExit(
                f"{path}: its F/O differ from checkpoints/shape.pt's (not a part-head fine-tune)"
            )
        for w in args.weights:
            opts = PartOptions(fuse_weight=w)
            acc = np.array(
                [
                    t.accuracy(predict_parts(model, t, f, fuse=qi if w > 0 else None, options=opts).labels)
                    for t, f, qi in zip(targets, fits, q)
                ]
            )
            per = {g: 100 * acc[np.array(m)].mean() if any(m) else float("nan") for g, m in groups.items()}
            score = min(per[c] - tgt for c, tgt in TARGETS.items() if c in per)
            print(f"{os.path.basename(path):>28} {w:5.2f}  " + "  ".join(f"{per[g]:18.1f}%" for g in groups)
                  + f"  {score:6.1f}")  # fmt: skip
            if best is None or score > best[0]:
                best = (score, path, w)
    print(f"chosen: {best[1]} with fuse_weight {best[2]} (score {best[0]:.1f})")


if __name__ == "__main__":
    main()
