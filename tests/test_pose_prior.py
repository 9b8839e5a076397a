"""Tests of zptlib.pose_prior against the committed checkpoint (checkpoints/pose_prior.pt)."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from zptlib import lbs, pose, skeleton
from zptlib.pose_prior import (
    CHECKPOINT,
    LATENT_DIM,
    PoseFit,
    euler_to_matrix,
    fit_pose_code,
    fk_joints_rotations,
    initial_pose,
    load_checkpoint,
    load_pose_prior,
    matrix_to_axis_angle,
)

J = skeleton.NUM_JOINTS


@pytest.fixture(scope="module")
def prior():
    return load_pose_prior()


@pytest.fixture(scope="module")
def human():
    from data_gen.anny_body import average_human

    return average_human()


@pytest.fixture(scope="module")
def test_clips():
    motions = pytest.importorskip("data_gen.motions")
    return motions.test_motions()


def _clip_poses(clips, k: int) -> np.ndarray:
    """(F, 21, 3) poses of the k-th test clip, whatever container test_motions() returns."""
    clip = list(clips.values())[k] if isinstance(clips, dict) else clips[k]
    return np.asarray(getattr(clip, "poses", clip), dtype=np.float32)


def _mpjpe_cm(prior, a: np.ndarray, b: np.ndarray) -> float:
    ja = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(a)))[0]
    jb = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(b)))[0]
    return float((ja - jb).norm(dim=-1).mean()) * 100


# ------------------------------------------------------------------------------------------------
# Building blocks
# ------------------------------------------------------------------------------------------------


def test_euler_to_matrix_matches_axis_angle():
    p = pose.sample_poses(64, seed=5)
    e = np.radians(pose.axis_angle_to_euler(p)).astype(np.float32)
    R = euler_to_matrix(torch.as_tensor(e))
    assert torch.allclose(R, lbs.axis_angle_to_matrix(torch.as_tensor(p)), atol=1e-5)
    assert np.allclose(matrix_to_axis_angle(R).numpy(), p, atol=1e-4)


def test_lean_fk_matches_lbs():
    p = torch.as_tensor(pose.sample_poses(8, seed=6))
    rest = torch.rand(J, 3)
    t = torch.randn(8, 3)
    R = lbs.axis_angle_to_matrix(p)
    G = lbs.forward_kinematics(R, rest, skeleton.PARENTS, t)
    pos, rot = fk_joints_rotations(R, rest, t)
    assert torch.allclose(pos, G[..., :3, 3], atol=1e-5) and torch.allclose(rot, G[..., :3, :3], atol=1e-6)


def test_initial_pose_recovers_pose_from_posed_mesh(prior, human):
    p = pose.sample_poses(4, seed=7)
    posed = pose.pose_character(human, p)
    guess = initial_pose(posed.joints.numpy(), human.joints, posed.vertices.numpy(), human)
    assert _mpjpe_cm(prior, guess, p) < 0.01  # inverting LBS is exact on an LBS target
    # From joints alone the swing of every bone is recovered, so the joints match exactly too.
    guess_j = initial_pose(posed.joints.numpy(), human.joints)
    assert _mpjpe_cm(prior, guess_j, p) < 0.01


# ------------------------------------------------------------------------------------------------
# The committed checkpoint
# ------------------------------------------------------------------------------------------------


def test_checkpoint_contents_and_load_time():
    assert CHECKPOINT.stat().st_size < 5e6
    ck = load_checkpoint()
    for key in ("config", "state_dict", "data_manifest_hash", "command", "final_losses", "data", "wall_time_s"):
        assert key in ck, key
    assert ck["complete"] and ck["config"]["latent_dim"] == LATENT_DIM == 32
    assert ck["command"].startswith("python -m zptlib.train_pose_prior")
    assert ck["data"]["n_total"] >= ck["config"]["n_sampled_poses"]
    assert np.isfinite(ck["final_losses"]["val_rec_cm2"])
    from zptlib.pose_prior import _load_cached

    t = time.perf_counter()
    _load_cached.__wrapped__(str(CHECKPOINT))  # bypass the cache: a cold load
    assert time.perf_counter() - t < 1.0


def test_same_seed_same_samples(prior):
    a, b, c = prior.sample(16, seed=3), prior.sample(16, seed=3), prior.sample(16, seed=4)
    assert np.array_equal(a.codes, b.codes) and np.array_equal(a.poses, b.poses)
    assert not np.allclose(a.poses, c.poses)
    assert a.codes.shape == (16, LATENT_DIM) and a.poses.shape == (16, J, 3) and a.poses.dtype == np.float32


def test_encode_decode_shapes_and_types(prior):
    p = pose.sample_poses(5, seed=1)
    z = prior.encode(p)
    assert isinstance(z, np.ndarray) and z.shape == (5, LATENT_DIM)
    assert prior.encode(p[0]).shape == (1, LATENT_DIM)
    out = prior.decode(z)
    assert isinstance(out, np.ndarray) and out.shape == (5, J, 3)
    zt = prior.encode(torch.as_tensor(p))
    assert isinstance(zt, torch.Tensor) and torch.allclose(zt, torch.as_tensor(z))
    assert isinstance(prior.decode(zt), torch.Tensor)


def test_decoded_samples_inside_joint_limits(prior):
    s = prior.sample(2000, seed=11)
    assert pose.within_limits(s.poses).mean() >= 0.99
    # Far outside the typical set too: the decoder's limit-aware output keeps every pose legal.
    wild = prior.sample(200, seed=12, temperature=3.0)
    assert pose.within_limits(wild.poses).mean() >= 0.99


def test_samples_are_diverse(prior):
    s = prior.sample(256, seed=13)
    spread = np.degrees(pose.axis_angle_to_euler(s.poses).std(axis=0))
    # The main arm and leg angles vary by tens of degrees: the decoder did not collapse to a mean pose.
    assert spread[skeleton.joint_index("upperarm.L")].max() > 10
    assert spread[skeleton.joint_index("upperleg.R")].max() > 10


def test_held_out_sampled_poses_reconstruct(prior):
    p = pose.sample_poses(256, seed=12345)
    assert _mpjpe_cm(prior, prior.decode(prior.encode(p)), p) < 3.0


def test_test_motion_frames_reconstruct_under_3cm(prior, test_clips):
    frames = np.concatenate([_clip_poses(test_clips, k)[::8] for k in range(0, len(test_clips), 4)])
    err = _mpjpe_cm(prior, prior.decode(prior.encode(frames)), frames)
    assert err < 3.0, err


def test_fit_pose_code_on_one_clip_under_2cm(prior, test_clips, human):
    clip = _clip_poses(test_clips, 0)
    posed = pose.pose_character(human, clip)
    t = time.perf_counter()
    fit = fit_pose_code(posed.joints.numpy(), posed.vertices.numpy(), model=prior, avatar=human)
    assert time.perf_counter() - t < 30.0  # seconds on a shared CPU; a few seconds alone
    assert isinstance(fit, PoseFit) and fit.codes.shape == (len(clip), LATENT_DIM)
    assert fit.mpjpe_cm < 2.0, fit.mpjpe_cm
    assert np.isfinite(fit.vertex_error).all()
    assert pose.within_limits(fit.poses).mean() >= 0.99


def test_fit_from_joints_only(prior):
    p = pose.sample_poses(6, seed=21)
    joints = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(p)))[0].numpy() + np.array([0.1, 0.0, -0.2], dtype=np.float32)
    fit = fit_pose_code(joints, model=prior)
    assert fit.mpjpe_cm < 2.0 and np.isnan(fit.vertex_error).all()
    assert np.allclose(fit.transl, [0.1, 0.0, -0.2], atol=1e-5)


# ------------------------------------------------------------------------------------------------
# Bad input
# ------------------------------------------------------------------------------------------------


def test_bad_input_raises_value_error(prior):
    with pytest.raises(ValueError):
        prior.encode(np.zeros((2, 20, 3)))
    bad = np.zeros((2, J, 3), dtype=np.float32)
    bad[0, 3, 1] = np.nan
    with pytest.raises(ValueError):
        prior.encode(bad)
    with pytest.raises(ValueError):
        prior.decode(np.zeros((2, 31)))
    with pytest.raises(ValueError):
        prior.decode(np.full((1, LATENT_DIM), np.inf))
    with pytest.raises(ValueError):
        prior.sample(-1, seed=0)
    with pytest.raises(ValueError):
        fit_pose_code(model=prior)
    with pytest.raises(ValueError):
        fit_pose_code(np.zeros((3, J, 2)), model=prior)
    nan_joints = np.zeros((1, J, 3))
    nan_joints[0, 0, 0] = np.nan
    with pytest.raises(ValueError):
        fit_pose_code(nan_joints, model=prior)
