"""The checkpoint file of a search: its format, its reading, and the problem it records.

A checkpoint is an NPZ archive of the optimiser's arrays with a JSON string (``meta``) inside and
no pickles, written atomically. Its metadata may describe the problem it was written for
(``minimize(problem=...)``) with a SHA-256 fingerprint; a resume under another problem is
refused naming the first field that differs. Every way a file can be unreadable — missing, a
folder, empty, truncated, corrupt, another format — is a one-line
:class:`~pdpso.exceptions.CheckpointError` naming it. What the arrays must hold is each
optimiser's business (:meth:`~pdpso.optimizers.base.Population.restore` reads them back); the
driver (:mod:`pdpso.optimizers.driver`) writes and checks the rest.
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pdpso.exceptions import CheckpointError, ConfigError
from pdpso.files import atomic_write

#: the checkpoint's format: its JSON metadata records the method, its settings, the problem and
#: the caller's user state (2: before it recorded a user state)
FORMAT = "pdpso.checkpoint/3"


# What a damaged or foreign file makes np.load / zipfile raise (found by overwriting bytes).
_UNREADABLE = (
    OSError,
    EOFError,
    ValueError,
    KeyError,
    RuntimeError,
    zipfile.BadZipFile,
    zlib.error,
    struct.error,
)


_MISSING = object()  # a field one of two compared problems does not have


def problem_fingerprint(problem: Mapping[str, Any]) -> str:
    """A short SHA-256 (16 hex digits) of a problem's canonical JSON (sorted keys, no spaces).

    Two problems with the same fingerprint are the same; a checkpoint stores it beside the
    problem so that runs can be matched quickly (a mismatch is still reported field by field).

    Args:
        problem: a JSON-ready mapping, as given to :func:`minimize`.
    """
    text = json.dumps(canonical_problem(problem), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def canonical_problem(problem: Any) -> dict[str, Any]:
    """The problem as it reads back from JSON (tuples become lists, keys strings)."""
    expected = "a JSON-ready mapping (dicts, lists, strings, numbers, booleans, None) or None"
    if not isinstance(problem, Mapping):
        raise ConfigError("problem", expected, problem)
    try:
        return json.loads(json.dumps(dict(problem)))
    except (TypeError, ValueError) as e:
        raise ConfigError("problem", expected, problem) from e


def read(path: Path) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    if not path.exists():
        raise CheckpointError(path, f"checkpoint {path} does not exist")
    if path.is_dir():
        raise CheckpointError(path, f"{path} is a folder, not a checkpoint file")
    if path.stat().st_size == 0:
        raise CheckpointError(path, f"checkpoint {path} is empty")
    try:
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                arrays = {k: data[k] for k in data.files}
    except _UNREADABLE as e:
        why = " ".join(f"{type(e).__name__}: {e}".split())
        raise CheckpointError(
            path, f"checkpoint {path} is damaged or not an NPZ archive ({clip(why)})"
        ) from e
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise CheckpointError(path, f"{path} holds a single array, not a checkpoint")
    if "meta" not in arrays:
        raise damaged(path, "it has no metadata ('meta')")
    try:
        meta = json.loads(arrays.pop("meta").item())
    except (TypeError, ValueError) as e:
        raise damaged(path, "its metadata is not JSON") from e
    if not isinstance(meta, dict):
        raise damaged(path, "its metadata is not a JSON object")
    if meta.get("format") is None:
        raise CheckpointError(path, f"{path} records no format: not a pdpso checkpoint")
    if meta["format"] != FORMAT:
        raise CheckpointError(
            path,
            f"checkpoint {path} was written in format {meta['format']!r}, by another pdpso; "
            f"this one reads {FORMAT!r}: start a new run",
        )
    return arrays, meta


def damaged(path: Path, what: str) -> CheckpointError:
    return CheckpointError(path, f"checkpoint {path} is damaged: {what}")


def refuse_difference(path: Path, what: str, saved: Any, given: Any) -> None:
    """Raise a CheckpointError naming the first field where ``saved`` and ``given`` differ."""
    found = _first_difference(saved, given, "")
    if found is None:
        return
    field, there, here = found
    raise CheckpointError(
        path,
        f"checkpoint {path} was written for {what}: "
        f"{field} is {_show(there)} there, {_show(here)} here",
        field=field,
        saved=None if there is _MISSING else there,
        given=None if here is _MISSING else here,
    )


def _first_difference(there: Any, here: Any, at: str) -> tuple[str, Any, Any] | None:
    """(dotted path, value there, value here) of the first difference of two JSON values."""
    if isinstance(there, dict) and isinstance(here, dict):
        for key in [*there, *(k for k in here if k not in there)]:
            where = f"{at}.{key}" if at else key
            if key not in there or key not in here:
                return where, there.get(key, _MISSING), here.get(key, _MISSING)
            found = _first_difference(there[key], here[key], where)
            if found is not None:
                return found
        return None
    if isinstance(there, list) and isinstance(here, list) and len(there) == len(here):
        for i, (a, b) in enumerate(zip(there, here, strict=True)):
            found = _first_difference(a, b, f"{at}[{i}]")
            if found is not None:
                return found
        return None
    return None if _same_leaf(there, here) else (at, there, here)


def _same_leaf(a: Any, b: Any) -> bool:
    if is_number(a) and is_number(b):
        return a == b or (math.isnan(a) and math.isnan(b))
    return type(a) is type(b) and a == b


def _show(value: Any) -> str:
    return "missing" if value is _MISSING else clip(repr(value))


def clip(text: str, limit: int = 80) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def to_json(value: Any) -> Any:
    """Bit-generator states hold ints (PCG64) or arrays (MT19937, Philox); make them JSON."""
    if isinstance(value, dict):
        return {k: to_json(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, np.integer):
        return int(value)
    return value


def from_json(value: Any) -> Any:
    if isinstance(value, dict):
        if "__ndarray__" in value:
            return np.array(value["__ndarray__"], dtype=value["dtype"])
        return {k: from_json(v) for k, v in value.items()}
    return value


def write(path: Path, arrays: Mapping[str, NDArray[Any]], meta: dict[str, Any]) -> None:
    """Write ``arrays`` and ``meta`` (JSON-ready; ``format`` is added) to ``path`` atomically."""
    text = json.dumps({"format": FORMAT, **meta})
    atomic_write(path, lambda fh: np.savez(fh, **arrays, meta=np.array(text)))


def check_problem(path: Path, meta: dict[str, Any], problem: dict[str, Any] | None) -> None:
    """Refuse a checkpoint written for another problem than ``problem`` (canonical, or None).

    Raises:
        CheckpointError: it records no problem while one is given, records one while none is
            given, its problem does not match its fingerprint, is of another ``"format"`` than
            the given one's, or the problems differ (naming the first field that does).
    """
    saved = meta.get("problem")
    if saved is None and problem is not None:
        raise CheckpointError(
            path,
            f"checkpoint {path} does not record the problem it was written for (minimize() "
            "without problem=), so it cannot be checked against this one; "
            "start a new run instead",
        )
    if saved is None:
        return
    fingerprint = meta.get("problem_fingerprint")
    if not isinstance(saved, dict) or fingerprint != problem_fingerprint(saved):
        raise damaged(path, "its problem does not match its fingerprint")
    if problem is not None and saved.get("format") != problem.get("format"):
        # a problem description that says its format is compared as a whole only within one
        raise CheckpointError(
            path,
            f"checkpoint {path} holds a problem of format {saved.get('format')!r}, written by "
            f"another pdpso; this one resumes {problem.get('format')!r}: start a new run",
        )
    if problem is None:
        raise CheckpointError(
            path,
            f"checkpoint {path} was written for a described problem (fingerprint "
            f"{fingerprint}); pass that problem (problem=) to resume it",
        )
    if fingerprint != problem_fingerprint(problem):
        refuse_difference(path, "another problem", saved, problem)
