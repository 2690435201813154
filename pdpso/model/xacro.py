"""xacro: a URDF written with macros, expanded into the URDF that the arm is loaded from.

Most vendor arm descriptions (Universal Robots, Kinova, Franka) ship as xacro: XML with
``<xacro:macro>``, ``<xacro:property>``, ``${L/2}`` expressions, ``<xacro:include>`` and
``<xacro:arg>``, which the ``xacro`` package expands without ROS. :func:`is_xacro` says whether
a file is one, :func:`expand_xacro` expands it (``$(find pkg)`` is the folder ``pkg`` in the
first of the arm's package folders that has one, as for a ``package://pkg`` mesh URI; ROS is
not asked), and :func:`unexpanded_hint` names what in a file loaded as plain URDF looks like
xacro. The expanded text is what the arm records (:meth:`pdpso.Arm.describe`).

The ``xacro`` package keeps its state in module globals: an expansion holds a lock, and what it
sets there (the ``find`` resolver, the arguments, the verbosity) is restored when it ends. It
prints its warnings: ``sys.stderr`` is redirected while it runs, and they come as one warning.
"""

from __future__ import annotations

import contextlib
import io
import re
import threading
import warnings
import xml.parsers.expat
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lxml import etree

from pdpso.checks import caller_level
from pdpso.exceptions import ConfigError, URDFError

#: how a xacro argument is given on the command line and in hints
ARG_OPTION = "--xacro-arg NAME=VALUE"

#: the namespace of xacro's elements
XACRO_NAMESPACE = "http://www.ros.org/wiki/xacro"

_LOCK = threading.Lock()
# What in a file read as plain URDF shows it is xacro: a xacro element, ${...} or $(...).
_XACRO_SIGN = re.compile(r"<xacro:[\w.-]+|\$\{[^}]*\}|\$\([^)]*\)")


@dataclass(frozen=True)
class Expansion:
    """A xacro file as an arm was loaded from it: the arguments given, name → text, and the URDF
    text they expanded to."""

    args: dict[str, str]
    text: str


def xacro_arguments(args: Mapping[str, Any] | None) -> dict[str, str] | None:
    """The ``xacro_args`` of :meth:`pdpso.Arm.from_urdf` as xacro takes them, name → text
    (numbers as Python writes them, booleans as ``true``/``false``); None stays None."""
    if args is None:
        return None
    if not isinstance(args, Mapping):
        raise ConfigError("xacro_args", "a mapping argument name → value", args)
    found = {}
    for name, value in args.items():
        if not isinstance(name, str) or not name:
            raise ConfigError("xacro_args", "argument names that are non-empty strings", name)
        if isinstance(value, bool):
            found[name] = "true" if value else "false"
        elif isinstance(value, int | float | str):
            found[name] = str(value)
        else:
            raise ConfigError(f"xacro_args[{name!r}]", "a string, number or bool", value)
    return found


def is_xacro(path: Path) -> bool:
    """Whether a file is xacro: its name ends in ``.xacro``, or its root element declares the
    xacro namespace (``xmlns:xacro``) and it uses it (a xacro element, or ``${...}`` or
    ``$(...)`` in an attribute). A URDF that xacro wrote keeps the declaration and is not
    xacro (example-robot-data's UR arms); a file that is not XML is not either."""
    if path.name.endswith(".xacro"):
        return True
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True)
    try:
        root = etree.parse(str(path), parser).getroot()
    except (etree.XMLSyntaxError, OSError):
        return False
    spaces = [f"{{{uri}}}" for uri in root.nsmap.values() if uri.rstrip("/").endswith("xacro")]
    for element in root.iter() if spaces else ():
        if isinstance(element.tag, str) and element.tag.startswith(tuple(spaces)):
            return True
        if any("${" in v or "$(" in v for v in element.attrib.values()):
            return True
    return False


def expand_xacro(path: Path, args: Mapping[str, str], package_dirs: Sequence[str]) -> str:
    """The URDF text of a xacro file.

    Args:
        path: the xacro file.
        args: values of its ``<xacro:arg>`` arguments, name → text (:func:`xacro_arguments`).
        package_dirs: folders in which ``$(find pkg)`` looks for a folder ``pkg``, in order.

    Returns:
        The expanded XML, as ``xacro FILE`` prints it without its banner comment. What xacro
        warns about comes as one ``UserWarning`` naming the file.

    Raises:
        URDFError: the xacro package is missing, or xacro fails (an undefined macro, property or
            argument, a bad expression, a missing include or package); the message names the
            file, the include or macro where it failed, and xacro's message.
        ConfigError: an argument that the file neither declares nor reads; the message lists
            those it does.
    """
    try:
        import xacro
        from xacro import substitution_args
    except ImportError as e:
        problem = "is xacro, and the xacro package is not installed (pip install xacro)"
        raise URDFError(path, problem) from e
    if not path.is_file():
        raise URDFError(path, "no such file")
    table = _Arguments(args)
    missing: list[str] = []

    def find(package: str) -> str:
        for folder in package_dirs:
            if (Path(folder) / package).is_dir():
                return str((Path(folder) / package).resolve())  # xacro joins relative paths
        missing.append(package)
        raise LookupError(package)

    with _LOCK, _hooked(xacro, substitution_args, find) as err:
        try:
            xacro.init_stacks(str(path))
            doc = xacro.parse(None, str(path))
            xacro.process_doc(doc, mappings=table, verbosity=0)
        except (xacro.XacroException, xml.parsers.expat.ExpatError, ValueError, OSError) as e:
            if missing:
                problem = (
                    f"$(find {missing[-1]}): no folder {missing[-1]!r} in the package folders "
                    f"{list(package_dirs)} (package_dirs, --package-dir)"
                )
            else:
                problem = _message(e)
            raise URDFError(path, f"xacro: {problem}{_location(xacro, path)}") from e
        text = doc.toprettyxml(indent="  ")
    said = " ".join(err.getvalue().split())
    if said:
        warnings.warn(f"{path}: xacro: {said}", UserWarning, stacklevel=caller_level())
    unknown = [name for name in args if name not in table.seen]
    if unknown:
        known = ", ".join(sorted(table.seen)) or "none"
        expected = f"an argument of {path.name} (it has: {known})"
        raise ConfigError(f"xacro_args[{unknown[0]!r}]", expected, unknown[0])
    return text


def unexpanded_hint(path: Path) -> str | None:
    """For a file loaded as plain URDF that failed: what in it looks like xacro, and how to have
    it expanded; None when nothing does."""
    try:
        found = _XACRO_SIGN.search(path.read_text(errors="replace"))
    except OSError:
        return None
    if found is None:
        return None
    return (
        f"it looks like xacro ({found.group(0)}): a file is expanded as xacro when its name ends "
        f'in .xacro, its <robot> declares xmlns:xacro="{XACRO_NAMESPACE}" (which xacro\'s '
        f"elements need), or xacro_args are given ({ARG_OPTION})"
    )


class _Arguments(dict):
    """xacro's argument table: records the names the file declares (``<xacro:arg>`` asks
    ``name in table``) or reads (``$(arg name)``, ``xacro.arg(name)``)."""

    def __init__(self, given: Mapping[str, str]) -> None:
        super().__init__(given)
        self.seen: set[str] = set()

    def __contains__(self, key: object) -> bool:
        self.seen.add(str(key))
        return super().__contains__(key)

    def __getitem__(self, key: str) -> str:
        self.seen.add(key)
        return super().__getitem__(key)


@contextlib.contextmanager
def _hooked(xacro: Any, substitution_args: Any, find: Any) -> Iterator[io.StringIO]:
    """xacro with ``find`` as its ``$(find)`` and ``find()``, its messages (stderr) caught in
    the yielded buffer; its globals restored afterwards."""
    saved_find = substitution_args._eval_find
    saved_eval = substitution_args._eval_dict["find"]
    saved_verbosity, saved_includes = xacro.verbosity, list(xacro.all_includes)
    saved_stacks = xacro.filestack, xacro.macrostack
    substitution_args._eval_find = find
    substitution_args._eval_dict["find"] = find
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            yield err
    finally:
        substitution_args._eval_find = saved_find
        substitution_args._eval_dict["find"] = saved_eval
        xacro.verbosity = saved_verbosity
        xacro.all_includes[:] = saved_includes
        xacro.filestack, xacro.macrostack = saved_stacks
        xacro.substitution_args_context["arg"] = {}


def _message(e: Exception) -> str:
    """xacro's message on one line (without the repeated OS error of a missing include)."""
    inner = getattr(e, "exc", None)
    if isinstance(inner, OSError) and inner.filename:
        return f"cannot read {inner.filename}: {inner.strerror}"
    return " ".join(str(e).split())


def _location(xacro: Any, path: Path) -> str:
    """Where xacro was when it failed: the macros being expanded and the included file."""
    where = [f"in macro {m.body.getAttribute('name')!r}" for m in reversed(xacro.macrostack or [])]
    files = [f for f in (xacro.filestack or []) if f is not None]
    if files and Path(files[-1]) != path:
        where.append(f"in {files[-1]}")
    return f" ({', '.join(where)})" if where else ""
