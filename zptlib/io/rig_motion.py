"""A rigged, animated glTF / GLB / VRM as a pose source: its clip's joints, turned from its own rest.

:func:`rig_joints` reads a character's rig (:func:`zptlib.io.gltf_rig.read_rig`), reads its bones as
our joints by their names (:func:`zptlib.io.rig_parts.map_rig`; of two mapped bones on the same point
one is left out, :func:`zptlib.io.rig_parts.coincident_bones`), samples one of its clips and returns
:class:`zptlib.core.skeleton.Joints` with the rig's **bind pose as the rest**: every bone of the target is
then turned as the source turns it from its own rest, whatever the source's proportions, rest
(A-pose or T-pose) or units. Positions are given in the canonical axes (the file's glTF frame:
+Y up, facing +Z, or -Z for a VRM 0.x avatar, turned by :func:`zptlib.core.frame.axes_to_canonical`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["ClipInfo", "list_clips", "rig_joints", "split_source", "joint_turns", "joints_carrying_their_own"]


@dataclass(frozen=True)
class ClipInfo:
    """One clip of a rigged file: ``name``, ``duration`` (s), ``frames`` at the sampling rate and
    ``fps``, the clip's own frame rate (:attr:`zptlib.io.gltf_rig.Clip.fps`)."""

    name: str
    duration: float
    frames: int
    fps: float = 30.0


def list_clips(path, fps: float | None = None) -> list[ClipInfo]:
    """The animations of a rigged glTF file (empty for a file without any), their frames counted at
    ``fps`` (default: each clip's own rate, as :func:`rig_joints` samples it)."""
    from zptlib.io.gltf_rig import read_rig

    rig = read_rig(path)
    return [ClipInfo(c.name, c.duration, len(c.frame_times(fps)), c.fps) for c in rig.clips]


def split_source(text: str) -> tuple[Path, str | None]:
    """``"run.glb:Walk"`` -> ``(Path("run.glb"), "Walk")``; ``"run.glb"`` -> ``(path, None)``.

    The clip is what follows the last ``:`` after the file's extension, so a path with colons of
    its own (a Windows drive) still reads.
    """
    low = text.lower()
    for ext in (".glb", ".gltf", ".vrm"):
        k = low.rfind(ext)
        if k >= 0:
            end = k + len(ext)
            rest = text[end:]
            if rest == "":
                return Path(text), None
            if rest.startswith(":"):
                return Path(text[:end]), rest[1:] or None
    return Path(text), None


def joint_turns(world: np.ndarray, rest: np.ndarray, axes: np.ndarray | None = None) -> np.ndarray:
    """Each joint's world turn from its bind pose, ``R(W) R(W_rest)^T``.

    ``R`` is :func:`zptlib.core.lbs.nearest_rotation` (a joint frame's scale is no turn).

    Parameters
    ----------
    world : (T, J, 4, 4) or (T, J, 3, 3) posed world transforms of a rig's joints.
    rest : (J, 4, 4) or (J, 3, 3) their bind-pose transforms.
    axes : optional (3, 3) rotation into another frame (rows: its axes in the rig's), applied as
        ``A R A^T`` (the canonical axes of a file's frame, :func:`zptlib.core.frame.axes_to_canonical`).

    Returns
    -------
    (T, J, 3, 3) float64.
    """
    from zptlib.core.lbs import nearest_rotation

    turn = (
        nearest_rotation(np.asarray(world)[..., :3, :3])
        @ np.swapaxes(nearest_rotation(np.asarray(rest)[..., :3, :3]), -1, -2)[None]
    )
    if axes is None:
        return turn
    a = np.asarray(axes, dtype=np.float64)
    return a[None, None] @ turn @ a.T[None, None]


def joints_carrying_their_own(ours, parents, mapped, skeleton=None) -> np.ndarray:
    """(J,) bool: rig joints whose turn carries, in the rig, every mapped joint that lies below their
    joint in our skeleton (so the turn may be given to our joint: a torso sitting on the hips, parent
    of the spine, the neck and the arms); a helper bone on another's place (a shoulder helper beside
    the arm it does not parent) does not.

    Parameters
    ----------
    ours : per rig joint, our joint's name or None (:attr:`zptlib.io.rig_parts.RigMap.joint`).
    parents : (J,) int the rig's parent indices (-1 for a root).
    mapped : (J,) bool the rig joints that give positions.
    skeleton : our skeleton (default :data:`zptlib.core.skeleton.HUMAN`).
    """
    from zptlib.core.skeleton import HUMAN

    skel = HUMAN if skeleton is None else skeleton

    def rig_ancestors(i):
        out = set()
        while parents[i] >= 0:
            i = int(parents[i])
            out.add(i)
        return out

    ours_idx = {k: skel.joint_index(n) for k, n in enumerate(ours) if n is not None}
    below = {j: set() for j in range(skel.num_joints)}
    for j in range(1, skel.num_joints):
        m = int(skel.parents[j])
        while m >= 0:
            below[m].add(j)
            m = int(skel.parents[m]) if m > 0 else -1
    anc = [rig_ancestors(i) for i in range(len(ours))]
    out = np.zeros(len(ours), dtype=bool)
    for k, j in ours_idx.items():
        carried = [i for i, jj in ours_idx.items() if mapped[i] and jj in below[j]]
        out[k] = bool(carried) and all(k in anc[i] for i in carried)
    return out


def rig_joints(
    path,
    clip: str | None = None,
    *,
    fps: float | None = None,
    skeleton: str = "human",
    bone_map: dict | None = None,
):
    """The posed joints of a rigged file's clip, with the rig's rest, as a pose source.

    Parameters
    ----------
    path : a rigged ``.glb`` / ``.gltf`` / ``.vrm``.
    clip : the clip's name (None: the file's only clip).
    fps : sampling rate of the clip (default: its own, :attr:`zptlib.io.gltf_rig.Clip.fps`, so the
        outputs it drives play at the source's speed with one frame per source frame).
    skeleton : the skeleton the rig's bones are read onto, ``"human"`` (default) or ``"quadruped"``
        (an animal rig: its legs, spine, neck, tail and jaw, :func:`zptlib.io.rig_parts.map_rig`).
    bone_map : optional ``rig bone name -> our joint name or None``, given by hand: it wins over what
        :func:`~zptlib.io.rig_parts.map_rig` reads from the names (a joint it names leaves any other
        bone; None drops a bone), for a rig whose names no rule knows.

    Returns
    -------
    :class:`zptlib.core.skeleton.Joints` with ``positions (T, J, 3)`` in the canonical axes, our joint
    names, ``rest (J, 3)`` (the bind pose), ``rotations (T, J', 3, 3)`` (each joint's turn from
    its bind pose, ``rotation_names``: the joints of ``names`` and those sitting on another joint's
    place) and ``fps``.

    Raises
    ------
    ValueError
        A file without clips, an unknown clip (the message lists the clips), or a rig whose bones
        map onto too few of our joints.
    """
    from zptlib.core.frame import axes_to_canonical
    from zptlib.io.gltf_rig import read_rig
    from zptlib.io.rig_parts import coincident_bones, map_rig
    from zptlib.core.skeleton import Joints, get

    skel = get(skeleton)
    rig = read_rig(path)
    if not rig.clips:
        raise ValueError(f"{path}: has no animation to take a motion from")
    if clip is None:
        if len(rig.clips) > 1:
            raise ValueError(
                f"{path}: has {len(rig.clips)} clips, name one (SOURCE:CLIP): {[c.name for c in rig.clips]}"
            )
        chosen = rig.clips[0]
    else:
        try:
            chosen = rig.clip(clip)
        except KeyError:
            raise ValueError(f"{path}: no clip {clip!r}; its clips: {[c.name for c in rig.clips]}") from None
    weights = rig.joint_weights()
    to_canon = axes_to_canonical(rig.up, rig.forward)
    # Sides named from the viewer would mirror the motion: the character's own sides drive ours.
    rmap, _ = map_rig(rig.joint_names, rig.parents, skeleton=skel, weights=weights).sides_from_geometry(
        rig.rest_joints[:, :3, 3], to_canon
    )
    if bone_map:
        rmap = _with_bone_map(rmap, list(rig.joint_names), dict(bone_map), path)
    height = float(np.ptp(rig.vertices @ to_canon[1]))
    rest = rig.rest_joints[:, :3, 3]
    named = np.array([j is not None for j in rmap.joint])
    mapped = named & ~coincident_bones(rmap.joint, rest, height)
    turned = mapped | (named & joints_carrying_their_own(rmap.joint, rig.parents, mapped, skel))
    if "pelvis" not in [rmap.joint[i] for i in np.flatnonzero(mapped)]:
        raise ValueError(f"{path}: no bone of its rig reads as the hips (bones: {list(rig.joint_names)})")
    fps = chosen.fps if fps is None else float(fps)
    world = rig.joint_world(chosen, chosen.frame_times(fps))
    names = tuple(rmap.joint[i] for i in np.flatnonzero(mapped))
    pos = world[:, mapped][..., :3, 3] @ to_canon.T
    # A joint on another's place (a torso on the hips) has no bone, so no position, but its turn.
    rot = joint_turns(world[:, turned], rig.rest_joints[turned], to_canon)
    rot_names = tuple(rmap.joint[i] for i in np.flatnonzero(turned))
    return Joints(pos, names, None, float(fps), rest=rest[mapped] @ to_canon.T, rotations=rot,
                  rotation_names=rot_names)  # fmt: skip


def _with_bone_map(rmap, names: list[str], bone_map: dict, path):
    """``rmap`` with a hand-given ``bone -> our joint or None`` map applied (:func:`rig_joints`)."""
    from zptlib.io.rig_parts import RigMap

    skel = rmap.skeleton
    unknown = sorted(b for b in bone_map if b not in names)
    if unknown:
        raise ValueError(f"{path}: bone_map names bones the rig does not have: {unknown}; its bones: {names}")
    bad = sorted({j for j in bone_map.values() if j is not None and j not in skel.joint_names})
    if bad:
        raise ValueError(f"bone_map maps onto joints the {skel.name} skeleton does not have: {bad}; "
                         f"its joints: {list(skel.joint_names)}")  # fmt: skip
    taken = [j for j in bone_map.values() if j is not None]
    dup = sorted({j for j in taken if taken.count(j) > 1})
    if dup:
        raise ValueError(f"bone_map gives one joint of ours to several bones: {dup}")
    joints = [None if j in taken else j for j in rmap.joint]
    for b, j in bone_map.items():
        joints[names.index(b)] = j
    return RigMap(skel, tuple(joints), rmap.part, rmap.inherited)
