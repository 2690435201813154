"""Files a user keeps: atomic writes, no surprise overwrites, problems found before the work.

A SIGKILL in the middle of a write leaves the previous file whole (the writers run in a child
process whose disk is made slow, and are killed while a write is under way). A results folder
holds one run's files: another run's folder is refused without ``--overwrite``, which removes
that run's files and only those. Outputs and checkpoints that cannot be written are found before
the simulation or search starts. Ctrl-C in ``tune`` keeps the best gains.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from clirun import one_error, run_cli
from PIL import Image

import pdpso
import pdpso.paper
import pdpso.viz
from pdpso import plots
from pdpso.cli import main
from pdpso.exceptions import ConfigError, TuningInterrupted

TINY = ["--t-final", "0.01", "--no-figures"]
TINY_TUNE = [*TINY, "--iterations", "1", "--particles", "2", "--no-progress"]


def _contents(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory) -> Path:
    """A results folder of a short simulate run (result.npz and summary.json)."""
    out = tmp_path_factory.mktemp("run") / "run"
    assert main(["simulate", "--t-final", "0.05", "--no-figures", "--out", str(out)]) == 0
    return out


# ------------------------------------------------------------------------------ SIGKILL
#: a child process that writes one version of a file, says so, then makes its disk slow (64 kB
#: per 2 ms) and writes further versions for ever, through the code path the commands use
WRITER = r"""
import os, sys, time
from pathlib import Path

kind, folder = sys.argv[1], Path(sys.argv[2])
if kind == "html":
    import pdpso
    from pdpso import viz

    exp = pdpso.Experiment(arm=pdpso.paper_arm(), t_final=0.2)
    run = pdpso.simulate(exp, pdpso.ComputedTorque(100.0, 20.0))


def write(version):
    if kind == "json":
        from pdpso.cli.commands import _write_summary

        _write_summary(folder, {"version": version, "payload": [version] * 1_000_000})
    elif kind == "png":
        import numpy as np
        from matplotlib.figure import Figure
        from pdpso import plots

        fig = Figure(figsize=(8, 8))
        fig.add_subplot().imshow(np.random.default_rng(version).random((800, 800)))
        plots.save_figure(fig, folder / "overview.png", dpi=150)
    else:
        viz.export_html(exp.arm, run, folder / "animation.html", fps=10 + version)


write(1)
print("written", flush=True)
fdopen = os.fdopen


class Slow:
    def __init__(self, fh):
        self._fh = fh

    def write(self, data):
        for i in range(0, len(data), 65536):
            self._fh.write(data[i : i + 65536])
            self._fh.flush()
            time.sleep(0.002)
        return len(data)

    def __getattr__(self, name):
        return getattr(self._fh, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return self._fh.__exit__(*exc)


os.fdopen = lambda *args, **kwargs: Slow(fdopen(*args, **kwargs))
version = 1
while True:
    version += 1
    write(version)
"""

TARGETS = {"json": "summary.json", "png": "overview.png", "html": "animation.html"}


def _parses(kind: str, path: Path) -> None:
    if kind == "json":
        assert json.loads(path.read_text(encoding="utf-8"))["version"] == 1
    elif kind == "png":
        with Image.open(path) as img:
            img.load()  # decodes every row: a truncated PNG raises
            assert img.size == (1200, 1200)
    else:
        text = path.read_text(encoding="utf-8")
        assert text.rstrip().endswith("</html>") and "meshcat" in text


def _wait_for_a_write_under_way(folder: Path, name: str, proc: subprocess.Popen) -> Path:
    """The temporary file of a write in progress, once it holds some bytes."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        for tmp in folder.glob(f".{name}.*.tmp"):
            try:
                if tmp.stat().st_size > 0:
                    return tmp
            except FileNotFoundError:  # renamed into place meanwhile
                pass
        time.sleep(0.0005)
    raise AssertionError(f"no write of {name} seen under way")


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(TARGETS))
def test_sigkill_during_a_write_leaves_the_previous_file_whole(tmp_path, kind):
    target = tmp_path / TARGETS[kind]
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, kind, str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "written", proc.stderr.read()
        before = target.read_bytes()
        _wait_for_a_write_under_way(tmp_path, target.name, proc)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    # the kill came while a write was under way: its temporary file is left, the target whole
    left = list(tmp_path.glob(f".{target.name}.*.tmp"))
    assert len(left) == 1 and 0 < left[0].stat().st_size
    assert target.read_bytes() == before
    _parses(kind, target)


def test_a_failed_figure_leaves_the_previous_file_and_no_temporary(tmp_path):
    from matplotlib.figure import Figure

    path = tmp_path / "overview.png"
    plots.save_figure(Figure(figsize=(2, 2)), path)
    before = path.read_bytes()
    fig = Figure(figsize=(2, 2))

    def half_then_fail(fh, **kwargs):
        fh.write(before[: len(before) // 2])
        raise OSError(28, "No space left on device")

    fig.savefig = half_then_fail
    with pytest.raises(OSError):
        plots.save_figure(fig, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["overview.png"]


def test_save_figure_refuses_a_format_matplotlib_does_not_write(tmp_path):
    from matplotlib.figure import Figure

    with pytest.raises(ConfigError, match=r"overview\.xyz"):
        plots.save_figure(Figure(), tmp_path / "overview.xyz")
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------------- another run's results
def test_another_runs_folder_is_refused_and_left_as_it_was(tmp_path, capsys):
    out = tmp_path / "out"
    assert run_cli(capsys, "simulate", *TINY, "--kp", "100", "--out", out)[0] == 0
    before = _contents(out)
    argv = ["simulate", *TINY, "--kp", "200", "--out", out]
    one_error(capsys, argv, "--out", str(out), "summary.json", "--overwrite")
    assert _contents(out) == before


@pytest.mark.parametrize(
    ("command", "args", "work"),
    [
        ("simulate", TINY, "simulate"),
        ("tune", TINY_TUNE, "tune"),
        ("reproduce", ["--quick", "--no-progress"], "paper.reproduce"),
    ],
)
def test_another_runs_folder_is_refused_before_the_work(
    tmp_path, capsys, monkeypatch, command, args, work
):
    (tmp_path / "result.npz").write_bytes(b"a run")
    owner, _, name = work.rpartition(".")
    monkeypatch.setattr(pdpso.paper if owner else pdpso, name, _must_not_run)
    one_error(capsys, [command, *args, "--out", tmp_path], "--out", "result.npz")
    assert (tmp_path / "result.npz").read_bytes() == b"a run"


def _must_not_run(*args, **kwargs):
    raise AssertionError("the work started")


def test_overwrite_replaces_the_run_and_keeps_other_files(tmp_path, capsys):
    out = tmp_path / "out"
    assert run_cli(capsys, "simulate", "--t-final", "0.01", "--kp", "100", "--out", out)[0] == 0
    assert (out / "overview.png").is_file()
    # the user's files, another command's outputs, and a write a kill interrupted
    (out / "notes.txt").write_text("mine")
    (out / "plots").mkdir()
    (out / "plots" / "overview.png").write_bytes(b"mine too")
    (out / "animation.html").write_text("<html>an old run's animation</html>")
    (out / "figures").mkdir()
    (out / "figures" / "fig04_step_response.png").write_bytes(b"old")
    (out / "figures" / "sketch.png").write_bytes(b"mine")
    (out / ".result.npz.abc123.tmp").write_bytes(b"half a file")

    argv = ["simulate", *TINY, "--kp", "200", "--out", out, "--overwrite"]
    status, err, _ = run_cli(capsys, *argv)
    assert status == 0 and not err
    assert sorted(_contents(out)) == [
        "figures/sketch.png",
        "notes.txt",
        "plots/overview.png",
        "result.npz",
        "summary.json",
    ]  # --no-figures: no stale overview.png of the first run
    assert (out / "notes.txt").read_text() == "mine"
    assert _summary(out)["controller"]["kp"] == [200.0]
    assert "figures" not in _summary(out)["files"]


def test_overwrite_removes_an_emptied_figures_folder(tmp_path, capsys):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "fig05_cost.png").write_bytes(b"old")
    (tmp_path / "summary.json").write_text("{}")
    assert run_cli(capsys, "simulate", *TINY, "--out", tmp_path, "--overwrite")[0] == 0
    assert not (tmp_path / "figures").exists()


def test_a_folder_of_other_files_is_not_a_run(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "data.npz").write_bytes(b"mine")
    assert run_cli(capsys, "simulate", *TINY, "--out", tmp_path)[0] == 0
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert (tmp_path / "data.npz").read_bytes() == b"mine"


def test_an_interrupted_write_is_not_a_run_and_is_cleaned_up(tmp_path, capsys):
    (tmp_path / ".summary.json.x1y2.tmp").write_text('{"half')
    assert run_cli(capsys, "simulate", *TINY, "--out", tmp_path)[0] == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.npz", "summary.json"]


def test_a_tune_run_replaces_a_simulate_run_only_with_overwrite(tmp_path, capsys):
    assert run_cli(capsys, "simulate", "--t-final", "0.01", "--out", tmp_path)[0] == 0
    one_error(capsys, ["tune", *TINY_TUNE, "--out", tmp_path], "--out", "overview.png")
    assert run_cli(capsys, "tune", *TINY_TUNE, "--out", tmp_path, "--overwrite")[0] == 0
    assert _summary(tmp_path)["command"] == "tune"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "gains.json",
        "joint_impedance.json",
        "result.npz",
        "summary.json",
    ]


# --------------------------------------------------------------------------- --html, --checkpoint
def test_html_onto_an_existing_file(saved_run, tmp_path, capsys):
    target = tmp_path / "a.html"
    target.write_text("mine")
    argv = ["animate", saved_run, "--html", target]
    one_error(capsys, argv, "--html", str(target), "--overwrite")
    assert target.read_text() == "mine"
    status, err, out = run_cli(capsys, *argv, "--overwrite")
    assert status == 0 and not err and str(target) in out
    assert "meshcat" in target.read_text(encoding="utf-8")


def test_the_default_animation_is_not_replaced_by_surprise(saved_run, tmp_path, capsys):
    for name in ("result.npz", "summary.json"):
        (tmp_path / name).write_bytes((saved_run / name).read_bytes())
    assert run_cli(capsys, "animate", tmp_path)[0] == 0
    before = (tmp_path / "animation.html").read_bytes()
    one_error(capsys, ["animate", tmp_path], "--html", "animation.html", "--overwrite")
    assert (tmp_path / "animation.html").read_bytes() == before
    assert run_cli(capsys, "animate", tmp_path, "--overwrite", "--item", "0")[0] == 0


def test_checkpoint_onto_an_existing_file(tmp_path, capsys):
    ck = tmp_path / "swarm.npz"
    ck.write_bytes(b"precious")
    argv = ["tune", *TINY_TUNE, "--checkpoint", ck]
    one_error(capsys, [*argv, "--out", tmp_path / "a"], "--checkpoint", str(ck), "exists")
    assert ck.read_bytes() == b"precious" and not (tmp_path / "a" / "summary.json").exists()
    assert run_cli(capsys, *argv, "--out", tmp_path / "b", "--overwrite")[0] == 0
    with np.load(ck) as data:
        assert "pbest_costs" in data
    # continuing from a checkpoint into the same file is what --checkpoint with --resume is for
    more = ["--iterations", "2", "--resume", ck, "--out", tmp_path / "c"]
    assert run_cli(capsys, *argv, *more)[0] == 0
    assert _summary(tmp_path / "c")["tuning"]["search"]["n_iterations"] == 2


# ------------------------------------------------------------------ found before the work
@pytest.fixture
def a_file(tmp_path) -> Path:
    path = tmp_path / "somefile"
    path.write_text("not a folder")
    return path


@pytest.mark.parametrize(
    ("command", "args", "option"),
    [
        ("simulate", [*TINY, "--out", "{file}/sub"], "--out"),
        ("simulate", [*TINY, "--out", "{file}"], "--out"),
        ("tune", [*TINY_TUNE, "--out", "{file}/sub"], "--out"),
        ("tune", [*TINY_TUNE, "--out", "{tmp}/o", "--checkpoint", "{file}/ck.npz"], "--checkpoint"),
        ("reproduce", ["--quick", "--out", "{file}/sub"], "--out"),
        ("animate", ["{run}", "--html", "{file}/sub/a.html"], "--html"),
    ],
)
def test_an_unwritable_output_is_found_before_the_work(
    tmp_path, capsys, monkeypatch, saved_run, a_file, command, args, option
):
    for owner, name in ((pdpso, "simulate"), (pdpso, "tune"), (pdpso.paper, "reproduce")):
        monkeypatch.setattr(owner, name, _must_not_run)
    monkeypatch.setattr(pdpso.viz, "export_html", _must_not_run)
    argv = [
        a.format(file=a_file, tmp=tmp_path, run=saved_run) for a in [command, *args]
    ]  # fmt: skip
    one_error(capsys, argv, option, str(a_file))


@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes into read-only folders"
)
@pytest.mark.parametrize("sub", ["", "sub"])
def test_a_read_only_folder_is_found_before_the_search(tmp_path, capsys, monkeypatch, sub):
    monkeypatch.setattr(pdpso, "tune", _must_not_run)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        one_error(capsys, ["tune", *TINY_TUNE, "--out", locked / sub], "--out", str(locked))
    finally:
        locked.chmod(0o700)


# ------------------------------------------------------------------------------ Ctrl-C
GAINS = {"kp": [600.0, 600.0], "kd": [40.0, 40.0], "ki": [0.0, 0.0]}


def _interrupted_tune(gains, checkpoint=None):
    def tune(*args, **kwargs):
        raise TuningInterrupted(gains, 0.125, 3, checkpoint)

    return tune


def test_ctrl_c_keeps_the_best_gains_in_the_results_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(pdpso, "tune", _interrupted_tune(GAINS))
    out = tmp_path / "out"
    status, err, _ = run_cli(capsys, "tune", *TINY_TUNE, "--out", out)
    (kept,) = out.iterdir()  # the unfinished run's output, beside (never in) a run
    saved = kept / "interrupted.json"
    assert status == 130 and kept.name.startswith("interrupted-")
    assert len(err) == 1 and err[0].startswith("pdpso: interrupted after 3 iterations")
    assert "kp = [600. 600.]" in err[0] and "cost 0.125" in err[0]
    assert err[0].endswith(f"written to {saved}")
    data = json.loads(saved.read_text(encoding="utf-8"))
    assert data["tuning"]["gains"] == GAINS and data["tuning"]["n_iterations"] == 3
    assert data["experiment"]["simulation"]["t_final"] == 0.01
    assert data["format"] == "pdpso.summary/2"
    assert data["tuning"]["settings"]["optimizer"]["settings"]["n_particles"] == 2
    assert sorted(p.name for p in kept.iterdir()) == ["interrupted.json"]
    # the gains re-run as they are, and the next run into the folder keeps them
    monkeypatch.undo()
    argv = ["simulate", "--from", saved, "--no-figures", "--out", out]
    assert run_cli(capsys, *argv)[0] == 0
    assert _summary(out)["controller"]["kp"] == GAINS["kp"]
    assert saved.is_file()


def test_ctrl_c_with_a_checkpoint_says_how_to_resume(tmp_path, capsys, monkeypatch):
    ck = tmp_path / "swarm.npz"
    monkeypatch.setattr(pdpso, "tune", _interrupted_tune(GAINS, ck))
    out = tmp_path / "out"
    status, err, _ = run_cli(capsys, "tune", *TINY_TUNE, "--checkpoint", ck, "--out", out)
    assert status == 130 and len(err) == 1
    assert "kd = [40. 40.]" in err[0] and err[0].endswith(f"continue with --resume {ck}")
    (saved,) = out.glob("interrupted-*/interrupted.json")
    assert f"written to {saved}" in err[0]
    assert json.loads(saved.read_text(encoding="utf-8"))["tuning"]["gains"] == GAINS


def test_ctrl_c_before_the_first_iteration(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(pdpso, "tune", _interrupted_tune(None))
    status, err, _ = run_cli(capsys, "tune", *TINY_TUNE, "--out", tmp_path)
    assert status == 130 and len(err) == 1 and "before any gains were found" in err[0]
    assert not list(tmp_path.iterdir())


def test_ctrl_c_elsewhere_exits_130(tmp_path, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(pdpso, "simulate", interrupted)
    status, err, _ = run_cli(capsys, "simulate", *TINY, "--out", tmp_path)
    assert status == 130 and err == ["pdpso: interrupted"]


# ------------------------------------------------------------------------------ publish
def test_publish_checks_everything_before_writing(tmp_path):
    results, doc = tmp_path / "results", tmp_path / "docs" / "reproduction.md"
    with pytest.raises(ConfigError, match=r"summary\.json"):
        pdpso.paper.publish(results, doc, tmp_path / "docs" / "figures")
    results.mkdir()
    listed = {"fig04": "figures/fig04_step_response.png"}
    (results / "summary.json").write_text(json.dumps({"files": {"figures": listed}}))
    with pytest.raises(ConfigError, match=r"fig04_step_response\.png"):
        pdpso.paper.publish(results, doc, tmp_path / "docs" / "figures")
    (results / "figures").mkdir()
    (results / "figures" / "fig04_step_response.png").write_bytes(b"png")
    with pytest.raises(ConfigError, match="figures"):
        pdpso.paper.publish(results, doc, tmp_path / "elsewhere")
    assert not (tmp_path / "docs").exists() and not (tmp_path / "elsewhere").exists()


def test_reproduce_from_python_keeps_an_earlier_run(tmp_path):
    """The overwrite policy is the library's, not only the command line's."""
    import pdpso.paper

    out = tmp_path / "paper"
    out.mkdir()
    (out / "summary.json").write_text("{}", encoding="utf-8")
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    with pytest.raises(pdpso.ConfigError, match="overwrite=True"):
        pdpso.paper.reproduce(out, iterations=1, animate=False, progress=False)
    assert (out / "summary.json").read_text(encoding="utf-8") == "{}"


def test_a_full_disk_under_the_api_s_writers_names_the_file_and_errno(tmp_path, monkeypatch):
    """SimResult.save and TuningResult.save_gains let the writer's OutputError through (an
    OSError with its errno), the earlier file untouched."""
    import errno
    import os

    from pdpso.exceptions import OutputError

    res = pdpso.simulate(
        pdpso.Experiment(pdpso.paper_arm(), t_final=0.02), pdpso.ComputedTorque(1, 1)
    )
    res.save(tmp_path / "run.npz")
    before = (tmp_path / "run.npz").read_bytes()

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OutputError, match=r"run\.npz: cannot be written: .* \[ENOSPC\]") as info:
        res.save(tmp_path / "run.npz")
    assert info.value.errno == errno.ENOSPC
    assert (tmp_path / "run.npz").read_bytes() == before
