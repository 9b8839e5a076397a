"""The kit on real rigged characters: Tab. 1's rows and part accuracy on ``real-val`` / ``real-test``.

Each character of a real set (written by the kit's dataset builder; this module only reads) is posed
by every method through :func:`zptlib.pipeline.transfer.transfer`, the product's own path, driven by the
posed joints of the character's own rig with its rest (:class:`zptlib.pipeline.transfer.Joints` with
``rest``: each bone turned from the rig's own rest, as animators retarget), with the file's frame
given (glTF: +Y up, facing +Z, metres) and no root motion; the truth is the character's own
skinning in the same frames. Rows: do nothing (the rest mesh), (a) skinning transfer from the
average human, (b) the part-level network, (c) ours without test-time training, (d) the paper's
recipe, ours, and ours with up, forward and units detected (the input path a user's file takes). PMD is in centimetres at 1 m tall (the rest's height), ELS over the mesh's edges.

Part accuracy is on coarse parts (:data:`zptlib.io.rig_parts.COARSE_PARTS`: neck with head, pelvis,
abdomen and chest as one torso), the labels of the rig's bones (:mod:`zptlib.io.rig_parts`) against
ours (the parts :func:`~zptlib.pipeline.transfer.prepare_character` predicts) and nearest-point transfer
from the average human (:func:`zptlib.models.baselines.nearest_point_parts`). Quadrupeds are read by the
quadruped modules, driven the same way by their rig's clips read onto the quadruped skeleton
(:func:`zptlib.io.rig_parts.map_rig`); their rows are the methods with quadruped modules
(:data:`zptlib.pipeline.config.QUADRUPED_METHODS`: skinning transfer from the average quadruped, the
quadruped part-level network, ours). Bipeds and creatures go the human way; a creature the biped check refuses is posed anyway
(``force_biped``) and counted in ``refused``.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from zptlib.core import mesh as meshlib
from zptlib.io.datasets import set_dir
from zptlib.evaluation.metrics import els, pmd
from zptlib.io.rig_parts import coarse_labels
from zptlib.core.skeleton import HUMAN, QUADRUPED
from zptlib.core.skeleton import get as get_skeleton

__all__ = ["RealCharacter", "RealResult", "load_real_set", "evaluate_real", "ROWS", "real_tables"]

#: (row label, TransferConfig overrides; None: do nothing).
ROWS: tuple[tuple[str, dict | None], ...] = (
    ("do nothing", None),
    ("(a) skinning transfer", {"method": "skinning"}),
    ("(b) part-level network", {"method": "part-level"}),
    ("(c) ours w/o test-time training", {"method": "ours", "ttt": False}),
    ("(d) ours, paper's recipe + TTT", {"method": "paper-recipe"}),
    ("ours (+ TTT)", {"method": "ours"}),
    # The input path as a user meets it: up, forward and units found instead of given, from the
    # mesh alone (arrays) and from the file (its format's convention, checked by the detector).
    ("ours, frame detected", {"method": "ours", "up": "auto", "forward": "auto", "units": "auto"}),
    (
        "ours, frame from the file",
        {"method": "ours", "up": "auto", "forward": "auto", "units": "auto"},
        None,
        True,
    ),
)


@dataclass(frozen=True)
class RealCharacter:
    """One character of a real set.

    Attributes
    ----------
    id, cls, style, licence, source : what and whose it is (``cls``: realistic, stylized,
        creature, quadruped).
    family : its style family (robot, chibi, mannequin, ...: ``style_family`` in the real
        assets' ``sources.json``; empty in a set built before it was kept).
    rest : (V, 3) float32 rest vertices in the file's frame; faces : (F, 3) int64.
    labels : (V,) int64 fine parts of the rig's skeleton table (``skeleton``).
    posed : (N, V, 3) float32 the truth, root translation removed.
    source_joints : (N, J, 3) float32 posed joints in the canonical axes; source_names : (J,) ours;
    source_rest_joints : (J, 3) float32 the same joints at the rig's rest (the pose source turns
        each bone from there: :class:`zptlib.pipeline.transfer.Joints` ``rest``).
    source_rotations : (T, J, 3, 3) float32 each source joint's world turn from its bind pose
        (the rig's own rotations, twists included), or None in a set built before they were kept;
        source_rotation_names : their joints (``source_names`` and joints on another's place).
    skeleton : ``"human"`` or ``"quadruped"``; forward : the file's forward axis; height : metres.
    coarse_limbs : the rig has single-bone limbs: parts are scored per whole limb.
    file : the asset file (the product's input path: the file's own format conventions), if on disk.
    own_weights : (V, K) float32 the rig's own skinning weights summed onto our joints
        (:meth:`zptlib.io.rig_parts.RigMap.joint_weights`), or None in a set built before they were kept;
        own_joints : (K, 3) float32 rest positions in the file's frame of our joints the rig has (NaN: none).
    """

    id: str
    cls: str
    style: str
    licence: str
    source: str
    rest: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    labels: np.ndarray = field(repr=False)
    posed: np.ndarray = field(repr=False)
    source_joints: np.ndarray = field(repr=False)
    source_names: tuple[str, ...] = field(repr=False)
    source_rest_joints: np.ndarray = field(repr=False, default=None)
    source_rotations: np.ndarray | None = field(repr=False, default=None)
    source_rotation_names: tuple[str, ...] | None = None
    skeleton: str = "human"
    forward: str = "+z"
    up: str = "+y"
    height: float = 1.0
    coarse_limbs: bool = False
    file: Path | None = None
    own_weights: np.ndarray | None = field(repr=False, default=None)
    own_joints: np.ndarray | None = field(repr=False, default=None)
    family: str = ""


def _asset_path(ref: str | None) -> Path | None:
    from zptlib import REPO_ROOT

    if not ref:
        return None
    p = Path(ref) if Path(ref).is_absolute() else REPO_ROOT / ref
    return p if p.is_file() else None


def load_real_set(split: str, preset: str | None = None) -> list[RealCharacter]:
    """The characters of ``real-<split>`` (``"val"`` or ``"test"``).

    Raises
    ------
    FileNotFoundError
        When the set is not built (``make data SET=real-val``).
    """
    d = set_dir(f"real-{split}", preset)
    index = d / "characters.json"
    if not index.exists():
        raise FileNotFoundError(f"{d} is not built: run `make data SET=real-{split}`")
    out = []
    for r in json.loads(index.read_text()):
        a = np.load(d / f"{r['id']}.npz")
        out.append(
            RealCharacter(
                id=r["id"], cls=r["class"], style=r.get("style", ""), licence=r.get("licence", ""),
                source=r.get("source", ""), rest=a["rest"], faces=a["faces"].astype(np.int64),
                labels=a["labels"].astype(np.int64), posed=a["posed"], source_joints=a["source_joints"],
                source_names=tuple(str(n) for n in a["source_names"]), source_rest_joints=a["source_rest_joints"],
                source_rotations=a["source_rotations"] if "source_rotations" in a else None,
                source_rotation_names=tuple(str(n) for n in a["source_rotation_names"])
                if "source_rotation_names" in a else None,
                skeleton=str(a["skeleton"]),
                forward=str(a["forward"]), up=str(a["up"]), height=float(a["height"]),
                coarse_limbs=bool(a["coarse_limbs"]) if "coarse_limbs" in a else False,
                file=_asset_path(r.get("file")),
                own_weights=a["own_weights"] if "own_weights" in a else None,
                own_joints=a["own_joints"] if "own_joints" in a else None, family=r.get("family", ""),
            )
        )  # fmt: skip
    return out


@dataclass(frozen=True)
class RealResult:
    """One character's numbers.

    Attributes
    ----------
    id, cls, style : the character; family : its style family.
    pmd : row label -> mean PMD (cm at 1 m tall) over its frames; els : row label -> mean ELS.
    parts_ours, parts_nearest : coarse part accuracy (0-1) of ours and of nearest-point transfer.
    parts_synthetic : the same of the shape module before real characters joined its part head's
        fine-tune (``checkpoints/shape_synthetic_parts.pt``) on ours' prepared fit, or None (no such
        checkpoint, or a quadruped).
    refused : the biped check refused it (it was posed all the same).
    frames : frames scored.
    failures : ``"<id> / <row>: <error>"`` of every row that raised on it (the row is then missing).
    skeleton : the skeleton it was posed on (``"human"``, ``"quadruped"``, ``"creature"``).
    """

    id: str
    cls: str
    style: str
    pmd: dict[str, float]
    els: dict[str, float]
    parts_ours: float
    parts_nearest: float
    refused: bool
    frames: int
    failures: tuple[str, ...] = ()
    family: str = ""
    parts_synthetic: float | None = None
    skeleton: str = "human"


def _coarse_accuracy(pred: np.ndarray, gt: np.ndarray, skeleton, limbs: bool = False) -> float:
    a, _ = coarse_labels(pred, skeleton, limbs=limbs)
    b, _ = coarse_labels(gt, skeleton, limbs=limbs)
    return float((a == b).mean())


def evaluate_real(
    characters, *, rows=ROWS, seed: int = 0, progress: bool = True, rig_rotations: bool = True
) -> list[RealResult]:
    """Every row of :data:`ROWS` (or ``rows``) and part accuracy on each character.

    Parameters
    ----------
    characters : :class:`RealCharacter` values (:func:`load_real_set`).
    rows : the rows to compute: ``(label, TransferConfig overrides or None)``, or
        ``(label, overrides, pose_checkpoint[, from_file])``: a pose module other than the method's
        committed one (None: that one), and the target read from its file (the product's input path)
        instead of as arrays.
    seed : seeds the shape fits and TTT.
    rig_rotations : the source rig's own joint rotations drive ours (``Joints.rotations``); False:
        only its joint positions, the rotations their bone directions imply.

    Returns
    -------
    list of :class:`RealResult`, in the given order.
    """
    from tqdm.auto import tqdm

    from zptlib.models.baselines import nearest_point_parts
    from zptlib.pipeline.config import SKELETON_METHODS
    from zptlib.pipeline.transfer import (
        Joints, TransferConfig, check_biped, effective_rest_pose, load_models, prepare_character, transfer,
    )  # fmt: skip

    models: dict[str, object] = {}

    def model(method: str, skeleton: str = "human", checkpoint: str | None = None):
        key = f"{method}/{skeleton}/{checkpoint}"
        if key not in models:
            models[key] = load_models(checkpoint, method=method, skeleton=skeleton)
        return models[key]

    synthetic = _synthetic_part_head()
    out = []
    failures: list[str] = []
    for ch in tqdm(list(characters), desc="real characters", unit="character", disable=not progress):
        base = TransferConfig(
            up=ch.up, forward=ch.forward, units=1.0, root_motion=False, seed=seed, force_biped=True,
            skeleton=ch.skeleton,
        )  # fmt: skip
        mesh = (ch.rest.astype(np.float64), ch.faces)
        gt = ch.posed.astype(np.float64)
        p_res: dict[str, float] = {}
        e_res: dict[str, float] = {}
        animal = ch.skeleton != HUMAN.name  # an animal: the quadruped's or the creature's modules
        skel = get_skeleton(ch.skeleton)
        prepared_by: dict[str, object] = {}
        src = Joints(ch.source_joints, ch.source_names, name_map=None, rest=ch.source_rest_joints,
                     rotations=ch.source_rotations if rig_rotations else None,
                     rotation_names=ch.source_rotation_names if rig_rotations else None)  # fmt: skip
        for label, over, *extra in rows:
            ckpt = extra[0] if extra else None
            from_file = len(extra) > 1 and extra[1]
            if from_file and ch.file is None:
                continue  # the asset is not on this machine: no file to read
            if over is not None and over.get("method", "ours") not in SKELETON_METHODS[skel.name]:
                continue  # no module of this method for the skeleton (the paper's recipe for animals)
            if ckpt is not None and _checkpoint_skeleton(ckpt) != skel.name:
                continue  # a pose module of another skeleton (a human module's row on an animal)
            target = str(ch.file) if from_file else mesh
            if over is None:
                pred = np.broadcast_to(ch.rest, gt.shape)
            else:
                m = model(over.get("method", "ours"), skel.name, ckpt)
                cfg = replace(base, **over)
                cfg = replace(cfg, rest_pose=effective_rest_pose(cfg, src))  # as transfer() prepares
                key = (*_prepared_key(m, cfg), from_file)
                try:
                    if key not in prepared_by:
                        prepared_by[key] = prepare_character(target, config=cfg, models=m)
                    res = transfer(
                        target, src, config=replace(base, **over), models=m, character=prepared_by[key],
                        progress=False,
                    )  # fmt: skip
                except ValueError as exc:
                    # A method that fails on a real character is a result too: counted, not hidden.
                    failures.append(f"{ch.id} / {label}: {exc}")
                    continue
                pred = res.vertices
            p_res[label] = float(pmd(pred, gt, height=ch.height).cm)
            e_res[label] = float(els(pred, gt, ch.faces).score)
        ours_models = model("ours", skel.name)
        pcfg = replace(base, rest_pose=effective_rest_pose(base, src))
        prepared = prepared_by.get((*_prepared_key(ours_models, pcfg), False)) or prepare_character(
            mesh, config=pcfg, models=ours_models
        )
        if animal:
            refused = False
            near = _quadruped_nearest(prepared, skel.name)
        else:
            refused = bool(check_biped(_canonical(mesh, base), raise_error=False).problems)
            near = nearest_point_parts(prepared.canonical.astype(np.float64)).labels
            if synthetic is not None:
                from zptlib.fitting.shape_fit import predict_parts

                # The same fit (the head's fine-tune leaves F and O, so the fit, as they were).
                fit_labels = predict_parts(synthetic, (prepared.fit_vertices, prepared.fit_faces), prepared.shape_fit,
                                           fuse=ours_models.pose_model).labels  # fmt: skip
                parts_syn = _coarse_accuracy(
                    fit_labels[prepared.vertex_map], ch.labels, skel, ch.coarse_limbs
                )
        out.append(
            RealResult(
                id=ch.id, cls=ch.cls, style=ch.style, pmd=p_res, els=e_res,
                parts_ours=_coarse_accuracy(prepared.parts, ch.labels, skel, ch.coarse_limbs),
                parts_nearest=_coarse_accuracy(near, ch.labels, skel, ch.coarse_limbs), refused=refused, frames=len(gt),
                failures=tuple(f for f in failures if f.startswith(f"{ch.id} / ")), family=ch.family,
                parts_synthetic=parts_syn if not animal and synthetic is not None else None, skeleton=skel.name,
            )
        )  # fmt: skip
    return out


@functools.lru_cache(maxsize=16)
def _checkpoint_skeleton(path: str) -> str:
    """The skeleton a pose checkpoint's module is on (its config's ``model.skeleton``)."""
    from zptlib.io.checkpoint import load_checkpoint
    from zptlib.models.pose_deform import CHECKPOINT_KIND

    return load_checkpoint(path, CHECKPOINT_KIND).get("config", {}).get("model", {}).get("skeleton", "human")


def _synthetic_part_head():
    """The shape module with the part head it had before real-train joined the fine-tune, or None."""
    from zptlib import REPO_ROOT
    from zptlib.models.shape import COMMITTED_CHECKPOINTS, load_shape_model

    path = REPO_ROOT / "checkpoints" / COMMITTED_CHECKPOINTS["synthetic P"]
    return load_shape_model(path)[0] if path.exists() else None


def _prepared_key(models, config) -> tuple:
    """What a prepared character depends on: the shape module and the preparation's settings."""
    return (id(models.shape_model), config.up, config.forward, config.units, config.rest_pose, config.max_fit_faces,
            config.seed)  # fmt: skip


def _canonical(mesh, config):
    from zptlib.io import meshio

    return meshio.to_canonical(mesh[0], mesh[1], up=config.up, forward=config.forward, units=config.units)


def _quadruped_nearest(prepared, skeleton: str = "quadruped") -> np.ndarray:
    """Nearest-point parts from the average quadruped (or creature), aligned as the animal baselines
    align it."""
    from scipy.spatial import cKDTree

    from zptlib.core.animal import animal
    from zptlib.models.baselines import quadruped_alignment

    ref = animal(skeleton).average()
    v = prepared.canonical.astype(np.float64)
    align = quadruped_alignment(v, ref)
    _, j = cKDTree(align.apply(ref.vertices)).query(v)
    return ref.part_labels()[j].astype(np.int64)


# --------------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------------


def _synthetic_ratio(results_dir: Path) -> float | None:
    """ours / skinning transfer PMD on the synthetic stylized-test, from the committed Tab. 1."""
    import pandas as pd

    p = results_dir / "tab1_pose_transfer.csv"
    if not p.exists():
        return None
    df = pd.read_csv(p)
    sty = df[df["set"] == "stylized-test"].set_index("method_key")["pmd_cm"]
    if "ours" not in sty or "skinning" not in sty:
        return None
    return float(sty["ours"]) / float(sty["skinning"])


def real_tables(results: list[RealResult], split: str, synthetic_ratio: float | None = None):
    """``(summary, per_character)`` :class:`zptlib.evaluation.tables.Table` values of a split's results.

    The summary has one line per class and row: mean PMD and ELS over the class's characters, the
    ratio of the row's PMD to skinning transfer's (beside the synthetic stylized-test ratio of ours),
    and, on the ``ours`` line, coarse part accuracy of ours and of nearest-point.
    """
    from zptlib.evaluation.tables import Column, Table

    # One block per class and skeleton posed on: a class's creatures on the creature skeleton have
    # other rows (no part-level network, no paper recipe) than its robots on the human one.
    groups = [
        (c, sk) for c in ("realistic", "stylized", "creature", "quadruped") for sk in ("human", "creature", "quadruped")
        if any(r.cls == c and r.skeleton == sk for r in results)
    ]  # fmt: skip
    lines = []
    for c, sk in groups:
        rs = [r for r in results if r.cls == c and r.skeleton == sk]
        labels = [lab for lab, *_ in ROWS if any(lab in r.pmd for r in rs)]
        skin_rows = [r.pmd["(a) skinning transfer"] for r in rs if "(a) skinning transfer" in r.pmd]
        skin = float(np.mean(skin_rows)) if skin_rows else None
        for lab in labels:
            # A row that failed on a character is left out of its mean (real_per_character names it).
            p = float(np.mean([r.pmd[lab] for r in rs if lab in r.pmd]))
            line = {
                "split": split, "class": c, "skeleton": sk, "characters": len(rs), "row": lab, "PMD cm": round(p, 2),
                "ELS": round(float(np.mean([r.els[lab] for r in rs if lab in r.els])), 3),
                "x skinning": round(p / skin, 2) if skin else "",
            }  # fmt: skip
            lines.append(line)
        lines.append({
            "split": split, "class": c, "skeleton": sk, "characters": len(rs), "row": "coarse parts: ours / nearest-point",
            "PMD cm": "", "ELS": "",
            "x skinning": "",
            "parts ours %": round(100 * float(np.mean([r.parts_ours for r in rs])), 1),
            "parts nearest %": round(100 * float(np.mean([r.parts_nearest for r in rs])), 1),
            "parts synthetic-only P %": _mean_pct([r.parts_synthetic for r in rs]),
            "refused": sum(r.refused for r in rs),
        })  # fmt: skip
    if synthetic_ratio is not None:
        lines.append({
            "split": "synthetic stylized-test", "class": "stylized (synthetic)", "characters": "", "row": "ours (+ TTT)",
            "PMD cm": "", "ELS": "", "x skinning": round(synthetic_ratio, 2),
        })  # fmt: skip
    cols = [
        "split",
        "class",
        "skeleton",
        "characters",
        "row",
        "PMD cm",
        "ELS",
        "x skinning",
        "parts ours %",
        "parts nearest %",
        "parts synthetic-only P %",
        "refused",
    ]
    for ln in lines:
        for k in cols:
            ln.setdefault(k, "")
    summary = Table(
        "real", "Real rigged characters: Tab. 1's rows and part accuracy", [
            f"Split: {split}."
        ], [Column(k, k) for k in cols], [{k: ln[k] for k in cols} for ln in lines], outro=[(
            f"Real rigged characters ({split} split): PMD (cm at 1 m tall) and ELS of Tab. 1's rows, driven by each "
            "character's own rig, truth by its own skinning, frame given (the rig's own frame); 'frame detected': up, "
            "forward and units found from the mesh alone; 'frame from the file': the file read as `zpt transfer FILE` "
            "reads it (its format's convention, checked by the detector); 'x skinning' = the row's PMD over skinning "
            "transfer's (the last line: ours on the synthetic stylized-test). Coarse parts: neck with head, "
            "pelvis/abdomen/chest as torso; 'synthetic-only P': the shape module before real-train joined its part "
            "head's fine-tune (`checkpoints/shape_synthetic_parts.pt`), on the same fits. Quadrupeds: the quadruped modules, driven by their rig's clips read onto the quadruped skeleton; skinning transfer is from the average quadruped; no paper-recipe module is trained on animals. Two-legged creatures with a tail (skeleton `creature`): the creature modules (issue (W)), skinning transfer from the average creature; the creature class's robots stay on the human skeleton, its four-legged dragon on the quadruped one."
        )],
    )  # fmt: skip
    per = []
    for r in results:
        row = {"id": r.id, "class": r.cls, "skeleton": r.skeleton, "family": r.family, "style": r.style,
               "frames": r.frames}  # fmt: skip
        for lab, *_ in ROWS:
            row[f"PMD {lab}"] = round(r.pmd[lab], 2) if lab in r.pmd else ""
        row["ELS ours"] = round(r.els.get("ours (+ TTT)", float("nan")), 3) if "ours (+ TTT)" in r.els else ""
        row["parts ours %"] = round(100 * r.parts_ours, 1)
        row["parts nearest %"] = round(100 * r.parts_nearest, 1)
        row["parts synthetic-only P %"] = (
            "" if r.parts_synthetic is None else round(100 * r.parts_synthetic, 1)
        )
        row["refused"] = r.refused
        row["failed rows"] = "; ".join(f.split(" / ", 1)[1][:80] for f in r.failures)
        per.append(row)
    pcols = list(per[0]) if per else ["id"]
    per_table = Table(
        "real_per_character", f"Every real character ({split} split)", ["As in `real`."],
        [Column(k, k) for k in pcols], per,
    )  # fmt: skip
    return summary, per_table


@functools.lru_cache(maxsize=4)
def real_results(split: str = "test", preset: str | None = None) -> tuple[RealResult, ...]:
    """:func:`evaluate_real` on ``real-<split>`` (once per process)."""
    return tuple(evaluate_real(load_real_set(split, preset), progress=False))


def real_table(preset: str | None = None):
    """``results/real``: the summary on ``real-test`` (the split the tables read)."""
    from zptlib.evaluation.tables import RESULTS

    return real_tables(list(real_results("test", preset)), "test", _synthetic_ratio(RESULTS))[0]


def real_per_character_table(preset: str | None = None):
    """``results/real_per_character``: every ``real-test`` character's numbers."""
    return real_tables(list(real_results("test", preset)), "test")[1]


def _mean_pct(values) -> float | str:
    """Mean of the values that are there, in % to 0.1 (empty when none is)."""
    vals = [v for v in values if v is not None]
    return round(100 * float(np.mean(vals)), 1) if vals else ""


def real_family_table(results: list[RealResult], split: str):
    """Per class and style family: coarse part accuracy of ours and of nearest-point, and the PMD of
    ours beside skinning transfer's and doing nothing's (the rows of ``real`` that are there)."""
    from zptlib.evaluation.tables import Column, Table

    groups: dict[tuple[str, str], list[RealResult]] = {}
    for r in results:
        groups.setdefault((r.cls, r.family or "-"), []).append(r)
    order = {c: i for i, c in enumerate(("realistic", "stylized", "creature", "quadruped"))}
    rows = []
    for (cls, fam), rs in sorted(groups.items(), key=lambda kv: (order.get(kv[0][0], 9), kv[0][1])):
        row = {"split": split, "class": cls, "family": fam, "characters": len(rs),
               "parts ours %": round(100 * float(np.mean([r.parts_ours for r in rs])), 1),
               "parts nearest %": round(100 * float(np.mean([r.parts_nearest for r in rs])), 1),
               "parts synthetic-only P %": _mean_pct([r.parts_synthetic for r in rs]),
               "worst parts ours": min(rs, key=lambda r: r.parts_ours).id}  # fmt: skip
        for lab, key in (("ours (+ TTT)", "PMD ours"), ("(a) skinning transfer", "PMD skinning"),
                         ("do nothing", "PMD do nothing")):  # fmt: skip
            vals = [r.pmd[lab] for r in rs if lab in r.pmd]
            row[key] = round(float(np.mean(vals)), 2) if vals else ""
        rows.append(row)
    cols = ["split", "class", "family", "characters", "parts ours %", "parts nearest %", "parts synthetic-only P %",
            "worst parts ours",
            "PMD ours", "PMD skinning", "PMD do nothing"]  # fmt: skip
    return Table(
        "real_families", f"Real rigged characters per class and style family ({split} split)", [
            "As in `real`: coarse part accuracy against each character's own rig, PMD (cm at 1 m tall) driven "
            "by its own rig, frame given. Family: `style_family` in the real assets' `sources.json`."
        ], [Column(k, k) for k in cols], rows,
    )  # fmt: skip


def real_families_table(preset: str | None = None):
    """``results/real_families``: :func:`real_family_table` on ``real-test``."""
    return real_family_table(list(real_results("test", preset)), "test")


# --------------------------------------------------------------------------------------------------
# Choosing on real-val (the benchmarks' choose_* scripts)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RealTarget:
    """A real character prepared as :func:`~zptlib.pipeline.transfer.prepare_character` prepares it for the
    shape fit (canonical frame, root under the hips, welded), for scoring part settings.

    Attributes
    ----------
    id, cls : the character (``family``: its style family); vertices, faces : (V', 3) float32 / (F', 3) int64 the fit mesh.
    labels : (V,) int64 the rig's parts of the original vertices; vertex_map : (V,) fit vertex of each.
    coarse_limbs : score whole limbs (single-bone limbs).
    """

    id: str
    cls: str
    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    labels: np.ndarray = field(repr=False)
    vertex_map: np.ndarray = field(repr=False)
    coarse_limbs: bool = False
    family: str = ""

    @property
    def name(self) -> str:
        return self.id

    @property
    def height(self) -> float:
        return float(meshlib.height(self.vertices))

    def part_labels(self) -> np.ndarray:
        """(V',) int64 the rig's parts on the fit mesh: each welded vertex takes the part of one of
        the original vertices merged into it (merged vertices are one point of the surface)."""
        out = np.zeros(len(self.vertices), dtype=np.int64)
        out[self.vertex_map] = self.labels
        return out

    def accuracy(self, fit_labels: np.ndarray) -> float:
        """Coarse part accuracy (0-1) of labels on the fit mesh, scored on the original vertices."""
        return _coarse_accuracy(
            np.asarray(fit_labels)[self.vertex_map], self.labels, HUMAN, self.coarse_limbs
        )


def validation_targets(preset: str | None = None, split: str = "val") -> list[RealTarget]:
    """The bipeds and creatures of ``real-<split>`` as :class:`RealTarget` values (``split="train"``:
    the real training characters the part head is fine-tuned on, :mod:`zptlib.train.train_parts`)."""
    from zptlib.io import meshio
    from zptlib.pipeline.transfer import estimate_root

    out = []
    for ch in load_real_set(split, preset):
        if ch.skeleton != HUMAN.name:
            continue
        canon = meshio.to_canonical(
            ch.rest.astype(np.float64), ch.faces, up=ch.up, forward=ch.forward, units=1.0
        )
        root = estimate_root(canon.vertices, canon.faces)
        fit = meshio.prepare_for_fit(canon.vertices + np.array([-root[0], 0.0, -root[1]]), canon.faces)
        out.append(
            RealTarget(ch.id, ch.cls, fit.vertices.astype(np.float32), fit.faces, ch.labels, fit.vertex_map,
                       ch.coarse_limbs, ch.family)
        )  # fmt: skip
    return out


def parts_report(accuracy: dict[str, list[float]], targets: list[RealTarget]) -> str:
    """Text table: per setting, coarse part accuracy (%) on real characters, mean and per class.

    Parameters
    ----------
    accuracy : setting -> one accuracy (0-1) per target, in ``targets``' order.
    """
    classes = list(dict.fromkeys(t.cls for t in targets))
    lines = [f"{'setting':>24}  {'mean':>6}  " + "  ".join(f"{c:>10}" for c in classes)]
    for name, acc in accuracy.items():
        a = np.asarray(acc)
        per = [100 * a[[t.cls == c for t in targets]].mean() for c in classes]
        lines.append(f"{name:>24}  {100 * a.mean():5.1f}%  " + "  ".join(f"{p:9.1f}%" for p in per))
    return "\n".join(lines)


def validation_pose_report(
    candidates, preset: str | None = None, split: str = "val", *, seed: int = 0
) -> str:
    """Text table of candidate pose settings on ``real-<split>``: mean PMD / ELS per class, beside
    doing nothing and skinning transfer.

    Parameters
    ----------
    candidates : name -> TransferConfig overrides, or ``(overrides, pose_checkpoint)``.
    """
    rows = [("do nothing", None), ("(a) skinning transfer", {"method": "skinning"})]
    for name, c in candidates.items():
        over, ckpt = (c, None) if isinstance(c, dict) else c
        rows.append((name, dict(over), ckpt) if ckpt else (name, dict(over)))
    chars = [c for c in load_real_set(split, preset) if c.skeleton == HUMAN.name]
    res = evaluate_real(chars, rows=tuple(rows), seed=seed, progress=False)
    classes = list(dict.fromkeys(r.cls for r in res))
    lines = [f"real-{split}: PMD cm (ELS) per class, {len(res)} characters"]
    lines.append(f"{'setting':>32}  " + "  ".join(f"{c:>16}" for c in classes) + f"  {'mean':>16}")
    for label, *_ in rows:
        cells = []
        for c in classes + [None]:
            rs = [r for r in res if (c is None or r.cls == c) and label in r.pmd]
            if not rs:
                cells.append(f"{'-':>16}")
                continue
            p = np.mean([r.pmd[label] for r in rs])
            e = np.mean([r.els[label] for r in rs])
            cells.append(f"{p:8.2f} ({e:5.3f})")
        lines.append(f"{label:>32}  " + "  ".join(cells))
    failed = [f for r in res for f in r.failures]
    if failed:
        lines.append(f"failed: {len(failed)} (character, row) pairs, e.g. {failed[0]}")
    return "\n".join(lines)


def quadruped_parts_report(pose_checkpoints: dict[str, str], preset: str | None = None, split: str = "val",
                           *, seed: int = 0) -> str:  # fmt: skip
    """Text table: coarse part accuracy of the real quadrupeds of ``real-<split>`` per quadruped pose
    checkpoint (its shape module's parts, fused as the product fuses them), beside nearest-point."""
    from zptlib.pipeline.transfer import TransferConfig, load_models, prepare_character

    chars = [c for c in load_real_set(split, preset) if c.skeleton == QUADRUPED.name]
    lines = [f"real-{split}: {len(chars)} quadrupeds, coarse part accuracy (%)"]
    near = None
    for name, path in pose_checkpoints.items():
        models = load_models(path, method="ours", skeleton="quadruped")
        acc, acc_near = [], []
        for ch in chars:
            cfg = TransferConfig(up=ch.up, forward=ch.forward, units=1.0, seed=seed, skeleton="quadruped")
            prep = prepare_character((ch.rest.astype(np.float64), ch.faces), config=cfg, models=models)
            acc.append(_coarse_accuracy(prep.parts, ch.labels, QUADRUPED))
            acc_near.append(_coarse_accuracy(_quadruped_nearest(prep), ch.labels, QUADRUPED))
        near = acc_near if near is None else near
        lines.append(
            f"{name:>24}  {100 * np.mean(acc):5.1f}  "
            + " ".join(f"{c.id} {100 * a:.0f}" for c, a in zip(chars, acc))
        )
    if near is not None:
        lines.append(f"{'nearest-point':>24}  {100 * np.mean(near):5.1f}")
    return "\n".join(lines)


def frame_accuracy(characters) -> list[dict]:
    """Is the frame found right? Per character: the truth (the rig's frame), the detector's guess
    from the mesh alone (arrays: :func:`zptlib.io.meshio.to_canonical`, or the quadruped frame's
    :func:`zptlib.pipeline.transfer.quadruped_canonical`), and the product's guess from the file (its format's
    convention, checked by the detector: :func:`zptlib.pipeline.transfer.frame_from_evidence`).

    Returns
    -------
    list of dicts: ``id``, ``class``, ``truth``, ``arrays``, ``file`` (``"up / forward"`` strings,
    ``file`` None when the asset is not on disk), ``arrays right``, ``file right``, and ``biped
    problems`` (:func:`zptlib.pipeline.transfer.check_biped`'s problems in the rig's frame: empty for a
    character the human modules pose; None for a quadruped, which the quadruped path takes).
    """
    from zptlib.io import meshio
    from zptlib.pipeline.transfer import TransferConfig, check_biped, frame_from_evidence, quadruped_canonical

    out = []
    for ch in characters:
        v, f = ch.rest.astype(np.float64), ch.faces
        try:
            if ch.skeleton != HUMAN.name:
                n = quadruped_canonical(v, f, skeleton=ch.skeleton).normalisation
            else:
                n = meshio.to_canonical(v, f).normalisation
            det = (n.up, n.forward)
        except ValueError:  # the body plan not found: no frame from the arrays (counted as wrong)
            det = ("?", "?")
        truth = (ch.up, ch.forward)
        problems = None
        if ch.skeleton == HUMAN.name:
            canon = meshio.to_canonical(v, f, up=ch.up, forward=ch.forward, units=1.0)
            problems = check_biped(canon, raise_error=False).problems
        from_file = None
        if ch.file is not None:
            loaded = meshio.load_mesh(ch.file)
            cfg, _ = frame_from_evidence(
                TransferConfig(), loaded.convention, lambda d=det: d,
                lambda lv=loaded: meshio.mirror_asymmetry(lv.vertices, lv.faces),
            )  # fmt: skip
            from_file = (cfg.up, cfg.forward) if loaded.convention is not None else det
        out.append({
            "id": ch.id, "class": ch.cls, "truth": " / ".join(truth), "arrays": " / ".join(det),
            "file": " / ".join(from_file) if from_file else None, "arrays right": det == truth, "skeleton": ch.skeleton,
            "file right": (from_file == truth) if from_file else None, "biped problems": problems,
        })  # fmt: skip
    return out


def real_body_plan_table(preset: str | None = None):
    """``results/real_body_plan``: per real character, the frame found and the body-plan check."""
    from zptlib.evaluation.tables import Column, Table

    rows = []
    for split in ("val", "test"):
        for r in frame_accuracy(load_real_set(split, preset)):
            probs = r["biped problems"]
            rows.append({
                "split": split, "id": r["id"], "class": r["class"], "truth": r["truth"],
                "from arrays": r["arrays"] + ("" if r["arrays right"] else " (wrong)"),
                "from file": (r["file"] + ("" if r["file right"] else " (wrong)")) if r["file"] else None,
                "body plan": f"{r['skeleton']} path" if probs is None else ("posed as a biped" if not probs else
                             "refused: " + probs[0].split(":")[0]),
            })  # fmt: skip
    cols = ["split", "id", "class", "truth", "from arrays", "from file", "body plan"]
    return Table(
        "real_body_plan", "Real rigged characters: frame and body plan, per character", [
            "Frame as in `real_frames` (up / forward; '? / ?': no frame found from the arrays). Body plan: "
            "`check_biped` in the rig's frame for the characters on the human skeleton; a humanoid is posed by the "
            "human modules, a creature without a skeleton of its own (a robot) refused with what to do "
            "(`--skeleton creature`, `--force-biped`); a two-legged creature with a tail taken by the creature "
            "modules, a quadruped (and the four-legged dragon) by the quadruped modules."
        ], [Column(k, k) for k in cols], rows,
    )  # fmt: skip


def real_frames_table(preset: str | None = None):
    """``results/real_frames``: up and forward found right, per class, on both real splits."""
    from zptlib.evaluation.tables import Column, Table

    rows = []
    per = {s: frame_accuracy(load_real_set(s, preset)) for s in ("val", "test")}
    for split, res in per.items():
        for c in ("realistic", "stylized", "creature", "quadruped"):
            rs = [r for r in res if r["class"] == c]
            if not rs:
                continue
            files = [r for r in rs if r["file right"] is not None]
            rows.append({
                "split": split, "class": c, "characters": len(rs),
                "right from arrays %": round(100 * np.mean([r["arrays right"] for r in rs]), 1),
                "right from files %": round(100 * np.mean([r["file right"] for r in files]), 1) if files else None,
                "wrong from arrays": ", ".join(f"{r['id']} ({r['arrays']})" for r in rs if not r["arrays right"]),
                "wrong from files": ", ".join(f"{r['id']} ({r['file']})" for r in files if not r["file right"]),
            })  # fmt: skip
    cols = ["split", "class", "characters", "right from arrays %", "right from files %", "wrong from arrays",
            "wrong from files"]  # fmt: skip
    return Table(
        "real_frames", "Real rigged characters: the frame (up / forward) found right", [
            "From arrays: the geometric detector alone. From files: the file format's convention (glTF: +Y up, "
            "facing +Z; VRM 0.x: -Z) checked by the detector, what `zpt transfer FILE` does. Truth: the rig's "
            "frame (a file that breaks the convention records its own in the suite's `sources.json`)."
        ], [Column(k, k) for k in cols], rows,
    )  # fmt: skip
