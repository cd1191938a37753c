"""What a user reads in a simulation's figures: joint positions (angles of continuous joints, not
their (cos, sin)), and "no observer" in the titles of an observer-less design."""
from __future__ import annotations

from types import SimpleNamespace

import matplotlib
import matplotlib.figure
import numpy as np
import pinocchio as pin
import pytest

import workbench as wb
from workbench.sim.figures import joint_positions, observer_label, run_figures
from workbench.sim.simulation import SimulationResult

SEED = 1807


def _configurations(model, V):
    """Pinocchio configurations ``integrate(neutral, v)`` for the rows of ``V`` (N, nv)."""
    q0 = pin.neutral(model)
    return np.array([pin.integrate(model, q0, v) for v in V])


def _ramps(nv, N, seed):
    """Joint trajectories (N, nv) that cross +-pi more than once (so unwrapping matters)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, N)[:, None]
    start = rng.uniform(-3.0, 3.0, nv)
    slope = rng.uniform(-9.0, 9.0, nv)
    return start + slope * t + 0.3 * np.sin(7.0 * t + rng.uniform(0, 6, nv))


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def kinova():
    robot = wb.load_robot("kinova")
    assert (robot.nq, robot.nv) == (9, 6)  # three continuous joints: q holds (cos, sin) for each
    return robot


def test_joint_positions_are_atan2_of_pinocchio_configuration(kinova):
    model = kinova.model
    V = _ramps(kinova.nv, 400, SEED)
    Q = _configurations(model, V)
    out = joint_positions(model, Q)
    A = out["values"]
    assert A.shape == (400, kinova.nv), f"seed {SEED}: one position per velocity coordinate, got {A.shape}"
    continuous = 0
    for j in range(1, model.njoints):
        jm = model.joints[j]
        col = jm.idx_v  # for this chain of 1-DoF joints the display column is the velocity index
        if jm.nq == 2 and jm.nv == 1:
            continuous += 1
            want = np.arctan2(Q[:, jm.idx_q + 1], Q[:, jm.idx_q])
            assert np.max(np.abs(_wrap(A[:, col] - want))) < 1e-12, f"seed {SEED}, joint {j}: not atan2(sin, cos)"
            # unwrapped: continuous in time, and the angle integrated from the neutral configuration
            assert np.max(np.abs(np.diff(A[:, col]))) < 1.0, f"seed {SEED}, joint {j}: angle jumps (not unwrapped)"
            shift = A[0, col] - V[0, col]
            assert abs(_wrap(shift)) < 1e-12, f"seed {SEED}, joint {j}"
            assert np.max(np.abs(A[:, col] - shift - V[:, col])) < 1e-9, f"seed {SEED}, joint {j}: unwrapped angle != the ramp"
            assert out["labels"][col] == f"joint {col + 1} position (rad)"
        else:
            assert np.array_equal(A[:, col], Q[:, jm.idx_q]), f"seed {SEED}, joint {j}: a revolute joint's q changed"
    assert continuous == 3


def test_joint_positions_anchor_picks_the_branch_of_the_truth(kinova):
    """An estimate starting across +-pi from the true angle is drawn next to it, not 2 pi away."""
    model = kinova.model
    j = next(j for j in range(1, model.njoints) if model.joints[j].nq == 2)
    col = model.joints[j].idx_v
    V = np.zeros((5, kinova.nv))
    V[:, col] = np.pi - 0.01
    truth = joint_positions(model, _configurations(model, V))["values"]
    V[:, col] = np.pi + 0.01  # atan2 gives -pi + 0.01 here
    est = joint_positions(model, _configurations(model, V), anchor=truth[0])["values"]
    assert abs(est[0, col] - truth[0, col] - 0.02) < 1e-12, (est[0, col], truth[0, col])


def test_joint_positions_without_continuous_joints_is_q():
    robot = wb.load_robot("ur5")
    rng = np.random.default_rng(SEED)
    Q = rng.uniform(-3, 3, (20, robot.nq))
    out = joint_positions(robot.model, Q)
    assert np.array_equal(out["values"], Q), f"seed {SEED}"
    assert out["labels"] == [f"joint {i + 1} position (rad)" for i in range(robot.nq)]


def _fake_result(robot, Q, Qr, observer):
    """A result with the signals run_figures draws (no closed-loop components: no force or state figures)."""
    N, n = len(Q), robot.nv
    z = np.zeros((N, n))
    x = {"q": Q, "qr": Qr, "qd": z, "qrd": z, "tau": z, "e": z}
    if observer:
        x.update({"qhat": Q, "qdhat": z, "ehat": z, "eq": z, "eqd": z})
    cl = SimpleNamespace(robot=robot, components={})
    return SimulationResult("kinova_test", np.linspace(0.0, 1.0, N), x, {"observer": observer or "none"}, {}, closed_loop=cl)


def _drawn(monkeypatch, res, folder):
    """{file name: (title, [(y label, [line y data, ...]), ...])} of the figures run_figures saves."""
    seen = {}
    original = matplotlib.figure.Figure.savefig

    def record(fig, fname, *a, **k):
        title = fig._suptitle.get_text() if fig._suptitle is not None else ""
        seen[str(fname).rsplit("/", 1)[-1]] = (title, [(ax.get_ylabel(), [ln.get_ydata() for ln in ax.get_lines()]) for ax in fig.axes])
        return original(fig, fname, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", record)
    monkeypatch.setenv("WORKBENCH_FIGURE_WORKERS", "1")  # recorded here: drawn in this process
    run_figures(res, folder)
    return seen


def test_positions_figure_plots_angles_in_rad(kinova, monkeypatch, tmp_path):
    V = _ramps(kinova.nv, 300, SEED + 1)
    Q = _configurations(kinova.model, V)
    Qr = _configurations(kinova.model, V + 0.05)
    seen = _drawn(monkeypatch, _fake_result(kinova, Q, Qr, None), tmp_path)
    title, panels = seen["positions.png"]
    assert len(panels) == kinova.nv, f"seed {SEED + 1}: {len(panels)} panels for {kinova.nv} joints"
    for i, (ylabel, lines) in enumerate(panels):
        assert ylabel == f"joint {i + 1} position (rad)", ylabel
        assert "coordinate" not in ylabel
        jm = next(kinova.model.joints[j] for j in range(1, kinova.model.njoints) if kinova.model.joints[j].idx_v == i)
        want = np.arctan2(Q[:, jm.idx_q + 1], Q[:, jm.idx_q]) if jm.nq == 2 else Q[:, jm.idx_q]
        true_line = np.asarray(lines[-1])  # drawn last: q (true)
        assert np.max(np.abs(_wrap(true_line - want))) < 1e-12, f"seed {SEED + 1}, panel {i}: not the joint angle"
        assert np.max(np.abs(true_line - V[:, i])) < 1e-9, f"seed {SEED + 1}, panel {i}: not unwrapped"
    vel_title, vel_panels = seen["velocities.png"]
    assert [p[0] for p in vel_panels] == [f"joint {i + 1} velocity (rad/s)" for i in range(kinova.nv)]


def test_observer_less_titles_say_no_observer(kinova, monkeypatch, tmp_path):
    Q = _configurations(kinova.model, np.zeros((50, kinova.nv)))
    seen = _drawn(monkeypatch, _fake_result(kinova, Q, Q, None), tmp_path)
    assert seen, "no figure saved"
    for name, (title, _) in seen.items():
        assert "(no observer)" in title and "(none)" not in title, (name, title)
    (tmp_path / "obs").mkdir()
    seen = _drawn(monkeypatch, _fake_result(kinova, Q, Q, "luenberger"), tmp_path / "obs")
    for name, (title, _) in seen.items():
        assert "(luenberger)" in title and "no observer" not in title, (name, title)
    assert observer_label({"observer": "none"}) == "no observer" and observer_label({}) == "no observer"
    assert observer_label({"observer": "chgo"}) == "chgo"
