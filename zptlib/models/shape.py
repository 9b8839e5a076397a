"""The correspondence-aware shape understanding module (paper Sec. 4.1, Fig. 2): model and losses.

An auto-decoder (DeepSDF): every training character owns a learnable shape code ``s`` (d-dim);
the decoder maps a query point and a code to an embedding, and three heads read it:

- ``F([gamma(x), z(x), s]) -> e``   embedding of a query point; ``gamma`` is the point encoding
  (Fourier features of x and shared learnable grids, :class:`PointEncoding`), ``z(x)`` the
  character's local latent grid read at x (below);
- ``O(e) -> occupancy``             logit of "x is inside", loss :func:`occupancy_loss` (Eq. 1);
- ``P(e) -> K part logits``         K semantic parts, loss :func:`part_loss` (Eq. 2, on the
  labelled characters);
- ``Q([s, e]) -> x``                inverse MLP, loss :func:`inverse_loss` (Eq. 3, all characters):
  it keeps the embeddings of far-apart points apart, so ``P`` can read parts on shapes it was
  never supervised on. ``ShapeConfig.use_inverse=False`` drops it (the paper's "w/o inv").

Codes are trained jointly with the decoder under the DeepSDF prior
(:func:`code_regularization`, ``||s||^2 / sigma^2``). For an unseen character the decoder is
frozen and only its code is fitted (:mod:`zptlib.fitting.shape_fit`).

Local codes (``ShapeConfig.local_resolution`` > 0, a deviation from the paper): besides ``s``,
every character owns a coarse latent grid ``z`` (C channels on R^3 cells over the
``grid_bounds`` box), read trilinearly with zeros outside the box and auto-decoded exactly like
``s`` (small-std init, the Gaussian prior :func:`local_regularization`, a frozen-decoder fit for
unseen characters): DeepLS (Chabra et al. 2020), the local form of DeepSDF. ``s`` stays the
character's summary for the pose module; ``z`` adds local detail. ``local_resolution=0`` is the
paper's design.

Point normalisation: the network never sees metres. Every character is scaled to unit height and
centred at half height, ``x_n = (x - (0, h/2, 0)) / h`` with ``h`` the Y extent of its rest mesh
(:func:`normalize_points`); canonical rest meshes stand on ``y = 0`` with the pelvis on the Y
axis, so this is one scale and one shift, and it is the paper's metric convention (every
character 1 m tall). The code then describes proportions and style; ``h`` is kept beside it.

The sizes (:class:`ShapeConfig`) and the measurements behind them are in
``docs/design_notes.md``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as nnf
from torch import nn

from zptlib.io import checkpoint as ckpt_io
from zptlib.core.skeleton import HUMAN

__all__ = [
    "ShapeConfig",
    "ShapeOutput",
    "ShapeDecoder",
    "ShapeAutoDecoder",
    "fourier_features",
    "normalize_points",
    "occupancy_loss",
    "part_loss",
    "inverse_loss",
    "code_regularization",
    "local_regularization",
    "load_shape_model",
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
    num_parts: int = HUMAN.num_parts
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
            raise ValueError(
                "ShapeConfig.grid_resolutions (each >= 2) and grid_channels must have the same length"
            )
        if not self.code_sigma > 0 or not self.code_init_std >= 0:
            raise ValueError("ShapeConfig.code_sigma must be > 0 and code_init_std >= 0")
        if (
            self.local_resolution < 0
            or self.local_resolution == 1
            or (self.local_resolution and self.local_channels < 1)
        ):
            raise ValueError("ShapeConfig.local_resolution must be 0 or >= 2, with local_channels >= 1")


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
    the MLP a cheap, spatially varying input for the common "T-pose character" layout, which cuts
    the steps needed for a given occupancy loss (docs/design_notes.md, "Sizes, chosen for a 2-core
    CPU shared by several jobs" and "Point encoding grids").
    """

    def __init__(self, config: ShapeConfig):
        super().__init__()
        self.octaves = config.fourier_octaves
        self.grids = nn.ParameterList(
            [
                nn.Parameter(torch.randn(1, ch, r, r, r) * 1e-2)
                for r, ch in zip(config.grid_resolutions, config.grid_channels)
            ]
        )
        self.register_buffer(
            "bounds", torch.tensor(config.grid_bounds, dtype=torch.float32), persistent=False
        )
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


def mlp(d_in: int, width: int, layers: int, d_out: int) -> nn.Sequential:
    """``layers`` hidden Linear + SiLU layers of ``width``, then a Linear to ``d_out``."""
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
        self.f_rest = nn.Sequential(nn.SiLU(), mlp(c.hidden, c.hidden, c.f_layers - 1, c.embed_dim))
        self.occ_head = mlp(c.embed_dim, c.head_hidden, c.head_layers, 1)
        self.part_head = mlp(c.embed_dim, c.head_hidden, c.head_layers, c.num_parts)
        self.inv_head = (
            mlp(c.code_dim + c.embed_dim, c.head_hidden, c.head_layers, 3) if c.use_inverse else None
        )

    def sample_local(self, x: torch.Tensor, local: torch.Tensor | None) -> torch.Tensor:
        """Trilinear read of the local latent grids: x (B, N, 3), local (B, C, R, R, R) -> (B, N, C).

        ``local=None`` reads zeros (the prior mean of the local codes).
        """
        B, N, _ = x.shape
        C = self.config.local_channels
        if local is None:
            return x.new_zeros(B, N, C)
        if local.shape != (B, *self.config.local_shape):
            raise ValueError(
                f"local codes must have shape {(B, *self.config.local_shape)}, got {tuple(local.shape)}"
            )
        g = (x / self.encoding.bounds).reshape(B, N, 1, 1, 3)
        # Zero padding: outside the box the local code is its prior mean, so far points carry
        # no character-specific latent.
        f = nnf.grid_sample(local, g, mode="bilinear", padding_mode="zeros", align_corners=True)
        return f.reshape(B, C, N).transpose(1, 2)

    def point_term(self, x: torch.Tensor) -> torch.Tensor:
        """``W_gamma gamma(x) + b``, the part of F's first layer that depends on the point alone:
        x (B, N, 3) normalised points -> (B, N, hidden).

        It is the same for every character, so a code fit over a fixed pool of points computes it
        once (:func:`zptlib.fitting.shape_fit.fit_shape_code`) and passes it to :meth:`embed`.
        """
        d = self.encoding.dim
        return nnf.linear(self.encoding(x), self.f_point.weight[:, :d], self.f_point.bias)

    def embed(self, x: torch.Tensor, codes: torch.Tensor, local: torch.Tensor | None = None, *,
              point_term: torch.Tensor | None = None) -> torch.Tensor:  # fmt: skip
        """``e = F([gamma(x), z(x), s])``: x (B, N, 3) normalised points, codes (B, d), local
        (B, C, R, R, R) or None (models with local codes) -> (B, N, E).

        ``point_term`` : (B, N, hidden) :meth:`point_term` of these x, if already computed.
        """
        h = self.point_term(x) if point_term is None else point_term
        if self.config.local_resolution:
            # F's first layer on [gamma(x), z(x)] is the sum of its two column blocks' products.
            h = h + nnf.linear(self.sample_local(x, local), self.f_point.weight[:, self.encoding.dim :])
        return self.f_rest(h + self.f_code(codes)[:, None, :])

    def forward(self, x: torch.Tensor, codes: torch.Tensor, local: torch.Tensor | None = None, *,
                parts: bool = True, inverse: bool = True,
                point_term: torch.Tensor | None = None) -> ShapeOutput:  # fmt: skip
        """Run ``F`` and the heads.

        Parameters
        ----------
        x : (B, N, 3) float normalised points (:func:`normalize_points`).
        codes : (B, d) float shape codes.
        local : (B, C, R, R, R) float local latent grids, or None (zeros; ignored by models
            without local codes).
        parts, inverse : evaluate ``P`` / ``Q`` (skip them when only occupancy is needed).
        point_term : (B, N, hidden) :meth:`point_term` of x, if already computed.

        Returns
        -------
        ShapeOutput.
        """
        if x.ndim != 3 or x.shape[-1] != 3:
            raise ValueError(f"x must have shape (B, N, 3), got {tuple(x.shape)}")
        if codes.ndim != 2 or codes.shape[0] != x.shape[0] or codes.shape[1] != self.config.code_dim:
            raise ValueError(
                f"codes must have shape ({x.shape[0]}, {self.config.code_dim}), got {tuple(codes.shape)}"
            )
        e = self.embed(x, codes, local, point_term=point_term)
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
    skeleton : name of the rig whose parts ``P`` predicts (:func:`zptlib.core.skeleton.get`; a checkpoint
        records it as ``config["train"]["skeleton"]``, older ones are human).

    With ``config.local_resolution`` > 0 every character also owns a local latent grid
    ``z`` (C, R, R, R) (DeepLS, Chabra et al. 2020: local codes decoded by the same network),
    initialised and regularised like ``s``; ``local_mean`` is the mean training grid, the warm
    start of :func:`fit_shape_code`.
    """

    def __init__(self, num_shapes: int, config: ShapeConfig = ShapeConfig(), names: list[str] | None = None,
                 generator: torch.Generator | None = None, num_local: int | None = None,
                 skeleton: str = HUMAN.name):  # fmt: skip
        super().__init__()
        self.skeleton = str(skeleton)
        #: The blend weights' share when ``P`` is fused with a pose module's (``predict_parts(fuse=)``),
        #: chosen for this module's head (a checkpoint's ``part_fuse_weight``; 1/2 before it was kept).
        self.part_fuse_weight = DEFAULT_PART_FUSE_WEIGHT
        if num_shapes < 1:
            raise ValueError(f"num_shapes must be >= 1, got {num_shapes}")
        if names is not None and len(names) != num_shapes:
            raise ValueError(f"{len(names)} names for {num_shapes} shapes")
        self.config = config
        self.decoder = ShapeDecoder(config)
        self.codes = nn.Embedding(num_shapes, config.code_dim)
        with torch.no_grad():
            self.codes.weight.copy_(
                torch.randn(num_shapes, config.code_dim, generator=generator) * config.code_init_std
            )
        self.names = list(names) if names is not None else [str(i) for i in range(num_shapes)]
        self.local_codes: nn.Embedding | None = None
        if config.local_resolution:
            n_local = num_shapes if num_local is None else int(num_local)
            # sparse: a step touches the grids of its batch only (SparseAdam updates those rows).
            self.local_codes = nn.Embedding(n_local, config.local_size, sparse=True)
            with torch.no_grad():
                self.local_codes.weight.copy_(
                    torch.randn(n_local, config.local_size, generator=generator) * config.code_init_std
                )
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
# Checkpoints
# --------------------------------------------------------------------------------------------------


#: The committed shape checkpoints (files under ``checkpoints/``) by the short names the tables
#: use: the paper's recipe (``P`` supervised on the humans only, ``--part-supervision humans``),
#: the "w/o inv" ablation of the committed recipe, and the committed module.
COMMITTED_CHECKPOINTS = {
    "humans-only P": "shape_humans_parts.pt",
    "w/o inv": "shape_wo_inv.pt",
    "full": "shape.pt",
    "synthetic P": "shape_synthetic_parts.pt",
}

#: ``part_fuse_weight`` of a checkpoint that does not store one (the geometric mean, sqrt(P q)).
DEFAULT_PART_FUSE_WEIGHT = 0.5

#: Parameters a part-head variant leaves to its base module (everything but ``P``).
_HEAD_PREFIX = "decoder.part_head."


def trunk_key(model: ShapeAutoDecoder, ignore: tuple[str, ...] = (_HEAD_PREFIX,)) -> str:
    """16 hex digits of SHA-256 over every parameter and buffer whose name starts with none of
    ``ignore``: the identity of what a module computes apart from those heads."""
    import hashlib

    h = hashlib.sha256()
    for name, t in sorted(model.state_dict().items()):
        if name.startswith(ignore):
            continue
        h.update(name.encode())
        h.update(np.ascontiguousarray(t.detach().cpu().numpy()).tobytes())
    return h.hexdigest()[:16]


def part_head_variant(base_path: str | Path, model: ShapeAutoDecoder, ckpt: dict, **extra) -> dict:
    """A checkpoint holding only ``model``'s part head ``P`` over the module at ``base_path``
    (repo-relative when under the repo): :func:`load_shape_model` loads the base and puts this head
    on it, after checking that the base still computes everything else as ``model`` does. A
    part-head fine-tune's earlier head kept as a table row costs its head's size, not the module's.

    Parameters
    ----------
    ckpt : ``model``'s checkpoint dict (its config, names and fine-tune record are kept).
    extra : further entries (e.g. ``command``).
    """
    from zptlib import REPO_ROOT

    base = Path(base_path).resolve()
    rel = base.relative_to(REPO_ROOT) if base.is_relative_to(REPO_ROOT) else base
    head = {k: v.detach().clone() for k, v in model.state_dict().items() if k.startswith(_HEAD_PREFIX)}
    # The keys every checkpoint has (zptlib.io.checkpoint), the base's: the variant is its module
    # with another head, loaded with the base's record apart from the head's own.
    keep = {k: ckpt[k] for k in ("config", "names", "data_manifest_hash", "command", "final_losses", "history",
                                 "part_finetune", "part_fuse_weight") if k in ckpt}  # fmt: skip
    return {**keep, "kind": "shape", "part_head_of": str(rel), "trunk_key": trunk_key(model),
            "state_dict": head, **extra}  # fmt: skip


def load_shape_model(path: str | Path, device: str | torch.device = "cpu") -> tuple[ShapeAutoDecoder, dict]:
    """Load a checkpoint written by :mod:`zptlib.train.train_shape`: ``(model in eval mode, checkpoint dict)``.

    A part-head variant (:func:`part_head_variant`) loads its base module with its own ``P``; it is
    refused if the base no longer computes the rest as the variant's module did."""
    ckpt = ckpt_io.load_checkpoint(
        path, "shape", device=device, hint="train one with `python -m zptlib.train.train_shape`"
    )
    if ckpt.get("part_head_of"):
        from zptlib import REPO_ROOT

        base_path = Path(ckpt["part_head_of"])
        model, base = load_shape_model(
            base_path if base_path.is_absolute() else REPO_ROOT / base_path, device
        )
        if trunk_key(model) != ckpt["trunk_key"]:
            raise ValueError(
                f"{path}: a part head for {ckpt['part_head_of']} as it was (trunk {ckpt['trunk_key']}), "
                f"but that module now computes other embeddings (trunk {trunk_key(model)})"
            )
        model.decoder.part_head.load_state_dict(
            {k.removeprefix(_HEAD_PREFIX): v for k, v in ckpt["state_dict"].items()}
        )
        model.part_fuse_weight = float(ckpt.get("part_fuse_weight", DEFAULT_PART_FUSE_WEIGHT))
        return model.eval(), {**base, **{k: v for k, v in ckpt.items() if k != "state_dict"}}
    cfg = ckpt_io.config_from_dict(ShapeConfig, ckpt["config"]["model"])
    n = ckpt["state_dict"]["codes.weight"].shape[0]
    n_local = (
        ckpt["state_dict"]["local_codes.weight"].shape[0]
        if "local_codes.weight" in ckpt["state_dict"]
        else None
    )
    skeleton = (ckpt["config"].get("train") or {}).get("skeleton", HUMAN.name)
    model = ShapeAutoDecoder(n, cfg, names=ckpt.get("names"), num_local=n_local, skeleton=skeleton)
    model.load_state_dict(ckpt["state_dict"])
    model.part_fuse_weight = float(ckpt.get("part_fuse_weight", DEFAULT_PART_FUSE_WEIGHT))
    return model.to(device).eval(), ckpt


def model_config_dict(config: ShapeConfig) -> dict:
    """``asdict`` of a :class:`ShapeConfig` (what a checkpoint stores)."""
    return asdict(config)
