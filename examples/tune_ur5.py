"""Tune a UR5's per-joint gains under its limits, and compare them with the paper's gains.

Run: python examples/tune_ur5.py OUT [--overwrite] [--particles 20] [--iterations 25] [--seed 0]

The experiment is ``pdpso.Experiment(arm=ur5)`` with its defaults: the default task (quintic
moves from home to two seeded targets and back, inside the position and velocity limits),
control sampled at the UR's 500 Hz, the URDF's effort limits saturating the actuators and its
friction on the plant. ``pdpso.tune`` searches each joint's natural frequency and damping ratio
(Kp = ω², Kd = 2ζω) in the box it derives from the control rate; gain sets that leave a limit,
saturate more than 1 % of the time or do not keep a 6 dB gain margin and a 45° phase margin in
the sampled loop are penalised. The default budget (20 particles x 25 iterations) is small, so
that this runs in well under a minute on a quiet 2-core machine (a smaller swarm may find no
gain set that keeps the margins on all six joints): the gains it finds are a start, not an
optimum; raise --particles/--iterations for a real run. Writes OUT/gains.json (joint name ->
kp, kd, ki) and OUT/summary.json (the whole
run; ``pdpso simulate --from OUT/summary.json`` re-runs it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import pdpso

PAPER_KP, PAPER_KD = 645.477, 43.905  # the paper's Table 1 (PSO row), the same on every joint
MAX_SATURATION = 0.01


def limit_table(arm: pdpso.Arm, res: pdpso.SimResult) -> None:
    """Per joint: gains' RMS error, peak |τ| against the effort limit, saturation, peak |q̇|."""
    use = res.limits()
    rms = res.rms()[0]
    peak_tau = np.nanmax(np.abs(res.tau[0]), axis=0)
    peak_v = np.nanmax(np.abs(res.v[0]), axis=0)
    print(
        f"  {'joint':<22} {'RMS [rad]':>10} {'peak |τ| / limit [N·m]':>24} {'saturated':>9} "
        f"{'peak |q̇| / limit [rad/s]':>26} {'beyond q-limit':>14}"
    )
    for j, name in enumerate(arm.joint_names):
        print(
            f"  {name:<22} {rms[j]:>10.2e} {peak_tau[j]:>11.1f} / {arm.effort_limits[j]:<10.1f} "
            f"{use.saturated[0, j]:>9.1%} {peak_v[j]:>12.2f} / {arm.velocity_limits[j]:<11.2f} "
            f"{use.excursion[0, j]:>14.3g}"
        )
    within = bool(use.within(MAX_SATURATION)[0])
    print(f"  summed RMS {rms.sum():.4e} rad; within the limits: {'yes' if within else 'NO'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="output folder (gains.json, summary.json)")
    parser.add_argument("--overwrite", action="store_true", help="replace files already in OUT")
    parser.add_argument("--particles", type=int, default=20)
    parser.add_argument("--iterations", type=int, default=25)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    gains_file, summary_file = args.out / "gains.json", args.out / "summary.json"
    existing = [str(p) for p in (gains_file, summary_file) if p.exists()]
    if existing and not args.overwrite:  # refuse before the search, not after it
        sys.exit(f"refusing to overwrite {', '.join(existing)}; pass --overwrite to replace")

    arm = pdpso.Arm.from_robot_data("ur5")
    exp = pdpso.Experiment(arm=arm)
    print(
        f"UR5, default task: {exp.t_final:g} s, control at {exp.rate:g} Hz, "
        f"effort limits {arm.effort_limits.tolist()} N·m, "
        f"velocity limits {arm.velocity_limits.tolist()} rad/s"
    )
    start = time.perf_counter()
    result = pdpso.tune(
        exp,
        pdpso.SearchSpace(sharing="per_joint"),
        pdpso.Cost(max_saturation=MAX_SATURATION),
        pdpso.PSOConfig(n_particles=args.particles, iterations=args.iterations, seed=args.seed),
        run=pdpso.RunOptions(progress=True),
    )
    wall = time.perf_counter() - start
    evaluations = result.search.n_evaluations
    print(
        f"\ntuned in {wall:.0f} s: {evaluations} simulations "
        f"({args.particles} particles x {result.search.n_iterations} iterations), "
        f"{result.early_stopped} stopped early; search cost {result.cost:.4e}"
    )
    print("gains per joint:")
    for j, name in enumerate(arm.joint_names):
        print(
            f"  {name:<22} Kp {result.gains['kp'][j]:>10.1f} 1/s²"
            f"   Kd {result.gains['kd'][j]:>7.1f} 1/s"
        )
    print("tuned gains on the experiment:")
    limit_table(arm, result.simulation)

    paper = pdpso.simulate(exp, pdpso.ComputedTorque(kp=PAPER_KP, kd=PAPER_KD))
    print(f"\nthe paper's gains (Kp {PAPER_KP}, Kd {PAPER_KD} on every joint), same experiment:")
    limit_table(arm, paper)
    tuned_rms, paper_rms = result.simulation.rms()[0].sum(), paper.rms()[0].sum()
    print(
        f"summed RMS: tuned {tuned_rms:.4e} rad, paper {paper_rms:.4e} rad "
        f"(ratio paper / tuned {paper_rms / tuned_rms:.2f})"
    )

    diff = np.nanmax(np.abs(result.simulation.tau[0]), axis=0) - np.nanmax(
        np.abs(paper.tau[0]), axis=0
    )
    print(f"peak |τ| per joint, tuned minus paper: {np.round(diff, 2).tolist()} N·m")
    args.out.mkdir(parents=True, exist_ok=True)
    result.save_gains(gains_file, overwrite=args.overwrite)
    summary_file.write_text(json.dumps(result.to_dict(), indent=2))
    print(f"wrote {gains_file} and {summary_file}")


if __name__ == "__main__":
    main()
