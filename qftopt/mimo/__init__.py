"""MIMO QFT: uncertain plant matrices, element-wise specs, sequential loop closing with exact
bilinear bounds, and the verification of the whole MIMO loop (``docs/mimo.md``).

Only re-exports; the modules are

* :mod:`.plant`: :class:`MatrixPlant` (an ``n x n`` matrix of expressions over one parameter box)
  and :class:`MatrixTemplateSet` (``values[n_omega, n_plants, n, n]``);
* :mod:`.closed_loop`: batched ``S = (I + P G)^-1``, ``T = S P G``, ``P S``, ``G S``, ``T F`` and the
  element margins of specs;
* :mod:`.equivalent`: equivalent plants and the exact bilinear coefficients of the loop closed last;
* :mod:`.loops`: one loop of sequential loop closing as a SISO problem (:func:`loop_problem`);
* :mod:`.sequential`: :func:`synthesize_mimo`;
* :mod:`.verify` and :mod:`.stability`: :func:`verify_mimo`;
* :mod:`.responses`: :func:`step_responses` of a loop family;
* :mod:`.precompensator`: :func:`decoupling_precompensator` (a decoupling ``Kp`` before the diagonal design);
* :mod:`.problem_file` and :mod:`.design_file`: problem files with ``[plant] matrix`` and design
  documents.

Examples
--------
>>> import qftopt as qft
>>> P = qft.mimo.MatrixPlant.from_expressions([["k/(s+1)", "0.1/(s+1)"], ["0.1/(s+2)", "1/(s+2)"]],
...                                           {"k": (1, 2)})
>>> P.n, qft.mimo.MatrixTemplateSet.from_plant(P, [1.0], points=3).values.shape
(2, (1, 3, 2, 2))
"""
from .plant import MatrixPlant, MatrixTemplateSet, check_square_matrix
from .closed_loop import ClosedLoop, closed_loop, element_response
from .equivalent import element_coefficients, equivalent_models, equivalent_plant
from .loops import LoopProblem, loop_problem
from .stability import MimoStability, mimo_stability
from .verify import MimoVerification, verify_mimo
from .sequential import LoopDesign, MimoSynthesisResult, synthesize_mimo
from .responses import StepResponses, step_responses
from .precompensator import Precompensator, decoupling_precompensator
from .problem_file import MimoProblem
from .design_file import SavedMimoDesign, read_mimo_design

__all__ = [
    "MatrixPlant",
    "MatrixTemplateSet",
    "check_square_matrix",
    "ClosedLoop",
    "closed_loop",
    "element_response",
    "equivalent_plant",
    "equivalent_models",
    "element_coefficients",
    "LoopProblem",
    "loop_problem",
    "synthesize_mimo",
    "MimoSynthesisResult",
    "LoopDesign",
    "verify_mimo",
    "MimoVerification",
    "MimoStability",
    "mimo_stability",
    "step_responses",
    "StepResponses",
    "Precompensator",
    "decoupling_precompensator",
    "MimoProblem",
    "read_mimo_design",
    "SavedMimoDesign",
]
