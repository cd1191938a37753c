"""The MuJoCo plant's drive offsets and the robots of an identified region (:mod:`workbench.sim.mujoco_plant`).

* :func:`offset_model`: a drive offset ``Fo`` as a constant joint force, one actuator per joint with
  an offset (``workbench_offset_<joint>``, gain 0, affine bias ``-Fo``), added to the imported
  model with :class:`mujoco.MjSpec`: ``qfrc_actuator = -Fo`` at every evaluation of the dynamics.
* :func:`region_robot`: the true plant of a run over an identified region as a
  :class:`workbench.Robot` whose URDF (in a temporary folder, removed afterwards) MuJoCo imports.
"""
from __future__ import annotations

import contextlib

import numpy as np

__all__ = ["OFFSET_ACTUATOR", "offset_model", "region_robot"]

#: Name of the actuator that applies joint ``<joint>``'s drive offset.
OFFSET_ACTUATOR = "workbench_offset_{joint}"


def offset_model(text, robot, offset):
    """The MuJoCo model of the URDF ``text`` with one bias actuator of force ``-Fo`` per joint of
    ``robot`` whose ``offset`` is not zero (module docstring)."""
    import mujoco as mj

    spec = mj.MjSpec.from_string(text)
    for jn, fo in zip(robot.joint_names, offset):
        if fo != 0:
            a = spec.add_actuator()
            a.name, a.target, a.trntype = OFFSET_ACTUATOR.format(joint=jn), jn, mj.mjtTrn.mjTRN_JOINT
            a.gaintype, a.biastype = mj.mjtGain.mjGAIN_FIXED, mj.mjtBias.mjBIAS_AFFINE
            a.gainprm[0] = 0.0
            a.biasprm[:3] = [-float(fo), 0.0, 0.0]
    return spec.compile()


@contextlib.contextmanager
def region_robot(robot, cl, p):
    """The true plant of a design over an identified region at the closed loop ``cl``'s parameters ``p``,
    over the plant robot ``robot``: a :class:`workbench.Robot` with the inertias ``(1 + theta_b) pi_b +
    dpi_b`` (:func:`workbench.loop.plant.true_pi` plus ``plant.dpi``) and the drive terms of the
    parameters ``plant.armature`` ... ``plant.offset`` (``robot``'s other drive terms and
    ``coulomb_velocity`` kept), its URDF written by :func:`workbench.ident.consistent.identified_urdf`
    into a temporary folder that exists while the context is open."""
    import shutil
    import tempfile
    from pathlib import Path

    import casadi as ca
    import pinocchio as pin

    from ..ident.consistent import identified_urdf
    from ..loop.plant import DRIVE_PARAMETERS, true_pi
    from ..model.drive import drive_from
    from ..model.robots import Robot

    sl = cl.param_slices()
    theta = np.asarray(p[sl["plant.theta"]], float)
    pi = np.asarray(ca.DM(true_pi(robot, theta))).ravel() + np.asarray(p[sl["plant.dpi"]], float)
    table = {}
    for f in DRIVE_PARAMETERS.values():
        if f"plant.{f}" in sl:
            v = np.asarray(p[sl[f"plant.{f}"]], float)
            table[f] = (v if f == "offset" else np.maximum(v, 0.0)).tolist()
    drive = drive_from(table, robot.nv, robot.drive, what="the region's plant: drive")
    model = robot.model.copy()
    for b in range(model.njoints - 1):
        model.inertias[b + 1] = pin.Inertia.FromDynamicParameters(pi[10 * b:10 * b + 10])
    folder = Path(tempfile.mkdtemp(prefix="workbench-mujoco-region-"))
    try:
        path = folder / f"{robot.name}_draw.urdf"
        path.write_text(identified_urdf(robot, pi, ()))
        yield Robot(robot.name, path, model, robot.tip_id, "a robot of an identified region", drive=drive)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
