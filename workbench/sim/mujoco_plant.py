r"""MuJoCo as an independent plant for the design's compiled ``controller_step``.

``wb.simulate(design, plant="mujoco", sampling={...}, mujoco={...})`` (or ``[plant] kind =
"mujoco"`` and a ``[mujoco]`` table in TOML, ``--plant mujoco`` on the CLI) runs the sampled-data
loop of :mod:`workbench.sim.sampled` -- the same sensor, ``controller_step``, delay and actuator --
with MuJoCo's physics in place of the workbench's own plant::

    y_k, yd_k = sensor(q(t_k), qd(t_k));  tau_c_k, z_{k+1} = controller_step(dt, t_k, y_k, ...)
    qfrc_applied = A(tau_c_{k-d})   held for the n = dt / timestep physics steps of [t_k, t_{k+1}]
                 + tau_ext(t, q, qd, p)   (a disturbance: at every evaluation of the dynamics)

**Disturbance.** The design's disturbance enters as the generalized force ``tau_ext`` of
:attr:`workbench.ClosedLoop.disturbance_fn`, the Function the workbench's own plant calls
(``J(q)^T F`` for a tip force or wrench ``F`` in world axes at the tip frame's origin; joint
torques as they are), compiled, and evaluated by MuJoCo's control callback (``mjcb_control``,
set for the run and restored after) at every evaluation of the dynamics: each physics step, and
each stage of RK4, at that stage's time ``d.time`` and state (continuous joints read as
``(cos, sin)``). So RK4 keeps its 4th order with a disturbance of ``(t, q, qd)``.

**Model import.** The robot's URDF, loaded by MuJoCo's own URDF importer, with every
``<visual>`` and ``<collision>`` element dropped (so no meshes are read and there are no
contacts) and the compiler options ``discardvisual="true" fusestatic="false"
balanceinertia="false" inertiafromgeom="false"``: the URDF's inertials are used as written and
fixed joints keep their links as bodies (the joint set is the URDF's moving joints). A moving
joint that the workbench's model locks (the panda's fingers) becomes a fixed joint at its
neutral value 0. **Drive terms** (:mod:`workbench.model.drive`, ``robot.drive``: the URDF's
``<dynamics damping friction>`` and a ``drive`` table) are MuJoCo's per dof: ``armature`` =
armature, ``damping`` = viscous, ``frictionloss`` = Coulomb (the values MuJoCo compiled from the
URDF are replaced by the robot's). MuJoCo's ``frictionloss`` is a friction *constraint* (it
sticks at rest), the workbench's plant the smooth :math:`F_c \tanh(\dot q / v_s)`: the two agree
once :math:`|\dot q| \gg v_s` and differ at low speed, so a run with Coulomb friction warns
(:class:`MujocoPlantWarning`, also in ``summary["warnings"]``; ``passive_note`` of
:func:`mujoco_check`). A drive **offset** ``Fo`` (a constant torque the workbench's plant
subtracts) is a constant joint force: one actuator per joint with an offset, named
``workbench_offset_<joint>``, with gain 0 and the affine bias ``-Fo`` (``biasprm = (-Fo, 0, 0)``,
added with :class:`mujoco.MjSpec` after the import), so ``qfrc_actuator = -Fo`` at every
evaluation of the dynamics, in the Python and the compiled loop alike, and ``qfrc_applied`` stays
the command's. Joint limits are dropped (the workbench's plant has none). Gravity is the robot's. Joints are matched by name; a MuJoCo
joint with no workbench joint, or one of another type, is refused.

**Continuous joints** are mapped: MuJoCo's hinge angle :math:`\theta` is the workbench's
:math:`(\cos\theta, \sin\theta)` (initial state: :math:`\theta = \mathrm{atan2}(s, c)`), their
velocities are the same.

**Equivalence first.** :func:`mujoco_check` compares MuJoCo's mass matrix (``mj_fullM``) and bias
forces (``qfrc_bias``: Coriolis, centrifugal and gravity) with the workbench's ``M(q)`` and
``h(q, qd)`` on seeded states: the relative difference of a state is
:math:`\max_{ij}|M^{mj}_{ij} - M_{ij}| / \max_{ij}|M_{ij}|`, and the same for ``h``.
A simulation runs the check once per robot and refuses a model above :data:`CHECK_TOL`.

**True-plant error.** ``plant.theta`` scales every body of the true plant, ``pi_b -> (1 +
theta_b) pi_b`` (:func:`workbench.loop.closed_loop.true_pi`): here every MuJoCo body moved by the
workbench's body ``b`` (its own joint's body and the links fixed to it) gets its mass and
rotational inertia times ``1 + theta_b`` (the centre of mass does not move). ``plant.payload``
(kg) is a point mass at the tip frame, folded into the tip's MuJoCo body (mass, centre of mass,
principal inertia re-derived).

**Options** (``mujoco={...}`` / ``[mujoco]``; unknown keys refused): ``timestep`` (s) [the smaller
of 1 ms and half the control period; the period must be a whole number of steps];
``integrator`` ``"Euler" | "RK4" | "implicit" | "implicitfast"`` ["implicitfast"];
``armature``, ``damping``, ``frictionloss`` (a scalar or one per joint, added to the robot's drive terms) [0].

**Another true plant.** With ``plant_robot`` (:attr:`workbench.Design.plant_robot`) MuJoCo imports
that robot's URDF and drive terms; the controller keeps the design's model.

**An identified region as the uncertainty** (:mod:`workbench.sim.sweep_region`): a run's true plant
is the robot of its parameters ``plant.dpi`` (and ``plant.theta``: ``(1 + theta_b) pi_b + dpi_b``,
as :func:`workbench.loop.plant.true_pi` plus the offsets) and of its drive-term parameters
(``plant.armature``, ``plant.viscous``, ``plant.coulomb``, ``plant.offset``; the plant robot's
other drive terms kept). It is written as a URDF (:func:`workbench.ident.consistent.identified_urdf`:
each body's inertial on its joint's link, links fixed to it massless) in a temporary folder,
imported as above (the equivalence check run on it), its drive terms set per dof, and the folder
removed: every draw of a region sweep is its own MuJoCo model (:mod:`workbench.sim.mujoco_drive`).

**Output grid.** MuJoCo's state exists at its steps only: between two steps a grid time's ``qpos``
is their cubic Hermite interpolant (``qvel`` the slopes) and ``qvel`` the linear one.

**The loop** is compiled C (:mod:`workbench.sim.mujoco_loop`: the generated ``controller_step`` and
the loop linked against the wheel's ``libmujoco``) for robots without continuous joints; the
Python loop (the same arithmetic) serves the rest and ``backend="vm"``. MuJoCo's own warnings (a
bad state, after which it would reset) end the run with a ``diverged`` status quoting them.

**Not covered.** Contacts and joint limits are dropped by design; a jump of the disturbance in time
(a step's ``t_on``) is no break of MuJoCo's integrator: the physics step across it is integrated
through it (an O(timestep) error once), where the workbench's plant stops at it.
``res.parameters["plant"]`` records the MuJoCo version, every option, the import notes, the check,
the disturbance (or None) and which loop ran.
"""
from __future__ import annotations

import math
import threading
import time
import warnings
import xml.etree.ElementTree as ET

import numpy as np

from ..errors import WorkbenchError
from .mujoco_drive import offset_model, region_robot
from .mujoco_settings import INTEGRATORS, KEYS, KINDS, plant_kind, resolve_options, table_errors

__all__ = ["KEYS", "KINDS", "INTEGRATORS", "CHECK_TOL", "mujoco_check", "mujoco_model", "import_urdf", "table_errors",
           "plant_kind", "resolve_options", "run_mujoco", "MujocoPlant", "MujocoPlantWarning"]

#: The largest relative difference of ``M`` and ``h`` a MuJoCo model may have to be simulated.
CHECK_TOL = 1e-8
COMPILER = {"discardvisual": "true", "fusestatic": "false", "balanceinertia": "false", "inertiafromgeom": "false"}
MOVING = ("revolute", "continuous", "prismatic")


class MujocoPlantWarning(UserWarning):
    """MuJoCo's plant differs from the workbench's own by design: its Coulomb friction (``frictionloss``) is
    a constraint that sticks at low speed, the workbench's the smooth ``Fc tanh(qd / vs)``."""


def _fmt(vs):
    return f"{vs:g}" if isinstance(vs, float) else "[" + ", ".join(f"{x:g}" for x in vs) + "]"


def _mujoco():
    try:
        import mujoco
    except ImportError:
        raise WorkbenchError("MuJoCo is not installed: pip install mujoco") from None
    return mujoco


class _Quiet:
    """MuJoCo's warnings into ``.said`` while inside (its default handler prints them and appends them
    to ``MUJOCO_LOG.TXT`` in the working directory: the user's folder is not MuJoCo's log)."""

    def __enter__(self):
        mj = _mujoco()
        self.said, self.prev = [], mj.get_mju_user_warning()
        mj.set_mju_user_warning(lambda msg: self.said.append(" ".join(str(msg).split())))
        return self

    def __exit__(self, *exc):
        _mujoco().set_mju_user_warning(self.prev)


# ---------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------
def import_urdf(robot):
    """``(urdf text, notes)``: the robot's URDF as MuJoCo's importer gets it (module docstring)."""
    try:
        root = ET.parse(robot.urdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise WorkbenchError(f"cannot read the URDF of robot '{robot.name}' for MuJoCo: {exc}") from None
    dropped = 0
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
                dropped += 1
    names = set(robot.joint_names)
    locked = []
    for j in root.iter("joint"):
        for e in j.findall("limit"):
            j.remove(e)  # dropped: the workbench's plant has no joint limits
        if j.get("type") in MOVING and j.get("name") not in names:
            j.set("type", "fixed")  # locked at its neutral value 0 (the workbench's reduced model)
            for tag in ("mimic", "axis", "dynamics"):
                for e in j.findall(tag):
                    j.remove(e)
            locked.append(j.get("name"))
    for e in root.findall("mujoco"):
        root.remove(e)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", COMPILER)
    notes = {"dropped_visual_collision": dropped, "locked_joints": locked, "compiler": dict(COMPILER),
             "joint_limits": "dropped", "contacts": "none (no collision geometry)"}
    return ET.tostring(root, encoding="unicode"), notes


_MODELS = {}
#: Held while a run steps MuJoCo: its warning handler and control callback are process-wide.
_GLOBALS = threading.RLock()


class MujocoPlant:
    """A robot's MuJoCo model and its map to the workbench's coordinates.

    Attributes
    ----------
    model : mujoco.MjModel
        The model as imported (nominal; a run changes a copy).
    qadr, vadr : ndarray of int
        Per workbench joint: MuJoCo's ``qpos`` and ``qvel`` addresses.
    owner : ndarray of int
        Per MuJoCo body: the workbench body (0-based) that moves it, or -1 (fixed to the world).
    """

    def __init__(self, robot):
        mj = _mujoco()
        self.robot = robot
        text, self.notes = import_urdf(robot)
        offset = robot.drive.offset
        try:
            with _Quiet() as q:
                m = mj.MjModel.from_xml_string(text) if not np.any(offset) else offset_model(text, robot, offset)
            self.notes["mujoco_warnings"] = q.said
        except ValueError as exc:
            msg = " ".join(str(exc).split())
            raise WorkbenchError(f"MuJoCo refuses the URDF of robot '{robot.name}': {msg}") from None
        m.opt.gravity[:] = robot.gravity
        m.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_LIMIT) | int(mj.mjtDisableBit.mjDSBL_CONTACT)
        kin = robot.symbolic().kinematics
        names = [m.joint(i).name for i in range(m.njnt)]
        extra = sorted(set(names) - {j.name for j in kin.joints})
        if extra:
            raise WorkbenchError(f"MuJoCo's model of robot '{robot.name}' has joint(s) the workbench's has not: {', '.join(extra)}")
        want = {"revolute": mj.mjtJoint.mjJNT_HINGE, "continuous": mj.mjtJoint.mjJNT_HINGE, "prismatic": mj.mjtJoint.mjJNT_SLIDE}
        self.qadr, self.vadr, self.cont = np.zeros(robot.nv, int), np.zeros(robot.nv, int), []
        self.iq = np.zeros(robot.nv, int)
        jid_of = {}
        for j in kin.joints:
            if j.name not in names:
                raise WorkbenchError(f"MuJoCo's model of robot '{robot.name}' has no joint '{j.name}'")
            i = names.index(j.name)
            if m.jnt_type[i] != want[j.kind]:
                raise WorkbenchError(f"joint '{j.name}' of robot '{robot.name}' is {j.kind} but MuJoCo made it "
                                     f"{mj.mjtJoint(m.jnt_type[i]).name}")
            self.qadr[j.idx_v], self.vadr[j.idx_v], self.iq[j.idx_v] = m.jnt_qposadr[i], m.jnt_dofadr[i], j.idx_q
            if j.kind == "continuous":
                self.cont.append(j.idx_v)
            jid_of[i] = robot.model.getJointId(j.name) - 1
        self.owner = np.full(m.nbody, -1)
        for b in range(1, m.nbody):
            a = b
            while a > 0 and m.body_jntnum[a] == 0:
                a = m.body_parentid[a]
            if a > 0:
                self.owner[b] = jid_of[int(m.body_jntadr[a])]
        self.identity = not self.cont and np.array_equal(self.qadr, np.arange(robot.nv)) and np.array_equal(self.vadr, np.arange(robot.nv))
        self.model = m
        self.version = mj.__version__
        self.urdf_passive = {k: [float(x) for x in getattr(m, f"dof_{k}")[self.vadr]] for k in ("damping", "frictionloss")}
        self.drive = robot.drive  # MuJoCo's per-dof values are the robot's drive terms (module docstring)
        m.dof_armature[self.vadr] = self.drive.armature
        m.dof_damping[self.vadr] = self.drive.viscous
        m.dof_frictionloss[self.vadr] = self.drive.coulomb
        self._check = None

    def passive_note(self):
        """One line on the Coulomb friction the two plants model differently (MuJoCo's ``frictionloss``
        constraint, the workbench's smooth form), or None when the robot has none."""
        fc = self.drive.coulomb
        if not np.any(fc):
            return None
        return (f"robot '{self.robot.name}': Coulomb friction {[float(x) for x in fc]} N m is MuJoCo's frictionloss "
                f"constraint (it sticks at rest) and the workbench plant's smooth Fc tanh(qd / {_fmt(self.drive.smoothing)}): "
                "the two plants agree at speed and differ near rest")

    # coordinates ------------------------------------------------------------
    def to_qpos(self, q, qpos):
        """Write the workbench's ``q`` (nq) into MuJoCo's ``qpos``."""
        for i in range(self.robot.nv):
            iq = self.iq[i]
            qpos[self.qadr[i]] = math.atan2(q[iq + 1], q[iq]) if i in self.cont else q[iq]

    def from_qpos(self, qpos, q):
        """Write MuJoCo's ``qpos`` into the workbench's ``q`` (nq)."""
        for i in range(self.robot.nv):
            iq, a = self.iq[i], qpos[self.qadr[i]]
            if i in self.cont:
                q[iq], q[iq + 1] = math.cos(a), math.sin(a)
            else:
                q[iq] = a

    # the true plant ---------------------------------------------------------
    def true_model(self, theta=None, payload=None, options=None):
        """A copy of the model with the true-plant error (module docstring) and the options applied."""
        import copy

        mj = _mujoco()
        m = copy.copy(self.model)
        if theta is not None:
            th = np.broadcast_to(np.atleast_1d(np.asarray(theta, dtype=float)), (self.robot.model.njoints - 1,))
            for b in range(1, m.nbody):
                if self.owner[b] >= 0:
                    m.body_mass[b] *= 1.0 + th[self.owner[b]]
                    m.body_inertia[b] *= 1.0 + th[self.owner[b]]
        if payload:
            self._add_point_mass(m, float(payload))
        if options is not None:
            m.opt.timestep = options["timestep"]
            m.opt.integrator = int(getattr(mj.mjtIntegrator, INTEGRATORS[options["integrator"].lower()]))
            m.dof_armature[self.vadr] += options["armature"]
            m.dof_damping[self.vadr] += options["damping"]
            m.dof_frictionloss[self.vadr] += options["frictionloss"]
        return m

    def _add_point_mass(self, m, mp):
        """Fold a point mass ``mp`` at the tip frame into the MuJoCo body of the tip's joint."""
        mj = _mujoco()
        fr = self.robot.model.frames[self.robot.tip_id]
        jname = self.robot.model.names[fr.parentJoint]
        b = int(m.jnt_bodyid[mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, jname)])
        r = np.asarray(fr.placement.translation, dtype=float)  # in the joint's frame = the MuJoCo body's frame
        m0, c = float(m.body_mass[b]), m.body_ipos[b].copy()
        R = np.zeros(9)
        mj.mju_quat2Mat(R, m.body_iquat[b])
        R = R.reshape(3, 3)
        Ic = R @ np.diag(m.body_inertia[b]) @ R.T
        M = m0 + mp
        cn = (m0 * c + mp * r) / M
        par = lambda mass, d: mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))  # noqa: E731
        I = Ic + par(m0, c - cn) + par(mp, r - cn)
        w, V = np.linalg.eigh(0.5 * (I + I.T))
        if np.linalg.det(V) < 0:
            V[:, 0] = -V[:, 0]
        qt = np.zeros(4)
        mj.mju_mat2Quat(qt, V.ravel())
        m.body_mass[b], m.body_ipos[b], m.body_iquat[b], m.body_inertia[b] = M, cn, qt, np.maximum(w, 0.0)

    def check(self, *, n=8, seed=0):
        """:func:`mujoco_check` of this model (computed once per seed and count)."""
        if self._check is None or self._check["seed"] != seed or self._check["n"] != n:
            self._check = _check(self, n, seed)
        return self._check


def mujoco_model(robot):
    """The :class:`MujocoPlant` of a robot (a :class:`workbench.Robot` or a name), built once."""
    from ..model.robots import Robot, load_robot

    if not isinstance(robot, Robot):
        robot = load_robot(robot)
    key = (str(robot.urdf), tuple(robot.joint_names), tuple(robot.gravity), tuple(np.asarray(robot.symbolic().pi).ravel()),
           tuple(x for v in robot.drive.as_dict().values() for x in np.atleast_1d(v)))
    if key not in _MODELS:
        _MODELS[key] = MujocoPlant(robot)
    return _MODELS[key]


def _check(pl, n, seed):
    mj = _mujoco()
    robot, m = pl.robot, pl.model
    d = mj.MjData(m)
    sym = robot.symbolic()
    Q, V, _ = robot.random_state(seed, n)
    Mf = np.zeros((m.nv, m.nv))
    states, dM, dh = [], [], []
    for k in range(n):
        q, v = np.asarray(Q[:, k], dtype=float), np.asarray(V[:, k], dtype=float)
        pl.to_qpos(q, d.qpos)
        d.qvel[pl.vadr] = v
        with _Quiet():
            mj.mj_forward(m, d)
        try:
            mj.mj_fullM(m, d, Mf)  # MuJoCo >= 3.4
        except TypeError:
            mj.mj_fullM(m, Mf, d.qM)
        Mmj = Mf[np.ix_(pl.vadr, pl.vadr)]
        hmj = d.qfrc_bias[pl.vadr]
        Mwb = np.asarray(sym.M(q), dtype=float)
        hwb = np.asarray(sym.h(q, v), dtype=float).ravel()
        dM.append(float(np.max(np.abs(Mmj - Mwb)) / max(float(np.max(np.abs(Mwb))), 1e-300)))
        dh.append(float(np.max(np.abs(hmj - hwb)) / max(float(np.max(np.abs(hwb))), 1e-12)))
        states.append({"q": [float(x) for x in q], "qd": [float(x) for x in v], "M_rel_diff": dM[-1], "h_rel_diff": dh[-1]})
    mx = max(max(dM), max(dh))
    return {"robot": robot.name, "mujoco": pl.version, "seed": seed, "n": n, "max_rel_diff": mx,
            "M_max_rel_diff": max(dM), "h_max_rel_diff": max(dh), "tolerance": CHECK_TOL, "passes": bool(mx <= CHECK_TOL),
            "states": states, "joints": {j: int(i) for j, i in zip(robot.joint_names, pl.vadr)}, "import": pl.notes,
            "urdf_passive": pl.urdf_passive, "drive": pl.drive.as_dict(), "passive_note": pl.passive_note()}


def mujoco_check(robot, *, n=8, seed=0):
    """Compare MuJoCo's ``M`` (``mj_fullM``) and bias forces (``qfrc_bias``) with the workbench's
    ``M(q)`` and ``h(q, qd)`` on ``n`` seeded states (:meth:`workbench.Robot.random_state`).

    Returns
    -------
    dict
        ``max_rel_diff`` (the largest relative difference over the states, of ``M`` and of ``h``:
        :math:`\\max|X^{mj} - X| / \\max|X|`), ``M_max_rel_diff``, ``h_max_rel_diff``, ``states``
        (``q``, ``qd`` and the two differences of each), ``passes`` (``max_rel_diff <=``
        :data:`CHECK_TOL`), ``seed``, ``n``, the MuJoCo version, the joint map and the import notes;
        ``urdf_passive`` (the URDF's joint ``damping`` and ``frictionloss`` per joint as MuJoCo compiled
        them, replaced by the robot's drive terms), ``drive`` (the drive terms both plants apply; the
        armature is in both ``M``, friction outside ``M`` and ``h``, so outside the check) and
        ``passive_note`` (one line on Coulomb friction, which the two plants model differently, else None).
    """
    return mujoco_model(robot).check(n=n, seed=seed)


# ---------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------
def run_mujoco(design, cl, p, x0, grid, s, tab, *, progress=None, backend="auto"):
    """The sampled-data loop on MuJoCo's physics (module docstring), on the output ``grid``.

    Returns ``(sig, samples, info)`` as :func:`workbench.sim.sampled.run_sampled`, with ``info["plant"]``
    the record for ``res.parameters["plant"]``.
    """
    from . import sampled_parts as sp

    mj = _mujoco()
    robot = cl.plant_robot if cl.plant_robot is not None else design.robot  # the true plant's robot
    nq, nv, nxp = robot.nq, robot.nv, robot.nq + robot.nv
    opts = resolve_options(design, tab, s)
    wall0 = time.perf_counter()
    sl = cl.param_slices()
    region = "plant.dpi" in sl  # a design over an identified region: the run's robot is its own model
    if region:
        with region_robot(robot, cl, p) as rob:
            plant = MujocoPlant(rob)
    else:
        plant = mujoco_model(robot)
    chk = plant.check()
    if not chk["passes"]:
        raise WorkbenchError(f"design {design.name}: MuJoCo's model of robot '{robot.name}' differs from the workbench's "
                             f"(max relative difference of M, h {chk['max_rel_diff']:.3g} > {CHECK_TOL:g}; "
                             "inertias MuJoCo re-derives or joints it cannot map)")
    theta = None if region else p[sl["plant.theta"]]  # a region's robot has theta in its inertias
    payload = float(p[sl["plant.payload"]][0]) if "plant.payload" in sl else None
    m = plant.true_model(theta, payload, opts)
    d = mj.MjData(m)
    warn = sp.stability_warnings(design, cl, s)
    for w in warn:
        warnings.warn(w, sp.SampledDataWarning, stacklevel=4)
    if plant.passive_note():
        warnings.warn(plant.passive_note(), MujocoPlantWarning, stacklevel=4)
        warn.append(plant.passive_note())
    step, stepf = sp.compiled_step(design, s["method"], s["substeps"], backend, s.get("limits"))
    dt, T, nsub, h = s["dt"], float(grid[-1]), opts["substeps"], opts["timestep"]
    ts = np.arange(int(math.ceil(T / dt - 1e-9))) * dt
    K = len(ts)
    QR0, QR1, QR2 = sp.mapped(sp.reference_function(cl), [ts[:, None], p], K)
    sensor = sp.Sensor(robot, s, K)
    umax, rl = sp.actuator_limits(cl, p, s)
    dl = s["delay"]
    pstep = np.concatenate([cl.block_vector("controller", p)] + ([cl.block_vector("observer", p)] if cl.observer else []))
    nz = step.nz
    dist = cl.disturbance_fn  # the Function the workbench's plant calls (None without a disturbance)
    pdist = cl.block_vector("disturbance", p) if dist is not None else None
    Y, YD = np.full((K, nq), np.nan), np.full((K, nv), np.nan)
    TC, TA = np.full((K, nv), np.nan), np.full((K, nv), np.nan)
    Z = np.full((K + 1, nz), np.nan)
    x0 = np.asarray(x0, dtype=float)
    Z[0] = np.concatenate([x0[nxp : nxp + step.nz_law], step.z0[step.nz_law :]])
    # a grid time t = (a + f) h between physics steps a and a + 1: MuJoCo's state there, interpolated
    gt = np.asarray(grid, dtype=float) / h
    ga = np.floor(gt + 1e-9).astype(np.int64)
    gf = np.where(gt - ga > 1e-9, gt - ga, 0.0)
    stops = np.unique(np.concatenate([ga, ga[gf > 0] + 1]))
    snaps = {}
    plant.to_qpos(x0[:nq], d.qpos)
    d.qvel[plant.vadr] = x0[nq:nxp]
    with _Quiet():
        mj.mj_forward(m, d)
    if plant.identity:
        qv, qdv = d.qpos, d.qvel  # views: MuJoCo's coordinates are the workbench's
    else:
        qv, qdv = np.zeros(nq), np.zeros(nv)
    sb, srun = stepf.buffer()
    dt_a, t_a = np.array([dt]), np.zeros(1)
    for i, a in enumerate((dt_a, t_a, Y[0], YD[0], QR0[0], QR1[0], QR2[0], Z[0], pstep)):
        sb.set_arg(i, memoryview(a))
    frc = d.qfrc_applied
    vadr = plant.vadr
    bound2 = sp.DIVERGED * sp.DIVERGED
    status, g, NS, cur, k_cur = "ok", 0, len(stops), 0, -1
    bad = [int(getattr(mj.mjtWarning, f"mjWARN_BAD{w}")) for w in ("QPOS", "QVEL", "QACC")]
    quiet = _Quiet()  # MuJoCo's own warnings (it resets the state on a bad one): into the status
    tsl = ts.tolist()
    last_prog, prog_every = 0.0, T / 20
    wall_build = time.perf_counter() - wall0
    wall1 = time.perf_counter()

    def state():
        if not plant.identity:
            plant.from_qpos(d.qpos, qv)
            qdv[:] = d.qvel[vadr]

    def record(upto):
        nonlocal g
        while g < NS and stops[g] <= upto:
            if stops[g] == upto:
                snaps[upto] = (d.qpos.copy(), d.qvel.copy())
            g += 1

    from .mujoco_loop import fused_for, run_fused

    fused = fused_for(step, plant, sensor, backend, dist)
    held = np.zeros(nv)  # the Python loop's torque, for its control callback with a disturbance
    cb = _control_callback(plant, _dist_function(dist, backend), pdist, held) if dist is not None and isinstance(fused, str) else None
    _GLOBALS.acquire()  # MuJoCo's warning handler and control callback are the process's: one run at a time
    said = quiet.__enter__().said
    prev_cb = mj.get_mjcb_control()
    if cb is not None:
        mj.set_mjcb_control(cb)
    try:
        if not isinstance(fused, str):  # the compiled loop (workbench.sim.mujoco_loop)
            k_cur, cur = run_fused(fused, m, d, plant, sensor, locals(), snaps, said)
            raise _Done
        state()
        for k in range(K):
            k_cur = k
            record(cur)
            sensor.read(k, qv, qdv, Y[k], YD[k])
            t_a[0] = tsl[k]
            for j, a in ((2, Y[k]), (3, YD[k]), (4, QR0[k]), (5, QR1[k]), (6, QR2[k]), (7, Z[k])):
                sb.set_arg(j, memoryview(a))
            sb.set_res(0, memoryview(TC[k]))
            sb.set_res(1, memoryview(Z[k + 1]))
            srun()
            a = sp.apply_actuator(k, TC, TA, Z, dl, umax, rl, ts)
            if dist is not None:
                held[:] = a  # qfrc_applied = held + tau_ext, written by the control callback
            elif plant.identity:
                frc[:] = a
            else:
                frc[vadr] = a
            end = cur + nsub
            while cur < end:  # up to the next grid point inside the period, then on
                nxt = min(end, int(stops[g])) if g < NS and stops[g] > cur else end
                mj.mj_step(m, d, nxt - cur)
                cur = nxt
                if d.warning[bad[0]].number or d.warning[bad[1]].number or d.warning[bad[2]].number:
                    raise sp.Diverged(cur * h, "MuJoCo: " + (said[0] if said else "a bad position, velocity or acceleration"))
                state()
                record(cur)
            v = float(np.dot(qv, qv)) + float(np.dot(qdv, qdv))
            if not v <= bound2:
                raise sp.Diverged(cur * h, "the plant state is " + ("not finite" if not math.isfinite(v) else f"beyond {sp.DIVERGED:g}"))
            if progress is not None and cur * h - last_prog >= prog_every:
                last_prog = cur * h
                progress(float(last_prog))
        record(cur)
    except _Done:
        pass
    except sp.Diverged as exc:
        k_cur, cur = exc.k_cur if hasattr(exc, "k_cur") else (k_cur, cur)
        status = f"diverged at t = {exc.t:.6g} s: {exc.why}"
        warn.append(f"design {design.name}: the sampled-data run {status}")
    finally:
        if cb is not None:
            mj.set_mjcb_control(prev_cb)
        quiet.__exit__()
        _GLOBALS.release()
    if progress is not None:
        progress(float(cur * h))
    wall = time.perf_counter() - wall1
    samples = {"t": ts, "y": Y, "yd": YD, "tau": TA, "tau_c": TC, "z": Z[:K]}
    warn += sp.limits_lines(design, step, s, samples, (QR0, QR1, QR2), pstep)
    XG = _grid_states(plant, ga, gf, h, snaps)
    sig = sp.held_signals(cl, p, grid, XG, samples, step, pstep, dt, compiled=backend != "vm")
    rec = {"kind": "mujoco", "mujoco_version": plant.version, "timestep": opts["timestep"], "integrator": opts["integrator"],
           "physics_steps_per_sample": nsub, **{k: [float(x) for x in opts[k]] for k in ("armature", "damping", "frictionloss")},
           "urdf_damping": [float(x) for x in plant.model.dof_damping[vadr]],
           "urdf_frictionloss": [float(x) for x in plant.model.dof_frictionloss[vadr]],
           "drive": plant.drive.as_dict(), "plant_robot": robot.name,
           "offset": "qfrc_actuator = -Fo (a bias actuator per joint with an offset)" if np.any(plant.drive.offset) else None,
           "region": "the run's robot of plant.dpi and the drive-term parameters, written as a URDF" if region else None,
           "gravity": [float(x) for x in m.opt.gravity], "import": plant.notes,
           "check": {k: chk[k] for k in ("max_rel_diff", "M_max_rel_diff", "h_max_rel_diff", "seed", "n", "tolerance")},
           "output_grid": "between physics steps: cubic Hermite of qpos, linear of qvel",
           "disturbance": None if dist is None else {
               "name": design.disturbance.name, "target": design.disturbance.target,
               "applied": "qfrc_applied += tau_ext(t, q, qd, p) at every evaluation of the dynamics (mjcb_control)"},
           "loop": "python: " + fused if isinstance(fused, str) else "compiled C (workbench.sim.mujoco_loop)"}
    info = {"status": status, "stats": {"physics_steps": int(cur), "samples": int(k_cur + 1)}, "backend": "mujoco",
            "wall": wall, "wall_build": wall_build, "warnings": warn, "n_samples": K, "last_sample": k_cur, "plant": rec}
    return sig, samples, info


def _dist_function(fun, backend):
    """The disturbance Function compiled to C (the CasADi VM's with ``backend="vm"`` or without a compiler)."""
    if backend != "vm":
        try:
            from ..codegen import compiled

            return compiled(fun, jacobian=False, progress=False)
        except (ImportError, WorkbenchError):
            pass
    return fun


def _control_callback(plant, fun, pdist, held):
    """MuJoCo's control callback of the Python loop: ``qfrc_applied[vadr] = held + tau_ext(t, q, qd, p)``
    at every evaluation of the dynamics (each step; each RK4 stage), as the compiled loop's ``wb_control``."""
    nq, vadr = plant.robot.nq, plant.vadr
    q = np.zeros(nq)
    te = np.zeros(plant.robot.nv)
    buf, run = fun.buffer()
    t = np.zeros(1)
    qd = np.zeros(plant.robot.nv)
    pd = np.ascontiguousarray(pdist, dtype=float)
    for i, a in enumerate((t, q, qd, pd)):
        buf.set_arg(i, memoryview(a))
    buf.set_res(0, memoryview(te))

    keep = (buf, pd)  # the buffer and the arrays it points into live as long as the callback

    def control(m, d, keep=keep):
        t[0] = d.time
        plant.from_qpos(d.qpos, q)
        qd[:] = d.qvel[vadr]
        run()
        d.qfrc_applied[vadr] = held + te

    return control


def _grid_states(plant, ga, gf, h, snaps):
    """The plant state ``[q, qd]`` at the grid times ``(a + f) h``: MuJoCo's state at step ``a``, or
    between steps ``a`` and ``a + 1`` the cubic Hermite interpolant of ``qpos`` (with ``qvel`` as its
    slope; error O(h^4)) and the linear one of ``qvel`` (NaN after a divergence)."""
    robot = plant.robot
    nq, nv = robot.nq, robot.nv
    XG = np.full((len(ga), nq + nv), np.nan)
    q = np.zeros(nq)
    for i, (a, f) in enumerate(zip(ga.tolist(), gf.tolist())):
        if a not in snaps or (f > 0 and a + 1 not in snaps):
            continue
        p0, v0 = snaps[a]
        if f > 0:
            p1, v1 = snaps[a + 1]
            h00, h10, h01, h11 = 2 * f**3 - 3 * f**2 + 1, f**3 - 2 * f**2 + f, -2 * f**3 + 3 * f**2, f**3 - f**2
            pos = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1  # hinge and slide joints: qpos' = qvel
            vel = (1 - f) * v0 + f * v1
        else:
            pos, vel = p0, v0
        plant.from_qpos(pos, q)
        XG[i, :nq], XG[i, nq:] = q, vel[plant.vadr]
    return XG


class _Done(Exception):
    """The compiled loop ran to its end."""

