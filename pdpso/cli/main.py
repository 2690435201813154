"""The ``pdpso`` command line: reproduce, simulate, tune, animate, robots.

User errors (missing files, bad options, bad TOML fields) print one line, ``pdpso: error: ...``,
and exit with status 2: the line names the option (``--dt``) or the field (``file: table.field``)
and says what was expected and what was given. A value given by an option is named by the
option and the field it sets: ``--dt (simulation.dt)``. A tuning whose every gain set diverged
exits with 1, an interrupted run with 130.

A table, field or option that belongs to another command or another kind of reference
(``[pso]`` given to ``simulate``, ``--kp`` to ``tune``, ``amplitude`` on a step) is dropped with
one line, ``pdpso: warning: ...``; ``--strict`` refuses it instead (exit 2).

Nothing is overwritten by surprise, and problems are found before the work starts: the results
folder (``--out``) and the checkpoint's folder are made and checked writable first. A results
folder that holds another run's files (:data:`pdpso.files.RUN_FILES`) is refused unless
``--overwrite``, which first removes those files, and only those, so that a folder holds one
run's files. An
existing ``--checkpoint`` file (other than the one given to ``--resume``) and an existing
``--html`` file are refused unless ``--overwrite``. Every file is written atomically
(:func:`pdpso.files.atomic_write`). Ctrl-C during ``tune`` prints the best gains so far and, without
a checkpoint, writes them to ``interrupted.json`` in the results folder (``pdpso simulate --from``
re-runs them).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from pdpso.cli.commands import EXIT_USAGE
from pdpso.cli.parser import build_parser
from pdpso.exceptions import PdpsoError


def main(argv: Sequence[str] | None = None) -> int:
    """Run a command; returns the exit status (0 done, 1 every gain set diverged, 2 bad input,
    130 interrupted). Only pdpso's own errors become a one-line message: any other exception is
    a bug and keeps its traceback."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or a usage error argparse has reported
        return e.code if isinstance(e.code, int) else 0
    try:
        return args.func(args)
    except PdpsoError as e:
        message = " ".join(str(e).splitlines())  # one line, whatever the message holds
        print(f"pdpso: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("pdpso: interrupted", file=sys.stderr)
        return 130
