"""Telling a biped from a quadruped and a two-legged creature on a raw mesh, in any orientation, scale and placement.

:func:`detect_body_plan` looks at a mesh as people export it (Y-up or Z-up, facing any horizontal
direction, in metres or centimetres, anywhere in space) and says whether it stands on two legs as a
humanoid, on four, on two as a creature with a tail and a horizontal or inclined body (a raptor, a
bird, a kangaroo, a two-legged dragon: :data:`zptlib.core.skeleton.CREATURE`), or none of these, with
the up direction it stands along and, for a quadruped or a creature, the head direction in the
convention of docs/quadrupeds.md (y up, +z towards the head, x = the animal's left), so a later
``to_canonical`` for quadrupeds (or creatures) can use them. All lengths below are shares of the *size*,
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
6. **Creatures** (docs/creatures_body_plan.md). A creature need not balance on its feet: set down,
   it often rests on them and its tail tip or chin, and its bent legs slant. So the sides tried are
   the candidates of step 1 and the hull planes through any two ground contacts of them (on the
   coarse and the finest grid of :data:`CREATURE_CELLS`: two feet a hand apart merge on the coarse
   one), tipped about the line through the two (:func:`_feet_planes`). On each, a *two-legged
   stance* is exactly two ground contacts whose columns stand free for :data:`CREATURE_MIN_LEG` of
   the height, slanting at most :data:`CREATURE_MAX_SLANT`, the centroid at most
   :data:`CREATURE_MAX_OUTSIDE` off the feet. With fore-aft the floor direction across the line
   through the feet, it looks like a creature when the top of the surface (above the 80th and the
   90th height percentiles, the smaller offset) lies at least :data:`CREATURE_MIN_TOP` heights
   ahead of the feet, on one side in both bands (a neck rises, a tail is low and thin; a humanoid's
   head is over its feet), and the body is at least :data:`CREATURE_MIN_SPREAD` times as long fore
   and aft as across (head and neck ahead, tail behind; a humanoid is wider across, its arms) or,
   when steps 4 and 5 found nothing, :data:`CREATURE_MIN_LENGTH` heights long fore and aft (a bird
   with its wings spread) on legs of :data:`CREATURE_UNKNOWN_MIN_LEG` of its height. Of such
   stances it stands on the flattest (:func:`_sole`), and the head is at the top's end. The answer
   of steps 4 and 5 gives way to it unless it stood on another side (over 10 degrees off) as an
   upright humanoid (its top within :data:`CREATURE_HUMANOID_TOP` heights of its feet, the
   ``BIPED_MAX_HEAD_FORWARD`` of :mod:`zptlib.pipeline.check`) or flatter on its soles than the
   creature's stance (a quadruped rearing on its hind legs is not a creature).

Deterministic for a given ``seed`` (the surface samples); the inputs are never modified. It is not
wired into :mod:`zptlib.pipeline.transfer` or the command line yet.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull

from zptlib.io import meshio

__all__ = ["BodyPlan", "detect_body_plan", "KINDS"]

#: The answers :func:`detect_body_plan` gives.
KINDS = ("biped", "quadruped", "creature", "unknown")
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
#: Creatures (module docstring, step 6; measurements: docs/creatures_body_plan.md). Band (share of
#: the size) over the floor that flat soles fill (:func:`_sole`); the flattest stance is chosen.
SOLE_BAND = 0.003
#: Hull planes kept per pair of ground contacts (the lowest over the pair first).
FEET_PLANES = 8
#: Contact grids tried in turn for exactly two feet (feet a hand apart merge on the coarse one:
#: synthetic raptors' feet 0.08 of the size apart are one contact on 0.02).
CREATURE_CELLS = (0.02, 0.015, 0.01, 0.0075)
#: Bent legs (knee forward, ankle back) slant more than a human's (synthetic creatures up to 0.9;
#: :data:`MAX_SLANT` 0.7); legs too short to measure a slant on (a bird's) pass.
CREATURE_MAX_SLANT = 1.5
#: The centroid may lie this far (share of the size) outside the two feet's hull (synthetic
#: creatures, which do not balance exactly, down to -0.13).
CREATURE_MAX_OUTSIDE = 0.15
#: Free columns over the two feet, share of the height (synthetic creatures 0.18 and up; the eagle
#: of real-val, legs 0.04 of its wingspan, 0.31).
CREATURE_MIN_LEG = 0.15
#: The top (smaller offset of the 80th and 90th percentile bands) ahead of the feet, in heights:
#: synthetic creatures at least 0.16 at their true stance; humanoids (synthetic and real, true
#: stance) at most 0.08.
CREATURE_MIN_TOP = 0.12
#: Fore-aft over sideways extent: synthetic creatures at least 2.08 (ground birds, short tails);
#: humanoids at most 0.69 (a chibi), a cat rearing on its hind legs 2.59 (refused as flatter on
#: four feet), a lying girl 2.39 (refused: short legs).
CREATURE_MIN_SPREAD = 1.8
#: Fore-aft extent in heights when nothing else was found (the eagle, wings spread: 2.46 at its
#: stance; a robot on another side 1.65, a ground bird tipped over 2.03).
CREATURE_MIN_LENGTH = 2.25
#: An upright humanoid's top is within this of its feet (``BIPED_MAX_HEAD_FORWARD`` of
#: :mod:`zptlib.pipeline.check`; humanoids at most 0.08 here).
CREATURE_HUMANOID_TOP = 0.1
#: Legs, share of the height, of a creature found where nothing else was (a girl lying on her back
#: 0.17; synthetic creatures 0.18 and up, the eagle 0.31).
CREATURE_UNKNOWN_MIN_LEG = 0.2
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
    kind : ``"biped"``, ``"quadruped"``, ``"creature"`` or ``"unknown"``.
    confidence : in [0, 1], the smallest of the margins by which the deciding cues cleared their
        thresholds, each scaled to [0, 1]: the legs' slant (against :data:`MAX_SLANT`), their
        height (against :data:`MIN_LEG_HEIGHT`), the standing side's score over the next side's
        (a 10 % lead counts as 1) and, for a quadruped, the head share (against
        :data:`MIN_HEAD_SHARE`); for a creature, the margins of its top (against
        :data:`CREATURE_MIN_TOP`) and its spread or length. 0 for ``"unknown"``.
    up : (3,) float64 unit vector, the detected up direction in the input's frame (None if no
        candidate stood on legs).
    forward : (3,) float64 unit vector towards the head for a quadruped or a creature
        (docs/quadrupeds.md +z), None otherwise.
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
    creature_cues : the two-legged stances that passed the shape screen (module docstring, step 6),
        each a dict of :func:`_creature_cues`.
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
    creature_cues: list = field(default_factory=list, repr=False)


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


def _contacts(
    p: np.ndarray, up: np.ndarray, size: float, grid: float = GRID_CELL
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Ground contacts of samples ``p (N, 3)`` standing on ``up`` on a grid of ``grid`` (share of the
    size): (list of ``(M_i, 2)`` projected contact points, ``(N,)`` heights above the floor,
    ``(2, 3)`` plane basis)."""
    h = p @ up
    h = h - h.min()
    basis = _plane_basis(up)
    xy = p @ basis.T
    return _contacts_on(xy, h, size, grid), h, basis


def _contacts_on(xy: np.ndarray, h: np.ndarray, size: float, grid: float) -> list[np.ndarray]:
    """:func:`_contacts`' ground contacts from the samples already projected (``xy (N, 2)`` on the
    floor, ``h (N,)`` above it): one projection serves every grid a side is tried on."""
    band = h <= CONTACT_BAND * size
    cell = grid * size
    pts = xy[band]
    lo = xy.min(0) - cell
    shape = tuple(int(s) for s in np.ceil((xy.max(0) - xy.min(0) + 2 * cell) / cell) + 1)
    lab, n = _label(pts, lo, cell, shape)
    counts = np.bincount(lab, minlength=n)
    keep = [k for k in range(n) if counts[k] >= MIN_CONTACT_SHARE * band.sum()]
    return [pts[lab == k] for k in keep]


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
    """Biped, quadruped, two-legged creature or none, and its up (and head) direction, for a mesh in any frame.

    Parameters
    ----------
    vertices : (V, 3) float, any orientation, scale and placement (a raw file).
    faces : (F, 3) int triangles.
    seed : seed of the area-weighted surface samples behind the cues.

    Returns
    -------
    :class:`BodyPlan`: ``kind``, ``confidence``, the cues and ``reasons``; ``up`` for a mesh that
    stands on legs, ``forward`` (towards the head) and ``left`` for a quadruped or a creature.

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
    plan = _decide(p, size, cands, feet_of, v)
    if plan.kind == "biped":
        # An upright biped (its top over its feet) stays one whatever another side shows
        # (:func:`_creature_plan`), and on its own side it cannot look like a creature: the other
        # sides, the costly part, are not tried (1.5 s against 0.1 s on a 20k-sample humanoid).
        own = _creature_cues(p, size, plan.up, screen=False)
        if own is None or _top(own) < CREATURE_HUMANOID_TOP or np.sign(own["top80"]) != np.sign(own["top90"]):
            plan.creature_cues = [] if own is None else [own]
            return plan
    sides: list[np.ndarray] = []
    for u in [cd.up for cd in cands] + _feet_planes(p, size, cands, feet_of, hull.equations):
        if all(float(u @ w) < np.cos(np.radians(1.0)) for w in sides):
            sides.append(u)
    stances = [cue for cue in (_creature_cues(p, size, u) for u in sides) if cue is not None]
    return _creature_plan(plan, stances, p, size, v)


def _feet_planes(
    p: np.ndarray, size: float, cands: list[Candidate], feet_of: list, eq: np.ndarray
) -> list[np.ndarray]:
    """Up directions ``(3,)`` of the hull planes through two ground contacts of a side it rests on
    (module docstring, step 6): a creature that does not balance on its two feet rests on them and
    its tail tip or chin; tipped back about the line through its feet, it stands on them alone."""
    hull_up = -eq[:, :3]
    low = (p @ hull_up.T).min(0)  # (G,) each plane's floor height
    out: list[np.ndarray] = []
    for cd, (feet, basis) in zip(cands, feet_of):
        # Two feet a hand apart are one contact on the coarse grid: their pair is on the finest.
        fine = _contacts(p, cd.up, size, CREATURE_CELLS[-1])[0]
        feet = (feet if len(feet) <= MAX_QUADRUPED_CONTACTS else []) + (
            fine if len(fine) <= 2 * MAX_QUADRUPED_CONTACTS else []
        )
        if len(feet) < 2:
            continue
        floor = float((p @ cd.up).min())
        centres = np.array([f.mean(0) @ basis + floor * cd.up for f in feet])  # (C, 3) on the floor
        for a, b in itertools.combinations(range(len(feet)), 2):
            axis = centres[b] - centres[a]
            axis /= max(float(np.linalg.norm(axis)), 1e-300)
            rise = np.maximum(centres[a] @ hull_up.T, centres[b] @ hull_up.T) - low
            ok = (np.abs(hull_up @ axis) < np.sin(np.radians(5.0))) & (rise < CONTACT_BAND * size)
            ok &= hull_up @ cd.up > np.cos(np.radians(60.0))
            added = 0
            for k in np.flatnonzero(ok)[np.argsort(rise[ok], kind="stable")]:
                if added == FEET_PLANES:
                    break
                if all(float(hull_up[k] @ w) < np.cos(np.radians(2.0)) for w in out):
                    out.append(hull_up[k])
                    added += 1
    return out


def _creature_cues(p: np.ndarray, size: float, up: np.ndarray, screen: bool = True) -> dict | None:
    """The cues of a two-legged creature standing on ``up`` (module docstring, step 6), or None when
    it does not stand there on exactly two free legs (with ``screen``, also when its shape cannot be a
    creature's: the legs, the costly part, are followed only then).

    ``fore_aft`` is the floor direction normal to the line through the feet; ``top80`` / ``top90``
    the medians along it of the surface above the 80th / 90th height percentile, from the feet's
    midpoint, in heights; ``spread`` the fore-aft over the sideways extent (0.1 to 99.9 percentile);
    ``length`` the fore-aft extent in heights; ``sole`` :func:`_sole`."""
    h = p @ up
    h = h - h.min()
    basis = _plane_basis(up)
    xy = p @ basis.T
    for grid in CREATURE_CELLS:
        feet = _contacts_on(xy, h, size, grid)
        if len(feet) == 2:
            break
    else:
        return None
    height = float(np.ptp(h))
    a, b = (f.mean(0) for f in feet)
    side2 = (b - a) / max(float(np.linalg.norm(b - a)), 1e-300)
    fa2 = np.array([-side2[1], side2[0]])
    s = xy @ fa2 - float((a + b) @ fa2) / 2
    lo, hi = np.quantile(s, [0.001, 0.999])
    spread = float((hi - lo) / max(np.ptp(np.quantile(xy @ side2, [0.001, 0.999])), 1e-300))
    y = h / height
    top = {q: float(np.median(s[y >= np.quantile(y, q)])) / height for q in (0.8, 0.9)}
    length = float(hi - lo) / height
    if screen and (
        min(abs(top[0.8]), abs(top[0.9])) < CREATURE_MIN_TOP
        or (spread < CREATURE_MIN_SPREAD and length < CREATURE_MIN_LENGTH)
    ):
        return None
    lh, slant = _legs(xy, h, feet, size)
    if lh * size < CREATURE_MIN_LEG * height or (np.isfinite(slant) and slant > CREATURE_MAX_SLANT):
        return None
    inside = _inside(np.zeros(2), feet) / size
    if inside < -CREATURE_MAX_OUTSIDE:
        return None
    return {
        "up": up, "fore_aft": fa2 @ basis, "height": height / size, "legs": lh, "slant": slant, "inside": inside,
        "spread": spread, "length": length, "top80": top[0.8], "top90": top[0.9],
        "head_share": float(np.mean(s[y >= np.quantile(y, 0.8)] > 0)), "sole": _sole(p, up, size),
    }  # fmt: skip


def _sole(p: np.ndarray, up: np.ndarray, size: float) -> float:
    """How flat it stands on ``up``: the share of its ground-contact band (:data:`CONTACT_BAND`) within
    :data:`SOLE_BAND` of the floor (flat soles: most of it; a body tipped about its feet: an edge)."""
    h = p @ up
    h = h - h.min()
    return float(np.mean(h <= SOLE_BAND * size)) / max(float(np.mean(h <= CONTACT_BAND * size)), 1e-300)


def _looks_like_creature(cue: dict, kind: str) -> bool:
    """A horizontal or inclined body on two legs: its top well ahead of the feet (both top bands on
    the same side) and a body long fore and aft, not across (module docstring, step 6)."""
    if np.sign(cue["top80"]) != np.sign(cue["top90"]) or _top(cue) < CREATURE_MIN_TOP:
        return False
    if kind == "unknown" and cue["legs"] < CREATURE_UNKNOWN_MIN_LEG * cue["height"]:
        return False
    return cue["spread"] >= CREATURE_MIN_SPREAD or (
        kind == "unknown" and cue["length"] >= CREATURE_MIN_LENGTH
    )


def _top(cue: dict) -> float:
    """How far (heights) the top bands lie ahead of or behind the feet: the smaller offset counts."""
    return min(abs(cue["top80"]), abs(cue["top90"]))


def _creature_score(cue: dict) -> float:
    """:func:`_standing_score` of a two-legged stance (an unmeasurable slant counts as the largest)."""
    slant = cue["slant"] if np.isfinite(cue["slant"]) else CREATURE_MAX_SLANT
    return cue["height"] + SCORE_INSIDE * cue["inside"] - SCORE_SLANT * slant


def _creature_plan(
    plan: BodyPlan, stances: list[dict], p: np.ndarray, size: float, v: np.ndarray
) -> BodyPlan:
    """``plan`` turned into a creature when a two-legged stance looks like one (module docstring,
    step 6), else ``plan`` unchanged."""
    plan.creature_cues = stances
    looks = [c for c in stances if _looks_like_creature(c, plan.kind)]
    if not looks:
        return plan
    # Of the stances that look like a creature (near-duplicate planes, or the body tipped about its
    # feet a little), one along a file axis wins (files are drawn on their axes: the synthetic
    # creatures' tipped planes through toe tips and heels measured flatter than their true floor,
    # 7 to 10 degrees off); among those it stands on the one with its soles flattest on the floor.
    on_axis = [c for c in looks if float(np.abs(c["up"]).max()) > np.cos(np.radians(2.0))]
    cue = max(on_axis or looks, key=lambda c: (c["sole"], _creature_score(c)))
    up = cue["up"]
    if plan.kind == "quadruped" or (plan.kind == "biped" and float(plan.up @ up) < np.cos(np.radians(10.0))):
        # A biped or a quadruped found on another side stays one if it stands flatter there (its soles
        # on the floor; the creature's stance is then the animal tipped onto its hind legs), or, a biped,
        # if it stands upright there (its top over its feet: a humanoid).
        own = _creature_cues(p, size, plan.up, screen=False) if plan.kind == "biped" else None
        upright = plan.kind == "biped" and (
            own is None or _top(own) < CREATURE_HUMANOID_TOP or np.sign(own["top80"]) != np.sign(own["top90"])
        )
        flatter = _sole(p, plan.up, size) >= cue["sole"]
        if upright or flatter:
            plan.reasons.append(
                f"a two-legged creature's stance along {np.round(up, 2).tolist()} (top {_top(cue):.2f} heights ahead "
                f"of the feet), but it stands "
                + (
                    "upright along its up, its top over its feet"
                    if upright
                    else "flatter on its soles along its up"
                )
                + f": a {plan.kind}"
            )
            return plan
    sign = 1.0 if cue["top80"] > 0 else -1.0
    forward = sign * cue["fore_aft"]
    forward = forward - (forward @ up) * up
    forward /= np.linalg.norm(forward)
    left = np.cross(up, forward)
    route = (
        f"{cue['spread']:.2f} times as long fore and aft as across (a creature: {CREATURE_MIN_SPREAD})"
        if cue["spread"] >= CREATURE_MIN_SPREAD
        else f"{cue['length']:.2f} heights long fore and aft (a creature on no other answer: {CREATURE_MIN_LENGTH})"
    )
    margin = min(
        (_top(cue) - CREATURE_MIN_TOP) / CREATURE_MIN_TOP,
        (cue["spread"] - CREATURE_MIN_SPREAD) / CREATURE_MIN_SPREAD
        if cue["spread"] >= CREATURE_MIN_SPREAD
        else (cue["length"] - CREATURE_MIN_LENGTH) / CREATURE_MIN_LENGTH,
        1.0,
    )
    reasons = [
        f"was {plan.kind!r}: " + (plan.reasons[-1] if plan.reasons else ""),
        f"stands along {_axis_name(up) or np.round(up, 3).tolist()} on two legs (free columns "
        f"{cue['legs']:.2f} of its size, height {cue['height']:.2f}), {route}, its top {_top(cue):.2f} heights "
        f"ahead of the feet (a creature: {CREATURE_MIN_TOP}; a humanoid's is over them): a two-legged creature, "
        "head towards the top",
    ]
    return BodyPlan("creature", float(np.clip(margin, 0.0, 1.0)), up, forward, left, _axis_name(up),
                    _axis_name(forward), 2, 2, cue["height"], 1, cue["head_share"] if sign > 0 else 1 - cue["head_share"],
                    np.ptp(v @ np.stack([left, up, forward]).T, axis=0), plan.candidates, reasons, stances)  # fmt: skip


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
