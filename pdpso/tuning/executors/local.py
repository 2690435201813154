"""Executors that run chunks in this process: :class:`LocalExecutor`, a plain loop where
nothing is pickled, and an executor the caller owns, used as it is and left open."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from pdpso.tuning.executors.base import Executor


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
