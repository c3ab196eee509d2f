"""The synthesis problem, backend-neutral: constraints on the complex loop values.

A :class:`DesignProblem` turns templates, specs and a controller structure
into smooth inequalities on the controller parameters, written directly on the
loop values ``L_k(j w) = G(j w) P_k(j w)`` (no bound discretization):

* closed-loop bounds ``|N_k / (1 + L_k)| <= W`` (``N`` = ``L``, ``1``, ``P``
  or ``G``) as ``20 log10 |N_k| - 10 log10 |1 + L_k|^2 - 20 log10 W <= 0``
  with ``|1 + L|^2 = 1 + 2 |L| cos(arg L) + |L|^2``: the constraint value is the
  spec's margin in dB, so constraints are scaled alike;
* tracking as ``t_k <= t_max``, ``t_k >= t_min``, ``t_max - t_min <= delta``
  with ``t_k = 20 log10 |T_k|`` and two auxiliary variables per frequency
  (``O(n)`` constraints, not ``O(n^2)`` pairs);
* closed-loop stability of every plant with a rational model (delays by a
  Padé approximant): the first column of the fraction-free Routh array of the
  characteristic polynomial ``den_G den_P + num_G num_P`` is positive, after
  the shift ``s -> s - sigma`` (poles left of ``-sigma``) and a frequency
  scaling.

Specs are imposed on a *constraint pool*: the design frequencies and a dense
log grid over each spec's band (robust stability everywhere), times every
template plant. Backends solve over an *active subset* of the pool that
:func:`qftopt.synthesis.synthesize` grows (cutting planes) until the whole pool
is satisfied; :meth:`DesignProblem.margins` evaluates the whole pool with
numpy.

The formulas take an ``ops`` namespace so that numpy and CasADi share them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .bilinear import (BilinearRows, bilinear_closed_loop_db, denominator_sq, denominator_sq_derivatives, numerator_sq,
                       numerator_sq_derivatives)
from .controllers import ControllerStructure
from .exceptions import InputError, SpecError
from .specs import ClosedLoopBound, RobustStability, Spec, Tracking, TrackingError
from .templates import TemplateSet
from .verify import log_grid

__all__ = ["ConstraintPool", "DesignProblem", "OBJECTIVES", "routh_first_column", "shift_scale_matrix",
           "tracking_backoff", "tracking_scale", "weight_rows", "point_weights", "RollOff", "is_bilinear",
           "pool_bilinear"]

OBJECTIVES = ("hf_gain", "crossover", "noise")
DB = 20.0 / math.log(10.0)
_NUMERATOR = {"L": (1.0, 0.0, 0.0), "1": (0.0, 0.0, 0.0), "P": (0.0, 1.0, 0.0), "G": (0.0, 0.0, 1.0)}


# ----------------------------------------------------------------------------- pool
@dataclass(frozen=True, eq=False)
class ConstraintPool:
    """Frequencies x plants on which the specs are imposed.

    Attributes
    ----------
    omega : ndarray, shape (n_w,)
        Sorted frequencies (rad/s): the design frequencies and the dense grid.
    is_design : ndarray of bool, shape (n_w,)
    log_mag, phase : ndarray, shape (n_w, n_p)
        ``ln |P|`` and a phase of ``P`` (radians) of every plant.
    applies : list of ndarray of bool, shape (n_w,)
        Where each spec is imposed.
    weight_log : list of ndarray or None
        ``ln W`` of each closed-loop spec on ``omega`` (``None`` for tracking).
    delta_db : list of ndarray or None
        Allowed tracking spread (dB) on ``omega`` (``None`` for other specs).
    extra_specs : tuple of Spec
        Rows the pool adds to the problem's specs (:class:`RollOff`); their
        ``applies``, ``weight_log`` and ``delta_db`` come last.
    bilinear : tuple or None
        Per spec, the :class:`~qftopt.bilinear.BilinearRows` of a
        :class:`~qftopt.bilinear.BilinearBound` on ``omega`` x plants (``alpha = 1,
        beta = 0`` where it does not apply; ``delta = 1`` there for a general
        denominator), ``None`` for other specs; ``None`` when no spec is bilinear.
    """

    omega: np.ndarray
    is_design: np.ndarray
    log_mag: np.ndarray
    phase: np.ndarray
    applies: list
    weight_log: list
    delta_db: list
    extra_specs: tuple = ()
    bilinear: tuple | None = None

    @property
    def n_omega(self) -> int:
        return self.omega.size

    @property
    def n_plants(self) -> int:
        return self.log_mag.shape[1]


class RollOff(RobustStability):
    """``|L_k / (1 + L_k)| <= 0.5`` at the top of the pool's grid, for every plant: the loop
    crosses over inside the pool (``|L| <= 1`` there).

    Without it, when no loop of a structure meets a band-less spec inside the
    pool, the cheapest pool-feasible controller is one whose crossover lies
    above the pool, where no row sees it: each refinement adds the frequency
    that verification finds, and the next solve moves the crossover further
    up.  Beyond the pool (a decade above every controller root and every
    design frequency) a strictly proper loop only falls.

    Examples
    --------
    >>> RollOff().describe()
    'roll_off: |L/(1+L)| <= 0.5 at the highest pool frequency (the loop must cross over inside the pool)'
    """

    kind = "roll_off"

    def __init__(self, bound: float = 0.5, omega: Any = None):
        super().__init__(bound, omega)

    def describe(self) -> str:
        return (f"roll_off: |L/(1+L)| <= {self.bound.value:g} at the highest pool frequency "
                "(the loop must cross over inside the pool)")


def build_pool(templates: TemplateSet, specs: Sequence[Spec], *, per_decade: float = 40.0,
               extra_omega: Any = None, wide_per_decade: float | None = None,
               wide_decades: float = 3.0, roll_off: bool = False) -> ConstraintPool:
    """Constraint pool of a problem (design frequencies + log grids, all plants).

    The grid holds ``per_decade`` points a decade from a decade below to a
    decade above the design frequencies and, when some spec has no band
    (it holds on the whole axis), ``wide_per_decade`` (default
    ``per_decade``) points a decade out to ``wide_decades`` (3) decades
    beyond them: a decade past the controller roots' search range
    (``root_range``, ``[0.01 min(omega), 10 max(omega)]``), so that an
    optimizer that parks a root at the edge of its range still sees the
    loop it makes there.  ``extra_omega`` are added (counterexamples of a
    failed verification).  ``roll_off`` adds the :class:`RollOff` rows at
    the highest pool frequency (for loops that are strictly proper).

    A sampled template set (``dt = T``): the grids are laid out in ``nu = warp(omega, T)``
    (as dense near the Nyquist frequency, in the variable of the controller's roots, as at
    low frequency), end at ``POOL_TOP pi/T`` (:mod:`qftopt.synthesis.discrete`) and are mapped
    back to ``omega``; ``extra_omega`` beyond that end is moved to it; no roll-off rows (the
    pool reaches the Nyquist frequency).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
    >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)
    >>> pool = build_pool(ts, [qft.RobustStability(1.2)], per_decade=10)
    >>> pool.n_plants, bool(pool.is_design.sum() == 3)
    (3, True)
    """
    from .synthesis.discrete import from_plane, pool_top, templates_dt, to_plane

    design = np.asarray(templates.omega, dtype=float)
    # a sampled set: the grids are laid out in nu = warp(omega, T) and end at POOL_TOP pi/T
    dt = templates_dt(templates)
    plane = to_plane(design, dt)
    top_plane = np.inf if dt is None else float(to_plane(pool_top(dt), dt))
    try:
        dense = log_grid(plane, per_decade)
        dense = dense[dense < top_plane]
        templates.response(from_plane(dense[:1], dt))
    except InputError:
        dense = np.zeros(0)  # frequency-response data: design frequencies only
    top = dense[-1] if dense.size else None
    if dense.size and any(spec.omega is None for spec in specs) and wide_decades > 1:
        wpd = per_decade if wide_per_decade is None else wide_per_decade
        lo, hi = np.log10(plane.min()) - wide_decades, np.log10(plane.max()) + wide_decades
        wide = np.logspace(lo, hi, int(np.ceil(wpd * (hi - lo))) + 1)
        if dt is not None:      # a band-less spec holds up to pi/T: the grid reaches the pool's top
            hi = np.log10(top_plane)
            wide = np.logspace(lo, hi, int(np.ceil(wpd * (hi - lo))) + 1)
        dense = np.union1d(dense, wide[(wide < dense[0]) | (wide > dense[-1])])
        top = wide[-1]
    dense = from_plane(dense, dt)
    top = None if top is None else float(from_plane(top, dt))
    if extra_omega is not None:
        extra = np.asarray(extra_omega, dtype=float)
        dense = np.union1d(dense, extra if dt is None else np.minimum(extra, pool_top(dt)))
    omega = np.union1d(design, dense)
    is_design = np.isin(omega, design)
    vals = np.empty((omega.size, templates.n_plants), dtype=complex)
    vals[is_design] = templates.values[[templates.index_of(w) for w in omega[is_design]]]
    if np.any(~is_design):
        vals[~is_design] = templates.response(omega[~is_design])
    if not np.all(np.isfinite(vals)) or np.any(vals == 0):
        k = np.argwhere(~np.isfinite(vals) | (vals == 0))[0]
        raise InputError(f"plant {k[1]} has a zero or infinite response at omega = {omega[k[0]]:g} rad/s")
    # continuous phases along omega, consistent with the template phases at the design frequencies
    ph = np.unwrap(np.angle(vals), axis=0)
    i0 = int(np.flatnonzero(is_design)[0])
    ref = np.radians(templates.phase_deg[templates.index_of(omega[i0])])
    ph += 2 * np.pi * np.round((ref - ph[i0]) / (2 * np.pi))[None, :]
    applies, wlog, delta, bil = [], [], [], []
    # (a sampled pool reaches the Nyquist frequency: there is no frequency above it for a crossover to hide at)
    extra = (RollOff(),) if roll_off and dt is None and dense.size and any(spec.omega is None for spec in specs) \
        else ()
    for spec in list(specs) + list(extra):
        if isinstance(spec, RollOff):
            m = np.isclose(omega, top, rtol=1e-12, atol=0.0)
        elif spec.omega is None:
            m = np.ones(omega.size, dtype=bool)
        else:
            m = spec.applies(omega, design=False) | spec.applies(omega, design=True)
        applies.append(m)
        if isinstance(spec, Tracking):
            d = np.full(omega.size, np.nan)
            d[m] = spec.delta_db(omega[m])
            delta.append(d)
            wlog.append(None)
        elif isinstance(spec, TrackingError):
            # |T_k/T_0 - 1| = |P_k/P_0 - 1| |S_k| <= e: a sensitivity row with the per-plant weight
            # e / |P_k/P_0 - 1| (the nominal is unconstrained)
            w = np.full((omega.size, vals.shape[1]), np.nan)
            dev = np.abs(vals[m] / vals[m][:, [templates.nominal_index]] - 1.0)
            with np.errstate(divide="ignore"):
                w[m] = np.log(spec.weight(omega[m]))[:, None] - np.log(np.maximum(dev, 1e-300))
            wlog.append(np.minimum(w, 690.0))
            delta.append(None)
        elif getattr(spec, "bilinear_like", False):
            # |alpha_k| / |1 + L_k| <= W (a WeightedSensitivity): a sensitivity row with the per-plant weight
            # W / |alpha_k|, as TrackingError's
            w = np.full((omega.size, vals.shape[1]), np.nan)
            if np.any(m):
                a, _ = spec.coefficients_at(omega[m], vals.shape[1])
                with np.errstate(divide="ignore"):
                    w[m] = np.log(spec.weight(omega[m]))[:, None] - np.log(np.maximum(np.abs(a), 1e-300))
            wlog.append(np.minimum(w, 690.0))
            delta.append(None)
        elif isinstance(spec, ClosedLoopBound) and spec.numerator == "AB":
            # |(alpha + beta L)/(1 + L)| <= W: the coefficients at the pool points where it applies
            w = np.full(omega.size, np.nan)
            w[m] = np.log(spec.weight(omega[m]))
            wlog.append(w)
            delta.append(None)
            a = np.ones(vals.shape, dtype=complex)
            b = np.zeros(vals.shape, dtype=complex)
            dlt = None
            if np.any(m):
                a[m], b[m], dm = spec.coefficients_at(omega[m], vals.shape[1], with_delta=True)
                if dm is not None:      # a general denominator 1 + delta L (delta = 1 where it does not apply)
                    dlt = np.ones(vals.shape, dtype=complex)
                    dlt[m] = dm
            bil.append(BilinearRows(a, b, spec.worst_phase, dlt))
            continue
        elif isinstance(spec, ClosedLoopBound):
            w = np.full(omega.size, np.nan)
            w[m] = np.log(spec.weight(omega[m]))
            wlog.append(w)
            delta.append(None)
        else:
            raise SpecError(f"synthesis does not support spec kind {spec.kind!r}")
        bil.append(None)
    return ConstraintPool(omega, is_design, np.log(np.abs(vals)), ph, applies, wlog, delta, extra,
                          tuple(bil) if any(b is not None for b in bil) else None)


def weight_rows(wl: np.ndarray, rows: Any, cols: Any = None) -> np.ndarray:
    """``ln W`` of a closed-loop spec at pool rows ``rows``, broadcastable to (rows, plants): a
    weight per frequency (shape (n_w,)) or per frequency and plant (shape (n_w, n_p),
    :class:`~qftopt.specs.TrackingError`), restricted to the plant columns ``cols``.

    Examples
    --------
    >>> weight_rows(np.array([1.0, 2.0]), [1]).tolist(), weight_rows(np.ones((2, 3)), [0], [2]).shape
    ([[2.0]], (1, 1))
    """
    wl = np.asarray(wl)
    if wl.ndim == 1:
        return wl[rows][:, None]
    out = wl[rows]
    return out if cols is None else out[:, np.asarray(cols, dtype=int)]


def point_weights(wl: np.ndarray, fi: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``ln W`` at the pool points ``(fi[j], pi[j])``."""
    wl = np.asarray(wl)
    return wl[fi] if wl.ndim == 1 else wl[fi, pi]


def is_bilinear(spec: Any) -> bool:
    """Whether ``spec`` is a :class:`~qftopt.bilinear.BilinearBound` (numerator ``"AB"``).

    Examples
    --------
    >>> import qftopt as qft
    >>> is_bilinear(qft.Sensitivity(2.0)), is_bilinear(qft.Tracking(0.9, 1.1))
    (False, False)
    """
    return getattr(spec, "numerator", None) == "AB"


def pool_bilinear(pool: "ConstraintPool", i: int) -> BilinearRows:
    """The bilinear coefficients of spec ``i`` of ``pool`` (an :class:`InputError` if it has none)."""
    rows = None if pool.bilinear is None else pool.bilinear[i]
    if rows is None:
        raise InputError(f"spec {i} of the constraint pool has no bilinear coefficients")
    return rows


# ------------------------------------------------------------------ loop formulas
def tracking_scale(delta_db: Any) -> Any:
    """Scale of the tracking spread rows, ``1 / delta`` (``delta`` clipped to [1e-4, 1] dB): where
    the allowed spread is a few thousandths of a dB the unscaled rows have gradients ~delta and
    solvers cannot move them; scaled, every row's gradient is O(1)."""
    return 1.0 / np.clip(delta_db, 1e-4, 1.0)


def tracking_backoff(backoff_db: float, delta_db: Any) -> Any:
    """Tightening of a tracking spread row (dB): ``min(backoff_db, delta / 10)`` (a fixed
    backoff larger than ``delta`` would make a narrow band infeasible)."""
    return np.minimum(backoff_db, 0.1 * np.asarray(delta_db, dtype=float))


# ------------------------------------------------------------------ loop formulas
def closed_loop_db(ops: Any, lg: Any, pg: Any, lp: Any, pp: Any, coef: tuple) -> Any:
    """``20 log10 |N / (1 + L)|`` from ``ln|G|, arg G, ln|P|, arg P`` (vectorized).

    ``coef = (cL, cP, cG)`` selects ``ln|N| = cL ln|L| + cP ln|P| + cG ln|G|``.
    """
    l = lg + lp
    ph = pg + pp
    u = ops.exp(l)
    c = ops.cos(ph)
    sn = ops.sin(ph)
    d = (u + c) * (u + c) + sn * sn   # |1 + L|^2, never negative by rounding
    ln_n = coef[0] * l + coef[1] * lp + coef[2] * lg
    return DB * (ln_n - 0.5 * ops.log(d))


def _loop_terms(lg: np.ndarray, pg: np.ndarray, mag: np.ndarray, cos_p: np.ndarray,
                sin_p: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(|L|, cos arg L, sin arg L, |1 + L|^2, -10 log10 |1 + L|^2)`` for ``G`` given per
    frequency (``lg = ln|G|``, ``pg = arg G``, shape (n,)) and the plants by their cached
    ``|P|, cos arg P, sin arg P`` (shape (n, n_p)): no trig per plant."""
    u = np.exp(lg)[:, None] * mag
    cg, sg = np.cos(pg)[:, None], np.sin(pg)[:, None]
    c = cg * cos_p - sg * sin_p
    sn = sg * cos_p + cg * sin_p
    d = (u + c) ** 2 + sn ** 2
    return u, c, sn, d, -0.5 * DB * np.log(d)


# -------------------------------------------------------------------- stability
def shift_scale_matrix(n: int, sigma: float, scale: float) -> np.ndarray:
    """Matrix ``M`` with ``c' = c @ M``: coefficients (highest first) of ``p(scale * s - sigma)``.

    Examples
    --------
    >>> M = shift_scale_matrix(1, 1.0, 2.0)      # p(s) = s + 3 -> p(2s - 1) = 2s + 2
    >>> (np.array([1.0, 3.0]) @ M).tolist()
    [2.0, 2.0]
    """
    # p(s) = sum_i c_i s^(n-i); (scale s - sigma)^(n-i) = sum_j C(n-i, j) scale^j s^j (-sigma)^(n-i-j)
    M = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        d = n - i
        for j in range(d + 1):
            M[i, n - j] = math.comb(d, j) * scale ** j * (-sigma) ** (d - j)
    return M


def routh_first_column(coef: Sequence[Any]) -> list:
    """First column of the Routh array (highest power first).

    All entries positive if and only if the polynomial is Hurwitz (for a
    positive leading coefficient and no zero entry). Works on numpy arrays
    (vectorized over polynomials) and on CasADi expressions.

    Examples
    --------
    >>> [round(float(v), 6) for v in routh_first_column([1.0, 3.0, 3.0, 1.0])]   # (s+1)^3
    [1.0, 3.0, 2.666667, 1.0]
    >>> min(float(v) for v in routh_first_column([1.0, 1.0, 1.0, 5.0])) < 0
    True
    """
    n = len(coef) - 1
    r0 = list(coef[0::2])
    r1 = list(coef[1::2])
    zero = 0 * coef[0]
    while len(r1) < len(r0):
        r1.append(zero)
    first = [r0[0], r1[0]]
    for _ in range(n - 1):
        a, c = r1[0], r0[0]
        nxt = [(a * r0[j + 1] - c * (r1[j + 1] if j + 1 < len(r1) else zero)) / a for j in range(len(r0) - 1)]
        while len(nxt) < len(r1):
            nxt.append(zero)
        r0, r1 = r1, nxt
        first.append(r1[0])
    return first[: n + 1]


def _max_real_root(coef: np.ndarray) -> np.ndarray:
    """Largest real part of the roots of each row of ``coef`` (highest power first), by
    companion-matrix eigenvalues vectorized over rows; ``-inf`` for constants, ``inf``
    for a zero leading coefficient or non-finite entries."""
    coef = np.atleast_2d(np.asarray(coef, dtype=float))
    m, n = coef.shape[0], coef.shape[1] - 1
    if n < 1:
        return np.full(m, -np.inf)
    lead = coef[:, :1]
    vals = np.full(m, np.inf)
    with np.errstate(all="ignore"):
        comp = np.zeros((m, n, n))
        comp[:, 0, :] = -coef[:, 1:] / lead
        comp[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        ok = np.all(np.isfinite(comp.reshape(m, -1)), axis=1) & (lead[:, 0] != 0)
        if np.any(ok):
            vals[ok] = np.linalg.eigvals(comp[ok]).real.max(axis=1)
    return vals


def _hurwitz_shifted(coef: np.ndarray, sigma: float) -> np.ndarray:
    """Whether every root of each polynomial (last axis, highest power first) lies left of
    ``-sigma``: the Routh first column of ``p(s - sigma)`` is positive (vectorized)."""
    coef = np.asarray(coef, dtype=float)
    n = coef.shape[-1] - 1
    if n < 1:
        return np.ones(coef.shape[:-1], dtype=bool)
    lead = coef[..., :1]
    with np.errstate(all="ignore"):
        c = (coef / lead) @ shift_scale_matrix(n, sigma, 1.0)
        col = routh_first_column([c[..., j] for j in range(n + 1)])
        ok = np.all(np.array([np.asarray(v) > 0 for v in col]), axis=0)
    return ok & np.all(np.isfinite(coef), axis=-1) & (lead[..., 0] != 0)


@dataclass(frozen=True, eq=False)
class StabilityGroup:
    """Plants whose characteristic polynomials have the same shape."""

    plants: np.ndarray            # indices into the pool plants
    num: np.ndarray               # (n, dn+1) plant numerators (Padé included)
    den: np.ndarray               # (n, dd+1)


def stability_groups(templates: TemplateSet, pade_order: int = 3) -> list[StabilityGroup]:
    """Group the template plants with rational models by numerator/denominator degree (the w' images of
    sampled plants: :func:`qftopt.synthesis.discrete.plane_models`)."""
    from .synthesis.discrete import plane_models
    from .verify import pade_coefficients

    models = plane_models(templates)
    if models is None:
        return []
    rows = []
    for k in range(len(models)):
        num = np.trim_zeros(np.asarray(models.num[k], float), "f")
        den = np.trim_zeros(np.asarray(models.den[k], float), "f")
        tau = float(models.delay[k])
        if tau > 0:
            pn, pd = pade_coefficients(tau, pade_order)
            num, den = np.polymul(num, pn), np.polymul(den, pd)
        num, den = num / den[0], den / den[0]
        rows.append((k, num, den))
    groups: dict[tuple, list] = {}
    for k, num, den in rows:
        groups.setdefault((num.size, den.size), []).append((k, num, den))
    return [StabilityGroup(np.array([r[0] for r in g]), np.array([r[1] for r in g]), np.array([r[2] for r in g]))
            for g in groups.values()]


# ------------------------------------------------------------------ the problem
@dataclass(frozen=True, eq=False)
class ActiveSet:
    """Active pool points of every spec: boolean masks ``(n_w, n_p)`` (tracking: per frequency rows)."""

    masks: tuple

    def count(self) -> int:
        return int(sum(int(m.sum()) for m in self.masks))

    def union(self, other: "ActiveSet") -> "ActiveSet":
        return ActiveSet(tuple(a | b for a, b in zip(self.masks, other.masks)))


@dataclass(eq=False)
class DesignProblem:
    """Constraint and objective math shared by the synthesis backends.

    Parameters
    ----------
    templates : TemplateSet
    specs : sequence of Spec
    structure : ControllerStructure
    objective : {"hf_gain", "crossover", "noise"}
    pool : ConstraintPool, optional
        Shared between structures of one synthesis (default: built here).
    stability : bool
        Impose closed-loop stability of every plant with a rational model.
    stability_margin : float, optional
        ``sigma``: closed-loop poles left of ``-sigma`` (default: 1e-3 times
        the lowest design frequency).
    pade_order : int
        Padé order for delays in the stability conditions.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
    >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)
    >>> prob = DesignProblem(ts, [qft.RobustStability(1.2)], qft.ControllerStructure(1, 1))
    >>> x = prob.structure.spread_start(0.1, 10.0, gain=1.0)
    >>> bool(prob.worst_margin(x) < 10)
    True
    """

    templates: TemplateSet
    specs: Sequence[Spec]
    structure: ControllerStructure
    objective: str = "hf_gain"
    pool: ConstraintPool | None = None
    stability: bool = True
    stability_margin: float | None = None
    pade_order: int = 3
    groups: list = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise InputError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if not isinstance(self.structure, ControllerStructure):
            raise InputError("structure must be a ControllerStructure")
        self.specs = list(self.specs)
        if not self.specs:
            raise InputError("synthesis needs at least one spec")
        for spec in self.specs:
            spec.check_frequencies(self.templates.omega)
        if self.pool is None:
            self.pool = build_pool(self.templates, self.specs)
        self.specs = [sp for sp in self.specs if not isinstance(sp, RollOff)] + list(self.pool.extra_specs)
        if len(self.specs) != len(self.pool.applies):
            raise InputError(f"the constraint pool was built for {len(self.pool.applies)} specs, not {len(self.specs)}")
        if self.stability and not self.groups:
            self.groups = stability_groups(self.templates, self.pade_order)
        if self.stability_margin is None:
            self.stability_margin = 1e-3 * float(np.min(self.templates.omega))
        if self.objective == "crossover" and (self.templates.models is None):
            raise InputError("objective='crossover' needs a rational model of the nominal plant")

    # --------------------------------------------------------- numpy side
    @property
    def omega_band(self) -> tuple[float, float]:
        return float(np.min(self.templates.omega)), float(np.max(self.templates.omega))

    def margins(self, x: Any, *, design_only: bool = False) -> list[np.ndarray]:
        """Margin (dB) of every spec at every pool point, shape (n_w, n_p); NaN where it does not apply.

        Tracking margins are per frequency (the spread minus the allowed
        spread), broadcast over plants. ``design_only`` evaluates the design
        frequencies only (the other rows are NaN).
        """
        pool = self.pool
        if design_only:
            om = np.where(pool.is_design, pool.omega, pool.omega[np.flatnonzero(pool.is_design)[0]])
        else:
            om = pool.omega
        lg, pg = self.structure.log_response(np.asarray(x, float), om)
        _, mag, cos_p, sin_p = self._pool_trig()
        out = []
        with np.errstate(all="ignore"):
            for i, (spec, m, wl, dl) in enumerate(zip(self.specs, pool.applies, pool.weight_log, pool.delta_db)):
                if design_only:
                    m = m & pool.is_design
                M = np.full((pool.n_omega, pool.n_plants), np.nan)
                u, c, sn, _, hl = _loop_terms(lg[m], pg[m], mag[m], cos_p[m], sin_p[m])
                if is_bilinear(spec):
                    br = pool_bilinear(pool, i).take(m)
                    n2 = numerator_sq(np, br.A, br.B, br.cpsi, br.spsi, u, c, sn, br.worst_phase)
                    if br.delta is not None:    # ln |1 + delta L|^2 in place of the shared ln |1 + L|^2
                        hl = -0.5 * DB * np.log(denominator_sq(np, br.D, br.cchi, br.schi, u, c, sn))
                    M[m] = 0.5 * DB * np.log(n2) + hl - DB * weight_rows(wl, m)
                    M[~np.isfinite(M) & ~np.isnan(M)] = np.inf
                    out.append(M)
                    continue
                cl, cp, cgain = _NUMERATOR["L" if isinstance(spec, Tracking) else spec.numerator]
                lp = pool.log_mag[m]
                val = DB * (cl * (lg[m, None] + lp) + cp * lp + cgain * lg[m, None]) + hl
                if isinstance(spec, Tracking):
                    spread = val.max(axis=1) - val.min(axis=1) - dl[m]
                    M[m] = spread[:, None]
                else:
                    M[m] = val - DB * weight_rows(wl, m)
                M[~np.isfinite(M) & ~np.isnan(M)] = np.inf
                out.append(M)
        return out

    def pool_constraints(self, x: Any, plants: Any = None, freqs: Any = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Worst margin over the plants of every (spec, pool frequency), with its gradient.

        One row per spec and frequency where it applies: closed-loop specs give
        ``max_k margin_k`` (dB), tracking gives ``(max_k t_k - min_k t_k -
        delta) / delta`` (spread rows scaled by the allowed spread, as in the
        backends). The gradient is that of the maximizing plant(s): exact
        wherever the worst plant is unique. Used to pre-solve starting points
        (:func:`qftopt.synthesis.presolve`) with dense few-variable SQP.

        ``plants`` restricts the maximum (and the tracking spread) to those
        plant indices (default: every pool plant); ``freqs`` (a boolean mask
        over the pool frequencies) restricts the rows to those frequencies.

        Returns
        -------
        values : ndarray, shape (n_rows,)
            ``<= 0`` where the spec is met.
        jac : ndarray, shape (n_rows, n_params)
        spec_index : ndarray of int, shape (n_rows,)

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
        >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)
        >>> prob = DesignProblem(ts, [qft.RobustStability(1.2)], qft.ControllerStructure(1, 1))
        >>> x = prob.structure.spread_start(0.1, 10.0, gain=1.0)
        >>> v, J, _ = prob.pool_constraints(x)
        >>> bool(np.isclose(v.max(), prob.worst_margin(x)))
        True
        """
        pool = self.pool
        x = np.asarray(x, dtype=float)
        lg, pg = self.structure.log_response(x, pool.omega)
        Jm, Jp = self.structure.log_response_jacobian(x, pool.omega)
        _, mag, cos_p, sin_p = self._pool_trig()
        log_mag = pool.log_mag
        if plants is not None:
            cols = np.asarray(plants, dtype=int)
            mag, cos_p, sin_p, log_mag = mag[:, cols], cos_p[:, cols], sin_p[:, cols], log_mag[:, cols]
        vals, jacs, which = [], [], []
        fmask = np.ones(pool.n_omega, dtype=bool) if freqs is None else np.asarray(freqs, dtype=bool)
        used = np.flatnonzero(np.any(np.array(pool.applies), axis=0) & fmask)
        pos = np.full(pool.n_omega, -1)
        pos[used] = np.arange(used.size)
        with np.errstate(all="ignore"):
            # shared by every spec
            u, c, sn, d, hl = _loop_terms(lg[used], pg[used], mag[used], cos_p[used], sin_p[used])

            def d_dlg_dpg(r: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                """Derivatives of -10 log10 |1+L|^2 w.r.t. ln|G| and arg G at the points (r, k)."""
                uu, cc, ss, dd = u[r, k], c[r, k], sn[r, k], d[r, k]
                return -DB * (uu + cc) * uu / dd, DB * uu * ss / dd

            for i, (spec, m, wl, dl) in enumerate(zip(self.specs, pool.applies, pool.weight_log, pool.delta_db)):
                idx = np.flatnonzero(m & fmask)
                if idx.size == 0:
                    continue
                r = pos[idx]
                lp = log_mag[idx]
                if isinstance(spec, Tracking):
                    t = DB * (lg[idx, None] + lp) + hl[r]
                    tt = np.where(np.isfinite(t), t, np.nan)
                    kmax, kmin = np.nanargmax(tt, axis=1), np.nanargmin(tt, axis=1)
                    sc = tracking_scale(dl[idx])
                    rows = np.arange(idx.size)
                    v = (t[rows, kmax] - t[rows, kmin] - dl[idx]) * sc
                    a1, b1 = d_dlg_dpg(r, kmax)
                    a0, b0 = d_dlg_dpg(r, kmin)
                    gl, gp = (a1 - a0) * sc, (b1 - b0) * sc
                elif is_bilinear(spec):
                    br = pool_bilinear(pool, i).take(idx, None if plants is None else cols)
                    n2, dn_l, dn_p = numerator_sq_derivatives(br.A, br.B, br.cpsi, br.spsi, u[r], c[r], sn[r],
                                                              br.worst_phase)
                    if br.delta is None:
                        hb = hl[r]
                    else:               # -10 log10 |1 + delta L|^2 and its derivatives in place of the shared ones
                        d2, dd_l, dd_p = denominator_sq_derivatives(br.D, br.cchi, br.schi, u[r], c[r], sn[r])
                        hb = -0.5 * DB * np.log(d2)
                    M = (0.5 * DB * np.log(n2) + hb
                         - DB * weight_rows(wl, idx, None if plants is None else cols))
                    k = np.argmax(np.where(np.isnan(M), -np.inf, M), axis=1)
                    rows = np.arange(idx.size)
                    v = M[rows, k]
                    if br.delta is None:
                        a1, b1 = d_dlg_dpg(r, k)
                    else:
                        a1 = -0.5 * DB * dd_l[rows, k] / d2[rows, k]
                        b1 = -0.5 * DB * dd_p[rows, k] / d2[rows, k]
                    gl = 0.5 * DB * dn_l[rows, k] / n2[rows, k] + a1
                    gp = 0.5 * DB * dn_p[rows, k] / n2[rows, k] + b1
                else:
                    cl, cp, cgain = _NUMERATOR[spec.numerator]
                    M = (DB * (cl * (lg[idx, None] + lp) + cp * lp + cgain * lg[idx, None]) + hl[r]
                         - DB * weight_rows(wl, idx, None if plants is None else cols))
                    k = np.argmax(np.where(np.isnan(M), -np.inf, M), axis=1)
                    v = M[np.arange(idx.size), k]
                    a1, b1 = d_dlg_dpg(r, k)
                    gl, gp = DB * (cl + cgain) + a1, b1
                vals.append(v)
                jacs.append(gl[:, None] * Jm[idx] + gp[:, None] * Jp[idx])
                which.append(np.full(idx.size, i))
        v = np.concatenate(vals) if vals else np.zeros(0)
        J = np.concatenate(jacs) if jacs else np.zeros((0, x.size))
        bad = ~np.isfinite(v)
        v[bad] = 1e6
        J[~np.isfinite(J)] = 0.0
        return v, J, np.concatenate(which) if which else np.zeros(0, dtype=int)

    def row_backoff(self, backoff_db: float, freqs: Any = None) -> np.ndarray:
        """Per-row tightening of :meth:`pool_constraints` (same ``freqs``) matching the backends:
        ``backoff_db`` for closed-loop rows, ``min(backoff_db, delta/10)`` dB for tracking rows
        (in their ``1/delta`` scaling)."""
        out = []
        pool = self.pool
        fmask = np.ones(pool.n_omega, dtype=bool) if freqs is None else np.asarray(freqs, dtype=bool)
        for spec, m, dl in zip(self.specs, pool.applies, pool.delta_db):
            idx = np.flatnonzero(m & fmask)
            if isinstance(spec, Tracking):
                d = dl[idx]
                out.append(tracking_backoff(backoff_db, d) * tracking_scale(d))
            else:
                out.append(np.full(idx.size, float(backoff_db)))
        return np.concatenate(out) if out else np.zeros(0)

    def _pool_trig(self) -> tuple:
        """``(pool, |P|, cos arg P, sin arg P)`` of the pool plants, computed once."""
        pool = self.pool
        cache = self.__dict__.get("_pool_trig_cache")
        if cache is None or cache[0] is not pool:
            cache = (pool, np.exp(pool.log_mag), np.cos(pool.phase), np.sin(pool.phase))
            self.__dict__["_pool_trig_cache"] = cache
        return cache

    def worst_margin(self, x: Any) -> float:
        """Largest margin over the pool (dB); positive = some constraint violated."""
        return float(max(np.nanmax(m) if np.any(~np.isnan(m)) else -np.inf for m in self.margins(x)))

    def tracking_values(self, x: Any) -> np.ndarray:
        """``20 log10 |T_k|`` at every pool point, shape (n_w, n_p)."""
        pool = self.pool
        lg, pg = self.structure.log_response(np.asarray(x, float), pool.omega)
        with np.errstate(all="ignore"):
            return closed_loop_db(np, lg[:, None], pg[:, None], pool.log_mag, pool.phase, _NUMERATOR["L"])

    def initial_active(self, x: Any = None, per_frequency: int = 2) -> ActiveSet:
        """Start of the cutting-plane loop: few points (many nearly parallel
        constraints make the NLP degenerate).

        At every pool frequency the nominal; with ``x``, the ``per_frequency``
        worst plants of each closed-loop spec and the plants of largest and
        smallest ``|T|`` for tracking; without ``x``, the plants extreme in
        magnitude and phase."""
        pool = self.pool
        n_w, n_p = pool.n_omega, pool.n_plants
        k0 = self.templates.nominal_index
        rows = np.arange(n_w)
        masks = []
        if x is None:
            base = np.zeros((n_w, n_p), dtype=bool)
            base[:, k0] = True
            lm = pool.log_mag - pool.log_mag[:, [k0]]
            ph = pool.phase - pool.phase[:, [k0]]
            for score in (lm, -lm, ph, -ph):
                base[rows, np.argmax(score, axis=1)] = True
            return ActiveSet(tuple(base & m[:, None] for m in pool.applies))
        t = self.tracking_values(x)
        for spec, M, m in zip(self.specs, self.margins(x), pool.applies):
            base = np.zeros((n_w, n_p), dtype=bool)
            base[:, k0] = True
            if isinstance(spec, Tracking):
                tt = np.where(np.isfinite(t), t, 0.0)
                base[rows, np.argmax(tt, axis=1)] = True
                base[rows, np.argmin(tt, axis=1)] = True
            else:
                Mv = np.where(np.isfinite(M), M, -np.inf)
                order = np.argsort(-Mv, axis=1)[:, :per_frequency]
                base[rows[:, None], order] = True
            masks.append(base & m[:, None])
        return ActiveSet(tuple(masks))

    def violations(self, x: Any, tol_db: float = 0.0, near_db: float = 0.05,
                   per_frequency: int = 2) -> tuple[ActiveSet, float]:
        """Pool points to add: at each frequency where some spec is violated by more
        than ``tol_db``, its worst ``per_frequency`` plants (and, for tracking,
        the plants with the largest and smallest ``|T|``); plus points within
        ``near_db`` of active.  Returns the points and the worst margin."""
        pool = self.pool
        masks, worst = [], -np.inf
        for i, (spec, M) in enumerate(zip(self.specs, self.margins(x))):
            add = np.zeros(M.shape, dtype=bool)
            Mv = np.where(np.isnan(M), -np.inf, M)
            worst = max(worst, float(Mv.max()) if Mv.size else -np.inf)
            bad = np.flatnonzero(Mv.max(axis=1) > -near_db)
            if bad.size:
                if isinstance(spec, Tracking):
                    t = self.tracking_values(x)[bad]
                    add[bad, np.argmax(t, axis=1)] = True
                    add[bad, np.argmin(t, axis=1)] = True
                else:
                    order = np.argsort(-Mv[bad], axis=1)[:, :per_frequency]
                    add[bad[:, None], order] = True
                    add &= Mv > -near_db
            masks.append(add & pool.applies[i][:, None])
        return ActiveSet(tuple(masks)), worst

    def gain_for_start(self, x: np.ndarray, n_grid: int = 31) -> tuple[np.ndarray, float, bool]:
        """Best log-gain for fixed roots.

        Scans ``ln k`` over a range that puts the nominal crossover anywhere in
        (a decade beyond) the design band, keeps the gains for which every
        closed loop with a rational model is stable (a start must be stable:
        from an unstable start the solver would have to carry some plant's
        loop through the critical point, where the closed-loop specs are
        infinitely violated), and picks the one with the least violation at
        the design frequencies, refined once.

        Returns
        -------
        x : ndarray
            ``x`` with the chosen gain.
        score : float
            Sum over frequencies of the worst positive margin (dB); ``inf`` if
            no gain in the range gives stable closed loops.
        stable : bool
        """
        x = np.array(x, dtype=float)
        pool = self.pool
        k0 = self.templates.nominal_index
        x[0] = 0.0
        lg, _ = self.structure.log_response(x, pool.omega)
        l0 = lg + pool.log_mag[:, k0]
        band = (pool.omega >= self.omega_band[0] / 10) & (pool.omega <= self.omega_band[1] * 10)
        lo, hi = float(-l0[band].max()) - 2.0, float(-l0[band].min()) + 2.0
        grid = np.linspace(lo, hi, n_grid)
        check = self.initial_stability_plants() if self.groups else None
        best = None
        for sweep in range(2):
            stable = self._stable_for_gains(x, grid, check)
            score = self._start_scores(x, grid)
            order = np.lexsort((grid, score, ~stable))   # stable first, then least violation
            i = int(order[0])
            cand = (not bool(stable[i]), float(score[i]), float(grid[i]))
            best = cand if best is None or cand < best else best
            step = grid[1] - grid[0]
            grid = np.linspace(best[2] - step, best[2] + step, 11)
        x[0] = best[2]
        if best[0] is False and self.groups and self.closed_loop_poles_max_real(x) >= -self.stability_margin:
            best = (True, best[1], best[2])  # stable for the checked plants only
        return x, (best[1] if not best[0] else math.inf), not best[0]

    def _stable_for_gains(self, x: np.ndarray, gains: np.ndarray, plants: Any) -> np.ndarray:
        """For each log-gain in ``gains`` (roots of ``x`` fixed): every closed loop of ``plants``
        has its poles left of ``-stability_margin`` (one batched eigenvalue computation)."""
        gains = np.asarray(gains, dtype=float)
        if not self.groups:
            return np.ones(gains.size, dtype=bool)
        x1 = np.array(x, dtype=float)
        x1[0] = 0.0
        numg, deng = self.structure.polynomial_coefficients(x1)
        k = np.exp(gains)[:, None]
        ok = np.ones(gains.size, dtype=bool)
        for g in self._groups_for(plants):
            num = [np.broadcast_to(np.asarray(c, float), (len(g.plants),)) for c in
                   self.char_coefficients(g, list(numg), [0.0] * len(deng))]
            den = [np.broadcast_to(np.asarray(c, float), (len(g.plants),)) for c in
                   self.char_coefficients(g, [0.0] * len(numg), list(deng))]
            coef = np.stack([k * n_ + d_ for n_, d_ in zip(num, den)], axis=-1)   # (gains, plants, n+1)
            ok &= np.all(_hurwitz_shifted(coef, float(self.stability_margin)), axis=1)
        return ok

    def _start_scores(self, x: np.ndarray, gains: np.ndarray) -> np.ndarray:
        """:meth:`start_score` for each log-gain of ``gains`` (roots of ``x`` fixed), vectorized."""
        pool = self.pool
        dsg = np.flatnonzero(pool.is_design)
        x1 = np.array(x, dtype=float)
        x1[0] = 0.0
        lg, pg = self.structure.log_response(x1, pool.omega[dsg])
        lgk = lg[None, :] + np.asarray(gains, float)[:, None]               # (gains, n_d)
        tot = np.zeros(np.size(gains))
        with np.errstate(all="ignore"):
            for i, (spec, m, wl, dl) in enumerate(zip(self.specs, pool.applies, pool.weight_log, pool.delta_db)):
                sel = m[dsg]
                if not sel.any():
                    continue
                rows = dsg[sel]
                args = (lgk[:, sel, None], pg[None, sel, None], pool.log_mag[rows][None], pool.phase[rows][None])
                if isinstance(spec, Tracking):
                    t = closed_loop_db(np, *args, _NUMERATOR["L"])
                    M = t.max(axis=2) - t.min(axis=2) - dl[rows][None]
                elif is_bilinear(spec):
                    br = pool_bilinear(pool, i).take(rows)
                    den = () if br.delta is None else (br.D[None], br.cchi[None], br.schi[None])
                    c = bilinear_closed_loop_db(np, *args, br.A[None], br.B[None], br.cpsi[None], br.spsi[None],
                                                br.worst_phase, *den) - DB * weight_rows(wl, rows)[None]
                    M = np.nanmax(np.where(np.isnan(c), -np.inf, c), axis=2)
                else:
                    c = closed_loop_db(np, *args, _NUMERATOR[spec.numerator]) - DB * weight_rows(wl, rows)[None]
                    M = np.nanmax(np.where(np.isnan(c), -np.inf, c), axis=2)
                M = np.where(np.isnan(M), 0.0, M)
                M = np.where(np.isfinite(M), M, 1e6)
                tot += np.maximum(M, 0.0).sum(axis=1)
        return tot

    def start_score(self, x: np.ndarray) -> float:
        """Sum over design frequencies of the worst positive margin of each spec (dB)."""
        tot = 0.0
        for M in self.margins(x, design_only=True):
            Md = M[self.pool.is_design]
            v = np.where(np.isnan(Md), 0.0, np.maximum(Md, 0.0))
            tot += float(np.max(v, axis=1).sum()) if v.size else 0.0
        return tot

    # ----------------------------------------------------- stability data
    def stability_system(self, x_ref: np.ndarray, plants: Any = None
                         ) -> list[tuple[StabilityGroup, np.ndarray, float]]:
        """Per group (restricted to ``plants`` when given): the shift-and-scale
        matrix and the scale chosen at ``x_ref``.

        The scale balances the characteristic polynomial of the group's first
        plant at ``x_ref`` (``c_0 = c_n`` after scaling)."""
        out = []
        numg, deng = self.structure.polynomials(x_ref)
        for g in self._groups_for(None if plants is None else np.atleast_1d(plants)):
            char = np.polyadd(np.polymul(deng, g.den[0]), np.polymul(numg, g.num[0]))
            n = char.size - 1
            if n < 1:
                continue
            a_n, a_0 = abs(char[0]), abs(char[-1])
            scale = (a_0 / a_n) ** (1.0 / n) if a_0 > 0 and a_n > 0 else 1.0
            scale = float(np.clip(scale, 1e-6, 1e6))
            out.append((g, shift_scale_matrix(n, float(self.stability_margin), scale), scale))
        return out

    def char_coefficients(self, group: StabilityGroup, numg: list, deng: list, wrap: Any = None) -> list:
        """Characteristic polynomial coefficients of every plant of a group, as a list over
        powers (highest first) of vectors over the group's plants (``wrap`` converts
        the constant plant vectors, e.g. to ``casadi.DM``)."""
        wrap = wrap or (lambda v: v)
        dn, dd = group.num.shape[1] - 1, group.den.shape[1] - 1
        ng, dg = len(numg) - 1, len(deng) - 1
        n = max(dd + dg, dn + ng)
        coef = [0.0] * (n + 1)
        # den_G * den_P
        for i, gi in enumerate(deng):
            for j in range(dd + 1):
                pos = n - ((dg - i) + (dd - j))
                coef[pos] = coef[pos] + gi * wrap(group.den[:, j])
        for i, gi in enumerate(numg):
            for j in range(dn + 1):
                pos = n - ((ng - i) + (dn - j))
                coef[pos] = coef[pos] + gi * wrap(group.num[:, j])
        return coef

    def closed_loop_max_real(self, x: np.ndarray, plants: Any = None) -> np.ndarray:
        """Largest real part of the closed-loop poles of every template plant with a
        rational model (delays by Padé), shape (n_plants,); NaN for plants without
        a model. Companion-matrix eigenvalues, vectorized per group."""
        numg, deng = self.structure.polynomials(x)
        out = np.full(self.templates.n_plants, np.nan)
        for g in self._groups_for(plants):
            coef = np.array([np.broadcast_to(np.asarray(c, float), (len(g.plants),))
                             for c in self.char_coefficients(g, list(numg), list(deng))]).T
            out[g.plants] = _max_real_root(coef)
        return out

    def _groups_for(self, plants: Any) -> list[StabilityGroup]:
        """The stability groups restricted to ``plants`` (all when None)."""
        if plants is None:
            return list(self.groups)
        keep = np.zeros(self.templates.n_plants, dtype=bool)
        keep[np.asarray(plants, dtype=int)] = True
        return [StabilityGroup(g.plants[keep[g.plants]], g.num[keep[g.plants]], g.den[keep[g.plants]])
                for g in self.groups if keep[g.plants].any()]

    def closed_loop_stable(self, x: np.ndarray, plants: Any = None) -> np.ndarray:
        """Whether each template closed loop with a rational model has its poles left of
        ``-stability_margin`` (Routh test of the shifted characteristic polynomials, vectorized;
        cheaper than :meth:`closed_loop_max_real`), shape (n_plants,); True for plants
        without a model."""
        numg, deng = self.structure.polynomial_coefficients(np.asarray(x, float))
        out = np.ones(self.templates.n_plants, dtype=bool)
        for g in self._groups_for(plants):
            coef = np.array([np.broadcast_to(np.asarray(c, float), (len(g.plants),))
                             for c in self.char_coefficients(g, list(numg), list(deng))]).T
            out[g.plants] = _hurwitz_shifted(coef, float(self.stability_margin))
        return out

    def closed_loop_poles_max_real(self, x: np.ndarray, plants: Any = None) -> float:
        """Largest closed-loop real part over the template plants with rational models."""
        v = self.closed_loop_max_real(x, plants)
        v = v[~np.isnan(v)]
        return float(v.max()) if v.size else -np.inf

    def nearly_unstable_plants(self, x: np.ndarray, count: int = 8) -> np.ndarray:
        """The nominal and the ``count`` plants whose closed loops with ``x`` have the
        rightmost poles (and every plant within ``10 sigma`` of the stability margin)."""
        if not self.groups:
            return np.zeros(0, dtype=int)
        mr = self.closed_loop_max_real(x)
        mr = np.where(np.isnan(mr), -np.inf, mr)
        pick = np.union1d(np.argsort(-mr)[:count], np.flatnonzero(mr >= -10 * self.stability_margin))
        pick = pick[np.isfinite(mr[pick])]
        k0 = int(self.templates.nominal_index)
        return np.union1d(pick, [k0] if np.isfinite(mr[k0]) else []).astype(int)

    def initial_stability_plants(self) -> np.ndarray:
        """Plants whose stability is imposed in the first solve: the nominal, the
        open-loop unstable ones, and the plants of largest and smallest gain at
        the lowest and highest design frequency."""
        if not self.groups:
            return np.zeros(0, dtype=int)
        cached = self.__dict__.get("_initial_stability")
        if cached is not None:
            return cached
        have = np.concatenate([g.plants for g in self.groups])
        idx = {int(self.templates.nominal_index)} & set(have.tolist()) or {int(have[0])}
        for g in self.groups:
            tol = 1e-9 * np.maximum(1.0, np.abs(g.den).max(axis=1))
            idx.update(int(k) for k in g.plants[_max_real_root(g.den) > tol])
        mag = np.abs(self.templates.values[:, have])
        for row in (mag[0], mag[-1]):
            idx.update((int(have[np.argmax(row)]), int(have[np.argmin(row)])))
        out = np.array(sorted(idx), dtype=int)
        self.__dict__["_initial_stability"] = out
        return out

    def objective_value(self, x: np.ndarray) -> float:
        """The objective at ``x`` (hf_gain: ``ln k_hf``; crossover: ``ln w_c``; noise: peak dB)."""
        if self.objective == "hf_gain":
            return float(x[0])
        pool = self.pool
        lg, pg = self.structure.log_response(np.asarray(x, float), pool.omega)
        k0 = self.templates.nominal_index
        if self.objective == "noise":
            c = closed_loop_db(np, lg, pg, pool.log_mag[:, k0], pool.phase[:, k0], _NUMERATOR["G"])
            return float(np.max(c))
        l0 = lg + pool.log_mag[:, k0]
        above = np.flatnonzero(l0 < 0)
        return float(np.log(pool.omega[above[0]])) if above.size else float(np.log(pool.omega[-1]))
