"""Simple reference methods the learned modules are compared against.

Nearest-point part transfer
---------------------------
The "do the obvious thing" baseline of part segmentation: take the average human (the kit's
source avatar, :func:`zptlib.body.average_human`), scale it uniformly to the character's
height about its feet (canonical frames share the ground plane ``y = 0`` and the vertical axis
through the pelvis), and give every vertex of the character the part of the nearest vertex of the
scaled human. It knows nothing about the character's proportions: a big head or short legs
shift the boundaries, which is what the shape module's part head should do better.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np

from zptlib import mesh as meshlib
from zptlib.body import average_human

__all__ = ["NearestPartTransfer", "nearest_point_parts", "reference_human"]


def reference_human():
    """The average human (:func:`zptlib.body.average_human`, built once per process)."""
    return average_human()


@dataclass
class NearestPartTransfer:
    """Result of :func:`nearest_point_parts`.

    Attributes
    ----------
    labels : (V,) int64 part per vertex of the character.
    scale : factor applied to the reference human (character height / reference height).
    distances : (V,) float64 distance of each vertex to its nearest scaled reference vertex (m).
    """

    labels: np.ndarray
    scale: float
    distances: np.ndarray = field(repr=False)


def nearest_point_parts(vertices, reference=None) -> NearestPartTransfer:
    """Label a character's vertices by nearest-point transfer from a height-scaled reference.

    Parameters
    ----------
    vertices : (V, 3) float rest-pose vertices in the canonical frame (metres, Y up, feet on y=0),
        or a :class:`~zptlib.character.Character` / mesh object with ``.vertices``.
    reference : Character with part labels (default: :func:`reference_human`).

    Returns
    -------
    NearestPartTransfer.
    """
    from scipy.spatial import cKDTree

    if hasattr(vertices, "vertices"):
        vertices = vertices.vertices
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"vertices must have shape (V, 3) with V > 0, got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("vertices contain NaN or infinite values")
    ref = reference if reference is not None else reference_human()
    scale = meshlib.height(v) / meshlib.height(ref.vertices)
    rv = np.asarray(ref.vertices, dtype=np.float64)
    # Scale about the feet: the reference's lowest point stays on the character's ground level.
    base = np.array([0.0, rv[:, 1].min(), 0.0])
    scaled = (rv - base) * scale + np.array([0.0, v[:, 1].min(), 0.0])
    d, j = cKDTree(scaled).query(v)
    return NearestPartTransfer(ref.part_labels()[j].astype(np.int64), scale, d)
