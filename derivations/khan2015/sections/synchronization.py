"""Section "Synchronization (chapter 6)": the ch6-sync scenario, its figures and animation, and both
resolutions of the algebraic loop of (6.20)."""
from __future__ import annotations

from pathlib import Path

from workbench.report import Figure, Section, Table
from workbench.report.blocks import anchored_paragraph

from .common import RATIO_BAND, THESIS_VALUES, thesis_ratio, thesis_values

__all__ = ["synchronization_section"]


def synchronization_section(quick=False):
    """The ch6-sync scenario: figures, animation, both resolutions of the loop of (6.20)."""
    import tempfile

    from ..sync_sim import run_sync_scenario

    s = Section(
        "synchronization",
        "Synchronization (chapter 6)",
        "Three thesis arms synchronised by the cooperative scheme (6.18)-(6.28) with one TVHGO (6.49)-(6.50) per arm "
        "(scenario derivations/khan2015/scenarios/ch6-sync.toml). The printed law is an algebraic loop through the "
        "arms' accelerations (6.20); the run uses the resolution named in the table and compares it with the other.",
    )
    overrides = {"horizon": 2.0} if quick else {}
    cmd = "workbench simulate --scenario ch6-sync" + (" (report --quick: horizon 2 s)" if quick else "")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        res = run_sync_scenario("ch6-sync", out=out, compare_loops=True, **overrides)
        summ = res.summary
        figures = []
        for f in sorted(out.glob("*.png")):
            figures.append(Figure(f"ch6-sync-{f.name}", f.read_bytes(), f"ch6-sync: {f.stem.replace('_', ' ')}.", cmd))
        gif = out / "animation.gif"
        if gif.is_file():
            figures.insert(0, Figure("ch6-sync-animation.gif", gif.read_bytes(), "ch6-sync: the arms moving together (animated GIF).", cmd, mime="image/gif"))
    tv = thesis_values()["ch6_peak_abs_tau"]
    ref = tv["value"]
    peaks = summ["peak_abs_tau_per_arm"]
    rows, classes = [], {}
    for i, pk in enumerate(peaks):
        r = ref[i] if i < len(ref) else None
        ratio, cls = thesis_ratio(pk, r, "why-ch6-peaks")
        if cls:
            classes[(i, 3)] = cls
        rows.append([f"arm {i + 1}", f"{pk:.1f}", "" if r is None else f"~{r} (Fig. {tv['figure'][i]})", ratio])
    s.blocks.append(Table("sync-peaks", ["arm", "peak |tau| (N m)", "thesis peak |tau| (N m)", "ratio"], rows,
                          f"Peak applied torque per arm, loop resolution '{summ['loop']}', observer form ({summ['observer_form']}); "
                          f"thesis values from {THESIS_VALUES}. Ratios outside {RATIO_BAND[0]}-{RATIO_BAND[1]} are highlighted.",
                          cmd, html_cols=(3,), cell_classes=classes))
    s.blocks.append(anchored_paragraph(
        "why-ch6-peaks",
        "The thesis gives neither the coupling gains K_ij nor the force waveform nor a resolution of the algebraic loop "
        "(6.20); the scenario file states the choices made. The thesis's own peaks (about 200 / 270 / 90 N m for three "
        "identical arms started 0.05 rad apart) are the tops of its figure axes, read by eye.",
        "Why the chapter 6 peak torques differ."))
    lc = summ.get("loop_comparison", {})
    diff = lc.get("difference", {})
    rows = [[k, f"{v['max_abs']:.3e}", f"{v['rms']:.3e}", f"{v['max_abs_ref']:.3g}", v["unit"]] for k, v in diff.items()]
    if rows:
        s.blocks.append(Table("sync-loop-comparison", ["signal", "max |difference|", "rms difference", "max |signal|", "unit"], rows,
                              f"How much the two honest resolutions of the loop (6.20) differ: '{summ['loop']}' vs '{lc.get('other', '')}'.", cmd))
    rows = [
        ["max |q_i - q_j| (rad)", ", ".join(f"{v:.3e}" for v in summ.get("max_abs_sync_error", []))],
        ["max |q_i - q_j| in the last second (rad)", ", ".join(f"{v:.3e}" for v in summ.get("max_abs_sync_error_last_1s", []))],
        ["rms tracking error (rad)", ", ".join(f"{v:.3e}" for v in summ["rms_tracking_error"])],
        ["max loop residual", f"{summ['max_loop_residual']:.2e}"],
        ["loop condition number (t = 0, max sampled)", f"{summ['loop_condition_number']['t0']:.3g}, {summ['loop_condition_number']['max_sampled']:.3g}"],
        ["backend", summ["backend"]],
    ]
    s.blocks.append(Table("sync-summary", ["quantity", "value"], rows, "Synchronization and loop evidence.", cmd))
    s.blocks.append(("heading", "sync-figures", "Chapter 6 figures"))
    s.blocks.extend(figures)
    s.data["ch6-sync"] = summ
    return s

