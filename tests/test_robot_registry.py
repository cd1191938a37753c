"""The robot registry: ``[tool.workbench.robots]`` of pyproject.toml, ``register_robot``, and
the ``point-masses`` parameterization a registry entry declares.

Independent routes: Pinocchio's numerics of the same URDF (loaded by path), and the
URDF's own numbers for the point-mass values.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

import workbench as wb
from workbench import WorkbenchError
from workbench.io import files as wbfiles
from workbench.model import robots as wbrobots
from workbench.cli import cli
from workbench.model.point_masses import point_mass_names, point_mass_values

SEED = 20260


def chain_urdf(masses, lengths, *, com_y=0.0, izz=0.0, axes=None, rpys=None):
    """A serial chain of point masses: joint i+1 at (l_i, 0, 0) of joint frame i, tip at (l_n, 0, 0)."""
    n = len(masses)
    axes = axes or ["0 0 1", "0 -1 0", "0 0 1", "0 1 0"] * n  # never x: a point mass on x would not move
    rpys = rpys or ["0 0 0", "0.3 0 0", "0 0.2 -0.1", "0.1 0.1 0.1"] * n
    out = ['<?xml version="1.0"?>', '<robot name="chain">', '  <link name="base_link"/>']
    parent, origin = "base_link", "0 0 0"
    for i in range(n):
        out += [
            f'  <joint name="j{i + 1}" type="revolute"><parent link="{parent}"/><child link="b{i + 1}"/>',
            f'    <origin xyz="{origin}" rpy="{rpys[i]}"/><axis xyz="{axes[i]}"/>',
            '    <limit lower="-3" upper="3" effort="10" velocity="10"/></joint>',
            f'  <link name="b{i + 1}"><inertial><origin xyz="{lengths[i]} {com_y if i == n - 1 else 0} 0"/>'
            f'<mass value="{masses[i]}"/><inertia ixx="{izz if i == 0 else 0}" ixy="0" ixz="0" iyy="{izz if i == 0 else 0}" iyz="0" '
            f'izz="{izz if i == 0 else 0}"/>'
            "</inertial></link>",
        ]
        parent, origin = f"b{i + 1}", f"{lengths[i]} 0 0"
    out += [
        f'  <joint name="tip_joint" type="fixed"><parent link="{parent}"/><child link="tip"/>'
        f'<origin xyz="{lengths[-1]} 0 0" rpy="0 0.4 0"/></joint>',
        '  <link name="tip"/>',
        "</robot>",
    ]
    return "\n".join(out) + "\n"


@pytest.fixture
def registered(monkeypatch):
    """An empty run-time registry, restored afterwards."""
    monkeypatch.setattr(wbrobots, "_REGISTERED", {})
    return wbrobots._REGISTERED


@pytest.fixture
def project(tmp_path, monkeypatch):
    """A project root in tmp_path whose pyproject.toml the test writes (``project(text)``)."""
    monkeypatch.setattr(wbfiles, "project_root", lambda: tmp_path)
    (tmp_path / "urdf").mkdir()
    (tmp_path / "urdf" / "arm3.urdf").write_text(chain_urdf([1.5, 1.0, 0.5], [0.4, 0.3, 0.2]))

    def write(table):
        (tmp_path / "pyproject.toml").write_text("[tool.workbench]\nstudy = \"x\"\n\n[tool.workbench.robots]\n" + table)
        wbfiles._CONFIG_CACHE.clear()
        return tmp_path

    yield write
    wbfiles._CONFIG_CACHE.clear()


def _pin_values(model, q, v, a, tip_id):
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(model, model.createData(), q, v, np.zeros(model.nv))
    tau = pin.rnea(model, model.createData(), q, v, a)
    J = pin.computeFrameJacobian(model, model.createData(), q, tip_id, pin.LOCAL_WORLD_ALIGNED)
    return M, h, tau, np.asarray(J).reshape(6, model.nv)


# ----------------------------------------------------------------------------
# the project's table


def test_project_table_declares_the_arms_of_this_project():
    table = wbrobots.project_robots()
    for name in ("thesis-arm", "thesis-arm-horizontal"):
        r = wb.load_robot(name)
        assert r.parameterization == "point-masses" and r.parameterizations() == ["inertial", "point-masses"]
        np.testing.assert_array_equal(r.gravity, [0.0, 0.0, -9.8])
        assert r.urdf == wbfiles.project_root() / table[name].shown
    assert wb.load_robot("ur5").parameterization is None


def test_project_table_robot_matches_pinocchio(project):
    project('arm3 = { urdf = "urdf/arm3.urdf", gravity = [0.5, -1.0, -9.0], parameterization = "point-masses", note = "three" }\n')
    assert "arm3" in wb.known_robots() and "ur5" in wb.known_robots()
    r = wb.load_robot("ARM3")
    assert r.name == "arm3" and r.note == "three" and r.parameterization == "point-masses"
    np.testing.assert_array_equal(r.gravity, [0.5, -1.0, -9.0])
    raw = pin.buildModelFromUrdf(str(r.urdf))
    raw.gravity = pin.Motion(np.array([0.5, -1.0, -9.0]), np.zeros(3))
    Q, V, A = r.random_state(SEED, 5)
    sym = r.symbolic()
    for k in range(Q.shape[1]):
        q, v, a = Q[:, k], V[:, k], A[:, k]
        M, h, tau, J = _pin_values(raw, q, v, a, r.tip_id)
        np.testing.assert_allclose(np.asarray(sym.M(q)), M, atol=1e-12, err_msg=f"seed {SEED}, state {k}")
        np.testing.assert_allclose(np.asarray(sym.h(q, v)).ravel(), h, atol=1e-11, err_msg=f"seed {SEED}, state {k}")
        np.testing.assert_allclose(np.asarray(sym.J(q)), J, atol=1e-12, err_msg=f"seed {SEED}, state {k}")


def test_derive_cli_uses_the_declared_parameterization(project):
    import json

    root = project('arm2 = { urdf = "urdf/arm2.urdf", parameterization = "point-masses" }\n'
                   'arm2-plain = { urdf = "urdf/arm2.urdf" }\n')
    (root / "urdf" / "arm2.urdf").write_text(chain_urdf([1.5, 1.0], [0.4, 0.3], rpys=["0 0 0", "0 0 0"], axes=["0 0 1"] * 2))
    res = CliRunner().invoke(cli, ["derive", "--robot", "arm2", "--json"])
    assert res.exit_code == 0, res.output
    closed = json.loads(res.output)["closed_forms"]
    assert closed["parameters"] == list(point_mass_names(2))
    import sympy as sp

    m1, m2, l1, l2, q2 = sp.symbols("m1 m2 l1 l2 q2")
    M11 = sp.sympify(closed["functions"]["M"]["entries"][0][0])
    assert sp.simplify(M11 - (m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * sp.cos(q2)))) == 0, M11
    res = CliRunner().invoke(cli, ["derive", "--robot", "arm2-plain", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["closed_forms"]["parameters"] == []


BAD_ENTRIES = [
    ('arm = { urdf = "urdf/arm3.urdf", gravty = 9.8 }', "'arm': unknown key(s) gravty"),
    ('arm = { gravity = 9.8 }', "'arm': 'urdf' must be a path"),
    ('arm = { urdf = 3 }', "'arm': 'urdf' must be a path"),
    ('arm = { urdf = "/abs/arm3.urdf" }', "'arm': 'urdf' must be relative"),
    ('arm = { urdf = "urdf/arm3.urdf", gravity = "down" }', "'arm': 'gravity' must be a magnitude or a 3-vector"),
    ('arm = { urdf = "urdf/arm3.urdf", gravity = [0, 9.8] }', "'arm': 'gravity' must be a magnitude or a 3-vector"),
    ('arm = { urdf = "urdf/arm3.urdf", parameterization = "thesis" }', "'arm': 'parameterization': unknown parameterization 'thesis'"),
    ('arm = { urdf = "urdf/arm3.urdf", note = 1 }', "'arm': 'note' must be a string"),
    ('arm = { urdf = "urdf/arm3.urdf", lock = "j1" }', "'arm': 'lock' must be a list"),
    ('arm = "urdf/arm3.urdf"', "'arm' must be a table"),
    ('UR5 = { urdf = "urdf/arm3.urdf" }', "'UR5': the name is already taken by robot 'ur5'"),
]


@pytest.mark.parametrize("table,match", BAD_ENTRIES, ids=[m for _, m in BAD_ENTRIES])
def test_bad_table_entry_is_one_line_naming_the_key(project, table, match):
    project(table + "\n")
    with pytest.raises(WorkbenchError) as info:
        wb.load_robot("ur5")
    msg = str(info.value)
    assert match in msg and "[tool.workbench.robots]" in msg and "\n" not in msg, msg
    res = CliRunner().invoke(cli, ["derive", "--robot", "arm"])
    assert res.exit_code == 2 and "Traceback" not in res.output and match in res.output, res.output


def test_table_entry_with_a_missing_urdf_names_the_robot_and_the_relative_path(project, tmp_path):
    project('arm = { urdf = "urdf/nope.urdf" }\n')
    with pytest.raises(WorkbenchError) as info:
        wb.load_robot("arm")
    msg = str(info.value)
    assert msg == "URDF of robot 'arm' not found: urdf/nope.urdf (relative to the project root)", msg
    assert str(tmp_path) not in msg


def test_no_table_means_example_robot_data_only(project, tmp_path):
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    wbfiles._CONFIG_CACHE.clear()
    assert "thesis-arm" not in wb.known_robots() and "ur5" in wb.known_robots()
    with pytest.raises(WorkbenchError, match="unknown robot 'thesis-arm'"):
        wb.load_robot("thesis-arm")


# ----------------------------------------------------------------------------
# register_robot


def test_register_robot(registered, tmp_path):
    p = tmp_path / "arm3.urdf"
    p.write_text(chain_urdf([1.5, 1.0, 0.5], [0.4, 0.3, 0.2]))
    assert wb.register_robot("my_arm", p, gravity=9.0, parameterization="point-masses", note="mine") == "my_arm"
    r = wb.load_robot("my-arm")
    assert r.name == "my_arm" and r.note == "mine" and "my_arm" in wb.known_robots()
    np.testing.assert_array_equal(r.gravity, [0.0, 0.0, -9.0])
    assert point_mass_values(r) == {"m1": 1.5, "m2": 1.0, "m3": 0.5, "l1": 0.4, "l2": 0.3, "l3": 0.2, "g": 9.0}
    # registering again replaces; the explicit gravity of load_robot still wins
    wb.register_robot("MY_ARM", p)
    assert list(registered) == ["MY_ARM"]
    r = wb.load_robot("my_arm", gravity=1.0)
    assert r.parameterization is None
    np.testing.assert_array_equal(r.gravity, [0.0, 0.0, -1.0])


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"name": "ur5"}, "already taken by robot 'ur5'"),
        ({"name": "Thesis_Arm"}, "already taken by robot 'thesis-arm'"),
        ({"name": "a/b"}, "a robot name must be"),
        ({"urdf": "no/such.urdf"}, "URDF file not found: no/such.urdf"),
        ({"gravity": [1, 2]}, "'gravity' must be a magnitude or a 3-vector"),
        ({"parameterization": "thesis"}, "unknown parameterization 'thesis'; known: point-masses"),
    ],
)
def test_register_robot_bad_input(registered, tmp_path, kw, match):
    p = tmp_path / "arm.urdf"
    p.write_text(chain_urdf([1.0, 1.0], [0.5, 0.5]))
    args = {"name": "arm", "urdf": p, **kw}
    with pytest.raises(WorkbenchError, match=match) as info:
        wb.register_robot(args.pop("name"), args.pop("urdf"), **args)
    assert "\n" not in str(info.value)
    assert not registered


# ----------------------------------------------------------------------------
# the point-masses parameterization, n joints


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_point_masses_at_the_urdf_values_equal_pinocchio(registered, tmp_path, n):
    rng = np.random.default_rng(SEED + n)
    masses = np.round(rng.uniform(0.5, 3.0, n), 3).tolist()
    lengths = np.round(rng.uniform(0.2, 1.0, n), 3).tolist()
    p = tmp_path / f"chain{n}.urdf"
    p.write_text(chain_urdf(masses, lengths))
    wb.register_robot(f"chain{n}", p, gravity=[0.3, -0.2, -9.7], parameterization="point-masses")
    r = wb.load_robot(f"chain{n}")
    vals = point_mass_values(r)
    names = point_mass_names(n)
    assert list(vals) == list(names) and [vals[f"m{i + 1}"] for i in range(n)] == masses
    assert [vals[f"l{i + 1}"] for i in range(n)] == lengths
    symt = r.symbolic("point-masses")
    assert list(symt.parameter_names) == list(names)
    pv = [vals[k] for k in names]
    raw = pin.buildModelFromUrdf(str(p))
    raw.gravity = r.model.gravity
    Q, V, A = r.random_state(SEED + 10 * n, 6)
    for k in range(Q.shape[1]):
        q, v, a = Q[:, k], V[:, k], A[:, k]
        M, h, tau, J = _pin_values(raw, q, v, a, r.tip_id)
        msg = f"n={n}, seed {SEED + 10 * n}, state {k}"
        np.testing.assert_allclose(np.asarray(symt.M(q, *pv)), M, atol=1e-12, err_msg=msg)
        np.testing.assert_allclose(np.asarray(symt.h(q, v, *pv)).ravel(), h, atol=1e-11, err_msg=msg)
        np.testing.assert_allclose(np.asarray(symt.tau(q, v, a, *pv)).ravel(), tau, atol=1e-11, err_msg=msg)
        np.testing.assert_allclose(np.asarray(symt.J(q, *pv)), J, atol=1e-12, err_msg=msg)
    # the symbols are live: doubling every mass doubles M (point masses: M is linear in m)
    q = Q[:, 0]
    doubled = [2 * x if k.startswith("m") else x for k, x in zip(names, pv)]
    np.testing.assert_allclose(np.asarray(symt.M(q, *doubled)), 2 * np.asarray(symt.M(q, *pv)), rtol=1e-13)


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"com_y": 0.1}, "body 3 of robot 'bad' to be a point mass"),
        ({"izz": 0.01}, "body 1 of robot 'bad' to be a point mass"),
    ],
)
def test_point_masses_refuse_a_urdf_of_another_form(registered, tmp_path, kw, match):
    p = tmp_path / "bad.urdf"
    p.write_text(chain_urdf([1.0, 1.0, 1.0], [0.5, 0.4, 0.3], **kw))
    wb.register_robot("bad", p, parameterization="point-masses")
    r = wb.load_robot("bad")
    with pytest.raises(WorkbenchError, match=match):
        r.symbolic("point-masses")


def test_point_masses_refuse_an_offset_joint(registered, tmp_path):
    text = chain_urdf([1.0, 1.0], [0.5, 0.4]).replace('<origin xyz="0.5 0 0" rpy="0.3 0 0"/>', '<origin xyz="0.5 0.1 0" rpy="0.3 0 0"/>')
    assert "0.5 0.1 0" in text
    p = tmp_path / "off.urdf"
    p.write_text(text)
    wb.register_robot("off", p, parameterization="point-masses")
    with pytest.raises(WorkbenchError, match="needs joint 2 on the x axis of its joint frame; robot 'off'"):
        wb.load_robot("off").symbolic("point-masses")


def test_undeclared_parameterization_is_refused():
    with pytest.raises(WorkbenchError, match="unknown parameterization 'point-masses' for robot 'panda'"):
        wb.load_robot("panda").symbolic("point-masses")
