"""Validation motion clips: hand-written everyday motions that are not among the 28 test motions.

The procedural training clips (:mod:`data_gen.train_motions`: random keyframes and oscillations
inside the joint limits) move further from the rest pose than walking, waving or clapping, so a
setting chosen on them (or on unseen clips of their generator) can be wrong for the scripted test
motions: test-time training lowers stylized-val PMD by 4-8 % on procedural poses and not at all on
the scripted clips (``docs/design_notes.md``). These 10 clips are written in the same clip
language as the test motions (:mod:`data_gen.clips`, the same author's conventions: arms about
the T-pose, smooth-step keys and sinusoids) but are other actions, so settings for natural motion
can be chosen on them without touching a test clip. They are for choosing settings only: no
training reads them, and no table reports them.

How close they come to the test motions is measured, not filtered (a validation clip may pass
through poses a test clip also visits, as two real motions do): :func:`test_overlap` gives the
share of their frames within :data:`data_gen.train_motions.DISJOINT_THRESHOLD_DEG` of some test
frame.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from data_gen.clips import Clip, bump, finish, keys, sin, window
from data_gen.motions import TEST_MOTIONS, test_frames
from zptlib.core.pose import FPS, Motion, min_pose_distance

_CLIPS: dict[str, tuple[int, str, Callable[[Clip], None]]] = {}


def _clip(name: str, frames: int, description: str):
    def deco(fn):
        _CLIPS[name] = (frames, description, fn)
        return fn

    return deco


@_clip("twist_hands_behind_head", 60, "hands behind the head, elbows out, the trunk turned left and right")
def _twist(c: Clip) -> None:
    w = window(c.s, 0.0, 0.3, 0.7, 1.0)
    c.add("upperarm", z=150 * w, y=20 * w)
    c.add("lowerarm", y=-130 * w)
    turn = 35 * sin(c.s, 1.0) * window(c.s, 0.2, 0.35, 0.65, 0.8)
    c.add("spine_lower", y=0.4 * turn)
    c.add("spine_upper", y=0.6 * turn)
    c.add("head", y=0.3 * turn)


@_clip("reach_up", 44, "both arms raised overhead, the back arched, up on the toes, and back")
def _reach_up(c: Clip) -> None:
    w = bump(c.s, 0.0, 1.0)
    c.add("upperarm", z=160 * w, y=-10 * w)  # from at ease (-78) to overhead
    c.add("lowerarm", y=-10 * w)
    c.add("clavicle", z=15 * w)
    c.add("spine_upper", x=-12 * w)
    c.add("neck", x=-15 * w)
    c.add("foot", x=25 * w)


@_clip("arm_circles", 48, "both arms held out to the side, drawing small circles forward")
def _arm_circles(c: Clip) -> None:
    c.add("upperarm", y=25 * sin(c.s, 3.0), z=78 + 25 * sin(c.s, 3.0, 0.25))  # about the T-pose
    c.add("lowerarm", y=-8 * sin(c.s, 3.0, 0.5))


@_clip("side_bend", 50, "the trunk bent to the left, the right arm over the head, then the mirror")
def _side_bend(c: Clip) -> None:
    left, right = bump(c.s, 0.0, 0.5), bump(c.s, 0.5, 1.0)
    c.add("spine_lower", z=-18 * left + 18 * right)
    c.add("spine_upper", z=-14 * left + 14 * right)
    c.add("upperarm.R", z=150 * left)
    c.add("upperarm.L", z=150 * right)
    c.add("lowerarm.R", y=-35 * left)
    c.add("lowerarm.L", y=-35 * right)
    c.add("head", z=-8 * left + 8 * right)


@_clip("golf_swing", 45, "a golf swing: address, backswing with the trunk turned, strike, follow-through")
def _golf(c: Clip) -> None:
    t = [0.0, 0.15, 0.45, 0.62, 0.85, 1.0]
    turn = keys(c.s, t, [0, 0, -45, 10, 55, 30])
    c.add("spine_lower", x=keys(c.s, t, [0, 25, 25, 25, 10, 10]), y=0.4 * turn)
    c.add("spine_upper", x=keys(c.s, t, [0, 15, 15, 15, 0, 0]), y=0.6 * turn)
    c.add("upperleg", x=keys(c.s, t, [0, -20, -20, -20, -10, -10]))
    c.add("lowerleg", x=keys(c.s, t, [0, 20, 20, 20, 10, 10]))
    c.add("upperarm", z=keys(c.s, t, [0, 15, 60, 15, 60, 40]), y=keys(c.s, t, [0, -40, -60, -40, -70, -40]))
    c.add("lowerarm", y=keys(c.s, t, [0, 0, -40, 0, -60, -30]))
    c.add("head", y=-0.5 * turn)


@_clip("salute", 36, "a military salute with the right hand, held, then lowered")
def _salute(c: Clip) -> None:
    w = window(c.s, 0.0, 0.3, 0.7, 1.0)
    c.add("upperarm.R", z=60 * w, y=-40 * w, x=-30 * w)
    c.add("lowerarm.R", y=-120 * w)
    c.add("head", x=-5 * w)


@_clip("lateral_lunge", 50, "a deep lunge to the left, arms forward for balance, and back")
def _lateral_lunge(c: Clip) -> None:
    d = bump(c.s, 0.0, 1.0)
    c.add("upperleg.L", z=35 * d, x=-70 * d)
    c.add("lowerleg.L", x=95 * d)
    c.add("upperleg.R", z=30 * d)
    c.add("foot.L", x=-15 * d)
    c.add("spine_lower", x=20 * d)
    c.add("upperarm", y=-80 * d)
    c.flat_feet = True


@_clip("point_and_look", 40, "turns the head and points to the left with the left arm, then ahead")
def _point(c: Clip) -> None:
    t = [0.0, 0.25, 0.55, 0.8, 1.0]
    c.add("head", y=keys(c.s, t, [0, 40, 40, 0, 0]))
    c.add("spine_upper", y=keys(c.s, t, [0, 15, 15, 0, 0]))
    c.add("upperarm.L", y=keys(c.s, t, [0, -30, -30, -80, 0]), z=keys(c.s, t, [0, 78, 78, 70, 0]))
    c.add("lowerarm.L", y=keys(c.s, t, [0, 12, 12, 12, 0]))  # a straight pointing arm


@_clip("swim_strokes", 48, "standing front-crawl arm strokes, the arms half a cycle apart")
def _swim(c: Clip) -> None:
    th = 2 * np.pi * 1.5 * c.s
    for sfx, ph in ((".L", 0.0), (".R", np.pi)):
        c.add(f"upperarm{sfx}", y=-70 * np.sin(th + ph), z=78 + 60 * np.cos(th + ph))
        c.add(f"lowerarm{sfx}", y=-25 * (1 + np.cos(th + ph)))
    c.add("spine_upper", y=12 * np.sin(th))
    c.add("head", y=-10 * np.sin(th))


@_clip("hip_circles", 50, "hands on the hips, the pelvis circling, the chest kept still")
def _hip_circles(c: Clip) -> None:
    c.add("pelvis", x=12 * sin(c.s, 2.0), z=12 * sin(c.s, 2.0, 0.25))
    c.add("spine_lower", x=-9 * sin(c.s, 2.0), z=-9 * sin(c.s, 2.0, 0.25))
    c.add("upperarm", z=25, y=20)
    c.add("lowerarm", y=-100)
    c.flat_feet = True


#: Names of the validation clips, none of them a test motion.
VAL_MOTIONS: tuple[str, ...] = tuple(_CLIPS)
assert not set(VAL_MOTIONS) & set(TEST_MOTIONS)


def val_motions() -> list[Motion]:
    """The validation clips, in :data:`VAL_MOTIONS` order (30 fps, grounded root translation)."""
    out = []
    for name in VAL_MOTIONS:
        frames, description, fn = _CLIPS[name]
        c = Clip(frames)
        fn(c)
        poses, transl = finish(c)
        out.append(Motion(name=name, poses=poses, transl=transl, fps=FPS, description=description))
    return out


def val_motion_frames() -> np.ndarray:
    """Every frame of every validation clip, ``(N, 21, 3) float32`` axis-angle."""
    return np.concatenate([m.poses for m in val_motions()])


def test_overlap(threshold_deg: float | None = None) -> float:
    """Share of the validation frames within ``threshold_deg`` (default: the training clips'
    disjointness threshold) of some test frame, by :func:`zptlib.core.pose.min_pose_distance`."""
    from data_gen.train_motions import DISJOINT_THRESHOLD_DEG

    thr = DISJOINT_THRESHOLD_DEG if threshold_deg is None else threshold_deg
    return float((min_pose_distance(val_motion_frames(), test_frames()) < thr).mean())


test_overlap.__test__ = False  # not a pytest test despite its name
