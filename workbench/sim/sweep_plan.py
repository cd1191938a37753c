"""What a sweep varies and the runs it makes: distributions, varied names and where they live in a
design (:func:`sweep_targets`), the table of varied values (:func:`run_table`) and each run's
``(p, x0)`` (:class:`Plan`). The names and values are described in :mod:`workbench.sim.sweep`."""
from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError

__all__ = ["SETTING_KEYS", "Distribution", "uniform", "normal", "parse_distribution", "parse_name", "Target",
           "sweep_targets", "resolve_name", "column_name", "run_table", "Plan", "as_design", "resimulation_overrides"]

#: Sampled-data settings a sweep may vary (top-level tables of workbench.sim.sampled).
SETTING_KEYS = ("sampling.rate", "sampling.dt", "sampling.delay", "sampling.substeps", "sensor.encoder_counts",
                 "sensor.linear_resolution", "sensor.noise_std", "sensor.velocity_noise_std", "sensor.seed",
                 "actuator.u_max", "actuator.rate_limit")


# ---------------------------------------------------------------------------
# distributions
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Distribution:
    r"""A distribution of one varied entry: ``uniform(lo, hi)`` or ``normal(mu, sd)``.

    .. math::

        x \sim \mathcal U(lo, hi) \quad\text{or}\quad x \sim \mathcal N(\mu, sd^2)
    """

    kind: str
    a: float
    b: float

    def draw(self, rng, shape):
        if self.kind == "uniform":
            return rng.uniform(self.a, self.b, size=shape)
        return rng.normal(self.a, self.b, size=shape)

    @property
    def bounded(self):
        return self.kind == "uniform"

    def bounds(self):
        """``(lo, hi)`` of a uniform, ``(mu - 3 sd, mu + 3 sd)`` of a normal."""
        if self.kind == "uniform":
            return self.a, self.b
        return self.a - 3 * self.b, self.a + 3 * self.b

    def __str__(self):
        return f"{self.kind}({self.a:g}, {self.b:g})"


def _finite(v, what):
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise WorkbenchError(f"{what} must be a number, got {v!r}") from None
    if not math.isfinite(f):
        raise WorkbenchError(f"{what} must be finite, got {v!r}")
    return f


def uniform(lo, hi):
    """The uniform distribution on ``[lo, hi]`` (``lo <= hi``)."""
    lo, hi = _finite(lo, "uniform lo"), _finite(hi, "uniform hi")
    if lo > hi:
        raise WorkbenchError(f"uniform(lo, hi) needs lo <= hi, got uniform({lo:g}, {hi:g})")
    return Distribution("uniform", lo, hi)


def normal(mu, sd):
    """The normal distribution with mean ``mu`` and standard deviation ``sd >= 0``."""
    mu, sd = _finite(mu, "normal mu"), _finite(sd, "normal sd")
    if sd < 0:
        raise WorkbenchError(f"normal(mu, sd) needs sd >= 0, got normal({mu:g}, {sd:g})")
    return Distribution("normal", mu, sd)


_DIST_RE = re.compile(r"^\s*(uniform|normal)\s*\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)\s*$")


def parse_distribution(text):
    """``"uniform(-0.2, 0.4)"`` or ``"normal(0, 0.1)"`` -> :class:`Distribution`."""
    if isinstance(text, Distribution):
        return text
    m = _DIST_RE.match(str(text))
    if not m:
        raise WorkbenchError(f"cannot read distribution {text!r}; expected uniform(lo, hi) or normal(mu, sd)")
    return {"uniform": uniform, "normal": normal}[m.group(1)](m.group(2), m.group(3))


# ---------------------------------------------------------------------------
# names
# ---------------------------------------------------------------------------
_NAME_RE = re.compile(r"^([A-Za-z_][\w]*)\.([A-Za-z_][\w]*)(?:\[(\d+)\])?$")


def parse_name(key):
    """``"block.name[i]"`` -> ``(block, name, i or None)``."""
    m = _NAME_RE.match(str(key).strip())
    if not m:
        raise WorkbenchError(f"cannot read varied name {key!r}; expected block.name or block.name[i]")
    return m.group(1), m.group(2), (int(m.group(3)) if m.group(3) is not None else None)


@dataclass
class Target:
    """Where a varied name lives: ``kind`` "p" (slice of p), "q"/"qd"/"state"/"offset" (initial), "nominal"."""

    key: str
    kind: str
    name: str
    size: int
    start: int = 0


def sweep_targets(design):
    """``{"block.name": Target}`` of everything a sweep may vary for ``design``."""
    cl = design.closed_loop()
    out = {}
    for key, s in cl.param_slices().items():
        out[key] = Target(key, "p", key, s.stop - s.start, s.start)
    out["initial.q"] = Target("initial.q", "q", "q", cl.robot.nq)
    out["initial.qd"] = Target("initial.qd", "qd", "qd", cl.n)
    for nm, size in cl.state_layout[2:]:
        out[f"initial.{nm}"] = Target(f"initial.{nm}", "state", nm, size)
    rc = cl.components.get("observer")
    if rc is not None:
        for nm, d in rc.state_defaults.items():
            if isinstance(d, str):
                out[f"initial.{nm}_offset"] = Target(f"initial.{nm}_offset", "offset", nm + "_offset", rc.state_size(nm))
    out["nominal.masses"] = Target("nominal.masses", "nominal", "masses", design.robot.model.njoints - 1)
    from .sampled_settings import setting_layout

    for key, size in setting_layout(cl.n):  # sampled-data settings: top-level table overrides
        out[key] = Target(key, "setting", key, size)
    return out


def resolve_name(key, targets):
    """``(target, [entry indices])`` of a varied name."""
    block, name, idx = parse_name(key)
    base = f"{block}.{name}"
    if base not in targets:
        blocks = sorted({k.split(".", 1)[0] for k in targets})
        known = ", ".join(k for k in targets if k.startswith(block + ".")) if block in blocks else ""
        raise WorkbenchError(
            f"unknown parameter {key!r}" + (f" (known in {block}: {known})" if known else f" (known blocks: {', '.join(blocks)})")
        )
    t = targets[base]
    if idx is not None and idx >= t.size:
        raise WorkbenchError(f"{key}: index {idx} out of range ({base} has {t.size} entries)")
    return t, ([idx] if idx is not None else list(range(t.size)))


def column_name(t, i):
    """The table column of entry ``i`` of target ``t``: ``"block.name[i]"``."""
    return f"{t.key}[{i}]"


# ---------------------------------------------------------------------------
# the run table and each run's p and x0
# ---------------------------------------------------------------------------
def run_table(design, samples, grid, n, seed):
    """The varied columns: ``(columns, V (runs, ncols), random_cols)`` in input order."""
    targets = sweep_targets(design)
    samples, grid = dict(samples or {}), dict(grid or {})
    if not samples and not grid:
        raise WorkbenchError("sweep needs samples=, grid= or distributions with n=")
    rng = np.random.default_rng(seed)
    explicit, dists = {}, {}
    for key, val in samples.items():
        t, idx = resolve_name(key, targets)
        if isinstance(val, (Distribution, str)):
            d = parse_distribution(val)
            if d.bounded and t.kind == "p":  # a uniform box must lie inside the parameter's bounds
                cl = design.closed_loop()
                for v in (d.a, d.b):
                    bad = cl.check_value(t.key, np.full(t.size, v))
                    if bad:
                        raise WorkbenchError(f"{key} = {d}: {bad}")
            dists[key] = (t, idx, d)
        else:
            explicit[key] = (t, idx, val)
    if dists and n is None:
        raise WorkbenchError(f"distributions ({', '.join(dists)}) need n= (the number of draws)")
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise WorkbenchError(f"n must be a positive integer, got {n!r}")
        if not dists:
            raise WorkbenchError("n= is given but no distribution is (use uniform(lo, hi) or normal(mu, sd) in samples=)")
    # explicit sample arrays: all with the same number of runs
    cols, blocks, runs = [], [], None
    random_cols = set()
    for key, (t, idx, val) in explicit.items():
        try:
            a = np.asarray(val, dtype=float)
        except (TypeError, ValueError):
            raise WorkbenchError(f"samples[{key!r}] must be a numeric array of shape (runs, {len(idx)})") from None
        if a.ndim == 1 and len(idx) == 1:
            a = a[:, None]
        if a.ndim != 2 or a.shape[1] != len(idx):
            raise WorkbenchError(f"samples[{key!r}] must have shape (runs, {len(idx)}), got {a.shape}")
        if runs is None:
            runs = a.shape[0]
        elif a.shape[0] != runs:
            raise WorkbenchError(f"samples[{key!r}] has {a.shape[0]} runs, the other sample arrays have {runs}")
        if not np.all(np.isfinite(a)):
            raise WorkbenchError(f"samples[{key!r}] has non-finite values")
        cols += [column_name(t, i) for i in idx]
        blocks.append(a)
    if dists:
        if runs is not None and runs != n:
            raise WorkbenchError(f"n={n} draws but the sample arrays have {runs} runs")
        runs = n
        for key, (t, idx, d) in dists.items():
            blocks.append(d.draw(rng, (n, len(idx))))
            c = [column_name(t, i) for i in idx]
            cols += c
            if not d.bounded:
                random_cols.update(c)
    S = np.hstack(blocks) if blocks else np.zeros((1, 0))
    if runs is None:
        runs = 1
    # grid: product of value lists, grid point major
    gcols, gvals = [], []
    for key, vals in grid.items():
        t, idx = resolve_name(key, targets)
        if isinstance(vals, (str, Distribution)) or not hasattr(vals, "__len__") or len(vals) == 0:
            raise WorkbenchError(f"grid[{key!r}] must be a non-empty list of values")
        rows = []
        for v in vals:
            a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
            if a.size == 1 and len(idx) > 1:
                a = np.full(len(idx), a[0])
            if a.size != len(idx) or not np.all(np.isfinite(a)):
                raise WorkbenchError(f"grid[{key!r}] values must be finite with {len(idx)} entries, got {v!r}")
            rows.append(a)
        gcols += [column_name(t, i) for i in idx]
        gvals.append(rows)
    dup = {c for c in cols + gcols if (cols + gcols).count(c) > 1}
    if dup:
        raise WorkbenchError(f"entries varied twice: {', '.join(sorted(dup))}")
    if gvals:
        G = np.array([np.concatenate(combo) for combo in itertools.product(*gvals)])
        V = np.hstack([np.repeat(G, runs, axis=0), np.tile(S, (len(G), 1))])
    else:
        V = S
    return gcols + cols, V, random_cols, targets


class Plan:
    """Turns the varied columns into ``(p, x0)`` of each run, for one design (one nominal group)."""

    def __init__(self, design, columns, targets, sampled=False):
        self.design = design
        self.cl = design.closed_loop()
        self.p_base = design.parameter_values()
        self.cols = []
        for c in columns:
            block, name, i = parse_name(c)
            self.cols.append((targets[f"{block}.{name}"], i))
        self.sampled = None
        if sampled:  # settings appended to p (workbench.sim.sampled.SampledRunner), NaN where not varied
            from .sampled_settings import setting_layout

            self.sampled, k = {}, self.cl.np
            for key, size in setting_layout(self.cl.n):
                self.sampled[key] = (k, size)
                k += size
            self.n_ext = k
        self.x0_fixed = None
        if not any(t.kind in ("q", "qd", "state", "offset") for t, _ in self.cols) and not any(
            t.kind == "p" and t.key.startswith("reference.") for t, _ in self.cols
        ):
            self.x0_fixed = design.initial_state(p=self.p_base)

    def point(self, v):
        """``(p, x0)`` of one row ``v`` of varied values; raises WorkbenchError on a bound violation."""
        cl = self.cl
        p = self.p_base.copy()
        ini = {}
        ext = None
        if self.sampled is not None:
            ext = np.full(self.n_ext - cl.np, np.nan)
        for (t, i), val in zip(self.cols, v):
            if t.kind == "p":
                p[t.start + i] = val
            elif t.kind == "setting":
                start, size = self.sampled[t.key]
                ext[start - cl.np + i] = val
            elif t.kind != "nominal":
                ini.setdefault(t.key, (t, []))[1].append((i, val))
        errs = []
        for key, s in cl.param_slices().items():
            bad = cl.check_value(key, p[s])
            if bad:
                errs.append(bad)
        if ext is not None:
            from .sampled_settings import resolve_settings, setting_layout, settings_tables

            vals, k = {}, 0
            for key, size in setting_layout(cl.n):
                part = ext[k : k + size]
                k += size
                if not np.all(np.isnan(part)):
                    if np.any(np.isnan(part)):  # one entry of a per-joint setting varied: the others at the design's
                        base = resolve_settings(self.design, sampling={})[key.split(".", 1)[1]]
                        none = 0.0 if key == "actuator.u_max" else 1e300  # u_max <= 0: no limit; a rate limit never reached
                        part = np.where(np.isnan(part), none if base is None else base, part)
                    vals[key] = part
            try:
                resolve_settings(self.design, **settings_tables(self.design, vals))
            except WorkbenchError as exc:
                errs.append(str(exc).replace(f"design {self.design.name}: ", ""))
            for key, size in setting_layout(cl.n):
                if key in vals:
                    start, _ = self.sampled[key]
                    ext[start - cl.np : start - cl.np + size] = vals[key]
        if errs:
            raise WorkbenchError("; ".join(errs))
        if ext is not None:
            p = np.concatenate([p, ext])
        if self.x0_fixed is not None:
            return p, self.x0_fixed.copy()
        d = self.design
        q0 = qd0 = None
        states = {}
        base = cl.split_state(d.initial_state(p=p))
        for t, entries in ini.values():
            if t.kind == "q":
                vec = q0 = np.array(base["q"], dtype=float) if q0 is None else q0
            elif t.kind == "qd":
                vec = qd0 = np.array(base["qd"], dtype=float) if qd0 is None else qd0
            elif t.kind == "state":
                vec = states.setdefault(t.name, np.array(base[t.name], dtype=float))
            else:
                dflt = np.atleast_1d(np.asarray(d.initial.get(t.name, np.zeros(t.size)), dtype=float))
                vec = states.setdefault(t.name, np.broadcast_to(dflt, (t.size,)).copy())
            for i, val in entries:
                vec[i] = val
        return p, d.initial_state(q0, qd0, states, p=p[: cl.np])


def as_design(scenario_or_design):
    """The :class:`workbench.Design` of a scenario name or TOML file, a design file (``.py``) or a
    design (returned as it is); a scenario with its own runner or a comparison is refused."""
    from ..loop.designs import Design, design_from_scenario

    if isinstance(scenario_or_design, Design):
        return scenario_or_design
    if isinstance(scenario_or_design, (str, Path)):
        from ..loop import scenarios as scn
        from .simulation import resolve_scenario

        src = str(scenario_or_design)
        if src.endswith(".py"):
            from ..loop.designs import load_design

            return load_design(src)
        if scn.runner_of(src) is not None:
            raise WorkbenchError(f"scenario {src} has its own runner and cannot be swept")
        sc = scn.load_scenario(src)
        if "compare" in sc:
            raise WorkbenchError(f"scenario {src} is a comparison; sweep one of its scenarios ({', '.join(sc['compare'])})")
        return design_from_scenario(resolve_scenario(sc, {}))
    raise WorkbenchError(f"sweep() needs a scenario name, a TOML/design file or a workbench.Design, got {type(scenario_or_design).__name__}")


def resimulation_overrides(cl, p, x0):
    """simulate_design overrides reproducing ``(p, x0)`` exactly."""
    ov = {b: {k: v for k, v in vals.items()} for b, vals in cl.unpack_params(p).items()}
    parts = cl.split_state(x0)
    ov["q0"], ov["qd0"] = parts["q"], parts["qd"]
    ov["initial"] = {k: v for k, v in parts.items() if k not in ("q", "qd")}
    return ov
