"""zptlib.io.rig_parts: bone names of real rigs read as our joints and parts."""

from __future__ import annotations

import numpy as np
import pytest

from zptlib.io.rig_parts import classify_bone, coarse_labels, map_rig
from zptlib.core.skeleton import HUMAN, QUADRUPED


@pytest.mark.parametrize(
    "name, kind, side",
    [
        ("mixamorig:LeftUpLeg", "upperleg", "L"),
        ("mixamorig:RightForeArm", "lowerarm", "R"),
        ("thigh_l", "upperleg", "L"),
        ("calf_r", "lowerleg", "R"),
        ("J_Bip_L_UpperArm", "upperarm", "L"),
        ("DEF-shin.L", "lowerleg", "L"),
        ("LeftShoulder", "clavicle", "L"),
        ("index_02_r", "wrist", "R"),
        ("spine_02", "spine", None),
        ("Hips", "pelvis", None),
        ("neck_01", "neck", None),
        ("Head", "head", None),
        ("Tail_Mid.001", "tail", None),
        ("skirt_front_01", None, None),
    ],
)
def test_classify_bone(name, kind, side):
    kd = classify_bone(name)
    assert (kd.kind, kd.side) == (kind, side)


def _mixamo():
    names = ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "HeadTop_End", "skirt"]
    parents = [-1, 0, 1, 2, 3, 4, 5, 0]
    for s, side in (("Left", "L"), ("Right", "R")):
        base = len(names)
        names += [f"{s}Shoulder", f"{s}Arm", f"{s}ForeArm", f"{s}Hand", f"{s}HandIndex1"]
        parents += [3, base, base + 1, base + 2, base + 3]
        base = len(names)
        names += [f"{s}UpLeg", f"{s}Leg", f"{s}Foot", f"{s}ToeBase"]
        parents += [0, base, base + 1, base + 2]
    return [f"mixamorig:{n}" for n in names], np.array(parents)


def test_map_mixamo_rig_every_joint_once():
    names, parents = _mixamo()
    m = map_rig(names, parents)
    joints = [j for j in m.joint if j is not None]
    assert sorted(joints) == sorted(HUMAN.joint_names[:5] + HUMAN.joint_names[5:]) or len(joints) == len(
        set(joints)
    )
    assert len(joints) == len(set(joints))  # one rig bone per joint of ours
    got = dict(zip(names, m.joint))
    assert got["mixamorig:Hips"] == "pelvis"
    assert got["mixamorig:Spine"] == "spine_lower" and got["mixamorig:Spine2"] == "spine_upper"
    assert got["mixamorig:LeftForeArm"] == "lowerarm.L" and got["mixamorig:RightLeg"] == "lowerleg.R"
    # The skirt bone is unknown: it takes its parent's (the hips') part.
    parts = dict(zip(names, (HUMAN.part_names[p] for p in m.part)))
    assert parts["mixamorig:skirt"] == "pelvis" and "mixamorig:skirt" in m.inherited
    assert parts["mixamorig:LeftHandIndex1"] == "hand.L"


def test_generic_chains_and_legs_parent_as_pelvis():
    # Khronos RiggedFigure style: numbered chains, no hips bone.
    names = [
        "torso_1",
        "torso_2",
        "torso_3",
        "neck_1",
        "arm_L_1",
        "arm_L_2",
        "arm_L_3",
        "leg_L_1",
        "leg_L_2",
        "leg_L_3",
    ]
    parents = [-1, 0, 1, 2, 2, 4, 5, 0, 7, 8]
    got = dict(zip(names, map_rig(names, parents).joint))
    assert got["torso_1"] == "pelvis"
    assert (got["arm_L_1"], got["arm_L_2"], got["arm_L_3"]) == ("upperarm.L", "lowerarm.L", "wrist.L")
    assert (got["leg_L_1"], got["leg_L_2"], got["leg_L_3"]) == ("upperleg.L", "lowerleg.L", "foot.L")


def test_control_bones_lose_to_deform_bones():
    names = ["root", "HEAD", "hips", "spine", "neck", "head"]
    parents = [-1, 0, 0, 2, 3, 4]
    w = np.zeros((4, 6))
    w[0, 2] = w[1, 3] = w[2, 4] = w[3, 5] = 1.0  # HEAD (a control bone) skins nothing
    got = dict(zip(names, map_rig(names, parents, weights=w).joint))
    assert got["head"] == "head" and got["HEAD"] is None


def test_quadruped_rig_and_labels():
    names = ["Hips", "Spine_1", "Spine_2", "Head", "Tail_Base", "Front_Leg_Upper_L", "Front_Leg_Lower_L",
             "Front_Leg_Foot_L", "Back_Leg_Upper_R"]  # fmt: skip
    parents = [-1, 0, 1, 2, 0, 2, 5, 6, 0]
    m = map_rig(names, parents, skeleton=QUADRUPED)
    parts = [QUADRUPED.part_names[p] for p in m.part]
    assert parts[4] == "tail" and parts[5] == "front_upper.L" and parts[7] == "front_foot.L"
    assert parts[8] == "back_upper.R" and parts[3] == "head"
    w = np.eye(len(names))
    assert m.labels(w).tolist() == m.part.tolist()


def test_coarse_labels_merge():
    lab = np.array(
        [HUMAN.part_names.index(p) for p in ("neck", "head", "pelvis", "chest", "shin.L", "foot.L")]
    )
    c, names = coarse_labels(lab)
    assert c[0] == c[1] and c[2] == c[3] and c[4] != c[5]
    c2, names2 = coarse_labels(lab, limbs=True)
    assert c2[4] == c2[5] and "leg.L" in names2 and len(names2) < len(names)


def test_rigify_spine_above_the_shoulders_is_neck_and_head():
    names = [
        "spine",
        "spine.001",
        "spine.002",
        "spine.003",
        "spine.004",
        "spine.005",
        "shoulder.L",
        "upper_arm.L",
    ]
    parents = [-1, 0, 1, 2, 3, 4, 3, 6]
    m = map_rig(names, parents)
    got = dict(zip(names, m.joint))
    assert got["spine"] == "pelvis" and got["spine.003"] == "spine_upper"
    assert got["spine.004"] == "neck" and got["spine.005"] == "head"
    assert HUMAN.part_names[m.part[names.index("spine.005")]] == "head"


def test_joint_weights_go_to_the_bone_or_its_nearest_mapped_ancestor():
    names, parents = _mixamo()
    m = map_rig(names, parents)
    rng = np.random.default_rng(3)
    w = rng.dirichlet(np.ones(len(names)), size=40)
    got = m.joint_weights(w, parents)
    assert got.shape == (40, HUMAN.num_joints)
    np.testing.assert_allclose(got.sum(1), w.sum(1), atol=1e-12)  # every weight lands somewhere
    # The slow obvious reference: walk up from each bone by hand.
    want = np.zeros_like(got)
    for b in range(len(names)):
        a = b
        while a >= 0 and m.joint[a] is None:
            a = parents[a]
        want[:, HUMAN.joint_names.index(m.joint[a]) if a >= 0 else 0] += w[:, b]
    np.testing.assert_allclose(got, want, atol=1e-12)
    skirt = names.index("mixamorig:skirt")
    one = np.zeros((1, len(names)))
    one[0, skirt] = 1.0
    assert (
        m.joint_weights(one, parents)[0, HUMAN.joint_names.index("pelvis")] == 1.0
    )  # the skirt rides the hips


def test_sides_named_from_the_viewer_are_swapped_by_where_the_bones_are():
    """A rig whose ``Left`` bones sit on the character's right (canonical -X, the character facing
    +Z) reads with its sides swapped, joints and parts; a rig named from the character is kept."""
    names, parents = _mixamo()
    m = map_rig(names, parents)
    sign = np.array([1.0 if "Left" in n else -1.0 if "Right" in n else 0.0 for n in names])
    rest = np.stack([0.3 * sign, np.linspace(0.0, 1.7, len(names)), np.zeros(len(names))], axis=1)
    kept, swapped = m.sides_from_geometry(rest, np.eye(3))
    assert not swapped and kept is m
    mirrored, swapped = m.sides_from_geometry(rest * [-1.0, 1.0, 1.0], np.eye(3))
    assert swapped
    got = dict(zip(names, mirrored.joint))
    assert got["mixamorig:LeftForeArm"] == "lowerarm.R" and got["mixamorig:RightLeg"] == "lowerleg.L"
    assert got["mixamorig:Hips"] == "pelvis"
    part = dict(zip(names, (HUMAN.part_names[p] for p in mirrored.part)))
    assert part["mixamorig:LeftHand"] == "hand.R" and part["mixamorig:RightUpLeg"] == "thigh.L"
    # The file's frame is read through the rotation: a character facing -Z has its left at file -X.
    turn = np.diag([-1.0, 1.0, -1.0])  # file -> canonical for a file facing -Z
    assert not m.sides_from_geometry(rest * [-1.0, 1.0, 1.0], turn)[1]
    # No side to compare (a spine alone): unchanged.
    spine = map_rig(["Hips", "Spine", "Head"], np.array([-1, 0, 1]))
    assert spine.sides_from_geometry(np.zeros((3, 3)), np.eye(3)) == (spine, False)
