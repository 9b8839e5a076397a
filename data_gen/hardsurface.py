"""Hard-surface characters: rigged robots, mechs and blocky mannequins built from rigid pieces.

Game characters are often not one smooth skin: a robot is a set of rigid shells, each bolted to
one bone, and a wooden artist's mannequin is a chain of segments held together by ball joints.
The stylized Anny characters of :mod:`data_gen.stylize` never look like that, so this module makes
two more style families in the kit's canonical frame (metres, Y up, facing +Z, T-pose, feet on
y = 0, rest orientations identity) on the 21 joints of :data:`zptlib.core.skeleton.HUMAN`:

* **robot** (:func:`sample_robots`): per-bone rigid primitives (boxes, cylinders, capsules, with
  sharp, chamfered or rounded edges) along the bones of a randomly proportioned human skeleton,
  gaps or overlaps at the joints, optional elbow / knee hinges and armour plates, a box, dome or
  cylinder head with a visor, block or claw hands and wedge or block feet. The ``mech`` variant
  has a wider torso, thicker legs and arms, bigger feet, shoulder pads and a backpack with
  exhausts.
  Skinning is **rigid**: every vertex of a piece has weight 1 on the joint whose bone it covers.
* **mannequin** (:func:`sample_mannequins`): one capsule or cylinder per limb segment, a **ball
  joint** (sphere) at the shoulders, elbows, wrists, hips, knees and ankles (optionally at the
  neck and waist), flat paddle hands, wedge feet, an egg head and rounded pelvis and chest blocks.
  Every piece but the balls is rigid. A ball is split between the parent joint (the segment
  above) and the child joint (the segment below) by a smoothstep along the child bone through
  the ball's centre: weight 1 on the parent at the pole facing the parent segment, 50/50 on the
  equator, 1 on the child at the opposite pole. So the only non-one-hot weights of a mannequin
  are inside its balls, and a bent ball deforms as a rubber joint would, covering the crease.

Skeleton: the rest joints of an Anny body whose phenotypes are drawn with
:func:`data_gen.humans.sample_phenotypes` (adult humans), made left/right symmetric, its bone
lengths then scaled by the proportion factors below (each factor scales the offsets of the
joints it names from their parents, so the chain stays connected). The clavicles carry no piece
(they sit inside the chest block) but stay in the rig. Finally the whole character, rig
included, is scaled uniformly so that its height is exactly the drawn ``height`` and shifted
so that it stands on y = 0 with the pelvis on the Y axis. ``Character.joints`` are the joints
the pieces were placed on.

Every piece is a closed, consistently outward-oriented triangle shell (pieces overlap or stand
apart; they share no vertices), so a character has one connected component per piece.
``meta["pieces"]`` lists them: name, kind (``"rigid"`` or ``"ball"``), joint(s) and vertex range
(and a ball's centre and radius). Characters have about 4,500 to 18,000 faces: a build over
:data:`MAX_FACES` is redone with a 1.3x coarser grid (``meta["step_scale"]``).

Robot parameters (uniform in the range; lengths are factors on the Anny skeleton):

================  ============  ============  ==================================================
parameter         train         test          meaning
================  ============  ============  ==================================================
height            1.3 - 2.4     1.2 - 2.5     final height in metres
arm_length        0.85 - 1.2    0.82 - 1.23   upper and lower arm bone lengths
leg_length        0.8 - 1.2     0.76 - 1.24   thigh and shin bone lengths
torso_length      0.85 - 1.2    0.82 - 1.23   the three spine bones
neck_length       0.5 - 1.3     0.42 - 1.38   neck bone
shoulder_width    0.9 - 1.5     0.84 - 1.56   clavicle and shoulder bones, sideways
hip_width         0.9 - 1.4     0.85 - 1.45   pelvis -> hip offsets, sideways
torso_width       0.9 - 1.3     0.86 - 1.34   chest, abdomen and pelvis blocks, sideways
chest_taper       0.0 - 0.35    0.0 - 0.38    chest narrower at its bottom by this fraction
arm_thickness     0.8 - 1.4     0.74 - 1.46   arm piece cross-section
forearm_bulk      0.9 - 1.35    0.86 - 1.39   forearm cross-section relative to the upper arm
leg_thickness     0.85 - 1.35   0.8 - 1.4     leg piece cross-section
head_size         0.8 - 1.3     0.75 - 1.35   head piece
hand_size         0.8 - 1.4     0.74 - 1.46   hand piece
foot_size         0.9 - 1.4     0.85 - 1.45   foot piece
mech_bulk         1.25 - 1.6    1.22 - 1.63   mechs only: torso width and leg thickness factor
joint_gap         -0.06 - 0.08  -0.07 - 0.09  gap at each end of a limb piece, fraction of the
                                              bone length (negative: the pieces overlap)
bevel             0.0 - 0.35    0.0 - 0.38    edge bevel, fraction of a piece's smallest half
                                              size (0: sharp edges)
sides             6 - 16        6 - 17        facets around a cylinder (integer)
detail            1/45 - 1/25   1/48 - 1/24   longest grid step, fraction of the height
================  ============  ============  ==================================================

Robot choices (uniform unless a probability is given):

================  ==========================================  ==================================
choice            train                                       test
================  ==========================================  ==================================
variant           robot, mech (p = 0.35)                      same
arm_shape         box, cylinder, capsule                      same
leg_shape         box, cylinder, capsule                      same
waist_shape       box, cylinder                               same
bevel_kind        chamfer, round                              same
head_kind         box, dome, cylinder                         + **mono_eye** (test only)
hand_kind         block, claw                                 same
foot_kind         wedge, block                                same
hinges            elbow and knee hinge drums (p = 0.5)        same
chest_plate       armour plate on the chest (p = 0.5)         same
shoulder_pads     armour plates on the shoulders (p = 0.5;    same
                  always on mechs)
shin_guards       armour plates on the shins (p = 0.5)        same
================  ==========================================  ==================================

Mannequin parameters:

================  ============  ============  ==================================================
parameter         train         test          meaning
================  ============  ============  ==================================================
height            1.4 - 2.0     1.34 - 2.06   final height in metres
arm_length        0.9 - 1.15    0.88 - 1.17   upper and lower arm bone lengths
leg_length        0.9 - 1.15    0.88 - 1.17   thigh and shin bone lengths
torso_length      0.9 - 1.15    0.88 - 1.17   the three spine bones
neck_length       0.7 - 1.2     0.65 - 1.25   neck bone
shoulder_width    0.9 - 1.2     0.87 - 1.23   clavicle and shoulder bones, sideways
torso_width       0.85 - 1.15   0.82 - 1.18   chest and pelvis blocks, sideways
limb_thickness    0.8 - 1.25    0.76 - 1.29   limb segment radius
segment_taper     0.0 - 0.3     0.0 - 0.33    a segment is narrower at its distal end by this
ball_size         1.05 - 1.35   1.02 - 1.38   ball radius relative to the segment radius
head_size         0.9 - 1.2     0.87 - 1.23   egg head
head_egg          0.0 - 0.2     0.0 - 0.22    egg asymmetry (wider at the top)
hand_size         0.9 - 1.3     0.86 - 1.34   paddle hand
foot_size         0.9 - 1.3     0.86 - 1.34   foot
sides             12 - 20       11 - 21       facets around a segment or ball (integer)
detail            1/40 - 1/24   1/43 - 1/23   longest grid step, fraction of the height
================  ============  ============  ==================================================

Mannequin choices: ``limb_shape`` capsule or cylinder; ``neck_ball`` and ``waist_ball`` (p = 0.5
each); ``hand_kind`` paddle in train, paddle or **mitt** (a paddle with a separate thumb paddle,
test only, p = 0.35) in test.

Test-only variants: the ``mono_eye`` robot head (a ball head with one protruding lens and an
antenna, a quarter of the test robots) and the ``mitt`` mannequin hand (about a third of the
test mannequins). Every test range is the train range widened by about 10% of its width on each
side (upwards only for the parameters bounded at 0), so training covers at least 80% of each
test range (the kit must generalise, not memorise); :func:`range_coverage` measures it.

Seeds: item ``i`` of ``sample_<family>(n, seed, split)`` is :func:`make_robot` /
:func:`make_mannequin` of seed ``seed * 100_000 + i``, so an item does not depend on the order
or the company it is built in; the family and the split are mixed into the random stream.
"""

from __future__ import annotations

import functools
import time

import numpy as np

from data_gen.humans import sample_phenotypes
from zptlib.core import skeleton
from zptlib.core.character import Character

SK = skeleton.HUMAN
J = SK.joint_index
NJ = SK.num_joints
SPLITS = ("train", "test")
FAMILIES = ("robot", "mannequin")

#: Continuous parameter ranges (low, high) per split and family; see the module docstring.
RANGES: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "train": {
        "robot": {
            "height": (1.3, 2.4), "arm_length": (0.85, 1.2), "leg_length": (0.8, 1.2),
            "torso_length": (0.85, 1.2), "neck_length": (0.5, 1.3), "shoulder_width": (0.9, 1.5),
            "hip_width": (0.9, 1.4), "torso_width": (0.9, 1.3), "chest_taper": (0.0, 0.35),
            "arm_thickness": (0.8, 1.4), "forearm_bulk": (0.9, 1.35), "leg_thickness": (0.85, 1.35),
            "head_size": (0.8, 1.3), "hand_size": (0.8, 1.4), "foot_size": (0.9, 1.4),
            "mech_bulk": (1.25, 1.6), "joint_gap": (-0.06, 0.08), "bevel": (0.0, 0.35),
            "sides": (6, 16), "detail": (1 / 45, 1 / 25),
        },
        "mannequin": {
            "height": (1.4, 2.0), "arm_length": (0.9, 1.15), "leg_length": (0.9, 1.15),
            "torso_length": (0.9, 1.15), "neck_length": (0.7, 1.2), "shoulder_width": (0.9, 1.2),
            "torso_width": (0.85, 1.15), "limb_thickness": (0.8, 1.25), "segment_taper": (0.0, 0.3),
            "ball_size": (1.05, 1.35), "head_size": (0.9, 1.2), "head_egg": (0.0, 0.2),
            "hand_size": (0.9, 1.3), "foot_size": (0.9, 1.3), "sides": (12, 20),
            "detail": (1 / 40, 1 / 24),
        },
    },
    "test": {
        "robot": {
            "height": (1.2, 2.5), "arm_length": (0.82, 1.23), "leg_length": (0.76, 1.24),
            "torso_length": (0.82, 1.23), "neck_length": (0.42, 1.38), "shoulder_width": (0.84, 1.56),
            "hip_width": (0.85, 1.45), "torso_width": (0.86, 1.34), "chest_taper": (0.0, 0.38),
            "arm_thickness": (0.74, 1.46), "forearm_bulk": (0.86, 1.39), "leg_thickness": (0.8, 1.4),
            "head_size": (0.75, 1.35), "hand_size": (0.74, 1.46), "foot_size": (0.85, 1.45),
            "mech_bulk": (1.22, 1.63), "joint_gap": (-0.07, 0.09), "bevel": (0.0, 0.38),
            "sides": (6, 17), "detail": (1 / 48, 1 / 24),
        },
        "mannequin": {
            "height": (1.34, 2.06), "arm_length": (0.88, 1.17), "leg_length": (0.88, 1.17),
            "torso_length": (0.88, 1.17), "neck_length": (0.65, 1.25), "shoulder_width": (0.87, 1.23),
            "torso_width": (0.82, 1.18), "limb_thickness": (0.76, 1.29), "segment_taper": (0.0, 0.33),
            "ball_size": (1.02, 1.38), "head_size": (0.87, 1.23), "head_egg": (0.0, 0.22),
            "hand_size": (0.86, 1.34), "foot_size": (0.86, 1.34), "sides": (11, 21),
            "detail": (1 / 43, 1 / 23),
        },
    },
}  # fmt: skip
#: Integer-valued parameters (drawn uniformly from the integers of the range, both ends included).
INT_PARAMS: frozenset[str] = frozenset({"sides"})

#: Discrete choices per split and family: name -> (options, probabilities or None for uniform).
CHOICES: dict[str, dict[str, dict[str, tuple[tuple, tuple | None]]]] = {
    "train": {
        "robot": {
            "variant": (("robot", "mech"), (0.65, 0.35)),
            "arm_shape": (("box", "cylinder", "capsule"), None),
            "leg_shape": (("box", "cylinder", "capsule"), None),
            "waist_shape": (("box", "cylinder"), None),
            "bevel_kind": (("chamfer", "round"), None),
            "head_kind": (("box", "dome", "cylinder"), None),
            "hand_kind": (("block", "claw"), None),
            "foot_kind": (("wedge", "block"), None),
            "hinges": ((False, True), None),
            "chest_plate": ((False, True), None),
            "shoulder_pads": ((False, True), None),
            "shin_guards": ((False, True), None),
        },
        "mannequin": {
            "limb_shape": (("capsule", "cylinder"), None),
            "neck_ball": ((False, True), None),
            "waist_ball": ((False, True), None),
            "hand_kind": (("paddle",), None),
        },
    },
}  # fmt: skip
CHOICES["test"] = {
    "robot": dict(CHOICES["train"]["robot"], head_kind=(("box", "dome", "cylinder", "mono_eye"), None)),
    "mannequin": dict(CHOICES["train"]["mannequin"], hand_kind=(("paddle", "mitt"), (0.65, 0.35))),
}
#: Variants that only the test split uses: family -> (choice name, option).
TEST_ONLY: dict[str, tuple[str, str]] = {
    "robot": ("head_kind", "mono_eye"),
    "mannequin": ("hand_kind", "mitt"),
}

_UP = np.array([0.0, 1.0, 0.0])
_FRONT = np.array([0.0, 0.0, 1.0])


def range_coverage(family: str) -> dict[str, float]:
    """Fraction of each test range that the train range covers (1 = the test range is inside)."""
    out = {}
    for k, (lo, hi) in RANGES["test"][family].items():
        tlo, thi = RANGES["train"][family][k]
        out[k] = float(max(0.0, min(hi, thi) - max(lo, tlo)) / (hi - lo))
    return out


# ---------------------------------------------------------------------------------------------
# Primitive shells (local frame; each returns (vertices (N, 3) float64, faces (M, 3) int64),
# closed and outward-oriented)
# ---------------------------------------------------------------------------------------------


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _outward(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    # Built consistently oriented; one global flip makes the orientation outward.
    return f[:, ::-1].copy() if _signed_volume(v, f) < 0 else f


def _axis_coords(h: float, b: float, step: float, band: int) -> np.ndarray:
    """Sorted grid coordinates on [-h, h] with breakpoints at +-(h - b), spacing <= ``step``;
    the bevel bands (width ``b``) get at least ``band`` intervals (a rounded edge needs several)."""
    knots = [-h, -h + b, h - b, h] if b > 1e-9 else [-h, h]
    out = [knots[0]]
    for i, (a, c) in enumerate(zip(knots[:-1], knots[1:])):
        is_band = b > 1e-9 and i != 1
        n = max(band if is_band else 1, int(np.ceil((c - a) / step - 1e-9)))
        out.extend(np.linspace(a, c, n + 1)[1:])
    return np.array(out)


@functools.lru_cache(maxsize=256)
def _box_topology(nx: int, ny: int, nz: int) -> tuple[np.ndarray, np.ndarray]:
    """Surface grid of an ``nx x ny x nz`` lattice: (boundary lattice indices (N, 3), faces)."""
    ii, jj, kk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    on = (ii == 0) | (ii == nx - 1) | (jj == 0) | (jj == ny - 1) | (kk == 0) | (kk == nz - 1)
    idx = np.full((nx, ny, nz), -1, dtype=np.int64)
    idx[on] = np.arange(int(on.sum()))
    lattice = np.stack([ii[on], jj[on], kk[on]], 1)
    faces = []
    for axis in range(3):
        for end, sign in ((0, -1.0), (-1, 1.0)):
            s = np.take(idx, end, axis=axis)
            a, b, c, d = s[:-1, :-1], s[1:, :-1], s[1:, 1:], s[:-1, 1:]
            t = np.concatenate(
                [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
            )
            # The slice's own two axes, in order, decide its winding: flip it to face outward.
            p = lattice[t[0]].astype(np.float64)
            n = np.cross(p[1] - p[0], p[2] - p[0])
            faces.append(t if n[axis] * sign > 0 else t[:, ::-1])
    return lattice, np.concatenate(faces)


def box(half, step: float, bevel: float = 0.0, bevel_kind: str = "chamfer"):
    """Axis-aligned box centred at the origin with chamfered or rounded edges.

    A lattice on the box surface with breakpoints at the bevel lines is mapped by
    ``core + b * d / |d|`` (``core`` = the point clipped to the box shrunk by ``b``, ``d`` = the
    rest): the L1 norm gives a planar chamfer, the L2 norm a rounded edge.

    Parameters
    ----------
    half : (3,) half sizes.
    step : longest grid step.
    bevel : bevel width ``b`` (absolute; clipped to 45% of the smallest half size).
    bevel_kind : ``"chamfer"`` or ``"round"``.

    Returns
    -------
    vertices (N, 3) float64, faces (M, 3) int64.
    """
    half = np.asarray(half, dtype=np.float64)
    b = float(min(max(bevel, 0.0), 0.45 * half.min()))
    # A bevel much narrower than the grid is invisible, and its sliver rows would only add
    # edges so short that float32 posing noise is a large fraction of their length.
    b = b if b >= 0.1 * step else 0.0
    # A rounded edge needs a few rows to look round, but a thin one no more than the grid gives.
    band = int(np.clip(np.ceil(b / (0.3 * step)), 1, 3)) if bevel_kind == "round" else 1
    coords = [_axis_coords(h, b, step, band) for h in half]
    lattice, f = _box_topology(*(len(c) for c in coords))
    p = np.stack([coords[k][lattice[:, k]] for k in range(3)], 1)
    if b > 0:
        core = np.clip(p, -(half - b), half - b)
        d = p - core
        n = np.linalg.norm(d, axis=1) if bevel_kind == "round" else np.abs(d).sum(1)
        p = core + d * (b / np.maximum(n, 1e-12))[:, None]
    return p, f.copy()


def revolve(ys, rs, sides: int, sx: float = 1.0, sz: float = 1.0, phase: float = 0.0):
    """Closed surface of revolution about the local y axis.

    Parameters
    ----------
    ys, rs : (n,) profile: heights and radii, the first and last points on the axis (``rs = 0``).
    sides : facets around.
    sx, sz : radius factors along x and z (elliptic cross-sections).
    phase : angle (radians) of the first facet corner.

    Returns
    -------
    vertices (N, 3) float64, faces (M, 3) int64.
    """
    ys, rs = np.asarray(ys, dtype=np.float64), np.asarray(rs, dtype=np.float64)
    ry, rr = ys[1:-1], rs[1:-1]
    n = len(ry)
    th = phase + 2 * np.pi * np.arange(sides) / sides
    ring = np.stack([np.cos(th) * sx, np.zeros(sides), np.sin(th) * sz], 1)
    v = (rr[:, None, None] * ring[None] + ry[:, None, None] * _UP).reshape(-1, 3)
    v = np.vstack([v, [0.0, ys[0], 0.0], [0.0, ys[-1], 0.0]])
    k = np.arange(sides)
    k1 = (k + 1) % sides
    i = np.arange(n - 1)[:, None]
    a, b, c, d = i * sides + k, i * sides + k1, (i + 1) * sides + k1, (i + 1) * sides + k
    strips = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    bottom = np.stack([np.full(sides, n * sides), k1, k], 1)
    top = np.stack([np.full(sides, n * sides + 1), (n - 1) * sides + k, (n - 1) * sides + k1], 1)
    f = np.concatenate([bottom, strips, top]).astype(np.int64)
    return v, _outward(v, f)


def _densify(ys, rs, step: float):
    """Insert profile points so that no profile segment is longer than ``step``."""
    oy, orr = [ys[0]], [rs[0]]
    for y0, r0, y1, r1 in zip(ys[:-1], rs[:-1], ys[1:], rs[1:]):
        n = max(1, int(np.ceil(np.hypot(y1 - y0, r1 - r0) / step - 1e-9)))
        t = np.linspace(0, 1, n + 1)[1:]
        oy.extend(y0 + t * (y1 - y0))
        orr.extend(r0 + t * (r1 - r0))
    return np.array(oy), np.array(orr)


def cylinder_profile(length: float, r0: float, r1: float | None = None, bevel: float = 0.0):
    """Profile of a (tapered) cylinder from y = 0 to ``length`` with flat, optionally chamfered caps."""
    r1 = r0 if r1 is None else r1
    b = min(max(bevel, 0.0), 0.45 * min(r0, r1, 0.5 * length))
    if b > 0.02 * max(r0, r1):  # narrower chamfers are invisible slivers: cut square instead
        return [0, 0, b, length - b, length, length], [0, r0 - b, r0, r1, r1 - b, 0]
    return [0, 0, length, length], [0, r0, r1, 0]


def capsule_profile(length: float, r0: float, r1: float | None = None, n_arc: int = 5):
    """Profile of a (tapered) capsule from y = 0 to ``length`` (hemispherical ends inside it)."""
    r1 = r0 if r1 is None else r1
    r0 = min(r0, 0.5 * length)
    r1 = min(r1, 0.5 * length)
    a = np.linspace(0, 0.5 * np.pi, n_arc + 1)
    ys = list(r0 - r0 * np.cos(a)) + list(length - r1 + r1 * np.sin(a))
    rs = list(r0 * np.sin(a)) + list(r1 * np.cos(a))
    return ys, rs


def sphere_profile(r: float, n_arc: int = 8, egg: float = 0.0, stretch: float = 1.0):
    """Profile of a sphere of radius ``r`` centred at y = 0; ``egg > 0`` widens the top half and
    narrows the bottom (an egg), ``stretch`` scales it along y."""
    a = np.linspace(-0.5 * np.pi, 0.5 * np.pi, n_arc + 1)
    s = np.sin(a)
    return r * stretch * s, r * np.cos(a) * (1.0 + egg * s)


def shell(kind: str, length: float, r0: float, r1: float, sides: int, step: float, bevel: float = 0.0,
          bevel_kind: str = "chamfer", depth: float = 1.0):  # fmt: skip
    """A limb shell from y = 0 to ``length`` in the local frame: ``"box"``, ``"cylinder"`` or
    ``"capsule"``, radius ``r0`` at y = 0 and ``r1`` at the far end, the z radius times ``depth``.

    Returns
    -------
    vertices (N, 3) float64, faces (M, 3) int64.
    """
    if kind == "box":
        v, f = box([r0, 0.5 * length, r0 * depth], step, bevel, bevel_kind)
        # Taper the far end by scaling the cross-section linearly along the bone.
        t = (v[:, 1] + 0.5 * length) / length
        s = 1.0 + (r1 / r0 - 1.0) * t
        v[:, 0] *= s
        v[:, 2] *= s
        v[:, 1] += 0.5 * length
        return v, f
    if kind == "cylinder":
        ys, rs = cylinder_profile(length, r0, r1, bevel)
    elif kind == "capsule":
        ys, rs = capsule_profile(length, r0, r1)
    else:
        raise ValueError(f"unknown shell kind {kind!r}")
    ys, rs = _densify(ys, rs, step)
    return revolve(ys, rs, sides, sz=depth, phase=np.pi / sides)


# ---------------------------------------------------------------------------------------------
# Placing pieces
# ---------------------------------------------------------------------------------------------


def bone_frame(a, b) -> np.ndarray:
    """(3, 3) rotation whose columns are the local x, y, z axes of a piece along the bone a -> b:
    y along the bone, z as close to the character's front (+Z) as it can be, x = y cross z."""
    ey = np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64)
    ey /= np.linalg.norm(ey)
    ref = _FRONT if abs(ey @ _FRONT) < 0.9 else -_UP
    ez = ref - (ref @ ey) * ey
    ez /= np.linalg.norm(ez)
    return np.stack([np.cross(ey, ez), ey, ez], 1)


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


class _Builder:
    """Collects the pieces of one character: shells with their skinning."""

    def __init__(self):
        self.pieces: list[dict] = []

    def add(self, name: str, joint: str, mesh, origin=(0.0, 0.0, 0.0), rotation=None) -> None:
        """A rigid piece: ``mesh`` in its local frame, placed by ``rotation`` then ``origin``."""
        v, f = mesh
        if rotation is not None:
            v = v @ np.asarray(rotation).T
        v = v + np.asarray(origin, dtype=np.float64)
        w = np.zeros((len(v), NJ))
        w[:, J(joint)] = 1.0
        self.pieces.append({"name": name, "kind": "rigid", "joints": [joint], "v": v, "f": f, "w": w})

    def add_ball(self, name: str, parent: str, child: str, center, direction, radius: float, mesh) -> None:
        """A ball joint: ``mesh`` centred at the origin, weights blended parent -> child by a
        smoothstep along ``direction`` (the child bone) through the centre."""
        v, f = mesh
        v = v + np.asarray(center, dtype=np.float64)
        u = np.clip(0.5 + 0.5 * ((v - center) @ direction) / radius, 0.0, 1.0)
        s = u * u * (3.0 - 2.0 * u)
        w = np.zeros((len(v), NJ))
        w[:, J(parent)] = 1.0 - s
        w[:, J(child)] += s
        self.pieces.append({"name": name, "kind": "ball", "joints": [parent, child], "v": v, "f": f, "w": w,
                            "center": np.asarray(center, dtype=np.float64), "radius": float(radius)})  # fmt: skip

    def mirror_add(self, name: str, joint: str, mesh, origin, rotation=None) -> None:
        """Add a left piece and its mirror image through x = 0 on the ``.R`` joint."""
        self.add(f"{name}.L", f"{joint}.L", mesh, origin, rotation)
        p = self.pieces[-1]
        v = p["v"] * np.array([-1.0, 1.0, 1.0])
        w = np.zeros_like(p["w"])
        w[:, J(f"{joint}.R")] = 1.0
        # A mirror image reverses the winding; flip the faces back to outward.
        self.pieces.append({"name": f"{name}.R", "kind": "rigid", "joints": [f"{joint}.R"], "v": v,
                            "f": p["f"][:, ::-1].copy(), "w": w})  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Skeleton and parameters
# ---------------------------------------------------------------------------------------------


def _rng(family: str, split: str, seed: int) -> np.random.Generator:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    return np.random.default_rng([int(seed), FAMILIES.index(family), SPLITS.index(split), 5381])


def sample_params(family: str, seed: int, split: str = "train") -> dict:
    """Draw the parameters of one character.

    Parameters
    ----------
    family : ``"robot"`` or ``"mannequin"``.
    seed : non-negative int; the family and split are mixed into the stream.
    split : ``"train"`` or ``"test"`` (its :data:`RANGES` and :data:`CHOICES`).

    Returns
    -------
    dict: every continuous parameter, every choice, ``phenotype`` (Anny phenotype name -> value),
    ``family``, ``split`` and ``seed`` (JSON-serialisable).
    """
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    rng = _rng(family, split, seed)
    p: dict = {"family": family, "split": split, "seed": int(seed)}
    # Fixed key order, every value drawn every time: the stream does not depend on the choices.
    for k, (lo, hi) in RANGES[split][family].items():
        p[k] = int(rng.integers(lo, hi + 1)) if k in INT_PARAMS else float(rng.uniform(lo, hi))
    for k, (opts, prob) in CHOICES[split][family].items():
        p[k] = opts[int(rng.choice(len(opts), p=prob))]
    ph = sample_phenotypes(1, int(rng.integers(2**31)))
    p["phenotype"] = {k: float(v[0]) for k, v in ph.items()}
    return p


@functools.lru_cache(maxsize=64)
def _anny_joints(phenotype: tuple) -> np.ndarray:
    from zptlib.core.body import anny_characters

    ph = {k: np.array([v]) for k, v in phenotype}
    jt = anny_characters(ph, names=["hardsurface-skeleton"])[0].joints.astype(np.float64)
    jt.flags.writeable = False  # cached: callers must copy, never edit
    return jt


def _symmetric(jt: np.ndarray) -> np.ndarray:
    """Left/right symmetric joints: each pair averaged with its mirror image, midline on x = 0."""
    m = jt[SK.mirror_joint] * np.array([-1.0, 1.0, 1.0])
    out = 0.5 * (jt + m)
    mid = SK.mirror_joint == np.arange(NJ)
    out[mid, 0] = 0.0
    return out


def skeleton_joints(params: dict) -> np.ndarray:
    """Rest joints (J, 3) of a character before the final uniform scale: the Anny joints of its
    phenotype, symmetric, with bone offsets scaled by the proportion factors.

    Each factor multiplies the offsets (joint minus parent) of the joints it covers, then the
    positions are re-accumulated from the root, so every child follows its parent."""
    jt = _symmetric(_anny_joints(tuple(sorted(params["phenotype"].items()))))
    par = SK.parents
    off = jt - jt[np.maximum(par, 0)]
    off[0] = jt[0]
    s = np.ones((NJ, 3))
    for n in ("spine_lower", "spine_upper", "neck"):
        s[J(n)] = params["torso_length"]
    s[J("head")] = params["neck_length"]
    for side in "LR":
        for n in ("clavicle", "shoulder", "upperarm"):
            s[J(f"{n}.{side}"), 0] = params["shoulder_width"]
        for n in ("lowerarm", "wrist"):
            s[J(f"{n}.{side}")] = params["arm_length"]
        s[J(f"upperleg.{side}"), 0] = params.get("hip_width", 1.0)
        for n in ("lowerleg", "foot"):
            s[J(f"{n}.{side}")] = params["leg_length"]
    off *= s
    out = np.zeros_like(jt)
    for j in range(NJ):
        out[j] = off[j] if par[j] < 0 else out[par[j]] + off[j]
    return out


def _finish(b: _Builder, jt: np.ndarray, params: dict, name: str) -> Character:
    """Merge the pieces, ground them, scale to the drawn height; the meta records everything."""
    vs, fs, ws, meta_pieces, off = [], [], [], [], 0
    for p in b.pieces:
        vs.append(p["v"])
        fs.append(p["f"] + off)
        ws.append(p["w"])
        rec = {
            "name": p["name"],
            "kind": p["kind"],
            "joints": p["joints"],
            "start": off,
            "stop": off + len(p["v"]),
        }
        meta_pieces.append(rec)
        off += len(p["v"])
    v, f, w = np.concatenate(vs), np.concatenate(fs), np.concatenate(ws)
    # Pelvis on the Y axis, lowest point on the floor, then one uniform scale to the drawn height
    # about the origin (the floor stays at y = 0).
    shift = np.array([-jt[0, 0], -v[:, 1].min(), -jt[0, 2]])
    v, jt = v + shift, jt + shift
    scale = params["height"] / float(v[:, 1].max())
    v, jt = v * scale, jt * scale
    for p, rec in zip(b.pieces, meta_pieces):
        if p["kind"] == "ball":
            rec["center"] = [float(x) for x in (p["center"] + shift) * scale]
            rec["radius"] = p["radius"] * scale
    meta = {
        "source": "hardsurface", "family": params["family"], "split": params["split"],
        "seed": params["seed"], "params": params, "scale": float(scale), "pieces": meta_pieces,
        "components": len(meta_pieces), "num_vertices": int(len(v)), "num_faces": int(len(f)),
    }  # fmt: skip
    return Character(v, f, w, jt, name=name, meta=meta)


# ---------------------------------------------------------------------------------------------
# Robots and mechs
# ---------------------------------------------------------------------------------------------


def _limb(b: _Builder, jt, name, joint, child, kind, r0, r1, gap, step, p, depth=1.0) -> float:
    """A rigid limb piece on the bone ``joint -> child`` of both sides, ``gap`` (fraction of the
    bone) clear of each joint; returns the bone length."""
    a, c = jt[J(f"{joint}.L")], jt[J(f"{child}.L")]
    L = float(np.linalg.norm(c - a))
    R = bone_frame(a, c)
    start = a + gap * (c - a)
    length = (1.0 - 2.0 * gap) * L
    bev = p["bevel"] * min(r0, r1)
    b.mirror_add(
        name, joint, shell(kind, length, r0, r1, p["sides"], step, bev, p["bevel_kind"], depth), start, R
    )
    return L


def _prong(length: float, h: float, w: float, tip: float, step: float):
    """A box from x = 0 to ``length`` along +x, its cross-section (half sizes h, w) shrinking to
    ``tip`` times itself at the far end: a finger, a claw or a thumb."""
    v, f = box([0.5 * length, h, w], step)
    t = (v[:, 0] + 0.5 * length) / length
    s = 1.0 - (1.0 - tip) * t
    v[:, 1] *= s
    v[:, 2] *= s
    v[:, 0] += 0.5 * length
    return v, f


def _bent_visor(half_width: float, half_height: float, half_depth: float, radius: float, step: float):
    """A visor slab bent round the y axis at ``radius`` (centred on +Z), for round heads: the box's
    x becomes arc length, its z the radial offset, so it hugs a dome or a cylinder."""
    v, f = box([half_width, half_height, half_depth], min(step, 0.25 * half_width), 0.5 * half_depth, "round")
    th = v[:, 0] / radius
    rad = radius + v[:, 2]
    return np.stack([rad * np.sin(th), v[:, 1], rad * np.cos(th)], 1), f


def _robot_head(b: _Builder, jt, p, u, step) -> None:
    hs = 1.15 * p["head_size"] * u
    base = jt[J("head")]
    kind = p["head_kind"]
    bev, bk = p["bevel"], p["bevel_kind"]
    vh = 0.032 * hs  # visor half height
    if kind == "box":
        half = np.array([0.085, 0.095, 0.095]) * hs
        c = base + np.array([0.0, 0.8 * half[1], 0.01 * hs])
        b.add("head", "head", box(half, step, bev * half.min(), bk), c)
        # A flat slab across the front at eye level, proud of the face: the front reads at once.
        visor = box([0.8 * half[0], vh, 0.018 * hs], step, 0.3 * vh, "round")
        b.add("visor", "head", visor, np.array([0.0, c[1] + 0.2 * half[1], c[2] + half[2] + 0.006 * hs]))
    elif kind in ("cylinder", "dome"):
        n = max(p["sides"], 10)
        if kind == "cylinder":
            r, h = 0.085 * hs, 0.18 * hs
            ys, rs = cylinder_profile(h, r, r, bev * 0.5 * r)
            c = base + np.array([0.0, -0.1 * h, 0.01 * hs])
            eye_y = c[1] + 0.62 * h
        else:
            r = 0.095 * hs
            a = np.linspace(0, 0.5 * np.pi, 8)[1:]
            ys = [0.0, 0.0, 0.35 * r] + list(0.35 * r + r * np.sin(a))
            rs = [0.0, r, r] + list(r * np.cos(a))
            c = base + np.array([0.0, 0.0, 0.01 * hs])
            eye_y = c[1] + 0.4 * r
        b.add("head", "head", revolve(*_densify(ys, rs, step), n, phase=np.pi / n), c)
        # The visor follows the round head (a facetted head's inscribed radius, so it never floats).
        r_in = r * np.cos(np.pi / n)
        visor = _bent_visor(0.75 * r, vh, 0.016 * hs, r_in + 0.004 * hs, step)
        b.add("visor", "head", visor, np.array([0.0, eye_y, c[2]]))
    elif kind == "mono_eye":
        r = 0.09 * hs
        c = base + np.array([0.0, 0.95 * r, 0.0])
        b.add("head", "head", revolve(*_densify(*sphere_profile(r, 8), step), max(p["sides"], 10)), c)
        # One big lens on a short barrel along +Z, and an antenna on top.
        lens = revolve(*_densify(*cylinder_profile(0.45 * r, 0.45 * r, 0.38 * r), step), 16)
        b.add("lens", "head", lens, c + np.array([0.0, 0.1 * r, 0.7 * r]), _rot("x", 90))
        b.add("antenna", "head", revolve(*cylinder_profile(0.9 * r, 0.05 * r), 6),
              c + np.array([0.3 * r, 0.8 * r, 0.0]))  # fmt: skip
        b.add("antenna_tip", "head", revolve(*sphere_profile(0.1 * r, 4), 8),
              c + np.array([0.3 * r, 1.75 * r, 0.0]))  # fmt: skip
    else:
        raise ValueError(f"unknown head kind {kind!r}")


def _robot_hand(b: _Builder, jt, p, u, step) -> None:
    hs = 1.2 * p["hand_size"] * u
    w = jt[J("wrist.L")]
    bk, bev = p["bevel_kind"], p["bevel"]
    if p["hand_kind"] == "block":
        half = np.array([0.05, 0.026, 0.045]) * hs
        b.mirror_add("hand", "wrist", box(half, step, bev * half.min(), bk), w + np.array([half[0], 0, 0]))
        return
    # Claw: a palm block, three tapered fingers fanned out along the arm and bent down a little,
    # a thumb towards the front.
    palm = np.array([0.032, 0.026, 0.042]) * hs
    b.mirror_add("palm", "wrist", box(palm, step, bev * palm.min(), bk), w + np.array([palm[0], 0, 0]))
    for k, dz in enumerate((-0.028, 0.0, 0.028)):
        rot = _rot("y", -8.0 * (k - 1)) @ _rot("z", -12.0)
        base = w + np.array([1.7 * palm[0], -0.004 * hs, dz * hs])
        b.mirror_add(f"finger{k}", "wrist", _prong(0.06 * hs, 0.011 * hs, 0.009 * hs, 0.45, step), base, rot)
    base = w + np.array([1.1 * palm[0], -0.006 * hs, 0.7 * palm[2]])
    thumb = _prong(0.055 * hs, 0.01 * hs, 0.009 * hs, 0.5, step)
    b.mirror_add("thumb", "wrist", thumb, base, _rot("y", -55.0))


def _robot_foot(b: _Builder, jt, p, u, step, ground: float) -> None:
    fs = 1.15 * p["foot_size"] * u * (np.sqrt(p["mech_bulk"]) if p["variant"] == "mech" else 1.0)
    a = jt[J("foot.L")]
    heel, toe = 0.06 * fs, 0.18 * fs
    top = a[1] + 0.02 * fs
    half = np.array([0.05 * fs, 0.5 * (top - ground), 0.5 * (heel + toe)])
    v, f = box(half, step, p["bevel"] * min(half[0], half[1]), p["bevel_kind"])
    if p["foot_kind"] == "wedge":
        # The top slopes down towards the toes: heights scale from 1 at the heel to 0.45 at the tip.
        t = np.clip((v[:, 2] + half[2]) / (2 * half[2]), 0.0, 1.0)
        v[:, 1] = -half[1] + (v[:, 1] + half[1]) * (1.0 - 0.55 * t**1.5)
    c = np.array([a[0] + 0.1 * half[0], ground + half[1], a[2] + 0.5 * (toe - heel)])
    b.mirror_add("foot", "foot", (v, f), c)


#: Face budget of a character: a build over it is redone with a coarser grid (see :func:`_capped`).
MAX_FACES = 18_000


def _capped(build, params: dict, name: str) -> Character:
    """Build with the drawn grid step; if the character has more than :data:`MAX_FACES` faces,
    rebuild with the step 1.3x coarser until it fits (``meta["step_scale"]`` records the factor)."""
    scale = 1.0
    while True:
        c = build(params, name, scale)
        if len(c.faces) <= MAX_FACES or scale > 10:
            c.meta["step_scale"] = scale
            return c
        scale *= 1.3


def build_robot(params: dict, name: str = "robot") -> Character:
    """A robot or mech from its parameters (see :func:`sample_params` and the module docstring).

    Parameters
    ----------
    params : from ``sample_params("robot", seed, split)``.
    name : character name.

    Returns
    -------
    Character with rigid (one-hot) weights, one closed shell per piece, ``meta`` holding the
    parameters and the piece list.
    """
    return _capped(_build_robot, params, name)


def _build_robot(params: dict, name: str, step_scale: float) -> Character:
    p = params
    jt = skeleton_joints(p)
    mech = p["variant"] == "mech"
    bulk = p["mech_bulk"] if mech else 1.0
    u = jt[J("head"), 1] / 1.65  # about 1 for an average adult: sizes below read as metres
    step = p["detail"] * jt[J("head"), 1] * 1.1 * step_scale
    bev, bk = p["bevel"], p["bevel_kind"]
    gap = p["joint_gap"]
    b = _Builder()
    tw = p["torso_width"] * bulk

    # Torso: pelvis block, abdomen, chest (tapered towards its bottom); rigid on their joints.
    hip = jt[J("upperleg.L")]
    leg_r = 0.068 * u * p["leg_thickness"] * bulk
    pel_half = np.array([max(hip[0] + 0.5 * leg_r, 0.12 * u * tw), 0.075 * u, 0.1 * u * np.sqrt(tw)])
    pel_c = np.array([0.0, hip[1] + 0.02 * u, jt[0, 2]])
    b.add("pelvis", "pelvis", box(pel_half, step, bev * pel_half.min(), bk), pel_c)
    sl, su, nk = jt[J("spine_lower")], jt[J("spine_upper")], jt[J("neck")]
    ab_len = su[1] - sl[1] + 0.04 * u
    if p["waist_shape"] == "box":
        ab_half = np.array([0.1 * u * tw, 0.5 * ab_len, 0.075 * u * np.sqrt(tw)])
        b.add("abdomen", "spine_lower", box(ab_half, step, bev * ab_half.min(), bk),
              np.array([0.0, 0.5 * (sl[1] + su[1]), sl[2]]))  # fmt: skip
    else:
        ys, rs = _densify(*cylinder_profile(ab_len, 0.085 * u * tw, 0.095 * u * tw, bev * 0.03 * u), step)
        b.add("abdomen", "spine_lower", revolve(ys, rs, p["sides"], sz=0.8 / np.sqrt(tw)),
              np.array([0.0, sl[1] - 0.02 * u, sl[2]]))  # fmt: skip
    ua = jt[J("upperarm.L")]
    arm_r = 0.05 * u * p["arm_thickness"] * (1.15 if mech else 1.0)
    ch_top = nk[1] + 0.01 * u
    ch_bot = su[1] - 0.02 * u
    ch_half = np.array([max(ua[0] - 0.9 * arm_r, 0.12 * u) * (0.85 + 0.15 * tw), 0.5 * (ch_top - ch_bot),
                        0.105 * u * np.sqrt(tw)])  # fmt: skip
    v, f = box(ch_half, step, bev * ch_half.min(), bk)
    t = (v[:, 1] + ch_half[1]) / (2 * ch_half[1])  # 0 at the bottom, 1 at the top
    v[:, 0] *= 1.0 - p["chest_taper"] * (1.0 - t)
    v[:, 2] *= 1.0 - 0.3 * p["chest_taper"] * (1.0 - t)
    ch_c = np.array([0.0, 0.5 * (ch_top + ch_bot), su[2] + 0.015 * u])
    b.add("chest", "spine_upper", (v, f), ch_c)
    # Neck: a cylinder on the neck bone, into the head.
    hd = jt[J("head")]
    n_len = max(hd[1] - nk[1], 0.02 * u) + 0.03 * u
    ys, rs = _densify(*cylinder_profile(n_len, 0.04 * u, 0.035 * u), step)
    b.add("neck", "neck", revolve(ys, rs, p["sides"]), nk - np.array([0.0, 0.01 * u, 0.0]))
    _robot_head(b, jt, p, u, step)

    # Arms: a shoulder piece round the upper-arm joint (on the shoulder bone, so the arm swings
    # inside it), upper arm, optional elbow hinge, forearm, hand.
    sh_r = 1.3 * arm_r
    if p["arm_shape"] == "box":
        sh = box([sh_r, sh_r, sh_r], step, bev * sh_r, bk)
    elif p["arm_shape"] == "cylinder":
        # A drum whose axis runs front to back, like a servo housing.
        ys, rs = _densify(*cylinder_profile(2 * sh_r, sh_r, sh_r, bev * sh_r), step)
        v, f = revolve(ys, rs, max(p["sides"], 8))
        sh = (v @ _rot("x", 90).T + np.array([0.0, 0.0, -sh_r]), f)
    else:
        sh = revolve(*_densify(*sphere_profile(sh_r, 8), step), max(p["sides"], 8))
    b.mirror_add("shoulder", "shoulder", sh, ua + np.array([-0.2 * sh_r, 0.0, 0.0]))
    fa_r = arm_r * p["forearm_bulk"]
    _limb(b, jt, "upperarm", "upperarm", "lowerarm", p["arm_shape"], arm_r, 0.9 * arm_r, gap, step, p)
    _limb(b, jt, "forearm", "lowerarm", "wrist", p["arm_shape"], fa_r, 0.8 * fa_r, gap, step, p)
    _robot_hand(b, jt, p, u, step)

    # Legs: thigh, optional knee hinge, shin, foot; the floor is the foot's sole.
    shin_r = 0.85 * leg_r
    _limb(b, jt, "thigh", "upperleg", "lowerleg", p["leg_shape"], leg_r, 0.85 * leg_r, gap, step, p)
    _limb(b, jt, "shin", "lowerleg", "foot", p["leg_shape"], shin_r, 0.75 * shin_r, gap, step, p)
    ground = jt[J("foot.L"), 1] - 0.075 * u
    _robot_foot(b, jt, p, u, step, ground)

    if p["hinges"]:
        # Hinge drums along each joint's bending axis, on the child segment so they turn in place.
        el, kn = jt[J("lowerarm.L")], jt[J("lowerleg.L")]
        hr = 0.75 * min(arm_r, fa_r)
        drum = _densify(*cylinder_profile(2.6 * hr, hr, hr, 0.2 * hr), step)
        b.mirror_add("elbow_hinge", "lowerarm", revolve(*drum, 12), el - np.array([0.0, 1.3 * hr, 0.0]))
        kr = 0.7 * leg_r
        drum = _densify(*cylinder_profile(2.4 * kr, kr, kr, 0.2 * kr), step)
        b.mirror_add("knee_hinge", "lowerleg", revolve(*drum, 12), kn - np.array([1.2 * kr, 0.0, 0.0]),
                     _rot("z", -90))  # fmt: skip

    # Armour: extra rigid plates on the chest, shoulders and shins.
    if p["chest_plate"]:
        ph = np.array([0.75 * ch_half[0], 0.33 * ch_half[1] + 0.02 * u, 0.018 * u])
        c = ch_c + np.array([0.0, 0.3 * ch_half[1], ch_half[2] + 0.6 * ph[2]])
        b.add("chest_plate", "spine_upper", box(ph, step, 0.6 * ph[2], "round"), c, _rot("x", -8))
    if p["shoulder_pads"] or mech:
        pad = np.array([1.55 * sh_r, 0.028 * u * (1.2 if mech else 1.0), 1.45 * sh_r])
        c = ua + np.array([0.1 * sh_r, 1.05 * sh_r + pad[1], 0.0])
        b.mirror_add(
            "shoulder_pad", "shoulder", box(pad, step, bev * pad[1] + 0.3 * pad[1], bk), c, _rot("z", -18)
        )
    if p["shin_guards"]:
        kn, an = jt[J("lowerleg.L")], jt[J("foot.L")]
        L = float(np.linalg.norm(an - kn))
        gv = box([0.95 * shin_r, 0.38 * L, 0.02 * u], step, 0.012 * u, "round")
        R = bone_frame(kn, an)
        c = kn + 0.45 * (an - kn) + R[:, 2] * (shin_r + 0.012 * u)
        b.mirror_add("shin_guard", "lowerleg", gv, c, R)
    if mech:
        bp = np.array([0.72 * ch_half[0], 0.42 * (ch_top - ch_bot), 0.075 * u * bulk])
        back = ch_c[2] - ch_half[2]
        c = np.array([0.0, ch_c[1] + 0.1 * ch_half[1], back - 0.9 * bp[2]])
        b.add("backpack", "spine_upper", box(bp, step, bev * bp.min() + 0.2 * bp.min(), bk), c)
        er = 0.28 * bp[2]
        for sx in (1.0, -1.0):
            ex = _densify(*cylinder_profile(0.6 * bp[1], er, 1.25 * er, 0.15 * er), step)
            b.add(f"exhaust.{'L' if sx > 0 else 'R'}", "spine_upper", revolve(*ex, 10),
                  np.array([sx * 0.55 * bp[0], c[1] + 0.7 * bp[1], c[2] - 0.1 * bp[2]]))  # fmt: skip
    return _finish(b, jt, p, name)


# ---------------------------------------------------------------------------------------------
# Mannequins
# ---------------------------------------------------------------------------------------------


def _ball_direction(jt: np.ndarray, joint: str) -> np.ndarray:
    """The child bone's direction at a joint (the incoming bone's for end joints)."""
    j = J(joint)
    kids = np.flatnonzero(SK.parents == j)
    d = jt[kids[0]] - jt[j] if len(kids) == 1 else jt[j] - jt[SK.parents[j]]
    return d / np.linalg.norm(d)


def build_mannequin(params: dict, name: str = "mannequin") -> Character:
    """A blocky mannequin from its parameters (see :func:`sample_params` and the module docstring).

    Parameters
    ----------
    params : from ``sample_params("mannequin", seed, split)``.
    name : character name.

    Returns
    -------
    Character: rigid segments and blocks, ball joints with weights blended between the two
    joints they connect, ``meta`` holding the parameters and the piece list.
    """
    return _capped(_build_mannequin, params, name)


def _build_mannequin(params: dict, name: str, step_scale: float) -> Character:
    p = params
    jt = skeleton_joints(p)
    u = jt[J("head"), 1] / 1.65
    step = p["detail"] * jt[J("head"), 1] * 1.1 * step_scale
    sides = p["sides"]
    taper = p["segment_taper"]
    b = _Builder()
    tw = p["torso_width"]
    arm_r = 0.042 * u * p["limb_thickness"]
    leg_r = 0.06 * u * p["limb_thickness"]
    ball = p["ball_size"]

    def ball_mesh(r):
        return revolve(*_densify(*sphere_profile(r, 8), step), sides)

    def add_ball(parent: str, child: str, r: float, side: str = "") -> None:
        c = jt[J(child + side)]
        par = parent + side if parent + side in SK.joint_names else parent  # the hips' parent: pelvis
        b.add_ball(f"ball_{child}{side}", par, child + side, c, _ball_direction(jt, child + side), r,
                   ball_mesh(r))  # fmt: skip

    # Torso: rounded pelvis and chest blocks, a waist capsule between them.
    hip, sl, su, nk, hd = (jt[J(n)] for n in ("upperleg.L", "spine_lower", "spine_upper", "neck", "head"))
    pel_half = np.array([max(hip[0] + 0.3 * leg_r, 0.11 * u) * tw, 0.08 * u, 0.085 * u])
    b.add("pelvis", "pelvis", box(pel_half, step, 0.45 * pel_half.min(), "round"),
          np.array([0.0, hip[1] + 0.02 * u, jt[0, 2]]))  # fmt: skip
    w_len = su[1] - sl[1] + 0.06 * u
    waist = _densify(*capsule_profile(w_len, 0.075 * u * tw, 0.085 * u * tw), step)
    b.add("waist", "spine_lower", revolve(*waist, sides, sz=0.8), np.array([0.0, sl[1] - 0.03 * u, sl[2]]))
    ua = jt[J("upperarm.L")]
    ch_top, ch_bot = nk[1] + 0.005 * u, su[1] - 0.01 * u
    ch_half = np.array([max(ua[0] - ball * arm_r * 1.1, 0.1 * u) * tw, 0.5 * (ch_top - ch_bot), 0.09 * u])
    v, f = box(ch_half, step, 0.4 * ch_half.min(), "round")
    t = (v[:, 1] + ch_half[1]) / (2 * ch_half[1])
    v[:, 0] *= 0.8 + 0.2 * t  # a V-shaped chest, wider at the shoulders
    b.add("chest", "spine_upper", (v, f), np.array([0.0, 0.5 * (ch_top + ch_bot), su[2] + 0.01 * u]))
    # Neck and egg head.
    n_len = max(hd[1] - nk[1], 0.02 * u) + 0.04 * u
    b.add("neck", "neck", revolve(*_densify(*cylinder_profile(n_len, 0.035 * u), step), sides), nk)
    hr = 0.085 * u * p["head_size"]
    egg = revolve(*_densify(*sphere_profile(hr, 12, egg=p["head_egg"], stretch=1.3), step), sides)
    b.add("head", "head", egg, hd + np.array([0.0, 1.05 * hr, 0.012 * u]))
    if p["neck_ball"]:
        add_ball("spine_upper", "neck", 0.045 * u)
    if p["waist_ball"]:
        add_ball("pelvis", "spine_lower", 0.085 * u * tw)

    shape = p["limb_shape"]
    for side in (".L", ".R"):
        sx = 1.0 if side == ".L" else -1.0
        segs = [("upperarm", "lowerarm", arm_r), ("lowerarm", "wrist", 0.9 * arm_r),
                ("upperleg", "lowerleg", leg_r), ("lowerleg", "foot", 0.82 * leg_r)]  # fmt: skip
        for joint, child, r in segs:
            a, c = jt[J(joint + side)], jt[J(child + side)]
            L = float(np.linalg.norm(c - a))
            # The segment runs between the balls, its ends tucked into them.
            ra, rc = ball * r, ball * r * (0.9 if child != "foot" else 0.85)
            s0, s1 = 0.6 * ra, 0.6 * rc
            mesh = shell(shape, L - s0 - s1, r, r * (1 - taper), sides, step, 0.2 * r)
            b.add(f"{joint}{side}", joint + side, mesh, a + s0 * (c - a) / L, bone_frame(a, c))
        # Balls: shoulder, elbow, wrist, hip, knee, ankle.
        add_ball("shoulder", "upperarm", ball * arm_r * 1.05, side)
        add_ball("upperarm", "lowerarm", ball * arm_r * 0.9, side)
        add_ball("lowerarm", "wrist", ball * arm_r * 0.75, side)
        add_ball("pelvis", "upperleg", ball * leg_r, side)
        add_ball("upperleg", "lowerleg", ball * leg_r * 0.85, side)
        add_ball("lowerleg", "foot", ball * leg_r * 0.7, side)
        # Paddle hand, flat and palm down, clear of the wrist ball.
        w = jt[J("wrist" + side)]
        hs = p["hand_size"] * u
        half = np.array([0.055 * hs, 0.012 * hs, 0.038 * hs])
        off = ball * arm_r * 0.75 * 0.7 + half[0]
        b.add(f"hand{side}", "wrist" + side, box(half, step, 0.9 * half[1], "round"),
              w + np.array([sx * off, -0.002 * hs, 0.0]))  # fmt: skip
        if p["hand_kind"] == "mitt":
            th = np.array([0.028 * hs, 0.01 * hs, 0.012 * hs])
            o = w + np.array([sx * (off - 0.4 * half[0]), -0.002 * hs, half[2] + 0.9 * th[2]])
            b.add(f"thumb{side}", "wrist" + side, box(th, step, 0.9 * th[1], "round"), o, _rot("y", -sx * 35))
        # Foot: a rounded wedge, heel behind the ankle, toes in front.
        a = jt[J("foot" + side)]
        fs = p["foot_size"] * u
        ground = a[1] - 0.07 * u
        fh = np.array([0.045 * fs, 0.5 * (a[1] - ground) + 0.01 * u, 0.12 * fs])
        v, f = box(fh, step, 0.35 * min(fh[0], fh[1]), "round")
        t = np.clip((v[:, 2] + fh[2]) / (2 * fh[2]), 0.0, 1.0)
        v[:, 1] = -fh[1] + (v[:, 1] + fh[1]) * (1.0 - 0.5 * t**2)
        b.add(
            f"foot{side}", "foot" + side, (v, f), np.array([a[0], ground + fh[1], a[2] + fh[2] - 0.055 * fs])
        )
    return _finish(b, jt, p, name)


# ---------------------------------------------------------------------------------------------
# Sampling API
# ---------------------------------------------------------------------------------------------


def make_robot(seed: int, split: str = "train") -> Character:
    """One robot / mech of a seed and split: ``build_robot(sample_params("robot", seed, split))``."""
    return build_robot(sample_params("robot", seed, split), name=f"robot-{split}-{seed}")


def make_mannequin(seed: int, split: str = "train") -> Character:
    """One mannequin of a seed and split: ``build_mannequin(sample_params("mannequin", ...))``."""
    return build_mannequin(sample_params("mannequin", seed, split), name=f"mannequin-{split}-{seed}")


def _sample(make, n: int, seed: int, split: str) -> list[Character]:
    if n <= 0:
        raise ValueError(f"n must be positive, got {n}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return [make(int(seed) * 100_000 + i, split) for i in range(n)]


def sample_robots(n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` robots and mechs; item ``i`` is ``make_robot(seed * 100_000 + i, split)``.

    Parameters
    ----------
    n : number of characters.
    seed : base seed (non-negative).
    split : ``"train"`` or ``"test"`` (wider ranges and the test-only ``mono_eye`` head).

    Returns
    -------
    list of Characters (T-pose, canonical frame, rigid weights; see the module docstring).
    """
    return _sample(make_robot, n, seed, split)


def sample_mannequins(n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` blocky mannequins; item ``i`` is ``make_mannequin(seed * 100_000 + i, split)``.

    Parameters
    ----------
    n : number of characters.
    seed : base seed (non-negative).
    split : ``"train"`` or ``"test"`` (wider ranges and the test-only ``mitt`` hand).

    Returns
    -------
    list of Characters (T-pose, canonical frame, ball joints blended, the rest rigid).
    """
    return _sample(make_mannequin, n, seed, split)


def sample_hardsurface(family: str, n: int, seed: int, split: str = "train") -> list[Character]:
    """:func:`sample_robots` or :func:`sample_mannequins` by family name."""
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    return (sample_robots if family == "robot" else sample_mannequins)(n, seed, split)


def timed(family: str, n: int, seed: int, split: str = "train") -> tuple[list[Character], float]:
    """:func:`sample_hardsurface` and the mean wall time per character (seconds)."""
    t0 = time.perf_counter()
    chars = sample_hardsurface(family, n, seed, split)
    return chars, (time.perf_counter() - t0) / n
