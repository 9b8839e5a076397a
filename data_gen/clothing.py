"""Clothed test humans: Anny bodies wearing procedural garments (the paper's 16 MGN humans).

A garment is built in two ways, both in the rest (T-) pose:

* **offset shell** (shirt, jacket, trousers, the waistband of a skirt, the bodice of a dress or
  long coat): a region of the body surface chosen by part labels and heights, subdivided once,
  pushed outward along smoothed normals by the garment's thickness plus the thickness of the
  garments already under it, with procedural wrinkles; its hems and cuffs are made planar, and it
  is relaxed by Laplacian steps while kept at least half its thickness outside the body (signed
  distance). Shells are layered inner to outer: trousers, shirt, skirt, jacket, dress / coat.
* **hanging tube** (the lower part of a skirt, dress or long coat): the shell above ends at the
  seat (a little above the crotch, where the torso's cross-section is still one loop), is draped
  there (smoothed across the groin and the small of the back), and a surface of revolution about
  a vertical axis is zipped onto its lower hem and grown ring by ring down to the garment's hem.
  Each ring encloses the convex hull of what lies under it at its height (legs, trousers) plus a
  clearance and widens by ``flare`` per metre of drop, so a skirt bridges the gap between the
  legs instead of wrapping each leg. Vertical folds deepen towards the hem.

Skinning: body vertices keep their weights; garment vertices take the inverse-distance weighted
weights of their ``k`` nearest body vertices, smoothed along the rings of a hanging tube (a
circular Gaussian of 40 degrees) and then by a few Laplacian steps over the garment mesh, so
neighbouring garment vertices move alike and a stride stretches a skirt a little everywhere
rather than tearing it between the legs. Skin hidden under a tight shell (more than two rings
inside its region), and islands of skin left under cloth, are removed, as a scanned clothed human
has no skin under its clothes. The result is one :class:`~zptlib.core.character.Character`: several
mesh components, not watertight (occupancy is by winding numbers), at most ``max_vertices``
(25k) vertices: inner garments are left unsubdivided when the budget would be exceeded.

Garment kinds and parameter ranges drawn by :func:`sample_outfit` (lengths in metres; ``length``
and ``sleeve`` are fractions whose meaning depends on the kind, see :class:`GarmentSpec`; the
wrinkle wavelength is drawn in 0.05 - 0.12 m for every kind):

==============  =========  ==============  ===========  ============  =============  ==========
kind            slot       thickness (m)   length       sleeve        flare          wrinkle (m)
==============  =========  ==============  ===========  ============  =============  ==========
shirt           top        0.006 - 0.015   0.5 - 1.0    0.15 - 1.0    --             0 - 0.006
jacket          top        0.015 - 0.030   0.7 - 1.0    0.85 - 1.0    --             0 - 0.008
trousers        bottom     0.005 - 0.012   0.8 - 1.0    --            --             0 - 0.005
baggy-trousers  bottom     0.015 - 0.030   0.9 - 1.0    --            0.01 - 0.04    0.004 - 0.012
skirt           bottom     0.006 - 0.012   0.3 - 0.8    --            0.10 - 0.45    0.005 - 0.020
dress           full       0.006 - 0.012   0.3 - 0.9    0.0 - 0.4     0.10 - 0.40    0.005 - 0.020
long-coat       full       0.015 - 0.030   0.55 - 0.85  0.9 - 1.0     0.05 - 0.25    0.004 - 0.015
==============  =========  ==============  ===========  ============  =============  ==========

Outfits (one family per character): shirt or jacket over trousers / baggy trousers / a skirt; a
dress; a long coat over trousers or baggy trousers. Body phenotypes use the documented ranges of
:data:`data_gen.humans.PHENOTYPE_RANGES` from their own seed stream (a ``SeedSequence`` keyed by
the set seed and a tag), disjoint from the training humans'.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.spatial import ConvexHull, cKDTree

from zptlib.core import mesh as meshlib
from zptlib.core import skeleton
from zptlib.core.character import Character

#: Garment kinds and the slot each fills.
GARMENT_SLOTS: dict[str, str] = {
    "shirt": "top",
    "jacket": "top",
    "trousers": "bottom",
    "baggy-trousers": "bottom",
    "skirt": "bottom",
    "dress": "full",
    "long-coat": "full",
}
GARMENT_KINDS: tuple[str, ...] = tuple(GARMENT_SLOTS)


def _ranges(thickness, length, sleeve, flare, wrinkle) -> dict[str, tuple[float, float]]:
    return dict(thickness=thickness, length=length, sleeve=sleeve, flare=flare, wrinkle=wrinkle)


#: Sampling ranges (low, high) per kind and parameter; see the module table.
GARMENT_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    #                 thickness        length       sleeve       flare          wrinkle
    "shirt": _ranges((0.006, 0.015), (0.5, 1.0), (0.15, 1.0), (0.0, 0.0), (0.0, 0.006)),
    "jacket": _ranges((0.015, 0.030), (0.7, 1.0), (0.85, 1.0), (0.0, 0.0), (0.0, 0.008)),
    "trousers": _ranges((0.005, 0.012), (0.8, 1.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.005)),
    "baggy-trousers": _ranges((0.015, 0.030), (0.9, 1.0), (0.0, 0.0), (0.01, 0.04), (0.004, 0.012)),
    "skirt": _ranges((0.006, 0.012), (0.3, 0.8), (0.0, 0.0), (0.10, 0.45), (0.005, 0.020)),
    "dress": _ranges((0.006, 0.012), (0.3, 0.9), (0.0, 0.4), (0.10, 0.40), (0.005, 0.020)),
    "long-coat": _ranges((0.015, 0.030), (0.55, 0.85), (0.9, 1.0), (0.05, 0.25), (0.004, 0.015)),
}  # fmt: skip

#: Outfit families drawn by :func:`sample_outfit`: lists of (kind choices) from inner to outer.
OUTFIT_FAMILIES: dict[str, tuple[tuple[str, ...], ...]] = {
    "top+trousers": (("trousers",), ("shirt", "jacket")),
    "top+baggy": (("baggy-trousers",), ("shirt", "jacket")),
    "top+skirt": (("shirt",), ("skirt",)),
    "dress": (("dress",),),
    "long-coat": (("trousers", "baggy-trousers"), ("long-coat",)),
}

# Build order, inner to outer: a shirt is tucked into a skirt, a jacket or coat goes over all.
_LAYER = {"trousers": 0, "baggy-trousers": 0, "shirt": 1, "skirt": 2, "jacket": 3, "dress": 4, "long-coat": 4}
_TUBE_KINDS = ("skirt", "dress", "long-coat")


@dataclass(frozen=True)
class GarmentSpec:
    """Parameters of one procedural garment (sampling ranges in :data:`GARMENT_RANGES`).

    Attributes
    ----------
    kind : one of :data:`GARMENT_KINDS`.
    thickness : offset of the shell from what it covers, metres, in (0, 0.08]; for skirts,
        dresses and coats it is also the clearance of the hanging part around the legs.
    length : fraction in [0, 1]. Tops: hem from the waist (0) down to the hip joints (1).
        Trousers: leg from the crotch (0) down to the ankle (1). Skirt, dress, long coat: hem from
        the hips (0) down to just above the ankle (1).
    sleeve : fraction in [0, 1] of the arm covered, from the shoulder (0, sleeveless) to the
        wrist (1); tops, dresses and coats only.
    flare : skirts, dresses, coats: widening of the hanging part, metres of radius per metre of
        drop, in [0, 1]. Baggy trousers: extra looseness at the ankle, metres, in [0, 0.08].
    wrinkle : amplitude of the procedural wrinkles (offset shells) and folds (hanging parts),
        metres, in [0, 0.05].
    wavelength : wrinkle wavelength, metres, in [0.02, 0.5].
    """

    kind: str
    thickness: float
    length: float = 1.0
    sleeve: float = 0.0
    flare: float = 0.0
    wrinkle: float = 0.0
    wavelength: float = 0.08

    def __post_init__(self):
        if self.kind not in GARMENT_SLOTS:
            raise ValueError(f"unknown garment kind {self.kind!r}; choose one of {GARMENT_KINDS}")
        checks = {
            "thickness": (self.thickness, 1e-4, 0.08),
            "length": (self.length, 0.0, 1.0),
            "sleeve": (self.sleeve, 0.0, 1.0),
            "flare": (self.flare, 0.0, 1.0 if self.kind in _TUBE_KINDS else 0.08),
            "wrinkle": (self.wrinkle, 0.0, 0.05),
            "wavelength": (self.wavelength, 0.02, 0.5),
        }
        for name, (val, lo, hi) in checks.items():
            if not (np.isfinite(val) and lo <= val <= hi):
                raise ValueError(f"garment {self.kind!r}: {name} = {val} outside [{lo}, {hi}]")

    @property
    def slot(self) -> str:
        """``"top"``, ``"bottom"`` or ``"full"``."""
        return GARMENT_SLOTS[self.kind]


def sample_garment(kind: str, rng: np.random.Generator) -> GarmentSpec:
    """One garment of a given kind with parameters uniform in :data:`GARMENT_RANGES`."""
    if kind not in GARMENT_RANGES:
        raise ValueError(f"unknown garment kind {kind!r}; choose one of {GARMENT_KINDS}")
    r = GARMENT_RANGES[kind]
    vals = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in r.items()}
    return GarmentSpec(kind=kind, wavelength=float(rng.uniform(0.05, 0.12)), **vals)


def sample_outfit(seed: int, family: str | None = None) -> list[GarmentSpec]:
    """Draw an outfit: a top and a bottom, or a dress, or a long coat over trousers.

    Parameters
    ----------
    seed : random seed; same seed, same outfit.
    family : one of :data:`OUTFIT_FAMILIES` (default: drawn with the seed).

    Returns
    -------
    list of GarmentSpec, inner layer first.
    """
    if family is not None and family not in OUTFIT_FAMILIES:
        raise ValueError(f"unknown outfit family {family!r}; choose one of {tuple(OUTFIT_FAMILIES)}")
    rng = np.random.default_rng(seed)
    fams = tuple(OUTFIT_FAMILIES)
    fam = family or fams[int(rng.integers(len(fams)))]
    return [sample_garment(str(rng.choice(choices)), rng) for choices in OUTFIT_FAMILIES[fam]]


# ---------------------------------------------------------------------------------------------
# Mesh helpers
# ---------------------------------------------------------------------------------------------


def _noise(p: np.ndarray, rng: np.random.Generator, wavelength: float, n_waves: int = 10) -> np.ndarray:
    """Smooth random field in about [-1, 1] at points ``p (N, 3)``: a sum of plane waves."""
    d = rng.normal(size=(n_waves, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    k = 2 * np.pi / wavelength * rng.uniform(0.7, 1.4, size=n_waves)
    phase = rng.uniform(0, 2 * np.pi, size=n_waves)
    s = np.sin(p @ (d * k[:, None]).T + phase).sum(axis=1)
    return np.clip(s / np.sqrt(n_waves / 2), -1.5, 1.5) / 1.5


# ---------------------------------------------------------------------------------------------
# Body landmarks and context
# ---------------------------------------------------------------------------------------------


@dataclass
class _Body:
    """The body being dressed, with what every garment needs."""

    char: Character
    A: sp.csr_matrix  # vertex adjacency
    normals: np.ndarray  # (V, 3) smoothed outward normals
    labels: np.ndarray  # (V,) part labels
    tree: cKDTree
    y_waist: float
    y_hip: float
    y_crotch: float
    y_ankle: float
    y_seat: float  # a little above the crotch: the lowest height where the torso is one loop
    cover: np.ndarray  # (V,) thickness of the garments already on each body vertex
    hidden: np.ndarray  # (V,) bool, body vertices hidden under a tight shell
    raw_normals: np.ndarray  # (V, 3) unsmoothed vertex normals (for signs of distances)
    aabb: object  # igl.AABB of the body mesh


def _body_context(body: Character) -> _Body:
    import igl

    v, f = body.vertices.astype(np.float64), body.faces
    A = meshlib.vertex_adjacency(f, len(v))
    raw = meshlib.vertex_normals(v, f)
    aabb = igl.AABB()
    aabb.init(v, f)
    # Smoothed normals: shells follow the broad shape, not every crease of the skin.
    nrm = meshlib.laplacian_smooth(raw, A, 8)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    labels = body.part_labels()
    J = {n: body.joints[i] for i, n in enumerate(skeleton.HUMAN.joint_names)}
    y_hip = float((J["upperleg.L"][1] + J["upperleg.R"][1]) / 2)
    y_waist = float(J["spine_lower"][1]) + 0.02
    y_ankle = float((J["foot.L"][1] + J["foot.R"][1]) / 2)
    # Crotch: the highest point between the legs, i.e. the lowest body point near the midplane
    # in the pelvis part
    P = skeleton.HUMAN.part_names
    # (pelvis part only: the thighs of a heavy body touch below the crotch).
    mid = (labels == P.index("pelvis")) & (np.abs(v[:, 0]) < 0.015)
    y_crotch = float(v[mid, 1].min()) if mid.any() else y_hip - 0.08
    y_seat = y_crotch + 0.3 * (y_hip - y_crotch)
    return _Body(body, A, nrm, labels, cKDTree(v), y_waist, y_hip, y_crotch, y_ankle, y_seat,
                 np.zeros(len(v)), np.zeros(len(v), dtype=bool), raw, aabb)  # fmt: skip


def _parts(*names: str) -> list[int]:
    return [skeleton.HUMAN.part_names.index(n) for n in names]


def _arm_fraction(body: _Body) -> np.ndarray:
    """(V,) position along the arm from the upper-arm joint (0) to the wrist (1); -inf off the arms."""
    j = body.char.joints
    x = body.char.vertices[:, 0].astype(np.float64)
    ua = abs(float(j[skeleton.HUMAN.joint_index("upperarm.L")][0]))
    wr = abs(float(j[skeleton.HUMAN.joint_index("wrist.L")][0]))
    t = (np.abs(x) - ua) / (wr - ua)
    arm_parts = _parts("upperarm.L", "upperarm.R", "forearm.L", "forearm.R", "hand.L", "hand.R")
    arm = np.isin(body.labels, arm_parts)
    return np.where(arm, t, -np.inf)


def _region(body: _Body, spec: GarmentSpec, part: str) -> np.ndarray:
    """(V,) bool body vertices covered by the offset part of a garment."""
    y = body.char.vertices[:, 1]
    lab = body.labels
    if part == "top":
        # Thighs too: at the sides, the thigh part reaches above the hip joints.
        torso = np.isin(lab, _parts("chest", "abdomen", "pelvis", "thigh.L", "thigh.R"))
        t = _arm_fraction(body)
        # Sleeves end at ``sleeve`` of the way to the wrist; a sleeveless top keeps the shoulder cap.
        arms = np.isfinite(t) & (t <= max(spec.sleeve, 0.02)) & ~np.isin(lab, _parts("hand.L", "hand.R"))
        if spec.kind in ("dress", "long-coat"):
            y_hem = body.y_seat  # the hanging part starts here
        else:
            y_hem = body.y_waist - spec.length * (body.y_waist - body.y_hip)
        return (torso | arms) & (y >= y_hem)
    if part == "trousers":
        y_end = body.y_crotch - spec.length * (body.y_crotch - (body.y_ankle + 0.03))
        legs = np.isin(lab, _parts("abdomen", "pelvis", "thigh.L", "thigh.R", "shin.L", "shin.R"))
        return legs & (y <= body.y_waist - 0.02) & (y >= y_end)
    if part == "band":  # waistband of a skirt
        hips = np.isin(lab, _parts("abdomen", "pelvis", "thigh.L", "thigh.R"))
        return hips & (y <= body.y_waist) & (y >= body.y_seat)
    raise ValueError(part)


# ---------------------------------------------------------------------------------------------
# Garment pieces
# ---------------------------------------------------------------------------------------------


@dataclass
class _Piece:
    vertices: np.ndarray  # (n, 3) float64
    faces: np.ndarray  # (m, 3) int64
    smooth_iters: int  # weight smoothing iterations
    grid: np.ndarray | None = None  # (R, K) vertex indices of a hanging tube's rings, top first
    need: np.ndarray | None = None  # (n,) clearance a shell keeps from the body


def _offset_shell(body: _Body, spec: GarmentSpec, mask: np.ndarray, rng: np.random.Generator,
                  subdivide: bool = True) -> _Piece:  # fmt: skip
    """A shell over the body vertices in ``mask`` (subdivided once), offset outward (see module doc)."""
    bv = body.char.vertices.astype(np.float64)
    bf = body.char.faces
    fm = bf[mask[bf].all(axis=1)]
    if len(fm) < 20:
        raise ValueError(f"garment {spec.kind!r}: its region on this body is empty")
    fm = meshlib.largest_component(fm)
    src = np.unique(fm)
    local = np.full(len(bv), -1)
    local[src] = np.arange(len(src))
    f0 = local[fm]
    if subdivide:
        S, f1 = meshlib.subdivide(f0, len(src))
    else:
        S, f1 = sp.identity(len(src), format="csr"), f0
    P = S @ bv[src]
    N = S @ body.normals[src]
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
    cover = S @ body.cover[src]

    # Thickness: own ease (baggy trousers loosen towards the ankle) plus wrinkles.
    t = np.full(len(P), spec.thickness)
    if spec.kind == "baggy-trousers":
        # Snug at the waistband, loose from the seat down, looser still at the ankle.
        seat = np.clip((body.y_waist - P[:, 1]) / max(body.y_waist - body.y_crotch, 1e-3), 0, 1)
        drop = np.clip((body.y_crotch - P[:, 1]) / max(body.y_crotch - body.y_ankle, 1e-3), 0, 1)
        t = t * (0.3 + 0.7 * seat) + spec.flare * drop
    # Wrinkles of a shell stay below its ease; a dress's or coat's big folds are for its skirt.
    amp = min(spec.wrinkle, spec.thickness) * (0.3 if spec.kind in _TUBE_KINDS else 1.0)
    wr = amp * _noise(P, rng, spec.wavelength)
    off = cover + t + wr
    X = P + off[:, None] * N

    # Relax the shell (not its hems) so the offset of concave spots does not crease it.
    A1 = meshlib.vertex_adjacency(f1, len(P))
    bnd = np.zeros(len(P), dtype=bool)
    for loop in meshlib.boundary_loops(f1):
        bnd[loop] = True
        # Hems and cuffs follow the body's edges and zig-zag; a planar loop looks cut.
        q = X[loop]
        c = q.mean(axis=0)
        nrm = np.linalg.svd(q - c, full_matrices=False)[2][-1]
        dist = (q - c) @ nrm
        if np.sqrt(np.mean(dist**2)) < 0.015:
            X[loop] = q - dist[:, None] * nrm
    need = cover + 0.5 * t
    legs = np.isin(body.labels[src], _parts("thigh.L", "thigh.R", "shin.L", "shin.R"))
    leg1 = (S @ legs.astype(float)) > 0.99
    side = np.sign(S @ bv[src, 0])
    for _ in range(3):
        X = meshlib.laplacian_smooth(X, A1, 3, lam=0.5, fixed=bnd)
        # Keep every shell vertex outside the body by at least what it covers plus half its ease.
        X = _push_out(X, body, need, N)
        if spec.kind in ("trousers", "baggy-trousers"):
            # Trouser legs keep to their side of the midplane (loose legs would cross otherwise).
            X[leg1, 0] = side[leg1] * np.maximum(np.abs(X[leg1, 0]), 0.004)

    # Bookkeeping for the outer layers: what this shell covers, and the skin it hides.
    covered = np.zeros(len(bv))
    covered[src] = off[: len(src)] + amp
    grown = np.maximum(covered, (body.A @ sp.diags(covered)).max(axis=1).toarray().ravel())
    # Taper the edge of what is covered so an outer layer rises over a waistband gradually.
    body.cover = np.maximum(
        body.cover, np.maximum(grown, meshlib.laplacian_smooth(grown[:, None], body.A, 6)[:, 0])
    )
    inner = np.zeros(len(bv), dtype=bool)
    inner[src] = True
    for _ in range(2):  # erode by two rings: the skin near a hem stays visible
        edge = (body.A @ (~inner).astype(float)) > 0
        inner &= ~edge
    body.hidden |= inner
    return _Piece(X, f1, smooth_iters=6, need=need)


def _hull_radius(pts2: np.ndarray, centre: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Distance from ``centre`` to the convex hull boundary of 2-D points along unit ``dirs (K, 2)``."""
    if len(pts2) < 4:
        return np.zeros(len(dirs))
    try:
        hull = ConvexHull(pts2)
    except Exception:  # degenerate band (collinear points)
        return np.zeros(len(dirs))
    n, d = hull.equations[:, :2], hull.equations[:, 2]
    slack = -(n @ centre + d)  # > 0 when the centre is inside
    nu = dirs @ n.T  # (K, E)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(nu > 1e-9, slack[None] / nu, np.inf)
    return np.clip(r.min(axis=1), 0, None)


def _signed_distance(body: _Body, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of points to the body (negative inside) and their closest body points.

    The sign is that of the offset along the body normal interpolated at the closest point, which
    is reliable this close to the skin and an order of magnitude faster than a winding number.
    """
    bv, bf = body.char.vertices.astype(np.float64), body.char.faces
    d2, face, C = body.aabb.squared_distance(bv, bf, np.ascontiguousarray(X, dtype=np.float64))
    tri = bv[bf[face]]  # (n, 3, 3)
    # Barycentric coordinates of the closest points.
    e0, e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], C - tri[:, 0]
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    d20, d21 = (e2 * e0).sum(1), (e2 * e1).sum(1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-18)
    b1 = (d11 * d20 - d01 * d21) / den
    b2 = (d00 * d21 - d01 * d20) / den
    bary = np.stack([1 - b1 - b2, b1, b2], axis=1)
    n = (body.raw_normals[bf[face]] * bary[..., None]).sum(axis=1)
    sign = np.where(((X - C) * n).sum(axis=1) < 0, -1.0, 1.0)
    return sign * np.sqrt(np.maximum(d2, 0)), C


def _push_out(X: np.ndarray, body: _Body, need: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Move points closer to (or inside) the body than ``need`` out to that distance."""
    s, C = _signed_distance(body, X)
    low = s < need
    d = X[low] - C[low]
    dn = np.linalg.norm(d, axis=1, keepdims=True)
    dirn = np.where(dn > 1e-6, d / np.maximum(dn, 1e-12) * np.sign(s[low])[:, None], fallback[low])
    X = X.copy()
    X[low] = C[low] + dirn * need[low, None]
    return X


def _drape(piece: _Piece, body: _Body, y_full: float, y_none: float, rounds: int = 12) -> None:
    """Let the lower part of a dress's or coat's shell hang: span the groin and the small of the
    back instead of following them (in place).

    Vertices below ``y_none`` are relaxed by Laplacian smoothing (its lower hem along itself),
    fully below ``y_full`` and fading out at ``y_none``, and pushed back out of the body after
    every round; smoothing flattens hollows, the push keeps the bumps it must cover.
    """
    X, f = piece.vertices, piece.faces
    n = len(X)
    A = meshlib.vertex_adjacency(f, n).tolil()
    for loop in meshlib.boundary_loops(f):
        for i, v in enumerate(loop):  # a hem vertex relaxes along the hem only
            A.rows[v] = sorted({int(loop[i - 1]), int(loop[(i + 1) % len(loop)])})
            A.data[v] = [1.0] * len(A.rows[v])
    A = A.tocsr()
    w = np.clip((y_none - X[:, 1]) / max(y_none - y_full, 1e-6), 0, 1)[:, None]
    move = w[:, 0] > 0
    if not move.any():
        return
    deg = np.maximum(np.asarray(A.sum(axis=1)).ravel(), 1)
    for _ in range(rounds):
        for _ in range(3):
            avg = (A @ X) / deg[:, None]
            X = X + 0.5 * w * (avg - X)
        X[move] = _push_out(X[move], body, piece.need[move], meshlib.vertex_normals(X, f)[move])
    piece.vertices[:] = X


def _hanging_tube(body: _Body, spec: GarmentSpec, top: _Piece, dressed: np.ndarray,
                  rng: np.random.Generator) -> _Piece:  # fmt: skip
    """Grow the hanging part of a skirt / dress / coat from the lowest boundary loop of ``top``."""
    loops = meshlib.boundary_loops(top.faces)
    loop = min(loops, key=lambda lp: top.vertices[lp, 1].mean())
    _drape(top, body, body.y_hip - 0.02, body.y_hip + 0.06)
    L = top.vertices[loop]
    centre = L[:, [0, 2]].mean(axis=0)
    # Orient the loop counter-clockwise seen from above (angle from +z towards +x increasing).
    ang = np.unwrap(np.arctan2(L[:, 0] - centre[0], L[:, 2] - centre[1]))
    if ang[-1] < ang[0]:
        loop, L = loop[::-1], L[::-1]
    # Loop angles, made monotone (the loop may zig-zag a little); the rings below have uniform
    # angles and are zipped onto the loop, so no column is squeezed against its neighbour.
    theta = np.maximum.accumulate(np.unwrap(np.arctan2(L[:, 0] - centre[0], L[:, 2] - centre[1])))
    K0 = len(loop)
    K = max(24, K0)
    uniform = theta[0] + 2 * np.pi * np.arange(K) / K
    dirs = np.stack([np.sin(uniform), np.cos(uniform)], axis=1)  # (x, z)
    per = theta[0] + 2 * np.pi
    th_ext = np.concatenate([theta, [per]])

    def on_loop(values):  # loop values at the uniform angles (periodic interpolation)
        return np.interp(uniform, th_ext, np.concatenate([values, values[:1]]))

    y_top = on_loop(L[:, 1])
    y_hem = body.y_hip - spec.length * (body.y_hip - (body.y_ankle + 0.06))
    y_hem = min(y_hem, float(y_top.min()) - 0.05)
    R = max(3, int(np.ceil((float(y_top.mean()) - y_hem) / 0.02)))
    r_prev = on_loop(np.linalg.norm(L[:, [0, 2]] - centre, axis=1))
    folds_n = rng.integers(5, 13, size=3)
    folds_p = rng.uniform(0, 2 * np.pi, size=3)
    fold = sum(np.sin(n * uniform + p) for n, p in zip(folds_n, folds_p)) / 3
    wob = _noise(np.stack([np.cos(uniform), np.sin(uniform), np.zeros(K)], 1) * 0.3, rng, 0.25)
    dxz = dressed[:, [0, 2]]
    rings = []
    for j in range(1, R + 1):
        u = j / R
        y = y_top + (y_hem - y_top) * u
        ym = float(y.mean())
        band = np.abs(dressed[:, 1] - ym) < 0.025
        need = _hull_radius(dxz[band], centre, dirs) + spec.thickness
        dy = float(np.mean(y_top - y) / j)
        r = np.maximum(r_prev + spec.flare * dy, need)
        # Circular smoothing keeps the cross-section round-ish; the need is re-imposed after.
        for _ in range(2):
            r = 0.25 * np.roll(r, 1) + 0.5 * r + 0.25 * np.roll(r, -1)
        r = np.maximum(r, need)
        r_prev = r
        # Folds deepen towards the hem; they never dig into what is underneath.
        rr = np.maximum(r + spec.wrinkle * u * (fold + 0.3 * wob), need - 0.5 * spec.thickness)
        rings.append(np.stack([centre[0] + rr * dirs[:, 0], y, centre[1] + rr * dirs[:, 1]], axis=1))
    rings = np.concatenate(rings)
    n0 = len(top.vertices)
    idx = n0 + np.arange(R * K).reshape(R, K)
    # Zip the loop (K0 vertices at angles theta) onto ring 1 (K uniform angles), then a grid.
    zf = []
    i = k = 0
    ta, tb = th_ext, np.concatenate([uniform, [per]])
    while i < K0 or k < K:
        if k >= K or (i < K0 and ta[i + 1] <= tb[k + 1]):
            zf.append((loop[i], idx[0, k % K], loop[(i + 1) % K0]))
            i += 1
        else:
            zf.append((loop[i % K0], idx[0, k], idx[0, (k + 1) % K]))
            k += 1
    a, b = idx[:-1], idx[1:]
    an, bn = np.roll(a, -1, axis=1), np.roll(b, -1, axis=1)
    f = np.concatenate([np.array(zf), np.stack([a, b, bn], -1).reshape(-1, 3),
                        np.stack([a, bn, an], -1).reshape(-1, 3)])  # fmt: skip
    V = np.concatenate([top.vertices, rings])
    # Outward normals, like the shell (whose orientation comes from the body).
    fn = np.cross(V[f[:, 1]] - V[f[:, 0]], V[f[:, 2]] - V[f[:, 0]])
    cen = V[f].mean(axis=1)
    radial = cen[:, [0, 2]] - centre
    if (fn[:, 0] * radial[:, 0] + fn[:, 2] * radial[:, 1]).sum() < 0:
        f = f[:, ::-1]
    return _Piece(V, np.concatenate([top.faces, f]), smooth_iters=8, grid=idx)


def _garment_weights(body: _Body, piece: _Piece, k: int = 8, ring_sigma_deg: float = 40.0) -> np.ndarray:
    """Inverse-distance weights of the ``k`` nearest body vertices, Laplacian-smoothed over the garment.

    A hanging tube is first smoothed along its rings with a circular Gaussian of
    ``ring_sigma_deg``: the front and back of a skirt then blend from one thigh to the other over
    a quarter turn instead of a few vertices, so a stride stretches the whole skirt a little rather
    than the strip between the legs a lot.
    """
    from scipy.ndimage import gaussian_filter1d

    d, i = body.tree.query(piece.vertices, k=k)
    w = 1.0 / np.maximum(d, 1e-4) ** 2
    w /= w.sum(axis=1, keepdims=True)
    W = (body.char.weights[i] * w[..., None]).sum(axis=1).astype(np.float64)
    if piece.grid is not None:
        K = piece.grid.shape[1]
        G = W[piece.grid]  # (R, K, J)
        W[piece.grid] = gaussian_filter1d(G, sigma=K * ring_sigma_deg / 360.0, axis=1, mode="wrap")
    A = meshlib.vertex_adjacency(piece.faces, len(piece.vertices))
    W = meshlib.laplacian_smooth(W, A, piece.smooth_iters, lam=0.5)
    W = np.clip(W, 0, None)
    return W / W.sum(axis=1, keepdims=True)


# ---------------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------------


def _build_pieces(body: Character, order: list[GarmentSpec], seed: int, coarse: int = 0):
    """Build the garments in layer order; the first ``coarse`` ones are not subdivided."""
    rng = np.random.default_rng(seed)
    ctx = _body_context(body)
    pieces: list[tuple[GarmentSpec, _Piece]] = []
    for i, g in enumerate(order):
        grng = np.random.default_rng(rng.integers(2**63))
        sub = i >= coarse
        if g.kind in ("trousers", "baggy-trousers"):
            piece = _offset_shell(ctx, g, _region(ctx, g, "trousers"), grng, sub)
        elif g.kind in ("shirt", "jacket"):
            piece = _offset_shell(ctx, g, _region(ctx, g, "top"), grng, sub)
        else:
            top = _offset_shell(ctx, g, _region(ctx, g, "band" if g.kind == "skirt" else "top"), grng, sub)
            # The hanging part clears the body and the garments under it (not its own bodice,
            # which is already one thickness out).
            dressed = np.concatenate([body.vertices.astype(np.float64)] + [p.vertices for _, p in pieces])
            piece = _hanging_tube(ctx, g, top, dressed, grng)
        pieces.append((g, piece))
    return ctx, pieces


def _kept_body(ctx: _Body, remove_hidden: bool) -> tuple[np.ndarray, np.ndarray]:
    """Body vertices kept (sorted indices) and the kept faces (old indices)."""
    import igl

    bf = ctx.char.faces
    if remove_hidden:
        bf = bf[~ctx.hidden[bf].all(axis=1)]
        # Islands of skin left between two garments (a strip at the waist under the shirt's hem
        # and the trousers' waistband) are invisible: drop every component lying under cloth.
        comp = igl.vertex_components(np.ascontiguousarray(bf))
        fc = comp[bf[:, 0]]
        under = np.ones(comp.max() + 1, dtype=bool)
        np.logical_and.at(under, comp[np.unique(bf)], ctx.cover[np.unique(bf)] > 0)
        bf = bf[~under[fc]]
    return np.unique(bf), bf


def dress(body: Character, garments: list[GarmentSpec] | None = None, seed: int = 0,
          remove_hidden: bool = True, max_vertices: int = 25000) -> Character:  # fmt: skip
    """Dress a rest-pose (T-pose) body in procedural garments: one skinned, multi-part Character.

    Parameters
    ----------
    body : a T-pose Anny-like body in the canonical frame with 21-joint weights.
    garments : the outfit (default: ``sample_outfit(seed)``); at most one garment per kind.
    seed : random seed of the wrinkles and folds; same inputs and seed, same character.
    remove_hidden : drop body faces hidden under tight shells.
    max_vertices : vertex budget; inner garments are left unsubdivided until the total fits
        (it may still be exceeded when even unsubdivided garments do not fit).

    Returns
    -------
    Character with vertices ``(V', 3)``: the kept body vertices first (their weights unchanged),
    then each garment's vertices; ``meta["garments"]`` lists each garment's spec and vertex range.
    """
    if not isinstance(body, Character):
        raise ValueError(f"body must be a Character, got {type(body).__name__}")
    if garments is None:
        garments = sample_outfit(seed)
    garments = list(garments)
    if not garments:
        raise ValueError("garments is empty: give at least one GarmentSpec (or None to sample an outfit)")
    for g in garments:
        if not isinstance(g, GarmentSpec):
            raise ValueError(f"garments must be GarmentSpec objects, got {type(g).__name__}")
    kinds = [g.kind for g in garments]
    if len(set(kinds)) != len(kinds):
        raise ValueError(f"each garment kind at most once per outfit, got {kinds}")
    if sum(GARMENT_SLOTS[k] in ("bottom",) for k in kinds) > 1:
        raise ValueError(f"at most one bottom (trousers, baggy trousers or skirt), got {kinds}")
    if "skirt" in kinds and any(GARMENT_SLOTS[k] == "full" for k in kinds):
        raise ValueError("a skirt cannot be worn under a dress or long coat")
    h = body.height
    if not 0.5 < h < 3.0:
        raise ValueError(f"body height {h:.2f} m is outside (0.5, 3.0): expected a human in metres")

    order = sorted(garments, key=lambda g: _LAYER[g.kind])
    # Within the vertex budget: shells are subdivided once, except (inner layers first) where
    # the total would exceed ``max_vertices``.
    for n_coarse in range(len(order) + 1):
        ctx, pieces = _build_pieces(body, order, seed, coarse=n_coarse)
        keep, bf = _kept_body(ctx, remove_hidden)
        total = len(keep) + sum(len(p.vertices) for _, p in pieces)
        if total <= max_vertices:
            break
    remap = np.full(body.num_vertices, -1)
    remap[keep] = np.arange(len(keep))
    verts = [body.vertices[keep].astype(np.float64)]
    faces = [remap[bf]]
    weights = [body.weights[keep].astype(np.float64)]
    n = len(keep)
    meta_g = []
    for i, (g, p) in enumerate(pieces):
        verts.append(p.vertices)
        faces.append(p.faces + n)
        weights.append(_garment_weights(ctx, p))
        meta_g.append(dict(asdict(g), first_vertex=int(n), num_vertices=int(len(p.vertices)),
                           subdivided=bool(i >= n_coarse)))  # fmt: skip
        n += len(p.vertices)
    meta = {
        "source": "anny+garments",
        "phenotype": dict(body.meta.get("phenotype", {})),
        "body": body.name,
        "body_vertices": int(len(keep)),
        "garments": meta_g,
        "garment_kinds": [g.kind for g, _ in pieces],
        "seed": int(seed),
    }
    return Character(np.concatenate(verts), np.concatenate(faces), np.concatenate(weights).astype(np.float32),
                     body.joints, name=body.name, meta=meta)  # fmt: skip


def garment_mask(character: Character) -> np.ndarray:
    """(V,) bool: which vertices of a dressed character belong to garments (from its meta)."""
    m = np.zeros(character.num_vertices, dtype=bool)
    for g in character.meta.get("garments", []):
        m[g["first_vertex"] : g["first_vertex"] + g["num_vertices"]] = True
    return m


#: Seed-stream tag of the clothed-test bodies (keeps them apart from every integer-seeded stream).
_PHENOTYPE_TAG = 0xC107_4E5


def _draws(n: int, seed: int) -> tuple[dict[str, np.ndarray], list[int], list[str]]:
    """Phenotypes ``name -> (n,)``, outfit seeds and outfit families of the clothed set.

    Character ``i`` draws from its own stream ``SeedSequence([seed, tag, i])``, so the first
    characters of a larger set are those of a smaller one (the fast set is part of the full one)
    and no stream coincides with the training humans' integer-seeded ones. Phenotypes are uniform
    in :data:`data_gen.humans.PHENOTYPE_RANGES`; families cycle in a seeded order so that even four
    characters wear four different kinds of outfit.
    """
    from data_gen.humans import PHENOTYPE_RANGES

    fams = list(OUTFIT_FAMILIES)
    order = [fams[i] for i in np.random.default_rng([seed, _PHENOTYPE_TAG]).permutation(len(fams))]
    ph: dict[str, list[float]] = {k: [] for k in PHENOTYPE_RANGES}
    seeds = []
    for i in range(n):
        rng = np.random.default_rng([seed, _PHENOTYPE_TAG, i])
        for k, (lo, hi) in PHENOTYPE_RANGES.items():
            ph[k].append(float(rng.uniform(lo, hi)))
        seeds.append(int(rng.integers(2**31)))
    return {k: np.array(v) for k, v in ph.items()}, seeds, [order[i % len(order)] for i in range(n)]


def _dress_item(body: Character, seed: int, family: str) -> Character:
    """One item of :func:`sample_clothed`: a body dressed in an outfit of ``family``."""
    c = dress(body, sample_outfit(seed, family=family), seed=seed)
    c.meta["outfit_family"] = family
    return c


def sample_clothed(n: int, seed: int, workers: int = 1) -> list[Character]:
    """``n`` dressed test humans (see :func:`_draws` for the random streams).

    Parameters
    ----------
    n : number of characters.
    seed : random seed; same seed, same characters.
    workers : processes that dress the bodies; the phenotypes and outfit seeds are drawn and
        the bodies built in this process (a few milliseconds each), so the result does not
        depend on it.

    Returns
    -------
    list of Characters; ``meta`` records the phenotype, the garments (kind, thickness, ...),
    the outfit family and the seed.
    """
    from zptlib.core.body import anny_characters
    from zptlib.core.parallel import starmap

    if n <= 0:
        raise ValueError(f"n must be positive, got {n}")
    ph, seeds, families = _draws(n, seed)
    bodies = anny_characters(ph, names=[f"clothed-{seed}-{i:03d}" for i in range(n)])
    return starmap(_dress_item, list(zip(bodies, seeds, families)), workers=workers, desc="dress")


#: Characters of ``clothed-train`` per preset. Kept here rather than in
#: :class:`zptlib.core.presets.DataPreset`, whose fields are part of every set's manifest: a new field
#: there would invalidate every built set.
CLOTHED_TRAIN_CHARACTERS = {"fast": 4, "full": 48}


def build_clothed_test(out_dir, preset: str, seed: int, workers: int = 1, n: int | None = None) -> dict:
    """Write a clothed set (``python -m data_gen.build clothed-test`` or ``clothed-train``).

    ``n`` characters (default: the preset's ``n_clothed_test``); ``clothed-train`` (its own seed,
    :data:`CLOTHED_TRAIN_CHARACTERS`) is read only by the kinematic pose module's joint regressor
    (:mod:`zptlib.train.train_joints`). Files: the :mod:`data_gen.charset` layout (``characters/*.npz``,
    ``samples.npz``).
    """
    import igl

    from data_gen.charset import save_character_set
    from zptlib.core.presets import data_preset

    cfg = data_preset(preset)
    chars = sample_clothed(cfg.n_clothed_test if n is None else n, seed, workers=workers)
    save_character_set(Path(out_dir), chars, cfg.n_surface, cfg.n_occupancy, seed + 1, desc="clothed",
                       workers=workers)  # fmt: skip
    hist: dict[str, int] = {}
    for c in chars:
        for k in c.meta["garment_kinds"]:
            hist[k] = hist.get(k, 0) + 1
    return {
        "characters": len(chars),
        "garment_kinds": dict(sorted(hist.items())),
        "outfit_families": [c.meta["outfit_family"] for c in chars],
        "vertices": [int(c.num_vertices) for c in chars],
        "garment_vertices": [int(garment_mask(c).sum()) for c in chars],
        "components": [int(len(np.unique(igl.vertex_components(c.faces)))) for c in chars],
        "surface_samples": cfg.n_surface,
        "occupancy_points": cfg.n_occupancy,
    }


__all__ = [
    "CLOTHED_TRAIN_CHARACTERS", "GARMENT_KINDS", "GARMENT_RANGES", "GARMENT_SLOTS", "OUTFIT_FAMILIES", "GarmentSpec",
    "build_clothed_test", "dress", "garment_mask", "sample_clothed", "sample_garment", "sample_outfit",
]  # fmt: skip
