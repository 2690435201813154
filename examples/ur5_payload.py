"""A UR5 carrying a payload its controller does not know: tune per-joint gains for robustness.

Run: python examples/ur5_payload.py  (writes results/ur5_payload/: summary, animation)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import pdpso
from pdpso import viz

out = Path("results/ur5_payload")
out.mkdir(parents=True, exist_ok=True)
arm = pdpso.Arm.from_robot_data("ur5")
plant = arm.perturbed(payload=2.0)  # 2 kg at the tool that the controller's model lacks
home = np.array([0.0, -1.57, 1.57, 0.0, 0.0, 0.0])
move = pdpso.sim.Quintic(
    start=home, end=home + np.array([0.8, -0.4, 0.5, 0.3, 0.3, 0.3]), duration=2.0
)

# the controller's model is the nominal UR5; the plant carries the payload; the actuators
# saturate at the URDF's effort limits
exp = pdpso.Experiment(arm=arm, plant=plant, reference=move, t_final=3.0, torque_limit="urdf")
before = pdpso.simulate(exp, pdpso.ComputedTorque(kp=100.0, kd=20.0))
tuned = pdpso.tune(
    exp,
    pdpso.SearchSpace(bounds={"kp": (10, 2000), "kd": (1, 150)}, sharing="per_joint"),
    pdpso.Cost(effort_weight=1e-4),
    pdpso.PSOConfig(n_particles=30, iterations=40, seed=0),
    run=pdpso.RunOptions(progress=True),
)
after = tuned.simulation
print("RMS per joint [rad], hand-set gains:", np.round(before.rms()[0], 5))
print("RMS per joint [rad], tuned gains:   ", np.round(after.rms()[0], 5))
(out / "summary.json").write_text(json.dumps(tuned.to_dict(), indent=2))
after.save(out / "result.npz")
print("animation:", viz.export_html(arm, after, out / "animation.html"))
