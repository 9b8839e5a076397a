"""The pose prior: a VAE with a 32-d latent over the 21 posed body bones (the kit's VPoser).

The paper conditions its pose deformation module on a pose code ``m in R^32`` from VPoser's
latent space and turns every test-motion frame into a code by fitting (optimise the code until
the body's joints match the target, plus a Chamfer term; supplementary, "Pose code extraction").
This module is that prior, trained on poses inside the joint limits instead of AMASS.

Representation
--------------
- Encoder input: the 6D continuous rotation representation (first two columns of each local
  rotation matrix, Zhou et al. CVPR 2019), ``21 x 6 = 126`` numbers. Unlike axis-angle it has no
  wrap-around at pi and no singularity, so near-identical poses get near-identical inputs.
- Decoder output: per joint, the three Euler angles of the joint's limit sequence
  (``skeleton.JOINT_LIMITS``), squashed into the limit box, ``a = lo + (hi - lo) sigmoid(y)``.
  6D is the usual decoder output because it is continuous over all of SO(3); here we never want
  all of SO(3), only the limit box, and every limit sequence keeps its middle angle inside
  (-90, 90) degrees, so on the box the Euler chart is continuous and one-to-one. This makes every
  decoded pose -- prior samples, interpolations, fitted codes -- lie inside the joint limits by
  construction instead of by a penalty that only holds on average.

Loss (a beta-VAE, Kingma & Welling 2014; VPoser's recipe with its KL weight made explicit)::

    L = E_q[ L_rec(decode(z), pose) ] + beta * KL(q(z | pose) || N(0, I))
    L_rec = mean_j ||J^_j - J_j||^2 + (r^2 / 3) mean_j ||R^_j - R_j||_F^2          [cm^2]

where ``J_j`` are the joint positions of the average human (``data_gen.anny_body.average_human``,
1.70 m) posed by forward kinematics and ``R_j`` the global bone rotations. The second term is the
mean squared displacement of three virtual markers at distance ``r`` from each joint along its
bone axes, so ``L_rec`` reads as a squared marker error in cm^2 and also constrains the leaf and
twist rotations that joint positions cannot see (head, wrists, feet, forearm twist). The KL is
summed over the 32 latent dimensions and averaged over the batch; ``beta`` is
``PosePriorConfig.kl_weight`` (in cm^2 per nat: with a Gaussian likelihood of std ``sigma`` per
marker coordinate, ``beta = 2 sigma^2`` times the number of coordinates averaged).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from zptlib import REPO_ROOT, lbs, skeleton

LATENT_DIM = 32
#: Where the committed checkpoint lives.
CHECKPOINT = REPO_ROOT / "checkpoints" / "pose_prior.pt"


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
    n_sampled_poses : training poses drawn by ``zptlib.pose.sample_poses``.
    n_motion_clips : training motion clips of ``data_gen.motions.train_motion_frames``
        (0 or the module missing: none).
    steps, batch_size, lr, lr_final : Adam schedule (cosine from ``lr`` to ``lr_final``).
    seed : seed of the data, the initialisation and the batches.
    checkpoint_every : steps between periodic checkpoints.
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


CONFIGS: dict[str, PosePriorConfig] = {
    "fast": PosePriorConfig(n_sampled_poses=20_000, n_motion_clips=50, steps=3_000, checkpoint_every=1_000),
    "full": PosePriorConfig(),
}


def config(preset: str | None = None) -> PosePriorConfig:
    """The :class:`PosePriorConfig` of a preset (default: the one in force)."""
    from zptlib.presets import preset_name

    return CONFIGS[preset_name(preset)]


# ---------------------------------------------------------------------------------------------
# Rotation helpers (pure torch)
# ---------------------------------------------------------------------------------------------

_LO = np.array([lim.lo for lim in skeleton.JOINT_LIMITS], dtype=np.float32)
_HI = np.array([lim.hi for lim in skeleton.JOINT_LIMITS], dtype=np.float32)
_NEUTRAL = np.array([lim.neutral for lim in skeleton.JOINT_LIMITS], dtype=np.float32)
_SEQ = tuple(lim.seq for lim in skeleton.JOINT_LIMITS)
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _skew(axes: np.ndarray) -> np.ndarray:
    """(J, 3) unit axes -> (J, 3, 3) cross-product matrices."""
    x, y, z = axes.T
    o = np.zeros_like(x)
    return np.stack([o, -z, y, z, o, -x, -y, x, o], axis=-1).reshape(-1, 3, 3)


# Per joint and Euler position k, the unit axis of that elementary rotation, as the cross-product
# matrix K and K^2 (Rodrigues: R = I + sin(a) K + (1 - cos(a)) K^2): all 21 joints in one batched op.
_EULER_K = np.stack([_skew(np.eye(3)[[_AXIS[s[k]] for s in _SEQ]]) for k in range(3)]).astype(np.float32)
_EULER_K2 = np.einsum("kjab,kjbc->kjac", _EULER_K, _EULER_K)


def euler_to_matrix(euler_rad: torch.Tensor) -> torch.Tensor:
    """Per-joint intrinsic Euler angles (each joint in its limit sequence) to rotation matrices.

    Parameters
    ----------
    euler_rad : (B, J, 3) radians, in the order of ``JOINT_LIMITS[j].seq``.

    Returns
    -------
    (B, J, 3, 3) local rotations ``R = R_a0(e0) R_a1(e1) R_a2(e2)`` (intrinsic, as scipy's
    upper-case sequences).
    """
    K = torch.as_tensor(_EULER_K, dtype=euler_rad.dtype)
    K2 = torch.as_tensor(_EULER_K2, dtype=euler_rad.dtype)
    eye = torch.eye(3, dtype=euler_rad.dtype)
    R = None
    for k in range(3):
        a = euler_rad[..., k, None, None]
        Rk = eye + torch.sin(a) * K[k] + (1 - torch.cos(a)) * K2[k]
        R = Rk if R is None else R @ Rk
    return R


def fk_joints_rotations(
    rotmats: torch.Tensor, joints: torch.Tensor, transl: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Forward kinematics as positions and global rotations, the lean form of
    :func:`zptlib.lbs.forward_kinematics` (same numbers, about a third of its backward cost).

    Parameters
    ----------
    rotmats : (B, J, 3, 3) local rotations.
    joints : (J, 3) rest joint positions.
    transl : optional (B, 3) root translation.

    Returns
    -------
    positions (B, J, 3) and global rotations (B, J, 3, 3).
    """
    parents = skeleton.PARENTS
    off = joints[1:] - joints[parents[1:]]
    p0 = joints[0].expand(rotmats.shape[0], 3)
    if transl is not None:
        p0 = p0 + transl
    Rg, pg = [rotmats[:, 0]], [p0]
    for j in range(1, rotmats.shape[1]):
        Rp = Rg[parents[j]]
        Rg.append(Rp @ rotmats[:, j])
        pg.append(pg[parents[j]] + (Rp @ off[j - 1, :, None])[..., 0])
    return torch.stack(pg, 1), torch.stack(Rg, 1)


def matrix_to_axis_angle(R: torch.Tensor) -> torch.Tensor:
    """Rotation matrices to axis-angle, robust for angles up to pi.

    Parameters
    ----------
    R : (..., 3, 3) rotation matrices.

    Returns
    -------
    (..., 3) axis-angle (radians).
    """
    from scipy.spatial.transform import Rotation

    # Only used on outputs (the losses work on matrices), so scipy's robust conversion is fine.
    flat = R.detach().reshape(-1, 3, 3).cpu().double().numpy()
    aa = Rotation.from_matrix(flat).as_rotvec().reshape(R.shape[:-2] + (3,))
    return torch.as_tensor(aa, dtype=R.dtype)


def rotation_6d(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6): the first two columns (Zhou et al. 2019's continuous 6D)."""
    return torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)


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


def _check_pose(pose: torch.Tensor) -> torch.Tensor:
    if pose.dim() == 2:
        pose = pose[None]
    if pose.dim() != 3 or pose.shape[1:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(f"pose must be (B, {skeleton.NUM_JOINTS}, 3) axis-angle, got {tuple(pose.shape)}")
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
    poses : (n, 21, 3) float32 decoded axis-angle poses.
    """

    codes: np.ndarray
    poses: np.ndarray


class PosePrior(nn.Module):
    """VAE over the 21 body-bone rotations with a ``latent_dim`` (32) code.

    Parameters
    ----------
    cfg : the architecture (``latent_dim``, ``hidden``, ``n_layers``).
    rest_joints : (21, 3) rest joint positions of the avatar the losses and fits are measured on
        (``average_human().joints``); kept as a buffer so that decoding and fitting joint targets
        need no Anny.
    """

    def __init__(self, cfg: PosePriorConfig, rest_joints):
        super().__init__()
        self.cfg = cfg
        J = skeleton.NUM_JOINTS
        self.encoder = _mlp(J * 6, cfg.hidden, cfg.n_layers, 2 * cfg.latent_dim)
        self.decoder = _mlp(cfg.latent_dim, cfg.hidden, cfg.n_layers, J * 3)
        self.register_buffer("lo", torch.as_tensor(np.radians(_LO)))
        self.register_buffer("hi", torch.as_tensor(np.radians(_HI)))
        self.register_buffer("rest_joints", torch.as_tensor(np.asarray(rest_joints, dtype=np.float32)))
        # Start the decoder at the relaxed posture (sigmoid^-1 of the neutral angle's position).
        u = np.clip((np.clip(_NEUTRAL, _LO, _HI) - _LO) / (_HI - _LO), 0.02, 0.98)
        with torch.no_grad():
            self.decoder[-1].bias.copy_(torch.as_tensor(np.log(u / (1 - u)).ravel(), dtype=torch.float32))
            self.decoder[-1].weight.mul_(0.1)

    # -- core maps (torch in, torch out, differentiable) --------------------------------------

    def encode_rotmats(self, rotmats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 21, 3, 3) local rotations -> posterior mean and log-variance, (B, d) each."""
        h = self.encoder(rotation_6d(rotmats).reshape(rotmats.shape[0], -1))
        mu, logvar = h.chunk(2, dim=-1)
        return mu, logvar.clamp(-12.0, 6.0)

    def decode_euler(self, code: torch.Tensor) -> torch.Tensor:
        """(B, d) codes -> (B, 21, 3) Euler angles (radians) inside the limit box."""
        y = self.decoder(code).reshape(code.shape[0], skeleton.NUM_JOINTS, 3)
        return self.lo + (self.hi - self.lo) * torch.sigmoid(y)

    def decode_rotmats(self, code: torch.Tensor) -> torch.Tensor:
        """(B, d) codes -> (B, 21, 3, 3) local rotations (differentiable)."""
        return euler_to_matrix(self.decode_euler(code))

    def fk(self, rotmats: torch.Tensor, transl: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """Joint positions (B, 21, 3) metres and global rotations (B, 21, 3, 3) of the avatar."""
        return fk_joints_rotations(rotmats, self.rest_joints, transl)

    # -- user API (numpy or torch, axis-angle poses) -------------------------------------------

    def encode(self, pose):
        """Pose code of a pose: the posterior mean (deterministic).

        Parameters
        ----------
        pose : (B, 21, 3) or (21, 3) axis-angle, numpy or torch.

        Returns
        -------
        (B, latent_dim) float32 codes, numpy if ``pose`` was numpy.
        """
        p, was_np = _as_float_tensor(pose)
        p = _check_pose(p)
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
        (B, 21, 3) float32 axis-angle poses inside the joint limits, numpy if ``code`` was numpy.
        """
        c, was_np = _as_float_tensor(code)
        c = self._check_code(c)
        with torch.no_grad():
            aa = matrix_to_axis_angle(self.decode_rotmats(c))
        return aa.numpy() if was_np else aa

    def sample(self, n: int, seed: int, temperature: float = 1.0) -> PoseSamples:
        """Draw ``n`` codes from ``N(0, temperature^2 I)`` and decode them; same seed, same samples.

        Returns
        -------
        :class:`PoseSamples` with ``codes (n, d)`` and ``poses (n, 21, 3)`` float32 numpy.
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


def marker_loss(pred: tuple[torch.Tensor, torch.Tensor], target: tuple[torch.Tensor, torch.Tensor],
                radius_cm: float) -> tuple[torch.Tensor, torch.Tensor]:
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


def vae_loss(model: PosePrior, rotmats: torch.Tensor, kl_weight: float, generator=None) -> PriorLosses:
    """beta-VAE loss of a batch of local rotations (B, 21, 3, 3).

    ``L = L_rec(decode(mu + sigma eps), pose) + beta KL(N(mu, sigma^2) || N(0, I))`` with
    ``KL = mean_b sum_d 0.5 (mu^2 + sigma^2 - 1 - log sigma^2)``. The paper takes the prior from
    VPoser and has no equation for it; this is the standard VAE objective (Kingma & Welling 2014).
    """
    mu, logvar = model.encode_rotmats(rotmats)
    eps = torch.randn(mu.shape, generator=generator)
    z = mu + torch.exp(0.5 * logvar) * eps
    pred = model.fk(model.decode_rotmats(z))
    with torch.no_grad():
        target = model.fk(rotmats)
    rec, mpjpe = marker_loss(pred, target, model.cfg.marker_radius_cm)
    kl = 0.5 * (mu * mu + logvar.exp() - 1.0 - logvar).sum(-1).mean()
    return PriorLosses(total=rec + kl_weight * kl, rec=rec, kl=kl, mpjpe_cm=mpjpe)


# ---------------------------------------------------------------------------------------------
# Checkpoint
# ---------------------------------------------------------------------------------------------


def save_checkpoint(model: PosePrior, path: Path, **extra) -> None:
    """Write ``{config, state_dict, ...extra}`` atomically (a periodic save never leaves a torn file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"config": asdict(model.cfg), "state_dict": model.state_dict(), **extra}, tmp)
    tmp.replace(path)


def load_checkpoint(path: Path | str | None = None) -> dict:
    """The raw checkpoint dict (config, state_dict, final_losses, command, ...)."""
    path = Path(path) if path is not None else CHECKPOINT
    if not path.exists():
        raise FileNotFoundError(
            f"no pose prior checkpoint at {path}; train one with `python -m zptlib.train_pose_prior`"
        )
    return torch.load(path, map_location="cpu", weights_only=False)


@functools.lru_cache(maxsize=4)
def _load_cached(path: str) -> PosePrior:
    ck = load_checkpoint(path)
    model = PosePrior(PosePriorConfig(**ck["config"]), ck["state_dict"]["rest_joints"].numpy())
    model.load_state_dict(ck["state_dict"])
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def load_pose_prior(path: Path | str | None = None) -> PosePrior:
    """The trained prior (eval mode, frozen), cached per path."""
    return _load_cached(str(Path(path) if path is not None else CHECKPOINT))


# ---------------------------------------------------------------------------------------------
# Pose-code fitting
# ---------------------------------------------------------------------------------------------


@dataclass
class PoseFit:
    """Result of :func:`fit_pose_code`.

    Attributes
    ----------
    codes : (B, latent_dim) float32 fitted pose codes.
    poses : (B, 21, 3) float32 decoded axis-angle poses.
    transl : (B, 3) float32 root translations.
    joint_error : (B,) float32 mean per-joint position error, metres.
    vertex_error : (B,) float32 mean per-vertex error, metres (NaN when no vertex target).
    iterations : optimiser steps taken.
    """

    codes: np.ndarray
    poses: np.ndarray
    transl: np.ndarray
    joint_error: np.ndarray
    vertex_error: np.ndarray
    iterations: int

    @property
    def mpjpe_cm(self) -> float:
        """Mean per-joint error over all frames, centimetres."""
        return float(self.joint_error.mean() * 100)

    @property
    def mpve_cm(self) -> float:
        """Mean per-vertex error over all frames, centimetres (NaN without a vertex target)."""
        return float(self.vertex_error.mean() * 100)


def _kabsch(P: np.ndarray, Q: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Best rotations ``R`` with ``R p ~ q``: P, Q (B, N, 3) centred, optional (N,) weights -> (B, 3, 3)."""
    if w is not None:
        P = P * w[None, :, None]
    H = np.einsum("bni,bnj->bij", P, Q)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", U, Vt)))
    D = np.zeros_like(H)
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    return np.einsum("bji,bjk,bkl->bil", Vt, D, np.transpose(U, (0, 2, 1)))


def initial_pose(
    target_joints: np.ndarray, rest_joints: np.ndarray, target_vertices=None, avatar=None
) -> np.ndarray:
    """A quick geometric guess of the pose from target geometry, used to warm start the fit.

    With a posed mesh of the avatar, the bones' global rotations come from inverting LBS
    (:func:`lbs_transforms_from_vertices`; exact for LBS targets). With joints only, a bone's
    global rotation is the Kabsch rotation of its children's offsets (for a single child the
    shortest swing from the parent's frame: no twist; leaves keep their parent's rotation), which
    reproduces the target joints exactly.

    Parameters
    ----------
    target_joints : (B, 21, 3) posed joint positions.
    rest_joints : (21, 3) rest joint positions of the avatar.
    target_vertices : optional (B, V, 3) posed vertices of ``avatar``.
    avatar : the Character whose posed mesh ``target_vertices`` is.

    Returns
    -------
    (B, 21, 3) float32 axis-angle local rotations.
    """
    return _global_to_local(_global_rotations(target_joints, rest_joints, target_vertices, avatar))


def _global_rotations(target_joints, rest_joints, target_vertices=None, avatar=None) -> np.ndarray:
    """(B, J, 3, 3) float64 global bone rotations guessed from geometry (see :func:`initial_pose`)."""
    from scipy.spatial.transform import Rotation

    B, J = target_joints.shape[:2]
    if target_vertices is not None:
        return _nearest_rotation(lbs_transforms_from_vertices(target_vertices, avatar)[..., :3])
    Rg = np.tile(np.eye(3), (B, J, 1, 1))
    children = [np.flatnonzero(skeleton.PARENTS == j) for j in range(J)]
    for j in range(J):
        P = Q = None
        if len(children[j]):
            c = children[j]
            P = np.broadcast_to(rest_joints[c] - rest_joints[j], (B, len(c), 3))
            Q = target_joints[:, c] - target_joints[:, j : j + 1]
            if len(c) == 1:
                # One direction fixes the swing only: the shortest rotation from the direction the
                # parent's rotation gives the bone to the target direction (twist inherited).
                b = Q[:, 0] / np.maximum(np.linalg.norm(Q[:, 0], axis=-1, keepdims=True), 1e-9)
                Rp = Rg[:, skeleton.PARENTS[j]] if j > 0 else np.tile(np.eye(3), (B, 1, 1))
                a_p = np.einsum("bij,bj->bi", Rp, P[:, 0])
                a_p /= np.linalg.norm(a_p, axis=-1, keepdims=True)
                axis = np.cross(a_p, b)
                s = np.linalg.norm(axis, axis=-1, keepdims=True)
                ang = np.arctan2(s, (a_p * b).sum(-1, keepdims=True))
                rv = axis / np.maximum(s, 1e-12) * ang
                Rg[:, j] = Rotation.from_rotvec(rv).as_matrix() @ Rp
                continue
        if P is not None:
            Rg[:, j] = _kabsch(np.asarray(P, dtype=np.float64), np.asarray(Q, dtype=np.float64))
        elif j > 0:
            Rg[:, j] = Rg[:, skeleton.PARENTS[j]]
    return Rg


def _global_to_local(Rg: np.ndarray) -> np.ndarray:
    """(B, J, 3, 3) global bone rotations -> (B, J, 3) axis-angle local rotations."""
    from scipy.spatial.transform import Rotation

    local = Rg.copy()
    for j in range(1, Rg.shape[1]):
        local[:, j] = np.transpose(Rg[:, skeleton.PARENTS[j]], (0, 2, 1)) @ Rg[:, j]
    aa = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_rotvec()
    return aa.reshape(Rg.shape[:2] + (3,)).astype(np.float32)


@contextlib.contextmanager
def _single_thread():
    """Run torch on one thread inside the block: the fit is hundreds of small batched ops, where
    intra-op threads only add synchronisation (measured 6x slower with 2 threads on a busy CPU)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(n)


@functools.lru_cache(maxsize=1)
def _average_human():
    from data_gen.anny_body import average_human

    return average_human()


def _check_points(x, name: str, n: int | None) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3 or x.shape[-1] != 3 or (n is not None and x.shape[1] != n):
        want = f"(B, {n if n is not None else 'N'}, 3)"
        raise ValueError(f"{name} must be {want}, got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return x


def fit_pose_code(
    target_joints=None,
    target_vertices=None,
    *,
    model: PosePrior | None = None,
    avatar=None,
    iterations: int = 100,
    lr: float = 0.05,
    marker_radius: float = 0.1,
    vertex_weight: float = 1.0,
    n_vertex_samples: int = 256,
    code_weight: float = 1e-4,
    restarts: int = 1,
    seed: int = 0,
    progress: bool = False,
) -> PoseFit:
    """Fit pose codes so that the avatar posed by ``decode(code)`` matches target geometry.

    The paper's fitting (supplementary, "Pose code extraction": joints L2 plus a Chamfer term,
    optimised in the prior's latent space) with known correspondences -- the target is the source
    avatar itself, as joints or as a posed mesh, so the Chamfer term becomes a per-vertex L2::

        min_z  mean_j ||J_j(z) - J*_j||^2 + (r^2 / 3) mean_j ||R_j(z) - R*_j||_F^2
               + w_v mean_v ||V_v(z) - V*_v||^2 + w_z ||z||^2 / d

    ``J`` are joint positions, ``R`` global bone rotations and ``V`` vertices of the avatar posed by
    the decoded pose. The rotation ("virtual marker") term needs a mesh: ``R*`` are the bone
    rotations recovered by inverting LBS (:func:`lbs_transforms_from_vertices`), which fix the
    twists and leaf rotations (head, wrists, feet) that joints cannot see, at the cost of a joint
    term (markers at distance ``r`` on three bone axes); the vertex term runs
    on ``n_vertex_samples`` fixed random vertices per step (all vertices for the reported error).

    All frames (and restarts) are one batch for Adam. The codes start at
    ``encode(initial_pose(target))`` -- the encoder applied to a geometric guess of the pose
    (see :func:`initial_pose`) -- which is already close, so ~100 steps suffice;
    with ``restarts > 1`` the zero code (the mean pose) and random codes are tried too and the best
    start per frame is kept. The root translation is exact from the target's root joint (the root
    is not moved by its own rotation) and is not optimised.

    Parameters
    ----------
    target_joints : (B, 21, 3) posed joint positions, metres (optional if ``target_vertices``:
        then they are recovered from the rigid bone regions of the mesh).
    target_vertices : (B, V, 3) posed vertices of ``avatar`` (same topology), optional.
    model : the prior (default: the committed checkpoint).
    avatar : the Character being posed (default: ``average_human()``).
    iterations, lr : Adam steps and step size on the codes (cosine decay to ``lr / 20``).
    marker_radius : ``r`` in metres (0 disables the rotation term).
    vertex_weight : ``w_v`` (0 disables the vertex term).
    n_vertex_samples : vertices per step in the vertex term (0 = all).
    code_weight : ``w_z`` (m^2 per unit code^2), keeps codes in the prior's typical set.
    restarts : starts per frame (1 = the geometric warm start only).
    seed : seed of the random restarts and of the vertex subset.
    progress : show a tqdm bar.

    Returns
    -------
    :class:`PoseFit`.
    """
    with _single_thread():
        return _fit_pose_code(
            target_joints, target_vertices, model, avatar, iterations, lr, marker_radius,
            vertex_weight, n_vertex_samples, code_weight, restarts, seed, progress,
        )  # fmt: skip


def _fit_pose_code(
    target_joints, target_vertices, model, avatar, iterations, lr, marker_radius,
    vertex_weight, n_vertex_samples, code_weight, restarts, seed, progress,
) -> PoseFit:  # fmt: skip
    from tqdm.auto import tqdm

    if target_joints is None and target_vertices is None:
        raise ValueError("give target_joints and/or target_vertices")
    if iterations < 0 or restarts < 1:
        raise ValueError(f"iterations must be >= 0 and restarts >= 1, got {iterations}, {restarts}")
    model = model if model is not None else load_pose_prior()
    if avatar is None and target_vertices is not None:
        avatar = _average_human()
    rest_j = avatar.joints if avatar is not None else model.rest_joints.numpy()
    J = skeleton.NUM_JOINTS
    tv = None
    if target_vertices is not None:
        tv = _check_points(target_vertices, "target_vertices", avatar.num_vertices)
    tj = _check_points(target_joints, "target_joints", J) if target_joints is not None else None
    if tj is not None and tv is not None and len(tj) != len(tv):
        raise ValueError(f"target_joints and target_vertices disagree on B: {len(tj)} vs {len(tv)}")
    if tj is None:
        A = lbs_transforms_from_vertices(tv, avatar)
        tj = np.einsum("bjik,jk->bji", A, np.concatenate([rest_j, np.ones((J, 1))], 1)).astype(np.float32)
    B = len(tj)

    Rg = _global_rotations(tj, rest_j, tv, avatar)
    with torch.no_grad():
        z_geo = model.encode(torch.as_tensor(_global_to_local(Rg)))
    g = torch.Generator().manual_seed(int(seed))
    starts = [z_geo] + ([torch.zeros_like(z_geo)] if restarts > 1 else [])
    starts += [0.7 * torch.randn(z_geo.shape, generator=g) for _ in range(restarts - 2)]
    R = len(starts)
    z = torch.cat(starts).clone().requires_grad_(True)
    t = torch.as_tensor(tj[:, 0] - rest_j[0]).repeat(R, 1)
    joints0 = torch.as_tensor(rest_j)
    tj_t = torch.as_tensor(tj).repeat(R, 1, 1)
    use_markers = tv is not None and marker_radius > 0
    use_verts = tv is not None and vertex_weight > 0
    if use_markers:
        Rg_t = torch.as_tensor(Rg, dtype=torch.float32).repeat(R, 1, 1, 1)
    if tv is not None:
        n_all = avatar.num_vertices
        if n_vertex_samples and n_vertex_samples < n_all:
            sub = np.sort(np.random.default_rng(seed).choice(n_all, n_vertex_samples, replace=False))
        else:
            sub = np.arange(n_all)
        rest_v, weights = torch.as_tensor(avatar.vertices[sub]), torch.as_tensor(avatar.weights[sub])
        tv_sub = torch.as_tensor(tv[:, sub]).repeat(R, 1, 1)

    def objective(z: torch.Tensor) -> torch.Tensor:
        pos, rot = fk_joints_rotations(model.decode_rotmats(z), joints0, t)
        loss = ((pos - tj_t) ** 2).sum(-1).mean(-1)
        if use_markers:
            loss = loss + (marker_radius**2 / 3) * ((rot - Rg_t) ** 2).sum((-1, -2)).mean(-1)
        if use_verts:
            # Skinning transforms A_j = [R_j | p_j - R_j t_j] straight from the lean FK.
            A = torch.cat([rot, (pos - (rot @ joints0[..., None])[..., 0])[..., None]], dim=-1)
            M = torch.einsum("nj,bjk->bnk", weights, A.reshape(len(z), J, 12)).reshape(len(z), -1, 3, 4)
            pv = (M[..., :3] @ rest_v[..., None])[..., 0] + M[..., 3]
            loss = loss + vertex_weight * ((pv - tv_sub) ** 2).sum(-1).mean(-1)
        return loss + code_weight * (z * z).sum(-1) / model.cfg.latent_dim

    opt = torch.optim.Adam([z], lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(iterations, 1), eta_min=lr / 20)
    for _ in tqdm(range(iterations), desc="fit pose codes", disable=not progress, leave=False):
        opt.zero_grad(set_to_none=True)
        objective(z).sum().backward()
        opt.step()
        sched.step()

    with torch.no_grad():
        best = objective(z).reshape(R, B).argmin(0)
        pick = best * B + torch.arange(B)
        zb, tb = z.detach()[pick], t[pick]
        rot = model.decode_rotmats(zb)
        G = lbs.forward_kinematics(rot, joints0, skeleton.PARENTS, tb)
        jerr = (G[..., :3, 3] - torch.as_tensor(tj)).norm(dim=-1).mean(-1)
        verr = torch.full((B,), float("nan"))
        if tv is not None:
            A = lbs.skinning_transforms(G, joints0)
            pv = lbs.blend(torch.as_tensor(avatar.vertices), torch.as_tensor(avatar.weights), A)
            verr = (pv - torch.as_tensor(tv)).norm(dim=-1).mean(-1)
    return PoseFit(
        codes=zb.numpy(),
        poses=matrix_to_axis_angle(rot).numpy().astype(np.float32),
        transl=tb.numpy().astype(np.float32),
        joint_error=jerr.numpy(),
        vertex_error=verr.numpy(),
        iterations=iterations,
    )


def lbs_transforms_from_vertices(target_vertices: np.ndarray, avatar) -> np.ndarray:
    """Recover the skinning transforms of a posed mesh of ``avatar`` by inverting LBS.

    LBS is linear in the transforms, ``v'_i = sum_j w_ij A_j [v_i; 1]``, so with the rest vertices
    and weights known the 21 (3 x 4) transforms are one least-squares solve shared by all frames
    (84 unknowns per coordinate against V equations; exact for LBS targets).

    Parameters
    ----------
    target_vertices : (B, V, 3) posed vertices of ``avatar``.
    avatar : the Character (rest vertices (V, 3), weights (V, 21)).

    Returns
    -------
    (B, 21, 3, 4) float64 transforms ``A_j``.
    """
    tv = np.asarray(target_vertices, dtype=np.float64)
    B, V = tv.shape[:2]
    # One GEMM (84, V) @ (V, B * 3): numpy's broadcast matmul over a last axis of 3 is far slower.
    X = (_lbs_pinv(avatar) @ tv.transpose(1, 0, 2).reshape(V, B * 3)).reshape(-1, B, 3).transpose(1, 0, 2)
    return X.reshape(B, skeleton.NUM_JOINTS, 4, 3).transpose(0, 1, 3, 2)


_PINV_CACHE: dict[str, np.ndarray] = {}


def _lbs_pinv(avatar) -> np.ndarray:
    """(84, V) least-squares inverse of the avatar's LBS design matrix, cached by content."""
    key = hashlib.sha1(avatar.vertices.tobytes() + avatar.weights.tobytes()).hexdigest()
    if key not in _PINV_CACHE:
        V = avatar.vertices.astype(np.float64)
        W = avatar.weights.astype(np.float64)
        vh = np.concatenate([V, np.ones((len(V), 1))], axis=1)
        phi = (W[:, :, None] * vh[:, None, :]).reshape(len(V), -1)  # (V, 21 * 4)
        # Well posed: every joint skins some vertices (condition number ~1e8 in float64 on Anny).
        _PINV_CACHE.clear()
        _PINV_CACHE[key] = np.linalg.solve(phi.T @ phi, phi.T)
    return _PINV_CACHE[key]


def _nearest_rotation(M: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> the nearest rotation matrices (SVD projection)."""
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt
