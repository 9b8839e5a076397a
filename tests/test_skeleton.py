"""Tests of zptlib/core/skeleton.py: the human table, the Skeleton value and a second skeleton."""

import numpy as np
import pytest

from zptlib.core import skeleton


def test_parents_precede_children():
    assert skeleton.HUMAN.parents[0] == -1
    assert all(0 <= p < j for j, p in enumerate(skeleton.HUMAN.parents) if j > 0)


def test_every_anny_bone_has_exactly_one_joint(avatar):
    from zptlib.core.body import anny_model

    labels = list(anny_model().bone_labels)
    owner = skeleton.HUMAN.bone_to_joint(labels)
    assert len(owner) == len(labels) == 104
    grouped = [b for n in skeleton.HUMAN.joint_names for b in skeleton.HUMAN.bone_map[n]]
    assert sorted(grouped) == sorted(labels)  # no bone twice, none missing


def test_unknown_bone_is_a_clear_error():
    with pytest.raises(ValueError, match="without a joint"):
        skeleton.HUMAN.bone_to_joint(["root", "tail01"])


def test_parts_nonempty_and_left_right_balanced(avatar, humans):
    for c in [avatar, *humans]:
        counts = np.bincount(c.part_labels(), minlength=skeleton.HUMAN.num_parts)
        assert (counts > 0).all(), dict(zip(skeleton.HUMAN.part_names, counts))
        for k, name in enumerate(skeleton.HUMAN.part_names):
            if name.endswith(".L"):
                m = skeleton.HUMAN.mirror_part[k]
                assert abs(counts[k] - counts[m]) <= 0.1 * max(counts[k], counts[m]), name


def test_k_is_17_and_mirror_is_an_involution():
    assert skeleton.HUMAN.num_parts == 17
    assert (skeleton.HUMAN.mirror_part[skeleton.HUMAN.mirror_part] == np.arange(17)).all()
    assert (
        skeleton.HUMAN.mirror_joint[skeleton.HUMAN.mirror_joint] == np.arange(skeleton.HUMAN.num_joints)
    ).all()


def test_limits_middle_angle_inside_90_and_right_side_mirrors_left():
    for name, lim in zip(skeleton.HUMAN.joint_names, skeleton.HUMAN.limits):
        assert -90 < lim.lo[1] <= lim.hi[1] < 90, name
        assert all(lo <= n <= hi for lo, n, hi in zip(lim.lo, lim.neutral, lim.hi)), name
        if name.endswith(".R"):
            left = skeleton.HUMAN.limits[skeleton.HUMAN.joint_index(name.replace(".R", ".L"))]
            for a, axis in enumerate(lim.seq):
                if axis == "X":
                    assert (lim.lo[a], lim.hi[a]) == (left.lo[a], left.hi[a])
                else:
                    assert (lim.lo[a], lim.hi[a]) == (-left.hi[a], -left.lo[a])


def test_part_labels_reject_bad_weights():
    with pytest.raises(ValueError):
        skeleton.HUMAN.part_labels_from_weights(np.ones((4, 5)))


def _toy_skeleton():
    # A second kind of character is one table: a three-joint tail-wagger.
    lim = skeleton.JointLimit("XYZ", (-30, -30, -30), (30, 30, 30))
    return skeleton.Skeleton(
        name="toy",
        joint_names=("root", "tail.L", "tail.R"),
        parent_names=(None, "root", "root"),
        part_names=("body", "tail.L", "tail.R"),
        joint_part=("body", "tail.L", "tail.R"),
        limits=(lim, lim, lim),
    )


def test_a_second_skeleton_is_one_table():
    from zptlib.core.character import Character
    from zptlib.core.pose import pose_character, sample_poses, within_limits

    toy = _toy_skeleton()
    assert toy.num_joints == 3 and list(toy.parents) == [-1, 0, 0]
    assert list(toy.mirror_joint) == [0, 2, 1] and list(toy.mirror_part) == [0, 2, 1]
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0]], dtype=np.float32)
    w = np.array([[1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1]], dtype=np.float32)
    c = Character(v, np.array([[0, 1, 2], [0, 2, 3]]), w, np.zeros((3, 3)), name="toy", skeleton=toy)
    assert list(c.part_labels()) == [0, 1, 0, 2]
    p = sample_poses(4, seed=0, skel=toy)
    assert p.shape == (4, 3, 3) and within_limits(p, skel=toy).all()
    assert pose_character(c, p).vertices.shape == (4, 4, 3)
    with pytest.raises(ValueError, match="weights must be"):
        Character(v, np.array([[0, 1, 2]]), np.ones((4, 21), np.float32) / 21, np.zeros((3, 3)), skeleton=toy)


def test_bad_skeleton_tables_are_clear_errors():
    toy = _toy_skeleton()
    with pytest.raises(ValueError, match="must follow its parent"):
        skeleton.Skeleton("bad", ("a", "b"), ("b", None), ("p",), ("p", "p"), toy.limits[:2])
    with pytest.raises(ValueError, match="unknown parts"):
        skeleton.Skeleton("bad", ("a",), (None,), ("p",), ("q",), toy.limits[:1])
    with pytest.raises(ValueError, match="unknown skeleton"):
        skeleton.get("octopus")
    assert skeleton.get("human") is skeleton.HUMAN


def test_character_round_trip_keeps_its_skeleton(tmp_path, avatar):
    from zptlib.core.character import Character

    avatar.save(tmp_path / "a.npz")
    back = Character.load(tmp_path / "a.npz")
    assert back.skeleton is skeleton.HUMAN and np.array_equal(back.faces, avatar.faces)


@pytest.mark.parametrize("skel", [skeleton.HUMAN, skeleton.QUADRUPED], ids=lambda s: s.name)
def test_euler_mirror_sign_maps_the_left_limits_onto_the_right(skel):
    # A left joint's limit box times the sign (lo and hi swapped where negated) is its right twin's.
    sign = skel.euler_mirror_sign
    assert sign.shape == (skel.num_joints, 3) and set(np.unique(sign)) <= {-1.0, 1.0}
    for j, name in enumerate(skel.joint_names):
        if not name.endswith(".R"):
            assert (sign[j] == 1).all(), name
            continue
        left = skel.joint_index(name.replace(".R", ".L"))
        lo = np.where(sign[j] > 0, skel.limits_lo[left], -skel.limits_hi[left])
        hi = np.where(sign[j] > 0, skel.limits_hi[left], -skel.limits_lo[left])
        np.testing.assert_allclose(lo, skel.limits_lo[j])
        np.testing.assert_allclose(hi, skel.limits_hi[j])
