"""Step 5 of the synthesis: verification of the candidates, with refinement.

The ranked candidates are verified in order of objective with
:func:`qftopt.verify` on its dense grid and on a denser plant set (the plant
of the templates sampled with ``plants="dense"`` when the templates come from
an :class:`~qftopt.plant.UncertainPlant`, or the ``verification=`` set). A
failing candidate is refined (:func:`~qftopt.synthesis.refine.refine`) and
verified again. ``max_refinements`` bounds the refinements of the whole call:
once they are used up, the remaining candidates are still verified, as they
are. The first candidate that passes is the result.

Infeasibility is proven on every plant the verification sees, not only on the
templates: :func:`family_proof` applies the parity-interlacing and limit tests
(:mod:`qftopt.stabilizability`, :func:`qftopt.limits.structural_violations`,
vectorized over the plants) to the verification's plant set before any solve,
and :func:`verify_candidates` to the plants each failed verification hands
back (its counterexamples and the unstable plants the worst-case search
visited between the samples). A plant that no controller of the structure can
stabilize, or a limit no controller can meet, ends the run as ``infeasible``
(:class:`InfeasibilityProof`) instead of a refinement that cannot succeed.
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

__all__ = ["Checked", "InfeasibilityProof", "family_proof", "plants_proof", "verification_target",
           "verify_candidates"]


@dataclass(frozen=True, eq=False)
class Checked:
    """A verified point: its problem, parameters, solver status and :class:`~qftopt.verify.Verification`."""

    problem: Any
    x: np.ndarray
    status: str
    verification: Any


@dataclass(frozen=True, eq=False)
class InfeasibilityProof:
    """Plants of the verification family that prove that no controller of the structure works.

    ``obstructions`` (:class:`~qftopt.stabilizability.StabilizabilityObstruction`, parity
    interlacing or integrator cancellation) or ``limits``
    (:class:`~qftopt.limits.LimitViolation`) index ``parameters``, the plants' uncertain
    parameters; ``where`` says which plants they are ("the verification set", "the
    verification's counterexamples").

    Examples
    --------
    >>> from qftopt.stabilizability import StabilizabilityObstruction
    >>> pr = InfeasibilityProof((StabilizabilityObstruction(0, "parity interlacing", "..."),), (),
    ...                         ({"p": 12.0},), "the verification set")
    >>> pr.describe(0)
    'p=12, of the verification set'
    """

    obstructions: tuple
    limits: tuple
    parameters: tuple          #: per plant index: its uncertain parameters (dict) or None
    where: str

    def describe(self, i: int) -> str:
        """``"k=1, p=12, of the verification set"``: plant ``i`` by its parameters."""
        p = self.parameters[i] if 0 <= i < len(self.parameters) else None
        vals = ", ".join(f"{k}={v:.4g}" for k, v in p.items()) if p else "no parameters recorded"
        return f"{vals}, of {self.where}"

    def result(self, ctx: RunContext, structure: Any) -> Any:
        """The run's ``infeasible`` :class:`~qftopt.synthesis.result.SynthesisResult`."""
        from .report import infeasible_limits_result, unstabilizable_result

        if self.obstructions:
            return unstabilizable_result(ctx, structure, list(self.obstructions), self.describe,
                                         plants=f"of {self.where}")
        return infeasible_limits_result(ctx, structure, list(self.limits), describe=self.describe)


def plants_proof(ctx: RunContext, rows: Any, parameters: Sequence, specs: Sequence[Spec], structure: Any,
                 where: str, tol_db: float = 1e-6) -> InfeasibilityProof | None:
    """The parity-interlacing and limit tests on the rational models ``rows`` (one per entry of
    ``parameters``); None when neither proves anything.

    Examples
    --------
    >>> import numpy as np, qftopt as qft
    >>> from qftopt.synthesis.context import RunContext
    >>> from qftopt.synthesis.settings import Settings
    >>> ctx = RunContext(Settings.from_options(None, objective="hf_gain", backend="ipopt"))
    >>> rows = [(np.array([-1.0, 10.0]), np.polymul([1.0, -p], [1.0, 1.0]), 0.0) for p in (0.5, 12.0)]
    >>> pr = plants_proof(ctx, rows, [{"p": 0.5}, {"p": 12.0}], [qft.RobustStability(2.0)],
    ...                   qft.ControllerStructure(1, 1), "the verification set")
    >>> [o.plant for o in pr.obstructions], pr.describe(1)
    ([1], 'p=12, of the verification set')
    """
    from ..limits import structural_violations
    from ..stabilizability import stabilizability_obstructions
    from .discrete import rational_rows

    if rows is None or len(rows) == 0:
        return None
    rows = rational_rows(rows)             # sampled plants: the tests on their w' images
    with ctx.timed("build_s"):             # rational models stay arrays: both tests are vectorized over plants
        found = tuple(stabilizability_obstructions(rows, structure))
        limits = () if found else tuple(structural_violations(specs, rows, structure, tol_db=tol_db,
                                                              dt=getattr(structure, "dt", None)))
    if not found and not limits:
        return None
    return InfeasibilityProof(found, limits, tuple(parameters), where)


def family_proof(ctx: RunContext, templates: TemplateSet, specs: Sequence[Spec], structure: Any,
                 verification: Any = None) -> InfeasibilityProof | None:
    """:func:`plants_proof` on the plant set the candidates will be verified on (the templates'
    plant sampled densely, or ``verification``), before any solve; None when it proves nothing
    or the set has no rational models.

    Examples
    --------
    >>> import qftopt as qft
    >>> from qftopt.synthesis.context import RunContext
    >>> from qftopt.synthesis.settings import Settings
    >>> ctx = RunContext(Settings.from_options(None, objective="hf_gain", backend="ipopt"))
    >>> p = qft.UncertainPlant.from_expression("(10 - s)/((s - p)*(s + 1))", {"p": (0.5, 20)}, nominal={"p": 0.5})
    >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0], sampling="list", points=[{"p": 0.5}, {"p": 1.0}])
    >>> pr = family_proof(ctx, ts, [qft.RobustStability(4.0)], qft.ControllerStructure(1, 1))
    >>> pr.obstructions[0].test, pr.parameters[pr.obstructions[0].plant]["p"] > 10
    ('parity interlacing', True)
    """
    from ..verify.family import family_of

    if templates.models is None and verification is None:
        return None                 # FRD or response-only templates: nothing rational to test
    target, kw = verification_target(templates, verification, dict(ctx.settings.verify))
    if target is templates:
        return None                 # the templates themselves: step 1 has tested them
    with ctx.timed("build_s"):
        try:
            fam = family_of(target, kw.get("plants"), templates.omega)
        except ValueError:          # an InputError: the verification reports the family it cannot build
            return None
    if fam.models is None:
        return None
    params = [fam.parameters(j) for j in range(fam.n_plants)]
    return plants_proof(ctx, fam.models, params, specs, structure, "the verification set",
                        tol_db=float(kw.get("tol_db", 1e-6)))


def _counterexample_proof(ctx: RunContext, family: VerificationFamily, v: Any, specs: Sequence[Spec],
                          structure: Any, tol_db: float) -> InfeasibilityProof | None:
    """:func:`plants_proof` on the plants a failed verification ``v`` hands back to refinement
    (its counterexamples and the unstable plants the worst-case search visited)."""
    if not family.box:
        return None
    pts = [p for w in v.counterexamples for p in (w.parameters, w.parameters_low) if p]
    pts += [p for p in (v.parameters_of(j) for j in v.unstable_plants) if p] + list(v.unstable_parameters)
    plant = family.obj
    if not pts or plant is None:
        return None
    names = plant.uncertain_names
    uniq = list({tuple(float(p[k]) for k in names if k in p): p for p in pts}.values())
    with ctx.timed("build_s"):
        samples = plant.sample("list", points=[{k: float(p[k]) for k in names if k in p} for p in uniq],
                               include_nominal=False)
    if samples.models is None:
        return None
    params = [{k: float(x) for k, x in zip(samples.names, row) if k in names} for row in samples.values]
    return plants_proof(ctx, samples.models, params, specs, structure, "the verification's counterexamples",
                        tol_db=tol_db)


def verification_target(templates: TemplateSet, verification: Any, verify_kw: dict) -> tuple[Any, dict]:
    """The plant family to verify on and the :func:`qftopt.verify` keywords: the templates' plant
    sampled densely when there is one, else ``verification`` or the templates themselves."""
    kw = dict(verify_kw)
    if verification is None and templates.plant is not None:
        kw.setdefault("plants", "dense")
        return templates.plant, kw
    return (templates if verification is None else verification), kw


def _first_plant(proof: InfeasibilityProof) -> int:
    return proof.obstructions[0].plant if proof.obstructions else proof.limits[0].plant


def verify_candidates(ctx: RunContext, ranked: list[Candidate], templates: TemplateSet, specs: Sequence[Spec],
                      verification: Any = None, resolver: Any = None
                      ) -> tuple[Checked | None, Checked | None, VerificationFamily]:
    """Verify (and refine) the ``verify_candidates`` best candidates.

    ``resolver(ctx, trial)`` re-solves a refined trial (default: the pre-solve / IPOPT one of
    :func:`~qftopt.synthesis.refine.resolve`; the convex backend passes its own).

    Once the time limit is reached, the best candidate is still verified as it is (one
    verification, bounded work, no refinement), so that a cut run reports its best verified
    design when it has one; nothing else starts.

    Returns the first verified point (or None), the least-violating failed
    one (or None) and the verification family (which says whether only the
    design plants were available).
    """
    from ..verify import verify

    s = ctx.settings
    target, kw = verification_target(templates, verification, dict(s.verify))
    family = VerificationFamily(target, templates, kw)
    tol_db = float(kw.get("tol_db", 1e-6))
    best_fail: Checked | None = None
    todo = ranked[:s.verify_candidates]
    budget_said = False
    for i, cand in enumerate(todo):
        trial = Trial(cand.problem, cand.outcome.x, cand.outcome.status, cand.outcome.objective)
        while True:
            label = variant_label(trial.problem.structure)
            what = f"candidate {i + 1} of {len(todo)}: {label}, objective {trial.objective:.5g}"
            cut = ctx.out_of_time(f"the verification of {what}")
            if cut and (i > 0 or trial.refinements):
                return None, best_fail, family
            if cut:   # a cut run still verifies its best candidate as it is (bounded work, no refinement)
                ctx.say(f"the time limit is reached: {what} is still verified, as it is")
            ctx.say(f"verifying {what}" + (f" after {trial.refinements} refinement(s)" if trial.refinements else ""))
            ctx.activity = f"verification of {what}"
            with ctx.timed("verify_s"):
                v = verify(target, specs, trial.problem.structure.to_tf(trial.x), design_omega=templates.omega, **kw)
            checked = Checked(trial.problem, trial.x, trial.status, v)
            if v.success:
                return checked, best_fail, family
            if best_fail is None or v.worst_margin_db < best_fail.verification.worst_margin_db:
                best_fail = checked
            if cut:
                return None, best_fail, family
            proof = _counterexample_proof(ctx, family, v, specs, trial.problem.structure, tol_db)
            if proof is not None:          # a plant no controller of the structure stabilizes: stop
                family.proof = proof
                ctx.say(f"infeasible: {proof.describe(_first_plant(proof))} admits no controller of this structure")
                return None, best_fail, family
            if ctx.refinements >= s.max_refinements:
                if not budget_said and s.max_refinements > 0:
                    ctx.say(f"not refined: {v.message} (the {s.max_refinements} refinement(s) of max_refinements "
                            "are used up; further candidates are verified as they are)")
                    budget_said = True
                break
            if not refine(ctx, trial, v, family, specs, resolver=resolver):
                break
    return None, best_fail, family
