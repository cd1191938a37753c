"""Reported values do not depend on the last bits of floating-point results (issue 18).

Round-off differs between BLAS kernels and CPU feature sets; these tests perturb scores and
matrices at that level (seeded) and require the same reported point / frequency band.
"""
import numpy as np
import pytest

from workbench.claims.ties import TIE_DIGITS, rank, round_sig
from workbench.analysis import observer_design as D


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_rank_breaks_ties_by_the_point_not_by_round_off(seed):
    rng = np.random.default_rng(seed)
    pi = np.pi
    # four corners of equal violation (as at q = [+-pi, +-pi]), plus lower-scoring points
    corners = np.array([[pi, pi], [pi, -pi], [-pi, pi], [-pi, -pi]]).T
    X = np.hstack([rng.uniform(-pi, pi, (2, 20)), corners])
    score = np.r_[rng.uniform(0, 0.5, 20), np.full(4, 0.95)]
    seen = set()
    for trial in range(20):
        noisy = score * (1 + rng.uniform(-4, 4, score.size) * np.finfo(float).eps)
        perm = rng.permutation(score.size)
        order = rank(noisy[perm], X[:, perm])
        top = X[:, perm][:, order[:4]]
        seen.add(tuple(top[:, 0]))
        assert sorted(map(tuple, top.T)) == sorted(map(tuple, corners.T)), f"seed {seed}, trial {trial}"
        # lexicographic on the rounded point: [-pi, -pi] first, then [-pi, pi], [pi, -pi], [pi, pi]
        assert [tuple(c) for c in top.T] == sorted(map(tuple, corners.T)), f"seed {seed}, trial {trial}"
    assert seen == {(-pi, -pi)}, f"seed {seed}: {seen}"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rank_ascending_and_masked_scores(seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (3, 30))
    s = rng.uniform(-1, 1, 30)
    s[::7] = np.inf  # masked out (as np.where(finite, mins, np.inf))
    s[3] = np.nan
    order = rank(s, X, descending=False)
    vals = s[order]
    k = int(np.sum(np.isfinite(s)))
    assert np.all(np.diff(vals[:k]) >= 0), f"seed {seed}"
    assert not np.any(np.isfinite(vals[k:])), f"seed {seed}"
    # descending keeps the largest finite first and masked (-inf) last
    s2 = np.where(np.isfinite(s), s, -np.inf)
    assert rank(s2, X)[0] == int(np.argmax(s2)), f"seed {seed}"


def test_round_sig():
    a = np.array([0.1 + 0.2, -0.0, 3.141592653589793, 1e-300, np.inf, np.nan])
    r = round_sig(a)
    assert r[0] == 0.3 and r[1] == 0.0 and np.signbit(r[1]) == False  # noqa: E712
    assert r[2] == float(f"{np.pi:.{TIE_DIGITS}g}") and r[3] == 1e-300 and r[4] == np.inf and np.isnan(r[5])


def _stiff_flat():
    # like the CHGO error dynamics: DC gain 1e-8, poles near -1e8 and -51 (flat to 1e-15 up to ~1e4 rad/s)
    A = np.array([[-51.0, 1.0, 0.0], [0.0, -51.0, 0.0], [0.0, 0.0, -1e8]])
    B = np.array([[0.0], [0.0], [1.0]])
    C = np.eye(3)
    return A, B, C


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hinf_flat_response_has_no_peak_frequency(seed):
    rng = np.random.default_rng(seed)
    A, B, C = _stiff_flat()
    ref = D.hinf_norm(A, B, C)
    assert ref["flat"] and ref["omega_peak"] is None, f"seed {seed}: {ref}"
    assert ref["omega_band"][0] == 0.0 and ref["omega_band"][1] > 1e4, f"seed {seed}: {ref['omega_band']}"
    for trial in range(3):
        Ap = A * (1 + rng.uniform(-1, 1, A.shape) * 1e-14)  # round-off-sized change of the data
        h = D.hinf_norm(Ap, B, C)
        assert h["flat"] and h["omega_peak"] is None, f"seed {seed}, trial {trial}"
        assert h["omega_band"][0] == 0.0, f"seed {seed}, trial {trial}"
        assert abs(h["omega_band"][1] / ref["omega_band"][1] - 1) < 1e-6, f"seed {seed}, trial {trial}"
        assert abs(h["value"] / ref["value"] - 1) < 1e-12, f"seed {seed}, trial {trial}"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hinf_peak_frequency_is_reproducible_under_round_off(seed):
    rng = np.random.default_rng(seed)
    for z, w0 in ((0.05, 3.0), (0.5, 0.7), (0.7, 2.0)):
        A = np.array([[0.0, 1.0], [-w0**2, -2 * z * w0]])
        B = np.array([[0.0], [w0**2]])
        C = np.array([[1.0, 0.0]])
        ref = D.hinf_norm(A, B, C)
        assert not ref["flat"], (seed, z)
        assert abs(ref["omega_peak"] / (w0 * np.sqrt(1 - 2 * z**2)) - 1) < 1e-5, f"seed {seed}, z {z}: {ref}"
        for trial in range(3):
            Ap = A * (1 + rng.uniform(-1, 1, A.shape) * 1e-15)
            h = D.hinf_norm(Ap, B, C)
            assert abs(h["omega_peak"] / ref["omega_peak"] - 1) < 1e-8, f"seed {seed}, z {z}, trial {trial}"
            assert abs(h["omega_band"][0] / ref["omega_band"][0] - 1) < 1e-8, f"seed {seed}, z {z}, trial {trial}"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_canonical_eigvec_of_a_repeated_eigenvalue(seed):
    from workbench.claims.ties import canonical_eigvec

    rng = np.random.default_rng(seed)
    Qr, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    P = Qr @ np.diag([-1.0, -1.0, 2.0, 3.0]) @ Qr.T  # a double eigenvalue -1
    w, U = np.linalg.eigh(P)
    u0 = canonical_eigvec(w, U)
    assert abs(np.linalg.norm(u0) - 1) < 1e-12 and abs(u0 @ P @ u0 + 1) < 1e-12, f"seed {seed}"
    for trial in range(5):
        # another basis of the same eigenspace, signs flipped (what another LAPACK kernel may return)
        R, _ = np.linalg.qr(rng.standard_normal((2, 2)))
        U2 = U.copy()
        U2[:, :2] = U[:, :2] @ R
        U2[:, 2:] *= rng.choice([-1.0, 1.0], 2)
        u = canonical_eigvec(w, U2)
        assert np.max(np.abs(u - u0)) < 1e-12, f"seed {seed}, trial {trial}"


def test_check_compares_printed_numbers_to_their_last_digit():
    from workbench.report.document import _diff, _same_text

    # one unit in the last printed digit: a value at a rounding boundary, the same result
    assert _same_text("26.8 N m, 5.65e-08 rad/s", "26.8 N m, 5.66e-08 rad/s")
    assert _diff({"r": ["x 0.999"]}, {"r": ["x 1.000"]}) is None
    # more than that, another sign, an integer count or other words: a different result
    assert not _same_text("26.8 N m, 5.65e-08 rad/s", "26.8 N m, 6.58e-08 rad/s")
    assert not _same_text("at q = [-3.1416, -3.1416]", "at q = [-3.1416, 3.1416]")
    assert not _same_text("budget exhausted (8153 boxes)", "budget exhausted (8154 boxes)")
    assert not _same_text("holds 1.5", "fails 1.5")
    assert _diff({"r": "a 0.5"}, {"r": "a 0.7"}) is not None
