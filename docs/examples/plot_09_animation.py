"""
The UR5 in 3D: the workbench's plant against MuJoCo's
=====================================================

A run is easiest to check by watching the arm. ``wb.animate`` writes one HTML page that plays
one or several runs in 3D from the robot's URDF meshes, offline (MeshCat's viewer is embedded).
Here the same computed-torque design runs twice: in continuous time on the workbench's plant, and
at 1 kHz on MuJoCo's physics. The two arms share one scene in two colours, with the reference's
ghost (green), the tool paths and, for the MuJoCo run, the sample instants on the time bar.
Play, pause, drag the time, or slow it down to 1/10.
"""
import warnings

import workbench as wb

design = wb.Design("ur5", wb.controllers.computed_torque(), observer=wb.observers.luenberger(),
                   reference=wb.references.sinusoid(amplitude=0.4, omega=2.0, offset=[0.0, -1.2, 1.4, -1.6, -1.57, 0.0]),
                   horizon=1.5, name="ur5_ct")
res = wb.simulate(design)
with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # the sampled-run advice; the run's own status is printed below
    mj = wb.simulate(design, plant="mujoco", sampling={"rate": 1000.0})
print("MuJoCo run:", mj.summary["status"], "|", mj.parameters["solver"]["method"])

# %%
# The animation (collision meshes: a small page). ``anim.save("run.html")`` writes it to a file.
anim = wb.animate([res, mj], labels=["workbench plant", "MuJoCo, 1 kHz"])
print(anim)
anim
