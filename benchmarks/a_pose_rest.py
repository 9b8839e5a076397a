"""What an A-pose rest costs `transfer`, with and without the rest-pose correction.

Usage: ``python benchmarks/a_pose_rest.py [--angles 0 30 45 60] [--characters 8] [--poses 8]
[--ttt] [--preset full] [--threads 1]``

Characters of ``stylized-val`` (every third one; never a test set) are posed by their own rigs into
an A-pose (both upper arms lowered by the angle from the T-pose, elbows straight) and given to
:func:`zptlib.pipeline.transfer.transfer` as unrigged meshes, posed in ``--poses`` frames spread over the
validation clips (:mod:`data_gen.val_motions`) through the posed source avatar, once with
``rest_pose="as-is"`` and once with ``"auto"`` (:mod:`zptlib.pipeline.rest_pose`). The ground truth is the
character's own rig posed from its T-pose. Printed per angle: mean PMD (cm at 1 m tall, each
frame's centroid removed, as the root placement of the two inputs differs) for both settings, how
many characters the correction raised, and the per-character values.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("WARP_LOG_LEVEL", "error")


def main() -> None:
    import numpy as np
    import torch

    from data_gen.val_motions import val_motion_frames
    from zptlib.core import mesh as meshlib
    from zptlib.io.datasets import load_character_set
    from zptlib.core.pose import pose_character
    from zptlib.pipeline.rest_pose import raise_arms_pose
    from zptlib.pipeline.transfer import TransferConfig, load_models, posed_avatar, resolve_pose, transfer

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--angles", type=float, nargs="+", default=[0.0, 30.0, 45.0, 60.0])
    ap.add_argument("--characters", type=int, default=8)
    ap.add_argument("--poses", type=int, default=8)
    ap.add_argument("--ttt", action="store_true", help="with test-time training (default: without)")
    ap.add_argument("--preset", default="full")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    chars = load_character_set("stylized-val", args.preset, samples=False).characters[::3][: args.characters]
    frames = val_motion_frames()
    frames = frames[np.linspace(0, len(frames) - 1, args.poses).round().astype(np.int64)]
    models = load_models()
    source = resolve_pose(posed_avatar(frames), prior=models.prior)

    def pmd(pred: np.ndarray, gt: np.ndarray, h: float) -> float:
        d = (pred - pred.mean(-2, keepdims=True)) - (gt - gt.mean(-2, keepdims=True))
        return float(np.linalg.norm(d, axis=-1).mean() / h * 100)

    for down in args.angles:
        rows: dict[str, list[float]] = {"as-is": [], "auto": []}
        raised = 0
        for ch in chars:
            with torch.no_grad():
                rest = (
                    pose_character(ch, raise_arms_pose(-down, -down)).vertices[0].numpy()
                    if down
                    else ch.vertices
                )
                gt = pose_character(ch, frames).vertices.numpy()
            h = meshlib.height(ch.vertices)
            for setting in rows:
                cfg = TransferConfig(ttt=args.ttt, root_motion=False, cache=False, rest_pose=setting)
                res = transfer((rest, ch.faces), source, config=cfg, models=models)
                rows[setting].append(pmd(np.asarray(res.vertices), gt, h))
                raised += setting == "auto" and res.character.arm_lift is not None
        print(f"A-pose {down:.0f} deg (TTT {'on' if args.ttt else 'off'}): as-is {np.mean(rows['as-is']):.2f} cm, "
              f"auto {np.mean(rows['auto']):.2f} cm, raised {raised}/{len(chars)}; per character "
              f"as-is {np.round(rows['as-is'], 2).tolist()} auto {np.round(rows['auto'], 2).tolist()}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
