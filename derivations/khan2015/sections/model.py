"""Section "The model (chapter 3)": closed forms of the thesis arm, its properties, base
parameters, and the chapter 3 rows of the audit (printed (3.3)-(3.25) against the derived model)."""
from __future__ import annotations

from workbench.report import Section, Table
from workbench.report.claims_table import claim_group, claims_table

from .audit import audit_pairs

__all__ = ["model_section"]


def model_section(quick=False):
    """Closed forms of the thesis arm with symbolic parameters, and the property verdicts."""
    from workbench.report.derive import derive

    d = derive("thesis-arm", closed_forms=True, samples=50 if quick else 200)
    s = Section(
        "model",
        "The model (chapter 3)",
        "The thesis arm (urdf/thesis_arm.urdf) walked from its Pinocchio model into CasADi SX, "
        "converted to SymPy and simplified, with symbolic masses m1, m2, lengths l1, l2 and gravity g. "
        "Every expression below is derived, not typed; the printed (3.3)-(3.25) are compared with it in the audit section.",
    )
    cf = d["closed_forms"]["functions"]
    for name in ("M", "g", "h", "C", "J"):
        s.blocks.append(("math", cf[name]["mathml"], cf[name]["latex"]))
    s.blocks.append(
        Table(
            "model-functions",
            ["function", "inputs", "output", "SX operations"],
            [[f["name"], ", ".join(i["name"] for i in f["inputs"]), "x".join(map(str, f["outputs"][0]["shape"])), f["operations"]] for f in d["functions"]],
            "Symbolic functions of the thesis arm (URDF values).",
            "workbench derive --robot thesis-arm",
        )
    )
    s.blocks.append(
        Table(
            "model-properties",
            ["id", "statement", "verdict", "method", "evidence"],
            [[c["id"], c["statement"], c["verdict"], c["method"], c["summary"]] for c in d["checks"]],
            "Structural properties of the derived model, with their evidence.",
            "workbench derive --robot thesis-arm",
        )
    )
    b = d["base_parameters"]
    s.blocks.append(
        Table(
            "model-base-parameters",
            ["#", "base parameter"],
            [[i + 1, n] for i, n in enumerate(b["names"])],
            f"Base parameters: {b['rank']} of {b['of']} ({b['method']}, seed {b['seed']}); "
            f"reproduction residual {b['reproduction_residual']:.1e}.",
            "workbench derive --robot thesis-arm",
        )
    )
    ch3 = [(c, v) for c, v in audit_pairs(quick) if claim_group(c.id) == "3"]
    t, _ = claims_table(
        "model-printed-vs-derived",
        ch3,
        "The printed model equations (3.3)-(3.25) against the model derived from the URDF (verdicts of the claims engine); "
        "these are the chapter 3 rows of the audit, shown here only.",
        "workbench check --source khan2015 --only <id>",
    )
    s.blocks.append(("heading", "audit-ch3", "Chapter 3: printed model vs derived"))
    s.blocks.append(t)
    s.data["derivation-thesis-arm"] = d
    return s

