"""The two presets, ``fast`` (CI, minutes) and ``full`` (paper scale, hours), in one place.

The preset is chosen by one argument (``--preset``) or one environment variable
(``ZPT_PRESET``), never by editing a notebook.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass

PRESETS = ("fast", "full")


def preset_name(preset: str | None = None) -> str:
    """The preset in force: the argument, else ``$ZPT_PRESET``, else ``"fast"``."""
    name = preset or os.environ.get("ZPT_PRESET", "fast")
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {PRESETS}")
    return name


@dataclass(frozen=True)
class DataPreset:
    """Dataset sizes.

    Attributes
    ----------
    n_humans : training humans (paper: 40 SMPL humans).
    poses_per_human : training poses per human (paper: 5,000, i.e. 200,000 pairs).
    n_surface : surface samples per character (face, barycentric).
    n_occupancy : occupancy query points per character.
    n_stylized_train, n_stylized_test, n_clothed_test : characters per set
        (paper: 600 RigNet, 19 Mixamo, 16 MGN).
    eval_motions : test motion clips used for evaluation pairs (0 = all 28).
    eval_frames_per_motion : frames subsampled per clip for evaluation pairs.
    """

    n_humans: int
    poses_per_human: int
    n_surface: int
    n_occupancy: int
    n_stylized_train: int
    n_stylized_test: int
    n_clothed_test: int
    eval_motions: int
    eval_frames_per_motion: int


DATA_PRESETS: dict[str, DataPreset] = {
    "fast": DataPreset(
        n_humans=8, poses_per_human=256, n_surface=8192, n_occupancy=20000,
        n_stylized_train=16, n_stylized_test=4, n_clothed_test=4,
        eval_motions=6, eval_frames_per_motion=4,
    ),
    "full": DataPreset(
        n_humans=40, poses_per_human=5000, n_surface=20000, n_occupancy=100000,
        n_stylized_train=600, n_stylized_test=19, n_clothed_test=16,
        eval_motions=0, eval_frames_per_motion=10,
    ),
}  # fmt: skip


def data_preset(preset: str | None = None) -> DataPreset:
    """The :class:`DataPreset` of a preset name (default: the one in force)."""
    return DATA_PRESETS[preset_name(preset)]


def as_dict(cfg) -> dict:
    """A dataclass config as a plain dict (for manifests and checkpoints)."""
    return asdict(cfg)
