"""Tests of zptlib/fitting/shape_fit.py: code fitting with a frozen decoder, predictions, IoU on analytic cases."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from torch import nn

from tests.shape_helpers import TINY, box_mesh as _box_mesh, tiny_model as _tiny_model
from zptlib.models.shape import ShapeConfig, ShapeOutput
from zptlib.fitting.shape_fit import (
    PartOptions,
    ShapeFit,
    ShapeFitConfig,
    fit_shape_code,
    predict_occupancy,
    predict_parts,
    volumetric_iou,
)
from zptlib.core.skeleton import HUMAN


def test_fit_shape_code_is_deterministic_and_decoder_frozen():
    m = _tiny_model()
    before = {k: v.clone() for k, v in m.state_dict().items()}
    mesh = _box_mesh()
    a = fit_shape_code(
        m, mesh, ShapeFitConfig(n_queries=2000, points_per_iteration=256, max_iterations=15), seed=7
    )
    b = fit_shape_code(
        m, mesh, ShapeFitConfig(n_queries=2000, points_per_iteration=256, max_iterations=15), seed=7
    )
    assert isinstance(a, ShapeFit)
    assert torch.equal(a.code, b.code) and a.losses == b.losses
    assert a.iterations == len(a.losses) <= 15 and a.stopped in ("plateau", "max_iterations")
    assert a.height == pytest.approx(1.6)
    assert not torch.equal(a.code, m.mean_code())  # the code moved
    for k, v in m.state_dict().items():
        assert torch.equal(v, before[k]), k  # the decoder did not
    assert all(p.requires_grad for p in m.parameters())
    pred = predict_parts(m, mesh, a)
    assert pred.labels.shape == pred.raw_labels.shape == (8,) and pred.probabilities.shape == (
        8,
        HUMAN.num_parts,
    )
    assert np.array_equal(
        predict_parts(m, mesh, a, options=PartOptions(smooth=0, refine=False)).labels, pred.raw_labels
    )
    assert np.array_equal(
        predict_parts(m, mesh, a, options=PartOptions(refine=False)).labels, pred.head_labels
    )
    assert np.array_equal(pred.raw_labels, pred.probabilities.argmax(1))
    assert np.allclose(pred.probabilities.sum(1), 1, atol=1e-5)


def test_local_codes_change_occupancy_and_fit_moves_them():
    m = _tiny_model(local_resolution=4, n=4)
    assert m.local_codes.weight.shape == (4, 2 * 4**3) and m.local_codes.sparse
    assert m.local(torch.tensor([1, 3])).shape == (2, 2, 4, 4, 4)
    x = torch.rand(2, 9, 3) - 0.5
    a = m(x, torch.tensor([0, 1])).occupancy_logits
    with torch.no_grad():
        m.local_codes.weight[1] += 1.0
    b = m(x, torch.tensor([0, 1])).occupancy_logits
    assert torch.equal(a[0], b[0]) and not torch.equal(a[1], b[1])
    m.update_local_mean()
    assert torch.allclose(m.local_mean.flatten(), m.local_codes.weight.mean(0))
    mesh = _box_mesh()
    fit = fit_shape_code(
        m, mesh, ShapeFitConfig(n_queries=2000, points_per_iteration=256, max_iterations=10), seed=1
    )
    assert fit.local is not None and fit.local.shape == (2, 4, 4, 4)
    assert not torch.equal(fit.local, m.local_mean)
    pts = np.random.default_rng(0).uniform(-0.3, 1.8, size=(50, 3))
    # A fit carries its local grid; a bare code decodes with the mean grid unless one is given.
    with_fit = predict_occupancy(m, pts, fit)
    assert np.allclose(with_fit, predict_occupancy(m, pts, fit.code, fit.height, local=fit.local), atol=1e-6)
    assert not np.allclose(with_fit, predict_occupancy(m, pts, fit.code, fit.height))


class _AnalyticDecoder(nn.Module):
    """Stands in for the decoder: occupancy logits of a sphere (or a cube) in the normalised frame."""

    def __init__(self, kind: str, radius: float = 0.5, centre=(0.0, 0.0, 0.0)):
        super().__init__()
        self.kind, self.radius, self.centre = kind, radius, torch.tensor(centre)

    def forward(self, x, codes, local=None, *, parts=True, inverse=True):
        d = x - self.centre
        r = d.norm(dim=-1) if self.kind == "sphere" else d.abs().max(dim=-1).values
        logits = self.radius - r
        return ShapeOutput(x, logits, None, None)


class _AnalyticModel(nn.Module):
    def __init__(self, decoder):
        super().__init__()
        self.config = ShapeConfig(code_dim=4)
        self.decoder = decoder


def _cube(side: float = 1.6):
    # A cube standing on y = 0 and centred on the Y axis: [-0.5, 0.5]^3 once normalised.
    return _box_mesh_extents(side)


def _box_mesh_extents(side: float):
    import trimesh

    m = trimesh.creation.box(extents=(side, side, side))
    return np.asarray(m.vertices) + np.array([0.0, side / 2, 0.0]), np.asarray(m.faces)


@pytest.mark.parametrize(
    "decoder, expected",
    [
        (_AnalyticDecoder("sphere", 0.5), math.pi / 6),  # the inscribed ball: (4/3) pi 0.5^3 / 1
        (_AnalyticDecoder("cube", 0.5), 1.0),  # the cube itself
        (_AnalyticDecoder("sphere", 0.2, centre=(2.0, 0.0, 0.0)), 0.0),  # a ball outside the box
        # The cube shifted by a quarter along x; the sampled box (padded by 0.05) cuts it at 0.55:
        # intersection 0.75, union 1 + 0.8 - 0.75, IoU 5/7.
        (_AnalyticDecoder("cube", 0.5, centre=(0.25, 0.0, 0.0)), 5 / 7),
    ],
)
def test_volumetric_iou_on_a_sphere_in_a_box(decoder, expected):
    fit = ShapeFit(torch.zeros(4), 1.6, [], 0, "max_iterations", 0.0, 0.0)
    iou = volumetric_iou(_AnalyticModel(decoder), _cube(1.6), fit, n=200_000, seed=0)
    assert iou == pytest.approx(expected, abs=0.006)


def test_bad_input_raises_value_error():
    m = _tiny_model()
    with pytest.raises(ValueError):
        fit_shape_code(m, "not a mesh")
    with pytest.raises(ValueError):
        fit_shape_code(m, (np.zeros((3, 3)), np.array([[0, 1, 5]])))
    with pytest.raises(ValueError):
        fit_shape_code(m, _box_mesh(), ShapeFitConfig(max_iterations=0))
    with pytest.raises(ValueError):
        predict_parts(m, np.zeros((4, 2)), torch.zeros(TINY.code_dim), height=1.0)
    with pytest.raises(ValueError):
        predict_parts(m, _box_mesh(), torch.zeros(TINY.code_dim + 1))


def test_predict_parts_post_processing_sees_through_split_vertices_and_votes_per_component():
    m = _tiny_model()
    v0, f0 = _box_mesh()
    code = m.mean_code()
    whole = predict_parts(m, (v0, f0), code, height=1.6, options=PartOptions(smooth=3))
    # The same box with every face on its own vertices (flat shading): welded, the same labels.
    v1 = v0[f0.reshape(-1)]
    f1 = np.arange(len(v1)).reshape(-1, 3)
    split = predict_parts(m, (v1, f1), code, height=1.6, options=PartOptions(smooth=3))
    assert np.array_equal(split.labels, whole.labels[f0.reshape(-1)])
    # A one-piece body is never voted on; five separate pieces (a fifth of the vertices each) are:
    # with a share of 0 each piece gets one label, its smoothed majority.
    assert np.array_equal(predict_parts(m, (v0, f0), code, height=1.6, options=PartOptions(smooth=3, component_vote=0.0)).labels,
                          whole.labels)  # fmt: skip
    v5 = np.concatenate([v0 * 0.3 + np.array([0.4 * k - 0.8, 0.5, 0.0]) for k in range(5)])
    f5 = np.concatenate([f0 + 8 * k for k in range(5)])
    apart = predict_parts(m, (v5, f5), code, height=1.6, options=PartOptions(smooth=3, component_vote=2.0))
    one = predict_parts(m, (v5, f5), code, height=1.6, options=PartOptions(smooth=3, component_vote=0.0))
    for k in range(5):
        piece = slice(8 * k, 8 * k + 8)
        vals, cnt = np.unique(apart.labels[piece], return_counts=True)
        assert np.all(one.labels[piece] == vals[cnt.argmax()])
    assert np.array_equal(predict_parts(m, (v0, f0), code, height=1.6, options=PartOptions(smooth=3, component_vote=2.0)).labels,
                          whole.labels)  # fmt: skip


def test_smoothing_rounds_follow_the_radius_not_the_resolution():
    import trimesh

    from zptlib.core.mesh import MAX_SMOOTHING_ROUNDS, smoothing_rounds

    coarse = trimesh.creation.icosphere(subdivisions=1)
    fine = trimesh.creation.icosphere(subdivisions=3)
    mean_edge = float(coarse.edges_unique_length.mean())
    assert smoothing_rounds(coarse.vertices, coarse.faces, 3 * mean_edge) == 9
    assert smoothing_rounds(coarse.vertices, coarse.faces, 0.0) == 0
    # The same radius takes about 4x the rounds per halving of the edge length (2 subdivisions: 16x).
    r_c, r_f = (smoothing_rounds(m.vertices, m.faces, 1.5) for m in (coarse, fine))
    assert 10 < r_f / r_c < 25
    assert smoothing_rounds(fine.vertices, fine.faces, 100.0) == MAX_SMOOTHING_ROUNDS
    m = _tiny_model()
    v, f = _box_mesh()
    code = m.mean_code()
    by_radius = predict_parts(m, (v, f), code, height=1.6, options=PartOptions(smooth_radius=0.5))
    rounds = smoothing_rounds(v, f, 0.5 * 1.6)
    assert rounds > 0
    assert np.array_equal(
        by_radius.labels,
        predict_parts(m, (v, f), code, height=1.6, options=PartOptions(smooth=rounds)).labels,
    )


def test_predict_parts_refines_with_the_reference_and_keeps_the_head_alone():
    from zptlib.models.baselines import reference_human

    m = _tiny_model()
    ref = reference_human()
    mesh = (ref.vertices * 1.1, ref.faces)  # the reference itself, taller: human-like
    pred = predict_parts(m, mesh, m.mean_code(), height=1.1 * float(np.ptp(ref.vertices[:, 1])))
    assert pred.refinement is not None and pred.refinement.method == "nearest-point"
    assert (pred.labels == ref.part_labels()).mean() > 0.999  # the untrained head could not do this
    alone = predict_parts(m, mesh, m.mean_code(), options=PartOptions(refine=False))
    assert alone.refinement is None and np.array_equal(alone.labels, pred.head_labels)


def test_a_quadruped_shape_module_is_refined_only_with_its_own_reference():
    from zptlib.models.baselines import reference_human

    m = _tiny_model()
    m.skeleton = "quadruped"
    mesh = _box_mesh()
    assert predict_parts(m, mesh, m.mean_code(), height=1.6).refinement is None  # P alone by default
    with pytest.raises(ValueError, match="quadruped reference"):
        predict_parts(m, mesh, m.mean_code(), height=1.6, options=PartOptions(refine=True))
    with pytest.raises(ValueError, match="reference is a human"):
        predict_parts(m, mesh, m.mean_code(), height=1.6, reference=reference_human())


def test_fit_recipe_names_the_defaults():
    from zptlib.fitting.shape_fit import fit_recipe

    recipe = fit_recipe()
    assert "points_per_iteration=(1024, 2048)" in recipe and "patience=20" in recipe and "seed" not in recipe
    assert "local_weight=1.0" in recipe and "None" not in recipe
    quad = fit_recipe("quadruped")
    assert "points_per_iteration=2048" in quad and "local_weight=0.01" in quad and quad != recipe
    assert "max_iterations=150" in recipe and "max_iterations=200" in quad


def test_the_fit_defaults_follow_the_skeleton_of_the_shape_module():
    m = _tiny_model(local_resolution=4, n=4)
    mesh = _box_mesh()
    base = ShapeFitConfig(n_queries=2000, max_iterations=4)
    human = fit_shape_code(m, mesh, base, seed=1)
    assert human.points == [1024] * 4  # the human module's growing batch starts at 1,024
    explicit = fit_shape_code(
        m, mesh, replace(base, points_per_iteration=(1024, 2048), local_weight=1.0), seed=1
    )
    assert torch.equal(human.code, explicit.code) and torch.equal(human.local, explicit.local)
    m.skeleton = "quadruped"
    quad = fit_shape_code(m, mesh, base, seed=1)
    assert quad.points == [2048] * 4
    assert torch.equal(
        quad.local,
        fit_shape_code(m, mesh, replace(base, points_per_iteration=2048, local_weight=1e-2), seed=1).local,
    )


def test_average_last_returns_the_mean_of_the_last_iterates():
    m = _tiny_model(local_resolution=4, n=4)  # with a local grid: it is averaged too
    mesh = _box_mesh()
    base = ShapeFitConfig(n_queries=2000, points_per_iteration=256, patience=100)
    steps = [fit_shape_code(m, mesh, replace(base, max_iterations=k), seed=3) for k in (1, 2, 3)]
    one = fit_shape_code(m, mesh, replace(base, max_iterations=3, average_last=1), seed=3)
    assert torch.equal(one.code, steps[-1].code)  # averaging one iterate is the plain fit
    avg = fit_shape_code(m, mesh, replace(base, max_iterations=3, average_last=2), seed=3)
    # The slow reference: the fits stopped after 2 and 3 steps are the run's last two iterates.
    assert torch.allclose(avg.code, (steps[1].code + steps[2].code) / 2, atol=1e-7)
    assert torch.allclose(avg.local, (steps[1].local + steps[2].local) / 2, atol=1e-7)
    assert avg.losses == steps[-1].losses  # the run itself is unchanged
    every = fit_shape_code(m, mesh, replace(base, max_iterations=3, average_last=50), seed=3)
    assert torch.allclose(every.code, sum(s.code for s in steps) / 3, atol=1e-7)


def test_cosine_schedule_runs_the_whole_budget_and_settles():
    m = _tiny_model()
    mesh = _box_mesh()
    base = ShapeFitConfig(n_queries=2000, points_per_iteration=256, schedule="cosine", max_iterations=40)
    # patience=1 would stop a plateau run at once: the cosine schedule has a fixed budget.
    fit = fit_shape_code(m, mesh, replace(base, patience=1), seed=3)
    assert fit.iterations == 40 and fit.stopped == "max_iterations"
    # The mean of the last two iterates gives the last step: c40 - c39 = 2 (c40 - mean).
    pair = fit_shape_code(m, mesh, replace(base, patience=1, average_last=2), seed=3)
    last = 2 * (fit.code - pair.code).abs().max()
    # Adam's first step moves a coordinate by about lr (2e-2); the last is taken at
    # lr * (1 + cos(pi * 39 / 40)) / 2, about 0.15 % of it.
    first = (
        (fit_shape_code(m, mesh, ShapeFitConfig(max_iterations=1, schedule="cosine")).code - m.mean_code())
        .abs()
        .max()
    )
    assert first == pytest.approx(2e-2, rel=0.05)
    assert 0 < last < 0.01 * first
    with pytest.raises(ValueError, match="schedule"):
        fit_shape_code(m, mesh, ShapeFitConfig(schedule="linear"))
    with pytest.raises(ValueError, match="average_last"):
        fit_shape_code(m, mesh, ShapeFitConfig(average_last=-1))


def test_a_growing_batch_moves_on_at_each_plateau_and_stops_at_the_last():
    m = _tiny_model()
    mesh = _box_mesh()
    # min_improvement 0.99 and patience 1: every stage plateaus on its second iteration.
    base = ShapeFitConfig(n_queries=2000, patience=1, min_improvement=0.99)
    grown = fit_shape_code(m, mesh, replace(base, points_per_iteration=(64, 128, 256)), seed=3)
    assert grown.points == [64, 64, 128, 128, 256, 256] and grown.stopped == "plateau"
    assert grown.iterations == len(grown.losses) == 6
    # The slow reference: until its first plateau the run is the plain fit at the first size.
    plain = fit_shape_code(
        m,
        mesh,
        ShapeFitConfig(n_queries=2000, points_per_iteration=64, max_iterations=2, patience=100),
        seed=3,
    )
    assert grown.losses[:2] == plain.losses and plain.points == [64, 64]
    # One size is the plain fit, as an int or a tuple.
    one = fit_shape_code(m, mesh, ShapeFitConfig(points_per_iteration=(256,), max_iterations=5), seed=3)
    assert torch.equal(
        one.code,
        fit_shape_code(m, mesh, ShapeFitConfig(points_per_iteration=256, max_iterations=5), seed=3).code,
    )
    # max_iterations bounds the whole run, whatever stage it is in.
    assert fit_shape_code(
        m, mesh, replace(base, points_per_iteration=(64, 128, 256), max_iterations=3), seed=3
    ).points == [
        64,
        64,
        128,
    ]
    for bad in ((256, 128), (0, 64), (), (64.5, 128)):
        with pytest.raises(ValueError, match="points_per_iteration|batch schedule"):
            fit_shape_code(m, mesh, ShapeFitConfig(points_per_iteration=bad))
    # Without plateaus (the cosine schedule) the sizes share the budget.
    cos = fit_shape_code(
        m, mesh, ShapeFitConfig(points_per_iteration=(64, 128), schedule="cosine", max_iterations=5), seed=3
    )
    assert cos.points == [64, 64, 64, 128, 128]


def test_fused_parts_are_the_parts_both_predictors_allow():
    """``fuse``: a uniform second predictor leaves ``P``'s argmax; a one-hot one decides; the pose
    module itself gives the same labels as its blend probabilities passed as an array."""
    from dataclasses import replace

    from tests.pose_helpers import TINY_MODEL, tiny_prior
    from zptlib.models.deform_mesh import blend_part_probabilities
    from zptlib.models.fitted_character import FittedCharacter
    from zptlib.models.pose_deform import PoseDeformation

    m = _tiny_model()
    v, f = _box_mesh()
    code = m.mean_code()
    plain = dict(height=1.6, options=PartOptions(smooth=0, component_vote=2.0, refine=False))
    base = predict_parts(m, (v, f), code, **plain)
    assert base.fused_labels is None
    uniform = np.full((len(v), HUMAN.num_parts), 1.0 / HUMAN.num_parts)
    assert np.array_equal(predict_parts(m, (v, f), code, fuse=uniform, **plain).labels, base.raw_labels)
    want = (base.raw_labels + 1) % HUMAN.num_parts
    onehot = np.eye(HUMAN.num_parts)[want]
    fused = predict_parts(m, (v, f), code, fuse=onehot, **plain)
    assert np.array_equal(fused.labels, want) and np.array_equal(fused.fused_labels, want)
    assert np.array_equal(fused.head_labels, base.raw_labels)  # P alone is kept beside
    pose = PoseDeformation(replace(TINY_MODEL, code_dim=m.config.code_dim), tiny_prior())
    with torch.no_grad():
        for p in pose.trainable_parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=torch.Generator().manual_seed(1)))
    q = blend_part_probabilities(pose, FittedCharacter(v, f, code, height=1.6))
    a = predict_parts(m, (v, f), code, fuse=pose, **plain)
    b = predict_parts(m, (v, f), code, fuse=q, **plain)
    assert np.array_equal(a.labels, b.labels)
    with pytest.raises(ValueError, match="fuse must be"):
        predict_parts(m, (v, f), code, fuse=onehot[:3], **plain)


def test_fuse_weight_moves_between_the_two_predictors():
    """``p ~ P^(1-w) q^w``: w = 0 is ``P`` alone, w = 1 the second predictor alone, w = 1/2 the
    geometric mean (sqrt(P q), as before the weight existed); a bad weight is refused."""
    from dataclasses import replace

    m = _tiny_model()
    v, f = _box_mesh()
    code = m.mean_code()
    opts = PartOptions(smooth=0, component_vote=2.0, refine=False)
    base = predict_parts(m, (v, f), code, height=1.6, options=opts)
    rng = np.random.default_rng(0)
    q = rng.dirichlet(np.full(HUMAN.num_parts, 0.3), size=len(v))
    at = {w: predict_parts(m, (v, f), code, height=1.6, fuse=q, options=replace(opts, fuse_weight=w)).labels
          for w in (0.0, 0.3, 0.5, 1.0)}  # fmt: skip
    assert np.array_equal(at[0.0], base.raw_labels)
    assert np.array_equal(at[1.0], q.argmax(1))
    p = base.probabilities.astype(np.float64)
    assert np.array_equal(at[0.5], np.sqrt(p * q).argmax(1))
    assert np.array_equal(at[0.3], (p**0.7 * q**0.3).argmax(1))
    with pytest.raises(ValueError, match="fuse_weight"):
        PartOptions(fuse_weight=1.5)
