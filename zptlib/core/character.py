"""The :class:`Character` container: a rest-pose mesh with its rig, in the canonical frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zptlib.core import mesh as meshlib
from zptlib.core.mesh import validate_mesh
from zptlib.core.skeleton import HUMAN, Skeleton, get as get_skeleton


@dataclass
class Character:
    """A rigged character in rest pose (T-pose), canonical frame (metres, Y up, facing +Z).

    Attributes
    ----------
    vertices : (V, 3) float32 rest-pose vertex positions.
    faces : (F, 3) int64 triangle vertex indices.
    weights : (V, J) float32 skinning weights over ``skeleton.joint_names``; rows sum to 1.
    joints : (J, 3) float32 rest-pose joint positions (rest orientations are the identity).
    name : identifier, e.g. ``"human-0003"``.
    meta : free-form facts (phenotype, style, accessories ...), JSON-serialisable.
    skeleton : the :class:`~zptlib.core.skeleton.Skeleton` of the rig (default: the human one).
    """

    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    joints: np.ndarray
    name: str = "character"
    meta: dict = field(default_factory=dict)
    skeleton: Skeleton = HUMAN

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        self.weights = np.ascontiguousarray(self.weights, dtype=np.float32)
        self.joints = np.ascontiguousarray(self.joints, dtype=np.float32)
        validate_mesh(self.vertices, self.faces, what=f"character {self.name!r}")
        V, J = len(self.vertices), self.skeleton.num_joints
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
        return meshlib.height(self.vertices, strict=False)

    @property
    def parents(self) -> np.ndarray:
        """(J,) int64 parent joint index, -1 for the root."""
        return self.skeleton.parents

    def part_labels(self) -> np.ndarray:
        """(V,) int64 part label per vertex, by argmax of part-summed skinning weight."""
        return self.skeleton.part_labels_from_weights(self.weights)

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
            skeleton=np.array(self.skeleton.name),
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
                skeleton=get_skeleton(str(z["skeleton"])) if "skeleton" in z.files else HUMAN,
            )
