"""Refinement after a failed verification: the failure's frequencies and plants join the
problem, and the candidate is solved again from where it is.

The violating frequencies (and, for a failing spec, every verification
frequency within 0.05 dB of active) are added to a pool twice as dense as the
candidate's previous one (an optimizer re-solved on the old grid plus the
failing points moves the violation into the neighbouring gap); the offending
plants of the verification set (the worst plant of each failing spec, the
extremes of ``|T|`` at its worst frequency, and the unstable ones) join the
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

__all__ = ["Trial", "VerificationFamily", "verification_failures", "refine", "resolve"]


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


class VerificationFamily:
    """The verification plant set, for picking the plants to add on a failure."""

    def __init__(self, obj: Any, templates: TemplateSet, verify_kw: dict):
        from ..plant import UncertainPlant

        self.obj = obj
        self.samples = None
        if isinstance(obj, UncertainPlant):
            from ..verify import _sampling_options

            o = _sampling_options(obj, verify_kw.get("plants", "dense"))
            method = o.pop("method")
            if method == "dense":   # the verification's default family (edges and an interior grid)
                from ..verify.family import dense_samples

                self.samples = dense_samples(obj)[0]
            else:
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
            family = self.samples.as_dicts()
            new = [d for d in (family[i] for i in plants if 0 <= i < len(family)) if d not in have]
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


def refine(ctx: RunContext, trial: Trial, v: Any, family: VerificationFamily, specs: Sequence[Spec]) -> bool:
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
        G = trial.problem.structure.to_tf(trial.x)
        extra = verification_failures(v)
        new_plants = family.offending(v, specs, G)
        merged = family.merge(trial.templates, new_plants) if new_plants.size else None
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
                          extra_omega=np.union1d(trial.problem.pool.omega, extra))
        trial.problem = DesignProblem(cur_templates, specs, trial.problem.structure, s.objective, pool=pool,
                                      stability=trial.problem.stability)
    return resolve(ctx, trial)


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
    return False

