"""What :func:`~qftopt.synthesis.synthesize` returns: :class:`Status`, :class:`SynthesisResult`.

Also the builders of a result from the run (:func:`make_result`) and the
"what binds" summary of a failure (:func:`binding_from_margins`,
:func:`describe_binding`).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers import ControllerStructure
from ..specs import Tracking
from ..exceptions import InputError
from ..problem import DesignProblem

__all__ = ["Status", "SynthesisResult", "make_result", "binding_from_margins", "describe_binding"]


class Status(str, enum.Enum):
    """Outcome of a synthesis (values are the JSON strings)."""

    OPTIMAL = "optimal"                      #: verified, and the solver certified a local optimum
    VERIFIED = "verified"                    #: verified; the solver stopped at an acceptable point (no certificate)
    INFEASIBLE = "infeasible"                #: no feasible controller found (see ``binding``)
    MAX_ITER = "max_iter"                    #: iteration or time limits hit without a verified point
    VERIFICATION_FAILED = "verification_failed"  #: solutions found, none passed verification
    ERROR = "error"                          #: solver error


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """Result of :func:`synthesize` (in the spirit of ``scipy.optimize.OptimizeResult``).

    Attributes
    ----------
    success : bool
        ``True`` only if the controller passed :func:`qftopt.verify`.
    status : Status
    message : str
    controller : control.TransferFunction or None
        The best verified controller (on failure: the least-violating
        candidate, for inspection, or ``None``).
    structure : ControllerStructure
        The structure variant of ``controller`` (real/complex split).
    params : ndarray or None
    hf_gain, hf_gain_db : float
        ``k_hf = lim s^r G(s)`` and ``20 log10 k_hf``. A discrete controller: the gain at the
        Nyquist frequency ``|G(-1)|`` when its w' relative degree is 0, else the w'
        high-frequency gain (:meth:`~qftopt.controllers.ControllerStructure.hf_gain`).
    relative_degree : int
    crossover : float
        First frequency where ``|L0|`` falls to 1 (rad/s, from the verification).
    objective : str
    objective_value : float
    verification : Verification or None
    backend : str
    timings : dict
        ``build_s`` (pool, bounds check, NLP construction), ``solve_s``
        (backend runs), ``verify_s``, ``total_s``.
    n_starts, n_solves, rounds, refinements : int
        ``refinements``: re-solves after a failed verification, over all
        candidates (at most the option ``max_refinements``).
    binding : list of dict
        On infeasibility: ``{"spec", "omega", "margin_db"}`` of the worst
        violations of the least-violating candidate (or of the bounds check).
    candidates : list of dict
        Every start's outcome (objective, status, pool margin).
    reduction : Reduction or None
        Roots parked on the upper bound of the search range that the loop did not need, removed after
        verification (:func:`qftopt.synthesis.reduce.reduce_structure`; ``structure``, ``hf_gain`` and
        ``relative_degree`` are then the reduced ones, verified again).
    global_coverage : GlobalCoverage or None
        What the global phase scanned: placements per structure variant, grid levels, root range, best
        objective per variant, points polished (:mod:`qftopt.synthesis.global_phase`).
    noise_rms_gain : float
        A discrete controller: its sensor-noise-to-output RMS gain, the discrete H2 norm
        ``sqrt((1/pi) int_0^pi |G(e^{j theta})|^2 d theta)`` (:func:`qftopt.discretize.noise_rms_gain`;
        ``inf`` with an integrator); NaN for a continuous one.
    warnings : list of str
        For a verified design: slow or lightly damped closed-loop poles, near cancellations, roots on
        the search range's bound, a crossover outside the design band, the stable gain interval
        (:func:`qftopt.synthesis.diagnostics.design_warnings`).
    """

    success: bool
    status: Status
    message: str
    controller: Any
    structure: ControllerStructure
    params: Any
    hf_gain: float
    hf_gain_db: float
    relative_degree: int
    crossover: float
    objective: str
    objective_value: float
    verification: Any
    backend: str
    timings: dict
    n_starts: int = 0
    n_solves: int = 0
    rounds: int = 0
    refinements: int = 0
    binding: list = field(default_factory=list)
    candidates: list = field(default_factory=list)
    warnings: list = field(default_factory=list)   #: what a verified design should be read with (diagnostics)
    #: the roots removed after verification (:class:`qftopt.synthesis.reduce.Reduction`): the design is then
    #: reported as the lower structure it is (``structure``, ``hf_gain`` at its relative degree); None: none
    reduction: Any = None
    #: status ``infeasible`` with a proof (before any solve): ``"specs"`` (a spec pair impossible at one design
    #: frequency), ``"limits"`` (a spec violated as omega -> 0 or inf) or ``"stabilizability"`` (parity
    #: interlacing, the root locus of a gain); ``""``: no proof (a search that found nothing proves nothing)
    proof: str = ""
    #: what the global phase scanned (:class:`qftopt.synthesis.global_phase.GlobalCoverage`); None: not run
    global_coverage: Any = None
    #: a discrete controller's noise RMS gain (discrete H2 norm, :func:`qftopt.discretize.noise_rms_gain`); NaN:
    #: continuous or no controller
    noise_rms_gain: float = math.nan

    def __bool__(self) -> bool:
        return self.success

    def __repr__(self) -> str:
        return (f"SynthesisResult(success={self.success}, status={self.status.value!r}, "
                f"structure={self.structure.label!r}, hf_gain_db={self.hf_gain_db:.2f}, "
                f"crossover={self.crossover:.4g}, total_s={self.timings.get('total_s', math.nan):.2f})")

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``qftopt design --json`` format)."""
        ctrl = None
        if self.controller is not None:
            G = self.controller
            ctrl = {"num": np.asarray(G.num[0][0], float).tolist(), "den": np.asarray(G.den[0][0], float).tolist(),
                    "zeros": [complex(z) for z in np.sort_complex(G.zeros())],
                    "poles": [complex(p) for p in np.sort_complex(G.poles())],
                    "gain": self.hf_gain}
            if self.structure is not None and self.structure.dt is not None:   # coefficients in z
                ctrl["dt"] = float(self.structure.dt)
        v = self.verification
        return {
            "status": self.status.value, "success": self.success, "message": self.message,
            "warnings": list(self.warnings),
            "backend": self.backend, "objective": self.objective, "objective_value": self.objective_value,
            "structure": self.structure.to_dict(), "controller": ctrl, "hf_gain": self.hf_gain,
            "hf_gain_db": self.hf_gain_db, "relative_degree": self.relative_degree, "crossover": self.crossover,
            "prefilter": None,
            "verification": None if v is None else _verification_block(v),
            "timings": dict(self.timings), "n_starts": self.n_starts, "n_solves": self.n_solves,
            "rounds": self.rounds, "refinements": self.refinements, "binding": list(self.binding),
            "reduction": None if self.reduction is None else self.reduction.to_dict(), "proof": self.proof,
            "global_coverage": None if self.global_coverage is None else self.global_coverage.to_dict(),
            **({} if self.structure is None or self.structure.dt is None else
               {"dt": float(self.structure.dt), "noise_rms_gain": self.noise_rms_gain}),
        }

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """Worst margins of the verification on the dense grid (see :func:`qftopt.plotting.plot_verification`)."""
        if self.verification is None:
            raise InputError("this result has no verification to plot")
        from ..plotting import plot_verification

        return plot_verification(self.verification, ax=ax, **kwargs)


def _verification_block(v: Any) -> dict:
    """The ``verification`` block of ``qftopt design --json``: the verdicts, each spec's worst
    margin with where (frequency, plant, its parameters), the worst cases and the coverage."""
    d = v.to_dict()
    keep = ("success", "feasible", "stable", "worst_margin_db", "worst_cases", "coverage", "n_plants", "n_omega",
            "omega_range", "unstable_plants", "unstable_parameters", "max_real_pole", "stability_coverage",
            "box_stability", "message", "notes")
    out = {k: d[k] for k in keep}
    out["specs"] = [{k: c[k] for k in ("kind", "description", "ok", "worst_margin_db", "at_omega", "at_plant",
                                       "at_parameters", "band", "limits_db")} for c in d["specs"]]
    return out


def make_result(*, success: bool, status: Status, message: str, structure: ControllerStructure, x: Any,
                verification: Any, objective: str, objective_value: float, timings: dict,
                **kw: Any) -> SynthesisResult:
    """A :class:`SynthesisResult` for the parameters ``x`` of ``structure`` (``None``: no controller)."""
    if x is None:
        G, k, r = None, math.nan, structure.relative_degree
    else:
        G, k, r = structure.to_tf(x), structure.hf_gain(x), structure.relative_degree
    wc = math.nan
    if verification is not None and verification.nominal_margins is not None:
        wc = float(verification.nominal_margins.crossover)
    noise = math.nan
    if G is not None and structure.dt is not None:
        from ..discretize import noise_rms_gain

        noise = noise_rms_gain(G)
    kw.setdefault("noise_rms_gain", noise)
    return SynthesisResult(success=success, status=status, message=message, controller=G, structure=structure,
                           params=None if x is None else np.asarray(x, float), hf_gain=k,
                           hf_gain_db=20 * math.log10(k) if k and k > 0 else math.nan, relative_degree=r,
                           crossover=wc, objective=objective, objective_value=objective_value,
                           verification=verification, timings=timings, **kw)


def binding_from_margins(problem: DesignProblem, x: np.ndarray, limit: int = 5) -> list[dict]:
    """The worst pool violations at ``x``: ``{"spec", "kind", "omega", "margin_db"}``, worst first."""
    rows = []
    for spec, M in zip(problem.specs, problem.margins(x)):
        Mv = np.where(np.isnan(M), -np.inf, M)
        per_w = Mv.max(axis=1)
        for i in np.argsort(-per_w)[:limit]:
            if per_w[i] > 0:
                rows.append({"spec": spec.describe(spread=True) if isinstance(spec, Tracking) else spec.describe(), "kind": spec.kind, "omega": float(problem.pool.omega[i]),
                             "margin_db": float(per_w[i])})
    rows.sort(key=lambda r: -r["margin_db"])
    return rows[:limit]


def describe_binding(rows: list[dict]) -> str:
    """One line naming the (up to three) worst violations of :func:`binding_from_margins`."""
    if not rows:
        return ""
    return "; ".join(f"{r['kind']} violated by {r['margin_db']:.3g} dB at omega = {r['omega']:.4g} rad/s"
                     for r in rows[:3])
