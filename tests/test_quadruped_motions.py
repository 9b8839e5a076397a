"""Tests of data_gen/quadruped_motions.py: the named hippo clips, the test and training poses."""

import numpy as np
import pytest
import torch

from data_gen import quadruped_motions as qm
from data_gen import quadrupeds as q
from zptlib.core import lbs
from zptlib.core.pose import FPS, min_pose_distance, pose_character, within_limits

SK = qm.SK


@pytest.fixture(scope="module")
def dog():
    return q.sample_quadrupeds("dog", 1, seed=0)[0]


@pytest.fixture(scope="module")
def dog_clips(dog):
    return {m.name: m for m in qm.quadruped_test_clips(dog)}


def _feet(dog, m):
    """(T, 4) lowest height of each paw (metres, LEGS order) and (T, V, 3) posed vertices."""
    with torch.no_grad():
        v = pose_character(dog, m.poses, m.transl).vertices.numpy()
    lab = dog.part_labels()
    h = [
        v[:, lab == SK.part_index(f"{leg.split('.')[0]}_foot.{leg.split('.')[1]}"), 1].min(1)
        for leg in qm.LEGS
    ]
    return np.stack(h, axis=1), v


def _touchdowns(h: np.ndarray, thr: float) -> np.ndarray:
    """Frames where a paw comes down after a swing of at least 3 frames above ``thr``."""
    up = h > thr
    out = []
    for t in range(3, len(h)):
        if not up[t] and up[t - 3 : t].all():
            out.append(t)
    return np.array(out)


def test_clips_are_named_sized_and_within_limits(dog_clips):
    assert {"walk", "trot", "gallop", "sit", "lie_down", "head_turn"} <= set(qm.QUADRUPED_CLIPS)
    for name in qm.QUADRUPED_CLIPS:
        m = dog_clips[name]
        assert 40 <= m.num_frames <= 90 and m.fps == FPS, name
        assert m.poses.shape == (m.num_frames, 24, 3) and m.poses.dtype == np.float32
        assert m.transl.shape == (m.num_frames, 3) and np.isfinite(m.transl).all()
        assert within_limits(m.poses, skel=SK).all(), name
    with pytest.raises(ValueError, match="unknown quadruped clip"):
        qm.scripted_clip("moonwalk")


def test_leg_ik_puts_the_carpus_and_hock_on_the_path():
    # Slow reference: the kit's forward kinematics of the reference rig on the clip's poses.
    rig = qm.reference_rig()
    c = qm.QClip(20)
    c.drop[:] = 0.05
    c.spine("spine", x=np.linspace(-6, 8, 20))
    c.add("pelvis", x=np.linspace(3, -4, 20))
    fwd, lift = np.linspace(-0.2, 0.2, 20), np.linspace(0.0, 0.1, 20)
    for leg in qm.LEGS:
        c.leg_ik(leg, fwd, lift)
    poses = c.finish()
    assert within_limits(poses, skel=SK).all()
    with torch.no_grad():
        G = lbs.forward_kinematics(
            lbs.axis_angle_to_matrix(torch.as_tensor(poses)),
            torch.as_tensor(rig.joints, dtype=torch.float32),
            SK.parents,
            torch.tensor([[0.0, -0.05, 0.0]]).expand(20, 3),
        ).numpy()
    for leg in qm.LEGS:
        end, side = leg.split(".")
        got = G[:, SK.joint_index(f"{end}_foot.{side}"), :3, 3]
        z_rest = rig.joints[SK.joint_index(f"{end}_upper.{side}"), 2]
        np.testing.assert_allclose(got[:, 1], lift + rig.foot[end], atol=2e-3)
        np.testing.assert_allclose(got[:, 2], z_rest + fwd, atol=2e-3)


def test_walk_moves_forward_in_lateral_sequence(dog, dog_clips):
    m = dog_clips["walk"]
    assert (np.diff(m.transl[:, 2]) > 0).all() and m.transl[-1, 2] > 0.3  # +z, metres
    h, _ = _feet(dog, m)
    assert h.min() > -0.01
    first = [int(_touchdowns(h[:, i], 0.01)[0]) for i in range(4)]
    order = [qm.LEGS[i] for i in np.argsort(first)]
    k = order.index("back.L")
    # Four-beat lateral sequence LH, LF, RH, RF (cyclically), a quarter cycle apart.
    assert order[k:] + order[:k] == ["back.L", "front.L", "back.R", "front.R"]
    gaps = np.diff(np.sort(first))
    cycle = m.num_frames / qm.WALK.cycles
    assert np.allclose(gaps, cycle / 4, atol=2)
    # Three or four paws on the floor in every frame of a walk.
    assert ((h < 0.01).sum(1) >= 3).all()


def test_trot_moves_diagonal_pairs_together(dog, dog_clips):
    h, v = _feet(dog, dog_clips["trot"])
    assert h.min() > -0.01 and v[..., 1].min() > -0.01
    up = h > 0.01
    LH, LF, RH, RF = (up[:, qm.LEGS.index(n)] for n in ("back.L", "front.L", "back.R", "front.R"))
    assert (LH == RF).mean() > 0.9 and (RH == LF).mean() > 0.9
    assert (LH & LF).mean() < 0.1  # a lateral pair never swings together
    assert ((h < 0.01).sum(1) >= 2).all()  # a diagonal pair always supports the body


def test_gaits_stand_on_their_paws(dog, dog_clips):
    # The lowest point of a gait frame is a paw, not a knee, an elbow or the tail.
    lab = dog.part_labels()
    foot_parts = [SK.part_index(f"{e}_foot.{s}") for e in ("front", "back") for s in ("L", "R")]
    for name in ("walk", "trot", "gallop"):
        _, v = _feet(dog, dog_clips[name])
        assert np.isin(lab[v[..., 1].argmin(axis=1)], foot_parts).all(), name
    # The gallop has airborne frames (suspension) and a flexing back.
    h, _ = _feet(dog, dog_clips["gallop"])
    assert (h.min(1) > 0.01).any()
    assert np.ptp(qm.scripted_clip("gallop").poses[:, SK.joint_index("spine_2"), 0]) > np.radians(5)


@pytest.mark.parametrize("kind", ["dog", "hippo"])
def test_lie_down_ends_with_the_belly_on_the_floor(kind, dog):
    c = dog if kind == "dog" else qm.reference_hippo()
    m = qm.quadruped_test_clip("lie_down", c)
    with torch.no_grad():
        v = pose_character(c, m.poses[[0, -1]], m.transl[[0, -1]]).vertices.numpy()
    lab = c.part_labels()
    trunk = np.isin(lab, [SK.part_index("front_torso"), SK.part_index("back_torso")])
    rest_belly = v[0][trunk, 1].min()
    belly = v[1][trunk, 1].min()
    assert -0.01 < belly < min(0.07, 0.2 * rest_belly), (kind, belly, rest_belly)
    assert m.transl[-1, 1] < m.transl[0, 1] - 0.5 * rest_belly  # lowered by the root translation


def test_sit_folds_the_hind_legs_and_pitches_the_spine(dog, dog_clips):
    m = dog_clips["sit"]
    with torch.no_grad():
        P = pose_character(dog, m.poses[[-1]], m.transl[[-1]])
    jt = P.joints.numpy()[0]
    j = SK.joint_index
    assert jt[j("spine_3"), 1] - jt[j("pelvis"), 1] > 0.15  # shoulders well above the hips
    for s in ("L", "R"):
        front = jt[j(f"front_upper.{s}")] - jt[j(f"front_foot.{s}")]
        assert abs(front[2]) < 0.2 * front[1]  # fore legs near vertical
        assert jt[j(f"back_upper.{s}"), 1] < 0.5 * dog.joints[j(f"back_upper.{s}"), 1]  # hips low


def test_clips_are_distinct():
    # Each clip has a pose the other lacks: the directed Hausdorff distance in both directions.
    names = qm.QUADRUPED_CLIPS
    for a in names:
        for b in names:
            if a != b:
                d = min_pose_distance(qm.scripted_clip(a).poses, qm.scripted_clip(b).poses).max()
                assert d > qm.DISJOINT_THRESHOLD_DEG, (a, b, d)


def test_test_poses():
    t = qm.quadruped_test_poses(500, seed=0)
    n_clip = len(qm.clip_frames())
    assert t.poses.shape == (500, 24, 3) and t.poses.dtype == np.float32
    assert (t.source[:n_clip] != "sampled").all() and (t.source[n_clip:] == "sampled").all()
    assert within_limits(t.poses, skel=SK).all()
    np.testing.assert_array_equal(t.poses[:n_clip], qm.clip_frames())
    np.testing.assert_array_equal(qm.quadruped_test_poses(500, seed=0).poses, t.poses)
    small = qm.quadruped_test_poses(50, seed=0)
    assert len(small.poses) == 50 and (small.source != "sampled").all()
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="n must be"):
            qm.quadruped_test_poses(bad)


def test_training_poses_are_disjoint_and_reproducible():
    tr = qm.quadruped_train_poses(600, seed=3)
    assert tr.shape == (600, 24, 3) and tr.dtype == np.float32
    assert within_limits(tr, skel=SK).all()
    test = qm.quadruped_test_poses().poses
    assert min_pose_distance(tr, test).min() >= qm.DISJOINT_THRESHOLD_DEG
    assert min_pose_distance(tr, qm.clip_frames()).min() >= qm.DISJOINT_THRESHOLD_DEG
    np.testing.assert_array_equal(qm.quadruped_train_poses(600, seed=3), tr)
    other = qm.quadruped_train_poses(600, seed=4)
    assert not np.allclose(other, tr)
    # Gait frames move the legs: their hips and shoulders swing (the x-angle spread).
    hips = tr[:300, [SK.joint_index("back_upper.L"), SK.joint_index("front_upper.L")], 0]
    assert np.ptp(hips) > np.radians(40)
    assert qm.quadruped_train_poses(0, seed=0).shape == (0, 24, 3)
    with pytest.raises(ValueError, match="gait_fraction"):
        qm.quadruped_train_poses(10, 0, gait_fraction=1.5)


def test_ground_scales_travel_and_rejects_humans(dog):
    hippo = qm.reference_hippo()
    a, b = qm.quadruped_test_clip("walk", dog), qm.quadruped_test_clip("walk", hippo)
    np.testing.assert_allclose(a.poses, b.poses)
    ratio = a.transl[-1, 2] / b.transl[-1, 2]
    assert ratio == pytest.approx(qm.leg_height(dog) / qm.leg_height(hippo), rel=1e-5)
    from zptlib.core.body import average_human

    with pytest.raises(ValueError, match="quadruped"):
        qm.ground(qm.scripted_clip("walk"), average_human())


@pytest.mark.slow
def test_clip_strip(tmp_path, dog):
    out = qm.clip_strip(tmp_path / "strip.png", dog)
    assert out.exists() and 10_000 < out.stat().st_size < 400_000
    with pytest.raises(ValueError, match="does not exist"):
        qm.clip_strip(tmp_path / "nope" / "strip.png", dog)
