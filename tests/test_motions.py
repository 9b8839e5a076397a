"""Tests of data_gen.motions: the 28 test clips and the disjoint training motions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from data_gen import motions as M
from zptlib import pose as zpose
from zptlib import skeleton

# Smoothness bounds at 30 fps: 30 deg/frame is 900 deg/s (a fast arm swing peaks near 1,000),
# 20 deg/frame^2 rules out any jump between consecutive frames.
MAX_SPEED_DEG, MAX_ACCEL_DEG = 30.0, 20.0
MAX_STEP_M, MAX_STEP_ACCEL_M = 0.15, 0.1


@pytest.fixture(scope="module")
def clips() -> list[M.Motion]:
    return M.test_motions()


def test_names_and_lengths(clips):
    assert len(set(M.TEST_MOTIONS)) == len(M.TEST_MOTIONS) >= 28
    assert [m.name for m in clips] == list(M.TEST_MOTIONS)
    for m in clips:
        T = m.num_frames
        assert M.MIN_FRAMES <= T <= M.MAX_FRAMES, m.name
        assert m.poses.shape == (T, skeleton.NUM_JOINTS, 3) and m.poses.dtype == np.float32
        assert m.transl.shape == (T, 3) and m.transl.dtype == np.float32
        assert np.isfinite(m.poses).all() and np.isfinite(m.transl).all()
        assert m.fps == M.FPS and m.description


def test_every_frame_inside_joint_limits(clips):
    for m in clips:
        assert zpose.within_limits(m.poses).all(), m.name


def test_clips_are_smooth(clips):
    for m in clips:
        for j in range(skeleton.NUM_JOINTS):
            r = Rotation.from_rotvec(m.poses[:, j].astype(np.float64))
            step = r[:-1].inv() * r[1:]  # local rotation from one frame to the next
            speed = np.degrees(step.magnitude())
            accel = np.degrees((step[:-1].inv() * step[1:]).magnitude())
            assert speed.max() <= MAX_SPEED_DEG, (m.name, skeleton.JOINT_NAMES[j], speed.max())
            assert accel.max() <= MAX_ACCEL_DEG, (m.name, skeleton.JOINT_NAMES[j], accel.max())
        assert np.linalg.norm(np.diff(m.transl, axis=0), axis=1).max() <= MAX_STEP_M, m.name
        assert np.linalg.norm(np.diff(m.transl, 2, axis=0), axis=1).max() <= MAX_STEP_ACCEL_M, m.name


def test_clips_move_and_differ(clips):
    # Every clip moves some joint by at least 20 degrees; no two clips are the same motion.
    for m in clips:
        r0 = Rotation.from_rotvec(m.poses[0].astype(np.float64))
        spread = max(np.degrees((r0.inv() * Rotation.from_rotvec(p.astype(np.float64))).magnitude()).max()
                     for p in m.poses)  # fmt: skip
        assert spread >= 20.0, m.name
    mids = np.stack([m.poses[m.num_frames // 3] for m in clips])
    for i in range(len(clips)):
        others = np.delete(mids, i, axis=0)
        assert M.min_pose_distance(mids[i : i + 1], others)[0] > 0.5, clips[i].name


def test_grounded_clips_keep_a_foot_on_the_floor(clips):
    flying = {"climb", "jump", "run", "hop", "jumping_jacks", "basketball_shot"}
    for m in clips:
        low = (M._contact_points(m.poses)[..., 1].min(axis=1) + m.transl[:, 1])
        assert low.min() >= -1e-4, m.name
        if m.name not in flying:
            np.testing.assert_allclose(low, 0.0, atol=1e-4, err_msg=m.name)


def test_same_clip_every_time():
    a, b = M.test_motion("walk"), M.test_motion("walk")
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.transl, b.transl)


def test_unknown_motion_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown motion"):
        M.test_motion("moonwalk")


def test_min_pose_distance():
    p = zpose.sample_poses(6, seed=3)
    d = M.min_pose_distance(p, p)
    np.testing.assert_allclose(d, 0.0, atol=0.05)
    # One joint turned by 42 degrees: the mean over 21 joints is 2 degrees.
    q = p[:1].copy()
    r = Rotation.from_rotvec(q[0, 7]) * Rotation.from_euler("x", 42, degrees=True)
    q[0, 7] = r.as_rotvec()
    assert M.min_pose_distance(q, p[:1])[0] == pytest.approx(2.0, abs=0.05)
    with pytest.raises(ValueError):
        M.min_pose_distance(p[:, :5], p)
    with pytest.raises(ValueError):
        M.min_pose_distance(p.reshape(6, -1), p)


def test_training_poses_are_far_from_every_test_frame():
    test = M.test_frames()
    # The pose module's training poses (independent samples) ...
    d = M.min_pose_distance(zpose.sample_poses(3000, seed=11), test)
    assert d.min() > M.DISJOINT_THRESHOLD_DEG
    # ... and the training motion frames, which the rule filters.
    frames = M.train_motion_frames(8, seed=5)
    assert frames.shape[1:] == (skeleton.NUM_JOINTS, 3) and frames.dtype == np.float32
    assert len(frames) >= 8 * M.MIN_FRAMES // 2
    assert M.min_pose_distance(frames, test).min() >= M.DISJOINT_THRESHOLD_DEG
    assert zpose.within_limits(frames).all()


def test_training_motions_are_smooth_and_seeded():
    a = M.train_motions(4, seed=1)
    b = M.train_motions(4, seed=1)
    c = M.train_motions(4, seed=2)
    assert [m.name for m in a] == [m.name for m in b]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.poses, y.poses)
    assert not np.array_equal(a[0].poses, c[0].poses)
    assert {m.name.split("-")[1] for m in a} == {"keyframe", "oscillation"}
    assert not set(m.name for m in a) & set(M.TEST_MOTIONS)
    with pytest.raises(ValueError):
        M.train_motions(-1, seed=0)


def test_build_motion_set(tmp_path):
    counts = M.build_motion_set(tmp_path, "fast", seed=500)
    with np.load(tmp_path / "motions.npz") as z:
        assert list(z["names"]) == list(M.TEST_MOTIONS)
        assert int(z["length"].sum()) == len(z["poses"]) == counts["test_frames"]
        s, k = int(z["start"][3]), int(z["length"][3])
        np.testing.assert_array_equal(z["poses"][s : s + k], M.test_motion(M.TEST_MOTIONS[3]).poses)
        assert len(z["train_poses"]) == counts["train_frames"] > 0


def test_rest_joints_match_the_average_human_and_strip():
    from data_gen.anny_body import average_human

    human = average_human()
    np.testing.assert_allclose(M._REST_JOINTS, human.joints, atol=2e-3)
    strip = M.motion_strip("jump", 3, human)
    assert strip.vertices.shape == (3, human.num_vertices, 3)
    assert list(strip.frames) == [0, 22, 44]
    # Mid-jump the whole body is off the floor.
    assert strip.vertices[1][:, 1].min() > 0.1
    assert len(strip.meshes()) == 3
