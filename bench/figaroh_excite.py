"""FIGAROH's trajectory design (``BaseOptimalTrajectory``, IPOPT) on a workbench robot, in a subprocess.

Run by ``bench/bench_excite.py`` under a timeout: ``python bench/figaroh_excite.py ROBOT OUT.json``.
FIGAROH's trajectory classes are abstract over the IPOPT problem (its examples subclass them per
robot); the subclass here is the plain one, ``BaseTrajectoryIPOPTProblem``. The configuration
(a unified FIGAROH YAML, written to a temporary folder) takes the URDF's position and velocity
limits, friction and actuator-inertia columns, and FIGAROH's example settings (7 waypoints, 2 s
segments, regressor sampled at 20 Hz, 100 IPOPT iterations per segment, 2 segments). The result,
the sampled trajectory, is scored by the workbench's metric: the condition number of the
unit-norm-column base regressor with the drive-term columns
(:func:`workbench.ident.excite.condition_number`).
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SEGMENTS = 2


def _config(robot, path):
    m = robot.model
    lo, hi = np.asarray(m.lowerPositionLimit), np.asarray(m.upperPositionLimit)
    pos = [float(x) for pair in zip(lo, hi) for x in pair]
    text = f"""robot:
  name: "{robot.name}"
  properties:
    joints:
      active_joints: {json.dumps(list(robot.joint_names))}
      joint_limits:
        position: {json.dumps(pos)}
        velocity: {json.dumps([float(v) for v in m.velocityLimit])}
        acceleration: {json.dumps([10.0] * m.nv)}
        torque: {json.dumps([float(v) for v in m.effortLimit])}
tasks:
  identification:
    enabled: true
    problem:
      include_external_forces: false
      use_joint_torques: true
      model_components:
        friction: true
        joint_offset: false
        actuator_inertia: true
        static_regressor: true
        inertia_regressor: true
    signal_processing:
      sampling_frequency: 1000.0
      cutoff_frequency: 5.0
      filter_type: "butterworth"
      filter_order: 4
  optimal_trajectory:
    enabled: true
    problem:
      soft_lim: 0.1
      max_attempts: 500
      max_iterations: 100
    trajectory:
      waypoints: 7
      frequency: 20
      segment_duration: 2.0
    constraints:
      velocity_scaling: 0.5
      acceleration_scaling: 0.5
"""
    Path(path).write_text(text)
    return path


def _meshless(urdf, path):
    """The URDF without ``<visual>``/``<collision>`` (FIGAROH's loader builds geometry models; the
    design needs none and the meshes' ``package://`` paths do not resolve from a copy)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(urdf).getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    Path(path).write_text(ET.tostring(root, encoding="unicode"))
    return path


def main(robot_name, out):
    import workbench as wb
    from figaroh.optimal.base_optimal_trajectory import BaseOptimalTrajectory, BaseTrajectoryIPOPTProblem
    from figaroh.tools.load_robot import load_robot
    from workbench.ident.columns import base_set, columns
    from workbench.ident.excite import condition_number

    class Plain(BaseOptimalTrajectory):
        def create_ipopt_problem(self, n_joints, n_wps, Ns, tps, vel_wps, acc_wps, wp_init, vel_wp_init, acc_wp_init,
                                 W_stack):
            return BaseTrajectoryIPOPTProblem(self, n_joints, n_wps, Ns, tps, vel_wps, acc_wps, wp_init, vel_wp_init,
                                              acc_wp_init, W_stack)

    robot = wb.load_robot(robot_name)
    np.random.seed(0)  # FIGAROH draws its initial waypoints with numpy's global generator
    with tempfile.TemporaryDirectory() as tmp:
        cfg = _config(robot, Path(tmp) / "figaroh.yaml")
        fr = load_robot(str(_meshless(robot.urdf, Path(tmp) / "robot.urdf")), load_by_urdf=True)
        t0 = time.perf_counter()
        traj = Plain(fr, list(robot.joint_names), str(cfg))
        ps = traj.identif_config
        ps["active_joints"] = list(robot.joint_names)
        ps["act_Jid"] = [traj.model.getJointId(j) for j in ps["active_joints"]]
        ps["act_J"] = [traj.model.joints[i] for i in ps["act_Jid"]]
        ps["act_idxq"] = [J.idx_q for J in ps["act_J"]]
        ps["act_idxv"] = [J.idx_v for J in ps["act_J"]]
        traj.initialize()
        res = traj.solve(stack_reps=SEGMENTS)
        seconds = time.perf_counter() - t0
    result = {"robot": robot.name, "seconds": seconds, "segments_asked": SEGMENTS, "segments_solved": len(res["T_F"])}
    if res["T_F"]:
        P, V, A = (np.vstack([np.atleast_2d(x) for x in res[k]]) for k in ("P_F", "V_F", "A_F"))
        if P.shape[1] != robot.nq:  # FIGAROH's model has every URDF joint (the panda's fingers): the active ones
            P, V, A = P[:, ps["act_idxq"]], V[:, ps["act_idxv"]], A[:, ps["act_idxv"]]
        cols = columns(robot)
        base = base_set(cols)
        W = cols.numeric(P.T, V.T, A.T)[:, base.columns]
        result.update({"samples": int(P.shape[0]), "condition_number": float(condition_number(W)),
                       "condition_number_figaroh_metric": float(np.linalg.cond(W))})
    Path(out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
