"""The pools the pose deformation trainer draws its batches from (:mod:`zptlib.train.train_pose`).

:func:`load_training_data` reads a run's characters (their rigs and stored surface samples), their
shape codes (:func:`shape_codes`) and its pose codes (:func:`pose_code_pools`: prior draws and
encoded training motions, :func:`load_motion_poses`), and :func:`assemble_training_data` packs them
into :class:`PoseTrainingData`.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from zptlib import REPO_ROOT
from zptlib.core.character import Character
from zptlib.core.sampling import SurfaceSamples
from zptlib.core.skeleton import HUMAN, Skeleton
from zptlib.models.pose_prior import PosePrior
from zptlib.models.shape import ShapeAutoDecoder
from zptlib.train.pose_config import POSE_SETS, PoseTrainConfig


def _repo_path(p: str | Path) -> Path:
    p = Path(p)
    return p if p.is_absolute() else REPO_ROOT / p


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


@dataclass(frozen=True)
class PoolSettings:
    """How :func:`assemble_training_data` fills the pools besides the per-character arrays.

    Attributes
    ----------
    surface_pool : surface samples kept per character, the same number for every character (None: as
        many as the character with the fewest has); a character with more keeps a subset drawn with ``seed``.
    seed : seeds the subsets.
    mean_code, code_std : (d,) float32 mean and per-dimension std of the shape module's code table,
        which the code noise and dropout of the batches read (None: of the characters' own codes).
    """

    surface_pool: int | None = None
    seed: int = 0
    mean_code: torch.Tensor | None = None
    code_std: torch.Tensor | None = None


def assemble_training_data(
    characters: list[Character],
    samples: list[SurfaceSamples],
    codes: torch.Tensor,
    *,
    is_human,
    prior_codes: torch.Tensor,
    motion_codes: torch.Tensor | None = None,
    local: torch.Tensor | None = None,
    pools: PoolSettings = PoolSettings(),
    description: dict | None = None,
    skeleton: Skeleton = HUMAN,
) -> PoseTrainingData:
    """Pack characters, their surface samples and codes into :class:`PoseTrainingData`.

    Parameters
    ----------
    characters : C rigged rest characters, all on ``skeleton`` (the pose codes are its poses).
    samples : their surface samples (each keeps ``pools.surface_pool`` of them).
    codes : (C, d) shape codes.
    is_human : (C,) bool.
    prior_codes, motion_codes : (Np, 32) and (Nm, 32) the pose-code pools (``motion_codes`` None: empty).
    local : (C, Cl, R, R, R) local grids, or None.
    pools : the surface subset and the code statistics (default: all samples, statistics of ``codes``).
    description : JSON-serialisable provenance, stored as :attr:`PoseTrainingData.description`.
    skeleton : the rig of the characters and of the pose codes (default: the human one).
    """
    if len(characters) != len(samples) or len(characters) != len(codes) or not characters:
        raise ValueError("need one sample set and one code per character, and at least one character")
    for c in characters:
        if c.skeleton.name != skeleton.name:
            raise ValueError(
                f"{c.name!r} is not on the {skeleton.name} skeleton: it cannot take {skeleton.name} pose codes"
            )
    rng = np.random.default_rng(pools.seed)
    n_keep = min(len(s) for s in samples)
    if pools.surface_pool is not None:
        n_keep = min(n_keep, int(pools.surface_pool))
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
    mean_code = (
        codes.mean(0) if pools.mean_code is None else torch.as_tensor(pools.mean_code, dtype=torch.float32)
    )
    code_std = (
        codes.std(0) if pools.code_std is None else torch.as_tensor(pools.code_std, dtype=torch.float32)
    )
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
        mean_code=mean_code,
        code_std=code_std,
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
    """What :func:`zptlib.train.train_pose.train` needs besides the config: the data and the frozen
    modules (and the config they were built from, when :func:`load_training_data` built them)."""

    data: PoseTrainingData
    pose_prior: PosePrior
    shape_model: ShapeAutoDecoder | None
    config: PoseTrainConfig | None = None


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
    pools = PoolSettings(surface_pool=cfg.surface_pool, seed=cfg.seed, mean_code=shape_model.mean_code(),
                         code_std=all_codes.std(0))  # fmt: skip
    data = assemble_training_data(
        chars, samples, table.codes, is_human=is_human, prior_codes=prior_codes, motion_codes=motion_codes,
        local=table.local if cfg.model.needs_shape_module else None, pools=pools, description=description,
        skeleton=skel,
    )  # fmt: skip
    return TrainingInputs(data, prior, shape_model if cfg.model.needs_shape_module else None, cfg)
