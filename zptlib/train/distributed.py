"""Training on several processes or GPUs with PyTorch's own DistributedDataParallel.

Every trainer calls :func:`setup` first and runs the same code for any number of processes:

- launched by ``torchrun --nproc_per_node N`` (or on several nodes with ``--nnodes``), it reads
  ``RANK``, ``WORLD_SIZE`` and ``LOCAL_RANK`` and joins the process group (gloo on CPU, nccl on
  CUDA);
- launched as a plain ``python -m ...``, it forms a group of one process (through a file store, so
  no network port is opened), so a single process takes the very same path with world size 1.

The model's shared weights are wrapped in ``DistributedDataParallel``, whose backward averages
their gradients over the ranks; every rank draws its own, disjoint, seeded share of the data
(:func:`shard`). Rank 0 writes the checkpoints (:attr:`Dist.is_main`).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as tdist

DEVICES = ("cpu", "cuda")


@dataclass(frozen=True)
class Dist:
    """Where this process sits in the group.

    Attributes
    ----------
    rank : this process, in ``[0, world_size)``.
    world_size : number of processes.
    local_rank : this process on its node (its GPU index on CUDA).
    device : the device this process trains on.
    """

    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        """Rank 0: the one that writes files and prints."""
        return self.rank == 0


def setup(device: str = "cpu") -> Dist:
    """Join (or form) the process group and pick this rank's device.

    Parameters
    ----------
    device : ``"cpu"`` or ``"cuda"`` (each rank then uses GPU ``LOCAL_RANK``).

    Raises
    ------
    ValueError : an unknown device, or ``"cuda"`` where no GPU is visible.
    """
    if device not in DEVICES:
        raise ValueError(f"device must be one of {DEVICES}, got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda asked for, but no CUDA device is visible to torch")
    rank = int(os.environ.get("RANK", 0))
    world = int(os.environ.get("WORLD_SIZE", 1))
    local = int(os.environ.get("LOCAL_RANK", 0))
    backend = "nccl" if device == "cuda" else "gloo"
    if not tdist.is_initialized():
        if "MASTER_ADDR" in os.environ:  # torchrun (or a cluster launcher) set up a rendezvous
            tdist.init_process_group(backend, rank=rank, world_size=world)
        else:
            fd, path = tempfile.mkstemp(prefix="zpt-dist-")
            os.close(fd)
            os.unlink(path)  # the store creates it; a fresh name per process
            tdist.init_process_group(backend, init_method=f"file://{path}", rank=0, world_size=1)
    dev = torch.device("cuda", local) if device == "cuda" else torch.device("cpu")
    if device == "cuda":
        torch.cuda.set_device(dev)
    return Dist(tdist.get_rank(), tdist.get_world_size(), local, dev)


def cleanup() -> None:
    """Leave the process group (safe to call twice)."""
    if tdist.is_initialized():
        tdist.destroy_process_group()


def shard(n: int, dist: Dist) -> np.ndarray:
    """This rank's share of ``n`` items: ``(n_r,) int64`` indices ``rank, rank + W, ...``.

    The shares of the ranks are disjoint and cover ``range(n)``; with one process it is all of it.
    """
    return np.arange(dist.rank, n, dist.world_size, dtype=np.int64)


def split_batch(size: int, dist: Dist, what: str = "batch") -> int:
    """Per-rank share of a global batch ``size`` (the global batch stays what the config says)."""
    if size % dist.world_size:
        raise ValueError(f"{what} {size} does not split over {dist.world_size} processes")
    return size // dist.world_size


def all_sum(x: torch.Tensor) -> torch.Tensor:
    """Element-wise sum over the ranks (a copy; ``x`` is unchanged)."""
    y = x.detach().clone()
    if tdist.is_initialized() and tdist.get_world_size() > 1:
        tdist.all_reduce(y)
    return y


def all_mean(value: float) -> float:
    """A Python number averaged over the ranks (for logs)."""
    return float(all_sum(torch.tensor([float(value)], dtype=torch.float64))[0]) / max(
        tdist.get_world_size() if tdist.is_initialized() else 1, 1
    )


def all_max(value: float) -> float:
    """The largest of a Python number over the ranks (so that every rank takes the same decision)."""
    t = torch.tensor([float(value)], dtype=torch.float64)
    if tdist.is_initialized() and tdist.get_world_size() > 1:
        tdist.all_reduce(t, op=tdist.ReduceOp.MAX)
    return float(t[0])


def barrier() -> None:
    """Wait for every rank."""
    if tdist.is_initialized() and tdist.get_world_size() > 1:
        tdist.barrier()
