"""Our rig (:func:`zptlib.pipeline.rig.rig`) against each real character's own rig (issue (V)).

On every humanoid of a real split (:func:`zptlib.evaluation.real_eval.load_real_set`), with the frame
given as :mod:`~zptlib.evaluation.real_eval` gives it:

- **joint error**: our rest joints against the rig's own joints of the same name
  (``RealCharacter.source_rest_joints``), mean distance in cm at 1 m tall;
- **top part**: the share of vertices whose strongest joint (the first of ``JOINTS_0``) lies in the
  same coarse part as the rig's label (:func:`zptlib.io.rig_parts.coarse_labels`);
- **PMD of the rig**: the rig posed by linear blend skinning with its 4 kept influences, driven by
  the source's rotations exactly as :func:`~zptlib.pipeline.transfer.transfer` drives ours (each bone
  turned from the source's own rest), beside :mod:`~zptlib.evaluation.real_eval`'s rows for the
  same characters: do nothing, skinning transfer, ours without and with test-time training.

The real quadrupeds are rigged the same way, on the quadruped skeleton, when the committed quadruped
pose module is kinematic (:func:`riggable`); the two-legged creatures have no skeleton of their own
yet (issue (W)): they are counted, not rigged.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np

from zptlib.core.skeleton import HUMAN
from zptlib.core.skeleton import get as get_skeleton
from zptlib.evaluation.metrics import pmd
from zptlib.io.rig_parts import coarse_labels

__all__ = ["RigResult", "evaluate_rigs", "riggable", "rig_tables", "RIG_ROWS", "HUMANOID_CLASSES"]

#: The classes of the real suite our (human) skeleton rigs; the two-legged creatures are (W)'s.
HUMANOID_CLASSES = ("realistic", "stylized")

#: The rows of :mod:`zptlib.evaluation.real_eval` shown beside the rig (their labels there).
RIG_ROWS = ("do nothing", "(a) skinning transfer", "(c) ours w/o test-time training", "ours (+ TTT)")


@dataclass(frozen=True)
class RigResult:
    """One character's rig numbers.

    Attributes
    ----------
    id, cls : the character and its class.
    joint_cm : mean rest-joint distance to the rig's own joints (cm at 1 m tall).
    joints_compared : how many joints have a counterpart in the character's rig.
    top_part : share (0-1) of vertices whose strongest joint is in the rig's coarse part.
    pmd_rig : PMD (cm at 1 m tall) of the rig driven by the source's rotations, its module first adapted
        to the character by test-time training on the clip's frames (what ``zpt rig`` does).
    pmd_zero_shot : the same without test-time training.
    pmd_all_influences : the same with every joint's weight kept (the implicit deformation's blend):
        what keeping 4 influences costs.
    pmd_oracle : the oracle: the character's own skinning weights summed onto our joints, at its own
        joints (ours where its rig has none), driven by the same rotations; None for a set built
        without them.
    frames : frames scored.
    """

    id: str
    cls: str
    joint_cm: float
    joints_compared: int
    top_part: float
    pmd_rig: float
    pmd_zero_shot: float
    pmd_all_influences: float
    pmd_oracle: float | None
    frames: int


def riggable(character) -> bool:
    """Whether a real character is rigged here: a humanoid of :data:`HUMANOID_CLASSES`, or a character
    of another skeleton whose committed pose module is kinematic (a quadruped)."""
    from zptlib.pipeline.transfer import load_models

    if character.skeleton == HUMAN.name:
        return character.cls in HUMANOID_CLASSES
    return bool(load_models(skeleton=character.skeleton).pose_model.config.kinematic)


def evaluate_rigs(characters, *, seed: int = 0, progress: bool = True) -> list[RigResult]:
    """:class:`RigResult` of every :func:`riggable` character among ``characters``.

    Parameters
    ----------
    characters : :class:`~zptlib.evaluation.real_eval.RealCharacter` values.
    seed : seeds the shape fits and the pose fits.
    progress : a progress bar.
    """
    from tqdm.auto import tqdm

    from zptlib.pipeline.rig import RigConfig, pose_rig, rig, top_influences
    from zptlib.pipeline.transfer import Joints, TransferConfig, load_models, prepare_character, resolve_pose

    out = []
    chosen = [c for c in characters if riggable(c)]
    for ch in tqdm(chosen, desc="rigs", unit="character", disable=not progress):
        skel = get_skeleton(ch.skeleton)
        models = load_models(skeleton=skel.name)
        cfg = TransferConfig(up=ch.up, forward=ch.forward, units=1.0, root_motion=False, seed=seed,
                             force_biped=True, rest_pose="as-is", skeleton=skel.name)  # fmt: skip
        src = Joints(ch.source_joints, ch.source_names, name_map=None, rest=ch.source_rest_joints,
                     rotations=ch.source_rotations, rotation_names=ch.source_rotation_names)  # fmt: skip
        sp = resolve_pose(src, prior=models.prior, iterations=cfg.pose_iterations, seed=seed)
        prepared = prepare_character((ch.rest.astype(np.float64), ch.faces), config=cfg, models=models)
        rg = rig(prepared, models=models, config=cfg, adapt_to=[sp])
        zero = rig(prepared, models=models, config=cfg, rig_config=RigConfig(ttt_frames=0))
        gt = ch.posed.astype(np.float64)
        posed = pose_rig(rg, sp.poses, canonical=False)
        pmd_zero = float(pmd(pose_rig(zero, sp.poses, canonical=False), gt, height=ch.height).cm)
        full = replace(zero)
        full.skin_joints, full.skin_weights = top_influences(zero.weights, zero.num_joints)
        posed_full = pose_rig(full, sp.poses, canonical=False)
        oracle = None
        if ch.own_weights is not None:
            orc = replace(rg)
            own = np.asarray(ch.own_joints, np.float64)
            have = np.isfinite(own).all(axis=1)
            orc.canonical_joints = np.where(
                have[:, None],
                prepared.normalisation.apply(np.where(have[:, None], own, 0.0)),
                rg.canonical_joints,
            ).astype(np.float32)
            w = np.asarray(ch.own_weights, np.float64)
            orc.skin_joints, orc.skin_weights = top_influences(
                w / np.maximum(w.sum(1, keepdims=True), 1e-12), rg.num_joints
            )
            oracle = float(pmd(pose_rig(orc, sp.poses, canonical=False), gt, height=ch.height).cm)
        to_canon = prepared.normalisation.rotation  # the file's axes -> the canonical ones
        ours = {n: j for n, j in zip(skel.joint_names, rg.joints @ to_canon.T)}
        pairs = [(ours[n], t) for n, t in zip(ch.source_names, ch.source_rest_joints) if n in ours]
        dist = [np.linalg.norm(a - b) for a, b in pairs]
        top = skel.joint_to_part[rg.skin_joints[:, 0]]
        a, _ = coarse_labels(top, skel, limbs=ch.coarse_limbs)
        b, _ = coarse_labels(ch.labels, skel, limbs=ch.coarse_limbs)
        out.append(RigResult(
            id=ch.id, cls=ch.cls, joint_cm=100.0 * float(np.mean(dist)) / ch.height, joints_compared=len(pairs),
            top_part=float((a == b).mean()), pmd_rig=float(pmd(posed, gt, height=ch.height).cm), pmd_zero_shot=pmd_zero,
            pmd_all_influences=float(pmd(posed_full, gt, height=ch.height).cm), pmd_oracle=oracle, frames=len(gt),
        ))  # fmt: skip
    return out


@functools.lru_cache(maxsize=2)
def _rig_results(split: str, preset: str | None) -> tuple[RigResult, ...]:
    from zptlib.evaluation.real_eval import load_real_set

    return tuple(evaluate_rigs(load_real_set(split, preset), progress=False))


def rig_tables(preset: str | None = None, split: str = "test"):
    """``results/real_rig``: per class of the split's rigged characters (:func:`riggable`), the rig's joint error, top-part
    agreement and PMD beside :mod:`~zptlib.evaluation.real_eval`'s rows; and the share our rig's PMD is
    above ours without test-time training (the same weights, all of them)."""
    from zptlib.evaluation.real_eval import real_results
    from zptlib.evaluation.tables import Column, Table

    rigs = _rig_results(split, preset)
    real = {r.id: r for r in real_results(split, preset)}
    rows = []
    for cls in sorted({r.cls for r in rigs}):
        rs = [r for r in rigs if r.cls == cls]
        row = {
            "split": split, "class": cls, "characters": len(rs),
            "joint error (cm)": float(np.mean([r.joint_cm for r in rs])),
            "top part (%)": 100.0 * float(np.mean([r.top_part for r in rs])),
        }  # fmt: skip
        for label in RIG_ROWS:
            vals = [real[r.id].pmd[label] for r in rs if label in real[r.id].pmd]
            row[label] = float(np.mean(vals)) if len(vals) == len(rs) else float("nan")
        row["our rig (4 influences)"] = float(np.mean([r.pmd_rig for r in rs]))
        row["our rig, no TTT"] = float(np.mean([r.pmd_zero_shot for r in rs]))
        row["our rig, no TTT, all influences"] = float(np.mean([r.pmd_all_influences for r in rs]))
        oracles = [r.pmd_oracle for r in rs if r.pmd_oracle is not None]
        row["oracle (own weights)"] = float(np.mean(oracles)) if len(oracles) == len(rs) else None
        ours = row["ours (+ TTT)"]
        row["rig / ours"] = row["our rig (4 influences)"] / ours if ours > 0 else float("nan")
        rows.append(
            {
                k: round(v, 3 if k == "rig / ours" else 2) if isinstance(v, float) else v
                for k, v in row.items()
            }
        )
    cols = [Column(k, k) for k in rows[0]] if rows else []
    notes = [
        "PMD in cm at 1 m tall on the split's humanoids and animals (the quadruped skeleton); the frame given. The rig: `zptlib.pipeline.rig.rig` "
        "(our skeleton at the pose module's rest joints, its blend weights, the 4 strongest per vertex), posed "
        "by the source's rotations as `transfer` poses ours, its module first adapted to the character by test-time "
        "training on the clip's frames (what `zpt rig` does; 'no TTT': the zero-shot module); 'all influences' keeps "
        "every joint's weight (the implicit deformation without test-time training, up to float round-off). The oracle: the character's "
        "own skinning weights summed onto our joints, at its own joint positions, driven by the same rotations.",
        "Joint error: our rest joints against the character's own rig joints of the same name; top part: the "
        "share of vertices whose strongest joint lies in the rig's coarse part.",
    ]
    return Table("real_rig", f"Our rig on the real {split} split's humanoids and animals", notes, cols, rows)
