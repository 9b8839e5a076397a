"""Volume-based test-time training (paper Sec. 4.3): fine-tune a copy of ``M`` on one character.

``M`` (:mod:`zptlib.models.pose_deform`) was trained on characters unlike an unseen stylized one; applied
zero-shot it distorts the surface and misses rare poses. Test-time training adapts a *copy* of
it, per character and target pose (or a batch of poses), for a few Adam steps on

    ``L_T = lambda_v L_v + lambda_e L_e + lambda_dr L_dr``   (paper: 0.05, 0.01, 1; lr 5e-3, 20 steps)

- ``L_v`` (:func:`volume_loss`, the paper's Eq. 4): pairs of surface points of the character
  inside the same predicted part keep their distance -- a proxy for each part's volume;
- ``L_e`` (:func:`edge_loss`): the deformed character's edges keep their rest lengths;
- ``L_dr`` (:func:`zptlib.models.pose_deform.deformation_loss`, Eq. 5): the source avatar, with its own
  shape code, is deformed to its known posed mesh: keeps ``M`` faithful to the driving pose.

The checkpoint's module is never modified (:func:`adapt` works on a deep copy). The
parts come from the shape module (:func:`zptlib.fitting.shape_fit.predict_parts`); ``use_volume=False`` is
the paper's "w/o v" ablation. :func:`prepare` does the pose-independent work once per character
(surface samples, edges, and with ``tune != "all"`` the frozen point side of ``M``), so a clip
adapted pose by pose pays it once.

Defaults (:class:`TTTConfig`): the paper's weights and 20 steps, but lr 3e-5, not 5e-3 (Adam
moves every weight by about ``lr`` whatever the gradient, and ``M`` starts at a small ``L_dr``), 256
volume pairs, edges and driving points per step; beyond the paper, the target pose codes are fitted
by ``L_dr`` beside the weights (``pose_code_lr``; 0 is the paper's TTT). Chosen on ``stylized-val``
with ``benchmarks/choose_ttt.py``, never on a test set: docs/design_notes.md, "Test-time training"
and "Test-time training defaults".
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from zptlib.fitting.adam import Adam
from zptlib.core import mesh as meshlib
from zptlib.models.fitted_character import FittedCharacter
from zptlib.models.joints import point_masses
from zptlib.models.pose_deform import PoseDeformation, PointTerms, deformation_loss, shape_features
from zptlib.models.shape import normalize_points

__all__ = ["TTTConfig", "TUNE_MODES", "volume_loss", "edge_loss", "same_part_pairs", "DrivingPair", "TTTResult",
           "TTTSetup", "tuned_parameters", "prepare", "adapt", "PoseBatching", "PosedCharacter",
           "pose_with_ttt"]  # fmt: skip


#: What :func:`adapt` fine-tunes (:attr:`TTTConfig.tune`).
TUNE_MODES = ("all", "pose", "transforms")


@dataclass(frozen=True)
class TTTConfig:
    """Settings of :func:`adapt` (the paper's Sec. 4.3 and supplementary).

    Attributes
    ----------
    iterations, lr : Adam steps and learning rate (paper: 20, 5e-3; lr 3e-5 here, chosen on
        stylized-val: the module docstring).
    w_volume, w_edge, w_driving : ``lambda_v``, ``lambda_e``, ``lambda_dr`` (paper: 0.05, 0.01, 1).
    use_volume : the volume term (False: the "w/o v" ablation).
    volume_pairs : same-part point pairs per step (shared by the poses of a batch).
    surface_points : surface samples of the character the pairs are drawn from.
    edges : edges of the character per step for ``L_e`` (0: all of them).
    driving_points : source-avatar vertices per step for ``L_dr``.
    tune : what is fine-tuned: ``"all"`` (every trainable parameter of ``M``, the paper),
        ``"pose"`` (what sees the pose: the transform net, the pivots and the residual MLP past its
        point layer; the part weights and point features stay, so they are computed once per
        character) or ``"transforms"`` (the transform net and the pivots only).
    pose_code_lr : Adam rate of the target pose codes ``m``, fitted by ``L_dr`` alone (through
        ``M`` and the frozen prior decoder) beside the weights; 0 keeps the codes as given (the
        paper). The codes come from a fit of the prior's joints to the source avatar, which is not
        what ``M`` reads off them; moving ``m`` (one code per pose, shared by the avatar and the
        character) corrects that in the code rather than in weights shared by both shapes.
        Default 1e-2, chosen on stylized-val (module docstring).
        :attr:`TTTResult.pose_codes` holds the codes to deform with.
    seed : seeds the samples and the draws (same seed, same result).
    """

    iterations: int = 20
    lr: float = 3e-5
    w_volume: float = 0.05
    w_edge: float = 0.01
    w_driving: float = 1.0
    use_volume: bool = True
    volume_pairs: int = 256
    surface_points: int = 2048
    edges: int = 256
    driving_points: int = 256
    tune: str = "all"
    pose_code_lr: float = 1e-2
    seed: int = 0

    def __post_init__(self):
        if self.iterations < 0:
            raise ValueError(f"iterations must be >= 0, got {self.iterations}")
        for name in ("volume_pairs", "surface_points", "driving_points"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.edges < 0:
            raise ValueError(f"edges must be >= 0, got {self.edges}")
        for name in ("lr", "w_volume", "w_edge", "w_driving", "pose_code_lr"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.tune not in TUNE_MODES:
            raise ValueError(f"tune must be one of {TUNE_MODES}, got {self.tune!r}")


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
    seconds : wall time (including :func:`prepare` when no ``setup`` was given).
    pose_codes : (B, 32) float32 the pose codes to deform with: the given ones, or with
        ``pose_code_lr > 0`` the ones fitted beside the weights.
    """

    model: PoseDeformation
    history: dict[str, list[float]] = field(repr=False)
    seconds: float
    pose_codes: torch.Tensor = field(repr=False, default=None)


def _points_labels(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, n: int, seed: int):
    from zptlib.core.sampling import sample_surface

    s = sample_surface(vertices, faces, n, seed=seed)
    pts = np.asarray(s.points(vertices, faces), dtype=np.float32)
    # A sample takes the label of its triangle's corner with the largest barycentric weight.
    corner = faces[s.face, np.argmax(s.bary, axis=1)]
    return pts, np.asarray(labels)[corner]


def tuned_parameters(model: PoseDeformation, tune: str) -> list[nn.Parameter]:
    """The parameters :func:`adapt` fine-tunes for ``tune`` (see :class:`TTTConfig`)."""
    if tune not in TUNE_MODES:
        raise ValueError(f"tune must be one of {TUNE_MODES}, got {tune!r}")
    if tune == "all":
        return model.trainable_parameters()
    if model.config.head == "mlp":
        if tune == "transforms":
            raise ValueError("tune='transforms' needs the 'parts' head (the 'mlp' head has no transforms)")
        mods = [model.net.rest] + ([model.net.pair] if model.net.pair is not None else [])
    else:
        if model.config.kinematic and (tune == "transforms" or model.residual is None):
            raise ValueError(
                f"tune={tune!r} has nothing to tune in a kinematic module: its transforms are the pose's "
                "own rotations about the character's joints (tune='all' tunes its blend weights)"
            )
        mods = model.transform_modules()
        if tune == "pose":
            mods += [model.residual.rest] + ([model.residual.pair] if model.residual.pair is not None else [])
    return [p for mod in mods for p in mod.parameters() if p.requires_grad]


@dataclass
class _Pool:
    """Rest points of one term, normalised, with their code; ``terms`` is the pose-independent
    part of ``M`` at every point when the point side is frozen (computed once, shared by poses)."""

    x: torch.Tensor  # (N, 3)
    code: torch.Tensor  # (1, d)
    local: torch.Tensor | None  # (1, C, R, R, R)
    terms: PointTerms | None = None
    joints: torch.Tensor | None = None  # (K, 3) rest joints of a kinematic module, normalised


@dataclass
class TTTSetup:
    """The pose-independent work of :func:`adapt` for one character and one driving avatar (see
    :func:`prepare`): re-used by every pose (or batch of poses) adapted with the same ``model``
    and ``config``.

    Attributes
    ----------
    model : the module the setup was computed with (``adapt`` refuses another one).
    config : the :class:`TTTConfig` it was computed for.
    character : the character's points: its S surface samples, then its V vertices (normalised).
    surface_samples : S.
    surface_labels : (S,) int64 part label of each surface sample.
    edges : (E, 2) int64 unique edges of the character.
    driving : the source avatar's rest vertices (normalised), with its code.
    driving_rest : (Vs, 3) float32 the source avatar's rest vertices (metres).
    driving_height : its height.
    seconds : wall time of :func:`prepare`.
    """

    model: PoseDeformation = field(repr=False)
    config: TTTConfig
    character: _Pool = field(repr=False)
    surface_samples: int
    surface_labels: torch.Tensor = field(repr=False)
    edges: torch.Tensor = field(repr=False)
    driving: _Pool = field(repr=False)
    driving_rest: np.ndarray = field(repr=False)
    driving_height: float
    seconds: float


def _pool(model, shape_model, x: torch.Tensor, code, local, frozen: bool) -> _Pool:
    s = torch.as_tensor(code, dtype=torch.float32).reshape(1, -1)
    if s.shape[1] != model.config.code_dim:
        raise ValueError(f"shape code must have {model.config.code_dim} numbers, got {s.shape[1]}")
    z = None if local is None else torch.as_tensor(local, dtype=torch.float32)[None]
    pool = _Pool(x, s, z)
    if frozen:
        with torch.no_grad():
            pool.terms = _terms(model, shape_model, pool, None)
    return pool


def _terms(model, shape_model, pool: _Pool, idx) -> PointTerms:
    """Point terms (1, n, .) at ``pool.x[idx]`` (every point for ``idx=None``)."""
    if pool.terms is not None:
        t = pool.terms
        if idx is None:
            return t
        return PointTerms(t.x[:, idx], t.hidden[:, idx], None if t.weights is None else t.weights[:, idx])
    x = (pool.x if idx is None else pool.x[idx])[None]
    feats = shape_features(shape_model, x, pool.code, pool.local, model.config)
    return model._point_terms(x, pool.code, feats)


def _pool_features(model, shape_model, pool: _Pool, start: int):
    """The shape module's reads at ``pool.x[start:]`` (batch of one), when the module uses them."""
    if shape_model is None or not model.config.needs_shape_module:
        return None
    return shape_features(shape_model, pool.x[None, start:], pool.code, pool.local, model.config)


def prepare(
    model: PoseDeformation,
    character: FittedCharacter,
    driving: DrivingPair,
    *,
    config: TTTConfig = TTTConfig(),
    shape_model=None,
) -> TTTSetup:
    """The pose-independent work of :func:`adapt`: surface samples and their parts, edges,
    normalised points and, when the point side of ``M`` is frozen (``config.tune != "all"``), its
    point terms (features, part weights) at every sample -- computed once per character.

    Parameters are those of :func:`adapt` (``driving.posed`` is not read).

    Returns
    -------
    :class:`TTTSetup`, to pass to :func:`adapt` as ``setup`` for each pose or batch of poses.
    """
    t0 = time.perf_counter()
    v = np.asarray(character.vertices, dtype=np.float32)
    if character.faces is None:
        raise ValueError("test-time training needs the character's faces (FittedCharacter.faces)")
    f = np.asarray(character.faces, dtype=np.int64)
    meshlib.validate_mesh(v, f, what="character")
    if character.parts is None:
        raise ValueError(
            "test-time training needs the character's parts for its volume pairs (FittedCharacter.parts: "
            "zptlib.fitting.shape_fit.predict_parts' labels)"
        )
    labels = np.asarray(character.parts)
    if labels.shape != (len(v),):
        raise ValueError(f"the character's parts must have shape ({len(v)},), got {labels.shape}")
    code, local, height = character.code, character.local, character.height
    src_rest = np.asarray(driving.rest, dtype=np.float32)
    if src_rest.ndim != 2 or src_rest.shape[1] != 3 or len(src_rest) == 0:
        raise ValueError(f"driving.rest must have shape (Vs, 3), got {src_rest.shape}")
    cfg = config
    tuned_parameters(model, cfg.tune)  # rejects a tune mode the head does not have
    frozen = cfg.tune != "all"
    h = float(height) if height is not None else meshlib.height(v)
    hs = meshlib.height(src_rest)
    pts, pts_labels = _points_labels(v, f, labels, cfg.surface_points, cfg.seed)
    edges = torch.as_tensor(meshlib.unique_edges(f, len(v)), dtype=torch.int64)
    x = normalize_points(torch.as_tensor(np.concatenate([pts, v])), h)
    pool = _pool(model, shape_model, x, code, local, frozen)
    src = _pool(model, shape_model, normalize_points(torch.as_tensor(src_rest), hs), driving.code,
                driving.local, frozen)  # fmt: skip
    if model.config.kinematic:
        # The joints the kinematic head moves each mesh about, read once from the weights of the
        # module as given (the character's vertices weighted by area; the avatar's vertices alike).
        pool.joints = model.estimate_joints(x[len(pts) :], point_masses(v, f), pool.code[0],
                                            _pool_features(model, shape_model, pool, len(pts)))  # fmt: skip
        src.joints = model.estimate_joints(src.x, point_masses(src_rest), src.code[0],
                                           _pool_features(model, shape_model, src, 0))  # fmt: skip
    return TTTSetup(model, cfg, pool, len(pts), torch.as_tensor(pts_labels, dtype=torch.int64), edges,
                    src, src_rest, hs, time.perf_counter() - t0)  # fmt: skip


def adapt(
    model: PoseDeformation,
    character: FittedCharacter,
    pose_codes,
    driving: DrivingPair,
    *,
    config: TTTConfig = TTTConfig(),
    shape_model=None,
    setup: TTTSetup | None = None,
    poses=None,
    progress: bool = False,
) -> TTTResult:
    """Fine-tune a copy of ``M`` on one character for one or more target poses (the batched mode:
    one run for B poses, the point samples shared by them).

    Parameters
    ----------
    model : the pose deformation module (not modified).
    character : the :class:`~zptlib.models.fitted_character.FittedCharacter` (rest mesh in canonical
        metres with its faces, shape fit, parts).
    pose_codes : (B, 32) or (32,) float target pose codes.
    driving : the source avatar's rest and posed meshes for the same B poses, and its code.
    config : :class:`TTTConfig`.
    shape_model : the shape module, when ``model`` reads it.
    setup : :func:`prepare` of the same model, character, driving avatar and config, to re-use over
        several calls (default: computed here).
    poses : (B, J, 3) float axis-angle rotations of the source for the B poses, moving a
        ``kinematic`` module's joints instead of the decoded codes
        (:meth:`~zptlib.models.pose_deform.PoseDeformation.pose_features`); the codes are then not tuned
        (``pose_code_lr`` is ignored: they no longer move anything).
    progress : show a tqdm bar.

    Returns
    -------
    :class:`TTTResult`; deform with
    ``zptlib.models.deform_mesh.deform(result.model, character, result.pose_codes)`` (and the same ``poses``).
    """
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    cfg = config
    if setup is None:
        setup = prepare(model, character, driving, config=cfg, shape_model=shape_model)
    elif setup.model is not model or setup.config != cfg:
        raise ValueError("setup was prepared for another model or config: call prepare() again")
    m = torch.as_tensor(np.asarray(pose_codes, dtype=np.float32)).reshape(-1, model.config.pose_dim)
    B = m.shape[0]
    src_rest = setup.driving_rest
    src_posed = np.asarray(driving.posed, dtype=np.float32).reshape(-1, *src_rest.shape)
    if src_posed.shape[0] != B:
        raise ValueError(f"driving.posed holds {src_posed.shape[0]} poses for {B} pose codes")
    dx_src = torch.as_tensor((src_posed - src_rest[None]) / setup.driving_height)
    gen = torch.Generator().manual_seed(cfg.seed)

    adapted = copy.deepcopy(model)
    adapted.train()
    trainable = {id(p) for p in adapted.trainable_parameters()}
    params = tuned_parameters(adapted, cfg.tune)
    keep = {id(p) for p in params}
    for p in adapted.parameters():
        p.requires_grad_(id(p) in keep)
    groups = [{"params": params, "lr": cfg.lr}]
    if poses is not None:
        poses = np.asarray(poses, dtype=np.float32).reshape(B, -1, 3)
    tune_code = cfg.pose_code_lr > 0 and poses is None
    if tune_code:
        m = m.clone().requires_grad_(True)
        groups.append({"params": [m], "lr": cfg.pose_code_lr})
    # torch.optim.Adam's update bit for bit, without its step wrapper's 1.8 s torch._dynamo import.
    opt = Adam(groups)
    with torch.no_grad():
        pose_feats = adapted.pose_features(m, poses)  # the frozen prior's decoding of m: once, not per step

    use_volume = cfg.use_volume and cfg.w_volume > 0

    def offsets(pool: _Pool, idx, feats) -> torch.Tensor:
        terms = _terms(adapted, shape_model, pool, idx)
        return adapted._combine(terms, pool.code.expand(B, -1), feats, None, pool.joints).offset

    S, n_src = setup.surface_samples, len(setup.driving.x)
    history: dict[str, list[float]] = {"total": [], "volume": [], "edge": [], "driving": []}
    for _ in tqdm(range(cfg.iterations), desc="test-time training", disable=not progress, leave=False):
        # The character's volume samples and edge vertices go through M in one call (one
        # transform net, one point pass), the source avatar's points in a second (another code).
        idx, P, E = [], 0, 0
        if use_volume:
            pairs = same_part_pairs(setup.surface_labels, cfg.volume_pairs, gen)
            P = len(pairs)
            idx.append(pairs.T.reshape(-1))  # first points, then second points
        if cfg.w_edge > 0:
            e = setup.edges
            if cfg.edges and len(e) > cfg.edges:
                e = e[torch.randint(len(e), (cfg.edges,), generator=gen)]
            used, inv = torch.unique(e, return_inverse=True)
            idx.append(S + used)
            E = len(used)
        terms, parts = {}, []
        if idx:
            idx = torch.cat(idx)
            x = setup.character.x[idx]
            # The character's terms see m as a constant: only L_dr moves the codes (L_v and L_e
            # would pull them towards the rest pose, which keeps every length).
            d = offsets(setup.character, idx, pose_feats)
            if P:
                xi, xj = x[:P].expand(B, -1, -1), x[P : 2 * P].expand(B, -1, -1)
                terms["volume"] = volume_loss(xi, xj, d[:, :P], d[:, P : 2 * P])
                parts.append(cfg.w_volume * terms["volume"])
            if E:
                xe = x[2 * P :]
                terms["edge"] = edge_loss(xe, xe[None] + d[:, 2 * P :], inv.reshape(-1, 2))
                parts.append(cfg.w_edge * terms["edge"])
        if cfg.w_driving > 0:
            j = None
            if cfg.driving_points < n_src:
                j = torch.randint(n_src, (cfg.driving_points,), generator=gen)
            d = offsets(setup.driving, j, adapted.pose_features(m) if tune_code else pose_feats)
            terms["driving"] = deformation_loss(d, dx_src if j is None else dx_src[:, j])
            parts.append(cfg.w_driving * terms["driving"])
        if not parts:
            break
        total = torch.stack(parts).sum()
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()
        if tune_code:
            with torch.no_grad():
                pose_feats = adapted.pose_features(m)
        history["total"].append(float(total.detach()))
        for k in ("volume", "edge", "driving"):
            history[k].append(float(terms[k].detach()) if k in terms else float("nan"))
    adapted.eval()
    for p in adapted.parameters():
        p.requires_grad_(id(p) in trainable)
    return TTTResult(adapted, history, time.perf_counter() - t0, m.detach().clone())


# --------------------------------------------------------------------------------------------------
# Posing a fitted character: TTT in batches, then deform
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PoseBatching:
    """How :func:`pose_with_ttt` splits a clip.

    Attributes
    ----------
    batch : poses per TTT run (one run tunes a copy of ``M`` for all of them).
    deform_poses : poses deformed at once (memory: ``deform_chunk x deform_poses x hidden`` floats).
    deform_chunk : vertices per chunk of :func:`zptlib.models.deform_mesh.deform`.
    """

    batch: int = 16
    deform_poses: int = 64
    deform_chunk: int = 2048


@dataclass
class PosedCharacter:
    """Result of :func:`pose_with_ttt`.

    Attributes
    ----------
    vertices : (P, V', 3) float32 the deformed output mesh in each pose (canonical metres).
    pose_codes : (P, 32) float32 the codes it was deformed by (TTT's, with ``pose_code_lr``).
    histories : per TTT run, the loss history (:attr:`TTTResult.history`); empty without TTT.
    ttt_seconds : wall time of the preparation and the TTT runs; deform_seconds : of the deformation.
    """

    vertices: np.ndarray
    pose_codes: np.ndarray
    histories: list = field(default_factory=list, repr=False)
    ttt_seconds: float = 0.0
    deform_seconds: float = 0.0


def pose_with_ttt(
    model: PoseDeformation,
    character: FittedCharacter,
    pose_codes,
    driving: DrivingPair | None,
    *,
    config: TTTConfig | None = None,
    shape_model=None,
    poses=None,
    batching: PoseBatching = PoseBatching(),
    on_batch=None,
) -> PosedCharacter:
    """Pose a fitted character: test-time training in batches of poses, each batch's adapted copy of
    ``M`` deforming the output mesh for those poses (paper Sec. 4.3, then Sec. 4.2's deformation).

    The pose-independent work of TTT (:func:`prepare`: samples, edges, frozen point terms) is done once
    for all the batches.

    Parameters
    ----------
    model : the pose deformation module (not modified).
    character : the :class:`~zptlib.models.fitted_character.FittedCharacter` (its ``output`` mesh, when
        given, is the one deformed).
    pose_codes : (P, 32) float target pose codes.
    driving : the source avatar at rest and in the P poses (``posed (P, Vs, 3)``) and its code; None
        without TTT.
    config : :class:`TTTConfig`; None: no test-time training (the module as it is, "w/o TTT").
    shape_model : the shape module, when ``model`` reads it.
    poses : (P, J, 3) float axis-angle source rotations moving a ``kinematic`` module's joints, or None.
    batching : :class:`PoseBatching`.
    on_batch : optional callable ``(poses_done, poses_total)`` after each batch (a progress bar).

    Returns
    -------
    :class:`PosedCharacter`.
    """
    from zptlib.models.deform_mesh import deform

    codes = np.asarray(pose_codes, dtype=np.float32).reshape(-1, model.config.pose_dim)
    P = len(codes)
    rot = None if poses is None else np.asarray(poses, dtype=np.float32).reshape(P, -1, 3)
    ch = character
    out = ch
    if ch.output is not None:
        out_v, out_f, out_parts = ch.output
        out = FittedCharacter(out_v, out_f, ch.code, out_parts, local=ch.local, height=ch.height)
    use_ttt = config is not None
    if use_ttt and driving is None:
        raise ValueError("test-time training needs the driving avatar (driving=DrivingPair(...))")
    t0 = time.perf_counter()
    setup = None
    if use_ttt:
        rest = DrivingPair(driving.rest, np.asarray(driving.posed)[:1], driving.code, driving.local)
        setup = prepare(model, ch, rest, config=config, shape_model=shape_model)
    result = PosedCharacter(np.zeros((P, len(out.vertices), 3), np.float32), codes.copy())
    result.ttt_seconds = time.perf_counter() - t0
    step = batching.batch if use_ttt else max(P, 1)
    for i in range(0, P, step):
        sl = slice(i, min(i + step, P))
        adapted, sub = model, codes[sl]
        sub_rot = None if rot is None else rot[sl]
        if use_ttt:
            t = time.perf_counter()
            drive = DrivingPair(driving.rest, np.asarray(driving.posed)[sl], driving.code, driving.local)
            res = adapt(
                model, ch, sub, drive, config=config, shape_model=shape_model, setup=setup, poses=sub_rot
            )
            adapted, sub = res.model, np.asarray(res.pose_codes, dtype=np.float32)  # the codes TTT fitted
            result.histories.append(res.history)
            result.pose_codes[sl] = sub
            result.ttt_seconds += time.perf_counter() - t
        t = time.perf_counter()
        for j in range(0, len(sub), batching.deform_poses):
            k = slice(j, j + batching.deform_poses)
            with torch.no_grad():
                result.vertices[sl.start + j : sl.start + j + len(sub[k])] = deform(
                    adapted, out, sub[k], shape_model=shape_model,
                    poses=None if sub_rot is None else sub_rot[k], chunk=batching.deform_chunk,
                )  # fmt: skip
        result.deform_seconds += time.perf_counter() - t
        if on_batch is not None:
            on_batch(sl.stop, P)
    return result
