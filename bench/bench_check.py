"""Benchmark of ``workbench check`` (issue 3): time of the full khan2015 check.

Goal: the whole check (chapters 3, 5 and 6, every claim evaluated: proof search with
certificates, seeded sampling, IPOPT from several starts, 200-bit confirmation of
counterexamples) in <= 60 s on the 2-core machine. Writes ``bench/results/check.json``:
total and per-claim times, verdict counts, proven / unrefuted split.

Issue 22 adds ``examples``: ``workbench check --source derivations/examples`` (the 6-7-DoF
panda and UR5 designs among them) timed as the CLI runs it (:func:`workbench.claims.run.run_check`),
goal <= 120 s on two cores and >= 90 % of its holds proven; the proof kinds (deterministic /
probabilistic) of both sources are counted.

Issue 32 adds ``natural``: the proof time of each claim of the outside check
``tests/test_claims_natural.py`` (claims written as users write them: ``robot.symbolic()``,
``ca.solve``, the model's ``Minv``, a user's ``ca.jacobian``, PD + ``g(q)``), its verdict and method.

Run: ``python bench/bench_check.py [--source khan2015] [--no-examples | --examples-only | --natural-only]``
(``--examples-only`` re-measures the ``examples`` section alone and keeps the rest of the
existing ``check.json``).
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
GOAL_S = 60.0
#: Issue 22: derivations/examples in <= 2 minutes, >= 90 % of its holds proven.
EXAMPLES_GOAL_S = 120.0
EXAMPLES_GOAL_SHARE = 0.90


def _kind(v):
    if not v.proven:
        return None
    c = v.certificate or {}
    return "probabilistic" if c.get("probabilistic") else "deterministic"


def examples(source=None):
    """Time ``workbench check --source derivations/examples`` (as the CLI runs it)."""
    from workbench.claims.run import run_check

    source = source or str(HERE.parent / "derivations" / "examples")
    t0 = time.perf_counter()
    pairs = run_check(source, jobs=None)
    total = time.perf_counter() - t0
    counts, proof, kinds, methods = {}, {}, {}, {}
    for c, v in pairs:
        counts[v.verdict] = counts.get(v.verdict, 0) + 1
        split = "proven" if v.proven else ("unrefuted" if v.verdict == "holds" else v.verdict)
        proof[split] = proof.get(split, 0) + 1
        if v.proven:
            k = _kind(v)
            kinds[k] = kinds.get(k, 0) + 1
            m = v.certificate["method"]
            methods[m] = methods.get(m, 0) + 1
    share = proof.get("proven", 0) / max(counts.get("holds", 0), 1)
    return {
        "benchmark": "workbench check --source derivations/examples",
        "goal_seconds": EXAMPLES_GOAL_S,
        "goal_proven_share": EXAMPLES_GOAL_SHARE,
        "total_seconds": round(total, 3),
        "claims": len(pairs),
        "verdicts": counts,
        "proof": proof,
        "proof_kinds": kinds,
        "methods": dict(sorted(methods.items())),
        "proven_share_of_holds": round(share, 4),
        "meets_goal": total <= EXAMPLES_GOAL_S,
        "meets_share_goal": share >= EXAMPLES_GOAL_SHARE,
        "unrefuted": [{"id": c.id, "not_proven": str(v.evidence.get("not_proven", ""))[:300]} for c, v in pairs if v.verdict == "holds" and not v.proven],
    }


def natural():
    """Time every claim of the outside check (``tests/test_claims_natural.py``), one by one."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("wb_bench_natural", HERE.parent / "tests" / "test_claims_natural.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rows = []
    true, false = getattr(mod, "ALL_TRUE", mod.TRUE), getattr(mod, "ALL_FALSE", mod.FALSE)
    for name, make in {**true, **false}.items():
        t0 = time.perf_counter()
        c = make()
        t1 = time.perf_counter()
        v = c.evaluate()
        t2 = time.perf_counter()
        rows.append({"id": c.id, "expected": "holds" if name in true else "fails", "label": v.label, "build_seconds": round(t1 - t0, 3),
                     "evaluate_seconds": round(t2 - t1, 3),
                     "exact_model": bool(v.proven and "exact_model" in v.certificate.get("data", {}))})
    return {"benchmark": "tests/test_claims_natural.py claims (robot.symbolic(), ca.solve, Minv, ca.jacobian, PD + g(q))", "claims": rows,
            "proven_true": sum(r["expected"] == "holds" and r["label"].startswith("holds (proven") for r in rows),
            "failed_false": sum(r["expected"] == "fails" and r["label"] == "fails" for r in rows)}


def run(out_dir=None, source="khan2015", with_examples=True):
    """Time the full check of ``source``; write ``<out_dir>/check.json`` and return it."""
    t0 = time.perf_counter()
    from workbench.claims import load_claims

    claims = load_claims(source)
    t_load = time.perf_counter() - t0
    per, counts, proof, kinds = [], {}, {}, {}
    for c in claims:
        t = time.perf_counter()
        v = c.evaluate()
        dt = time.perf_counter() - t
        per.append({"id": c.id, "kind": c.kind, "verdict": v.verdict, "proven": bool(v.proven), "method": (v.certificate or {}).get("method", v.method), "seconds": round(dt, 4)})
        counts[v.verdict] = counts.get(v.verdict, 0) + 1
        split = "proven" if v.proven else ("unrefuted" if v.verdict == "holds" else v.verdict)
        proof[split] = proof.get(split, 0) + 1
        if v.proven:
            kinds[_kind(v)] = kinds.get(_kind(v), 0) + 1
    total = time.perf_counter() - t0
    res = {
        "benchmark": "workbench check --source " + source,
        "goal_seconds": GOAL_S,
        "total_seconds": round(total, 3),
        "load_seconds": round(t_load, 3),
        "meets_goal": total <= GOAL_S,
        "claims": len(claims),
        "verdicts": counts,
        "proof": proof,
        "proven_share_of_holds": round(proof.get("proven", 0) / max(counts.get("holds", 0), 1), 4),
        "proof_kinds": kinds,
        "slowest": sorted(per, key=lambda r: -r["seconds"])[:10],
        "per_claim": per,
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
    }
    if with_examples:
        res["examples"] = examples()
        res["natural"] = natural()
    res["summary"] = {"total_seconds": res["total_seconds"], "goal_seconds": GOAL_S, "claims": len(claims), **counts, **{f"holds_{k}": n for k, n in proof.items() if k in ("proven", "unrefuted")}}
    out = Path(out_dir or HERE / "results") / "check.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    return res


def run_examples_only(out_dir=None, previous=None):
    """Re-measure only the ``examples`` section; the rest is ``previous`` (the existing check.json)."""
    res = dict(previous)
    res["examples"] = examples()
    out = Path(out_dir or HERE / "results") / "check.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    return res


def run_natural_only(out_dir=None, previous=None):
    """Re-measure only the ``natural`` section; the rest is ``previous`` (the existing check.json)."""
    res = dict(previous)
    res["natural"] = natural()
    out = Path(out_dir or HERE / "results") / "check.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", default="khan2015")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--no-examples", action="store_true", help="skip the derivations/examples run")
    ap.add_argument("--examples-only", action="store_true", help="re-measure only the derivations/examples section of check.json")
    ap.add_argument("--natural-only", action="store_true", help="re-measure only the natural-claims section of check.json")
    args = ap.parse_args(argv)
    from workbench.cli.bench import run_into

    if args.examples_only or args.natural_only:
        prev = Path(args.out) / "check.json"
        if not prev.is_file():
            raise SystemExit(f"--examples-only / --natural-only need an existing {prev}")
        again = run_examples_only if args.examples_only else run_natural_only
        res = run_into(again, args.out, json.loads(prev.read_text()), name="check")
    else:
        res = run_into(run, args.out, args.source, not args.no_examples, name="check")
    print(f"{res['claims']} claims in {res['total_seconds']:.1f} s (goal <= {GOAL_S:g} s): {res['verdicts']}; {res['proof']}")
    if "examples" in res:
        e = res["examples"]
        print(f"examples: {e['claims']} claims in {e['total_seconds']:.1f} s (goal <= {EXAMPLES_GOAL_S:g} s): {e['proof']}, "
              f"{e['proven_share_of_holds']:.1%} of holds proven (goal >= {EXAMPLES_GOAL_SHARE:.0%}, met: {e['meets_share_goal']}); {e['proof_kinds']}")
    if "natural" in res:
        nat = res["natural"]
        print(f"natural: {nat['proven_true']} true claims proven, {nat['failed_false']} false ones fail; "
              + ", ".join(f"{r['id']} {r['evaluate_seconds']:.1f} s" for r in nat["claims"]))
    return 0 if res["meets_goal"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
