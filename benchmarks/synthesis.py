"""Synthesis timings and results: Example 2 (1/2, 2/3), the FJR paper problem (2/2), and the
FJR structure table (every z/p with 0 <= z <= 3, z <= p, 1 <= p <= 4).

Each timed case runs ``--repeat`` times in one process on the same TemplateSet
(the first run also pays for the frequency responses of the dense pool and
verification grids, which the TemplateSet caches: for the FJR's LTIE plants that
is a Laplace-transform quadrature per frequency). Recorded: the first run, the
median wall time, its split into problem building (pool, bounds check, starts,
NLP construction), solving (pre-solve + IPOPT) and verification, the status and the
verified k_hf. ``--compare`` also times the IPOPT-only path (``presolve=False``) in
the same run and records the ratio. Writes ``benchmarks/results/synthesis.json``
and ``.md`` (and ``fjr_structures.json`` / ``.md`` with ``--structures``).

    python benchmarks/synthesis.py [--repeat 5] [--fjr] [--compare] [--structures]

``--cold LABEL`` runs the six single cold calls of the global-phase benchmark (:data:`COLD_CASES`:
Example 2 1/2 and 2/3, FJR 2/2 and 3/3 without a warm start, the Example-1-class disturbance problem
1/2, the QFT Toolbox's Example 1 (qftex1) 1/2), each the first
synthesis of its process's TemplateSet, and writes ``results/synthesis_cold_LABEL.json`` (``--out-dir``
elsewhere): run it with ``PYTHONPATH`` at a worktree of the code before a change and at the code after,
back to back on the same machine; ``--cold-table BEFORE.json AFTER.json`` writes the before/after table
into ``synthesis.json`` (rows ``cold``) and ``synthesis.md``.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path

import qftopt as qft

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
PAPER_K = 2889567.08


def run_case(name, templates, specs, structure, repeat, **kw):
    rows = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = qft.synthesize(templates, specs, structure, raise_on_failure=False, **kw)
        rows.append((time.perf_counter() - t0, res))
    res = rows[-1][1]
    med = lambda key: statistics.median(r.timings.get(key, 0.0) for _, r in rows)  # noqa: E731
    v = res.verification
    return {"case": name, "structure": structure.label, "variant": res.structure.to_dict(),
            "status": res.status.value, "success": res.success,
            "hf_gain": res.hf_gain, "hf_gain_db": res.hf_gain_db, "crossover": res.crossover,
            "worst_margin_db": None if v is None else v.worst_margin_db,
            "family_stable": None if v is None else bool(v.stable),
            "n_verify_omega": None if v is None else int(len(v.omega)),
            "n_verify_plants": None if v is None else int(v.n_plants),
            "verify_range": None if v is None or v.coverage is None else list(v.coverage.omega_range),
            "search_s": None if v is None or v.coverage is None else v.coverage.search_s,
            "search_plants": None if v is None or v.coverage is None else v.coverage.search_plants,
            "refinements": res.refinements,
            "zeros": [] if res.controller is None else [complex(z) for z in res.controller.zeros()],
            "poles": [] if res.controller is None else [complex(p) for p in res.controller.poles()],
            "first_wall_s": rows[0][0], "wall_median_s": statistics.median(t for t, _ in rows),
            "wall_all_s": [t for t, _ in rows],
            "build_median_s": med("build_s"), "solve_median_s": med("solve_s"), "verify_median_s": med("verify_s"),
            "repeat": repeat, "message": res.message, "options": kw.get("options") or {}}


def example1_class_problem():
    """A three-parameter disturbance-rejection problem of the QFT Toolbox's Example 1 class: the servo
    ``k / (s (s/a + 1) (s/b + 1))``, k in [1, 10], a in [1, 10], b in [20, 40] (4 x 4 x 4 grid), robust
    stability |L/(1+L)| <= 1.3 at every design frequency and plant-input disturbance rejection
    |P/(1+L)| <= 0.7 at 0.1, 0.5 and 1 rad/s (0.5 and below: no 1/2 design found, with or without
    the global phase)."""
    p = qft.UncertainPlant.from_expression("k/(s*(s/a+1)*(s/b+1))", {"k": (1, 10), "a": (1, 10), "b": (20, 40)},
                                           nominal={"k": 1, "a": 1, "b": 20})
    ts = qft.TemplateSet.from_plant(p, [0.1, 0.5, 1, 2, 5, 10, 50, 100], points=4)
    return ts, [qft.RobustStability(1.3), qft.InputDisturbance(0.7, omega=[0.1, 0.5, 1])]


def _example2_problem():
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))   # a fresh TemplateSet
    return pr.templates, list(pr.specs), {}


def _fjr_problem():
    from qftopt.fjr import paper_problem
    from qftopt.fjr.report import VERIFICATION_FAMILY

    ts, specs = paper_problem()     # a fresh TemplateSet: each call is cold
    dense_ts, _ = paper_problem(**VERIFICATION_FAMILY)
    return ts, list(specs), {"verification": dense_ts}


def _example1_class():
    ts, specs = example1_class_problem()
    return ts, list(specs), {}


def _toolbox_example1():
    pr = qft.load_problem(qft.examples.path("qft_toolbox_ex1"))   # qftex1, three parameters
    return pr.templates, list(pr.specs), {}


#: The single cold calls: (case, zeros, poles, builder of (templates, specs, synthesize keywords)).
#: ``tests/test_benchmark_reproduction.py`` rebuilds every recorded design from these.
COLD_CASES = (("example2", 1, 2, _example2_problem), ("example2", 2, 3, _example2_problem),
              ("fjr (cold)", 2, 2, _fjr_problem), ("fjr (cold)", 3, 3, _fjr_problem),
              ("example1-class disturbance", 1, 2, _example1_class),
              ("toolbox example 1 (qftex1)", 1, 2, _toolbox_example1))


def cold_call(z: int, p: int, builder) -> qft.SynthesisResult:
    """One cold call of :data:`COLD_CASES` (the benchmark's and the reproduction test's)."""
    ts, specs, kw = builder()
    return qft.synthesize(ts, specs, qft.ControllerStructure(z, p), raise_on_failure=False, **kw)


def _coefficients(G) -> tuple[list, list]:
    return ([float(v) for v in G.num[0][0]], [float(v) for v in G.den[0][0]])


def cold_cases(only: str | None = None) -> list[dict]:
    """The single cold calls of the global-phase benchmark (see the module docstring), with each
    design's coefficients (``num``, ``den``) for the reproduction test."""
    rows = []
    for name, z, p, builder in COLD_CASES:
        if only and only not in name:
            continue
        t0 = time.perf_counter()
        res = cold_call(z, p, builder)
        wall = time.perf_counter() - t0
        red = getattr(res, "reduction", None)
        cov = getattr(res, "global_coverage", None)
        num, den = _coefficients(res.controller) if res.success else (None, None)
        rows.append({"case": name, "structure": f"{z}/{p}", "status": res.status.value, "success": res.success,
                     "hf_gain_db": res.hf_gain_db if res.success else None,
                     "hf_gain": res.hf_gain if res.success else None, "num": num, "den": den,
                     "found_structure": res.structure.label,
                     "variant": [res.structure.zero_pairs, res.structure.pole_pairs],
                     # before a structure reduction (a root parked on the range's bound removed), the k_hf of
                     # the structure asked for
                     "hf_gain_db_asked": (20 * math.log10(red.original_hf_gain) if red is not None
                                          else res.hf_gain_db) if res.success else None,
                     "wall_s": wall, "timings": dict(res.timings),
                     "global_coverage": None if cov is None else cov.to_dict()})
        print(json.dumps({k: rows[-1][k] for k in ("case", "structure", "status", "hf_gain_db",
                                                   "hf_gain_db_asked", "wall_s")}), flush=True)
    return rows


def _cold_md(before: list[dict], after: list[dict]) -> list[str]:
    lines = ["## Single cold calls, before and after the global phase", "",
             "Each a single cold call (a fresh TemplateSet), no warm start; before = the code before the change "
             "(a git worktree, same machine, same session, run back to back). k_hf of the structure asked for "
             "(before any structure reduction).", "",
             "| case | structure | before k_hf (dB) | after k_hf (dB) | before wall (s) | after wall (s) | ratio |",
             "|---|---|---:|---:|---:|---:|---:|"]
    fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
    for a in after:
        b = next((r for r in before if r["case"] == a["case"] and r["structure"] == a["structure"]), None)
        if b is None:
            continue
        lines.append(f"| {a['case']} | {a['structure']} | {fmt(b['hf_gain_db_asked'])} ({b['status']}) | "
                     f"{fmt(a['hf_gain_db_asked'])} ({a['status']}) | {b['wall_s']:.1f} | {a['wall_s']:.1f} | "
                     f"{a['wall_s'] / b['wall_s']:.2f}x |")
    return lines


def _table(rows: list[dict]) -> list[str]:
    lines = ["| case | structure | found variant (zero/pole pairs) | status | k_hf (dB) | crossover (rad/s) "
             "| worst margin (dB) | family stable | first run (s) | wall median (s) | build | solve | verify "
             "| verify share |",
             "|---|---|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        wm = r["worst_margin_db"]
        var = r["variant"]
        ok = r["success"]
        # a failed synthesis has no verified controller: its k_hf and crossover are not results
        found = f"{var['zero_pairs']}/{var['pole_pairs']}" if ok else "-"
        kdb = f"{r['hf_gain_db']:.2f}" if ok else "-"
        wc = f"{r['crossover']:.4g}" if ok else "-"
        fam = r["family_stable"] if ok else "-"
        lines.append(
            f"| {r['case']} | {r['structure']} | {found} | {r['status']} | {kdb} | {wc} | "
            f"{'-' if wm is None else f'{wm:.4f}'} | {fam} | {r['first_wall_s']:.2f} | "
            f"{r['wall_median_s']:.2f} | {r['build_median_s']:.2f} | {r['solve_median_s']:.2f} | "
            f"{r['verify_median_s']:.2f} | {100 * r['verify_median_s'] / max(r['wall_median_s'], 1e-12):.0f}% |")
    fails = [r for r in rows if not r["success"]]
    if fails:
        lines += [""] + [f"* {r['case']} {r['structure']}: {r['message']}" for r in fails]
    return lines


def _structures_md(rows: list[dict]) -> None:
    lines = ["# FJR paper problem: every structure from 0/1 to 3/4", "",
             "297 LTIE plants (9 acceptable outputs x nominal + 32 corners of the ±10 % box), verified on 833 "
             "(17 outputs x nominal, 32 corners, 16 random sets); |T| <= 1.2 "
             "everywhere, tracking spread at the design frequencies. k_hf = lim s^r G(s) (r the relative "
             f"degree); the paper's G (2/2) has {20 * math.log10(PAPER_K):.1f} dB. Single runs "
             "(the first also computes the dense-grid LTIE responses).", ""] + _table(rows)
    ok = [r for r in rows if r["success"] and r["structure"] == "2/2"]
    if ok:
        lines += ["", f"2/2: {20 * math.log10(PAPER_K) - ok[0]['hf_gain_db']:.1f} dB below the paper's G."]
    (RESULTS / "fjr_structures.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--fjr", action="store_true", help="also the FJR 2/2 problem")
    ap.add_argument("--compare", action="store_true", help="also the IPOPT-only path (presolve=False)")
    ap.add_argument("--structures", action="store_true", help="the FJR structure table (slow)")
    ap.add_argument("--tables", action="store_true", help="only rewrite the markdown tables from the JSON results")
    ap.add_argument("--cold", metavar="LABEL", help="the single cold calls; writes synthesis_cold_LABEL.json")
    ap.add_argument("--only", help="with --cold: only the cases whose name contains this")
    ap.add_argument("--out-dir", type=Path, default=RESULTS)
    ap.add_argument("--cold-table", nargs=2, metavar=("BEFORE", "AFTER"), type=Path)
    args = ap.parse_args()
    if args.cold:
        args.out_dir.mkdir(parents=True, exist_ok=True)
        (args.out_dir / f"synthesis_cold_{args.cold}.json").write_text(
            json.dumps(cold_cases(args.only), indent=2, default=str))
        return
    if args.cold_table:
        before, after = (json.loads(p.read_text()) for p in args.cold_table)
        rows = [r for r in json.loads((RESULTS / "synthesis.json").read_text()) if r.get("case") != "cold"]
        rows.append({"case": "cold", "before": before, "after": after})
        (RESULTS / "synthesis.json").write_text(json.dumps(rows, indent=2, default=str))
        _synthesis_md(rows)
        return
    if args.tables:
        _structures_md(json.loads((RESULTS / "fjr_structures.json").read_text()))
        _synthesis_md(json.loads((RESULTS / "synthesis.json").read_text()))
        return
    RESULTS.mkdir(exist_ok=True)
    out = []
    if not args.structures or args.fjr:
        pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
        for z, p in ((1, 2), (2, 3)):
            out.append(run_case("example2", pr.templates, pr.specs, qft.ControllerStructure(z, p), args.repeat))
            print(out[-1], flush=True)
            if args.compare:
                out.append(run_case("example2 (IPOPT only)", pr.templates, pr.specs, qft.ControllerStructure(z, p),
                                    max(1, args.repeat // 2), options={"presolve": False}))
                print(out[-1], flush=True)
    if args.fjr or args.structures:
        from qftopt.fjr import paper_design, paper_problem

        from qftopt.fjr.report import VERIFICATION_FAMILY

        t0 = time.perf_counter()
        ts, specs = paper_problem()
        t_templates = time.perf_counter() - t0
        t0 = time.perf_counter()
        dense_ts, _ = paper_problem(**VERIFICATION_FAMILY)   # the denser LTIE family for verification
        t_dense = time.perf_counter() - t0
        G = paper_design()["G"]
    if args.fjr:
        row = run_case("fjr", ts, specs, qft.ControllerStructure(2, 2), args.repeat, warm_start=G,
                       verification=dense_ts)
        row["templates_s"], row["verification_templates_s"] = t_templates, t_dense
        out.append(row)
        print(out[-1], flush=True)
        if args.compare:
            out.append(run_case("fjr (IPOPT only)", ts, specs, qft.ControllerStructure(2, 2), 1, warm_start=G,
                                verification=dense_ts, options={"presolve": False}))
            print(out[-1], flush=True)
    if out:
        (RESULTS / "synthesis.json").write_text(json.dumps(out, indent=2, default=str))
        _synthesis_md(out)
    if args.structures:
        rows = []
        for p in range(1, 5):
            for z in range(0, min(p, 3) + 1):
                row = run_case("fjr", ts, specs, qft.ControllerStructure(z, p), 1, warm_start=G if (z, p) == (2, 2)
                               else None, verification=dense_ts)
                rows.append(row)
                print(row, flush=True)
        (RESULTS / "fjr_structures.json").write_text(json.dumps(rows, indent=2, default=str))
        _structures_md(rows)


def _synthesis_md(out: list[dict]) -> None:
    """``synthesis.md`` from the rows of ``synthesis.json``."""
    cold = [r for r in out if r.get("case") == "cold"]
    out = [r for r in out if r.get("case") != "cold"]
    if out:
        lines = ["# Synthesis benchmark", "",
                 "Same process, same TemplateSet for the repeats; the first run also computes (and caches) "
                 "the plants' responses on the dense pool and verification grids.", ""] + _table(out)
        ratios = []
        for base in ("example2", "fjr"):
            a = [r for r in out if r["case"] == base]
            b = [r for r in out if r["case"] == f"{base} (IPOPT only)"]
            for ra, rb in zip(a, b):
                ratios.append(f"* {base} {ra['structure']}: IPOPT-only / pre-solve wall median = "
                              f"{rb['wall_median_s'] / ra['wall_median_s']:.2f}x "
                              f"(k_hf {rb['hf_gain_db']:.2f} vs {ra['hf_gain_db']:.2f} dB)")
        if ratios:
            lines += ["", "Ratios measured in this run:", ""] + ratios
        if cold:
            lines += [""] + _cold_md(cold[-1]["before"], cold[-1]["after"])
        (RESULTS / "synthesis.md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))


if __name__ == "__main__":
    main()
