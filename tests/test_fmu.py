"""``workbench fmu``: the controller and plant FMUs checked in real FMI importers (FMPy, libcosim)
against the workbench's own sampled-data run of the same design.

The design is small and has everything the plant FMU must carry: the thesis arm (2 joints), PD +
gravity fed by a Luenberger observer (discrete state z), a sinusoidal reference, a step disturbance
inside the horizon (a break the plant FMU stops at), 10 % model error and a torque saturation that
binds at the start.
"""
from __future__ import annotations

import shutil
import warnings
import zipfile

import casadi as ca
import numpy as np
import pytest
from click.testing import CliRunner

import workbench as wb
from workbench.cli import cli

fmpy = pytest.importorskip("fmpy", reason="the FMU checks need an FMI importer: pip install fmpy (the test extra)")

RATE = 500.0
DT = 1.0 / RATE
DESIGN_SRC = """import workbench as wb


def design():
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), observer=wb.observers.luenberger(),
                     reference=wb.references.sinusoid(amplitude=0.3, omega=2.0),
                     disturbance=wb.disturbances.step(amplitude=2.0, t_on=0.051), uncertainty=0.1, saturation=20.0,
                     horizon=0.1, grid_step=0.001, name="pd_fmu"{extra})
"""


def _design(extra=""):
    ns = {}
    exec(DESIGN_SRC.format(extra=extra), ns)  # the same text the CLI tests load from a file
    return ns["design"]()


@pytest.fixture(scope="module")
def design():
    return _design()


@pytest.fixture(scope="module")
def fmus(design, tmp_path_factory):
    out = tmp_path_factory.mktemp("fmu") / "out"
    return wb.export_fmu(design, out, rate=RATE, method="euler")


@pytest.fixture(scope="module")
def sampled(design):
    return {d: wb.simulate(design, sampling={"rate": RATE, "method": "euler", "delay": d}).samples for d in (0, 1)}


def _cosim():
    from workbench.fmu import cosim

    return cosim


def test_files_and_validation(fmus):
    from fmpy.validation import validate_fmu

    assert sorted(p.name for p in fmus.values()) == ["pd_fmu_controller.fmu", "pd_fmu_plant.fmu"]
    for kind, path in fmus.items():
        assert validate_fmu(str(path)) == [], kind
        names = zipfile.ZipFile(path).namelist()
        ident = f"pd_fmu_{kind}"
        assert f"binaries/linux64/{ident}.so" in names, names
        for f in ("fmi2_glue.c", "model.c", "config.h", "glue.h", "fmi2Functions.h", "buildDescription.xml",
                  "LICENSE-FMI.txt"):
            assert f"sources/{f}" in names, (kind, f)
    md = fmpy.read_model_description(str(fmus["controller"]))
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    v = {x.name: x for x in md.modelVariables}
    for name in ("y[1]", "yd[2]", "qr[1]", "qrd[2]", "qrdd[1]"):
        assert v[name].causality == "input", name
    assert v["tau[1]"].causality == "output" and v["tau[2]"].variability == "discrete"
    assert v["controller.Kp[1]"].causality == "parameter" and v["controller.Kp[1]"].variability == "tunable"
    assert float(v["controller.Kp[1]"].start) == 30.0 and v["observer.L[1]"].variability == "tunable"
    assert v["period"].variability == "fixed" and float(v["period"].start) == DT
    assert v["z.qhat[1]"].causality == "local" and v["z.qhat[1]"].variability == "discrete"
    # the torque reads the observer's estimate (in z) and the reference: it depends on qr and qrd, not on y
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps["tau[1]"] == ["qr[1]", "qrd[1]"], deps
    mp = fmpy.read_model_description(str(fmus["plant"]))
    assert mp.modelExchange is not None and md.modelExchange is not None  # both have both interfaces
    # no feedthrough: each output depends on no input (in Model Exchange it is a state, depending on itself)
    deps = {u.variable.name: [x.name for x in u.dependencies] for u in mp.outputs}
    assert deps == {n: [n] for n in ("q[1]", "q[2]", "qd[1]", "qd[2]")}, deps
    assert [d.variable.name for d in mp.derivatives] == ["der(q[1])", "der(q[2])", "der(qd[1])", "der(qd[2])"]
    assert [x.name for x in mp.derivatives[0].dependencies] == ["qd[1]"]


def test_own_master_equals_the_sampled_run(design, fmus, sampled):
    """FMPy's FMU2Slave, the torque read after the inputs at t_k are set: the sampled run with delay 0."""
    s = sampled[0]
    K = s["t"].size
    r = _cosim().closed_loop_fmpy(fmus["controller"], fmus["plant"], design, RATE, K)
    err = np.max(np.abs(r["q"] - s["y"]))
    assert err < 1e-6, err
    assert np.max(np.abs(r["tau"] - s["tau_c"])) < 1e-6
    # the comparison can fail: the delay-1 run is far away
    assert np.max(np.abs(r["q"] - sampled[1]["y"])) > 1e-4


def test_simulate_fmu_drives_each_fmu(design, fmus, sampled):
    """fmpy.simulate_fmu on each FMU, its inputs the sampled run's: the controller gives its torques,
    the plant its configurations (FMPy samples the outputs after each step, before the next inputs:
    the controller's then hold the last period's torque)."""
    s = sampled[0]
    K = s["t"].size
    R = _cosim().reference_samples(design, s["t"])
    cols = [(f"{n}[{i + 1}]", n, i) for n in ("y", "yd") for i in range(2)]
    names = [c[0] for c in cols] + [f"{n}[{i + 1}]" for n in ("qr", "qrd", "qrdd") for i in range(2)]
    data = np.column_stack([s["y"][:, 0], s["y"][:, 1], s["yd"][:, 0], s["yd"][:, 1], R])
    inp = np.array([tuple([t, *row]) for t, row in zip(s["t"], data)], dtype=[("time", float)] + [(n, float) for n in names])
    res = fmpy.simulate_fmu(str(fmus["controller"]), stop_time=(K - 1) * DT, output_interval=DT, input=inp,
                            output=["tau[1]", "tau[2]"])
    tau = np.column_stack([res["tau[1]"], res["tau[2]"]])
    assert tau.shape[0] == K
    assert np.max(np.abs(tau[0] - s["tau_c"][0])) < 1e-9
    assert np.max(np.abs(tau[1:] - s["tau_c"][:-1])) < 1e-9
    tin = np.array([(t, a, b) for t, (a, b) in zip(s["t"], s["tau"])], dtype=[("time", float), ("tau[1]", float),
                                                                            ("tau[2]", float)])
    res = fmpy.simulate_fmu(str(fmus["plant"]), fmi_type="CoSimulation", stop_time=(K - 1) * DT, output_interval=DT,
                            input=tin, output=["q[1]", "q[2]"])
    q = np.column_stack([res["q[1]"], res["q[2]"]])
    assert np.max(np.abs(q - s["y"])) < 1e-6, np.max(np.abs(q - s["y"]))


def test_controller_model_exchange_in_fmpy(design, fmus, sampled):
    """The controller's Model Exchange interface: a time event at every sample, where the step runs on
    the inputs of t_k; FMPy's ME loop driven by the sampled run's readings gives its torques exactly."""
    s = sampled[0]
    K = s["t"].size
    R = _cosim().reference_samples(design, s["t"])
    names = ["y[1]", "y[2]", "yd[1]", "yd[2]"] + [f"{n}[{i + 1}]" for n in ("qr", "qrd", "qrdd") for i in range(2)]
    data = np.column_stack([s["y"], s["yd"], R])
    inp = np.array([(t, *row) for t, row in zip(s["t"], data)], dtype=[("time", float)] + [(n, float) for n in names])
    res = fmpy.simulate_fmu(str(fmus["controller"]), fmi_type="ModelExchange", stop_time=(K - 1) * DT,
                            output_interval=DT, input=inp, output=["tau[1]", "tau[2]"])
    tau = np.column_stack([res["tau[1]"], res["tau[2]"]])
    at = [np.flatnonzero(np.abs(res["time"] - t) < 1e-12)[-1] for t in s["t"]]  # after the event at t_k
    err = np.max(np.abs(tau[at] - s["tau_c"]))
    assert err < 1e-9, err
    mid = [np.flatnonzero(np.abs(res["time"] - t) < 1e-12)[0] for t in s["t"][1:]]  # before the event: held
    assert np.max(np.abs(tau[mid] - s["tau_c"][:-1])) < 1e-9


def test_plant_model_exchange_in_fmpy(fmus, sampled):
    """The plant's Model Exchange interface, integrated by FMPy's CVode (the input torque a step signal,
    the disturbance's break a time event): its q at the samples is the sampled run's."""
    s = sampled[0]
    K = s["t"].size
    rows = []
    for k, t in enumerate(s["t"]):
        if k:
            rows.append((t, *s["tau"][k - 1]))  # a step of the held torque at t_k: an input event
        rows.append((t, *s["tau"][k]))
    tin = np.array(rows, dtype=[("time", float), ("tau[1]", float), ("tau[2]", float)])
    res = fmpy.simulate_fmu(str(fmus["plant"]), fmi_type="ModelExchange", stop_time=(K - 1) * DT, output_interval=DT,
                            input=tin, output=["q[1]", "q[2]"], relative_tolerance=1e-10)
    q = np.column_stack([res["q[1]"], res["q[2]"]])
    at = [np.flatnonzero(np.abs(res["time"] - t) < 1e-12)[-1] for t in s["t"]]  # after the event at t_k
    err = np.max(np.abs(q[at] - s["y"]))
    assert err < 1e-6, err


def test_libcosim_is_the_sampled_run_with_one_sample_delay(design, fmus, sampled):
    pytest.importorskip("libcosimpy", reason="the second importer: pip install libcosimpy (the test extra)")
    K = sampled[1]["t"].size
    r = _cosim().closed_loop_libcosim(fmus["controller"], fmus["plant"], design, RATE, K)
    err = np.max(np.abs(r["q"] - sampled[1]["y"]))
    assert err < 1e-6, err
    assert np.max(np.abs(r["tau"][1:] - sampled[1]["tau_c"][:-1])) < 1e-6
    assert np.max(np.abs(r["q"] - sampled[0]["y"])) > 1e-4  # not the delay-0 run


def test_rebuilt_from_sources_gives_the_same_results(design, fmus, sampled, tmp_path):
    """binaries/ removed, FMPy rebuilds each FMU from sources/ (its CMake project, buildDescription.xml)."""
    from fmpy.build import build_platform_binary

    dirs = {}
    for kind, path in fmus.items():
        d = tmp_path / kind
        with zipfile.ZipFile(path) as zf:
            zf.extractall(d)
        shutil.rmtree(d / "binaries")
        build_platform_binary(d)
        assert (d / "binaries" / "linux64" / f"pd_fmu_{kind}.so").is_file()
        dirs[kind] = d
    cs = _cosim()
    c = cs.FmuSlave(dirs["controller"], unzipdir=str(dirs["controller"]))
    p = cs.FmuSlave(dirs["plant"], unzipdir=str(dirs["plant"]))
    K = sampled[0]["t"].size
    r = cs.closed_loop_fmpy(c, p, design, RATE, K)
    c.close()
    p.close()
    assert np.max(np.abs(r["q"] - sampled[0]["y"])) < 1e-6


def _slave(path):
    return _cosim().FmuSlave(path)


def test_step_sizes_state_and_parameters(design, fmus):
    """Whole periods only; m periods = m single steps with the inputs held; FMU state round trip
    (in memory and serialized); a tunable gain changes the torque."""
    from fmpy.fmi1 import FMICallException

    a, b = _slave(fmus["controller"]), _slave(fmus["controller"])
    vin = a.refs("y", "yd", "qr", "qrd", "qrdd")
    u = list(np.linspace(0.1, 1.0, len(vin)))
    for s in (a, b):
        s.fmu.setReal(vin, u)
    with pytest.raises(FMICallException):
        a.fmu.doStep(0.0, 1.5 * DT)
    a.close()
    a = _slave(fmus["controller"])
    a.fmu.setReal(vin, u)
    a.fmu.doStep(0.0, 3 * DT)
    for k in range(3):
        b.fmu.doStep(k * DT, DT)
    vt = a.refs("tau")
    vz = [a.vr[n] for n in a.vr if n.startswith("z.")]
    za, zb = np.array(a.fmu.getReal(vz)), np.array(b.fmu.getReal(vz))
    assert np.allclose(za, zb, rtol=0, atol=1e-15) and np.any(za != 0), (za, zb)
    st = b.fmu.getFMUstate()
    ser = b.fmu.serializeFMUstate(st)
    b.fmu.setReal(vin, u)
    t1 = np.array(b.fmu.getReal(vt))
    b.fmu.doStep(3 * DT, DT)
    z1 = np.array(b.fmu.getReal(vz))
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(ser))
    b.fmu.setReal(vin, u)
    assert np.array_equal(np.array(b.fmu.getReal(vt)), t1)
    b.fmu.doStep(3 * DT, DT)
    assert np.array_equal(np.array(b.fmu.getReal(vz)), z1)
    kp = b.vr["controller.Kp[1]"]
    b.fmu.setReal(vin, u)
    t2 = np.array(b.fmu.getReal(vt))
    b.fmu.setReal([kp], [60.0])
    t3 = np.array(b.fmu.getReal(vt))
    assert t3[0] != t2[0] and t3[1] == t2[1], (t2, t3)
    a.close()
    b.close()


def test_a_status_output_is_exposed(design, tmp_path):
    """The glue is generic over the step's outputs: a third output named status becomes an output
    ``status`` equal to the step's (here a stand-in Function: tau, z_next and status = sum(y^2))."""
    from workbench.codegen.discrete import DiscreteController
    from workbench.fmu.export import build_fmu, controller_sources

    dc = design.discretize("euler")
    f = dc.function
    ins = f.sx_in()
    out = f.call(ins)
    y = ins[f.index_in("y")]
    g = ca.Function("controller_step", ins, out + [ca.sumsqr(y)], f.name_in(), f.name_out() + ["status"])
    dc3 = DiscreteController(g, dc.p0, dc.z0, dc.z_layout, dc.p_layout, dc.method, dc.substeps, dc.nq, dc.nv,
                             dc.measures_qd)
    path = build_fmu(controller_sources(design, dc3, DT), tmp_path / "s.fmu")
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(path)) == []
    s = _slave(path)
    s.fmu.setReal(s.refs("y"), [0.3, -0.4])
    assert s.fmu.getReal([s.vr["status"]]) == pytest.approx([0.25], abs=1e-15)
    s.close()


def _cli(*args):
    return CliRunner().invoke(cli, ["fmu", *map(str, args)])


@pytest.mark.parametrize("case", ["no_rate", "zoh", "target", "limits", "bad_limits"])
def test_bad_input_is_one_line_and_nothing_written(tmp_path, case):
    src = tmp_path / "d.py"
    src.write_text(DESIGN_SRC.format(extra=""))
    out = tmp_path / "out"
    args = {"no_rate": [], "zoh": ["--rate", 500, "--step-method", "zoh"], "target": ["--rate", 500, "--target", "nosuch"],
            "limits": ["--rate", 500, "--limits", '{"tau_max": [1.0]}'], "bad_limits": ["--rate", 500, "--limits", "{oops"]}[case]
    res = _cli("--design", src, "--out", out, *args)
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("workbench: error:"), res.output
    assert "Traceback" not in res.output
    assert not out.exists()
    if case == "no_rate":
        assert "rate" in lines[0]
    if case == "zoh":
        assert "linear in z" in lines[0]


def test_cli_writes_into_its_folder_by_the_output_rules(tmp_path):
    src = tmp_path / "d.py"
    src.write_text(DESIGN_SRC.format(extra=', sampling={"rate": 250.0}'))
    user = tmp_path / "user"
    user.mkdir()
    (user / "notes.txt").write_text("mine")
    res = _cli("--design", src, "--out", user)
    assert res.exit_code == 2 and (user / "notes.txt").read_text() == "mine"
    out = tmp_path / "out"
    res = _cli("--design", src, "--out", out)
    assert res.exit_code == 0, res.output
    md = fmpy.read_model_description(str(out / "pd_fmu_controller.fmu"))
    assert {v.name: v for v in md.modelVariables}["period"].start in ("0.004", 0.004)
    res = _cli("--design", src, "--out", out)  # a rebuild replaces the workbench's own files
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("gravity", ["model", "robot"])
def test_limits_reach_the_fmus(tmp_path, gravity):
    """With limits the step has a status output; the FMU exposes it as ``status``, the previous torque is
    in z, and the closed loop of the two FMUs (the plant adding the robot's gravity when gravity = "robot")
    is the sampled run with the same limits."""
    lim = {"torque": 15.0, "torque_rate": 2000.0, "ramp": 0.02, "gravity": gravity}
    d = _design().with_changes(disturbance=None, uncertainty=None, saturation=None, name="pd_lim")
    paths = wb.export_fmu(d, tmp_path / "o", rate=RATE, limits=lim)
    from fmpy.validation import validate_fmu

    assert [validate_fmu(str(p)) for p in paths.values()] == [[], []]
    v = {x.name: x for x in fmpy.read_model_description(str(paths["controller"])).modelVariables}
    assert v["status"].causality == "output" and "z.safety.tau_prev[1]" in v
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", wb.LimitsWarning)  # the limits act: what is compared
        s = wb.simulate(d, sampling={"rate": RATE, "method": "euler", "delay": 0}, limits=lim).samples
    r = _cosim().closed_loop_fmpy(paths["controller"], paths["plant"], d, RATE, s["t"].size)
    assert np.max(np.abs(r["q"] - s["y"])) < 1e-6
    assert np.max(np.abs(r["tau"])) <= 15.0 + 1e-12


def test_drive_terms_reach_the_plant_fmu(tmp_path):
    """Armature, viscous and Coulomb friction of the robot are in the plant FMU (its right-hand side is
    the sampled loop's): the two-FMU loop is the sampled run, and differs from the run without them."""
    r = wb.load_robot("double_pendulum", drive={"armature": 0.01, "viscous": 0.2, "coulomb": 0.1})
    pd = wb.Controller("pd", lambda c: c.p["Kp"] * c.e + c.p["Kd"] * c.ed,
                       params={"Kp": wb.Param(2.0, lo=0, size="n"), "Kd": wb.Param(0.3, lo=0, size="n")})
    d = wb.Design(r, pd, reference=wb.references.sinusoid(amplitude=0.6, omega=4.0), horizon=0.3, q0=[0.2, -0.3],
                  name="dp")
    paths = wb.export_fmu(d, tmp_path / "o", rate=1000.0)
    s = wb.simulate(d, sampling={"rate": 1000.0, "method": "euler", "delay": 0}).samples
    run = _cosim().closed_loop_fmpy(paths["controller"], paths["plant"], d, 1000.0, s["t"].size)
    assert np.max(np.abs(run["q"] - s["y"])) < 1e-6
    bare = wb.simulate(d.with_changes(robot=wb.load_robot("double_pendulum")),
                       sampling={"rate": 1000.0, "method": "euler", "delay": 0}).samples
    assert np.max(np.abs(bare["y"] - s["y"])) > 1e-2  # the drive terms matter here
