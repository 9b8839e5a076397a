"""Tests of zptlib/pose_fit.py: geometric warm start and pose-code fitting with the committed prior."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from data_gen.motions import test_motion
from zptlib import lbs, pose
from zptlib.pose_fit import PoseFit, fit_pose_code, initial_pose
from zptlib.pose_prior import LATENT_DIM
from zptlib.skeleton import HUMAN

J = HUMAN.num_joints


def _mpjpe_cm(prior, a: np.ndarray, b: np.ndarray) -> float:
    ja = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(a)))[0]
    jb = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(b)))[0]
    return float((ja - jb).norm(dim=-1).mean()) * 100


def test_initial_pose_recovers_pose_from_posed_mesh(prior, avatar):
    p = pose.sample_poses(4, seed=7)
    posed = pose.pose_character(avatar, p)
    guess = initial_pose(posed.joints.numpy(), avatar.joints, posed.vertices.numpy(), avatar)
    assert _mpjpe_cm(prior, guess, p) < 0.01  # inverting LBS is exact on an LBS target
    # From joints alone the swing of every bone is recovered, so the joints match exactly too.
    guess_j = initial_pose(posed.joints.numpy(), avatar.joints)
    assert _mpjpe_cm(prior, guess_j, p) < 0.01


def test_fit_pose_code_on_one_clip_under_2cm(prior, avatar):
    clip = test_motion("walk").poses
    posed = pose.pose_character(avatar, clip)
    t = time.perf_counter()
    fit = fit_pose_code(posed.joints.numpy(), posed.vertices.numpy(), model=prior, avatar=avatar)
    assert time.perf_counter() - t < 30.0  # seconds on a shared CPU; a few seconds alone
    assert isinstance(fit, PoseFit) and fit.codes.shape == (len(clip), LATENT_DIM)
    assert fit.mpjpe_cm < 2.0, fit.mpjpe_cm
    assert np.isfinite(fit.vertex_error).all()
    assert pose.within_limits(fit.poses).mean() >= 0.99


def test_fit_from_joints_only(prior):
    p = pose.sample_poses(6, seed=21)
    joints = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(p)))[0].numpy() + np.array(
        [0.1, 0.0, -0.2], dtype=np.float32
    )
    fit = fit_pose_code(joints, model=prior)
    assert fit.mpjpe_cm < 2.0 and np.isnan(fit.vertex_error).all()
    assert np.allclose(fit.transl, [0.1, 0.0, -0.2], atol=1e-5)


def test_bad_input_raises_value_error(prior):
    with pytest.raises(ValueError):
        fit_pose_code(model=prior)
    with pytest.raises(ValueError):
        fit_pose_code(np.zeros((3, J, 2)), model=prior)
    nan_joints = np.zeros((1, J, 3))
    nan_joints[0, 0, 0] = np.nan
    with pytest.raises(ValueError):
        fit_pose_code(nan_joints, model=prior)
