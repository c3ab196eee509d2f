"""Time-domain prefilters of the FJR: the least peak torque for an accuracy, and the step envelope.

For a fixed slow controller ``G`` the prefilter alone decides how hard the
robot is driven. Both designs here are linear programmes in the numerator of
``F`` (poles fixed), corrected for what the linear model misses by nonlinear
simulations:

* :func:`effort_prefilter`: the least ``max |u|`` keeping
  ``|sin(8t) - q1(t)| <= e_max`` on the whole horizon, the full robot with
  the composite law started from rest (Table-1 conditions);
  :func:`effort_accuracy_front` repeats it over accuracy targets.
* :func:`step_prefilter`: every unit-step response of a parameter family
  inside the envelope of the step responses of ``Tl`` and ``Tu``, with the
  most room.

Linear model. The composite law makes the robot, linearized about ``q = 0``,
the plant ``P = q1/u0`` of :func:`qftopt.fjr.model.composite_slow_plant`
(fast PD, integral-manifold term and all), so ``q1 = T F r`` with ``T = G P
/ (1 + G P)``; the motor torque follows from ``q1`` by the inverse dynamics
of the linearized robot (it is flat in ``q1``)::

    u = (I J / k) q1'''' + (I + J + J m g L / k) q1'' + m g L q1 .

With the cascade basis of :mod:`qftopt.prefilter.time_domain` (poles fixed,
``F = sum_i n_i B_i``, ``i >= 2``: relative degree >= 2, so that ``u0''``
has no impulse at ``t = 0`` and the simulation from rest is the linear
model's response) ``q1`` and ``u`` are linear in ``n``: exact responses on the
simulator's output grid, then an LP (:func:`qftopt.prefilter.lp.reference_lp`
and :func:`~qftopt.prefilter.lp.envelope_lp`, Clarabel).

Nonlinear correction. The LP sees ``q1 = Y n + dq`` and ``u = U n + du``
with the offsets ``dq, du`` the differences between the nonlinear simulation
of the previous solution and its linear prediction (gravity ``mgL sin q1``,
the law's nonlinear terms); two or three rounds settle them. Every figure
reported comes from a nonlinear simulation of the returned prefilter.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import control
import numpy as np

from qftopt._results import compact_repr
from ..exceptions import InputError, SimulationError
from ..io import _tf_to_dict as _tf_dict
from ..prefilter.lp import envelope_lp, reference_lp
from ..prefilter.time_domain import ReferenceSignal, cascade_prefilter, reference_responses
from ..synthesis.result import Status
from .model import FJRParameters, Sensing, _check_sensing, composite_slow_plant
from .floor import _positive
from .simulate import _time_grid, simulate

__all__ = ["EffortPrefilterResult", "EffortFront", "StepPrefilterResult", "effort_prefilter",
           "effort_accuracy_front", "step_prefilter", "linear_loop", "torque_operator"]

#: The LP aims at ``e_max (1 - E_MARGIN)``: room for the last correction.
E_MARGIN = 2e-3
#: The least-effort LP's second stage: within ``PEAK_SLACK`` (relative) of the least peak torque, the
#: prefilter with the least peak error after ``SETTLE_TIME`` (s). Measured on the front's loop at
#: e_max = 0.323: slack 1e-6 leaves the late error at the bound (0.322, ||e||2 0.426); 1e-3 gives 0.114
#: (0.250); 1e-2 gives 7e-4 (0.153) for 1 % more torque (3557 against 3522 N m).
SETTLE_TIME = 1.0
PEAK_SLACK = 1e-2
#: A step response is "inside" the envelope when its largest excursion is below this (rad).
STEP_TOLERANCE = 1e-3
#: :func:`step_prefilter` stops once the family's worst excursion is below this fraction of
#: :data:`STEP_TOLERANCE`: a 25 % margin is kept for the parameter sets between the simulated ones,
#: and a further round (41 nonlinear simulations, ~4 s) would only polish a margin nobody asked for.
STEP_MARGIN = 0.75




def linear_loop(controller: control.TransferFunction, params: FJRParameters = FJRParameters(), *,
                nominal: FJRParameters = FJRParameters(), sensing: Sensing = "torque") -> control.StateSpace:
    """``T = G P/(1 + G P)`` (state space) with the linearized composite loop ``P`` of the robot ``params``.

    Examples
    --------
    >>> T = linear_loop(control.tf([100.0, 100.0], [0.01, 1.0]))
    >>> bool(np.all(T.poles().real < 0)), T.ninputs
    (True, 1)
    """
    P = composite_slow_plant(params, nominal, sensing=sensing)
    return control.feedback(control.ss(controller) * control.ss(P), 1)


def torque_operator(params: FJRParameters = FJRParameters()) -> np.ndarray:
    """Coefficients ``(m0, m2, m4)`` of ``u = m4 q1'''' + m2 q1'' + m0 q1`` (linearized inverse dynamics).

    Examples
    --------
    >>> torque_operator().round(6).tolist()
    [9.8, 2.098, 0.01]
    """
    p = params
    return np.array([p.mgl, p.I + p.J + p.J * p.mgl / p.k, p.I * p.J / p.k])


def _responses(controller, params, nominal, sensing, poles, t, reference, torque: bool):
    R = reference_responses(linear_loop(controller, params, nominal=nominal, sensing=sensing), poles, t,
                            reference, derivatives=4 if torque else 0)
    Y = R[0, 0].T[:, 2:]                                   # basis B_2 .. B_n (relative degree >= 2)
    if not torque:
        return Y, None
    m0, m2, m4 = torque_operator(params)
    U = (m4 * R[0, 4] + m2 * R[0, 2] + m0 * R[0, 0]).T[:, 2:]
    return Y, U


def _prefilter(coef: np.ndarray, poles: np.ndarray) -> control.TransferFunction:
    return cascade_prefilter(np.concatenate([[0.0, 0.0], coef]), poles)


# ----------------------------------------------------------------------------- least effort
@dataclass(frozen=True)
class EffortPrefilterResult:
    """Result of :func:`effort_prefilter`.

    Attributes
    ----------
    success : bool
        The nonlinear simulation of ``prefilter`` meets ``max |e| <= e_max``.
    status : Status
        ``OPTIMAL`` (target met) or ``INFEASIBLE`` (no pole set met it; the
        least-violating prefilter is returned for inspection).
    message : str
    name : str
    e_max : float
    controller, prefilter : control.TransferFunction
    e2, e_inf, u_inf : float
        Table-1 norms of the nonlinear simulation (sin(8t), from rest).
    lp_peak : float
        The LP's peak torque (linear model plus the last correction).
    poles : tuple of float
        Poles of ``F`` (at ``-p``).
    candidates : tuple of dict
        Every pole set tried: ``spread``, ``e_inf``, ``u_inf``, ``success``.
    time_s : float
    """

    __repr__ = compact_repr

    success: bool
    status: Status
    message: str
    name: str
    e_max: float
    controller: control.TransferFunction
    prefilter: control.TransferFunction
    e2: float
    e_inf: float
    u_inf: float
    lp_peak: float
    poles: tuple
    candidates: tuple = field(default=(), repr=False)
    time_s: float = 0.0

    def to_dict(self) -> dict:
        """The front entry ``{"name", "controller", "prefilter", "e2", "e_inf", "u_inf", ...}``.

        Examples
        --------
        >>> sorted(effort_prefilter(G, 0.3).to_dict())[:3]            # doctest: +SKIP
        ['candidates', 'controller', 'e2']
        """
        return {"name": self.name, "controller": _tf_dict(self.controller), "prefilter": _tf_dict(self.prefilter),
                "e2": self.e2, "e_inf": self.e_inf, "u_inf": self.u_inf, "e_max": self.e_max,
                "success": self.success, "status": self.status.value, "message": self.message,
                "lp_peak": self.lp_peak, "poles": list(self.poles), "candidates": list(self.candidates),
                "time_s": self.time_s}


def _check_e(e_max: Any, what: str = "e_max") -> float:
    return _positive(what, e_max)


def _check_basis(n_poles: Any, slowest: Any) -> None:
    if not (isinstance(n_poles, int) and n_poles >= 3):
        raise InputError(f"n_poles must be an integer >= 3, got {n_poles!r}")
    if not (float(slowest) > 0 and math.isfinite(float(slowest))):
        raise InputError(f"slowest must be finite and > 0 (rad/s), got {slowest!r}")


def _effort_candidate(controller, e_max, poles, kw, corrections):
    """LP + nonlinear corrections for one pole set: ``(F, sim, lp_peak)`` of the best round."""
    t = _time_grid(kw["t_final"])
    r = np.sin(8.0 * t)
    Y, U = _responses(controller, kw["params"], FJRParameters(), kw["sensing"], poles, t,
                      ReferenceSignal(1.0, 8.0), torque=True)
    dq = np.zeros_like(r)
    du = np.zeros_like(r)
    best = None
    for _ in range(corrections + 1):
        out = reference_lp(Y[None], U[None], r, e_max * (1 - E_MARGIN), offsets=(dq[None], du[None]),
                           settle_rows=t >= SETTLE_TIME, peak_slack=PEAK_SLACK)
        if not out.ok:
            break
        F = _prefilter(out.x, poles)
        try:
            sim = simulate(controller, F, "sin8", **kw)
        except SimulationError:
            break
        m = sim.metrics()
        key = (max(m["e_inf"] - e_max, 0.0), m["u_inf"])
        if best is None or key < best[0]:
            best = (key, F, sim, out.value)
        dq, du = sim.q1 - Y @ out.x, sim.u - U @ out.x
        if key[0] == 0.0:
            break
    return best


def effort_prefilter(controller: control.TransferFunction, e_max: float, *, n_poles: int = 12,
                     spreads: Sequence[float] = (4.0, 8.0, 16.0), slowest: float = 2.0,
                     params: FJRParameters = FJRParameters(), sensing: Sensing = "torque",
                     t_final: float = 5.0, corrections: int = 3, name: str | None = None,
                     progress: Callable[[str], None] | None = None) -> EffortPrefilterResult:
    """The prefilter that tracks sin(8t) to ``e_max`` with the least peak torque (nonlinear robot, from rest).

    Parameters
    ----------
    controller : control.TransferFunction
        The slow controller ``G``.
    e_max : float
        Accuracy target ``max_t |sin(8t) - q1(t)|`` on ``[0, t_final]``.
    n_poles : int
        Poles of ``F`` (log-spaced, module docstring).
    spreads : sequence of float
        The fastest pole is ``spread * 8 / e_max``; one LP per spread, the
        best nonlinear result is kept.
    slowest : float
        The slowest pole (rad/s).
    params : FJRParameters
        The robot (default nominal).
    sensing : {"torque", "encoders"}
    t_final : float
    corrections : int
        Nonlinear correction rounds per pole set.
    name : str, optional
    progress : callable, optional

    Returns
    -------
    EffortPrefilterResult

    Raises
    ------
    InputError
        Bad ``e_max``, ``n_poles``, ``slowest`` or ``spreads``.

    Examples
    --------
    >>> G = control.tf([2840.0, 10776.0, 29863.0], [1.0, 50.29, 0.2038])
    >>> res = effort_prefilter(G, 0.323)                          # doctest: +SKIP
    >>> res.success, res.e_inf <= 0.323                           # doctest: +SKIP
    (True, True)
    """
    t0 = time.perf_counter()
    e_max = _check_e(e_max)
    _check_basis(n_poles, slowest)
    _check_sensing(sensing)
    sp = [float(s) for s in spreads]
    if not sp or any(not (s > 0 and math.isfinite(s)) for s in sp):
        raise InputError(f"spreads must be positive numbers, got {list(spreads)}")
    kw = {"params": params, "sensing": sensing, "t_final": float(t_final), "initial": "rest"}
    best, cands = None, []
    for s in sp:
        poles = np.geomspace(float(slowest), max(s * 8.0 / e_max, 2.0 * float(slowest)), n_poles)[::-1]
        got = _effort_candidate(controller, e_max, poles, kw, corrections)
        if got is None:
            cands.append({"spread": s, "success": False, "e_inf": None, "u_inf": None})
            continue
        key, F, sim, lp_peak = got
        cands.append({"spread": s, "success": key[0] == 0.0, "e_inf": key[0] + e_max if key[0] else
                      float(np.max(np.abs(sim.e))), "u_inf": key[1]})
        if progress:
            progress(f"e<={e_max:g}, fastest pole {poles[0]:.4g} rad/s: max|e| {np.max(np.abs(sim.e)):.4g}, "
                     f"max|u| {key[1]:.4g}")
        if best is None or key < best[0]:
            best = (key, F, sim, lp_peak, poles)
    if best is None:
        raise SimulationError(f"no prefilter for e_max = {e_max:g}: every LP failed or every simulation diverged")
    return _effort_result(controller, e_max, best, cands, name, t0)


def _effort_result(controller, e_max, best, cands, name, t0) -> EffortPrefilterResult:
    key, F, sim, lp_peak, poles = best
    m = sim.metrics()
    ok = m["e_inf"] <= e_max
    msg = (f"max|e| = {m['e_inf']:.4g} <= {e_max:g} with max|u| = {m['u_inf']:.4g} N m" if ok else
           f"accuracy target not reached: max|e| = {m['e_inf']:.4g} > e_max = {e_max:g} (best of "
           f"{len(cands)} pole sets)")
    return EffortPrefilterResult(
        success=ok, status=Status.OPTIMAL if ok else Status.INFEASIBLE, message=msg,
        name=name or f"front e<={e_max:g}", e_max=e_max, controller=controller, prefilter=F,
        e2=m["e2"], e_inf=m["e_inf"], u_inf=m["u_inf"], lp_peak=float(lp_peak),
        poles=tuple(float(p) for p in poles), candidates=tuple(cands), time_s=time.perf_counter() - t0)


@dataclass(frozen=True)
class EffortFront:
    """The effort-accuracy front: one :class:`EffortPrefilterResult` per accuracy target.

    Attributes
    ----------
    points : tuple of EffortPrefilterResult
        In the order of the targets.
    time_s : float
    """

    __repr__ = compact_repr

    points: tuple
    time_s: float

    @property
    def success(self) -> bool:
        """Every target met."""
        return all(p.success for p in self.points)

    def plot(self, floor: Any = None, ax: Any = None) -> Any:
        """The front's designs on the effort-accuracy chart, above ``floor`` (a
        :class:`~qftopt.fjr.FloorCurve` or ``(e, u)`` pairs; :func:`qftopt.plotting.plot_effort_accuracy`).

        Examples
        --------
        >>> p = front.plot(curve)  # doctest: +SKIP
        """
        from ..exceptions import InputError
        from ..plotting import plot_effort_accuracy

        rows = [{"name": p.name, "e_inf": p.e_inf, "u_inf": p.u_inf, "kind": "qftopt"}
                for p in self.points if p.success and p.e_inf > 0 and p.u_inf > 0]
        if floor is None:
            raise InputError("EffortFront.plot needs the floor curve (qftopt.fjr.torque_floor_curve) to draw against")
        return plot_effort_accuracy(floor, rows, ax=ax)

    def to_dict(self) -> dict:
        """``{"front": [entry, ...], "success", "time_s"}``.

        Examples
        --------
        >>> EffortFront((), 0.0).to_dict()
        {'front': [], 'success': True, 'time_s': 0.0}
        """
        return {"front": [p.to_dict() for p in self.points], "success": self.success, "time_s": self.time_s}

    def to_markdown(self) -> str:
        """A table: name, target, e2, e_inf, u_inf, fastest pole, status, time.

        Examples
        --------
        >>> print(EffortFront((), 0.0).to_markdown().splitlines()[0])
        | design | e_max | ||e||2 | ||e||inf | ||u||inf | fastest pole (rad/s) | status | time (s) |
        """
        rows = ["| design | e_max | ||e||2 | ||e||inf | ||u||inf | fastest pole (rad/s) | status | time (s) |",
                "|---|---:|---:|---:|---:|---:|---|---:|"]
        for p in self.points:
            rows.append(f"| {p.name} | {p.e_max:g} | {p.e2:.4g} | {p.e_inf:.4g} | {p.u_inf:.4g} | "
                        f"{p.poles[0]:.4g} | {p.status.value} | {p.time_s:.1f} |")
        return "\n".join(rows)


def effort_accuracy_front(controller: control.TransferFunction, targets: Sequence[float], *,
                          progress: Callable[[str], None] | None = None, **kwargs: Any) -> EffortFront:
    """:func:`effort_prefilter` for every accuracy target.

    Parameters
    ----------
    controller : control.TransferFunction
    targets : sequence of float
        Accuracy targets ``e_max``.
    progress : callable, optional
    **kwargs
        Passed to :func:`effort_prefilter`.

    Returns
    -------
    EffortFront

    Examples
    --------
    >>> front = effort_accuracy_front(G, [0.323, 0.041])          # doctest: +SKIP
    >>> [p.e_inf <= p.e_max for p in front.points]                 # doctest: +SKIP
    [True, True]
    """
    t0 = time.perf_counter()
    tg = [_check_e(t, "accuracy target") for t in targets]
    pts = tuple(effort_prefilter(controller, e, progress=progress, **kwargs) for e in tg)
    return EffortFront(pts, time.perf_counter() - t0)


# ----------------------------------------------------------------------------- step envelope
@dataclass(frozen=True)
class StepPrefilterResult:
    """Result of :func:`step_prefilter`.

    Attributes
    ----------
    success : bool
        Every simulated step response is inside the envelope to :data:`STEP_TOLERANCE`.
    status : Status
    message : str
    prefilter : control.TransferFunction or None
    worst_excursion : float
        Largest excursion (rad) outside the envelope over the family (nonlinear simulations).
    excursions : tuple of float
        Per parameter set.
    room : float
        The LP's optimum: the largest excursion (rad) the linear model plus the
        corrections predicts (the envelope has zero width at ``t = 0`` and as
        ``t -> inf``, so it is ``>= 0``).
    poles : tuple of float
    rounds : int
        LP + simulation rounds.
    time_s : float
    """

    __repr__ = compact_repr

    success: bool
    status: Status
    message: str
    prefilter: control.TransferFunction | None
    worst_excursion: float
    excursions: tuple
    room: float
    poles: tuple
    rounds: int
    time_s: float

    def to_dict(self) -> dict:
        """JSON-ready summary.

        Examples
        --------
        >>> StepPrefilterResult(False, Status.INFEASIBLE, "x", None, 1.0, (), 0.0, (), 0, 0.0).to_dict()["prefilter"]
        """
        return {"success": self.success, "status": self.status.value, "message": self.message,
                "prefilter": _tf_dict(self.prefilter) if self.prefilter is not None else None,
                "worst_excursion_rad": self.worst_excursion, "excursions_rad": list(self.excursions),
                "room": self.room, "poles": list(self.poles), "rounds": self.rounds, "time_s": self.time_s}


def step_envelope(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper envelope of the step responses of the paper's ``Tl`` and ``Tu`` at ``t``.

    Examples
    --------
    >>> lo, hi = step_envelope(np.array([0.0, 0.2, 3.0]))
    >>> bool(np.all(lo <= hi)), round(float(hi[-1]), 6)
    (True, 1.0)
    """
    from ..ltie import AcceptableOutput
    from .paper import tolerance_lower, tolerance_upper

    a = AcceptableOutput.step(tolerance_lower()).derivatives(t, 0)[0]
    b = AcceptableOutput.step(tolerance_upper()).derivatives(t, 0)[0]
    return np.minimum(a, b), np.maximum(a, b)


def step_prefilter(controller: control.TransferFunction, parameter_sets: Sequence[FJRParameters], *,
                   n_poles: int = 10, slowest: float = 1.0, fastest: float = 200.0, sensing: Sensing = "torque",
                   t_final: float = 3.0, rounds: int = 3, sim_tol: float = 1e-9,
                   progress: Callable[[str], None] | None = None) -> StepPrefilterResult:
    """A step prefilter putting the unit-step response of every parameter set inside the tolerances.

    ``envelope_lp`` over the linearized loops of all ``parameter_sets``
    (module docstring) minimizing the largest absolute excursion outside the
    envelope of the step responses of ``Tl`` and ``Tu`` (:func:`step_envelope`),
    corrected by the nonlinear step responses. The envelope narrows to zero
    width as ``t -> inf`` (both tolerances have the same poles), so "inside"
    means within :data:`STEP_TOLERANCE` (1e-3 rad, 0.1 % of the step).

    Parameters
    ----------
    controller : control.TransferFunction
    parameter_sets : sequence of FJRParameters
        The family (e.g. the nominal, the box corners and random samples).
    n_poles, slowest, fastest
        Log-spaced poles of ``F`` (rad/s).
    sensing : {"torque", "encoders"}
    t_final : float
        Horizon of the step responses (s).
    rounds : int
        At most this many LP + nonlinear-simulation rounds; the rounds stop early once the worst
        excursion is below ``STEP_MARGIN * STEP_TOLERANCE`` or a round improves it by under 1 %.
    sim_tol : float
        Integrator tolerance of the family simulations.
    progress : callable, optional

    Returns
    -------
    StepPrefilterResult

    Examples
    --------
    >>> res = step_prefilter(G, [FJRParameters()])                # doctest: +SKIP
    >>> res.success                                               # doctest: +SKIP
    True
    """
    t0 = time.perf_counter()
    _check_basis(n_poles, slowest)
    _check_sensing(sensing)
    sets = list(parameter_sets)
    if not sets or not all(isinstance(p, FJRParameters) for p in sets):
        raise InputError("parameter_sets must be a non-empty sequence of FJRParameters")
    if not (float(fastest) > float(slowest)):
        raise InputError(f"fastest ({fastest!r}) must exceed slowest ({slowest!r})")
    poles = np.geomspace(float(slowest), float(fastest), n_poles)[::-1]
    kw = {"sensing": sensing, "t_final": float(t_final), "rtol": sim_tol, "atol": sim_tol}
    t = _time_grid(float(t_final))
    lo, hi = step_envelope(t)
    Y = np.stack([_responses(controller, p, FJRParameters(), sensing, poles, t, ReferenceSignal(1.0, 0.0),
                             torque=False)[0] for p in sets])
    dq = np.zeros(Y.shape[:2])
    best = None
    for k in range(max(1, rounds)):
        out = envelope_lp(Y, lo, hi, offsets=dq, width_floor=1.0)     # absolute excursion (rad)
        if not out.ok:
            break
        F = _prefilter(out.x, poles)
        q1 = _step_family(controller, F, sets, kw, t)
        exc = np.max(np.maximum(np.maximum(q1 - hi, lo - q1), 0.0), axis=1)
        if progress:
            progress(f"step prefilter round {k + 1}: LP room {out.t:+.4f}, worst excursion {exc.max():.3g} rad")
        improved = best is None or exc.max() < 0.99 * best[1].max()
        if best is None or exc.max() < best[1].max():
            best = (F, exc, out.t, k + 1)
        dq = q1 - Y @ out.x
        if exc.max() <= STEP_TOLERANCE * STEP_MARGIN or (k > 0 and not improved):
            break
    return _step_result(best, poles, time.perf_counter() - t0, len(sets))


def _step_family(controller, F, sets, kw, t) -> np.ndarray:
    out = np.full((len(sets), t.size), np.inf)
    for i, p in enumerate(sets):
        try:
            sim = simulate(controller, F, "step", params=p, **kw)
        except SimulationError:
            continue
        out[i] = np.interp(t, sim.t, sim.q1)
    return out


def _step_result(best, poles, elapsed, n_sets) -> StepPrefilterResult:
    if best is None:
        return StepPrefilterResult(False, Status.ERROR, "the envelope LP failed", None, math.inf, (), math.nan,
                                   tuple(poles.tolist()), 0, elapsed)
    F, exc, room, rounds = best
    worst = float(exc.max())
    ok = worst <= STEP_TOLERANCE
    msg = (f"every step response of the {n_sets} parameter sets inside the tolerances "
           f"(largest excursion {worst:.2e} rad <= {STEP_TOLERANCE:g})" if ok else
           f"step responses leave the tolerances by up to {worst:.3g} rad (parameter set {int(np.argmax(exc))})")
    return StepPrefilterResult(ok, Status.OPTIMAL if ok else Status.INFEASIBLE, msg, F, worst,
                               tuple(float(e) for e in exc), float(room), tuple(poles.tolist()), rounds, elapsed)
