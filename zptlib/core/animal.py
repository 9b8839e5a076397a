"""The animal body plans side by side: what the pipeline reads for a quadruped and for a two-legged
creature (issue (W)), one :class:`Animal` record each in :data:`ANIMALS`.

Both are posed the same way (the quadruped frame, a kinematic pose module, an average animal as the
source avatar, rest-relative retargeting from an animal rig); the record names where each one's
facts live (:mod:`zptlib.core.quadruped`, :mod:`zptlib.core.creature`) so that the pipeline's
animal steps take a skeleton name instead of being written twice.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from zptlib import REPO_ROOT
from zptlib.core import creature, quadruped

__all__ = ["Animal", "ANIMALS", "animal"]


@dataclass(frozen=True)
class Animal:
    """One animal body plan.

    Attributes
    ----------
    skeleton : its skeleton's name (:mod:`zptlib.core.skeleton`).
    noun : what it is called in messages (``"quadruped"``, ``"two-legged creature"``).
    average : ``() -> Character``, the average animal (the prior's avatar, the source of codes).
    clips : the built-in clips' names; clip_poses : ``name -> (T, 24, 3)``.
    pose_checkpoint : ``path | None -> Path``, the committed pose module (checked).
    prior_checkpoint : the pose prior's path.
    part_level_checkpoint : the part-level network's file under ``checkpoints/`` (None: none).
    part_fuse_weight : ``w`` of ``p ~ P^(1-w) q^w`` for a kinematic module's parts.
    """

    skeleton: str
    noun: str
    average: Callable
    clips: tuple[str, ...]
    clip_poses: Callable
    pose_checkpoint: Callable
    prior_checkpoint: Path
    part_level_checkpoint: str | None
    part_fuse_weight: float


ANIMALS: dict[str, Animal] = {
    "quadruped": Animal(
        "quadruped", "quadruped", quadruped.average_quadruped, quadruped.CLIPS, quadruped.clip_poses,
        quadruped.pose_checkpoint, REPO_ROOT / "checkpoints" / "pose_prior_quadruped.pt",
        quadruped.PART_LEVEL_CHECKPOINT, quadruped.PART_FUSE_WEIGHT,
    ),
    "creature": Animal(
        "creature", "two-legged creature", creature.average_creature, creature.CLIPS, creature.clip_poses,
        creature.pose_checkpoint, REPO_ROOT / "checkpoints" / creature.PRIOR_CHECKPOINT,
        creature.PART_LEVEL_CHECKPOINT, creature.PART_FUSE_WEIGHT,
    ),
}  # fmt: skip


def animal(skeleton: str) -> Animal:
    """The :class:`Animal` of a skeleton name, with a clear error for the others."""
    try:
        return ANIMALS[skeleton]
    except KeyError:
        raise ValueError(
            f"{skeleton!r} is not an animal skeleton; the animals are {tuple(ANIMALS)}"
        ) from None
