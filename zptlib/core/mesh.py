"""Triangle-mesh helpers, one home for each: validation, height, edges, adjacency, smoothing,
normals, components and subdivision.

Every other module (the library, the data generators, the metrics) calls these, so that "the
height of a mesh" or "the edges of a mesh" means one thing in the whole kit. All functions are
pure numpy / scipy on ``(V, 3)`` vertex and ``(F, 3)`` face arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from zptlib.core.frame import UP

#: Index of the up axis in the canonical frame (Y).
UP_AXIS: int = int(np.argmax(np.abs(UP)))

__all__ = [
    "UP_AXIS",
    "validate_mesh",
    "as_mesh",
    "height",
    "heights",
    "unique_edges",
    "vertex_adjacency",
    "laplacian_smooth",
    "one_ring_average",
    "smoothing_rounds",
    "MAX_SMOOTHING_ROUNDS",
    "vertex_normals",
    "connected_components",
    "compact",
    "remove_small_components",
    "largest_component",
    "boundary_loops",
    "subdivide",
]


# --------------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------------


def validate_mesh(vertices, faces, *, what: str = "mesh") -> None:
    """Raise ``ValueError`` naming the problem if a triangle mesh is unusable.

    Parameters
    ----------
    vertices : (V, 3) float array.
    faces : (F, 3) int array.
    what : name used in the error message.
    """
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[-1] != 3:
        raise ValueError(f"{what}: vertices must have shape (V, 3), got {v.shape}")
    if len(v) == 0:
        raise ValueError(f"{what}: the mesh is empty (no vertices)")
    if not np.isfinite(v).all():
        raise ValueError(f"{what}: vertices contain NaN or infinite values")
    if f.ndim != 2 or f.shape[-1] != 3:
        raise ValueError(f"{what}: faces must have shape (F, 3) (triangles), got {f.shape}")
    if len(f) == 0:
        raise ValueError(f"{what}: the mesh has no faces")
    if not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"{what}: faces must be integer indices, got {f.dtype}")
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"{what}: face indices out of range [0, {len(v)})")


def as_mesh(mesh: Any, *, what: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (V, 3) float64, faces (F, 3) int)`` of a Character, a ``(vertices, faces)``
    pair or any object with ``.vertices`` and ``.faces`` (a ``trimesh.Trimesh``), validated."""
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        v, f = mesh.vertices, mesh.faces
    elif isinstance(mesh, (tuple, list)) and len(mesh) == 2:
        v, f = mesh
    else:
        raise ValueError(
            f"expected a Character, a (vertices, faces) pair or a mesh object, got {type(mesh).__name__}"
        )
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f)
    validate_mesh(v, f, what=what)
    return v, f


# --------------------------------------------------------------------------------------------------
# Height
# --------------------------------------------------------------------------------------------------


def height(vertices, *, strict: bool = True) -> float:
    """Extent of one mesh along the up axis (Y), in the mesh's units.

    .. math:: h = \\max_v V_{v,y} - \\min_v V_{v,y}

    Parameters
    ----------
    vertices : (V, 3) float, canonical frame.
    strict : raise ``ValueError`` for a mesh with no extent along Y (a flat mesh, or one that is
        not Y-up); with ``strict=False`` such a mesh gives 0.

    Returns
    -------
    float.
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[-1] != 3 or len(v) == 0:
        raise ValueError(f"vertices must have shape (V, 3) with V >= 1, got {v.shape}")
    h = float(v[:, UP_AXIS].max() - v[:, UP_AXIS].min())
    if strict and not h > 0:
        raise ValueError("mesh has zero height along Y: is it in the canonical frame (Y up)?")
    return h


def heights(vertices) -> np.ndarray:
    """Height of each mesh of a batch: ``(V, 3)`` or ``(B, V, 3)`` -> ``(B,) float64``
    (``B = 1`` for one mesh). The batched form of :func:`height`, used by the metrics."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim == 2:
        v = v[None]
    if v.ndim != 3 or v.shape[-1] != 3 or v.shape[1] == 0:
        raise ValueError(f"vertices must have shape (V, 3) or (B, V, 3), got {v.shape}")
    y = v[..., UP_AXIS]
    return y.max(axis=1) - y.min(axis=1)


# --------------------------------------------------------------------------------------------------
# Edges and adjacency
# --------------------------------------------------------------------------------------------------


def unique_edges(faces_or_edges: Any, num_vertices: int | None = None) -> np.ndarray:
    """Unique undirected edges of a mesh.

    Parameters
    ----------
    faces_or_edges : (F, 3) int64 faces, (F, k) int64 polygons (k >= 3) or (E, 2) int64 edges
        A 2-column array is read as an edge list; otherwise each row is a polygon whose
        consecutive corners (and last-to-first) form its edges.
    num_vertices : int, optional
        If given, indices must lie in ``[0, num_vertices)``.

    Returns
    -------
    (E, 2) int64 ndarray
        Sorted rows ``(i, j)`` with ``i < j``, each undirected edge once. Self-loops (from
        degenerate faces that repeat a vertex) are dropped: they are not edges.

    Raises
    ------
    ValueError
        Not 2-D, fewer than 2 columns, empty, non-integer, negative or out-of-range indices, or
        no edge left after dropping self-loops.
    """
    f = (
        faces_or_edges.detach().cpu().numpy()
        if hasattr(faces_or_edges, "detach")
        else np.asarray(faces_or_edges)
    )
    if f.dtype == bool or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces_or_edges must be an integer array, got dtype {f.dtype}")
    f = f.astype(np.int64, copy=False)
    if f.ndim != 2 or f.shape[1] < 2:
        raise ValueError(f"faces_or_edges must have shape (F, 3), (F, k>=3) or (E, 2), got {tuple(f.shape)}")
    if f.shape[0] == 0:
        raise ValueError("faces_or_edges is empty")
    if f.min() < 0:
        raise ValueError(f"faces_or_edges has negative vertex index {int(f.min())}")
    if num_vertices is not None and f.max() >= num_vertices:
        raise ValueError(
            f"faces_or_edges indexes vertex {int(f.max())} but the mesh has {num_vertices} vertices"
        )
    if f.shape[1] == 2:
        e = f
    else:
        e = np.stack([f, np.roll(f, -1, axis=1)], axis=-1).reshape(-1, 2)
    e = np.sort(e, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    if e.shape[0] == 0:
        raise ValueError("faces_or_edges yields no edge between distinct vertices")
    return np.unique(e, axis=0)


def vertex_adjacency(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Symmetric 0/1 vertex adjacency ``(V, V)`` float64 of a triangle mesh (an edge shared by
    two faces counts once; no self-loops)."""
    f = np.asarray(faces, dtype=np.int64)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    a = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n_vertices, n_vertices)).tocsr()
    a.data[:] = 1.0
    return a


# --------------------------------------------------------------------------------------------------
# Smoothing
# --------------------------------------------------------------------------------------------------


def laplacian_smooth(
    x: np.ndarray,
    adjacency: sp.csr_matrix,
    iterations: int,
    lam: float = 0.5,
    fixed: np.ndarray | None = None,
) -> np.ndarray:
    """Uniform ("umbrella") Laplacian smoothing of per-vertex values, ``iterations`` times:

    ``x_i <- (1 - lam) x_i + lam mean_{j in N(i)} x_j``

    Vertices without neighbours and the ``fixed`` rows keep their values; values never mix across
    disconnected components.

    Parameters
    ----------
    x : (V, C) float per-vertex values (positions, normals, skinning weights ...).
    adjacency : (V, V) 0/1 adjacency (:func:`vertex_adjacency`).
    iterations : rounds (0 returns a copy of ``x``).
    lam : step in [0, 1].
    fixed : optional (V,) bool mask or index array of rows that stay.

    Returns
    -------
    (V, C) float64 (after the first round; a copy of ``x`` for 0 rounds).
    """
    x = np.array(x, dtype=None if np.issubdtype(np.asarray(x).dtype, np.floating) else np.float64)
    deg = np.asarray(adjacency.sum(axis=1)).ravel()
    inv = 1.0 / np.maximum(deg, 1)
    isolated = deg == 0
    for _ in range(iterations):
        new = (1 - lam) * x + lam * ((adjacency @ x) * inv[:, None])
        new[isolated] = x[isolated]
        if fixed is not None:
            new[fixed] = x[fixed]
        x = new
    return x


def one_ring_average(values: np.ndarray, faces: np.ndarray, iterations: int) -> np.ndarray:
    """Average per-vertex values over each vertex's one-ring (itself included), ``iterations`` times.

    ``v <- D^-1 (A + I) v`` with ``A`` the vertex adjacency of ``faces`` and ``D`` its row sums;
    disconnected components never mix.

    Parameters
    ----------
    values : (V, K) float per-vertex values (part probabilities).
    faces : (F, 3) int triangles.
    iterations : rounds of averaging (0 returns ``values`` unchanged).

    Returns
    -------
    (V, K) float64.
    """
    v = np.asarray(values, dtype=np.float64)
    if iterations <= 0:
        return v
    n = len(v)
    a = vertex_adjacency(faces, n) + sp.identity(n, format="csr")
    w = sp.diags(1.0 / np.asarray(a.sum(1)).ravel()) @ a
    for _ in range(iterations):
        v = w @ v
    return v


# --------------------------------------------------------------------------------------------------
# Normals, components, subdivision
# --------------------------------------------------------------------------------------------------


def weld_index(vertices: np.ndarray, tol: float = 1e-6) -> tuple[int, np.ndarray]:
    """Vertices at the same place (within ``tol``, in the mesh's units) as one: ``(count, (V,) int64)``,
    the index of each vertex's welded vertex.

    Real meshes split vertices along UV seams and hard edges (flat shading), which cuts the vertex
    graph into pieces that smoothing and component counts would treat as separate.
    """
    v = np.asarray(vertices, dtype=np.float64)
    if len(v) == 0:
        return 0, np.zeros(0, dtype=np.int64)
    key = np.round(v / max(tol, 1e-12)).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1).astype(np.int64)
    return int(inv.max()) + 1, inv


def component_vote(labels: np.ndarray, component: np.ndarray, min_share: float) -> np.ndarray:
    """Give every vertex of a connected component the component's majority label, where that
    label already holds at least ``min_share`` of the component's vertices.

    A rigid piece of a robot or a separate accessory (skinned to one bone) is one part; a
    component that spans parts (a body, a shirt) has no dominant label and is left as it is.

    Parameters
    ----------
    labels : (V,) int per-vertex labels.
    component : (V,) int component index of each vertex.
    min_share : in (0, 1]; above 1 nothing changes.

    Returns
    -------
    (V,) int64 labels.
    """
    labels = np.asarray(labels, dtype=np.int64)
    component = np.asarray(component, dtype=np.int64)
    if labels.shape != component.shape:
        raise ValueError(f"labels {labels.shape} and component {component.shape} differ in shape")
    if len(labels) == 0:
        return labels.copy()
    k = int(labels.max()) + 1
    counts = np.zeros((int(component.max()) + 1, k), dtype=np.int64)
    np.add.at(counts, (component, labels), 1)
    top = counts.argmax(1)
    share = counts.max(1) / np.maximum(counts.sum(1), 1)
    vote = share[component] >= min_share
    return np.where(vote, top[component], labels)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals ``(V, 3)`` (zero-area neighbourhoods give 0)."""
    v = np.asarray(vertices)
    f = np.asarray(faces)
    n = np.zeros_like(v)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # length = 2 x area
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def connected_components(faces: np.ndarray, n_vertices: int) -> tuple[int, np.ndarray]:
    """Connected components of the vertex graph: ``(count, (V,) int64 label)``.

    Unreferenced vertices count as components of their own."""
    from scipy.sparse.csgraph import connected_components as cc

    n, lab = cc(vertex_adjacency(faces, n_vertices), directed=False)
    return int(n), lab.astype(np.int64)


def compact(vertices: np.ndarray, faces: np.ndarray, *extra: np.ndarray):
    """Drop unreferenced vertices (and the matching rows of ``extra`` per-vertex arrays):
    ``(vertices, faces, *extra)`` re-indexed."""
    used = np.unique(faces)
    remap = -np.ones(len(vertices), dtype=np.int64)
    remap[used] = np.arange(len(used))
    out = [vertices[used], remap[faces]]
    out += [e[used] for e in extra]
    return tuple(out)


def remove_small_components(vertices: np.ndarray, faces: np.ndarray, min_vertices: int = 30):
    """Remove connected components with fewer than ``min_vertices`` vertices (marching-cubes
    crumbs); returns ``(vertices, faces)``."""
    n, lab = connected_components(faces, len(vertices))
    if n == 1:
        return vertices, faces
    size = np.bincount(lab, minlength=n)
    keep_face = size[lab[faces[:, 0]]] >= min_vertices
    if not keep_face.any():
        return vertices, faces
    return compact(vertices, faces[keep_face])


def largest_component(faces: np.ndarray) -> np.ndarray:
    """Faces ``(F', 3)`` of the largest edge-connected component."""
    import igl

    _, comp = igl.facet_components(np.ascontiguousarray(faces))
    return faces[comp == np.bincount(comp).argmax()]


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Vertex loops (int64 arrays) of the boundary edges of an open mesh."""
    import igl

    return [np.asarray(loop, dtype=np.int64) for loop in igl.boundary_loop_all(np.ascontiguousarray(faces))]


def subdivide(faces: np.ndarray, n_vertices: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """Midpoint subdivision (each triangle into four).

    Returns
    -------
    S : (V + E, V) sparse interpolation matrix (new vertices = ``S @ vertices``).
    faces : (4 F, 3) int64 faces of the subdivided mesh.
    """
    f = np.asarray(faces, dtype=np.int64)
    n = int(n_vertices)
    e = unique_edges(f)
    key = {(int(a), int(b)): n + i for i, (a, b) in enumerate(e)}

    def mid(a, b):
        return np.array([key[(min(x, y), max(x, y))] for x, y in zip(a, b)])

    m01, m12, m20 = mid(f[:, 0], f[:, 1]), mid(f[:, 1], f[:, 2]), mid(f[:, 2], f[:, 0])
    nf = np.concatenate(
        [
            np.stack([f[:, 0], m01, m20], 1),
            np.stack([m01, f[:, 1], m12], 1),
            np.stack([m20, m12, f[:, 2]], 1),
            np.stack([m01, m12, m20], 1),
        ]
    )
    rows = np.concatenate([np.arange(n), np.repeat(np.arange(n, n + len(e)), 2)])
    cols = np.concatenate([np.arange(n), e.ravel()])
    vals = np.concatenate([np.ones(n), np.full(2 * len(e), 0.5)])
    S = sp.csr_matrix((vals, (rows, cols)), shape=(n + len(e), n))
    return S, nf


#: Cap on the averaging rounds a radius asks for (a very dense mesh), to bound the cost.
MAX_SMOOTHING_ROUNDS = 200


def smoothing_rounds(vertices: np.ndarray, faces: np.ndarray, radius: float) -> int:
    """One-ring averaging rounds that spread values over about ``radius`` (a length, same units
    as ``vertices``): ``round((radius / l)^2)`` with ``l`` the mean edge length, capped at
    :data:`MAX_SMOOTHING_ROUNDS`.

    ``r`` rounds of averaging diffuse a value over about ``l sqrt(r)`` (a random walk of ``r``
    one-ring steps), so a fixed number of rounds smooths a 500-face low-poly character over whole
    limbs and a 100,000-face one over nothing; a fixed radius does the same on both.
    """
    if radius <= 0 or len(faces) == 0:
        return 0
    e = unique_edges(faces, len(vertices))
    mean_edge = float(np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1).mean())
    if mean_edge <= 0:
        return 0
    return int(min(MAX_SMOOTHING_ROUNDS, round((radius / mean_edge) ** 2)))
