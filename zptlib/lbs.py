"""Forward kinematics and linear blend skinning, pure torch.

Rest orientations are the identity (see :mod:`zptlib.skeleton`), so a joint's global transform is
``G_j = G_parent(j) [R_j | t_j - t_parent(j)]`` and a vertex moves by
``v' = sum_j w_j G_j [I | -t_j] v`` (LBS).
"""

from __future__ import annotations

import numpy as np
import torch


def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula, differentiable at 0.

    Parameters
    ----------
    aa : (..., 3) float axis-angle vectors (radians).

    Returns
    -------
    (..., 3, 3) rotation matrices.
    """
    theta2 = (aa * aa).sum(-1, keepdim=True)[..., None]  # (..., 1, 1)
    theta = torch.sqrt(theta2.clamp_min(1e-16))
    x, y, z = aa.unbind(-1)
    zero = torch.zeros_like(x)
    K = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(aa.shape[:-1] + (3, 3))
    small = theta2 < 1e-8
    # Taylor expansions near zero keep the gradient finite.
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / theta2.clamp_min(1e-16))
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand_as(K)
    return eye + a * K + b * (K @ K)


def forward_kinematics(
    rotmats: torch.Tensor, joints: torch.Tensor, parents: np.ndarray, transl: torch.Tensor | None = None
) -> torch.Tensor:
    """Global joint transforms of a posed skeleton.

    Parameters
    ----------
    rotmats : (B, J, 3, 3) local rotations (canonical axes).
    joints : (J, 3) or (B, J, 3) rest joint positions.
    parents : (J,) int parent indices, -1 for the root; parents precede children.
    transl : optional (B, 3) root translation.

    Returns
    -------
    (B, J, 4, 4) global transforms ``G_j`` (rotation about the rest joint position).
    """
    B, J = rotmats.shape[:2]
    if joints.dim() == 2:
        joints = joints.expand(B, J, 3)
    rel = joints.clone()
    rel[:, 1:] = joints[:, 1:] - joints[:, parents[1:]]
    local = torch.zeros(B, J, 4, 4, dtype=rotmats.dtype, device=rotmats.device)
    local[..., :3, :3] = rotmats
    local[..., :3, 3] = rel
    local[..., 3, 3] = 1.0
    if transl is not None:
        local[:, 0, :3, 3] = local[:, 0, :3, 3] + transl
    chain = [local[:, 0]]
    for j in range(1, J):
        chain.append(chain[parents[j]] @ local[:, j])
    return torch.stack(chain, dim=1)


def skinning_transforms(G: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    """Transforms that move rest-pose points: ``A_j = G_j [I | -t_j]``.

    Parameters
    ----------
    G : (B, J, 4, 4) global joint transforms.
    joints : (J, 3) or (B, J, 3) rest joint positions.

    Returns
    -------
    (B, J, 4, 4).
    """
    A = G.clone()
    if joints.dim() == 2:
        joints = joints.expand(G.shape[0], -1, -1)
    A[..., :3, 3] = G[..., :3, 3] - (G[..., :3, :3] @ joints[..., None])[..., 0]
    return A


def blend(points: torch.Tensor, weights: torch.Tensor, A: torch.Tensor) -> torch.Tensor:
    """Linear blend skinning of points.

    Parameters
    ----------
    points : (N, 3) or (B, N, 3) rest-pose points.
    weights : (N, J) or (B, N, J) skinning weights.
    A : (B, J, 4, 4) skinning transforms.

    Returns
    -------
    (B, N, 3) posed points ``sum_j w_j A_j p``.
    """
    B = A.shape[0]
    if points.dim() == 2:
        points = points.expand(B, -1, -1)
    if weights.dim() == 2:
        weights = weights.expand(B, -1, -1)
    # Blend the 3x4 matrices first: (B, N, 12) is far cheaper than transforming by every joint.
    M = torch.einsum("bnj,bjk->bnk", weights, A[..., :3, :].reshape(B, -1, 12)).reshape(B, -1, 3, 4)
    return (M[..., :3] @ points[..., None])[..., 0] + M[..., 3]
