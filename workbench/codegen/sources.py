"""The generated C: CasADi's code generator with the workbench's options, names and flags.

:func:`generate_sources` runs ``casadi.CodeGenerator`` on a set of Functions (optionally with
their Jacobians, or with the sparse Jacobian w.r.t. one input, :func:`jacobian_wrt`); the C
bundle (:mod:`workbench.codegen.bundle`) and the compile cache (:mod:`workbench.codegen.cache`)
both build on it.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import casadi as ca

from ..errors import WorkbenchError

__all__ = ["BUNDLE_NAME", "STRICT_CFLAGS", "CG_OPTIONS", "generate_sources", "jacobian_wrt", "sha256_file"]

#: Base name of the generated sources and libraries.
BUNDLE_NAME = "workbench_gen"

#: Flags the bundle must compile with (the Makefile's default CFLAGS).
STRICT_CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Werror")


#: Options of ``casadi.CodeGenerator`` for every generated source (plain C99, ``casadi_real = double``).
CG_OPTIONS = {"with_header": True, "casadi_real": "double", "casadi_int": "long long int", "verbose": False}


def sha256_file(path):
    """Hex SHA-256 of the file at ``path`` (the manifest's ``"sha256"`` entries)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def generate_sources(funs, folder, name=BUNDLE_NAME, with_jacobians=False, jac_wrt=None):
    """Run CasADi's CodeGenerator on ``funs`` (dict) into ``folder``; return the .c path.

    ``with_jacobians``: also ``jac_<f>`` (``f.jacobian()``, every output w.r.t. every
    input). ``jac_wrt``: instead, ``<f>_jac_<wrt>`` (:func:`jacobian_wrt`), the sparse
    Jacobian of the first output w.r.t. the one input ``wrt``.
    """
    cg = ca.CodeGenerator(name, dict(CG_OPTIONS))
    for f in funs.values():
        cg.add(f)
        if jac_wrt is not None:
            cg.add(jacobian_wrt(f, jac_wrt))
        elif with_jacobians:
            cg.add(f.jacobian())
    cg.generate(str(folder) + os.sep)  # the argument is a path prefix
    return Path(folder) / f"{name}.c"


def jacobian_wrt(fun, wrt):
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
