"""Tests of zptlib/train/distributed.py and of the trainers under torchrun with 2 CPU processes (gloo)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from zptlib import REPO_ROOT
from zptlib.train import distributed
from zptlib.train.distributed import Dist


def test_shards_are_disjoint_and_cover_everything():
    shares = [distributed.shard(10, Dist(r, 3, r, torch.device("cpu"))) for r in range(3)]
    assert sorted(np.concatenate(shares).tolist()) == list(range(10))
    assert all(len(set(a) & set(b)) == 0 for i, a in enumerate(shares) for b in shares[i + 1 :])
    assert distributed.split_batch(32, Dist(0, 4, 0, torch.device("cpu"))) == 8
    with pytest.raises(ValueError, match="does not split"):
        distributed.split_batch(30, Dist(0, 4, 0, torch.device("cpu")))


def test_bad_device_is_a_clear_error():
    with pytest.raises(ValueError, match="device must be"):
        distributed.setup("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA device"):
            distributed.setup("cuda")


@pytest.mark.slow
def test_two_processes_agree_on_the_weights_and_learn(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS="1")
    for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        env.pop(k, None)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           str(REPO_ROOT / "tests" / "dist_worker.py"), str(tmp_path)]  # fmt: skip
    run = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt", weights_only=False) for r in (0, 1))
    for key in ("shape", "prior"):
        assert r0[key].keys() == r1[key].keys()
        for name in r0[key]:
            assert torch.equal(r0[key][name], r1[key][name]), f"{key}: ranks disagree on {name}"
    # Equal local grids mean they were assembled: each rank only ever updated its own characters'
    # (character 0 on rank 0, character 1 on rank 1: the two humans whose grids the file keeps).
    assert r0["shape"]["local_codes.weight"].shape[0] == 2
    # Both trainings learned: the losses fell (shape: training loss; prior: held-out reconstruction).
    h = r0["shape_history"]
    assert h["total"][-1] < 0.9 * h["total"][0]
    prior_hist = torch.load(tmp_path / "prior.pt", weights_only=False)["history"]
    assert prior_hist[-1]["val_rec_cm2"] < 0.9 * prior_hist[0]["val_rec_cm2"]
    for f in ("shape.pt", "prior.pt"):
        assert torch.load(tmp_path / f, weights_only=False)["world_size"] == 2
