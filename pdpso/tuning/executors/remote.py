"""What travels between the parent and its workers: the shared object, once per worker, and the
exceptions of ``fn``, which arrive as themselves.

``fn`` travels by reference (a module-level function of pdpso, imported by the worker),
``shared`` once per worker process for each distinct object (its pickle's SHA-256 names it; a
worker keeps the last :data:`~pdpso.tuning.executors.base.SHARED_CACHE` it unpickled), and the
chunks (small arrays of gains) with each task. Arms pickle as their URDF text and the steps that
made them from it (:mod:`pdpso.model.pickling`), so a worker rebuilds each arm once, not per
chunk, and needs no file of the parent's machine. An exception raised by ``fn`` on a worker is
raised in the parent as itself (same type, message and attributes, with the worker's traceback
as a note).
"""

from __future__ import annotations

import hashlib
import pickle
import threading
import traceback
from collections import OrderedDict
from collections.abc import Callable, Iterator
from typing import Any

from pdpso.exceptions import ConfigError
from pdpso.tuning.executors.base import SHARED_CACHE, ExecutorError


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


# ---------------------------------------------------------------------- the workers' side
_SHARED: OrderedDict[str, Any] = OrderedDict()  # key -> unpickled shared object, most recent last
_SHARED_LOCK = threading.Lock()  # a Dask worker runs tasks in threads
_SHARED_LOADS = 0  # shared objects this process has unpickled (the probe reports it)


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
