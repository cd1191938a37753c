"""Shared fixtures: parametrization of :class:`reference_models.ModelVsPinocchio`."""
from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

_HERE = Path(__file__).resolve().parent
for _p in (str(_HERE), str(_HERE.parent)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import pytest  # noqa: E402


def pytest_generate_tests(metafunc):
    """Parametrize ``ref`` over the class's ``REFERENCES`` and ``fname`` over the Functions."""
    cls = metafunc.cls
    refs = getattr(cls, "REFERENCES", None) if cls is not None else None
    if refs is None:
        return
    if "ref" in metafunc.fixturenames:
        metafunc.parametrize("ref", refs, ids=[r.name for r in refs])
    if "fname" in metafunc.fixturenames:
        from reference_models import FUNCTIONS

        metafunc.parametrize("fname", FUNCTIONS)


@pytest.fixture(scope="session")
def loaded(tmp_path_factory):
    """``loaded(ref) -> (robot, sym, states)``, built once per reference."""
    from reference_models import random_states

    cache = {}
    tmpdir = tmp_path_factory.mktemp("reference_urdfs")

    def get(ref):
        key = (ref.name, ref.seed)
        if key not in cache:
            robot = ref.load(tmpdir)
            cache[key] = (robot, robot.symbolic(), random_states(robot.model, ref.nstates, ref.seed))
        return cache[key]

    return get
