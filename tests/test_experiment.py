"""Tests of ``pdpso.sim.experiment``: one validated object for a run's settings, and its round
trip."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import json
from pathlib import Path

import numpy as np
import pytest

import pdpso
from pdpso import ComputedTorque, ConfigError, Experiment
from pdpso.exceptions import ShapeError, UnknownOptionError
from pdpso.sim import Sampling, Sine, Solver, Step
from pdpso.sim.experiment import FORMAT

CASE1 = Sine(amplitude=[1, 1], omega=[1, 1], phase=[0, np.pi / 2])


@pytest.fixture(scope="module")
def arm() -> pdpso.Arm:
    return pdpso.paper_arm()


def _same_run(a: pdpso.SimResult, b: pdpso.SimResult) -> None:
    for name in ("q", "v", "tau", "q_des", "sq_error", "diverged"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


# ---------------------------------------------------------------------- defaults, stated once
def test_defaults(arm):
    exp = Experiment(arm=arm)
    assert isinstance(exp.reference, Step)
    np.testing.assert_array_equal(exp.reference.final, [1.0, 1.0])
    np.testing.assert_array_equal(exp.initial_q, [0.0, 0.0])
    np.testing.assert_array_equal(exp.initial_v, [0.0, 0.0])
    assert (exp.t_final, exp.dt, exp.n_samples) == (5.0, 1e-3, 5000)
    assert exp.solver == Solver() and exp.sampling == Sampling()
    assert exp.integrator == "adaptive" and exp.tolerance == (3e-5, "position")
    solver = exp.solver
    assert (solver.rtol, solver.atol, solver.bound, solver.substeps) == (None, 1e-8, 1e4, 1)
    assert (exp.sampling.rate, exp.sampling.delay, exp.sampling.noise_seed) == ("arm", 0, 0)
    assert exp.torque_limit == "urdf" and exp.actuator_limit().tolist() == [np.inf, np.inf]
    assert not exp.kinks and exp.replace(torque_limit=150.0).tolerance == (3e-6, "state")
    sampled = exp.replace(torque_limit=150.0, sampling=Sampling(rate=500.0))
    assert sampled.tolerance == (3e-5, "position")
    assert exp.plant is None and exp.true_plant is arm
    assert exp.replace(torque_limit=None).actuator_limit() is None
    assert exp.rate is None and exp.control_period is None


def test_simulate_takes_only_an_experiment(arm):
    """One form: simulate(experiment, controller, *, record, integrals, early_stop, batch)."""
    ctrl = ComputedTorque(100.0, 20.0)
    with pytest.raises(ConfigError) as info:
        pdpso.simulate(arm, ctrl)
    assert info.value.name == "experiment"
    exp = Experiment(arm=arm, t_final=0.1)
    with pytest.raises(UnknownOptionError, match="'t_final'"):
        pdpso.simulate(exp, ctrl, t_final=1.0)
    with pytest.raises(TypeError):
        pdpso.simulate(exp, ctrl, CASE1)  # no positional settings


def test_settings_beside_an_experiment_are_refused(arm):
    exp = Experiment(arm=arm, t_final=0.1)
    with pytest.raises(UnknownOptionError):
        pdpso.tune(exp, t_final=1.0)  # tune takes the experiment's settings inside it only


# ---------------------------------------------------------------------- frozen, validated once
def test_frozen_and_inputs_copied(arm):
    q0 = np.array([0.5, 0.0])
    exp = Experiment(arm=arm, q0=q0)
    q0[0] = 9.0
    assert exp.q0[0] == 0.5
    with pytest.raises(ValueError):
        exp.q0[0] = 1.0  # read-only
    with pytest.raises(dataclasses.FrozenInstanceError):
        exp.t_final = 1.0  # type: ignore[misc]


def test_replace_validates_and_keeps_the_rest(arm):
    exp = Experiment(arm=arm, reference=CASE1, t_final=2.0, q0=[0.5, 0])
    fast = exp.replace(sampling=exp.sampling.replace(rate=500.0))
    assert fast.sampling.rate == 500.0 and fast.rate == 500.0 and fast.t_final == 2.0
    assert fast.reference is exp.reference and fast.solver is exp.solver
    np.testing.assert_array_equal(fast.q0, [0.5, 0.0])
    assert exp.sampling.rate == "arm" and exp.rate is None  # the paper's arm: continuous
    rk4 = exp.replace(solver=exp.solver.replace(integrator="rk4"))
    assert rk4.solver == Solver(integrator="rk4") and rk4.sampling is exp.sampling
    with pytest.raises(ConfigError) as info:
        exp.replace(dt=-1.0)
    assert info.value.name == "dt"
    with pytest.raises(UnknownOptionError) as err:
        exp.replace(step_size=1e-3)
    assert isinstance(err.value, TypeError) and "t_final" in str(err.value)


def _plant_with_other_joints(tmp_path: Path) -> pdpso.Arm:
    return pdpso.Arm.from_urdf(
        pdpso.model.write_planar_arm(tmp_path / "a.urdf", [1.0, 1.0], [1.0, 1.0], name="x")
    )


@pytest.mark.parametrize(
    ("changes", "error", "name"),
    [
        ({"t_final": 0.0105}, ConfigError, "t_final"),
        ({"t_final": "5"}, ConfigError, "t_final"),
        ({"dt": float("nan")}, ConfigError, "dt"),
        ({"q0": [0.0, 0.0, 0.0]}, ShapeError, "q0"),
        ({"v0": [[0.0, "a"]]}, ConfigError, "v0"),
        ({"q0": np.zeros((3, 2)), "v0": np.zeros((4, 2))}, ShapeError, "q0, v0"),
        ({"reference": Sine(n=3)}, ShapeError, "reference"),
        ({"reference": 3.0}, ConfigError, "reference"),
        (
            {"disturbance": pdpso.sim.SineDisturbance([1, 2, 3], omega=1.0)},
            ShapeError,
            "disturbance.amplitude",
        ),
        ({"friction": pdpso.sim.Friction(viscous=[1, 2, 3])}, ShapeError, "friction.viscous"),
        ({"friction": "sticky"}, ConfigError, "friction"),
        ({"disturbance": 5}, ConfigError, "disturbance"),
        ({"torque_limit": [1.0, 2.0, 3.0]}, ShapeError, "torque_limit"),
        ({"torque_limit": -1.0}, ConfigError, "torque_limit"),
        ({"torque_limit": float("nan")}, ConfigError, "torque_limit"),
        ({"torque_limit": "max"}, ConfigError, "torque_limit"),
        ({"sampling": {"rate": 500.0}}, ConfigError, "sampling"),
        ({"solver": "rk4"}, ConfigError, "solver"),
        ({"plant": "ur5"}, ConfigError, "plant"),
    ],
)
def test_bad_settings_name_the_field(arm, changes, error, name):
    with pytest.raises(error) as info:
        Experiment(arm=arm, **changes)
    assert info.value.name == name


@pytest.mark.parametrize(
    ("kind", "changes", "name"),
    [
        (Sampling, {"rate": -5.0}, "sampling.rate"),
        (Sampling, {"rate": "robot"}, "sampling.rate"),
        (Sampling, {"delay": -1}, "sampling.delay"),
        (Sampling, {"delay": 1.5}, "sampling.delay"),
        (Sampling, {"rate": None, "delay": 1}, "sampling.delay"),
        (Sampling, {"rate": None, "encoder_noise": 1e-4}, "sampling.encoder_noise"),
        (Sampling, {"encoder_resolution": 0.0}, "sampling.encoder_resolution"),
        (Sampling, {"noise_seed": -1}, "sampling.noise_seed"),
        (Sampling, {"rate": 200.0, "velocity_cutoff": 100.0}, "sampling.velocity_cutoff"),
        (Solver, {"integrator": "euler"}, "solver.integrator"),
        (Solver, {"error_control": "speed"}, "solver.error_control"),
        (Solver, {"rtol": 0.0}, "solver.rtol"),
        (Solver, {"atol": float("inf")}, "solver.atol"),
        (Solver, {"max_step": 0.0}, "solver.max_step"),
        (Solver, {"substeps": 1.5}, "solver.substeps"),
        (Solver, {"substeps": True}, "solver.substeps"),
        (Solver, {"bound": -1.0}, "solver.bound"),
        (Solver, {"bound": float("nan")}, "solver.bound"),
    ],
)
def test_bad_sampling_and_solver_fields_are_named(kind, changes, name):
    with pytest.raises(ConfigError) as info:
        kind(**changes)
    assert info.value.name == name


@pytest.mark.parametrize(
    ("sampling", "name"),
    [
        (Sampling(rate=30.0), "sampling.rate"),  # a period that is not a multiple of dt
        (Sampling(delay=2), "sampling.delay"),  # the paper's arm: continuous
        (Sampling(encoder_noise=1e-4), "sampling.encoder_noise"),
    ],
)
def test_sampling_is_checked_against_the_arm_and_the_grid(arm, sampling, name):
    with pytest.raises(ConfigError) as info:
        Experiment(arm=arm, sampling=sampling)
    assert info.value.name == name


def test_value_objects_round_trip_and_refuse_unknown_keys():
    for obj in (
        Sampling(rate=None),
        Sampling(rate=200.0, delay=2, encoder_noise=1e-4, noise_seed=3, velocity_cutoff=50.0),
        Solver(integrator="rk4", substeps=3, bound=np.inf),
        Solver(rtol=1e-7, error_control="state", max_step=0.01),
    ):
        text = json.dumps(obj.to_dict(), allow_nan=False)
        assert type(obj).from_dict(json.loads(text)) == obj
    assert Sampling(rate=None).to_dict()["rate"] == "continuous"
    for kind in (Sampling, Solver):
        with pytest.raises(UnknownOptionError, match="'speed'"):
            kind.from_dict({"speed": 1})
        with pytest.raises(UnknownOptionError):
            kind().replace(speed=1)
    assert repr(Solver(integrator="rk4")) == "Solver(integrator='rk4')"


def test_plant_must_have_the_same_joints(arm, tmp_path):
    with pytest.raises(ShapeError) as info:
        Experiment(arm=arm, plant=pdpso.Arm.from_robot_data("ur5"))
    assert info.value.name == "plant"


def test_reference_returning_nan_is_named():
    arm = pdpso.paper_arm()
    with pytest.raises(ConfigError) as info:
        Experiment(arm=arm, reference=lambda t: (np.full((*np.shape(t), 2), np.nan),) * 3)
    assert info.value.name == "reference"


# ---------------------------------------------------------------------- limits
def test_actuator_and_controller_limits_combine(arm):
    exp = Experiment(arm=arm, torque_limit=[40.0, np.inf], t_final=1.0)
    res = pdpso.simulate(exp, ComputedTorque(400.0, 40.0, torque_limit=[100.0, 12.0]))
    np.testing.assert_allclose(np.abs(res.tau[0]).max(axis=0), [40.0, 12.0])
    free = pdpso.simulate(exp.replace(torque_limit=None), ComputedTorque(400.0, 40.0))
    assert np.all(np.abs(free.tau[0]).max(axis=0) > [40.0, 12.0])


def test_urdf_limits_and_unlimited_joints(arm):
    exp = Experiment(arm=arm, torque_limit="urdf")
    effort = arm.effort_limits
    np.testing.assert_array_equal(exp.actuator_limit(), np.where(effort > 0, effort, np.inf))


# ---------------------------------------------------------------------- to_dict / from_dict
def _round_trip(exp: Experiment) -> Experiment:
    text = json.dumps(exp.to_dict(), allow_nan=False)  # strict JSON, as in summary.json
    back = Experiment.from_dict(json.loads(text))
    assert back.to_dict() == exp.to_dict()
    assert back.fingerprint() == exp.fingerprint()
    return back


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"reference": CASE1, "q0": [0.5, 0.0], "v0": [0.1, 0.1], "t_final": 1.0},
        {
            "reference": Sine([1, 1], [1, 1]),
            "disturbance": pdpso.sim.SineDisturbance([0.4, 0.6], omega=5 * np.pi),
            "friction": pdpso.sim.Friction(viscous=[0.5, 0.2], coulomb=0.1),
            "t_final": 1.0,
        },
        {"torque_limit": [150.0, np.inf], "sampling": Sampling(rate=500.0), "t_final": 0.5},
        {
            "reference": pdpso.sim.Quintic([0, 0], [1, -1], duration=0.5),
            "solver": Solver(integrator="rk4", substeps=2),
        },
        {
            "reference": pdpso.sim.Waypoints([0, 0.3, 0.6], [[0, 0], [1, 0.5], [0.2, 0.1]]),
            "t_final": 1.0,
        },
        {
            "q0": np.zeros((3, 2)),
            "t_final": 0.5,
            "solver": Solver(error_control="state", max_step=0.01),
        },
        {"solver": Solver(bound=np.inf, integrator="dopri5", rtol=1e-7), "t_final": 0.5},
    ],
    ids=["defaults", "case1", "loads", "limits", "quintic", "waypoints", "batch", "dopri5"],
)
def test_round_trip_reruns_the_same_numbers(arm, changes):
    exp = Experiment(arm=arm, **changes)
    back = _round_trip(exp)
    ctrl = ComputedTorque(200.0, 25.0)
    _same_run(pdpso.simulate(exp, ctrl), pdpso.simulate(back, ctrl))


def test_round_trip_of_plant_variants_and_files(tmp_path):
    path = pdpso.model.write_planar_arm(tmp_path / "arm3.urdf", [1.0, 0.5, 0.2], [0.6, 0.4, 0.3])
    arm = pdpso.Arm.from_urdf(path).with_locked({"joint3": 0.3})
    plant = arm.perturbed(payload=0.5, mass_scale=[1.1, 0.9])
    exp = Experiment(arm=arm, plant=plant, t_final=0.5)
    back = _round_trip(exp)
    assert back.arm.joint_names == ["joint1", "joint2"]
    np.testing.assert_allclose(
        back.true_plant.mass_matrix([0.3, 0.2]), plant.mass_matrix([0.3, 0.2]), rtol=1e-14
    )
    assert not np.allclose(back.arm.mass_matrix([0.3, 0.2]), plant.mass_matrix([0.3, 0.2]))
    ctrl = ComputedTorque(100.0, 20.0)
    _same_run(pdpso.simulate(exp, ctrl), pdpso.simulate(back, ctrl))


def test_robot_data_arm_round_trip():
    exp = Experiment(arm=pdpso.Arm.from_robot_data("ur5"), t_final=0.1)
    d = exp.to_dict()
    assert d["arm"]["robot"] == "ur5" and Path(d["arm"]["urdf"]).is_absolute()
    assert d["sampling"]["rate"] == "arm" and exp.rate == 500.0 and d["format"] == FORMAT
    back = Experiment.from_dict(d)
    assert back.arm.joint_names == exp.arm.joint_names and back.rate == 500.0
    assert back.fingerprint() == exp.fingerprint()


def test_fingerprint_follows_every_setting(arm):
    exp = Experiment(arm=arm)
    assert exp.fingerprint() == Experiment(arm=pdpso.paper_arm()).fingerprint()
    for changes in (
        {"t_final": 4.0},
        {"solver": Solver(rtol=1e-6)},
        {"sampling": Sampling(rate=500.0)},
        {"reference": Step([1, 0.5])},
        {"torque_limit": 10.0},
    ):
        assert exp.replace(**changes).fingerprint() != exp.fingerprint(), changes


@pytest.mark.parametrize(
    ("d", "name"),
    [
        ({"arms": {}}, "experiment: [arms]"),
        ({"simulation": {"speed": 2}}, "experiment: simulation.speed"),
        ({"simulation": {"t_final": "long"}}, "experiment: simulation.t_final"),
        ({"simulation": {"dt": -1}}, "experiment: simulation.dt"),
        ({"solver": {"integrator": 4}}, "experiment: solver.integrator"),
        ({"solver": {"rtol": -1}}, "experiment: solver.rtol"),
        ({"solver": {"tolerance": 1}}, "experiment: solver.tolerance"),
        ({"sampling": {"rate": "fast"}}, "experiment: sampling.rate"),
        ({"sampling": {"rate": 300}}, "experiment: sampling.rate"),
        ({"sampling": 3}, "experiment: sampling"),
        ({"simulation": {"control_rate": 500}}, "experiment: format"),
        ({"format": "pdpso.experiment/1"}, "experiment: format"),
        ({"reference": {"kind": "step", "amplitude": 1}}, "experiment: reference.amplitude"),
        ({"reference": {"kind": "step", "final": [1, 1, 1]}}, "experiment: reference.final"),
        ({"reference": {"kind": "square"}}, "experiment: reference.kind"),
        ({"reference": {"kind": "callable", "repr": "<lambda>"}}, "experiment: reference"),
        (
            {"disturbance": {"amplitude": [1, 2, 3], "omega": 1}},
            "experiment: disturbance.amplitude",
        ),
        ({"friction": {"viscous": "x"}}, "experiment: friction.viscous"),
        ({"arm": {"robot": 5}}, "experiment: arm.robot"),
        ({"arm": {"urdf": 5}}, "experiment: arm.urdf"),
        ({"arm": {"robot": "paper", "colour": "red"}}, "experiment: arm.colour"),
        ({"arm": {"robot": "paper", "nq": 3}}, "experiment: arm.nq"),
        (
            {"plant": {"robot": "paper", "variants": [{"painted": {}}]}},
            "experiment: plant.variants[0]",
        ),
    ],
)
def test_from_dict_names_the_bad_field(d, name):
    with pytest.raises(ConfigError) as info:
        Experiment.from_dict(d)
    assert info.value.name == name


def test_callables_are_recorded_but_not_rebuilt(arm):
    exp = Experiment(arm=arm, reference=lambda t: CASE1(t), t_final=0.1)
    d = exp.to_dict()
    assert d["reference"]["kind"] == "callable"
    with pytest.raises(ConfigError, match="callable"):
        Experiment.from_dict(d)


def test_results_record_experiment_and_solver(arm):
    exp = Experiment(
        arm=arm, reference=CASE1, t_final=0.2, solver=Solver(integrator="dopri5", rtol=1e-7)
    )
    res = pdpso.simulate(exp, ComputedTorque(100.0, 20.0))
    assert res.info["experiment"] == exp.to_dict()
    assert res.info["solver"]["integrator"] == "dopri5" and res.info["solver"]["rtol"] == 1e-7
    assert res.info["solver"]["method"].startswith("Dormand")


# ---------------------------------------------------------------------- layering
def _imports(module) -> set[str]:
    tree = ast.parse(Path(module.__file__).read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_simulator_does_not_import_the_tuner():
    for name in ("pdpso.sim.simulator", "pdpso.sim.costs", "pdpso.sim.experiment"):
        module = importlib.import_module(name)
        imported = _imports(module)
        assert not {"pdpso.tuning.cost", "pdpso.tuning.tuner", "pdpso.pso"} & imported, name


def test_zn_takes_an_experiment(arm):
    exp = Experiment(
        arm=arm, friction=pdpso.sim.Friction(viscous=1.0), dt=1 / 200, sampling=Sampling(rate=200.0)
    )
    found = pdpso.ziegler_nichols(exp)
    assert found.control_rate == 200.0 and found.law == "independent_pid"
    with pytest.raises(UnknownOptionError, match="'dt'"):
        pdpso.ziegler_nichols(exp, dt=1e-3)
    with pytest.raises(ConfigError) as info:
        pdpso.ziegler_nichols(arm)
    assert info.value.name == "experiment"


@pytest.mark.parametrize(
    ("changes", "error", "name"),
    [
        ({"disturbance": lambda t, q, v: np.ones((len(t), 3))}, ShapeError, "disturbance"),
        ({"disturbance": lambda t, q, v: np.nan * q}, ConfigError, "disturbance"),
        ({"disturbance": lambda t: 0.0}, ConfigError, "disturbance"),
        ({"reference": lambda t: (np.zeros((*np.shape(t), 3)),) * 3}, ShapeError, "reference"),
    ],
    ids=["disturbance-width", "disturbance-nan", "disturbance-signature", "reference-width"],
)
def test_callables_are_checked_once_before_simulating(arm, changes, error, name):
    """A callable of the wrong width used to end in a bare numpy broadcast error mid-run."""
    with pytest.raises(error) as info:
        Experiment(arm=arm, **changes)
    assert info.value.name == name


def test_no_limit_and_continuous_control_round_trip_for_a_robot():
    """None is not the default of torque_limit or control_rate: the dict says it in words."""
    ur5 = pdpso.Arm.from_robot_data("ur5")
    exp = Experiment(arm=ur5, torque_limit=None, t_final=0.1, sampling=Sampling(rate=None))
    d = exp.to_dict()
    assert (d["sampling"]["rate"], d["simulation"]["torque_limit"]) == ("continuous", "none")
    back = Experiment.from_dict(json.loads(json.dumps(exp.to_dict())))
    assert back.rate is None and back.actuator_limit() is None
    assert back.fingerprint() == exp.fingerprint()
    default = Experiment.from_dict({"arm": {"robot": "ur5"}, "simulation": {"t_final": 0.1}})
    assert default.rate == 500.0 and default.actuator_limit()[0] == 150.0
