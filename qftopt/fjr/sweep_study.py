"""The FJR order sweep of ``qftopt fjr``: every structure 0/1 ... 4/5 on the paper's problem
(:func:`qftopt.order_sweep`), with the nonlinear sin(8t) metrics of each verified design.

The sine test of a sweep point is the paper's Table 1 test with its F3 prefilter (the paper's
"realistic" row), on the nominal robot, from rest, for 5 s (``docs/fjr.md``): only the loop
changes between rows.
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable

from ..exceptions import SimulationError

__all__ = ["SWEEP_ORDERS", "sweep_study", "sweep_markdown"]

#: The structures of the case study's sweep: every z/p with z <= p, z <= 4, 1 <= p <= 5 (19).
SWEEP_ORDERS = "0/1..4/5"


def sweep_study(templates: Any, specs: Any, progress: Callable[[str], None], *, sensing: str = "torque",
                executor: Any = None, orders: str = SWEEP_ORDERS, t_final: float = 5.0) -> dict:
    """Run the sweep and the sin(8t) test of every verified point.

    Returns
    -------
    dict
        ``{"orders", "sweep": SweepResult.to_dict(), "sine": [{"structure", "e2", "e_inf", "u_inf"} or
        {"structure", "diverged": message}], "prefilter": "F3", "time_s"}``.

    Examples
    --------
    >>> from qftopt.fjr import paper_problem
    >>> ts, specs = paper_problem()                                     # doctest: +SKIP
    >>> d = sweep_study(ts, specs, print, orders="2/2")                 # doctest: +SKIP
    """
    from .. import order_sweep
    from .paper import paper_design
    from .simulate import simulate

    t0 = time.perf_counter()
    res = order_sweep(templates, specs, orders, executor=executor, limit_poles=0,
                      progress=lambda p, d, n: progress(
                          f"  [{d}/{n}] {p.label}: {p.status}" +
                          (f", k_hf {p.hf_gain_db:.1f} dB" if p.success else f": {p.message[:120]}") +
                          f" ({p.time_s:.1f} s)"))
    F3 = paper_design()["F3"]
    sine = []
    for p in res.points:
        if not p.success:
            continue
        try:
            m = simulate(p.tf(), F3, "sin8", t_final=t_final, initial="rest", sensing=sensing).metrics()
            sine.append({"structure": p.label, **{k: float(m[k]) for k in ("e2", "e_inf", "u_inf")}})
        except SimulationError as exc:
            sine.append({"structure": p.label, "diverged": str(exc)[:200]})
    progress(f"  sweep: {sum(p.success for p in res.points)}/{len(res.points)} structures verified, "
             f"sin(8t) simulated for each ({time.perf_counter() - t0:.1f} s)")
    return {"orders": orders, "sweep": res.to_dict(), "sine": sine, "prefilter": "F3",
            "time_s": time.perf_counter() - t0}


def sweep_markdown(study: dict) -> list[str]:
    """The report section: one row per structure (k_hf, crossover, sin(8t) metrics with F3)."""
    sine = {s["structure"]: s for s in study.get("sine", [])}
    out = ["## Order sweep 0/1 ... 4/5 (`qft.order_sweep`)", "",
           "Every structure of the paper's problem, verified like every design; structures of one relative "
           "degree start from the previous one's design (k_hf never rises along them). sin(8t) with the "
           "paper's F3, nominal robot, from rest, 5 s.", "",
           "| structure | status | k_hf dB | crossover rad/s | s | sin(8t) ‖e‖₂ | ‖e‖∞ | ‖u‖∞ |",
           "|---|---|---|---|---|---|---|---|"]
    for p in study["sweep"]["points"]:
        lab = f"{p['zeros']}/{p['poles']}"
        s = sine.get(lab, {})
        k = f"{p['hf_gain_db']:.1f}" if p["success"] else "—"
        c = f"{p['crossover']:.3g}" if p["success"] and p.get("crossover") is not None else "—"
        if "diverged" in s:
            m = ["diverged", "", ""]
        elif s:
            m = [f"{s['e2']:.4g}", f"{s['e_inf']:.4g}", f"{s['u_inf']:.4g}"]
        else:
            m = ["—", "—", "—"]
        t = p.get("time_s")
        out.append(f"| {lab} | {p['status']} | {k} | {c} | {t:.1f} | " + " | ".join(m) + " |"
                   if t is not None and math.isfinite(t) else f"| {lab} | {p['status']} | {k} | {c} | — | "
                   + " | ".join(m) + " |")
    out += ["", f"Sweep time: {study['time_s']:.1f} s."]
    return out
