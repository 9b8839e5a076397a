"""Choose between quadruped (shape, pose) module pairs on a validation set: PMD / ELS of ours.

Usage: ``python benchmarks/choose_quadruped_modules.py [--preset full] [--set quadruped-val]
[--pairs NAME=SHAPE.pt,POSE.pt ...] [--poses 16] [--threads 1] [--seed 0]``

Every animal of the set (``quadruped-val``: the training families, another seed; never the hippos)
is posed by its own rig in ``--poses`` poses decoded from quadruped pose-prior draws of a seed no
training used, the average quadruped in the same poses drives the pose-code fit and test-time
training, and each pair of modules is evaluated as Tab. 3 evaluates the hippos
(:func:`zptlib.evaluation.quadruped_tables.evaluate_quadrupeds`, rows ``ours_no_ttt`` and ``ours``). The
committed pair is chosen from this table; Tab. 3 only reports it.
"""

from __future__ import annotations

import argparse

#: Seed of the validation poses' prior draws (no training run draws with it).
POSE_SEED = 4242


def main() -> None:
    import numpy as np
    import torch

    from zptlib import REPO_ROOT
    from zptlib.pipeline.cli import name_value
    from zptlib.io.datasets import load_character_set
    from zptlib.models.pose_deform import load_pose_deform
    from zptlib.models.pose_prior import load_pose_prior
    from zptlib.core.quadruped import QuadrupedPoses
    from zptlib.evaluation.quadruped_tables import QuadrupedEvalConfig, cached_shape_fits, evaluate_quadrupeds
    from zptlib.models.shape import load_shape_model

    ck = REPO_ROOT / "checkpoints"
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default=None, help="fast (default, or $ZPT_PRESET) or full")
    ap.add_argument("--set", default="quadruped-val")
    ap.add_argument("--pairs", nargs="+", metavar="NAME=SHAPE.pt,POSE.pt", type=name_value,
                    default=[("committed", f"{ck / 'shape_quadruped_stylized.pt'},{ck / 'pose_kinematic_quadruped.pt'}")])  # fmt: skip
    ap.add_argument("--poses", type=int, default=16)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--real", action=argparse.BooleanOptionalAction, default=True,
                    help="also report the real validation characters (real-val; real wins where they disagree)")  # fmt: skip
    args = ap.parse_args()
    if args.set == "hippo-test" or args.set.endswith("-test"):
        raise SystemExit(f"{args.set} is a test set: choose on a validation set")
    if args.poses < 1:
        ap.error("--poses must be >= 1")
    pairs = {}
    for name, paths in args.pairs:
        shape, comma, pose = paths.partition(",")
        if not (comma and shape and pose):
            ap.error(f"--pairs takes NAME=SHAPE.pt,POSE.pt, got {name}={paths!r}")
        pairs[name] = (shape, pose)
    torch.set_num_threads(args.threads)

    chars = load_character_set(args.set, args.preset, samples=False).characters
    prior = load_pose_prior(ck / "pose_prior_quadruped.pt")
    g = torch.Generator().manual_seed(POSE_SEED + args.seed)
    with torch.no_grad():
        poses = prior.decode(torch.randn(args.poses, prior.cfg.latent_dim, generator=g)).numpy()
    poses = QuadrupedPoses(poses.astype(np.float32), np.array(["sampled"] * len(poses)),
                           np.full(len(poses), -1, dtype=np.int64))  # fmt: skip
    print(f"{args.set} ({len(chars)} animals x {args.poses} prior poses, seed {POSE_SEED + args.seed}): "
          "PMD cm (1 m body length) / ELS")  # fmt: skip
    for name, (shape_path, pose_path) in pairs.items():
        pose_model, pck = load_pose_deform(pose_path)
        shape_model = load_shape_model(shape_path)[0]
        stored = pck["config"]["shape_checkpoint"]
        if (REPO_ROOT / stored).resolve() != (REPO_ROOT / shape_path).resolve():
            print(f"  note: {pose_path} was trained on the codes of {stored}, evaluated with {shape_path}")
        fits = cached_shape_fits(shape_path, chars, seed=args.seed)
        config = QuadrupedEvalConfig(methods=("ours_no_ttt", "ours"), seed=args.seed, set_name=args.set,
                                     progress=True)  # fmt: skip
        ev = evaluate_quadrupeds(chars, poses, pose_model, shape_model, shape_fits=fits, config=config)
        for method, res in ev.results.items():
            pmd = np.mean([r.pmd_cm for r in res])
            els = np.mean([r.els for r in res])
            print(f"{name:>16} {method:>12}: {pmd:6.3f} / {els:.4f}", flush=True)

    if args.real:
        # Real quadrupeds: their parts (coarse, against their own rigs) and their poses, driven by their
        # rig's clips read onto the quadruped skeleton (zptlib.evaluation.real_eval), per pose module.
        from zptlib.evaluation.real_eval import evaluate_real, load_real_set, quadruped_parts_report

        print(
            quadruped_parts_report(
                {name: pose for name, (_, pose) in pairs.items()}, args.preset, seed=args.seed
            )
        )
        animals = [c for c in load_real_set("val", args.preset) if c.skeleton == "quadruped"]
        rows = [(f"{name} {label}", over, pose) for name, (_, pose) in pairs.items()
                for label, over in (("w/o TTT", {"method": "ours", "ttt": False}), ("+ TTT", {"method": "ours"}))]  # fmt: skip
        rows = [("do nothing", None), ("skinning transfer", {"method": "skinning"}), *rows]
        res = evaluate_real(animals, rows=rows, seed=args.seed, progress=False)
        print(f"real-val: {len(animals)} quadrupeds, PMD cm (1 m tall), driven by their rigs' clips")
        for label, *_ in rows:
            vals = [r.pmd[label] for r in res if label in r.pmd]
            per = " ".join(f"{r.id} {r.pmd[label]:.2f}" for r in res if label in r.pmd)
            print(f"{label:>28}: {np.mean(vals):6.2f}   ({per})", flush=True)


if __name__ == "__main__":
    main()
