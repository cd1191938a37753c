"""Loading robots at the Python API: known names, options, and bad input.

Every bad input raises :class:`workbench.WorkbenchError` with a one-line message
that names the problem; nothing else escapes.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import workbench as wb
from workbench import WorkbenchError
from workbench.model.robots import example_robot_data_dir

THESIS = ("thesis-arm", "thesis-arm-horizontal")

LINK = """  <link name="{name}">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="{m}"/>
      <inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>
    </inertial>
  </link>
"""


def urdf(joint_type="revolute", extra_joint="", m="1.0", ixx="0.1", ixy="0", iyy="0.1", izz="0.1", axis="0 0 1"):
    """A one-joint URDF with the given joint type and link-2 inertia."""
    limit = '<limit lower="-3" upper="3" effort="10" velocity="10"/>' if joint_type in ("revolute", "prismatic") else ""
    return (
        '<?xml version="1.0"?>\n<robot name="probe">\n  <link name="base_link"/>\n'
        f'  <joint name="j1" type="{joint_type}">\n    <parent link="base_link"/>\n    <child link="b1"/>\n'
        f'    <origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis xyz="{axis}"/>\n    {limit}\n{extra_joint}  </joint>\n'
        + LINK.format(name="b1", m=m, ixx=ixx, ixy=ixy, iyy=iyy, izz=izz)
        + "</robot>\n"
    )


MIMIC = """<?xml version="1.0"?>
<robot name="mimic">
  <link name="base_link"/>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="b1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/>
  </joint>
""" + LINK.format(name="b1", m=1, ixx=0.1, ixy=0, iyy=0.1, izz=0.1) + """  <joint name="j2" type="revolute">
    <parent link="b1"/><child link="b2"/><origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/>
    <mimic joint="j1" multiplier="1" offset="0"/>
  </joint>
""" + LINK.format(name="b2", m=1, ixx=0.1, ixy=0, iyy=0.1, izz=0.1) + "</robot>\n"


def _write(tmp_path, text, name="probe.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _raises(source, match, **kw):
    with pytest.raises(WorkbenchError, match=match) as info:
        wb.load_robot(source, **kw)
    msg = str(info.value)
    assert "\n" not in msg, f"message is not one line: {msg!r}"
    return msg


# ----------------------------------------------------------------------------
# bad input


def test_missing_file(tmp_path):
    msg = _raises(str(tmp_path / "nope.urdf"), "not found")
    assert "nope.urdf" in msg


def test_malformed_xml(tmp_path):
    _raises(_write(tmp_path, "<robot name='x'><link name='a'></robot>"), "malformed URDF")


def test_empty_file(tmp_path):
    _raises(_write(tmp_path, ""), "malformed URDF")


def test_root_not_robot(tmp_path):
    _raises(_write(tmp_path, "<model name='x'><link name='a'/></model>"), r"root element is <model>, expected <robot>")


def test_unknown_robot_name_lists_known():
    msg = _raises("no-such-robot", "unknown robot 'no-such-robot'")
    for name in wb.known_robots():
        assert name in msg, f"{name} missing from: {msg}"


@pytest.mark.parametrize("source", [3, None, 2.5, ["ur5"]])
def test_source_of_wrong_type(source):
    _raises(source, "robot source must be a URDF path or a name")


@pytest.mark.parametrize("jtype", ["floating", "planar"])
def test_floating_joint(tmp_path, jtype):
    msg = _raises(_write(tmp_path, urdf(jtype)), "floating-base models are not supported")
    assert "'j1'" in msg and jtype in msg


def test_mimic_joint(tmp_path):
    msg = _raises(_write(tmp_path, MIMIC), "mimic joint")
    assert "'j2'" in msg


def test_negative_mass(tmp_path):
    _raises(_write(tmp_path, urdf(m="-1.5")), r"link 'b1' has negative mass -1.5 kg")


def test_zero_mass_nonzero_inertia(tmp_path):
    _raises(_write(tmp_path, urdf(m="0")), r"link 'b1' has zero mass but a non-zero rotational inertia")


def test_non_psd_inertia(tmp_path):
    # eigenvalues of [[1, 2, 0], [2, 1, 0], [0, 0, 1]] are -1, 1, 3
    msg = _raises(_write(tmp_path, urdf(ixx="1", ixy="2", iyy="1", izz="1")), "not positive \\(semi\\)definite")
    assert "'b1'" in msg and "-1.0" in msg


def test_negative_diagonal_inertia(tmp_path):
    _raises(_write(tmp_path, urdf(ixx="-0.1")), "not positive \\(semi\\)definite")


def test_triangle_inequality(tmp_path):
    msg = _raises(_write(tmp_path, urdf(ixx="1", iyy="1", izz="3")), "triangle inequality")
    assert "'b1'" in msg


def test_triangle_inequality_equality_accepted(tmp_path):
    """A thin rod (Ixx + Izz = Iyy, Izz = 0) is physical: accepted."""
    robot = wb.load_robot(_write(tmp_path, urdf(ixx="0.1", iyy="0.1", izz="0")))
    assert robot.nv == 1


def test_non_numeric_mass(tmp_path):
    _raises(_write(tmp_path, urdf(m="heavy")), "malformed URDF .*link 'b1' inertial")


def test_incomplete_inertia(tmp_path):
    """urdfdom drops an <inertia> without all six attributes; Pinocchio would silently use I = 0."""
    text = urdf().replace('ixy="0" ', "")
    _raises(_write(tmp_path, text), "lacks the attribute\\(s\\) ixy")


@pytest.mark.parametrize("axis", ["0 0 0", "1 0", "nan 0 1", "a b c"])
def test_bad_axis(tmp_path, axis):
    _raises(_write(tmp_path, urdf(axis=axis)), "joint 'j1' has an invalid axis")


def test_unparseable_by_pinocchio(tmp_path):
    """Valid XML that urdfdom rejects (a revolute joint without limits)."""
    text = urdf().replace('<limit lower="-3" upper="3" effort="10" velocity="10"/>', "")
    _raises(_write(tmp_path, text), "Pinocchio cannot build a model")


def test_no_moving_joint(tmp_path):
    text = urdf("fixed").replace('<axis xyz="0 0 1"/>', "")
    _raises(_write(tmp_path, text), "has no moving joints")


def test_joint_moving_no_mass(tmp_path):
    text = urdf().replace(LINK.format(name="b1", m="1.0", ixx="0.1", ixy="0", iyy="0.1", izz="0.1"), '  <link name="b1"/>\n')
    assert "<inertial>" not in text
    _raises(_write(tmp_path, text), "joint 'j1' of robot 'probe' moves zero mass")


def test_unknown_tip_frame():
    msg = _raises("thesis-arm", "unknown tip frame 'hand'", tip="hand")
    assert "tip" in msg and "link2" in msg  # lists the frames


def test_tip_of_wrong_type():
    _raises("thesis-arm", "tip must be a frame name", tip=3)


@pytest.mark.parametrize("gravity", [[1.0, 2.0], [[0, 0, -9.81]], np.zeros(4)])
def test_wrong_gravity_shape(gravity):
    _raises("thesis-arm", "gravity must be a magnitude or a 3-vector, got shape", gravity=gravity)


@pytest.mark.parametrize("gravity", ["down", {"z": 1}])
def test_gravity_not_numeric(gravity):
    _raises("thesis-arm", "gravity must be a magnitude or a 3-vector", gravity=gravity)


@pytest.mark.parametrize("gravity", [float("nan"), [0, 0, float("inf")]])
def test_gravity_not_finite(gravity):
    _raises("thesis-arm", "gravity must be finite", gravity=gravity)


def test_unknown_parameterization():
    with pytest.raises(WorkbenchError, match="unknown parameterization 'point-masses' for robot 'ur5'"):
        wb.load_robot("ur5").symbolic("point-masses")


# ----------------------------------------------------------------------------
# options and defaults


def test_explicit_tip():
    robot = wb.load_robot("thesis-arm", tip="link1")
    assert robot.tip == "link1" and robot.model.frames[robot.tip_id].name == "link1"
    # J of the link-1 frame: joint 2 does not move it
    J = np.asarray(robot.symbolic().J([0.3, -0.7]))
    assert np.all(J[:, 1] == 0) and np.abs(J[:, 0]).max() > 0


def test_default_tip_of_thesis_arm():
    assert wb.load_robot("thesis-arm").tip == "tip"


@pytest.mark.parametrize("name", THESIS)
def test_default_gravity_thesis(name):
    np.testing.assert_array_equal(wb.load_robot(name).gravity, [0.0, 0.0, -9.8])


@pytest.mark.parametrize("name", [n for n in wb.known_robots() if n not in THESIS])
def test_default_gravity_others(name):
    np.testing.assert_array_equal(wb.load_robot(name).gravity, [0.0, 0.0, -9.81])


def test_gravity_magnitude_and_vector():
    np.testing.assert_array_equal(wb.load_robot("thesis-arm", gravity=3.5).gravity, [0, 0, -3.5])
    np.testing.assert_array_equal(wb.load_robot("thesis-arm", gravity=np.float64(2)).gravity, [0, 0, -2.0])
    vec = [1.0, -2.0, 0.5]
    robot = wb.load_robot("ur5", gravity=vec)
    np.testing.assert_array_equal(robot.gravity, vec)
    # and the symbolic g uses it: g == Pinocchio's at that gravity
    q = pin.integrate(robot.model, pin.neutral(robot.model), np.linspace(-1, 1, robot.nv))
    want = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    np.testing.assert_allclose(np.asarray(robot.symbolic().g(q)).ravel(), want, rtol=0, atol=1e-12)


def test_gravity_zero_gives_zero_g():
    robot = wb.load_robot("thesis-arm", gravity=0.0)
    assert np.all(np.asarray(robot.symbolic().g([0.4, 1.1])) == 0)


def test_name_aliases():
    assert wb.load_robot("UR5").name == "ur5"
    assert wb.load_robot("double-pendulum").name == "double_pendulum"
    assert wb.load_robot("thesis_arm").name == "thesis-arm"


def test_load_by_path_equals_load_by_name():
    by_name = wb.load_robot("thesis-arm")
    by_path = wb.load_robot(str(by_name.urdf), gravity=9.8)
    assert by_path.nq == by_name.nq and by_path.tip == by_name.tip
    np.testing.assert_array_equal(by_path.gravity, by_name.gravity)
    q = [0.2, -0.4]
    np.testing.assert_array_equal(np.asarray(by_path.symbolic().M(q)), np.asarray(by_name.symbolic().M(q)))


def test_example_robot_data_dir():
    d = example_robot_data_dir()
    assert d.is_dir() and (d / "ur_description").is_dir() and (d / "panda_description").is_dir()


def test_known_robots():
    names = wb.known_robots()
    assert names == sorted(names)
    expected = {"thesis-arm", "thesis-arm-horizontal", "ur3", "ur5", "ur10", "xarm7", "z1", "so100", "so101",
                "panda", "double_pendulum", "asr_twodof", "finger_edu", "a1", "solo12", "kinova"}
    assert set(names) == expected


@pytest.mark.parametrize("name", wb.known_robots())
def test_known_robot_matches_pinocchio(name):
    """nq, nv, joints as Pinocchio builds the same URDF (panda: fingers locked)."""
    robot = wb.load_robot(name)
    raw = pin.buildModelFromUrdf(str(robot.urdf))
    if name == "panda":
        assert raw.nv == 9 and robot.nq == 7 and robot.nv == 7
        assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    else:
        assert (robot.nq, robot.nv) == (raw.nq, raw.nv)
        assert robot.joint_names == list(raw.names)[1:]
    assert robot.model.existFrame(robot.tip) and robot.model.frames[robot.tip_id].name == robot.tip
    sym = robot.symbolic()
    assert (sym.nq, sym.nv) == (robot.nq, robot.nv)


@pytest.mark.parametrize("name", ["a1", "solo12"])
def test_legged_robots_fixed_base(name):
    robot = wb.load_robot(name)
    assert robot.nv == 12 and robot.nq == 12
    assert all("FreeFlyer" not in robot.model.joints[i].shortname() for i in range(1, robot.model.njoints))


def test_kinova_continuous_joints():
    robot = wb.load_robot("kinova")
    assert (robot.nq, robot.nv) == (9, 6)  # three continuous joints, q = (cos, sin)
