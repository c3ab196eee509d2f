"""Order-performance sweeps: every controller structure of a list, in parallel, monotone along nests.

:func:`order_sweep` synthesizes one controller per structure ``zeros/poles``
and returns a :class:`SweepResult` (a :class:`SweepPoint` per structure, the
high-order convex asymptote, ``to_dict`` / ``to_markdown`` / ``plot``).

* **Parallel.** Structures run through any :class:`concurrent.futures.Executor`
  (default: a process pool sized to the machine) or a ``dask.distributed``
  ``Client`` (through ``client.get_executor()``), which is how a sweep goes to a
  cluster.
* **Monotone by construction.** Structures of equal relative degree form a chain
  ``z/p -> (z+1)/(p+1) -> ...``. Each structure gets its own cold synthesis (exactly
  what :func:`qftopt.synthesize` gives with the same options, so the sweep finds every
  structure that ``qftopt design`` finds), a synthesis warm-started from its
  predecessor's verified controller (:func:`pad_to`), and the predecessor itself with a
  cancelling zero-pole pair added (:func:`pad`), which the larger structure represents
  exactly; the best verified of the three is its point (status ``inherited`` when it is
  the padded predecessor). So ``k_hf`` never rises along a chain. Chains run in
  parallel; each chain is serial.
* **k_hf at the effective relative degree.** A design whose root sat on the bound of
  the search range is reported as the lower structure it is
  (:mod:`qftopt.synthesis.reduce`): the point's ``effective_zeros/effective_poles`` say
  which, and its ``hf_gain`` is at that relative degree. Designs are compared by
  :meth:`SweepPoint.rank` (a higher effective relative degree first: its ``k_hf`` at a
  lower one is 0; then the lower ``k_hf``), and the chart draws each effective relative
  degree as its own series.
* **Infeasible only with a proof.** A point is ``infeasible`` only when the synthesis
  proved it before any solve (a spec pair impossible at one design frequency, a spec
  violated in a limit ``omega -> 0, inf``, a plant no controller of the structure
  stabilizes: :attr:`SynthesisResult.proof`); a search that found nothing is
  ``not_found``, with its evidence (the least violation, the binding spec and
  frequency, what was searched: :attr:`SweepPoint.evidence`).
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
import dataclasses
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from .controllers import ControllerStructure
from .exceptions import InputError
from .specs import Spec, Tracking
from .templates import TemplateSet

__all__ = ["SweepPoint", "SweepResult", "order_sweep", "parse_orders", "pad", "pad_to", "chains"]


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
    #: the structure the controller is (``None``: the one searched): lower when a root parked on the bound of
    #: the search range was removed (:mod:`qftopt.synthesis.reduce`); ``hf_gain`` is at its relative degree
    effective_zeros: int | None = None
    effective_poles: int | None = None
    reduction: dict | None = None    #: :meth:`qftopt.synthesis.reduce.Reduction.to_dict` of the design
    #: ``not_found``: the search's evidence (least violation, binding spec and frequency, what was searched);
    #: ``infeasible``: the proof (``{"proof": "specs" | "limits" | "stabilizability", "binding": [...]}``)
    evidence: dict | None = None
    #: which run gave the point: ``"cold"`` (the structure's own synthesis, as ``qftopt design``), ``"warm"``
    #: (the synthesis from the predecessor's design), ``"inherited"`` (the padded predecessor), ``""``: none
    source: str = ""

    @property
    def label(self) -> str:
        return f"{self.zeros}/{self.poles}"

    @property
    def relative_degree(self) -> int:
        return self.poles - self.zeros

    @property
    def effective_label(self) -> str:
        """``"Z/P"`` of the structure the controller is (the searched one unless reduced)."""
        return f"{self.effective_structure[0]}/{self.effective_structure[1]}"

    @property
    def effective_structure(self) -> tuple[int, int]:
        """``(zeros, poles)`` of the structure the controller is."""
        if self.effective_zeros is None or self.effective_poles is None:
            return self.zeros, self.poles
        return int(self.effective_zeros), int(self.effective_poles)

    @property
    def effective_relative_degree(self) -> int:
        """The relative degree ``hf_gain`` is measured at (``k_hf = lim s^r G(s)``)."""
        z, p = self.effective_structure
        return p - z

    def rank(self) -> tuple[int, float]:
        """Sort key of verified designs of one structure: a higher effective relative degree first (its
        ``k_hf`` at a lower relative degree is 0), then the lower ``k_hf``."""
        return (-self.effective_relative_degree, self.hf_gain if self.success else math.inf)

    def tf(self) -> Any:
        """The controller as a ``control.TransferFunction`` (None without one)."""
        import control

        if self.controller is None:
            return None
        dt = self.controller.get("dt")          # a discrete controller: coefficients in z
        return control.tf(self.controller["num"], self.controller["den"], *([] if dt is None else [float(dt)]))

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("hf_gain", "hf_gain_db", "crossover"):
            if not math.isfinite(d[k]):
                d[k] = None
        d["effective_zeros"], d["effective_poles"] = self.effective_structure
        d["effective_relative_degree"] = self.effective_relative_degree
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
        rows = ["| structure | status | is (r) | k_hf dB | crossover rad/s | worst margin dB | s | warm start |",
                "|---|---|---|---|---|---|---|---|"]
        for p in self.points:
            k = f"{p.hf_gain_db:.2f}" if p.success else _why_not(p)
            c = f"{p.crossover:.4g}" if p.success and math.isfinite(p.crossover) else "—"
            m = f"{p.worst_margin_db:.3g}" if p.worst_margin_db is not None else "—"
            eff = f"{p.effective_label} ({p.effective_relative_degree})" if p.success else "—"
            rows.append(f"| {p.label} | {p.status} | {eff} | {k} | {c} | {m} | {p.time_s:.1f} | {p.warm_from or ''} |")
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


def _why_not(p: SweepPoint) -> str:
    """``—``, or for a failed point its proof / least violation, short."""
    e = p.evidence or {}
    if e.get("proof"):
        return f"proof: {e['proof']}"
    lv = e.get("least_violation_db")
    b = (e.get("binding") or [{}])[0]
    if lv is not None:
        where = f" ({b.get('kind', '')} at {b['omega']:.4g} rad/s)" if b.get("omega") is not None else ""
        return f"least violation {lv:.3g} dB{where}"
    return "—"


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


def pad_to(controller: dict, have: tuple[int, int], want: tuple[int, int], at: float, far: float) -> dict:
    """A controller of ``want = (zeros, poles)`` roots near ``controller`` (``have`` roots): cancelling
    zero-pole pairs at ``-at`` where both counts grow (exact), the roots left over placed at ``-far``
    with the gain rescaled so that the loop is unchanged at low frequency (the limit ``far -> inf`` of
    the same loop: a reduced design's warm start in the structure it was reduced from).

    Examples
    --------
    >>> c = pad_to({"num": [2.0], "den": [1.0, 1.0]}, (0, 1), (2, 2), 10.0, 1000.0)
    >>> len(c["num"]) - 1, len(c["den"]) - 1, round(c["num"][-1] / c["den"][-1], 9)
    (2, 2, 2.0)
    """
    dz, dp = want[0] - have[0], want[1] - have[1]
    if dz < 0 or dp < 0:
        raise InputError(f"pad_to: {have[0]}/{have[1]} does not fit in {want[0]}/{want[1]}")
    k = min(dz, dp)
    out = pad(controller, k, at)
    num, den = np.asarray(out["num"], float), np.asarray(out["den"], float)
    for _ in range(dz - k):
        num = np.polymul(num, [1.0 / far, 1.0])
    for _ in range(dp - k):
        den = np.polymul(den, [1.0 / far, 1.0])
    return {"num": num.tolist(), "den": den.tolist()}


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
    """Synthesize one structure (in a worker process): the structure's own cold synthesis (what
    :func:`qftopt.synthesize` gives with the same options); when it does not beat the padded
    predecessor (or fails), the synthesis from the warm start; and the padded predecessor itself. The
    best verified of these (:meth:`SweepPoint.rank`) is the point. No verified design: ``infeasible``
    with the synthesis' proof, else ``not_found`` with the search's evidence."""
    from .synthesis import synthesize

    from .synthesis.discrete import templates_dt

    t0 = time.perf_counter()
    dt = templates_dt(templates)          # sampled templates: a discrete structure of their sample time
    st = ControllerStructure(zeros, poles, dt=dt)
    cold = synthesize(templates, specs, st, backend=backend, options=options, raise_on_failure=False)
    results = [cold]
    inherit = None if warm is None or warm.get("hf_gain") is None else _inherited(zeros, poles, warm, warm_from, [])
    cold_pt = _point_of(zeros, poles, cold, warm_from)
    # the warm-started synthesis only where it can pay: the cold design does not beat the padded predecessor
    if warm is not None and not cold.proof and (inherit is None or not cold_pt.success
                                                or not cold_pt.rank() < inherit.rank()):
        import control

        G0 = control.tf(warm["warm_num"], warm["warm_den"], *([] if dt is None else [dt]))
        results.append(synthesize(templates, specs, st, backend=backend, options=options, warm_start=G0,
                                  raise_on_failure=False))
    own = [dataclasses.replace(_point_of(zeros, poles, r, warm_from), source="cold" if r is cold else "warm")
           for r in results]
    # the best verified one (the cold run first among equals: it is what qftopt design gives)
    verified = [(q, r) for q, r in zip(own, results) if q.success]
    best, res = min(verified, key=lambda qr: qr[0].rank()) if verified else (None, None)
    if inherit is not None:
        inh = _inherited(zeros, poles, warm, warm_from, results)
        if best is None or inh.rank() < best.rank():
            best, res = inh, None
    if best is None:
        best = dataclasses.replace(own[0], source="")   # the cold run's failure: its proof or its evidence
    elif res is not None and prefilter is not None:
        best = dataclasses.replace(best, prefilter=_prefilter(templates, specs, res, prefilter))
    return dataclasses.replace(best, time_s=time.perf_counter() - t0)


def _point_of(zeros: int, poles: int, res: Any, warm_from: str | None) -> SweepPoint:
    """The :class:`SweepPoint` of one synthesis result of ``zeros/poles``."""
    if not res.success:
        status = "infeasible" if res.proof else "not_found"
        return SweepPoint(zeros, poles, False, status, math.nan, math.nan, math.nan, None, None, None,
                          float(res.timings.get("total_s", math.nan)), res.message, warm_from, (),
                          evidence=_evidence(res))
    ctrl = {"num": np.asarray(res.controller.num[0][0], float).tolist(),
            "den": np.asarray(res.controller.den[0][0], float).tolist()}
    if res.structure.dt is not None:      # coefficients in z
        ctrl["dt"] = float(res.structure.dt)
    v = res.verification
    eff = res.structure
    return SweepPoint(zeros, poles, True, res.status.value, float(res.hf_gain), float(res.hf_gain_db),
                      float(res.crossover), None if v is None else float(v.worst_margin_db), ctrl, None,
                      float(res.timings.get("total_s", math.nan)), res.message, warm_from, tuple(res.warnings),
                      eff.zeros, eff.poles, None if res.reduction is None else res.reduction.to_dict())


def _evidence(res: Any) -> dict:
    """Why a structure has no verified design: the proof, or what the search found and covered."""
    binding = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in b.items()
                if k in ("spec", "kind", "omega", "margin_db", "limit", "plant")} for b in list(res.binding)[:3]]
    if res.proof:
        return {"proof": res.proof, "binding": binding}
    v = res.verification
    least = (max(b["margin_db"] for b in res.binding) if res.binding else
             float(v.worst_margin_db) if v is not None else None)
    cov = getattr(res, "global_coverage", None)
    searched = {"starts": res.n_starts, "solves": res.n_solves, "rounds": res.rounds,
                "refinements": res.refinements, "variants": len(res.structure.variants())
                if res.structure.complex_pairs else 1}
    if cov is not None and hasattr(cov, "to_dict"):
        searched["global_phase"] = cov.to_dict()
    return {"synthesis_status": res.status.value,
            "least_violation_db": None if least is None or not math.isfinite(least) else float(least),
            "binding": binding, "verification": None if v is None else v.message.split("\n")[0],
            "searched": searched}


def _inherited(zeros: int, poles: int, warm: dict, warm_from: str | None, results: list) -> SweepPoint:
    """The padded predecessor as this structure's design (status ``inherited``)."""
    found = [f"k_hf {r.hf_gain:.4g} ({r.structure.label})" if r.success else f"no design: {r.status.value}"
             for r in results]
    return SweepPoint(zeros, poles, True, "inherited", float(warm["hf_gain"]), float(20 * math.log10(warm["hf_gain"])),
                      float(warm["crossover"]), warm.get("worst_margin_db"),
                      {"num": list(warm["num"]), "den": list(warm["den"]),
                       **({"dt": warm["dt"]} if warm.get("dt") is not None else {})}, warm.get("prefilter"), 0.0,
                      f"the {warm_from} design with a cancelling zero-pole pair (the synthesis found "
                      + ", ".join(found) + ")", warm_from, tuple(warm.get("warnings") or ()),
                      *warm.get("effective", (None, None)), warm.get("reduction"), source="inherited")


def _prefilter(templates: TemplateSet, specs: Sequence[Spec], res: Any, structure: Any) -> dict | None:
    tracking = [s for s in specs if isinstance(s, Tracking)]
    if not tracking:
        return None
    from .prefilter import synthesize_prefilter

    pre = synthesize_prefilter(templates, res.controller, tracking[0], structure, raise_on_failure=False)
    if not pre.success or pre.prefilter is None:
        return {"success": False, "status": pre.status.value, "message": pre.message[:300]}
    return {"success": True, "num": np.asarray(pre.prefilter.num[0][0], float).tolist(),
            "den": np.asarray(pre.prefilter.den[0][0], float).tolist(), **({} if pre.dt is None else {"dt": pre.dt})}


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
        Options of :func:`qftopt.synthesize` for every structure, used as given (the same defaults as
        ``qftopt design``: a structure ``qftopt design`` verifies is verified here too).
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
    options = dict(options or {})          # the options of qftopt.synthesize, as qftopt design uses them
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

        # each point at its effective structure (k_hf of a reduced design is at that relative degree)
        eff = [{**p.to_dict(), "zeros": p.effective_structure[0], "poles": p.effective_structure[1]} for p in points]
        asym = tuple(sweep_asymptote(templates, specs, eff, limit_poles, options=options))
    return SweepResult(points, asym, time.perf_counter() - t0, workers, key)


def _warm_of(prev: SweepPoint, pq: tuple[int, int], templates: TemplateSet, options: dict) -> dict:
    """What ``pq`` gets from its chain predecessor ``prev``: the predecessor padded with cancelling pairs
    (``num``/``den``: exactly the same controller, its effective structure grown by the pairs: the
    inherited candidate) and a warm start with all of ``pq``'s roots (``warm_num``/``warm_den``: roots a
    reduction removed come back near the top of the root search range, :func:`pad_to`)."""
    from .synthesis.discrete import templates_dt
    from .synthesis.settings import OPTIONS

    top = float(np.max(templates.omega))
    far = top * float((options.get("root_range") or OPTIONS["root_range"][0])[1]) * 0.99
    ez, ep = prev.effective_structure
    k = pq[1] - prev.poles
    dt = templates_dt(templates)
    ctrl = prev.controller
    if dt is not None:
        # a discrete controller is padded in its w' form (roots in nu units), then mapped back to z
        from .wplane import warp, z_to_w

        far = 0.99 * ControllerStructure(0, 1, dt=dt).root_range(top / 10, far / 0.99)[1]   # capped, in nu
        top = float(warp(top, dt))
        nw, dw = z_to_w(ctrl["num"], ctrl["den"], dt)
        ctrl = {"num": np.trim_zeros(nw[0], "f").tolist(), "den": np.trim_zeros(dw[0], "f").tolist()}
    exact = pad(ctrl, k, top)
    full = pad_to(ctrl, (ez, ep), pq, top, far)
    if dt is not None:
        from .wplane import w_to_z

        exact, full = ({"num": np.trim_zeros(a[0], "f").tolist(), "den": np.trim_zeros(b[0], "f").tolist(), "dt": dt}
                       for a, b in (w_to_z(c["num"], c["den"], dt) for c in (exact, full)))
    return {**exact, "warm_num": full["num"], "warm_den": full["den"], "hf_gain": prev.hf_gain,
            "crossover": prev.crossover, "worst_margin_db": prev.worst_margin_db, "prefilter": prev.prefilter,
            "warnings": prev.warnings, "effective": (ez + k, ep + k), "reduction": prev.reduction}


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
                warm, frm = _warm_of(prev, pq, templates, options), prev.label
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
