"""``workbench design``: ``design observer`` (gains with evidence) and ``design rate`` (rate limits).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import click
import numpy as np

from ..errors import WorkbenchError
from ..io.output import atomic_output_dir
from .hinf import PEAK_RTOL
from .numbers import ZERO_REL, format_poles, format_reals, format_small
from .observer_figures import plot_design, plot_peaking
from .observer_gains import METHODS, design_observer
from .observer_linearisation import MODELS, OUTPUTS
from .peaking import peaking_sweep
from .separation import separation_check

__all__ = ["design_group", "design_command", "observer_command", "rate_command", "design_of", "region_of"]


def _peak_words(hn):
    """Where ``||G||_inf`` is attained: ``at w = ...`` or, for a flat response, its band."""
    band = hn.get("omega_band")
    if hn.get("flat") and band:
        return f"(flat: within {PEAK_RTOL:g} of it for w in [{format_small(band[0])}, {band[1]:.4g}] rad/s)"
    return f"at w = {format_small(hn.get('omega_peak'))} rad/s"


def _worded(obj):
    """Copy of a report with every boolean ``verdict`` / ``separation_holds`` as holds/fails."""
    if isinstance(obj, dict):
        return {k: (("holds" if v else "fails") if k in ("verdict", "separation_holds") and isinstance(v, (bool, np.bool_))
                    else _worded(v)) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_worded(v) for v in obj]
    return obj


def _word(b):
    return "holds" if b else "fails"


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, complex):
        return [o.real, o.imag]
    raise TypeError(type(o).__name__)


def _finite_json(o):
    """Replace inf/nan by strings (strict JSON)."""
    if isinstance(o, float) and not math.isfinite(o):
        return "inf" if o > 0 else ("-inf" if o < 0 else "nan")
    if isinstance(o, dict):
        return {k: _finite_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite_json(v) for v in o]
    return o


def _split_list(name, text, conv=float):
    if text is None:
        return None
    try:
        return [conv(s.strip().replace(" ", "")) for s in str(text).split(",") if s.strip()]
    except ValueError:
        raise WorkbenchError(f"--{name} must be a comma-separated list of numbers, got {text!r}") from None


def _parse_matrix(name, text):
    """``2`` -> scalar, ``1,2,3,4`` -> diagonal, ``[[...], ...]`` -> matrix (JSON)."""
    if text is None:
        return None
    t = str(text).strip()
    if t.startswith("["):
        try:
            return np.asarray(json.loads(t), dtype=float)
        except (ValueError, TypeError):
            raise WorkbenchError(f"--{name} must be a number, a comma list (diagonal) or a JSON matrix, got {text!r}") from None
    vals = _split_list(name, t)
    if not vals:
        raise WorkbenchError(f"--{name} is empty")
    return vals[0] if len(vals) == 1 else np.asarray(vals)


@click.group("design")
def design_group():
    """Design gains (observer) and check them with evidence (chapter 4)."""


#: The ``design`` click group as :mod:`workbench.cli` registers it (``COMMANDS["design"]``).
design_command = design_group


@design_command.command("observer")
@click.option("--robot", "robot_src", required=True, help="Robot name or URDF path.")
@click.option("--method", type=click.Choice(METHODS), required=True, help="place | lqe | hgo.")
@click.option("--poles", default=None, help="place: comma-separated error poles (complex as -1+2j); 2n values.")
@click.option("--Q", "Q", default=None, help="lqe: process noise: scalar (x I), comma list (diagonal) or JSON matrix.")
@click.option("--R", "R", default=None, help="lqe: measurement noise: scalar, comma list or JSON matrix.")
@click.option("--alpha", default="2,1", show_default=True, help="hgo: alpha1,alpha2 of (4.41).")
@click.option("--eps", default=0.01, type=float, show_default=True, help="hgo: eps of (4.41), > 0.")
@click.option("--u-max", default=0.0, type=float, show_default=True, help="hgo: saturation abs(tau_i) <= u_max (0: none).")
@click.option("--eps-sweep", default=None, help="hgo: eps values of the H-infinity table [default: 6 in 1e-3..1e-1].")
@click.option("--output", type=click.Choice(OUTPUTS), default="position", show_default=True,
              help="Measured signal: position (y = x1), full (y = (x1, x2), as printed (5.28)-(5.29)), velocity.")
@click.option("--model", type=click.Choice(MODELS), default="linearised", show_default=True,
              help="Error model: the robot linearised at the reference point, or the chain (4.34)-(4.35).")
@click.option("--t-ref", default=0.0, type=float, show_default=True, help="Reference point qr(t_ref), qr = 0.5[sin t, cos t].")
@click.option("--separation/--no-separation", default=True, show_default=True, help="Separation check (4.26)-(4.28).")
@click.option("--peaking", is_flag=True, help="hgo: simulate the closed loop for the eps sweep (peaking).")
@click.option("--peaking-eps", default="0.02,0.01,0.005,0.0025", show_default=True, help="eps values of the peaking runs.")
@click.option("--peaking-u-max", default="0,60", show_default=True, help="u_max values of the peaking runs (0: none).")
@click.option("--horizon", default=0.5, type=float, show_default=True, help="Peaking runs: horizon (s).")
@click.option("--out", "out_dir", default=None, type=click.Path(path_type=Path), help="Write design.json and figures here.")
@click.option("--json", "as_json", is_flag=True, help="Print the full report as JSON.")
def observer_command(robot_src, method, poles, Q, R, alpha, eps, u_max, eps_sweep, output, model, t_ref, separation,
                     peaking, peaking_eps, peaking_u_max, horizon, out_dir, as_json):
    """Design observer gains: pole placement, Kalman/LQE or high-gain, with their evidence."""
    from ..model.robots import load_robot

    robot = load_robot(robot_src)
    d = design_observer(
        robot, method,
        poles=_split_list("poles", poles, complex) if poles is not None else None,
        Q=_parse_matrix("Q", Q), R=_parse_matrix("R", R),
        alpha=_split_list("alpha", alpha), eps=eps, u_max=u_max,
        t_ref=t_ref, output=output, model=model,
        eps_sweep=_split_list("eps-sweep", eps_sweep),
    )
    rep = d.to_dict()
    if separation:
        rep["separation"] = separation_check(robot, d)
    peak = None
    if peaking:
        if method != "hgo":
            raise WorkbenchError("--peaking is for --method hgo (the eps sweep)")
        if not (math.isfinite(horizon) and horizon > 0):
            raise WorkbenchError(f"--horizon must be > 0, got {horizon:g}")
        peak = peaking_sweep(robot_src, _split_list("peaking-eps", peaking_eps), alpha=_split_list("alpha", alpha),
                             u_max_values=_split_list("peaking-u-max", peaking_u_max), horizon=horizon)
        rep["peaking"] = peak
    rep = _finite_json(rep)
    if out_dir is not None:
        with atomic_output_dir(out_dir, command="workbench design observer") as tmp:
            (Path(tmp) / "design.json").write_text(json.dumps(_worded(rep), indent=2, default=_json_default) + "\n")
            plot_design(d, Path(tmp) / "design.png")
            if peak is not None:
                plot_peaking(peak, Path(tmp) / "peaking.png")
    if as_json:
        click.echo(json.dumps(_worded(rep), indent=2, default=_json_default))
    else:
        _echo_summary(d, rep)
    if out_dir is not None and not as_json:
        click.echo(f"wrote {Path(out_dir).resolve()}")


def _echo_summary(d, rep):
    e = click.echo
    lin = d.lin
    e(f"observer design: method {d.method}, robot {lin.robot}, model {lin.model}, output {lin.output}, "
      f"reference point t = {lin.t_ref:g} s (q = {format_reals(lin.q)}, qd = {format_reals(lin.qd)})")
    e(f"(numbers within {ZERO_REL:.1e} of zero, relative to the largest entry of their vector, are round-off and printed as 0)")
    e("L =")
    for row in d.L:
        e("  " + format_reals(row))
    e(f"gains layout: {d.observer or 'none'}" + (f" p = {format_reals(d.p)}" if d.p else "") + f" ({d.layout_note})")
    h = rep["hurwitz"]
    pl = rep.get("design") or {}
    acc = pl.get("pole_accuracy")
    e(f"poles of A - LC: {format_poles([complex(*z) for z in rep['poles']], tol=acc)}"
      + (f" (accurate to +-{acc:.2g}; imaginary parts below that printed as 0)" if acc and acc > 1e-12 else ""))
    if pl.get("verdict"):
        e(f"pole placement: {pl['verdict']} ({pl['evidence']})")
    e(f"Hurwitz: {_word(h['verdict'])} (max Re = {h['max_real_part']:.4g})")
    ly = rep["lyapunov"]
    if ly.get("P") is not None:
        e(f"Lyapunov P: positive definite {ly['positive_definite']}, cond(P) = {ly['condition_number']:.4g}, "
          f"residual {ly['residual']:.2g}")
    hn = rep["hinf"]
    hc = hn.get("hamiltonian_check") or {}
    hv_ = hn["value"]
    e(f"||delta -> e||_inf = {hv_:.6g} {_peak_words(hn)} ({hn['method']}: "
      + ("confirmed" if hc.get("confirmed") else "not confirmed" if hc else "not run") + ")"
      if isinstance(hv_, float) and np.isfinite(hv_) else f"||delta -> e||_inf = {hv_} ({hn['method']})")
    lc = rep.get("layout_check")
    if lc:
        e(f"layout check ({lc['function']}): jacobian residual {lc['residual_rel']:.2g}, passed {lc['passed']}")
    hv = rep.get("hinf_versus_eps")
    if hv:
        e(f"(4.40) vs state space: max residual {hv['eq_4_40_check']['max_residual_rel']:.2g}, verdict {_word(hv['eq_4_40_check']['verdict'])}")
        for r in hv["rows"]:
            e(f"  eps = {r['eps']:.4g}: ||G||_inf chain {r['hinf_chain']:.4g}, linearised {r['hinf_linearised']:.4g}, "
              f"cond(P) chain {r.get('lyapunov_cond_chain', float('nan')):.3g}")
        for tag in ("chain", "linearised"):
            f = hv.get(f"fit_{tag}")
            if f:
                e(f"  fit {tag}: ||G||_inf ~ eps^{-f['k']:.3f} (theory eps^1)")
    sep = rep.get("separation")
    if sep:
        li = sep["linear"]
        e(f"separation (4.26)-(4.28), linearised: verdict {_word(li['verdict'])}, eigenvalue residual {li['eigenvalue_residual_rel']:.2g}, "
          f"det identity residual {li['determinant_identity_residual_rel']:.2g}")
        nl = sep["nonlinear"]
        if "cases" in nl:
            for tag, c in nl["cases"].items():
                e(f"  nonlinear closed loop, {tag}: |de'/dx| = {c['de_dx_block_norm']:.4g}, eigenvalue residual vs union "
                  f"{c['eigenvalue_residual_vs_union_rel']:.3g}, separation {_word(c['separation_holds'])}")
        else:
            e(f"  nonlinear: {nl['note']}")
    pk = rep.get("peaking")
    if pk:
        for r in pk["rows"]:
            e(f"  peaking u_max={r['u_max']:g} eps={r['eps']:g}: peak |x2 - x2hat| {r['peak_velocity_estimation_error']:.4g}, "
              f"peak |tau| {r['peak_tau']:.4g} (commanded {r['peak_tau_commanded']:.4g}, baseline {r['peak_tau_baseline']:.4g})")
        for k, f in pk["fits"].items():
            for key, v in f.items():
                if isinstance(v, dict):
                    e(f"  fit {k} {key}: exponent k = {v['k']:.3f} (theory 1 for the estimation error)")
                else:
                    e(f"  {k} {key}: {v}")


@design_command.command("rate")
@click.option("--design", "design_file", default=None, type=click.Path(path_type=Path), help="A design file (design()).")
@click.option("--scenario", default=None, help="A scenario (name or TOML path).")
@click.option("--rate", default=None, help="A sample rate (Hz): adds the noise gain and a warning per unstable method.")
@click.option("--samples", default=None, type=int, help="Reference samples over the horizon [default: 61].")
@click.option("--substeps", default=1, type=int, show_default=True, help="RK4 steps per period.")
@click.option("--delay", default=0, type=int, show_default=True,
              help="Computation delay in whole samples (the closed-loop limits only).")
@click.option("--limits", "limits_text", default=None,
              help="The step's safety layer: a TOML table body ('torque = 50, gravity = \"robot\"') or a .toml file "
                   "[limits] (workbench.codegen.limits) [default: the design's own].")
@click.option("--region", "region_ref", default=None, metavar="PATH|FILE.py:NAME|design",
              help="The worst case over an identified region: a workbench identify output folder or its "
                   "identification.json (wb.load_region), a Region (or a function returning one) in a Python file, "
                   "or 'design' for the design's own uncertainty region.")
@click.option("--level", type=float, default=0.95, show_default=True,
              help="--region PATH: probability content of the region.")
@click.option("--draws", default=None, type=int, help="--region: robots drawn from the region [default: 16].")
@click.option("--seed", default=0, type=int, show_default=True, help="--region: seed of the draws.")
@click.option("--distribution", type=click.Choice(["normal", "uniform"]), default="normal", show_default=True,
              help="--region: how the region's points are drawn.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON (inf as the string \"inf\").")
def rate_command(design_file, scenario, rate, samples, substeps, delay, limits_text, region_ref, level, draws, seed,
                 distribution, as_json):
    """Largest stable sample period per step method (euler, rk4, zoh), observer and sampled-data loop;
    with --region the worst over robots drawn from an identified region, with the worst draw."""
    from ..codegen.limits import parse_limits_option
    from . import rates
    from .rate_report import format_region_table
    from .rates_region import check_draws

    if rate is not None:
        try:
            rate = float(rate)
        except ValueError:
            raise WorkbenchError(f"--rate must be a number (Hz), got {rate!r}") from None
        rates.check_rate(rate)  # bad input is refused before any work
    if samples is not None and samples < 1:
        raise WorkbenchError(f"--samples must be >= 1, got {samples}")
    if substeps < 1:
        raise WorkbenchError(f"--substeps must be >= 1, got {substeps}")
    if delay < 0:
        raise WorkbenchError(f"--delay must be a whole number of samples >= 0, got {delay}")
    if draws is not None:
        if region_ref is None:
            raise WorkbenchError("--draws is the number of robots drawn from a region: give --region too")
        if draws < 1:
            raise WorkbenchError(f"--draws must be >= 1, got {draws}")
    check_draws(draws)
    limits = parse_limits_option(limits_text)
    design = design_of(design_file, scenario)
    region = region_of(region_ref, design, level) if region_ref is not None else None
    if region is not None:
        res = design.rate_limits(rate, samples=samples, substeps=substeps, delay=delay, limits=limits, over=region,
                                 draws=draws, seed=seed, distribution=distribution)
    else:
        res = design.rate_limits(rate, samples=samples, substeps=substeps, delay=delay, limits=limits)
    if as_json:
        click.echo(json.dumps(rates.json_ready(res), indent=2))
    else:
        click.echo((format_region_table if region is not None else rates.format_table)(design, res))


def region_of(ref, design=None, level=0.95):
    """The identified region of ``--region``: a ``workbench identify`` output folder or its
    ``identification.json`` (:func:`workbench.load_region` at ``level``), ``FILE.py:NAME`` (a Region, or
    a function without arguments returning one) or ``design`` (the design's own ``uncertainty``); checked
    against ``design``'s robot."""
    from pathlib import Path

    from ..ident.draws import check_region_robot

    path = Path(str(ref))
    if ref != "design" and ":" not in path.name and (path.is_dir() or path.suffix == ".json"):
        from ..ident.region_file import load_region

        region = load_region(path, level)
    elif ref == "design":
        if design is None:
            raise WorkbenchError("--region design: no design")
        region = design.uncertainty
        if not (hasattr(region, "covariance") and hasattr(region, "standard")):
            raise WorkbenchError(f"--region design: the design's uncertainty is not an identified region "
                                 f"({type(region).__name__})")
    else:
        from ..io.files import load_object

        region = load_object(ref, what="region")
        if callable(region) and not hasattr(region, "covariance"):
            try:
                region = region()
            except WorkbenchError:
                raise
            except Exception as exc:
                msg = (str(exc).strip().splitlines() or [""])[-1][:200]
                raise WorkbenchError(f"--region {ref}: the function failed: {type(exc).__name__}: {msg}") from None
        if not (hasattr(region, "covariance") and hasattr(region, "standard")):
            raise WorkbenchError(f"--region {ref}: not an identified region (ident.region(level)), got {type(region).__name__}")
    if design is not None:
        check_region_robot(region, design.robot)
    return region


def design_of(design_file=None, scenario=None):
    """The :class:`~workbench.Design` of ``--design FILE`` or ``--scenario NAME`` (exactly one)."""
    if bool(design_file) == bool(scenario):
        raise WorkbenchError("give one of --design FILE or --scenario NAME")
    if design_file:
        from ..loop.designs import load_design

        return load_design(design_file)
    from ..loop import scenarios as scn
    from ..loop.designs import design_from_scenario

    if scn.runner_of(scenario) is not None:
        raise WorkbenchError(f"scenario {scenario}: it has its own runner (not one closed-loop design); "
                             "rate limits are for closed-loop designs")
    return design_from_scenario(scn.validate(scn.load_scenario(scenario)))
