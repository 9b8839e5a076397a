"""Tests of data_gen/val_motions.py: the hand-written validation clips (everyday motions, none a
test motion), held to the same invariants as the 28 test clips of data_gen/motions.py."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from data_gen import clips as clips_lang
from data_gen import motions as M
from data_gen import train_motions as TM
from data_gen import val_motions as V
from tests.test_motions import MAX_ACCEL_DEG, MAX_SPEED_DEG, MAX_STEP_M
from zptlib.core import pose as zpose
from zptlib.core import skeleton
from zptlib.core.pose import FPS, min_pose_distance


@pytest.fixture(scope="module")
def clips():
    return V.val_motions()


def test_names_lengths_and_no_test_motion(clips):
    assert [m.name for m in clips] == list(V.VAL_MOTIONS) and len(clips) == 10
    assert not set(V.VAL_MOTIONS) & set(M.TEST_MOTIONS)
    for m in clips:
        assert TM.MIN_FRAMES <= m.num_frames <= TM.MAX_FRAMES, m.name
        assert m.poses.shape == (m.num_frames, skeleton.HUMAN.num_joints, 3) and m.poses.dtype == np.float32
        assert np.isfinite(m.poses).all() and np.isfinite(m.transl).all()
        assert m.fps == FPS and m.description
        assert zpose.within_limits(m.poses).all(), m.name
    assert V.val_motion_frames().shape == (sum(m.num_frames for m in clips), skeleton.HUMAN.num_joints, 3)


def test_clips_are_smooth_grounded_and_move(clips):
    for m in clips:
        for j in range(skeleton.HUMAN.num_joints):
            r = Rotation.from_rotvec(m.poses[:, j].astype(np.float64))
            step = r[:-1].inv() * r[1:]
            assert np.degrees(step.magnitude()).max() <= MAX_SPEED_DEG, (m.name, j)
            assert np.degrees((step[:-1].inv() * step[1:]).magnitude()).max() <= MAX_ACCEL_DEG, (m.name, j)
        assert np.linalg.norm(np.diff(m.transl, axis=0), axis=1).max() <= MAX_STEP_M, m.name
        low = clips_lang.contact_points(m.poses)[..., 1].min(axis=1) + m.transl[:, 1]
        np.testing.assert_allclose(low, 0.0, atol=1e-4, err_msg=m.name)  # none of them leaves the floor
        r0 = Rotation.from_rotvec(m.poses[0].astype(np.float64))
        spread = max(np.degrees((r0.inv() * Rotation.from_rotvec(p.astype(np.float64))).magnitude()).max()
                     for p in m.poses)  # fmt: skip
        assert spread >= 20.0, m.name


def test_clips_are_other_motions_than_the_test_clips_and_milder_than_the_procedural_ones(clips):
    test = M.test_frames()
    # No validation clip is a test clip: on average over its frames, each lies more than 3 degrees
    # (mean joint-rotation distance) from the nearest test frame; some of its frames much more.
    for m in clips:
        d = min_pose_distance(m.poses, test)
        assert d.mean() > 3.0 and d.max() > 4.5, m.name
    overlap = V.test_overlap()
    assert 0.0 < overlap < 1.0
    assert overlap == pytest.approx(np.mean(min_pose_distance(V.val_motion_frames(), test) < 8.0))

    def mean_rotation(p):
        return float(np.degrees(np.linalg.norm(p, axis=-1)).mean())

    # What they are for: natural motion, nearer the rest pose than the procedural training clips.
    val, procedural = mean_rotation(V.val_motion_frames()), mean_rotation(TM.train_motion_frames(16, 9500))
    assert val < 0.6 * procedural
    assert np.array_equal(V.val_motion_frames(), V.val_motion_frames())  # same clips every time
