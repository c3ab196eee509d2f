"""Step 6 of the synthesis: the run's :class:`~qftopt.synthesis.result.SynthesisResult`.

A success carries the verified controller. A failure says where and why: the
spec and frequency that no controller can meet (bounds check), the
least-violating candidate's worst pool violations (``binding``), the
verification that every candidate failed, or the time limit and the step
during which it was reached (status ``max_iter``).
"""
from __future__ import annotations

import math
from typing import Any

from ..controllers import ControllerStructure
from ..exceptions import InfeasibleSpecError
from .candidates import Candidate, is_feasible, summarize
from .context import RunContext
from .result import Status, SynthesisResult, binding_from_margins, describe_binding, make_result
from .verification import Checked

__all__ = ["infeasible_specs_result", "infeasible_limits_result", "unstabilizable_result", "success_result", "failure_result"]


def _common(ctx: RunContext, outcomes: list[Candidate] | None = None) -> dict[str, Any]:
    return {"objective": ctx.settings.objective, "timings": ctx.finish_timings(), "backend": ctx.settings.backend,
            **ctx.counters(), **({} if outcomes is None else {"candidates": summarize(outcomes)})}


def _lines(first: str, *details: str) -> str:
    """A failure message: one line saying what failed, then the details, one a line."""
    return "\n".join([first, *(d for d in details if d)])


def infeasible_specs_result(ctx: RunContext, structure: ControllerStructure,
                            exc: InfeasibleSpecError) -> SynthesisResult:
    """No loop value meets the specs at some design frequency (from the exact bounds)."""
    kinds = ", ".join(dict.fromkeys(s.split(":")[0] for s in exc.specs))
    msg = _lines(f"no controller can meet the specs: they are infeasible at omega={exc.omega:g} rad/s ({kinds})",
                 str(exc))
    return make_result(success=False, status=Status.INFEASIBLE, message=msg,
                       structure=structure, x=None, verification=None, objective_value=math.nan,
                       binding=[{"spec": ", ".join(exc.specs), "kind": ", ".join(exc.specs),
                                 "omega": exc.omega, "margin_db": math.inf}], proof="specs", **_common(ctx))


def infeasible_limits_result(ctx: RunContext, structure: ControllerStructure, violations: list,
                             describe: Any = None) -> SynthesisResult:
    """A band-less spec that every controller of the structure violates as omega -> 0 or inf
    (``describe(i)`` names plant ``i`` by its parameters)."""
    v0 = violations[0]
    m = "without bound" if math.isinf(v0.margin_db) else f"by {v0.margin_db:.3g} dB"
    who = f"plant {v0.plant}" + ("" if describe is None else f" ({describe(v0.plant)})")
    first = (f"no controller can meet the specs: {v0.kind} cannot hold as omega -> {v0.end} for any controller "
             f"of this structure (above its bound {m}, {who})")
    msg = _lines(first, *(v.message() + ("" if describe is None else f"; plant {v.plant}: {describe(v.plant)}")
                          for v in violations))
    return make_result(success=False, status=Status.INFEASIBLE, message=msg,
                       structure=structure, x=None, verification=None, objective_value=math.nan,
                       binding=[{"spec": v.kind, "kind": v.kind, "omega": 0.0 if v.end == "0" else math.inf,
                                 "margin_db": v.margin_db, "limit": f"omega -> {v.end}", "plant": v.plant}
                                for v in violations], proof="limits", **_common(ctx))


def unstabilizable_result(ctx: RunContext, structure: ControllerStructure, obstructions: list,
                          describe: Any, plants: str = "template plants") -> SynthesisResult:
    """A plant (of the templates, or ``plants``) that no controller of the structure can put in a
    stable loop; ``describe(i)`` names plant ``i`` by its parameters."""
    o = obstructions[0]
    more = f"also unstabilizable: {len(obstructions) - 1} more {plants}" if len(obstructions) > 1 else ""
    msg = _lines(f"no controller can meet the specs: {o.headline(describe)}", f"why: {o.reason}", more)
    return make_result(success=False, status=Status.INFEASIBLE, message=msg,
                       structure=structure, x=None, verification=None, objective_value=math.nan,
                       binding=[{"spec": "closed-loop stability", "kind": o.test, "omega": math.nan,
                                 "margin_db": math.inf, "plant": o.plant, "plant_parameters": describe(o.plant)}
                                for o in obstructions], proof="stabilizability",
                       **_common(ctx))


def success_result(ctx: RunContext, verified: Checked, outcomes: list[Candidate],
                   on_design_set: bool) -> SynthesisResult:
    """The verified controller (status ``optimal`` when the solver certified it, else ``verified``)."""
    prob, x, v = verified.problem, verified.x, verified.verification
    common = _common(ctx, outcomes)
    ctx.say(f"verified: k_hf = {prob.structure.hf_gain(x):.4g}, worst margin {v.worst_margin_db:.3g} dB")
    where = ("" if not on_design_set else
             " (on the design plants: the templates have no plant to sample densely and no "
             "verification= set was given)")
    st = Status.OPTIMAL if verified.status == "optimal" else Status.VERIFIED
    lo, _ = ctx.settings.root_bounds(prob)
    if x[0] <= lo[0] + 1e-6:
        where += (f" The gain is at the lower end of its range (k_hf = {prob.structure.hf_gain(x):.3g}): the specs "
                  "ask for no feedback (no performance spec binds).")
    cut = "" if ctx.time_limit_hit is None else (f"cut by the time limit: {ctx.time_limit_message()}; the design "
                                                 "is the best verified one found by then (a better one may exist)")
    return make_result(success=True, status=st, message=_lines(f"verified: {v.message}{where}", cut),
                       structure=prob.structure, x=x, verification=v, objective_value=float(prob.objective_value(x)),
                       **common)


def _verification_headline(v: Any) -> str:
    """What a failed verification found, shortly: the worst violated spec and where, and the
    unstable plants (counts)."""
    parts = []
    bad = [c for c in v.specs if not math.isnan(c.worst_margin_db) and c.worst_margin_db > v.tol_db]
    if bad:
        c = max(bad, key=lambda c: c.worst_margin_db)
        w = "omega -> inf" if math.isinf(c.at_omega) else f"omega = {c.at_omega:.4g} rad/s"
        m = "without bound" if math.isinf(c.worst_margin_db) else f"by {c.worst_margin_db:.3g} dB"
        parts.append(f"{c.kind} violated {m} at {w}")
    n_unstable = len(v.unstable_plants) + len(v.unstable_parameters)
    if n_unstable:
        parts.append(f"{n_unstable} unstable closed loop{'s' if n_unstable != 1 else ''}")
    return "; ".join(parts) or v.message.split(";")[0][:120]


def failure_result(ctx: RunContext, structure: ControllerStructure, outcomes: list[Candidate],
                   best_fail: Checked | None) -> SynthesisResult:
    """No verified controller: the least-violating verified candidate, else the least-violating
    outcome and what binds there, else nothing. With the time limit reached the status is
    ``max_iter`` and the message says during which step."""
    common = _common(ctx, outcomes)
    limit = ctx.time_limit_hit
    prefix = "" if limit is None else f"time limit of {ctx.settings.time_limit:g} s reached: "
    cut = "" if limit is None else ctx.time_limit_message()
    if best_fail is not None:
        prob, x, v = best_fail.problem, best_fail.x, best_fail.verification
        from .refine import roots_at_bounds

        more = list(dict.fromkeys(ctx.refine_failures))[:2]
        pinned = roots_at_bounds(prob, x, ctx.settings.root_bounds(prob))
        if pinned:
            more.append(f"the best candidate has its {pinned}")
        msg = _lines(f"{prefix}no {prob.structure.label} candidate passed verification: {_verification_headline(v)}",
                     cut, v.message, *(f"the structure could not be repaired: {m}" for m in more))
        return make_result(success=False, status=Status.VERIFICATION_FAILED if limit is None else Status.MAX_ITER,
                           message=msg,
                           structure=prob.structure, x=x, verification=v,
                           objective_value=float(prob.objective_value(x)), **common)
    if not outcomes:
        return make_result(success=False, status=Status.ERROR if limit is None else Status.MAX_ITER,
                           message=_lines(f"{prefix}no solver run completed", cut), structure=structure, x=None,
                           verification=None, objective_value=math.nan, **common)
    # the least-violating outcome names what binds
    best = min(outcomes, key=lambda c: c.pool_margin)
    prob, o = best.problem, best.outcome
    binding = binding_from_margins(prob, o.x)
    if limit is not None:
        n_ok = sum(is_feasible(c, ctx.settings.pool_tol_db) for c in outcomes)
        why = (f"{n_ok} candidate(s) meet the constraint pool, none verified yet" if n_ok else
               f"no feasible {structure.label} controller found yet"
               + (f" ({describe_binding(binding[:1])})" if binding else ""))
        msg = _lines(prefix + why, cut, "" if n_ok or len(binding) < 2 else f"binding: {describe_binding(binding)}")
        return make_result(success=False, status=Status.MAX_ITER, message=msg, structure=prob.structure,
                           x=o.x, verification=None, objective_value=float(o.objective), binding=binding, **common)
    unstable = prob.groups and prob.closed_loop_poles_max_real(o.x) >= 0
    why = describe_binding(binding[:1]) or ("closed-loop stability of the template plants"
                                            if unstable else "the solver did not converge")
    rest = f"binding: {describe_binding(binding)}" if len(binding) > 1 else ""
    statuses = {c.outcome.status for c in outcomes}
    status = Status.INFEASIBLE if ("infeasible" in statuses or binding) else (
        Status.MAX_ITER if "max_iter" in statuses else Status.ERROR)
    return make_result(success=False, status=status, message=_lines(f"no feasible {structure.label} controller found: "
                                                                    f"{why}", rest),
                       structure=prob.structure, x=o.x, verification=None, objective_value=float(o.objective),
                       binding=binding, **common)

