"""
An observer design: poles and peaking
=====================================

Design a high-gain observer (chapter 4 of Khan 2015) for the thesis arm, read its poles and
the evidence computed with them, then run the closed loop for several ``eps``: the estimation
error peaks like ``1/eps`` (the peaking phenomenon), and saturating the torque keeps the
peaks out of the plant.
"""
import matplotlib.pyplot as plt
import numpy as np

from workbench.analysis.observer_design import design_observer, peaking_sweep

d = design_observer("thesis-arm", "hgo", alpha=(2.0, 1.0), eps=0.01, eps_sweep=(0.04, 0.02, 0.01))
poles = np.linalg.eigvals(d.A_obs)
print("observer gains p = [alpha1, alpha2, eps, u_max]:", d.p)
print("Hurwitz:", d.report["hurwitz"]["verdict"], " poles:", np.round(np.sort_complex(poles), 3))
print("H-infinity norm of the disturbance -> error map:", d.report["hinf"]["value"])

# %%
# The peaking sweep: three values of ``eps``, with and without a 60 N m saturation, each a
# 0.3 s closed-loop run with the observer started 0.05 rad off.
peak = peaking_sweep("thesis-arm", eps_values=(0.02, 0.01, 0.005), horizon=0.3)
for r in peak["rows"]:
    print(f"eps={r['eps']:<6g} u_max={r['u_max']:<4g} peak |x2 - x2hat| = {r['peak_velocity_estimation_error']:8.3f}"
          f"  peak |tau| = {r['peak_tau']:8.2f}")
print("fitted exponents k of peak ~ eps^-k:",
      {um: {m: round(f["k"], 3) for m, f in fits.items() if isinstance(f, dict)} for um, fits in peak["fits"].items()})

fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
axs[0].plot(poles.real, poles.imag, "x", ms=9)
axs[0].axvline(0, color="k", lw=0.6)
axs[0].set_title("poles of A - LC (eps = 0.01)")
axs[0].set_xlabel("Re")
axs[0].set_ylabel("Im")
for um in sorted({r["u_max"] for r in peak["rows"]}):
    sub = [r for r in peak["rows"] if r["u_max"] == um]
    e = np.array([r["eps"] for r in sub])
    lab = "no saturation" if um <= 0 else f"u_max = {um:g} N m"
    axs[1].loglog(e, [r["peak_velocity_estimation_error"] for r in sub], "o-", label=f"|x2 - x2hat|, {lab}")
    axs[1].loglog(e, [r["peak_tau"] for r in sub], "s--", label=f"|tau|, {lab}")
axs[1].set_xlabel("eps")
axs[1].set_title("peaking: peaks versus eps")
axs[1].legend(fontsize=7)
fig.tight_layout()
