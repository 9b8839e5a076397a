"""BVH motion files: read any biped's (CMU, Mixamo, ...), write ours, and convert to the canonical frame.

A BVH file is a joint hierarchy (``OFFSET`` of each joint from its parent, its ``CHANNELS``, ``End
Site`` leaves) and one line of channel values per frame. Local rotations are the product of the
elementary rotations in the order the channels are listed (``Zrotation Xrotation Yrotation`` is
``R = R_z R_x R_y``, intrinsic), in degrees; a joint's global transform is its parent's times
``[R | t]``, where ``t`` is the ``OFFSET`` with every axis that has a position channel replaced by
that channel's value (the convention of Blender and MotionBuilder; files whose joints carry
position channels -- Mixamo's often do -- store the offset in them).

Our skeleton's rest orientations are the identity in the canonical frame and its rest pose is a
T-pose (:mod:`zptlib.core.skeleton`), so one of our motions is a BVH file with the rest joints' offsets
and the pose's local rotations as they are. :func:`canonical_positions` brings a file's joint
positions into the canonical frame (metres, Y up, facing +Z, +X the character's left), ready for
:func:`zptlib.fitting.pose_fit.fit_bone_directions`.

Two short example files ship with the package: :data:`EXAMPLE_BVH` (30 frames of the ``walk``
test motion on the average human, our joint names) and :data:`EXAMPLE_BVH_MIXAMO` (the same with
Mixamo's names; our shoulder joints, which Mixamo does not have, are folded into their children,
which carry position channels so that every joint stays where it was). ``python -m zptlib.io.bvh``
writes them again.
"""

from __future__ import annotations

import argparse
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zptlib.core.skeleton import HUMAN, JOINT_NAME_MAPS, resolve_joint_names

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
#: 30 frames of the ``walk`` motion on the average human, our joint names, centimetres.
EXAMPLE_BVH = DATA_DIR / "walk_short.bvh"
#: The same motion with Mixamo's joint names (``mixamorig:Hips`` ...).
EXAMPLE_BVH_MIXAMO = DATA_DIR / "walk_short_mixamo.bvh"

_POS = ("Xposition", "Yposition", "Zposition")
_ROT = ("Xrotation", "Yrotation", "Zrotation")

#: Metres per file unit of the names :func:`unit_scale` accepts. CMU's ASF/BVH length unit is
#: 1/0.45 inch.
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}

# End sites of our leaves for a 1.55 m tall (pelvis-to-head-joint) skeleton: head top, finger tips
# (hand length), toes; scaled with the skeleton.
_END_SITES = {
    "head": (0.0, 0.20, 0.02),
    "wrist.L": (0.19, 0.0, 0.0),
    "wrist.R": (-0.19, 0.0, 0.0),
    "foot.L": (0.0, -0.07, 0.16),
    "foot.R": (0.0, -0.07, 0.16),
}


@dataclass
class BVHMotion:
    """A BVH file's skeleton and motion (file units and axes).

    Attributes
    ----------
    names : J joint names, parents before children (End Sites are not joints).
    parents : (J,) int64 parent index, -1 for the root.
    offsets : (J, 3) float64 ``OFFSET`` of each joint from its parent.
    channels : per joint, its channel names in file order.
    rotations : (T, J, 3, 3) float64 local rotations.
    translations : (T, J, 3) float64 local translations (the offsets, overridden by position
        channels).
    positions : (T, J, 3) float64 global joint positions.
    fps : frames per second (1 / ``Frame Time``).
    end_sites : joint name -> (3,) float64 offset of its ``End Site``.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    rotations: np.ndarray
    translations: np.ndarray
    positions: np.ndarray
    fps: float
    end_sites: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        """T."""
        return int(self.positions.shape[0])

    @property
    def num_joints(self) -> int:
        """J."""
        return len(self.names)


# ---------------------------------------------------------------------------------------------
# Rotations
# ---------------------------------------------------------------------------------------------


def _elementary(axis: str, deg: np.ndarray) -> np.ndarray:
    """(T,) degrees about axis ``"X" | "Y" | "Z"`` -> (T, 3, 3)."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    R[..., i, i] = 1.0
    R[..., j, j] = R[..., k, k] = c
    R[..., k, j] = s
    R[..., j, k] = -s
    return R


def _euler_degrees(R: np.ndarray, order: str) -> np.ndarray:
    """(T, 3, 3) -> (T, 3) degrees with ``R = R_order[0] R_order[1] R_order[2]`` (intrinsic)."""
    from scipy.spatial.transform import Rotation

    with warnings.catch_warnings():
        # At gimbal lock scipy warns but still returns angles that reproduce the rotation.
        warnings.simplefilter("ignore", UserWarning)
        return Rotation.from_matrix(R).as_euler(order.upper(), degrees=True)


def _forward(parents: np.ndarray, rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """Global positions (T, J, 3) of local rotations (T, J, 3, 3) and translations (T, J, 3)."""
    T, J = rotations.shape[:2]
    Rg = np.empty_like(rotations)
    pos = np.empty((T, J, 3))
    for j in range(J):
        p = parents[j]
        if p < 0:
            Rg[:, j], pos[:, j] = rotations[:, j], translations[:, j]
        else:
            Rg[:, j] = Rg[:, p] @ rotations[:, j]
            pos[:, j] = pos[:, p] + np.einsum("tab,tb->ta", Rg[:, p], translations[:, j])
    return pos


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------


class _Tokens:
    def __init__(self, text: str, path):
        self.tok = text.replace("{", " { ").replace("}", " } ").split()
        self.i = 0
        self.path = path

    def error(self, msg: str) -> ValueError:
        return ValueError(f"{self.path}: malformed BVH: {msg}")

    def next(self, what: str) -> str:
        if self.i >= len(self.tok):
            raise self.error(f"file ends where {what} was expected")
        self.i += 1
        return self.tok[self.i - 1]

    def expect(self, word: str) -> None:
        got = self.next(repr(word))
        if got != word:
            raise self.error(f"expected {word!r}, got {got!r}")

    def number(self, what: str) -> float:
        got = self.next(what)
        try:
            return float(got)
        except ValueError:
            raise self.error(f"expected a number for {what}, got {got!r}") from None


def _parse_hierarchy(tk: _Tokens):
    names, parents, offsets, channels, end_sites = [], [], [], [], {}
    tk.expect("HIERARCHY")
    tk.expect("ROOT")
    stack: list[int] = []  # open joints; -2 marks an open End Site
    names.append(tk.next("the root's name"))
    parents.append(-1)
    pending = 0  # the joint whose body comes next
    while True:
        tk.expect("{")
        stack.append(pending)
        if pending == -2:
            tk.expect("OFFSET")
            site = [tk.number("an End Site OFFSET") for _ in range(3)]
            owner = next(s for s in reversed(stack[:-1]) if s >= 0)
            end_sites[names[owner]] = np.array(site)
        else:
            tk.expect("OFFSET")
            offsets.append([tk.number(f"the OFFSET of {names[pending]!r}") for _ in range(3)])
            word = tk.next("CHANNELS")
            chans: list[str] = []
            if word == "CHANNELS":
                n = tk.number(f"the channel count of {names[pending]!r}")
                if n != int(n) or not 0 <= n <= 6:
                    raise tk.error(f"joint {names[pending]!r} has {n} channels (0 to 6 allowed)")
                chans = [tk.next("a channel name") for _ in range(int(n))]
                bad = [c for c in chans if c not in _POS + _ROT]
                if bad or len(set(chans)) != len(chans):
                    raise tk.error(f"joint {names[pending]!r} has bad channels {chans}")
            else:
                tk.i -= 1
            channels.append(tuple(chans))
        # Children (JOINT, End Site) or the closing brace, possibly closing several levels.
        while True:
            word = tk.next("JOINT, End Site or '}'")
            if word == "}":
                stack.pop()
                if not stack:
                    return names, parents, offsets, channels, end_sites
                continue
            if stack[-1] == -2:
                raise tk.error("an End Site cannot have children")
            if word == "JOINT":
                names.append(tk.next("a joint name"))
                parents.append(stack[-1])
                pending = len(names) - 1
            elif word == "End":
                tk.expect("Site")
                pending = -2
            else:
                raise tk.error(f"expected JOINT, End Site or '}}', got {word!r}")
            break


def read_bvh(path) -> BVHMotion:
    """Read a BVH file (CMU-, Mixamo- or our style; any channel order; End Sites).

    Parameters
    ----------
    path : the ``.bvh`` file (never modified).

    Returns
    -------
    :class:`BVHMotion` in the file's units and axes (see :func:`canonical_positions`).

    Raises
    ------
    ValueError
        When the file is not a well-formed BVH (the message names the problem).
    """
    path = Path(path)
    text = path.read_text(errors="replace")
    head, sep, motion = text.partition("MOTION")
    if not sep:
        raise ValueError(f"{path}: malformed BVH: no MOTION section")
    tk = _Tokens(head, path)
    names, parents, offsets, channels, end_sites = _parse_hierarchy(tk)
    if tk.i != len(tk.tok):
        raise tk.error(f"unexpected {tk.tok[tk.i]!r} after the hierarchy")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{path}: malformed BVH: duplicate joint names {dup}")

    mt = _Tokens(motion, path)
    mt.expect("Frames:")
    T = mt.number("the frame count")
    mt.expect("Frame")
    mt.expect("Time:")
    dt = mt.number("the frame time")
    if T != int(T) or T < 1 or not dt > 0:
        raise mt.error(f"need at least one frame and a positive frame time, got {T} frames, {dt} s")
    T = int(T)
    try:
        values = np.array(mt.tok[mt.i :], dtype=np.float64)
    except ValueError:
        raise mt.error("the frame data are not all numbers") from None
    C = sum(len(c) for c in channels)
    if values.size != T * C or not np.isfinite(values).all():
        raise mt.error(f"expected {T} frames x {C} channels = {T * C} finite values, got {values.size}")
    values = values.reshape(T, C)

    J = len(names)
    offsets = np.array(offsets, dtype=np.float64)
    rotations = np.tile(np.eye(3), (T, J, 1, 1))
    translations = np.tile(offsets, (T, 1, 1))
    col = 0
    for j, chans in enumerate(channels):
        for c in chans:
            if c in _POS:
                translations[:, j, _POS.index(c)] = values[:, col]
            else:
                rotations[:, j] = rotations[:, j] @ _elementary(c[0], values[:, col])
            col += 1
    parents = np.array(parents, dtype=np.int64)
    return BVHMotion(
        names=tuple(names),
        parents=parents,
        offsets=offsets,
        channels=tuple(channels),
        rotations=rotations,
        translations=translations,
        positions=_forward(parents, rotations, translations),
        fps=1.0 / dt,
        end_sites=end_sites,
    )


# ---------------------------------------------------------------------------------------------
# The canonical frame
# ---------------------------------------------------------------------------------------------


def unit_scale(motion: BVHMotion, units="auto", *, up: str = "y") -> float:
    """Metres per file unit.

    Parameters
    ----------
    motion : a read file.
    units : a key of :data:`UNITS`, a number (metres per unit), or ``"auto"``: the joints' median
        height over the frames (the extent along ``up``) decides -- under 5 units metres, under
        500 centimetres, else millimetres; CMU's own unit when the joint names are CMU's
        (``LHipJoint``, ``LowerBack``) and the height is 5 to 60 units (~0.3 to 3.4 m).
    up : the file's up axis (see :func:`canonical_positions`).

    Returns
    -------
    float.
    """
    if isinstance(units, (int, float)) and not isinstance(units, bool):
        if not (np.isfinite(units) and units > 0):
            raise ValueError(f"units must be a positive number of metres per unit, got {units}")
        return float(units)
    if units != "auto":
        if units not in UNITS:
            raise ValueError(f"unknown units {units!r}; known: {sorted(UNITS)} or 'auto' or a number")
        return UNITS[units]
    height = float(np.median(np.ptp(_axes(motion.positions, up)[..., 1], axis=1)))
    cmu_names = {"LHipJoint", "RHipJoint", "LowerBack"} & set(motion.names)
    if cmu_names and 5 <= height < 60:
        return UNITS["cmu"]
    return UNITS["m"] if height < 5 else UNITS["cm"] if height < 500 else UNITS["mm"]


def _axes(points: np.ndarray, up: str) -> np.ndarray:
    if up == "y":
        return points
    if up == "z":
        # Z up, facing -Y (Blender's and Anny's convention): (x, y, z) -> (x, z, -y).
        from zptlib.core.frame import ANNY_TO_CANONICAL

        return points @ ANNY_TO_CANONICAL.T
    raise ValueError(f"up must be 'y' or 'z', got {up!r}")


def canonical_positions(motion: BVHMotion, *, units="auto", up: str = "y") -> np.ndarray:
    """The file's global joint positions in the canonical frame.

    Parameters
    ----------
    motion : a read file.
    units : see :func:`unit_scale` (``"auto"`` detects m / cm / mm by the skeleton's height).
    up : ``"y"`` (Y up, facing +Z: the BVH norm, CMU and Mixamo) or ``"z"`` (Z up, facing -Y).
        Either way the character's left (``Left*`` joints) should come out on +X.

    Returns
    -------
    (T, J, 3) float32 metres.
    """
    scale = unit_scale(motion, units, up=up)
    return (_axes(motion.positions, up) * scale).astype(np.float32)


def canonical_rotations(motion: BVHMotion, *, up: str = "y") -> np.ndarray:
    """Each joint's global rotation, its turn from the rest (every rotation zero), canonical axes.

    ``G_j = G_parent(j) R_j`` down the hierarchy, then ``C G_j C^T`` with ``C`` the axes of
    :func:`canonical_positions`: the rotations :class:`zptlib.pipeline.transfer.Joints` ``rotations`` takes,
    twists included (bone directions alone do not show a forearm's twist).

    Returns
    -------
    (T, J, 3, 3) float64.
    """
    rot = np.asarray(motion.rotations, dtype=np.float64)
    g = np.empty_like(rot)
    for j, p in enumerate(motion.parents):
        g[:, j] = rot[:, j] if p < 0 else g[:, p] @ rot[:, j]
    if up == "y":
        return g
    c = _axes(np.eye(3), up).T  # columns: the file's axes in the canonical frame
    return c[None, None] @ g @ c.T[None, None]


def rest_positions(motion: BVHMotion, *, units="auto", up: str = "y") -> np.ndarray:
    """The skeleton's rest pose (every rotation zero, the ``OFFSET`` chain) in the canonical frame.

    A BVH's rest is the pose its rotations are measured from (a T-pose in CMU's and Mixamo's
    files): with it, :class:`zptlib.pipeline.transfer.Joints` turns each bone from there (``rest``).

    Returns
    -------
    (J, 3) float32 metres, the same scale as :func:`canonical_positions`.
    """
    pos = np.zeros((motion.num_joints, 3))
    for j, p in enumerate(motion.parents):
        pos[j] = motion.offsets[j] if p < 0 else pos[p] + motion.offsets[j]
    return (_axes(pos, up) * unit_scale(motion, units, up=up)).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------


def _from_motion(motion, rest_joints) -> BVHMotion:
    """Our Motion (or (T, 21, 3) joint positions) on the rest joints as a BVHMotion, metres."""
    from scipy.spatial.transform import Rotation

    rest = np.asarray(rest_joints, dtype=np.float64)
    if rest.shape != (HUMAN.num_joints, 3) or not np.isfinite(rest).all():
        raise ValueError(f"rest_joints must be finite ({HUMAN.num_joints}, 3), got {rest.shape}")
    if isinstance(motion, np.ndarray):
        from zptlib.core.kinematics import initial_pose

        if motion.ndim != 3 or motion.shape[1:] != (HUMAN.num_joints, 3) or not np.isfinite(motion).all():
            raise ValueError(f"joint positions must be finite (T, {HUMAN.num_joints}, 3), got {motion.shape}")
        poses = initial_pose(motion.astype(np.float64), rest)
        transl, fps = motion[:, 0] - rest[0], 30.0
    else:
        poses, transl, fps = np.asarray(motion.poses), np.asarray(motion.transl), float(motion.fps)
        if poses.ndim != 3 or poses.shape[1:] != (HUMAN.num_joints, 3) or transl.shape != (len(poses), 3):
            raise ValueError(f"motion must have poses (T, 21, 3) and transl (T, 3), got {poses.shape}")
    T, J = poses.shape[:2]
    par = HUMAN.parents
    offsets = np.concatenate([np.zeros((1, 3)), rest[1:] - rest[par[1:]]])
    rotations = Rotation.from_rotvec(poses.reshape(-1, 3).astype(np.float64)).as_matrix().reshape(T, J, 3, 3)
    translations = np.tile(offsets, (T, 1, 1))
    translations[:, 0] = rest[0] + transl
    size = (rest[:, 1].max() - rest[:, 1].min()) / 1.48  # the average human's joints span 1.48 m
    return BVHMotion(
        names=HUMAN.joint_names,
        parents=par.copy(),
        offsets=offsets,
        channels=tuple(() for _ in range(J)),  # chosen by the writer
        rotations=rotations,
        translations=translations,
        positions=_forward(par, rotations, translations),
        fps=fps,
        end_sites={k: np.array(v) * size for k, v in _END_SITES.items()},
    )


def _rename(bvh: BVHMotion, names) -> tuple[list[str | None], bool]:
    """New name of every joint (None: fold it into its children); whether to add Mixamo's prefix."""
    if names is None:
        return list(bvh.names), False
    if isinstance(names, str):
        if names not in JOINT_NAME_MAPS:
            raise ValueError(f"unknown rig {names!r}; known: {sorted(JOINT_NAME_MAPS)}")
        match = resolve_joint_names(bvh.names, None)  # the source must be our skeleton
        inverse = {v: k for k, v in JOINT_NAME_MAPS[names].items() if v is not None}
        ours = match.joint_names()
        new = [inverse.get(n) for n in ours]
        return [new[list(match.source_index).index(i)] for i in range(len(bvh.names))], names == "mixamo"
    if isinstance(names, dict):
        unknown = sorted(set(names) - set(bvh.names))
        if unknown:
            raise ValueError(f"names renames joints the motion does not have: {unknown}")
        return [names.get(n, n) for n in bvh.names], False
    raise ValueError(f"names must be None, a rig name or a dict, got {type(names).__name__}")


def _fold(bvh: BVHMotion, new_names: list[str | None]):
    """Drop the joints renamed to None, keeping every other joint where it is.

    A dropped joint's rotation moves into its children's, and its offset into their translations
    (``t_k <- t_s + R_s t_k``), which then change over time and become position channels.
    """
    parents = bvh.parents.copy()
    rot, trans = bvh.rotations.copy(), bvh.translations.copy()
    keep = [n is not None for n in new_names]
    if not keep[0]:
        raise ValueError("the root joint cannot be dropped")
    for s in range(len(parents)):
        if keep[s]:
            continue
        for k in np.flatnonzero(parents == s):
            trans[:, k] = trans[:, s] + np.einsum("tab,tb->ta", rot[:, s], trans[:, k])
            rot[:, k] = rot[:, s] @ rot[:, k]
            parents[k] = parents[s]
    idx = np.flatnonzero(keep)
    remap = {int(o): n for n, o in enumerate(idx)}
    new_par = np.array([-1 if parents[i] < 0 else remap[int(parents[i])] for i in idx], dtype=np.int64)
    return idx, new_par, rot[:, idx], trans[:, idx]


def _triple(v: np.ndarray) -> str:
    # Rounding first, then + 0.0, prints no "-0.000000".
    return " ".join(f"{x:.6f}" for x in np.round(np.asarray(v, dtype=np.float64), 6) + 0.0)


def write_bvh(
    path, motion, *, rest_joints=None, names=None, order: str = "ZXY", units: str | None = None
) -> Path:
    """Write a motion as a BVH file.

    Parameters
    ----------
    path : the ``.bvh`` file to write (its folder must exist).
    motion : one of our motions (a :class:`zptlib.core.pose.Motion`: ``poses`` (T, 21, 3) axis-angle,
        ``transl`` (T, 3), ``fps``), (T, 21, 3) joint positions of our skeleton with the
        proportions of ``rest_joints`` (the rotations are found by :func:`zptlib.core.kinematics.initial_pose`,
        without twists), or a :class:`BVHMotion` (written again, in its own units).
    rest_joints : (21, 3) rest joints of our skeleton (default ``average_human().joints``); not
        used for a :class:`BVHMotion`.
    names : None (keep the names), a rig of :data:`zptlib.core.skeleton.JOINT_NAME_MAPS` (our joints
        renamed to that rig's, e.g. ``"mixamo"`` gives ``mixamorig:Hips`` ...; our joints the rig
        does not have are folded into their children, which get position channels so that no
        joint moves), or a dict ``name -> new name or None`` (None folds the joint).
    order : rotation channel order of every joint, a permutation of ``"XYZ"``.
    units : file units of one of our motions (which are in metres), a key of :data:`UNITS`;
        default ``"cm"`` (Mixamo's). A :class:`BVHMotion` keeps its numbers (``units`` must be None).

    Returns
    -------
    The path written.
    """
    order = str(order).upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"order must be a permutation of 'XYZ', got {order!r}")
    if isinstance(motion, BVHMotion):
        if units is not None:
            raise ValueError("a BVHMotion is written in its own units: leave units=None")
        bvh, scale = motion, 1.0
    else:
        units = "cm" if units is None else units
        if units not in UNITS:
            raise ValueError(f"unknown units {units!r}; known: {sorted(UNITS)}")
        scale = 1.0 / UNITS[units]
        if rest_joints is None:
            from zptlib.core.body import average_human

            rest_joints = average_human().joints
        bvh = _from_motion(motion, rest_joints)
    new_names, prefix = _rename(bvh, names)
    idx, parents, rot, trans = _fold(bvh, new_names)
    out_names = [("mixamorig:" if prefix else "") + new_names[i] for i in idx]
    dup = sorted({n for n in out_names if out_names.count(n) > 1})
    if dup:
        raise ValueError(f"names give several joints the same name: {dup}")
    trans = trans * scale
    offsets = trans[0].copy()
    moving = np.abs(trans - offsets).max(0).max(-1) > 1e-9 * max(1.0, np.abs(trans).max())
    moving[0] = True
    offsets[0] = 0.0  # the root's position channels are absolute: both BVH conventions agree
    end_sites = {
        new_names[i]: bvh.end_sites[bvh.names[i]] * scale for i in idx if bvh.names[i] in bvh.end_sites
    }
    rot_channels = " ".join(f"{a}rotation" for a in order)

    lines = ["HIERARCHY"]
    children = [np.flatnonzero(parents == j) for j in range(len(idx))]
    columns = []

    def emit(j: int, depth: int) -> None:
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {out_names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {_triple(offsets[j])}")
        if moving[j]:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot_channels}")
            columns.append(trans[:, j])
        else:
            lines.append(f"{pad}\tCHANNELS 3 {rot_channels}")
        columns.append(_euler_degrees(rot[:, j], order))
        for c in children[j]:
            emit(int(c), depth + 1)
        if not len(children[j]):
            site = end_sites.get(new_names[idx[j]], np.zeros(3))
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{"])
            lines.append(f"{pad}\t\tOFFSET {_triple(site)}")
            lines.append(f"{pad}\t}}")
        lines.append(f"{pad}}}")

    emit(0, 0)
    data = np.concatenate(columns, axis=1)
    lines += ["MOTION", f"Frames: {len(data)}", f"Frame Time: {1.0 / bvh.fps:.10f}"]
    lines += [" ".join(f"{v:.5f}" for v in row) for row in np.round(data, 5) + 0.0]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------------------------------------
# The example files
# ---------------------------------------------------------------------------------------------


def write_examples(directory: Path = DATA_DIR, n_frames: int = 30) -> list[Path]:
    """Write :data:`EXAMPLE_BVH` and :data:`EXAMPLE_BVH_MIXAMO` from the ``walk`` test motion.

    Needs the ``motions`` data set (:func:`zptlib.io.datasets.load_motion`) and Anny.
    """
    from zptlib.core.body import average_human
    from zptlib.io.datasets import load_motion
    from zptlib.core.pose import Motion

    walk = load_motion("walk")
    short = Motion(walk.name, walk.poses[:n_frames], walk.transl[:n_frames], walk.fps, walk.description)
    rest = average_human().joints
    directory = Path(directory)
    return [
        write_bvh(directory / EXAMPLE_BVH.name, short, rest_joints=rest),
        write_bvh(directory / EXAMPLE_BVH_MIXAMO.name, short, rest_joints=rest, names="mixamo"),
    ]


def main(argv: list[str] | None = None) -> int:
    """``python -m zptlib.io.bvh [--out DIR]``: write the example files again."""
    ap = argparse.ArgumentParser(description=write_examples.__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DATA_DIR, help="folder to write to (default: the package's)")
    ap.add_argument("--frames", type=int, default=30)
    args = ap.parse_args(argv)
    for p in write_examples(args.out, args.frames):
        print(f"wrote {p} ({p.stat().st_size / 1024:.1f} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
