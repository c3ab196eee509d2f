"""Step 3 of the synthesis: the solves from the starts.

* **Pre-solve + polish** (``presolve=True``, the default): every start is
  moved by the SLSQP pre-solve (:mod:`qftopt.synthesis.presolve`); the points
  that meet the whole pool (and a warm start that already does) are
  candidates, and IPOPT polishes the ``polish`` best of them (over all
  variants) with the requested objective.
* **IPOPT multistart** (the fallback when no start pre-solves to a feasible
  point, or with ``presolve=False``): cutting-plane IPOPT from the raw starts
  of every variant.

Both return :class:`~qftopt.synthesis.candidates.Candidate` objects, in the
order they were found.
"""
from __future__ import annotations

import numpy as np

from .candidates import Candidate
from .context import RunContext, variant_label
from .cutting_planes import run_ipopt
from .ipopt import SolveOutcome
from .presolve import presolve
from .starts import VariantStarts

__all__ = ["multistart", "presolve_starts", "polish", "rescue", "ipopt_multistart"]


def multistart(ctx: RunContext, variants: list[VariantStarts]) -> list[Candidate]:
    """Every solver outcome from the starts of every variant."""
    outcomes: list[Candidate] = []
    if ctx.settings.presolve:
        least: list[Candidate] = []
        pre = presolve_starts(ctx, variants, outcomes, least)
        if pre:
            polish(ctx, pre, outcomes)
            rescue(ctx, least, outcomes)
            return outcomes
        if not ctx.settings.fallback:
            # the pre-solve (a phase-1 solve from every start) is the answer: its least violation names
            # what binds (seconds, where the IPOPT multistart from the raw starts takes tens)
            ctx.say("no pre-solved start meets the pool: reported as infeasible (fallback=False)")
            outcomes.extend(least)
            return outcomes
        if ctx.time_limit_hit is None:
            ctx.say("no pre-solved start meets the pool: IPOPT multistart from the raw starts")
    ipopt_multistart(ctx, variants, outcomes)
    return outcomes


def presolve_starts(ctx: RunContext, variants: list[VariantStarts], outcomes: list[Candidate],
                    least: list[Candidate] | None = None) -> list[Candidate]:
    """Pre-solve every start; add the distinct feasible points (and a warm start that meets the pool
    as it is: the result is never worse than it) to ``outcomes``; return them (to polish). The least
    violating point of each variant with none feasible (stable ones first) goes to ``least``
    (status ``infeasible``)."""
    s = ctx.settings
    found: list[Candidate] = []
    for vs in variants:
        prob, label = vs.problem, variant_label(vs.problem.structure)
        if ctx.out_of_time(f"the pre-solve of {label}"):
            break
        ctx.n_starts += len(vs.points)
        xw = vs.warm
        if xw is not None and prob.worst_margin(xw) <= s.pool_tol_db and \
                (not prob.groups or prob.closed_loop_poles_max_real(xw) < -prob.stability_margin):
            o = SolveOutcome(xw, prob.objective_value(xw), "optimal_inaccurate", "warm start", 0, 0.0)
            c = Candidate.of(prob, o)
            outcomes.append(c)
            found.append(c)
            ctx.note_objective(o.objective)
        lo, hi = s.root_bounds(prob)
        pres = []
        with ctx.timed("solve_s"):
            for i, x0 in enumerate(vs.points):
                if i and ctx.out_of_time(f"the pre-solve of start {i + 1}/{len(vs.points)} of {label}"):
                    break
                ctx.doing(f"{label}: pre-solve of start {i + 1}/{len(vs.points)}")
                # stability rows for the plants nearest to instability at the start; the pre-solve
                # adds any plant whose closed loop it makes unstable
                pres.append(presolve(prob, x0, prob.nearly_unstable_plants(x0), lo, hi, backoff_db=s.backoff_db,
                                     deadline=ctx.deadline))
        feas = sorted((p for p in pres if p.feasible), key=lambda p: prob.objective_value(p.x))
        if least is not None and not feas and pres:
            # the least violating point, a stable one first (the message then names the binding spec)
            p = min(pres, key=lambda p: (not p.stable, p.worst_margin))
            least.append(Candidate(prob, SolveOutcome(p.x, prob.objective_value(p.x), "infeasible",
                                                      f"presolve (SLSQP): {p.message}", p.iterations, p.time_s),
                                   float(p.worst_margin)))
        picked: list = []
        for p in feas:
            if all(np.max(np.abs(p.x - q.x)) > 1e-3 for q in picked):
                picked.append(p)
        for p in picked:
            o = SolveOutcome(p.x, prob.objective_value(p.x), "optimal_inaccurate",
                             f"presolve (SLSQP): {p.message}", p.iterations, p.time_s)
            c = Candidate(prob, o, float(p.worst_margin))
            outcomes.append(c)
            found.append(c)
            ctx.note_objective(o.objective)
        ctx.say(f"{label}: pre-solve {len(feas)}/{len(pres)} feasible"
                + (f", best objective {prob.objective_value(picked[0].x):.5g}" if picked else ""))
    return found


def polish(ctx: RunContext, found: list[Candidate], outcomes: list[Candidate]) -> None:
    """IPOPT (exact per-plant formulation, the requested objective) from the ``polish`` best
    pre-solved points of any variant."""
    for c in sorted(found, key=lambda c: c.outcome.objective)[:ctx.settings.polish]:
        if ctx.out_of_time(f"the IPOPT polish of {variant_label(c.problem.structure)}"):
            return
        final = run_ipopt(ctx, c.problem, [c.outcome.x], near=True, what="IPOPT polish")
        ctx.n_polished += 1
        outcomes.extend(Candidate.of(c.problem, o) for o in final)


def rescue(ctx: RunContext, least: list[Candidate], outcomes: list[Candidate]) -> None:
    """Cutting-plane IPOPT from the least-violating pre-solved point of the ``rescue`` variants nearest
    to feasible among those whose pre-solve found nothing: the SLSQP pre-solve can miss a variant's
    feasible region that IPOPT reaches (Example 2 1/2: the complex-pole variant, 1.35 dB lower, before
    the global phase existed). Its budget is deterministic: ``max_rounds`` cutting-plane rounds of at
    most the IPOPT ``max_iter`` iterations each (no wall-clock budget: the same inputs give the same
    design on every machine; only an explicit ``time_limit`` stops it earlier)."""
    for c in sorted(least, key=lambda c: c.pool_margin)[:ctx.settings.rescue]:
        if ctx.out_of_time(f"the IPOPT rescue of {variant_label(c.problem.structure)}"):
            return
        final = run_ipopt(ctx, c.problem, [c.outcome.x], near=False, what="IPOPT rescue")
        outcomes.extend(Candidate.of(c.problem, o) for o in final)


def ipopt_multistart(ctx: RunContext, variants: list[VariantStarts], outcomes: list[Candidate]) -> None:
    """Cutting-plane IPOPT from the raw starts of every variant (slower, more robust): the warm start,
    the deterministic starts and the global phase's best one (not all of its starts: each raw-start
    IPOPT run costs seconds where a pre-solve costs tenths)."""
    for vs in variants:
        points = vs.local_then_global(1)
        if not ctx.settings.presolve:
            ctx.n_starts += len(points)
        if not points:
            continue
        if ctx.out_of_time(f"the IPOPT multistart of {variant_label(vs.problem.structure)}"):
            return
        final = run_ipopt(ctx, vs.problem, points, near=False, what="IPOPT multistart")
        outcomes.extend(Candidate.of(vs.problem, o) for o in final)
