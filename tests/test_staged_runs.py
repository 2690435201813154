"""A run is committed whole, one run per folder, and OS errors are one line.

:func:`pdpso.files.staged_run` behind every results folder: an unfinished run (an error, Ctrl-C,
SIGKILL, a full disk at any write) leaves the earlier run's files byte-identical and its own
output in ``interrupted-*``/``failed-*``; a commit a kill cut short is completed by the next run;
two runs into one folder: one runs, the other is refused naming the first.
"""

from __future__ import annotations

import errno
import fcntl
import io
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from clirun import one_error, run_cli

from pdpso import files
from pdpso.cli import main
from pdpso.exceptions import ConfigError, OutputError

TINY = ["--t-final", "0.01", "--no-figures"]
UNFINISHED = ("interrupted-", "failed-")


def _run(folder: Path) -> dict[str, bytes]:
    """The files of the run in ``folder``: not the unfinished runs kept beside it, nor (after
    a SIGKILL) the lock file and staging folder the next run clears."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in folder.rglob("*")
        if p.is_file() and not p.relative_to(folder).parts[0].startswith((*UNFINISHED, ".pdpso"))
    }


def _kept(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.name.startswith(UNFINISHED))


@pytest.fixture(scope="module")
def a_run(tmp_path_factory) -> Path:
    """A results folder holding a simulate run with its figure (made once)."""
    out = tmp_path_factory.mktemp("run") / "out"
    argv = ["simulate", "--t-final", "0.01", "--kp", "100", "--out", str(out)]
    assert main(argv) == 0
    return out


@pytest.fixture
def earlier(a_run, tmp_path, capsys) -> Path:
    """A copy of :func:`a_run` for a test to run into."""
    out = shutil.copytree(a_run, tmp_path / "out")
    capsys.readouterr()
    return out


# ------------------------------------------------------------------------- the API helper
@pytest.mark.parametrize(
    ("error", "why"), [(RuntimeError, "failed-"), (KeyboardInterrupt, "interrupted-")]
)
def test_an_unfinished_run_leaves_the_earlier_one_and_keeps_its_own(earlier, error, why):
    before = _run(earlier)
    with pytest.raises(error) as info, files.staged_run(earlier, overwrite=True) as stage:
        (stage.folder / "result.npz").write_bytes(b"new, half done")
        raise error("stopped")
    assert _run(earlier) == before
    (kept,) = _kept(earlier)
    assert kept == stage.kept and kept.name.startswith(why)
    assert (kept / "result.npz").read_bytes() == b"new, half done"
    assert info.value.__notes__ == [f"its partial output is in {kept}"]
    assert not list(earlier.glob(".pdpso*"))  # no lock, no staging folder


def test_a_run_that_wrote_nothing_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt), files.staged_run(tmp_path) as stage:
        raise KeyboardInterrupt
    assert stage.kept is None and not list(tmp_path.iterdir())


def test_two_runs_into_one_folder_exactly_one_runs(tmp_path):
    starts = threading.Barrier(4)
    ran, refused = [], []

    def run() -> None:
        starts.wait()
        try:
            with files.staged_run(tmp_path, command="tune") as stage:
                ran.append(stage)
                deadline = time.monotonic() + 30
                while len(refused) < 3 and time.monotonic() < deadline:
                    time.sleep(0.01)  # held until every other run has tried (a loaded CPU)
                (stage.folder / "summary.json").write_text("{}")
        except ConfigError as e:
            refused.append(str(e))

    threads = [threading.Thread(target=run) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(ran) == 1 and len(refused) == 3
    for message in refused:
        assert message.startswith("--out: expected a folder no other pdpso run is writing into")
        assert f"pid {os.getpid()} on {socket.gethostname()}" in message and "pdpso tune" in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.mark.parametrize("held", [False, True])
def test_a_lock_of_a_dead_process_is_taken_over(tmp_path, held):
    """Left by a SIGKILL (nobody holds it), or held by a dead run's orphaned children."""
    lock = tmp_path / files.LOCK_NAME
    lock.write_text(json.dumps({"pid": _dead_pid(), "host": socket.gethostname()}))
    fd = os.open(lock, os.O_RDWR)
    try:
        if held:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with files.staged_run(tmp_path) as stage:
            (stage.folder / "summary.json").write_text("{}")
    finally:
        os.close(fd)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_a_lock_of_a_live_run_on_the_command_line(tmp_path, capsys):
    """The CLI names the option and the run holding the folder; the folder is left alone."""
    with files.staged_run(tmp_path / "out", command="reproduce"):
        argv = ["simulate", *TINY, "--out", tmp_path / "out"]
        one_error(capsys, argv, "--out", "in use by pdpso reproduce", f"pid {os.getpid()}")
    assert not list((tmp_path / "out").iterdir())


def test_a_commit_cut_short_is_completed_by_the_next_run(earlier, capsys, monkeypatch):
    moves = []
    move = files._move

    def killed_in_the_commit(source, target, shown):
        if len(moves) == 4:  # the earlier run's 3 files aside, 1 new file in
            raise SystemExit("killed")  # not an OSError: nothing is moved back
        moves.append(target)
        move(source, target, shown)

    monkeypatch.setattr(files, "_move", killed_in_the_commit)
    with pytest.raises(SystemExit):
        argv = ["simulate", "--t-final", "0.01", "--kp", "300", "--out", earlier]
        run_cli(capsys, *argv, "--overwrite")
    monkeypatch.undo()
    assert len(list(earlier.glob(f"{files.STAGING_PREFIX}*"))) == 1
    # the next run into the folder finishes the move before it looks for another run
    one_error(capsys, ["simulate", *TINY, "--out", earlier], "--out", "summary.json")
    summary = json.loads((earlier / "summary.json").read_text(encoding="utf-8"))
    assert summary["controller"]["kp"] == [300.0]
    assert sorted(_run(earlier)) == ["overview.png", "result.npz", "summary.json"]
    assert not list(earlier.glob(".pdpso*"))


# ---------------------------------------------------------------------- OS errors injected
def _failing_fdopen(fail):
    """``os.fdopen`` whose files' writes to the disk (beneath the buffer) call ``fail`` first."""

    class Raw(io.FileIO):
        def write(self, data):
            fail()
            return super().write(data)

    def fdopen(fd, mode="r", **kwargs):
        buffered = io.BufferedWriter(Raw(fd, "w"))
        return buffered if "b" in mode else io.TextIOWrapper(buffered, **kwargs)

    return fdopen


#: the write points: each is patched in ``os`` to count its calls and fail the chosen one
POINTS = ("file.write", "write", "fsync", "ftruncate", "replace", "mkdir", "rename")
CODES = (errno.ENOSPC, errno.EDQUOT, errno.EIO)


def _inject(monkeypatch, counts: dict[str, int], fail: tuple[str, int, int] | None) -> None:
    def check(point: str) -> None:
        counts[point] = counts.get(point, 0) + 1
        if fail is not None and fail[:2] == (point, counts[point]):
            raise OSError(fail[2], os.strerror(fail[2]))

    def counted(point, real):
        def call(*args, **kwargs):
            check(point)
            return real(*args, **kwargs)

        return call

    monkeypatch.setattr(files.os, "fdopen", _failing_fdopen(lambda: check("file.write")))
    for point in POINTS[1:]:
        monkeypatch.setattr(files.os, point, counted(point, getattr(os, point)))


@pytest.mark.parametrize("command", ["simulate", "tune"])
def test_an_os_error_at_any_write_is_one_line_and_the_earlier_run_is_kept(
    earlier, capsys, monkeypatch, command
):
    argv = [command, "--t-final", "0.01", "--out", earlier, "--overwrite"]
    if command == "tune":
        argv += ["--particles", "2", "--iterations", "1", "--no-progress", "--no-figures"]
    backup = earlier.parent / "backup"
    shutil.copytree(earlier, backup)
    counts: dict[str, int] = {}
    _inject(monkeypatch, counts, None)
    assert run_cli(capsys, *argv)[0] == 0  # how many calls each point gets in a run
    assert {"file.write", "fsync", "replace", "mkdir"} <= set(counts)
    monkeypatch.undo()
    rng, failed = random.Random(command), 0
    for _ in range(4):
        shutil.rmtree(earlier)
        shutil.copytree(backup, earlier)
        before = _run(earlier)
        point = rng.choice(sorted(counts))
        fail = (point, rng.randint(1, counts[point]), rng.choice(CODES))
        _inject(monkeypatch, {}, fail)
        status, err, _ = run_cli(capsys, *argv)
        monkeypatch.undo()
        assert status in (0, 2), (fail, err)
        failed += status == 2
        if status == 2:
            assert len(err) == 1 and err[0].startswith("pdpso: error: "), (fail, err)
            assert os.strerror(fail[2]) in err[0], (fail, err)
            assert _run(earlier) == before, fail
        assert not (earlier / files.LOCK_NAME).exists(), fail
    assert failed >= 2  # most write points are on the way of every run


def test_a_full_disk_names_the_file(tmp_path):
    def full(fh):
        fh.write(b"half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(OutputError) as info:
        files.atomic_write(tmp_path / "result.npz", full)
    assert (
        str(info.value)
        == f"{tmp_path / 'result.npz'}: cannot be written: No space left on device [ENOSPC]"
    )
    assert info.value.errno == errno.ENOSPC and not list(tmp_path.iterdir())


@pytest.fixture
def small_disk(tmp_path):
    """A 256 kB tmpfs (root on Linux only; else the test is skipped)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)]
    if not hasattr(os, "geteuid") or os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root")
    if subprocess.run(mount, capture_output=True, timeout=10).returncode != 0:
        pytest.skip("mounting a tmpfs is not permitted here")
    yield disk
    subprocess.run(["umount", str(disk)], capture_output=True, timeout=10)


def test_a_real_full_disk_is_one_line_and_the_earlier_run_is_kept(small_disk, capsys):
    out = small_disk / "out"
    assert run_cli(capsys, "simulate", *TINY, "--out", out)[0] == 0
    before = _run(out)
    argv = ["simulate", "--t-final", "5", "--kp", "500", "--out", out, "--overwrite"]
    line = one_error(capsys, argv, "No space left on device [ENOSPC]")
    assert _run(out) == before  # and the line says where the partial output went, if any
    kept = _kept(out)
    assert line.endswith(f"its partial output is in {kept[0]}" if kept else f"{out} is unchanged")


def test_an_error_in_the_commit_moves_everything_back(earlier, capsys, monkeypatch):
    before = _run(earlier)
    moves = []
    move = files._move

    def fails_in_the_commit(source, target, shown):
        moves.append(target)
        if len(moves) == 5:  # the earlier run's 3 files aside, 1 new file in
            raise OutputError(shown, OSError(errno.EIO, os.strerror(errno.EIO)))
        move(source, target, shown)

    monkeypatch.setattr(files, "_move", fails_in_the_commit)
    argv = ["simulate", "--t-final", "0.01", "--kp", "300", "--out", earlier, "--overwrite"]
    line = one_error(capsys, argv, "Input/output error", "its partial output is in")
    assert _run(earlier) == before
    (kept,) = _kept(earlier)
    assert str(kept) in line and sorted(p.name for p in kept.iterdir()) == [
        "overview.png",
        "result.npz",
        "summary.json",
    ]


def test_a_checkpoint_among_the_outputs_is_refused(tmp_path, capsys):
    for path in ("out/result.npz", "out/summary.json", "out/figures/fig05_cost.png"):
        argv = ["tune", *TINY, "--out", tmp_path / "out", "--checkpoint", tmp_path / path]
        one_error(capsys, argv, "--checkpoint", "the run's outputs", str(tmp_path / path))
    assert not (tmp_path / "out").exists()


def _swallowing(real):
    """``real``, then a Ctrl-C that something swallows (as matplotlib's ``except`` around an
    import can): the run goes on as if none came, unless pdpso noticed it."""

    def call(*args, **kwargs):
        result = real(*args, **kwargs)
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)  # the handler runs by here
        except KeyboardInterrupt:
            pass
        return result

    return call


def test_a_swallowed_ctrl_c_after_the_search_still_interrupts_tune(earlier, capsys, monkeypatch):
    import pdpso

    before = _run(earlier)
    monkeypatch.setattr(pdpso, "tune", _swallowing(pdpso.tune))
    argv = ["tune", *TINY, "--particles", "2", "--iterations", "1", "--no-progress"]
    status, err, _ = run_cli(capsys, *argv, "--out", earlier, "--overwrite")
    assert status == 130 and len(err) == 1 and err[0].startswith("pdpso: interrupted after 1 ")
    (saved,) = earlier.glob("interrupted-*/interrupted.json")
    assert err[0].endswith(f"written to {saved}") and _run(earlier) == before
    assert sorted(p.name for p in saved.parent.iterdir()) == [
        "gains.json",
        "interrupted.json",
        "joint_impedance.json",
        "result.npz",
        "summary.json",
    ]


def test_a_swallowed_ctrl_c_interrupts_simulate(earlier, capsys, monkeypatch):
    import pdpso

    before = _run(earlier)
    monkeypatch.setattr(pdpso, "simulate", _swallowing(pdpso.simulate))
    status, err, _ = run_cli(capsys, "simulate", *TINY, "--out", earlier, "--overwrite")
    (kept,) = _kept(earlier)
    assert status == 130 and err == [f"pdpso: interrupted; its partial output is in {kept}"]
    assert _run(earlier) == before


# --------------------------------------------------------------------- signals, for real
#: a child running ``pdpso ARGV`` that says ``STAGE`` and waits there: ``write`` (the first
#: result file), ``commit`` (half of the new files moved in), or ``search`` (the progress bar)
CHILD = r"""
import os, signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
from pdpso import files
from pdpso.cli import main
from pdpso.cli.main import main
from pdpso.sim.result import SimResult

stage, argv = sys.argv[1], sys.argv[2:]


def say():
    print(stage, flush=True)
    time.sleep(10.0 if stage == "write" else 1.0)  # killed in it / Ctrl-C held back in it


save, move = SimResult.save, files._move
if stage == "write":
    SimResult.save = lambda *a, **k: (say(), save(*a, **k))[1]
if stage == "commit":
    def slow_move(source, target, shown):
        move(source, target, shown)
        if files.STAGING_PREFIX not in str(target):  # the earlier run aside, a new file in
            say()
    files._move = slow_move
sys.exit(main(argv))
"""


def _signalled(stage: str, sig: int, argv: list, meanwhile=None) -> tuple[int, str]:
    """Run the child, send ``sig`` once it is at ``stage`` (after calling ``meanwhile(pid)``);
    its exit status and stderr."""
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, stage, *map(str, argv)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    # the progress bar shows a best cost once an iteration is done; else the child's word
    stream, marker = (proc.stderr, b"best=") if stage == "search" else (proc.stdout, b"\n")
    try:
        seen = b""
        while marker not in seen:
            chunk = stream.read1(4096)
            assert chunk, (seen + proc.stderr.read()).decode(errors="replace")
            seen += chunk
        if meanwhile is not None:
            meanwhile(proc.pid)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, err.decode().strip()


SEARCH = ["--particles", "2", "--iterations", "1000000", "--no-figures"]


@pytest.mark.slow
@pytest.mark.parametrize(("stage", "sig"), [("write", signal.SIGKILL), ("search", signal.SIGINT)])
def test_a_signal_leaves_the_earlier_run(earlier, capsys, stage, sig):
    before = _run(earlier)
    extra = (
        SEARCH if stage == "search" else ["--particles", "2", "--iterations", "1", "--no-progress"]
    )
    argv = ["tune", "--t-final", "0.01", "--out", earlier, "--overwrite", *extra]

    def another_run_is_refused(pid: int) -> None:
        again = ["simulate", *TINY, "--out", earlier, "--overwrite"]
        one_error(capsys, again, "--out", f"in use by pdpso tune (pid {pid} on ")

    status, err = _signalled(stage, sig, argv, another_run_is_refused)
    assert _run(earlier) == before
    if sig == signal.SIGKILL:
        assert status == -signal.SIGKILL
        return
    last = err.splitlines()[-1]
    assert status == 130 and last.startswith("pdpso: interrupted after "), err
    (saved,) = earlier.glob("interrupted-*/interrupted.json")
    assert last.endswith(f"written to {saved}")
    assert len(json.loads(saved.read_text(encoding="utf-8"))["tuning"]["gains"]["kp"]) == 2


@pytest.mark.slow
def test_sigint_with_a_checkpoint_writes_interrupted_json_too(tmp_path):
    ck = tmp_path / "swarm.npz"
    out = tmp_path / "out"
    argv = ["tune", "--t-final", "0.01", "--out", out, "--checkpoint", ck, *SEARCH]
    status, err = _signalled("search", signal.SIGINT, argv)
    last = err.splitlines()[-1]
    assert status == 130 and last.endswith(f"continue with --resume {ck}"), err
    (saved,) = out.glob("interrupted-*/interrupted.json")
    assert f"written to {saved}" in last and ck.is_file()


@pytest.mark.slow
def test_sigint_in_the_commit_is_held_back_until_it_is_done(earlier):
    """(A SIGKILL there: test_a_commit_cut_short_is_completed_by_the_next_run.)"""
    argv = ["simulate", *TINY, "--kp", "300", "--out", earlier, "--overwrite"]
    status, err = _signalled("commit", signal.SIGINT, argv)
    assert status == 130 and err.splitlines()[-1] == (
        f"pdpso: interrupted; the run had finished: its files are in {earlier}"
    )
    summary = json.loads((earlier / "summary.json").read_text(encoding="utf-8"))
    assert summary["controller"]["kp"] == [300.0]
    assert sorted(_run(earlier)) == ["result.npz", "summary.json"]


@pytest.mark.parametrize(("mask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_files_are_written_per_the_umask(tmp_path, mask, mode):
    """Atomic writes go through a temporary file that mkstemp makes 0600; the file kept gets
    the mode an ordinary write would (0644 under the usual umask), still atomically."""
    old = os.umask(mask)
    try:
        assert files.umask() == mask
        out = tmp_path / "out"
        assert main(["simulate", "--t-final", "0.01", "--kp", "100", "--out", str(out)]) == 0
    finally:
        os.umask(old)
    written = [p for p in out.rglob("*") if p.is_file() and ".pdpso" not in p.name]
    assert {p.name for p in written} >= {"summary.json", "result.npz", "overview.png"}
    assert {p.name: oct(p.stat().st_mode & 0o777) for p in written} == {
        p.name: oct(mode) for p in written
    }
