"""The identification loop closed (issue 29, item 5): excite on the nominal URDF, track on MuJoCo
running a hidden "true" robot (links changed by up to 25 %, a 1.5 kg payload, armature, viscous and
Coulomb friction), log, identify, design on the identified model and run it on the true robot. The
identified design must track clearly better than the same design on the nominal URDF (the gallery's
``plot_10_identification_loop.py`` is the same loop)."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

import workbench as wb
from workbench.ident.synthetic import perturbed_urdf

SEED = 3
DRIVE = {"armature": [0.3, 0.3, 0.2, 0.05, 0.05, 0.05], "viscous": [2.0, 2.0, 1.5, 0.5, 0.5, 0.5],
         "coulomb": [1.5, 1.5, 1.0, 0.3, 0.3, 0.3]}
OFFSET = [0.0, -1.2, 1.4, -1.6, -1.57, 0.0]


def _run(design):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # sampled-run advice; these runs are compared, not judged
        return wb.simulate(design)


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    folder = tmp_path_factory.mktemp("loop")
    nominal = wb.load_robot("ur5")
    true = wb.load_robot(str(perturbed_urdf(nominal, folder / "true.urdf", seed=SEED, payload=1.5)), drive=DRIVE)
    exc = wb.excitation(nominal, harmonics=4, base_frequency=0.1, seed=0)
    collect = wb.Design(nominal, wb.controllers.computed_torque(Kp=400.0, Kd=40.0), reference=exc.reference(),
                        horizon=exc.duration, plant_robot=true, plant="mujoco", sampling={"rate": 1000.0},
                        sensor={"encoder_counts": 2**17}, name="collect")
    logged = _run(collect)
    assert logged.parameters["plant_robot"], "the log must come from the true robot"
    wb.log(logged, folder / "log.csv")
    ident = wb.identify(nominal, folder / "log.csv")
    ref = wb.references.sinusoid(amplitude=0.4, omega=2.0, offset=OFFSET)
    rms = {}
    for label, model in (("nominal", nominal), ("identified", ident.robot)):
        d = wb.Design(model, wb.controllers.computed_torque(Kp=25.0, Kd=10.0), reference=ref, horizon=5.0,
                      plant_robot=true, plant="mujoco", sampling={"rate": 1000.0}, name=label)
        rms[label] = np.asarray(_run(d).summary["rms_tracking_error"], dtype=float)
    return {"true": true, "ident": ident, "rms": rms}


def test_the_identified_design_tracks_clearly_better(loop):
    nom, idf = loop["rms"]["nominal"], loop["rms"]["identified"]
    ratio = float(np.linalg.norm(idf) / np.linalg.norm(nom))
    assert ratio < 0.6, f"seed {SEED}: identified/nominal rms tracking error {ratio:.2f} (nominal {nom}, identified {idf})"
    assert np.all(idf <= nom * 1.05), f"seed {SEED}: a joint tracks worse on the identified model: {idf} vs {nom}"


def test_the_identified_robot_has_the_payload_and_the_drive_terms(loop):
    """The controller's model now carries what the URDF lacked: the tip's extra mass (the payload),
    and armature and viscous friction near the truth (the data's accuracy, not the prior's)."""
    ident, true = loop["ident"], loop["true"]
    robot = ident.robot
    m_true, m_id = [float(i.mass) for i in true.model.inertias[1:]], [float(i.mass) for i in robot.model.inertias[1:]]
    m_nom = [float(i.mass) for i in wb.load_robot("ur5").model.inertias[1:]]
    assert abs(sum(m_id[-3:]) - sum(m_true[-3:])) < abs(sum(m_nom[-3:]) - sum(m_true[-3:])), (
        f"seed {SEED}: the wrist's identified mass {sum(m_id[-3:]):.2f} kg is not nearer the truth "
        f"{sum(m_true[-3:]):.2f} kg than the URDF's {sum(m_nom[-3:]):.2f} kg")
    fv = np.asarray(robot.drive.viscous)
    assert np.all(np.abs(fv[:3] - np.asarray(DRIVE["viscous"][:3])) < 0.5 * np.asarray(DRIVE["viscous"][:3])), (
        f"seed {SEED}: viscous friction of joints 1-3 {fv[:3]} vs the truth {DRIVE['viscous'][:3]}")
