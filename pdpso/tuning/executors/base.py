"""The executor interface and its errors: what every place that runs chunks promises.

An :class:`Executor` returns ``[fn(shared, chunk) for chunk in chunks]`` in order, wherever it
runs them; results never depend on which one ran them. A worker that dies, or work that is
lost, is an :class:`ExecutorError` naming the chunks, never a missing or silently wrong result.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

from pdpso.exceptions import ConfigError, PdpsoError

#: how many distinct ``shared`` objects a worker keeps unpickled (and the parent keeps sent)
SHARED_CACHE = 4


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
