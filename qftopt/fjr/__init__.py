"""Flexible-joint robot (FJR) case study of Taghirad and Rahimi (2005).

Model and composite control (:mod:`qftopt.fjr.model`), LTI equivalents of the
robot as seen by the slow controller (:mod:`qftopt.fjr.equivalent`), the
paper's problem and hand design (:mod:`qftopt.fjr.paper`), and nonlinear
closed-loop simulation with the Table-1 metrics (:mod:`qftopt.fjr.simulate`).
See ``docs/fjr.md`` for the derivation and the conventions.
"""

from qftopt.fjr.model import (
    PARAMETER_NAMES,
    SENSINGS,
    UNCERTAIN_PARAMETERS,
    CompositeTerms,
    FJRParameters,
    composite_slow_plant,
    composite_terms,
    fast_poles,
    manifold_h0,
    reduced_acceleration,
    rigid_plant,
    sensing_gain,
    singular_perturbation_rhs,
)
from qftopt.fjr.paper import (
    A_RANGE,
    DESIGN_FREQUENCIES,
    TABLE1,
    acceptable_output_tf,
    paper_design,
    paper_problem,
    paper_specs,
    tolerance_lower,
    tolerance_upper,
)
from qftopt.fjr.equivalent import LTIEFamily, composite_multipliers, fit_quality, ltie_templates, paper_family
from qftopt.fjr.simulate import (
    FJRSimulation,
    MonteCarloResult,
    OpenLoopSimulation,
    Realization,
    StepInfo,
    monte_carlo,
    realize,
    simulate,
    simulate_open_loop,
    simulate_rigid,
)

__all__ = [
    "A_RANGE",
    "DESIGN_FREQUENCIES",
    "TABLE1",
    "acceptable_output_tf",
    "paper_design",
    "paper_problem",
    "paper_specs",
    "tolerance_lower",
    "tolerance_upper",
    "LTIEFamily",
    "composite_multipliers",
    "fit_quality",
    "ltie_templates",
    "paper_family",
    "PARAMETER_NAMES",
    "SENSINGS",
    "UNCERTAIN_PARAMETERS",
    "CompositeTerms",
    "FJRParameters",
    "composite_slow_plant",
    "composite_terms",
    "fast_poles",
    "manifold_h0",
    "reduced_acceleration",
    "rigid_plant",
    "sensing_gain",
    "singular_perturbation_rhs",
    "FJRSimulation",
    "MonteCarloResult",
    "OpenLoopSimulation",
    "Realization",
    "StepInfo",
    "monte_carlo",
    "realize",
    "simulate",
    "simulate_open_loop",
    "simulate_rigid",
]
