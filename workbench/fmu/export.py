r"""FMI 2.0 Co-Simulation FMUs of a design's controller and plant (``workbench fmu``).

:func:`export_fmu` writes ``<design>_controller.fmu`` and ``<design>_plant.fmu`` into a folder
(:func:`workbench.io.output.output_dir`'s rules: a user's file is never overwritten), FMI 2.0 with
a Co-Simulation and a Model Exchange interface. Each holds
``modelDescription.xml``, a ``binaries/linux64`` shared library built here with the C compiler, and
its complete C sources (``sources/``, with ``buildDescription.xml``: FMPy and other importers
rebuild it elsewhere). The layout is the Modelica Association's Reference-FMUs': the model in one
C file (``model.c``), the FMI glue shared and generic (``fmi2_glue.c``, ``glue.h``), and
``modelDescription.xml`` and ``config.h`` generated from one table
(:class:`workbench.fmu.model_description.VariableTable`).

**The controller FMU** is the design's ``controller_step``
(:func:`workbench.codegen.discrete.discretize`, the Function the sampled-data runs call), generated
by CasADi as ``<id>_step.c``. Its inputs ``y[i], yd[i], qr[i], qrd[i], qrdd[i]`` (1-based), its
outputs are the step's outputs but ``z_next`` (``tau[i]``; ``status`` when the step has one), every
entry of the step's ``p_layout`` is a tunable parameter (``controller.Kp[1]``, ...), ``period`` a
fixed parameter and ``z`` discrete locals named by the ``z_layout`` (``z.qhat[1]``, ...). Timing:
direct feedthrough (Mealy); see ``c/controller_model.c``. Its Model Exchange interface has a time
event at every sample, where the step runs on the inputs then set; ``tau`` is held between events.

**The plant FMU** integrates the right-hand side of :func:`workbench.sim.sampled_parts.plant_loop`
(the design's true plant with model error and disturbance, the torque a parameter: the function the
compiled sampled loop integrates) with that loop's Dormand-Prince 5(4) C code, to the design's
tolerances. Input ``tau[i]`` (clamped to the design's saturation, or the ``[actuator]`` table's
``u_max``), outputs ``q[i], qd[i]``, fixed parameters ``q0[i], qd0[i]`` (the start; the design's
initial state). The plant also has a Model Exchange interface: its states are ``q, qd``
(``der(q[i])``, ``der(qd[i])`` declared), the design's breaks are time events; not with the safety
layer's ``gravity = "robot"`` (the robot's compensation is sampled). The sensor model
(quantization, noise) and the actuator's rate limit are the importer's: they are not in the FMUs.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import tempfile
import zipfile
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .model_description import (VariableTable, build_description_xml, c_array, config_header, guid_of,
                                model_description_xml)

__all__ = ["export_fmu", "FmuSources", "controller_sources", "plant_sources", "build_fmu", "fmu_rate",
           "C_FLAGS", "PLATFORM", "STEP_INPUT_BLOCKS"]

#: The compiler flags of the binaries built here (the sources build with any C99 compiler).
C_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall")
#: The FMI 2.0 platform folder of the binaries built here.
PLATFORM = "linux64"
#: Inputs of ``controller_step`` that are FMU inputs (the others: dt is the period, t the sample time,
#: z the discrete state, p the parameters).
STEP_INPUT_BLOCKS = ("y", "yd", "qr", "qrd", "qrdd")
_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
_CG_OPTIONS = {"with_header": True, "casadi_real": "double", "casadi_int": "long long int", "verbose": False}


class FmuSources:
    """One FMU before it is built: its identifier, ``modelDescription.xml`` and ``sources/`` files."""

    def __init__(self, identifier, xml, files, c_files):
        self.identifier = identifier
        self.xml = xml
        self.files = dict(files)  # name -> text
        self.c_files = list(c_files)


def _c_text(name):
    return resources.files("workbench.fmu").joinpath("c", name).read_text()


def _identifier(name):
    s = re.sub(r"\W", "_", str(name)).strip("_") or "design"
    return s if not s[0].isdigit() else f"d_{s}"


def _generate(fun, name):
    """CasADi's C of ``fun`` renamed ``name``: ``{name}.c`` and ``{name}.h`` as texts."""
    from ..codegen import renamed

    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(name, dict(_CG_OPTIONS))
        cg.add(renamed(fun, name))
        cg.generate(tmp + os.sep)
        return {f"{name}.c": Path(tmp, f"{name}.c").read_text(), f"{name}.h": Path(tmp, f"{name}.h").read_text()}


def _common_files():
    files = {h: _c_text(h) for h in _HEADERS}
    files["glue.h"] = _c_text("glue.h")
    files["fmi2_glue.c"] = _c_text("fmi2_glue.c")
    files["LICENSE-FMI.txt"] = _c_text("LICENSE-FMI.txt")
    return files


def _finish(table, identifier, model_name, description, defines, extra, files, c_files, *, dt, stop, tol,
            variable_step, model_exchange):
    """The GUID over everything generated, then ``config.h``, ``modelDescription.xml`` and ``buildDescription.xml``."""
    def xml_of(guid):
        return model_description_xml(table, model_name=model_name, model_identifier=identifier, guid=guid,
                                      description=description, step_size=dt, stop_time=stop, source_files=c_files,
                                      tolerance=tol, variable_step=variable_step, model_exchange=model_exchange)

    guid = guid_of(xml_of("{}"), extra, *(files[k] for k in sorted(files)), repr(sorted(defines.items())))
    files = dict(files)
    files["config.h"] = config_header(table, model_identifier=identifier, guid=guid, defines=defines, extra=extra)
    files["buildDescription.xml"] = build_description_xml(identifier, c_files)
    return FmuSources(identifier, xml_of(guid), files, c_files)


def _dependencies(fun, oi, table_names):
    """Per entry of output ``oi``: the FMU input names (``y[1]``, ...) it depends on structurally."""
    deps = [[] for _ in range(int(fun.sparsity_out(oi).nnz()))]
    for name in STEP_INPUT_BLOCKS:
        ii = fun.index_in(name)
        if fun.sparsity_in(ii).nnz() == 0:
            continue
        sp = fun.jac_sparsity(oi, ii)
        rows, cols = sp.get_triplet()
        for r, c in zip(rows, cols):
            dep = f"{name}[{c + 1}]"
            if dep in table_names and dep not in deps[r]:
                deps[r].append(dep)
    return [sorted(d, key=lambda n: table_names.index(n)) for d in deps]


def controller_sources(design, dc, dt):
    """:class:`FmuSources` of the controller FMU of ``design`` for its discretized step ``dc``."""
    from ..sim.sampled_parts import reference_function

    fun = dc.function
    ident = f"{_identifier(design.name)}_controller"
    cl = design.closed_loop()
    p = design.parameter_values()
    x0 = np.asarray(design.initial_state(p=p), dtype=float)
    nq, nv = dc.nq, dc.nv
    qr0 = [np.asarray(v, dtype=float).ravel() for v in reference_function(cl)(0.0, p)]
    starts = {"y": x0[:nq], "yd": x0[nq:nq + nv], "qr": qr0[0], "qrd": qr0[1], "qrdd": qr0[2]}
    descr = {"y": "measured configuration", "yd": "measured velocity", "qr": "reference configuration",
             "qrd": "reference velocity", "qrdd": "reference acceleration"}
    t = VariableTable()
    vr = {}
    for name in STEP_INPUT_BLOCKS:
        n = int(fun.sparsity_in(fun.index_in(name)).nnz())
        vr[name] = t.block(name, n, "input", "continuous", starts[name][:n], description=descr[name])
    names_in = [v.name for v in t.variables]
    outs = [fun.name_out(j) for j in range(fun.n_out()) if fun.name_out(j) != "z_next"]
    for name in outs:
        oi = fun.index_out(name)
        n = int(fun.sparsity_out(oi).nnz())
        deps = _dependencies(fun, oi, names_in)
        what = {"tau": "commanded torque", "status": "the safety layer's status bits"}.get(name, f"step output {name}")
        if n == 1 and name != "tau":  # a scalar output (status): no index
            vr[name] = t.scalar(name, "output", "discrete", None, initial="calculated", description=what,
                                depends=deps[0])
        else:
            vr[name] = t.block(name, n, "output", "discrete", None, initial="calculated", description=what,
                               depends=deps if n else ())
    k = 0
    for name, size in dc.p_layout:
        v0 = t.block(name, size, "parameter", "tunable", dc.p0[k:k + size], description="controller_step parameter")
        vr.setdefault("p", v0)
        k += size
    vr.setdefault("p", 0)
    vr["dt"] = t.scalar("period", "parameter", "fixed", dt, description="the controller's period", unit="s")
    k = 0
    for name, size in dc.z_layout:
        v0 = t.block(f"z.{name}", size, "local", "discrete", dc.z0[k:k + size], initial="exact",
                     description="controller_step state z")
        vr.setdefault("z", v0)
        k += size
    vr.setdefault("z", 0)
    vr["t"] = t.hide("time", 1)
    hid = {n: t.hide(n, 1) for n in ("k", "fresh", "hold")}
    vr["z_next"] = t.hide("z_next", max(dc.nz, 1))
    in_vr = [vr[fun.name_in(i)] for i in range(fun.n_in())]
    out_vr = [vr[fun.name_out(j)] for j in range(fun.n_out())]
    step = f"{ident}_step"
    files = _common_files()
    files.update(_generate(fun, step))
    files["model.c"] = _c_text("controller_model.c")
    defines = {"HAS_ME": 1, "N_STATES": 0, "VR_STATES": 0, "STEP_FN": step, "STEP_WORK": f"{step}_work",
               "STEP_N_IN": fun.n_in(), "STEP_N_OUT": fun.n_out(), "STEP_SZ_ARG": int(fun.sz_arg()),
               "STEP_SZ_RES": int(fun.sz_res()), "NZ": dc.nz, "VR_Z": vr["z"],
               "VR_ZNEXT": vr["z_next"], "VR_PERIOD": vr["dt"], "VR_TIME": vr["t"], "VR_K": hid["k"],
               "VR_FRESH": hid["fresh"], "VR_HOLD": hid["hold"]}
    extra = "\n".join([f'#include "{step}.h"', "/* where each input of the step starts in r[], and each output goes */",
                       c_array("int", "STEP_IN_VR", in_vr, fmt=str), c_array("int", "STEP_OUT_VR", out_vr, fmt=str)])
    method = dc.method + (f" x{dc.substeps}" if dc.substeps != 1 else "")
    description = (f"design {design.name}: controller_step ({method}) at {1 / dt:g} Hz; Mealy, direct feedthrough: "
                   "outputs from z_k and the inputs at t_k; doStep over whole periods only")
    return _finish(t, ident, f"{design.name} controller", description, defines, extra, files,
                   ["fmi2_glue.c", "model.c", f"{step}.c"], dt=dt, stop=design.horizon, tol=None, variable_step=False,
                   model_exchange=True)


def _umax(design, cl, p, nv):
    act = design.actuator or {}
    if act.get("u_max") is not None:
        u = np.broadcast_to(np.asarray(act["u_max"], dtype=float), (nv,))
    elif cl.saturation:
        u = np.asarray(p[cl.param_slices()["saturation.u_max"]], dtype=float)
    else:
        return None
    return np.where(u > 0, u, np.inf)


def plant_sources(design, dt, *, robot_gravity=False):
    """:class:`FmuSources` of the plant FMU of ``design`` (module docstring); ``robot_gravity``: the
    robot adds its model's gravity ``g(q)`` to the command (the safety layer's ``gravity = "robot"``)."""
    from ..sim.sampled_loop import DRIVER
    from ..sim.sampled_parts import MAX_STEPS_PER_INTERVAL, STEP0, plant_loop

    robot = design.robot
    nq, nv = robot.nq, robot.nv
    pl = plant_loop(design)
    if pl.nx != nq + nv:
        raise WorkbenchError(f"design {design.name}: the plant FMU needs the plant state (q, qd); this plant has "
                             f"{pl.nx} states, not {nq + nv}")
    cl = design.closed_loop()
    p = design.parameter_values()
    x0 = np.asarray(design.initial_state(p=p), dtype=float)[:nq + nv]
    psl, clsl = pl.param_slices(), cl.param_slices()
    P = np.zeros(pl.np)
    for key, sl in psl.items():
        if key != "controller.tau":
            P[sl] = np.asarray(p[clsl[key]], dtype=float)
    tau_off = psl["controller.tau"].start
    umax = _umax(design, cl, p, nv)
    breaks = sorted(float(b) for b in cl.breaks(p) if b > 0)
    solver = design.solver_options()
    ident = f"{_identifier(design.name)}_plant"
    t = VariableTable()
    vr = {"tau": t.block("tau", nv, "input", "continuous", np.zeros(nv), description="applied torque")}
    me = not robot_gravity  # the robot's gravity compensation is sampled: no Model Exchange then
    # outputs with no input among their dependencies (no feedthrough); in Model Exchange each is a state
    own = (lambda name, n: [[f"{name}[{i + 1}]"] for i in range(n)]) if me else (lambda name, n: ())
    vr["q"] = t.block("q", nq, "output", "continuous", None, initial="calculated", description="configuration",
                      depends=own("q", nq))
    vr["qd"] = t.block("qd", nv, "output", "continuous", None, initial="calculated", description="velocity",
                       depends=own("qd", nv))
    vr["q0"] = t.block("q0", nq, "parameter", "fixed", x0[:nq], description="initial configuration")
    vr["qd0"] = t.block("qd0", nv, "parameter", "fixed", x0[nq:], description="initial velocity")
    sym = ca.SX if pl.rhs.is_a("SXFunction") else ca.MX
    ts, xs, ps = sym.sym("t"), sym.sym("x", pl.nx), sym.sym("p", pl.np)
    xdot = pl.rhs(ts, xs, ps)
    rhs = ca.Function("wb_plant_rhs", [ts, xs, ps], [xdot], ["t", "x", "p"], ["xdot"])
    if me:  # Model Exchange: the states are q, qd; their derivatives der(q[i]), der(qd[i])
        states = [f"q[{i + 1}]" for i in range(nq)] + [f"qd[{i + 1}]" for i in range(nv)]
        taus = [f"tau[{i + 1}]" for i in range(nv)]
        sp = ca.jacobian(xdot, ca.vertcat(xs, ps[tau_off:tau_off + nv])).sparsity()
        rows, cols = sp.get_triplet()
        dep = [[] for _ in range(pl.nx)]
        for r_, c_ in zip(rows, cols):
            dep[r_].append(c_)
        order = {n: t.index(n) for n in states + taus}
        for i, name in enumerate(states):
            d = sorted({(states + taus)[c_] for c_ in dep[i]}, key=order.get)
            v0 = t.scalar(f"der({name})", "local", "continuous", None, initial="calculated", depends=d,
                          derivative_of=name, description="the state's derivative")
            vr.setdefault("der", v0)
    vr["x"] = t.hide("x", nq + nv, x0)
    vr["h"] = t.hide("h", 1)
    fn = f"{ident}_rhs"
    files = _common_files()
    files.update(_generate(rhs, fn))
    cut = DRIVER.index("/* The sampled-data loop")
    files["dopri5.h"] = ("/* dopri5.h -- the Dormand-Prince 5(4) integrator of the workbench's compiled sampled-data loop\n"
                         " * (workbench/sim/sampled_loop.py, DRIVER: the same C text). */\n#ifndef WB_DOPRI5_H\n"
                         f"#define WB_DOPRI5_H\n{DRIVER[:cut]}#endif\n")
    files["model.c"] = _c_text("plant_model.c")
    c_files = ["fmi2_glue.c", "model.c", f"{fn}.c"]
    includes = [f'#include "{fn}.h"']
    gdef = {"ROBOT_GRAVITY": int(bool(robot_gravity)), "HAS_ME": int(me)}
    if me:
        gdef.update({"N_STATES": pl.nx, "VR_STATES": vr["q"], "VR_DER": vr["der"]})
    if robot_gravity:
        q = ca.SX.sym("q", nq)
        gname = f"{ident}_gravity"
        files.update(_generate(ca.Function("g", [q], [robot.symbolic().g(q)], ["q"], ["g"]), gname))
        c_files.append(f"{gname}.c")
        includes.append(f'#include "{gname}.h"')
        gdef.update({"GRAV_FN": gname, "GRAV_WORK": f"{gname}_work"})
    defines = {**gdef, "NX": pl.nx, "NQ": nq, "NV": nv, "VR_TAU": vr["tau"], "VR_Q": vr["q"], "VR_QD": vr["qd"],
               "VR_Q0": vr["q0"], "VR_QD0": vr["qd0"], "VR_X": vr["x"], "VR_H": vr["h"], "NP_PLANT": pl.np,
               "TAU_OFF": tau_off, "HAS_UMAX": int(umax is not None), "N_BREAKS": len(breaks),
               "RTOL": repr(float(solver["reltol"])), "ATOL": repr(float(solver["abstol"])),
               "MAX_STEPS": f"{MAX_STEPS_PER_INTERVAL}L", "STEP0": repr(float(STEP0)),
               "wb_plant_rhs": fn, "wb_plant_rhs_work": f"{fn}_work"}
    big = lambda v: "1e308" if not math.isfinite(v) else repr(float(v))  # noqa: E731
    extra = "\n".join([*includes, "/* the plant's parameters (the held torque at TAU_OFF), saturation, breaks */",
                       c_array("double", "P_PLANT", P), c_array("double", "UMAX", [] if umax is None else umax, fmt=big),
                       c_array("double", "BREAKS", breaks)])
    description = (f"design {design.name}: the true plant (model error, disturbance), Dormand-Prince 5(4) to reltol "
                   f"{solver['reltol']:g}, abstol {solver['abstol']:g}; tau held over a step"
                   + ("; the robot adds its model's gravity g(q) at each step's start" if robot_gravity else ""))
    return _finish(t, ident, f"{design.name} plant", description, defines, extra, files, c_files, dt=dt,
                   stop=design.horizon, tol=float(solver["reltol"]), variable_step=True, model_exchange=me)


def build_fmu(src, path, *, cc=None):
    """Compile ``src`` (:class:`FmuSources`) for :data:`PLATFORM` and zip the FMU to ``path``."""
    cc = cc or os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise WorkbenchError("no C compiler (gcc or $CC) to build the FMU's binary")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "sources").mkdir()
        for name, text in src.files.items():
            (root / "sources" / name).write_text(text)
        (root / "binaries" / PLATFORM).mkdir(parents=True)
        lib = root / "binaries" / PLATFORM / f"{src.identifier}.so"
        cmd = [cc, *C_FLAGS, "-I", str(root / "sources"), *[str(root / "sources" / f) for f in src.c_files],
               "-o", str(lib), "-lm"]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            first = next((ln for ln in run.stderr.splitlines() if "error" in ln), run.stderr.strip()[:300])
            raise WorkbenchError(f"building {src.identifier}.so failed: {first}")
        (root / "modelDescription.xml").write_text(src.xml)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.write(root / "modelDescription.xml", "modelDescription.xml")
            zf.write(lib, f"binaries/{PLATFORM}/{lib.name}")
            for name in sorted(src.files):
                zf.write(root / "sources" / name, f"sources/{name}")
    return Path(path)


def fmu_rate(design, rate=None, fallback=None):
    """The rate (Hz) of the FMUs: ``rate``, else the design's ``[sampling]`` rate (or ``1/dt``), else
    ``fallback`` (a robot profile's rate)."""
    if rate is None:
        s = design.sampling or {}
        if s.get("rate") is not None:
            rate = s["rate"]
        elif s.get("dt") is not None:
            rate = 1.0 / float(s["dt"])
        elif fallback is not None:
            rate = fallback
        else:
            raise WorkbenchError(f"design {design.name}: no rate: give --rate HZ (rate=) or a [sampling] rate in the design")
    try:
        rate = float(rate)
    except (TypeError, ValueError):
        raise WorkbenchError(f"the rate must be a number (Hz), got {rate!r}") from None
    if not (math.isfinite(rate) and rate > 0):
        raise WorkbenchError(f"the rate must be > 0 and finite (Hz), got {rate:g}")
    return rate


def _discretize(design, method, substeps, limits, target):
    extra = {k: v for k, v in (("limits", limits), ("target", target)) if v is not None}
    return design.discretize(method, substeps=substeps, **extra)


def _target_rate(dc):
    """The rate of the step's robot profile (the safety layer's ``target``), or ``None``."""
    lim = getattr(dc, "limits", None)
    if not isinstance(lim, dict) or not lim.get("target"):
        return None
    from ..codegen.limits import target_rate

    return target_rate(lim)


def export_fmu(design, out, rate=None, method=None, *, substeps=None, limits=None, target=None):
    """Write ``<design>_controller.fmu`` and ``<design>_plant.fmu`` (FMI 2.0 Co-Simulation) into ``out``.

    Parameters
    ----------
    design : workbench.Design
    out : str or pathlib.Path
        The output folder (:mod:`workbench.io.output`'s rules).
    rate : float, optional
        Hz; default the design's ``[sampling]`` rate, else its robot profile's (``target``); an
        error when there is none.
    method : {"euler", "rk4", "zoh"}, optional
        The step method; default the design's ``[sampling]`` method, else ``"euler"``.
    substeps : int, optional
        RK4 steps per period.
    limits, target : optional
        Passed to :meth:`workbench.Design.discretize` (the safety layer), when given.

    Returns
    -------
    dict
        ``{"controller": path, "plant": path}``.

    Raises
    ------
    WorkbenchError
        No rate, a refused step (``zoh`` on a nonlinear state equation, ...), refused limits or
        target, a refused output folder, or a failed build; nothing is written then.
    """
    from ..codegen.discrete import DEFAULT_METHOD
    from ..io.output import check_output_dir, output_dir

    s = design.sampling or {}
    if rate is not None:
        fmu_rate(design, rate)  # a bad rate is refused before the work
    method = method or s.get("method") or DEFAULT_METHOD
    substeps = int(substeps if substeps is not None else s.get("substeps", 1))
    check_output_dir(out)
    dc = _discretize(design, method, substeps, limits, target)
    dt = 1.0 / fmu_rate(design, rate, _target_rate(dc))
    ctrl = controller_sources(design, dc, dt)
    lim = getattr(dc, "limits", None)  # the safety layer's normalized limits, where discretize has them
    plant = plant_sources(design, dt, robot_gravity=isinstance(lim, dict) and lim.get("gravity") == "robot")
    name = _identifier(design.name)
    with output_dir(out, command="workbench fmu") as tmp:
        paths = {"controller": build_fmu(ctrl, Path(tmp) / f"{name}_controller.fmu"),
                 "plant": build_fmu(plant, Path(tmp) / f"{name}_plant.fmu")}
    return {k: Path(out) / v.name for k, v in paths.items()}
