"""The language the motion clips are written in: time curves, a clip builder, and grounding.

Writing angles
--------------
A clip is written for the LEFT side's anatomical meaning of each angle (see the sign comment in
:mod:`zptlib.skeleton`): upper arm ``z`` raises the arm (0 = T-pose, -85 = down at the side),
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

import numpy as np
import torch

from zptlib import lbs
from zptlib import pose as zpose
from zptlib.skeleton import HUMAN as SKELETON

_J = SKELETON.num_joints
_SLOT = [{a: i for i, a in enumerate(lim.seq)} for lim in SKELETON.limits]  # axis -> Euler slot
_LO, _HI = SKELETON.limits_lo, SKELETON.limits_hi
# Right joints: the anatomical (left-side) y- and z-angles are negated, as in skeleton._mirror.
MIRROR_SIGN = np.ones((_J, 3))
for _j, _n in enumerate(SKELETON.joint_names):
    if _n.endswith(".R"):
        for _a, _i in _SLOT[_j].items():
            if _a != "X":
                MIRROR_SIGN[_j, _i] = -1.0

# Rest joints of zptlib.body.average_human() (metres, canonical frame), used only to keep
# the feet on the floor when computing root translations; a test checks they still match, so
# this module needs no Anny model.
REST_JOINTS = np.array([
    [0.0, 0.899, 0.0], [0.0, 0.981, -0.038], [0.0, 1.132, -0.022], [0.0, 1.449, -0.005],
    [0.0, 1.552, 0.033],
    [0.023, 1.374, 0.010], [0.104, 1.391, 0.015], [0.178, 1.351, 0.009], [0.442, 1.351, 0.009],
    [0.681, 1.351, 0.009],
    [-0.023, 1.374, 0.010], [-0.104, 1.391, 0.015], [-0.178, 1.351, 0.009], [-0.442, 1.351, 0.009],
    [-0.681, 1.351, 0.009],
    [0.109, 0.891, -0.008], [0.145, 0.504, 0.026], [0.186, 0.076, -0.001],
    [-0.109, 0.891, -0.008], [-0.145, 0.504, 0.026], [-0.186, 0.076, -0.001],
], dtype=np.float32)  # fmt: skip
# Floor contacts of the average human: (joint, rest point) for toe tip, heel and kneecap per side.
CONTACTS = [
    ("foot.L", (0.175, 0.005, 0.19)), ("foot.L", (0.189, 0.005, -0.05)), ("lowerleg.L", (0.145, 0.504, 0.082)),
    ("foot.R", (-0.175, 0.005, 0.19)), ("foot.R", (-0.189, 0.005, -0.05)), ("lowerleg.R", (-0.145, 0.504, 0.082)),
]  # fmt: skip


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
        G = lbs.forward_kinematics(R, torch.as_tensor(REST_JOINTS), SKELETON.parents).numpy()
    out = []
    for joint, p in CONTACTS:
        j = SKELETON.joint_index(joint)
        out.append(np.einsum("tab,b->ta", G[:, j, :3, :3], np.asarray(p) - REST_JOINTS[j]) + G[:, j, :3, 3])
    return np.stack(out, axis=1)
