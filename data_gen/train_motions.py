"""Training motion clips, disjoint from the 28 test motions.

No training pose may come from a test motion. Training clips (:func:`train_motions`,
:func:`train_motion_frames`) come from two generators -- smooth keyframe interpolation between
poses drawn by :func:`zptlib.core.pose.sample_poses`, and random multi-sine oscillations around such
poses -- and every training frame whose :func:`zptlib.core.pose.min_pose_distance` to the test frames
is below :data:`DISJOINT_THRESHOLD_DEG` is dropped. The distance is the mean, over the 21 joints,
of the geodesic angle between the two local joint rotations, in degrees. Independent poses from
:func:`zptlib.core.pose.sample_poses` (the pose module's training poses) lie far above the threshold
(measured: 12.6 degrees, the minimum over 20,000 samples x all 1,341 test frames; unfiltered
training-clip frames: about 12 degrees; tests check ``> DISJOINT_THRESHOLD_DEG`` on samples).
"""

from __future__ import annotations

import numpy as np

from data_gen.clips import MIRROR_SIGN, smoothstep
from data_gen.motions import test_frames
from zptlib.core import pose as zpose
from zptlib.core.pose import FPS, Motion, min_pose_distance
from zptlib.core.skeleton import HUMAN as SKELETON

#: The training / test disjointness rule: a training frame must be at least this far (mean
#: geodesic joint-rotation distance, degrees, :func:`zptlib.core.pose.min_pose_distance`) from every
#: test frame.
DISJOINT_THRESHOLD_DEG = 8.0
#: Bounds on clip length (frames).
MIN_FRAMES, MAX_FRAMES = 30, 60

_J = SKELETON.num_joints
_LO, _HI = SKELETON.limits_lo, SKELETON.limits_hi


def _keyframe_clip(rng: np.random.Generator) -> np.ndarray:
    """Smooth keyframe interpolation between 3-5 poses of :func:`zptlib.core.pose.sample_poses`."""
    T = int(rng.integers(MIN_FRAMES, MAX_FRAMES + 1))
    k = int(rng.integers(3, 6))
    keys = zpose.axis_angle_to_euler(zpose.sample_poses(k, seed=int(rng.integers(2**31))))  # (k, J, 3)
    times = np.concatenate([[0.0], np.sort(rng.uniform(0.15, 0.85, k - 2)), [1.0]])
    s = np.linspace(0, 1, T)
    i = np.clip(np.searchsorted(times, s, side="right") - 1, 0, k - 2)
    u = smoothstep((s - times[i]) / (times[i + 1] - times[i]))[:, None, None]
    # Interpolating inside the (convex) Euler box keeps every frame inside the limits.
    return keys[i] + (keys[i + 1] - keys[i]) * u


def _oscillation_clip(rng: np.random.Generator) -> np.ndarray:
    """Random multi-sine oscillation of every angle around a sampled pose, optionally symmetric."""
    T = int(rng.integers(MIN_FRAMES, MAX_FRAMES + 1))
    centre = zpose.axis_angle_to_euler(zpose.sample_poses(1, seed=int(rng.integers(2**31))))[0]
    s = np.linspace(0, 1, T)[:, None, None]
    span = _HI - _LO
    e = np.broadcast_to(centre, (T, _J, 3)).copy()
    for _ in range(2):
        amp = rng.uniform(0.0, 0.25, size=(_J, 3)) * span
        freq = rng.uniform(0.3, 2.5, size=(_J, 3))
        ph = rng.uniform(0, 1, size=(_J, 3))
        e += amp * np.sin(2 * np.pi * (freq * s + ph))
    if rng.random() < 0.5:
        # Left-right coupled (in phase or in anti-phase), as in many whole-body exercises.
        shift = int(rng.integers(0, 2)) * (T // 2)
        left = [j for j, n in enumerate(SKELETON.joint_names) if n.endswith(".L")]
        for j in left:
            m = int(SKELETON.mirror_joint[j])
            e[:, m] = np.roll(e[:, j], shift, axis=0) * MIRROR_SIGN[m]
    return np.clip(e, _LO, _HI)


def train_motions(n_clips: int, seed: int) -> list[Motion]:
    """Training motion clips, disjoint from the test motions.

    Clips alternate between the two generators (keyframe interpolation, oscillation); frames
    nearer than :data:`DISJOINT_THRESHOLD_DEG` to any test frame are dropped (so a clip may have
    fewer than 30 frames; a clip left empty is drawn again).

    Parameters
    ----------
    n_clips : number of clips.
    seed : random seed; same seed, same clips.

    Returns
    -------
    list of :class:`Motion` named ``train-keyframe-0000``, ``train-oscillation-0001``, ...
    with zero root translation.
    """
    if n_clips < 0:
        raise ValueError(f"n_clips must be >= 0, got {n_clips}")
    rng = np.random.default_rng(seed)
    test = test_frames()
    out: list[Motion] = []
    while len(out) < n_clips:
        kind = "keyframe" if len(out) % 2 == 0 else "oscillation"
        e = _keyframe_clip(rng) if kind == "keyframe" else _oscillation_clip(rng)
        poses = zpose.euler_to_axis_angle(e).astype(np.float32)
        keep = min_pose_distance(poses, test) >= DISJOINT_THRESHOLD_DEG
        if not keep.any():
            continue
        poses = poses[keep]
        out.append(Motion(f"train-{kind}-{len(out):04d}", poses, np.zeros((len(poses), 3), np.float32),
                          FPS, f"procedural training clip ({kind})"))  # fmt: skip
    return out


def train_motion_frames(n_clips: int, seed: int) -> np.ndarray:
    """All frames of :func:`train_motions` ``(n_clips, seed)``: ``(N, 21, 3) float32`` axis-angle."""
    clips = train_motions(n_clips, seed)
    if not clips:
        return np.zeros((0, _J, 3), np.float32)
    return np.concatenate([m.poses for m in clips])
