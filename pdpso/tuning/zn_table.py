"""The classic Ziegler–Nichols table and its result: ultimate gain and period -> PID gains.

:meth:`ZieglerNicholsResult.from_ultimate` applies the table to known ultimate gains;
:func:`pdpso.ziegler_nichols` (:mod:`pdpso.tuning.zn`) finds them by simulation first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pdpso.checks import choice, strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.sim.controllers import ComputedTorque, Controller, GainSet, IndependentPID

Array = np.ndarray

#: the control laws the experiment tunes (their names as everywhere in pdpso)
LAWS = ("independent_pid", "computed_torque")


@dataclass(frozen=True)
class ZNRule:
    """One row of the classic Ziegler–Nichols table.

    Kp = kp_factor · Ku, Ti = ti_factor · Tu (None: no integral action), Td = td_factor · Tu;
    then Ki = Kp / Ti and Kd = Kp · Td.
    """

    kp_factor: float
    ti_factor: float | None
    td_factor: float


RULES: dict[str, ZNRule] = {
    "p": ZNRule(0.5, None, 0.0),
    "pi": ZNRule(0.45, 1 / 1.2, 0.0),
    "pd": ZNRule(0.8, None, 1 / 8),
    "pid": ZNRule(0.6, 1 / 2, 1 / 8),
}

# Units of the gains, by law: (ku and kp, kd, ki).
_UNITS = {
    "independent_pid": ("N·m/rad", "N·m·s/rad", "N·m/(rad·s)"),
    "computed_torque": ("1/s²", "1/s", "1/s³"),
}


@dataclass(frozen=True, eq=False)
class GainSweep:
    """Every gain tried on one joint during the ultimate-gain experiment, sorted by Kp.

    Attributes:
        joint: the joint's name.
        kp: the P gains simulated, (K,), in the law's units.
        growth: growth rate of the oscillation envelope [1/s], (K,): < 0 decaying, > 0 growing;
            +inf for runs that diverged, nan for runs too slow to judge within ``t_final``.
        period: oscillation period [s], (K,); nan where it could not be measured.
        label: ``"decaying"``, ``"sustained"``, ``"growing"`` or ``"unresolved"`` per gain.
    """

    joint: str
    kp: Array
    growth: Array
    period: Array
    label: tuple[str, ...]

    def summary(self) -> str:
        """One line per label: how many gains and over which Kp range."""
        parts = []
        for name in ("unresolved", "decaying", "sustained", "growing"):
            sel = np.array([lab == name for lab in self.label])
            if sel.any():
                lo, hi = self.kp[sel].min(), self.kp[sel].max()
                parts.append(f"{name} at {sel.sum()} gains in [{lo:.4g}, {hi:.4g}]")
        return "; ".join(parts)


@strict_keywords
@dataclass(frozen=True, eq=False)
class ZieglerNicholsResult:
    """Ultimate gains and periods per joint, and the gains the classic table gives.

    Units depend on ``law``: for ``"independent_pid"`` the gains are joint torques for
    :class:`~pdpso.sim.controllers.IndependentPID` — ku, kp [N·m/rad], kd [N·m·s/rad], ki
    [N·m/(rad·s)]; for ``"computed_torque"`` they are the outer-loop gains of
    :class:`~pdpso.sim.controllers.ComputedTorque` — ku, kp [1/s²], kd [1/s], ki [1/s³].

    Attributes:
        joints: names of the tuned joints, (n,).
        ku: ultimate gains, (n,).
        tu: ultimate periods [s], (n,).
        rule: ``"p"``, ``"pi"``, ``"pd"`` or ``"pid"``.
        law: ``"independent_pid"`` or ``"computed_torque"``.
        kp, kd, ki: the tuned gains, (n,) each (zeros where the rule has no such term).
        control_rate: the sampling rate [Hz] the experiment used (None: continuous); the gains
            belong to a controller sampled at this rate.
        sweeps: the raw experiment, one :class:`GainSweep` per joint (empty when built with
            :meth:`from_ultimate`).
    """

    joints: tuple[str, ...]
    ku: Array
    tu: Array
    rule: str
    law: str
    kp: Array
    kd: Array
    ki: Array
    control_rate: float | None = None
    sweeps: tuple[GainSweep, ...] = ()

    @classmethod
    @strict_keywords
    def from_ultimate(
        cls,
        ku,
        tu,
        *,
        rule: str = "pid",
        law: str = "independent_pid",
        joints: Sequence[str] | None = None,
        control_rate: float | None = None,
    ) -> ZieglerNicholsResult:
        """Apply the classic table to known ultimate gains ``ku`` (n,) and periods ``tu`` (n,) [s].

        P: Kp = 0.5 Ku. PI: Kp = 0.45 Ku, Ti = Tu/1.2. PD: Kp = 0.8 Ku, Td = Tu/8.
        PID: Kp = 0.6 Ku, Ti = Tu/2, Td = Tu/8. Then Ki = Kp/Ti and Kd = Kp·Td.

        Args:
            ku: ultimate gains, (n,) (or a scalar for one joint), > 0, in the law's units:
                [N·m/rad] for ``"independent_pid"``, [1/s²] for ``"computed_torque"``.
            tu: ultimate periods [s], the shape of ``ku``, > 0.
            rule: ``"p"``, ``"pi"``, ``"pd"`` or ``"pid"``.
            law: ``"independent_pid"`` or ``"computed_torque"`` (sets the units, see the class).
            joints: the joints' names, n of them; default ``joint1`` … ``jointN``.
            control_rate: the sampling rate [Hz] the ultimate gains were found at (None:
                continuous); recorded, not used in the table.

        Raises:
            ConfigError: an unknown rule or law, ``ku`` and ``tu`` of different shapes or not
                finite and > 0, or a wrong number of joint names.
        """
        rule = choice("rule", rule, tuple(RULES))
        law = choice("law", law, LAWS)
        ku_arr = np.atleast_1d(np.asarray(ku, dtype=float))
        tu_arr = np.atleast_1d(np.asarray(tu, dtype=float))
        if ku_arr.ndim != 1 or tu_arr.shape != ku_arr.shape:
            raise ConfigError("ku, tu", "two 1-D arrays of equal length", (ku, tu))
        for name, arr in (("ku", ku_arr), ("tu", tu_arr)):
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise ConfigError(name, "finite values > 0", arr.tolist())
        names = (
            tuple(f"joint{i + 1}" for i in range(ku_arr.size)) if joints is None else tuple(joints)
        )
        if len(names) != ku_arr.size:
            raise ConfigError("joints", f"{ku_arr.size} names", names)
        row = RULES[rule]
        kp = row.kp_factor * ku_arr
        kd = kp * row.td_factor * tu_arr
        ki = np.zeros_like(kp) if row.ti_factor is None else kp / (row.ti_factor * tu_arr)
        arrays = [a.copy() for a in (ku_arr, tu_arr, kp, kd, ki)]
        for a in arrays:
            a.flags.writeable = False
        return cls(names, *arrays[:2], rule, law, *arrays[2:], control_rate=control_rate)

    @property
    def units(self) -> tuple[str, str, str]:
        """Units of (ku and kp, kd, ki) for this law."""
        return _UNITS[self.law]

    def gains(self) -> dict[str, Array]:
        """The tuned gains ``{"kp", "kd", "ki"}``, each (n,), as copies."""
        return {"kp": self.kp.copy(), "kd": self.kd.copy(), "ki": self.ki.copy()}

    def gain_set(self, name: str = "zn") -> GainSet:
        """The tuned gains as a :class:`~pdpso.sim.controllers.GainSet` with per-joint tuples."""
        return GainSet(
            name,
            kp=tuple(self.kp.tolist()),
            kd=tuple(self.kd.tolist()),
            ki=tuple(self.ki.tolist()),
            source=(
                f"Ziegler–Nichols {self.rule.upper()} rule, {self.law} law, "
                f"Ku = {_fmt(self.ku)} {self.units[0]}, Tu = {_fmt(self.tu)} s"
                + ("" if self.control_rate is None else f", sampled at {self.control_rate:g} Hz")
            ),
        )

    def controller(self, **kwargs) -> Controller:
        """The controller these gains are for: :class:`IndependentPID` or :class:`ComputedTorque`.

        Its gains are (n,) over the tuned joints, so it fits an arm whose joints are exactly
        ``joints``. Simulate it sampled as the experiment was
        (``sampling=Sampling(rate=result.control_rate)``). Keyword arguments go to the controller
        (``torque_limit``, and ``model`` for computed torque).
        """
        cls = IndependentPID if self.law == "independent_pid" else ComputedTorque
        return cls(self.kp, self.kd, self.ki, **kwargs)

    def to_dict(self) -> dict:
        """A JSON-serialisable summary (no sweeps)."""
        kp_unit, kd_unit, ki_unit = self.units
        return {
            "joints": list(self.joints),
            "rule": self.rule,
            "law": self.law,
            "control_rate": self.control_rate,
            "ku": self.ku.tolist(),
            "tu": self.tu.tolist(),
            "kp": self.kp.tolist(),
            "kd": self.kd.tolist(),
            "ki": self.ki.tolist(),
            "units": {"ku": kp_unit, "tu": "s", "kp": kp_unit, "kd": kd_unit, "ki": ki_unit},
        }


def _fmt(values: Array) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"
