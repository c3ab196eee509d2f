"""Automatic loop shaping: fixed-order controller synthesis, verified.

:func:`synthesize` minimizes the cost of feedback (``hf_gain`` by default) of
a :class:`~qftopt.controllers.ControllerStructure` subject to every spec at
every template point, on the design frequencies and on a dense grid of each
spec's band, with closed-loop stability of every rational template plant
inside the solve. It

1. checks that the specs are feasible at every design frequency (exact
   bounds; an infeasible frequency is named);
2. runs a deterministic multistart (every real/complex split of the roots,
   poles and zeros log-spaced across the design band, the gain set by a line
   search; plus the warm start) with the backend on a growing active set of
   the constraint pool (cutting planes) until the whole pool is met;
3. verifies the best candidates with :func:`qftopt.verify` on a dense grid
   (and the denser plant set ``verification`` when given); a candidate that
   fails is refined by adding the violating frequencies to the pool and
   solving again;
4. returns the best *verified* controller, or raises :class:`SynthesisError`
   naming the specs and frequencies that bind.

Nothing unverified is ever reported as a success.
"""
from __future__ import annotations

import dataclasses
import enum
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..controllers import ControllerStructure
from ..exceptions import InfeasibleSpecError, InputError, SynthesisError
from ..problem import DesignProblem, build_pool
from ..specs import Spec
from ..templates import TemplateSet

__all__ = ["Status", "SynthesisResult", "synthesize", "BACKENDS"]

BACKENDS = ("ipopt",)


class Status(str, enum.Enum):
    """Outcome of a synthesis (values are the JSON strings)."""

    OPTIMAL = "optimal"                      #: solver converged, result verified
    OPTIMAL_INACCURATE = "optimal_inaccurate"  #: solver stopped at an acceptable point, result verified
    INFEASIBLE = "infeasible"                #: no feasible controller found (see ``binding``)
    MAX_ITER = "max_iter"                    #: iteration limits hit without a verified point
    VERIFICATION_FAILED = "verification_failed"  #: solutions found, none passed verification
    ERROR = "error"                          #: solver error


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """Result of :func:`synthesize` (in the spirit of ``scipy.optimize.OptimizeResult``).

    Attributes
    ----------
    success : bool
        ``True`` only if the controller passed :func:`qftopt.verify`.
    status : Status
    message : str
    controller : control.TransferFunction or None
        The best verified controller (on failure: the least-violating
        candidate, for inspection, or ``None``).
    structure : ControllerStructure
        The structure variant of ``controller`` (real/complex split).
    params : ndarray or None
    hf_gain, hf_gain_db : float
        ``k_hf = lim s^r G(s)`` and ``20 log10 k_hf``.
    relative_degree : int
    crossover : float
        First frequency where ``|L0|`` falls to 1 (rad/s, from the verification).
    objective : str
    objective_value : float
    verification : Verification or None
    backend : str
    timings : dict
        ``build_s`` (pool, bounds check, NLP construction), ``solve_s``
        (backend runs), ``verify_s``, ``total_s``.
    n_starts, n_solves, rounds, refinements : int
    binding : list of dict
        On infeasibility: ``{"spec", "omega", "margin_db"}`` of the worst
        violations of the least-violating candidate (or of the bounds check).
    candidates : list of dict
        Every start's outcome (objective, status, pool margin).
    """

    success: bool
    status: Status
    message: str
    controller: Any
    structure: ControllerStructure
    params: Any
    hf_gain: float
    hf_gain_db: float
    relative_degree: int
    crossover: float
    objective: str
    objective_value: float
    verification: Any
    backend: str
    timings: dict
    n_starts: int = 0
    n_solves: int = 0
    rounds: int = 0
    refinements: int = 0
    binding: list = field(default_factory=list)
    candidates: list = field(default_factory=list)

    def __bool__(self) -> bool:
        return self.success

    def __repr__(self) -> str:
        return (f"SynthesisResult(success={self.success}, status={self.status.value!r}, "
                f"structure={self.structure.label!r}, hf_gain_db={self.hf_gain_db:.2f}, "
                f"crossover={self.crossover:.4g}, total_s={self.timings.get('total_s', math.nan):.2f})")

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``qftopt design --json`` format)."""
        ctrl = None
        if self.controller is not None:
            G = self.controller
            ctrl = {"num": np.asarray(G.num[0][0], float).tolist(), "den": np.asarray(G.den[0][0], float).tolist(),
                    "zeros": [complex(z) for z in np.sort_complex(G.zeros())],
                    "poles": [complex(p) for p in np.sort_complex(G.poles())],
                    "gain": self.hf_gain}
        v = self.verification
        return {
            "status": self.status.value, "success": self.success, "message": self.message,
            "backend": self.backend, "objective": self.objective, "objective_value": self.objective_value,
            "structure": self.structure.to_dict(), "controller": ctrl, "hf_gain": self.hf_gain,
            "hf_gain_db": self.hf_gain_db, "relative_degree": self.relative_degree, "crossover": self.crossover,
            "prefilter": None,
            "verification": None if v is None else {
                "feasible": v.feasible, "stable": v.stable, "success": v.success,
                "worst_margin_db": v.worst_margin_db,
                "specs": [{"kind": c.kind, "worst_margin_db": c.worst_margin_db, "at_omega": c.at_omega}
                          for c in v.specs]},
            "timings": dict(self.timings), "n_starts": self.n_starts, "n_solves": self.n_solves,
            "rounds": self.rounds, "refinements": self.refinements, "binding": list(self.binding),
        }

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """Worst margins of the verification on the dense grid (see :func:`qftopt.plotting.plot_verification`)."""
        if self.verification is None:
            raise InputError("this result has no verification to plot")
        from ..plotting import plot_verification

        return plot_verification(self.verification, ax=ax, **kwargs)


# ----------------------------------------------------------------------------- helpers
def _binding_from_margins(problem: DesignProblem, x: np.ndarray, limit: int = 5) -> list[dict]:
    rows = []
    for spec, M in zip(problem.specs, problem.margins(x)):
        Mv = np.where(np.isnan(M), -np.inf, M)
        per_w = Mv.max(axis=1)
        for i in np.argsort(-per_w)[:limit]:
            if per_w[i] > 0:
                rows.append({"spec": spec.describe(), "kind": spec.kind, "omega": float(problem.pool.omega[i]),
                             "margin_db": float(per_w[i])})
    rows.sort(key=lambda r: -r["margin_db"])
    return rows[:limit]


def _describe_binding(rows: list[dict]) -> str:
    if not rows:
        return ""
    return "; ".join(f"{r['kind']} violated by {r['margin_db']:.3g} dB at omega = {r['omega']:.4g} rad/s"
                     for r in rows[:3])


def _verification_failures(v: Any, near_db: float = 0.05) -> np.ndarray:
    """Frequencies of the dense grid where the verification found a violation, and, for the
    specs that failed, where they are within ``near_db`` of active (the re-solve would move
    the violation into the neighbouring gap of the pool otherwise)."""
    out = []
    for c in v.specs:
        if c.omega is None or c.margin_db is None or not np.size(c.omega):
            continue
        m = np.asarray(c.margin_db, float)
        failed = np.isfinite(c.worst_margin_db) and c.worst_margin_db > v.tol_db
        bad = np.flatnonzero(m > (-near_db if failed else v.tol_db))
        if bad.size:
            # the worst point and a few around each violated stretch
            out.extend(np.asarray(c.omega)[bad].tolist())
        if np.isfinite(c.worst_margin_db) and c.worst_margin_db > v.tol_db:
            out.append(float(c.at_omega))
    return np.unique(np.array(out, dtype=float))


class _VerificationFamily:
    """The verification plant set, for picking the plants to add on a failure."""

    def __init__(self, obj: Any, templates: TemplateSet, verify_kw: dict):
        from ..plant import UncertainPlant

        self.obj = obj
        self.samples = None
        if isinstance(obj, UncertainPlant):
            from ..verify import _sampling_options

            o = _sampling_options(obj, verify_kw.get("plants", "dense"))
            method = o.pop("method")
            self.samples = obj.sample(method, **o)
        self.is_design_set = obj is templates
        self.added: set[int] = set()

    def response(self, omega: np.ndarray) -> np.ndarray:
        if self.samples is not None:
            return self.obj.frequency_response(omega, self.samples, check_finite=False)
        return self.obj.response(omega)

    def offending(self, v: Any, specs: Sequence[Spec], G: Any) -> np.ndarray:
        """Plants of the verification set that bind where it failed: the unstable ones and,
        at each failing spec's worst frequency, the worst plant and the extremes of |T|."""
        if self.is_design_set:
            return np.zeros(0, dtype=int)
        idx = set(int(k) for k in v.unstable_plants)
        for spec, c in zip(specs, v.specs):
            if not (np.isfinite(c.worst_margin_db) and c.worst_margin_db > v.tol_db):
                continue
            idx.add(int(c.at_plant))
            w = np.array([float(c.at_omega)])
            P = self.response(w)
            Gw = complex(np.asarray(G(1j * w[0])))
            L = Gw * P
            with np.errstate(all="ignore"):
                T = np.abs(L / (1 + L)).ravel()
                idx.update((int(np.nanargmax(T)), int(np.nanargmin(T))))
                idx.add(int(np.nanargmax(spec.margin_db(w, L, P, Gw * np.ones_like(P)).ravel())))
        return np.array(sorted(idx), dtype=int)

    def merge(self, templates: TemplateSet, plants: np.ndarray) -> TemplateSet | None:
        """``templates`` with the given verification plants added (None if nothing new)."""
        if self.samples is not None and templates.plant is not None and templates.samples is not None:
            have = templates.samples.as_dicts()
            new = [d for d in (self.samples.as_dicts()[i] for i in plants) if d not in have]
            if not new:
                return None
            out = TemplateSet.from_plant(templates.plant, templates.omega, sampling="list", points=have + new)
            return out
        if isinstance(self.obj, TemplateSet):
            new = [int(k) for k in plants if int(k) not in self.added]
            if not new:
                return None
            self.added.update(new)
            return templates.with_plants_of(self.obj, new)
        return None


def _cutting_planes(prob: DesignProblem, starts: list, active: Any, stab: np.ndarray,
                    make_model: Callable, max_rounds: int, pool_tol: float, timings: dict) -> tuple[list, int, int]:
    """Solve from every start on the active set; add the violated pool points and the plants whose
    closed loop is unstable; repeat from the solutions until nothing is added.

    Starts that fail are not retried on the larger set. Returns every final
    outcome (failed ones from earlier rounds first), the number of rounds and
    of solves.
    """
    current, final, n_solves, rnd = list(starts), [], 0, 0
    while current and rnd < max_rounds:
        rnd += 1
        t0 = time.perf_counter()
        model = make_model(prob, active, current[0], stab)
        timings["build_s"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        outs = [_solve(model, x0) for x0 in current]
        timings["solve_s"] += time.perf_counter() - t0
        n_solves += len(outs)
        t0 = time.perf_counter()
        kept = [o for o in outs if o.status.startswith("optimal")]
        grow, new_stab = None, set(stab.tolist())
        for o in kept:
            add, worst = prob.violations(o.x, tol_db=pool_tol)
            if worst > pool_tol:
                grow = add if grow is None else grow.union(add)
            if prob.groups:
                new_stab.update(np.flatnonzero(prob.closed_loop_max_real(o.x) >= -prob.stability_margin).tolist())
        timings["build_s"] += time.perf_counter() - t0
        new_active = active if grow is None else active.union(grow)
        if not kept or (new_active.count() == active.count() and len(new_stab) == stab.size):
            final.extend(outs)
            break
        final.extend(o for o in outs if not o.status.startswith("optimal"))
        active, stab = new_active, np.array(sorted(new_stab), dtype=int)
        current = [o.x for o in kept]
        if rnd == max_rounds:
            final.extend(kept)
    return final, rnd, n_solves


def _solve(model: Any, x0: np.ndarray) -> Any:
    """Hard-constrained IPOPT run; if it does not converge, the elastic two-phase run."""
    o = model.solve(x0, elastic=False)
    if o.status.startswith("optimal"):
        return o
    o2 = model.solve(x0, elastic=True)
    return dataclasses.replace(o2, iterations=o.iterations + o2.iterations, time_s=o.time_s + o2.time_s)


def _scored_starts(problem: DesignProblem) -> list[tuple]:
    """Deterministic candidate starts: root placements (split position x spread)
    across the design band, each with its best stabilizing gain, as
    ``(unstable, score, x)`` sorted best first (stable, least design-frequency
    violation)."""
    lo, hi = problem.omega_band
    lo, hi = lo / 3.0, hi * 3.0
    st = problem.structure
    if st.zeros + st.poles == 0:
        x, score, stable = problem.gain_for_start(st.spread_start(lo, hi))
        return [(not stable, score, x)]
    scored = []
    for pos in np.linspace(0.2, 0.8, 4):
        for width in (0.3, 1.0):
            x, score, stable = problem.gain_for_start(st.spread_start(lo, hi, float(pos), width=width))
            scored.append((not stable, score, x))
    scored.sort(key=lambda t: t[:2])
    picked: list = []
    for item in scored:
        if all(np.max(np.abs(item[2] - y[2])) > 0.3 for y in picked):
            picked.append(item)
    return picked


def _default_starts(problem: DesignProblem, n: int) -> list[np.ndarray]:
    """The ``n`` best deterministic starts of one structure variant."""
    return [x for _, _, x in _scored_starts(problem)[:n]]


def _result(*, success: bool, status: Status, message: str, structure: ControllerStructure, x: Any,
            verification: Any, objective: str, objective_value: float, timings: dict, **kw: Any) -> SynthesisResult:
    if x is None:
        G, k, r = None, math.nan, structure.relative_degree
    else:
        G, k, r = structure.to_tf(x), structure.hf_gain(x), structure.relative_degree
    wc = math.nan
    if verification is not None and verification.nominal_margins is not None:
        wc = float(verification.nominal_margins.crossover)
    return SynthesisResult(success=success, status=status, message=message, controller=G, structure=structure,
                           params=None if x is None else np.asarray(x, float), hf_gain=k,
                           hf_gain_db=20 * math.log10(k) if k and k > 0 else math.nan, relative_degree=r,
                           crossover=wc, objective=objective, objective_value=objective_value,
                           verification=verification, timings=timings, **kw)


# ----------------------------------------------------------------------------- synthesize
def synthesize(templates: TemplateSet, specs: Sequence[Spec], structure: ControllerStructure, *,
               backend: str = "ipopt", objective: str = "hf_gain", seed: int = 0, options: dict | None = None,
               warm_start: Any = None, verification: Any = None, raise_on_failure: bool = True,
               progress: Callable[[str], None] | None = None) -> SynthesisResult:
    """Find the controller of a given structure with the least cost of feedback that meets every spec.

    Parameters
    ----------
    templates : TemplateSet
        Plant templates at the design frequencies (with a plant, rational
        models or a response function the dense grid is used too).
    specs : sequence of Spec
    structure : ControllerStructure
        With ``complex_pairs=True`` every real/complex split of the roots is
        searched (``structure.variants()``).
    backend : {"ipopt"}
    objective : {"hf_gain", "crossover", "noise"}
        ``hf_gain``: ``ln k_hf`` (the cost of feedback); ``crossover``:
        ``ln w_c`` with ``|L0(j w_c)| = 1``; ``noise``: peak ``|G/(1+L0)|``.
    seed : int
        Kept for API symmetry: the multistart is deterministic.
    options : dict, optional
        ``n_starts`` (best deterministic starts per structure variant,
        default 3; the warm start comes on top), ``presolve`` (True: every
        start is first pre-solved by dense SQP on the worst-plant rows, see
        :mod:`qftopt.synthesis.presolve`, and IPOPT polishes the best
        ``polish`` (1) feasible points of each variant; when no start
        pre-solves to a feasible point, or with False, IPOPT runs from the
        raw starts), ``max_rounds``
        (cutting-plane rounds, 8), ``max_refinements`` (3), ``per_decade``
        (dense pool grid, 40), ``backoff_db`` (0.01), ``explore_pairs`` (True),
        ``stability`` (True), ``verify_candidates`` (3), ``root_range``
        ((0.01, 10): root magnitudes within [0.01 min(omega), 10 max(omega)]),
        ``ipopt`` (dict of IPOPT options), ``verify`` (dict of
        :func:`qftopt.verify` keywords).
    warm_start : control.TransferFunction, optional
        An initial controller (e.g. a hand design).
    verification : TemplateSet or UncertainPlant, optional
        A denser plant set for the final verification (default: the plant of
        ``templates`` sampled densely when it has one, else ``templates``).
    raise_on_failure : bool
        Raise :class:`SynthesisError` (carrying the result) on failure.
    progress : callable, optional
        Called with one-line progress messages.

    Returns
    -------
    SynthesisResult

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    >>> specs = [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])]
    >>> res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1))
    >>> res.success, res.verification.stable, bool(res.verification.worst_margin_db <= 0)
    (True, True, True)
    """
    t_start = time.perf_counter()
    opts = dict(options or {})
    say = progress or (lambda msg: None)
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if not isinstance(templates, TemplateSet):
        raise InputError("synthesize needs a TemplateSet (qft.TemplateSet.from_plant / from_frd)")
    if not isinstance(structure, ControllerStructure):
        raise InputError("structure must be a qft.ControllerStructure")
    known = {"n_starts", "presolve", "polish", "max_rounds", "max_refinements", "per_decade", "backoff_db", "explore_pairs",
             "stability", "verify_candidates", "ipopt", "verify", "pool_tol_db", "root_range"}
    unknown = set(opts) - known
    if unknown:
        raise InputError(f"unknown synthesis option(s) {sorted(unknown)}; known: {sorted(known)}")
    n_starts = int(opts.get("n_starts", 3))
    use_presolve = bool(opts.get("presolve", True))
    n_polish = int(opts.get("polish", 1))
    max_rounds = int(opts.get("max_rounds", 8))
    max_ref = int(opts.get("max_refinements", 3))
    backoff = float(opts.get("backoff_db", 1e-2))
    pool_tol = float(opts.get("pool_tol_db", 1e-6))
    n_verify = int(opts.get("verify_candidates", 3))
    root_range = tuple(float(v) for v in opts.get("root_range", (1e-2, 10.0)))
    verify_kw = dict(opts.get("verify", {}))
    specs = list(specs)
    timings = {"build_s": 0.0, "solve_s": 0.0, "verify_s": 0.0}

    # 1. exact feasibility of the specs at each design frequency
    t0 = time.perf_counter()
    from ..bounds import compute_bounds

    try:
        compute_bounds(templates, specs)
    except InfeasibleSpecError as exc:
        res = _result(success=False, status=Status.INFEASIBLE, message=f"no controller can meet the specs: {exc}",
                      structure=structure, x=None, verification=None, objective=objective,
                      objective_value=math.nan, timings={**timings, "total_s": time.perf_counter() - t_start},
                      backend=backend,
                      binding=[{"spec": ", ".join(exc.specs), "kind": ", ".join(exc.specs),
                                "omega": exc.omega, "margin_db": math.inf}])
        if raise_on_failure:
            raise SynthesisError(res.message, res) from None
        return res
    pool = build_pool(templates, specs, per_decade=float(opts.get("per_decade", 20.0)))
    variants = structure.variants() if opts.get("explore_pairs", True) and structure.complex_pairs else [structure]
    problems = [DesignProblem(templates, specs, v, objective, pool=pool, stability=bool(opts.get("stability", True)))
                for v in variants]
    timings["build_s"] += time.perf_counter() - t0

    from .ipopt import IpoptModel

    # 2. multistart with cutting planes
    outcomes: list[tuple[DesignProblem, Any, float]] = []
    n_solves = rounds_total = 0
    n_start_total = 0
    def make_model(prob: DesignProblem, active: Any, x_ref: np.ndarray, stab: np.ndarray,
                   mapped: bool = False) -> Any:
        return IpoptModel(prob, active, x_ref, backoff_db=backoff, options=opts.get("ipopt"),
                          stability_plants=stab, root_range=root_range, mapped=mapped)

    def make_mapped(prob: DesignProblem, active: Any, x_ref: np.ndarray, stab: np.ndarray) -> Any:
        # short runs from pre-solved or verified-failing points: the MX graph builds 2-3x faster
        return make_model(prob, active, x_ref, stab, mapped=True)

    # the n_starts best starts of every structure variant (stable ones first), plus the warm start
    t0 = time.perf_counter()
    per_problem: list[list[np.ndarray]] = [_default_starts(prob, n_starts) for prob in problems]
    warm: list = [None] * len(problems)
    if warm_start is not None:
        for i, prob in enumerate(problems):
            try:
                warm[i] = prob.structure.from_tf(warm_start)
                per_problem[i].insert(0, warm[i])
            except InputError:
                pass
    timings["build_s"] += time.perf_counter() - t0
    from .ipopt import SolveOutcome
    from .presolve import presolve

    band = problems[0].omega_band

    def root_bounds(prob: DesignProblem) -> tuple[np.ndarray, np.ndarray]:
        # the same parameter bounds as the IPOPT model (root magnitudes within root_range x band)
        return prob.structure.bounds(band[0] * root_range[0], band[1] * root_range[1])

    def run_ipopt(prob: DesignProblem, starts: list, near: bool) -> None:
        """Cutting-plane IPOPT runs from ``starts``; the first active set holds the nominal and the worst
        plants at every start and, with ``near``, every point within 0.05 dB of active (pre-solved
        starts sit on their constraints)."""
        nonlocal n_solves, rounds_total
        t0 = time.perf_counter()
        active = prob.initial_active(starts[0])
        for x0 in starts[1:]:
            active = active.union(prob.initial_active(x0))
        stab = prob.initial_stability_plants()
        if near:
            for x0 in starts:
                active = active.union(prob.violations(x0)[0])
        if near and prob.groups:
            # from a stable pre-solved point: the nominal and the plants nearest to instability (the
            # cutting-plane loop adds any plant whose closed loop the solve makes unstable)
            stab = np.unique(np.concatenate([prob.nearly_unstable_plants(x0) for x0 in starts]))
        timings["build_s"] += time.perf_counter() - t0
        final, rnd, ns = _cutting_planes(prob, starts, active, stab, make_mapped if near else make_model,
                                         max_rounds, pool_tol, timings)
        n_solves += ns
        rounds_total += rnd
        outcomes.extend((prob, o, prob.worst_margin(o.x)) for o in final)
        best_obj = min((o.objective for o in final if o.status.startswith("optimal")), default=math.nan)
        say(f"  {prob.structure.label} ({prob.structure.zero_pairs} zero / {prob.structure.pole_pairs} pole pairs):"
            f" IPOPT from {len(starts)} point(s), {rnd} rounds, best objective {best_obj:.5g}")

    # 2a. pre-solve every start (dense SQP on the worst-plant rows); IPOPT polishes the best ones
    n_pre_feasible = 0
    if use_presolve:
        pre_all: list = []
        for prob, starts, xw in zip(problems, per_problem, warm):
            n_start_total += len(starts)
            if xw is not None and prob.worst_margin(xw) <= pool_tol and \
                    (not prob.groups or prob.closed_loop_poles_max_real(xw) < -prob.stability_margin):
                # a warm start that already meets the pool is a candidate as it is (the result is
                # never worse than it) and a point to polish
                o = SolveOutcome(xw, prob.objective_value(xw), "optimal_inaccurate", "warm start", 0, 0.0)
                outcomes.append((prob, o, prob.worst_margin(xw)))
                pre_all.append((prob, o))
            lo, hi = root_bounds(prob)
            t0 = time.perf_counter()
            # stability rows for the plants nearest to instability at each start; the pre-solve
            # adds any plant whose closed loop it makes unstable
            pres = [presolve(prob, x0, prob.nearly_unstable_plants(x0), lo, hi, backoff_db=backoff) for x0 in starts]
            timings["solve_s"] += time.perf_counter() - t0
            feas = sorted((p for p in pres if p.feasible), key=lambda p: prob.objective_value(p.x))
            picked: list = []
            for p in feas:
                if all(np.max(np.abs(p.x - q.x)) > 1e-3 for q in picked):
                    picked.append(p)
            for p in picked:
                o = SolveOutcome(p.x, prob.objective_value(p.x), "optimal_inaccurate",
                                 f"presolve (SLSQP): {p.message}", p.iterations, p.time_s)
                outcomes.append((prob, o, p.worst_margin))
                pre_all.append((prob, o))
            say(f"  {prob.structure.label} ({prob.structure.zero_pairs} zero / {prob.structure.pole_pairs} pole "
                f"pairs): pre-solve {len(feas)}/{len(pres)} feasible"
                + (f", best objective {prob.objective_value(picked[0].x):.5g}" if picked else ""))
        n_pre_feasible = len(pre_all)
        # IPOPT on the exact per-plant formulation from the best pre-solved points (any variant)
        pre_all.sort(key=lambda it: it[1].objective)
        for prob, o in pre_all[:n_polish]:
            run_ipopt(prob, [o.x], near=True)
    # 2b. no pre-solved point anywhere: IPOPT multistart from the raw starts (slower, more robust)
    if n_pre_feasible == 0:
        if use_presolve:
            say("  no pre-solved start meets the pool: IPOPT multistart from the raw starts")
        for prob, starts in zip(problems, per_problem):
            if not use_presolve:
                n_start_total += len(starts)
            if starts:
                run_ipopt(prob, starts, near=False)

    # 3. candidates in order of objective, verified; refinement on failure
    def feasible(item: tuple) -> bool:
        prob, o, worst = item
        return o.status.startswith("optimal") and worst <= pool_tol and \
            (not prob.groups or prob.closed_loop_poles_max_real(o.x) < 0)

    cands = sorted((it for it in outcomes if feasible(it)), key=lambda it: it[1].objective)
    # distinct candidates only
    uniq: list = []
    for it in cands:
        same = [i for i, u in enumerate(uniq) if abs(it[1].objective - u[1].objective) <= 1e-6]
        if not same:
            uniq.append(it)
        elif it[1].status == "optimal" and uniq[same[0]][1].status != "optimal":
            uniq[same[0]] = it  # the same cost, certified by IPOPT's KKT conditions
    from ..verify import verify

    if verification is None and templates.plant is not None:
        verification_obj: Any = templates.plant
        verify_kw.setdefault("plants", "dense")
    else:
        verification_obj = templates if verification is None else verification
    refinements = 0
    best_fail = None
    summary = [{"structure": p.structure.label, "zero_pairs": p.structure.zero_pairs,
                "pole_pairs": p.structure.pole_pairs, "status": o.status, "ipopt_status": o.ipopt_status, "time_s": o.time_s,
                "objective": o.objective, "pool_worst_margin_db": w, "iterations": o.iterations}
               for p, o, w in outcomes]
    fam = _VerificationFamily(verification_obj, templates, verify_kw)
    for prob, o, _ in uniq[:n_verify]:
        x = o.x
        cur_templates = templates
        for attempt in range(max_ref + 1):
            t0 = time.perf_counter()
            G = prob.structure.to_tf(x)
            v = verify(verification_obj, specs, G, design_omega=templates.omega, **verify_kw)
            timings["verify_s"] += time.perf_counter() - t0
            if v.success:
                timings["total_s"] = time.perf_counter() - t_start
                st = Status.OPTIMAL if o.status == "optimal" else Status.OPTIMAL_INACCURATE
                say(f"  verified: k_hf = {prob.structure.hf_gain(x):.4g}, worst margin {v.worst_margin_db:.3g} dB")
                where = ("" if not fam.is_design_set else
                         " (on the design plants: the templates have no plant to sample densely and no "
                         "verification= set was given)")
                return _result(success=True, status=st, message=f"verified: {v.message}{where}", structure=prob.structure,
                               x=x, verification=v, objective=objective,
                               objective_value=float(prob.objective_value(x)), timings=timings, backend=backend,
                               n_starts=n_start_total, n_solves=n_solves, rounds=rounds_total,
                               refinements=refinements, candidates=summary)
            if best_fail is None or v.worst_margin_db < best_fail[2].worst_margin_db:
                best_fail = (prob, x, v)
            if attempt == max_ref:
                break
            t0 = time.perf_counter()
            extra = _verification_failures(v)
            new_plants = fam.offending(v, specs, G)
            merged = fam.merge(cur_templates, new_plants) if new_plants.size else None
            if extra.size == 0 and merged is None:
                break
            refinements += 1
            say(f"  refinement {refinements}: {v.message} -> adding {extra.size} frequencies and "
                f"{0 if merged is None else merged.n_plants - cur_templates.n_plants} plants")
            if merged is not None:
                cur_templates = merged
            # the failure lies between pool frequencies: the refined pool is twice as dense (an
            # optimizer re-solved on the old grid plus the failing points moves into the next gap)
            pool2 = build_pool(cur_templates, specs, per_decade=float(opts.get("per_decade", 20.0)) * 2 ** refinements,
                               extra_omega=np.union1d(prob.pool.omega, extra))
            prob = DesignProblem(cur_templates, specs, prob.structure, objective, pool=pool2,
                                 stability=prob.stability)
            timings["build_s"] += time.perf_counter() - t0
            if use_presolve and objective == "hf_gain":
                # the candidate is near the refined problem's optimum: the pre-solve (same objective)
                # restores feasibility on the refined pool; IPOPT only if it cannot
                t0 = time.perf_counter()
                lo, hi = root_bounds(prob)
                pre = presolve(prob, x, prob.nearly_unstable_plants(x), lo, hi, backoff_db=backoff)
                timings["solve_s"] += time.perf_counter() - t0
                n_solves += 1
                if pre.feasible:
                    x = pre.x
                    o = dataclasses.replace(o, status="optimal_inaccurate")
                    continue
            t0 = time.perf_counter()
            active = prob.initial_active(x)
            add, _ = prob.violations(x, tol_db=pool_tol)
            active = active.union(add)
            stab = prob.nearly_unstable_plants(x) if prob.groups else prob.initial_stability_plants()
            timings["build_s"] += time.perf_counter() - t0
            final, rnd, ns = _cutting_planes(prob, [x], active, stab, make_mapped, max_rounds, pool_tol, timings)
            n_solves += ns
            rounds_total += rnd
            if final and final[-1].status.startswith("optimal"):
                x = final[-1].x

    # 4. failure
    timings["total_s"] = time.perf_counter() - t_start
    if best_fail is not None:
        prob, x, v = best_fail
        res = _result(success=False, status=Status.VERIFICATION_FAILED,
                      message=f"no candidate passed verification: {v.message}", structure=prob.structure, x=x,
                      verification=v, objective=objective, objective_value=float(prob.objective_value(x)),
                      timings=timings, backend=backend, n_starts=n_start_total, n_solves=n_solves,
                      rounds=rounds_total, refinements=refinements, candidates=summary)
    else:
        # least-violating outcome names what binds
        ranked = sorted(outcomes, key=lambda it: it[2]) if outcomes else []
        if ranked:
            prob, o, worst = ranked[0]
            binding = _binding_from_margins(prob, o.x)
            unstable = prob.groups and prob.closed_loop_poles_max_real(o.x) >= 0
            why = _describe_binding(binding) or ("closed-loop stability of the template plants"
                                                 if unstable else "the solver did not converge")
            statuses = {it[1].status for it in outcomes}
            status = Status.INFEASIBLE if ("infeasible" in statuses or binding) else (
                Status.MAX_ITER if "max_iter" in statuses else Status.ERROR)
            res = _result(success=False, status=status,
                          message=f"no feasible {structure.label} controller found: {why}",
                          structure=prob.structure, x=o.x, verification=None, objective=objective,
                          objective_value=float(o.objective), timings=timings, backend=backend,
                          n_starts=n_start_total, n_solves=n_solves, rounds=rounds_total, binding=binding,
                          candidates=summary)
        else:
            res = _result(success=False, status=Status.ERROR, message="no solver run completed",
                          structure=structure, x=None, verification=None, objective=objective,
                          objective_value=math.nan, timings=timings, backend=backend)
    if raise_on_failure:
        raise SynthesisError(res.message, res)
    return res
