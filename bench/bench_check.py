"""Benchmark of ``workbench check`` (issue 3): time of the full khan2015 check.

Goal: the whole check (chapters 3, 5 and 6, every claim evaluated: proof search with
certificates, seeded sampling, IPOPT from several starts, 200-bit confirmation of
counterexamples) in <= 60 s on the 2-core machine. Writes ``bench/results/check.json``:
total and per-claim times, verdict counts, proven / unrefuted split.

Run: ``python bench/bench_check.py [--source khan2015]``.
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
GOAL_S = 60.0


def run(out_dir=None, source="khan2015"):
    """Time the full check of ``source``; write ``<out_dir>/check.json`` and return it."""
    t0 = time.perf_counter()
    from workbench.claims import load_claims

    claims = load_claims(source)
    t_load = time.perf_counter() - t0
    per, counts, proof = [], {}, {}
    for c in claims:
        t = time.perf_counter()
        v = c.evaluate()
        dt = time.perf_counter() - t
        per.append({"id": c.id, "kind": c.kind, "verdict": v.verdict, "proven": bool(v.proven), "method": (v.certificate or {}).get("method", v.method), "seconds": round(dt, 4)})
        counts[v.verdict] = counts.get(v.verdict, 0) + 1
        split = "proven" if v.proven else ("unrefuted" if v.verdict == "holds" else v.verdict)
        proof[split] = proof.get(split, 0) + 1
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
        "slowest": sorted(per, key=lambda r: -r["seconds"])[:10],
        "per_claim": per,
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
    }
    res["summary"] = {"total_seconds": res["total_seconds"], "goal_seconds": GOAL_S, "claims": len(claims), **counts, **{f"holds_{k}": n for k, n in proof.items() if k in ("proven", "unrefuted")}}
    out = Path(out_dir or HERE / "results") / "check.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", default="khan2015")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args(argv)
    from workbench.bench import run_into

    res = run_into(run, args.out, args.source, name="check")
    print(f"{res['claims']} claims in {res['total_seconds']:.1f} s (goal <= {GOAL_S:g} s): {res['verdicts']}; {res['proof']}")
    return 0 if res["meets_goal"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
