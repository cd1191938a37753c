"""
Identify the robot you have, then design on it
==============================================

The loop of a first day with a real arm, on a UR5 whose truth is hidden from the workbench: its
links are up to 25 % off the URDF, it carries a 1.5 kg payload, and its joints have armature,
viscous and Coulomb friction. MuJoCo plays that robot. The steps:

1. design an excitation trajectory on the nominal URDF (``wb.excitation``);
2. track it on the "true" robot (``plant_robot=``) on MuJoCo, and log the encoder readings and
   torques (``wb.log``);
3. identify the robot from the log (``wb.identify``: base parameters, drive terms, a physically
   consistent fit);
4. design the same computed-torque controller on the nominal and on the identified model and
   run both on the true robot.

The identified design tracks clearly better: the controller's model now has the payload, the
inertias and the friction of the arm it drives.
"""
import tempfile
import warnings
from pathlib import Path

import numpy as np

import workbench as wb
from workbench.ident.synthetic import perturbed_urdf
from workbench.sim.figures import pyplot

SEED = 3
folder = Path(tempfile.mkdtemp())
nominal = wb.load_robot("ur5")
drive = {"armature": [0.3, 0.3, 0.2, 0.05, 0.05, 0.05], "viscous": [2.0, 2.0, 1.5, 0.5, 0.5, 0.5],
         "coulomb": [1.5, 1.5, 1.0, 0.3, 0.3, 0.3]}
true = wb.load_robot(str(perturbed_urdf(nominal, folder / "true_ur5.urdf", seed=SEED, payload=1.5)), drive=drive)

# %%
# 1-2. Excite and log. The excitation keeps the URDF's limits and starts and ends at rest; a
# stiff computed-torque law on the nominal model tracks it on the true robot at 1 kHz, with a
# 17-bit encoder.
exc = wb.excitation(nominal, harmonics=4, base_frequency=0.1, seed=0)
print(f"excitation: {exc.duration:g} s, condition number {exc.condition_number:.1f}")
collect = wb.Design(nominal, wb.controllers.computed_torque(Kp=400.0, Kd=40.0), reference=exc.reference(),
                    horizon=exc.duration, plant_robot=true, plant="mujoco", sampling={"rate": 1000.0},
                    sensor={"encoder_counts": 2**17}, name="collect")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # the sampled-run advice: this run is for data
    logged = wb.simulate(collect)
wb.log(logged, folder / "log.csv")

# %%
# 3. Identify. The torque prediction on the logged data and the parameters' standard deviations
# are in ``ident``; ``ident.robot`` is a robot the whole pipeline takes.
ident = wb.identify(nominal, folder / "log.csv")
print(f"{len(ident.base.names)} base parameters, condition number {ident.condition_number:.1f}")
for term, values in ident.drive_table().items():
    print(f"{term:>17s}: identified {np.array2string(np.asarray(values, dtype=float), precision=2)}"
          + (f", true {drive[term]}" if term in drive else ""))

# %%
# The armatures of joints 1 and 2 are not separately identifiable on the UR5: each adds to one
# link inertia (``Izz_1``, ``Iyy_2``) in a single base parameter, which the consistent fit books
# on the link. The dynamics the controller sees are the same either way.
#
# 4. The same controller on either model, run on the true robot.
reference = wb.references.sinusoid(amplitude=0.4, omega=2.0, offset=[0.0, -1.2, 1.4, -1.6, -1.57, 0.0])
rms = {}
for label, model in (("nominal URDF", nominal), ("identified", ident.robot)):
    d = wb.Design(model, wb.controllers.computed_torque(Kp=25.0, Kd=10.0), reference=reference, horizon=5.0,
                  plant_robot=true, plant="mujoco", sampling={"rate": 1000.0}, name=label.replace(" ", "_"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rms[label] = np.asarray(wb.simulate(d).summary["rms_tracking_error"])
    print(f"{label:>13s}: rms tracking error per joint (rad) {np.array2string(rms[label], precision=4)}")

plt = pyplot()
fig, ax = plt.subplots(figsize=(6.4, 3.2))
k = np.arange(nominal.nv)
for i, (label, v) in enumerate(rms.items()):
    ax.bar(k + 0.4 * i - 0.2, v, 0.4, label=label)
ax.set_xticks(k, [f"joint {j + 1}" for j in k])
ax.set_ylabel("rms tracking error (rad)")
ax.set_title("the same computed-torque design, run on the true robot (MuJoCo)", fontsize=9)
ax.legend(fontsize=8)
fig.tight_layout()
