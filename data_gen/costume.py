"""Humans in costume: Anny bodies with long hair, skirts, capes and loose sleeves.

The stylized families of :mod:`data_gen.cartoon` and :mod:`data_gen.hardsurface` change the body;
this one keeps a plain Anny human and dresses it in the loose, hanging pieces that make game
characters hard to pose: hair down the back, skirts, capes and wide sleeves, far from the skin
they follow, so that a method which only looks at the body surface gets them wrong. Every
character wears at least one piece, usually two or three, of four kinds:

``hair``
    A scalp **cap** (the head's skin above the brow and off the face, down to the nape at the
    back, offset outward, thicker on the crown; weights copied from the scalp) and a **curtain**:
    a thick sheet tucked under the cap's crown that falls down the back to its hem, between the
    shoulders and the waist, widening towards a strand-tipped hem, with shallow vertical grooves.
    With ``front_locks >= 0.35`` two tapered locks also fall from the temples, in front of the
    ears, over the front of the shoulders. The curtain and the locks take the weights of the back's
    skin they hang over (:func:`_back_weights`: head -> neck -> spine_upper -> spine_lower ->
    pelvis by height), so the top turns with the head, hair past the nape follows the neck and the
    lower strands follow the upper back and the chest.
``skirt``
    :func:`data_gen.clothing.dress` with a ``skirt`` (a waistband shell and a hanging tube, kNN
    skinning from the pelvis and thighs, smoothed along its rings), closed into a shell of its
    thickness (the dressed surface is the inner side, so nothing moves into the body).
``cape``
    A thick sheet attached along the top of the shoulders and the back of the neck (rounded at the
    shoulder corners), falling down the back, flaring to a rounded hem, wrapping a little around
    the sides, with vertical folds deepening towards the hem. Skinned to the clavicles at the
    shoulders and to spine_upper -> spine_lower -> pelvis down the back; a long cape's hem also
    follows the thighs (up to half of its weight at the ankles), so a stride swings it.
``sleeves``
    One bell-shaped tube per arm from just beyond the shoulder (where the torso ends) to the cuff:
    tight at the top, wider towards the cuff (never narrower than at the shoulder), its cross-
    section an ellipse whose top stays near the arm while the spare cloth hangs below it as a wing
    (``sleeve_droop``), with a slanted cuff (the wing reaches further) and soft folds; an annular
    shell of its thickness with open ends. Skinned to the upper arm, blended to the forearm over
    10 cm at the elbow.

Hanging sheets are **draped** (:func:`_drape`): each column is lowered row by row; it never moves
forward as it falls, and it keeps its clearance behind every point of the body and of the pieces
already built (build order :data:`PIECES`: skirt, sleeves, cape, hair) that lies in its column,
anticipating what is below at a slope of 0.6 (a sheet slides over a shoulder instead of stepping
over it). Front locks are draped the same way mirrored (they may only move forwards). Every piece
is a closed, outward-oriented shell, so winding-number occupancy stays meaningful; in the rest
pose fewer than 2 % of any piece's vertices are inside the body (a few of the cap's, in the
creases behind the ears), none for the other kinds.

Test-only variant: ``braid`` (30 % of the test characters, never in train): instead of the
curtain, a single thick **three-strand braid** (three intertwined tubes around a path draped down
the middle of the back) from the nape to ``braid_length``, at or below the waist, towards the
hips, with a tie and a tuft at its end, on a shorter cap; skinned as the curtain.

Parameter ranges
----------------
:data:`RANGES` ``[split][table][name] = (low, high)``, uniform; ``table`` is ``body`` (Anny's
phenotypes ``gender``, ``age``, ``muscle``, ``weight``, ``height``, ``proportions``; the adults of
:data:`data_gen.humans.PHENOTYPE_RANGES` in train) or a piece kind (``braid`` in test only).
Lengths are fractions on the rig, measured on the mesh by :func:`measure_lengths`:
``hair_length`` and ``braid_length`` put the lowest hair point at ``y_shoulder - length *
(y_shoulder - y_waist)`` (0: the height of the upper-arm joints, 1: the spine_lower joint, the
waist); ``skirt_length`` and ``cape_length`` put the hem at ``y_top - length * (y_top - (y_ankle
+ 0.06))`` (:class:`~data_gen.clothing.GarmentSpec`'s scale) with ``y_top`` the hip joints (skirt)
or the waist (cape). Train / test::

    body     gender 0 - 1, age 0.6 - 1, muscle 0.1 - 0.9, proportions 0.2 - 0.8,
             weight 0.1 - 0.9 / 0.05 - 0.95, height 0.15 - 0.55 / 0.1 - 0.6
    hair     hair_length       0.0 - 1.0 / 0.0 - 1.1       hem, shoulders (0) to waist (1)
             hair_spread       1.2 - 2.0 / 1.1 - 2.1       hem half-width / cap half-width
             hair_thickness    0.012 - 0.03 / 0.011 - 0.033 m, curtain sheet
             hair_tips         0.0 - 0.08 / 0.0 - 0.1      m, depth of the strand tips
             cap_thickness     0.15 - 0.35 / 0.13 - 0.38   crown thickness / head half-width
             fringe            0.0 - 0.35 / 0.0 - 0.4      fringe above the head centre,
                                                           fraction of the head half-height
             front_locks       0 - 1                       lock length / curtain drop (< 0.35:
                                                           no locks)
    braid    braid_length      0.9 - 1.5 (test only)       tip of the braid, hair_length's scale
             braid_radius      0.025 - 0.04 m              the whole braid's radius
             cap_thickness     0.13 - 0.38, fringe 0 - 0.4 as hair
    skirt    skirt_length      0.2 - 0.85 / 0.15 - 0.9     hem, hips (0) to above the ankle (1)
             skirt_flare       0.1 - 0.5 / 0.1 - 0.55      m of radius per m of drop
             skirt_thickness   0.006 - 0.012 / 0.0055 - 0.0125 m
             skirt_wrinkle     0.005 - 0.02 / 0.004 - 0.022 m, fold amplitude
             skirt_wavelength  0.05 - 0.12                 m, wrinkle wavelength
    cape     cape_length       0.1 - 0.9 / 0.1 - 0.95      hem, waist (0) to above the ankle (1)
             cape_width        0.9 - 1.2 / 0.87 - 1.23     top half-width / upper-arm joints' |x|
             cape_flare        1.15 - 1.75 / 1.1 - 1.82    hem half-width / top half-width
             cape_thickness    0.006 - 0.015 / 0.005 - 0.016 m
             cape_folds        0.0 - 0.04 / 0.0 - 0.045    m, fold depth at the hem
    sleeves  sleeve_length     0.55 - 1.0 / 0.5 - 1.05     cuff, shoulder joint (0) to wrist (1)
             sleeve_flare      0.1 - 0.45 / 0.08 - 0.5     spare cuff radius per m of sleeve
             sleeve_ease       0.01 - 0.025 / 0.009 - 0.027 m, clearance around the arm
             sleeve_droop      0.6 - 0.95 / 0.55 - 1.0     how much of the spare cloth hangs
             sleeve_thickness  0.004 - 0.01 / 0.004 - 0.011 m

Variants (:data:`VARIANT_WEIGHTS`): train ``standard`` 1.0; test ``standard`` 0.7, ``braid`` 0.3
(:data:`TEST_ONLY_VARIANT`). A character wears 1, 2, 3 or 4 pieces with probabilities
:data:`PIECE_COUNT_WEIGHTS` (0.2, 0.4, 0.3, 0.1), the kinds drawn uniformly without replacement (a
braid character always wears hair: the braid). Every test range overlaps its train range over at
least 75 % of its width (the test split mostly checks generalisation within the training styles,
the braid outside them).

Seeds and meta
--------------
:func:`sample_costume` builds item ``i`` with :func:`make_character` and seed ``seed * 100_000 +
i``; the split is mixed into each item's random streams and each body is built on its own, so an
item is the same whatever else is built and in which order, and the splits never share a
character. Every table is drawn whether worn or not, and each piece has its own stream, so
wearing one more piece changes none of the others. Building takes about 0.15 s per character on
one core (0.07 s without a skirt, up to 0.4 s with a skirt and all four pieces), plus about 2 s
for Anny's model the first time in a process. ``meta`` records ``family`` (``"costume"``),
``split``, ``variant``, ``seed``, ``params`` (:func:`draw_params`), ``pieces`` (the kinds worn, in
build order, ``"braid"`` for the braid), ``body_vertices`` (the body's 13,718 vertices come first,
exactly Anny's, weights included), ``garments`` (per piece: ``kind``, ``first_vertex``, ``num_vertices``, as
:func:`data_gen.clothing.dress` writes them, so :func:`data_gen.clothing.garment_mask` works),
``measured`` (:func:`measure_lengths`) and ``phenotype``. :func:`costume_labels` gives per-vertex
labels 0 = body, k = the k-th piece, for colouring.
"""

from __future__ import annotations

import numpy as np

from data_gen import accessories as acc_lib
from data_gen import clothing
from data_gen.humans import PHENOTYPE_RANGES
from zptlib.core import skeleton
from zptlib.core.character import Character

J = skeleton.HUMAN.joint_index
NJ = skeleton.HUMAN.num_joints
SPLITS: tuple[str, ...] = ("train", "test")
FAMILY = "costume"
#: Piece kinds, in build order (inner to outer: a cape drapes over the skirt, hair over the cape).
PIECES: tuple[str, ...] = ("skirt", "sleeves", "cape", "hair")
_PHENO = ("gender", "age", "muscle", "weight", "height", "proportions")

_HAIR_TRAIN = {"hair_length": (0.0, 1.0), "hair_spread": (1.2, 2.0), "hair_thickness": (0.012, 0.03),
               "hair_tips": (0.0, 0.08), "cap_thickness": (0.15, 0.35), "fringe": (0.0, 0.35),
               "front_locks": (0.0, 1.0)}  # fmt: skip
_SKIRT_TRAIN = {"skirt_length": (0.2, 0.85), "skirt_flare": (0.1, 0.5), "skirt_thickness": (0.006, 0.012),
                "skirt_wrinkle": (0.005, 0.02), "skirt_wavelength": (0.05, 0.12)}  # fmt: skip
_CAPE_TRAIN = {"cape_length": (0.1, 0.9), "cape_width": (0.9, 1.2), "cape_flare": (1.15, 1.75),
               "cape_thickness": (0.006, 0.015), "cape_folds": (0.0, 0.04)}  # fmt: skip
_SLEEVES_TRAIN = {"sleeve_length": (0.55, 1.0), "sleeve_flare": (0.1, 0.45), "sleeve_ease": (0.01, 0.025),
                  "sleeve_droop": (0.6, 0.95), "sleeve_thickness": (0.004, 0.01)}  # fmt: skip

#: Parameter ranges ``[split][table][name] = (low, high)`` (see the module docstring).
RANGES: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "train": {
        "body": dict(PHENOTYPE_RANGES),
        "hair": _HAIR_TRAIN,
        "skirt": _SKIRT_TRAIN,
        "cape": _CAPE_TRAIN,
        "sleeves": _SLEEVES_TRAIN,
    },
    "test": {
        "body": dict(PHENOTYPE_RANGES, weight=(0.05, 0.95), height=(0.1, 0.6)),
        "hair": {"hair_length": (0.0, 1.1), "hair_spread": (1.1, 2.1), "hair_thickness": (0.011, 0.033),
                 "hair_tips": (0.0, 0.1), "cap_thickness": (0.13, 0.38), "fringe": (0.0, 0.4),
                 "front_locks": (0.0, 1.0)},
        "braid": {"braid_length": (0.9, 1.5), "braid_radius": (0.025, 0.04), "cap_thickness": (0.13, 0.38),
                  "fringe": (0.0, 0.4)},
        "skirt": {"skirt_length": (0.15, 0.9), "skirt_flare": (0.1, 0.55),
                  "skirt_thickness": (0.0055, 0.0125), "skirt_wrinkle": (0.004, 0.022),
                  "skirt_wavelength": (0.05, 0.12)},
        "cape": {"cape_length": (0.1, 0.95), "cape_width": (0.87, 1.23), "cape_flare": (1.1, 1.82),
                 "cape_thickness": (0.005, 0.016), "cape_folds": (0.0, 0.045)},
        "sleeves": {"sleeve_length": (0.5, 1.05), "sleeve_flare": (0.08, 0.5), "sleeve_ease": (0.009, 0.027),
                    "sleeve_droop": (0.55, 1.0), "sleeve_thickness": (0.004, 0.011)},
    },
}  # fmt: skip

#: Probability of each variant per split.
VARIANT_WEIGHTS: dict[str, dict[str, float]] = {
    "train": {"standard": 1.0},
    "test": {"standard": 0.7, "braid": 0.3},
}
#: The held-out variant: drawn in the test split only.
TEST_ONLY_VARIANT = "braid"
#: Probability of wearing 1, 2, 3 or 4 pieces.
PIECE_COUNT_WEIGHTS: dict[int, float] = {1: 0.2, 2: 0.4, 3: 0.3, 4: 0.1}

# Draping: how far below a row the sheet looks for what it must clear (m), and at which slope it
# approaches it (m forward per m of height above it).
_REACH, _SLOPE = 0.15, 0.6
_ANKLE_CLEARANCE = 0.06  # as clothing's skirts: the longest hem stops this far above the ankles


# ---------------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------------


def _check(seed, split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")


def _rng(seed: int, split: str) -> np.random.Generator:
    # The split is mixed into the stream, so one seed gives unrelated characters in each split.
    return np.random.default_rng([int(seed), SPLITS.index(split), 0xC057])


def draw_params(seed: int, split: str = "train") -> dict:
    """The parameters of one costumed character, drawn from :data:`RANGES` (no mesh is built).

    Parameters
    ----------
    seed : per-character seed (:func:`sample_costume` uses ``seed * 100_000 + i``).
    split : ``"train"`` or ``"test"``.

    Returns
    -------
    dict with ``variant``, ``pieces`` (the kinds worn, in the build order of :data:`PIECES`),
    ``body`` (Anny phenotypes) and, per worn kind, its parameters under the kind's name (a braid
    character's hair parameters are under ``"braid"``).
    """
    _check(seed, split)
    rng = _rng(seed, split)
    weights = VARIANT_WEIGHTS[split]
    names = list(weights)
    variant = str(rng.choice(names, p=np.array([weights[k] for k in names])))
    counts = list(PIECE_COUNT_WEIGHTS)
    n = int(rng.choice(counts, p=np.array([PIECE_COUNT_WEIGHTS[k] for k in counts])))
    order = [str(k) for k in rng.permutation(PIECES)]
    if variant == "braid":
        # The braid is the held-out style: it is always worn, plus n - 1 other pieces.
        order = ["hair"] + [k for k in order if k != "hair"]
    worn = set(order[:n])
    # Every table is drawn, worn or not and in sorted order, so a character's other pieces do not
    # depend on which ones it wears.
    tables = {}
    for name in sorted(RANGES[split]):
        tables[name] = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in sorted(RANGES[split][name].items())}
    p = {"variant": variant, "pieces": [k for k in PIECES if k in worn], "body": tables["body"]}
    for k in p["pieces"]:
        key = "braid" if (k == "hair" and variant == "braid") else k
        p[key] = tables[key]
    return p


# ---------------------------------------------------------------------------------------------
# Geometry helpers
# ---------------------------------------------------------------------------------------------


class _Fit:
    """The body being dressed: arrays and the landmark heights every piece needs."""

    def __init__(self, body: Character):
        self.char = body
        self.v = body.vertices.astype(np.float64)
        self.f = body.faces
        self.w = body.weights.astype(np.float64)
        self.jt = body.joints.astype(np.float64)
        self.labels = body.part_labels()
        jt = self.jt
        self.y_shoulder = float(0.5 * (jt[J("upperarm.L"), 1] + jt[J("upperarm.R"), 1]))
        self.y_waist = float(jt[J("spine_lower"), 1])
        self.y_hip = float(0.5 * (jt[J("upperleg.L"), 1] + jt[J("upperleg.R"), 1]))
        self.y_ankle = float(0.5 * (jt[J("foot.L"), 1] + jt[J("foot.R"), 1]))
        head = self.v[self.w[:, J("head")] > 0.6]
        self.head_lo, self.head_hi = head.min(0), head.max(0)
        self.head_c = 0.5 * (self.head_lo + self.head_hi)
        self.head_h = 0.5 * (self.head_hi - self.head_lo)

    def parts(self, *names: str) -> np.ndarray:
        """(V,) bool: body vertices labelled with one of the parts ``names``."""
        return np.isin(self.labels, [skeleton.HUMAN.part_index(n) for n in names])


def _hair_hem_height(fit: _Fit, length: float) -> float:
    """Height (m) of the lowest hair point for ``hair_length`` / ``braid_length`` = ``length``."""
    return fit.y_shoulder - length * (fit.y_shoulder - fit.y_waist)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _chain_weights(y: np.ndarray, fit: _Fit, chain: tuple[str, ...]) -> np.ndarray:
    """``(N, 21)`` weights interpolated linearly by height between the joints of ``chain``
    (top to bottom, by their rest heights); above the first joint all on it, below the last all
    on the last."""
    hs = np.array([fit.jt[J(n), 1] for n in chain])
    w = np.zeros((len(y), NJ))
    # np.interp needs increasing abscissae: the chain runs downwards.
    for k, name in enumerate(chain):
        onehot = np.zeros(len(chain))
        onehot[k] = 1.0
        w[:, J(name)] = np.interp(y, hs[::-1], onehot[::-1])
    return w


def _back_weights(y: np.ndarray, fit: _Fit) -> np.ndarray:
    """``(N, 21)`` weights of hair hanging down the back at heights ``y``: those of the skin it
    hangs over, i.e. the mean weights of the back's skin near the midline (``|x| < 5`` cm, the
    rear half of the body) per 1 cm of height, kept to the chain head -> neck -> spine_upper ->
    spine_lower -> pelvis (renormalised), smoothed over 2 cm and clamped beyond the ends.

    So hair on the back of the head turns with the head, hair hanging past the nape follows the
    neck, and the lower strands follow the upper back and the chest as the skin under them does.
    """
    from scipy.ndimage import gaussian_filter1d

    v, w = fit.v, fit.w
    strip = np.abs(v[:, 0]) < 0.05
    lo, hi = float(v[strip, 1].min()), float(v[strip, 1].max())
    edges = np.arange(lo, hi + 0.01, 0.01)
    chain = [J(n) for n in _HAIR_CHAIN]
    prof = np.full((len(edges), len(chain)), np.nan)
    b = np.clip(((v[:, 1] - lo) / 0.01).astype(int), 0, len(edges) - 1)
    for k in np.unique(b[strip]):
        m = strip & (b == k)
        zs = v[m, 2]
        back = m & (v[:, 2] <= 0.5 * (zs.min() + zs.max()))
        cw = w[back][:, chain].mean(axis=0)
        if cw.sum() > 0.5:  # a bin of arm or leg skin tells nothing about the back
            prof[k] = cw / cw.sum()
    ok = ~np.isnan(prof[:, 0])
    centres = edges + 0.005
    prof = np.stack([np.interp(centres, centres[ok], prof[ok, j]) for j in range(len(chain))], axis=1)
    prof = gaussian_filter1d(prof, sigma=2.0, axis=0, mode="nearest")
    out = np.zeros((len(y), NJ))
    for j, jj in enumerate(chain):
        out[:, jj] = np.interp(y, centres, prof[:, j])
    return out / out.sum(axis=1, keepdims=True)


def _drape(x: np.ndarray, y: np.ndarray, z0: np.ndarray, obs: np.ndarray, clear: np.ndarray, dx: float,
           slope: float = _SLOPE):  # fmt: skip
    """Hang a sheet given on an ``(R, C)`` grid (rows top to bottom) behind obstacle points.

    Each grid point ``(x, y)`` gets the largest ``z <= z0`` that is (a) not in front of the point
    above it in its column (a sheet falls, it does not swing forward) and (b) at least
    ``clear`` behind every obstacle point within ``dx`` of its column, at or a little above its
    height, and, for obstacle points below it (within :data:`_REACH`), behind them less
    ``slope`` times the height difference, so that the sheet slides over a bump instead of
    stepping over it.

    Parameters
    ----------
    x, y, z0 : (R, C) float grid coordinates and the most forward ``z`` allowed.
    obs : (N, 3) obstacle points, sorted by ``y``.
    clear : (N,) clearance to keep behind each obstacle point (m).
    dx : half-width of a column's window (m).
    slope : how steeply the sheet may approach what is below it (m forward per m of height).

    Returns
    -------
    (R, C) float64 ``z``.
    """
    R = x.shape[0]
    z = np.empty_like(z0, dtype=np.float64)
    oy = obs[:, 1]
    for r in range(R):
        lo = np.searchsorted(oy, y[r].min() - _REACH)
        hi = np.searchsorted(oy, y[r].max() + 0.015, side="right")
        P, c = obs[lo:hi], clear[lo:hi]
        zr = z0[r].astype(np.float64)
        if len(P):
            dy = y[r][:, None] - P[None, :, 1]  # > 0: obstacle below the grid point
            ok = (np.abs(P[None, :, 0] - x[r][:, None]) < dx) & (dy > -0.015) & (dy < _REACH)
            val = P[None, :, 2] - c[None] + slope * np.maximum(dy, 0.0)
            zr = np.minimum(zr, np.where(ok, val, np.inf).min(axis=1))
        if r:
            zr = np.minimum(zr, z[r - 1])
        z[r] = zr
    return z


def _grid_normals(grid: np.ndarray) -> np.ndarray:
    """``(R, C, 3)`` unit normals of a sheet grid (orientation arbitrary but consistent)."""
    tr = np.gradient(grid, axis=0)
    tc = np.gradient(grid, axis=1)
    n = np.cross(tc, tr)
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)


def _sheet(grid: np.ndarray, thickness: float, taper: np.ndarray | None = None):
    """:func:`data_gen.accessories.thick_sheet` of a hanging ``(R, C, 3)`` grid (rows top to
    bottom), optionally thinner by ``taper (R, C, 1)``; the bottom row is offset horizontally
    only, so the hem stays at its height (the measured lengths are the drawn ones)."""
    n = _grid_normals(grid)
    n[-1, :, 1] = 0.0
    n[-1] /= np.maximum(np.linalg.norm(n[-1], axis=-1, keepdims=True), 1e-12)
    if taper is not None:
        n = n * taper
    return acc_lib.thick_sheet(grid, n, thickness)


def _annulus(grid: np.ndarray, normals: np.ndarray, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """Close a periodic ``(R, K, 3)`` tube grid (rings of ``K`` points) into an annular shell of
    the given thickness: an outer and an inner layer along ``normals``, joined at both end rings.

    Returns
    -------
    (vertices (2 R K, 3), faces (4 R K, 3)), faces oriented outwards.
    """
    R, K, _ = grid.shape
    outer = (grid + 0.5 * thickness * normals).reshape(-1, 3)
    inner = (grid - 0.5 * thickness * normals).reshape(-1, 3)
    v = np.concatenate([outer, inner])
    idx = np.arange(R * K).reshape(R, K)
    a, b = idx[:-1], idx[1:]
    an, bn = np.roll(a, -1, axis=1), np.roll(b, -1, axis=1)
    quads = [np.stack([a, b, bn], -1).reshape(-1, 3), np.stack([a, bn, an], -1).reshape(-1, 3)]
    off = R * K
    f = [*quads, *(q[:, ::-1] + off for q in quads)]
    for ring in (idx[0], idx[-1][::-1]):
        rn = np.roll(ring, -1)
        f += [np.stack([ring, ring + off, rn + off], 1), np.stack([ring, rn + off, rn], 1)]
    f = np.concatenate(f).astype(np.int64)
    return v, acc_lib.orient_outward(v, f)


def _obstacles(parts: list[tuple[np.ndarray, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Stack ``(points, clearance)`` pairs into points sorted by height and their clearances."""
    P = np.concatenate([p for p, _ in parts])
    c = np.concatenate([np.full(len(p), float(cl)) for p, cl in parts])
    order = np.argsort(P[:, 1], kind="stable")
    return P[order], c[order]


# ---------------------------------------------------------------------------------------------
# The pieces
# ---------------------------------------------------------------------------------------------


def _hair_cap(fit: _Fit, p: dict, long_back: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scalp shell: ``(vertices (n, 3), faces (m, 3), weights (n, 21))``, the weights copied
    from the scalp's skin; ``long_back`` takes it down to the nape (else half as far)."""
    v, f, w = fit.v, fit.f, fit.w
    c, hh = fit.head_c, fit.head_h
    brow = c[1] + p["fringe"] * hh[1]
    # Long hair covers the back of the head down to the nape and the sides to the ears.
    back_cut = c[1] - (0.8 if long_back else 0.5) * hh[1]
    face = (v[:, 2] > c[2] + 0.2 * hh[2]) & (v[:, 1] < fit.head_hi[1] - 0.35 * hh[1])
    back = (v[:, 2] < c[2] + 0.1 * hh[2]) & (v[:, 1] > back_cut)
    ok = (w[:, J("head")] > 0.3) & ~face & ((v[:, 1] > brow) | back)
    fm = ok[f].all(1)
    thick = p["cap_thickness"] * hh[0]
    # More volume on the crown than at the fringe and the nape.
    rise = np.clip((v[:, 1] - back_cut) / max(fit.head_hi[1] - back_cut, 1e-6), 0.0, 1.0)
    sv, sf, src = acc_lib.shell_from_patch(v, f, fm, inner=0.08 * thick, outer=thick * (0.35 + 0.75 * rise))
    return sv, sf, w[src].copy()


_MIN_LOCKS = 0.35  # a front_locks value below this means no locks
_HAIR_CHAIN = ("head", "neck", "spine_upper", "spine_lower", "pelvis")


def _hair(fit: _Fit, p: dict, others: list[np.ndarray], rng: np.random.Generator):
    """Long hair: the cap, the curtain down the back and perhaps the front locks (see the module
    docstring), draped over the body and the ``others`` pieces' ``(k, 3)`` vertices.

    Returns
    -------
    (vertices (n, 3) float64, faces (m, 3) int64, weights (n, 21) float64), closed shells.
    """
    cv, cf, cw = _hair_cap(fit, p, long_back=True)
    c, hh = fit.head_c, fit.head_h
    t = p["hair_thickness"]
    y_top = c[1] + 0.45 * hh[1]
    y_hem = _hair_hem_height(fit, p["hair_length"])
    band = np.abs(cv[:, 1] - y_top) < 0.03
    w0 = float(np.abs(cv[band, 0]).max()) if band.any() else float(hh[0])
    n_tips = int(rng.integers(3, 7))
    C = 4 * n_tips + 1
    R = max(6, int(np.ceil((y_top - y_hem) / 0.02)))
    s = np.linspace(-1.0, 1.0, C)
    u = np.linspace(0.0, 1.0, R)[:, None]
    # Strand tips: a zig-zag hem whose tips (zig = 0) reach y_hem, the sides a little shorter.
    zig = np.abs(((s + 1.0) * n_tips) % 2.0 - 1.0)
    zig = 1.0 - zig if n_tips % 2 == 0 else zig
    hem = y_hem + p["hair_tips"] * (1.0 - np.cos(np.pi * zig)) / 2.0 + 0.5 * p["hair_tips"] * s**2
    # The top edge follows the round of the skull (lower at the sides), so the curtain does not
    # stand out of the cap as a square.
    top = y_top - 0.5 * hh[1] * s**2
    hem = np.minimum(hem, top - 0.05)
    Y = top[None] + u * (hem[None] - top[None])
    # The sheet is a little narrower than the cap (it is tucked under its sides) down to the jaw,
    # where it starts to widen towards the hem: hair spreads over the shoulders, not beside the ears.
    y_jaw = c[1] - 0.5 * hh[1]
    ramp = np.clip((y_jaw - Y) / max(y_jaw - y_hem, 0.05), 0.0, 1.0) ** 0.7
    half = w0 * (0.92 + (p["hair_spread"] - 0.92) * ramp)
    X = s[None] * half
    Z0 = np.full_like(X, c[2] - 0.1 * hh[2])
    clear = 0.6 * t + 0.006
    # The curtain's inner side sinks into the cap, so the two read as one mass of hair.
    obs, oc = _obstacles([(fit.v, clear)] + [(o, clear) for o in others] + [(cv, -0.2 * t)])
    Z = _drape(X, Y, Z0, obs, oc, dx=max(0.012, 1.2 * float(half.max()) / (C - 1)))
    # Shallow strand grooves, only ever backwards (the clearance stays).
    Z -= 0.25 * t * (0.5 + 0.5 * np.cos(2 * np.pi * (2 * n_tips) * (s[None] + 1.0) / 2.0)) * np.sqrt(u)
    grid = np.stack([X, Y, Z], axis=-1)
    # The sheet thins towards its top edge, which then hardly stands out of the cap.
    taper = 0.15 + 0.85 * _smoothstep(np.arange(R) / 4.0)[:, None, None]
    sheets = [_sheet(grid, t, taper)]
    if p["front_locks"] >= _MIN_LOCKS:
        sheets += _front_locks(fit, p, y_hem, cv, others, rng)
    sv, sf = acc_lib.merge_meshes(sheets)
    sw = _back_weights(sv[:, 1], fit)
    v, f = acc_lib.merge_meshes([(cv, cf), (sv, sf)])
    return v, f, np.concatenate([cw, sw])


def _front_locks(fit: _Fit, p: dict, y_hem: float, cap: np.ndarray, others: list[np.ndarray],
                 rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:  # fmt: skip
    """Two locks framing the face: tapered tubes from the cap's sides at the temples, falling in
    front of the ears and over the front of the shoulders onto the chest, ``front_locks`` of the
    way down to the curtain's hem.

    The path is draped mirrored (``z -> -z``): a lock may only move forwards as it falls, and
    keeps its clearance in front of what is below it; it may sink into the cap it comes out of."""
    c, hh = fit.head_c, fit.head_h
    r = 0.4 * p["hair_thickness"] + 0.008
    y0 = c[1] + 0.35 * hh[1]
    y1 = max(y0 - p["front_locks"] * (y0 - y_hem), y_hem + 0.02)
    n = max(8, int(np.ceil((y0 - y1) / 0.015)))
    q = np.linspace(0.0, 1.0, n)[:, None]
    clear = r + 0.006
    obs, oc = _obstacles([(fit.v, clear)] + [(o, clear) for o in others] + [(cap, -r)])
    out = []
    for sign in (1.0, -1.0):
        # On the cap's side, beside the ears (its column never sees the face), drifting outwards.
        X = sign * (hh[0] + 0.6 * r + 0.6 * r * q)
        Y = y0 + q * (y1 - y0)
        Zm = _drape(X, Y, np.full_like(X, -c[2]), obs * [1.0, 1.0, -1.0], oc, dx=r)
        path = np.concatenate([X, Y, -Zm], axis=1)
        # Thin where it comes out of the cap (no blunt end standing out of it), tapering to a tip.
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        radius = r * (1.0 - 0.8 * q[:, 0] ** 2) * (0.35 + 0.65 * _smoothstep(arc / 0.05))
        out.append(acc_lib.tube(path, radius, sides=10))
    return out


def _braid(fit: _Fit, p: dict, others: list[np.ndarray], rng: np.random.Generator):
    """Test-only hair: the cap and a three-strand braid down the middle of the back, draped over
    the body and the ``others`` pieces; ``(vertices (n, 3), faces (m, 3), weights (n, 21))``."""
    cv, cf, cw = _hair_cap(fit, p, long_back=False)
    c, hh = fit.head_c, fit.head_h
    rb = p["braid_radius"]
    # It starts inside the cap, at the back of the head, so it grows out of the hair.
    y_top = c[1] - 0.1 * hh[1]
    y_end = _hair_hem_height(fit, p["braid_length"])
    # The path is draped like one column of a sheet (the braid's axis keeps its radius clear).
    # It runs down to the tip of the tuft, which takes the last 2.2 braid radii.
    n = max(14, int(np.ceil((y_top - y_end) / 0.01)))
    Y = np.linspace(y_top, y_end, n)[:, None]
    X = np.zeros_like(Y)
    clear = rb + 0.008
    obs, oc = _obstacles([(fit.v, clear)] + [(o, clear) for o in others] + [(cv, -0.6 * rb)])
    # A braid is a heavy rope: it hangs close to the head and bends over what is below it more
    # sharply than a sheet does.
    Z = _drape(X, Y, np.full_like(X, c[2]), obs, oc, dx=rb, slope=1.5)
    full = np.concatenate([X, Y, Z], axis=1)
    k = min(int(np.searchsorted(-Y[:, 0], -(y_end + 2.2 * rb))), n - 4)
    path, tuft = full[: k + 1], full[k:].copy()
    # The tuft hangs plumb (at its rear-most, hence clear, depth), so its tip is the lowest point.
    tuft[:, 2] = tuft[-1, 2]
    # Three strands around the path, a third of a turn apart; one plait every ~3 braid radii.
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    phase = 2 * np.pi * arc / (3.2 * rb) + rng.uniform(0, 2 * np.pi)
    taper = 1.0 - 0.3 * np.clip((arc - arc[-1] + 0.12) / 0.12, 0, 1)  # thinner just above the tie
    parts = [(cv, cf)]
    for k in range(3):
        a = phase + 2 * np.pi * k / 3
        off = np.stack([0.5 * rb * np.cos(a), np.zeros_like(a), -0.35 * rb * np.sin(2 * a) - 0.1 * rb], 1)
        parts.append(acc_lib.tube(path + off * taper[:, None], 0.55 * rb * taper, sides=10))
    end = path[-1]
    parts.append(acc_lib.cylinder(end + [0, 0.3 * rb, 0], end - [0, 0.5 * rb, 0], 0.5 * rb, sides=16))
    # A tuft below the tie, ending at y_end (the measured length).
    s = np.linspace(0.0, 1.0, len(tuft))
    parts.append(acc_lib.tube(tuft, 0.7 * rb * np.sin(np.pi * (0.15 + 0.75 * s)) + 0.05 * rb, sides=12))
    v, f = acc_lib.merge_meshes(parts)
    w = np.concatenate([cw, _back_weights(v[len(cv) :, 1], fit)])
    return v, f, w


def _skirt(fit: _Fit, p: dict, seed: int):
    """A skirt by :func:`data_gen.clothing.dress` (folds from ``seed``), closed into a shell of its
    thickness: ``(vertices (n, 3), faces (m, 3), weights (n, 21))``, clothing's kNN weights."""
    spec = clothing.GarmentSpec(
        "skirt", thickness=p["skirt_thickness"], length=p["skirt_length"], flare=p["skirt_flare"],
        wrinkle=p["skirt_wrinkle"], wavelength=p["skirt_wavelength"],
    )  # fmt: skip
    dressed = clothing.dress(fit.char, [spec], seed=seed, remove_hidden=False)
    g = dressed.meta["garments"][0]
    a, n = g["first_vertex"], g["num_vertices"]
    gv = dressed.vertices[a : a + n].astype(np.float64)
    gw = dressed.weights[a : a + n].astype(np.float64)
    gf = dressed.faces[(dressed.faces >= a).all(axis=1)] - a
    # The dressed surface becomes the inner side: the shell grows outwards only.
    everything = np.ones(len(gf), dtype=bool)
    v, f, src = acc_lib.shell_from_patch(gv, gf, everything, inner=0.0, outer=p["skirt_thickness"])
    return v, f, gw[src]


def _cape(fit: _Fit, p: dict, others: list[np.ndarray], rng: np.random.Generator):
    """A cape from the shoulders down the back (see the module docstring), draped over the body
    and the ``others`` pieces: ``(vertices (n, 3), faces (m, 3), weights (n, 21))``."""
    jt = fit.jt
    t = p["cape_thickness"]
    w_top = p["cape_width"] * 0.5 * abs(jt[J("upperarm.L"), 0] - jt[J("upperarm.R"), 0])
    y_hem = fit.y_waist - p["cape_length"] * (fit.y_waist - (fit.y_ankle + _ANKLE_CLEARANCE))
    C = 21
    s = np.linspace(-1.0, 1.0, C)
    # The top edge lies along the shoulders: per column, just above the highest point of the
    # chest and arms (not the neck or head) within its window, and behind the neck.
    sup = fit.v[fit.parts("chest", "upperarm.L", "upperarm.R", "abdomen")]
    dxw = max(0.015, 1.2 * w_top / (C - 1))
    y_top = np.array([sup[np.abs(sup[:, 0] - x) < dxw, 1].max() for x in s * w_top]) + 0.5 * t + 0.004
    y_top = np.convolve(np.pad(y_top, 1, mode="edge"), np.ones(3) / 3, mode="valid")
    # Rounded top corners: the outer columns start a little lower, behind the shoulder's round.
    y_top -= 0.04 * np.abs(s) ** 3
    R = max(8, int(np.ceil((y_top.max() - y_hem) / 0.025)))
    u = np.linspace(0.0, 1.0, R)[:, None]
    # The hem is rounded: its sides a little higher than its middle (the measured length).
    Y = y_top[None] + u * (y_hem + 0.04 * s[None] ** 2 - y_top[None])
    half = w_top * (1.0 + (p["cape_flare"] - 1.0) * u)
    X = s[None] * half
    clear = 0.75 * t + 0.01
    obs, oc = _obstacles([(fit.v, clear)] + [(o, clear) for o in others])
    Z = _drape(X, Y, np.full_like(X, np.inf), obs, oc, dx=max(0.015, 1.2 * float(half.max()) / (C - 1)))
    # Where nothing is in a column (beyond the body, below the arms) it falls from the top row; a
    # cape wraps around the sides only a little: at most this far in front of its rear-most point.
    wrap = 0.35 * half * s[None] ** 2 * (1.0 - 0.6 * u)
    Z = np.minimum(Z, Z.min(axis=1, keepdims=True) + wrap)
    Z = np.minimum.accumulate(Z, axis=0)
    # Vertical folds deepening towards the hem, only ever backwards (the clearance stays).
    n_folds = int(rng.integers(3, 7))
    wave = 0.5 + 0.5 * np.cos(np.pi * n_folds * (s[None] + 1.0) + rng.uniform(0, 2 * np.pi))
    Z -= p["cape_folds"] * u**1.3 * wave
    grid = np.stack([X, Y, Z], axis=-1)
    v, f = _sheet(grid, t)
    # Weights: clavicles at the shoulders, the spine chain down the back, the thighs at a long hem.
    w = _chain_weights(v[:, 1], fit, ("spine_upper", "spine_lower", "pelvis"))
    y_su = jt[J("spine_upper"), 1]
    shoulder = _smoothstep((v[:, 1] - y_su) / max(fit.y_shoulder - y_su, 1e-6))
    side = _smoothstep((np.abs(v[:, 0]) - 0.2 * w_top) / (0.7 * w_top)) * shoulder
    for name, sign in (("clavicle.L", 1.0), ("clavicle.R", -1.0)):
        w[:, J(name)] += side * (np.sign(v[:, 0]) == sign) * 0.8
    w[:, J("spine_upper")] -= np.clip(side * 0.8, 0, w[:, J("spine_upper")])
    y_pel = jt[J("pelvis"), 1]
    leg = 0.5 * np.clip((y_pel - v[:, 1]) / max(y_pel - fit.y_ankle, 1e-6), 0, 1)
    left = 1.0 / (1.0 + np.exp(-v[:, 0] / (0.1 * w_top)))
    w *= (1.0 - leg)[:, None]
    w[:, J("upperleg.L")] += leg * left
    w[:, J("upperleg.R")] += leg * (1.0 - left)
    return v, f, w


def _sleeves(fit: _Fit, p: dict, rng: np.random.Generator):
    """Two loose, flared sleeves (see the module docstring): ``(vertices (n, 3), faces (m, 3),
    weights (n, 21))``, the left sleeve's vertices first."""
    jt = fit.jt
    t = p["sleeve_thickness"]
    ease = max(p["sleeve_ease"], t)
    torso = fit.v[fit.parts("chest", "abdomen", "neck", "pelvis")]
    up = np.array([0.0, 1.0, 0.0])
    parts, ws = [], []
    K = 28
    folds = rng.integers(5, 9)
    fold_phase = rng.uniform(0, 2 * np.pi)
    for side in "LR":
        a, e, wr = jt[J(f"upperarm.{side}")], jt[J(f"lowerarm.{side}")], jt[J(f"wrist.{side}")]
        axis = (wr - a) / np.linalg.norm(wr - a)
        length = float(np.linalg.norm(wr - a))
        arm = fit.v[fit.parts(f"upperarm.{side}", f"forearm.{side}", f"hand.{side}")]
        ta = (arm - a) @ axis
        ra = np.linalg.norm(arm - a - ta[:, None] * axis, axis=1)
        # Start where the torso ends (its side is beyond the shoulder joint), so the first,
        # tightest ring does not cut into the chest.
        tt = (torso - a) @ axis
        rt = np.linalg.norm(torso - a - tt[:, None] * axis, axis=1)
        near = rt < ra[np.abs(ta) < 0.03].max(initial=0.06) + ease + 0.02
        t0 = float(np.clip(tt[near].max(initial=0.0) + 0.01, 0.0, 0.2 * length))
        t1 = max(t0 + 0.08, p["sleeve_length"] * length)
        n = max(6, int(np.ceil((t1 - t0) / 0.015)))
        ts = np.linspace(t0, t1, n)
        r_arm = np.array([ra[np.abs(ta - x) < 0.012].max(initial=0.0) for x in ts])
        r_arm = np.maximum(r_arm, 0.02)  # a slab between two rings of the mesh: keep a radius
        q = (ts - t0) / (t1 - t0)
        r0 = r_arm + ease
        # Spare cloth beyond what the arm needs, growing towards the cuff (a bell), never less
        # towards the cuff than nearer the shoulder.
        spare = np.maximum.accumulate(np.maximum(p["sleeve_flare"] * (t1 - t0) * q**1.5 + r0[0] - r0, 0.0))
        # Loose cloth hangs: the ring is an ellipse, taller than deep, whose top rises above the
        # arm by only a share (1 - droop) of half the spare cloth while its bottom hangs the whole
        # spare cloth below the arm, a wing under the arm that grows towards the cuff.
        top = r0 + 0.5 * (1.0 - p["sleeve_droop"]) * spare
        bottom = r0 + spare
        a_v = 0.5 * (top + bottom)
        drop = a_v - top  # the ellipse's centre is this far below the arm's axis
        a_h = r0 + 0.25 * spare
        # The ellipse must still contain the arm's circle (radius r0 about the axis, ``drop`` above
        # the ellipse's centre): widen it where it would not.
        phi = np.linspace(0, 2 * np.pi, 33)[None]
        hv = r0[:, None] * np.cos(phi)
        vv = (drop[:, None] + r0[:, None] * np.sin(phi)) / a_v[:, None]
        need = np.abs(hv) / np.sqrt(np.maximum(1.0 - vv**2, 1e-6))
        a_h = np.maximum(a_h, 1.02 * need.max(axis=1))
        e1 = up - (up @ axis) * axis
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        th = 2 * np.pi * np.arange(K) / K
        # Soft folds grow towards the cuff; they only ever widen the ring.
        fold = 1.0 + 0.06 * q[:, None] ** 2 * (0.5 + 0.5 * np.sin(folds * th + fold_phase))[None]
        cv, sv = np.cos(th)[None], np.sin(th)[None]
        centre = a + ts[:, None] * axis - drop[:, None] * e1
        # The hanging wing reaches further along the arm than the top of the sleeve: a slanted
        # cuff, as the hem of a hanging sleeve falls.
        slant = 0.5 * spare[:, None] * q[:, None] ** 2 * (1.0 - cv) / 2.0
        grid = (centre[:, None] + slant[..., None] * axis + ((a_v[:, None] * cv) * fold)[..., None] * e1
                + ((a_h[:, None] * sv) * fold)[..., None] * e2)  # fmt: skip
        nrm = (cv / a_v[:, None])[..., None] * e1 + (sv / a_h[:, None])[..., None] * e2
        nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
        v, f = _annulus(grid, nrm, t)
        parts.append((v, f))
        # Weights along the arm: the upper arm, blended to the forearm over 10 cm at the elbow.
        tv = (v - a) @ axis
        te = float((e - a) @ axis)
        lower = _smoothstep((tv - (te - 0.05)) / 0.1)
        w = np.zeros((len(v), NJ))
        w[:, J(f"upperarm.{side}")] = 1.0 - lower
        w[:, J(f"lowerarm.{side}")] = lower
        ws.append(w)
    v, f = acc_lib.merge_meshes(parts)
    return v, f, np.concatenate(ws)


# ---------------------------------------------------------------------------------------------
# Measuring and building
# ---------------------------------------------------------------------------------------------


def measure_lengths(character: Character) -> dict[str, float]:
    """Lengths of the worn pieces measured on the mesh, on the scales of :data:`RANGES`.

    ``hair_length`` / ``braid_length`` from the lowest hair vertex, ``skirt_length`` and
    ``cape_length`` from the lowest vertex of the skirt / cape, all against the rig's rest joints
    (see the module docstring for the scales).

    Parameters
    ----------
    character : a costumed character (its ``meta["garments"]`` says which vertices are which).

    Returns
    -------
    dict name -> measured value, one entry per worn hair / braid, skirt and cape.
    """
    fit = _Fit(character)
    out = {}
    for g in character.meta["garments"]:
        a, n = g["first_vertex"], g["num_vertices"]
        lo = float(character.vertices[a : a + n, 1].min())
        if g["kind"] in ("hair", "braid"):
            out[f"{g['kind']}_length"] = (fit.y_shoulder - lo) / (fit.y_shoulder - fit.y_waist)
        elif g["kind"] == "skirt":
            out["skirt_length"] = (fit.y_hip - lo) / (fit.y_hip - (fit.y_ankle + _ANKLE_CLEARANCE))
        elif g["kind"] == "cape":
            out["cape_length"] = (fit.y_waist - lo) / (fit.y_waist - (fit.y_ankle + _ANKLE_CLEARANCE))
    return out


def _anny(phenotypes: dict, name: str) -> Character:
    from zptlib.core.body import anny_characters

    # One body per call, so a character never depends on which others were built with it.
    return anny_characters({k: np.array([phenotypes[k]]) for k in _PHENO}, names=[name])[0]


def make_character(seed: int, split: str = "train") -> Character:
    """One costumed character, from its own seed only.

    Parameters
    ----------
    seed : per-character seed.
    split : ``"train"`` or ``"test"``.

    Returns
    -------
    Character (T-pose, canonical frame, feet on y = 0): vertices ``(V, 3)`` -- the Anny body's
    13,718 first, unchanged, then each piece's --, faces ``(F, 3)``, weights ``(V, 21)`` (rows sum
    to 1), joints ``(21, 3)`` (the body's); ``meta`` as in the module docstring.
    """
    p = draw_params(seed, split)
    name = f"{FAMILY}-{split}-{int(seed)}"
    body = _anny(p["body"], name)
    fit = _Fit(body)
    built: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
    for kind in p["pieces"]:
        # Each piece has its own stream, so wearing one more piece changes none of the others.
        prng = np.random.default_rng([int(seed), SPLITS.index(split), 0xC057, 1 + PIECES.index(kind)])
        others = [b[1] for b in built]
        if kind == "skirt":
            v, f, w = _skirt(fit, p["skirt"], seed=int(prng.integers(2**31)))
        elif kind == "sleeves":
            v, f, w = _sleeves(fit, p["sleeves"], prng)
        elif kind == "cape":
            v, f, w = _cape(fit, p["cape"], others, prng)
        elif p["variant"] == "braid":
            kind = "braid"
            v, f, w = _braid(fit, p["braid"], others, prng)
        else:
            v, f, w = _hair(fit, p["hair"], others, prng)
        built.append((kind, v, f, w))
    verts, faces, weights = [fit.v], [fit.f], [fit.w]
    n = len(fit.v)
    garments = []
    for kind, v, f, w in built:
        verts.append(v)
        faces.append(f + n)
        # The pieces' rows are normalised here; the body's weights stay exactly Anny's.
        w = np.clip(w, 0.0, None)
        weights.append(w / w.sum(axis=1, keepdims=True))
        garments.append({"kind": kind, "first_vertex": int(n), "num_vertices": int(len(v))})
        n += len(v)
    char = Character(np.concatenate(verts), np.concatenate(faces), np.concatenate(weights), fit.jt, name=name)
    char.meta = {
        "source": "data_gen.costume",
        "family": FAMILY,
        "split": split,
        "variant": p["variant"],
        "seed": int(seed),
        "params": p,
        "pieces": [g["kind"] for g in garments],
        "body_vertices": int(len(fit.v)),
        "garments": garments,
        "phenotype": dict(p["body"]),
    }
    char.meta["measured"] = measure_lengths(char)
    return char


def costume_labels(character: Character) -> np.ndarray:
    """(V,) int64 labels: 0 for the body, ``k`` for the vertices of the ``k``-th piece of
    ``meta["garments"]`` (for colouring a costumed character)."""
    lab = np.zeros(character.num_vertices, dtype=np.int64)
    for k, g in enumerate(character.meta["garments"], start=1):
        lab[g["first_vertex"] : g["first_vertex"] + g["num_vertices"]] = k
    return lab


def sample_costume(n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` costumed characters.

    Parameters
    ----------
    n : number of characters.
    seed : base seed; character ``i`` is ``make_character(seed * 100_000 + i, split)``, so it is
        the same whatever else is built and in which order.
    split : ``"train"`` or ``"test"`` (the test split has the ``braid`` variant and slightly wider
        ranges, see :data:`RANGES`).

    Returns
    -------
    list of ``n`` rigged Characters (vertices ``(V, 3)``, faces ``(F, 3)``, weights ``(V, 21)``,
    joints ``(21, 3)``), each with its ``meta`` (see :func:`make_character`).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0:
        raise ValueError(f"n must be a positive int, got {n!r}")
    _check(seed, split)
    return [make_character(int(seed) * 100_000 + i, split) for i in range(int(n))]


__all__ = [
    "FAMILY", "PIECES", "PIECE_COUNT_WEIGHTS", "RANGES", "SPLITS", "TEST_ONLY_VARIANT", "VARIANT_WEIGHTS",
    "costume_labels", "draw_params", "make_character", "measure_lengths", "sample_costume",
]  # fmt: skip
