"""Settings of the pose deformation trainer (:mod:`zptlib.train.train_pose`): :class:`PoseTrainConfig`,
its presets (:func:`train_config`) and the character sets and transform counts its choices name.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from zptlib.core.presets import preset_name
from zptlib.core.skeleton import CREATURE, HUMAN, QUADRUPED, Skeleton
from zptlib.core.skeleton import get as get_skeleton
from zptlib.models.pose_deform import PoseDeformConfig

#: The character sets of each ``pose_characters`` choice (the first one is the base set, whose
#: characters the validation batch and ``human_fraction`` count as "humans").
POSE_SETS: dict[str, tuple[str, ...]] = {
    "humans": ("humans",),
    "all": ("humans", "stylized-train"),
    "quadrupeds": ("quadrupeds",),
    "quadrupeds-all": ("quadrupeds", "quadruped-stylized"),
    "creatures": ("creatures",),
}
POSE_CHARACTERS = tuple(POSE_SETS)
#: The skeleton each ``pose_characters`` choice is on.
POSE_CHARACTERS_SKELETON = {"humans": HUMAN.name, "all": HUMAN.name, "quadrupeds": QUADRUPED.name,
                            "quadrupeds-all": QUADRUPED.name, "creatures": CREATURE.name}  # fmt: skip


def transform_counts(skeleton: str = HUMAN.name) -> dict[str, int]:
    """``--transforms`` of a skeleton: rigid transforms of the ``"parts"`` head, one per part or per joint."""
    skel = get_skeleton(skeleton)
    return {"parts": skel.num_parts, "joints": skel.num_joints}


#: ``--transforms`` of the human skeleton (17 parts, 21 joints).
TRANSFORMS = transform_counts(HUMAN.name)
MISSING_CODES = ("error", "mean", "fit")

#: Per preset, the fields of :class:`PoseTrainConfig` that differ from its defaults. They belong
#: in ``zptlib.core.presets.TRAIN_OVERRIDES["pose"]``; they live here until that file may change
#: (its content hash keys the data cache).
TRAIN_OVERRIDES: dict[str, dict] = {
    "fast": dict(preset="fast", steps=300, batch_size=16, points=256, n_prior_codes=20_000, n_motion_clips=64,
                 missing_codes="fit", checkpoint_every=100, log_every=10, val_pairs=16, max_minutes=15.0),
    "full": dict(preset="full"),
}  # fmt: skip
#: Per skeleton, the fields :func:`train_config` sets besides the model's ``skeleton``: its
#: characters, its shape module and pose prior, and its training motions.
SKELETON_OVERRIDES: dict[str, dict] = {
    HUMAN.name: dict(),
    QUADRUPED.name: dict(
        pose_characters="quadrupeds-all", shape_checkpoint="checkpoints/shape_quadruped_stylized.pt",
        pose_prior_checkpoint="checkpoints/pose_prior_quadruped.pt", n_motion_clips=0,
        motion_poses="data/quadruped_train_gaits.npz",
    ),
    CREATURE.name: dict(
        pose_characters="creatures", shape_checkpoint="checkpoints/shape_creature.pt",
        pose_prior_checkpoint="checkpoints/pose_prior_creature.pt", n_motion_clips=0,
        motion_poses="data/creature_train_gaits.npz",
    ),
}  # fmt: skip


@dataclass(frozen=True)
class PoseTrainConfig:
    """Training settings (the presets: :func:`train_config`).

    Attributes
    ----------
    preset : data preset of the sets read.
    steps : optimisation steps.
    batch_size : (character, pose) pairs per step (paper: 128).
    points : surface samples per pair.
    lr, lr_final : Adam learning rate, cosine-decayed to ``lr_final`` (paper: 3e-4 throughout;
        a higher start for the few thousand steps a CPU affords).
    grad_clip : largest gradient norm (0: no clipping).
    pose_characters : ``"humans"`` (the paper), ``"all"`` (also ``stylized-train``, by their rigs) or
        ``"quadrupeds"`` (the ``quadrupeds`` set; needs ``model.skeleton="quadruped"``) or
        ``"quadrupeds-all"`` (also ``quadruped-stylized``, by their rigs: the quadruped ``"all"``).
    human_fraction : share of the base set (humans; the ``quadrupeds`` animals) in every batch with
        ``pose_characters="all"`` or ``"quadrupeds-all"``.
    n_prior_codes, prior_temperature : pool of pose codes drawn from ``N(0, T^2 I)``.
    n_motion_clips : human training motion clips whose frames' codes join the pool (0: none; must be 0
        for another skeleton).
    motion_poses : an ``.npz`` whose ``poses`` array (N, J, 3) axis-angle (the model's skeleton, inside
        its limits) joins the motion pool, relative to the repository (``""``: none).
    motion_fraction : share of every batch drawn from the motion codes.
    surface_pool : stored surface samples kept per character (a seeded subset).
    code_noise : std of the Gaussian noise added to the codes, in units of each dimension's std
        over the training codes.
    code_dropout : probability that a pair's code is replaced by the mean code.
    weight_supervision : weight ``lambda_w`` of the skinning-weight term (0: off, the paper). With
        one transform per joint (``model.num_parts`` = 21, ``--transforms joints``) the ``"parts"``
        head's assignment ``w(x, s)`` is asked to be the sample's own skinning weights, which every
        training character's rig gives exactly: ``L = L_D + lambda_w L_W``,
        ``L_W = -mean_x sum_j w*_j(x) log w_j(x)`` (cross-entropy).
    residual_penalty : weight ``lambda_r`` of ``L_r = mean_x ||r(x)||^2`` on the ``"parts"`` head's
        residual (0: off). Unpenalised, the residual MLP learns most of the motion itself and adds
        per-point noise that stretches edges; the penalty leaves it only what the rigid blend cannot
        express (docs/design_notes.md, "Pose module training cost and residual penalty").
    missing_codes : a character without a training code: ``"error"``, ``"mean"`` code, or ``"fit"``.
    shape_checkpoint, pose_prior_checkpoint : the committed modules (relative to the repository).
    val_pairs : pairs of the fixed validation batch (held-out pose codes, training humans).
    seed : seeds the pools, the initial weights and the batches.
    checkpoint_every, log_every : steps between checkpoints and between history points.
    max_minutes : wall-time guard of one session: stop, save, and say how to resume.
    model : the module's sizes and its ``skeleton`` (which decides the characters accepted, the
        pose prior's rig, the parents of the forward kinematics and the parts of the labels).
    """

    preset: str = "full"
    steps: int = 16_000
    batch_size: int = 128
    points: int = 256
    lr: float = 1e-3
    lr_final: float = 1e-5
    grad_clip: float = 1.0
    pose_characters: str = "humans"
    human_fraction: float = 0.5
    n_prior_codes: int = 200_000
    prior_temperature: float = 1.0
    n_motion_clips: int = 1024
    motion_poses: str = ""
    motion_fraction: float = 0.25
    surface_pool: int = 8192
    code_noise: float = 0.1
    code_dropout: float = 0.1
    weight_supervision: float = 0.0
    residual_penalty: float = 0.0
    missing_codes: str = "error"
    shape_checkpoint: str = "checkpoints/shape.pt"
    pose_prior_checkpoint: str = "checkpoints/pose_prior.pt"
    val_pairs: int = 64
    seed: int = 0
    checkpoint_every: int = 500
    log_every: int = 50
    max_minutes: float = 180.0
    model: PoseDeformConfig = field(default_factory=PoseDeformConfig)

    def __post_init__(self):
        if self.pose_characters not in POSE_CHARACTERS:
            raise ValueError(
                f"pose_characters must be one of {POSE_CHARACTERS}, got {self.pose_characters!r}"
            )
        if self.missing_codes not in MISSING_CODES:
            raise ValueError(f"missing_codes must be one of {MISSING_CODES}, got {self.missing_codes!r}")
        if min(self.steps, self.batch_size, self.points, self.checkpoint_every, self.log_every) < 1:
            raise ValueError("steps, batch_size, points, checkpoint_every and log_every must be >= 1")
        for name in ("human_fraction", "motion_fraction", "code_dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("weight_supervision", "residual_penalty"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.residual_penalty > 0 and (self.model.head != "parts" or not self.model.residual):
            raise ValueError("residual_penalty needs the 'parts' head with its residual")
        skel = self.skeleton
        if POSE_CHARACTERS_SKELETON[self.pose_characters] != skel.name:
            raise ValueError(
                f"pose_characters={self.pose_characters!r} are on the "
                f"{POSE_CHARACTERS_SKELETON[self.pose_characters]!r} skeleton, the model on {skel.name!r}"
            )
        if self.n_motion_clips > 0 and skel.name != HUMAN.name:
            raise ValueError(
                f"the training motion clips are human clips: a {skel.name} run needs n_motion_clips=0 "
                "(its training poses come from motion_poses)"
            )
        if self.model.part_source == "labels" and self.model.num_parts != skel.num_parts:
            raise ValueError(
                f"part_source='labels' needs one transform per part (num_parts={skel.num_parts})"
            )
        m = self.model
        if self.weight_supervision > 0 and (
            m.head != "parts" or m.part_source != "learned" or m.num_parts != skel.num_joints
        ):
            raise ValueError(
                "weight_supervision needs the 'parts' head with learned weights and one transform per joint "
                f"(num_parts={skel.num_joints}); got head={m.head!r}, part_source={m.part_source!r}, "
                f"num_parts={m.num_parts}"
            )

    @property
    def skeleton(self) -> Skeleton:
        """The skeleton of the run (``model.skeleton``)."""
        return self.model.skel


def train_config(preset: str | None = None, skeleton: str = HUMAN.name) -> PoseTrainConfig:
    """The :class:`PoseTrainConfig` of a preset (default: the one in force; :data:`TRAIN_OVERRIDES`)
    and a skeleton (:data:`SKELETON_OVERRIDES`; ``"human"``: the committed modules' settings)."""
    if skeleton not in SKELETON_OVERRIDES:
        raise ValueError(f"unknown skeleton {skeleton!r}; choose one of {sorted(SKELETON_OVERRIDES)}")
    base = PoseTrainConfig(
        model=replace(PoseDeformConfig(), skeleton=skeleton), **SKELETON_OVERRIDES[skeleton]
    )
    over = dict(TRAIN_OVERRIDES[preset_name(preset)])
    if skeleton != HUMAN.name:
        over.pop("n_motion_clips", None)  # human clips: another skeleton has none
    return replace(base, **over)
