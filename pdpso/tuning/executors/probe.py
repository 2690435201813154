"""Chunk functions for tests and diagnostics: where a chunk ran and what it saw, and a chunk of
computed-torque simulations."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any

from pdpso.tuning.executors import remote


@dataclass(frozen=True)
class _ProbeTask:
    """What :func:`_probe` does with a chunk (tests and diagnostics).

    Attributes:
        value: returned as it is.
        sleep: seconds to sleep first.
        error: raise ``ValueError(error)`` instead of returning.
        die: end the worker process abruptly (``os._exit``), as a crash would.
    """

    value: Any = None
    sleep: float = 0.0
    error: str | None = None
    die: bool = False


@dataclass(frozen=True)
class _ProbeReport:
    """Where a chunk ran and what it saw (tests and diagnostics).

    Attributes:
        value: the task's value.
        pid: the worker's process id.
        shared_id: ``id()`` of the shared object there (the same object across chunks and maps
            when it was unpickled once).
        shared_loads: how many shared objects that process has unpickled so far.
        threads: the worker's ``OMP_NUM_THREADS``, or None.
    """

    value: Any
    pid: int
    shared_id: int
    shared_loads: int
    threads: str | None


def _probe(shared: Any, task: _ProbeTask) -> _ProbeReport:
    """A chunk function for tests and diagnostics: report where it ran (see :class:`_ProbeTask`)."""
    if task.sleep:
        time.sleep(task.sleep)
    if task.die:
        os._exit(70)
    if task.error is not None:
        raise ValueError(task.error)
    threads = os.environ.get("OMP_NUM_THREADS")
    return _ProbeReport(task.value, os.getpid(), id(shared), remote._SHARED_LOADS, threads)


def _simulate_chunk(experiment: Any, gains: Any) -> Any:
    """A chunk function for tests and diagnostics: ``sq_error`` (B, n) of computed-torque runs of
    ``experiment`` with gains (B, 2 n): Kp then Kd per joint."""
    from pdpso.sim.controllers import ComputedTorque
    from pdpso.sim.simulator import simulate

    n = experiment.n
    res = simulate(experiment, ComputedTorque(gains[:, :n], gains[:, n:]), record=False)
    return res.sq_error
