"""A whole ``zpt transfer`` as a user runs it, each in a fresh interpreter: where the time goes, by stage.

Usage: ``python benchmarks/bench_transfer.py [--target FILE] [--motion walk] [--frames 0:30] [--repeats 1]
[--against DIR] [--first-use] [--keep DIR]``

The character (default): the committed ``data_gen/real_assets/files/m2m_human_sintel.glb`` (25,413
vertices), welded and decimated to about 16,000 vertices and written as a plain GLB (no rig), built once
into the work directory. Each run is ``zpt transfer CHARACTER --motion walk --frames 0:30 --out DIR
--quiet --force`` (the committed defaults: TTT on, per-frame OBJs and the GLB written) in a new process with
one torch thread:

- **cold**: a new cache directory (``$ZPT_CACHE_DIR`` and ``$ZPT_CACHE``) holding only this machine's
  average human (``--first-use``: nothing, the body is built too): the character's and the driving
  avatar's shape codes and the clip's pose codes are fitted;
- **warm**: the same command again with that cache (all three read, not fitted);
- **warm, other clip**: the cached character with another clip (``--other-motion``, default ``run``):
  its pose codes are fitted.

The stages come from the pipeline's own :mod:`zptlib.core.timing` marks (read in the child through a
:func:`~zptlib.core.timing.recording` around :func:`zptlib.pipeline.cli.main`); every first-time module
import, wherever it happens, is booked to "import" (the child times each outermost import statement
through ``builtins.__import__``), so the other stages are work only. "interpreter start" is the wall
time from the process's launch to the child's first line, "interpreter exit" from the command's return
to the process's end (Python's teardown: with torch loaded, about a second); "other" what no stage
claims (argument parsing, root motion, the return to the user's frame).
Printed per run: seconds and share of each stage; with ``--repeats`` the medians (which need not add up
to the median total). Targets (issue (P)): warm <= 5 s, cold <= 20 s end to end.

``--against DIR`` runs a second copy of the kit (``DIR/zptlib``, e.g. the code before a change, with
``DIR/checkpoints`` and ``DIR/data`` linked to this repository's) in alternation with this one, run by
run (which goes first swapped every repeat), so the before/after ratio does not depend on how busy the
machine was; it then checks that both wrote the same files byte for byte (``transfer.json`` compared
without its timings and cache keys).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SOURCE_ASSET = REPO / "data_gen" / "real_assets" / "files" / "m2m_human_sintel.glb"
TARGET_VERTICES = 16_000
WARM_TARGET_S, COLD_TARGET_S = 5.0, 20.0

#: The stages in the pipeline's order (zptlib.core.timing names); any other recorded name is shown too.
STAGES = ("interpreter start", "import", "model loading", "average human", "pose source", "mesh reading",
          "preparation", "shape fit", "parts", "driving avatar fit", "TTT", "deform", "rig", "writing outputs",
          "interpreter exit")  # fmt: skip


def _child(record: str, argv: list[str]) -> int:
    """Run ``zpt ARGV`` in this (fresh) process inside a timing recording; write it to ``record``."""
    import builtins
    import threading

    started, started_epoch = time.perf_counter(), time.time()
    from zptlib.core import timing

    original = builtins.__import__
    local = threading.local()

    def timed_import(*args, **kwargs):
        # Only the outermost import statement is timed: the modules it pulls in are part of it.
        if getattr(local, "depth", 0):
            return original(*args, **kwargs)
        local.depth = 1
        try:
            with timing.stage("import"):
                return original(*args, **kwargs)
        finally:
            local.depth = 0

    with timing.recording() as times:
        builtins.__import__ = timed_import
        try:
            from zptlib.pipeline import cli

            status = cli.main(argv)
            import gc

            gc.freeze()  # as the zpt script does after main (cli.run): no last collection at exit
        finally:
            builtins.__import__ = original
    wall = time.perf_counter() - started
    rec = {"status": status, "wall": wall, "times": times, "started": started_epoch, "ended": time.time()}
    Path(record).write_text(json.dumps(rec))
    return status


def build_character(work: Path) -> Path:
    """The ~16k-vertex GLB made from :data:`SOURCE_ASSET` (welded, decimated; deterministic), built once."""
    path = work / f"sintel_{TARGET_VERTICES // 1000}k.glb"
    if path.exists():
        return path
    import fast_simplification
    import trimesh

    from zptlib.io import meshio

    m = meshio.load_mesh(SOURCE_ASSET)
    welded = meshio.prepare_for_fit(m.vertices, m.faces)
    # A closed triangle mesh has about twice as many faces as vertices.
    keep = 2 * TARGET_VERTICES / len(welded.faces)
    v, f = fast_simplification.simplify(welded.vertices, welded.faces, target_reduction=1 - keep)
    work.mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(v, f, process=False).export(path)
    return path


def _body_cache_files() -> list[Path]:
    """The average human's cache file of this machine (built here if missing), for the cold runs."""
    from zptlib.core import body

    body.average_human()
    path = body.average_human_cache_path()
    return [path] if path.exists() else []


def run_once(tree: Path, target: Path, motion: str, frames: str, out: Path, cache: Path) -> dict:
    """One ``zpt transfer`` in a new process on the kit at ``tree``: its stage record and wall time."""
    # Both cache variables: a kit that reads only $ZPT_CACHE for shape codes (before issue (P)) is cold too.
    env = dict(os.environ, ZPT_CACHE=str(cache))
    env.update(ZPT_CACHE_DIR=str(cache), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", WARP_LOG_LEVEL="error",
               PYTHONPATH=str(tree) + os.pathsep + env.get("PYTHONPATH", ""))  # fmt: skip
    record = out.with_name(out.name + ".timing.json")
    argv = [
        "transfer",
        str(target),
        "--motion",
        motion,
        "--frames",
        frames,
        "--out",
        str(out),
        "--quiet",
        "--force",
    ]
    t0, t0_epoch = time.perf_counter(), time.time()
    run = subprocess.run([sys.executable, __file__, "--child", str(record), "--", *argv], env=env, cwd=tree,
                         capture_output=True, text=True)  # fmt: skip
    wall, t1_epoch = time.perf_counter() - t0, time.time()
    if run.returncode != 0:
        raise RuntimeError(f"zpt transfer failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
    rec = json.loads(record.read_text())
    times = dict(rec["times"])
    # The system clock is shared with the child: its start and its end split the time outside _child.
    times["interpreter start"] = max(0.0, rec["started"] - t0_epoch)
    times["interpreter exit"] = max(0.0, t1_epoch - rec["ended"])
    times["other"] = max(0.0, wall - sum(times.values()))
    return {"wall": wall, "times": times}


def _comparable(path: Path) -> bytes:
    """A written file's bytes; ``transfer.json`` without what differs between two runs of one command
    (its timings, the cache key in a note)."""
    if path.name != "transfer.json":
        return path.read_bytes()
    d = json.loads(path.read_text())
    d.pop("timings_s", None)
    d["notes"] = [re.sub(r"\([0-9a-f]{32}\)", "(key)", n) for n in d.get("notes", [])]
    return json.dumps(d, sort_keys=True).encode()


def same_outputs(a: Path, b: Path) -> tuple[bool, str]:
    """Whether two output directories hold the same files with the same bytes."""
    fa = sorted(p.name for p in a.iterdir() if not p.name.endswith(".timing.json"))
    fb = sorted(p.name for p in b.iterdir() if not p.name.endswith(".timing.json"))
    if fa != fb:
        return False, f"different files: {sorted(set(fa) ^ set(fb))[:5]}"
    diff = [n for n in fa if _comparable(a / n) != _comparable(b / n)]
    return not diff, (
        f"{len(diff)} of {len(fa)} files differ, e.g. {diff[0]}" if diff else f"{len(fa)} files"
    )


def _table(results: dict[str, list[dict]]) -> str:
    """Stage seconds and shares of each labelled set of runs, side by side (medians over repeats)."""
    labels = list(results)
    names = [s for s in STAGES if any(s in r["times"] for rs in results.values() for r in rs)]
    names += sorted({k for rs in results.values() for r in rs for k in r["times"]} - set(names) - {"other"})
    names.append("other")
    med = {
        lb: {n: statistics.median(r["times"].get(n, 0.0) for r in rs) for n in names}
        for lb, rs in results.items()
    }
    wall = {lb: statistics.median(r["wall"] for r in rs) for lb, rs in results.items()}
    head = f"{'stage':<20}" + "".join(f"{lb:>22}" for lb in labels)
    lines = [head, f"{'':<20}" + "".join(f"{'s':>14}{'share':>8}" for _ in labels)]
    for n in names:
        lines.append(
            f"{n:<20}" + "".join(f"{med[lb][n]:14.2f}{100 * med[lb][n] / wall[lb]:7.1f}%" for lb in labels)
        )
    lines.append(f"{'total (wall)':<20}" + "".join(f"{wall[lb]:14.2f}{'':>8}" for lb in labels))
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--target", type=Path, help="the character file (default: the ~16k-vertex GLB built here)")
    p.add_argument("--motion", default="walk")
    p.add_argument(
        "--other-motion", default="run", help="the clip of the 'warm, other clip' run ('' skips it)"
    )
    p.add_argument("--frames", default="0:30")
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument(
        "--against", type=Path, help="a second copy of the kit (DIR/zptlib) to time in alternation"
    )
    p.add_argument("--first-use", action="store_true", help="cold runs without the cached average human")
    p.add_argument("--keep", type=Path, help="work directory to keep (default: a temporary one, removed)")
    args = p.parse_args()

    import tempfile

    work = args.keep or Path(tempfile.mkdtemp(prefix="zpt-bench-transfer-"))
    work.mkdir(parents=True, exist_ok=True)
    target = (args.target or build_character(work)).resolve()
    trees = {"this": REPO} | ({"against": args.against.resolve()} if args.against else {})
    bodies = [] if args.first_use else _body_cache_files()
    runs = [("cold", args.motion), ("warm", args.motion)] + ([("warm, other clip", args.other_motion)]
                                                               if args.other_motion else [])  # fmt: skip
    results: dict[str, dict[str, list[dict]]] = {kind: {t: [] for t in trees} for kind, _ in runs}
    outs: dict[tuple[str, str], Path] = {}
    print(f"zpt transfer {target.name} --motion {args.motion} --frames {args.frames}, one torch thread; "
          f"trees: " + ", ".join(f"{k} = {v}" for k, v in trees.items()), flush=True)  # fmt: skip
    for rep in range(args.repeats):
        caches = {}
        for t, tree in trees.items():
            caches[t] = work / f"cache-{t}-{rep}"
            shutil.rmtree(caches[t], ignore_errors=True)
            for f in bodies:
                (caches[t] / "bodies").mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, caches[t] / "bodies" / f.name)
        # Both trees' cold runs, then both warm ones, the tree that goes first swapped every repeat.
        order = list(trees.items())[:: -1 if rep % 2 else 1]
        for kind, motion in runs:
            for t, tree in order:
                out = work / f"out-{t}-{kind.replace(', ', '-').replace(' ', '-')}"
                r = run_once(tree, target, motion, args.frames, out, caches[t])
                results[kind][t].append(r)
                outs[(kind, t)] = out
                print(f"  repeat {rep + 1}: {kind:<17} {t:<8} {r['wall']:6.2f} s", flush=True)
    from zptlib.io import meshio

    n = len(meshio.load_mesh(target).vertices)
    print(f"\n{target.name}: {n} vertices; {args.frames} of {args.motion}")
    for kind, _ in runs:
        print(f"\n{kind}\n{_table(results[kind])}")
    for kind, _ in runs:
        goal = COLD_TARGET_S if kind == "cold" else WARM_TARGET_S
        for t in trees:
            w = statistics.median(r["wall"] for r in results[kind][t])
            verdict = "met" if w <= goal else f"missed by {w - goal:.1f} s"
            print(f"{kind:<17} {t:<8} {w:6.2f} s, target <= {goal:.0f} s: {verdict}")
    if args.against:
        for kind, _ in runs:
            ok, what = same_outputs(outs[(kind, "this")], outs[(kind, "against")])
            print(f"outputs of {kind}: {'identical' if ok else 'DIFFERENT'} ({what})")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        sys.exit(_child(sys.argv[2], sys.argv[sys.argv.index("--") + 1 :]))
    main()
