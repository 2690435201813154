"""Where the chunks of a batched evaluation run: in this process, in worker processes or on Dask.

Tuning cuts each iteration's batch of simulations into chunks and hands them to an
:class:`Executor`, which returns ``[fn(shared, chunk) for chunk in chunks]`` in order::

    with get_executor("processes", workers=2) as ex:
        answers = ex.map(run_chunk, batch, chunks)

- ``"local"`` (:class:`LocalExecutor`, :mod:`~pdpso.tuning.executors.local`): a plain loop in
  this process; nothing is pickled.
- ``"processes"`` (:class:`ProcessExecutor`, :mod:`~pdpso.tuning.executors.processes`): a pool
  of spawned worker processes on this machine.
- Dask (:class:`DaskExecutor`, :mod:`~pdpso.tuning.executors.dask`): a cluster's workers.

Results do not depend on the executor: chunks are independent, and each batch item of a
simulation is integrated with its own step sizes, so its numbers do not depend on the items it
shares a batch with. :mod:`~pdpso.tuning.executors.remote` says what travels to the workers.
"""

from pdpso.tuning.executors.base import (
    SHARED_CACHE,
    Executor,
    ExecutorError,
    MissingDependencyError,
)
from pdpso.tuning.executors.dask import ADDRESS_SCHEMES, DaskExecutor
from pdpso.tuning.executors.local import LocalExecutor
from pdpso.tuning.executors.processes import THREAD_LIMITS, ProcessExecutor
from pdpso.tuning.executors.spec import get_executor

__all__ = [
    "ADDRESS_SCHEMES",
    "SHARED_CACHE",
    "THREAD_LIMITS",
    "DaskExecutor",
    "Executor",
    "ExecutorError",
    "LocalExecutor",
    "MissingDependencyError",
    "ProcessExecutor",
    "get_executor",
]
