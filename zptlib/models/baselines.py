"""Simple reference methods the learned modules are compared against.

Nearest-point part transfer
---------------------------
The "do the obvious thing" baseline of part segmentation: take the average human (the kit's
source avatar, :func:`zptlib.core.body.average_human`), scale it uniformly to the character's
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

Quadrupeds
----------
With a reference on another skeleton than the human (the average quadruped of issue (H)), both
baselines align it by **body length** instead of height: a uniform scale taking the reference's
nose-to-rump extent along z (tail excluded: the vertices whose summed tail weight is below 0.5,
docs/quadrupeds.md) to the character's, about the floor and the middle of that extent. Scaling by
height about the feet is wrong for animals: their legs differ by a factor of three (a hippo's
against a horse's), so a hippo, short for its length, would get a reference shrunk to half its
length. The character has no tail weights of its own: a nearest-point pass, scaled by the whole z
extents, gives it the reference's, a second pass aligned by the length so found refines them, and
its body length is measured with those (:func:`quadruped_alignment`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np

from zptlib.core import mesh as meshlib
from zptlib.core.body import average_human

__all__ = ["NearestPartTransfer", "nearest_point_parts", "reference_human", "SKINNING_SMOOTHING_RADIUS",
           "SkinningTransfer", "skinning_transfer", "LengthAlignment", "quadruped_alignment"]  # fmt: skip

#: Radius (fraction of the character's height) over which :func:`skinning_transfer` smooths the
#: nearest-point weights: about the width of a wrist, enough to remove the staircase that
#: nearest-point assignment leaves at every part border.
SKINNING_SMOOTHING_RADIUS = 0.02


def reference_human():
    """The average human (:func:`zptlib.core.body.average_human`, built once per process)."""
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
        or a :class:`~zptlib.core.character.Character` / mesh object with ``.vertices``.
    reference : Character with part labels (default: :func:`reference_human`).

    Returns
    -------
    NearestPartTransfer.
    """
    from scipy.spatial import cKDTree

    if hasattr(vertices, "vertices"):
        vertices = vertices.vertices
    v = check_vertices(vertices)
    ref = reference if reference is not None else reference_human()
    scale, align = align_reference(v, ref)
    d, j = cKDTree(align(ref.vertices)).query(v)
    return NearestPartTransfer(ref.part_labels()[j].astype(np.int64), scale, d)


def check_vertices(vertices) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"vertices must have shape (V, 3) with V > 0, got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("vertices contain NaN or infinite values")
    return v


def align_reference(v: np.ndarray, ref):
    """The uniform scale taking the reference to the character's height about its feet, and the
    map applying it: the reference's lowest point lands on the character's ground level (canonical
    frames share the vertical axis through the pelvis). A reference on another skeleton than the
    human is aligned by body length instead (:func:`quadruped_alignment`)."""
    if ref.skeleton.name != "human":
        a = quadruped_alignment(v, ref)
        return a.scale, a.apply
    scale = meshlib.height(v) / meshlib.height(ref.vertices)
    base = np.array([0.0, float(np.asarray(ref.vertices)[:, 1].min()), 0.0])
    ground = np.array([0.0, float(v[:, 1].min()), 0.0])
    return scale, lambda p: (np.asarray(p, dtype=np.float64) - base) * scale + ground


@dataclass
class LengthAlignment:
    """The body-length alignment of a reference animal onto a character (:func:`quadruped_alignment`).

    Attributes
    ----------
    scale : character body length / reference body length.
    reference_length, character_length : the two body lengths (metres, tail excluded).
    reference_centre, character_centre : (3,) float64 the point of each about which it is scaled:
        x = the middle of the left-right extent (the plane of symmetry), y = the lowest vertex (the
        floor), z = the middle of the nose-to-rump extent.
    """

    scale: float
    reference_length: float
    character_length: float
    reference_centre: np.ndarray
    character_centre: np.ndarray

    def apply(self, points) -> np.ndarray:
        """Reference points ``(..., 3)`` -> the character's frame, ``float64``."""
        p = np.asarray(points, dtype=np.float64)
        return (p - self.reference_centre) * self.scale + self.character_centre


def _length_and_centre(v: np.ndarray, body: np.ndarray) -> tuple[float, np.ndarray]:
    z = v[body, 2] if body.any() else v[:, 2]
    x_mid = 0.5 * float(v[:, 0].min() + v[:, 0].max())
    return float(np.ptp(z)), np.array([x_mid, float(v[:, 1].min()), 0.5 * float(z.min() + z.max())])


def quadruped_alignment(vertices, reference) -> LengthAlignment:
    """Align a rigged animal to a canonical quadruped mesh by body length (see the module docstring).

    Parameters
    ----------
    vertices : (V, 3) float rest vertices of the character in the quadruped frame (Y up, head at +z,
        feet on y = 0).
    reference : rigged :class:`~zptlib.core.character.Character` whose skeleton has a ``"tail"`` part.

    Returns
    -------
    :class:`LengthAlignment`.
    """
    from scipy.spatial import cKDTree

    v = check_vertices(vertices)
    skel = reference.skeleton
    rv = np.asarray(reference.vertices, dtype=np.float64)
    tail_joints = skel.joint_to_part == skel.part_index("tail")
    ref_tail = np.asarray(reference.weights, dtype=np.float64)[:, tail_joints].sum(1) >= 0.5
    ref_len, ref_c = _length_and_centre(rv, ~ref_tail)
    # First pass: whole z extents, to lend the character the reference's tail.
    s0 = float(np.ptp(v[:, 2])) / max(float(np.ptp(rv[:, 2])), 1e-12)
    c0, g0 = (0.5 * (p.min(0) + p.max(0)) for p in (rv, v))
    c0[1], g0[1] = rv[:, 1].min(), v[:, 1].min()
    if ref_len <= 0 or np.ptp(v[:, 2]) <= 0:
        raise ValueError("cannot measure a body length: the mesh has no extent along z")
    _, j = cKDTree((rv - c0) * s0 + g0).query(v)
    char_len, char_c = _length_and_centre(v, ~ref_tail[j])
    # Second pass, length-aligned: a short tail (a hippo's) is no longer half covered by the body.
    _, j = cKDTree((rv - ref_c) * (char_len / ref_len) + char_c).query(v)
    char_len, char_c = _length_and_centre(v, ~ref_tail[j])
    return LengthAlignment(char_len / ref_len, ref_len, char_len, ref_c, char_c)


@dataclass
class SkinningTransfer:
    """The rig :func:`skinning_transfer` gives a character: a :class:`~zptlib.core.character.Character`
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

        from zptlib.core.pose import pose_character

        with torch.no_grad():
            return pose_character(self.character, pose, transl).vertices.numpy()


def skinning_transfer(mesh, reference=None, *, smooth_radius: float = SKINNING_SMOOTHING_RADIUS,
                      name: str | None = None) -> SkinningTransfer:  # fmt: skip
    """Rig a character with the average human's skinning weights (see the module docstring).

    Parameters
    ----------
    mesh : :class:`~zptlib.core.character.Character`, ``(vertices, faces)`` or mesh object in the
        canonical frame (metres, Y up, feet on y = 0); only its geometry is read (a rig it has is
        ignored).
    reference : rigged Character to transfer from (default: :func:`reference_human`); on another
        skeleton than the human (the average quadruped) it is aligned by body length, not height
        (:func:`quadruped_alignment`; ``scale`` is then the ratio of body lengths).
    smooth_radius : weight smoothing radius as a fraction of the height (0: none).
    name : name of the rigged character (default: the mesh's name, else ``"skinning-transfer"``).

    Returns
    -------
    SkinningTransfer.
    """
    from scipy.spatial import cKDTree

    from zptlib.core.character import Character

    v, f = meshlib.as_mesh(mesh)
    v = check_vertices(v)
    ref = reference if reference is not None else reference_human()
    scale, align = align_reference(v, ref)
    _, j = cKDTree(align(ref.vertices)).query(v)
    w = np.asarray(ref.weights, dtype=np.float64)[j]
    h = meshlib.height(v)
    n_w, weld = meshlib.weld_index(v, tol=1e-6 * h)
    wv = np.zeros((n_w, 3))
    wv[weld] = v
    rounds = meshlib.smoothing_rounds(wv, weld[f], smooth_radius * h) if smooth_radius > 0 else 0
    if rounds:
        ww = np.zeros((n_w, w.shape[1]))
        np.add.at(ww, weld, w)
        ww /= np.bincount(weld, minlength=n_w)[:, None]
        w = meshlib.one_ring_average(ww, weld[f], rounds)[weld]
    w /= w.sum(1, keepdims=True)
    rig_text = "skinning transfer from the average human"
    if ref.skeleton.name != "human":
        rig_text = f"skinning transfer from {ref.name!r} (aligned by body length)"
    rig = Character(
        vertices=v.astype(np.float32),
        faces=np.asarray(f, dtype=np.int64),
        weights=w.astype(np.float32),
        joints=align(ref.joints).astype(np.float32),
        name=name or getattr(mesh, "name", None) or "skinning-transfer",
        meta={"rig": rig_text, "scale": float(scale)},
        skeleton=ref.skeleton,
    )
    return SkinningTransfer(rig, float(scale), int(rounds))
