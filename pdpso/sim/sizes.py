"""What a closed-loop run allocates, sized from its settings before it allocates it.

:func:`check_grid` (called by :class:`~pdpso.sim.experiment.Experiment`) sizes what an
experiment holds over its sample grid before any batch; :func:`check_memory` (called by
:func:`~pdpso.sim.simulator.simulate`, and by :func:`pdpso.tune` for a whole swarm before its
search) what one simulation holds: the grid, each batch item's states, delay buffer and
dynamics, and the recorded series. Both refuse, through :func:`pdpso.memory.check`, a setting
whose arrays would not fit under the memory cap, naming the setting (``dt``, ``t_final``,
``sampling.delay``, the batch's) and the memory it would need. The counts of arrays are the
peaks the code holds, rounded up: an estimate, not a measurement.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pdpso import memory

if TYPE_CHECKING:
    from pdpso.sim.experiment import Experiment
    from pdpso.sim.sampling import Sampling

#: the default grid spacing [s] (:attr:`Experiment.dt <pdpso.Experiment>`)
DEFAULT_DT = 1e-3
#: float arrays per joint an experiment holds over its grid: q_d, q̇_d, q̈_d and the noise
GRID_ARRAYS = 4
#: copies of one item's state an integration holds at once (Verner 7(6)'s ten stages and
#: their end, the step's start and end values, the dense output's), and (n, n) matrices per
#: item the dynamics hold
STATE_COPIES = 24
INERTIA_COPIES = 4
#: arrays (B, N + 1, n) a recorded run holds at its peak: the states (q, q̇, a PID's ∫e), q_d,
#: q̇_d, τ, the load torque and the flat copies the torques are recomputed from
RECORDED_ARRAYS = 12


def grid_setting(t_final: float, dt: float) -> tuple[str, float]:
    """The setting a too long grid is blamed on: ``dt`` when it is below its default, else
    ``t_final``, and its value."""
    return ("dt", dt) if dt < DEFAULT_DT else ("t_final", t_final)


def check_grid(t_final: float, dt: float, n: int, sampling: Sampling) -> None:
    """Refuse a grid whose arrays, before any batch, would not fit in memory: the grid, the
    reference on it (q_d, q̇_d, q̈_d), the encoder noise and one item's delay buffer.

    Raises:
        MemoryCapError: naming ``dt`` or ``t_final`` (:func:`grid_setting`), or
            ``sampling.delay``.
    """
    samples = t_final / dt + 1  # a float: it may be beyond any integer numpy allocates
    name, value = grid_setting(t_final, dt)
    arrays = f"the time grid (t_final / dt + 1 = {samples:.4g} samples) and the reference on it"
    memory.check(name, value, memory.FLOAT * samples * (1 + GRID_ARRAYS * n), arrays)
    buffer = f"the delay buffer ({sampling.delay} + 1 samples × {n} joints)"
    memory.check("sampling.delay", sampling.delay, memory.FLOAT * (sampling.delay + 1) * n, buffer)


def check_memory(
    exp: Experiment,
    batch: int,
    *,
    record: bool,
    n_integrals: int = 0,
    batch_setting: str = "batch",
) -> None:
    """Refuse a simulation whose arrays would not fit in memory (:mod:`pdpso.memory`), before
    it allocates them: the grid and the reference on it, each batch item's states, delay
    buffer and dynamics, and (``record``) the recorded series, B × (N + 1) × n.

    Args:
        exp: the experiment (its grid, joints and delay).
        batch: batch items B.
        record: whether the time series are kept.
        n_integrals: running integrals carried as extra states.
        batch_setting: the setting B comes from, named when the batch's arrays are the
            largest (``"n_particles"`` for a tuning swarm).

    Raises:
        MemoryCapError: naming ``batch_setting``, ``record``, ``dt`` or ``t_final``, or
            ``sampling.delay``: the one whose arrays are the largest.
    """
    n, samples, f = exp.n, exp.n_samples + 1, memory.FLOAT
    grid_name, grid_value = grid_setting(exp.t_final, exp.dt)
    delay = exp.sampling.delay if exp.control_period is not None else 0
    per_item = (3 + n_integrals) * n * STATE_COPIES + INERTIA_COPIES * n * n
    stored = f * batch * samples * n * RECORDED_ARRAYS if record else 0.0
    parts = [  # (setting, its value, bytes); a single item's recording is the grid's doing
        (
            grid_name,
            grid_value,
            f * samples * (1 + GRID_ARRAYS * n) + (stored if batch == 1 else 0),
        ),
        (batch_setting, batch, f * batch * per_item),
        ("sampling.delay", delay, f * (delay + 1) * batch * n),
        ("record", record, stored if batch > 1 else 0.0),
    ]
    name, value, _ = max(parts, key=lambda part: part[2])
    recorded = ", recorded" if record else ""
    arrays = (
        f"a run of {batch} batch items × {samples} samples × {n} joints (delay {delay}{recorded})"
    )
    memory.check(name, value, sum(part[2] for part in parts), arrays)
