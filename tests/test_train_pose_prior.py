"""The pose-prior trainer (zptlib/train/train_pose_prior.py) over another skeleton: the quadruped's."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from data_gen.quadrupeds import average_quadruped, measure
from zptlib.core import lbs, pose
from zptlib.models.pose_prior import PosePrior, PosePriorConfig
from zptlib.core.skeleton import HUMAN, QUADRUPED
from zptlib.train.train_pose_prior import main, train, training_poses

TINY = PosePriorConfig(hidden=64, n_layers=1, n_sampled_poses=512, n_motion_clips=0, steps=500, batch_size=64,
                       lr=3e-3, kl_warmup=0.0, checkpoint_every=10_000, skeleton="quadruped")  # fmt: skip


@pytest.fixture(scope="module")
def dog():
    """The quadruped prior's avatar (a dog-like mean of the training families)."""
    return average_quadruped()


def test_the_average_quadruped_is_in_the_quadruped_frame(dog):
    m = measure(dog)
    assert dog.skeleton is QUADRUPED and dog.name == "average-quadruped" and m.closed
    assert abs(m.body_length - 1.0) < 1e-4 and abs(float(dog.vertices[:, 1].min())) < 1e-3
    assert dog.joints[QUADRUPED.joint_index("head"), 2] > dog.joints[QUADRUPED.joint_index("tail_1"), 2]


def test_unknown_skeleton_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown skeleton"):
        PosePriorConfig(skeleton="octopus")


def test_a_quadruped_prior_has_the_quadruped_shapes_and_limits(dog):
    torch.manual_seed(0)
    prior = PosePrior(TINY, dog.joints)
    assert prior.skeleton is QUADRUPED and prior.rest_joints.shape == (QUADRUPED.num_joints, 3)
    s = prior.sample(64, seed=0)
    assert s.poses.shape == (64, QUADRUPED.num_joints, 3)
    # Decoded poses lie inside the quadruped's own limits by construction (not the human's).
    assert pose.within_limits(s.poses, tol_deg=1e-2, skel=QUADRUPED).all()
    with pytest.raises(ValueError, match="quadruped skeleton"):
        prior.encode(np.zeros((HUMAN.num_joints, 3), np.float32))
    with pytest.raises(ValueError, match="rest_joints"):
        PosePrior(TINY, np.zeros((HUMAN.num_joints, 3), np.float32))


def test_training_poses_of_a_quadruped_are_inside_its_limits():
    poses, desc = training_poses(TINY)
    assert poses.shape == (TINY.n_sampled_poses, QUADRUPED.num_joints, 3)
    assert desc["skeleton"] == "quadruped" and desc["train_motion_frames"] is None
    assert pose.within_limits(poses, tol_deg=1e-2, skel=QUADRUPED).all()
    with pytest.raises(ValueError, match="human clips"):
        training_poses(replace(TINY, n_motion_clips=4))


@pytest.mark.slow
def test_a_quadruped_prior_trains_and_reconstructs_better_than_at_start(dog, tmp_path):
    out = tmp_path / "prior.pt"
    got: list = []
    final = train(TINY, out, "test", progress=False, rest_joints=dog.joints, model_out=got)
    assert out.exists() and np.isfinite(final["val_rec_cm2"])
    prior = got[0].eval()
    held = torch.as_tensor(pose.sample_poses(256, seed=77, skel=QUADRUPED))
    rot = lbs.axis_angle_to_matrix(held)
    with torch.no_grad():
        torch.manual_seed(0)
        fresh = PosePrior(TINY, dog.joints)
        err = [(p.fk(p.decode_rotmats(p.encode_rotmats(rot)[0]))[0] - p.fk(rot)[0]).norm(dim=-1).mean()
               for p in (fresh, prior)]  # fmt: skip
    assert float(err[1]) < 0.6 * float(err[0])  # training halves (at least) the joint error
    with pytest.raises(ValueError, match="avatar"):
        train(TINY, tmp_path / "x.pt", "test", progress=False)  # no rest joints for a quadruped


def test_extra_poses_are_added_and_checked(tmp_path):
    gaits = pose.sample_poses(40, seed=5, skel=QUADRUPED)
    np.savez(tmp_path / "g.npz", poses=gaits)
    poses, desc = training_poses(TINY, extra=tmp_path / "g.npz")
    assert len(poses) == TINY.n_sampled_poses + 40 and desc["extra_poses"]["n"] == 40
    np.testing.assert_array_equal(poses[-40:], gaits)
    bad = gaits.copy()
    bad[:, QUADRUPED.joint_index("front_lower.L")] = [0.0, 0.0, 3.0]  # a knee turned 170 degrees sideways
    np.savez(tmp_path / "bad.npz", poses=bad)
    with pytest.raises(ValueError, match="outside"):
        training_poses(TINY, extra=tmp_path / "bad.npz")
    np.savez(tmp_path / "human.npz", poses=pose.sample_poses(4, seed=0))
    with pytest.raises(ValueError, match="must be"):
        training_poses(TINY, extra=tmp_path / "human.npz")


def test_cli_needs_a_quadruped_avatar(dog, tmp_path):
    with pytest.raises(SystemExit):
        main(["--skeleton", "quadruped", "--out", str(tmp_path / "a.pt"), "--steps", "1", "--no-progress"])
    human = tmp_path / "human.npz"
    from tests.pose_helpers import box_character

    box_character("box").save(human)
    with pytest.raises(SystemExit):
        main(
            [
                "--skeleton",
                "quadruped",
                "--avatar",
                str(human),
                "--out",
                str(tmp_path / "b.pt"),
                "--steps",
                "1",
            ]
        )
    saved = tmp_path / "dog.npz"
    dog.save(saved)
    assert main(["--skeleton", "quadruped", "--avatar", str(saved), "--preset", "fast", "--steps", "2",
                 "--out", str(tmp_path / "c.pt"), "--no-progress"]) == 0  # fmt: skip
    from zptlib.models.pose_prior import load_checkpoint

    ck = load_checkpoint(tmp_path / "c.pt")
    assert ck["config"]["skeleton"] == "quadruped" and ck["config"]["n_motion_clips"] == 0
