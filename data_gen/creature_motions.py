"""Creature pose space: the named test clips, the test poses and the training poses.

The two-legged counterpart of :mod:`data_gen.quadruped_motions`, on
:data:`zptlib.core.skeleton.CREATURE` (issue (W)): per-joint Euler curves in the left side's
anatomical meaning, keyframes with smooth-step easing and sinusoids, mirrored to the right side,
clamped to the joint limits and converted to axis-angle.

Angles (left side; ``_CREATURE_LIMITS_LEFT`` in :mod:`zptlib.core.skeleton`): about x, ``+`` bends a
forward chain (pelvis, spine, neck, head) down and lifts the tail; ``-x`` swings an arm forward /
up and the thigh forward (hip flexion), ``+x`` folds the knee (shin back), ``-x`` at the ankle
brings the metatarsus forward. About y, ``+`` turns a forward chain to the creature's left. A ``.R``
joint gets the same numbers with its y- and z-angles negated (``CREATURE.euler_mirror_sign``).

The legs are written as foot paths, as the quadruped's: each foot has a touch-down phase, a
stance (the toes flat on the floor, moving back under the body at its speed) and a swing (lifted,
the metatarsus trailing, carried forward), and a sagittal two-bone inverse kinematics turns the
path of the ankle into hip and knee angles, the knee pointing forward as in a bird. The
metatarsus's world angle is given (its rest angle in stance, so the toes stay flat; trailing in
swing; tipped forward in a crouch) and the ankle angle follows from it. The proportions come
from :func:`reference_rig`, the rest joints of :func:`data_gen.creatures.average_creature`'s
parameters in units of its hip height, so the paths are exact for the average creature and close
for the others; all lengths of a clip (stride, lift, travel) are in leg (hip) heights.

Root translation: :func:`ground` puts the lowest vertex of a given creature on the floor in every
frame (plus a clip's own lift, the run's flight phase) and scales the forward travel by the
creature's :func:`leg_height`. :func:`creature_test_clips` grounds on the average creature by
default.

Test and training poses
-----------------------
:func:`creature_test_poses` takes every frame of the clips in :data:`CLIPS` order and fills up to
``n`` with :func:`zptlib.core.pose.sample_poses` ``(skel=CREATURE)``. :func:`creature_train_poses`
mixes frames of random procedural gaits (stride, speed, duty, knee fold, crouch, body lean, tail,
neck and arm motion) with sampled poses; every training pose lies at least
:data:`DISJOINT_THRESHOLD_DEG` (the quadruped's rule) from every test pose.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Callable

import numpy as np
import torch

from data_gen import creatures as cr
from data_gen import quadrupeds as quads
from data_gen.clips import bump, keys, sin, smoothstep, window
from data_gen.quadruped_motions import DISJOINT_THRESHOLD_DEG, EulerCurves, foot_path
from zptlib.core import pose as zpose
from zptlib.core.character import Character
from zptlib.core.pose import FPS, Motion, min_pose_distance
from zptlib.core.skeleton import CREATURE as SK

__all__ = ["CLIPS", "DISJOINT_THRESHOLD_DEG", "ScriptedClip", "scripted_clip", "ground", "leg_height",
           "reference_creature", "creature_test_clip", "creature_test_clips", "clip_frames",
           "CreatureTestPoses", "creature_test_poses", "creature_train_poses", "clip_strip", "main"]  # fmt: skip

_J = SK.num_joints
_SLOT = [{a: i for i, a in enumerate(lim.seq)} for lim in SK.limits]  # axis -> Euler slot
_LO, _HI = SK.limits_lo, SK.limits_hi
#: Right joints: their y- and z-angles negated.
MIRROR_SIGN = SK.euler_mirror_sign
SIDES = ("L", "R")


# ---------------------------------------------------------------------------------------------
# The reference rig (hip-height units)
# ---------------------------------------------------------------------------------------------


def _average_params() -> dict:
    """The parameters of :func:`data_gen.creatures.average_creature` (same recipe)."""
    p: dict = {"family": "raptor", "split": "train", "seed": 0}
    for k in cr.PARAMETERS:
        p[k] = float(np.mean([np.mean(cr.TRAIN_RANGES[f][k]) for f in cr.FAMILIES]))
    return p


@dataclass(frozen=True)
class ReferenceRig:
    """The leg of the rig the gaits are solved on, in units of its hip height (floor at y = 0).

    Attributes
    ----------
    joints : (24, 3) float64 rest joints; the hips are at height 1.
    thigh, shin, meta : bone lengths hip -> knee -> ankle -> ball of the foot.
    toe : toe length along the floor ahead of the ball; toe_r: the toe's radius (the ball's height).
    rest : rest world angles (rad) of thigh, shin and metatarsus from straight down, ``+`` = back.
    ball_z : rest z of the ball of the foot.
    """

    joints: np.ndarray
    thigh: float
    shin: float
    meta: float
    toe: float
    toe_r: float
    rest: tuple[float, float, float]
    ball_z: float


@functools.lru_cache(maxsize=1)
def reference_rig() -> ReferenceRig:
    """The average creature's rest rig (no mesh is built), scaled to hip height 1."""
    p = _average_params()
    jt, _, _ = cr.build_rig(p)
    j = SK.joint_index
    H = float(jt[j("back_upper.L"), 1])
    jt = jt / H
    hip, knee, ankle = (jt[j(f"back_{s}.L")] for s in ("upper", "lower", "foot"))
    # The ball of the foot, as build_rig places it: its toe axis lies one toe radius above the floor.
    toe_r = max(0.4 * p["leg_thickness"], 2.5 * cr.GRID_STEP) / H
    am = np.radians(p["meta_angle"])
    meta = (ankle[1] - toe_r) / np.cos(am)

    def back(a, b):  # a segment's world angle from straight down, + = back (-z)
        return float(np.arctan2(-(b[2] - a[2]), -(b[1] - a[1])))

    return ReferenceRig(
        joints=jt,
        thigh=float(np.linalg.norm(knee - hip)),
        shin=float(np.linalg.norm(ankle - knee)),
        meta=float(meta),
        toe=p["toe_length"] / H,
        toe_r=float(toe_r),
        rest=(back(hip, knee), back(knee, ankle), -float(am)),
        ball_z=float(ankle[2] + meta * np.sin(am)),
    )


# ---------------------------------------------------------------------------------------------
# The clip builder
# ---------------------------------------------------------------------------------------------


class CClip(EulerCurves):
    """One creature clip's Euler curves (:class:`data_gen.quadruped_motions.EulerCurves` on the creature
    skeleton, whose joints and Euler sequences are the quadruped's) and the creature leg IK;
    ``travel`` is (sideways, a lift the run's flight adds, forward), ``drop`` the root's lowering the IK
    assumes."""

    skeleton = SK

    def chain(self, name: str, x=0.0, y=0.0, z=0.0) -> None:
        """Spread a bend over the chain ``name`` (``"spine"``, ``"neck"``, ``"tail"``) equally."""
        self.spine(name, x=x, y=y, z=z)

    def legs_yaw(self, yaw) -> None:
        """Turn both legs by ``yaw`` degrees about the vertical (in world terms, not mirrored):
        with ``-pelvis yaw`` the planted feet keep their heading while the body turns on them."""
        self.add("back_upper.L", y=yaw)
        self.add("back_upper.R", y=-np.asarray(yaw))  # the mirror sign flips it back

    def leg_ik(self, side: str, forward, height, meta_angle=0.0) -> None:
        """Set a leg's x-angles so that its ball of the foot follows a path (two-bone IK).

        Parameters
        ----------
        side : ``"L"`` or ``"R"``.
        forward : (T,) the ball's z relative to its rest z, leg heights (positive: ahead).
        height : (T,) the foot's lift above the floor (0: planted), leg heights.
        meta_angle : (T,) the metatarsus's world angle relative to its rest one, degrees
            (``+``: trailing back, the toes point down; ``-``: tipped forward, the heel lowered).

        The hip and knee solve the ankle's position (knee forward); the ankle angle follows from
        the metatarsus angle, which gives way where the ankle would leave its limits. The pelvis's
        pitch and :attr:`drop` are included; yaw and roll are not. Out-of-reach targets straighten
        the leg towards them.
        """
        rig = reference_rig()
        jt = rig.joints
        a, b, m = rig.thigh, rig.shin, rig.meta
        r1, r2, r3 = rig.rest
        pitch = np.radians(self.get("pelvis", "X"))
        j0, jh = SK.joint_index("pelvis"), SK.joint_index(f"back_upper.{side}")
        dy, dz = jt[jh, 1] - jt[j0, 1], jt[jh, 2] - jt[j0, 2]
        # A rotation by +x sends +z to -y: the hip's rest offset from the pelvis, pitched.
        y0 = jt[j0, 1] - self.drop + dy * np.cos(pitch) - dz * np.sin(pitch)
        z0 = jt[j0, 2] + dy * np.sin(pitch) + dz * np.cos(pitch)
        phi = r3 + np.radians(np.broadcast_to(np.asarray(meta_angle, dtype=np.float64), (self.T,)))
        ja = SK.joint_index(f"back_foot.{side}")
        lo, hi = np.radians(_LO[ja, _SLOT[ja]["X"]] + 1), np.radians(_HI[ja, _SLOT[ja]["X"]] - 1)
        h = np.asarray(height, dtype=np.float64)
        for _ in range(4):
            # A trailing metatarsus tips the toes down: the ball rises so their tips clear the floor.
            ty = h + rig.toe_r + rig.toe * np.maximum(np.sin(phi - r3), 0.0)
            tz = rig.ball_z + np.asarray(forward)
            ay, az = ty + m * np.cos(phi), tz + m * np.sin(phi)  # the ankle, above / behind the ball
            q, p = -(az - z0), y0 - ay  # back and down from the hip
            d = np.clip(np.hypot(q, p), 1e-6, 0.9995 * (a + b))
            alpha = np.arctan2(q, p)
            gamma = np.arccos(np.clip((a * a + d * d - b * b) / (2 * a * d), -1, 1))
            delta = np.arccos(np.clip((b * b + d * d - a * a) / (2 * b * d), -1, 1))
            th1, th2 = alpha - gamma, alpha + delta  # the knee points forward
            phi = r3 + (th2 - r2) + np.clip((phi - r3) - (th2 - r2), lo, hi)
        self.set(f"back_upper.{side}", "X", np.degrees((th1 - r1) - pitch))
        self.set(f"back_lower.{side}", "X", np.degrees((th2 - r2) - (th1 - r1)))
        self.set(f"back_foot.{side}", "X", np.degrees((phi - r3) - (th2 - r2)))

    def stand(self, meta_angle=0.0) -> None:
        """Both feet planted at their rest places (under the clip's drop and pelvis pitch)."""
        for s in SIDES:
            self.leg_ik(s, np.zeros(self.T), np.zeros(self.T), meta_angle)

    def finish(self) -> np.ndarray:
        """Mirror, clamp to the limits and convert: ``(T, 24, 3) float32`` axis-angle."""
        e = np.clip(self.e * MIRROR_SIGN, _LO, _HI)
        return zpose.euler_to_axis_angle(e, SK).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Gaits
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GaitParams:
    """A biped gait, in leg heights, stride-cycle phases and degrees.

    Attributes
    ----------
    duty : fraction of the cycle a foot is on the floor (> 0.5 walks, < 0.5 runs with flight).
    stride : how far a planted foot moves back under the body during its stance.
    lift : the foot's highest lift in swing.
    fold : the metatarsus's largest trailing angle in swing (folds the knee and ankle).
    crouch : root lowering below the rest height (bent stance legs).
    cycles : stride cycles in the clip.
    right_phase : the right foot's touch-down phase (0.5: alternating, half a cycle apart).
    reach : the centre of the stance ahead of the rest foot.
    lean : constant forward pitch of the body on the hips (pelvis +x).
    bob : extra root lowering at each double support / touch-down (twice per cycle).
    pitch_bob : body pitch oscillation, twice per cycle.
    yaw_sway : pelvis yaw, once per cycle (turns towards the stance leg).
    tail_sway : tail swing (y over the chain), once per cycle, against the pelvis.
    tail_carriage, neck_carriage : constant tail / neck x-angles over their chains.
    neck_bob : neck nod (x over the chain), twice per cycle, against the body's bob.
    arm_swing : shoulder x swing, once per cycle, each arm with the opposite leg.
    suspension : flight apex (leg heights) when no foot is planted, 0 for none.
    """

    duty: float = 0.6
    stride: float = 0.55
    lift: float = 0.12
    fold: float = 30.0
    crouch: float = 0.05
    cycles: float = 2.0
    right_phase: float = 0.5
    reach: float = 0.0
    lean: float = 0.0
    bob: float = 0.02
    pitch_bob: float = 2.0
    yaw_sway: float = 4.0
    tail_sway: float = 30.0
    tail_carriage: float = 0.0
    neck_carriage: float = 0.0
    neck_bob: float = 6.0
    arm_swing: float = 10.0
    suspension: float = 0.0


def gait(c: CClip, g: GaitParams, heading=None) -> None:
    """Write a gait into a clip: body motion first (the legs' IK reads the pelvis pitch and drop),
    then the two legs, then the forward travel (along ``heading``, (T,) degrees of yaw, if given)."""
    # Integer frames per cycle repeat exactly: phase t / T, not t / (T - 1).
    ph = g.cycles * np.arange(c.T) / c.T
    w2 = np.cos(4 * np.pi * ph)  # +1 at each touch-down (double support), twice per cycle
    c.drop[:] = g.crouch + g.bob * 0.5 * (1 + w2)
    c.add("pelvis", x=g.lean + g.pitch_bob * w2, y=g.yaw_sway * np.sin(2 * np.pi * (ph + 0.25)))
    # The neck holds the head steady: it takes out the body's lean and nods against the bob.
    c.chain("neck", x=g.neck_carriage - 0.8 * g.lean - g.neck_bob * w2)
    c.add("head", x=-0.2 * g.lean, y=-g.yaw_sway * np.sin(2 * np.pi * (ph + 0.25)))
    # The tail swings against the hips (balance) and stays level as the body leans.
    c.chain("tail", x=g.tail_carriage - 0.5 * g.lean, y=-g.tail_sway * np.sin(2 * np.pi * (ph + 0.25)))
    c.chain("spine", y=-0.5 * g.yaw_sway * np.sin(2 * np.pi * (ph + 0.25)))
    planted = np.zeros(c.T, dtype=int)
    for side, t0 in zip(SIDES, (0.0, g.right_phase)):
        fwd, h, sw = foot_path(ph - t0, g.duty, g.stride, g.lift)
        planted += h == 0
        c.leg_ik(side, g.reach + fwd, h, g.fold * sw)
        # Each arm swings with the opposite leg: back (+x) while that leg swings forward. The
        # elbow bends a little more as the arm comes forward, so the hand stays clear of the chest.
        other = "R" if side == "L" else "L"
        arm = g.arm_swing * np.cos(2 * np.pi * (ph - t0))
        c.add(f"front_upper.{other}", x=-arm)
        c.add(f"front_lower.{other}", x=-0.5 * np.abs(g.arm_swing) - 0.5 * arm)
    speed = g.stride / g.duty  # leg heights per cycle
    if heading is None:
        c.travel[:, 2] = speed * ph
    else:
        step = speed * g.cycles / c.T
        yaw = np.radians(heading)
        c.travel[:, 0] = np.concatenate([[0.0], np.cumsum(step * np.sin(yaw))[:-1]])
        c.travel[:, 2] = np.concatenate([[0.0], np.cumsum(step * np.cos(yaw))[:-1]])
    if g.suspension > 0:
        # Airborne frames (no foot planted) rise on a smooth hump over each run of them.
        air = (planted == 0).astype(np.float64)
        k = np.hanning(max(3, int(0.15 * c.T / g.cycles)) | 1)
        c.travel[:, 1] = g.suspension * np.convolve(air, k / k.sum(), mode="same")


WALK = GaitParams(duty=0.62, stride=0.55, lift=0.12, fold=30.0, crouch=0.05, cycles=2.0, lean=3.0)
RUN = GaitParams(
    duty=0.36, stride=1.0, lift=0.28, fold=60.0, crouch=0.1, cycles=2.0, lean=12.0, bob=0.03,
    pitch_bob=3.0, yaw_sway=3.0, tail_sway=15.0, tail_carriage=5.0, neck_bob=5.0, arm_swing=6.0,
    suspension=0.06,
)  # fmt: skip
TURN = GaitParams(duty=0.65, stride=0.2, lift=0.12, fold=25.0, crouch=0.06, cycles=2.0, yaw_sway=0.0)


# ---------------------------------------------------------------------------------------------
# The named test clips
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Spec:
    frames: int
    description: str
    fn: Callable[[CClip], None] = field(repr=False)


_SPECS: dict[str, _Spec] = {}


def _clip(name: str, frames: int, description: str):
    def deco(fn):
        _SPECS[name] = _Spec(frames, description, fn)
        return fn

    return deco


@_clip("walk", 64, "two strides of a biped walk forward along +z, the legs half a cycle apart")
def _walk(c: CClip) -> None:
    gait(c, WALK)


@_clip("run", 40, "two strides of a run: longer strides, knees folded high, a flight phase")
def _run(c: CClip) -> None:
    gait(c, RUN)


@_clip("turn", 64, "steps round to its left on short strides, the body yawing 40 degrees over the clip")
def _turn(c: CClip) -> None:
    # The root's yaw turns the whole body, legs included (the pelvis limit is 45 degrees); the
    # legs turn back by half of it, so the feet step round under the turning body.
    body = 40 * smoothstep(c.s)
    c.add("pelvis", y=body)
    c.legs_yaw(-0.5 * body)
    # It looks into the turn.
    c.chain("neck", y=20 * window(c.s, 0.0, 0.2, 0.8, 1.0))
    c.add("head", y=8 * window(c.s, 0.0, 0.2, 0.8, 1.0))
    c.chain("tail", y=-25 * window(c.s, 0.0, 0.25, 0.75, 1.0))
    gait(c, TURN, heading=body)


@_clip("roar", 60, "rears up on its hips, raises the neck, opens the jaw wide and roars, tail lowered")
def _roar(c: CClip) -> None:
    r = window(c.s, 0.05, 0.35, 0.75, 0.95)
    c.drop[:] = 0.04 * r
    c.add("pelvis", x=-22 * r)
    c.chain("spine", x=-8 * r)
    c.chain("neck", x=-30 * r + 10 * bump(c.s, 0.35, 0.75))
    c.add("head", x=-10 * r - 10 * bump(c.s, 0.35, 0.75), z=4 * sin(c.s, 3.0) * r)
    c.add("jaw", x=52 * window(c.s, 0.3, 0.42, 0.7, 0.85))
    # The rearing body lowers the tail; the tail's own lift only keeps its tip off the floor.
    c.chain("tail", x=14 * r)
    c.add("front_upper", x=-35 * r, z=25 * r)
    c.add("front_lower", x=-40 * r)
    c.add("front_foot", x=-25 * r)
    c.stand()


@_clip("bite", 48, "draws the head back, lunges forward-down with the neck, jaw opens and snaps shut")
def _bite(c: CClip) -> None:
    lunge = keys(c.s, [0, 0.2, 0.35, 0.5, 0.7, 1.0], [0, -0.3, -0.3, 1, 1, 0])
    c.drop[:] = 0.06 * np.maximum(lunge, 0)
    c.add("pelvis", x=12 * lunge)
    c.chain("spine", x=10 * lunge)
    c.chain("neck", x=55 * lunge)
    c.add("head", x=15 * lunge)
    c.add("jaw", x=keys(c.s, [0, 0.25, 0.45, 0.52, 1.0], [0, 0, 50, 0, 0]))
    c.chain("tail", x=20 * np.maximum(lunge, 0) - 5 * np.minimum(lunge, 0))
    c.add("front_upper", x=-25 * np.maximum(lunge, 0))
    c.stand()


@_clip("tail_swing", 56, "standing, sweeps the tail side to side twice, the body yawing against it")
def _tail_swing(c: CClip) -> None:
    w = window(c.s, 0.0, 0.12, 0.88, 1.0)
    sweep = w * sin(c.s, 2.0)
    c.chain("tail", x=12 * w, y=160 * sweep)
    # The hips yaw against the tail (the feet keep their heading), the chest and head back again.
    c.add("pelvis", y=-10 * sweep)
    c.legs_yaw(10 * sweep)
    c.chain("spine", y=6 * sweep)
    c.chain("neck", y=8 * sweep)
    c.stand()


@_clip("crouch", 56, "folds knees and ankles and lowers the body, pitched forward, holds, and half rises")
def _crouch(c: CClip) -> None:
    d = keys(c.s, [0, 0.1, 0.5, 0.75, 1.0], [0, 0, 1, 1, 0.4])
    c.drop[:] = 0.38 * d
    c.add("pelvis", x=18 * d)
    c.chain("spine", x=5 * d)
    c.chain("neck", x=-25 * d)
    c.add("head", x=-5 * d)
    c.chain("tail", x=-12 * d)
    c.add("front_upper", x=-15 * d)
    c.add("front_lower", x=-30 * d)
    c.stand(meta_angle=-45 * d)


#: Names of the creature test clips, in the order of the test poses.
CLIPS: tuple[str, ...] = ("walk", "run", "turn", "roar", "bite", "tail_swing", "crouch")
assert set(CLIPS) == set(_SPECS)


@dataclass(frozen=True)
class ScriptedClip:
    """A clip before grounding.

    Attributes
    ----------
    name, description : as :class:`~zptlib.core.pose.Motion`'s.
    poses : (T, 24, 3) float32 axis-angle on CREATURE.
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
        raise ValueError(f"unknown creature clip {name!r}; clips are {CLIPS}")
    spec = _SPECS[name]
    c = CClip(spec.frames)
    spec.fn(c)
    poses = c.finish()
    poses.flags.writeable = False
    c.travel.flags.writeable = False
    return ScriptedClip(name, spec.description, poses, c.travel)


def leg_height(character: Character) -> float:
    """Mean rest height (metres) of the two hips above the lowest vertex."""
    if character.skeleton is not SK:
        raise ValueError(f"need a creature character, got skeleton {character.skeleton.name!r}")
    hips = [SK.joint_index(f"back_upper.{s}") for s in SIDES]
    return float(character.joints[hips, 1].mean() - character.vertices[:, 1].min())


def ground(clip: ScriptedClip, character: Character) -> Motion:
    """The clip as a :class:`~zptlib.core.pose.Motion` whose root translation suits ``character``.

    Parameters
    ----------
    clip : a :class:`ScriptedClip` (:func:`scripted_clip`).
    character : a creature (``skeleton=CREATURE``).

    Returns
    -------
    Motion with ``transl`` (T, 3) float32: the travel times the creature's :func:`leg_height`
    (so planted feet do not slide), and vertically the offset that puts the lowest posed vertex
    on y = 0 in every frame, plus the clip's lift (the run's flight; 0 for the other clips).
    """
    L = leg_height(character)
    with torch.no_grad():
        v = zpose.pose_character(character, np.array(clip.poses)).vertices.numpy()
    transl = clip.travel * L
    transl[:, 1] += -v[..., 1].min(axis=1)
    return Motion(clip.name, np.array(clip.poses), transl.astype(np.float32), FPS, clip.description)


@functools.lru_cache(maxsize=1)
def reference_creature() -> Character:
    """The creature the clips are grounded on by default: :func:`data_gen.creatures.average_creature`
    (built once)."""
    return cr.average_creature()


def creature_test_clip(name: str, character: Character | None = None) -> Motion:
    """One named test clip, grounded on ``character`` (default :func:`reference_creature`)."""
    return ground(scripted_clip(name), reference_creature() if character is None else character)


def creature_test_clips(character: Character | None = None) -> list[Motion]:
    """The named creature test clips (:data:`CLIPS`), grounded on ``character``.

    Parameters
    ----------
    character : the creature the root translation is made for (default
        :func:`reference_creature`); the poses do not depend on it.

    Returns
    -------
    list of :class:`~zptlib.core.pose.Motion`: poses (T, 24, 3) float32 inside CREATURE's limits,
    transl (T, 3) float32 metres, 40-80 frames at :data:`zptlib.core.pose.FPS`.
    """
    return [creature_test_clip(n, character) for n in CLIPS]


def clip_frames() -> np.ndarray:
    """Every frame of every test clip in :data:`CLIPS` order, ``(N, 24, 3) float32``."""
    return np.concatenate([scripted_clip(n).poses for n in CLIPS])


# ---------------------------------------------------------------------------------------------
# Test and training poses
# ---------------------------------------------------------------------------------------------


@dataclass
class CreatureTestPoses:
    """The creature test poses.

    Attributes
    ----------
    poses : (n, 24, 3) float32 axis-angle.
    source : (n,) str, the clip a pose comes from, or ``"sampled"``.
    frame : (n,) int64 frame index in that clip (-1 for sampled poses).
    """

    poses: np.ndarray
    source: np.ndarray
    frame: np.ndarray


def _check_seed(seed) -> None:
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")


def creature_test_poses(n: int = 500, seed: int = 0) -> CreatureTestPoses:
    """``n`` test poses: the clips' frames first (in :data:`CLIPS` order), then sampled poses.

    If ``n`` is smaller than the clips' frame count, evenly spaced clip frames are taken; the rest
    come from :func:`zptlib.core.pose.sample_poses` ``(n - frames, seed, skel=CREATURE)``.

    Parameters
    ----------
    n : number of poses (positive).
    seed : non-negative seed of the sampled part; same seed, same poses.
    """
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n <= 0:
        raise ValueError(f"n must be a positive int, got {n!r}")
    _check_seed(seed)
    names = np.concatenate([[c] * scripted_clip(c).poses.shape[0] for c in CLIPS])
    frames = np.concatenate([np.arange(scripted_clip(c).poses.shape[0]) for c in CLIPS])
    poses = clip_frames()
    if n < len(poses):
        keep = np.unique(np.linspace(0, len(poses) - 1, n).round().astype(int))
        poses, names, frames = poses[keep], names[keep], frames[keep]
    k = n - len(poses)
    sampled = zpose.sample_poses(k, seed=int(seed), skel=SK)
    return CreatureTestPoses(
        poses=np.concatenate([poses, sampled]).astype(np.float32),
        source=np.concatenate([names, ["sampled"] * k]).astype(str),
        frame=np.concatenate([frames, -np.ones(k, dtype=np.int64)]).astype(np.int64),
    )


def _random_gait(rng: np.random.Generator) -> GaitParams:
    """A gait of random duty, stride, lift, knee fold, crouch and body, tail, neck, arm motion."""
    u = rng.uniform
    duty = u(0.3, 0.75)
    return GaitParams(
        duty=duty,
        stride=u(0.1, 1.2),
        lift=u(0.03, 0.35),
        fold=u(0.0, 75.0),
        crouch=u(0.0, 0.3),
        cycles=u(0.7, 2.5),
        right_phase=u(0.4, 0.6),
        reach=u(-0.1, 0.1),
        lean=u(-10.0, 25.0),
        bob=u(0.0, 0.05),
        pitch_bob=u(-4.0, 4.0),
        yaw_sway=u(-8.0, 8.0),
        tail_sway=u(-60.0, 60.0),
        tail_carriage=u(-30.0, 40.0),
        neck_carriage=u(-40.0, 40.0),
        neck_bob=u(-10.0, 10.0),
        arm_swing=u(-30.0, 30.0),
        suspension=u(0.0, 0.08) if duty < 0.5 else 0.0,
    )


def _random_gait_frames(rng: np.random.Generator) -> np.ndarray:
    """Frames ``(T, 24, 3) float32`` of one procedural training gait, with a random sampled pose
    added to the neck, head, jaw, tail and arms (the test gaits keep them near rest) and, at times,
    a crouch (metatarsus tipped forward)."""
    T = int(rng.integers(30, 61))
    c = CClip(T)
    if rng.uniform() < 0.3:
        c.add("pelvis", y=rng.uniform(-40, 40) * smoothstep(c.s))
    g = _random_gait(rng)
    gait(c, g)
    if rng.uniform() < 0.3:  # re-solve the legs over a crouching stance
        dip = rng.uniform(0.0, 1.0) * bump(c.s, rng.uniform(-0.5, 0.3), rng.uniform(0.7, 1.5))
        c.drop += 0.3 * dip
        ph = g.cycles * np.arange(T) / T
        for side, t0 in zip(SIDES, (0.0, g.right_phase)):
            fwd, h, sw = foot_path(ph - t0, g.duty, g.stride, g.lift)
            c.leg_ik(side, g.reach + fwd, h, g.fold * sw - 45 * dip)
    centre = zpose.axis_angle_to_euler(zpose.sample_poses(1, seed=int(rng.integers(2**31)), skel=SK), SK)[0]
    free = [
        SK.joint_index(n) for n in SK.joint_names if n.startswith(("neck", "head", "jaw", "tail", "front"))
    ]
    # The sampled pose is in the right side's own angles; unmirror it into left-side meaning.
    c.e[:, free] += (centre * MIRROR_SIGN)[free] * rng.uniform(0.3, 1.0)
    return c.finish()


def creature_train_poses(n: int, seed: int, *, gait_fraction: float = 0.5) -> np.ndarray:
    """``n`` training poses, each at least :data:`DISJOINT_THRESHOLD_DEG` from every test pose.

    Parameters
    ----------
    n : number of poses (>= 0).
    seed : non-negative seed; same seed, same poses.
    gait_fraction : the share of frames of procedural training gaits (random :class:`GaitParams`);
        the rest are :func:`zptlib.core.pose.sample_poses` ``(skel=CREATURE)``.

    Returns
    -------
    (n, 24, 3) float32 axis-angle poses inside CREATURE's limits, gait frames first; poses too close
    to a test pose (:func:`creature_test_poses` ``(500, 0)``) are dropped and redrawn.
    """
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 0:
        raise ValueError(f"n must be a non-negative int, got {n!r}")
    _check_seed(seed)
    if not 0.0 <= gait_fraction <= 1.0:
        raise ValueError(f"gait_fraction must be in [0, 1], got {gait_fraction!r}")
    rng = np.random.default_rng([int(seed), 6054])
    test = creature_test_poses().poses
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


def clip_strip(path: str | Path, character: Character | None = None, frames: int = 5, dpi: int = 80) -> Path:
    """Write a PNG strip: a creature posed by LBS at ``frames`` evenly spaced frames of every clip.

    Parameters
    ----------
    path : output ``.png`` path (its directory must exist).
    character : the creature (default :func:`reference_creature`), grounded on itself.
    frames : frames per clip (>= 2).

    Returns
    -------
    The path written. One row per clip, side view from the creature's left
    (:func:`data_gen.quadrupeds.draw_view`), coloured by part, the floor at y = 0; each frame's
    horizontal travel is taken out so the frames line up.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"directory {path.parent} does not exist")
    if frames < 2:
        raise ValueError(f"frames must be >= 2, got {frames}")
    c = reference_creature() if character is None else character
    cmap = plt.get_cmap("tab20")
    colors = cmap(c.part_labels()[c.faces[:, 0]] % 20)
    clips = creature_test_clips(c)
    fig, axes = plt.subplots(len(clips), frames, figsize=(2.2 * frames, 1.9 * len(clips)))
    for row, m in zip(axes, clips):
        idx = np.linspace(0, m.num_frames - 1, frames).round().astype(int)
        transl = m.transl[idx].copy()
        transl[:, [0, 2]] = 0.0  # travel out, grounding kept
        with torch.no_grad():
            v = zpose.pose_character(c, m.poses[idx], transl).vertices.numpy()
        top = max(1.0, float(v[..., 1].max()) + 0.05)
        for k, (ax, i) in enumerate(zip(row, idx)):
            quads.draw_view(ax, SimpleNamespace(vertices=v[k], faces=c.faces), "side", colors)
            ax.plot([-1.2, 1.2], [0, 0], color="0.4", lw=0.8)
            ax.set_xlim(-1.2, 1.2)
            ax.set_ylim(-0.05, top)
            ax.set_title(
                f"{m.name} {i}" if k else f"{m.name} ({m.num_frames} frames) {i}", fontsize=7, loc="left"
            )
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m data_gen.creature_motions [--test-poses PATH.npz] [--train-poses PATH.npz [--n N]
    [--seed S] [--gait-fraction F]] [--strip PATH.png]``: write the test poses (``poses``,
    ``source``, ``frame``, ``seed``, as ``zptlib/data/quadruped_test_poses.npz``), the training poses
    (``poses``) and / or a strip image of the clips."""
    import argparse
    import time

    ap = argparse.ArgumentParser(
        prog="python -m data_gen.creature_motions", description=main.__doc__.split("\n")[0]
    )
    ap.add_argument("--test-poses", type=Path, help="output .npz of creature_test_poses(500, 0)")
    ap.add_argument("--train-poses", type=Path, help="output .npz of creature_train_poses(n, seed)")
    ap.add_argument("--strip", type=Path, help="output .png of the clips")
    ap.add_argument("--n", type=int, default=20_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--gait-fraction", type=float, default=0.5, help="share of gait frames (the rest sampled)"
    )
    args = ap.parse_args(argv)
    if not (args.test_poses or args.train_poses or args.strip):
        ap.error("nothing to do: give --test-poses, --train-poses and / or --strip")
    if args.test_poses:
        t = creature_test_poses(500, 0)
        args.test_poses.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(args.test_poses, poses=t.poses, source=t.source, frame=t.frame, seed=np.int64(0))
        print(f"wrote {args.test_poses}: {t.poses.shape}, {int((t.source != 'sampled').sum())} clip frames")
    if args.train_poses:
        t0 = time.perf_counter()
        poses = creature_train_poses(args.n, args.seed, gait_fraction=args.gait_fraction)
        args.train_poses.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(args.train_poses, poses=poses)
        print(f"wrote {args.train_poses}: {poses.shape} in {time.perf_counter() - t0:.1f} s")
    if args.strip:
        args.strip.parent.mkdir(parents=True, exist_ok=True)
        print(f"wrote {clip_strip(args.strip)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
