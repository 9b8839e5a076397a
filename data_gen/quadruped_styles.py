"""Stylized quadrupeds: training-family animals with exaggerated proportions and accessories, for
the rest-pose set the quadruped shape module trains on (the paper's ~80 stylized quadrupeds).

Each character is a rigged :class:`~zptlib.core.character.Character` on :data:`zptlib.core.skeleton.QUADRUPED`
in the quadruped canonical frame (:mod:`data_gen.quadrupeds`: y up, facing +z, x = the animal's
left, feet on y = 0, body length 1 m) with exact skinning weights: the body is an animal of
:func:`data_gen.quadrupeds.build_quadruped` (its harmonic weights unchanged) and every accessory
is a set of separate closed shells, each rigid (one-hot weight) to one joint, so LBS and the part
labels (argmax of the part-summed weights) stay exact and the character is a multi-component mesh
as game characters are. Every shell is closed and outward-facing, so winding-number occupancy
stays meaningful.

Body
----
A family of :data:`data_gen.quadrupeds.FAMILIES` (cat, dog, horse, cow; never a hippo):
``FAMILIES[seed % 4]``, so consecutive seeds cycle through them and every set of ``n`` holds
``n / 4`` of each; its parameters drawn by :func:`~data_gen.quadrupeds.sample_params` (the
style's split) and then exaggerated by one or more *looks* (each drawn independently; at least
one, ``big_head`` when none was drawn). Multipliers apply to the sampled value, except ``big_head``'s, which
multiplies the family's train-range midpoint so that every big head is larger than any head of
its family: the midpoint times 1.4 is above each family's upper bound by 23 % or more, and the
built head (snout and ears included, over a body length that grows with it) measures above every
animal of the family (:data:`data_gen.quadrupeds.MEASURED`; from 1.3 a few horses did not) unless
a stubby snout shortens it (a horse's head is mostly snout; its cranium is still the bigger):

================  ===========  ==========================================================
look              probability  parameters (``data_gen.quadrupeds`` units: trunk lengths)
================  ===========  ==========================================================
big_head          0.6          head_size = midpoint x 1.4 - 2.0; ear_size x 1.0 - 1.3
chunky_legs       0.3          leg_thickness x 1.4 - 1.8, leg_length x 0.75 - 0.9
spindly_legs      0.3          leg_thickness x 0.6 - 0.75, leg_length x 1.1 - 1.3
long_neck         0.25         neck_length x 1.4 - 1.8
short_neck        0.25         neck_length x 0.45 - 0.65
long_snout        0.25         snout_length x 1.3 - 1.7 (a cartoon snout)
stubby_snout      0.25         snout_length x 0.3 - 0.6, muzzle x 1.1 - 1.35 (a cartoon snout)
chubby            0.3          trunk_width x 1.15 - 1.35, trunk_depth x 1.05 - 1.2
================  ===========  ==========================================================

(the legs, the necks and the snouts are one draw each, so the two looks of a pair never meet).
Two guards follow: ``leg_thickness >= 0.045`` (thinner legs fall under three grid steps of the
implicit surface) and ``leg_length >= (0.35 + max(belly, 0)) * trunk_depth + 6 / 72`` (the belly
clears the floor by six grid steps; ``build_quadruped`` refuses a belly on the floor).

Accessories
-----------
Built from the rig's joints, the body's primitives (:func:`data_gen.quadrupeds.build_rig`: cranium,
snout, jaw, ears, neck and trunk axes) and its surface (cross-sections of the mesh, so a slab lies
on the back it covers), in metres of the 1 m body before the final re-normalisation; ``hs`` is
the cranium's half-length, ``nt`` the neck's base radius, ``T`` the trunk length (hips to
shoulders), ``d`` the trunk depth. Tubes and wings start a little inside the body, so they look
attached; the slabs (saddle, armour) lie 3 mm above its cross-sections and the collar touches the
neck where it is widest (less than 5 % of their vertices inside the body, tested).

=========  ===========================================================  =====================
kind       shape and parameters                                         skinning (rigid)
=========  ===========================================================  =====================
horns      two tapered curved tubes from the top of the cranium, bull   head
           (out, up, curl -0.5 - 0.6; p = 0.65) or ram (a spiral of
           1.5 - 1.8 half-turns); length 1.3 - 2.6 hs, base radius 0.22
           - 0.35 hs
antlers    two branching tubes: a beam of 0.18 - 0.35 m (a rack, not   head
           scaled by the skull), radius 0.06 - 0.09 of it, 2 - 3 tines
           each of 0.25 - 0.45 beam  (test only)
saddle     a curved slab following the back's cross-sections, 0.35 -   the spine joint
           0.5 T long, down to 55 - 80 degrees either side of the top,  nearest its centre
           12 - 22 mm thick, raised cantle and pommel; with p = 0.6     (spine_1 / spine_2)
           stirrup straps down the flanks and a ring each
wings      two swept flat wings from the top of the shoulders: span     spine_3
           0.4 - 0.7 m, root chord 0.18 - 0.3 m, rise 0.1 - 0.3 m,
           sweep 0.1 - 0.35, 12 - 20 mm thick  (test only)
big_ears   two flat ellipsoids at the ear bases, 2.2 - 3.5 times the    head
           ear, upright (10 - 30 degrees from vertical) or hanging
           (p = 0.4; 100 - 130 degrees, from the side of the skull)
mane       6 - 9 tufts (tapered tubes leaning back) along the top of    neck_1 / neck_2 (the
           the neck, 0.8 - 1.6 nt long                                  neck joint under each)
tusks      two tapered tubes from the front of the lower jaw curving    jaw
           out, forwards and up, 1.2 - 2.2 hs long, base radius 0.12 -
           0.2 hs
collar     a torus round the neck 0.2 - 0.45 of the way up it, tube     neck_1
           radius 0.1 - 0.18 nt, touching the skin; with p = 0.5 a bell
           under it
armour     4 - 6 overlapping curved plates along the back from the      the spine joint
           rump to the withers, 40 - 65 degrees either side of the      nearest each plate
           top, 10 - 20 mm thick; with p = 0.5 a spike on each          (pelvis .. spine_3)
=========  ===========================================================  =====================

A style wears 1, 2 or 3 accessories (p = 0.35, 0.4, 0.25), never two of :data:`EXCLUSIVE`;
``wings`` and ``antlers`` (:data:`TEST_ONLY_KINDS`) appear only in the ``"test"`` split, where
every style wears one of them, so a test set measures generalisation to unseen accessory kinds
(as :mod:`data_gen.accessories` does for the humans). Each accessory has at most about 1,100
faces, the body at most 12,000: a character has at most :data:`MAX_FACES` = 15,000.

Frame and measurements
----------------------
After the accessories are added the character is re-normalised to the frame convention with the
accessories **included**: its body length (nose-to-rump extent along z of every vertex whose
summed tail weight is below 0.5, which is every accessory vertex: tusks in front of the nose
count) is 1 m, z = 0 halfway, and the feet stand on y = 0 (no accessory reaches below 2 cm: a
hanging shell is shrunk about its anchor if it would). Included because that is what
:func:`data_gen.quadrupeds.measure`, the kit's frame checks and any real rigged animal given to
the kit see: the whole mesh. ``meta["measurements"]`` is ``measure`` of the whole character
(several components, the head part including horns or ears), ``meta["body_measurements"]``
``measure`` of the body alone in the same final frame (its body length is then at most 1 m).

Seeds: item ``i`` of ``sample_stylized_quadrupeds(n, seed, split)`` is
``make_stylized_quadruped(seed * 100_000 + i, split)``; the split is mixed into the random
stream, each accessory draws from its own stream (seed, split, kind), and the body from
``sample_params(family, body_seed, split)`` with a ``body_seed`` drawn from the style's stream.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from data_gen import quadrupeds as quads
from data_gen.accessories import ellipsoid, thick_sheet
from zptlib.core.character import Character
from zptlib.core.skeleton import QUADRUPED

SK = QUADRUPED
J = SK.joint_index
SPLITS = quads.SPLITS
#: Accessory kinds of the training split (and of the test split).
TRAIN_KINDS: tuple[str, ...] = ("horns", "saddle", "big_ears", "mane", "tusks", "collar", "armour")
#: Accessory kinds of the test split only (out of distribution for a model trained on the train split).
TEST_ONLY_KINDS: tuple[str, ...] = ("wings", "antlers")
#: Every accessory kind.
ACCESSORY_KINDS: tuple[str, ...] = TRAIN_KINDS + TEST_ONLY_KINDS
#: Pairs never worn together (they would occupy the same place).
EXCLUSIVE: tuple[frozenset, ...] = tuple(
    frozenset(p) for p in [("horns", "antlers"), ("saddle", "armour"), ("wings", "armour")]
)
#: The looks (exaggerated proportions) a body can take; see the module docstring's table.
LOOKS: tuple[str, ...] = (
    "big_head", "chunky_legs", "spindly_legs", "long_neck", "short_neck", "long_snout", "stubby_snout", "chubby",
)  # fmt: skip
#: Most faces of a stylized character (body <= 12,000 plus accessories).
MAX_FACES = 15_000
#: No accessory vertex lies below this height (metres): the feet alone stand on the floor.
FLOOR_CLEARANCE = 0.02
#: Thinnest leg (trunk lengths): about three grid steps of the body's implicit surface.
MIN_LEG_THICKNESS = 0.045

# Multiplier ranges per look: parameter -> (low, high); big_head's head_size multiplies the
# family's train-range midpoint, every other factor the sampled value.
_LOOK_FACTORS: dict[str, dict[str, tuple[float, float]]] = {
    "big_head": {"head_size": (1.4, 2.0), "ear_size": (1.0, 1.3)},
    "chunky_legs": {"leg_thickness": (1.4, 1.8), "leg_length": (0.75, 0.9)},
    "spindly_legs": {"leg_thickness": (0.6, 0.75), "leg_length": (1.1, 1.3)},
    "long_neck": {"neck_length": (1.4, 1.8)},
    "short_neck": {"neck_length": (0.45, 0.65)},
    "long_snout": {"snout_length": (1.3, 1.7)},
    "stubby_snout": {"snout_length": (0.3, 0.6), "muzzle": (1.1, 1.35)},
    "chubby": {"trunk_width": (1.15, 1.35), "trunk_depth": (1.05, 1.2)},
}
# One independent draw per group: (probability of each look, ...); the rest of the mass is "none".
_LOOK_GROUPS: tuple[tuple[tuple[str, float], ...], ...] = (
    (("big_head", 0.6),),
    (("chunky_legs", 0.3), ("spindly_legs", 0.3)),
    (("long_neck", 0.25), ("short_neck", 0.25)),
    (("long_snout", 0.25), ("stubby_snout", 0.25)),
    (("chubby", 0.3),),
)


# ---------------------------------------------------------------------------------------------
# The style of one character
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class QuadrupedStyle:
    """What a stylized quadruped is made of (drawn by :func:`sample_style`, built by
    :func:`build_stylized_quadruped`).

    Attributes
    ----------
    seed : the style's seed (also seeds the accessories' shapes).
    split : ``"train"`` or ``"test"`` (test: widened body ranges and a test-only accessory).
    family : one of :data:`data_gen.quadrupeds.FAMILIES`.
    body_seed : seed of the family's parameters (``sample_params(family, body_seed, split)``).
    looks : looks of :data:`LOOKS`.
    factors : parameter -> multiplier of the looks (``head_size``: of the family's midpoint).
    accessories : kinds of :data:`ACCESSORY_KINDS`, in that order.
    """

    seed: int
    split: str
    family: str
    body_seed: int
    looks: tuple[str, ...] = ()
    factors: dict = field(default_factory=dict)
    accessories: tuple[str, ...] = ()

    def __post_init__(self):
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {self.seed!r}")
        if self.split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {self.split!r}")
        if self.family not in quads.FAMILIES:
            raise ValueError(
                f"family must be a training family {quads.FAMILIES} (never a hippo), got {self.family!r}"
            )
        bad = [k for k in self.looks if k not in LOOKS]
        if bad:
            raise ValueError(f"unknown looks {bad}; looks are {LOOKS}")
        bad = [k for k in self.factors if k not in quads.TRAIN_RANGES[self.family]]
        if bad:
            raise ValueError(f"factors name unknown parameters {bad}")
        bad = [k for k in self.accessories if k not in ACCESSORY_KINDS]
        if bad:
            raise ValueError(f"unknown accessory kinds {bad}; kinds are {ACCESSORY_KINDS}")
        if len(set(self.accessories)) != len(self.accessories):
            raise ValueError(f"accessories repeat a kind: {self.accessories}")
        clash = [tuple(sorted(p)) for p in EXCLUSIVE if p <= set(self.accessories)]
        if clash:
            raise ValueError(f"accessories {clash} cannot be worn together")
        if self.split == "train" and set(self.accessories) & set(TEST_ONLY_KINDS):
            raise ValueError(
                f"test-only accessories {sorted(set(self.accessories) & set(TEST_ONLY_KINDS))} "
                "in the train split"
            )

    def as_dict(self) -> dict:
        """Plain JSON-serialisable dict."""
        d = asdict(self)
        d["looks"], d["accessories"] = list(self.looks), list(self.accessories)
        return d


def _check_seed(seed) -> int:
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    return int(seed)


def _check_split(split) -> str:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return split


def _draw_accessories(rng: np.random.Generator, split: str) -> tuple[str, ...]:
    n = int(rng.choice([1, 2, 3], p=[0.35, 0.4, 0.25]))
    pool = TRAIN_KINDS if split == "train" else ACCESSORY_KINDS
    chosen: list[str] = [str(rng.choice(TEST_ONLY_KINDS))] if split == "test" else []
    while len(chosen) < n:
        ok = [k for k in pool if k not in chosen and not any(frozenset((k, c)) in EXCLUSIVE for c in chosen)]
        if not ok:
            break
        chosen.append(str(rng.choice(ok)))
    return tuple(k for k in ACCESSORY_KINDS if k in chosen)


def sample_style(seed: int, split: str = "train") -> QuadrupedStyle:
    """Draw the style of one stylized quadruped (family, looks and their factors, accessories).

    Parameters
    ----------
    seed : non-negative int; the split is mixed into the stream.
    split : ``"train"`` (train accessory kinds only) or ``"test"`` (one test-only kind always).

    Returns
    -------
    QuadrupedStyle.
    """
    seed, split = _check_seed(seed), _check_split(split)
    rng = np.random.default_rng([seed, SPLITS.index(split), 4241])
    # Consecutive seeds cycle through the families, so every set of n holds n / 4 of each.
    family = quads.FAMILIES[seed % len(quads.FAMILIES)]
    body_seed = int(rng.integers(2**31))
    looks: list[str] = []
    for group in _LOOK_GROUPS:
        u = rng.random()
        acc = 0.0
        for look, p in group:
            acc += p
            if u < acc:
                looks.append(look)
                break
    if not looks:
        looks = ["big_head"]
    looks = [k for k in LOOKS if k in looks]
    factors: dict[str, float] = {}
    for look in looks:
        for param, (lo, hi) in _LOOK_FACTORS[look].items():
            factors[param] = float(rng.uniform(lo, hi))
    return QuadrupedStyle(
        seed, split, family, body_seed, tuple(looks), factors, _draw_accessories(rng, split)
    )


def style_params(style: QuadrupedStyle) -> dict:
    """The body parameters of a style: ``sample_params(family, body_seed, split)`` with the looks'
    factors applied and the two guards of the module docstring (a dict for ``build_quadruped``)."""
    p = quads.sample_params(style.family, style.body_seed, style.split)
    for k, fac in style.factors.items():
        base = np.mean(quads.TRAIN_RANGES[style.family][k]) if k == "head_size" else p[k]
        p[k] = float(base * fac)
    p["leg_thickness"] = max(p["leg_thickness"], MIN_LEG_THICKNESS)
    clear = (0.35 + max(p["belly"], 0.0)) * p["trunk_depth"] + 6 * quads.GRID_STEP
    p["leg_length"] = max(p["leg_length"], clear)
    return p


# ---------------------------------------------------------------------------------------------
# What the accessories are fitted to
# ---------------------------------------------------------------------------------------------


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@dataclass
class _Fit:
    """The body in metres (the built animal's frame) with its primitives mapped into it."""

    v: np.ndarray  # (V, 3) float64 body vertices
    w: np.ndarray  # (V, 24) float64 weights
    jt: np.ndarray  # (24, 3) float64 joints
    T: float  # trunk length, metres
    d: float  # trunk depth, metres
    cran_c: np.ndarray  # cranium centre (3,)
    cran_r: np.ndarray  # cranium semi-axes (3,)
    ears: list  # per side (L, R): (base, end, base radius)
    jaw: tuple  # (a, b, ra, rb)
    nt: float  # neck base radius
    axis_z: np.ndarray  # trunk axis samples (k,), increasing
    axis_y: np.ndarray  # (k,)
    trunk_mask: np.ndarray  # (V,) bool: not tail, not head

    @property
    def hs(self) -> float:
        return float(self.cran_r[2])

    @property
    def neck(self) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """(neck_1 joint, unit direction to the head joint, length, unit "up" normal of the neck)."""
        n1, hd = self.jt[J("neck_1")], self.jt[J("head")]
        u = _unit(hd - n1)
        up = _unit(np.array([0.0, u[2], -u[1]]) * np.sign(u[2] if u[2] != 0 else 1.0))
        return n1, u, float(np.linalg.norm(hd - n1)), up

    def trunk_section(self, z: float, phis: np.ndarray, dz: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
        """Surface points of the body's cross-section at ``z`` along rays from the trunk axis at
        angles ``phis`` (radians from +y towards +x): ``(points (n, 3), radial unit dirs (n, 3))``.

        The radius of a ray is the largest of the body vertices within ``dz`` of the plane and 5
        degrees of the ray (the upper envelope: a slab on it clears the skin), gaps interpolated."""
        yc = float(np.interp(z, self.axis_z, self.axis_y))
        m = self.trunk_mask & (np.abs(self.v[:, 2] - z) < dz)
        x, y = self.v[m, 0], self.v[m, 1] - yc
        ang, rad = np.arctan2(x, y), np.hypot(x, y)
        r = np.full(len(phis), np.nan)
        for i, ph in enumerate(phis):
            near = np.abs(ang - ph) < np.radians(5.0)
            if near.any():
                r[i] = rad[near].max()
        ok = np.isfinite(r)
        if not ok.any():
            r[:] = 0.5 * self.d
        elif not ok.all():
            r = np.interp(phis, phis[ok], r[ok])
        dirs = np.stack([np.sin(phis), np.cos(phis), np.zeros_like(phis)], 1)
        return np.array([0.0, yc, z]) + r[:, None] * dirs, dirs

    def neck_section(self, t: float, dz: float = 0.015) -> tuple[np.ndarray, float, float]:
        """At the fraction ``t`` of the way from ``neck_1`` to the head joint: (axis point, top radius
        along the neck's up normal, largest radius) of the skin within ``dz`` of the plane and two
        neck radii of the axis -- whichever bone owns it: a short neck under a big head has no
        skin of its own, the head's and the trunk's skin meet there."""
        n1, u, nl, up = self.neck
        p = n1 + t * nl * u
        q = self.v - p
        q = q[np.abs(q @ u) < dz]
        inplane = q - (q @ u)[:, None] * u
        rad = np.linalg.norm(inplane, axis=1)
        q, rad = q[rad < 2.0 * self.nt], rad[rad < 2.0 * self.nt]
        if len(q) == 0:
            return p, self.nt, self.nt
        top = q[np.abs(q[:, 0]) < 0.35 * self.nt]
        r_top = float((top @ up).max()) if len(top) else self.nt
        return p, r_top, float(rad.max())


def _fit(body: Character, params: dict) -> _Fit:
    jt_t, prims = quads.build_rig(params)
    scale = float(body.meta["scale"])
    jt = body.joints.astype(np.float64)
    shift = (jt / scale - jt_t).mean(0)

    def world(p) -> np.ndarray:
        return (np.asarray(p, dtype=np.float64) + shift) * scale

    by_joint: dict[int, list] = {}
    for q in prims:
        by_joint.setdefault(q.joint, []).append(q)
    cran = next(q for q in by_joint[J("head")] if isinstance(q, quads.Ellipsoid))
    head_cones = [q for q in by_joint[J("head")] if isinstance(q, quads.RoundCone)]
    ears = [(world(q.a), world(q.b), q.ra * scale) for q in head_cones[1:3]]  # snout first, then L, R
    jq = by_joint[J("jaw")][0]
    axis = [world(q.a) for q in by_joint[J("pelvis")][:1]]
    axis += [world(by_joint[J(n)][0].b) for n in ("pelvis", "spine_1", "spine_2", "spine_3")]
    axis = np.array(axis)
    v = body.vertices.astype(np.float64)
    w = body.weights.astype(np.float64)
    tail = w[:, [J(f"tail_{k}") for k in range(1, 5)]].sum(1)
    head = w[:, J("head")] + w[:, J("jaw")]
    return _Fit(
        v=v, w=w, jt=jt, T=scale, d=params["trunk_depth"] * scale,
        cran_c=world(cran.c), cran_r=np.asarray(cran.r) * scale, ears=ears,
        jaw=(world(jq.a), world(jq.b), jq.ra * scale, jq.rb * scale),
        nt=by_joint[J("neck_1")][0].ra * scale, axis_z=axis[:, 2], axis_y=axis[:, 1],
        trunk_mask=(tail < 0.5) & (head < 0.5),
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Shells
# ---------------------------------------------------------------------------------------------


@dataclass
class QuadrupedAccessory:
    """One accessory: closed shells, each rigid to one joint.

    Attributes
    ----------
    kind : one of :data:`ACCESSORY_KINDS`.
    vertices : (V, 3) float64.
    faces : (F, 3) int64, closed outward-facing shells.
    joints : (V,) int64 the joint each vertex is rigid to (constant over a shell).
    params : the shape parameters drawn (JSON-serialisable).
    """

    kind: str
    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray
    params: dict

    @property
    def joint_names(self) -> list[str]:
        return [SK.joint_names[j] for j in np.unique(self.joints)]


def _outward(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return f[:, ::-1].copy() if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() < 0 else f


def tube(path, radii, sides: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Closed, consistently oriented tube along a polyline ``(n, 3)`` with radii ``(n,)`` and flat
    end caps: ``(vertices (n * sides + 2, 3) float64, faces (2 * sides * n, 3) int64)``.

    (``data_gen.accessories.tube`` winds its caps the same way as the side next to them, so their
    winding numbers are off near the ends; this one passes the oriented-manifold test.)"""
    path = np.asarray(path, dtype=np.float64)
    radii = np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(path),))
    # Rotation-minimising frames (double reflection, Wang et al. 2008): no twist along a bend.
    t = _unit(np.gradient(path, axis=0))
    ref = np.array([0.0, 0.0, 1.0]) if abs(t[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    nrm = [_unit(np.cross(t[0], ref))]
    for i in range(1, len(path)):
        v1 = path[i] - path[i - 1]
        c1 = v1 @ v1
        nl = nrm[-1] - (2 / c1) * (v1 @ nrm[-1]) * v1
        tl = t[i - 1] - (2 / c1) * (v1 @ t[i - 1]) * v1
        v2 = t[i] - tl
        c2 = v2 @ v2
        nrm.append(_unit(nl - (2 / c2) * (v2 @ nl) * v2 if c2 > 1e-12 else nl))
    nrm = np.array(nrm)
    bn = np.cross(t, nrm)
    ang = 2 * np.pi * np.arange(sides) / sides
    ring = np.cos(ang)[None, :, None] * nrm[:, None] + np.sin(ang)[None, :, None] * bn[:, None]
    v = (path[:, None] + radii[:, None, None] * ring).reshape(-1, 3)
    i, k = np.meshgrid(np.arange(len(path) - 1), np.arange(sides), indexing="ij")
    a, c = (i * sides + k).ravel(), (i * sides + (k + 1) % sides).ravel()
    side = np.concatenate([np.stack([a, c + sides, c], 1), np.stack([a, a + sides, c + sides], 1)])
    start, end, last, k = len(v), len(v) + 1, (len(path) - 1) * sides, np.arange(sides)
    # Each cap runs its ring's edges the other way round from the side faces next to it.
    caps = np.concatenate([np.stack([np.full(sides, start), k, (k + 1) % sides], 1),
                           np.stack([np.full(sides, end), last + (k + 1) % sides, last + k], 1)])  # fmt: skip
    v = np.vstack([v, path[0], path[-1]])
    return v, _outward(v, np.concatenate([side, caps]).astype(np.int64))


def _torus(centre, axis, R: float, r: float, n_major: int = 24, n_minor: int = 8):
    """Closed torus: ring radius ``R`` about ``axis`` through ``centre``, tube radius ``r``."""
    a = _unit(axis)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = _unit(np.cross(a, ref))
    e2 = np.cross(a, e1)
    th = 2 * np.pi * np.arange(n_major) / n_major
    ph = 2 * np.pi * np.arange(n_minor) / n_minor
    d = np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2  # (n_major, 3)
    v = (np.asarray(centre) + R * d)[:, None] + r * (
        np.cos(ph)[None, :, None] * d[:, None] + np.sin(ph)[None, :, None] * a
    )
    v = v.reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    i1, j1 = (i + 1) % n_major, (j + 1) % n_minor
    idx = lambda a_, b_: (a_ * n_minor + b_).ravel()  # noqa: E731
    f = np.concatenate(
        [np.stack([idx(i, j), idx(i1, j), idx(i1, j1)], 1), np.stack([idx(i, j), idx(i1, j1), idx(i, j1)], 1)]
    )
    return v, _outward(v, f)


def _grid_normals(grid: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Unit normals (R, C, 3) of a sheet grid, oriented towards ``up``."""
    n = np.cross(np.gradient(grid, axis=0), np.gradient(grid, axis=1))
    n = _unit(n)
    return np.where((n @ up)[..., None] < 0, -n, n)


class _Shells:
    """Collects (vertices, faces, joint) shells into one accessory."""

    def __init__(self, kind: str):
        self.kind, self.parts, self.params = kind, [], {}

    def add(self, vf: tuple[np.ndarray, np.ndarray], joint: str) -> None:
        self.parts.append((np.asarray(vf[0], dtype=np.float64), np.asarray(vf[1], dtype=np.int64), J(joint)))

    def done(self, anchor: np.ndarray) -> QuadrupedAccessory:
        vs, fs, js, off = [], [], [], 0
        for v, f, j in self.parts:
            vs.append(v)
            fs.append(f + off)
            js.append(np.full(len(v), j, dtype=np.int64))
            off += len(v)
        v = np.concatenate(vs)
        # A hanging shell (an ear, a stirrup) is shrunk about its anchor rather than cut by the floor.
        low = v[:, 1].min()
        if low < FLOOR_CLEARANCE:
            k = (anchor[1] - FLOOR_CLEARANCE) / max(anchor[1] - low, 1e-9)
            v = anchor + k * (v - anchor)
            self.params["shrunk_to_floor"] = round(float(k), 4)
        return QuadrupedAccessory(self.kind, v, np.concatenate(fs), np.concatenate(js), self.params)


def _u(rng, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


# ---------------------------------------------------------------------------------------------
# The kinds
# ---------------------------------------------------------------------------------------------


def _on_cranium(b: _Fit, d) -> np.ndarray:
    """The point of the cranium ellipsoid in the direction ``d`` (in its normalised coordinates)."""
    return b.cran_c + b.cran_r * _unit(d)


def _horns(b: _Fit, rng) -> QuadrupedAccessory:
    s = _Shells("horns")
    hs = b.hs
    style = "ram" if rng.random() < 0.35 else "bull"
    length, r0 = _u(rng, 1.3, 2.6) * hs, _u(rng, 0.22, 0.35) * hs
    n = 12
    t = np.linspace(0, 1, n)[:, None]
    if style == "ram":
        turns = _u(rng, 1.5, 1.8)
        s.params = {"style": style, "length": length, "radius": r0, "turns": turns}
    else:
        curl = _u(rng, -0.5, 0.6)
        s.params = {"style": style, "length": length, "radius": r0, "curl": curl}
    for sx in (1.0, -1.0):
        base = _on_cranium(b, [sx * 0.55, 0.8, -0.2]) - 0.3 * r0 * _unit([sx * 0.55, 0.8, 0.0])
        if style == "ram":
            # A spiral beside the head in a plane facing sideways, widening outwards as it turns.
            R = length / (np.pi * turns)
            th = np.pi * turns * t[:, 0]
            rr = R * (1 - 0.45 * t[:, 0])
            path = base + np.stack(
                [sx * (0.25 + 0.6 * t[:, 0]) * R, rr * np.sin(th), -rr * (1 - np.cos(th))], 1
            )
            radii = r0 * (1 - 0.8 * t[:, 0])
        else:
            out = np.array([sx, 0.0, 0.0])
            path = base + length * (
                t * out * 0.75 + t**1.6 * np.array([0, 0.65, 0]) + curl * t**2 * [0, 0, 1.0]
            )
            radii = r0 * (1 - 0.92 * t[:, 0])
        s.add(tube(path, radii, sides=10), "head")
    return s.done(b.cran_c)


def _antlers(b: _Fit, rng) -> QuadrupedAccessory:
    s = _Shells("antlers")
    length = _u(rng, 0.18, 0.35)  # metres of the 1 m body: a deer's rack, whatever the skull
    r = _u(rng, 0.06, 0.09) * length
    n_tines = int(rng.integers(2, 4))
    s.params = {"length": length, "radius": r, "tines": n_tines}
    n = 10
    t = np.linspace(0, 1, n)[:, None]
    tine_draws = [
        (_u(rng, 0.3, 0.85), _u(rng, 0.25, 0.45), _u(rng, -0.2, 0.4), _u(rng, 0.1, 0.6))
        for _ in range(n_tines)
    ]
    for sx in (1.0, -1.0):
        base = _on_cranium(b, [sx * 0.45, 0.85, -0.15]) - 0.3 * r * np.array([0, 1.0, 0])
        beam = base + length * (t * np.array([sx * 0.6, 0.7, -0.2]) + t**2 * np.array([sx * 0.1, 0.2, 0.3]))
        s.add(tube(beam, r * (1 - 0.7 * t[:, 0]), sides=6), "head")
        for a, tl, dx, dz in tine_draws:
            i = int(round(a * (n - 1)))
            d = _unit([sx * dx, 1.0, dz])
            q = np.linspace(0, 1, 5)[:, None]
            start = beam[i] - 0.3 * r * d  # rooted inside the beam
            s.add(
                tube(start + tl * length * q * d, r * (1 - a) * (1 - 0.8 * q[:, 0]) + 0.2 * r, sides=6),
                "head",
            )
    return s.done(b.cran_c)


def _big_ears(b: _Fit, rng) -> QuadrupedAccessory:
    s = _Shells("big_ears")
    hanging = rng.random() < 0.4
    tilt = _u(rng, 100, 130) if hanging else _u(rng, 10, 30)
    fac = _u(rng, 2.2, 3.5)
    s.params = {"hanging": bool(hanging), "tilt": tilt, "factor": fac}
    for (base, end, _), sx in zip(b.ears, (1.0, -1.0)):
        length = fac * float(np.linalg.norm(end - base))
        if hanging:  # from the side of the skull, not through it
            base = base + np.array([sx * 0.35 * b.cran_r[0], -0.1 * b.cran_r[1], 0.0])
        width, thick = _u(rng, 0.3, 0.5) * length, max(0.06 * length, 0.006)
        tr = np.radians(tilt)
        d = _unit([sx * np.sin(tr), np.cos(tr), -0.25])
        # Upright ears face forwards, hanging ones lie against the side of the head.
        ref = np.array([0.0, 0.0, 1.0]) if not hanging else np.array([sx, 0.0, 0.0])
        nrm = _unit(ref - (ref @ d) * d)
        rot = np.stack([np.cross(d, nrm), d, nrm], 1)
        c = base + 0.45 * length * d
        s.add(ellipsoid(c, [0.5 * width, 0.5 * length, 0.5 * thick], rotation=rot, subdivisions=2), "head")
    return s.done(b.cran_c)


def _tusks(b: _Fit, rng) -> QuadrupedAccessory:
    s = _Shells("tusks")
    hs = b.hs
    length, r0 = _u(rng, 1.2, 2.2) * hs, _u(rng, 0.12, 0.2) * hs
    up = _u(rng, 0.3, 0.7)
    s.params = {"length": length, "radius": r0, "upturn": up}
    a, e, ra, rb = b.jaw
    t = np.linspace(0, 1, 10)[:, None]
    for sx in (1.0, -1.0):
        p = a + 0.75 * (e - a)
        rj = ra + 0.75 * (rb - ra)
        base = p + np.array([sx * 0.7 * rj, 0.1 * rj, 0.0])
        path = base + length * (t * _unit([sx * 0.6, 0.35, 0.7]) + t**2 * np.array([0.0, up, -0.3]))
        s.add(tube(path, r0 * (1 - 0.85 * t[:, 0]), sides=8), "jaw")
    return s.done(a)


def _mane(b: _Fit, rng) -> QuadrupedAccessory:
    s = _Shells("mane")
    n1, u, nl, up = b.neck
    k = int(rng.integers(6, 10))
    lean = _u(rng, 20, 50)
    s.params = {"tufts": k, "lean": lean}
    for i, t in enumerate(np.linspace(0.08, 0.92, k)):
        p, r_top, _ = b.neck_section(float(t))
        r0 = _u(rng, 0.25, 0.4) * b.nt
        length = _u(rng, 0.8, 1.6) * b.nt
        d = _unit(np.cos(np.radians(lean)) * up - np.sin(np.radians(lean)) * u)
        base = p + (r_top - 0.4 * r0) * up + np.array([_u(rng, -0.15, 0.15) * r0, 0.0, 0.0])
        q = np.linspace(0, 1, 6)[:, None]
        path = base + length * (q * d - 0.3 * q**2 * u)
        s.add(tube(path, r0 * (1 - 0.85 * q[:, 0]), sides=8), "neck_1" if t < 0.5 else "neck_2")
    return s.done(n1)


def _collar(b: _Fit, rng) -> QuadrupedAccessory:
    s = _Shells("collar")
    n1, u, nl, up = b.neck
    t = _u(rng, 0.2, 0.45)
    r = _u(rng, 0.1, 0.18) * b.nt
    bell = bool(rng.random() < 0.5)
    p, _, r_max = b.neck_section(t, dz=0.01)
    R = r_max + r  # snug: touching the skin where the neck is widest
    s.params = {"at": t, "tube_radius": r, "ring_radius": R, "bell": bell}
    s.add(_torus(p, u, R, r), "neck_1")
    if bell:
        rb = _u(rng, 0.2, 0.35) * b.nt
        s.params["bell_radius"] = rb
        s.add(ellipsoid(p - (R + r + 0.8 * rb) * up, [rb, rb, rb], subdivisions=2), "neck_1")
    return s.done(p)


def _spine_joint(b: _Fit, z: float) -> str:
    names = ("pelvis", "spine_1", "spine_2", "spine_3")
    return names[int(np.argmin([abs(b.jt[J(n), 2] - z) for n in names]))]


def _slab(b: _Fit, z0: float, z1: float, phi_max: float, rows: int, cols: int, lift: float, thick: float,
          bump=None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """A curved slab on the trunk: its inner face ``lift`` above the body's cross-sections between
    ``z0`` and ``z1``, ``phi_max`` radians either side of the top; ``bump(s, c) -> (rows, cols)``
    raises it (s along z from the rear, c across)."""
    zs, phis = np.linspace(z0, z1, rows), np.linspace(-phi_max, phi_max, cols)
    grid, nrm = np.zeros((rows, cols, 3)), np.zeros((rows, cols, 3))
    for i, z in enumerate(zs):
        grid[i], nrm[i] = b.trunk_section(float(z), phis)
    # The vertex envelope is ragged at the scale of an edge: smooth along the rows.
    centre = np.stack([np.zeros(rows), np.interp(zs, b.axis_z, b.axis_y), zs], 1)[:, None]  # (rows, 1, 3)
    rad = np.linalg.norm(grid - centre, axis=-1)
    pad = np.pad(rad, ((1, 1), (1, 1)), mode="edge")
    rad = np.maximum(rad, (pad[:-2, 1:-1] + pad[2:, 1:-1] + pad[1:-1, :-2] + pad[1:-1, 2:] + 4 * rad) / 8)
    extra = lift + 0.5 * thick
    if bump is not None:
        extra = extra + bump(np.linspace(0, 1, rows)[:, None], np.linspace(-1, 1, cols)[None, :])
    grid = centre + (rad + extra)[..., None] * nrm
    return thick_sheet(grid, nrm, thick)


def _saddle(b: _Fit, rng) -> QuadrupedAccessory:
    s = _Shells("saddle")
    zp, z3 = b.jt[J("pelvis"), 2], b.jt[J("spine_3"), 2]
    zc = zp + _u(rng, 0.45, 0.6) * (z3 - zp)
    length = _u(rng, 0.35, 0.5) * b.T
    phi = np.radians(_u(rng, 55, 80))
    thick = _u(rng, 0.012, 0.022)
    cantle, pommel = _u(rng, 0.02, 0.045), _u(rng, 0.01, 0.03)
    stirrups = bool(rng.random() < 0.6)
    joint = _spine_joint(b, zc)
    s.params = {"centre_z": float(zc), "length": length, "phi_max": float(np.degrees(phi)), "thickness": thick,
                "cantle": cantle, "pommel": pommel, "stirrups": stirrups, "joint": joint}  # fmt: skip

    def bump(sa, c):
        across = np.cos(0.5 * np.pi * c)
        return across * (
            cantle * np.clip((0.3 - sa) / 0.3, 0, 1) ** 2 + pommel * np.clip((sa - 0.8) / 0.2, 0, 1) ** 2
        )

    s.add(_slab(b, zc - 0.5 * length, zc + 0.5 * length, phi, 9, 12, 0.003, thick, bump), joint)
    if stirrups:
        rs, ring = 0.005, _u(rng, 0.02, 0.03)
        drop = _u(rng, 0.3, 0.5) * b.d
        s.params.update(strap_radius=rs, ring_radius=ring, drop=drop)
        for sx in (1.0, -1.0):
            phis = sx * np.linspace(0.9 * phi, np.radians(100), 5)
            pts, dirs = b.trunk_section(float(zc), phis)
            flank = pts + (0.003 + thick + rs) * dirs
            bottom = max(flank[-1, 1] - drop, FLOOR_CLEARANCE + 2 * ring + 0.01)
            down = np.linspace(flank[-1, 1], bottom, 4)[1:]
            path = np.vstack([flank, np.stack([np.full(3, flank[-1, 0]), down, np.full(3, zc)], 1)])
            s.add(tube(path, rs, sides=6), joint)
            s.add(_torus(path[-1] - [0, ring - rs, 0], [1.0, 0, 0], ring, rs, 12, 6), joint)
    return s.done(np.array([0.0, float(np.interp(zc, b.axis_z, b.axis_y)), zc]))


def _armour(b: _Fit, rng) -> QuadrupedAccessory:
    s = _Shells("armour")
    zp, z3 = b.jt[J("pelvis"), 2], b.jt[J("spine_3"), 2]
    k = int(rng.integers(4, 7))
    phi = np.radians(_u(rng, 40, 65))
    thick = _u(rng, 0.01, 0.02)
    spikes = bool(rng.random() < 0.5)
    s.params = {"plates": k, "phi_max": float(np.degrees(phi)), "thickness": thick, "spikes": spikes}
    z_lo, z_hi = zp - 0.08 * b.T, z3
    step = (z_hi - z_lo) / k
    for i in range(k):
        zc = z_lo + (i + 0.5) * step
        joint = _spine_joint(b, zc)
        # Shingles: each plate a little above the one behind it, so they overlap from the front.
        lift = 0.003 + i * 0.25 * thick
        dome = lambda sa, c: 0.3 * thick * np.cos(0.5 * np.pi * c) * np.sin(np.pi * sa)  # noqa: E731
        s.add(_slab(b, zc - 0.65 * step, zc + 0.65 * step, phi, 4, 6, lift, thick, dome), joint)
        if spikes:
            top, _ = b.trunk_section(float(zc), np.array([0.0]))
            base = top[0] + np.array([0, lift + 0.5 * thick, 0])
            length, r0 = _u(rng, 0.04, 0.1), _u(rng, 0.012, 0.025)
            q = np.linspace(0, 1, 5)[:, None]
            s.add(tube(base + length * q * _unit([0, 1.0, -0.35]), r0 * (1 - 0.9 * q[:, 0]), sides=6), joint)
    return s.done(np.array([0.0, float(b.axis_y.mean()), 0.5 * (zp + z3)]))


def _wings(b: _Fit, rng) -> QuadrupedAccessory:
    s = _Shells("wings")
    z3 = b.jt[J("spine_3"), 2]
    zr = z3 - _u(rng, 0.0, 0.15) * b.T
    phr = np.radians(_u(rng, 20, 35))
    span, chord, rise = _u(rng, 0.4, 0.7), _u(rng, 0.18, 0.3), _u(rng, 0.1, 0.3)
    sweep, thick = _u(rng, 0.1, 0.35), _u(rng, 0.012, 0.02)
    s.params = {"span": span, "chord": chord, "rise": rise, "sweep": sweep, "thickness": thick,
                "root_z": float(zr), "root_phi": float(np.degrees(phr))}  # fmt: skip
    R, C = 12, 7
    sa = np.linspace(0, 1, R)[:, None]
    ta = np.linspace(0, 1, C)[None, :]
    ch = chord * (1 - 0.7 * sa) * (0.7 + 0.3 * np.sin(np.pi * np.clip(sa + 0.3, 0, 1)))
    for sx in (1.0, -1.0):
        root, _ = b.trunk_section(float(zr), np.array([sx * phr]))
        root = root[0] - np.array([sx * 0.01, 0.005, 0.0])  # rooted just inside the back
        grid = np.zeros((R, C, 3))
        grid[..., 0] = root[0] + sx * span * sa
        grid[..., 1] = (
            root[1] + rise * np.sin(0.5 * np.pi * sa) - 0.1 * ta * ch + 0.06 * ch * np.sin(np.pi * ta)
        )
        grid[..., 2] = root[2] + 0.3 * chord - sweep * span * sa**1.3 - ta * ch
        s.add(thick_sheet(grid, _grid_normals(grid, np.array([0, 1.0, 0])), thick), "spine_3")
    return s.done(np.array([0.0, float(b.jt[J("spine_3"), 1]), float(zr)]))


_BUILDERS = {
    "horns": _horns, "antlers": _antlers, "big_ears": _big_ears, "tusks": _tusks, "mane": _mane,
    "collar": _collar, "saddle": _saddle, "armour": _armour, "wings": _wings,
}  # fmt: skip
assert set(_BUILDERS) == set(ACCESSORY_KINDS)


def make_accessory(
    kind: str, body: Character, params: dict, seed: int, split: str = "train"
) -> QuadrupedAccessory:
    """One accessory fitted to a built animal.

    Parameters
    ----------
    kind : one of :data:`ACCESSORY_KINDS`.
    body : the animal, as :func:`data_gen.quadrupeds.build_quadruped` returned it (rest pose,
        quadruped canonical frame, ``meta["scale"]`` present).
    params : the parameter dict it was built from.
    seed, split : the style's; the accessory's stream is ``(seed, split, kind)``.

    Returns
    -------
    QuadrupedAccessory in the body's frame (metres).
    """
    if kind not in _BUILDERS:
        raise ValueError(f"unknown accessory kind {kind!r}; kinds are {ACCESSORY_KINDS}")
    if body.skeleton is not SK or "scale" not in body.meta:
        raise ValueError("body must be a built quadruped (build_quadruped's Character)")
    rng = np.random.default_rng(
        [_check_seed(seed), SPLITS.index(_check_split(split)), ACCESSORY_KINDS.index(kind), 6007]
    )
    return _BUILDERS[kind](_fit(body, params), rng)


# ---------------------------------------------------------------------------------------------
# Building
# ---------------------------------------------------------------------------------------------


def build_stylized_quadruped(style: QuadrupedStyle, name: str | None = None) -> Character:
    """Build the rigged stylized quadruped of a style.

    Parameters
    ----------
    style : a :class:`QuadrupedStyle` (from :func:`sample_style`, or made by hand).
    name : the character's name (default ``"styquad-<split>-<seed>"``).

    Returns
    -------
    Character with ``skeleton=QUADRUPED`` in the quadruped canonical frame, accessories included
    in the body length (module docstring): vertices (V, 3) float32 (the body's first, then each
    accessory's), faces (F, 3) int64 with F <= :data:`MAX_FACES`, weights (V, 24) float32 (rows
    sum to 1; one-hot on the accessories), joints (24, 3) float32. ``meta``: ``family``,
    ``split``, ``seed``, ``body_seed``, ``looks``, ``factors``, ``params`` (the body's),
    ``accessory_kinds``, ``accessories`` (per accessory: ``kind``, ``joints``, ``vertices`` and
    ``faces`` as ``[start, stop)`` index ranges, ``params``), ``body_vertices`` / ``body_faces``
    (the body's counts), ``scale``, ``frame``, ``measurements`` and ``body_measurements``.
    """
    if not isinstance(style, QuadrupedStyle):
        raise ValueError(f"style must be a QuadrupedStyle, got {type(style).__name__}")
    params = style_params(style)
    params["split"], params["seed"] = style.split, style.body_seed
    body = quads.build_quadruped(params, name="body")
    accs = [make_accessory(k, body, params, style.seed, style.split) for k in style.accessories]
    v = [body.vertices.astype(np.float64)] + [a.vertices for a in accs]
    f, W, off, foff = [body.faces], [body.weights.astype(np.float64)], len(body.vertices), len(body.faces)
    records = []
    for a in accs:
        f.append(a.faces + off)
        w = np.zeros((len(a.vertices), SK.num_joints))
        w[np.arange(len(a.vertices)), a.joints] = 1.0
        W.append(w)
        shape = {k: (round(x, 6) if isinstance(x, float) else x) for k, x in a.params.items()}
        records.append({"kind": a.kind, "joints": a.joint_names, "vertices": [off, off + len(a.vertices)],
                        "faces": [foff, foff + len(a.faces)], "params": shape})  # fmt: skip
        off += len(a.vertices)
        foff += len(a.faces)
    v, f, W = np.concatenate(v), np.concatenate(f), np.concatenate(W)
    if len(f) > MAX_FACES:
        raise RuntimeError(f"{len(f)} faces exceed MAX_FACES = {MAX_FACES} (accessories {style.accessories})")
    # Re-normalise with the accessories: body length 1 m, z = 0 halfway; the soles stay on y = 0.
    length, zmin, zmax = quads.measure_body_length(v, W)
    s = 1.0 / length
    shift = np.array([0.0, -v[:, 1].min(), -0.5 * (zmin + zmax)])
    v = (v + shift) * s
    jt = (body.joints.astype(np.float64) + shift) * s
    meta = {
        "generator": "quadruped_styles",
        "family": style.family,
        "split": style.split,
        "seed": int(style.seed),
        "body_seed": int(style.body_seed),
        "looks": list(style.looks),
        "factors": {k: round(x, 6) for k, x in style.factors.items()},
        "params": body.meta["params"],
        "foot_kind": body.meta["foot_kind"],
        "accessory_kinds": list(style.accessories),
        "accessories": records,
        "body_vertices": int(len(body.vertices)),
        "body_faces": int(len(body.faces)),
        "scale": float(body.meta["scale"] * s),
        "frame": "quadruped: y up, facing +z, x = left, feet on y = 0, body length 1 m (accessories included)",
    }
    c = Character(v, f, W, jt, name=name or f"styquad-{style.split}-{style.seed}", meta=meta, skeleton=SK)
    nb = len(body.vertices)
    fb = body.faces
    plain = Character(c.vertices[:nb], fb, c.weights[:nb], c.joints, name="body", skeleton=SK)
    c.meta["measurements"] = quads.measure(c).as_dict()
    c.meta["body_measurements"] = quads.measure(plain).as_dict()
    return c


def make_stylized_quadruped(seed: int, split: str = "train") -> Character:
    """One stylized quadruped: ``build_stylized_quadruped(sample_style(seed, split))``.

    Parameters
    ----------
    seed : non-negative int.
    split : ``"train"`` or ``"test"`` (test: a test-only accessory, widened body ranges).

    Returns
    -------
    Character (see :func:`build_stylized_quadruped`), named ``"styquad-<split>-<seed>"``.
    """
    return build_stylized_quadruped(sample_style(seed, split))


def sample_stylized_quadrupeds(n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` stylized quadrupeds; item ``i`` is ``make_stylized_quadruped(seed * 100_000 + i, split)``.

    Parameters
    ----------
    n : number of characters (positive).
    seed : base seed (non-negative).
    split : ``"train"`` or ``"test"``.

    Returns
    -------
    list of Characters.
    """
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n <= 0:
        raise ValueError(f"n must be a positive int, got {n!r}")
    seed, split = _check_seed(seed), _check_split(split)
    return [make_stylized_quadruped(seed * 100_000 + i, split) for i in range(int(n))]


def accessory_mask(c: Character) -> np.ndarray:
    """(V,) bool: the vertices of a stylized quadruped that belong to an accessory (from its meta)."""
    recs = c.meta.get("accessories")
    if recs is None:
        raise ValueError(f"character {c.name!r} is not a stylized quadruped (no meta['accessories'])")
    m = np.zeros(c.num_vertices, dtype=bool)
    for r in recs:
        m[r["vertices"][0] : r["vertices"][1]] = True
    return m


# ---------------------------------------------------------------------------------------------
# Gallery
# ---------------------------------------------------------------------------------------------


def gallery(path: str | Path, seed: int = 0, n_train: int = 6, n_test: int = 2) -> Path:
    """Write a PNG of ``n_train`` train-split and ``n_test`` test-split stylized quadrupeds, side
    and front views, the body coloured by part and the accessories in gold.

    Parameters
    ----------
    path : output ``.png`` path (its directory must exist).
    seed : base seed (``sample_stylized_quadrupeds(n, seed, split)``).
    n_train, n_test : characters of each split (positive, non-negative).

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
    chars = sample_stylized_quadrupeds(n_train, seed, "train")
    if n_test:
        chars += sample_stylized_quadrupeds(n_test, seed, "test")
    cmap = plt.get_cmap("tab20")
    part_rgb = np.array([cmap(k % 20) for k in range(SK.num_parts)])
    fig, axes = plt.subplots(2, len(chars), figsize=(2.4 * len(chars), 4.8))
    axes = np.asarray(axes).reshape(2, -1)
    for i, c in enumerate(chars):
        colors = part_rgb[c.part_labels()[c.faces[:, 0]]].copy()
        colors[accessory_mask(c)[c.faces[:, 0]]] = (0.15, 0.15, 0.17, 1.0)
        quads.draw_view(axes[0, i], c, "side", colors)
        quads.draw_view(axes[1, i], c, "front", colors)
        looks = ", ".join(c.meta["looks"]).replace("_", " ")
        accs = ", ".join(c.meta["accessory_kinds"]).replace("_", " ")
        axes[0, i].set_title(f"{c.meta['family']} ({c.meta['split']})\n{looks}\n+ {accs}", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m data_gen.quadruped_styles --gallery PATH.png [--seed S]``."""
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m data_gen.quadruped_styles", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--gallery", type=Path, required=True, help="write the gallery PNG here")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(f"wrote {gallery(args.gallery, args.seed)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
