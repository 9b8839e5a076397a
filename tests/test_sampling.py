import numpy as np
import pytest
import torch
import trimesh

from zptlib.core import sampling
from zptlib.core.pose import pose_character, sample_poses


def test_surface_samples_reproducible_and_on_the_surface(avatar):
    a = sampling.sample_surface(avatar.vertices, avatar.faces, 5000, seed=1)
    b = sampling.sample_surface(avatar.vertices, avatar.faces, 5000, seed=1)
    assert np.array_equal(a.face, b.face) and np.array_equal(a.bary, b.bary)
    assert (a.bary >= 0).all() and np.allclose(a.bary.sum(1), 1, atol=1e-6)
    mesh = trimesh.Trimesh(avatar.vertices, avatar.faces, process=False)
    _, dist, _ = trimesh.proximity.closest_point(mesh, a.points(avatar.vertices, avatar.faces)[:500])
    assert dist.max() < 1e-5


def test_barycentric_posing_equals_slow_reference_and_lbs(avatar):
    s = sampling.sample_surface(avatar.vertices, avatar.faces, 4000, seed=2)
    posed = pose_character(avatar, sample_poses(3, seed=5)).vertices  # (3, V, 3)
    fast = s.points(posed, avatar.faces)
    slow = torch.stack([
        torch.stack([sum(float(s.bary[i, k]) * posed[b, avatar.faces[s.face[i], k]] for k in range(3))
                     for i in range(0, 4000, 97)])
        for b in range(3)
    ])  # fmt: skip
    assert (fast[:, ::97] - slow).norm(dim=-1).max() < 1e-5
    # LBS of the material point itself (its weights interpolated over the face) is the same point
    # wherever the weights are constant over the face; elsewhere the two differ at second order
    # (edge length x weight change x joint rotation), which we bound.
    rest_pts = s.points(avatar.vertices, avatar.faces)
    lbs_pts = pose_character(avatar, sample_poses(3, seed=5), points=rest_pts,
                             point_weights=s.interpolate(avatar.weights, avatar.faces)).vertices  # fmt: skip
    err = (fast - lbs_pts).norm(dim=-1)
    w = avatar.weights[avatar.faces[s.face]]
    rigid = torch.as_tensor(np.abs(w - w[:, :1]).max(axis=(1, 2)) < 1e-6)
    assert rigid.sum() > 100
    assert err[:, rigid].max() < 1e-5
    assert err.mean() < 5e-4 and err.max() < 1e-2


def test_sample_labels_follow_the_face(avatar):
    s = sampling.sample_surface(avatar.vertices, avatar.faces, 3000, seed=4)
    labels = avatar.part_labels()
    lab = s.labels(labels, avatar.faces)
    corners = labels[avatar.faces[s.face]]
    assert ((corners == lab[:, None]).any(axis=1)).all()


def test_occupancy_query_mixture(avatar):
    cfg = sampling.OccupancySamplerConfig()
    q = sampling.sample_occupancy_queries(avatar.vertices, avatar.faces, 10000, seed=0, config=cfg)
    assert q.shape == (10000, 3) and q.dtype == np.float32
    assert np.array_equal(q, sampling.sample_occupancy_queries(avatar.vertices, avatar.faces, 10000, seed=0))
    lo, hi = sampling.bounding_box(avatar.vertices, cfg.padding)
    uni = q[int(10000 * cfg.near_fraction) :]
    assert ((uni >= lo) & (uni <= hi)).all()
    mesh = trimesh.Trimesh(avatar.vertices, avatar.faces, process=False)
    _, d, _ = trimesh.proximity.closest_point(mesh, q[:2000:4])  # first shell: within a few sigma
    assert np.median(d) < 3 * cfg.sigma_near * avatar.height


@pytest.mark.parametrize("shape", ["sphere", "torus", pytest.param("anny", marks=pytest.mark.slow)])
def test_winding_occupancy_equals_contains_on_watertight_meshes(shape, avatar):
    if shape == "sphere":
        m = trimesh.creation.icosphere(subdivisions=3)
    elif shape == "torus":
        m = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3)
    else:
        m = trimesh.Trimesh(avatar.vertices, avatar.faces, process=False)
    assert m.is_watertight
    q = sampling.sample_occupancy_queries(m.vertices, m.faces, 3000, seed=1)
    assert np.array_equal(sampling.occupancy(m.vertices, m.faces, q), m.contains(q))


def test_winding_occupancy_survives_a_hole(avatar):
    v, f = avatar.vertices, avatar.faces
    q = sampling.sample_occupancy_queries(v, f, 20000, seed=3)
    truth = sampling.occupancy(v, f, q)
    # Punch a hole: drop every face within 4 cm of a point on the belly.
    centre = v[np.argmax(v[:, 2] * (np.abs(v[:, 1] - 1.0) < 0.05))]
    keep = np.linalg.norm(v[f].mean(1) - centre, axis=1) > 0.04
    assert (~keep).sum() > 20
    holed = f[keep]
    assert not trimesh.Trimesh(v, holed, process=False).is_watertight
    acc = (sampling.occupancy(v, holed, q) == truth).mean()
    assert acc > 0.99


@pytest.mark.parametrize(
    "v, f, msg",
    [
        (np.zeros((0, 3)), np.zeros((0, 3), int), "empty"),
        (np.full((3, 3), np.nan), np.array([[0, 1, 2]]), "NaN"),
        (np.eye(3), np.zeros((0, 3), int), "no faces"),
        (np.eye(3), np.array([[0, 1, 5]]), "out of range"),
        (np.eye(3)[:, :2], np.array([[0, 1, 2]]), "shape"),
    ],
)
def test_bad_meshes_are_clear_errors(v, f, msg):
    for call in (
        lambda: sampling.sample_surface(v, f, 10, seed=0),
        lambda: sampling.sample_occupancy_queries(v, f, 10, seed=0),
        lambda: sampling.occupancy(v, f, np.zeros((2, 3))),
    ):
        with pytest.raises(ValueError, match=msg):
            call()


def test_bad_query_points_are_clear_errors(avatar):
    with pytest.raises(ValueError, match="NaN"):
        sampling.occupancy(avatar.vertices, avatar.faces, np.full((2, 3), np.nan))
