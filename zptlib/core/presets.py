"""The two presets, ``fast`` (CI, minutes) and ``full`` (paper scale, hours), in one place.

The preset is chosen by one argument (``--preset``) or one environment variable
(``ZPT_PRESET``), never by editing a notebook. Every size that differs between the presets is
written here: the datasets (:class:`DataPreset`), the evaluation (:class:`EvalPreset`) and, per
trainer, the fields of its config dataclass that the preset overrides (:data:`TRAIN_OVERRIDES`;
the dataclass defaults hold everything else). A trainer builds its config with
``replace(Config(), **train_overrides(name, preset))``, so this module imports nothing heavy.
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
        (paper: 600 RigNet, 19 Mixamo, 16 MGN); the stylized sets are spread over the style
        families of the generators (test: every family, the test-only one included;
        ``stylized-val`` holds as many per family as the test set, the test-only family left out).
    eval_motions : test motion clips used for evaluation pairs (0 = all 28).
    eval_frames_per_motion : frames subsampled per clip for evaluation pairs.
    n_train_motion_clips : training motion clips stored in the ``motions`` set.
    n_quadrupeds : training animals of the ``quadrupeds`` set (paper: 34 SMAL animals; full: the 34 of
        generator's ``training_shapes``, fast: the first of each family, spread alike).
    n_quadruped_val : held-out training-family animals of ``quadruped-val`` (for choosing settings),
        spread evenly over the four families.
    n_hippo_test : test-only hippos of ``hippo-test`` (the paper's Tab. 3 test animals).
    n_quadruped_stylized : rest-pose stylized quadrupeds of ``quadruped-stylized`` (training-family
        animals with exaggerated proportions and accessories, for the quadruped shape module;
        paper: about 80 stylized quadrupeds).
    n_quadruped_stylized_test : stylized quadrupeds of the generator's test split
        (``quadruped-stylized-test``: test-only accessory kinds possible), for part accuracy.
    n_creatures, n_creature_val, n_creature_test : two-legged creatures of ``creatures`` (training),
        ``creature-val`` (held-out, training ranges, for choosing) and ``creature-test`` (the
        generator's widened test ranges), spread evenly over the six families (issue (W)).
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
    n_train_motion_clips: int
    n_quadrupeds: int
    n_quadruped_val: int
    n_hippo_test: int
    n_quadruped_stylized: int
    n_quadruped_stylized_test: int
    n_creatures: int
    n_creature_val: int
    n_creature_test: int


DATA_PRESETS: dict[str, DataPreset] = {
    "fast": DataPreset(
        n_humans=8, poses_per_human=256, n_surface=8192, n_occupancy=20000,
        n_stylized_train=12, n_stylized_test=7, n_clothed_test=4,
        eval_motions=6, eval_frames_per_motion=4, n_train_motion_clips=64,
        n_quadrupeds=8, n_quadruped_val=4, n_hippo_test=4, n_quadruped_stylized=8,
        n_quadruped_stylized_test=4, n_creatures=12, n_creature_val=6, n_creature_test=6,
    ),
    "full": DataPreset(
        n_humans=40, poses_per_human=5000, n_surface=20000, n_occupancy=100000,
        n_stylized_train=600, n_stylized_test=28, n_clothed_test=16,
        eval_motions=0, eval_frames_per_motion=10, n_train_motion_clips=1024,
        n_quadrupeds=34, n_quadruped_val=8, n_hippo_test=12, n_quadruped_stylized=80,
        n_quadruped_stylized_test=16, n_creatures=120, n_creature_val=12, n_creature_test=12,
    ),
}  # fmt: skip


#: Posed frames per character of the real sets (``real-val``, ``real-test``).
#: Kept apart from :class:`DataPreset`, whose fields key the cache of every synthetic set.
REAL_FRAMES: dict[str, int] = {"fast": 6, "full": 16}


def data_preset(preset: str | None = None) -> DataPreset:
    """The :class:`DataPreset` of a preset name (default: the one in force)."""
    return DATA_PRESETS[preset_name(preset)]


@dataclass(frozen=True)
class EvalPreset:
    """Evaluation sizes.

    Attributes
    ----------
    pose_fit_frame_step : the pose-prior table fits every n-th frame of each test motion.
    """

    pose_fit_frame_step: int


EVAL_PRESETS: dict[str, EvalPreset] = {
    "fast": EvalPreset(pose_fit_frame_step=3),
    "full": EvalPreset(pose_fit_frame_step=1),
}


def eval_preset(preset: str | None = None) -> EvalPreset:
    """The :class:`EvalPreset` of a preset name (default: the one in force)."""
    return EVAL_PRESETS[preset_name(preset)]


#: Per trainer and preset, the config fields that differ from the dataclass defaults
#: (``zptlib.train.train_shape.TrainConfig``, ``zptlib.models.pose_prior.PosePriorConfig``).
TRAIN_OVERRIDES: dict[str, dict[str, dict]] = {
    "shape": {
        "fast": dict(preset="fast", steps=300, shapes_per_step=8, human_shapes_per_step=4, pool_size=20000,
                     max_minutes=10.0, checkpoint_every=100, log_every=10, far_pool=4096, human_warps=1),
        "full": dict(preset="full", steps=12000, occ_points=640, max_minutes=72.0),  # the committed checkpoints' run
    },
    "pose_prior": {
        "fast": dict(n_sampled_poses=20_000, n_motion_clips=50, steps=3_000, checkpoint_every=1_000),
        "full": dict(),
    },
}  # fmt: skip


def train_overrides(trainer: str, preset: str | None = None) -> dict:
    """The fields a preset sets in a trainer's config (see :data:`TRAIN_OVERRIDES`)."""
    if trainer not in TRAIN_OVERRIDES:
        raise ValueError(f"unknown trainer {trainer!r}; choose one of {sorted(TRAIN_OVERRIDES)}")
    return dict(TRAIN_OVERRIDES[trainer][preset_name(preset)])


def as_dict(cfg) -> dict:
    """A dataclass config as a plain dict (for manifests and checkpoints)."""
    return asdict(cfg)
