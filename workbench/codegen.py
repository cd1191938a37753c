"""Code generation: a self-contained C bundle, and compiled Functions for the simulator.

Two entry points:

* :func:`generate_bundle` writes ``workbench_gen.c`` / ``workbench_gen.h`` (CasADi's
  code generator, plain C99, ``casadi_real = double``), ``functions.json`` (names,
  inputs and outputs with shapes, parameter-vector layouts, hashes), a ``Makefile``
  building ``libworkbench_gen.a``, ``libworkbench_gen.so`` and ``example``, and
  ``example.c``, a client that evaluates the controller (5.6)-(5.11) at a documented
  state and prints ``tau``.
* :func:`compiled` turns one ``casadi.Function`` into a ``casadi.external`` loaded from
  a shared library compiled with ``gcc -O2`` (cached by a hash of the generated source).
  The library also holds ``jac_<name>``, the Function's generated Jacobian, so that
  CasADi (e.g. the CVODES integrator's Newton iterations) uses the exact Jacobian, not
  finite differences.

Functions of the bundle (all with named inputs and outputs):

=====================  ============================================  ===========
name                   what                                          equations
=====================  ============================================  ===========
``mass_matrix``        ``M(q)``                                      (3.3)
``nonlinear_effects``  ``h(q, v) = C v + g``                         (3.4), (3.20)
``gravity``            ``g(q)``                                      (3.20)
``coriolis_matrix``    Christoffel ``C(q, v)``                       (3.11)
``jacobian``           tip Jacobian, 6 x nv, LOCAL_WORLD_ALIGNED     (3.25)
``controller``         robust adaptive controller                    (5.4)-(5.11)
``observer_chgo``      constant-gain high-gain observer              (5.28)-(5.29)
``observer_tvhgo``     time-varying-gain high-gain observer          (5.40)
``observer_hgo``       plain high-gain observer
``closed_loop_rhs``    plant + controller + observer right-hand side (5.1)
``closed_loop_jac``    its Jacobian
=====================  ============================================  ===========

The controller, observer and closed-loop Functions come from
:mod:`workbench.control`, :mod:`workbench.observers` and :mod:`workbench.closed_loop`
when those modules exist and support the robot; otherwise they are left out and
``functions.json`` says why (``"skipped"``).
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import click
import numpy as np

from .errors import WorkbenchError, atomic_output_dir
from .paths import portable_path

__all__ = [
    "MODEL_FUNCTIONS",
    "EXAMPLE_T",
    "renamed",
    "CONTROL_FUNCTIONS",
    "BUNDLE_NAME",
    "STRICT_CFLAGS",
    "model_functions",
    "control_functions",
    "bundle_functions",
    "parameter_layouts",
    "state_layouts",
    "example_inputs",
    "generate_bundle",
    "compiled",
    "cache_root",
    "codegen_command",
]

#: Bundle Function name -> attribute of :class:`~workbench.symbolic.SymbolicModel`.
MODEL_FUNCTIONS = {
    "mass_matrix": "M",
    "nonlinear_effects": "h",
    "gravity": "g",
    "coriolis_matrix": "C",
    "jacobian": "J",
}

#: Names of the control-side Functions, in bundle order.
CONTROL_FUNCTIONS = (
    "controller",
    "observer_chgo",
    "observer_tvhgo",
    "observer_hgo",
    "closed_loop_rhs",
    "closed_loop_jac",
)

#: Base name of the generated sources and libraries.
BUNDLE_NAME = "workbench_gen"

#: Flags the bundle must compile with (the Makefile's default CFLAGS).
STRICT_CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Werror")

_CG_OPTIONS = {"with_header": True, "casadi_real": "double", "casadi_int": "long long int", "verbose": False}


# ---------------------------------------------------------------------------
# Functions
# ---------------------------------------------------------------------------
def renamed(fun, name):
    """``fun`` under a new name, with the same named inputs and outputs.

    SX Functions are rebuilt from their own symbols (so the generated code is flat);
    MX Functions are wrapped in a call node.
    """
    if fun.name() == name:
        return fun
    ins = fun.sx_in() if fun.is_a("SXFunction") else fun.mx_in()
    return ca.Function(name, ins, fun.call(ins), fun.name_in(), fun.name_out())


def _robot(robot):
    if isinstance(robot, (str, os.PathLike)):
        from .robots import load_robot

        return load_robot(robot)
    return robot


def model_functions(robot):
    """``{bundle name: casadi.Function}`` of the symbolic model (see :data:`MODEL_FUNCTIONS`)."""
    sym = _robot(robot).symbolic()
    return {name: renamed(getattr(sym, attr), name) for name, attr in MODEL_FUNCTIONS.items()}


def _module(name):
    """Import ``workbench.<name>`` if the module exists, else ``None``."""
    full = f"{__package__}.{name}"
    if importlib.util.find_spec(full) is None:
        return None
    return importlib.import_module(full)


def control_functions(robot):
    """Control-side Functions available for ``robot``, and why others are missing.

    Returns
    -------
    functions : dict
        ``{name: casadi.Function}`` for the names of :data:`CONTROL_FUNCTIONS` that the
        modules :mod:`workbench.control`, :mod:`workbench.observers` and
        :mod:`workbench.closed_loop` provide for this robot.
    skipped : dict
        ``{name: reason}`` for the others.
    """
    robot = _robot(robot)
    out, skipped = {}, {}

    def attempt(names, module, build):
        mod = _module(module)
        if mod is None:
            for n in names:
                skipped[n] = f"module workbench.{module} not present"
            return
        try:
            funs = build(mod)
        except (WorkbenchError, RuntimeError) as exc:  # RuntimeError: CasADi refusing the robot's shapes
            msg = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            for n in names:
                skipped[n] = f"workbench.{module}: {msg}"
            return
        for n, f in zip(names, funs):
            out[n] = renamed(f, n)

    attempt(["controller"], "control", lambda m: [m.robust_adaptive_controller(robot)])
    attempt(
        ["observer_chgo", "observer_tvhgo", "observer_hgo"],
        "observers",
        lambda m: [m.chgo(robot), m.tvhgo(robot), m.hgo(robot)],
    )

    def closed(m):
        cl = m.build_closed_loop(robot)
        return [cl.rhs, cl.jac]

    attempt(["closed_loop_rhs", "closed_loop_jac"], "closed_loop", closed)
    return out, skipped


def bundle_functions(robot, functions=None):
    """The Functions of the bundle, in order, and the skipped ones.

    Parameters
    ----------
    robot : workbench.Robot or str
    functions : None, or sequence of str / casadi.Function
        ``None``: every model Function and every available control Function. Otherwise
        names from :data:`MODEL_FUNCTIONS` / :data:`CONTROL_FUNCTIONS` and/or extra
        ``casadi.Function`` objects (kept under their own names).

    Returns
    -------
    funs : dict
        ``{name: casadi.Function}``.
    skipped : dict
        ``{name: reason}``.
    """
    robot = _robot(robot)
    model = model_functions(robot)
    control, skipped = control_functions(robot)
    known = {**model, **control}
    if functions is None:
        return known, skipped
    funs = {}
    for item in functions:
        if isinstance(item, ca.Function):
            funs[item.name()] = item
        elif item in known:
            funs[item] = known[item]
        elif item in skipped:
            raise WorkbenchError(f"function {item!r} is not available for robot '{robot.name}': {skipped[item]}")
        else:
            raise WorkbenchError(
                f"unknown function {item!r}; known: {', '.join(list(MODEL_FUNCTIONS) + list(CONTROL_FUNCTIONS))}"
            )
    if not funs:
        raise WorkbenchError("no functions to generate")
    return funs, {k: v for k, v in skipped.items() if k in functions}


def _closed_loop(robot, kind="chgo"):
    """``closed_loop.build_closed_loop(robot, observer=kind)`` or ``None`` if unavailable."""
    cl = _module("closed_loop")
    if cl is None:
        return None
    try:
        return cl.build_closed_loop(robot, observer=kind)
    except (WorkbenchError, RuntimeError):
        return None


def parameter_layouts(robot, names):
    """Parameter-vector layouts ``{function: [[entry, size], ...]}`` from the control modules.

    Only for the Functions in ``names``, each from its module's own layout:
    ``control.controller_layout(n, ntheta)``, ``observers.observer_layout(kind)``, and
    and the closed loop's ``param_layout``.
    """
    robot = _robot(robot)
    layouts = {}
    ctl = _module("control")
    if ctl is not None and "controller" in names:
        layouts["controller"] = [[n, int(s)] for n, s in ctl.controller_layout(robot.nv, ctl.theta_size(robot))]
    obs = _module("observers")
    if obs is not None:
        for kind in ("chgo", "tvhgo", "hgo"):
            if f"observer_{kind}" in names:
                layouts[f"observer_{kind}"] = [[n, int(s)] for n, s in obs.observer_layout(kind)]
    if "closed_loop_rhs" in names or "closed_loop_jac" in names:
        cl = _closed_loop(robot)
        if cl is not None:
            lay = [[n, int(s)] for n, s in cl.param_layout]
            for f in ("closed_loop_rhs", "closed_loop_jac"):
                if f in names:
                    layouts[f] = lay
    return layouts


def state_layouts(robot, names):
    """State-vector layouts ``{function: [[entry, size], ...]}`` of the closed-loop Functions."""
    out = {}
    if "closed_loop_rhs" in names or "closed_loop_jac" in names:
        cl = _closed_loop(_robot(robot))
        if cl is not None:
            lay = [[n, int(s)] for n, s in cl.state_layout]
            out.update({f: lay for f in ("closed_loop_rhs", "closed_loop_jac") if f in names})
    return out


def _describe(fun):
    def io(n, names, sp):
        return [
            {"name": names[i], "shape": [int(sp(i).size1()), int(sp(i).size2())], "nnz": int(sp(i).nnz())}
            for i in range(n)
        ]

    return {
        "name": fun.name(),
        "inputs": io(fun.n_in(), fun.name_in(), fun.sparsity_in),
        "outputs": io(fun.n_out(), fun.name_out(), fun.sparsity_out),
        "instructions": int(fun.n_instructions()),
        "class": fun.class_name(),
    }


# ---------------------------------------------------------------------------
# The documented example state
# ---------------------------------------------------------------------------
#: Time of the documented example state, s.
EXAMPLE_T = 0.5


def _reference(t, n):
    """Reference of section 5.6, ``qr(t) = 0.5 [sin t, cos t]``, and its derivatives.

    For ``n != 2`` joints, joint ``k`` follows ``0.5 sin(t + k pi/2)`` (which is the
    thesis's reference for ``n = 2``).
    """
    ph = t + np.arange(n) * np.pi / 2
    return 0.5 * np.sin(ph), 0.5 * np.cos(ph), -0.5 * np.sin(ph)


def example_inputs(robot, fun):
    """Documented input values of ``fun`` for the example client and the benchmark.

    The state is the thesis's section 5.6 start: ``q = [0.5, 0, ...]`` (on the
    configuration manifold: the neutral configuration moved by 0.5 rad along the
    first joint), ``qd = 0``, at
    ``t = EXAMPLE_T`` with the reference ``qr(t) = 0.5 [sin t, cos t]`` and derivatives;
    estimates ``ahat = 0.02``, ``Thetahat = 0.01``, ``etahat = 0.01`` (``etahat(0)``
    is not given in the thesis).
    Observer estimates ``x1hat = q + 0.01``, ``x2hat = qd - 0.02``, measurement
    ``y = q``, ``x2 = qd``, torque ``tau = linspace(1, 2, n)``; gains vectors ``p``
    from the closed loop's defaults (:func:`_default_parameters`); the closed loop's
    ``x`` stacks the same values. Any other input is ``0.1 * (1, 2, ...) / size``.
    The values are recorded in ``functions.json`` (``"example"``).

    Returns
    -------
    dict
        ``{input name: numpy array (dense, column-major nonzeros)}``.
    """
    robot = _robot(robot)
    n = robot.nv
    t = EXAMPLE_T
    qr, qrd, qrdd = _reference(t, n)
    import pinocchio as pin

    dq = np.zeros(n)
    dq[0] = 0.5
    q = np.asarray(pin.integrate(robot.model, pin.neutral(robot.model), dq), dtype=float)  # [0.5, 0, ...]
    qd = np.zeros(n)
    base = {
        "t": [t],
        "q": q,
        "qd": qd,
        "v": qd + 0.1,
        "qr": qr,
        "qrd": qrd,
        "qrdd": qrdd,
        "qdd": qrdd,
        "ahat": [0.02],
        "etahat": [0.01],
        "Thetahat": None,
        "qhat": q + 0.01,
        "qdhat": qd - 0.02,
        "x1hat": q + 0.01,
        "x2hat": qd - 0.02,
        "y": q,
        "tau": np.linspace(1.0, 2.0, n),
    }
    out = {}
    for i in range(fun.n_in()):
        name = fun.name_in(i)
        size = int(fun.sparsity_in(i).nnz())
        val = base.get(name)
        if name == "Thetahat":
            val = np.full(size, 0.01)
        if name == "p":
            val = _default_parameters(robot, fun.name())
        if name == "x" and fun.name().startswith("closed_loop"):
            val = _closed_loop_state(robot, base)
        if val is None or np.asarray(val).size != size:
            val = 0.1 * np.arange(1, size + 1) / max(size, 1)
        out[name] = np.asarray(val, dtype=float).ravel()
    return out


def _default_parameters(robot, fname):
    """Default parameter vector ``p`` of a bundle Function, or ``None``.

    Taken from the closed loop's defaults ``build_closed_loop(robot, observer=kind).p0``
    (section 5.6 values where the thesis gives them): the ``controller.*`` block for the
    controller, the ``observer.*`` block for an observer, all of ``p0`` for the closed
    loop (built with the CHGO).
    """
    kind = fname[len("observer_") :] if fname.startswith("observer_") else "chgo"
    cl = _closed_loop(robot, kind)
    if cl is None:
        ctl = _module("control")
        if fname == "controller" and ctl is not None and hasattr(ctl, "default_gains"):
            return np.asarray(ctl.default_gains(robot), dtype=float)
        return None
    if fname.startswith("closed_loop"):
        return np.asarray(cl.p0, dtype=float)
    block = "controller" if fname == "controller" else "observer" if fname.startswith("observer_") else None
    if block is None:
        return None
    sl = cl.param_slices()
    return np.concatenate([cl.p0[s] for k, s in sl.items() if k.startswith(block + ".")])


def _closed_loop_state(robot, base):
    """Closed-loop state vector at the documented example state, or ``None``."""
    cl = _closed_loop(robot)
    if cl is None:
        return None
    return cl.initial_state(
        base["q"], base["qd"], x1hat=base["qhat"], x2hat=base["qdhat"], ahat=0.02, etahat=0.01,
        Thetahat=np.full(cl.ntheta, 0.01),
    )


# ---------------------------------------------------------------------------
# C sources
# ---------------------------------------------------------------------------
def _c_array(name, values):
    vals = ", ".join(f"{v:.17g}" for v in values) if len(values) else "0.0"
    n = max(len(values), 1)
    return f"static const casadi_real {name}[{n}] = {{{vals}}};"


def _example_c(fun, inputs, robot_name, header):
    """Source of ``example.c``: evaluate ``fun`` at ``inputs`` and print every output."""
    fname = fun.name()
    lines = [
        f"/* example.c -- evaluate `{fname}` of the workbench bundle for robot '{robot_name}'.",
        " *",
        " * Documented state (see workbench.codegen.example_inputs; each function uses the entries",
        " * matching its inputs): the thesis's section 5.6",
        f" * start q = [0.5, 0], qd = 0, at t = {EXAMPLE_T} s with the reference",
        " * qr(t) = 0.5 [sin t, cos t] and its derivatives, ahat = 0.02, etahat = 0.01,",
        " * Thetahat = 0.01, gains p = section 5.6 (K = 2 I, Lambda = diag(5, 8), delta = 0.2,",
        " * sigma = 0.1, gamma_a = 0.03, gamma_eta = 0.03, Gamma = 0.5 I).",
        " * Input values:",
    ]
    for name, val in inputs.items():
        lines.append(f" *   {name} = [{', '.join(f'{v:.17g}' for v in val)}]")
    lines += [
        " *",
        " * Build: make example; run: ./example. Prints each input, then each output as",
        " * `<name> = v0 v1 ...` (%.17g, column-major nonzeros).",
        " */",
        "#include <stdio.h>",
        "#include <stdlib.h>",
        f'#include "{header}"',
        "",
    ]
    for i, (name, val) in enumerate(inputs.items()):
        lines.append(_c_array(f"in{i}", list(val)))
    lines.append("")
    lines.append(f'static const char* in_names[{len(inputs)}] = {{{", ".join(chr(34) + n + chr(34) for n in inputs)}}};')
    lines.append(f"static const casadi_int in_sizes[{len(inputs)}] = {{{', '.join(str(len(v)) for v in inputs.values())}}};")
    lines += [
        "",
        "static void print_vec(const char* name, const casadi_real* x, casadi_int n) {",
        "    casadi_int i;",
        '    printf("%s =", name);',
        '    for (i = 0; i < n; ++i) printf(" %.17g", x[i]);',
        '    printf("\\n");',
        "}",
        "",
        "static casadi_int nnz_of(const casadi_int* sp) {",
        "    /* CasADi sparsity: {nrow, ncol, 1} if dense, else {nrow, ncol, colind[ncol+1], row[nnz]} */",
        "    return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]];",
        "}",
        "",
        "int main(void) {",
        "    casadi_int sz_arg, sz_res, sz_iw, sz_w, i, n_out;",
        "    const casadi_real** arg;",
        "    casadi_real** res;",
        "    casadi_int* iw;",
        "    casadi_real* w;",
        "    casadi_real* out;",
        "    casadi_int* out_off;",
        "    casadi_int total = 0;",
        "    int mem, flag;",
        f'    const casadi_real* ins[{len(inputs)}];',
    ]
    for i in range(len(inputs)):
        lines.append(f"    ins[{i}] = in{i};")
    lines += [
        f"    if ({fname}_n_in() != {len(inputs)}) {{",
        f'        fprintf(stderr, "example: {fname} has %lld inputs, expected {len(inputs)}\\n", (long long) {fname}_n_in());',
        "        return 1;",
        "    }",
        f"    {fname}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);",
        f"    n_out = {fname}_n_out();",
        "    arg = (const casadi_real**) malloc(sizeof(casadi_real*) * (size_t) (sz_arg > 0 ? sz_arg : 1));",
        "    res = (casadi_real**) malloc(sizeof(casadi_real*) * (size_t) (sz_res > 0 ? sz_res : 1));",
        "    iw = (casadi_int*) malloc(sizeof(casadi_int) * (size_t) (sz_iw > 0 ? sz_iw : 1));",
        "    w = (casadi_real*) malloc(sizeof(casadi_real) * (size_t) (sz_w > 0 ? sz_w : 1));",
        "    out_off = (casadi_int*) malloc(sizeof(casadi_int) * (size_t) (n_out + 1));",
        "    for (i = 0; i < n_out; ++i) {",
        "        out_off[i] = total;",
        f"        total += nnz_of({fname}_sparsity_out(i));",
        "    }",
        "    out_off[n_out] = total;",
        "    out = (casadi_real*) calloc((size_t) (total > 0 ? total : 1), sizeof(casadi_real));",
        "    if (!arg || !res || !iw || !w || !out || !out_off) return 1;",
        f"    for (i = 0; i < {len(inputs)}; ++i) {{",
        f"        if (nnz_of({fname}_sparsity_in(i)) != in_sizes[i]) {{",
        '            fprintf(stderr, "example: input %s has the wrong size\\n", in_names[i]);',
        "            return 1;",
        "        }",
        "        arg[i] = ins[i];",
        "        print_vec(in_names[i], ins[i], in_sizes[i]);",
        "    }",
        "    for (i = 0; i < n_out; ++i) res[i] = out + out_off[i];",
        f"    {fname}_incref();",
        f"    mem = {fname}_checkout();",
        f"    flag = {fname}(arg, res, iw, w, mem);",
        f"    {fname}_release(mem);",
        f"    {fname}_decref();",
        "    if (flag) {",
        f'        fprintf(stderr, "example: {fname} returned %d\\n", flag);',
        "        return 1;",
        "    }",
        "    for (i = 0; i < n_out; ++i) {",
        f"        print_vec({fname}_name_out(i), out + out_off[i], out_off[i + 1] - out_off[i]);",
        "    }",
        "    free(arg); free(res); free(iw); free(w); free(out); free(out_off);",
        "    return 0;",
        "}",
        "",
    ]
    return "\n".join(lines)


_MAKEFILE = """\
# Makefile of the workbench C bundle (generated by `workbench codegen`).
# make            -> lib{name}.a, lib{name}.so, example
# make check      -> build and run the example
# make's built-in CC is cc: use gcc unless CC was given (environment or command line)
ifeq ($(origin CC),default)
CC = gcc
endif
CFLAGS ?= {cflags} -O2
PICFLAGS = -fPIC
AR ?= ar
LDLIBS = -lm

all: lib{name}.a lib{name}.so example

{name}.o: {name}.c {name}.h
\t$(CC) $(CFLAGS) $(PICFLAGS) -c {name}.c -o {name}.o

lib{name}.a: {name}.o
\t$(AR) rcs lib{name}.a {name}.o

lib{name}.so: {name}.o
\t$(CC) -shared {name}.o -o lib{name}.so $(LDLIBS)

example: example.c {name}.h lib{name}.a
\t$(CC) $(CFLAGS) example.c lib{name}.a $(LDLIBS) -o example

check: example
\t./example

clean:
\trm -f {name}.o lib{name}.a lib{name}.so example

.PHONY: all check clean
"""


def _sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _generate_sources(funs, folder, name=BUNDLE_NAME, with_jacobians=False):
    """Run CasADi's CodeGenerator on ``funs`` (dict) into ``folder``; return the .c path."""
    cg = ca.CodeGenerator(name, dict(_CG_OPTIONS))
    for f in funs.values():
        cg.add(f)
        if with_jacobians:
            cg.add(f.jacobian())
    cg.generate(str(folder) + os.sep)  # the argument is a path prefix
    return Path(folder) / f"{name}.c"


def generate_bundle(robot, out_dir, *, functions=None):
    """Write the self-contained C bundle of ``robot`` into ``out_dir`` (atomically).

    Parameters
    ----------
    robot : workbench.Robot or str
        A robot or a source accepted by :func:`workbench.load_robot`.
    out_dir : path
        Target folder; replaced as a whole on success, untouched on failure.
    functions : None or sequence
        See :func:`bundle_functions`.

    Returns
    -------
    dict
        The content of ``functions.json``.
    """
    robot = _robot(robot)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise WorkbenchError(f"output {out_dir} exists and is not a folder")
    funs, skipped = bundle_functions(robot, functions)
    example_fun = funs.get("controller") or next(iter(funs.values()))
    inputs = example_inputs(robot, example_fun)
    with atomic_output_dir(out_dir) as tmp:
        try:
            os.chmod(tmp, 0o755)  # mkdtemp's 0700 is not what a build folder should have
            _generate_sources(funs, tmp)
            example = _example_c(example_fun, inputs, robot.name, f"{BUNDLE_NAME}.h")
            (tmp / "example.c").write_text(example)
            (tmp / "Makefile").write_text(_MAKEFILE.format(name=BUNDLE_NAME, cflags=" ".join(STRICT_CFLAGS)))
        except OSError as exc:
            raise WorkbenchError(f"cannot write the bundle into {out_dir}: {exc.strerror or exc}") from None
        manifest = {
            "robot": robot.name,
            "urdf": portable_path(robot.urdf),  # no machine path in functions.json
            "nq": robot.nq,
            "nv": robot.nv,
            "casadi_version": ca.__version__,
            "codegen_options": _CG_OPTIONS,
            "cflags": list(STRICT_CFLAGS),
            "functions": [_describe(f) for f in funs.values()],
            "skipped": skipped,
            "parameter_layouts": parameter_layouts(robot, list(funs)),
            "state_layouts": state_layouts(robot, list(funs)),
            "closed_loop_observer": "chgo" if "closed_loop_rhs" in funs else None,
            "example": {
                "function": example_fun.name(),
                "inputs": {k: v.tolist() for k, v in inputs.items()},
                "outputs": {
                    example_fun.name_out(i): np.asarray(o).ravel(order="F").tolist()
                    for i, o in enumerate(_eval_vm(example_fun, inputs))
                },
            },
            "sha256": {
                fn: _sha256(tmp / fn) for fn in (f"{BUNDLE_NAME}.c", f"{BUNDLE_NAME}.h", "example.c")
            },
        }
        (tmp / "functions.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def _eval_vm(fun, inputs):
    """Evaluate ``fun`` in the CasADi virtual machine at ``inputs`` (dict by name)."""
    res = fun.call({k: ca.DM(v) for k, v in inputs.items()})
    return [np.asarray(ca.DM(res[fun.name_out(i)]).full()) for i in range(fun.n_out())]


# ---------------------------------------------------------------------------
# compiled()
# ---------------------------------------------------------------------------
_COMPILE_FLAGS = ("-O2", "-fPIC", "-shared")


def cache_root(cache_dir=None):
    """Cache folder of :func:`compiled`: ``cache_dir``, ``$WORKBENCH_CACHE`` or ``~/.cache/workbench``."""
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get("WORKBENCH_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "workbench"


def _compiler():
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise WorkbenchError(f"C compiler {cc!r} not found (set $CC)")
    return cc


def compiled(fun, *, cache_dir=None):
    """``fun`` as a ``casadi.external`` from generated, ``gcc -O2``-compiled C.

    The shared library holds ``<name>`` and ``jac_<name>`` (``fun.jacobian()``), so
    derivatives requested by CasADi (CVODES's Newton iterations, Jacobians of
    expressions built on the result) use the generated exact Jacobian; finite
    differences stay disabled (CasADi's default ``enable_fd=False``).

    Parameters
    ----------
    fun : casadi.Function
    cache_dir : path, optional
        Root of the cache (default :func:`cache_root`). The library lives in
        ``<root>/compiled/<name>-<hash>/`` where the hash covers the generated source,
        the compiler and its flags; an existing library is reused.

    Returns
    -------
    casadi.Function
        Same name, inputs and outputs as ``fun``.
    """
    if not isinstance(fun, ca.Function):
        raise WorkbenchError(f"compiled() needs a casadi.Function, got {type(fun).__name__}")
    name = fun.name()
    cc = _compiler()
    root = cache_root(cache_dir) / "compiled"
    try:
        root.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    except OSError as exc:
        raise WorkbenchError(f"cannot use cache folder {root}: {exc.strerror or exc}") from None
    try:
        src = _generate_sources({name: fun}, work, name=name, with_jacobians=True)
        h = hashlib.sha256(src.read_bytes())
        h.update(" ".join((cc,) + _COMPILE_FLAGS).encode())
        h.update(ca.__version__.encode())
        final = root / f"{name}-{h.hexdigest()[:24]}"
        lib = final / f"lib{name}.so"
        if not lib.exists():
            cmd = [cc, *_COMPILE_FLAGS, str(src), "-o", str(work / f"lib{name}.so"), "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                first = (proc.stderr.strip().splitlines() or ["?"])[0]
                raise WorkbenchError(f"compiling {name} failed: {first}")
            try:
                os.rename(work, final)
                work = None
            except OSError:
                if not lib.exists():  # lost a race only if the other process succeeded
                    raise
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    ext = ca.external(name, str(lib))
    if ext.name_in() != fun.name_in() or ext.name_out() != fun.name_out():
        raise WorkbenchError(f"compiled {name} does not match its source Function's inputs/outputs")
    return ext


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------
@click.command("codegen")
@click.option("--robot", "source", default="thesis-arm", show_default=True, help="Robot name or URDF path.")
@click.option("--out", "out_dir", required=True, type=click.Path(path_type=Path), help="Output folder.")
@click.option("--scenario", default=None, help="A chapter-6 sync scenario: bundle its p-arm closed loop (workbench.sync_sim).")
def codegen_command(source, out_dir, scenario):
    """Generate the self-contained C bundle (sources, header, Makefile, example)."""
    from .robots import load_robot

    if scenario:  # chapter 6: the p-arm closed loop of a kind = "sync" scenario
        from .sync_sim import codegen_scenario

        codegen_scenario(scenario, out_dir, echo=click.echo)
        return

    robot = load_robot(source)
    manifest = generate_bundle(robot, out_dir)
    click.echo(f"wrote {out_dir} for robot '{robot.name}' (casadi {manifest['casadi_version']})")
    width = max(len(f["name"]) for f in manifest["functions"])
    for f in manifest["functions"]:
        ins = ", ".join(i["name"] for i in f["inputs"])
        click.echo(f"  {f['name']:<{width}}  {f['instructions']:>7d} operations  ({ins})")
    for name, why in manifest["skipped"].items():
        click.echo(f"  skipped {name}: {why}")
