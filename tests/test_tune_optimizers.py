"""`tune(optimizer=...)`: every optimiser on the batched closed-loop cost, with exact early
stopping, checkpoints and resumes, and the command line's --optimizer."""

from __future__ import annotations

import json

import numpy as np
import pytest
from clirun import one_error, run_cli

import pdpso
from pdpso import paper
from pdpso.exceptions import CheckpointError, ConfigError, TuningInterrupted

SPACE = pdpso.SearchSpace(bounds=paper.TUNING_BOUNDS)


@pytest.fixture(scope="module")
def step() -> pdpso.Experiment:
    return paper.tuning_experiment().replace(t_final=1.0)


OPTIMIZERS = {
    "pso": pdpso.PSOConfig(n_particles=8, iterations=8, seed=0),
    "cmaes": pdpso.CMAESConfig(population_size=8, restarts=2, max_evaluations=64, seed=0),
    "de": pdpso.DEConfig(population_size=8, max_evaluations=64, seed=0),
}


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_every_optimizer_tunes_with_exact_early_stopping(step, name):
    cfg = OPTIMIZERS[name]
    fast = pdpso.tune(step, SPACE, optimizer=cfg)
    full = pdpso.tune(step, SPACE, optimizer=cfg, run=pdpso.RunOptions(early_stopping=False))
    assert fast.search.method == name and not hasattr(fast, "pso")
    assert fast.cost == full.cost and np.array_equal(fast.gains["kp"], full.gains["kp"])
    assert np.array_equal(fast.search.history.best, full.search.history.best)
    if name == "cmaes":
        assert fast.early_stopped == 0  # it ranks every candidate: nothing may stop early
    else:
        assert fast.early_stopped > 0
    assert fast.config["optimizer"]["method"] == name
    assert fast.search.n_evaluations <= 64
    # the search's best is the experiment's cost of those gains
    rerun = pdpso.simulate(fast.experiment, fast.controller(), record=False)
    assert rerun.rms().sum() == fast.cost


@pytest.mark.parametrize("name", ["cmaes", "de"])
def test_tuning_checkpoints_resume_for_every_optimizer(step, name, tmp_path):
    cfg = OPTIMIZERS[name]
    plain = pdpso.tune(step, SPACE, optimizer=cfg)
    path = tmp_path / "run.npz"

    def stop(info):
        if info.iteration == 3:
            raise KeyboardInterrupt

    with pytest.raises(TuningInterrupted) as e:
        run = pdpso.RunOptions(checkpoint=path, checkpoint_every=2, callback=stop)
        pdpso.tune(step, SPACE, optimizer=cfg, run=run)
    assert e.value.checkpoint == path
    resumed = pdpso.tune(step, SPACE, optimizer=cfg, run=pdpso.RunOptions(resume=path))
    assert resumed.cost == plain.cost and np.array_equal(resumed.gains["kd"], plain.gains["kd"])
    assert resumed.search.n_evaluations == plain.search.n_evaluations
    other = "de" if name == "cmaes" else "cmaes"
    with pytest.raises(CheckpointError, match="another problem"):
        run = pdpso.RunOptions(resume=path)
        pdpso.tune(step, SPACE, optimizer=OPTIMIZERS[other], run=run)


def test_optimizer_arguments_are_checked(step):
    with pytest.raises(ConfigError, match="optimizer"):
        pdpso.tune(step, SPACE, optimizer="nelder-mead")
    with pytest.raises(ConfigError, match="optimizer"):
        pdpso.tune(step, SPACE, optimizer=42)
    with pytest.raises(ConfigError, match="polish"):
        scenarios = pdpso.Scenarios(step, n=2)
        pdpso.tune(step, SPACE, scenarios=scenarios, polish=True)
    # a method name is that method's defaults; None and "pso" are PSOConfig()
    from pdpso.tuning.tuner import _search_settings

    assert _search_settings(None) == _search_settings("pso") == pdpso.PSOConfig()
    assert _search_settings("de") == pdpso.DEConfig()


def test_the_command_line_swarm_is_the_api_s_default_with_its_fields_set():
    """One set of search defaults: --particles 20 --iterations 20 --seed 0 is
    PSOConfig(n_particles=20, iterations=20, seed=0), not the paper's swarm (walls flip
    velocities) with those fields, which found no feasible gain set for Panda at that budget."""
    from pdpso.cli import config
    from pdpso.cli.parser import build_parser
    from pdpso.cli.tuning import _tune_config

    args = build_parser().parse_args(
        ["tune", "--particles", "20", "--iterations", "20", "--seed", "0"]
    )
    pso = config.pso_config(_tune_config(args))
    assert pso == pdpso.PSOConfig(n_particles=20, iterations=20, seed=0)
    assert pso != pdpso.PSOConfig.paper(n_particles=20, iterations=20, seed=0)


SMALL = ["--t-final", "1", "--no-figures", "--seed", "0", "--no-progress"]


def test_cli_optimizer(tmp_path, capsys):
    out = tmp_path / "de"
    status, err, text = run_cli(
        capsys, "tune", "--optimizer", "de", "--evaluations", "60", "--out", out, *SMALL
    )
    assert status == 0, err
    summary = json.loads((out / "summary.json").read_text())
    tuning = summary["tuning"]
    assert tuning["search"]["method"] == "de" and tuning["config"]["optimizer"]["method"] == "de"
    assert tuning["search"]["n_evaluations"] <= 60
    assert tuning["config"]["optimizer"]["settings"]["max_evaluations"] == 60
    assert "best kp" in text


def test_cli_swarm_options_need_pso(tmp_path, capsys):
    one_error(
        capsys,
        ["tune", "--optimizer", "cmaes", "--particles", "5", "--out", tmp_path / "x", *SMALL],
        "--particles",
        "--optimizer pso",
    )
    one_error(
        capsys,
        ["tune", "--evaluations", "50", "--out", tmp_path / "y", *SMALL],
        "--evaluations",
    )
    one_error(
        capsys,
        ["tune", "--optimizer", "de", "--restarts", "2", "--out", tmp_path / "z", *SMALL],
        "--restarts",
    )
