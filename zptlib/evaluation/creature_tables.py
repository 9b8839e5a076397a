"""Pose transfer onto unseen two-legged creatures (issue (W)): Tab. 3's protocol on the creatures.

The creature modules (``checkpoints/shape_creature.pt``, ``checkpoints/pose_kinematic_creature.pt``,
:mod:`zptlib.core.creature`) are trained on the procedural raptors, tyrannosaurs, hadrosaurs, ground
birds, kangaroos and dragons of ``creatures``; the table scores them on ``creature-test`` (the
generator's test ranges, each widened by 10 % a side; never trained on), every creature posed in
evenly spaced frames of each creature test clip (walk to crouch) and a few sampled test poses; the
ground truth is the creature posed by its own rig. The rows are Tab. 3's
(:func:`zptlib.evaluation.quadruped_tables.evaluate_quadrupeds` with the average creature as the
source): do nothing, skinning transfer from the average creature (aligned by body length), the
part-level network (``checkpoints/part_level_creature.pt``, when it is there), ours w/o test-time
training, ours. PMD in cm of a 1 m body length (nose to rump, tail excluded), as for
the quadrupeds.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass


from zptlib.core.creature import CLIPS, average_creature, creature_test_poses
from zptlib.core.presets import preset_name
from zptlib.core.quadruped import QuadrupedPoses
from zptlib.evaluation.quadruped_tables import Tab3Config
from zptlib.evaluation.tables import Table

__all__ = [
    "CreatureTableConfig",
    "CONFIGS",
    "ROW_LABELS",
    "evaluation_poses",
    "creature_evaluation",
    "creature_table",
]

#: The rows, in order: key -> label.
ROW_LABELS = {
    "nothing": "do nothing (rest pose)",
    "skinning": "skinning transfer (average creature, aligned by body length)",
    "part_level": "part-level network (SPT family)",
    "ours_no_ttt": "ours w/o test-time training",
    "ours": "**ours** (+ TTT)",
}


@dataclass(frozen=True)
class CreatureTableConfig(Tab3Config):
    """What the creature table evaluates: :class:`~zptlib.evaluation.quadruped_tables.Tab3Config`'s fields
    (the preset's set: fast 6 creatures, full 12; evaluation poses of :func:`evaluation_poses`) and the set.

    Attributes
    ----------
    set_name : ``"creature-test"`` (the table) or ``"creature-val"`` (for choosing).
    """

    set_name: str = "creature-test"


#: Per preset: fast (6 creatures x 16 poses), full (12 x 32).
CONFIGS = {
    "fast": CreatureTableConfig(preset="fast", frames_per_clip=2, sampled=2),
    "full": CreatureTableConfig(),
}


def evaluation_poses(frames_per_clip: int, sampled: int = 0) -> QuadrupedPoses:
    """``frames_per_clip`` evenly spaced frames of each creature test clip (frame ``floor((i + 1/2) T / k)``),
    then the first ``sampled`` sampled test poses (:func:`zptlib.evaluation.quadruped_tables.evaluation_poses`
    on the creature test poses); deterministic (the committed test poses)."""
    from zptlib.evaluation.quadruped_tables import evaluation_poses as animal_poses

    return animal_poses(frames_per_clip, sampled, creature_test_poses(), CLIPS)


@functools.lru_cache(maxsize=4)
def creature_evaluation(config: CreatureTableConfig, checkpoint: str | None = None):
    """:func:`~zptlib.evaluation.quadruped_tables.evaluate_quadrupeds` of the config's set with the creature
    modules (cached per process), a :class:`~zptlib.evaluation.quadruped_tables.QuadrupedEvaluation`."""
    from zptlib import REPO_ROOT
    from zptlib.core.creature import pose_checkpoint
    from zptlib.evaluation.quadruped_tables import QuadrupedEvalConfig, cached_shape_fits, evaluate_quadrupeds
    from zptlib.io.datasets import load_character_set
    from zptlib.models.pose_deform import load_pose_deform
    from zptlib.models.shape import load_shape_model

    path = pose_checkpoint(checkpoint).resolve()
    model, ck = load_pose_deform(path)
    shape_path = (REPO_ROOT / ck["config"]["shape_checkpoint"]).resolve()
    shape_model = load_shape_model(shape_path)[0]
    chars = load_character_set(config.set_name, config.preset, samples=False).characters
    poses = evaluation_poses(config.frames_per_clip, config.sampled)
    avatar = average_creature()
    fits = cached_shape_fits(shape_path, [*chars, avatar], config.seed, skeleton="creature")
    from zptlib.core.creature import PART_LEVEL_CHECKPOINT

    part_path = REPO_ROOT / "checkpoints" / PART_LEVEL_CHECKPOINT
    part_model = None
    if part_path.exists():
        part_model, pck = load_pose_deform(part_path)
        if (REPO_ROOT / pck["config"]["shape_checkpoint"]).resolve() != shape_path:
            raise ValueError(
                f"{part_path} reads another shape module than {path.name}: retrain it on {shape_path}"
            )
    methods = tuple(m for m in ROW_LABELS if m != "part_level" or part_model is not None)
    eval_config = QuadrupedEvalConfig(
        methods=methods, ttt_batch=config.ttt_batch, ttt_iterations=config.ttt_iterations,
        pose_iterations=config.pose_iterations, seed=config.seed, set_name=config.set_name, progress=True,
    )  # fmt: skip
    ev = evaluate_quadrupeds(
        chars,
        poses,
        model,
        shape_model,
        avatar=avatar,
        part_model=part_model,
        shape_fits=fits,
        config=eval_config,
    )
    ev.kinematic = bool(model.config.kinematic)
    ev.checkpoints = tuple(str(p.relative_to(REPO_ROOT)) for p in (path, shape_path))
    return ev


def creature_table(preset: str | None = None, config: CreatureTableConfig | None = None) -> Table:
    """``results/creatures``: pose transfer onto the unseen creatures of ``creature-test``."""
    from zptlib.evaluation.paper_tables import ordering
    from zptlib.evaluation.quadruped_tables import table_columns, tab3_rows

    config = config if config is not None else CONFIGS[preset_name(preset)]
    ev = creature_evaluation(config)
    rows = tab3_rows(ev, config.resamples, config.seed)
    for r in rows:
        r["method"] = ROW_LABELS[r["method_key"]]
        r["paper"] = None
    from dataclasses import replace

    cols = [
        replace(c, header="creatures") if c.key == "characters" else c
        for c in table_columns()
        if c.key != "paper"
    ]
    return Table(
        "creatures",
        f"Pose transfer onto unseen two-legged creatures ({config.preset} preset)",
        [
            f"Every creature of `{ev.set}` (the generator's test ranges, never trained on) x {len(ev.poses)} poses: "
            f"{config.frames_per_clip} evenly spaced frames of each of the {len(CLIPS)} creature test clips "
            f"({', '.join(CLIPS)}) and {config.sampled} sampled test poses; ground truth: the creature posed by its "
            "own rig. PMD in cm of a 1 m body length (nose to rump, tail excluded), ELS on its edges; mean over "
            f"creatures, standard deviation and 95 % bootstrap interval ({config.resamples} draws, seed "
            f"{config.seed}); the gap to ours is paired per creature.",
            "Skinning transfer: the average creature's nearest-point weights and joints, aligned by body length. "
            f"Ours: `{ev.checkpoints[0]}` (kinematic) on the creature's shape code fitted with `{ev.checkpoints[1]}`, "
            "pose codes fitted on the average creature (the creature prior), then test-time training with the "
            "creature module's parts and the average creature as the driving avatar. Part-level network: one rigid "
            "transform per predicted part from the pose and shape codes, trained on the creatures. No paper row: "
            "the paper has no two-legged creatures.",
        ],
        cols,
        rows,
        ordering(
            rows, alternatives=("nothing", "skinning", "ours_no_ttt"), sets=(ev.set,), among="the other rows"
        ),
    )
