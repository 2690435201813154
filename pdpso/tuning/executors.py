"""Where the chunks of a batched evaluation run: in this process, in worker processes or on Dask.

Tuning cuts each PSO iteration's batch of simulations into chunks and hands them to an
:class:`Executor`, which returns ``[fn(shared, chunk) for chunk in chunks]`` in order::

    with get_executor("processes", workers=2) as ex:
        answers = ex.map(run_chunk, batch, chunks)

The executors:

- ``"local"`` (:class:`LocalExecutor`): a plain loop in this process; nothing is pickled.
- ``"processes"`` (:class:`ProcessExecutor`): a pool of worker processes on this machine, started
  by the first :meth:`~Executor.map` and reused by the next ones until the ``with`` block ends.
  Workers are *spawned*: a fresh interpreter, not a fork of this one (a fork copies whatever
  locks this process's OpenMP, BLAS or other threads hold, and can deadlock), and not a
  forkserver's fork (that server is one per program, shared with other code, and keeps the
  environment and preloaded modules of whoever started it first). They start with
  ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and ``MKL_NUM_THREADS`` at 1 in their
  environment, so the libraries read it as they load (Pinocchio's OpenMP threads spin-wait; the
  cores belong to the processes), and ignore Ctrl-C, which the parent handles by stopping them.
  Measured on the 2-core machine: 2 workers answer about 1 s after the first ``map`` (each
  imports pdpso; a forkserver would start a second pool in 20 ms instead, a saving that one
  pool per tuning run does not need), a worker's first simulation loads Numba's cached kernels
  (0.3 s), and a later ``map`` of 2 empty chunks takes about 1 ms. Spawned workers import the
  main script as a module: a script that uses them must guard its work with
  ``if __name__ == "__main__":``.
- Dask (:class:`DaskExecutor`): a ``dask.distributed.Client`` (used as it is and left open: it
  is the caller's) or a scheduler address (``"tcp://host:8786"``; the client made for it is
  closed on exit). Dask's nanny starts its workers with the same one-thread settings. A worker
  lost mid-run has its chunks rescheduled on the others, up to
  ``distributed.scheduler.allowed-failures`` (3) times per chunk; after that the map fails with
  :class:`ExecutorError`. A ``map`` of 2 empty chunks on a local 2-worker cluster takes about
  12 ms. ``dask`` is imported only here, when this executor is asked for.

What travels: ``fn`` by reference (a module-level function of pdpso, imported by the worker),
``shared`` once per worker process for each distinct object (its pickle's SHA-256 names it; a
worker keeps the last :data:`SHARED_CACHE` it unpickled), and the chunks (small arrays of gains)
with each task. For worker processes the pickle goes through a temporary file that each worker
reads once; on Dask it is the result of one task, which each worker fetches once (and which the
scheduler computes again if the workers holding it die). Arms pickle as their URDF text and the
steps that made them from it (:class:`pdpso.Arm`: no Pinocchio object is pickled; 12 kB for
UR5), so a worker rebuilds each arm once, not per chunk, and needs no file of the parent's
machine. Memory per worker: about 330 MB for the interpreter, Pinocchio, NumPy, SciPy and
Numba's kernels (measured after a UR5 simulation), plus the cached shared objects, which are
small beside it (20 UR5 scenario experiments: 27 kB pickled, 3 MB unpickled with their models).

Results do not depend on the executor: chunks are independent, and each batch item of a
simulation is integrated with its own step sizes, so its numbers do not depend on the items it
shares a batch with (a batch of 12 UR5 gain sets gives the same ``sq_error``, bit for bit, as the
same gain sets simulated as 5 + 7). An exception raised by ``fn`` on a worker is raised here as
itself (same type, message and attributes, with the worker's traceback as a note); a worker that
dies, or work that is lost, is an :class:`ExecutorError` naming the chunks, never a missing or
silently wrong result.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import math
import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from abc import ABC, abstractmethod
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.context import SpawnContext, SpawnProcess
from pathlib import Path
from typing import Any

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError, PdpsoError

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

#: environment variables set to 1 in worker processes: one thread per library and process
#: (Dask's nanny sets the same three by default)
THREAD_LIMITS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: how many distinct ``shared`` objects a worker keeps unpickled (and the parent keeps sent)
SHARED_CACHE = 4

#: the prefixes of a Dask scheduler address
ADDRESS_SCHEMES = ("tcp://", "tls://", "ucx://", "inproc://")

#: seconds a terminated worker process gets to exit before it is killed
_TERMINATE_GRACE = 5.0


class ExecutorError(PdpsoError, RuntimeError):
    """Work sent to workers was lost: a worker died, the scheduler gave up on a chunk or could not
    be reached.

    Attributes:
        executor: ``"processes"`` or ``"dask"``.
        problem: what happened, in words.
        chunks: the indices of the chunks of the failed :meth:`Executor.map` that did not
            complete (empty when no map was running).
    """

    def __init__(self, executor: str, problem: str, chunks: Sequence[int] = ()) -> None:
        self.executor, self.problem, self.chunks = executor, problem, tuple(chunks)
        where = ""
        if self.chunks:
            shown = ", ".join(str(i) for i in self.chunks[:10])
            more = "" if len(self.chunks) <= 10 else f", ... ({len(self.chunks)} in all)"
            where = f" (chunks not completed: {shown}{more})"
        super().__init__(f"{executor} executor: {problem}{where}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.executor, self.problem, self.chunks))


class MissingDependencyError(PdpsoError, ImportError):
    """An optional dependency is not installed; the message names the pip command.

    Attributes:
        package: the missing package.
        extra: pdpso's extra that installs it.
    """

    def __init__(self, package: str, extra: str, purpose: str) -> None:
        self.package, self.extra = package, extra
        super().__init__(
            f"{purpose} needs {package}, which is not installed: pip install 'pdpso[{extra}]'",
            name=package,
        )

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild_missing, (self.package, self.extra, str(self)))


def _rebuild_missing(package: str, extra: str, message: str) -> MissingDependencyError:
    error = MissingDependencyError(package, extra, "")
    error.args, error.msg = (message,), message
    return error


# ---------------------------------------------------------------------- executors
class Executor(ABC):
    """Runs ``fn(shared, chunk)`` for every chunk and returns the answers in order.

    A context manager: leaving the ``with`` block releases the workers (and, after an error or
    Ctrl-C, stops them at once).
    """

    @property
    @abstractmethod
    def workers(self) -> int:
        """How many chunks can run at once (1 for :class:`LocalExecutor`)."""

    @abstractmethod
    def map(self, fn: Callable[[Any, Any], Any], shared: Any, chunks: Sequence[Any]) -> list[Any]:
        """``[fn(shared, c) for c in chunks]``, computed where this executor runs work.

        Args:
            fn: a module-level function of an importable module (workers import it).
            shared: the argument every chunk shares (sent to each worker once).
            chunks: the per-task arguments, small.

        Returns:
            The answers, in the order of ``chunks``.

        Raises:
            ExecutorError: a worker died or the work was lost; nothing is returned.
            Exception: what ``fn`` raised for a chunk, as itself.
        """

    @abstractmethod
    def close(self) -> None:
        """Let running work finish, then release the workers; the executor can start again."""

    def terminate(self) -> None:
        """Stop the workers now, dropping running and pending work (after an error, Ctrl-C)."""
        self.close()

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.terminate()


class LocalExecutor(Executor):
    """Runs every chunk in this process, one after the other; nothing is pickled."""

    @property
    def workers(self) -> int:
        """1: this process."""
        return 1

    def map(self, fn: Callable[[Any, Any], Any], shared: Any, chunks: Sequence[Any]) -> list[Any]:
        """``[fn(shared, c) for c in chunks]`` (see :meth:`Executor.map`)."""
        return [fn(shared, c) for c in chunks]

    def close(self) -> None:
        """Nothing to release."""


@strict_keywords
class ProcessExecutor(Executor):
    """Runs chunks in a pool of spawned worker processes on this machine (see the module).

    Args:
        workers: the number of worker processes, >= 1; None: ``os.cpu_count()``.
    """

    def __init__(self, workers: int | None = None) -> None:
        self._workers = _worker_count(workers, os.cpu_count() or 1)
        self._pool: cf.ProcessPoolExecutor | None = None
        # the pool's own table of its processes (ProcessPoolExecutor has no public one before
        # Python 3.14): to stop them at once and to read their exit codes after a death
        self._processes: dict[int, Any] = {}
        self._folder: Path | None = None  # holds the shared objects' pickles
        self._files: OrderedDict[str, Path] = OrderedDict()

    @property
    def workers(self) -> int:
        """The number of worker processes."""
        return self._workers

    def map(self, fn: Callable[[Any, Any], Any], shared: Any, chunks: Sequence[Any]) -> list[Any]:
        """``[fn(shared, c) for c in chunks]`` on the worker processes (see :meth:`Executor.map`).

        A worker that dies ends the pool: this call raises :class:`ExecutorError` and the next
        one starts a new pool.
        """
        chunks = list(chunks)
        if not chunks:
            return []
        key, path = self._publish(shared)
        futures: list[cf.Future] = []
        try:
            if self._pool is None:
                self._pool = cf.ProcessPoolExecutor(
                    self._workers, mp_context=_WorkerContext(), initializer=_init_worker
                )
                self._processes = self._pool._processes
            futures = [self._pool.submit(_process_task, fn, key, str(path), c) for c in chunks]
            return _gather(futures, cf.as_completed, self._failure, _cancel_all)
        except BaseException as e:
            if not isinstance(e, Exception):  # Ctrl-C: nothing may keep running
                self.terminate()
            raise

    def _publish(self, shared: Any) -> tuple[str, Path]:
        """The shared object's key and the file holding its pickle (written once per object)."""
        key, data = _pickled(shared)
        if key in self._files:
            self._files.move_to_end(key)
            return key, self._files[key]
        if self._folder is None:
            self._folder = Path(tempfile.mkdtemp(prefix="pdpso-shared-"))
        path = self._folder / f"{key}.pickle"
        partial = path.with_suffix(".partial")
        partial.write_bytes(data)
        partial.replace(path)  # a worker never reads half a file
        self._files[key] = path
        while len(self._files) > SHARED_CACHE:
            _, old = self._files.popitem(last=False)
            old.unlink(missing_ok=True)
        return key, path

    def _failure(self, index: int, error: BaseException, lost: list[int]) -> BaseException:
        if isinstance(error, cf.process.BrokenProcessPool):
            self.terminate()  # and joined: every worker has its exit code
            codes = sorted({p.exitcode for p in self._processes.values()} - {None})
            # the pool stops the other workers with SIGTERM once one has died
            died = [c for c in codes if c != -signal.SIGTERM] or codes
            return ExecutorError(
                "processes",
                f"a worker process died (exit code {', '.join(map(str, died)) or 'unknown'}; a "
                "negative code is the signal that ended it: killed, out of memory, crashed in "
                "native code; 1 as it starts: a script that does not guard its work with "
                "`if __name__ == '__main__':`, which spawned workers import); the pool is "
                "stopped and the next map starts a new one",
                lost,
            )
        return _original("processes", index, error)

    def close(self) -> None:
        """Wait for running chunks, then stop and join the worker processes."""
        pool, self._pool = self._pool, None
        try:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        finally:
            self._remove_files()

    def terminate(self) -> None:
        """Stop the worker processes now (running chunks are lost) and join them."""
        pool, self._pool = self._pool, None
        try:
            if pool is not None:
                processes = list(self._processes.values())
                for p in processes:
                    p.terminate()
                for p in processes:
                    p.join(_TERMINATE_GRACE)
                    if p.is_alive():
                        p.kill()
                        p.join()
                pool.shutdown(wait=True, cancel_futures=True)
        finally:
            self._remove_files()

    def _remove_files(self) -> None:
        folder, self._folder = self._folder, None
        self._files.clear()
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)

    def __repr__(self) -> str:
        state = "running" if self._pool is not None else "idle"
        return f"ProcessExecutor(workers={self._workers}, {state})"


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
            try:
                client = distributed.Client(client, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError) as e:
                raise ExecutorError(
                    "dask", f"no Dask scheduler answered at {client} within {timeout:g} s ({e})"
                ) from e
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


class _Borrowed(Executor):
    """An executor the caller owns: used inside the ``with`` block, left open after it."""

    def __init__(self, executor: Executor) -> None:
        self._executor = executor

    @property
    def workers(self) -> int:
        """The borrowed executor's workers."""
        return self._executor.workers

    def map(self, fn: Callable[[Any, Any], Any], shared: Any, chunks: Sequence[Any]) -> list[Any]:
        """The borrowed executor's :meth:`~Executor.map`."""
        return self._executor.map(fn, shared, chunks)

    def close(self) -> None:
        """Nothing: the caller closes its executor."""

    def __repr__(self) -> str:
        return repr(self._executor)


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


# ---------------------------------------------------------------------- the parent's side
def _gather(
    futures: list[Any],
    completed: Callable[[list[Any]], Iterator[Any]],
    failure: Callable[[int, BaseException, list[int]], BaseException],
    cancel: Callable[[list[Any]], None],
) -> list[Any]:
    """The futures' results in order; at the first failure (in completion order) the others are
    cancelled and ``failure(index, error, indices not completed)`` is raised."""
    index = {f: i for i, f in enumerate(futures)}
    results: list[Any] = [None] * len(futures)
    done: set[int] = set()
    try:
        for f in completed(futures):
            try:
                results[index[f]] = f.result()
            except Exception as e:
                lost = [i for i in range(len(futures)) if i not in done]
                error = failure(index[f], e, lost)
                raise error from (None if isinstance(e, _RemoteFailure) else e)
            done.add(index[f])
    except BaseException:
        cancel(futures)
        raise
    return results


def _cancel_all(futures: list[cf.Future]) -> None:
    for f in futures:
        f.cancel()


def _pickled(shared: Any) -> tuple[str, bytes]:
    """The pickle of ``shared`` and its key (a SHA-256 prefix: equal objects share a cache slot)."""
    try:
        data = pickle.dumps(shared, protocol=pickle.HIGHEST_PROTOCOL)
    except (pickle.PicklingError, TypeError, AttributeError) as e:
        raise ConfigError(
            "executor",
            "work that pickles, to send it to workers (a reference, load or objective made of "
            "lambdas or local functions does not: use the 'local' executor)",
            f"{type(e).__name__}: {e}",
        ) from e
    return hashlib.sha256(data).hexdigest()[:32], data


def _original(executor: str, index: int, error: BaseException) -> BaseException:
    """The exception ``fn`` raised on a worker, as itself, or ``error`` when it is none."""
    if not isinstance(error, _RemoteFailure):
        return error
    exc = error.rebuild()
    if exc is None:
        return ExecutorError(
            executor,
            f"chunk {index} raised {error.kind}: {error.message} (the exception could not be "
            "sent back as itself)",
        )
    exc.add_note(f"raised on a worker by chunk {index}:\n{error.trace.rstrip()}")
    return exc


def _worker_count(workers: Any, default: int) -> int:
    if workers is None:
        return default
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError("workers", "an integer >= 1, or None", workers)
    return workers


def _timeout(timeout: Any) -> float:
    ok = isinstance(timeout, int | float) and not isinstance(timeout, bool)
    if not ok or not math.isfinite(timeout) or timeout <= 0:
        raise ConfigError("timeout", "a finite number of seconds > 0", timeout)
    return float(timeout)


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as e:
        raise MissingDependencyError("dask.distributed", "dask", "the Dask executor") from e
    return distributed


def _is_dask_client(spec: Any) -> bool:
    distributed = sys.modules.get("distributed")  # a Client exists only once it is imported
    return distributed is not None and isinstance(spec, distributed.Client)


class _WorkerProcess(SpawnProcess):
    """A spawned process whose libraries start with one thread each (:data:`THREAD_LIMITS`).

    Set in the environment the child starts with: OpenMP reads it when the library loads, which
    is before any code of ours runs there (unpickling the worker's function imports pdpso).
    """

    @staticmethod
    def _Popen(process_obj: Any) -> Any:
        with _environment(dict.fromkeys(THREAD_LIMITS, "1")):
            return SpawnProcess._Popen(process_obj)


class _WorkerContext(SpawnContext):
    Process = _WorkerProcess


@contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables for the duration of a process start, then restore them."""
    old = {name: os.environ.get(name) for name in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for name, value in old.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


# ---------------------------------------------------------------------- the workers' side
_SHARED: OrderedDict[str, Any] = OrderedDict()  # key -> unpickled shared object, most recent last
_SHARED_LOCK = threading.Lock()  # a Dask worker runs tasks in threads
_SHARED_LOADS = 0  # shared objects this process has unpickled (the probe reports it)


def _init_worker() -> None:
    # Ctrl-C reaches the whole process group; the parent handles it and stops the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _process_task(fn: Callable[[Any, Any], Any], key: str, path: str, chunk: Any) -> Any:
    return _call(fn, key, lambda: Path(path).read_bytes(), chunk)


def _shared_pickle(data: bytes) -> bytes:
    return data


def _dask_task(fn: Callable[[Any, Any], Any], key: str, data: bytes, chunk: Any) -> Any:
    return _call(fn, key, lambda: data, chunk)


def _call(fn: Callable[[Any, Any], Any], key: str, read: Callable[[], bytes], chunk: Any) -> Any:
    """``fn(shared, chunk)`` with ``shared`` from this worker's cache (unpickled from ``read()``
    the first time); an exception travels back packed, so that it arrives as itself."""
    global _SHARED_LOADS
    try:
        with _SHARED_LOCK:
            if key in _SHARED:
                _SHARED.move_to_end(key)
            else:
                _SHARED[key] = pickle.loads(read())
                _SHARED_LOADS += 1
                while len(_SHARED) > SHARED_CACHE:
                    _SHARED.popitem(last=False)
            shared = _SHARED[key]
        return fn(shared, chunk)
    except Exception as e:
        raise _RemoteFailure.of(e) from None


class _RemoteFailure(Exception):
    """An exception of ``fn`` on its way back from a worker.

    Pickling an exception calls its class with ``args``, which fails for classes whose
    ``__init__`` takes other arguments (pdpso's errors build their message from several), and a
    result that cannot be unpickled breaks a process pool. So the worker sends the exception's
    pickle when it round-trips, else its class, ``args`` and attributes to set without
    ``__init__``, checked to give the same message; else only its name and message.
    """

    def __init__(self, packed: bytes | None, kind: str, message: str, trace: str) -> None:
        super().__init__(f"{kind}: {message}")  # what a worker's log shows
        self.packed, self.kind, self.message, self.trace = packed, kind, message, trace

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.packed, self.kind, self.message, self.trace))

    @classmethod
    def of(cls, e: BaseException) -> _RemoteFailure:
        kind = f"{type(e).__module__}.{type(e).__qualname__}"
        trace = "".join(traceback.format_exception(e))
        packed = None
        for pack in (_pack_pickle, _pack_state):
            try:
                data = pack(e)
                back = _unpack(data)
                if type(back) is type(e) and str(back) == str(e):
                    packed = data
                    break
            except Exception:  # this packing does not fit; try the next one
                continue
        return cls(packed, kind, str(e), trace)

    def rebuild(self) -> BaseException | None:
        """The original exception, or None when it could not be packed."""
        if self.packed is None:
            return None
        try:
            return _unpack(self.packed)
        except Exception:  # the class is not importable here: report by name
            return None


def _pack_pickle(e: BaseException) -> bytes:
    return pickle.dumps(("pickle", pickle.dumps(e)))


def _pack_state(e: BaseException) -> bytes:
    state = {k: v for k, v in vars(e).items() if _pickles(v)}
    return pickle.dumps(("state", pickle.dumps((type(e), e.args, state))))


def _pickles(value: Any) -> bool:
    try:
        pickle.dumps(value)
    except Exception:  # whatever stops it, this attribute stays behind
        return False
    return True


def _unpack(packed: bytes) -> BaseException:
    how, data = pickle.loads(packed)
    if how == "pickle":
        return pickle.loads(data)
    kind, args, state = pickle.loads(data)
    exc = kind.__new__(kind)
    exc.args = args
    exc.__dict__.update(state)
    return exc


# ---------------------------------------------------------------------- diagnostics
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
    return _ProbeReport(task.value, os.getpid(), id(shared), _SHARED_LOADS, threads)


def _simulate_chunk(experiment: Any, gains: Any) -> Any:
    """A chunk function for tests and diagnostics: ``sq_error`` (B, n) of computed-torque runs of
    ``experiment`` with gains (B, 2 n): Kp then Kd per joint."""
    from pdpso.sim.controllers import ComputedTorque
    from pdpso.sim.simulator import simulate

    n = experiment.n
    res = simulate(experiment, ComputedTorque(gains[:, :n], gains[:, n:]), record=False)
    return res.sq_error
