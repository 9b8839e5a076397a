"""The 28 named test motion clips (stored with training frames by :mod:`data_gen.motion_set`).

The paper tests on 19 Mixamo characters x 28 Mixamo motions. Here the 28 test motions are
written by hand as per-joint Euler-angle curves (keyframes with smooth-step easing, and
sinusoids), in the joint-limit conventions of :data:`zptlib.core.skeleton.HUMAN.limits`, then
converted with :func:`zptlib.core.pose.euler_to_axis_angle`. Each clip has 30 to 60 frames at 30 fps,
every frame inside the joint limits, and a root translation ``(T, 3)`` that keeps the lowest
foot (or kneeling knee) of the average human on the floor, plus the clip's own travel (walk, run,
side step) or flight (jump, hop).

The clip language (angle conventions, time curves, grounding) is :mod:`data_gen.clips`; the
training clips, disjoint from these, are :mod:`data_gen.train_motions`. Readers use
:func:`zptlib.io.datasets.load_motions`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from data_gen.clips import Clip, bump, finish, flight, keys, sin, smoothstep, window
from zptlib.core.pose import FPS, Motion


# ---------------------------------------------------------------------------------------------
# The 28 test motions
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Spec:
    frames: int
    description: str
    fn: Callable[[Clip], None] = field(repr=False)


_SPECS: dict[str, _Spec] = {}


def _motion(name: str, frames: int, description: str):
    def deco(fn):
        _SPECS[name] = _Spec(frames, description, fn)
        return fn

    return deco


def _gait(c: Clip, hip_mid, hip_amp, knee_lo, knee_hi, arm_amp, elbow, cycles, lean=0.0):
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
def _walk(c: Clip) -> None:
    _gait(c, hip_mid=-6, hip_amp=22, knee_lo=5, knee_hi=55, arm_amp=28, elbow=-18, cycles=1)
    c.travel[:, 2] = 1.25 * c.s


@_motion("run", 32, "running forward, a gait cycle and a half, torso leaning forward")
def _run(c: Clip) -> None:
    _gait(c, hip_mid=-20, hip_amp=38, knee_lo=20, knee_hi=105, arm_amp=38, elbow=-85, cycles=1.5, lean=14)
    c.add("upperarm", z=4)
    c.travel[:, 2] = 2.6 * c.s
    c.travel[:, 1] = 0.05 * np.abs(np.sin(2 * np.pi * 1.5 * c.s + 0.8))


@_motion("jump", 45, "a standing jump: crouch, arms back, take off with the arms up, land, recover")
def _jump(c: Clip) -> None:
    t = [0.0, 0.28, 0.44, 0.52, 0.68, 0.8, 1.0]
    c.add("upperleg", x=keys(c.s, t, [0, -75, -5, -10, -25, -65, 0]))
    c.add("lowerleg", x=keys(c.s, t, [0, 95, 0, 15, 30, 85, 0]))
    c.add("foot", x=keys(c.s, t, [0, 0, 40, 30, 20, 0, 0]))
    c.add("spine_lower", x=keys(c.s, t, [0, 30, -5, 0, 5, 25, 0]))
    c.add("spine_upper", x=keys(c.s, t, [0, 15, -5, 0, 5, 10, 0]))
    c.add("upperarm", y=keys(c.s, t, [0, 40, -70, -80, -60, -40, 0]),
          z=keys(c.s, t, [0, 25, 115, 110, 50, 10, 0]))  # fmt: skip
    c.add("clavicle", z=keys(c.s, t, [0, 0, 20, 20, 5, 0, 0]), y=keys(c.s, t, [0, 15, 0, 0, 0, 0, 0]))
    c.flat_feet = True
    # The ankles are set explicitly at take-off; flat_feet adds the chain compensation to them.
    c.travel[:, 1] = flight(c.s, 0.44, 0.68, 0.3)
    c.travel[:, 2] = 0.35 * smoothstep((c.s - 0.35) / 0.4)


@_motion("wave", 48, "raises the right hand and waves the forearm side to side")
def _wave(c: Clip) -> None:
    w = window(c.s, 0.0, 0.25, 0.8, 1.0)
    c.add("upperarm.R", z=w * 95, x=-65 * w, y=-15 * w)
    c.add("lowerarm.R", y=w * (-70 + 28 * sin(c.s, 3.0) * window(c.s, 0.2, 0.3, 0.75, 0.82)))
    c.add("clavicle.R", z=10 * w)
    c.add("head", z=-6 * w, y=-8 * w)
    c.add("spine_upper", z=-4 * w)


@_motion("squat", 50, "two squats with the arms stretched forward for balance")
def _squat(c: Clip) -> None:
    d = bump(c.s, 0.0, 0.5) + bump(c.s, 0.5, 1.0)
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
def _kick(c: Clip) -> None:
    t = [0.0, 0.25, 0.45, 0.6, 0.8, 1.0]
    c.add("upperleg.R", x=keys(c.s, t, [0, -70, -95, -70, -10, 0]))
    c.add("lowerleg.R", x=keys(c.s, t, [0, 100, 8, 95, 20, 0]))
    c.add("foot.R", x=keys(c.s, t, [0, 20, 40, 20, 0, 0]))
    c.add("lowerleg.L", x=keys(c.s, t, [0, 15, 15, 15, 5, 0]))
    c.add("upperleg.L", x=keys(c.s, t, [0, -10, -10, -10, -3, 0]))
    g = window(c.s, 0.0, 0.2, 0.8, 1.0)
    c.add("upperarm", y=-55 * g, z=20 * g, x=-30 * g)
    c.add("lowerarm", y=-95 * g)
    c.add("spine_lower", x=keys(c.s, t, [0, -5, -12, -8, 0, 0]))
    c.add("pelvis", x=keys(c.s, t, [0, -5, -10, -5, 0, 0]))


@_motion("punch", 48, "boxing guard, then a left jab and a right cross with torso rotation")
def _punch(c: Clip) -> None:
    g = window(c.s, 0.0, 0.15, 0.88, 1.0)
    jab = bump(c.s, 0.2, 0.45)
    cross = bump(c.s, 0.5, 0.8)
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
def _dance(c: Clip) -> None:
    beat = 4.0
    c.add("pelvis", z=9 * sin(c.s, beat / 2), y=10 * sin(c.s, beat / 4))
    c.add("spine_lower", z=-8 * sin(c.s, beat / 2))
    c.add("spine_upper", z=-5 * sin(c.s, beat / 2), y=-12 * sin(c.s, beat / 4))
    bounce = (1 - np.cos(2 * np.pi * beat * c.s)) / 2
    c.add("upperleg", x=-18 * bounce)
    c.add("lowerleg", x=28 * bounce)
    for sfx, ph in ((".L", 0.0), (".R", 0.5)):
        up = (1 + sin(c.s, beat / 2, ph)) / 2
        c.add(f"upperarm{sfx}", z=20 + 100 * up, y=-25 + 10 * up)
        c.add(f"lowerarm{sfx}", y=-70 + 50 * up)
    c.add("head", x=6 * bounce, z=5 * sin(c.s, beat / 2))
    c.flat_feet = True


@_motion("sit_down", 60, "sits down on a chair: leans forward, lowers, sits upright, hands on the thighs")
def _sit_down(c: Clip) -> None:
    t = [0.0, 0.3, 0.6, 0.8, 1.0]
    c.add("upperleg", x=keys(c.s, t, [0, -45, -85, -90, -90]), z=keys(c.s, t, [0, 3, 8, 8, 8]))
    c.add("lowerleg", x=keys(c.s, t, [0, 50, 85, 90, 90]))
    c.add("spine_lower", x=keys(c.s, t, [0, 30, 30, 8, 5]))
    c.add("spine_upper", x=keys(c.s, t, [0, 15, 15, 2, 0]))
    c.add("neck", x=keys(c.s, t, [0, -10, -10, 0, 0]))
    c.add("upperarm", y=keys(c.s, t, [0, -60, -60, -70, -70]), z=keys(c.s, t, [0, 40, 35, 25, 25]))
    c.add("lowerarm", y=keys(c.s, t, [0, -20, -30, -45, -45]))
    c.flat_feet = True


@_motion("bow", 45, "a formal bow from the hips, arms at the sides, and back up")
def _bow(c: Clip) -> None:
    d = window(c.s, 0.05, 0.45, 0.65, 1.0)
    c.add("pelvis", x=30 * d)
    c.add("upperleg", x=-30 * d)
    c.add("spine_lower", x=25 * d)
    c.add("spine_upper", x=10 * d)
    c.add("neck", x=10 * d)
    c.add("upperarm", y=-20 * d)


@_motion("throw", 50, "an overhand throw with the right arm: wind up, step with the left leg, release")
def _throw(c: Clip) -> None:
    t = [0.0, 0.35, 0.55, 0.7, 1.0]
    c.add("upperarm.R", y=keys(c.s, t, [0, 35, -40, -85, -50]), z=keys(c.s, t, [0, 88, 100, 60, 20]),
          x=keys(c.s, t, [0, -65, -60, 0, 0]))  # fmt: skip
    c.add("lowerarm.R", y=keys(c.s, t, [0, -100, -80, -5, -20]))
    c.add("upperarm.L", y=keys(c.s, t, [0, -80, -60, 10, 0]), z=keys(c.s, t, [0, 75, 60, 20, 10]))
    c.add("lowerarm.L", y=keys(c.s, t, [0, -10, -40, -60, -20]))
    c.add("spine_upper", y=keys(c.s, t, [0, -20, 5, 20, 5]), x=keys(c.s, t, [0, -5, 5, 20, 5]))
    c.add("spine_lower", y=keys(c.s, t, [0, -15, 5, 15, 5]), x=keys(c.s, t, [0, 0, 5, 15, 5]))
    c.add("pelvis", y=keys(c.s, t, [0, -20, 0, 15, 5]))
    c.add("upperleg.L", x=keys(c.s, t, [0, -40, -35, -30, -10]))
    c.add("lowerleg.L", x=keys(c.s, t, [0, 45, 20, 25, 10]))
    c.add("upperleg.R", x=keys(c.s, t, [0, 0, 10, 15, 5]))
    c.add("lowerleg.R", x=keys(c.s, t, [0, 10, 15, 20, 5]))
    c.travel[:, 2] = 0.25 * smoothstep((c.s - 0.3) / 0.4)


@_motion("climb", 48, "climbing a ladder: hands reach up in turn, knees lift, the body rises")
def _climb(c: Clip) -> None:
    for sfx, ph in ((".L", 0.0), (".R", 0.5)):
        r = (1 + sin(c.s, 1.0, ph)) / 2  # 1: reaching up, 0: pulling down
        c.add(f"upperarm{sfx}", z=90 + 45 * r, y=-70 + 20 * r, x=-45)
        c.add(f"lowerarm{sfx}", y=-95 + 75 * r)
        step = (1 + sin(c.s, 1.0, ph + 0.5)) / 2
        c.add(f"upperleg{sfx}", x=-15 - 65 * step)
        c.add(f"lowerleg{sfx}", x=20 + 75 * step)
        c.add(f"foot{sfx}", x=-10 * step)
    c.add("spine_upper", x=5, z=6 * sin(c.s, 1.0))
    c.add("neck", x=-15)
    c.grounded = False
    c.travel[:, 1] = 0.7 * c.s - 0.05 * sin(c.s, 2.0)


@_motion("crouch", 40, "drops into a deep crouch, looks around, and stands up")
def _crouch(c: Clip) -> None:
    d = window(c.s, 0.0, 0.35, 0.7, 1.0)
    c.add("pelvis", x=22 * d)
    c.add("upperleg", x=-120 * d, z=18 * d)
    c.add("lowerleg", x=120 * d)
    c.add("spine_lower", x=25 * d)
    c.add("spine_upper", x=10 * d)
    c.add("neck", x=-20 * d, y=25 * sin(c.s, 1.0) * window(c.s, 0.3, 0.4, 0.6, 0.7))
    c.add("upperarm", y=-80 * d, z=45 * d)
    c.add("lowerarm", y=-50 * d)
    c.flat_feet = True


@_motion("stretch", 60, "reaches both arms overhead, bends to the left and to the right, lowers the arms")
def _stretch(c: Clip) -> None:
    up = window(c.s, 0.0, 0.25, 0.85, 1.0)
    c.add("upperarm", z=138 * up, y=-10 * up)
    c.add("clavicle", z=22 * up)
    c.add("shoulder", z=12 * up)
    c.add("lowerarm", y=8 * up)
    side = keys(c.s, [0, 0.25, 0.4, 0.55, 0.7, 0.85, 1.0], [0, 0, -1, 0, 1, 0, 0])
    c.add("spine_lower", z=15 * side)
    c.add("spine_upper", z=12 * side)
    c.add("pelvis", z=-5 * side)
    c.add("neck", x=-10 * up)


@_motion("teeter", 48, "teetering on the left foot: right leg lifted behind, arms flailing for balance")
def _teeter(c: Clip) -> None:
    on = window(c.s, 0.0, 0.2, 0.85, 1.0)
    wob = sin(c.s, 2.0) * window(c.s, 0.1, 0.25, 0.8, 0.9)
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
def _jumping_jacks(c: Clip) -> None:
    o = (1 - np.cos(2 * np.pi * 2 * c.s)) / 2
    c.add("upperarm", z=138 * o, y=-5 * o)
    c.add("clavicle", z=18 * o)
    c.add("upperleg", z=22 * o)
    c.add("foot", z=-18 * o)
    c.add("lowerleg", x=8 * (1 - np.cos(4 * np.pi * 2 * c.s)) / 2)
    c.travel[:, 1] = 0.06 * np.abs(np.sin(2 * np.pi * 2 * c.s))


@_motion("clap", 40, "claps the hands four times in front of the chest")
def _clap(c: Clip) -> None:
    g = window(c.s, 0.0, 0.2, 0.8, 1.0)
    # k = 1: hands apart; each clap is a hump down to k = 0 (hands together) inside the held part.
    k = 1 - sum(bump(c.s, t - 0.065, t + 0.065) for t in (0.28, 0.42, 0.56, 0.70))
    # Together (k = 0) the palms meet at the midline in front of the chest without the forearms
    # crossing: the average human's hands stop within 1 cm of x = 0 (a test checks it).
    c.add("upperarm", y=g * (-70 + 12 * k), z=g * (58 + 5 * k), x=-20 * g)
    c.add("lowerarm", y=g * (-40 + 20 * k))
    c.add("head", x=8 * g)


@_motion("side_step", 48, "two steps to the left and back to the right")
def _side_step(c: Clip) -> None:
    for sfx, ph in ((".L", 0.0), (".R", 0.12)):
        lift = bump(c.s, 0.0 + ph, 0.3 + ph) + bump(c.s, 0.5 + ph, 0.8 + ph)
        c.add(f"upperleg{sfx}", z=20 * bump(c.s, 0.0 + ph, 0.3 + ph), x=-20 * lift)
        c.add(f"lowerleg{sfx}", x=35 * lift)
    c.add("upperleg.L", z=-12 * bump(c.s, 0.62, 0.92) + 5 * bump(c.s, 0.5, 0.8))
    c.add("upperleg.R", z=-12 * bump(c.s, 0.1, 0.4) + 15 * bump(c.s, 0.55, 0.85))
    c.add("upperarm", z=20 * (bump(c.s, 0.0, 0.4) + bump(c.s, 0.5, 0.9)))
    c.add("pelvis", z=-6 * sin(c.s, 1.0))
    c.travel[:, 0] = 0.35 * keys(c.s, [0, 0.45, 0.55, 1.0], [0, 1, 1, 0])


@_motion("lunge", 50, "a forward lunge on the left leg, hands on the hips, and back")
def _lunge(c: Clip) -> None:
    d = window(c.s, 0.0, 0.4, 0.6, 1.0)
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
def _look_around(c: Clip) -> None:
    turn = keys(c.s, [0, 0.2, 0.45, 0.65, 0.8, 1.0], [0, 1, -1, -1, 0, 0])
    nod = keys(c.s, [0, 0.65, 0.75, 0.88, 1.0], [0, 0, -1, 1, 0])
    c.add("neck", y=30 * turn, x=18 * nod)
    c.add("head", y=22 * turn, x=15 * nod)
    c.add("spine_upper", y=12 * turn)
    c.add("pelvis", y=5 * turn)
    c.add("lowerarm", y=-20 * np.abs(turn))


@_motion("toe_touch", 50, "bends forward from the hips and reaches for the toes, and straightens up")
def _toe_touch(c: Clip) -> None:
    d = window(c.s, 0.0, 0.45, 0.6, 1.0)
    c.add("pelvis", x=30 * d)
    c.add("upperleg", x=-50 * d)
    c.add("spine_lower", x=40 * d)
    c.add("spine_upper", x=30 * d)
    c.add("neck", x=15 * d)
    c.add("upperarm", y=-88 * d, z=70 * d)
    c.add("lowerarm", y=10 * d)
    c.flat_feet = True


@_motion("march", 48, "marching in place with high knees and bent arms swinging")
def _march(c: Clip) -> None:
    for sfx, ph in ((".L", 0.0), (".R", 0.5)):
        lift = np.clip(sin(c.s, 1.5, ph), 0, None) ** 1.5
        c.add(f"upperleg{sfx}", x=-75 * lift)
        c.add(f"lowerleg{sfx}", x=85 * lift)
        c.add(f"foot{sfx}", x=15 * lift)
        c.add(f"upperarm{sfx}", y=38 * sin(c.s, 1.5, ph), z=5)
        c.add(f"lowerarm{sfx}", y=-78)
    c.add("spine_upper", y=5 * sin(c.s, 1.5))


@_motion("shrug", 36, "shrugs: shoulders up, palms turned out, head tilted")
def _shrug(c: Clip) -> None:
    d = bump(c.s, 0.1, 0.9)
    c.add("clavicle", z=22 * d)
    c.add("shoulder", z=12 * d)
    c.add("upperarm", z=8 * d, y=-25 * d, x=40 * d)
    c.add("lowerarm", y=-80 * d, x=50 * d)
    c.add("wrist", z=-30 * d)
    c.add("head", z=-12 * d)
    c.add("neck", z=-8 * d, x=-5 * d)


@_motion("hop", 42, "hops three times on the left foot, right knee up, arms out")
def _hop(c: Clip) -> None:
    on = window(c.s, 0.0, 0.15, 0.88, 1.0)
    c.add("upperleg.R", x=-40 * on)
    c.add("lowerleg.R", x=80 * on)
    c.add("foot.R", x=20 * on)
    crouch = on * (1 - np.cos(2 * np.pi * 3 * c.s)) / 2
    c.add("upperleg.L", x=-20 * (1 - crouch) * on)
    c.add("lowerleg.L", x=30 * (1 - crouch) * on)
    c.add("upperarm", z=on * (60 + 10 * sin(c.s, 3, 0.25)), y=-15 * on)
    c.add("lowerarm", y=-30 * on)
    c.travel[:, 1] = 0.12 * np.clip(sin(c.s, 3.0, -0.25 + 0.25), 0, None) * on


@_motion("pick_up", 60, "bends knees and back to pick something up from the floor with the right hand")
def _pick_up(c: Clip) -> None:
    d = window(c.s, 0.0, 0.4, 0.6, 1.0)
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
def _torso_twist(c: Clip) -> None:
    g = window(c.s, 0.0, 0.15, 0.85, 1.0)
    tw = sin(c.s, 1.5) * window(c.s, 0.1, 0.2, 0.8, 0.9)
    c.add("upperarm", z=72 * g, y=-10 * g)
    c.add("lowerarm", y=-25 * g)
    c.add("spine_lower", y=22 * tw)
    c.add("spine_upper", y=18 * tw)
    c.add("pelvis", y=15 * tw)
    c.add("neck", y=-10 * tw)


@_motion("basketball_shot", 45, "a jump shot: knee dip, ball up to the forehead, jump, release")
def _basketball_shot(c: Clip) -> None:
    t = [0.0, 0.3, 0.5, 0.62, 0.8, 1.0]
    c.add("upperleg", x=keys(c.s, t, [0, -50, 0, -5, -35, 0]))
    c.add("lowerleg", x=keys(c.s, t, [0, 65, 0, 10, 45, 0]))
    c.add("foot", x=keys(c.s, t, [0, 0, 35, 25, 0, 0]))
    c.add("upperarm.R", y=keys(c.s, t, [0, -80, -88, -88, -60, 0]),
          z=keys(c.s, t, [0, 90, 125, 135, 70, 0]),
          x=keys(c.s, t, [0, -60, -50, -20, -10, 0]))  # fmt: skip
    c.add("lowerarm.R", y=keys(c.s, t, [0, -100, -100, -5, -30, 0]))
    c.add("wrist.R", z=keys(c.s, t, [0, -40, -45, 50, 20, 0]))
    c.add("upperarm.L", y=keys(c.s, t, [0, -80, -85, -80, -50, 0]),
          z=keys(c.s, t, [0, 85, 115, 110, 60, 0]),
          x=keys(c.s, t, [0, -50, -40, -30, 0, 0]))  # fmt: skip
    c.add("lowerarm.L", y=keys(c.s, t, [0, -105, -110, -60, -30, 0]))
    c.add("spine_lower", x=keys(c.s, t, [0, 20, -5, 0, 15, 0]))
    c.flat_feet = True
    c.travel[:, 1] = flight(c.s, 0.48, 0.7, 0.22)


@_motion("kneel", 60, "kneels down on the right knee and stands up again")
def _kneel(c: Clip) -> None:
    d = window(c.s, 0.0, 0.45, 0.6, 1.0)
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
    c = Clip(spec.frames)
    spec.fn(c)
    poses, transl = finish(c)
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
