r"""Least squares on the base parameters, and standard deviations that hold up.

With the stacked base regressor ``W`` (rows: one per sample and joint) and torque ``y``:

1. **OLS**: :math:`\hat\beta_0 = \arg\min \lVert W\beta - y\rVert^2`;
2. **WLS**: every joint's rows are divided by that joint's residual standard deviation
   :math:`\hat\sigma_j` of the OLS fit (joints have different noise and units), and the
   weighted problem is solved again (Gautier & Poignet 2001);
3. **covariance**. The textbook :math:`\hat\sigma^2 (W^T W)^{-1}` assumes independent residuals.
   Filtered, decimated data and model mismatch (friction that is not ``sign(qd)``, unmodelled
   flexibility) make neighbouring residuals correlated, and those intervals too narrow (the
   naive 95 % intervals cover the truth for about 75 % of the parameters). The covariance used
   instead is the heteroskedasticity- and autocorrelation-consistent (HAC, Newey & West 1987)
   sandwich

   .. math::

       \Sigma = (W^T W)^{-1} \Big(\sum_{|l| \le L} w_l \sum_i g_i g_{i+l}^T\Big) (W^T W)^{-1},
       \qquad g_i = \sum_{j} w_{ij} e_{ij},\qquad w_l = 1 - \frac{|l|}{L + 1},

   over the weighted rows, with ``g_i`` the score of sample ``i`` (its rows' regressor times their
   residuals) and the Bartlett weights ``w_l``. The bandwidth ``L`` is the larger of Newey and
   West's rule :math:`\lfloor 4 (N/100)^{2/9} \rfloor` and twice the lag at which the residuals'
   autocorrelation (mean over joints) first falls below :data:`ACF_CUTOFF`; the result is
   scaled by :math:`N/(N - p)` (small-sample correction). Both covariances are reported
   (``"std"``: HAC, ``"std_naive"``: the textbook one).

:class:`Region` is the confidence ellipsoid
:math:`(\beta - c)^T \Sigma^{-1} (\beta - c) \le \chi^2_p(\text{level})`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import WorkbenchError

__all__ = ["ACF_CUTOFF", "Fit", "wls", "hac_covariance", "leverage_adjusted", "jackknife_covariance", "processing_covariance", "Region"]

#: Autocorrelation below which residuals count as uncorrelated (bandwidth choice).
ACF_CUTOFF = 0.1


@dataclass
class Fit:
    """A weighted least-squares fit.

    Attributes
    ----------
    beta : ndarray (p)
    cov : ndarray (p x p)
        Leverage-corrected (CR3) HAC covariance (module docstring); :func:`workbench.ident.identify`
        adds :attr:`cov_processing` to it.
    cov_naive : ndarray (p x p)
    sigma : ndarray (n)
        Per-joint residual standard deviation of the OLS fit (the weights).
    ols : ndarray (p)
    bandwidth : int
    rows : int
    """

    beta: np.ndarray
    cov: np.ndarray
    cov_naive: np.ndarray
    sigma: np.ndarray
    ols: np.ndarray
    bandwidth: int
    rows: int
    cov_jackknife: np.ndarray = None
    cov_hac: np.ndarray = None
    cov_processing: np.ndarray = None

    @property
    def std_hac(self):
        """Std of the HAC covariance without the leverage correction (None if not kept)."""
        return None if self.cov_hac is None else np.sqrt(np.diag(self.cov_hac))

    @property
    def std(self):
        return np.sqrt(np.diag(self.cov))

    @property
    def std_naive(self):
        return np.sqrt(np.diag(self.cov_naive))


def _autocorrelation_lag(E, cutoff=ACF_CUTOFF, max_lag=None):
    """First lag where the mean (over columns) autocorrelation of ``E`` (N x n) falls below ``cutoff``."""
    N = E.shape[0]
    max_lag = max_lag or max(1, N // 4)
    E = E - E.mean(axis=0)
    var = np.sum(E * E, axis=0)
    var[var == 0] = 1.0
    for lag in range(1, max_lag):
        r = np.mean(np.sum(E[lag:] * E[:-lag], axis=0) / var)
        if r < cutoff:
            return lag
    return max_lag


def hac_covariance(Wt, Et, bandwidth):
    """HAC sandwich covariance from per-sample blocks: ``Wt`` (N x n x p) weighted rows, ``Et`` (N x n) residuals."""
    N, _, p = Wt.shape
    A = Wt.reshape(-1, p)
    Winv = np.linalg.pinv(A.T @ A)
    g = np.einsum("ijk,ij->ik", Wt, Et)  # N x p scores
    S = g.T @ g
    for lag in range(1, bandwidth + 1):
        G = g[lag:].T @ g[:-lag]
        S += (1 - lag / (bandwidth + 1)) * (G + G.T)
    return Winv @ S @ Winv * N / max(N - p, 1)


def leverage_adjusted(Wt, Et):
    """Residuals with every sample's block divided by its leverage: :math:`(I - H_{ii})^{-1} e_i` (CR3).

    ``Wt`` (N x n x p) weighted rows (zero rows for left-out entries), ``Et`` (N x n) residuals.
    """
    p = Wt.shape[2]
    A = Wt.reshape(-1, p)
    F = np.linalg.pinv(A.T @ A)
    H = (Wt @ F) @ Wt.transpose(0, 2, 1)  # N x n x n diagonal blocks of the hat matrix
    n = Wt.shape[1]
    A = np.eye(n)[None] - H
    # a sample whose residual the fit explains entirely (leverage ~1) would blow up: cap at 20x
    w, V = np.linalg.eigh(0.5 * (A + A.transpose(0, 2, 1)))
    w = np.maximum(w, 0.05)
    return np.einsum("iab,ib,icb,ic->ia", V, 1.0 / w, V, Et)


def jackknife_covariance(Wt, yt, mask, blocks):
    """Delete-a-block jackknife covariance of the weighted LS estimate over ``blocks`` contiguous blocks of samples."""
    N = Wt.shape[0]
    edges = np.linspace(0, N, blocks + 1).astype(int)
    est = []
    for b in range(blocks):
        keep = mask.copy()
        keep[edges[b]:edges[b + 1]] = False
        est.append(np.linalg.lstsq(Wt[keep], yt[keep], rcond=None)[0])
    est = np.asarray(est)
    d = est - est.mean(axis=0)
    return (blocks - 1) / blocks * d.T @ d


def processing_covariance(beta, variants):
    r"""Covariance of a systematic effect from the same fit under other, equally defensible settings:
    :math:`\frac1m \sum_v (\beta_v - \beta)(\beta_v - \beta)^T` over the ``m`` estimates
    ``variants`` (zeros if there are none). The changes also hold some noise, so it errs wide."""
    beta = np.asarray(beta, float)
    if not len(variants):
        return np.zeros((beta.size, beta.size))
    d = np.asarray(variants, float) - beta
    return d.T @ d / len(variants)


def wls(W, y, mask=None, blocks=None, covariance=True):
    """OLS, then WLS with per-joint weights and its leverage-corrected HAC covariance (module docstring).

    Parameters
    ----------
    W : ndarray, shape (N, n, p)
        Base regressor per sample and joint.
    y : ndarray, shape (N, n)
    mask : ndarray of bool, shape (N, n), optional
        Rows to use (others are left out, e.g. samples too slow for the Coulomb model).
    covariance : bool
        Without it only the estimates are computed (the covariances are None).
    blocks : int, optional
        Also compute a delete-a-block jackknife covariance over this many blocks
        (:attr:`Fit.cov_jackknife`; a cross-check of the HAC one, about 10 % wider on MuJoCo data).
    """
    N, n, p = W.shape
    mask = np.ones((N, n), bool) if mask is None else mask
    A, b = W[mask], y[mask]
    if A.shape[0] <= p:
        raise WorkbenchError(f"identification: {A.shape[0]} usable rows for {p} base parameters")
    ols = np.linalg.lstsq(A, b, rcond=None)[0]
    E = np.where(mask, y - W @ ols, 0.0)
    cnt = mask.sum(axis=0)
    sigma = np.sqrt(np.sum(E ** 2, axis=0) / np.maximum(cnt - p / n, 1))
    sigma[sigma == 0] = 1.0
    Wt = np.where(mask[:, :, None], W / sigma[None, :, None], 0.0)
    yt = np.where(mask, y / sigma[None, :], 0.0)
    beta = np.linalg.lstsq(Wt[mask], yt[mask], rcond=None)[0]
    if not covariance:
        return Fit(beta, None, None, sigma, ols, 0, int(mask.sum()))
    Et = np.where(mask, yt - Wt @ beta, 0.0)
    dof = max(int(mask.sum()) - p, 1)
    s2 = float(np.sum(Et ** 2)) / dof
    Wf = Wt.reshape(-1, p)
    F = Wf.T @ Wf
    cov_naive = s2 * np.linalg.pinv(F)
    nw = int(np.floor(4 * (N / 100.0) ** (2.0 / 9.0)))
    L = max(nw, 2 * _autocorrelation_lag(Et))
    L = min(L, N // 2)
    cov_hac = hac_covariance(Wt, Et, L)
    cov = hac_covariance(Wt, leverage_adjusted(Wt, Et), L)
    fit = Fit(beta, cov, cov_naive, sigma, ols, int(L), int(mask.sum()), cov_hac=cov_hac)
    if blocks:
        fit.cov_jackknife = jackknife_covariance(Wt, yt, mask, blocks)
    return fit


@dataclass(repr=False)
class Region:
    """A confidence region: the ellipsoid ``(x - centre)^T covariance^{-1} (x - centre) <= radius2``.

    Attributes
    ----------
    centre : ndarray
    covariance : ndarray
        Symmetric positive semidefinite (checked: a one-line error otherwise).
    level : float
        Probability content, in (0, 1).
    names : list of str
    robot : workbench.Robot, optional
        The identified robot (nominal URDF); with ``columns``, ``base`` and ``standard`` (set by
        :meth:`workbench.ident.identify.Identification.region`) the region's points can be turned
        into robots (:mod:`workbench.ident.draws`) and used as a design's ``uncertainty``.
    columns, base : optional
        The identification's :class:`~workbench.ident.columns.Columns` and
        :class:`~workbench.ident.columns.BaseSet`.
    standard : ndarray, optional
        The consistent fit's standard parameters (the robot the region's draws start from).
    """

    centre: np.ndarray
    covariance: np.ndarray
    level: float
    names: list
    robot: object = None
    columns: object = None
    base: object = None
    standard: np.ndarray = None

    def __post_init__(self):
        self.centre = np.asarray(self.centre, float).ravel()
        self.covariance = np.asarray(self.covariance, float)
        p = self.centre.size
        if isinstance(self.level, bool) or not (np.isfinite(float(self.level)) and 0 < float(self.level) < 1):
            raise WorkbenchError(f"region: level must be in (0, 1), got {self.level!r}")
        self.level = float(self.level)
        if self.covariance.shape != (p, p):
            raise WorkbenchError(f"region: covariance must be {p} x {p}, got {self.covariance.shape}")
        if not (np.all(np.isfinite(self.covariance)) and np.all(np.isfinite(self.centre))):
            raise WorkbenchError("region: centre and covariance must be finite")
        scale = max(float(np.max(np.abs(self.covariance))), np.finfo(float).tiny)
        if np.max(np.abs(self.covariance - self.covariance.T)) > 1e-10 * scale:
            raise WorkbenchError("region: the covariance is not symmetric")
        w = np.linalg.eigvalsh(0.5 * (self.covariance + self.covariance.T))
        if w[0] < -1e-10 * max(w[-1], 0.0) or w[-1] <= 0:
            raise WorkbenchError(f"region: the covariance is not positive semidefinite (smallest eigenvalue {w[0]:.3g})")
        if len(self.names) != p:
            raise WorkbenchError(f"region: {len(self.names)} names for {p} parameters")

    def cached(self, key, build):
        """The value cached under ``key`` on this region, built by ``build()`` on first use (e.g. its
        :class:`workbench.ident.draws.RobotMap`)."""
        cache = self.__dict__.setdefault("_cache", {})
        if key not in cache:
            cache[key] = build()
        return cache[key]

    def __repr__(self):
        who = f" of robot '{self.robot.name}'" if self.robot is not None else ""
        import zlib

        digest = zlib.crc32(self.centre.tobytes() + self.covariance.tobytes()) & 0xFFFFFFFF
        return f"Region({len(self.centre)} base parameters{who}, level {self.level:g}, crc32 {digest:08x})"

    @property
    def radius2(self):
        """:math:`\\chi^2_p` quantile at :attr:`level`."""
        from scipy.stats import chi2

        return float(chi2.ppf(self.level, len(self.centre)))

    def factor(self):
        """``L`` with ``L L^T = covariance`` (symmetric square root; a singular covariance keeps its zero directions)."""
        w, V = np.linalg.eigh(0.5 * (self.covariance + self.covariance.T))
        return (V * np.sqrt(np.maximum(w, 0.0))) @ V.T

    def mahalanobis2(self, x):
        """``(x - centre)^T covariance^+ (x - centre)`` (pseudo-inverse for a singular covariance)."""
        d = np.asarray(x, float) - self.centre
        return float(d @ np.linalg.lstsq(self.covariance, d, rcond=None)[0])

    def contains(self, x):
        """Whether ``x`` lies in the ellipsoid."""
        return bool(self.mahalanobis2(x) <= self.radius2)

    def support(self, c):
        """The exact maximum of ``c^T x`` over the ellipsoid: ``c^T centre + sqrt(radius2 c^T covariance c)``."""
        c = np.asarray(c, float)
        return float(c @ self.centre + np.sqrt(self.radius2 * max(float(c @ self.covariance @ c), 0.0)))

    def dynamics(self):
        """The identified model in the base parameters (:class:`workbench.ident.region_model.RegionDynamics`)."""
        from .region_model import RegionDynamics

        return RegionDynamics(self)

    def bounding_box(self):
        """``(lo, hi)``: the smallest box containing the ellipsoid (``centre -+ sqrt(radius2 Sigma_ii)``)."""
        h = np.sqrt(self.radius2 * np.maximum(np.diag(self.covariance), 0.0))
        return self.centre - h, self.centre + h

    def intervals(self):
        """Per-parameter intervals ``(lo, hi)`` at :attr:`level` (each alone, normal quantile)."""
        from scipy.stats import norm

        z = float(norm.ppf(0.5 + self.level / 2))
        s = np.sqrt(np.diag(self.covariance))
        return np.column_stack([self.centre - z * s, self.centre + z * s])
