"""The benchmark registry: every entry's file exists and exposes run(out_dir).

Benchmarks are not run here (performance lives in bench/, never in timed tests);
this only keeps `workbench bench` from pointing at a missing or broken file.
"""
import inspect

import pytest

from workbench.cli.bench import BENCHMARKS, load_bench_module


@pytest.mark.parametrize("name", sorted(BENCHMARKS))
def test_benchmark_entry_loads(name):
    mod = load_bench_module(BENCHMARKS[name].filename)
    assert callable(getattr(mod, "run", None)), name
    assert list(inspect.signature(mod.run).parameters)[0] == "out_dir", name


def test_unknown_benchmark_is_a_clean_error(tmp_path):
    from workbench.cli.bench import run_benchmarks
    from workbench.errors import WorkbenchError

    with pytest.raises(WorkbenchError, match="unknown benchmark"):
        run_benchmarks(tmp_path, only=["nope"])


def test_benchmarks_follow_the_api(tmp_path):
    """The code paths of the benchmarks that call the workbench API, on a 2-joint chain (seconds):
    a benchmark that drifts from the API fails here, not in `workbench bench`."""
    import workbench as wb

    growth = load_bench_module("bench_growth.py")
    w = growth.build_whole_bundle("chain2", tmp_path)
    assert w.get("gcc_ok") is True and "forward_dynamics" in w["functions"], w
    b = growth.build_model_bundle("chain2", tmp_path, opts=("-O1",))
    assert b["c_bytes"] > 0 and "aba_derivatives" in b["ops"]
    pcpp = load_bench_module("bench_pinocchio_cpp.py")
    robot = wb.load_robot("thesis-arm")
    libs, size, secs, ops = pcpp._bundle_libraries(robot, tmp_path)
    assert all(lib.exists() for lib in libs.values()) and size > 0 and set(ops) == set(pcpp.FUNCTIONS)
    pcpp._write_model(robot.model, tmp_path / "model.txt")
    lines = (tmp_path / "model.txt").read_text().splitlines()
    assert len(lines) == robot.model.njoints and all(len(ln.split()) == 1 + 1 + 3 + 9 + 3 + 1 + 3 + 9 for ln in lines[1:])


def test_bench_step_code_path(tmp_path):
    """bench_step's Python side on the 2-joint thesis arm (seconds): the bundle's controller_step.o at
    the bundle's flags, the gains read from its p layout, the states file; the C++ side (minutes to
    build once against Pinocchio) runs only in `workbench bench --only step`."""
    import numpy as np

    import workbench as wb

    step = load_bench_module("bench_step.py")
    d = wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=60.0, Kd=12.0), observer=wb.observers.luenberger(),
                  horizon=1.0, name="thesis_arm_pd_gravity_luenberger")
    obj, sec, (Kp, Kd, L), facts = step.step_object(d, tmp_path)
    assert obj.exists() and facts["controller_step_c_bytes"] > 0
    assert np.allclose(Kp, 60.0) and np.allclose(Kd, 12.0) and L.shape == (4, 2)
    assert np.allclose(L, np.vstack([200.0 * np.eye(2), 1e4 * np.eye(2)]))
    rows = step._states(d, 5, step.SEED)
    assert rows.shape == (5, 1 + 2 + 2 + 2 + 2 + 2 + 4)
    step._write_states(tmp_path / "states.txt", rows, np.asarray(sec["p0"]), Kp, Kd, L, 2, 2)
    lines = (tmp_path / "states.txt").read_text().splitlines()
    assert lines[0].split()[:4] == ["5", "2", "2", str(len(sec["p0"]))] and len(lines) == 1 + 4 + 5
    with pytest.raises(RuntimeError, match="hand-written law"):
        step.step_object(d.with_changes(controller=wb.controllers.computed_torque()), tmp_path / "ct")
