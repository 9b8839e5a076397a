"""Pose space: sampling plausible poses inside the joint limits, checking them, posing characters.

A pose is ``(J, 3)`` axis-angle local rotations in the canonical axes (``skeleton.JOINT_NAMES``
order), batched as ``(B, J, 3) float32``. An optional root translation ``(B, 3)`` rides along.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from zptlib import lbs, skeleton
from zptlib.character import Character

_LO = np.array([lim.lo for lim in skeleton.JOINT_LIMITS], dtype=np.float64)  # (J, 3) degrees
_HI = np.array([lim.hi for lim in skeleton.JOINT_LIMITS], dtype=np.float64)
_NEUTRAL = np.array([lim.neutral for lim in skeleton.JOINT_LIMITS], dtype=np.float64)


def euler_to_axis_angle(euler_deg: np.ndarray) -> np.ndarray:
    """Per-joint Euler angles (each joint in its own limit sequence) to axis-angle.

    Parameters
    ----------
    euler_deg : (B, J, 3) degrees, angles in the order of ``JOINT_LIMITS[j].seq``.

    Returns
    -------
    (B, J, 3) float64 axis-angle (radians).
    """
    euler_deg = np.asarray(euler_deg, dtype=np.float64)
    out = np.empty_like(euler_deg)
    for j, lim in enumerate(skeleton.JOINT_LIMITS):
        out[:, j] = Rotation.from_euler(lim.seq, euler_deg[:, j], degrees=True).as_rotvec()
    return out


def axis_angle_to_euler(pose: np.ndarray) -> np.ndarray:
    """Inverse of :func:`euler_to_axis_angle`: ``(B, J, 3)`` axis-angle -> ``(B, J, 3)`` degrees.

    The decomposition is unique because every limit sequence keeps its middle angle inside
    (-90, 90) degrees.
    """
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim == 2:
        pose = pose[None]
    out = np.empty_like(pose)
    for j, lim in enumerate(skeleton.JOINT_LIMITS):
        out[:, j] = Rotation.from_rotvec(pose[:, j]).as_euler(lim.seq, degrees=True)
    return out


def limit_violation(pose: np.ndarray) -> np.ndarray:
    """How far each joint angle lies outside its limits.

    Parameters
    ----------
    pose : (B, J, 3) or (J, 3) axis-angle.

    Returns
    -------
    (B, J, 3) float64 degrees outside ``[lo, hi]`` (0 inside).
    """
    e = axis_angle_to_euler(pose)
    return np.maximum(_LO - e, 0) + np.maximum(e - _HI, 0)


def within_limits(pose: np.ndarray, tol_deg: float = 1e-3) -> np.ndarray:
    """``(B,)`` bool: every joint of the pose is inside its limits (up to ``tol_deg``)."""
    return (limit_violation(pose) <= tol_deg).all(axis=(-1, -2))


def clamp_to_limits(pose: np.ndarray) -> np.ndarray:
    """Project each joint's Euler angles onto its limit box: ``(B, J, 3) -> (B, J, 3)``."""
    e = np.clip(axis_angle_to_euler(pose), _LO, _HI)
    return euler_to_axis_angle(e)


def sample_poses(n: int, seed: int, *, concentration: float = 2.0) -> np.ndarray:
    """Draw plausible poses inside the joint limits.

    Each Euler angle is drawn independently: ``u ~ Beta(c, c)`` on [0, 1] is mapped piecewise
    linearly so that ``u = 0.5`` gives the joint's neutral angle and ``u = 0`` / ``1`` its lower
    / upper limit. The density peaks at the relaxed posture and reaches every limit, as a
    motion-capture prior does.

    Parameters
    ----------
    n : number of poses.
    seed : random seed; same seed, same poses.
    concentration : ``c`` of the Beta distribution; larger keeps poses nearer neutral.

    Returns
    -------
    (n, J, 3) float32 axis-angle poses.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    rng = np.random.default_rng(seed)
    u = rng.beta(concentration, concentration, size=(n,) + _LO.shape)
    neutral = np.clip(_NEUTRAL, _LO, _HI)
    e = np.where(u < 0.5, neutral + (2 * u - 1) * (neutral - _LO), neutral + (2 * u - 1) * (_HI - neutral))
    return euler_to_axis_angle(e).astype(np.float32)


@dataclass
class PosedCharacter:
    """A character in a pose.

    Attributes
    ----------
    vertices : (B, V, 3) float32 posed vertices.
    joints : (B, J, 3) float32 posed joint positions.
    transforms : (B, J, 4, 4) float32 skinning transforms (rest -> posed).
    """

    vertices: torch.Tensor
    joints: torch.Tensor
    transforms: torch.Tensor


def _as_tensor(x, dtype=torch.float32) -> torch.Tensor:
    return x.to(dtype) if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x), dtype=dtype)


def pose_character(
    character: Character, pose, transl=None, *, points=None, point_weights=None
) -> PosedCharacter:
    """Pose a character by linear blend skinning.

    Parameters
    ----------
    character : the rigged character in rest pose.
    pose : (B, J, 3) or (J, 3) axis-angle (numpy or torch; differentiable if torch).
    transl : optional (B, 3) root translation.
    points, point_weights : optional (N, 3) rest points and (N, J) weights to skin instead of the
        mesh vertices (e.g. surface samples with interpolated weights).

    Returns
    -------
    PosedCharacter with ``vertices`` of shape (B, V, 3) (or (B, N, 3) for ``points``).
    """
    pose = _as_tensor(pose)
    if pose.dim() == 2:
        pose = pose[None]
    if pose.shape[1:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(f"pose must be (B, {skeleton.NUM_JOINTS}, 3), got {tuple(pose.shape)}")
    if not torch.isfinite(pose).all():
        raise ValueError("pose contains NaN or infinite values")
    if transl is not None:
        transl = _as_tensor(transl).reshape(-1, 3).expand(pose.shape[0], 3)
    joints = _as_tensor(character.joints)
    G = lbs.forward_kinematics(lbs.axis_angle_to_matrix(pose), joints, skeleton.PARENTS, transl)
    A = lbs.skinning_transforms(G, joints)
    if points is None:
        pts, w = _as_tensor(character.vertices), _as_tensor(character.weights)
    else:
        pts, w = _as_tensor(points), _as_tensor(point_weights)
    return PosedCharacter(vertices=lbs.blend(pts, w, A), joints=G[..., :3, 3], transforms=A)
