"""Clothed test humans: garments are skinned smoothly, stay outside the body and follow poses."""

import numpy as np
import pytest

from data_gen import clothing
from data_gen.clothing import GARMENT_RANGES, GarmentSpec, dress, garment_mask, sample_outfit
from zptlib.core.pose import pose_character, sample_poses
from zptlib.core.sampling import winding_numbers


def _edges(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


@pytest.fixture(scope="module")
def dressed(avatar):
    """The average human in three outfits: shirt + skirt, trousers + long coat, top + baggy trousers."""
    out = {}
    for i, fam in enumerate(("top+skirt", "long-coat", "top+baggy")):
        out[fam] = dress(avatar, sample_outfit(10 + i, family=fam), seed=10 + i)
    return out


def test_identity_pose_returns_rest_mesh(dressed):
    for c in dressed.values():
        posed = pose_character(c, np.zeros((1, 21, 3), np.float32)).vertices[0].numpy()
        np.testing.assert_allclose(posed, c.vertices, atol=1e-5)


def test_one_character_with_garments_and_body(dressed, avatar):
    for fam, c in dressed.items():
        gm = garment_mask(c)
        nb = c.meta["body_vertices"]
        assert gm.sum() == c.num_vertices - nb and not gm[:nb].any()
        assert c.num_vertices < 25000  # moderate size
        assert nb < avatar.num_vertices  # skin under tight shells is removed
        kinds = c.meta["garment_kinds"]
        slots = {clothing.GARMENT_SLOTS[k] for k in kinds}
        assert "full" in slots or {"top", "bottom"} <= slots, (fam, kinds)
        for g in c.meta["garments"]:
            assert g["thickness"] > 0
    # Body vertices keep their positions and weights exactly.
    from scipy.spatial import cKDTree

    c = dressed["top+skirt"]
    nb = c.meta["body_vertices"]
    d, i = cKDTree(avatar.vertices).query(c.vertices[:nb])
    assert d.max() < 1e-6
    np.testing.assert_array_equal(c.weights[:nb], avatar.weights[i])


def test_garment_weights_normalised_and_smooth(dressed):
    for c in dressed.values():
        gm = garment_mask(c)
        w = c.weights[gm]
        assert (w >= 0).all()
        np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-5)
        e = _edges(c.faces)
        e = e[gm[e[:, 0]] & gm[e[:, 1]]]
        jump = np.abs(c.weights[e[:, 0]] - c.weights[e[:, 1]]).sum(axis=1)  # L1 over joints
        assert jump.max() < 0.6
        assert np.percentile(jump, 99) < 0.45


def test_posed_garments_do_not_tear(dressed):
    poses = sample_poses(12, seed=7)
    for fam, c in dressed.items():
        gm = garment_mask(c)
        e = _edges(c.faces)
        e = e[gm[e[:, 0]]]
        v = pose_character(c, poses).vertices.numpy()
        rest = np.linalg.norm(c.vertices[e[:, 0]] - c.vertices[e[:, 1]], axis=1)
        ratio = np.linalg.norm(v[:, e[:, 0]] - v[:, e[:, 1]], axis=2) / rest
        assert abs(np.median(ratio) - 1) < 0.05, fam
        assert np.percentile(ratio, 99) < 2.5, fam
        assert np.percentile(ratio, 99.9) < 4.0, fam
        assert ratio.max() < 25, fam  # no exploding weights


def test_garments_lie_outside_the_body(dressed, avatar):
    for fam, c in dressed.items():
        wn = winding_numbers(avatar.vertices, avatar.faces, c.vertices[garment_mask(c)])
        assert (wn < 0.5).mean() > 0.99, fam


def test_skirt_bridges_the_legs(dressed, avatar):
    """Below the crotch the skirt passes in front of and behind the gap between the legs, away
    from the skin, instead of wrapping each leg."""
    c = dressed["top+skirt"]
    g = next(g for g in c.meta["garments"] if g["kind"] == "skirt")
    sk = c.vertices[g["first_vertex"] : g["first_vertex"] + g["num_vertices"]]
    y = float(np.median(sk[:, 1]))  # mid-skirt, well below the crotch
    ring = sk[(np.abs(sk[:, 1] - y) < 0.02) & (np.abs(sk[:, 0]) < 0.02)]
    assert (ring[:, 2] > 0.05).any() and (ring[:, 2] < -0.05).any()
    from scipy.spatial import cKDTree

    assert cKDTree(avatar.vertices).query(ring)[0].min() > 0.03


def test_same_seed_same_character(avatar, dressed):
    outfit = sample_outfit(10, family="top+skirt")
    again = dress(avatar, outfit, seed=10)
    c = dressed["top+skirt"]
    assert np.array_equal(again.vertices, c.vertices) and np.array_equal(again.weights, c.weights)
    assert sample_outfit(3) == sample_outfit(3)
    other = dress(avatar, outfit, seed=11)
    assert not np.array_equal(other.vertices, c.vertices)


def test_sampled_outfits_inside_documented_ranges():
    for s in range(60):
        outfit = sample_outfit(s)
        slots = [g.slot for g in outfit]
        assert "full" in slots or ("top" in slots and "bottom" in slots)
        for g in outfit:
            for k, (lo, hi) in GARMENT_RANGES[g.kind].items():
                assert lo <= getattr(g, k) <= hi
    kinds = {g.kind for s in range(60) for g in sample_outfit(s)}
    assert kinds == set(clothing.GARMENT_KINDS)


def test_clothed_bodies_have_their_own_phenotype_stream():
    from data_gen.humans import PHENOTYPE_RANGES, sample_phenotypes

    ph, seeds, fams = clothing._draws(16, seed=3000)
    small = clothing._draws(4, seed=3000)
    assert small[1] == seeds[:4] and small[2] == fams[:4]  # the fast set is part of the full one
    assert len(set(fams[:5])) == 5
    for k, (lo, hi) in PHENOTYPE_RANGES.items():
        assert np.array_equal(small[0][k], ph[k][:4])
        assert (ph[k] >= lo).all() and (ph[k] <= hi).all()
        for s in (0, 3000):  # the training humans' seed, and the same integer seed
            assert not np.isclose(ph[k][:, None], sample_phenotypes(40, s)[k][None]).any()


def test_bad_input_raises(avatar):
    with pytest.raises(ValueError, match="unknown garment kind"):
        GarmentSpec("hat", thickness=0.01)
    with pytest.raises(ValueError, match="thickness"):
        GarmentSpec("shirt", thickness=-0.01)
    with pytest.raises(ValueError, match="length"):
        GarmentSpec("skirt", thickness=0.01, length=1.5)
    with pytest.raises(ValueError, match="empty"):
        dress(avatar, [])
    with pytest.raises(ValueError, match="at most once"):
        dress(avatar, [GarmentSpec("shirt", 0.01), GarmentSpec("shirt", 0.01)])
    with pytest.raises(ValueError, match="one bottom"):
        dress(avatar, [GarmentSpec("trousers", 0.01), GarmentSpec("skirt", 0.01, flare=0.2)])
    with pytest.raises(ValueError, match="Character"):
        dress(avatar.vertices, None)
    with pytest.raises(ValueError, match="GarmentSpec"):
        dress(avatar, ["shirt"])
    with pytest.raises(ValueError, match="family"):
        sample_outfit(0, family="swimwear")
