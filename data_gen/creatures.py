"""Rigged procedural two-legged creatures with tails on :data:`zptlib.core.skeleton.CREATURE`: raptors,
tyrannosaurs, hadrosaurs, ground birds, kangaroos and two-legged dragons (issue (W)).

Built the way :mod:`data_gen.quadrupeds` builds its animals: round cones and ellipsoids per bone,
joined by a smooth minimum, cut flat at the floor, contoured by marching cubes, decimated to at
most :data:`MAX_FACES` faces, and skinned with harmonic weights
(:func:`data_gen.quadrupeds.harmonic_from_owner`). Only the owner of a limb's vertex is decided
differently: creature legs rest bent (knee forward, ankle back), so a leg or arm vertex belongs to
the nearest of its limb's three bone segments, not to a height band.

Frame convention (the quadruped canonical frame, docs/quadrupeds.md)
--------------------------------------------------------------------
Metres, **y up**, the creature **faces +z**, **x = its left**, the **feet on y = 0**, z = 0 halfway
between the rump and the nose, scaled to a **body length of 1 m** (the z extent of the vertices
whose summed tail weight is below 0.5), symmetric about x = 0. Rest pose: standing, legs bent as
a bird's, arms hanging forward (a bird's and a dragon's folded back along the flanks), the tail
held out behind; rest orientations are the identity, so a pose is ``(24, 3)`` axis-angle local
rotations in these axes on ``CREATURE`` (whose ``front_*`` limbs are the arms and ``back_*`` the legs).

Families and parameters
-----------------------
Lengths are fractions of the **trunk length** T (hips to shoulders along the spine) before the
final scaling; angles in degrees, elevations measured from the horizontal. Train ranges (a
``"test"`` split widens each by 10 % of its width on either side):

==============  ============  =============  ============  =============  =============  ============  =========================
parameter       raptor        tyrannosaur    hadrosaur     ground_bird    kangaroo      dragon        meaning
==============  ============  =============  ============  =============  =============  ============  =========================
body_pitch      0 - 10        5 - 15         10 - 22       15 - 30        40 - 60       15 - 30       spine elevation, hips up to shoulders
trunk_depth     0.45 - 0.55   0.6 - 0.75     0.6 - 0.72    0.6 - 0.75     0.45 - 0.55   0.5 - 0.62    chest height
trunk_width     0.35 - 0.45   0.5 - 0.62     0.5 - 0.62    0.5 - 0.65     0.4 - 0.5     0.42 - 0.52   chest width
leg_length      1.0 - 1.3     1.1 - 1.4      1.0 - 1.3     1.2 - 1.6      0.7 - 0.95    0.8 - 1.1     hip height
leg_thickness   0.09 - 0.11   0.14 - 0.18    0.13 - 0.16   0.08 - 0.1     0.12 - 0.15   0.12 - 0.15   thigh radius
thigh_angle     30 - 45       20 - 30        25 - 35       35 - 50       40 - 55       25 - 40       thigh forward of vertical
shin_angle      45 - 60       30 - 40        35 - 50       50 - 65       50 - 65       35 - 50       shin back of vertical
meta_angle      10 - 25       10 - 20        10 - 20       10 - 25       55 - 70       10 - 20       metatarsus forward of vertical
meta_share      0.25 - 0.3    0.22 - 0.27    0.22 - 0.27   0.3 - 0.36    0.3 - 0.36    0.2 - 0.25    metatarsus / leg bones
toe_length      0.18 - 0.24   0.22 - 0.28    0.18 - 0.24   0.22 - 0.3    0.08 - 0.12   0.18 - 0.24   toes along the floor
arm_length      0.5 - 0.7     0.2 - 0.3      0.5 - 0.7     0.45 - 0.6    0.4 - 0.55    0.45 - 0.6    shoulder to finger tips
arm_thickness   0.035 - 0.045 0.04 - 0.05    0.05 - 0.06   0.05 - 0.07   0.04 - 0.05   0.05 - 0.06   upper arm radius
wing_size       0 - 0         0 - 0         0 - 0         0.5 - 0.7     0 - 0         0.6 - 0.9     folded wing length
neck_length     0.4 - 0.55    0.25 - 0.35   0.4 - 0.55    0.5 - 0.8     0.2 - 0.3     0.5 - 0.7     neck_1 to head
neck_thickness  0.1 - 0.13    0.2 - 0.26    0.15 - 0.19   0.1 - 0.14    0.12 - 0.15   0.12 - 0.15   neck base radius
neck_angle      30 - 50       15 - 30       30 - 50       60 - 80       50 - 70       40 - 60       neck elevation
head_size       0.1 - 0.13    0.18 - 0.24   0.12 - 0.15   0.08 - 0.11   0.1 - 0.13    0.11 - 0.14   cranium radius
snout_length    0.2 - 0.3     0.22 - 0.32   0.25 - 0.35   0.1 - 0.18    0.1 - 0.16    0.22 - 0.32   snout past the cranium
muzzle          0.6 - 0.75    0.9 - 1.05    0.8 - 0.95    0.35 - 0.5    0.6 - 0.75    0.7 - 0.85    snout radius factor
head_pitch      0 - 10        5 - 15        10 - 25       20 - 40       20 - 35       0 - 15        face pitched down
crest           0 - 0         0 - 0         0.1 - 0.2     0 - 0         0 - 0         0.08 - 0.14   crest / horn length
ear_size        0 - 0         0 - 0         0 - 0         0 - 0         0.12 - 0.18   0 - 0         ear length
tail_length     1.8 - 2.4     1.5 - 2.0     1.6 - 2.1     0.2 - 0.35    1.1 - 1.5     1.8 - 2.5     tail length
tail_thickness  0.1 - 0.13    0.18 - 0.24   0.16 - 0.2    0.08 - 0.12   0.12 - 0.16   0.11 - 0.14   tail base radius
tail_angle      -5 - 10       -15 - 0       -15 - 0       10 - 30       -40 - -25     -15 - 5       tail elevation
tail_curl       -3 - 5        -3 - 3        -3 - 3        0 - 10        3 - 9         -5 - 10       bend per tail joint
belly           0 - 0.08      0 - 0.1       0.05 - 0.15   0.05 - 0.15   0 - 0.06      0 - 0.08      sag x trunk_depth
==============  ============  =============  ============  =============  =============  ============  =========================
"""

from __future__ import annotations

import numpy as np

from data_gen import quadrupeds as quads
from data_gen.quadrupeds import Ellipsoid, RoundCone
from zptlib.core.character import Character
from zptlib.core.skeleton import CREATURE

SK = CREATURE
J = SK.joint_index
SPLITS = ("train", "test")
FAMILIES = ("raptor", "tyrannosaur", "hadrosaur", "ground_bird", "kangaroo", "dragon")
#: Training creatures per family in :func:`training_shapes` (36 in all, the quadrupeds' count).
TRAINING_COUNTS: dict[str, int] = {f: 6 for f in FAMILIES}
MAX_FACES = quads.MAX_FACES
GRID_STEP = quads.GRID_STEP

PARAMETERS = ("body_pitch", "trunk_depth", "trunk_width", "leg_length", "leg_thickness", "thigh_angle",
         "shin_angle", "meta_angle", "meta_share", "toe_length", "arm_length", "arm_thickness", "wing_size",
         "neck_length", "neck_thickness", "neck_angle", "head_size", "snout_length", "muzzle", "head_pitch",
         "crest", "ear_size", "tail_length", "tail_thickness", "tail_angle", "tail_curl", "belly")  # fmt: skip
_TABLE = {
    "raptor": [(0, 10), (0.45, 0.55), (0.35, 0.45), (1.0, 1.3), (0.09, 0.11), (30, 45), (45, 60), (10, 25),
               (0.25, 0.3), (0.18, 0.24), (0.5, 0.7), (0.035, 0.045), (0, 0), (0.4, 0.55), (0.1, 0.13),
               (30, 50), (0.1, 0.13), (0.2, 0.3), (0.6, 0.75), (0, 10), (0, 0), (0, 0), (1.8, 2.4),
               (0.1, 0.13), (-5, 10), (-3, 5), (0, 0.08)],
    "tyrannosaur": [(5, 15), (0.6, 0.75), (0.5, 0.62), (1.1, 1.4), (0.14, 0.18), (20, 30), (30, 40),
                    (10, 20), (0.22, 0.27), (0.22, 0.28), (0.2, 0.3), (0.04, 0.05), (0, 0), (0.25, 0.35),
                    (0.2, 0.26), (15, 30), (0.18, 0.24), (0.22, 0.32), (0.9, 1.05), (5, 15), (0, 0), (0, 0),
                    (1.5, 2.0), (0.18, 0.24), (-15, 0), (-3, 3), (0, 0.1)],
    "hadrosaur": [(10, 22), (0.6, 0.72), (0.5, 0.62), (1.0, 1.3), (0.13, 0.16), (25, 35), (35, 50), (10, 20),
                  (0.22, 0.27), (0.18, 0.24), (0.5, 0.7), (0.05, 0.06), (0, 0), (0.4, 0.55), (0.15, 0.19),
                  (30, 50), (0.12, 0.15), (0.25, 0.35), (0.8, 0.95), (10, 25), (0.1, 0.2), (0, 0), (1.6, 2.1),
                  (0.16, 0.2), (-15, 0), (-3, 3), (0.05, 0.15)],
    "ground_bird": [(15, 30), (0.6, 0.75), (0.5, 0.65), (1.2, 1.6), (0.08, 0.1), (35, 50), (50, 65),
                    (10, 25), (0.3, 0.36), (0.22, 0.3), (0.45, 0.6), (0.05, 0.07), (0.5, 0.7), (0.5, 0.8),
                    (0.1, 0.14), (60, 80), (0.08, 0.11), (0.1, 0.18), (0.35, 0.5), (20, 40), (0, 0), (0, 0),
                    (0.2, 0.35), (0.08, 0.12), (10, 30), (0, 10), (0.05, 0.15)],
    "kangaroo": [(40, 60), (0.45, 0.55), (0.4, 0.5), (0.7, 0.95), (0.12, 0.15), (40, 55), (50, 65), (55, 70),
                 (0.3, 0.36), (0.08, 0.12), (0.4, 0.55), (0.04, 0.05), (0, 0), (0.2, 0.3), (0.12, 0.15),
                 (50, 70), (0.1, 0.13), (0.1, 0.16), (0.6, 0.75), (20, 35), (0, 0), (0.12, 0.18), (1.1, 1.5),
                 (0.12, 0.16), (-40, -25), (3, 9), (0, 0.06)],
    "dragon": [(15, 30), (0.5, 0.62), (0.42, 0.52), (0.8, 1.1), (0.12, 0.15), (25, 40), (35, 50), (10, 20),
               (0.2, 0.25), (0.18, 0.24), (0.45, 0.6), (0.05, 0.06), (0.6, 0.9), (0.5, 0.7), (0.12, 0.15),
               (40, 60), (0.11, 0.14), (0.22, 0.32), (0.7, 0.85), (0, 15), (0.08, 0.14), (0, 0), (1.8, 2.5),
               (0.11, 0.14), (-15, 5), (-5, 10), (0, 0.08)],
}  # fmt: skip
#: Train parameter ranges (low, high) per family; the module docstring's table.
TRAIN_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    fam: {k: (float(lo), float(hi)) for k, (lo, hi) in zip(PARAMETERS, rows)} for fam, rows in _TABLE.items()
}
#: Parameter ranges per split and family (the test split widens each train range by 10 % a side;
#: a zero range, a feature the family has not, stays zero).
RANGES: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "train": TRAIN_RANGES,
    "test": {f: {k: (r if r == (0.0, 0.0) else quads.widen({k: r})[k]) for k, r in rs.items()}
             for f, rs in TRAIN_RANGES.items()},
}  # fmt: skip
#: Toes per family: three splayed toes, or one long foot (a kangaroo's).
TOES: dict[str, int] = {
    "raptor": 3,
    "tyrannosaur": 3,
    "hadrosaur": 3,
    "ground_bird": 3,
    "kangaroo": 1,
    "dragon": 3,
}
#: Where the arms point at rest: forward and down, or folded back along the flanks (wings).
ARMS_FOLDED: dict[str, bool] = {f: f in ("ground_bird", "dragon") for f in FAMILIES}


def _rng(family: str, split: str, seed: int) -> np.random.Generator:
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    return np.random.default_rng([int(seed), FAMILIES.index(family), SPLITS.index(split), 6053])


def sample_params(family: str, seed: int, split: str = "train") -> dict:
    """Draw the parameters of one creature (every column of the table, plus ``family``, ``split``
    and ``seed``); the family and split are mixed into the seed's stream."""
    rng = _rng(family, split, seed)
    p: dict = {"family": family, "split": split, "seed": int(seed)}
    for k, (lo, hi) in RANGES[split][family].items():
        p[k] = float(rng.uniform(lo, hi))
    return p


def _dir(elev_deg: float, forward: float = 1.0) -> np.ndarray:
    """Unit vector in the sagittal plane at an elevation from the horizontal, pointing +z (or -z)."""
    a = np.radians(elev_deg)
    return np.array([0.0, np.sin(a), forward * np.cos(a)])


def _down(angle_deg: float, forward: float = 1.0) -> np.ndarray:
    """Unit vector pointing down, tilted by ``angle_deg`` towards +z (``forward=1``) or -z."""
    a = np.radians(angle_deg)
    return np.array([0.0, -np.cos(a), forward * np.sin(a)])


def build_rig(p: dict) -> tuple[np.ndarray, list, dict]:
    """Rest joints (24, 3), the primitives, and each limb's bone segments of a creature (trunk
    length 1, hips at z = 0).

    Returns
    -------
    joints (24, 3) float64; primitives (:class:`~data_gen.quadrupeds.RoundCone`, ``Ellipsoid``);
    limbs: ``{(end, side): [(joint, a, b), ...]}`` the three segments of each limb (joint, start,
    end), which decide the owner of a limb's vertex.
    """
    h = GRID_STEP
    fam = p["family"]
    jt = np.zeros((SK.num_joints, 3))
    d, w = p["trunk_depth"], p["trunk_width"]
    sx = w / d
    lt = p["leg_thickness"]
    H = p["leg_length"]
    prims: list = []
    limbs: dict = {}

    # Spine: from the pelvis (over the hips) up to the shoulders at body_pitch.
    us = _dir(p["body_pitch"])
    ns = np.array([0.0, us[2], -us[1]])  # the back's normal (up and backwards)
    pelvis = np.array([0.0, H + 0.12 * d, 0.0])
    for i, name in enumerate(("pelvis", "spine_1", "spine_2", "spine_3")):
        jt[J(name)] = pelvis + (i / 3) * us
    sag = [0.0, 1.0, 0.8, 0.0]
    rad = [0.42 * d, 0.5 * d, 0.5 * d, 0.46 * d]
    axis = [jt[J(n)] - (0.12 * d + 0.5 * p["belly"] * d * s) * ns
            for n, s in zip(("pelvis", "spine_1", "spine_2", "spine_3"), sag)]  # fmt: skip
    rad = [r + 0.5 * p["belly"] * d * s for r, s in zip(rad, sag)]
    for i, name in enumerate(("pelvis", "spine_1", "spine_2")):
        prims.append(RoundCone(tuple(axis[i]), tuple(axis[i + 1]), rad[i], rad[i + 1], J(name), 0.1 * d, sx))
    front = axis[3] + 0.15 * d * us
    prims.append(RoundCone(tuple(axis[3]), tuple(front), rad[3], 0.38 * d, J("spine_3"), 0.1 * d, sx))
    # The rump behind the hips: the pelvis's own piece, into which the tail blends.
    rump = axis[0] - 0.25 * d * us
    prims.append(RoundCone(tuple(axis[0]), tuple(rump), rad[0], 0.36 * d, J("pelvis"), 0.1 * d, sx))
    bottom = min(float(a[1] - r) for a, r in zip(axis, rad))
    if bottom < 4 * h:
        raise ValueError(f"the trunk touches the floor (clearance {bottom:.3f} trunk lengths); "
                         "raise leg_length or lower trunk_depth / belly")  # fmt: skip

    # Neck and head.
    un = _dir(p["neck_angle"])
    nl, nt = p["neck_length"], p["neck_thickness"]
    n1 = jt[J("spine_3")] + 0.12 * us + 0.05 * d * ns
    jt[J("neck_1")] = n1
    jt[J("neck_2")] = n1 + 0.5 * nl * un
    jt[J("head")] = n1 + nl * un
    prims.append(
        RoundCone(tuple(n1 - 0.1 * un), tuple(n1 + 0.5 * nl * un), nt, 0.85 * nt, J("neck_1"), 0.5 * nt)
    )
    prims.append(RoundCone(tuple(n1 + 0.5 * nl * un), tuple(n1 + nl * un), 0.85 * nt, 0.7 * nt, J("neck_2"),
                           0.3 * nt))  # fmt: skip
    hs, mz = p["head_size"], p["muzzle"]
    cran = jt[J("head")] + np.array([0.0, 0.15 * hs, 0.45 * hs])
    prims.append(Ellipsoid(tuple(cran), (0.8 * hs, 0.85 * hs, hs), J("head"), 0.3 * hs))
    hp = np.radians(p["head_pitch"])
    f = np.array([0.0, -np.sin(hp), np.cos(hp)])
    dn = np.array([0.0, -np.cos(hp), -np.sin(hp)])
    s0 = cran + 0.3 * hs * f + 0.1 * hs * dn
    tip = s0 + (0.55 * hs + p["snout_length"]) * f
    r_tip = max(0.42 * hs * mz, 2.5 * h)
    prims.append(RoundCone(tuple(s0), tuple(tip), max(0.62 * hs * mz, r_tip), r_tip, J("head"), 0.3 * hs))
    jaw = cran + 0.5 * hs * dn + 0.1 * hs * f
    jt[J("jaw")] = jaw
    jaw_tip = tip + 0.55 * r_tip * dn - 0.15 * r_tip * f
    r_jaw = max(0.55 * r_tip, 2.5 * h)
    prims.append(RoundCone(tuple(jaw), tuple(jaw_tip), max(0.35 * hs * mz, r_jaw), r_jaw, J("jaw"), 0.1 * hs))
    back_up = -f * np.cos(np.radians(40)) + np.array([0.0, np.sin(np.radians(40)), 0.0])
    if p["crest"] > 0:
        if fam == "hadrosaur":  # one crest on the midline, sweeping back and up
            base = cran + np.array([0.0, 0.6 * hs, 0.0])
            prims.append(RoundCone(tuple(base), tuple(base + (p["crest"] + 0.3 * hs) * back_up), 0.35 * hs,
                                   max(0.15 * hs, 2.5 * h), J("head"), 0.2 * hs))  # fmt: skip
        else:  # two horns
            for sgn in (1.0, -1.0):
                base = cran + np.array([sgn * 0.4 * hs, 0.55 * hs, -0.2 * hs])
                prims.append(RoundCone(tuple(base), tuple(base + (p["crest"] + 0.2 * hs) * back_up), 0.2 * hs,
                                       2.5 * h, J("head"), 0.1 * hs))  # fmt: skip
    if p["ear_size"] > 0:
        for sgn in (1.0, -1.0):
            base = cran + np.array([sgn * 0.4 * hs, 0.6 * hs, -0.2 * hs])
            up = quads.unit([sgn * 0.25, 1.0, -0.3])
            prims.append(RoundCone(tuple(base), tuple(base + (p["ear_size"] + 0.3 * hs) * up),
                                   max(0.3 * p["ear_size"], 2.5 * h), 2.2 * h, J("head"), 0.03))  # fmt: skip

    # Tail: four bones from behind the hips, tapering to a point, bending by tail_curl per joint.
    t1 = pelvis - 0.3 * d * us + 0.05 * d * ns
    jt[J("tail_1")] = t1
    seg = p["tail_length"] / 4
    r_base = p["tail_thickness"]
    pos = t1
    for k in range(4):
        step = seg * _dir(p["tail_angle"] + k * p["tail_curl"], forward=-1.0)
        nxt = pos + step
        if k < 3:
            jt[J(f"tail_{k + 2}")] = nxt
        r0 = max(r_base * (1 - 0.2 * k), 2.5 * h)
        r1 = max(r_base * (1 - 0.2 * (k + 1)), 2.5 * h)
        start = pos - 0.5 * step if k == 0 else pos
        prims.append(RoundCone(tuple(start), tuple(nxt), r0, r1, J(f"tail_{k + 1}"), 0.5 * r0))
        pos = nxt

    # Legs: thigh forward, shin back, metatarsus down to the toes on the floor; the bone lengths
    # are scaled so that the toes rest on y = 0.
    r_toe = max(0.4 * lt, 2.5 * h)
    share_m = p["meta_share"]
    share_t = 0.42 * (1 - share_m)
    share_s = 1 - share_m - share_t
    a_t, a_s, a_m = p["thigh_angle"], p["shin_angle"], p["meta_angle"]
    drop = (
        share_t * np.cos(np.radians(a_t))
        + share_s * np.cos(np.radians(a_s))
        + share_m * np.cos(np.radians(a_m))
    )
    L = (H - r_toe) / drop
    for s, sgn in (("L", 1.0), ("R", -1.0)):
        x = sgn * max(0.5 * w - 0.7 * lt, 1.15 * lt + 2 * h)
        hip = np.array([x, H, 0.0])
        knee = hip + share_t * L * _down(a_t)
        ankle = knee + share_s * L * _down(a_s, forward=-1.0)
        toe0 = ankle + share_m * L * _down(a_m)
        jt[J(f"back_upper.{s}")], jt[J(f"back_lower.{s}")], jt[J(f"back_foot.{s}")] = hip, knee, ankle
        prims.append(RoundCone(tuple(hip + 0.3 * d * ns), tuple(knee), 1.5 * lt, 0.95 * lt, J(f"back_upper.{s}"),
                               0.6 * lt))  # fmt: skip
        prims.append(
            RoundCone(tuple(knee), tuple(ankle), 0.85 * lt, 0.55 * lt, J(f"back_lower.{s}"), 0.4 * lt)
        )
        jf = J(f"back_foot.{s}")
        prims.append(RoundCone(tuple(ankle), tuple(toe0), 0.55 * lt, r_toe, jf, 0.3 * lt))
        tl = p["toe_length"]
        if TOES[fam] == 1:
            end = toe0 + np.array([0.0, 0.0, tl])
            prims.append(RoundCone(tuple(toe0), tuple(end), r_toe, 0.8 * r_toe, jf, 0.3 * lt))
            foot_end = end
        else:
            for k, yaw in enumerate((-25.0, 0.0, 25.0)):
                a = np.radians(sgn * yaw)
                end = toe0 + tl * (1.0 if yaw == 0 else 0.8) * np.array([np.sin(a), 0.0, np.cos(a)])
                prims.append(
                    RoundCone(tuple(toe0), tuple(end), r_toe, max(0.5 * r_toe, 2.5 * h), jf, 0.2 * lt)
                )
            foot_end = toe0 + np.array([0.0, 0.0, tl])
        limbs[("back", s)] = [(J(f"back_upper.{s}"), hip, knee), (J(f"back_lower.{s}"), knee, ankle),
                              (jf, ankle, foot_end)]  # fmt: skip

    # Arms from the shoulders, under the front of the chest.
    at, al = p["arm_thickness"], p["arm_length"]
    folded = ARMS_FOLDED[fam]
    for s, sgn in (("L", 1.0), ("R", -1.0)):
        x = sgn * max(0.5 * w - 0.5 * at, at + 2 * h)
        sh = jt[J("spine_3")] - 0.35 * d * ns + np.array([x, 0.0, 0.0])
        if folded:  # along the flank, backwards, a little down
            d1, d2, d3 = (
                _down(100, forward=-1.0),
                _dir(-5, forward=1.0) * np.array([0, 1, 1]),
                _down(95, -1.0),
            )
            d1 = quads.unit(d1 + np.array([0.0, -0.3, 0.0]))
            d2 = quads.unit(np.array([0.0, -0.1, 1.0]))  # the forearm folds forward again
            d3 = quads.unit(np.array([0.0, -0.15, -1.0]))  # the hand back along the flank
        else:
            d1, d2, d3 = _down(20), _down(60), _down(45)
        elbow = sh + 0.42 * al * d1
        wrist = elbow + 0.36 * al * d2
        tipp = wrist + 0.22 * al * d3
        jt[J(f"front_upper.{s}")], jt[J(f"front_lower.{s}")], jt[J(f"front_foot.{s}")] = sh, elbow, wrist
        prims.append(RoundCone(tuple(sh), tuple(elbow), at, 0.85 * at, J(f"front_upper.{s}"), 0.5 * at))
        prims.append(
            RoundCone(tuple(elbow), tuple(wrist), 0.85 * at, 0.7 * at, J(f"front_lower.{s}"), 0.4 * at)
        )
        prims.append(RoundCone(tuple(wrist), tuple(tipp), 0.7 * at, max(0.35 * at, 2.5 * h), J(f"front_foot.{s}"),
                               0.3 * at))  # fmt: skip
        if p["wing_size"] > 0:
            # The folded wing: a flat blade along the flank, from the elbow back past the hips.
            ws = p["wing_size"]
            c = sh + np.array([sgn * 1.2 * at, 0.0, 0.0]) + 0.5 * ws * np.array([0.0, -0.1, -1.0])
            prims.append(Ellipsoid(tuple(c), (max(0.8 * at, 2.5 * h), 0.22 * ws, 0.5 * ws), J(f"front_lower.{s}"),
                                   0.3 * at))  # fmt: skip
        limbs[("front", s)] = [(J(f"front_upper.{s}"), sh, elbow), (J(f"front_lower.{s}"), elbow, wrist),
                               (J(f"front_foot.{s}"), wrist, tipp)]  # fmt: skip
    return jt, prims, limbs


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _weights(v: np.ndarray, f: np.ndarray, prims: list, limbs: dict, h: float) -> np.ndarray:
    """(V, 24) float64 harmonic weights; a limb's vertex is owned by its nearest bone segment."""
    dist = np.stack([q.sdf(v) for q in prims], 1)
    owner_prim = dist.argmin(1)
    owner = np.array([q.joint for q in prims])[owner_prim]
    for segs in limbs.values():
        ids = [j for j, _, _ in segs]
        mine = np.flatnonzero(np.isin(owner, ids))
        if len(mine) == 0:
            continue
        dd = np.stack([_segment_distance(v[mine], a, b) for _, a, b in segs], 1)
        owner[mine] = np.array(ids)[dd.argmin(1)]
    return quads.harmonic_from_owner(v, f, prims, owner_prim, owner, h, SK.num_joints)


def build_creature(params: dict, name: str = "creature") -> Character:
    """Build the rigged creature of a parameter dict (from :func:`sample_params`).

    Returns
    -------
    Character with ``skeleton=CREATURE`` in the quadruped canonical frame (module docstring):
    vertices (V, 3) float32, faces (F, 3) int64 with F <= :data:`MAX_FACES`, weights (V, 24)
    float32 (rows sum to 1, at most 4 non-zeros), joints (24, 3) float32; ``meta`` holds family,
    split, seed, the parameters, the scale from trunk units to metres and the measurements.
    """
    fam = params.get("family")
    if fam not in FAMILIES:
        raise ValueError(f"params['family'] must be one of {FAMILIES}, got {fam!r}")
    missing = [k for k in PARAMETERS if k not in params]
    if missing:
        raise ValueError(f"params miss {missing}")
    bad = [k for k in PARAMETERS if not np.isfinite(params[k])]
    if bad:
        raise ValueError(f"params {bad} are not finite")
    h = GRID_STEP
    jt, prims, limbs = build_rig(params)
    v, f = quads.surface(prims, h)
    if len(f) > MAX_FACES:
        v, f = quads.decimate_closed(v, f)
    W = _weights(v, f, prims, limbs, h)
    length, zmin, zmax = quads.measure_body_length(v, W)
    scale = 1.0 / length
    shift = np.array([0.0, -v[:, 1].min(), -0.5 * (zmin + zmax)])
    v = (v + shift) * scale
    jt = (jt + shift) * scale
    meta = {
        "family": fam,
        "split": params.get("split", "train"),
        "seed": params.get("seed"),
        "params": {k: float(params[k]) for k in PARAMETERS},
        "scale": float(scale),
        "frame": "quadruped: y up, facing +z, x = left, feet on y = 0, body length 1 m",
    }
    c = Character(v, f, W, jt, name=name, meta=meta, skeleton=SK)
    c.meta["measurements"] = measure(c)
    return c


def measure(c: Character) -> dict:
    """What a creature measures (rest pose, metres): ``body_length``, ``height``, ``hip_height``
    (the hips over the floor, over the body length), ``arm_ratio`` (shoulder to wrist, over the
    leg's hip to ankle), ``tail_ratio`` (the tail part's largest extent over the body length),
    ``num_faces``, ``num_components``, ``closed``."""
    from zptlib.core import mesh as meshlib

    if c.skeleton is not SK:
        raise ValueError(f"measure needs a creature character, got skeleton {c.skeleton.name!r}")
    v = c.vertices.astype(np.float64)
    length, _, _ = quads.measure_body_length(v, c.weights)
    tail = v[c.part_labels() == SK.part_index("tail")]
    jt = c.joints.astype(np.float64)

    def chain(a: str, b: str, e: str) -> float:
        return float(np.linalg.norm(jt[J(b)] - jt[J(a)]) + np.linalg.norm(jt[J(e)] - jt[J(b)]))

    return {
        "body_length": length,
        "height": float(np.ptp(v[:, 1])),
        "hip_height": float(jt[[J("back_upper.L"), J("back_upper.R")], 1].mean() / length),
        "arm_ratio": chain("front_upper.L", "front_lower.L", "front_foot.L")
        / chain("back_upper.L", "back_lower.L", "back_foot.L"),
        "tail_ratio": float(np.ptp(tail, 0).max() / length) if len(tail) else 0.0,
        "num_faces": int(len(c.faces)),
        "num_components": int(meshlib.connected_components(c.faces, len(v))[0]),
        "closed": quads.is_closed(c.faces),
    }


def make_creature(family: str, seed: int, split: str = "train") -> Character:
    """One creature: ``build_creature(sample_params(family, seed, split))``."""
    return build_creature(sample_params(family, seed, split), name=f"{family}-{split}-{seed}")


def sample_creatures(family: str, n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` creatures of a family; item ``i`` is ``make_creature(family, seed * 100_000 + i, split)``."""
    if not isinstance(n, (int, np.integer)) or n <= 0:
        raise ValueError(f"n must be a positive int, got {n!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    return [make_creature(family, int(seed) * 100_000 + i, split) for i in range(n)]


def training_shapes(seed: int = 0) -> list[Character]:
    """The 36 training creatures: :data:`TRAINING_COUNTS` per family, split ``"train"``."""
    out: list[Character] = []
    for fam in FAMILIES:
        out += sample_creatures(fam, TRAINING_COUNTS[fam], seed, "train")
    return out


def average_creature() -> Character:
    """The creature pose prior's avatar (as the average quadruped is the quadruped prior's): every
    parameter at the mean of the six families' range midpoints, a raptor's three toes and forward
    arms, split ``"train"``, named ``"average-creature"``."""
    p: dict = {"family": "raptor", "split": "train", "seed": 0}
    for k in PARAMETERS:
        p[k] = float(np.mean([np.mean(TRAIN_RANGES[f][k]) for f in FAMILIES]))
    return build_creature(p, name="average-creature")


def gallery(path, seed: int = 0):
    """A side and a front view of one creature per family, written to ``path`` (PNG)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cs = [make_creature(fam, seed, "train") for fam in FAMILIES]
    fig, axes = plt.subplots(2, len(cs), figsize=(3 * len(cs), 6))
    cmap = plt.get_cmap("tab20")
    for i, c in enumerate(cs):
        colors = cmap(c.part_labels()[c.faces[:, 0]] % 20)
        quads.draw_view(axes[0, i], c, "side", colors)
        quads.draw_view(axes[1, i], c, "front", colors)
        axes[0, i].set_title(c.meta["family"])
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m data_gen.creatures [--avatar PATH.npz] [--gallery PATH.png]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m data_gen.creatures", description=__doc__.split("\n")[0])
    ap.add_argument("--avatar", help="write the average creature here (.npz)")
    ap.add_argument("--gallery", help="write one creature per family here (.png)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.avatar:
        average_creature().save(a.avatar)
        print(f"wrote {a.avatar}")
    if a.gallery:
        print(f"wrote {gallery(a.gallery, a.seed)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
