"""The main job's last step: write every result table under ``results/``, as Markdown and CSV.

``make reproduce`` first builds every dataset, then runs ``python -m zptlib.evaluation.reproduce --preset
<preset>``, which summarises what was built and evaluates the committed checkpoints
(:mod:`zptlib.evaluation.evaluate`) into tables. Each table is written twice: ``results/<table>.md`` for
reading and ``results/<table>.csv`` (one row per method and set, columns named with their units)
for comparing runs.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from zptlib import REPO_ROOT
from zptlib.core.presets import PRESETS, eval_preset, preset_name
from zptlib.evaluation import creature_tables, paper_tables, quadruped_tables, real_eval, rig_eval
from zptlib.evaluation.paper_tables import NEAREST_POINT, SHAPE_MODELS, pose_codes, shape_rows
from zptlib.evaluation.tables import RESULTS, Column, Table, fixed, percent

CHECKPOINTS = REPO_ROOT / "checkpoints"


def data_summary(preset: str) -> Table:
    """Every built dataset of a preset, from the manifests."""
    from zptlib.io.datasets import DATA_ROOT

    root = DATA_ROOT / preset
    rows = []
    for mpath in sorted(root.glob("*/manifest.json")):
        m = json.loads(mpath.read_text())
        counts = ", ".join(
            f"{k}={v}" for k, v in m.get("counts", {}).items() if not isinstance(v, (dict, list))
        )
        rows.append({"set": m["set"], "seed": m["seed"], "counts": counts, "disk_mb": round(m["disk_bytes"] / 1e6, 1),
                     "source_hash": m["source_hash"]})  # fmt: skip
    if not rows:
        raise SystemExit(f"no dataset is built for preset {preset!r}: run `make reproduce PRESET={preset}`")
    versions = json.loads(next(root.glob("*/manifest.json")).read_text())["versions"]
    return Table(
        "data_summary",
        f"Data summary ({preset} preset)",
        ["Written by `make reproduce` (`python -m zptlib.evaluation.reproduce`) from the dataset manifests."],
        [
            Column("set", "set"),
            Column("seed", "seed"),
            Column("counts", "counts"),
            Column("disk_mb", "disk", lambda x: f"{x:.1f} MB"),
            Column("source_hash", "source hash"),
        ],  # fmt: skip
        rows,
        ["Package versions: " + ", ".join(f"{k} {v}" for k, v in versions.items())],
    )


def pose_prior_table(preset: str, checkpoint: Path | None = None) -> Table:
    """The committed pose prior on the 28 test motions (encode/decode and fit)."""
    from zptlib.core.body import average_human
    from zptlib.io.datasets import load_motions
    from zptlib.evaluation.evaluate import evaluate_pose_prior
    from zptlib.models.pose_prior import CHECKPOINT, load_checkpoint, load_pose_prior

    path = checkpoint or CHECKPOINT
    prior, ck = load_pose_prior(path), load_checkpoint(path)
    step = eval_preset(preset).pose_fit_frame_step
    res = evaluate_pose_prior(prior, average_human(), load_motions(preset), frame_step=step, seed=0)
    rows = [vars(r) for r in res.rows] + [dict(vars(res.mean), name="**all**")]
    every = "all frames" if step == 1 else "every third frame" if step == 3 else f"every {step}th frame"
    return Table(
        "pose_prior",
        f"Pose prior on the 28 test motions ({preset} preset)",
        [
            f"Checkpoint `{Path(path).relative_to(REPO_ROOT) if Path(path).is_relative_to(REPO_ROOT) else path}` "
            f"(trained with `{ck['command']}`); average human of {res.avatar_height:.2f} m. Errors in cm: "
            "MPJPE = mean per-joint position error, MPVE = mean per-vertex error. "
            f"Fit: `fit_pose_code` on the posed mesh ({every})."
        ],  # fmt: skip
        [
            Column("name", "motion"),
            Column("frames", "frames"),
            Column("recon_mpjpe_cm", "encode/decode MPJPE", fixed(2)),
            Column("recon_mpve_cm", "encode/decode MPVE", fixed(2)),
            Column("fit_mpjpe_cm", "fit MPJPE", fixed(2)),
            Column("fit_mpve_cm", "fit MPVE", fixed(2)),
        ],  # fmt: skip
        rows,
        ["Targets: encode/decode MPJPE < 3 cm, fit MPJPE < 2 cm."],
    )


def shape_table(
    preset: str,
    checkpoints: dict[str, Path] | None = None,
    sets: tuple[str, ...] = ("stylized-test", "clothed-test"),
) -> Table:
    """The shape module on the test sets: IoU and part accuracy against the baselines.

    ``checkpoints`` (method -> path) defaults to the committed ones; a missing file is an error,
    not a silently shorter table.
    """
    rows = []
    for r in shape_rows(preset, checkpoints, sets):
        base = r.method == "nearest-point"
        rows.append({
            "set": r.set,
            "method": NEAREST_POINT if base else r.method,
            "characters": r.characters,
            "iou": None if base else r.iou,
            "part_accuracy": r.part_accuracy,
            "part_accuracy_sd": float(np.std(r.per_character)),
            "part_accuracy_min": float(np.min(r.per_character)),
            "part_accuracy_unsmoothed": None if base else r.raw_part_accuracy,
            "part_accuracy_head": None if base else float(np.mean([e.head_part_accuracy for e in r.evaluations])),
            "part_accuracy_shape": None if base else float(np.mean([e.shape_part_accuracy for e in r.evaluations])),
            "fit_seconds": None if base else r.fit_seconds,
        })  # fmt: skip
    return Table(
        "shape",
        f"Shape understanding module on unseen characters ({preset} preset)",
        [
            "Volumetric IoU of the fitted reconstruction (100,000 uniform points in the padded box), vertex part "
            "accuracy against each character's own rig (`predict_parts`: mean, standard deviation and worst over "
            "the characters, the mean of its per-point argmax without post-processing, the mean of P alone: "
            "smoothed, without `zptlib.fitting.part_registration`'s human-like test and without the pose module's blend "
            "weights, and the mean of the shape module alone: P with the test, no fusion; the committed rows fuse P "
            "with the blend weights of the pose module that reads their codes, `paper_tables.PART_FUSION`), and the "
            "time of `fit_shape_code` per character. Seed 0.",
            "Paper, Tab. 2 (Mixamo, other data): NBS 67.8%, SPT 75.6%, ZPT 86.9%.",
        ],  # fmt: skip
        [
            Column("set", "set"),
            Column("method", "method"),
            Column("characters", "characters"),
            Column("iou", "IoU", fixed(3)),
            Column("part_accuracy", "part accuracy", percent),
            Column("part_accuracy_sd", "sd", percent),
            Column("part_accuracy_min", "worst", percent),
            Column("part_accuracy_unsmoothed", "raw argmax", percent),
            Column("part_accuracy_head", "P alone", percent),
            Column("part_accuracy_shape", "no fusion", percent),
            Column("fit_seconds", "fit s", fixed(1)),
        ],  # fmt: skip
        rows,
    )


def shape_families_table(
    preset: str, checkpoints: dict[str, Path] | None = None, set_name: str = "stylized-test"
) -> Table:
    """Part accuracy on ``set_name`` per style family, one row per method."""
    from zptlib.io.datasets import load_character_set

    chars = load_character_set(set_name, preset, samples=False).characters
    families = [c.meta.get("style_family", "-") for c in chars]
    order = list(dict.fromkeys(families))
    rows = []
    entries = []
    for r in shape_rows(preset, checkpoints, (set_name,)):
        if r.method == paper_tables.OURS_SHAPE and r.evaluations:
            entries.append((paper_tables.OURS_HEAD_ALONE, [e.head_part_accuracy for e in r.evaluations]))
            entries.append((paper_tables.OURS_SHAPE_ALONE, [e.shape_part_accuracy for e in r.evaluations]))
        entries.append((NEAREST_POINT if r.method == "nearest-point" else r.method, r.per_character))
    for method, per_character in entries:
        acc = np.asarray(per_character)
        row = {"method": method, "all": float(acc.mean())}
        for f in order:
            row[f] = float(acc[[x == f for x in families]].mean())
        row["worst_family"] = min(row[f] for f in order)
        rows.append(row)
    counts = {f: families.count(f) for f in order}
    return Table(
        "shape_families",
        f"Part accuracy per style family on {set_name} ({preset} preset)",
        [
            "Mean vertex part accuracy of `predict_parts` (with the human-like test of `zptlib.fitting.part_registration` "
            "and, on the committed rows, P fused with the pose module's blend weights; 'P alone': neither; 'no "
            "blend-weight fusion': the test only) against each character's own rig, per style family "
            "(the generators' style families; characters per family: "
            + ", ".join(f"{f} {n}" for f, n in counts.items())
            + "). The mannequin family is test-only: no training character is one.",
        ],
        [Column("method", "method"), Column("all", "all", percent)]
        + [Column(f, f, percent) for f in order]
        + [Column("worst_family", "worst family", percent)],
        rows,
    )


#: Test sets of the pose tables (the checkpoint: :data:`zptlib.models.pose_deform.COMMITTED_CHECKPOINT`).
POSE_SETS = ("humans-test", "clothed-test", "stylized-test")


def _pose_checkpoint(checkpoint: Path | None) -> Path:
    from zptlib.models.pose_deform import COMMITTED_CHECKPOINT

    path = Path(checkpoint) if checkpoint is not None else CHECKPOINTS / COMMITTED_CHECKPOINT
    if not path.exists():
        raise FileNotFoundError(f"committed pose checkpoint missing: {path}")
    return path


@functools.lru_cache(maxsize=8)
def _pose_rows(preset: str, checkpoint: str, set_name: str):
    """One evaluation per set, shared by the pose tables; the shape fits of the shape tables are
    re-used where that set has them (same model, same seed)."""
    from zptlib.io.datasets import load_eval_pairs
    from zptlib.evaluation.evaluate import PoseEvalConfig, PrecomputedFits, evaluate_pose_deformation
    from zptlib.models.pose_deform import load_pose_deform
    from zptlib.models.shape import load_shape_model

    model, ckpt = load_pose_deform(checkpoint)
    shape_path = REPO_ROOT / ckpt["config"]["shape_checkpoint"]
    shape_model = load_shape_model(shape_path)[0]
    fits = {}
    full = CHECKPOINTS / SHAPE_MODELS["ZPT shape module (full)"]
    if set_name in ("stylized-test", "clothed-test") and shape_path.resolve() == full.resolve():
        for r in shape_rows(preset, None, (set_name,)):
            if r.method == "ZPT shape module (full)":
                fits = {e.name: e.fit for e in r.evaluations}
    pairs = load_eval_pairs(set_name, preset)
    fit = pose_codes(preset)
    return evaluate_pose_deformation(pairs, model, shape_model, fit.codes, config=PoseEvalConfig(seed=0, progress=False),
                                     precomputed=PrecomputedFits(shape_fits=fits),
                                     source_poses=fit.measured_poses)  # fmt: skip


def pose_table(preset: str, checkpoint: Path | None = None, sets: tuple[str, ...] = POSE_SETS) -> Table:
    """The pose deformation module on the evaluation pairs: PMD and ELS beside the references."""
    path = _pose_checkpoint(checkpoint)
    rows = []
    for set_name in sets:
        result = _pose_rows(preset, str(path), set_name)
        nothing = next(r.pmd_cm for r in result if r.method == "do nothing")
        for r in result:
            rows.append({"set": r.set, "method": r.method, "characters": r.characters, "pmd_cm": r.pmd_cm,
                         "pmd_sd": r.pmd_sd, "pmd_share": r.pmd_cm / nothing, "els": r.els, "els_sd": r.els_sd})  # fmt: skip
    return Table(
        "pose",
        f"Pose deformation module on the evaluation pairs ({preset} preset)",
        [
            f"Checkpoint `checkpoints/{path.name}`, no test-time training. Every (character, test-motion frame) pair: "
            "PMD in cm of a character scaled to 1 m tall and ELS, against the character posed by its own rig; mean "
            "and standard deviation over the characters of each character's mean. `share` is PMD over that of "
            "doing nothing (the rest pose as the prediction). Pose codes fitted on the posed source avatar, the "
            "joints turned by the rotations measured on it (`PoseFit.measured_poses`); "
            "'ours' uses each character's fitted shape code, 'ours, mean code' the mean training code. "
            "Skinning transfer: the average human's nearest-point weights and scaled joints, posed by LBS. Seed 0.",
            "humans-test are unseen identities; clothed-test and stylized-test as in the shape table.",
        ],  # fmt: skip
        [
            Column("set", "set"),
            Column("method", "method"),
            Column("characters", "characters"),
            Column("pmd_cm", "PMD cm", fixed(2)),
            Column("pmd_sd", "sd", fixed(2)),
            Column("pmd_share", "share", percent),
            Column("els", "ELS", fixed(3)),
            Column("els_sd", "sd", fixed(3)),
        ],
        rows,
    )


def pose_families_table(
    preset: str, checkpoint: Path | None = None, set_name: str = "stylized-test"
) -> Table:
    """PMD (and ELS) of each method on ``set_name`` per style family."""
    path = _pose_checkpoint(checkpoint)
    result = _pose_rows(preset, str(path), set_name)
    order = list(result[0].family_means())
    rows = []
    for r in result:
        fm = r.family_means()
        row = {"method": r.method, "all": r.pmd_cm, "all_els": r.els}
        for f in order:
            row[f], row[f + "_els"] = fm[f]
        rows.append(row)
    cols = [
        Column("method", "method"),
        Column("all", "all PMD", fixed(2)),
        Column("all_els", "all ELS", fixed(3)),
    ]
    for f in order:
        cols += [Column(f, f"{f} PMD", fixed(2)), Column(f + "_els", "ELS", fixed(3))]
    return Table(
        "pose_families",
        f"Pose deformation per style family on {set_name} ({preset} preset)",
        [
            f"Mean PMD (cm, 1 m tall) and ELS per style family, checkpoint `checkpoints/{path.name}`, no test-time "
            "training; the pairs and methods of the pose table."
        ],  # fmt: skip
        cols,
        rows,
    )


#: Every table of the main job, in the order written (the paper's tables last: they re-use the
#: shape fits and pose codes the earlier ones computed).
TABLES: dict[str, Callable[[str], Table]] = {
    "data_summary": data_summary,
    "pose_prior": pose_prior_table,
    "shape": shape_table,
    "shape_families": shape_families_table,
    "pose": pose_table,
    "pose_families": pose_families_table,
    "tab2_parts": paper_tables.tab2,
    "tab1_pose_transfer": paper_tables.tab1,
    "tab1_families": paper_tables.tab1_families,
    "tab4_ablation": paper_tables.tab4,
    "per_character": paper_tables.tab1_per_character,
    # Issue (H): the quadruped modules on the unseen hippos (results/tab3_hippos.*).
    "tab3": quadruped_tables.tab3,
    # Issue (W): the creature modules on the unseen creatures of creature-test (results/creatures.*).
    "creatures": creature_tables.creature_table,
    # Issue (K): real rigged characters from public repositories (results/real*.*), on real-test.
    "real": real_eval.real_table,
    "real_per_character": real_eval.real_per_character_table,
    "real_families": real_eval.real_families_table,
    "real_frames": real_eval.real_frames_table,
    "real_body_plan": real_eval.real_body_plan_table,
    # Issue (V): our rig (skeleton + skinning weights) against each real humanoid's own rig.
    "real_rig": rig_eval.rig_tables,
}


def results_dir(preset: str) -> Path:
    """Where a preset's tables go: ``results/`` for fast (what ``make reproduce`` and the tests
    compare), ``results/full/`` for full (kept beside it, not over it)."""
    return RESULTS if preset == "fast" else RESULTS / preset


def main(argv: list[str] | None = None) -> int:
    from tqdm.auto import tqdm

    parser = argparse.ArgumentParser(
        prog="python -m zptlib.evaluation.reproduce", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "--preset", choices=PRESETS, default=None, help="fast or full (default: $ZPT_PRESET, else fast)"
    )
    parser.add_argument(
        "--only", nargs="+", choices=list(TABLES), default=None, help="write only these tables"
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--out", type=Path, default=None, help="directory (default: results/, results/full/ for full)"
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch threads (default: torch's; 1 when other jobs share the CPU)",
    )
    args = parser.parse_args(argv)
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    preset = preset_name(args.preset)
    out = args.out or results_dir(preset)
    names = args.only or list(TABLES)
    written, seconds, made, t0 = [], {}, {}, time.time()
    bar = tqdm(names, desc="tables", unit="table")
    for name in bar:
        bar.set_postfix_str(name)
        t = time.time()
        made[name] = TABLES[name](preset)
        written += made[name].write(out)
        seconds[name] = time.time() - t
    if not args.no_figures and args.only is None:
        t = time.time()
        written += paper_tables.figures(preset, out)
        seconds["figures"] = time.time() - t
    bar.close()
    print(f"\n[reproduce] {preset} preset: {len(names)} tables in {time.time() - t0:.0f} s")
    print("[reproduce] seconds per stage: " + ", ".join(f"{k} {v:.0f}" for k, v in seconds.items()))
    for name in ("tab1_pose_transfer", "tab4_ablation", "tab3"):
        if name in made:
            print(f"[reproduce] {made[name].title}:")
            for line in made[name].outro:
                print("[reproduce]   " + line)
    for p in written:
        print(f"[reproduce] wrote {p.relative_to(REPO_ROOT) if p.is_relative_to(REPO_ROOT) else p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
