"""Reading a user's own character mesh and bringing it into the canonical frame, invertibly.

This is the input side of posing an artist's mesh: :func:`load_mesh` reads a file (OBJ, PLY, STL,
OFF, GLB, GLTF) or a ``trimesh`` object into plain arrays in the file's own frame and units,
:func:`to_canonical` finds the file's up and forward axes and its unit and returns the mesh in the
canonical frame of :mod:`zptlib.core.frame` with the :class:`Normalisation` that undoes it, and
:func:`prepare_for_fit` welds and, for very large meshes, decimates a copy for the fitting while
keeping the map back to every original vertex.

Frame detection (``up="auto"``, ``forward="auto"``), for a T-pose or A-pose biped:

1. front-back is the axis of smallest extent (a biped is much thinner than tall or wide);
2. of the two other axes, left-right is the one along which the surface is mirror-symmetric
   (a 3-D histogram of area-weighted surface samples compared with its reflection about the
   median); up is the other. "Largest extent" alone fails on T-poses, whose arm span is about
   the height; it is only the fallback when neither axis has a top unlike its bottom (a box);
3. up sign: a vote of three cues, each of which some characters break (:func:`_up_sign`): the
   lowest slab holds two separate feet and the top one patch (a head); the lowest 1 % holds
   flat soles, more surface than a rounded head top; the feet are spread wider along left-right
   than a head (not on a chibi, whose head is wider than its stance; not on a blocky robot with
   one base, whose soles still win);
4. forward sign: toes stick out in front of the ankles and of the body, so the bottom band's
   centroid along front-back is in front of both the shin band's and the body's;
5. left = up x forward, so the rotation is always proper (a mirrored character cannot be told
   from its reflection by these cues, and is not mirrored back).

When a cue nearly ties the choice is kept and a note says so; ``up`` and ``forward`` can be given
to override the detection.

Vertex order is kept everywhere (OBJ files are parsed here rather than by trimesh, which splits
and reorders vertices at texture seams and material boundaries), so per-vertex results computed
in the canonical frame scatter straight back onto the user's file.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from zptlib.core import mesh as meshlib

__all__ = [
    "SUPPORTED_FORMATS",
    "AXES",
    "LoadedMesh",
    "Normalisation",
    "CanonicalMesh",
    "FitMesh",
    "load_mesh",
    "to_canonical",
    "mirror_asymmetry",
    "prepare_for_fit",
]

#: File formats :func:`load_mesh` reads (by extension, or by content when they disagree).
SUPPORTED_FORMATS = ("obj", "ply", "stl", "off", "glb", "gltf", "vrm")
#: Axis names accepted by ``up`` and ``forward``.
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")

#: Height (m) a mesh of unrecognisable unit is rescaled to: the average human's.
DEFAULT_HEIGHT = 1.7
#: Heights (in file units) read as each unit: ``(metres per unit, low, high)``.
UNIT_RANGES = {"m": (1.0, 0.2, 4.0), "cm": (0.01, 20.0, 400.0), "mm": (0.001, 200.0, 4000.0)}
#: Fraction of the up extent in the foot and head bands of the sign cues.
BAND = 0.05
#: The up sign's cues (:func:`_up_sign`): the end slab searched for separate feet and its grid
#: cell, as shares of the height, and the least share of the slab a foot holds.
FEET_BAND = 0.04
FEET_CELL = 0.02
FEET_MIN_SHARE = 0.05
#: Band (share of the height) at each end whose surface is compared (flat soles against a head), and
#: the clip of that log ratio and of the spread's (no single cue outvotes the other two alone).
SOLE_BAND = 0.01
SOLE_CLIP = 1.5
SPREAD_CLIP = 1.0
#: Under this total vote the up sign is reported uncertain.
UP_SIGN_MARGIN = 0.5
#: Surface samples behind the detection (fixed seed, so the detection is deterministic).
N_SAMPLES = 20_000
#: Histogram bins per axis of the symmetry test.
SYMMETRY_BINS = 16
#: A mesh whose thinnest extent is below this share of its largest is flat (a sprite, a sheet): no
#: volume to fit occupancy to. Real characters are at least ~10 % as deep as tall.
FLAT_SHARE = 0.01
#: Largest |coordinate| (and inverse of the smallest extent) accepted, in file units: far inside
#: float32's range (3e38), which the models and the GLB output store.
MAX_COORDINATE = 1e30
#: A note warns when float32 (the output files' precision) rounds the file's coordinates to steps
#: larger than this share of the mesh's size: 1e-3 is 1.7 mm on a person, from ~15 km off the origin.
FAR_STEP = 1e-3
#: Asymmetry (see :func:`asymmetry`) under which an axis shows no top-bottom difference. Up axes
#: of the average human and the validation characters score 0.59 to 0.74, their left-right axes
#: 0.09 to 0.13, and sampling noise alone gives up to 0.3 on a plain box.
NO_STRUCTURE = 0.35


# --------------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------------


@dataclass
class LoadedMesh:
    """A mesh as read from a file, in the file's own frame and units.

    Attributes
    ----------
    vertices : (V, 3) float64, in the file's vertex order.
    faces : (F, 3) int64 triangles (polygons are fan-triangulated).
    path : the file read, or None for an in-memory trimesh object.
    format : ``"obj"``, ``"ply"``, ... (the format actually parsed), or ``"trimesh"``.
    notes : automatic fixes and observations (format sniffed from content, merged scene nodes ...).
    convention : ``(up, forward)`` the file format's own frame, or None when the format has none:
        glTF / GLB is +Y up and its characters face +Z (a VRM 0.x avatar -Z). The first evidence of
        the frame, checked against the geometry (:func:`zptlib.pipeline.transfer.prepare_character`).
    """

    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    path: Path | None
    format: str
    notes: list[str] = field(default_factory=list)
    convention: tuple[str, str] | None = None


@dataclass
class Normalisation:
    """The similarity transform ``p_canonical = scale * R @ p + translation`` from a file's frame.

    Attributes
    ----------
    scale : metres per file unit (> 0).
    rotation : (3, 3) float64 proper rotation (a signed axis permutation), rows are the file-frame
        directions that become canonical +X (left), +Y (up) and +Z (forward).
    translation : (3,) float64, in metres, applied after the rotation and scale.
    up : the file axis that became +Y, e.g. ``"+z"``.
    forward : the file axis that became +Z (the direction the character faces).
    unit : ``"m"``, ``"cm"``, ``"mm"``, ``"given"`` (the caller's ``units``) or ``"rescaled"``.
    scale_reason : why this scale was chosen.
    """

    scale: float
    rotation: np.ndarray
    translation: np.ndarray
    up: str
    forward: str
    unit: str
    scale_reason: str

    def apply(self, points) -> np.ndarray:
        """File frame -> canonical frame: ``(..., 3)`` -> ``(..., 3) float64``."""
        p = np.asarray(points, dtype=np.float64)
        return self.scale * (p @ self.rotation.T) + self.translation

    def invert(self, points) -> np.ndarray:
        """Canonical frame -> file frame, the exact inverse of :meth:`apply`:
        ``(..., 3)`` -> ``(..., 3) float64``."""
        q = np.asarray(points, dtype=np.float64)
        return ((q - self.translation) / self.scale) @ self.rotation

    @property
    def matrix(self) -> np.ndarray:
        """(4, 4) float64 homogeneous matrix of :meth:`apply`."""
        m = np.eye(4)
        m[:3, :3] = self.scale * self.rotation
        m[:3, 3] = self.translation
        return m


@dataclass
class CanonicalMesh:
    """Result of :func:`to_canonical`.

    Attributes
    ----------
    vertices : (V, 3) float64 in the canonical frame (metres, Y up, facing +Z, feet on y = 0,
        bounding-box centre on x = z = 0), same order as the input.
    faces : (F, 3) int64, as given.
    normalisation : the transform applied (its :meth:`~Normalisation.invert` returns to the file).
    notes : what was detected and how sure the detection was.
    """

    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    normalisation: Normalisation
    notes: list[str] = field(default_factory=list)


@dataclass
class FitMesh:
    """Result of :func:`prepare_for_fit`: the mesh the fitting works on, and the way back.

    Attributes
    ----------
    vertices : (W, 3) float64 fit-mesh vertices (welded, and decimated if it was too large).
    faces : (G, 3) int64 fit-mesh triangles.
    vertex_map : (V,) int64 fit-mesh vertex of every original vertex (welded, then collapsed by
        the decimation): ``values_fit[vertex_map]`` gives per-vertex results on the original mesh.
    weld_map : (V,) int64 welded vertex of every original vertex (before decimation).
    original_vertices : (V, 3) float64, the full-resolution mesh kept for the output.
    original_faces : (F, 3) int64.
    decimated : whether the welded mesh was decimated.
    n_components : connected pieces of the welded mesh (all kept).
    notes : what was done.
    """

    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    vertex_map: np.ndarray = field(repr=False)
    weld_map: np.ndarray = field(repr=False)
    original_vertices: np.ndarray = field(repr=False)
    original_faces: np.ndarray = field(repr=False)
    decimated: bool
    n_components: int
    notes: list[str] = field(default_factory=list)

    def scatter(self, values) -> np.ndarray:
        """Per-fit-vertex values ``(W, ...)`` -> per-original-vertex values ``(V, ...)``."""
        values = np.asarray(values)
        if len(values) != len(self.vertices):
            raise ValueError(f"expected {len(self.vertices)} fit-mesh values, got {len(values)}")
        return values[self.vertex_map]


# --------------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------------


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) float64 triangle areas (the cross product written out: ``np.cross`` is several times
    slower on (F, 3) arrays)."""
    a = vertices[faces[:, 1]] - vertices[faces[:, 0]]
    b = vertices[faces[:, 2]] - vertices[faces[:, 0]]
    cx = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    cy = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    cz = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return 0.5 * np.sqrt(cx * cx + cy * cy + cz * cz)


def check_geometry(vertices: np.ndarray, faces: np.ndarray, what: str) -> None:
    """``ValueError`` naming the problem for a mesh the kit cannot pose."""
    if len(vertices) and len(faces) == 0:
        raise ValueError(f"{what}: a point cloud ({len(vertices)} vertices, no faces), not a surface mesh")
    meshlib.validate_mesh(vertices, faces, what=what)
    if len(vertices) < 4:
        raise ValueError(f"{what}: only {len(vertices)} vertices; a character needs at least 4")
    ext = np.ptp(vertices, axis=0)
    big = float(np.abs(vertices).max())
    if big > MAX_COORDINATE or 0 < float(ext.max()) < 1.0 / MAX_COORDINATE:
        # The outputs (GLB, and the float32 the models run in) would overflow to inf or round to 0.
        raise ValueError(
            f"{what}: coordinates out of range (largest |coordinate| {big:.3g}, largest extent "
            f"{float(ext.max()):.3g}; supported {1 / MAX_COORDINATE:.0e} to {MAX_COORDINATE:.0e}): rescale the file"
        )
    flat = ext <= 1e-9 * max(float(ext.max()), 1e-300)
    if flat.sum() >= 2:
        raise ValueError(f"{what}: degenerate mesh, zero extent along two axes (extents {ext})")
    thin = int(np.argmin(ext))
    if ext[thin] < FLAT_SHARE * float(ext.max()):
        raise ValueError(
            f"{what}: a flat mesh (a plane or a sheet: {'xyz'[thin]} extent {ext[thin]:.3g} is under "
            f"{FLAT_SHARE:.0%} of its largest extent {ext.max():.3g}); a character needs volume"
        )
    # Areas of the mesh scaled to unit size: raw areas overflow (1e200 units) or underflow (1e-200)
    # and would call a well-formed mesh degenerate, or crash.
    area = face_areas(vertices / float(ext.max()), faces)
    if not (area > 1e-12).any():
        raise ValueError(f"{what}: degenerate mesh, every face has zero area")


# --------------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------------


def _sniff(path: Path) -> str | None:
    """The format a file's content shows (magic bytes, headers), or None if it shows none."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if head.startswith(b"glTF"):
        return "glb"
    stripped = head.lstrip()
    if stripped[:3].lower() == b"ply":
        return "ply"
    first = stripped.split(maxsplit=1)[0] if stripped.split() else b""
    if first.upper() in (b"OFF", b"COFF", b"NOFF", b"CNOFF", b"STOFF", b"4OFF"):
        return "off"
    # Binary STL: an 80-byte header, a triangle count and 50 bytes per triangle.
    if size >= 84 and 84 + 50 * struct.unpack("<I", head[80:84])[0] == size:
        return "stl"
    if stripped[:5].lower() == b"solid" and b"facet" in head:
        return "stl"
    if stripped.startswith(b"{") and b'"asset"' in head:
        return "gltf"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return None
    if any(line.startswith(("v ", "f ")) for line in text.splitlines()):
        return "obj"
    return None


def _needs_rig_reader(path: Path) -> bool:
    """A skinned or compressed glTF: read by :func:`zptlib.io.gltf_rig.read_mesh` (its bind pose through
    the node hierarchy, Draco / meshopt decoded), which trimesh reads upside down and tiny (a
    Mixamo armature's transform applied to the skinned mesh) or not at all."""
    from zptlib.io.gltf_rig import GltfError, read_gltf_json

    try:
        g = read_gltf_json(path)
    except (GltfError, OSError):
        return False
    used = set(g.get("extensionsUsed", [])) | set(g.get("extensionsRequired", []))
    compressed = used & {"KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression"}
    return bool(g.get("skins")) or bool(compressed)


def _parse_obj(path: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Vertices and fan-triangulated faces of an OBJ, in file order; materials, groups, texture
    coordinates and normals are ignored."""
    text = path.read_bytes().decode("utf-8", errors="replace").replace("\\\n", " ")
    verts: list[list[float]] = []
    faces: list[list[int]] = []
    notes: list[str] = []
    n_poly = 0
    for lineno, line in enumerate(text.splitlines(), 1):
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "v":
            try:
                verts.append([float(t) for t in tok[1:4]])
            except ValueError:
                raise ValueError(f"{path}: line {lineno} is not a vertex: {line[:60]!r}") from None
            if len(verts[-1]) != 3:
                raise ValueError(f"{path}: line {lineno} has fewer than 3 coordinates: {line[:60]!r}")
        elif tok[0] == "f":
            try:
                idx = [int(t.split("/")[0]) for t in tok[1:]]
            except ValueError:
                raise ValueError(f"{path}: line {lineno} is not a face: {line[:60]!r}") from None
            if len(idx) < 3:
                raise ValueError(f"{path}: line {lineno} is a face with fewer than 3 corners")
            n = len(verts)
            # OBJ indices are 1-based; negative ones count back from the last vertex read so far.
            idx = [i - 1 if i > 0 else n + i for i in idx]
            n_poly += len(idx) > 3
            faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    if not verts:
        raise ValueError(
            f"{path}: no vertices found: not an OBJ mesh (is it a text or binary file renamed .obj?)"
        )
    if n_poly:
        notes.append(f"{n_poly} polygons with more than 3 corners fan-triangulated")
    v = np.asarray(verts, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"{path}: face indices out of range [1, {len(v)}]")
    return v, f, notes


def _from_trimesh(obj: Any, what: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Vertices and faces of a Trimesh, a PointCloud or a Scene (meshes merged, node transforms
    applied, in the scene graph's node order)."""
    import trimesh

    notes: list[str] = []
    if isinstance(obj, trimesh.Trimesh):
        return np.asarray(obj.vertices, np.float64), np.asarray(obj.faces, np.int64).reshape(-1, 3), notes
    if isinstance(obj, trimesh.PointCloud):
        return np.asarray(obj.vertices, np.float64), np.zeros((0, 3), np.int64), notes
    if not isinstance(obj, trimesh.Scene):
        raise ValueError(f"{what}: holds a {type(obj).__name__}, not a triangle mesh")
    vs, fs, n, skipped, mirrored = [], [], 0, [], 0
    for node in obj.graph.nodes_geometry:
        transform, name = obj.graph[node]
        geom = obj.geometry[name]
        if not isinstance(geom, trimesh.Trimesh):
            skipped.append(f"{type(geom).__name__} {name!r}")
            continue
        v = np.asarray(geom.vertices, np.float64) @ transform[:3, :3].T + transform[:3, 3]
        f = np.asarray(geom.faces, np.int64).reshape(-1, 3)
        if np.linalg.det(transform[:3, :3]) < 0:
            # A mirroring node turns the triangles inside out; flip them so normals still point out.
            f = f[:, ::-1]
            mirrored += 1
        vs.append(v)
        fs.append(f + n)
        n += len(v)
    if skipped:
        notes.append(f"ignored non-mesh scene geometry: {', '.join(skipped)}")
    if not vs:
        clouds = [g for g in obj.geometry.values() if isinstance(g, trimesh.PointCloud)]
        if clouds:
            return np.asarray(clouds[0].vertices, np.float64), np.zeros((0, 3), np.int64), notes
        raise ValueError(f"{what}: contains no mesh geometry: not a mesh file, or an empty one")
    if len(vs) > 1:
        notes.append(f"merged {len(vs)} scene meshes with their node transforms")
    if mirrored:
        notes.append(f"{mirrored} mirrored scene nodes: their triangles' winding flipped")
    return np.concatenate(vs), np.concatenate(fs), notes


def load_mesh(source) -> LoadedMesh:
    """Read a character mesh in its own frame and units; the file is only read, never written.

    Parameters
    ----------
    source : str or Path of an OBJ, PLY, STL, OFF, GLB, GLTF or VRM file, or a ``trimesh.Trimesh`` /
        ``trimesh.Scene``. A scene's meshes are merged with their node transforms applied; a
        rigged (skinned) or Draco / meshopt-compressed glTF is read by
        :func:`zptlib.io.gltf_rig.read_mesh`, a rigged one in its bind pose (an exporter's armature
        transform applied, the skinned mesh node's ignored); animations, materials and textures are
        ignored. When the extension and the content
        disagree (a PLY saved as ``.stl``) the content-sniffed format is read and a note says so.

    Returns
    -------
    LoadedMesh with ``vertices (V, 3) float64`` in the file's vertex order (OBJ exactly; other
    formats as trimesh reads them with ``process=False``: no merging, no reordering) and
    ``faces (F, 3) int64``. Unused vertices are kept (and counted in the notes).

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        An empty file, an unsupported extension, content that is not a mesh, a point cloud, NaN or
        infinite coordinates, fewer than 4 vertices, or a degenerate (flat or zero-area) mesh.
    """
    import trimesh

    if isinstance(source, (trimesh.Trimesh, trimesh.Scene, trimesh.PointCloud)):
        what = f"in-memory {type(source).__name__}"
        v, f, notes = _from_trimesh(source, what)
        check_geometry(v, f, what)
        return LoadedMesh(v.copy(), f.copy(), None, "trimesh", _unused_note(v, f) + notes)
    if not isinstance(source, (str, Path)):
        raise ValueError(f"expected a path or a trimesh object, got {type(source).__name__}")
    path = Path(source)
    if not path.exists():
        raise FileNotFoundError(f"mesh file not found: {path}")
    if path.is_dir():
        raise ValueError(f"{path}: is a directory, not a mesh file")
    ext = path.suffix.lower().lstrip(".")
    if ext not in SUPPORTED_FORMATS:
        raise ValueError(
            f"{path}: unsupported mesh format {path.suffix!r}; supported: "
            + ", ".join(f".{e}" for e in SUPPORTED_FORMATS)
        )
    if path.stat().st_size == 0:
        raise ValueError(f"{path}: the file is empty (0 bytes)")
    notes: list[str] = []
    fmt = ext
    sniffed = _sniff(path)
    if sniffed is not None and sniffed != ext and not (ext == "vrm" and sniffed == "glb"):
        fmt = sniffed
        notes.append(f"content is {sniffed.upper()} although the extension is .{ext}: read as {sniffed}")
    if fmt == "vrm":
        fmt = "glb"  # a VRM avatar is a GLB
    convention = ("+y", "+z") if fmt in ("glb", "gltf") else None
    if fmt == "obj":
        v, f, extra = _parse_obj(path)
    elif fmt in ("glb", "gltf") and _needs_rig_reader(path):
        from zptlib.io.gltf_rig import GltfError, read_mesh

        try:
            g = read_mesh(path)
        except GltfError as exc:
            raise ValueError(str(exc)) from exc
        v, f, extra = g.vertices, g.faces, list(g.notes)
        convention = ("+y", g.forward)
    else:
        try:
            with open(path, "rb") as fh:
                loaded = trimesh.load(
                    fh,
                    file_type=fmt,
                    process=False,
                    resolver=trimesh.resolvers.FilePathResolver(str(path)),
                )
        except Exception as exc:  # trimesh raises anything from KeyError to struct.error on junk
            if fmt == "gltf" and isinstance(exc, FileNotFoundError):
                raise ValueError(
                    f"{path}: the GLTF refers to {exc.args[0] if exc.args else 'a file'!s}, which is missing "
                    "beside it (copy its .bin and textures along, or export a single .glb)"
                ) from exc
            raise ValueError(f"{path}: could not be read as {fmt.upper()}, not a mesh file? ({exc})") from exc
        v, f, extra = _from_trimesh(loaded, str(path))
    check_geometry(v, f, str(path))
    return LoadedMesh(v, f, path, fmt, notes + extra + _unused_note(v, f), convention)


def _unused_note(vertices: np.ndarray, faces: np.ndarray) -> list[str]:
    unused = len(vertices) - len(np.unique(faces))
    return [f"{unused} vertices are used by no face (kept, to keep the vertex order)"] if unused else []


# --------------------------------------------------------------------------------------------------
# Canonical frame
# --------------------------------------------------------------------------------------------------


def parse_axis(name: str, arg: str) -> tuple[int, float]:
    if not isinstance(name, str) or name.lower() not in AXES:
        raise ValueError(f"{arg} must be 'auto' or one of {AXES}, got {name!r}")
    name = name.lower()
    return "xyz".index(name[1]), 1.0 if name[0] == "+" else -1.0


def axis_name(axis: int, sign: float) -> str:
    return ("+" if sign > 0 else "-") + "xyz"[axis]


def surface_samples(vertices: np.ndarray, faces: np.ndarray, n: int = N_SAMPLES, seed: int = 0) -> np.ndarray:
    """Area-weighted surface samples ``(n, 3)`` drawn with ``seed``: the cues weigh surface, not
    vertex density (a finely meshed head must not outvote the feet)."""
    # Areas at unit size: scale-safe, see check_geometry.
    area = face_areas(vertices / float(np.ptp(vertices, axis=0).max()), faces)
    rng = np.random.default_rng(seed)
    cdf = np.cumsum(area)
    idx = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), len(faces) - 1)
    r = rng.random((n, 2))
    flip = r.sum(1) > 1
    r[flip] = 1 - r[flip]
    t = vertices[faces[idx]]
    return t[:, 0] + r[:, :1] * (t[:, 1] - t[:, 0]) + r[:, 1:] * (t[:, 2] - t[:, 0])


def asymmetry(p: np.ndarray, axis: int) -> float:
    """Total-variation distance in [0, 1] between the samples' 3-D histogram and its reflection
    along ``axis`` about the median (robust to a prop held in one hand, unlike the bbox centre)."""
    lo, hi = p.min(0), p.max(0)
    ranges = [(lo[k], hi[k]) if hi[k] > lo[k] else (lo[k] - 1, hi[k] + 1) for k in range(3)]
    c = float(np.median(p[:, axis]))
    h = max(c - lo[axis], hi[axis] - c, 1e-300)
    ranges[axis] = (c - h, c + h)
    hist, _ = np.histogramdd(p, bins=SYMMETRY_BINS, range=ranges)
    hist /= hist.sum()
    return 0.5 * float(np.abs(hist - np.flip(hist, axis)).sum())


def mirror_asymmetry(vertices, faces) -> np.ndarray:
    """How far the surface is from mirror-symmetric about each file axis.

    Parameters
    ----------
    vertices : (V, 3) float, any frame and units; faces : (F, 3) int.

    Returns
    -------
    (3,) float64 in [0, 1] for x, y, z (:func:`asymmetry` of area-weighted surface samples): a
    character's left-right axis is its lowest (0.07 to 0.28 on the real suite), its up and forward
    axes much higher.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    check_geometry(v, f, "mesh")
    p = surface_samples(v, f.astype(np.int64))
    return np.array([asymmetry(p, k) for k in range(3)])


def _band(p: np.ndarray, axis: int, sign: float, lo: float, hi: float) -> np.ndarray:
    """Samples between fractions ``lo`` and ``hi`` of the extent along ``sign * axis``, from the bottom."""
    y = sign * p[:, axis]
    y0, ext = y.min(), np.ptp(y)
    return p[(y >= y0 + lo * ext) & (y <= y0 + hi * ext)]


def _feet_count(p: np.ndarray, up: int, sign: float, lr: int, fw: int) -> int:
    """Separate patches (each over :data:`FEET_MIN_SHARE` of the band) in the :data:`FEET_BAND` end
    slab along ``sign * up``, projected on the floor plane and joined on a grid of
    :data:`FEET_CELL` of the height: two feet standing apart are two, a head (or a skirt, a
    pedestal) is one."""
    from scipy import ndimage

    q = _band(p, up, sign, 0.0, FEET_BAND)[:, [lr, fw]]
    if len(q) < 10:
        return 0
    cell = FEET_CELL * float(np.ptp(p[:, up]))
    ij = ((q - q.min(0)) / cell).astype(np.int64)
    grid = np.zeros(tuple(ij.max(0) + 1), dtype=bool)
    grid[ij[:, 0], ij[:, 1]] = True
    lab, n = ndimage.label(grid, structure=np.ones((3, 3), dtype=bool))
    counts = np.bincount(lab[ij[:, 0], ij[:, 1]], minlength=n + 1)[1:]
    return int((counts >= FEET_MIN_SHARE * len(q)).sum())


@dataclass(frozen=True)
class UpSignVote:
    """The three cues of the up sign (:func:`_up_sign`), each > 0 for the ``+up`` end at the top.

    Attributes
    ----------
    feet : +1 when the low end has two or more separate feet and the high end one patch, -1 the other
        way round, 0 when both ends look alike.
    soles : log ratio of the surface within :data:`SOLE_BAND` of the low end to that of the high end
        (flat soles on the ground against a rounded head), clipped to +-:data:`SOLE_CLIP`.
    spread : log ratio of the left-right spread of the low end band to the high one's (feet set
        apart against one head), clipped to +-:data:`SPREAD_CLIP`.
    """

    feet: float
    soles: float
    spread: float

    @property
    def total(self) -> float:
        return self.feet + self.soles + self.spread


def _up_sign(p: np.ndarray, up: int, lr: int) -> tuple[float, UpSignVote]:
    """(+1 or -1, the vote): which end of ``up`` is the bottom, by three cues that fail in different
    characters -- two separate feet (a chibi's head is wider than its feet), flat soles (a robot's
    base is one block) and the feet's spread (a blocky head is flat too)."""
    fw = 3 - up - lr
    feet = float(np.sign(
        min(_feet_count(p, up, 1.0, lr, fw), 2) - min(_feet_count(p, up, -1.0, lr, fw), 2)
    ))  # fmt: skip
    y = p[:, up]
    ext = max(float(np.ptp(y)), 1e-300)
    eps = 1.0 / len(p)
    low = float(np.mean(y <= y.min() + SOLE_BAND * ext)) + eps
    high = float(np.mean(y >= y.max() - SOLE_BAND * ext)) + eps
    soles = float(np.clip(np.log(low / high), -SOLE_CLIP, SOLE_CLIP))
    s_low = _band(p, up, 1.0, 0.0, BAND)[:, lr].std() + 1e-300
    s_high = _band(p, up, -1.0, 0.0, BAND)[:, lr].std() + 1e-300
    spread = float(np.clip(np.log(s_low / s_high), -SPREAD_CLIP, SPREAD_CLIP))
    vote = UpSignVote(feet, soles, spread)
    return (1.0 if vote.total >= 0 else -1.0), vote


def _forward_sign(p: np.ndarray, up: int, up_sign: float, fwd: int) -> tuple[float, float]:
    """(+1 or -1, score): toes stick out in front of the shins and of the body's centroid; score is
    that offset as a fraction of the depth."""
    feet = _band(p, up, up_sign, 0.0, BAND)[:, fwd].mean()
    shins = _band(p, up, up_sign, 0.10, 0.20)
    shins = shins[:, fwd].mean() if len(shins) else p[:, fwd].mean()
    depth = max(float(np.ptp(p[:, fwd])), 1e-300)
    score = 0.5 * ((feet - shins) + (feet - p[:, fwd].mean())) / depth
    return (1.0 if score >= 0 else -1.0), abs(float(score))


def _units(h: float) -> tuple[float, str, str, list[str]]:
    """(metres per unit, unit, reason, notes) for a height of ``h`` file units.

    Rule: every unit of :data:`UNIT_RANGES` whose height range holds ``h`` is a candidate; the one
    giving a height nearest 1.7 m (in ratio) wins. The ranges overlap only between 200 and 400,
    where centimetres (2 to 4 m) always beat millimetres (0.2 to 0.4 m); a note records it."""
    cands = [(u, s) for u, (s, lo, hi) in UNIT_RANGES.items() if lo <= h <= hi]
    if not cands:
        s = DEFAULT_HEIGHT / h
        return (
            s,
            "rescaled",
            f"height {h:.4g} fits no unit",
            [
                f"height {h:.4g} file units is no plausible character height in m, cm or mm: "
                f"rescaled to {DEFAULT_HEIGHT} m (pass units= or --units to override)"
            ],
        )
    unit, s = min(cands, key=lambda c: abs(np.log(h * c[1] / DEFAULT_HEIGHT)))
    notes = []
    if len(cands) > 1:
        others = ", ".join(f"{u} ({h * s2:.3g} m)" for u, s2 in cands if u != unit)
        notes.append(f"height {h:.4g} is ambiguous: read as {unit} ({h * s:.3g} m) rather than {others}")
    return s, unit, f"height {h:.4g} read as {unit}", notes


def to_canonical(vertices, faces, *, up="auto", forward="auto", units="auto") -> CanonicalMesh:
    """Rotate, scale and move a character into the canonical frame (see :mod:`zptlib.core.frame`).

    Parameters
    ----------
    vertices : (V, 3) float, the file's frame and units (e.g. :attr:`LoadedMesh.vertices`).
    faces : (F, 3) int triangles.
    up : ``"auto"`` (detected, see the module docstring) or the file axis pointing up, one of
        :data:`AXES` (``"+z"`` for Blender-style Z-up files). Override it when the notes report
        an ambiguous detection or the result is wrong.
    forward : ``"auto"`` or the file axis the character faces (e.g. ``"-y"`` for Blender's front
        view); must differ from ``up``'s axis.
    units : ``"auto"`` or metres per file unit (``0.01`` for centimetres). Auto reads the height
        (extent along up) as metres for 0.2 to 4, centimetres for 20 to 400, millimetres for 200
        to 4000, preferring the unit giving a height closest to 1.7 m where the ranges overlap
        (so 200 to 400 is centimetres); any other height is rescaled to 1.7 m with a note.

    Returns
    -------
    CanonicalMesh: vertices (V, 3) float64 in metres, Y up, facing +Z, left hand +X, feet on
    y = 0 and bounding-box centre on x = z = 0; its ``normalisation`` inverts the transform.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    check_geometry(v, f, "mesh")
    f = f.astype(np.int64)
    notes: list[str] = []
    ext = np.ptp(v, axis=0)
    p = surface_samples(v, f)
    up_ax = fw_ax = None
    up_sign = fw_sign = None
    if up != "auto":
        up_ax, up_sign = parse_axis(up, "up")
    if forward != "auto":
        fw_ax, fw_sign = parse_axis(forward, "forward")
    if up_ax is not None and up_ax == fw_ax:
        raise ValueError(f"up {up!r} and forward {forward!r} lie on the same axis")

    if up_ax is None:
        if fw_ax is None:
            order = np.argsort(ext, kind="stable")
            fw_ax = int(order[0])
            if ext[order[0]] > 0.75 * ext[order[1]]:
                notes.append(
                    f"front-back axis ({'xyz'[fw_ax]}) is only slightly thinner than the next "
                    f"({ext[order[0]]:.3g} vs {ext[order[1]]:.3g}): detection may be wrong"
                )
        a, b = [k for k in range(3) if k != fw_ax]
        asym = {a: asymmetry(p, a), b: asymmetry(p, b)}
        lr = min(asym, key=asym.get)
        up_ax = a if lr == b else b
        if asym[up_ax] < NO_STRUCTURE:
            # Neither axis has a top unlike its bottom (a box, a capsule): not biped-like, so
            # the symmetry test says nothing and the longer axis is the better guess for up.
            up_ax = a if ext[a] >= ext[b] else b
            notes.append(
                f"no top-bottom structure found (asymmetry {max(asym.values()):.3f}): up axis "
                f"uncertain, the longer axis ({'xyz'[up_ax]}) taken; pass up= to override"
            )
        elif asym[lr] > 0.5 * asym[up_ax]:
            notes.append(
                f"left-right symmetry test nearly ties ({'xyz'[lr]}: {asym[lr]:.3f} vs "
                f"{'xyz'[up_ax]}: {asym[up_ax]:.3f}): up axis uncertain, pass up= to override"
            )
    elif fw_ax is None:
        a, b = [k for k in range(3) if k != up_ax]
        fw_ax = a if ext[a] <= ext[b] else b
        other = b if fw_ax == a else a
        if ext[fw_ax] > 0.75 * ext[other]:
            notes.append(
                f"front-back axis ({'xyz'[fw_ax]}) is only slightly thinner than left-right: "
                "detection may be wrong, pass forward= to override"
            )
    lr = 3 - up_ax - fw_ax
    if up_sign is None:
        up_sign, vote = _up_sign(p, up_ax, lr)
        if abs(vote.total) < UP_SIGN_MARGIN:
            notes.append(
                f"up sign uncertain (feet {vote.feet:+.0f}, soles {vote.soles:+.2f}, spread {vote.spread:+.2f}): "
                "pass up= to override"
            )
    if fw_sign is None:
        fw_sign, score = _forward_sign(p, up_ax, up_sign, fw_ax)
        if score < 0.05:
            notes.append(
                f"forward sign uncertain (toe offset {score:.3f} of the depth): pass forward= to override"
            )

    up_dir = np.zeros(3)
    up_dir[up_ax] = up_sign
    fw_dir = np.zeros(3)
    fw_dir[fw_ax] = fw_sign
    rot = np.stack([np.cross(up_dir, fw_dir), up_dir, fw_dir])

    h = float(ext[up_ax])
    if units == "auto":
        scale, unit, reason, unit_notes = _units(h)
        notes += unit_notes
    else:
        try:
            scale = float(units)
        except (TypeError, ValueError):
            raise ValueError(
                f"units must be 'auto' or metres per file unit (a number), got {units!r}"
            ) from None
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"units must be a positive finite number of metres per file unit, got {units!r}")
        unit, reason = "given", f"units={scale:g} m per file unit given"

    q = scale * (v @ rot.T)
    lo, hi = q.min(0), q.max(0)
    t = np.array([-(lo[0] + hi[0]) / 2, -lo[1], -(lo[2] + hi[2]) / 2])
    norm = Normalisation(scale, rot, t, axis_name(up_ax, up_sign), axis_name(fw_ax, fw_sign), unit, reason)
    notes.insert(0, f"up {norm.up}, forward {norm.forward}, {reason}")
    far = float(np.abs(v).max())
    step = float(np.spacing(np.float32(far)))
    if step > FAR_STEP * float(ext.max()):
        # Results are exact in the canonical frame, but written back in the file's frame as float32.
        notes.append(
            f"the mesh lies {far:.3g} file units from the origin, {far / ext.max():.0f} times its size: the "
            f"float32 outputs (GLB, frames) round its posed vertices to steps of {step:.2g}; move it near "
            "the origin for exact output"
        )
    return CanonicalMesh(q + t, f, norm, notes)


# --------------------------------------------------------------------------------------------------
# Fitting copy
# --------------------------------------------------------------------------------------------------


def _non_manifold_edges(faces: np.ndarray) -> int:
    """Number of undirected edges shared by more than two of the ``(F, 3)`` faces."""
    if len(faces) == 0:
        return 0
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    key = e[:, 0] * (int(faces.max()) + 1) + e[:, 1]
    return int((np.unique(key, return_counts=True)[1] > 2).sum())


def prepare_for_fit(vertices, faces, max_faces: int = 200_000, *, weld_tol: float | None = None) -> FitMesh:
    """The mesh the fitting works on: duplicate vertices welded, decimated when too large.

    Parameters
    ----------
    vertices : (V, 3) float, usually :attr:`CanonicalMesh.vertices`.
    faces : (F, 3) int.
    max_faces : welded meshes with more faces are decimated (``fast_simplification``) below it.
    weld_tol : vertices closer than this (mesh units) are welded; default ``1e-6`` of the
        bounding-box diagonal, which merges the copies that UV seams, hard edges and STL files
        make without merging distinct vertices.

    Returns
    -------
    FitMesh: ``vertices (W, 3)``, ``faces (G, 3)``, ``vertex_map (V,) int64`` from every original
    vertex to its fit vertex (use :meth:`FitMesh.scatter`), ``weld_map (V,)`` before decimation,
    and the full-resolution original (kept for the output). Faces that welding collapses (two
    corners on one point) are dropped; small disconnected pieces (buttons, eyes) are kept and
    counted in the notes.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    check_geometry(v, f, "mesh")
    f = f.astype(np.int64)
    if max_faces < 4:
        raise ValueError(f"max_faces must be at least 4, got {max_faces}")
    notes: list[str] = []
    tol = weld_tol if weld_tol is not None else 1e-6 * float(np.linalg.norm(np.ptp(v, axis=0)))
    n_weld, weld = meshlib.weld_index(v, tol)
    # The first vertex of each welded group keeps its exact position, so a group of one (most
    # vertices) scatters back bit for bit.
    first = np.full(n_weld, len(v), dtype=np.int64)
    np.minimum.at(first, weld, np.arange(len(v)))
    wv = v[first]
    wf = weld[f]
    keep = (wf[:, 0] != wf[:, 1]) & (wf[:, 1] != wf[:, 2]) & (wf[:, 2] != wf[:, 0])
    if n_weld < len(v):
        notes.append(f"welded {len(v)} vertices into {n_weld} (tolerance {tol:.2g})")
    if not keep.all():
        notes.append(f"dropped {int((~keep).sum())} faces collapsed by welding")
        wf = wf[keep]
    n_nm = _non_manifold_edges(wf)
    if n_nm:
        # Occupancy comes from generalised winding numbers, which need no manifold surface.
        notes.append(f"{n_nm} non-manifold edges (shared by more than two faces): kept as they are")
    n_comp, label = meshlib.connected_components(wf, n_weld)
    size = np.bincount(label, minlength=n_comp)
    small = int((size < 0.01 * n_weld).sum())
    if n_comp > 1:
        notes.append(f"{n_comp} disconnected pieces ({small} small, under 1 % of the vertices): all kept")

    vertex_map = weld.copy()
    fv, ff, decimated = wv, wf, False
    if len(wf) > max_faces:
        import fast_simplification

        # Aim a little under the limit: the simplifier stops near, not exactly at, its target.
        target = 1.0 - 0.95 * max_faces / len(wf)
        _, _, collapses = fast_simplification.simplify(wv, wf, target_reduction=target, return_collapses=True)
        fv, ff, mapping = fast_simplification.replay_simplification(wv, wf.astype(np.int32), collapses)
        fv = np.asarray(fv, dtype=np.float64)
        ff = np.asarray(ff, dtype=np.int64)
        vertex_map = np.asarray(mapping, dtype=np.int64)[weld]
        decimated = True
        notes.append(
            f"decimated {len(wf)} faces to {len(ff)} for the fit (the full mesh is kept for the output)"
        )
        if len(ff) > max_faces:
            raise ValueError(f"decimation left {len(ff)} faces, over max_faces={max_faces}")
    return FitMesh(fv, ff, vertex_map, weld, v, f, decimated, n_comp, notes)


#: The shipped example character: a test-only mannequin, Z up, facing -Y, in cm (benchmarks/make_examples.py).
EXAMPLE_MESH = Path(__file__).resolve().parents[1] / "data" / "examples" / "mannequin.obj"
