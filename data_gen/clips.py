"""The language the motion clips are written in: time curves, a clip builder, and grounding.

Writing angles
--------------
A clip is written for the LEFT side's anatomical meaning of each angle (see the sign comment in
:mod:`zptlib.core.skeleton`): upper arm ``z`` raises the arm (0 = T-pose, -85 = down at the side),
``y`` swings it forward (negative) or back (positive), ``x`` twists it; elbow flexion is ``-y``;
hip flexion ``-x``, abduction ``+z``; knee flexion ``+x``; ankle dorsiflexion ``-x``; trunk
flexion ``+x``, lateral bend to the left ``-z``, turn to the left ``+y``. The same numbers on a
``.R`` joint mean the mirror-image motion: the right side's ``y`` and ``z`` are negated (the
mirror through x = 0) before the conversion, so a clip reads the same for both arms.

A clip's time runs over ``s in [0, 1]``; curves are keyframes with smooth-step easing
(:func:`keys`), sinusoids (:func:`sin`), humps (:func:`bump`, :func:`flight`) and windows
(:func:`window`). :func:`finish` mirrors, clamps to the joint limits, converts to axis-angle and
computes the root translation that keeps the lowest foot (or kneeling knee) of the average human
on the floor.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from zptlib.core import lbs
from zptlib.core.body import average_human
from zptlib.core import pose as zpose
from zptlib.core.skeleton import HUMAN as SKELETON

_J = SKELETON.num_joints
_SLOT = [{a: i for i, a in enumerate(lim.seq)} for lim in SKELETON.limits]  # axis -> Euler slot
_LO, _HI = SKELETON.limits_lo, SKELETON.limits_hi
# Right joints: their y- and z-angles negated (Skeleton.euler_mirror_sign).
MIRROR_SIGN = SKELETON.euler_mirror_sign


@functools.lru_cache(maxsize=1)
def avatar_contacts() -> tuple[np.ndarray, list[tuple[int, np.ndarray]]]:
    """The average human's rest joints (J, 3) and its floor contacts: (joint, rest point) for the
    toe tip, the heel and the kneecap of each side, read off its mesh. The root translation of
    every clip keeps the lowest of them on the floor."""
    avatar = average_human()
    v, lab = avatar.vertices.astype(np.float64), avatar.part_labels()
    contacts = []
    for side in ("L", "R"):
        foot = v[lab == SKELETON.part_index(f"foot.{side}")]
        sole = foot[foot[:, 1] < foot[:, 1].min() + 0.02]
        knee = avatar.joints[SKELETON.joint_index(f"lowerleg.{side}")]
        # The kneecap: the front-most point of the leg at knee height (thigh or shin part).
        leg = np.isin(lab, [SKELETON.part_index(f"thigh.{side}"), SKELETON.part_index(f"shin.{side}")])
        shin = v[leg & (np.abs(v[:, 1] - knee[1]) < 0.03) & (np.abs(v[:, 0] - knee[0]) < 0.08)]
        for joint, p in (
            (f"foot.{side}", sole[np.argmax(sole[:, 2])]),  # toe tip
            (f"foot.{side}", sole[np.argmin(sole[:, 2])]),  # heel
            (f"lowerleg.{side}", shin[np.argmax(shin[:, 2])]),  # kneecap
        ):
            contacts.append((SKELETON.joint_index(joint), p))
    return avatar.joints.astype(np.float32), contacts


# ---------------------------------------------------------------------------------------------
# Time curves: s in [0, 1] over the clip.
# ---------------------------------------------------------------------------------------------


def smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def keys(s: np.ndarray, times, values) -> np.ndarray:
    """Piecewise smooth-step interpolation through keyframes (zero velocity at each key, C1)."""
    t = np.asarray(times, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    i = np.clip(np.searchsorted(t, s, side="right") - 1, 0, len(t) - 2)
    u = (s - t[i]) / (t[i + 1] - t[i])
    return v[i] + (v[i + 1] - v[i]) * smoothstep(u)


def sin(s: np.ndarray, cycles: float, phase: float = 0.0) -> np.ndarray:
    return np.sin(2 * np.pi * (cycles * s + phase))


def bump(s: np.ndarray, a: float, b: float) -> np.ndarray:
    """0 outside [a, b], a smooth hump of height 1 in the middle (sin^2)."""
    u = np.clip((s - a) / (b - a), 0.0, 1.0)
    return np.sin(np.pi * u) ** 2


def flight(s: np.ndarray, a: float, b: float, height: float) -> np.ndarray:
    """Root height in flight: a half-sine hump of apex ``height`` from take-off ``a`` to landing ``b``."""
    u = (s - a) / (b - a)
    return height * np.where((u > 0) & (u < 1), np.sin(np.pi * np.clip(u, 0, 1)), 0.0)


def window(s: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    """Ease in over [a, b], hold 1, ease out over [c, d]."""
    return smoothstep((s - a) / (b - a)) * (1 - smoothstep((s - c) / (d - c)))


# ---------------------------------------------------------------------------------------------
# Clip builder
# ---------------------------------------------------------------------------------------------


class Clip:
    """Euler curves of one clip in left-side anatomical meaning (see the module docstring)."""

    def __init__(self, T: int):
        self.T = T
        self.s = np.linspace(0.0, 1.0, T)
        self.e = np.zeros((T, _J, 3))
        self.travel = np.zeros((T, 3))  # horizontal travel and flight of the root
        self.grounded = True  # add the vertical offset that keeps the feet on the floor
        self.flat_feet = False  # set the ankles so that the soles stay parallel to the floor
        # Standing at ease: arms down at the sides, elbows a little bent.
        self.add("upperarm", z=-78)
        self.add("lowerarm", y=-12)

    def add(self, joint: str, x=0.0, y=0.0, z=0.0) -> None:
        """Add angle curves (scalars or (T,) arrays, degrees) to a joint, or to both sides of it."""
        names = [joint] if joint in SKELETON.joint_names else [f"{joint}.L", f"{joint}.R"]
        for n in names:
            j = SKELETON.joint_index(n)
            for a, v in (("X", x), ("Y", y), ("Z", z)):
                self.e[:, j, _SLOT[j][a]] += v

    def get(self, joint: str, axis: str) -> np.ndarray:
        j = SKELETON.joint_index(joint)
        return self.e[:, j, _SLOT[j][axis]]


def sided(side: str) -> tuple[str, str]:
    """(this side, the other side) joint-name suffixes."""
    return (".L", ".R") if side == "L" else (".R", ".L")


def finish(c: Clip) -> tuple[np.ndarray, np.ndarray]:
    """Mirror, fix the ankles, clamp to the limits, convert, and ground: (poses, transl)."""
    e = c.e.copy()
    if c.flat_feet:
        # The sole stays level when the x-angles along pelvis -> hip -> knee -> ankle cancel.
        for sfx in (".L", ".R"):
            chain = sum(c.get(n, "X") for n in ("pelvis", f"upperleg{sfx}", f"lowerleg{sfx}"))
            j = SKELETON.joint_index(f"foot{sfx}")
            e[:, j, _SLOT[j]["X"]] = -chain + c.get(f"foot{sfx}", "X")
    e = e * MIRROR_SIGN
    e = np.clip(e, _LO, _HI)
    poses = zpose.euler_to_axis_angle(e).astype(np.float32)
    transl = c.travel.copy()
    if c.grounded:
        transl[:, 1] -= contact_points(poses)[..., 1].min(axis=1)
    return poses, transl.astype(np.float32)


def contact_points(poses: np.ndarray) -> np.ndarray:
    """(T, 6, 3) toe, heel and kneecap points of the average human's skeleton in the given poses."""
    with torch.no_grad():
        R = lbs.axis_angle_to_matrix(torch.as_tensor(poses, dtype=torch.float32))
    rest, contacts = avatar_contacts()
    with torch.no_grad():
        G = lbs.forward_kinematics(R, torch.as_tensor(rest), SKELETON.parents).numpy()
    out = []
    for j, p in contacts:
        out.append(np.einsum("tab,b->ta", G[:, j, :3, :3], p - rest[j]) + G[:, j, :3, 3])
    return np.stack(out, axis=1)
