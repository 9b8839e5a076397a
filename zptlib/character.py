"""The :class:`Character` container: a rest-pose mesh with its rig, in the canonical frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zptlib import skeleton


@dataclass
class Character:
    """A rigged character in rest pose (T-pose), canonical frame (metres, Y up, facing +Z).

    Attributes
    ----------
    vertices : (V, 3) float32 rest-pose vertex positions.
    faces : (F, 3) int64 triangle vertex indices.
    weights : (V, J) float32 skinning weights over ``skeleton.JOINT_NAMES``; rows sum to 1.
    joints : (J, 3) float32 rest-pose joint positions (rest orientations are the identity).
    name : identifier, e.g. ``"human-0003"``.
    meta : free-form facts (phenotype, style, accessories ...), JSON-serialisable.
    """

    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    joints: np.ndarray
    name: str = "character"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        self.weights = np.ascontiguousarray(self.weights, dtype=np.float32)
        self.joints = np.ascontiguousarray(self.joints, dtype=np.float32)
        validate_mesh(self.vertices, self.faces, what=f"character {self.name!r}")
        V, J = len(self.vertices), skeleton.NUM_JOINTS
        if self.weights.shape != (V, J):
            raise ValueError(f"weights must be ({V}, {J}), got {self.weights.shape}")
        if self.joints.shape != (J, 3):
            raise ValueError(f"joints must be ({J}, 3), got {self.joints.shape}")

    @property
    def num_vertices(self) -> int:
        return len(self.vertices)

    @property
    def height(self) -> float:
        """Rest-pose extent along Y in metres."""
        return float(self.vertices[:, 1].max() - self.vertices[:, 1].min())

    @property
    def parents(self) -> np.ndarray:
        """(J,) int64 parent joint index, -1 for the root."""
        return skeleton.PARENTS

    def part_labels(self) -> np.ndarray:
        """(V,) int64 part label per vertex, by argmax of part-summed skinning weight."""
        return skeleton.part_labels_from_weights(self.weights)

    def save(self, path: str | Path) -> None:
        """Write the character to a compressed ``.npz`` (meta stored as JSON)."""
        import json

        np.savez_compressed(
            path,
            vertices=self.vertices,
            faces=self.faces.astype(np.int32),
            weights=self.weights.astype(np.float16),
            joints=self.joints,
            name=np.array(self.name),
            meta=np.array(json.dumps(self.meta)),
        )

    @classmethod
    def load(cls, path: str | Path) -> "Character":
        """Read a character written by :meth:`save`."""
        import json

        with np.load(path) as z:
            w = z["weights"].astype(np.float32)
            w /= w.sum(axis=1, keepdims=True)  # float16 storage: renormalise the rows
            return cls(
                vertices=z["vertices"],
                faces=z["faces"],
                weights=w,
                joints=z["joints"],
                name=str(z["name"]),
                meta=json.loads(str(z["meta"])),
            )


def validate_mesh(vertices, faces, *, what: str = "mesh") -> None:
    """Raise ``ValueError`` naming the problem if a triangle mesh is unusable.

    Parameters
    ----------
    vertices : (V, 3) float array.
    faces : (F, 3) int array.
    what : name used in the error message.
    """
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[-1] != 3:
        raise ValueError(f"{what}: vertices must have shape (V, 3), got {v.shape}")
    if len(v) == 0:
        raise ValueError(f"{what}: the mesh is empty (no vertices)")
    if not np.isfinite(v).all():
        raise ValueError(f"{what}: vertices contain NaN or infinite values")
    if f.ndim != 2 or f.shape[-1] != 3:
        raise ValueError(f"{what}: faces must have shape (F, 3) (triangles), got {f.shape}")
    if len(f) == 0:
        raise ValueError(f"{what}: the mesh has no faces")
    if not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"{what}: faces must be integer indices, got {f.dtype}")
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"{what}: face indices out of range [0, {len(v)})")
