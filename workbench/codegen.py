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
``forward_dynamics``   ``qdd = M^{-1}(tau - h)`` by ABA, O(n)        (3.1)
``inverse_mass_matrix``  ``M^{-1}(q)`` by ABA on unit torques         (3.3)
``rnea_derivatives``   ``dtau_dq, dtau_dv, dtau_da`` at ``(q, v, a)``
``aba_derivatives``    ``dqdd_dq, dqdd_dv, dqdd_dtau`` at ``(q, v, tau)``
``controller``         robust adaptive controller                    (5.4)-(5.11)
``observer_chgo``      constant-gain high-gain observer              (5.28)-(5.29)
``observer_tvhgo``     time-varying-gain high-gain observer          (5.40)
``observer_hgo``       plain high-gain observer
``closed_loop_rhs``    plant + controller + observer right-hand side (5.1)
``closed_loop_jac``    its Jacobian
=====================  ============================================  ===========

Compiling for the simulator: ``compiled(fun, opt="-O1")`` (or ``$WORKBENCH_OPT``;
default ``-O2``) prints one progress line on stderr while gcc runs (updated in place on
a terminal), and an interrupted build (Ctrl-C) kills gcc and leaves the cache clean.
``compiled(rhs, jac_wrt="x")`` generates only ``d xdot / d x`` (sparse) instead of the
Jacobian w.r.t. every input, and :func:`ode_function` wraps it for CVODES::

    F = ode_function(loop.rhs)              # casadi.Function (t, x, p) -> xdot
    integ = casadi.integrator("sim", "cvodes", {"t": t, "x": x, "p": p, "ode": F(t, x, p)}, t0, grid)

CVODES's Newton Jacobian then runs the compiled ``d xdot / d x``; derivatives w.r.t. ``t``
or ``p`` (e.g. parameter sensitivities) are computed exactly by the CasADi VM, never as
zeros.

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
    "ode_function",
    "OPT_LEVELS",
    "cache_root",
    "codegen_command",
]

#: Bundle Function name -> attribute of :class:`~workbench.symbolic.SymbolicModel`.
MODEL_FUNCTIONS = {
    "mass_matrix": "M",
    "nonlinear_effects": "h",
    "gravity": "g",
    "coriolis_matrix": "C_analytic",  # the same C, O(n^2): half the analytic d tau / d v
    "jacobian": "J",
    "forward_dynamics": "aba",
    "inverse_mass_matrix": "Minv",
    "rnea_derivatives": "rnea_derivatives",
    "aba_derivatives": "aba_derivatives",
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


#: Above this many SX operations, ``aba_derivatives`` in the bundle is an MX Function
#: calling the bundle's own ``forward_dynamics``, ``inverse_mass_matrix`` and
#: ``rnea_derivatives`` (generated once, called, not inlined): the fused SX graph is
#: faster at run time, but gcc's time grows faster than linearly with a function's size.
INLINE_MAX_OPS = 40000


def model_functions(robot, *, inline_max_ops=None):
    r"""``{bundle name: casadi.Function}`` of the symbolic model (see :data:`MODEL_FUNCTIONS`).

    ``aba_derivatives`` is the fused SX graph of
    :attr:`~workbench.symbolic.SymbolicModel.aba_derivatives` up to ``inline_max_ops``
    operations (default :data:`INLINE_MAX_OPS`), else the composition

    .. math::

        \ddot q = \mathrm{FD}(q, v, \tau),\; M^{-1} = \mathrm{Minv}(q),\;
        (\partial_q \tau, \partial_v \tau) = \mathrm{RNEA}'(q, v, \ddot q),\;
        \partial \ddot q = (-M^{-1} \partial_q \tau,\, -M^{-1} \partial_v \tau,\, M^{-1})

    calling the bundle's other Functions.
    """
    sym = _robot(robot).symbolic()
    funs = {name: renamed(getattr(sym, attr), name) for name, attr in MODEL_FUNCTIONS.items()}
    limit = INLINE_MAX_OPS if inline_max_ops is None else inline_max_ops
    if funs["aba_derivatives"].n_instructions() > limit:
        fused = funs["aba_derivatives"]
        q, v, tau = (ca.MX.sym(n, fused.sparsity_in(i)) for i, n in enumerate(fused.name_in()))
        qdd = funs["forward_dynamics"](q, v, tau)
        Mi = funs["inverse_mass_matrix"](q)
        dq, dv, _ = funs["rnea_derivatives"](q, v, qdd)
        funs["aba_derivatives"] = ca.Function(
            "aba_derivatives", [q, v, tau], [-ca.mtimes(Mi, dq), -ca.mtimes(Mi, dv), Mi],
            fused.name_in(), fused.name_out(),
        )
    return funs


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
CC ?= gcc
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


def _generate_sources(funs, folder, name=BUNDLE_NAME, with_jacobians=False, jac_wrt=None):
    """Run CasADi's CodeGenerator on ``funs`` (dict) into ``folder``; return the .c path.

    ``with_jacobians``: also ``jac_<f>`` (``f.jacobian()``, every output w.r.t. every
    input). ``jac_wrt``: instead, ``<f>_jac_<wrt>`` (:func:`_jacobian_wrt`), the sparse
    Jacobian of the first output w.r.t. the one input ``wrt``.
    """
    cg = ca.CodeGenerator(name, dict(_CG_OPTIONS))
    for f in funs.values():
        cg.add(f)
        if jac_wrt is not None:
            cg.add(_jacobian_wrt(f, jac_wrt))
        elif with_jacobians:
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
            "urdf": str(robot.urdf),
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
_COMPILE_FLAGS = ("-fPIC", "-shared")

#: Optimisation levels :func:`compiled` accepts (argument ``opt`` or ``$WORKBENCH_OPT``).
OPT_LEVELS = ("-O0", "-O1", "-O2", "-O3", "-Os")

#: Default optimisation level.
DEFAULT_OPT = "-O2"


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


def _opt_level(opt):
    """``opt`` (``"-O1"``, ``"O1"``, ``1``), else ``$WORKBENCH_OPT``, else ``-O2``; checked."""
    source = "opt"
    if opt is None:
        opt = os.environ.get("WORKBENCH_OPT")
        source = "$WORKBENCH_OPT"
        if not opt:
            return DEFAULT_OPT
    text = str(opt).strip()
    if not text.startswith("-"):
        text = "-" + (text if text.upper().startswith("O") else "O" + text)
    text = "-O" + text[2:] if text[1:2] in ("o", "O") else text
    if text not in OPT_LEVELS:
        raise WorkbenchError(f"{source} must be one of {', '.join(OPT_LEVELS)}, got {opt!r}")
    return text


def _jacobian_wrt(fun, wrt):
    """``<name>_jac_<wrt>(inputs...) -> jac_<out>_<wrt>``: the sparse Jacobian of the first
    output of ``fun`` w.r.t. its input ``wrt`` only.

    .. math:: J = \\frac{\\partial f_0}{\\partial \\mathrm{wrt}}(t, x, p)
    """
    names = fun.name_in()
    if wrt not in names:
        raise WorkbenchError(f"{fun.name()} has no input {wrt!r} to differentiate; inputs: {', '.join(names)}")
    k = names.index(wrt)
    ins = fun.sx_in() if fun.is_a("SXFunction") else fun.mx_in()
    out = fun.call(ins)[0]
    J = ca.jacobian(out, ins[k])
    return ca.Function(f"{fun.name()}_jac_{wrt}", ins, [J], names, [f"jac_{fun.name_out(0)}_{wrt}"])


def _progress_thread(name, nbytes, opt, stream):
    """Start a thread printing ``compiling <name> (<size> C, <opt>) ... <s> s`` on ``stream``
    (updated in place with ``\\r`` on a terminal, once otherwise). Returns ``stop(ok)``."""
    import threading
    import time

    size = f"{nbytes / 1e6:.1f} MB" if nbytes >= 1e5 else f"{nbytes / 1e3:.0f} kB"
    head = f"compiling {name} ({size} C, gcc {opt}) ..."
    tty = hasattr(stream, "isatty") and stream.isatty()
    t0 = time.monotonic()
    done = threading.Event()

    def run():
        while not done.wait(1.0):
            if tty:
                stream.write(f"\r{head} {time.monotonic() - t0:.0f} s")
                stream.flush()

    if tty:
        stream.write(f"\r{head} 0 s")
    else:
        stream.write(head + "\n")
    stream.flush()
    th = threading.Thread(target=run, daemon=True)
    th.start()

    def stop(ok):
        done.set()
        th.join()
        if tty:
            tail = f"{time.monotonic() - t0:.0f} s" if ok else "interrupted"
            stream.write(f"\r{head} {tail}\n")
            stream.flush()

    return stop


def _run_compiler(cmd, name, nbytes, opt, progress):
    """Run gcc; on any interruption (KeyboardInterrupt included) kill it before re-raising."""
    import sys

    stop = _progress_thread(name, nbytes, opt, sys.stderr) if progress else None
    ok = False
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _, err = proc.communicate()
        ok = proc.returncode == 0
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    finally:
        if stop is not None:
            stop(ok)
    if not ok:
        first = (err.strip().splitlines() or ["?"])[0]
        raise WorkbenchError(f"compiling {name} failed: {first}")


def compiled(fun, *, cache_dir=None, opt=None, jac_wrt=None, progress=True):
    """``fun`` as a ``casadi.external`` from generated C compiled with gcc (``-O2`` by default).

    Without ``jac_wrt`` the shared library holds ``<name>`` and ``jac_<name>``
    (``fun.jacobian()``, every output w.r.t. every input), so derivatives requested by
    CasADi (CVODES's Newton iterations, Jacobians of expressions built on the result)
    use the generated exact Jacobian; finite differences stay disabled (CasADi's default
    ``enable_fd=False``).

    With ``jac_wrt="x"`` the library holds ``<name>`` and ``<name>_jac_x`` only: the
    sparse Jacobian of the first output w.r.t. that one input (for an ODE right-hand
    side, what CVODES needs, without the columns of ``t`` and ``p``), and the result is
    the pair ``(external, jacobian external)``; :func:`ode_function` wraps it into one
    Function for ``casadi.integrator``. The external alone then has no derivatives
    (asking for them raises CasADi's error, never zeros).

    Parameters
    ----------
    fun : casadi.Function
    cache_dir : path, optional
        Root of the cache (default :func:`cache_root`). The library lives in
        ``<root>/compiled/<name>-<hash>/`` where the hash covers the generated source,
        the compiler and its flags; an existing library is reused. An interrupted build
        (``KeyboardInterrupt``) kills gcc and leaves no temporary folder.
    opt : str or int, optional
        Optimisation level, one of :data:`OPT_LEVELS` (``"-O1"``, ``"O1"`` or ``1``);
        default ``$WORKBENCH_OPT``, else ``-O2``.
    jac_wrt : str, optional
        Name of the one input to differentiate w.r.t. (see above).
    progress : bool
        Print a one-line progress message on stderr while gcc runs.

    Returns
    -------
    casadi.Function, or (casadi.Function, casadi.Function) with ``jac_wrt``
        Same name, inputs and outputs as ``fun``.
    """
    if not isinstance(fun, ca.Function):
        raise WorkbenchError(f"compiled() needs a casadi.Function, got {type(fun).__name__}")
    name = fun.name()
    cc = _compiler()
    level = _opt_level(opt)
    if jac_wrt is not None:
        _jacobian_wrt(fun, jac_wrt)  # checks the input name before any work
    flags = (level,) + _COMPILE_FLAGS
    root = cache_root(cache_dir) / "compiled"
    try:
        root.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    except OSError as exc:
        raise WorkbenchError(f"cannot use cache folder {root}: {exc.strerror or exc}") from None
    try:
        src = _generate_sources({name: fun}, work, name=name, with_jacobians=jac_wrt is None, jac_wrt=jac_wrt)
        h = hashlib.sha256(src.read_bytes())
        h.update(" ".join((cc,) + flags).encode())
        h.update(ca.__version__.encode())
        final = root / f"{name}-{h.hexdigest()[:24]}"
        lib = final / f"lib{name}.so"
        if not lib.exists():
            cmd = [cc, *flags, str(src), "-o", str(work / f"lib{name}.so"), "-lm"]
            _run_compiler(cmd, name, src.stat().st_size, level, progress)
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
    if jac_wrt is None:
        return ext
    return ext, ca.external(f"{name}_jac_{jac_wrt}", str(lib))


class _ODEFunction(ca.Callback):
    """``f(t, x, p)`` evaluated by compiled C, whose derivatives w.r.t. ``wrt`` come from
    the compiled sparse Jacobian (see :func:`ode_function`)."""

    def __init__(self, fun, ext, jac, wrt, opts):
        ca.Callback.__init__(self)
        self.fun, self.ext, self.jac = fun, ext, jac
        self.k = fun.name_in().index(wrt)
        self._keep = []
        self.construct(fun.name(), {"enable_fd": False, **opts})

    def get_n_in(self):
        return self.fun.n_in()

    def get_n_out(self):
        return self.fun.n_out()

    def get_name_in(self, i):
        return self.fun.name_in(i)

    def get_name_out(self, i):
        return self.fun.name_out(i)

    def get_sparsity_in(self, i):
        return self.fun.sparsity_in(i)

    def get_sparsity_out(self, i):
        return self.fun.sparsity_out(i)

    def eval(self, arg):
        return list(self.ext.call(arg))

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        if oind == 0 and iind == self.k:
            return self.jac.sparsity_out(0)
        return self.fun.jac_sparsity(oind, iind)

    def has_forward(self, nfwd):
        return True

    def get_forward(self, nfwd, name, inames, onames, opts):
        fwd = _ODEForward(self, nfwd, name, inames, onames)
        self._keep.append(fwd)
        return fwd


class _ODEForward(ca.Callback):
    """Forward derivatives of :class:`_ODEFunction`: ``J_wrt seed_wrt`` by the compiled
    Jacobian, plus, only where the other seeds are non-zero, the exact forward
    derivative of the source Function in the CasADi VM (correct, never zero)."""

    def __init__(self, ode, nfwd, name, inames, onames):
        ca.Callback.__init__(self)
        self.ode, self.nfwd = ode, nfwd
        self.inames, self.onames = list(inames), list(onames)
        self.vm = ode.fun.forward(nfwd)
        self.calls = 0  # evaluations
        self.vm_calls = 0  # evaluations that needed the VM (seeds outside ``wrt``)
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return len(self.inames)

    def get_n_out(self):
        return len(self.onames)

    def get_name_in(self, i):
        return self.inames[i]

    def get_name_out(self, i):
        return self.onames[i]

    def get_sparsity_in(self, i):
        return self.vm.sparsity_in(i)

    def get_sparsity_out(self, i):
        return self.vm.sparsity_out(i)

    def eval(self, arg):
        f = self.ode.fun
        self.calls += 1
        nin, nout = f.n_in(), f.n_out()
        nominal, seeds = arg[:nin], arg[nin + nout :]
        k = self.ode.k
        J = self.ode.jac(*nominal)
        res = [ca.mtimes(J, ca.DM(seeds[k]))]  # column vectors: (r x n) (n x nfwd) + [ca.DM.zeros(f.sparsity_out(i).size1(), f.size2_out(i) * self.nfwd) for i in range(1, nout)]
        others = [i for i in range(nin) if i != k and float(ca.norm_inf(ca.DM(seeds[i]))) != 0.0]
        if others or nout > 1:
            self.vm_calls += 1
            vm_seeds = [ca.DM(seeds[i]) if i in others else ca.DM.zeros(self.vm.sparsity_in(nin + nout + i).shape)
                        for i in range(nin)]
            extra = self.vm.call(list(nominal) + list(arg[nin : nin + nout]) + vm_seeds)
            res[0] = res[0] + ca.DM(extra[0])
            for i in range(1, nout):  # outputs other than the first: exact, from the VM
                full = self.vm.call(list(nominal) + list(arg[nin : nin + nout]) + [ca.DM(s) for s in seeds])
                res[i] = ca.DM(full[i])
        return res


def ode_function(rhs_fun, wrt="x", **compile_kw):
    """An ODE right-hand side for ``casadi.integrator`` evaluated by compiled C, whose
    Jacobian w.r.t. ``wrt`` (the state) is the compiled sparse ``d f / d x`` only.

    CVODES needs ``d xdot / d x`` for its Newton iterations; :func:`compiled` without
    ``jac_wrt`` also generates the ``t`` and ``p`` columns (for a closed loop, 225k
    operations against 74k for ``x``). This Function's forward derivatives are
    ``J_x seed_x`` (compiled), and for seeds in other inputs (e.g. parameter
    sensitivities) the exact forward derivative of ``rhs_fun`` in the CasADi VM: slower,
    but never zero.

    .. math:: \\dot x = f(t, x, p),\\qquad J_x = \\frac{\\partial f}{\\partial x}

    Usage: ``F = ode_function(loop.rhs)``;
    ``casadi.integrator("sim", "cvodes", {"t": t, "x": x, "p": p, "ode": F(t, x, p)}, ...)``.

    Parameters
    ----------
    rhs_fun : casadi.Function
        ``(t, x, p) -> xdot`` (any inputs; one of them named ``wrt``).
    wrt : str
        The input the Jacobian is compiled for.
    **compile_kw
        ``cache_dir``, ``opt``, ``progress`` of :func:`compiled`.

    Returns
    -------
    casadi.Function
        Same name, inputs and outputs as ``rhs_fun`` (a ``casadi.Callback``; keep a
        reference while it is in use).
    """
    if not isinstance(rhs_fun, ca.Function):
        raise WorkbenchError(f"ode_function() needs a casadi.Function, got {type(rhs_fun).__name__}")
    names = rhs_fun.name_in()
    if wrt not in names:
        raise WorkbenchError(f"{rhs_fun.name()} has no input {wrt!r}; inputs: {', '.join(names)}")
    if rhs_fun.size2_in(names.index(wrt)) != 1 or rhs_fun.size2_out(0) != 1:
        raise WorkbenchError(
            f"ode_function: input {wrt!r} and output {rhs_fun.name_out(0)!r} of {rhs_fun.name()} must be column "
            f"vectors, got {rhs_fun.size_in(names.index(wrt))} and {rhs_fun.size_out(0)}"
        )
    ext, jac = compiled(rhs_fun, jac_wrt=wrt, **compile_kw)
    return _ODEFunction(rhs_fun, ext, jac, wrt, {})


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
