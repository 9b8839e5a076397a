"""Toy meshes and frames shared by the mesh-reading, robustness and body-plan tests."""

from __future__ import annotations

import itertools

import numpy as np


def axis_rotations() -> list[np.ndarray]:
    """The 24 proper signed axis permutations (det +1): every axis-aligned frame a file can use."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            r = np.zeros((3, 3))
            r[range(3), perm] = signs
            if np.linalg.det(r) > 0:
                out.append(r)
    return out


def box(centre, size):
    """A closed box mesh ``(vertices (8, 3), faces (12, 3))`` of ``size`` at ``centre``."""
    import trimesh

    b = trimesh.creation.box(extents=size)
    return np.asarray(b.vertices) + np.asarray(centre, dtype=np.float64), np.asarray(b.faces)


def concat(*parts):
    """One ``(vertices, faces)`` of several pieces (indices shifted, pieces kept apart)."""
    vs, fs, n = [], [], 0
    for v, f in parts:
        vs.append(np.asarray(v, dtype=np.float64))
        fs.append(np.asarray(f) + n)
        n += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def box_quadruped():
    """A horizontal body on four legs with a head at +z, made of boxes (1.1 m tall, 1.5 m long)."""
    legs = [box([x, 0.32, z], [0.12, 0.64, 0.12]) for x in (-0.14, 0.14) for z in (-0.5, 0.5)]
    return concat(box([0, 0.8, 0], [0.4, 0.35, 1.2]), *legs, box([0, 1.0, 0.75], [0.25, 0.25, 0.35]))
