"""One strategy per skeleton: what the pipeline does differently for a biped and for an animal.

A :class:`SkeletonPlan` gathers, for one skeleton, the steps that depend on it: loading its modules,
preparing a target (frame, shape code, parts), reading a pose source, listing its clips and moving
the posed frames over the floor. :data:`PLANS` holds one per skeleton, and the pipeline's public
calls (:func:`load_models`, :func:`prepare_character`, :func:`resolve_pose`, :func:`list_motions`,
:func:`detect_skeleton`) look the plan up instead of branching on the skeleton's name; a new body plan
(issue (W)'s creatures) is one more entry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from zptlib.pipeline.character import prepare_creature, prepare_human, prepare_quadruped
from zptlib.pipeline.check import read_target
from zptlib.pipeline.config import SKELETON_METHODS, PreparedCharacter, SourcePose, TransferConfig
from zptlib.pipeline.loading import Models, load_creature_models, load_human_models, load_quadruped_models
from zptlib.pipeline.root_motion import keep_on_floor, walk_with_source
from zptlib.pipeline.sources import (
    creature_motions,
    human_motions,
    quadruped_motions,
    resolve_creature_pose,
    resolve_human_pose,
    resolve_quadruped_pose,
)


@dataclass(frozen=True)
class SkeletonPlan:
    """The skeleton-dependent steps of the pipeline for one skeleton.

    Attributes
    ----------
    name : the skeleton's name (:mod:`zptlib.core.skeleton`), the key of :data:`PLANS`.
    methods : the methods of :data:`zptlib.pipeline.config.METHODS` with modules for it.
    load : ``(pose_checkpoint, method) -> Models``.
    prepare : ``(target, config, models) -> PreparedCharacter``: read, frame, fit, parts.
    resolve_pose : ``(pose, *, frames, prior, iterations, seed) -> SourcePose``.
    motions : ``() -> [(clip name, frames)]``, its built-in clips.
    place : ``(posed (T, V, 3), source, character) -> (T, V, 3)``: the root motion.
    """

    name: str
    methods: tuple[str, ...]
    load: Callable[[str | None, str], Models]
    prepare: Callable[[object, TransferConfig, Models], PreparedCharacter]
    resolve_pose: Callable[..., SourcePose]
    motions: Callable[[], list[tuple[str, int]]]
    place: Callable[[np.ndarray, SourcePose, PreparedCharacter], np.ndarray]


#: The plans by skeleton name.
PLANS = {
    "human": SkeletonPlan(
        "human", SKELETON_METHODS["human"], load_human_models, prepare_human, resolve_human_pose, human_motions,
        walk_with_source,
    ),
    "quadruped": SkeletonPlan(
        "quadruped", SKELETON_METHODS["quadruped"], load_quadruped_models, prepare_quadruped,
        resolve_quadruped_pose, quadruped_motions, keep_on_floor,
    ),
    "creature": SkeletonPlan(
        "creature", SKELETON_METHODS["creature"], load_creature_models, prepare_creature,
        resolve_creature_pose, creature_motions, keep_on_floor,
    ),
}  # fmt: skip


def plan(skeleton: str) -> SkeletonPlan:
    """The :class:`SkeletonPlan` of a skeleton name (``"auto"`` must be resolved first:
    :func:`detect_skeleton`)."""
    if skeleton not in PLANS:
        raise ValueError(
            f"skeleton must be one of {tuple(PLANS)} here (detect 'auto' first), got {skeleton!r}"
        )
    return PLANS[skeleton]


@lru_cache(maxsize=4)
def load_models(pose_checkpoint: str | None = None, method: str = "ours", skeleton: str = "human") -> Models:
    """The pose module, the shape module it was trained with, the pose prior and the source avatar
    of a skeleton (cached per arguments).

    Parameters
    ----------
    pose_checkpoint : path of a pose-deformation checkpoint (default: the one of ``method``); its
        config names the shape checkpoint.
    method : a key of :data:`zptlib.pipeline.config.METHODS` the skeleton has modules for.
    skeleton : a key of :data:`PLANS`.
    """
    return plan(skeleton).load(pose_checkpoint, method)


def detect_skeleton(target) -> str:
    """The plan a target mesh (a path, a mesh object or ``(vertices, faces)``) goes to:
    :func:`zptlib.pipeline.body_plan.detect_body_plan`'s kind when it has a plan, else ``"human"``
    (bipeds and the unknown go the human way, whose input checks explain a refusal)."""
    from zptlib.pipeline.body_plan import detect_body_plan

    v, f = read_target(target)[:2]
    kind = detect_body_plan(v, f).kind
    return kind if kind in PLANS else "human"


def prepare_character(target, *, config: TransferConfig = TransferConfig(), models: Models | None = None
                      ) -> PreparedCharacter:  # fmt: skip
    """Read, normalise, fit and segment a target character (steps 1-3 of
    :func:`zptlib.pipeline.transfer.transfer`) by its skeleton's plan.

    Parameters
    ----------
    target : a path (OBJ, PLY, STL, OFF, GLB, GLTF, VRM), a ``trimesh`` mesh or scene, or a
        ``(vertices, faces)`` pair, in any scale, up axis and placement.
    config : :class:`TransferConfig` (``up``, ``forward``, ``units``, ``max_fit_faces``, ``seed``,
        ``cache``; ``skeleton`` and ``method`` choose the modules when ``models`` is None).
    models : :func:`load_models` (default: the committed checkpoints of ``config.skeleton``).

    Returns
    -------
    :class:`PreparedCharacter`.

    Raises
    ------
    ValueError
        Unreadable, empty or non-mesh input, no faces, NaN or infinite coordinates, a flat mesh
        (see :mod:`zptlib.io.meshio`), or a mesh that does not look like a character of the
        skeleton (:func:`zptlib.pipeline.check.check_biped`; ``config.force_biped`` poses a biped
        anyway, with a note).
    """
    if models is None:
        sk = detect_skeleton(target) if config.skeleton == "auto" else config.skeleton
        # The committed modules whatever the method: they give the parts (a baseline's module may
        # have no blend weights to fuse with P's).
        models = load_models(skeleton=sk)
    return plan(models.skeleton).prepare(target, config, models)


def resolve_pose(pose, *, frames=None, prior=None, iterations: int = 100, seed: int = 0) -> SourcePose:
    """Turn a pose source into pose codes and the source avatar posed by them, by the plan of the
    prior's skeleton (:func:`zptlib.pipeline.sources.resolve_human_pose`: a code, a posed average human,
    a clip, a BVH file, :class:`~zptlib.core.skeleton.Joints`;
    :func:`~zptlib.pipeline.sources.resolve_quadruped_pose`).

    Parameters
    ----------
    pose : the source (see the plan's function).
    frames : which frames of a clip (indices or a slice; default all).
    prior : the pose prior (default: the committed human one).
    iterations : steps of the pose-code fits.
    seed : seeds the fits.

    Returns
    -------
    :class:`SourcePose`.
    """
    skeleton = getattr(getattr(prior, "cfg", None), "skeleton", "human")
    return plan(skeleton).resolve_pose(pose, frames=frames, prior=prior, iterations=iterations, seed=seed)


def list_motions(skeleton: str = "human") -> list[tuple[str, int]]:
    """The built-in clips of a skeleton: ``(name, frames)`` each, in clip order."""
    return plan(skeleton).motions()
