"""Synthesis timings: Example 2 (1/2, 2/3) and, with --fjr, the FJR paper problem (2/2).

Runs each case ``--repeat`` times in one process, records the median wall
time split into problem building (pool, bounds check, NLP construction),
solving and verification, the status and the verified k_hf. Writes
``benchmarks/results/synthesis.json`` and ``.md``.

    python benchmarks/synthesis.py [--repeat 5] [--fjr]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import qftopt as qft

HERE = Path(__file__).resolve().parent


def run_case(name, templates, specs, structure, repeat, **kw):
    rows = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = qft.synthesize(templates, specs, structure, raise_on_failure=False, **kw)
        rows.append((time.perf_counter() - t0, res))
    res = rows[-1][1]
    med = lambda key: statistics.median(r.timings.get(key, 0.0) for _, r in rows)  # noqa: E731
    return {"case": name, "structure": structure.label, "status": res.status.value, "success": res.success,
            "hf_gain": res.hf_gain, "hf_gain_db": res.hf_gain_db, "crossover": res.crossover,
            "worst_margin_db": None if res.verification is None else res.verification.worst_margin_db,
            "wall_median_s": statistics.median(t for t, _ in rows),
            "build_median_s": med("build_s"), "solve_median_s": med("solve_s"), "verify_median_s": med("verify_s"),
            "repeat": repeat, "message": res.message}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--fjr", action="store_true", help="also the FJR 2/2 problem (slow)")
    args = ap.parse_args()
    pr = qft.load_problem(HERE.parent / "examples" / "benchmark_ex2.toml")
    out = []
    for z, p in ((1, 2), (2, 3)):
        out.append(run_case("example2", pr.templates, pr.specs, qft.ControllerStructure(z, p), args.repeat))
        print(out[-1], flush=True)
    if args.fjr:
        from qftopt.fjr import paper_design, paper_problem

        t0 = time.perf_counter()
        ts, specs = paper_problem()
        build = time.perf_counter() - t0
        row = run_case("fjr", ts, specs, qft.ControllerStructure(2, 2), max(1, args.repeat // 5),
                       warm_start=paper_design()["G"])
        row["templates_s"] = build
        out.append(row)
        print(out[-1], flush=True)
    res_dir = HERE / "results"
    res_dir.mkdir(exist_ok=True)
    (res_dir / "synthesis.json").write_text(json.dumps(out, indent=2, default=str))
    lines = ["# Synthesis benchmark", "", "| case | structure | status | k_hf (dB) | worst margin (dB) | wall median (s) "
             "| build | solve | verify |", "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in out:
        wm = r["worst_margin_db"]
        lines.append(f"| {r['case']} | {r['structure']} | {r['status']} | {r['hf_gain_db']:.2f} | "
                     f"{'' if wm is None else f'{wm:.4f}'} | {r['wall_median_s']:.2f} | {r['build_median_s']:.2f} | "
                     f"{r['solve_median_s']:.2f} | {r['verify_median_s']:.2f} |")
    (res_dir / "synthesis.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
