"""Measurements of a character taken on its mesh and rig, not on the parameters it was drawn with.

A generator's parameters say what was asked for (a head scale of 2.1, say); these numbers say what
came out, after the proportions interacted (a longer neck lowers the head's share of the height,
bigger feet raise the whole body, decimation moves the surface). They are what the tests of the
stylized families check and what a data-set report shows.

All lengths are taken in the rest pose (T-pose, canonical frame: Y up, arms along +-X) on the
face-referenced vertices only (a stray unreferenced vertex is not part of the surface), and all
ratios are divided by the height. Parts are :meth:`Character.part_labels` (argmax of the
part-summed skinning weight), so a measurement follows the rig, not a guess from the geometry.

Reference values for :func:`zptlib.core.body.average_human` (1.70 m): head share 0.141, arm span 1.02,
leg ratio 0.52, torso ratio 0.33, hand size 0.113, foot size 0.153 (see
:data:`AVERAGE_HUMAN`; the tests recompute them).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from zptlib.core import mesh as meshlib
from zptlib.core.character import Character

#: Rounded measurements of :func:`zptlib.core.body.average_human`, for documentation and quick
#: comparisons (``tests/test_measure.py`` checks them against the real average human).
AVERAGE_HUMAN: dict[str, float] = {
    "height": 1.70, "head_share": 0.141, "arm_span_ratio": 1.02, "leg_ratio": 0.52,
    "torso_ratio": 0.33, "hand_size": 0.113, "foot_size": 0.153,
}  # fmt: skip


@dataclass(frozen=True)
class Measurements:
    """What a character's mesh and rig measure (rest pose, face-referenced vertices only).

    Attributes
    ----------
    height : float
        Vertical extent of the surface, ``max y - min y``, in metres.
    head_share : float
        Vertical extent of the vertices labelled ``head`` divided by ``height`` (a human: about
        1/7; a chibi: 1/4 to 1/2).
    arm_span_ratio : float
        Fingertip span over ``height``: ``max x`` of the ``hand.L`` vertices minus ``min x`` of the
        ``hand.R`` vertices (arms along +-X in the T-pose). About 1 for a human.
    leg_ratio : float
        Hip joint height (mean ``y`` of the ``upperleg.L`` / ``upperleg.R`` joints, above the lowest
        vertex) over ``height``. About 0.5 for a human.
    torso_ratio : float
        Neck joint height minus hip joint height, over ``height``; ``1 - leg_ratio - torso_ratio``
        is the share of neck and head above the neck joint.
    hand_size : float
        Largest side of the axis-aligned bounding box of the ``hand.L`` vertices and of the
        ``hand.R`` vertices (mean of the two sides), over ``height``.
    foot_size : float
        The same for ``foot.L`` / ``foot.R`` (usually the heel-to-toe length, along Z).
    num_faces : int
        Number of triangles.
    num_components : int
        Connected components of the face graph (:func:`zptlib.core.mesh.connected_components`),
        counting only vertices that some face references.
    """

    height: float
    head_share: float
    arm_span_ratio: float
    leg_ratio: float
    torso_ratio: float
    hand_size: float
    foot_size: float
    num_faces: int
    num_components: int

    def as_dict(self) -> dict:
        """Plain ``{name: float | int}`` (JSON-serialisable, e.g. for ``Character.meta``)."""
        return asdict(self)


def _part_points(v: np.ndarray, labels: np.ndarray, used: np.ndarray, character: Character, part: str):
    k = character.skeleton.part_index(part)
    p = v[used & (labels == k)]
    if len(p) == 0:
        raise ValueError(f"character {character.name!r} has no vertex labelled {part!r}")
    return p


def _box_side(p: np.ndarray) -> float:
    return float((p.max(0) - p.min(0)).max())


def measure(character: Character) -> Measurements:
    """Measure a rigged character (see :class:`Measurements` for each definition).

    Parameters
    ----------
    character : Character
        Rest-pose character in the canonical frame (T-pose, Y up), vertices ``(V, 3)``, faces
        ``(F, 3)``, weights ``(V, J)`` over the human skeleton's joints.

    Returns
    -------
    Measurements
        Ratios are dimensionless (divided by ``height``), ``height`` is in metres.

    Raises
    ------
    ValueError
        If the mesh has no faces, no height, or lacks a head, hand or foot part.
    """
    if not isinstance(character, Character):
        raise ValueError(f"expected a Character, got {type(character).__name__}")
    v = character.vertices.astype(np.float64)
    f = character.faces
    if len(f) == 0:
        raise ValueError(f"character {character.name!r} has no faces")
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    y = v[used, 1]
    ground, height = float(y.min()), float(y.max() - y.min())
    if not height > 0:
        raise ValueError(f"character {character.name!r} has zero height")
    labels = character.part_labels()
    pts = {
        p: _part_points(v, labels, used, character, p)
        for p in ("head", "hand.L", "hand.R", "foot.L", "foot.R")
    }
    head = pts["head"][:, 1]
    J = character.skeleton.joint_index
    jt = character.joints.astype(np.float64)
    hip = 0.5 * (jt[J("upperleg.L"), 1] + jt[J("upperleg.R"), 1]) - ground
    neck = jt[J("neck"), 1] - ground
    _, comp = meshlib.connected_components(f, len(v))
    return Measurements(
        height=height,
        head_share=float(head.max() - head.min()) / height,
        arm_span_ratio=float(pts["hand.L"][:, 0].max() - pts["hand.R"][:, 0].min()) / height,
        leg_ratio=float(hip) / height,
        torso_ratio=float(neck - hip) / height,
        hand_size=0.5 * (_box_side(pts["hand.L"]) + _box_side(pts["hand.R"])) / height,
        foot_size=0.5 * (_box_side(pts["foot.L"]) + _box_side(pts["foot.R"])) / height,
        num_faces=int(len(f)),
        num_components=int(len(np.unique(comp[used]))),
    )


def measure_table(characters: list[Character]) -> dict[str, tuple[float, float, float]]:
    """``{measurement: (min, median, max)}`` over a list of characters (for reports).

    Parameters
    ----------
    characters : list of Character, at least one.

    Returns
    -------
    dict from each :class:`Measurements` field name to ``(min, median, max)`` floats.
    """
    if not characters:
        raise ValueError("no characters to measure")
    rows = [measure(c).as_dict() for c in characters]
    return {
        k: (float(np.min(col)), float(np.median(col)), float(np.max(col)))
        for k in rows[0]
        for col in [np.array([r[k] for r in rows], dtype=np.float64)]
    }
