"""Mesh-and-rig measurements: the average human's proportions and a box figure with known answers."""

import numpy as np
import pytest

from data_gen.measure import AVERAGE_HUMAN, Measurements, measure, measure_table
from zptlib.core.character import Character
from zptlib.core.skeleton import HUMAN

# A closed axis-aligned box: 8 corners, 12 triangles.
_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.float64)
_BOX_FACES = np.array(
    [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
)  # fmt: skip

# (joint the box is skinned to, low corner, high corner); the figure stands on y = 0 and is
# 2 m tall, so every ratio below is a length divided by 2.
_BOXES = [
    ("pelvis", (-0.2, 0.2, -0.1), (0.2, 1.6, 0.1)),  # torso, 0.2 m above the ground
    ("head", (-0.1, 1.6, -0.1), (0.1, 2.0, 0.1)),  # 0.4 m tall: share 0.2
    ("wrist.L", (0.8, 1.4, -0.05), (1.0, 1.5, 0.05)),  # 0.2 m long: size 0.1
    ("wrist.R", (-1.0, 1.4, -0.05), (-0.8, 1.5, 0.05)),  # fingertip span 2.0: ratio 1.0
    ("foot.L", (0.1, 0.0, -0.05), (0.2, 0.05, 0.25)),  # 0.3 m long: size 0.15
    ("foot.R", (-0.2, 0.0, -0.05), (-0.1, 0.05, 0.25)),
]


def box_figure(lift: float = 0.0, skip: str | None = None) -> Character:
    """Six boxes rigidly skinned to one joint each, lifted by ``lift`` metres, plus one
    unreferenced vertex far above (which no measurement may see)."""
    vs, fs, ws = [], [], []
    for joint, lo, hi in _BOXES:
        if joint == skip:
            continue
        lo, hi = np.array(lo), np.array(hi)
        fs.append(_BOX_FACES + 8 * len(vs))
        vs.append(lo + _CORNERS * (hi - lo))
        w = np.zeros((8, HUMAN.num_joints))
        w[:, HUMAN.joint_index(joint)] = 1.0
        ws.append(w)
    stray = np.zeros((1, HUMAN.num_joints))
    stray[0, 0] = 1.0
    v = np.concatenate(vs + [np.array([[0.0, 5.0, 0.0]])]) + [0.0, lift, 0.0]
    joints = np.zeros((HUMAN.num_joints, 3))
    joints[:, 1] = 1.2
    joints[HUMAN.joint_index("upperleg.L")] = [0.1, 1.0, 0.0]  # hips at 1.0: leg ratio 0.5
    joints[HUMAN.joint_index("upperleg.R")] = [-0.1, 1.0, 0.0]
    joints[HUMAN.joint_index("neck")] = [0.0, 1.5, 0.0]  # neck 0.5 above the hips: torso 0.25
    joints[:, 1] += lift
    return Character(v, np.concatenate(fs), np.concatenate(ws + [stray]), joints, name="boxes")


@pytest.mark.parametrize("lift", [0.0, 0.3])
def test_box_figure_known_answer(lift):
    m = measure(box_figure(lift))
    expected = dict(height=2.0, head_share=0.2, arm_span_ratio=1.0, leg_ratio=0.5, torso_ratio=0.25,
                    hand_size=0.1, foot_size=0.15)  # fmt: skip
    for k, val in expected.items():
        assert getattr(m, k) == pytest.approx(val, abs=1e-6), k
    assert m.num_faces == 6 * 12
    # Six boxes; the unreferenced vertex is not a component (nor part of the height).
    assert m.num_components == 6


def test_missing_part_is_an_error():
    with pytest.raises(ValueError, match="hand.R"):
        measure(box_figure(skip="wrist.R"))
    with pytest.raises(ValueError, match="Character"):
        measure((np.zeros((3, 3)), np.array([[0, 1, 2]])))


def test_average_human(avatar):
    m = measure(avatar)
    assert isinstance(m, Measurements)
    assert 1.6 < m.height < 1.8
    assert 0.12 <= m.head_share <= 0.15
    assert 0.47 <= m.leg_ratio <= 0.55
    assert 0.95 <= m.arm_span_ratio <= 1.08
    assert 0.28 <= m.torso_ratio <= 0.38
    assert 0.09 <= m.hand_size <= 0.13
    assert 0.13 <= m.foot_size <= 0.17
    assert m.num_faces == len(avatar.faces)
    assert m.num_components == 4  # body, teeth and two eyeballs
    # The documented reference values are this human's, rounded.
    for k, val in AVERAGE_HUMAN.items():
        assert getattr(m, k) == pytest.approx(val, abs=0.006), k


def test_measure_table(avatar):
    t = measure_table([avatar, box_figure()])
    lo, med, hi = t["head_share"]
    assert lo == pytest.approx(measure(avatar).head_share) and hi == pytest.approx(0.2)
    assert lo <= med <= hi
    assert set(t) == set(measure(avatar).as_dict())
    with pytest.raises(ValueError):
        measure_table([])
