"""Quadruped pose space: the named hippo test clips, the test poses and the training poses.

Issue (H) asks for "a few named clips (walk, trot, gallop, sit, lie down, head turn) for the
hippos", 500 test poses and >= 2,000 training poses per training animal, disjoint from the test
clips. This module writes them on :data:`zptlib.core.skeleton.QUADRUPED` the way
:mod:`data_gen.motions` writes the human clips: per-joint Euler curves in the left side's
anatomical meaning, keyframes with smooth-step easing and sinusoids, mirrored to the right side,
clamped to the joint limits and converted to axis-angle.

Angles (left side; see :mod:`zptlib.core.skeleton`): about x, ``+`` bends a forward chain (spine, neck,
head) down, lifts the tail and swings a leg segment back; shoulder / hip flexion (limb forward)
is ``-x``, elbow ``-x``, carpus ``+x``, stifle ``+x``, hock ``-x``. About y, ``+`` turns the neck
to the animal's left and the tail to its right. A ``.R`` joint gets the same numbers with its y-
and z-angles negated (the mirror image through x = 0).

Gaits are written as foot paths, not as angles: each foot has a touch-down phase in the stride
cycle, a stance (the paw flat on the floor, moving back under the body at the body's speed) and
a swing (lifted and carried forward), and a two-bone inverse kinematics in the sagittal plane
turns the path of the carpus / hock into shoulder-elbow (hip-stifle) angles, the elbow bending
back and the stifle forward as in a real limb. The leg proportions and the trunk come from
:func:`reference_rig` (the rest joints of a dog of mean training parameters, in units of its leg
height), so the foot paths are exact for that dog and close for any animal whose legs have
similar proportions (the foot segment is 20-36 % of every family's leg); all lengths of a clip
(stride, lift, travel) are in leg heights, so the same angles make a hippo take proportionally
shorter steps. The spine's pitch is included in the IK (a galloping back moves the shoulders),
its yaw and roll are not.

Root translation: :func:`ground` puts the lowest vertex of a given animal on the floor in every
frame (plus a clip's own lift, the gallop's suspension) and scales the forward travel by the
animal's leg height, so the stance paws do not slide. :func:`quadruped_test_clips` grounds on
:func:`reference_hippo` by default (the clips are the hippos'); pass another animal to ground on it.

Test and training poses
-----------------------
:func:`quadruped_test_poses` takes every frame of the clips (or an even subset if fewer are
asked) and fills up to ``n`` with poses of :func:`zptlib.core.pose.sample_poses` (``skel=QUADRUPED``).
:func:`quadruped_train_poses` mixes independent sampled poses and frames of procedural training
gaits (random footfall phases, duty factor, stride, lift, crouch, spine, neck and tail motion);
every training pose lies at least :data:`DISJOINT_THRESHOLD_DEG` from every test pose by
:func:`zptlib.core.pose.min_pose_distance` (which takes any joint count, so it needs no skeleton).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from data_gen import quadrupeds as quads
from data_gen.clips import bump, keys, sin, smoothstep, window
from data_gen.train_motions import DISJOINT_THRESHOLD_DEG as HUMAN_DISJOINT_THRESHOLD_DEG
from zptlib.core import pose as zpose
from zptlib.core.character import Character
from zptlib.core.pose import FPS, Motion, min_pose_distance
from zptlib.core.skeleton import QUADRUPED as SK

_J = SK.num_joints
_SLOT = [{a: i for i, a in enumerate(lim.seq)} for lim in SK.limits]  # axis -> Euler slot
_LO, _HI = SK.limits_lo, SK.limits_hi
#: Right joints: their y- and z-angles negated (Skeleton.euler_mirror_sign).
MIRROR_SIGN = SK.euler_mirror_sign

#: The training / test disjointness rule for quadruped poses: the human constant (8 degrees of
#: mean geodesic joint-rotation distance). The metric is a per-joint mean, so it does not grow
#: with the joint count, and the quadruped's limit boxes are of the human's size (measured:
#: sampled poses lie at least 11.1 degrees from the nearest clip frame, consecutive clip frames
#: 1.6 degrees apart, median), so the same number separates "another pose" from "the same pose,
#: jittered" for both rigs.
DISJOINT_THRESHOLD_DEG = HUMAN_DISJOINT_THRESHOLD_DEG
#: The four legs, in the order of :class:`GaitParams.footfall`.
LEGS: tuple[str, ...] = ("back.L", "front.L", "back.R", "front.R")
#: How far a paw's toes reach ahead of its foot bone, leg heights (a dog's paw: 1.65 leg
#: thicknesses, data_gen.quadrupeds.build_rig).
TOE = 0.13
#: Kind of the reference rig whose proportions the foot paths are solved for.
REFERENCE_KIND = "dog"


# ---------------------------------------------------------------------------------------------
# The reference rig (leg-height units)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ReferenceRig:
    """Rest joints of the rig the gaits are solved on, in units of its leg height.

    Attributes
    ----------
    joints : (24, 3) float64 rest joint positions; the upper leg joints are at height 1.
    upper, lower, foot : per leg end (``"front"``, ``"back"``), the bone lengths shoulder -> elbow
        -> carpus -> floor (hip -> stifle -> hock -> floor).
    """

    joints: np.ndarray
    upper: dict[str, float]
    lower: dict[str, float]
    foot: dict[str, float]


@functools.lru_cache(maxsize=1)
def reference_rig() -> ReferenceRig:
    """The rig of a :data:`REFERENCE_KIND` of mean training parameters (no mesh is built)."""
    p = {k: 0.5 * (lo + hi) for k, (lo, hi) in quads.TRAIN_RANGES[REFERENCE_KIND].items()}
    p["family"] = REFERENCE_KIND
    jt, _ = quads.build_rig(p)
    leg = jt[SK.joint_index("front_upper.L"), 1]
    jt = jt / leg
    up, lo, ft = {}, {}, {}
    for end in ("front", "back"):
        a, b, c = (jt[SK.joint_index(f"{end}_{seg}.L")] for seg in ("upper", "lower", "foot"))
        up[end], lo[end], ft[end] = float(a[1] - b[1]), float(b[1] - c[1]), float(c[1])
    return ReferenceRig(jt, up, lo, ft)


# ---------------------------------------------------------------------------------------------
# The clip builder
# ---------------------------------------------------------------------------------------------


class EulerCurves:
    """Euler curves of one clip on an animal skeleton (:attr:`skeleton`: the quadruped's here, the
    creature's in :mod:`data_gen.creature_motions`), in left-side anatomical meaning (module docstring).

    Attributes
    ----------
    T : frames.
    s : (T,) clip time in [0, 1].
    e : (T, J, 3) degrees, each joint in its limit sequence's order (left-side meaning).
    travel : (T, 3) root travel in leg heights: forward (z), sideways (x), and a lift (y) that
        :func:`ground` adds on top of the grounding (a gallop's suspension, a run's flight).
    drop : (T,) the root's lowering below the rest height (leg heights) that the leg IK assumes.
    """

    skeleton = SK

    def __init__(self, T: int):
        self.T = T
        self.s = np.linspace(0.0, 1.0, T)
        self.e = np.zeros((T, self.skeleton.num_joints, 3))
        self.travel = np.zeros((T, 3))
        self.drop = np.zeros(T)
        self._slot = [{a: i for i, a in enumerate(lim.seq)} for lim in self.skeleton.limits]

    def add(self, joint: str, x=0.0, y=0.0, z=0.0) -> None:
        """Add angle curves (scalars or (T,) arrays, degrees) to a joint, or to both sides of it."""
        names = [joint] if joint in self.skeleton.joint_names else [f"{joint}.L", f"{joint}.R"]
        for n in names:
            j = self.skeleton.joint_index(n)
            for a, v in (("X", x), ("Y", y), ("Z", z)):
                self.e[:, j, self._slot[j][a]] += v

    def set(self, joint: str, axis: str, v) -> None:
        """Overwrite one angle curve of one joint (degrees)."""
        j = self.skeleton.joint_index(joint)
        self.e[:, j, self._slot[j][axis]] = v

    def get(self, joint: str, axis: str) -> np.ndarray:
        """(T,) one angle curve of one joint (degrees, a view)."""
        j = self.skeleton.joint_index(joint)
        return self.e[:, j, self._slot[j][axis]]

    def spine(self, name: str, x=0.0, y=0.0, z=0.0) -> None:
        """Spread a bend over the chain ``name`` (``"spine"``, ``"neck"``, ``"tail"``) equally."""
        chain = {"spine": ("spine_1", "spine_2", "spine_3"), "neck": ("neck_1", "neck_2"),
                 "tail": ("tail_1", "tail_2", "tail_3", "tail_4")}[name]  # fmt: skip
        for n in chain:
            self.add(
                n, x=np.asarray(x) / len(chain), y=np.asarray(y) / len(chain), z=np.asarray(z) / len(chain)
            )


class QClip(EulerCurves):
    """One quadruped clip's Euler curves (:class:`EulerCurves`) and the quadruped leg IK."""

    def _upper_joint(self, end: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World (y, z) of a leg's upper joint and its parent's world pitch (rad), per frame."""
        rig = reference_rig()
        jt = rig.joints
        chain = ["pelvis"] if end == "back" else ["pelvis", "spine_1", "spine_2", "spine_3"]
        y = np.full(self.T, jt[0, 1]) - self.drop
        z = np.full(self.T, jt[0, 2])
        pitch = np.zeros(self.T)
        for k, n in enumerate(chain):
            pitch = pitch + np.radians(self.get(n, "X"))
            nxt = (
                jt[SK.joint_index(chain[k + 1])]
                if k + 1 < len(chain)
                else jt[SK.joint_index(f"{end}_upper.L")]
            )
            dy, dz = nxt[1] - jt[SK.joint_index(n), 1], nxt[2] - jt[SK.joint_index(n), 2]
            # A rotation by +x sends +z to -y: the sagittal rotation of the rest offset.
            y = y + dy * np.cos(pitch) - dz * np.sin(pitch)
            z = z + dy * np.sin(pitch) + dz * np.cos(pitch)
        return y, z, pitch

    def leg_ik(self, leg: str, forward, height, foot_angle=0.0) -> None:
        """Set a leg's x-angles so that its carpus / hock follows a path (two-bone IK).

        Parameters
        ----------
        leg : ``"front.L"``, ``"back.R"``, ...
        forward : (T,) carpus / hock position along z relative to the upper joint's rest z, in
            leg heights (positive: ahead of it).
        height : (T,) the paw's lift above the floor (0: planted), leg heights.
        foot_angle : (T,) the foot bone's world angle from vertical (degrees, positive: the paw
            trails back); 0 keeps a planted paw flat.

        The rest of the angles of the leg (y, z) are left as they are. Out-of-reach targets
        straighten the leg towards them.
        """
        end, side = leg.split(".")
        rig = reference_rig()
        a, b, f = rig.upper[end], rig.lower[end], rig.foot[end]
        y0, z0, pitch = self._upper_joint(end)
        z_rest = rig.joints[SK.joint_index(f"{end}_upper.L"), 2]
        phi = np.radians(np.broadcast_to(np.asarray(foot_angle, dtype=np.float64), (self.T,)))
        jf = SK.joint_index(f"{end}_foot.L")
        lo, hi = np.radians(_LO[jf, _SLOT[jf]["X"]] + 1), np.radians(_HI[jf, _SLOT[jf]["X"]] - 1)
        for _ in range(4):
            # A paw's toes stick out ahead of the foot bone, so trailing it (+phi) would dig them
            # into the floor: the carpus / hock rises by the toes' drop.
            ty = np.asarray(height) + f * np.cos(phi) + TOE * np.maximum(np.sin(phi), 0.0)
            tz = z_rest + np.asarray(forward) - f * np.sin(phi)
            q, p = -(tz - z0), y0 - ty  # back and down from the upper joint
            d = np.clip(np.hypot(q, p), 1e-6, 0.9995 * (a + b))
            alpha = np.arctan2(q, p)
            gamma = np.arccos(np.clip((a * a + d * d - b * b) / (2 * a * d), -1, 1))
            delta = np.arccos(np.clip((b * b + d * d - a * a) / (2 * b * d), -1, 1))
            if end == "front":  # the elbow points back
                th1, th2 = alpha + gamma, alpha - delta
            else:  # the stifle points forward
                th1, th2 = alpha - gamma, alpha + delta
            # A carpus / hock past its limit tilts the foot bone instead (the paw rolls onto its
            # toes or heel) and the leg is solved again for the moved carpus / hock.
            phi = th2 + np.clip(phi - th2, lo, hi)
        self.set(f"{end}_upper.{side}", "X", np.degrees(th1 - pitch))
        self.set(f"{end}_lower.{side}", "X", np.degrees(th2 - th1))
        self.set(f"{end}_foot.{side}", "X", np.degrees(phi - th2))

    def finish(self) -> np.ndarray:
        """Mirror, clamp to the limits and convert: ``(T, 24, 3) float32`` axis-angle."""
        e = np.clip(self.e * MIRROR_SIGN, _LO, _HI)
        return zpose.euler_to_axis_angle(e, SK).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Gaits
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GaitParams:
    """A symmetric-or-not four-beat gait, in leg heights and stride-cycle phases.

    Attributes
    ----------
    footfall : touch-down phase in [0, 1) of each leg of :data:`LEGS` (LH, LF, RH, RF).
    duty : fraction of the cycle a paw is on the floor (front, back).
    stride : how far a planted paw moves back under the body during its stance (front, back).
    lift : the paw's highest lift in swing (front, back).
    fold : the foot bone's largest trailing angle in swing, degrees (front, back).
    crouch : root lowering below the rest height, so the legs are not straight at mid-stance.
    cycles : stride cycles in the clip.
    reach : the centre of the stance ahead of the upper joint (front, back).
    spine_pitch, spine_phase : the back's flexion (+, arched) amplitude over the chain (degrees)
        and its phase in the cycle (flexed most at that phase).
    spine_yaw : lateral bend amplitude (degrees), once per cycle.
    neck_bob : neck nod amplitude (degrees), twice per cycle.
    tail_sway : tail wag amplitude (degrees), once per cycle.
    neck_carriage, tail_carriage : constant neck / tail x-angles (degrees).
    suspension : flight apex (leg heights) when no paw is planted, 0 for none.
    """

    footfall: tuple[float, float, float, float]
    duty: tuple[float, float]
    stride: tuple[float, float]
    lift: tuple[float, float]
    fold: tuple[float, float] = (40.0, 15.0)
    crouch: float = 0.06
    cycles: float = 2.0
    reach: tuple[float, float] = (0.0, 0.0)
    spine_pitch: float = 0.0
    spine_phase: float = 0.0
    spine_yaw: float = 0.0
    neck_bob: float = 0.0
    tail_sway: float = 0.0
    neck_carriage: float = 0.0
    tail_carriage: float = 0.0
    suspension: float = 0.0


def foot_path(u: np.ndarray, duty: float, stride: float, lift: float) -> tuple[np.ndarray, ...]:
    """(forward, height, swing in [0, 1]) of a paw at stride phase ``u`` (0 = touch-down)."""
    u = np.mod(u, 1.0)
    st = u < duty
    v = np.where(st, 0.0, (u - duty) / (1 - duty))
    fwd = np.where(st, stride * (0.5 - u / duty), stride * (-0.5 + smoothstep(v)))
    # The paw lifts fast and sets down softly: the hump peaks a third into the swing.
    h = np.where(st, 0.0, lift * np.sin(np.pi * v**0.75) ** 2)
    return fwd, h, np.where(st, 0.0, np.sin(np.pi * v))


def gait(c: QClip, g: GaitParams) -> None:
    """Write a gait into a clip: trunk motion first (the legs' IK reads it), then the four legs."""
    ph = g.cycles * c.s
    c.drop[:] = g.crouch
    flex = g.spine_pitch * np.cos(2 * np.pi * (ph - g.spine_phase))
    c.spine("spine", x=flex, y=g.spine_yaw * np.sin(2 * np.pi * ph))
    # The root pitches against half the flexion, so the back arches about its middle instead of
    # the shoulders dropping: rump and shoulders both go down when it flexes.
    c.add("pelvis", x=-0.5 * flex)
    # The head stays level: the neck takes out the back's pitch at the shoulders.
    c.spine("neck", x=g.neck_carriage + g.neck_bob * np.sin(4 * np.pi * ph) - 0.5 * c.get("spine_3", "X") * 3)
    c.add("head", y=-0.5 * g.spine_yaw * np.sin(2 * np.pi * ph))
    c.spine("tail", x=g.tail_carriage, y=g.tail_sway * np.sin(2 * np.pi * (ph - 0.25)))
    planted = np.zeros(c.T, dtype=int)
    speed = np.mean([g.stride[i] / g.duty[i] for i in range(2)])  # leg heights per cycle
    for leg, t0 in zip(LEGS, g.footfall):
        i = 0 if leg.startswith("front") else 1
        fwd, h, sw = foot_path(ph - t0, g.duty[i], g.stride[i], g.lift[i])
        planted += h == 0
        c.leg_ik(leg, g.reach[i] + fwd, h, g.fold[i] * sw)
    c.travel[:, 2] = speed * ph
    if g.suspension > 0:
        # Airborne frames (no paw planted) rise on a smooth hump over each run of them.
        air = (planted == 0).astype(np.float64)
        k = np.hanning(max(3, int(0.12 * c.T / g.cycles)) | 1)
        c.travel[:, 1] = g.suspension * np.convolve(air, k / k.sum(), mode="same")


WALK = GaitParams(
    # Lateral sequence: LH, LF, RH, RF, a quarter cycle apart; three paws down most of the time.
    footfall=(0.0, 0.25, 0.5, 0.75), duty=(0.7, 0.72), stride=(0.5, 0.5), lift=(0.12, 0.1),
    crouch=0.05, cycles=2.0, spine_yaw=4.0, neck_bob=3.0, tail_sway=10.0, neck_carriage=5.0,
)  # fmt: skip
TROT = GaitParams(
    # Diagonal pairs: LH with RF, RH with LF, half a cycle apart.
    footfall=(0.0, 0.5, 0.5, 0.0), duty=(0.55, 0.55), stride=(0.6, 0.6), lift=(0.2, 0.16),
    fold=(40.0, 20.0), crouch=0.07, cycles=2.0, spine_yaw=2.0, neck_bob=2.0, tail_sway=6.0,
    tail_carriage=10.0,
)  # fmt: skip
GALLOP = GaitParams(
    # Rotary gallop (dog): LH, RH, RF, LF round the body; the back flexes when the hind legs
    # reach under it (gathered suspension) and extends as the fore legs reach out.
    footfall=(0.0, 0.5, 0.1, 0.4), duty=(0.3, 0.32), stride=(0.9, 0.9), lift=(0.3, 0.25),
    fold=(60.0, 30.0), crouch=0.08, cycles=2.0, reach=(0.12, -0.1), spine_pitch=14.0,
    spine_phase=0.95, neck_bob=4.0, tail_sway=4.0, tail_carriage=15.0, suspension=0.08,
)  # fmt: skip


# ---------------------------------------------------------------------------------------------
# The named test clips
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Spec:
    frames: int
    description: str
    fn: Callable[[QClip], None] = field(repr=False)


_SPECS: dict[str, _Spec] = {}


def _clip(name: str, frames: int, description: str):
    def deco(fn):
        _SPECS[name] = _Spec(frames, description, fn)
        return fn

    return deco


def _stand(c: QClip) -> None:
    """All four legs planted under their joints (the IK's straight stance at the clip's drop)."""
    for leg in LEGS:
        c.leg_ik(leg, np.zeros(c.T), np.zeros(c.T))


@_clip("walk", 72, "two strides of a lateral-sequence walk (LH, LF, RH, RF) forward along +z")
def _walk(c: QClip) -> None:
    gait(c, WALK)


@_clip("trot", 48, "two strides of a trot: diagonal pairs (LH + RF, RH + LF) half a cycle apart")
def _trot(c: QClip) -> None:
    gait(c, TROT)


@_clip("gallop", 40, "two strides of a rotary gallop (LH, RH, RF, LF), the back flexing and extending")
def _gallop(c: QClip) -> None:
    gait(c, GALLOP)


@_clip("sit", 60, "sits down on its haunches: hind legs folded, front legs straight, spine pitched up")
def _sit(c: QClip) -> None:
    d = smoothstep((c.s - 0.05) / 0.5)
    c.add("pelvis", x=-20 * d)
    c.spine("spine", x=-18 * d)
    # Sitting up, it looks up and about: the head raised, then turned to its right.
    look = keys(c.s, [0, 0.55, 0.7, 0.85, 1.0], [0, 0, 1, 1, 0.5])
    c.spine("neck", x=30 * d - 20 * bump(c.s, 0.5, 1.0), y=-50 * look)
    c.add("head", x=5 * d - 15 * bump(c.s, 0.5, 1.0), y=-15 * look)
    c.add("back_upper", x=-75 * d, z=8 * d)
    c.add("back_lower", x=125 * d)
    c.add("back_foot", x=-110 * d)
    # Front legs straight and vertical in the world: the shoulders take out the trunk's pitch.
    c.add("front_upper", x=38 * d)
    c.add("front_foot", x=-5 * d)
    # Sitting, the tail lies along the floor curled round to the left.
    c.spine("tail", x=-25 * d, y=-80 * d)


@_clip("lie_down", 75, "lies down: folds the hind legs under, slides the forelegs forward, lowers the belly")
def _lie_down(c: QClip) -> None:
    # As a dog does it: sits first (hind legs folding, the trunk pitched up on straight fore legs),
    # then walks the fore legs down and forward until the chest is level on the floor.
    h = smoothstep((c.s - 0.05) / 0.4)
    f = smoothstep((c.s - 0.25) / 0.5)
    pitch = h * (1 - f)
    c.add("pelvis", x=-15 * pitch)
    # Lying, the chest tips down onto the forearms (the back's +x) and the folded legs splay out
    # beside the trunk (hips and shoulders abducted), so the belly, not the stacked leg bones,
    # comes down to the floor.
    c.spine("spine", x=-10 * pitch + 8 * f)
    c.add("back_upper", x=-75 * h - 10 * f, z=8 * h + 12 * f)
    c.add("back_lower", x=125 * h + 5 * f)
    c.add("back_foot", x=-110 * h - 18 * f)
    c.add("front_upper", x=25 * pitch + 58 * f, z=25 * f)
    c.add("front_lower", x=-138 * f)
    c.add("front_foot", x=-5 * pitch - 15 * f)
    c.spine("neck", x=25 * pitch + 10 * f - 15 * bump(c.s, 0.8, 1.0))
    c.spine("tail", x=-20 * h)


@_clip("head_turn", 60, "standing, turns the head to its left, then to its right, looks down, and back")
def _head_turn(c: QClip) -> None:
    # Looking back at its flank bends the whole body into a C (neck, back and tail to the same
    # side); the pelvis turns the other way by half the back's bend, so the shoulders stay over
    # the fore paws.
    turn = keys(c.s, [0, 0.2, 0.35, 0.6, 0.75, 1.0], [0, 1, 1, -1, -1, 0])
    nod = keys(c.s, [0, 0.75, 0.85, 0.95, 1.0], [0, 0, 1, 1, 0])
    c.spine("neck", y=72 * turn, x=40 * nod)
    c.add("head", y=18 * turn, z=-10 * turn, x=20 * nod)
    c.spine("spine", y=36 * turn)
    c.add("pelvis", y=-18 * turn)
    c.spine("tail", y=-120 * turn)
    c.add("jaw", x=10 * bump(c.s, 0.3, 0.5))


@_clip("tail_wag", 48, "standing, wags the tail and the rump four times, head raised")
def _tail_wag(c: QClip) -> None:
    w = window(c.s, 0.0, 0.15, 0.85, 1.0)
    wag = w * sin(c.s, 4.0)
    c.spine("tail", x=110 * w, y=140 * wag)
    # The rump swings against the tail and the back bends it back, so the shoulders stay.
    c.add("pelvis", y=20 * wag)
    c.spine("spine", y=-20 * wag)
    c.spine("neck", x=-20 * w, y=10 * wag)
    c.add("head", x=-10 * w, z=8 * wag)


#: Names of the quadruped test clips.
QUADRUPED_CLIPS: tuple[str, ...] = tuple(_SPECS)


@dataclass(frozen=True)
class ScriptedClip:
    """A clip before grounding.

    Attributes
    ----------
    name, description : as :class:`~zptlib.core.pose.Motion`'s.
    poses : (T, 24, 3) float32 axis-angle.
    travel : (T, 3) float64 root travel in leg heights (y: lift above the grounded height).
    """

    name: str
    description: str
    poses: np.ndarray
    travel: np.ndarray


@functools.lru_cache(maxsize=None)
def scripted_clip(name: str) -> ScriptedClip:
    """One clip's poses and travel (cached: the arrays are shared, do not write into them)."""
    if name not in _SPECS:
        raise ValueError(f"unknown quadruped clip {name!r}; clips are {QUADRUPED_CLIPS}")
    spec = _SPECS[name]
    c = QClip(spec.frames)
    spec.fn(c)
    poses = c.finish()
    poses.flags.writeable = False
    return ScriptedClip(name, spec.description, poses, c.travel)


def leg_height(character: Character) -> float:
    """Mean rest height (metres) of the four upper leg joints above the lowest vertex."""
    if character.skeleton is not SK:
        raise ValueError(f"need a quadruped character, got skeleton {character.skeleton.name!r}")
    legs = [SK.joint_index(f"{e}_upper.{s}") for e in ("front", "back") for s in ("L", "R")]
    return float(character.joints[legs, 1].mean() - character.vertices[:, 1].min())


def ground(clip: ScriptedClip, character: Character) -> Motion:
    """The clip as a :class:`~zptlib.core.pose.Motion` whose root translation suits ``character``.

    Parameters
    ----------
    clip : a :class:`ScriptedClip` (:func:`scripted_clip`).
    character : a quadruped (``skeleton=QUADRUPED``).

    Returns
    -------
    Motion with ``transl`` (T, 3) float32: the travel times the animal's :func:`leg_height`
    (so planted paws do not slide), and vertically the offset that puts the lowest posed vertex
    on y = 0 in every frame, plus the clip's lift.
    """
    L = leg_height(character)
    with torch.no_grad():
        v = zpose.pose_character(character, np.array(clip.poses)).vertices.numpy()
    transl = clip.travel * L
    transl[:, 1] += -v[..., 1].min(axis=1)
    return Motion(clip.name, np.array(clip.poses), transl.astype(np.float32), FPS, clip.description)


@functools.lru_cache(maxsize=1)
def reference_hippo() -> Character:
    """The hippo the clips are grounded on by default: ``sample_hippos(1, seed=0)[0]``."""
    return quads.sample_hippos(1, seed=0)[0]


def quadruped_test_clip(name: str, character: Character | None = None) -> Motion:
    """One named test clip, grounded on ``character`` (default :func:`reference_hippo`)."""
    return ground(scripted_clip(name), reference_hippo() if character is None else character)


def quadruped_test_clips(character: Character | None = None) -> list[Motion]:
    """The named hippo test clips (:data:`QUADRUPED_CLIPS`), grounded on ``character``.

    Parameters
    ----------
    character : the animal the root translation is made for (default :func:`reference_hippo`);
        the poses do not depend on it.

    Returns
    -------
    list of :class:`~zptlib.core.pose.Motion`: poses (T, 24, 3) float32 inside QUADRUPED's limits,
    transl (T, 3) float32 metres, 40-90 frames at :data:`zptlib.core.pose.FPS`.
    """
    return [quadruped_test_clip(n, character) for n in QUADRUPED_CLIPS]


def clip_frames() -> np.ndarray:
    """Every frame of every test clip, ``(N, 24, 3) float32`` (N = total frames)."""
    return np.concatenate([scripted_clip(n).poses for n in QUADRUPED_CLIPS])


# ---------------------------------------------------------------------------------------------
# Test and training poses
# ---------------------------------------------------------------------------------------------


@dataclass
class QuadrupedTestPoses:
    """The quadruped test poses.

    Attributes
    ----------
    poses : (n, 24, 3) float32 axis-angle.
    source : (n,) str, the clip a pose comes from, or ``"sampled"``.
    frame : (n,) int64 frame index in that clip (-1 for sampled poses).
    """

    poses: np.ndarray
    source: np.ndarray
    frame: np.ndarray


def quadruped_test_poses(n: int = 500, seed: int = 0) -> QuadrupedTestPoses:
    """``n`` test poses: the clips' frames first, then independent sampled poses.

    If ``n`` is smaller than the clips' frame count, evenly spaced clip frames are taken; the
    rest (``n`` - frames, 97 of the default 500) come from :func:`zptlib.core.pose.sample_poses`
    ``(skel=QUADRUPED)`` with ``seed``, so the test set has both the named behaviours and poses of
    the whole limit box.

    Parameters
    ----------
    n : number of poses (positive).
    seed : non-negative seed of the sampled part; same seed, same poses.
    """
    if not isinstance(n, (int, np.integer)) or n <= 0:
        raise ValueError(f"n must be a positive int, got {n!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    names = np.concatenate([[c] * scripted_clip(c).poses.shape[0] for c in QUADRUPED_CLIPS])
    frames = np.concatenate([np.arange(scripted_clip(c).poses.shape[0]) for c in QUADRUPED_CLIPS])
    poses = clip_frames()
    if n < len(poses):
        keep = np.unique(np.linspace(0, len(poses) - 1, n).round().astype(int))
        poses, names, frames = poses[keep], names[keep], frames[keep]
    k = n - len(poses)
    sampled = zpose.sample_poses(k, seed=int(seed), skel=SK)
    return QuadrupedTestPoses(
        poses=np.concatenate([poses, sampled]).astype(np.float32),
        source=np.concatenate([names, ["sampled"] * k]).astype(str),
        frame=np.concatenate([frames, -np.ones(k, dtype=np.int64)]).astype(np.int64),
    )


def _random_gait(rng: np.random.Generator, T: int) -> GaitParams:
    """A gait of random footfall phases, duty, stride, lift and trunk motion."""
    u = rng.uniform
    return GaitParams(
        footfall=tuple(float(x) for x in u(0, 1, 4)),
        duty=(u(0.3, 0.8), u(0.3, 0.8)),
        stride=(u(0.1, 0.9), u(0.1, 0.9)),
        lift=(u(0.03, 0.3), u(0.03, 0.3)),
        fold=(u(0, 90), u(0, 30)),
        crouch=u(0.0, 0.15),
        cycles=u(0.7, 2.5),
        reach=(u(-0.1, 0.15), u(-0.15, 0.1)),
        spine_pitch=u(-15, 15),
        spine_phase=u(0, 1),
        spine_yaw=u(-10, 10),
        neck_bob=u(-6, 6),
        tail_sway=u(-40, 40),
        neck_carriage=u(-30, 40),
        tail_carriage=u(-30, 40),
    )


def _random_gait_frames(rng: np.random.Generator) -> np.ndarray:
    """Frames of one procedural training gait, with a random sampled pose blended into the head,
    neck and tail (the test gaits keep them near rest)."""
    T = int(rng.integers(30, 61))
    c = QClip(T)
    gait(c, _random_gait(rng, T))
    centre = zpose.axis_angle_to_euler(zpose.sample_poses(1, seed=int(rng.integers(2**31)), skel=SK), SK)[0]
    free = [SK.joint_index(n) for n in SK.joint_names if n.startswith(("neck", "head", "jaw", "tail"))]
    # The sampled pose is in the right side's own angles; unmirror it into left-side meaning.
    c.e[:, free] += (centre * MIRROR_SIGN)[free]
    return c.finish()


def quadruped_train_poses(n: int, seed: int, *, gait_fraction: float = 0.5) -> np.ndarray:
    """``n`` training poses, each at least :data:`DISJOINT_THRESHOLD_DEG` from every test pose.

    Parameters
    ----------
    n : number of poses (>= 0); issue (H) asks for >= 2,000 per training animal, so call with
        ``seed`` = the animal's index for an independent set per animal.
    seed : non-negative seed; same seed, same poses.
    gait_fraction : the share of frames of procedural training gaits (:class:`GaitParams` drawn
        at random); the rest are :func:`zptlib.core.pose.sample_poses` ``(skel=QUADRUPED)``.

    Returns
    -------
    (n, 24, 3) float32 axis-angle poses inside QUADRUPED's limits, gait frames first.
    """
    if not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative int, got {n!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if not 0.0 <= gait_fraction <= 1.0:
        raise ValueError(f"gait_fraction must be in [0, 1], got {gait_fraction!r}")
    rng = np.random.default_rng([int(seed), 4242])
    test = quadruped_test_poses().poses
    n_gait = int(round(gait_fraction * n))
    out, have = [], 0
    while have < n_gait:
        p = _random_gait_frames(rng)
        p = p[min_pose_distance(p, test) >= DISJOINT_THRESHOLD_DEG][: n_gait - have]
        out.append(p)
        have += len(p)
    while have < n:
        p = zpose.sample_poses(2 * (n - have), seed=int(rng.integers(2**31)), skel=SK)
        p = p[min_pose_distance(p, test) >= DISJOINT_THRESHOLD_DEG][: n - have]
        out.append(p)
        have += len(p)
    return np.concatenate(out).astype(np.float32) if out else np.zeros((0, _J, 3), np.float32)


# ---------------------------------------------------------------------------------------------
# The strip figure
# ---------------------------------------------------------------------------------------------


def _side_view(ax, v: np.ndarray, f: np.ndarray, colors: np.ndarray, dz: float) -> None:
    """Painter's-algorithm side view (from the animal's left, +x) of a posed mesh, shifted by dz."""
    from matplotlib.collections import PolyCollection

    tri = v[f].astype(np.float64)
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    vis = nrm[:, 0] > 0
    order = np.argsort(tri[vis, :, 0].mean(1))  # far (low x) faces first
    light = np.array([0.6, 0.7, 0.35]) / np.linalg.norm([0.6, 0.7, 0.35])
    shade = 0.35 + 0.65 * np.clip(nrm[vis] @ light, 0, 1)
    fc = np.clip(colors[vis][:, :3] * shade[:, None], 0, 1)[order]
    uv = tri[vis][order][..., [2, 1]] + [dz, 0.0]
    ax.add_collection(PolyCollection(uv, facecolors=fc, edgecolors=fc, linewidths=0.2))


def clip_strip(path: str | Path, character: Character | None = None, frames: int = 5, dpi: int = 72) -> Path:
    """Write a PNG strip: an animal posed by LBS at ``frames`` evenly spaced frames of every clip.

    Parameters
    ----------
    path : output ``.png`` path (its directory must exist).
    character : the animal (default: ``sample_quadrupeds("dog", 1, seed=0)[0]``), grounded on
        itself (:func:`ground`).
    frames : frames per clip (>= 2).

    Returns
    -------
    The path written. One row per clip, side view from the animal's left, coloured by part,
    the floor drawn at y = 0; each frame's forward travel is taken out so the frames line up.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"directory {path.parent} does not exist")
    if frames < 2:
        raise ValueError(f"frames must be >= 2, got {frames}")
    c = quads.sample_quadrupeds("dog", 1, seed=0)[0] if character is None else character
    cmap = plt.get_cmap("tab20")
    colors = np.array([cmap(k % 20) for k in range(SK.num_parts)])[c.part_labels()[c.faces[:, 0]]]
    clips = quadruped_test_clips(c)
    fig, axes = plt.subplots(len(clips), 1, figsize=(1.9 * frames + 1, 1.5 * len(clips)))
    gap = 1.25
    for ax, m in zip(axes, clips):
        idx = np.linspace(0, m.num_frames - 1, frames).round().astype(int)
        with torch.no_grad():
            v = zpose.pose_character(c, m.poses[idx], m.transl[idx]).vertices.numpy()
        for k, i in enumerate(idx):
            # Each frame is drawn at its own slot: the travel is taken out (the tests check it).
            _side_view(ax, v[k], c.faces, colors, k * gap - m.transl[i, 2])
            ax.text(k * gap, -0.12, f"{i}", ha="center", fontsize=7)
        hi = max(0.9, float(v[..., 1].max()) + 0.05)
        ax.plot([-0.8, (frames - 1) * gap + 1.2], [0, 0], color="0.4", lw=0.8)
        ax.set_xlim(-0.8, (frames - 1) * gap + 1.2)
        ax.set_ylim(-0.16, hi)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.set_title(f"{m.name} ({m.num_frames} frames)", fontsize=8, loc="left")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m data_gen.quadruped_motions --train-poses PATH.npz [--n N] [--seed S]
    [--gait-fraction F]``: write :func:`quadruped_train_poses` as an ``.npz`` with a ``poses`` array,
    what ``python -m zptlib.train.train_pose_prior --skeleton quadruped --extra-poses PATH.npz`` reads."""
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m data_gen.quadruped_motions", description=main.__doc__.split("\n")[0]
    )
    ap.add_argument("--train-poses", type=Path, required=True, help="output .npz (refused if it exists)")
    ap.add_argument("--n", type=int, default=50_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--gait-fraction", type=float, default=1.0, help="share of gait frames (the rest sampled)"
    )
    args = ap.parse_args(argv)
    if args.train_poses.exists():
        ap.error(f"{args.train_poses} exists; remove it first")
    poses = quadruped_train_poses(args.n, args.seed, gait_fraction=args.gait_fraction)
    args.train_poses.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.train_poses, poses=poses)
    print(f"wrote {args.train_poses}: {poses.shape}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
