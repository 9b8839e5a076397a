"""Retargeting from real rigs: each source bone's turn from its own rest, reproduced on our avatar.

For every humanoid of the real suite (``data_gen/real_assets``; the split's characters) and every
clip its file carries, the clip's joints with the rig's bind pose as rest (``Joints(rest=...)``,
:func:`zptlib.io.rig_motion.rig_joints`) go through :func:`zptlib.pipeline.transfer.resolve_pose`; printed per
character: the mean and 95th percentile of the angle between each source bone's turn from its rest
and the same bone's turn on our avatar (``SourcePose.fit_error["bone deg"]``, ``"bone deg p95"``),
over the bones the source does not stretch (a child joint that slides, a translation channel, changes
its bone's direction without a turn: counted apart as "stretched %"), and the rest in, rest out check: the rig's own bind pose given as the pose moves the character's
rest by how much (cm at 1 m tall, :func:`zptlib.pipeline.transfer.transfer` with the committed modules).

Target ((U)): 1 degree on average, 3 at the 95th percentile; the rest within 0.2 cm. With the rig's rotations (the default) a bone's residual is the rig's own: a
child joint that hangs from another joint than the one it is mapped below (a rig whose legs hang
from the root, not the hips) is not carried by its parent's turn.

    python benchmarks/retarget_real.py --split val [--positions-only]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
import torch

from zptlib.evaluation.real_eval import load_real_set
from zptlib.io.rig_motion import list_clips, rig_joints
from zptlib.pipeline.transfer import Joints, TransferConfig, load_models, resolve_pose, transfer


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="val", choices=("val", "test"))
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--max-frames", type=int, default=60, help="frames per clip (evenly spaced)")
    ap.add_argument("--positions-only", action="store_true",
                    help="drop the rig's own joint rotations: only the rotations its bone directions imply")  # fmt: skip
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    models = load_models()
    rows = []
    for ch in load_real_set(args.split, args.preset):
        if ch.cls not in ("realistic", "stylized") or ch.file is None:
            continue
        errs, p95s, stretched = [], [], []
        for info in list_clips(ch.file):
            src = rig_joints(ch.file, info.name)
            if args.positions_only:
                src = replace(src, rotations=None)
            frames = np.unique(np.linspace(0, len(src.positions) - 1, args.max_frames).round().astype(int))
            sp = resolve_pose(src, frames=frames, prior=models.prior)
            errs.append(sp.fit_error["bone deg"])
            p95s.append(sp.fit_error["bone deg p95"])
            stretched.append(sp.fit_error["stretched bones %"])
        eye = None if args.positions_only else np.tile(np.eye(3), (1, len(ch.source_names), 1, 1))
        rest_src = Joints(ch.source_rest_joints[None], ch.source_names, name_map=None, rest=ch.source_rest_joints,
                          rotations=eye)  # fmt: skip
        cfg = TransferConfig(up=ch.up, forward=ch.forward, units=1.0, root_motion=False, force_biped=True)
        res = transfer(
            (ch.rest.astype(np.float64), ch.faces), rest_src, config=cfg, models=models, progress=False
        )
        cfg_nt = replace(cfg, ttt=False)
        res_nt = transfer((ch.rest.astype(np.float64), ch.faces), rest_src, config=cfg_nt, models=models,
                          progress=False)  # fmt: skip
        scale = 100.0 / ch.height
        move = float(np.linalg.norm(res.vertices[0] - ch.rest, axis=-1).mean() * scale)
        move_nt = float(np.linalg.norm(res_nt.vertices[0] - ch.rest, axis=-1).mean() * scale)
        rows.append((ch.id, ch.cls, len(errs), np.mean(errs) if errs else np.nan, np.max(p95s) if p95s else np.nan,
                     np.mean(stretched) if stretched else np.nan, move, move_nt))  # fmt: skip
    print(
        f"{'character':32s} {'class':9s} clips  bone deg  p95 (worst clip)  stretched %  rest moved cm (TTT / no TTT)"
    )
    for r in rows:
        print(
            f"{r[0]:32s} {r[1]:9s} {r[2]:5d}  {r[3]:8.3f}  {r[4]:16.3f}  {r[5]:11.1f}  {r[6]:.3f} / {r[7]:.3f}"
        )
    a = np.array([r[3:] for r in rows], dtype=np.float64)
    print(f"{'mean':42s} {np.nanmean(a[:, 0]):14.3f}  {np.nanmax(a[:, 1]):16.3f}  {np.nanmean(a[:, 2]):11.1f}  "
          f"{a[:, 3].mean():.3f} / {a[:, 4].mean():.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
