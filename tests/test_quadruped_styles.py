"""Tests of data_gen/quadruped_styles.py (stylized quadrupeds: exaggerated training-family animals
with accessories as separate rigid closed shells) and of its ``quadruped-stylized`` set."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from data_gen import build
from data_gen import quadruped_styles as qs
from data_gen import quadrupeds as quads
from zptlib.io import datasets
from zptlib.core.character import Character
from zptlib.core.pose import pose_character, sample_poses
from zptlib.core.presets import data_preset
from zptlib.core.sampling import winding_numbers
from zptlib.core.skeleton import QUADRUPED

SK = QUADRUPED
# The part each accessory's joints belong to.
PARTS = {
    "horns": {"head"}, "antlers": {"head"}, "big_ears": {"head"}, "tusks": {"head"}, "mane": {"neck"},
    "collar": {"neck"}, "saddle": {"back_torso", "front_torso"}, "armour": {"back_torso", "front_torso"},
    "wings": {"front_torso"},
}  # fmt: skip
# The joints each kind may be rigid to.
JOINTS = {
    "horns": {"head"}, "antlers": {"head"}, "big_ears": {"head"}, "tusks": {"jaw"}, "mane": {"neck_1", "neck_2"},
    "collar": {"neck_1"}, "saddle": {"spine_1", "spine_2"}, "armour": {"pelvis", "spine_1", "spine_2", "spine_3"},
    "wings": {"spine_3"},
}  # fmt: skip


def _style(seed, family, kinds, split="train", looks=("big_head",)):
    st = qs.sample_style(seed, split)
    factors = {k: float(np.mean(r)) for look in looks for k, r in qs._LOOK_FACTORS[look].items()}
    return replace(st, family=family, looks=tuple(looks), factors=factors, accessories=tuple(kinds))


@pytest.fixture(scope="module")
def chars():
    """Every accessory kind on some family (three characters cover the nine kinds) and two sampled ones."""
    made = [
        qs.build_stylized_quadruped(
            _style(1, "dog", ("horns", "saddle", "mane"), looks=("big_head", "chunky_legs"))
        ),
        qs.build_stylized_quadruped(
            _style(2, "horse", ("big_ears", "tusks", "collar"), looks=("spindly_legs", "long_neck"))
        ),
        qs.build_stylized_quadruped(
            _style(3, "cow", ("antlers", "wings"), "test", looks=("big_head", "stubby_snout"))
        ),
        qs.build_stylized_quadruped(
            _style(4, "cat", ("armour",), looks=("big_head", "short_neck", "long_snout"))
        ),
    ]
    return made + [qs.make_stylized_quadruped(7), qs.make_stylized_quadruped(7, "test")]


def _shells(c):
    """(vertex index array, face array) per connected component."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = c.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(c.num_vertices,) * 2)
    _, lab = connected_components(g, directed=False)
    return [(np.flatnonzero(lab == k), f[lab[f[:, 0]] == k]) for k in np.unique(lab[f[:, 0]])]


def _records(c):
    return [(r, np.arange(*r["vertices"])) for r in c.meta["accessories"]]


def test_every_kind_is_covered_and_every_shell_is_closed_and_outward(chars):
    assert {r["kind"] for c in chars for r in c.meta["accessories"]} == set(qs.ACCESSORY_KINDS)
    for c in chars:
        m = quads.measure(c)
        assert m.closed and c.meta["measurements"]["closed"]
        shells = _shells(c)
        assert len(shells) == m.num_components > len(c.meta["accessories"])
        for vi, f in shells:
            # Oriented 2-manifold: every directed edge once, and its reverse once.
            d = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
            key = d[:, 0] * c.num_vertices + d[:, 1]
            rev = d[:, 1] * c.num_vertices + d[:, 0]
            assert len(np.unique(key)) == len(key) and np.isin(rev, key).all()
            a, b, e = (c.vertices[f[:, k]].astype(np.float64) for k in range(3))
            assert np.einsum("ij,ij->i", a, np.cross(b, e)).sum() / 6 > 0  # outward: positive volume
        # Winding numbers: 0 far away, 1 (or more, where shells overlap) at a shell's innermost point.
        for r, vi in _records(c):
            v, f = (
                c.vertices[vi].astype(np.float64),
                c.faces[r["faces"][0] : r["faces"][1]] - r["vertices"][0],
            )
            far = v.mean(0) + np.array([0.0, 0.0, 5.0])
            assert abs(winding_numbers(v, f, far[None])[0]) < 1e-3
            # A point just inside a vertex, along the inward normal direction of its shell.
            vn = np.zeros_like(v)
            tri = v[f]
            np.add.at(vn, f.ravel(), np.repeat(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), 3, 0))
            i = int(np.argmax(np.linalg.norm(vn, axis=1)))
            inside = v[i] - 1e-4 * vn[i] / np.linalg.norm(vn[i])
            assert winding_numbers(v, f, inside[None])[0] > 0.5


def test_weights_are_exact_and_accessories_rigid_to_their_joint(chars):
    for c in chars:
        W = c.weights.astype(np.float64)
        np.testing.assert_allclose(W.sum(1), 1.0, atol=1e-5)
        assert W.min() >= 0
        nb = c.meta["body_vertices"]
        assert ((W[:nb] > 0).sum(1) <= 4).all()
        shells = _shells(c)
        covered = np.zeros(c.num_vertices, dtype=bool)
        for r, vi in _records(c):
            w = W[vi]
            assert ((w == 0) | (w == 1)).all() and (w.sum(1) == 1).all()  # one-hot
            names = {SK.joint_names[j] for j in np.unique(w.argmax(1))}
            assert names == set(r["joints"]) and names <= JOINTS[r["kind"]], r["kind"]
            # Each shell (connected component) inside the accessory is rigid to one joint.
            inside = [s for s, _ in shells if vi[0] <= s[0] and s[-1] <= vi[-1]]
            assert sum(len(s) for s in inside) == len(vi)
            assert all(len(np.unique(W[s].argmax(1))) == 1 for s in inside)
            # Part labels (argmax of part-summed weights) are the joint's part on every vertex.
            labels = {SK.part_names[p] for p in SK.part_labels_from_weights(W[vi])}
            assert labels <= PARTS[r["kind"]]
            np.testing.assert_array_equal(c.part_labels()[vi], SK.part_labels_from_weights(W[vi]))
            assert not covered[vi].any()
            covered[vi] = True
        assert not covered[:nb].any() and covered[nb:].all()  # the body first, then the accessories


def test_saddle_and_armour_sit_on_the_spine_joint_under_them(chars):
    for c in chars:
        for r, vi in _records(c):
            if r["kind"] == "saddle":
                z = c.vertices[vi, 2].mean()
                spine = [SK.joint_index(n) for n in ("pelvis", "spine_1", "spine_2", "spine_3")]
                nearest = SK.joint_names[spine[int(np.argmin(np.abs(c.joints[spine, 2] - z)))]]
                assert r["joints"] == [nearest] and r["params"]["joint"] == nearest
                # On the back: above the trunk's top, inside its width.
                assert c.vertices[vi, 1].max() > c.joints[SK.joint_index(nearest), 1]


def _body(c):
    """The body of a stylized character alone (with the meta ``_fit`` reads) and its parameters."""
    nb, fb = c.meta["body_vertices"], c.meta["body_faces"]
    body = Character(c.vertices[:nb], c.faces[:fb], c.weights[:nb], c.joints, meta={"scale": c.meta["scale"]},
                     skeleton=SK)  # fmt: skip
    return body, dict(c.meta["params"], family=c.meta["family"])


def test_trunk_section_matches_a_ray_march_of_the_winding_number(chars):
    # Slow obvious reference: walk out along the ray in 1 mm steps until the body's winding number
    # drops below 1/2; the fast section (upper envelope of nearby vertices) is that surface.
    body, params = _body(chars[0])
    fit = qs._fit(body, params)
    z = float(np.mean(fit.axis_z))
    phis = np.radians([0.0, 30.0, -60.0, 85.0])
    pts, dirs = fit.trunk_section(z, phis)
    centre = np.array([0.0, float(np.interp(z, fit.axis_z, fit.axis_y)), z])
    r_fast = np.linalg.norm(pts - centre, axis=1)
    steps = np.arange(0.0, 2.0 * fit.d, 0.001)
    for k in range(len(phis)):
        wn = winding_numbers(body.vertices, body.faces, centre + steps[:, None] * dirs[k])
        r_ref = steps[np.flatnonzero(wn > 0.5).max()]
        assert r_ref - 0.002 <= r_fast[k] <= r_ref + 0.012, (np.degrees(phis[k]), r_fast[k], r_ref)


def test_slabs_and_collars_lie_on_the_skin_not_in_it(chars):
    seen = set()
    for c in chars:
        body, _ = _body(c)
        for r, vi in _records(c):
            if r["kind"] in ("saddle", "armour", "collar"):
                seen.add(r["kind"])
                inside = winding_numbers(body.vertices, body.faces, c.vertices[vi]) > 0.5
                assert inside.mean() < 0.05, (r["kind"], inside.mean())
    assert seen == {"saddle", "armour", "collar"}


def test_frame_convention_with_accessories(chars):
    for c in chars:
        v = c.vertices.astype(np.float64)
        m = c.meta["measurements"]
        # Body length 1 m with the accessories (tail excluded); z = 0 halfway; x symmetric.
        length, zmin, zmax = quads.measure_body_length(v, c.weights)
        assert abs(length - 1.0) < 1e-5 and abs(m["body_length"] - 1.0) < 1e-5
        assert abs(zmin + zmax) < 1e-5
        assert c.meta["body_measurements"]["body_length"] <= 1.0 + 1e-6
        # Every foot's sole on y = 0 within 1 mm; nothing below the floor; accessories above it.
        assert abs(v[:, 1].min()) < 1e-6
        for leg in ("front_foot.L", "front_foot.R", "back_foot.L", "back_foot.R"):
            foot = v[c.weights[:, SK.joint_index(leg)] > 0.99]
            assert len(foot) and abs(foot[:, 1].min()) < 1e-3, leg
        # Accessories clear the floor (FLOOR_CLEARANCE before the final rescaling, which shrinks by < 20 %).
        assert v[qs.accessory_mask(c), 1].min() > 0.8 * qs.FLOOR_CLEARANCE
        # Facing +z: the head in front of the rump; the legs' .L side at x > 0.
        assert c.joints[SK.joint_index("head"), 2] > c.joints[0, 2]
        assert c.joints[SK.joint_index("front_upper.L"), 0] > 0 > c.joints[SK.joint_index("front_upper.R"), 0]
        assert m["num_faces"] == len(c.faces) <= qs.MAX_FACES
        assert c.meta["family"] in quads.FAMILIES and c.skeleton is SK


def test_big_heads_exceed_their_family(chars):
    checked = measured = 0
    for c in chars:
        fam = c.meta["family"]
        p = c.meta["params"]
        if "big_head" in c.meta["looks"]:
            checked += 1
            # Parameter: above the family's widest (test-split) range; measured: above every
            # animal of the family measured (data_gen.quadrupeds.MEASURED), body alone.
            assert p["head_size"] > quads.RANGES["test"][fam]["head_size"][1] * 1.1
            if "stubby_snout" not in c.meta["looks"]:  # a horse's head is mostly snout
                measured += 1
                assert c.meta["body_measurements"]["head_size"] > quads.MEASURED[fam]["head_size"][1]
        else:
            assert p["head_size"] <= quads.RANGES["test"][fam]["head_size"][1]
    assert checked >= 3 and measured >= 2


def test_looks_change_the_body_as_documented(chars):
    for c in chars:
        st = qs.QuadrupedStyle(c.meta["seed"], c.meta["split"], c.meta["family"], c.meta["body_seed"])
        base = qs.style_params(st)
        p = c.meta["params"]
        f = c.meta["factors"]
        for look in c.meta["looks"]:
            for k, (lo, hi) in qs._LOOK_FACTORS[look].items():
                assert lo <= f[k] <= hi
        if "chunky_legs" in c.meta["looks"]:
            assert p["leg_thickness"] > 1.39 * base["leg_thickness"]
        if "spindly_legs" in c.meta["looks"]:
            assert p["leg_length"] > 1.09 * base["leg_length"]
        if "long_neck" in c.meta["looks"]:
            assert p["neck_length"] > 1.39 * base["neck_length"]
        assert p["leg_thickness"] >= qs.MIN_LEG_THICKNESS


def test_lbs_of_a_random_pose_keeps_each_accessory_shell_rigid(chars):
    poses = sample_poses(2, seed=3, skel=SK)
    for c in chars[:4]:
        posed = pose_character(c, poses).vertices.numpy().astype(np.float64)
        rest = c.vertices.astype(np.float64)
        moved = False
        for vi, _ in _shells(c)[1:]:  # every accessory shell (the body is the first component)
            for b in range(len(poses)):
                x, y = rest[vi], posed[b, vi]
                # Kabsch: the best rigid motion explains the posed shell to float precision.
                xc, yc = x - x.mean(0), y - y.mean(0)
                U, _, Vt = np.linalg.svd(xc.T @ yc)
                D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
                R = (U @ D @ Vt).T
                assert np.abs(xc @ R.T - yc).max() < 1e-5
                moved |= np.abs(y - x).max() > 1e-3
        assert moved


def test_same_seed_same_character_and_test_only_kinds_stay_out_of_train(chars, monkeypatch):
    a, b = qs.make_stylized_quadruped(7), chars[4]  # the fixture's, built earlier in this process
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_array_equal(a.weights, b.weights)
    assert a.meta == b.meta and a.name == "styquad-train-7"
    assert qs.sample_style(12) != qs.sample_style(11) and qs.sample_style(11, "test") != qs.sample_style(11)
    styles = {sp: [qs.sample_style(s, sp) for s in range(300)] for sp in qs.SPLITS}
    for tr, te in zip(styles["train"], styles["test"]):
        assert not set(tr.accessories) & set(qs.TEST_ONLY_KINDS)
        assert set(te.accessories) & set(qs.TEST_ONLY_KINDS)
        for st in (tr, te):
            assert 1 <= len(st.accessories) <= 3 and st.looks and st.family in quads.FAMILIES
            assert not any(p <= set(st.accessories) for p in qs.EXCLUSIVE)
    # Over many styles every train kind, every look and every family is drawn.
    assert {k for s in styles["train"] for k in s.accessories} == set(qs.TRAIN_KINDS)
    assert {k for s in styles["test"] for k in s.accessories} == set(qs.ACCESSORY_KINDS)
    assert {k for s in styles["train"] for k in s.looks} == set(qs.LOOKS)
    assert {s.family for s in styles["train"]} == set(quads.FAMILIES)
    # sample_stylized_quadrupeds' numbering.
    monkeypatch.setattr(qs, "make_stylized_quadruped", lambda seed, split: (seed, split))
    assert qs.sample_stylized_quadrupeds(3, 2, "test") == [(200_000 + i, "test") for i in range(3)]


def test_bad_arguments_raise_value_error(chars):
    st = qs.sample_style(0)
    with pytest.raises(ValueError, match="seed"):
        qs.make_stylized_quadruped(-1)
    with pytest.raises(ValueError, match="seed"):
        qs.sample_style(1.5)
    with pytest.raises(ValueError, match="split"):
        qs.make_stylized_quadruped(0, "val")
    with pytest.raises(ValueError, match="n must be"):
        qs.sample_stylized_quadrupeds(0, 0)
    with pytest.raises(ValueError, match="hippo"):
        replace(st, family="hippo")
    with pytest.raises(ValueError, match="test-only"):
        replace(st, split="train", accessories=("wings",))
    with pytest.raises(ValueError, match="unknown accessory"):
        replace(st, accessories=("cape",))
    with pytest.raises(ValueError, match="together"):
        replace(st, accessories=("saddle", "armour"))
    with pytest.raises(ValueError, match="repeat"):
        replace(st, accessories=("horns", "horns"))
    with pytest.raises(ValueError, match="looks"):
        replace(st, looks=("tiny_head",))
    with pytest.raises(ValueError, match="parameters"):
        replace(st, factors={"wing_span": 2.0})
    with pytest.raises(ValueError, match="QuadrupedStyle"):
        qs.build_stylized_quadruped({"family": "dog"})
    with pytest.raises(ValueError, match="unknown accessory kind"):
        qs.make_accessory("cape", chars[0], chars[0].meta["params"], 0)
    with pytest.raises(ValueError, match="built quadruped"):
        c = chars[0]
        qs.make_accessory("horns", Character(c.vertices, c.faces, c.weights, c.joints, skeleton=SK), {}, 0)
    with pytest.raises(ValueError, match="not a stylized quadruped"):
        qs.accessory_mask(Character(c.vertices, c.faces, c.weights, c.joints, skeleton=SK))


@pytest.mark.slow
def test_quadruped_stylized_set_registers_builds_and_loads(tmp_path, monkeypatch):
    name = "quadruped-stylized"
    assert name in build.SETS and name in build.SET_SEEDS
    assert {"data_gen/quadruped_styles.py", "data_gen/quadrupeds.py"} <= set(build.SETS[name].sources)
    seeds = list(build.SET_SEEDS.values())
    assert len(set(seeds)) == len(seeds)
    assert data_preset("fast").n_quadruped_stylized == 8 and data_preset("full").n_quadruped_stylized == 80
    # A 2-character build with small samples into a temporary root, never data/.
    monkeypatch.setattr(datasets, "DATA_ROOT", tmp_path)
    small = replace(data_preset("fast"), n_quadruped_stylized=2, n_surface=512, n_occupancy=1000)
    monkeypatch.setattr(build, "data_preset", lambda p=None: small)
    m = build.build(name, "fast", quiet=True)
    counts, seed = m["counts"], build.SET_SEEDS[name]
    assert m["seed"] == seed and counts["characters"] == 2 and counts["skeleton"] == "quadruped"
    loaded, smp, manifest = datasets.load_character_set(name, "fast")
    assert manifest["source_hash"] == build.source_hash(name)
    assert smp["occ_points"].shape == (2, 1000, 3) and smp["surface_part"].max() < SK.num_parts
    ref = qs.make_stylized_quadruped(seed * 100_000 + 1)
    c = loaded[1]
    assert c.meta["generator_name"] == ref.name and c.name == f"{name}-0001-{ref.meta['family']}"
    assert c.skeleton is SK and c.meta["accessories"] == ref.meta["accessories"]
    np.testing.assert_allclose(c.vertices, ref.vertices, atol=1e-6)
    assert (c.faces == ref.faces).all()
    # Counts per accessory kind (train kinds only) and per look, per family, components.
    kinds = [k for c in loaded for k in c.meta["accessory_kinds"]]
    assert counts["per_accessory"] == {k: kinds.count(k) for k in qs.ACCESSORY_KINDS}
    assert not any(counts["per_accessory"][k] for k in qs.TEST_ONLY_KINDS)
    assert sum(counts["per_look"].values()) == sum(len(c.meta["looks"]) for c in loaded)
    assert sum(d["characters"] for d in counts["per_family"].values()) == 2
    assert counts["components"][0] >= 2
    assert build.build(name, "fast", quiet=True) == m  # a cache hit


@pytest.mark.slow
def test_the_stylized_test_set_is_the_test_split_with_its_own_seed():
    name = "quadruped-stylized-test"
    assert name in build.SETS and build.SETS[name].sources == build.SETS["quadruped-stylized"].sources
    assert (
        data_preset("fast").n_quadruped_stylized_test == 4
        and data_preset("full").n_quadruped_stylized_test == 16
    )
    chars = build.quadruped_set_characters(name, "fast", build.SET_SEEDS[name], n=2)
    for i, c in enumerate(chars):
        ref = qs.make_stylized_quadruped(build.SET_SEEDS[name] * 100_000 + i, "test")
        assert c.meta["split"] == "test" and c.meta["generator_name"] == ref.name
        # Every test-split character wears one test-only kind, which no training character has.
        assert set(c.meta["accessory_kinds"]) & set(qs.TEST_ONLY_KINDS)
