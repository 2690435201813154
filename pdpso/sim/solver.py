"""How a closed loop is integrated: the :class:`Solver` of an experiment.

The adaptive pairs (Verner 7(6), the default, and Dormand–Prince 5(4)) take a step size of their
own per batch item and hand the simulator dense output on the grid; ``"rk4"`` takes fixed steps
of ``dt / substeps``. Two defaults depend on the experiment (continuous control meeting a torque
limit needs a tighter tolerance and the full state's error): None fields here, resolved by
:attr:`Experiment.tolerance <pdpso.sim.experiment.Experiment.tolerance>`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

from pdpso.checks import choice, integer, numbers, positive, strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.sim.tableaus import TABLEAUS, tableau
from pdpso.values import DEFAULT, Settings

#: integrator names: fixed-step RK4, and the adaptive pairs ("adaptive" is Verner 7(6))
INTEGRATORS = ("rk4", "adaptive", *TABLEAUS)
ERROR_CONTROLS = ("position", "state")
#: the adaptive integrator's relative tolerance, and where continuous control meets a torque
#: limit (kinks in the right-hand side, located by the integrator)
RTOL = 3e-5
KINK_RTOL = 3e-6


@strict_keywords
@dataclass(frozen=True, repr=False)
class Solver(Settings):
    """The integrator and its settings.

    Attributes:
        integrator: ``"adaptive"`` (= ``"vern7"``, Verner's 7(6) pair), ``"dopri5"``
            (Dormand–Prince 5(4)) or ``"rk4"`` (fixed step ``dt / substeps``).
        rtol: relative tolerance of the adaptive integrator, in (0, 1); None: :data:`RTOL`, or
            :data:`KINK_RTOL` where continuous control meets a torque limit.
        atol: absolute tolerance of the adaptive integrator, > 0.
        error_control: what the adaptive step control measures: ``"position"`` (positions,
            and a continuous PID's error integral, but not velocities: about half the steps for
            the same position accuracy) or ``"state"`` (positions, velocities and the integral);
            None: ``"position"``, or ``"state"`` where continuous control meets a torque limit.
        max_step: the largest adaptive step [s], > 0; None: no limit.
        substeps: RK4 steps per grid interval, an integer >= 1.
        bound: |q| [rad] or |q̇| [rad/s] beyond this marks an item diverged, > 0 (inf: never).
    """

    label: ClassVar[str] = "solver"

    integrator: str = "adaptive"
    rtol: float | None = None
    atol: float = 1e-8
    error_control: str | None = None
    max_step: float | None = None
    substeps: int = 1
    bound: float = 1e4

    def __post_init__(self) -> None:
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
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
        bound = self.bound
        if not (isinstance(bound, int | float) and not isinstance(bound, bool) and bound > 0):
            raise ConfigError("solver.bound", "a number > 0 (inf: never)", bound)
        put("bound", float(bound))

    @property
    def adaptive(self) -> bool:
        """Whether the integrator is an adaptive pair (not fixed-step RK4)."""
        return self.integrator != "rk4"

    @property
    def method(self) -> str:
        """The integrator's name in words (``"fixed-step RK4"``, ``"Verner's 7(6) ..."``)."""
        return tableau(self.integrator).title if self.adaptive else "fixed-step RK4"

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON types (an infinite ``bound`` as ``"inf"``: JSON has no inf)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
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
