"""Timings of the pose prior on this CPU: checkpoint load, encode/decode, sampling, code fitting.

Usage: ``python benchmarks/bench_pose_prior.py [--threads 1]``. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import time

import torch


def _best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from data_gen import motions
    from zptlib.core import pose
    from zptlib.core.body import average_human
    from zptlib.fitting.pose_fit import PoseCodeFitConfig, fit_pose_code
    from zptlib.models.pose_prior import CHECKPOINT, _load_cached, load_pose_prior

    rows = [("load checkpoint (cold)", _best_of(lambda: _load_cached.__wrapped__(str(CHECKPOINT))))]
    prior = load_pose_prior()
    p = pose.sample_poses(1000, seed=0)
    z = prior.encode(p)
    rows.append(("encode 1,000 poses", _best_of(lambda: prior.encode(p))))
    rows.append(("decode 1,000 codes", _best_of(lambda: prior.decode(z))))
    rows.append(("sample 1,000 poses", _best_of(lambda: prior.sample(1000, seed=0))))
    human = average_human()
    clip = motions.test_motion("walk")
    posed = pose.pose_character(human, clip.poses, clip.transl)
    pj, pv = posed.joints.numpy(), posed.vertices.numpy()
    fit_pose_code(
        pj, pv, model=prior, avatar=human, config=PoseCodeFitConfig(iterations=1)
    )  # warm the LBS-inverse cache
    n = len(clip.poses)
    t_joints = _best_of(lambda: fit_pose_code(pj, model=prior), 2)
    t_mesh = _best_of(lambda: fit_pose_code(pj, pv, model=prior, avatar=human), 2)
    rows += [
        (f"fit_pose_code, joints only, {n} frames", t_joints),
        (f"fit_pose_code, posed mesh, {n} frames", t_mesh),
    ]
    print(f"| pose prior ({args.threads} thread(s)) | seconds |\n|---|---|")
    for name, t in rows:
        print(f"| {name} | {t:.3f} |")


if __name__ == "__main__":
    main()
