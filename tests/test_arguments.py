"""Meta-test: every public constructor given something that is not a number where it takes numbers
(a word, a text that looks like a number, a bool, None where a number is required) refuses it with
the library's :class:`~pdpso.ConfigError`, whose message names the argument.

The table lists each public value a user builds by hand with its numeric arguments and a valid
rest; a bare ``ValueError: could not convert string to float`` would fail it (it names nothing).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import pytest

import pdpso
from pdpso import sim
from pdpso.exceptions import ConfigError

_ARM = pdpso.paper_arm()
_STEP = sim.Step(final=[0.5, 0.5])

# (constructor, valid keyword arguments, the numeric arguments to spoil one at a time)
CONSTRUCTORS: list[tuple[Callable[..., Any], dict[str, Any], tuple[str, ...]]] = [
    (pdpso.ComputedTorque, {"kp": 100.0, "kd": 20.0}, ("kp", "kd", "ki")),
    (pdpso.PDGravity, {"kp": 100.0, "kd": 20.0}, ("kp", "kd", "ki")),
    (pdpso.IndependentPID, {"kp": 100.0, "kd": 20.0}, ("kp", "kd", "ki")),
    (sim.Step, {"final": [0.5, 0.5]}, ("final", "initial")),
    (sim.Sine, {}, ("amplitude", "omega", "phase", "offset")),
    (sim.Quintic, {"start": [0, 0], "end": [1, 1], "duration": 2.0}, ("start", "end")),
    (sim.Waypoints, {"times": [0, 1, 2], "positions": [[0, 0], [1, 1], [0, 0]]}, ("times",)),
    (sim.Waypoints, {"times": [0, 1, 2], "positions": [[0, 0], [1, 1], [0, 0]]}, ("positions",)),
    (sim.Moves, {"poses": [[0, 0], [1, 1]]}, ("poses",)),
    (sim.SineDisturbance, {"amplitude": [0.4, 0.6], "omega": 5.0}, ("amplitude", "omega")),
    (sim.Friction, {}, ("viscous", "coulomb")),
    (
        pdpso.Experiment,
        {"arm": _ARM, "reference": _STEP, "t_final": 1.0, "dt": 1e-3},
        ("q0", "v0", "torque_limit", "t_final", "dt"),
    ),
    (pdpso.Cost, {}, ("effort_weight", "max_saturation", "gain_margin", "phase_margin", "alpha")),
    (sim.Sampling, {}, ("delay", "encoder_resolution", "encoder_noise", "velocity_cutoff")),
    (sim.Solver, {}, ("rtol", "atol", "max_step", "substeps")),
    (pdpso.RunOptions, {}, ("checkpoint_every",)),
    (pdpso.PSOConfig, {}, ("n_particles", "iterations", "c1", "c2", "inertia", "ftol")),
    (pdpso.CMAESConfig, {}, ("sigma", "restarts", "iterations", "ftol")),
    (pdpso.DEConfig, {}, ("population_size", "mutation", "recombination", "iterations")),
    (pdpso.Scenarios, {"experiment": pdpso.Experiment(_ARM)}, ("n", "payload_offset")),
]
# values that are not numbers; "20" looks like one, and a text is still refused rather than read
NOT_NUMBERS = ("stiff", "20", True, [1.0, "x"], {"a": 1})


def _cases():
    for make, valid, names in CONSTRUCTORS:
        for name in names:
            for bad in NOT_NUMBERS:
                label = f"{make.__name__}-{name}-{bad!r}"
                yield pytest.param(make, valid, name, bad, id=label)


@pytest.mark.parametrize(("make", "valid", "name", "bad"), list(_cases()))
def test_a_constructor_names_the_argument_it_cannot_read(make, valid, name, bad):
    with pytest.raises(ConfigError) as info:
        make(**{**valid, name: bad})
    # the argument, maybe under its group (``sampling.delay``) or an item of it (``inertia[1]``)
    assert re.fullmatch(rf"(\w+\.)*{name}(\[\d+\])*", info.value.name), str(info.value)
    assert str(info.value).startswith(f"{info.value.name}: expected "), str(info.value)


@pytest.mark.parametrize(("make", "valid", "names"), [c[:3] for c in CONSTRUCTORS])
def test_the_valid_arguments_of_the_table_are_accepted(make, valid, names):
    """The table's baseline builds, so each refusal above is the spoiled argument's."""
    make(**valid)
