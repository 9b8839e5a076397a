"""Cartoon style families: measured ranges, valid rigs, determinism, posing, documented tables."""

import json

import numpy as np
import pytest

from data_gen import cartoon as C
from data_gen.measure import measure
from zptlib.core.pose import pose_character, sample_poses
from zptlib.core.skeleton import HUMAN
from tests.character_helpers import assert_same_character

N = 8  # characters per family and split
CASES = [(f, s) for f in C.FAMILIES for s in C.SPLITS]
SAMPLERS = {"chibi": C.sample_chibi, "cartoon": C.sample_cartoon, "lowpoly": C.sample_lowpoly}


@pytest.fixture(scope="module")
def sets():
    """``(family, split) -> N characters`` from the public samplers, seed 7."""
    return {(f, s): SAMPLERS[f](N, seed=7, split=s) for f, s in CASES}


@pytest.mark.parametrize("family,split", CASES)
def test_measured_ranges(sets, avatar, family, split):
    ref = measure(avatar)
    for c in sets[family, split]:
        m = measure(c)
        assert c.meta["measured"] == pytest.approx(m.as_dict())
        if family == "chibi":
            assert 0.25 <= m.head_share <= 0.45, (c.name, m.head_share)
            assert abs(m.head_share - c.meta["params"]["head_share"]) < 0.003
            assert m.arm_span_ratio < 1.3  # stubby arms, unlike a human's ~1.0 span on a 7-head body
        elif family == "cartoon":
            assert m.hand_size >= C.CARTOON_MIN_FACTOR * ref.hand_size, (c.name, m.hand_size)
            assert m.foot_size >= C.CARTOON_MIN_FACTOR * ref.foot_size, (c.name, m.foot_size)
        else:
            assert 300 <= m.num_faces <= 2000, (c.name, m.num_faces)
            assert c.meta["flat_shading"] is True
            lo, hi = C.RANGES[split]["lowpoly"][c.meta["variant"]].get(
                "faces", C.RANGES[split]["lowpoly"]["common"]["faces"]
            )
            assert 0.97 * lo <= m.num_faces <= 1.03 * hi
        if family != "lowpoly":
            assert c.meta["flat_shading"] is False


@pytest.mark.parametrize("family,split", CASES)
def test_valid_rigged_characters(sets, family, split):
    J = HUMAN.joint_index
    for c in sets[family, split]:
        v, f, w, jt = c.vertices, c.faces, c.weights, c.joints
        assert np.isfinite(v).all() and np.isfinite(w).all() and np.isfinite(jt).all()
        assert f.min() >= 0 and f.max() < len(v)
        assert (w >= 0).all()
        np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-5)
        assert abs(float(v[:, 1].min())) < 1e-5  # feet on the ground
        np.testing.assert_allclose(jt[J("pelvis")][[0, 2]], 0.0, atol=1e-5)  # pelvis on the Y axis
        assert len(np.unique(c.part_labels())) == HUMAN.num_parts
        for s, sign in (("L", 1.0), ("R", -1.0)):
            # T-pose: the arm points along +-X.
            arm = jt[J(f"wrist.{s}")] - jt[J(f"upperarm.{s}")]
            assert sign * arm[0] > 0.98 * np.linalg.norm(arm)
            # Facing +Z: the toes are in front of the ankle.
            foot = v[c.part_labels() == HUMAN.part_index(f"foot.{s}")]
            ankle = jt[J(f"foot.{s}")]
            assert foot[:, 2].max() - ankle[2] > 2 * (ankle[2] - foot[:, 2].min())
        assert c.meta["family"] == family and c.meta["split"] == split
        json.dumps(c.meta)  # serialisable (Character.save stores it as JSON)


@pytest.mark.parametrize("family", C.FAMILIES)
def test_same_seed_same_character_in_any_order(sets, family):
    # Item 2 built alone, before anything else of its set, equals item 2 of the set.
    ref = sets[family, "train"][2]
    alone = C.make_character(family, 7 * 100_000 + 2, "train")
    assert alone.meta["seed"] == ref.meta["seed"] == 700_002
    assert_same_character(alone, ref)
    # The splits are different streams.
    assert not np.array_equal(sets[family, "test"][2].joints, ref.joints)


@pytest.mark.parametrize("family,split", CASES)
def test_posing(sets, family, split):
    poses = sample_poses(4, seed=3)
    for c in sets[family, split][:3]:
        rest = pose_character(c, np.zeros((1, HUMAN.num_joints, 3), np.float32)).vertices[0].numpy()
        np.testing.assert_allclose(rest, c.vertices, atol=1e-5)
        P = pose_character(c, poses).vertices.numpy()
        assert np.isfinite(P).all()
        assert (P.max(1) - P.min(1)).max() < 3 * c.height


@pytest.mark.parametrize("family", C.FAMILIES)
def test_drawn_parameters_follow_the_tables(family):
    seen = {s: set() for s in C.SPLITS}
    for split in C.SPLITS:
        for seed in range(200):
            p = C.draw_params(family, seed, split)
            seen[split].add(p["variant"])
            table = dict(C.RANGES[split][family]["common"], **C.RANGES[split][family][p["variant"]])
            for k, (lo, hi) in table.items():
                assert lo <= p[k] <= hi, (family, split, k, p[k])
            if family == "lowpoly":
                assert p["source"] in C.LOWPOLY_SOURCES
    only = C.TEST_ONLY_VARIANTS[family]
    assert only in seen["test"] and only not in seen["train"]
    assert seen["train"] == set(C.VARIANT_WEIGHTS["train"][family])
    assert seen["test"] == set(C.VARIANT_WEIGHTS["test"][family])


@pytest.mark.parametrize("family", C.FAMILIES)
def test_train_ranges_cover_most_of_test(family):
    # Outside the test-only variant, each test range is mostly inside the train one.
    for variant in C.VARIANT_WEIGHTS["train"][family]:
        train = dict(C.RANGES["train"][family]["common"], **C.RANGES["train"][family][variant])
        test = dict(C.RANGES["test"][family]["common"], **C.RANGES["test"][family][variant])
        assert set(train) == set(test)
        for k, (lo, hi) in test.items():
            tlo, thi = train[k]
            if hi == lo:
                assert (tlo, thi) == (lo, hi)
                continue
            overlap = max(0.0, min(hi, thi) - max(lo, tlo))
            assert overlap >= 0.6 * (hi - lo), (family, variant, k)


def test_bad_arguments():
    with pytest.raises(ValueError, match="family"):
        C.make_character("anime", 0)
    with pytest.raises(ValueError, match="split"):
        C.sample_chibi(1, 0, split="val")
    with pytest.raises(ValueError, match="seed"):
        C.draw_params("chibi", -1)
    with pytest.raises(ValueError, match="n must"):
        C.sample_cartoon(0, 0)


def test_every_parameter_is_documented():
    doc = C.__doc__
    names = {k for split in C.RANGES.values() for fam in split.values() for t in fam.values() for k in t}
    variants = {v for split in C.VARIANT_WEIGHTS.values() for fam in split.values() for v in fam}
    for name in names | variants:
        assert name in doc, name
    for family, variant in C.TEST_ONLY_VARIANTS.items():
        assert variant not in C.VARIANT_WEIGHTS["train"][family]
