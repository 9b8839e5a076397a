"""Evaluation metrics of the paper: PMD, ELS and part-segmentation accuracy.

All functions are pure: they accept numpy arrays or torch tensors (any float dtype, any device),
compute in float64 on the CPU and return Python floats inside small frozen dataclasses.

Scale convention
----------------
The paper (Sec. 5.2, following SPT) scales the character to be 1 m tall for every metric. The
height used here is the extent along the up axis (Y in the kit's canonical frame: metres, Y-up,
facing +Z) of the ground-truth **rest** mesh. The rest pose is used rather than each posed ground
truth because a crouching or lying pose would otherwise shrink or grow the unit from frame to frame
and make PMDs of different poses of the same character incomparable. Pass the rest height
explicitly (``height=``) or the rest mesh (``rest=``); only when neither is given does :func:`pmd`
fall back to the Y extent of each ground-truth mesh itself, and the result says so
(``height_source == "gt"``).

ELS is a ratio of lengths, hence scale invariant: it needs no height.

Units
-----
- ``PMDResult.cm``: mean per-vertex Euclidean distance of the 1 m tall character, in centimetres
  (the paper's tables: MGN 0.99, Mixamo 5.06 for ZPT).
- ``PMDResult.sq_1e4``: the Neural Pose Transfer variant, the mean over vertices *and* the three
  coordinates of the squared difference on the 1 m tall character, in units of 1e-4 m^2 (i.e. the
  raw value multiplied by 1e4, the way NPT tabulates "PMD (x 10^-4)").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from zptlib.core.mesh import heights, unique_edges

try:  # torch is optional for these functions: metrics must also run on plain numpy arrays.
    import torch
except ImportError:  # pragma: no cover - the kit always ships torch, but keep metrics importable
    torch = None

__all__ = [
    "DEFAULT_MIN_EDGE_LENGTH",
    "PMDResult",
    "ELSResult",
    "PartAccuracyResult",
    "resolve_height",
    "normalize_height",
    "pmd",
    "els",
    "part_accuracy",
    "JitterResult",
    "jitter",
    "MeanInterval",
    "bootstrap_mean",
]

#: Default threshold (input units, metres in the canonical frame) below which a ground-truth edge
#: counts as zero-length and is left out of ELS: its ratio would be 0/0 or explode.
DEFAULT_MIN_EDGE_LENGTH = 1e-8


# --------------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PMDResult:
    """Point-wise Mesh Distance of a prediction against its ground truth (1 m tall character).

    Attributes
    ----------
    cm : float
        Mean per-vertex Euclidean distance in centimetres, averaged over the batch.
    sq_1e4 : float
        NPT variant: mean over vertices and coordinates of the squared difference, in units of
        1e-4 m^2 (raw value x 1e4), averaged over the batch.
    per_item_cm : tuple of float
        ``cm`` of each batch item (length 1 for unbatched input).
    per_item_sq_1e4 : tuple of float
        ``sq_1e4`` of each batch item.
    heights : tuple of float
        Height (metres, in input units) that was scaled to 1 m, per batch item.
    height_source : str
        ``"argument"`` (``height=`` given), ``"rest"`` (Y extent of ``rest=``) or ``"gt"``
        (Y extent of each ground-truth mesh; pose dependent, see module docstring).
    num_vertices : int
        Vertices per mesh.
    batch_size : int
        Number of meshes (1 for unbatched input).
    """

    cm: float
    sq_1e4: float
    per_item_cm: tuple[float, ...]
    per_item_sq_1e4: tuple[float, ...]
    heights: tuple[float, ...]
    height_source: str
    num_vertices: int
    batch_size: int


@dataclass(frozen=True)
class ELSResult:
    """Edge Length Score of a prediction against its ground truth.

    Attributes
    ----------
    score : float
        ELS averaged over the batch (each item weighs the same). 1 is perfect; can be negative.
    per_item : tuple of float
        ELS of each batch item (length 1 for unbatched input).
    num_edges : int
        Unique undirected edges of the mesh (self-loops of degenerate faces dropped).
    num_excluded : int
        Edges left out because their ground-truth length is below ``min_edge_length``, summed over
        the batch.
    per_item_excluded : tuple of int
        ``num_excluded`` of each batch item.
    batch_size : int
        Number of meshes (1 for unbatched input).
    """

    score: float
    per_item: tuple[float, ...]
    num_edges: int
    num_excluded: int
    per_item_excluded: tuple[int, ...]
    batch_size: int


@dataclass(frozen=True)
class PartAccuracyResult:
    """Part-segmentation accuracy.

    Attributes
    ----------
    accuracy : float
        Fraction of vertices whose predicted label equals the ground truth, in [0, 1].
    per_part : (K,) float64 ndarray, read-only
        Recall of each part: ``confusion[c, c] / confusion[c].sum()``; NaN for parts absent from the
        ground truth (their recall is undefined, not zero).
    mean_per_part : float
        Mean of ``per_part`` over the parts present in the ground truth (balanced accuracy).
    confusion : (K, K) int64 ndarray, read-only
        ``confusion[g, p]`` counts vertices of ground-truth part ``g`` predicted as part ``p``.
    num_parts : int
        K.
    num_vertices : int
        Number of labelled vertices compared.
    """

    accuracy: float
    per_part: np.ndarray = field(compare=False, repr=False)
    mean_per_part: float
    confusion: np.ndarray = field(compare=False, repr=False)
    num_parts: int
    num_vertices: int


# --------------------------------------------------------------------------------------------------
# Input handling
# --------------------------------------------------------------------------------------------------


def _to_numpy(x: Any, name: str) -> np.ndarray:
    if torch is not None and isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    if x is None:
        raise ValueError(f"{name} is None")
    try:
        return np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name} cannot be converted to an array: {exc}") from exc


def _points(x: Any, name: str) -> np.ndarray:
    """Validate a (V, 3) or (B, V, 3) float array and return it as (B, V, 3) float64."""
    a = _to_numpy(x, name)
    if a.dtype == object or not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"{name} must be a numeric array, got dtype {a.dtype}")
    if a.ndim not in (2, 3) or a.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (V, 3) or (B, V, 3), got {tuple(a.shape)}")
    if a.size == 0:
        raise ValueError(f"{name} is empty (shape {tuple(a.shape)})")
    a = a.astype(np.float64, copy=False)
    if not np.all(np.isfinite(a)):
        bad = int(np.count_nonzero(~np.isfinite(a)))
        raise ValueError(f"{name} contains {bad} non-finite value(s) (NaN or inf)")
    return a[None] if a.ndim == 2 else a


def _pair(pred: Any, gt: Any) -> tuple[np.ndarray, np.ndarray]:
    p = _points(pred, "pred")
    g = _points(gt, "gt")
    if p.shape != g.shape:
        raise ValueError(
            f"pred and gt shapes differ: {tuple(_to_numpy(pred, 'pred').shape)} vs "
            f"{tuple(_to_numpy(gt, 'gt').shape)}"
        )
    return p, g


def _int_array(x: Any, name: str) -> np.ndarray:
    a = _to_numpy(x, name)
    if a.dtype == bool or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{name} must be an integer array, got dtype {a.dtype}")
    return a.astype(np.int64, copy=False)


# --------------------------------------------------------------------------------------------------
# Height normalisation
# --------------------------------------------------------------------------------------------------


def resolve_height(gt: Any, *, height: Any = None, rest: Any = None) -> tuple[np.ndarray, str]:
    """The height to scale to 1 m, one value per batch item, and where it came from.

    Precedence: ``height`` argument, then the Y extent of ``rest``, then the Y extent of ``gt``
    itself (pose dependent; only a fallback).

    Parameters
    ----------
    gt : (V, 3) or (B, V, 3) float32
        Ground-truth mesh(es); fixes B.
    height : float or (B,) float, optional
        Rest-pose height(s) of the character(s), in input units.
    rest : (V', 3) or (B, V', 3) float32, optional
        Ground-truth rest mesh(es). A single rest mesh is shared by every batch item.

    Returns
    -------
    heights : (B,) float64 ndarray
    source : str
        ``"argument"``, ``"rest"`` or ``"gt"``.

    Raises
    ------
    ValueError
        Non-positive or non-finite height, or a batch size that does not match ``gt``.
    """
    g = _points(gt, "gt")
    b = g.shape[0]
    if height is not None:
        h = _to_numpy(height, "height").astype(np.float64).reshape(-1)
        source = "argument"
    elif rest is not None:
        h = heights(_points(rest, "rest"))
        source = "rest"
    else:
        h = heights(g)
        source = "gt"
    if h.size == 1:
        h = np.full(b, h[0])
    if h.shape != (b,):
        raise ValueError(f"height must be a scalar or one value per batch item ({b}), got {h.size}")
    if not np.all(np.isfinite(h)) or np.any(h <= 0):
        raise ValueError(f"height must be finite and > 0 (from {source}), got {h.tolist()}")
    return h, source


def normalize_height(vertices: Any, *, height: Any = None, rest: Any = None) -> np.ndarray:
    """Scale mesh(es) so the character is 1 m tall (the paper's evaluation scale).

    .. math:: V' = V / h

    with ``h`` the rest-pose height (see :func:`resolve_height` for the precedence). Only a scale
    is applied, no translation: every metric here compares two meshes in the same frame, so a
    shared translation would cancel anyway.

    Parameters
    ----------
    vertices : (V, 3) or (B, V, 3) float32
        Mesh vertices in input units.
    height : float or (B,) float, optional
        Rest-pose height(s).
    rest : (V', 3) or (B, V', 3) float32, optional
        Rest mesh(es) to measure the height on.

    Returns
    -------
    ndarray, float64, same shape as ``vertices``
        Scaled vertices.
    """
    v = _points(vertices, "vertices")
    h, _ = resolve_height(v, height=height, rest=rest)
    out = v / h[:, None, None]
    return out[0] if _to_numpy(vertices, "vertices").ndim == 2 else out


# --------------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------------


def pmd(pred: Any, gt: Any, *, height: Any = None, rest: Any = None) -> PMDResult:
    """Point-wise Mesh Distance between predicted and ground-truth vertices (1 m tall character).

    With :math:`h` the character's rest-pose height, :math:`\\hat V` the prediction and :math:`V`
    the ground truth (same vertex order), the main reading, in centimetres, is

    .. math:: \\mathrm{PMD}_{cm} = \\frac{100}{|V|} \\sum_v \\left\\| \\frac{\\hat V_v - V_v}{h} \\right\\|_2

    and the Neural Pose Transfer variant, in units of 1e-4 m^2, is

    .. math:: \\mathrm{PMD}_{sq} = \\frac{10^4}{3|V|} \\sum_v \\sum_{k \\in \\{x,y,z\\}}
              \\left( \\frac{\\hat V_{v,k} - V_{v,k}}{h} \\right)^2

    Parameters
    ----------
    pred : (V, 3) or (B, V, 3) float32
        Predicted vertices, input units (metres in the canonical frame).
    gt : (V, 3) or (B, V, 3) float32
        Ground-truth vertices, same shape and vertex order as ``pred``.
    height : float or (B,) float, optional
        Rest-pose height(s) of the character(s) in input units; takes precedence over ``rest``.
    rest : (V', 3) or (B, V', 3) float32, optional
        Ground-truth rest mesh(es); its Y extent is the height. Without ``height`` and ``rest``
        the Y extent of each ``gt`` mesh is used (pose dependent; ``height_source == "gt"``).

    Returns
    -------
    PMDResult
        Batch means ``cm`` and ``sq_1e4`` (each item weighs the same) and per-item values.

    Raises
    ------
    ValueError
        Mismatched shapes, empty or non-finite inputs, non-positive height.
    """
    p, g = _pair(pred, gt)
    h, source = resolve_height(g, height=height, rest=rest)
    d = (p - g) / h[:, None, None]
    per_cm = 100.0 * np.linalg.norm(d, axis=-1).mean(axis=1)
    per_sq = 1e4 * np.mean(d * d, axis=(1, 2))
    return PMDResult(
        cm=float(per_cm.mean()),
        sq_1e4=float(per_sq.mean()),
        per_item_cm=tuple(float(x) for x in per_cm),
        per_item_sq_1e4=tuple(float(x) for x in per_sq),
        heights=tuple(float(x) for x in h),
        height_source=source,
        num_vertices=int(g.shape[1]),
        batch_size=int(g.shape[0]),
    )


def els(
    pred: Any,
    gt: Any,
    faces_or_edges: Any,
    *,
    min_edge_length: float = DEFAULT_MIN_EDGE_LENGTH,
) -> ELSResult:
    """Edge Length Score: how well the prediction keeps the ground truth's edge lengths.

    .. math:: \\mathrm{ELS} = \\frac{1}{|\\mathcal{E}|} \\sum_{\\{i,j\\} \\in \\mathcal{E}}
              1 - \\left| \\frac{\\|\\hat V_i - \\hat V_j\\|_2}{\\|V_i - V_j\\|_2} - 1 \\right|

    with :math:`\\hat V` the prediction, :math:`V` the ground truth and :math:`\\mathcal{E}` the
    unique undirected edges of the mesh. The paper's formula is kept as is, without clipping: an
    edge stretched more than 2x scores below 0, so the mean can be negative. ELS is scale
    invariant (a ratio), so it needs no height; a uniform scale by ``s`` gives ``1 - |s - 1|`` and
    any rigid motion gives 1. Note that an unmoved rest mesh also scores high: read it beside PMD.

    Ground-truth edges shorter than ``min_edge_length`` (coincident vertices, e.g. UV seams) have
    no defined ratio; they are left out of :math:`\\mathcal{E}` for that item and counted in the
    result.

    Parameters
    ----------
    pred : (V, 3) or (B, V, 3) float32
        Predicted vertices.
    gt : (V, 3) or (B, V, 3) float32
        Ground-truth vertices, same shape and vertex order as ``pred``.
    faces_or_edges : (F, 3) int64 faces, (F, k) int64 polygons or (E, 2) int64 edges
        Mesh connectivity shared by every batch item (see :func:`unique_edges`).
    min_edge_length : float, optional
        Ground-truth edge length (input units) below which an edge is excluded. Default 1e-8.

    Returns
    -------
    ELSResult
        Batch mean ``score`` (each item weighs the same), per-item scores and exclusion counts.

    Raises
    ------
    ValueError
        Mismatched shapes, empty or non-finite inputs, bad face indices, negative
        ``min_edge_length``, or an item whose edges are all zero-length.
    """
    p, g = _pair(pred, gt)
    if not np.isfinite(min_edge_length) or min_edge_length < 0:
        raise ValueError(f"min_edge_length must be finite and >= 0, got {min_edge_length}")
    e = unique_edges(faces_or_edges, num_vertices=g.shape[1])
    len_gt = np.linalg.norm(g[:, e[:, 0]] - g[:, e[:, 1]], axis=-1)
    len_pred = np.linalg.norm(p[:, e[:, 0]] - p[:, e[:, 1]], axis=-1)
    # Strict `>` so that min_edge_length=0 still drops exactly coincident vertices (0/0).
    valid = len_gt > min_edge_length
    n_valid = valid.sum(axis=1)
    if np.any(n_valid == 0):
        raise ValueError(
            f"every ground-truth edge is shorter than min_edge_length={min_edge_length} in batch "
            f"item(s) {np.flatnonzero(n_valid == 0).tolist()}"
        )
    ratio = np.divide(len_pred, len_gt, out=np.ones_like(len_gt), where=valid)
    per_edge = np.where(valid, 1.0 - np.abs(ratio - 1.0), 0.0)
    per_item = per_edge.sum(axis=1) / n_valid
    excluded = e.shape[0] - n_valid
    return ELSResult(
        score=float(per_item.mean()),
        per_item=tuple(float(x) for x in per_item),
        num_edges=int(e.shape[0]),
        num_excluded=int(excluded.sum()),
        per_item_excluded=tuple(int(x) for x in excluded),
        batch_size=int(g.shape[0]),
    )


def part_accuracy(pred_labels: Any, gt_labels: Any, *, num_parts: int | None = None) -> PartAccuracyResult:
    """Per-vertex part-segmentation accuracy, per-part recall and confusion matrix.

    .. math:: \\mathrm{acc} = \\frac{1}{N} \\sum_v [\\hat c_v = c_v], \\qquad
              \\mathrm{recall}_k = \\frac{|\\{v : \\hat c_v = c_v = k\\}|}{|\\{v : c_v = k\\}|}

    Skinning-weight methods (NBS, SPT) give labels by the argmax of each vertex's weights, as in
    the paper's Table 3.

    Parameters
    ----------
    pred_labels : (V,) int64 or (B, V) int64
        Predicted part of each vertex.
    gt_labels : same shape as ``pred_labels``, int64
        Ground-truth part of each vertex. Batched labels are pooled over all vertices.
    num_parts : int, optional
        K; labels must lie in ``[0, K)``. Default: one more than the largest label seen.

    Returns
    -------
    PartAccuracyResult

    Raises
    ------
    ValueError
        Mismatched shapes, empty input, non-integer dtype, negative labels, labels >= num_parts.
    """
    p = _int_array(pred_labels, "pred_labels")
    g = _int_array(gt_labels, "gt_labels")
    if p.shape != g.shape:
        raise ValueError(f"pred_labels and gt_labels shapes differ: {tuple(p.shape)} vs {tuple(g.shape)}")
    if p.size == 0:
        raise ValueError("pred_labels and gt_labels are empty")
    p, g = p.reshape(-1), g.reshape(-1)
    for name, a in (("pred_labels", p), ("gt_labels", g)):
        if a.min() < 0:
            raise ValueError(f"{name} has negative label {int(a.min())}")
    top = int(max(p.max(), g.max()))
    if num_parts is None:
        k = top + 1
    else:
        k = int(num_parts)
        if k <= 0:
            raise ValueError(f"num_parts must be > 0, got {num_parts}")
        if top >= k:
            raise ValueError(f"label {top} out of range for num_parts={k}")
    conf = np.bincount(g * k + p, minlength=k * k).reshape(k, k).astype(np.int64)
    support = conf.sum(axis=1)
    # NaN, not 0, for parts absent from the ground truth: their recall is undefined.
    per_part = np.where(support > 0, np.diag(conf) / np.maximum(support, 1), np.nan)
    per_part.setflags(write=False)
    conf.setflags(write=False)
    return PartAccuracyResult(
        accuracy=float(np.mean(p == g)),
        per_part=per_part,
        mean_per_part=float(np.nanmean(per_part)),
        confusion=conf,
        num_parts=k,
        num_vertices=int(p.size),
    )


@dataclass(frozen=True)
class JitterResult:
    """Temporal jitter of an animated mesh (1 m tall character).

    Attributes
    ----------
    cm_per_frame2 : float
        Mean over vertices and inner frames of the acceleration's norm, cm / frame^2.
    per_frame : tuple of float
        The mean over vertices at each inner frame ``t = 1 .. T-2``.
    height : float
        The height scaled to 1 m (input units).
    """

    cm_per_frame2: float
    per_frame: tuple[float, ...]
    height: float


def jitter(frames: Any, *, height: Any = None, rest: Any = None) -> JitterResult:
    """Jitter of a clip: the mean per-vertex acceleration, by second differences,

    .. math:: J = \\frac{100}{(T-2)|V|} \\sum_{t=1}^{T-2} \\sum_v
              \\left\\| \\frac{x_{t+1,v} - 2 x_{t,v} + x_{t-1,v}}{h} \\right\\|_2
              \\quad [\\mathrm{cm / frame^2}]

    A still or uniformly moving mesh gives 0; flicker from frame to frame (a per-frame method that
    decides slightly differently each time) raises it. Compare it against the ground truth's own
    jitter, which the motion itself has.

    Parameters
    ----------
    frames : (T, V, 3) float, T >= 3, the animated vertices (input units).
    height, rest : the rest height, or a rest mesh whose Y extent is the height (as in :func:`pmd`);
        default: the Y extent of the first frame.

    Returns
    -------
    JitterResult
    """
    x = _to_numpy(frames, "frames")
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"frames must have shape (T, V, 3), got {x.shape}")
    if x.shape[0] < 3:
        raise ValueError(f"jitter needs at least 3 frames, got {x.shape[0]}")
    if not np.isfinite(x).all():
        raise ValueError("frames contain NaN or infinite values")
    if height is not None:
        h = float(height)
    elif rest is not None:
        r = _to_numpy(rest, "rest")
        h = float(np.ptp(r[..., 1]))
    else:
        h = float(np.ptp(x[0, :, 1]))
    if not h > 0:
        raise ValueError(f"height must be positive, got {h}")
    acc = np.linalg.norm(x[2:] - 2.0 * x[1:-1] + x[:-2], axis=-1) / h
    per = 100.0 * acc.mean(axis=1)
    return JitterResult(float(per.mean()), tuple(float(a) for a in per), h)


# ---------------------------------------------------------------------------------------------
# Spread over characters
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MeanInterval:
    """The mean of per-character values with its spread.

    Attributes
    ----------
    mean : the mean over the n values.
    sd : their standard deviation (population, ``ddof=0``).
    low, high : the percentile bootstrap interval of the mean at ``level``.
    level : the interval's coverage (0.95).
    n : values.
    """

    mean: float
    sd: float
    low: float
    high: float
    level: float
    n: int

    def excludes(self, value: float = 0.0) -> bool:
        """Whether ``value`` lies outside the interval (a gap "larger than its spread")."""
        return not self.low <= value <= self.high


def bootstrap_mean(values: Any, *, resamples: int = 2000, level: float = 0.95, seed: int = 0) -> MeanInterval:
    """Mean of per-character values and a percentile bootstrap interval over the characters.

    The characters are the unit that is resampled (``resamples`` draws of n with replacement):
    the poses of one character are not independent, so an interval over poses would be too narrow.
    For a paired comparison of two methods pass the per-character differences (a - b): the
    interval then excludes 0 when the gap is larger than its spread.

    Parameters
    ----------
    values : (n,) float, n >= 1, finite.
    resamples : bootstrap draws.
    level : coverage in (0, 1).
    seed : seeds the draws (same seed, same interval).

    Returns
    -------
    MeanInterval (with n = 1 the interval is the value itself).
    """
    v = _to_numpy(values, "values").astype(np.float64).reshape(-1)
    if v.size == 0:
        raise ValueError("values is empty")
    if not np.isfinite(v).all():
        raise ValueError("values contain NaN or infinite numbers")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if resamples < 1:
        raise ValueError(f"resamples must be >= 1, got {resamples}")
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, v.size, size=(resamples, v.size))].mean(axis=1)
    a = (1.0 - level) / 2.0
    low, high = np.quantile(means, [a, 1.0 - a])
    return MeanInterval(float(v.mean()), float(v.std()), float(low), float(high), float(level), int(v.size))
