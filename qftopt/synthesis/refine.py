"""Refinement after a failed verification: the failure's frequencies and plants join the
problem, and the candidate is solved again from where it is.

The verification's counterexamples come back: their frequencies (and the
grid points where a spec is violated or, for a failing spec, within 0.05 dB
of active) join a pool twice as dense as the candidate's previous one (an
optimizer re-solved on the old grid plus the failing points moves the
violation into the neighbouring gap); their plants (the worst plant of each
failing spec, sampled or found by the worst-case search between the samples,
both plants of a tracking spread, and every unstable one) join the
templates. The re-solve: for ``hf_gain`` the pre-solve (which the candidate
came from), IPOPT's cutting planes if it cannot restore feasibility; for the
other objectives IPOPT (elastic first, the candidate violates the new rows).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..problem import DesignProblem, build_pool
from ..specs import Spec
from ..templates import TemplateSet
from .context import RunContext, variant_label
from .cutting_planes import cutting_planes
from .presolve import presolve

__all__ = ["Trial", "VerificationFamily", "verification_failures", "refine", "resolve", "MAX_PLANTS_PER_SPEC",
           "MAX_UNSTABLE_PLANTS"]

#: counterexample plants of one spec added by one refinement (its worst cases first)
MAX_PLANTS_PER_SPEC = 4
#: unstable plants added by one refinement: the checked plants with the largest closed-loop pole
#: real part, and as many of the unstable plants the worst-case search visited (in visiting order)
MAX_UNSTABLE_PLANTS = 4


@dataclass(eq=False)
class Trial:
    """A candidate going through verification and refinement: its current problem (pool and
    templates grow with each refinement), parameters and status."""

    problem: DesignProblem
    x: np.ndarray
    status: str
    objective: float
    refinements: int = 0   #: refinements of this candidate (the pool density doubles with each)

    @property
    def templates(self) -> TemplateSet:
        return self.problem.templates


def verification_failures(v: Any, near_db: float = 0.05) -> np.ndarray:
    """Frequencies to add to the pool after a failed verification ``v``: every counterexample's
    frequency (a limit stands for the grid's end: ``omega -> 0`` is its lowest point, ``inf`` its
    highest), the grid points where a spec is violated, and, for the specs that failed, where they
    are within ``near_db`` of active (the re-solve would move the violation into the
    neighbouring gap of the pool otherwise)."""
    out = []
    for w in v.counterexamples:
        if w.omega == 0.0:
            out.append(float(v.omega[0]))
        elif np.isinf(w.omega):
            out.append(float(v.omega[-1]))
        elif w.omega > 0:
            out.append(float(w.omega))
    for c in v.specs:
        if c.omega is None or c.margin_db is None or not np.size(c.omega):
            continue
        m = np.asarray(c.margin_db, float)
        failed = np.isfinite(c.worst_margin_db) and c.worst_margin_db > v.tol_db
        bad = np.flatnonzero(m > (-near_db if failed else v.tol_db))
        if bad.size:
            out.extend(np.asarray(c.omega)[bad].tolist())
    return np.unique(np.array(out, dtype=float))


class VerificationFamily:
    """The plant family the candidates are verified on, and how its counterexamples become
    template plants.

    For a box (an :class:`~qftopt.plant.UncertainPlant`) a counterexample is a parameter
    point (a sampled plant or one found by the worst-case search): it joins the templates as
    a new sample of the plant. For a sampled family (a :class:`~qftopt.templates.TemplateSet`
    given as ``verification=``) it is a plant index of that set.
    """

    def __init__(self, obj: Any, templates: TemplateSet, verify_kw: dict):
        from ..plant import UncertainPlant

        self.obj = obj
        # a parameter box: an UncertainPlant, or a sampled plant (qftopt.sampled.SampledPlant, duck-typed)
        self.box = isinstance(obj, UncertainPlant) or (
            getattr(obj, "dt", None) is not None and hasattr(obj, "sample") and hasattr(obj, "uncertain_names"))
        self.is_design_set = obj is templates
        self.added: set[int] = set()
        #: set when a plant handed back proves that no controller of the structure works
        self.proof: Any = None

    def counterexample_plants(self, v: Any) -> list:
        """The plants where ``v`` failed, at most ``MAX_PLANTS_PER_SPEC`` per spec (its worst
        counterexamples first; both plants of a tracking spread), the ``MAX_UNSTABLE_PLANTS``
        checked plants with the largest closed-loop pole real part and the first
        ``MAX_UNSTABLE_PLANTS`` unstable plants the search visited; as parameter dicts (box) or
        plant indices (sampled family). Deterministic: the same verification gives the same list."""
        if self.is_design_set:
            return []
        worst = _worst_per_spec(v.counterexamples)
        unstable = _most_unstable(v)
        if self.box:
            pts = [p for w in worst for p in (w.parameters, w.parameters_low) if p]
            pts += [v.parameters_of(j) for j in unstable]
            pts += list(v.unstable_parameters)[:MAX_UNSTABLE_PLANTS]
            return [p for p in pts if p]
        idx = [j for w in worst for j in (w.plant, w.plant_low) if j is not None and j >= 0]
        return sorted(set(idx) | set(unstable))

    def merge(self, templates: TemplateSet, plants: list) -> TemplateSet | None:
        """``templates`` with the counterexample plants added (None if nothing new)."""
        if not plants:
            return None
        if self.box and templates.plant is not None and templates.samples is not None:
            have = templates.samples.as_dicts()
            names = templates.plant.uncertain_names
            new = []
            for p in plants:
                d = {k: float(p[k]) for k in names if k in p}
                if not any(all(np.isclose(h[k], d[k], rtol=1e-12, atol=1e-15) for k in d) for h in have + new):
                    new.append(d)
            if not new:
                return None
            return TemplateSet.from_plant(templates.plant, templates.omega, sampling="list", points=have + new)
        if isinstance(self.obj, TemplateSet):
            new = [int(k) for k in plants if int(k) not in self.added]
            if not new:
                return None
            self.added.update(new)
            return templates.with_plants_of(self.obj, new)
        return None


def _worst_per_spec(cases: Sequence[Any]) -> list:
    """The ``MAX_PLANTS_PER_SPEC`` largest-margin counterexamples of each spec (stable order)."""
    by_spec: dict[int, list] = {}
    for w in sorted(cases, key=lambda w: (w.spec_index, -w.margin_db)):
        by_spec.setdefault(w.spec_index, []).append(w)
    return [w for k in sorted(by_spec) for w in by_spec[k][:MAX_PLANTS_PER_SPEC]]


def _most_unstable(v: Any) -> list[int]:
    """The ``MAX_UNSTABLE_PLANTS`` unstable checked plants with the largest closed-loop pole real
    part (ties by index)."""
    idx = np.array([int(j) for j in v.unstable_plants], dtype=int)
    if idx.size == 0:
        return []
    mrp = np.asarray(v.max_real_pole, float)
    key = np.where(np.isfinite(mrp[idx]), mrp[idx], np.inf) if mrp.size else np.zeros(idx.size)
    order = np.lexsort((idx, -key))
    return sorted(int(j) for j in idx[order][:MAX_UNSTABLE_PLANTS])


def _needs_roll_off(trial: Trial, v: Any, specs: Sequence[Spec]) -> bool:
    """Ask the loop to cross over inside the pool (:class:`~qftopt.problem.RollOff`) once a
    band-less spec fails more than a decade above the design band, where an optimizer that
    cannot meet it inside the pool would move the crossover out of the pool's sight; and
    only for loops that are strictly proper (a biproper loop cannot roll off)."""
    from .problems import rolls_off

    if trial.problem.pool.extra_specs:
        return True
    top = 10.0 * float(np.max(trial.templates.omega))
    escaped = any(w.omega > top and getattr(specs[w.spec_index], "omega", 0) is None
                  for w in v.counterexamples if w.spec_index < len(specs))
    return escaped and rolls_off(trial.templates, trial.problem.structure)


def refine(ctx: RunContext, trial: Trial, v: Any, family: VerificationFamily, specs: Sequence[Spec],
           resolver: Any = None) -> bool:
    """Add the failure of verification ``v`` to ``trial``'s problem and re-solve from ``trial.x``.

    Counts one refinement (of the run and of the trial) when there is
    something to add. Returns True when ``trial`` holds a new point to
    verify; False when nothing can be added or the re-solve failed (the
    candidate is given up: verifying the same point again would fail the
    same way).
    """
    s = ctx.settings
    if ctx.out_of_time(f"refinement {ctx.refinements + 1} ({variant_label(trial.problem.structure)})"):
        return False
    with ctx.timed("build_s"):
        extra = verification_failures(v)
        merged = family.merge(trial.templates, family.counterexample_plants(v))
    if extra.size == 0 and merged is None:
        return False
    ctx.refinements += 1
    trial.refinements += 1
    cur_templates = trial.templates if merged is None else merged
    ctx.say(f"refinement {ctx.refinements} (of at most {s.max_refinements}), {variant_label(trial.problem.structure)}:"
            f" {v.message} -> adding {extra.size} frequencies and "
            f"{0 if merged is None else merged.n_plants - trial.templates.n_plants} plants")
    with ctx.timed("build_s"):
        # the failure lies between pool frequencies: the refined pool is twice as dense (an
        # optimizer re-solved on the old grid plus the failing points moves into the next gap)
        pool = build_pool(cur_templates, specs, per_decade=s.per_decade * 2 ** trial.refinements,
                          wide_per_decade=s.per_decade, roll_off=_needs_roll_off(trial, v, specs),
                          extra_omega=np.union1d(trial.problem.pool.omega, extra))
        trial.problem = DesignProblem(cur_templates, specs, trial.problem.structure, s.objective, pool=pool,
                                      stability=trial.problem.stability)
    return (resolve if resolver is None else resolver)(ctx, trial)


def resolve(ctx: RunContext, trial: Trial) -> bool:
    """Solve ``trial``'s (refined) problem from ``trial.x``; True with the new point in ``trial``."""
    s = ctx.settings
    prob, x = trial.problem, trial.x
    label = variant_label(prob.structure)
    if s.presolve and s.objective == "hf_gain":
        # the candidate is near the refined problem's optimum: the pre-solve (same objective)
        # restores feasibility on the refined pool; IPOPT only if it cannot
        ctx.doing(f"refinement {ctx.refinements}, {label}: pre-solve")
        with ctx.timed("solve_s"):
            lo, hi = s.root_bounds(prob)
            pre = presolve(prob, x, prob.nearly_unstable_plants(x), lo, hi, backoff_db=s.backoff_db,
                           deadline=ctx.deadline)
        ctx.n_solves += 1
        if pre.feasible:
            trial.x, trial.status, trial.objective = pre.x, "optimal_inaccurate", prob.objective_value(pre.x)
            ctx.note_objective(trial.objective)
            return True
    with ctx.timed("build_s"):
        active = prob.initial_active(x)
        add, _ = prob.violations(x, tol_db=s.pool_tol_db)
        active = active.union(add)
        stab = prob.nearly_unstable_plants(x) if prob.groups else prob.initial_stability_plants()
    final = cutting_planes(ctx, prob, [x], active, stab, mapped=True, what=f"refinement {ctx.refinements}")
    if final and final[-1].status.startswith("optimal"):
        trial.x, trial.status, trial.objective = final[-1].x, final[-1].status, final[-1].objective
        return True
    _note_failed_resolve(ctx, trial, final[-1].x if final else x)
    return False


def _note_failed_resolve(ctx: RunContext, trial: Trial, x: np.ndarray) -> None:
    """Record why the refined problem has no feasible point from the candidate: its worst pool
    violations there, and the controller roots that sit at the bounds of their search range."""
    from .result import binding_from_margins, describe_binding

    prob = trial.problem
    rows, kinds = [], set()
    for r in binding_from_margins(prob, x, limit=20):    # the worst violation of each spec
        if r["kind"] not in kinds:
            kinds.add(r["kind"])
            rows.append(r)
    why = describe_binding(rows) or "no stable point meets the refined pool"
    pinned = roots_at_bounds(prob, x, ctx.settings.root_bounds(prob))
    ctx.refine_failures.append(f"with the counterexamples added ({variant_label(prob.structure)}), no feasible "
                               f"point was found from the candidate: {why}" + (f"; {pinned}" if pinned else ""))


def roots_at_bounds(problem: DesignProblem, x: np.ndarray, bounds: tuple) -> str:
    """Which controller roots of ``x`` sit at the bounds of their search range (``""`` if none).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("1/(s*(s+1))", {})
    >>> prob = DesignProblem(qft.TemplateSet.from_plant(p, [1.0, 10.0]), [qft.RobustStability(1.2)],
    ...                      qft.ControllerStructure(1, 1))
    >>> lo, hi = prob.structure.bounds(0.01, 100.0)
    >>> roots_at_bounds(prob, np.array([0.0, 0.0, np.log(100.0)]), (lo, hi))
    'root magnitude 100 rad/s at the upper end of its search range [0.01, 100] rad/s (option root_range)'
    """
    lo, hi = bounds
    x = np.asarray(x, float)
    damp = set(int(i) for i in problem.structure.damping_indices())
    out = []
    for i in range(1, x.size):
        if i in damp:
            continue
        for side, b in (("lower", lo[i]), ("upper", hi[i])):
            if abs(x[i] - b) <= 1e-6 * max(1.0, abs(b)):
                out.append(f"root magnitude {np.exp(x[i]):.4g} rad/s at the {side} end of its search range "
                           f"[{np.exp(lo[i]):.4g}, {np.exp(hi[i]):.4g}] rad/s (option root_range)")
    return "; ".join(dict.fromkeys(out))

