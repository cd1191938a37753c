"""The Khan (2015) study's modules for the tests (loaded by path, as ``khan2015.*``), and the
chapter-5 closed loop built from its components with the pre-components defaults."""
import numpy as np

from workbench.loop.closed_loop import build_closed_loop
from workbench.components import disturbances, references
from workbench.components import observers as obs_lib
from workbench.io.files import load_module, project_root

STUDY = project_root() / "derivations" / "khan2015"
control = load_module(STUDY / "controller.py")
observers = load_module(STUDY / "observers.py")
components = load_module(STUDY / "components.py")
sync = load_module(STUDY / "sync.py")
sync_sim = load_module(STUDY / "sync_sim.py")


def thesis_reference(robot):
    """``qr = 0.5 [sin t, cos t]`` (two joints), ``0.5 sin t`` per joint otherwise."""
    return references.sinusoid(0.5, 1.0, phase=[0.0, np.pi / 2] if robot.nv == 2 else 0.0)


def thesis_loop(robot, observer="chgo", force=None, params=None, theta=0.2, saturation=False):
    """The chapter-5 closed loop: (5.4)-(5.11) + observer + sinusoid force, plant +20 %."""
    obs = {"chgo": components.chgo, "tvhgo": components.tvhgo, "hgo": obs_lib.high_gain,
           "luenberger": obs_lib.luenberger}[observer]()
    params = dict(params or {})
    if force:
        params["disturbance"] = force
    return build_closed_loop(robot, components.robust_adaptive(), observer=obs, reference=thesis_reference(robot),
                             disturbance=disturbances.sinusoid(), uncertainty=theta, params=params, saturation=saturation)
report_sections = load_module(STUDY / "report_sections.py")
