"""Part labels refined by registering the rigged reference body to the character.

The shape module's part head ``P`` (:func:`zptlib.fitting.shape_fit.predict_parts`) labels every point
on its own; where it is unsure (a chibi's neck, the border between a robot's upper arm and its
shoulder block) its borders wander. The kit's reference body (the average human,
:func:`zptlib.core.body.average_human`) has exact parts and smooth skinning weights, and the
nearest-point transfer from it (:func:`zptlib.models.baselines.nearest_point_parts`) is almost exact on a
character shaped like it and poor on anything else (its only alignment is the height). This module
uses ``P`` to align the reference, then uses the aligned reference to sharpen ``P``:

1. **Human-like test.** Scale the reference to the character's height about its feet and take the
   mean distance from the reference's vertices to the character's, as a fraction of the height,
   ``r = mean_i min_v ||h_i - v|| / H``. With ``r <= human_like_distance`` (1 % of the height: a
   clothed or realistic human; every stylized family of the validation set lies above it apart from a
   few costumed humans) the nearest-point transfer is the answer: the character *is* the reference
   up to its height, and its rig's parts transfer exactly.
2. **Registration guided by P.** Otherwise, for each part ``k`` take the character's vertices ``P``
   labels ``k`` (``C_k``) and the reference's (``H_k``), and move the reference part by the similarity
   ``x -> mu_k + s_k (x - mu_k) + (c_k - mu_k)`` (centroids ``mu_k`` of ``H_k`` and ``c_k`` of ``C_k``,
   ``s_k`` the geometric mean of the per-axis standard-deviation ratios, clipped to ``scale_range``),
   each reference vertex by the blend of its parts' transforms with its own skinning weights (summed
   per part), so the moved reference stays one connected surface. ``iterations`` rounds, each from
   the previous round's nearest-point labels.
3. **Fusion.** A per-vertex prior from the registered reference, ``q_k(v)``: the ``neighbours``
   nearest reference vertices vote for their part with weight ``exp(-(d / (kernel H))^2)``, mixed
   with the uniform distribution by the confidence ``exp(-(d_1 / (confidence H))^2)`` of the nearest
   one (far from the registered reference, the prior says nothing), and
   ``log p(k | v) = log P_k(v) + prior_weight * log(q_k(v) + 1e-3) + const``; the fused probabilities
   go through ``predict_parts``'s smoothing and component vote.

Steps 2 and 3 are off by default (``prior_weight=0``) since ``P`` is fine-tuned on fitted codes
(:mod:`zptlib.train.train_parts`): ``P`` alone then beats the fused labels on ``stylized-val``, while the
human-like test still hands clothed humans to the nearest-point transfer. ``prior_weight > 0`` turns
the registration back on.

Every constant (:class:`PartRegistrationConfig`) was chosen on ``stylized-val`` and on clothed
validation humans that are not in any test set (``benchmarks/choose_part_registration.py``), never
on a test set: docs/design_notes.md, "Part registration", and ``docs/training_log.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["PartRegistrationConfig", "PartRefinement", "human_like_distance", "register_reference",
           "reference_part_prior", "refine_parts"]  # fmt: skip


@dataclass(frozen=True)
class PartRegistrationConfig:
    """Constants of :func:`refine_parts` (lengths as fractions of the character's height).

    Attributes
    ----------
    human_like_distance : at or below this mean reference-to-character distance the nearest-point
        transfer is used as it is.
    iterations : registration rounds.
    scale_range : clip of each part's scale.
    prior_weight : exponent of the registered reference's prior in the fusion (0, the default: ``P``
        alone, no registration; only the human-like test acts).
    kernel : width of the neighbour vote.
    confidence : distance at which the prior fades to uniform.
    neighbours : reference vertices voting per character vertex.
    """

    human_like_distance: float = 0.01
    iterations: int = 3
    scale_range: tuple[float, float] = (0.3, 3.0)
    # 0 since P is fine-tuned on fitted codes (zptlib.train.train_parts): P alone then beats the registered
    # prior on stylized-val (docs/design_notes.md, "Part registration").
    prior_weight: float = 0.0
    kernel: float = 0.01
    confidence: float = 0.08
    neighbours: int = 16

    def __post_init__(self):
        if self.iterations < 1 or self.neighbours < 1:
            raise ValueError("iterations and neighbours must be >= 1")
        lo, hi = self.scale_range
        if not 0 < lo <= 1 <= hi:
            raise ValueError(f"scale_range must satisfy 0 < lo <= 1 <= hi, got {self.scale_range}")
        if min(self.human_like_distance, self.prior_weight) < 0 or min(self.kernel, self.confidence) <= 0:
            raise ValueError("distances and weights must be positive")


@dataclass
class PartRefinement:
    """Result of :func:`refine_parts`.

    Attributes
    ----------
    labels : (V,) int64 refined part per vertex.
    method : ``"nearest-point"`` (the character is human-like, step 1), ``"registered"`` or ``"P"``
        (``prior_weight`` 0: ``P``'s labels as they are).
    distance : the human-like test's mean reference-to-character distance (fraction of the height).
    probabilities : (V, K) float64 fused probabilities before smoothing (``P``'s for ``"P"``, None for
        ``"nearest-point"``).
    reference_vertices : (R, 3) float64 the reference as it ended (scaled, and registered for
        ``"registered"``; None for ``"P"``), for plots.
    """

    labels: np.ndarray
    method: str
    distance: float
    probabilities: np.ndarray | None = field(default=None, repr=False)
    reference_vertices: np.ndarray | None = field(default=None, repr=False)


def _reference(reference):
    from zptlib.models.baselines import reference_human

    ref = reference if reference is not None else reference_human()
    labels = np.asarray(ref.part_labels(), dtype=np.int64)
    # Per-part skinning weight of each reference vertex: the blend weights of the part transforms.
    per_part = np.zeros((len(labels), ref.skeleton.num_parts))
    np.add.at(per_part.T, ref.skeleton.joint_to_part, np.asarray(ref.weights, dtype=np.float64).T)
    return ref, labels, per_part


def human_like_distance(vertices: np.ndarray, reference=None) -> float:
    """Mean distance from the height-aligned reference's vertices to the character's vertices,
    as a fraction of the character's height (step 1 of the module docstring).

    Parameters
    ----------
    vertices : (V, 3) float canonical-frame rest vertices.
    reference : rigged Character (default: the average human).
    """
    from scipy.spatial import cKDTree

    from zptlib.core import mesh as meshlib
    from zptlib.models.baselines import align_reference, check_vertices

    v = check_vertices(vertices)
    ref, _, _ = _reference(reference)
    _, align = align_reference(v, ref)
    d, _ = cKDTree(v).query(align(ref.vertices))
    return float(np.mean(d) / meshlib.height(v))


def register_reference(vertices: np.ndarray, labels: np.ndarray, reference=None, *, iterations: int = 3,
                       scale_range: tuple[float, float] = (0.3, 3.0)) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Move the height-aligned reference part by part onto the character's labelled parts (step 2).

    Parameters
    ----------
    vertices : (V, 3) float canonical-frame rest vertices of the character.
    labels : (V,) int part per vertex (``P``'s), the guide of the first round.
    reference : rigged Character (default: the average human).
    iterations : rounds; each later round is guided by the previous round's nearest-point labels.
    scale_range : clip of each part's scale.

    Returns
    -------
    moved : (R, 3) float64 registered reference vertices.
    labels : (V,) int64 the character's nearest-point labels from the registered reference.
    """
    from scipy.spatial import cKDTree

    from zptlib.models.baselines import align_reference, check_vertices

    v = check_vertices(vertices)
    lab = np.asarray(labels, dtype=np.int64)
    if lab.shape != (len(v),):
        raise ValueError(f"labels must have shape ({len(v)},), got {lab.shape}")
    ref, ref_labels, per_part = _reference(reference)
    K = per_part.shape[1]
    if lab.min() < 0 or lab.max() >= K:
        raise ValueError(f"labels must lie in [0, {K}), got [{lab.min()}, {lab.max()}]")
    _, align = align_reference(v, ref)
    moved = align(ref.vertices)
    for _ in range(iterations):
        mu = np.zeros((K, 3))
        scale = np.ones(K)
        shift = np.zeros((K, 3))
        for k in range(K):
            h_k, c_k = moved[ref_labels == k], v[lab == k]
            if len(h_k) == 0:
                continue
            mu[k] = h_k.mean(0)
            if len(c_k) < 10:  # P (or the last round) did not find this part: leave it where it is
                continue
            # Means and standard deviations, not medians: on stylized-val the robust statistics
            # lost (docs/design_notes.md, "Part registration").
            ratio = c_k.std(0) / np.maximum(h_k.std(0), 1e-9)
            scale[k] = np.clip(np.exp(np.mean(np.log(np.maximum(ratio, 1e-9)))), *scale_range)
            shift[k] = c_k.mean(0) - mu[k]
        per_k = mu[None] + scale[None, :, None] * (moved[:, None] - mu[None]) + shift[None]  # (R, K, 3)
        moved = np.einsum("rk,rkd->rd", per_part, per_k)
        _, j = cKDTree(moved).query(v)
        lab = ref_labels[j]
    return moved, lab.astype(np.int64)


def reference_part_prior(vertices: np.ndarray, reference_vertices: np.ndarray, reference_labels: np.ndarray,
                         height: float, num_parts: int, *, kernel: float = 0.01, confidence: float = 0.08,
                         neighbours: int = 16) -> np.ndarray:  # fmt: skip
    """Per-vertex part distribution from a (registered) reference (step 3 of the module docstring).

    Parameters
    ----------
    vertices : (V, 3) float character vertices.
    reference_vertices : (R, 3) float reference vertices in the character's frame.
    reference_labels : (R,) int their parts.
    height : character height (metres); ``kernel`` and ``confidence`` are fractions of it.
    num_parts : K.

    Returns
    -------
    (V, K) float64 rows summing to one.
    """
    from scipy.spatial import cKDTree

    k = min(int(neighbours), len(reference_vertices))
    d, j = cKDTree(np.asarray(reference_vertices, dtype=np.float64)).query(
        np.asarray(vertices, np.float64), k=k
    )
    d, j = d.reshape(len(vertices), k), j.reshape(len(vertices), k)
    d = d / float(height)
    w = np.exp(-((d / kernel) ** 2))
    q = np.zeros((len(vertices), num_parts))
    rows = np.repeat(np.arange(len(vertices)), k)
    np.add.at(q, (rows, np.asarray(reference_labels)[j].ravel()), w.ravel())
    total = q.sum(1, keepdims=True)
    q = np.where(total > 0, q / np.maximum(total, 1e-300), 1.0 / num_parts)
    conf = np.exp(-((d[:, :1] / confidence) ** 2))
    return conf * q + (1.0 - conf) / num_parts


def refine_parts(vertices: np.ndarray, probabilities: np.ndarray, labels: np.ndarray, height: float | None = None,
                 *, reference=None, config: PartRegistrationConfig | None = None,
                 postprocess=None) -> PartRefinement:  # fmt: skip
    """Refine ``P``'s parts with the registered reference (the module docstring's three steps).

    Parameters
    ----------
    vertices : (V, 3) float canonical-frame rest vertices (metres, Y up, feet on y = 0).
    probabilities : (V, K) float ``P``'s softmax per vertex (``PartPrediction.probabilities``).
    labels : (V,) int ``P``'s post-processed labels (``PartPrediction.labels``), the registration's guide.
    height : the character's height (default: its Y extent).
    reference : rigged Character on the same skeleton's parts (default: the average human).
    config : :class:`PartRegistrationConfig` (default: the validated constants).
    postprocess : ``fn(probabilities (V, K)) -> (V,) labels`` applied to the fused probabilities
        (``predict_parts`` passes its smoothing and component vote); default: the argmax.

    Returns
    -------
    PartRefinement.
    """
    from zptlib.core import mesh as meshlib
    from zptlib.models.baselines import align_reference, check_vertices, nearest_point_parts

    cfg = config or PartRegistrationConfig()
    v = check_vertices(vertices)
    prob = np.asarray(probabilities, dtype=np.float64)
    ref, ref_labels, per_part = _reference(reference)
    K = per_part.shape[1]
    if prob.shape != (len(v), K):
        raise ValueError(f"probabilities must have shape ({len(v)}, {K}), got {prob.shape}")
    h = float(height) if height is not None else meshlib.height(v)
    dist = human_like_distance(v, ref)
    if dist <= cfg.human_like_distance:
        near = nearest_point_parts(v, ref)
        _, align = align_reference(v, ref)
        return PartRefinement(near.labels, "nearest-point", dist, None, align(ref.vertices))
    if cfg.prior_weight == 0:
        # The fusion would return P's own probabilities: no registration to run.
        return PartRefinement(np.asarray(labels, dtype=np.int64), "P", dist, prob, None)
    moved, _ = register_reference(v, labels, ref, iterations=cfg.iterations, scale_range=cfg.scale_range)
    q = reference_part_prior(v, moved, ref_labels, h, K, kernel=cfg.kernel, confidence=cfg.confidence,
                             neighbours=cfg.neighbours)  # fmt: skip
    logp = np.log(prob + 1e-6) + cfg.prior_weight * np.log(q + 1e-3)
    logp -= logp.max(1, keepdims=True)
    fused = np.exp(logp)
    fused /= fused.sum(1, keepdims=True)
    out = postprocess(fused) if postprocess is not None else fused.argmax(1)
    return PartRefinement(np.asarray(out, dtype=np.int64), "registered", dist, fused, moved)
