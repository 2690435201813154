"""Scenarios: sampling (reproducible, inside its ranges, stratified), explicit points, the
experiments they become (perturbed plant, nominal controller, loads on the plant only), the
round trip through to_dict/from_dict, and every validation error naming its field."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy.stats import qmc

import pdpso
from pdpso.exceptions import ConfigError, ShapeError, UnknownOptionError
from pdpso.model.robots import RATED_PAYLOAD
from pdpso.tuning.scenarios import PARAMETERS, SAMPLERS, Scenarios

GAINS = pdpso.ComputedTorque(kp=400.0, kd=40.0)
#: every parameter sampled, for the range and stratification tests
EVERYTHING = {
    "payload": (0.2, 0.4),
    "payload_offset": 0.05,
    "mass_scale": (0.8, 1.2),
    "viscous": (0.0, 0.5),
    "coulomb": (0.1, 0.3),
    "delay": (0, 3),
    "disturbance_amplitude": (0.0, 1.0),
    "disturbance_frequency": (1.0, 5.0),
    "q0_offset": 0.1,
    "encoder_noise": 1e-4,
}


@pytest.fixture(scope="module")
def continuous(arm) -> pdpso.Experiment:
    """The paper's arm tracking [sin t, cos t] for 0.3 s under continuous control."""
    ref = pdpso.sim.Sine(amplitude=[1.0, 1.0], omega=[1.0, 1.0], phase=[0.0, np.pi / 2])
    return pdpso.Experiment(arm=arm, reference=ref, t_final=0.3, q0=[0.5, 0.0], v0=[0.1, 0.1])


@pytest.fixture(scope="module")
def sampled(continuous) -> pdpso.Experiment:
    """The same run under 1 kHz sampled control (so that latency can vary)."""
    return continuous.replace(sampling=continuous.sampling.replace(rate=1000.0))


@pytest.fixture(scope="module")
def ur5() -> pdpso.Experiment:
    """UR5 on its default task, 0.1 s at its own 500 Hz."""
    return pdpso.Experiment(arm=pdpso.Arm.from_robot_data("ur5"), t_final=0.1)


def total_mass(arm: pdpso.Arm) -> float:
    """The mass of the moving links [kg] (inertias[0], the base fixed to the world, is not
    scaled by ``mass_scale``)."""
    return sum(inertia.mass for inertia in arm.model.inertias[1:])


def flat(sample: dict, name: str) -> np.ndarray:
    """The values of one dimension group of a sample, (width,)."""
    if name.startswith("disturbance_"):
        return np.atleast_1d(sample["disturbance"][name.removeprefix("disturbance_")])
    return np.atleast_1d(np.asarray(sample[name], dtype=float))


# ---------------------------------------------------------------------- sampling
@pytest.mark.parametrize("sampler", SAMPLERS)
def test_same_seed_same_samples_other_seed_others(sampled, sampler):
    a = Scenarios(sampled, n=6, sampler=sampler, seed=3, **EVERYTHING).samples
    b = Scenarios(sampled, n=6, sampler=sampler, seed=3, **EVERYTHING).samples
    c = Scenarios(sampled, n=6, sampler=sampler, seed=4, **EVERYTHING).samples
    assert a == b
    assert a != c
    assert len({s["payload"] for s in a}) == 6


def test_generator_seed_is_consumed_not_global(sampled):
    # the legacy global state, read on purpose: drawing from it would change it
    state = np.random.get_state()[1].copy()  # noqa: NPY002
    one = Scenarios(sampled, n=4, seed=np.random.default_rng(9)).samples
    two = Scenarios(sampled, n=4, seed=np.random.default_rng(9)).samples
    assert one == two
    assert np.array_equal(np.random.get_state()[1], state)  # noqa: NPY002


@pytest.mark.parametrize("sampler", SAMPLERS)
def test_every_sample_inside_its_range(sampled, sampler):
    s = Scenarios(sampled, n=16, sampler=sampler, **EVERYTHING)
    assert list(s.ranges) == [
        "payload",
        "payload_offset",
        "mass_scale",
        "viscous",
        "coulomb",
        "delay",
        "disturbance_amplitude",
        "disturbance_frequency",
        "disturbance_phase",
        "q0_offset",
    ]
    for sample in s.samples:
        assert set(sample) == set(PARAMETERS)  # every parameter is sampled here
        assert isinstance(sample["delay"], int)
        for name, (lo, hi) in s.ranges.items():
            values = flat(sample, name)
            assert np.all(values >= lo) and np.all(values <= hi), (name, values)
        assert len(sample["disturbance"]["phase"]) == 2
        assert max(sample["disturbance"]["phase"]) < 2 * math.pi


def test_lhs_hits_each_stratum_once_per_dimension(sampled):
    n = 10
    s = Scenarios(sampled, n=n, **{**EVERYTHING, "delay": None})
    for name, (lo, hi) in s.ranges.items():
        values = np.array([flat(sample, name) for sample in s.samples])  # (n, width)
        strata = np.floor((values - lo) / (hi - lo) * n).astype(int)
        for column in strata.T:
            assert sorted(column) == list(range(n)), name


def test_sobol_is_a_prefix_of_the_next_power_of_two(sampled):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # scipy's balance warning would fail the test
        s = Scenarios(sampled, n=5, sampler="sobol", payload=(0.0, 2.0), mass_scale=None, seed=1)
    u = qmc.Sobol(1, scramble=True, seed=np.random.default_rng(1)).random_base2(3)[:5, 0]
    assert [x["payload"] for x in s.samples] == pytest.approx(2.0 * u, abs=1e-15)


def test_integer_delays_cover_their_range(sampled):
    lhs = Scenarios(sampled, n=8, payload=None, mass_scale=None, delay=(0, 3))
    delays = [s["delay"] for s in lhs.samples]
    assert sorted(delays) == [0, 0, 1, 1, 2, 2, 3, 3]  # n = 2 (hi - lo + 1): each twice
    random = Scenarios(sampled, n=60, sampler="random", payload=None, delay=(2, 4), seed=5)
    assert {s["delay"] for s in random.samples} == {2, 3, 4}
    assert [e.sampling.delay for e in random.experiments()] == [s["delay"] for s in random.samples]


def test_one_joint_arm_keeps_per_joint_lists():
    arm = pdpso.paper_arm(locked_joints=["joint2"])
    exp = pdpso.Experiment(arm=arm, reference=pdpso.sim.Step(final=[0.5]), t_final=0.1)
    ranges = {"disturbance_amplitude": (0.0, 1.0), "disturbance_frequency": (1.0, 2.0)}
    s = Scenarios(exp, n=3, q0_offset=0.1, **ranges)
    for sample, built in zip(s.samples, s.experiments(), strict=True):
        assert len(sample["q0_offset"]) == len(sample["disturbance"]["phase"]) == 1
        assert built.q0.tolist() == sample["q0_offset"]  # the Step starts at 0


def test_nothing_sampled_gives_nominal_copies(continuous):
    s = Scenarios(continuous, n=3, payload=None, mass_scale=None)
    assert s.samples == ({}, {}, {})
    assert s.nominal() == {}
    assert all(e is continuous for e in s.experiments())


# ---------------------------------------------------------------------- explicit points
def test_explicit_points(sampled):
    points = [{"payload": 0.3}, {"mass_scale": 1.2, "delay": 2}, {"payload": 0.3}]
    s = Scenarios(sampled, points=points)
    assert len(s) == s.n == 3
    assert s.samples == ({"payload": 0.3}, {"mass_scale": 1.2, "delay": 2}, {"payload": 0.3})
    assert s.ranges == {}
    points[0]["payload"] = 9.0  # the caller's list is copied at the boundary
    assert s.samples[0]["payload"] == 0.3
    first, second, third = s.experiments()
    assert third.plant is first.plant  # one plant per distinct (payload, offset, scale)
    assert total_mass(first.plant) == pytest.approx(2.3, rel=1e-12)
    assert total_mass(second.plant) == pytest.approx(2.4, rel=1e-12)
    assert (first.sampling.delay, second.sampling.delay) == (0, 2)
    assert s.nominal() == {"payload": 0.0, "mass_scale": 1.0, "delay": 0}


def test_point_disturbance_phase_defaults_to_zero(sampled):
    s = Scenarios(sampled, points=[{"disturbance": {"amplitude": 0.2, "frequency": 1.5}}])
    assert s.samples[0]["disturbance"] == {"amplitude": 0.2, "frequency": 1.5, "phase": [0, 0]}


def test_nominal_point_reproduces_the_nominal_run(sampled):
    s = Scenarios(sampled, n=2, **EVERYTHING)
    (again,) = Scenarios(sampled, points=[s.nominal()]).experiments()
    assert again.plant is not None and again.sampling.delay == sampled.sampling.delay
    a, b = pdpso.simulate(sampled, GAINS), pdpso.simulate(again, GAINS)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)


# ---------------------------------------------------------------------- the experiments
@pytest.mark.parametrize("which", ["paper", "ur5"])
def test_plants_carry_payload_and_mass_scale(request, which):
    nominal = request.getfixturevalue("continuous" if which == "paper" else "ur5")
    s = Scenarios(nominal, n=4, payload_offset=0.02)
    base = total_mass(nominal.true_plant)
    for sample, exp in zip(s.samples, s.experiments(), strict=True):
        expected = base * sample["mass_scale"] + sample["payload"]
        assert total_mass(exp.plant) == pytest.approx(expected, rel=1e-12)
        variant = exp.plant.describe()["variants"][-1]["perturbed"]
        assert variant["payload"] == sample["payload"]
        assert variant["payload_offset"] == sample["payload_offset"]
        assert exp.arm is nominal.arm  # the controller keeps the nominal model
        assert exp.plant is not nominal.arm
    assert total_mass(nominal.arm) == base  # perturbed copies, not the arm itself


def test_rated_payload_of_a_named_robot(ur5):
    assert RATED_PAYLOAD["ur5"] == 5.0
    s = Scenarios(ur5, n=20)
    assert s.ranges["payload"] == (0.0, 5.0)
    payloads = [x["payload"] for x in s.samples]
    assert min(payloads) < 0.25 and max(payloads) > 4.75  # LHS: the outer strata are hit
    assert s.ranges["mass_scale"] == (0.9, 1.1)


def test_rated_payload_of_an_unknown_arm_is_none(continuous):
    own = pdpso.Arm.from_urdf(continuous.arm.urdf_path)  # the same file, not known by name
    assert own.robot is None
    exp = continuous.replace(arm=own)
    with pytest.warns(pdpso.exceptions.PdpsoWarning, match="vary no payload: .* payload=") as w:
        s = Scenarios(exp, n=3)
    assert len(w) == 1 and s.notes == (str(w[0].message),)
    assert "payload" not in s.ranges and "payload" not in s.samples[0]
    assert Scenarios(exp, n=3, payload=(0.0, 1.0)).notes == ()
    with pytest.raises(ConfigError, match="no rated payload for None") as e:
        Scenarios(exp, payload_offset=0.1)
    assert e.value.name == "payload_offset"


def test_disturbance_reaches_the_plant_only(sampled):
    own = pdpso.sim.SineDisturbance([0.1, 0.2], omega=3.0)
    base = sampled.replace(disturbance=own)
    point = {"disturbance": {"amplitude": 0.5, "frequency": 2.0, "phase": [0.0, 1.0]}}
    (exp,) = Scenarios(base, points=[point]).experiments()
    assert exp.arm is base.arm and exp.plant is None  # the robot itself is not changed
    t, q, v = np.array([0.3]), np.zeros((1, 2)), np.zeros((1, 2))
    extra = 0.5 * np.sin(2 * math.pi * 2.0 * 0.3 + np.array([0.0, 1.0]))
    assert exp.loads(t, q, v) == pytest.approx(own(t, q, v) + extra, abs=1e-15)
    a, b = pdpso.simulate(base, GAINS), pdpso.simulate(exp, GAINS)
    assert np.array_equal(a.q_des, b.q_des)
    assert np.abs(a.q - b.q).max() > 1e-5


def test_friction_adds_to_the_experiments_own(continuous):
    base = continuous.replace(friction=pdpso.sim.Friction(viscous=[0.1, 0.2], coulomb=0.0))
    (exp,) = Scenarios(base, points=[{"viscous": 0.5, "coulomb": 0.25}]).experiments()
    assert exp.friction.viscous.tolist() == [0.6, 0.7]
    assert exp.friction.coulomb.tolist() == [0.25, 0.25]
    assert exp.arm is base.arm and exp.plant is None
    a, b = pdpso.simulate(base, GAINS), pdpso.simulate(exp, GAINS)
    assert np.abs(a.q - b.q).max() > 1e-6


def test_coulomb_smoothing_widens_on_a_light_link(continuous):
    # the paper's arm at home: M = diag(5, 1) kg·m²; c / (s M_jj) < 3e4 /s needs s >= c / 3e4
    (exp,) = Scenarios(continuous, points=[{"coulomb": 600.0}]).experiments()
    assert exp.friction.smoothing == pytest.approx([0.01, 0.02], rel=1e-12)


def test_zero_ranges_reproduce_the_nominal_run_bit_for_bit(sampled):
    zero = dict.fromkeys(("payload", "viscous", "coulomb", "disturbance_amplitude"), (0.0, 0.0))
    zero.update(mass_scale=(1.0, 1.0), delay=(0, 0), disturbance_frequency=(2.0, 2.0))
    (exp,) = Scenarios(sampled, n=1, **zero).experiments()
    assert exp.plant is not None and exp.friction is not None and exp.disturbance is not None
    a, b = pdpso.simulate(sampled, GAINS), pdpso.simulate(exp, GAINS)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.v, b.v) and np.array_equal(a.tau, b.tau)


def test_q0_offset_is_added_and_clipped_into_the_limits(ur5):
    lower, upper = ur5.true_plant.position_limits
    start = ur5.initial_q.copy()
    start[0] = upper[0]  # at its limit: a positive offset must be clipped
    nominal = ur5.replace(q0=start)
    s = Scenarios(nominal, n=8, payload=None, mass_scale=None, q0_offset=0.2)
    for sample, exp in zip(s.samples, s.experiments(), strict=True):
        wanted = np.clip(start + np.array(sample["q0_offset"]), lower, upper)
        assert np.array_equal(exp.q0, wanted)
    firsts = [exp.q0[0] for exp in s.experiments()]
    assert max(firsts) == upper[0] and min(firsts) < upper[0] - 0.01


def test_experiments_are_built_once(ur5):
    s = Scenarios(ur5, n=3)
    first, second = s.experiments(), s.experiments()
    assert first is not second and all(a is b for a, b in zip(first, second, strict=True))


# ---------------------------------------------------------------------- persistence
@pytest.mark.parametrize("sampler", SAMPLERS)
def test_round_trip_through_json(sampled, sampler):
    s = Scenarios(sampled, n=5, sampler=sampler, seed=11, **EVERYTHING)
    d = json.loads(json.dumps(s.to_dict()))
    back = Scenarios.from_dict(sampled, d)
    assert back.samples == s.samples
    assert back.to_dict() == d
    assert "experiment" not in d and d["samples"] == list(s.samples)


def test_round_trip_of_unrecordable_seeds_and_none_payload(sampled):
    for s in (
        Scenarios(sampled, n=3, seed=None),
        Scenarios(sampled, n=3, seed=np.random.default_rng(2)),
        Scenarios(sampled, n=3, payload=None, viscous=(0.0, 1.0)),
    ):
        d = json.loads(json.dumps(s.to_dict()))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert Scenarios.from_dict(sampled, d).samples == s.samples
    assert d["payload"] == "none"


def test_recorded_samples_win_over_a_redraw_with_a_warning(sampled):
    d = Scenarios(sampled, n=3, seed=1).to_dict()
    d["samples"][0]["payload"] = 0.125
    with pytest.warns(UserWarning, match="recorded samples differ"):
        back = Scenarios.from_dict(sampled, d)
    assert back.samples[0]["payload"] == 0.125


def test_explicit_points_round_trip(sampled):
    s = Scenarios(sampled, points=[{"payload": 0.1, "payload_offset": [0, 0, 0.05]}])
    back = Scenarios.from_dict(sampled, json.loads(json.dumps(s.to_dict())))
    assert back.samples == s.samples and back.points == s.points


@pytest.mark.parametrize(
    ("d", "field"),
    [
        ({"bogus": 1}, "scenarios.bogus"),
        ({"payload": [2, 1]}, "scenarios.payload"),
        ({"points": [{"mass": 1}]}, "scenarios.points[0].mass"),
        ({"n": 2, "samples": [{}]}, "scenarios.samples"),
        ({"n": 1, "samples": [{"payload": -1}]}, "scenarios.samples[0].payload"),
    ],
)
def test_from_dict_errors_name_the_key(sampled, d, field):
    with pytest.raises(ConfigError) as e:
        Scenarios.from_dict(sampled, d)
    assert e.value.name == field and str(e.value).startswith(f"{field}: expected")


# ---------------------------------------------------------------------- validation
INF, NAN = float("inf"), float("nan")
SAMPLED_ERRORS = [
    ({"payload": (3.0, 1.0)}, "payload"),
    ({"payload": (-1.0, 1.0)}, "payload"),
    ({"payload": (0.0, INF)}, "payload"),
    ({"payload": (NAN, 1.0)}, "payload"),
    ({"payload": "heavy"}, "payload"),
    ({"payload": (1.0,)}, "payload"),
    ({"payload_offset": -0.1}, "payload_offset"),
    ({"payload_offset": INF}, "payload_offset"),
    ({"payload": None, "payload_offset": 0.1}, "payload_offset"),
    ({"mass_scale": (0.0, 1.0)}, "mass_scale"),
    ({"mass_scale": (-1.0, 1.0)}, "mass_scale"),
    ({"mass_scale": (1.1, 0.9)}, "mass_scale"),
    ({"viscous": (-0.1, 1.0)}, "viscous"),
    ({"coulomb": (1.0, 0.5)}, "coulomb"),
    ({"coulomb": (0.0, NAN)}, "coulomb"),
    ({"delay": (2, 1)}, "delay"),
    ({"delay": (0, 1.5)}, "delay"),
    ({"delay": (-1, 1)}, "delay"),
    (
        {"disturbance_amplitude": (-1.0, 1.0), "disturbance_frequency": (1.0, 2.0)},
        "disturbance_amplitude",
    ),
    (
        {"disturbance_amplitude": (0.0, 1.0), "disturbance_frequency": (2.0, 1.0)},
        "disturbance_frequency",
    ),
    ({"disturbance_amplitude": (0.0, 1.0)}, "disturbance_frequency"),
    ({"disturbance_frequency": (1.0, 2.0)}, "disturbance_amplitude"),
    ({"q0_offset": -0.1}, "q0_offset"),
    ({"q0_offset": NAN}, "q0_offset"),
    ({"n": 0}, "n"),
    ({"n": 2.5}, "n"),
    ({"n": True}, "n"),
    ({"sampler": "halton"}, "sampler"),
    ({"seed": -1}, "seed"),
    ({"seed": "zero"}, "seed"),
    ({"points": []}, "points"),
    ({"points": {"payload": 1.0}}, "points"),
    ({"points": [{}, {}], "n": 3}, "n"),
    ({"points": [{"payload": 1.0}, {"weight": 2.0}]}, "points[1].weight"),
    ({"points": [{}, {}, {}, {"payload": -1.0}]}, "points[3].payload"),
    ({"points": [{"payload": "1 kg"}]}, "points[0].payload"),
    ({"points": [{"mass_scale": 0.0}]}, "points[0].mass_scale"),
    ({"points": [{"viscous": INF}]}, "points[0].viscous"),
    ({"points": [{"delay": -1}]}, "points[0].delay"),
    ({"points": [{"payload_offset": [0.0, 0.0, 0.1]}]}, "points[0].payload_offset"),
    ({"points": [{"payload": 1.0, "payload_offset": [0.0, 0.1]}]}, "points[0].payload_offset"),
    ({"points": [{"q0_offset": [0.1]}]}, "points[0].q0_offset"),
    ({"points": [{"disturbance": {"amplitude": 1.0}}]}, "points[0].disturbance.frequency"),
    (
        {"points": [{"disturbance": {"amplitude": -1.0, "frequency": 1.0}}]},
        "points[0].disturbance.amplitude",
    ),
    (
        {"points": [{"disturbance": {"amplitude": 1.0, "frequency": 1.0, "omega": 1.0}}]},
        "points[0].disturbance.omega",
    ),
    ({"points": ["payload"]}, "points[0]"),
]


@pytest.mark.parametrize(("kwargs", "field"), SAMPLED_ERRORS)
def test_bad_settings_name_their_field(sampled, kwargs, field):
    with pytest.raises(ConfigError) as e:
        Scenarios(sampled, **kwargs)
    assert e.value.name == field
    assert str(e.value).startswith(f"{field}: expected ")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"delay": (0, 2)}, "delay"), ({"points": [{}, {"delay": 1}]}, "points[1].delay")],
)
def test_latency_needs_sampled_control(continuous, kwargs, field):
    assert continuous.rate is None
    with pytest.raises(ConfigError, match="continuous control") as e:
        Scenarios(continuous, **kwargs)
    assert e.value.name == field


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"q0_offset": 0.1}, "q0_offset"),
        ({"points": [{"q0_offset": [0, 0]}]}, "points[0].q0_offset"),
    ],
)
def test_q0_offset_refuses_a_batch_of_initial_states(continuous, kwargs, field):
    batch = continuous.replace(q0=[[0.5, 0.0], [0.4, 0.1]])
    with pytest.raises(ShapeError, match=r"one initial state") as e:
        Scenarios(batch, **kwargs)
    assert e.value.name == field and e.value.got == (2, 2)


def test_experiment_must_be_an_experiment(arm):
    with pytest.raises(ConfigError) as e:
        Scenarios(arm)
    assert e.value.name == "experiment" and e.value.got == "Arm"


def test_unknown_keywords_are_refused(sampled):
    with pytest.raises(UnknownOptionError, match="payload_mass"):
        Scenarios(sampled, payload_mass=(0, 1))
    with pytest.raises(UnknownOptionError, match="strict"):
        Scenarios.from_dict(sampled, {}, strict=True)


def test_encoder_noise_gives_every_scenario_a_seed_of_its_own():
    ur5 = pdpso.Arm.from_robot_data("ur5")
    exp = pdpso.Experiment(arm=ur5, t_final=0.1)
    plain = Scenarios(exp, n=6, seed=3)
    noisy = Scenarios(exp, n=6, seed=3, encoder_noise=1e-4)
    seeds = [s["encoder_noise"]["seed"] for s in noisy.samples]
    assert len(set(seeds)) == 6 and all(s["encoder_noise"]["std"] == 1e-4 for s in noisy.samples)
    # the noise seeds come from a stream of their own: the other samples do not move
    for a, b in zip(plain.samples, noisy.samples, strict=True):
        assert {k: v for k, v in b.items() if k != "encoder_noise"} == a
    assert [
        s["encoder_noise"]["seed"] for s in Scenarios(exp, n=6, seed=3, encoder_noise=1e-4).samples
    ] == seeds
    runs = noisy.experiments()
    assert [e.sampling.noise_seed for e in runs] == seeds and runs[0].sampling.encoder_noise == 1e-4
    assert Scenarios.from_dict(exp, noisy.to_dict()).samples == noisy.samples
    point = Scenarios(exp, points=[noisy.nominal()]).experiments()[0]
    assert point.sampling.encoder_noise is None
    with pytest.raises(pdpso.ConfigError, match="encoder_noise"):
        Scenarios(pdpso.Experiment(arm=pdpso.paper_arm()), encoder_noise=1e-4)
    with pytest.raises(pdpso.ConfigError, match=r"points\[0\].encoder_noise"):
        Scenarios(exp, points=[{"encoder_noise": {"std": 1e-4}}])
