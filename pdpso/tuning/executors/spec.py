"""The executor a spec names: :func:`get_executor` (``"local"``, ``"processes"``, a Dask
client or scheduler address, or an executor of the caller's)."""

from __future__ import annotations

from typing import Any

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.tuning.executors.base import Executor, _timeout, _worker_count
from pdpso.tuning.executors.dask import ADDRESS_SCHEMES, DaskExecutor, _is_dask_client
from pdpso.tuning.executors.local import LocalExecutor, _Borrowed
from pdpso.tuning.executors.processes import ProcessExecutor


@strict_keywords
def get_executor(
    spec: Any = "local", workers: int | None = None, *, timeout: float = 10.0
) -> Executor:
    """The executor that ``spec`` names, to use as a context manager.

    Args:
        spec: ``"local"``, ``"processes"``, a ``dask.distributed.Client``, a Dask scheduler
            address (``"tcp://host:8786"``, ``"tls://..."``) or an :class:`Executor` (used as it
            is and left open on exit: it is the caller's).
        workers: ``"processes"``: the number of worker processes (None: one per core); Dask:
            wait for at least this many workers; ignored by ``"local"`` and an executor. An
            integer >= 1 or None.
        timeout: Dask: how long to wait for the scheduler and the workers [s], > 0.

    Returns:
        An :class:`Executor`.

    Raises:
        ConfigError: an unknown ``spec``, ``workers`` < 1, or a ``timeout`` that is not > 0.
        MissingDependencyError: a Dask spec without ``dask.distributed`` installed.
        ExecutorError: a Dask scheduler that does not answer within ``timeout``.
    """
    if workers is not None:
        _worker_count(workers, 1)
    _timeout(timeout)
    if isinstance(spec, Executor):
        return _Borrowed(spec)
    if isinstance(spec, str):
        if spec == "local":
            return LocalExecutor()
        if spec == "processes":
            return ProcessExecutor(workers)
        if spec.startswith(ADDRESS_SCHEMES):
            return DaskExecutor(spec, workers=workers, timeout=timeout)
    elif _is_dask_client(spec):
        return DaskExecutor(spec, workers=workers, timeout=timeout)
    schemes = ", ".join(f"'{s}...'" for s in ADDRESS_SCHEMES)
    raise ConfigError(
        "executor",
        f"'local', 'processes', a Dask scheduler address ({schemes}), a "
        "dask.distributed.Client or a pdpso.tuning.executors.Executor",
        spec,
    )
