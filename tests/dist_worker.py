"""Run by tests/test_distributed.py under torchrun: tiny trainings of the shape module and the pose
prior on every rank; each rank saves the weights it ends with, for the test to compare."""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from tests.test_train_shape import _cfg, _data
from zptlib.train import distributed
from zptlib.core import pose
from zptlib.models.pose_prior import PosePriorConfig
from zptlib.train.train_pose_prior import train as train_pose_prior
from zptlib.train.train_shape import train as train_shape


def main(out: Path) -> None:
    torch.set_num_threads(1)
    dist = distributed.setup("cpu")
    # Shape module: 4 box "characters" split over the ranks, 4 shapes per step (2 per rank).
    ck = train_shape(
        _cfg(steps=40), out / "shape.pt", data=_data(n_humans=2, n_other=2), command="t", progress=False
    )
    # The pose prior on 512 sampled poses, 32 per step (16 per rank).
    cfg = PosePriorConfig(
        hidden=32, n_layers=1, steps=100, batch_size=32, lr=1e-2, kl_warmup=0.5, checkpoint_every=20
    )
    models: list = []
    final = train_pose_prior(
        cfg, out / "prior.pt", "t", progress=False, data=(pose.sample_poses(512, seed=3), {"sha256": "0" * 16}),
        model_out=models,
    )  # fmt: skip
    torch.save(
        {
            "shape": ck["state_dict"],
            "shape_history": ck["history"],
            "prior": models[0].state_dict(),
            "prior_final": final,
        },
        out / f"rank{dist.rank}.pt",
    )
    distributed.cleanup()


if __name__ == "__main__":
    main(Path(sys.argv[1]))
