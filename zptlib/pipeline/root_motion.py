"""Step 6, root motion: the source's travel scaled to a biped's legs (:func:`leg_scale`, :func:`root_motion`,
:func:`walk_with_source`), its feet kept on the floor; an animal kept on the floor and moved by its source's travel (:func:`keep_on_floor`)."""

from __future__ import annotations


import numpy as np

from zptlib.core import mesh as meshlib
from zptlib.pipeline.config import SourcePose
from zptlib.pipeline.sources import default_avatar


#: For pose sources without a floor: rises of the source avatar's lowest point under this share of
#: its height are still contact with the floor (a fitted walk's feet vary by ~5 cm), above it flight.
CONTACT_BAND = 0.04


def _hip_height(vertices: np.ndarray, parts: np.ndarray) -> float | None:
    """Height of the hips: the 90th percentile of the thigh vertices' heights above the feet."""
    from zptlib.core.skeleton import HUMAN

    thighs = np.isin(parts, [HUMAN.part_index("thigh.L"), HUMAN.part_index("thigh.R")])
    if thighs.sum() < 20:
        return None
    return float(np.percentile(vertices[thighs, 1], 90) - vertices[:, 1].min())


def leg_scale(vertices: np.ndarray, parts: np.ndarray) -> float:
    """How much shorter or longer the character's legs are than the source avatar's.

    Root motion is walked by the legs: a chibi with legs a quarter of its height makes shorter
    strides and drops less when it crouches than its height says. The ratio of hip heights (from
    the predicted parts here, the rig's parts on the avatar) scales it; without thighs in the
    prediction, the ratio of heights.

    Parameters
    ----------
    vertices : (V, 3) float canonical rest vertices of the character.
    parts : (V,) int its predicted parts.

    Returns
    -------
    float, > 0.
    """
    a = default_avatar()
    mine = _hip_height(np.asarray(vertices), np.asarray(parts))
    theirs = _hip_height(a.vertices, a.part_labels())
    if mine is None or theirs is None or mine <= 0:
        return meshlib.height(vertices) / meshlib.height(a.vertices)
    return mine / theirs


def root_motion(posed: np.ndarray, source: SourcePose, scale: float) -> np.ndarray:
    """Per-frame translation that walks the posed character with the source and keeps it grounded.

    Horizontally: the source's root displacement from the first frame, times ``scale``
    (:func:`leg_scale`). Vertically: the character's lowest point is put at ``scale`` times the
    source avatar's lowest point in the same frame (its feet on the floor stay on the floor, a jump
    leaves it), so the character neither sinks nor floats whatever its proportions. Sources without
    a known floor (pose codes, joint positions, BVH) take the clip's lowest frame as touching the
    floor, and the lowest point's rises under :data:`CONTACT_BAND` as contact (foot roll of the
    avatar fitted by bone directions varies its lowest point by ~5 cm over a walk).

    Parameters
    ----------
    posed : (T, V, 3) float canonical posed vertices at zero root translation.
    source : the :class:`SourcePose` (its ``transl`` and ``avatar_posed``).
    scale : leg-length ratio character / avatar.

    Returns
    -------
    (T, 3) float32 translations to add.
    """
    tr = np.asarray(source.transl, dtype=np.float64)
    avatar_low = source.avatar_posed[..., 1].min(axis=1) + tr[:, 1]
    if source.kind not in ("motion", "avatar mesh"):
        # No floor is known: the clip's lowest frame stands on it, and rises of the lowest point
        # smaller than the contact band are foot roll of a fitted avatar, not flight.
        band = CONTACT_BAND * meshlib.height(default_avatar().vertices)
        avatar_low = np.maximum(avatar_low - avatar_low.min() - band, 0.0)
    out = np.zeros((len(posed), 3))
    out[:, [0, 2]] = scale * (tr[:, [0, 2]] - tr[:1, [0, 2]])
    out[:, 1] = scale * avatar_low - np.asarray(posed)[..., 1].min(axis=1)
    return out.astype(np.float32)


def walk_with_source(posed: np.ndarray, source: SourcePose, character) -> np.ndarray:
    """A biped's posed frames moved by :func:`root_motion` at its :func:`leg_scale`.

    Parameters
    ----------
    posed : (T, V, 3) float32 canonical posed vertices at zero root translation.
    source : the :class:`SourcePose`.
    character : the :class:`~zptlib.pipeline.config.PreparedCharacter` (its canonical rest and parts).

    Returns
    -------
    (T, V, 3) float32, a new array.
    """
    return posed + root_motion(posed, source, leg_scale(character.canonical, character.parts))[:, None, :]


def keep_on_floor(posed: np.ndarray, source: SourcePose, character) -> np.ndarray:
    """An animal's root motion: each posed frame lifted or lowered so its lowest point is on the floor
    (``y = 0``), and moved over it by the source's horizontal travel (an animal rig's clip,
    :attr:`SourcePose.transl` in the average quadruped's metres) scaled to the character's 1 m body
    length (the quadruped frame; a creature's travel in the average creature's); the built-in clips
    store no travel. Parameters as :func:`walk_with_source`."""
    from zptlib.core.animal import animal
    from zptlib.core.quadruped import body_length

    average = animal(getattr(character, "skeleton", "quadruped")).average

    out = np.array(posed, dtype=np.float32, copy=True)
    out[..., 1] -= out[..., 1].min(axis=1, keepdims=True)
    tr = np.asarray(source.transl, dtype=np.float64)
    if len(tr) == len(out) and np.abs(tr[:, [0, 2]]).max(initial=0.0) > 0:
        step = (tr[:, [0, 2]] - tr[:1, [0, 2]]) / body_length(average())
        out[..., [0, 2]] += step[:, None, :].astype(np.float32)
    return out
