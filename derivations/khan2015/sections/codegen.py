"""Section "Generated code": the C bundle of the thesis's design, built, loaded back and compared
with the CasADi virtual machine and Pinocchio."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.report import Section, Table

__all__ = ["codegen_section"]


def codegen_section(quick=False):
    """The C bundle of the thesis arm: functions, operation counts, hashes, and VM = C = Pinocchio."""
    import subprocess
    import tempfile

    import casadi as ca
    import pinocchio as pin

    from workbench.codegen import generate_bundle

    s = Section(
        "codegen",
        "Generated code",
        "The self-contained C bundle generated from the same CasADi Functions the audit and the simulations use, "
        "built with gcc -std=c99 -pedantic -Wall -Werror, loaded back with casadi.external and compared with the "
        "CasADi virtual machine and, for the model functions, with Pinocchio.",
    )
    from workbench.loop import scenarios as scn
    from workbench.loop.designs import design_from_scenario

    design = design_from_scenario(scn.validate(scn.load_scenario("ch5-chgo-case4")))  # the thesis's design
    robot = design.robot
    seed = 20150406
    nsamp = 20 if quick else 100
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bundle"
        manifest = generate_bundle(robot, out, design=design)
        p = subprocess.run(["make", "-s", "-C", str(out)], capture_output=True, text=True)
        if p.returncode != 0:
            from workbench.errors import WorkbenchError

            raise WorkbenchError(f"the generated bundle does not build: {p.stderr.strip().splitlines()[-1] if p.stderr.strip() else p.returncode}")
        lib = str(out / "libworkbench_gen.so")
        from workbench.codegen import bundle_functions, example_inputs

        funs = bundle_functions(robot, design=design)
        rows = []
        sym = robot.symbolic()
        model, data = robot.model, robot.model.createData()
        oracle = {
            "mass_matrix": lambda q: pin.crba(model, data, q),
            "nonlinear_effects": lambda q, v: pin.nonLinearEffects(model, data, q, v),
            "gravity": lambda q: pin.computeGeneralizedGravity(model, data, q),
            "coriolis_matrix": lambda q, v: pin.computeCoriolisMatrix(model, data, q, v),
        }
        for name, f in funs.items():
            ext = ca.external(name, lib)
            worst_vm, worst_pin = 0.0, None
            base = example_inputs(robot, f, design)
            for _ in range(nsamp):
                # the documented example state, every entry perturbed by up to 10 % (gains stay positive)
                args = [np.asarray(base[f.name_in(i)], dtype=float).reshape(f.size_in(i), order="F")
                        * (1 + 0.1 * rng.uniform(-1, 1, f.size_in(i))) for i in range(f.n_in())]
                vm = [np.asarray(o) for o in f.call(args)]
                c = [np.asarray(o) for o in ext.call(args)]
                for a_, b_ in zip(vm, c):
                    if not (np.all(np.isfinite(a_)) and np.all(np.isfinite(b_))):
                        worst_vm = float("nan")
                    elif a_.size and worst_vm == worst_vm:
                        worst_vm = max(worst_vm, float(np.abs(a_ - b_).max() / max(1.0, np.abs(a_).max())))
                if name in oracle:
                    q = args[0].ravel()
                    ref = oracle[name](*([q] if f.n_in() == 1 else [q, args[1].ravel()]))
                    ref = np.triu(ref) + np.triu(ref, 1).T if name == "mass_matrix" else ref
                    e = float(np.abs(c[0].reshape(np.shape(ref)) - ref).max() / max(1.0, np.abs(ref).max()))
                    worst_pin = e if worst_pin is None else max(worst_pin, e)
            desc = next(d for d in manifest["functions"] if d["name"] == name)
            ins = ", ".join(i["name"] for i in desc["inputs"])
            rows.append([name, ins, desc.get("operations", f.n_instructions()), f"{worst_vm:.1e}", "" if worst_pin is None else f"{worst_pin:.1e}"])
    s.blocks.append(
        Table(
            "codegen-functions",
            ["function", "inputs", "SX operations", "max rel. |C - VM|", "max rel. |C - Pinocchio|"],
            rows,
            f"Every function of the bundle at {nsamp} seeded random inputs (seed {seed}): the documented example state of "
            "each function with every entry perturbed by up to 10 %.",
            "workbench codegen --scenario ch5-chgo-case4 --out DIR",
        )
    )
    s.blocks.append(
        Table(
            "codegen-hashes",
            ["file", "sha256"],
            [[k, v] for k, v in manifest["sha256"].items()],
            f"Hashes of the generated sources (casadi {manifest['casadi_version']}, flags {' '.join(manifest['cflags'])}).",
            "workbench codegen --scenario ch5-chgo-case4 --out DIR",
        )
    )
    s.data["codegen-manifest"] = manifest
    return s

