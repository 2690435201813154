"""The ``pdpso`` command line: reproduce, simulate, tune, animate, validate, robots.

User errors (missing files, bad options, bad TOML fields) print one line, ``pdpso: error: ...``,
and exit with status 2: the line names the option (``--dt``) or the field (``file: table.field``)
and says what was expected and what was given. A value given by an option is named by the
option and the field it sets: ``--dt (simulation.dt)``. A tuning whose every gain set diverged
exits with 1, one whose best gain set is infeasible (it keeps no limit-and-margin set: its
summary and gains files say ``feasible: false``) with 3, a ``validate`` whose MuJoCo replay
disagrees beyond ``--tolerance`` with 4, an interrupted run with 130.

A table, field or option that belongs to another command or another kind of reference
(``[pso]`` given to ``simulate``, ``--kp`` to ``tune``, ``amplitude`` on a step) is dropped with
one line, ``pdpso: warning: ...``; ``--strict`` refuses it instead (exit 2). Every other
warning (a URDF's inertia defects, a locked mimic joint) is one such line too, not Python's
``file:line: UserWarning`` with a line of source.

Nothing is overwritten by surprise, and problems are found before the work starts: the results
folder (``--out``) and the checkpoint's folder are made and checked writable first. A results
folder that holds another run's files (:data:`pdpso.files.RUN_FILES`) is refused unless
``--overwrite``; an existing ``--checkpoint`` (other than the ``--resume`` file) or ``--html``
file likewise, and a ``--checkpoint`` that is one of the run's own files always. Every file is
written atomically (:func:`pdpso.files.atomic_write`); a full disk is one line naming the file.

A run is committed, never half-replaced (:func:`pdpso.files.staged_run`): one run per folder at
a time (a second is refused, naming the first); the run writes into ``OUT/.pdpso-staging-<pid>/``
and its files are moved into ``OUT`` only when it has finished (with ``--overwrite``, the
earlier run's files go only then). A run that fails or is interrupted leaves ``OUT`` as it was
and its partial output in ``OUT/failed-<time>/`` or ``OUT/interrupted-<time>/``, named in its
line. Ctrl-C during ``tune`` prints the best gains so far and, without a checkpoint, writes them
to ``interrupted.json`` there (``pdpso simulate --from`` re-runs them); it exits with 130.
SIGTERM is taken as Ctrl-C (worker processes are stopped, temporary folders removed).
"""

from __future__ import annotations

import signal
import sys
import threading
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from pdpso.cli.commands import EXIT_USAGE
from pdpso.cli.parser import build_parser
from pdpso.exceptions import PdpsoError


def main(argv: Sequence[str] | None = None) -> int:
    """Run a command; returns the exit status (0 done, 1 every gain set diverged, 2 bad input,
    3 no feasible gain set found, 130 interrupted). Only pdpso's own errors become a one-line
    message: any other exception is a bug and keeps its traceback."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or a usage error argparse has reported
        return e.code if isinstance(e.code, int) else 0
    try:
        with _terminate_as_interrupt(), warnings.catch_warnings():
            warnings.showwarning = _show_warning  # for this command only
            return args.func(args)
    except PdpsoError as e:
        print(f"pdpso: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as e:
        print(_one_line(e, "pdpso: interrupted"), file=sys.stderr)
        return 130


def _show_warning(message: Warning | str, category: type[Warning], *_: Any, **__: Any) -> None:
    """A warning as one line, ``pdpso: warning: ...``; another library's (numpy's) says whose
    kind it is."""
    text = " ".join(str(message).splitlines())
    if not issubclass(category, UserWarning):
        text = f"{category.__name__}: {text}"
    print(f"pdpso: warning: {text}", file=sys.stderr)


def _one_line(e: BaseException, text: str | None = None) -> str:
    """``text`` (default: the message) and the exception's notes (where a failed run's partial
    output went) on one line, whatever they hold."""
    parts = [str(e) if text is None else text, *getattr(e, "__notes__", ())]
    return " ".join("; ".join(parts).splitlines())


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM (``kill``, a job scheduler, a container that stops) ends a command as Ctrl-C does,
    so its ``with`` blocks stop the workers and remove their temporary files (an ignored
    SIGTERM stays ignored)."""
    main_thread = threading.current_thread() is threading.main_thread()
    if not main_thread or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
