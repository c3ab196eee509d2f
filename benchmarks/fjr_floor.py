"""The physical floor of the FJR (issue 9): the least peak torque with which the nonlinear
robot, from rest, keeps |sin(8t) - q1(t)| <= e_max on [0, 5 s], against e_max.

For each e_max: :func:`qftopt.fjr.torque_floor` (LP on a geometric-then-uniform grid,
sequential re-linearization about the nonlinear trajectory, nonlinear check of the LP
torque), its wall time, the achieved nonlinear max|e|; the log-log power-law fit; a
grid-refinement check at two bounds (``--no-refine`` skips it); the steady-state torque
of sin(8t) (inverse dynamics) and Table 1 of the paper against the floor at the paper's
own e_inf. Writes ``benchmarks/results/fjr_floor.json`` and ``.md`` (``--plot FILE`` also
draws :func:`qftopt.plotting.plot_effort_accuracy`).

    python benchmarks/fjr_floor.py [--no-refine] [--plot fjr_floor.png]
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np
import scipy

from qftopt.fjr import TABLE1, FJRParameters, steady_state_torque, torque_floor, torque_floor_curve

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
E_VALUES = (0.04, 0.05, 0.07, 0.1, 0.15, 0.2, 0.3, 0.323, 0.4, 0.5)
REFINED = {"n_intervals": 1000, "h_min": 5e-6, "growth": 1.025}
PAPER_NAMES = {"QFT (F2)": "QFT (F2)", "QFT (F3)": "QFT (F3)", "Robust PID": "Robust PID",
               "Composite H-infinity": "Composite H-inf"}


def _row(r) -> dict:
    d = r.to_dict()
    d["excess_rel"] = r.e_inf / r.e_max - 1.0 if math.isfinite(r.e_inf) else None
    return d


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-refine", action="store_true", help="skip the grid-refinement check")
    ap.add_argument("--plot", type=Path, default=None, help="also save the effort/accuracy chart here")
    args = ap.parse_args()
    params = FJRParameters()

    t0 = time.perf_counter()
    curve = torque_floor_curve(E_VALUES)
    curve_s = time.perf_counter() - t0
    for r in curve.points:
        print(f"e_max {r.e_max:g}: {r.status} u_peak {r.u_peak:.6g} e_inf {r.e_inf:.6g} "
              f"LPs {r.iterations} {r.wall_s:.2f} s", flush=True)
    ok = [r for r in curve.points if r.success]
    e = np.array([r.e_max for r in ok])
    u = np.array([r.u_peak for r in ok])
    local = [{"e_from": float(e[i]), "e_to": float(e[i + 1]),
              "slope": float(np.log(u[i + 1] / u[i]) / np.log(e[i + 1] / e[i]))} for i in range(len(ok) - 1)]

    # the paper's designs against the floor at their own e_inf
    paper = []
    for name, m in TABLE1.items():
        r = torque_floor(m["e_inf"])
        paper.append({"name": PAPER_NAMES.get(name, name), "e_inf": m["e_inf"], "u_inf": m["u_inf"],
                      "floor": r.u_peak, "floor_success": r.success, "floor_e_inf": r.e_inf,
                      "ratio": m["u_inf"] / r.u_peak if r.success else None, "wall_s": r.wall_s})
        print(f"paper {name}: e_inf {m['e_inf']} u_inf {m['u_inf']:.3g} floor {r.u_peak:.4g} "
              f"ratio {m['u_inf'] / r.u_peak:.3g}", flush=True)

    refine = []
    if not args.no_refine:
        for em in (0.04, 0.3):
            base = next(r for r in curve.points if r.e_max == em)
            fine = torque_floor(em, **REFINED)
            refine.append({"e_max": em, "default_u_peak": base.u_peak, "default_n_intervals": base.n_intervals,
                           "refined_u_peak": fine.u_peak, "refined_n_intervals": fine.n_intervals,
                           "refined_e_inf": fine.e_inf, "refined_success": fine.success,
                           "rel_change": fine.u_peak / base.u_peak - 1.0, "refined_wall_s": fine.wall_s,
                           "refined_grid": REFINED})
            print(f"refined e_max {em}: {fine.u_peak:.6g} vs {base.u_peak:.6g} "
                  f"({fine.u_peak / base.u_peak - 1:+.2e}), {fine.wall_s:.1f} s", flush=True)

    tt = np.linspace(0.0, 2 * np.pi / 8, 20001)
    u_ss = steady_state_torque(tt, params=params)
    steady = {"peak": float(np.max(np.abs(u_ss))), "t_at_peak": float(tt[np.argmax(np.abs(u_ss))]),
              "note": "inverse dynamics of q1 = sin 8t (u = J q2'' + I q1'' + m g L sin q1, "
                      "q2 = q1 + (I q1'' + m g L sin q1)/k); needs the matching non-rest initial state"}

    out = {"e_values": list(E_VALUES), "points": [_row(r) for r in curve.points], "exponent": curve.exponent,
           "coefficient": curve.coefficient, "fit_rms_log10": curve.fit_rms, "local_slopes": local,
           "curve_wall_s": curve_s, "paper": paper, "refinement": refine, "steady_state_torque": steady,
           "settings": {"t_final": 5.0, "reference": [1.0, 8.0], "n_intervals": 500, "h_min": 1e-5,
                        "growth": 1.05, "n_check": 9, "n_verify": 16, "tol": 1e-3, "solver": "highs-ipm",
                        "params": params.to_dict()},
           "environment": {"python": platform.python_version(), "numpy": np.__version__,
                           "scipy": scipy.__version__, "machine": platform.machine()}}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "fjr_floor.json").write_text(json.dumps(out, indent=2, default=str))
    _markdown(out)
    if args.plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        from qftopt.plotting import plot_effort_accuracy, save_figure

        rows = [{"name": p["name"], "e_inf": p["e_inf"], "u_inf": p["u_inf"], "kind": "paper"} for p in paper]
        save_figure(plot_effort_accuracy(curve, rows), args.plot)


def _markdown(out: dict) -> None:
    lines = ["# FJR physical floor: least peak torque for |sin(8t) - q1| <= e_max", "",
             "Nominal robot (m = I = J = L = 1, g = 9.8, k = 100), from rest, T = 5 s. Piecewise-constant "
             "torque on a grid graded geometrically from 1e-5 s (ratio 1.05) up to the uniform step 0.01 s "
             f"({out['points'][0]['n_intervals']} intervals); the error bound at the grid points and 9 "
             "intermediate points per interval; LP (HiGHS interior point) on the robot linearized about "
             "the reference, then about the nonlinear trajectory of the previous torque. `u_peak` is the "
             "LP optimum; `nonlinear e_inf` the max |e| of the nonlinear robot under that torque (DOP853 "
             "per interval, 16 points + the check points per interval). Single runs, one process.", "",
             "| e_max (rad) | u_peak (N m) | nonlinear e_inf (rad) | e_inf / e_max - 1 | LPs | status | time (s) |",
             "|---:|---:|---:|---:|---:|---|---:|"]
    for p in out["points"]:
        rel = p["excess_rel"]
        lines.append(f"| {p['e_max']:g} | {p['u_peak']:.4g} | {p['e_inf']:.6g} | "
                     f"{'-' if rel is None else f'{rel:+.1e}'} | {p['iterations']} | {p['status']} | "
                     f"{p['wall_s']:.2f} |")
    lines += ["", f"Power-law fit (log-log least squares, all points): u_peak = {out['coefficient']:.4g} "
                  f"e_max^{out['exponent']:.3f} (rms log10 residual {out['fit_rms_log10']:.3g}). "
                  f"Whole curve: {out['curve_wall_s']:.1f} s.", "",
              "Local slopes d log u / d log e: "
              + ", ".join(f"{s['e_from']:g}–{s['e_to']:g}: {s['slope']:.2f}" for s in out["local_slopes"]) + "."]
    if out["refinement"]:
        lines += ["", "Grid refinement (h_min 5e-6 s, ratio 1.025, uniform step 0.005 s):", "",
                  "| e_max | u_peak default | u_peak refined | relative change | refined e_inf | refined time (s) |",
                  "|---:|---:|---:|---:|---:|---:|"]
        for r in out["refinement"]:
            lines.append(f"| {r['e_max']:g} | {r['default_u_peak']:.6g} ({r['default_n_intervals']}) | "
                         f"{r['refined_u_peak']:.6g} ({r['refined_n_intervals']}) | {r['rel_change']:+.1e} | "
                         f"{r['refined_e_inf']:.6g} | {r['refined_wall_s']:.1f} |")
    ss = out["steady_state_torque"]
    lines += ["", f"Steady-state torque of sin(8t) (inverse dynamics, not from rest): peak {ss['peak']:.2f} N m.",
              "", "Table 1 of the paper against the floor at the same e_inf:", "",
              "| design | e_inf (rad) | u_inf (N m) | floor at e_inf (N m) | u_inf / floor |",
              "|---|---:|---:|---:|---:|"]
    for p in out["paper"]:
        ratio = "-" if p["ratio"] is None else f"{p['ratio']:.3g}"
        lines.append(f"| {p['name']} | {p['e_inf']:g} | {p['u_inf']:.3g} | {p['floor']:.4g} | {ratio} |")
    (RESULTS / "fjr_floor.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
