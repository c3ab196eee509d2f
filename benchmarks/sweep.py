"""Order sweeps at scale (`qft.order_sweep`): the FJR sweep of ``qftopt fjr`` (0/1 ... 3/3, 9 structures,
``fallback=False``: :data:`qftopt.fjr.sweep_study.SWEEP_ORDERS` and ``SWEEP_OPTIONS``) serial, on a
process pool and on a 2-worker Dask LocalCluster, in one run; and the Example 2 sweep. Writes
``benchmarks/results/sweep.json`` and ``sweep.md``: the sweep tables, the timing table (wall time and
speed-up over serial) and the time to report each infeasible structure.

    python benchmarks/sweep.py [--workers 2] [--skip-dask]
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import sys
import time
from pathlib import Path

import qftopt as qft

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE.parent / "tests"))

from qftopt.fjr.sweep_study import SWEEP_OPTIONS as FJR_OPTIONS  # noqa: E402
from qftopt.fjr.sweep_study import SWEEP_ORDERS as FJR_ORDERS  # noqa: E402

EX2_ORDERS = "0/1..3/4"


def _timed(label: str, ts, specs, orders, executor, limit_poles: int = 0,
           options: dict | None = None) -> tuple[dict, object]:
    t0 = time.perf_counter()
    res = qft.order_sweep(ts, specs, orders, executor=executor, limit_poles=limit_poles,
                          options=None if options is None else dict(options))
    wall = time.perf_counter() - t0
    print(f"{label}: {wall:.1f} s, {sum(p.success for p in res.points)}/{len(res.points)} verified", flush=True)
    return {"run": label, "wall_s": wall, "workers": res.workers}, res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-dask", action="store_true")
    args = ap.parse_args(argv)
    from qftopt.fjr import paper_problem

    ts, specs = paper_problem()
    timing = []
    row, serial = _timed("serial (1 process)", ts, specs, FJR_ORDERS, cf.ProcessPoolExecutor(1),
                         options=FJR_OPTIONS)
    timing.append(row)
    row, pool = _timed(f"process pool ({args.workers})", ts, specs, FJR_ORDERS,
                       cf.ProcessPoolExecutor(args.workers), options=FJR_OPTIONS)
    timing.append(row)
    dask_res = None
    if not args.skip_dask:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as lc, Client(lc) as client:
            row, dask_res = _timed(f"Dask LocalCluster ({args.workers} workers)", ts, specs, FJR_ORDERS,
                                   client, options=FJR_OPTIONS)
            timing.append(row)
    for r in timing:
        r["speedup_over_serial"] = timing[0]["wall_s"] / r["wall_s"]
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    _, ex2 = _timed("Example 2 (process pool, with the limit)", pr.templates, list(pr.specs), EX2_ORDERS,
                    cf.ProcessPoolExecutor(args.workers), limit_poles=10)
    RESULTS.mkdir(exist_ok=True)
    out = {"fjr": pool.to_dict(), "fjr_serial": serial.to_dict(), "ex2": ex2.to_dict(), "timing": timing,
           "fjr_dask": None if dask_res is None else dask_res.to_dict(), "fjr_orders": FJR_ORDERS,
           "fjr_options": FJR_OPTIONS, "ex2_orders": EX2_ORDERS}
    (RESULTS / "sweep.json").write_text(json.dumps(out, indent=1, default=float))
    md = ["# Order sweeps (`benchmarks/sweep.py`)", "",
          f"Machine: {args.workers} worker(s) on this 2-core machine; IPOPT backend; one run.", "",
          f"## Timing, FJR sweep {FJR_ORDERS} ({len(pool.points)} structures, options {FJR_OPTIONS})", "", "| run | wall s | speed-up over serial |",
          "|---|---|---|"]
    md += [f"| {r['run']} | {r['wall_s']:.1f} | {r['speedup_over_serial']:.2f} |" for r in timing]
    md += ["", "## FJR sweep (process pool)", "", pool.to_markdown(), "", "## Example 2 sweep", "", ex2.to_markdown(),
           "", "## Infeasible structures: time to report, and why", "", "| problem | structure | s | reason |",
           "|---|---|---|---|"]
    for name, res in (("FJR", pool), ("Example 2", ex2)):
        md += [f"| {name} | {p.label} | {p.time_s:.1f} | {p.message[:160]} |" for p in res.points if not p.success]
    (RESULTS / "sweep.md").write_text("\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
