"""Robot profiles: the rate, the limits and the gravity handling of real robot interfaces.

``--target franka|ur|generic`` (``target=`` in Python, ``target = "..."`` in a ``[limits]``
table) fills the safety layer of ``controller_step`` (:mod:`workbench.codegen.limits`) and the
sample rate of a sampled-data run from one row of :data:`TARGETS`. Keys given beside a target
override the profile's, one by one.

Every number and its source:

``franka`` -- Franka Emika Panda through libfranka's torque interface.

* ``rate`` 1000 Hz: libfranka's real-time loop runs at 1 kHz (``franka::kDeltaT = 1e-3`` in
  ``include/franka/rate_limiting.h``; "Robot and interface specifications",
  https://frankaemika.github.io/docs/control_parameters.html).
* ``torque`` [87, 87, 87, 87, 12, 12, 12] N m: :math:`\\tau_{j,max}` of the table "Limits for
  Panda" of the same page.
* ``torque_rate`` 1000 N m/s per joint: :math:`\\dot\\tau_{j,max}` of that table, the value of
  ``franka::kMaxTorqueRate`` that libfranka's rate limiter (``franka::limitRate``,
  ``src/command_saturation.cpp``) applies.
* ``gravity`` ``"robot"``: libfranka's ``franka::Torques`` are "joint-level torque commands
  without gravity and friction" (``include/franka/control_types.h``): the robot adds its own
  gravity model.

``ur`` -- a Universal Robots UR5 / UR5e through RTDE and URScript ``direct_torque``.

* ``rate`` 500 Hz: the e-Series controller's RTDE and ``direct_torque`` cycle ("Sets the
  target torque for all robot joints at 500Hz", URScript manual, ``direct_torque``,
  https://www.universal-robots.com/manuals/EN/HTML/SW5_25_1/Content/prod-scriptmanual/all_scripts/direct_torque.htm).
  A CB3 controller's RTDE runs at 125 Hz: give ``--rate 125`` for one.
* ``torque`` [150, 150, 150, 28, 28, 28] N m: UR's "Max. joint torques" article
  (https://www.universal-robots.com/articles/ur-articles/max-joint-torques), as quoted in
  ``config/ur5/joint_limits.yaml`` of UniversalRobots/Universal_Robots_ROS2_Description
  (``max_effort``; the UR5e's file has the same values).
* ``torque_rate``: none published.
* ``gravity`` ``"robot"``: ``direct_torque`` "always compensates for gravity, meaning that the
  provided target torque should not include gravity compensation" (the same page; the
  ur_robot_driver's "Force and Torque Control" page says the same). This differs from a
  profile that would send the full torque (``gravity = "model"``): give that key to override.

``generic`` -- no limits and no gravity handling; the rate is the design's
(``[sampling] rate``, else the sampled-data default).
"""
from __future__ import annotations

from ..errors import WorkbenchError

__all__ = ["TARGETS", "TARGET_NAMES", "target_profile"]

#: The profiles: ``name -> {"rate": Hz or None, "torque", "torque_rate", "gravity", "robot", "source"}``
#: (sources of every number: the module docstring).
TARGETS = {
    "franka": {
        "rate": 1000.0,  # libfranka kDeltaT = 1e-3 s
        "torque": [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],  # Franka docs, "Limits for Panda", tau_j_max
        "torque_rate": 1000.0,  # Franka docs dtau_j_max; libfranka kMaxTorqueRate
        "gravity": "robot",  # franka::Torques: "without gravity and friction"
        "robot": "Franka Emika Panda (libfranka torque control)",
        "source": "https://frankaemika.github.io/docs/control_parameters.html; libfranka include/franka/rate_limiting.h, "
                  "include/franka/control_types.h",
    },
    "ur": {
        "rate": 500.0,  # e-Series RTDE / direct_torque cycle (CB3: 125 Hz)
        "torque": [150.0, 150.0, 150.0, 28.0, 28.0, 28.0],  # UR "Max. joint torques" (ur5/joint_limits.yaml max_effort)
        "torque_rate": None,  # none published
        "gravity": "robot",  # URScript direct_torque "always compensates for gravity"
        "robot": "Universal Robots UR5 / UR5e (RTDE, URScript direct_torque)",
        "source": "https://www.universal-robots.com/articles/ur-articles/max-joint-torques; URScript manual, direct_torque",
    },
    "generic": {
        "rate": None,  # the design's
        "torque": None,
        "torque_rate": None,
        "gravity": "model",
        "robot": "any robot: no limits, the design's rate",
        "source": "",
    },
}
TARGET_NAMES = tuple(TARGETS)


def target_profile(name, where=""):
    """The row of :data:`TARGETS` named ``name`` (a copy); one-line error for an unknown name."""
    if not isinstance(name, str) or name not in TARGETS:
        raise WorkbenchError(f"{where}unknown target {name!r}; known: {', '.join(TARGET_NAMES)}")
    return dict(TARGETS[name])
