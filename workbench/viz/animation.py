"""An offline 3D animation of simulation runs: :func:`animate`, ``res.animate(...)`` and
``workbench simulate --animate``.

The page is one HTML file with nothing to fetch: MeshCat's viewer (three.js; its ``main.min.js``
shipped in the meshcat Python package) is embedded, the robot's meshes are embedded once each
(a mesh used by several bodies, or by the reference's ghost, is stored once), and the run's poses
are embedded as little-endian float64 arrays in base64. The page plays the run with a
play/pause button, a time scrubber and a speed menu (real time, or slowed to 1/2, 1/4, 1/10).

What is precomputed here, with Pinocchio, and only replayed by the page: for each frame of each
run, the pose (position, quaternion) of every body, ``data.oMi[joint] * placement`` after
``pinocchio.forwardKinematics`` at the run's ``q`` at that output time, and the tool frame's
position. Frames are output instants of the run (never interpolated), at most ``fps`` per second
of simulated time; between two frames the page interpolates (position linearly, quaternion by
normalized lerp) for smooth play only. At a frame's time the page shows that frame exactly.
"""
from __future__ import annotations

import base64
import html
import json
import warnings
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError
from .scene import AnimationWarning, robot_shapes

__all__ = ["Animation", "animate", "run_frames", "RUN_COLOURS", "GHOST_COLOURS", "GENERATOR"]

#: Colours of the runs (the plant of each run), in order.
RUN_COLOURS = ["#4f7cac", "#d1603d", "#3a9d8f", "#8e6c8a", "#c9a227"]
#: Colours and opacities of the ghosts.
GHOST_COLOURS = {"reference": ("#2ca02c", 0.28), "estimate": ("#9467bd", 0.35)}
#: The page's ``<meta name="generator">``: an animation the workbench wrote (and may overwrite).
GENERATOR = "workbench animation"
_SIGNALS = {"reference": "qr", "estimate": "qhat"}


def _b64(a):
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f8").tobytes()).decode("ascii")


def _robot_of(res):
    cl = getattr(res, "closed_loop", None)
    if cl is not None and getattr(cl, "robot", None) is not None:
        return cl.robot
    name = (res.parameters or {}).get("robot")
    if not name:
        raise WorkbenchError(f"run {res.name}: no robot to animate (a result of wb.simulate or run_scenario has one)")
    from ..model.robots import load_robot

    return load_robot(name)


def _diverged(res, q):
    """``(last usable output index, note or None)``: a run stops at its divergence (or its first
    non-finite configuration)."""
    ok = np.all(np.isfinite(q), axis=1)
    status = str((res.summary or {}).get("status", "ok"))
    bad = np.flatnonzero(~ok)
    last = (bad[0] - 1) if bad.size else len(q) - 1
    if last < 0:
        raise WorkbenchError(f"run {res.name}: no finite configuration to animate")
    if status.startswith("diverged"):
        return last, f"{res.name} {status}; the animation stops at t = {res.t[last]:.6g} s"
    if bad.size:
        return last, f"{res.name}: q is not finite from t = {res.t[bad[0]]:.6g} s; the animation stops at t = {res.t[last]:.6g} s"
    return last, None


def run_frames(t, fps, last=None):
    """Indices of the output instants shown as frames: the first, then the first instant at or
    after each ``k / fps`` seconds, and the last (``last``: the last usable index)."""
    t = np.asarray(t, dtype=float)
    last = len(t) - 1 if last is None else int(last)
    if fps is None or fps <= 0:
        return np.arange(last + 1)
    ticks = np.arange(t[0], t[last], 1.0 / float(fps))
    idx = np.unique(np.concatenate([[0], np.searchsorted(t[: last + 1], ticks), [last]]))
    return idx[idx <= last]


def _poses(robot, shapes, Q):
    """``(F, S, 7)`` body poses (x, y, z, qx, qy, qz, qw) and ``(F, 3)`` tool positions at the rows of ``Q``."""
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    P = np.empty((len(Q), len(shapes), 7))
    tool = np.empty((len(Q), 3))
    places = [pin.SE3(s.placement[:3, :3].copy(), s.placement[:3, 3].copy()) for s in shapes]
    for f, q in enumerate(Q):
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        for k, s in enumerate(shapes):
            M = data.oMi[s.joint] * places[k]
            P[f, k, :3] = M.translation
            P[f, k, 3:] = pin.Quaternion(M.rotation).coeffs()  # x, y, z, w
        tool[f] = pin.updateFramePlacement(model, data, robot.tip_id).translation
    return P, tool


def _mesh_table(meshes):
    out = {}
    for i, (key, m) in enumerate(sorted(meshes.items())):
        raw = Path(m["path"]).read_bytes()
        if m["format"] == "stl":
            out[f"m{i}"] = {"format": "stl", "b64": base64.b64encode(raw).decode("ascii"), "file": Path(key).name, "key": key}
        else:
            out[f"m{i}"] = {"format": m["format"], "text": raw.decode("utf-8", "replace"), "file": Path(key).name, "key": key}
    return out


def _body(s, keys):
    return {"name": s.name.replace("/", ":"), "kind": s.kind, "size": [float(x) for x in s.size],
            "mesh": keys.get(s.mesh), "scale": [float(x) for x in s.scale]}


class Animation:
    """A self-contained HTML animation of one or more runs (:func:`animate`).

    Attributes
    ----------
    html : str
        The page.
    size : int
        Its size in bytes (UTF-8).
    frames : list of int
        Frames per run.
    notes : list of str
        What the page says besides the runs' names (a divergence, the sample instants).
    problems : list of str
        Bodies drawn otherwise than their URDF asks (a missing mesh drawn as a box).
    path : pathlib.Path or None
        Where :meth:`save` last wrote it.

    In a notebook the animation displays as a player (an ``<iframe srcdoc>`` of the page,
    :meth:`_repr_html_`).
    """

    def __init__(self, page, frames, notes, problems):
        self.html = page
        self.frames = frames
        self.notes = notes
        self.problems = problems
        self.path = None

    @property
    def size(self):
        return len(self.html.encode("utf-8"))

    def __repr__(self):
        return f"Animation({len(self.frames)} run(s), {sum(self.frames)} frames, {self.size / 1e6:.2f} MB)"

    def save(self, path):
        """Write the page to ``path`` and return it. An existing file is replaced only if it is an
        animation the workbench wrote (never a user's file)."""
        path = Path(path)
        if path.is_dir():
            raise WorkbenchError(f"animation path {path} is a folder; give a file name (e.g. {path / 'animation.html'})")
        if path.exists():
            head = path.read_bytes()[:4096].decode("utf-8", "replace")
            if f'<meta name="generator" content="{GENERATOR}">' not in head:
                raise WorkbenchError(f"{path} exists and is not an animation the workbench wrote; not overwritten")
        if not path.parent.is_dir():
            raise WorkbenchError(f"folder {path.parent} does not exist")
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(self.html, encoding="utf-8")
        tmp.replace(path)
        self.path = path.resolve()
        return self.path

    def iframe(self, height=420):
        """The page in an ``<iframe srcdoc>`` (for a notebook or an HTML report)."""
        return (f'<iframe class="wb-animation" srcdoc="{html.escape(self.html, quote=True)}" '
                f'style="width:100%;height:{int(height)}px;border:1px solid #ccc" '
                f'title="3D animation of the run"></iframe>')

    def _repr_html_(self):
        return self.iframe()


def _ghosts_for(i, n, ghosts, res):
    if ghosts is None:
        ghosts = ("reference", "estimate") if n == 1 else (("reference",) if i == 0 else ())
    bad = set(ghosts) - set(_SIGNALS)
    if bad:
        raise WorkbenchError(f"unknown ghost(s) {', '.join(sorted(bad))}; known: reference, estimate")
    return [g for g in ghosts if _SIGNALS[g] in res.x]


def animate(runs, path=None, *, labels=None, geometry=None, ghosts=None, fps=50.0, speed=1.0, title=None,
            samples=True, tool_path=True):
    """An offline 3D animation of one run or of several runs in one scene.

    Parameters
    ----------
    runs : SimulationResult or list of SimulationResult
        A comparison result (``res.runs``) animates its runs together. Several runs share one scene,
        each plant in its own colour (:data:`RUN_COLOURS`).
    path : path, optional
        Write the page there (:meth:`Animation.save`: a workbench animation may be replaced, no
        other file).
    labels : list of str, optional
        One per run (default: the runs' names).
    geometry : {"visual", "collision", "skeleton"}, optional
        Which URDF meshes to draw (:func:`workbench.viz.scene.robot_shapes`). Default ``"visual"``
        when writing a file and ``"collision"`` for a player shown in a notebook (``path=None``:
        smaller, e.g. 1.3 MB against 7.6 MB for the UR5).
    ghosts : sequence of {"reference", "estimate"}, optional
        Translucent arms at the reference ``qr`` and at the observer's estimate ``qhat``. Default:
        both (where the run has them) for one run; the first run's reference for several.
    fps : float
        At most this many frames per simulated second (frames are output instants of the run).
    speed : float
        The initial play speed (1: real time).
    title : str, optional
    samples : bool
        For a sampled-data run, mark the sample instants (on the time bar, and the tool's positions
        at them; ``q`` linearly interpolated on the output grid, at most 2000 marks).
    tool_path : bool
        Draw the tool frame's path (``robot.tip``) over the run.

    Returns
    -------
    Animation
    """
    runs = list(runs.runs.values()) if hasattr(runs, "runs") and runs.runs else runs
    runs = [runs] if not isinstance(runs, (list, tuple)) else list(runs)
    if not runs:
        raise WorkbenchError("animate() needs at least one simulation result")
    if labels is None:
        labels = [r.name for r in runs]
    labels = [str(x) for x in labels]
    if len(labels) != len(runs):
        raise WorkbenchError(f"animate(): {len(runs)} run(s) but {len(labels)} label(s)")
    geometry = geometry or ("visual" if path is not None else "collision")
    if not (np.isfinite(speed) and speed > 0):
        raise WorkbenchError(f"speed must be a positive number, got {speed!r}")
    scene = {}  # (urdf, robot name) -> (robot, shapes, id on the page)
    mesh_files, groups, tracks, notes, problems, frames = {}, [], [], [], [], []
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for i, res in enumerate(runs):
        robot = _robot_of(res)
        key = (str(robot.urdf), robot.name)
        if key not in scene:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", AnimationWarning)
                shapes, meshes, probs = robot_shapes(robot, geometry, warn=True)
            for w in caught:
                warnings.warn(str(w.message), AnimationWarning, stacklevel=2)
            problems += probs
            for k, m in meshes.items():
                mesh_files.setdefault(k, m)
            scene[key] = (robot, shapes, f"r{len(scene)}")  # no machine path on the page
        robot, shapes, sid = scene[key]
        q = np.asarray(res.x["q"], dtype=float)
        last, note = _diverged(res, q)
        if note:
            warnings.warn(note, AnimationWarning, stacklevel=2)
            notes.append(note)
        idx = run_frames(res.t, fps, last)
        frames.append(len(idx))
        ti = np.asarray(res.t, dtype=float)[idx]
        tracks.append({"t": _b64(ti), "n": int(len(idx))})
        colour = RUN_COLOURS[i % len(RUN_COLOURS)]
        plant = "MuJoCo plant" if "plant" in (res.parameters or {}) else "plant"
        sets = [("plant", q, colour, 1.0, f"{labels[i]} ({plant})")]
        for g in _ghosts_for(i, len(runs), ghosts, res):
            c, a = GHOST_COLOURS[g]
            what = "reference qr" if g == "reference" else "observer estimate qhat"
            sets.append((g, np.asarray(res.x[_SIGNALS[g]], dtype=float), c, a, f"{labels[i]}: {what}"))
        for kind, Q, c, a, label in sets:
            Qi = Q[idx]
            Qi = np.where(np.isfinite(Qi), Qi, q[idx])  # a ghost's non-finite rows shown at the plant
            P, tool = _poses(robot, shapes, Qi)
            lo, hi = np.minimum(lo, tool.min(axis=0)), np.maximum(hi, tool.max(axis=0))
            lo, hi = np.minimum(lo, P[:, :, :3].min(axis=(0, 1))), np.maximum(hi, P[:, :, :3].max(axis=(0, 1)))
            g = {"id": f"run{i}_{kind}", "label": label, "kind": kind, "color": c, "opacity": a, "track": i,
                 "shapes": sid, "poses": _b64(P), "tool": _b64(tool) if tool_path else None, "samples": None}
            if kind == "plant" and samples and getattr(res, "samples", None) is not None and len(res.samples["t"]):
                ts = np.asarray(res.samples["t"], dtype=float)
                ts = ts[ts <= res.t[last]]
                stride = max(1, int(np.ceil(len(ts) / 2000)))
                Qs = np.column_stack([np.interp(ts[::stride], res.t[: last + 1], q[: last + 1, j]) for j in range(q.shape[1])])
                g["samples"] = _b64(_poses(robot, [], Qs)[1]) if len(Qs) else None
                g["sampleTimes"] = _b64(ts)
                rate = (res.parameters.get("sampling") or {}).get("rate")
                notes.append(f"{labels[i]}: sampled at {rate:g} Hz, {len(ts)} sample instants"
                             + (f" (every {stride}th marked on the tool path)" if stride > 1 else "") if rate else
                             f"{labels[i]}: {len(ts)} sample instants")
            groups.append(g)
    keys = {}
    table = _mesh_table(mesh_files)
    for mid, m in table.items():
        keys[m.pop("key")] = mid
    bodies = {v[2]: [_body(s, keys) for s in v[1]] for v in scene.values()}
    centre = (lo + hi) / 2 if np.all(np.isfinite(lo)) else np.zeros(3)
    radius = float(max(np.max(hi - lo) / 2, 0.2)) if np.all(np.isfinite(lo)) else 1.0
    t_end = max(float(np.frombuffer(base64.b64decode(tr["t"]), "<f8")[-1]) for tr in tracks)
    t_start = min(float(np.frombuffer(base64.b64decode(tr["t"]), "<f8")[0]) for tr in tracks)
    data = {"title": title or " vs ".join(labels), "tracks": tracks, "groups": groups, "bodies": bodies,
            "meshes": table, "notes": notes, "problems": problems, "speed": float(speed), "t0": t_start, "t1": t_end,
            "centre": [float(x) for x in centre], "radius": radius, "geometry": geometry}
    from .player import page

    anim = Animation(page(data, GENERATOR), frames, notes, problems)
    if path is not None:
        anim.save(path)
    return anim
