"""Reproduction of the paper (../shared/paper.md): tuning, the two tracking cases, the robustness
table, figures and the report (:func:`reproduce`), and the report copied into the documentation
(:func:`publish`). The paper's numbers and every setting of the run are :mod:`pdpso.paper.cases`'s.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.checks import integer, jsonable, strict_keywords
from pdpso.exceptions import ConfigError, ZieglerNicholsError
from pdpso.files import atomic_write, check_writable, staged_run
from pdpso.model.arm import Arm, paper_arm
from pdpso.optimizers import PSOConfig
from pdpso.paper.cases import (
    ACCURATE,
    CASES,
    DT,
    LENGTHS,
    PAPER_PSO,
    PAPER_RMS,
    PAPER_ZN,
    PSO_SETTINGS,
    QUICK_ITERATIONS,
    REF1_RMS,
    ROBUST_AGGREGATE,
    ROBUST_HOLDOUT,
    ROBUST_PSO,
    ROBUST_QUICK_ITERATIONS,
    ROBUST_SCENARIOS,
    ROBUST_TRAINING,
    TRACKING_T_FINAL,
    TUNING_BOUNDS,
    TUNING_T_FINAL,
    ZN_DEMO,
    Case,
    case_experiment,
    tuning_experiment,
)
from pdpso.sim.controllers import ComputedTorque, GainSet
from pdpso.sim.experiment import Experiment
from pdpso.sim.result import SimResult
from pdpso.sim.simulator import simulate
from pdpso.tuning.batch import Batch, evaluate, statistics
from pdpso.tuning.cost import Cost
from pdpso.tuning.executors import get_executor
from pdpso.tuning.result import TuningResult, versions
from pdpso.tuning.run import RunOptions
from pdpso.tuning.scenarios import Scenarios
from pdpso.tuning.space import SearchSpace
from pdpso.tuning.tuner import tune
from pdpso.tuning.zn import ziegler_nichols

__all__ = ["publish", "reproduce", "write_report"]


def _gains(gain_sets: list[GainSet]) -> ComputedTorque:
    """Every gain set as one batched controller (B = number of gain sets)."""
    return ComputedTorque(
        *(
            np.array([[getattr(g, k)] * 2 for g in gain_sets], dtype=float)
            for k in ("kp", "kd", "ki")
        )
    )


def _simulate_case(
    arm: Arm, case: Case, gain_sets: list[GainSet], t_final: float, **changes
) -> SimResult:
    """All gain sets of one case in one batched simulation (B = number of gain sets)."""
    return simulate(case_experiment(arm, case, t_final, **changes), _gains(gain_sets))


def _rms_after(res: SimResult, t0: float) -> np.ndarray:
    """RMS error per joint over the samples with t > t0 (B, n)."""
    mask = res.t > t0
    return np.sqrt(np.mean(res.error[:, mask] ** 2, axis=1))


def _case_entries(res: SimResult, case: Case, gain_sets: list[GainSet], t_final: float):
    entries = []
    rms = res.rms()
    late = _rms_after(res, 1.0)
    metrics = res.metrics()
    for i, g in enumerate(gain_sets):
        entries.append(
            {
                "name": f"{case.name}/{g.name}",
                "gain_set": g.name,
                "trajectory": case.name,
                "description": case.description,
                "gains": {"kp": [g.kp] * 2, "kd": [g.kd] * 2, "ki": [g.ki] * 2},
                "t_final": t_final,
                "dt": DT,
                "q0": list(case.q0),
                "v0": list(case.v0),
                "disturbance": case.disturbed,
                "rms": rms[i].tolist(),
                "rms_after_1s": late[i].tolist(),
                "max_abs_error": metrics.max_abs_error[i].tolist(),
                "peak_torque": metrics.peak_torque[i].tolist(),
                "rms_torque": metrics.rms_torque[i].tolist(),
                "diverged": bool(res.diverged[i]),
            }
        )
    return entries


def _analysis(arm: Arm, gain: GainSet, tuned: TuningResult, from_reference: dict) -> dict:
    """Numbers behind the report's discussion, each computed here."""
    out: dict[str, Any] = {}
    # RMS against the run length, from one long recorded run: RMS(T)² = Σ_{k<=N_T} e² / N_T.
    long = _simulate_case(arm, CASES[0], [gain], max(LENGTHS))
    sq = np.cumsum(long.error[0, 1:] ** 2, axis=0)
    counts = [round(T / DT) for T in LENGTHS]
    out["rms_vs_length_case1"] = {
        "t_final": list(LENGTHS),
        "rms": [np.sqrt(sq[n - 1] / n).tolist() for n in counts],
    }
    out.update(from_reference)
    # The pure-RMS optimum: with an exact model the error obeys ë + Kd ė + Kp e = 0, so the cost
    # only falls as Kp grows; for each Kp the best Kd is close to sqrt(Kp) (damping ratio 1/2).
    kps = [100.0, 300.0, 645.477, 1000.0]
    kds = np.concatenate([np.linspace(0.5, 2.0, 61) * np.sqrt(kp) for kp in kps])
    kp_col = np.repeat(kps, 61)
    step_exp = tuning_experiment(arm).replace(solver=ACCURATE)
    r = simulate(step_exp, ComputedTorque(kp_col[:, None], kds[:, None]), record=False)
    cost = r.rms().sum(axis=1)
    scan = []
    for i, kp in enumerate(kps):
        j = 61 * i + int(np.argmin(cost[61 * i : 61 * (i + 1)]))
        scan.append(
            {
                "kp": kp,
                "best_kd": float(kds[j]),
                "sqrt_kp": float(np.sqrt(kp)),
                "cost": float(cost[j]),
            }
        )
    out["pure_rms_optimum_scan"] = scan
    paper_step = simulate(step_exp, PAPER_PSO.controller(), record=False)
    out["step_cost_paper_gains"] = float(paper_step.rms().sum())
    out["step_cost_tuned_gains"] = float(tuned.cost)
    return out


def _reference_state(case: Case):
    q, v, _ = case.reference(np.float64(0.0))
    return q, v


@strict_keywords
def reproduce(
    out_dir: str | Path = "results/paper",
    *,
    quick: bool = False,
    seed: int = 0,
    iterations: int | None = None,
    progress: bool = True,
    animate: bool = True,
    overwrite: bool = False,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Reproduce the paper end to end into ``out_dir``; returns the summary (also summary.json).

    Args:
        out_dir: results folder (created, checked writable and locked before the work starts:
            :func:`pdpso.files.staged_run`); the files are written into a staging folder in it
            and moved into place when the run has finished.
        overwrite: replace the files of an earlier run in ``out_dir`` (only pdpso's own:
            :data:`pdpso.files.RUN_FILES`, and only when this run has finished); without it
            such a folder is refused before any work.
        quick: fewer PSO iterations (:data:`QUICK_ITERATIONS`), same cases.
        seed: PSO seed.
        iterations: override the number of PSO iterations.
        progress: progress bar on the PSO iterations.
        animate: write ``animation_case1.html`` and ``animation_case2.html`` (meshcat).
        log: where progress messages go.
    """
    if iterations is not None:
        iterations = integer("iterations", iterations, 1)
    with staged_run(out_dir, overwrite=overwrite, what="out_dir", command="reproduce") as stage:
        summary = _reproduce(stage.folder, quick, seed, iterations, progress, animate, log)
    out = stage.out
    log(f"done in {summary['wall_time']:.1f} s: {out / 'summary.json'}, {out / 'report.md'}")
    return summary


def _reproduce(
    out: Path,
    quick: bool,
    seed: int,
    iterations: int | None,
    progress: bool,
    animate: bool,
    log: Callable[[str], None],
) -> dict[str, Any]:
    """:func:`reproduce`'s work, writing into the staging folder ``out``."""
    started = time.perf_counter()
    arm = paper_arm()
    default = QUICK_ITERATIONS if quick else PSO_SETTINGS["iterations"]
    n_iter = default if iterations is None else iterations
    cfg = PSOConfig.paper(**{**PSO_SETTINGS, "iterations": n_iter}, seed=seed)

    log(
        f"[1/4] PSO tuning on the step response: {cfg.n_particles} particles x {n_iter} "
        f"iterations, Kp in {TUNING_BOUNDS['kp']}, Kd in {TUNING_BOUNDS['kd']}"
    )
    space = SearchSpace(bounds=TUNING_BOUNDS)
    tuned = tune(tuning_experiment(arm), space, optimizer=cfg, run=RunOptions(progress=progress))
    here = GainSet(
        "pso-here",
        kp=float(tuned.gains["kp"][0]),
        kd=float(tuned.gains["kd"][0]),
        source=f"PSO run here (seed {seed}, {n_iter} iterations)",
    )
    log(
        f"      found Kp = {here.kp:.3f}, Kd = {here.kd:.3f} (cost {tuned.cost:.6f}); "
        f"paper: Kp = {PAPER_PSO.kp}, Kd = {PAPER_PSO.kd}"
    )
    gain_sets = [PAPER_PSO, here, PAPER_ZN]
    labels = {
        PAPER_PSO.name: f"paper PSO (Kp={PAPER_PSO.kp:g}, Kd={PAPER_PSO.kd:g})",
        here.name: f"PSO here (Kp={here.kp:.1f}, Kd={here.kd:.2f})",
        PAPER_ZN.name: f"Z–N PID (Kp={PAPER_ZN.kp:g}, Kd={PAPER_ZN.kd:g}, Ki={PAPER_ZN.ki:g})",
    }

    log(f"[2/4] tracking cases 1 and 2, {TRACKING_T_FINAL:g} s, sampled every {DT * 1e3:g} ms")
    step = simulate(tuning_experiment(arm).replace(solver=ACCURATE), _gains(gain_sets))
    step.save(out / "step.npz")
    results, entries, from_reference = {}, [], {}
    for case in CASES:
        # one batch: every gain set from the paper's initial state, plus the paper's gains
        # started on the reference (no initial error) for the discussion
        q_ref, v_ref = _reference_state(case)
        n_sets = len(gain_sets)
        q0 = np.array([case.q0] * n_sets + [q_ref])
        v0 = np.array([case.v0] * n_sets + [v_ref])
        both = _simulate_case(arm, case, [*gain_sets, PAPER_PSO], TRACKING_T_FINAL, q0=q0, v0=v0)
        from_reference[f"rms_{case.name}_from_reference_state"] = {
            "q0": q_ref.tolist(),
            "v0": v_ref.tolist(),
            "rms": both.rms()[n_sets].tolist(),
        }
        res = both.take(slice(0, n_sets))
        res.info["gain_sets"] = [g.name for g in gain_sets]
        res.save(out / f"{case.name}.npz")
        results[case.name] = [(labels[g.name], res, i) for i, g in enumerate(gain_sets)]
        entries += _case_entries(res, case, gain_sets, TRACKING_T_FINAL)
        for e in entries[-len(gain_sets) :]:
            log(f"      {e['name']:22s} RMS = [{e['rms'][0]:.4g}, {e['rms'][1]:.4g}] rad")

    log(
        f"      robust tuning over {ROBUST_TRAINING['n']} scenarios, compared on "
        f"{ROBUST_HOLDOUT['n']} held-out ones"
    )
    robustness = _robustness(arm, tuned, [PAPER_PSO, here, PAPER_ZN], quick, seed, progress)
    for name, row in robustness["gain_sets"].items():
        log(f"      {name:22s} held-out cost mean {row['mean']:.4g}, worst {row['worst']:.4g}")

    log(f"[3/4] figures ({time.perf_counter() - started:.1f} s)")
    from pdpso.paper.figures import paper_figures  # matplotlib only when drawing

    step_runs = [(labels[g.name], step, i) for i, g in enumerate(gain_sets)]
    figures = paper_figures(
        results,
        tuned.search,
        out / "figures",
        step_results=step_runs,
        cost_label="RMS cost (sum over joints) [rad]",
    )
    animations = {}
    if animate:
        from pdpso import viz  # meshcat only when animating

        for case in CASES:
            path = out / f"animation_{case.name}.html"
            res = SimResult.load(out / f"{case.name}.npz")
            viz.export_html(arm, res, path, item=0)
            animations[case.name] = path.name

    log(f"[4/4] analysis and summary ({time.perf_counter() - started:.1f} s)")
    analysis = _analysis(arm, PAPER_PSO, tuned, from_reference)
    analysis["ziegler_nichols"] = _ziegler_nichols_notes(arm)
    summary = {
        "paper": {
            "table1": {
                "pso": {"kp": PAPER_PSO.kp, "kd": PAPER_PSO.kd},
                "ziegler_nichols": {"kp": PAPER_ZN.kp, "kd": PAPER_ZN.kd, "ki": PAPER_ZN.ki},
            },
            "rms_case1": list(PAPER_RMS),
            "rms_case2": list(PAPER_RMS),
            "rms_ref1": list(REF1_RMS),
        },
        "settings": {
            "arm": "m1 = m2 = 1 kg point masses at the tips, a1 = a2 = 1 m, g = 9.81 m/s²",
            "control_law": "τ = M(q)(q̈_d + Kp e + Kd ė + Ki ∫e) + C(q, q̇) q̇ + G(q), e = q_d − q",
            "disturbance": "τ_d = [0.4, 0.6] sin(5πt) on the plant only: M q̈ + C q̇ + G = τ − τ_d",
            "tuning_bounds": TUNING_BOUNDS,
            "tuning_t_final": TUNING_T_FINAL,
            "tracking_t_final": TRACKING_T_FINAL,
            "dt": DT,
            "pso": {
                **PSO_SETTINGS,
                "iterations": n_iter,
                "seed": seed,
                "velocity_clamp": cfg.velocity_clamp,
                "topology": cfg.topology,
                "boundary": cfg.boundary,
            },
            "quick": quick,
            "accurate": ACCURATE.to_dict(),
            "rms_definition": "eqs. (17)-(18) over t_k = k dt, k = 1..N (t = 0 excluded)",
        },
        "tuning": tuned.to_dict(),
        "experiments": {
            "tuning": tuned.experiment.to_dict(),
            **{c.name: case_experiment(arm, c, TRACKING_T_FINAL).to_dict() for c in CASES},
        },
        "cases": entries,
        "robustness": robustness,
        "analysis": analysis,
        "files": {
            "figures": {k: f"figures/{v.name}" for k, v in figures.items()},
            "results": ["step.npz", "case1.npz", "case2.npz"],
            "animations": animations,
        },
        "versions": versions(),
        "wall_time": None,
    }
    summary["wall_time"] = time.perf_counter() - started
    atomic_write(out / "summary.json", json.dumps(jsonable(summary), indent=2, allow_nan=False))
    write_report(summary, out / "report.md", figure_prefix="figures/")
    return summary


def _robustness(
    arm: Arm,
    tuned: TuningResult,
    gain_sets: list[GainSet],
    quick: bool,
    seed: int,
    progress: bool,
) -> dict[str, Any]:
    """The robustness table: robust tuning on :data:`ROBUST_TRAINING` scenarios of the step
    response, then the paper's gains, the nominal-tuned ones, the robust-tuned ones and Z–N on
    :data:`ROBUST_HOLDOUT` other scenarios (the same for all four)."""
    exp = tuning_experiment(arm)
    training = Scenarios(exp, **ROBUST_SCENARIOS, **ROBUST_TRAINING)
    iterations = ROBUST_QUICK_ITERATIONS if quick else ROBUST_PSO["iterations"]
    cfg = PSOConfig.paper(**{**PSO_SETTINGS, **ROBUST_PSO, "iterations": iterations}, seed=seed)
    found = tune(
        exp,
        SearchSpace(bounds=TUNING_BOUNDS),
        Cost(**ROBUST_AGGREGATE),
        cfg,
        scenarios=training,
        run=RunOptions(nominal_gains=tuned.gains, progress=progress),
    )
    robust_set = GainSet(
        "pso-robust",
        kp=float(found.gains["kp"][0]),
        kd=float(found.gains["kd"][0]),
        source=f"PSO over {len(training)} scenarios (seed {seed}, {iterations} iterations)",
    )
    held_out = Scenarios(exp, **ROBUST_SCENARIOS, **ROBUST_HOLDOUT)
    every = [*gain_sets, robust_set]
    ctrl = _gains(every)
    costs, _ = evaluate(
        get_executor("local"),
        Batch(tuple(held_out.experiments()), Cost()),
        {"kp": ctrl.kp, "kd": ctrl.kd, "ki": ctrl.ki},
    )
    rows = {}
    for g, c in zip(every, costs, strict=True):
        rows[g.name] = {
            "kp": g.kp,
            "kd": g.kd,
            "ki": g.ki,
            **statistics(c, ROBUST_AGGREGATE["alpha"]),
            "diverged": int(np.sum(~np.isfinite(c))),
        }
    return {
        "scenarios": {k: list(v) for k, v in ROBUST_SCENARIOS.items()},
        "training": {**ROBUST_TRAINING, **ROBUST_AGGREGATE},
        "holdout": dict(ROBUST_HOLDOUT),
        "pso": cfg.to_dict(),
        "objective": "rms of the step response, summed over joints [rad]",
        "search_cost": found.cost,
        "search_time": found.timings["search"],
        "training_costs": found.robust.to_dict()["summary"],
        "gain_sets": rows,
    }


def _ziegler_nichols_notes(arm: Arm) -> dict[str, Any]:
    """The ultimate-gain experiment on the paper's loop and on one where it is meaningful; each
    entry says whether an ultimate gain was found, and what it is or why there is none."""
    notes: dict[str, Any] = {}
    settings = {
        "computed_torque_exact_continuous": (
            "computed-torque P control of the paper's arm, exact model, continuous control",
            Experiment(arm=arm),
            "computed_torque",
        ),
        "independent_friction_200hz": (
            "independent-joint P control, viscous friction 1 N·m·s/rad in the plant, "
            "zero-order hold at 200 Hz",
            Experiment(arm=arm, **ZN_DEMO),
            "independent_pid",
        ),
    }
    for key, (setting, exp, law) in settings.items():
        try:
            found = ziegler_nichols(exp, law=law, rule="pid")
        except ZieglerNicholsError as e:
            notes[key] = {"setting": setting, "found": False, "reason": str(e)}
        else:
            notes[key] = {"setting": setting, "found": True, **found.to_dict()}
    return notes


def _fmt(values, digits: int = 4) -> str:
    return " / ".join(f"{v:.{digits}g}" for v in values)


@strict_keywords
def write_report(summary: dict[str, Any], path: str | Path, figure_prefix: str = "figures/"):
    """Write the reproduction report (Markdown) from a summary; every number comes from it.

    Args:
        summary: the reproduction's summary (as in ``summary.json``).
        path: the Markdown file to write (atomically: it is rendered in full first, and a crash
            while writing leaves the previous file whole).
        figure_prefix: the figures' folder relative to ``path``, as used in the links.

    Raises:
        ConfigError: ``path``'s folder does not exist or cannot be written.
    """
    from pdpso.paper.report import render_report

    return atomic_write(path, render_report(summary, figure_prefix))


@strict_keywords
def publish(
    results: str | Path = "results/paper",
    doc: str | Path = "docs/reproduction.md",
    figures: str | Path = "docs/reproduction",
) -> Path:
    """Copy a reproduction's report and figures into the documentation folder.

    The report is rendered again from ``summary.json`` with links to ``figures``; nothing is
    recomputed. Run ``python -m pdpso.paper`` after ``make reproduce``. Everything is checked
    before anything is written, and every file is written atomically.

    Args:
        results: the folder holding ``summary.json`` and the figures.
        doc: the report to write.
        figures: the folder to copy the figures into (inside ``doc``'s folder).

    Raises:
        ConfigError: no readable reproduction summary in ``results``, a figure it lists is
            missing, ``figures`` is not inside ``doc``'s folder, or a folder cannot be written.
    """
    results, doc, figures = Path(results), Path(doc), Path(figures)
    source = results / "summary.json"
    try:
        summary = json.loads(source.read_text(encoding="utf-8"))
        listed = summary["files"]["figures"]
        copies = {figures / Path(rel).name: results / rel for rel in listed.values()}
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as e:
        expected = "a reproduction's summary.json (pdpso reproduce)"
        raise ConfigError("results", expected, f"{source} ({e})") from e
    missing = [str(p) for p in copies.values() if not p.is_file()]
    if missing:
        raise ConfigError("results", "the figures its summary.json lists", f"missing {missing}")
    try:
        prefix = f"{figures.resolve().relative_to(doc.parent.resolve()).as_posix()}/"
    except ValueError as e:
        raise ConfigError("figures", f"a folder inside {doc.parent}", str(figures)) from e
    check_writable(doc.parent, "doc")
    check_writable(figures, "figures")
    for target, rel in copies.items():
        atomic_write(target, rel.read_bytes())
    return write_report(summary, doc, figure_prefix=prefix)
