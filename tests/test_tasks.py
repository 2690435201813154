"""Tests of ``pdpso.sim.tasks``: built references stay inside the limits, are seeded, and
validate."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from test_docstrings import documented

import pdpso
from pdpso import ConfigError
from pdpso.exceptions import ShapeError, UnknownOptionError
from pdpso.sim.references import Moves, Sine, reference_from_dict
from pdpso.sim.tasks import (
    STAND_IN_RANGE,
    STAND_IN_VELOCITY,
    home_pose,
    point_to_point,
    sines,
    task_box,
)

ROBOTS = ("paper", "ur5", "panda")
SEEDS = (0, 1, 7, 2024)
TOL = 1e-12  # relative slack for floating-point rounding in the bounds


@pytest.fixture(scope="module")
def arms() -> dict[str, pdpso.Arm]:
    return {
        "paper": pdpso.paper_arm(),
        "ur5": pdpso.Arm.from_robot_data("ur5"),
        "panda": pdpso.Arm.from_robot_data("panda"),
    }


def _grid(ref) -> np.ndarray:
    end = ref.t_end + 1.0 if isinstance(ref, Moves) else 4 * np.max(2 * np.pi / ref.omega)
    return np.linspace(-0.5, end, 20001)


def _velocity_limits(arm) -> np.ndarray:
    v = np.array(arm.velocity_limits, dtype=float)
    return np.where(np.isfinite(v) & (v > 0) & (v < 1e9), v, STAND_IN_VELOCITY[0])


def _assert_inside(arm, ref, speed: float, margin: float) -> None:
    q, dq, _ = ref(_grid(ref))
    lower, upper = arm.position_limits
    assert np.all(q >= lower) and np.all(q <= upper)
    box_lower, box_upper = task_box(arm, margin=margin)
    scale = np.maximum(np.abs(box_lower), np.abs(box_upper)) * TOL
    if isinstance(ref, Moves):
        inner = ref.poses[1:-1]  # the drawn targets keep to the box; start and end are home
        assert np.all(inner >= box_lower) and np.all(inner <= box_upper)
    else:
        # a joint whose centre lies in the margin band (Panda's SRDF home, a wide margin) holds
        inside = (q >= box_lower - scale) & (q <= box_upper + scale)
        outside = (ref.offset < box_lower) | (ref.offset > box_upper)
        assert np.all(inside | (outside & (q == ref.offset)))
        assert np.all(ref.amplitude[outside] == 0)
    assert np.all(np.abs(dq) <= speed * _velocity_limits(arm) * (1 + TOL))


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("build", [point_to_point, sines], ids=lambda f: f.__name__)
def test_default_tasks_stay_inside_the_limits(arms, robot, seed, build):
    arm = arms[robot]
    ref = build(arm, seed=seed)
    assert ref.n == arm.nq
    _assert_inside(arm, ref, speed=0.5, margin=0.15)
    home = home_pose(arm)
    if build is sines:
        assert isinstance(ref, Sine)
        np.testing.assert_array_equal(ref.offset, home)
    else:  # from home, through three targets, back home
        assert isinstance(ref, Moves) and ref.poses.shape == (5, arm.nq)
        np.testing.assert_array_equal(ref.poses[[0, -1]], [home, home])


@pytest.mark.parametrize("robot", ROBOTS)
def test_other_settings_stay_inside_too(arms, robot):
    arm = arms[robot]
    for speed, margin in ((1.0, 0.0), (0.1, 0.4)):
        moves = point_to_point(
            arm, targets=6, seed=3, speed=speed, margin=margin, min_duration=0.01
        )
        _assert_inside(arm, moves, speed=speed, margin=margin)
        wave = sines(arm, seed=3, amplitude=1.0, speed=speed, margin=margin, period=0.2)
        _assert_inside(arm, wave, speed=speed, margin=margin)


@pytest.mark.parametrize("robot", ROBOTS)
def test_durations_are_as_short_as_the_speed_bound_allows(arms, robot):
    """Each move's slowest joint reaches exactly speed × its limit (unless min_duration binds)."""
    arm = arms[robot]
    ref = point_to_point(arm, seed=5, min_duration=1e-3, speed=0.4, resolution=0.0)
    v = _velocity_limits(arm)
    for k in range(ref.durations.size):
        middle = ref.starts[k] + ref.durations[k] / 2  # a quintic's speed peaks half-way
        dq = ref(np.array(middle))[1]
        np.testing.assert_allclose(np.max(np.abs(dq) / (0.4 * v)), 1.0, rtol=1e-12)
        delta = np.abs(ref.poses[k + 1] - ref.poses[k])
        expected = np.max(15 / 8 * delta / (0.4 * v))
        assert ref.durations[k] == pytest.approx(expected, rel=1e-12)


def test_min_duration_and_dwell_and_t_start():
    ref = point_to_point(
        _bounded_arm(), targets=[[0.1, 0.0]], min_duration=2.0, dwell=[0.5, 1.0], t_start=1.0
    )
    assert ref.durations.tolist() == [2.0, 2.0]  # 20 rad/s would allow 0.02 s
    assert ref.starts.tolist() == [1.0, 3.5]
    assert ref.hold_from == 5.5 and ref.t_end == 6.5
    np.testing.assert_array_equal(ref.poses, [[0, 0], [0.1, 0], [0, 0]])


def test_start_and_end(arm):
    ref = point_to_point(arm, targets=2, start=[0.5, -0.5], end=[1.0, 1.0])
    np.testing.assert_array_equal(ref.poses[0], [0.5, -0.5])
    np.testing.assert_array_equal(ref.poses[-1], [1.0, 1.0])
    # durations are whole hundredths, so t_end is a valid t_final with dt = 1 ms
    np.testing.assert_allclose(ref.durations * 100, np.round(ref.durations * 100), atol=1e-9)
    exp = pdpso.Experiment(arm=arm, reference=ref, t_final=ref.t_end)
    np.testing.assert_array_equal(exp.initial_q, [0.5, -0.5])
    np.testing.assert_array_equal(exp.initial_v, [0.0, 0.0])


def test_same_seed_same_reference_different_seeds_differ(arms):
    arm = arms["panda"]
    for build in (point_to_point, sines):
        a, b, c = build(arm, seed=11), build(arm, seed=11), build(arm, seed=12)
        assert a.to_dict() == b.to_dict()
        assert a.to_dict() != c.to_dict()
    # a Generator is used (and advanced): two calls on one generator differ
    rng = np.random.default_rng(3)
    first, second = point_to_point(arm, seed=rng), point_to_point(arm, seed=rng)
    assert first.to_dict() != second.to_dict()
    assert first.to_dict() == point_to_point(arm, seed=np.random.default_rng(3)).to_dict()
    # None draws fresh entropy (without touching the global RNG)
    state = np.random.get_state()[1].copy()  # noqa: NPY002 (checking that it is left alone)
    assert point_to_point(arm, seed=None).to_dict() != point_to_point(arm, seed=None).to_dict()
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # noqa: NPY002


def test_built_references_round_trip(arms):
    arm = arms["ur5"]
    t = np.linspace(0, 20, 401)
    for ref in (point_to_point(arm), sines(arm)):
        back = reference_from_dict(ref.to_dict(), arm.nq)
        for x, y in zip(ref(t), back(t), strict=True):
            np.testing.assert_array_equal(x, y)


def test_sines_amplitude_period_and_phase():
    arm = _bounded_arm()
    _, box_upper = task_box(arm, margin=0.15)  # ±2π shrunk: ±(2π − 0.15 · 4π)
    ref = sines(arm, amplitude=0.5, period=4.0, phase=np.pi / 2, speed=1.0)
    np.testing.assert_allclose(ref.amplitude, 0.5 * box_upper)
    # 20 rad/s allows the 4 s period: ω = 2π/4
    np.testing.assert_allclose(ref.omega, np.pi / 2)
    q, v = pdpso.sim.references.initial_state(ref)
    np.testing.assert_allclose(v, 0.0, atol=1e-12)  # phase π/2 starts at rest, at the top
    np.testing.assert_allclose(q, ref.amplitude)
    # a slow limit lengthens the period so that a·ω = speed × limit
    slow = sines(arm, amplitude=0.5, period=4.0, speed=0.01)
    np.testing.assert_allclose(slow.amplitude * slow.omega, 0.01 * 20.0)
    # the drawn periods lie in the given range
    drawn = sines(arm, period=(1.0, 1.5), speed=1.0, amplitude=0.01, seed=9)
    assert np.all((2 * np.pi / drawn.omega >= 1.0) & (2 * np.pi / drawn.omega <= 1.5))


def _bounded_arm(**extra):
    """Two revolute joints within ±2π rad, 20 rad/s (the paper arm's URDF numbers of old)."""
    fields = dict(
        nq=2,
        position_limits=(np.full(2, -2 * np.pi), np.full(2, 2 * np.pi)),
        velocity_limits=np.full(2, 20.0),
    )
    fields.update(extra)
    return SimpleNamespace(**fields)


def _fake_arm(**extra):
    """Three joints: bounded revolute, unbounded revolute (placeholders), unbounded prismatic."""
    fields = dict(
        nq=3,
        position_limits=(np.array([-1.0, -1e10, -np.inf]), np.array([2.0, 1e10, np.inf])),
        velocity_limits=np.array([2.0, 0.0, np.inf]),
        joint_kinds=("revolute", "continuous", "prismatic"),
    )
    fields.update(extra)
    return SimpleNamespace(**fields)


def test_unbounded_joints_use_the_stand_ins():
    arm = _fake_arm()
    np.testing.assert_array_equal(home_pose(arm), [0.5, 0.0, 0.0])  # the middle, or 0
    lower, upper = task_box(arm, margin=0.0)
    np.testing.assert_allclose(lower, [-1.0, -STAND_IN_RANGE[0], -STAND_IN_RANGE[1]])
    np.testing.assert_allclose(upper, [2.0, STAND_IN_RANGE[0], STAND_IN_RANGE[1]])
    ref = point_to_point(arm, seed=4, targets=20, speed=1.0, min_duration=1e-3)
    q, dq, _ = ref(np.linspace(0, ref.t_end, 20001))
    assert np.all(q >= lower - 1e-12) and np.all(q <= upper + 1e-12)
    assert np.all(np.abs(dq) <= np.array([2.0, *STAND_IN_VELOCITY]) * (1 + TOL))
    # the arm's own home is used, and the stand-in ranges are centred on it
    moved = _fake_arm(home=np.array([1.5, 3.0, 0.5]))
    lower, upper = task_box(moved, margin=0.0)
    np.testing.assert_allclose(lower[1:], [3.0 - STAND_IN_RANGE[0], 0.5 - STAND_IN_RANGE[1]])
    np.testing.assert_array_equal(point_to_point(moved).poses[0], [1.5, 3.0, 0.5])
    wave = sines(moved, amplitude=1.0)
    np.testing.assert_allclose(wave.amplitude[0], 0.05)  # 2 − 0.15·3 − 1.5: the nearer side


def test_joint_kinds_fall_back_to_the_pinocchio_models(arms):
    from pdpso.sim.tasks import _prismatic

    assert not _prismatic(arms["panda"]).any()
    assert _prismatic(_fake_arm()).tolist() == [False, False, True]
    assert _prismatic(SimpleNamespace(nq=2)).tolist() == [False, False]


def test_a_home_outside_the_limits_is_refused():
    with pytest.raises(ConfigError) as info:
        point_to_point(_fake_arm(home=[3.0, 0.0, 0.0]))
    assert info.value.name == "arm.home"
    with pytest.raises(ShapeError) as info:
        home_pose(_fake_arm(home=[0.0, 0.0]))
    assert info.value.name == "arm.home"


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"targets": 0}, "targets"),
        ({"targets": 1.5}, "targets"),
        ({"targets": True}, "targets"),
        ({"targets": [[0.0, 0.0, 0.0]]}, "targets"),
        ({"targets": [[0.0, 7.0]]}, "targets"),
        ({"targets": [[0.0, np.nan]]}, "targets"),
        ({"targets": "three"}, "targets"),
        ({"seed": "x"}, "seed"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.0}, "seed"),
        ({"margin": 0.5}, "margin"),
        ({"margin": -0.1}, "margin"),
        ({"margin": "0.1"}, "margin"),
        ({"speed": 0.0}, "speed"),
        ({"speed": 1.5}, "speed"),
        ({"speed": np.nan}, "speed"),
        ({"dwell": -1.0}, "dwell"),
        ({"dwell": [0.5, 0.5]}, "dwell"),
        ({"t_start": np.inf}, "t_start"),
        ({"start": [0.0]}, "start"),
        ({"start": [0.0, 10.0]}, "start"),
        ({"end": [0.0, np.nan]}, "end"),
        ({"min_duration": 0.0}, "min_duration"),
    ],
)
def test_point_to_point_bad_arguments(kwargs, name):
    with pytest.raises(ConfigError) as info:
        point_to_point(_bounded_arm(), **kwargs)
    assert info.value.name == name
    assert name in str(info.value)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"amplitude": 0.0}, "amplitude"),
        ({"amplitude": 1.2}, "amplitude"),
        ({"period": 0.0}, "period"),
        ({"period": (3.0, 2.0)}, "period"),
        ({"period": (1.0, 2.0, 3.0)}, "period"),
        ({"period": "2"}, "period"),
        ({"period": (1.0, np.inf)}, "period"),
        ({"seed": True}, "seed"),
        ({"margin": 0.7}, "margin"),
        ({"speed": -0.5}, "speed"),
        ({"phase": [0.0, 1.0, 2.0]}, "phase"),
        ({"phase": "zero"}, "phase"),
        ({"center": [0.0, 9.0]}, "center"),
        ({"center": [0.0]}, "center"),
    ],
)
def test_sines_bad_arguments(kwargs, name):
    with pytest.raises(ConfigError) as info:
        sines(_bounded_arm(), **kwargs)
    assert info.value.name == name
    assert name in str(info.value)


@pytest.mark.parametrize("fn", [point_to_point, sines, task_box, home_pose, Moves])
def test_public_callables_refuse_unknown_keywords_and_document_their_parameters(fn):
    """What tests/test_kwargs.py and test_docstrings.py check once the names are exported."""
    with pytest.raises(UnknownOptionError) as info:
        fn(not_an_option=1)
    assert info.value.name == "not_an_option"
    import inspect

    params = set(inspect.signature(fn).parameters) - {"self"}
    docs = [fn.__doc__, getattr(fn.__dict__.get("__init__"), "__doc__", None)]
    have = set().union(*(documented(d, ("Args", "Attributes")) for d in docs))
    assert params <= have, params - have
    assert documented(fn.__doc__) <= params  # no stale entries


def test_the_module_lists_its_public_names():
    from pdpso.sim import tasks

    assert sorted(tasks.__all__) == tasks.__all__
    for name in tasks.__all__:
        assert getattr(tasks, name) is not None
