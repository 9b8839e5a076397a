"""Procedural motion clips: 28 named TEST motions and a disjoint family of TRAINING motions.

The paper tests on 19 Mixamo characters x 28 Mixamo motions. Here the 28 test motions are
written by hand as per-joint Euler-angle curves (keyframes with smooth-step easing, and
sinusoids), in the joint-limit conventions of :data:`zptlib.skeleton.JOINT_LIMITS`, then
converted with :func:`zptlib.pose.euler_to_axis_angle`. Each clip has 30 to 60 frames at 30 fps,
every frame inside the joint limits, and a root translation ``(T, 3)`` that keeps the lowest
foot (or kneeling knee) of the average human on the floor, plus the clip's own travel (walk, run,
side step) or flight (jump, hop).

Writing angles
--------------
A clip is written for the LEFT side's anatomical meaning of each angle (see the sign comment in
:mod:`zptlib.skeleton`): upper arm ``z`` raises the arm (0 = T-pose, -85 = down at the side),
``y`` swings it forward (negative) or back (positive), ``x`` twists it; elbow flexion is ``-y``;
hip flexion ``-x``, abduction ``+z``; knee flexion ``+x``; ankle dorsiflexion ``-x``; trunk
flexion ``+x``, lateral bend to the left ``-z``, turn to the left ``+y``. The same numbers on a
``.R`` joint mean the mirror-image motion: the right side's ``y`` and ``z`` are negated (the
mirror through x = 0) before the conversion, so a clip reads the same for both arms.

Train / test disjointness
-------------------------
No training pose may come from a test motion. Training clips (:func:`train_motions`,
:func:`train_motion_frames`) come from two other generators -- smooth keyframe interpolation
between poses drawn by :func:`zptlib.pose.sample_poses`, and random multi-sine oscillations
around such poses -- and every training frame whose :func:`min_pose_distance` to the test frames
is below :data:`DISJOINT_THRESHOLD_DEG` is dropped. The distance is the mean, over the 21 joints,
of the geodesic angle between the two local joint rotations, in degrees. Independent poses from
:func:`zptlib.pose.sample_poses` (the pose module's training poses) lie far above the threshold
(measured: 12.6 degrees, the minimum over 20,000 samples x all 1,341 test frames; unfiltered
training-clip frames: about 12 degrees; tests check ``> DISJOINT_THRESHOLD_DEG`` on samples).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from zptlib import lbs, pose as zpose, skeleton

#: Frames per second of every clip.
FPS = 30.0
#: The training / test disjointness rule: a training frame must be at least this far (mean
#: geodesic joint-rotation distance, degrees, :func:`min_pose_distance`) from every test frame.
DISJOINT_THRESHOLD_DEG = 8.0
#: Bounds on clip length (frames).
MIN_FRAMES, MAX_FRAMES = 30, 60

_J = skeleton.NUM_JOINTS
_SLOT = [{a: i for i, a in enumerate(lim.seq)} for lim in skeleton.JOINT_LIMITS]  # axis -> Euler slot
_LO = np.array([lim.lo for lim in skeleton.JOINT_LIMITS], dtype=np.float64)
_HI = np.array([lim.hi for lim in skeleton.JOINT_LIMITS], dtype=np.float64)
# Right joints: the anatomical (left-side) y- and z-angles are negated, as in skeleton._mirror.
_MIRROR_SIGN = np.ones((_J, 3))
for _j, _n in enumerate(skeleton.JOINT_NAMES):
    if _n.endswith(".R"):
        for _a, _i in _SLOT[_j].items():
            if _a != "X":
                _MIRROR_SIGN[_j, _i] = -1.0

# Rest joints of data_gen.anny_body.average_human() (metres, canonical frame), used only to keep
# the feet on the floor when computing root translations; a test checks they still match, so
# this module needs no Anny model.
_REST_JOINTS = np.array([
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
_CONTACTS = [
    ("foot.L", (0.175, 0.005, 0.19)), ("foot.L", (0.189, 0.005, -0.05)), ("lowerleg.L", (0.145, 0.504, 0.082)),
    ("foot.R", (-0.175, 0.005, 0.19)), ("foot.R", (-0.189, 0.005, -0.05)), ("lowerleg.R", (-0.145, 0.504, 0.082)),
]  # fmt: skip


@dataclass
class Motion:
    """One motion clip.

    Attributes
    ----------
    name : clip name, e.g. ``"walk"``.
    poses : (T, 21, 3) float32 axis-angle local joint rotations.
    transl : (T, 3) float32 root translation (metres; for the average human, feet on the floor).
    fps : frames per second.
    description : one line on what the clip shows.
    """

    name: str
    poses: np.ndarray
    transl: np.ndarray
    fps: float = FPS
    description: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.poses.shape[0])


# ---------------------------------------------------------------------------------------------
# Time curves: s in [0, 1] over the clip.
# ---------------------------------------------------------------------------------------------


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def _keys(s: np.ndarray, times, values) -> np.ndarray:
    """Piecewise smooth-step interpolation through keyframes (zero velocity at each key, C1)."""
    t = np.asarray(times, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    i = np.clip(np.searchsorted(t, s, side="right") - 1, 0, len(t) - 2)
    u = (s - t[i]) / (t[i + 1] - t[i])
    return v[i] + (v[i + 1] - v[i]) * _smoothstep(u)


def _sin(s: np.ndarray, cycles: float, phase: float = 0.0) -> np.ndarray:
    return np.sin(2 * np.pi * (cycles * s + phase))


def _bump(s: np.ndarray, a: float, b: float) -> np.ndarray:
    """0 outside [a, b], a smooth hump of height 1 in the middle (sin^2)."""
    u = np.clip((s - a) / (b - a), 0.0, 1.0)
    return np.sin(np.pi * u) ** 2


def _flight(s: np.ndarray, a: float, b: float, height: float) -> np.ndarray:
    """Root height in flight: a half-sine hump of apex ``height`` from take-off ``a`` to landing ``b``."""
    u = (s - a) / (b - a)
    return height * np.where((u > 0) & (u < 1), np.sin(np.pi * np.clip(u, 0, 1)), 0.0)


def _window(s: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    """Ease in over [a, b], hold 1, ease out over [c, d]."""
    return _smoothstep((s - a) / (b - a)) * (1 - _smoothstep((s - c) / (d - c)))


# ---------------------------------------------------------------------------------------------
# Clip builder
# ---------------------------------------------------------------------------------------------


class _Clip:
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
        names = [joint] if joint in skeleton.JOINT_NAMES else [f"{joint}.L", f"{joint}.R"]
        for n in names:
            j = skeleton.joint_index(n)
            for a, v in (("X", x), ("Y", y), ("Z", z)):
                self.e[:, j, _SLOT[j][a]] += v

    def get(self, joint: str, axis: str) -> np.ndarray:
        j = skeleton.joint_index(joint)
        return self.e[:, j, _SLOT[j][axis]]


def _sided(side: str) -> tuple[str, str]:
    """(this side, the other side) joint-name suffixes."""
    return (".L", ".R") if side == "L" else (".R", ".L")


def _finish(c: _Clip) -> tuple[np.ndarray, np.ndarray]:
    """Mirror, fix the ankles, clamp to the limits, convert, and ground: (poses, transl)."""
    e = c.e.copy()
    if c.flat_feet:
        # The sole stays level when the x-angles along pelvis -> hip -> knee -> ankle cancel.
        for sfx in (".L", ".R"):
            chain = sum(c.get(n, "X") for n in ("pelvis", f"upperleg{sfx}", f"lowerleg{sfx}"))
            j = skeleton.joint_index(f"foot{sfx}")
            e[:, j, _SLOT[j]["X"]] = -chain + c.get(f"foot{sfx}", "X")
    e = e * _MIRROR_SIGN
    e = np.clip(e, _LO, _HI)
    poses = zpose.euler_to_axis_angle(e).astype(np.float32)
    transl = c.travel.copy()
    if c.grounded:
        transl[:, 1] -= _contact_points(poses)[..., 1].min(axis=1)
    return poses, transl.astype(np.float32)


def _contact_points(poses: np.ndarray) -> np.ndarray:
    """(T, 6, 3) toe, heel and kneecap points of the average human's skeleton in the given poses."""
    with torch.no_grad():
        R = lbs.axis_angle_to_matrix(torch.as_tensor(poses, dtype=torch.float32))
        G = lbs.forward_kinematics(R, torch.as_tensor(_REST_JOINTS), skeleton.PARENTS).numpy()
    out = []
    for joint, p in _CONTACTS:
        j = skeleton.joint_index(joint)
        out.append(np.einsum("tab,b->ta", G[:, j, :3, :3], np.asarray(p) - _REST_JOINTS[j]) + G[:, j, :3, 3])
    return np.stack(out, axis=1)


# ---------------------------------------------------------------------------------------------
# The 28 test motions
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Spec:
    frames: int
    description: str
    fn: Callable[[_Clip], None] = field(repr=False)


_SPECS: dict[str, _Spec] = {}


def _motion(name: str, frames: int, description: str):
    def deco(fn):
        _SPECS[name] = _Spec(frames, description, fn)
        return fn

    return deco


def _gait(c: _Clip, hip_mid, hip_amp, knee_lo, knee_hi, arm_amp, elbow, cycles, lean=0.0):
    th = 2 * np.pi * cycles * c.s
    for sfx, ph in ((".L", 0.0), (".R", np.pi)):
        a = th + ph
        c.add(f"upperleg{sfx}", x=hip_mid - hip_amp * np.sin(a))
        # The knee flexes most in mid-swing (hip moving forward, cos a = 1).
        c.add(f"lowerleg{sfx}", x=knee_lo + (knee_hi - knee_lo) * ((1 + np.cos(a)) / 2) ** 2)
        c.add(f"foot{sfx}", x=8 * np.sin(a - 0.6))
        # Arms swing against the legs: left arm forward while the left leg is back.
        c.add(f"upperarm{sfx}", y=arm_amp * np.sin(a), z=6)
        c.add(f"lowerarm{sfx}", y=elbow - 0.3 * elbow * np.sin(a))
    c.add("pelvis", y=-5 * np.sin(th), x=lean * 0.3)
    c.add("spine_upper", y=6 * np.sin(th), x=lean * 0.7)
    c.add("spine_lower", x=lean * 0.3)
    c.add("head", y=-3 * np.sin(th))


@_motion("walk", 40, "one gait cycle of walking forward, arms swinging against the legs")
def _walk(c: _Clip) -> None:
    _gait(c, hip_mid=-6, hip_amp=22, knee_lo=5, knee_hi=55, arm_amp=28, elbow=-18, cycles=1)
    c.travel[:, 2] = 1.25 * c.s


@_motion("run", 32, "running forward, a gait cycle and a half, torso leaning forward")
def _run(c: _Clip) -> None:
    _gait(c, hip_mid=-20, hip_amp=38, knee_lo=20, knee_hi=105, arm_amp=38, elbow=-85, cycles=1.5, lean=14)
    c.add("upperarm", z=4)
    c.travel[:, 2] = 2.6 * c.s
    c.travel[:, 1] = 0.05 * np.abs(np.sin(2 * np.pi * 1.5 * c.s + 0.8))


@_motion("jump", 45, "a standing jump: crouch, arms back, take off with the arms up, land, recover")
def _jump(c: _Clip) -> None:
    t = [0.0, 0.28, 0.44, 0.52, 0.68, 0.8, 1.0]
    c.add("upperleg", x=_keys(c.s, t, [0, -75, -5, -10, -25, -65, 0]))
    c.add("lowerleg", x=_keys(c.s, t, [0, 95, 0, 15, 30, 85, 0]))
    c.add("foot", x=_keys(c.s, t, [0, 0, 40, 30, 20, 0, 0]))
    c.add("spine_lower", x=_keys(c.s, t, [0, 30, -5, 0, 5, 25, 0]))
    c.add("spine_upper", x=_keys(c.s, t, [0, 15, -5, 0, 5, 10, 0]))
    c.add("upperarm", y=_keys(c.s, t, [0, 40, -70, -80, -60, -40, 0]),
          z=_keys(c.s, t, [0, 25, 115, 110, 50, 10, 0]))  # fmt: skip
    c.add("clavicle", z=_keys(c.s, t, [0, 0, 20, 20, 5, 0, 0]), y=_keys(c.s, t, [0, 15, 0, 0, 0, 0, 0]))
    c.flat_feet = True
    # The ankles are set explicitly at take-off; flat_feet adds the chain compensation to them.
    c.travel[:, 1] = _flight(c.s, 0.44, 0.68, 0.3)
    c.travel[:, 2] = 0.35 * _smoothstep((c.s - 0.35) / 0.4)


@_motion("wave", 48, "raises the right hand and waves the forearm side to side")
def _wave(c: _Clip) -> None:
    w = _window(c.s, 0.0, 0.25, 0.8, 1.0)
    c.add("upperarm.R", z=w * 95, x=-65 * w, y=-15 * w)
    c.add("lowerarm.R", y=w * (-70 + 28 * _sin(c.s, 3.0) * _window(c.s, 0.2, 0.3, 0.75, 0.82)))
    c.add("clavicle.R", z=10 * w)
    c.add("head", z=-6 * w, y=-8 * w)
    c.add("spine_upper", z=-4 * w)


@_motion("squat", 50, "two squats with the arms stretched forward for balance")
def _squat(c: _Clip) -> None:
    d = _bump(c.s, 0.0, 0.5) + _bump(c.s, 0.5, 1.0)
    c.add("upperleg", x=-95 * d, z=6 * d)
    c.add("lowerleg", x=112 * d)
    c.add("foot", x=0)
    c.add("spine_lower", x=25 * d)
    c.add("spine_upper", x=12 * d)
    c.add("neck", x=-15 * d)
    c.add("upperarm", y=-85 * d, z=70 * d)
    c.add("lowerarm", y=10 * d)
    c.flat_feet = True


@_motion("kick", 40, "a front kick with the right leg: chamber, extend, retract, guard up")
def _kick(c: _Clip) -> None:
    t = [0.0, 0.25, 0.45, 0.6, 0.8, 1.0]
    c.add("upperleg.R", x=_keys(c.s, t, [0, -70, -95, -70, -10, 0]))
    c.add("lowerleg.R", x=_keys(c.s, t, [0, 100, 8, 95, 20, 0]))
    c.add("foot.R", x=_keys(c.s, t, [0, 20, 40, 20, 0, 0]))
    c.add("lowerleg.L", x=_keys(c.s, t, [0, 15, 15, 15, 5, 0]))
    c.add("upperleg.L", x=_keys(c.s, t, [0, -10, -10, -10, -3, 0]))
    g = _window(c.s, 0.0, 0.2, 0.8, 1.0)
    c.add("upperarm", y=-55 * g, z=20 * g, x=-30 * g)
    c.add("lowerarm", y=-95 * g)
    c.add("spine_lower", x=_keys(c.s, t, [0, -5, -12, -8, 0, 0]))
    c.add("pelvis", x=_keys(c.s, t, [0, -5, -10, -5, 0, 0]))


@_motion("punch", 48, "boxing guard, then a left jab and a right cross with torso rotation")
def _punch(c: _Clip) -> None:
    g = _window(c.s, 0.0, 0.15, 0.88, 1.0)
    jab = _bump(c.s, 0.2, 0.45)
    cross = _bump(c.s, 0.5, 0.8)
    for sfx, p in ((".L", jab), (".R", cross)):
        c.add(f"upperarm{sfx}", y=g * (-45 - 45 * p), z=g * (28 + 45 * p), x=g * -35 * (1 - p))
        c.add(f"lowerarm{sfx}", y=g * (-110 + 105 * p))
        c.add(f"clavicle{sfx}", y=-15 * p)
    c.add("spine_upper", y=-18 * jab + 18 * cross, x=8 * g)
    c.add("spine_lower", y=-8 * jab + 10 * cross)
    c.add("upperleg", x=-12 * g)
    c.add("lowerleg", x=18 * g)
    c.add("neck", x=8 * g)
    c.flat_feet = True


@_motion("dance", 60, "a dance groove: hips swaying, knees bouncing, arms pumping overhead in turn")
def _dance(c: _Clip) -> None:
    beat = 4.0
    c.add("pelvis", z=9 * _sin(c.s, beat / 2), y=10 * _sin(c.s, beat / 4))
    c.add("spine_lower", z=-8 * _sin(c.s, beat / 2))
    c.add("spine_upper", z=-5 * _sin(c.s, beat / 2), y=-12 * _sin(c.s, beat / 4))
    bounce = (1 - np.cos(2 * np.pi * beat * c.s)) / 2
    c.add("upperleg", x=-18 * bounce)
    c.add("lowerleg", x=28 * bounce)
    for sfx, ph in ((".L", 0.0), (".R", 0.5)):
        up = (1 + _sin(c.s, beat / 2, ph)) / 2
        c.add(f"upperarm{sfx}", z=20 + 100 * up, y=-25 + 10 * up)
        c.add(f"lowerarm{sfx}", y=-70 + 50 * up)
    c.add("head", x=6 * bounce, z=5 * _sin(c.s, beat / 2))
    c.flat_feet = True


@_motion("sit_down", 60, "sits down on a chair: leans forward, lowers, sits upright, hands on the thighs")
def _sit_down(c: _Clip) -> None:
    t = [0.0, 0.3, 0.6, 0.8, 1.0]
    c.add("upperleg", x=_keys(c.s, t, [0, -45, -85, -90, -90]), z=_keys(c.s, t, [0, 3, 8, 8, 8]))
    c.add("lowerleg", x=_keys(c.s, t, [0, 50, 85, 90, 90]))
    c.add("spine_lower", x=_keys(c.s, t, [0, 30, 30, 8, 5]))
    c.add("spine_upper", x=_keys(c.s, t, [0, 15, 15, 2, 0]))
    c.add("neck", x=_keys(c.s, t, [0, -10, -10, 0, 0]))
    c.add("upperarm", y=_keys(c.s, t, [0, -60, -60, -70, -70]), z=_keys(c.s, t, [0, 40, 35, 25, 25]))
    c.add("lowerarm", y=_keys(c.s, t, [0, -20, -30, -45, -45]))
    c.flat_feet = True


@_motion("bow", 45, "a formal bow from the hips, arms at the sides, and back up")
def _bow(c: _Clip) -> None:
    d = _window(c.s, 0.05, 0.45, 0.65, 1.0)
    c.add("pelvis", x=30 * d)
    c.add("upperleg", x=-30 * d)
    c.add("spine_lower", x=25 * d)
    c.add("spine_upper", x=10 * d)
    c.add("neck", x=10 * d)
    c.add("upperarm", y=-20 * d)


@_motion("throw", 50, "an overhand throw with the right arm: wind up, step with the left leg, release")
def _throw(c: _Clip) -> None:
    t = [0.0, 0.35, 0.55, 0.7, 1.0]
    c.add("upperarm.R", y=_keys(c.s, t, [0, 35, -40, -85, -50]), z=_keys(c.s, t, [0, 88, 100, 60, 20]),
          x=_keys(c.s, t, [0, -65, -60, 0, 0]))  # fmt: skip
    c.add("lowerarm.R", y=_keys(c.s, t, [0, -100, -80, -5, -20]))
    c.add("upperarm.L", y=_keys(c.s, t, [0, -80, -60, 10, 0]), z=_keys(c.s, t, [0, 75, 60, 20, 10]))
    c.add("lowerarm.L", y=_keys(c.s, t, [0, -10, -40, -60, -20]))
    c.add("spine_upper", y=_keys(c.s, t, [0, -20, 5, 20, 5]), x=_keys(c.s, t, [0, -5, 5, 20, 5]))
    c.add("spine_lower", y=_keys(c.s, t, [0, -15, 5, 15, 5]), x=_keys(c.s, t, [0, 0, 5, 15, 5]))
    c.add("pelvis", y=_keys(c.s, t, [0, -20, 0, 15, 5]))
    c.add("upperleg.L", x=_keys(c.s, t, [0, -40, -35, -30, -10]))
    c.add("lowerleg.L", x=_keys(c.s, t, [0, 45, 20, 25, 10]))
    c.add("upperleg.R", x=_keys(c.s, t, [0, 0, 10, 15, 5]))
    c.add("lowerleg.R", x=_keys(c.s, t, [0, 10, 15, 20, 5]))
    c.travel[:, 2] = 0.25 * _smoothstep((c.s - 0.3) / 0.4)


@_motion("climb", 48, "climbing a ladder: hands reach up in turn, knees lift, the body rises")
def _climb(c: _Clip) -> None:
    for sfx, ph in ((".L", 0.0), (".R", 0.5)):
        r = (1 + _sin(c.s, 1.0, ph)) / 2  # 1: reaching up, 0: pulling down
        c.add(f"upperarm{sfx}", z=90 + 45 * r, y=-70 + 20 * r, x=-45)
        c.add(f"lowerarm{sfx}", y=-95 + 75 * r)
        step = (1 + _sin(c.s, 1.0, ph + 0.5)) / 2
        c.add(f"upperleg{sfx}", x=-15 - 65 * step)
        c.add(f"lowerleg{sfx}", x=20 + 75 * step)
        c.add(f"foot{sfx}", x=-10 * step)
    c.add("spine_upper", x=5, z=6 * _sin(c.s, 1.0))
    c.add("neck", x=-15)
    c.grounded = False
    c.travel[:, 1] = 0.7 * c.s - 0.05 * _sin(c.s, 2.0)


@_motion("crouch", 40, "drops into a deep crouch, looks around, and stands up")
def _crouch(c: _Clip) -> None:
    d = _window(c.s, 0.0, 0.35, 0.7, 1.0)
    c.add("pelvis", x=22 * d)
    c.add("upperleg", x=-120 * d, z=18 * d)
    c.add("lowerleg", x=120 * d)
    c.add("spine_lower", x=25 * d)
    c.add("spine_upper", x=10 * d)
    c.add("neck", x=-20 * d, y=25 * _sin(c.s, 1.0) * _window(c.s, 0.3, 0.4, 0.6, 0.7))
    c.add("upperarm", y=-80 * d, z=45 * d)
    c.add("lowerarm", y=-50 * d)
    c.flat_feet = True


@_motion("stretch", 60, "reaches both arms overhead, bends to the left and to the right, lowers the arms")
def _stretch(c: _Clip) -> None:
    up = _window(c.s, 0.0, 0.25, 0.85, 1.0)
    c.add("upperarm", z=138 * up, y=-10 * up)
    c.add("clavicle", z=22 * up)
    c.add("shoulder", z=12 * up)
    c.add("lowerarm", y=8 * up)
    side = _keys(c.s, [0, 0.25, 0.4, 0.55, 0.7, 0.85, 1.0], [0, 0, -1, 0, 1, 0, 0])
    c.add("spine_lower", z=15 * side)
    c.add("spine_upper", z=12 * side)
    c.add("pelvis", z=-5 * side)
    c.add("neck", x=-10 * up)


@_motion("teeter", 48, "teetering on the left foot: right leg lifted behind, arms flailing for balance")
def _teeter(c: _Clip) -> None:
    on = _window(c.s, 0.0, 0.2, 0.85, 1.0)
    wob = _sin(c.s, 2.0) * _window(c.s, 0.1, 0.25, 0.8, 0.9)
    c.add("upperleg.R", x=15 * on, z=8 * on + 6 * wob)
    c.add("lowerleg.R", x=75 * on)
    c.add("lowerleg.L", x=8 * on)
    c.add("upperleg.L", x=-4 * on)
    c.add("upperarm.L", z=on * (75 + 25 * wob), y=-10 * on)
    c.add("upperarm.R", z=on * (75 - 25 * wob), y=-10 * on)
    c.add("lowerarm", y=-15 * on)
    c.add("spine_lower", z=12 * wob)
    c.add("spine_upper", z=8 * wob, x=5 * on)
    c.add("pelvis", z=-6 * wob)
    c.add("head", z=-6 * wob)


@_motion("jumping_jacks", 40, "two jumping jacks: arms from the sides to overhead, legs apart and together")
def _jumping_jacks(c: _Clip) -> None:
    o = (1 - np.cos(2 * np.pi * 2 * c.s)) / 2
    c.add("upperarm", z=138 * o, y=-5 * o)
    c.add("clavicle", z=18 * o)
    c.add("upperleg", z=22 * o)
    c.add("foot", z=-18 * o)
    c.add("lowerleg", x=8 * (1 - np.cos(4 * np.pi * 2 * c.s)) / 2)
    c.travel[:, 1] = 0.06 * np.abs(np.sin(2 * np.pi * 2 * c.s))


@_motion("clap", 40, "claps the hands four times in front of the chest")
def _clap(c: _Clip) -> None:
    g = _window(c.s, 0.0, 0.2, 0.85, 1.0)
    k = (1 - np.cos(2 * np.pi * 4 * c.s)) / 2 * _window(c.s, 0.1, 0.2, 0.8, 0.9)  # 1: hands apart
    c.add("upperarm", y=g * (-88 + 15 * k), z=g * (58 + 5 * k), x=-20 * g)
    c.add("lowerarm", y=g * (-70 + 45 * k))
    c.add("head", x=8 * g)


@_motion("side_step", 48, "two steps to the left and back to the right")
def _side_step(c: _Clip) -> None:
    for sfx, ph in ((".L", 0.0), (".R", 0.12)):
        lift = _bump(c.s, 0.0 + ph, 0.3 + ph) + _bump(c.s, 0.5 + ph, 0.8 + ph)
        c.add(f"upperleg{sfx}", z=20 * _bump(c.s, 0.0 + ph, 0.3 + ph), x=-20 * lift)
        c.add(f"lowerleg{sfx}", x=35 * lift)
    c.add("upperleg.L", z=-12 * _bump(c.s, 0.62, 0.92) + 5 * _bump(c.s, 0.5, 0.8))
    c.add("upperleg.R", z=-12 * _bump(c.s, 0.1, 0.4) + 15 * _bump(c.s, 0.55, 0.85))
    c.add("upperarm", z=20 * (_bump(c.s, 0.0, 0.4) + _bump(c.s, 0.5, 0.9)))
    c.add("pelvis", z=-6 * _sin(c.s, 1.0))
    c.travel[:, 0] = 0.35 * _keys(c.s, [0, 0.45, 0.55, 1.0], [0, 1, 1, 0])


@_motion("lunge", 50, "a forward lunge on the left leg, hands on the hips, and back")
def _lunge(c: _Clip) -> None:
    d = _window(c.s, 0.0, 0.4, 0.6, 1.0)
    c.add("upperleg.L", x=-85 * d)
    c.add("lowerleg.L", x=95 * d)
    c.add("foot.L", x=-10 * d)
    c.add("upperleg.R", x=25 * d)
    c.add("lowerleg.R", x=85 * d)
    c.add("foot.R", x=40 * d)
    c.add("upperarm", z=28 * d, y=25 * d, x=70 * d)
    c.add("lowerarm", y=-90 * d)
    c.add("spine_lower", x=-5 * d)
    c.travel[:, 2] = 0.5 * d


@_motion("look_around", 60, "turns the head and upper body to the left and right, looks up and down")
def _look_around(c: _Clip) -> None:
    turn = _keys(c.s, [0, 0.2, 0.45, 0.65, 0.8, 1.0], [0, 1, -1, -1, 0, 0])
    nod = _keys(c.s, [0, 0.65, 0.75, 0.88, 1.0], [0, 0, -1, 1, 0])
    c.add("neck", y=30 * turn, x=18 * nod)
    c.add("head", y=22 * turn, x=15 * nod)
    c.add("spine_upper", y=12 * turn)
    c.add("pelvis", y=5 * turn)
    c.add("lowerarm", y=-20 * np.abs(turn))


@_motion("toe_touch", 50, "bends forward from the hips and reaches for the toes, and straightens up")
def _toe_touch(c: _Clip) -> None:
    d = _window(c.s, 0.0, 0.45, 0.6, 1.0)
    c.add("pelvis", x=30 * d)
    c.add("upperleg", x=-50 * d)
    c.add("spine_lower", x=40 * d)
    c.add("spine_upper", x=30 * d)
    c.add("neck", x=15 * d)
    c.add("upperarm", y=-88 * d, z=70 * d)
    c.add("lowerarm", y=10 * d)
    c.flat_feet = True


@_motion("march", 48, "marching in place with high knees and bent arms swinging")
def _march(c: _Clip) -> None:
    for sfx, ph in ((".L", 0.0), (".R", 0.5)):
        lift = np.clip(_sin(c.s, 1.5, ph), 0, None) ** 1.5
        c.add(f"upperleg{sfx}", x=-75 * lift)
        c.add(f"lowerleg{sfx}", x=85 * lift)
        c.add(f"foot{sfx}", x=15 * lift)
        c.add(f"upperarm{sfx}", y=38 * _sin(c.s, 1.5, ph), z=5)
        c.add(f"lowerarm{sfx}", y=-78)
    c.add("spine_upper", y=5 * _sin(c.s, 1.5))


@_motion("shrug", 36, "shrugs: shoulders up, palms turned out, head tilted")
def _shrug(c: _Clip) -> None:
    d = _bump(c.s, 0.1, 0.9)
    c.add("clavicle", z=22 * d)
    c.add("shoulder", z=12 * d)
    c.add("upperarm", z=8 * d, y=-25 * d, x=40 * d)
    c.add("lowerarm", y=-80 * d, x=50 * d)
    c.add("wrist", z=-30 * d)
    c.add("head", z=-12 * d)
    c.add("neck", z=-8 * d, x=-5 * d)


@_motion("hop", 42, "hops three times on the left foot, right knee up, arms out")
def _hop(c: _Clip) -> None:
    on = _window(c.s, 0.0, 0.15, 0.88, 1.0)
    c.add("upperleg.R", x=-40 * on)
    c.add("lowerleg.R", x=80 * on)
    c.add("foot.R", x=20 * on)
    crouch = on * (1 - np.cos(2 * np.pi * 3 * c.s)) / 2
    c.add("upperleg.L", x=-20 * (1 - crouch) * on)
    c.add("lowerleg.L", x=30 * (1 - crouch) * on)
    c.add("upperarm", z=on * (60 + 10 * _sin(c.s, 3, 0.25)), y=-15 * on)
    c.add("lowerarm", y=-30 * on)
    c.travel[:, 1] = 0.12 * np.clip(_sin(c.s, 3.0, -0.25 + 0.25), 0, None) * on


@_motion("pick_up", 60, "bends knees and back to pick something up from the floor with the right hand")
def _pick_up(c: _Clip) -> None:
    d = _window(c.s, 0.0, 0.4, 0.6, 1.0)
    c.add("pelvis", x=25 * d)
    c.add("upperleg", x=-85 * d, z=10 * d)
    c.add("lowerleg", x=85 * d)
    c.add("spine_lower", x=35 * d)
    c.add("spine_upper", x=20 * d, y=10 * d)
    c.add("neck", x=-5 * d)
    c.add("upperarm.R", y=-75 * d, z=50 * d)
    c.add("lowerarm.R", y=8 * d)
    c.add("wrist.R", z=20 * d)
    c.add("upperarm.L", y=-30 * d, z=10 * d)
    c.add("lowerarm.L", y=-40 * d)
    c.flat_feet = True


@_motion("torso_twist", 48, "arms out at shoulder height, twists the torso to the left and right")
def _torso_twist(c: _Clip) -> None:
    g = _window(c.s, 0.0, 0.15, 0.85, 1.0)
    tw = _sin(c.s, 1.5) * _window(c.s, 0.1, 0.2, 0.8, 0.9)
    c.add("upperarm", z=72 * g, y=-10 * g)
    c.add("lowerarm", y=-25 * g)
    c.add("spine_lower", y=22 * tw)
    c.add("spine_upper", y=18 * tw)
    c.add("pelvis", y=15 * tw)
    c.add("neck", y=-10 * tw)


@_motion("basketball_shot", 45, "a jump shot: knee dip, ball up to the forehead, jump, release")
def _basketball_shot(c: _Clip) -> None:
    t = [0.0, 0.3, 0.5, 0.62, 0.8, 1.0]
    c.add("upperleg", x=_keys(c.s, t, [0, -50, 0, -5, -35, 0]))
    c.add("lowerleg", x=_keys(c.s, t, [0, 65, 0, 10, 45, 0]))
    c.add("foot", x=_keys(c.s, t, [0, 0, 35, 25, 0, 0]))
    c.add("upperarm.R", y=_keys(c.s, t, [0, -80, -88, -88, -60, 0]),
          z=_keys(c.s, t, [0, 90, 125, 135, 70, 0]),
          x=_keys(c.s, t, [0, -60, -50, -20, -10, 0]))  # fmt: skip
    c.add("lowerarm.R", y=_keys(c.s, t, [0, -100, -100, -5, -30, 0]))
    c.add("wrist.R", z=_keys(c.s, t, [0, -40, -45, 50, 20, 0]))
    c.add("upperarm.L", y=_keys(c.s, t, [0, -80, -85, -80, -50, 0]),
          z=_keys(c.s, t, [0, 85, 115, 110, 60, 0]),
          x=_keys(c.s, t, [0, -50, -40, -30, 0, 0]))  # fmt: skip
    c.add("lowerarm.L", y=_keys(c.s, t, [0, -105, -110, -60, -30, 0]))
    c.add("spine_lower", x=_keys(c.s, t, [0, 20, -5, 0, 15, 0]))
    c.flat_feet = True
    c.travel[:, 1] = _flight(c.s, 0.48, 0.7, 0.22)


@_motion("kneel", 60, "kneels down on the right knee and stands up again")
def _kneel(c: _Clip) -> None:
    d = _window(c.s, 0.0, 0.45, 0.6, 1.0)
    c.add("upperleg.L", x=-90 * d, z=5 * d)
    c.add("lowerleg.L", x=90 * d)
    c.add("foot.L", x=0)
    c.add("upperleg.R", x=5 * d)
    c.add("lowerleg.R", x=95 * d)
    c.add("foot.R", x=40 * d)
    c.add("spine_lower", x=10 * d)
    c.add("upperarm.L", y=-40 * d, z=50 * d)
    c.add("lowerarm.L", y=-50 * d)
    c.add("upperarm.R", z=5 * d)
    c.travel[:, 2] = 0.15 * d


#: Names of the 28 test motions (paper: 28 Mixamo motions).
TEST_MOTIONS: tuple[str, ...] = tuple(_SPECS)


def test_motion(name: str) -> Motion:
    """One test motion clip by name (see :data:`TEST_MOTIONS`)."""
    if name not in _SPECS:
        raise ValueError(f"unknown motion {name!r}; motions are {TEST_MOTIONS}")
    spec = _SPECS[name]
    c = _Clip(spec.frames)
    spec.fn(c)
    poses, transl = _finish(c)
    return Motion(name=name, poses=poses, transl=transl, fps=FPS, description=spec.description)


test_motion.__test__ = False  # not a pytest test despite its name


def test_motions() -> list[Motion]:
    """All 28 test motions, in :data:`TEST_MOTIONS` order."""
    return [test_motion(n) for n in TEST_MOTIONS]


test_motions.__test__ = False


def test_frames() -> np.ndarray:
    """Every frame of every test motion, ``(N, 21, 3) float32`` (N = total frames)."""
    return np.concatenate([m.poses for m in test_motions()])


test_frames.__test__ = False


# ---------------------------------------------------------------------------------------------
# Distance between poses
# ---------------------------------------------------------------------------------------------


def _quats(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim != 3 or pose.shape[-1] != 3:
        raise ValueError(f"poses must be (N, J, 3) axis-angle, got {pose.shape}")
    return Rotation.from_rotvec(pose.reshape(-1, 3)).as_quat().reshape(pose.shape[:2] + (4,))


def min_pose_distance(a: np.ndarray, b: np.ndarray, *, chunk: int = 2048) -> np.ndarray:
    """For each pose of ``a``, the distance to the nearest pose of ``b``.

    The distance of two poses is the mean over joints of the geodesic angle between the two
    local rotations, ``d(p, q) = (1/J) sum_j 2 arccos |<q_pj, q_qj>|`` (unit quaternions), in
    degrees: 0 for the same pose, independent of any body's proportions.

    Parameters
    ----------
    a : (N, J, 3) axis-angle poses.
    b : (M, J, 3) axis-angle poses.
    chunk : rows of ``a`` per block (memory: chunk x M x 4 bytes per joint).

    Returns
    -------
    (N,) float32 degrees (float32 arithmetic: about 0.03 degrees of round-off).
    """
    qa, qb = _quats(a).astype(np.float32), _quats(b).astype(np.float32)
    if qa.shape[1] != qb.shape[1]:
        raise ValueError(f"a and b have different joint counts: {qa.shape[1]} vs {qb.shape[1]}")
    if len(qb) == 0:
        raise ValueError("b is empty")
    out = np.empty(len(qa), dtype=np.float32)
    J = qa.shape[1]
    for i in range(0, len(qa), chunk):
        acc = np.zeros((min(chunk, len(qa) - i), len(qb)), dtype=np.float32)
        for j in range(J):
            d = np.abs(qa[i : i + chunk, j] @ qb[:, j].T)
            acc += np.arccos(np.minimum(d, 1.0))
        out[i : i + chunk] = acc.min(axis=1) * (2.0 * 180.0 / np.pi / J)
    return out


# ---------------------------------------------------------------------------------------------
# Training motions (disjoint from the test motions)
# ---------------------------------------------------------------------------------------------


def _keyframe_clip(rng: np.random.Generator) -> np.ndarray:
    """Smooth keyframe interpolation between 3-5 poses of :func:`zptlib.pose.sample_poses`."""
    T = int(rng.integers(MIN_FRAMES, MAX_FRAMES + 1))
    k = int(rng.integers(3, 6))
    keys = zpose.axis_angle_to_euler(zpose.sample_poses(k, seed=int(rng.integers(2**31))))  # (k, J, 3)
    times = np.concatenate([[0.0], np.sort(rng.uniform(0.15, 0.85, k - 2)), [1.0]])
    s = np.linspace(0, 1, T)
    i = np.clip(np.searchsorted(times, s, side="right") - 1, 0, k - 2)
    u = _smoothstep((s - times[i]) / (times[i + 1] - times[i]))[:, None, None]
    # Interpolating inside the (convex) Euler box keeps every frame inside the limits.
    return keys[i] + (keys[i + 1] - keys[i]) * u


def _oscillation_clip(rng: np.random.Generator) -> np.ndarray:
    """Random multi-sine oscillation of every angle around a sampled pose, optionally symmetric."""
    T = int(rng.integers(MIN_FRAMES, MAX_FRAMES + 1))
    centre = zpose.axis_angle_to_euler(zpose.sample_poses(1, seed=int(rng.integers(2**31))))[0]
    s = np.linspace(0, 1, T)[:, None, None]
    span = _HI - _LO
    e = np.broadcast_to(centre, (T, _J, 3)).copy()
    for _ in range(2):
        amp = rng.uniform(0.0, 0.25, size=(_J, 3)) * span
        freq = rng.uniform(0.3, 2.5, size=(_J, 3))
        ph = rng.uniform(0, 1, size=(_J, 3))
        e += amp * np.sin(2 * np.pi * (freq * s + ph))
    if rng.random() < 0.5:
        # Left-right coupled (in phase or in anti-phase), as in many whole-body exercises.
        shift = int(rng.integers(0, 2)) * (T // 2)
        left = [j for j, n in enumerate(skeleton.JOINT_NAMES) if n.endswith(".L")]
        for j in left:
            m = int(skeleton.MIRROR_JOINT[j])
            e[:, m] = np.roll(e[:, j], shift, axis=0) * _MIRROR_SIGN[m]
    return np.clip(e, _LO, _HI)


def train_motions(n_clips: int, seed: int) -> list[Motion]:
    """Training motion clips, disjoint from the test motions.

    Clips alternate between the two generators (keyframe interpolation, oscillation); frames
    nearer than :data:`DISJOINT_THRESHOLD_DEG` to any test frame are dropped (so a clip may have
    fewer than 30 frames; a clip left empty is drawn again).

    Parameters
    ----------
    n_clips : number of clips.
    seed : random seed; same seed, same clips.

    Returns
    -------
    list of :class:`Motion` named ``train-keyframe-0000``, ``train-oscillation-0001``, ...
    with zero root translation.
    """
    if n_clips < 0:
        raise ValueError(f"n_clips must be >= 0, got {n_clips}")
    rng = np.random.default_rng(seed)
    test = test_frames()
    out: list[Motion] = []
    while len(out) < n_clips:
        kind = "keyframe" if len(out) % 2 == 0 else "oscillation"
        e = _keyframe_clip(rng) if kind == "keyframe" else _oscillation_clip(rng)
        poses = zpose.euler_to_axis_angle(e).astype(np.float32)
        keep = min_pose_distance(poses, test) >= DISJOINT_THRESHOLD_DEG
        if not keep.any():
            continue
        poses = poses[keep]
        out.append(Motion(f"train-{kind}-{len(out):04d}", poses, np.zeros((len(poses), 3), np.float32),
                          FPS, f"procedural training clip ({kind})"))  # fmt: skip
    return out


def train_motion_frames(n_clips: int, seed: int) -> np.ndarray:
    """All frames of :func:`train_motions` ``(n_clips, seed)``: ``(N, 21, 3) float32`` axis-angle."""
    clips = train_motions(n_clips, seed)
    if not clips:
        return np.zeros((0, _J, 3), np.float32)
    return np.concatenate([m.poses for m in clips])


# ---------------------------------------------------------------------------------------------
# Strips for notebooks, and the "motions" dataset
# ---------------------------------------------------------------------------------------------


@dataclass
class MotionStrip:
    """A few frames of a clip on a character, for plotting.

    Attributes
    ----------
    name : motion name.
    frames : (n,) int frame indices.
    vertices : (n, V, 3) float32 posed vertices (root translation included).
    faces : (F, 3) int faces.
    joints : (n, J, 3) float32 posed joints.
    """

    name: str
    frames: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray

    def meshes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """One ``(vertices, faces)`` per frame (for :func:`zptlib.viz.show_meshes`)."""
        return [(v, self.faces) for v in self.vertices]


def motion_strip(motion: Motion | str, n_frames: int = 5, character=None) -> MotionStrip:
    """Pose a character (default: the average human) at ``n_frames`` evenly spaced frames."""
    from zptlib.pose import pose_character

    if isinstance(motion, str):
        motion = test_motion(motion)
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    if character is None:
        from data_gen.anny_body import average_human

        character = average_human()
    idx = np.linspace(0, motion.num_frames - 1, n_frames).round().astype(np.int64)
    posed = pose_character(character, motion.poses[idx], motion.transl[idx])
    return MotionStrip(motion.name, idx, posed.vertices.numpy(), np.asarray(character.faces),
                       posed.joints.numpy())  # fmt: skip


def build_motion_set(out_dir, preset: str, seed: int) -> dict:
    """Write ``motions.npz``: the 28 test clips, concatenated, plus a sample of training clips.

    Keys: ``names (C,)``, ``descriptions (C,)``, ``start (C,)``, ``length (C,)`` (frames of clip c
    are ``poses[start[c] : start[c] + length[c]]``), ``poses (N, 21, 3) float32``, ``transl (N, 3)``,
    ``fps``; and ``train_poses (M, 21, 3) float32`` from :func:`train_motion_frames` (``seed``).
    """
    from zptlib.presets import data_preset

    cfg = data_preset(preset)
    motions = test_motions()
    lengths = np.array([m.num_frames for m in motions])
    n_train = 64 if preset == "fast" else 1024
    train = train_motion_frames(n_train, seed)
    out = Path(out_dir)
    np.savez_compressed(
        out / "motions.npz",
        names=np.array([m.name for m in motions]),
        descriptions=np.array([m.description for m in motions]),
        start=np.concatenate([[0], np.cumsum(lengths)[:-1]]),
        length=lengths,
        poses=np.concatenate([m.poses for m in motions]),
        transl=np.concatenate([m.transl for m in motions]),
        fps=np.float32(FPS),
        train_poses=train,
    )
    return {"test_motions": len(motions), "test_frames": int(lengths.sum()), "train_clips": n_train,
            "train_frames": int(len(train)), "eval_frames_per_motion": cfg.eval_frames_per_motion}  # fmt: skip


def load_motion_set(preset: str | None = None) -> list[Motion]:
    """The test motions as stored by the ``motions`` set (built on demand)."""
    from data_gen.build import build, set_dir

    build("motions", preset, quiet=True)
    with np.load(set_dir("motions", preset) / "motions.npz") as z:
        return [
            Motion(str(n), z["poses"][s : s + k], z["transl"][s : s + k], float(z["fps"]), str(d))
            for n, d, s, k in zip(z["names"], z["descriptions"], z["start"], z["length"])
        ]
