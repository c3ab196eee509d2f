"""The two synthesis backends side by side in one run: IPOPT (cold multistart), the convex backend
(fixed poles, sequential convex programming, ``qftopt/synthesis/convex.py``) and IPOPT warm-started
from the convex solution. Recorded per case and run: status, verified k_hf (and dB), the
verification's worst margin, wall time. Writes ``benchmarks/results/backends.json`` and ``.md``.

Cases: the small catalogue problems (``servo``, ``first_order``), Example 2 1/2 and 2/3
(``ex2_1_2``, ``ex2_2_3``) and the FJR paper problem 2/2 and 3/3 (``fjr_2_2``, ``fjr_3_3``).

    python benchmarks/backends.py [--cases servo,first_order,ex2_1_2] [--time-limit 300]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import qftopt as qft

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE.parent / "tests"))


def _cases():
    from problems import CATALOGUE

    cat = {c.name: c for c in CATALOGUE}

    def ex2(z, p):
        def build():
            pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
            return pr.templates, list(pr.specs), qft.ControllerStructure(z, p)
        return build

    def fjr(z, p):
        def build():
            from qftopt.fjr import paper_problem

            ts, specs = paper_problem()
            return ts, list(specs), qft.ControllerStructure(z, p)
        return build

    return {"servo": cat["servo_lead_lag"].build, "first_order": cat["first_order_lag"].build,
            "ex2_1_2": ex2(1, 2), "ex2_2_3": ex2(2, 3), "fjr_2_2": fjr(2, 2), "fjr_3_3": fjr(3, 3)}


def _run(ts, specs, st, **kw) -> tuple[dict, object]:
    t0 = time.perf_counter()
    res = qft.synthesize(ts, specs, st, raise_on_failure=False, **kw)
    wall = time.perf_counter() - t0
    v = res.verification
    return ({"status": res.status.value, "success": res.success,
             "hf_gain": res.hf_gain if res.success else None,
             "hf_gain_db": res.hf_gain_db if res.success else None,
             "worst_margin_db": None if v is None else v.worst_margin_db,
             "stable": None if v is None else bool(v.stable), "wall_s": wall,
             "refinements": res.refinements, "n_solves": res.n_solves, "message": res.message[:300],
             "controller": None if res.controller is None or not res.success else
             {"num": [float(c) for c in res.controller.num[0][0]], "den": [float(c) for c in res.controller.den[0][0]]}},
            res)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="servo,first_order,ex2_1_2,ex2_2_3,fjr_2_2,fjr_3_3")
    ap.add_argument("--time-limit", type=float, default=300.0, help="per convex run (s)")
    ap.add_argument("--out", default="backends")
    ap.add_argument("--no-limits", dest="limits", action="store_false", help="skip the high-order asymptote")
    ap.add_argument("--tables", action="store_true", help="only rewrite the markdown from the JSON results")
    args = ap.parse_args(argv)
    if args.tables:
        doc = json.loads((RESULTS / f"{args.out}.json").read_text())
        (RESULTS / f"{args.out}.md").write_text(
            "\n".join(_markdown(doc["rows"], doc["time_limit_s"]) + _limit_md(doc["limits"])) + "\n")
        return 0
    builders = _cases()
    rows = []
    for name in args.cases.split(","):
        t0 = time.perf_counter()
        ts, specs, st = builders[name]()
        build_s = time.perf_counter() - t0
        row = {"case": name, "structure": st.label, "build_templates_s": build_s}
        row["ipopt"], _ = _run(ts, specs, st, backend="ipopt")
        row["convex"], cres = _run(ts, specs, st, backend="convex", options={"time_limit": args.time_limit})
        if cres.success:
            row["ipopt_warm"], _ = _run(ts, specs, st, backend="ipopt", warm_start=cres.controller)
            row["ipopt_warm_only"], _ = _run(ts, specs, st, backend="ipopt", warm_start=cres.controller,
                                             options={"n_starts": 0})
        else:
            row["ipopt_warm"] = row["ipopt_warm_only"] = None
        a, b = row["ipopt"]["hf_gain_db"], row["convex"]["hf_gain_db"]
        row["convex_minus_ipopt_db"] = None if a is None or b is None else b - a
        rows.append(row)
        print(json.dumps({k: (v if not isinstance(v, dict) else {kk: v[kk] for kk in
                                                                ("success", "hf_gain_db", "wall_s")})
                          for k, v in row.items()}), flush=True)
    limits = _limits(rows, builders, args) if args.limits else []
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.out}.json").write_text(json.dumps({"rows": rows, "limits": limits,
                                                          "time_limit_s": args.time_limit}, indent=1))
    (RESULTS / f"{args.out}.md").write_text("\n".join(_markdown(rows, args.time_limit) + _limit_md(limits)) + "\n")
    return 0


def _limits(rows: list[dict], builders: dict, args) -> list[dict]:
    """The high-order asymptote (:func:`qftopt.hf_gain_limit`) of each problem, from the verified IPOPT
    design of its highest order in this run (the lowest k_hf of that relative degree)."""
    import control

    from qftopt.synthesis.limit import limit_row

    out = []
    for prob, cases in (("ex2", ("ex2_2_3", "ex2_1_2")), ("fjr", ("fjr_3_3", "fjr_2_2"))):
        src = next((r for c in cases for r in rows if r["case"] == c and r["ipopt"]["success"]), None)
        if src is None:
            continue
        ts, specs, _ = builders[src["case"]]()
        start = control.tf(src["ipopt"]["controller"]["num"], src["ipopt"]["controller"]["den"])
        for n in (8, 10, 12):
            # chained: each from the previous limit (its poles kept, two more added): never higher
            t0 = time.perf_counter()
            res = qft.hf_gain_limit(ts, specs, start, n, options={"time_limit": args.time_limit})
            if res.success:
                start = res.controller
            row = {"problem": prob, "start": src["case"], "start_hf_gain_db": src["ipopt"]["hf_gain_db"],
                   "n_poles": n, **limit_row(res), "wall_s": time.perf_counter() - t0}
            row["message"] = row["message"][:300]
            out.append(row)
            print(json.dumps({k: row[k] for k in ("problem", "n_poles", "status", "hf_gain_db", "wall_s")}), flush=True)
    return out


def _limit_md(limits: list[dict]) -> list[str]:
    if not limits:
        return []
    out = ["", "## The high-order asymptote (`qft.hf_gain_limit`)", "",
           "Fixed poles: the start's own plus log-spaced ones over and above the band; numerator with the "
           "start's relative degree; start: the verified IPOPT design of the highest order above for 8 poles, "
           "then the previous limit (chained, so never higher).", "",
           "| problem | start | start k_hf dB | poles | structure | status | k_hf dB | worst margin dB | s |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in limits:
        out.append(f"| {r['problem']} | {r['start']} | {r['start_hf_gain_db']:.2f} | {r['n_poles']} | "
                   f"{r['structure']} | {r['status']} | {_fmt(r, 'hf_gain_db', '.2f')} | "
                   f"{_fmt(r, 'worst_margin_db', '.3g')} | {r['wall_s']:.1f} |")
    return out


def _fmt(r: dict | None, key: str, spec: str) -> str:
    if r is None or r.get(key) is None:
        return "—"
    v = r[key]
    return format(v, spec) if isinstance(v, (int, float)) and math.isfinite(v) else str(v)


def _degrees(col: dict | None) -> tuple[int, int] | None:
    """(zeros, poles) of a recorded controller, from its coefficients (None without one)."""
    if not col or not col.get("controller"):
        return None
    num = list(col["controller"]["num"])
    while len(num) > 1 and num[0] == 0.0:
        num.pop(0)
    return len(num) - 1, len(col["controller"]["den"]) - 1


def _relative_degree(col: dict | None) -> int | None:
    d = _degrees(col)
    return None if d is None else d[1] - d[0]


def _khf(col: dict | None, row: dict) -> str:
    """k_hf in dB, marked with the effective structure when the design's degrees differ from the row's."""
    txt = _fmt(col, "hf_gain_db", ".2f")
    d = _degrees(col)
    z, p = (int(v) for v in row["structure"].split("/"))
    return txt if d is None or d == (z, p) else f"{txt} *(as {d[0]}/{d[1]})*"


def _markdown(rows: list[dict], limit: float) -> list[str]:
    out = ["# Synthesis backends side by side (`benchmarks/backends.py`)", "",
           f"IPOPT: cold multistart (default options). Convex: `backend=\"convex\"` (time limit {limit:g} s). "
           "IPOPT warm: IPOPT with `warm_start=` the convex controller on top of its cold starts; warm only: "
           "the same with `n_starts=0` (the warm start alone). k_hf in dB (20 log10), verified; "
           "worst margin from `qft.verify` (negative = met); wall time in s.", "",
           "| case | structure | IPOPT k_hf dB | IPOPT s | convex k_hf dB | convex status | convex margin dB | "
           "convex s | convex - IPOPT dB | IPOPT warm k_hf dB | IPOPT warm s | warm only k_hf dB | warm only s |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ip, cv, wm, wo = r["ipopt"], r["convex"], r["ipopt_warm"], r.get("ipopt_warm_only")
        same = _relative_degree(ip) == _relative_degree(cv)
        diff = _fmt(r, 'convex_minus_ipopt_db', '+.3f') if same else "— (rel. degrees differ)"
        out.append(f"| {r['case']} | {r['structure']} | {_khf(ip, r)} | {_fmt(ip, 'wall_s', '.1f')} | "
                   f"{_khf(cv, r)} | {cv['status']} | {_fmt(cv, 'worst_margin_db', '.3g')} | "
                   f"{_fmt(cv, 'wall_s', '.1f')} | {diff} | "
                   f"{_khf(wm, r)} | {_fmt(wm, 'wall_s', '.1f')} | "
                   f"{_khf(wo, r)} | {_fmt(wo, 'wall_s', '.1f')} |")
    out += ["", "A k_hf marked *(as z/p)* is that of a design reported as the lower structure it is (a root "
            "parked at the root range's bound that the loop does not need is removed, `qftopt/synthesis/reduce.py`): "
            "k_hf = lim s^r G(s) at its own relative degree r, so it is not comparable with a k_hf at another "
            "relative degree (no difference is given then).", "", "Convex failures (message):", ""]
    out += [f"* {r['case']}: {r['convex']['message']}" for r in rows if not r["convex"]["success"]]
    return out


if __name__ == "__main__":
    raise SystemExit(main())
