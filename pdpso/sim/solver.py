"""How a closed loop is integrated: the :class:`Solver` of an experiment.

The adaptive pairs (Verner 7(6), the default under continuous control, and Dormand–Prince
5(4)) take a step size of their own per batch item and hand the simulator dense output on the
grid; ``"rk4"`` takes fixed steps of ``dt / substeps``; ``"zoh"`` (the default under sampled
control) takes a fixed number of RK4 steps per control period, with dense output on the grid.
Defaults that depend on the experiment are None fields here, resolved by the experiment
(:attr:`~pdpso.sim.experiment.Experiment.integrator`,
:attr:`~pdpso.sim.experiment.Experiment.tolerance`,
:attr:`~pdpso.sim.experiment.Experiment.steps_per_period`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

from pdpso.checks import choice, integer, numbers, positive, strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.sim.tableaus import TABLEAUS, tableau
from pdpso.values import DEFAULT, Settings

#: integrator names: RK4 per control period, fixed-step RK4, and the adaptive pairs ("adaptive"
#: is Verner 7(6))
INTEGRATORS = ("zoh", "rk4", "adaptive", *TABLEAUS)
ERROR_CONTROLS = ("position", "state")
#: the adaptive integrator's relative tolerance, and where continuous control meets a torque
#: limit (kinks in the right-hand side, located by the integrator)
RTOL = 3e-5
KINK_RTOL = 3e-6
#: the ``"zoh"`` integrator's longest step [s]: one RK4 step of 2 ms errs by < 1e-6 relative in
#: the cost of UR5 and Panda (docs/design.md, "Simulation"); RK4's error grows as h⁴
ZOH_MAX_STEP = 2e-3
#: h · rate that a ``"zoh"`` step keeps below for the plant's own fastest mode (RK4's stability
#: interval on the negative real axis is 2.79)
ZOH_STABLE = 2.0


@strict_keywords
@dataclass(frozen=True, repr=False)
class Solver(Settings):
    """The integrator and its settings.

    Attributes:
        integrator: ``"adaptive"`` (= ``"vern7"``, Verner's 7(6) pair), ``"dopri5"``
            (Dormand–Prince 5(4)), ``"rk4"`` (fixed step ``dt / substeps``) or ``"zoh"``
            (``steps_per_period`` RK4 steps per control period; sampled control only); None:
            ``"zoh"`` under sampled control, ``"adaptive"`` under continuous control.
        rtol: relative tolerance of the adaptive integrator, in (0, 1); None: :data:`RTOL`, or
            :data:`KINK_RTOL` where continuous control meets a torque limit.
        atol: absolute tolerance of the adaptive integrator, > 0.
        error_control: what the adaptive step control measures: ``"position"`` (positions,
            and a continuous PID's error integral, but not velocities: about half the steps for
            the same position accuracy) or ``"state"`` (positions, velocities and the integral);
            None: ``"position"``, or ``"state"`` where continuous control meets a torque limit.
        max_step: the largest adaptive step [s], > 0; None: no limit.
        substeps: RK4 steps per grid interval, an integer >= 1.
        steps_per_period: ``"zoh"`` steps per control period, an integer >= 1; None: the
            experiment's rule (:attr:`~pdpso.sim.experiment.Experiment.steps_per_period`).
        bound: |q| [rad] or |q̇| [rad/s] beyond this marks an item diverged, > 0 (inf: never).
    """

    label: ClassVar[str] = "solver"

    integrator: str | None = None
    rtol: float | None = None
    atol: float = 1e-8
    error_control: str | None = None
    max_step: float | None = None
    substeps: int = 1
    steps_per_period: int | None = None
    bound: float = 1e4

    def __post_init__(self) -> None:
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        if self.integrator is not None:
            choice("solver.integrator", self.integrator, INTEGRATORS)
        if self.rtol is not None:
            put("rtol", positive("solver.rtol", self.rtol))
            if self.rtol >= 1:  # a relative error of 100 % controls nothing
                raise ConfigError("solver.rtol", "a number in (0, 1)", self.rtol)
        put("atol", positive("solver.atol", self.atol))
        if self.error_control is not None:
            choice("solver.error_control", self.error_control, ERROR_CONTROLS)
        if self.max_step is not None:
            put("max_step", positive("solver.max_step", self.max_step))
        put("substeps", integer("solver.substeps", self.substeps, 1))
        if self.steps_per_period is not None:
            put("steps_per_period", integer("solver.steps_per_period", self.steps_per_period, 1))
        bound = self.bound
        if not (isinstance(bound, int | float) and not isinstance(bound, bool) and bound > 0):
            raise ConfigError("solver.bound", "a number > 0 (inf: never)", bound)
        put("bound", float(bound))

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON types (an infinite ``bound`` as ``"inf"``: JSON has no inf)."""
        d = super().to_dict()
        if math.isinf(d["bound"]):
            d["bound"] = "inf"
        return d

    @classmethod
    def _read(cls, key: str, value: Any) -> Any:
        """A field of :meth:`to_dict`'s dict (None: the default; numbers may be π strings),
        named ``solver.<field>`` on error."""
        if value is None:
            return DEFAULT
        if key in ("integrator", "error_control"):
            if not isinstance(value, str):
                raise ConfigError(f"solver.{key}", "a string", value)
            return value
        return numbers(value, f"solver.{key}")


def method(integrator: str) -> str:
    """An integrator's name in words (``"fixed-step RK4"``, ``"Verner's 7(6) ..."``)."""
    if integrator == "zoh":
        return "RK4 per control period"
    return "fixed-step RK4" if integrator == "rk4" else tableau(integrator).title


def zoh_steps(period: float, rate: float) -> int:
    """RK4 steps per control period [s] for a plant whose fastest own mode (friction; the held
    torque adds none) has ``rate`` [1/s]: ceil(period / h_max) with
    h_max = min(:data:`ZOH_MAX_STEP`, :data:`ZOH_STABLE` / rate)."""
    h_max = ZOH_MAX_STEP if rate <= 0 else min(ZOH_MAX_STEP, ZOH_STABLE / rate)
    return max(1, math.ceil(period / h_max - 1e-9))
