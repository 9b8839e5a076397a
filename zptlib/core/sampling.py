"""Point samplers: surface samples, occupancy query points, winding-number occupancy labels.

Surface samples are stored as ``(face index, barycentric coordinates)``, not as positions, so the
same material point is found on the mesh in any pose: the ground-truth offset rest -> posed of a
sample is exact for the posed triangle mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zptlib.core import mesh as meshlib
from zptlib.core.mesh import validate_mesh


@dataclass
class SurfaceSamples:
    """Material points on a triangle mesh.

    Attributes
    ----------
    face : (N,) int64 face index of each sample.
    bary : (N, 3) float32 barycentric coordinates (rows sum to 1, all >= 0).
    """

    face: np.ndarray
    bary: np.ndarray

    def __len__(self) -> int:
        return len(self.face)

    def points(self, vertices, faces):
        """Positions of the samples on a mesh with the same connectivity.

        Parameters
        ----------
        vertices : (V, 3) or (B, V, 3) numpy or torch vertices (rest or any pose).
        faces : (F, 3) int faces.

        Returns
        -------
        (N, 3) or (B, N, 3), same array type as ``vertices`` (differentiable for torch).
        """
        tri = np.asarray(faces)[self.face]  # (N, 3)
        if hasattr(vertices, "detach"):  # torch
            import torch

            b = torch.as_tensor(self.bary, dtype=vertices.dtype, device=vertices.device)
            corners = vertices[..., torch.as_tensor(tri, device=vertices.device), :]  # (..., N, 3, 3)
            return (corners * b[..., None]).sum(-2)
        v = np.asarray(vertices)
        return (v[..., tri, :] * self.bary[..., None]).sum(-2)

    def interpolate(self, per_vertex: np.ndarray, faces) -> np.ndarray:
        """Barycentric interpolation of per-vertex values: ``(V, C) -> (N, C)``."""
        tri = np.asarray(faces)[self.face]
        return (np.asarray(per_vertex)[tri] * self.bary[..., None]).sum(-2)

    def labels(self, per_vertex_labels: np.ndarray, faces) -> np.ndarray:
        """Per-sample labels from per-vertex labels via the sample's face: the label held by the
        majority of the face's corners (the nearest corner breaks ties). ``(V,) -> (N,)``."""
        tri = np.asarray(faces)[self.face]
        corner = np.asarray(per_vertex_labels)[tri]  # (N, 3)
        nearest = corner[np.arange(len(tri)), self.bary.argmax(axis=1)]
        majority = np.where(corner[:, 1] == corner[:, 2], corner[:, 1], nearest)
        return np.where(
            corner[:, 0] == corner[:, 1],
            corner[:, 0],
            np.where(corner[:, 0] == corner[:, 2], corner[:, 0], majority),
        )


def face_areas(vertices, faces) -> np.ndarray:
    """``(F,)`` float64 triangle areas."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)


def sample_surface(vertices, faces, n: int, seed: int) -> SurfaceSamples:
    """Area-uniform samples on a triangle mesh.

    Parameters
    ----------
    vertices : (V, 3) float rest-pose vertices.
    faces : (F, 3) int faces.
    n : number of samples.
    seed : random seed.

    Returns
    -------
    SurfaceSamples with N = n.
    """
    validate_mesh(vertices, faces)
    area = face_areas(vertices, faces)
    if not area.sum() > 0:
        raise ValueError("mesh has zero surface area: cannot sample its surface")
    rng = np.random.default_rng(seed)
    face = rng.choice(len(area), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)  # the square root makes the samples uniform over each triangle
    bary = np.stack([1 - s, s * (1 - r2), s * r2], axis=1).astype(np.float32)
    return SurfaceSamples(face=face.astype(np.int64), bary=bary)


@dataclass(frozen=True)
class OccupancySamplerConfig:
    """Mixture of occupancy query points (DeepSDF-style: most near the surface).

    Attributes
    ----------
    near_fraction : share of points in the two Gaussian shells around surface samples
        (split evenly between the two shells); the rest is uniform in the padded box.
    sigma_near, sigma_far : std of the two shells, as a fraction of the character's height
        (DeepSDF uses 0.0025 and 0.025 of a unit sphere; we use 0.005 and 0.05 of the height,
        since a 1.7 m body in a unit-height frame is slimmer than a unit sphere's shapes).
    padding : the uniform box is the bounding box grown by this fraction of the height.
    """

    near_fraction: float = 0.8
    sigma_near: float = 0.005
    sigma_far: float = 0.05
    padding: float = 0.05


def bounding_box(vertices, padding: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box of a mesh grown by ``padding`` x height on every side: ``(lo, hi)``."""
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(0), v.max(0)
    pad = padding * meshlib.height(v, strict=False)
    return lo - pad, hi + pad


def sample_occupancy_queries(
    vertices, faces, n: int, seed: int, config: OccupancySamplerConfig = OccupancySamplerConfig()
) -> np.ndarray:
    """Occupancy query points: two Gaussian shells around the surface plus uniform in the box.

    Parameters
    ----------
    vertices : (V, 3) float vertices.
    faces : (F, 3) int faces.
    n : number of points.
    seed : random seed.
    config : mixture ratios and shell widths.

    Returns
    -------
    (n, 3) float32 query points.
    """
    validate_mesh(vertices, faces)
    v = np.asarray(vertices, dtype=np.float64)
    h = meshlib.height(v, strict=False) or float(np.ptp(v, axis=0).max())
    if not h > 0:
        raise ValueError("mesh is degenerate (zero extent): cannot place query points")
    rng = np.random.default_rng(seed)
    n_near = int(round(n * config.near_fraction))
    n_a = n_near // 2
    surf = sample_surface(v, faces, n_near, seed=int(rng.integers(2**31)))
    p = surf.points(v, faces)
    sigma = np.where(np.arange(n_near) < n_a, config.sigma_near, config.sigma_far)[:, None] * h
    near = p + rng.normal(size=p.shape) * sigma
    lo, hi = bounding_box(v, config.padding)
    uni = rng.uniform(lo, hi, size=(n - n_near, 3))
    return np.concatenate([near, uni]).astype(np.float32)


def winding_numbers(vertices, faces, points) -> np.ndarray:
    """Generalised winding numbers of query points (libigl ``fast_winding_number``).

    The winding number is 1 inside a closed surface and 0 outside, and degrades gracefully on
    holes, self-intersections and open meshes (Jacobson et al. 2013; Barill et al. 2018), which
    is why the kit uses it instead of ray parity or virtual scans.

    Parameters
    ----------
    vertices : (V, 3) float vertices.
    faces : (F, 3) int faces.
    points : (N, 3) float query points.

    Returns
    -------
    (N,) float64 winding numbers.
    """
    import igl

    validate_mesh(vertices, faces)
    q = np.asarray(points, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"query points must have shape (N, 3), got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError("query points contain NaN or infinite values")
    if len(q) == 0:
        return np.zeros(0)
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    return igl.fast_winding_number(v, f, np.ascontiguousarray(q))


def occupancy(vertices, faces, points, threshold: float = 0.5) -> np.ndarray:
    """Inside / outside labels by winding number: ``(N, 3) -> (N,) bool`` (w > threshold)."""
    return winding_numbers(vertices, faces, points) > threshold
