"""IPOPT on a growing active set of the constraint pool (cutting planes).

IPOPT sees a subset of the pool; after every solve the whole pool is checked
with numpy, the violated or nearly active points join the active set and the
plants whose closed loop is unstable join the stability set, and IPOPT
re-solves from the solutions until nothing is added (at most ``max_rounds``
rounds). Used by the multistart (from raw or pre-solved starts) and by the
refinement after a failed verification.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..problem import ActiveSet, DesignProblem
from .context import RunContext, variant_label
from .ipopt import IpoptModel, SolveOutcome

__all__ = ["make_model", "solve_from", "initial_sets", "cutting_planes", "run_ipopt"]


def make_model(ctx: RunContext, prob: DesignProblem, active: ActiveSet, x_ref: np.ndarray, stab: np.ndarray, *,
               mapped: bool) -> IpoptModel:
    """The IPOPT model of ``prob`` on ``active`` (``mapped``: the MX graph of mapped functions, faster to
    build, for short runs from pre-solved or verified-failing points; else the SX graph), with the call's
    deadline only when the user set ``time_limit`` (budgets are otherwise IPOPT iterations and
    cutting-plane rounds: the same inputs give the same result on every machine) and, when progress is
    reported, a heartbeat at every IPOPT iteration."""
    s = ctx.settings
    return IpoptModel(prob, active, x_ref, backoff_db=s.backoff_db, options=s.ipopt, stability_plants=stab,
                      root_range=s.root_range, mapped=mapped, deadline=ctx.deadline,
                      on_iteration=ctx.ipopt_iteration if ctx.progress is not None else None)


def solve_from(ctx: RunContext, model: IpoptModel, x0: np.ndarray) -> SolveOutcome:
    """Hard-constrained IPOPT run; if it does not converge (and time is left), the elastic two-phase run."""
    o = model.solve(x0, elastic=False)
    if o.status.startswith("optimal") or ctx.out_of_time("the elastic IPOPT run"):
        return o
    o2 = model.solve(x0, elastic=True)
    return dataclasses.replace(o2, iterations=o.iterations + o2.iterations, time_s=o.time_s + o2.time_s)


def initial_sets(prob: DesignProblem, starts: list, *, near: bool) -> tuple[ActiveSet, np.ndarray]:
    """First active set and stability plants: the nominal and the worst plants at every start and, with
    ``near`` (pre-solved starts sit on their constraints), every point within 0.05 dB of active; the
    stability set then holds the nominal and the plants nearest to instability (the cutting-plane loop
    adds any plant whose closed loop a solve makes unstable)."""
    active = prob.initial_active(starts[0])
    for x0 in starts[1:]:
        active = active.union(prob.initial_active(x0))
    stab = prob.initial_stability_plants()
    if near:
        for x0 in starts:
            active = active.union(prob.violations(x0)[0])
    if near and prob.groups:
        stab = np.unique(np.concatenate([prob.nearly_unstable_plants(x0) for x0 in starts]))
    return active, stab


def cutting_planes(ctx: RunContext, prob: DesignProblem, starts: list, active: ActiveSet, stab: np.ndarray, *,
                   mapped: bool, what: str = "IPOPT") -> list[SolveOutcome]:
    """Solve from every start on the active set; add the violated pool points and the plants whose
    closed loop is unstable; repeat from the solutions until nothing is added.

    Starts that fail are not retried on the larger set. Returns every final
    outcome (failed ones from earlier rounds first). Stops early (keeping the
    last round's solutions) when the time limit is reached (only with an explicit
    ``time_limit``); ``what`` names the run in progress messages.
    """
    s = ctx.settings
    label = f"{what}, {variant_label(prob.structure)}"
    current, final, pending, rnd = list(starts), [], [], 0
    while current and rnd < s.max_rounds:
        if ctx.out_of_time(f"round {rnd + 1} of {label}"):
            break
        rnd += 1
        with ctx.timed("build_s"):
            model = make_model(ctx, prob, active, current[0], stab, mapped=mapped)
        outs = []
        with ctx.timed("solve_s"):
            for i, x0 in enumerate(current):
                if i and ctx.out_of_time(f"point {i + 1} of round {rnd} of {label}"):
                    break
                ctx.doing(f"{label}: round {rnd}, point {i + 1}/{len(current)} ({model.n_constraints} rows)")
                outs.append(solve_from(ctx, model, x0))
        ctx.n_solves += len(outs)
        pending = []
        with ctx.timed("build_s"):
            kept = [o for o in outs if o.status.startswith("optimal")]
            grow, new_stab = None, set(stab.tolist())
            for o in kept:
                add, worst = prob.violations(o.x, tol_db=s.pool_tol_db)
                if worst > s.pool_tol_db:
                    grow = add if grow is None else grow.union(add)
                else:
                    ctx.note_objective(o.objective)
                if prob.groups:
                    new_stab.update(np.flatnonzero(prob.closed_loop_max_real(o.x) >= -prob.stability_margin).tolist())
        ctx.heartbeat(f" (round {rnd} done)")
        new_active = active if grow is None else active.union(grow)
        if not kept or (new_active.count() == active.count() and len(new_stab) == stab.size):
            final.extend(outs)
            break
        final.extend(o for o in outs if not o.status.startswith("optimal"))
        active, stab = new_active, np.array(sorted(new_stab), dtype=int)
        current = [o.x for o in kept]
        pending = kept
    final.extend(pending)  # the last round's solutions when the rounds (or the time) ran out
    ctx.rounds += rnd
    return final


def run_ipopt(ctx: RunContext, prob: DesignProblem, starts: list, *, near: bool, what: str) -> list[SolveOutcome]:
    """Cutting-plane IPOPT runs from ``starts`` (see :func:`initial_sets` for ``near``); says the result."""
    with ctx.timed("build_s"):
        active, stab = initial_sets(prob, starts, near=near)
    rounds0 = ctx.rounds
    final = cutting_planes(ctx, prob, starts, active, stab, mapped=near, what=what)
    best = min((o.objective for o in final if o.status.startswith("optimal")), default=float("nan"))
    ctx.say(f"{variant_label(prob.structure)}: IPOPT from {len(starts)} point(s), {ctx.rounds - rounds0} rounds, "
            f"best objective {best:.5g}")
    return final

