"""Tests of zptlib/fitting/part_registration.py."""

import numpy as np
import pytest


def _big_head(ref, factor=1.6):
    """The reference with its head part scaled about the neck base and the body lowered under it:
    a chibi-like character whose exact labels are the reference's."""
    v = np.asarray(ref.vertices, np.float64).copy()
    lab = ref.part_labels()
    head = lab == ref.skeleton.part_names.index("head")
    base = v[head][v[head][:, 1].argmin()]
    v[head] = base + factor * (v[head] - base)
    return v, lab


def test_the_reference_itself_is_human_like_and_keeps_its_labels():
    from zptlib.models.baselines import reference_human
    from zptlib.fitting.part_registration import human_like_distance, refine_parts

    ref = reference_human()
    assert human_like_distance(ref.vertices * 1.2) < 1e-6  # float32 round-off of the scaled copy
    K = ref.skeleton.num_parts
    uniform = np.full((len(ref.vertices), K), 1.0 / K)
    out = refine_parts(ref.vertices * 1.2, uniform, np.zeros(len(ref.vertices), np.int64))
    assert out.method == "nearest-point"
    assert (out.labels == ref.part_labels()).mean() > 0.999


def test_registration_follows_the_guide_onto_a_big_head():
    from zptlib.models.baselines import nearest_point_parts, reference_human
    from zptlib.fitting.part_registration import human_like_distance, register_reference

    ref = reference_human()
    v, gt = _big_head(ref)
    assert human_like_distance(v) > 0.01  # not human-like: the registration path
    plain = (nearest_point_parts(v).labels == gt).mean()
    # A guide wrong where P errs, along the part borders: a vertex within 3 cm of another part
    # takes that part (about 9 % of the vertices).
    from scipy.spatial import cKDTree

    guide = gt.copy()
    for i, near in enumerate(cKDTree(v).query_ball_point(v, 0.03)):
        other = [j for j in near if gt[j] != gt[i]]
        if other:
            guide[i] = gt[other[0]]
    assert 0.85 < (guide == gt).mean() < 0.95
    moved, lab = register_reference(v, guide, iterations=3)
    assert moved.shape == ref.vertices.shape
    got = (lab == gt).mean()
    assert got > 0.99 and got > plain + 0.1, (got, plain)


def test_reference_part_prior_against_a_loop():
    from zptlib.fitting.part_registration import reference_part_prior

    rng = np.random.default_rng(1)
    v, r = rng.normal(size=(40, 3)), rng.normal(size=(60, 3))
    rl = rng.integers(0, 5, 60)
    q = reference_part_prior(v, r, rl, 2.0, 5, kernel=0.2, confidence=0.3, neighbours=4)
    for i in range(len(v)):
        d = np.linalg.norm(r - v[i], axis=1)
        nn = np.argsort(d)[:4]
        w = np.exp(-((d[nn] / 2.0 / 0.2) ** 2))
        hist = np.bincount(rl[nn], weights=w, minlength=5)
        hist = hist / hist.sum() if hist.sum() > 0 else np.full(5, 0.2)
        c = np.exp(-((d[nn[0]] / 2.0 / 0.3) ** 2))
        np.testing.assert_allclose(q[i], c * hist + (1 - c) / 5, atol=1e-12)
    np.testing.assert_allclose(q.sum(1), 1.0)
    far = reference_part_prior(v + 100.0, r, rl, 2.0, 5)
    np.testing.assert_allclose(far, 0.2)  # far from the reference the prior says nothing


def test_refine_parts_sharpens_a_vague_head_and_keeps_a_sure_one():
    from zptlib.models.baselines import reference_human
    from zptlib.fitting.part_registration import PartRegistrationConfig, refine_parts

    ref = reference_human()
    v, gt = _big_head(ref)
    K = ref.skeleton.num_parts
    # A sure P (one-hot, right everywhere): the fusion cannot overrule it.
    sure = np.eye(K)[gt] * 0.999 + 0.001 / K
    cfg = PartRegistrationConfig(prior_weight=1.0)
    out = refine_parts(v, sure, gt, config=cfg)
    assert out.method == "registered" and out.probabilities.shape == (len(v), K)
    assert (out.labels == gt).mean() > 0.995
    # A vague P (right, but only slightly above uniform): the registered reference decides the rest.
    vague = np.full((len(v), K), 1.0) + 0.2 * np.eye(K)[gt]
    vague /= vague.sum(1, keepdims=True)
    wrong = gt.copy()
    wrong[::5] = 0
    out = refine_parts(v, vague, wrong, config=cfg)
    assert (out.labels == gt).mean() > 0.97
    # The default (prior weight 0) keeps P's labels of a character that is not human-like.
    out = refine_parts(v, vague, wrong)
    assert out.method == "P" and np.array_equal(out.labels, wrong) and out.reference_vertices is None


def test_bad_input_is_refused():
    from zptlib.fitting.part_registration import PartRegistrationConfig, refine_parts, register_reference

    with pytest.raises(ValueError, match="probabilities"):
        refine_parts(np.zeros((4, 3)) + np.arange(4)[:, None], np.zeros((4, 3)), np.zeros(4, np.int64))
    with pytest.raises(ValueError, match="labels"):
        register_reference(np.random.default_rng(0).normal(size=(20, 3)), np.zeros(3, np.int64))
    with pytest.raises(ValueError, match="labels"):
        register_reference(np.random.default_rng(0).normal(size=(20, 3)), np.full(20, 99))
    with pytest.raises(ValueError, match="NaN"):
        register_reference(np.full((20, 3), np.nan), np.zeros(20, np.int64))
    with pytest.raises(ValueError):
        PartRegistrationConfig(iterations=0)
    with pytest.raises(ValueError):
        PartRegistrationConfig(scale_range=(2.0, 3.0))
