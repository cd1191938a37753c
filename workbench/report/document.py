"""``workbench report``: offline derivation-and-verification reports.

``workbench report [--study NAME]`` builds a study's report: the study folder
``derivations/<NAME>/`` holds ``report_sections.py`` with ``SECTION_NAMES``, ``ORDER``,
``META`` (title, subtitle), ``PROGRESS_SECTIONS`` and one ``<name>_section(quick=...)`` per
section (the default study is ``[tool.workbench] study`` of the project's ``pyproject.toml``).
``workbench report --design FILE`` builds the same kind of report for a design file
(:mod:`workbench.report.design`).

The report is built from computations run now, never from stored verdicts:
each section calls the workbench's own APIs (derive, the claims engine, the
observer analysis, code generation, the scenarios, the benchmarks' result
files) and renders what they return. It writes

* ``index.html`` -- self-contained and offline: figures embedded as PNG data
  URIs, mathematics as MathML, no external links, fonts or scripts;
* ``README.md`` -- the same content for a code host, figures as files;
* ``data/`` -- the JSON/CSV behind every table and figure, and ``figures/``.

Every table and figure names the command and scenario that produced it.
"""
from __future__ import annotations

import json
import re
import time
from pathlib import Path


from ..errors import WorkbenchError
from ..io.output import atomic_output_dir, check_output_dir
from ..io.files import default_study
from .render import Figure, Section, Table, render_html, render_markdown, strip_tags

__all__ = ["build_report", "write_report", "compare_reports", "render_html", "render_markdown", "Section", "Figure", "Table", "default_study", "study_module"]

def study_module(study):
    """The ``report_sections`` module of ``derivations/<study>/``."""
    from ..io.files import load_module, project_root

    path = project_root() / "derivations" / str(study) / "report_sections.py"
    if not path.is_file():
        known = sorted(p.parent.name for p in (project_root() / "derivations").glob("*/report_sections.py"))
        raise WorkbenchError(f"unknown study {study!r} (no derivations/{study}/report_sections.py); known: {', '.join(known) or '(none)'}")
    return load_module(path, what="study report")




#: Keys of machine-dependent values (wall-clock times); kept out of the committed data/*.json
#: and written to ``timings.json`` (not committed: see .gitignore).
_MACHINE_KEY = re.compile(r"(^|_)wall($|_)|^t_wall|build_time|^seconds$|_seconds$")
_MACHINE_TREE = re.compile(r"^timings?(_s)?$")
#: Significant digits kept in data/*.json (round-off below that is not part of the result).
DIGITS = 10
#: Tolerances of ``workbench report --check``: values within them are the same result.
CHECK_RTOL, CHECK_ATOL = 1e-6, 1e-9


def _sections(quick, progress, rs, times=None):
    """Build the study's sections; ``times`` (a dict) receives each section's wall time, s."""
    built = {}
    for name in rs.SECTION_NAMES:
        build = getattr(rs, f"{name}_section")
        t0 = time.perf_counter()
        progress(name, "start", 0.0)
        kwargs = {"progress": (lambda frac, label, _n=name: progress(_n, label, frac))} if name in rs.PROGRESS_SECTIONS else {}
        built[name] = build(quick=quick, **kwargs)
        dt = time.perf_counter() - t0
        if times is not None:
            times[name] = dt
        progress(name, "done", dt)
    return [built[n] for n in rs.ORDER]


def _is_num(x):
    import math

    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _array_scale(obj):
    """The largest magnitude of a numeric vector (list of numbers) or matrix (list of such rows), else 0."""
    if len(obj) < 2:
        return 0.0
    if all(_is_num(x) for x in obj):
        return max(abs(float(x)) for x in obj)
    if all(isinstance(r, (list, tuple)) and r and all(_is_num(x) for x in r) for r in obj):
        return max(abs(float(x)) for r in obj for x in r)
    return 0.0


def _below_scale(v, scale):
    """``v`` (an entry of an array whose largest magnitude is ``scale``) to DIGITS digits of ``scale``:
    an absolute quantum ``10^(floor(log10 scale) - DIGITS + 1)``, so an entry far smaller than the
    largest (round-off of the others: 1e-20 in a matrix of 1) is 0, not its noise."""
    import math

    if isinstance(v, (list, tuple)):
        return [_below_scale(x, scale) for x in v]
    if isinstance(v, float) and math.isfinite(v):
        q = 10.0 ** (math.floor(math.log10(scale)) - DIGITS + 1)
        r = round(v / q) * q
        return float(f"{r:.{DIGITS}g}") if r != 0 else 0.0
    return v


_BALL = re.compile(r"^\[([-+0-9.eE]+) \+/- ([0-9.eE+-]+)\]$")


def _residual_bound(v):
    """A residual (a round-off measure: its digits are noise) as its power-of-ten upper bound."""
    import math

    if not (isinstance(v, float) and math.isfinite(v)) or v == 0.0:
        return v
    return math.copysign(10.0 ** math.ceil(math.log10(abs(v)) - 1e-12), v)


def _ball_text(v):
    """An arb ball ``[mid +/- rad]`` with ``mid`` to DIGITS digits and ``rad`` up to one digit."""
    import math

    m = _BALL.match(v)
    if not m:
        return v
    mid, rad = float(m.group(1)), float(m.group(2))
    if rad > 0:
        rad = 10.0 ** math.ceil(math.log10(rad) - 1e-12)
    return f"[{mid:.{DIGITS}g} +/- {rad:.0e}]"


def _split_machine(obj, path="", out=None):
    """(deterministic copy of ``obj``, {path: machine-dependent value}).

    What another CPU or BLAS kernel changes is not written: floats to DIGITS significant digits;
    a vector or matrix to DIGITS digits of its largest entry (an entry far below it is 0, not
    round-off); a ``*residual*`` value as its power-of-ten upper bound; an arb ball
    ``[mid +/- rad]`` with ``mid`` to DIGITS digits and ``rad`` rounded up to a power of ten;
    wall times (``*_seconds``, ``wall``, ``timings``) go to ``timings.json``.
    """
    import math

    out = {} if out is None else out
    if isinstance(obj, dict):
        keep = {}
        for k, v in obj.items():
            if isinstance(k, str) and _MACHINE_KEY.search(k) and isinstance(v, (int, float)) and not isinstance(v, bool):
                out[f"{path}/{k}"] = v
                continue
            if isinstance(k, str) and _MACHINE_TREE.match(k) and isinstance(v, dict):  # e.g. derive's "timings_s"
                out[f"{path}/{k}"] = v
                continue
            if isinstance(k, str) and "residual" in k and isinstance(v, float):
                keep[k] = _residual_bound(v)
                continue
            keep[k] = _split_machine(v, f"{path}/{k}", out)[0]
        return keep, out
    if isinstance(obj, str) and obj.startswith("[") and " +/- " in obj:
        return _ball_text(obj), out
    if isinstance(obj, (list, tuple)):
        scale = _array_scale(obj)
        if scale:  # a vector or matrix: an entry below 10^-DIGITS of its largest is round-off of the others
            obj = [_below_scale(v, scale) for v in obj]
        return [_split_machine(v, f"{path}/{i}", out)[0] for i, v in enumerate(obj)], out
    if isinstance(obj, float) and math.isfinite(obj) and obj != 0.0:
        return float(f"{obj:.{DIGITS}g}"), out
    return obj, out


def _plain_json(obj):
    return json.loads(json.dumps(obj, default=_jsonable))


def build_report(out=None, *, study=None, quick=False, progress=None):
    """Build a study's report into ``out`` (default ``reports/<study>``, atomically); return the path.

    Every committed file is deterministic: wall-clock times go to ``timings.json``
    (ignored by git), data are rounded to ``DIGITS`` significant digits, no machine path.
    """
    study = study or default_study()
    if not study:
        raise WorkbenchError("no study given and no [tool.workbench] study in pyproject.toml")
    started = time.perf_counter()
    rs = study_module(study)
    progress = progress or (lambda name, label, x: None)
    target = Path("reports") / study if out is None else out
    check_output_dir(target)  # refuse before the work, not after
    times = {}
    sections = _sections(quick, progress, rs, times)
    cmd = "workbench report" + (" --quick" if quick else "")
    meta = dict(rs.META, command=cmd)
    return write_report(target, sections, meta, section_seconds=times, started=started)


def write_report(out, sections, meta, *, section_seconds=None, started=None):
    """Write ``sections`` as ``index.html``, ``README.md``, ``data/`` and ``figures/`` into ``out`` (atomically).

    ``timings.json`` (machine-dependent, not committed) records the wall time of each section
    (``section_seconds``: {name: s}, measured by the caller while building them), of writing the
    folder, and ``total_seconds``: from ``started`` (a ``time.perf_counter()`` reading taken when
    the build began) to the end of writing; without ``started``, the sections' sum plus the writing.
    """
    from .. import __version__

    t0 = time.perf_counter()
    section_seconds = {k: round(float(v), 3) for k, v in (section_seconds or {}).items()}
    meta = dict(meta)
    meta.setdefault("version", __version__)
    meta.setdefault("subtitle", "")
    cmd = meta.get("command", "workbench report")
    timings = {"command": cmd, "total_seconds": None, "sections": section_seconds, "write_seconds": None, "values": {}}
    out = Path(out)
    with atomic_output_dir(out, command=cmd) as tmp:
        try:
            (tmp / "figures").mkdir()
            (tmp / "data").mkdir()
            for s in sections:
                for name, d in s.data.items():
                    if name.startswith("bench-"):  # copies of bench/results (recorded, committed there)
                        clean = _plain_json(d)
                    else:
                        clean, machine = _split_machine(_plain_json(d))
                        timings["values"].update({f"{name}{k}": v for k, v in machine.items()})
                    (tmp / "data" / f"{name}.json").write_text(json.dumps(clean, indent=2) + "\n")
                for rel, text in s.files.items():
                    rp = Path(rel)
                    if rp.is_absolute() or ".." in rp.parts or rp.parts[0] in ("data", "figures"):
                        raise WorkbenchError(f"report section {s.id}: file {rel!r} must be a new relative path in the folder")
                    (tmp / rp).parent.mkdir(parents=True, exist_ok=True)
                    (tmp / rp).write_text(text)
                for b in s.blocks:
                    if isinstance(b, Figure):
                        (tmp / "figures" / b.name).write_bytes(b.png)
                    elif isinstance(b, Table):
                        rows = [[strip_tags(c) if i in b.html_cols and not str(c).lstrip().startswith("<math") else c
                                 for i, c in enumerate(r)] for r in b.rows]
                        d = {"caption": b.caption, "source": b.source, "header": b.header, "rows": rows}
                        (tmp / "data" / f"{b.name}.json").write_text(json.dumps(d, indent=2, default=_jsonable) + "\n")
            (tmp / "index.html").write_text(render_html(sections, meta))
            (tmp / "README.md").write_text(render_markdown(sections, meta))
            t1 = time.perf_counter()
            timings["write_seconds"] = float(f"{t1 - t0:.4g}")  # significant digits: a fast write is not 0
            total = t1 - started if started is not None else sum(section_seconds.values()) + (t1 - t0)
            timings["total_seconds"] = float(f"{total:.4g}")
            (tmp / "timings.json").write_text(json.dumps(timings, indent=2) + "\n")
        except OSError as exc:
            raise WorkbenchError(f"cannot write report folder {out}: {exc.strerror or exc}") from None
    return out


def _jsonable(x):
    import numpy as np

    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return str(x)


def _diff(a, b, path=""):
    """First difference between two JSON values beyond the check tolerances (None if the same)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return f"{path or '/'}: keys differ ({sorted(set(a) ^ set(b))[:5]})"
        for k in a:
            d = _diff(a[k], b[k], f"{path}/{k}")
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} vs {len(b)} entries"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _diff(x, y, f"{path}/{i}")
            if d:
                return d
        return None
    num = (int, float)
    if isinstance(a, num) and isinstance(b, num) and not isinstance(a, bool) and not isinstance(b, bool):
        if a == b or abs(a - b) <= CHECK_ATOL + CHECK_RTOL * max(abs(a), abs(b)):
            return None
        return f"{path}: {a!r} vs {b!r}"
    if isinstance(a, str) and isinstance(b, str) and _same_text(a, b):
        return None
    return None if a == b else f"{path}: {str(a)[:60]!r} vs {str(b)[:60]!r}"


_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _last_place(s):
    """The value of one unit in the last printed digit of the number ``s`` (``None``: an integer)."""
    m = re.fullmatch(r"[-+]?(\d*)(?:\.(\d*))?(?:[eE]([-+]?\d+))?", s)
    if not m or (m.group(2) is None and m.group(3) is None):
        return None
    return 10.0 ** (int(m.group(3) or 0) - len(m.group(2) or ""))


def _same_text(a, b):
    """Texts equal but for numbers printed at a fixed precision that differ by one unit in their
    last digit (a value within round-off of a rounding boundary); integers must be equal."""
    if _NUMBER.split(a) != _NUMBER.split(b):
        return False
    for x, y in zip(_NUMBER.findall(a), _NUMBER.findall(b)):
        if x == y:
            continue
        px, py = _last_place(x), _last_place(y)
        if px is None or py is None or abs(float(x) - float(y)) > max(px, py) * (1 + 1e-9):
            return False
    return True


def compare_reports(committed, fresh):
    """Differences between the ``data/*.json`` of two report folders: ``[(file, what), ...]``.

    Numbers agree within ``CHECK_RTOL`` relative plus ``CHECK_ATOL`` absolute (round-off
    differs between machines); numbers printed inside texts (table cells) to within one unit
    of their last printed digit (a value at a rounding boundary); everything else must be equal.
    """
    committed, fresh = Path(committed), Path(fresh)
    a = {p.name for p in (committed / "data").glob("*.json")}
    b = {p.name for p in (fresh / "data").glob("*.json")}
    diffs = [(n, "only in the committed report") for n in sorted(a - b)]
    diffs += [(n, "missing from the committed report") for n in sorted(b - a)]
    for n in sorted(a & b):
        try:
            x = json.loads((committed / "data" / n).read_text())
        except ValueError as exc:
            diffs.append((n, f"not JSON: {exc}"))
            continue
        d = _diff(x, json.loads((fresh / "data" / n).read_text()))
        if d:
            diffs.append((n, d))
    return diffs
