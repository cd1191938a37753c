"""The report's data are what the computation determines: round-off of another BLAS kernel
does not reach them (workbench.report.document._split_machine, workbench.analysis.observer_design.clustered_eigenvalues).

Independent route: seeded perturbations at the size of round-off (a few ulps, or the
``(eps ||A||)^(1/2)`` split of a double eigenvalue) must leave the written values unchanged.
"""
from __future__ import annotations

import numpy as np

from workbench.analysis.observer_design import clustered_eigenvalues
from workbench.report.document import _split_machine

SEED = 20261218


def _w(obj):
    return _split_machine(obj)[0]


def test_matrix_entries_below_its_scale_are_zero_and_the_rest_stable():
    rng = np.random.default_rng(SEED)
    for k in range(50):
        P = rng.normal(size=(4, 4))
        P[0, 3] = P[3, 0] = rng.normal() * 1e-20  # round-off of an exact zero
        noisy = P * (1 + rng.normal(size=P.shape) * 4e-16)
        a, b = _w({"P": P.tolist()}), _w({"P": noisy.tolist()})
        assert a["P"][0][3] == 0.0 and a["P"][3][0] == 0.0, f"seed {SEED} draw {k}"
        diff = np.abs(np.array(a["P"]) - np.array(b["P"])).max()
        scale = np.abs(P).max()
        assert diff <= 1e-9 * scale, f"seed {SEED} draw {k}: {diff}"


def test_residuals_are_reported_as_their_order():
    assert _w({"residual": 3.044974465e-11}) == {"residual": 1e-10}
    assert _w({"residual": 3.044976037e-11}) == {"residual": 1e-10}
    assert _w({"lyapunov": {"residual_rel": 1.559e-10}})["lyapunov"]["residual_rel"] == 1e-09
    assert _w({"residual": 0.0}) == {"residual": 0.0}
    assert _w({"value": 3.044974465e-11}) == {"value": 3.044974465e-11}  # other keys keep their digits


def test_ball_text_keeps_the_determined_digits():
    a = _w({"lhs": "[236.33291258589744643 +/- 3.60e-18]"})["lhs"]
    b = _w({"lhs": "[236.33291258588036499 +/- 3.78e-18]"})["lhs"]
    assert a == b == "[236.3329126 +/- 1e-17]"
    assert _w({"s": "[not a ball]"})["s"] == "[not a ball]"


def test_double_eigenvalue_split_by_round_off_is_one_cluster():
    rng = np.random.default_rng(SEED)
    lam = -1.6e7
    A = np.array([[lam, 1.0], [0.0, lam]])  # defective double eigenvalue
    for k in range(20):
        E = rng.normal(size=(2, 2)) * 1e-16 * abs(lam)
        ev = clustered_eigenvalues(np.linalg.eigvals(A + E), A + E)
        assert np.allclose(ev, lam, rtol=1e-12, atol=0), f"seed {SEED} draw {k}: {ev}"
        assert np.all(ev.imag == 0) or np.abs(ev.imag).max() < 1e-12 * abs(lam), f"seed {SEED} draw {k}"
    simple = np.array([-1.0, -2.0, -3.0 + 4.0j, -3.0 - 4.0j])
    assert np.array_equal(clustered_eigenvalues(simple, np.diag([1.0, 2.0, 3.0, 4.0])), simple)
