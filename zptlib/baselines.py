"""Simple reference methods the learned modules are compared against.

Nearest-point part transfer
---------------------------
The "do the obvious thing" baseline of part segmentation: take the average human (the kit's
source avatar, :func:`zptlib.body.average_human`), scale it uniformly to the character's
height about its feet (canonical frames share the ground plane ``y = 0`` and the vertical axis
through the pelvis), and give every vertex of the character the part of the nearest vertex of the
scaled human. It knows nothing about the character's proportions: a big head or short legs
shift the boundaries, which is what the shape module's part head should do better.

Skinning transfer
-----------------
The artist's workaround for posing an unrigged character (:func:`skinning_transfer`): align the
average human the same way (uniform scale to the character's height about its feet), give every
vertex of the character the skinning weights of its nearest human vertex, smoothed over the
character's surface (:data:`SKINNING_SMOOTHING_RADIUS` of its height, coincident vertices welded),
take the scaled human's joints as the character's skeleton, and pose the result by linear blend
skinning. Right where the character is shaped like the human; a chibi's head, a robot's gap
between two boxes or a cartoon's long arms get the human's weights and joints all the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np

from zptlib import mesh as meshlib
from zptlib.body import average_human

__all__ = ["NearestPartTransfer", "nearest_point_parts", "reference_human", "SKINNING_SMOOTHING_RADIUS",
           "SkinningTransfer", "skinning_transfer"]  # fmt: skip

#: Radius (fraction of the character's height) over which :func:`skinning_transfer` smooths the
#: nearest-point weights: about the width of a wrist, enough to remove the staircase that
#: nearest-point assignment leaves at every part border.
SKINNING_SMOOTHING_RADIUS = 0.02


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
    v = _check_vertices(vertices)
    ref = reference if reference is not None else reference_human()
    scale, align = _align_reference(v, ref)
    d, j = cKDTree(align(ref.vertices)).query(v)
    return NearestPartTransfer(ref.part_labels()[j].astype(np.int64), scale, d)


def _check_vertices(vertices) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"vertices must have shape (V, 3) with V > 0, got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("vertices contain NaN or infinite values")
    return v


def _align_reference(v: np.ndarray, ref):
    """The uniform scale taking the reference to the character's height about its feet, and the
    map applying it: the reference's lowest point lands on the character's ground level (canonical
    frames share the vertical axis through the pelvis)."""
    scale = meshlib.height(v) / meshlib.height(ref.vertices)
    base = np.array([0.0, float(np.asarray(ref.vertices)[:, 1].min()), 0.0])
    ground = np.array([0.0, float(v[:, 1].min()), 0.0])
    return scale, lambda p: (np.asarray(p, dtype=np.float64) - base) * scale + ground


@dataclass
class SkinningTransfer:
    """The rig :func:`skinning_transfer` gives a character: a :class:`~zptlib.character.Character`
    with the average human's (scaled) joints and nearest-point weights.

    Attributes
    ----------
    character : the rigged character (its vertices and faces unchanged, vertex order kept).
    scale : factor applied to the reference human.
    smoothing_rounds : one-ring averaging rounds applied to the weights.
    """

    character: object
    scale: float
    smoothing_rounds: int

    def pose(self, pose, transl=None) -> np.ndarray:
        """LBS of the transferred rig: ``(J, 3)`` or ``(B, J, 3)`` axis-angle -> ``(B, V, 3) float32``."""
        import torch

        from zptlib.pose import pose_character

        with torch.no_grad():
            return pose_character(self.character, pose, transl).vertices.numpy()


def skinning_transfer(mesh, reference=None, *, smooth_radius: float = SKINNING_SMOOTHING_RADIUS,
                      name: str | None = None) -> SkinningTransfer:  # fmt: skip
    """Rig a character with the average human's skinning weights (see the module docstring).

    Parameters
    ----------
    mesh : :class:`~zptlib.character.Character`, ``(vertices, faces)`` or mesh object in the
        canonical frame (metres, Y up, feet on y = 0); only its geometry is read (a rig it has is
        ignored).
    reference : rigged Character to transfer from (default: :func:`reference_human`).
    smooth_radius : weight smoothing radius as a fraction of the height (0: none).
    name : name of the rigged character (default: the mesh's name, else ``"skinning-transfer"``).

    Returns
    -------
    SkinningTransfer.
    """
    from scipy.spatial import cKDTree

    from zptlib.character import Character
    from zptlib.shape_fit import smoothing_rounds

    v, f = meshlib.as_mesh(mesh)
    v = _check_vertices(v)
    ref = reference if reference is not None else reference_human()
    scale, align = _align_reference(v, ref)
    _, j = cKDTree(align(ref.vertices)).query(v)
    w = np.asarray(ref.weights, dtype=np.float64)[j]
    h = meshlib.height(v)
    n_w, weld = meshlib.weld_index(v, tol=1e-6 * h)
    wv = np.zeros((n_w, 3))
    wv[weld] = v
    rounds = smoothing_rounds(wv, weld[f], smooth_radius * h) if smooth_radius > 0 else 0
    if rounds:
        ww = np.zeros((n_w, w.shape[1]))
        np.add.at(ww, weld, w)
        ww /= np.bincount(weld, minlength=n_w)[:, None]
        w = meshlib.one_ring_average(ww, weld[f], rounds)[weld]
    w /= w.sum(1, keepdims=True)
    rig = Character(
        vertices=v.astype(np.float32),
        faces=np.asarray(f, dtype=np.int64),
        weights=w.astype(np.float32),
        joints=align(ref.joints).astype(np.float32),
        name=name or getattr(mesh, "name", None) or "skinning-transfer",
        meta={"rig": "skinning transfer from the average human", "scale": float(scale)},
        skeleton=ref.skeleton,
    )
    return SkinningTransfer(rig, float(scale), int(rounds))
