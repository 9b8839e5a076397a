"""A library of procedural accessories, each a set of closed triangle shells with skinning weights.

Every accessory is built from the character it is attached to (its head box, back, shoulders,
hands ...), in the canonical frame (metres, Y up, facing +Z, T-pose), and is rigid to one joint
or blended along a chain (cape). Shells are closed, so the winding-number occupancy labels stay
meaningful, and separate from the body, so they make the multi-component meshes that Mixamo
characters are made of (hair cards, helmets, props).

=============  ==========================================================  =====================
kind           shape                                                       skinning
=============  ==========================================================  =====================
hat            top hat or wizard cone with a brim                          rigid: head
helmet         dome over the skull, optional crest                         rigid: head
horns          two tapered, curved tubes                                   rigid: head
big_ears       two long flat ellipsoids (elf / animal ears)                rigid: head
hair           shell offset from the scalp (a separate hair mesh)          copied from the scalp
backpack       rounded box on the upper back                               rigid: spine_upper
tail           tapered tube from the lower back, curling up                rigid: pelvis
cape           thick sheet from the shoulders to the knees                 blended: spine ->
                                                                           pelvis -> thighs
armour         chest plate offset from the chest, optional belt            copied from the torso
pauldrons      domes on both shoulders                                     rigid: upper arms
boots          shells over the feet and lower shins                        copied from the legs
gloves         shells over the hands and wrists                            copied from the arms
wings          two swept flat wings on the upper back  (test only)         rigid: spine_upper
antlers        branching tubes on the head            (test only)          rigid: head
shield         round disk on the left forearm          (test only)         rigid: lowerarm.L
sword          blade, guard and grip in the right hand (test only)         rigid: wrist.R
=============  ==========================================================  =====================
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from zptlib.core import skeleton
from zptlib.core.character import Character

J = skeleton.HUMAN.joint_index
NJ = skeleton.HUMAN.num_joints

#: Accessory kinds seen in training (and in test).
TRAIN_KINDS: tuple[str, ...] = (
    "hat", "helmet", "horns", "big_ears", "hair", "backpack", "tail", "cape", "armour", "pauldrons",
    "boots", "gloves",
)  # fmt: skip
#: Accessory kinds that only the test family uses (out of distribution, as Mixamo's are).
TEST_ONLY_KINDS: tuple[str, ...] = ("wings", "antlers", "shield", "sword")
#: All kinds.
ACCESSORY_KINDS: tuple[str, ...] = TRAIN_KINDS + TEST_ONLY_KINDS

#: Pairs that cannot be worn together (they would occupy the same place).
EXCLUSIVE: tuple[frozenset, ...] = tuple(
    frozenset(p)
    for p in [
        ("hat", "helmet"), ("hat", "horns"), ("hat", "antlers"), ("helmet", "antlers"),
        ("horns", "antlers"), ("backpack", "cape"), ("backpack", "wings"), ("cape", "wings"),
        ("big_ears", "helmet"), ("gloves", "sword"), ("gloves", "shield"),
    ]
)  # fmt: skip


@dataclass
class Accessory:
    """One accessory: closed shells with skinning weights.

    Attributes
    ----------
    kind : one of :data:`ACCESSORY_KINDS`.
    vertices : (V, 3) float64.
    faces : (F, 3) int64, outward-facing closed shells.
    weights : (V, 21) float64 skinning weights, rows sum to 1.
    """

    kind: str
    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray


# ---------------------------------------------------------------------------------------------
# Primitive shells
# ---------------------------------------------------------------------------------------------


def merge_meshes(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    vs, fs, off = [], [], 0
    for v, f in parts:
        vs.append(np.asarray(v, dtype=np.float64))
        fs.append(np.asarray(f, dtype=np.int64) + off)
        off += len(v)
    return np.concatenate(vs), np.concatenate(fs)


@functools.lru_cache(maxsize=8)
def _icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    t = (1 + 5**0.5) / 2
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]  # fmt: skip
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11],
         [6, 2, 10], [8, 6, 7], [9, 8, 1]]  # fmt: skip
    v = np.array(v, dtype=np.float64)
    f = np.array(f, dtype=np.int64)
    for _ in range(subdivisions):
        # Split every edge once (shared midpoints) and every triangle into four.
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        mid = len(v) + inv.ravel().reshape(3, -1).T  # (F, 3): midpoints of edges 01, 12, 20
        v = np.vstack([v, 0.5 * (v[uniq[:, 0]] + v[uniq[:, 1]])])
        a, b, c = f.T
        m01, m12, m20 = mid.T
        f = np.concatenate(
            [np.stack(x, 1) for x in ([a, m01, m20], [b, m12, m01], [c, m20, m12], [m01, m12, m20])]
        )
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v, f


def _sphere(subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    v, f = _icosphere(subdivisions)
    return v.copy(), f.copy()


def ellipsoid(center, radii, rotation=None, subdivisions: int = 2, squareness: float = 1.0):
    """Closed (super-)ellipsoid; ``squareness < 1`` makes it boxier (``sign(x)|x|^squareness``)."""
    v, f = _sphere(subdivisions)
    if squareness != 1.0:
        v = np.sign(v) * np.abs(v) ** squareness
    v = v * np.asarray(radii, dtype=np.float64)
    if rotation is not None:
        v = v @ np.asarray(rotation).T
    return v + np.asarray(center, dtype=np.float64), f


def dome(center, radii, cut: float, subdivisions: int = 3):
    """An ellipsoid whose part below ``y = center_y + cut * radii_y`` is flattened onto that plane:
    a closed cap (helmet, pauldron)."""
    v, f = _sphere(subdivisions)
    v = v.copy()
    v[:, 1] = np.maximum(v[:, 1], cut)
    v = v * np.asarray(radii, dtype=np.float64)
    return v + np.asarray(center, dtype=np.float64), f


def _frames(path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation-minimising normal/binormal frames along a polyline (double reflection)."""
    t = np.gradient(path, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0]) if abs(t[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = [np.cross(t[0], ref)]
    n[0] /= np.linalg.norm(n[0])
    for i in range(1, len(path)):
        v1 = path[i] - path[i - 1]
        c1 = v1 @ v1
        nl = n[-1] - (2 / c1) * (v1 @ n[-1]) * v1
        tl = t[i - 1] - (2 / c1) * (v1 @ t[i - 1]) * v1
        v2 = t[i] - tl
        c2 = v2 @ v2
        ni = nl - (2 / c2) * (v2 @ nl) * v2 if c2 > 1e-12 else nl
        n.append(ni / np.linalg.norm(ni))
    n = np.array(n)
    return n, np.cross(t, n)


def tube(path, radii, sides: int = 10):
    """Closed tube along a polyline ``(n, 3)`` with per-point radii ``(n,)`` and flat end caps."""
    path = np.asarray(path, dtype=np.float64)
    radii = np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(path),))
    n, b = _frames(path)
    ang = 2 * np.pi * np.arange(sides) / sides
    ring = np.cos(ang)[None, :, None] * n[:, None] + np.sin(ang)[None, :, None] * b[:, None]
    v = (path[:, None] + radii[:, None, None] * ring).reshape(-1, 3)
    faces = []
    for i in range(len(path) - 1):
        for k in range(sides):
            a, c = i * sides + k, i * sides + (k + 1) % sides
            faces += [[a, c + sides, c], [a, a + sides, c + sides]]
    start, end = len(v), len(v) + 1
    v = np.vstack([v, path[0], path[-1]])
    last = (len(path) - 1) * sides
    for k in range(sides):
        faces.append([start, (k + 1) % sides, k])
        faces.append([end, last + k, last + (k + 1) % sides])
    f = np.array(faces, dtype=np.int64)
    return v, orient_outward(v, f)


def orient_outward(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Flip a closed shell whose signed volume is negative (inward-facing triangles)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    return f[:, ::-1].copy() if vol < 0 else f


def cylinder(p0, p1, radius: float, sides: int = 24):
    """Closed cylinder between two points."""
    return tube(np.linspace(p0, p1, 3), radius, sides)


def thick_sheet(grid: np.ndarray, normals: np.ndarray, thickness: float):
    """Close a sheet given as a ``(R, C, 3)`` grid into a shell of the given thickness: two offset
    layers along ``normals (R, C, 3)``, stitched at the border."""
    R, C, _ = grid.shape
    outer = grid + 0.5 * thickness * normals
    inner = grid - 0.5 * thickness * normals
    v = np.concatenate([outer.reshape(-1, 3), inner.reshape(-1, 3)])
    idx = np.arange(R * C).reshape(R, C)
    off = R * C
    faces = []
    for r in range(R - 1):
        for c in range(C - 1):
            a, b, cc, d = idx[r, c], idx[r, c + 1], idx[r + 1, c + 1], idx[r + 1, c]
            faces += [[a, b, cc], [a, cc, d], [a + off, cc + off, b + off], [a + off, d + off, cc + off]]
    border = list(idx[0, :]) + list(idx[1:, -1]) + list(idx[-1, -2::-1]) + list(idx[-2:0:-1, 0])
    for k in range(len(border)):
        a, b = border[k], border[(k + 1) % len(border)]
        faces += [[a, a + off, b + off], [a, b + off, b]]
    f = np.array(faces, dtype=np.int64)
    return v, orient_outward(v, f)


def shell_from_patch(
    vertices: np.ndarray, faces: np.ndarray, face_mask: np.ndarray, inner: float, outer: float
):
    """A closed shell over a patch of a surface: the patch offset along its vertex normals by
    ``outer`` and by ``inner`` (outward distances, ``outer > inner``; scalars or per source
    vertex ``(V,)``), stitched at the patch border.

    Returns
    -------
    (vertices (2P, 3), faces, source vertex index (2P,)) -- the index lets the caller copy the
    patch's skinning weights.
    """
    import igl

    pf = faces[face_mask]
    if len(pf) == 0:
        raise ValueError("empty patch: no faces selected")
    vn = igl.per_vertex_normals(
        np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int64)
    )
    used = np.unique(pf)
    remap = -np.ones(len(vertices), dtype=np.int64)
    remap[used] = np.arange(len(used))
    lf = remap[pf]
    P = len(used)
    outer = np.broadcast_to(np.asarray(outer, dtype=np.float64), (len(vertices),))[used, None]
    inner = np.broadcast_to(np.asarray(inner, dtype=np.float64), (len(vertices),))[used, None]
    v = np.concatenate([vertices[used] + outer * vn[used], vertices[used] + inner * vn[used]])
    f = [lf, lf[:, ::-1] + P]
    # Border edges appear once in the patch (interior edges twice, in opposite directions).
    e = np.concatenate([lf[:, [0, 1]], lf[:, [1, 2]], lf[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    be = e[cnt[inv.ravel()] == 1]
    f.append(np.stack([be[:, 1], be[:, 0], be[:, 0] + P], 1))
    f.append(np.stack([be[:, 1], be[:, 0] + P, be[:, 1] + P], 1))
    return v, np.concatenate(f).astype(np.int64), np.concatenate([used, used])


def _rot(axis: str, deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()


def _one_hot(n: int, joint: str) -> np.ndarray:
    w = np.zeros((n, NJ))
    w[:, J(joint)] = 1.0
    return w


# ---------------------------------------------------------------------------------------------
# Body measurements
# ---------------------------------------------------------------------------------------------


@dataclass
class Body:
    """Measurements of a (stylized) body that accessories are fitted to."""

    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    joints: np.ndarray
    height: float
    head_lo: np.ndarray
    head_hi: np.ndarray

    @property
    def head_center(self) -> np.ndarray:
        return 0.5 * (self.head_lo + self.head_hi)

    @property
    def head_half(self) -> np.ndarray:
        return 0.5 * (self.head_hi - self.head_lo)

    def back_z(self, y: float, half_width: float, dy: float) -> float:
        """Rear-most z of the torso around height ``y`` within ``|x| < half_width``."""
        v = self.vertices
        m = (np.abs(v[:, 1] - y) < dy) & (np.abs(v[:, 0]) < half_width)
        return float(v[m, 2].min()) if m.any() else float(self.joints[0, 2] - 0.1 * self.height)


def measure(character: Character) -> Body:
    v = character.vertices.astype(np.float64)
    w = character.weights
    head = v[w[:, J("head")] > 0.6]
    if len(head) < 10:
        raise ValueError(f"character {character.name!r} has no head region in its weights")
    return Body(v, character.faces, w.astype(np.float64), character.joints.astype(np.float64),
                character.height, head.min(0), head.max(0))  # fmt: skip


# ---------------------------------------------------------------------------------------------
# The kinds
# ---------------------------------------------------------------------------------------------


def _hat(b: Body, rng) -> Accessory:
    c, hh = b.head_center, b.head_half
    r = 0.85 * max(hh[0], hh[2])
    base_y = b.head_hi[1] - 0.3 * hh[1]
    tilt = _rot("x", rng.uniform(-10, 5)) @ _rot("z", rng.uniform(-8, 8))
    parts = []
    brim_r = r * rng.uniform(1.35, 1.9)
    parts.append(cylinder([0, -0.006 * b.height, 0], [0, 0.006 * b.height, 0], brim_r, sides=32))
    if rng.random() < 0.5:  # top hat
        parts.append(
            cylinder([0, 0, 0], [0, rng.uniform(1.0, 1.8) * hh[1], 0], r * rng.uniform(0.85, 1.0), sides=28)
        )
    else:  # wizard cone, bent backwards
        n = 12
        s = np.linspace(0, 1, n)
        length = rng.uniform(1.8, 3.0) * hh[1]
        path = np.stack([np.zeros(n), s * length, -0.3 * length * s**2], 1)
        parts.append(tube(path, r * (1 - 0.95 * s), sides=20))
    v, f = merge_meshes(parts)
    v = v @ tilt.T + np.array([c[0], base_y, c[2] - 0.1 * hh[2]])
    return Accessory("hat", v, f, _one_hot(len(v), "head"))


def _helmet(b: Body, rng) -> Accessory:
    c, hh = b.head_center, b.head_half
    radii = hh * np.array([1.15, 1.1, 1.15]) * rng.uniform(1.0, 1.15)
    center = c + np.array([0, 0.05 * hh[1], -0.03 * hh[2]])
    parts = [dome(center, radii, cut=rng.uniform(-0.1, 0.25))]
    if rng.random() < 0.5:  # crest
        n = 14
        t = np.linspace(0.15 * np.pi, 0.85 * np.pi, n)
        path = np.stack([np.zeros(n), radii[1] * 1.05 * np.sin(t), radii[2] * 1.05 * np.cos(t)], 1) + center
        parts.append(tube(path, 0.18 * hh[0] * np.sin(t) ** 0.5, sides=8))
    v, f = merge_meshes(parts)
    return Accessory("helmet", v, f, _one_hot(len(v), "head"))


def _horn(base, out_dir, length, radius, curl, n=12):
    s = np.linspace(0, 1, n)[:, None]
    up = np.array([0.0, 1.0, 0.0])
    path = base + length * (s * out_dir * 0.7 + s**1.5 * up * 0.6 + curl * s**2 * np.array([0, 0, 1.0]))
    return tube(path, radius * (1 - 0.92 * s[:, 0]), sides=10)


def _horns(b: Body, rng) -> Accessory:
    c, hh = b.head_center, b.head_half
    length = rng.uniform(0.8, 1.8) * hh[1]
    radius = rng.uniform(0.18, 0.3) * hh[0]
    curl = rng.uniform(-0.6, 0.6)
    parts = []
    for sx in (1, -1):
        base = np.array([c[0] + sx * 0.55 * hh[0], b.head_hi[1] - 0.3 * hh[1], c[2] + 0.05 * hh[2]])
        parts.append(_horn(base, np.array([sx, 0.0, 0.0]), length, radius, curl))
    v, f = merge_meshes(parts)
    return Accessory("horns", v, f, _one_hot(len(v), "head"))


def _big_ears(b: Body, rng) -> Accessory:
    c, hh = b.head_center, b.head_half
    length = rng.uniform(1.0, 2.0) * hh[1]
    angle = rng.uniform(10, 60)
    parts = []
    for sx in (1, -1):
        rot = _rot("z", -sx * (90 - angle))
        center = np.array([c[0] + sx * (0.9 * hh[0] + 0.45 * length * np.sin(np.radians(90 - angle))),
                           c[1] + 0.05 * hh[1] + 0.45 * length * np.cos(np.radians(90 - angle)),
                           c[2] - 0.1 * hh[2]])  # fmt: skip
        parts.append(
            ellipsoid(center, [0.25 * length, 0.5 * length, 0.08 * length], rotation=rot @ _rot("y", sx * 15))
        )
    v, f = merge_meshes(parts)
    return Accessory("big_ears", v, f, _one_hot(len(v), "head"))


def _hair(b: Body, rng) -> Accessory:
    c, hh = b.head_center, b.head_half
    v, f = b.vertices, b.faces
    w_head = b.weights[:, J("head")]
    # Scalp: head vertices above the brow and off the face; a longer cut at the back.
    brow = c[1] + rng.uniform(0.0, 0.3) * hh[1]
    back_cut = c[1] - rng.uniform(0.0, 0.8) * hh[1]
    face = (v[:, 2] > c[2] + 0.25 * hh[2]) & (v[:, 1] < b.head_hi[1] - 0.35 * hh[1])
    ok = (w_head > 0.3) & ~face & ((v[:, 1] > brow) | ((v[:, 2] < c[2]) & (v[:, 1] > back_cut)))
    fm = ok[f].all(1)
    thick = rng.uniform(0.15, 0.4) * hh[0]
    # More volume on the crown than at the fringe and the nape.
    rise = np.clip((v[:, 1] - back_cut) / max(b.head_hi[1] - back_cut, 1e-6), 0.0, 1.0)
    sv, sf, src = shell_from_patch(v, f, fm, inner=0.1 * thick, outer=thick * (0.5 + 0.8 * rise))
    w = b.weights[src]
    parts_v, parts_f, parts_w = [sv], [sf], [w]
    if rng.random() < 0.4:  # ponytail
        n = 10
        s = np.linspace(0, 1, n)[:, None]
        base = np.array([c[0], c[1] + 0.2 * hh[1], b.head_lo[2] - 0.2 * thick])
        length = rng.uniform(1.2, 2.2) * hh[1]
        path = base + length * (s * np.array([0, -0.8, -0.35]) + s**2 * np.array([0, 0, 0.2]))
        tv, tf = tube(path, 0.25 * hh[0] * (1 - 0.7 * s[:, 0]), sides=10)
        parts_v.append(tv)
        parts_f.append(tf + len(sv))
        # The tail hangs from the head but its tip would cut the neck: blend towards the chest.
        tw = np.zeros((len(tv), NJ))
        tw[:, J("head")] = 1.0
        parts_w.append(tw)
    return Accessory("hair", np.concatenate(parts_v), np.concatenate(parts_f), np.concatenate(parts_w))


def _backpack(b: Body, rng) -> Accessory:
    jt = b.joints
    sw = abs(jt[J("shoulder.L"), 0] - jt[J("shoulder.R"), 0])
    y = 0.5 * (jt[J("spine_upper"), 1] + jt[J("neck"), 1]) - 0.05 * b.height
    size = np.array(
        [rng.uniform(0.6, 0.9) * sw, rng.uniform(0.1, 0.17) * b.height, rng.uniform(0.07, 0.13) * b.height]
    )
    back = b.back_z(y, 0.5 * size[0], 0.5 * size[1])
    center = np.array([0.0, y, back - 0.5 * size[2] - 0.005 * b.height])
    v, f = ellipsoid(center, 0.5 * size, subdivisions=3, squareness=0.35)
    return Accessory("backpack", v, f, _one_hot(len(v), "spine_upper"))


def _tail(b: Body, rng) -> Accessory:
    jt = b.joints
    y0 = jt[0, 1] - 0.02 * b.height
    back = b.back_z(y0, 0.05 * b.height, 0.03 * b.height)
    length = rng.uniform(0.35, 0.7) * b.height
    n = 18
    s = np.linspace(0, 1, n)
    droop = rng.uniform(0.1, 0.45)
    path = np.stack([rng.uniform(-0.1, 0.1) * s**2 * length,
                     -droop * length * np.sin(np.pi * s) + rng.uniform(0.0, 0.5) * length * s**2,
                     -length * s * 0.9], 1)  # fmt: skip
    path += np.array([0.0, y0, back + 0.02 * b.height])
    path[:, 1] = np.maximum(path[:, 1], 0.06 * b.height)
    r0 = rng.uniform(0.025, 0.05) * b.height
    v, f = tube(path, r0 * (1 - 0.8 * s), sides=12)
    return Accessory("tail", v, f, _one_hot(len(v), "pelvis"))


def _cape(b: Body, rng) -> Accessory:
    jt = b.joints
    top = 0.5 * (jt[J("clavicle.L"), 1] + jt[J("neck"), 1])
    bottom = jt[J("lowerleg.L"), 1] + rng.uniform(-0.1, 0.15) * b.height
    bottom = max(bottom, 0.08 * b.height)
    sw = 0.5 * abs(jt[J("upperarm.L"), 0] - jt[J("upperarm.R"), 0])
    R, C = 24, 14
    ys = np.linspace(top, bottom, R)
    u = np.linspace(-1, 1, C)
    flare = rng.uniform(1.1, 1.6)
    gap = 0.015 * b.height
    grid = np.zeros((R, C, 3))
    z_prev = np.inf
    for r, y in enumerate(ys):
        a = r / (R - 1)
        hw = sw * (0.75 + (flare - 0.75) * a)
        z = b.back_z(y, hw, 0.03 * b.height) - gap if y > jt[J("upperleg.L"), 1] - 0.05 * b.height else z_prev
        z = min(z, z_prev)  # a cape falls straight down past the buttocks
        z_prev = z
        grid[r, :, 0] = u * hw
        grid[r, :, 1] = y
        # The sides wrap forward around the shoulders and less so at the flaring hem.
        grid[r, :, 2] = z + 0.3 * hw * u**2 * (1 - 0.7 * a)
    normals = np.zeros_like(grid)
    normals[..., 2] = -1.0
    v, f = thick_sheet(grid, normals, 0.008 * b.height)
    # Chain weights by height: spine_upper at the top -> spine_lower -> pelvis -> the thigh on
    # each side at the hem, so the cape follows the body and, a little, the legs.
    y = v[:, 1]
    heights = [jt[J("spine_upper"), 1], jt[J("spine_lower"), 1], jt[J("pelvis"), 1]]
    w = np.zeros((len(v), NJ))
    chain = ["spine_upper", "spine_lower", "pelvis"]
    for k in range(len(chain)):
        hi = heights[k - 1] if k > 0 else np.inf
        lo = heights[k + 1] if k + 1 < len(chain) else -np.inf
        mid = heights[k]
        up = np.clip((hi - y) / max(hi - mid, 1e-6), 0, 1) if k > 0 else (y >= mid).astype(float)
        down = (
            np.clip((y - lo) / max(mid - lo, 1e-6), 0, 1) if k + 1 < len(chain) else (y <= mid).astype(float)
        )
        w[:, J(chain[k])] = np.where(y >= mid, up, down)
    leg = np.clip((heights[2] - y) / max(heights[2] - bottom, 1e-6), 0, 1) * 0.6
    left = 1 / (1 + np.exp(-v[:, 0] / (0.15 * sw)))
    w *= (1 - leg)[:, None]
    w[:, J("upperleg.L")] += leg * left
    w[:, J("upperleg.R")] += leg * (1 - left)
    w /= w.sum(1, keepdims=True)
    return Accessory("cape", v, f, w)


def _armour(b: Body, rng) -> Accessory:
    v, f, w = b.vertices, b.faces, b.weights
    jt = b.joints
    torso = w[:, J("spine_upper")] + w[:, J("spine_lower")] + w[:, J("clavicle.L")] + w[:, J("clavicle.R")]
    low = jt[J("spine_lower"), 1] - rng.uniform(0.0, 0.06) * b.height
    ok = (torso > 0.6) & (v[:, 1] > low) & (v[:, 1] < jt[J("neck"), 1] - 0.01 * b.height)
    if rng.random() < 0.5:
        ok &= v[:, 2] > jt[J("spine_upper"), 2]  # breastplate only
    fm = ok[f].all(1)
    thick = rng.uniform(0.012, 0.03) * b.height
    sv, sf, src = shell_from_patch(v, f, fm, inner=0.2 * thick, outer=thick)
    return Accessory("armour", sv, sf, w[src].copy())


def _pauldrons(b: Body, rng) -> Accessory:
    jt = b.joints
    parts, ws = [], []
    size = rng.uniform(0.05, 0.09) * b.height
    for side, sx in (("L", 1), ("R", -1)):
        p = jt[J(f"upperarm.{side}")]
        center = p + np.array([-sx * 0.1 * size, 0.25 * size, 0.0])
        pv, pf = dome(center, [size * 1.1, size * 0.8, size], cut=rng.uniform(-0.2, 0.2))
        rot = _rot("z", -sx * rng.uniform(10, 30))
        pv = (pv - p) @ rot.T + p
        parts.append((pv, pf))
        ws.append(_one_hot(len(pv), f"upperarm.{side}"))
    v, f = merge_meshes(parts)
    return Accessory("pauldrons", v, f, np.concatenate(ws))


def _limb_ends(b: Body, rng, kind: str, end: str, limb: str, reach: tuple[float, float]) -> Accessory:
    """Boots / gloves: a shell over the hands or feet and part of the next segment up; the
    weights are copied from the body, so they bend at the ankle or wrist with it."""
    v, f, w = b.vertices, b.faces, b.weights
    jt = b.joints
    ok = np.zeros(len(v), dtype=bool)
    frac = rng.uniform(*reach)
    for side in "LR":
        e, lj = J(f"{end}.{side}"), J(f"{limb}.{side}")
        axis = jt[e] - jt[lj]
        # Along the limb from the end joint back towards its parent joint, by `frac` of the bone.
        u = (v - jt[lj]) @ axis / (axis @ axis)
        ok |= (w[:, e] > 0.5) | ((w[:, lj] + w[:, e] > 0.5) & (u > 1.0 - frac))
    fm = ok[f].all(1)
    thick = rng.uniform(0.006, 0.015) * b.height
    sv, sf, src = shell_from_patch(v, f, fm, inner=0.15 * thick, outer=thick)
    return Accessory(kind, sv, sf, w[src].copy())


def _boots(b: Body, rng) -> Accessory:
    return _limb_ends(b, rng, "boots", "foot", "lowerleg", (0.2, 0.7))


def _gloves(b: Body, rng) -> Accessory:
    return _limb_ends(b, rng, "gloves", "wrist", "lowerarm", (0.05, 0.5))


def _wings(b: Body, rng) -> Accessory:
    jt = b.joints
    y0 = 0.5 * (jt[J("spine_upper"), 1] + jt[J("neck"), 1])
    back = b.back_z(y0, 0.08 * b.height, 0.04 * b.height)
    span = rng.uniform(0.35, 0.6) * b.height
    chord = rng.uniform(0.15, 0.3) * b.height
    rise = rng.uniform(0.1, 0.35) * b.height
    parts = []
    R, C = 16, 8
    s = np.linspace(0, 1, R)[:, None]
    t = np.linspace(0, 1, C)[None, :]
    for sx in (1, -1):
        ch = chord * (1 - 0.85 * s) * (0.4 + 0.6 * np.sin(np.pi * np.clip(s + 0.15, 0, 1)))
        grid = np.zeros((R, C, 3))
        grid[..., 0] = sx * (0.04 * b.height + span * s)
        grid[..., 1] = y0 + rise * np.sin(0.5 * np.pi * s) - (t - 0.2) * ch
        grid[..., 2] = back - 0.04 * b.height - 0.15 * span * s - 0.02 * b.height * np.sin(np.pi * t)
        normals = np.zeros_like(grid)
        normals[..., 2] = 1.0
        parts.append(thick_sheet(grid, normals, 0.022 * b.height))
    v, f = merge_meshes(parts)
    return Accessory("wings", v, f, _one_hot(len(v), "spine_upper"))


def _antlers(b: Body, rng) -> Accessory:
    c, hh = b.head_center, b.head_half
    length = rng.uniform(1.5, 2.5) * hh[1]
    r = rng.uniform(0.1, 0.16) * hh[0]
    parts = []
    for sx in (1, -1):
        base = np.array([c[0] + sx * 0.45 * hh[0], b.head_hi[1] - 0.2 * hh[1], c[2]])
        n = 14
        s = np.linspace(0, 1, n)[:, None]
        beam = base + length * (s * np.array([sx * 0.6, 0.7, -0.15]) + s**2 * np.array([sx * 0.1, 0.2, 0.3]))
        parts.append(tube(beam, r * (1 - 0.7 * s[:, 0]), sides=8))
        for k in range(int(rng.integers(2, 5))):
            a = rng.uniform(0.3, 0.85)
            i = int(a * (n - 1))
            tl = length * rng.uniform(0.25, 0.45)
            d = np.array([sx * rng.uniform(-0.2, 0.4), 1.0, rng.uniform(0.1, 0.6)])
            d /= np.linalg.norm(d)
            m = 6
            q = np.linspace(0, 1, m)[:, None]
            tine = beam[i] + tl * q * d
            parts.append(tube(tine, r * (1 - a) * (1 - 0.8 * q[:, 0]) + 0.2 * r, sides=8))
    v, f = merge_meshes(parts)
    return Accessory("antlers", v, f, _one_hot(len(v), "head"))


def _shield(b: Body, rng) -> Accessory:
    jt = b.joints
    a, e = jt[J("lowerarm.L")], jt[J("wrist.L")]
    mid = a + 0.5 * (e - a)
    radius = rng.uniform(0.08, 0.14) * b.height
    thick = 0.02 * b.height
    # The forearm's front surface at mid-length, then the disk just in front of it.
    v = b.vertices
    near = np.linalg.norm(v - mid, axis=1) < 0.06 * b.height
    front = float(v[near, 2].max()) if near.any() else mid[2] + 0.04 * b.height
    p0 = np.array([mid[0], mid[1], front + 0.01 * b.height])
    sv, sf = cylinder(p0, p0 + np.array([0, 0, thick]), radius, sides=32)
    boss_v, boss_f = ellipsoid(p0 + np.array([0, 0, thick]), [0.25 * radius, 0.25 * radius, 0.15 * radius])
    v2, f2 = merge_meshes([(sv, sf), (boss_v, boss_f)])
    return Accessory("shield", v2, f2, _one_hot(len(v2), "lowerarm.L"))


def _sword(b: Body, rng) -> Accessory:
    jt = b.joints
    w = b.weights[:, J("wrist.R")]
    hand = b.vertices[w > 0.7]
    grip = hand.mean(0) if len(hand) else jt[J("wrist.R")] + np.array([-0.05 * b.height, 0, 0])
    length = rng.uniform(0.35, 0.6) * b.height
    width = rng.uniform(0.025, 0.045) * b.height
    blade = ellipsoid(grip + np.array([0, 0, 0.06 * b.height + 0.5 * length]), [0.12 * width, 0.5 * width, 0.5 * length],
                      subdivisions=3, squareness=0.5)  # fmt: skip
    guard = ellipsoid(
        grip + np.array([0, 0, 0.05 * b.height]), [0.3 * width, 1.6 * width, 0.2 * width], squareness=0.5
    )
    handle = cylinder(
        grip - np.array([0, 0, 0.06 * b.height]),
        grip + np.array([0, 0, 0.05 * b.height]),
        0.012 * b.height,
        12,
    )
    v, f = merge_meshes([blade, guard, handle])
    return Accessory("sword", v, f, _one_hot(len(v), "wrist.R"))


_BUILDERS = {
    "hat": _hat, "helmet": _helmet, "horns": _horns, "big_ears": _big_ears, "hair": _hair,
    "backpack": _backpack, "tail": _tail, "cape": _cape, "armour": _armour, "pauldrons": _pauldrons,
    "boots": _boots, "gloves": _gloves, "wings": _wings, "antlers": _antlers, "shield": _shield, "sword": _sword,
}  # fmt: skip


def make_accessory(kind: str, character: Character, seed: int) -> Accessory:
    """Build one accessory of ``kind`` fitted to a rest-pose character.

    Parameters
    ----------
    kind : one of :data:`ACCESSORY_KINDS`.
    character : the (stylized) body it is attached to, T-pose, canonical frame.
    seed : random seed of its shape parameters.

    Returns
    -------
    Accessory with closed shells and skinning weights (rows sum to 1).
    """
    if kind not in _BUILDERS:
        raise ValueError(f"unknown accessory kind {kind!r}; kinds are {ACCESSORY_KINDS}")
    acc = _BUILDERS[kind](measure(character), np.random.default_rng(seed))
    acc.weights = acc.weights / acc.weights.sum(1, keepdims=True)
    return acc
