"""Train the pose deformation module (:mod:`zptlib.models.pose_deform`) on posed characters.

Usage::

    python -m zptlib.train.train_pose --preset full                          # checkpoints/pose_transforms.pt
    python -m zptlib.train.train_pose --preset full --resume                 # continue an interrupted run
    python -m zptlib.train.train_pose --preset full --pose-characters all    # checkpoints/pose_deform_all.pt
    python -m zptlib.train.train_pose --preset fast --out /tmp/pd.pt --steps 200
    python -m zptlib.train.train_pose --preset full --skeleton quadruped    # checkpoints/pose_deform_quadruped_stylized.pt

Training pairs are generated on the fly, deterministically by seed, never stored:

- characters: the training humans (``humans`` set; the paper's recipe) and, with
  ``pose_characters="all"``, the ``stylized-train`` characters too, posed by their own rigs (a
  ``human_fraction`` share of every batch stays human); with ``model.skeleton="quadruped"``
  (``--skeleton quadruped``, ``pose_characters="quadrupeds"``) the training animals of the
  ``quadrupeds`` set instead, on the quadruped pose prior (:func:`train_config` sets both, the
  quadruped shape module and the training gaits);
- pose codes: a pool of ``n_prior_codes`` draws ``m ~ N(0, T^2 I)`` of the pose prior
  (:mod:`zptlib.models.pose_prior`) plus the codes of the frames of the first ``n_motion_clips``
  *training* motion clips (:func:`zptlib.io.datasets.load_train_motion_frames`, disjoint from the
  28 test motions), encoded by the prior, and of the poses of ``motion_poses`` (an ``.npz`` of
  training poses: for quadrupeds the training gaits that the quadruped motion generator's
  ``--train-poses`` writes (``docs/quadrupeds.md``), disjoint from the hippo test clips; the human
  clips do not apply); a
  ``motion_fraction`` share of every batch comes from the motion codes. The target pose of a code is its decoded pose (``decode(m)``, a function of
  ``m``: what ``M`` can learn), posed by linear blend skinning (:func:`zptlib.core.lbs.joint_chain`,
  the kit's one forward kinematics, and :func:`zptlib.core.lbs.blend`);
- points: ``points`` surface samples per pair from a pool of ``surface_pool`` stored samples
  ``(face, barycentric)`` per character; the target offset of a sample is that of the same
  material point on the posed triangle (the barycentric mix of the posed corners), exact, as
  :class:`zptlib.core.sampling.SurfaceSamples` defines it;
- shape codes: the committed shape module's training codes (``checkpoints/shape.pt``, matched by
  name and checked by height), with Gaussian noise (``code_noise`` times the per-dimension std of
  the training codes) and dropout to the mean code (``code_dropout``), so that ``M`` does not
  rely on the exact code of a training identity. A character without a training code is an
  error, or gets the mean code, or a code fitted with the frozen decoder
  (:func:`zptlib.fitting.shape_fit.fit_shape_code`), as ``missing_codes`` says.

Loss: :func:`zptlib.models.pose_deform.deformation_loss` (mean over points), Adam, cosine decay from
``lr`` to ``lr_final``, gradient-norm clipping. Logged: the loss, ``err_cm`` (mean point error
of a 1 m tall character) and ``rest_cm`` (the same for doing nothing), and every checkpoint the
same on a fixed validation batch of held-out pose codes.

Checkpoints (kind ``"pose_deform"``, :mod:`zptlib.io.checkpoint`): written atomically every
``checkpoint_every`` steps, when the wall-time guard ``max_minutes`` or ``stop_at`` stops a run,
and at the end. They hold the config, the weights, the optimizer state, the step, the data
generator's RNG state, the loss history and the wall time, so ``--resume`` continues an
interrupted run exactly as if it had not stopped (same batches, same weights).

Cost per step: docs/design_notes.md, "Pose module training cost and residual penalty".
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from zptlib import REPO_ROOT
from zptlib.core import lbs
from zptlib.io import checkpoint as ckpt_io
from zptlib.core.character import Character
from zptlib.models.pose_deform import (
    CHECKPOINT_KIND,
    PART_SOURCES,
    PoseDeformation,
    PoseDeformConfig,
    ShapeFeatures,
    deformation_loss,
    shape_features,
)
from zptlib.models.pose_prior import PosePrior
from zptlib.core.presets import PRESETS, preset_name
from zptlib.core.sampling import SurfaceSamples
from zptlib.models.shape import ShapeAutoDecoder
from zptlib.core.skeleton import HUMAN, QUADRUPED, Skeleton
from zptlib.core.skeleton import get as get_skeleton

#: The character sets of each ``pose_characters`` choice (the first one is the base set, whose
#: characters the validation batch and ``human_fraction`` count as "humans").
POSE_SETS: dict[str, tuple[str, ...]] = {
    "humans": ("humans",),
    "all": ("humans", "stylized-train"),
    "quadrupeds": ("quadrupeds",),
    "quadrupeds-all": ("quadrupeds", "quadruped-stylized"),
}
POSE_CHARACTERS = tuple(POSE_SETS)
#: The skeleton each ``pose_characters`` choice is on.
POSE_CHARACTERS_SKELETON = {"humans": HUMAN.name, "all": HUMAN.name, "quadrupeds": QUADRUPED.name,
                            "quadrupeds-all": QUADRUPED.name}  # fmt: skip


def transform_counts(skeleton: str = HUMAN.name) -> dict[str, int]:
    """``--transforms`` of a skeleton: rigid transforms of the ``"parts"`` head, one per part or per joint."""
    skel = get_skeleton(skeleton)
    return {"parts": skel.num_parts, "joints": skel.num_joints}


#: ``--transforms`` of the human skeleton (17 parts, 21 joints).
TRANSFORMS = transform_counts(HUMAN.name)
MISSING_CODES = ("error", "mean", "fit")
#: Config fields a resumed run may change (they do not change the batches or the weights).
RESUMABLE_CHANGES = ("max_minutes",)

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


def _repo_path(p: str | Path) -> Path:
    p = Path(p)
    return p if p.is_absolute() else REPO_ROOT / p


# --------------------------------------------------------------------------------------------------
# Training data
# --------------------------------------------------------------------------------------------------


@dataclass
class PoseTrainingData:
    """Everything the batches are drawn from, as tensors (C characters, S samples each).

    Attributes
    ----------
    names : C character names.
    is_human : (C,) bool.
    heights : (C,) float32 rest heights (metres; the normalisation of every point and offset).
    joints : (C, J, 3) float32 rest joints.
    vertices : (Vtot, 3) float32 rest vertices of all characters, concatenated.
    weights : (Vtot, J) float32 their skinning weights.
    corners : (C, S, 3) int32 rows of ``vertices`` of each surface sample's triangle.
    bary : (C, S, 3) float32 barycentric coordinates of the samples.
    codes : (C, d) float32 shape codes (clean).
    local : (C, Cl, R, R, R) float32 local grids of the shape module, or None (not read).
    mean_code, code_std : (d,) float32 mean and per-dimension std of the shape module's codes.
    prior_codes : (Np, 32) float32 pose codes drawn from the prior.
    motion_codes : (Nm, 32) float32 codes of training motion frames (Nm may be 0).
    description : JSON-serialisable provenance (sets, hashes, counts, code sources, SHA-256).
    skeleton : the rig of every character (the pose codes' skeleton).
    """

    names: list[str]
    is_human: torch.Tensor
    heights: torch.Tensor
    joints: torch.Tensor
    vertices: torch.Tensor
    weights: torch.Tensor
    corners: torch.Tensor
    bary: torch.Tensor
    codes: torch.Tensor
    local: torch.Tensor | None
    mean_code: torch.Tensor
    code_std: torch.Tensor
    prior_codes: torch.Tensor
    motion_codes: torch.Tensor
    description: dict
    skeleton: Skeleton = HUMAN

    @functools.cached_property
    def sha256(self) -> str:
        """Content hash of the arrays the batches are drawn from (checked on resume; computed once)."""
        h = hashlib.sha256()
        for t in (self.heights, self.joints, self.vertices, self.weights, self.corners, self.bary, self.codes,
                  self.prior_codes, self.motion_codes):  # fmt: skip
            h.update(np.ascontiguousarray(t.numpy()).tobytes())
        h.update("\n".join(self.names).encode())
        return h.hexdigest()[:16]


def assemble_training_data(
    characters: list[Character],
    samples: list[SurfaceSamples],
    codes: torch.Tensor,
    *,
    is_human,
    prior_codes: torch.Tensor,
    motion_codes: torch.Tensor | None = None,
    mean_code: torch.Tensor | None = None,
    code_std: torch.Tensor | None = None,
    local: torch.Tensor | None = None,
    surface_pool: int | None = None,
    seed: int = 0,
    description: dict | None = None,
    skeleton: Skeleton = HUMAN,
) -> PoseTrainingData:
    """Pack characters, their surface samples and codes into :class:`PoseTrainingData`.

    Parameters
    ----------
    characters : C rigged rest characters, all on ``skeleton`` (the pose codes are its poses).
    samples : their surface samples (each keeps ``surface_pool`` of them, a subset drawn with
        ``seed``; all characters keep the same number).
    codes : (C, d) shape codes.
    is_human : (C,) bool.
    prior_codes, motion_codes : the pose-code pools.
    mean_code, code_std : (d,) statistics of the code table (default: of ``codes``).
    local : (C, Cl, R, R, R) local grids, or None.
    skeleton : the rig of the characters and of the pose codes (default: the human one).
    """
    if len(characters) != len(samples) or len(characters) != len(codes) or not characters:
        raise ValueError("need one sample set and one code per character, and at least one character")
    for c in characters:
        if c.skeleton.name != skeleton.name:
            raise ValueError(
                f"{c.name!r} is not on the {skeleton.name} skeleton: it cannot take {skeleton.name} pose codes"
            )
    rng = np.random.default_rng(seed)
    n_keep = min(len(s) for s in samples)
    if surface_pool is not None:
        n_keep = min(n_keep, int(surface_pool))
    verts, weights, corners, bary = [], [], [], []
    offset = 0
    for c, s in zip(characters, samples):
        keep = (
            np.sort(rng.choice(len(s), size=n_keep, replace=False)) if n_keep < len(s) else np.arange(n_keep)
        )
        corners.append(c.faces[s.face[keep]] + offset)
        bary.append(s.bary[keep])
        verts.append(c.vertices)
        weights.append(c.weights)
        offset += c.num_vertices
    if offset >= 2**31:
        raise ValueError("too many vertices for int32 corner indices")
    codes = torch.as_tensor(codes, dtype=torch.float32)
    motion = torch.zeros(0, prior_codes.shape[1]) if motion_codes is None else motion_codes
    return PoseTrainingData(
        names=[c.name for c in characters],
        is_human=torch.as_tensor(np.asarray(is_human, dtype=bool)),
        heights=torch.tensor([c.height for c in characters], dtype=torch.float32),
        joints=torch.as_tensor(np.stack([c.joints for c in characters])),
        vertices=torch.as_tensor(np.concatenate(verts)),
        weights=torch.as_tensor(np.concatenate(weights)),
        corners=torch.as_tensor(np.stack(corners).astype(np.int32)),
        bary=torch.as_tensor(np.stack(bary).astype(np.float32)),
        codes=codes,
        local=local,
        mean_code=codes.mean(0) if mean_code is None else torch.as_tensor(mean_code, dtype=torch.float32),
        code_std=codes.std(0) if code_std is None else torch.as_tensor(code_std, dtype=torch.float32),
        prior_codes=torch.as_tensor(prior_codes, dtype=torch.float32),
        motion_codes=torch.as_tensor(motion, dtype=torch.float32),
        description=dict(description or {}),
        skeleton=skeleton,
    )


@dataclass
class CodeTable:
    """Shape codes of a list of characters, from the shape module.

    Attributes
    ----------
    codes : (C, d) float32.
    local : (C, Cl, R, R, R) float32 local grids, or None (the shape module has none).
    source : per character ``"train"`` (its training code), ``"fit"`` or ``"mean"``.
    """

    codes: torch.Tensor
    local: torch.Tensor | None
    source: list[str]


def shape_codes(shape_model: ShapeAutoDecoder, shape_ckpt: dict, characters: list[Character],
                missing: str = "error", seed: int = 0, progress: bool = False) -> CodeTable:  # fmt: skip
    """The shape module's code of each character: its training code when the checkpoint has one
    for this name *and* this rest height (sets of different presets reuse names for different
    bodies), else as ``missing`` says (``"error"``, ``"mean"``, ``"fit"``).

    A training code's local grid is the stored one where the checkpoint kept it (the humans),
    else the mean grid; a fitted code comes with its fitted grid.
    """
    from tqdm.auto import tqdm

    names = shape_ckpt.get("names") or shape_model.names
    heights = shape_ckpt.get("heights")
    row = {n: i for i, n in enumerate(names)}
    n_local = 0 if shape_model.local_codes is None else shape_model.local_codes.weight.shape[0]
    codes, local, source, missing_names = [], [], [], []
    for c in tqdm(characters, desc="shape codes", disable=not progress, leave=False):
        i = row.get(c.name)
        if i is not None and heights is not None and abs(heights[i] - c.height) > 1e-4:
            i = None
        if i is not None:
            codes.append(shape_model.codes.weight[i].detach())
            local.append(shape_model.local(torch.tensor([i]))[0].detach() if i < n_local else None)
            source.append("train")
            continue
        missing_names.append(c.name)
        if missing == "error":
            continue
        if missing == "mean":
            codes.append(shape_model.mean_code())
            local.append(None)
            source.append("mean")
        else:
            from zptlib.fitting.shape_fit import fit_shape_code

            fit = fit_shape_code(shape_model, c, seed=seed)
            codes.append(fit.code)
            local.append(fit.local)
            source.append("fit")
    if missing == "error" and missing_names:
        raise ValueError(
            f"{len(missing_names)} characters have no training code in the shape checkpoint (e.g. "
            f"{missing_names[:3]}): re-train the shape module on these sets, or set missing_codes "
            "to 'fit' or 'mean'"
        )
    grids = None
    if shape_model.local_codes is not None:
        mean = shape_model.local_mean.detach()
        grids = torch.stack([mean if z is None else z for z in local])
    return CodeTable(torch.stack(codes).float(), grids, source)


def load_motion_poses(path: str | Path, skeleton: Skeleton) -> tuple[np.ndarray, dict]:
    """Training poses of a file for the motion pool: ``(poses (N, J, 3) float32, description)``.

    The file is an ``.npz`` with a ``poses`` array of axis-angle poses of ``skeleton`` (what
    the quadruped motion generator's ``--train-poses`` writes (``docs/quadrupeds.md``): procedural training gaits and
    sampled poses, kept away from the test clips by the generator); every pose must lie inside the
    skeleton's limits. The description names the file, the count and a SHA-256 of the array.
    """
    from zptlib.core import pose as zpose

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"no training poses at {path}: write them with the quadruped motion generator's "
            f"`--train-poses {path}` (docs/quadrupeds.md)"
        )
    with np.load(path) as z:
        if "poses" not in z.files:
            raise ValueError(f"{path} has no 'poses' array")
        poses = np.asarray(z["poses"], dtype=np.float32)
    if poses.ndim != 3 or poses.shape[1:] != (skeleton.num_joints, 3) or not len(poses):
        raise ValueError(f"{path}: poses must be (N, {skeleton.num_joints}, 3) with N > 0, got {poses.shape}")
    if not np.isfinite(poses).all():
        raise ValueError(f"{path}: poses contain NaN or infinite values")
    if not zpose.within_limits(poses, tol_deg=0.5, skel=skeleton).all():
        raise ValueError(f"{path}: some poses lie outside the {skeleton.name} joint limits")
    desc = {"file": path.name, "n": int(len(poses)),
            "sha256": hashlib.sha256(np.ascontiguousarray(poses).tobytes()).hexdigest()[:16]}  # fmt: skip
    return poses, desc


def pose_code_pools(
    prior: PosePrior, cfg: PoseTrainConfig, motion_frames: np.ndarray | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(prior_codes (Np, 32), motion_codes (Nm, 32))``: prior draws (seeded) and encoded motion frames."""
    g = torch.Generator().manual_seed(cfg.seed + 11)
    prior_codes = cfg.prior_temperature * torch.randn(cfg.n_prior_codes, prior.cfg.latent_dim, generator=g)
    if motion_frames is None or len(motion_frames) == 0:
        return prior_codes, torch.zeros(0, prior.cfg.latent_dim)
    frames = torch.as_tensor(np.asarray(motion_frames, dtype=np.float32))
    motion = torch.cat([prior.encode(frames[i : i + 4096]) for i in range(0, len(frames), 4096)])
    return prior_codes, motion


@dataclass
class TrainingInputs:
    """What :func:`train` needs besides the config: the data and the frozen modules."""

    data: PoseTrainingData
    pose_prior: PosePrior
    shape_model: ShapeAutoDecoder | None


def load_training_data(cfg: PoseTrainConfig, progress: bool = True) -> TrainingInputs:
    """Read the sets, the committed shape module and pose prior, and build the pools of ``cfg``."""
    from zptlib.io import datasets
    from zptlib.models.pose_prior import load_pose_prior
    from zptlib.models.shape import load_shape_model

    skel = cfg.skeleton
    prior = load_pose_prior(_repo_path(cfg.pose_prior_checkpoint))
    if prior.cfg.skeleton != skel.name:
        raise ValueError(
            f"{cfg.pose_prior_checkpoint} is a prior over the {prior.cfg.skeleton!r} skeleton, the run is "
            f"on {skel.name!r}"
        )
    shape_model, shape_ckpt = load_shape_model(_repo_path(cfg.shape_checkpoint))
    shape_skel = shape_ckpt["config"].get("train", {}).get("skeleton", HUMAN.name)
    if shape_skel != skel.name:
        raise ValueError(
            f"{cfg.shape_checkpoint} was trained on {shape_skel!r} characters, the run is on {skel.name!r}"
        )
    sets = list(POSE_SETS[cfg.pose_characters])
    chars, samples, is_human, hashes = [], [], [], {}
    for k, name in enumerate(sets):
        cs, smp, manifest = datasets.load_character_set(name, cfg.preset)
        if smp is None:
            raise ValueError(f"set {name!r} ({cfg.preset}) has no samples.npz")
        hashes[name] = datasets.manifest_hash(manifest)
        for i, c in enumerate(cs):
            if c.skeleton.name != skel.name:
                continue  # another kind of skeleton: these pose codes do not apply
            chars.append(c)
            samples.append(SurfaceSamples(smp["surface_face"][i].astype(np.int64), smp["surface_bary"][i]))
            is_human.append(k == 0)
    if not chars:
        raise ValueError(f"the sets {sets} ({cfg.preset}) hold no character on the {skel.name} skeleton")
    table = shape_codes(shape_model, shape_ckpt, chars, cfg.missing_codes, seed=cfg.seed, progress=progress)
    frames = None
    if cfg.n_motion_clips > 0:
        frames = datasets.load_train_motion_frames(cfg.preset, cfg.n_motion_clips)
        hashes["motions"] = datasets.manifest_hash(datasets.load_manifest("motions", cfg.preset))
    extra = None
    if cfg.motion_poses:
        more, extra = load_motion_poses(_repo_path(cfg.motion_poses), skel)
        frames = more if frames is None else np.concatenate([frames, more])
    prior_codes, motion_codes = pose_code_pools(prior, cfg, frames)
    all_codes = shape_model.codes.weight.detach()
    description = {
        "sets": sets,
        "manifest_hashes": hashes,
        "n_characters": len(chars),
        "n_humans": int(sum(is_human)),
        "code_sources": {s: table.source.count(s) for s in sorted(set(table.source))},
        "shape_checkpoint": cfg.shape_checkpoint,
        "shape_data_manifest_hash": shape_ckpt.get("data_manifest_hash"),
        "pose_prior_checkpoint": cfg.pose_prior_checkpoint,
        "n_prior_codes": int(len(prior_codes)),
        "n_motion_clips": cfg.n_motion_clips,
        "n_motion_frames": 0 if frames is None else int(len(frames)),
    }
    if extra is not None:  # only then: the human runs' description is unchanged
        description["motion_poses"] = extra
        description["skeleton"] = skel.name
    data = assemble_training_data(
        chars, samples, table.codes, is_human=is_human, prior_codes=prior_codes, motion_codes=motion_codes,
        mean_code=shape_model.mean_code(), code_std=all_codes.std(0),
        local=table.local if cfg.model.needs_shape_module else None,
        surface_pool=cfg.surface_pool, seed=cfg.seed, description=description, skeleton=skel,
    )  # fmt: skip
    return TrainingInputs(data, prior, shape_model if cfg.model.needs_shape_module else None)


# --------------------------------------------------------------------------------------------------
# Batches
# --------------------------------------------------------------------------------------------------


@dataclass
class PoseBatch:
    """One step's pairs: B (character, pose) pairs x N surface samples, normalised frame.

    Attributes
    ----------
    rows : (B,) int64 character rows.
    x : (B, N, 3) float32 rest points.
    dx : (B, N, 3) float32 exact offsets to the posed points.
    code : (B, d) float32 shape codes as ``M`` sees them (noise and dropout applied).
    pose_code : (B, 32) float32 pose codes.
    features : the shape module's reads at ``x`` (clean codes), or None.
    skin_weights : (B, N, J) float32 the samples' own skinning weights (the barycentric mix of their
        triangle's corners).
    part_labels : (B, N) int64 the samples' parts by their rigs (the part of largest summed
        skinning weight, as :meth:`zptlib.core.character.Character.part_labels`).
    """

    rows: torch.Tensor
    x: torch.Tensor
    dx: torch.Tensor
    code: torch.Tensor
    pose_code: torch.Tensor
    features: ShapeFeatures | None = None
    skin_weights: torch.Tensor | None = None
    part_labels: torch.Tensor | None = None


def sample_part_labels(skin_weights: torch.Tensor, skeleton: Skeleton = HUMAN) -> torch.Tensor:
    """``(B, N, J)`` skinning weights -> ``(B, N) int64`` part of the largest part-summed weight
    (the parts table of ``skeleton``)."""
    if skin_weights.shape[-1] != skeleton.num_joints:
        raise ValueError(
            f"{skin_weights.shape[-1]} skinning weights per sample for the {skeleton.num_joints} joints of "
            f"the {skeleton.name} skeleton"
        )
    j2p = torch.as_tensor(skeleton.joint_to_part)
    per_part = skin_weights.new_zeros(*skin_weights.shape[:-1], skeleton.num_parts)
    per_part.index_add_(-1, j2p, skin_weights)
    return per_part.argmax(-1)


def posed_samples(
    data: PoseTrainingData, rows: torch.Tensor, sample_index: torch.Tensor, rotmats: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Rest and posed positions (metres) of surface samples under LBS of their characters' rigs.

    Each sample is the barycentric mix of its triangle's corners; the corners are posed by LBS
    and mixed with the same coordinates, which is the sample's exact position on the posed mesh.

    Parameters
    ----------
    data : the pools.
    rows : (B,) int64 characters.
    sample_index : (B, N) int64 samples of each character's pool.
    rotmats : (B, J, 3, 3) local rotations of the poses.

    Returns
    -------
    rest (B, N, 3) and posed (B, N, 3) float32.
    """
    B, N = sample_index.shape
    corner = data.corners[rows[:, None], sample_index].long()  # (B, N, 3)
    b = data.bary[rows[:, None], sample_index]  # (B, N, 3)
    v = data.vertices[corner].reshape(B, 3 * N, 3)
    w = data.weights[corner].reshape(B, 3 * N, -1)
    joints = data.joints[rows]
    pos, rot = lbs.joint_chain(rotmats, joints, data.skeleton.parents)
    posed = lbs.blend(v, w, lbs.skinning_transforms_from_chain(pos, rot, joints))

    def mix(p: torch.Tensor) -> torch.Tensor:
        return (p.reshape(B, N, 3, 3) * b[..., None]).sum(-2)

    return mix(v), mix(posed)


def sample_weights(data: PoseTrainingData, rows: torch.Tensor, sample_index: torch.Tensor) -> torch.Tensor:
    """Skinning weights of surface samples, ``(B, N, J) float32``: the barycentric mix of their
    triangle's corner weights (rows sum to 1, like the corners')."""
    corner = data.corners[rows[:, None], sample_index].long()  # (B, N, 3)
    b = data.bary[rows[:, None], sample_index]  # (B, N, 3)
    return (data.weights[corner] * b[..., None]).sum(-2)


def _pick(pool: torch.Tensor, n: int, gen: torch.Generator) -> torch.Tensor:
    if n == 0:  # randint cannot draw from an empty pool, even nothing
        return pool[:0]
    return pool[torch.randint(len(pool), (n,), generator=gen)]


@torch.no_grad()
def draw_batch(
    data: PoseTrainingData,
    prior: PosePrior,
    cfg: PoseTrainConfig,
    gen: torch.Generator,
    *,
    shape_model: ShapeAutoDecoder | None = None,
    batch_size: int | None = None,
    pose_code: torch.Tensor | None = None,
    humans_only: bool = False,
    augment: bool = True,
) -> PoseBatch:
    """Draw one batch with ``gen`` (the only randomness: same generator state, same batch).

    ``pose_code`` (B, 32) replaces the draws from the pools (the validation batch's held-out
    codes); ``humans_only`` draws humans only; ``augment=False`` gives ``M`` the clean codes.
    """
    B = int(batch_size or cfg.batch_size)
    humans = torch.nonzero(data.is_human)[:, 0]
    others = torch.nonzero(~data.is_human)[:, 0]
    if humans_only or not len(others):
        rows = _pick(humans, B, gen)
    elif not len(humans):
        rows = _pick(others, B, gen)
    else:
        n_h = min(B, round(B * cfg.human_fraction))
        rows = torch.cat([_pick(humans, n_h, gen), _pick(others, B - n_h, gen)])
    if pose_code is None:
        n_m = round(B * cfg.motion_fraction) if len(data.motion_codes) else 0
        pose_code = torch.cat([_pick(data.prior_codes, B - n_m, gen), _pick(data.motion_codes, n_m, gen)])
    sample_index = torch.randint(data.corners.shape[1], (B, cfg.points), generator=gen)
    rest, posed = posed_samples(data, rows, sample_index, prior.decode_rotmats(pose_code))
    h = data.heights[rows][:, None, None]
    # The shape module's normalisation (x - (0, h/2, 0)) / h, with each row's own height.
    x = rest / h - rest.new_tensor([0.0, 0.5, 0.0])
    dx = (posed - rest) / h
    clean = data.codes[rows]
    code = clean
    if augment:
        code = clean + cfg.code_noise * data.code_std * torch.randn(clean.shape, generator=gen)
        drop = torch.rand(B, generator=gen) < cfg.code_dropout
        code = torch.where(drop[:, None], data.mean_code.expand_as(code), code)
    feats = None
    if shape_model is not None and cfg.model.needs_shape_module:
        local = None if data.local is None else data.local[rows]
        feats = shape_features(shape_model, x, clean, local, cfg.model)
    skin = sample_weights(data, rows, sample_index)
    return PoseBatch(rows, x, dx, code, pose_code, feats, skin, sample_part_labels(skin, data.skeleton))


# --------------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------------


def batch_losses(
    model: PoseDeformation, batch: PoseBatch, weight_supervision: float = 0.0, residual_penalty: float = 0.0
) -> dict[str, torch.Tensor]:
    """``"loss"`` (``L_D``, mean over points, plus ``weight_supervision * L_W`` when that is > 0;
    carries the gradient), ``"err_cm"`` and ``"rest_cm"`` (mean point error of the prediction and
    of doing nothing, cm of a 1 m tall character) and, with ``weight_supervision``, ``"weight_ce"``
    (``L_W``, see :class:`PoseTrainConfig`); with ``residual_penalty``, ``L + lambda_r L_r`` and
    ``"residual_cm"`` (mean residual, cm of a 1 m tall character)."""
    out = model.decompose(
        batch.x, batch.code, batch.pose_code, features=batch.features, labels=batch.part_labels
    )
    pred = out.offset
    with torch.no_grad():
        err = (pred - batch.dx).norm(dim=-1).mean() * 100.0
        rest = batch.dx.norm(dim=-1).mean() * 100.0
    losses = {"loss": deformation_loss(pred, batch.dx), "err_cm": err, "rest_cm": rest}
    if weight_supervision > 0:
        if out.weights is None or batch.skin_weights is None or out.weights.shape != batch.skin_weights.shape:
            raise ValueError(
                "weight supervision needs one blend weight per joint and the samples' skinning weights"
            )
        ce = -(batch.skin_weights * out.weights.clamp_min(1e-8).log()).sum(-1).mean()
        losses["loss"] = losses["loss"] + weight_supervision * ce
        losses["weight_ce"] = ce.detach()
    if residual_penalty > 0:
        if out.residual is None:
            raise ValueError("residual_penalty needs the 'parts' head")
        losses["loss"] = losses["loss"] + residual_penalty * (out.residual**2).sum(-1).mean()
        losses["residual_cm"] = out.residual.detach().norm(dim=-1).mean() * 100.0
    return losses


def _lr(cfg: PoseTrainConfig, step: int) -> float:
    frac = step / max(cfg.steps - 1, 1)
    return cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * frac))


def _check_resumable(stored: dict, cfg: PoseTrainConfig) -> None:
    now = asdict(cfg)
    # A field added after the run started reads as its default (the run trained without it).
    stored = {**asdict(PoseTrainConfig()), **stored}
    stored["model"] = {**asdict(PoseDeformConfig()), **stored["model"]}
    diff = sorted(
        k for k in set(stored) | set(now) if k not in RESUMABLE_CHANGES and stored.get(k) != now.get(k)
    )
    if diff:
        raise ValueError(f"cannot resume: the checkpoint was trained with other settings ({diff})")


def train(cfg: PoseTrainConfig, out: str | Path, *, inputs: TrainingInputs | None = None, command: str = "",
          resume: bool = False, stop_at: int | None = None, progress: bool = True) -> dict:  # fmt: skip
    """Train ``M`` with ``cfg`` and save it to ``out``; returns the last checkpoint dict.

    Parameters
    ----------
    cfg : the settings.
    out : checkpoint path (rewritten atomically every ``checkpoint_every`` steps).
    inputs : data and frozen modules (default: :func:`load_training_data` of ``cfg``).
    command : the command line, stored in the checkpoint.
    resume : continue from ``out`` if it holds an unfinished run of the same settings (model,
        optimizer, step, RNG state and history are restored; the batches continue the same stream).
    stop_at : stop (and save) once this many steps are done, as an interruption would.
    progress : show a tqdm bar.
    """
    from tqdm.auto import tqdm

    t0 = time.time()
    out = Path(out)
    if inputs is None:
        inputs = load_training_data(cfg, progress=progress)
    data, prior = inputs.data, inputs.pose_prior
    torch.manual_seed(cfg.seed)  # the initial weights
    model = PoseDeformation(cfg.model, prior if cfg.model.needs_pose_prior else None)
    opt = torch.optim.Adam(model.trainable_parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    # Validation: held-out pose codes (another seed), the training humans, clean codes. A
    # fixed batch, drawn before training from its own generator, so it never moves the stream.
    g_val = torch.Generator().manual_seed(cfg.seed + 99)
    val_codes = cfg.prior_temperature * torch.randn(cfg.val_pairs, prior.cfg.latent_dim, generator=g_val)
    val = draw_batch(data, prior, cfg, g_val, shape_model=inputs.shape_model, batch_size=cfg.val_pairs,
                     pose_code=val_codes, humans_only=True, augment=False)  # fmt: skip
    history: dict[str, list] = {"step": [], "loss": [], "err_cm": [], "rest_cm": [], "lr": [], "val": []}
    acc: dict[str, list[float]] = {}
    start, sessions, seconds_before = 0, [], 0.0
    if resume and out.exists():
        ck = ckpt_io.load_checkpoint(out, CHECKPOINT_KIND)
        _check_resumable(ck["config"], cfg)
        if ck["data_sha256"] != data.sha256:
            raise ValueError(
                f"cannot resume {out}: its training data differ (hash {ck['data_sha256']} != {data.sha256})"
            )
        model.load_state_dict(ck["state_dict"])
        opt.load_state_dict(ck["optimizer"])
        gen.set_state(ck["rng_state"])
        start, history, acc = ck["steps_done"], ck["history"], ck["partial_window"]
        sessions, seconds_before = ck["sessions"], ck["train_seconds"]
        if ck["complete"]:
            return ck

    def save(step: int, complete: bool) -> dict:
        model.eval()
        with torch.no_grad():
            v = {
                k: float(t)
                for k, t in batch_losses(model, val, cfg.weight_supervision, cfg.residual_penalty).items()
            }
        model.train()
        # The curve keeps the scheduled points only, so it does not depend on where a run was
        # interrupted.
        scheduled = step % cfg.checkpoint_every == 0 or complete
        if scheduled and (not history["val"] or history["val"][-1]["step"] != step):
            history["val"].append({"step": step, **v})
        seconds = time.time() - t0
        session = dict(start_step=start, end_step=step, seconds=round(seconds, 2), command=command)
        final = {k: history[k][-1] for k in ("loss", "err_cm", "rest_cm") if history[k]}
        final.update({f"val_{k}": x for k, x in v.items()})
        ck = ckpt_io.make_checkpoint(
            kind=CHECKPOINT_KIND, config=cfg, state_dict=model.state_dict(),
            data_manifest_hash=data.description.get("manifest_hashes", {}), command=command,
            final_losses=final, history=history,
            optimizer=opt.state_dict(), rng_state=gen.get_state(), steps_done=step, complete=complete,
            partial_window=acc, data=data.description, data_sha256=data.sha256, names=data.names,
            mean_code=data.mean_code.clone(),
            pose_prior_config=asdict(prior.cfg) if cfg.model.needs_pose_prior else None,
            train_seconds=round(seconds_before + seconds, 2),
            sessions=sessions + [session],
            threads=torch.get_num_threads(), torch_version=torch.__version__,
        )  # fmt: skip
        return ckpt_io.write_checkpoint(out, ck)

    model.train()
    end = cfg.steps if stop_at is None else min(cfg.steps, int(stop_at))
    bar = tqdm(range(start, end), desc="pose deform", initial=start, total=cfg.steps,
               disable=not progress, mininterval=5.0)  # fmt: skip
    done = start
    for step in bar:
        lr = _lr(cfg, step)
        for grp in opt.param_groups:
            grp["lr"] = lr
        batch = draw_batch(data, prior, cfg, gen, shape_model=inputs.shape_model)
        losses = batch_losses(model, batch, cfg.weight_supervision, cfg.residual_penalty)
        opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.trainable_parameters(), cfg.grad_clip)
        opt.step()
        for k, t in losses.items():
            acc.setdefault(k, []).append(float(t.detach()))
        done = step + 1
        if done % cfg.log_every == 0:
            history["step"].append(done)
            history["lr"].append(lr)
            for k, vals in acc.items():
                history.setdefault(k, []).append(float(np.mean(vals)))
            acc = {}
            bar.set_postfix(err_cm=f"{history['err_cm'][-1]:.2f}", rest_cm=f"{history['rest_cm'][-1]:.1f}",
                            refresh=False)  # fmt: skip
        if (time.time() - t0) / 60 > cfg.max_minutes and done < cfg.steps:
            print(f"[pose deform] wall-time guard: stopped after {done} steps; continue with --resume",
                  file=sys.stderr)  # fmt: skip
            return save(done, complete=False)
        if done % cfg.checkpoint_every == 0 and done < cfg.steps:
            save(done, complete=False)
    bar.close()
    if done < cfg.steps:  # stop_at
        return save(done, complete=False)
    if acc:  # the last, partial window
        history["step"].append(done)
        history["lr"].append(_lr(cfg, done - 1))
        for k, vals in acc.items():
            history.setdefault(k, []).append(float(np.mean(vals)))
        acc = {}
    return save(done, complete=True)


# --------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------


def default_out(cfg: PoseTrainConfig) -> Path:
    """``checkpoints/pose_deform[_quadruped][_all|_stylized][_fast].pt``."""
    name = (
        "pose_deform"
        + ("" if cfg.skeleton.name == HUMAN.name else f"_{cfg.skeleton.name}")
        + ("_all" if cfg.pose_characters == "all" else "")
        + ("_stylized" if cfg.pose_characters == "quadrupeds-all" else "")
        + ("_fast" if cfg.preset == "fast" else "")
    )
    return REPO_ROOT / "checkpoints" / f"{name}.pt"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(prog="python -m zptlib.train.train_pose", description=__doc__.split("\n")[0])
    p.add_argument("--preset", choices=PRESETS, default=None, help="default: $ZPT_PRESET, else fast")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="checkpoint (default checkpoints/pose_deform[_quadruped][_all][_fast].pt)",
    )
    p.add_argument(
        "--skeleton",
        choices=sorted(SKELETON_OVERRIDES),
        default=None,
        help="the rig: human (default) or quadruped (the quadrupeds set, its shape module, pose prior and "
        "training gaits)",
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the unfinished run in --out with its own settings"
    )
    p.add_argument(
        "--pose-characters",
        choices=POSE_CHARACTERS,
        default=None,
        help="humans (the paper), all (stylized-train too, posed by their rigs), quadrupeds "
        "(with --skeleton quadruped, the default there) or quadrupeds-all (quadruped-stylized too)",
    )
    p.add_argument(
        "--motion-poses",
        default=None,
        metavar="FILE.npz",
        help="training poses of the skeleton whose codes join the motion pool (quadruped default: "
        "data/quadruped_train_gaits.npz; '' for none)",
    )
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--points", type=int, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--missing-codes", choices=MISSING_CODES, default=None)
    p.add_argument("--n-motion-clips", type=int, default=None)
    p.add_argument("--head", choices=("parts", "mlp"), default=None)
    p.add_argument(
        "--part-source",
        choices=PART_SOURCES,
        default=None,
        help="labels: one-hot of the rig's parts (with --no-residual: the part-level baseline)",
    )
    p.add_argument("--no-residual", action="store_true", help="no residual MLP on the parts head")
    p.add_argument(
        "--shape-checkpoint",
        default=None,
        help="shape module whose codes M reads (default checkpoints/shape.pt; the 'w/o inv' ablation "
        "uses checkpoints/shape_wo_inv.pt)",
    )
    p.add_argument("--pose-input", choices=("code", "code+local", "code+global"), default=None)
    p.add_argument("--use-local", action="store_true", help="feed the shape module's local grid z(x)")
    p.add_argument("--use-embedding", action="store_true", help="feed the shape decoder's embedding e")
    p.add_argument(
        "--transforms",
        choices=tuple(TRANSFORMS),
        default=None,
        help="rigid transforms of the parts head: one per part (17, default) or per joint (21 human, "
        "24 quadruped)",
    )
    p.add_argument(
        "--residual-penalty",
        type=float,
        default=None,
        metavar="LAMBDA",
        help="weight of the penalty on the parts head's residual (0: off)",
    )
    p.add_argument(
        "--weight-supervision",
        type=float,
        default=None,
        metavar="LAMBDA",
        help="weight of the skinning-weight term L_W (needs --transforms joints; 0: off, the paper)",
    )
    p.add_argument("--max-minutes", type=float, default=None, help="wall-time guard of this session")
    p.add_argument("--stop-at", type=int, default=None, help="stop (and save) after this many steps")
    p.add_argument("--threads", type=int, default=1, help="torch threads (the machine is shared)")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    cfg = train_config(a.preset, a.skeleton or HUMAN.name)
    out = a.out
    train_flags = {"pose_characters": a.pose_characters, "motion_poses": a.motion_poses,
                   "steps": a.steps, "batch_size": a.batch_size,
                   "points": a.points, "seed": a.seed, "missing_codes": a.missing_codes,
                   "n_motion_clips": a.n_motion_clips, "weight_supervision": a.weight_supervision, "residual_penalty": a.residual_penalty,
                   "shape_checkpoint": a.shape_checkpoint}  # fmt: skip
    model_flags = {"head": a.head, "part_source": a.part_source, "pose_input": a.pose_input,
                   "use_local": a.use_local or None, "use_embedding": a.use_embedding or None,
                   "residual": False if a.no_residual else None,
                   "skeleton": a.skeleton,
                   "num_parts": None if a.transforms is None else transform_counts(a.skeleton or HUMAN.name)[a.transforms]}  # fmt: skip
    model = replace(cfg.model, **{k: v for k, v in model_flags.items() if v is not None})
    cfg = replace(cfg, model=model, **{k: v for k, v in train_flags.items() if v is not None})
    out = Path(out) if out is not None else default_out(cfg)
    if a.resume and out.exists():
        # The run's own settings, so a resumed command need not repeat them; flags that are
        # repeated must agree with them.
        stored = ckpt_io.config_from_dict(
            PoseTrainConfig, ckpt_io.load_checkpoint(out, CHECKPOINT_KIND)["config"]
        )
        clash = [k for k, v in train_flags.items() if v is not None and getattr(stored, k) != v]
        clash += [k for k, v in model_flags.items() if v is not None and getattr(stored.model, k) != v]
        if a.preset is not None and a.preset != stored.preset:
            clash.append("preset")
        if clash:
            p.error(f"--resume continues the run in {out} with its own settings; these flags differ: {clash}")
        cfg = stored
    if a.max_minutes is not None:
        cfg = replace(cfg, max_minutes=a.max_minutes)
    command = "python -m zptlib.train.train_pose " + " ".join(argv)
    ck = train(
        cfg, out, command=command.strip(), resume=a.resume, stop_at=a.stop_at, progress=not a.no_progress
    )
    state = "finished" if ck["complete"] else "stopped (continue with --resume)"
    print(f"[pose deform] {state} after {ck['steps_done']} steps, {ck['train_seconds']:.0f} s; wrote {out}")
    print("[pose deform] " + ", ".join(f"{k}={v:.4g}" for k, v in ck["final_losses"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
