"""
Exporting C and calling it from C
=================================

Generate the C bundle of the thesis arm's model, write a small C program that calls the
generated ``mass_matrix`` over a range of elbow angles, compile it with the system compiler
and compare its output with the CasADi Functions. Everything is written to a temporary
folder.
"""
import shutil
import subprocess
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import workbench as wb
from workbench.codegen import generate_bundle

robot = wb.load_robot("thesis-arm")
tmp = Path(tempfile.mkdtemp(prefix="wb-gallery-c-"))
info = generate_bundle(robot, tmp / "bundle")
print([f["name"] for f in info["functions"]])
print(sorted(p.name for p in (tmp / "bundle").iterdir()))

# %%
# A C caller: the CasADi calling convention, ``f(arg, res, iw, w, mem)``, with the work
# sizes queried once and the buffers allocated once.
main_c = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "workbench_gen.h"
int main(void) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w, k;
    mass_matrix_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    const casadi_real **arg = malloc(sizeof(casadi_real *) * (size_t) sz_arg);
    casadi_real **res = malloc(sizeof(casadi_real *) * (size_t) sz_res);
    casadi_int *iw = malloc(sizeof(casadi_int) * (size_t) (sz_iw > 0 ? sz_iw : 1));
    casadi_real *w = malloc(sizeof(casadi_real) * (size_t) (sz_w > 0 ? sz_w : 1));
    casadi_real q[2], M[4];
    arg[0] = q;
    res[0] = M;
    for (k = 0; k <= 60; ++k) {
        q[0] = 0.3;
        q[1] = -3.14159265358979 + 6.28318530717959 * (double) k / 60.0;
        if (mass_matrix(arg, res, iw, w, 0)) return 1;
        printf("%.17g %.17g %.17g %.17g %.17g\n", q[1], M[0], M[1], M[2], M[3]);
    }
    return 0;
}
"""
(tmp / "bundle" / "main.c").write_text(main_c)
cc = shutil.which("cc") or shutil.which("gcc")
exe = tmp / "bundle" / "main"
subprocess.run([cc, "-std=c99", "-O2", "-I", str(tmp / "bundle"), str(tmp / "bundle" / "main.c"),
                str(tmp / "bundle" / "workbench_gen.c"), "-lm", "-o", str(exe)], check=True)
out = np.loadtxt(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines())
print(out[:3])

# %%
# The C output against the CasADi virtual machine (column-major entries of ``M``).
sym = robot.symbolic()
ref = np.array([np.asarray(sym.M([0.3, a])).ravel(order="F") for a in out[:, 0]])
diff = np.abs(out[:, 1:] - ref).max()
print(f"largest |C - CasADi| = {diff:.2e}")
assert diff < 1e-12
fig, axs = plt.subplots(1, 2, figsize=(10, 3.5))
axs[0].plot(out[:, 0], out[:, 1], "o", ms=3, label="M11 from C")
axs[0].plot(out[:, 0], ref[:, 0], "-", label="M11 from CasADi")
axs[0].set_xlabel("q2 (rad)")
axs[0].legend()
axs[1].semilogy(out[:, 0], np.abs(out[:, 1:] - ref).max(axis=1) + 1e-20, ".")
axs[1].set_title("|C - CasADi| (max entry)")
axs[1].set_xlabel("q2 (rad)")
fig.tight_layout()
shutil.rmtree(tmp)
