"""Files a user keeps: written atomically, checked before the work starts.

Every output pdpso writes (NPZ results and checkpoints, JSON summaries, PNG figures, HTML
animations, Markdown reports) goes through :func:`atomic_write`: the content is written to a
temporary file in the same folder, flushed to disk, and renamed over the target in one step, so a
crash or a SIGKILL leaves either the old file or the new one, never a truncated mix.
"""

from __future__ import annotations

import contextlib
import fnmatch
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
    tmp = None  # known inside the try from the moment it exists, so an interrupt removes it
    try:
        try:
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        except OSError as e:
            raise ConfigError(str(path), "a path in a writable folder", e.strerror) from e
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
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


#: the files pdpso writes into a results folder (another run's, when found there)
RUN_FILES = (
    "summary.json",
    "interrupted.json",
    "result.npz",
    "gains.json",
    "overview.png",
    "cost.png",
    "report.md",
    "step.npz",
    "case1.npz",
    "case2.npz",
    "animation.html",
    "animation_*.html",
)
RUN_FIGURES = ("fig[0-9][0-9]_*.png",)


def run_files(folder: Path) -> list[Path]:
    """The files of a run in a results folder: :data:`RUN_FILES` and :data:`RUN_FIGURES` in
    ``figures/`` (not the temporary files of interrupted writes), sorted."""
    found = _matching(folder, RUN_FILES)
    if (folder / "figures").is_dir():
        found += _matching(folder / "figures", RUN_FIGURES)
    return found


def _matching(folder: Path, patterns: tuple[str, ...], temporary: bool = False) -> list[Path]:
    """Files of ``folder`` named by ``patterns`` (or, with ``temporary``, the temporary files
    :func:`~pdpso.files.atomic_write` leaves when killed while writing one: ``.NAME.*.tmp``)."""
    found = []
    for entry in sorted(folder.iterdir()):
        name = entry.name
        if temporary:
            if not (name.startswith(".") and name.endswith(".tmp")):
                continue
            name = name[1:].rpartition(".")[0].rpartition(".")[0]
        if any(fnmatch.fnmatchcase(name, p) for p in patterns) and not entry.is_dir():
            found.append(entry)
    return found


def results_folder(
    folder: str | Path, *, overwrite: bool = False, what: str = "out_dir"
) -> tuple[Path, list[Path]]:
    """Make ``folder``, check that it can be written, and find another run's files in it.

    A results folder holds one run: a folder holding another run's files (:func:`run_files`) is
    refused unless ``overwrite``; the caller removes them (:func:`clear_run`) once every other
    check has passed, so a refused run leaves the old one whole.

    Args:
        folder: the results folder.
        overwrite: accept a folder holding another run (its files are returned for removal).
        what: the argument or option named in errors.

    Returns:
        The folder and the other run's files in it (empty for a new or foreign folder).

    Raises:
        ConfigError: the folder cannot be made or written, or it holds another run's files and
            ``overwrite`` is False.
    """
    out = check_writable(folder, what)
    old = run_files(out)
    if old and not overwrite:
        shown = ", ".join(p.relative_to(out).as_posix() for p in old[:6])
        more = "" if len(old) <= 6 else f", ... ({len(old)} files)"
        option = "--overwrite" if what.startswith("--") else "overwrite=True"
        raise ConfigError(
            what,
            f"a new or empty folder, or {option} to replace the run in it",
            f"{out} holding {shown}{more}",
        )
    return out, old


def clear_run(out: Path, old: list[Path], what: str = "--overwrite") -> None:
    """Remove another run's files from ``out`` (``--overwrite``), and the temporary files of
    its interrupted writes; an emptied ``figures/`` goes too."""
    stale = [*old, *_matching(out, RUN_FILES, temporary=True)]
    figures = out / "figures"
    if figures.is_dir():
        stale += _matching(figures, RUN_FIGURES, temporary=True)
    for path in stale:
        try:
            path.unlink(missing_ok=True)
        except OSError as e:
            expected = "files that can be removed"
            raise ConfigError(what, expected, f"{path} ({e.strerror})") from e
    if figures.is_dir() and not any(figures.iterdir()):
        figures.rmdir()
