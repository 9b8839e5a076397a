"""A tiny built ``quadrupeds`` set and a tiny quadruped shape module, shared by the quadruped training
tests (``tests/test_train_shape.py``, ``tests/test_train_pose.py``).

Everything is built once per test process into its own temporary data root; a test points
``zptlib.io.datasets.DATA_ROOT`` at it with ``monkeypatch`` (:func:`use_root`), so the real ``data/``
is never read or written.
"""

from __future__ import annotations

import functools
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from zptlib.models.shape import ShapeConfig
from zptlib.core.skeleton import QUADRUPED

#: Animals in the tiny set (one cat, one dog, one horse: the first of each of ``training_shapes``).
N_ANIMALS = 3
SET_SEED = 8000


@functools.lru_cache(maxsize=1)
def tiny_root() -> Path:
    """A data root with ``fast/quadrupeds``: 3 training animals with 2,048 surface samples and 6,000
    occupancy queries each, written by the set's own builder code (``data_gen.build``)."""
    from data_gen.build import quadruped_set_characters
    from data_gen.charset import save_character_set

    root = Path(tempfile.mkdtemp(prefix="zpt-quad-"))
    out = root / "fast" / "quadrupeds"
    # n=3 over the families' weights: one cat, one dog, one horse.
    chars = quadruped_set_characters("quadrupeds", "fast", SET_SEED, n=N_ANIMALS)
    save_character_set(out, chars, 2048, 6000, SET_SEED + 1, desc="tiny quadrupeds")
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    manifest = {"set": "quadrupeds", "preset": "fast", "seed": SET_SEED, "files": files,
                "counts": {"characters": len(chars), "skeleton": QUADRUPED.name}}  # fmt: skip
    (out / "manifest.json").write_text(json.dumps(manifest))
    return root


def use_root(monkeypatch) -> Path:
    """Point the dataset reader at :func:`tiny_root` for one test; returns the root."""
    from zptlib.io import datasets

    root = tiny_root()
    monkeypatch.setattr(datasets, "DATA_ROOT", root)
    return root


def tiny_shape_config(steps: int = 150):
    """A :class:`zptlib.train.train_shape.TrainConfig` of the quadruped preset that trains in a few seconds."""
    from zptlib.train.train_shape import QUADRUPED_GRID_BOUNDS, train_config

    model = ShapeConfig(
        code_dim=8, embed_dim=16, hidden=32, f_layers=2, head_hidden=16, head_layers=1, fourier_octaves=2,
        grid_resolutions=(8,), grid_channels=(4,), grid_bounds=QUADRUPED_GRID_BOUNDS,
        num_parts=QUADRUPED.num_parts, local_resolution=0,
    )  # fmt: skip
    return replace(
        train_config("fast", "quadruped"), train_sets=("quadrupeds",),  # the tiny root's only set
        steps=steps, shapes_per_step=3, human_shapes_per_step=3,
        occ_points=256, surface_points=64, far_points=32, pool_size=4096, far_pool=512, human_warps=0,
        lr=1e-2, grid_lr=2e-2, code_lr=2e-2, checkpoint_every=1000, log_every=10, max_minutes=5.0, model=model,
    )  # fmt: skip


@functools.lru_cache(maxsize=1)
def tiny_shape_checkpoint() -> Path:
    """A tiny quadruped shape module trained on :func:`tiny_root`'s animals (written once per process)."""
    from zptlib.io import datasets
    from zptlib.train.train_shape import train

    old = datasets.DATA_ROOT
    datasets.DATA_ROOT = tiny_root()
    try:
        out = tiny_root() / "shape_quadruped_tiny.pt"
        train(tiny_shape_config(), out, progress=False)
    finally:
        datasets.DATA_ROOT = old
    return out


def training_poses_file(n: int = 256, seed: int = 0) -> Path:
    """An ``.npz`` of ``n`` sampled quadruped poses, the layout of ``data_gen.quadruped_motions --train-poses``."""
    from zptlib.core.pose import sample_poses

    path = tiny_root() / f"quadruped_poses_{n}_{seed}.npz"
    if not path.exists():
        np.savez_compressed(
            path, poses=np.asarray(sample_poses(n, seed=seed, skel=QUADRUPED), dtype=np.float32)
        )
    return path
