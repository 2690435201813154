"""Files a user keeps: written atomically, checked before the work starts.

Every output pdpso writes (NPZ results and checkpoints, JSON summaries, PNG figures, HTML
animations, Markdown reports) goes through :func:`atomic_write`: the content is written to a
temporary file in the same folder, flushed to disk, and renamed over the target in one step, so a
crash or a SIGKILL leaves either the old file or the new one, never a truncated mix.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from pdpso.exceptions import ConfigError


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; on success it replaces ``path``.

    Args:
        path: the file to (re)place.
        mode: ``"wb"`` or ``"w"`` (text, UTF-8).

    Raises:
        ConfigError: the folder does not exist or cannot be written (naming ``path``).
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(str(path), "a file path, not a folder", "a folder")
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:
        raise ConfigError(str(path), "a path in a writable folder", e.strerror) from e
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write(path: str | Path, data: bytes | str | Callable[[IO], object]) -> Path:
    """Write ``data`` (bytes, text, or a function that writes to a binary file object) to
    ``path`` atomically; returns the path."""
    text = isinstance(data, str)
    with atomic_open(path, "w" if text else "wb") as fh:
        if callable(data):
            data(fh)
        else:
            fh.write(data)
    return Path(path)


def check_writable(folder: str | Path, what: str) -> Path:
    """Make ``folder`` (and its parents) and check that files can be created in it, before any
    work starts; ``what`` names the option in the error (e.g. ``"--out"``)."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError as e:
        raise ConfigError(what, "a folder", f"{folder} is a file") from e
    except OSError as e:
        raise ConfigError(what, "a folder that can be created", f"{folder} ({e.strerror})") from e
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise ConfigError(what, "a writable folder", f"{folder} ({e.strerror})") from e
    return folder
