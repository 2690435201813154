"""Meta-test in the style of python-control's ``docstrings_test.py``: every public callable
documents each of its parameters in the Google-style ``Args:`` section of its docstring.

A parameter is documented by an entry line ``name: ...`` (or ``name, other: ...`` for several) at
the section's first indentation; continuation lines are indented further. A class may document
its constructor's parameters in its own docstring's ``Args:`` or ``Attributes:`` (dataclasses) or
in ``__init__``'s ``Args:``. ``self``, ``cls``, ``*args`` and ``**kwargs`` need no entry. The
callables are those of :mod:`test_kwargs` (the ``__all__`` lists and the listed methods).
"""

from __future__ import annotations

import inspect
import re
from typing import Any

import pytest
from test_kwargs import CALLABLES, LEAD

_HEADER = re.compile(r"^(\s*)(\w+):\s*$")
_ENTRY = re.compile(r"^\s*(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?:\([^)]*\))?:(?:\s|$)")

# parameters left undocumented in files owned by someone else: dotted name -> missing names
XFAIL: dict[str, tuple[str, ...]] = {}


def documented(doc: str | None, sections: tuple[str, ...] = ("Args",)) -> set[str]:
    """The names that the given Google-style sections of ``doc`` have entries for."""
    lines = inspect.cleandoc(doc or "").splitlines()
    names: set[str] = set()
    for i, line in enumerate(lines):
        header = _HEADER.match(line)
        if not header or header.group(2) not in sections:
            continue
        indent, entry_indent = len(header.group(1)), None
        for body in lines[i + 1 :]:
            if not body.strip():
                continue
            depth = len(body) - len(body.lstrip())
            if depth <= indent:
                break  # the next section
            entry_indent = depth if entry_indent is None else entry_indent
            entry = _ENTRY.match(body) if depth == entry_indent else None
            if entry:
                names.update(n.strip().lstrip("*") for n in entry.group(1).split(","))
    return names


def target(name: str) -> tuple[Any, list[str]]:
    """The callable (function, class or method) and the docstrings that may document it."""
    obj, method = CALLABLES[name]
    if method is not None:
        fn = getattr(obj, method)
        return fn, [fn.__doc__ or ""]
    if isinstance(obj, type):
        init = obj.__dict__.get("__init__")
        return obj, [obj.__doc__ or "", "" if init is None else init.__doc__ or ""]
    return obj, [obj.__doc__ or ""]


def parameters(fn: Any) -> list[inspect.Parameter]:
    params = list(inspect.signature(fn).parameters.values())
    if params and params[0].name in ("self", "cls"):
        params = params[1:]
    return params


def cases() -> list[Any]:
    def marks(name: str) -> Any:
        if name not in XFAIL:
            return ()
        return pytest.mark.xfail(strict=True, reason=f"{LEAD}: {', '.join(XFAIL[name])}")

    return [pytest.param(name, id=name, marks=marks(name)) for name in sorted(CALLABLES)]


def test_parser_reads_google_sections():
    doc = """Summary.

    Args:
        a: first [m], (n,).
        b, c: two at once,
            continued: not an entry.
        *args: positional.
        **options: keywords.

    Returns:
        x: not a parameter.
    """
    assert documented(doc) == {"a", "b", "c", "args", "options"}
    assert documented("Gains.\n\n    Attributes:\n        kp: [1/s²].", ("Attributes",)) == {"kp"}
    assert documented("No sections here.") == set()


@pytest.mark.parametrize("name", cases())
def test_every_parameter_is_documented(name: str):
    fn, docs = target(name)
    sections = ("Args", "Attributes") if isinstance(fn, type) else ("Args",)
    have = set().union(*(documented(doc, sections) for doc in docs))
    named = [p.name for p in parameters(fn) if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    missing = [p for p in named if p not in have]
    assert not missing, f"{name}: parameters missing from its docstring's Args: {missing}"


@pytest.mark.parametrize("name", sorted(CALLABLES))
def test_no_entry_for_a_parameter_that_does_not_exist(name: str):
    """An ``Args:`` entry names a real parameter (a renamed one leaves a stale entry behind)."""
    fn, docs = target(name)
    have = set().union(*(documented(doc) for doc in docs))
    stale = have - {p.name for p in parameters(fn)}
    assert not stale, f"{name}: Args: documents {sorted(stale)}, which it does not take"
