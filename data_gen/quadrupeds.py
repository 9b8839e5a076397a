"""Rigged procedural quadrupeds: cat-, dog-, horse- and cow-like animals for training, hippos for
testing, on the 24 joints of :data:`zptlib.core.skeleton.QUADRUPED`.

The paper trains on SMAL animals and tests on hippos; SMAL is not ours to ship, so this module
makes the animals: one smooth closed skin per animal, skinned with exact, deterministic weights.

Frame convention (the quadruped canonical frame)
------------------------------------------------
* metres, **y up**, the animal **faces +z** (spine along z, head at +z, tail at -z), **x = the
  animal's left** (so the ``.L`` legs are at x > 0), a right-handed frame;
* the **feet stand on y = 0** (the soles are flat on the plane) and z = 0 lies halfway between
  the rump and the nose, the animal symmetric about x = 0;
* scaled so that its **body length is 1 m**: nose-to-rump along z, tail excluded (the vertices
  whose summed tail weight is below 0.5; :func:`measure`). Body length, not height, because the
  families differ in leg length by a factor of three (a hippo against a horse) while every
  animal has a trunk, a neck and a head along the spine: length keeps the rigs comparable and
  is what SMAL's shape space varies least;
* rest pose = **standing, legs straight down**, neck and tail in the family's carriage, mouth
  closed; rest orientations are the identity, so a pose is ``(24, 3)`` axis-angle local
  rotations in these axes, as for the human rig (:mod:`zptlib.core.skeleton`).

Geometry
--------
Every bone carries one or more primitives: round cones (two spheres and the cone tangent to
both, iq's exact distance) along the spine, neck, legs and tail, an elliptic cross-section for
the trunk; ellipsoids for the cranium and the paws. Their signed distances are joined by a
polynomial smooth minimum (blend radius about half the smaller primitive's radius), cut by the
half-space y >= 0 (flat soles exactly on the floor: the grid puts y = 0 halfway between two node
layers), and contoured by marching cubes (``skimage.measure.marching_cubes``) on a grid of
``trunk length / 72``, then decimated by quadric edge collapse (:func:`data_gen.remesh.decimate`)
to at most :data:`MAX_FACES` faces. The result is one closed manifold component of about 9,000
to 12,000 faces.

Skinning
--------
Harmonic weights on the surface: every vertex is owned by the bone whose primitive is nearest
(the argmin of the primitive distances, i.e. the union's creases are the borders), vertices
farther than a band (half the owning primitive's radius, at least 2.5 grid steps and at most
0.08 trunk lengths) from another
bone's vertices are fixed one-hot, and each joint's weight solves the graph Laplace equation
(edge weights 1 / length) on the free vertices within two bands of its own vertices, 1 on its
fixed vertices and 0 on the rest of the boundary; the rows are then normalised. Bone heat
(Baran & Popovic 2007) would need a visibility test and igl's python build has no ``bbw``; harmonic weights are what bone
heat reduces to without its distance term, are smooth across every joint, stay in [0, 1], and
are exactly one-hot away from the joints, so a bent knee moves nothing
far from its leg. Along a leg the owner is decided by height instead (above the knee, the knee to the
carpus / hock, below it), so each segment owns the skin between its joints however thick the leg.
Each row then keeps its 4 largest weights, drops those under :data:`PRUNE` (2 %) of its largest
and is renormalised. The support limit is what keeps a knee's weight from leaking across the
belly into the other leg, which one global solve would do (at about 1 %).

Families and parameters
-----------------------
Lengths are fractions of the **trunk length** T (the distance from the hip joints to the
shoulder joints along z) before the final scaling to a 1 m body length; angles in degrees.
Train ranges (a ``"test"`` split widens each by 10 % of its width on either side):

==============  ============  =============  ============  =============  =============  =====================
parameter       cat           dog            horse         cow            hippo          meaning
==============  ============  =============  ============  =============  =============  =====================
trunk_depth     0.45 - 0.55   0.5 - 0.62     0.6 - 0.7     0.62 - 0.75    0.6 - 0.7      chest height
trunk_width     0.34 - 0.42   0.36 - 0.46    0.42 - 0.52   0.5 - 0.62     0.7 - 0.85     chest width
leg_length      0.9 - 1.1     0.85 - 1.1     1.15 - 1.4    0.62 - 0.8     0.45 - 0.55    shoulder / hip height
leg_thickness   0.06 - 0.075  0.065 - 0.085  0.06 - 0.075  0.065 - 0.08   0.12 - 0.15    forearm radius
foot_length     0.2 - 0.26    0.2 - 0.26     0.3 - 0.36    0.28 - 0.34    0.25 - 0.3     carpus height / leg
neck_length     0.3 - 0.4     0.35 - 0.5     0.6 - 0.75    0.3 - 0.42     0.14 - 0.2     neck_1 to head
neck_thickness  0.13 - 0.16   0.14 - 0.18    0.15 - 0.19   0.19 - 0.24    0.3 - 0.35     neck base radius
neck_angle      30 - 50       30 - 50        40 - 55       10 - 25        0 - 10         neck elevation
head_size       0.15 - 0.19   0.13 - 0.17    0.1 - 0.125   0.12 - 0.15    0.22 - 0.26    cranium radius
snout_length    0.05 - 0.1    0.14 - 0.28    0.34 - 0.46   0.2 - 0.28     0.24 - 0.32    snout past cranium
muzzle          0.8 - 0.95    0.85 - 1.1     0.9 - 1.05    1 - 1.2        1.35 - 1.6     snout radius factor
head_pitch      5 - 20        5 - 20         35 - 50       30 - 45        5 - 15         face pitched down
tail_length     0.9 - 1.1     0.45 - 0.85    0.6 - 0.85    0.7 - 0.9      0.12 - 0.2     tail length
tail_thickness  0.035 - 0.05  0.035 - 0.05   0.05 - 0.065  0.025 - 0.035  0.045 - 0.06   tail base radius
tail_angle      -10 - 35      -35 - 20       -70 - -50     -85 - -70      -60 - -40      tail elevation
tail_curl       5 - 20        -5 - 15        -5 - 5        -3 - 3         0 - 10         bend per tail joint
belly           0 - 0.08      -0.08 - 0.04   0 - 0.1       0.06 - 0.18    0 - 0.06       sag x trunk_depth
ear_size        0.07 - 0.1    0.06 - 0.1     0.05 - 0.07   0.045 - 0.06   0.025 - 0.035  ear length
==============  ============  =============  ============  =============  =============  =====================

Fixed per family: the feet (``paw``: cat and dog, an ellipsoid; ``hoof``: horse and cow, a
round cone wider at the floor; ``stump``: hippo, a broad round foot) and the ear carriage
(sideways tilt: cat 15, dog 30, horse 10, cow 75, hippo 35 degrees). Hippos are test-only
(:func:`sample_hippos`): their ``leg_length`` and ``head_size`` ranges lie outside every
family's train and test ranges (broad barrel trunk, very short thick legs, a big broad head, a
short tail). :data:`MEASURED` gives the ranges that the built animals measure
(:func:`measure`; checked by ``tests/test_quadrupeds.py``).

Seeds: item ``i`` of ``sample_quadrupeds(family, n, seed, split)`` is
``make_quadruped(family, seed * 100_000 + i, split)``; the family and the split are mixed into
the random stream. :func:`training_shapes` is the fixed 34-animal training set (SMAL's count:
8 cats, 9 dogs, 9 horses, 8 cows). :func:`gallery` draws one animal per family and a hippo.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve
from scipy.spatial import cKDTree

from data_gen.remesh import decimate
from zptlib.core import mesh as meshlib
from zptlib.core.character import Character
from zptlib.core.skeleton import QUADRUPED

SK = QUADRUPED
J = SK.joint_index
SPLITS = ("train", "test")
FAMILIES = ("cat", "dog", "horse", "cow")
#: Every kind of animal the module builds (hippos are test-only).
KINDS = FAMILIES + ("hippo",)
#: Training animals per family in :func:`training_shapes` (34, SMAL's count).
TRAINING_COUNTS: dict[str, int] = {"cat": 8, "dog": 9, "horse": 9, "cow": 8}
#: Most faces of a built animal (the marching-cubes surface is decimated below it).
MAX_FACES = 12_000
#: Skinning weights under this fraction of a row's largest are dropped (then renormalised).
PRUNE = 0.02
#: Grid step of the implicit surface, as a fraction of the trunk length.
GRID_STEP = 1.0 / 72

#: Train parameter ranges (low, high) per kind; see the module docstring's table.
TRAIN_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "cat": {
        "trunk_depth": (0.45, 0.55), "trunk_width": (0.34, 0.42), "leg_length": (0.9, 1.1),
        "leg_thickness": (0.06, 0.075), "foot_length": (0.2, 0.26), "neck_length": (0.3, 0.4),
        "neck_thickness": (0.13, 0.16), "neck_angle": (30, 50), "head_size": (0.15, 0.19),
        "snout_length": (0.05, 0.1), "muzzle": (0.8, 0.95), "head_pitch": (5, 20),
        "tail_length": (0.9, 1.1), "tail_thickness": (0.035, 0.05), "tail_angle": (-10, 35),
        "tail_curl": (5, 20), "belly": (0.0, 0.08), "ear_size": (0.07, 0.1),
    },
    "dog": {
        "trunk_depth": (0.5, 0.62), "trunk_width": (0.36, 0.46), "leg_length": (0.85, 1.1),
        "leg_thickness": (0.065, 0.085), "foot_length": (0.2, 0.26), "neck_length": (0.35, 0.5),
        "neck_thickness": (0.14, 0.18), "neck_angle": (30, 50), "head_size": (0.13, 0.17),
        "snout_length": (0.14, 0.28), "muzzle": (0.85, 1.1), "head_pitch": (5, 20),
        "tail_length": (0.45, 0.85), "tail_thickness": (0.035, 0.05), "tail_angle": (-35, 20),
        "tail_curl": (-5, 15), "belly": (-0.08, 0.04), "ear_size": (0.06, 0.1),
    },
    "horse": {
        "trunk_depth": (0.6, 0.7), "trunk_width": (0.42, 0.52), "leg_length": (1.15, 1.4),
        "leg_thickness": (0.06, 0.075), "foot_length": (0.3, 0.36), "neck_length": (0.6, 0.75),
        "neck_thickness": (0.15, 0.19), "neck_angle": (40, 55), "head_size": (0.1, 0.125),
        "snout_length": (0.34, 0.46), "muzzle": (0.9, 1.05), "head_pitch": (35, 50),
        "tail_length": (0.6, 0.85), "tail_thickness": (0.05, 0.065), "tail_angle": (-70, -50),
        "tail_curl": (-5, 5), "belly": (0.0, 0.1), "ear_size": (0.05, 0.07),
    },
    "cow": {
        "trunk_depth": (0.62, 0.75), "trunk_width": (0.5, 0.62), "leg_length": (0.62, 0.8),
        "leg_thickness": (0.065, 0.08), "foot_length": (0.28, 0.34), "neck_length": (0.3, 0.42),
        "neck_thickness": (0.19, 0.24), "neck_angle": (10, 25), "head_size": (0.12, 0.15),
        "snout_length": (0.2, 0.28), "muzzle": (1.0, 1.2), "head_pitch": (30, 45),
        "tail_length": (0.7, 0.9), "tail_thickness": (0.025, 0.035), "tail_angle": (-85, -70),
        "tail_curl": (-3, 3), "belly": (0.06, 0.18), "ear_size": (0.045, 0.06),
    },
    "hippo": {
        "trunk_depth": (0.6, 0.7), "trunk_width": (0.7, 0.85), "leg_length": (0.45, 0.55),
        "leg_thickness": (0.12, 0.15), "foot_length": (0.25, 0.3), "neck_length": (0.14, 0.2),
        "neck_thickness": (0.3, 0.35), "neck_angle": (0, 10), "head_size": (0.22, 0.26),
        "snout_length": (0.24, 0.32), "muzzle": (1.35, 1.6), "head_pitch": (5, 15),
        "tail_length": (0.12, 0.2), "tail_thickness": (0.045, 0.06), "tail_angle": (-60, -40),
        "tail_curl": (0, 10), "belly": (0.0, 0.06), "ear_size": (0.025, 0.035),
    },
}  # fmt: skip


def widen(r: dict[str, tuple[float, float]], frac: float = 0.1) -> dict[str, tuple[float, float]]:
    return {k: (lo - frac * (hi - lo), hi + frac * (hi - lo)) for k, (lo, hi) in r.items()}


#: Parameter ranges per split and kind (the test split widens each train range by 10 % a side).
RANGES: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "train": TRAIN_RANGES,
    "test": {k: widen(r) for k, r in TRAIN_RANGES.items()},
}
#: Foot shape per kind.
FOOT_KIND: dict[str, str] = {"cat": "paw", "dog": "paw", "horse": "hoof", "cow": "hoof", "hippo": "stump"}
#: Sideways tilt of the ears per kind, degrees.
EAR_TILT: dict[str, float] = {"cat": 15.0, "dog": 30.0, "horse": 10.0, "cow": 75.0, "hippo": 35.0}

#: What the built animals measure (:func:`measure`), per kind: (low, high). Found on 24 animals
#: per kind (seeds 500-511 of both splits), rounded outwards; ``tests/test_quadrupeds.py`` checks
#: samples. The hippos' legs are shorter and their heads bigger than every family's.
MEASURED: dict[str, dict[str, tuple[float, float]]] = {
    "cat": {"length_height": (0.85, 1.3), "leg_ratio": (0.45, 0.62), "head_size": (0.16, 0.225)},
    "dog": {"length_height": (1.1, 1.5), "leg_ratio": (0.37, 0.56), "head_size": (0.15, 0.215)},
    "horse": {"length_height": (0.87, 1.18), "leg_ratio": (0.48, 0.66), "head_size": (0.14, 0.2)},
    "cow": {"length_height": (1.6, 2.1), "leg_ratio": (0.26, 0.39), "head_size": (0.155, 0.205)},
    "hippo": {"length_height": (1.95, 2.45), "leg_ratio": (0.18, 0.255), "head_size": (0.23, 0.29)},
}

# ---------------------------------------------------------------------------------------------
# Primitives: signed distances (negative inside) on (N, 3) points
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RoundCone:
    """Spheres of radii ``ra``, ``rb`` at ``a``, ``b`` and the cone tangent to both; the x axis is
    stretched by ``sx`` (an elliptic cross-section for the trunk, whose axis lies on x = 0)."""

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    ra: float
    rb: float
    joint: int
    blend: float
    sx: float = 1.0

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """(N,) float64 signed distance of (N, 3) points (exact for ``sx = 1``, a bound otherwise)."""
        s = np.array([self.sx, 1.0, 1.0])
        a, b = np.asarray(self.a) / s, np.asarray(self.b) / s
        q = p / s
        # iq's round cone (https://iquilezles.org/articles/distfunctions/), one square root a point.
        ba = b - a
        l2 = float(ba @ ba)
        rr = self.ra - self.rb
        a2 = l2 - rr * rr
        pa = q - a
        y = pa @ ba
        z = y - l2
        x2 = ((pa * l2 - y[:, None] * ba) ** 2).sum(1)
        y2, z2 = y * y * l2, z * z * l2
        k = np.sign(rr) * rr * rr * x2
        d = np.where(
            np.sign(z) * a2 * z2 > k,
            np.sqrt(x2 + z2) / l2 - self.rb,
            np.where(
                np.sign(y) * a2 * y2 < k,
                np.sqrt(x2 + y2) / l2 - self.ra,
                (np.sqrt(np.maximum(x2 * a2 / l2, 0.0)) + y * rr) / l2 - self.ra,
            ),
        )
        return d * min(self.sx, 1.0)

    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        r = max(self.ra, self.rb)
        ext = np.array([r * self.sx, r, r])
        a, b = np.asarray(self.a), np.asarray(self.b)
        return np.minimum(a, b) - ext, np.maximum(a, b) + ext

    @property
    def radius(self) -> float:
        return float(min(self.ra, self.rb) * min(self.sx, 1.0))


@dataclass(frozen=True)
class Ellipsoid:
    """Axis-aligned ellipsoid of centre ``c`` and semi-axes ``r`` (iq's distance bound)."""

    c: tuple[float, float, float]
    r: tuple[float, float, float]
    joint: int
    blend: float

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """(N,) float64 approximate signed distance of (N, 3) points (exact on the surface)."""
        r = np.asarray(self.r)
        q = p - np.asarray(self.c)
        k0 = np.linalg.norm(q / r, axis=1)
        k1 = np.linalg.norm(q / (r * r), axis=1)
        return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)

    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        c, r = np.asarray(self.c), np.asarray(self.r)
        return c - r, c + r

    @property
    def radius(self) -> float:
        return float(min(self.r))


def _smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    # Polynomial smooth minimum: a fillet of radius ~k where two shapes meet, exact min elsewhere.
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k * 0.25


# ---------------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------------


def _rng(kind: str, split: str, seed: int) -> np.random.Generator:
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    return np.random.default_rng([int(seed), KINDS.index(kind), SPLITS.index(split), 7919])


def sample_params(kind: str, seed: int, split: str = "train") -> dict:
    """Draw the parameters of one animal.

    Parameters
    ----------
    kind : a family of :data:`FAMILIES` or ``"hippo"``.
    seed : non-negative int; the kind and split are mixed into the stream.
    split : ``"train"`` or ``"test"`` (:data:`RANGES`); hippos use their own range in both.

    Returns
    -------
    dict: every parameter of the table (floats), ``family``, ``split`` and ``seed``.
    """
    rng = _rng(kind, split, seed)
    ranges = RANGES["train" if kind == "hippo" else split][kind]
    p: dict = {"family": kind, "split": split, "seed": int(seed)}
    for k, (lo, hi) in ranges.items():
        p[k] = float(rng.uniform(lo, hi))
    return p


# ---------------------------------------------------------------------------------------------
# Rig and primitives of one animal (trunk length T = 1)
# ---------------------------------------------------------------------------------------------


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def build_rig(p: dict) -> tuple[np.ndarray, list]:
    """Rest joints (24, 3) and the primitives of an animal, trunk length 1, hips at z = 0."""
    h = GRID_STEP
    jt = np.zeros((SK.num_joints, 3))
    d, w = p["trunk_depth"], p["trunk_width"]
    sx = w / d
    leg, lt = p["leg_length"], p["leg_thickness"]
    y_leg = leg
    yc = y_leg + 0.15 * d  # trunk axis; the shoulder and hip joints sit a little below it
    y_sp = yc + 0.15 * d
    prims: list = []

    # Spine and trunk: the axis dips under the belly so the back line stays straight.
    zs = [0.0, 1 / 3, 2 / 3, 1.0]
    sag = [0.0, 1.0, 0.8, 0.0]
    ry = [0.44 * d, 0.5 * d, 0.5 * d, 0.48 * d]
    for i, name in enumerate(("pelvis", "spine_1", "spine_2", "spine_3")):
        jt[J(name)] = (0.0, y_sp, zs[i])
    axis = [(0.0, yc - 0.5 * p["belly"] * d * s, z) for z, s in zip(zs, sag)]
    rad = [r + 0.5 * p["belly"] * d * s for r, s in zip(ry, sag)]
    clearance = min(a[1] - r for a, r in zip(axis, rad))
    if clearance < 4 * h:
        raise ValueError(f"the belly touches the floor (clearance {clearance:.3f} trunk lengths); "
                         "raise leg_length or lower trunk_depth / belly")  # fmt: skip
    for i, name in enumerate(("pelvis", "spine_1", "spine_2")):
        prims.append(RoundCone(axis[i], axis[i + 1], rad[i], rad[i + 1], J(name), 0.1 * d, sx))
    # The brisket in front of the shoulders: spine_3's own piece.
    front = (0.0, yc + 0.02 * d, 1.0 + 0.12 * d)
    prims.append(RoundCone(axis[3], front, rad[3], 0.4 * d, J("spine_3"), 0.1 * d, sx))

    # Neck and head.
    na = np.radians(p["neck_angle"])
    u = np.array([0.0, np.sin(na), np.cos(na)])
    n1 = np.array([0.0, yc + 0.2 * d, 1.0 + 0.18 * d])
    nl, nt = p["neck_length"], p["neck_thickness"]
    jt[J("neck_1")] = n1
    jt[J("neck_2")] = n1 + 0.5 * nl * u
    jt[J("head")] = n1 + nl * u
    prims.append(RoundCone(n1 - 0.1 * u, n1 + 0.5 * nl * u, nt, 0.86 * nt, J("neck_1"), 0.5 * nt))
    prims.append(RoundCone(n1 + 0.5 * nl * u, n1 + nl * u, 0.86 * nt, 0.72 * nt, J("neck_2"), 0.3 * nt))
    hs, mz = p["head_size"], p["muzzle"]
    cran = jt[J("head")] + np.array([0.0, 0.15 * hs, 0.55 * hs])
    prims.append(Ellipsoid(tuple(cran), (0.85 * hs, 0.85 * hs, hs), J("head"), 0.3 * hs))
    hp = np.radians(p["head_pitch"])
    f = np.array([0.0, -np.sin(hp), np.cos(hp)])
    dn = np.array([0.0, -np.cos(hp), -np.sin(hp)])  # "down" of the face
    s0 = cran + 0.3 * hs * f + 0.15 * hs * dn
    tip = s0 + (0.55 * hs + p["snout_length"]) * f
    r_tip = max(0.42 * hs * mz, 2.5 * h)
    prims.append(RoundCone(tuple(s0), tuple(tip), 0.62 * hs * mz, r_tip, J("head"), 0.3 * hs))
    jaw = cran + 0.55 * hs * dn + 0.1 * hs * f
    jt[J("jaw")] = jaw
    jaw_tip = tip + 0.55 * r_tip * dn - 0.15 * r_tip * f
    r_jaw = max(0.55 * r_tip, 2.5 * h)
    prims.append(RoundCone(tuple(jaw), tuple(jaw_tip), max(0.35 * hs * mz, r_jaw), r_jaw, J("jaw"), 0.1 * hs))
    et = np.radians(EAR_TILT[p["family"]])
    for sgn in (1.0, -1.0):
        base = cran + np.array([sgn * 0.45 * hs, 0.6 * hs, -0.1 * hs])
        up = unit([sgn * np.sin(et), np.cos(et), -0.25])
        r0 = max(0.35 * p["ear_size"], 2.5 * h)
        end = base + (p["ear_size"] + 0.3 * hs) * up
        prims.append(RoundCone(tuple(base), tuple(end), r0, 2.2 * h, J("head"), 0.03))

    # Tail: four equal bones bending by tail_curl per joint.
    t1 = np.array([0.0, yc + 0.22 * d, -0.3 * d])
    jt[J("tail_1")] = t1
    seg = p["tail_length"] / 4
    ang = np.radians(p["tail_angle"])
    r_base = p["tail_thickness"]
    pos = t1
    for k in range(4):
        a = ang + k * np.radians(p["tail_curl"])
        step = seg * np.array([0.0, np.sin(a), -np.cos(a)])
        nxt = pos + step
        if k < 3:
            jt[J(f"tail_{k + 2}")] = nxt
        r0 = max(r_base * (1 - 0.15 * k), 2.5 * h)
        r1 = max(r_base * (1 - 0.15 * (k + 1)), 2.5 * h)
        start = pos - 0.6 * step if k == 0 else pos
        prims.append(RoundCone(tuple(start), tuple(nxt), r0, r1, J(f"tail_{k + 1}"), 0.5 * r0))
        pos = nxt

    # Legs, straight down; the back legs' hocks sit higher than the front carpi.
    kind = FOOT_KIND[p["family"]]
    for end, z, up_frac, foot_fac, r_top in (("front", 1.0, 0.5, 1.0, 1.3), ("back", 0.0, 0.45, 1.25, 1.7)):
        for s, sgn in (("L", 1.0), ("R", -1.0)):
            # A clear gap between the left and right legs: touching legs pinch the skin.
            x = sgn * max(0.5 * w - 0.8 * lt * r_top, 1.1 * lt * r_top + 2 * h)
            y_foot = leg * p["foot_length"] * foot_fac
            y_low = y_leg - up_frac * (y_leg - y_foot)
            top, low, ft = (x, y_leg, z), (x, y_low, z), (x, y_foot, z)
            jt[J(f"{end}_upper.{s}")] = top
            jt[J(f"{end}_lower.{s}")] = low
            jt[J(f"{end}_foot.{s}")] = ft
            up_start = (x, y_leg + 0.25 * d, z)
            prims.append(RoundCone(up_start, low, r_top * lt, 1.05 * lt, J(f"{end}_upper.{s}"), 0.6 * lt))
            prims.append(RoundCone(low, ft, lt, 0.75 * lt, J(f"{end}_lower.{s}"), 0.4 * lt))
            jf = J(f"{end}_foot.{s}")
            if kind == "paw":
                prims.append(RoundCone(ft, (x, 0.5 * lt, z + 0.3 * lt), 0.7 * lt, 0.65 * lt, jf, 0.3 * lt))
                prims.append(
                    Ellipsoid((x, 0.25 * lt, z + 0.45 * lt), (0.85 * lt, 0.6 * lt, 1.2 * lt), jf, 0.3 * lt)
                )
            elif kind == "hoof":
                prims.append(RoundCone(ft, (x, 0.9 * lt, z), 0.55 * lt, 0.7 * lt, jf, 0.3 * lt))
                prims.append(RoundCone((x, 0.6 * lt, z + 0.1 * lt), (x, -0.3 * lt, z + 0.2 * lt), 0.75 * lt,
                                       0.95 * lt, jf, 0.2 * lt))  # fmt: skip
            else:
                prims.append(RoundCone(ft, (x, 0.2 * lt, z + 0.15 * lt), 0.9 * lt, 1.15 * lt, jf, 0.3 * lt))
    return jt, prims


# ---------------------------------------------------------------------------------------------
# Surface
# ---------------------------------------------------------------------------------------------


def surface(prims: list, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Marching cubes of the smooth union of the primitives cut by y >= 0: (V, 3), (F, 3)."""
    from skimage.measure import marching_cubes

    los, his = zip(*(q.bbox() for q in prims))
    lo, hi = np.min(los, 0), np.max(his, 0)
    nx = int(np.ceil(max(abs(lo[0]), abs(hi[0])) / h)) + 3
    xs = np.arange(-nx, nx + 1) * h  # symmetric about x = 0
    ys = (np.arange(-2, int(np.ceil(hi[1] / h)) + 4) + 0.5) * h  # y = 0 halfway between two nodes
    zs = np.arange(int(np.floor(lo[2] / h)) - 3, int(np.ceil(hi[2] / h)) + 4) * h
    field = np.full((len(xs), len(ys), len(zs)), 1.0, dtype=np.float64)
    for q in prims:
        blo, bhi = q.bbox()
        pad = q.blend + 2 * h
        sl = []
        for ax, g in enumerate((xs, ys, zs)):
            i0 = int(np.searchsorted(g, blo[ax] - pad))
            i1 = int(np.searchsorted(g, bhi[ax] + pad, side="right"))
            sl.append(slice(i0, i1))
        gx, gy, gz = np.meshgrid(xs[sl[0]], ys[sl[1]], zs[sl[2]], indexing="ij")
        pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], 1)
        sub = field[sl[0], sl[1], sl[2]]
        field[sl[0], sl[1], sl[2]] = _smin(sub, q.sdf(pts).reshape(sub.shape), q.blend)
    field = np.maximum(field, -ys[None, :, None])  # flat soles on the floor
    v, f, _, _ = marching_cubes(field, level=0.0, spacing=(h, h, h))
    v = v + np.array([xs[0], ys[0], zs[0]])
    f = np.ascontiguousarray(f, dtype=np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() < 0:
        f = f[:, ::-1].copy()  # outward normals
    v, f = meshlib.remove_small_components(v, f, min_vertices=30)
    return v, f


def is_closed(f: np.ndarray) -> bool:
    und = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(und, axis=0, return_counts=True)
    return bool((counts == 2).all())


def decimate_closed(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Decimate below :data:`MAX_FACES`; an edge collapse now and then pinches two sheets (an ear
    tip) into a non-manifold edge, so a few slightly smaller targets are tried in turn."""
    for k in range(6):
        dv, df = decimate(v, f, target_vertices=MAX_FACES // 2 - 2 - 60 * k)
        if is_closed(df):
            break
    return dv, df


# ---------------------------------------------------------------------------------------------
# Skinning
# ---------------------------------------------------------------------------------------------


def _harmonic_weights(
    v: np.ndarray, f: np.ndarray, prims: list, jt: np.ndarray, lt: float, h: float
) -> np.ndarray:
    """(V, 24) float64 harmonic skinning weights (see the module docstring), <= 4 per row."""
    NJ = SK.num_joints
    dist = np.stack([q.sdf(v) for q in prims], 1)  # (V, P)
    owner_prim = dist.argmin(1)
    owner = np.array([q.joint for q in prims])[owner_prim]
    # Along a leg the joint planes decide, not the primitives' sizes: a short thick leg (a hippo's)
    # would otherwise hide its lower segment inside the knee's and the foot's spheres.
    for end in ("front", "back"):
        for s in ("L", "R"):
            up, low, ft = (J(f"{end}_{seg}.{s}") for seg in ("upper", "lower", "foot"))
            leg = np.flatnonzero(np.isin(owner, (up, low, ft)))
            y = v[leg, 1]
            # The shin is the tube under the knee; a leg-owned vertex outside it is the thigh's bulge.
            tube = np.linalg.norm(v[leg][:, [0, 2]] - jt[low, [0, 2]], axis=1) < 1.15 * lt
            owner[leg] = np.where(y <= jt[ft, 1], ft, np.where((y <= jt[low, 1]) & tube, low, up))
    return harmonic_from_owner(v, f, prims, owner_prim, owner, h, NJ)


def harmonic_from_owner(
    v: np.ndarray, f: np.ndarray, prims: list, owner_prim: np.ndarray, owner: np.ndarray, h: float, NJ: int
) -> np.ndarray:
    """(V, NJ) float64 harmonic skinning weights from each vertex's owning primitive and joint (the
    module docstring's "Skinning" after the owner is decided), <= 4 per row, rows summing to 1."""
    V = len(v)
    band = np.clip(0.5 * np.array([q.radius for q in prims])[owner_prim], 2.5 * h, 0.08)
    # Distance to the nearest vertex of another bone.
    near_other = np.full(V, np.inf)
    for j in np.unique(owner):
        mine = owner == j
        if mine.all():
            continue
        dd, _ = cKDTree(v[~mine]).query(v[mine])
        near_other[mine] = dd
    # A bone with no vertex a full band away from the others (a short thick neck bone) still gets a
    # fixed core: its vertices farthest from the others.
    for j in np.unique(owner):
        mine = owner == j
        band[mine] = np.minimum(band[mine], 0.7 * near_other[mine].max())
    fixed = near_other > band
    W = np.zeros((V, NJ))
    W[fixed, owner[fixed]] = 1.0
    free = ~fixed
    if free.any():
        e = meshlib.unique_edges(f, V)
        wl = 1.0 / np.maximum(np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1), 1e-9)
        A = sp.coo_matrix(
            (np.r_[wl, wl], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(V, V)
        ).tocsr()
        L = (sp.diags(np.asarray(A.sum(1)).ravel()) - A).tocsr()
        # A tiny pull towards the owner keeps a free island with no fixed neighbour well posed.
        eps = 1e-8 * float(L.diagonal().mean())
        fi = np.flatnonzero(free)
        for j in np.unique(owner):
            # Joint j's weight lives on its own vertices and the free ones within two bands of
            # them (zero beyond): harmonic there, so it cannot leak round the belly to another leg.
            dd, _ = cKDTree(v[owner == j]).query(v[fi])
            S = fi[dd < 2.0 * band[fi]]
            if len(S) == 0:
                continue
            src = np.flatnonzero(fixed & (owner == j))
            rhs = -(L[S][:, src] @ np.ones(len(src))) + eps * (owner[S] == j)
            sol = spsolve((L[S][:, S] + eps * sp.eye(len(S))).tocsc(), rhs)
            W[S, j] = np.clip(np.atleast_1d(sol), 0.0, None)
    # Keep the four largest weights of each row.
    if NJ > 4:
        cut = np.partition(W, NJ - 4, axis=1)[:, NJ - 4][:, None]
        order = np.argsort(-W, axis=1, kind="stable")
        keep = np.zeros_like(W, dtype=bool)
        np.put_along_axis(keep, order[:, :4], True, axis=1)
        W = np.where(keep & (W >= cut), W, 0.0)
    # Traces (a harmonic weight decays but never vanishes inside its support) are dropped.
    W = np.where(W >= PRUNE * W.max(1, keepdims=True), W, 0.0)
    return W / W.sum(1, keepdims=True)


# ---------------------------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class QuadrupedMeasurements:
    """What an animal's mesh and rig measure (rest pose, metres).

    Attributes
    ----------
    body_length : nose-to-rump extent along z of the vertices whose summed tail weight is < 0.5.
    height : top of the surface above the floor, ``max y - min y``.
    length_height : ``body_length / height``.
    leg_ratio : mean height of the four upper leg joints (shoulders, hips) above the floor, over
        ``body_length`` (legs are straight down, so this is the leg length).
    head_size : geometric mean of the bounding-box sides of the ``head`` part (jaw included), over
        ``body_length``.
    tail_ratio : largest bounding-box side of the ``tail`` part over ``body_length``.
    num_faces : triangles.
    num_components : connected components of the face graph.
    closed : every edge is shared by exactly two faces.
    """

    body_length: float
    height: float
    length_height: float
    leg_ratio: float
    head_size: float
    tail_ratio: float
    num_faces: int
    num_components: int
    closed: bool

    def as_dict(self) -> dict:
        """Plain ``{name: float | int | bool}`` (JSON-serialisable)."""
        return asdict(self)


def measure_body_length(vertices: np.ndarray, weights: np.ndarray) -> tuple[float, float, float]:
    tail = weights[:, [J(f"tail_{k}") for k in range(1, 5)]].sum(1)
    z = vertices[tail < 0.5, 2]
    return float(z.max() - z.min()), float(z.min()), float(z.max())


def measure(c: Character) -> QuadrupedMeasurements:
    """Measure a quadruped :class:`~zptlib.core.character.Character` (see :class:`QuadrupedMeasurements`)."""
    if c.skeleton is not SK:
        raise ValueError(f"measure needs a quadruped character, got skeleton {c.skeleton.name!r}")
    v = c.vertices.astype(np.float64)
    length, _, _ = measure_body_length(v, c.weights)
    labels = c.part_labels()
    head = v[labels == SK.part_index("head")]
    tail = v[labels == SK.part_index("tail")]
    height = float(v[:, 1].max() - v[:, 1].min())
    legs = [J(f"{e}_upper.{s}") for e in ("front", "back") for s in ("L", "R")]
    return QuadrupedMeasurements(
        body_length=length,
        height=height,
        length_height=length / height,
        leg_ratio=float((c.joints[legs, 1] - v[:, 1].min()).mean() / length),
        head_size=float(np.prod(np.ptp(head, 0)) ** (1 / 3) / length) if len(head) else 0.0,
        tail_ratio=float(np.ptp(tail, 0).max() / length) if len(tail) else 0.0,
        num_faces=int(len(c.faces)),
        num_components=int(meshlib.connected_components(c.faces, len(v))[0]),
        closed=is_closed(c.faces),
    )


# ---------------------------------------------------------------------------------------------
# Building
# ---------------------------------------------------------------------------------------------


def build_quadruped(params: dict, name: str = "quadruped") -> Character:
    """Build the rigged animal of a parameter dict (from :func:`sample_params`).

    Parameters
    ----------
    params : every parameter of the kind's table plus ``family`` (and, for the meta, ``split``
        and ``seed``).
    name : the character's name.

    Returns
    -------
    Character with ``skeleton=QUADRUPED`` in the quadruped canonical frame (module docstring):
    vertices (V, 3) float32, faces (F, 3) int64 with F <= :data:`MAX_FACES`, weights (V, 24)
    float32 (rows sum to 1, at most 4 non-zeros), joints (24, 3) float32; ``meta`` holds family,
    split, seed, the parameters, the scale from trunk units to metres and the measurements.
    """
    kind = params.get("family")
    if kind not in KINDS:
        raise ValueError(f"params['family'] must be one of {KINDS}, got {kind!r}")
    missing = [k for k in TRAIN_RANGES[kind] if k not in params]
    if missing:
        raise ValueError(f"params miss {missing}")
    bad = [k for k in TRAIN_RANGES[kind] if not np.isfinite(params[k])]
    if bad:
        raise ValueError(f"params {bad} are not finite")
    h = GRID_STEP
    jt, prims = build_rig(params)
    v, f = surface(prims, h)
    if len(f) > MAX_FACES:
        v, f = decimate_closed(v, f)
    W = _harmonic_weights(v, f, prims, jt, params["leg_thickness"], h)
    length, zmin, zmax = measure_body_length(v, W)
    scale = 1.0 / length
    shift = np.array([0.0, -v[:, 1].min(), -0.5 * (zmin + zmax)])
    v = (v + shift) * scale
    jt = (jt + shift) * scale
    meta = {
        "family": kind,
        "split": params.get("split", "train"),
        "seed": params.get("seed"),
        "params": {k: float(params[k]) for k in TRAIN_RANGES[kind]},
        "foot_kind": FOOT_KIND[kind],
        "scale": float(scale),
        "frame": "quadruped: y up, facing +z, x = left, feet on y = 0, body length 1 m",
    }
    c = Character(v, f, W, jt, name=name, meta=meta, skeleton=SK)
    c.meta["measurements"] = measure(c).as_dict()
    return c


def make_quadruped(kind: str, seed: int, split: str = "train") -> Character:
    """One animal of a kind, seed and split: ``build_quadruped(sample_params(kind, seed, split))``."""
    return build_quadruped(sample_params(kind, seed, split), name=f"{kind}-{split}-{seed}")


def sample_quadrupeds(family: str, n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` animals of a training family; item ``i`` is ``make_quadruped(family, seed * 100_000 + i, split)``.

    Parameters
    ----------
    family : one of :data:`FAMILIES` (hippos: :func:`sample_hippos`).
    n : number of animals (positive).
    seed : base seed (non-negative).
    split : ``"train"`` or ``"test"`` (ranges widened by 10 % a side).

    Returns
    -------
    list of Characters (quadruped canonical frame, standing, body length 1 m).
    """
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES} (hippos: sample_hippos), got {family!r}")
    return _sample(family, n, seed, split)


def sample_hippos(n: int, seed: int) -> list[Character]:
    """``n`` test-only hippos (split ``"test"``); item ``i`` is ``make_quadruped("hippo", seed * 100_000 + i, "test")``.

    Returns
    -------
    list of Characters; their leg length and head size lie outside every training family's range.
    """
    return _sample("hippo", n, seed, "test")


def _sample(kind: str, n: int, seed: int, split: str) -> list[Character]:
    if not isinstance(n, (int, np.integer)) or n <= 0:
        raise ValueError(f"n must be a positive int, got {n!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    return [make_quadruped(kind, int(seed) * 100_000 + i, split) for i in range(n)]


def training_shapes(seed: int = 0) -> list[Character]:
    """The 34 training animals (SMAL's count): :data:`TRAINING_COUNTS` per family, split ``"train"``."""
    out: list[Character] = []
    for fam in FAMILIES:
        out += sample_quadrupeds(fam, TRAINING_COUNTS[fam], seed, "train")
    return out


def average_quadruped() -> Character:
    """The quadruped pose prior's avatar, as the average human is the human prior's: every
    parameter at the mean of the four training families' range midpoints (:data:`TRAIN_RANGES`),
    dog-like paws and ears; split ``"train"``, named ``"average-quadruped"``.

    The prior's losses and pose-code fits are measured on this animal's joints (in cm of a 1 m
    body length), so it must not be a test animal: hippos take no part in it.
    """
    p: dict = {"family": "dog", "split": "train", "seed": 0}
    for k in TRAIN_RANGES[FAMILIES[0]]:
        p[k] = float(np.mean([np.mean(TRAIN_RANGES[f][k]) for f in FAMILIES]))
    return build_quadruped(p, name="average-quadruped")


def main(argv: list[str] | None = None) -> int:
    """``python -m data_gen.quadrupeds [--avatar PATH.npz] [--gallery PATH.png]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m data_gen.quadrupeds", description=__doc__.split("\n")[0])
    ap.add_argument("--avatar", type=Path, help="write average_quadruped() here (Character.save, .npz)")
    ap.add_argument("--gallery", type=Path, help="write the gallery PNG here")
    args = ap.parse_args(argv)
    if args.avatar is None and args.gallery is None:
        ap.error("nothing to do: give --avatar and/or --gallery")
    if args.avatar is not None:
        if args.avatar.exists():
            ap.error(f"{args.avatar} exists; remove it first")
        args.avatar.parent.mkdir(parents=True, exist_ok=True)
        average_quadruped().save(args.avatar)
        print(f"wrote {args.avatar}")
    if args.gallery is not None:
        print(f"wrote {gallery(args.gallery)}")
    return 0


# ---------------------------------------------------------------------------------------------
# Gallery
# ---------------------------------------------------------------------------------------------


def draw_view(ax, c: Character, view: str, colors: np.ndarray) -> None:
    from matplotlib.collections import PolyCollection

    v = c.vertices.astype(np.float64)
    tri = v[c.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    # Orthographic views: "front" looks at the face (from +z; the animal's left on the right),
    # "side" at its left flank (from +x; head to the right).
    if view == "front":
        uv, depth, toward = tri[..., [0, 1]] * [-1, 1], tri[..., 2].mean(1), np.array([0, 0, 1.0])
    else:
        uv, depth, toward = tri[..., [2, 1]], tri[..., 0].mean(1), np.array([1.0, 0, 0])
    vis = n @ toward > 0
    order = np.argsort(depth[vis])  # painter's algorithm: far faces first
    light = unit(toward + np.array([0.3, 0.8, 0.3]))
    shade = 0.35 + 0.65 * np.clip(n[vis] @ light, 0, 1)
    fc = np.clip(colors[vis][:, :3] * shade[:, None], 0, 1)
    ax.add_collection(
        PolyCollection(uv[vis][order], facecolors=fc[order], edgecolors=fc[order], linewidths=0.3)
    )
    ax.set_xlim(uv[..., 0].min() - 0.05, uv[..., 0].max() + 0.05)
    ax.set_ylim(-0.05, uv[..., 1].max() + 0.05)
    ax.set_aspect("equal")
    ax.axis("off")


def gallery(path: str | Path, seed: int = 0) -> Path:
    """Write a PNG of one animal per family and a hippo, front and side views, coloured by part.

    Parameters
    ----------
    path : output ``.png`` path (its directory must exist).
    seed : base seed of the animals.

    Returns
    -------
    The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"directory {path.parent} does not exist")
    animals = [sample_quadrupeds(fam, 1, seed)[0] for fam in FAMILIES] + sample_hippos(1, seed)
    cmap = plt.get_cmap("tab20")
    part_rgb = np.array([cmap(k % 20) for k in range(SK.num_parts)])
    fig, axes = plt.subplots(2, len(animals), figsize=(2.6 * len(animals), 4.6))
    for i, c in enumerate(animals):
        colors = part_rgb[c.part_labels()[c.faces[:, 0]]]
        draw_view(axes[0, i], c, "side", colors)
        draw_view(axes[1, i], c, "front", colors)
        m = measure(c)
        axes[0, i].set_title(
            f"{c.meta['family']}  legs {m.leg_ratio:.2f}  head {m.head_size:.2f}\n"
            f"{m.num_faces} faces, {m.num_components} comp.",
            fontsize=8,
        )
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


if __name__ == "__main__":
    raise SystemExit(main())
