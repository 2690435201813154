"""Inputs that do not apply, damaged inputs, and mutated experiment files.

What a command does not use (``[pso]`` given to ``simulate``, ``--kp`` to ``tune``, ``amplitude``
on a step) is one warning line and is dropped; ``--strict`` refuses it (exit 2). A damaged input
(a TOML file that is not UTF-8, a checkpoint path that is a folder, a missing ``--resume`` file, a
truncated result) is one ``pdpso: error:`` line naming the file, exit 2. A property test mutates
the example files and checks that every outcome is a clean exit or a one-line error.
"""

from __future__ import annotations

import contextlib
import io
import json
import tempfile
import warnings
from pathlib import Path

import pytest
from clirun import one_error, run_cli, time_limit
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import pdpso
from pdpso.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TINY = ["--t-final", "0.01", "--no-figures"]
TINY_TUNE = [*TINY, "--iterations", "1", "--particles", "2", "--no-progress"]


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))


# ------------------------------------------------------------------- what a command does not use
#: (command, experiment file or None, extra options, the name in the warning, the reason)
NOT_USED = [
    pytest.param(
        "simulate", "[pso]\nn_particles = 5\n", [], "{file}: [pso]", "is not used by simulate",
        id="pso-in-simulate",
    ),
    pytest.param(
        "simulate", '[tuning]\ncriterion = "iae"\n', [], "{file}: [tuning]",
        "is not used by simulate", id="tuning-in-simulate",
    ),
    pytest.param(
        "tune", "[controller]\nkp = 100\n", [], "{file}: [controller]",
        "is not used by tune (it searches the gains)", id="controller-in-tune",
    ),
    pytest.param(
        "tune", None, ["--kp", "100"], "--kp", "is not used by tune (it searches the gains)",
        id="kp-option-to-tune",
    ),
    pytest.param(
        "simulate", '[reference]\nkind = "step"\namplitude = 1\n', [],
        "{file}: reference.amplitude", "is not a field of a step reference (final, initial)",
        id="amplitude-on-step",
    ),
    pytest.param(
        "simulate", "[reference]\nomega = 2\n", [], "{file}: reference.omega",
        "is not a field of a step reference (final, initial)", id="omega-on-default-step",
    ),
    pytest.param(
        "simulate", None, ["--reference", "sine", "--final", "1"], "--final",
        "is not a field of a sine reference (amplitude, omega, phase, offset)",
        id="final-option-on-sine",
    ),
]  # fmt: skip


def _not_used_argv(tmp_path: Path, command: str, body: str | None, extra: list[str]) -> list[str]:
    argv = [command, *extra, *(TINY_TUNE if command == "tune" else TINY)]
    if body is not None:
        (tmp_path / "x.toml").write_text(body, encoding="utf-8")
        argv += ["--config", str(tmp_path / "x.toml")]
    return [*argv, "--out", str(tmp_path / "out")]


@pytest.mark.parametrize(("command", "body", "extra", "name", "reason"), NOT_USED)
def test_what_the_command_does_not_use_is_one_warning_and_dropped(
    tmp_path, capsys, command, body, extra, name, reason
):
    status, err, _ = run_cli(capsys, *_not_used_argv(tmp_path, command, body, extra))
    name = name.format(file=tmp_path / "x.toml")
    assert status == 0, err
    assert err == [f"pdpso: warning: {name} {reason}; ignored"]
    # dropped: the run's experiment does not carry it
    reference = _summary(tmp_path / "out")["experiment"]["reference"]
    if "reference" in reason:
        field = name.rpartition("reference.")[2].removeprefix("--")
        assert field in ("amplitude", "omega", "final") and field not in reference


@pytest.mark.parametrize(("command", "body", "extra", "name", "reason"), NOT_USED)
def test_strict_refuses_what_the_command_does_not_use(
    tmp_path, capsys, command, body, extra, name, reason
):
    argv = [*_not_used_argv(tmp_path, command, body, extra), "--strict"]
    status, err, _ = run_cli(capsys, *argv)
    name = name.format(file=tmp_path / "x.toml")
    assert status == 2
    assert len(err) == 1 and err[0].startswith(f"pdpso: error: {name}: expected "), err
    assert "(--strict)" in err[0]
    assert not (tmp_path / "out" / "summary.json").exists()  # refused before the run


def test_the_warned_run_is_the_run_without_it(tmp_path, capsys):
    """A sine file with a stray ``final`` runs exactly as the file without it."""
    sine = '[reference]\nkind = "sine"\nomega = 2\n'
    (tmp_path / "a.toml").write_text(sine + "final = 3\n", encoding="utf-8")
    (tmp_path / "b.toml").write_text(sine, encoding="utf-8")
    for name in ("a", "b"):
        argv = ["simulate", "--config", tmp_path / f"{name}.toml", *TINY, "--out", tmp_path / name]
        assert run_cli(capsys, *argv)[0] == 0
    a, b = _summary(tmp_path / "a"), _summary(tmp_path / "b")
    assert a["experiment"] == b["experiment"] and a["rms"] == b["rms"]


@pytest.mark.parametrize("strict", [False, True])
@pytest.mark.parametrize(
    ("command", "body", "needle"),
    [
        ("simulate", "[psoo]\nn_particles = 5\n", "[psoo]"),
        ("simulate", '[reference]\nkind = "step"\namplitud = 1\n', "reference.amplitud"),
        ("tune", "[controller]\nkpp = 1\n", "controller.kpp"),
        ("tune", "[pso]\nflock = 1\n", "pso.flock"),
    ],
)
def test_a_typo_of_no_command_stays_an_error(tmp_path, capsys, strict, command, body, needle):
    (tmp_path / "x.toml").write_text(body, encoding="utf-8")
    argv = _not_used_argv(tmp_path, command, body, []) + ["--strict"] * strict
    status, err, _ = run_cli(capsys, *argv)
    assert status == 2 and len(err) == 1 and err[0].startswith("pdpso: error:"), err
    assert needle in err[0]


def test_an_option_of_no_command_stays_an_error(tmp_path, capsys):
    status, err, _ = run_cli(capsys, "tune", "--kpp", "1", "--out", tmp_path)
    assert status == 2 and len(err) == 1 and "unrecognized arguments: --kpp" in err[0]


def test_tune_help_does_not_list_the_controller_options(capsys):
    with pytest.raises(SystemExit):
        pdpso.cli.build_parser().parse_args(["tune", "--help"])
    text = capsys.readouterr().out
    assert "--kp " not in text and "--strict" in text and "--overwrite" in text


# ------------------------------------------------------------------------------ damaged inputs


def test_a_toml_file_that_is_not_utf8(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b"[arm]\nrobot = 'caf\xe9'\n")
    line = one_error(capsys, ["simulate", "--config", path, *TINY], str(path), "UTF-8")
    assert "byte 0xe9 at line 2" in line  # where the bad byte is


def test_a_checkpoint_that_is_a_folder(tmp_path, capsys):
    argv = ["tune", *TINY_TUNE, "--checkpoint", tmp_path, "--out", tmp_path / "o"]
    one_error(capsys, argv, "--checkpoint", str(tmp_path), "folder")


def test_resume_from_a_folder(tmp_path, capsys):
    argv = ["tune", *TINY_TUNE, "--resume", tmp_path, "--out", tmp_path / "o"]
    one_error(capsys, argv, "--resume", str(tmp_path), "folder")


def test_resume_from_a_missing_file(tmp_path, capsys):
    missing = tmp_path / "nothing.npz"
    argv = ["tune", *TINY_TUNE, "--resume", missing, "--out", tmp_path / "o"]
    one_error(capsys, argv, "--resume", str(missing), "no such file")


@pytest.mark.parametrize(
    "content",
    [b"", b"not a checkpoint\n", b"PK\x03\x04" + bytes(100)],
    ids=["empty", "text", "zip"],
)
def test_resume_from_a_damaged_checkpoint(tmp_path, capsys, content):
    ck = tmp_path / "swarm.npz"
    ck.write_bytes(content)
    argv = ["tune", *TINY_TUNE, "--resume", ck, "--checkpoint", ck, "--out", tmp_path / "o"]
    one_error(capsys, argv, "--resume", "swarm.npz")
    assert ck.read_bytes() == content


def test_resume_checks_come_before_the_search(tmp_path, capsys, monkeypatch):
    def no_search(*args, **kwargs):
        raise AssertionError("the search started")

    monkeypatch.setattr(pdpso, "tune", no_search)
    argv = ["tune", *TINY_TUNE, "--resume", tmp_path / "x.npz", "--out", tmp_path / "o"]
    one_error(capsys, argv, "--resume")


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory) -> Path:
    """A results folder of a short simulate run (result.npz and summary.json)."""
    out = tmp_path_factory.mktemp("run")
    assert (
        main(["simulate", "--t-final", "0.05", "--no-figures", "--out", str(out), "--overwrite"])
        == 0
    )
    return out


@pytest.mark.parametrize(
    "damage",
    [
        pytest.param(lambda data: b"", id="empty"),
        pytest.param(lambda data: data[: len(data) // 2], id="truncated"),
        pytest.param(lambda data: data[:300], id="truncated-header"),
        pytest.param(lambda data: b"PK\x03\x04" + bytes(200), id="corrupt-zip"),
        pytest.param(lambda data: b"not a result at all\n" * 10, id="text"),
    ],
)
def test_animate_a_damaged_result(saved_run, tmp_path, capsys, damage):
    bad = tmp_path / "result.npz"
    bad.write_bytes(damage((saved_run / "result.npz").read_bytes()))
    one_error(capsys, ["animate", bad], str(bad))
    assert not (tmp_path / "animation.html").exists()


def test_animate_beside_a_summary_that_is_not_utf8(saved_run, tmp_path, capsys):
    (tmp_path / "result.npz").write_bytes((saved_run / "result.npz").read_bytes())
    (tmp_path / "summary.json").write_bytes(b'{"arm": "\xff"}')
    one_error(capsys, ["animate", tmp_path], "summary.json")


def test_animate_into_an_html_path_that_is_a_folder(saved_run, tmp_path, capsys):
    one_error(capsys, ["animate", saved_run, "--html", tmp_path], "--html", "folder")


# ------------------------------------------------------------------ mutated experiment files
#: values put in place of a field's value: non-finite, negative, huge, tiny, wrong types
ODD_VALUES = [
    "nan", "inf", "-inf", "-1", "0", "-0.0", "1e308", "1e-300", "3", "0.5", "true", '"abc"',
    '""', '"pi/0"', '"5*pi"', '"nan"', "[]", "[nan, 1]", "[1, 2, 3]", "[[1, 2], [3, 4]]",
    '["a", 1]', "{ a = 1 }", "{}", "1979-05-27", "[inf, -inf]", "[-1, -1]", "9223372036854775807",
]  # fmt: skip
TABLES = ["arm", "plant", "reference", "simulation", "controller", "tuning", "pso", "friction"]


def _toml_value(x: float | int | str) -> str:
    if isinstance(x, str):
        return json.dumps(x)  # a JSON string is a TOML basic string (or a TOML error)
    text = repr(x)
    return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(text, text)


values = st.one_of(
    st.sampled_from(ODD_VALUES),
    st.floats(allow_nan=True, allow_infinity=True).map(_toml_value),
    st.integers(-(2**63), 2**63 - 1).map(_toml_value),
    st.text(max_size=8).map(_toml_value),
    st.lists(st.floats(-1e3, 1e3), max_size=3).map(lambda xs: f"[{', '.join(map(repr, xs))}]"),
)
mutation = st.one_of(
    st.tuples(st.just("drop"), st.integers(0, 100)),
    st.tuples(st.just("duplicate"), st.integers(0, 100)),
    st.tuples(st.just("replace"), st.integers(0, 100), values),
    st.tuples(st.just("rename"), st.integers(0, 100), st.sampled_from(TABLES)),
)


def _mutate(text: str, mutations: list[tuple]) -> str:
    """Apply line mutations to a TOML file: drop or duplicate a ``key = value`` line, replace
    its value, or rename a ``[table]`` header."""
    lines = text.splitlines()
    for op, index, *arg in mutations:
        keys = [i for i, line in enumerate(lines) if "=" in line and not line.startswith("#")]
        headers = [i for i, line in enumerate(lines) if line.startswith("[")]
        if op == "rename":
            if headers:
                lines[headers[index % len(headers)]] = f"[{arg[0]}]"
            continue
        if not keys:
            continue
        i = keys[index % len(keys)]
        if op == "drop":
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        else:
            lines[i] = f"{lines[i].partition('=')[0].strip()} = {arg[0]}"
    return "\n".join(lines) + "\n"


def test_a_huge_reference_does_not_hang(tmp_path, capsys):
    argv = ["simulate", "--reference", "sine", "--amplitude", "1e200", *TINY, "--out", tmp_path]
    with time_limit(5):
        status = main([str(a) for a in argv])
    assert status == 0 and "DIVERGED" in capsys.readouterr().out


@pytest.mark.slow
@settings(
    max_examples=600,
    deadline=10_000,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    base=st.sampled_from(["case1", "tune_paper"]),
    mutations=st.lists(mutation, min_size=1, max_size=3),
    strict=st.booleans(),
)
def test_a_mutated_experiment_file_is_a_clean_exit_or_one_error(base, mutations, strict):
    command = "tune" if base.startswith("tune") else "simulate"
    text = _mutate((EXAMPLES / f"{base}.toml").read_text(encoding="utf-8"), mutations)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{base}.toml"
        path.write_text(text, encoding="utf-8")
        argv = [command, "--config", str(path), "--out", f"{tmp}/out"]
        argv += (TINY_TUNE if command == "tune" else TINY) + ["--strict"] * strict
        out, err = io.StringIO(), io.StringIO()
        with time_limit(20), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # overflow in a divergence
                status = main(argv)
    lines = err.getvalue().splitlines()
    event(f"{command} exit {status}")
    note = f"{text}\n{argv}\nstatus {status}\n{err.getvalue()}"
    warned = [line for line in lines if line.startswith("pdpso: warning: ")]
    errors = [line for line in lines if not line.startswith("pdpso: warning: ")]
    if strict:
        assert not warned, note
    if status == 0:
        assert not errors, note
    else:
        assert status == 2 or (status == 1 and command == "tune"), note
        assert len(errors) == 1 and errors[0].startswith("pdpso: error: "), note
        assert lines[-1] == errors[0], note  # the warnings come first


# ------------------------------------------------------------------- what used to be ignored
def test_lock_applies_to_the_paper_arm(tmp_path, capsys):
    """--lock used to be dropped for the paper's arm (from_robot_data("paper") lost it)."""
    status, err, _ = run_cli(
        capsys, "simulate", "--lock", "joint2", "--t-final", "0.1", "--out", tmp_path / "r",
        "--no-figures",
    )  # fmt: skip
    assert status == 0, err
    summary = _summary(tmp_path / "r")
    assert summary["experiment"]["arm"]["locked_joints"] == {"joint2": 0.0}
    assert len(summary["rms"][0]) == 1


def test_a_tuning_where_every_gain_set_diverges_fails(tmp_path, capsys):
    """An all-diverged tuning used to exit 0 with "cost inf"."""
    cfg = tmp_path / "tight.toml"
    cfg.write_text("[simulation]\nt_final = 0.1\n[solver]\nbound = 1e-6\n", encoding="utf-8")
    status, err, _ = run_cli(
        capsys, "tune", "--config", cfg, "--iterations", "2", "--particles", "3",
        "--no-progress", "--no-figures", "--out", tmp_path / "r",
    )  # fmt: skip
    assert status == 1 and len(err) == 1, err
    assert "every gain set diverged" in err[0] and "beyond bound" in err[0], err
