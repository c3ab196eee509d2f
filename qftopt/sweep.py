"""Order-performance sweeps: every controller structure of a list, in parallel, monotone along nests.

:func:`order_sweep` synthesizes one controller per structure ``zeros/poles``
and returns a :class:`SweepResult` (a :class:`SweepPoint` per structure, the
high-order convex asymptote, ``to_dict`` / ``to_markdown`` / ``plot``).

* **Parallel.** Structures run through any :class:`concurrent.futures.Executor`
  (default: a process pool sized to the machine) or a ``dask.distributed``
  ``Client`` (through ``client.get_executor()``), which is how a sweep goes to a
  cluster.
* **Monotone by construction.** Structures of equal relative degree form a chain
  ``z/p -> (z+1)/(p+1) -> ...``: each starts from its predecessor's verified
  controller with a cancelling zero-pole pair added (:func:`pad`), which the
  larger structure represents exactly; when its own synthesis is no better, the
  padded predecessor is its result (status ``inherited``). So ``k_hf`` never rises
  along a chain. Chains run in parallel; each chain is serial.
* **Fast answers for what cannot be done.** Specs infeasible at a design
  frequency and structures that violate a spec in a limit (``omega -> 0, inf``)
  are reported before any solve (:func:`qftopt.synthesize`'s checks); otherwise
  the pre-solve from every start is the phase-1 solve: when no start reaches a
  feasible point, its least violation is the answer (``fallback=False``), with
  the binding spec and frequency, instead of the IPOPT multistart from the raw
  starts.
* **Resumable.** With ``store=PATH`` every finished point is appended to a JSON
  lines file keyed by the problem's fingerprint; a rerun skips what is there.
"""
from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from .controllers import ControllerStructure
from .exceptions import InputError
from .specs import Spec, Tracking
from .templates import TemplateSet

__all__ = ["SweepPoint", "SweepResult", "order_sweep", "parse_orders", "pad", "chains"]


@dataclass(frozen=True)
class SweepPoint:
    """One structure of a sweep: the verified design (or why there is none)."""

    zeros: int
    poles: int
    success: bool
    status: str
    hf_gain: float
    hf_gain_db: float
    crossover: float
    worst_margin_db: float | None
    controller: dict | None          #: ``{"num": [...], "den": [...]}``, highest power first
    prefilter: dict | None
    time_s: float
    message: str = ""
    warm_from: str | None = None     #: the structure whose design was this one's warm start
    warnings: tuple = ()             #: the design's warnings (:attr:`SynthesisResult.warnings`)

    @property
    def label(self) -> str:
        return f"{self.zeros}/{self.poles}"

    @property
    def relative_degree(self) -> int:
        return self.poles - self.zeros

    def tf(self) -> Any:
        """The controller as a ``control.TransferFunction`` (None without one)."""
        import control

        return None if self.controller is None else control.tf(self.controller["num"], self.controller["den"])

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("hf_gain", "hf_gain_db", "crossover"):
            if not math.isfinite(d[k]):
                d[k] = None
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SweepPoint":
        d = dict(d)
        for k in ("hf_gain", "hf_gain_db", "crossover"):
            d[k] = math.nan if d.get(k) is None else float(d[k])
        d["warnings"] = tuple(d.get("warnings") or ())
        return cls(**{k: d.get(k) for k in cls.__dataclass_fields__})


@dataclass(frozen=True)
class SweepResult:
    """The points of a sweep (in the order asked), the asymptote, and timings.

    Examples
    --------
    >>> r = SweepResult((SweepPoint(0, 1, True, "optimal", 10.0, 20.0, 1.0, -0.1, None, None, 0.5),))
    >>> r.to_dict()["points"][0]["hf_gain_db"], r.success
    (20.0, True)
    """

    points: tuple
    asymptote: tuple = ()
    total_s: float = math.nan
    workers: int = 1
    fingerprint: str = ""

    @property
    def success(self) -> bool:
        """True when at least one structure has a verified design."""
        return any(p.success for p in self.points)

    def point(self, zeros: int, poles: int) -> SweepPoint:
        for p in self.points:
            if (p.zeros, p.poles) == (zeros, poles):
                return p
        raise KeyError(f"{zeros}/{poles} is not in this sweep")

    def to_dict(self) -> dict:
        """``{"points": [...], "asymptote": [...], "total_s", "workers"}``: the form of ``qftopt sweep --json``."""
        return {"points": [p.to_dict() for p in self.points], "asymptote": list(self.asymptote),
                "total_s": None if not math.isfinite(self.total_s) else self.total_s, "workers": self.workers,
                "fingerprint": self.fingerprint}

    def to_markdown(self) -> str:
        """A table: structure, status, k_hf (dB), crossover, worst margin, time, warm start."""
        rows = ["| structure | status | k_hf dB | crossover rad/s | worst margin dB | s | warm start |",
                "|---|---|---|---|---|---|---|"]
        for p in self.points:
            k = f"{p.hf_gain_db:.2f}" if p.success else "—"
            c = f"{p.crossover:.4g}" if p.success and math.isfinite(p.crossover) else "—"
            m = f"{p.worst_margin_db:.3g}" if p.worst_margin_db is not None else "—"
            rows.append(f"| {p.label} | {p.status} | {k} | {c} | {m} | {p.time_s:.1f} | {p.warm_from or ''} |")
        for a in self.asymptote:
            k = f"{a['hf_gain_db']:.2f} dB" if a.get("success") else a.get("status", "failed")
            rows.append(f"\nlimit, relative degree {a['relative_degree']} ({a['n_poles']} fixed poles from "
                        f"{a['start']}): {k}")
        return "\n".join(rows) + "\n"

    def plot(self, axes: Any = None) -> Any:
        """The Pareto chart: order against ``k_hf`` (with the asymptote) and against the crossover, side
        by side (:func:`qftopt.plotting.plot_order_sweep`); ``axes``: two matplotlib Axes (default: a new
        figure). Returns the two :class:`~qftopt.plotting.QFTPlot` (each with ``.ax``, ``.figure`` and its
        artists)."""
        from .plotting import plot_order_sweep

        new = axes is None
        if new:
            import matplotlib.pyplot as plt

            _, axes = plt.subplots(1, 2, figsize=(12.0, 4.5))
        pts = self.to_dict()["points"]
        out = (plot_order_sweep(pts, list(self.asymptote), ax=axes[0]),
               plot_order_sweep(pts, ax=axes[1], quantity="crossover"))
        if new:
            out[0].figure.tight_layout()
        return out

    def __repr__(self) -> str:
        ok = sum(p.success for p in self.points)
        return f"SweepResult({len(self.points)} structures, {ok} verified, {self.total_s:.1f} s)"


# ----------------------------------------------------------------------------- orders
def parse_orders(text: str) -> list[tuple[int, int]]:
    """``"0/1,1/2"`` or ranges ``"0/1..4/5"`` (every ``z/p`` with ``z0 <= z <= z1``, ``p0 <= p <= p1``,
    ``z <= p``) as ``(zeros, poles)`` pairs, in order, without repeats.

    Examples
    --------
    >>> parse_orders("0/1,1/2")
    [(0, 1), (1, 2)]
    >>> len(parse_orders("0/1..4/5"))
    19
    """
    out: list[tuple[int, int]] = []
    for item in (t.strip() for t in str(text).split(",")):
        if not item:
            continue
        try:
            if ".." in item:
                a, b = item.split("..")
                (z0, p0), (z1, p1) = (tuple(int(v) for v in x.split("/")) for x in (a, b))
                pairs = [(z, p) for p in range(p0, p1 + 1) for z in range(z0, z1 + 1) if z <= p]
            else:
                z, p = (int(v) for v in item.split("/"))
                pairs = [(z, p)]
        except ValueError:
            raise InputError(f"orders: expected Z/P pairs like 0/1,1/2 or a range 0/1..4/5, got {item!r}") from None
        for z, p in pairs:
            if z < 0 or p < 0:
                raise InputError(f"orders: {z}/{p} has a negative count")
            if z > p:
                raise InputError(f"orders: {z}/{p} is improper (more zeros than poles)")
            if (z, p) not in out:
                out.append((z, p))
    if not out:
        raise InputError("orders: no structure given")
    return out


def chains(orders: Sequence[tuple[int, int]]) -> list[list[tuple[int, int]]]:
    """The structures grouped by relative degree, each group sorted by order: within a chain each
    structure contains the previous one's roots (plus more), so it can start from its design.

    Examples
    --------
    >>> chains([(0, 1), (1, 1), (1, 2), (2, 2), (0, 2)])
    [[(1, 1), (2, 2)], [(0, 1), (1, 2)], [(0, 2)]]
    """
    by: dict[int, list] = {}
    for z, p in orders:
        by.setdefault(p - z, []).append((z, p))
    return [sorted(v) for _, v in sorted(by.items())]


def pad(controller: dict, k: int, at: float) -> dict:
    """The controller with ``k`` cancelling zero-pole pairs at ``-at`` (the same transfer function
    in a structure with ``k`` more zeros and poles).

    Examples
    --------
    >>> pad({"num": [2.0], "den": [1.0, 1.0]}, 1, 10.0)
    {'num': [2.0, 20.0], 'den': [1.0, 11.0, 10.0]}
    """
    f = np.real(np.poly(np.full(int(k), -float(at)))) if k > 0 else np.array([1.0])
    return {"num": np.polymul(controller["num"], f).tolist(), "den": np.polymul(controller["den"], f).tolist()}


# ----------------------------------------------------------------------------- fingerprint and store
def fingerprint(templates: TemplateSet, specs: Sequence[Spec], backend: str, options: dict | None,
                prefilter: Any) -> str:
    """A hash of what determines a sweep's points (templates' responses, specs, backend, options)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(templates.omega, float).tobytes())
    h.update(np.ascontiguousarray(templates.response(templates.omega), complex).tobytes())
    h.update(repr([repr(s) for s in specs]).encode())
    h.update(json.dumps([backend, options or {}, repr(prefilter)], sort_keys=True, default=str).encode())
    return h.hexdigest()[:16]


def _load_store(path: Path, key: str) -> dict[tuple[int, int], SweepPoint]:
    out: dict[tuple[int, int], SweepPoint] = {}
    if not path.exists():
        return out
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue            # a line cut by an interruption
        if rec.get("fingerprint") == key:
            p = SweepPoint.from_dict(rec["point"])
            out[(p.zeros, p.poles)] = p
    return out


def _append_store(path: Path, key: str, point: SweepPoint) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as f:
        f.write(json.dumps({"fingerprint": key, "point": point.to_dict()}) + "\n")


# ----------------------------------------------------------------------------- one point (runs in a worker)
def design_point(templates: TemplateSet, specs: Sequence[Spec], zeros: int, poles: int, backend: str,
                 options: dict | None, warm: dict | None, warm_from: str | None, prefilter: Any) -> SweepPoint:
    """Synthesize one structure (in a worker process): screening, synthesis from the warm start, the
    padded warm start kept when the synthesis is no better, the prefilter when asked."""
    from .synthesis import synthesize

    t0 = time.perf_counter()
    st = ControllerStructure(zeros, poles)
    G0 = None
    if warm is not None:
        import control

        G0 = control.tf(warm["num"], warm["den"])
    res = synthesize(templates, specs, st, backend=backend, options=options, warm_start=G0, raise_on_failure=False)
    if warm is not None and warm.get("hf_gain") is not None and \
            (not res.success or res.hf_gain > warm["hf_gain"] * (1 + 1e-9)):
        # no better than the padded predecessor: that controller is this structure's design
        return SweepPoint(zeros, poles, True, "inherited", float(warm["hf_gain"]), float(20 * math.log10(warm["hf_gain"])),
                          float(warm["crossover"]), warm.get("worst_margin_db"),
                          {"num": list(warm["num"]), "den": list(warm["den"])}, warm.get("prefilter"),
                          time.perf_counter() - t0,
                          f"the {warm_from} design with a cancelling zero-pole pair (the synthesis found "
                          + (f"k_hf {res.hf_gain:.4g}" if res.success else f"no design: {res.status.value}") + ")",
                          warm_from, tuple(warm.get("warnings") or ()))
    ctrl = None
    if res.controller is not None and res.success:
        ctrl = {"num": np.asarray(res.controller.num[0][0], float).tolist(),
                "den": np.asarray(res.controller.den[0][0], float).tolist()}
    pre = _prefilter(templates, specs, res, prefilter) if res.success and prefilter is not None else None
    v = res.verification
    return SweepPoint(zeros, poles, bool(res.success), res.status.value,
                      float(res.hf_gain) if res.success else math.nan,
                      float(res.hf_gain_db) if res.success else math.nan,
                      float(res.crossover) if res.success else math.nan,
                      None if v is None else float(v.worst_margin_db), ctrl, pre, time.perf_counter() - t0,
                      res.message, warm_from, tuple(res.warnings))


def _prefilter(templates: TemplateSet, specs: Sequence[Spec], res: Any, structure: Any) -> dict | None:
    tracking = [s for s in specs if isinstance(s, Tracking)]
    if not tracking:
        return None
    from .prefilter import synthesize_prefilter

    pre = synthesize_prefilter(templates, res.controller, tracking[0], structure, raise_on_failure=False)
    if not pre.success or pre.prefilter is None:
        return {"success": False, "status": pre.status.value, "message": pre.message[:300]}
    return {"success": True, "num": np.asarray(pre.prefilter.num[0][0], float).tolist(),
            "den": np.asarray(pre.prefilter.den[0][0], float).tolist()}


# ----------------------------------------------------------------------------- the sweep
def _executor_of(executor: Any) -> tuple[Any, bool, int]:
    """(executor, owned, workers): a Dask ``Client`` becomes its executor interface."""
    if executor is None:
        n = max(1, os.cpu_count() or 1)
        return cf.ProcessPoolExecutor(max_workers=n), True, n
    if hasattr(executor, "get_executor") and hasattr(executor, "scheduler_info"):      # dask.distributed.Client
        n = len(executor.scheduler_info().get("workers", {})) or 1
        return executor.get_executor(), False, n
    if not hasattr(executor, "submit"):
        raise InputError(f"executor must be a concurrent.futures.Executor or a dask Client, got {type(executor).__name__}")
    return executor, False, int(getattr(executor, "_max_workers", 1) or 1)


def order_sweep(templates: TemplateSet, specs: Sequence[Spec], orders: Iterable | str, *, executor: Any = None,
                backend: str = "ipopt", prefilter: Any = None, options: dict | None = None,
                progress: Callable[[SweepPoint, int, int], None] | None = None, store: Any = None,
                limit_poles: int = 10) -> SweepResult:
    """Synthesize every structure of ``orders`` and return the order-performance trade-off.

    Parameters
    ----------
    templates, specs
        The problem, as for :func:`qftopt.synthesize`.
    orders : str or iterable of (zeros, poles)
        ``"0/1,1/2"``, ``"0/1..4/5"`` (:func:`parse_orders`) or pairs.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where the structures run. Default: a process pool with one worker per CPU. A Dask
        ``Client`` is used through ``client.get_executor()``. Chains of equal relative degree run in
        parallel, each chain serially (:func:`chains`).
    backend : {"ipopt", "convex"}
    prefilter : PrefilterStructure, optional
        When given and the specs have a tracking spec, the prefilter of every verified point.
    options : dict, optional
        Options of :func:`qftopt.synthesize` for every structure (``fallback`` defaults to False here:
        a structure that no start pre-solves to a feasible point is reported infeasible at once).
    progress : callable(point, done, total), optional
        Called in the calling process as each structure finishes (the library never prints).
    store : path, optional
        JSON lines file: finished points are appended as they finish, and points already there for
        the same problem (:func:`fingerprint`) are not recomputed (resume after an interruption).
    limit_poles : int
        Poles of the high-order convex limit per relative degree (:func:`qftopt.hf_gain_limit`, from
        the best verified point of that relative degree); 0: none.

    Returns
    -------
    SweepResult

    Examples
    --------
    >>> import concurrent.futures as cf
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
    >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)
    >>> with cf.ThreadPoolExecutor(2) as ex:
    ...     r = qft.order_sweep(ts, [qft.RobustStability(1.3)], "0/1,1/1,1/2,2/2", executor=ex, limit_poles=0)
    >>> [p.label for p in r.points], r.point(2, 2).hf_gain <= r.point(1, 1).hf_gain
    (['0/1', '1/1', '1/2', '2/2'], True)
    """
    # pairs are checked like text (negative, improper, repeats)
    pairs = parse_orders(orders if isinstance(orders, str) else ",".join(f"{int(z)}/{int(p)}" for z, p in orders))
    specs = list(specs)
    options = {"fallback": False, **dict(options or {})}
    t0 = time.perf_counter()
    key = fingerprint(templates, specs, backend, options, prefilter)
    path = None if store is None else Path(store)
    done: dict[tuple[int, int], SweepPoint] = {} if path is None else _load_store(path, key)
    ex, owned, workers = _executor_of(executor)
    try:
        _run_chains(ex, templates, specs, pairs, backend, options, prefilter, done, path, key, progress)
    finally:
        if owned:
            ex.shutdown(wait=True)
    points = tuple(done[pq] for pq in pairs)
    asym: tuple = ()
    if limit_poles:
        from .synthesis.limit import sweep_asymptote

        asym = tuple(sweep_asymptote(templates, specs, [p.to_dict() for p in points], limit_poles, options=options))
    return SweepResult(points, asym, time.perf_counter() - t0, workers, key)


def _run_chains(ex: Any, templates, specs, pairs, backend, options, prefilter, done, path, key, progress) -> None:
    """Submit the first pending structure of every chain; as each finishes, its chain's next one
    (warm-started from it) is submitted."""
    total = len(pairs)
    queues = [list(c) for c in chains(pairs)]
    running: dict[Any, int] = {}
    last: list[SweepPoint | None] = [None] * len(queues)

    def submit_next(i: int) -> None:
        q = queues[i]
        while q:
            pq = q.pop(0)
            if pq in done:                     # resumed: nothing to compute, but it feeds the chain
                last[i] = done[pq] if done[pq].success else last[i]
                continue
            warm, frm = None, None
            prev = last[i]
            if prev is not None and prev.success and prev.controller is not None:
                k = pq[1] - prev.poles
                top = float(np.max(templates.omega))
                warm = {**pad(prev.controller, k, top), "hf_gain": prev.hf_gain, "crossover": prev.crossover,
                        "worst_margin_db": prev.worst_margin_db, "prefilter": prev.prefilter,
                        "warnings": prev.warnings}
                frm = prev.label
            fut = ex.submit(design_point, templates, specs, pq[0], pq[1], backend, options, warm, frm, prefilter)
            running[fut] = i
            return

    for i in range(len(queues)):
        submit_next(i)
    while running:
        finished, _ = cf.wait(list(running), return_when=cf.FIRST_COMPLETED)
        for fut in finished:
            i = running.pop(fut)
            pt = fut.result()
            done[(pt.zeros, pt.poles)] = pt
            if path is not None:
                _append_store(path, key, pt)
            if pt.success:
                last[i] = pt
            if progress is not None:
                progress(pt, sum(1 for pq in pairs if pq in done), total)
            submit_next(i)
