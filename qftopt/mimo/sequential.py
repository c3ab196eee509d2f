"""Sequential loop closing (Horowitz's method): a diagonal controller designed loop by loop with the
SISO engines, then verified on the whole MIMO loop.

Steps of :func:`synthesize_mimo`:

1. templates of the plant matrix at the design frequencies (:class:`~.plant.MatrixTemplateSet`);
2. for each loop in ``order``: its SISO problem (:func:`~.loops.loop_problem`: the equivalent plant
   with the loops already designed closed, the element specs as bounds on ``g_k``, exact for the
   loop closed last, covering for the others) solved by :func:`qftopt.synthesize` (either backend,
   the global phase, warm starts) and verified by it on the loop's own problem;
3. the MIMO verification (:func:`~.verify.verify_mimo`: every element spec on its whole band, the
   worst plant of the box, closed-loop stability of the interconnection);
4. when the MIMO verification fails at plants of the box that the templates miss, those plants
   join the templates and the loop closed last is designed again (``max_refinements``);
4b. re-design passes: each loop again with every other loop known (exact bounds, warm-started from
   its controller), kept when cheaper and verified on the whole MIMO loop;
5. a diagonal prefilter for the tracking specs on ``(i, i)``, each ``f_i`` designed by
   :func:`qftopt.synthesize_prefilter` on the equivalent plant of loop ``i`` with every other loop
   closed (exact: ``t_ii = L_i / (1 + L_i)`` there).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..controllers import ControllerStructure
from ..exceptions import InputError, SpecError, SynthesisError
from ..specs import Spec, Tracking, check_elements
from .loops import LoopProblem, loop_problem
from .plant import MatrixPlant, MatrixTemplateSet

__all__ = ["LoopDesign", "MimoSynthesisResult", "synthesize_mimo", "check_order"]


@dataclass(frozen=True, eq=False)
class LoopDesign:
    """One loop of a sequential design: its SISO problem and the SISO synthesis result."""

    loop: int                   #: 1-based
    problem: LoopProblem
    result: Any                 #: :class:`~qftopt.synthesis.result.SynthesisResult`
    time_s: float

    @property
    def exact(self) -> bool:
        return self.problem.exact


@dataclass(frozen=True, eq=False)
class MimoSynthesisResult:
    """Result of :func:`synthesize_mimo`.

    ``success`` only when every loop was synthesized and the MIMO verification passed; the
    controllers of a failed run are still there to be inspected, ``status`` and ``message`` say
    which step failed (a loop by number, or the verification by its worst element spec).
    """

    success: bool
    status: str                 #: "success", "loop_failed", "not_verified"
    message: str
    controllers: tuple          #: g_1 .. g_n (python-control TFs; None where not designed)
    prefilters: tuple | None
    hf_gains: tuple
    order: tuple                #: 1-based loop order
    loops: tuple
    verification: Any
    refinements: int = 0
    timings: dict = field(default_factory=dict)
    precompensator: Any = None  #: :class:`~.precompensator.Precompensator` (the loops are designed on P Kp)

    @property
    def full_controller(self) -> list | None:
        """``G = Kp diag(g)`` as an n x n list of TFs (``diag(g)`` without a precompensator); None if a
        loop is missing."""
        if any(g is None for g in self.controllers):
            return None
        if self.precompensator is not None:
            return self.precompensator.controller(list(self.controllers))
        import control

        n = len(self.controllers)
        return [[self.controllers[i] if i == j else control.tf([0.0], [1.0]) for j in range(n)] for i in range(n)]

    def to_dict(self) -> dict:
        """JSON-ready: ``controller = {"loops": [{"num", "den"}, ...]}``, ``hf_gain`` a list, the verification."""
        def tf(g: Any) -> dict | None:
            if g is None:
                return None
            return {"num": np.asarray(g.num[0][0], float).tolist(), "den": np.asarray(g.den[0][0], float).tolist()}

        ver = self.verification
        return {
            "success": self.success, "status": self.status, "message": self.message,
            "controller": {"loops": [tf(g) for g in self.controllers]},
            "prefilter": None if self.prefilters is None else {"loops": [tf(f) for f in self.prefilters]},
            "hf_gain": [float(h) for h in self.hf_gains],
            "order": list(self.order),
            "refinements": self.refinements,
            "loop_designs": [{"loop": d.loop, "exact": d.exact, "status": getattr(d.result.status, "value", str(d.result.status)),
                              "hf_gain": float(d.result.hf_gain), "time_s": d.time_s,
                              "specs": [s.describe() for s in d.problem.specs],
                              "notes": list(d.problem.notes)} for d in self.loops],
            "verification": None if ver is None else ver.to_dict(),
            "timings": dict(self.timings),
            **({} if self.precompensator is None else {
                "precompensator": self.precompensator.to_dict(),
                "full_controller": None if self.full_controller is None else
                [[tf(g) for g in row] for row in self.full_controller]}),
        }

    def report(self) -> str:
        """Text summary: per loop the controller, k_hf and how its bounds were made, then the verification."""
        lines = [f"MIMO sequential design: {self.status} ({self.message})", f"order: {list(self.order)}"]
        for d in self.loops:
            r = d.result
            lines.append(f"loop {d.loop}: {'exact bounds' if d.exact else 'covering bounds'}, {getattr(r.status, 'value', r.status)}, "
                         f"k_hf = {r.hf_gain:.6g} ({20 * np.log10(max(r.hf_gain, 1e-300)):.2f} dB), {d.time_s:.1f} s")
            if r.controller is not None:
                lines.append(f"  g_{d.loop} = {np.asarray(r.controller.num[0][0]).tolist()} / "
                             f"{np.asarray(r.controller.den[0][0]).tolist()}")
            for note in d.problem.notes:
                lines.append(f"  note: {note}")
        if self.verification is not None:
            lines.append(self.verification.report())
        return "\n".join(lines)


def check_order(order: Sequence[int] | None, n: int) -> list[int]:
    """A 1-based loop order as 0-based indices; default ``1..n``.

    Examples
    --------
    >>> check_order([2, 1], 2)
    [1, 0]
    """
    if order is None:
        return list(range(n))
    try:
        o = [int(v) for v in order]
    except (TypeError, ValueError):
        raise InputError(f"order must be a list of loop numbers 1..{n}, got {order!r}") from None
    if any(isinstance(v, bool) for v in order) or sorted(o) != list(range(1, n + 1)):
        raise InputError(f"order {list(order)!r} is not a permutation of the loops 1..{n}")
    return [v - 1 for v in o]


def _structures(structures: Any, n: int) -> list[ControllerStructure]:
    if isinstance(structures, ControllerStructure):
        return [structures] * n
    st = list(structures)
    if len(st) != n:
        raise InputError(f"{len(st)} loop structures for a {n} x {n} plant matrix (one per loop)")
    for i, s in enumerate(st):
        if not isinstance(s, ControllerStructure):
            raise InputError(f"loop {i + 1}: the structure must be a ControllerStructure, got {type(s).__name__}")
        if s.dt is not None:
            raise InputError(f"loop {i + 1}: discrete loops are not supported for plant matrices")
    return st


def _counterexample_plants(ver: Any, mt: MatrixTemplateSet) -> list[dict]:
    """Parameter points of the box where the MIMO verification found violations (not among the templates)."""
    out = []
    names = mt.samples.names
    have = {tuple(np.round(r, 12)) for r in mt.samples.values}
    for chk in getattr(ver, "specs", ()):
        w = getattr(chk, "worst", None)
        if chk.worst_margin_db <= ver.tol_db or w is None or not w.parameters:
            continue
        row = tuple(np.round([float(w.parameters.get(nm, mt.plant.nominal[nm])) for nm in names], 12))
        if row not in have:
            have.add(row)
            out.append(dict(zip(names, row)))
    return out


def _extend_templates(mt: MatrixTemplateSet, points: list[dict]) -> MatrixTemplateSet:
    from ..plant import PlantSamples

    names = mt.samples.names
    extra = np.array([[p[nm] for nm in names] for p in points], dtype=float)
    smp = PlantSamples(names, np.vstack([mt.samples.values, extra]), mt.samples.nominal_index, None, "list")
    vals = mt.plant.frequency_response(mt.omega, smp)
    return MatrixTemplateSet(mt.omega, vals, mt.nominal_index, mt.plant, smp)


def _design_loop(mt: MatrixTemplateSet, specs: Sequence[Spec], controllers: list, k: int, designed: list,
                 structure: ControllerStructure, backend: str, options: dict | None, warm: Any,
                 pade_order: int) -> LoopDesign:
    from ..synthesis import synthesize

    t0 = time.perf_counter()
    lp = loop_problem(mt, specs, controllers, k, designed, pade_order=pade_order)
    res = synthesize(lp.templates, list(lp.specs), structure, backend=backend, options=options,
                     warm_start=warm, raise_on_failure=False)
    return LoopDesign(k + 1, lp, res, time.perf_counter() - t0)


def _prefilters(mt: MatrixTemplateSet, specs: Sequence[Spec], controllers: list, pade_order: int
                ) -> tuple[tuple | None, list[str]]:
    """A diagonal prefilter for the tracking specs on ``(i, i)``: each ``f_i`` by
    :func:`qftopt.synthesize_prefilter` on the equivalent plant of loop ``i`` with every other loop closed
    (there ``t_ii = L_i / (1 + L_i)`` exactly). Returns the prefilters (None without tracking specs; a
    channel without one is None = 1) and the failure messages of the channels that found none."""
    from ..prefilter import PrefilterStructure, synthesize_prefilter
    from .loops import _loop_templates

    track = [s for s in specs if isinstance(s, Tracking)]
    if not track:
        return None, []
    out, why = [], []
    for i in range(mt.n):
        mine = [s for s in track if s.element == (i + 1, i + 1)]
        if not mine:
            out.append(None)
            continue
        ts = _loop_templates(mt, controllers, i, pade_order)
        sp = Tracking(mine[0].lower, mine[0].upper, mine[0].omega)
        pf = synthesize_prefilter(ts, controllers[i], sp, PrefilterStructure(0, 4), raise_on_failure=False)
        out.append(pf.prefilter if pf.success else None)
        if not pf.success:
            why.append(f"channel {i + 1}: {pf.message}")
    return tuple(out), why


def _precompensated(mt: MatrixTemplateSet, specs: Sequence[Spec], pc: Any) -> MatrixTemplateSet:
    """The templates of ``P Kp`` (same samples); P S / G S specs refused (they need the full controller)."""
    from .loops import matrix_kind
    from .precompensator import Precompensator

    if not isinstance(pc, Precompensator):
        raise InputError(f"precompensator must be a Precompensator (decoupling_precompensator), got {type(pc).__name__}")
    for sp in specs:
        if sp.element is not None and matrix_kind(sp) in ("PS", "GS"):
            raise SpecError(f"{sp.describe()}: with a pre-compensator the loops are designed on P Kp, and "
                            f"{'P S' if matrix_kind(sp) == 'PS' else 'G S'} of the real loop is not that of P Kp "
                            "(it needs the full controller Kp diag(g)); only S, T and tracking specs are supported")
    if mt.plant is None or mt.samples is None:
        raise InputError("a pre-compensator needs the plant matrix (templates made by MatrixTemplateSet.from_plant)")
    pp = pc.apply(mt.plant)
    return MatrixTemplateSet(mt.omega, pp.frequency_response(mt.omega, mt.samples), mt.nominal_index, pp, mt.samples)


def _hf_gain(g: Any) -> float:
    """``k_hf`` of a controller: the ratio of the leading coefficients."""
    num = np.trim_zeros(np.asarray(g.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(g.den[0][0], float), "f")
    return float(abs(num[0] / den[0]))


def _improve(mt: MatrixTemplateSet, specs: list, controllers: list, designs: list, order: list, st: list,
             backend: str, options: dict | None, pade_order: int, passes: int, vkw: dict, timings: dict,
             say: Callable[[str], None], ver: Any) -> Any:
    """Re-design passes after a verified sequential design: each loop in turn with every other loop known
    (its bounds are then exact), warm-started from its controller; a new controller is kept when it is
    verified on its loop problem and its k_hf is lower; after each pass the MIMO verification decides
    (a pass that does not verify is undone and ends the passes). Deterministic; no pass is started
    once a pass changed nothing. Returns the verification of the controllers kept."""
    from .verify import verify_mimo

    for p in range(passes):
        before = list(controllers)
        changed = False
        for k in order:
            say(f"pass {p + 1}: loop {k + 1} with the other loops known (exact bounds)")
            others = [m for m in order if m != k]
            d = _design_loop(mt, specs, controllers, k, others, st[k], backend, options, controllers[k], pade_order)
            timings[f"pass_{p + 1}_loop_{k + 1}_s"] = d.time_s
            if d.result.success and _hf_gain(d.result.controller) < _hf_gain(controllers[k]) * (1 - 1e-6):
                designs.append(d)
                controllers[k] = d.result.controller
                changed = True
        if not changed:
            break
        t0 = time.perf_counter()
        new = verify_mimo(mt.plant if mt.plant is not None else mt, specs, controllers, **vkw)
        timings[f"pass_{p + 1}_verify_s"] = time.perf_counter() - t0
        if not new.success:
            controllers[:] = before
            say(f"pass {p + 1} undone: {new.message}")
            break
        ver = new
    return ver


def _siso(mt: MatrixTemplateSet, specs: list, structures: Any, backend: str, options: dict | None,
          warm_start: Any, t_start: float) -> MimoSynthesisResult:
    """A 1 x 1 plant matrix is the SISO problem: :func:`qftopt.synthesize` on the element's templates (the
    same samples), the specs without their element, the result wrapped (exactly the SISO result)."""
    import copy

    from ..synthesis import synthesize
    from ..templates import TemplateSet

    plain = []
    for sp in specs:
        c = copy.copy(sp)
        object.__setattr__(c, "element", None)
        plain.append(c)
    st = _structures(structures, 1)[0]
    smp = mt.samples
    ts = TemplateSet.from_plant(mt.plant.siso(), mt.omega, sampling="list", points=smp.values)
    warm = None if warm_start is None else list(warm_start)[0]
    res = synthesize(ts, plain, st, backend=backend, options=options, warm_start=warm, raise_on_failure=False)
    lp = LoopProblem(0, ts, tuple(plain), True, ("a 1 x 1 plant matrix: the SISO synthesis",))
    d = LoopDesign(1, lp, res, time.perf_counter() - t_start)
    ok = bool(res.success)
    ver = None
    if ok:
        from .verify import verify_mimo

        ver = verify_mimo(mt.plant, specs, [res.controller], design_omega=mt.omega)
        ok = bool(ver.success)
    return MimoSynthesisResult(ok, "success" if ok else ("loop_failed" if ver is None else "not_verified"),
                               res.message if ver is None else ver.message, (res.controller,), None,
                               (res.hf_gain,), (1,), (d,), ver, 0,
                               {"loop_1_s": d.time_s, "total_s": time.perf_counter() - t_start})


def synthesize_mimo(plant: MatrixPlant | MatrixTemplateSet, specs: Sequence[Spec], structures: Any, *,
                    omega: Any = None, order: Sequence[int] | None = None, backend: str = "ipopt",
                    options: dict | None = None, sampling: dict | None = None, verify_options: dict | None = None,
                    max_refinements: int = 2, pade_order: int = 3, warm_start: Sequence[Any] | None = None,
                    progress: Callable[[str], None] | None = None, raise_on_failure: bool = False,
                    precompensator: Any = None, passes: int = 2) -> MimoSynthesisResult:
    """Design a diagonal controller ``G = diag(g_1, ..., g_n)`` by sequential loop closing, verified on the
    whole MIMO loop.

    Parameters
    ----------
    plant : MatrixPlant or MatrixTemplateSet
        The uncertain plant matrix (sampled at ``omega`` with ``sampling``) or its templates.
    specs : sequence of Spec
        Element specs (``element=(i, j)``, 1-based) on S, T, P S, G S; tracking on ``(i, i)``.
    structures : ControllerStructure or sequence of them
        One per loop (or one for all).
    omega : array_like
        Design frequencies (rad/s); not needed with templates.
    order : sequence of int, optional
        The 1-based order in which the loops are closed (default ``1..n``).
    backend : {"ipopt", "convex"}
        The SISO engine of every loop.
    options : dict, optional
        :func:`qftopt.synthesize` options of every loop.
    sampling : dict, optional
        ``{"method": "grid", "points": 5}`` etc. (:meth:`MatrixPlant.sample`).
    verify_options : dict, optional
        Keywords of :func:`~.verify.verify_mimo`.
    max_refinements : int
        Re-designs of the loop closed last with the counterexample plants of a failed verification.
    warm_start : sequence, optional
        A controller per loop (or None) to start each loop's synthesis from.
    passes : int
        Re-design passes after the verified sequential design (default 2): each loop again with every
        other loop known, so that its bounds are exact, warm-started; kept when its k_hf is lower and
        the MIMO verification passes (step 4b of the module docstring).
    precompensator : Precompensator, optional
        A decoupling pre-compensator ``Kp`` (:func:`~.precompensator.decoupling_precompensator`): the
        loops are designed and verified on ``P Kp`` (the same closed loop: S, T and tracking specs are
        unchanged); the full controller is ``Kp diag(g)`` (:attr:`MimoSynthesisResult.full_controller`).
        P S and G S specs would need the full G and are refused (SpecError).

    Returns
    -------
    MimoSynthesisResult

    Examples
    --------
    >>> import qftopt as qft
    >>> from qftopt.mimo import MatrixPlant
    >>> P = MatrixPlant.from_expressions([["k/(s+1)", "0.1/(s+1)"], ["0.1/(s+2)", "2/(s+2)"]], {"k": (1, 2)})
    >>> specs = [qft.Sensitivity(1.5, element=(1, 1)), qft.Sensitivity(1.5, element=(2, 2)),
    ...          qft.Sensitivity(0.3, element=(1, 1), omega=[0.1]), qft.Sensitivity(0.3, element=(2, 2), omega=[0.1])]
    >>> res = synthesize_mimo(P, specs, qft.ControllerStructure(0, 0, integrators=1), omega=[0.1, 1.0, 10.0],
    ...                       sampling={"points": 3})   # doctest: +SKIP
    """
    t_start = time.perf_counter()
    say = progress or (lambda msg: None)
    if isinstance(plant, MatrixTemplateSet):
        mt = plant
    elif isinstance(plant, MatrixPlant):
        if omega is None:
            raise InputError("synthesize_mimo: give the design frequencies (omega=...)")
        smp = dict(sampling or {})
        method = smp.pop("method", "grid")
        mt = MatrixTemplateSet.from_plant(plant, omega, sampling=method, **smp)
    else:
        raise InputError(f"synthesize_mimo needs a MatrixPlant or MatrixTemplateSet, got {type(plant).__name__}")
    if precompensator is not None:
        mt = _precompensated(mt, specs, precompensator)
    n = mt.n
    specs = list(specs)
    check_elements(specs, n)
    if n == 1 and mt.plant is not None and precompensator is None:
        return _siso(mt, specs, structures, backend, options, warm_start, t_start)
    for sp in specs:
        if sp.element is None:
            raise SpecError(f"{sp.describe()}: a spec on a {n} x {n} plant matrix needs element = [i, j]")
        sp.check_frequencies(mt.omega)
    loops_order = check_order(order, n)
    st = _structures(structures, n)
    warm = list(warm_start) if warm_start is not None else [None] * n
    if len(warm) != n:
        raise InputError(f"{len(warm)} warm-start controllers for {n} loops")
    controllers: list = [None] * n
    designs: list[LoopDesign] = []
    timings: dict = {}

    def fail(status: str, message: str, ver: Any = None, refinements: int = 0) -> MimoSynthesisResult:
        res = MimoSynthesisResult(False, status, message, tuple(controllers), None,
                                  tuple(d.result.hf_gain for d in designs), tuple(k + 1 for k in loops_order),
                                  tuple(designs), ver, refinements, dict(timings, total_s=time.perf_counter() - t_start),
                                  precompensator)
        if raise_on_failure:
            raise SynthesisError(message)
        return res

    for pos, k in enumerate(loops_order):
        say(f"loop {k + 1} ({pos + 1} of {n})")
        d = _design_loop(mt, specs, controllers, k, loops_order[:pos], st[k], backend, options, warm[k], pade_order)
        designs.append(d)
        timings[f"loop_{k + 1}_s"] = d.time_s
        if not d.result.success:
            return fail("loop_failed", f"loop {k + 1} ({'exact' if d.exact else 'covering'} bounds): "
                                       f"{d.result.status}: {d.result.message}")
        controllers[k] = d.result.controller
    from .verify import verify_mimo

    vkw = dict(verify_options or {})
    vkw.setdefault("design_omega", mt.omega)
    refinements = 0
    while True:
        say("MIMO verification")
        t0 = time.perf_counter()
        ver = verify_mimo(mt.plant if mt.plant is not None else mt, specs, controllers, **vkw)
        timings[f"verify_{refinements}_s"] = time.perf_counter() - t0
        if ver.success or refinements >= max_refinements or mt.plant is None:
            break
        extra = _counterexample_plants(ver, mt)
        if not extra:
            break
        refinements += 1
        mt = _extend_templates(mt, extra)
        k = loops_order[-1]
        say(f"refinement {refinements}: loop {k + 1} again with {len(extra)} plants more")
        d = _design_loop(mt, specs, controllers, k, loops_order[:-1], st[k], backend, options, controllers[k],
                         pade_order)
        designs.append(d)
        timings[f"loop_{k + 1}_refine_{refinements}_s"] = d.time_s
        if not d.result.success:
            return fail("loop_failed", f"refinement {refinements}, loop {k + 1}: {d.result.status}: "
                                       f"{d.result.message}", ver, refinements)
        controllers[k] = d.result.controller
    if not ver.success:
        return fail("not_verified", f"the MIMO verification fails: {ver.message}", ver, refinements)
    if n > 1 and passes > 0:
        ver = _improve(mt, specs, controllers, designs, loops_order, st, backend, options, pade_order, passes,
                       vkw, timings, say, ver)
    prefilters, why = _prefilters(mt, specs, controllers, pade_order)
    if why:
        return fail("not_verified", "no prefilter for the tracking specs: " + "; ".join(why), ver, refinements)
    if prefilters is not None:
        ver = verify_mimo(mt.plant if mt.plant is not None else mt, specs, controllers, prefilters=prefilters, **vkw)
        if not ver.success:
            return fail("not_verified", f"with the prefilters: {ver.message}", ver, refinements)
    hf = tuple(_hf_gain(g) for g in controllers)
    timings["total_s"] = time.perf_counter() - t_start
    return MimoSynthesisResult(True, "success", "every loop synthesized and the MIMO loop verified",
                               tuple(controllers), prefilters, hf, tuple(k + 1 for k in loops_order), tuple(designs),
                               ver, refinements, timings, precompensator)
