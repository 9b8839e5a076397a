"""Tests of the quadruped skeleton (zptlib/core/skeleton.py's QUADRUPED) and data_gen/quadrupeds.py."""

import numpy as np
import pytest

from data_gen import quadrupeds as q
from zptlib.core import skeleton
from zptlib.core.character import Character
from zptlib.core.pose import pose_character, sample_poses, within_limits

QS = skeleton.QUADRUPED
LEGS = [f"{e}_{s}" for e in ("front", "back") for s in ("L", "R")]  # "front_L" ...


def _leg(name: str, seg: str) -> int:
    end, side = name.split("_")
    return QS.joint_index(f"{end}_{seg}.{side}")


@pytest.fixture(scope="module")
def animals() -> dict[str, Character]:
    """One training animal per family and one hippo."""
    out = {fam: q.sample_quadrupeds(fam, 1, seed=0)[0] for fam in q.FAMILIES}
    out["hippo"] = q.sample_hippos(1, seed=0)[0]
    return out


# ---------------------------------------------------------------------------------------------
# The skeleton tables
# ---------------------------------------------------------------------------------------------


def test_quadruped_tables_are_consistent():
    assert skeleton.get("quadruped") is QS and skeleton.SKELETONS["quadruped"] is QS
    assert QS.num_joints == 24 and QS.num_parts == 17
    assert QS.parents[0] == -1 and all(0 <= p < j for j, p in enumerate(QS.parents) if j > 0)
    # Mirror pairs: an involution that swaps .L and .R and keeps the midline.
    for table, names in ((QS.mirror_joint, QS.joint_names), (QS.mirror_part, QS.part_names)):
        assert (table[table] == np.arange(len(names))).all()
        for i, m in enumerate(table):
            n = names[i]
            assert names[m] == (n.replace(".L", ".R") if n.endswith(".L") else n.replace(".R", ".L")), n
    assert sum(n.endswith(".L") for n in QS.joint_names) == sum(n.endswith(".R") for n in QS.joint_names) == 6
    # The parents of mirrored joints are mirrored.
    for j, p in enumerate(QS.parents[1:], start=1):
        assert QS.mirror_joint[p] == QS.parents[QS.mirror_joint[j]]
    assert set(QS.joint_part) == set(QS.part_names)  # every part is used
    for leg in LEGS:
        assert [QS.parent_names[_leg(leg, s)] for s in ("lower", "foot")] == [
            QS.joint_names[_leg(leg, "upper")],
            QS.joint_names[_leg(leg, "lower")],
        ]


def test_quadruped_limits_contain_the_rest_pose_and_mirror():
    for name, lim in zip(QS.joint_names, QS.limits):
        assert -90 < lim.lo[1] <= lim.hi[1] < 90, name  # unique Euler decomposition
        assert all(lo <= 0 <= hi for lo, hi in zip(lim.lo, lim.hi)), name
        assert all(lo <= n <= hi for lo, n, hi in zip(lim.lo, lim.neutral, lim.hi)), name
        assert all(float(x) % 5 == 0 for x in (*lim.lo, *lim.hi)), name
        if name.endswith(".R"):
            left = QS.limits[QS.joint_index(name.replace(".R", ".L"))]
            for a, axis in enumerate(lim.seq):
                want = (left.lo[a], left.hi[a]) if axis == "X" else (-left.hi[a], -left.lo[a])
                assert (lim.lo[a], lim.hi[a]) == want, name
    assert within_limits(np.zeros((1, 24, 3)), skel=QS).all()
    p = sample_poses(16, seed=0, skel=QS)
    assert p.shape == (16, 24, 3) and within_limits(p, skel=QS).all()


def test_human_skeleton_is_unchanged():
    H = skeleton.HUMAN
    assert H.joint_names == (
        "pelvis", "spine_lower", "spine_upper", "neck", "head",
        "clavicle.L", "shoulder.L", "upperarm.L", "lowerarm.L", "wrist.L",
        "clavicle.R", "shoulder.R", "upperarm.R", "lowerarm.R", "wrist.R",
        "upperleg.L", "lowerleg.L", "foot.L", "upperleg.R", "lowerleg.R", "foot.R",
    )  # fmt: skip
    assert H.part_names == (
        "head", "neck", "chest", "abdomen", "pelvis",
        "upperarm.L", "forearm.L", "hand.L", "thigh.L", "shin.L", "foot.L",
        "upperarm.R", "forearm.R", "hand.R", "thigh.R", "shin.R", "foot.R",
    )  # fmt: skip
    assert H.joint_part == (
        "pelvis", "abdomen", "chest", "neck", "head", "chest", "upperarm.L", "upperarm.L", "forearm.L",
        "hand.L", "chest", "upperarm.R", "upperarm.R", "forearm.R", "hand.R", "thigh.L", "shin.L",
        "foot.L", "thigh.R", "shin.R", "foot.R",
    )  # fmt: skip
    assert list(H.parents) == [-1, 0, 1, 2, 3, 2, 5, 6, 7, 8, 2, 10, 11, 12, 13, 0, 15, 16, 0, 18, 19]
    assert H.limits[0] == skeleton.JointLimit("XZY", (-15, -15, -40), (30, 15, 40))
    assert H.limits[H.joint_index("lowerleg.L")] == skeleton.JointLimit("XZY", (0, -3, -10), (135, 3, 10))
    assert skeleton.get("human") is H and len(H.bone_map) == 21


# ---------------------------------------------------------------------------------------------
# The primitives against slow references
# ---------------------------------------------------------------------------------------------


def test_round_cone_distance_matches_a_union_of_spheres():
    # A round cone is the union of the spheres on its segment with linearly interpolated radii;
    # outside it, its distance is the smallest distance to those spheres.
    rng = np.random.default_rng(0)
    cone = q.RoundCone((0.1, -0.2, 0.0), (0.3, 0.5, 0.4), 0.25, 0.08, joint=0, blend=0.1)
    p = rng.uniform(-1, 1, size=(400, 3))
    t = np.linspace(0, 1, 4001)
    c = np.asarray(cone.a) + t[:, None] * (np.asarray(cone.b) - np.asarray(cone.a))
    r = cone.ra + t * (cone.rb - cone.ra)
    ref = (np.linalg.norm(p[:, None] - c[None], axis=2) - r[None]).min(1)
    fast = cone.sdf(p)
    out = ref > 0
    assert out.sum() > 200 and np.abs(fast[out] - ref[out]).max() < 1e-4
    assert (np.sign(fast[~out]) == -1).all()


def test_ellipsoid_distance_is_zero_on_its_surface_and_signed():
    e = q.Ellipsoid((0.1, 0.2, -0.1), (0.3, 0.2, 0.5), joint=0, blend=0.1)
    u = np.random.default_rng(1).normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    on = np.asarray(e.c) + u * np.asarray(e.r)
    assert np.abs(e.sdf(on)).max() < 1e-9
    assert (e.sdf(np.asarray(e.c) + 0.5 * u * np.asarray(e.r)) < 0).all()
    assert (e.sdf(np.asarray(e.c) + 1.5 * u * np.asarray(e.r)) > 0).all()


# ---------------------------------------------------------------------------------------------
# Built animals
# ---------------------------------------------------------------------------------------------


def test_every_kind_builds_a_valid_character_in_the_frame(animals):
    for kind, c in animals.items():
        assert isinstance(c, Character) and c.skeleton is QS, kind
        m = q.measure(c)
        assert 3_000 <= m.num_faces <= 15_000 and m.num_components == 1 and m.closed, (kind, m)
        v = c.vertices.astype(np.float64)
        assert abs(v[:, 1].min()) < 1e-6  # on the floor
        # Every foot touches the floor: the lowest vertex skinned mostly to that foot.
        for leg in LEGS:
            j = _leg(leg, "foot")
            assert abs(v[c.weights[:, j] > 0.5, 1].min()) < 1e-3, (kind, leg)
        # Body length: nose-to-rump along z of the non-tail vertices, independently of measure().
        tail = c.weights[:, [QS.joint_index(f"tail_{k}") for k in range(1, 5)]].sum(1)
        body = v[tail < 0.5]
        assert abs(body[:, 2].max() - body[:, 2].min() - 1.0) < 1e-5 and abs(m.body_length - 1) < 1e-5
        assert abs(body[:, 2].max() + body[:, 2].min()) < 1e-5  # z = 0 halfway
        # Facing +z: head in front of the tail, the nose is the head's, the left legs at x > 0.
        jt = c.joints
        assert jt[QS.joint_index("head"), 2] > 0.1 > -0.1 > jt[QS.joint_index("tail_1"), 2], kind
        assert jt[QS.joint_index("tail_4"), 2] < jt[QS.joint_index("tail_1"), 2]
        nose = v[:, 2].argmax()
        assert QS.part_names[c.part_labels()[nose]] == "head", kind
        for leg in LEGS:
            xs = jt[[_leg(leg, s) for s in ("upper", "lower", "foot")], 0]
            assert ((xs > 0) if leg.endswith("L") else (xs < 0)).all(), (kind, leg)
            # Straight down: one x and z per leg, heights decreasing.
            ys = jt[[_leg(leg, s) for s in ("upper", "lower", "foot")], 1]
            assert (np.diff(ys) < 0).all() and np.ptp(jt[[_leg(leg, "upper"), _leg(leg, "foot")], 2]) < 1e-6
        assert jt[QS.joint_index("front_upper.L"), 2] > jt[QS.joint_index("back_upper.L"), 2]
        # Symmetric about x = 0 (the area-weighted centroid: decimation leaves the vertices uneven).
        tri = v[c.faces]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        assert abs((area * tri[:, :, 0].mean(1)).sum() / area.sum()) < 2e-3, kind
        assert abs(v[:, 0].max() + v[:, 0].min()) < 5e-3, kind
        # Every part has vertices.
        assert (np.bincount(c.part_labels(), minlength=17) > 0).all(), kind
        assert c.meta["family"] == kind and c.meta["seed"] == 0
        assert c.meta["split"] == ("test" if kind == "hippo" else "train")
        assert set(c.meta["params"]) == set(q.TRAIN_RANGES[kind])


def test_weights_are_normalised_sparse_and_feet_are_the_feet(animals):
    for kind, c in animals.items():
        w = c.weights.astype(np.float64)
        assert (w >= 0).all() and np.abs(w.sum(1) - 1).max() < 1e-5, kind
        assert ((w > 0).sum(1) <= 4).all(), kind
        v = c.vertices
        for leg in LEGS:
            j = _leg(leg, "foot")
            ft = c.joints[j]
            # The sole and the paw around it (below half the carpus / hock height, near the leg).
            near = (v[:, 1] < 0.5 * ft[1]) & (np.linalg.norm(v[:, [0, 2]] - ft[[0, 2]], axis=1) < 0.06)
            assert near.sum() > 20, (kind, leg)
            assert (w[near, j] > 0.99).all(), (kind, leg, w[near, j].min())


def _bend(c: Character, joint: str, deg: float) -> tuple[np.ndarray, np.ndarray]:
    pose = np.zeros((1, 24, 3), dtype=np.float32)
    pose[0, QS.joint_index(joint), 0] = np.radians(deg)  # about x: the legs' hinge axis
    assert within_limits(pose, skel=QS).all()
    return pose_character(c, pose).vertices[0].numpy(), c.vertices


@pytest.mark.parametrize("kind", ["dog", "horse", "hippo"])
def test_a_knee_bend_moves_only_that_leg(animals, kind):
    c = animals[kind]
    for joint, deg, leg in (("back_lower.L", 60.0, "back_L"), ("front_lower.R", -60.0, "front_R")):
        posed, rest = _bend(c, joint, deg)
        moved = np.linalg.norm(posed - rest, axis=1)
        # Distance of each vertex to the leg below the knee (a vertical segment to the floor).
        knee = c.joints[QS.joint_index(joint)]
        y = np.clip(rest[:, 1], 0, knee[1])
        d = np.linalg.norm(rest - np.c_[np.full_like(y, knee[0]), y, np.full_like(y, knee[2])], axis=1)
        far = d > 0.2  # a hippo's knee sits in its belly skin
        assert far.sum() > 0.7 * len(rest) and moved[far].max() < 1e-5, (kind, joint, moved[far].max())
        below = _leg(leg, "lower"), _leg(leg, "foot")
        still = c.weights[:, below].sum(1) == 0
        assert moved[still].max() < 1e-5
        paw = c.weights[:, _leg(leg, "foot")] > 0.99
        assert moved[paw].min() > 0.01, (kind, joint)
        # Stifle flexion (+x) sends the hind paw back (-z), elbow flexion (-x) the fore paw forward.
        dz = (posed[paw, 2] - rest[paw, 2]).mean()
        assert dz < -0.01 if leg.startswith("back") else dz > 0.01, (kind, joint, dz)
        for other in LEGS:
            if other != leg:
                assert moved[c.weights[:, _leg(other, "foot")] > 0.5].max() < 1e-5, (kind, joint, other)


def test_random_poses_keep_the_mesh_finite_and_on_its_rig(animals):
    c = animals["cat"]
    posed = pose_character(c, sample_poses(4, seed=2, skel=QS))
    assert posed.vertices.shape == (4, c.num_vertices, 3) and np.isfinite(posed.vertices.numpy()).all()


def test_same_seed_same_mesh(animals):
    again = q.make_quadruped("dog", 0, "train")
    dog = animals["dog"]
    assert np.array_equal(again.vertices, dog.vertices) and np.array_equal(again.faces, dog.faces)
    assert np.array_equal(again.weights, dog.weights) and np.array_equal(again.joints, dog.joints)
    assert q.sample_params("dog", 0) == q.sample_params("dog", 0) != q.sample_params("dog", 1)
    assert q.sample_params("dog", 0, "train") != q.sample_params("dog", 0, "test")


def test_hippos_lie_outside_every_training_range(animals):
    hip = q.TRAIN_RANGES["hippo"]
    for split in q.SPLITS:
        for fam in q.FAMILIES:
            r = q.RANGES[split][fam]
            assert hip["leg_length"][1] < r["leg_length"][0], (split, fam)
            assert hip["head_size"][0] > r["head_size"][1], (split, fam)
    m = q.measure(animals["hippo"])
    for fam in q.FAMILIES:
        assert m.leg_ratio < q.MEASURED[fam]["leg_ratio"][0], fam
        assert m.head_size > q.MEASURED[fam]["head_size"][1], fam
    p = q.sample_params("hippo", 7, "test")
    assert all(hip[k][0] <= p[k] <= hip[k][1] for k in hip)


def test_measured_ranges_hold(animals):
    for kind, c in animals.items():
        m = q.measure(c)
        assert c.meta["measurements"] == m.as_dict()
        for k, (lo, hi) in q.MEASURED[kind].items():
            assert lo <= getattr(m, k) <= hi, (kind, k, getattr(m, k), (lo, hi))
    # The documented families are told apart by what they measure: horses stand tallest, hippos
    # lowest; hippos have the biggest heads.
    lr = {k: q.MEASURED[k]["leg_ratio"] for k in q.KINDS}
    assert lr["horse"][0] > lr["cow"][1] and lr["hippo"][1] < min(lr[f][0] for f in q.FAMILIES)


def test_training_set_is_34_animals_of_the_four_families(monkeypatch):
    assert sum(q.TRAINING_COUNTS.values()) == 34 and set(q.TRAINING_COUNTS) == set(q.FAMILIES)
    calls = []
    monkeypatch.setattr(q, "make_quadruped", lambda kind, seed, split: calls.append((kind, seed, split)))
    q.training_shapes(seed=3)
    assert len(calls) == 34 and {s for _, _, s in calls} == {"train"}
    assert {f: sum(k == f for k, _, _ in calls) for f in q.FAMILIES} == q.TRAINING_COUNTS
    assert calls[0] == ("cat", 300_000, "train")


def test_round_trip_keeps_the_quadruped_skeleton(tmp_path, animals):
    c = animals["cow"]
    c.save(tmp_path / "cow.npz")
    back = Character.load(tmp_path / "cow.npz")
    assert back.skeleton is QS and np.array_equal(back.faces, c.faces) and back.meta == c.meta


def test_bad_input_is_a_clear_error(animals, tmp_path):
    with pytest.raises(ValueError, match="family must be one of"):
        q.sample_quadrupeds("hippo", 1, 0)
    with pytest.raises(ValueError, match="kind must be one of"):
        q.sample_params("unicorn", 0)
    with pytest.raises(ValueError, match="split must be"):
        q.sample_params("cat", 0, "val")
    with pytest.raises(ValueError, match="seed must be"):
        q.sample_params("cat", -1)
    with pytest.raises(ValueError, match="n must be"):
        q.sample_quadrupeds("cat", 0, 0)
    with pytest.raises(ValueError, match="params miss"):
        q.build_quadruped({"family": "cat"})
    with pytest.raises(ValueError, match="not finite"):
        q.build_quadruped(dict(q.sample_params("cat", 0), leg_length=float("nan")))
    with pytest.raises(ValueError, match="directory"):
        q.gallery(tmp_path / "missing" / "g.png")
    human = Character(
        animals["cat"].vertices, animals["cat"].faces, np.full((animals["cat"].num_vertices, 21), 1 / 21),
        np.zeros((21, 3)),
    )  # fmt: skip
    with pytest.raises(ValueError, match="quadruped character"):
        q.measure(human)
