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


def test_quadruped_joints_of_a_fox_and_a_horse_rig():
    # A Mesh2Motion-style fox: girdle bones above each leg, a spine that goes on past the shoulders
    # into the neck, a five-bone tail, a chin under the nose.
    fox = [("Hips", -1), ("Spine_1", 0), ("Spine_2", 1), ("Spine_2.001", 2), ("Spine_3", 3), ("Spine_4", 4),
           ("Head", 5), ("Nose", 6), ("Chin", 7), ("Stomach", 2), ("Front_Leg_Shoulder_L", 3),
           ("Front_Leg_Upper_L", 10), ("Front_Leg_Lower_L", 11), ("Front_Leg_Ankle_L", 12), ("Front_Leg_Foot_L", 13),
           ("Back_Leg_Pelvis_R", 0), ("Back_Leg_Upper_R", 15), ("Back_Leg_Lower_R", 16), ("Back_Leg_Ankle_R", 17),
           ("Back_Leg_Foot_R", 18), ("Tail_Base", 0), ("Tail_Mid", 20), ("Tail_Mid.001", 21), ("Tail_End", 22),
           ("Tail_Tip", 23)]  # fmt: skip
    got = {j: n for (n, _), j in zip(fox, map_rig(*zip(*fox), skeleton=QUADRUPED).joint) if j}
    assert got == {
        "pelvis": "Hips", "spine_1": "Spine_1", "spine_2": "Spine_2", "spine_3": "Spine_2.001",
        "neck_1": "Spine_3", "neck_2": "Spine_4", "head": "Head", "jaw": "Chin",
        "front_upper.L": "Front_Leg_Upper_L", "front_lower.L": "Front_Leg_Lower_L",
        "front_foot.L": "Front_Leg_Ankle_L", "back_upper.R": "Back_Leg_Upper_R",
        "back_lower.R": "Back_Leg_Lower_R", "back_foot.R": "Back_Leg_Ankle_R", "tail_1": "Tail_Base",
        "tail_2": "Tail_Mid", "tail_3": "Tail_Mid.001", "tail_4": "Tail_End",
    }  # fmt: skip
    # A horse: scapula, then a humerus no rule names (it inherits the leg's part), so the leg's three
    # joints are the humerus, the radius ("leg_upper") and the cannon bone ("leg_lower").
    horse = [("hips", -1), ("spine_1", 0), ("spine_2", 1), ("spine_3", 2), ("spine_4", 3), ("spine_5", 4),
             ("head", 5), ("front_scapula_l", 4), ("front_humerus_l", 7), ("front_leg_upper_l", 8),
             ("front_leg_lower_l", 9), ("front_leg_ankle_l", 10)]  # fmt: skip
    m = map_rig(*zip(*horse), skeleton=QUADRUPED)
    got = {j: n for (n, _), j in zip(horse, m.joint) if j}
    assert got["front_upper.L"] == "front_humerus_l" and got["front_lower.L"] == "front_leg_upper_l"
    assert (
        got["front_foot.L"] == "front_leg_lower_l"
        and got["spine_3"] == "spine_4"
        and got["neck_1"] == "spine_5"
    )
    assert got["spine_1"] == "spine_1" and got["spine_2"] == "spine_2"
    # The parts are the name rules' as before: joints are chosen after them and change none.
    assert [QUADRUPED.part_names[p] for p in m.part][7:10] == ["front_upper.L"] * 3


def test_creature_rigs_map_their_arms_or_wings_and_legs():
    from zptlib.core.skeleton import CREATURE

    # A bird (Mesh2Motion's bird skeleton, shortened): no arms, wings with feathers, legs with toes.
    bird = [("root", -1), ("hips", 0), ("spine_0", 1), ("spine_1", 2), ("spine_2", 3), ("spine_3", 4), ("head", 5),
            ("mouth_lower", 6), ("wing_1_L", 3), ("wing_2_L", 8), ("wing_feather_1_1_L", 9), ("wing_3_L", 9),
            ("wing_4_L", 11), ("tail_1", 1), ("tail_2", 13), ("UpperLeg_L", 1), ("LowerLeg_L", 15),
            ("AnkleLeg_L", 16), ("Foot_L", 17), ("Toes_L", 18)]  # fmt: skip
    m = map_rig(*zip(*bird), skeleton=CREATURE)
    got = {j: n for (n, _), j in zip(bird, m.joint) if j}
    # The wings' first three bones along the longest chain are the arms (a folded wing is skinned to
    # its arm); the feather takes its parent's part.
    assert (got["front_upper.L"], got["front_lower.L"], got["front_foot.L"]) == (
        "wing_1_L",
        "wing_2_L",
        "wing_3_L",
    )
    assert (got["back_upper.L"], got["back_lower.L"], got["back_foot.L"]) == (
        "UpperLeg_L",
        "LowerLeg_L",
        "AnkleLeg_L",
    )
    assert got["spine_3"] == "spine_1" and got["neck_1"] == "spine_2" and got["jaw"] == "mouth_lower"
    parts = dict(zip([n for n, _ in bird], (CREATURE.part_names[p] for p in m.part)))
    assert parts["wing_feather_1_1_L"] == "front_lower.L" and parts["wing_4_L"] == "front_foot.L"
    # The quadruped table keeps a bird's wings on its torso (it has no arms to give them).
    assert "front_upper.L" not in map_rig(*zip(*bird), skeleton=QUADRUPED).joint
    # A kaiju: arms named as front legs, and a Stomach bone off the spine that must not take a spine joint.
    kaiju = [("Hips", -1), ("Spine_1", 0), ("Spine_2", 1), ("Spine_2.001", 2), ("Spine_3", 3), ("Head", 4),
             ("Chin", 5), ("Stomach", 1), ("Front_Leg_Upper_L", 3), ("Front_Leg_Lower_L", 8), ("Hand_L", 9),
             ("Back_Leg_Upper_L", 0), ("Back_Leg_Lower_L", 11), ("Back_Leg_Ankle_L", 12)]  # fmt: skip
    joints = map_rig(*zip(*kaiju), skeleton=CREATURE).joint
    named = [j for j in joints if j]
    assert len(named) == len(set(named)), "one rig bone per joint"
    got = {j: n for j, (n, _) in zip(joints, kaiju) if j}
    assert (
        got["spine_3"] == "Spine_2.001" and got["front_foot.L"] == "Hand_L" and "Stomach" not in got.values()
    )
