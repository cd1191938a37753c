"""The benchmark registry: every entry's file exists and exposes run(out_dir).

Benchmarks are not run here (performance lives in bench/, never in timed tests);
this only keeps `workbench bench` from pointing at a missing or broken file.
"""
import inspect

import pytest

from workbench.bench import BENCHMARKS, load_bench_module


@pytest.mark.parametrize("name", sorted(BENCHMARKS))
def test_benchmark_entry_loads(name):
    mod = load_bench_module(BENCHMARKS[name].filename)
    assert callable(getattr(mod, "run", None)), name
    assert list(inspect.signature(mod.run).parameters)[0] == "out_dir", name


def test_unknown_benchmark_is_a_clean_error(tmp_path):
    from workbench.bench import run_benchmarks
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
    lib, size, secs, ops = pcpp._bundle_library(wb.load_robot("thesis-arm"), tmp_path)
    assert lib.exists() and size > 0 and set(ops) == set(pcpp.FUNCTIONS)
