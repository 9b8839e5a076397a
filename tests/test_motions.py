"""Tests of the motion generators: data_gen/motions.py (the 28 test clips), data_gen/clips.py (their
language and grounding), data_gen/train_motions.py (the disjoint training clips) and
data_gen/motion_set.py (the stored set); and of the clip helpers in zptlib/core/pose.py."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from data_gen import clips as clips_lang
from data_gen import motions as M
from data_gen import train_motions as TM
from data_gen.motion_set import build_motion_set
from zptlib.core import pose as zpose
from zptlib.core import skeleton
from zptlib.core.pose import FPS, Motion, extreme_frames, min_pose_distance, motion_strip

# Smoothness bounds at 30 fps: 30 deg/frame is 900 deg/s (a fast arm swing peaks near 1,000),
# 20 deg/frame^2 rules out any jump between consecutive frames.
MAX_SPEED_DEG, MAX_ACCEL_DEG = 30.0, 20.0
MAX_STEP_M, MAX_STEP_ACCEL_M = 0.15, 0.1


@pytest.fixture(scope="module")
def clips() -> list[Motion]:
    return M.test_motions()


def test_names_and_lengths(clips):
    assert len(set(M.TEST_MOTIONS)) == len(M.TEST_MOTIONS) >= 28
    assert [m.name for m in clips] == list(M.TEST_MOTIONS)
    for m in clips:
        T = m.num_frames
        assert TM.MIN_FRAMES <= T <= TM.MAX_FRAMES, m.name
        assert m.poses.shape == (T, skeleton.HUMAN.num_joints, 3) and m.poses.dtype == np.float32
        assert m.transl.shape == (T, 3) and m.transl.dtype == np.float32
        assert np.isfinite(m.poses).all() and np.isfinite(m.transl).all()
        assert m.fps == FPS and m.description


def test_every_frame_inside_joint_limits(clips):
    for m in clips:
        assert zpose.within_limits(m.poses).all(), m.name


def test_clips_are_smooth(clips):
    for m in clips:
        for j in range(skeleton.HUMAN.num_joints):
            r = Rotation.from_rotvec(m.poses[:, j].astype(np.float64))
            step = r[:-1].inv() * r[1:]  # local rotation from one frame to the next
            speed = np.degrees(step.magnitude())
            accel = np.degrees((step[:-1].inv() * step[1:]).magnitude())
            assert speed.max() <= MAX_SPEED_DEG, (m.name, skeleton.HUMAN.joint_names[j], speed.max())
            assert accel.max() <= MAX_ACCEL_DEG, (m.name, skeleton.HUMAN.joint_names[j], accel.max())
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
        assert min_pose_distance(mids[i : i + 1], others)[0] > 0.5, clips[i].name


def test_grounded_clips_keep_a_foot_on_the_floor(clips):
    flying = {"climb", "jump", "run", "hop", "jumping_jacks", "basketball_shot"}
    for m in clips:
        low = clips_lang.contact_points(m.poses)[..., 1].min(axis=1) + m.transl[:, 1]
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
    d = min_pose_distance(p, p)
    np.testing.assert_allclose(d, 0.0, atol=0.05)
    # One joint turned by 42 degrees: the mean over 21 joints is 2 degrees.
    q = p[:1].copy()
    r = Rotation.from_rotvec(q[0, 7]) * Rotation.from_euler("x", 42, degrees=True)
    q[0, 7] = r.as_rotvec()
    assert min_pose_distance(q, p[:1])[0] == pytest.approx(2.0, abs=0.05)
    with pytest.raises(ValueError):
        min_pose_distance(p[:, :5], p)
    with pytest.raises(ValueError):
        min_pose_distance(p.reshape(6, -1), p)


@pytest.mark.slow
def test_training_poses_are_far_from_every_test_frame():
    test = M.test_frames()
    # The pose module's training poses (independent samples) ...
    d = min_pose_distance(zpose.sample_poses(3000, seed=11), test)
    assert d.min() > TM.DISJOINT_THRESHOLD_DEG
    # ... and the training motion frames, which the rule filters.
    frames = TM.train_motion_frames(8, seed=5)
    assert frames.shape[1:] == (skeleton.HUMAN.num_joints, 3) and frames.dtype == np.float32
    assert len(frames) >= 8 * TM.MIN_FRAMES // 2
    assert min_pose_distance(frames, test).min() >= TM.DISJOINT_THRESHOLD_DEG
    assert zpose.within_limits(frames).all()


def test_training_motions_are_smooth_and_seeded():
    a = TM.train_motions(4, seed=1)
    b = TM.train_motions(4, seed=1)
    c = TM.train_motions(4, seed=2)
    assert [m.name for m in a] == [m.name for m in b]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.poses, y.poses)
    assert not np.array_equal(a[0].poses, c[0].poses)
    assert {m.name.split("-")[1] for m in a} == {"keyframe", "oscillation"}
    assert not set(m.name for m in a) & set(M.TEST_MOTIONS)
    with pytest.raises(ValueError):
        TM.train_motions(-1, seed=0)


@pytest.mark.slow
def test_build_motion_set(tmp_path):
    counts = build_motion_set(tmp_path, "fast", seed=500)
    with np.load(tmp_path / "motions.npz") as z:
        assert list(z["names"]) == list(M.TEST_MOTIONS)
        assert int(z["length"].sum()) == len(z["poses"]) == counts["test_frames"]
        s, k = int(z["start"][3]), int(z["length"][3])
        np.testing.assert_array_equal(z["poses"][s : s + k], M.test_motion(M.TEST_MOTIONS[3]).poses)
        assert len(z["train_poses"]) == counts["train_frames"] > 0
        assert int(z["train_length"].sum()) == len(z["train_poses"])
        # The stored training clips are the generator's, in order.
        first = TM.train_motions(2, seed=500)
        n0 = first[0].num_frames + first[1].num_frames
        np.testing.assert_array_equal(z["train_poses"][:n0], np.concatenate([m.poses for m in first]))


def test_contacts_are_read_off_the_average_human_and_strip():
    from zptlib.core.body import average_human

    human = average_human()
    rest, contacts = clips_lang.avatar_contacts()
    np.testing.assert_array_equal(rest, human.joints)
    # Toe tips in front of the heels, on the sole; kneecaps in front of the knees.
    for side in range(2):
        (_, toe), (_, heel), (kj, knee) = contacts[3 * side : 3 * side + 3]
        assert toe[2] > heel[2] + 0.15 and max(toe[1], heel[1]) < 0.03
        assert knee[2] > human.joints[kj, 2] + 0.03
    jump = M.test_motion("jump")
    strip = motion_strip(jump, 3, human)
    assert strip.vertices.shape == (3, human.num_vertices, 3) and len(strip.meshes()) == 3
    assert np.all(np.diff(strip.frames) > 0)  # in time order

    # The frames are the clip's extremes: the most distinct poses, not evenly spaced ones.
    def spread(idx, m=jump):
        return min(min_pose_distance(m.poses[[i]], m.poses[[j]])[0] for i in idx for j in idx if i < j)

    even = np.linspace(0, jump.num_frames - 1, 3).round().astype(int)
    assert spread(strip.frames) >= spread(even)
    # The dance's evenly spaced frames fell on the zeros of its waves (near-identical poses).
    dance = M.test_motion("dance")
    even = np.linspace(0, dance.num_frames - 1, 5).round().astype(int)
    assert spread(extreme_frames(dance, 5), dance) > 2 * spread(even, dance)
    with pytest.raises(ValueError):
        motion_strip(jump, 0, human)


def test_clap_brings_the_hands_together_without_crossing(avatar):
    from zptlib.core.skeleton import HUMAN

    clap = M.test_motion("clap")
    v = zpose.pose_character(avatar, clap.poses, clap.transl).vertices.numpy()
    lab = avatar.part_labels()
    inner_left = v[:, lab == HUMAN.part_index("hand.L"), 0].min(axis=1)  # the left palm's side
    inner_right = v[:, lab == HUMAN.part_index("hand.R"), 0].max(axis=1)
    assert inner_left.min() > -0.002 and inner_right.max() < 0.002  # no hand passes the midline
    assert inner_left.min() < 0.015  # the palms meet
    # Four claps: four separate times the hands come within 2 cm of each other.
    close = (inner_left - inner_right) < 0.04
    assert int(np.sum(close[1:] & ~close[:-1])) == 4
