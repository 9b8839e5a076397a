"""The ``motions`` dataset: the 28 test clips and a sample of training frames in one file.

Readers use :func:`zptlib.io.datasets.load_motions` and
:func:`zptlib.io.datasets.load_train_motion_frames`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from data_gen.motions import test_motions
from data_gen.train_motions import train_motions
from zptlib.core.pose import FPS
from zptlib.core.presets import data_preset
from zptlib.core.skeleton import HUMAN as SKELETON


def build_motion_set(out_dir, preset: str, seed: int) -> dict:
    """Write ``motions.npz``: the 28 test clips, concatenated, plus a sample of training clips.

    Keys: ``names (C,)``, ``descriptions (C,)``, ``start (C,)``, ``length (C,)`` (frames of clip c
    are ``poses[start[c] : start[c] + length[c]]``), ``poses (N, 21, 3) float32``, ``transl (N, 3)``,
    ``fps``; and ``train_poses (M, 21, 3) float32``, the frames of ``n_train_motion_clips``
    clips of :func:`data_gen.train_motions.train_motions` (``seed``), ``train_length`` frames each.
    """
    cfg = data_preset(preset)
    motions = test_motions()
    lengths = np.array([m.num_frames for m in motions])
    n_train = cfg.n_train_motion_clips
    train_clips = train_motions(n_train, seed)
    train = (
        np.concatenate([m.poses for m in train_clips])
        if train_clips
        else np.zeros((0, SKELETON.num_joints, 3), np.float32)
    )
    out = Path(out_dir)
    np.savez_compressed(
        out / "motions.npz",
        names=np.array([m.name for m in motions]),
        descriptions=np.array([m.description for m in motions]),
        start=np.concatenate([[0], np.cumsum(lengths)[:-1]]),
        length=lengths,
        poses=np.concatenate([m.poses for m in motions]),
        transl=np.concatenate([m.transl for m in motions]),
        fps=np.float32(FPS),
        train_poses=train,
        train_length=np.array([m.num_frames for m in train_clips], dtype=np.int64),
    )
    return {"test_motions": len(motions), "test_frames": int(lengths.sum()), "train_clips": n_train,
            "train_frames": int(len(train)), "eval_frames_per_motion": cfg.eval_frames_per_motion}  # fmt: skip
