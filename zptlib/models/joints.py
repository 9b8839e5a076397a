"""Rest joints of an unrigged character from its blend weights: a topology-agnostic joint regressor.

The kinematic head of the pose module (:class:`zptlib.models.pose_deform.PoseDeformConfig` ``kinematic``)
moves every joint's region by the pose's own bone rotations about the character's rest joints, so it
needs those joints. An unrigged mesh has none; what it has is ``M``'s blend weights ``w(x)`` at
every surface point, which say where each bone's region lies. The joints are read from them the way
SMPL's joint regressor reads them from the vertices, but over weight-weighted centroids instead of
fixed vertex indices, so any mesh of any topology and resolution works:

- ``c_k = sum_x a_x w_k(x) x / sum_x a_x w_k(x)``, the centroid of bone ``k``'s region (``K`` of
  them), and
- ``b_k = sum_x a_x w_k(x) w_p(x) x / sum_x a_x w_k(x) w_p(x)``, the centroid of the seam between
  bone ``k`` and its parent ``p`` (``K - 1``; a bone without a seam takes its ``c_k``),

with ``a_x`` the surface area each point stands for (vertex areas of a mesh, equal for uniform
surface samples), in the unit-height frame of :func:`zptlib.models.shape.normalize_points`. The joints
are a linear map of these ``3 (2K - 1)`` numbers, ``J = [f, 1] A``, fitted by ridge regression
on the training characters' rigs (:func:`fit_joint_regressor`). A seam's centroid alone is not the
joint (it lies on the skin's ring around a limb, not where the rig's joint sits, and the spine's
seams span the whole torso: docs/design_notes.md, "Joint regressor"); the map learns where the rigs
put the joints relative to the regions.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["centroid_features", "fit_joint_regressor", "predict_joints", "point_masses", "feature_dim"]


def feature_dim(num_joints: int) -> int:
    """Length of :func:`centroid_features` for ``num_joints`` bones: ``3 (2K - 1)``."""
    return 3 * (2 * num_joints - 1)


def point_masses(vertices, faces=None) -> np.ndarray:
    """Surface area each vertex stands for: a third of its triangles' areas, ``(V,) float64``.

    Without ``faces`` (or with no triangle at all) every vertex counts the same. Normalised to sum
    to 1, so the masses do not depend on the mesh's units.
    """
    v = np.asarray(vertices, dtype=np.float64)
    if faces is None or len(faces) == 0:
        return np.full(len(v), 1.0 / max(len(v), 1))
    f = np.asarray(faces, dtype=np.int64)
    a = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    m = np.zeros(len(v))
    np.add.at(m, f.ravel(), np.repeat(a / 3.0, 3))
    total = m.sum()
    if not total > 0:  # degenerate triangles only
        return np.full(len(v), 1.0 / max(len(v), 1))
    return m / total


def centroid_features(points: torch.Tensor, weights: torch.Tensor, masses: torch.Tensor,
                      parents: np.ndarray) -> torch.Tensor:  # fmt: skip
    """The region and seam centroids the joints are regressed from (module docstring).

    Parameters
    ----------
    points : (N, 3) float surface points, unit-height frame.
    weights : (N, K) float blend weights (rows summing to 1).
    masses : (N,) float non-negative area of every point.
    parents : (K,) int parent of every bone, -1 for the root.

    Returns
    -------
    (3 (2K - 1),) float64: ``c_0 .. c_{K-1}`` then ``b_1 .. b_{K-1}``.
    """
    if (
        points.ndim != 2
        or points.shape[1] != 3
        or weights.shape[0] != len(points)
        or masses.shape != (len(points),)
    ):
        raise ValueError(
            f"points {tuple(points.shape)}, weights {tuple(weights.shape)} and masses {tuple(masses.shape)} "
            "do not match"
        )
    K = weights.shape[1]
    if len(parents) != K:
        raise ValueError(f"{len(parents)} parents for {K} weight channels")
    x, w, a = points.double(), weights.double(), masses.double()
    region = w * a[:, None]  # (N, K)
    mass = region.sum(0)
    c = (region.t() @ x) / mass.clamp_min(1e-12)[:, None]
    p = torch.as_tensor(np.asarray(parents[1:], dtype=np.int64))
    seam = w[:, 1:] * w[:, p] * a[:, None]  # (N, K - 1)
    seam_mass = seam.sum(0)
    b = (seam.t() @ x) / seam_mass.clamp_min(1e-300)[:, None]
    # A bone whose region never meets its parent's (rigid skinning, a zero-length bone) has no seam.
    b = torch.where((seam_mass > 1e-9 * a.sum())[:, None], b, c[1:])
    return torch.cat([c.flatten(), b.flatten()])


def fit_joint_regressor(features: np.ndarray, joints: np.ndarray, ridge: float = 1e-3) -> np.ndarray:
    """Least squares ``min_A ||[F, 1] A - J||^2 + ridge ||A||^2`` over training characters.

    Parameters
    ----------
    features : (C, D) float :func:`centroid_features` of C characters.
    joints : (C, K, 3) float their rig's rest joints, unit-height frame.
    ridge : Tikhonov weight (chosen on validation characters: ``docs/design_notes.md``).

    Returns
    -------
    (D + 1, 3K) float64 regressor ``A`` (the last row is the constant term).
    """
    F = np.asarray(features, dtype=np.float64)
    J = np.asarray(joints, dtype=np.float64).reshape(len(F), -1)
    if F.ndim != 2 or len(F) != len(J):
        raise ValueError(f"features {F.shape} and joints {np.shape(joints)} do not match")
    if not np.isfinite(F).all() or not np.isfinite(J).all():
        raise ValueError("features and joints must be finite")
    X = np.concatenate([F, np.ones((len(F), 1))], axis=1)
    return np.linalg.solve(X.T @ X + ridge * np.eye(X.shape[1]), X.T @ J)


def predict_joints(regressor: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
    """``[f, 1] A``: (D + 1, 3K) regressor, (D,) features -> (K, 3) joints (the regressor's dtype)."""
    A = torch.as_tensor(regressor)
    f = torch.as_tensor(features, dtype=A.dtype)
    if A.ndim != 2 or A.shape[0] != len(f) + 1:
        raise ValueError(
            f"a regressor of shape {tuple(A.shape)} takes {A.shape[0] - 1} features, got {len(f)}"
        )
    return (f @ A[:-1] + A[-1]).reshape(-1, 3)
