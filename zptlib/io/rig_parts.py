"""A real rig's bones read as the kit's joints and parts, from their names and hierarchy.

Game and avatar rigs name their bones in many ways: Mixamo (``mixamorig:LeftUpLeg``), Unreal and
Mesh2Motion (``thigh_l``, ``calf_l``, ``spine_01``), VRM / VRoid (``J_Bip_L_UpperLeg``, or its
``humanoid`` table), Rigify (``DEF-thigh.L``), Mesh2Motion's animals (``Front_Leg_Upper_L``,
``Tail_Mid``) and plain ``Hips`` / ``Spine`` / ``LeftUpLeg``. :func:`classify_bone` reads a name
by its words (camelCase and ``_ . - :`` split, the side from ``l`` / ``left`` / ``r`` / ``right``)
into a *kind* (``"upperleg"``, ``"spine"``, ``"tail"``...) and a side; :func:`map_rig` turns the
kinds of a whole hierarchy into our joints (one rig bone per joint of ours, for a pose source) and
our parts (every bone, for part labels):

- a bone no rule knows (a skirt, a weapon, a breast bone) takes the part of its nearest known
  ancestor, the rule of a skinning artist: it moves with what it hangs from;
- a spine chain of n bones between the pelvis and the neck: its first bone is our ``spine_lower``
  and its last our ``spine_upper`` (where neck and clavicles hang); the lower half is abdomen, the
  upper half chest;
- on a creature (a two-legged dinosaur, a dragon) in the human table, front legs are arms and back
  legs are legs; a tail is part of the pelvis;
- in the quadruped table (:data:`zptlib.core.skeleton.QUADRUPED`) legs are front / back, upper / lower /
  foot (shoulder and hip bones with the upper leg, ankle and toes with the foot), the spine's lower
  half is the back torso and its upper half the front torso, the jaw is the head's.

Per-vertex labels are the argmax of the skinning weight summed per part
(:meth:`zptlib.core.skeleton.Skeleton.part_labels_from_weights`, the kit's rule for its own rigs).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from zptlib.core.skeleton import CREATURE, HUMAN, QUADRUPED, Skeleton

__all__ = [
    "BoneKind",
    "RigMap",
    "classify_bone",
    "map_rig",
    "coincident_bones",
    "COARSE_PARTS",
    "coarse_labels",
]

_SIDE_L, _SIDE_R = {"l", "left"}, {"r", "right"}
_PREFIXES = ("mixamorig", "def", "org", "mch", "bip", "bip01", "j", "c", "armature", "rig", "bone", "b")
_HAND = (
    "thumb",
    "index",
    "middle",
    "ring",
    "pinky",
    "little",
    "finger",
    "metacarpal",
    "palm",
    "hand",
    "wrist",
)
_HEAD = ("head", "jaw", "eye", "ear", "nose", "chin", "hair", "face", "tongue", "teeth", "brow", "mouth",
         "lip", "cheek", "horn", "beak", "skull", "snout", "muzzle")  # fmt: skip
_SPINE = (
    "spine",
    "chest",
    "torso",
    "abdomen",
    "belly",
    "stomach",
    "waist",
    "back",
    "breastbone",
    "ribcage",
    "body",
)


@dataclass(frozen=True)
class BoneKind:
    """What a bone name says: ``kind`` (None: unknown), ``side`` (``"L"``, ``"R"`` or None),
    ``front`` (True / False for an animal's front or back leg, None otherwise)."""

    kind: str | None
    side: str | None
    front: bool | None = None


def _words(name: str) -> list[str]:
    s = re.sub(r"([a-z0-9])([A-Z])", r"\1 \2", name)
    s = re.sub(r"([A-Z]+)([A-Z][a-z])", r"\1 \2", s)
    return [w for w in re.split(r"[^a-z0-9]+", s.lower()) if w]


def classify_bone(name: str) -> BoneKind:
    """Read one bone name (see the module docstring).

    Parameters
    ----------
    name : a joint node's name.

    Returns
    -------
    :class:`BoneKind`.
    """
    if ":" in name:
        name = name.split(":", 1)[1]
    words = _words(name)
    side = "L" if _SIDE_L & set(words) else "R" if _SIDE_R & set(words) else None
    if side is None and words and words[0] in ("l", "r") and len(words) > 1:
        side = words[0].upper()
    core = [w for w in words if w not in _SIDE_L | _SIDE_R and not w.isdigit()]
    while len(core) > 1 and core[0] in _PREFIXES:
        core = core[1:]
    # LHipJoint / LThumb: a side glued to the word.
    if side is None and core and re.fullmatch(r"[lr][a-z]{3,}", core[0]) and core[0][1:] in (
        "hipjoint", "thumb", "hand", "arm", "leg", "foot", "shoulder", "upleg", "forearm", "toe",
    ):  # fmt: skip
        side, core[0] = core[0][0].upper(), core[0][1:]
    j = "".join(core)
    front = True if "front" in core or "fore" in core and "arm" not in core else None
    if "back" in core and ("leg" in j or "foot" in j or "paw" in j):
        front = False
    if "rear" in core or "hind" in core:
        front = False
    legish = any(
        k in j for k in ("leg", "thigh", "calf", "shin", "knee", "ankle", "foot", "paw", "hoof", "toe")
    )

    def k(kind: str) -> BoneKind:
        return BoneKind(kind, side, front if kind in ("upperleg", "lowerleg", "foot") else None)

    if "tail" in j:
        return BoneKind("tail", side)
    if any(w in j for w in ("wing",)):
        return k("wing")
    if side is not None or front is not None:
        if front is not None and legish:
            if any(w in j for w in ("foot", "ankle", "toe", "tip", "paw", "hoof", "ball")):
                return k("foot")
            if any(w in j for w in ("lower", "calf", "shin", "knee", "fore")) and "upper" not in j:
                return k("lowerleg")
            return k("upperleg")  # upper, shoulder, pelvis, hip, thigh
        if any(w in j for w in _HAND):
            return k("wrist")
        if any(w in j for w in ("forearm", "lowerarm", "elbow")):
            return k("lowerarm")
        if any(w in j for w in ("upperarm", "uparm", "bicep")):
            return k("upperarm")
        if "arm" in j:
            return k("arm")  # a generic chain (arm_1, arm_2, arm_3): read by its order in map_rig
        if any(w in j for w in ("clavicle", "collar", "shoulder", "scapula")):
            return k("clavicle")
        if any(w in j for w in ("toe", "ball", "foot", "ankle", "heel")):
            return k("foot")
        if any(w in j for w in ("upleg", "upperleg", "thigh", "hip", "femur")):
            return k("upperleg")
        if any(w in j for w in ("calf", "shin", "lowerleg", "knee")):
            return k("lowerleg")
        if "leg" in j:
            return k("leg")
        if any(w in j for w in _HEAD):
            return k("head")
        return BoneKind(None, side)
    if "neck" in j:
        return BoneKind("neck", None)
    if any(w in j for w in _HEAD):
        return BoneKind("head", None)
    if "upperchest" in j or "chest" in j:
        return BoneKind("spine", None)
    if any(w in j for w in ("hips", "pelvis", "hip")):
        return BoneKind("pelvis", None)
    if any(w in j for w in _SPINE):
        return BoneKind("spine", None)
    return BoneKind(None, None)


@dataclass(frozen=True)
class RigMap:
    """A rig's bones read onto one of the kit's skeletons.

    Attributes
    ----------
    skeleton : the skeleton read onto (:data:`~zptlib.core.skeleton.HUMAN` or ``QUADRUPED``).
    joint : (J,) our joint name of each rig bone, or None (one rig bone per joint of ours).
    part : (J,) int64 our part of each rig bone (every bone has one).
    inherited : names of the bones whose part came from an ancestor (no rule knew them).
    """

    skeleton: Skeleton
    joint: tuple[str | None, ...]
    part: np.ndarray
    inherited: tuple[str, ...]

    def name_map(self, names) -> dict[str, str | None]:
        """``rig name -> our joint or None``, for :class:`zptlib.pipeline.transfer.Joints`."""
        return dict(zip(names, self.joint))

    def joint_weights(self, weights: np.ndarray, parents) -> np.ndarray:
        """The rig's skinning weights summed onto our joints: every bone's weight goes to its own joint
        of ours, or to its nearest ancestor's (our root when none of them has one).

        Parameters
        ----------
        weights : (V, J) float skinning weights over the rig's bones; parents : (J,) int parent bones.

        Returns
        -------
        (V, K) float64, ``K`` the joints of :attr:`skeleton`; rows keep their sums.
        """
        names = list(self.skeleton.joint_names)
        parents = np.asarray(parents, dtype=np.int64)
        target = np.zeros(len(self.joint), dtype=np.int64)
        for b in range(len(self.joint)):
            a = b
            while a >= 0 and self.joint[a] is None:
                a = int(parents[a])
            target[b] = names.index(self.joint[a]) if a >= 0 else 0
        w = np.asarray(weights, dtype=np.float64)
        out = np.zeros((len(w), len(names)))
        np.add.at(out.T, target, w.T)
        return out

    def sides_from_geometry(self, rest_positions, to_canonical) -> tuple[RigMap, bool]:
        """This map with left and right swapped when the rig's bones sit on the other side.

        Some exports name a rig's sides from the viewer (a ``L`` bone on the character's right). With
        the character facing +Z and up +Y in the canonical frame, its left is +X: when the bones read
        as left sit at negative X on average and those read as right at positive X, more than 1 % of
        the rig's extent apart, the names are the viewer's and every side is swapped (joints and parts),
        so the map's left is the character's left.

        Parameters
        ----------
        rest_positions : (J, 3) the bones' rest positions in the file's frame.
        to_canonical : (3, 3) rotation from the file's frame to the canonical one.

        Returns
        -------
        ``(map, swapped)``.
        """
        x = (np.asarray(rest_positions, dtype=np.float64) @ np.asarray(to_canonical, dtype=np.float64).T)[
            :, 0
        ]
        parts = self.skeleton.part_names
        side = np.array([_name_side(j if j is not None else parts[p]) for j, p in zip(self.joint, self.part)])
        left, right = x[side == "L"], x[side == "R"]
        extent = float(np.ptp(x)) if len(x) else 0.0
        if not (len(left) and len(right)) or not (
            left.mean() < -0.01 * extent and right.mean() > 0.01 * extent
        ):
            return self, False
        swap_part = np.array([parts.index(_other_side(n)) if _other_side(n) in parts else i
                              for i, n in enumerate(parts)], dtype=np.int64)  # fmt: skip
        joints = tuple(None if j is None else _other_side(j) for j in self.joint)
        return RigMap(self.skeleton, joints, swap_part[self.part], self.inherited), True

    def labels(self, weights: np.ndarray) -> np.ndarray:
        """(V,) int64 part labels from (V, J) skinning weights over the rig's bones."""
        w = np.asarray(weights, dtype=np.float64)
        per_part = np.zeros((len(w), self.skeleton.num_parts))
        np.add.at(per_part.T, self.part, w.T)
        return per_part.argmax(axis=1).astype(np.int64)


def _depth_order(parents: np.ndarray) -> np.ndarray:
    depth = np.zeros(len(parents), dtype=np.int64)
    for i in range(len(parents)):
        p, d = parents[i], 0
        while p >= 0:
            p, d = parents[p], d + 1
        depth[i] = d
    return depth


def _name_side(name: str) -> str | None:
    """``"L"`` / ``"R"`` for our ``<name>.L`` / ``<name>.R`` joints and parts, else None."""
    return name[-1] if name.endswith((".L", ".R")) else None


def _other_side(name: str) -> str:
    side = _name_side(name)
    return name if side is None else name[:-1] + ("R" if side == "L" else "L")


def map_rig(
    names, parents, *, skeleton: Skeleton = HUMAN, humanoid: dict[str, str] | None = None, weights=None
) -> RigMap:
    """Read a rig's bones onto our joints and parts.

    Parameters
    ----------
    names : (J,) bone names; parents : (J,) int64 parent bone (-1 for a root), parents first or not.
    skeleton : :data:`~zptlib.core.skeleton.HUMAN` or :data:`~zptlib.core.skeleton.QUADRUPED`.
    humanoid : optional ``bone name -> VRM humanoid bone`` (``hips``, ``leftUpperLeg``...): a VRM
        file's own table, which then wins over the names.
    weights : optional (V, J) skinning weights: where several bones claim one joint of ours (IK,
        FK and deform copies of an arm; a control bone named ``HEAD``), the one that deforms the
        mesh most is taken.

    Returns
    -------
    :class:`RigMap`.
    """
    names = [str(n) for n in names]
    parents = np.asarray(parents, dtype=np.int64)
    mass = np.zeros(len(names)) if weights is None else np.asarray(weights, dtype=np.float64).sum(axis=0)
    kinds = []
    for n in names:
        if humanoid and n in humanoid:
            kinds.append(classify_bone(humanoid[n]))
        else:
            kinds.append(classify_bone(n))
    # A creature's rig is read as a quadruped's: its arms are the front limbs (one topology).
    quad = skeleton.name in _ANIMALS
    depth = _depth_order(parents)
    # Generic limb bones (``arm_joint_L_1`` .. ``_3``, ``r-leg`` under ``r-thigh``): the next segment
    # after the limb's bones above them (upper, lower, end).
    seqs = {"arm": ("upperarm", "lowerarm", "wrist"), "leg": ("upperleg", "lowerleg", "foot")}
    for i in np.argsort(depth, kind="stable"):
        kd = kinds[i]
        if kd.kind not in seqs:
            continue
        seq, n, p = seqs[kd.kind], 0, parents[i]
        while p >= 0:
            if kinds[p].side == kd.side and kinds[p].kind in seq:
                n = max(n, seq.index(kinds[p].kind) + 1)
            p = parents[p]
        kinds[i] = BoneKind(seq[min(n, 2)], kd.side, kd.front)
    if skeleton.name == CREATURE.name:
        kinds = _wings_as_arms(kinds, parents, depth)
    spine = sorted((i for i, kd in enumerate(kinds) if kd.kind == "spine"), key=lambda i: depth[i])
    if not quad:
        # A spine chain that goes on above the bone the arms hang from (Rigify's spine.004 ..
        # .006) is neck and then head there, when no bone is named so.
        arm_roots = {int(parents[i]) for i, kd in enumerate(kinds) if kd.kind in ("clavicle", "upperarm")}
        top = [i for i in spine if i in arm_roots]
        if top and not any(kd.kind in ("neck", "head") for kd in kinds):
            above = [i for i in spine if depth[i] > max(depth[t] for t in top)]
            for k, i in enumerate(above):
                kinds[i] = BoneKind("head" if k == len(above) - 1 and k > 0 else "neck", None)
            spine = [i for i in spine if i not in above]
    pelvis = sorted((i for i, kd in enumerate(kinds) if kd.kind == "pelvis"), key=lambda i: depth[i])
    if not pelvis:
        # No hips bone: the bone the legs hang from, else the root of the spine chain.
        legs = [i for i, kd in enumerate(kinds) if kd.kind == "upperleg" and kd.front is not True]
        hang = sorted({int(parents[i]) for i in legs if parents[i] >= 0}, key=lambda i: depth[i])
        if hang:
            pelvis = hang[:1]
            spine = [i for i in spine if i != hang[0]]
        elif len(spine) > 2:
            pelvis, spine = spine[:1], spine[1:]
    part_of: dict[int, str] = {}
    joint_of: dict[int, str] = {}

    def side_name(base: str, kd: BoneKind) -> str:
        return f"{base}.{kd.side or 'L'}"

    for rank, i in enumerate(spine):
        upper = rank >= len(spine) / 2
        if quad:
            part_of[i] = "front_torso" if upper else "back_torso"
        else:
            part_of[i] = "chest" if upper else "abdomen"
    if not quad:
        if spine:
            joint_of[spine[0]] = "spine_lower"
            if len(spine) > 1:
                joint_of[spine[-1]] = "spine_upper"
    else:
        for rank, i in enumerate(spine[:3]):
            joint_of[i] = f"spine_{rank + 1}"
    for rank, i in enumerate(pelvis):
        part_of[i] = "back_torso" if quad else "pelvis"
        if rank == 0:
            joint_of[i] = "pelvis"
    chains: dict[tuple, list[int]] = {}
    for i, kd in enumerate(kinds):
        if kd.kind in (None, "spine", "pelvis"):
            continue
        if quad:
            if kd.kind in ("upperleg", "lowerleg", "foot", "upperarm", "lowerarm", "wrist", "clavicle"):
                front = (
                    kd.front
                    if kd.front is not None
                    else kd.kind in ("upperarm", "lowerarm", "wrist", "clavicle")
                )
                seg = {"upperleg": "upper", "lowerleg": "lower", "foot": "foot", "upperarm": "upper",
                       "clavicle": "upper", "lowerarm": "lower", "wrist": "foot"}[kd.kind]  # fmt: skip
                part_of[i] = side_name(f"{'front' if front else 'back'}_{seg}", kd)
            elif kd.kind in ("head", "neck", "tail"):
                part_of[i] = kd.kind
            elif kd.kind == "wing":
                part_of[i] = "front_torso"
        else:
            kind = kd.kind
            if kd.front is True:  # a creature's front legs are its arms
                kind = {"upperleg": "upperarm", "lowerleg": "lowerarm", "foot": "wrist"}.get(kind, kind)
            part = {
                "upperarm": "upperarm", "lowerarm": "forearm", "wrist": "hand", "clavicle": "chest",
                "upperleg": "thigh", "lowerleg": "shin", "foot": "foot",
            }.get(kind)  # fmt: skip
            if part is not None:
                part_of[i] = part if part == "chest" else side_name(part, kd)
                jn = {"upperarm": "upperarm", "lowerarm": "lowerarm", "wrist": "wrist", "clavicle": "clavicle",
                      "upperleg": "upperleg", "lowerleg": "lowerleg", "foot": "foot"}[kind]  # fmt: skip
                chains.setdefault((jn, kd.side or "L"), []).append(i)
            elif kind in ("head", "neck"):
                part_of[i] = kind
                chains.setdefault((kind, None), []).append(i)
            elif kind == "tail":
                part_of[i] = "pelvis"
            elif kind == "wing":
                part_of[i] = "chest"

    # One rig bone per joint of ours: the shallowest of each chain (twist and finger bones dropped).
    def pick(members):
        # A bone that deforms the mesh first (control bones do not), then the shallowest.
        return min(
            members, key=lambda i: (mass[i] <= 0 if weights is not None else False, depth[i], -mass[i])
        )

    if not quad:
        for (jn, side), members in chains.items():
            first = pick(members)
            joint_of[first] = jn if side is None else f"{jn}.{side}"
    else:
        for i, kd in enumerate(kinds):
            if kd.kind in ("head", "neck") and i in part_of:
                chains.setdefault((kd.kind, None), []).append(i)
        for (jn, _), members in chains.items():
            first = pick(members)
            joint_of[first] = {"neck": "neck_1", "head": "head"}[jn]
    # Unknown bones take their nearest known ancestor's part (a root with none: the torso's).
    inherited = []
    order = np.argsort(depth, kind="stable")
    default = "back_torso" if quad else "pelvis"
    for i in order:
        if i in part_of:
            continue
        p = parents[i]
        while p >= 0 and p not in part_of:
            p = parents[p]
        part_of[i] = part_of[p] if p >= 0 else default
        inherited.append(names[i])
    if quad:
        for i, j in _quadruped_joints(names, parents, depth, kinds, part_of, joint_of).items():
            if j is None:
                joint_of.pop(i, None)
            else:
                joint_of[i] = j
    part = np.array([skeleton.part_names.index(part_of[i]) for i in range(len(names))], dtype=np.int64)
    joint = tuple(joint_of.get(i) for i in range(len(names)))
    return RigMap(skeleton, joint, part, tuple(inherited))


#: Leg bones that belong to the girdle above the leg (a shoulder blade, a hip bone): an animal rig's
#: leg chain starts with them, ours at the shoulder and hip joints.
_GIRDLE = ("shoulder", "scapula", "clavicle", "collar", "pelvis", "hip", "girdle")
#: Head bones that open the mouth (our ``jaw``).
_JAW = ("jaw", "chin", "mouth", "mandible")


def _quadruped_joints(names, parents, depth, kinds, part_of, joint_of) -> dict[int, str | None]:
    """Rig bones for the quadruped joints past the pelvis and head (:func:`map_rig`): the legs, the
    spine, neck, tail and jaw chains.

    - A leg is the chain of bones whose part is one leg's (shoulder or hip bone first): its girdle
      bones dropped, its first three are our ``upper`` (the shoulder / hip joint), ``lower`` (elbow /
      stifle) and ``foot`` (carpus / hock): a fox's ``Front_Leg_Upper``, ``Lower``, ``Ankle`` and a
      horse's ``front_humerus``, ``front_leg_upper``, ``front_leg_lower``.
    - The spine is the path from the pelvis to the head: up to the bone the front legs hang from it
      is ``spine_1`` .. ``spine_3`` (``spine_3`` that bone), past it ``neck_1``, ``neck_2``.
    - The tail's first four bones down its chain are ``tail_1`` .. ``tail_4``; a head bone named
      as a jaw, chin or mouth is ``jaw``.

    Returns ``bone index -> our joint``, or None for a spine bone whose name-based joint gives way to
    the chain's; the bones it does not name keep ``joint_of``'s (which it only reads).
    """
    out: dict[int, str] = {}

    def chain_from(members: list[int]) -> list[int]:
        return _longest_chain(members, parents)

    first_front = []
    for end in ("front", "back"):
        for side in "LR":
            parts = {f"{end}_{seg}.{side}" for seg in ("upper", "lower", "foot")}
            legs = chain_from(sorted((i for i in part_of if part_of[i] in parts), key=lambda i: depth[i]))
            if end == "front" and legs:
                first_front.append(legs[0])
            while len(legs) > 3 and any(w in "".join(_words(names[legs[0]])) for w in _GIRDLE):
                legs = legs[1:]
            for seg, i in zip(("upper", "lower", "foot"), legs):
                out[i] = f"{end}_{seg}.{side}"
    head = [i for i, j in joint_of.items() if j == "head"]
    pelvis = [i for i, j in joint_of.items() if j == "pelvis"]
    if head and pelvis:
        path, i = [], int(parents[head[0]])
        while i >= 0 and i != pelvis[0]:
            path.append(i)
            i = int(parents[i])
        path = path[::-1] if i == pelvis[0] else []
        shoulder = [int(parents[b]) for b in first_front if int(parents[b]) in path]
        if path and shoulder:
            cut = max(path.index(b) for b in shoulder) + 1
            torso, neck = path[:cut], path[cut:]
            for i in path:  # the name-based guesses give way to the chain's
                out[i] = None
            for i, j in joint_of.items():  # and so do those off the chain (a kaiju's Stomach bone)
                if i not in path and j in ("spine_1", "spine_2", "spine_3", "neck_1", "neck_2"):
                    out[i] = None
            out[torso[-1]] = "spine_3"
            if len(torso) >= 2:
                out[torso[0]] = "spine_1"
            if len(torso) >= 3:
                out[torso[max(1, (len(torso) - 1) // 2)]] = "spine_2"
            if neck:
                out[neck[0]] = "neck_1"
            if len(neck) >= 2:
                out[neck[len(neck) // 2]] = "neck_2"
        below_head = [i for i in range(len(names)) if head[0] in _ancestors(parents, i)]
        jaw = sorted(
            (i for i in below_head if any(w in _words(names[i]) for w in _JAW)), key=lambda i: depth[i]
        )
        if jaw:
            out[jaw[0]] = "jaw"
    tail = chain_from(sorted((i for i, kd in enumerate(kinds) if kd.kind == "tail"), key=lambda i: depth[i]))
    for k, i in enumerate(tail[:4]):
        out[i] = f"tail_{k + 1}"
    return out


def _longest_chain(members: list[int], parents) -> list[int]:
    """The longest parent-to-child path through ``members``, shallowest first (ties: the smaller indices)."""
    inside = set(members)
    best: list[int] = []
    for leaf in members:
        path, i = [], leaf
        while i >= 0 and i in inside:
            path.append(i)
            i = int(parents[i])
        if len(path) > len(best) or (len(path) == len(best) and path[::-1] < best):
            best = path[::-1]
    return best


def _wings_as_arms(kinds: list[BoneKind], parents, depth) -> list[BoneKind]:
    """A creature without arms whose wings are its front limbs (a bird): on each side, the first three
    bones of the longest wing chain read as upper arm, forearm and hand (our ``front_*`` joints, a
    folded wing being skinned to its arm, :data:`~zptlib.core.skeleton.CREATURE`); the wing's other
    bones (feathers, finger tips) take their parent's part. A rig with arms or front legs keeps its
    wings on the torso."""
    limbs = ("upperarm", "lowerarm", "wrist", "clavicle")
    if any(
        kd.kind in limbs or (kd.front is True and kd.kind in ("upperleg", "lowerleg", "foot")) for kd in kinds
    ):
        return kinds
    out = list(kinds)
    for side in "LR":
        wing = sorted((i for i, kd in enumerate(kinds) if kd.kind == "wing" and kd.side == side),
                      key=lambda i: depth[i])  # fmt: skip
        chain = _longest_chain(wing, parents)[:3]
        for i in wing:
            out[i] = BoneKind(None, side)
        for kind, i in zip(("upperarm", "lowerarm", "wrist"), chain):
            out[i] = BoneKind(kind, side, True)
    return out


def _ancestors(parents, i: int) -> set[int]:
    out = set()
    while parents[i] >= 0:
        i = int(parents[i])
        out.add(i)
    return out


#: The skeletons of the quadruped topology (:data:`~zptlib.core.skeleton.CREATURE` is the quadruped's).
_ANIMALS = (QUADRUPED.name, CREATURE.name)

#: Coarse parts for accuracy on real rigs, whose spine splits and neck bones differ from rig to rig:
#: the neck merged into the head, pelvis / abdomen / chest into one torso; limbs kept per side.
COARSE_PARTS: dict[str, dict[str, str]] = {
    "human": {"neck": "head", "pelvis": "torso", "abdomen": "torso", "chest": "torso"},
    "quadruped": {"neck": "head", "front_torso": "torso", "back_torso": "torso"},
}


_LIMBS = {
    "human": {f"{p}.{s}": f"{limb}.{s}" for s in "LR" for limb, ps in
              (("arm", ("upperarm", "forearm", "hand")), ("leg", ("thigh", "shin", "foot"))) for p in ps},
    "quadruped": {f"{e}_{p}.{s}": f"{e}_leg.{s}" for s in "LR" for e in ("front", "back")
                  for p in ("upper", "lower", "foot")},
}  # fmt: skip


def coarse_labels(
    labels: np.ndarray, skeleton: Skeleton = HUMAN, *, limbs: bool = False
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Fine part labels -> coarse ones (:data:`COARSE_PARTS`); ``limbs`` also merges each limb's
    segments into one part (for a rig whose limbs are single bones, which cannot tell them apart).

    Returns
    -------
    ``(labels (V,) int64, names)``: the coarse label of each vertex and the coarse part names.
    """
    kind = "quadruped" if skeleton.name in _ANIMALS else "human"
    merge = dict(COARSE_PARTS[kind], **(_LIMBS[kind] if limbs else {}))
    coarse = [merge.get(p, p) for p in skeleton.part_names]
    names = tuple(dict.fromkeys(coarse))
    table = np.array([names.index(c) for c in coarse], dtype=np.int64)
    return table[np.asarray(labels, dtype=np.int64)], names


#: Our joints dropped first when two mapped rig bones sit on the same point (a ``torso`` bone on the
#: hips, a ``fake_shoulder`` on the upper arm): a bone of no length has no direction to follow.
_DROP_FIRST = (
    "spine_lower",
    "spine_upper",
    "neck",
    "clavicle.L",
    "clavicle.R",
    "spine_1",
    "spine_2",
    "spine_3",
)


def coincident_bones(joint_of, rest: np.ndarray, height: float) -> np.ndarray:
    """Mapped bones to leave out of a pose source: one of each pair that sits on the same point.

    Parameters
    ----------
    joint_of : (J,) our joint of each rig bone or None (:attr:`RigMap.joint`).
    rest : (J, 3) rest positions of the rig's bones; height : the character's height.

    Returns
    -------
    (J,) bool, True for the bones to drop (the pelvis and the limbs are kept over spine, neck and
    clavicle bones).
    """
    idx = [i for i, j in enumerate(joint_of) if j is not None]
    drop = np.zeros(len(joint_of), dtype=bool)
    for a_pos, a in enumerate(idx):
        for b in idx[a_pos + 1 :]:
            if drop[a] or drop[b] or np.linalg.norm(rest[a] - rest[b]) > 1e-3 * height:
                continue
            ja, jb = joint_of[a], joint_of[b]
            if ja == "pelvis" or (jb in _DROP_FIRST and ja not in _DROP_FIRST):
                drop[b] = True
            else:
                drop[a] = True
    return drop
