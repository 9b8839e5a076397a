"""Pose space: sampling plausible poses inside the joint limits, checking them, posing characters.

A pose is ``(J, 3)`` axis-angle local rotations in the canonical axes (``Skeleton.joint_names``
order), batched as ``(B, J, 3) float32``. An optional root translation ``(B, 3)`` rides along.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from zptlib.core import lbs
from zptlib.core.character import Character
from zptlib.core.skeleton import HUMAN, Skeleton

#: Frames per second of every motion clip in the kit.
FPS = 30.0


def euler_to_axis_angle(euler_deg: np.ndarray, skel: Skeleton = HUMAN) -> np.ndarray:
    """Per-joint Euler angles (each joint in its own limit sequence) to axis-angle.

    Parameters
    ----------
    euler_deg : (B, J, 3) degrees, angles in the order of ``skel.limits[j].seq``.
    skel : the skeleton whose limit sequences are used (default: the human one).

    Returns
    -------
    (B, J, 3) float64 axis-angle (radians).
    """
    euler_deg = np.asarray(euler_deg, dtype=np.float64)
    out = np.empty_like(euler_deg)
    for j, lim in enumerate(skel.limits):
        out[:, j] = Rotation.from_euler(lim.seq, euler_deg[:, j], degrees=True).as_rotvec()
    return out


def axis_angle_to_euler(pose: np.ndarray, skel: Skeleton = HUMAN) -> np.ndarray:
    """Inverse of :func:`euler_to_axis_angle`: ``(B, J, 3)`` axis-angle -> ``(B, J, 3)`` degrees.

    The decomposition is unique because every limit sequence keeps its middle angle inside
    (-90, 90) degrees.
    """
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim == 2:
        pose = pose[None]
    out = np.empty_like(pose)
    for j, lim in enumerate(skel.limits):
        out[:, j] = Rotation.from_rotvec(pose[:, j]).as_euler(lim.seq, degrees=True)
    return out


def limit_violation(pose: np.ndarray, skel: Skeleton = HUMAN) -> np.ndarray:
    """How far each joint angle lies outside its limits.

    Parameters
    ----------
    pose : (B, J, 3) or (J, 3) axis-angle.

    Returns
    -------
    (B, J, 3) float64 degrees outside ``[lo, hi]`` (0 inside).
    """
    e = axis_angle_to_euler(pose, skel)
    return np.maximum(skel.limits_lo - e, 0) + np.maximum(e - skel.limits_hi, 0)


def within_limits(pose: np.ndarray, tol_deg: float = 1e-3, skel: Skeleton = HUMAN) -> np.ndarray:
    """``(B,)`` bool: every joint of the pose is inside its limits (up to ``tol_deg``)."""
    return (limit_violation(pose, skel) <= tol_deg).all(axis=(-1, -2))


def clamp_to_limits(pose: np.ndarray, skel: Skeleton = HUMAN) -> np.ndarray:
    """Project each joint's Euler angles onto its limit box: ``(B, J, 3) -> (B, J, 3)``."""
    e = np.clip(axis_angle_to_euler(pose, skel), skel.limits_lo, skel.limits_hi)
    return euler_to_axis_angle(e, skel)


def sample_poses(n: int, seed: int, *, concentration: float = 2.0, skel: Skeleton = HUMAN) -> np.ndarray:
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
    skel : the skeleton (default: the human one).

    Returns
    -------
    (n, J, 3) float32 axis-angle poses.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    rng = np.random.default_rng(seed)
    lo, hi = skel.limits_lo, skel.limits_hi
    u = rng.beta(concentration, concentration, size=(n,) + lo.shape)
    neutral = np.clip(skel.limits_neutral, lo, hi)
    e = np.where(u < 0.5, neutral + (2 * u - 1) * (neutral - lo), neutral + (2 * u - 1) * (hi - neutral))
    return euler_to_axis_angle(e, skel).astype(np.float32)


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
    J = character.skeleton.num_joints
    if pose.shape[1:] != (J, 3):
        raise ValueError(f"pose must be (B, {J}, 3), got {tuple(pose.shape)}")
    if not torch.isfinite(pose).all():
        raise ValueError("pose contains NaN or infinite values")
    if transl is not None:
        transl = _as_tensor(transl).reshape(-1, 3).expand(pose.shape[0], 3)
    joints = _as_tensor(character.joints)
    G = lbs.forward_kinematics(lbs.axis_angle_to_matrix(pose), joints, character.skeleton.parents, transl)
    A = lbs.skinning_transforms(G, joints)
    if points is None:
        pts, w = _as_tensor(character.vertices), _as_tensor(character.weights)
    else:
        pts, w = _as_tensor(points), _as_tensor(point_weights)
    return PosedCharacter(vertices=lbs.blend(pts, w, A), joints=G[..., :3, 3], transforms=A)


def pose_all(character: Character, poses: np.ndarray) -> np.ndarray:
    """LBS of a character in ``(M, F, J, 3)`` poses at zero translation: ``(M, F, V, 3) float32``."""
    M, F = poses.shape[:2]
    out = np.empty((M, F, character.num_vertices, 3), dtype=np.float32)
    with torch.no_grad():
        for m in range(M):  # one clip at a time keeps the memory small
            out[m] = pose_character(character, poses[m]).vertices.numpy()
    return out


# ---------------------------------------------------------------------------------------------
# Motion clips and the distance between poses
# ---------------------------------------------------------------------------------------------


@dataclass
class Motion:
    """One motion clip.

    Attributes
    ----------
    name : clip name, e.g. ``"walk"``.
    poses : (T, J, 3) float32 axis-angle local joint rotations.
    transl : (T, 3) float32 root translation (metres; for the average human, feet on the floor).
    fps : frames per second.
    description : one line on what the clip shows.
    """

    name: str
    poses: np.ndarray
    transl: np.ndarray
    fps: float = FPS
    description: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.poses.shape[0])


def _quats(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim != 3 or pose.shape[-1] != 3:
        raise ValueError(f"poses must be (N, J, 3) axis-angle, got {pose.shape}")
    return Rotation.from_rotvec(pose.reshape(-1, 3)).as_quat().reshape(pose.shape[:2] + (4,))


def min_pose_distance(a: np.ndarray, b: np.ndarray, *, chunk: int = 2048) -> np.ndarray:
    """For each pose of ``a``, the distance to the nearest pose of ``b``.

    The distance of two poses is the mean over joints of the geodesic angle between the two
    local rotations, ``d(p, q) = (1/J) sum_j 2 arccos |<q_pj, q_qj>|`` (unit quaternions), in
    degrees: 0 for the same pose, independent of any body's proportions.

    Parameters
    ----------
    a : (N, J, 3) axis-angle poses.
    b : (M, J, 3) axis-angle poses.
    chunk : rows of ``a`` per block (memory: chunk x M x 4 bytes per joint).

    Returns
    -------
    (N,) float32 degrees (float32 arithmetic: about 0.03 degrees of round-off).
    """
    qa, qb = _quats(a).astype(np.float32), _quats(b).astype(np.float32)
    if qa.shape[1] != qb.shape[1]:
        raise ValueError(f"a and b have different joint counts: {qa.shape[1]} vs {qb.shape[1]}")
    if len(qb) == 0:
        raise ValueError("b is empty")
    out = np.empty(len(qa), dtype=np.float32)
    J = qa.shape[1]
    for i in range(0, len(qa), chunk):
        acc = np.zeros((min(chunk, len(qa) - i), len(qb)), dtype=np.float32)
        for j in range(J):
            d = np.abs(qa[i : i + chunk, j] @ qb[:, j].T)
            acc += np.arccos(np.minimum(d, 1.0))
        out[i : i + chunk] = acc.min(axis=1) * (2.0 * 180.0 / np.pi / J)
    return out


def extreme_frames(motion: Motion, n: int) -> np.ndarray:
    """``n`` frames of a clip that show its motion: ``(n,) int64``, in time order.

    Greedy farthest-point selection in pose space (:func:`min_pose_distance`): first the frame
    farthest from the clip's first frame, then, each time, the frame farthest from all frames
    picked so far. Evenly spaced frames can all land on the zeros of a periodic motion (a dance
    whose waves cross the rest pose at those times); the extremes cannot.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    T = motion.num_frames
    if n >= T:
        return np.arange(T, dtype=np.int64)
    poses = motion.poses
    d = min_pose_distance(poses, poses[:1]).astype(np.float64)
    picked = [int(np.argmax(d))]
    for _ in range(n - 1):
        d = np.minimum(d, min_pose_distance(poses, poses[picked[-1] : picked[-1] + 1]))
        d[picked] = -1.0
        picked.append(int(np.argmax(d)))
    return np.sort(np.array(picked, dtype=np.int64))


@dataclass
class MotionStrip:
    """A few frames of a clip on a character, for plotting.

    Attributes
    ----------
    name : motion name.
    frames : (n,) int frame indices.
    vertices : (n, V, 3) float32 posed vertices (root translation included).
    faces : (F, 3) int faces.
    joints : (n, J, 3) float32 posed joints.
    """

    name: str
    frames: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray

    def meshes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """One ``(vertices, faces)`` per frame (for :func:`zptlib.viz.show_meshes`)."""
        return [(v, self.faces) for v in self.vertices]


def motion_strip(motion: Motion, n_frames: int, character: Character) -> MotionStrip:
    """Pose a character at ``n_frames`` frames that show the clip (:func:`extreme_frames`)."""
    idx = extreme_frames(motion, n_frames)
    with torch.no_grad():
        posed = pose_character(character, motion.poses[idx], motion.transl[idx])
    return MotionStrip(
        motion.name, idx, posed.vertices.numpy(), np.asarray(character.faces), posed.joints.numpy()
    )
