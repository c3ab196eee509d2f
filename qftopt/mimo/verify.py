"""Verification of a diagonal MIMO design on the whole MIMO loop.

:func:`verify_mimo` checks, whatever the design method,

* **every element spec on its whole band** (a spec without a band on all of ``(0, inf)``): the
  frequency grid of the SISO verification (:func:`qftopt.verify.frequency.plan_grid`, 200 points a
  decade a decade beyond every pole, zero and delay scale, sparse out to four decades further and
  past where some ``|g_j p_ij|`` leaves ``[1e-5, 1e5]``, refined at lightly damped closed-loop
  poles) built for every column ``j`` (the elements ``p_ij`` with their controller ``g_j``) and
  merged, the design frequencies and the band ends added; the limits ``omega -> 0`` and
  ``omega -> inf`` evaluated at ``1e-6`` times the lowest and ``1e6`` times the highest grid
  frequency (exact from the rational models for a 1 x 1 matrix, as in SISO); every local maximum
  that can matter refined by the SISO bracket zoom in ``log omega``;
* **for the worst plant of the box**: the box's edges densely sampled plus an interior grid
  (:func:`qftopt.verify.family.dense_samples`), then the SISO worst-case search
  (:mod:`qftopt.verify.worst_case`: L-BFGS-B over the normalized parameters and ``log omega``
  from the worst refined peaks) with the MIMO element margin as its objective;
* **closed-loop stability** of every sampled plant and of every plant the search visits, from the
  eigenvalues of the state-space interconnection (:mod:`.stability`), and over the whole box by a
  search for ``det(I + P G)(j omega) = 0`` between the samples (:func:`.stability.box_stability`).

The result, :class:`MimoVerification`, has the SISO verification's rows
(:class:`~qftopt.verify.result.SpecCheck`, :class:`~qftopt.verify.result.WorstCase`,
:class:`~qftopt.verify.result.Coverage`), one per element spec, each description naming its
element (``sensitivity: |S_12| <= ...``).

Conventions: controllers ``[g_1, ..., g_n]`` (continuous python-control TFs or numbers); prefilters
``[f_1, ..., f_n]`` (the diagonal prefilter, for tracking specs); every spec names its element on an
``n x n`` plant with ``n > 1`` (a spec without ``element`` is an InputError there; on a 1 x 1 matrix
it is element (1, 1), so a 1 x 1 matrix plant reproduces :func:`qftopt.verify`).

Examples
--------
>>> import control, qftopt as qft
>>> from qftopt.mimo import MatrixPlant
>>> P = MatrixPlant.from_expressions([["k/(s+1)", "0.1/(s+1)"], ["0.1/(s+2)", "1/(s+2)"]], {"k": (1, 2)})
>>> specs = [qft.Sensitivity(2.0, element=(1, 1)), qft.Sensitivity(2.0, element=(2, 2))]
>>> v = verify_mimo(P, specs, [control.tf([1], [1, 0]), control.tf([2], [1, 0])], design_omega=[0.1, 1, 10])
>>> v.success, v.stable, v.specs[0].description
(True, True, 'sensitivity: |S_11| <= 2 (all omega)')
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .._blas import single_blas_threaded
from ..exceptions import InputError
from ..verify._common import _index_list, _jsonable_float, _system_coefficients
from ..verify.frequency import GridPlan, log_weights, plan_grid
from ..verify.margins import Peak, SpecCurve, _local_maxima
from ..verify.result import Coverage, SpecCheck, WorstCase, _plant_text
from ..verify.worst_case import SearchOutcome, SearchStart, _Objective, _run
from .closed_loop import closed_loop, element_margins, element_of
from .plant import MatrixPlant, MatrixTemplateSet
from .stability import MimoStability, mimo_stability

__all__ = ["verify_mimo", "MimoVerification"]

_CHUNK_ELEMENTS = 1_000_000        # frequency x plant x n^2 values per chunk
_LIMIT_PROXY = 1e-6                # the limits are evaluated at omega_min * this and omega_max / this
_REFINE_WINDOW_DB = 1.0
_ZOOM_POINTS = 9
_ZOOM_ITERATIONS = 5


# ------------------------------------------------------------------ the family
@dataclass(eq=False)
class _MimoFamily:
    """The plants checked: a MatrixPlant and its samples (the attributes the SISO helpers read)."""

    plant: MatrixPlant
    samples: Any
    kind: str
    n_edge: int
    n_interior: int
    design_omega: np.ndarray | None

    @property
    def n_plants(self) -> int:
        return len(self.samples)

    @property
    def nominal_index(self) -> int:
        return int(self.samples.nominal_index) if self.samples.nominal_index is not None else 0

    def evaluate(self, omega: np.ndarray) -> np.ndarray:
        return self.plant.frequency_response(np.asarray(omega, float), self.samples, check_finite=False)

    def parameters(self, j: int) -> dict | None:
        if j < 0:
            return None
        return {k: float(v) for k, v in zip(self.samples.names, self.samples.values[j])}


def _family(obj: Any, plants: Any, design_omega: Any) -> _MimoFamily:
    from ..verify.family import dense_samples, sampling_options

    dom = None
    if design_omega is not None:
        dom = np.unique(np.atleast_1d(np.asarray(design_omega, dtype=float)).ravel())
        if dom.size == 0 or not np.all(np.isfinite(dom)) or np.any(dom <= 0):
            raise InputError("design_omega must be positive finite frequencies in rad/s")
    if isinstance(obj, MatrixTemplateSet):
        dom = obj.omega if dom is None else dom
        if obj.plant is None:
            raise InputError("these matrix templates have no plant: the MIMO verification needs the MatrixPlant "
                             "(MatrixTemplateSet.from_plant)")
        if plants is None and obj.samples is not None:
            s = obj.samples
            return _MimoFamily(obj.plant, s, "box", 0, len(s), dom)
        obj = obj.plant
    if not isinstance(obj, MatrixPlant):
        raise InputError(f"verify_mimo needs a MatrixPlant or a MatrixTemplateSet, got {type(obj).__name__}")
    opts = sampling_options(obj, plants)
    method = opts.pop("method")
    if method == "dense":
        samples, n_edge, n_int = dense_samples(obj)
    else:
        samples = obj.sample(method, **opts)
        n_edge, n_int = 0, len(samples)
    return _MimoFamily(obj, samples, "box", n_edge, n_int, dom)


def _systems(objs: Any, n: int, what: str) -> list[tuple[np.ndarray, np.ndarray]]:
    from ..timebase import check_timebase

    if objs is None:
        return []
    if not isinstance(objs, (list, tuple)):
        objs = [objs]
    objs = list(objs)
    if len(objs) != n:
        raise InputError(f"{len(objs)} {what}{'s' if len(objs) != 1 else ''} for a {n} x {n} plant: a diagonal "
                         f"{what} needs one per loop")
    out = []
    for i, g in enumerate(objs):
        name = f"{what} {i + 1} ({'g' if what == 'controller' else 'f'}_{i + 1})"
        if g is None and what == "prefilter":
            g = 1.0
        check_timebase(g, None, name, "the plant matrix")
        out.append(_system_coefficients(g, name))
    return out


def _diag_eval(coefs: list[tuple[np.ndarray, np.ndarray]]):
    if not coefs:
        return None

    def ev(w: np.ndarray) -> np.ndarray:
        s = 1j * np.atleast_1d(np.asarray(w, dtype=float))
        with np.errstate(all="ignore"):
            return np.stack([np.polyval(nc, s) / np.polyval(dc, s) for nc, dc in coefs], axis=-1)
    return ev


# ------------------------------------------------------------------ margins on grids
def _margins(spec: Any, w: np.ndarray, P: np.ndarray, g_eval: Any, f_eval: Any, nominal: int,
             cl: Any = None) -> tuple[np.ndarray, np.ndarray | None]:
    if cl is None:
        cl = closed_loop(P, g_eval(w), None if f_eval is None else f_eval(w))
    return element_margins(spec, w, None, None, cl=cl, nominal=nominal)


def _is_spread(spec: Any, has_prefilter: bool) -> bool:
    from ..specs import Tracking

    return isinstance(spec, Tracking) and not has_prefilter


def _evaluate_grid(fam: _MimoFamily, specs: Sequence[Any], grid: np.ndarray, g_eval: Any, f_eval: Any
                   ) -> tuple[list[SpecCurve], np.ndarray]:
    n, npl = fam.plant.n, fam.n_plants
    masks = [np.asarray(s.applies(grid, design=False), dtype=bool) for s in specs]
    curve = [np.full(grid.size, np.nan) for _ in specs]
    argp = [np.full(grid.size, -1, dtype=int) for _ in specs]
    argl = [np.full(grid.size, -1, dtype=int) for _ in specs]
    dropped = np.zeros(grid.size, dtype=bool)
    chunk = max(1, _CHUNK_ELEMENTS // max(npl * n * n, 1))
    for start in range(0, grid.size, chunk):
        sl = slice(start, min(start + chunk, grid.size))
        w = grid[sl]
        P = fam.evaluate(w)
        G = g_eval(w)
        fin = np.all(np.isfinite(P), axis=(1, 2, 3)) & np.all(np.isfinite(G), axis=1)
        dropped[sl] = ~fin
        if not np.any(fin):
            continue
        sub_all = np.flatnonzero(fin)
        cl = closed_loop(P[sub_all], G[sub_all], None if f_eval is None else f_eval(w[sub_all]))
        for k, s in enumerate(specs):
            sel = masks[k][sl][sub_all]
            if not np.any(sel):
                continue
            m, t = element_margins(s, w[sub_all], None, None, cl=cl, nominal=fam.nominal_index)
            m, idx = m[sel], sub_all[sel] + start
            if t is not None:
                tt = t[sel]
                argp[k][idx] = np.argmax(np.where(np.isfinite(tt), tt, -np.inf), axis=1)
                argl[k][idx] = np.argmin(np.where(np.isfinite(tt), tt, np.inf), axis=1)
            else:
                argp[k][idx] = np.argmax(m, axis=1)
            curve[k][idx] = np.max(m, axis=1)
    curves = []
    for k, s in enumerate(specs):
        keep = masks[k] & ~dropped & ~np.isnan(curve[k])
        curves.append(SpecCurve(grid[keep], curve[k][keep], argp[k][keep],
                                argl[k][keep] if _is_spread(s, f_eval is not None) else None))
    return curves, dropped


def _design_margins(fam: _MimoFamily, specs: Sequence[Any], dom: np.ndarray | None, g_eval: Any, f_eval: Any
                    ) -> list[dict]:
    rows: list[dict] = [dict() for _ in specs]
    if dom is None or not len(specs):
        return rows
    P = fam.evaluate(dom)
    cl = closed_loop(P, g_eval(dom), None if f_eval is None else f_eval(dom))
    for k, s in enumerate(specs):
        ap = np.asarray(s.applies(dom, design=True), dtype=bool)
        if np.any(ap):
            m, _ = element_margins(s, dom, None, None, cl=cl, nominal=fam.nominal_index)
            rows[k] = {float(w): float(v) for w, v in zip(dom[ap], np.max(m[ap], axis=1))}
    return rows


def _refine(fam: _MimoFamily, spec: Any, curve: SpecCurve, g_eval: Any, f_eval: Any, tol_db: float,
            max_peaks: int = 8) -> list[Peak]:
    """The SISO bracket zoom (:func:`qftopt.verify.margins.refine_peaks`) on the element margins."""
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
        pts = np.exp(np.log(lo)[:, None] + (np.log(hi) - np.log(lo))[:, None] * t[None, :])
        flat = pts.ravel()
        ok = np.asarray(spec.applies(flat, design=False), dtype=bool)
        P = fam.evaluate(flat)
        G = g_eval(flat)
        ok &= np.all(np.isfinite(P), axis=(1, 2, 3)) & np.all(np.isfinite(G), axis=1)
        m, tv = _margins(spec, flat, P, g_eval, f_eval, fam.nominal_index)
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


# ------------------------------------------------------------------ grid and limits
def _plan(fam: _MimoFamily, specs: Sequence[Any], dom: np.ndarray | None, omega: Any, extra: Any,
          ctrl: list, pf: list, models: list | None, stab: MimoStability | None) -> tuple[GridPlan, str]:
    from ..verify.stability import plant_rows

    banded = all(getattr(s, "omega", None) is not None for s in specs)
    if omega is not None:
        grid = np.unique(np.atleast_1d(np.asarray(omega, dtype=float)).ravel())
        if grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
            raise InputError("omega must be positive finite frequencies in rad/s")
        return GridPlan(grid, (grid[0], grid[-1]), math.inf, "the grid given (omega=)"), "grid"
    if dom is None and extra is None and not any(getattr(s, "omega", None) is not None for s in specs):
        raise InputError("no frequencies to build the grid from: give omega= or design_omega= "
                         "(or specs with frequency lists)")
    poles = list(stab.poles) if stab is not None else []
    n = fam.plant.n
    plans = []
    for j in range(n):
        rows = [] if models is None else [r for i in range(n) for r in plant_rows(models[i][j])]
        plans.append(plan_grid(design_omega=dom, specs=specs, rows=rows, controller=ctrl[j],
                               prefilter=pf[j] if pf else None, poles=poles, extra=extra))
    grid = np.unique(np.concatenate([p.omega for p in plans]))
    desc = plans[0].description if n == 1 else (
        "the SISO grid of every column j (the elements p_ij with g_j), merged: " +
        f"200 per decade over [{min(p.dense[0] for p in plans):.3g}, {max(p.dense[1] for p in plans):.3g}] rad/s, "
        f"20 per decade out to [{grid[0]:.3g}, {grid[-1]:.3g}]")
    plan = GridPlan(grid, (min(p.dense[0] for p in plans), max(p.dense[1] for p in plans)), math.inf, desc)
    if banded:
        return plan, "none"
    if models is None:
        return plan, "sampled"
    return plan, ("exact" if n == 1 else "extreme")


def _limits(fam: _MimoFamily, specs: Sequence[Any], grid: np.ndarray, mode: str, g_eval: Any, f_eval: Any,
            ctrl: list, pf: list, models: list | None) -> list[dict]:
    """Per-plant limit margins ``{"0": ..., "inf": ...}`` of every band-less spec."""
    out: list[dict] = []
    if mode == "exact":     # 1 x 1: the SISO limits from the rational models
        from ..limits import spec_limits
        from ..verify.stability import plant_rows

        rows = plant_rows(models[0][0])
        for s in specs:
            if getattr(s, "omega", None) is not None:
                out.append({})
                continue
            out.append(spec_limits(s, rows, ctrl[0], pf[0] if pf else None))
        return out
    if mode not in ("extreme",):
        return [{} for _ in specs]
    ends = np.array([grid[0] * _LIMIT_PROXY, grid[-1] / _LIMIT_PROXY])
    P = fam.evaluate(ends)
    cl = closed_loop(P, g_eval(ends), None if f_eval is None else f_eval(ends))
    for s in specs:
        if getattr(s, "omega", None) is not None:
            out.append({})
            continue
        m, _ = element_margins(s, ends, None, None, cl=cl, nominal=fam.nominal_index)
        out.append({"0": m[0], "inf": m[1]})
    return out


# ------------------------------------------------------------------ worst-case search
class _MimoObjective(_Objective):
    """The SISO search objective with the MIMO element margin."""

    def __init__(self, fam: _MimoFamily, spec: Any, g_eval: Any, f_eval: Any, start: SearchStart,
                 band: tuple[float, float]):
        super().__init__(fam.plant, spec, g_eval, f_eval, start, band)
        self.fam = fam
        names = fam.samples.names
        self.all_names = names
        self.base = np.array([fam.plant.nominal[k] for k in names], dtype=float)
        self.cols = [names.index(k) for k in self.names]
        self.nom = None

    def _matrix(self, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Plant matrices (m, 1, n, n) of the parameter rows ``theta`` at ``omega`` (m,)."""
        params = {k: theta[:, j] for j, k in enumerate(self.names)}
        with np.errstate(all="ignore"):
            V = np.asarray(self.plant.evaluate(1j * omega, params), dtype=complex)
        return V[:, None, :, :]

    def values(self, X: np.ndarray) -> np.ndarray:
        from ..specs import TrackingError

        th, th_low, om = self.decode(X)
        self.evaluations += X.shape[0] * (2 if self.spread else 1)
        G = self.g_eval(om)
        F = None if self.f_eval is None else self.f_eval(om)
        with np.errstate(all="ignore"):
            if self.spread:
                i = element_of(self.spec, self.plant.n)[0] - 1
                T1 = closed_loop(self._matrix(th, om), G).T[:, 0, i, i]
                T2 = closed_loop(self._matrix(th_low, om), G).T[:, 0, i, i]
                v = 20 * np.log10(np.abs(T1)) - 20 * np.log10(np.abs(T2)) - self.spec.delta_db(om)
            elif isinstance(self.spec, TrackingError) and F is None:
                i = element_of(self.spec, self.plant.n)[0] - 1
                T = closed_loop(self._matrix(th, om), G).T[:, 0, i, i]
                nomth = np.tile(np.array([self.plant.nominal[k] for k in self.names], float), (om.size, 1))
                T0 = closed_loop(self._matrix(nomth, om), G).T[:, 0, i, i]
                v = 20 * np.log10(np.abs(T / T0 - 1.0)) - 20 * np.log10(self.spec.weight(om))
            else:
                cl = closed_loop(self._matrix(th, om), G, F)
                v = element_margins(self.spec, om, None, None, cl=cl)[0][:, 0]
        v = np.asarray(v, dtype=float)
        return np.where(np.isnan(v), -np.inf, v)


def _search_one(fam: _MimoFamily, spec: Any, starts: Sequence[SearchStart], g_eval: Any, f_eval: Any,
                band: tuple[float, float]) -> SearchOutcome:
    """:func:`qftopt.verify.worst_case.search_box` with the MIMO objective."""
    out = SearchOutcome()
    t0 = time.perf_counter()
    if not fam.plant.uncertain_names:
        return out
    for st in starts:
        obj = _MimoObjective(fam, spec, g_eval, f_eval, st, band)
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


def _searches(fam: _MimoFamily, specs: Sequence[Any], peaks: list, lims: list, worst: list, tol_db: float,
              grid: np.ndarray, g_eval: Any, f_eval: Any) -> list[SearchOutcome]:
    from ..verify import _search_starts

    out = []
    for k, s in enumerate(specs):
        spread = _is_spread(s, f_eval is not None)
        starts = _search_starts(fam, peaks[k], lims[k], worst[k], tol_db, grid, spread)
        band = ((s.omega[0], s.omega[-1]) if getattr(s, "omega", None) is not None else
                (grid[0] * _LIMIT_PROXY, grid[-1] / _LIMIT_PROXY))
        out.append(_search_one(fam, s, starts, g_eval, f_eval, band))
    return out


def _samples_of(fam: _MimoFamily, theta: np.ndarray) -> Any:
    """PlantSamples of uncertain-parameter rows (the fixed parameters at their nominal values)."""
    names = fam.samples.names
    base = np.array([fam.plant.nominal[k] for k in names], dtype=float)
    vals = np.tile(base, (theta.shape[0], 1))
    for j, k in enumerate(fam.plant.uncertain_names):
        vals[:, names.index(k)] = theta[:, j]
    return fam.plant.sample("list", points=vals, include_nominal=False)


def _visited_stability(fam: _MimoFamily, outcomes: list, ctrl: list, ref: tuple, pade: int | None
                       ) -> tuple[list[dict], int, list[str]]:
    pts = [v for o in outcomes for v in o.visited]
    if not pts:
        return [], 0, []
    if not fam.plant.is_rational:
        return [], len(pts), ["the plant matrix is not rational: the plants visited by the search were not checked "
                              "for stability"]
    X = np.unique(np.round(np.array(pts), 12), axis=0)
    st = mimo_stability(fam.plant, _samples_of(fam, X), ctrl, w_lo=ref[0], w_hi=ref[1], pade_order=pade,
                        nyquist=False)
    names = fam.plant.uncertain_names
    bad = [j for j, s in enumerate(st.status) if s is False]
    return [{k: float(X[j, i]) for i, k in enumerate(names)} for j in bad], len(X), []


# ------------------------------------------------------------------ the result
@dataclass(frozen=True, eq=False)
class MimoVerification:
    """Result of :func:`verify_mimo`.

    Attributes
    ----------
    success, feasible : bool
        Every element spec holds (``<= tol_db``) on its whole band for every plant checked; and
        (``success``) every closed loop is proven stable.
    stable : bool or None
        Every sampled (and searched) plant's closed loop is stable (None: some undecided).
    worst_margin_db : float
        The largest margin over the specs (dB; positive = violated).
    specs : tuple of SpecCheck
        One row per element spec (its ``description`` names the element).
    elements : tuple of (int, int)
        The element (1-based) of every row.
    worst_element : (int, int) or None
        The element of the worst row.
    unstable_plants, unproven_plants : tuple of int
    unstable_parameters : tuple of dict
        Unstable plants found by the search or between the samples.
    max_real_pole : ndarray (n_plants,)
    n_plants : int
    omega : ndarray
        The grid.
    message : str
    coverage : Coverage
        What was checked (``limits``: ``"exact"`` for a 1 x 1 matrix, ``"extreme"`` for the MIMO limits
        evaluated at 1e-6 times the grid ends, ``"none"`` when every spec has a band, ``"grid"``).
    design_omega : ndarray or None
    box_stability : BoxStability or None
    stability : MimoStability or None
    worst_cases : tuple of WorstCase
    notes : tuple of str
    """

    success: bool
    feasible: bool
    stable: bool | None
    worst_margin_db: float
    specs: tuple
    elements: tuple
    worst_element: tuple | None
    unstable_plants: tuple
    unproven_plants: tuple
    unstable_parameters: tuple
    max_real_pole: np.ndarray
    n_plants: int
    omega: np.ndarray
    message: str
    coverage: Coverage
    tol_db: float = 1e-6
    design_omega: np.ndarray | None = None
    box_stability: Any = None
    stability: MimoStability | None = field(default=None, repr=False)
    worst_cases: tuple = ()
    notes: tuple = ()
    parameter_names: tuple = ()
    plant_parameters: np.ndarray | None = field(default=None, repr=False)
    n: int = 1
    timings: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.success)

    def __repr__(self) -> str:
        return (f"MimoVerification(success={self.success}, feasible={self.feasible}, stable={self.stable}, "
                f"worst_margin_db={self.worst_margin_db:.4g}, n={self.n}, n_plants={self.n_plants}, "
                f"n_omega={self.omega.size}, message={self.message!r})")

    @property
    def counterexamples(self) -> tuple:
        return tuple(w for w in self.worst_cases if w.violated(self.tol_db))

    @property
    def stability_coverage(self) -> str:
        return "sampled" if self.box_stability is None else self.box_stability.status

    @property
    def closed_loop_poles(self) -> tuple:
        return () if self.stability is None else self.stability.poles

    def to_dict(self) -> dict:
        """JSON-ready dict (each spec row with ``"element": [i, j]``).

        Examples
        --------
        >>> import json, control, qftopt as qft
        >>> from qftopt.mimo import MatrixPlant
        >>> P = MatrixPlant.from_expressions([["1/(s+1)", "0"], ["0", "1/(s+1)"]], {})
        >>> v = verify_mimo(P, [qft.Sensitivity(2.0, element=(1, 2))], [1.0, 1.0], design_omega=[1.0])
        >>> d = v.to_dict(); d["specs"][0]["element"], d["success"]
        ([1, 2], True)
        >>> _ = json.dumps(d, allow_nan=False)
        """
        rows = []
        for s, el in zip(self.specs, self.elements):
            r = s.to_dict()
            r["element"] = [int(el[0]), int(el[1])]
            rows.append(r)
        mrp = np.asarray(self.max_real_pole, dtype=float)
        fin = mrp[np.isfinite(mrp)]
        st = self.stability
        return {
            "success": bool(self.success), "feasible": bool(self.feasible), "stable": self.stable,
            "worst_margin_db": _jsonable_float(self.worst_margin_db),
            "worst_element": None if self.worst_element is None else list(self.worst_element),
            "specs": rows, "worst_cases": [w.to_dict() for w in self.worst_cases],
            "coverage": self.coverage.to_dict(), "n": int(self.n), "n_plants": int(self.n_plants),
            "n_omega": int(self.omega.size),
            "omega_range": [float(self.omega[0]), float(self.omega[-1])] if self.omega.size else None,
            "design_omega": None if self.design_omega is None else [float(w) for w in self.design_omega],
            "unstable_plants": [int(i) for i in self.unstable_plants],
            "unstable_parameters": [{k: float(v) for k, v in p.items()} for p in self.unstable_parameters],
            "unproven_plants": [int(i) for i in self.unproven_plants],
            "max_real_pole": _jsonable_float(float(fin.max())) if fin.size else None,
            "max_real_pole_per_plant": [_jsonable_float(x) for x in mrp],
            "ill_posed_plants": [] if st is None else [int(i) for i in st.ill_posed],
            "delay_plants": [] if st is None else [int(i) for i in st.delay_plants],
            "pade_order": None if st is None else st.pade_order,
            "nyquist_disagreements": [] if st is None else [int(i) for i in st.disagreements],
            "stability_coverage": self.stability_coverage,
            "box_stability": None if self.box_stability is None else self.box_stability.to_dict(),
            "tol_db": float(self.tol_db), "message": self.message, "notes": list(self.notes),
            "timings": {k: float(v) for k, v in self.timings.items()}, "dt": None,
        }

    def report(self) -> str:
        """Markdown text like ``qftopt verify``'s: a row per element spec, margins at the design
        frequencies, the violations, stability, coverage.

        Examples
        --------
        >>> import qftopt as qft
        >>> from qftopt.mimo import MatrixPlant
        >>> P = MatrixPlant.from_expressions([["1/(s+1)"]], {})
        >>> print(verify_mimo(P, [qft.Sensitivity(2.0)], [1.0], design_omega=[1.0]).report().splitlines()[0])
        | element | spec | band (rad/s) | worst margin (dB) | at omega (rad/s) | plant | band violated | verdict |
        """
        lines = ["| element | spec | band (rad/s) | worst margin (dB) | at omega (rad/s) | plant | band violated "
                 "| verdict |", "|---|---|---|---:|---:|---|---:|---|"]
        for s, el in zip(self.specs, self.elements):
            verdict = "ok" if s.ok else ("not checked" if np.isnan(s.worst_margin_db) else "VIOLATED")
            who = (_plant_text(s.at_plant, s.worst.parameters) if s.worst is not None
                   else str(s.at_plant)).replace("plant ", "")
            lines.append(f"| ({el[0]},{el[1]}) | {s.description} | [{s.band[0]:.3g}, {s.band[1]:.3g}] | "
                         f"{s.worst_margin_db:.4f} | {s.at_omega:.5g} | {who} | {100 * s.violated_fraction:.1f}% | "
                         f"{verdict} |")
        if self.design_omega is not None and self.specs:
            dom = [float(w) for w in self.design_omega]
            lines += ["", "Margin (dB, worst over plants) at the design frequencies:", "",
                      "| element | spec | " + " | ".join(f"{w:g}" for w in dom) + " |",
                      "|---|---|" + "---:|" * len(dom)]
            for s, el in zip(self.specs, self.elements):
                cells = ["" if s.design_margins_db.get(w) is None else f"{s.design_margins_db[w]:.3f}" for w in dom]
                lines.append(f"| ({el[0]},{el[1]}) | {s.kind} | " + " | ".join(cells) + " |")
        bad = self.counterexamples
        if bad:
            lines += ["", "Violations found:", ""]
            lines += [f"* {self.specs[w.spec_index].description}: {w.margin_db:.4g} dB {w.describe()} [{w.source}]"
                      for w in bad[:12]]
        lines.append("")
        stab = {True: "stable", False: "UNSTABLE", None: "not proven"}[self.stable]
        fin = self.max_real_pole[np.isfinite(self.max_real_pole)] if self.max_real_pole.size else np.empty(0)
        mrp = f"; max real part of the closed-loop poles {fin.max():.4g}" if fin.size else ""
        lines.append(f"Closed-loop stability of the {self.n} x {self.n} loop (eigenvalues of the interconnection) "
                     f"over {self.n_plants} plants: {stab}{mrp}.")
        if self.box_stability is not None:
            lines.append(self.box_stability.describe())
        if self.unstable_plants:
            lines.append(f"Unstable plants: {_index_list(self.unstable_plants)}.")
        if self.unstable_parameters:
            lines.append("Unstable plants between the samples: " + "; ".join(
                ", ".join(f"{k} = {v:.6g}" for k, v in p.items()) for p in self.unstable_parameters[:5]) + ".")
        if self.unproven_plants:
            lines.append(f"Undecided plants: {_index_list(self.unproven_plants)}.")
        lines.append(f"Coverage: {self.coverage.describe()}")
        for n in self.notes:
            lines.append(f"Note: {n}")
        lines.append("")
        lines.append(f"**{'SUCCESS' if self.success else 'FAILURE'}**: {self.message}")
        return "\n".join(lines)

    summary = report

    def plot(self, axes: Any = None, **kwargs: Any) -> Any:
        """Plot every element spec's worst margin over frequency, one panel an element
        (:func:`qftopt.plotting.plot_mimo_verification`); returns the Figure.

        Examples
        --------
        >>> fig = v.plot()  # doctest: +SKIP
        """
        from ..plotting import plot_mimo_verification

        return plot_mimo_verification(self, axes=axes, **kwargs)


def _message(checks: list, elements: list, feasible: bool, stable: bool | None, stab: MimoStability | None,
             unstable: list, unproven: list, unstable_visited: list, box: Any, n_plants: int, n: int,
             coverage: Coverage, pf_ok: bool | None) -> str:
    parts = []
    for c, el in zip(checks, elements):
        if np.isnan(c.worst_margin_db):
            parts.append(f"{c.kind} on ({el[0]},{el[1]}) was not checked (no grid frequency in its band)")
        elif not c.ok:
            where = c.worst.describe() if c.worst is not None else f"at omega = {c.at_omega:.4g} rad/s"
            parts.append(f"{c.kind}{'' if n == 1 and el == (1, 1) else f' on ({el[0]},{el[1]})'} is violated by {c.worst_margin_db:.3g} dB {where}"
                         + (f", {100 * c.violated_fraction:.1f}% of the grid band" if c.violated_fraction else ""))
    if unstable:
        j = unstable[0]
        what = ("ill-posed: I + P(inf) G(inf) is singular" if stab is not None and j in stab.ill_posed else
                f"max real pole {stab.max_real_pole[j]:.4g}")
        parts.append(f"the MIMO closed loop is unstable for {len(unstable)} of {n_plants} plants (e.g. plant {j}: "
                     f"{what})")
    if unstable_visited:
        p = unstable_visited[0]
        parts.append(f"the MIMO closed loop is unstable for {len(unstable_visited)} plants found by the worst-case "
                     "search (e.g. " + ", ".join(f"{k} = {v:.6g}" for k, v in p.items()) + ")")
    if box is not None and box.status == "violated":
        par = ", ".join(f"{k} = {v:.8g}" for k, v in box.counterexample.items())
        parts.append(f"the MIMO closed loop is unstable for a plant of the box between the samples ({par}: max real "
                     f"pole {box.counterexample_max_real_pole:.3g}; {box.reason})")
    if pf_ok is False:
        parts.append("a prefilter is unstable")
    if stable is None:
        why = "no rational plant models" if stab is None else "a pole within rounding of the axis, or Padé and Nyquist disagree"
        parts.append(f"closed-loop stability of {len(unproven) or n_plants} plants is not proven ({why})")
    if parts:
        return "Failed: " + "; ".join(parts) + "."
    worst = max((c.worst_margin_db for c in checks), default=-np.inf)
    nspec = f"{len(checks)} element spec{' holds' if len(checks) == 1 else 's hold'}"
    cov = f"{n_plants} plants of the box and a worst-case search ({coverage.search_plants} more plants)"
    span = f"[{coverage.omega_range[0]:.3g}, {coverage.omega_range[1]:.3g}] rad/s"
    lim = " and the limits omega -> 0, inf" if coverage.limits in ("exact", "extreme") else ""
    if box is not None and box.status == "proved":
        stab_txt = "closed-loop stability is proved for every plant of the box"
    else:
        more = f" and the {coverage.search_plants} searched plants" if coverage.search_plants else ""
        why = f" ({box.reason})" if box is not None else ""
        stab_txt = (f"the {n} x {n} closed loops of the {n_plants} sampled plants{more} are stable; stability between "
                    f"them is not proven{why}")
    return (f"Verified: {nspec} on {coverage.n_omega} frequencies in {span}{lim} x {cov} (worst margin {worst:.3g} "
            f"dB) and {stab_txt}.")


# ------------------------------------------------------------------ the verification
@single_blas_threaded
def verify_mimo(plant_or_templates: Any, specs: Sequence[Any], controllers: Sequence[Any], *,
                prefilters: Sequence[Any] | None = None, omega: Any = None,
                plants: Mapping[str, Any] | str | None = None, tol_db: float = 1e-6, design_omega: Any = None,
                search: bool = True, pade_order: int | None = None, nyquist: bool | None = None,
                extra_omega: Any = None, prove_stability: bool = True) -> MimoVerification:
    """Verify a diagonal MIMO design on the whole loop, for the worst plant of the box, with stability.

    Parameters
    ----------
    plant_or_templates : MatrixPlant or MatrixTemplateSet
        The plant matrix over its parameter box (a MatrixTemplateSet: its plant, with its own samples
        unless ``plants`` is given).
    specs : sequence of Spec
        Element specs (``element=(i, j)``, 1-based); on a 1 x 1 matrix a spec without element is (1, 1).
    controllers : sequence
        ``[g_1, ..., g_n]``: continuous, proper python-control TFs or numbers.
    prefilters : sequence, optional
        ``[f_1, ..., f_n]``, the diagonal prefilter (None entries: 1) for the tracking specs.
    omega : array_like, optional
        A grid used as given (no limits).
    plants : "dense" or dict, optional
        ``"dense"`` (default): the box's edges densely sampled plus an interior grid; or the sampling
        options of :meth:`MatrixPlant.sample`.
    tol_db : float
        A spec holds where its margin is ``<= tol_db``.
    design_omega : array_like, optional
        Design frequencies (per-frequency margins; grid anchors).
    search : bool
        Run the worst-case search over the box.
    pade_order : int, optional
        Padé order of the element delays for the eigenvalue check (default: the SISO rule).
    nyquist : bool, optional
        Generalized Nyquist cross-check: every plant (True), none (False), the delayed ones (None).
    extra_omega : array_like, optional
        Frequencies added to the grid.
    prove_stability : bool
        Search the box for plants on the stability boundary (``det(I + P G)(j omega) = 0``).

    Returns
    -------
    MimoVerification

    Raises
    ------
    InputError
        A wrong number of controllers or prefilters, a spec without element on an ``n x n`` plant
        (``n > 1``), an element outside the matrix, tracking off the diagonal, a discrete controller.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> from qftopt.mimo import MatrixPlant
    >>> P = MatrixPlant.from_expressions([["1/(s+1)", "0"], ["0", "1/(s+1)"]], {})
    >>> try:
    ...     verify_mimo(P, [qft.Sensitivity(2.0, element=(1, 1))], [1.0])
    ... except InputError as err:
    ...     print(err)
    1 controller for a 2 x 2 plant: a diagonal controller needs one per loop
    """
    t_start = time.perf_counter()
    specs = list(specs)
    tol_db = float(tol_db)
    fam = _family(plant_or_templates, plants, design_omega)
    n = fam.plant.n
    elements = [element_of(s, n, k) for k, s in enumerate(specs)]
    ctrl = _systems(controllers, n, "controller")
    pf = _systems(prefilters, n, "prefilter") if prefilters is not None else []
    g_eval, f_eval = _diag_eval(ctrl), _diag_eval(pf)
    dom = fam.design_omega
    if dom is None:
        lists = [s.omega for s in specs if getattr(s, "omega", None) is not None]
        dom = np.unique(np.concatenate(lists)) if lists else None
    notes: list[str] = []
    timings: dict = {}
    # 1. stability of the sampled plants
    t0 = time.perf_counter()
    refw = dom if dom is not None else (np.asarray(omega, float) if omega is not None else np.array([1.0]))
    ref = (float(np.min(refw)), float(np.max(refw)))
    models = fam.plant.rational_models(fam.samples)
    stab = (mimo_stability(fam.plant, fam.samples, ctrl, w_lo=ref[0], w_hi=ref[1], pade_order=pade_order,
                           nyquist=nyquist) if models is not None else None)
    timings["stability_s"] = time.perf_counter() - t0
    # 2. the grid; 3. margins on it, at the design frequencies, in the limits
    t0 = time.perf_counter()
    plan, limit_mode = _plan(fam, specs, dom, omega, extra_omega, ctrl, pf, models, stab)
    grid = plan.omega
    curves, dropped = _evaluate_grid(fam, specs, grid, g_eval, f_eval)
    if np.any(dropped):
        notes.append(f"{int(dropped.sum())} grid frequencies dropped (a plant element or a controller has a pole on "
                     f"the imaginary axis there), e.g. omega = {grid[dropped][0]:.6g} rad/s")
    rows_d = _design_margins(fam, specs, dom, g_eval, f_eval)
    lims = _limits(fam, specs, grid, limit_mode, g_eval, f_eval, ctrl, pf, models)
    refine = omega is None
    peaks = [_refine(fam, s, c, g_eval, f_eval, tol_db, 8 if models is not None else 3) if refine else []
             for s, c in zip(specs, curves)]
    timings["grid_s"] = time.perf_counter() - t0
    pre_worst = [max([p.margin_db for p in pk] + [float(np.max(c.margin)) if c.margin.size else -np.inf]
                     + [float(np.max(v)) for v in lm.values() if np.size(v)]) for pk, c, lm in zip(peaks, curves, lims)]
    # 4. the worst-case search over the box
    t0 = time.perf_counter()
    searches: list = [None] * len(specs)
    unstable_visited: list[dict] = []
    n_visited = 0
    if search and fam.plant.uncertain_names and refine:
        searches = _searches(fam, specs, peaks, lims, pre_worst, tol_db, grid, g_eval, f_eval)
        if stab is not None:
            unstable_visited, n_visited, more = _visited_stability(fam, searches, ctrl, ref, stab.pade_order)
            notes += more
        else:
            n_visited = len({tuple(np.round(v, 12)) for o in searches for v in o.visited})
    timings["search_s"] = time.perf_counter() - t0
    # 5. stability over the box
    t0 = time.perf_counter()
    box = _box(fam, stab, grid, ctrl, g_eval, ref, prove_stability)
    timings["box_stability_s"] = time.perf_counter() - t0
    # 6. the rows, the verdicts
    from ..verify import _spec_check, _spec_worst

    cands = [_spec_worst(k, s, curves[k], peaks[k], lims[k], searches[k], fam, tol_db) for k, s in enumerate(specs)]
    checks = [_spec_check(s, curves[k], cands[k], rows_d[k], lims[k], tol_db, spread=not pf)
              for k, s in enumerate(specs)]
    worst_cases = tuple(w for c in cands for w in _keep_worst(c, tol_db))
    finite = [c.worst_margin_db for c in checks if not np.isnan(c.worst_margin_db)]
    worst = max(finite) if finite else (float("nan") if checks else -np.inf)
    worst_el = elements[int(np.nanargmax([c.worst_margin_db for c in checks]))] if finite else None
    feasible = all(c.ok for c in checks)
    from ..verify.stability import prefilter_stable

    pf_ok = None if not pf else all(prefilter_stable(*f) for f in pf)
    if stab is None:
        unstable, unproven = [], list(range(fam.n_plants))
        notes.append("no rational plant models: closed-loop stability cannot be proven")
    else:
        unstable, unproven = list(stab.unstable), list(stab.unproven)
        notes = list(stab.notes) + notes
    if unstable or pf_ok is False or unstable_visited or (box is not None and box.status == "violated"):
        stable: bool | None = False
    else:
        stable = None if unproven else True
    success = bool(feasible and stable is True)
    ss = [s for s in searches if s is not None]
    coverage = Coverage((float(grid[0]), float(grid[-1])), int(grid.size), limit_mode, plan.description, fam.kind,
                        fam.n_plants, fam.n_edge, fam.n_interior, sum(s.starts for s in ss),
                        sum(s.evaluations for s in ss), n_visited, float(sum(s.time_s for s in ss)),
                        extra_omega=() if extra_omega is None or omega is not None else
                        tuple(float(w) for w in np.atleast_1d(np.asarray(extra_omega, float))))
    message = _message(checks, elements, feasible, stable, stab, unstable, unproven, unstable_visited, box,
                       fam.n_plants, n, coverage, pf_ok)
    unstable_params = tuple(unstable_visited) + ((box.counterexample,) if box is not None and
                                                 box.status == "violated" else ())
    names = fam.plant.uncertain_names
    cols = [fam.samples.names.index(k) for k in names]
    timings["total_s"] = time.perf_counter() - t_start
    return MimoVerification(
        success=success, feasible=bool(feasible), stable=stable, worst_margin_db=float(worst), specs=tuple(checks),
        elements=tuple(elements), worst_element=worst_el, unstable_plants=tuple(unstable),
        unproven_plants=tuple(unproven), unstable_parameters=unstable_params,
        max_real_pole=stab.max_real_pole if stab is not None else np.full(fam.n_plants, np.nan),
        n_plants=fam.n_plants, omega=grid, message=message, coverage=coverage, tol_db=tol_db, design_omega=dom,
        box_stability=box, stability=stab, worst_cases=worst_cases, notes=tuple(notes),
        parameter_names=tuple(names), plant_parameters=np.array(fam.samples.values[:, cols]), n=n,
        timings=timings)


def _keep_worst(cands: list, tol_db: float) -> list:
    from ..verify import _keep_worst as keep

    return keep(cands, tol_db)


def _box(fam: _MimoFamily, stab: MimoStability | None, grid: np.ndarray, ctrl: list, g_eval: Any, ref: tuple,
         enabled: bool) -> Any:
    """Stability over the box: the det(I + P G) zero search between the samples (:mod:`.stability`)."""
    from ..verify.zero_exclusion import BoxStability

    if stab is None:
        return BoxStability("sampled", "no rational plant models")
    if not fam.plant.uncertain_names:
        return (BoxStability("proved", "the box is a single plant, checked by eigenvalues")
                if all(s is True for s in stab.status) else
                BoxStability("sampled", "the plant's closed loop is not proven stable"))
    if not enabled:
        return BoxStability("sampled", "the box check was not requested (prove_stability=False)")
    from .stability import box_stability

    return box_stability(fam, stab, grid, ctrl, g_eval, ref)
