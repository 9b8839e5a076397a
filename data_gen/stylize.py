"""Stylized rigged characters from Anny: the stand-in for the paper's RigNet (training) and Mixamo
(test) characters, with exact ground truth from each character's own rig.

A character is made in three steps (:func:`stylize_stages` returns all three, for the notebook):

1. **Proportions.** An Anny body with phenotype extremes and some of its local changes pushed past
   their usual range (``|value| <= 1.5`` train, ``<= 2`` test), then proportion factors applied
   on our 21-joint rig: a region is scaled in its bone's frame, weighted by its skinning weight
   (smooth at the joints), and the child joints move with the vertices, so the rig still fits:

   * ``stretch`` of a segment j -> c by factor s: every vertex moves by
     ``(s - 1)(t_c - t_j) (W_desc + w_j clip(u, 0, 1))``, with ``u`` the vertex's position along
     the bone, ``w_j`` its weight on j, ``W_desc`` its weight on j's descendants; the
     descendant joints move by the full ``(s - 1)(t_c - t_j)``;
   * ``scale`` of a region about a joint: ``v + (S - I)(v - t_j) w_j`` (head, hands, feet; the
     head scales less below its joint so the chin does not sink into the chest);
   * ``thickness`` of a limb segment: the part of ``v - t_j`` orthogonal to the bone scaled by
     ``1 + (r - 1) w_j``.

2. **Accessories** from :mod:`data_gen.accessories` (16 kinds, 4 of them test-only), closed
   shells skinned rigidly to one joint or blended along a chain.

3. **Topology** (:mod:`data_gen.remesh`): every character is re-meshed, either by quadric
   decimation (components kept, accessories stay separate shells) or by winding-number voxel
   re-meshing (shells fuse; accessories are fused with the body or appended as separate shells),
   to 3k-12k vertices; weights are transferred from the closest source point and smoothed.

Proportion factors (uniform in the range, drawn around 1 by an archetype; see :func:`sample_style`):

==============  ============  ============  ====================================================
factor          train         test          meaning
==============  ============  ============  ====================================================
head_scale      0.9 - 1.8     0.9 - 2.5     head group scaled about the head joint
neck_length     0.6 - 1.4     0.4 - 1.6     neck segment length
torso_length    0.85 - 1.2    0.75 - 1.3    both spine segments
torso_width     0.85 - 1.3    0.8 - 1.5     chest and abdomen, sideways (and half as much deep)
belly           1.0 - 1.4     1.0 - 1.7     abdomen pushed forward and sideways
shoulder_width  0.8 - 1.5     0.7 - 1.8     clavicle and shoulder segments
arm_length      0.75 - 1.25   0.6 - 1.4     upper and lower arm segments
arm_thickness   0.8 - 1.4     0.7 - 1.7     radial, upper and lower arm
leg_length      0.7 - 1.25    0.6 - 1.4     upper and lower leg segments
leg_thickness   0.8 - 1.4     0.7 - 1.6     radial, thigh and shin
hand_scale      0.9 - 1.6     0.8 - 2.0     hand group about the wrist
foot_scale      0.9 - 1.5     0.8 - 1.9     foot group about the ankle
==============  ============  ============  ====================================================

Every test character has at least one factor outside the train range (its "signature"
exaggeration) and at least one test-only accessory; train and test seeds are disjoint and
:func:`sample_style` mixes the family into its random stream. Phenotypes: gender, muscle,
weight, proportions in [0, 1], height in [0, 1], age in [0.4, 1] (child to old; Anny's children
have a larger head) for train; test extrapolates weight and muscle to [-0.15, 1.15].
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from data_gen import accessories as acc_lib
from data_gen import remesh
from zptlib.core import mesh as meshlib
from zptlib.core import skeleton
from zptlib.core.character import Character

J = skeleton.HUMAN.joint_index
FAMILIES = ("train", "test")
ANNY_VERTICES = 13718

#: Proportion factor ranges per family (low, high); see the module docstring.
FACTOR_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "train": {
        "head_scale": (0.9, 1.8), "neck_length": (0.6, 1.4), "torso_length": (0.85, 1.2),
        "torso_width": (0.85, 1.3), "belly": (1.0, 1.4), "shoulder_width": (0.8, 1.5),
        "arm_length": (0.75, 1.25), "arm_thickness": (0.8, 1.4), "leg_length": (0.7, 1.25),
        "leg_thickness": (0.8, 1.4), "hand_scale": (0.9, 1.6), "foot_scale": (0.9, 1.5),
    },
    "test": {
        "head_scale": (0.9, 2.5), "neck_length": (0.4, 1.6), "torso_length": (0.75, 1.3),
        "torso_width": (0.8, 1.5), "belly": (1.0, 1.7), "shoulder_width": (0.7, 1.8),
        "arm_length": (0.6, 1.4), "arm_thickness": (0.7, 1.7), "leg_length": (0.6, 1.4),
        "leg_thickness": (0.7, 1.6), "hand_scale": (0.8, 2.0), "foot_scale": (0.8, 1.9),
    },
}  # fmt: skip
FACTORS: tuple[str, ...] = tuple(FACTOR_RANGES["train"])

#: Phenotype ranges per family (Anny's phenotypes; values outside [0, 1] are extrapolated).
PHENOTYPE_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "train": {"gender": (0, 1), "age": (0.4, 1), "muscle": (0, 1), "weight": (0, 1), "height": (0, 1),
              "proportions": (0, 1)},
    "test": {"gender": (0, 1), "age": (0.4, 1), "muscle": (-0.15, 1.15), "weight": (-0.15, 1.15),
             "height": (0, 1), "proportions": (0, 1)},
}  # fmt: skip

#: Anny local changes used (body-scale ones; ``l-``/``r-`` pairs get the same value, so the
#: characters stay symmetric). The stomach is capped at 1.0: beyond it the belly of a child becomes a flat disc, at 2.5 the surface folds.
LOCAL_CHANGES: tuple[str, ...] = (
    "head-scale-vert-incr", "head-scale-horiz-incr", "head-scale-depth-incr", "head-fat-incr",
    "neck-scale-horiz-incr", "measure-neck-circ-incr", "torso-scale-horiz-incr",
    "torso-scale-depth-incr", "torso-vshape-incr", "measure-shoulder-dist-incr",
    "hip-scale-horiz-incr", "hip-scale-depth-incr", "buttocks-volume-incr", "stomach-pregnant-incr",
    "measure-upperarm-circ-incr", "measure-thigh-circ-incr", "measure-calf-circ-incr",
    "hand-scale-incr", "foot-scale-incr", "ear-scale-incr", "nose-volume-incr", "nose-scale-horiz-incr",
    "chin-prominent-incr", "mouth-scale-horiz-incr", "eye-scale-incr",
)  # fmt: skip
_SIDED = {"hand-scale-incr", "foot-scale-incr", "ear-scale-incr", "eye-scale-incr"}
_LC_MAX = {"train": 1.5, "test": 2.0}
_LC_CAP = {"stomach-pregnant-incr": 1.0}

#: Archetypes: which factors are pushed up (+) or down (-) together.
ARCHETYPES: dict[str, dict[str, int]] = {
    "chibi": {"head_scale": +1, "leg_length": -1, "arm_length": -1, "neck_length": -1, "torso_length": -1,
              "hand_scale": +1},
    "brute": {"shoulder_width": +1, "arm_length": +1, "arm_thickness": +1, "head_scale": -1, "leg_length": -1,
              "torso_width": +1, "hand_scale": +1},
    "lanky": {"leg_length": +1, "arm_length": +1, "arm_thickness": -1, "leg_thickness": -1, "torso_width": -1,
              "neck_length": +1},
    "toon": {"head_scale": +1, "hand_scale": +1, "foot_scale": +1, "neck_length": -1},
    "heavy": {"belly": +1, "torso_width": +1, "leg_thickness": +1, "arm_thickness": +1, "leg_length": -1},
    "mixed": {},
}  # fmt: skip
#: Factors that a test character may exaggerate beyond the train range (its signature).
SIGNATURE_FACTORS: tuple[str, ...] = ("head_scale", "leg_length", "arm_length", "shoulder_width",
                                      "arm_thickness", "hand_scale", "neck_length")  # fmt: skip
REMESH_MODES = ("decimate", "voxel")


@dataclass
class Style:
    """How one stylized character is made (all ranges in the module docstring).

    Attributes
    ----------
    family : ``"train"`` or ``"test"``.
    seed : the seed it was sampled with (also drives accessories and re-meshing).
    archetype : key of :data:`ARCHETYPES`.
    phenotype : Anny phenotype name -> value.
    local_changes : Anny local change label -> value (both sides listed for sided ones).
    head_scale ... foot_scale : proportion factors (1 = unchanged).
    accessories : accessory kinds, from :data:`data_gen.accessories.ACCESSORY_KINDS`.
    remesh : ``"decimate"`` or ``"voxel"``.
    fuse_accessories : voxel mode only: fuse the accessories with the body (one solid) instead
        of appending them as separate shells.
    target_vertices : vertex budget of the whole re-meshed character (body and accessories).
    voxel_size : voxel edge as a fraction of the character's height (voxel mode).
    """

    family: str
    seed: int
    archetype: str = "mixed"
    phenotype: dict = field(default_factory=dict)
    local_changes: dict = field(default_factory=dict)
    head_scale: float = 1.0
    neck_length: float = 1.0
    torso_length: float = 1.0
    torso_width: float = 1.0
    belly: float = 1.0
    shoulder_width: float = 1.0
    arm_length: float = 1.0
    arm_thickness: float = 1.0
    leg_length: float = 1.0
    leg_thickness: float = 1.0
    hand_scale: float = 1.0
    foot_scale: float = 1.0
    accessories: tuple = ()
    remesh: str = "decimate"
    fuse_accessories: bool = False
    target_vertices: int = 6000
    voxel_size: float = 1 / 110

    def factors(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in FACTORS}

    def validate(self) -> "Style":
        """Raise ``ValueError`` on an unusable style; returns itself."""
        if self.family not in FAMILIES:
            raise ValueError(f"style family must be one of {FAMILIES}, got {self.family!r}")
        for k, v in self.factors().items():
            if not (np.isfinite(v) and 0.25 <= v <= 4.0):
                raise ValueError(f"style factor {k}={v} outside the usable range [0.25, 4]")
        bad = [a for a in self.accessories if a not in acc_lib.ACCESSORY_KINDS]
        if bad:
            raise ValueError(f"unknown accessory kinds {bad}; kinds are {acc_lib.ACCESSORY_KINDS}")
        if self.remesh not in REMESH_MODES:
            raise ValueError(f"remesh must be one of {REMESH_MODES}, got {self.remesh!r}")
        if not 500 <= int(self.target_vertices) <= 50_000:
            raise ValueError(f"target_vertices must be in [500, 50000], got {self.target_vertices}")
        if not 1 / 300 <= self.voxel_size <= 1 / 40:
            raise ValueError(f"voxel_size must be in [1/300, 1/40] of the height, got {self.voxel_size}")
        return self

    def to_meta(self) -> dict:
        d = asdict(self)
        d["accessories"] = list(self.accessories)
        return d


# ---------------------------------------------------------------------------------------------
# Sampling styles
# ---------------------------------------------------------------------------------------------


def _draw_factor(rng, lo: float, hi: float, direction: int) -> float:
    # Half of the range on each side of 1; an archetype picks the side and the outer half of it.
    lo, hi = min(lo, 1.0), max(hi, 1.0)
    if direction > 0:
        return float(1.0 + (hi - 1.0) * rng.uniform(0.45, 1.0))
    if direction < 0:
        return float(1.0 - (1.0 - lo) * rng.uniform(0.45, 1.0))
    u = rng.uniform(-1, 1)
    return float(1.0 + (hi - 1.0) * u * 0.7) if u > 0 else float(1.0 + (1.0 - lo) * u * 0.7)


def _draw_accessories(rng, family: str) -> tuple[str, ...]:
    if family == "train":
        kinds = list(acc_lib.TRAIN_KINDS)
        n = int(rng.choice([0, 1, 1, 2, 2, 3]))
        chosen: list[str] = []
    else:
        kinds = list(acc_lib.ACCESSORY_KINDS)
        n = int(rng.choice([1, 2, 2, 3]))
        chosen = [str(rng.choice(acc_lib.TEST_ONLY_KINDS))]  # out of distribution by design
    order = rng.permutation(kinds)
    for k in order:
        if len(chosen) >= n:
            break
        k = str(k)
        if k in chosen or any(frozenset((k, c)) in acc_lib.EXCLUSIVE for c in chosen):
            continue
        chosen.append(k)
    return tuple(sorted(chosen, key=acc_lib.ACCESSORY_KINDS.index))


def sample_style(family: str, seed: int) -> Style:
    """Draw one style of a family.

    Parameters
    ----------
    family : ``"train"`` (the stylized training set) or ``"test"`` (held-out, more extreme
        proportions and test-only accessories).
    seed : random seed; the family is mixed into the stream, so the same seed gives different
        styles in the two families.

    Returns
    -------
    Style, validated.
    """
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    rng = np.random.default_rng([int(seed), FAMILIES.index(family), 7211])
    archetype = str(rng.choice(list(ARCHETYPES)))
    dirs = ARCHETYPES[archetype]
    fr = FACTOR_RANGES[family]
    train = FACTOR_RANGES["train"]
    if family == "train":
        factors = {k: _draw_factor(rng, *fr[k], dirs.get(k, 0)) for k in FACTORS}
    else:
        # Draw inside the train range, then exaggerate one or two signature factors beyond it.
        factors = {k: _draw_factor(rng, *train[k], dirs.get(k, 0)) for k in FACTORS}
        sig = [k for k in SIGNATURE_FACTORS if dirs.get(k, 0) != 0] or list(SIGNATURE_FACTORS)
        for k in rng.choice(sig, size=min(len(sig), int(rng.integers(1, 3))), replace=False):
            k = str(k)
            d = dirs.get(k, 0) or (1 if rng.random() < 0.6 else -1)
            (tlo, thi), (lo, hi) = train[k], fr[k]
            if d > 0 and hi > thi:
                factors[k] = float(rng.uniform(thi + 0.1 * (hi - thi), hi))
            elif lo < tlo:
                factors[k] = float(rng.uniform(lo, tlo - 0.1 * (tlo - lo)))
            else:
                factors[k] = float(rng.uniform(thi + 0.1 * (hi - thi), hi))
    phen = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in PHENOTYPE_RANGES[family].items()}
    lcs: dict[str, float] = {}
    for name in rng.choice(LOCAL_CHANGES, size=int(rng.integers(2, 8)), replace=False):
        name = str(name)
        mag = rng.uniform(0.3, _LC_MAX[family])
        val = float(np.clip(mag * rng.choice([-1, 1]), -_LC_CAP.get(name, 9), _LC_CAP.get(name, 9)))
        for lab in [f"l-{name}", f"r-{name}"] if name in _SIDED else [name]:
            lcs[lab] = val
    mode = "voxel" if rng.random() < 0.3 else "decimate"
    return Style(
        family=family, seed=int(seed), archetype=archetype, phenotype=phen, local_changes=lcs,
        accessories=_draw_accessories(rng, family), remesh=mode,
        fuse_accessories=bool(mode == "voxel" and rng.random() < 0.5),
        target_vertices=int(rng.integers(3000, 10001)), voxel_size=float(1 / rng.uniform(80, 105)),
        **factors,
    ).validate()  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Step 1: proportions on the 21-joint rig
# ---------------------------------------------------------------------------------------------

#: The child joint that gives each stretched segment its direction.
_CHILD = {
    "pelvis": "spine_lower", "spine_lower": "spine_upper", "spine_upper": "neck", "neck": "head",
    **{f"{b}.{s}": f"{c}.{s}" for s in "LR" for b, c in [
        ("clavicle", "shoulder"), ("shoulder", "upperarm"), ("upperarm", "lowerarm"), ("lowerarm", "wrist"),
        ("upperleg", "lowerleg"), ("lowerleg", "foot")]},
}  # fmt: skip


def _descendants(j: int) -> np.ndarray:
    out = [j]
    for k in range(j + 1, skeleton.HUMAN.num_joints):
        if skeleton.HUMAN.parents[k] in out:
            out.append(k)
    return np.array(out[1:], dtype=np.int64)


def stretch_segment(v: np.ndarray, joints: np.ndarray, w: np.ndarray, joint: str, factor: float) -> None:
    """Lengthen (factor > 1) or shorten the bone ``joint -> child`` in place (see module doc)."""
    j, c = J(joint), J(_CHILD[joint])
    axis = joints[c] - joints[j]
    d = (factor - 1.0) * axis
    u = np.clip((v - joints[j]) @ axis / max(axis @ axis, 1e-12), 0.0, 1.0)
    desc = _descendants(j)
    amount = w[:, desc].sum(1) + w[:, j] * u
    v += amount[:, None] * d
    joints[desc] += d


def scale_region(v: np.ndarray, w_region: np.ndarray, center: np.ndarray, scale_up, scale_down=None) -> None:
    """Scale vertices about ``center`` by ``(3,)`` factors, blended by ``w_region (V,)``, in place;
    ``scale_down`` (optional) replaces the y factor below the centre."""
    o = v - center
    s = np.broadcast_to(np.asarray(scale_up, dtype=np.float64), (3,))
    S = np.tile(s, (len(v), 1))
    if scale_down is not None:
        S[o[:, 1] < 0, 1] = scale_down
    v += o * (S - 1.0) * w_region[:, None]


def thicken_segment(v: np.ndarray, joints: np.ndarray, w: np.ndarray, joint: str, factor: float) -> None:
    """Scale the distance of the segment's vertices from its bone axis, in place."""
    j, c = J(joint), J(_CHILD[joint])
    a = joints[c] - joints[j]
    a = a / np.linalg.norm(a)
    o = v - joints[j]
    perp = o - (o @ a)[:, None] * a
    v += (factor - 1.0) * w[:, j][:, None] * perp


def apply_proportions(base: Character, style: Style) -> Character:
    """Step 1: the base body with the style's proportion factors (same topology, same weights).

    The result stands on y = 0 with the pelvis on the Y axis."""
    v = base.vertices.astype(np.float64).copy()
    jt = base.joints.astype(np.float64).copy()
    w = base.weights.astype(np.float64)
    for s in "LR":
        for seg in ("upperarm", "lowerarm"):
            thicken_segment(v, jt, w, f"{seg}.{s}", style.arm_thickness)
        for seg in ("upperleg", "lowerleg"):
            thicken_segment(v, jt, w, f"{seg}.{s}", style.leg_thickness)
    spine_x = np.array([0.0, 0.0, 0.0])
    torso = w[:, J("spine_upper")] + w[:, J("spine_lower")]
    spine_x[:] = [0.0, jt[J("spine_lower"), 1], jt[J("spine_lower"), 2]]
    tw = style.torso_width
    o = v - spine_x
    v[:, 0] += o[:, 0] * (tw - 1.0) * torso
    v[:, 2] += o[:, 2] * (0.5 * (tw - 1.0)) * torso
    # Belly: the abdomen's front pushed forward, its sides a little out; the back stays.
    b = style.belly
    c = jt[J("spine_lower")]
    o = v - c
    front = np.clip(o[:, 2] / 0.05, 0.0, 1.0)
    wb = w[:, J("spine_lower")] + 0.5 * w[:, J("pelvis")] * (o[:, 1] > -0.05)
    v[:, 2] += o[:, 2] * (b - 1.0) * wb * front
    v[:, 0] += o[:, 0] * 0.5 * (b - 1.0) * wb
    for s in "LR":
        scale_region(v, w[:, J(f"wrist.{s}")], jt[J(f"wrist.{s}")], style.hand_scale)
        scale_region(v, w[:, J(f"foot.{s}")], jt[J(f"foot.{s}")], style.foot_scale)
    hs = style.head_scale
    scale_region(v, w[:, J("head")], jt[J("head")], hs, scale_down=1.0 + 0.45 * (hs - 1.0))
    stretch_segment(v, jt, w, "neck", style.neck_length)
    for seg in ("spine_lower", "spine_upper"):
        stretch_segment(v, jt, w, seg, style.torso_length)
    for s in "LR":
        for seg in ("clavicle", "shoulder"):
            stretch_segment(v, jt, w, f"{seg}.{s}", style.shoulder_width)
        for seg in ("upperarm", "lowerarm"):
            stretch_segment(v, jt, w, f"{seg}.{s}", style.arm_length)
        for seg in ("upperleg", "lowerleg"):
            stretch_segment(v, jt, w, f"{seg}.{s}", style.leg_length)
    off = np.array([-jt[0, 0], -v[:, 1].min(), -jt[0, 2]])
    meta = dict(base.meta, stage="proportions")
    return Character(v + off, base.faces, base.weights, jt + off, name=base.name, meta=meta)


# ---------------------------------------------------------------------------------------------
# Steps 2 and 3: accessories, re-meshing
# ---------------------------------------------------------------------------------------------


def make_accessories(body: Character, style: Style) -> list[acc_lib.Accessory]:
    """Step 2: the style's accessories fitted to the proportioned body."""
    return [
        acc_lib.make_accessory(k, body, seed=style.seed * 31 + i) for i, k in enumerate(style.accessories)
    ]


def _with_accessories(body: Character, accs: list[acc_lib.Accessory]):
    parts = [(body.vertices.astype(np.float64), body.faces, body.weights.astype(np.float64))]
    parts += [(a.vertices, a.faces, a.weights) for a in accs]
    return _merge_parts(parts)


def _merge_parts(parts):
    vs, fs, ws, off = [], [], [], 0
    for v, f, w in parts:
        vs.append(v)
        fs.append(np.asarray(f, dtype=np.int64) + off)
        ws.append(w)
        off += len(v)
    return np.concatenate(vs), np.concatenate(fs), np.concatenate(ws)


def _decimate_with_weights(v, f, w, target: int):
    if len(v) <= target:
        return v, f, w
    dv, df = remesh.decimate(v, f, target)
    dw = remesh.smooth_weights(df, remesh.transfer_weights(v, f, w, dv), iterations=2)
    return dv, df, dw


def remesh_character(body: Character, accs: list[acc_lib.Accessory], style: Style) -> Character:
    """Step 3: new topology for body + accessories, weights carried over; feet on y = 0."""
    total = int(style.target_vertices)
    acc_parts = []
    for a in accs:
        # Accessories get their own, coarser triangulation too, within 12% of the budget each.
        budget = max(150, min(len(a.vertices) // 2, int(0.12 * total)))
        acc_parts.append(_decimate_with_weights(a.vertices, a.faces, a.weights, budget))
    # The body takes what the separate accessories leave of the budget.
    target = max(2000, total - sum(len(p[0]) for p in acc_parts))
    if style.remesh == "decimate":
        parts = [_decimate_with_weights(body.vertices.astype(np.float64), body.faces,
                                        body.weights.astype(np.float64), target)] + acc_parts  # fmt: skip
    else:
        h = style.voxel_size * body.height
        if style.fuse_accessories and accs:
            sv, sf, sw = _with_accessories(body, accs)
            extra = []
        else:
            sv, sf, sw = body.vertices.astype(np.float64), body.faces, body.weights.astype(np.float64)
            extra = acc_parts
        mv, mf = remesh.voxel_remesh(sv, sf, h, seed=style.seed)
        mv, mf = remesh.decimate(mv, mf, total if not extra else target)
        mw = remesh.smooth_weights(mf, remesh.transfer_weights(sv, sf, sw, mv), iterations=3)
        parts = [(mv, mf, mw)] + extra
    v, f, w = _merge_parts(parts)
    # Re-meshing moves the soles by a fraction of a voxel: put them back on y = 0, rig included.
    shift = np.array([0.0, -v[:, 1].min(), 0.0])
    v = v + shift
    n_comp, _ = meshlib.connected_components(f, len(v))
    meta = dict(body.meta)
    meta.pop("stage", None)
    meta.update(
        source="stylized", family=style.family, style=style.to_meta(), factors=style.factors(),
        accessory_kinds=list(style.accessories), components=int(n_comp), num_vertices=int(len(v)),
        num_faces=int(len(f)), remesh=style.remesh,
    )  # fmt: skip
    w = w / w.sum(1, keepdims=True)
    return Character(v, f, w, body.joints.astype(np.float64) + shift, name=body.name, meta=meta)


@dataclass
class StylizeStages:
    """The three steps of :func:`stylize_character`, for showing them one by one."""

    base: Character
    proportions: Character
    accessories: list
    final: Character


def stylize_stages(base: Character, style: Style, seed: int) -> StylizeStages:
    """Run the three steps and keep each result (see the module docstring).

    ``seed`` replaces ``style.seed`` for the accessory shapes and re-meshing samples."""
    if not isinstance(base, Character):
        raise ValueError(f"base must be a Character, got {type(base).__name__}")
    if not isinstance(style, Style):
        raise ValueError(f"style must be a Style, got {type(style).__name__}")
    style = replace(style, seed=int(seed)).validate()
    if base.num_vertices < 100:
        raise ValueError(f"base character {base.name!r} has only {base.num_vertices} vertices")
    body = apply_proportions(base, style)
    accs = make_accessories(body, style)
    final = remesh_character(body, accs, style)
    return StylizeStages(base, body, accs, final)


def stylize_character(base: Character, style: Style, seed: int) -> Character:
    """A stylized, rigged character from an Anny body.

    Parameters
    ----------
    base : Anny character (T-pose, canonical frame), e.g. from :func:`base_characters`.
    style : from :func:`sample_style`.
    seed : seed of accessory shapes and re-meshing.

    Returns
    -------
    Character with new topology (3k-12k vertices), skinning weights over the 21 joints and the
    style recorded in ``meta`` (factors, accessory kinds, component count, vertex count, family).
    """
    return stylize_stages(base, style, seed).final


def base_characters(
    styles: list[Style], names: list[str] | None = None, batch_size: int = 16
) -> list[Character]:
    """Anny bodies of the styles' phenotypes and local changes, built in batched forwards."""
    from zptlib.core.body import anny_characters

    if not styles:
        raise ValueError("no styles given")
    labels = sorted({k for s in styles for k in s.local_changes})
    ph = {k: np.array([s.phenotype.get(k, 0.5) for s in styles]) for k in PHENOTYPE_RANGES["train"]}
    lc = {k: np.array([s.local_changes.get(k, 0.0) for s in styles]) for k in labels} or None
    return anny_characters(ph, lc, names=names, batch_size=batch_size)


def _stylize_item(base: Character, style: Style) -> tuple[Character, float]:
    """One item of :func:`sample_stylized`: the character and its wall time (seconds)."""
    t0 = time.time()
    c = stylize_character(base, style, style.seed)
    return c, round(time.time() - t0, 3)


#: Styles whose Anny bodies are built in one go (the bodies' ``meta["local_changes"]`` lists the
#: local changes used by any style of the chunk, so the chunks are part of the data).
_BASE_CHUNK = 32


def _stylize_args(styles: list[Style], names: list[str]):
    for s in range(0, len(styles), _BASE_CHUNK):
        bases = base_characters(styles[s : s + _BASE_CHUNK], names[s : s + _BASE_CHUNK])
        yield from zip(bases, styles[s : s + _BASE_CHUNK])


def stylize_set(
    family: str, n: int, seed: int, *, progress: bool = True, workers: int = 1
) -> tuple[list[Character], list[float]]:
    """:func:`sample_stylized` and the stylization wall time of each character (seconds).

    The styles are drawn and the Anny bodies built (in chunks of 32, a few milliseconds per body)
    in this process, so a character depends only on ``seed``, its index and its chunk (which
    local changes its meta lists), never on ``workers``: the stylization of each body is handed
    to ``workers`` processes, each taking the next body as it finishes one."""
    from zptlib.core.parallel import starmap

    if n <= 0:
        raise ValueError(f"n must be positive, got {n}")
    seeds = [int(seed) * 100_000 + i for i in range(n)]
    styles = [sample_style(family, s) for s in seeds]
    names = [f"stylized-{family}-{seed}-{i:04d}" for i in range(n)]
    out = starmap(_stylize_item, _stylize_args(styles, names), workers=workers, total=n,
                  desc=f"stylize {family}", progress=progress)  # fmt: skip
    return [c for c, _ in out], [t for _, t in out]


def sample_stylized(
    family: str, n: int, seed: int, *, progress: bool = True, workers: int = 1
) -> list[Character]:
    """``n`` stylized characters of a family; character ``i`` uses style seed ``seed * 100000 + i``
    (so the seeds of two sets with different base seeds are disjoint). ``workers`` processes
    stylize them; the result does not depend on how many."""
    return stylize_set(family, n, seed, progress=progress, workers=workers)[0]
