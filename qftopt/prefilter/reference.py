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
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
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
                "lp_peak": self.lp_peak, "poles": list(self.poles), "pade": self.pade, "time_s": self.time_s}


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
                        n_t: int = 2000, poles: Sequence[float] | None = None, n_poles: int = 10,
                        relative_degree: int = 1, from_time: float = 0.0) -> ReferencePrefilterResult:
    """The prefilter with the least peak plant input that tracks ``reference`` to ``e_max`` for every plant.

    Parameters
    ----------
    plants : TemplateSet or sequence of control.TransferFunction
        The family (a TemplateSet's rational models; delays by Padé).
    controller : control.TransferFunction
        ``G``; every closed loop must be stable.
    e_max : float
        ``max_t |r(t) - y_k(t)| <= e_max`` for every plant, from rest.
    reference : ReferenceSignal
        A step (``omega = 0``) or ``amplitude sin(omega t)``.
    t_final : float
        Horizon (s).
    n_t : int
        Uniform grid points (plus 60 log-spaced ones near ``t = 0``).
    poles : sequence of float, optional
        Prefilter poles (at ``-p``); default log-spaced from a hundredth of the
        slowest to ten times the fastest loop crossover (``|G P_k| = 1``).
    n_poles : int
        Number of default poles.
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
        Bad arguments, no rational models, or an unstable closed loop (naming the plant).

    Examples
    --------
    >>> import control
    >>> plants = [control.tf([k], [1.0, 1.0, 0.0]) for k in (1.0, 2.0)]
    >>> G = control.tf([10.0, 10.0], [0.05, 1.0])
    >>> res = reference_prefilter(plants, G, 0.05, reference=ReferenceSignal(1.0, 0.0), t_final=5.0, from_time=1.0)
    >>> res.success, bool(res.e_inf <= 0.05)
    (True, True)
    """
    import control

    t0 = time.perf_counter()
    e_max = _check(e_max, t_final, n_t, n_poles, relative_degree)
    _check_from(from_time, t_final)
    tfs, pade = _plants(plants)
    G = controller
    loops_y = [control.feedback(control.ss(G) * control.ss(P), 1) for P in tfs]
    loops_u = [control.feedback(control.ss(G), control.ss(P)) for P in tfs]
    for k, T in enumerate(loops_y):
        if np.max(np.asarray(T.poles()).real) >= 0:
            raise InputError(f"the closed loop of plant {k} is unstable (pole at "
                             f"{complex(T.poles()[np.argmax(T.poles().real)]):.4g}): a prefilter cannot help")
    p = np.asarray(poles, float) if poles is not None else _default_poles(G, tfs, n_poles)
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
