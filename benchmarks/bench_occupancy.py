"""Occupancy labels for 10,000 query points on an Anny mesh: winding numbers vs trimesh.contains.

Usage: ``python benchmarks/bench_occupancy.py [--points 10000] [--repeats 5]``

Prints the median time of ``zptlib.core.sampling.occupancy`` (libigl fast winding numbers), the time of
``trimesh.Trimesh.contains`` (ray tests) on the same points in the same run, their ratio and their
agreement. The paper needed 2.35 s for 10,000 points with virtual laser scans on a laptop GPU.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("WARP_LOG_LEVEL", "error")


def main() -> None:
    import trimesh

    from zptlib.core.body import average_human
    from zptlib.core.sampling import occupancy, sample_occupancy_queries

    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    body = average_human()
    q = sample_occupancy_queries(body.vertices, body.faces, args.points, seed=0)
    occupancy(body.vertices, body.faces, q[:100])  # warm-up (library load)
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        ours = occupancy(body.vertices, body.faces, q)
        times.append(time.perf_counter() - t)
    t_ours = statistics.median(times)
    mesh = trimesh.Trimesh(body.vertices, body.faces, process=False)
    t = time.perf_counter()
    ref = mesh.contains(q)
    t_ref = time.perf_counter() - t
    print(f"mesh: Anny average human, {len(body.vertices)} vertices, {len(body.faces)} faces")
    print(f"points: {args.points} (80% near-surface shells, 20% uniform in the padded box)")
    print(f"winding numbers (libigl fast_winding_number): {t_ours:.3f} s (median of {args.repeats})")
    print(f"trimesh.Trimesh.contains:                     {t_ref:.3f} s")
    print(f"speed-up: {t_ref / t_ours:.0f}x; agreement: {100 * (ours == ref).mean():.2f}%")
    print(f"target <= 0.2 s: {'met' if t_ours <= 0.2 else 'NOT met'}")


if __name__ == "__main__":
    main()
