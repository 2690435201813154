"""Small input checks and conversions shared by the modules (no pdpso imports beyond errors)."""

from __future__ import annotations

import functools
import inspect
import math
import re
from collections.abc import Callable, Iterable, Mapping
from typing import Any, TypeVar, overload

import numpy as np

from pdpso.exceptions import ConfigError, ShapeError, UnknownOptionError

F = TypeVar("F", bound=Callable[..., Any])

_PI = re.compile(r"^\s*([-+]?[0-9.]*(?:[eE][-+]?[0-9]+)?)\s*\*?\s*pi\s*(?:/\s*([0-9.]+))?\s*$")


def positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0, or a :class:`ConfigError` naming ``name``."""
    x = real(name, value, "a finite number > 0")
    if x <= 0:
        raise ConfigError(name, "a finite number > 0", value)
    return x


def real(name: str, value: Any, expected: str = "a finite number") -> float:
    """``value`` as a finite float (not a bool, not a string), or a :class:`ConfigError`."""
    if isinstance(value, bool | str) or value is None:
        raise ConfigError(name, expected, value)
    try:
        x = float(value)
    except (TypeError, ValueError) as e:
        raise ConfigError(name, expected, value) from e
    if not math.isfinite(x):
        raise ConfigError(name, expected, value)
    return x


def integer(name: str, value: Any, minimum: int) -> int:
    """``value`` as an int >= ``minimum`` (a bool or a float with a fraction is refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer | float):
        raise ConfigError(name, f"an integer >= {minimum}", value)
    if isinstance(value, float) and not math.isfinite(value):  # int() would raise its own
        raise ConfigError(name, f"an integer >= {minimum}", value)
    if int(value) != value or value < minimum:
        raise ConfigError(name, f"an integer >= {minimum}", value)
    return int(value)


def flag(name: str, value: Any) -> bool:
    """A real boolean; ``"false"``, 0 or 1 are refused rather than guessed."""
    if not isinstance(value, bool | np.bool_):
        raise ConfigError(name, "true or false", value)
    return bool(value)


def choice(name: str, value: Any, choices: tuple[str, ...] | list[str]) -> str:
    """``value`` if it is one of ``choices``, else a :class:`ConfigError` listing them."""
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(name, " or ".join(repr(c) for c in choices), value)
    return value


def number(value: Any, where: str) -> float:
    """A float from a number or a string such as ``"5*pi"``, ``"-pi/2"`` or ``"0.3"``."""
    if isinstance(value, bool):
        raise ConfigError(where, "a number", value)
    if isinstance(value, int | float | np.integer | np.floating):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            m = _PI.match(value)
            if m:
                head, divisor = m.group(1), m.group(2)
                try:
                    factor = float(head) if head not in ("", "+", "-") else float(f"{head}1")
                    scale = float(divisor) if divisor else 1.0
                except ValueError:
                    raise ConfigError(where, "a number (or a string like '5*pi')", value) from None
                if scale != 0:
                    return factor * math.pi / scale
    raise ConfigError(where, "a number (or a string like '5*pi')", value)


def pose(name: str, value: Any, n: int) -> np.ndarray:
    """A copy of ``value`` as n finite joint positions [rad or m], shape (n,)."""
    try:
        q = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError(name, f"{n} finite joint positions [rad or m]", value) from e
    if q.shape != (n,):
        raise ShapeError(name, f"{n} joint positions, shape ({n},)", q.shape)
    if not np.all(np.isfinite(q)):
        raise ConfigError(name, f"{n} finite joint positions [rad or m]", value)
    return q


def numbers(value: Any, where: str) -> float | list:
    """A number or a (nested) list of numbers, π strings allowed."""
    if isinstance(value, list | tuple | np.ndarray):
        return [numbers(v, f"{where}[{i}]") for i, v in enumerate(value)]
    return number(value, where)


def jsonable(value: Any) -> Any:
    """Nested dicts, lists, numpy arrays and scalars as plain JSON types; others as repr()."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float | int | str | bool) or value is None:
        return value
    return repr(value)


@overload
def strict_keywords(fn: F, /) -> F: ...


@overload
def strict_keywords(
    *, options: Iterable[str] | None = None, hints: Mapping[str, str] | None = None
) -> Callable[[F], F]: ...


def strict_keywords(
    fn: F | None = None,
    /,
    *,
    options: Iterable[str] | None = None,
    hints: Mapping[str, str] | None = None,
) -> Any:
    """Make ``fn`` (a function, a method or a class) reject unknown keyword arguments with the
    library's :class:`~pdpso.exceptions.UnknownOptionError`, which lists the keywords it takes.

    Python would raise a bare ``TypeError``, and only after binding the arguments (so a missing
    positional argument would be reported first); this checks the keywords before anything else
    and names the function and the options that exist. Used as ``@strict_keywords`` or, for a
    function that takes ``**options`` on purpose, ``@strict_keywords(options=names)``.

    For a method the ``self`` (or ``cls``) parameter is not a keyword; for a classmethod, apply
    it below ``@classmethod``::

        @classmethod
        @strict_keywords
        def from_file(cls, path): ...

    Args:
        fn: the function or class (with ``__init__``'s keywords) to check.
        options: the names that ``fn``'s ``**kwargs`` accepts, besides its named parameters.
            Without it a function with ``**kwargs`` is taken to check its own keywords and is
            returned as it is.
        hints: for names the function does not take but a user may try, where each belongs
            instead (``{"bounds": "a field of pdpso.SearchSpace: ..."}``); the error says so.

    Returns:
        ``fn`` wrapped (a function) or ``fn`` itself with a checking ``__init__`` (a class); with
        only ``options``, the decorator.
    """
    extra = None if options is None else tuple(options)
    if fn is None:
        if options is None and hints is None:
            raise TypeError("strict_keywords() needs a function or class, options= or hints=")
        return lambda f: _strict(f, extra, dict(hints or {}))
    return _strict(fn, extra, dict(hints or {}))


def _strict(fn: F, options: tuple[str, ...] | None, hints: dict[str, str]) -> F:
    if isinstance(fn, classmethod | staticmethod):
        raise TypeError("apply @strict_keywords below @classmethod/@staticmethod, not above it")
    target = fn.__init__ if isinstance(fn, type) else fn  # type: ignore[misc]
    params = list(inspect.signature(target).parameters.values())
    if (
        params
        and params[0].name in ("self", "cls")
        and params[0].kind is not params[0].KEYWORD_ONLY
    ):
        params = params[1:]  # the instance or class a method is bound to is no keyword
    if options is None and any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return fn
    named = [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    known = tuple(dict.fromkeys([*named, *(options or ())]))
    label = fn.__qualname__

    def check(kwargs: dict[str, Any]) -> None:
        for key in kwargs:
            if key not in known:
                raise UnknownOptionError(label, key, known, hints.get(key))

    if isinstance(fn, type):
        original = fn.__init__  # type: ignore[misc]

        @functools.wraps(original)
        def init(self, *args, **kwargs):
            check(kwargs)
            original(self, *args, **kwargs)

        fn.__init__ = init  # type: ignore[misc]
        return fn

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        check(kwargs)
        return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
