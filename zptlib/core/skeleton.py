"""Skeletons as values: joints, parents, the bone map onto a source rig, the parts table and the
joint limits, in one :class:`Skeleton` per kind of character.

This module is the single home of these facts; everything else reads them from a
:class:`Skeleton` (a :class:`~zptlib.core.character.Character` carries its own). :data:`HUMAN` is the
kit's human skeleton, described below; adding another kind of character (a quadruped) means
writing one more table and one more :class:`Skeleton`, nothing else.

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

Quadruped
---------
:data:`QUADRUPED` (``"quadruped"``) is the rig of four-legged animals, in the quadruped canonical
frame (y up, the animal facing +z with its spine along z, x = the animal's left; rest pose standing
with the legs straight down, rest orientations the identity). 24 joints: pelvis (root), a spine
chain ``spine_1`` .. ``spine_3`` (``spine_3`` above the shoulders), ``neck_1``, ``neck_2``, ``head``,
``jaw``, a tail chain ``tail_1`` .. ``tail_4`` on the pelvis, and per leg upper / lower / foot
(``front_upper.L``, ``front_lower.L``, ``front_foot.L``, ``back_upper.L`` ... on ``spine_3`` and the
pelvis): the upper joint is the shoulder (hip), the lower one the elbow (stifle), the foot one the
carpus (hock). There are no separate scapula / hip-bone joints: a straight-legged rest pose has
the upper joint where the limb leaves the trunk, and a joint between it and the spine would be a
second, nearly coincident pivot that only splits the shoulder's range in two. K = 17 parts: head
(jaw included), neck, front torso (``spine_2``, ``spine_3``), back torso (pelvis, ``spine_1``),
tail, and per leg upper, lower, foot. Limits are set by hand (leg ranges from canine goniometry,
see ``_QUAD_LIMITS_LEFT``), written for the left side and mirrored as above. ``bone_map`` is empty.

Creature
--------
:data:`CREATURE` (``"creature"``, issue (W)) is the rig of two-legged animals with a tail (raptors,
tyrannosaurs, hadrosaurs, ground birds, kangaroos, two-legged dragons), in the quadruped canonical
frame. It has the quadruped's 24 joints, hierarchy and 17 parts under the same names, read as a
creature's: the ``front_*`` limbs are the **arms** (shoulder, elbow, wrist, hanging from
``spine_3``, the chest), the ``back_*`` limbs the **digitigrade legs** (hip, knee, ankle: thigh,
shin, and the metatarsus with the toes), the spine rises from the hips to the shoulders, and a
folded wing is skinned to its arm. One topology for both animal rigs means one name map for both
(``zptlib.io.rig_parts``), and lets a creature module start from the quadruped one. The rest pose
is the creature standing: legs bent as a bird's (knee forward, ankle back), arms hanging forward,
tail held out behind; rest orientations are the identity. Its limits (``_CREATURE_LIMITS_LEFT``)
differ from the quadruped's where the body plan does: a pelvis that pitches the whole body (a
crouch, a rearing roar), a freer neck and tail, arms that reach, a jaw that opens wide, and knees
and ankles measured from their bent rest.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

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

# ---------------------------------------------------------------------------------------------
# Parts table
# ---------------------------------------------------------------------------------------------

_PART_NAMES: tuple[str, ...] = (
    "head", "neck", "chest", "abdomen", "pelvis",
    "upperarm.L", "forearm.L", "hand.L", "thigh.L", "shin.L", "foot.L",
    "upperarm.R", "forearm.R", "hand.R", "thigh.R", "shin.R", "foot.R",
)  # fmt: skip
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


def _limit_for(name: str, left: dict[str, JointLimit] = _LIMITS_LEFT) -> JointLimit:
    """The limit of a joint from a table written for the left side (a ``.R`` joint mirrored)."""
    base, _, side = name.partition(".")
    lim = left[base]
    return _mirror(lim) if side == "R" else lim


# ---------------------------------------------------------------------------------------------
# The Skeleton value
# ---------------------------------------------------------------------------------------------


def _mirror_name(n: str) -> str:
    return n.replace(".L", ".X").replace(".R", ".L").replace(".X", ".R")


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A kind of character's rig: joints, parents, parts, limits and the map onto a source rig.

    Rest orientations are the identity in the canonical frame, so a pose is ``(J, 3)`` axis-angle
    local rotations in canonical axes.

    Attributes
    ----------
    name : registry name (``"human"``); stored with every saved character.
    joint_names : J joint names, parents before children.
    parent_names : J parent names (None for the root).
    part_names : K semantic part names.
    joint_part : part name of each joint.
    limits : J :class:`JointLimit`, one per joint.
    bone_map : joint name -> bones of the source rig it owns (Anny's for the human; the first
        bone's head is the joint position).
    """

    name: str
    joint_names: tuple[str, ...]
    parent_names: tuple[str | None, ...]
    part_names: tuple[str, ...]
    joint_part: tuple[str, ...]
    limits: tuple[JointLimit, ...]
    bone_map: dict[str, tuple[str, ...]] = field(default_factory=dict, repr=False)

    def __post_init__(self):
        J = len(self.joint_names)
        if not (len(self.parent_names) == len(self.joint_part) == len(self.limits) == J):
            raise ValueError(f"skeleton {self.name!r}: every per-joint table needs {J} rows")
        for j, p in enumerate(self.parent_names):
            if (p is None) != (j == 0) or (p is not None and self.joint_names.index(p) >= j):
                raise ValueError(
                    f"skeleton {self.name!r}: joint {self.joint_names[j]!r} must follow its parent"
                )
        unknown = set(self.joint_part) - set(self.part_names)
        if unknown:
            raise ValueError(f"skeleton {self.name!r}: joints map to unknown parts {sorted(unknown)}")

    # -- sizes and indices ----------------------------------------------------------------------

    @property
    def num_joints(self) -> int:
        """J."""
        return len(self.joint_names)

    @property
    def num_parts(self) -> int:
        """K."""
        return len(self.part_names)

    @functools.cached_property
    def parents(self) -> np.ndarray:
        """(J,) int64 parent index, -1 for the root."""
        return np.array(
            [-1 if p is None else self.joint_names.index(p) for p in self.parent_names], dtype=np.int64
        )

    @functools.cached_property
    def joint_to_part(self) -> np.ndarray:
        """(J,) int64 part index of each joint."""
        return np.array([self.part_names.index(p) for p in self.joint_part], dtype=np.int64)

    @functools.cached_property
    def mirror_joint(self) -> np.ndarray:
        """(J,) int64 index of the mirrored joint (left <-> right; itself on the midline)."""
        return np.array([self.joint_names.index(_mirror_name(n)) for n in self.joint_names], dtype=np.int64)

    @functools.cached_property
    def mirror_part(self) -> np.ndarray:
        """(K,) int64 index of the mirrored part (left <-> right)."""
        return np.array([self.part_names.index(_mirror_name(p)) for p in self.part_names], dtype=np.int64)

    @functools.cached_property
    def euler_mirror_sign(self) -> np.ndarray:
        """(J, 3) float64 sign of each Euler angle (in the joint's ``seq`` order) of the right side's
        anatomical convention: limits and clips are written for the left side, and the mirror
        through x = 0 (:func:`_mirror`) negates a right joint's y- and z-angles."""
        sign = np.ones((self.num_joints, 3))
        for j, (name, lim) in enumerate(zip(self.joint_names, self.limits)):
            if name.endswith(".R"):
                sign[j] = [1.0 if a == "X" else -1.0 for a in lim.seq]
        return sign

    def joint_index(self, name: str) -> int:
        """Index of a joint by name, with a clear error for unknown names."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(
                f"unknown joint {name!r}; joints of {self.name!r} are {self.joint_names}"
            ) from None

    def part_index(self, name: str) -> int:
        """Index of a part by name, with a clear error for unknown names."""
        try:
            return self.part_names.index(name)
        except ValueError:
            raise ValueError(f"unknown part {name!r}; parts of {self.name!r} are {self.part_names}") from None

    # -- joint limits as arrays -----------------------------------------------------------------

    @functools.cached_property
    def limits_lo(self) -> np.ndarray:
        """(J, 3) float64 lower Euler bounds, degrees, in each joint's ``seq`` order."""
        return np.array([lim.lo for lim in self.limits], dtype=np.float64)

    @functools.cached_property
    def limits_hi(self) -> np.ndarray:
        """(J, 3) float64 upper Euler bounds, degrees."""
        return np.array([lim.hi for lim in self.limits], dtype=np.float64)

    @functools.cached_property
    def limits_neutral(self) -> np.ndarray:
        """(J, 3) float64 neutral (most likely) Euler angles, degrees."""
        return np.array([lim.neutral for lim in self.limits], dtype=np.float64)

    @property
    def limit_seqs(self) -> tuple[str, ...]:
        """The intrinsic Euler sequence of each joint."""
        return tuple(lim.seq for lim in self.limits)

    # -- labels ---------------------------------------------------------------------------------

    def part_labels_from_weights(self, weights: np.ndarray) -> np.ndarray:
        """Per-vertex part labels by the argmax of skinning weight summed per part.

        Summing the weights of the joints of one part first (clavicle + chest, say) keeps a vertex
        shared by two joints of the same part from being labelled by a third one.

        Parameters
        ----------
        weights : (V, J) float skinning weights over the joints.

        Returns
        -------
        (V,) int64 part labels in ``[0, K)``.
        """
        weights = np.asarray(weights)
        if weights.ndim != 2 or weights.shape[1] != self.num_joints:
            raise ValueError(f"weights must be (V, {self.num_joints}), got {weights.shape}")
        per_part = np.zeros((weights.shape[0], self.num_parts), dtype=np.float64)
        np.add.at(per_part.T, self.joint_to_part, weights.T)
        return per_part.argmax(axis=1).astype(np.int64)

    def bone_to_joint(self, bone_labels: list[str]) -> np.ndarray:
        """Map each bone of the source rig to the joint that owns it.

        Parameters
        ----------
        bone_labels : bone names of the source rig (``anny.Anny().bone_labels``, 104 of them).

        Returns
        -------
        (len(bone_labels),) int64 joint index per bone.
        """
        owner = {b: i for i, n in enumerate(self.joint_names) for b in self.bone_map.get(n, ())}
        missing = [b for b in bone_labels if b not in owner]
        if missing:
            raise ValueError(f"bones without a joint in the {self.name!r} skeleton table: {missing}")
        return np.array([owner[b] for b in bone_labels], dtype=np.int64)


#: The kit's human skeleton (21 joints on Anny's 104 bones, 17 parts, AAOS joint limits).
HUMAN = Skeleton(
    name="human",
    joint_names=tuple(j[0] for j in _JOINTS),
    parent_names=tuple(j[1] for j in _JOINTS),
    part_names=_PART_NAMES,
    joint_part=tuple(_JOINT_PART[j[0]] for j in _JOINTS),
    limits=tuple(_limit_for(j[0]) for j in _JOINTS),
    bone_map={n: b for n, _, b in _JOINTS},
)

# ---------------------------------------------------------------------------------------------
# The quadruped skeleton (see the module docstring's "Quadruped" section)
# ---------------------------------------------------------------------------------------------

# (joint name, parent joint name); parents before children.
_QUAD_JOINTS: list[tuple[str, str | None]] = [
    ("pelvis", None),
    ("spine_1", "pelvis"), ("spine_2", "spine_1"), ("spine_3", "spine_2"),
    ("neck_1", "spine_3"), ("neck_2", "neck_1"), ("head", "neck_2"), ("jaw", "head"),
    ("tail_1", "pelvis"), ("tail_2", "tail_1"), ("tail_3", "tail_2"), ("tail_4", "tail_3"),
]  # fmt: skip
for _end, _root in (("front", "spine_3"), ("back", "pelvis")):
    for _s in ("L", "R"):
        _QUAD_JOINTS += [
            (f"{_end}_upper.{_s}", _root),
            (f"{_end}_lower.{_s}", f"{_end}_upper.{_s}"),
            (f"{_end}_foot.{_s}", f"{_end}_lower.{_s}"),
        ]

_QUAD_PART_NAMES: tuple[str, ...] = (
    "head", "neck", "front_torso", "back_torso", "tail",
    "front_upper.L", "front_lower.L", "front_foot.L", "back_upper.L", "back_lower.L", "back_foot.L",
    "front_upper.R", "front_lower.R", "front_foot.R", "back_upper.R", "back_lower.R", "back_foot.R",
)  # fmt: skip
_QUAD_JOINT_PART = {
    "pelvis": "back_torso", "spine_1": "back_torso", "spine_2": "front_torso", "spine_3": "front_torso",
    "neck_1": "neck", "neck_2": "neck", "head": "head", "jaw": "head",
    "tail_1": "tail", "tail_2": "tail", "tail_3": "tail", "tail_4": "tail",
}  # fmt: skip
for _j, _p in _QUAD_JOINTS[12:]:
    _QUAD_JOINT_PART[_j] = _j  # each leg segment is its own part

# Sign conventions (canonical axes, left side; the spine, neck and head point +z, the tail -z,
# the legs -y). About x: +x bends a forward-pointing chain down (ventroflexion: head and neck
# lowered, back arched up), lifts a backward-pointing tail and swings a downward-pointing leg
# segment backwards. About y: +y turns a +z chain to the animal's left, a -z tail to its right.
# About z: +z swings a left leg outwards (abduction). So: shoulder / hip flexion (limb forward) =
# -x, elbow flexion = -x, carpus flexion = +x, stifle flexion = +x, tarsus (hock) flexion = -x.
#
# Ranges are set by hand, rounded to 5 degrees. The leg ranges start from canine goniometry
# (Jaegger, Marcellin-Little & Levine, "Reliability of goniometry in Labrador Retrievers", Am. J.
# Vet. Res. 63(7), 2002: joint angles shoulder 57-165, elbow 36-165, carpus 32-196, hip 50-162,
# stifle 42-162, tarsus 39-164 degrees, 180 = straight), re-expressed from our straight-legged
# rest pose (0 = straight) and widened a little for horses' and cats' ranges; the spine, neck,
# tail and jaw ranges are judgement. Straight legs are at or near the extension limit, so the
# rest pose (all zeros) is inside every box.
_QUAD_LIMITS_LEFT: dict[str, JointLimit] = {
    # Whole-body pitch / yaw / roll on top of the legs; small, as the human pelvis.
    "pelvis": JointLimit("XYZ", (-20, -30, -15), (20, 30, 15)),
    # Thoraco-lumbar spine: the back's flexion, extension and lateral bend split over three joints.
    "spine_1": JointLimit("XYZ", (-15, -20, -10), (20, 20, 10)),
    "spine_2": JointLimit("XYZ", (-15, -20, -10), (20, 20, 10)),
    "spine_3": JointLimit("XYZ", (-15, -20, -10), (20, 20, 10)),
    # Cervical spine: lowering (+x) and raising the neck, looking sideways, over two joints.
    "neck_1": JointLimit("XYZ", (-35, -40, -20), (45, 40, 20)),
    "neck_2": JointLimit("XYZ", (-35, -40, -20), (45, 40, 20)),
    # Atlanto-occipital nod and atlanto-axial roll.
    "head": JointLimit("XYZ", (-30, -20, -35), (45, 20, 35)),
    # Mouth opening (+x) from closed; a little sideways chewing play.
    "jaw": JointLimit("XYZ", (0, -5, -5), (40, 5, 5)),
    # Tail: lowered (-x) / raised (+x), wagged (y), a little roll; per joint, four joints.
    "tail_1": JointLimit("XYZ", (-35, -40, -10), (45, 40, 10)),
    "tail_2": JointLimit("XYZ", (-35, -40, -10), (45, 40, 10)),
    "tail_3": JointLimit("XYZ", (-35, -40, -10), (45, 40, 10)),
    "tail_4": JointLimit("XYZ", (-35, -40, -10), (45, 40, 10)),
    # Shoulder (scapula included): limb forward (-x) 90, back 60; abduction 30, adduction 15.
    "front_upper": JointLimit("XZY", (-90, -15, -25), (60, 30, 25)),
    # Elbow: flexion (forearm forward, -x) 0..140, a little axial play.
    "front_lower": JointLimit("XZY", (-140, -5, -20), (5, 5, 20)),
    # Carpus: flexion (paw back, +x) 0..145, hyperextension 15.
    "front_foot": JointLimit("XZY", (-15, -10, -10), (145, 10, 10)),
    # Hip: flexion (limb forward, -x) 90, extension 45; abduction 40, adduction 15.
    "back_upper": JointLimit("XZY", (-90, -15, -25), (45, 40, 25)),
    # Stifle: flexion (shin back, +x) 0..130.
    "back_lower": JointLimit("XZY", (-5, -5, -10), (130, 5, 10)),
    # Tarsus (hock): flexion (metatarsus forward, -x) 0..130, extension 10.
    "back_foot": JointLimit("XZY", (-130, -10, -10), (10, 10, 10)),
}


#: The quadruped skeleton (24 joints, 17 parts, hand-set limits); its characters come from a
#: generator outside ``zptlib``, so there is no source rig and ``bone_map`` is empty.
QUADRUPED = Skeleton(
    name="quadruped",
    joint_names=tuple(j[0] for j in _QUAD_JOINTS),
    parent_names=tuple(j[1] for j in _QUAD_JOINTS),
    part_names=_QUAD_PART_NAMES,
    joint_part=tuple(_QUAD_JOINT_PART[j[0]] for j in _QUAD_JOINTS),
    limits=tuple(_limit_for(j[0], _QUAD_LIMITS_LEFT) for j in _QUAD_JOINTS),
)

# ---------------------------------------------------------------------------------------------
# The creature skeleton (see the module docstring's "Creature" section)
# ---------------------------------------------------------------------------------------------

# Sign conventions as the quadruped's (canonical axes, left side). The arms hang from the chest
# pointing down and forward: -x swings an arm (or forearm, or hand) forward and up, +x back; +z
# swings a left arm outwards. The legs rest bent, thigh forward-down, shin back-down, metatarsus
# down: hip flexion (thigh forward) = -x, knee flexion (shin back) = +x, ankle flexion
# (metatarsus forward, the heel lifted) = -x. Ranges are judgement from bird and theropod
# reconstructions (a crouching bird folds its knee and ankle by about 100 degrees each from
# standing), rounded to 5 degrees; the rest pose (all zeros) is inside every box.
_CREATURE_LIMITS_LEFT: dict[str, JointLimit] = {
    # The whole body on the hips: a crouch pitches it forward, a roar rears it up.
    "pelvis": JointLimit("XYZ", (-35, -45, -20), (35, 45, 20)),
    "spine_1": JointLimit("XYZ", (-20, -20, -10), (25, 20, 10)),
    "spine_2": JointLimit("XYZ", (-20, -20, -10), (25, 20, 10)),
    "spine_3": JointLimit("XYZ", (-20, -20, -10), (25, 20, 10)),
    # A bird's or a theropod's neck is its most mobile chain.
    "neck_1": JointLimit("XYZ", (-50, -50, -20), (55, 50, 20)),
    "neck_2": JointLimit("XYZ", (-50, -50, -20), (55, 50, 20)),
    "head": JointLimit("XYZ", (-45, -30, -35), (50, 30, 35)),
    # Roars and bites open the mouth wide.
    "jaw": JointLimit("XYZ", (0, -5, -5), (55, 5, 5)),
    # A long balancing tail: lowered / raised, swung, a little roll, per joint.
    "tail_1": JointLimit("XYZ", (-35, -45, -15), (40, 45, 15)),
    "tail_2": JointLimit("XYZ", (-35, -45, -15), (40, 45, 15)),
    "tail_3": JointLimit("XYZ", (-35, -45, -15), (40, 45, 15)),
    "tail_4": JointLimit("XYZ", (-35, -45, -15), (40, 45, 15)),
    # Shoulder: the arm forward / up (-x) 100, back 70; outwards 60, inwards 20.
    "front_upper": JointLimit("XZY", (-100, -20, -40), (70, 60, 40)),
    # Elbow: flexion (forearm forward and up, -x) 0..130 from hanging.
    "front_lower": JointLimit("XZY", (-130, -10, -30), (10, 10, 30)),
    # Wrist / hand (and a folded wing's hand): flexion both ways.
    "front_foot": JointLimit("XZY", (-60, -20, -20), (80, 20, 20)),
    # Hip: thigh forward (-x) 100, back 60; abduction 40, adduction 15.
    "back_upper": JointLimit("XZY", (-100, -15, -30), (60, 40, 30)),
    # Knee: folds (+x) 110 beyond its bent rest, opens 40 towards straight.
    "back_lower": JointLimit("XZY", (-40, -5, -10), (110, 5, 10)),
    # Ankle: the metatarsus forward (-x) 110 (a crouch), back 50 (push-off).
    "back_foot": JointLimit("XZY", (-110, -10, -10), (50, 10, 10)),
}

#: The creature skeleton: the quadruped's 24 joints and 17 parts read as a two-legged creature's
#: (arms on ``spine_3``, digitigrade legs on the pelvis), its own limits; ``bone_map`` is empty.
CREATURE = Skeleton(
    name="creature",
    joint_names=tuple(j[0] for j in _QUAD_JOINTS),
    parent_names=tuple(j[1] for j in _QUAD_JOINTS),
    part_names=_QUAD_PART_NAMES,
    joint_part=tuple(_QUAD_JOINT_PART[j[0]] for j in _QUAD_JOINTS),
    limits=tuple(_limit_for(j[0], _CREATURE_LIMITS_LEFT) for j in _QUAD_JOINTS),
)

#: Every skeleton by name (what a saved character's ``skeleton`` field refers to).
SKELETONS: dict[str, Skeleton] = {HUMAN.name: HUMAN, QUADRUPED.name: QUADRUPED, CREATURE.name: CREATURE}


def get(name: str) -> Skeleton:
    """The registered :class:`Skeleton` of a name, with a clear error for unknown ones."""
    try:
        return SKELETONS[name]
    except KeyError:
        raise ValueError(f"unknown skeleton {name!r}; known: {sorted(SKELETONS)}") from None


# ---------------------------------------------------------------------------------------------
# Joint names of other rigs
# ---------------------------------------------------------------------------------------------
# "Left" in these rigs is the character's left, which is our ".L" side (+X in the canonical
# frame). A name mapped to None is a joint of that rig with no counterpart among ours (fingers,
# toes, end joints, and joints that sit on top of another joint so that the bone between them
# has no length); it is known, so it is dropped instead of being reported as unknown.


def _sided(table: dict[str, str | None]) -> dict[str, str | None]:
    # The rigs' tables, written once for the left side, plus their mirror image.
    out: dict[str, str | None] = {}
    for k, v in table.items():
        out[k] = v
        if "Left" in k or (k[0] == "L" and k[1].isupper()):  # LeftArm, LHipJoint; not LowerBack
            rk = k.replace("Left", "Right") if "Left" in k else "R" + k[1:]
            out[rk] = None if v is None else v.replace(".L", ".R")
    return out


_MIXAMO_DIGITS = ("Thumb", "Index", "Middle", "Ring", "Pinky")
_MIXAMO: dict[str, str | None] = {
    "Hips": "pelvis", "Spine": "spine_lower", "Spine1": "spine_upper", "Spine2": None,
    "Neck": "neck", "Head": "head", "HeadTop_End": None,
    "LeftShoulder": "clavicle.L", "LeftArm": "upperarm.L", "LeftForeArm": "lowerarm.L",
    "LeftHand": "wrist.L", "LeftUpLeg": "upperleg.L", "LeftLeg": "lowerleg.L", "LeftFoot": "foot.L",
    "LeftToeBase": None, "LeftToe_End": None,
    "LeftEye": None,
}  # fmt: skip
_MIXAMO.update({f"LeftHand{d}{i}": None for d in _MIXAMO_DIGITS for i in range(1, 5)})

# The CMU mocap database as converted to BVH (cgspeed / Hahne): LowerBack sits on Hips, Neck on
# Spine1, LeftShoulder on Spine1 and LHipJoint on Hips, so they are dropped.
_CMU: dict[str, str | None] = {
    "Hips": "pelvis", "LowerBack": None, "Spine": "spine_lower", "Spine1": "spine_upper",
    "Neck": None, "Neck1": "neck", "Head": "head",
    "LeftShoulder": None, "LeftArm": "upperarm.L", "LeftForeArm": "lowerarm.L", "LeftHand": "wrist.L",
    "LeftFingerBase": None, "LeftHandIndex1": None, "LThumb": None,
    "LHipJoint": None, "LeftUpLeg": "upperleg.L", "LeftLeg": "lowerleg.L", "LeftFoot": "foot.L",
    "LeftToeBase": None,
}  # fmt: skip

#: Joint names of common rigs -> our joint names (None: a joint of that rig that has no
#: counterpart here and is dropped). Mixamo names are accepted with or without their
#: ``mixamorig:`` prefix (also ``mixamorig1:`` ..., as Mixamo numbers the rigs of a scene).
JOINT_NAME_MAPS: dict[str, dict[str, str | None]] = {
    "mixamo": _sided(_MIXAMO),
    "cmu": _sided(_CMU),
}


def _strip_mixamo_prefix(name: str) -> str | None:
    """``mixamorig:Hips`` / ``mixamorig12_Hips`` -> ``Hips``; None when there is no such prefix."""
    if not name.startswith("mixamorig"):
        return None
    rest = name[len("mixamorig") :].lstrip("0123456789")
    return rest[1:] if rest[:1] in (":", "_") and len(rest) > 1 else None


def _map_key(rig: str, name: str) -> str:
    if rig == "mixamo":
        stripped = _strip_mixamo_prefix(name)
        return name if stripped is None else stripped
    return name


@dataclass(frozen=True)
class JointNameMatch:
    """A user's joint names resolved onto a skeleton by :func:`resolve_joint_names`.

    Attributes
    ----------
    source_index : (K,) int64 position in the user's list of each matched joint.
    joint_index : (K,) int64 index of that joint in the skeleton, ascending (parents first).
    ignored : the user's names that the map knows but that have no joint here (dropped).
    rig : the map used (``"human"`` when the names were the skeleton's own).
    """

    source_index: np.ndarray
    joint_index: np.ndarray
    ignored: tuple[str, ...]
    rig: str

    def joint_names(self, skeleton: Skeleton | None = None) -> tuple[str, ...]:
        """The matched joints' names in the skeleton (default :data:`HUMAN`), in ``joint_index`` order."""
        skel = skeleton if skeleton is not None else HUMAN
        return tuple(skel.joint_names[j] for j in self.joint_index)


def detect_rig(names) -> str:
    """The rig whose names these are: ``"human"`` (ours), or a key of :data:`JOINT_NAME_MAPS`.

    A ``mixamorig:`` prefix means Mixamo; otherwise the one map that knows every name (when two
    do and resolve them differently -- Mixamo and CMU share most names -- it is an error: pass
    the map explicitly).

    Raises
    ------
    ValueError
        When no map knows all the names, or the names are ambiguous.
    """
    names = [str(n) for n in names]
    if names and all(n in HUMAN.joint_names for n in names):
        return "human"
    if any(_strip_mixamo_prefix(n) is not None for n in names):
        return "mixamo"
    fits = [r for r, m in JOINT_NAME_MAPS.items() if all(_map_key(r, n) in m for n in names)]
    if not fits:
        unknown = {r: [n for n in names if _map_key(r, n) not in m] for r, m in JOINT_NAME_MAPS.items()}
        raise ValueError(f"no known rig has all these joint names; unknown names per rig: {unknown}")
    resolved = {r: tuple(JOINT_NAME_MAPS[r][_map_key(r, n)] for n in names) for r in fits}
    if len(set(resolved.values())) > 1:
        raise ValueError(f"joint names fit several rigs {fits} that read them differently; pass name_map")
    return fits[0]


def resolve_joint_names(
    names, name_map=None, *, skeleton: Skeleton | None = None, required=("pelvis",)
) -> JointNameMatch:
    """Match a user's joint names to a skeleton's joints, through a rig's name map.

    Parameters
    ----------
    names : J' joint names of the user's skeleton.
    name_map : None (the names are the skeleton's own), ``"auto"`` (:func:`detect_rig`), a key of
        :data:`JOINT_NAME_MAPS` (``"mixamo"``, ``"cmu"``), or a dict ``user name -> our name or
        None`` (None drops the joint).
    skeleton : the target skeleton (default :data:`HUMAN`).
    required : joints (ours) that must be among the matched ones.

    Returns
    -------
    :class:`JointNameMatch`.

    Raises
    ------
    ValueError
        Naming every unknown, duplicated or missing joint at once.
    """
    skel = skeleton if skeleton is not None else HUMAN
    names = [str(n) for n in names]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"duplicate joint names: {dup}")
    if isinstance(name_map, str) and name_map == "auto":
        name_map = detect_rig(names)
    if name_map is None or name_map == "human":
        rig, table, key = "human", {n: n for n in skel.joint_names}, str
    elif isinstance(name_map, str):
        if name_map not in JOINT_NAME_MAPS:
            raise ValueError(f"unknown name map {name_map!r}; known: {sorted(JOINT_NAME_MAPS)}")
        rig, table = name_map, JOINT_NAME_MAPS[name_map]
        key = functools.partial(_map_key, rig)
    elif isinstance(name_map, dict):
        rig, table, key = "custom", dict(name_map), str
    else:
        raise ValueError(f"name_map must be None, a rig name or a dict, got {type(name_map).__name__}")
    unknown = [n for n in names if key(n) not in table]
    if unknown:
        raise ValueError(f"unknown joint names for the {rig!r} map: {unknown}; known: {sorted(table)}")
    bad_target = sorted({v for v in table.values() if v is not None and v not in skel.joint_names})
    if bad_target:
        raise ValueError(f"name map targets joints that {skel.name!r} does not have: {bad_target}")
    ours = [table[key(n)] for n in names]
    clash = {
        o: [n for n, p in zip(names, ours) if p == o] for o in ours if o is not None and ours.count(o) > 1
    }
    if clash:
        raise ValueError(f"several names map to the same joint: {clash}")
    missing = [r for r in required if r not in ours]
    if missing:
        raise ValueError(f"required joints missing: {missing} (given names: {names})")
    pairs = sorted((skel.joint_names.index(o), i) for i, o in enumerate(ours) if o is not None)
    return JointNameMatch(
        source_index=np.array([i for _, i in pairs], dtype=np.int64),
        joint_index=np.array([j for j, _ in pairs], dtype=np.int64),
        ignored=tuple(n for n, o in zip(names, ours) if o is None),
        rig=rig,
    )


@dataclass
class Joints:
    """Joint positions of any biped skeleton: a pose source for :func:`transfer`.

    Attributes
    ----------
    positions : (J, 3) or (T, J, 3) float joint positions, in the canonical frame's axes (Y up,
        facing +Z); any scale and proportions (only bone directions are used).
    names : J joint names, ours (:data:`zptlib.core.skeleton.HUMAN`) or mapped by ``name_map``.
    name_map : their joint name -> ours, or the name of a map in
        :data:`zptlib.core.skeleton.JOINT_NAME_MAPS` (``"mixamo"``, ``"cmu"``); None for our names.
    fps : frames per second of a clip.
    rest : optional (J, 3) the source skeleton's own rest pose (a rig's bind pose, BVH offsets),
        same names and axes. Given, every bone is turned as the source turns it **from its own
        rest** (:func:`zptlib.fitting.pose_fit.rest_relative_rotations`): the source's rest gives the
        target's rest exactly, an A-pose source drives a T-pose target, the root turns freely.
        Without it, absolute bone directions are matched through the pose prior.
    rotations : optional (J, 3, 3) or (T, J, 3, 3), with ``rest``: each joint's world rotation
        relative to its own rest (a rig's joints, :func:`zptlib.io.rig_motion.rig_joints`), canonical
        axes. Given, our joints take the rig's rotations, twists included, instead of the ones
        the bone directions imply; positions still give the root's motion.
    rotation_names : the joints of ``rotations`` when they are not ``names`` (a rig's joint that sits
        on another, a torso on the hips, has a turn but no bone of its own to give a position).
    """

    positions: np.ndarray
    names: tuple[str, ...]
    name_map: dict[str, str] | str | None = None
    fps: float = 30.0
    rest: np.ndarray | None = None
    rotations: np.ndarray | None = None
    rotation_names: tuple[str, ...] | None = None
