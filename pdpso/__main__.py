"""The ``pdpso`` console script (and ``python -m pdpso``).

It imports the commands inside its own Ctrl-C handling, so an interrupt while they load ends
like any other (``pdpso: interrupted``, status 130), not in a traceback; ``pdpso/__init__``
imports nothing heavy before that.
"""

from __future__ import annotations

import os
import sys


def run() -> None:
    """:func:`pdpso.cli.main.main` with ``sys.argv``, its status as the process's."""
    try:
        from pdpso.cli.main import main
    except KeyboardInterrupt:
        print("pdpso: interrupted", file=sys.stderr)
        sys.exit(130)
    try:
        status = main()
        sys.stdout.flush()
    except BrokenPipeError:  # `pdpso robots | head`: the reader has gone, nothing to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # for the exit's flush
        status = 1
    sys.exit(status)


if __name__ == "__main__":
    run()
