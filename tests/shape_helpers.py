"""Tiny shape models and meshes shared by the shape tests."""

from __future__ import annotations

import numpy as np
import torch

from zptlib.models.shape import ShapeAutoDecoder, ShapeConfig

TINY = ShapeConfig(
    code_dim=8, embed_dim=16, hidden=32, f_layers=2, head_hidden=16, head_layers=1, fourier_octaves=2
)


def box_mesh(height=1.6):
    import trimesh

    m = trimesh.creation.box(extents=(0.5, height, 0.3))
    v = np.asarray(m.vertices) + np.array([0.0, height / 2, 0.0])
    return v, np.asarray(m.faces)


def tiny_model(use_inverse=True, n=3, seed=0, local_resolution=0):
    torch.manual_seed(seed)
    cfg = ShapeConfig(
        **{
            **TINY.__dict__,
            "use_inverse": use_inverse,
            "local_resolution": local_resolution,
            "local_channels": 2,
        }
    )
    return ShapeAutoDecoder(n, cfg, generator=torch.Generator().manual_seed(seed))
