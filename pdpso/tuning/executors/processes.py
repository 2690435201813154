"""Worker processes on this machine: :class:`ProcessExecutor`.

A pool of worker processes, started by the first :meth:`~Executor.map` and reused by the next
ones until the ``with`` block ends. Workers are *spawned*: a fresh interpreter, not a fork of
this one (a fork copies whatever locks this process's OpenMP, BLAS or other threads hold, and
can deadlock), and not a forkserver's fork (that server is one per program, shared with other
code, and keeps the environment and preloaded modules of whoever started it first). They start
with :data:`THREAD_LIMITS` at 1 in their environment, so the libraries read it as they load
(Pinocchio's OpenMP threads spin-wait; the cores belong to the processes), and ignore Ctrl-C,
which the parent handles by stopping them. The shared object's pickle goes through a temporary
file that each worker reads once. Spawned workers import the main script as a module: a script
that uses them must guard its work with ``if __name__ == "__main__":``.

No worker outlives the parent, whatever signal ends it: on Linux the kernel signals the workers
as the parent dies (``prctl(PR_SET_PDEATHSIG)``), and everywhere a thread of each worker checks
every :data:`_WATCH_PERIOD` seconds that its parent is alive; an orphaned worker removes the
temporary folder and exits (and with the workers, multiprocessing's resource tracker, which lives
as long as a process holds its pipe). The folder is named after the parent's PID and host, so
that one left by a run that nothing could clean up (all its processes killed at once) is removed
by the next executor that makes one.
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import multiprocessing
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from multiprocessing.context import SpawnContext, SpawnProcess
from pathlib import Path
from typing import Any

from pdpso.checks import strict_keywords
from pdpso.tuning.executors.base import (
    SHARED_CACHE,
    Executor,
    ExecutorError,
    _worker_count,
)
from pdpso.tuning.executors.remote import _call, _gather, _original, _pickled

#: (Dask's nanny sets the same three by default)
THREAD_LIMITS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


#: seconds a terminated worker process gets to exit before it is killed
_TERMINATE_GRACE = 5.0

#: the start of the temporary folders' names, ``pdpso-shared-<pid>@<host>-<random>``
_FOLDER_PREFIX = "pdpso-shared-"

#: seconds between a worker's checks that its parent is alive
_WATCH_PERIOD = 0.5

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>

#: the exit status of a worker that found its parent dead
_ORPHANED = 3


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
                    self._workers,
                    mp_context=_WorkerContext(),
                    initializer=_init_worker,
                    initargs=(os.getpid(), str(path.parent)),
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
            self._folder = _new_folder()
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
                manager = pool._executor_manager_thread
                # The pending chunks leave the pool's books before their workers die: the pool's
                # thread fails every future it holds when a worker dies, and one cancelled by
                # map (pending, not yet sent) would make it raise InvalidStateError instead.
                # This wakes that thread, which drops them before it looks at the workers.
                pool.shutdown(wait=False, cancel_futures=True)
                processes = list(self._processes.values())
                for p in processes:
                    p.terminate()
                for p in processes:
                    p.join(_TERMINATE_GRACE)
                    if p.is_alive():
                        p.kill()
                        p.join()
                if manager is not None:
                    manager.join()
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


def _cancel_all(futures: list[cf.Future]) -> None:
    for f in futures:
        f.cancel()


class _WorkerProcess(SpawnProcess):
    """A spawned process whose libraries start with one thread each (:data:`THREAD_LIMITS`).

    Set in the environment the child starts with: OpenMP reads it when the library loads, which
    is before any code of ours runs there (unpickling the worker's function imports pdpso).

    Attributes:
        started_by_main_thread: whether the parent's main thread started it (Linux's
            parent-death signal comes when the thread that started a process ends).
    """

    started_by_main_thread = False

    @staticmethod
    def _Popen(process_obj: Any) -> Any:
        # travels to the child with the process object
        process_obj.started_by_main_thread = threading.current_thread() is threading.main_thread()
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


def _new_folder() -> Path:
    """A new temporary folder for this process's pickles; first the folders left by dead
    processes of this host are removed."""
    host = socket.gethostname()
    for old in Path(tempfile.gettempdir()).glob(f"{_FOLDER_PREFIX}*@*"):
        pid, _, rest = old.name.removeprefix(_FOLDER_PREFIX).partition("@")
        if rest.rpartition("-")[0] == host and pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(old, ignore_errors=True)
    return Path(tempfile.mkdtemp(prefix=f"{_FOLDER_PREFIX}{os.getpid()}@{host}-"))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process: alive
        return True
    return True


def _init_worker(parent: int, folder: str) -> None:
    """Set a worker up: Ctrl-C ignored, and its end when ``parent`` (a PID) dies.

    Args:
        parent: the PID of the process that owns the pool.
        folder: the pool's temporary folder, which an orphaned worker removes.
    """
    # Ctrl-C reaches the whole process group; the parent handles it and stops the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def if_orphaned(*_: Any) -> None:
        if os.getppid() != parent:  # the parent died and this process was handed to another
            shutil.rmtree(folder, ignore_errors=True)
            os._exit(_ORPHANED)

    started_by_main_thread = getattr(
        multiprocessing.current_process(), "started_by_main_thread", False
    )
    if sys.platform == "linux" and started_by_main_thread:
        # SIGUSR1, not SIGTERM: the pool stops its workers with SIGTERM, which keeps its default
        signal.signal(signal.SIGUSR1, if_orphaned)
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGUSR1)
    if_orphaned()  # the parent died before the signal was asked for
    threading.Thread(target=_watch, args=(if_orphaned,), name="pdpso-parent", daemon=True).start()


def _watch(if_orphaned: Callable[[], None]) -> None:
    while True:
        if_orphaned()
        time.sleep(_WATCH_PERIOD)


def _process_task(fn: Callable[[Any, Any], Any], key: str, path: str, chunk: Any) -> Any:
    return _call(fn, key, lambda: Path(path).read_bytes(), chunk)
