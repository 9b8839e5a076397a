"""data_gen.creatures and zptlib.core.creature: the procedural two-legged creatures (issue (W)) and
the committed creature assets being the generators' own."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from data_gen import creatures as cr
from zptlib.core import creature as C
from zptlib.core.skeleton import CREATURE, QUADRUPED


@functools.lru_cache(maxsize=None)
def _one(family: str):
    return cr.make_creature(family, 3, "train")


def test_creature_skeleton_is_the_quadruped_topology_with_its_own_limits():
    assert CREATURE.joint_names == QUADRUPED.joint_names
    np.testing.assert_array_equal(CREATURE.parents, QUADRUPED.parents)
    assert CREATURE.part_names == QUADRUPED.part_names
    # Its own limits: the jaw opens wider, the rest (all zeros) inside every box.
    j = CREATURE.joint_index("jaw")
    assert CREATURE.limits_hi[j, 0] > QUADRUPED.limits_hi[j, 0]
    assert (CREATURE.limits_lo <= 0).all() and (CREATURE.limits_hi >= 0).all()


@pytest.mark.parametrize("family", cr.FAMILIES)
def test_every_family_builds_a_closed_skinned_creature_in_the_frame(family):
    c = _one(family)
    m = c.meta["measurements"]
    assert c.skeleton is CREATURE and c.meta["family"] == family
    assert m["closed"] and m["num_components"] == 1 and m["num_faces"] <= cr.MAX_FACES
    assert m["body_length"] == pytest.approx(1.0, abs=1e-6)
    v = c.vertices
    assert v[:, 1].min() == pytest.approx(0.0, abs=1e-6)  # feet on the floor
    assert abs(v[:, 0].max() + v[:, 0].min()) < 0.02  # symmetric about x = 0
    w = c.weights.astype(np.float64)
    np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-5)
    assert ((w > 0).sum(1) <= 4).all() and (w >= 0).all()
    # Two legs reach the floor, the arms do not; the head is ahead of the hips, the tail behind.
    J = CREATURE.joint_index
    feet = c.joints[[J("back_foot.L"), J("back_foot.R")]]
    hands = c.joints[[J("front_foot.L"), J("front_foot.R")]]
    assert (hands[:, 1] > feet[:, 1]).all()
    assert c.joints[J("head"), 2] > c.joints[J("pelvis"), 2] > c.joints[J("tail_4"), 2]
    # Left is +x.
    assert c.joints[J("back_upper.L"), 0] > 0 > c.joints[J("back_upper.R"), 0]


def test_legs_rest_bent_knee_forward_ankle_back():
    c, J = _one("raptor"), CREATURE.joint_index
    hip, knee, ankle = (c.joints[J(f"back_{s}.L")] for s in ("upper", "lower", "foot"))
    assert knee[2] > hip[2] and ankle[2] < knee[2] and hip[1] > knee[1] > ankle[1]


def test_a_leg_vertex_belongs_to_its_nearest_bone_segment():
    c, J = _one("tyrannosaur"), CREATURE.joint_index
    labels = c.part_labels()
    knee, ankle = c.joints[J("back_lower.L")], c.joints[J("back_foot.L")]
    mid = 0.5 * (knee + ankle)
    near = np.linalg.norm(c.vertices - mid, axis=1).argmin()
    assert CREATURE.part_names[labels[near]] == "back_lower.L"


def test_same_seed_same_creature_and_splits_differ():
    a, b = cr.make_creature("kangaroo", 5), cr.make_creature("kangaroo", 5)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    p, q = cr.sample_params("kangaroo", 5, "train"), cr.sample_params("kangaroo", 5, "test")
    assert p != q
    # A feature a family does not have stays absent on the widened test range.
    assert all(cr.sample_params("raptor", s, "test")["wing_size"] == 0 for s in range(5))


def test_bad_parameters_are_refused_clearly():
    p = cr.sample_params("raptor", 0)
    with pytest.raises(ValueError, match="family"):
        cr.build_creature({**p, "family": "unicorn"})
    with pytest.raises(ValueError, match="not finite"):
        cr.build_creature({**p, "tail_length": float("nan")})
    with pytest.raises(ValueError, match="miss"):
        cr.build_creature({k: v for k, v in p.items() if k != "neck_length"})
    with pytest.raises(ValueError, match="floor"):
        cr.build_creature({**p, "leg_length": 0.2})


def test_committed_avatar_is_the_average_creature():
    ours, theirs = C.average_creature(), cr.average_creature()
    assert ours.skeleton is CREATURE and ours.name == "average-creature"
    np.testing.assert_array_equal(ours.vertices, theirs.vertices)
    np.testing.assert_array_equal(ours.faces, theirs.faces)
    np.testing.assert_allclose(ours.joints, theirs.joints, atol=1e-6)
    np.testing.assert_allclose(ours.weights, theirs.weights, atol=2e-3)  # stored as float16


def test_committed_test_poses_are_the_generators():
    from data_gen.creature_motions import CLIPS, creature_test_poses

    ours, theirs = C.creature_test_poses(), creature_test_poses(500, 0)
    assert C.CLIPS == tuple(CLIPS)
    np.testing.assert_array_equal(ours.poses, theirs.poses)
    np.testing.assert_array_equal(ours.source, theirs.source)
    assert ours.poses.shape == (500, CREATURE.num_joints, 3)
    assert len(C.clip_poses("roar")) == (ours.source == "roar").sum()
    with pytest.raises(ValueError, match="unknown creature clip"):
        C.clip_poses("moonwalk")
