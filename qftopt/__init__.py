"""qftopt: automatic Quantitative Feedback Theory (QFT) robust-control design.

The pipeline::

    UncertainPlant -> TemplateSet -> specs -> compute_bounds -> BoundSet
                                        \\-> synthesize -> SynthesisResult -> verify

Examples
--------
>>> import qftopt as qft
>>> plant = qft.UncertainPlant.from_expression(
...     "k*a/(s*(s+a))", parameters={"k": (1, 10), "a": (1, 10)}, nominal={"k": 1, "a": 1})
>>> templates = qft.TemplateSet.from_plant(plant, [0.1, 1.0, 10.0], points=5)
>>> bounds = qft.compute_bounds(templates, [qft.RobustStability(1.2)])
>>> bounds.feasible
True
"""

from .exceptions import (
    ExpressionError,
    InfeasibleSpecError,
    InputError,
    ProblemFileError,
    QFTError,
    SimulationError,
    SpecError,
    SynthesisError,
)
from .plant import PlantSamples, RationalModels, UncertainPlant
from .templates import TemplateSet
from .sampled import SampledPlant
from .specs import (
    ControlEffort,
    InputDisturbance,
    NoiseRejection,
    RobustStability,
    Sensitivity,
    Spec,
    Tracking,
    TrackingError,
    Weight,
)
from .bilinear import BilinearBound
from .bounds import BoundSet, FrequencyBound, compute_bounds
from .io import Problem, load_problem, to_jsonable, write_json
from .verify import NominalMargins, SpecCheck, Verification, verify
from .controllers import ControllerStructure, lead_lag, pid
from .problem import DesignProblem
from .synthesis import Status, SynthesisResult, synthesize
from .synthesis.limit import hf_gain_limit
from .sweep import SweepPoint, SweepResult, order_sweep
from .prefilter import PrefilterResult, PrefilterStructure, synthesize_prefilter
from .prefilter.reference import ReferencePrefilterResult, reference_prefilter
from .prefilter.time_domain import ReferenceSignal
from .discretize import discretize_controller

__version__ = "0.1.0"

_LAZY_SUBMODULES = ("fjr", "ltie", "plotting", "cli", "examples", "studio", "mimo")


def __getattr__(name: str):
    """Import the heavier submodules (``qft.fjr``, ``qft.ltie``, ...) on first use."""
    if name in _LAZY_SUBMODULES:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ControllerStructure",
    "PrefilterStructure",
    "PrefilterResult",
    "synthesize_prefilter",
    "reference_prefilter",
    "ReferencePrefilterResult",
    "ReferenceSignal",
    "lead_lag",
    "pid",
    "DesignProblem",
    "Status",
    "SynthesisResult",
    "synthesize",
    "hf_gain_limit",
    "discretize_controller",
    "order_sweep",
    "SweepResult",
    "SweepPoint",
    "QFTError",
    "InputError",
    "ExpressionError",
    "SpecError",
    "ProblemFileError",
    "InfeasibleSpecError",
    "SynthesisError",
    "SimulationError",
    "UncertainPlant",
    "PlantSamples",
    "RationalModels",
    "SampledPlant",
    "TemplateSet",
    "Spec",
    "Weight",
    "RobustStability",
    "Sensitivity",
    "InputDisturbance",
    "ControlEffort",
    "NoiseRejection",
    "Tracking",
    "TrackingError",
    "BilinearBound",
    "BoundSet",
    "FrequencyBound",
    "compute_bounds",
    "Problem",
    "load_problem",
    "to_jsonable",
    "write_json",
    "verify",
    "Verification",
    "SpecCheck",
    "NominalMargins",
    "fjr",
    "ltie",
    "mimo",
    "examples",
    "__version__",
]
