"""The pose prior: a VAE with a 32-d latent over the 21 posed body bones (the kit's VPoser).

The paper conditions its pose deformation module on a pose code ``m in R^32`` from VPoser's
latent space and turns every test-motion frame into a code by fitting (optimise the code until
the body's joints match the target, plus a Chamfer term; supplementary, "Pose code extraction").
This module is that prior, trained on poses inside the joint limits instead of AMASS. The same
VAE runs over any :class:`~zptlib.core.skeleton.Skeleton` (``PosePriorConfig.skeleton``: the
quadruped's 24 joints for issue (H)); below, "21" is the human skeleton's joint count.

Representation
--------------
- Encoder input: the 6D continuous rotation representation (first two columns of each local
  rotation matrix, Zhou et al. CVPR 2019), ``21 x 6 = 126`` numbers. Unlike axis-angle it has no
  wrap-around at pi and no singularity, so near-identical poses get near-identical inputs.
- Decoder output: per joint, the three Euler angles of the joint's limit sequence
  (``skeleton.HUMAN.limits``), squashed into the limit box, ``a = lo + (hi - lo) sigmoid(y)``.
  6D is the usual decoder output because it is continuous over all of SO(3); here we never want
  all of SO(3), only the limit box, and every limit sequence keeps its middle angle inside
  (-90, 90) degrees, so on the box the Euler chart is continuous and one-to-one. This makes every
  decoded pose -- prior samples, interpolations, fitted codes -- lie inside the joint limits by
  construction instead of by a penalty that only holds on average.

Loss (a beta-VAE, Kingma & Welling 2014; VPoser's recipe with its KL weight made explicit)::

    L = E_q[ L_rec(decode(z), pose) ] + beta * KL(q(z | pose) || N(0, I))
    L_rec = mean_j ||J^_j - J_j||^2 + (r^2 / 3) mean_j ||R^_j - R_j||_F^2          [cm^2]

where ``J_j`` are the joint positions of the average human (:func:`zptlib.core.body.average_human`,
1.70 m) posed by forward kinematics and ``R_j`` the global bone rotations. The second term is the
mean squared displacement of three virtual markers at distance ``r`` from each joint along its
bone axes, so ``L_rec`` reads as a squared marker error in cm^2 and also constrains the leaf and
twist rotations that joint positions cannot see (head, wrists, feet, forearm twist). The KL is
summed over the 32 latent dimensions and averaged over the batch; ``beta`` is
``PosePriorConfig.kl_weight`` (in cm^2 per nat: with a Gaussian likelihood of std ``sigma`` per
marker coordinate, ``beta = 2 sigma^2`` times the number of coordinates averaged).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from zptlib import REPO_ROOT
from zptlib.core import lbs
from zptlib.io import checkpoint as ckpt_io
from zptlib.core.presets import train_overrides
from zptlib.core.skeleton import HUMAN, Skeleton
from zptlib.core.skeleton import get as get_skeleton

LATENT_DIM = 32
#: Where the committed checkpoint lives.
CHECKPOINT = REPO_ROOT / "checkpoints" / "pose_prior.pt"
#: The committed quadruped prior (issue (H); ``PosePriorConfig.skeleton == "quadruped"``).
QUADRUPED_CHECKPOINT = REPO_ROOT / "checkpoints" / "pose_prior_quadruped.pt"


# ---------------------------------------------------------------------------------------------
# Config
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PosePriorConfig:
    """Architecture, loss weights and training schedule of the pose prior.

    Attributes
    ----------
    latent_dim : size of the pose code (paper: VPoser's 32).
    hidden, n_layers : width and depth of the encoder and decoder MLPs.
    kl_weight : beta of the KL term, in cm^2 per nat (see the module docstring).
    kl_warmup : fraction of the steps over which beta ramps linearly from 0 (avoids early
        posterior collapse).
    marker_radius_cm : r of the rotation term of ``L_rec``.
    n_sampled_poses : training poses drawn by ``zptlib.core.pose.sample_poses``.
    n_motion_clips : training motion clips read from the built ``motions`` set
        (:func:`zptlib.io.datasets.load_train_motion_frames`; 0: none).
    steps, batch_size, lr, lr_final : Adam schedule (cosine from ``lr`` to ``lr_final``).
    seed : seed of the data, the initialisation and the batches.
    checkpoint_every : steps between periodic checkpoints.
    skeleton : name (:data:`zptlib.core.skeleton.SKELETONS`) of the rig the prior is over: its joints,
        parents and joint limits (``"human"``, the committed prior; ``"quadruped"`` for animals).
    """

    latent_dim: int = LATENT_DIM
    hidden: int = 512
    n_layers: int = 2
    kl_weight: float = 0.05
    kl_warmup: float = 0.1
    marker_radius_cm: float = 10.0
    n_sampled_poses: int = 100_000
    n_motion_clips: int = 400
    steps: int = 24_000
    batch_size: int = 256
    lr: float = 1e-3
    lr_final: float = 2e-5
    seed: int = 0
    checkpoint_every: int = 2_000
    skeleton: str = HUMAN.name

    def __post_init__(self):
        get_skeleton(self.skeleton)  # a clear error for an unknown skeleton


def config(preset: str | None = None) -> PosePriorConfig:
    """The :class:`PosePriorConfig` of a preset (default: the one in force; sizes in
    :data:`zptlib.core.presets.TRAIN_OVERRIDES`)."""
    return replace(PosePriorConfig(), **train_overrides("pose_prior", preset))


# ---------------------------------------------------------------------------------------------
# The model
# ---------------------------------------------------------------------------------------------


def _mlp(n_in: int, hidden: int, n_layers: int, n_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    d = n_in
    for _ in range(n_layers):
        layers += [nn.Linear(d, hidden), nn.LeakyReLU(0.2)]
        d = hidden
    layers.append(nn.Linear(d, n_out))
    return nn.Sequential(*layers)


def _check_pose(pose: torch.Tensor, skel: Skeleton) -> torch.Tensor:
    if pose.dim() == 2:
        pose = pose[None]
    if pose.dim() != 3 or pose.shape[1:] != (skel.num_joints, 3):
        raise ValueError(
            f"pose must be (B, {skel.num_joints}, 3) axis-angle ({skel.name} skeleton), got {tuple(pose.shape)}"
        )
    if not torch.isfinite(pose).all():
        raise ValueError("pose contains NaN or infinite values")
    return pose


def _as_float_tensor(x) -> tuple[torch.Tensor, bool]:
    """Tensor view of ``x`` and whether the caller gave numpy (so we hand numpy back)."""
    if isinstance(x, torch.Tensor):
        return x.float(), False
    return torch.as_tensor(np.asarray(x, dtype=np.float32)), True


@dataclass
class PoseSamples:
    """Draws from the prior.

    Attributes
    ----------
    codes : (n, latent_dim) float32 pose codes ``z ~ N(0, temperature^2 I)``.
    poses : (n, J, 3) float32 decoded axis-angle poses (J = 21 for the human skeleton).
    """

    codes: np.ndarray
    poses: np.ndarray


class PosePrior(nn.Module):
    """VAE over the J joint rotations of a skeleton (the human's 21 body bones) with a ``latent_dim``
    (32) code.

    Parameters
    ----------
    cfg : the architecture (``latent_dim``, ``hidden``, ``n_layers``) and ``skeleton``.
    rest_joints : (J, 3) rest joint positions of the avatar the losses and fits are measured on
        (``average_human().joints`` for the human prior); kept as a buffer so that decoding and
        fitting joint targets need no Anny.
    """

    def __init__(self, cfg: PosePriorConfig, rest_joints):
        super().__init__()
        self.cfg = cfg
        skel = self.skeleton = get_skeleton(cfg.skeleton)
        J = skel.num_joints
        rest = np.asarray(rest_joints, dtype=np.float32)
        if rest.shape != (J, 3):
            raise ValueError(f"rest_joints must be ({J}, 3) for the {skel.name} skeleton, got {rest.shape}")
        self.encoder = _mlp(J * 6, cfg.hidden, cfg.n_layers, 2 * cfg.latent_dim)
        self.decoder = _mlp(cfg.latent_dim, cfg.hidden, cfg.n_layers, J * 3)
        lo, hi = skel.limits_lo.astype(np.float32), skel.limits_hi.astype(np.float32)
        self.register_buffer("lo", torch.as_tensor(np.radians(lo)))
        self.register_buffer("hi", torch.as_tensor(np.radians(hi)))
        self.register_buffer("rest_joints", torch.as_tensor(rest))
        # Start the decoder at the relaxed posture (sigmoid^-1 of the neutral angle's position).
        neutral = skel.limits_neutral.astype(np.float32)
        u = np.clip((np.clip(neutral, lo, hi) - lo) / (hi - lo), 0.02, 0.98)
        with torch.no_grad():
            self.decoder[-1].bias.copy_(torch.as_tensor(np.log(u / (1 - u)).ravel(), dtype=torch.float32))
            self.decoder[-1].weight.mul_(0.1)

    # -- core maps (torch in, torch out, differentiable) --------------------------------------

    def encode_rotmats(self, rotmats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, J, 3, 3) local rotations -> posterior mean and log-variance, (B, d) each."""
        h = self.encoder(lbs.rotation_6d(rotmats).reshape(rotmats.shape[0], -1))
        mu, logvar = h.chunk(2, dim=-1)
        return mu, logvar.clamp(-12.0, 6.0)

    def decode_euler(self, code: torch.Tensor) -> torch.Tensor:
        """(B, d) codes -> (B, J, 3) Euler angles (radians) inside the limit box."""
        y = self.decoder(code).reshape(code.shape[0], self.skeleton.num_joints, 3)
        return self.lo + (self.hi - self.lo) * torch.sigmoid(y)

    def decode_rotmats(self, code: torch.Tensor) -> torch.Tensor:
        """(B, d) codes -> (B, J, 3, 3) local rotations (differentiable)."""
        return lbs.euler_to_matrix(self.decode_euler(code), self.skeleton)

    def forward(
        self, rotmats: torch.Tensor, eps: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One pass of the VAE (what :func:`vae_loss` differentiates; a module call, so that
        ``DistributedDataParallel`` can wrap it).

        Parameters
        ----------
        rotmats : (B, J, 3, 3) local rotations.
        eps : (B, d) standard normal draws of the reparameterisation.

        Returns
        -------
        mu, logvar (B, d) and the decoded local rotations (B, J, 3, 3) of ``mu + sigma eps``.
        """
        mu, logvar = self.encode_rotmats(rotmats)
        z = mu + torch.exp(0.5 * logvar) * eps
        return mu, logvar, self.decode_rotmats(z)

    def fk(self, rotmats: torch.Tensor, transl: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """Joint positions (B, J, 3) metres and global rotations (B, J, 3, 3) of the avatar."""
        return lbs.joint_chain(rotmats, self.rest_joints, self.skeleton.parents, transl)

    # -- user API (numpy or torch, axis-angle poses) -------------------------------------------

    def encode(self, pose):
        """Pose code of a pose: the posterior mean (deterministic).

        Parameters
        ----------
        pose : (B, J, 3) or (J, 3) axis-angle, numpy or torch.

        Returns
        -------
        (B, latent_dim) float32 codes, numpy if ``pose`` was numpy.
        """
        p, was_np = _as_float_tensor(pose)
        p = _check_pose(p, self.skeleton)
        with torch.no_grad():
            mu, _ = self.encode_rotmats(lbs.axis_angle_to_matrix(p))
        return mu.numpy() if was_np else mu

    def decode(self, code):
        """Pose of a code.

        Parameters
        ----------
        code : (B, latent_dim) or (latent_dim,), numpy or torch.

        Returns
        -------
        (B, J, 3) float32 axis-angle poses inside the joint limits, numpy if ``code`` was numpy.
        """
        c, was_np = _as_float_tensor(code)
        c = self._check_code(c)
        with torch.no_grad():
            aa = lbs.matrix_to_axis_angle(self.decode_rotmats(c))
        return aa.numpy() if was_np else aa

    def sample(self, n: int, seed: int, temperature: float = 1.0) -> PoseSamples:
        """Draw ``n`` codes from ``N(0, temperature^2 I)`` and decode them; same seed, same samples.

        Returns
        -------
        :class:`PoseSamples` with ``codes (n, d)`` and ``poses (n, J, 3)`` float32 numpy.
        """
        if int(n) != n or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        if not (np.isfinite(temperature) and temperature >= 0):
            raise ValueError(f"temperature must be finite and >= 0, got {temperature!r}")
        g = torch.Generator().manual_seed(int(seed))
        z = temperature * torch.randn(int(n), self.cfg.latent_dim, generator=g)
        return PoseSamples(codes=z.numpy(), poses=self.decode(z).numpy())

    def _check_code(self, c: torch.Tensor) -> torch.Tensor:
        if c.dim() == 1:
            c = c[None]
        if c.dim() != 2 or c.shape[1] != self.cfg.latent_dim:
            raise ValueError(f"code must be (B, {self.cfg.latent_dim}), got {tuple(c.shape)}")
        if not torch.isfinite(c).all():
            raise ValueError("code contains NaN or infinite values")
        return c


# ---------------------------------------------------------------------------------------------
# Losses
# ---------------------------------------------------------------------------------------------


@dataclass
class PriorLosses:
    """Terms of the VAE loss of one batch (scalars; ``total`` carries the gradient)."""

    total: torch.Tensor
    rec: torch.Tensor
    kl: torch.Tensor
    mpjpe_cm: torch.Tensor


def marker_loss(
    pred: tuple[torch.Tensor, torch.Tensor], target: tuple[torch.Tensor, torch.Tensor], radius_cm: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Squared virtual-marker error of posed skeletons (the ``L_rec`` of the module docstring).

    ``L_rec = mean_j ||J^_j - J_j||^2 + (r^2 / 3) mean_j ||R^_j - R_j||_F^2`` in cm^2.

    Parameters
    ----------
    pred, target : (joint positions (B, J, 3) metres, global rotations (B, J, 3, 3)).
    radius_cm : r.

    Returns
    -------
    (L_rec, MPJPE in cm), both scalars.
    """
    d = (pred[0] - target[0]) * 100.0
    sq = (d * d).sum(-1)
    rot = ((pred[1] - target[1]) ** 2).sum((-1, -2))
    return sq.mean() + (radius_cm**2 / 3.0) * rot.mean(), sq.clamp_min(1e-12).sqrt().mean()


def vae_loss(
    model: PosePrior, rotmats: torch.Tensor, kl_weight: float, generator=None, net=None
) -> PriorLosses:
    """beta-VAE loss of a batch of local rotations (B, J, 3, 3).

    ``L = L_rec(decode(mu + sigma eps), pose) + beta KL(N(mu, sigma^2) || N(0, I))`` with
    ``KL = mean_b sum_d 0.5 (mu^2 + sigma^2 - 1 - log sigma^2)``. The paper takes the prior from
    VPoser and has no equation for it; this is the standard VAE objective (Kingma & Welling 2014).

    ``net`` is what runs the forward pass: the model itself, or the model wrapped in
    ``DistributedDataParallel`` (which then averages the gradients over the ranks).
    """
    eps = torch.randn((rotmats.shape[0], model.cfg.latent_dim), generator=generator).to(rotmats.device)
    mu, logvar, rot_hat = (net or model)(rotmats, eps)
    pred = model.fk(rot_hat)
    with torch.no_grad():
        target = model.fk(rotmats)
    rec, mpjpe = marker_loss(pred, target, model.cfg.marker_radius_cm)
    kl = 0.5 * (mu * mu + logvar.exp() - 1.0 - logvar).sum(-1).mean()
    return PriorLosses(total=rec + kl_weight * kl, rec=rec, kl=kl, mpjpe_cm=mpjpe)


# ---------------------------------------------------------------------------------------------
# Checkpoint
# ---------------------------------------------------------------------------------------------


def save_checkpoint(model: PosePrior, path: Path, **entries) -> None:
    """Write the prior with :func:`zptlib.io.checkpoint.save_checkpoint` (atomic; its config inside)."""
    ckpt_io.save_checkpoint(
        path, kind="pose_prior", config=model.cfg, state_dict=model.state_dict(), **entries
    )


def load_checkpoint(path: Path | str | None = None) -> dict:
    """The raw checkpoint dict (config, state_dict, final_losses, command, ...)."""
    return ckpt_io.load_checkpoint(
        path if path is not None else CHECKPOINT,
        "pose_prior",
        hint="train one with `python -m zptlib.train.train_pose_prior`",
    )


@functools.lru_cache(maxsize=4)
def _load_cached(path: str) -> PosePrior:
    ck = load_checkpoint(path)
    model = PosePrior(
        ckpt_io.config_from_dict(PosePriorConfig, ck["config"]), ck["state_dict"]["rest_joints"].numpy()
    )
    model.load_state_dict(ck["state_dict"])
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def load_pose_prior(path: Path | str | None = None) -> PosePrior:
    """The trained prior (eval mode, frozen), cached per path."""
    return _load_cached(str(Path(path) if path is not None else CHECKPOINT))
