r"""Logs with a known truth: a changed URDF and drive terms, run on MuJoCo.

For checking an identification (the tests, the benchmarks, a user's own pipeline):

- :func:`perturbed_urdf` changes every link's mass and rotational inertia by a seeded factor in
  ``[1 - change, 1 + change]`` (the centre of mass stays) and adds a ``payload`` point mass at the
  tip link, at ``payload_offset`` in its frame (a solid sphere of radius :data:`PAYLOAD_RADIUS`);
- :func:`mujoco_log` runs that URDF on MuJoCo (imported as :mod:`workbench.sim.mujoco_plant`
  does) with ``dof_armature``, ``dof_damping`` and ``dof_frictionloss`` set, tracking a trajectory
  (an :class:`~workbench.ident.excite.Excitation`) with a PD plus the *nominal* model's inverse
  dynamics as feed-forward, in a Python loop at ``rate`` Hz (one MuJoCo step per sample,
  ``implicitfast``). The log holds the encoder reading (positions quantized to ``2^bits`` counts
  per revolution) and the applied torque plus Gaussian noise of ``noise`` times the joint's
  torque RMS. Every draw is seeded.

:func:`true_parameters` gives the truth as standard parameters in the order of
:class:`~workbench.ident.columns.Columns` (the changed URDF's Pinocchio parameters, then the
drive terms); ``base.grouping @ x`` is then the true base parameter vector.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError

__all__ = ["PAYLOAD_RADIUS", "perturbed_urdf", "mujoco_log", "true_parameters"]

#: Radius (m) of the payload, a uniform solid sphere.
PAYLOAD_RADIUS = 0.03


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _read_inertial(link):
    ine = link.find("inertial")
    if ine is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    o = ine.find("origin")
    xyz = np.array([float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
    rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    m = float(ine.find("mass").get("value"))
    e = ine.find("inertia")
    g = {k: float(e.get(k, 0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")} if e is not None else {}
    I = np.array([[g.get("ixx", 0), g.get("ixy", 0), g.get("ixz", 0)], [g.get("ixy", 0), g.get("iyy", 0), g.get("iyz", 0)],
                  [g.get("ixz", 0), g.get("iyz", 0), g.get("izz", 0)]])
    R = _rpy(*rpy)
    return m, xyz, R @ I @ R.T


def perturbed_urdf(robot, path, *, seed=0, change=0.25, payload=1.5, payload_offset=(0.0, 0.0, 0.05)):
    """Write the changed URDF (module docstring) to ``path``; returns ``path``."""
    from .consistent import set_inertial

    rng = np.random.default_rng(seed)
    root = ET.parse(robot.urdf).getroot()
    links = {ln.get("name"): ln for ln in root.findall("link")}
    for name in sorted(links):
        m, c, Ic = _read_inertial(links[name])
        if m <= 0:
            continue
        fm, fi = 1 + rng.uniform(-change, change, 2)
        set_inertial(links[name], m * fm, c, Ic * fi)
    tip = robot.tip if robot.tip in links else None
    if payload:
        if tip is None:
            raise WorkbenchError(f"perturbed_urdf: the tip frame '{robot.tip}' is not a URDF link")
        m, c, Ic = _read_inertial(links[tip])
        r = np.asarray(payload_offset, float)
        M = m + payload
        cn = (m * c + payload * r) / M

        def par(mass, d):
            return mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))

        sphere = 0.4 * payload * PAYLOAD_RADIUS ** 2 * np.eye(3)  # a solid sphere, not a point: MuJoCo needs I > 0
        set_inertial(links[tip], M, cn, Ic + par(m, c - cn) + par(payload, r - cn) + sphere)
    ET.indent(root)
    Path(path).write_text('<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    return Path(path)


def true_parameters(cols, true_robot, drive):
    """The truth in the order of ``cols`` (:class:`~workbench.ident.columns.Columns`): the true robot's
    Pinocchio parameters, then ``drive`` (``{"armature", "damping", "frictionloss"}`` per joint; offsets 0)."""
    m = true_robot.model
    pi = np.concatenate([np.asarray(m.inertias[i].toDynamicParameters()) for i in range(1, m.njoints)])
    vals = {"Ia": drive.get("armature"), "Fv": drive.get("damping"), "Fc": drive.get("frictionloss"), "Fo": None}
    nv = true_robot.nv
    return np.concatenate([pi] + [np.zeros(nv) if vals[t] is None else np.broadcast_to(np.asarray(vals[t], float), (nv,))
                                  for t in cols.terms])


def mujoco_log(nominal, true_robot, trajectory, drive, *, seed=0, rate=1000.0, bits=17, noise=0.01, bandwidth=30.0,
               substeps=10, integrator="implicitfast"):
    """Run the true robot on MuJoCo tracking ``trajectory`` (module docstring).

    Returns ``{"t", "q", "tau", "tau_true", "q_true", "qd_true"}`` (arrays, ``tau`` with noise,
    ``q`` quantized), a :func:`workbench.ident.data.as_log` mapping.
    """
    import mujoco
    import pinocchio as pin

    from ..sim.mujoco_plant import MujocoPlant

    plant = MujocoPlant(true_robot)
    mdl = plant.true_model()
    mdl.opt.timestep = 1.0 / (rate * substeps)
    mdl.opt.integrator = int({"euler": mujoco.mjtIntegrator.mjINT_EULER, "rk4": mujoco.mjtIntegrator.mjINT_RK4,
                              "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}[integrator])
    nv = true_robot.nv
    for key, field in (("armature", "dof_armature"), ("damping", "dof_damping"), ("frictionloss", "dof_frictionloss")):
        getattr(mdl, field)[plant.vadr] = np.broadcast_to(np.asarray(drive.get(key, 0.0), float), (nv,))
    d = mujoco.MjData(mdl)
    t, qr, qdr, qddr = trajectory.samples(rate)
    K = t.size
    nm, nd = nominal.model, nominal.model.createData()
    Mdiag = np.diag(pin.crba(nm, nd, qr[0])) + 0.0
    Kp, Kd = bandwidth ** 2 * Mdiag, 2 * bandwidth * Mdiag
    d.qpos[plant.qadr] = qr[0]
    d.qvel[plant.vadr] = 0.0
    mujoco.mj_forward(mdl, d)
    Q, QD, TAU = np.empty((K, nv)), np.empty((K, nv)), np.empty((K, nv))
    for k in range(K):
        q, qd = d.qpos[plant.qadr].copy(), d.qvel[plant.vadr].copy()
        tau = pin.rnea(nm, nd, qr[k], qdr[k], qddr[k]) + Kp * (qr[k] - q) + Kd * (qdr[k] - qd)
        Q[k], QD[k], TAU[k] = q, qd, tau
        d.qfrc_applied[plant.vadr] = tau
        mujoco.mj_step(mdl, d, nstep=substeps)
        if not np.all(np.isfinite(d.qpos)):
            raise WorkbenchError(f"mujoco_log: the simulation diverged at t = {t[k]:g} s")
    rng = np.random.default_rng(seed)
    step = 2 * np.pi / 2 ** bits
    Qm = np.round(Q / step) * step
    rms = np.sqrt(np.mean(TAU ** 2, axis=0))
    TAUm = TAU + rng.standard_normal(TAU.shape) * noise * rms
    return {"t": t, "q": Qm, "tau": TAUm, "tau_true": TAU, "q_true": Q, "qd_true": QD}
