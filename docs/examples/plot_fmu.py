"""
The controller and the plant as FMUs
====================================

Export a design's controller and its true plant as two FMI 2.0 Co-Simulation FMUs, validate
them with FMPy, and run them in closed loop with a small master written on FMPy's
``FMU2Slave``. The closed loop of the two FMUs is the workbench's own sampled-data run of the
design (``delay = 0``), to rounding. Everything is written to a temporary folder.
"""
import shutil
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from fmpy import read_model_description
from fmpy.validation import validate_fmu

import workbench as wb
from workbench.fmu import cosim

# %%
# A small design: the thesis arm with PD + gravity fed by a Luenberger observer, a step
# disturbance at 0.25 s and a 10 % heavier plant than the controller's model.
design = wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), observer=wb.observers.luenberger(),
                   reference=wb.references.sinusoid(amplitude=0.3, omega=2.0),
                   disturbance=wb.disturbances.step(amplitude=2.0, t_on=0.25), uncertainty=0.1,
                   horizon=0.5, grid_step=0.002, name="arm_pd")
rate = 500.0
tmp = Path(tempfile.mkdtemp(prefix="wb-gallery-fmu-"))
paths = wb.export_fmu(design, tmp / "fmu", rate=rate, method="euler")
for kind, path in paths.items():
    print(kind, path.name, "validate_fmu:", validate_fmu(str(path)) or "no problems")

# %%
# The controller FMU's variables: inputs, the torque output, tunable gains, the period and the
# discrete state ``z`` (the observer's estimates).
md = read_model_description(str(paths["controller"]))
for v in md.modelVariables:
    print(f"{v.name:18s} {v.causality:9s} {v.variability:10s} {v.start if v.start is not None else ''}")

# %%
# The closed loop of the two FMUs against the sampled-data run of the design.
K = int(round(design.horizon * rate))
run = cosim.closed_loop_fmpy(paths["controller"], paths["plant"], design, rate, K)
ref = wb.simulate(design, sampling={"rate": rate, "method": "euler", "delay": 0})
err = np.abs(run["q"] - ref.samples["y"]).max()
print(f"max |q_fmu - q_sampled| = {err:.2e} rad over {K} samples")
assert err < 1e-6

fig, axs = plt.subplots(1, 2, figsize=(10, 3.5))
for i in range(2):
    axs[0].plot(ref.samples["t"], ref.samples["y"][:, i], "-", label=f"q{i + 1}, wb.simulate")
    axs[0].plot(run["t"][::10], run["q"][::10, i], "o", ms=3, label=f"q{i + 1}, two FMUs")
axs[0].set_xlabel("t (s)")
axs[0].set_ylabel("q (rad)")
axs[0].legend(fontsize=7)
axs[1].semilogy(run["t"], np.abs(run["q"] - ref.samples["y"]).max(axis=1) + 1e-20, ".")
axs[1].set_title("|q_fmu - q_sampled| (max joint)")
axs[1].set_xlabel("t (s)")
fig.tight_layout()
shutil.rmtree(tmp)
