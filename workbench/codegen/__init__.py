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
  section in ``functions.json``, and ``deploy.c`` (``make deploy``; :mod:`workbench.codegen.step`).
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
``friction``             ``tau_f(v)``, only for a robot with friction  drive terms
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
:mod:`workbench.components.controllers`, :mod:`workbench.components.observers` and :mod:`workbench.loop.closed_loop`
when those modules exist and support the robot; otherwise they are left out and
``functions.json`` says why (``"skipped"``).
"""
from __future__ import annotations

import sys
import types

from . import bundle as _bundle, cache as _cache, example as _example, functions as _functions, ode as _ode
from .bundle import BUNDLE_O2_MAX_OPS, LARGE_NAME, LARGE_OPT, generate_bundle
from .cache import DEFAULT_OPT, OPT_LEVELS, cache_root, cached_library, compiled
from .command import codegen_command
from .example import EXAMPLE_T, example_inputs
from .functions import (INLINE_MAX_OPS, MODEL_FUNCTIONS, bundle_functions, design_functions, model_functions,
                        parameter_layouts, renamed, state_layouts)
from .ode import JAC_O1_MAX_OPS, ode_function, ode_pair
from .sources import BUNDLE_NAME, STRICT_CFLAGS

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
    "BUNDLE_O2_MAX_OPS",
    "LARGE_NAME",
    "LARGE_OPT",
    "INLINE_MAX_OPS",
    "DEFAULT_OPT",
    "JAC_O1_MAX_OPS",
]


#: Settings re-exported here, by the module that reads them: ``workbench.codegen.<name> = value``
#: (or ``monkeypatch.setattr``) sets them there too, as when the package was one module.
SETTINGS = {
    "BUNDLE_O2_MAX_OPS": _bundle,
    "INLINE_MAX_OPS": _functions,
    "EXAMPLE_T": _example,
    "DEFAULT_OPT": _cache,
    "JAC_O1_MAX_OPS": _ode,
}


class CodegenPackage(types.ModuleType):
    """The module type of :mod:`workbench.codegen`: setting one of :data:`SETTINGS` on the package
    also sets it in the module that reads it."""

    def __setattr__(self, name, value):
        home = SETTINGS.get(name)
        if home is not None:
            setattr(home, name, value)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = CodegenPackage
