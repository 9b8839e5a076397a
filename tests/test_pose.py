import numpy as np
import pytest
import torch

from zptlib.core import skeleton
from zptlib.core.pose import (
    axis_angle_to_euler, clamp_to_limits, euler_to_axis_angle, limit_violation, pose_character,
    sample_poses, within_limits,
)  # fmt: skip


def test_sampled_poses_inside_limits_and_reproducible():
    p = sample_poses(2000, seed=7)
    assert p.shape == (2000, skeleton.HUMAN.num_joints, 3) and p.dtype == np.float32
    assert within_limits(p).all()
    assert np.array_equal(p, sample_poses(2000, seed=7))
    assert not np.array_equal(p, sample_poses(2000, seed=8))


def test_samples_reach_towards_every_limit():
    e = axis_angle_to_euler(sample_poses(5000, seed=0))
    lo = np.array([lim.lo for lim in skeleton.HUMAN.limits])
    hi = np.array([lim.hi for lim in skeleton.HUMAN.limits])
    span = hi - lo
    covered = (e.max(0) - e.min(0))[span > 0] / span[span > 0]
    assert covered.min() > 0.7


def test_euler_round_trip_is_exact_inside_limits():
    p = sample_poses(100, seed=3)
    assert np.allclose(euler_to_axis_angle(axis_angle_to_euler(p)), p, atol=1e-5)


def test_violation_and_clamp():
    p = sample_poses(4, seed=0)
    knee = skeleton.HUMAN.joint_index("lowerleg.L")
    p[0, knee] = [-1.0, 0.0, 0.0]  # knee bent backwards: 57 degrees outside
    v = limit_violation(p)
    assert v[0, knee].max() == pytest.approx(np.degrees(1.0), abs=1e-3)
    assert not within_limits(p)[0] and within_limits(p)[1:].all()
    assert within_limits(clamp_to_limits(p)).all()


def test_identity_pose_returns_rest_mesh(avatar):
    out = pose_character(avatar, np.zeros((skeleton.HUMAN.num_joints, 3), np.float32))
    assert out.vertices.shape == (1, avatar.num_vertices, 3)
    assert torch.allclose(out.vertices[0], torch.as_tensor(avatar.vertices), atol=1e-6)
    assert torch.allclose(out.joints[0], torch.as_tensor(avatar.joints), atol=1e-6)


def test_rigid_root_rotation_keeps_shape(avatar):
    pose = np.zeros((1, skeleton.HUMAN.num_joints, 3), np.float32)
    pose[0, 0] = [0.0, 0.6, 0.0]
    v = pose_character(avatar, pose).vertices[0].numpy()
    d0 = np.linalg.norm(avatar.vertices[:100] - avatar.vertices[100:200], axis=1)
    d1 = np.linalg.norm(v[:100] - v[100:200], axis=1)
    assert np.allclose(d0, d1, atol=1e-5)


def test_pose_is_differentiable(avatar):
    pose = torch.zeros(1, skeleton.HUMAN.num_joints, 3, requires_grad=True)
    pose_character(avatar, pose).vertices.sum().backward()
    assert torch.isfinite(pose.grad).all()


@pytest.mark.parametrize("bad", [np.zeros((2, 5, 3)), np.full((1, 21, 3), np.nan)])
def test_bad_pose_is_a_clear_error(avatar, bad):
    with pytest.raises(ValueError):
        pose_character(avatar, bad)
