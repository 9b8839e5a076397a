"""Where a call's wall time goes: named stages, recorded only when a caller asks.

Library code marks its stages (``with stage("shape fit"): ...``); a caller that wants the times wraps the
call in :func:`recording` and reads the dict it yields (seconds per stage) afterwards
(``benchmarks/bench_transfer.py`` prints them for a whole ``zpt transfer``). Outside a recording a stage
costs one context-variable lookup and records nothing, so the library never pays for, prints or
depends on its timings.

Stages nest and their times are exclusive: an inner stage's seconds are its own and are taken out of
the enclosing stage's, so no second is counted twice and the stages of one recording sum to at most
its wall time. A stage entered again adds to its total.
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

__all__ = ["recording", "stage", "book"]


@dataclass
class _Recording:
    times: dict[str, float] = field(default_factory=dict)
    # One [start, seconds of inner stages] per open stage, innermost last.
    open: list[list[float]] = field(default_factory=list)


# A context variable, not a global: each thread (and asyncio task) records into its own recording or none.
_ACTIVE: contextvars.ContextVar[_Recording | None] = contextvars.ContextVar("zpt_timing", default=None)


@contextlib.contextmanager
def recording() -> Iterator[dict[str, float]]:
    """Record the stages run inside the block.

    Yields
    ------
    dict[str, float]
        Stage name -> seconds (exclusive of the stages nested in it), filled as stages end. A
        recording opened inside another one takes the stages over until it closes.
    """
    rec = _Recording()
    token = _ACTIVE.set(rec)
    try:
        yield rec.times
    finally:
        _ACTIVE.reset(token)


@contextlib.contextmanager
def stage(name: str) -> Iterator[None]:
    """Time the block as the stage ``name`` of the current :func:`recording` (nothing without one).

    Parameters
    ----------
    name : the stage, e.g. ``"shape fit"``; the times of blocks of one name add up.
    """
    rec = _ACTIVE.get()
    if rec is None:
        yield
        return
    frame = [time.perf_counter(), 0.0]
    rec.open.append(frame)
    try:
        yield
    finally:
        elapsed = time.perf_counter() - frame[0]
        rec.open.pop()
        rec.times[name] = rec.times.get(name, 0.0) + max(0.0, elapsed - frame[1])
        if rec.open:
            rec.open[-1][1] += elapsed


def book(name: str, seconds: float) -> None:
    """Move ``seconds`` that a callee measured inside the innermost open stage to the stage ``name``
    (a function that reports its own split, e.g. TTT's and the deformation's seconds); never more
    than that stage has left, so the totals stay within the wall time. Nothing without a recording.

    Parameters
    ----------
    name : the stage the seconds go to.
    seconds : how long that part took.
    """
    rec = _ACTIVE.get()
    if rec is None:
        return
    seconds = max(0.0, float(seconds))
    if rec.open:
        start, inner = rec.open[-1]
        seconds = min(seconds, max(0.0, time.perf_counter() - start - inner))
        rec.open[-1][1] += seconds
    rec.times[name] = rec.times.get(name, 0.0) + seconds
