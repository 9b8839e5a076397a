"""Volume-based test-time training (paper Sec. 4.3): fine-tune a copy of ``M`` on one character.

``M`` (:mod:`zptlib.pose_deform`) was trained on characters unlike an unseen stylized one; applied
zero-shot it distorts the surface and misses rare poses. Test-time training adapts a *copy* of
it, per character and target pose (or a batch of poses), for a few Adam steps on

    ``L_T = lambda_v L_v + lambda_e L_e + lambda_dr L_dr``   (paper: 0.05, 0.01, 1; lr 5e-3, 20 steps)

- ``L_v`` (:func:`volume_loss`, the paper's Eq. 4): pairs of surface points of the character
  inside the same predicted part keep their distance -- a proxy for each part's volume;
- ``L_e`` (:func:`edge_loss`): the deformed character's edges keep their rest lengths;
- ``L_dr`` (:func:`zptlib.pose_deform.deformation_loss`, Eq. 5): the source avatar, with its own
  shape code, is deformed to its known posed mesh: keeps ``M`` faithful to the driving pose.

The checkpoint's module is never modified (:func:`adapt` works on a deep copy). The
parts come from the shape module (:func:`zptlib.shape_fit.predict_parts`); ``use_volume=False`` is
the paper's "w/o v" ablation.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from zptlib import mesh as meshlib
from zptlib.pose_deform import PoseDeformation, deformation_loss, shape_features
from zptlib.shape import normalize_points

__all__ = ["TTTConfig", "volume_loss", "edge_loss", "same_part_pairs", "DrivingPair", "TTTResult",
           "adapt"]  # fmt: skip


@dataclass(frozen=True)
class TTTConfig:
    """Settings of :func:`adapt` (the paper's Sec. 4.3 and supplementary).

    Attributes
    ----------
    iterations, lr : Adam steps and learning rate (paper: 20, 5e-3).
    w_volume, w_edge, w_driving : ``lambda_v``, ``lambda_e``, ``lambda_dr`` (paper: 0.05, 0.01, 1).
    use_volume : the volume term (False: the "w/o v" ablation).
    volume_pairs : same-part point pairs per pose and step.
    surface_points : surface samples of the character the pairs are drawn from.
    edges : edges of the character per pose and step for ``L_e`` (0: all of them).
    driving_points : source-avatar vertices per pose and step for ``L_dr``.
    seed : seeds the samples and the draws (same seed, same result).
    """

    iterations: int = 20
    lr: float = 5e-3
    w_volume: float = 0.05
    w_edge: float = 0.01
    w_driving: float = 1.0
    use_volume: bool = True
    volume_pairs: int = 4096
    surface_points: int = 8192
    edges: int = 4096
    driving_points: int = 2048
    seed: int = 0

    def __post_init__(self):
        if self.iterations < 0:
            raise ValueError(f"iterations must be >= 0, got {self.iterations}")
        for name in ("volume_pairs", "surface_points", "driving_points"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("lr", "w_volume", "w_edge", "w_driving"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


# --------------------------------------------------------------------------------------------------
# Losses (pure functions)
# --------------------------------------------------------------------------------------------------


def volume_loss(x_i: torch.Tensor, x_j: torch.Tensor, dx_i: torch.Tensor, dx_j: torch.Tensor) -> torch.Tensor:
    """The volume-preserving loss, paper Eq. 4, over pairs of points of the same part:

    ``L_v = mean_(i,j) ( ||x_i - x_j|| - ||(x_i + dx_i) - (x_j + dx_j)|| )^2``

    (the paper sums over parts and pairs; the mean keeps ``lambda_v`` independent of the number
    of pairs). A rigid motion of each part gives 0; a uniform scale by ``s`` gives
    ``(s - 1)^2 mean ||x_i - x_j||^2``.

    Parameters
    ----------
    x_i, x_j : (..., P, 3) float rest points of the pairs.
    dx_i, dx_j : (..., P, 3) float their predicted offsets.

    Returns
    -------
    () float.
    """
    if not (x_i.shape == x_j.shape == dx_i.shape == dx_j.shape) or x_i.shape[-1] != 3:
        raise ValueError("x_i, x_j, dx_i and dx_j must all have the same shape (..., P, 3)")
    rest = (x_i - x_j).norm(dim=-1)
    posed = ((x_i + dx_i) - (x_j + dx_j)).norm(dim=-1)
    return ((rest - posed) ** 2).mean()


def edge_loss(
    rest: torch.Tensor, pred: torch.Tensor, edges: torch.Tensor, eps: float = 1e-12
) -> torch.Tensor:
    """The edge loss (3D-CODED, NPT, SPT): the deformed mesh keeps its rest edge lengths,

    ``L_e = mean_(i,j) in E ( ||p_i - p_j|| / ||v_i - v_j|| - 1 )^2``

    with ``v`` the rest and ``p`` the deformed vertices; relative, so it does not depend on the
    mesh's scale or resolution. 0 for any rigid motion; 1 for a uniform 2x scale.

    Parameters
    ----------
    rest : (V, 3) or (B, V, 3) float rest vertices.
    pred : (B, V, 3) or (V, 3) float deformed vertices.
    edges : (E, 2) int64 vertex pairs (degenerate rest edges, shorter than ``eps``, are skipped).

    Returns
    -------
    () float.
    """
    if edges.ndim != 2 or edges.shape[1] != 2:
        raise ValueError(f"edges must have shape (E, 2), got {tuple(edges.shape)}")
    e_rest = (rest[..., edges[:, 0], :] - rest[..., edges[:, 1], :]).norm(dim=-1)
    e_pred = (pred[..., edges[:, 0], :] - pred[..., edges[:, 1], :]).norm(dim=-1)
    ratio = e_pred / e_rest.clamp_min(eps)
    return ((ratio - 1.0) ** 2)[torch.broadcast_to(e_rest > eps, ratio.shape)].mean()


def same_part_pairs(labels, n_pairs: int, generator: torch.Generator) -> torch.Tensor:
    """Pairs of indices with the same label: ``(n_pairs, 2) int64``.

    Parts are drawn in proportion to their number of samples (so a pair is a uniform draw among
    same-part pairs, up to the part sizes' squares); parts with a single sample are skipped.

    Parameters
    ----------
    labels : (N,) int part label per sample.
    n_pairs : pairs to draw.
    generator : the draws' randomness.
    """
    lab = torch.as_tensor(np.asarray(labels), dtype=torch.int64)
    counts = torch.bincount(lab)
    usable = torch.nonzero(counts >= 2)[:, 0]
    if len(usable) == 0:
        raise ValueError("no part has two samples: cannot draw same-part pairs")
    order = torch.argsort(lab, stable=True)
    starts = torch.cumsum(counts, 0) - counts
    part = usable[torch.multinomial(counts[usable].double(), n_pairs, replacement=True, generator=generator)]
    n = counts[part]
    a = (torch.rand(n_pairs, generator=generator) * n).long().clamp_max(n - 1)
    # The second index differs from the first: an offset in [1, n - 1] modulo the part size.
    b = (a + 1 + (torch.rand(n_pairs, generator=generator) * (n - 1)).long().clamp_max(n - 2)) % n
    return torch.stack([order[starts[part] + a], order[starts[part] + b]], dim=1)


# --------------------------------------------------------------------------------------------------
# The procedure
# --------------------------------------------------------------------------------------------------


@dataclass
class DrivingPair:
    """The source avatar at rest and in the target pose(s): the supervision of ``L_dr``.

    Attributes
    ----------
    rest : (Vs, 3) float rest vertices (canonical metres).
    posed : (B, Vs, 3) float the same vertices in each target pose (zero root translation).
    code : (d,) float its shape code (fitted with the shape module the pose module was trained on).
    local : its local grid, or None.
    """

    rest: np.ndarray
    posed: np.ndarray
    code: torch.Tensor
    local: torch.Tensor | None = None


@dataclass
class TTTResult:
    """Result of :func:`adapt`.

    Attributes
    ----------
    model : the fine-tuned copy of ``M`` (the input module is unchanged).
    history : per step, ``"total"``, ``"volume"``, ``"edge"`` and ``"driving"`` (the weighted total
        and the three unweighted terms).
    seconds : wall time.
    """

    model: PoseDeformation
    history: dict[str, list[float]] = field(repr=False)
    seconds: float


def _points_labels(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, n: int, seed: int):
    from zptlib.sampling import sample_surface

    s = sample_surface(vertices, faces, n, seed=seed)
    pts = np.asarray(s.points(vertices, faces), dtype=np.float32)
    # A sample takes the label of its triangle's corner with the largest barycentric weight.
    corner = faces[s.face, np.argmax(s.bary, axis=1)]
    return pts, np.asarray(labels)[corner]


def adapt(
    model: PoseDeformation,
    vertices,
    faces,
    code,
    pose_codes,
    part_labels,
    driving: DrivingPair,
    *,
    config: TTTConfig = TTTConfig(),
    shape_model=None,
    local=None,
    height: float | None = None,
    progress: bool = False,
) -> TTTResult:
    """Fine-tune a copy of ``M`` on one character for one or more target poses (the batched mode).

    Parameters
    ----------
    model : the pose deformation module (not modified).
    vertices, faces : (V, 3) float rest vertices (canonical metres) and (F, 3) int faces of the character.
    code : (d,) float its fitted shape code; ``local`` its local grid (or None).
    pose_codes : (B, 32) or (32,) float target pose codes.
    part_labels : (V,) int predicted part per vertex (:func:`zptlib.shape_fit.predict_parts`).
    driving : the source avatar's rest and posed meshes for the same B poses, and its code.
    config : :class:`TTTConfig`.
    shape_model : the shape module, when ``model`` reads it.
    height : the character's rest height (default: its Y extent).
    progress : show a tqdm bar.

    Returns
    -------
    :class:`TTTResult`; deform with ``zptlib.pose_deform.deform(result.model, ...)``.
    """
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    v = np.asarray(vertices, dtype=np.float32)
    f = np.asarray(faces, dtype=np.int64)
    meshlib.validate_mesh(v, f, what="character")
    labels = np.asarray(part_labels)
    if labels.shape != (len(v),):
        raise ValueError(f"part_labels must have shape ({len(v)},), got {labels.shape}")
    m = torch.as_tensor(np.asarray(pose_codes, dtype=np.float32)).reshape(-1, model.config.pose_dim)
    B = m.shape[0]
    src_rest = np.asarray(driving.rest, dtype=np.float32)
    src_posed = np.asarray(driving.posed, dtype=np.float32).reshape(-1, *src_rest.shape)
    if src_posed.shape[0] != B:
        raise ValueError(f"driving.posed holds {src_posed.shape[0]} poses for {B} pose codes")
    cfg = config
    h = float(height) if height is not None else meshlib.height(v)
    hs = meshlib.height(src_rest)
    gen = torch.Generator().manual_seed(cfg.seed)

    adapted = copy.deepcopy(model)
    adapted.train()
    params = adapted.trainable_parameters()
    opt = torch.optim.Adam(params, lr=cfg.lr)

    pts, pts_labels = _points_labels(v, f, labels, cfg.surface_points, cfg.seed)
    x_pts = normalize_points(torch.as_tensor(pts), h)
    x_v = normalize_points(torch.as_tensor(v), h)
    edges = torch.as_tensor(meshlib.unique_edges(f, len(v)), dtype=torch.int64)
    x_src = normalize_points(torch.as_tensor(src_rest), hs)
    dx_src = torch.as_tensor((src_posed - src_rest[None]) / hs)
    s = torch.as_tensor(code, dtype=torch.float32).reshape(1, -1).expand(B, -1)
    s_src = torch.as_tensor(driving.code, dtype=torch.float32).reshape(1, -1).expand(B, -1)
    z = None if local is None else torch.as_tensor(local, dtype=torch.float32)[None].expand(B, *local.shape)
    z_src = None
    if driving.local is not None:
        z_src = torch.as_tensor(driving.local, dtype=torch.float32)[None].expand(B, *driving.local.shape)

    def offsets(x: torch.Tensor, codes: torch.Tensor, grids) -> torch.Tensor:
        feats = shape_features(shape_model, x, codes, grids, adapted.config)
        return adapted(x, codes, m, features=feats)

    history: dict[str, list[float]] = {"total": [], "volume": [], "edge": [], "driving": []}
    for _ in tqdm(range(cfg.iterations), desc="test-time training", disable=not progress, leave=False):
        terms = {}
        parts = []
        if cfg.use_volume and cfg.w_volume > 0:
            pairs = same_part_pairs(pts_labels, cfg.volume_pairs, gen)
            xi, xj = x_pts[pairs[:, 0]], x_pts[pairs[:, 1]]
            d = offsets(torch.cat([xi, xj])[None].expand(B, -1, -1), s, z)
            P = len(pairs)
            terms["volume"] = volume_loss(xi.expand(B, -1, -1), xj.expand(B, -1, -1), d[:, :P], d[:, P:])
            parts.append(cfg.w_volume * terms["volume"])
        if cfg.w_edge > 0:
            e = edges
            if cfg.edges and len(edges) > cfg.edges:
                e = edges[torch.randperm(len(edges), generator=gen)[: cfg.edges]]
            used, inv = torch.unique(e, return_inverse=True)
            xe = x_v[used]
            d = offsets(xe[None].expand(B, -1, -1), s, z)
            terms["edge"] = edge_loss(xe, xe[None] + d, inv.reshape(-1, 2))
            parts.append(cfg.w_edge * terms["edge"])
        if cfg.w_driving > 0:
            idx = torch.randint(len(x_src), (cfg.driving_points,), generator=gen)
            d = offsets(x_src[idx][None].expand(B, -1, -1), s_src, z_src)
            terms["driving"] = deformation_loss(d, dx_src[:, idx])
            parts.append(cfg.w_driving * terms["driving"])
        if not parts:
            break
        total = torch.stack(parts).sum()
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()
        history["total"].append(float(total.detach()))
        for k in ("volume", "edge", "driving"):
            history[k].append(float(terms[k].detach()) if k in terms else float("nan"))
    adapted.eval()
    return TTTResult(adapted, history, time.perf_counter() - t0)
