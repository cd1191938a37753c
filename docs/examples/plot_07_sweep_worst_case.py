"""
A sweep and a worst-case search
===============================

"Over a 20 % mass error of both links, does the RMS tracking error stay below 0.05 rad?" A
Monte Carlo sweep of the plant's relative mass errors (compiled once, one CVODES run per row),
then a worst-case search from the sweep's worst rows, which re-simulates the worst point it
finds and checks the bound there. (The peak torque would be a poor metric here: this loop's
largest torque is at t = 0, before the plant's error has any effect.)
"""
import matplotlib.pyplot as plt
import numpy as np

import workbench as wb

design = wb.Design("thesis-arm", wb.controllers.computed_torque(Kp=60.0, Kd=15.0),
                   reference=wb.references.sinusoid(amplitude=0.4, omega=2.0),
                   disturbance=wb.disturbances.sinusoid(amplitude=[2.0, 0.0, 1.0]),
                   horizon=1.0, name="sweep_demo")
res = wb.sweep(design, samples={"plant.theta": "uniform(-0.2, 0.2)"}, n=24, seed=0, workers=1, progress=False,
               worst_metric="rms_tracking_error")
print(res.table[["plant.theta[0]", "plant.theta[1]", "rms_tracking_error[0]", "rms_tracking_error[1]", "status"]].head())
print("worst rows:", res.worst(3))

# %%
# Worst case over the box, from the sweep's worst rows (sampling + optimisation, not a proof).
from workbench.sim.worst_case import worst_case  # noqa: E402

wc = worst_case(design, {"plant.theta": (-0.2, 0.2)}, metric="rms_tracking_error", bound=0.05, start=res,
                starts=2, budget=24)
print(wc.statement())

# %%
ok = res.ok()
worst_of_joints = ok[["rms_tracking_error[0]", "rms_tracking_error[1]"]].abs().max(axis=1)
fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
axs[0].hist(worst_of_joints, bins=8)
axs[0].axvline(0.05, color="k", ls=":", label="bound")
axs[0].set_title("RMS tracking error over the draws (rad, worst joint)")
axs[0].legend()
sc = axs[1].scatter(ok["plant.theta[0]"], ok["plant.theta[1]"], c=worst_of_joints, s=25, label="draws")
axs[1].plot(wc.point["plant.theta[0]"], wc.point["plant.theta[1]"], "r*", ms=14, label=f"worst found: {wc.value:.3g}")
fig.colorbar(sc, ax=axs[1], label="RMS error (rad)")
axs[1].set_xlabel("plant.theta[0]")
axs[1].set_ylabel("plant.theta[1]")
axs[1].legend(fontsize=8)
fig.tight_layout()
