"""Train the pose prior (:mod:`zptlib.models.pose_prior`) and write ``checkpoints/pose_prior.pt``.

Usage::

    python -m zptlib.train.train_pose_prior --preset full            # ~100k sampled poses + motion frames
    python -m zptlib.train.train_pose_prior --preset fast --out /tmp/pp.pt
    torchrun --nproc_per_node 2 -m zptlib.train.train_pose_prior --preset full   # 2 processes (DDP)

Training data: poses drawn inside the joint limits by :func:`zptlib.core.pose.sample_poses` plus the
frames of the first ``n_motion_clips`` procedural *training* motion clips of the built ``motions``
set (:func:`zptlib.io.datasets.load_train_motion_frames`; build it with ``make data SET=motions``), which are disjoint from the 28 test motions. The
checkpoint stores the config, the final losses, the command, a description and SHA-256 of the
training arrays, the wall time, and is rewritten every ``checkpoint_every`` steps.

Another skeleton (``--skeleton quadruped``) trains the same VAE over that rig's joints and limits:
its poses are sampled inside its limits (the motion clips are the human's, so ``n_motion_clips``
must be 0 there), and the losses are measured on the joints of ``--avatar``, a saved rest
:class:`~zptlib.core.character.Character` of that skeleton (``Character.save``), as the average human
is the human prior's avatar.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import shlex
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from zptlib.io import datasets
from zptlib.train import distributed
from zptlib.core import lbs, pose
from zptlib.core.body import average_human
from zptlib.core.character import Character
from zptlib.core.skeleton import HUMAN, SKELETONS
from zptlib.core.skeleton import get as get_skeleton
from zptlib.core.presets import PRESETS, preset_name
from zptlib.models.pose_prior import CHECKPOINT, PosePrior, PosePriorConfig, config, save_checkpoint, vae_loss


def training_poses(
    cfg: PosePriorConfig, preset: str | None = None, extra: Path | None = None
) -> tuple[np.ndarray, dict]:
    """The training poses and their description (motion frames from the ``preset``'s motions set).

    ``extra``: an ``.npz`` whose ``poses`` array (N, J, 3) axis-angle is added (training clips of
    another skeleton, written by the data generators); every pose must lie inside the skeleton's limits.

    Returns
    -------
    poses : (N, J, 3) float32 axis-angle (J: the joints of ``cfg.skeleton``).
    description : JSON-serialisable dict (sources, counts, seeds, SHA-256 of the array).
    """
    skel = get_skeleton(cfg.skeleton)
    if cfg.n_motion_clips > 0 and skel is not HUMAN:
        raise ValueError(
            f"the training motion clips are human clips: a {skel.name} prior needs n_motion_clips=0"
        )
    parts = [pose.sample_poses(cfg.n_sampled_poses, seed=cfg.seed + 1, skel=skel)]
    desc: dict = {"sample_poses": {"n": cfg.n_sampled_poses, "seed": cfg.seed + 1}, "skeleton": skel.name}
    if cfg.n_motion_clips > 0:
        frames = datasets.load_train_motion_frames(preset, cfg.n_motion_clips).astype(np.float32)
        parts.append(frames)
        manifest = datasets.load_manifest("motions", preset)
        desc["train_motion_frames"] = {
            "n_clips": cfg.n_motion_clips,
            "n_frames": int(len(frames)),
            "motions_manifest_hash": datasets.manifest_hash(manifest),
            "seed": manifest["seed"],
        }
        # The motions set already dropped frames near a test frame; record the margin.
        test = np.concatenate([m.poses for m in datasets.load_motions(preset)])
        desc["train_motion_frames"]["min_pose_distance_to_test_deg"] = float(
            pose.min_pose_distance(frames, test).min()
        )
    else:
        desc["train_motion_frames"] = None
    if extra is not None:
        with np.load(extra) as z:
            if "poses" not in z.files:
                raise ValueError(f"{extra} has no 'poses' array")
            more = np.asarray(z["poses"], dtype=np.float32)
        if more.ndim != 3 or more.shape[1:] != (skel.num_joints, 3):
            raise ValueError(f"{extra}: poses must be (N, {skel.num_joints}, 3), got {more.shape}")
        if not pose.within_limits(more, tol_deg=0.5, skel=skel).all():
            raise ValueError(f"{extra}: some poses lie outside the {skel.name} joint limits")
        parts.append(more)
        desc["extra_poses"] = {
            "file": Path(extra).name, "n": int(len(more)),
            "sha256": hashlib.sha256(np.ascontiguousarray(more).tobytes()).hexdigest()[:16],
        }  # fmt: skip
    poses_ = np.concatenate(parts).astype(np.float32)
    if not np.isfinite(poses_).all():
        raise ValueError("training poses contain NaN")
    desc["n_total"] = int(len(poses_))
    desc["sha256"] = hashlib.sha256(np.ascontiguousarray(poses_).tobytes()).hexdigest()[:16]
    return poses_, desc


def train(
    cfg: PosePriorConfig,
    out: Path,
    command: str,
    threads: int = 1,
    progress: bool = True,
    preset: str | None = None,
    *,
    device: str = "cpu",
    data: tuple[np.ndarray, dict] | None = None,
    model_out: list | None = None,
    rest_joints: np.ndarray | None = None,
) -> dict:
    """Train a prior with ``cfg`` and save it to ``out``; returns the final losses.

    Runs unchanged under ``torchrun --nproc_per_node N`` (:mod:`zptlib.train.distributed`): every rank
    draws its batches (``batch_size / N`` poses) from its own share of the training poses, DDP
    averages the gradients, rank 0 writes the checkpoint. ``data`` replaces
    :func:`training_poses` (poses, description), and ``model_out`` (a list) receives the trained
    model of this rank, for tests. ``rest_joints`` (J, 3): the avatar's rest joints (default: the
    average human's, which only the human skeleton may use).
    """
    from torch.nn.parallel import DistributedDataParallel as DDP
    from tqdm.auto import tqdm

    dist = distributed.setup(device)
    torch.set_num_threads(threads)
    torch.manual_seed(cfg.seed)  # the same initial weights on every rank
    t_start, cpu_start = time.time(), time.process_time()
    poses_, desc = data if data is not None else training_poses(cfg, preset)
    rot_all = lbs.axis_angle_to_matrix(torch.as_tensor(poses_)).to(dist.device)  # (N, 21, 3, 3)
    skel = get_skeleton(cfg.skeleton)
    if rest_joints is None:
        if skel is not HUMAN:
            raise ValueError(f"a {skel.name} prior needs the rest joints of a {skel.name} avatar (--avatar)")
        rest_joints = average_human().joints
    model = PosePrior(cfg, rest_joints).to(dist.device)
    net = DDP(model, device_ids=[dist.local_rank] if dist.device.type == "cuda" else None)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    # Each rank its own share and stream; rank 0 of one process draws exactly as a plain run.
    mine = torch.as_tensor(distributed.shard(len(rot_all), dist))
    g = torch.Generator().manual_seed(cfg.seed + 7919 * dist.rank)
    local_batch = distributed.split_batch(cfg.batch_size, dist, "batch_size")
    # Validation on held-out sampled poses (another seed): monitoring only, never selection.
    val_rot = lbs.axis_angle_to_matrix(
        torch.as_tensor(pose.sample_poses(1024, seed=cfg.seed + 99, skel=skel))
    ).to(dist.device)
    history: list[dict] = []
    ema = None
    bar = tqdm(range(cfg.steps), desc="pose prior", disable=not progress or not dist.is_main, mininterval=5.0)

    def snapshot(step: int, final: bool) -> dict:
        model.eval()
        with torch.no_grad():
            val = vae_loss(model, val_rot, cfg.kl_weight, generator=torch.Generator().manual_seed(0))
            mu, _ = model.encode_rotmats(val_rot)
            j_hat, j = model.fk(model.decode_rotmats(mu))[0], model.fk(val_rot)[0]
            val_mpjpe = (j_hat - j).norm(dim=-1).mean().item() * 100
        model.train()
        losses = {
            "step": step,
            "train_total": ema["total"],
            "train_rec_cm2": ema["rec"],
            "train_kl": ema["kl"],
            "train_mpjpe_cm": ema["mpjpe"],
            "val_rec_cm2": float(val.rec),
            "val_kl": float(val.kl),
            "val_recon_mpjpe_cm": val_mpjpe,
        }
        if dist.is_main:
            save_checkpoint(
                model, out,
                data_manifest_hash=desc["sha256"], data=desc, command=command,
                final_losses=losses, history=history + [losses] if final else history,
                wall_time_s=time.time() - t_start, cpu_time_s=time.process_time() - cpu_start,
                steps_done=step, complete=final, threads=threads, world_size=dist.world_size,
                device=dist.device.type,
            )  # fmt: skip
        distributed.barrier()
        return losses

    for step in bar:
        frac = step / max(cfg.steps - 1, 1)
        lr = cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * frac))
        for grp in opt.param_groups:
            grp["lr"] = lr
        beta = cfg.kl_weight * min(1.0, frac / cfg.kl_warmup) if cfg.kl_warmup > 0 else cfg.kl_weight
        idx = mine[torch.randint(len(mine), (local_batch,), generator=g)]
        L = vae_loss(model, rot_all[idx], beta, generator=g, net=net)
        opt.zero_grad(set_to_none=True)
        L.total.backward()
        opt.step()
        cur = {"total": L.total.item(), "rec": L.rec.item(), "kl": L.kl.item(), "mpjpe": L.mpjpe_cm.item()}
        ema = cur if ema is None else {k: 0.98 * ema[k] + 0.02 * v for k, v in cur.items()}
        if step % 200 == 0:
            bar.set_postfix(mpjpe_cm=f"{ema['mpjpe']:.2f}", kl=f"{ema['kl']:.1f}", refresh=False)
        if (step + 1) % cfg.checkpoint_every == 0 and step + 1 < cfg.steps:
            history.append(snapshot(step + 1, final=False))
    final = snapshot(cfg.steps, final=True)
    history.append(final)
    if model_out is not None:
        model_out.append(model)
    return final


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(
        prog="python -m zptlib.train.train_pose_prior", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--preset", choices=PRESETS, default=None, help="default: $ZPT_PRESET or fast")
    parser.add_argument("--out", type=Path, default=CHECKPOINT, help="checkpoint path")
    parser.add_argument("--steps", type=int, default=None, help="override the preset's steps")
    parser.add_argument("--kl-weight", type=float, default=None, help="override beta")
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads per process (the machine is shared)"
    )
    parser.add_argument(
        "--device", choices=distributed.DEVICES, default="cpu", help="cpu (gloo) or cuda (nccl)"
    )
    parser.add_argument(
        "--skeleton", choices=sorted(SKELETONS), default=HUMAN.name, help="the rig the prior is over"
    )
    parser.add_argument(
        "--avatar", type=Path, default=None,
        help="saved rest Character (.npz) whose joints the losses use (required for a non-human skeleton)",
    )  # fmt: skip
    parser.add_argument(
        "--extra-poses", type=Path, default=None,
        help="an .npz with a 'poses' (N, J, 3) array of more training poses (a skeleton's training clips)",
    )  # fmt: skip
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    preset = preset_name(args.preset)
    cfg = config(preset)
    rest_joints = None
    if args.skeleton != HUMAN.name:
        if args.avatar is None:
            parser.error(
                f"--skeleton {args.skeleton} needs --avatar (a saved rest character of that skeleton)"
            )
        avatar = Character.load(args.avatar)
        if avatar.skeleton.name != args.skeleton:
            parser.error(f"--avatar {args.avatar} is a {avatar.skeleton.name} character, not {args.skeleton}")
        rest_joints = avatar.joints
        cfg = replace(cfg, skeleton=args.skeleton, n_motion_clips=0)
    if args.steps is not None:
        cfg = replace(cfg, steps=args.steps)
    if args.kl_weight is not None:
        cfg = replace(cfg, kl_weight=args.kl_weight)
    command = "python -m zptlib.train.train_pose_prior " + " ".join(shlex.quote(a) for a in argv)
    try:
        final = train(
            cfg, args.out, command.strip(), threads=args.threads, progress=not args.no_progress, preset=preset,
            device=args.device, rest_joints=rest_joints,
            data=training_poses(cfg, preset, args.extra_poses) if args.extra_poses is not None else None,
        )  # fmt: skip
        if distributed.setup(args.device).is_main:
            print("[pose prior] " + ", ".join(f"{k}={v:.4g}" for k, v in final.items() if k != "step"))
            print(f"[pose prior] wrote {args.out}")
    finally:
        distributed.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
