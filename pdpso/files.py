"""Files a user keeps: written atomically, a run committed whole, checked before the work.

Every output pdpso writes (NPZ results and checkpoints, JSON summaries, PNG figures, HTML
animations, Markdown reports) goes through :func:`atomic_write`: the content is written to a
temporary file in the same folder, flushed to disk, and renamed over the target in one step, so a
crash or a SIGKILL leaves either the old file or the new one, never a truncated mix. An error
while writing (a full disk) is an :class:`~pdpso.exceptions.OutputError` naming the file.

A run that writes a results folder does so through :func:`staged_run`: one run per folder at a
time (a lock file, :data:`LOCK_NAME`), its files written into a staging folder inside it and moved
into place only when the run has finished (:func:`staged_run` states the guarantee).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import fnmatch
import json
import os
import shutil
import signal
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from pdpso.exceptions import ConfigError, OutputError


def umask() -> int:
    """The process's file mode creation mask, read without changing it (Linux reports it in
    ``/proc/self/status``; elsewhere it is set and restored at once)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; on success it replaces ``path``.

    Args:
        path: the file to (re)place.
        mode: ``"wb"`` or ``"w"`` (text, UTF-8).

    Raises:
        ConfigError: the folder does not exist or cannot be written (naming ``path``).
        OutputError: writing, flushing or renaming failed (a full disk; naming ``path``).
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
        os.fchmod(fd, 0o666 & ~umask())  # mkstemp's 0600 is for the name, not the file kept
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        if tmp is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        if isinstance(e, OSError) and not isinstance(e, OutputError):
            raise OutputError(path, e) from e  # a full disk, an I/O error: one line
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
    "joint_impedance.json",
    "ros2_control.yaml",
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
    refused unless ``overwrite``; :func:`staged_run` replaces them when the new run has
    finished, so a refused, failed or interrupted run leaves the old one whole.

    Args:
        folder: the results folder.
        overwrite: accept a folder holding another run (its files are returned).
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


#: the lock file of a results folder in use: JSON naming the run that holds it
LOCK_NAME = ".pdpso.lock"
#: a run's staging folder inside its results folder is this and the run's process id
STAGING_PREFIX = ".pdpso-staging-"
#: in a staging folder: the moves of a commit under way, for the next run to finish
JOURNAL_NAME = ".pdpso-commit.json"
#: in a staging folder: where a commit puts the earlier run's files (removed at its end)
ASIDE = ".pdpso-earlier"


@dataclasses.dataclass
class Stage:
    """A run under way in a results folder (:func:`staged_run`).

    Attributes:
        out: the results folder.
        folder: where the run writes its files (inside ``out``, moved into it at the end).
        kept: where an unfinished run's partial output was kept (``out/interrupted-<time>/``
            or ``out/failed-<time>/``), or None (it finished, or wrote nothing).
    """

    out: Path
    folder: Path
    kept: Path | None = None


@contextlib.contextmanager
def staged_run(
    folder: str | Path, *, overwrite: bool = False, what: str = "--out", command: str = "run"
) -> Iterator[Stage]:
    """A run into the results folder ``folder``: locked, staged, committed whole at the end.

    Before the body runs, ``folder`` is made and checked writable, locked (:data:`LOCK_NAME`:
    a second run into it is refused, naming the first; a lock left by a dead process is
    taken over), a commit a killed run left half done is finished, and another run's files
    are refused unless ``overwrite`` (:func:`results_folder`). The body writes into
    ``stage.folder``. When it ends normally the files are committed, with Ctrl-C held back:
    the earlier run's files are moved aside (into the staging folder), then each new file is
    renamed into its place (``summary.json`` last), then the earlier files are deleted. Until
    the commit starts ``folder`` holds the earlier run unchanged; each rename is atomic; during
    the commit (a few renames) ``folder`` holds part of one run, never files of two. An error
    in the commit moves every file back; a process killed in it leaves a journal that the
    next run into ``folder`` completes before anything else. When the body raises, nothing in
    ``folder`` changes: the partial output moves to ``folder/interrupted-<time>/`` (Ctrl-C)
    or ``folder/failed-<time>/`` (``stage.kept``, and a note on the exception), or is removed
    if there is none. The lock goes on every exit.

    Args:
        folder: the results folder.
        overwrite: replace another run's files in it (at the commit, not before).
        what: the argument or option named in errors (``"--out"``).
        command: what is running, recorded in the lock file (``"tune"``).

    Raises:
        ConfigError: ``folder`` cannot be made or written, another run is writing into it, or
            it holds another run's files and ``overwrite`` is False.
        OutputError: a staging folder or a commit step failed (naming the file).
    """
    out = check_writable(folder, what)
    with _locked(out, what, command):
        for stale in sorted(out.glob(f"{STAGING_PREFIX}*")):
            _finish_or_drop(stale, out)
        results_folder(out, overwrite=overwrite, what=what)
        stage = Stage(out, out / f"{STAGING_PREFIX}{os.getpid()}")
        with _naming(stage.folder):
            stage.folder.mkdir()
        try:
            yield stage
            with _interrupts_held():
                _commit(stage.folder, out, overwrite, what)
        except BaseException as e:
            interrupted = isinstance(e, KeyboardInterrupt)
            if (stage.folder / JOURNAL_NAME).exists():  # a commit step failed: finish it later
                e.add_note(f"the next run into {out} completes the move of {stage.folder}")
            elif stage.folder.is_dir():
                stage.kept = _keep(stage.folder, out, "interrupted" if interrupted else "failed")
                if stage.kept is not None:
                    e.add_note(f"its partial output is in {stage.kept}")
                elif not interrupted:
                    e.add_note(f"{out} is unchanged")
            elif interrupted:  # held back until the commit was done
                e.add_note(f"the run had finished: its files are in {out}")
            raise


@contextlib.contextmanager
def _naming(path: Path) -> Iterator[None]:
    """An OSError in the block (a file-system step on ``path``) becomes an OutputError."""
    try:
        yield
    except OutputError:
        raise
    except OSError as e:
        raise OutputError(path, e) from e


@contextlib.contextmanager
def _locked(out: Path, what: str, command: str) -> Iterator[None]:
    """Hold ``out``'s lock file while the block runs: ``flock`` on a file that is still the one
    at the path (two starts cannot both win), with the owner's process, host, command and start
    time in it for the error another run gets."""
    path = out / LOCK_NAME
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise ConfigError(
                what, "a folder where a lock file can be made", f"{path} ({e.strerror})"
            ) from e
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = _owner(path)
            for _ in range(20):  # a run that has just won writes its name next
                if owner is not None:
                    break
                time.sleep(0.05)
                owner = _owner(path)
            if _dead(owner) and _same_file(fd, path):
                path.unlink(missing_ok=True)  # held by a dead run's orphaned children
                os.close(fd)
                continue
            os.close(fd)
            shown = "an unknown process" if owner is None else _described(owner)
            expected = "a folder no other pdpso run is writing into"
            raise ConfigError(what, expected, f"in use by {shown}: {out}") from None
        except OSError as e:  # a file system without locks
            os.close(fd)
            expected = "a folder on a file system with file locks"
            raise ConfigError(what, expected, f"{path} ({e.strerror})") from e
        if _same_file(fd, path):
            break
        os.close(fd)  # the holder removed it as we opened it: take the new one
    try:
        owner = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": command,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        with _naming(path):
            os.ftruncate(fd, 0)
            os.write(fd, json.dumps(owner).encode())
        yield
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        os.close(fd)


def _described(owner: dict) -> str:
    """A lock's owner in words: ``pdpso tune (pid 123 on host, since 2026-...)``."""
    where = f"pid {owner.get('pid')} on {owner.get('host')}, since {owner.get('started')}"
    return f"pdpso {owner.get('command')} ({where})"


def _owner(path: Path) -> dict | None:
    """The run named in a lock file (None when unreadable or not yet written)."""
    try:
        owner = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return owner if isinstance(owner, dict) else None


def _dead(owner: dict | None) -> bool:
    """Whether a lock's owner is a process of this host that is no longer running."""
    if owner is None or owner.get("host") != socket.gethostname():
        return False
    pid = owner.get("pid")
    if not isinstance(pid, int) or pid <= 0 or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # another user's process
        return False
    return False


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False


@contextlib.contextmanager
def _interrupts_held() -> Iterator[None]:
    """Hold Ctrl-C back while the block runs (in the main thread); raise it afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda *a: caught.append(a))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught and callable(previous):
        previous(*caught[0])


def _staged_files(staging: Path) -> list[str]:
    """The files a run wrote into its staging folder, relative to it, ``summary.json`` last."""
    names = [
        p.relative_to(staging).as_posix()
        for p in staging.rglob("*")
        if p.is_file() and p.name != JOURNAL_NAME and p.relative_to(staging).parts[0] != ASIDE
    ]
    return sorted(names, key=lambda n: (n == "summary.json", n))


def _commit(staging: Path, out: Path, overwrite: bool, what: str) -> None:
    """Move a finished run's files from ``staging`` into ``out`` (see :func:`staged_run`): the
    earlier run's files aside into the staging folder, then the new ones in; on an error
    every file goes back where it was."""
    new = _staged_files(staging)
    # again: something that does not lock may have written meanwhile
    _, old = results_folder(out, overwrite=overwrite, what=what)
    old += _matching(out, RUN_FILES, temporary=True)
    if (out / "figures").is_dir():
        old += _matching(out / "figures", RUN_FIGURES, temporary=True)
    journal = {"old": [p.relative_to(out).as_posix() for p in old], "new": new, "phase": "aside"}
    atomic_write(staging / JOURNAL_NAME, json.dumps(journal))
    try:
        _apply(staging, out, journal)
    except OutputError:
        with contextlib.suppress(OSError):  # else the journal stays, for the next run
            _roll_back(staging, out, journal)
        raise


def _apply(staging: Path, out: Path, journal: dict) -> None:
    """Carry out a commit's journal (again after a kill: every step can be repeated)."""
    if journal["phase"] == "aside":
        for name in journal["old"]:
            _move(out / name, staging / ASIDE / name, out / name)
        journal = {**journal, "phase": "in"}  # every file in ``out`` is now the new run's
        atomic_write(staging / JOURNAL_NAME, json.dumps(journal))
    for name in journal["new"]:
        _move(staging / name, out / name, out / name)
    figures = out / "figures"
    if figures.is_dir() and not any(figures.iterdir()):
        figures.rmdir()
    with _naming(staging):
        shutil.rmtree(staging)


def _roll_back(staging: Path, out: Path, journal: dict) -> None:
    """Undo a commit that failed: the new files back into ``staging``, the old ones out."""
    for name in journal["new"]:
        if not (staging / name).exists():
            _move(out / name, staging / name, out / name)
    for name in journal["old"]:
        _move(staging / ASIDE / name, out / name, out / name)
    shutil.rmtree(staging / ASIDE, ignore_errors=True)
    (staging / JOURNAL_NAME).unlink()


def _move(source: Path, target: Path, shown: Path) -> None:
    """Rename ``source`` to ``target`` (making its folder) if it is still there; an error
    names ``shown`` (the one in the results folder)."""
    if source.is_file():
        with _naming(shown):
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(source, target)


def _finish_or_drop(staging: Path, out: Path) -> None:
    """A staging folder a killed run left: complete its commit, or remove its partial output."""
    try:
        journal = json.loads((staging / JOURNAL_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        with _naming(staging):
            shutil.rmtree(staging)
        return
    _apply(staging, out, journal)


def _keep(staging: Path, out: Path, why: str) -> Path | None:
    """Move an unfinished run's staging folder to ``out/<why>-<time>/`` (None if empty)."""
    with contextlib.suppress(OSError):
        if not _staged_files(staging):
            shutil.rmtree(staging)
            return None
        stamp = time.strftime("%Y%m%d-%H%M%S")
        for n in range(1, 100):
            kept = out / (f"{why}-{stamp}" if n == 1 else f"{why}-{stamp}-{n}")
            if not kept.exists():
                staging.rename(kept)
                return kept
    return staging
