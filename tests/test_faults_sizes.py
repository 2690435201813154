"""Hostile sizes and values: a setting whose arrays would not fit in memory is refused before
anything is allocated, naming the setting and the memory it would need; empty names, counts
given as strings, floats or bools are refused naming the field; every option of ``pdpso
simulate`` and ``pdpso tune`` given a hostile value ends in success or one error line."""

from __future__ import annotations

import argparse
import contextlib
import io
import pickle
import re
import warnings

import pytest
from clirun import one_error, time_limit
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pdpso
from pdpso import memory
from pdpso.cli import main
from pdpso.cli.parser import build_parser
from pdpso.exceptions import MemoryCapError
from pdpso.optimizers import CMAESConfig, DEConfig
from pdpso.sim import Sampling, Solver
from pdpso.sim.sizes import check_memory
from pdpso.tuning.scenarios import Scenarios

TINY = ["--t-final", "0.01", "--no-figures"]
TINY_TUNE = [*TINY, "--iterations", "1", "--particles", "2", "--no-progress"]
#: "... would need 72 GB": the memory figure every refusal states
NEED = re.compile(r"would need ([0-9.e+]+|inf) (bytes|kB|MB|GB|TB)")


@pytest.fixture
def cap(monkeypatch):
    """A fixed memory cap (the tests must not depend on this machine's memory)."""
    monkeypatch.setenv(memory.ENV, "1GB")


@pytest.fixture(scope="module")
def arm():
    return pdpso.paper_arm()


def _refused(error: pytest.ExceptionInfo, name: str) -> None:
    assert isinstance(error.value, pdpso.ConfigError) and isinstance(error.value, MemoryError)
    assert error.value.name == name, str(error.value)
    assert NEED.search(str(error.value)) and "1 GB" in str(error.value), str(error.value)


# ------------------------------------------------------------------- the memory cap
@pytest.mark.parametrize(
    ("text", "n_bytes"), [("512MB", 512e6), ("1.5 GiB", 1.5 * 2**30), ("1000", 1e3), ("2gb", 2e9)]
)
def test_the_cap_reads_amounts_with_units(monkeypatch, text, n_bytes):
    monkeypatch.setenv(memory.ENV, text)
    assert memory.cap()[0] == n_bytes


@pytest.mark.parametrize("text", ["abc", "", "-1GB", "0", "5 parsecs"])
def test_a_bad_cap_is_refused_naming_the_variable(monkeypatch, text):
    monkeypatch.setenv(memory.ENV, text)
    with pytest.raises(pdpso.ConfigError, match=memory.ENV):
        memory.cap()


def test_without_the_variable_the_cap_is_a_share_of_this_machine(monkeypatch):
    monkeypatch.delenv(memory.ENV, raising=False)
    limit, source = memory.cap()
    assert 0 < limit and "machine" in source and memory.ENV in source


# ------------------------------------------------------------------- each setting that sizes
@pytest.mark.parametrize(
    ("settings", "name"),
    [
        ({"dt": 1e-300}, "dt"),
        ({"dt": 5e-324}, "dt"),  # t_final / dt overflows to inf: no OverflowError
        ({"t_final": 1e5, "dt": 1e-4}, "dt"),
        ({"t_final": 1e6}, "t_final"),
        ({"t_final": 1e300}, "t_final"),
    ],
)
def test_a_grid_beyond_the_cap_is_refused_when_the_experiment_is_built(cap, arm, settings, name):
    with pytest.raises(MemoryCapError) as error:
        pdpso.Experiment(arm, **settings)
    _refused(error, name)


def test_a_delay_buffer_beyond_the_cap_is_refused(cap, arm):
    with pytest.raises(pdpso.ConfigError) as error:  # or Sampling's own bound, if lower
        pdpso.Experiment(arm, sampling=Sampling(rate=1000, delay=10**11))
    assert error.value.name == "sampling.delay"


def test_a_batch_of_delay_buffers_beyond_the_cap_names_the_delay(cap, arm):
    exp = pdpso.Experiment(arm, t_final=0.5, sampling=Sampling(rate=1000, delay=100))
    with pytest.raises(MemoryCapError) as error:  # 700 000 buffers of 101 × 2 floats: 1.1 GB
        check_memory(exp, 700_000, record=False)
    _refused(error, "sampling.delay")


def test_recorded_trajectories_beyond_the_cap_are_refused_before_the_run(cap, arm):
    exp = pdpso.Experiment(arm, t_final=5.0)
    gains = pdpso.ComputedTorque(kp=[[100.0, 100.0]] * 3000, kd=[[20.0, 20.0]] * 3000)
    with pytest.raises(MemoryCapError) as error:  # 3000 × 5001 × 2 × 12 floats: 2.9 GB
        pdpso.simulate(exp, gains)
    _refused(error, "record")
    check_memory(exp, 3000, record=False)  # the same batch, not recorded, fits


def test_a_swarm_beyond_the_cap_is_refused_by_its_settings(cap):
    with pytest.raises(MemoryCapError) as error:
        pdpso.PSOConfig(n_particles=10**9)
    _refused(error, "n_particles")


def test_recorded_positions_beyond_the_cap_name_the_iterations(cap):
    with pytest.raises(MemoryCapError) as error:
        pdpso.PSOConfig(iterations=10**9, record_positions=True)
    _refused(error, "iterations")


@pytest.mark.parametrize("kind", [DEConfig, CMAESConfig])
def test_a_population_beyond_the_cap_is_refused(cap, kind):
    with pytest.raises(MemoryCapError) as error:
        kind(population_size=10**9, max_evaluations=None, iterations=1)
    _refused(error, "population_size")


def test_a_swarm_whose_simulations_exceed_the_cap_is_refused_before_the_search(cap, arm):
    exp = pdpso.Experiment(arm, t_final=0.01)
    search = pdpso.PSOConfig.paper(n_particles=10**6, iterations=2)  # its own arrays fit
    calls = []
    with pytest.raises(MemoryCapError) as error:
        pdpso.tune(exp, optimizer=search, run=pdpso.RunOptions(callback=calls.append))
    _refused(error, "n_particles")
    assert calls == []  # no iteration ran


def test_scenarios_beyond_the_cap_are_refused(cap, arm):
    with pytest.raises(MemoryCapError) as error:
        Scenarios(pdpso.Experiment(arm, t_final=0.01), n=10**4)
    _refused(error, "n")


def test_a_refusal_raised_in_a_worker_comes_back_whole(cap, arm):
    exp = pdpso.Experiment(arm, t_final=5.0)
    with pytest.raises(MemoryCapError) as error:
        check_memory(exp, 3000, record=True)
    back = pickle.loads(pickle.dumps(error.value))  # as a worker process sends it
    assert type(back) is MemoryCapError and str(back) == str(error.value)
    assert (back.name, back.expected, back.got) == ("record", error.value.expected, error.value.got)


@pytest.mark.parametrize(
    ("command", "argv", "needle"),
    [
        ("simulate", ["--dt", "1e-300"], "--dt (simulation.dt)"),
        ("simulate", ["--t-final", "1e5", "--dt", "1e-4"], "--dt (simulation.dt)"),
        ("tune", ["--particles", "1000000000"], "--particles (pso.n_particles)"),
        ("tune", ["--particles", "1000000"], "--particles (pso.n_particles)"),
        ("tune", ["--robust", "--scenarios", "100000"], "--scenarios (n)"),
    ],
)
def test_the_command_line_names_the_option_and_the_memory(
    cap, tmp_path, capsys, command, argv, needle
):
    base = TINY_TUNE if command == "tune" else TINY
    base = [a for a in base if a not in ("--particles", "2")] if "--particles" in argv else base
    line = one_error(capsys, [command, *base, *argv, "--out", tmp_path / "out"], needle)
    assert NEED.search(line) and memory.ENV in line
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------- strict values
@pytest.mark.parametrize(
    ("table", "name"),
    [
        ({"arm": {"robot": ""}}, "arm.robot"),
        ({"arm": {"robot": "  "}}, "arm.robot"),
        ({"plant": {"robot": ""}}, "plant.robot"),
        ({"arm": {"urdf": ""}}, "arm.urdf"),
        ({"arm": {"robot": "paper", "tool_frame": ""}}, "arm.tool_frame"),
        ({"arm": {"robot": "paper", "name": ""}}, "arm.name"),
        ({"arm": {"robot": "paper", "locked_joints": [""]}}, "arm.locked_joints"),
        ({"arm": {"urdf": "arm.urdf", "package_dirs": [""]}}, "arm.package_dirs"),
        ({"sampling": {"rate": 1000, "delay": "3"}}, "sampling.delay"),
        ({"sampling": {"rate": 1000, "delay": 2.0}}, "sampling.delay"),
        ({"sampling": {"rate": 1000, "delay": True}}, "sampling.delay"),
        ({"sampling": {"rate": 1000, "encoder_noise": 1e-3, "noise_seed": "1"}}, "noise_seed"),
        ({"solver": {"integrator": "rk4", "substeps": "2"}}, "solver.substeps"),
        ({"solver": {"rtol": 1e300}}, "solver.rtol"),
        ({"simulation": {"check_limits": ""}}, "simulation.check_limits"),
    ],
)
def test_an_experiment_table_refuses_empty_names_and_counts_that_are_no_integers(table, name):
    with pytest.raises(pdpso.ConfigError) as error:
        pdpso.Experiment.from_dict(table)
    assert error.value.name.endswith(name), str(error.value)


@pytest.mark.parametrize(
    "make",
    [
        lambda: pdpso.Arm.from_urdf(""),
        lambda: pdpso.Arm.from_robot_data("paper", tool_frame=""),
        lambda: pdpso.Arm.from_robot_data(""),
        lambda: Sampling(rate=1000, delay="3"),
        lambda: Solver(integrator="rk4", substeps=2.0),
        lambda: pdpso.PSOConfig(n_particles="20"),
        lambda: pdpso.PSOConfig(iterations=-3),
        lambda: pdpso.PSOConfig(n_particles=True),
        lambda: pdpso.RunOptions(checkpoint=""),
    ],
)
def test_the_api_refuses_them_too(make):
    with pytest.raises(pdpso.PdpsoError):
        make()


@pytest.mark.parametrize(
    ("command", "body", "needle"),
    [
        ("simulate", 'robot = ""', "arm.robot: expected a robot name, a non-empty string"),
        ("simulate", 'robot = "paper"\ntool_frame = ""', "arm.tool_frame"),
        ("tune", "[pso]\niterations = -3", "pso.iterations: expected an integer >= 1, got -3"),
        ("tune", '[pso]\nn_particles = "20"', "pso.n_particles: expected an integer >= 2"),
        ("tune", "[pso]\nn_particles = true", "pso.n_particles"),
        ("simulate", "[sampling]\nrate = 1000\ndelay = 2.5", "sampling.delay"),
    ],
)
def test_an_experiment_file_names_the_field(tmp_path, capsys, command, body, needle):
    text = body if body.startswith("[") else f"[arm]\n{body}"
    (tmp_path / "x.toml").write_text(text + "\n", encoding="utf-8")
    argv = [command, "--config", tmp_path / "x.toml", "--out", tmp_path / "out", *TINY]
    one_error(capsys, argv + ["--no-progress"] * (command == "tune"), needle)


@pytest.mark.parametrize(
    "option", ["--robot", "--urdf", "--out", "--lock", "--package-dir", "--config"]
)
def test_an_empty_name_option_is_refused(tmp_path, capsys, option):
    one_error(capsys, ["simulate", *TINY, "--out", tmp_path / "out", option, ""], option)
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------- every option, hostile values
HOSTILE = ["", "-3", "nan", "1e300", "abc", "0", "1" + "0" * 20]
#: what a hostile value may legitimately make a long run of (a request, not a fault)
LONG = {("tune", "--iterations", HOSTILE[-1])}
#: options left out: --scheduler connects to the address given
LEFT_OUT = {"--scheduler"}


def _options(command: str) -> list[str]:
    """The options of ``command`` that take a value, from the parser itself."""
    parser = build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    actions = sub.choices[command]._actions
    return sorted(
        a.option_strings[-1]
        for a in actions
        if a.option_strings and a.nargs != 0 and a.option_strings[-1] not in LEFT_OUT
    )


cases = st.sampled_from(["simulate", "tune"]).flatmap(
    lambda command: st.tuples(
        st.just(command), st.sampled_from(_options(command)), st.sampled_from(HOSTILE)
    )
)


@pytest.mark.slow
@settings(
    max_examples=120,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(case=cases)
def test_a_hostile_option_value_is_a_clean_exit_or_one_error(tmp_path_factory, case):
    command, option, value = case
    if case in LONG:
        return
    tmp = tmp_path_factory.mktemp("run")
    base = list(TINY_TUNE if command == "tune" else TINY)
    if option in base:
        del base[base.index(option) : base.index(option) + 2]
    out = [] if option == "--out" else ["--out", str(tmp / "out")]
    argv = [command, *base, *out, f"{option}={value}"]
    stdout, stderr = io.StringIO(), io.StringIO()
    with time_limit(20), contextlib.chdir(tmp), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow in a divergence
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                status = main(argv)
            except SystemExit as e:  # argparse's usage errors
                status = e.code
    lines = stderr.getvalue().splitlines()
    errors = [line for line in lines if not line.startswith("pdpso: warning: ")]
    note = f"{argv}\nstatus {status}\n{stderr.getvalue()}"
    assert "Traceback" not in stdout.getvalue() + stderr.getvalue(), note
    if status == 0:
        assert not errors, note
    else:  # 1: a tuning that ran and found no gains (every gain set diverged)
        assert status == 2 or (status == 1 and command == "tune"), note
        assert len(errors) == 1 and errors[0].startswith("pdpso: error: "), note
