"""A small process pool for per-item work: ``starmap(fn, args, workers=N)``.

The results come back in the order of ``args`` whatever worker computed them and whenever it
finished, so a caller that draws every item's seeds and parameters before mapping gets the same
results for any ``workers``. ``workers=1`` runs in the calling process (no pool, no pickling);
``workers > 1`` uses a pool of that many processes that is started on first use and kept for
the rest of the process (a dataset build maps several times; each worker imports torch and the
generators once, about 2 s), until :func:`shutdown`.

Each worker runs one torch thread and one BLAS / OpenMP / libigl thread: the workers are the
parallelism, and N processes with several threads each would only compete for the cores.

The workers are spawned (see :func:`_pool`), so ``fn`` must be importable by name (a module-level
function) and a script that maps with ``workers > 1`` needs the usual
``if __name__ == "__main__":`` guard; notebooks and ``python -m`` entry points need nothing.
"""

from __future__ import annotations

import atexit
import contextlib
import multiprocessing
import operator
import os
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterable

#: Thread-count variables set to 1 in the environment the workers start with (numpy's OpenBLAS,
#: MKL and OpenMP read them when they are loaded, before any initializer runs).
THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "IGL_NUM_THREADS")

_pools: dict[int, ProcessPoolExecutor] = {}


def check_workers(workers) -> int:
    """``workers`` as an int, or a ``ValueError`` unless it is a positive integer."""
    try:
        n = operator.index(workers) if not isinstance(workers, bool) else None
    except TypeError:
        n = None
    if n is None or n < 1:
        raise ValueError(f"workers must be a positive integer (1 = in this process), got {workers!r}")
    return n


def _init_worker() -> None:
    import torch

    for k in THREAD_ENV:  # libigl reads its variable lazily: set it here too
        os.environ[k] = "1"
    torch.set_num_threads(1)


def _ready() -> None:
    """A no-op task: submitting one per worker makes the pool start all its processes at once."""


@contextlib.contextmanager
def _thread_env():
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update({k: "1" for k in THREAD_ENV})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _pool(workers: int) -> ProcessPoolExecutor:
    if workers not in _pools:
        # "spawn", not "fork": the parent has usually run torch already (its OpenMP thread pool,
        # the Anny model and NVIDIA warp's native state) and may have other threads (tqdm's
        # monitor); a forked child inherits their locks in whatever state they were, and libgomp
        # is not fork-safe. A spawned worker starts from a clean interpreter; it costs an import
        # of torch and the generators per worker, once, since the pool is kept.
        ctx = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker)
        with _thread_env():  # the workers are spawned now, with this environment
            for _ in range(workers):
                pool.submit(_ready)
        _pools[workers] = pool
    return _pools[workers]


def start(workers: int) -> None:
    """Start the pool of ``workers`` processes now (no-op for 1), so that their imports overlap
    with what this process does before its first :func:`starmap`."""
    if check_workers(workers) > 1:
        _pool(workers)


def shutdown() -> None:
    """Stop the worker processes (a later :func:`starmap` starts new ones)."""
    while _pools:
        _, pool = _pools.popitem()
        pool.shutdown(wait=True, cancel_futures=True)


atexit.register(shutdown)


def starmap(
    fn: Callable[..., Any],
    args: Iterable[tuple],
    *,
    workers: int = 1,
    desc: str | None = None,
    total: int | None = None,
    progress: bool = True,
    max_pending: int | None = None,
) -> list:
    """``[fn(*a) for a in args]``, computed by ``workers`` processes, in the order of ``args``.

    Parameters
    ----------
    fn : a module-level function (it is pickled by name for the workers).
    args : argument tuples; read lazily, at most ``max_pending`` ahead of the finished items
        (default ``2 * workers``), so a generator that builds large inputs stays bounded.
    workers : processes; 1 runs in this process, without a pool.
    desc, total, progress : a tqdm bar (``total`` defaults to ``len(args)`` when it has one),
        advanced as items finish.

    Returns
    -------
    list of the results, item ``i`` at index ``i``. An exception raised by ``fn`` is raised here
    (with the worker's traceback as its cause) and the items not started yet are dropped.
    """
    from tqdm.auto import tqdm

    workers = check_workers(workers)
    if total is None and hasattr(args, "__len__"):
        total = len(args)  # type: ignore[arg-type]
    bar = tqdm(total=total, desc=desc, leave=False, disable=not progress)
    try:
        if workers == 1:
            out = []
            for a in args:
                out.append(fn(*a))
                bar.update(1)
            return out
        return _starmap_pool(fn, iter(args), workers, bar, max_pending or 2 * workers)
    finally:
        bar.close()


def _starmap_pool(fn, it, workers: int, bar, max_pending: int) -> list:
    pool = _pool(workers)
    results: dict[int, Any] = {}
    pending: dict[Future, int] = {}
    count = 0
    end = object()

    def submit_next() -> bool:
        nonlocal count
        a = next(it, end)
        if a is end:
            return False
        pending[pool.submit(fn, *a)] = count
        count += 1
        return True

    try:
        while len(pending) < max_pending and submit_next():
            pass
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                results[pending.pop(f)] = f.result()
                bar.update(1)
                submit_next()
    except BaseException as e:
        for f in pending:
            f.cancel()
        if isinstance(e, (BrokenProcessPool, KeyboardInterrupt)):
            shutdown()  # a dead worker breaks the pool: start afresh next time
        raise
    return [results[i] for i in range(count)]
