"""A signalled ``pdpso tune`` leaves nothing behind: Ctrl-C, SIGTERM and SIGKILL of a run on
worker processes, and Ctrl-C of a run on Dask, print no traceback, and leave no process and no
temporary folder (pdpso.tuning.executors.processes, pdpso.cli.main).

Each test starts the command line in a subprocess with its own temporary folder (TMPDIR) and
signals it once an iteration is done, when its workers are running chunks.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from clirun import start_tune

pytestmark = pytest.mark.skipif(
    not Path("/proc/self/stat").exists(), reason="reads the process table from /proc"
)

TUNE = ["--t-final", "0.01", "--particles", "4", "--iterations", "1000000", "--no-figures"]


def _parents() -> dict[int, int]:
    """Every process's parent: {pid: ppid}, from /proc."""
    table = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:  # ended meanwhile
                continue
            table[int(entry.name)] = int(stat.rpartition(")")[2].split()[1])
    return table


def _descendants(pid: int) -> set[int]:
    parents, found, todo = _parents(), set(), [pid]
    while todo:
        here = todo.pop()
        children = {p for p, parent in parents.items() if parent == here}
        todo.extend(children - found)
        found |= children
    return found


def _alive(pids: set[int]) -> set[int]:
    """Those of ``pids`` that still run (a zombie has ended)."""
    alive = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(pid)
    return alive


def _signalled_run(tmp_path: Path, options: list[str], sig: int) -> tuple[int, str, set[int]]:
    """(exit status, stderr, the processes alive 5 s after it ended) of ``pdpso tune options``,
    sent ``sig`` once an iteration is done; it runs with TMPDIR at ``tmp_path / "tmp"``. With
    worker processes, checks that they and the resource tracker were there to be signalled."""
    (tmp_path / "tmp").mkdir()
    env = dict(os.environ, TMPDIR=str(tmp_path / "tmp"))
    proc, seen = start_tune([*TUNE, *options, "--out", tmp_path / "out"], env=env)
    children: set[int] = set()
    try:
        children = _descendants(proc.pid)
        assert "processes" not in options or len(children) >= 3, children  # 2 workers, tracker
        proc.send_signal(sig)
        _, rest = proc.communicate(timeout=60)  # also waits for the workers, which share stderr
        deadline = time.monotonic() + 5.0
        while _alive(children) and time.monotonic() < deadline:
            time.sleep(0.1)
        return proc.returncode, (seen + rest).decode(errors="replace"), _alive(children)
    finally:
        for pid in _alive(children | {proc.pid}):
            os.kill(pid, signal.SIGKILL)
        proc.communicate()


def _messages(err: str) -> list[str]:
    """The lines of ``err`` but the progress bar's."""
    lines = err.replace("\r", "\n").splitlines()
    return [line for line in lines if line.strip() and not line.startswith("pso:")]


def _check_clean(tmp_path: Path, err: str, left: set[int]) -> None:
    assert "Traceback" not in err and "Exception in thread" not in err, err
    assert not left, f"processes alive 5 s after pdpso ended: {sorted(left)}"
    assert not list((tmp_path / "tmp").glob("pdpso-shared-*"))


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_run_on_processes_stops_cleanly(tmp_path, sig):
    options = ["--executor", "processes", "--workers", "2"]
    status, err, left = _signalled_run(tmp_path, options, sig)
    assert status == 130, err
    [line] = _messages(err)  # and nothing else
    assert line.startswith("pdpso: interrupted after "), err
    _check_clean(tmp_path, err, left)
    assert Path(line.rpartition(" written to ")[2]).name == "interrupted.json", line
    assert Path(line.rpartition(" written to ")[2]).is_file(), line  # the best gains are kept


@pytest.mark.slow
def test_a_killed_run_leaves_no_worker_and_no_folder(tmp_path):
    """SIGKILL: nothing of the parent runs; its workers see it die and clean up after it."""
    status, err, left = _signalled_run(
        tmp_path, ["--executor", "processes", "--workers", "2"], signal.SIGKILL
    )
    assert status == -signal.SIGKILL
    _check_clean(tmp_path, err, left)


@pytest.mark.slow
def test_an_interrupted_run_on_dask_prints_one_line(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=":0"
    ) as cluster:
        options = ["--scheduler", cluster.scheduler_address]
        status, err, left = _signalled_run(tmp_path, options, signal.SIGINT)
    assert status == 130, err
    [line] = _messages(err)
    assert line.startswith("pdpso: interrupted after "), err
    _check_clean(tmp_path, err, left)
