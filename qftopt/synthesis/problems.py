"""Step 1 of the synthesis: the specs' feasibility at the design frequencies and in the limits
omega -> 0 and omega -> inf, and one :class:`~qftopt.problem.DesignProblem` per structure
variant on a shared constraint pool."""
from __future__ import annotations

from typing import Sequence

from ..controllers import ControllerStructure
from ..exceptions import InfeasibleSpecError
from ..problem import DesignProblem, build_pool
from ..specs import Spec
from ..templates import TemplateSet
from .context import RunContext

__all__ = ["check_design_frequencies", "check_limits", "check_stabilizable", "describe_plant", "rolls_off", "variant_problems"]


def check_design_frequencies(ctx: RunContext, templates: TemplateSet,
                             specs: Sequence[Spec]) -> InfeasibleSpecError | None:
    """The exact bounds at every design frequency: the error naming an infeasible spec and
    frequency, or None when every design frequency admits some loop value."""
    from ..bounds import compute_bounds

    with ctx.timed("build_s"):
        try:
            compute_bounds(templates, specs)
        except InfeasibleSpecError as exc:
            return exc
    return None


def check_limits(ctx: RunContext, templates: TemplateSet, specs: Sequence[Spec],
                 structure: ControllerStructure) -> list:
    """Band-less specs that no controller of ``structure`` can meet as omega -> 0 or inf
    (:func:`qftopt.limits.structural_violations` on the template plants' rational models)."""
    from ..limits import structural_violations
    from .discrete import plane_models

    models = plane_models(templates)       # w' rows of sampled plants (omega -> pi/T is nu -> inf)
    if models is None:
        return []
    with ctx.timed("build_s"):
        return structural_violations(specs, models, structure, dt=structure.dt)


def check_stabilizable(ctx: RunContext, templates: TemplateSet, structure: ControllerStructure) -> list:
    """Template plants that no controller of ``structure`` can put in a stable loop
    (:func:`qftopt.stabilizability.stabilizability_obstructions`: parity interlacing, and the exact
    root-locus test of a pure gain)."""
    from ..stabilizability import stabilizability_obstructions
    from ..verify.stability import plant_rows
    from .discrete import plane_models

    models = plane_models(templates)       # sampled plants: the same tests on the w' images
    if models is None:
        return []
    with ctx.timed("build_s"):
        found = stabilizability_obstructions(plant_rows(models), structure)
    nominal = templates.nominal_index                  # name the nominal plant first when it is one of them
    return sorted(found, key=lambda o: o.plant != nominal)


def describe_plant(templates: TemplateSet, i: int) -> str:
    """``"nominal, k=1, a=2"``: a template plant by its parameters (its index if it has none)."""
    nominal = i == templates.nominal_index
    if templates.parameters is None or not templates.parameter_names:
        return "the nominal plant" if nominal else "no parameters recorded"
    vals = ", ".join(f"{n}={v:.4g}" for n, v in zip(templates.parameter_names, templates.parameters[i]))
    return ("nominal, " if nominal else "") + vals


def rolls_off(templates: TemplateSet, structure: ControllerStructure) -> bool:
    """Whether every loop of ``structure`` with the template plants is strictly proper (then the
    pool asks it to cross over inside the pool: :class:`~qftopt.problem.RollOff`). Never for a
    sampled set: its pool reaches the Nyquist frequency, there is no frequency above it."""
    from .discrete import templates_dt

    if templates_dt(templates) is not None:
        return False
    if structure.relative_degree >= 1:
        return True
    models = templates.models
    if models is None:
        return False
    from ..verify.stability import plant_rows

    return all(r[0].size < r[1].size for r in plant_rows(models))


def variant_problems(ctx: RunContext, templates: TemplateSet, specs: Sequence[Spec],
                     structure: ControllerStructure) -> list[DesignProblem]:
    """One problem per real/complex split of ``structure`` (only ``structure`` itself with
    ``explore_pairs=False`` or real roots), all on the same constraint pool."""
    s = ctx.settings
    with ctx.timed("build_s"):
        pool = build_pool(templates, specs, per_decade=s.per_decade)
        variants = structure.variants() if s.explore_pairs and structure.complex_pairs else [structure]
        return [DesignProblem(templates, specs, v, s.objective, pool=pool, stability=s.stability)
                for v in variants]
