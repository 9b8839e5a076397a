"""Evaluation loops: what ``make reproduce``, the notebooks and the benchmarks measure, in one place.

- the shape module on unseen characters (:func:`evaluate_characters`, :func:`evaluate_sets`):
  volumetric IoU of the fitted reconstruction and vertex part accuracy against each character's
  own rig, beside the nearest-point baseline;
- the pose prior on the 28 test motions (:func:`evaluate_pose_prior`): encode/decode and
  pose-code fitting errors per clip.

Every loop takes an explicit ``seed``: same seed, same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from zptlib.baselines import nearest_point_parts
from zptlib.datasets import load_character_set
from zptlib.metrics import part_accuracy
from zptlib.shape import ShapeAutoDecoder, load_shape_model
from zptlib.shape_fit import ShapeFit, fit_shape_code, predict_parts, volumetric_iou

__all__ = ["CharacterEvaluation", "evaluate_characters", "EvaluationRow", "evaluate_sets", "MotionRow",
           "PosePriorEvaluation", "evaluate_pose_prior"]  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Shape module
# ---------------------------------------------------------------------------------------------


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
    rows = []
    for c in tqdm(characters, desc="fit", disable=not progress, leave=False):
        fit = fit_shape_code(model, c, seed=seed, device=device, **fit_kw)
        iou = volumetric_iou(model, c, fit, n=iou_points, seed=seed, device=device)
        pred = predict_parts(model, c, fit, device=device)
        gt = c.part_labels()
        acc = part_accuracy(pred.labels, gt, num_parts=model.config.num_parts).accuracy
        raw = part_accuracy(pred.raw_labels, gt, num_parts=model.config.num_parts).accuracy
        rows.append(
            CharacterEvaluation(
                c.name, iou, acc, raw, fit.seconds, fit.iterations, float(fit.code.norm()), fit
            )
        )
    return rows


@dataclass
class EvaluationRow:
    """One line of the part-accuracy table (means over a test set's characters).

    Attributes
    ----------
    set : test set name.
    method : ``"nearest-point"``, ``"w/o inv"`` or ``"full"``.
    part_accuracy : mean vertex part accuracy (fraction).
    raw_part_accuracy : the same without mesh smoothing of ``P`` (the baseline: equal).
    iou : mean volumetric IoU of the fitted reconstruction (NaN for the baseline).
    fit_seconds : mean fit time (NaN for the baseline).
    characters : characters evaluated.
    per_character : per-character accuracy, in set order.
    evaluations : the per-character :class:`CharacterEvaluation` (empty for the
        baseline).
    """

    set: str
    method: str
    part_accuracy: float
    raw_part_accuracy: float
    iou: float
    fit_seconds: float
    characters: int
    per_character: list[float] = field(repr=False)
    evaluations: list = field(default_factory=list, repr=False)


def evaluate_sets(checkpoints: dict[str, str | Path], sets: tuple[str, ...] = ("stylized-test", "clothed-test"),
                  preset: str | None = None, *, seed: int = 0, iou_points: int = 100_000,
                  progress: bool = True) -> list[EvaluationRow]:  # fmt: skip
    """Part accuracy (and IoU) of the nearest-point baseline and of each checkpoint on test sets.

    Parameters
    ----------
    checkpoints : method name -> checkpoint path, e.g. ``{"w/o inv": ..., "full": ...}``.
    sets : test sets (their ground truth: each character's own rig, ``Character.part_labels()``).
    preset : data preset of the test sets.
    seed : seeds every fit and IoU sample: same seed, same table.
    """
    models = {k: load_shape_model(p)[0] for k, p in checkpoints.items()}
    rows = []
    for set_name in sets:
        chars, _, _ = load_character_set(set_name, preset, samples=False)
        base = [part_accuracy(nearest_point_parts(c).labels, c.part_labels()).accuracy for c in chars]
        b = float(np.mean(base))
        rows.append(
            EvaluationRow(set_name, "nearest-point", b, b, float("nan"), float("nan"), len(chars), base)
        )
        for method, model in models.items():
            ev = evaluate_characters(model, chars, seed=seed, iou_points=iou_points, progress=progress)
            accs = [e.part_accuracy for e in ev]
            rows.append(EvaluationRow(set_name, method, float(np.mean(accs)), float(np.mean([e.raw_part_accuracy for e in ev])),
                                      float(np.mean([e.iou for e in ev])),
                                      float(np.mean([e.fit_seconds for e in ev])), len(chars), accs, ev))  # fmt: skip
    return rows


# ---------------------------------------------------------------------------------------------
# Pose prior
# ---------------------------------------------------------------------------------------------


@dataclass
class MotionRow:
    """Pose-prior errors on one test motion (centimetres).

    Attributes
    ----------
    name : motion name.
    frames : frames in the clip.
    recon_mpjpe_cm, recon_mpve_cm : mean per-joint / per-vertex error of ``decode(encode(pose))``
        on the avatar, over all frames.
    fit_mpjpe_cm, fit_mpve_cm : the same for :func:`~zptlib.pose_fit.fit_pose_code` on the posed
        avatar mesh, over the fitted frames.
    fitted_frames : frames fitted (every ``frame_step``-th).
    """

    name: str
    frames: int
    recon_mpjpe_cm: float
    recon_mpve_cm: float
    fit_mpjpe_cm: float
    fit_mpve_cm: float
    fitted_frames: int


@dataclass
class PosePriorEvaluation:
    """:func:`evaluate_pose_prior` result: one row per clip and the frame-weighted means.

    Attributes
    ----------
    rows : per motion.
    mean : a :class:`MotionRow` named ``"all"`` with frame-weighted means.
    frame_step : every n-th frame was fitted.
    avatar_height : height of the avatar (metres).
    """

    rows: list[MotionRow]
    mean: MotionRow
    frame_step: int
    avatar_height: float


def evaluate_pose_prior(prior, avatar, motions, *, frame_step: int = 1, seed: int = 0) -> PosePriorEvaluation:
    """Encode/decode and fit errors of a pose prior on motion clips, on the avatar.

    Parameters
    ----------
    prior : a :class:`~zptlib.pose_prior.PosePrior`.
    avatar : the Character the errors are measured on (the average human).
    motions : list of :class:`~zptlib.pose.Motion` (the 28 test clips).
    frame_step : fit every n-th frame of each clip (the fit is the slow part).
    seed : seed of the fit.
    """
    from zptlib.pose import pose_character
    from zptlib.pose_fit import fit_pose_code

    rows, tot, frames = [], np.zeros(4), np.zeros(2)
    for clip in motions:
        gt = pose_character(avatar, clip.poses)
        with torch.no_grad():
            rec = pose_character(avatar, prior.decode(prior.encode(clip.poses)))
        rec_j = (rec.joints - gt.joints).norm(dim=-1).mean().item() * 100
        rec_v = (rec.vertices - gt.vertices).norm(dim=-1).mean().item() * 100
        target = pose_character(avatar, clip.poses[::frame_step], clip.transl[::frame_step])
        fit = fit_pose_code(
            target.joints.numpy(), target.vertices.numpy(), model=prior, avatar=avatar, seed=seed
        )
        n, nf = clip.num_frames, len(target.joints)
        rows.append(MotionRow(clip.name, n, rec_j, rec_v, fit.mpjpe_cm, fit.mpve_cm, nf))
        tot += [rec_j * n, rec_v * n, fit.mpjpe_cm * nf, fit.mpve_cm * nf]
        frames += [n, nf]
    m = tot / np.repeat(frames, 2)
    mean = MotionRow("all", int(frames[0]), *(float(x) for x in m), int(frames[1]))
    return PosePriorEvaluation(rows, mean, frame_step, float(avatar.height))
