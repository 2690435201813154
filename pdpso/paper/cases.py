"""The paper's numbers and the settings of its reproduction: Table 1's gain sets, the RMS errors
it reports, its two tracking cases and the experiments they run.

Everything the paper leaves open is a named constant here and is written into ``summary.json``:
simulation lengths, the time step, the PSO bounds and inertia, the robustness study's scenarios,
and how its equations are read (``docs/reproduction.md`` discusses each).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.exceptions import UnknownNameError
from pdpso.model.arm import Arm, paper_arm
from pdpso.sim.controllers import GainSet
from pdpso.sim.experiment import Experiment
from pdpso.sim.loads import Friction, SineDisturbance
from pdpso.sim.references import Sine, Step
from pdpso.sim.sampling import Sampling
from pdpso.sim.solver import Solver

# ---------------------------------------------------------------------------- the paper's numbers
#: Table 1 of the paper as named gain sets
PAPER_PSO = GainSet("paper-pso", kp=645.477, kd=43.905, ki=0.0, source="Table 1, PSO")
PAPER_ZN = GainSet(
    "paper-zn", kp=310.0, kd=60.0, ki=400.0, source="Table 1, Ziegler–Nichols (paper's ref. [1])"
)
GAIN_SETS: dict[str, GainSet] = {g.name: g for g in (PAPER_PSO, PAPER_ZN)}


@strict_keywords
def gain_set(name: str) -> GainSet:
    """The named gain set of Table 1 (``"paper-pso"``, ``"paper-zn"``).

    Args:
        name: ``"paper-pso"`` or ``"paper-zn"``.

    Raises:
        UnknownNameError: no gain set has this name; the message lists those that exist.
    """
    if name not in GAIN_SETS:
        raise UnknownNameError("gain set", name, sorted(GAIN_SETS))
    return GAIN_SETS[name]


PAPER_RMS = (0.0016, 4.2775e-4)  # reported for case 1 and, identically, for case 2 [rad]
REF1_RMS = (0.02445, 0.0233)  # the paper's ref. [1], with disturbance [rad]

# ---------------------------------------------------------------------------- choices made here
TUNING_BOUNDS = {"kp": (1.0, 1000.0), "kd": (1.0, 100.0)}
TUNING_T_FINAL = 5.0  # step-response length of one PSO evaluation [s]
TRACKING_T_FINAL = 10.0  # length of the tracking cases [s]
DT = 1e-3  # sample grid of eqs. (17)-(18) [s]
# The cases run with the adaptive integrator at tight tolerances (dense output onto the grid):
# more accurate than RK4 at DT and several times faster.
ACCURATE = Solver(integrator="adaptive", rtol=1e-8, atol=1e-10)
LENGTHS = (5.0, 10.0, 20.0, 40.0)  # run lengths [s] of the RMS-versus-length analysis
PSO_SETTINGS = dict(n_particles=50, iterations=300, c1=1.5, c2=0.75, inertia=(0.9, 0.4))
QUICK_ITERATIONS = 30
#: the plant uncertainty of the robustness table (pdpso's choice; the paper tests one disturbance
#: on the nominal plant): a payload at the tip up to half a link's mass, link masses within 20 %,
#: and a sine torque of up to 1 N·m at 0.5–3 Hz on both joints
ROBUST_SCENARIOS = dict(
    payload=(0.0, 0.5),
    mass_scale=(0.8, 1.2),
    disturbance_amplitude=(0.0, 1.0),
    disturbance_frequency=(0.5, 3.0),
)
#: scenarios tuned on, and held-out scenarios the four gain sets are compared on (other seeds)
ROBUST_TRAINING = dict(n=20, seed=1)
ROBUST_HOLDOUT = dict(n=100, seed=2)
#: the robust search: the worst ⌈(1 − 0.9) · 20⌉ = 2 scenarios' mean cost, a smaller swarm
ROBUST_AGGREGATE = dict(aggregate="cvar", alpha=0.9)
ROBUST_PSO = dict(n_particles=30, iterations=30)
ROBUST_QUICK_ITERATIONS = 10
DISTURBANCE = SineDisturbance([0.4, 0.6], omega=5 * np.pi)  # eq. (21) read as sin(5πt)
#: the loop of the Ziegler–Nichols notes where an ultimate gain exists: viscous friction in the
#: plant, independent-joint control sampled at 200 Hz
ZN_DEMO = dict(friction=Friction(viscous=1.0), sampling=Sampling(rate=200.0), dt=1 / 200)


@strict_keywords
@dataclass(frozen=True)
class Case:
    """One of the paper's tracking experiments.

    Attributes:
        name: ``"case1"`` or ``"case2"``.
        reference: q_d(t) [rad], 2 joints.
        q0: initial positions [rad], (2,).
        v0: initial velocities [rad/s], (2,).
        disturbed: whether the plant feels the disturbance of eq. (21).
        description: one line for reports.
    """

    name: str
    reference: Sine
    q0: tuple[float, float]
    v0: tuple[float, float]
    disturbed: bool
    description: str


CASES = (
    Case(
        "case1",
        Sine(amplitude=[1, 1], omega=[1, 1], phase=[0, np.pi / 2]),
        (0.5, 0.0),
        (0.1, 0.1),
        False,
        "q_d = [sin t, cos t], q(0) = [0.5, 0], q̇(0) = [0.1, 0.1]",
    ),
    Case(
        "case2",
        Sine(amplitude=[1, 1], omega=[1, 1]),
        (0.5, 0.0),
        (0.0, 0.0),
        True,
        "q_d = [sin t, sin t], q(0) = [0.5, 0], q̇(0) = 0, τ_d = [0.4, 0.6] sin(5πt)",
    ),
)


@strict_keywords
def tuning_experiment(arm: Arm | None = None) -> Experiment:
    """The experiment every PSO evaluation runs: the step response from rest to q_d = [1, 1]
    over :data:`TUNING_T_FINAL`, sampled every :data:`DT` (the Experiment's solver defaults).

    Args:
        arm: the arm; None: the paper's arm.
    """
    return Experiment(
        arm=paper_arm() if arm is None else arm,
        reference=Step([1, 1]),
        t_final=TUNING_T_FINAL,
        dt=DT,
        q0=[0, 0],
        v0=[0, 0],
    )


def case_experiment(arm: Arm, case: Case, t_final: float, **changes) -> Experiment:
    """One tracking case as an experiment (tight tolerances: :data:`ACCURATE`)."""
    exp = Experiment(
        arm=arm,
        reference=case.reference,
        t_final=t_final,
        dt=DT,
        q0=case.q0,
        v0=case.v0,
        disturbance=DISTURBANCE if case.disturbed else None,
        solver=ACCURATE,
    )
    return exp.replace(**changes) if changes else exp
