"""Stylized characters: rig still fits, new topology, disjoint train/test families, determinism."""

from dataclasses import replace

import numpy as np
import pytest

from data_gen import accessories as acc_lib
from data_gen import stylize as S
from zptlib.core.character import Character
from zptlib.core.mesh import unique_edges
from zptlib.core.pose import pose_character, sample_poses


@pytest.fixture(scope="module")
def made():
    """Three characters covering the re-meshing modes, from two Anny bodies."""
    st_a = replace(S.sample_style("train", 11), remesh="decimate", accessories=("hat", "cape", "tail"))
    st_b = replace(
        S.sample_style("test", 12), remesh="voxel", fuse_accessories=True, accessories=("wings", "horns")
    )
    st_c = replace(
        S.sample_style("test", 13), remesh="voxel", fuse_accessories=False, accessories=("sword", "hair")
    )
    styles = [st_a, st_b, st_c]
    bases = S.base_characters(styles, names=["a", "b", "c"])
    chars = [S.stylize_character(b, s, s.seed) for b, s in zip(bases, styles)]
    return styles, bases, chars


def test_identity_pose_returns_rest_mesh(made):
    for c in made[2]:
        posed = pose_character(c, np.zeros((1, 21, 3), np.float32)).vertices[0].numpy()
        np.testing.assert_allclose(posed, c.vertices, atol=1e-5)


def test_topology_differs_from_anny_and_budget(made):
    for base, c in zip(made[1], made[2]):
        assert base.num_vertices == S.ANNY_VERTICES
        assert c.num_vertices != S.ANNY_VERTICES or not np.array_equal(c.faces, base.faces)
        assert 2000 <= c.num_vertices <= 14000
        assert c.meta["num_vertices"] == c.num_vertices
        assert abs(float(c.vertices[:, 1].min())) < 1e-5  # feet on the ground


def test_weights_and_pose_sanity(made):
    poses = sample_poses(6, seed=5)
    for c in made[2]:
        assert np.all(c.weights >= 0)
        np.testing.assert_allclose(c.weights.sum(1), 1.0, atol=1e-4)
        e = unique_edges(c.faces)
        l0 = np.linalg.norm(c.vertices[e[:, 0]] - c.vertices[e[:, 1]], axis=1)
        P = pose_character(c, poses).vertices.numpy()
        assert np.isfinite(P).all()
        l1 = np.linalg.norm(P[:, e[:, 0]] - P[:, e[:, 1]], axis=2)
        change = np.abs(l1 - l0) / np.median(l0)
        # LBS pinches at bent joints, but no edge may explode.
        assert change.max() < 12, (c.name, change.max())
        assert np.quantile(change, 0.99) < 2.5
        ext = P.max(1) - P.min(1)
        assert ext.max() < 3 * c.height


def test_components_and_accessories_recorded(made):
    styles, _, chars = made
    for s, c in zip(styles, chars):
        assert c.meta["accessory_kinds"] == list(s.accessories)
        assert c.meta["family"] == s.family
        assert set(c.meta["factors"]) == set(S.FACTORS)
    # Decimation keeps the accessories as separate shells.
    assert chars[0].meta["components"] > 1
    assert chars[2].meta["components"] > 1


def test_same_seed_same_character(made):
    styles, bases, chars = made
    for i in (0, 1):
        again = S.stylize_character(bases[i], styles[i], styles[i].seed)
        np.testing.assert_array_equal(again.vertices, chars[i].vertices)
        np.testing.assert_array_equal(again.faces, chars[i].faces)
        np.testing.assert_array_equal(again.weights, chars[i].weights)
    assert S.sample_style("test", 3) == S.sample_style("test", 3)
    assert S.sample_style("train", 3) != S.sample_style("test", 3)


def test_style_families_disjoint():
    train = [S.sample_style("train", s) for s in range(300)]
    test = [S.sample_style("test", s) for s in range(300)]
    tr = S.FACTOR_RANGES["train"]
    for st in train:
        for k, v in st.factors().items():
            assert tr[k][0] - 1e-9 <= v <= tr[k][1] + 1e-9, (k, v)
        assert not set(st.accessories) & set(acc_lib.TEST_ONLY_KINDS)
    for st in test:
        outside = [k for k, v in st.factors().items() if not tr[k][0] <= v <= tr[k][1]]
        assert outside, "every test style exaggerates beyond the train range"
        assert set(st.accessories) & set(acc_lib.TEST_ONLY_KINDS)
    for st in train + test:
        for a in st.accessories:
            for b in st.accessories:
                assert frozenset((a, b)) not in acc_lib.EXCLUSIVE or a == b
    assert max(s.head_scale for s in test) > max(s.head_scale for s in train)
    assert len(acc_lib.ACCESSORY_KINDS) >= 8 and len(acc_lib.TEST_ONLY_KINDS) >= 3


@pytest.mark.slow
def test_classic_family_in_the_built_sets():
    # The classic styles are one family of the stylized sets (data_gen/families.py).
    from data_gen.build import build
    from zptlib.io.datasets import load_character_set

    build("stylized-train", "fast", quiet=True)
    build("stylized-test", "fast", quiet=True)
    sets = {
        s: load_character_set(s, "fast", samples=False).characters
        for s in ("stylized-train", "stylized-test")
    }
    tr, te = ([c for c in sets[s] if c.meta["style_family"] == "classic"] for s in sets)
    assert tr and te
    seeds_tr = {c.meta["style"]["seed"] for c in tr}
    seeds_te = {c.meta["style"]["seed"] for c in te}
    assert not seeds_tr & seeds_te
    assert all(c.meta["family"] == "train" for c in tr) and all(c.meta["family"] == "test" for c in te)
    assert not {k for c in tr for k in c.meta["accessory_kinds"]} & set(acc_lib.TEST_ONLY_KINDS)
    assert all(c.num_vertices != S.ANNY_VERTICES for c in tr + te)


def test_bad_input_raises():
    with pytest.raises(ValueError):
        S.sample_style("mixamo", 0)
    with pytest.raises(ValueError):
        S.sample_style("train", -1)
    with pytest.raises(ValueError):
        replace(S.sample_style("train", 0), head_scale=9.0).validate()
    with pytest.raises(ValueError):
        replace(S.sample_style("train", 0), accessories=("jetpack",)).validate()
    with pytest.raises(ValueError):
        replace(S.sample_style("train", 0), remesh="magic").validate()
    with pytest.raises(ValueError):
        S.stylize_character("not a character", S.sample_style("train", 0), 0)
    with pytest.raises(ValueError):
        S.sample_stylized("train", 0, 0)
    tiny = Character(np.eye(3), np.array([[0, 1, 2]]), np.full((3, 21), 1 / 21), np.zeros((21, 3)))
    with pytest.raises(ValueError):
        S.stylize_character(tiny, S.sample_style("train", 0), 0)
    with pytest.raises(ValueError):
        acc_lib.make_accessory("jetpack", tiny, 0)
