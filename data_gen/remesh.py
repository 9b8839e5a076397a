"""Re-meshing with skinning-weight transfer: new topology, same rig.

Two ways to give a character a connectivity unlike Anny's:

* :func:`decimate` -- quadric edge collapse (``fast_simplification``): same components, fewer
  vertices, new triangles;
* :func:`voxel_remesh` -- the generalised winding number sampled on a grid and contoured at 0.5
  by marching cubes (``skimage``): touching shells fuse into one surface, thin parts (fingers)
  melt into mittens, holes and self-intersections disappear, and the vertex layout is a regular
  grid's. The winding number is exact only where it matters: it is evaluated on grid nodes in a
  narrow band around the surface, and each connected region of far nodes takes the inside/outside
  value of one of its nodes (a far region never crosses the surface), which makes a 1.5 cm grid of
  a T-posed body cost a fraction of a second.

Weights are carried over by :func:`transfer_weights` (closest point on the source surface,
barycentric interpolation of its triangle's weights) and :func:`smooth_weights` (a few Jacobi
steps of the uniform graph Laplacian on the new mesh), so the rig poses the new mesh.
"""

from __future__ import annotations

import numpy as np

from zptlib.core import mesh as meshlib
from zptlib.core.mesh import compact, remove_small_components, validate_mesh


def decimate(vertices: np.ndarray, faces: np.ndarray, target_vertices: int, aggressiveness: float = 7.0):
    """Quadric decimation to about ``target_vertices`` vertices; returns ``(vertices (V', 3) float64,
    faces (F', 3) int64)``. A mesh already at or below the target is returned unchanged."""
    import fast_simplification

    validate_mesh(vertices, faces, what="mesh to decimate")
    if target_vertices < 4:
        raise ValueError(f"target_vertices must be >= 4, got {target_vertices}")
    if len(vertices) <= target_vertices:
        return np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    # A closed triangle mesh has about twice as many faces as vertices.
    reduction = 1.0 - target_vertices / len(vertices)
    v, f = fast_simplification.simplify(
        np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int32),
        target_reduction=float(reduction), agg=aggressiveness,
    )  # fmt: skip
    v, f = compact(v, np.asarray(f, dtype=np.int64))
    return v, f


def voxel_remesh(
    vertices: np.ndarray, faces: np.ndarray, voxel_size: float, seed: int = 0, band: float = 2.0
):
    """Re-mesh a (possibly open, multi-shell, self-intersecting) triangle soup as the zero level
    set of a signed distance on a grid whose sign (inside where the generalised winding number
    exceeds 0.5) is robust to holes and overlapping shells.

    Parameters
    ----------
    vertices : (V, 3) float vertices.
    faces : (F, 3) int faces.
    voxel_size : grid spacing in the mesh's units (metres).
    seed : seed of the surface samples that define the narrow band.
    band : half-width of the exactly evaluated band, in voxels.

    Returns
    -------
    ``(vertices (V', 3) float64, faces (F', 3) int64)``: a closed, manifold-ish surface whose
    components are the separate solids of the input.
    """
    from scipy import ndimage
    import igl
    from skimage.measure import marching_cubes

    from zptlib.core.sampling import face_areas, sample_surface, winding_numbers

    validate_mesh(vertices, faces, what="mesh to re-mesh")
    if not voxel_size > 0:
        raise ValueError(f"voxel_size must be positive, got {voxel_size}")
    v = np.asarray(vertices, dtype=np.float64)
    h = float(voxel_size)
    lo = v.min(0) - 3 * h
    hi = v.max(0) + 3 * h
    shape = np.ceil((hi - lo) / h).astype(int) + 1
    if np.prod(shape) > 8e6:
        raise ValueError(f"voxel grid {tuple(shape)} is too large; use a larger voxel_size")
    # Surface samples about h/2 apart mark the cells they fall in; the band is those cells'
    # corners grown by `band` voxels, so it has no holes a far region could leak through.
    area = face_areas(v, faces).sum()
    n_samples = int(min(400_000, max(20_000, 4.0 * area / h**2)))
    samples = sample_surface(v, faces, n_samples, seed=seed).points(v, faces)
    cell = np.floor((samples - lo) / h).astype(np.int64)
    core = np.zeros(shape, dtype=bool)
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                core[cell[:, 0] + dx, cell[:, 1] + dy, cell[:, 2] + dz] = True
    # The band (the core grown by a ring) keeps far regions from touching each other across the
    # surface. Only core nodes (corners of cells the surface passes through) need the exact
    # signed distance; a ring node shares no cell with the surface, so it takes the sign of the
    # far region next to it.
    near = ndimage.binary_dilation(core, iterations=max(1, int(np.ceil(band - 1))))
    idx = np.argwhere(core)
    pts = lo + h * idx
    d2, _, _ = igl.point_mesh_squared_distance(np.ascontiguousarray(pts), np.ascontiguousarray(v),
                                               np.ascontiguousarray(faces, dtype=np.int64))  # fmt: skip
    inside = winding_numbers(v, faces, pts) > 0.5
    # Signed distance (positive inside): marching cubes then interpolates smoothly (the winding
    # number alone is a 0/1 step and would give a staircase).
    field = np.zeros(shape)
    field[core] = np.where(inside, 1.0, -1.0) * np.sqrt(d2)
    lab, n_lab = ndimage.label(~near)
    if n_lab:
        # One representative node per far region decides the whole region.
        reps = np.array(ndimage.minimum_position(lab, lab, index=np.arange(1, n_lab + 1)))
        rep_in = winding_numbers(v, faces, lo + h * reps) > 0.5
        val = np.r_[0.0, np.where(rep_in, 1.0, -1.0) * band * h]
        # Every node outside the core takes the value of its nearest far node.
        _, (ii, jj, kk) = ndimage.distance_transform_cdt(near, metric="taxicab", return_indices=True)
        filled = val[lab[ii, jj, kk]]
        field[~core] = filled[~core]
    mv, mf, _, _ = marching_cubes(field, level=0.0, spacing=(h, h, h))
    mv = mv + lo
    # skimage's winding is inward for a field that is larger inside; flip to outward normals.
    mf = np.ascontiguousarray(mf[:, ::-1], dtype=np.int64)
    return remove_small_components(mv, mf, min_vertices=30)


def transfer_weights(src_vertices: np.ndarray, src_faces: np.ndarray, src_weights: np.ndarray,
                     points: np.ndarray) -> np.ndarray:  # fmt: skip
    """Skinning weights at arbitrary points from the closest point on a source surface.

    Parameters
    ----------
    src_vertices : (V, 3) source vertices.
    src_faces : (F, 3) source faces.
    src_weights : (V, J) source weights.
    points : (N, 3) points to give weights to.

    Returns
    -------
    (N, J) float64 weights, rows summing to 1 (barycentric blend of the closest triangle's).
    """
    import igl

    sv = np.ascontiguousarray(src_vertices, dtype=np.float64)
    sf = np.ascontiguousarray(src_faces, dtype=np.int64)
    p = np.ascontiguousarray(points, dtype=np.float64)
    _, fi, closest = igl.point_mesh_squared_distance(p, sv, sf)
    tri = sf[fi]
    bary = igl.barycentric_coordinates(closest, sv[tri[:, 0]], sv[tri[:, 1]], sv[tri[:, 2]])
    bary = np.clip(np.nan_to_num(bary, nan=1.0 / 3), 0.0, None)
    bary /= np.maximum(bary.sum(1, keepdims=True), 1e-12)
    w = (np.asarray(src_weights, dtype=np.float64)[tri] * bary[..., None]).sum(1)
    return w / np.maximum(w.sum(1, keepdims=True), 1e-12)


def smooth_weights(
    faces: np.ndarray, weights: np.ndarray, iterations: int = 3, lam: float = 0.5
) -> np.ndarray:
    """Blend each vertex's weights with its neighbours' mean (``w <- (1-lam) w + lam mean_nbr w``,
    :func:`zptlib.core.mesh.laplacian_smooth`), ``iterations`` times; rows renormalised to 1. Weights
    never leak across components."""
    w = np.asarray(weights, dtype=np.float64)
    w = meshlib.laplacian_smooth(w, meshlib.vertex_adjacency(faces, len(w)), iterations, lam=lam)
    w = np.clip(w, 0.0, None)
    return w / np.maximum(w.sum(1, keepdims=True), 1e-12)
