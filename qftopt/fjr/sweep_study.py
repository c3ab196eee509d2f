"""The FJR order sweep of ``qftopt fjr``: every structure 0/1 ... 4/5 on the paper's problem
(:func:`qftopt.order_sweep`), with the nonlinear sin(8t) metrics of each verified design.

The sine test of a sweep point is the paper's Table 1 test with its F3 prefilter (the paper's
"realistic" row), on the nominal robot, from rest, for 5 s (``docs/fjr.md``): only the loop
changes between rows.
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import threading
import time
from typing import Any, Callable

from ..exceptions import SimulationError

__all__ = ["SWEEP_ORDERS", "SWEEP_OPTIONS", "BackgroundSweep", "sweep_study", "sweep_markdown"]

#: The structures of the case study's sweep: every z/p with z <= p <= 3 (9), the low orders the
#: synthesis's global phase scans. (Until issue 17 it was 0/1..4/5; with the structure reduction
#: 4/4, 3/5 and 4/5 came out as the lower structures 3/4 and 2/5 they are, at 37-240 s each.)
SWEEP_ORDERS = "0/1..3/3"
#: The case study's sweep options: the pre-solve's verdict answers a structure no start reaches
#: (``fallback=False``: status ``not_found`` with the least violation as evidence, never
#: ``infeasible``); the zero-less FJR structures 0/1..0/3 are such (docs/synthesis.md), and the
#: IPOPT multistart from their raw starts costs minutes for the same verdict.
SWEEP_OPTIONS = {"fallback": False}

def _private_templates(templates: Any) -> Any:
    """``templates`` with a private copy of its LTIE family's transform cache.

    The sweep's templates are pickled (with that cache) in a background thread while the calling
    thread keeps filling the shared cache: a private copy, taken now, is what every worker gets,
    whatever the timing.
    """
    from .equivalent import LTIEFamily

    fam = getattr(templates.response_fn, "__self__", None)
    if not isinstance(fam, LTIEFamily):
        return templates
    own = dataclasses.replace(fam, _cache={a: dict(v) for a, v in fam._cache.items()})
    return dataclasses.replace(templates, response_fn=own.response)


def _point_line(p: Any, done: int, total: int) -> str:
    return (f"  [{done}/{total}] {p.label}: {p.status}" +
            (f", k_hf {p.hf_gain_db:.1f} dB" if p.success else f": {p.message.splitlines()[0][:160]}") +
            f" ({p.time_s:.1f} s)")


class BackgroundSweep:
    """The order sweep of :func:`sweep_study`, started now on ``executor`` and collected later.

    A thread of the calling process submits the structures (:func:`qftopt.order_sweep`) and
    waits for them; the caller meanwhile does other work. Progress lines are kept and handed over
    by :meth:`result`, so the caller prints them in its own order. ``options`` are the synthesis
    options of every structure (:func:`qftopt.order_sweep`'s; default: its defaults).

    Examples
    --------
    >>> import concurrent.futures as cf
    >>> from qftopt.fjr import paper_problem
    >>> ts, specs = paper_problem()                                             # doctest: +SKIP
    >>> with cf.ProcessPoolExecutor(2) as ex:                                   # doctest: +SKIP
    ...     bg = BackgroundSweep(ts, specs, ex, orders="1/1,2/2")
    ...     res, lines, wall = bg.result()
    """

    def __init__(self, templates: Any, specs: Any, executor: Any, *, orders: str = SWEEP_ORDERS,
                 options: dict | None = SWEEP_OPTIONS) -> None:
        from .. import order_sweep

        self.orders = orders
        self._lines: list[str] = []
        self._lock = threading.Lock()
        self._t0 = time.perf_counter()
        self._thread = cf.ThreadPoolExecutor(1, thread_name_prefix="fjr-sweep")
        self._future = self._thread.submit(
            order_sweep, _private_templates(templates), list(specs), orders, executor=executor, limit_poles=0,
            options=None if options is None else dict(options), progress=self._record)
        self._wall = math.nan

    def _record(self, p: Any, done: int, total: int) -> None:
        with self._lock:
            self._lines.append(_point_line(p, done, total))
            self._wall = time.perf_counter() - self._t0

    def result(self) -> tuple[Any, list[str], float]:
        """``(SweepResult, progress lines, wall time from the start to the last structure)``; waits."""
        try:
            res = self._future.result()
        finally:
            self._thread.shutdown(wait=True)
        with self._lock:
            return res, list(self._lines), self._wall


def _sine_row(label: str, num: list, den: list, sensing: str, t_final: float) -> dict:
    """The sin(8t) metrics of one sweep point's controller with the paper's F3 (runs in a worker)."""
    import control

    from .paper import paper_design
    from .simulate import simulate

    try:
        m = simulate(control.tf(num, den), paper_design()["F3"], "sin8", t_final=t_final, initial="rest",
                     sensing=sensing).metrics()
        return {"structure": label, **{k: float(m[k]) for k in ("e2", "e_inf", "u_inf")}}
    except SimulationError as exc:
        return {"structure": label, "diverged": str(exc)[:200]}


def sweep_study(templates: Any, specs: Any, progress: Callable[[str], None], *, sensing: str = "torque",
                executor: Any = None, orders: str = SWEEP_ORDERS, t_final: float = 5.0,
                background: BackgroundSweep | None = None) -> dict:
    """Run the sweep and the sin(8t) test of every verified point.

    With ``background`` (a
    :class:`BackgroundSweep` started earlier on ``executor``) its result is collected instead of
    a new sweep being run. The sine tests run on ``executor`` when one is given (one task per
    verified structure; the results are the same as in the calling process).

    Returns
    -------
    dict
        ``{"orders", "sweep": SweepResult.to_dict(), "sine": [{"structure", "e2", "e_inf", "u_inf"} or
        {"structure", "diverged": message}], "prefilter": "F3", "time_s"}``; ``time_s`` is the wall
        time from the sweep's start to its last sine test.

    Examples
    --------
    >>> from qftopt.fjr import paper_problem
    >>> ts, specs = paper_problem()                                     # doctest: +SKIP
    >>> d = sweep_study(ts, specs, print, orders="2/2")                 # doctest: +SKIP
    """
    t0 = time.perf_counter()
    if background is None:
        from .. import order_sweep

        res = order_sweep(templates, specs, orders, executor=executor, limit_poles=0, options=dict(SWEEP_OPTIONS),
                          progress=lambda p, d, n: progress(_point_line(p, d, n)))
        started = t0
    else:
        res, lines, _ = background.result()
        orders = background.orders
        for line in lines:
            progress(line)
        started = background._t0
    ok = [p for p in res.points if p.success]
    args = [(p.label, p.controller["num"], p.controller["den"], sensing, t_final) for p in ok]
    if executor is not None:
        futures = [executor.submit(_sine_row, *a) for a in args]
        sine = [f.result() for f in futures]
    else:
        sine = [_sine_row(*a) for a in args]
    wall = time.perf_counter() - started
    progress(f"  sweep: {len(ok)}/{len(res.points)} structures verified, "
             f"sin(8t) simulated for each ({wall:.1f} s)")
    return {"orders": orders, "sweep": res.to_dict(), "sine": sine, "prefilter": "F3", "time_s": wall}


def sweep_markdown(study: dict) -> list[str]:
    """The report section: one row per structure (k_hf, crossover, sin(8t) metrics with F3)."""
    sine = {s["structure"]: s for s in study.get("sine", [])}
    orders = str(study.get("orders", SWEEP_ORDERS)).replace("..", " ... ")
    out = [f"## Order sweep {orders} (`qft.order_sweep`)", "",
           "Every structure of the paper's problem, verified like every design; k_hf at each design's "
           "effective structure (a root parked on the search range's bound is removed); structures of one "
           "relative degree also start from the previous one's design. A structure no pre-solved start "
           "reaches is `not_found` (fallback=False), `infeasible` only with a proof. sin(8t) with the "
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
