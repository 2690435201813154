"""Exceptions raised by pdpso.

Every error derives from :class:`PdpsoError`; each subclass also derives from the built-in
exception it resembles, so ``except ValueError`` keeps working for callers that expect it.
"""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pdpso.optimizers import SearchResult


#: how many known names an unknown-name message lists: more than the options of any pdpso
#: function or value object (so all of them), the first ones of a large robot's frames
SHOWN_NAMES = 60


class PdpsoError(Exception):
    """Root of all pdpso errors."""


class ConfigError(PdpsoError, ValueError):
    """An argument, option or configuration field has a wrong value.

    Attributes:
        name: name of the argument or field.
        expected: what was expected, in words.
        got: what was given.
    """

    def __init__(self, name: str, expected: str, got: Any) -> None:
        self.name = name
        self.expected = expected
        self.got = got
        super().__init__(f"{name}: expected {expected}, got {_short(got)}")

    def __reduce__(self) -> tuple[Any, ...]:
        # rebuilt from its data, as raised in a worker process: pickle would call the class with
        # the message alone, which is not its constructor's signature
        return (_restore, (type(self), self.args, self.__dict__))


def _restore(cls: type[ConfigError], args: tuple[Any, ...], state: dict[str, Any]) -> ConfigError:
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(state)
    return error


class OutputError(PdpsoError, OSError):
    """A file could not be written, moved or removed: a full disk, a quota, an I/O error.

    An ``OSError`` (with its ``errno``, ``strerror`` and ``filename``) whose one-line message
    names the file and says what the system said; nothing earlier was replaced by a half file.

    Attributes:
        path: the file.
    """

    def __init__(self, path: str | os.PathLike[str], error: OSError) -> None:
        super().__init__(error.errno, error.strerror or str(error), str(path))
        self.path = Path(path)

    def __str__(self) -> str:
        code = "" if self.errno is None else f" [{errno.errorcode.get(self.errno, self.errno)}]"
        return f"{self.path}: cannot be written: {self.strerror}{code}"

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild_output_error, (self.path, self.errno, self.strerror))


def _rebuild_output_error(path: Path, code: int | None, text: str) -> OutputError:
    return OutputError(path, OSError(code, text))


class ShapeError(ConfigError):
    """An array argument has the wrong shape."""


class MemoryCapError(ConfigError, MemoryError):
    """A setting would make a run allocate more memory than its cap (see :mod:`pdpso.memory`).
    A :class:`ConfigError` whose message names the setting, the cap and the memory needed, in
    full (``got`` is that text, not a value's repr)."""

    def __init__(self, name: str, expected: str, got: str) -> None:
        super().__init__(name, expected, got)
        self.args = (f"{name}: expected {expected}, got {got}",)


class URDFError(PdpsoError, ValueError):
    """A URDF file is missing, malformed or cannot be loaded.

    Attributes:
        path: the file.
        problem: what is wrong with it.
    """

    def __init__(self, path: Any, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}")


class UnknownNameError(PdpsoError, KeyError):
    """A robot, joint, frame or option name does not exist; the message lists those that do."""

    def __init__(self, kind: str, name: str, known: list[str] | tuple[str, ...]) -> None:
        self.kind = kind
        self.name = name
        self.known = list(known)
        super().__init__(kind, name)

    def __str__(self) -> str:
        shown = ", ".join(repr(k) for k in self.known[:SHOWN_NAMES])
        more = "" if len(self.known) <= SHOWN_NAMES else f", ... ({len(self.known)} in all)"
        return f"unknown {self.kind} {self.name!r}; known: {shown or 'none'}{more}"


class UnknownOptionError(UnknownNameError, TypeError):
    """A function or class was given a keyword argument it does not take.

    Attributes:
        hint: where the option belongs instead (e.g. a field of a value object), or None.
    """

    def __init__(
        self,
        function: str,
        name: str,
        known: list[str] | tuple[str, ...],
        hint: str | None = None,
    ) -> None:
        self.hint = hint
        super().__init__(f"option of {function}()", name, known)

    def __str__(self) -> str:
        text = super().__str__()
        return text if self.hint is None else f"{text}; {self.hint}"


class ZieglerNicholsError(PdpsoError, RuntimeError):
    """The Ziegler–Nichols ultimate-gain experiment has no ultimate gain for this loop."""


class PdpsoWarning(UserWarning):
    """Root of pdpso's warnings: the call went on, and here is what the caller should know."""


class URDFWarning(PdpsoWarning):
    """A URDF loads, though not exactly as written: an inertia no body has (loaded as it is or
    balanced), a ``<mimic>`` on a fixed joint (ignored), a floating base bolted in place."""


class TuningInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a tuning run; the best gains found so far come with it.

    A ``KeyboardInterrupt``, so code that does not know it still stops.

    Attributes:
        gains: the best gains so far, ``{"kp", "kd", "ki"}`` lists per joint (None when no
            iteration completed).
        cost: their cost (inf when none is finite).
        n_iterations: completed PSO iterations.
        checkpoint: the checkpoint file written on the way out, or None.
    """

    def __init__(self, gains, cost: float, n_iterations: int, checkpoint=None) -> None:
        self.gains, self.cost, self.n_iterations = gains, cost, n_iterations
        self.checkpoint = checkpoint
        super().__init__(f"interrupted after {n_iterations} iterations (best cost {cost:.6g})")


class SearchInterrupted(KeyboardInterrupt):
    """Ctrl-C (a ``KeyboardInterrupt``) stopped :func:`minimize`; the best so far comes with it.

    A ``KeyboardInterrupt``, so code that does not know it still stops.

    Attributes:
        result: the run up to its last completed iteration (stop reason ``"interrupted"``), or
            None when the initial swarm's evaluation did not complete.
        checkpoint: the checkpoint file written on the way out, or None (no checkpoint
            configured, nothing completed, or a second Ctrl-C stopped the write).
    """

    def __init__(self, result: SearchResult | None, checkpoint: Path | None = None) -> None:
        self.result, self.checkpoint = result, checkpoint
        if result is None:
            text = "interrupted before the first iteration completed"
        else:
            text = (
                f"interrupted after {result.n_iterations} iterations (best cost {result.cost:.6g})"
            )
        super().__init__(text)


class CheckpointError(ConfigError):
    """A checkpoint cannot be resumed: missing, a folder, damaged, of an unknown format, or
    written for another problem. A :class:`~pdpso.ConfigError` whose one-line message names the
    argument and the file.

    Attributes:
        name: the argument, ``"resume"``.
        path: the checkpoint file.
        reason: what is wrong, in words (the message after ``name``).
        field: for a checkpoint of another problem, the dotted path of the first field that
            differs (e.g. ``experiment.simulation.t_final``); else None.
        saved: that field's value in the checkpoint (None when ``field`` is None).
        given: that field's value in this run (None when ``field`` is None).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        reason: str,
        *,
        field: str | None = None,
        saved: Any = None,
        given: Any = None,
    ) -> None:
        super().__init__("resume", "a checkpoint of this run", str(path))
        self.path, self.reason = Path(path), reason
        self.field, self.saved, self.given = field, saved, given
        self.args = (f"{self.name}: {reason}",)

    def __reduce__(self) -> tuple[Any, ...]:
        kwargs = {"field": self.field, "saved": self.saved, "given": self.given}
        return (_rebuild_checkpoint_error, (self.path, self.reason, kwargs))


def _rebuild_checkpoint_error(path: Path, reason: str, kwargs: dict[str, Any]) -> CheckpointError:
    return CheckpointError(path, reason, **kwargs)


#: how long a value's text (an array, a list) may be in a message before it is cut
SHOWN_VALUE = 120
#: how long a text (a message of another error, a name) may be; its paths are shortened first
SHOWN_TEXT = 2000
#: a path in a text: a run of at least three "/name" parts
_PATH = re.compile(r"(?:[A-Za-z]:)?(?:/[^/\s'\"():,;]+){3,}/?")


def short_paths(text: str, keep: int = 2) -> str:
    """``text`` with each long path cut to its last ``keep`` parts (``.../folder/arm.urdf``):
    a message under a deep folder keeps its point, the file name stays."""

    def cut(match: re.Match[str]) -> str:
        path = match.group(0)
        parts = path.rstrip("/").split("/")
        return path if len(parts) <= keep + 2 else ".../" + "/".join(parts[-keep:])

    return _PATH.sub(cut, text)


def _short(value: Any) -> str:
    """A value for a message, cut after :data:`SHOWN_VALUE` characters; a longer text keeps its
    whole point instead: its paths are shortened, not the problem."""
    text, limit = repr(value), SHOWN_VALUE
    if isinstance(value, str | os.PathLike) and len(text) > limit:
        text, limit = repr(short_paths(str(value))), SHOWN_TEXT
    return text if len(text) <= limit else text[: limit - 3] + "..."
