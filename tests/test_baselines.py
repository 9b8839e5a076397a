"""Tests of zptlib/models/baselines.py."""

import numpy as np
import pytest


@pytest.mark.slow
def test_nearest_point_parts_labels_the_reference_itself():
    from zptlib.models.baselines import nearest_point_parts, reference_human

    ref = reference_human()
    res = nearest_point_parts(ref.vertices * 1.3)  # a scaled copy stands on the same ground
    assert res.scale == pytest.approx(1.3)
    assert (res.labels == ref.part_labels()).mean() > 0.999
    with pytest.raises(ValueError):
        nearest_point_parts(np.zeros((5, 2)))


def test_skinning_transfer_of_the_reference_is_its_own_lbs():
    from zptlib.models.baselines import reference_human, skinning_transfer
    from zptlib.core.pose import pose_character

    ref = reference_human()
    pose = np.random.default_rng(0).normal(0.0, 0.3, (3, 21, 3)).astype(np.float32)
    want = pose_character(ref, pose).vertices.numpy()
    # Unsmoothed, every vertex finds itself: the reference's own rig, exactly (scaled 1.3x).
    st = skinning_transfer((ref.vertices * 1.3, ref.faces), smooth_radius=0)
    assert st.scale == pytest.approx(1.3) and st.smoothing_rounds == 0
    np.testing.assert_allclose(st.pose(pose), want * 1.3, atol=1e-5)
    # Smoothed: weights still sum to one and the pose stays close (smoothing only moves borders).
    sm = skinning_transfer(ref)
    assert sm.smoothing_rounds > 0
    np.testing.assert_allclose(sm.character.weights.sum(1), 1.0, atol=1e-5)
    assert np.abs(sm.pose(pose) - want).max() < 0.05
    assert np.abs(sm.pose(np.zeros((21, 3), np.float32))[0] - ref.vertices).max() < 1e-5


def test_skinning_transfer_keeps_vertex_order_and_follows_the_feet():
    from zptlib.models.baselines import reference_human, skinning_transfer

    ref = reference_human()
    rng = np.random.default_rng(1)
    perm = rng.permutation(len(ref.vertices))
    inv = np.argsort(perm)
    v = ref.vertices[perm] * 0.5 + np.array([0.0, 0.2, 0.0])  # half size, standing 20 cm up
    st = skinning_transfer((v, inv[ref.faces]), smooth_radius=0)
    np.testing.assert_allclose(st.character.vertices, v, atol=1e-6)
    np.testing.assert_allclose(st.character.weights, ref.weights[perm], atol=1e-6)
    np.testing.assert_allclose(st.character.joints, ref.joints * 0.5 + np.array([0.0, 0.2, 0.0]), atol=1e-5)


def test_skinning_transfer_bad_input():
    from zptlib.models.baselines import skinning_transfer

    v = np.zeros((4, 3))
    v[0, 0] = np.nan
    with pytest.raises(ValueError):
        skinning_transfer((v, np.array([[0, 1, 2], [0, 2, 3]])))
