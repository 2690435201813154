"""The value objects tune() takes: SearchSpace, Cost and RunOptions round-trip through their
dicts, refuse unknown keys and bad values by name; files of an earlier format are refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pdpso
from pdpso import Cost, RunOptions, SearchSpace
from pdpso.cli import main
from pdpso.exceptions import CheckpointError, ConfigError, UnknownOptionError
from pdpso.optimizers import checkpoint as checkpoints
from pdpso.optimizers.checkpoint import problem_fingerprint
from pdpso.paper.reproduce import TUNING_BOUNDS, tuning_experiment
from pdpso.tuning.tuner import TUNING_FORMAT

EXAMPLES = {
    SearchSpace: [
        SearchSpace(),
        SearchSpace(bounds={"kp": (1, 1000), "kd": (1, 100)}, sharing="shared"),
        SearchSpace(
            bounds={"omega": [(1, 50), (2, 60)], "zeta": (0.3, 2), "kappa": (0, 0.5)},
            sharing="per_joint",
            terms="pid",
        ),
    ],
    Cost: [
        Cost(),
        Cost(criterion="itae", effort_weight=1e-3, constraints="off", max_saturation=0.5),
        Cost(gain_margin=None, phase_margin=30.0, aggregate="cvar", alpha=0.75),
    ],
    RunOptions: [
        RunOptions(),
        RunOptions(checkpoint="a.npz", checkpoint_every=3, resume="b.npz", progress=True),
        RunOptions(early_stopping=False, nominal_gains={"kp": [400.0, 500.0], "kd": 40.0}),
    ],
}
CASES = [
    pytest.param(v, id=f"{type(v).__name__}-{i}")
    for vs in EXAMPLES.values()
    for i, v in enumerate(vs)
]
#: a bad value of each object's fields, and the name its error carries
BAD = [
    (SearchSpace, {"bounds": [1, 2]}, "bounds"),
    (SearchSpace, {"bounds": {"kp": (1, 10), "kd": (5, 1)}}, "bounds['kd']"),
    (SearchSpace, {"bounds": {"kp": (1, 10), "zeta": (0.3, 2)}}, "bounds"),
    (SearchSpace, {"sharing": "gains"}, "sharing"),
    (SearchSpace, {"terms": "pi"}, "terms"),
    (Cost, {"criterion": "objective"}, "criterion"),
    (Cost, {"effort_weight": "1e-3"}, "effort_weight"),
    (Cost, {"constraints": "hard"}, "constraints"),
    (Cost, {"max_saturation": 1.5}, "max_saturation"),
    (Cost, {"gain_margin": 0.5}, "gain_margin"),
    (Cost, {"phase_margin": 180.0}, "phase_margin"),
    (Cost, {"aggregate": "median"}, "aggregate"),
    (Cost, {"alpha": 1.0}, "alpha"),
    (RunOptions, {"checkpoint": 3}, "checkpoint"),
    (RunOptions, {"checkpoint_every": 0}, "checkpoint_every"),
    (RunOptions, {"progress": 1}, "progress"),
    (RunOptions, {"callback": "print"}, "callback"),
    (RunOptions, {"early_stopping": "yes"}, "early_stopping"),
    (RunOptions, {"nominal_gains": {"kp": 1.0}}, "nominal_gains"),
    (RunOptions, {"nominal_gains": {"kp": 1.0, "kd": np.nan}}, "nominal_gains['kd']"),
]


@pytest.mark.parametrize("value", CASES)
def test_round_trip(value):
    d = value.to_dict()
    assert json.loads(json.dumps(d)) == d  # JSON-ready
    again = type(value).from_dict(d)
    assert again == value
    assert again.to_dict() == d


@pytest.mark.parametrize("kind", [SearchSpace, Cost, RunOptions])
def test_from_dict_refuses_an_unknown_key(kind):
    with pytest.raises(UnknownOptionError) as info:
        kind.from_dict({**kind().to_dict(), "objective": "rms"})
    assert info.value.name == "objective" and "objective" in str(info.value)
    with pytest.raises(ConfigError):
        kind.from_dict([("terms", "pd")])


@pytest.mark.parametrize(("kind", "fields", "name"), BAD, ids=lambda x: str(x)[:40])
def test_a_bad_value_is_named(kind, fields, name):
    for make in (lambda: kind(**fields), lambda: kind.from_dict(fields)):
        with pytest.raises(ConfigError) as info:
            make()
        assert info.value.name == name


def test_defaults_are_stated_once():
    """The margins' defaults are the margins module's; max_saturation is Cost's alone."""
    from pdpso.tuning import margins

    cost = Cost()
    assert (cost.gain_margin, cost.phase_margin) == (margins.GAIN_MARGIN, margins.PHASE_MARGIN)
    assert cost.max_saturation == 0.01
    assert Cost(effort_weight=0) == Cost(effort_weight=0.0)  # one setting, one checkpoint


def test_space_resolves_sharing_and_default_bounds(tmp_path: Path):
    urdf = pdpso.model.write_planar_arm(tmp_path / "arm3.urdf", [1.0, 0.5, 0.2], [0.6, 0.4, 0.3])
    three = pdpso.Experiment(arm=pdpso.Arm.from_urdf(urdf), sampling=pdpso.sim.Sampling(rate=500.0))
    space = SearchSpace().resolve(three, 2.0)
    assert space.sharing == "per_joint"
    assert space.bounds == pdpso.tuning.default_bounds(three, gain_margin=2.0)
    assert space.layout(3).labels()[:3] == ["omega[0]", "omega[1]", "omega[2]"]
    with pytest.raises(ConfigError, match="resolved"):
        SearchSpace().layout(3)


def test_cost_margins_only_under_sampled_penalised_control():
    exp = tuning_experiment()
    assert Cost().margins(exp) == (None, None)  # continuous control
    sampled = exp.replace(sampling=pdpso.sim.Sampling(rate=500.0))
    assert Cost().margins(sampled) == (2.0, 45.0)
    assert Cost(constraints="off").margins(sampled) == (None, None)


def test_seeded_gains_are_those_before_the_value_objects():
    """The paper's tuning problem with a 10 x 10 swarm, seed 0, gives the gains the flat-keyword
    tune() gave on this machine (bit for bit there; recorded at the printed precision)."""
    found = pdpso.tune(
        tuning_experiment(),
        SearchSpace(bounds=TUNING_BOUNDS),
        optimizer=pdpso.PSOConfig(n_particles=10, iterations=10, seed=0),
    )
    assert found.gains["kp"] == pytest.approx([999.6554397172189] * 2, rel=1e-9)
    assert found.gains["kd"] == pytest.approx([32.324541325551024] * 2, rel=1e-9)
    assert found.cost == pytest.approx(0.15782515402691466, rel=1e-9)


def test_a_checkpoint_of_an_earlier_format_is_refused(tmp_path: Path):
    exp = tuning_experiment().replace(t_final=0.2)
    path = tmp_path / "run.npz"
    cfg = pdpso.PSOConfig(n_particles=4, iterations=2, seed=0)
    space = SearchSpace(bounds=TUNING_BOUNDS)
    pdpso.tune(exp, space, optimizer=cfg, run=RunOptions(checkpoint=path, checkpoint_every=1))
    arrays, meta = checkpoints.read(path)
    assert meta["problem"]["format"] == TUNING_FORMAT
    problem = {**meta["problem"], "format": "pdpso.tuning.problem/1"}
    meta = {**meta, "problem": problem, "problem_fingerprint": problem_fingerprint(problem)}
    checkpoints.write(path, arrays, {k: v for k, v in meta.items() if k != "format"})
    with pytest.raises(CheckpointError) as info:
        pdpso.tune(exp, space, optimizer=cfg, run=RunOptions(resume=path))
    message = str(info.value)
    assert len(message.splitlines()) == 1
    assert "'pdpso.tuning.problem/1'" in message and str(path) in message
    assert "another pdpso" in message


def test_a_summary_of_an_earlier_format_is_refused(tmp_path: Path, capsys):
    old = tmp_path / "summary.json"
    old.write_text(json.dumps({"experiment": {}, "controller": {"kp": 1.0, "kd": 1.0}}))
    assert main(["simulate", "--from", str(old), "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "--from" in lines[0]
    assert "'pdpso.summary/1'" in lines[0] and "earlier pdpso" in lines[0]


def test_a_setting_given_flat_says_where_it_belongs():
    """A new user's flat keyword is refused, and the error names the value object it goes in."""
    exp = tuning_experiment()
    cases = {
        "bounds": "pdpso.SearchSpace(bounds=...)",
        "gain_margin": "cost=pdpso.Cost(gain_margin=...)",
        "checkpoint": "run=pdpso.RunOptions(checkpoint=...)",
        "t_final": "experiment.replace(t_final=...)",
        "integrator": "experiment.replace(solver=experiment.solver.replace(integrator=...))",
    }
    for key, where in cases.items():
        with pytest.raises(UnknownOptionError) as info:
            pdpso.tune(exp, **{key: 1})
        assert info.value.name == key and where in str(info.value)
    with pytest.raises(UnknownOptionError, match=r"sampling=experiment\.sampling\.replace"):
        pdpso.simulate(exp, pdpso.ComputedTorque(1.0, 1.0), rate=500.0)
