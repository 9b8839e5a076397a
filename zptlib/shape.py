"""Correspondence-aware shape understanding module (paper Sec. 4.1, Fig. 2).

An auto-decoder (DeepSDF style): every training character owns a learnable shape code
``s`` (d-dim); the decoder maps a query point and a code to an embedding and three heads read it:

- ``F([gamma(x), z(x), s]) -> e``   embedding of a query point (``gamma``: Fourier features of x
  and shared grids; ``z(x)``: the character's local latent grid read at x, see below);
- ``O(e) -> occupancy``       logit of "x is inside", loss :func:`occupancy_loss` (Eq. 1);
- ``P(e) -> K part logits``   K = :data:`zptlib.skeleton.NUM_PARTS`, loss :func:`part_loss`
  (Eq. 2, humans only);
- ``Q([s, e]) -> x``          inverse MLP, loss :func:`inverse_loss` (Eq. 3, all characters);
  switched off by ``ShapeConfig.use_inverse=False`` (the paper's "w/o inv" ablation).

For an unseen character the decoder is frozen and only its code is optimised against
winding-number occupancy samples (:func:`fit_shape_code`); :func:`predict_parts` then labels every
vertex with ``argmax P`` (after averaging over mesh neighbourhoods, :func:`smooth_on_mesh`).

Local codes (a deviation from the paper, ``ShapeConfig.local_resolution``)
-------------------------------------------------------------------------
Besides the global code ``s``, every character owns a coarse latent grid ``z`` (C channels on R^3
cells over the ``grid_bounds`` box), auto-decoded exactly like ``s`` (small-std init, Gaussian
prior :func:`local_regularization`, a frozen-decoder fit for unseen characters): DeepLS (Chabra et
al. 2020), the local form of DeepSDF. With the global code only (the paper's design,
``local_resolution=0``), the decoder trained here reconstructed its 600 training characters at
IoU 0.81-0.94 but unseen stylized-test characters (exaggerated proportions, test-only accessories)
at 0.42 with the fit's loss stuck: no global code of that decoder describes them. With a 16^3 x 8
local grid, a 12-minute training already fitted them at IoU 0.82 (both measured on this machine).
``s`` stays the character's summary for the pose module; ``z`` only adds local detail.

Point normalisation
-------------------
The network never sees metres: every character is scaled to unit height and centred at half
height, ``x_n = (x - (0, h/2, 0)) / h`` with ``h`` the Y extent of its rest mesh
(:func:`normalize_points`). Canonical rest meshes stand on ``y = 0`` with the pelvis on the Y axis,
so this is one scale and one shift. Unit height is the paper's metric convention (every character
scaled to 1 m tall) and it lets the part head transfer between a 1.5 m human and a 2 m ogre:
the code then describes proportions and style, the height ``h`` is kept beside it.

Sizes, chosen for a 2-core CPU shared by several jobs (see ``DESIGN.md``, "Measured on this CPU")
--------------------------------------------------------------------------------------------------
- codes ``d = 64`` and embedding ``e`` of 64, as in the paper (``s`` and ``e`` share the size d):
  640 training characters; fitting a 64-d code takes about a hundred Adam steps.
- point encoding ``gamma(x)``: 6 octaves of Fourier features (finest period 1/32 of the height)
  plus trilinear features from two shared learnable grids, 32^3 x 8 and 64^3 x 4 channels over
  the normalised box (:class:`PointEncoding`). The prototype with raw x and F 4x256 reached a
  training IoU of only 0.72 in 8 minutes; raw x with F 4x128 did not learn occupancy at all in 150
  steps (BCE stuck at the base rate, 0.59), Fourier features brought it to 0.28 and the grids to
  0.19 in the same steps.
- local grid ``z``: 16^3 cells x 8 channels (cells 1/16-1/11 of the height): 32,768 numbers
  per character, fitted in the same ~100-200 Adam iterations as ``s`` (each iteration's 2,048
  points touch most cells near the surface); ``zeros`` padding outside the box.
- ``F``: 4 layers of 128 (SiLU). A 256-wide F costs about 3x more per step on this machine
  (10 s against 3.8 s per step of 32 x 1,024 points under load) and an hour then holds too few
  steps; with the grids, 128 wide reached a training-code IoU of 0.85-0.93 on the 40 humans in 400
  steps.
- heads ``O``, ``P``, ``Q``: 2 hidden layers of 64 each: read-outs, the work is done in ``F``.
  ``Q`` sees ``[s, e]`` as in the paper.
- one step of 32 characters x 1,024 points takes 0.5-2 s on one core depending on the load, so an
  hour of training is 2,000-6,000 steps.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as nnf
from torch import nn

from zptlib.skeleton import NUM_PARTS

__all__ = [
    "ShapeConfig",
    "ShapeOutput",
    "ShapeDecoder",
    "ShapeAutoDecoder",
    "ShapeFit",
    "PartPrediction",
    "Reconstruction",
    "fourier_features",
    "normalize_points",
    "mesh_height",
    "occupancy_loss",
    "part_loss",
    "inverse_loss",
    "code_regularization",
    "local_regularization",
    "fit_shape_code",
    "predict_parts",
    "predict_occupancy",
    "smooth_on_mesh",
    "volumetric_iou",
    "reconstruct",
    "load_shape_model",
    "CharacterEvaluation",
    "evaluate_characters",
]


# --------------------------------------------------------------------------------------------------
# Configuration and point normalisation
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ShapeConfig:
    """Sizes of the shape module (reasons in the module docstring).

    Attributes
    ----------
    code_dim : shape code size d.
    embed_dim : embedding ``e`` size.
    hidden : width of ``F``.
    f_layers : hidden layers of ``F``.
    head_hidden, head_layers : width and hidden layers of each head.
    fourier_octaves : octaves L of ``gamma(x) = [x, sin(2^k pi x), cos(2^k pi x)]_{k<L}``
        (0 = raw coordinates only).
    grid_resolutions : cells per axis of the shared learnable feature grids (empty: none).
    grid_channels : feature channels of each grid.
    grid_bounds : half extent (x, y, z) of the grids' box in the normalised frame; points outside
        read the border features (the Fourier features still tell them apart).
    num_parts : K.
    use_inverse : build ``Q`` and train with ``L_Q`` (False: the "w/o inv" ablation).
    code_init_std : std of the initial codes (DeepSDF: small, 0.01).
    code_sigma : prior std of codes; the regulariser is ``||s||^2 / sigma^2`` (DeepSDF).
    local_resolution : cells per axis of each character's local latent grid ``z`` (DeepLS-style
        local codes over the ``grid_bounds`` box, auto-decoded like ``s``); 0 = the global code
        only, as in the paper.
    local_channels : channels C of the local latent grid.
    """

    @property
    def local_shape(self) -> tuple[int, int, int, int]:
        """``(C, R, R, R)`` of one character's local latent grid (``R = 0``: none)."""
        r = self.local_resolution
        return (self.local_channels, r, r, r)

    @property
    def local_size(self) -> int:
        """Entries of one local latent grid (0 without local codes)."""
        return self.local_channels * self.local_resolution**3 if self.local_resolution else 0

    code_dim: int = 64
    embed_dim: int = 64
    hidden: int = 128
    f_layers: int = 4
    head_hidden: int = 64
    head_layers: int = 2
    fourier_octaves: int = 6
    grid_resolutions: tuple[int, ...] = (32, 64)
    grid_channels: tuple[int, ...] = (8, 4)
    grid_bounds: tuple[float, float, float] = (0.75, 0.55, 0.55)
    num_parts: int = NUM_PARTS
    use_inverse: bool = True
    code_init_std: float = 0.01
    code_sigma: float = 1.0
    local_resolution: int = 0
    local_channels: int = 8

    def __post_init__(self):
        for name in ("code_dim", "embed_dim", "hidden", "f_layers", "head_hidden", "num_parts"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"ShapeConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.head_layers < 0 or self.fourier_octaves < 0:
            raise ValueError("ShapeConfig.head_layers and fourier_octaves must be >= 0")
        if len(self.grid_resolutions) != len(self.grid_channels) or any(r < 2 for r in self.grid_resolutions):
            raise ValueError("ShapeConfig.grid_resolutions (each >= 2) and grid_channels must have the same length")
        if not self.code_sigma > 0 or not self.code_init_std >= 0:
            raise ValueError("ShapeConfig.code_sigma must be > 0 and code_init_std >= 0")
        if self.local_resolution < 0 or self.local_resolution == 1 or (self.local_resolution and self.local_channels < 1):
            raise ValueError("ShapeConfig.local_resolution must be 0 or >= 2, with local_channels >= 1")


def mesh_height(vertices) -> float:
    """Y extent of a rest mesh (canonical frame), the unit of :func:`normalize_points`."""
    v = np.asarray(vertices, dtype=np.float64)
    h = float(v[:, 1].max() - v[:, 1].min())
    if not h > 0:
        raise ValueError("mesh has zero height along Y: is it in the canonical frame (Y up)?")
    return h


def normalize_points(points, height: float):
    """Canonical metres -> the network's unit-height frame: ``(x - (0, h/2, 0)) / h``.

    Parameters
    ----------
    points : (..., 3) numpy array or torch tensor in canonical metres.
    height : the character's rest height ``h`` (metres).

    Returns
    -------
    (..., 3), same type and dtype.
    """
    if not height > 0:
        raise ValueError(f"height must be positive, got {height}")
    shift = [0.0, 0.5 * height, 0.0]
    if isinstance(points, torch.Tensor):
        return (points - points.new_tensor(shift)) / height
    p = np.asarray(points)
    return ((p - np.asarray(shift, dtype=p.dtype)) / height).astype(p.dtype, copy=False)


def denormalize_points(points, height: float):
    """Inverse of :func:`normalize_points`."""
    shift = [0.0, 0.5 * height, 0.0]
    if isinstance(points, torch.Tensor):
        return points * height + points.new_tensor(shift)
    p = np.asarray(points)
    return p * height + np.asarray(shift, dtype=p.dtype)


def fourier_features(x: torch.Tensor, octaves: int) -> torch.Tensor:
    """Positional encoding ``gamma(x) = [x, sin(2^k pi x), cos(2^k pi x)]_{k=0..L-1}``.

    Parameters
    ----------
    x : (..., 3) float tensor, normalised points.
    octaves : L.

    Returns
    -------
    (..., 3 + 6 L) float tensor.
    """
    if octaves == 0:
        return x
    freq = torch.pi * 2.0 ** torch.arange(octaves, dtype=x.dtype, device=x.device)  # (L,)
    xf = (x[..., None, :] * freq[:, None]).flatten(-2)  # (..., 3L)
    return torch.cat([x, torch.sin(xf), torch.cos(xf)], dim=-1)


# --------------------------------------------------------------------------------------------------
# Modules
# --------------------------------------------------------------------------------------------------


class PointEncoding(nn.Module):
    """``gamma(x)``: Fourier features of x and features read from shared learnable grids.

    The grids are trilinearly interpolated (``grid_sample``); they depend on x only, never on
    the character, so they are part of the point encoding like the Fourier features: they give
    the MLP a cheap, spatially varying input for the common "T-pose character" layout, which on
    this CPU cuts the steps needed for a given occupancy loss by about two (measured on 8 humans:
    BCE 0.19 against 0.28 after 150 steps of 8 x 1,024 points).
    """

    def __init__(self, config: ShapeConfig):
        super().__init__()
        self.octaves = config.fourier_octaves
        self.grids = nn.ParameterList(
            [nn.Parameter(torch.randn(1, ch, r, r, r) * 1e-2) for r, ch in zip(config.grid_resolutions, config.grid_channels)]
        )
        self.register_buffer("bounds", torch.tensor(config.grid_bounds, dtype=torch.float32), persistent=False)
        self.dim = 3 + 6 * config.fourier_octaves + sum(config.grid_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, N, 3) normalised points -> (B, N, dim)."""
        feats = [fourier_features(x, self.octaves)]
        if len(self.grids):
            B, N, _ = x.shape
            g = (x / self.bounds).reshape(1, B * N, 1, 1, 3)
            for grid in self.grids:
                f = nnf.grid_sample(grid, g, mode="bilinear", padding_mode="border", align_corners=True)
                feats.append(f.reshape(grid.shape[1], B, N).permute(1, 2, 0))
        return torch.cat(feats, dim=-1)


def _mlp(d_in: int, width: int, layers: int, d_out: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    d = d_in
    for _ in range(layers):
        mods += [nn.Linear(d, width), nn.SiLU()]
        d = width
    mods.append(nn.Linear(d, d_out))
    return nn.Sequential(*mods)


@dataclass
class ShapeOutput:
    """Decoder outputs for B characters x N points.

    Attributes
    ----------
    embedding : (B, N, E) float, ``e = F([gamma(x), s])``.
    occupancy_logits : (B, N) float, ``O(e)`` before the sigmoid.
    part_logits : (B, N, K) float or None (not requested).
    inverse : (B, N, 3) float ``Q([s, e])`` or None (no ``Q`` or not requested).
    """

    embedding: torch.Tensor
    occupancy_logits: torch.Tensor
    part_logits: torch.Tensor | None
    inverse: torch.Tensor | None


class ShapeDecoder(nn.Module):
    """``F``, ``O``, ``P`` and (if ``config.use_inverse``) ``Q`` of Fig. 2."""

    def __init__(self, config: ShapeConfig = ShapeConfig()):
        super().__init__()
        self.config = config
        c = config
        self.encoding = PointEncoding(c)
        d_x = self.encoding.dim + (c.local_channels if c.local_resolution else 0)
        # The first layer of F is split into a point part and a code part: the code term is the
        # same for every point of a character, so it is computed once per character.
        self.f_point = nn.Linear(d_x, c.hidden)
        self.f_code = nn.Linear(c.code_dim, c.hidden, bias=False)
        self.f_rest = nn.Sequential(nn.SiLU(), _mlp(c.hidden, c.hidden, c.f_layers - 1, c.embed_dim))
        self.occ_head = _mlp(c.embed_dim, c.head_hidden, c.head_layers, 1)
        self.part_head = _mlp(c.embed_dim, c.head_hidden, c.head_layers, c.num_parts)
        self.inv_head = _mlp(c.code_dim + c.embed_dim, c.head_hidden, c.head_layers, 3) if c.use_inverse else None

    def sample_local(self, x: torch.Tensor, local: torch.Tensor | None) -> torch.Tensor:
        """Trilinear read of the local latent grids: x (B, N, 3), local (B, C, R, R, R) -> (B, N, C).

        ``local=None`` reads zeros (the prior mean of the local codes).
        """
        B, N, _ = x.shape
        C = self.config.local_channels
        if local is None:
            return x.new_zeros(B, N, C)
        if local.shape != (B, *self.config.local_shape):
            raise ValueError(f"local codes must have shape {(B, *self.config.local_shape)}, got {tuple(local.shape)}")
        g = (x / self.encoding.bounds).reshape(B, N, 1, 1, 3)
        # Zero padding: outside the box the local code is its prior mean, so far points carry
        # no character-specific latent.
        f = nnf.grid_sample(local, g, mode="bilinear", padding_mode="zeros", align_corners=True)
        return f.reshape(B, C, N).transpose(1, 2)

    def embed(self, x: torch.Tensor, codes: torch.Tensor, local: torch.Tensor | None = None) -> torch.Tensor:
        """``e = F([gamma(x), z(x), s])``: x (B, N, 3) normalised points, codes (B, d), local
        (B, C, R, R, R) or None (models with local codes) -> (B, N, E)."""
        feats = self.encoding(x)
        if self.config.local_resolution:
            feats = torch.cat([feats, self.sample_local(x, local)], dim=-1)
        h = self.f_point(feats) + self.f_code(codes)[:, None, :]
        return self.f_rest(h)

    def forward(self, x: torch.Tensor, codes: torch.Tensor, local: torch.Tensor | None = None, *,
                parts: bool = True, inverse: bool = True) -> ShapeOutput:  # fmt: skip
        """Run ``F`` and the heads.

        Parameters
        ----------
        x : (B, N, 3) float normalised points (:func:`normalize_points`).
        codes : (B, d) float shape codes.
        local : (B, C, R, R, R) float local latent grids, or None (zeros; ignored by models
            without local codes).
        parts, inverse : evaluate ``P`` / ``Q`` (skip them when only occupancy is needed).

        Returns
        -------
        ShapeOutput.
        """
        if x.ndim != 3 or x.shape[-1] != 3:
            raise ValueError(f"x must have shape (B, N, 3), got {tuple(x.shape)}")
        if codes.ndim != 2 or codes.shape[0] != x.shape[0] or codes.shape[1] != self.config.code_dim:
            raise ValueError(f"codes must have shape ({x.shape[0]}, {self.config.code_dim}), got {tuple(codes.shape)}")
        e = self.embed(x, codes, local)
        occ = self.occ_head(e)[..., 0]
        part = self.part_head(e) if parts else None
        inv = None
        if inverse and self.inv_head is not None:
            s = codes[:, None, :].expand(-1, e.shape[1], -1)
            inv = self.inv_head(torch.cat([s, e], dim=-1))
        return ShapeOutput(e, occ, part, inv)


class ShapeAutoDecoder(nn.Module):
    """The decoder plus the table of training shape codes (auto-decoding, DeepSDF).

    Parameters
    ----------
    num_shapes : training characters (rows of the code table).
    config : sizes.
    names : optional character names, row order (kept in the checkpoint).
    generator : seeds the code initialisation ``N(0, code_init_std^2)``.
    num_local : rows of the local-code table (default ``num_shapes``; a checkpoint keeps only the
        humans' local grids, the first rows, to stay small).

    With ``config.local_resolution`` > 0 every character also owns a local latent grid
    ``z`` (C, R, R, R) (DeepLS, Chabra et al. 2020: local codes decoded by the same network),
    initialised and regularised like ``s``; ``local_mean`` is the mean training grid, the warm
    start of :func:`fit_shape_code`.
    """

    def __init__(self, num_shapes: int, config: ShapeConfig = ShapeConfig(), names: list[str] | None = None,
                 generator: torch.Generator | None = None, num_local: int | None = None):  # fmt: skip
        super().__init__()
        if num_shapes < 1:
            raise ValueError(f"num_shapes must be >= 1, got {num_shapes}")
        if names is not None and len(names) != num_shapes:
            raise ValueError(f"{len(names)} names for {num_shapes} shapes")
        self.config = config
        self.decoder = ShapeDecoder(config)
        self.codes = nn.Embedding(num_shapes, config.code_dim)
        with torch.no_grad():
            self.codes.weight.copy_(torch.randn(num_shapes, config.code_dim, generator=generator) * config.code_init_std)
        self.names = list(names) if names is not None else [str(i) for i in range(num_shapes)]
        self.local_codes: nn.Embedding | None = None
        if config.local_resolution:
            n_local = num_shapes if num_local is None else int(num_local)
            # sparse: a step touches the grids of its batch only (SparseAdam updates those rows).
            self.local_codes = nn.Embedding(n_local, config.local_size, sparse=True)
            with torch.no_grad():
                self.local_codes.weight.copy_(torch.randn(n_local, config.local_size, generator=generator) * config.code_init_std)
            self.register_buffer("local_mean", torch.zeros(config.local_shape))

    def mean_code(self) -> torch.Tensor:
        """(d,) mean of the training codes: the warm start of :func:`fit_shape_code`."""
        return self.codes.weight.detach().mean(0)

    def local(self, index: torch.Tensor) -> torch.Tensor | None:
        """(B, C, R, R, R) local grids of training characters ``index`` (B,), or None without them."""
        if self.local_codes is None:
            return None
        return self.local_codes(index).view(len(index), *self.config.local_shape)

    @torch.no_grad()
    def update_local_mean(self) -> None:
        """Set ``local_mean`` to the mean of the local-code table (before trimming it)."""
        if self.local_codes is not None:
            self.local_mean.copy_(self.local_codes.weight.mean(0).view(self.config.local_shape))

    def forward(self, x: torch.Tensor, index: torch.Tensor, **kw) -> ShapeOutput:
        """Decoder outputs for training characters ``index`` (B,) at points x (B, N, 3)."""
        return self.decoder(x, self.codes(index), self.local(index), **kw)


# --------------------------------------------------------------------------------------------------
# Losses (pure functions)
# --------------------------------------------------------------------------------------------------


def occupancy_loss(logits: torch.Tensor, inside: torch.Tensor) -> torch.Tensor:
    """Occupancy binary cross-entropy, paper Eq. 1, averaged over points:

    ``L_O = -(1/N) sum_x [o_x log sigmoid(l_x) + (1 - o_x) log(1 - sigmoid(l_x))]``

    Parameters
    ----------
    logits : (...,) float occupancy logits ``l_x`` (``o^_x = sigmoid(l_x)``).
    inside : (...,) bool or float ground-truth occupancy ``o_x`` in {0, 1}.

    Returns
    -------
    () float.
    """
    if logits.shape != inside.shape:
        raise ValueError(f"logits {tuple(logits.shape)} and inside {tuple(inside.shape)} differ in shape")
    return nnf.binary_cross_entropy_with_logits(logits, inside.to(logits.dtype))


def part_loss(logits: torch.Tensor, labels: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Part cross-entropy, paper Eq. 2, averaged over the labelled points:

    ``L_P = -(1/|X|) sum_{x in X} sum_k 1^k_x log softmax(p_x)_k``

    with ``X`` the points with ``mask`` true (the humans': stylized characters have no labels).

    Parameters
    ----------
    logits : (..., K) float part logits ``p_x``.
    labels : (...,) int part indices in [0, K).
    mask : (...,) bool, optional; points to use (default all). All false gives 0.

    Returns
    -------
    () float.
    """
    if logits.shape[:-1] != labels.shape:
        raise ValueError(f"logits {tuple(logits.shape)} and labels {tuple(labels.shape)} do not match")
    lp = nnf.cross_entropy(logits.reshape(-1, logits.shape[-1]), labels.reshape(-1).long(), reduction="none")
    if mask is None:
        return lp.mean()
    m = mask.reshape(-1).to(lp.dtype)
    return (lp * m).sum() / m.sum().clamp_min(1.0)


def inverse_loss(x_hat: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Inverse constraint, paper Eq. 3, averaged over points: ``L_Q = (1/N) sum_x ||Q(s, e) - x||^2``.

    Parameters
    ----------
    x_hat : (..., 3) float ``Q([s, e])``.
    x : (..., 3) float query points (normalised).

    Returns
    -------
    () float.
    """
    if x_hat.shape != x.shape:
        raise ValueError(f"x_hat {tuple(x_hat.shape)} and x {tuple(x.shape)} differ in shape")
    return ((x_hat - x) ** 2).sum(-1).mean()


def local_regularization(local: torch.Tensor, sigma: float = 1.0) -> torch.Tensor:
    """Prior of the local latent grids (DeepLS: a zero-mean Gaussian per cell), averaged over cells:

    ``L_z = (1/(B R^3)) sum_b sum_cells ||z_b,cell||^2 / sigma^2``

    Parameters
    ----------
    local : (B, C, R, R, R) or (C, R, R, R) float.
    sigma : prior std.

    Returns
    -------
    () float.
    """
    z = local.reshape(-1, *local.shape[-4:])
    # Each cell's C-vector is one code of the DeepSDF prior: the same Gaussian, per cell.
    return code_regularization(z.flatten(2).transpose(1, 2), sigma)


def code_regularization(codes: torch.Tensor, sigma: float = 1.0) -> torch.Tensor:
    """DeepSDF code prior (a zero-mean Gaussian of std ``sigma``), averaged over codes:

    ``L_s = (1/B) sum_b ||s_b||^2 / sigma^2``

    Parameters
    ----------
    codes : (B, d) or (d,) float.
    sigma : prior std.

    Returns
    -------
    () float.
    """
    if not sigma > 0:
        raise ValueError(f"sigma must be positive, got {sigma}")
    c = codes.reshape(-1, codes.shape[-1])
    return (c**2).sum(-1).mean() / sigma**2


# --------------------------------------------------------------------------------------------------
# Inference on an unseen character
# --------------------------------------------------------------------------------------------------


def _as_mesh(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    from zptlib.character import validate_mesh

    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        v, f = mesh.vertices, mesh.faces
    elif isinstance(mesh, (tuple, list)) and len(mesh) == 2:
        v, f = mesh
    else:
        raise ValueError(f"expected a Character, a (vertices, faces) pair or a mesh object, got {type(mesh).__name__}")
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f)
    validate_mesh(v, f)
    return v, f


@dataclass
class ShapeFit:
    """A fitted shape code of one character.

    Attributes
    ----------
    code : (d,) float32 tensor, the optimised code.
    height : rest height ``h`` used to normalise points (metres).
    losses : per-iteration total loss (BCE + code prior).
    iterations : iterations run.
    stopped : ``"plateau"`` or ``"max_iterations"``.
    seconds : wall time, including the occupancy samples.
    sample_seconds : of which computing the occupancy samples.
    local : (C, R, R, R) float32 fitted local latent grid, or None (model without local codes).
    """

    code: torch.Tensor
    height: float
    losses: list[float] = field(repr=False)
    iterations: int
    stopped: str
    seconds: float
    sample_seconds: float
    local: torch.Tensor | None = field(default=None, repr=False)


def fit_shape_code(
    model: ShapeAutoDecoder,
    mesh,
    *,
    n_queries: int = 20000,
    points_per_iteration: int = 2048,
    max_iterations: int = 200,
    lr: float = 2e-2,
    local_lr: float = 5e-2,
    patience: int = 20,
    min_improvement: float = 0.01,
    code_weight: float = 1e-3,
    local_weight: float = 1e-2,
    near_fraction: float = 0.6,
    seed: int = 0,
    device: str | torch.device = "cpu",
    init: torch.Tensor | None = None,
) -> ShapeFit:
    """Optimise the shape code of an unseen character with the decoder frozen (paper Sec. 4.1).

    Loss per iteration: ``L_O`` on ``points_per_iteration`` points drawn from a pool of
    ``n_queries`` winding-number labelled queries (:func:`zptlib.sampling.sample_occupancy_queries`,
    ``near_fraction`` of them near the surface, the rest uniform in the padded box) plus
    ``code_weight * ||s||^2 / sigma^2`` and, for a model with local codes,
    ``local_weight * L_z`` (:func:`local_regularization`): the same prior weights as in training
    (``TrainConfig.w_code``, ``w_local``), so the fit is the same MAP estimate the codes were
    trained as.

    Warm start: the mean training code (and the mean local grid), the centre of the code
    distribution, so the decoder starts from an "average character" and the fitted code stays in
    the range the pose module saw. Stopping rule: after ``patience`` iterations without the
    10-iteration running mean of the loss dropping by a relative ``min_improvement`` below its
    best, or at ``max_iterations``. Adam with ``lr`` 2e-2 for ``s`` and ``local_lr`` for ``z``
    (the paper's 1e-4 needs its 2,000 iterations; we use far fewer).

    Parameters
    ----------
    model : trained :class:`ShapeAutoDecoder` (not modified).
    mesh : :class:`~zptlib.character.Character`, ``(vertices, faces)`` or an object with
        ``.vertices``/``.faces``; rest pose, canonical frame (metres, Y up).
    seed : seeds the query points and the batches; same seed, same code.
    device : where to run.
    init : optional (d,) initial code instead of the mean code.

    Returns
    -------
    ShapeFit.
    """
    from zptlib.sampling import OccupancySamplerConfig, occupancy, sample_occupancy_queries

    if n_queries < 1 or points_per_iteration < 1 or max_iterations < 1 or patience < 1:
        raise ValueError("n_queries, points_per_iteration, max_iterations and patience must be >= 1")
    if not 0.0 <= near_fraction <= 1.0:
        raise ValueError(f"near_fraction must be in [0, 1], got {near_fraction}")
    t0 = time.perf_counter()
    v, f = _as_mesh(mesh)
    h = mesh_height(v)
    q = sample_occupancy_queries(v, f, n_queries, seed=seed, config=OccupancySamplerConfig(near_fraction=near_fraction))
    inside = occupancy(v, f, q)
    t_sample = time.perf_counter() - t0
    dev = torch.device(device)
    xq = torch.as_tensor(normalize_points(q, h), dtype=torch.float32, device=dev)
    oq = torch.as_tensor(inside, dtype=torch.float32, device=dev)
    dec = model.decoder
    was_training = dec.training
    dec.eval()
    start = model.mean_code() if init is None else torch.as_tensor(init, dtype=torch.float32)
    if start.shape != (model.config.code_dim,):
        raise ValueError(f"init must have shape ({model.config.code_dim},), got {tuple(start.shape)}")
    code = start.detach().clone().to(dev).requires_grad_(True)
    groups = [{"params": [code], "lr": lr}]
    local = None
    if model.config.local_resolution:
        local = model.local_mean.detach().clone().to(dev).requires_grad_(True)
        groups.append({"params": [local], "lr": local_lr})
    opt = torch.optim.Adam(groups)
    gen = torch.Generator(device="cpu").manual_seed(seed)
    params = list(dec.parameters())
    req = [p.requires_grad for p in params]
    for p in params:
        p.requires_grad_(False)  # frozen decoder: no weight gradients, only the code's
    losses: list[float] = []
    best, since_best, stopped = float("inf"), 0, "max_iterations"
    sigma = model.config.code_sigma
    try:
        for _ in range(max_iterations):
            idx = torch.randint(len(xq), (points_per_iteration,), generator=gen).to(dev)
            out = dec(xq[idx][None], code[None], None if local is None else local[None], parts=False, inverse=False)
            loss = occupancy_loss(out.occupancy_logits[0], oq[idx]) + code_weight * code_regularization(code, sigma)
            if local is not None:
                loss = loss + local_weight * local_regularization(local, sigma)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
            run = float(np.mean(losses[-10:]))
            if run < best * (1 - min_improvement):
                best, since_best = run, 0
            else:
                since_best += 1
                if since_best >= patience:
                    stopped = "plateau"
                    break
    finally:
        for p, r in zip(params, req):
            p.requires_grad_(r)
        dec.train(was_training)
    return ShapeFit(code.detach().cpu(), h, losses, len(losses), stopped, time.perf_counter() - t0, t_sample,
                    None if local is None else local.detach().cpu())  # fmt: skip


def _local_of(model: ShapeAutoDecoder, fit_or_code, local) -> torch.Tensor | None:
    """The (C, R, R, R) local grid to decode with: the fit's, the given one, else the mean."""
    if not model.config.local_resolution:
        return None
    if isinstance(fit_or_code, ShapeFit) and fit_or_code.local is not None:
        return fit_or_code.local
    if local is not None:
        z = torch.as_tensor(local, dtype=torch.float32)
        if z.shape != model.config.local_shape:
            raise ValueError(f"local must have shape {model.config.local_shape}, got {tuple(z.shape)}")
        return z
    return model.local_mean.detach()


def _code_and_height(fit_or_code, height, mesh_v) -> tuple[torch.Tensor, float]:
    if isinstance(fit_or_code, ShapeFit):
        return fit_or_code.code, fit_or_code.height
    code = torch.as_tensor(fit_or_code, dtype=torch.float32)
    return code, (float(height) if height is not None else mesh_height(mesh_v))


@torch.no_grad()
def predict_occupancy(model: ShapeAutoDecoder, points, fit_or_code, height: float | None = None, *,
                      local=None, chunk: int = 32768, device: str | torch.device = "cpu") -> np.ndarray:  # fmt: skip
    """Occupancy logits of canonical-frame points: ``(N, 3) -> (N,) float32`` (inside: > 0).

    ``fit_or_code`` is a :class:`ShapeFit` or a (d,) code; with a bare code ``height`` is needed
    and, for a model with local codes, ``local`` (C, R, R, R) (default: the mean local grid).
    """
    if isinstance(fit_or_code, ShapeFit):
        code, h = fit_or_code.code, fit_or_code.height
    else:
        if height is None:
            raise ValueError("a bare code needs the character's height")
        code, h = torch.as_tensor(fit_or_code, dtype=torch.float32), float(height)
    p = np.asarray(points, dtype=np.float32)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    dev = torch.device(device)
    x = torch.as_tensor(normalize_points(p, h), device=dev)
    c = code.to(dev)[None]
    z = _local_of(model, fit_or_code, local)
    z = None if z is None else z.to(dev)[None]
    dec = model.decoder.eval()
    out = [dec(x[i : i + chunk][None], c, z, parts=False, inverse=False).occupancy_logits[0] for i in range(0, len(x), chunk)]
    return torch.cat(out).cpu().numpy() if out else np.zeros(0, np.float32)


@dataclass
class PartPrediction:
    """Predicted parts of a character's vertices.

    Attributes
    ----------
    labels : (V,) int64 part index per vertex (argmax of the smoothed probabilities).
    probabilities : (V, K) float32 softmax of ``P`` (before smoothing).
    raw_labels : (V,) int64 per-point argmax of ``P``, without smoothing.
    """

    labels: np.ndarray
    probabilities: np.ndarray = field(repr=False)
    raw_labels: np.ndarray = field(repr=False, default=None)


def smooth_on_mesh(values: np.ndarray, faces: np.ndarray, iterations: int) -> np.ndarray:
    """Average per-vertex values over each vertex's one-ring (itself included), ``iterations`` times.

    ``v <- D^-1 (A + I) v`` with ``A`` the vertex adjacency of ``faces`` and ``D`` its row sums;
    disconnected components never mix.

    Parameters
    ----------
    values : (V, K) float per-vertex values (part probabilities).
    faces : (F, 3) int triangles.
    iterations : rounds of averaging (0 returns ``values`` unchanged).

    Returns
    -------
    (V, K) float64.
    """
    import scipy.sparse as sp

    v = np.asarray(values, dtype=np.float64)
    if iterations <= 0:
        return v
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0], np.arange(n)])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2], np.arange(n)])
    a = sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    a.data[:] = 1.0  # an edge shared by two faces counts once
    w = sp.diags(1.0 / np.asarray(a.sum(1)).ravel()) @ a
    for _ in range(iterations):
        v = w @ v
    return v


@torch.no_grad()
def predict_parts(model: ShapeAutoDecoder, mesh, fit_or_code, height: float | None = None, *,
                  local=None, smooth: int = 10, chunk: int = 32768,
                  device: str | torch.device = "cpu") -> PartPrediction:  # fmt: skip
    """Part label of every vertex of a character: ``argmax_k P(F([x, s]))_k``.

    With a mesh (not bare vertices) and ``smooth`` > 0, the probabilities are first averaged over
    one-ring neighbourhoods ``smooth`` times (:func:`smooth_on_mesh`): parts are contiguous
    surface patches, while ``P`` is evaluated point by point and flickers near part borders and on
    thin shapes. ``smooth=0`` gives the plain per-point argmax (``raw_labels`` always holds it).

    Parameters
    ----------
    model : trained model.
    mesh : Character, ``(vertices, faces)`` or mesh object (rest pose, canonical frame); only its
        vertices are labelled, so a ``(V, 3)`` array is accepted too.
    fit_or_code : :class:`ShapeFit` from :func:`fit_shape_code`, or a (d,) code.
    height : needed with a bare code when it is not the mesh's own Y extent.
    local : (C, R, R, R) local grid with a bare code (default: the mean local grid).
    device : where to run.

    Returns
    -------
    PartPrediction.
    """
    faces = None
    if isinstance(mesh, np.ndarray) or isinstance(mesh, torch.Tensor):
        v = np.asarray(mesh, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
            raise ValueError(f"vertices must have shape (V, 3), got {v.shape}")
    else:
        v, faces = _as_mesh(mesh)
    code, h = _code_and_height(fit_or_code, height, v)
    if code.shape != (model.config.code_dim,):
        raise ValueError(f"code must have shape ({model.config.code_dim},), got {tuple(code.shape)}")
    dev = torch.device(device)
    x = torch.as_tensor(normalize_points(v.astype(np.float32), h), device=dev)
    z = _local_of(model, fit_or_code, local)
    z = None if z is None else z.to(dev)[None]
    dec = model.decoder.eval()
    logits = torch.cat([dec(x[i : i + chunk][None], code.to(dev)[None], z, inverse=False).part_logits[0]
                        for i in range(0, len(x), chunk)])  # fmt: skip
    prob = torch.softmax(logits, -1).cpu().numpy()
    raw = prob.argmax(-1).astype(np.int64)
    labels = raw if faces is None or smooth <= 0 else smooth_on_mesh(prob, faces, smooth).argmax(-1).astype(np.int64)
    return PartPrediction(labels, prob, raw)


def volumetric_iou(model: ShapeAutoDecoder, mesh, fit: ShapeFit, *, n: int = 100_000, padding: float = 0.05,
                   seed: int = 0, device: str | torch.device = "cpu") -> float:  # fmt: skip
    """IoU of predicted and winding-number occupancy on ``n`` uniform points in the padded box.

    The box is the mesh's bounding box grown by ``padding`` x height
    (:func:`zptlib.sampling.bounding_box`).
    """
    from zptlib.sampling import bounding_box, occupancy

    v, f = _as_mesh(mesh)
    lo, hi = bounding_box(v, padding)
    p = np.random.default_rng(seed).uniform(lo, hi, size=(n, 3)).astype(np.float32)
    gt = occupancy(v, f, p)
    pred = predict_occupancy(model, p, fit, device=device) > 0
    union = np.logical_or(gt, pred).sum()
    return float(np.logical_and(gt, pred).sum() / union) if union else 1.0


@dataclass
class Reconstruction:
    """Marching-cubes surface of ``O > 0.5`` in canonical metres.

    Attributes
    ----------
    vertices : (V, 3) float32.
    faces : (F, 3) int64.
    """

    vertices: np.ndarray
    faces: np.ndarray


def reconstruct(model: ShapeAutoDecoder, fit: ShapeFit, *, resolution: int = 96, padding: float = 0.05,
                device: str | torch.device = "cpu") -> Reconstruction:  # fmt: skip
    """Extract the surface of the decoded occupancy (skimage marching cubes on a grid).

    The grid spans the normalised box ``[-0.55 - padding, 0.55 + padding]^3`` (unit height,
    T-pose arm span about one height) with ``resolution`` cells along each axis.
    """
    from skimage.measure import marching_cubes

    if resolution < 8:
        raise ValueError(f"resolution must be >= 8, got {resolution}")
    r = 0.55 + padding
    t = np.linspace(-r, r, resolution, dtype=np.float32)
    grid = np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3)
    logits = predict_occupancy(model, denormalize_points(grid, fit.height), fit, device=device).reshape((resolution,) * 3)
    if logits.max() <= 0 or logits.min() >= 0:
        return Reconstruction(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int64))
    verts, faces, _, _ = marching_cubes(logits, level=0.0, spacing=(float(t[1] - t[0]),) * 3)
    verts = denormalize_points((verts - r).astype(np.float32), fit.height)
    return Reconstruction(verts.astype(np.float32), faces.astype(np.int64))


@dataclass
class CharacterEvaluation:
    """Shape-module results on one unseen character (see :func:`evaluate_characters`).

    Attributes
    ----------
    name : character name.
    iou : volumetric IoU of the fitted reconstruction (100,000 uniform points, padded box).
    part_accuracy : vertex part accuracy of :func:`predict_parts` against the character's own rig.
    raw_part_accuracy : the same for the per-point argmax, without mesh smoothing.
    fit_seconds : wall time of :func:`fit_shape_code`.
    iterations : fitting iterations.
    code_norm : norm of the fitted code (compare with the training codes, ``model.codes``).
    fit : the :class:`ShapeFit` itself (for reconstructions and part plots).
    """

    name: str
    iou: float
    part_accuracy: float
    raw_part_accuracy: float
    fit_seconds: float
    iterations: int
    code_norm: float
    fit: ShapeFit | None = field(default=None, repr=False, compare=False)


def evaluate_characters(model: ShapeAutoDecoder, characters, *, seed: int = 0, iou_points: int = 100_000,
                        device: str | torch.device = "cpu", progress: bool = True,
                        **fit_kw) -> list[CharacterEvaluation]:  # fmt: skip
    """Fit, reconstruct and label each character; ground-truth parts from its rig.

    Parameters
    ----------
    model : trained model.
    characters : list of :class:`~zptlib.character.Character` (rigged test characters).
    seed : seeds every fit and IoU sample (same seed, same table).
    iou_points : uniform points of the IoU.
    fit_kw : passed to :func:`fit_shape_code`.

    Returns
    -------
    list of CharacterEvaluation, in input order.
    """
    from tqdm.auto import tqdm

    from zptlib.metrics import part_accuracy

    rows = []
    for c in tqdm(characters, desc="fit", disable=not progress, leave=False):
        fit = fit_shape_code(model, c, seed=seed, device=device, **fit_kw)
        iou = volumetric_iou(model, c, fit, n=iou_points, seed=seed, device=device)
        pred = predict_parts(model, c, fit, device=device)
        gt = c.part_labels()
        acc = part_accuracy(pred.labels, gt, num_parts=model.config.num_parts).accuracy
        raw = part_accuracy(pred.raw_labels, gt, num_parts=model.config.num_parts).accuracy
        rows.append(CharacterEvaluation(c.name, iou, acc, raw, fit.seconds, fit.iterations, float(fit.code.norm()), fit))
    return rows


# --------------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------------


def load_shape_model(path: str | Path, device: str | torch.device = "cpu") -> tuple[ShapeAutoDecoder, dict]:
    """Load a checkpoint written by :mod:`zptlib.train_shape`: ``(model in eval mode, checkpoint dict)``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no shape checkpoint at {path}: train one with `python -m zptlib.train_shape`")
    ckpt = torch.load(path, map_location=device, weights_only=False)
    for key in ("config", "state_dict", "data_manifest_hash", "final_losses"):
        if key not in ckpt:
            raise ValueError(f"{path} is not a shape checkpoint (missing {key!r})")
    mc = dict(ckpt["config"]["model"])
    for k in ("grid_resolutions", "grid_channels", "grid_bounds"):
        if k in mc:
            mc[k] = tuple(mc[k])
    cfg = ShapeConfig(**mc)
    n = ckpt["state_dict"]["codes.weight"].shape[0]
    n_local = ckpt["state_dict"]["local_codes.weight"].shape[0] if "local_codes.weight" in ckpt["state_dict"] else None
    model = ShapeAutoDecoder(n, cfg, names=ckpt.get("names"), num_local=n_local)
    model.load_state_dict(ckpt["state_dict"])
    return model.to(device).eval(), ckpt


def model_config_dict(config: ShapeConfig) -> dict:
    """``asdict`` of a :class:`ShapeConfig` (what a checkpoint stores)."""
    return asdict(config)
