"""The claims package's layout: modules of about 600 lines, no private names across modules,
every public name still importable from its former module."""
import ast
import importlib
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "workbench" / "claims"
MAX_LINES = 620


def _private_uses(path):
    """``from .m import _x`` and ``m._x`` (``m`` a module imported by name) in one module."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    modules, bad = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__"):
                    bad.append(f"{path.name}:{node.lineno}: from {'.' * node.level}{node.module or ''} import {a.name}")
                if node.level and node.module is None:
                    modules.add(a.asname or a.name)
        elif isinstance(node, ast.Import):
            modules.update((a.asname or a.name).split(".")[0] for a in node.names)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules:
            if node.attr.startswith("_") and not node.attr.startswith("__"):
                bad.append(f"{path.name}:{node.lineno}: {node.value.id}.{node.attr}")
    return bad


def test_modules_stay_small():
    big = {p.name: n for p in PKG.glob("*.py") if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not big, f"modules over {MAX_LINES} lines: {big}"


def test_no_private_names_across_modules():
    bad = [b for p in sorted(PKG.glob("*.py")) for b in _private_uses(p)]
    assert not bad, "private names imported across modules:\n" + "\n".join(bad)


def test_the_detector_is_not_vacuous(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from . import certify as cert\nfrom .kinds import _prove_zero\nx = cert._count_nonpoly\ny = self._ok\n")
    assert len(_private_uses(f)) == 2


def test_public_names_keep_their_modules():
    for mod, names in {
        "workbench.claims.kinds": ["Identity", "Inequality", "Definiteness", "Condition", "Cond", "LyapunovStep", "LyapunovLMI",
                                   "Verdict", "Claim", "derivative", "VERDICTS", "prove_zero", "RTOL", "BB_MAX_DIM"],
        "workbench.claims.certify": ["hp_eval", "poly_zero", "ldl_exact", "interval_prove", "interval_matrix_pd", "lyapunov_lmi",
                                     "sos_nonneg", "check_sos", "hurwitz_refute", "verify_certificate", "psd_exact", "HP_BITS",
                                     "BB_BITS", "replay_tree", "split_mask", "box_budget", "arb_str", "check_lyapunov_certificate"],
        "workbench.claims.walk": ["walk", "ArbBackend", "PolyBackend", "ExactBackend", "Unsupported", "arb_of", "UNARY_OPS", "BINARY_OPS"],
        "workbench.claims": ["Identity", "Inequality", "Quadratic", "Reduction", "verify_certificate", "Domain"],
    }.items():
        m = importlib.import_module(mod)
        missing = [n for n in names if not hasattr(m, n)]
        assert not missing, f"{mod} lost {missing}"
    from workbench.claims import identity, kinds

    assert kinds.Identity is identity.Identity
