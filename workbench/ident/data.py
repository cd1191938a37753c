r"""Identification logs: reading and checking them, and turning them into regressor rows.

**The log** is a CSV file with the header ``t, q_<joint>..., tau_<joint>...`` (URDF joint
names, SI units; optional ``qd_<joint>``, ``qdd_<joint>``), one row per sample: positions as
the encoders give them, torques as measured (or commanded). :func:`log` writes a sampled-data
simulation's samples in this format (``q``: what the sensor read, ``tau``: the torque applied).
Bad input is one :class:`~workbench.errors.WorkbenchError` line: a missing or unknown column,
a NaN or non-numeric cell, time that is not strictly increasing, a log too short to filter.

**Processing** (:func:`prepare`), as practitioners do it (Gautier 1997 "parallel filtering"):

1. a zero-phase Butterworth low-pass (``scipy.signal.filtfilt``, order :data:`ORDER`, cutoff
   ``cutoff`` Hz, default :data:`CUTOFF`) on the positions; velocities and accelerations are
   central differences (``numpy.gradient``) of the filtered positions (unless the log has
   them: they are filtered alike);
2. the same filter on the torques, so that regressor and torque see the same delay-free
   attenuation. A torque ``"held"`` (the default: what a digital controller commands, and what
   :func:`log` writes) acts over the interval *after* its sample, so it is first centred on the
   sample instants, :math:`\bar\tau_k = (\tau_{k-1} + \tau_k)/2` (half a sample of delay removed;
   without it the estimates are biased by more than their standard deviations on 1 kHz logs);
   a torque ``"sampled"`` (a torque sensor read at the instants) is used as it is;
3. trimming :data:`TRIM_PERIODS` periods of the cutoff at both ends (the filter's start-up);
4. decimation of regressor and torque together, keeping every ``k``-th sample so that the
   kept rate is about :data:`KEEP_PER_CUTOFF` times the cutoff (the low-passed signals carry
   nothing faster; neighbouring samples would only repeat each other).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError

__all__ = ["TORQUE_KINDS", "CUTOFF", "ORDER", "TRIM_PERIODS", "KEEP_PER_CUTOFF", "MIN_SAMPLES", "Log", "read_log", "as_log",
           "prepare", "Prepared", "lowpass", "impulse_support", "SUPPORT_LEVEL", "log"]

#: Default low-pass cutoff (Hz) of positions and torques.
CUTOFF = 5.0
#: Butterworth order (applied forward and backward: twice the order, no phase).
ORDER = 4
#: Trimmed at each end, in periods of the cutoff.
TRIM_PERIODS = 2.0
#: Kept samples per second, per Hz of cutoff, after decimation.
KEEP_PER_CUTOFF = 4.0
#: Fewest samples a log may have.
MIN_SAMPLES = 50
#: Relative level of the filter's impulse-response envelope that bounds its support
#: (:func:`impulse_support`).
SUPPORT_LEVEL = 0.01


@dataclass
class Log:
    """A checked log: ``t`` (N), ``q``, ``tau`` (N x n), optional ``qd``, ``qdd``; ``joints`` their names."""

    joints: list
    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    qd: np.ndarray = None
    qdd: np.ndarray = None
    source: str = "data"


def _check_time(t, what):
    if not np.all(np.isfinite(t)):
        raise WorkbenchError(f"{what}: t has a NaN or infinite value")
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        k = int(bad[0])
        raise WorkbenchError(f"{what}: t must be strictly increasing, t[{k + 1}] = {t[k + 1]:g} after t[{k}] = {t[k]:g}")


def as_log(robot, data, what="data"):
    """A :class:`Log` of ``robot`` from a CSV path or a ``{"t", "q", "tau"[, "qd", "qdd"]}`` mapping of arrays."""
    if isinstance(data, Log):
        return data
    if isinstance(data, (str, Path)):
        return read_log(robot, data, what)
    if isinstance(data, dict):
        missing = [k for k in ("t", "q", "tau") if k not in data]
        if missing:
            raise WorkbenchError(f"{what}: needs {', '.join(missing)}")
        t = np.asarray(data["t"], float).ravel()
        arrs = {}
        for k in ("q", "tau", "qd", "qdd"):
            if data.get(k) is None:
                continue
            a = np.asarray(data[k], float)
            if a.shape != (t.size, robot.nv):
                raise WorkbenchError(f"{what}: {k} must be ({t.size}, {robot.nv}), got {a.shape}")
            arrs[k] = a
        return _checked(Log(robot.joint_names, t, source=what, **arrs), what)
    raise WorkbenchError(f"{what}: expected a CSV file or a dict of arrays, got {type(data).__name__}")


def _checked(lg, what):
    _check_time(lg.t, what)
    for k in ("q", "tau", "qd", "qdd"):
        a = getattr(lg, k)
        if a is not None and not np.all(np.isfinite(a)):
            row = int(np.nonzero(~np.all(np.isfinite(a), axis=1))[0][0])
            raise WorkbenchError(f"{what}: NaN or infinite {k} at row {row + 1} (t = {lg.t[row]:g})")
    if lg.t.size < MIN_SAMPLES:
        raise WorkbenchError(f"{what}: {lg.t.size} samples, too short (at least {MIN_SAMPLES})")
    return lg


def read_log(robot, path, what="data"):
    """Read and check a log CSV (module docstring) for ``robot``."""
    p = Path(path)
    what = f"{what} {p.name}"
    if not p.is_file():
        raise WorkbenchError(f"{what}: no such file")
    try:
        lines = [ln for ln in p.read_text().splitlines() if ln.strip()]
    except (OSError, UnicodeDecodeError) as exc:
        raise WorkbenchError(f"{what}: cannot read: {exc.__class__.__name__}") from None
    if not lines:
        raise WorkbenchError(f"{what}: empty")
    header = [h.strip() for h in lines[0].split(",")]
    joints = robot.joint_names
    known = {"t"} | {f"{k}_{j}" for k in ("q", "qd", "qdd", "tau") for j in joints}
    unknown = [h for h in header if h not in known]
    if unknown:
        raise WorkbenchError(f"{what}: unknown column(s) {', '.join(unknown[:4])}{' ...' if len(unknown) > 4 else ''} "
                             f"(robot '{robot.name}' has joints {', '.join(joints)})")
    if len(set(header)) != len(header):
        raise WorkbenchError(f"{what}: a column appears twice")
    need = ["t"] + [f"{k}_{j}" for k in ("q", "tau") for j in joints]
    missing = [h for h in need if h not in header]
    if missing:
        raise WorkbenchError(f"{what}: missing column(s) {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}")
    rows = []
    for k, ln in enumerate(lines[1:], start=2):
        cells = ln.split(",")
        if len(cells) != len(header):
            raise WorkbenchError(f"{what} line {k}: {len(cells)} columns, the header has {len(header)}")
        try:
            rows.append([float(x) for x in cells])
        except ValueError:
            raise WorkbenchError(f"{what} line {k}: a non-numeric value") from None
    D = np.asarray(rows, float).reshape(len(rows), len(header))
    bad = np.nonzero(~np.all(np.isfinite(D), axis=1))[0]
    if bad.size:
        raise WorkbenchError(f"{what} line {int(bad[0]) + 2}: NaN or infinite value")
    col = {h: i for i, h in enumerate(header)}

    def get(k):
        if f"{k}_{joints[0]}" not in col:
            if any(f"{k}_{j}" in col for j in joints):
                raise WorkbenchError(f"{what}: {k}_ columns for some joints only")
            return None
        return D[:, [col[f"{k}_{j}"] for j in joints]]

    lg = Log(joints, D[:, col["t"]], get("q"), get("tau"), get("qd"), get("qdd"), source=p.name)
    return _checked(lg, what)


def lowpass(x, rate, cutoff):
    """Zero-phase Butterworth low-pass of the columns of ``x`` (``filtfilt``, :data:`ORDER`)."""
    from scipy.signal import butter, filtfilt

    b, a = butter(ORDER, cutoff / (0.5 * rate))
    return filtfilt(b, a, x, axis=0, padtype="odd", padlen=min(x.shape[0] - 1, 3 * max(len(a), len(b))))


def impulse_support(rate, cutoff, level=SUPPORT_LEVEL):
    """Half-width (s) of the zero-phase filter's impulse response: the farthest lag at which its
    magnitude is above ``level`` times its peak (0.36 s, 1.8 cutoff periods, for order 4 at 5 Hz).

    A disturbance at one instant (a joint sticking) reaches the filtered torque this far away.
    """
    from scipy.signal import butter, filtfilt

    half = int(np.ceil(8.0 * rate / cutoff))
    x = np.zeros(2 * half + 1)
    x[half] = 1.0
    b, a = butter(ORDER, cutoff / (0.5 * rate))
    h = np.abs(filtfilt(b, a, x))
    far = np.nonzero(h > level * h.max())[0]
    return float(max(far.max() - half, half - far.min()) / rate)


@dataclass
class Prepared:
    """A processed log: filtered states and torque at the kept samples, and how they were made
    (``qd_full``, ``qdd_full``: the filtered velocities and accelerations at every sample; ``keep``:
    the indices of the kept ones)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    tau_raw: np.ndarray
    rate: float
    cutoff: float
    step: int
    trim: int
    qd_full: np.ndarray = None
    keep: np.ndarray = None
    qdd_full: np.ndarray = None

    def slow(self, threshold, window):
        """``(N, n)`` bool at the kept samples: the joint is slower than ``threshold`` somewhere within
        ``window`` seconds (either side) at the full rate -- the filtered torque there still carries
        what happened at low speed."""
        from scipy.ndimage import maximum_filter1d

        low = np.abs(self.qd_full) < threshold
        w = int(round(window * self.rate))
        if w > 0:
            low = maximum_filter1d(low.astype(np.uint8), size=2 * w + 1, axis=0).astype(bool)
        return low[self.keep]


TORQUE_KINDS = ("held", "sampled")


def prepare(lg, *, cutoff=None, decimate=None, torque="held", what="data"):
    """Filter, differentiate, trim and decimate a :class:`Log` (module docstring).

    Parameters
    ----------
    cutoff : float, optional
        Low-pass cutoff (Hz), default :data:`CUTOFF` (at most 0.4 times the sample rate).
    decimate : int, optional
        Keep every ``decimate``-th sample; default from :data:`KEEP_PER_CUTOFF`.
    torque : {"held", "sampled"}
        How the torque was logged (module docstring).
    """
    if torque not in TORQUE_KINDS:
        raise WorkbenchError(f"{what}: torque must be one of {', '.join(TORQUE_KINDS)}, got {torque!r}")
    dt = np.diff(lg.t)
    rate = 1.0 / float(np.median(dt))
    if np.max(np.abs(dt - 1 / rate)) > 0.01 / rate:
        raise WorkbenchError(f"{what}: samples are not evenly spaced in time (filtering needs a fixed rate)")
    cutoff = float(cutoff if cutoff is not None else min(CUTOFF, 0.4 * rate))
    if not 0 < cutoff < 0.5 * rate:
        raise WorkbenchError(f"{what}: cutoff {cutoff:g} Hz must be in (0, {0.5 * rate:g}) Hz (half the sample rate)")
    trim = int(np.ceil(TRIM_PERIODS * rate / cutoff))
    if lg.t.size < 2 * trim + MIN_SAMPLES:
        raise WorkbenchError(f"{what}: {lg.t.size} samples, too short for a {cutoff:g} Hz filter "
                             f"(needs {2 * trim + MIN_SAMPLES}: {trim} are trimmed at each end)")
    h = 1.0 / rate
    q = lowpass(lg.q, rate, cutoff)
    qd = lowpass(lg.qd, rate, cutoff) if lg.qd is not None else np.gradient(q, h, axis=0)
    qdd = lowpass(lg.qdd, rate, cutoff) if lg.qdd is not None else np.gradient(qd, h, axis=0)
    tau_in = lg.tau if torque == "sampled" else np.vstack([lg.tau[:1], 0.5 * (lg.tau[1:] + lg.tau[:-1])])
    tau = lowpass(tau_in, rate, cutoff)
    step = int(decimate) if decimate is not None else max(1, int(rate / (KEEP_PER_CUTOFF * cutoff)))
    if step < 1:
        raise WorkbenchError(f"{what}: decimate must be a positive integer, got {decimate!r}")
    keep = np.arange(trim, lg.t.size - trim, step)
    return Prepared(lg.t[keep], q[keep], qd[keep], qdd[keep], tau[keep], lg.tau[keep], rate, cutoff, step, trim,
                    qd, keep, qdd)


def log(res, path):
    """Write the samples of a sampled-data simulation ``res`` as a log CSV (module docstring).

    ``q_<joint>`` is what the sensor read (``res.samples["y"]``, quantized if the sensor
    quantizes), ``tau_<joint>`` the torque applied to the plant (``res.samples["tau"]``).
    Returns the path written. The file is recorded in the output manifest of its folder
    (:func:`workbench.io.output.write_file`): an existing file is replaced only if that
    manifest lists it, so a user's own file (a CSV with the same header included) is never
    overwritten.
    """
    s = getattr(res, "samples", None)
    if s is None:
        raise WorkbenchError("log: the result has no samples (run a sampled-data simulation: sampling={...})")
    robot = getattr(getattr(res, "closed_loop", None), "robot", None)
    if robot is None:
        raise WorkbenchError("log: the result does not name its robot")
    if robot.nq != robot.nv:
        raise WorkbenchError("log: robots with continuous joints (nq != nv) are not supported")
    names = robot.joint_names
    header = ["t"] + [f"q_{j}" for j in names] + [f"tau_{j}" for j in names]
    data = np.column_stack([s["t"], s["y"], s["tau"]])
    if not np.all(np.isfinite(data)):
        raise WorkbenchError("log: the simulation's samples are not all finite (did it diverge?); nothing written")
    from ..io.output import write_file

    text = ",".join(header) + "\n" + "\n".join(",".join(f"{x:.17g}" for x in row) for row in data) + "\n"
    return write_file(path, text, command="wb.log", what="log")
