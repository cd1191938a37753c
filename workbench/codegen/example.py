"""The documented example point of the bundle, and ``example.c``, the client that evaluates it.

:func:`example_inputs` gives the input values (a design's default point at ``t = EXAMPLE_T``,
or a documented model state), :func:`example_source` the C client printing every output, and
:func:`evaluate_vm` the same evaluation in the CasADi virtual machine (the manifest's
``"example"."outputs"``).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .functions import as_robot

__all__ = ["EXAMPLE_T", "example_inputs", "example_point", "design_point", "example_source", "evaluate_vm"]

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
    return example_point(robot, fun, design)[0]


def example_point(robot, fun, design=None):
    """``(inputs, defaulted)``: :func:`example_inputs` and the names of the inputs set to 0."""
    import pinocchio as pin

    robot = as_robot(robot)
    n = robot.nv
    dq = np.zeros(n)
    dq[0] = 0.5
    q = np.asarray(pin.integrate(robot.model, pin.neutral(robot.model), dq), dtype=float)
    base = {"t": [EXAMPLE_T], "q": q, "qd": np.zeros(n), "v": np.full(n, 0.1), "a": np.zeros(n),
            "tau": np.linspace(1.0, 2.0, n), "y": q, "yd": np.zeros(n)}
    if design is not None:
        base.update(design_point(design))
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


def design_point(design):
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


def _c_array(name, values):
    vals = ", ".join(f"{v:.17g}" for v in values) if len(values) else "0.0"
    n = max(len(values), 1)
    return f"static const casadi_real {name}[{n}] = {{{vals}}};"


def example_source(fun, inputs, robot_name, header, point="the documented point"):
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


def evaluate_vm(fun, inputs):
    """Evaluate ``fun`` in the CasADi virtual machine at ``inputs`` (dict by name)."""
    res = fun.call({k: ca.DM(v) for k, v in inputs.items()})
    return [np.asarray(ca.DM(res[fun.name_out(i)]).full()) for i in range(fun.n_out())]
