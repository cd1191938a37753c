"""Code generation: a self-contained C bundle, and compiled Functions for the simulator.

Two entry points:

* :func:`generate_bundle` writes ``workbench_gen.c`` / ``workbench_gen.h`` (CasADi's
  code generator, plain C99, ``casadi_real = double``), ``functions.json`` (names,
  inputs and outputs with shapes, parameter-vector layouts, hashes), a ``Makefile``
  building ``libworkbench_gen.a``, ``libworkbench_gen.so`` and ``example``, and
  ``example.c``, a client that evaluates the controller (5.6)-(5.11) at a documented
  state and prints ``tau``. Functions above :data:`BUNDLE_O2_MAX_OPS` operations (a
  design's ``closed_loop_jac``) are in ``workbench_gen_large.c``, compiled at ``-O0``
  (``LARGE_CFLAGS``), declared in the one header ``workbench_gen.h``. With a design the
  bundle also holds the design's fixed-rate step ``controller_step`` in its own
  ``controller_step.c/.h`` (``--step-method``, default euler), its ``"controller_step"``
  section in ``functions.json``, and ``deploy.c`` (``make deploy``; :mod:`workbench.codegen_step`).
* :func:`compiled` turns one ``casadi.Function`` into a ``casadi.external`` loaded from
  a shared library compiled with ``gcc -O2`` (cached by a hash of the generated source).
  The library also holds ``jac_<name>``, the Function's generated Jacobian, so that
  CasADi (e.g. the CVODES integrator's Newton iterations) uses the exact Jacobian, not
  finite differences.

Functions of the bundle (all with named inputs and outputs):

=======================  ============================================  ===========
name                     what                                          equations
=======================  ============================================  ===========
``mass_matrix``          ``M(q)``                                      (3.3)
``nonlinear_effects``    ``h(q, v) = C v + g``                         (3.4), (3.20)
``gravity``              ``g(q)``                                      (3.20)
``coriolis_matrix``      Christoffel ``C(q, v)``                       (3.11)
``jacobian``             tip Jacobian, 6 x nv, LOCAL_WORLD_ALIGNED     (3.25)
``forward_dynamics``     ``qdd = M^{-1}(tau - h)`` by ABA, O(n)        (3.1)
``inverse_mass_matrix``  ``M^{-1}(q)`` by ABA on unit torques          (3.3)
``rnea_derivatives``     ``dtau_dq, dtau_dv, dtau_da``                 at ``(q, v, a)``
``aba_derivatives``      ``dqdd_dq, dqdd_dv, dqdd_dtau``               at ``(q, v, tau)``
``controller``           robust adaptive controller                    (5.4)-(5.11)
``observer_chgo``        constant-gain high-gain observer              (5.28)-(5.29)
``observer_tvhgo``       time-varying-gain high-gain observer          (5.40)
``observer_hgo``         plain high-gain observer
``closed_loop_rhs``      plant + controller + observer rhs             (5.1)
``closed_loop_jac``      its Jacobian
=======================  ============================================  ===========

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

from ..errors import WorkbenchError, atomic_output_dir
from ..output import check_output_dir
from ..paths import portable_path

__all__ = [
    "cached_library",
    "MODEL_FUNCTIONS",
    "EXAMPLE_T",
    "renamed",
    "BUNDLE_NAME",
    "STRICT_CFLAGS",
    "model_functions",
    "design_functions",
    "bundle_functions",
    "parameter_layouts",
    "state_layouts",
    "example_inputs",
    "generate_bundle",
    "compiled",
    "ode_function",
    "ode_pair",
    "OPT_LEVELS",
    "cache_root",
    "codegen_command",
]

#: Bundle Function name -> attribute of :class:`~workbench.model.symbolic.SymbolicModel`.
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


#: Base name of the generated sources and libraries.
BUNDLE_NAME = "workbench_gen"

#: Flags the bundle must compile with (the Makefile's default CFLAGS).
STRICT_CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Werror")

#: A bundle function with more operations than this goes into ``workbench_gen_large.c``, which
#: the Makefile compiles at ``-O0`` (``LARGE_CFLAGS``): gcc's time at -O2 grows fastest on these
#: (a UR5 design's 30k-operation ``closed_loop_jac`` takes 18 s at -O2, 13 s at -O1, 2.5 s at -O0,
#: the rest of the bundle 6 s at -O2). The simulator makes the same choice (:func:`ode_pair`).
BUNDLE_O2_MAX_OPS = 20_000
#: Base name of the source holding the functions above :data:`BUNDLE_O2_MAX_OPS`.
LARGE_NAME = BUNDLE_NAME + "_large"
#: Optimisation level of ``LARGE_NAME.c`` (the Makefile's ``LARGE_CFLAGS``).
LARGE_OPT = "-O0"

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
        from ..model.robots import load_robot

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
    :attr:`~workbench.model.symbolic.SymbolicModel.aba_derivatives` up to ``inline_max_ops``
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


def design_functions(design):
    """``{name: casadi.Function}`` of a design: ``controller``, ``observer`` (if any),
    ``closed_loop_rhs`` and ``closed_loop_jac`` (see :mod:`workbench.closed_loop`)."""
    cl = design.closed_loop()
    out = {"controller": renamed(cl.controller_fn, "controller")}
    if cl.observer_fn is not None:
        out["observer"] = renamed(cl.observer_fn, "observer")
    out["closed_loop_rhs"] = cl.rhs
    out["closed_loop_jac"] = cl.jac
    return out


def bundle_functions(robot, functions=None, design=None):
    """The Functions of the bundle, in order.

    Parameters
    ----------
    robot : workbench.Robot or str
    functions : None, or sequence of str / casadi.Function
        ``None``: every model Function (and the design's Functions). Otherwise names from
        :data:`MODEL_FUNCTIONS` / the design's Functions and/or extra ``casadi.Function``
        objects (kept under their own names).
    design : workbench.Design, optional

    Returns
    -------
    dict
        ``{name: casadi.Function}``.
    """
    robot = _robot(robot)
    known = dict(model_functions(robot))
    if design is not None:
        known.update(design_functions(design))
    if functions is None:
        return known
    funs = {}
    for item in functions:
        if isinstance(item, ca.Function):
            funs[item.name()] = item
        elif item in known:
            funs[item] = known[item]
        else:
            raise WorkbenchError(f"unknown function {item!r}; known: {', '.join(known)}")
    if not funs:
        raise WorkbenchError("no functions to generate")
    return funs


def parameter_layouts(design, names):
    """Parameter-vector layouts ``{function: [[entry, size], ...]}`` of a design's Functions."""
    if design is None:
        return {}
    cl = design.closed_loop()
    out = {}
    for f, block in (("controller", "controller"), ("observer", "observer")):
        if f in names and block in cl.blocks:
            out[f] = [[n, int(s)] for n, s in cl.blocks[block]]
    for f in ("closed_loop_rhs", "closed_loop_jac"):
        if f in names:
            out[f] = [[n, int(s)] for n, s in cl.param_layout]
    return out


def state_layouts(design, names):
    """State-vector layouts ``{function: [[entry, size], ...]}`` of a design's Functions."""
    if design is None:
        return {}
    cl = design.closed_loop()
    out = {}
    for f, role in (("controller", "controller"), ("observer", "observer")):
        if f in names and role in cl.components:
            out[f] = [[n, int(s)] for n, s in cl.components[role].state_layout]
    for f in ("closed_loop_rhs", "closed_loop_jac"):
        if f in names:
            out[f] = [[n, int(s)] for n, s in cl.state_layout]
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


def example_inputs(robot, fun, design=None):
    """Documented input values of ``fun`` for the example client and the benchmark.

    With a design: its default point at ``t = EXAMPLE_T``: the design's initial plant state
    ``q0, qd0``, the reference and its derivatives at ``t``, the components' initial states
    ``z``, the parameter defaults ``p`` (declaration order), the measurement ``y = q0``
    (``yd = qd0``), the controller's own ``tau`` at that point (for the observer) and the
    closed loop's initial state ``x``. Without a design (model Functions): ``q`` = the neutral
    configuration moved by 0.5 rad along the first joint, ``v = 0.1``, ``a = 0``,
    ``tau = linspace(1, 2, n)``. An input not in this list is 0, and
    ``functions.json`` says so (``"example"."defaulted"``).

    Returns
    -------
    dict
        ``{input name: numpy array (dense, column-major nonzeros)}``.
    """
    return _example(robot, fun, design)[0]


def _example(robot, fun, design=None):
    import pinocchio as pin

    robot = _robot(robot)
    n = robot.nv
    dq = np.zeros(n)
    dq[0] = 0.5
    q = np.asarray(pin.integrate(robot.model, pin.neutral(robot.model), dq), dtype=float)
    base = {"t": [EXAMPLE_T], "q": q, "qd": np.zeros(n), "v": np.full(n, 0.1), "a": np.zeros(n),
            "tau": np.linspace(1.0, 2.0, n), "y": q, "yd": np.zeros(n)}
    if design is not None:
        base.update(_design_point(design))
    out, defaulted = {}, []
    for i in range(fun.n_in()):
        name = fun.name_in(i)
        size = int(fun.sparsity_in(i).nnz())
        val = base.get(name)
        if isinstance(val, dict):
            val = val.get(fun.name())
        if val is None or np.asarray(val).size != size:
            val = np.zeros(size)
            defaulted.append(name)
        out[name] = np.asarray(val, dtype=float).ravel()
    return out, defaulted


def _design_point(design):
    """The design's documented default point (see :func:`example_inputs`)."""
    cl = design.closed_loop()
    p = design.parameter_values()
    x0 = design.initial_state(p=p)
    parts = cl.split_state(x0)
    o = dict(zip(cl.outputs.name_out(), cl.outputs(EXAMPLE_T, x0, p)))
    sl = cl.param_slices()

    def block(b):
        return np.concatenate([p[s] for k, s in sl.items() if k.startswith(b + ".")] or [np.zeros(0)])

    def states(role):
        rc = cl.components.get(role)
        return np.concatenate([parts[k] for k, _ in rc.state_layout] or [np.zeros(0)]) if rc else np.zeros(0)

    qr, qrd, qrdd = (np.asarray(o[k]).ravel() for k in ("qr", "qrd", "qrdd"))
    q0, qd0 = parts["q"], parts["qd"]
    pc, zc = block("controller"), states("controller")
    args = [EXAMPLE_T, q0, qd0, qr, qrd, qrdd] + ([zc] if zc.size else []) + [pc]
    tau = np.asarray(cl.controller_fn(*args)[0] if cl.controller_fn.n_out() > 1 else cl.controller_fn(*args)).ravel()
    return {"t": [EXAMPLE_T], "q": q0, "qd": qd0, "qr": qr, "qrd": qrd, "qrdd": qrdd, "y": q0, "yd": qd0, "tau": tau,
            "x": x0, "p": {"controller": pc, "observer": block("observer"), "closed_loop_rhs": p, "closed_loop_jac": p},
            "z": {"controller": zc, "observer": states("observer")}}


# ---------------------------------------------------------------------------
# C sources
# ---------------------------------------------------------------------------
def _c_array(name, values):
    vals = ", ".join(f"{v:.17g}" for v in values) if len(values) else "0.0"
    n = max(len(values), 1)
    return f"static const casadi_real {name}[{n}] = {{{vals}}};"


def _example_c(fun, inputs, robot_name, header, point="the documented point"):
    """Source of ``example.c``: evaluate ``fun`` at ``inputs`` and print every output."""
    fname = fun.name()
    lines = [
        f"/* example.c -- evaluate `{fname}` of the workbench bundle for robot '{robot_name}'.",
        " *",
        f" * Inputs: {point} at t = {EXAMPLE_T} s (see workbench.codegen.example_inputs):",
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
# {large}.c holds the functions too large for -O2 to pay (gcc's time; see functions.json "sources")
LARGE_CFLAGS ?= {cflags} {large_opt}
PICFLAGS = -fPIC
AR ?= ar
LDLIBS = -lm
OBJS = {objs}

all: lib{name}.a lib{name}.so example

{name}.o: {name}.c {name}.h
\t$(CC) $(CFLAGS) $(PICFLAGS) -c {name}.c -o {name}.o
{large_rule}
lib{name}.a: $(OBJS)
\t$(AR) rcs lib{name}.a $(OBJS)

lib{name}.so: $(OBJS)
\t$(CC) -shared $(OBJS) -o lib{name}.so $(LDLIBS)

example: example.c {name}.h lib{name}.a
\t$(CC) $(CFLAGS) example.c lib{name}.a $(LDLIBS) -o example

check: example
\t./example

clean:
\trm -f $(OBJS) lib{name}.a lib{name}.so example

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


def _bundle_sources(funs, folder):
    """Generate the bundle's C into ``folder``: ``workbench_gen.c`` (functions up to
    :data:`BUNDLE_O2_MAX_OPS` operations), ``workbench_gen_large.c`` (those above, if any) and
    one header ``workbench_gen.h`` declaring all of them. Returns ``[{"file", "functions",
    "opt"}, ...]`` (each source, its functions and the Makefile's optimisation level)."""
    small = {k: f for k, f in funs.items() if f.n_instructions() <= BUNDLE_O2_MAX_OPS}
    large = {k: f for k, f in funs.items() if k not in small}
    if not small:  # the main source and header always exist
        small, large = large, {}
    _generate_sources(small, folder)
    sources = [{"file": f"{BUNDLE_NAME}.c", "functions": list(small), "opt": "-O2"}]
    if large:
        _generate_sources(large, folder, name=LARGE_NAME)
        folder = Path(folder)
        extra = (folder / f"{LARGE_NAME}.h").read_text()
        decls = extra.split("#define casadi_int long long int\n#endif\n", 1)[1].rsplit("#ifdef __cplusplus", 1)[0]
        header = (folder / f"{BUNDLE_NAME}.h").read_text()
        head, tail = header.rsplit("#ifdef __cplusplus", 1)
        (folder / f"{BUNDLE_NAME}.h").write_text(f"{head}/* in {LARGE_NAME}.c: */\n{decls.lstrip()}#ifdef __cplusplus{tail}")
        (folder / f"{LARGE_NAME}.h").unlink()
        sources.append({"file": f"{LARGE_NAME}.c", "functions": list(large), "opt": LARGE_OPT})
    return sources


def _makefile(sources):
    large = len(sources) > 1
    rule = (f"\n{LARGE_NAME}.o: {LARGE_NAME}.c\n\t$(CC) $(LARGE_CFLAGS) $(PICFLAGS) -c {LARGE_NAME}.c -o {LARGE_NAME}.o\n"
            if large else "")
    objs = " ".join(s["file"][:-2] + ".o" for s in sources)
    return _MAKEFILE.format(name=BUNDLE_NAME, cflags=" ".join(STRICT_CFLAGS), large=LARGE_NAME, large_opt=LARGE_OPT,
                            objs=objs, large_rule=rule)


def generate_bundle(robot, out_dir, *, functions=None, design=None, step_method=None, substeps=None):
    """Write the self-contained C bundle of ``robot`` (and ``design``) into ``out_dir`` (atomically).

    Parameters
    ----------
    robot : workbench.Robot or str
        A robot or a source accepted by :func:`workbench.load_robot` (with a design: its robot).
    out_dir : path
        Target folder: new, empty, or written by the workbench before (its earlier files
        are replaced, a user's files kept; :mod:`workbench.output`); untouched on failure.
    functions : None or sequence
        See :func:`bundle_functions`.
    design : workbench.Design, optional
        Adds ``controller``, ``observer`` (if any), ``closed_loop_rhs`` and ``closed_loop_jac``;
        ``example.c`` then calls ``controller`` at the design's default point. The bundle also
        gets the design's fixed-rate step ``controller_step`` (``controller_step.c/.h``, in the
        libraries), its ``"controller_step"`` section in ``functions.json``, ``deploy.c`` and
        ``make deploy`` (:mod:`workbench.codegen_step`).
    step_method : {"euler", "rk4", "zoh"}, optional
        How ``controller_step`` integrates the observer's and controller's states over one
        period (:func:`workbench.discrete.discretize`). Default ``"euler"``; a design that has
        no euler step (an observer whose estimates depend on ``tau``) then gets none and
        ``functions.json`` says why (``"controller_step": {"skipped": ...}``). Needs a design.
    substeps : int, optional
        RK4 steps per period (``step_method="rk4"`` only).

    Returns
    -------
    dict
        The content of ``functions.json``.
    """
    robot = design.robot if design is not None else _robot(robot)
    out_dir = Path(out_dir)
    check_output_dir(out_dir)  # refuse before the work, not after
    if design is not None:  # a singular nominal M on the reference is bad input here too
        from ..simulation import check_nominal_mass_matrix

        check_nominal_mass_matrix(design, design.closed_loop(), design.grid(), design.parameter_values())
    funs = bundle_functions(robot, functions, design)
    step = None
    if design is not None:  # the fixed-rate step, checked (zoh on a nonlinear design...) before writing
        from .step import prepare_step

        step = prepare_step(design, step_method, substeps)
    elif step_method is not None or substeps is not None:
        raise WorkbenchError("a step method needs a design (--design or --scenario), not a robot alone")
    example_fun = funs.get("controller") or next(iter(funs.values()))
    inputs, defaulted = _example(robot, example_fun, design)
    with atomic_output_dir(out_dir, command="workbench codegen") as tmp:
        try:
            sources = _bundle_sources(funs, tmp)
            example = _example_c(example_fun, inputs, robot.name, f"{BUNDLE_NAME}.h",
                                 "the design's default point" if design is not None else "the documented model state")
            (tmp / "example.c").write_text(example)
            (tmp / "Makefile").write_text(_makefile(sources))
            if step is not None and not isinstance(step, str):
                step.write(tmp)
                (tmp / "Makefile").write_text(step.makefile((tmp / "Makefile").read_text(), BUNDLE_NAME))
        except OSError as exc:
            raise WorkbenchError(f"cannot write the bundle into {out_dir}: {exc.strerror or exc}") from None
        manifest = {
            "robot": robot.name,
            "urdf": portable_path(robot.urdf),  # no machine path in functions.json
            "nq": robot.nq,
            "nv": robot.nv,
            "design": None if design is None else {
                "name": design.name,
                "components": {role: rc.component.name for role, rc in design.closed_loop().components.items()},
            },
            "casadi_version": ca.__version__,
            "codegen_options": _CG_OPTIONS,
            "cflags": list(STRICT_CFLAGS),
            "sources": sources,
            "functions": [_describe(f) for f in funs.values()],
            "parameter_layouts": parameter_layouts(design, list(funs)),
            "state_layouts": state_layouts(design, list(funs)),
            "example": {
                "function": example_fun.name(),
                "inputs": {k: v.tolist() for k, v in inputs.items()},
                "defaulted": defaulted,
                "outputs": {
                    example_fun.name_out(i): np.asarray(o).ravel(order="F").tolist()
                    for i, o in enumerate(_eval_vm(example_fun, inputs))
                },
            },
            "sha256": {
                fn: _sha256(tmp / fn) for fn in [s["file"] for s in sources] + [f"{BUNDLE_NAME}.h", "example.c"]
            },
        }
        if isinstance(step, str):
            manifest["controller_step"] = {"skipped": step}
        elif step is not None:
            manifest["controller_step"] = step.section()
            manifest["sha256"].update({fn: _sha256(tmp / fn) for fn in step.files()})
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


def cached_library(name, source, *, flags=("-O2",), args=(), key="", cache_dir=None, progress=None):
    """A shared library ``lib<name>.so`` built once from the C text ``source`` into the cache.

    The library lives in ``<root>/compiled/<name>-<hash>/`` (``root``: :func:`cache_root`), the
    hash covering the source, the compiler, ``flags``, ``args``, CasADi's version and ``key``
    (anything else the build depends on, e.g. a linked library's version). An existing library
    is reused; a build goes to a temporary folder renamed into place (a concurrent build of the
    same library loses the race harmlessly). The command is ``$CC flags -fPIC -shared source.c
    args -o lib<name>.so -lm``, run in the temporary folder.

    Parameters
    ----------
    name : str
    source : str
        The C translation unit.
    flags, args : sequence of str
        Compiler flags before the source; arguments after it (include folders, libraries).
    key : str
        Extra text for the hash.
    cache_dir : path, optional
    progress : str, optional
        A line printed on stderr before a build (none when the library is cached).

    Returns
    -------
    pathlib.Path
        The library. Raises :class:`~workbench.errors.WorkbenchError` (one line: the compiler's
        first error) when there is no compiler, no cache folder, or the build fails.
    """
    cc = _compiler()
    root = cache_root(cache_dir) / "compiled"
    h = hashlib.sha256(source.encode())
    h.update(" ".join((cc, *flags, "|", *args, "|", ca.__version__, key)).encode())
    final = root / f"{name}-{h.hexdigest()[:24]}"
    lib = final / f"lib{name}.so"
    if lib.exists():
        return lib
    work = _build_folder(root, name)
    try:
        src = work / f"{name}.c"
        src.write_text(source)
        if progress:
            import sys

            print(progress, file=sys.stderr)
        cmd = [cc, *flags, "-fPIC", "-shared", str(src), *args, "-o", str(work / lib.name), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=work)
        if r.returncode != 0:
            msg = next((ln for ln in r.stderr.splitlines() if "error" in ln), None) or (r.stderr.strip().splitlines() or ["?"])[0]
            raise WorkbenchError(f"compiling {name} failed: {msg.strip()}")
        work = _publish(work, final, lib)
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    return lib


def _build_folder(root, name):
    """A fresh temporary build folder ``root/.<name>-*`` (one line on error)."""
    try:
        root.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    except OSError as exc:
        raise WorkbenchError(f"cannot use cache folder {root}: {exc.strerror or exc}") from None


def _publish(work, final, lib):
    """Rename the build folder ``work`` to ``final``; None when it moved, else ``work`` (to be
    removed: another process published ``lib`` first). Raises when neither happened."""
    try:
        os.rename(work, final)
        return None
    except OSError:
        if not lib.exists():  # lost a race only if the other process succeeded
            raise
        return work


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


def compiled(fun, *, cache_dir=None, opt=None, jac_wrt=None, progress=True, jacobian=True):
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
    jacobian : bool
        ``False``: the library holds ``<name>`` only (no derivatives: asking CasADi for one
        raises its error, never zeros).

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
    work = _build_folder(root, name)
    try:
        src = _generate_sources({name: fun}, work, name=name, with_jacobians=jac_wrt is None and jacobian, jac_wrt=jac_wrt)
        h = hashlib.sha256(src.read_bytes())
        h.update(" ".join((cc,) + flags).encode())
        h.update(ca.__version__.encode())
        final = root / f"{name}-{h.hexdigest()[:24]}"
        lib = final / f"lib{name}.so"
        if not lib.exists():
            cmd = [cc, *flags, str(src), "-o", str(work / f"lib{name}.so"), "-lm"]
            _run_compiler(cmd, name, src.stat().st_size, level, progress)
            work = _publish(work, final, lib)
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
        others = [i for i in range(nin) if i != k and not seeds[i].is_zero()]  # is_zero: no false "zero"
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


def ode_pair(rhs_fun, jac_fun, *, wrt="x", rhs_opt="-O2", jac_opt=None, **compile_kw):
    """Like :func:`ode_function` from two Functions compiled separately: ``rhs_fun`` (small,
    at ``rhs_opt``) and its Jacobian ``jac_fun`` w.r.t. ``wrt`` (large; ``jac_opt`` default:
    ``-O1`` up to :data:`JAC_O1_MAX_OPS` operations, ``-O0`` above, where gcc's time grows
    fastest and CVODES calls the Jacobian rarely)."""
    level = jac_opt or ("-O1" if jac_fun.n_instructions() <= JAC_O1_MAX_OPS else "-O0")
    ext = compiled(rhs_fun, opt=rhs_opt, jacobian=False, **compile_kw)
    jac = compiled(jac_fun, opt=level, jacobian=False, **compile_kw)
    return _ODEFunction(rhs_fun, ext, jac, wrt, {})


#: Above this many operations a closed-loop Jacobian is compiled at -O0 (see :func:`ode_pair`).
JAC_O1_MAX_OPS = 10_000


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
@click.option("--robot", "source", default=None, help="Robot name or URDF path: its model functions.")
@click.option("--design", "design_file", default=None, type=click.Path(path_type=Path),
              help="A design file (design() -> workbench.Design): its controller, observer and closed loop too.")
@click.option("--scenario", default=None, help="A scenario (name or TOML): its design's functions.")
@click.option("--out", "out_dir", required=True, type=click.Path(path_type=Path), help="Output folder.")
@click.option("--step-method", type=click.Choice(["euler", "rk4", "zoh"]), default=None,
              help="How controller_step integrates the observer/controller states over a period (default: euler).")
@click.option("--substeps", type=click.IntRange(min=1), default=None, help="RK4 steps per period (--step-method rk4).")
def codegen_command(source, design_file, scenario, out_dir, step_method, substeps):
    """Generate the self-contained C bundle (sources, header, Makefile, example)."""
    from ..model.robots import load_robot

    given = [x for x in (source, design_file, scenario) if x]
    if len(given) > 1:
        raise WorkbenchError("give one of --robot, --design, --scenario")
    design = None
    if scenario:
        from .. import scenarios as scn

        runner = scn.runner_of(scenario)
        if runner is not None:
            if not hasattr(runner, "codegen_scenario"):
                raise WorkbenchError(f"scenario {scenario}: its runner has no codegen_scenario()")
            if step_method is not None or substeps is not None:
                raise WorkbenchError(f"scenario {scenario}: its runner writes its own bundle; --step-method and "
                                     "--substeps are for a design (--design FILE, or a scenario that resolves to one)")
            runner.codegen_scenario(scenario, out_dir, echo=click.echo)
            return
        sc = scn.load_scenario(scenario)
        from ..designs import design_from_scenario

        design = design_from_scenario(scn.validate(sc))
    elif design_file:
        from ..designs import load_design

        design = load_design(design_file)
    if design is None and not source:
        raise WorkbenchError("give --robot SOURCE, --design FILE or --scenario NAME")
    robot = design.robot if design is not None else load_robot(source)
    manifest = generate_bundle(robot, out_dir, design=design, step_method=step_method, substeps=substeps)
    what = f"design '{design.name}'" if design is not None else f"robot '{robot.name}'"
    click.echo(f"wrote {out_dir} for {what} (casadi {manifest['casadi_version']})")
    width = max(len(f["name"]) for f in manifest["functions"])
    for f in manifest["functions"]:
        ins = ", ".join(i["name"] for i in f["inputs"])
        click.echo(f"  {f['name']:<{width}}  {f['instructions']:>7d} operations  ({ins})")
    st = manifest.get("controller_step")
    if st and "skipped" not in st:
        sub = f", {st['substeps']} substeps" if st["substeps"] != 1 else ""
        click.echo(f"  controller_step ({st['method']}{sub}) {st['instructions']:>7d} operations  "
                   f"(dt, t, y, yd, qr, qrd, qrdd, z, p); deploy.c: make deploy")
    elif st:
        click.echo(f"  controller_step skipped: {st['skipped']}")
