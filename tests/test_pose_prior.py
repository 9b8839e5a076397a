"""Tests of zptlib/models/pose_prior.py against the committed checkpoint (checkpoints/pose_prior.pt)."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from zptlib.core import lbs, pose, skeleton
from data_gen.motions import test_motions
from zptlib.models.pose_prior import (
    CHECKPOINT,
    LATENT_DIM,
    QUADRUPED_CHECKPOINT,
    load_checkpoint,
    load_pose_prior,
)

J = skeleton.HUMAN.num_joints


@pytest.fixture(scope="module")
def test_clips():
    return test_motions()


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


# ------------------------------------------------------------------------------------------------
# The committed checkpoint
# ------------------------------------------------------------------------------------------------


def test_checkpoint_contents_and_load_time():
    assert CHECKPOINT.stat().st_size < 5e6
    ck = load_checkpoint()
    for key in (
        "config",
        "state_dict",
        "data_manifest_hash",
        "command",
        "final_losses",
        "data",
        "wall_time_s",
    ):
        assert key in ck, key
    assert ck["complete"] and ck["config"]["latent_dim"] == LATENT_DIM == 32
    # The command as it was run (before the layered package: zptlib.train_pose_prior).
    assert ck["command"].startswith(
        ("python -m zptlib.train.train_pose_prior", "python -m zptlib.train_pose_prior")
    )
    assert ck["data"]["n_total"] >= ck["config"]["n_sampled_poses"]
    assert np.isfinite(ck["final_losses"]["val_rec_cm2"])
    from zptlib.models.pose_prior import _load_cached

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
    assert spread[skeleton.HUMAN.joint_index("upperarm.L")].max() > 10
    assert spread[skeleton.HUMAN.joint_index("upperleg.R")].max() > 10


def test_held_out_sampled_poses_reconstruct(prior):
    p = pose.sample_poses(256, seed=12345)
    assert _mpjpe_cm(prior, prior.decode(prior.encode(p)), p) < 3.0


def test_test_motion_frames_reconstruct_under_3cm(prior, test_clips):
    frames = np.concatenate([_clip_poses(test_clips, k)[::8] for k in range(0, len(test_clips), 4)])
    err = _mpjpe_cm(prior, prior.decode(prior.encode(frames)), frames)
    assert err < 3.0, err


# ------------------------------------------------------------------------------------------------
# The committed quadruped prior (issue (H))
# ------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def quadruped_prior():
    return load_pose_prior(QUADRUPED_CHECKPOINT)


def test_quadruped_checkpoint_is_over_the_quadruped_skeleton(quadruped_prior):
    ck = load_checkpoint(QUADRUPED_CHECKPOINT)
    assert QUADRUPED_CHECKPOINT.stat().st_size < 5e6 and ck["complete"]
    assert ck["config"]["skeleton"] == "quadruped" and ck["config"]["n_motion_clips"] == 0
    assert "--skeleton quadruped" in ck["command"] and ck["data"]["extra_poses"]["n"] >= 34 * 1000
    assert quadruped_prior.skeleton is skeleton.QUADRUPED
    s = quadruped_prior.sample(2000, seed=11)
    assert s.poses.shape == (2000, skeleton.QUADRUPED.num_joints, 3)
    assert pose.within_limits(s.poses, skel=skeleton.QUADRUPED).mean() >= 0.99
    # The human prior is untouched by the second skeleton.
    assert load_pose_prior().skeleton is skeleton.HUMAN


def test_quadruped_prior_reconstructs_held_out_poses_and_the_hippo_clips(quadruped_prior):
    from data_gen.quadruped_motions import quadruped_test_clips

    q = quadruped_prior
    held = pose.sample_poses(256, seed=12345, skel=skeleton.QUADRUPED)
    assert _mpjpe_cm(q, q.decode(q.encode(held)), held) < 3.0
    frames = np.concatenate([m.poses[::6] for m in quadruped_test_clips()])  # never seen in training
    assert _mpjpe_cm(q, q.decode(q.encode(frames)), frames) < 3.0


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
