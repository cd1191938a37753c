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
