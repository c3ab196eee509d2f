"""The worst plant of the box: local maximization of a spec's margin over (parameters, frequency).

A finite plant set, however dense, misses the parameter values between its
points.  From the worst points of the sampled set (the refined peaks of each
spec) this module runs a bounded local maximization of the spec's margin
over the uncertain parameters (normalized to ``[0, 1]``) and ``log10 omega``
(within a decade of the start and inside the spec's band): SciPy's L-BFGS-B
on a smooth objective whose value and central-difference gradient come from
one vectorized evaluation of the plant (``2 n + 1`` points).

* closed-loop specs: ``margin(theta, omega)`` of one plant;
* tracking with a prefilter: the larger of the excesses over ``|Tu|`` and
  under ``|Tl|`` of one plant;
* a tracking spread (no prefilter) is a difference between two plants:
  ``t(theta_1, omega) - t(theta_2, omega) - delta(omega)`` with
  ``t = 20 log10 |T|``, maximized over both plants at once, so that its
  maximum and its minimum are searched separately;
* the limits ``omega -> 0`` / ``inf`` of a spec without a band are searched
  over the parameters alone, at a frequency far below (above) every scale.

Every parameter point the search visits is kept, so that the caller checks
the closed-loop stability of each.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["SearchStart", "SearchOutcome", "search_box"]

_FD_STEP = 1e-6
_MAX_ITER = 60
_WINDOW_DECADES = 1.0


@dataclass(frozen=True)
class SearchStart:
    """Where a local search begins: parameters (one plant, or two for a spread) and frequency."""

    theta: np.ndarray                 # uncertain parameters of the (largest-|T|) plant
    omega: float
    theta_low: np.ndarray | None = None
    fixed_omega: bool = False         # a limit: search the parameters only


@dataclass
class SearchOutcome:
    """Best point found by each start, and what the search cost."""

    margin_db: list = field(default_factory=list)
    omega: list = field(default_factory=list)
    theta: list = field(default_factory=list)
    theta_low: list = field(default_factory=list)
    visited: list = field(default_factory=list)
    evaluations: int = 0
    starts: int = 0
    time_s: float = 0.0


class _Objective:
    """Margin of one spec as a function of normalized (parameters, log omega), vectorized."""

    def __init__(self, plant: Any, spec: Any, g_eval: Callable, f_eval: Callable | None, start: SearchStart,
                 band: tuple[float, float]):
        self.plant, self.spec, self.g_eval, self.f_eval = plant, spec, g_eval, f_eval
        names = plant.uncertain_names
        self.names = names
        self.lo = np.array([plant.bounds[k][0] for k in names])
        self.hi = np.array([plant.bounds[k][1] for k in names])
        self.d = len(names)
        self.spread = start.theta_low is not None
        self.fixed = start.fixed_omega
        self.omega0 = float(start.omega)
        u0 = math.log10(start.omega)
        blo, bhi = (math.log10(band[0]), math.log10(band[1]))
        self.u_bounds = (max(blo, u0 - _WINDOW_DECADES), min(bhi, u0 + _WINDOW_DECADES))
        self.evaluations = 0

    # layout: [z (d), z_low (d if spread), u (unless fixed)]
    def x0(self, start: SearchStart) -> np.ndarray:
        z = (np.asarray(start.theta, float) - self.lo) / np.where(self.hi > self.lo, self.hi - self.lo, 1.0)
        parts = [z] + ([(np.asarray(start.theta_low, float) - self.lo) / np.where(self.hi > self.lo,
                                                                                   self.hi - self.lo, 1.0)]
                       if self.spread else [])
        if not self.fixed:
            parts.append([math.log10(start.omega)])
        return np.clip(np.concatenate([np.atleast_1d(p) for p in parts]), *zip(*self.bounds()))

    def bounds(self) -> list[tuple[float, float]]:
        b = [(0.0, 1.0)] * (self.d * (2 if self.spread else 1))
        return b + ([] if self.fixed else [self.u_bounds])

    def decode(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        X = np.atleast_2d(X)
        th = self.lo + X[:, :self.d] * (self.hi - self.lo)
        th_low = self.lo + X[:, self.d:2 * self.d] * (self.hi - self.lo) if self.spread else None
        om = np.full(X.shape[0], self.omega0) if self.fixed else 10.0 ** X[:, -1]
        return th, th_low, om

    def _response(self, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        params = {k: theta[:, j] for j, k in enumerate(self.names)}
        with np.errstate(all="ignore"):
            return np.asarray(self.plant.evaluate(1j * omega, params, check_finite=False), dtype=complex)

    def values(self, X: np.ndarray) -> np.ndarray:
        """Margin (dB) at every row of ``X`` (``-inf`` where undefined)."""
        th, th_low, om = self.decode(X)
        self.evaluations += X.shape[0] * (2 if self.spread else 1)
        G = self.g_eval(om)
        P = self._response(th, om)
        with np.errstate(all="ignore"):
            if self.spread:
                P2 = self._response(th_low, om)
                L1, L2 = G * P, G * P2
                t1 = 20 * np.log10(np.abs(L1 / (1 + L1)))
                t2 = 20 * np.log10(np.abs(L2 / (1 + L2)))
                v = t1 - t2 - self.spec.delta_db(om)
            else:
                F = None if self.f_eval is None else self.f_eval(om)[:, None]
                from ..specs import Tracking, TrackingError

                if isinstance(self.spec, TrackingError):
                    ref = None
                    if F is None:   # the nominal closed loop at these frequencies
                        L0 = G * np.asarray(self.plant.evaluate(1j * om, check_finite=False), dtype=complex)
                        ref = L0 / (1.0 + L0)
                    v = np.asarray(self.spec.margin_db(om, (G * P)[:, None], prefilter=F, reference=ref),
                                   dtype=float)[:, 0]
                else:
                    v = np.asarray(self.spec.margin_db(om, (G * P)[:, None], P[:, None], G[:, None],
                                                       F if isinstance(self.spec, Tracking) else None),
                                   dtype=float)[:, 0]
        return np.where(np.isnan(v), -np.inf, v)

    def value_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """Value and central-difference gradient at ``x`` from one batched evaluation."""
        n = x.size
        b = np.array(self.bounds())
        h = np.full(n, _FD_STEP)
        xp = np.minimum(x + h, b[:, 1])
        xm = np.maximum(x - h, b[:, 0])
        X = np.vstack([x, x + np.diag(xp - x), x + np.diag(xm - x)])
        v = self.values(X)
        f0 = v[0]
        dx = xp - xm
        with np.errstate(invalid="ignore"):
            g = np.where(dx > 0, (v[1:n + 1] - v[n + 1:]) / np.where(dx > 0, dx, 1.0), 0.0)
        g = np.where(np.isfinite(g), g, 0.0)
        return float(f0), g


def _run(obj: _Objective, start: SearchStart) -> tuple[float, np.ndarray, list[np.ndarray]]:
    """One L-BFGS-B maximization; returns the best value, its point and the iterates."""
    from scipy.optimize import minimize

    x0 = obj.x0(start)
    seen: list[np.ndarray] = [x0.copy()]
    best = [-np.inf, x0.copy()]

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        f, g = obj.value_and_gradient(x)
        seen.append(x.copy())
        if f > best[0]:
            best[0], best[1] = f, x.copy()
        if not np.isfinite(f):
            return (1e30 if f < 0 else -1e30), np.zeros_like(x)
        return -f, -g

    with np.errstate(all="ignore"):
        minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=obj.bounds(),
                 options={"maxiter": _MAX_ITER, "ftol": 1e-13, "gtol": 1e-9})
    return float(best[0]), best[1], seen


def search_box(plant: Any, spec: Any, starts: Sequence[SearchStart], g_eval: Callable, f_eval: Callable | None,
               band: tuple[float, float], *, time_budget_s: float = math.inf) -> SearchOutcome:
    """Local maximizations of ``spec``'s margin over the box of ``plant`` from each start.

    Parameters
    ----------
    plant : UncertainPlant
    spec : Spec
    starts : sequence of SearchStart
        Points of the sampled set where the margin is locally worst.
    g_eval, f_eval : callable
        Controller and prefilter frequency responses, ``omega -> complex``.
    band : (float, float)
        Frequencies the search may visit (rad/s).
    time_budget_s : float
        Starts not yet run when the budget is spent are skipped.

    Returns
    -------
    SearchOutcome
        Per start: the best margin, its frequency and parameters; all visited
        parameter points (rows over the uncertain parameters).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s**2 + 0.02*w*s + w**2)", {"k": (1, 2), "w": (1, 3)})
    >>> g = lambda om: np.full(np.shape(om), 0.5 + 0j)
    >>> out = search_box(p, qft.RobustStability(1.0), [SearchStart(np.array([2.0, 2.0]), 2.0)], g, None, (0.1, 10))
    >>> bool(out.margin_db[0] > 20), round(float(out.theta[0][0]), 3)      # the resonance at k = 2
    (True, 2.0)
    """
    out = SearchOutcome()
    t0 = time.perf_counter()
    if not plant.uncertain_names:
        return out
    for st in starts:
        if time.perf_counter() - t0 > time_budget_s:
            break
        obj = _Objective(plant, spec, g_eval, f_eval, st, band)
        val, x, seen = _run(obj, st)
        th, th_low, om = obj.decode(x)
        out.margin_db.append(val)
        out.omega.append(float(om[0]))
        out.theta.append(th[0])
        out.theta_low.append(None if th_low is None else th_low[0])
        for X in seen:
            a, b, _ = obj.decode(X)
            out.visited.append(a[0])
            if b is not None:
                out.visited.append(b[0])
        out.evaluations += obj.evaluations
        out.starts += 1
    out.time_s = time.perf_counter() - t0
    return out
