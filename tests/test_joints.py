"""The joint regressor of the kinematic pose module: centroid features, the ridge fit, vertex areas."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.pose_helpers import box_character
from zptlib.models.joints import (
    centroid_features,
    feature_dim,
    fit_joint_regressor,
    point_masses,
    predict_joints,
)
from zptlib.core.skeleton import HUMAN


def _slow_features(x, w, a, parents):
    """One centroid at a time, in plain loops."""
    K = w.shape[1]
    c = []
    for k in range(K):
        m = sum(a[i] * w[i, k] for i in range(len(x)))
        c.append(sum(a[i] * w[i, k] * x[i] for i in range(len(x))) / m)
    b = []
    for k in range(1, K):
        m = sum(a[i] * w[i, k] * w[i, parents[k]] for i in range(len(x)))
        b.append(
            sum(a[i] * w[i, k] * w[i, parents[k]] * x[i] for i in range(len(x))) / m
            if m > 1e-9 * sum(a)
            else c[k]
        )
    return np.concatenate([np.ravel(c), np.ravel(b)])


def test_point_masses_are_vertex_areas_summing_to_one():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float) * 3.0  # units do not matter
    f = np.array([[0, 1, 2], [1, 3, 2]])
    m = point_masses(v, f)
    assert np.isclose(m.sum(), 1.0)
    assert np.allclose(m, [1 / 6, 2 / 6, 2 / 6, 1 / 6])  # a corner of one triangle or of two
    assert np.allclose(point_masses(v), 0.25)  # no faces: every vertex alike
    assert np.allclose(point_masses(v, np.array([[0, 0, 1]])), 0.25)  # only degenerate triangles


def test_centroid_features_against_a_slow_reference_and_without_seams():
    g = np.random.default_rng(0)
    x = g.normal(size=(40, 3))
    logits = g.normal(size=(40, HUMAN.num_joints)) * 2
    w = np.exp(logits) / np.exp(logits).sum(1, keepdims=True)
    a = g.uniform(0.5, 1.5, size=40)
    fast = centroid_features(
        torch.as_tensor(x), torch.as_tensor(w), torch.as_tensor(a), HUMAN.parents
    ).numpy()
    assert fast.shape == (feature_dim(HUMAN.num_joints),)
    assert np.allclose(fast, _slow_features(x, w, a, HUMAN.parents))
    # Rigid skinning: no seam anywhere, so every seam feature is its bone's centroid.
    hard = np.eye(HUMAN.num_joints)[np.arange(40) % HUMAN.num_joints]
    f = centroid_features(
        torch.as_tensor(x), torch.as_tensor(hard), torch.as_tensor(a), HUMAN.parents
    ).numpy()
    c, b = f[: 3 * HUMAN.num_joints].reshape(-1, 3), f[3 * HUMAN.num_joints :].reshape(-1, 3)
    assert np.allclose(b, c[1:])
    with pytest.raises(ValueError, match="do not match"):
        centroid_features(torch.as_tensor(x), torch.as_tensor(w[:5]), torch.as_tensor(a), HUMAN.parents)
    with pytest.raises(ValueError, match="parents"):
        centroid_features(torch.as_tensor(x), torch.as_tensor(w), torch.as_tensor(a), HUMAN.parents[:5])


def test_the_ridge_fit_recovers_an_exact_linear_map_and_predicts_it():
    g = np.random.default_rng(1)
    D, K = feature_dim(HUMAN.num_joints), HUMAN.num_joints
    F = g.normal(size=(400, D))
    A = g.normal(size=(D + 1, 3 * K))
    J = (np.c_[F, np.ones(len(F))] @ A).reshape(-1, K, 3)
    fit = fit_joint_regressor(F, J, ridge=1e-9)
    assert np.allclose(fit, A, atol=1e-5)
    pred = predict_joints(torch.as_tensor(fit), torch.as_tensor(F[7]))
    assert pred.shape == (K, 3) and np.allclose(pred.numpy(), J[7], atol=1e-5)
    # More ridge, smaller map.
    assert np.linalg.norm(fit_joint_regressor(F, J, ridge=1e3)) < np.linalg.norm(fit)
    with pytest.raises(ValueError, match="finite"):
        fit_joint_regressor(np.where(F > 3, np.nan, F), J)
    with pytest.raises(ValueError, match="takes"):
        predict_joints(torch.as_tensor(fit), torch.as_tensor(F[7, :-1]))


def test_features_move_with_the_mesh_and_ignore_its_units():
    """A shifted mesh shifts every centroid alike; scaling the areas (other units) changes nothing."""
    ch = box_character()
    w = torch.as_tensor(ch.weights, dtype=torch.float64)
    x = torch.as_tensor(ch.vertices, dtype=torch.float64)
    a = torch.as_tensor(point_masses(ch.vertices, ch.faces))
    f0 = centroid_features(x, w, a, HUMAN.parents)
    shift = torch.tensor([0.3, -0.2, 0.1], dtype=torch.float64)
    f1 = centroid_features(x + shift, w, a, HUMAN.parents)
    assert torch.allclose((f1 - f0).reshape(-1, 3), shift.expand(2 * HUMAN.num_joints - 1, 3), atol=1e-9)
    assert torch.allclose(centroid_features(x, w, 100 * a, HUMAN.parents), f0)
    assert np.allclose(point_masses(ch.vertices * 100, ch.faces), a.numpy())
