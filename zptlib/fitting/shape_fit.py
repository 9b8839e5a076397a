"""The shape module on an unseen character (paper Sec. 4.1, test time): fit its code with the
decoder frozen, then read its occupancy, its parts and its surface.

- :func:`fit_shape_code`: ``min_s L_O(s) + w ||s||^2 / sigma^2`` (and the local-grid prior) over
  winding-number occupancy samples of the character, the decoder frozen -- DeepSDF's
  "reconstruct" step, a MAP estimate under the same prior the codes were trained with;
- :func:`predict_parts`: ``argmax_k P(F([x, s]))_k`` per vertex, after averaging the
  probabilities over one-ring neighbourhoods (parts are contiguous surface patches);
- :func:`predict_occupancy`, :func:`volumetric_iou`, :func:`reconstruct`: the decoded occupancy,
  its IoU against the mesh and its marching-cubes surface.

The model and its losses are :mod:`zptlib.models.shape`.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from zptlib.core import mesh as meshlib
from zptlib.core.mesh import MAX_SMOOTHING_ROUNDS, smoothing_rounds  # noqa: F401 (their home was here)
from zptlib.core.sampling import OccupancySamplerConfig, bounding_box, occupancy, sample_occupancy_queries
from zptlib.models.shape import (
    ShapeAutoDecoder,
    code_regularization,
    denormalize_points,
    local_regularization,
    normalize_points,
    occupancy_loss,
)

__all__ = ["ShapeFit", "ShapeFitConfig", "PartOptions", "PartPrediction", "Reconstruction", "fit_shape_code", "fit_recipe", "predict_occupancy", "predict_parts",
           "volumetric_iou", "reconstruct"]  # fmt: skip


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
    points : query points drawn at each iteration (the batch size; it grows with a batch schedule).
    """

    code: torch.Tensor
    height: float
    losses: list[float] = field(repr=False)
    iterations: int
    stopped: str
    seconds: float
    sample_seconds: float
    local: torch.Tensor | None = field(default=None, repr=False)
    points: list[int] = field(default_factory=list, repr=False)


@dataclass(frozen=True)
class ShapeFitConfig:
    """Settings of :func:`fit_shape_code` (its docstring has the loss and the stopping rule).

    Attributes
    ----------
    n_queries : size of the labelled query pool.
    points_per_iteration : points drawn per iteration, or a growing tuple of batch sizes (each used
        until its plateau). None: the skeleton's :data:`FIT_DEFAULTS`.
    max_iterations : iteration budget. None: the skeleton's :data:`FIT_DEFAULTS`.
    lr, local_lr : Adam learning rates of ``s`` and of ``z``.
    patience, min_improvement : the plateau rule.
    code_weight : weight of the global code prior.
    local_weight : weight of the local-grid prior. None: the skeleton's :data:`FIT_DEFAULTS`.
    near_fraction : share of the pool drawn near the surface.
    schedule : ``"plateau"`` (a constant rate, the stopping rule) or ``"cosine"`` (the rate decayed to
        0 over ``max_iterations``, which all run; a batch schedule's sizes take equal shares of them).
    average_last : return the mean of the last ``average_last`` iterates (code and local grid)
        instead of the last one (0: the last one).
    """

    n_queries: int = 20000
    points_per_iteration: int | tuple[int, ...] | None = None
    max_iterations: int | None = None
    lr: float = 2e-2
    local_lr: float = 5e-2
    patience: int = 20
    min_improvement: float = 0.01
    code_weight: float = 1e-3
    local_weight: float | None = None
    near_fraction: float = 0.6
    schedule: str = "plateau"
    average_last: int = 0


def fit_shape_code(
    model: ShapeAutoDecoder,
    mesh,
    config: ShapeFitConfig | None = None,
    *,
    seed: int = 0,
    device: str | torch.device = "cpu",
    init: torch.Tensor | None = None,
) -> ShapeFit:
    """Optimise the shape code of an unseen character with the decoder frozen (paper Sec. 4.1).

    Per iteration, on ``B`` points ``x_i`` drawn from a pool of ``n_queries`` winding-number
    labelled queries ``o_i`` (:func:`zptlib.core.sampling.sample_occupancy_queries`, ``near_fraction`` of
    them near the surface, the rest uniform in the padded box)::

        L(s, z) = L_O(s, z) + code_weight * ||s||^2 / sigma^2 + local_weight * L_z(z)

    with ``L_O`` the occupancy BCE (:func:`zptlib.models.shape.occupancy_loss`), ``L_z``
    :func:`zptlib.models.shape.local_regularization` (models with local codes only) and ``sigma`` the
    code prior's std: a MAP estimate under the prior the codes were trained with (DeepSDF's
    "reconstruct" step). ``code_weight`` is training's ``TrainConfig.w_code``; the human module's
    ``local_weight`` is 100 times training's ``w_local``, so that ``s``, which ``P`` and the pose
    module read, carries the coarse shape (chosen on stylized-val: docs/design_notes.md,
    "Shape-code fit").

    Warm start: the mean training code and the mean local grid. Adam with ``lr`` for ``s`` and
    ``local_lr`` for ``z``. Stopping rule (``schedule="plateau"``): after ``patience`` iterations
    without the 10-iteration running mean of the loss dropping by a relative ``min_improvement``
    below its best, or at ``max_iterations``; with a growing batch schedule a plateau moves on to
    the next batch size instead, and only the last size's plateau stops.

    Parameters
    ----------
    model : trained :class:`ShapeAutoDecoder` (not modified).
    mesh : :class:`~zptlib.core.character.Character`, ``(vertices, faces)`` or an object with
        ``.vertices``/``.faces``; rest pose, canonical frame (metres, Y up).
    config : :class:`ShapeFitConfig` (default: its defaults and the skeleton's :data:`FIT_DEFAULTS`).
    seed : seeds the query points and the batches; same seed, same code.
    device : where to run.
    init : optional (d,) initial code instead of the mean code.

    Returns
    -------
    ShapeFit.
    """
    cfg = config if config is not None else ShapeFitConfig()
    defaults = fit_defaults(getattr(model, "skeleton", "human"))
    n_queries, lr, local_lr, patience = cfg.n_queries, cfg.lr, cfg.local_lr, cfg.patience
    min_improvement, code_weight, near_fraction = cfg.min_improvement, cfg.code_weight, cfg.near_fraction
    schedule, average_last = cfg.schedule, cfg.average_last
    points_per_iteration = (
        defaults["points_per_iteration"] if cfg.points_per_iteration is None else cfg.points_per_iteration
    )
    local_weight = defaults["local_weight"] if cfg.local_weight is None else cfg.local_weight
    max_iterations = defaults["max_iterations"] if cfg.max_iterations is None else cfg.max_iterations
    sizes = _batch_sizes(points_per_iteration)
    if n_queries < 1 or max_iterations < 1 or patience < 1:
        raise ValueError("n_queries, max_iterations and patience must be >= 1")
    if not 0.0 <= near_fraction <= 1.0:
        raise ValueError(f"near_fraction must be in [0, 1], got {near_fraction}")
    if average_last < 0:
        raise ValueError(f"average_last must be >= 0, got {average_last}")
    if schedule not in FIT_SCHEDULES:
        raise ValueError(f"schedule must be one of {FIT_SCHEDULES}, got {schedule!r}")
    t0 = time.perf_counter()
    v, f = meshlib.as_mesh(mesh)
    h = meshlib.height(v)
    q = sample_occupancy_queries(
        v, f, n_queries, seed=seed, config=OccupancySamplerConfig(near_fraction=near_fraction)
    )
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
    base_lrs = [g["lr"] for g in opt.param_groups]
    gen = torch.Generator(device="cpu").manual_seed(seed)
    params = list(dec.parameters())
    req = [p.requires_grad for p in params]
    for p in params:
        p.requires_grad_(False)  # frozen decoder: no weight gradients, only the code's
    with torch.no_grad():
        # The encoding and its first-layer product depend on the point alone: once per pool point
        # instead of once per draw (about an eighth of an iteration's time).
        pool_term = dec.point_term(xq[None])
    losses: list[float] = []
    points: list[int] = []
    recent: list[tuple[torch.Tensor, torch.Tensor | None]] = []  # the last iterates, to average
    best, since_best, stopped = float("inf"), 0, "max_iterations"
    stage, stage_start = 0, 0  # index into sizes; first iteration of the stage's running mean
    sigma = model.config.code_sigma
    try:
        for it in range(max_iterations):
            if schedule == "cosine":
                stage = it * len(sizes) // max_iterations  # no plateaus: the sizes share the budget
                # Decaying to 0 averages the batch noise out of the final code: the last iterate
                # is no longer one noisy step of a constant-rate walk around the optimum.
                scale = 0.5 * (1 + np.cos(np.pi * it / max_iterations))
                for g, base in zip(opt.param_groups, base_lrs):
                    g["lr"] = base * scale
            idx = torch.randint(len(xq), (sizes[stage],), generator=gen).to(dev)
            out = dec(xq[idx][None], code[None], None if local is None else local[None], parts=False,
                      inverse=False, point_term=pool_term.index_select(1, idx))  # fmt: skip
            loss = occupancy_loss(out.occupancy_logits[0], oq[idx]) + code_weight * code_regularization(
                code, sigma
            )
            if local is not None:
                loss = loss + local_weight * local_regularization(local, sigma)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if average_last:
                recent.append((code.detach().clone(), None if local is None else local.detach().clone()))
                del recent[:-average_last]
            losses.append(float(loss.detach()))
            points.append(sizes[stage])
            run = float(np.mean(losses[max(stage_start, it - 9) :]))
            if schedule == "cosine":
                continue
            if run < best * (1 - min_improvement):
                best, since_best = run, 0
            else:
                since_best += 1
                if since_best >= patience:
                    if stage + 1 == len(sizes):
                        stopped = "plateau"
                        break
                    # A plateau of a small batch is its gradient noise, not the optimum: a bigger
                    # batch walks on at the same rate with less noise.
                    stage, stage_start, best, since_best = stage + 1, it + 1, float("inf"), 0
    finally:
        for p, r in zip(params, req):
            p.requires_grad_(r)
        dec.train(was_training)
    code_out, local_out = code.detach(), None if local is None else local.detach()
    if recent:
        # The mean of the plateau's iterates: a constant-rate walk's last step carries the batch
        # noise, the average of its last steps much less (Polyak-Ruppert averaging).
        code_out = torch.stack([c for c, _ in recent]).mean(0)
        if local is not None:
            local_out = torch.stack([z for _, z in recent]).mean(0)
    return ShapeFit(code_out.cpu(), h, losses, len(losses), stopped, time.perf_counter() - t0, t_sample,
                    None if local_out is None else local_out.cpu(), points)  # fmt: skip


#: Learning-rate schedules of :func:`fit_shape_code`.
FIT_SCHEDULES = ("plateau", "cosine")


def _batch_sizes(points_per_iteration) -> tuple[int, ...]:
    """``points_per_iteration`` of :func:`fit_shape_code` as a tuple of growing batch sizes."""
    sizes = (points_per_iteration,) if np.ndim(points_per_iteration) == 0 else tuple(points_per_iteration)
    if not sizes or any(int(n) != n or n < 1 for n in sizes):
        raise ValueError(f"points_per_iteration must be positive integers, got {points_per_iteration!r}")
    if any(b <= a for a, b in zip(sizes, sizes[1:])):
        raise ValueError(f"a batch schedule must grow, got {points_per_iteration!r}")
    return tuple(int(n) for n in sizes)


#: The settings of :func:`fit_shape_code` that depend on the shape module's skeleton, each chosen on
#: that skeleton's validation set (docs/design_notes.md, "Shape-code fit").
FIT_DEFAULTS: dict[str, dict] = {
    "human": {"points_per_iteration": (1024, 2048), "local_weight": 1.0, "max_iterations": 150},
    "quadruped": {"points_per_iteration": 2048, "local_weight": 1e-2, "max_iterations": 200},
    # Not chosen on creature-val yet: the quadruped's, the same frame and topology.
    "creature": {"points_per_iteration": 2048, "local_weight": 1e-2, "max_iterations": 200},
}


def fit_defaults(skeleton: str = "human") -> dict:
    """:data:`FIT_DEFAULTS` of a skeleton (a skeleton without its own entry takes the human one's)."""
    return dict(FIT_DEFAULTS.get(str(skeleton), FIT_DEFAULTS["human"]))


def fit_recipe(skeleton: str = "human") -> str:
    """The settings :func:`fit_shape_code` runs with by default for a shape module of ``skeleton``,
    as ``"name=value,..."``: part of the key of every on-disk cache of fitted codes, so that a
    changed default refits instead of returning codes of the old recipe."""
    values = dataclasses.asdict(ShapeFitConfig()) | fit_defaults(skeleton)
    return ",".join(f"{k}={v}" for k, v in values.items())


#: Parameters of a shape module that :func:`fit_shape_code` never reads: the part and inverse heads.
FIT_IGNORES = ("decoder.part_head.", "decoder.inv_head.")


def fit_key(model: ShapeAutoDecoder) -> str:
    """16 hex digits of SHA-256 over every parameter and buffer :func:`fit_shape_code` reads (all but
    :data:`FIT_IGNORES`): the identity of a module's fits in an on-disk cache. A module whose part
    head was fine-tuned (:mod:`zptlib.train.train_parts`) fits exactly as before, so it keeps its fits."""
    from zptlib.models.shape import trunk_key

    return trunk_key(model, FIT_IGNORES)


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
    return code, (float(height) if height is not None else meshlib.height(mesh_v))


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
    out = [
        dec(x[i : i + chunk][None], c, z, parts=False, inverse=False).occupancy_logits[0]
        for i in range(0, len(x), chunk)
    ]
    return torch.cat(out).cpu().numpy() if out else np.zeros(0, np.float32)


@dataclass
class PartPrediction:
    """Predicted parts of a character's vertices.

    Attributes
    ----------
    labels : (V,) int64 part index per vertex: with ``refine`` the registration-refined labels
        (:func:`zptlib.fitting.part_registration.refine_parts`), else ``head_labels``.
    probabilities : (V, K) float32 softmax of ``P`` (before smoothing).
    raw_labels : (V,) int64 per-point argmax of ``P``, without smoothing.
    head_labels : (V,) int64 ``P`` alone: the argmax of the smoothed probabilities after the
        component vote.
    refinement : the :class:`~zptlib.fitting.part_registration.PartRefinement`, or None without ``refine``.
    fused_labels : (V,) int64 with ``fuse``: the same post-processing of the fused probabilities
        (what ``labels`` refines); None without.
    """

    labels: np.ndarray
    probabilities: np.ndarray = field(repr=False)
    raw_labels: np.ndarray = field(repr=False, default=None)
    head_labels: np.ndarray = field(repr=False, default=None)
    refinement: object = field(repr=False, default=None)
    fused_labels: np.ndarray | None = field(repr=False, default=None)


#: Post-processing of :func:`predict_parts`: the smoothing radius as a fraction of the character's
#: height, and the share a component's majority label needs to take the whole component (above 1: no
#: vote). Chosen on ``stylized-val``, the lowest share that lowers no validation family
#: (docs/design_notes.md, "Part post-processing").
PART_SMOOTHING_RADIUS = 0.03
PART_COMPONENT_VOTE = 0.65
#: The component vote leaves alone any piece holding more than this share of the vertices.
PART_VOTE_MAX_COMPONENT = 0.25


@dataclass(frozen=True)
class PartOptions:
    """How :func:`predict_parts` post-processes ``P``'s probabilities (its docstring has the steps).

    Attributes
    ----------
    smooth_radius : one-ring smoothing spread over this share of the height (:data:`PART_SMOOTHING_RADIUS`).
    smooth : exactly this many smoothing rounds instead (None: from ``smooth_radius``).
    component_vote : a connected component whose majority label holds this share takes it
        everywhere (:data:`PART_COMPONENT_VOTE`; above 1: no vote).
    refine : refine with the registered reference (``False``: ``P`` alone, the paper's module; None:
        refine when the model's skeleton is the human one or a ``reference`` is given).
    registration : :class:`~zptlib.fitting.part_registration.PartRegistrationConfig` (None: the validated one).
    fuse_weight : with ``fuse``, the second predictor's exponent ``w`` in ``p ~ P^(1-w) q^w``
        (0: ``P`` alone, 1: the second predictor alone; None: the module's own,
        ``ShapeAutoDecoder.part_fuse_weight``, chosen with its head on real-val).
    """

    smooth_radius: float = PART_SMOOTHING_RADIUS
    smooth: int | None = None
    component_vote: float = PART_COMPONENT_VOTE
    refine: bool | None = None
    registration: object = None
    fuse_weight: float | None = None

    def __post_init__(self):
        if self.fuse_weight is not None and not 0.0 <= self.fuse_weight <= 1.0:
            raise ValueError(f"fuse_weight must be in [0, 1], got {self.fuse_weight}")


@torch.no_grad()
def predict_parts(model: ShapeAutoDecoder, mesh, fit_or_code, height: float | None = None, *,
                  local=None, options: PartOptions = PartOptions(), reference=None, fuse=None, chunk: int = 32768,
                  device: str | torch.device = "cpu") -> PartPrediction:  # fmt: skip
    """Part label of every vertex of a character: ``argmax_k P(F([x, s]))_k``, refined by the
    registered reference body.

    With a mesh (not bare vertices), two post-processing steps follow, both on the vertex graph
    with coincident vertices welded (:func:`zptlib.core.mesh.weld_index`: UV seams and flat shading
    split vertices that are one point of the surface):

    - the probabilities are averaged over one-ring neighbourhoods (:func:`zptlib.core.mesh.one_ring_average`)
      as many times as spreads them over ``smooth_radius`` times the character's height
      (:func:`smoothing_rounds`; or exactly ``smooth`` times if given): parts are contiguous surface
      patches, while ``P`` is evaluated point by point and flickers near part borders and on thin
      shapes;
    - ``component_vote`` <= 1: a connected component whose majority label holds at least that
      share of its vertices takes that label everywhere (:func:`zptlib.core.mesh.component_vote`):
      the rigid pieces of a robot and separate accessories belong to one bone each. Pieces with
      more than :data:`PART_VOTE_MAX_COMPONENT` of the vertices (a one-piece body) are left alone.

    ``smooth=0`` (or ``smooth_radius=0``) and ``component_vote > 1`` give the plain per-point argmax
    (``raw_labels`` always holds it).

    With ``fuse``, the part probabilities of a second predictor (the pose module's blend weights
    summed per part, :func:`zptlib.models.deform_mesh.blend_part_probabilities`, a deviation from the
    paper), the smoothing and vote run on their normalised weighted geometric mean with ``P``'s,
    ``p_k ~ P_k^(1-w) q_k^w`` (``w = options.fuse_weight``; 1/2 gives ``sqrt(P_k q_k)``): a part both
    predictors agree on wins, and one that either rules out loses (chosen on stylized-val, ``w`` on
    real-val: docs/design_notes.md, "Part post-processing").

    Then, with ``refine`` (the default for a model of the human skeleton, or with a ``reference``),
    :func:`zptlib.fitting.part_registration.refine_parts`: a character
    shaped like the reference takes the reference's nearest-point parts; any other character keeps
    ``P``'s (with ``registration`` of a ``prior_weight > 0``: has the reference registered onto
    ``P``'s parts, the registered reference's parts fused with ``P``'s probabilities before the same
    smoothing and vote). ``head_labels`` keeps ``P`` alone.

    Parameters
    ----------
    model : trained model.
    mesh : Character, ``(vertices, faces)`` or mesh object (rest pose, canonical frame); only its
        vertices are labelled, so a ``(V, 3)`` array is accepted too.
    fit_or_code : :class:`ShapeFit` from :func:`fit_shape_code`, or a (d,) code.
    height : needed with a bare code when it is not the mesh's own Y extent.
    local : (C, R, R, R) local grid with a bare code (default: the mean local grid).
    options : :class:`PartOptions`: smoothing, component vote, refinement and its registration.
    reference : rigged Character on the model's skeleton (default: the average human; a model trained
        on another skeleton is refined only with its own reference).
    fuse : (V, K) float part probabilities of every vertex from a second predictor (rows summing
        to 1), or a pose module whose blend weights give them
        (:func:`~zptlib.models.deform_mesh.blend_part_probabilities` with this fit), fused with ``P``'s
        (above); None: ``P`` alone, the paper's module.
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
        v, faces = meshlib.as_mesh(mesh)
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
    post = _part_postprocess(v, faces, h, options.smooth_radius, options.smooth, options.component_vote)
    refine, registration = options.refine, options.registration
    head = post(prob) if post is not None else raw
    fused = None
    used = prob  # the probabilities the labels come from
    if fuse is not None:
        if isinstance(fuse, torch.nn.Module):
            from zptlib.models.deform_mesh import blend_part_probabilities
            from zptlib.models.fitted_character import FittedCharacter

            character = FittedCharacter(v, faces, code, local=_local_of(model, fit_or_code, local), height=h)
            fuse = blend_part_probabilities(fuse, character, shape_model=model)
        q = np.asarray(fuse, dtype=np.float64)
        if q.shape != prob.shape or not np.isfinite(q).all() or (q < 0).any():
            raise ValueError(
                f"fuse must be ({len(v)}, {prob.shape[1]}) non-negative probabilities, got {q.shape}"
            )
        w = options.fuse_weight if options.fuse_weight is not None else model.part_fuse_weight
        p64 = prob.astype(np.float64)
        # sqrt at w = 1/2 keeps the labels of the modules fused before the weight existed bit-identical.
        used = (np.sqrt(p64 * q) if w == 0.5 else p64 ** (1.0 - w) * q**w) + 1e-12
        used /= used.sum(1, keepdims=True)
        fused = post(used) if post is not None else used.argmax(-1).astype(np.int64)
    skeleton = getattr(model, "skeleton", "human")
    if refine is None:
        refine = reference is not None or skeleton == "human"
    if refine and reference is None and skeleton != "human":
        raise ValueError(
            f"a {skeleton} shape module is refined only with a {skeleton} reference: pass reference="
        )
    if refine and reference is not None and reference.skeleton.name != skeleton:
        raise ValueError(
            f"the reference is a {reference.skeleton.name}, the shape module's parts are {skeleton}'s"
        )
    refined = None
    if refine:
        from zptlib.fitting.part_registration import refine_parts

        refined = refine_parts(v, used, head if fused is None else fused, h, reference=reference,
                               config=registration, postprocess=post)  # fmt: skip
    labels = head if fused is None else fused
    return PartPrediction(labels if refined is None else refined.labels, prob, raw, head, refined, fused)


def _part_postprocess(v: np.ndarray, faces, h: float, smooth_radius: float, smooth: int | None,
                      component_vote: float):  # fmt: skip
    """``predict_parts``'s smoothing and component vote as ``fn((V, K) probabilities) -> (V,) labels``,
    or None when there is nothing to do (bare vertices, no smoothing and no vote)."""
    if faces is None:
        return None
    n_w, weld = meshlib.weld_index(v, tol=1e-6 * h)
    wfaces = weld[faces]
    wv = np.zeros((n_w, 3))
    wv[weld] = v
    rounds = smoothing_rounds(wv, wfaces, smooth_radius * h) if smooth is None else int(smooth)
    if rounds <= 0 and component_vote > 1:
        return None
    counts = np.bincount(weld, minlength=n_w)[:, None]
    if component_vote <= 1:
        _, comp = meshlib.connected_components(wfaces, n_w)
        big = np.bincount(comp)[comp] > PART_VOTE_MAX_COMPONENT * n_w

    def post(prob: np.ndarray) -> np.ndarray:
        # Mean probability of each welded vertex (its copies share one point of the surface).
        wprob = np.zeros((n_w, prob.shape[1]))
        np.add.at(wprob, weld, prob)
        wprob /= counts
        wlabels = meshlib.one_ring_average(wprob, wfaces, rounds).argmax(-1).astype(np.int64)
        if component_vote <= 1:
            voted = meshlib.component_vote(wlabels, comp, component_vote)
            wlabels = np.where(big, wlabels, voted)
        return wlabels[weld]

    return post


def volumetric_iou(model: ShapeAutoDecoder, mesh, fit: ShapeFit, *, n: int = 100_000, padding: float = 0.05,
                   seed: int = 0, device: str | torch.device = "cpu") -> float:  # fmt: skip
    """IoU of predicted and winding-number occupancy on ``n`` uniform points in the padded box.

    The box is the mesh's bounding box grown by ``padding`` x height
    (:func:`zptlib.core.sampling.bounding_box`).
    """
    v, f = meshlib.as_mesh(mesh)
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
    logits = predict_occupancy(model, denormalize_points(grid, fit.height), fit, device=device).reshape(
        (resolution,) * 3
    )
    if logits.max() <= 0 or logits.min() >= 0:
        return Reconstruction(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int64))
    verts, faces, _, _ = marching_cubes(logits, level=0.0, spacing=(float(t[1] - t[0]),) * 3)
    verts = denormalize_points((verts - r).astype(np.float32), fit.height)
    return Reconstruction(verts.astype(np.float32), faces.astype(np.int64))


def quadruped_parts(shape_model, character, fit, reference=None, fuse=None, fuse_weight: float | None = None
                    ) -> np.ndarray:  # fmt: skip
    """(V,) int64 parts of an animal from the quadruped shape module: ``predict_parts`` without the
    default refinement by the average *human* (wrong for animals); with ``reference`` (the average
    quadruped Character), refined by that instead, where ``predict_parts`` can. With ``fuse``, a
    kinematic quadruped pose module, its blend weights fused with ``P`` at
    :data:`zptlib.core.quadruped.PART_FUSE_WEIGHT` (``fuse_weight``: another animal's; a module without
    per-joint weights is not fused). A creature's modules label a creature the same way."""
    from zptlib.core.quadruped import PART_FUSE_WEIGHT

    w = PART_FUSE_WEIGHT if fuse_weight is None else fuse_weight

    if fuse is not None and not fuse.config.kinematic:
        fuse = None
    options = PartOptions(refine=reference is not None, fuse_weight=w if fuse is not None else None)
    pred = predict_parts(shape_model, character, fit, options=options, reference=reference, fuse=fuse)
    return np.asarray(pred.labels, dtype=np.int64)
