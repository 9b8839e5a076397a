"""The main job's last step: write the result tables under ``results/``.

``make reproduce`` first builds every dataset (``python -m data_gen.build all``), then runs
``python -m zptlib.reproduce --preset <preset>``, which summarises what was built and, as the
modules land, evaluates the committed checkpoints into metric tables.
"""

from __future__ import annotations

import argparse
import json
import sys

from zptlib import REPO_ROOT
from zptlib.presets import PRESETS, preset_name

RESULTS = REPO_ROOT / "results"


def data_summary(preset: str) -> str:
    """Markdown table of every built dataset of a preset, from the manifests."""
    root = REPO_ROOT / "data" / preset
    rows = []
    for mpath in sorted(root.glob("*/manifest.json")):
        m = json.loads(mpath.read_text())
        counts = ", ".join(f"{k}={v}" for k, v in m.get("counts", {}).items() if not isinstance(v, (dict, list)))
        rows.append(f"| {m['set']} | {m['seed']} | {counts} | {m['disk_bytes'] / 1e6:.1f} MB | {m['source_hash']} |")
    if not rows:
        raise SystemExit(f"no dataset is built for preset {preset!r}: run `python -m data_gen.build all --preset {preset}`")
    versions = json.loads(next(root.glob("*/manifest.json")).read_text())["versions"]
    head = [
        f"# Data summary ({preset} preset)",
        "",
        "Written by `make reproduce` (`python -m zptlib.reproduce`) from the dataset manifests.",
        "",
        "| set | seed | counts | disk | source hash |",
        "|---|---|---|---|---|",
    ]
    tail = ["", "Package versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()), ""]
    return "\n".join(head + rows + tail)


def pose_prior_table(preset: str) -> str:
    """Markdown table of the committed pose prior on the 28 test motions (encode/decode and fit)."""
    import numpy as np
    import torch

    from data_gen import motions
    from data_gen.anny_body import average_human
    from zptlib.pose import pose_character
    from zptlib.pose_prior import fit_pose_code, load_checkpoint, load_pose_prior

    prior, ck = load_pose_prior(), load_checkpoint()
    avatar = average_human()
    step = 1 if preset == "full" else 3  # fast: every third frame is fitted
    rows, tot, frames = [], np.zeros(4), np.zeros(2)
    for clip in motions.test_motions():
        gt = pose_character(avatar, clip.poses)
        with torch.no_grad():
            rec = pose_character(avatar, prior.decode(prior.encode(clip.poses)))
        rec_j = (rec.joints - gt.joints).norm(dim=-1).mean().item() * 100
        rec_v = (rec.vertices - gt.vertices).norm(dim=-1).mean().item() * 100
        target = pose_character(avatar, clip.poses[::step], clip.transl[::step])
        fit = fit_pose_code(target.joints.numpy(), target.vertices.numpy(), model=prior, avatar=avatar)
        rows.append(f"| {clip.name} | {clip.num_frames} | {rec_j:.2f} | {rec_v:.2f} | {fit.mpjpe_cm:.2f} | {fit.mpve_cm:.2f} |")
        n, nf = clip.num_frames, len(target.joints)
        tot += [rec_j * n, rec_v * n, fit.mpjpe_cm * nf, fit.mpve_cm * nf]
        frames += [n, nf]
    mean = tot / np.repeat(frames, 2)
    head = [
        f"# Pose prior on the 28 test motions ({preset} preset)",
        "",
        f"Checkpoint `checkpoints/pose_prior.pt` (trained with `{ck['command']}`); average human of "
        f"{avatar.height:.2f} m. Errors in cm: MPJPE = mean per-joint position error, MPVE = mean per-vertex error. "
        f"Fit: `fit_pose_code` on the posed mesh ({'all frames' if step == 1 else 'every third frame'}).",
        "",
        "| motion | frames | encode/decode MPJPE | encode/decode MPVE | fit MPJPE | fit MPVE |",
        "|---|---|---|---|---|---|",
    ]
    tail = [f"| **all** | {int(frames[0])} | {mean[0]:.2f} | {mean[1]:.2f} | {mean[2]:.2f} | {mean[3]:.2f} |", "",
            "Targets (issue C): encode/decode MPJPE < 3 cm, fit MPJPE < 2 cm.", ""]  # fmt: skip
    return "\n".join(head + rows + tail)


def shape_table(preset: str) -> str:
    """Markdown table of the shape module on the test sets: IoU and part accuracy vs the baselines."""
    from zptlib.train_shape import evaluate_sets

    ckpt_dir = REPO_ROOT / "checkpoints"
    models = {"w/o inverse MLP": "shape_wo_inv.pt", "ZPT shape module (full)": "shape.pt"}
    found = {k: ckpt_dir / f for k, f in models.items() if (ckpt_dir / f).exists()}
    rows = []
    for r in evaluate_sets(found, preset=preset, seed=0, progress=False):
        if r.method == "nearest-point":
            rows.append(f"| {r.set} | nearest-point transfer (NBS-like baseline) | - | {100 * r.part_accuracy:.1f}% | - | - |")
        else:
            rows.append(f"| {r.set} | {r.method} | {r.iou:.3f} | {100 * r.part_accuracy:.1f}% | "
                        f"{100 * r.raw_part_accuracy:.1f}% | {r.fit_seconds:.1f} |")  # fmt: skip
    head = [
        f"# Shape understanding module on unseen characters ({preset} preset)",
        "",
        "Volumetric IoU of the fitted reconstruction (100,000 uniform points in the padded box), vertex part "
        "accuracy against each character's own rig (`predict_parts`, and its per-point argmax without mesh "
        "smoothing), and the time of `fit_shape_code` per character. Seed 0.",
        "Paper, Tab. 2 (Mixamo, other data): NBS 67.8%, SPT 75.6%, ZPT 86.9%.",
        "",
        "| set | method | IoU | part accuracy | without smoothing | fit s |",
        "|---|---|---|---|---|---|",
    ]
    return "\n".join(head + rows + [""])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m zptlib.reproduce")
    parser.add_argument("--preset", choices=PRESETS, default=None)
    args = parser.parse_args(argv)
    preset = preset_name(args.preset)
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / "data_summary.md"
    out.write_text(data_summary(preset))
    print(f"[reproduce] wrote {out.relative_to(REPO_ROOT)}")
    for name, table in (("pose_prior.md", pose_prior_table), ("shape.md", shape_table)):
        out = RESULTS / name
        out.write_text(table(preset))
        print(f"[reproduce] wrote {out.relative_to(REPO_ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
