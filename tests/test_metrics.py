"""Tests of zptlib.evaluation.metrics: PMD, ELS, part accuracy and their input validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from zptlib.core import mesh as meshlib
from zptlib.core.mesh import unique_edges
from zptlib.evaluation.metrics import (
    ELSResult,
    PartAccuracyResult,
    PMDResult,
    els,
    normalize_height,
    part_accuracy,
    pmd,
    resolve_height,
)


# --------------------------------------------------------------------------------------------------
# Fixtures and slow references
# --------------------------------------------------------------------------------------------------


def grid_mesh(nx: int = 6, ny: int = 9, height: float = 1.7) -> tuple[np.ndarray, np.ndarray]:
    """A bent grid standing on y = 0, ``height`` tall, triangulated: (V, 3) float64, (F, 3) int64."""
    xs, ys = np.meshgrid(np.linspace(-0.3, 0.3, nx), np.linspace(0.0, height, ny), indexing="xy")
    zs = 0.1 * np.sin(3 * xs) * np.cos(2 * ys)
    verts = np.stack([xs, ys, zs], axis=-1).reshape(-1, 3)
    faces = []
    for r in range(ny - 1):
        for c in range(nx - 1):
            a, b, d, e = r * nx + c, r * nx + c + 1, (r + 1) * nx + c, (r + 1) * nx + c + 1
            faces += [(a, b, e), (a, e, d)]
    return verts, np.asarray(faces, dtype=np.int64)


def random_mesh(rng: np.random.Generator, v: int = 40, f: int = 70) -> tuple[np.ndarray, np.ndarray]:
    verts = rng.normal(size=(v, 3)) * [0.3, 0.8, 0.2]
    faces = np.stack([rng.choice(v, size=3, replace=False) for _ in range(f)])
    return verts, faces


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def slow_els(pred, gt, faces, min_len=1e-8):
    """Obvious reference: a set of undirected edges, one Python loop."""
    edges = set()
    for face in faces:
        face = [int(i) for i in face]
        for k in range(len(face)):
            i, j = face[k], face[(k + 1) % len(face)]
            if i != j:
                edges.add((min(i, j), max(i, j)))
    total, count, excluded = 0.0, 0, 0
    for i, j in sorted(edges):
        lg = math.dist(gt[i], gt[j])
        if lg <= min_len:
            excluded += 1
            continue
        lp = math.dist(pred[i], pred[j])
        total += 1.0 - abs(lp / lg - 1.0)
        count += 1
    return total / count, len(edges), excluded


def slow_pmd(pred, gt, h):
    """Obvious reference: Python loops over vertices and coordinates."""
    dist, sq = 0.0, 0.0
    for a, b in zip(pred, gt):
        dist += math.sqrt(sum(((x - y) / h) ** 2 for x, y in zip(a, b)))
        sq += sum(((x - y) / h) ** 2 for x, y in zip(a, b))
    n = len(gt)
    return 100.0 * dist / n, 1e4 * sq / (3 * n)


# --------------------------------------------------------------------------------------------------
# PMD
# --------------------------------------------------------------------------------------------------


def test_identity_gives_pmd_zero_and_els_one():
    v, f = grid_mesh()
    r = pmd(v, v.copy())
    assert isinstance(r, PMDResult)
    assert r.cm == 0.0 and r.sq_1e4 == 0.0
    e = els(v, v.copy(), f)
    assert isinstance(e, ELSResult)
    assert e.score == 1.0 and e.num_excluded == 0


@pytest.mark.parametrize("h", [1.0, 1.7, 0.35])
def test_uniform_offset_gives_known_pmd(h):
    v, _ = grid_mesh(height=h)
    v = v.astype(np.float64)
    d = 0.02
    direction = np.array([2.0, -1.0, 2.0]) / 3.0  # unit length
    r = pmd(v + d * direction, v, rest=v)
    assert r.heights == pytest.approx((h,), rel=1e-12)
    assert r.height_source == "rest"
    assert r.cm == pytest.approx(100 * d / h, rel=1e-12)
    # NPT variant: every vertex has ||offset||^2 = (d/h)^2 spread over 3 coordinates.
    assert r.sq_1e4 == pytest.approx(1e4 * (d / h) ** 2 / 3, rel=1e-12)


def test_pmd_height_precedence_and_rest_pose_scale():
    v, _ = grid_mesh(height=2.0)
    crouched = v * np.array([1.0, 0.5, 1.0], dtype=np.float32)  # posed GT is only 1 m tall
    pred = crouched + np.array([0.0, 0.0, 0.1], dtype=np.float32)
    from_rest = pmd(pred, crouched, rest=v)
    from_gt = pmd(pred, crouched)
    explicit = pmd(pred, crouched, height=2.0, rest=np.zeros((3, 3)) + [[0, 0, 0], [0, 5, 0], [0, 0, 0]])
    assert from_rest.cm == pytest.approx(5.0, rel=1e-6)  # 10 cm on a 2 m character
    assert from_gt.cm == pytest.approx(10.0, rel=1e-6) and from_gt.height_source == "gt"
    assert explicit.cm == pytest.approx(5.0, rel=1e-6) and explicit.height_source == "argument"


def test_pmd_matches_slow_reference_on_random_meshes():
    rng = np.random.default_rng(0)
    for _ in range(5):
        gt, _ = random_mesh(rng)
        pred = gt + rng.normal(scale=0.05, size=gt.shape)
        h = float(rng.uniform(0.5, 2.0))
        r = pmd(pred, gt, height=h)
        cm, sq = slow_pmd(pred, gt, h)
        assert r.cm == pytest.approx(cm, rel=1e-10)
        assert r.sq_1e4 == pytest.approx(sq, rel=1e-10)


def test_pmd_batched_per_item_and_mean():
    rng = np.random.default_rng(1)
    gt = rng.normal(size=(4, 30, 3))
    pred = gt + rng.normal(scale=0.1, size=gt.shape)
    heights = np.array([1.0, 1.5, 0.8, 2.0])
    r = pmd(pred, gt, height=heights)
    assert r.batch_size == 4 and r.num_vertices == 30 and len(r.per_item_cm) == 4
    for b in range(4):
        single = pmd(pred[b], gt[b], height=heights[b])
        assert r.per_item_cm[b] == pytest.approx(single.cm, rel=1e-12)
        assert r.per_item_sq_1e4[b] == pytest.approx(single.sq_1e4, rel=1e-12)
    assert r.cm == pytest.approx(np.mean(r.per_item_cm), rel=1e-12)
    # A single rest mesh is shared by every item of the batch.
    shared = pmd(pred, gt, rest=gt[0])
    assert shared.heights == pytest.approx((meshlib.heights(gt[0])[0],) * 4)


def test_torch_inputs_match_numpy():
    rng = np.random.default_rng(2)
    gt, f = random_mesh(rng)
    pred = gt + rng.normal(scale=0.05, size=gt.shape)
    tp = torch.tensor(pred, dtype=torch.float32, requires_grad=True)
    tg = torch.tensor(gt, dtype=torch.float32)
    assert pmd(tp, tg).cm == pytest.approx(pmd(pred.astype(np.float32), gt.astype(np.float32)).cm, rel=1e-12)
    assert els(tp, tg, torch.from_numpy(f)).score == pytest.approx(
        els(pred.astype(np.float32), gt.astype(np.float32), f).score, rel=1e-12
    )
    assert part_accuracy(torch.tensor([0, 1, 1]), torch.tensor([0, 1, 0])).accuracy == pytest.approx(2 / 3)


def test_normalize_height():
    v, _ = grid_mesh(height=1.7)
    n = normalize_height(v)
    assert n.shape == v.shape
    assert meshlib.heights(n)[0] == pytest.approx(1.0, rel=1e-6)
    posed = v * 0.5
    assert meshlib.heights(normalize_height(posed, rest=v))[0] == pytest.approx(0.5, rel=1e-6)
    h, src = resolve_height(np.stack([v, v]), height=1.7)
    assert h.tolist() == [1.7, 1.7] and src == "argument"


# --------------------------------------------------------------------------------------------------
# ELS
# --------------------------------------------------------------------------------------------------


def test_rigid_motion_keeps_els_one():
    rng = np.random.default_rng(3)
    v, f = grid_mesh()
    for _ in range(5):
        rot, t = random_rotation(rng), rng.normal(size=3) * 5
        moved = v.astype(np.float64) @ rot.T + t
        assert els(moved, v, f).score == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("s", [0.5, 0.9, 1.0, 1.25, 2.0, 3.0])
def test_uniform_scaling_gives_one_minus_abs_s_minus_one(s):
    v, f = grid_mesh()
    v = v.astype(np.float64)
    # Scaling about an arbitrary centre, plus a rotation: only the scale matters.
    rot = random_rotation(np.random.default_rng(4))
    pred = (s * (v - v.mean(0))) @ rot.T + 1.0
    score = els(pred, v, f).score
    assert score == pytest.approx(1 - abs(s - 1), abs=1e-12)
    if s > 2:  # the paper's formula is not clipped: a >2x stretch scores below zero
        assert score < 0


def test_els_matches_slow_reference_on_random_meshes():
    rng = np.random.default_rng(5)
    for _ in range(10):
        gt, f = random_mesh(rng)
        pred = gt + rng.normal(scale=0.2, size=gt.shape)
        r = els(pred, gt, f)
        score, n_edges, n_excl = slow_els(pred, gt, f)
        assert r.score == pytest.approx(score, rel=1e-12)
        assert r.num_edges == n_edges and r.num_excluded == n_excl == 0


def test_els_quads_and_edge_lists_match_reference():
    rng = np.random.default_rng(6)
    gt = rng.normal(size=(20, 3))
    pred = gt + rng.normal(scale=0.1, size=gt.shape)
    quads = np.stack([rng.choice(20, size=4, replace=False) for _ in range(15)])
    assert els(pred, gt, quads).score == pytest.approx(slow_els(pred, gt, quads)[0], rel=1e-12)
    edges = unique_edges(quads)
    # Reversed and duplicated edges are the same undirected edges.
    messy = np.concatenate([edges, edges[:, ::-1], edges[:5]])
    assert els(pred, gt, messy).score == pytest.approx(els(pred, gt, quads).score, rel=1e-12)
    assert els(pred, gt, messy).num_edges == len(edges)


def test_zero_length_gt_edges_are_excluded_and_counted():
    # Two triangles sharing an edge, plus vertex 4 coincident with vertex 3 (a seam).
    gt = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [1, 1, 0]], dtype=np.float64)
    faces = np.array([[0, 1, 2], [1, 3, 2], [1, 4, 3]])
    pred = gt.copy()
    pred[4] += [0.0, 0.0, 0.5]  # the zero-length edge opens up: its ratio would be infinite
    r = els(pred, gt, faces)
    ref, n_edges, n_excl = slow_els(pred, gt, faces)
    assert n_excl == 1 and r.num_excluded == 1 and r.per_item_excluded == (1,)
    assert r.num_edges == n_edges == 7
    assert math.isfinite(r.score) and r.score == pytest.approx(ref, rel=1e-12)
    # Batched: only the item whose GT has the coincident pair excludes the edge.
    gt_ok = gt.copy()
    gt_ok[4] += [0.0, 0.0, 0.1]
    rb = els(np.stack([pred, pred]), np.stack([gt, gt_ok]), faces)
    assert rb.per_item_excluded == (1, 0) and rb.num_excluded == 1
    assert rb.per_item[0] == pytest.approx(r.score, rel=1e-12)
    assert rb.per_item[1] == pytest.approx(slow_els(pred, gt_ok, faces)[0], rel=1e-12)


def test_els_batched_matches_per_item():
    rng = np.random.default_rng(7)
    gt0, f = random_mesh(rng)
    gt = np.stack([gt0 @ random_rotation(rng).T for _ in range(3)])
    pred = gt + rng.normal(scale=0.1, size=gt.shape)
    r = els(pred, gt, f)
    assert r.batch_size == 3
    for b in range(3):
        assert r.per_item[b] == pytest.approx(slow_els(pred[b], gt[b], f)[0], rel=1e-12)
    assert r.score == pytest.approx(np.mean(r.per_item), rel=1e-12)


# --------------------------------------------------------------------------------------------------
# Part accuracy
# --------------------------------------------------------------------------------------------------


def test_part_accuracy_known_example():
    gt = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2, 3])
    pred = np.array([0, 0, 1, 1, 1, 2, 2, 0, 2, 2])
    r = part_accuracy(pred, gt, num_parts=5)
    assert isinstance(r, PartAccuracyResult)
    assert r.accuracy == pytest.approx(7 / 10)
    assert r.num_parts == 5 and r.num_vertices == 10
    expected_conf = np.array(
        [[2, 1, 0, 0, 0], [0, 2, 0, 0, 0], [1, 0, 3, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 0, 0]]
    )
    np.testing.assert_array_equal(r.confusion, expected_conf)
    np.testing.assert_allclose(r.per_part[:4], [2 / 3, 1.0, 3 / 4, 0.0])
    assert np.isnan(r.per_part[4])  # part 4 absent from the ground truth: recall undefined
    assert r.mean_per_part == pytest.approx(np.mean([2 / 3, 1.0, 3 / 4, 0.0]))
    with pytest.raises(ValueError):
        r.confusion[0, 0] = 9  # read-only


def test_part_accuracy_matches_loop_and_default_num_parts():
    rng = np.random.default_rng(8)
    gt = rng.integers(0, 6, size=(3, 200))
    pred = np.where(rng.random(gt.shape) < 0.7, gt, rng.integers(0, 6, size=gt.shape))
    r = part_accuracy(pred, gt)
    assert r.num_parts == int(max(gt.max(), pred.max())) + 1
    hits = sum(int(a == b) for a, b in zip(pred.ravel(), gt.ravel()))
    assert r.accuracy == pytest.approx(hits / gt.size)
    assert r.confusion.sum() == gt.size


# --------------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "pred, gt, match",
    [
        (np.zeros((5, 3)), np.zeros((6, 3)), "shapes differ"),
        (np.zeros((2, 5, 3)), np.zeros((5, 3)), "shapes differ"),
        (np.zeros((5, 2)), np.zeros((5, 2)), r"\(V, 3\)"),
        (np.zeros((0, 3)), np.zeros((0, 3)), "empty"),
        (np.full((5, 3), np.nan), np.zeros((5, 3)), "non-finite"),
        (np.zeros((5, 3)), np.full((5, 3), np.inf), "non-finite"),
    ],
)
def test_bad_points_raise(pred, gt, match):
    faces = np.array([[0, 1, 2]])
    with pytest.raises(ValueError, match=match):
        pmd(pred, gt, height=1.0)
    with pytest.raises(ValueError, match=match):
        els(pred, gt, faces)


def test_bad_faces_raise():
    v, _ = grid_mesh(2, 2)  # 4 vertices
    with pytest.raises(ValueError, match="has 4 vertices"):
        els(v, v, np.array([[0, 1, 4]]))
    with pytest.raises(ValueError, match="negative"):
        els(v, v, np.array([[0, -1, 2]]))
    with pytest.raises(ValueError, match="empty"):
        els(v, v, np.zeros((0, 3), dtype=np.int64))
    with pytest.raises(ValueError, match="integer"):
        els(v, v, np.array([[0.0, 1.0, 2.0]]))
    with pytest.raises(ValueError, match="shape"):
        els(v, v, np.array([0, 1, 2]))
    with pytest.raises(ValueError, match="no edge"):
        els(v, v, np.array([[1, 1, 1]]))
    with pytest.raises(ValueError, match="shorter than"):
        els(v, np.zeros_like(v), np.array([[0, 1, 2]]))


def test_bad_heights_raise():
    v, _ = grid_mesh()
    with pytest.raises(ValueError, match="height"):
        pmd(v, v, height=0.0)
    with pytest.raises(ValueError, match="height"):
        pmd(v, v, height=float("nan"))
    with pytest.raises(ValueError, match="height"):
        pmd(np.stack([v, v]), np.stack([v, v]), height=[1.0, 1.0, 1.0])
    flat = v.copy()
    flat[:, 1] = 0.0
    with pytest.raises(ValueError, match="height"):
        pmd(flat, flat)
    with pytest.raises(ValueError, match="non-finite"):
        pmd(v, v, rest=np.full_like(v, np.nan))


def test_bad_labels_raise():
    with pytest.raises(ValueError, match="negative"):
        part_accuracy(np.array([0, -1]), np.array([0, 1]))
    with pytest.raises(ValueError, match="negative"):
        part_accuracy(np.array([0, 1]), np.array([-2, 1]))
    with pytest.raises(ValueError, match="shapes differ"):
        part_accuracy(np.array([0, 1]), np.array([0, 1, 2]))
    with pytest.raises(ValueError, match="empty"):
        part_accuracy(np.array([], dtype=int), np.array([], dtype=int))
    with pytest.raises(ValueError, match="out of range"):
        part_accuracy(np.array([0, 5]), np.array([0, 1]), num_parts=3)
    with pytest.raises(ValueError, match="integer"):
        part_accuracy(np.array([0.0, 1.0]), np.array([0, 1]))


def test_jitter_invariants_and_reference():
    from zptlib.evaluation.metrics import jitter

    rng = np.random.default_rng(0)
    rest = rng.normal(size=(50, 3))
    rest[:, 1] = np.linspace(0.0, 2.0, 50)  # 2 m tall
    still = np.repeat(rest[None], 6, axis=0)
    assert jitter(still).cm_per_frame2 == 0.0
    # Uniform motion (constant velocity) has no acceleration.
    moving = still + np.arange(6)[:, None, None] * np.array([0.1, 0.0, 0.05])
    assert jitter(moving).cm_per_frame2 == pytest.approx(0.0, abs=1e-9)
    # A flicker of +-1 cm every other frame: |x+ - 2x + x-| = 4 cm, i.e. 2 cm of a 1 m tall character.
    flick = still.copy()
    flick[1::2, :, 0] += 0.01
    flick[0::2, :, 0] -= 0.01
    j = jitter(flick, rest=rest)
    assert j.height == pytest.approx(2.0) and j.cm_per_frame2 == pytest.approx(2.0)
    # Slow obvious reference: a loop over frames and vertices.
    x = still + rng.normal(scale=0.01, size=still.shape)
    ref = np.mean([[100 * np.linalg.norm(x[t + 1, v] - 2 * x[t, v] + x[t - 1, v]) / 2.0 for v in range(50)]
                   for t in range(1, 5)])  # fmt: skip
    assert jitter(x, height=2.0).cm_per_frame2 == pytest.approx(ref)
    with pytest.raises(ValueError, match="3 frames"):
        jitter(still[:2])
    with pytest.raises(ValueError, match="shape"):
        jitter(rest)


def test_bootstrap_mean_interval():
    from zptlib.evaluation.metrics import bootstrap_mean

    v = np.array([1.0, 2.0, 3.0, 4.0, 10.0])
    iv = bootstrap_mean(v, resamples=4000, seed=0)
    assert iv.mean == pytest.approx(4.0) and iv.sd == pytest.approx(np.std(v)) and iv.n == 5
    assert iv.low < iv.mean < iv.high and v.min() <= iv.low and iv.high <= v.max()
    assert bootstrap_mean(v, resamples=4000, seed=0) == iv  # same seed, same interval
    # Slow reference: the same draws, one resample at a time.
    rng = np.random.default_rng(0)
    idx = rng.integers(0, 5, size=(4000, 5))
    means = [v[i].mean() for i in idx]
    assert iv.low == pytest.approx(np.quantile(means, 0.025)) and iv.high == pytest.approx(
        np.quantile(means, 0.975)
    )
    # Equal values: no spread; a paired gap of one sign excludes 0, a mixed one may not.
    c = bootstrap_mean(np.full(6, 2.5))
    assert c.low == c.high == 2.5 and c.excludes(0.0) and not c.excludes(2.5)
    assert bootstrap_mean([0.5, 0.7, 0.2, 0.9]).excludes(0.0)
    assert not bootstrap_mean([-1.0, 1.0, -0.5, 0.5]).excludes(0.0)
    assert bootstrap_mean([3.0]).low == 3.0
    for bad, msg in (([], "empty"), ([1.0, np.nan], "NaN")):
        with pytest.raises(ValueError, match=msg):
            bootstrap_mean(bad)
    with pytest.raises(ValueError, match="level"):
        bootstrap_mean(v, level=1.5)
