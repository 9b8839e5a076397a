"""zptlib.core.quadruped: the committed quadruped assets are the generators' own, the body length and the
checkpoint lookup."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from zptlib.core import quadruped as Q
from zptlib.core.skeleton import QUADRUPED


def test_committed_test_poses_are_the_generators():
    from data_gen.quadruped_motions import QUADRUPED_CLIPS, quadruped_test_poses

    ours, theirs = Q.quadruped_test_poses(), quadruped_test_poses(500, 0)
    assert Q.CLIPS == tuple(QUADRUPED_CLIPS)
    np.testing.assert_array_equal(ours.poses, theirs.poses)
    np.testing.assert_array_equal(ours.source, theirs.source)
    np.testing.assert_array_equal(ours.frame, theirs.frame)
    assert ours.poses.shape == (500, QUADRUPED.num_joints, 3) and ours.poses.dtype == np.float32
    # A fresh copy each call: a caller cannot change the committed poses.
    ours.poses[:] = 0
    assert np.abs(Q.quadruped_test_poses().poses).max() > 0.1


def test_clip_poses_are_the_scripted_clips_in_frame_order():
    from data_gen.quadruped_motions import scripted_clip

    for name in ("walk", "tail_wag"):
        np.testing.assert_array_equal(Q.clip_poses(name), scripted_clip(name).poses)
    assert sum(len(Q.clip_poses(n)) for n in Q.CLIPS) == 403  # docs/quadrupeds.md
    with pytest.raises(ValueError, match="unknown quadruped clip 'moonwalk'.*walk"):
        Q.clip_poses("moonwalk")


def test_committed_avatar_is_the_average_quadruped():
    from data_gen.quadrupeds import average_quadruped

    ours, theirs = Q.average_quadruped(), average_quadruped()
    assert ours.skeleton.name == "quadruped" and ours.name == "average-quadruped"
    np.testing.assert_array_equal(ours.vertices, theirs.vertices)
    np.testing.assert_array_equal(ours.faces, theirs.faces)
    np.testing.assert_allclose(ours.joints, theirs.joints, atol=1e-6)
    np.testing.assert_allclose(ours.weights, theirs.weights, atol=2e-3)  # stored as float16


def test_body_length_is_the_frames_one_metre_and_slow_reference():
    a = Q.average_quadruped()
    assert Q.body_length(a) == pytest.approx(1.0, abs=2e-3)  # the quadruped frame's scale
    # Slow obvious reference: per vertex, the summed weight of the tail joints.
    tail = [j for j, n in enumerate(QUADRUPED.joint_names) if n.startswith("tail")]
    w = a.weights.astype(np.float64)
    mask = np.array([sum(w[v, j] for j in tail) >= 0.5 for v in range(len(w))])
    np.testing.assert_array_equal(Q.tail_mask(a), mask)
    assert 0 < mask.sum() < 0.2 * len(mask)
    z = a.vertices[~mask, 2]
    assert Q.body_length(a) == pytest.approx(float(z.max() - z.min()))
    # The tail sticks out behind the rump: the whole extent is longer.
    assert np.ptp(a.vertices[:, 2]) > Q.body_length(a) + 0.05


def test_pose_checkpoint_errors_name_the_training_command(tmp_path, monkeypatch):
    monkeypatch.setenv(Q.CHECKPOINT_ENV, str(tmp_path / "missing.pt"))
    with pytest.raises(FileNotFoundError, match="train_pose --preset full --skeleton quadruped"):
        Q.pose_checkpoint()
    human = tmp_path / "human.pt"
    torch.save({"config": {"model": {}, "shape_checkpoint": "checkpoints/shape.pt"}}, human)
    with pytest.raises(ValueError, match="'human' skeleton, not a quadruped"):
        Q.pose_checkpoint(human)
    orphan = tmp_path / "orphan.pt"
    torch.save(
        {"config": {"model": {"skeleton": "quadruped"}, "shape_checkpoint": str(tmp_path / "no.pt")}}, orphan
    )
    with pytest.raises(FileNotFoundError, match="shape checkpoint .* missing; train it with"):
        Q.pose_checkpoint(orphan)


def test_pose_labels_and_subset():
    t = Q.quadruped_test_poses()
    idx = np.array([0, 72, 499])
    s = t.subset(idx)
    assert len(s) == 3 and s.labels() == ["walk 0", "trot 0", "sampled 0"]
    np.testing.assert_array_equal(s.poses, t.poses[idx])
