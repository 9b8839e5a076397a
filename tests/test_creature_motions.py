"""Tests of data_gen/creature_motions.py: the named creature clips, the test and training poses."""

import numpy as np
import pytest
import torch

from data_gen import creature_motions as cm
from zptlib.core.pose import FPS, min_pose_distance, pose_character, within_limits

SK = cm.SK
J = SK.joint_index


@pytest.fixture(scope="module")
def creature():
    return cm.reference_creature()  # the average creature, built once for the whole module


@pytest.fixture(scope="module")
def clips(creature):
    return {m.name: m for m in cm.creature_test_clips(creature)}


@pytest.fixture(scope="module")
def posed(creature, clips):
    """Per clip, (T, V, 3) posed vertices and (T, 24, 3) posed joints with the grounded transl."""
    out = {}
    with torch.no_grad():
        for name, m in clips.items():
            P = pose_character(creature, m.poses, m.transl)
            out[name] = (P.vertices.numpy(), P.joints.numpy())
    return out


def _euler(name: str) -> np.ndarray:
    """(T, 24, 3) degrees, each joint in its limit sequence's order (the right side's own angles)."""
    from zptlib.core.pose import axis_angle_to_euler

    return np.degrees(axis_angle_to_euler(np.array(cm.scripted_clip(name).poses), SK))


def test_clips_are_named_sized_and_within_limits(clips):
    assert cm.CLIPS == ("walk", "run", "turn", "roar", "bite", "tail_swing", "crouch")
    for name in cm.CLIPS:
        m = clips[name]
        assert 40 <= m.num_frames <= 80 and m.fps == FPS, name
        assert m.poses.shape == (m.num_frames, 24, 3) and m.poses.dtype == np.float32
        assert m.transl.shape == (m.num_frames, 3) and np.isfinite(m.transl).all()
        assert within_limits(m.poses, skel=SK).all(), name
    with pytest.raises(ValueError, match="unknown creature clip"):
        cm.scripted_clip("moonwalk")


def test_standing_ik_is_the_rest_pose():
    c = cm.CClip(4)
    c.stand()
    np.testing.assert_allclose(c.e, 0.0, atol=1e-9)


def test_ground_puts_the_lowest_vertex_on_the_floor(creature, clips, posed):
    L = cm.leg_height(creature)
    lab = creature.part_labels()
    feet = [SK.part_index(f"back_foot.{s}") for s in "LR"]
    for name in cm.CLIPS:
        v, _ = posed[name]
        lift = cm.scripted_clip(name).travel[:, 1] * L  # only the run's flight lifts
        np.testing.assert_allclose(v[..., 1].min(axis=1), lift, atol=1e-4, err_msg=name)
        # What touches the floor is a foot, not the tail or a knee.
        assert np.isin(lab[v[..., 1].argmin(axis=1)], feet).all(), name
    assert (cm.scripted_clip("run").travel[:, 1] > 0.01).any()
    for name in set(cm.CLIPS) - {"run"}:
        assert (cm.scripted_clip(name).travel[:, 1] == 0).all(), name


def test_walk_is_periodic_with_the_legs_half_a_cycle_apart(clips, posed, creature):
    e = _euler("walk")
    T = e.shape[0]
    cycle = T // int(cm.WALK.cycles)
    legs = [J(f"back_{seg}.{s}") for seg in ("upper", "lower", "foot") for s in "LR"]
    # One stride later the legs are where they were.
    assert np.abs(e[cycle:, legs] - e[:-cycle, legs]).max() < 1.0
    # The right leg does what the left one did half a cycle before (x-angles are not mirrored).
    for seg in ("upper", "lower", "foot"):
        left, right = e[:, J(f"back_{seg}.L"), 0], e[:, J(f"back_{seg}.R"), 0]
        np.testing.assert_allclose(right[cycle // 2 :], left[: T - cycle // 2], atol=1.0)
        assert np.ptp(left) > 20, seg  # and they really move
    # Forward travel, and the feet take turns: one foot planted while the other swings.
    m = clips["walk"]
    assert (np.diff(m.transl[:, 2]) > 0).all() and m.transl[-1, 2] > 0.5
    v, _ = posed["walk"]
    lab = creature.part_labels()
    h = np.stack([v[:, lab == SK.part_index(f"back_foot.{s}"), 1].min(1) for s in "LR"], 1)
    assert ((h < 0.005).sum(1) >= 1).all()  # a walk always has a foot down
    assert (h.max(0) > 0.04).all()  # each foot lifts in its swing


def test_run_has_flight_and_longer_faster_strides(clips, posed):
    walk, run = clips["walk"], clips["run"]
    assert run.transl[-1, 2] / run.num_frames > 1.5 * walk.transl[-1, 2] / walk.num_frames
    knee = J("back_lower.L")
    assert _euler("run")[:, knee, 0].max() > _euler("walk")[:, knee, 0].max() + 15


def test_turn_yaws_the_pelvis(clips):
    e = _euler("turn")
    yaw = e[:, J("pelvis"), SK.limits[J("pelvis")].seq.index("Y")]
    assert yaw[0] == pytest.approx(0, abs=1e-3) and yaw[-1] > 30
    assert np.ptp(e[:, J("back_upper.L"), 0]) > 20  # it steps while turning
    assert clips["turn"].transl[-1, 0] > 0.02  # the path bends to the creature's left (+x)


def test_roar_rears_up_and_opens_the_jaw(posed):
    e = _euler("roar")
    assert e[:, J("jaw"), 0].max() > 45 and e[0, J("jaw"), 0] == pytest.approx(0, abs=1e-3)
    assert e[:, J("pelvis"), 0].min() < -15  # rears up (pelvis pitched up)
    _, jt = posed["roar"]
    head = jt[:, J("head"), 1]
    assert head.max() > head[0] + 0.1  # the head rises


def test_bite_lunges_forward_down_and_snaps(posed):
    e = _euler("bite")
    jaw = e[:, J("jaw"), 0]
    k = int(jaw.argmax())
    assert jaw[k] > 40 and jaw[min(k + 5, len(jaw) - 1)] < 10  # snaps shut within a few frames
    _, jt = posed["bite"]
    head = jt[:, J("head")]
    assert head[:, 2].max() > head[0, 2] + 0.05 and head[:, 1].min() < head[0, 1] - 0.1


def test_tail_swings_side_to_side():
    e = _euler("tail_swing")
    y = e[:, J("tail_2"), SK.limits[J("tail_2")].seq.index("Y")]
    assert y.max() > 25 and y.min() < -25
    pelvis = e[:, J("pelvis"), SK.limits[J("pelvis")].seq.index("Y")]
    assert np.corrcoef(y, pelvis)[0, 1] < -0.9  # the body yaws against the tail


def test_crouch_lowers_the_hips(creature, clips, posed):
    _, jt = posed["crouch"]
    hips = jt[:, [J("back_upper.L"), J("back_upper.R")], 1].mean(1)
    rest = creature.joints[[J("back_upper.L"), J("back_upper.R")], 1].mean()
    assert hips[0] == pytest.approx(rest, abs=0.02)
    assert hips.min() < 0.8 * rest
    assert clips["crouch"].transl[:, 1].min() < -0.1  # by the root translation
    e = _euler("crouch")
    assert e[:, J("back_lower.L"), 0].max() > 10 and e[:, J("back_foot.L"), 0].min() < -40
    assert e[:, J("pelvis"), 0].max() > 10  # pitched forward


def test_ground_scales_travel_and_rejects_quadrupeds(creature):
    walk = cm.scripted_clip("walk")
    m = cm.ground(walk, creature)
    assert m.transl[-1, 2] == pytest.approx(walk.travel[-1, 2] * cm.leg_height(creature), rel=1e-5)
    from zptlib.core.quadruped import average_quadruped

    with pytest.raises(ValueError, match="creature"):
        cm.ground(walk, average_quadruped())


def test_test_poses():
    t = cm.creature_test_poses(500, seed=0)
    n_clip = len(cm.clip_frames())
    assert t.poses.shape == (500, 24, 3) and t.poses.dtype == np.float32
    assert t.source.shape == (500,) and t.frame.dtype == np.int64
    assert (t.source[:n_clip] != "sampled").all() and (t.source[n_clip:] == "sampled").all()
    # The clips first, in clip order, every frame.
    order = [s for i, s in enumerate(t.source[:n_clip]) if i == 0 or s != t.source[i - 1]]
    assert order == list(cm.CLIPS)
    np.testing.assert_array_equal(t.poses[:n_clip], cm.clip_frames())
    assert (t.frame[n_clip:] == -1).all() and t.frame[0] == 0
    assert within_limits(t.poses, skel=SK).all()
    np.testing.assert_array_equal(cm.creature_test_poses(500, seed=0).poses, t.poses)
    small = cm.creature_test_poses(50, seed=0)
    assert len(small.poses) == 50 and (small.source != "sampled").all()
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="n must be"):
            cm.creature_test_poses(bad)


def test_training_poses_are_disjoint_inside_and_reproducible():
    tr = cm.creature_train_poses(400, seed=3)
    assert tr.shape == (400, 24, 3) and tr.dtype == np.float32
    assert within_limits(tr, skel=SK).all()
    test = cm.creature_test_poses().poses
    assert min_pose_distance(tr, test).min() >= cm.DISJOINT_THRESHOLD_DEG
    np.testing.assert_array_equal(cm.creature_train_poses(400, seed=3), tr)
    assert not np.allclose(cm.creature_train_poses(400, seed=4), tr)
    # Gait frames move the legs: the hips swing.
    assert np.ptp(tr[:200, J("back_upper.L"), 0]) > np.radians(40)
    assert cm.creature_train_poses(0, seed=0).shape == (0, 24, 3)
    with pytest.raises(ValueError, match="gait_fraction"):
        cm.creature_train_poses(10, 0, gait_fraction=1.5)
