"""Closed-loop stability over the whole parameter box by the zero-exclusion principle.

The sampled stability check (:mod:`.stability`) proves the closed loops of
the sampled plants only: a lightly damped plant mode whose frequency is
uncertain, with a controller resonance near it, can make the loop unstable
in a parameter band narrower than the spacing of the samples.  This module
closes that gap in two steps.

**Search** (:func:`search_zero`).  The scaled distance

    d(theta, omega) = |1 + L(j omega, theta)| / (1 + |L(j omega, theta)|),

``L = G P_theta`` (delay included), is 0 exactly where a closed-loop pole
sits on the imaginary axis at ``j omega``.  Its smallest values on the
verification grid (every sampled plant) start local minimizations of ``d^2``
over the normalized parameters and ``log10 omega`` (L-BFGS-B, batched
central differences, like :mod:`.worst_case`).  A point with ``d`` near 0 is
a plant on the stability boundary; plants around it (coordinate and radial
steps of 1e-9 .. 1e-2 of the box) are checked by eigenvalues
(:func:`~.stability.family_stability`), and an unstable one is the
counterexample; the boundary on the segment from a stable sampled plant to
it is located by bisection of the same eigenvalue check.

**Proof** (:func:`prove_box`), for a plant given as an expression, rational
in ``s`` and the parameters, times delays ``exp(-tau s)`` (``tau`` fixed or
uncertain).  The box is connected and the closed-loop characteristic
function ``p(s, theta) = d_G d_P + n_G n_P exp(-tau s)`` depends continuously
on ``theta``; if (a) one plant of the box is stable (a sampled plant, by the
eigenvalue check), (b) ``p(j omega, theta) != 0`` for every ``omega`` in
``[0, inf)`` and ``theta`` in the box, and (c) ``|L(j omega, theta)| <= c < 1``
for ``omega >= omega_hi`` (so the leading coefficient of ``d_P`` does not
vanish, the degree of ``p`` is constant and no root comes from infinity into
the right half-plane, also for a neutral delay loop), then the number of
closed-loop poles in the closed right half-plane is the same (zero) for
every plant of the box.  (b) is proved by branch and bound over boxes of
(parameters, frequency): the coefficients of ``n_P`` and ``d_P`` are
enclosed by interval arithmetic over a parameter box (:mod:`.intervals`),
``p`` by disc arithmetic over ``s = j [omega_a, omega_b]``, and a box is
settled when the disc excludes 0 (with a margin of 1e-10 of the terms'
size for rounding).  The frequency axis is covered entirely: ``[0, omega_lo]``
is one disc around ``s = 0`` (integrators included: ``p(0) = n_G n_P(0)``),
``[omega_lo, omega_hi]`` is cut in log frequency, and ``[omega_hi, inf)`` is
closed by (c) from coefficient bounds valid on the whole end interval.
Boxes that are not settled are split in the coordinate whose interval
alone contributes most to the enclosure's radius, until a deterministic
budget of evaluated boxes (``node_budget``, not a time) is spent.

The verdict is a :class:`BoxStability`: ``"proved"``, ``"violated"`` (an
unstable plant, with its parameters) or ``"sampled"`` (only the sampled
plants are proven, and why: a family given by samples, a plant that is not
an expression of the supported class, or the node budget spent).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ._common import _jsonable_float
from .intervals import Unsupported, delay_disc, disc_add, disc_horner, disc_mul, interval_plant

__all__ = ["BoxStability", "ZeroSearch", "distance", "search_zero", "confirm_unstable", "prove_box",
           "box_stability", "NODE_BUDGET"]

NODE_BUDGET = 20000          # default: boxes of (parameters, frequency) evaluated by the proof
_STARTS = 6                  # local minimizations of the scaled distance
_MAX_ITER = 40               # Levenberg-Marquardt iterations (all starts at once)
_FOUND = 1e-9                # the search stops once every start's scaled distance is below this
_FD_STEP = 1e-7
_CONFIRM_BELOW = 1e-2        # a searched distance below this is checked for a nearby unstable plant
_STEPS = (1e-9, 1e-7, 1e-5, 1e-4, 1e-3, 1e-2)
_ROUNDING = 1e-10            # a disc proves p != 0 if |centre| - radius > this x the terms' size
_TAIL_MAX = 1e8              # the tail [omega_hi, inf) may be pushed up to this x omega_hi ...
_LOW_MIN = 1e-8              # ... and the low end [0, omega_lo] down to this x omega_lo
_DECADE_CELL = 0.5           # initial frequency boxes (decades)
_TINY = 1e-12                # a box narrower than this in every coordinate is not split further


# ------------------------------------------------------------------ result
@dataclass(frozen=True)
class BoxStability:
    """What is known about closed-loop stability over the whole parameter box.

    Attributes
    ----------
    status : {"proved", "violated", "sampled"}
        ``"proved"``: every plant of the box is closed-loop stable (zero
        exclusion, see the module docstring).  ``"violated"``: a plant of the
        box (``counterexample``) is closed-loop unstable.  ``"sampled"``:
        only the sampled plants were proven; ``reason`` says why no more.
    reason : str
        One sentence: how it was proved, or why it was not.
    min_distance : float
        Smallest scaled distance ``|1 + L| / (1 + |L|)`` found (search and
        proof box centres); ``nan`` when not searched.
    at_omega : float
        Its frequency (rad/s).
    at_parameters : dict or None
        Its plant's uncertain parameters.
    counterexample : dict or None
        Uncertain parameters of an unstable plant (``"violated"``).
    counterexample_max_real_pole : float
        Largest real part of its closed-loop poles (``nan`` otherwise).
    boundary : dict or None
        A plant on the stability boundary between a stable sampled plant and
        the counterexample (bisection on the segment).
    nodes, node_budget : int
        Boxes evaluated by the proof, and the budget.
    omega_closed : (float, float)
        The proof's ``omega_lo`` and ``omega_hi``: ``[0, omega_lo]`` and
        ``[omega_hi, inf)`` were closed as whole intervals (``nan``: no proof).
    search_starts, search_evaluations : int
    time_s : float
        Time of the search and the proof (information; no decision depends on it).
    dt : float or None
        The sample time of a sampled family (:mod:`.discrete`): then
        ``counterexample_max_real_pole`` is the counterexample's largest
        closed-loop ``|z|`` minus 1, and there is no proof (only the search).

    Examples
    --------
    >>> BoxStability("sampled", "a family given by samples").proved
    False
    """

    status: str
    reason: str
    min_distance: float = math.nan
    at_omega: float = math.nan
    at_parameters: dict | None = None
    counterexample: dict | None = None
    counterexample_max_real_pole: float = math.nan
    boundary: dict | None = None
    nodes: int = 0
    node_budget: int = 0
    omega_closed: tuple = (math.nan, math.nan)
    search_starts: int = 0
    search_evaluations: int = 0
    time_s: float = 0.0
    dt: float | None = None

    @property
    def proved(self) -> bool:
        """Whether stability is proved for every plant of the box."""
        return self.status == "proved"

    def describe(self) -> str:
        """One sentence for summaries.

        Examples
        --------
        >>> BoxStability("proved", "zero exclusion", nodes=12, node_budget=100).describe()
        'Stability over the box: proved (zero exclusion; 12 of 100 boxes).'
        """
        if self.status == "proved":
            return f"Stability over the box: proved ({self.reason}; {self.nodes} of {self.node_budget} boxes)."
        if self.status == "violated":
            par = ", ".join(f"{k} = {v:.8g}" for k, v in (self.counterexample or {}).items())
            pole = (f"max real pole {self.counterexample_max_real_pole:.3g}" if self.dt is None else
                    f"largest closed-loop |z| {1.0 + self.counterexample_max_real_pole:.6g}")
            return (f"Stability over the box: VIOLATED: the closed loop of the plant {par} is unstable "
                    f"({pole}); {self.reason}.")
        return f"Stability over the box: checked on the sampled plants only ({self.reason})."

    def to_dict(self) -> dict:
        """JSON-ready dict.

        Examples
        --------
        >>> BoxStability("sampled", "no box").to_dict()["status"]
        'sampled'
        """
        def par(p: dict | None) -> dict | None:
            return None if p is None else {k: float(v) for k, v in p.items()}
        return {"status": self.status, "reason": self.reason, "min_distance": _jsonable_float(self.min_distance),
                "at_omega": _jsonable_float(self.at_omega), "at_parameters": par(self.at_parameters),
                "counterexample": par(self.counterexample),
                "counterexample_max_real_pole": _jsonable_float(self.counterexample_max_real_pole),
                "boundary": par(self.boundary), "nodes": int(self.nodes), "node_budget": int(self.node_budget),
                "omega_closed": [_jsonable_float(self.omega_closed[0]), _jsonable_float(self.omega_closed[1])],
                "search_starts": int(self.search_starts), "search_evaluations": int(self.search_evaluations),
                "time_s": float(self.time_s), "dt": self.dt, "text": self.describe()}


@dataclass
class ZeroSearch:
    """Outcome of :func:`search_zero`: the smallest scaled distance found and where."""

    distance: float = math.inf
    theta: np.ndarray | None = None
    omega: float = math.nan
    starts: int = 0
    evaluations: int = 0
    points: list = field(default_factory=list)      # (distance, theta, omega) of every start's best


# ------------------------------------------------------------------ the scaled distance
def _box(plant: Any) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    names = tuple(plant.uncertain_names)
    lo = np.array([plant.bounds[k][0] for k in names], dtype=float)
    hi = np.array([plant.bounds[k][1] for k in names], dtype=float)
    return names, lo, hi


def distance(plant: Any, theta: np.ndarray, omega: np.ndarray, g_eval: Callable) -> np.ndarray:
    """Scaled distance ``|1 + L| / (1 + |L|)`` at rows ``theta`` (uncertain parameters) and ``omega``.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    >>> g = lambda w: np.ones(np.shape(w), complex)
    >>> float(distance(p, np.array([[1.0]]), np.array([0.0]), g)[0])
    1.0
    """
    names = plant.uncertain_names
    theta = np.atleast_2d(theta)
    omega = np.asarray(omega, dtype=float)
    params = {k: theta[:, j] for j, k in enumerate(names)}
    with np.errstate(all="ignore"):
        L = g_eval(omega) * np.asarray(plant.evaluate(1j * omega, params, check_finite=False), dtype=complex)
        d = np.abs(1.0 + L) / (1.0 + np.abs(L))
    return np.where(np.isfinite(d), d, np.where(np.isinf(np.abs(L)), 1.0, np.inf))


def _grid_minima(values: Any, omega: np.ndarray, g_eval: Callable) -> tuple[np.ndarray, np.ndarray]:
    """Per plant, the grid index of its smallest scaled distance and that distance (the responses
    ``values`` as an (n_omega, n_plants) array, or a function of omega evaluated in chunks)."""
    chunk = 200 if callable(values) else omega.size
    iw, dmin = None, None
    for a in range(0, omega.size, chunk):
        w = omega[a:a + chunk]
        P = values(w) if callable(values) else values
        with np.errstate(all="ignore"):
            L = g_eval(w)[:, None] * P
            D = np.abs(1.0 + L) / (1.0 + np.abs(L))
        D = np.where(np.isfinite(D), D, np.inf)
        i = np.argmin(D, axis=0)
        m = D[i, np.arange(D.shape[1])]
        if dmin is None:
            iw, dmin = i + a, m
        else:
            better = m < dmin
            iw, dmin = np.where(better, i + a, iw), np.where(better, m, dmin)
    return iw, dmin


def _grid_starts(iw: np.ndarray, dmin: np.ndarray, Z: np.ndarray, k: int) -> list[tuple[int, int]]:
    """Up to ``k`` (omega index, plant) pairs of smallest distance (each plant at its own minimum
    over the grid), spread out: a start is skipped if an earlier one is within 20 grid points and
    0.25 (normalized) in every parameter."""
    out: list[tuple[int, int]] = []
    for j in np.argsort(dmin, kind="stable"):
        i = int(iw[j])
        if not np.isfinite(dmin[j]):
            break
        if any(abs(i - a) < 20 and (Z.shape[1] == 0 or np.max(np.abs(Z[j] - Z[b])) < 0.25) for a, b in out):
            continue
        out.append((i, int(j)))
        if len(out) >= k:
            break
    return out


def _residual(plant: Any, g_eval: Callable, lo: np.ndarray, span: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``(1 + L) / (1 + |L|)`` as (real, imaginary) rows at normalized points ``X = [z, log10 omega]``."""
    d = lo.size
    names = plant.uncertain_names
    th = lo + X[:, :d] * span
    w = 10.0 ** X[:, d]
    with np.errstate(all="ignore"):
        L = g_eval(w) * np.asarray(plant.evaluate(1j * w, {k: th[:, j] for j, k in enumerate(names)},
                                                  check_finite=False), dtype=complex)
        r = (1.0 + L) / (1.0 + np.abs(L))
    r = np.where(np.isfinite(r), r, 1.0 + 0j)
    return np.stack([r.real, r.imag], axis=1)


def _levenberg_marquardt(res: Callable, x0: np.ndarray, blo: np.ndarray, bhi: np.ndarray, iterations: int
                         ) -> tuple[np.ndarray, np.ndarray, int]:
    """Box-projected Levenberg-Marquardt on the 2-vector residual ``res``, all starts at once.

    ``x0``, ``blo``, ``bhi`` have shape (k, m); returns the best points, their
    residual norms and the number of points evaluated.
    """
    k, m = x0.shape
    x = np.clip(x0, blo, bhi)
    rx = res(x)
    f = np.sum(rx ** 2, axis=1)
    lam = np.full(k, 1e-3)
    evals = k
    eye = np.eye(m)
    for _ in range(iterations):
        if np.all(f < _FOUND ** 2):
            break
        h = np.full((k, m), _FD_STEP)
        xp = np.minimum(x + h, bhi)
        xm = np.maximum(x - h, blo)
        P = (x[:, None, :] + eye[None] * (xp - x)[:, None, :]).reshape(-1, m)
        M = (x[:, None, :] + eye[None] * (xm - x)[:, None, :]).reshape(-1, m)
        R = res(np.vstack([P, M]))
        evals += 2 * k * m
        rp, rm = R[:k * m].reshape(k, m, 2), R[k * m:].reshape(k, m, 2)
        dx = np.where(xp - xm > 0, xp - xm, 1.0)
        J = np.transpose((rp - rm) / dx[:, :, None], (0, 2, 1))          # (k, 2, m)
        JtJ = np.einsum("kim,kin->kmn", J, J)
        g = np.einsum("kim,ki->km", J, rx)
        A = JtJ + lam[:, None, None] * (np.einsum("kmm->km", JtJ)[:, :, None] * eye + 1e-12 * eye)
        try:
            step = -np.linalg.solve(A, g[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            step = -g * 1e-3
        xn = np.clip(x + np.where(np.isfinite(step), step, 0.0), blo, bhi)
        rn = res(xn)
        evals += k
        fn = np.sum(rn ** 2, axis=1)
        better = fn < f
        x = np.where(better[:, None], xn, x)
        rx = np.where(better[:, None], rn, rx)
        f = np.where(better, fn, f)
        lam = np.clip(np.where(better, lam / 3.0, lam * 4.0), 1e-12, 1e12)
    return x, np.sqrt(f), evals


def search_zero(plant: Any, theta_samples: np.ndarray, omega: np.ndarray, values: np.ndarray, g_eval: Callable,
                *, starts: int = _STARTS) -> ZeroSearch:
    """Local minimizations of the scaled distance over (parameters, log omega) from the grid's minima.

    From the ``starts`` smallest (spread-out) values of ``|1 + L| / (1 + |L|)``
    on the grid, a box-projected Levenberg-Marquardt iteration on the
    residual ``(1 + L) / (1 + |L|)`` (two real equations: a zero is a plant
    with a closed-loop pole on the imaginary axis) runs for all starts at
    once, over the normalized parameters and ``log10 omega`` (within a
    decade of the start and the grid's range), with batched central
    differences.

    Parameters
    ----------
    plant : UncertainPlant
    theta_samples : ndarray, shape (n_plants, n_uncertain)
        The sampled plants' uncertain parameters.
    omega : ndarray
        The verification grid (rad/s); the search stays within its range.
    values : ndarray, shape (n_omega, n_plants), or callable
        The sampled plants' responses on the grid (or ``omega -> responses``,
        evaluated in chunks).
    g_eval : callable
        Controller frequency response.
    starts : int
        Local minimizations (from the smallest grid values, spread out).

    Returns
    -------
    ZeroSearch

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)**3", {"k": (1, 10)})
    >>> w = np.logspace(-1, 1, 50); th = np.array([[1.0], [5.0]])
    >>> vals = np.stack([p.evaluate(1j * w, {"k": t[0]}) for t in th], axis=1)
    >>> out = search_zero(p, th, w, vals, lambda om: np.ones(np.shape(om), complex))
    >>> out.distance < 1e-9, round(float(out.theta[0]), 4), round(out.omega, 4)   # k = 8: -1 at sqrt(3)
    (True, 8.0, 1.7321)
    """
    names, lo, hi = _box(plant)
    d = len(names)
    span = np.where(hi > lo, hi - lo, 1.0)
    out = ZeroSearch()
    omega = np.asarray(omega, dtype=float)
    if omega.size == 0:
        return out
    iw, dmin = _grid_minima(values, omega, g_eval)
    Z = (np.asarray(theta_samples, float) - lo) / span if d else np.zeros((dmin.size, 0))
    u_lo, u_hi = math.log10(omega[0]), math.log10(omega[-1])
    j0 = int(np.argmin(dmin))
    out.distance, out.theta, out.omega = float(dmin[j0]), lo + Z[j0] * span, float(omega[iw[j0]])
    st = _grid_starts(iw, dmin, Z, starts)
    if not st:
        return out
    u0 = np.array([math.log10(omega[i]) for i, _ in st])
    x0 = np.column_stack([Z[[j for _, j in st]], u0])
    blo = np.column_stack([np.zeros((len(st), d)), np.maximum(u_lo, u0 - 1.0)])
    bhi = np.column_stack([np.ones((len(st), d)), np.minimum(u_hi, u0 + 1.0)])
    x, dist, evals = _levenberg_marquardt(lambda X: _residual(plant, g_eval, lo, span, X), x0, blo, bhi,
                                          _MAX_ITER)
    out.starts, out.evaluations = len(st), evals
    for q in range(len(st)):
        th, w = lo + x[q, :d] * span, float(10.0 ** x[q, d])
        out.points.append((float(dist[q]), th, w))
        if dist[q] < out.distance:
            out.distance, out.theta, out.omega = float(dist[q]), th, w
    return out


# ------------------------------------------------------------------ confirmation by eigenvalues
def _stability_of(plant: Any, theta: np.ndarray, ctrl: tuple, ref: tuple[float, float], nyquist: bool | None = False
                  ) -> tuple[list, np.ndarray]:
    """Eigenvalue verdicts (True/False/None) and max real poles of plants ``theta`` (rows); ``nyquist``
    as in :func:`~.stability.family_stability` (the Nyquist cross-check of delayed plants)."""
    from .stability import family_stability, plant_rows

    names = plant.uncertain_names
    models = plant.rational_models({k: theta[:, j] for j, k in enumerate(names)})
    if models is None:
        return [None] * theta.shape[0], np.full(theta.shape[0], np.nan)
    st = family_stability(plant_rows(models), ctrl, w_lo=ref[0], w_hi=ref[1], nyquist=nyquist)
    return list(st.status), np.asarray(st.max_real_pole, float)


def confirm_unstable(plant: Any, theta: np.ndarray, anchor: np.ndarray, ctrl: tuple, ref: tuple[float, float]
                     ) -> tuple[np.ndarray, float, np.ndarray | None] | None:
    """An unstable plant near ``theta`` (a near-zero of ``1 + L``), by eigenvalues; None if none is found.

    Plants at coordinate and radial steps (1e-9 .. 1e-2 of the box, from the
    stable ``anchor`` through ``theta``) around ``theta`` are checked; of the
    unstable ones the one with the largest real pole is returned, with that
    pole and a boundary plant on the segment from ``anchor`` (bisection,
    16 points a round, 5 rounds).  The candidates are decided by eigenvalues
    (a delay by its Padé approximant); the one returned also by the Nyquist
    cross-check of :func:`~.stability.family_stability` when it has a delay.

    Returns
    -------
    (theta_unstable, max_real_pole, theta_boundary) or None

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)**3", {"k": (1, 10)})
    >>> th, re, b = confirm_unstable(p, np.array([8.0]), np.array([1.0]), (np.array([1.0]), np.array([1.0])), (0.1, 10))
    >>> bool(th[0] > 8 and re > 0), round(float(b[0]), 3)
    (True, 8.0)
    """
    names, lo, hi = _box(plant)
    d = len(names)
    span = np.where(hi > lo, hi - lo, 1.0)
    z = (np.asarray(theta, float) - lo) / span
    za = (np.asarray(anchor, float) - lo) / span
    cand = [z]
    for h in _STEPS:
        for k in range(d):
            e = np.zeros(d)
            e[k] = h
            cand += [z + e, z - e]
        r = z - za
        nr = np.max(np.abs(r)) if d else 0.0
        if nr > 0:
            cand += [z + h * r / nr, z - h * r / nr]
    Zc = np.unique(np.clip(np.array(cand), 0.0, 1.0), axis=0)
    status, max_re = _stability_of(plant, lo + Zc * span, ctrl, ref)
    bad = sorted((i for i, s in enumerate(status) if s is False),
                 key=lambda q: -(max_re[q] if np.isfinite(max_re[q]) else -np.inf))
    for i in bad[:3]:      # the most unstable first, confirmed with the Nyquist cross-check of a delay
        if _stability_of(plant, (lo + Zc[i] * span)[None, :], ctrl, ref, nyquist=None)[0][0] is False:
            break
    else:
        return None
    zu = Zc[i]
    t_lo, t_hi = 0.0, 1.0
    for _ in range(5):
        t = np.linspace(t_lo, t_hi, 16)
        st, _ = _stability_of(plant, lo + (za + t[:, None] * (zu - za)) * span, ctrl, ref)
        first = next((q for q, s in enumerate(st) if s is False), None)
        if first is None or first == 0:
            break
        t_lo, t_hi = float(t[first - 1]), float(t[first])
    boundary = lo + (za + 0.5 * (t_lo + t_hi) * (zu - za)) * span
    return lo + zu * span, float(max_re[i]), boundary


# ------------------------------------------------------------------ the proof
@dataclass
class _Cells:
    """Boxes of the branch and bound: normalized parameters [zlo, zhi] and frequencies [wlo, whi]."""

    zlo: np.ndarray
    zhi: np.ndarray
    wlo: np.ndarray
    whi: np.ndarray

    def take(self, idx: np.ndarray) -> "_Cells":
        return _Cells(self.zlo[idx], self.zhi[idx], self.wlo[idx], self.whi[idx])

    @staticmethod
    def cat(parts: Sequence["_Cells"]) -> "_Cells":
        return _Cells(*(np.concatenate([getattr(p, a) for p in parts]) for a in ("zlo", "zhi", "wlo", "whi")))

    @property
    def n(self) -> int:
        return self.wlo.size


@dataclass
class _Prover:
    """Evaluation of the enclosures for one plant and controller."""

    plant: Any
    nc: np.ndarray
    dc: np.ndarray
    lo: np.ndarray
    span: np.ndarray

    def theta(self, zlo: np.ndarray, zhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.lo + zlo * self.span, self.lo + zhi * self.span

    def disc_margin(self, zlo: np.ndarray, zhi: np.ndarray, wlo: np.ndarray, whi: np.ndarray) -> np.ndarray:
        """``(|centre| - radius) / size`` of the disc enclosing ``p(j omega, theta)`` on each box
        (> ``_ROUNDING``: p != 0 on the box)."""
        r = interval_plant(self.plant, *self.theta(zlo, zhi))
        s = (0.5j * (wlo + whi), 0.5 * (whi - wlo))
        n = wlo.size
        dp, np_ = disc_horner(r.den, s), disc_horner(r.num, s)
        dg = disc_horner((np.broadcast_to(self.dc, (n, self.dc.size)),) * 2, s)
        ng = disc_horner((np.broadcast_to(self.nc, (n, self.nc.size)),) * 2, s)
        e = delay_disc(wlo, whi, r.tau[0], r.tau[1])
        a = disc_mul(dg, dp)
        b = disc_mul(disc_mul(ng, np_), e)
        p = disc_add(a, b)
        size = np.abs(a[0]) + a[1] + np.abs(b[0]) + b[1]
        with np.errstate(all="ignore"):
            m = (np.abs(p[0]) - p[1]) / size
        return np.where(np.isfinite(m), m, -np.inf)

    def tail_bound(self, zlo: np.ndarray, zhi: np.ndarray, wlo: np.ndarray) -> np.ndarray:
        """A bound on ``|L(j omega, theta)|`` valid for every ``omega >= wlo`` and theta in each box
        (``inf`` where the denominators' leading coefficients may vanish)."""
        r = interval_plant(self.plant, *self.theta(zlo, zhi))
        qn, qd = r.num[0].shape[1] - 1, r.den[0].shape[1] - 1
        qg, qdg = self.nc.size - 1, self.dc.size - 1
        if qn + qg > qd + qdg:
            return np.full(wlo.size, np.inf)

        def upper(lo_: np.ndarray, hi_: np.ndarray) -> np.ndarray:   # sum_k |c_k| w^-k
            a = np.maximum(np.abs(lo_), np.abs(hi_))
            return np.sum(a * wlo[:, None] ** -np.arange(a.shape[1], dtype=float), axis=1)

        def lower(lo_: np.ndarray, hi_: np.ndarray) -> np.ndarray:   # |c_0| - sum_{k>0} |c_k| w^-k
            lead = np.where((lo_[:, 0] <= 0) & (hi_[:, 0] >= 0), 0.0,
                            np.minimum(np.abs(lo_[:, 0]), np.abs(hi_[:, 0])))
            return lead - (upper(lo_, hi_) - np.maximum(np.abs(lo_[:, 0]), np.abs(hi_[:, 0])))

        n = wlo.size
        NC, DC = np.broadcast_to(self.nc, (n, self.nc.size)), np.broadcast_to(self.dc, (n, self.dc.size))
        with np.errstate(all="ignore"):
            den = lower(*r.den) * lower(DC, DC)
            bound = upper(*r.num) * upper(NC, NC) / den * wlo ** float(qn + qg - qd - qdg)
        return np.where((den > 0) & np.isfinite(bound), bound, np.inf)

    def split_dimension(self, c: _Cells) -> np.ndarray:
        """Per box, the coordinate (0..d-1 a parameter, d the frequency) whose interval alone gives
        the widest enclosure (the others at their midpoints)."""
        d = c.zlo.shape[1]
        zm = 0.5 * (c.zlo + c.zhi)
        wm = np.sqrt(c.wlo * c.whi)
        za, zb, wa, wb = [], [], [], []          # one batch: each coordinate alone at full width
        for k in range(d):
            a, b = zm.copy(), zm.copy()
            a[:, k], b[:, k] = c.zlo[:, k], c.zhi[:, k]
            za.append(a), zb.append(b), wa.append(wm), wb.append(wm)
        za.append(zm), zb.append(zm), wa.append(c.wlo), wb.append(c.whi)
        m = self.disc_margin(np.concatenate(za), np.concatenate(zb), np.concatenate(wa), np.concatenate(wb))
        rad = -m.reshape(d + 1, c.n).T
        wide = (c.zhi - c.zlo) > _TINY
        rad[:, :d] = np.where(wide, rad[:, :d], -np.inf)
        rad[:, d] = np.where(c.whi / c.wlo - 1 > _TINY, rad[:, d], -np.inf)
        return np.argmax(rad, axis=1)


def _split(c: _Cells, dim: np.ndarray) -> _Cells:
    """Halve each box in coordinate ``dim`` (the frequency at its geometric midpoint)."""
    d = c.zlo.shape[1]
    a, b = c.take(np.arange(c.n)), c.take(np.arange(c.n))
    a = _Cells(a.zlo.copy(), a.zhi.copy(), a.wlo.copy(), a.whi.copy())
    b = _Cells(b.zlo.copy(), b.zhi.copy(), b.wlo.copy(), b.whi.copy())
    rows = np.arange(c.n)
    par = dim < d
    k = np.where(par, dim, 0)
    mid = 0.5 * (c.zlo[rows, k] + c.zhi[rows, k])
    a.zhi[rows[par], k[par]] = mid[par]
    b.zlo[rows[par], k[par]] = mid[par]
    wm = np.sqrt(c.wlo * c.whi)
    fr = ~par
    a.whi[fr], b.wlo[fr] = wm[fr], wm[fr]
    return _Cells.cat([a, b])


def _split_ends(c: _Cells, kind: str, w_ref: float) -> tuple[_Cells, np.ndarray]:
    """Push a failing tail (low) box further out, or split its widest parameter once the end
    reached its limit; also returns the boxes that cannot be split (mask over the inputs)."""
    d = c.zlo.shape[1]
    if kind == "tail":
        push = c.wlo < _TAIL_MAX * w_ref
        inner = _Cells(c.zlo, c.zhi, c.wlo, 10.0 * c.wlo)
        outer = _Cells(c.zlo, c.zhi, 10.0 * c.wlo, c.whi)
    else:
        push = c.whi > _LOW_MIN * w_ref
        inner = _Cells(c.zlo, c.zhi, 0.01 * c.whi, c.whi)
        outer = _Cells(c.zlo, c.zhi, c.wlo, 0.01 * c.whi)
    width = c.zhi - c.zlo
    can = ~push & (np.max(width, axis=1, initial=0.0) > _TINY) if d else np.zeros(c.n, bool)
    parts = [inner.take(np.flatnonzero(push)), outer.take(np.flatnonzero(push))]
    if np.any(can):
        sub = c.take(np.flatnonzero(can))
        parts.append(_split(sub, np.argmax(sub.zhi - sub.zlo, axis=1)))
    return _Cells.cat(parts), ~push & ~can


@dataclass
class ProofOutcome:
    """Result of :func:`prove_box`."""

    proved: bool
    reason: str
    nodes: int
    omega_closed: tuple
    best_centre: tuple | None = None      # (distance, theta, omega) of the worst unsettled box centre


def prove_box(plant: Any, ctrl: tuple, omega_lo: float, omega_hi: float, *, node_budget: int = NODE_BUDGET
              ) -> ProofOutcome:
    """Branch and bound proof that ``1 + L(j omega, theta) != 0`` on ``[0, inf] x box`` with ``|L(j inf)| < 1``.

    Parameters
    ----------
    plant : UncertainPlant
        An expression plant (:func:`~.intervals.interval_plant`).
    ctrl : (num, den)
        Controller coefficients (proper).
    omega_lo, omega_hi : float
        Initial ends: ``[0, omega_lo]`` and ``[omega_hi, inf)`` are closed as
        whole intervals (pushed out by decades where needed).
    node_budget : int
        Boxes evaluated at most (deterministic).

    Returns
    -------
    ProofOutcome

    Raises
    ------
    Unsupported
        The expression is outside the interval evaluator's class.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 2), "a": (1, 2)})
    >>> out = prove_box(p, (np.array([1.0]), np.array([1.0])), 0.1, 10.0)
    >>> out.proved, out.nodes < 2000
    (True, True)
    """
    names, lo, hi = _box(plant)
    d = len(names)
    span = np.where(hi > lo, hi - lo, 1.0)
    nc, dc = (np.asarray(c, float) for c in ctrl)
    pr = _Prover(plant, nc, dc, lo, span)
    interval_plant(plant, lo[None, :], hi[None, :])       # raises Unsupported early
    edges = np.logspace(math.log10(omega_lo), math.log10(omega_hi),
                        max(2, int(math.ceil(math.log10(omega_hi / omega_lo) / _DECADE_CELL)) + 1))
    z0, z1 = np.zeros((1, d)), np.ones((1, d))
    mid = _Cells(np.repeat(z0, edges.size - 1, 0), np.repeat(z1, edges.size - 1, 0), edges[:-1], edges[1:])
    cells = _Cells.cat([mid, _Cells(z0, z1, np.zeros(1), np.array([omega_lo])),
                        _Cells(z0, z1, np.array([omega_hi]), np.array([math.inf]))])
    nodes, w_lo_min, w_hi_max = 0, omega_lo, omega_hi
    best: tuple | None = None
    while cells.n:
        if nodes + cells.n > node_budget:
            return ProofOutcome(False, f"the node budget of {node_budget} boxes was spent with {cells.n} boxes "
                                f"unsettled ({_where(cells, names)})", nodes, (w_lo_min, w_hi_max), best)
        nodes += cells.n
        tail = np.isinf(cells.whi)
        low = cells.wlo == 0
        reg = ~tail & ~low
        ok = np.zeros(cells.n, bool)
        if np.any(tail):
            t = np.flatnonzero(tail)
            ok[t] = pr.tail_bound(cells.zlo[t], cells.zhi[t], cells.wlo[t]) < 1.0 - 1e-9
        if np.any(~tail):
            f = np.flatnonzero(~tail)
            ok[f] = pr.disc_margin(cells.zlo[f], cells.zhi[f], cells.wlo[f], cells.whi[f]) > _ROUNDING
        w_lo_min = min([w_lo_min] + list(cells.whi[low & ok]))
        w_hi_max = max([w_hi_max] + list(cells.wlo[tail & ok]))
        bad = ~ok
        if not bad.any():
            break
        best = _worst_centre(pr, cells.take(np.flatnonzero(bad & reg)), best)
        if best is not None and best[0] < 1e-9:
            return ProofOutcome(False, f"1 + L vanishes (scaled distance {best[0]:.2g}) at omega = {best[2]:.6g} "
                                "rad/s", nodes, (w_lo_min, w_hi_max), best)
        parts, stuck = [], 0
        for kind, mask in (("tail", bad & tail), ("low", bad & low)):
            if mask.any():
                new, cant = _split_ends(cells.take(np.flatnonzero(mask)), kind,
                                        omega_hi if kind == "tail" else omega_lo)
                parts.append(new)
                stuck += int(cant.sum())
        if np.any(bad & reg):
            sub = cells.take(np.flatnonzero(bad & reg))
            dim = pr.split_dimension(sub)
            z_narrow = np.all((sub.zhi - sub.zlo) <= _TINY, axis=1) if d else np.ones(sub.n, bool)
            f_narrow = sub.whi / sub.wlo - 1 <= _TINY
            cant = z_narrow & f_narrow
            stuck += int(cant.sum())
            keep = np.flatnonzero(~cant)
            parts.append(_split(sub.take(keep), dim[keep]))
        if stuck:
            return ProofOutcome(False, f"{stuck} boxes cannot be settled at the resolution limit "
                                "(1 + L is too close to 0, or a denominator's leading coefficient vanishes, or "
                                f"|L(j inf)| >= 1)", nodes, (w_lo_min, w_hi_max), best)
        cells = _Cells.cat(parts)
    return ProofOutcome(True, "", nodes, (w_lo_min, w_hi_max), best)


def _where(c: _Cells, names: Sequence[str]) -> str:
    """Where the unsettled boxes are: their frequency range and the parameters' thinnest widths."""
    txt = f"omega in [{float(c.wlo.min()):.3g}, {float(c.whi.max()):.3g}] rad/s"
    if names:
        w = (c.zhi - c.zlo).min(axis=0)
        txt += ", thinnest relative widths " + ", ".join(f"{k} {x:.2g}" for k, x in zip(names, w))
    return txt


def _worst_centre(pr: _Prover, c: _Cells, best: tuple | None) -> tuple | None:
    """The smallest scaled distance at the centres of boxes ``c`` (and the previous best)."""
    if c.n == 0:
        return best
    th = pr.lo + 0.5 * (c.zlo + c.zhi) * pr.span
    w = np.sqrt(c.wlo * c.whi)

    def g_eval(om: np.ndarray) -> np.ndarray:
        s = 1j * om
        return np.polyval(pr.nc, s) / np.polyval(pr.dc, s)
    dist = distance(pr.plant, th, w, g_eval)
    i = int(np.argmin(dist))
    if best is None or dist[i] < best[0]:
        return float(dist[i]), th[i], float(w[i])
    return best


# ------------------------------------------------------------------ the whole check
def box_stability(plant: Any, theta_samples: np.ndarray, sample_status: Sequence[Any], omega: np.ndarray,
                  values: np.ndarray, ctrl: tuple, g_eval: Callable, ref: tuple[float, float], *,
                  anchor_index: int = 0, search: bool = True, prove: bool = True,
                  node_budget: int = NODE_BUDGET) -> BoxStability:
    """Search for a plant of the box on the stability boundary, confirm it, else try the proof.

    Parameters
    ----------
    plant : UncertainPlant
    theta_samples : ndarray, shape (n_plants, n_uncertain)
        Uncertain parameters of the sampled plants.
    sample_status : sequence of bool or None
        Their eigenvalue verdicts (all True: the sampled loops are stable).
    omega : ndarray
        Verification grid (rad/s).
    values : ndarray, shape (n_omega, n_plants), or callable
        The sampled plants' responses on it (or ``omega -> responses``).
    ctrl : (num, den)
    g_eval : callable
    ref : (float, float)
        Reference band of the eigenvalue checks (Padé order, Nyquist contour).
    anchor_index : int
        A sampled plant preferred as the stable plant of the proof (the nominal).
    search, prove : bool
    node_budget : int

    Returns
    -------
    BoxStability

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)**3", {"k": (1, 10)})
    >>> w = np.logspace(-1, 1, 50); th = np.array([[1.0], [5.0]])
    >>> vals = np.stack([p.evaluate(1j * w, {"k": t[0]}) for t in th], axis=1)
    >>> ctrl = (np.array([1.0]), np.array([1.0]))
    >>> g = lambda om: np.ones(np.shape(om), complex)
    >>> box_stability(p, th, [True, True], w, vals, ctrl, g, (0.1, 10)).status
    'violated'
    """
    t0 = time.perf_counter()
    stable = [j for j, s in enumerate(sample_status) if s is True]
    if not stable or len(stable) != len(sample_status):
        return BoxStability("sampled", "not every sampled plant is proven stable, so no plant anchors the proof",
                            time_s=time.perf_counter() - t0)
    anchor = anchor_index if anchor_index in stable else stable[0]
    names = plant.uncertain_names
    zs = ZeroSearch()
    if search and names:
        zs = search_zero(plant, theta_samples, omega, values, g_eval)
        if zs.distance < _CONFIRM_BELOW and plant.is_rational:
            found = confirm_unstable(plant, zs.theta, theta_samples[anchor], ctrl, ref)
            if found is not None:
                return _violated(names, found, zs, "found by the search from the grid's smallest |1 + L|",
                                 0, 0, t0)
    common = dict(min_distance=zs.distance, at_omega=zs.omega,
                  at_parameters=None if zs.theta is None else dict(zip(names, map(float, zs.theta))),
                  search_starts=zs.starts, search_evaluations=zs.evaluations, node_budget=int(node_budget))
    if not prove:
        return BoxStability("sampled", "the proof was not requested", time_s=time.perf_counter() - t0, **common)
    try:
        pf = prove_box(plant, ctrl, float(omega[0]), float(omega[-1]), node_budget=node_budget)
    except Unsupported as exc:
        return BoxStability("sampled", f"no proof for this plant model: {exc}", time_s=time.perf_counter() - t0,
                            **common)
    if pf.proved:
        why = (f"zero exclusion: a stable sampled plant, 1 + L != 0 on [0, inf) x the box by interval "
               f"enclosures, [0, {pf.omega_closed[0]:.3g}] and [{pf.omega_closed[1]:.3g}, inf) rad/s closed "
               "as whole intervals, |L| < 1 on the latter")
        return BoxStability("proved", why, nodes=pf.nodes, omega_closed=pf.omega_closed,
                            time_s=time.perf_counter() - t0, **common)
    if pf.best_centre is not None and pf.best_centre[0] < _CONFIRM_BELOW and plant.is_rational:
        found = confirm_unstable(plant, pf.best_centre[1], theta_samples[anchor], ctrl, ref)
        if found is not None:
            return _violated(names, found, zs, "found by the proof's branch and bound", pf.nodes, node_budget, t0)
    if pf.best_centre is not None and pf.best_centre[0] < common["min_distance"]:
        common.update(min_distance=pf.best_centre[0], at_omega=pf.best_centre[2],
                      at_parameters=dict(zip(names, map(float, pf.best_centre[1]))))
    return BoxStability("sampled", f"the proof did not close: {pf.reason}", nodes=pf.nodes,
                        omega_closed=pf.omega_closed, time_s=time.perf_counter() - t0, **common)


def _violated(names: Sequence[str], found: tuple, zs: ZeroSearch, how: str, nodes: int, budget: int,
              t0: float) -> BoxStability:
    th, re, b = found
    return BoxStability("violated", how, min_distance=zs.distance, at_omega=zs.omega,
                        at_parameters=None if zs.theta is None else dict(zip(names, map(float, zs.theta))),
                        counterexample=dict(zip(names, map(float, th))), counterexample_max_real_pole=re,
                        boundary=None if b is None else dict(zip(names, map(float, b))), nodes=nodes,
                        node_budget=int(budget), search_starts=zs.starts, search_evaluations=zs.evaluations,
                        time_s=time.perf_counter() - t0)
