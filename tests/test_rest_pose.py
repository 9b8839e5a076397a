"""Tests of zptlib/pipeline/rest_pose.py (arm angles, the arm-raising pose) and of the A-pose correction
that zptlib/pipeline/transfer.py's prepare_character makes with them."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from zptlib.pipeline import rest_pose as R
from zptlib.core.body import average_human
from zptlib.core.pose import pose_character
from zptlib.core.skeleton import HUMAN

pytestmark = pytest.mark.usefixtures("private_shape_cache")


def _stick_arms(left_deg: float, right_deg: float, n: int = 40):
    """Points along two straight arms from shoulders at (+-0.2, 1.4, 0), labelled upper arm /
    forearm / hand along their length, plus a labelled torso column."""
    t = np.linspace(0.0, 0.6, n)
    pts, lab = [], []
    for side, sign, deg in (("L", 1.0, left_deg), ("R", -1.0, right_deg)):
        a = np.radians(deg)
        arm = np.stack([sign * (0.2 + t * np.cos(a)), 1.4 - t * np.sin(a), 0.01 * np.sin(40 * t)], 1)
        parts = np.where(t < 0.3, HUMAN.part_index(f"upperarm.{side}"),
                         np.where(t < 0.5, HUMAN.part_index(f"forearm.{side}"), HUMAN.part_index(f"hand.{side}")))  # fmt: skip
        pts.append(arm)
        lab.append(parts)
    pts.append(np.stack([np.zeros(n), np.linspace(0, 1.6, n), np.zeros(n)], 1))
    lab.append(np.full(n, HUMAN.part_index("chest")))
    return np.concatenate(pts), np.concatenate(lab)


@pytest.mark.parametrize("left,right", [(0.0, 0.0), (45.0, 30.0), (80.0, -20.0)])
def test_arm_angles_of_straight_arms(left, right):
    v, lab = _stick_arms(left, right)
    got = R.arm_angles(v, lab)
    assert got == pytest.approx((left, right), abs=0.5)


def test_arm_angles_without_an_arm_and_bad_input():
    v, lab = _stick_arms(45.0, 45.0)
    lab[lab == HUMAN.part_index("hand.R")] = HUMAN.part_index("chest")
    lab[lab == HUMAN.part_index("forearm.R")] = HUMAN.part_index("chest")
    lab[lab == HUMAN.part_index("upperarm.R")] = HUMAN.part_index("chest")
    left, right = R.arm_angles(v, lab)
    assert left == pytest.approx(45.0, abs=0.5) and np.isnan(right)
    with pytest.raises(ValueError, match="labels"):
        R.arm_angles(v, lab[:-1])
    with pytest.raises(ValueError, match="finite"):
        R.raise_arms_pose(float("nan"), 0.0)


def test_raise_arms_pose_turns_the_avatars_arms_by_the_angle_and_nothing_else():
    avatar = average_human()
    lab = avatar.part_labels()
    rest = R.arm_angles(avatar.vertices, lab)
    for lift in ((-45.0, -45.0), (-30.0, -60.0), (20.0, 10.0)):
        pose = R.raise_arms_pose(*lift)
        assert pose.shape == (1, HUMAN.num_joints, 3) and pose.dtype == np.float32
        moving = [HUMAN.joint_index("upperarm.L"), HUMAN.joint_index("upperarm.R")]
        assert np.all(pose[0, np.setdiff1d(np.arange(HUMAN.num_joints), moving)] == 0)
        with torch.no_grad():
            posed = pose_character(avatar, pose).vertices[0].numpy()
        got = R.arm_angles(posed, lab)
        # Raising by +a lowers the measured droop by a (the right arm mirrors the left).
        assert got == pytest.approx((rest[0] - lift[0], rest[1] - lift[1]), abs=1.5)
    assert max(abs(a) for a in rest) < R.A_POSE_MIN_DEG  # the T-pose avatar reads as no A-pose


@pytest.fixture(scope="module")
def models():
    from zptlib.pipeline.transfer import load_models

    return load_models()


def _a_posed_avatar(down_deg: float):
    avatar = average_human()
    with torch.no_grad():
        v = pose_character(avatar, R.raise_arms_pose(-down_deg, -down_deg)).vertices[0].numpy()
    return avatar, v


@pytest.mark.slow
def test_prepare_character_raises_an_a_pose_and_leaves_a_t_pose(models):
    from zptlib.pipeline.transfer import TransferConfig, prepare_character

    avatar, v_a = _a_posed_avatar(45.0)
    lab = avatar.part_labels()
    cfg = TransferConfig(cache=False)
    a = prepare_character((v_a, avatar.faces), config=cfg, models=models)
    assert a.arm_lift is not None and all(35.0 < x < 55.0 for x in a.arm_lift)
    assert any("A-pose" in n for n in a.notes)
    # The rest the method poses has its arms near the T-pose now; the user's mesh is unchanged.
    before, after = R.arm_angles(v_a, lab), R.arm_angles(a.canonical, lab)
    assert min(before) > 40.0 and max(after) < 0.5 * min(before)
    assert np.array_equal(a.vertices, v_a) and a.canonical.shape == v_a.shape
    as_is = prepare_character(
        (v_a, avatar.faces), config=TransferConfig(cache=False, rest_pose="as-is"), models=models
    )
    assert as_is.arm_lift is None and not any("A-pose" in n for n in as_is.notes)
    t = prepare_character((avatar.vertices, avatar.faces), config=cfg, models=models)
    assert t.arm_lift is None  # a T-pose is taken as it is
    with pytest.raises(ValueError, match="rest_pose"):
        TransferConfig(rest_pose="t-pose")
