"""The robot catalogue: the arms pdpso loads by name, their control rates and rated payloads.

:data:`ROBOTS` names the arms example-robot-data ships (and the paper's arm, shipped with
pdpso) with the rate their real controllers sample at; :data:`RATED_PAYLOAD` gives the payload
each is rated for, the upper end of a scenario's ``payload="rated"``; :data:`FLOATING_URDFS`
names example-robot-data's floating-base robots. Data only: loading is
:meth:`pdpso.model.Arm.from_robot_data`'s.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

from pdpso.checks import real
from pdpso.exceptions import ConfigError, URDFError


def robot_data_share() -> Path:
    """The ``share`` folder of the installed ``example-robot-data`` package.

    Its ``package://example-robot-data/...`` mesh URIs resolve with this folder in
    ``package_dirs``. Found through ``importlib.metadata``, not a fixed path.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as e:
        raise URDFError(
            "example-robot-data", "not installed; run `pip install example-robot-data`"
        ) from e
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "example-robot-data" in parts and "share" in parts:
            share = Path(str(dist.locate_file(Path(*parts[: parts.index("share") + 1]))))
            if share.is_dir():
                return share
    raise URDFError("example-robot-data", "installed, but its share/ folder was not found")


@dataclass(frozen=True)
class RobotSpec:
    """An arm shipped by example-robot-data (or by pdpso itself).

    Attributes:
        name: the name users type (``pdpso robots`` lists them).
        urdf: path of the URDF below ``share/example-robot-data/robots``.
        locked_joints: joints fixed at 0 so that only the arm remains (grippers, fingers).
        description: one line for listings.
        control_rate: the rate the robot's real controller samples at [Hz] (the manufacturer's
            control loop), None for continuous control.
        srdf: path of the SRDF below ``share/example-robot-data/robots`` when it is not named
            like the URDF (:meth:`Arm.from_urdf` finds those); None: look for one.
    """

    name: str
    urdf: str
    locked_joints: tuple[str, ...] = ()
    description: str = ""
    control_rate: float | None = 1000.0
    srdf: str | None = None


#: The arms :meth:`Arm.from_robot_data` loads by name, name → :class:`RobotSpec`.
#:
#: Control rates (``Arm.control_rate``, the rate the real controller samples at):
#:
#: ===================  =========  ==============================================
#: robot                rate [Hz]  source
#: ===================  =========  ==============================================
#: ``paper``            None       continuous control, as in the paper
#: ``ur3/ur5/ur10``     500        the e-Series control loop (RTDE, servoj)
#: ``panda``            1000       Franka Control Interface (libfranka)
#: every other one      1000       a typical joint-torque loop; not a datasheet
#: ===================  =========  ==============================================
#:
#: SRDFs (home pose, end effector): the ones example-robot-data ships next to the URDF are found
#: by name (panda, kinova, xarm7, z1); UR5's is named explicitly (``ur5.srdf``, which holds only
#: collision pairs, so UR5's home is the middle of its limits).
ROBOTS: dict[str, RobotSpec] = {
    spec.name: spec
    for spec in (
        RobotSpec(
            "ur3",
            "ur_description/urdf/ur3_robot.urdf",
            (),
            "Universal Robots UR3, 6-DOF",
            control_rate=500.0,
        ),
        RobotSpec(
            "ur5",
            "ur_description/urdf/ur5_robot.urdf",
            (),
            "Universal Robots UR5, 6-DOF",
            control_rate=500.0,
            srdf="ur_description/srdf/ur5.srdf",
        ),
        RobotSpec(
            "ur10",
            "ur_description/urdf/ur10_robot.urdf",
            (),
            "Universal Robots UR10, 6-DOF",
            control_rate=500.0,
        ),
        RobotSpec(
            "panda",
            "panda_description/urdf/panda.urdf",
            ("panda_finger_joint1", "panda_finger_joint2"),
            "Franka Emika Panda, 7-DOF (fingers locked)",
            control_rate=1000.0,
        ),
        RobotSpec("kinova", "kinova_description/robots/kinova.urdf", (), "Kinova Jaco arm"),
        RobotSpec("xarm7", "xarm_description/urdf/xarm7.urdf", (), "UFactory xArm7, 7-DOF"),
        RobotSpec("so100", "so_arm_description/urdf/so100.urdf", (), "SO-100 arm"),
        RobotSpec("z1", "z1_description/urdf/z1.urdf", (), "Unitree Z1 arm"),
        RobotSpec(
            "double_pendulum",
            "double_pendulum_description/urdf/double_pendulum.urdf",
            (),
            "Double pendulum (2-DOF)",
        ),
    )
}

#: The URDFs of example-robot-data that describe floating-base robots (legged robots, humanoids,
#: flying and mobile robots), as paths below ``share/example-robot-data/robots``. The source is
#: example-robot-data's own loaders (``python/example_robot_data/robots_loader.py``, ``talos.py``
#: and ``human.py`` of its sources): these are the files they load with a free-flyer root joint
#: (``free_flyer = True``), and the other variants of the same robots' descriptions that no loader
#: names (``romeo_small``, ``talos_reduced_corrected``, ``iris``). Their root link is a base that
#: moves freely, so :meth:`Arm.from_urdf` refuses them unless ``fixed_base=True`` bolts that base
#: in place. Left out though the loaders give them a free flyer: ``so100`` and ``so101``, desk arms
#: that are screwed to a table in use (:data:`ROBOTS` tunes ``so100``).
FLOATING_URDFS = frozenset(
    {
        "a1_description/urdf/a1.urdf",
        "alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf",
        "anymal_b_simple_description/robots/anymal.urdf",
        "anymal_b_simple_description/robots/anymal-kinova.urdf",
        "anymal_c_simple_description/urdf/anymal.urdf",
        "b1_description/urdf/b1.urdf",
        "b1_description/urdf/b1-z1.urdf",
        "bolt_description/robots/bolt.urdf",
        "borinot_description/urdf/borinot_flying_arm_2.urdf",
        "centauro_description/urdf/centauro.urdf",
        "g1_description/urdf/g1_29dof_rev_1_0.urdf",
        "g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf",
        "go1_description/urdf/go1.urdf",
        "go2_description/urdf/go2.urdf",
        "hector_description/robots/quadrotor_base.urdf",
        "hextilt_description/urdf/hextilt_flying_arm_5.urdf",
        "human_description/robots/human.urdf",
        "hyq_description/robots/hyq_no_sensors.urdf",
        "icub_description/robots/icub.urdf",
        "icub_description/robots/icub_reduced.urdf",
        "iris_description/robots/iris.urdf",
        "iris_description/robots/iris_simple.urdf",
        "laikago_description/urdf/laikago.urdf",
        "pr2_description/urdf/pr2.urdf",
        "quadruped_description/urdf/quadruped.urdf",
        "romeo_description/urdf/romeo.urdf",
        "romeo_description/urdf/romeo_laas_small.urdf",
        "romeo_description/urdf/romeo_small.urdf",
        "simple_humanoid_description/urdf/simple_humanoid.urdf",
        "simple_humanoid_description/urdf/simple_humanoid_classical.urdf",
        "solo_description/robots/solo.urdf",
        "solo_description/robots/solo12.urdf",
        "talos_data/robots/talos_full_v2.urdf",
        "talos_data/robots/talos_full_v2_box.urdf",
        "talos_data/robots/talos_reduced.urdf",
        "talos_data/robots/talos_reduced_box.urdf",
        "talos_data/robots/talos_reduced_corrected.urdf",
    }
)

#: the control rate [Hz] of an arm loaded from a user's own URDF, unless told otherwise
DEFAULT_CONTROL_RATE = 1000.0

#: Rated payloads [kg] of the arms pdpso knows by name (``Arm.robot``; see
#: :data:`pdpso.model.ROBOTS`), the upper end of ``payload="rated"``:
#:
#: ==========  ========  ====================================================================
#: robot       kg        source
#: ==========  ========  ====================================================================
#: ``ur3``     3         Universal Robots data sheet
#: ``ur5``     5         Universal Robots data sheet
#: ``ur10``    10        Universal Robots data sheet
#: ``panda``   3         Franka Emika data sheet
#: ``kinova``  2.6       Kinova data sheet of the JACO² 6-DOF arm (the j2s6s200 model that
#:                       example-robot-data ships), mid-range continuous payload
#: ``xarm7``   3.5       UFactory data sheet
#: ``z1``      2         Unitree data sheet of the Z1 Air (the Z1 Pro's is 3–5 kg)
#: ``so100``   0.2       an estimate: the open-source SO-100 has no data sheet
#: ``paper``   0.5       pdpso's choice, half the 1 kg tip mass (the paper states none)
#: ==========  ========  ====================================================================
#:
#: An arm not in the table (a URDF of your own, ``double_pendulum``) gets no payload from
#: ``"rated"``; give a range instead.
RATED_PAYLOAD: dict[str, float] = {
    "ur3": 3.0,
    "ur5": 5.0,
    "ur10": 10.0,
    "panda": 3.0,
    "kinova": 2.6,
    "xarm7": 3.5,
    "z1": 2.0,
    "so100": 0.2,
    "paper": 0.5,
}

#: the paper's 2-link arm, shipped with pdpso, and its name in :meth:`Arm.from_robot_data`
PAPER_URDF = Path(__file__).resolve().parents[1] / "data" / "two_link_arm.urdf"
PAPER_ROBOT = "paper"


def _robot_urdf_name(robot: str) -> str | None:
    """The file name of a named robot's URDF (None for an unknown name)."""
    if robot == PAPER_ROBOT:
        return PAPER_URDF.name
    return Path(ROBOTS[robot].urdf).name if robot in ROBOTS else None


def _control_rate(rate: float | None) -> float | None:
    expected = "a finite rate > 0 [Hz], or None for continuous control"
    if rate is None:
        return None
    value = real("control_rate", rate, expected)
    if value <= 0:
        raise ConfigError("control_rate", expected, rate)
    return value
