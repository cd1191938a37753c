"""
Reproducing a thesis figure: joint tracking with the CHGO
=========================================================

Scenario ``ch5-chgo-case4`` is section 5.6 of Khan (2015), case 4: the robust adaptive
controller (5.4)-(5.11) with the constant-gain high-gain observer (5.28)-(5.29), an external
tip force switched on at 5 s and an initial error. The thesis's figures show the joint
positions against the reference over 15 s; here the first 3 s (the build's budget), with the
printed gains, and the workbench's position-only HGO beside it.
"""
import matplotlib.pyplot as plt
import numpy as np

import workbench as wb

chgo = wb.run_scenario("ch5-chgo-case4", horizon=3.0)
hgo = wb.run_scenario("ch5-hgo-case4", horizon=3.0)
for r in (chgo, hgo):
    print(r.name, "peak |tau| =", np.round(r.summary["peak_abs_tau"], 3), "N m; rms error =",
          np.round(r.summary["rms_tracking_error"], 4), "rad")

fig, axs = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
for j in range(2):
    axs[0, j].plot(chgo.t, chgo.x["qr"][:, j], "k--", lw=1, label="qr (reference)")
    axs[0, j].plot(chgo.t, chgo.x["q"][:, j], label="q, CHGO (5.28)-(5.29)")
    axs[0, j].plot(hgo.t, hgo.x["q"][:, j], ":", label="q, workbench HGO")
    axs[0, j].set_title(f"joint {j + 1} position (rad)")
    axs[1, j].plot(chgo.t, chgo.x["tau"][:, j], label="CHGO")
    axs[1, j].plot(hgo.t, hgo.x["tau"][:, j], ":", label="HGO")
    axs[1, j].set_title(f"joint {j + 1} torque (N m)")
    axs[1, j].set_xlabel("t (s)")
axs[0, 0].legend(fontsize=7)
axs[1, 0].legend(fontsize=7)
fig.tight_layout()
