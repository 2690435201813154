"""Tuned gains in the files a robot stack reads: the torque-equivalent joint stiffness and damping
of a computed-torque law, and a ros2_control parameters file.

pdpso tunes the acceleration gains of τ = M(q)(q̈_d + Kp e + Kd ė + Ki ∫e) + h(q, q̇): Kp [1/s²]
is no effort gain. Near a pose q the law acts on joint j like a spring and damper of stiffness
Kp_j · M_jj(q) [N·m/rad] and damping Kd_j · M_jj(q) [N·m·s/rad] (the diagonal of the mass
matrix; the coupling terms and the model's gravity and Coriolis feed-forward are what an
independent-joint controller then lacks). :func:`torque_equivalent` gives them at the arm's
home pose, with their range over the tuned run; :func:`ros2_control_yaml` writes them as the
effort gains of ros2_controllers' ``joint_trajectory_controller`` (an effort command interface
maps the trajectory error to torque through a PID per joint), at the controller's update rate.
"""

from __future__ import annotations

import json
import re
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from pdpso.tuning.result import TuningResult

#: the ros2_controllers controller the parameters file configures, and its plugin type
ROS2_CONTROLLER = "joint_trajectory_controller"
ROS2_TYPE = "joint_trajectory_controller/JointTrajectoryController"
#: at most this many poses of the tuned run give the range of M_jj over the task
RANGE_POSES = 200


#: a key YAML reads as the same text unquoted (a joint name, mostly), and words it would not
_PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")
_YAML_WORDS = {"true", "false", "null", "yes", "no", "on", "off", "y", "n"}


def yaml_text(content: dict[str, Any], title: str, indent: str = "") -> str:
    """``content`` (nested dicts of numbers, texts, bools and None) as YAML, a comment first;
    texts (and keys that are not plain names) are written as JSON strings, which YAML reads as
    they are."""
    lines = [f"# {title}"] if title else []
    for key, value in content.items():
        name = yaml_key(key)
        if isinstance(value, dict):
            lines.append(f"{indent}{name}:")
            lines.append(yaml_text(value, "", indent + "  ").rstrip("\n"))
        else:
            lines.append(f"{indent}{name}: {json.dumps(value, ensure_ascii=False)}")
    return "\n".join(lines) + "\n"


def yaml_key(key: Any) -> str:
    """``key`` as a YAML mapping key: as it is when YAML reads it back as the same text (a
    joint's name, mostly), else as a JSON string."""
    name = str(key)
    plain = _PLAIN.fullmatch(name) and name.lower() not in _YAML_WORDS
    return name if plain else json.dumps(name, ensure_ascii=False)


def torque_equivalent(result: TuningResult) -> dict[str, dict[str, Any]]:
    """Per joint: the torque-equivalent ``stiffness`` Kp·M_jj [N·m/rad or N/m], ``damping``
    Kd·M_jj [N·m·s/rad or N·s/m] and ``integral`` Ki·M_jj at the arm's home pose, and each one's
    ``[min, max]`` over the tuned run's poses (``stiffness_range``, ``damping_range``; up to
    :data:`RANGE_POSES` of them, evenly spaced in time); ``inertia`` is M_jj at home."""
    arm = result.experiment.arm
    home = np.diag(arm.mass_matrix(arm.home))
    q = result.simulation.q[0]
    q = q[np.all(np.isfinite(q), axis=1)]
    picked = q[np.unique(np.linspace(0, len(q) - 1, min(len(q), RANGE_POSES)).astype(int))]
    along = np.diagonal(arm.mass_matrix(picked), axis1=1, axis2=2) if len(picked) else home[None]
    kp, kd, ki = (np.asarray(result.gains[k], dtype=float) for k in ("kp", "kd", "ki"))
    out = {}
    for j, name in enumerate(arm.joint_names):
        lo, hi = float(along[:, j].min()), float(along[:, j].max())
        out[name] = {
            "inertia": float(home[j]),
            "stiffness": float(kp[j] * home[j]),
            "damping": float(kd[j] * home[j]),
            "integral": float(ki[j] * home[j]),
            "stiffness_range": [float(kp[j] * lo), float(kp[j] * hi)],
            "damping_range": [float(kd[j] * lo), float(kd[j] * hi)],
        }
    return out


def provenance(result: TuningResult) -> dict[str, Any]:
    """What every gains file says of its gains: feasibility, the law, the control rate [Hz]
    (None: continuous), the delay [control periods] and the experiment's fingerprint."""
    exp = result.experiment
    return {
        "feasible": result.feasible,
        "law": result.controller().law,
        "control_rate": exp.rate,
        "delay": exp.sampling.delay,
        "experiment_fingerprint": exp.fingerprint(),
    }


def ros2_control_yaml(result: TuningResult, controller: str = ROS2_CONTROLLER) -> str:
    """A ros2_control parameters file: the controller manager's ``update_rate`` (the
    experiment's control rate) and ``controller``'s type, then under the controller's
    ``ros__parameters`` its ``joints``, an ``effort`` command interface, position and velocity
    state interfaces and per joint ``gains`` {p, d, i}: the torque-equivalent stiffness,
    damping and integral gain at the home pose (:func:`torque_equivalent`). Comments say the
    law tuned, the units, the delay, feasibility and the experiment's fingerprint."""
    if result.experiment.rate is None:
        from pdpso.exceptions import ConfigError

        raise ConfigError(
            "experiment", "sampled control (a ros2_control loop runs at a rate)", "continuous"
        )
    about = provenance(result)
    equivalent = torque_equivalent(result)
    key = yaml_key(controller)
    lines = [
        "# ros2_control parameters written by pdpso",
        f"# tuned law: {about['law']}, τ = M(q)(q̈_d + Kp e + Kd ė + Ki ∫e) + h(q, q̇); these",
        "# gains are its torque equivalents at the home pose, p = Kp·M_jj [N·m/rad],",
        "# d = Kd·M_jj [N·m·s/rad], i = Ki·M_jj [N·m/(rad·s)] (no model feed-forward here)",
        f"# delay: {about['delay']} control periods; feasible: {json.dumps(about['feasible'])};",
        f"# experiment fingerprint: {about['experiment_fingerprint']}",
        "controller_manager:",
        "  ros__parameters:",
        f"    update_rate: {json.dumps(round(result.experiment.rate))}",
        f"    {key}:",
        f"      type: {ROS2_TYPE}",
        f"{key}:",
        "  ros__parameters:",
        "    joints:",
        *(f"      - {yaml_key(name)}" for name in equivalent),
        "    command_interfaces:",
        "      - effort",
        "    state_interfaces:",
        "      - position",
        "      - velocity",
        "    gains:",
    ]
    for name, row in equivalent.items():
        gains = {"p": row["stiffness"], "d": row["damping"], "i": row["integral"]}
        lines.append(f"      {yaml_key(name)}: {json.dumps(gains)}")
    return "\n".join(lines) + "\n"
