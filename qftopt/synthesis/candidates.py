"""Step 4 of the synthesis: candidate selection.

Every solver outcome is a :class:`Candidate` (its problem, the outcome, its
worst margin on the whole pool). Those that converged, meet the whole pool and
have every template closed loop stable are ranked by objective, one per cost
(IPOPT-certified ones preferred at equal cost), and go to verification.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..problem import DesignProblem
from .ipopt import SolveOutcome

__all__ = ["Candidate", "is_feasible", "rank_candidates", "summarize"]


@dataclass(frozen=True, eq=False)
class Candidate:
    """One solver outcome with the problem it solves and its worst margin on the whole pool (dB)."""

    problem: DesignProblem
    outcome: SolveOutcome
    pool_margin: float

    @classmethod
    def of(cls, problem: DesignProblem, outcome: SolveOutcome, pool_margin: float | None = None) -> "Candidate":
        margin = problem.worst_margin(outcome.x) if pool_margin is None else pool_margin
        return cls(problem, outcome, float(margin))


def is_feasible(c: Candidate, pool_tol_db: float) -> bool:
    """Converged, meets the whole pool within ``pool_tol_db``, every template closed loop stable."""
    prob, o = c.problem, c.outcome
    return o.status.startswith("optimal") and c.pool_margin <= pool_tol_db and \
        (not prob.groups or prob.closed_loop_poles_max_real(o.x) < 0)


def rank_candidates(candidates: list[Candidate], pool_tol_db: float) -> list[Candidate]:
    """The feasible candidates in order of objective, one per cost (within 1e-6): at equal cost
    the one certified by IPOPT's KKT conditions (status ``optimal``)."""
    ranked = sorted((c for c in candidates if is_feasible(c, pool_tol_db)), key=lambda c: c.outcome.objective)
    uniq: list[Candidate] = []
    for c in ranked:
        same = [i for i, u in enumerate(uniq) if abs(c.outcome.objective - u.outcome.objective) <= 1e-6]
        if not same:
            uniq.append(c)
        elif c.outcome.status == "optimal" and uniq[same[0]].outcome.status != "optimal":
            uniq[same[0]] = c
    return uniq


def summarize(candidates: list[Candidate]) -> list[dict]:
    """The result's ``candidates`` list: every outcome's structure variant, status, cost and pool margin."""
    return [{"structure": c.problem.structure.label, "zero_pairs": c.problem.structure.zero_pairs,
             "pole_pairs": c.problem.structure.pole_pairs, "status": c.outcome.status,
             "ipopt_status": c.outcome.ipopt_status, "time_s": c.outcome.time_s,
             "objective": c.outcome.objective, "pool_worst_margin_db": c.pool_margin,
             "iterations": c.outcome.iterations}
            for c in candidates]
