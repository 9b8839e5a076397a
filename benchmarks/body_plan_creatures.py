"""Measure :func:`zptlib.pipeline.body_plan.detect_body_plan` on two-legged creatures, humans and quadrupeds.

Prints, per character and orientation, the kind found, whether the detected up and forward (the head
direction, for creatures and quadrupeds) are within 20 degrees of the truth, and the creature cues of
the two-legged stance nearest the true up; then a summary per group. Groups:

- ``syn-creature``: :func:`data_gen.creatures.make_creature` (canonical: y up, head +z), every family,
  seeds 0..N-1 of the train and test splits, each in two random rotations, one of them in centimetres;
- ``humans``, ``stylized-val``: the synthetic character sets (y up, facing +z), one random rotation each;
- ``quadruped-val``: synthetic quadrupeds (y up, head +z), one random rotation each;
- ``real-val``, ``real-train``: the real sets' rest meshes in the file frame (their ``up`` and ``forward``
  axes) and in one random rotation, grouped by class (realistic, stylized, creature, quadruped).

Never ``real-test``. Usage::

    OMP_NUM_THREADS=1 python benchmarks/body_plan_creatures.py [--seeds 4] [--groups syn-creature,real-val]
"""

from __future__ import annotations

import argparse
import glob
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from zptlib.io import meshio  # noqa: E402
from zptlib.pipeline import body_plan as bp  # noqa: E402

GROUPS = ("syn-creature", "humans", "stylized-val", "quadruped-val", "real-val", "real-train")
AXES = {
    "+x": [1, 0, 0],
    "-x": [-1, 0, 0],
    "+y": [0, 1, 0],
    "-y": [0, -1, 0],
    "+z": [0, 0, 1],
    "-z": [0, 0, -1],
}
MAX_ERR_DEG = 20.0


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(float(np.dot(a, b)), -1.0, 1.0))))


def _cues_at(v: np.ndarray, f: np.ndarray, up: np.ndarray) -> dict | None:
    """The creature cues of the stance on the true up (unscreened), as detect_body_plan measures them."""
    p = meshio.surface_samples(v, f, bp.N_SAMPLES, 0)
    _, _, ext = bp._principal(p)
    return bp._creature_cues(p - p.mean(0), float(ext[0]), up, screen=False)


def items(groups: list[str], seeds: int):
    """(group, name, expected kind, vertices, faces, true up, true forward or None, scale) in canonical axes."""
    if "syn-creature" in groups:
        from data_gen.creatures import FAMILIES, make_creature

        for fam in FAMILIES:
            for split in ("train", "test"):
                for seed in range(seeds):
                    c = make_creature(fam, seed, split)
                    for k in range(2):
                        yield ("syn-creature", f"{fam}-{split}-{seed}/r{k}", "creature", c.vertices, c.faces,
                               [0, 1, 0], [0, 0, 1], 100.0 if k else 1.0)  # fmt: skip
    from zptlib.core.character import Character

    for g, kind in (("humans", "biped"), ("stylized-val", "biped"), ("quadruped-val", "quadruped")):
        if g in groups:
            for path in sorted(glob.glob(str(ROOT / f"data/full/{g}/characters/*.npz"))):
                c = Character.load(path)
                fwd = [0, 0, 1] if kind == "quadruped" else None
                yield g, Path(path).stem, kind, c.vertices, c.faces, [0, 1, 0], fwd, 1.0
    for split in ("real-val", "real-train"):
        if split not in groups:
            continue
        for r in json.loads((ROOT / f"data/full/{split}/characters.json").read_text()):
            a = np.load(ROOT / f"data/full/{split}/{r['id']}.npz")
            cls = r["class"]
            kind = {"quadruped": "quadruped", "creature": "creature"}.get(cls, "biped")
            if r["id"] in ("gdq_beetlebot", "godot_platformer_enemy", "minetest_spider"):
                kind = "any"  # multi-legged or robot enemies: reported, not scored
            fwd = AXES[str(a["forward"])] if kind in ("quadruped", "creature") else None
            yield f"{split}-{cls}", r["id"], kind, a["rest"], a["faces"], AXES[str(a["up"])], fwd, 1.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4, help="synthetic creatures per family and split")
    ap.add_argument("--groups", default=",".join(GROUPS))
    ap.add_argument("--seed", type=int, default=0, help="seed of the random rotations")
    args = ap.parse_args(argv)
    groups = args.groups.split(",")
    rng = np.random.default_rng(args.seed)
    tally: dict[str, list[int]] = defaultdict(lambda: [0, 0, 0, 0, 0])  # n, kind ok, up ok, fwd ok, all ok
    fails = []
    print(
        f"{'group':24s} {'character':34s} {'frame':6s} {'kind':9s} {'want':9s} up_err fwd_err  cues at the true up"
    )
    t0 = time.time()
    for group, name, want, v, f, up0, fwd0, scale in items(groups, args.seeds):
        v = np.asarray(v, np.float64)
        f = np.asarray(f, np.int64)
        frames = [("rot", Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix())]
        if group.startswith("real"):
            frames.insert(0, ("file", np.eye(3)))
        for frame, rot in frames:
            res = bp.detect_body_plan(scale * v @ rot.T, f)
            up_t = rot @ np.asarray(up0, float)
            up_err = _angle(res.up, up_t) if res.up is not None else 180.0
            fwd_err = None
            if fwd0 is not None:
                fwd_t = rot @ np.asarray(fwd0, float)
                fwd_err = _angle(res.forward, fwd_t) if res.forward is not None else 180.0
            cue = _cues_at(scale * v @ rot.T, f, up_t)
            cues = (
                f"spread {cue['spread']:.2f} length {cue['length']:.2f} top {cue['top80']:+.2f}/{cue['top90']:+.2f} "
                f"legs/height {cue['legs'] / cue['height']:.2f} sole {cue['sole']:.2f}"
                if cue else "no two-legged stance"
            )  # fmt: skip
            kind_ok = want == "any" or res.kind == want
            up_ok = up_err < MAX_ERR_DEG
            fwd_ok = fwd_err is None or fwd_err < MAX_ERR_DEG
            t = tally[group]
            t[0] += 1
            t[1] += kind_ok
            t[2] += up_ok
            t[3] += fwd_ok
            t[4] += kind_ok and up_ok and fwd_ok
            if not (kind_ok and up_ok and fwd_ok):
                fails.append((group, name, frame, res.kind, res.reasons[-1] if res.reasons else ""))
            fe = f"{fwd_err:6.1f}" if fwd_err is not None else "     -"
            print(
                f"{group:24s} {name:34s} {frame:6s} {res.kind:9s} {want:9s} {up_err:6.1f} {fe}  {cues}",
                flush=True,
            )
    print(
        f"\n{len(sum(([k] * v[0] for k, v in tally.items()), []))} detections in {time.time() - t0:.0f} s\n"
    )
    print(f"{'group':24s} {'n':>4s} {'kind':>7s} {'up':>7s} {'forward':>8s} {'all':>7s}")
    for g, (n, k, u, fw, a) in tally.items():
        print(f"{g:24s} {n:4d} {k / n:7.0%} {u / n:7.0%} {fw / n:8.0%} {a / n:7.0%}")
    if fails:
        print("\nwrong:")
        for g, name, frame, kind, why in fails:
            print(f"  {g} {name} ({frame}): {kind}: {why}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
