"""Tests of zptlib/fitting/pose_fit.py: geometric warm start and pose-code fitting with the committed prior."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from data_gen.motions import test_motion
from zptlib.core import lbs, pose
from zptlib.core.kinematics import initial_pose
from zptlib.fitting.pose_fit import (
    BoneFitConfig,
    PoseCodeFitConfig,
    BoneFit,
    PoseFit,
    _partial_global_rotations,
    bones_of,
    fit_bone_directions,
    fit_pose_code,
)
from zptlib.models.pose_prior import LATENT_DIM
from zptlib.core.skeleton import HUMAN

J = HUMAN.num_joints


def _mpjpe_cm(prior, a: np.ndarray, b: np.ndarray) -> float:
    ja = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(a)))[0]
    jb = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(b)))[0]
    return float((ja - jb).norm(dim=-1).mean()) * 100


def test_initial_pose_recovers_pose_from_posed_mesh(prior, avatar):
    p = pose.sample_poses(4, seed=7)
    posed = pose.pose_character(avatar, p)
    guess = initial_pose(posed.joints.numpy(), avatar.joints, posed.vertices.numpy(), avatar)
    assert _mpjpe_cm(prior, guess, p) < 0.01  # inverting LBS is exact on an LBS target
    # From joints alone the swing of every bone is recovered, so the joints match exactly too.
    guess_j = initial_pose(posed.joints.numpy(), avatar.joints)
    assert _mpjpe_cm(prior, guess_j, p) < 0.01


def test_fit_pose_code_on_one_clip_under_2cm(prior, avatar):
    clip = test_motion("walk").poses
    posed = pose.pose_character(avatar, clip)
    t = time.perf_counter()
    fit = fit_pose_code(posed.joints.numpy(), posed.vertices.numpy(), model=prior, avatar=avatar)
    assert time.perf_counter() - t < 30.0  # seconds on a shared CPU; a few seconds alone
    assert isinstance(fit, PoseFit) and fit.codes.shape == (len(clip), LATENT_DIM)
    assert fit.mpjpe_cm < 2.0, fit.mpjpe_cm
    assert np.isfinite(fit.vertex_error).all()
    assert pose.within_limits(fit.poses).mean() >= 0.99


def test_measured_poses_are_the_target_mesh_pose(prior, avatar):
    """On a posed mesh of the avatar the measured rotations are its pose (inverse LBS is exact),
    closer than the fitted code's decoding; from joints alone there are none."""
    clip = test_motion("walk").poses[::8]
    posed = pose.pose_character(avatar, clip)
    fit = fit_pose_code(
        posed.joints.numpy(),
        posed.vertices.numpy(),
        model=prior,
        avatar=avatar,
        config=PoseCodeFitConfig(iterations=20),
    )
    assert fit.measured_poses.shape == clip.shape and fit.measured_poses.dtype == np.float32

    def angle_deg(a, b):
        ra, rb = Rotation.from_rotvec(a.reshape(-1, 3)), Rotation.from_rotvec(b.reshape(-1, 3))
        return np.degrees((ra.inv() * rb).magnitude())

    assert angle_deg(fit.measured_poses, clip).max() < 0.01
    assert angle_deg(fit.poses, clip).mean() > 0.1  # 32 numbers only approximate the pose
    assert (
        fit_pose_code(
            posed.joints.numpy(), model=prior, config=PoseCodeFitConfig(iterations=2)
        ).measured_poses
        is None
    )


def test_fit_from_joints_only(prior):
    p = pose.sample_poses(6, seed=21)
    joints = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(p)))[0].numpy() + np.array(
        [0.1, 0.0, -0.2], dtype=np.float32
    )
    fit = fit_pose_code(joints, model=prior)
    assert fit.mpjpe_cm < 2.0 and np.isnan(fit.vertex_error).all()
    assert np.allclose(fit.transl, [0.1, 0.0, -0.2], atol=1e-5)


def test_bad_input_raises_value_error(prior):
    with pytest.raises(ValueError):
        fit_pose_code(model=prior)
    with pytest.raises(ValueError):
        fit_pose_code(np.zeros((3, J, 2)), model=prior)
    nan_joints = np.zeros((1, J, 3))
    nan_joints[0, 0, 0] = np.nan
    with pytest.raises(ValueError):
        fit_pose_code(nan_joints, model=prior)


# ---------------------------------------------------------------------------------------------
# fit_bone_directions: joints of other skeletons
# ---------------------------------------------------------------------------------------------

#: Our joints a sparse marker set gives: pelvis, head, shoulders, elbows, wrists, hips, knees, ankles.
SPARSE = (
    "pelvis", "head", "upperarm.L", "upperarm.R", "lowerarm.L", "lowerarm.R", "wrist.L", "wrist.R",
    "upperleg.L", "upperleg.R", "lowerleg.L", "lowerleg.R", "foot.L", "foot.R",
)  # fmt: skip


def _other_character(rest: np.ndarray) -> np.ndarray:
    """(21, 3) rest joints of a stylized biped: long legs, short arms, big head, wide hips, at 40% scale."""
    stretch = {"upperleg": 1.5, "lowerleg": 1.6, "foot": 1.5, "lowerarm": 0.6, "wrist": 0.55, "head": 1.8}
    par = HUMAN.parents
    out = np.zeros_like(rest)
    out[0] = rest[0]
    for j in range(1, J):
        s = stretch.get(HUMAN.joint_names[j].split(".")[0], 1.0)
        off = (rest[j] - rest[par[j]]) * s
        if HUMAN.joint_names[j].startswith("upperleg"):
            off = off * np.array([1.8, 1.0, 1.0])  # hips further apart
        out[j] = out[par[j]] + off
    return 0.4 * out


@pytest.fixture(scope="module")
def other_posed(prior):
    """Six poses of the prior on the stylized biped's own skeleton: its joints (6, 21, 3) and the poses."""
    p = prior.sample(6, seed=5).poses
    rest = _other_character(prior.rest_joints.numpy())
    R = lbs.axis_angle_to_matrix(torch.as_tensor(p))
    joints, _ = lbs.joint_chain(R, torch.as_tensor(rest), HUMAN.parents, torch.tensor([[0.3, 0.0, -1.0]]))
    return joints.numpy(), p


def test_bones_of_uses_the_nearest_given_ancestor():
    assert bones_of(HUMAN.joint_names) == tuple((j, int(HUMAN.parents[j])) for j in range(1, J))
    pairs = [(HUMAN.joint_names[j], HUMAN.joint_names[a]) for j, a in bones_of(SPARSE)]
    assert (
        ("head", "pelvis") in pairs
        and ("upperarm.L", "pelvis") in pairs
        and ("foot.R", "lowerleg.R") in pairs
    )
    assert len(pairs) == len(SPARSE) - 1
    with pytest.raises(ValueError, match="root"):
        bones_of(["head", "neck"])


def test_warm_start_with_all_joints_is_initial_pose_on_rescaled_joints(prior, other_posed):
    # Reference: the avatar's joints re-scaled along the target's bone directions, then the
    # joints-only geometric guess.
    joints, _ = other_posed
    rest = prior.rest_joints.numpy().astype(np.float64)
    bones = bones_of(range(J))
    vec = np.stack([joints[:, j] - joints[:, a] for j, a in bones], 1).astype(np.float64)
    unit = vec / np.linalg.norm(vec, axis=-1, keepdims=True)
    rescaled = np.tile(rest, (len(joints), 1, 1))
    for k, (j, a) in enumerate(bones):
        rescaled[:, j] = rescaled[:, a] + np.linalg.norm(rest[j] - rest[a]) * unit[:, k]
    ref = initial_pose(rescaled, rest)
    fast = lbs.global_to_local(_partial_global_rotations(unit, bones, rest), HUMAN.parents)
    np.testing.assert_allclose(
        Rotation.from_rotvec(fast.reshape(-1, 3)).as_matrix(),
        Rotation.from_rotvec(ref.reshape(-1, 3)).as_matrix(),
        atol=1e-5,
    )


def test_fit_bone_directions_on_other_proportions_under_5_degrees(prior, other_posed):
    joints, truth = other_posed
    t = time.process_time()
    fit = fit_bone_directions(joints, HUMAN.joint_names, model=prior, config=BoneFitConfig(iterations=30))
    assert time.process_time() - t < 10.0  # CPU seconds for 6 frames; ~0.2 s alone
    assert isinstance(fit, BoneFit) and fit.codes.shape == (6, LATENT_DIM) and fit.poses.shape == (6, J, 3)
    assert fit.per_bone_error_deg.shape == (6, J - 1) and len(fit.bones) == J - 1
    assert fit.direction_error_deg.max() < 5.0, fit.direction_error_deg
    np.testing.assert_allclose(fit.direction_error_deg, fit.per_bone_error_deg.mean(1), rtol=1e-5)
    # The reported angles are the angles: recompute from the fitted poses' bones.
    pos = prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(fit.poses)))[0].numpy()
    d = np.stack([pos[:, j] - pos[:, a] for j, a in bones_of(range(J))], 1)
    u = np.stack([joints[:, j] - joints[:, a] for j, a in bones_of(range(J))], 1)
    cos = (d * u).sum(-1) / np.linalg.norm(d, axis=-1) / np.linalg.norm(u, axis=-1)
    np.testing.assert_allclose(np.degrees(np.arccos(np.clip(cos, -1, 1))), fit.per_bone_error_deg, atol=0.05)
    # Adam improves on the warm start; scale (and translation) do not matter.
    start = fit_bone_directions(joints, HUMAN.joint_names, model=prior, config=BoneFitConfig(iterations=0))
    assert fit.mean_error_deg < start.mean_error_deg
    big = fit_bone_directions(
        joints * 25.0 + 3.0, HUMAN.joint_names, model=prior, config=BoneFitConfig(iterations=30)
    )
    np.testing.assert_allclose(big.direction_error_deg, fit.direction_error_deg, atol=0.05)
    # Bone directions pin the pose down: the fitted pose's joints on the avatar are the truth's.
    assert _mpjpe_cm(prior, fit.poses, truth) < 3.0


def test_fit_bone_directions_on_sparse_joints(prior, other_posed):
    joints, _ = other_posed
    idx = [HUMAN.joint_index(n) for n in SPARSE]
    fit = fit_bone_directions(joints[:, idx], SPARSE, model=prior)  # 30 steps leave one frame at 4.8
    assert len(fit.bones) == len(SPARSE) - 1 and ("upperarm.R", "pelvis") in fit.bones
    assert fit.direction_error_deg.max() < 5.0, fit.direction_error_deg


def test_fit_bone_directions_with_mixamo_names(prior, other_posed):
    from zptlib.core.skeleton import JOINT_NAME_MAPS

    joints, _ = other_posed
    to_mixamo = {v: k for k, v in JOINT_NAME_MAPS["mixamo"].items() if v is not None}
    ours = [n for n in HUMAN.joint_names if n in to_mixamo]  # Mixamo has no shoulder01
    names = [f"mixamorig:{to_mixamo[n]}" for n in ours] + ["mixamorig:HeadTop_End", "mixamorig:LeftToeBase"]
    x = np.concatenate([joints[:, [HUMAN.joint_index(n) for n in ours]], joints[:, [4, 17]] + 0.05], 1)
    fit = fit_bone_directions(x, names, name_map="mixamo", model=prior, config=BoneFitConfig(iterations=30))
    assert ("upperarm.L", "clavicle.L") in fit.bones and len(fit.bones) == len(ours) - 1
    assert fit.direction_error_deg.max() < 5.0, fit.direction_error_deg
    # The map is found from the names alone, and without the prefix too.
    auto = fit_bone_directions(x, names, name_map="auto", model=prior, config=BoneFitConfig(iterations=30))
    bare = fit_bone_directions(
        x,
        [n.split(":")[1] for n in names],
        name_map="mixamo",
        model=prior,
        config=BoneFitConfig(iterations=30),
    )
    np.testing.assert_allclose(auto.codes, fit.codes, atol=1e-5)
    np.testing.assert_allclose(bare.codes, fit.codes, atol=1e-5)


def test_fit_bone_directions_removes_heading(prior, other_posed):
    joints, _ = other_posed
    yaw = np.radians(150.0)
    c, s = np.cos(yaw), np.sin(yaw)
    turned = joints @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]).T
    fit = fit_bone_directions(
        turned, HUMAN.joint_names, model=prior, remove_heading=True, config=BoneFitConfig(iterations=30)
    )
    assert fit.direction_error_deg.max() < 5.0
    # The heading removed is the turn plus the pose's own small yaw of the hips.
    straight = fit_bone_directions(
        joints, HUMAN.joint_names, model=prior, remove_heading=True, config=BoneFitConfig(iterations=0)
    )
    np.testing.assert_allclose((fit.heading_deg - straight.heading_deg + 180) % 360 - 180, 150.0, atol=1e-3)


def test_shipped_bvh_fitted_end_to_end(prior):
    from zptlib.io.bvh import EXAMPLE_BVH_MIXAMO, canonical_positions, read_bvh

    m = read_bvh(EXAMPLE_BVH_MIXAMO)
    fit = fit_bone_directions(
        canonical_positions(m), m.names, name_map="auto", model=prior, config=BoneFitConfig(iterations=30)
    )
    assert fit.direction_error_deg.max() < 5.0, fit.direction_error_deg
    # The file is 30 frames of the walk on the average human: the fit gives the walk back.
    assert _mpjpe_cm(prior, fit.poses, test_motion("walk").poses[:30]) < 2.0


def test_fit_bone_directions_bad_input(prior, other_posed):
    joints, _ = other_posed
    names = list(HUMAN.joint_names)
    cases = [
        (joints[..., :2], names, "must be"),
        (joints[:, :5], names, "must be"),
        (np.zeros((0, J, 3)), names, "must be"),
        (np.where(np.arange(J)[None, :, None] == 3, np.nan, joints), names, "NaN"),
        (joints[:, :3], names[:3], "too few"),
        (joints[:, 1:], names[1:], "pelvis"),
        (joints, names[:-1] + ["tail"], "tail"),
        (joints, names[:-1] + ["pelvis"], "duplicate"),
        (joints, "pelvis", "names"),
        (np.concatenate([joints[:, :1], joints], 1)[:, :J], names, "zero length"),
    ]
    for x, n, msg in cases:
        with pytest.raises(ValueError, match=msg):
            fit_bone_directions(x, n, model=prior, config=BoneFitConfig(iterations=1))
    with pytest.raises(ValueError, match="unknown name map"):
        fit_bone_directions(joints, names, name_map="bvh-of-the-week", model=prior)
    with pytest.raises(ValueError, match="left/right"):
        fit_bone_directions(joints[:, :5], names[:5], model=prior, remove_heading=True)


# ---------------------------------------------------------------------------------------------
# Quadrupeds (issue (H)): the skeleton is the prior's, the avatar the average quadruped
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def quad_prior():
    from zptlib.models.pose_prior import QUADRUPED_CHECKPOINT, load_pose_prior

    return load_pose_prior(QUADRUPED_CHECKPOINT)


@pytest.fixture(scope="module")
def quad_avatar():
    from data_gen.quadrupeds import average_quadruped

    return average_quadruped()


@pytest.mark.slow
def test_fit_pose_code_recovers_a_quadruped_pose_code(quad_prior, quad_avatar, tmp_path):
    from zptlib.core.skeleton import QUADRUPED

    assert quad_prior.skeleton is QUADRUPED
    # The committed prior's losses were measured on this avatar's joints.
    np.testing.assert_allclose(quad_avatar.joints, quad_prior.rest_joints.numpy(), atol=1e-6)
    s = quad_prior.sample(6, seed=3)
    posed = pose.pose_character(quad_avatar, s.poses)
    path = tmp_path / "average_quadruped.npz"
    quad_avatar.save(path)
    before = path.read_bytes()
    fit = fit_pose_code(target_vertices=posed.vertices.numpy(), model=quad_prior, avatar=path)
    assert path.read_bytes() == before  # the avatar file is read, never written
    assert fit.poses.shape == (6, QUADRUPED.num_joints, 3) and fit.codes.shape == (6, LATENT_DIM)
    # Joint and vertex errors in cm of a 1 m long animal (measured: 0.06-0.09 / 0.07-0.11).
    assert fit.joint_error.max() < 0.005 and fit.vertex_error.max() < 0.005
    # The decoded pose is the sampled one: its joints (FK on the avatar) within half a centimetre.
    fk = lambda p: quad_prior.fk(lbs.axis_angle_to_matrix(torch.as_tensor(p)))[0]  # noqa: E731
    assert float((fk(fit.poses) - fk(s.poses)).norm(dim=-1).mean(-1).max()) < 0.005
    # From joints alone (no mesh, the prior's rest joints): still within a centimetre.
    fj = fit_pose_code(target_joints=posed.joints.numpy(), model=quad_prior)
    assert fj.joint_error.max() < 0.01
    # The geometric warm start uses the quadruped parents: exact from the posed mesh.
    guess = initial_pose(posed.joints.numpy(), quad_avatar.joints, posed.vertices.numpy(), quad_avatar)
    assert _mpjpe_cm(quad_prior, guess, s.poses) < 0.01


def test_quadruped_fit_needs_a_quadruped_avatar(quad_prior, quad_avatar, avatar):
    s = quad_prior.sample(1, seed=0)
    posed = pose.pose_character(quad_avatar, s.poses)
    with pytest.raises(ValueError, match="no default avatar"):
        fit_pose_code(
            target_vertices=posed.vertices.numpy(), model=quad_prior, config=PoseCodeFitConfig(iterations=0)
        )
    with pytest.raises(ValueError, match="'human' skeleton, the prior on 'quadruped'"):
        fit_pose_code(
            target_vertices=posed.vertices.numpy(),
            model=quad_prior,
            avatar=avatar,
            config=PoseCodeFitConfig(iterations=0),
        )
    with pytest.raises(FileNotFoundError, match="--avatar"):
        fit_pose_code(target_vertices=posed.vertices.numpy(), model=quad_prior, avatar="/nonexistent.npz")
    with pytest.raises(ValueError, match="target_joints must be"):
        fit_pose_code(target_joints=np.zeros((1, J, 3)), model=quad_prior)  # human joint count
    with pytest.raises(ValueError, match="use fit_pose_code"):
        fit_bone_directions(np.zeros((1, 4, 3)), ["pelvis", "spine_1", "neck_1", "head"], model=quad_prior)
