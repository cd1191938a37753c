"""
Your own controller on the UR5
==============================

A controller is a plain Python function of a context ``c`` that returns CasADi expressions.
Here: computed torque written by hand, with a Luenberger observer, a sinusoidal reference,
a tip-force disturbance and a plant 10 % heavier than the model. The closed loop is compiled
to C and integrated by CVODES (a 1.5 s horizon to keep the build short).
"""
import matplotlib.pyplot as plt
import numpy as np

import workbench as wb


def law(c):
    """tau = M(q) (qrdd + Kd ed + Kp e) + h(q, qd)"""
    M, h = c.model.M(c.q), c.model.h(c.q, c.qd)
    return M @ (c.qrdd + c.p["Kd"] * c.ed + c.p["Kp"] * c.e) + h


ct = wb.Controller("my_ct", law, params={"Kp": wb.Param(100.0, lo=0, size="n"), "Kd": 20.0})
design = wb.Design("ur5", ct, observer=wb.observers.luenberger(),
                   reference=wb.references.sinusoid(amplitude=0.3, omega=1.0, offset=[0.0, -1.2, 1.4, -1.6, -1.57, 0.0]),
                   disturbance=wb.disturbances.sinusoid(amplitude=[2.0, 0.0, 0.0]),
                   uncertainty=0.1, horizon=1.5, name="ur5_my_ct")
res = wb.simulate(design)
print({k: res.summary[k] for k in ("peak_abs_tau", "rms_tracking_error")})

# %%
# Per-run overrides are checked against the parameters' bounds: a softer gain tracks worse.
soft = wb.simulate(design, controller={"Kp": 25.0, "Kd": 10.0})
print("rms error, Kp = 100:", np.round(res.summary["rms_tracking_error"], 5))
print("rms error, Kp = 25: ", np.round(soft.summary["rms_tracking_error"], 5))

# %%
# The tracking errors and torques
fig, axs = plt.subplots(1, 2, figsize=(10, 3.5))
for r, style, lab in ((res, "-", "Kp = 100"), (soft, "--", "Kp = 25")):
    e = r.x["qr"] - r.x["q"]
    axs[0].plot(r.t, np.abs(e).max(axis=1), style, label=lab)
    axs[1].plot(r.t, np.abs(r.x["tau"]).max(axis=1), style, label=lab)
axs[0].set_title("max_i |qr_i - q_i| (rad)")
axs[1].set_title("max_i |tau_i| (N m)")
for ax in axs:
    ax.set_xlabel("t (s)")
    ax.legend()
fig.tight_layout()
