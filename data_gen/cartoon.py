"""Three cartoon style families of rigged characters: chibi, cartoon and low-poly.

:mod:`data_gen.stylize` makes humans with a bigger head; these families go further, to the
proportions of stylized characters (Mixamo's, RigNet's): super-deformed chibis, long-limbed or
very heavy cartoons, and faceted low-poly meshes. Every character is an Anny body (the
local-change model, one body per call) reshaped on the kit's 21-joint rig with the helpers of
:mod:`data_gen.stylize`: a region is scaled in its bone's frame, blended by its skinning weight,
and the child joints move with the vertices, so the rig still fits the new shape and the
character's own LBS is the exact ground truth of any pose. The result is in the canonical frame
(T-pose, Y up, facing +Z, feet on y = 0, pelvis on the Y axis), weights rows sum to 1, all 17
parts present.

Families
--------
``chibi`` (super-deformed)
    Short legs, arms, torso and neck, thick limbs (the shin thickened again, so the legs are
    stubs, not cones), mitten hands (Anny's shorter, fatter fingers, the hand scaled 0.75x along
    its length and 1.1x across it), big feet and eyes, and a head scaled about its joint (less
    below it, ``jaw``, so the chin does not sink into the chest) until the **measured**
    :attr:`~data_gen.measure.Measurements.head_share` equals the drawn ``head_share`` (bracketed
    secant on the head scale, tolerance 0.002; the scale is ``meta["fitted"]["head_scale"]``).
    Variants: ``stubby`` (young adult to old bodies), ``toddler`` (Anny children, rounder belly,
    shorter legs).
``cartoon``
    ``lanky`` (long, thin limbs, long neck, narrow torso) or ``heavy`` (big belly from Anny's
    ``stomach-pregnant`` change and the bone-frame belly, wide torso, thick limbs, short legs),
    both with a slightly bigger head and oversized hands and feet: the hands and feet are scaled
    about the wrist and ankle until the **measured** ``hand_size`` and ``foot_size`` are
    ``hand_ratio`` / ``foot_ratio`` times the average human's (fixed-point iteration, within
    0.5 %), so every cartoon's hands and feet are at least :data:`CARTOON_MIN_FACTOR` = 1.5 times
    the average human's, relative to the height.
``lowpoly``
    A body (an Anny human with the training humans' phenotype ranges, a chibi or a cartoon, by
    :data:`LOWPOLY_SOURCES`) without its small inner shells (eyeballs, teeth), Taubin-smoothed
    (``presmooth`` lambda/mu pairs, so the decimator wastes less of the budget on the eye sockets
    and lips and folds fewer of them over), decimated by quadric edge collapse
    (:func:`data_gen.remesh.decimate`) to ``faces`` triangles (within 3 %), with weights
    transferred from the closest source point (:func:`~data_gen.remesh.transfer_weights`) and
    smoothed ``smooth_iterations`` times (:func:`~data_gen.remesh.smooth_weights`). On a very
    coarse mesh smoothing can take every vertex from a small part (neck, pelvis, a hand): then
    fewer rounds are used, and as a last resort 10 % more faces. ``meta["flat_shading"] = True``.

Parameter ranges
----------------
:data:`RANGES` ``[split][family][variant][name] = (low, high)``, uniform; the ``common`` table
holds what all variants share and a variant's own table overrides it. ``faces``,
``smooth_iterations`` and ``presmooth`` are integers, uniform over ``low..high``. Phenotypes are
Anny's (``gender``, ``age``, ``muscle``, ``weight``, ``height``, ``proportions``; ``age`` 1/3 is a
child, 2/3 a young adult); length and thickness factors are those of
:class:`data_gen.stylize.Style` (1 = unchanged).

Chibi (``common``; train / test)::

    head_share      0.27 - 0.40 / 0.27 - 0.43  measured head height / height (the target)
    head_aspect     0.95 - 1.10                head width / height factor (depth gets half)
    jaw             0.25 - 0.45                head growth below its joint, share of (scale - 1)
    neck_length     0.2 - 0.5                  torso_length  0.7 - 0.9 / 0.65 - 0.9
    torso_width     1.0 - 1.25 / 1.0 - 1.3     belly         1.0 - 1.3
    shoulder_width  0.6 - 0.85 / 0.55 - 0.85   eye_scale     0 - 1.5 (Anny eye-scale change)
    arm_length      0.4 - 0.6 / 0.35 - 0.6     leg_length    0.4 - 0.6 / 0.35 - 0.6
    arm_thickness   1.5 - 2.1 / 1.5 - 2.3      leg_thickness 1.3 - 1.8 / 1.3 - 2.0
    shin_thickness  1.1 - 1.3 (on top of leg_thickness)
    hand_scale      1.4 - 2.0 / 1.4 - 2.2      foot_scale    1.1 - 1.5 / 1.1 - 1.7
    mitten          1.0 - 1.6 (Anny finger length -mitten, finger diameter +mitten)
    age 0.45 - 0.9, muscle 0.2 - 0.7, weight 0.3 - 0.8, height 0.2 - 0.6, gender and proportions 0 - 1
    toddler:   age 0.3 - 0.45, belly 1.2 - 1.5 / 1.2 - 1.6, leg_length 0.4 - 0.5 / 0.35 - 0.5
    wide-head: head_aspect 1.2 - 1.4                              (test only)

Cartoon (``common``; train / test)::

    hand_ratio      1.6 - 2.2 / 1.6 - 2.4      measured hand_size / the average human's
    foot_ratio      1.55 - 2.0 / 1.55 - 2.2    measured foot_size / the average human's
    head_scale      1.1 - 1.5 / 1.1 - 1.6      mitten  0.3 - 1.0 (finger length -mitten / 2)
    other factors   0.9 - 1.1 (neck 0.8 - 1.2, shoulders 0.9 - 1.2, belly 1.0 - 1.1)
    age 0.6 - 1, muscle and weight 0.1 - 0.9, height 0.2 - 0.6, gender and proportions 0 - 1
    lanky:  arm_length 1.15 - 1.4 / 1.15 - 1.5, leg_length 1.15 - 1.4 / 1.15 - 1.45,
            arm and leg thickness 0.55 - 0.8 / 0.5 - 0.8, torso_width 0.8 - 0.95,
            torso_length 1.0 - 1.2 / 1.0 - 1.25, neck_length 1.1 - 1.6 / 1.1 - 1.7, weight 0 - 0.3
    heavy:  belly 1.4 - 1.8 / 1.4 - 1.9, torso_width 1.25 - 1.55 / 1.25 - 1.6,
            arm and leg thickness 1.3 - 1.7 / 1.3 - 1.8, leg_length 0.75 - 0.95 / 0.7 - 0.95,
            neck_length 0.5 - 0.9, weight 0.7 - 1.0 / 0.7 - 1.1, stomach 0.3 - 1.0 (Anny)
    brute:  shoulder_width 1.25 - 1.55, arm_length 1.1 - 1.35, arm_thickness 1.6 - 2.0,
            leg_length 0.6 - 0.8, leg_thickness 0.8 - 1.0, head_scale 0.75 - 0.9,
            torso_width 1.25 - 1.5, neck_length 0.4 - 0.7, muscle 0.8 - 1.0,
            vshape 0.5 - 1.5 (Anny torso V-shape)                 (test only)

Low-poly (``common``; train / test)::

    faces              450 - 2000               triangles after decimation
    smooth_iterations  0 - 2                    weight smoothing rounds on the coarse mesh
    presmooth          5 - 15                   Taubin pairs before decimation
    ultra-low: faces 300 - 450                                    (test only)
    source: human 0.34, chibi 0.33, cartoon 0.33 (the source's own split ranges)

Variants and their probabilities (:data:`VARIANT_WEIGHTS`); the test-only variant of each family
(:data:`TEST_ONLY_VARIANTS`) is the held-out style, the rest of the test ranges extend the train
ones only slightly::

    family    train                          test
    chibi     stubby 0.6, toddler 0.4        stubby 0.4, toddler 0.3, wide-head 0.3
    cartoon   lanky 0.5, heavy 0.5           lanky 0.35, heavy 0.35, brute 0.3
    lowpoly   standard 1.0                   standard 0.7, ultra-low 0.3

Measured ranges
---------------
:func:`data_gen.measure.measure` over 150 characters per family and split (min - max; the
average human: head share 0.14, arm span 1.02, leg ratio 0.52, hand 0.113, foot 0.153)::

    family / split  height (m)   head_share   arm_span     leg_ratio    hand_size      foot_size     faces
    chibi train     0.77 - 1.65  0.27 - 0.40  0.71 - 1.17  0.31 - 0.43  0.129 - 0.238  0.20 - 0.34   27420
    chibi test      0.80 - 1.90  0.27 - 0.43  0.62 - 1.21  0.29 - 0.43  0.123 - 0.262  0.19 - 0.39   27420
    cartoon train   1.33 - 2.51  0.12 - 0.21  1.06 - 1.44  0.45 - 0.61  0.181 - 0.249  0.24 - 0.31   27420
    cartoon test    1.15 - 2.62  0.12 - 0.21  1.00 - 1.86  0.44 - 0.62  0.183 - 0.271  0.24 - 0.34   27420
    lowpoly train   0.84 - 2.47  0.12 - 0.40  0.76 - 1.51  0.31 - 0.59  0.096 - 0.247  0.14 - 0.34   444-1942
    lowpoly test    0.83 - 2.53  0.11 - 0.43  0.69 - 1.88  0.31 - 0.61  0.092 - 0.268  0.14 - 0.37   300-1942

Chibi and cartoon keep Anny's 4 shells (body, teeth, two eyeballs), low-poly characters have 1.
At 300 - 450 faces (``ultra-low``) a low-poly face shows a few folded facets: quadric
decimation cannot keep a nose and eye sockets with so few triangles.

Seeds
-----
:func:`sample_chibi`, :func:`sample_cartoon` and :func:`sample_lowpoly` build item ``i`` with
:func:`make_character` and seed ``seed * 100_000 + i``; the family and split are mixed into each
item's random stream and each Anny body is built on its own, so an item is the same whatever
else is built and in which order, and the splits never share a character. ``meta`` records
``family``, ``split``, ``variant``, ``seed``, ``params`` (as drawn, :func:`draw_params`),
``fitted`` (the solved scales, low-poly's actual target and smoothing rounds), ``measured``
(:func:`data_gen.measure.measure`) and ``flat_shading``.
"""

from __future__ import annotations

import numpy as np

from data_gen.humans import PHENOTYPE_RANGES
from data_gen import measure as measure_lib
from data_gen import remesh
from data_gen import stylize
from zptlib.core import mesh as meshlib
from zptlib.core import skeleton
from zptlib.core.character import Character

J = skeleton.HUMAN.joint_index
FAMILIES: tuple[str, ...] = ("chibi", "cartoon", "lowpoly")
SPLITS: tuple[str, ...] = ("train", "test")
_PHENO = ("gender", "age", "muscle", "weight", "height", "proportions")

_CHIBI_TRAIN = {
    "gender": (0.0, 1.0), "age": (0.45, 0.9), "muscle": (0.2, 0.7), "weight": (0.3, 0.8),
    "height": (0.2, 0.6), "proportions": (0.0, 1.0),
    "head_share": (0.27, 0.40), "head_aspect": (0.95, 1.1), "jaw": (0.25, 0.45),
    "neck_length": (0.2, 0.5), "torso_length": (0.7, 0.9), "torso_width": (1.0, 1.25),
    "belly": (1.0, 1.3), "shoulder_width": (0.6, 0.85), "arm_length": (0.4, 0.6), "leg_length": (0.4, 0.6),
    "arm_thickness": (1.5, 2.1), "leg_thickness": (1.3, 1.8), "shin_thickness": (1.1, 1.3),
    "hand_scale": (1.4, 2.0), "foot_scale": (1.1, 1.5), "eye_scale": (0.0, 1.5), "mitten": (1.0, 1.6),
}  # fmt: skip
_CARTOON_TRAIN = {
    "gender": (0.0, 1.0), "age": (0.6, 1.0), "muscle": (0.1, 0.9), "weight": (0.1, 0.9),
    "height": (0.2, 0.6), "proportions": (0.0, 1.0),
    "hand_ratio": (1.6, 2.2), "foot_ratio": (1.55, 2.0), "head_scale": (1.1, 1.5), "mitten": (0.3, 1.0),
    "neck_length": (0.8, 1.2), "torso_length": (0.9, 1.1), "torso_width": (0.9, 1.1), "belly": (1.0, 1.1),
    "shoulder_width": (0.9, 1.2), "arm_length": (0.9, 1.1), "leg_length": (0.9, 1.1),
    "arm_thickness": (0.9, 1.1), "leg_thickness": (0.9, 1.1), "stomach": (0.0, 0.0), "vshape": (0.0, 0.0),
}  # fmt: skip

#: Parameter ranges ``[split][family][variant][name] = (low, high)``; ``common`` is shared by the
#: variants of a family and overridden by a variant's own entries (see the module docstring).
RANGES: dict[str, dict[str, dict[str, dict[str, tuple[float, float]]]]] = {
    "train": {
        "chibi": {
            "common": _CHIBI_TRAIN,
            "stubby": {},
            "toddler": {"age": (0.3, 0.45), "belly": (1.2, 1.5), "leg_length": (0.4, 0.5)},
        },
        "cartoon": {
            "common": _CARTOON_TRAIN,
            "lanky": {"weight": (0.0, 0.3), "arm_length": (1.15, 1.4), "leg_length": (1.15, 1.4),
                      "arm_thickness": (0.55, 0.8), "leg_thickness": (0.55, 0.8), "torso_width": (0.8, 0.95),
                      "torso_length": (1.0, 1.2), "neck_length": (1.1, 1.6)},
            "heavy": {"weight": (0.7, 1.0), "belly": (1.4, 1.8), "torso_width": (1.25, 1.55),
                      "arm_thickness": (1.3, 1.7), "leg_thickness": (1.3, 1.7), "leg_length": (0.75, 0.95),
                      "stomach": (0.3, 1.0), "neck_length": (0.5, 0.9)},
        },
        "lowpoly": {
            "common": {"faces": (450, 2000), "smooth_iterations": (0, 2), "presmooth": (5, 15)},
            "standard": {},
        },
    },
    "test": {
        "chibi": {
            "common": dict(_CHIBI_TRAIN, **{
                "head_share": (0.27, 0.43), "torso_length": (0.65, 0.9), "torso_width": (1.0, 1.3),
                "shoulder_width": (0.55, 0.85), "arm_length": (0.35, 0.6), "leg_length": (0.35, 0.6),
                "arm_thickness": (1.5, 2.3), "leg_thickness": (1.3, 2.0), "hand_scale": (1.4, 2.2),
                "foot_scale": (1.1, 1.7)}),
            "stubby": {},
            "toddler": {"age": (0.3, 0.45), "belly": (1.2, 1.6), "leg_length": (0.35, 0.5)},
            "wide-head": {"head_aspect": (1.2, 1.4)},
        },
        "cartoon": {
            "common": dict(_CARTOON_TRAIN, hand_ratio=(1.6, 2.4), foot_ratio=(1.55, 2.2),
                           head_scale=(1.1, 1.6)),
            "lanky": {"weight": (0.0, 0.3), "arm_length": (1.15, 1.5), "leg_length": (1.15, 1.45),
                      "arm_thickness": (0.5, 0.8), "leg_thickness": (0.5, 0.8), "torso_width": (0.8, 0.95),
                      "torso_length": (1.0, 1.25), "neck_length": (1.1, 1.7)},
            "heavy": {"weight": (0.7, 1.1), "belly": (1.4, 1.9), "torso_width": (1.25, 1.6),
                      "arm_thickness": (1.3, 1.8), "leg_thickness": (1.3, 1.8), "leg_length": (0.7, 0.95),
                      "stomach": (0.3, 1.0), "neck_length": (0.5, 0.9)},
            "brute": {"muscle": (0.8, 1.0), "shoulder_width": (1.25, 1.55), "arm_length": (1.1, 1.35),
                      "arm_thickness": (1.6, 2.0), "leg_length": (0.6, 0.8), "leg_thickness": (0.8, 1.0),
                      "head_scale": (0.75, 0.9), "torso_width": (1.25, 1.5), "neck_length": (0.4, 0.7),
                      "vshape": (0.5, 1.5)},
        },
        "lowpoly": {
            "common": {"faces": (450, 2000), "smooth_iterations": (0, 2), "presmooth": (5, 15)},
            "standard": {},
            "ultra-low": {"faces": (300, 450)},
        },
    },
}  # fmt: skip

#: Probability of each variant per split and family.
VARIANT_WEIGHTS: dict[str, dict[str, dict[str, float]]] = {
    "train": {"chibi": {"stubby": 0.6, "toddler": 0.4}, "cartoon": {"lanky": 0.5, "heavy": 0.5},
              "lowpoly": {"standard": 1.0}},
    "test": {"chibi": {"stubby": 0.4, "toddler": 0.3, "wide-head": 0.3},
             "cartoon": {"lanky": 0.35, "heavy": 0.35, "brute": 0.3},
             "lowpoly": {"standard": 0.7, "ultra-low": 0.3}},
}  # fmt: skip
#: The held-out variant of each family: drawn in the test split only.
TEST_ONLY_VARIANTS: dict[str, str] = {"chibi": "wide-head", "cartoon": "brute", "lowpoly": "ultra-low"}
#: Bodies a low-poly character is decimated from, with their probabilities.
LOWPOLY_SOURCES: dict[str, float] = {"human": 0.34, "chibi": 0.33, "cartoon": 0.33}
#: Hard bounds on a low-poly character's face count (whatever its target and retries).
LOWPOLY_FACE_LIMITS: tuple[int, int] = (300, 2000)
#: Phenotypes of a low-poly ``human`` source (the ranges of :mod:`data_gen.humans`).
HUMAN_SOURCE_RANGES: dict[str, tuple[float, float]] = PHENOTYPE_RANGES  # the training humans' (one home)
#: A cartoon's measured hand and foot sizes (relative to its height) are at least this many times
#: the average human's (:data:`data_gen.measure.AVERAGE_HUMAN`).
CARTOON_MIN_FACTOR = 1.5

_INT_PARAMS = ("faces", "smooth_iterations", "presmooth")
_FACTORS = ("neck_length", "torso_length", "torso_width", "belly", "shoulder_width", "arm_length",
            "arm_thickness", "leg_length", "leg_thickness")  # fmt: skip


def _rng(family: str, seed: int, split: str) -> np.random.Generator:
    # Family and split are mixed into the stream, so one seed gives unrelated characters in each.
    return np.random.default_rng([int(seed), FAMILIES.index(family), SPLITS.index(split), 0xC47])


def _check(family: str, seed, split: str) -> None:
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")


def _draw(rng: np.random.Generator, family: str, split: str) -> dict:
    weights = VARIANT_WEIGHTS[split][family]
    names = list(weights)
    variant = str(rng.choice(names, p=np.array([weights[k] for k in names]) / sum(weights.values())))
    table = dict(RANGES[split][family]["common"], **RANGES[split][family][variant])
    # Sorted, so the stream does not depend on the order the tables are written in; integers are
    # uniform over lo..hi inclusive.
    params = {k: int(np.floor(rng.uniform(lo, hi + 1))) if k in _INT_PARAMS else float(rng.uniform(lo, hi))
              for k, (lo, hi) in sorted(table.items())}  # fmt: skip
    return {"variant": variant, **params}


def draw_params(family: str, seed: int, split: str = "train") -> dict:
    """The parameters of one character, drawn from :data:`RANGES` (no mesh is built).

    Parameters
    ----------
    family : one of :data:`FAMILIES`.
    seed : per-character seed (``sample_<family>`` uses ``seed * 100_000 + i``).
    split : ``"train"`` or ``"test"``.

    Returns
    -------
    dict with ``variant`` and one value per parameter of the variant's table; low-poly also has
    ``source`` (a key of :data:`LOWPOLY_SOURCES`) and the source body's parameters under
    ``source_params``.
    """
    _check(family, seed, split)
    rng = _rng(family, seed, split)
    p = _draw(rng, family, split)
    if family == "lowpoly":
        src = list(LOWPOLY_SOURCES)
        p["source"] = str(rng.choice(src, p=np.array([LOWPOLY_SOURCES[k] for k in src])))
        if p["source"] == "human":
            pheno = {k: float(rng.uniform(*HUMAN_SOURCE_RANGES[k])) for k in _PHENO}
            p["source_params"] = {"variant": "human", **pheno}
        else:
            p["source_params"] = _draw(rng, p["source"], split)
    return p


# ---------------------------------------------------------------------------------------------
# Building
# ---------------------------------------------------------------------------------------------


def _anny(p: dict, local_changes: dict, name: str) -> Character:
    """One Anny body (T-pose, canonical frame) of the phenotypes in ``p`` and the local changes."""
    from zptlib.core.body import anny_characters

    # Always the local-change model (a zero change when none is used), so every character of a
    # family comes from the same model; one body per call, so a character never depends on which
    # others were built with it.
    lc = {k: np.array([float(v)]) for k, v in local_changes.items()} or {"stomach-pregnant-incr": np.zeros(1)}
    ph = {k: np.array([p[k]]) for k in _PHENO}
    return anny_characters(ph, lc, names=[name])[0]


def _proportioned(base: Character, p: dict, split: str, seed: int, **over) -> Character:
    """:func:`data_gen.stylize.apply_proportions` with the length / thickness factors of ``p``
    (missing ones 1) and ``over`` (head, hand, foot scales); feet on y = 0, pelvis on the axis."""
    factors = {k: p.get(k, 1.0) for k in _FACTORS}
    factors.update(over)
    style = stylize.Style(family=split, seed=seed, **factors)
    return stylize.apply_proportions(base, style)


def _grounded(v: np.ndarray, jt: np.ndarray, used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(V, 3)`` vertices and ``(J, 3)`` joints moved so that the lowest used vertex is on
    y = 0 and the pelvis joint on the Y axis."""
    off = np.array([-jt[0, 0], -v[used, 1].min(), -jt[0, 2]])
    return v + off, jt + off


def _solve_increasing(fn, target: float, lo: float, hi: float, tol: float, what: str) -> float:
    """``x`` in [lo, hi] with ``|fn(x) - target| < tol`` for an increasing ``fn``, by
    bracketed secant steps (Illinois) -- 3 to 6 evaluations here."""
    flo, fhi = fn(lo) - target, fn(hi) - target
    if flo > 0 or fhi < 0:
        raise ValueError(f"{what}: target {target:.3f} outside [{flo + target:.3f}, {fhi + target:.3f}]")
    side = 0
    for _ in range(40):
        x = hi - fhi * (hi - lo) / (fhi - flo) if fhi != flo else 0.5 * (lo + hi)
        fx = fn(x) - target
        if abs(fx) < tol:
            return float(x)
        if fx < 0:
            lo, flo = x, fx
            if side == -1:
                fhi *= 0.5
            side = -1
        else:
            hi, fhi = x, fx
            if side == 1:
                flo *= 0.5
            side = 1
    raise RuntimeError(f"{what}: no solution found for target {target:.3f}")


def _chibi(p: dict, split: str, seed: int, name: str) -> tuple[Character, dict]:
    """A chibi from drawn parameters ``p``: ``(character, {"head_scale": solved scale})``."""
    # Mitten hands: short, fat fingers (Anny's local changes), then the hand scaled less along
    # its length (X in the T-pose) than across it.
    sided = {"eye-scale-incr": p["eye_scale"], "hand-fingers-length-incr": -p["mitten"],
             "hand-fingers-diameter-incr": p["mitten"]}  # fmt: skip
    lcs = {f"{s}-{k}": v for s in "lr" for k, v in sided.items()}
    base = _anny(p, lcs, name)
    body = _proportioned(base, p, split, seed, foot_scale=p["foot_scale"])
    v0 = body.vertices.astype(np.float64)
    jt = body.joints.astype(np.float64)
    w = body.weights.astype(np.float64)
    hs = p["hand_scale"]
    for s in "LR":
        stylize.scale_region(v0, w[:, J(f"wrist.{s}")], jt[J(f"wrist.{s}")], (0.75 * hs, 1.1 * hs, 1.1 * hs))
        # Both leg segments are thickened by leg_thickness already; the shin once more, so the leg
        # is a stub rather than a cone narrowing to the ankle.
        stylize.thicken_segment(v0, jt, w, f"lowerleg.{s}", p["shin_thickness"])
    w_head = body.weights[:, J("head")].astype(np.float64)
    head_lab = body.part_labels() == skeleton.HUMAN.part_index("head")
    used = np.zeros(len(v0), bool)
    used[body.faces.ravel()] = True
    center = jt[J("head")]
    a = p["head_aspect"]

    def scaled(s: float) -> np.ndarray:
        v = v0.copy()
        # The head grows less below its joint (``jaw``), so the chin does not sink into the chest.
        # ``head_aspect`` widens the head sideways and half as much front to back (a round head,
        # not an elongated one).
        scale = (s * a, s, s * (1.0 + 0.5 * (a - 1.0)))
        stylize.scale_region(v, w_head, center, scale, scale_down=1.0 + p["jaw"] * (s - 1.0))
        return v

    def share(s: float) -> float:
        y = scaled(s)[:, 1]
        return float(np.ptp(y[head_lab & used]) / np.ptp(y[used]))

    # The measured share (what measure.head_share reports), not a sampled scale, hits the target.
    s = _solve_increasing(share, p["head_share"], 0.6, 6.0, 0.002, f"chibi {name} head share")
    v, jt = _grounded(scaled(s), jt, used)
    return Character(v, body.faces, body.weights, jt, name=name), {"head_scale": s}


def _cartoon(p: dict, split: str, seed: int, name: str) -> tuple[Character, dict]:
    """A cartoon from drawn parameters ``p``: ``(character, {"hand_scale", "foot_scale"})``."""
    # Glove-like hands: somewhat shorter, fatter fingers before the hands are scaled up.
    sided = {"hand-fingers-length-incr": -0.5 * p["mitten"], "hand-fingers-diameter-incr": p["mitten"]}
    lcs = {f"{s}-{k}": v for s in "lr" for k, v in sided.items()}
    if p["stomach"] > 0:
        lcs["stomach-pregnant-incr"] = p["stomach"]
    if p["vshape"] > 0:
        lcs["torso-vshape-incr"] = p["vshape"]
    base = _anny(p, lcs, name)
    body = _proportioned(base, p, split, seed, head_scale=p["head_scale"])
    v0 = body.vertices.astype(np.float64)
    jt = body.joints.astype(np.float64)
    w = body.weights.astype(np.float64)
    lab = body.part_labels()
    used = np.zeros(len(v0), bool)
    used[body.faces.ravel()] = True
    parts = {
        k: (lab == skeleton.HUMAN.part_index(k)) & used for k in ("hand.L", "hand.R", "foot.L", "foot.R")
    }
    ref = measure_lib.AVERAGE_HUMAN

    def scaled(sh: float, sf: float) -> np.ndarray:
        v = v0.copy()
        for s in "LR":
            stylize.scale_region(v, w[:, J(f"wrist.{s}")], jt[J(f"wrist.{s}")], sh)
            stylize.scale_region(v, w[:, J(f"foot.{s}")], jt[J(f"foot.{s}")], sf)
        return v

    def ratios(v: np.ndarray) -> tuple[float, float]:
        h = np.ptp(v[used, 1])
        size = {k: float(np.ptp(v[m], axis=0).max()) for k, m in parts.items()}
        hand = 0.5 * (size["hand.L"] + size["hand.R"]) / h / ref["hand_size"]
        foot = 0.5 * (size["foot.L"] + size["foot.R"]) / h / ref["foot_size"]
        return hand, foot

    # Hands and feet are scaled until their measured size (relative to the height, which the
    # feet change) hits the target ratio to the average human: a fixed-point iteration, since
    # each size is nearly proportional to its own scale.
    sh, sf = p["hand_ratio"], p["foot_ratio"]
    for _ in range(20):
        rh, rf = ratios(scaled(sh, sf))
        if abs(rh / p["hand_ratio"] - 1) < 0.005 and abs(rf / p["foot_ratio"] - 1) < 0.005:
            break
        sh *= p["hand_ratio"] / rh
        sf *= p["foot_ratio"] / rf
    else:
        raise RuntimeError(f"cartoon {name}: hand / foot sizes did not converge ({rh:.3f}, {rf:.3f})")
    v, jt = _grounded(scaled(sh, sf), jt, used)
    return Character(v, body.faces, body.weights, jt, name=name), {"hand_scale": sh, "foot_scale": sf}


def _human(p: dict, name: str) -> tuple[Character, dict]:
    """A plain Anny human (a low-poly source): ``(character, {})``."""
    return _anny(p, {}, name), {}


def _lowpoly(p: dict, split: str, seed: int, name: str) -> tuple[Character, dict]:
    """A low-poly character: ``(character, fitted)``, ``fitted`` holding the source's solved
    scales, its face count, the final decimation target and the weight smoothing rounds used."""
    sp = p["source_params"]
    if p["source"] == "human":
        src, fitted = _human(sp, name)
    else:
        src, fitted = _BUILDERS[p["source"]](sp, split, seed, name)
    v = src.vertices.astype(np.float64)
    f = src.faces
    w = src.weights.astype(np.float64)
    # At a few hundred faces an eyeball would be a handful of slivers and the teeth a blob inside
    # the head: keep only the components with at least 5 % of the vertices (the body).
    n, lab = meshlib.connected_components(f, len(v))
    big = np.bincount(lab, minlength=n) >= 0.05 * len(v)
    f = f[big[lab[f[:, 0]]]]
    # Taubin smoothing first (lambda / mu pairs, which hardly shrink the body): quadric
    # decimation would spend a small budget on creases (eye sockets, nostrils, lips) and fold
    # more of them over.
    adj = meshlib.vertex_adjacency(f, len(v))
    x = v.copy()
    for _ in range(p["presmooth"]):
        x = meshlib.laplacian_smooth(x, adj, 1, lam=0.5)
        x = meshlib.laplacian_smooth(x, adj, 1, lam=-0.53)
    target = p["faces"]
    for _ in range(8):
        dv, df = _decimate_to(x, f, target)
        # Smoothing weights on a coarse mesh averages over long edges: a small part (neck,
        # pelvis, a hand) can lose every vertex's argmax. Fewer rounds, then more faces, until
        # all 17 parts have vertices.
        # Weights come from the smoothed surface, the one the decimated vertices lie on.
        raw = remesh.transfer_weights(x, f, w, dv)
        for it in range(p["smooth_iterations"], -1, -1):
            dw = remesh.smooth_weights(df, raw, iterations=it)
            if len(np.unique(skeleton.HUMAN.part_labels_from_weights(dw))) == skeleton.HUMAN.num_parts:
                break
        else:
            target = min(LOWPOLY_FACE_LIMITS[1], int(round(target * 1.1)))
            continue
        break
    else:
        raise RuntimeError(f"low-poly {name}: parts missing even at {len(df)} faces")
    used = np.ones(len(dv), bool)
    dv, jt = _grounded(dv, src.joints.astype(np.float64), used)
    fitted = dict(
        fitted, source_faces=int(len(src.faces)), target_faces=int(target), smooth_iterations=int(it)
    )
    return Character(dv, df, dw, jt, name=name), fitted


def _decimate_to(v: np.ndarray, f: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadric decimation to ``target`` faces (within 3 %, and never outside
    :data:`LOWPOLY_FACE_LIMITS`): the decimator takes a vertex count, and a closed genus-0 surface
    has ``2 V - 4`` faces, so a few corrections are enough."""
    lo = max(LOWPOLY_FACE_LIMITS[0], 0.97 * target)
    hi = min(LOWPOLY_FACE_LIMITS[1], 1.03 * target)
    tv = target // 2 + 2
    for _ in range(8):
        dv, df = remesh.decimate(v, f, tv)
        if lo <= len(df) <= hi:
            return dv, df
        # Aim at the middle of the window: the face count is not exactly linear in the target.
        tv = max(8, int(round(tv * 0.5 * (lo + hi) / len(df))))
    raise RuntimeError(f"decimation to {target} faces gave {len(df)}")


_BUILDERS = {"chibi": _chibi, "cartoon": _cartoon, "lowpoly": _lowpoly}


def make_character(family: str, seed: int, split: str = "train") -> Character:
    """One character of a family, from its own seed only.

    Parameters
    ----------
    family : one of :data:`FAMILIES`.
    seed : per-character seed.
    split : ``"train"`` or ``"test"``.

    Returns
    -------
    Character (T-pose, canonical frame, feet on y = 0, pelvis on the Y axis), ``meta`` with
    ``family``, ``split``, ``variant``, ``seed``, ``params`` (drawn), ``fitted`` (solved scales),
    ``measured`` (:func:`data_gen.measure.measure`) and ``flat_shading``.
    """
    p = draw_params(family, seed, split)
    name = f"{family}-{split}-{int(seed)}"
    char, fitted = _BUILDERS[family](p, split, int(seed), name)
    w = char.weights.astype(np.float64)
    w /= w.sum(1, keepdims=True)
    char = Character(char.vertices, char.faces, w, char.joints, name=name)
    char.meta = {
        "source": "data_gen.cartoon",
        "family": family,
        "split": split,
        "variant": p["variant"],
        "seed": int(seed),
        "params": p,
        "fitted": {k: v if isinstance(v, int) else float(v) for k, v in fitted.items()},
        "flat_shading": family == "lowpoly",
        "measured": measure_lib.measure(char).as_dict(),
    }
    return char


def sample_family(family: str, n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` characters of a family.

    Parameters
    ----------
    family : one of :data:`FAMILIES`.
    n : number of characters.
    seed : base seed; character ``i`` is ``make_character(family, seed * 100_000 + i, split)``, so
        it is the same whatever else is built and in which order.
    split : ``"train"`` or ``"test"`` (the test split has the test-only variant and slightly wider
        ranges, see :data:`RANGES`).

    Returns
    -------
    list of ``n`` rigged Characters (vertices ``(V, 3)``, faces ``(F, 3)``, weights ``(V, 21)``,
    joints ``(21, 3)``), each with its ``meta`` (see :func:`make_character`).
    """
    if not isinstance(n, (int, np.integer)) or n <= 0:
        raise ValueError(f"n must be a positive int, got {n!r}")
    _check(family, seed, split)
    return [make_character(family, int(seed) * 100_000 + i, split) for i in range(int(n))]


def sample_chibi(n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` chibi characters: :func:`sample_family` with ``family="chibi"`` (see the module docstring)."""
    return sample_family("chibi", n, seed, split)


def sample_cartoon(n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` cartoon characters: :func:`sample_family` with ``family="cartoon"`` (see the module
    docstring)."""
    return sample_family("cartoon", n, seed, split)


def sample_lowpoly(n: int, seed: int, split: str = "train") -> list[Character]:
    """``n`` low-poly characters: :func:`sample_family` with ``family="lowpoly"`` (see the module
    docstring)."""
    return sample_family("lowpoly", n, seed, split)
