"""A Dask cluster: :class:`DaskExecutor`; ``dask`` is imported only here, when it is asked for.

The executor takes a ``dask.distributed.Client`` (used as it is and left open: it is the
caller's) or a scheduler address (``"tcp://host:8786"``; the client made for it is closed on
exit). Connecting to an address has one deadline, ``timeout``, whatever listens there: Dask's own
timeout does not cover the handshake, so a port where something else answers (a web server, a
socket that accepts and stays silent) would wait for ever. Dask's nanny starts its workers with
the same one-thread settings as the process pool's. A worker lost mid-run has its chunks
rescheduled on the others, up to ``distributed.scheduler.allowed-failures`` (3) times per chunk;
after that the map fails with :class:`~pdpso.tuning.executors.base.ExecutorError`. The shared
object's pickle is the result of one task, which each worker fetches once (and which the
scheduler computes again if the workers holding it die).
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import sys
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from pdpso.checks import strict_keywords
from pdpso.tuning.executors.base import (
    SHARED_CACHE,
    Executor,
    ExecutorError,
    MissingDependencyError,
    _timeout,
    _worker_count,
)
from pdpso.tuning.executors.remote import _call, _gather, _original, _pickled

#: the prefixes of a Dask scheduler address
ADDRESS_SCHEMES = ("tcp://", "tls://", "ucx://", "inproc://")


@strict_keywords
class DaskExecutor(Executor):
    """Runs chunks on a Dask cluster (see the module).

    Args:
        client: a ``dask.distributed.Client`` (left open on exit) or a scheduler address
            (``"tcp://host:8786"``; its client is closed on exit).
        workers: wait until at least this many Dask workers are connected (>= 1); None: do not
            wait.
        timeout: how long to wait for the scheduler to answer and for ``workers`` [s], > 0.

    Raises:
        MissingDependencyError: ``dask.distributed`` is not installed.
        ExecutorError: the scheduler or the workers did not answer within ``timeout``.
    """

    def __init__(self, client: Any, *, workers: int | None = None, timeout: float = 10.0) -> None:
        distributed = _distributed()
        timeout = _timeout(timeout)
        wanted = None if workers is None else _worker_count(workers, 1)
        if isinstance(client, str):
            client = _connect(client, timeout)
            self._owned = True
        else:
            self._owned = False
        self._client = client
        self._distributed = distributed
        self._shared: OrderedDict[str, Any] = OrderedDict()  # key -> future of its pickle
        if wanted is not None:
            try:
                client.wait_for_workers(wanted, timeout=timeout)
            except (OSError, TimeoutError) as e:
                self.terminate()
                raise ExecutorError(
                    "dask", f"fewer than {wanted} workers connected within {timeout:g} s"
                ) from e

    @property
    def client(self) -> Any:
        """The ``dask.distributed.Client``."""
        return self._client

    @property
    def workers(self) -> int:
        """The worker threads connected now (at least 1)."""
        return max(1, sum(self._client.nthreads().values()))

    def map(self, fn: Callable[[Any, Any], Any], shared: Any, chunks: Sequence[Any]) -> list[Any]:
        """``[fn(shared, c) for c in chunks]`` on the Dask workers (see :meth:`Executor.map`)."""
        chunks = list(chunks)
        if not chunks:
            return []
        key, data = _pickled(shared)
        # The pickle is a task's result rather than scattered data: the scheduler can compute it
        # again when the workers holding it die (scattered data would be lost with them). Each
        # worker fetches it once and unpickles it once, into its cache.
        if key in self._shared and self._shared[key].status in ("pending", "finished"):
            self._shared.move_to_end(key)
        else:
            self._shared[key] = self._client.submit(_shared_pickle, data, pure=False)
            while len(self._shared) > SHARED_CACHE:
                self._shared.popitem(last=False)[1].release()
        n = len(chunks)
        futures = self._client.map(
            _dask_task, [fn] * n, [key] * n, [self._shared[key]] * n, chunks, pure=False
        )
        return _gather(futures, self._completed, self._failure, self._cancel)

    def _completed(self, futures: list[Any]) -> Iterator[Any]:
        return self._distributed.as_completed(futures, loop=self._client.loop)

    def _failure(self, index: int, error: BaseException, lost: list[int]) -> BaseException:
        if isinstance(error, self._distributed.KilledWorker):
            return ExecutorError(
                "dask",
                f"the scheduler gave chunk {index} up: more workers died running it than "
                f"distributed.scheduler.allowed-failures allows ({error})",
                lost,
            )
        if isinstance(error, cf.CancelledError | OSError):
            return ExecutorError("dask", f"chunk {index} was lost: {error!r}", lost)
        return _original("dask", index, error)

    def _cancel(self, futures: list[Any]) -> None:
        self._client.cancel(futures)

    def close(self) -> None:
        """Release the shared objects' pickles; close the client if this executor made it."""
        shared, self._shared = list(self._shared.values()), OrderedDict()
        try:
            if shared and self._client.status == "running":
                self._client.cancel(shared)
        finally:
            if self._owned:
                self._client.close()

    def __repr__(self) -> str:
        return f"DaskExecutor({self._client!r})"


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as e:
        raise MissingDependencyError("dask.distributed", "dask", "the Dask executor") from e
    return distributed


def _connect(address: str, timeout: float) -> Any:
    """A client of the scheduler at ``address``, connected within ``timeout`` seconds in all."""
    try:
        return _client_class()(address, deadline=timeout)
    except (OSError, TimeoutError) as e:
        if isinstance(e, TimeoutError) or not str(e):  # the deadline, not one of Dask's errors
            why = "nothing answered there, or not as a Dask scheduler does"
        else:  # a refused connection, an unknown host
            why = str(e)
        raise ExecutorError(
            "dask", f"no Dask scheduler answered at {address} within {timeout:g} s ({why})"
        ) from e


@functools.cache
def _client_class() -> type:
    distributed = _distributed()

    class DeadlineClient(distributed.Client):
        """A client whose start, handshake included, ends within ``deadline`` seconds (Dask
        waits for the handshake's answer without a timeout); one that does not start is
        closed."""

        def __init__(self, address: str, *, deadline: float) -> None:
            self.deadline = deadline
            super().__init__(address, timeout=deadline, set_as_default=False)

        def start(self, **kwargs: Any) -> None:
            try:
                super().start(callback_timeout=self.deadline, **kwargs)
            except BaseException:
                self.close()
                raise

    return DeadlineClient


def _is_dask_client(spec: Any) -> bool:
    distributed = sys.modules.get("distributed")  # a Client exists only once it is imported
    return distributed is not None and isinstance(spec, distributed.Client)


def _shared_pickle(data: bytes) -> bytes:
    return data


def _dask_task(fn: Callable[[Any, Any], Any], key: str, data: bytes, chunk: Any) -> Any:
    return _call(fn, key, lambda: data, chunk)
