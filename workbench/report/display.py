r"""Notebook displays: the HTML (and LaTeX) the workbench's objects show in Jupyter.

Each class keeps a two-line ``_repr_html_`` (and ``_repr_latex_`` where there is a formula)
that calls one function here, so the markup lives in one place:

- :class:`~workbench.model.symbolic.SymbolicModel`: the closed form of ``M(q)`` for
  ``nv <= CLOSED_FORM_MAX_NV`` (SymPy, as MathML and LaTeX), the Functions' sizes and
  operation counts;
- a model Function (``sym.M``, ``sym.h``, ...): inputs, outputs, SX instructions, and its
  closed form when small;
- :class:`~workbench.Design`: robot, horizon, uncertainty; per component its parameters
  (resolved values, bounds) and states;
- :class:`~workbench.claims.Verdict`: verdict, method, certificate summary, counterexample;
- :class:`~workbench.sim.simulation.SimulationResult`: the summary table and one figure (inline PNG);
- :class:`~workbench.sim.sweep.SweepResult`: the table's head, metric statistics of the finished runs;
- :class:`~workbench.sim.worst_case.WorstCase`: the statement, verdict and worst point;
- :class:`~workbench.DiscreteController`: step method, layouts of ``z`` and ``p``; the update
  as a formula.

Everything is computed from the object when it is displayed (the closed form of a model is
kept, for as long as the model lives, after its first display); numbers
are printed with ``%.6g``. The closed form of ``M`` is
:func:`workbench.model.closed_form.to_sympy` simplified entry by entry, e.g. for the
two-joint arm of point masses

.. math:: M_{11} = m_1 l_1^2 + m_2 (l_1^2 + l_2^2 + 2 l_1 l_2 \cos q_2).
"""
from __future__ import annotations

import base64
import html
import io
import weakref

import numpy as np

__all__ = [
    "CLOSED_FORM_MAX_NV", "FUNCTION_CLOSED_FORM_MAX_OPS", "model_html", "model_latex", "function_html",
    "function_latex", "design_html", "verdict_html", "simulation_html", "sweep_html", "worst_case_html",
    "discrete_html", "discrete_latex", "figure_png",
]

#: The model's display shows the closed form of ``M(q)`` up to this many joints.
CLOSED_FORM_MAX_NV = 2
#: A Function's display shows its closed form up to this many SX instructions.
FUNCTION_CLOSED_FORM_MAX_OPS = 400

#: ``{symbolic model: {"M": closed form}}``, an entry living as long as its model.
_CLOSED_FORMS = weakref.WeakKeyDictionary()

_STYLE = ("<style>.wb-display table{border-collapse:collapse;margin:0.3em 0}"
          ".wb-display th,.wb-display td{border:1px solid #bbb;padding:2px 6px;text-align:left;"
          "font-family:monospace;font-size:90%}.wb-display h4{margin:0.4em 0}"
          ".wb-holds{color:#176c2a;font-weight:bold}.wb-fails{color:#a4161a;font-weight:bold}"
          ".wb-inconclusive{color:#8a6100;font-weight:bold}"
          # the brackets of a MathML matrix (workbench.model.closed_form.MATRIX_CLASS), as in the report
          "math mtable.wb-bmatrix{padding:0 .45em;border-left:1.5px solid currentColor;"
          "border-right:1.5px solid currentColor;"
          "background:linear-gradient(currentColor,currentColor) left top/.35em 1.5px no-repeat,"
          "linear-gradient(currentColor,currentColor) left bottom/.35em 1.5px no-repeat,"
          "linear-gradient(currentColor,currentColor) right top/.35em 1.5px no-repeat,"
          "linear-gradient(currentColor,currentColor) right bottom/.35em 1.5px no-repeat}</style>")


def _e(x):
    return html.escape(str(x))


def _num(v):
    """``%.6g`` of a number, a short vector as ``[a, b, ...]``, anything else as text."""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, float, np.integer, np.floating)):
        return f"{float(v):.6g}" if isinstance(v, (float, np.floating)) else str(int(v))
    a = np.asarray(v) if isinstance(v, (list, tuple, np.ndarray)) else None
    if a is not None and a.dtype.kind in "fiu" and a.size <= 12:
        return "[" + ", ".join(f"{float(x):.6g}" for x in a.ravel()) + "]"
    if a is not None and a.dtype.kind in "fiu":
        return f"array {a.shape}, max |.| {float(np.max(np.abs(a))):.6g}"
    return str(v)


def _table(header, rows):
    h = "".join(f"<th>{_e(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def _wrap(title, *parts):
    return f'{_STYLE}<div class="wb-display"><h4>{_e(title)}</h4>' + "".join(parts) + "</div>"


def _sizes(f, k, out=False):
    n, m = (f.size_out(k) if out else f.size_in(k))
    return f"{n}x{m}"


def _signature(f):
    ins = ", ".join(f"{f.name_in(k)}[{_sizes(f, k)}]" for k in range(f.n_in()))
    outs = ", ".join(f"{f.name_out(k)}[{_sizes(f, k, True)}]" for k in range(f.n_out()))
    return f"{f.name()}({ins}) -> {outs}"


def _closed_form(f, out=0):
    from ..model.closed_form import simplify_matrix, to_sympy

    return simplify_matrix(to_sympy(f, out))


# ---------------------------------------------------------------------------
# SymbolicModel and its Functions
def _model_closed_form(sym):
    """Simplified SymPy ``M(q)`` for small arms (None above :data:`CLOSED_FORM_MAX_NV`)."""
    if sym.nv > CLOSED_FORM_MAX_NV:
        return None
    cache = _CLOSED_FORMS.setdefault(sym, {})
    if "M" not in cache:
        cache["M"] = _closed_form(sym.M)
    return cache["M"]


def model_html(sym):
    """HTML of a :class:`~workbench.model.symbolic.SymbolicModel`: header, the closed form of
    ``M(q)`` (MathML) for ``nv <= CLOSED_FORM_MAX_NV``, and the table of its Functions (inputs,
    outputs, SX instructions)."""
    from ..model.closed_form import mathml_of
    FUNCTION_NAMES, DYNAMICS_FUNCTION_NAMES = sym.FUNCTION_NAMES, sym.DYNAMICS_FUNCTION_NAMES

    r = sym.robot
    par = getattr(sym.parameterization, "name", None) or ("URDF values" if sym.parameterization is None else "symbolic")
    head = _table(["robot", "nq", "nv", "bodies", "parameters", "parameter inputs"],
                  [[_e(getattr(r, "name", "?")), sym.nq, sym.nv, sym.nbodies, _e(par),
                    _e(", ".join(sym.parameter_names) or "none")]])
    parts = [head]
    A = _model_closed_form(sym)
    if A is not None:
        parts.append("<p>Closed form (SymPy, simplified):</p>" + mathml_of("M", A))
    else:
        parts.append(f"<p>No closed form shown above {CLOSED_FORM_MAX_NV} joints; sizes and operation counts:</p>")
    rows = [[_e(n), _e(_signature(getattr(sym, n))), int(getattr(sym, n).n_instructions())] for n in FUNCTION_NAMES]
    parts.append(_table(["Function", "signature", "SX instructions"], rows))
    parts.append(f"<p>Built on first use: {_e(', '.join(DYNAMICS_FUNCTION_NAMES))}.</p>")
    return _wrap(f"SymbolicModel of {getattr(r, 'name', '?')}", *parts)


def model_latex(sym):
    """``$M = ...$`` (LaTeX of the closed form) for small arms, None otherwise."""
    from ..model.closed_form import latex_of

    A = _model_closed_form(sym)
    return None if A is None else f"$${latex_of('M', A)}$$"


def _function_closed_form(f):
    if not f.is_a("SXFunction") or f.n_instructions() > FUNCTION_CLOSED_FORM_MAX_OPS:
        return None
    return _closed_form(f, 0)


def function_html(f):
    """HTML of a model Function: signature, sizes, SX instructions, and the closed form of its
    first output when it has at most :data:`FUNCTION_CLOSED_FORM_MAX_OPS` instructions."""
    from ..model.closed_form import mathml_of

    rows = [[_e(f.name_in(k)), "input", _sizes(f, k)] for k in range(f.n_in())]
    rows += [[_e(f.name_out(k)), "output", _sizes(f, k, True)] for k in range(f.n_out())]
    parts = [_table(["name", "", "size"], rows), f"<p>SX instructions: {int(f.n_instructions())}</p>"]
    A = _function_closed_form(f)
    if A is not None:
        parts.append(mathml_of(f.name_out(0), A))
    return _wrap(f"casadi.Function {f.name()}", *parts)


def function_latex(f):
    """LaTeX of the closed form of the Function's first output (None when large)."""
    from ..model.closed_form import latex_of

    A = _function_closed_form(f)
    return None if A is None else f"$${latex_of(f.name_out(0), A)}$$"


# ---------------------------------------------------------------------------
# Design
def _param_value(param, robot, override):
    v = override if override is not None else param.default
    if callable(v):
        v = v(robot)
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel(order="F")
    size = {"n": robot.nv, "nq": robot.nq}.get(param.size, param.size)
    if size is not None and a.size == 1 and int(size) != 1:
        a = np.full(int(size), float(a[0]))
    return a


def design_html(design):
    """HTML of a :class:`~workbench.Design`: robot and settings, then one table per component
    with its parameters (default, then ``design.params``; broadcast to their size) and states."""
    from ..components import ROLES as COMPONENT_ROLES

    r = design.robot
    unc = design.uncertainty
    unc = "0 (nominal plant)" if unc is None else (repr(unc) if hasattr(unc, "covariance") or hasattr(unc, "values") else _num(unc))
    settings = [["robot", _e(r.name)], ["joints (nq, nv)", f"{r.nq}, {r.nv}"], ["horizon", f"{design.horizon:g} s"],
                ["uncertainty (plant.theta)", _e(unc)]]
    for key in ("saturation", "payload", "sampling", "sensor", "actuator"):
        if getattr(design, key) is not None:
            settings.append([key, _e(_num(getattr(design, key)))])
    parts = [_table(["setting", "value"], settings)]
    for role in COMPONENT_ROLES:
        comp = getattr(design, role)
        if comp is None:
            none = "the default sinusoid (workbench.references.sinusoid())" if role == "reference" else "none"
            parts.append(f"<p><b>{role}</b>: {none}</p>")
            continue
        over = dict(design.params.get(role, {}))
        rows = []
        for name, prm in comp.params.items():
            try:
                val = _num(_param_value(prm, r, over.get(name)))
            except (TypeError, ValueError):
                val = "(computed)"
            bounds = "" if prm.lo is None and prm.hi is None else (
                f"{'(-inf' if prm.lo is None else ('(' if prm.strict else '[') + f'{prm.lo:g}'}, "
                f"{'inf)' if prm.hi is None else f'{prm.hi:g}]'}")
            rows.append([_e(name), _e(val), _e(bounds), _e(prm.doc)])
        states = ", ".join(f"{k} = {v if isinstance(v, str) else _num(v) if not callable(v) else '(computed)'}"
                           for k, v in comp.states.items())
        parts.append(f"<p><b>{role}</b>: <code>{_e(comp.name)}</code> {_e(comp.doc)}"
                     + (f"<br>states: <code>{_e(states)}</code>" if states else "") + "</p>")
        if rows:
            parts.append(_table(["parameter", "value", "bounds", "doc"], rows))
    return _wrap(f"Design {design.name}" + (f": {design.title}" if design.title else ""), *parts)


# ---------------------------------------------------------------------------
# claims
def verdict_html(v):
    """HTML of a claim's :class:`~workbench.claims.Verdict`: the verdict (proven or unrefuted),
    the method, the certificate's method and data keys, the counterexample's point, ``lhs``,
    ``rhs`` and its high-precision confirmation, and the evidence."""
    parts = [f'<p>verdict: <span class="wb-{_e(v.verdict)}">{_e(v.label)}</span>; method: <code>{_e(v.method)}</code></p>']
    if v.certificate is not None:
        data = v.certificate.get("data")
        keys = ", ".join(map(str, data)) if isinstance(data, dict) else type(data).__name__
        parts.append(f"<p>certificate: method <code>{_e(v.certificate.get('method'))}</code>, data: {_e(keys)} "
                     "(re-checked by <code>workbench.claims.verify_certificate</code>)</p>")
    c = v.counterexample
    if c is not None:
        rows = [[_e(k), _e(_num(x))] for k, x in c.get("point", {}).items()]
        parts.append("<p>counterexample:</p>" + _table(["variable", "value"], rows))
        extra = [[_e(k), _e(_num(c[k]))] for k in ("lhs", "rhs", "violation", "condition") if k in c]
        hp = c.get("high_precision")
        if isinstance(hp, dict):
            extra += [[_e(f"high_precision.{k}"), _e(_num(x))] for k, x in hp.items() if not isinstance(x, (dict, list))]
        if extra:
            parts.append(_table(["", "value"], extra))
    ev = [[_e(k), _e(_num(x) if not isinstance(x, (dict, list)) else str(x)[:200])] for k, x in v.evidence.items()]
    if ev:
        parts.append("<details><summary>evidence</summary>" + _table(["key", "value"], ev) + "</details>")
    return _wrap("claim verdict", *parts)


def worst_case_html(wc):
    """HTML of a :class:`~workbench.sim.worst_case.WorstCase`: statement, verdict, point, value."""
    rows = [[_e(k), _e(f"[{lo:g}, {hi:g}]"), _e(f"{wc.point[k]:.6g}")] for k, (lo, hi) in wc.box.items()]
    parts = [f"<p>{_e(wc.statement())}</p>",
             f'<p>verdict: <span class="wb-{_e(wc.verdict)}">{_e(wc.verdict)}</span>; {_e(wc.metric)} = '
             f"{wc.value:.6g}" + ("" if wc.bound is None else f" (bound {wc.bound:g})") + "</p>",
             _table(["parameter", "box", "worst point"], rows)]
    return _wrap("worst case", *parts)


# ---------------------------------------------------------------------------
# simulation results
def figure_png(fig):
    """``<img>`` of a Matplotlib figure as an inline base64 PNG (the figure is closed)."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    plt.close(fig)
    return f'<img alt="figure" src="data:image/png;base64,{base64.b64encode(buf.getvalue()).decode("ascii")}"/>'


def _signal(x, name):
    a = np.asarray(x[name], dtype=float)
    return a.reshape(a.shape[0], -1)


def simulation_html(res, figure=True):
    """HTML of a :class:`~workbench.sim.simulation.SimulationResult`: the scalar and short-vector
    entries of ``summary``, and a figure of ``q`` against ``qr`` and of ``tau`` over ``t``."""
    rows = [[_e(k), _e(_num(v))] for k, v in res.summary.items() if not isinstance(v, dict)]
    parts = [f"<p>{len(res.t)} output points, t in [{res.t[0]:g}, {res.t[-1]:g}] s; signals: "
             f"{_e(', '.join(res.x))}</p>", _table(["summary", "value"], rows)]
    if figure and "q" in res.x:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        panels = [k for k in ("q", "tau") if k in res.x]
        fig, axs = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 2.8), squeeze=False)
        for ax, k in zip(axs[0], panels):
            a = _signal(res.x, k)
            for j in range(a.shape[1]):
                line, = ax.plot(res.t, a[:, j], lw=1, label=f"{k}[{j}]")
                if k == "q" and "qr" in res.x:
                    ax.plot(res.t, _signal(res.x, "qr")[:, j], "--", lw=0.8, color=line.get_color())
            ax.set_xlabel("t (s)")
            ax.set_title(f"{k} (dashed: qr)" if k == "q" and "qr" in res.x else k, fontsize=9)
        parts.append(figure_png(fig))
    return _wrap(f"SimulationResult {res.name}", *parts)


def sweep_html(res, head=5):
    """HTML of a :class:`~workbench.sim.sweep.SweepResult`: runs and status counts, the first
    ``head`` rows, and count/mean/std/min/max of each metric over the finished runs."""
    t = res.table
    counts = t["status"].map(lambda s: "ok" if s == "ok" else str(s).split(":")[0]).value_counts()
    ok = t[t["status"] == "ok"]
    stats = ok[list(res.metrics)].astype(float).agg(["count", "mean", "std", "min", "max"]).T
    srows = [[_e(m)] + [_e(f"{stats.loc[m, s]:.6g}") for s in stats.columns] for m in stats.index]
    parts = [f"<p>{len(t)} runs; " + ", ".join(f"{_e(k)}: {int(n)}" for k, n in counts.items())
             + f"; varied: {_e(', '.join(res.varied))}</p>",
             t.head(head).to_html(float_format=lambda x: f"{x:.6g}", border=0),
             "<p>metrics over the finished runs:</p>", _table(["metric", *stats.columns], srows)]
    return _wrap("SweepResult", *parts)


# ---------------------------------------------------------------------------
# DiscreteController
_UPDATE = {
    "euler": r"z_{k+1} = z_k + \Delta t\, f(t_k, z_k, y_k, \tau_k)",
    "rk4": r"z_{k+1} = \mathrm{RK4}^{N}\!\left(f, z_k, \Delta t / N\right),\ y_k, \tau_k \text{ held}",
    "zoh": r"z_{k+1} = e^{\Delta t A} z_k + A^{-1}(e^{\Delta t A} - I)\, b,\ f = A z + b",
}


def discrete_latex(dc):
    """The step's update as LaTeX (``tau_k`` from the controller on the estimates in ``z_k``)."""
    n = "" if dc.substeps == 1 else f" (N = {dc.substeps})"
    return (r"$$\tau_k = \kappa(t_k, \hat q_k, \hat{\dot q}_k, p),\qquad " + _UPDATE.get(dc.method, dc.method)
            + (r"\quad N = " + str(dc.substeps) if n else "") + "$$")


def discrete_html(dc):
    """HTML of a :class:`~workbench.DiscreteController`: method, sizes, the Function's
    signature and the layouts of ``z`` (with ``z0``) and ``p`` (with ``p0``)."""
    def layout(lay, values):
        rows, off = [], 0
        for name, size in lay:
            rows.append([_e(name), off, size, _e(_num(values[off:off + size]))])
            off += size
        return rows

    parts = [f"<p>method <code>{_e(dc.method)}</code>, substeps {dc.substeps}; nq = {dc.nq}, nv = {dc.nv}, "
             f"nz = {dc.nz}, np = {dc.p0.size}; measures qd: {dc.measures_qd}</p>",
             f"<p><code>{_e(_signature(dc.function))}</code></p>",
             "<p>z layout:</p>" + _table(["state", "offset", "size", "z0"], layout(dc.z_layout, dc.z0)),
             "<p>p layout:</p>" + _table(["parameter", "offset", "size", "p0"], layout(dc.p_layout, dc.p0))]
    return _wrap("DiscreteController controller_step", *parts)
