"""Telling a biped from a quadruped on a raw mesh, in any orientation, scale and placement.

:func:`detect_body_plan` looks at a mesh as people export it (Y-up or Z-up, facing any horizontal
direction, in metres or centimetres, anywhere in space) and says whether it stands on two legs, on
four, or neither, with the up direction it stands along and, for a quadruped, the head direction
in the convention of docs/quadrupeds.md (y up, +z towards the head, x = the animal's left), so a
later ``to_canonical`` for quadrupeds can use them. All lengths below are shares of the *size*,
the largest extent along the principal axes of the area-weighted surface samples (rotation and
scale invariant). Thresholds and their measurement: docs/quadrupeds.md, "Telling a biped from a
quadruped".

1. **Sides to stand on.** A raw mesh's up axis is ambiguous. The candidates are every side the
   body can rest on -- the convex-hull facets through which the ray from the surface centroid
   along the facet's own outward normal leaves the hull (the centroid lies over the facet, so the
   body set down on it stays put) -- and the six file axes as they are (a raw file's up is usually
   one of them, and rounded soles can tilt the resting facet by several degrees).
2. **Ground contacts** of a candidate: the surface within :data:`CONTACT_BAND` of its floor,
   projected on the floor and labelled on a grid of :data:`GRID_CELL` (touching cells are one
   contact); contacts under :data:`MIN_CONTACT_SHARE` of the band are dropped.
3. **Legs**: slabs of the surface are followed upwards over each contact; the contacts stand on
   legs when their columns stay apart for at least :data:`MIN_LEG_HEIGHT` (a back or a flank on
   the floor merges at once), rise no more steeply than :data:`MAX_SLANT` off the vertical (a cat
   tipped onto its front paws and chin has slanted legs) and the centroid projects inside the
   contacts' convex hull (else the body would topple).
4. **The rule for up**: of the candidates with two or more legs, the body stands on the one with
   a support polygon of separate ground contacts at its lower end and the largest
   :func:`_standing_score`: the tallest, then the steadier and the more upright.
5. **Biped or quadruped**: two legs -> biped. Four to six contacts that split into a front and a
   back group along the long horizontal axis (the principal axis of the surface projected on the
   floor) -> quadruped, provided one end is a head end: of the upper 30 % of the surface
   (:data:`HEAD_UPPER`), the part within :data:`HEAD_WINDOW` beyond the outermost contacts of the
   head end is at least :data:`MIN_HEAD_SHARE` of that beyond both ends (the neck and the head
   rise over the front legs; the tail is thin or hangs down). Anything else -> ``"unknown"``
   (a box, a ball, a ring, a table, a tripod, a robe to the floor), with the reason.

Deterministic for a given ``seed`` (the surface samples); the inputs are never modified. It is not
wired into :mod:`zptlib.pipeline.transfer` or the command line yet.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull

from zptlib.io import meshio

__all__ = ["BodyPlan", "detect_body_plan", "KINDS"]

#: The answers :func:`detect_body_plan` gives.
KINDS = ("biped", "quadruped", "unknown")
#: Surface samples behind the cues.
N_SAMPLES = 20_000
#: Thickness of the ground-contact band, as a share of the size (the largest principal extent).
CONTACT_BAND = 0.02
#: Grid cell of the contact labelling, share of the size.
GRID_CELL = 0.02
#: Grid cell of the slabs over the contacts (finer: two legs a hand apart must not merge).
SLAB_CELL = 0.01
#: Contacts holding less than this share of the band's samples are dropped.
MIN_CONTACT_SHARE = 0.03
#: Height (share of the size) up to which the contacts must stay apart to count as legs.
MIN_LEG_HEIGHT = 0.08
#: Legs rise at most this steeply off the vertical (horizontal drift over rise of their columns),
#: measured from this height (share of the size) up, above the feet.
MAX_SLANT = 0.7
SLANT_FROM = 0.04
#: Radius (share of the size) around a column's last centre that follows it up a slab.
TRACK_RADIUS = 0.06
#: Weights of the support margin and of the legs' slant against the height in choosing the side it
#: stands on (see :func:`_standing_score`).
SCORE_INSIDE = 1.0
SCORE_SLANT = 0.2
#: Contacts whose centres lie this far apart (share of the size) along the long horizontal axis
#: are in different groups (front and back legs).
GROUP_GAP = 0.15
#: Ground contacts of a quadruped: four feet, and a tail tip or an udder touching the floor (three
#: is a tripod, or a lifted leg: not decided).
MIN_QUADRUPED_CONTACTS = 4
MAX_QUADRUPED_CONTACTS = 6
#: The head end: of the surface above the :data:`HEAD_UPPER` quantile of height and within
#: :data:`HEAD_WINDOW` of the size beyond the outermost contacts of either end, the head end holds
#: at least :data:`MIN_HEAD_SHARE` (training animals 0.68 and up; no head end: 0.5).
HEAD_UPPER = 0.7
HEAD_WINDOW = 0.25
MIN_HEAD_SHARE = 0.6
#: Thinnest principal extent under this share of the largest: a flat mesh.
FLAT_SHARE = 0.01
#: A detected direction within this angle of a file axis is named by it.
AXIS_TOLERANCE_DEG = 5.0
#: Sides (the largest) tried as the floor, besides the six file axes.
MAX_SIDES = 24
#: Meshes with more used vertices take the convex hull of their surface samples instead.
MAX_HULL_POINTS = 50_000


@dataclass
class Candidate:
    """One side the body could stand on, and its cues (see :func:`detect_body_plan`).

    Attributes
    ----------
    up : (3,) float64 unit vector in the input's frame.
    height : extent along ``up`` as a share of the size.
    contacts : ground contacts (connected patches in the contact band).
    legs : the contacts if they stand on legs (module docstring, step 3), else 0.
    leg_height : height (share of the size) at which the contacts' columns first merge or end.
    slant : largest horizontal drift over rise of a contact's column (0: vertical; inf: too short
        to tell).
    inside : signed distance (share of the size) of the centroid's projection inside the support
        polygon (negative: outside, it would topple).
    """

    up: np.ndarray = field(repr=False)
    height: float
    contacts: int
    legs: int
    leg_height: float
    slant: float
    inside: float


@dataclass
class BodyPlan:
    """Result of :func:`detect_body_plan`.

    Attributes
    ----------
    kind : ``"biped"``, ``"quadruped"`` or ``"unknown"``.
    confidence : in [0, 1], the smallest of the margins by which the deciding cues cleared their
        thresholds, each scaled to [0, 1]: the legs' slant (against :data:`MAX_SLANT`), their
        height (against :data:`MIN_LEG_HEIGHT`), the standing side's score over the next side's
        (a 10 % lead counts as 1) and, for a quadruped, the head share (against
        :data:`MIN_HEAD_SHARE`). 0 for ``"unknown"``.
    up : (3,) float64 unit vector, the detected up direction in the input's frame (None if no
        candidate stood on legs).
    forward : (3,) float64 unit vector towards the head for a quadruped (docs/quadrupeds.md +z),
        None otherwise.
    left : (3,) float64, ``up x forward`` (the animal's left, +x), None without ``forward``.
    up_axis, forward_axis : the signed file axis (``"+y"``, ``"-z"`` ...) within
        :data:`AXIS_TOLERANCE_DEG` of ``up`` / ``forward``, or None (a rotated mesh), in the form
        :func:`zptlib.io.meshio.to_canonical` takes.
    contacts : ground contacts under the chosen up.
    legs : the contacts standing free as legs.
    height_share : extent along up over the largest extent (both measured along the body's axes).
    front_back_groups : contact groups along the long horizontal axis (2 for a quadruped).
    head_share : share of the upper surface beyond the legs that lies at the +long-axis end
        (module docstring, step 5; 0.5: no head end at either end).
    extents : (3,) float64 extents along (left, up, forward) in file units (forward: the long
        horizontal axis when there is no ``forward``), for a later scaling.
    candidates : every side considered (module docstring, step 1), with its cues.
    reasons : why the answer is what it is, one line per cue.
    """

    kind: str
    confidence: float
    up: np.ndarray | None = field(repr=False)
    forward: np.ndarray | None = field(repr=False)
    left: np.ndarray | None = field(repr=False)
    up_axis: str | None
    forward_axis: str | None
    contacts: int
    legs: int
    height_share: float
    front_back_groups: int
    head_share: float
    extents: np.ndarray = field(repr=False)
    candidates: list[Candidate] = field(default_factory=list, repr=False)
    reasons: list[str] = field(default_factory=list)


def _validate(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    v = np.array(vertices, dtype=np.float64, copy=True)
    f = np.asarray(faces)
    if f.size and not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"mesh: faces must be integer indices, got {f.dtype}")
    meshio.check_geometry(v, f, "mesh")
    f = np.array(f, dtype=np.int64, copy=True)
    return v, f


def _principal(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centroid (3,), axes (3, 3) rows by decreasing extent, extents (3,)) of samples ``(N, 3)``."""
    c = p.mean(0)
    _, vec = np.linalg.eigh(np.cov((p - c).T))
    axes = vec.T[::-1]
    ext = np.ptp((p - c) @ axes.T, axis=0)
    order = np.argsort(-ext, kind="stable")
    return c, axes[order], ext[order]


def _resting_sides(c: np.ndarray, eq: np.ndarray, areas: np.ndarray, chunk: int = 512) -> list[np.ndarray]:
    """Up directions ``(3,)`` of the sides the body can rest on, largest first.

    A side is a hull facet (``eq``: ``(H, 4)`` planes ``n . x + d = 0`` with outward unit normals,
    ``areas``: ``(H,)``) through which the ray from the centroid ``c`` along the facet's own outward
    normal leaves the hull: the centroid lies over the facet, so the body put down on it stays put.
    Facets within 2 degrees of each other (a flat sole split into triangles) are one side, of
    their summed area; only the :data:`MAX_SIDES` largest sides are kept (a ball rests on every
    facet)."""
    n, d = eq[:, :3], eq[:, 3]
    dist = -(n @ c + d)  # > 0: the centroid is inside
    stable = np.zeros(len(eq), dtype=bool)
    for lo in range(0, len(eq), chunk):
        nd = n[lo : lo + chunk] @ n.T  # (chunk, H): cos between each ray and every facet normal
        t = np.where(nd > 1e-12, dist[None] / np.where(nd > 1e-12, nd, 1.0), np.inf)
        # No other plane stops the ray sooner than the facet's own (a coplanar one may tie).
        stable[lo : lo + chunk] = t.min(axis=1) >= dist[lo : lo + chunk] * (1 - 1e-7)
    idx = np.flatnonzero(stable)
    idx = idx[np.argsort(-areas[idx], kind="stable")]
    ups: list[np.ndarray] = []
    side_area: list[float] = []
    for k in idx:
        u = -n[k]
        if ups:
            cos = np.array(ups) @ u
            m = int(np.argmax(cos))
            if cos[m] >= np.cos(np.radians(2.0)):
                side_area[m] += float(areas[k])
                continue
        ups.append(u)
        side_area.append(float(areas[k]))
    order = np.argsort(-np.array(side_area), kind="stable")[:MAX_SIDES]
    return [ups[k] for k in order]


def _plane_basis(up: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal rows spanning the plane normal to ``up``."""
    a = np.eye(3)[int(np.argmin(np.abs(up)))]
    e1 = np.cross(up, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(up, e1)])


def _label(xy: np.ndarray, lo: np.ndarray, cell: float, shape: tuple[int, int]) -> tuple[np.ndarray, int]:
    """Connected-patch label ``(N,)`` (0-based) of points ``(N, 2)`` on a grid, and the count."""
    ij = np.clip(((xy - lo) / cell).astype(np.int64), 0, np.array(shape) - 1)
    grid = np.zeros(shape, dtype=bool)
    grid[ij[:, 0], ij[:, 1]] = True
    lab, n = ndimage.label(grid, structure=np.ones((3, 3), dtype=bool))
    return lab[ij[:, 0], ij[:, 1]] - 1, n


def _contacts(p: np.ndarray, up: np.ndarray, size: float) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Ground contacts of samples ``p (N, 3)`` standing on ``up``: (list of ``(M_i, 2)`` projected
    contact points, ``(N,)`` heights above the floor, ``(2, 3)`` plane basis)."""
    h = p @ up
    h = h - h.min()
    basis = _plane_basis(up)
    xy = p @ basis.T
    band = h <= CONTACT_BAND * size
    cell = GRID_CELL * size
    lo = xy.min(0) - cell
    shape = tuple(int(s) for s in np.ceil((np.ptp(xy, axis=0) + 2 * cell) / cell) + 1)
    lab, n = _label(xy[band], lo, cell, shape)
    counts = np.bincount(lab, minlength=n)
    keep = [k for k in range(n) if counts[k] >= MIN_CONTACT_SHARE * band.sum()]
    return [xy[band][lab == k] for k in keep], h, basis


def _half_width(xy: np.ndarray) -> float:
    """Half-width of a patch of points ``(M, 2)``: 2 sqrt of its smaller variance (a disc's radius)."""
    if len(xy) < 3:
        return 0.0
    return 2.0 * float(np.sqrt(max(np.linalg.eigvalsh(np.cov(xy.T))[0], 0.0)))


def _legs(p_xy: np.ndarray, h: np.ndarray, feet: list[np.ndarray], size: float) -> tuple[float, float]:
    """(height, slant): how high (share of the size) the columns over the contacts stand free of
    each other, and their largest slant (horizontal drift over rise above :data:`SLANT_FROM`).

    Slabs of :data:`CONTACT_BAND` are labelled upwards; a contact's column is the slab patch next to
    the contact's centre. The columns stand free while each contact has its own patch."""
    if len(feet) < 2:
        return 0.0, np.inf
    cell = SLAB_CELL * size
    lo = p_xy.min(0) - cell
    shape = tuple(int(s) for s in np.ceil((np.ptp(p_xy, axis=0) + 2 * cell) / cell) + 1)
    centres = np.array([f.mean(0) for f in feet])
    slab = CONTACT_BAND * size
    # A thick leg's skin lies farther from its axis than a thin one's: follow each column within
    # its contact's half-width (2 sqrt of the smaller variance, a disc's radius), or TRACK_RADIUS,
    # whichever is larger; the half-width, not the length, or a long foot would reach the other.
    reach = np.array([max(TRACK_RADIUS * size, 1.25 * _half_width(f)) for f in feet])
    top = float(h.max())
    track: list[tuple[float, np.ndarray]] = []
    z = slab
    while z < top:
        sel = (h > z) & (h <= z + slab)
        if sel.sum() < 3:
            break
        q = p_xy[sel]
        d = np.linalg.norm(q[None] - centres[:, None], axis=2)
        near = d <= reach[:, None]
        if not near.any(axis=1).all():
            break  # a column ended: nothing above that contact (a nose, a tail tip)
        # Each column is followed locally (the mean of the slab's surface near its last centre), so
        # a tail or an udder joining the leg's patch higher up does not drag it sideways.
        centres = np.array([q[near[k]].mean(0) for k in range(len(feet))])
        lab, _ = _label(q, lo, cell, shape)
        col = lab[np.argmin(d, axis=1)]
        if len(np.unique(col)) < len(feet):
            break
        track.append((z + slab / 2, centres))
        z += slab
    height = (track[-1][0] + slab / 2) / size if track else z / size
    rise = [(zz, cc) for zz, cc in track if zz >= SLANT_FROM * size]
    if len(rise) < 2:
        return height, np.inf
    (z0, c0), (z1, c1) = rise[0], rise[-1]
    slant = float(np.linalg.norm(c1 - c0, axis=1).max() / (z1 - z0))
    return height, slant


def _inside(point: np.ndarray, feet: list[np.ndarray]) -> float:
    """Signed distance of ``point (2,)`` inside the convex hull of the contact points (negative:
    outside); for collinear contacts the polygon is the segment, a zero-width polygon."""
    pts = np.concatenate(feet)
    try:
        hull = ConvexHull(pts)
    except Exception:  # collinear or too few points: treat as a segment
        seg = pts[[np.argmin(pts[:, 0]), np.argmax(pts[:, 0])]]
        a, b = seg
        t = np.clip(np.dot(point - a, b - a) / max(float(np.dot(b - a, b - a)), 1e-300), 0, 1)
        return -float(np.linalg.norm(point - (a + t * (b - a))))
    eq = hull.equations
    return float(-(eq[:, :2] @ point + eq[:, 2]).max())


def _axis_name(d: np.ndarray) -> str | None:
    k = int(np.argmax(np.abs(d)))
    if abs(d[k]) < np.cos(np.radians(AXIS_TOLERANCE_DEG)):
        return None
    return ("+" if d[k] > 0 else "-") + "xyz"[k]


def _groups_1d(x: np.ndarray, gap: float) -> np.ndarray:
    """Group label ``(N,)`` of values split wherever sorted neighbours are more than ``gap`` apart."""
    order = np.argsort(x)
    cut = np.diff(x[order]) > gap
    lab = np.empty(len(x), dtype=np.int64)
    lab[order] = np.concatenate([[0], np.cumsum(cut)])
    return lab


def detect_body_plan(vertices, faces, *, seed: int = 0) -> BodyPlan:
    """Biped, quadruped or neither, and its up (and head) direction, for a mesh in any frame.

    Parameters
    ----------
    vertices : (V, 3) float, any orientation, scale and placement (a raw file).
    faces : (F, 3) int triangles.
    seed : seed of the area-weighted surface samples behind the cues.

    Returns
    -------
    :class:`BodyPlan`: ``kind``, ``confidence``, the cues and ``reasons``; ``up`` for a mesh that
    stands on legs, ``forward`` (towards the head) and ``left`` for a quadruped.

    Raises
    ------
    ValueError
        For an unusable mesh (no faces, NaN or infinite coordinates, a flat sheet, fewer than 4
        vertices, zero-area faces), naming the problem.
    """
    v, f = _validate(vertices, faces)
    p = meshio.surface_samples(v, f, N_SAMPLES, seed)
    c, axes, ext = _principal(p)
    if ext[2] < FLAT_SHARE * ext[0]:
        raise ValueError(
            f"mesh: a flat mesh (its thinnest principal extent {ext[2]:.3g} is under {FLAT_SHARE:.0%} "
            f"of its largest {ext[0]:.3g}); a character needs volume"
        )
    size = float(ext[0])
    # About the centroid: qhull loses precision on a mesh placed far from the origin.
    p = p - c
    v = v - c
    c = np.zeros(3)
    used = np.unique(f)
    # The samples' hull for a very large mesh: the resting-side test is quadratic in the facets.
    hull = ConvexHull(v[used] if len(used) <= MAX_HULL_POINTS else p)
    tri = hull.points[hull.simplices]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)

    # Candidates: every side it can rest on, and the six file axes as they are (a raw file's up
    # is usually one of them, and rounded soles can tilt the hull's resting facet by 10 degrees).
    ups = _resting_sides(c, hull.equations, areas)
    for e in np.concatenate([np.eye(3), -np.eye(3)]):
        if all(float(e @ w) < np.cos(np.radians(2.0)) for w in ups):
            ups.append(e)
    cands: list[Candidate] = []
    feet_of = []
    for u in ups:
        feet, h, basis = _contacts(p, u, size)
        lh, slant = _legs(p @ basis.T, h, feet, size)
        inside = _inside(c @ basis.T, feet) / size if len(feet) >= 2 else -1.0
        legs = len(feet) if lh >= MIN_LEG_HEIGHT and slant <= MAX_SLANT and inside > 0 else 0
        cands.append(Candidate(u, float(np.ptp(h)) / size, len(feet), legs, lh, slant, inside))
        feet_of.append((feet, basis))
    return _decide(p, size, cands, feet_of, v)


def _standing_score(cd: Candidate) -> float:
    """Which side a body stands on: the tallest (a biped lying down, an animal on its flank are
    low), then the steadier (centroid deeper inside the support polygon) and the more upright
    (a T-pose resting on a hand and a foot, a cat tipped onto its front paws and chin)."""
    return cd.height + SCORE_INSIDE * cd.inside - SCORE_SLANT * cd.slant


def _decide(p: np.ndarray, size: float, cands: list[Candidate], feet_of: list, v: np.ndarray) -> BodyPlan:
    """The body plan from the candidates (module docstring, steps 4 and 5); ``p (N, 3)`` samples
    and ``v (V, 3)`` vertices about the centroid."""
    reasons: list[str] = []
    standing = sorted(
        (j for j, cd in enumerate(cands) if cd.legs >= 2), key=lambda j: -_standing_score(cands[j])
    )
    if not standing:
        best = max(cands, key=lambda cd: (cd.contacts >= 2, cd.leg_height))
        reasons.append(
            "stands on no legs: on no side does it rest on two or more separate ground contacts with "
            f"free, upright columns of at least {MIN_LEG_HEIGHT:.0%} of its size above them (best side: "
            f"{best.contacts} contact(s), columns {best.leg_height:.2f} of its size, slant {best.slant:.2f})"
        )
        _, axes, _ = _principal(p)
        return BodyPlan("unknown", 0.0, None, None, None, None, None, best.contacts, 0, best.height, 0, 0.5,
                        np.ptp(v @ axes.T, axis=0), cands, reasons)  # fmt: skip
    cd = cands[standing[0]]
    feet, basis = feet_of[standing[0]]
    up = cd.up.copy()
    lead = 1.0
    if len(standing) > 1:
        nxt = _standing_score(cands[standing[1]])
        lead = (_standing_score(cd) - nxt) / max(abs(_standing_score(cd)), 1e-12)
    reasons.append(
        f"stands along {_axis_name(up) or np.round(up, 3).tolist()} on {cd.contacts} ground contacts "
        f"(free columns {cd.leg_height:.2f} of its size, slant {cd.slant:.2f}, height {cd.height:.2f}): "
        f"the best of {len(standing)} side(s) it could stand on"
        + (f", {lead:.0%} ahead of the next" if len(standing) > 1 else "")
    )
    conf = min(
        (MAX_SLANT - cd.slant) / MAX_SLANT, (cd.leg_height - MIN_LEG_HEIGHT) / MIN_LEG_HEIGHT, lead / 0.1, 1.0
    )
    # The long horizontal axis: the principal axis of the surface projected on the floor.
    xy = p @ basis.T
    long2 = np.linalg.eigh(np.cov(xy.T))[1][:, 1]
    long3 = long2 @ basis
    s = xy @ long2
    centres = np.array([f.mean(0) for f in feet]) @ long2
    n_groups = int(_groups_1d(centres, GROUP_GAP * size).max()) + 1
    front, back = float(centres.max()), float(centres.min())
    # The head end: the neck and head rise over the front legs, the tail is thin or hangs down.
    # The upper surface by rank, not above a height: a flat top (a table) ties at one height.
    upper = np.zeros(len(p), dtype=bool)
    upper[np.argsort(p @ up, kind="stable")[int(HEAD_UPPER * len(p)) :]] = True
    reach = HEAD_WINDOW * size
    n_front = int((upper & (s > front) & (s < front + reach)).sum())
    n_back = int((upper & (s < back) & (s > back - reach)).sum())
    head_share = n_front / max(n_front + n_back, 1)
    frame = np.stack([np.cross(up, long3), up, long3])

    def plan(kind, confidence, forward=None, left=None):
        rows = frame if forward is None else np.stack([left, up, forward])
        return BodyPlan(kind, float(np.clip(confidence, 0.0, 1.0)), up, forward, left, _axis_name(up),
                        None if forward is None else _axis_name(forward), cd.contacts, cd.legs, cd.height,
                        n_groups, head_share, np.ptp(v @ rows.T, axis=0), cands, reasons)  # fmt: skip

    if cd.contacts == 2:
        reasons.append("two ground contacts: a biped")
        return plan("biped", conf)
    if not (MIN_QUADRUPED_CONTACTS <= cd.contacts <= MAX_QUADRUPED_CONTACTS and n_groups >= 2):
        reasons.append(
            f"{cd.contacts} ground contacts in {n_groups} group(s) along its length: neither two feet nor "
            f"{MIN_QUADRUPED_CONTACTS} to {MAX_QUADRUPED_CONTACTS} in a front and a back group"
        )
        return plan("unknown", 0.0)
    margin = (abs(head_share - 0.5) - (MIN_HEAD_SHARE - 0.5)) / (MIN_HEAD_SHARE - 0.5)
    if margin < 0:
        reasons.append(
            f"{cd.contacts} ground contacts in {n_groups} groups along its length, but no head end: the "
            f"upper surface beyond the legs is split {head_share:.0%} / {1 - head_share:.0%} between the "
            f"ends (a head end holds {MIN_HEAD_SHARE:.0%}): a table, a bench?"
        )
        return plan("unknown", 0.0)
    forward = (1.0 if head_share >= 0.5 else -1.0) * long3
    reasons.append(
        f"{cd.contacts} ground contacts in {n_groups} groups along its length: a quadruped; its head end "
        f"holds {max(head_share, 1 - head_share):.0%} of the upper surface beyond the legs"
    )
    return plan("quadruped", min(conf, margin), forward, np.cross(up, forward))
