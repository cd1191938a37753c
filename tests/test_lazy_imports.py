"""Imports stay lazy (issue 28): ``import workbench``, ``workbench --help`` and a data-only
simulation load none of the heavy libraries they do not use. Each case runs in a fresh
interpreter and reads its ``sys.modules`` (the independent route: what Python loaded)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

#: Libraries only some commands need (figures, sweeps, the MuJoCo plant, closed forms).
HEAVY = ("matplotlib", "pandas", "dask", "distributed", "mujoco", "sympy")

DESIGN = '''
import workbench as wb

def design():
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=[40.0, 30.0], Kd=8.0), horizon=0.2, q0=[0.3, 0.2])
'''


def _loaded(code, cwd=None):
    """The top-level modules loaded after running ``code`` in a fresh interpreter."""
    tail = "\nimport sys, json\nprint('MODULES=' + json.dumps(sorted({m.split('.')[0] for m in sys.modules})))\n"
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    p = subprocess.run([sys.executable, "-c", code + tail], capture_output=True, text=True, timeout=600, cwd=cwd, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    line = next(ln for ln in p.stdout.splitlines() if ln.startswith("MODULES="))
    return set(json.loads(line[len("MODULES="):]))


def test_import_workbench_is_lazy():
    mods = _loaded("import workbench")
    assert not mods & set(HEAVY), sorted(mods & set(HEAVY))


@pytest.mark.parametrize("argv", [["--help"], ["simulate", "--help"], ["sweep", "--help"]])
def test_cli_help_is_lazy(argv):
    mods = _loaded(f"from workbench.cli import main\nmain({argv!r})")
    assert not mods & set(HEAVY), (argv, sorted(mods & set(HEAVY)))


def test_data_only_simulation_imports_no_plotting(tmp_path):
    """``wb.simulate(design, out, figures=False)`` writes the data and imports no matplotlib; the
    same run with figures drawn here (``WORKBENCH_FIGURE_WORKERS=1``) does import it (the check can
    fail; with drawing processes it is they that import it, tests/test_figures_parallel.py)."""
    (tmp_path / "d.py").write_text(DESIGN)
    run = ("import workbench as wb\nd = wb.load_design('d.py')\n"
           "r = wb.simulate(d, 'out', figures={figures})\nassert r.summary['backend'] in ('c', 'vm')\n")
    mods = _loaded(run.format(figures=False), cwd=tmp_path)
    assert not mods & set(HEAVY), sorted(mods & set(HEAVY))
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [".workbench-output.json", "summary.json",
                                                                     "trajectory.csv"]
    serial = "import os\nos.environ['WORKBENCH_FIGURE_WORKERS'] = '1'\n" + run.format(figures=True).replace("'out'", "'out2'")
    assert "matplotlib" in _loaded(serial, cwd=tmp_path)
    assert (tmp_path / "out2" / "positions.png").is_file()


def test_declaring_claims_does_not_load_flint():
    """A design file imports ``workbench.claims`` to declare its claims; python-flint (the checker's
    ball and exact arithmetic) loads when a claim is checked, not on ``workbench simulate``."""
    mods = _loaded("import workbench.claims\nfrom workbench.claims import Cond, Condition, Domain, Identity")
    assert "flint" not in mods
    assert "flint" in _loaded("from workbench.claims.arb_backend import arb_of\nprint(arb_of(0.1))")
