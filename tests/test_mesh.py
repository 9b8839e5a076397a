"""Tests of zptlib/core/mesh.py: each helper against a slow obvious reference or a known answer."""

from __future__ import annotations

import numpy as np
import pytest

from zptlib.core import mesh as meshlib
from zptlib.core.mesh import one_ring_average, unique_edges


def _two_spheres():
    import trimesh

    a = trimesh.creation.icosphere(subdivisions=1)
    v = np.concatenate([a.vertices, a.vertices + 3.0])
    f = np.concatenate([a.faces, a.faces + len(a.vertices)])
    return a, v, f


def test_unique_edges_of_two_triangles():
    e = unique_edges(np.array([[0, 1, 2], [2, 1, 3], [3, 3, 1]]))  # last face is degenerate
    assert e.tolist() == [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]


def test_one_ring_average_matches_slow_reference_and_keeps_components_apart():
    import trimesh

    a = trimesh.creation.icosphere(subdivisions=1)
    b = trimesh.creation.icosphere(subdivisions=1)
    v = np.concatenate([a.vertices, b.vertices + 3.0])
    f = np.concatenate([a.faces, b.faces + len(a.vertices)])
    vals = np.random.default_rng(0).random((len(v), 4))
    vals[len(a.vertices) :] = 0.0  # the second sphere holds zeros and must keep them
    nbrs = [{i} for i in range(len(v))]
    for tri in f:
        for x in tri:
            nbrs[x].update(int(y) for y in tri)
    ref = vals.copy()
    for _ in range(3):
        ref = np.stack([ref[sorted(n)].mean(0) for n in nbrs])
    got = one_ring_average(vals, f, 3)
    assert np.allclose(got, ref)
    assert np.all(got[len(a.vertices) :] == 0.0)
    assert np.array_equal(one_ring_average(vals, f, 0), vals)
    # Averaging keeps each row a distribution.
    p = vals[: len(a.vertices)] / vals[: len(a.vertices)].sum(1, keepdims=True)
    assert np.allclose(one_ring_average(p, a.faces, 5).sum(1), 1.0)


def test_laplacian_smooth_matches_slow_reference_fixed_rows_and_isolated_vertices():
    a, v, f = _two_spheres()
    v = np.concatenate([v, [[9.0, 9.0, 9.0]]])  # an unreferenced vertex has no neighbours
    x = np.random.default_rng(1).random((len(v), 2))
    nbrs = [set() for _ in range(len(v))]
    for tri in f:
        for i in tri:
            nbrs[i].update(int(j) for j in tri if j != i)
    fixed = np.zeros(len(v), bool)
    fixed[:3] = True
    ref = x.copy()
    for _ in range(4):
        new = ref.copy()
        for i, n in enumerate(nbrs):
            if n and not fixed[i]:
                new[i] = 0.7 * ref[i] + 0.3 * ref[sorted(n)].mean(0)
        ref = new
    got = meshlib.laplacian_smooth(x, meshlib.vertex_adjacency(f, len(v)), 4, lam=0.3, fixed=fixed)
    assert np.allclose(got, ref)
    assert np.array_equal(got[-1], x[-1]) and np.array_equal(got[:3], x[:3])


def test_height_and_heights():
    v = np.array([[0, 0.2, 0], [1, 1.9, 0], [0, 0.5, 3]], dtype=np.float32)
    assert meshlib.height(v) == pytest.approx(1.7)
    assert meshlib.heights(np.stack([v, 2 * v])) == pytest.approx([1.7, 3.4])
    with pytest.raises(ValueError, match="zero height"):
        meshlib.height(np.zeros((3, 3)))
    assert meshlib.height(np.zeros((3, 3)), strict=False) == 0.0
    with pytest.raises(ValueError):
        meshlib.height(np.zeros((0, 3)))


def test_subdivide_splits_every_face_into_four_at_edge_midpoints():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=np.float64)
    f = np.array([[0, 1, 2], [1, 3, 2]])
    S, f2 = meshlib.subdivide(f, len(v))
    v2 = S @ v
    assert len(f2) == 4 * len(f) and len(v2) == len(v) + len(unique_edges(f))
    # Every new vertex is the midpoint of an edge, and the area is kept.
    e = unique_edges(f)
    assert np.allclose(v2[len(v) :], (v[e[:, 0]] + v[e[:, 1]]) / 2)

    def area(v, f):
        return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()

    assert area(v2, f2) == pytest.approx(area(v, f))


def test_components_and_compact():
    a, v, f = _two_spheres()
    n, lab = meshlib.connected_components(f, len(v))
    assert n == 2 and len(set(lab[: len(a.vertices)])) == 1
    v2, f2 = meshlib.remove_small_components(v, f[: len(a.faces) + 3], min_vertices=10)
    assert len(v2) == len(a.vertices) and f2.max() < len(v2)


@pytest.mark.parametrize(
    "v, f, match",
    [
        (np.zeros((0, 3)), np.zeros((0, 3), int), "empty"),
        (np.full((3, 3), np.nan), np.array([[0, 1, 2]]), "NaN"),
        (np.zeros((3, 3)), np.zeros((0, 3), int), "no faces"),
        (np.zeros((3, 3)), np.array([[0, 1, 3]]), "out of range"),
        (np.zeros((3, 2)), np.array([[0, 1, 2]]), "shape"),
        (np.zeros((3, 3)), np.array([[0.0, 1.0, 2.0]]), "integer"),
    ],
)
def test_validate_mesh_names_the_problem(v, f, match):
    with pytest.raises(ValueError, match=match):
        meshlib.validate_mesh(v, f)


def test_weld_index_joins_coincident_vertices_only():
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=1)
    # Flat shading: every face gets its own three vertices.
    v = s.vertices[s.faces.reshape(-1)]
    n, idx = meshlib.weld_index(v, tol=1e-9)
    assert n == len(s.vertices)
    assert np.allclose(v, v[np.unique(idx, return_index=True)[1]][idx])
    f = np.arange(len(v)).reshape(-1, 3)
    assert meshlib.connected_components(f, len(v))[0] == len(s.faces)
    assert meshlib.connected_components(idx[f], n)[0] == 1
    assert meshlib.weld_index(np.zeros((0, 3)))[0] == 0


def test_component_vote_against_slow_reference():
    rng = np.random.default_rng(3)
    comp = rng.integers(0, 6, size=200)
    labels = np.where(rng.random(200) < 0.7, comp % 4, rng.integers(0, 4, size=200))
    for share in (0.0, 0.5, 0.8, 1.0, 2.0):
        out = meshlib.component_vote(labels, comp, share)
        ref = labels.copy()
        for c in np.unique(comp):
            m = comp == c
            vals, cnt = np.unique(labels[m], return_counts=True)
            if cnt.max() / m.sum() >= share:
                ref[m] = vals[cnt.argmax()]
        assert np.array_equal(out, ref), share
    assert np.array_equal(meshlib.component_vote(labels, comp, 2.0), labels)
    with pytest.raises(ValueError, match="shape"):
        meshlib.component_vote(labels, comp[:-1], 0.5)
