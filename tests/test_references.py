"""Tests of ``pdpso.sim.references``: derivatives, vectorised shapes, boundary values,
validation."""

from __future__ import annotations

import numpy as np
import pytest

from pdpso import ConfigError
from pdpso.exceptions import ShapeError
from pdpso.sim import FunctionReference, Quintic, Sine, Step, Waypoints
from pdpso.sim.references import Moves, as_reference, initial_state

H = 1e-5  # central-difference step [s]


def _sine():
    return Sine(amplitude=[1.0, 0.4], omega=[1.0, 3.0], phase=[0.0, np.pi / 2], offset=[0.0, 0.2])


def _quintic():
    return Quintic(start=[0.0, 1.0], end=[1.0, -0.5], duration=2.0, t_start=0.5)


def _waypoints():
    return Waypoints([0.0, 1.0, 2.5, 4.0], [[0.0, 0.0], [1.0, -0.5], [0.3, 0.8], [0.5, 0.5]])


REFERENCES = {"sine": _sine, "quintic": _quintic, "waypoints": _waypoints}


@pytest.mark.parametrize("kind", REFERENCES)
def test_derivatives_match_finite_differences(kind):
    ref = REFERENCES[kind]()
    # interior times only (Quintic and Waypoints hold their end values outside [start, end]),
    # and none on a spline knot, where the third derivative jumps
    t = np.linspace(0.61, 2.39, 37)
    q, dq, ddq = ref(t)
    qp, dqp, _ = ref(t + H)
    qm, dqm, _ = ref(t - H)
    np.testing.assert_allclose(dq, (qp - qm) / (2 * H), atol=1e-7)
    np.testing.assert_allclose(ddq, (dqp - dqm) / (2 * H), atol=1e-6)
    # and the second difference of q, which does not trust the returned velocity
    np.testing.assert_allclose(ddq, (qp - 2 * q + qm) / H**2, atol=2e-3)


def test_sine_values():
    ref = Sine(amplitude=[1, 1], omega=[1, 1], phase=[0, np.pi / 2])  # the paper's case 1
    t = np.array([0.0, 0.3, 1.7])
    q, dq, ddq = ref(t)
    np.testing.assert_allclose(q, np.c_[np.sin(t), np.cos(t)], atol=1e-15)
    np.testing.assert_allclose(dq, np.c_[np.cos(t), -np.sin(t)], atol=1e-15)
    np.testing.assert_allclose(ddq, np.c_[-np.sin(t), -np.cos(t)], atol=1e-15)
    assert ref.n == 2
    assert Sine(n=3).n == 3


@pytest.mark.parametrize("kind", [*REFERENCES, "step"])
@pytest.mark.parametrize("shape", [(), (7,), (3,), (3, 4)])
def test_vectorised_shapes(kind, shape):
    ref = Step(final=[1.0, 2.0]) if kind == "step" else REFERENCES[kind]()
    t = np.linspace(0.1, 3.0, int(np.prod(shape))).reshape(shape)
    out = ref(t)
    assert len(out) == 3
    for arr in out:
        assert arr.shape == (*shape, 2)
    # element-wise: each entry equals the scalar call
    flat = t.reshape(-1)
    stacked = [np.stack([ref(np.float64(ti))[i] for ti in flat]) for i in range(3)]
    for arr, expected in zip(out, stacked, strict=True):
        np.testing.assert_allclose(arr.reshape(-1, 2), expected, atol=1e-14)


def test_step():
    ref = Step(final=[1.0, -0.5], initial=[0.2, 0.1])
    q0, v0 = ref.initial_state()
    np.testing.assert_array_equal(q0, [0.2, 0.1])
    np.testing.assert_array_equal(v0, [0.0, 0.0])
    q, dq, ddq = ref(np.array([0.1, 5.0]))
    np.testing.assert_array_equal(q, [[1.0, -0.5], [1.0, -0.5]])
    np.testing.assert_array_equal(dq, 0.0)
    np.testing.assert_array_equal(ddq, 0.0)
    q0[:] = 99.0  # a copy: the reference keeps its initial state
    np.testing.assert_array_equal(ref.initial_state()[0], [0.2, 0.1])
    np.testing.assert_array_equal(Step(final=[1.0, 1.0]).initial_state()[0], [0.0, 0.0])
    q_init, v_init = initial_state(ref)
    np.testing.assert_array_equal(q_init, [0.2, 0.1])
    np.testing.assert_array_equal(v_init, [0.0, 0.0])


def test_initial_state_of_smooth_reference_is_its_value_at_zero():
    q, v = initial_state(_sine())
    np.testing.assert_allclose(q, [0.0, 0.2 + 0.4])
    np.testing.assert_allclose(v, [1.0, 0.0], atol=1e-15)


def test_quintic_boundary_conditions():
    ref = _quintic()
    start, end = np.array([0.0, 1.0]), np.array([1.0, -0.5])
    q, dq, ddq = ref(np.array([0.0, 0.5, 1.5, 2.5, 9.0]))
    np.testing.assert_allclose(q[0], start)
    np.testing.assert_allclose(q[1], start)
    np.testing.assert_allclose(q[2], (start + end) / 2, atol=1e-15)  # s(1/2) = 1/2
    np.testing.assert_allclose(q[3], end, atol=1e-15)
    np.testing.assert_allclose(q[4], end)
    for k in (0, 1, 3, 4):
        np.testing.assert_allclose(dq[k], 0.0, atol=1e-15)
        np.testing.assert_allclose(ddq[k], 0.0, atol=1e-15)
    # peak velocity of the quintic law: 15/8 · Δ / duration at mid-motion
    np.testing.assert_allclose(dq[2], 15 / 8 * (end - start) / 2.0, atol=1e-14)
    # just inside both ends velocity and acceleration tend to zero continuously
    _, dqi, ddqi = ref(np.array([0.5 + 1e-6, 2.5 - 1e-6]))
    assert np.max(np.abs(dqi)) < 1e-9
    assert np.max(np.abs(ddqi)) < 1e-4


def test_waypoints_pass_through_points_and_hold():
    times = [0.0, 1.0, 2.5, 4.0]
    pos = np.array([[0.0, 0.0], [1.0, -0.5], [0.3, 0.8], [0.5, 0.5]])
    ref = Waypoints(times, pos)
    q, dq, _ = ref(np.array(times))
    np.testing.assert_allclose(q, pos, atol=1e-14)
    np.testing.assert_allclose(dq[[0, -1]], 0.0, atol=1e-14)  # clamped and held
    q_after, dq_after, ddq_after = ref(np.array([5.0, 10.0]))
    np.testing.assert_allclose(q_after, [pos[-1], pos[-1]])
    np.testing.assert_array_equal(dq_after, 0.0)
    np.testing.assert_array_equal(ddq_after, 0.0)
    q_before, _, _ = ref(np.array([-1.0]))
    np.testing.assert_allclose(q_before, [pos[0]])


def test_waypoints_one_joint():
    ref = Waypoints([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])
    assert ref.n == 1
    assert ref(np.array([0.5, 1.5]))[0].shape == (2, 1)


def test_sine_copies_its_inputs():
    """STYLE rule 8: inputs are copied at the boundary; the caller's array stays theirs."""
    amp = np.array([1.0, 2.0])
    ref = Sine(amplitude=amp, omega=1.0)
    assert amp.flags.writeable, "Sine made the caller's array read-only"
    amp[0] = 50.0
    assert ref(np.float64(np.pi / 2))[0][0] == pytest.approx(1.0)


def test_step_and_quintic_copy_their_inputs():
    final = np.array([1.0, 2.0])
    step = Step(final=final)
    assert final.flags.writeable, "Step made the caller's array read-only"
    final[:] = 0.0
    np.testing.assert_array_equal(step(np.float64(1.0))[0], [1.0, 2.0])
    start = np.array([0.0, 0.0])
    quintic = Quintic(start, [1.0, 1.0], duration=1.0)
    assert start.flags.writeable, "Quintic made the caller's array read-only"
    start[:] = 5.0
    np.testing.assert_array_equal(quintic(np.float64(0.0))[0], [0.0, 0.0])


def test_reference_parameters_are_read_only():
    ref = Sine(amplitude=[1.0, 2.0], omega=1.0)
    with pytest.raises(ValueError):
        ref.amplitude[0] = 3.0


def test_waypoints_copy_their_inputs():
    times = np.array([0.0, 1.0, 2.0])
    pos = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 2.0]])
    ref = Waypoints(times, pos)
    times[:] = [0.0, 10.0, 20.0]
    pos[:] = 7.0
    np.testing.assert_array_equal(ref.times, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(ref.positions[1], [1.0, 1.0])
    np.testing.assert_allclose(ref(np.float64(5.0))[0], [0.0, 2.0])


def test_function_reference_and_as_reference():
    def f(t):
        return np.sin(t)[..., None] * [1.0, 2.0], np.cos(t)[..., None] * [1.0, 2.0], 0.0

    ref = as_reference(f, 2)
    q, dq, ddq = ref(np.array([0.0, 1.0, 2.0]))
    assert q.shape == dq.shape == ddq.shape == (3, 2)
    np.testing.assert_allclose(q[1], [np.sin(1.0), 2 * np.sin(1.0)])
    np.testing.assert_array_equal(ddq, 0.0)
    with pytest.raises(ConfigError) as info:
        FunctionReference(lambda t: np.zeros(2), 2)(np.float64(0.0))
    assert info.value.name == "reference"
    with pytest.raises(ShapeError) as info:
        as_reference(_sine(), 3)
    assert info.value.name == "reference"
    with pytest.raises(ConfigError) as info:
        as_reference("not callable", 2)
    assert info.value.name == "reference"


@pytest.mark.parametrize(
    ("build", "error", "name"),
    [
        (lambda: Sine(amplitude=[1.0, 1.0], omega=[1.0, 2.0, 3.0]), ShapeError, "omega"),
        (lambda: Sine(amplitude=[1.0, float("nan")]), ConfigError, "amplitude"),
        (lambda: Sine(amplitude=[[1.0, 1.0]]), ShapeError, "amplitude"),
        (lambda: Sine(phase=float("inf"), n=2), ConfigError, "phase"),
        (lambda: Step(final=[1.0, 2.0], initial=[0.0, 0.0, 0.0]), ShapeError, "initial"),
        (lambda: Step(final=[1.0, float("nan")]), ConfigError, "final"),
        (lambda: Quintic([0.0, 0.0], [1.0, 1.0], duration=0.0), ConfigError, "duration"),
        (lambda: Quintic([0.0, 0.0], [1.0, 1.0], duration=float("nan")), ConfigError, "duration"),
        (lambda: Quintic([0.0, 0.0], [1.0, 1.0, 1.0], duration=1.0), ShapeError, "end"),
        (lambda: Waypoints([0.0], [[0.0, 0.0]]), ShapeError, "times"),
        (lambda: Waypoints([0.0, 1.0, 1.0], np.zeros((3, 2))), ConfigError, "times"),
        (lambda: Waypoints([0.0, 1.0, 2.0], np.zeros((2, 2))), ShapeError, "positions"),
        (
            lambda: Waypoints([0.0, 1.0], [[0.0, float("nan")], [1.0, 1.0]]),
            ConfigError,
            "positions",
        ),
        (lambda: Waypoints([0.0, 1.0], np.zeros((2, 2)), bc_type="bogus"), ConfigError, "bc_type"),
    ],
)
def test_bad_inputs(build, error, name):
    with pytest.raises(error) as info:
        build()
    assert isinstance(info.value, ValueError)
    assert name in info.value.name
    assert name in str(info.value)


class _Ramp:
    """A reference class pdpso does not know: a ramp held at 1 from t = 1 s."""

    n = 2
    hold_from = 1.0

    def __call__(self, t):
        t = np.asarray(t, dtype=float)[..., None]
        moving = (t < 1.0) * np.ones(2)
        return np.minimum(t, 1.0) * np.ones(2), moving, 0.0 * moving

    def initial_state(self):
        return np.array([0.25, -0.25]), np.array([0.5, 0.5])


def test_any_class_meeting_the_protocol_keeps_its_members():
    """A new reference class needs no registration: hold_from and initial_state are honoured."""
    ref = as_reference(_Ramp(), 2)
    assert isinstance(ref, _Ramp)  # not wrapped, so its members stay visible
    q, v = initial_state(ref)
    np.testing.assert_array_equal(q, [0.25, -0.25])
    np.testing.assert_array_equal(v, [0.5, 0.5])
    import pdpso

    exp = pdpso.Experiment(arm=pdpso.paper_arm(), reference=ref, t_final=2.0)
    np.testing.assert_array_equal(exp.initial_q, [0.25, -0.25])
    # the closed-form sums after hold_from agree with point-by-point sums of the recorded run
    ctrl = pdpso.ComputedTorque(100.0, 20.0)
    fast = pdpso.simulate(exp, ctrl, record=False)
    full = pdpso.simulate(exp, ctrl)
    np.testing.assert_allclose(fast.sq_error, (full.error[:, 1:] ** 2).sum(axis=1), rtol=1e-9)


def test_reference_round_trip_through_dicts():
    from pdpso.sim.references import reference_from_dict

    for ref in (
        _sine(),
        Step(final=[1.0, 0.5], initial=[0.1, 0.0]),
        Quintic([0, 0], [1, 2], duration=1.5, t_start=0.2),
        Waypoints([0, 1, 2], [[0, 0], [1, 1], [0, 2]], bc_type="natural"),
    ):
        back = reference_from_dict(ref.to_dict(), 2)
        t = np.linspace(0, 3, 31)
        for a, b in zip(ref(t), back(t), strict=True):
            np.testing.assert_array_equal(a, b)


# ---------------------------------------------------------------------------- Moves
def _moves():
    poses = [[0.0, 1.0], [1.0, -0.5], [0.3, 0.8], [0.3, 0.0]]
    # no join on the grid of test_derivatives_match_finite_differences (the jerk jumps there)
    return Moves(poses, durations=[1.0, 0.8, 1.5], dwell=[0.25, 0.0, 0.4], t_start=0.3)


def test_moves_timing_and_poses():
    ref = _moves()
    np.testing.assert_allclose(ref.starts, [0.3, 1.55, 2.35])
    assert ref.hold_from == pytest.approx(3.85) and ref.t_end == pytest.approx(4.25)
    # at rest at every pose: before the start, at each move's end (and through its dwell), after
    ends = [0.0, 1.3, 1.4, 1.55, 2.35, 3.85, 5.0]
    want = [0, 1, 1, 1, 2, 3, 3]
    q, dq, ddq = ref(np.array(ends))
    np.testing.assert_allclose(q, ref.poses[want], atol=1e-15)
    # (the decimal times land a rounding error off the joins)
    np.testing.assert_allclose(dq, 0.0, atol=1e-12)
    np.testing.assert_allclose(ddq, 0.0, atol=1e-9)
    assert ref(np.float64(7.0))[0].shape == (2,)


def test_moves_are_continuous_at_the_boundaries():
    ref = _moves()
    eps = 1e-9
    for t in (*ref.starts, *(ref.starts + ref.durations)):
        before, after = ref(np.array(t - eps)), ref(np.array(t + eps))
        for a, b, scale in zip(before, after, (1e-8, 1e-7, 1e-6), strict=True):
            np.testing.assert_allclose(a, b, atol=scale)
        q, dq, _ = ref(np.array(t))
        assert np.abs(dq).max() < 1e-15  # rest at every pose, exactly
        assert np.any(np.all(np.isclose(ref.poses, q, atol=1e-12), axis=1))


def test_moves_derivatives_match_finite_differences(monkeypatch):
    """The shared check, on a grid through three moves, a dwell and the joins between them."""
    monkeypatch.setitem(REFERENCES, "moves", _moves)
    test_derivatives_match_finite_differences("moves")


def test_one_move_is_a_quintic():
    moves = Moves([[0.0, 1.0], [1.0, -0.5]], durations=2.0, t_start=0.5)
    quintic = Quintic(start=[0.0, 1.0], end=[1.0, -0.5], duration=2.0, t_start=0.5)
    t = np.linspace(-1.0, 4.0, 101)
    for a, b in zip(moves(t), quintic(t), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-14)
    assert moves.hold_from == quintic.hold_from


@pytest.mark.parametrize("shape", [(), (5,), (3, 4)])
def test_moves_vectorised_shapes(monkeypatch, shape):
    monkeypatch.setitem(REFERENCES, "moves", _moves)
    test_vectorised_shapes("moves", shape)


def test_moves_one_joint_and_scalar_fields():
    ref = Moves([0.0, 1.0, -1.0], durations=1.0, dwell=0.5)
    assert ref.n == 1 and ref.durations.tolist() == [1.0, 1.0] and ref.dwell.tolist() == [0.5, 0.5]
    assert ref.hold_from == 2.5 and ref.t_end == 3.0
    assert ref(np.array([0.5, 1.2]))[0].tolist() == [[0.5], [1.0]]


def test_moves_copy_their_inputs():
    poses = np.array([[0.0, 0.0], [1.0, 1.0]])
    durations = np.array([1.0])
    ref = Moves(poses, durations)
    poses[1] = 5.0
    durations[0] = 9.0
    assert ref.poses[1].tolist() == [1.0, 1.0] and ref.durations.tolist() == [1.0]
    with pytest.raises(ValueError):
        ref.poses[0, 0] = 1.0


def test_moves_round_trip_through_dicts_and_json():
    import json

    from pdpso.sim.references import KINDS, reference_from_dict

    ref = _moves()
    d = json.loads(json.dumps(ref.to_dict()))
    assert d["kind"] == "moves" and set(d) - {"kind"} == set(KINDS["moves"])
    back = reference_from_dict(d, 2)
    t = np.linspace(0, 5, 51)
    for a, b in zip(ref(t), back(t), strict=True):
        np.testing.assert_array_equal(a, b)
    assert back.t_end == ref.t_end
    one = reference_from_dict({"kind": "moves", "poses": [0, "pi/2"], "dwell": 0.25}, 1)
    assert one.poses[-1, 0] == pytest.approx(np.pi / 2) and one.t_end == 1.25


@pytest.mark.parametrize(
    ("d", "name"),
    [
        ({"kind": "moves"}, "reference.poses"),
        ({"kind": "moves", "poses": [[0, 0, 0], [1, 1, 1]]}, "reference.poses"),
        ({"kind": "moves", "poses": [[0, 0], [1]]}, "reference.poses"),
        ({"kind": "moves", "poses": [[0, 0], [1, 1]], "durations": [1, 2]}, "reference.durations"),
        ({"kind": "moves", "poses": [[0, 0], [1, 1]], "dwell": -1}, "reference.dwell"),
        ({"kind": "moves", "poses": [[0, 0], [1, 1]], "t_start": [1]}, "reference.t_start"),
        ({"kind": "moves", "poses": [[0, 0], [1, 1]], "times": [1]}, "reference.times"),
    ],
)
def test_moves_from_dict_errors_name_the_field(d, name):
    from pdpso.sim.references import reference_from_dict

    with pytest.raises(ConfigError) as info:
        reference_from_dict(d, 2)
    assert info.value.name == name


@pytest.mark.parametrize(
    ("build", "error", "name"),
    [
        (lambda: Moves([[0.0, 0.0]]), ShapeError, "poses"),
        (lambda: Moves(np.zeros((2, 2, 2))), ShapeError, "poses"),
        (lambda: Moves([[0.0, 0.0], [1.0]]), ConfigError, "poses"),
        (lambda: Moves([[0.0, float("nan")], [1.0, 1.0]]), ConfigError, "poses"),
        (lambda: Moves(np.zeros((3, 2)), durations=[1.0, 0.0]), ConfigError, "durations"),
        (lambda: Moves(np.zeros((3, 2)), durations=[1.0, 1.0, 1.0]), ShapeError, "durations"),
        (lambda: Moves(np.zeros((3, 2)), durations=float("inf")), ConfigError, "durations"),
        (lambda: Moves(np.zeros((3, 2)), dwell=[0.0, -0.1]), ConfigError, "dwell"),
        (lambda: Moves(np.zeros((3, 2)), t_start=float("nan")), ConfigError, "t_start"),
        (lambda: Moves(np.zeros((3, 2)), t_start="0"), ConfigError, "t_start"),
    ],
)
def test_moves_bad_inputs(build, error, name):
    with pytest.raises(error) as info:
        build()
    assert info.value.name == name
    assert name in str(info.value)


def test_moves_closed_form_hold_sums_agree_with_the_recorded_run():
    """hold_from is right: the simulator's closed-form sums after it match point-by-point sums."""
    import pdpso

    ref = Moves([[0.0, 0.0], [0.5, -0.3], [0.2, 0.4]], durations=[0.4, 0.3], dwell=[0.1, 0.3])
    exp = pdpso.Experiment(arm=pdpso.paper_arm(), reference=ref, t_final=ref.t_end, q0=[0.05, 0])
    ctrl = pdpso.ComputedTorque(100.0, 20.0)
    fast = pdpso.simulate(exp, ctrl, record=False)
    full = pdpso.simulate(exp, ctrl)
    np.testing.assert_allclose(fast.sq_error, (full.error[:, 1:] ** 2).sum(axis=1), rtol=1e-9)


def test_moves_call_is_not_wrapped():
    """The integrator calls a reference at every stage: no per-call keyword check."""
    assert not hasattr(Moves.__call__, "__wrapped__")
