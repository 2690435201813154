"""Running the command line in-process, for the tests of its output and exit status."""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys

from pdpso.cli import main


def run_cli(capsys, *argv) -> tuple[int, list[str], str]:
    """(exit status, stderr lines, stdout) of ``pdpso argv...``; never a traceback."""
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return status, err.splitlines(), out


def one_error(capsys, argv: list, *needles: str) -> str:
    """The one error line of a command that must exit 2, checked to contain ``needles``."""
    status, err, _ = run_cli(capsys, *argv)
    assert status == 2, err
    assert len(err) == 1 and err[0].startswith("pdpso: error:"), err
    for needle in needles:
        assert needle in err[0], err
    return err[0]


class _Hang(Exception):
    pass


def _on_alarm(signum, frame):
    raise _Hang("the run did not finish in time")


@contextlib.contextmanager
def time_limit(seconds: int):
    """Raise :class:`_Hang` in a run that takes longer than ``seconds`` (a hang would otherwise
    stall the suite: hypothesis's deadline is checked only when an example returns)."""
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def start_tune(argv: list, **popen) -> tuple[subprocess.Popen, bytes]:
    """``pdpso tune argv...`` in a subprocess, once an iteration is done (its progress bar shows
    a best cost), and the stderr it printed so far; SIGINT raises KeyboardInterrupt there."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "pdpso.cli", "tune", *(str(a) for a in argv)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        # as in a terminal: a test run started in the background (`cmd &` in a script) inherits
        # an ignored SIGINT, and Python then never raises KeyboardInterrupt
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        **popen,
    )
    seen = b""
    try:
        while b"best=" not in seen:
            chunk = proc.stderr.read1(4096)
            assert chunk, seen.decode(errors="replace")
            seen += chunk
    except BaseException:
        proc.kill()
        proc.communicate()
        raise
    return proc, seen
