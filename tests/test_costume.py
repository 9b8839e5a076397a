"""Humans in costume: valid rigs, garments outside the body, posing, determinism, measured lengths."""

import json

import numpy as np
import pytest

from data_gen import costume as C
from data_gen.clothing import garment_mask
from zptlib.core.pose import pose_character, sample_poses
from zptlib.core.sampling import winding_numbers
from zptlib.core.skeleton import HUMAN
from tests.character_helpers import assert_same_character

N = 4  # characters per split
J = HUMAN.joint_index
_CACHE: dict = {}


def _make(seed: int, split: str):
    """make_character, built once per test session."""
    if (seed, split) not in _CACHE:
        _CACHE[seed, split] = C.make_character(seed, split)
    return _CACHE[seed, split]


@pytest.fixture(scope="module")
def sets():
    """``split -> N characters`` from the public sampler, seed 7 (items cached for reuse)."""
    out = {s: C.sample_costume(N, seed=7, split=s) for s in C.SPLITS}
    for s, chars in out.items():
        for c in chars:
            _CACHE.setdefault((c.meta["seed"], s), c)
    return out


def _wearing(kind: str, split: str, n: int, variant: str | None = None) -> list[int]:
    """The first ``n`` seeds whose drawn outfit has ``kind`` (and the variant, if given)."""
    seeds = []
    for seed in range(1000):
        p = C.draw_params(seed, split)
        if kind in p["pieces"] and (variant is None or p["variant"] == variant):
            seeds.append(seed)
            if len(seeds) == n:
                return seeds
    raise AssertionError(f"no {kind} in {split}")


def _piece(c, g) -> np.ndarray:
    return c.vertices[g["first_vertex"] : g["first_vertex"] + g["num_vertices"]].astype(np.float64)


@pytest.mark.parametrize("split", C.SPLITS)
def test_valid_rigged_characters(sets, split):
    for c in sets[split]:
        v, f, w, jt = c.vertices, c.faces, c.weights, c.joints
        assert np.isfinite(v).all() and np.isfinite(w).all() and np.isfinite(jt).all()
        assert f.min() >= 0 and f.max() < len(v)
        assert (w >= 0).all()
        np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-5)
        assert abs(float(v[:, 1].min())) < 1e-5  # feet on the ground, no hem below them
        np.testing.assert_allclose(jt[J("pelvis")][[0, 2]], 0.0, atol=1e-5)
        assert len(np.unique(c.part_labels())) == HUMAN.num_parts
        for s, sign in (("L", 1.0), ("R", -1.0)):
            arm = jt[J(f"wrist.{s}")] - jt[J(f"upperarm.{s}")]
            assert sign * arm[0] > 0.98 * np.linalg.norm(arm)  # T-pose
            foot = v[c.part_labels() == HUMAN.part_index(f"foot.{s}")]
            ankle = jt[J(f"foot.{s}")]
            assert foot[:, 2].max() - ankle[2] > 2 * (ankle[2] - foot[:, 2].min())  # facing +Z
        assert 1 <= len(c.meta["pieces"]) <= 4
        assert c.meta["family"] == "costume" and c.meta["split"] == split
        json.dumps(c.meta)  # serialisable (Character.save stores it as JSON)


@pytest.mark.parametrize("split", C.SPLITS)
def test_meta_says_which_vertices_are_which(sets, split):
    from zptlib.core.body import anny_characters

    for c in sets[split]:
        nb = c.meta["body_vertices"]
        # The body comes first and is the plain Anny body of the drawn phenotypes.
        ph = {k: np.array([v]) for k, v in c.meta["params"]["body"].items()}
        body = anny_characters(ph)[0]
        np.testing.assert_array_equal(c.vertices[:nb], body.vertices)
        np.testing.assert_array_equal(c.weights[:nb], body.weights)
        # Pieces follow one another and cover every other vertex; faces stay inside a piece.
        start = nb
        for g in c.meta["garments"]:
            assert g["first_vertex"] == start and g["num_vertices"] > 0
            start += g["num_vertices"]
        assert start == c.num_vertices
        lab = C.costume_labels(c)
        assert (lab[c.faces] == lab[c.faces[:, :1]]).all()
        np.testing.assert_array_equal(garment_mask(c), lab > 0)
        assert [g["kind"] for g in c.meta["garments"]] == c.meta["pieces"]
        assert set(np.unique(lab)) == set(range(len(c.meta["garments"]) + 1))


@pytest.mark.parametrize("split", C.SPLITS)
def test_garments_are_outside_the_body(sets, split):
    for c in sets[split]:
        nb = c.meta["body_vertices"]
        bf = c.faces[(c.faces < nb).all(axis=1)]
        for g in c.meta["garments"]:
            inside = winding_numbers(c.vertices[:nb], bf, _piece(c, g)) > 0.5
            # A few hair-cap vertices in the creases behind the ears; everything else is outside.
            assert inside.mean() < 0.02, (c.name, g["kind"], inside.mean())


@pytest.mark.parametrize("split", C.SPLITS)
def test_posing(sets, split):
    poses = sample_poses(4, seed=3)
    for c in sets[split][:3]:
        rest = pose_character(c, np.zeros((1, HUMAN.num_joints, 3), np.float32)).vertices[0].numpy()
        np.testing.assert_allclose(rest, c.vertices, atol=1e-5)
        P = pose_character(c, poses).vertices.numpy()
        assert np.isfinite(P).all()
        assert (P.max(1) - P.min(1)).max() < 3 * c.height


def test_same_seed_same_character_in_any_order(sets):
    # Item 2 built on its own equals item 2 of the set built in order.
    ref = sets["train"][2]
    alone = C.make_character(7 * 100_000 + 2, "train")
    assert alone.meta["seed"] == ref.meta["seed"] == 700_002
    assert_same_character(alone, ref)
    # The splits are different streams.
    assert not np.array_equal(sets["test"][2].joints, ref.joints)


def test_skinning_follows_the_intended_joints():
    def heavy(w, names):  # share of the rows whose weight is mostly on these joints
        return float((w[:, [J(n) for n in names]].sum(1) > 0.99).mean())

    for kind in ("hair", "skirt", "cape", "sleeves"):
        c = _make(_wearing(kind, "train", 1)[0], "train")
        g = next(g for g in c.meta["garments"] if g["kind"] == kind)
        sl = slice(g["first_vertex"], g["first_vertex"] + g["num_vertices"])
        v, w = c.vertices[sl], c.weights[sl].astype(np.float64)
        if kind == "hair":
            # (the cap copies the scalp's weights, a few of which have a trace of the clavicles)
            assert heavy(w, ["head", "neck", "spine_upper", "spine_lower", "pelvis"]) > 0.99
            top = v[:, 1] > c.joints[J("head"), 1] + 0.05
            assert (w[top, J("head")] > 0.9).mean() > 0.95  # the cap and the top turn with the head
            low = v[:, 1] < c.joints[J("neck"), 1] - 0.08
            if low.any():  # the lower strands follow the back
                assert (w[low][:, [J("spine_upper"), J("spine_lower"), J("pelvis")]].sum(1) > 0.5).all()
        elif kind == "skirt":
            # clothing's kNN skinning: the pelvis and the thighs (the waistband a little of the spine)
            mass = w.sum(0) / len(w)
            assert mass[[J("pelvis"), J("spine_lower"), J("upperleg.L"), J("upperleg.R")]].sum() > 0.98
            assert mass[J("upperleg.L")] + mass[J("upperleg.R")] > 0.3
        elif kind == "cape":
            assert heavy(w, ["spine_upper", "spine_lower", "pelvis", "clavicle.L", "clavicle.R", "upperleg.L",
                             "upperleg.R"]) == 1.0  # fmt: skip
            top = v[:, 1] > c.joints[J("clavicle.L"), 1] - 0.03
            assert (w[top][:, [J("clavicle.L"), J("clavicle.R")]].sum(1) > 0.3).any()
        else:
            assert heavy(w, ["upperarm.L", "lowerarm.L", "upperarm.R", "lowerarm.R"]) == 1.0
            left = v[:, 0] > 0
            assert (w[left][:, [J("upperarm.R"), J("lowerarm.R")]] == 0).all()


@pytest.mark.parametrize("split", C.SPLITS)
def test_measured_lengths_lie_in_the_drawn_ranges(split):
    cases = [("hair", None), ("skirt", None), ("cape", None)]
    if split == "test":
        cases.append(("hair", "braid"))
    for kind, variant in cases:
        for seed in _wearing(kind, split, 2, variant):
            c = _make(seed, split)
            jt = c.joints.astype(np.float64)
            y_sh = 0.5 * (jt[J("upperarm.L"), 1] + jt[J("upperarm.R"), 1])
            y_waist = jt[J("spine_lower"), 1]
            y_hip = 0.5 * (jt[J("upperleg.L"), 1] + jt[J("upperleg.R"), 1])
            y_low = 0.5 * (jt[J("foot.L"), 1] + jt[J("foot.R"), 1]) + 0.06
            name = "braid" if c.meta["variant"] == "braid" and kind == "hair" else kind
            g = next(g for g in c.meta["garments"] if g["kind"] == name)
            lowest = _piece(c, g)[:, 1].min()
            measured = {
                "hair": (y_sh - lowest) / (y_sh - y_waist),
                "braid": (y_sh - lowest) / (y_sh - y_waist),
                "skirt": (y_hip - lowest) / (y_hip - y_low),
                "cape": (y_waist - lowest) / (y_waist - y_low),
            }[name]
            key = f"{name}_length"
            lo, hi = C.RANGES[split][name][key]
            drawn = c.meta["params"][name][key]
            # The sheets' thickness may carry the lowest point a few millimetres past the hem.
            assert lo - 0.02 <= measured <= hi + 0.02, (c.name, key, measured)
            assert abs(measured - drawn) < 0.02, (c.name, key, measured, drawn)
            assert c.meta["measured"][key] == pytest.approx(measured, abs=1e-5)


def test_drawn_parameters_follow_the_tables():
    seen = {s: set() for s in C.SPLITS}
    counts = {s: [] for s in C.SPLITS}
    for split in C.SPLITS:
        for seed in range(300):
            p = C.draw_params(seed, split)
            seen[split].add(p["variant"])
            counts[split].append(len(p["pieces"]))
            assert p["pieces"] == [k for k in C.PIECES if k in p["pieces"]]  # build order
            if p["variant"] == "braid":
                assert "hair" in p["pieces"] and "braid" in p and "hair" not in p
            for table in ["body"] + [k for k in ("hair", "braid", "skirt", "cape", "sleeves") if k in p]:
                assert set(p[table]) == set(C.RANGES[split][table])
                for k, (lo, hi) in C.RANGES[split][table].items():
                    assert lo <= p[table][k] <= hi, (split, table, k, p[table][k])
    assert C.TEST_ONLY_VARIANT in seen["test"] and C.TEST_ONLY_VARIANT not in seen["train"]
    assert seen["train"] == set(C.VARIANT_WEIGHTS["train"]) and seen["test"] == set(C.VARIANT_WEIGHTS["test"])
    assert "braid" not in C.RANGES["train"]
    for split in C.SPLITS:
        n = np.array(counts[split])
        assert n.min() >= 1 and ((n == 2) | (n == 3)).mean() > 0.55  # at least one, often two or three


def test_train_ranges_cover_most_of_test():
    for table, train in C.RANGES["train"].items():
        test = C.RANGES["test"][table]
        assert set(train) == set(test)
        for k, (lo, hi) in test.items():
            tlo, thi = train[k]
            overlap = max(0.0, min(hi, thi) - max(lo, tlo))
            assert overlap >= 0.75 * (hi - lo), (table, k)


def test_every_parameter_is_documented():
    doc = C.__doc__
    names = {k for split in C.RANGES.values() for t in split.values() for k in t}
    for name in names | set(C.PIECES) | {C.TEST_ONLY_VARIANT} | set(C.VARIANT_WEIGHTS["train"]):
        assert name in doc, name


def test_bad_arguments():
    with pytest.raises(ValueError, match="split"):
        C.sample_costume(1, 0, split="val")
    with pytest.raises(ValueError, match="seed"):
        C.draw_params(-1)
    with pytest.raises(ValueError, match="n must"):
        C.sample_costume(0, 0)
