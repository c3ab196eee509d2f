"""Step 5 of the synthesis: verification of the candidates, with refinement.

The ranked candidates are verified in order of objective with
:func:`qftopt.verify` on its dense grid and on a denser plant set (the plant
of the templates sampled with ``plants="dense"`` when the templates come from
an :class:`~qftopt.plant.UncertainPlant`, or the ``verification=`` set). A
failing candidate is refined (:func:`~qftopt.synthesis.refine.refine`) and
verified again. ``max_refinements`` bounds the refinements of the whole call:
once they are used up, the remaining candidates are still verified, as they
are. The first candidate that passes is the result.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..specs import Spec
from ..templates import TemplateSet
from .candidates import Candidate
from .context import RunContext, variant_label
from .refine import Trial, VerificationFamily, refine

__all__ = ["Checked", "verification_target", "verify_candidates"]


@dataclass(frozen=True, eq=False)
class Checked:
    """A verified point: its problem, parameters, solver status and :class:`~qftopt.verify.Verification`."""

    problem: Any
    x: np.ndarray
    status: str
    verification: Any


def verification_target(templates: TemplateSet, verification: Any, verify_kw: dict) -> tuple[Any, dict]:
    """The plant family to verify on and the :func:`qftopt.verify` keywords: the templates' plant
    sampled densely when there is one, else ``verification`` or the templates themselves."""
    kw = dict(verify_kw)
    if verification is None and templates.plant is not None:
        kw.setdefault("plants", "dense")
        return templates.plant, kw
    return (templates if verification is None else verification), kw


def verify_candidates(ctx: RunContext, ranked: list[Candidate], templates: TemplateSet, specs: Sequence[Spec],
                      verification: Any = None, resolver: Any = None
                      ) -> tuple[Checked | None, Checked | None, VerificationFamily]:
    """Verify (and refine) the ``verify_candidates`` best candidates.

    ``resolver(ctx, trial)`` re-solves a refined trial (default: the pre-solve / IPOPT one of
    :func:`~qftopt.synthesis.refine.resolve`; the convex backend passes its own).

    Returns the first verified point (or None), the least-violating failed
    one (or None) and the verification family (which says whether only the
    design plants were available).
    """
    from ..verify import verify

    s = ctx.settings
    target, kw = verification_target(templates, verification, dict(s.verify))
    family = VerificationFamily(target, templates, kw)
    best_fail: Checked | None = None
    todo = ranked[:s.verify_candidates]
    budget_said = False
    for i, cand in enumerate(todo):
        trial = Trial(cand.problem, cand.outcome.x, cand.outcome.status, cand.outcome.objective)
        while True:
            label = variant_label(trial.problem.structure)
            what = f"candidate {i + 1} of {len(todo)}: {label}, objective {trial.objective:.5g}"
            if ctx.out_of_time(f"the verification of {what}"):
                return None, best_fail, family
            ctx.say(f"verifying {what}" + (f" after {trial.refinements} refinement(s)" if trial.refinements else ""))
            ctx.activity = f"verification of {what}"
            with ctx.timed("verify_s"):
                v = verify(target, specs, trial.problem.structure.to_tf(trial.x), design_omega=templates.omega, **kw)
            checked = Checked(trial.problem, trial.x, trial.status, v)
            if v.success:
                return checked, best_fail, family
            if best_fail is None or v.worst_margin_db < best_fail.verification.worst_margin_db:
                best_fail = checked
            if ctx.refinements >= s.max_refinements:
                if not budget_said and s.max_refinements > 0:
                    ctx.say(f"not refined: {v.message} (the {s.max_refinements} refinement(s) of max_refinements "
                            "are used up; further candidates are verified as they are)")
                    budget_said = True
                break
            if not refine(ctx, trial, v, family, specs, resolver=resolver):
                break
    return None, best_fail, family
