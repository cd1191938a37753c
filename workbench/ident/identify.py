r"""Identification from logs: ``wb.identify(robot, data, validate=None, ...)`` and ``workbench identify``.

The steps, each documented where it is done:

1. the log is read and checked, filtered, differentiated, trimmed and decimated
   (:mod:`workbench.ident.data`);
2. the identification regressor (rigid body plus drive terms, :mod:`workbench.ident.columns`)
   at the kept samples, reduced to the base parameters (pivoted QR on seeded random states);
3. **Coulomb friction at low speed.** A real joint's (and MuJoCo's ``frictionloss``) friction is
   not ``sign(qd)`` near zero speed: it sticks, with any torque up to the friction level. As
   practitioners do, the rows of joint ``k`` at samples with :math:`|\dot q_k| <`
   ``coulomb_threshold`` (:data:`COULOMB_THRESHOLD`), or within the support of the filter's
   impulse response of such a sample (:func:`workbench.ident.data.impulse_support`, 1.8 cutoff
   periods: the low-passed torque smears the stiction that far), are left out of the fit when
   Coulomb friction is identified. (MuJoCo's ``frictionloss`` on a UR5 at 1 kHz was measured to be
   exactly ``frictionloss * sign(qd)`` above 0.1 rad/s and up to twice off below 0.05 rad/s.) The
   *prediction* at low speed uses :math:`F_{c,k} \tanh((\dot q_k + \tau_k \ddot q_k) / v_{s,k})`:
   the friction at the velocity a lead :math:`\tau_k` ahead, smoothed. That is the form of MuJoCo's
   friction constraint: a soft constraint whose force, below saturation, is
   :math:`D (\ddot q + b \dot q) = D b (\dot q + \ddot q / b)` (reference acceleration
   :math:`-b \dot q`, :math:`b = 2 / (d_\max t_c)`: 1/b = 9.5 ms for the default ``solref`` 0.02 s
   and ``solimp`` :math:`d_\max` 0.95), clipped at :math:`\pm F_c`; a real joint's friction lags
   instead (pre-sliding), a negative lead. Lead and smoothing velocity are chosen per joint on the
   training data only (all samples, the slow ones included; a coordinate search on
   :data:`LEAD_GRID` x :data:`SMOOTHING_GRID`, :func:`coulomb_smoothing`); ``v_s = 0`` is ``sign``.
   On the UR5's wrist joint, whose torque is 72 % friction, the held-out NRMSE is 11 % with
   ``sign`` and the true parameters, 3.7-4.4 % with ``tanh(qd / v_s)``, 1.8-2.9 % with the lead
   (20 seeded truths; the leads found: 5-15 ms). The fit itself is unchanged;
4. the data must excite every base parameter: a parameter whose column of the column-scaled
   regressor is (numerically) a combination of the others (:data:`EXCITATION_TOL` on the pivoted
   QR's diagonal) is named in a one-line error, rather than fitted;
5. OLS, WLS and the autocorrelation- and leverage-corrected (HAC, CR3) covariance
   (:mod:`workbench.ident.estimate`), plus a **processing term**: the filter and the stiction
   exclusion leave a small model mismatch whose effect on the estimate is a bias, not noise, and
   no residual-based covariance sees it (on MuJoCo truths it is about half a standard deviation
   per parameter, RMS, and takes the coverage of the 95 % intervals down to 0.88). Its size is
   measured as metrologists do for a systematic effect: the whole fit is repeated at cutoffs
   :data:`SENSITIVITY_CUTOFFS` times the one used (equally defensible choices, each with its own
   window, trimming and decimation), and the mean outer product of the changes in the estimate
   is added to the covariance (:func:`workbench.ident.estimate.processing_covariance`);
6. the physically consistent fit and the identified URDF (:mod:`workbench.ident.consistent`);
7. with ``validate``: the identified model's prediction on the validation log (processed as the
   data, not decimated) against the torque as logged, per joint: ``rmse`` and ``nrmse`` (over
   that joint's logged torque RMS); ``"validation_filtered"`` compares with the logged torque
   filtered alike.
"""
from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import click
import numpy as np

from ..errors import WorkbenchError
from . import data as logs
from .columns import base_set, columns
from .consistent import PRIOR, consistent_fit, identified_urdf
from .estimate import Region, processing_covariance, wls
from .excite import condition_number

__all__ = ["COULOMB_THRESHOLD", "EXCITATION_TOL", "SMOOTHING_GRID", "LEAD_GRID", "SENSITIVITY_CUTOFFS", "Identification", "identify", "identify_command",
           "coulomb_smoothing"]

#: Speed (rad/s or m/s) below which a joint's rows are left out of a fit with Coulomb friction.
COULOMB_THRESHOLD = 0.1
#: Relative size of a pivoted QR diagonal entry of the column-scaled regressor below which a
#: base parameter counts as not excited.
EXCITATION_TOL = 1e-6
#: Cutoffs, as factors of the one used, at which the fit is repeated for the processing term of
#: the covariance (module docstring, step 5).
SENSITIVITY_CUTOFFS = (0.8, 1.25)
#: Candidate smoothing velocities :math:`v_s` of the predicted Coulomb friction, as fractions of
#: ``coulomb_threshold`` (0: ``sign``).
SMOOTHING_GRID = (0.0,) + tuple(np.geomspace(0.01, 0.5, 18))
#: Candidate leads :math:`\tau_\ell` (s) of the predicted Coulomb friction ``tanh((qd + lead qdd) / v_s)``
#: (negative: a lag; module docstring, step 3).
LEAD_GRID = (-0.02, -0.01, -0.005, 0.0, 0.0025, 0.005, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.03, 0.04)


def _clean(c):
    return {k: round(v, 12) for k, v in c.items() if abs(v) > 1e-12}


@dataclass
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    robot_nominal : workbench.Robot
        The robot as its URDF describes it.
    columns, base
        The regressor's columns and base set (:mod:`workbench.ident.columns`).
    fit : workbench.ident.estimate.Fit
        WLS estimate of the base parameters, with its HAC covariance.
    standard : ndarray
        The consistent fit's standard parameters (ten per link, then the drive terms).
    consistent_info : dict
    condition_number : float
        Of the column-scaled base regressor over the rows used.
    validation : dict or None
    processing : dict
    smoothing : ndarray or None
        Per joint, the smoothing velocity :math:`v_s` of the predicted Coulomb friction
        (``tanh(qd / v_s)``; 0: ``sign``), see the module docstring.
    robot_source : str or None
        The robot as given to :func:`identify` (a name or URDF path; None for a ``Robot``),
        recorded in ``identification.json`` for :func:`workbench.ident.region_file.load_region`.
    lead : ndarray or None
        Per joint, the lead (s) of the predicted Coulomb friction: it is taken at
        ``qd + lead qdd`` (module docstring, step 3).
    """

    robot_nominal: object
    columns: object
    base: object
    fit: object
    standard: np.ndarray
    consistent_info: dict
    condition_number: float
    validation: dict = None
    processing: dict = field(default_factory=dict)
    _robot: object = None
    smoothing: np.ndarray = None
    robot_source: object = None
    lead: np.ndarray = None

    @property
    def joints(self):
        return self.robot_nominal.joint_names

    def region(self, level=0.95):
        """The confidence region of the base parameters: :class:`~workbench.ident.estimate.Region`."""
        if not 0 < level < 1:
            raise WorkbenchError(f"region: level must be in (0, 1), got {level!r}")
        return Region(self.fit.beta.copy(), self.fit.cov.copy(), float(level), list(self.base.names),
                      robot=self.robot_nominal, columns=self.columns, base=self.base, standard=self.standard.copy())

    def drive(self, term):
        """Per-joint values of a drive term (``"Ia"``, ``"Fv"``, ``"Fc"``, ``"Fo"``) of the consistent fit, or None."""
        t = self.columns.terms
        if term not in t:
            return None
        nv = self.robot_nominal.nv
        i = 10 * nv + t.index(term) * nv
        return self.standard[i:i + nv].copy()

    def predict(self, q, qd, qdd, lead=None):
        """Torques (N x n) of the identified model (consistent fit, Coulomb ``tanh((qd + lead qdd) / v_s)``)
        at N states (N x n each). ``lead``: per joint (s), default the identified :attr:`lead`; ``lead=0``
        gives :attr:`robot`'s torque (a robot's friction is a function of ``qd`` only, so it has no lead)."""
        q, qd, qdd = (np.atleast_2d(np.asarray(a, float)) for a in (q, qd, qdd))
        lead = self.lead if lead is None else np.broadcast_to(np.asarray(lead, float), (q.shape[1],))
        W = self.columns.numeric(q.T, qd.T, qdd.T, smooth=self.smoothing, lead=lead)
        return (W @ self.standard).reshape(q.shape[0], -1)

    def urdf_text(self):
        return identified_urdf(self.robot_nominal, self.standard, self.columns.terms)

    def drive_table(self):
        """The identified drive terms as a ``drive`` table of :func:`workbench.load_robot`
        (``armature``, ``viscous``, ``coulomb``, ``offset``: those identified; with Coulomb friction,
        ``coulomb_velocity``: the per-joint :attr:`smoothing` the prediction uses, 0 for ``sign``);
        ``identification.json`` holds it as ``"drive"``, so ``load_robot("identified.urdf",
        drive=json["drive"])`` is :attr:`robot` again and its torque is ``predict(..., lead=0)``'s
        (a robot's friction has no lead: :meth:`predict`)."""
        out = {}
        for t, key in (("Ia", "armature"), ("Fv", "viscous"), ("Fc", "coulomb"), ("Fo", "offset")):
            v = self.drive(t)
            if v is not None:
                out[key] = [float(x) if t == "Fo" else max(float(x), 0.0) for x in v]
        if "coulomb" in out and self.smoothing is not None:
            out["coulomb_velocity"] = [float(x) for x in self.smoothing]
        return out

    @property
    def robot(self):
        """The identified robot (a :class:`workbench.Robot` from the identified URDF, in a temporary folder,
        with the identified drive terms, :meth:`drive_table`: armature, viscous and Coulomb friction in
        its model, so that ``wb.Design``, codegen and MuJoCo use them)."""
        if self._robot is None:
            from ..model.robots import load_robot

            folder = Path(tempfile.mkdtemp(prefix="workbench-identified-"))
            path = folder / f"{self.robot_nominal.name}_identified.urdf"
            path.write_text(self.urdf_text())
            self._robot = load_robot(path, gravity=self.robot_nominal.gravity, drive=self.drive_table())
        return self._robot

    def to_json(self, folder=None):
        """The contents of ``identification.json`` (``folder``: where it is written, for the URDF path
        relative to it; :func:`workbench.ident.region_file.region_record` adds what a region needs)."""
        std = self.fit.std
        names = self.columns.names
        base = []
        for i, nm in enumerate(self.base.names):
            v = float(self.fit.beta[i])
            base.append({"name": nm, "combination": _clean(self.base.combination(i, names)), "value": v,
                         "std": float(std[i]), "std_naive": float(self.fit.std_naive[i]),
                         "std_hac": None if self.fit.cov_hac is None else float(self.fit.std_hac[i]),
                         "relative_std": float(std[i] / abs(v)) if v != 0 else None, "value_ols": float(self.fit.ols[i])})

        def lst(a):
            return None if a is None else [float(x) for x in a]

        out = {
            "robot": self.robot_nominal.name,
            "joints": self.joints,
            "base": base,
            "condition_number": self.condition_number,
            "friction": {"viscous": lst(self.drive("Fv")), "coulomb": lst(self.drive("Fc")), "offset": lst(self.drive("Fo")),
                         "coulomb_smoothing_velocity": lst(self.smoothing), "coulomb_lead_s": lst(self.lead)},
            "armature": lst(self.drive("Ia")),
            "drive": self.drive_table(),
            "validation": self.validation["raw"] if self.validation else None,
            "validation_filtered": self.validation["filtered"] if self.validation else None,
            "consistent": bool(self.consistent_info.get("status", "").startswith("optimal")),
            "consistent_fit": self.consistent_info,
            "standard": dict(zip(names, map(float, self.standard))),
            "covariance": {"method": "HAC (Newey-West, Bartlett weights) on the WLS rows, leverage-corrected residuals (CR3)",
                           "bandwidth": self.fit.bandwidth, "rows": self.fit.rows},
            "weights": {"sigma": lst(self.fit.sigma)},
            "processing": self.processing,
        }
        from .region_file import region_record

        for key, val in region_record(self, folder).items():  # the covariance matrix, robot, options, base set
            out[key] = {**out[key], **val} if isinstance(out.get(key), dict) else val
        return out

    def write_report(self, folder, validate=None, data=None):
        """Write ``report.html`` (:func:`workbench.ident.report.write_report`) into an existing ``folder``."""
        from .report import write_report

        return write_report(self, folder, validate=validate, data=data)

    def write(self, folder, *, final=None):
        """Write ``identification.json`` and ``identified.urdf`` into an existing ``folder`` (``final``: the
        folder they end up in, when ``folder`` is a staging folder; the URDF path is recorded relative to it)."""
        folder = Path(folder)
        (folder / "identification.json").write_text(json.dumps(self.to_json(final or folder), indent=2) + "\n")
        (folder / "identified.urdf").write_text(self.urdf_text())


def _excitation_check(Wb, mask, names):
    A = Wb[mask]
    nrm = np.linalg.norm(A, axis=0)
    dead = [names[j] for j in np.nonzero(nrm == 0)[0]]
    if not dead:
        import scipy.linalg

        _, R, P = scipy.linalg.qr(A / nrm, mode="economic", pivoting=True)
        d = np.abs(np.diag(R))
        dead = [names[P[i]] for i in range(len(d)) if d[i] < EXCITATION_TOL * d[0]]
    if dead:
        raise WorkbenchError(f"the data do not excite {len(dead)} base parameter(s): {', '.join(dead[:8])}"
                             f"{' ...' if len(dead) > 8 else ''} (use a richer trajectory, e.g. workbench excite)")
    return condition_number(A)


def coulomb_smoothing(cols, x, prep, threshold, grid=SMOOTHING_GRID, leads=LEAD_GRID):
    """Per joint, the smoothing velocity :math:`v_s` (from ``grid`` times ``threshold``) and the
    lead (s, from ``leads``) whose prediction
    ``Fc_k tanh((qd_k + lead_k qdd_k) / v_s)``, low-pass filtered as the torque was, best fits the
    torque at all of ``prep``'s samples (module docstring, step 3: a coordinate search on the grid,
    ``v_s`` at lead 0 first, then lead and ``v_s`` in turn until neither changes; the other
    parameters at ``x``). Returns ``(v_s, lead)``, two arrays (nv); zeros without Coulomb friction."""
    n = cols.robot.nv
    vs_out, lead_out = np.zeros(n), np.zeros(n)
    if "Fc" not in cols.terms or threshold <= 0:
        return vs_out, lead_out
    N = prep.q.shape[0]
    W = cols.numeric(prep.q.T, prep.qd.T, prep.qdd.T).reshape(N, n, -1)
    i0 = cols.nrigid + cols.terms.index("Fc") * n
    fc = x[i0:i0 + n]
    rest = prep.tau - np.einsum("ijk,k->ij", W, x) + fc * np.sign(prep.qd)
    v = prep.qd_full
    a = prep.qdd_full if prep.qdd_full is not None else np.gradient(v, 1.0 / prep.rate, axis=0)
    vs = np.asarray(grid, float) * threshold
    leads = np.asarray(leads, float)

    def sse(k, L, G):  # the friction columns at the full rate, filtered as the torque was
        u = v[:, k:k + 1] + L * a[:, k:k + 1]
        F = np.where(G > 0, np.tanh(u / np.where(G > 0, G, 1.0)), np.sign(u))
        F = logs.lowpass(F, prep.rate, prep.cutoff)[prep.keep]
        return np.sum((rest[:, k:k + 1] - fc[k] * F) ** 2, axis=0)

    for k in range(n):  # coordinate descent on the grid: v_s at lead 0, then lead and v_s in turn
        seen = {}

        def best(kind, idx):
            if (kind, idx) not in seen:
                if kind == "vs":
                    seen[kind, idx] = int(np.argmin(sse(k, np.full(vs.size, leads[idx]), vs)))
                else:
                    seen[kind, idx] = int(np.argmin(sse(k, leads, np.full(leads.size, vs[idx]))))
            return seen[kind, idx]

        i = int(np.argmin(np.abs(leads)))
        j = best("vs", i)
        for _ in range(leads.size * vs.size):  # the SSE never rises; the cap only guards against ties
            i2 = best("lead", j)
            j2 = best("vs", i2)
            if (i2, j2) == (i, j):
                break
            i, j = i2, j2
        vs_out[k], lead_out[k] = vs[j], leads[i]
    return vs_out, lead_out


def _validation(ident, vl, cutoff, torque):
    p = logs.prepare(vl, cutoff=cutoff, decimate=1, torque=torque, what="validate")
    pred = ident.predict(p.q, p.qd, p.qdd)
    pred_f = logs.lowpass(pred, p.rate, p.cutoff) if pred.shape[0] > 30 else pred

    def stats(ref, pr):
        rmse = np.sqrt(np.mean((pr - ref) ** 2, axis=0))
        rms = np.sqrt(np.mean(ref ** 2, axis=0))
        return {"rmse": rmse.tolist(), "nrmse": (rmse / np.where(rms > 0, rms, 1.0)).tolist()}

    return {"raw": stats(p.tau_raw, pred), "filtered": stats(p.tau, pred_f), "samples": int(p.t.size)}


def _rows(cols, base, lg, cutoff, decimate, torque, threshold, coulomb_window):
    """The processed log, its base-regressor blocks ``W`` (N x n x p), the rows used and the
    Coulomb exclusion window (s)."""
    prep = logs.prepare(lg, cutoff=cutoff, decimate=decimate, torque=torque)
    N, n = prep.q.shape
    W = cols.numeric(prep.q.T, prep.qd.T, prep.qdd.T)[:, base.columns].reshape(N, n, base.rank)
    if coulomb_window is None:
        window = logs.impulse_support(prep.rate, prep.cutoff)
    elif np.isfinite(coulomb_window) and coulomb_window >= 0:
        window = float(coulomb_window) / prep.cutoff
    else:
        raise WorkbenchError(f"coulomb_window must be >= 0, got {coulomb_window!r}")
    mask = np.ones((N, n), bool)
    if "Fc" in cols.terms and threshold > 0:
        mask = ~prep.slow(threshold, window)
    return prep, W, mask, window


def identify(robot, data, validate=None, friction=("viscous", "coulomb"), armature=True, *, cutoff=None,
             decimate=None, coulomb_threshold=COULOMB_THRESHOLD, coulomb_window=None, torque="held", prior=PRIOR):
    """Identify a robot's base and (consistent) standard parameters from a log (module docstring).

    Parameters
    ----------
    robot : workbench.Robot or str
    data : str, path or dict
        The log (:mod:`workbench.ident.data`: CSV ``t, q_<joint>, tau_<joint>``, or arrays).
    validate : str, path or dict, optional
        A held-out log for the validation errors.
    friction : sequence of {"viscous", "coulomb", "offset"} or str
    armature : bool
    cutoff : float, optional
        Low-pass cutoff (Hz), default :data:`workbench.ident.data.CUTOFF`.
    decimate : int, optional
    coulomb_threshold : float
        :data:`COULOMB_THRESHOLD`.
    coulomb_window : float, optional
        Rows within ``coulomb_window / cutoff`` seconds of a slow sample are left out too (the
        filtered torque there still carries the stiction); default: the filter's impulse-response
        support (:func:`workbench.ident.data.impulse_support`).
    torque : {"held", "sampled"}
        How the torque was logged (:func:`workbench.ident.data.prepare`).
    prior : float
        Pull of the consistent fit towards the CAD values (:data:`workbench.ident.consistent.PRIOR`).

    Returns
    -------
    Identification
    """
    from ..model.robots import Robot, load_robot

    source = None if isinstance(robot, Robot) else str(robot)  # recorded in identification.json
    robot = robot if isinstance(robot, Robot) else load_robot(robot)
    cols = columns(robot, friction, armature)
    lg = logs.as_log(robot, data, "data")
    vl = logs.as_log(robot, validate, "validate") if validate is not None else None
    if not (np.isfinite(coulomb_threshold) and coulomb_threshold >= 0):
        raise WorkbenchError(f"coulomb_threshold must be >= 0, got {coulomb_threshold!r}")
    base = base_set(cols)
    prep, W, mask, window = _rows(cols, base, lg, cutoff, decimate, torque, coulomb_threshold, coulomb_window)
    kappa = _excitation_check(W, mask, base.names)
    fit = wls(W, prep.tau, mask)
    variants, skipped = [], []
    for fac in SENSITIVITY_CUTOFFS:  # the same pipeline at neighbouring cutoffs (module docstring, step 5)
        c = fac * prep.cutoff
        try:
            if not c < 0.45 * prep.rate:
                raise WorkbenchError(f"{c:g} Hz is too close to half the sample rate")
            pv, Wv, mv, _ = _rows(cols, base, lg, c, decimate, torque, coulomb_threshold, coulomb_window)
            variants.append(wls(Wv, pv.tau, mv, covariance=False).beta)
        except WorkbenchError as exc:
            skipped.append(f"{c:g} Hz: {exc}")
    fit.cov_processing = processing_covariance(fit.beta, variants)
    fit.cov = fit.cov + fit.cov_processing
    x, info = consistent_fit(cols, base, fit.beta, fit.cov, prior=prior)
    N = prep.q.shape[0]
    processing = {"rate_hz": prep.rate, "cutoff_hz": prep.cutoff, "filter": f"Butterworth order {logs.ORDER}, filtfilt",
                  "derivatives": "central differences of the filtered positions", "trim_samples": prep.trim,
                  "decimate": prep.step, "samples_used": int(N), "rows_used": int(mask.sum()),
                  "coulomb_threshold": float(coulomb_threshold), "coulomb_window_s": float(window),
                  "torque": torque, "drive_terms": list(cols.terms),
                  "sensitivity_cutoffs_hz": [f * prep.cutoff for f in SENSITIVITY_CUTOFFS], "sensitivity_skipped": skipped}
    smoothing, lead = coulomb_smoothing(cols, x, prep, coulomb_threshold)
    ident = Identification(robot, cols, base, fit, x, info, kappa, None, processing, smoothing=smoothing, lead=lead,
                           robot_source=source)
    if vl is not None:
        ident.validation = _validation(ident, vl, prep.cutoff, torque)
    return ident


@click.command("identify")
@click.option("--robot", "robot_name", required=True, help="Robot name or URDF path.")
@click.option("--data", "data", required=True, type=click.Path(), help="Log CSV: t, q_<joint>, tau_<joint>.")
@click.option("--validate", "validate", type=click.Path(), default=None, help="Held-out log CSV for validation.")
@click.option("--out", required=True, type=click.Path(), help="Output folder (identification.json, identified.urdf).")
@click.option("--friction", default="viscous,coulomb", show_default=True, help="Friction terms: viscous,coulomb[,offset].")
@click.option("--armature/--no-armature", default=True, show_default=True, help="Identify the armature.")
@click.option("--cutoff", type=float, default=None, help=f"Low-pass cutoff (Hz) [{logs.CUTOFF:g}].")
@click.option("--torque", type=click.Choice(logs.TORQUE_KINDS), default="held", show_default=True,
              help="held: commanded, held over the next interval; sampled: read at the instants.")
@click.option("--json", "as_json", is_flag=True, help="Print identification.json on stdout.")
@click.option("--report", "report", is_flag=True,
              help="Also write report.html: predictions, residuals, parameters, feasibility of M.")
def identify_command(robot_name, data, validate, out, friction, armature, cutoff, torque, as_json, report):
    """Identify a robot's parameters from logged positions and torques."""
    from ..io.output import output_dir

    kinds = [f.strip() for f in friction.split(",") if f.strip()] if friction.strip().lower() != "none" else []
    ident = identify(robot_name, data, validate, kinds, armature, cutoff=cutoff, torque=torque)
    with output_dir(out, command="workbench identify") as folder:
        ident.write(folder, final=out)
        if report:
            from .report import write_report

            write_report(ident, folder, validate=validate, data=data)
    if as_json:
        click.echo(json.dumps(ident.to_json(out), indent=2))
    else:
        v = ident.validation
        tail = f", validation NRMSE {', '.join(f'{x:.3f}' for x in v['raw']['nrmse'])}" if v else ""
        click.echo(f"{ident.base.rank} base parameters, condition number {ident.condition_number:.1f}, "
                   f"consistent: {ident.to_json()['consistent']}{tail}: {out}")
