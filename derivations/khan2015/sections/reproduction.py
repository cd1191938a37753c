"""Section "What reproduces the thesis's figures": the search over what the thesis leaves open
(:mod:`khan2015.reproduction`) and the two readings of (5.5) as printed (:mod:`khan2015.printed_reading`)."""
from __future__ import annotations

from workbench.report import Section, Table

__all__ = ["reproduction_section"]


def reproduction_section(quick=False):
    """The search over the quantities the thesis leaves open (:mod:`.reproduction`, ``workbench sweep``)."""
    from .. import reproduction as rp

    n, refine = (16, 0) if quick else (64, 20)
    res = rp.search(n=n, seed=0, refine=refine, workers=1)
    s = Section(
        "reproduction",
        "What reproduces the thesis's figures",
        f"The quantities the thesis leaves open (the force waveform and amplitude within the figures' axes, what "
        f"'initial error' means for the plant and the observer, gamma_eta, etahat(0), the TVHGO ramp) searched with "
        f"workbench.sweep: {n} seeded draws, the same draw in every case"
        + (", then a Nelder-Mead refinement of every case no draw reproduces" if refine else "")
        + f". A case is reproduced when the peak |tau| is within {100 * rp.TORQUE_TOL:.0f} % of the figure's and the "
        "velocity estimation error within the figure's range.",
    )
    rows = []
    for case, c in res["cases"].items():
        pr, vr, cl = c["peak_tau_range"], c["vel_err_range"], c["closest"]
        ref = c.get("refined")
        close = "-" if cl is None else f"{cl['peak_tau']:.1f} N m, {cl['vel_err']:.3g} rad/s"
        if ref:
            close += f"; refined: {ref['peak_tau']:.1f} N m, {ref['vel_err']:.3g} rad/s"
        rows.append([case, f"{c['target']['peak_tau']:g}", "-" if not pr else f"{pr[0]:.1f} - {pr[1]:.1f}",
                     "-" if not vr else f"{vr[0]:.3g} - {vr[1]:.3g}", c["verdict"], close])
    s.blocks.append(Table("reproduction", ["case", "figure peak |tau| (N m)", "searched peaks (N m)",
                                           "max |qd - qdhat| range (rad/s)", "verdict", "closest run"], rows,
                          "Which choices reproduce which figure (derivations/khan2015/reproduction.py).",
                          f"python derivations/khan2015/reproduction.py (n = {n})"))
    j = res["joint"]
    s.blocks.append(f"One consistent reading (the same draw in every case): draw {j['best_draw']} matches "
                    f"{j['cases_matched']} of {len(res['cases'])} cases ({', '.join(j['cases']) or 'none'}).")
    for k, v in res["not_searched"].items():
        s.blocks.append(f"Not searched: {k}: {v}.")
    s.data["reproduction"] = {k: v for k, v in res.items() if k not in ("wall_s",)}
    _printed_reading_blocks(s, quick)
    return s


def _printed_reading_blocks(s, quick):
    """(5.5) as printed, ``Sr = qdd + Lambda edot``: its two implementable readings per case (:mod:`.printed_reading`)."""
    from .. import printed_reading as pr

    res = pr.printed_reading(simulate=not quick)
    rows = []
    for case, e in res.items():
        est, m = e["estimated"]["loop_jacobian"], e["measured"]
        if m["status"] == "ok":
            meas = (f"{m['peak_tau']:.1f} N m, max |qd - qdhat| {m['vel_err']:.3g} rad/s: "
                    + ("reproduces" if m["reproduces"] else "does not reproduce"))
        else:
            meas = m["status"]
        rows.append([case, f"{pr._reproduction().TARGETS[case]['peak_tau']:g}", f"{est['sv_min_max']:.1e}", meas])
    s.blocks.append(Table("printed_reading", ["case", "figure peak |tau| (N m)",
                                              "estimated qdd (5.29): largest sampled min singular value of the loop Jacobian",
                                              "measured qdd: IDAS run of the DAE"], rows,
                          "(5.5) as printed, Sr = qdd + Lambda edot: with the observer's acceleration estimate the loop "
                          "Jacobian I - d(x2hat_dot)/dz is singular at every sampled state (M0 Sr in (5.6) cancels "
                          "M0^-1 tau in (5.29)): no unique acceleration, nothing to simulate. With the plant's acceleration "
                          "measured, the closed loop is a DAE; IDAS runs it from a consistent acceleration (least squares) "
                          "or the table says none was found (derivations/khan2015/printed_reading.py).",
                          "python derivations/khan2015/printed_reading.py"))
    s.data["printed_reading"] = {c: {"estimated": e["estimated"],
                                     "measured": {k: v for k, v in e["measured"].items() if k != "solver"}}
                                 for c, e in res.items()}

