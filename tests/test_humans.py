import numpy as np
import pytest

from data_gen.humans import PHENOTYPE_RANGES, sample_humans, sample_phenotypes
from zptlib.core import skeleton


def test_same_seed_same_humans(humans):
    again = sample_humans(3, seed=123)
    for a, b in zip(humans, again):
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.weights, b.weights)
    other = sample_humans(1, seed=124)[0]
    assert not np.allclose(other.vertices, humans[0].vertices)


def test_phenotypes_inside_documented_ranges():
    ph = sample_phenotypes(500, seed=0)
    for k, (lo, hi) in PHENOTYPE_RANGES.items():
        assert (ph[k] >= lo).all() and (ph[k] <= hi).all()


def test_humans_in_canonical_frame_and_t_pose(humans):
    for h in humans:
        v, j = h.vertices, h.joints
        assert v[:, 1].min() == pytest.approx(0.0, abs=1e-6)  # feet on y = 0
        assert 1.4 < h.height < 2.05  # adult statures, metres
        assert abs(j[0, 0]) < 1e-6 and abs(j[0, 2]) < 1e-6  # pelvis on the Y axis
        head, pelvis = j[skeleton.HUMAN.joint_index("head")], j[0]
        assert head[1] > pelvis[1] + 0.4  # Y up
        assert j[skeleton.HUMAN.joint_index("upperarm.L"), 0] > 0  # left is +X
        # T-pose: both arm segments horizontal, pointing out along +-X.
        for s, sign in (("L", 1), ("R", -1)):
            a, b, c = (j[skeleton.HUMAN.joint_index(f"{n}.{s}")] for n in ("upperarm", "lowerarm", "wrist"))
            for seg in (b - a, c - b):
                d = seg / np.linalg.norm(seg)
                assert d[0] * sign > 0.999
        # facing +Z: the nose (most forward head vertex) is in front of the head joint.
        labels = h.part_labels()
        assert v[labels == skeleton.HUMAN.part_names.index("head"), 2].max() > head[2] + 0.08


def test_rig_and_weights_are_consistent(humans):
    for h in humans:
        assert np.allclose(h.weights.sum(1), 1, atol=1e-5)
        assert (h.weights >= 0).all()
        assert h.weights.shape == (h.num_vertices, skeleton.HUMAN.num_joints)


def test_bad_count():
    with pytest.raises(ValueError):
        sample_humans(0, seed=0)
