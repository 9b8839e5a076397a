"""What the kit needs to pose two-legged creatures with tails (issue (W)): the average creature, the
creature test poses and the creature checkpoints.

The creatures are made by the generators, which the library never imports; what the library reads
at test time ships as two small committed files under ``zptlib/data/`` (``tests/test_creature.py``
checks they are what the generators make):

- ``average_creature.npz``: the creature pose prior's avatar (the generator's ``average_creature()``,
  every parameter at the mean of the six training families), the source creature of pose codes as
  the average quadruped is for animals;
- ``creature_test_poses.npz``: the 500 creature test poses: every frame of the named clips
  (:data:`CLIPS`) in clip order, then sampled poses; ``source`` names the clip of each pose
  (``"sampled"`` for the others) and ``frame`` its frame.

Frame and scale are the quadruped's (docs/creatures.md): metres, Y up, head at +z, feet on y = 0,
**body length 1 m** (nose-to-rump extent along z, tail excluded). The skeleton is
:data:`zptlib.core.skeleton.CREATURE`: the quadruped's 24 joints with the front limbs as arms.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np

from zptlib import REPO_ROOT
from zptlib.core.quadruped import QuadrupedPoses, checked_pose_checkpoint, clip_frames, read_test_poses

__all__ = ["AVATAR_FILE", "TEST_POSES_FILE", "CLIPS", "POSE_CHECKPOINT", "SHAPE_CHECKPOINT", "PRIOR_CHECKPOINT",
           "PART_LEVEL_CHECKPOINT",
           "PART_FUSE_WEIGHT", "CHECKPOINT_ENV", "TRAIN_COMMANDS", "average_creature", "creature_test_poses", "clip_poses",
           "pose_checkpoint"]  # fmt: skip

_DATA = Path(__file__).resolve().parents[1] / "data"
#: The average creature (:func:`average_creature`).
AVATAR_FILE = _DATA / "average_creature.npz"
#: The 500 creature test poses (:func:`creature_test_poses`).
TEST_POSES_FILE = _DATA / "creature_test_poses.npz"
#: The named creature test clips, in the order of the test poses.
CLIPS = ("walk", "run", "turn", "roar", "bite", "tail_swing", "crouch")
#: The creature modules under ``checkpoints/`` (trained by :data:`TRAIN_COMMANDS`).
POSE_CHECKPOINT = "pose_kinematic_creature.pt"
SHAPE_CHECKPOINT = "shape_creature.pt"
PRIOR_CHECKPOINT = "pose_prior_creature.pt"
#: The creature part-level network (the method ``"part-level"`` for creatures): one rigid transform per
#: rig part, trained like ``checkpoints/part_level_quadruped_stylized.pt``.
PART_LEVEL_CHECKPOINT = "part_level_creature.pt"
#: A creature's parts are its kinematic module's blend weights alone, as an animal's
#: (:data:`zptlib.core.quadruped.PART_FUSE_WEIGHT`).
PART_FUSE_WEIGHT = 1.0
#: An environment variable naming another creature pose checkpoint (a tiny module for tests).
CHECKPOINT_ENV = "ZPT_CREATURE_POSE_CHECKPOINT"
#: How the creature checkpoints are made (docs/creatures.md, "Data sets and training").
TRAIN_COMMANDS = (
    "make data SET=creatures PRESET=full",
    "make creature-assets  # the average creature, the test poses, the training poses",
    "python -m zptlib.train.train_pose_prior --preset full --skeleton creature --avatar zptlib/data/average_creature.npz "
    "--extra-poses data/creature_train_gaits.npz --out checkpoints/pose_prior_creature.pt --threads 1",
    "python -m zptlib.train.train_shape --preset full --skeleton creature --out checkpoints/shape_creature.pt "
    "--max-minutes 50 --threads 1",
    "python -m zptlib.train.train_pose --preset full --skeleton creature --steps 6500 --max-minutes 40 --transforms joints "
    "--weight-supervision 0.1 --residual-penalty 1.0 --threads 1 --out checkpoints/pose_transforms_creature.pt",
    "python -m zptlib.train.train_joints --preset full --from checkpoints/pose_transforms_creature.pt --weight-steps 1500 "
    "--regressor-sets --ridge 1e-2 --out checkpoints/pose_kinematic_creature.pt",
    "python -m zptlib.train.train_pose --preset full --skeleton creature --steps 4000 --part-source labels --no-residual "
    "--transforms parts --out checkpoints/part_level_creature.pt --max-minutes 25 --threads 1",
)


@functools.lru_cache(maxsize=1)
def average_creature():
    """The average creature, a rigged :class:`~zptlib.core.character.Character` on ``CREATURE`` (read once)."""
    from zptlib.core.character import Character

    if not AVATAR_FILE.exists():
        raise FileNotFoundError(f"the average creature is missing: {AVATAR_FILE} (it is committed)")
    return Character.load(AVATAR_FILE)


def creature_test_poses() -> QuadrupedPoses:
    """The 500 creature test poses (see the module docstring); a fresh copy each call."""
    t = read_test_poses(TEST_POSES_FILE, "creature")
    return QuadrupedPoses(t.poses.copy(), t.source.copy(), t.frame.copy())


def clip_poses(name: str) -> np.ndarray:
    """Every frame of one named creature test clip, ``(T, 24, 3) float32`` (zero root translation)."""
    return clip_frames(read_test_poses(TEST_POSES_FILE, "creature"), name, CLIPS, "creature")


def pose_checkpoint(path: str | Path | None = None) -> Path:
    """The creature pose checkpoint: ``path``, else ``$ZPT_CREATURE_POSE_CHECKPOINT``, else
    ``checkpoints/pose_kinematic_creature.pt`` (checked as
    :func:`zptlib.core.quadruped.checked_pose_checkpoint` checks the quadruped's).

    Raises
    ------
    FileNotFoundError
        The checkpoint or the shape module its config names is missing; the message gives the
        training commands (:data:`TRAIN_COMMANDS`).
    """
    p = Path(path or os.environ.get(CHECKPOINT_ENV) or REPO_ROOT / "checkpoints" / POSE_CHECKPOINT)
    return checked_pose_checkpoint(p, "creature", TRAIN_COMMANDS, "docs/creatures.md")
