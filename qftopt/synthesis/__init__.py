"""Automatic loop shaping: fixed-order controller synthesis, verified.

:func:`synthesize` minimizes the cost of feedback (``hf_gain`` by default) of
a :class:`~qftopt.controllers.ControllerStructure` subject to every spec at
every template point, on the design frequencies and on a dense grid of each
spec's band, with closed-loop stability of every rational template plant
inside the solve. Its steps, one module each:

1. the specs' feasibility at every design frequency (exact bounds; an
   infeasible frequency is named) and one problem per structure variant
   (every real/complex split of the roots) on a shared constraint pool
   (:mod:`~qftopt.synthesis.problems`);
2. deterministic starts: poles and zeros log-spaced across the design band,
   the gain set by a line search, plus the warm start
   (:mod:`~qftopt.synthesis.starts`); for structures with at most 3 poles
   (objective ``hf_gain``) the global phase first scans root placements
   coarse to fine over the root range, the least feasible gain of each found
   by a vectorized scan, and hands its best distinct placements to step 3
   (:mod:`~qftopt.synthesis.global_phase`; ``SynthesisResult.global_coverage``
   says what it covered);
3. the solves: every start pre-solved by dense SQP and the best points
   polished by IPOPT, or, when no start pre-solves to a feasible point, an
   IPOPT multistart from the raw starts (:mod:`~qftopt.synthesis.multistart`,
   :mod:`~qftopt.synthesis.presolve`, :mod:`~qftopt.synthesis.ipopt`), each
   IPOPT run on a growing active set of the constraint pool until the whole
   pool is met (:mod:`~qftopt.synthesis.cutting_planes`);
4. candidate selection: converged, meeting the whole pool, every template
   closed loop stable, best objective first (:mod:`~qftopt.synthesis.candidates`);
5. verification with :func:`qftopt.verify` on a dense grid (and the denser
   plant set ``verification`` when given); a candidate that fails is refined
   by adding the violating frequencies and plants to the problem and solving
   again (:mod:`~qftopt.synthesis.verification`, :mod:`~qftopt.synthesis.refine`);
6. the result: the best *verified* controller, or a failure naming the specs
   and frequencies that bind, or the step where the time limit was reached
   (:mod:`~qftopt.synthesis.report`, :mod:`~qftopt.synthesis.result`).

The options are parsed once into a frozen :class:`~qftopt.synthesis.settings.Settings`;
the steps share a :class:`~qftopt.synthesis.context.RunContext` (timings,
counters, deadline, progress). Nothing unverified is ever reported as a success.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Sequence

import numpy as np

from ..controllers import ControllerStructure
from ..exceptions import InputError, SynthesisError
from ..specs import Spec
from ..templates import TemplateSet
from .candidates import rank_candidates
from .context import RunContext
from .multistart import multistart
from .problems import check_design_frequencies, check_limits, check_stabilizable, describe_plant, variant_problems
from .report import (failure_result, infeasible_limits_result, infeasible_specs_result, success_result,
                     unstabilizable_result)
from .result import Status, SynthesisResult
from .settings import OPTIONS, Settings
from .starts import variant_starts, with_global_starts
from .verification import family_proof, verify_candidates

__all__ = ["Status", "SynthesisResult", "synthesize", "BACKENDS", "OPTIONS"]

BACKENDS = ("ipopt", "convex")


def synthesize(templates: TemplateSet, specs: Sequence[Spec], structure: ControllerStructure, *,
               backend: str = "ipopt", objective: str = "hf_gain", seed: int = 0, options: dict | None = None,
               warm_start: Any = None, verification: Any = None, raise_on_failure: bool = True,
               progress: Callable[[str], None] | None = None) -> SynthesisResult:
    """Find the controller of a given structure with the least cost of feedback that meets every spec.

    Parameters
    ----------
    templates : TemplateSet
        Plant templates at the design frequencies (with a plant, rational
        models or a response function the dense grid is used too).
    specs : sequence of Spec
    structure : ControllerStructure
        With ``complex_pairs=True`` every real/complex split of the roots is
        searched (``structure.variants()``). Sampled templates (``templates.dt =
        T``) need a discrete structure of the same ``dt`` (and the reverse):
        the rows then take the loop values at ``z = exp(j omega T)``, the
        polynomial machinery runs on the w' images, and the controller returned
        is discrete (:mod:`qftopt.synthesis.discrete`, ``docs/discrete.md``).
    backend : {"ipopt", "convex"}
        ``"convex"``: fixed poles, free numerator, sequential convex programming by cvxpy + Clarabel
        (:mod:`qftopt.synthesis.convex`, ``docs/convex.md``; objective ``hf_gain`` only; its options
        in ``options["convex"]``); the same verification and result.
    objective : {"hf_gain", "crossover", "noise"}
        ``hf_gain``: ``ln k_hf`` (the cost of feedback); ``crossover``:
        ``ln w_c`` with ``|L0(j w_c)| = 1``; ``noise``: peak ``|G/(1+L0)|``.
    seed : int
        Kept for API symmetry: the multistart is deterministic.
    options : dict, optional
        ``n_starts`` (best deterministic starts per structure variant,
        default 3; the warm start comes on top), ``global_phase`` (True: for
        structures with at most 3 poles and objective ``hf_gain``, a
        deterministic coarse-to-fine scan of root placements over the root
        range runs first and its 2 best distinct placements per variant are
        pre-solved too, see :mod:`qftopt.synthesis.global_phase`; what it
        covered is ``result.global_coverage``), ``presolve`` (True: every
        start is first pre-solved by dense SQP on the worst-plant rows, see
        :mod:`qftopt.synthesis.presolve`, and IPOPT polishes the best
        ``polish`` (1) feasible points of all variants; when no start
        pre-solves to a feasible point, or with False, IPOPT runs from the
        raw starts), ``rescue`` (1: IPOPT from the least-violating pre-solved
        point of a variant whose pre-solve found nothing; its budget is
        ``max_rounds`` rounds of IPOPT's ``max_iter`` iterations, never
        seconds), ``max_rounds`` (cutting-plane rounds, 8),
        ``max_refinements`` (3: re-solves after a failed verification *in
        total* over all candidates of this call; once used up, the
        remaining candidates are still verified, as they are),
        ``per_decade`` (dense pool grid, 20), ``backoff_db`` (0.01),
        ``explore_pairs`` (True), ``stability`` (True), ``verify_candidates``
        (3), ``root_range`` ((0.01, 10): root magnitudes within
        [0.01 min(omega), 10 max(omega)]), ``ipopt`` (dict of IPOPT options),
        ``verify`` (dict of :func:`qftopt.verify` keywords), ``time_limit``
        (seconds of wall-clock time for the whole call, default None: no
        limit, and then no budget anywhere is in seconds: the same inputs give
        the same design on every machine; once reached no new work starts (no start, IPOPT round,
        verification or refinement), IPOPT gets the time left as
        ``max_wall_time`` and stops at the limit, and the result is the
        verified controller if one was found, else a failure with status
        ``max_iter`` whose message names the step), ``progress_interval``
        (2.0: during long phases ``progress`` is called at least this often,
        in seconds, between solves and IPOPT iterations). See
        :data:`qftopt.synthesis.OPTIONS`.
    warm_start : control.TransferFunction, optional
        An initial controller (e.g. a hand design).
    verification : TemplateSet or UncertainPlant, optional
        A denser plant set for the final verification (default: the plant of
        ``templates`` sampled densely when it has one, else ``templates``).
    raise_on_failure : bool
        Raise :class:`SynthesisError` (carrying the result) on failure.
    progress : callable, optional
        Called with one-line progress messages (with the elapsed time): each
        variant's pre-solve and IPOPT runs, each verification and refinement,
        and, in long phases, a heartbeat at least every ``progress_interval``
        seconds saying what runs (variant, round, IPOPT iteration) and the
        best objective so far.

    Returns
    -------
    SynthesisResult

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    >>> specs = [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])]
    >>> res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1))
    >>> res.success, res.verification.stable, bool(res.verification.worst_margin_db <= 0)
    (True, True, True)
    """
    from .._blas import single_blas_thread

    # one BLAS thread: the problems are small (threads only add overhead), and the pre-solve's SLSQP
    # iterates must not depend on the summation order of a threaded BLAS (measured: with two OpenBLAS
    # threads no Example 2 start pre-solved and the run fell back to the 4x slower IPOPT multistart)
    # (process-wide, counted: concurrent calls from a thread pool share one limit, see qftopt._blas)
    with single_blas_thread():
        return _synthesize(templates, specs, structure, backend=backend, objective=objective, options=options,
                           warm_start=warm_start, verification=verification, raise_on_failure=raise_on_failure,
                           progress=progress)


def _synthesize(templates: TemplateSet, specs: Sequence[Spec], structure: ControllerStructure, *, backend: str,
                objective: str, options: dict | None, warm_start: Any, verification: Any, raise_on_failure: bool,
                progress: Callable[[str], None] | None) -> SynthesisResult:
    """The steps of :func:`synthesize`."""
    t_start = time.perf_counter()
    _check_arguments(templates, structure, backend, objective, warm_start)
    ctx = RunContext(Settings.from_options(options, objective=objective, backend=backend), progress, t_start)
    specs = list(specs)
    # 1. the specs at the design frequencies; one problem per structure variant
    infeasible = check_design_frequencies(ctx, templates, specs)
    limits = check_limits(ctx, templates, specs, structure) if infeasible is None else []
    unstab = check_stabilizable(ctx, templates, structure) if infeasible is None and not limits else []
    if infeasible is not None or limits or unstab:
        res = (infeasible_specs_result(ctx, structure, infeasible) if infeasible is not None
               else infeasible_limits_result(ctx, structure, limits) if limits
               else unstabilizable_result(ctx, structure, unstab, lambda i: describe_plant(templates, i)))
        if raise_on_failure:
            raise SynthesisError(res.message, res) from None
        return res
    proof = family_proof(ctx, templates, specs, structure, verification)   # the verification's plants too
    if proof is not None:
        return _refused(proof.result(ctx, structure), raise_on_failure)
    problems = variant_problems(ctx, templates, specs, structure)
    resolver = None
    if backend == "convex":
        # 2.-3. pole placements, one sequential convex programme each, and the pole search
        from .convex import convex_multistart, convex_resolve

        outcomes = convex_multistart(ctx, problems, warm_start)
        resolver = convex_resolve
    else:
        # 2. starts: the deterministic ones, and the global phase's scan of root placements
        starts = with_global_starts(ctx, variant_starts(ctx, problems, warm_start))
        # 3. pre-solve + IPOPT polish, or the IPOPT multistart
        outcomes = multistart(ctx, starts)
    # 4. candidates
    ranked = rank_candidates(outcomes, ctx.settings.pool_tol_db)
    # 5. verification with refinement
    verified, best_fail, family = verify_candidates(ctx, ranked, templates, specs, verification, resolver=resolver)
    if family.proof is not None:       # a plant the verification found that no controller stabilizes
        return _refused(family.proof.result(ctx, structure), raise_on_failure)
    # 6. result
    if verified is not None:
        res = _with_coverage(success_result(ctx, verified, outcomes, on_design_set=family.is_design_set), ctx)
        from .reduce import reduce_structure   # a root parked on the range's bound: the lower structure it is

        return reduce_structure(_with_warnings(res, templates, ctx.settings), templates, specs, ctx.settings, verification)
    res = _with_coverage(failure_result(ctx, structure, outcomes, best_fail), ctx)
    if raise_on_failure:
        raise SynthesisError(res.message, res)
    return res


def _with_coverage(res: SynthesisResult, ctx: RunContext) -> SynthesisResult:
    """The result with what the global phase covered (:class:`~qftopt.synthesis.global_phase.GlobalCoverage`)."""
    import dataclasses

    if ctx.global_coverage is None:
        return res
    return dataclasses.replace(res, global_coverage=dataclasses.replace(ctx.global_coverage,
                                                                        polished=ctx.n_polished))


def _refused(res: SynthesisResult, raise_on_failure: bool) -> SynthesisResult:
    """An infeasibility proof's result, raised as :class:`SynthesisError` when asked to."""
    if raise_on_failure:
        raise SynthesisError(res.message, res) from None
    return res


def _with_warnings(res: SynthesisResult, templates: TemplateSet, settings: Any) -> SynthesisResult:
    """The verified result with its diagnostics (:mod:`qftopt.synthesis.diagnostics`)."""
    import dataclasses

    from .diagnostics import design_warnings

    w = np.asarray(templates.omega, float)
    rr = res.structure.root_range(float(w.min()) * settings.root_range[0], float(w.max()) * settings.root_range[1])
    return dataclasses.replace(res, warnings=design_warnings(templates, res.controller, root_range=rr,
                                                             crossover=res.crossover))


def _check_arguments(templates: Any, structure: Any, backend: str, objective: str = "hf_gain",
                     warm_start: Any = None) -> None:
    from .discrete import _check_omega_below_nyquist, check_structure

    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "convex" and objective != "hf_gain":
        raise InputError(f"backend='convex' minimizes hf_gain only, not {objective!r}")
    if not isinstance(templates, TemplateSet):
        raise InputError("synthesize needs a TemplateSet (qft.TemplateSet.from_plant / from_frd)")
    if not isinstance(structure, ControllerStructure):
        raise InputError("structure must be a qft.ControllerStructure")
    # sampled templates need a discrete structure of the same sample time (and the reverse)
    dt = check_structure(templates, structure, warm_start)
    if dt is not None:
        _check_omega_below_nyquist(templates.omega, dt, "the templates' design frequencies")
