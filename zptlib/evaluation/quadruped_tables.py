"""The paper's Tab. 3 re-made on our animals: pose transfer to unseen hippos (issue (H)).

The paper (Sec. 5, Tab. 3) trains on SMAL animals and tests on hippos: SPT 10.28 cm / 0.28 ELS,
ZPT 8.28 cm / 0.86. Here the modules are the quadruped ones (``checkpoints/shape_quadruped_stylized.pt``,
``checkpoints/pose_kinematic_quadruped.pt``, kinematic like the human one; the learned-transform module
``checkpoints/pose_deform_quadruped_stylized.pt`` as rows of its own; trained on the procedural cats, dogs,
horses and cows of ``quadrupeds`` and ``quadruped-stylized``) and the test animals the procedural hippos of ``hippo-test`` (never in training).

Every hippo is posed in the same evaluation poses (:func:`evaluation_poses`: evenly spaced frames of
each of the seven hippo test clips, walk to tail wag, and a few of the sampled test poses; fixed by
the committed test poses, :mod:`zptlib.core.quadruped`); the ground truth is the hippo posed by its own rig
(LBS, zero root translation). The rows (:data:`ROWS`):

- **do nothing**: the rest pose as the prediction;
- **skinning transfer**: the average quadruped's nearest-point skinning weights and joints, the
  average quadruped aligned by body length (:func:`zptlib.models.baselines.quadruped_alignment`: height
  about the feet would shrink it to half a hippo's length), posed by LBS;
- **ours w/o TTT**: the pose module on the hippo's fitted shape code, driven by pose codes fitted
  on the average quadruped posed in the same poses (:func:`zptlib.fitting.pose_fit.fit_pose_code` with the
  quadruped prior and ``avatar=``), deformed by :func:`zptlib.models.deform_mesh.deform`; a kinematic
  module turns its joints by the poses' own rotations (the code drives only TTT's driving term);
- **ours with the learned transform net** (w/o and with TTT): the same with
  :data:`zptlib.core.quadruped.TRANSFORMS_CHECKPOINT`, the module whose transform net predicts one rigid
  transform per joint from the codes (the paper's recipe of the pose module), when the committed module
  is another (:data:`TRANSFORM_ROWS`);
- **ours**: the same after test-time training (:func:`zptlib.fitting.ttt.adapt`, the human tables'
  settings) with parts from the quadruped shape module (:func:`zptlib.fitting.shape_fit.predict_parts`
  refined by registering the average quadruped instead of its default average human, chosen on
  ``quadruped-val``, never on the hippos: docs/design_notes.md, "Quadruped part refinement") and the
  average quadruped as the driving avatar.

- **part-level network** (the paper's SPT family), when ``checkpoints/part_level_quadruped_stylized.pt``
  exists: one rigid transform per predicted part from the pose and shape codes (a pose module with
  ``part_source="labels"`` and no residual, trained on the animals), moving the same parts as ours.

PMD is in cm of the hippo scaled to a **1 m body length** (:func:`zptlib.core.quadruped.body_length` of its
rig: nose-to-rump along z, tail excluded; the hippos are built at 1 m, so this is their own scale,
not the human tables' 1 m height), ELS on the hippo's edges. Mean over hippos of each hippo's mean,
standard deviation and 95 % bootstrap interval over hippos (:func:`zptlib.evaluation.metrics.bootstrap_mean`),
and the paired gap to ours, as in Tab. 1 (:mod:`zptlib.evaluation.paper_tables`).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from zptlib.core.quadruped import PART_LEVEL_CHECKPOINT, TRANSFORMS_CHECKPOINT
from zptlib.evaluation.metrics import bootstrap_mean
from zptlib.core.presets import preset_name
from zptlib.core.quadruped import CLIPS, QuadrupedPoses, average_quadruped, body_length, quadruped_test_poses
from zptlib.fitting.shape_fit import quadruped_parts
from zptlib.evaluation.paper_tables import pose_statistics, statistics_columns
from zptlib.evaluation.tables import Column, Table

__all__ = ["Tab3Config", "CONFIGS", "tab3_config", "ROWS", "ROW_LABELS", "METHODS", "TRANSFORM_ROWS", "PAPER", "PART_LEVEL_CHECKPOINT", "evaluation_poses", "HippoResult",
           "QuadrupedEvaluation", "QuadrupedEvalConfig", "evaluate_quadrupeds", "cached_shape_fits", "hippo_evaluation", "tab3_rows", "tab3"]  # fmt: skip

#: The rows of Tab. 3, in order: key -> the method's label.
ROW_LABELS = {
    "nothing": "do nothing (rest pose)",
    "skinning": "skinning transfer (average quadruped, aligned by body length)",
    "part_level": "part-level network (SPT family)",
    "ours_no_ttt": "ours w/o test-time training",
    "transforms_no_ttt": "ours with the learned transform net, w/o test-time training",
    "transforms": "ours with the learned transform net (+ TTT)",
    "ours": "**ours** (+ TTT)",
}
#: The rows of a second pose module, :data:`zptlib.core.quadruped.TRANSFORMS_CHECKPOINT`, evaluated beside
#: a committed module of another kind (a kinematic one): its key -> the evaluation's method.
TRANSFORM_ROWS = {"transforms_no_ttt": "ours_no_ttt", "transforms": "ours"}
#: What :func:`evaluate_quadrupeds` computes with one pose module: the rows but the second module's.
ROWS = tuple(ROW_LABELS)
METHODS = tuple(m for m in ROWS if m not in TRANSFORM_ROWS)
#: The paper's Tab. 3 (trained on SMAL animals, tested on hippos; other data): row -> PMD cm / ELS.
PAPER = {"part_level": "SPT 10.28 / 0.28", "ours": "ZPT 8.28 / 0.86"}
# The part-level module of the "part_level" row (zptlib.core.quadruped.PART_LEVEL_CHECKPOINT); the
# row is left out, and the text says so, when the file is absent.
PAPER_SPT = "SPT 10.28 / 0.28"


@dataclass(frozen=True)
class Tab3Config:
    """What Tab. 3 evaluates.

    Attributes
    ----------
    preset : data preset of ``hippo-test`` (fast: 4 hippos, full: 12).
    frames_per_clip : evaluation frames of each hippo test clip (evenly spaced).
    sampled : sampled test poses added (the first of the committed test poses' sampled part).
    ttt_batch : poses adapted together in one test-time training run.
    ttt_iterations : Adam steps of test-time training (:class:`zptlib.fitting.ttt.TTTConfig`, 20 as in Tab. 1).
    pose_iterations : steps of the pose-code fit on the average quadruped.
    resamples : bootstrap draws of the intervals.
    seed : seeds the shape and pose-code fits, test-time training and the bootstrap.
    """

    preset: str = "full"
    frames_per_clip: int = 4
    sampled: int = 4
    ttt_batch: int = 64
    ttt_iterations: int = 20
    pose_iterations: int = 100
    resamples: int = 2000
    seed: int = 0

    def __post_init__(self):
        if self.frames_per_clip < 1:
            raise ValueError(f"frames_per_clip must be >= 1, got {self.frames_per_clip}")
        if self.sampled < 0:
            raise ValueError(f"sampled must be >= 0, got {self.sampled}")
        if self.ttt_batch < 1:
            raise ValueError(f"ttt_batch must be >= 1, got {self.ttt_batch}")


#: Per preset: fast (4 hippos x 16 poses) runs in a few minutes, full (12 x 32) in about ten.
CONFIGS = {"fast": Tab3Config(preset="fast", frames_per_clip=2, sampled=2), "full": Tab3Config()}


def tab3_config(preset: str | None = None, config: Tab3Config | None = None) -> Tab3Config:
    """``config`` if given, else the :class:`Tab3Config` of a preset (default: the one in force)."""
    return config if config is not None else CONFIGS[preset_name(preset)]


def evaluation_poses(frames_per_clip: int, sampled: int = 0, test_poses: QuadrupedPoses | None = None,
                     clips: tuple[str, ...] = CLIPS) -> QuadrupedPoses:  # fmt: skip
    """The evaluation poses: ``frames_per_clip`` evenly spaced frames of each hippo test clip
    (frame ``floor((i + 1/2) T / k)`` of a clip of T frames), then the first ``sampled`` sampled
    test poses; deterministic (the committed test poses). ``test_poses`` and ``clips``: another
    animal's (the creatures', :mod:`zptlib.evaluation.creature_tables`)."""
    if frames_per_clip < 1 or sampled < 0:
        raise ValueError(f"need frames_per_clip >= 1 and sampled >= 0, got {frames_per_clip}, {sampled}")
    t = quadruped_test_poses() if test_poses is None else test_poses
    idx = []
    for name in clips:
        rows = np.flatnonzero(t.source == name)
        rows = rows[np.argsort(t.frame[rows])]
        if frames_per_clip > len(rows):
            raise ValueError(
                f"clip {name!r} has {len(rows)} frames, fewer than frames_per_clip={frames_per_clip}"
            )
        idx += rows[
            np.floor((np.arange(frames_per_clip) + 0.5) * len(rows) / frames_per_clip).astype(int)
        ].tolist()
    extra = np.flatnonzero(t.source == "sampled")
    if sampled > len(extra):
        raise ValueError(f"there are {len(extra)} sampled test poses, fewer than sampled={sampled}")
    return t.subset(np.array(idx + extra[:sampled].tolist(), dtype=np.int64))


@dataclass
class HippoResult:
    """One method on one animal over all the evaluation poses.

    Attributes
    ----------
    name : the animal.
    method : a key of :data:`ROW_LABELS`.
    pmd_cm : mean PMD over the poses (cm, animal scaled to a 1 m body length).
    els : mean ELS over the poses.
    per_pose_pmd_cm, per_pose_els : (P,) float64 per pose.
    body_length : the animal's body length (m), the PMD's normalisation.
    seconds : wall time of the method on this animal (shape fit and parts excluded).
    predicted : (P, V, 3) float32 the predicted meshes (only with ``keep_predictions``).
    """

    name: str
    method: str
    pmd_cm: float
    els: float
    per_pose_pmd_cm: np.ndarray = field(repr=False)
    per_pose_els: np.ndarray = field(repr=False)
    body_length: float = 1.0
    seconds: float = 0.0
    predicted: np.ndarray | None = field(default=None, repr=False)


@dataclass
class QuadrupedEvaluation:
    """Result of :func:`evaluate_quadrupeds`.

    Attributes
    ----------
    set : name of the animals' set.
    poses : the :class:`~zptlib.core.quadruped.QuadrupedPoses` evaluated.
    results : method -> one :class:`HippoResult` per animal, in set order.
    pose_fit_cm : mean per-vertex error of the pose-code fit on the average quadruped (cm of its
        1 m body length; None without a learned method).
    ground_truth : animal name -> (P, V, 3) float32 LBS ground truth (only with ``keep_predictions``).
    parts : animal name -> (V,) int64 predicted parts (the learned methods).
    checkpoints : the pose and shape checkpoint files read (names relative to the repository).
    alternative : the learned-transform module of the ``transforms*`` rows (:data:`TRANSFORM_ROWS`), if any.
    kinematic : the evaluated pose module is kinematic (it turns joints by the poses' own rotations).
    """

    set: str
    poses: QuadrupedPoses = field(repr=False)
    results: dict[str, list[HippoResult]] = field(repr=False)
    pose_fit_cm: float | None = None
    ground_truth: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    parts: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    checkpoints: tuple[str, str] = (
        "checkpoints/pose_kinematic_quadruped.pt",
        "checkpoints/shape_quadruped_stylized.pt",
    )
    alternative: str | None = None
    kinematic: bool = False

    def values(self, method: str, metric: str = "pmd_cm") -> np.ndarray:
        """(n,) float64 per-animal ``metric`` (``"pmd_cm"`` or ``"els"``) of ``method``."""
        return np.array([getattr(r, metric) for r in self.results[method]], dtype=np.float64)


def _check_inputs(characters, poses: QuadrupedPoses, skeleton=None) -> None:
    from zptlib.core.skeleton import QUADRUPED

    skel = skeleton or QUADRUPED
    if not len(characters):
        raise ValueError("no animals to evaluate")
    bad = [c.name for c in characters if c.skeleton.name != skel.name]
    if bad:
        raise ValueError(f"characters {bad} are not on the {skel.name} skeleton")
    p = np.asarray(poses.poses)
    if p.ndim != 3 or p.shape[1:] != (skel.num_joints, 3) or not len(p):
        raise ValueError(f"poses must be (P, {skel.num_joints}, 3) with P > 0, got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("poses contain NaN or infinite values")


@dataclass(frozen=True)
class QuadrupedEvalConfig:
    """What :func:`evaluate_quadrupeds` measures and how.

    Attributes
    ----------
    methods : a subset of :data:`METHODS` (None: all of them, ``"part_level"`` only with a ``part_model``).
    ttt_batch : test-time training poses per run.
    ttt_iterations : Adam steps of test-time training (:class:`zptlib.fitting.ttt.TTTConfig`).
    pose_iterations : steps of the pose-code fit on the avatar.
    seed : seeds the shape and pose-code fits and test-time training.
    keep_predictions : keep every predicted mesh and the ground truth (for pictures; memory P x V).
    set_name : name of the animals' set (:attr:`QuadrupedEvaluation.set`).
    progress : show a progress bar over the animals.
    """

    methods: tuple[str, ...] | None = None
    ttt_batch: int = 64
    ttt_iterations: int = 20
    pose_iterations: int = 100
    seed: int = 0
    keep_predictions: bool = False
    set_name: str = "hippo-test"
    progress: bool = False

    def __post_init__(self):
        if self.methods is not None:
            object.__setattr__(self, "methods", tuple(self.methods))
            unknown = [m for m in self.methods if m not in METHODS]
            if unknown:
                raise ValueError(f"unknown methods {unknown}; choose from {METHODS}")
        if self.ttt_batch < 1:
            raise ValueError(f"ttt_batch must be >= 1, got {self.ttt_batch}")
        if self.ttt_iterations < 0:
            raise ValueError(f"ttt_iterations must be >= 0, got {self.ttt_iterations}")
        if self.pose_iterations < 0:
            raise ValueError(f"pose_iterations must be >= 0, got {self.pose_iterations}")


def evaluate_quadrupeds(characters, poses: QuadrupedPoses, pose_model=None, shape_model=None, *, avatar=None,
                        part_model=None, shape_fits: dict | None = None,
                        config: QuadrupedEvalConfig | None = None) -> QuadrupedEvaluation:  # fmt: skip
    """PMD and ELS of each method on every (animal, pose) pair (see the module docstring).

    Parameters
    ----------
    characters : rigged animals on the quadruped skeleton (the rig is read for the ground truth
        and the body length only: every method sees the rest mesh and the pose).
    poses : the :class:`~zptlib.core.quadruped.QuadrupedPoses` (``(P, 24, 3)`` float32).
    pose_model, shape_model : the quadruped pose module and the shape module it reads (needed only
        for ``"ours_no_ttt"`` and ``"ours"``).
    avatar : the source animal (default: :func:`zptlib.core.quadruped.average_quadruped`): the skinning
        transfer's reference, the pose codes' fit target and TTT's driving avatar.
    part_model : the part-level module (``part_source="labels"``), needed for ``"part_level"``.
    shape_fits : name -> :class:`~zptlib.fitting.shape_fit.ShapeFit` already fitted with ``shape_model`` and
        the config's ``seed`` (the animals' and the avatar's, by ``Character.name``); the others are fitted here.
    config : the methods, test-time training and fit settings, seed and output options
        (:class:`QuadrupedEvalConfig`; default: its defaults).

    Returns
    -------
    :class:`QuadrupedEvaluation`.
    """
    from tqdm.auto import tqdm

    from zptlib.models.baselines import skinning_transfer
    from zptlib.evaluation.metrics import els, pmd
    from zptlib.core.pose import pose_character
    from zptlib.models.deform_mesh import deform
    from zptlib.models.fitted_character import FittedCharacter

    config = config if config is not None else QuadrupedEvalConfig()
    methods, seed = config.methods, config.seed
    keep_predictions, set_name = config.keep_predictions, config.set_name
    if methods is None:
        methods = tuple(m for m in METHODS if m != "part_level" or part_model is not None)
    from zptlib.core.animal import animal

    src = avatar if avatar is not None else average_quadruped()
    fuse_weight = animal(src.skeleton.name).part_fuse_weight
    # The avatar's skeleton is the animals' (the quadruped's, or the creature's of the creature table).
    _check_inputs(characters, poses, src.skeleton)
    if "part_level" in methods and (part_model is None or part_model.config.part_source != "labels"):
        raise ValueError("'part_level' needs part_model, a quadruped pose module with part_source='labels'")
    learned = [m for m in methods if m in ("ours_no_ttt", "ours", "part_level")]
    if learned and (pose_model is None or shape_model is None):
        raise ValueError(
            f"methods {learned} need pose_model and shape_model (the {src.skeleton.name} modules)"
        )
    if learned and pose_model.config.skeleton != src.skeleton.name:
        raise ValueError(
            f"the pose module is on the {pose_model.config.skeleton!r} skeleton, not the {src.skeleton.name}"
        )
    P = len(poses)
    pose_arr = np.asarray(poses.poses, dtype=np.float32)
    codes = source_fit = src_posed = None
    fit_cm = None
    if learned:
        from zptlib.fitting.pose_fit import PoseCodeFitConfig, fit_pose_code
        from zptlib.fitting.shape_fit import fit_shape_code

        with torch.no_grad():
            posed = pose_character(src, pose_arr)
        src_posed = posed.vertices.numpy().astype(np.float32)
        pf = fit_pose_code(posed.joints.numpy(), src_posed, model=pose_model.pose_prior, avatar=src, seed=seed, config=PoseCodeFitConfig(iterations=config.pose_iterations))  # fmt: skip
        codes = torch.as_tensor(np.asarray(pf.codes, dtype=np.float32))
        fit_cm = float(np.mean(pf.vertex_error)) * 100.0 / body_length(src)
        fits = dict(shape_fits or {})
        if "ours" in methods:
            source_fit = fits.get(src.name) or fit_shape_code(shape_model, src, seed=seed)
    out = QuadrupedEvaluation(set_name, poses, {m: [] for m in methods}, fit_cm)
    for ch in tqdm(characters, desc=f"tab3 {set_name}", disable=not config.progress, leave=False):
        with torch.no_grad():
            gt = pose_character(ch, pose_arr).vertices.numpy()
        L = body_length(ch)
        if keep_predictions:
            out.ground_truth[ch.name] = gt
        fit = None
        if learned:
            fit = fits.get(ch.name) or fit_shape_code(shape_model, ch, seed=seed)
        for method in methods:
            t0 = time.perf_counter()
            if method == "nothing":
                pred = np.broadcast_to(ch.vertices, gt.shape)
            elif method == "skinning":
                pred = skinning_transfer((ch.vertices, ch.faces), reference=src).pose(pose_arr)
            elif method == "ours_no_ttt":
                pred = _deform(pose_model, shape_model, ch, fit, codes, pose_arr)
            else:
                labels = out.parts.get(ch.name)
                if labels is None:
                    labels = out.parts[ch.name] = quadruped_parts(shape_model, ch, fit, reference=src,
                                                                  fuse=pose_model, fuse_weight=fuse_weight)  # fmt: skip
            if method == "part_level":
                parted = FittedCharacter(ch.vertices, None, fit.code, labels, height=float(ch.height))
                with torch.no_grad():
                    pred = np.concatenate([
                        deform(part_model, parted, codes[i : i + 32]) for i in range(0, len(codes), 32)
                    ])  # fmt: skip
            elif method == "ours":
                pred = _ttt(pose_model, shape_model, ch, fit, labels, codes, src, source_fit, src_posed,
                            config, pose_arr)  # fmt: skip
            seconds = time.perf_counter() - t0
            p, e = pmd(pred, gt, height=L), els(pred, gt, ch.faces)
            out.results[method].append(HippoResult(
                ch.name, method, float(p.cm), float(e.score), np.asarray(p.per_item_cm, dtype=np.float64),
                np.asarray(e.per_item, dtype=np.float64), L, seconds,
                np.array(pred, dtype=np.float32) if keep_predictions else None,
            ))  # fmt: skip
    assert all(len(v) == len(characters) for v in out.results.values()) and P == len(pose_arr)
    return out


def _deform(model, shape_model, ch, fit, codes, poses, chunk: int = 32) -> np.ndarray:
    """The animal in every pose without test-time training. A ``kinematic`` module turns its joints by
    the poses' own rotations (as the transfer does), over rest joints read with the mesh's areas."""
    from zptlib.models.deform_mesh import deform
    from zptlib.models.fitted_character import FittedCharacter

    kin = model.config.kinematic
    fitted = FittedCharacter(
        ch.vertices, ch.faces if kin else None, fit.code, local=fit.local, height=float(ch.height)
    )
    with torch.no_grad():
        return np.concatenate([deform(model, fitted, codes[i : i + chunk], shape_model=shape_model,
                                      poses=poses[i : i + chunk] if kin else None)
                               for i in range(0, len(codes), chunk)])  # fmt: skip


def _ttt(model, shape_model, ch, fit, labels, codes, src, source_fit, src_posed, config: QuadrupedEvalConfig,
         poses=None):  # fmt: skip
    """The animal in every pose after test-time training, ``config.ttt_batch`` poses per run: (P, V, 3) float32."""
    from zptlib.fitting.ttt import DrivingPair, PoseBatching, TTTConfig, pose_with_ttt
    from zptlib.models.fitted_character import FittedCharacter

    fitted = FittedCharacter(
        ch.vertices, ch.faces, fit.code, labels, local=fit.local, height=float(ch.height)
    )
    drive = DrivingPair(src.vertices, src_posed, source_fit.code, source_fit.local)
    ttt_config = TTTConfig(iterations=config.ttt_iterations, seed=config.seed)
    res = pose_with_ttt(model, fitted, codes, drive, config=ttt_config, shape_model=shape_model,
                        poses=poses if model.config.kinematic else None,
                        batching=PoseBatching(batch=config.ttt_batch))  # fmt: skip
    return res.vertices


# --------------------------------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def hippo_evaluation(config: Tab3Config, checkpoint: str | None = None) -> QuadrupedEvaluation:
    """Tab. 3's evaluation of ``hippo-test`` (cached per process: the table and the notebook share it).

    ``checkpoint``: the quadruped pose module (default: :func:`zptlib.core.quadruped.pose_checkpoint`,
    which names the training commands when it is missing).
    """
    from zptlib import REPO_ROOT
    from zptlib.io.datasets import load_character_set
    from zptlib.models.pose_deform import load_pose_deform
    from zptlib.core.quadruped import pose_checkpoint
    from zptlib.models.shape import load_shape_model

    path = pose_checkpoint(checkpoint).resolve()
    model, ck = load_pose_deform(path)
    shape_path = (REPO_ROOT / ck["config"]["shape_checkpoint"]).resolve()
    shape_model = load_shape_model(shape_path)[0]
    chars = load_character_set("hippo-test", config.preset, samples=False).characters
    poses = evaluation_poses(config.frames_per_clip, config.sampled)
    part_path = REPO_ROOT / "checkpoints" / PART_LEVEL_CHECKPOINT
    part_model = None
    if part_path.exists():
        part_model, pck = load_pose_deform(part_path)
        if (REPO_ROOT / pck["config"]["shape_checkpoint"]).resolve() != shape_path:
            raise ValueError(
                f"{part_path} reads another shape module than {path.name}: retrain it on {shape_path}"
            )
    eval_config = QuadrupedEvalConfig(ttt_batch=config.ttt_batch, ttt_iterations=config.ttt_iterations,
                                      pose_iterations=config.pose_iterations, seed=config.seed,
                                      progress=True)  # fmt: skip
    fits = cached_shape_fits(shape_path, [*chars, average_quadruped()], config.seed)
    ev = evaluate_quadrupeds(chars, poses, model, shape_model, part_model=part_model, shape_fits=fits,
                             config=eval_config)  # fmt: skip
    alt_path = (REPO_ROOT / "checkpoints" / TRANSFORMS_CHECKPOINT).resolve()
    if alt_path != path and alt_path.exists():
        # The learned-transform module beside a committed module of another kind: the recipe it replaced.
        alt, ack = load_pose_deform(alt_path)
        if (REPO_ROOT / ack["config"]["shape_checkpoint"]).resolve() == shape_path:
            extra = evaluate_quadrupeds(chars, poses, alt, shape_model, shape_fits=fits,
                                        config=replace(eval_config, methods=tuple(TRANSFORM_ROWS.values())))  # fmt: skip
            ev.results.update({k: extra.results[m] for k, m in TRANSFORM_ROWS.items()})
            ev.alternative = str(alt_path.relative_to(REPO_ROOT))
    ev.kinematic = bool(model.config.kinematic)
    ev.checkpoints = tuple(str(p.relative_to(REPO_ROOT)) if p.is_relative_to(REPO_ROOT) else str(p)
                           for p in (path, shape_path))  # fmt: skip
    return ev


def cached_shape_fits(
    shape_checkpoint: str | Path, characters, seed: int = 0, skeleton: str = "quadruped"
) -> dict:
    """Shape fits of ``characters`` (name -> :class:`~zptlib.fitting.shape_fit.ShapeFit`) through ``transfer``'s
    on-disk cache (:func:`zptlib.pipeline.transfer.shape_cache_dir`, keyed by the mesh, the checkpoint file and
    its time stamp, and the seed): the same codes as fitting afresh, without the minutes it takes."""
    from zptlib.models.shape import load_shape_model
    from zptlib.pipeline.transfer import Models, fit_cached

    path = Path(shape_checkpoint).resolve()
    models = Models(None, load_shape_model(path)[0], None, str(path), skeleton)
    return {c.name: fit_cached(models, c.vertices, c.faces, seed, True)[0] for c in characters}


def tab3_rows(ev: QuadrupedEvaluation, resamples: int = 2000, seed: int = 0) -> list[dict]:
    """One row per method of ``ev`` (the schema of Tab. 1's rows, :func:`zptlib.evaluation.paper_tables.ordering`
    reads them): mean, sd and 95 % interval over animals, and the paired gap to ``"ours"`` when it
    was evaluated."""
    rows = []
    ours = "ours" in ev.results
    for k in (m for m in ROWS if m in ev.results):
        pmd_v, els_v = ev.values(k, "pmd_cm"), ev.values(k, "els")
        row = {"set": ev.set, "method": ROW_LABELS[k], "method_key": k, "characters": len(pmd_v),
               "pairs": len(pmd_v) * len(ev.poses), "paper": PAPER.get(k)}  # fmt: skip
        versus = (ev.values("ours", "pmd_cm"), ev.values("ours", "els")) if ours and k != "ours" else None
        row.update(
            pose_statistics(pmd_v, els_v, lambda v: bootstrap_mean(v, resamples=resamples, seed=seed), versus)
        )
        rows.append(row)
    return rows


def table_columns() -> list[Column]:
    return [
        Column("set", "set"),
        Column("method", "method"),
        Column("method_key", "key", markdown=False),
        Column("characters", "hippos"),
        Column("pairs", "pairs", markdown=False),
        *statistics_columns(),
        Column("paper", "paper PMD / ELS (SMAL -> hippos, other data)"),
    ]


def tab3(
    preset: str | None = None, checkpoint: str | Path | None = None, config: Tab3Config | None = None
) -> Table:
    """Tab. 3: pose transfer to the unseen hippos of ``hippo-test``, written as ``results/tab3_hippos``."""
    from zptlib.evaluation.paper_tables import ordering

    config = tab3_config(preset, config)
    ev = hippo_evaluation(config, None if checkpoint is None else str(checkpoint))
    rows = tab3_rows(ev, config.resamples, config.seed)
    n_clip = config.frames_per_clip * len(CLIPS)
    if "part_level" in ev.results:
        part_text = (
            f"Part-level network (the paper's SPT family): `checkpoints/{PART_LEVEL_CHECKPOINT}`, one rigid transform "
            "per predicted part from the pose and shape codes (`part_source='labels'`, no residual, trained on the "
            "animals), moving the parts ours uses."
        )
    else:
        part_text = (
            f"No part-level row: `checkpoints/{PART_LEVEL_CHECKPOINT}` (the paper's SPT family) is not there; the "
            f"paper's SPT is {PAPER_SPT}."
        )
    return Table(
        "tab3_hippos",
        f"Tab. 3: pose transfer to unseen hippos ({config.preset} preset)",
        [
            f"Every hippo of `hippo-test` (never in training) x {len(ev.poses)} poses: {config.frames_per_clip} evenly "
            f"spaced frames of each of the {len(CLIPS)} hippo test clips ({', '.join(CLIPS)}; {n_clip} poses) and "
            f"{config.sampled} sampled test poses; ground truth: the hippo posed by its own rig. PMD in cm of the "
            "hippo scaled to a 1 m body length (nose to rump, tail excluded; not the human tables' 1 m height), "
            "ELS on its edges; mean over hippos of each hippo's mean, standard deviation and 95 % bootstrap interval "
            f"over hippos ({config.resamples} draws, seed {config.seed}); the gap to ours is paired per hippo, "
            "'(within spread)' marks a gap whose interval contains 0.",
            "Skinning transfer: the average quadruped's nearest-point weights and joints, aligned by body length "
            f"(`zptlib.models.baselines.quadruped_alignment`), posed by LBS. Ours: `{ev.checkpoints[0]}` on "
            f"the hippo's shape code fitted with `{ev.checkpoints[1]}`, pose codes fitted on the average "
            "quadruped in the same poses (quadruped prior; mean vertex error "
            + ("-" if ev.pose_fit_cm is None else f"{ev.pose_fit_cm:.2f} cm")
            + f"), then test-time training ({config.ttt_iterations} iterations, the Tab. 1 weights) with the "
            "quadruped shape module's parts (refined by the registered average quadruped) and the average quadruped "
            "as the driving avatar."
            + (
                " The module is kinematic: each joint turns by the pose's own rotation about rest joints it reads "
                "off its blend weights (the pose code drives test-time training's driving term only)."
                if ev.kinematic
                else ""
            ),
            *(
                [
                    f"Learned transform net: `{ev.alternative}`, the pose module with one rigid transform per "
                    "joint from the pose and shape codes blended by its weights (the paper's recipe of the pose "
                    "module), on the same codes and with the same test-time training."
                ]
                if ev.alternative
                else []
            ),
            part_text,
            "The paper's column is its Tab. 3 (trained on SMAL animals, tested on hippos): reference numbers on other "
            "data, to compare orderings, not values.",
        ],
        table_columns(),
        rows,
        ordering(
            rows,
            alternatives=("nothing", "skinning", "part_level", "ours_no_ttt", *TRANSFORM_ROWS),
            sets=(ev.set,),
            among="the other rows",
        ),  # fmt: skip
    )
