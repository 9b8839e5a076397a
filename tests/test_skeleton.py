import numpy as np
import pytest

from zptlib import skeleton


def test_parents_precede_children():
    assert skeleton.PARENTS[0] == -1
    assert all(0 <= p < j for j, p in enumerate(skeleton.PARENTS) if j > 0)


def test_every_anny_bone_has_exactly_one_joint(avatar):
    from data_gen.anny_body import anny_model

    labels = list(anny_model().bone_labels)
    owner = skeleton.anny_bone_to_joint(labels)
    assert len(owner) == len(labels) == 104
    grouped = [b for n in skeleton.JOINT_NAMES for b in skeleton.ANNY_BONES[n]]
    assert sorted(grouped) == sorted(labels)  # no bone twice, none missing


def test_unknown_bone_is_a_clear_error():
    with pytest.raises(ValueError, match="without a joint"):
        skeleton.anny_bone_to_joint(["root", "tail01"])


def test_parts_nonempty_and_left_right_balanced(avatar, humans):
    for c in [avatar, *humans]:
        counts = np.bincount(c.part_labels(), minlength=skeleton.NUM_PARTS)
        assert (counts > 0).all(), dict(zip(skeleton.PART_NAMES, counts))
        for k, name in enumerate(skeleton.PART_NAMES):
            if name.endswith(".L"):
                m = skeleton.MIRROR_PART[k]
                assert abs(counts[k] - counts[m]) <= 0.1 * max(counts[k], counts[m]), name


def test_k_is_17_and_mirror_is_an_involution():
    assert skeleton.NUM_PARTS == 17
    assert (skeleton.MIRROR_PART[skeleton.MIRROR_PART] == np.arange(17)).all()
    assert (skeleton.MIRROR_JOINT[skeleton.MIRROR_JOINT] == np.arange(skeleton.NUM_JOINTS)).all()


def test_limits_middle_angle_inside_90_and_right_side_mirrors_left():
    for name, lim in zip(skeleton.JOINT_NAMES, skeleton.JOINT_LIMITS):
        assert -90 < lim.lo[1] <= lim.hi[1] < 90, name
        assert all(lo <= n <= hi for lo, n, hi in zip(lim.lo, lim.neutral, lim.hi)), name
        if name.endswith(".R"):
            left = skeleton.JOINT_LIMITS[skeleton.joint_index(name.replace(".R", ".L"))]
            for a, axis in enumerate(lim.seq):
                if axis == "X":
                    assert (lim.lo[a], lim.hi[a]) == (left.lo[a], left.hi[a])
                else:
                    assert (lim.lo[a], lim.hi[a]) == (-left.hi[a], -left.lo[a])


def test_part_labels_reject_bad_weights():
    with pytest.raises(ValueError):
        skeleton.part_labels_from_weights(np.ones((4, 5)))
