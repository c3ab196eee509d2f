"""The frequency coverage of a verification: a grid that follows the loop, not the design band.

A spec without a band must hold on all of ``(0, inf)``.  The grid is built
from the *scales* of the problem: the magnitudes of every pole and zero of
the controller, the plant models, the prefilter and the spec weights, the
closed-loop poles of every plant, ``1/tau`` of every delay, the design
frequencies and the spec bands.  It is

* dense (200 points a decade) from a decade below the smallest to a decade
  above the largest scale, where every peak can be;
* sparse (20 a decade) beyond, out to four decades past the extreme scales
  and past every frequency where some ``|L_k|`` is still within
  ``[1e-5, 1e5]`` (read off the asymptotes of the rational loops): there
  every rational factor is within ``1e-4`` of its asymptote, so each margin
  is within about 0.001 dB of its limit, which :mod:`qftopt.limits` checks
  exactly;
* refined around every lightly damped closed-loop pole (``zeta < 0.05``),
  where a resonance can fall between grid points;
* for plants with a delay, linear (``Delta omega tau = 0.05``) where the
  delay turns the phase faster than the log grid resolves, while some
  ``|L_k| >= 0.01`` (and for 20000 points at most); beyond, the closed-loop
  margins of the delayed plants are bounded with the worst phase
  (``|1 + L| >= ||L| - 1|``, within 0.09 dB of the truth for ``|L| <= 0.01``).

All log points lie on the lattice ``10^(k/200)`` (``10^(k/20)`` sparse), so
two verifications of nearby controllers share most frequencies (families with
expensive responses cache them).  The design frequencies, the spec bands'
ends and ``verify_frequencies`` are always added.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..exceptions import InputError

__all__ = ["GridPlan", "plan_grid", "log_grid", "lattice", "log_weights", "PER_DECADE"]

PER_DECADE = 200          # dense grid density (log-spaced points per decade)
SPARSE_PER_DECADE = 20    # beyond the scales
_DENSE_MARGIN = 10.0      # dense from scale_min / 10 to scale_max * 10
_FAR = 1e4                # sparse out to scale_min / 1e4 and scale_max * 1e4
_CRITICAL = 1e5           # ... and past where |L| leaves [1 / _CRITICAL, _CRITICAL]
_MAX_DECADES = 30.0       # the grid never spans more than this
_REFINE_ZETA = 0.05       # refine near closed-loop poles lighter damped than this
_MAX_RESONANCES = 400
_DELAY_STEP = 0.05        # linear delay grid: omega * tau_max step (rad)
_DELAY_MAX_POINTS = 20000
_DELAY_LEVEL = 100.0      # linear delay grid while some |L| >= 1/_DELAY_LEVEL


@dataclass(frozen=True)
class GridPlan:
    """The grid and how it was made.

    Attributes
    ----------
    omega : ndarray
        Sorted grid (rad/s).
    dense : (float, float)
        The densely gridded range.
    phase_free_above : float
        Above this frequency the margins of plants with a delay are bounded
        with the worst delay phase (``inf``: never).
    description : str
    """

    omega: np.ndarray
    dense: tuple
    phase_free_above: float
    description: str


def log_grid(design: np.ndarray, per_decade: float, min_points: int = 2) -> np.ndarray:
    """Log-spaced grid from a decade below to a decade above ``design`` (rad/s).

    Examples
    --------
    >>> log_grid(np.array([1.0, 10.0]), 10).size
    31
    """
    design = np.asarray(design, dtype=float)
    lo, hi = np.log10(design.min()) - 1.0, np.log10(design.max()) + 1.0
    n = max(min_points, int(np.ceil(per_decade * (hi - lo))) + 1)
    return np.logspace(lo, hi, n)


def lattice(lo: float, hi: float, per_decade: int) -> np.ndarray:
    """The points ``10^(k / per_decade)`` in ``[lo, hi]``, and ``lo`` and ``hi`` themselves.

    Examples
    --------
    >>> lattice(0.9, 10.0, 2).round(4).tolist()
    [0.9, 1.0, 3.1623, 10.0]
    """
    if not (0 < lo <= hi) or not math.isfinite(hi):
        raise InputError(f"lattice: need 0 < lo <= hi < inf, got [{lo}, {hi}]")
    k0 = math.ceil(math.log10(lo) * per_decade - 1e-9)
    k1 = math.floor(math.log10(hi) * per_decade + 1e-9)
    pts = 10.0 ** (np.arange(k0, k1 + 1) / per_decade) if k1 >= k0 else np.zeros(0)
    return np.unique(np.concatenate([[lo], pts, [hi]]))


def log_weights(w: np.ndarray) -> np.ndarray:
    """Length (in log frequency) that each grid point stands for."""
    if w.size == 1:
        return np.ones(1)
    lw = np.log(w)
    edges = np.concatenate([[lw[0]], 0.5 * (lw[1:] + lw[:-1]), [lw[-1]]])
    return np.diff(edges)


def _root_magnitudes(coef: np.ndarray) -> np.ndarray:
    """Nonzero magnitudes of the roots of polynomial rows (batched companion eigenvalues)."""
    coef = np.atleast_2d(np.asarray(coef, dtype=float))
    out = []
    for row in coef:
        c = np.trim_zeros(np.trim_zeros(row, "f"), "b")
        if c.size > 1 and np.all(np.isfinite(c)):
            out.append(np.abs(np.roots(c)))
    return np.concatenate(out) if out else np.zeros(0)


def _batched_root_magnitudes(coef: np.ndarray) -> np.ndarray:
    """Like :func:`_root_magnitudes` for many rows of equal shape, vectorized."""
    coef = np.atleast_2d(np.asarray(coef, dtype=float))
    if coef.shape[0] < 8:
        return _root_magnitudes(coef)
    # strip columns that are zero in every row, then rows whose leading coefficient vanishes
    lead_ok = coef[:, 0] != 0
    out = [_root_magnitudes(coef[~lead_ok])] if np.any(~lead_ok) else []
    c = coef[lead_ok]
    n = c.shape[1] - 1
    if n >= 1 and c.shape[0]:
        comp = np.zeros((c.shape[0], n, n))
        comp[:, 0, :] = -c[:, 1:] / c[:, :1]
        comp[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        ok = np.all(np.isfinite(comp.reshape(c.shape[0], -1)), axis=1)
        if np.any(ok):
            out.append(np.abs(np.linalg.eigvals(comp[ok])).ravel())
    return np.concatenate(out) if out else np.zeros(0)


def problem_scales(rows: Any, controller: tuple, prefilter: tuple | None, specs: Sequence[Any],
                   poles: Sequence[np.ndarray]) -> np.ndarray:
    """Magnitudes of every pole and zero that shapes the margins (rad/s), nonzero and finite."""
    from ..specs import Tracking

    parts = [_root_magnitudes(controller[0]), _root_magnitudes(controller[1])]
    if prefilter is not None:
        parts += [_root_magnitudes(prefilter[0]), _root_magnitudes(prefilter[1])]
    if rows is not None and len(rows):
        from ..limits import _stack

        num, den, taus = _stack(rows)
        parts += [_batched_root_magnitudes(num), _batched_root_magnitudes(den)]
        if np.any(taus > 0):
            parts.append(1.0 / taus[taus > 0])
    for spec in specs:
        tfs = [spec.lower, spec.upper] if isinstance(spec, Tracking) else [spec.bound.value]
        for t in tfs:
            if hasattr(t, "num") and hasattr(t, "den"):
                parts += [_root_magnitudes(np.asarray(t.num[0][0], float)),
                          _root_magnitudes(np.asarray(t.den[0][0], float))]
    parts += [np.abs(p) for p in poles if np.size(p)]
    sc = np.concatenate(parts) if parts else np.zeros(0)
    return sc[np.isfinite(sc) & (sc > 0)]


def _critical_band(rows: Any, controller: tuple, level: float = _CRITICAL) -> tuple[float, float]:
    """Lowest and highest frequency where the loop asymptotes put some ``|L_k|`` in
    ``[1/level, level]`` (``(inf, 0)`` if no asymptote does)."""
    from ..limits import loop_asymptotes

    lo, hi = math.inf, 0.0
    if rows is None or not len(rows):
        return lo, hi
    asym = loop_asymptotes(rows, *controller)
    for end, a in asym.items():
        q = a.q.astype(float)
        fin = np.isfinite(a.log_a) & (q != 0)
        if not np.any(fin):
            continue
        la, qq = a.log_a[fin], q[fin]
        # |L| = exp(la) omega^q reaches 1/_CRITICAL (falling) or _CRITICAL (rising) at these frequencies
        target = np.where((qq < 0) == (end == "inf"), -math.log(level), math.log(level))
        w = np.exp((target - la) / qq)
        w = w[np.isfinite(w) & (w > 0)]
        if w.size:
            lo, hi = (min(lo, float(w.min())), hi) if end == "0" else (lo, max(hi, float(w.max())))
    return lo, hi


def _resonance_points(poles: Sequence[np.ndarray], lo: float, hi: float) -> np.ndarray:
    """Points around lightly damped closed-loop poles: ``omega_d (1 + zeta * {-2, ..., 2})``."""
    items = []
    for p in poles:
        if not np.size(p):
            continue
        mag = np.abs(p)
        with np.errstate(all="ignore"):
            zeta = -p.real / mag
        sel = (p.imag > 0) & (np.abs(zeta) < _REFINE_ZETA) & (p.imag >= lo) & (p.imag <= hi)
        items.append(np.stack([np.abs(zeta[sel]), p.imag[sel]], axis=1))
    if not items:
        return np.zeros(0)
    arr = np.concatenate(items)
    if arr.size == 0:
        return np.zeros(0)
    # one representative per 0.1 % band of omega_d, the lightest damped first
    arr = arr[np.argsort(arr[:, 0])]
    _, keep = np.unique(np.round(np.log(arr[:, 1]) * 1000), return_index=True)
    arr = arr[np.sort(keep)][:_MAX_RESONANCES]
    z = np.maximum(arr[:, 0], 1e-6)
    pts = (arr[:, 1, None] * (1.0 + z[:, None] * np.array([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0]))).ravel()
    return pts[(pts > lo) & (pts < hi)]


def _delay_points(rows: Sequence[tuple], lo: float, hi: float) -> tuple[np.ndarray, float]:
    """Linear points that resolve the fastest delay's phase above ``omega tau = 10``; and the
    frequency above which the worst phase bounds the margins (``inf`` when the cap is not hit)."""
    taus = [r[2] for r in rows if r[2] > 0]
    if not taus:
        return np.zeros(0), math.inf
    tau = max(taus)
    start = max(lo, 10.0 / tau)
    if start >= hi:
        return np.zeros(0), math.inf
    step = _DELAY_STEP / tau
    n = int(math.ceil((hi - start) / step))
    if n <= _DELAY_MAX_POINTS:
        return np.linspace(start, hi, n + 1), math.inf
    end = start + _DELAY_MAX_POINTS * step
    return np.linspace(start, end, _DELAY_MAX_POINTS + 1), end


def plan_grid(*, design_omega: np.ndarray | None, specs: Sequence[Any], rows: Sequence[tuple], controller: tuple,
              prefilter: tuple | None, poles: Sequence[np.ndarray], extra: Any = None,
              probe: Any = None, models: Any = None) -> GridPlan:
    """The verification grid of a design (see the module docstring).

    Parameters
    ----------
    design_omega : ndarray or None
    specs : sequence of Spec
    rows : sequence of (num, den, delay)
        Rational plant models (may be empty).
    models : RationalModels, optional
        The same models as arrays (faster than ``rows`` for many plants).
    controller, prefilter : (num, den)
    poles : sequence of ndarray
        Closed-loop poles of the plants.
    extra : array_like, optional
        Frequencies that must be in the grid (``verify_frequencies``).
    probe : callable, optional
        ``probe(omega) -> max_k |L_k(j omega)|`` for families without
        rational models: the grid ends are extended (a decade at a time, at
        most six) while the loop is not yet far from ``|L| = 1``.

    Returns
    -------
    GridPlan

    Examples
    --------
    >>> import qftopt as qft
    >>> rows = [(np.array([1.0]), np.array([1.0, 1.0, 0.0]), 0.0)]        # 1/(s(s+1))
    >>> plan = plan_grid(design_omega=np.array([1.0]), specs=[qft.RobustStability(1.2)], rows=rows,
    ...                  controller=(np.array([1e4]), np.array([1.0])), prefilter=None, poles=[])
    >>> bool(plan.omega[-1] > 3e4), bool(plan.omega[0] <= 1e-4)     # |L| = 1e4/w^2 falls to 1e-5 at 3.2e4
    (True, True)
    """
    anchors = [np.asarray(design_omega, float)] if design_omega is not None else []
    anchors += [s.omega[[0, -1]] for s in specs if getattr(s, "omega", None) is not None]
    if extra is not None:
        anchors.append(np.atleast_1d(np.asarray(extra, float)))
    sc = problem_scales(models if models is not None else rows, controller, prefilter, specs, poles)
    ref = np.concatenate(anchors + [sc]) if anchors or sc.size else np.array([1.0])
    ref = ref[np.isfinite(ref) & (ref > 0)]
    s_lo, s_hi = float(ref.min()), float(ref.max())
    d_lo, d_hi = s_lo / _DENSE_MARGIN, s_hi * _DENSE_MARGIN
    c_lo, c_hi = _critical_band(models if models is not None else rows, controller)
    lo, hi = min(s_lo / _FAR, c_lo), max(s_hi * _FAR, c_hi)
    if probe is not None and not rows:
        lo, hi = _probe_ends(probe, lo, hi)
    # never more than _MAX_DECADES in all (a near-zero gain would ask for an absurd range)
    mid = math.sqrt(s_lo * s_hi)
    lo = max(lo, mid * 10 ** (-_MAX_DECADES / 2))
    hi = min(hi, mid * 10 ** (_MAX_DECADES / 2))
    parts = [lattice(d_lo, d_hi, PER_DECADE), lattice(lo, d_lo, SPARSE_PER_DECADE) if lo < d_lo else [],
             lattice(d_hi, hi, SPARSE_PER_DECADE) if hi > d_hi else []]
    parts += [a for a in anchors]
    res = _resonance_points(poles, lo, hi)
    # the delay phase matters while |L| >= 0.01; beyond, the worst phase bounds |N/(1+L)| within 0.09 dB
    c_dly = _critical_band(models if models is not None else rows, controller, _DELAY_LEVEL)[1]
    dly, phase_free = _delay_points(rows, lo, min(hi, c_dly if c_dly > 0 else hi))
    if dly.size and c_dly > 0 and math.isinf(phase_free):
        phase_free = float(dly[-1])
    grid = np.unique(np.concatenate([np.asarray(p, float) for p in parts] + [res, dly]))
    grid = grid[(grid > 0) & np.isfinite(grid)]
    desc = (f"200 per decade over [{d_lo:.3g}, {d_hi:.3g}] rad/s (a decade beyond every pole, zero and delay "
            f"scale), 20 per decade out to [{grid[0]:.3g}, {grid[-1]:.3g}]")
    if res.size:
        desc += f", refined at {res.size // 7 or 1} lightly damped closed-loop poles"
    if dly.size:
        desc += f", {dly.size} linear points for the delay phase"
        if math.isfinite(phase_free):
            desc += f" (worst delay phase assumed above {phase_free:.4g} rad/s)"
    return GridPlan(grid, (d_lo, d_hi), phase_free, desc)


def _probe_ends(probe: Any, lo: float, hi: float) -> tuple[float, float]:
    """Extend ``[lo, hi]`` a decade at a time (six at most) while ``max |L|`` at the end is still
    within ``[1/_CRITICAL, _CRITICAL]``."""
    for _ in range(6):
        m = float(probe(np.array([hi]))[0])
        if not (1.0 / _CRITICAL <= m <= _CRITICAL):
            break
        hi *= 10.0
    for _ in range(6):
        m = float(probe(np.array([lo]))[0])
        if not (1.0 / _CRITICAL <= m <= _CRITICAL):
            break
        lo /= 10.0
    return lo, hi
