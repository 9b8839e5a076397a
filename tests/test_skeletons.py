"""zptlib.pipeline.skeletons: one plan per skeleton, looked up instead of branched on."""

from __future__ import annotations

import numpy as np
import pytest

from zptlib.core.quadruped import CLIPS, average_quadruped
from zptlib.core.skeleton import get as get_skeleton
from zptlib.pipeline import skeletons as S
from zptlib.pipeline.config import METHODS, SKELETON_METHODS, SourcePose, TransferConfig


def test_every_plan_is_a_skeleton_with_known_methods():
    assert set(S.PLANS) == set(SKELETON_METHODS)
    for name, p in S.PLANS.items():
        assert p.name == name and get_skeleton(name).name == name
        assert p.methods == SKELETON_METHODS[name] and set(p.methods) <= set(METHODS)
    assert S.plan("human") is S.PLANS["human"]


def test_auto_and_unknown_skeletons_are_refused_with_the_choices():
    for bad in ("auto", "dragon"):
        with pytest.raises(ValueError, match="human.*quadruped"):
            S.plan(bad)


def test_a_method_without_modules_for_the_skeleton_is_refused_early():
    with pytest.raises(ValueError, match="no quadruped module.*ours"):
        TransferConfig(skeleton="quadruped", method="paper-recipe")
    with pytest.raises(ValueError, match="no quadruped module"):
        S.load_models(method="paper-recipe", skeleton="quadruped")


def test_each_plan_lists_its_own_clips():
    assert [n for n, _ in S.list_motions("quadruped")] == list(CLIPS)
    assert all(frames > 0 for _, frames in S.list_motions("quadruped"))


def test_resolve_pose_follows_the_prior_skeleton():
    from zptlib.models.pose_prior import QUADRUPED_CHECKPOINT, load_pose_prior

    prior = load_pose_prior(QUADRUPED_CHECKPOINT)
    codes = np.zeros((2, prior.cfg.latent_dim), np.float32)
    src = S.resolve_pose(codes, prior=prior)
    assert src.kind == "code" and src.avatar_posed.shape == (2, average_quadruped().num_vertices, 3)
    human = S.resolve_pose(np.zeros((1, 32), np.float32))
    assert human.avatar_posed.shape[1] != average_quadruped().num_vertices
    with pytest.raises(ValueError, match="BVH files are read as human skeletons"):
        S.resolve_pose("walk.bvh", prior=prior)


def _source(frames: int) -> SourcePose:
    z = np.zeros((frames, 3), np.float32)
    return SourcePose(np.zeros((frames, 32), np.float32), np.zeros((frames, 21, 3), np.float32), z,
                      np.zeros((frames, 4, 3), np.float32), "code")  # fmt: skip


def test_the_quadruped_plan_keeps_every_frame_on_the_floor_without_travel():
    rng = np.random.default_rng(0)
    posed = rng.normal(size=(3, 50, 3)).astype(np.float32)
    out = S.PLANS["quadruped"].place(posed, _source(3), None)
    np.testing.assert_allclose(out[..., 1].min(axis=1), 0.0, atol=1e-6)
    np.testing.assert_array_equal(out[..., [0, 2]], posed[..., [0, 2]])  # no travel is stored
    assert out is not posed and np.isfinite(out).all()


def test_the_quadruped_plan_moves_an_animal_by_its_sources_travel():
    from dataclasses import replace

    from zptlib.core.quadruped import body_length

    rng = np.random.default_rng(1)
    posed = rng.normal(size=(3, 50, 3)).astype(np.float32)
    tr = np.array([[0.5, 0.2, 1.0], [0.7, 0.9, 1.0], [0.5, 0.2, 3.0]], np.float32)  # metres of the avatar
    out = S.PLANS["quadruped"].place(posed, replace(_source(3), transl=tr), None)
    np.testing.assert_allclose(
        out[..., 1].min(axis=1), 0.0, atol=1e-6
    )  # height: the floor's, not the travel's
    step = (tr[:, [0, 2]] - tr[:1, [0, 2]]) / body_length(average_quadruped())  # to the 1 m body
    np.testing.assert_allclose(out[..., [0, 2]] - posed[..., [0, 2]], np.broadcast_to(step[:, None], (3, 50, 2)),
                               atol=1e-6)  # fmt: skip
