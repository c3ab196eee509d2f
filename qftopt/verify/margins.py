"""Spec margins of a sampled family on a grid: evaluation, local peak refinement, nominal margins.

Every spec is evaluated with its own :meth:`~qftopt.specs.Spec.margin_db`
(the definitions that the bounds and the synthesis share) on the grid points
of its band, for every plant, in chunks of at most two million
frequency-plant pairs.  Each local maximum of the worst-over-plants margin
that can matter (the largest, and every one within 1 dB of the tolerance) is
then refined by a one-dimensional maximization in ``log omega``: a bracket
zoom, all brackets of a spec at once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..exceptions import InputError
from .result import NominalMargins

__all__ = ["SpecCurve", "evaluate_on_grid", "design_margins", "refine_peaks", "nominal_margins", "Peak"]

_CHUNK_ELEMENTS = 2_000_000
_REFINE_WINDOW_DB = 1.0   # refine local maxima within this of the tolerance (and the largest)
_ZOOM_POINTS = 9
_ZOOM_ITERATIONS = 5


@dataclass
class SpecCurve:
    """Worst margin over the plants at every grid point of a spec's band.

    ``plant`` is the worst plant (for a tracking spread without prefilter,
    the plant of largest ``|T|``; ``plant_low`` the smallest).
    """

    omega: np.ndarray
    margin: np.ndarray
    plant: np.ndarray
    plant_low: np.ndarray | None = None


@dataclass(frozen=True)
class Peak:
    """A refined local maximum: frequency, margin, plants."""

    omega: float
    margin_db: float
    plant: int
    plant_low: int = -1


def _is_spread(spec: Any, has_prefilter: bool) -> bool:
    from ..specs import Tracking

    return isinstance(spec, Tracking) and not has_prefilter


def spec_margins(spec: Any, omega: np.ndarray, P: np.ndarray, G: np.ndarray, F: np.ndarray | None,
                 nominal: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
    """Margins (n_omega, n_plants) of a spec; for a tracking spread also ``t = 20 log10 |T|``.

    ``nominal`` is the column of the nominal plant (a :class:`~qftopt.specs.TrackingError` without
    a prefilter is measured against the nominal closed loop)."""
    from ..specs import Tracking, TrackingError

    L = G[:, None] * P
    with np.errstate(all="ignore"):
        if isinstance(spec, TrackingError):
            ref = None if F is not None else L[:, nominal] / (1.0 + L[:, nominal])
            m = np.asarray(spec.margin_db(omega, L, prefilter=F, reference=ref), dtype=float)
        else:
            m = np.asarray(spec.margin_db(omega, L, P, G[:, None] * np.ones_like(P),
                                          F if isinstance(spec, Tracking) else None), dtype=float)
        t = None
        if _is_spread(spec, F is not None):
            t = 20.0 * np.log10(np.abs(L / (1.0 + L)))
    return np.where(np.isnan(m), np.inf, m), t


def _worst_phase(P: np.ndarray, G: np.ndarray) -> np.ndarray:
    """The plant values rotated so that ``L = G P`` sits at the worst phase, ``L = -|L|``."""
    L = G[:, None] * P
    with np.errstate(all="ignore"):
        return np.where(L != 0, P * (-np.abs(L) / L), P)


def evaluate_on_grid(fam: Any, specs: Sequence[Any], grid: np.ndarray, g_eval: Callable, f_eval: Callable | None,
                     *, phase_free_above: float = math.inf) -> tuple[list[SpecCurve], np.ndarray, np.ndarray]:
    """Margins of every spec on ``grid`` (within its band) for every plant of ``fam``.

    Above ``phase_free_above`` the plants with a delay are evaluated at the
    worst delay phase (an upper bound of their closed-loop margins).

    Returns
    -------
    curves : list of SpecCurve
    L0 : ndarray
        Nominal loop on the grid.
    dropped : ndarray of bool
        Grid points where some response is not finite (a pole on the axis).
    """
    n = fam.n_plants
    Gw = g_eval(grid)
    Fw = None if f_eval is None else f_eval(grid)
    masks = [np.asarray(s.applies(grid, design=False), dtype=bool) for s in specs]
    curve = [np.full(grid.size, np.nan) for _ in specs]
    argp = [np.full(grid.size, -1, dtype=int) for _ in specs]
    argl = [np.full(grid.size, -1, dtype=int) for _ in specs]
    L0 = np.full(grid.size, np.nan + 0j)
    dropped = np.zeros(grid.size, dtype=bool)
    delayed = np.array([r[2] > 0 for r in fam.rows], dtype=bool) if fam.rows else np.zeros(n, dtype=bool)
    chunk = max(1, _CHUNK_ELEMENTS // max(n, 1))
    for start in range(0, grid.size, chunk):
        sl = slice(start, min(start + chunk, grid.size))
        w = grid[sl]
        P = fam.evaluate(w)
        G = Gw[sl]
        fin = np.all(np.isfinite(P), axis=1) & np.isfinite(G)
        dropped[sl] = ~fin
        L0[sl] = G * P[:, fam.nominal_index]
        free = (w > phase_free_above)[:, None] & delayed[None, :]
        for k, s in enumerate(specs):
            sub = masks[k][sl] & fin
            if not np.any(sub):
                continue
            Pk = P[sub]
            bil = getattr(s, "numerator", None) == "AB" or getattr(s, "bilinear_like", False)
            if np.any(free) and not _is_spread(s, Fw is not None) and not bil:
                Pk = np.where(free[sub], _worst_phase(Pk, G[sub]), Pk)
            m, t = spec_margins(s, w[sub], Pk, G[sub], None if Fw is None else Fw[sl][sub], fam.nominal_index)
            if np.any(free) and bil:    # every phase of L and of beta L against alpha: (|a| + |b||L|)/| |L| - 1 |
                with np.errstate(all="ignore"):
                    mf = s.phase_free_margin_db(w[sub], G[sub][:, None] * Pk)
                m = np.where(free[sub], np.maximum(m, np.where(np.isnan(mf), np.inf, mf)), m)
            idx = np.flatnonzero(sub) + start
            if t is not None:
                tt = np.where(np.isfinite(t), t, np.nan)
                argp[k][idx] = np.nanargmax(np.where(np.isnan(tt), -np.inf, tt), axis=1)
                argl[k][idx] = np.nanargmin(np.where(np.isnan(tt), np.inf, tt), axis=1)
            else:
                argp[k][idx] = np.argmax(m, axis=1)
            curve[k][idx] = np.max(m, axis=1)
    curves = []
    for k, s in enumerate(specs):
        keep = masks[k] & ~dropped & ~np.isnan(curve[k])
        curves.append(SpecCurve(grid[keep], curve[k][keep], argp[k][keep],
                                argl[k][keep] if _is_spread(s, Fw is not None) else None))
    return curves, L0, dropped


def design_margins(fam: Any, specs: Sequence[Any], design_omega: np.ndarray | None, g_eval: Callable,
                   f_eval: Callable | None) -> list[dict]:
    """``{omega: worst margin over the plants}`` of every spec at the design frequencies where it applies."""
    rows: list[dict] = [dict() for _ in specs]
    if design_omega is None or not len(specs):
        return rows
    try:
        P = fam.evaluate(design_omega)
    except InputError:
        return rows
    G = g_eval(design_omega)
    F = None if f_eval is None else f_eval(design_omega)
    for k, s in enumerate(specs):
        ap = np.asarray(s.applies(design_omega, design=True), dtype=bool)
        if np.any(ap):
            m, _ = spec_margins(s, design_omega[ap], P[ap], G[ap], None if F is None else F[ap], fam.nominal_index)
            rows[k] = {float(w): float(v) for w, v in zip(design_omega[ap], np.max(m, axis=1))}
    return rows


def _local_maxima(c: np.ndarray) -> np.ndarray:
    """Indices of local maxima (plateaus count once; the ends count)."""
    if c.size < 3:
        return np.arange(c.size)[c == c.max()] if c.size else np.zeros(0, dtype=int)
    left = np.r_[True, c[1:] >= c[:-1]]
    right = np.r_[c[:-1] > c[1:], True]
    return np.flatnonzero(left & right)


def refine_peaks(fam: Any, spec: Any, curve: SpecCurve, g_eval: Callable, f_eval: Callable | None, *,
                 tol_db: float, max_peaks: int = 8) -> list[Peak]:
    """Refine the local maxima of a spec's grid curve by a bracket zoom in ``log omega``.

    The maxima refined are the largest and every one within 1 dB of
    ``tol_db`` (at most ``max_peaks``, the largest first).  Each zoom step
    evaluates 9 points inside every bracket (all plants, all brackets in one
    call) and moves the bracket around the best; five steps shrink it by
    about 1000.  Returns the refined peaks, best first (a peak never loses
    against its grid value).
    """
    w, c = curve.omega, curve.margin
    if w.size == 0 or not np.any(np.isfinite(c)):
        return []
    cand = _local_maxima(np.where(np.isfinite(c), c, np.inf))
    top = int(np.argmax(c))
    keep = cand[(c[cand] >= tol_db - _REFINE_WINDOW_DB)]
    keep = np.union1d(keep, [top])
    keep = keep[np.argsort(-c[keep])][:max_peaks]
    lo = w[np.maximum(keep - 1, 0)]
    hi = w[np.minimum(keep + 1, w.size - 1)]
    best = [Peak(float(w[i]), float(c[i]), int(curve.plant[i]),
                 -1 if curve.plant_low is None else int(curve.plant_low[i])) for i in keep]
    if not np.isfinite(c[top]):
        return sorted(best, key=lambda p: -p.margin_db)
    for _ in range(_ZOOM_ITERATIONS):
        t = np.linspace(0.0, 1.0, _ZOOM_POINTS + 2)[1:-1]
        pts = np.exp(np.log(lo)[:, None] + (np.log(hi) - np.log(lo))[:, None] * t[None, :])   # (b, 9)
        flat = pts.ravel()
        ok = np.asarray(spec.applies(flat, design=False), dtype=bool)
        P = fam.evaluate(flat)
        G = g_eval(flat)
        ok &= np.all(np.isfinite(P), axis=1) & np.isfinite(G)
        m, tv = spec_margins(spec, flat, P, G, None if f_eval is None else f_eval(flat), fam.nominal_index)
        mw = np.where(ok, m.max(axis=1), -np.inf).reshape(pts.shape)
        j = np.argmax(mw, axis=1)
        for b in range(pts.shape[0]):
            val = float(mw[b, j[b]])
            if val > best[b].margin_db:
                row = b * _ZOOM_POINTS + j[b]
                if tv is not None:
                    pk, pl = int(np.nanargmax(tv[row])), int(np.nanargmin(tv[row]))
                else:
                    pk, pl = int(np.argmax(m[row])), -1
                best[b] = Peak(float(pts[b, j[b]]), val, pk, pl)
        jl, jh = np.maximum(j - 1, 0), np.minimum(j + 1, _ZOOM_POINTS - 1)
        new_lo = np.where(j == 0, lo, pts[np.arange(pts.shape[0]), jl])
        new_hi = np.where(j == _ZOOM_POINTS - 1, hi, pts[np.arange(pts.shape[0]), jh])
        lo, hi = new_lo, new_hi
    return sorted(best, key=lambda p: -p.margin_db)


# ------------------------------------------------------------------ nominal margins
def _bisect(fun: Callable[[float], float], a: float, b: float, iters: int = 60) -> float:
    fa = fun(a)
    for _ in range(iters):
        m = math.sqrt(a * b)
        fm = fun(m)
        if (fm > 0) == (fa > 0):
            a, fa = m, fm
        else:
            b = m
        if b / a - 1 < 1e-13:
            break
    return math.sqrt(a * b)


def nominal_margins(omega: np.ndarray, L0: np.ndarray, g_eval: Callable, p_eval: Callable) -> NominalMargins:
    """Gain margin, phase margin and crossover of the nominal loop from its grid values
    (crossings refined by bisection).

    Examples
    --------
    >>> w = np.logspace(-2, 2, 400)
    >>> g = lambda x: 2.0 + 0 * x
    >>> p = lambda x: 1.0 / (1j * x * (1j * x + 1.0))
    >>> nm = nominal_margins(w, g(w) * p(w), g, p)
    >>> round(nm.crossover, 4), round(nm.pm_deg, 2)
    (1.2496, 38.67)
    """
    def loop_at(w: float) -> complex:
        return complex(g_eval(np.array([w]))[0] * p_eval(np.array([w]))[0])

    mag = np.abs(L0)
    fin = np.isfinite(L0)
    above = mag >= 1.0
    crossings = [i for i in range(omega.size - 1) if fin[i] and fin[i + 1] and above[i] != above[i + 1]]
    gain_w = [_bisect(lambda w: abs(loop_at(w)) - 1.0, omega[i], omega[i + 1]) for i in crossings]
    falling = [w for w, i in zip(gain_w, crossings) if above[i]]
    crossover = float(falling[0]) if falling else float("nan")
    pms = [float(np.degrees(np.angle(-loop_at(w)))) for w in gain_w]
    pm = min(pms) if pms else float("inf")
    im = L0.imag
    gms = []
    for i in range(omega.size - 1):
        if not (fin[i] and fin[i + 1]) or np.sign(im[i]) == np.sign(im[i + 1]) or im[i] == 0 and im[i + 1] == 0:
            continue
        if not (L0[i].real < 0 or L0[i + 1].real < 0):
            continue
        w = _bisect(lambda x: loop_at(x).imag, omega[i], omega[i + 1])
        v = loop_at(w)
        if v.real < 0 and abs(v.imag) <= 1e-6 * abs(v):
            gms.append(float(-20.0 * np.log10(abs(v))))
    gm = min(gms, key=abs) if gms else float("inf")
    return NominalMargins(float(gm), float(pm), crossover)
