"""This accuracy on this reference at the least peak input: :func:`reference_prefilter`.

For a loop ``G`` closed around every plant of a family, the prefilter ``F``
with fixed poles (the cascade basis of :mod:`.time_domain`) that keeps
``|r(t) - y_k(t)| <= e_max`` on ``[0, t_final]`` for every plant ``k``, from
rest (from ``from_time`` on), with the least peak plant input ``max_k max_t |u_k(t)|`` (``u_k = G S_k F
r``): one LP (:func:`.lp.reference_lp`, Clarabel) over the exact responses on
a time grid. The result is checked independently: every plant's closed loop
is simulated again with :func:`control.forced_response` on a uniform grid four
times finer, and those figures are the ones reported.

Plants are rational (the models of a :class:`~qftopt.templates.TemplateSet`
or transfer functions); a pure delay is replaced by its order-6 Padé
approximant, for the design and for the check alike (the result says so).

**Sampled loops.** With a sampled family (a :class:`~qftopt.templates.TemplateSet`
of :class:`~qftopt.zoh.SampledModels`, e.g. the templates of a
:class:`~qftopt.sampled.SampledPlant`, or discrete transfer functions) and a
discrete controller of the same sample time ``T``, the loop at the sampling
instants is an exact discrete-time system (the ZOH equivalents: delays exact,
no Padé), and so is the design: the prefilter ``F(z)`` has the cascade basis in
z of :mod:`.time_domain` (poles ``exp(-p_j T)``), the responses are those of
the sampled closed loops to the sampled reference ``r(k T)`` at the instants
``t_k = k T`` (difference equations), the LP keeps ``|r(t_k) - y_k(t_k)| <=
e_max`` on (at most ``n_t`` of) the instants, and the independent check
simulates every closed loop again by its state-space realization
(python-control, :func:`scipy.signal.dlsim`) at *every* instant up to
``t_final``, tightening the LP while it finds a larger error between the LP's
instants.  What it certifies: the error at the sampling instants, and the peak
plant input exactly (the held input is constant between the instants); the
output between the instants is not checked (:func:`qftopt.hybrid.hybrid_step`
simulates the hybrid loop).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

from typing import TYPE_CHECKING

import numpy as np

from qftopt._results import compact_repr
from .._blas import single_blas_threaded
from ..exceptions import InputError

if TYPE_CHECKING:                     # python-control imports matplotlib.pyplot: import it lazily
    import control
from .lp import reference_lp
from .time_domain import ReferenceSignal, cascade_prefilter, reference_responses

__all__ = ["ReferencePrefilterResult", "reference_prefilter"]

PADE_ORDER = 6


@dataclass(frozen=True)
class ReferencePrefilterResult:
    """Result of :func:`reference_prefilter`.

    Attributes
    ----------
    success : bool
        The independent check meets ``e_max`` for every plant.
    status : str
        ``"optimal"``, ``"infeasible"`` (no prefilter with these poles meets
        ``e_max``; or the check misses it) or the LP's status.
    message : str
    prefilter : control.TransferFunction or None
    e_max : float
    e_inf, u_inf : float
        Worst over the plants of ``max |r - y|`` and ``max |u|`` (the check).
    worst_error_plant, worst_input_plant : int
    lp_peak : float
    poles : tuple of float
    padé : bool
        Whether a delay was replaced by its Padé approximant.
    time_s : float
    signals : dict or None
        The check's signals on (at most 2000 points of) its grid: ``"t"``,
        ``"r"``, ``"y"`` and ``"u"`` (``(n_plants, n_t)``) and ``"from_time"``;
        None when no prefilter was found.
    dt : float or None
        The sample time of a sampled loop (the prefilter is in z, the figures are at the
        sampling instants); ``None``: continuous.
    """

    __repr__ = compact_repr

    success: bool
    status: str
    message: str
    prefilter: control.TransferFunction | None
    e_max: float
    e_inf: float
    u_inf: float
    worst_error_plant: int
    worst_input_plant: int
    lp_peak: float
    poles: tuple
    pade: bool
    time_s: float
    signals: dict | None = field(default=None, repr=False, compare=False)
    dt: float | None = None

    def plot(self, ax: Any = None, *, signal: str = "error") -> Any:
        """The check's ``|r - y|`` of every plant against ``e_max`` (``signal="error"``), or its plant inputs
        ``u`` (``signal="input"``), over time.

        Examples
        --------
        >>> p = res.plot()  # doctest: +SKIP
        """
        if self.signals is None:
            raise InputError(f"this reference-prefilter result ({self.status}) has no signals to plot")
        if signal not in ("error", "input"):
            raise InputError(f"signal must be 'error' or 'input', got {signal!r}")
        from ..plotting import plot_step_family

        sg = self.signals
        if signal == "input":
            p = plot_step_family(sg["t"], sg["u"], ax=ax)
            p.ax.set_ylabel("plant input u")
            p.ax.set_title(f"peak input {self.u_inf:.4g} (plant {self.worst_input_plant})")
            return p
        e = np.abs(sg["r"][None, :] - sg["y"])
        bound = np.where(sg["t"] >= sg["from_time"], self.e_max, np.nan)
        p = plot_step_family(sg["t"], e, upper=bound, ax=ax)
        p.ax.set_ylabel("|r - y|")
        p.ax.set_ylim(0, 2.5 * self.e_max)
        p.ax.set_title(f"tracking error: max {self.e_inf:.4g} against e_max = {self.e_max:g}"
                       + ("" if self.success else " (FAILED)"))
        return p

    def to_dict(self) -> dict:
        """JSON-ready summary.

        Examples
        --------
        >>> r = ReferencePrefilterResult(False, "infeasible", "x", None, 0.1, math.inf, math.inf, -1, -1,
        ...                              math.nan, (), False, 0.0)
        >>> r.to_dict()["prefilter"] is None
        True
        """
        from ..io import _tf_to_dict

        F = self.prefilter
        return {"success": self.success, "status": self.status, "message": self.message,
                "prefilter": None if F is None else _tf_to_dict(F),
                "e_max": self.e_max, "e_inf": self.e_inf, "u_inf": self.u_inf,
                "worst_error_plant": self.worst_error_plant, "worst_input_plant": self.worst_input_plant,
                "lp_peak": self.lp_peak, "poles": list(self.poles), "pade": self.pade, "time_s": self.time_s,
                **({} if self.dt is None else {"dt": float(self.dt)})}


def _plants(plants: Any) -> tuple[list[control.TransferFunction], bool]:
    """Rational transfer functions of the family (delays by Padé) and whether a delay was approximated."""
    import control

    if hasattr(plants, "models"):
        models = plants.models
        if models is None:
            raise InputError("reference_prefilter needs rational plant models; these templates have none "
                             "(build them from an UncertainPlant or give transfer functions)")
        tfs = [models.tf(i) for i in range(len(models))]
        delays = np.asarray(models.delay, float)
    else:
        tfs = list(plants)
        if not tfs or not all(isinstance(p, control.TransferFunction) for p in tfs):
            raise InputError("plants must be a TemplateSet with models or a non-empty sequence of "
                             "control.TransferFunction")
        delays = np.zeros(len(tfs))
    out = []
    for P, d in zip(tfs, delays):
        if d > 0:
            n, m = control.pade(float(d), PADE_ORDER)
            P = P * control.tf(n, m)
        out.append(P)
    return out, bool(np.any(delays > 0))


def _crossover(L: Any) -> float:
    """The largest frequency with ``|L(j w)| >= 1`` on a wide grid (1e-3 rad/s if none)."""
    w = np.geomspace(1e-4, 1e5, 1801)
    mag = np.abs(np.asarray(L(1j * w)).ravel())
    above = np.flatnonzero(mag >= 1.0)
    return float(w[above[-1]]) if above.size else 1e-3


def _default_poles(G: Any, plants: list[Any], n_poles: int) -> np.ndarray:
    """Log-spaced from a hundredth of the slowest to ten times the fastest loop crossover."""
    wc = np.array([_crossover(G * P) for P in plants])
    lo, hi = 0.01 * float(wc.min()), 10.0 * float(wc.max())
    return np.geomspace(lo, max(hi, 4 * lo), n_poles)[::-1]


@single_blas_threaded
def reference_prefilter(plants: Any, controller: control.TransferFunction, e_max: float, *,
                        reference: ReferenceSignal = ReferenceSignal(1.0, 1.0), t_final: float = 10.0,
                        n_t: int = 2000, poles: Sequence[float] | None = None, n_poles: int | None = None,
                        relative_degree: int = 1, from_time: float = 0.0) -> ReferencePrefilterResult:
    """The prefilter with the least peak plant input that tracks ``reference`` to ``e_max`` for every plant.

    Parameters
    ----------
    plants : TemplateSet or sequence of control.TransferFunction
        The family (a TemplateSet's rational models; delays by Padé). A sampled family (a
        TemplateSet of SampledModels, or discrete transfer functions, ``dt = T``) gives a
        prefilter in z (module docstring).
    controller : control.TransferFunction
        ``G``; every closed loop must be stable. Of the family's time base (discrete with
        ``dt = T`` for a sampled family).
    e_max : float
        ``max_t |r(t) - y_k(t)| <= e_max`` for every plant, from rest.
    reference : ReferenceSignal
        A step (``omega = 0``) or ``amplitude sin(omega t)``.
    t_final : float
        Horizon (s).
    n_t : int
        Uniform grid points (plus 60 log-spaced ones near ``t = 0``).
    poles : sequence of float, optional
        Prefilter poles (at ``-p``; ``z = exp(-p T)`` for a sampled loop); default
        log-spaced from a hundredth of the slowest to ten times the fastest loop
        crossover (``|G P_k| = 1``; on ``(0, pi/T)`` for a sampled loop).
    n_poles : int, optional
        Number of default poles: 10 by default; for a sampled loop the default is the largest
        number up to 10 whose poles ``exp(-p T)`` the coefficients of ``F(z)`` can hold (poles that
        crowd near ``z = 1`` are lost by them; the message says how many), and an ``n_poles`` given
        that they cannot hold is an :class:`~qftopt.exceptions.InputError` naming the largest
        that works.
    relative_degree : int
        Least relative degree of ``F`` (``0`` allows a feedthrough).
    from_time : float
        The accuracy is imposed for ``t >= from_time`` (a step cannot be
        followed from ``t = 0``); the peak input counts from ``t = 0``.

    Returns
    -------
    ReferencePrefilterResult

    Raises
    ------
    InputError
        Bad arguments, no rational models, or an unstable closed loop (naming the plant); mixed
        time bases (a continuous controller with a sampled family and the reverse, two sample
        times); a sampled ``t_final`` shorter than 10 periods.

    Examples
    --------
    >>> import control
    >>> plants = [control.tf([k], [1.0, 1.0, 0.0]) for k in (1.0, 2.0)]
    >>> G = control.tf([10.0, 10.0], [0.05, 1.0])
    >>> res = reference_prefilter(plants, G, 0.05, reference=ReferenceSignal(1.0, 0.0), t_final=5.0, from_time=1.0)
    >>> res.success, bool(res.e_inf <= 0.05)
    (True, True)

    The same family sampled at ``T = 0.05`` s under the Tustin image of ``G``: a prefilter in z, the
    error at every sampling instant.

    >>> import qftopt as qft
    >>> zplants = [control.c2d(P, 0.05, "zoh") for P in plants]
    >>> rz = reference_prefilter(zplants, qft.discretize_controller(G, 0.05, "tustin"), 0.05,
    ...                          reference=ReferenceSignal(1.0, 0.0), t_final=5.0, from_time=1.0)
    >>> rz.success, rz.prefilter.dt, bool(rz.e_inf <= 0.05)
    (True, 0.05, True)
    """
    import control

    t0 = time.perf_counter()
    e_max = _check(e_max, t_final, n_t, 10 if n_poles is None else n_poles, relative_degree)
    _check_from(from_time, t_final)
    dt = _timebase(plants, controller)
    if dt is not None:
        return _sampled_reference_prefilter(plants, controller, e_max, reference, float(t_final), n_t, poles, n_poles,
                                            relative_degree, float(from_time), dt, t0)
    tfs, pade = _plants(plants)
    G = controller
    loops_y = [control.feedback(control.ss(G) * control.ss(P), 1) for P in tfs]
    loops_u = [control.feedback(control.ss(G), control.ss(P)) for P in tfs]
    for k, T in enumerate(loops_y):
        if np.max(np.asarray(T.poles()).real) >= 0:
            raise InputError(f"the closed loop of plant {k} is unstable (pole at "
                             f"{complex(T.poles()[np.argmax(T.poles().real)]):.4g}): a prefilter cannot help")
    p = np.asarray(poles, float) if poles is not None else _default_poles(G, tfs, 10 if n_poles is None else n_poles)
    t = np.unique(np.concatenate([np.linspace(0.0, t_final, n_t), np.geomspace(t_final * 1e-6, t_final * 1e-2, 60)]))
    r = reference.values(t)
    Y = np.stack([reference_responses(T, p, t, reference)[0, 0].T for T in loops_y])[:, :, relative_degree:]
    U = np.stack([reference_responses(S, p, t, reference)[0, 0].T for S in loops_u])[:, :, relative_degree:]
    e_lp = e_max * (1 - 1e-3)
    for _ in range(4):        # tighten the LP's bound while the finer check finds a peak between grid points
        out = reference_lp(Y, U, r, e_lp, error_rows=t >= from_time)
        if not out.ok:
            msg = (f"no prefilter with these {p.size} poles keeps |r - y| <= {e_lp:.4g} for all {len(tfs)} "
                   f"plants (LP {out.status})")
            return ReferencePrefilterResult(False, "infeasible" if "infeasible" in out.status else out.status,
                                            msg, None, e_max, math.inf, math.inf, -1, -1, math.nan, tuple(p), pade,
                                            time.perf_counter() - t0)
        F = cascade_prefilter(np.concatenate([np.zeros(relative_degree), out.x]), p)
        res = _checked(F, loops_y, loops_u, reference, (t_final, n_t, from_time), e_max, out.value, p, pade, t0)
        if res.success:
            break
        e_lp *= e_max / res.e_inf * (1 - 1e-3)
    return res


def _checked(F, loops_y, loops_u, reference, grid, e_max, lp_peak, p, pade, t0):
    """Independent check: forced responses on a uniform grid four times finer."""
    import control

    t_final, n_t, from_time = grid
    tc = np.linspace(0.0, t_final, 4 * n_t + 1)
    rc = reference.values(tc)
    on = tc >= from_time
    Fs = control.ss(F)
    ys = np.array([control.forced_response(T * Fs, tc, rc).outputs for T in loops_y])
    us = np.array([control.forced_response(S * Fs, tc, rc).outputs for S in loops_u])
    e = [float(v) for v in np.max(np.abs(rc[None, :] - ys)[:, on], axis=1)]
    u = [float(v) for v in np.max(np.abs(us), axis=1)]
    keep = np.unique(np.linspace(0, tc.size - 1, min(tc.size, 2000)).astype(int))
    signals = {"t": tc[keep], "r": rc[keep], "y": ys[:, keep], "u": us[:, keep], "from_time": from_time}
    ke, ku = int(np.argmax(e)), int(np.argmax(u))
    ok = e[ke] <= e_max
    msg = (f"max|r - y| = {e[ke]:.4g} <= {e_max:g} for all {len(loops_y)} plants with peak input {u[ku]:.4g} "
           f"(plant {ku})" if ok else
           f"the check misses the accuracy: max|r - y| = {e[ke]:.4g} > {e_max:g} (plant {ke})")
    if pade:
        msg += f"; delays by their order-{PADE_ORDER} Pade approximants"
    return ReferencePrefilterResult(ok, "optimal" if ok else "infeasible", msg, F, e_max, e[ke], u[ku], ke, ku,
                                    float(lp_peak), tuple(float(x) for x in p), pade, time.perf_counter() - t0,
                                    signals)


def _check(e_max: Any, t_final: Any, n_t: Any, n_poles: Any, relative_degree: Any) -> float:
    try:
        e = float(e_max)
    except (TypeError, ValueError):
        raise InputError(f"e_max must be a number, got {e_max!r}") from None
    if not (e > 0 and math.isfinite(e)):
        raise InputError(f"e_max must be finite and > 0, got {e_max!r}")
    if not (float(t_final) > 0 and math.isfinite(float(t_final))):
        raise InputError(f"t_final must be finite and > 0, got {t_final!r}")
    if not (isinstance(n_t, int) and n_t >= 10):
        raise InputError(f"n_t must be an integer >= 10, got {n_t!r}")
    if not (isinstance(n_poles, int) and n_poles >= 1):
        raise InputError(f"n_poles must be an integer >= 1, got {n_poles!r}")
    if not (isinstance(relative_degree, int) and relative_degree >= 0):
        raise InputError(f"relative_degree must be an integer >= 0, got {relative_degree!r}")
    return e


def _check_from(from_time: Any, t_final: float) -> None:
    if not (0.0 <= float(from_time) < float(t_final)):
        raise InputError(f"from_time must be in [0, t_final), got {from_time!r}")


# ----------------------------------------------------------------------------- sampled loops
def _timebase(plants: Any, controller: Any) -> float | None:
    """The plants' time base (``None`` or ``T``), the controller checked against it."""
    import control

    from ..timebase import ANY, check_timebase, timebase_of
    from ..verify.discrete import sampled_dt

    if hasattr(plants, "models"):
        dt = sampled_dt(plants)
    else:
        try:
            bases = {timebase_of(P) for P in plants if isinstance(P, control.TransferFunction)} - {ANY}
        except TypeError:
            return None
        if len(bases) > 1:
            dts = sorted("continuous" if b is None else f"dt = {b:g} s" for b in bases)
            raise InputError(f"the plants mix time bases ({', '.join(dts)}): give them all continuous or all "
                             "discrete with one sample time")
        dt = next(iter(bases)) if bases else None
    check_timebase(controller, dt, "controller", "the plants")
    return dt


def _sampled_plants(plants: Any, dt: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(num, den)`` in z of every plant of a sampled family."""
    import control

    if hasattr(plants, "models"):
        models = plants.models
        if models is None or not hasattr(models, "dt"):
            raise InputError("reference_prefilter needs the sampled plants' pulse transfer functions; these "
                             "templates have none (build them with TemplateSet.from_plant of a SampledPlant)")
        tfs = [models.tf(i) for i in range(len(models))]
    else:
        tfs = list(plants)
        if not tfs or not all(isinstance(p, control.TransferFunction) for p in tfs):
            raise InputError("plants must be a TemplateSet with models or a non-empty sequence of "
                             "control.TransferFunction")
    out = []
    for k, P in enumerate(tfs):
        num = np.trim_zeros(np.asarray(P.num[0][0], float), "f")
        den = np.trim_zeros(np.asarray(P.den[0][0], float), "f")
        if num.size > den.size:
            raise InputError(f"plant {k} is not causal (numerator degree {num.size - 1} > denominator degree "
                             f"{den.size - 1} in z)")
        out.append((num if num.size else np.zeros(1), den))
    return out


def _z_crossover(G: tuple, P: tuple, dt: float) -> float:
    """The largest frequency in ``(0, pi/T)`` with ``|G P(exp(j omega T))| >= 1`` (1e-3 rad/s if none)."""
    nyq = math.pi / dt
    w = np.geomspace(min(1e-4, 1e-3 * nyq), 0.999 * nyq, 1801)
    z = np.exp(1j * w * dt)
    with np.errstate(all="ignore"):
        mag = np.abs(np.polyval(G[0], z) * np.polyval(P[0], z) / (np.polyval(G[1], z) * np.polyval(P[1], z)))
    above = np.flatnonzero(mag >= 1.0)
    return float(w[above[-1]]) if above.size else 1e-3


def _sampled_loops(G: tuple, plants: list, dt: float) -> tuple[list, list]:
    """Closed loops in z of every plant, ``(num, den)``: ``T_k = G P/(1 + G P)`` and ``G S_k`` (the input);
    an unstable (``|z| >= 1``) or ill-posed loop is an InputError naming the plant."""
    ng, dg = G
    loops_y, loops_u = [], []
    for k, (npl, dpl) in enumerate(plants):
        char = np.polyadd(np.polymul(dg, dpl), np.polymul(ng, npl))
        char = np.trim_zeros(char, "f")
        if char.size < max(dg.size + dpl.size - 1, 1) or abs(char[0]) <= 1e-12 * np.max(np.abs(char)):
            raise InputError(f"the closed loop of plant {k} is ill-posed (1 + G P = 0 as z -> infinity): it is not "
                             "causal")
        roots = np.roots(char) if char.size > 1 else np.zeros(0)
        if roots.size and np.max(np.abs(roots)) >= 1.0:
            j = int(np.argmax(np.abs(roots)))
            raise InputError(f"the closed loop of plant {k} is unstable (closed-loop pole at z = {complex(roots[j]):.4g}, "
                             f"|z| = {abs(roots[j]):.6g} >= 1): a prefilter cannot help")
        loops_y.append((np.polymul(ng, npl), char))
        loops_u.append((np.polymul(ng, dpl), char))
    return loops_y, loops_u


REPRESENTATION_RTOL = 1e-6


def _representation_error(q: np.ndarray) -> float:
    """How much of the distances ``1 - q_j`` to ``z = 1`` the roots of ``prod (z - q_j)``, expanded to its
    coefficients, lose (relative; the coefficients of a transfer function in z cannot hold poles that
    crowd near ``z = 1``)."""
    if q.size <= 1:
        return 0.0
    d_true = np.sort(1.0 - q)
    d_back = np.sort(np.abs(1.0 - np.roots(np.poly(q))))
    return float(np.max(np.abs(d_back - d_true) / np.maximum(d_true, 1e-300)))


def _check_representable(p: np.ndarray, dt: float, default: Any) -> None:
    """Raise when the poles ``exp(-p dt)`` are not representable by a transfer function in z; ``default(n)``
    gives the default poles of ``n`` (the hint then names the largest ``n`` that is)."""
    from .time_domain import z_poles

    err = _representation_error(z_poles(p, dt))
    if err <= REPRESENTATION_RTOL:
        return
    if default is not None:
        n_ok = max([n for n in range(1, p.size) if _representation_error(z_poles(default(n), dt)) <= REPRESENTATION_RTOL]
                   or [0])
        hint = (f"use n_poles <= {n_ok} over this range ([reference] poles = {n_ok} in a problem file)" if n_ok else
                "give poles= farther from z = 1")
    else:
        hint = "give fewer poles or a narrower range"
    raise InputError(f"the prefilter's {p.size} poles exp(-p T), p = {p.min():.4g} ... {p.max():.4g} rad/s at T = "
                     f"{dt:g} s, crowd near z = 1 (the closest within {1 - math.exp(-p.min() * dt):.3g}) and are not "
                     f"representable by the coefficients of a transfer function in z (their distances to z = 1 come "
                     f"back from the coefficients with a relative error of {err:.3g}): {hint}")


def _sampled_reference_prefilter(plants: Any, controller: Any, e_max: float, reference: ReferenceSignal,
                                 t_final: float, n_t: int, poles: Any, n_poles: int, relative_degree: int,
                                 from_time: float, dt: float, t0: float) -> ReferencePrefilterResult:
    """:func:`reference_prefilter` of a sampled loop (module docstring)."""
    from ..verify.discrete import discrete_coefficients

    n_steps = int(math.floor(t_final / dt + 1e-9))
    if n_steps < 10:
        raise InputError(f"t_final = {t_final:g} s is shorter than 10 sample periods (T = {dt:g} s)")
    G = discrete_coefficients(controller, "controller", dt, "the plants")
    zplants = _sampled_plants(plants, dt)
    loops_y, loops_u = _sampled_loops(G, zplants, dt)
    from .time_domain import _check_poles, cascade_prefilter_z, sampled_reference_responses, z_poles

    note = ""
    if poles is not None:
        p = _check_poles(poles)
        _check_representable(p, dt, None)
    else:
        wc = np.array([_z_crossover(G, P, dt) for P in zplants])
        lo, hi = 0.01 * float(wc.min()), 10.0 * float(wc.max())
        default = lambda n: np.geomspace(lo, max(hi, 4 * lo), n)[::-1]  # noqa: E731
        if n_poles is None:
            n_poles = max([n for n in range(1, 11) if _representation_error(z_poles(default(n), dt))
                           <= REPRESENTATION_RTOL] or [1])
            if n_poles < 10:
                note = (f"; {n_poles} poles (not 10: the coefficients of F(z) cannot hold more of them over "
                        f"[{lo:.4g}, {max(hi, 4 * lo):.4g}] rad/s at T = {dt:g} s)")
        p = default(n_poles)
        _check_representable(p, dt, default)

    t_all = np.arange(n_steps + 1) * dt
    r_all = reference.values(t_all)
    rows = np.unique(np.concatenate([np.rint(np.linspace(0, n_steps, min(n_steps + 1, n_t))).astype(int),
                                     np.arange(min(n_steps + 1, 60))]))
    Y_all = np.stack([sampled_reference_responses(L, p, n_steps, dt, reference).T for L in loops_y])
    U_all = np.stack([sampled_reference_responses(L, p, n_steps, dt, reference).T for L in loops_u])
    e_lp = e_max * (1 - 1e-3)
    res = None
    for _ in range(6):        # tighten the LP while the check finds a larger error between the LP's instants
        Y, U = Y_all[:, rows, relative_degree:], U_all[:, rows, relative_degree:]
        out = reference_lp(Y, U, r_all[rows], e_lp, error_rows=t_all[rows] >= from_time - 1e-12)
        if not out.ok:
            msg = (f"no prefilter with these {p.size} poles keeps |r - y| <= {e_lp:.4g} at the sampling instants "
                   f"(T = {dt:g} s) for all {len(zplants)} plants (LP {out.status}){note}")
            return ReferencePrefilterResult(False, "infeasible" if "infeasible" in out.status else out.status,
                                            msg, None, e_max, math.inf, math.inf, -1, -1, math.nan, tuple(p), False,
                                            time.perf_counter() - t0, dt=dt)
        F = cascade_prefilter_z(np.concatenate([np.zeros(relative_degree), out.x]), p, dt)
        res = _checked_z(F, loops_y, loops_u, (t_all, r_all, from_time), e_max, out.value, p, dt, t0)
        if res.success:
            break
        e_lp *= e_max / res.e_inf * (1 - 1e-3)
    return replace(res, message=res.message + note) if note else res


def _checked_z(F: Any, loops_y: list, loops_u: list, grid: tuple, e_max: float, lp_peak: float, p: np.ndarray,
               dt: float, t0: float) -> ReferencePrefilterResult:
    """Independent check of a sampled design: every closed loop in series with ``F`` realized in state space
    (python-control), all plants in one block-diagonal system simulated by :func:`scipy.signal.dlsim` at every
    sampling instant."""
    import control
    import scipy.linalg
    import scipy.signal

    t, r, from_time = grid
    Fs = control.ss(F)

    def simulate(loops: list) -> np.ndarray:
        blocks = [control.series(Fs, control.ss(control.tf(n, d, dt))) for n, d in loops]
        A = scipy.linalg.block_diag(*[np.asarray(b.A, float) for b in blocks])
        B = np.vstack([np.asarray(b.B, float).reshape(-1, 1) for b in blocks])
        C = scipy.linalg.block_diag(*[np.asarray(b.C, float).reshape(1, -1) for b in blocks])
        D = np.vstack([np.asarray(b.D, float).reshape(1, 1) for b in blocks])
        return scipy.signal.dlsim((A, B, C, D, dt), r.reshape(-1, 1), t)[1].T

    ys, us = simulate(loops_y), simulate(loops_u)
    on = t >= from_time - 1e-12
    e = np.max(np.abs(r[None, :] - ys)[:, on], axis=1)
    u = np.max(np.abs(us), axis=1)
    keep = np.unique(np.linspace(0, t.size - 1, min(t.size, 2000)).astype(int))
    signals = {"t": t[keep], "r": r[keep], "y": ys[:, keep], "u": us[:, keep], "from_time": from_time}
    ke, ku = int(np.argmax(e)), int(np.argmax(u))
    ok = bool(e[ke] <= e_max)
    where = f"at the {t.size} sampling instants (T = {dt:g} s)"
    msg = (f"max|r - y| = {e[ke]:.4g} <= {e_max:g} {where} for all {len(loops_y)} plants with peak input "
           f"{u[ku]:.4g} (plant {ku}; the held input is exact between the instants too, the output is not checked "
           "there: qftopt.hybrid simulates the hybrid loop)" if ok else
           f"the check misses the accuracy: max|r - y| = {e[ke]:.4g} > {e_max:g} {where} (plant {ke})")
    return ReferencePrefilterResult(ok, "optimal" if ok else "infeasible", msg, F, e_max, float(e[ke]), float(u[ku]),
                                    ke, ku, float(lp_peak), tuple(float(x) for x in p), False,
                                    time.perf_counter() - t0, signals, dt)
