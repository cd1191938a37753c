"""Observer-gain design (pole placement, Kalman/LQE, high gain; (4.16)-(4.44)) and ``workbench design observer``.

This module gathers the observer-design tools of :mod:`workbench.analysis`: the plant linearisation (:mod:`~workbench.analysis.observer_linearisation`),
the gains (:mod:`~workbench.analysis.observer_gains`), the H-infinity norm
(:mod:`~workbench.analysis.hinf`), the verdicts (:mod:`~workbench.analysis.stability`), the
separation check (:mod:`~workbench.analysis.separation`), peaking
(:mod:`~workbench.analysis.peaking`), the figures (:mod:`~workbench.analysis.observer_figures`)
and the ``workbench design`` commands (:mod:`~workbench.analysis.design_cli`). (The design of a
closed loop, :class:`workbench.Design`, is another thing: :mod:`workbench.loop.designs`.)

Plant and linearisation
-----------------------
The robot ``x1 = q, x2 = qd`` (5.25)-(5.26) with ``Fext = 0``::

    x1' = x2,   x2' = f(x1, x2, tau) = M^{-1}(x1) [tau - h(x1, x2)]

(``M, h`` of ``robot.symbolic()``, the nominal model the observers of
:mod:`workbench.observers` use). :func:`linearise` takes CasADi jacobians of ``f`` about a
reference point of ``qr(t) = 0.5 [sin t, cos t]`` (2-DOF; ``0.5 sin t`` per joint otherwise,
the defaults of :mod:`workbench.loop.closed_loop`) at ``t = t_ref`` (default 0): ``q = qr(t_ref),
qd = qrd(t_ref)``, and ``tau_ref = M(q) qrdd + h(q, qd)`` (the inverse-dynamics torque, so the
point lies on the trajectory, ``f = qrdd`` there). Then::

    A = [[0, I], [df/dx1, df/dx2]],   B = [[0], [M^{-1}]],   Bd = [[0], [I]]

``Bd`` is where the model-mismatch disturbance ``delta`` of (4.35)-(4.36) enters. The output is
``y = C x`` with ``C = [I 0]`` (``output="position"``, the measured signal of the chapter-5
observers and of (4.31)), ``C = I`` (``"full"``: the printed (5.28)-(5.29) also use ``x2``), or
``C = [0 I]`` (``"velocity"``, offered to exhibit undetectable pairs). ``model="chain"`` drops the
robot's linear terms, ``A = [[0, I], [0, 0]]``: the error model (4.34)-(4.35) of section 4.6 where
the whole nonlinearity is the disturbance ``delta``.

Designs (observer error ``e = x - xhat``, ``e' = (A - L C) e + Bd delta``, (4.16), (4.25))
------------------------------------------------------------------------------------------
* ``place``: ``L`` with ``eig(A - L C)`` the requested poles (4.19)-(4.21), python-control
  ``place`` (``acker`` when the output is scalar, and per joint on the chain model when two
  poles are given);
* ``lqe``: the Kalman gain ``L = P C^T R^{-1}`` (4.17), ``P`` the stabilising solution of the
  algebraic Riccati equation (4.18) with ``P' = 0`` (python-control ``lqe``, noise input
  ``G = I``); needs ``R > 0``, ``Q >= 0``, ``(A, C)`` detectable and ``(A, Q^{1/2})``
  stabilisable, all checked first with the PBH test;
* ``hgo``: ``h1 = alpha1/eps, h2 = alpha2/eps^2`` (4.41), ``L = [[h1 I], [h2 I]]``, position
  output; ``s^2 + alpha1 s + alpha2`` must be Hurwitz (Routh: ``alpha1, alpha2 > 0``), ``eps > 0``.

Every design reports the poles of ``A - L C`` with a Hurwitz verdict, the solution ``P`` of
``(A - LC)^T P + P (A - LC) = -I`` (python-control ``lyap``) with its condition number, the
transfer function ``G(s) = (sI - A + LC)^{-1} Bd`` from ``delta`` to ``e`` ((4.40) on the chain
model) and its H-infinity norm. The norm is computed by a **frequency sweep** (log grid over
three decades either side of the pole magnitudes, plus ``w = 0`` and the pole frequencies, then a
bounded scalar refinement of the maximum) -- python-control's ``hinfnorm``/``linfnorm`` need
slycot, which is not installed -- and confirmed by the Hamiltonian test (Boyd-Balakrishnan):
``H(gamma)`` has imaginary eigenvalues for ``gamma`` just below the norm and none just above.

Gains layout
------------
``L`` is returned as the full ``2n x ny`` matrix. When its ``n x n`` blocks are scalars times
the identity, the design also maps to a gains vector of :data:`workbench.observers.OBSERVER_LAYOUTS`:
``hgo`` -> ``observer_hgo`` with ``p = [alpha1, alpha2, eps, u_max]``; position output ->
``observer_chgo`` with ``p = [L1, 0, L3, 0]``; full output -> ``observer_chgo`` with
``p = [L1, L2, L3, L4]``. The mapping is checked against the observer Function itself: the
CasADi jacobian of ``observer_*`` with respect to ``(x1hat, x2hat)`` at the reference point must
equal ``A - L C`` of the linearised model. Pole placement and LQE on the linearised robot give
full matrices in general, which the observers' scalar-gain layout cannot hold (``observer`` is
``None`` then and ``layout_note`` says why).

Separation (4.26)-(4.28) and peaking (4.42)-(4.44): :func:`separation_check`,
:func:`peaking_sweep`. :func:`analyse_gains` gives the same evidence for given gains of the
chapter-5 observers (e.g. CHGO gains (5.28)-(5.29), or the TVHGO gains (5.40) frozen at a time).
The H-infinity-versus-eps table is computed for ``hgo`` only (``eps`` is its parameter).

References
----------
The equation numbers (4.16)-(4.44), (5.25)-(5.29) and (5.40) are those of M. A. R. Khan,
*Observer based robust adaptive tracking for uncertain robot manipulators with external
force disturbance rejection*, MSc thesis, KFUPM, 2015, chapters 4 and 5.
"""
from __future__ import annotations

from .design_cli import design_command, design_group, observer_command, rate_command
from .hinf import (BAND_DIGITS, FLAT_RATIO, PEAK_CENTRE_RTOL, PEAK_RTOL, clustered_eigenvalues, error_transfer,
                   fit_exponent, hinf_norm, hinf_versus_eps)
from .numbers import ZERO_REL
from .observer_figures import plot_design, plot_peaking
from .observer_gains import METHODS, ObserverDesign, analyse_gains, design_observer, hgo_design, lqe_design, place_design
from .observer_linearisation import MODELS, OUTPUTS, Linearisation, linearise, reference_point
from .peaking import peaking_sweep
from .separation import separation_check
from .stability import pbh_modes, routh_hurwitz

__all__ = [
    "Linearisation", "ObserverDesign", "reference_point", "linearise", "design_observer", "analyse_gains",
    "place_design", "lqe_design", "hgo_design", "routh_hurwitz", "pbh_modes", "hinf_norm", "error_transfer",
    "hinf_versus_eps", "separation_check", "peaking_sweep", "fit_exponent", "plot_design", "plot_peaking",
    "design_group", "design_command", "observer_command", "METHODS", "OUTPUTS", "MODELS", "PEAK_RTOL",
    "FLAT_RATIO", "PEAK_CENTRE_RTOL", "BAND_DIGITS", "ZERO_REL", "clustered_eigenvalues", "rate_command",
]
