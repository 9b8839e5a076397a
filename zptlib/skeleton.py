"""The posed body skeleton, its map onto Anny's 104 bones, the parts table and the joint limits.

This module is the single home of these facts; everything else imports them.

Skeleton
--------
The kit poses 21 joints (the paper's "posed body bones"): pelvis (root), two spine joints, neck,
head, and per side clavicle, shoulder, upper arm, lower arm, wrist, upper leg, lower leg, foot.
Each joint owns a group of Anny bones; the bones of a group move rigidly together. Fingers and
toes belong to the wrist and foot groups, so hands and feet stay rigid as in the paper; Anny's
twist bones (``upperarm01/02`` ...) are merged into their limb segment.

Rest orientation of every joint is the identity in the canonical frame (SMPL-style): a joint's
local rotation is expressed in the canonical axes (x = character's left, y = up, z = forward) of
the T-pose. A pose is therefore ``(J, 3)`` axis-angle rotations (plus an optional root
translation).

Parts
-----
K = 17 semantic parts: head, neck, chest, abdomen, pelvis and, left and right, upper arm, forearm,
hand, thigh, shin, foot -- the part split of the paper's SMPL segmentation with left and right
kept apart. The clavicle belongs to the chest, the small ``shoulder01`` bone (the deltoid) to the
upper arm.

Joint limits
------------
Per joint, three Euler angles (degrees) in an intrinsic sequence chosen so that the middle angle
always has a range inside (-90, 90): then ``scipy``'s Euler decomposition is unique and every pose
can be checked against the limits exactly. Ranges follow the normal active range of motion of
the American Academy of Orthopaedic Surgeons (Greene & Heckman, "The Clinical Measurement of
Joint Motion", AAOS 1994), rounded to 5 degrees; the spine's range is split over two joints, the
shoulder girdle's over clavicle and ``shoulder01``. Limits are written for the left side; the
right side is the mirror image through the x = 0 plane (x-angles kept, y- and z-angles negated).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# ---------------------------------------------------------------------------------------------
# Joints: name, parent, the Anny bones of the group (the first one gives the joint's position).
# ---------------------------------------------------------------------------------------------

_FINGERS = [f"finger{i}-{j}" for i in range(1, 6) for j in range(1, 4)] + [
    f"metacarpal{i}" for i in range(1, 5)
]
_TOES = ["toe1-1", "toe1-2"] + [f"toe{i}-{j}" for i in range(2, 6) for j in range(1, 4)]


def _side(names: list[str], s: str) -> tuple[str, ...]:
    return tuple(f"{n}.{s}" for n in names)


# (joint name, parent joint name, Anny bones)
_JOINTS: list[tuple[str, str | None, tuple[str, ...]]] = [
    ("pelvis", None, ("root", "pelvis.L", "pelvis.R", "spine05")),
    ("spine_lower", "pelvis", ("spine04", "spine03")),
    ("spine_upper", "spine_lower", ("spine02", "spine01")),
    ("neck", "spine_upper", ("neck01", "neck02", "neck03")),
    ("head", "neck", ("head", "eye.L", "eye.R")),
]
for _s in ("L", "R"):
    _JOINTS += [
        (f"clavicle.{_s}", "spine_upper", (f"clavicle.{_s}",)),
        (f"shoulder.{_s}", f"clavicle.{_s}", (f"shoulder01.{_s}",)),
        (f"upperarm.{_s}", f"shoulder.{_s}", _side(["upperarm01", "upperarm02"], _s)),
        (f"lowerarm.{_s}", f"upperarm.{_s}", _side(["lowerarm01", "lowerarm02"], _s)),
        (f"wrist.{_s}", f"lowerarm.{_s}", _side(["wrist"] + _FINGERS, _s)),
    ]
for _s in ("L", "R"):
    _JOINTS += [
        (f"upperleg.{_s}", "pelvis", _side(["upperleg01", "upperleg02"], _s)),
        (f"lowerleg.{_s}", f"upperleg.{_s}", _side(["lowerleg01", "lowerleg02"], _s)),
        (f"foot.{_s}", f"lowerleg.{_s}", _side(["foot"] + _TOES, _s)),
    ]

#: Names of the posed joints, in kinematic order (a parent always precedes its children).
JOINT_NAMES: tuple[str, ...] = tuple(j[0] for j in _JOINTS)
#: Number of posed joints.
NUM_JOINTS = len(JOINT_NAMES)
#: Parent index of each joint, -1 for the root.
PARENTS: np.ndarray = np.array(
    [-1 if p is None else JOINT_NAMES.index(p) for _, p, _ in _JOINTS], dtype=np.int64
)
#: Anny bones owned by each joint; the first one's head is the joint position.
ANNY_BONES: dict[str, tuple[str, ...]] = {n: b for n, _, b in _JOINTS}


def joint_index(name: str) -> int:
    """Index of a joint by name, with a clear error for unknown names."""
    try:
        return JOINT_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown joint {name!r}; joints are {JOINT_NAMES}") from None


def anny_bone_to_joint(bone_labels: list[str]) -> np.ndarray:
    """Map each of Anny's bones to the posed joint that owns it.

    Parameters
    ----------
    bone_labels : list of Anny bone names (``anny.Anny().bone_labels``, 104 of them).

    Returns
    -------
    (len(bone_labels),) int64 joint index per Anny bone.
    """
    owner = {b: i for i, n in enumerate(JOINT_NAMES) for b in ANNY_BONES[n]}
    missing = [b for b in bone_labels if b not in owner]
    if missing:
        raise ValueError(f"Anny bones without a joint in the skeleton table: {missing}")
    return np.array([owner[b] for b in bone_labels], dtype=np.int64)


# ---------------------------------------------------------------------------------------------
# Parts table
# ---------------------------------------------------------------------------------------------

#: The K semantic part names.
PART_NAMES: tuple[str, ...] = (
    "head", "neck", "chest", "abdomen", "pelvis",
    "upperarm.L", "forearm.L", "hand.L", "thigh.L", "shin.L", "foot.L",
    "upperarm.R", "forearm.R", "hand.R", "thigh.R", "shin.R", "foot.R",
)  # fmt: skip
#: Number of parts K.
NUM_PARTS = len(PART_NAMES)

_JOINT_PART = {
    "pelvis": "pelvis", "spine_lower": "abdomen", "spine_upper": "chest",
    "neck": "neck", "head": "head",
}  # fmt: skip
for _s in ("L", "R"):
    _JOINT_PART.update({
        f"clavicle.{_s}": "chest", f"shoulder.{_s}": f"upperarm.{_s}",
        f"upperarm.{_s}": f"upperarm.{_s}", f"lowerarm.{_s}": f"forearm.{_s}",
        f"wrist.{_s}": f"hand.{_s}", f"upperleg.{_s}": f"thigh.{_s}",
        f"lowerleg.{_s}": f"shin.{_s}", f"foot.{_s}": f"foot.{_s}",
    })  # fmt: skip

#: Part index of each joint, ``(J,) int64``.
JOINT_TO_PART: np.ndarray = np.array(
    [PART_NAMES.index(_JOINT_PART[n]) for n in JOINT_NAMES], dtype=np.int64
)

#: Index of the mirrored part (left <-> right), for symmetry checks and flips.
MIRROR_PART: np.ndarray = np.array(
    [
        PART_NAMES.index(p.replace(".L", ".X").replace(".R", ".L").replace(".X", ".R"))
        for p in PART_NAMES
    ],
    dtype=np.int64,
)
#: Index of the mirrored joint (left <-> right).
MIRROR_JOINT: np.ndarray = np.array(
    [
        JOINT_NAMES.index(n.replace(".L", ".X").replace(".R", ".L").replace(".X", ".R"))
        for n in JOINT_NAMES
    ],
    dtype=np.int64,
)


def part_labels_from_weights(weights: np.ndarray) -> np.ndarray:
    """Per-vertex part labels by the argmax of skinning weight summed per part.

    Summing the weights of the joints of one part first (clavicle + chest, say) keeps a vertex
    shared by two joints of the same part from being labelled by a third one.

    Parameters
    ----------
    weights : (V, J) float skinning weights over the posed joints.

    Returns
    -------
    (V,) int64 part labels in ``[0, K)``.
    """
    weights = np.asarray(weights)
    if weights.ndim != 2 or weights.shape[1] != NUM_JOINTS:
        raise ValueError(f"weights must be (V, {NUM_JOINTS}), got {weights.shape}")
    per_part = np.zeros((weights.shape[0], NUM_PARTS), dtype=np.float64)
    np.add.at(per_part.T, JOINT_TO_PART, weights.T)
    return per_part.argmax(axis=1).astype(np.int64)


# ---------------------------------------------------------------------------------------------
# Joint limits
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointLimit:
    """Euler-angle limits of one joint.

    Attributes
    ----------
    seq : intrinsic scipy Euler sequence, e.g. ``"YZX"`` means ``R = R_y(a0) R_z(a1) R_x(a2)``.
    lo, hi : (3,) degrees, bounds of the three angles in ``seq`` order.
    neutral : (3,) degrees, the most likely angles when sampling (a relaxed posture).
    """

    seq: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    neutral: tuple[float, float, float] = (0.0, 0.0, 0.0)


# Sign conventions (canonical axes, left side): torso flexion forward = +x; lateral bend to the
# left = -z; arm (pointing +x) raised = +z, swung forward = -y; elbow flexion = -y; hip flexion
# (leg pointing -y) = -x, abduction = +z; knee flexion = +x; foot dorsiflexion = -x.
_LIMITS_LEFT: dict[str, JointLimit] = {
    # Whole-body tilt/turn on top of the legs; small, the pose transfer is in the body frame.
    "pelvis": JointLimit("XZY", (-15, -15, -40), (30, 15, 40)),
    # Trunk: flexion 80, extension 25, lateral 35, rotation 45 (AAOS), split over two joints.
    "spine_lower": JointLimit("XZY", (-15, -20, -25), (45, 20, 25)),
    "spine_upper": JointLimit("XZY", (-10, -15, -20), (35, 15, 20)),
    # Cervical: flexion 45, extension 45, lateral 45, rotation 60, split over neck and head.
    "neck": JointLimit("XZY", (-25, -25, -35), (25, 25, 35)),
    "head": JointLimit("XZY", (-20, -20, -25), (20, 20, 25)),
    # Shoulder girdle: elevation ~30, protraction/retraction ~20.
    "clavicle": JointLimit("YZX", (-20, -10, -10), (15, 25, 10)),
    "shoulder": JointLimit("YZX", (-15, -10, -10), (15, 15, 10)),
    # Gleno-humeral: from the T-pose, 85 down to the side, 60 up (the girdle adds more); forward
    # flexion to 100 in front of the body, 40 behind; axial rotation +-70.
    "upperarm": JointLimit("YZX", (-100, -85, -70), (40, 60, 70), neutral=(-10, -50, 0)),
    # Elbow: flexion 0..145 about the hinge (y), pronation / supination +-70 (forearm twist, x).
    "lowerarm": JointLimit("YZX", (-145, -5, -70), (0, 5, 70), neutral=(-20, 0, 0)),
    # Wrist: flexion 80, extension 70 (z, palm down), radial 20 / ulnar 30 deviation (y).
    "wrist": JointLimit("ZYX", (-70, -30, -10), (70, 20, 10)),
    # Hip: flexion 120 (-x), extension 30, abduction 45, adduction 30, rotation +-40.
    "upperleg": JointLimit("XZY", (-120, -30, -40), (30, 45, 40)),
    # Knee: flexion 0..135, a little axial play.
    "lowerleg": JointLimit("XZY", (0, -3, -10), (135, 3, 10)),
    # Ankle: dorsiflexion 20 (-x), plantar flexion 50; inversion 35 / eversion 15.
    "foot": JointLimit("XZY", (-20, -15, -25), (50, 15, 25)),
}


def _mirror(limit: JointLimit) -> JointLimit:
    # Reflection through x = 0 keeps rotations about x and negates those about y and z.
    flip = np.array([1.0 if a == "X" else -1.0 for a in limit.seq])
    lo, hi, neu = np.array(limit.lo), np.array(limit.hi), np.array(limit.neutral)
    lo2 = np.where(flip > 0, lo, -hi)
    hi2 = np.where(flip > 0, hi, -lo)
    return JointLimit(limit.seq, tuple(lo2), tuple(hi2), tuple(neu * flip))


def _limit_for(name: str) -> JointLimit:
    base, _, side = name.partition(".")
    lim = _LIMITS_LEFT[base]
    return _mirror(lim) if side == "R" else lim


#: Joint limits per joint, in ``JOINT_NAMES`` order.
JOINT_LIMITS: tuple[JointLimit, ...] = tuple(_limit_for(n) for n in JOINT_NAMES)
