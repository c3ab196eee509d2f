"""Verification of a QFT design: every spec on its whole band, the worst plant of the box, stability.

QFT bounds imposed at a handful of design frequencies prove neither that the
specifications hold between (or beyond) those frequencies, nor between the
sampled plants, nor that the closed loops are stable.  :func:`verify` checks

* **the whole frequency axis** (:mod:`.frequency`, :mod:`qftopt.limits`):
  each spec on its band, and a spec without a band on all of ``(0, inf)``:
  the limits ``omega -> 0`` and ``omega -> inf`` exactly from the rational
  models, and a grid that follows the loop (from well below the smallest to
  well above the largest pole, zero and delay scale of controller, plants,
  prefilter and weights, past every frequency where some ``|L|`` is still
  near 1), refined at lightly damped closed-loop poles; every local maximum
  that can matter is refined by a one-dimensional maximization
  (:mod:`.margins`);
* **the worst plant of the box** (:mod:`.family`, :mod:`.worst_case`): for
  an :class:`~qftopt.plant.UncertainPlant`, every edge of the parameter box
  densely sampled and an interior grid, then a bounded local maximization of
  each spec's margin over (parameters, frequency) from the worst sampled
  points; a family given only by samples is checked as sampled, and says so;
* **closed-loop stability** (:mod:`.stability`) of every sampled plant and of
  every plant the search visits, from eigenvalues of state-space
  realizations (never from frequency-domain margins alone);
* **stability over the whole box** (:mod:`.zero_exclusion`): a search for
  plants of the box on the stability boundary (``1 + L = 0`` on the axis)
  from the grid's smallest ``|1 + L| / (1 + |L|)``, an unstable plant next
  to one confirmed by eigenvalues; and, for a plant given as an expression,
  a proof by zero exclusion (interval enclosures over the box and the whole
  axis).  ``Verification.box_stability`` says which: ``"proved"``,
  ``"violated"`` or ``"sampled"`` (and why).

The result (:mod:`.result`) names the worst points found (frequency, plant,
parameters) and what was covered.

Examples
--------
>>> import control, qftopt as qft
>>> plant = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
>>> v = qft.verify(plant, [qft.RobustStability(1.3)], control.tf([0.5], [1]), design_omega=[0.1, 1, 10])
>>> v.success, v.stable, v.coverage.family
(True, True, 'box')
"""
from __future__ import annotations

import math
import time
from typing import Any, Mapping, Sequence

import numpy as np

from .._blas import single_blas_threaded
from ..exceptions import InputError
from ._common import _index_list, _system_coefficients
from .family import Family, dense_samples, family_of, sampling_options
from .frequency import GridPlan, lattice, log_grid, log_weights, plan_grid
from .margins import Peak, SpecCurve, design_margins, evaluate_on_grid, nominal_margins, refine_peaks
from .result import Coverage, NominalMargins, SpecCheck, Verification, WorstCase
from .stability import FamilyStability, closed_loop_poles, family_stability, pade_coefficients, prefilter_stable
from .worst_case import SearchOutcome, SearchStart, search_box
from .zero_exclusion import NODE_BUDGET, BoxStability, box_stability
from .discrete import C2DCheck, C2DRow, IntersampleCheck, c2d_check, intersample

__all__ = ["verify", "Verification", "SpecCheck", "NominalMargins", "WorstCase", "Coverage", "closed_loop_poles",
           "pade_coefficients", "log_grid", "family_stability", "dense_samples", "BoxStability", "NODE_BUDGET",
           "c2d_check", "C2DCheck", "C2DRow", "intersample", "IntersampleCheck"]

_SEARCH_STARTS = 3          # local searches per spec (from its worst refined peaks)
_SEARCH_WINDOW_DB = 3.0     # ... that are within this of the spec's worst or of the tolerance
_VIOLATED_DB = 0.5          # a spec violated by more than this on the samples gets one search only
_LIMIT_PROXY = 1e-6         # the search of a limit evaluates at omega_min * this (omega_max / this)


def _design_frequencies(fam: Family, specs: Sequence[Any]) -> np.ndarray | None:
    if fam.design_omega is not None:
        return np.unique(np.asarray(fam.design_omega, dtype=float))
    lists = [s.omega for s in specs if getattr(s, "omega", None) is not None]
    return np.unique(np.concatenate(lists)) if lists else None


def _evaluator(coef: tuple[np.ndarray, np.ndarray] | None):
    if coef is None:
        return None
    num, den = coef

    def ev(w: np.ndarray) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        with np.errstate(all="ignore"):
            return np.polyval(num, s) / np.polyval(den, s)
    return ev


def _stability(fam: Family, ctrl: tuple, dom: np.ndarray | None, omega: Any, pade_order: int | None,
               nyquist: bool | None) -> FamilyStability | None:
    """Stability of the sampled plants (None without rational models)."""
    if not fam.rows:
        return None
    ref = dom if dom is not None else (np.asarray(omega, float) if omega is not None else np.array([1.0]))
    return family_stability(fam.rows, ctrl, w_lo=float(np.min(ref)), w_hi=float(np.max(ref)),
                            pade_order=pade_order, nyquist=nyquist)


def _grid(fam: Family, specs: Sequence[Any], dom: np.ndarray | None, omega: Any, extra: Any, ctrl: tuple,
          pf: tuple | None, stab: FamilyStability | None, g_eval: Any) -> tuple[GridPlan, str]:
    """The grid plan and how the limits are covered (``Coverage.limits``)."""
    banded = all(getattr(s, "omega", None) is not None for s in specs)
    if omega is not None:
        grid = np.unique(np.atleast_1d(np.asarray(omega, dtype=float)).ravel())
        if grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
            raise InputError("omega must be positive finite frequencies in rad/s")
        return GridPlan(grid, (grid[0], grid[-1]), math.inf, "the grid given (omega=)"), "grid"
    if fam.response is None:
        return GridPlan(np.asarray(fam.fixed_values[0], float), (0, 0), math.inf,
                        "the design frequencies (frequency-response data)"), "none" if banded else "sampled"
    if dom is None and extra is None:
        raise InputError("no frequencies to build the grid from: give omega= or design_omega= "
                         "(or specs with frequency lists)")
    probe = None
    if not fam.rows:
        def probe(w: np.ndarray) -> np.ndarray:
            return np.nanmax(np.abs(g_eval(w)[:, None] * fam.evaluate(w)), axis=1)
    plan = plan_grid(design_omega=dom, specs=specs, rows=fam.rows, controller=ctrl, prefilter=pf,
                     poles=stab.poles if stab is not None else [], extra=extra, probe=probe,
                     models=fam.models)
    if banded:
        return plan, "none"
    if not fam.rows or any(r[0].size > r[1].size for r in fam.rows):
        return plan, "sampled"
    return plan, "exact" if fam.exact_models else "models"


def _limits(fam: Family, specs: Sequence[Any], ctrl: tuple, pf: tuple | None, mode: str) -> list[dict]:
    """Limit margins ``{"0": per-plant array, "inf": ...}`` of every band-less spec (empty dict otherwise)."""
    from ..limits import spec_limits

    out: list[dict] = []
    for s in specs:
        if mode not in ("exact", "models") or getattr(s, "omega", None) is not None:
            out.append({})
            continue
        out.append(spec_limits(s, fam.models, ctrl, pf))
    return out


def _search_starts(fam: Family, peaks: list[Peak], lim: dict, worst: float, tol_db: float,
                   grid: np.ndarray, spread: bool, nyquist: float | None = None) -> list[SearchStart]:
    """Starts of the worst-case search of one spec: its worst refined peaks (and limits) that are
    within a few dB of its worst margin or of the tolerance."""
    unc = [fam.samples.names.index(k) for k in fam.plant.uncertain_names]
    floor = min(worst, tol_db) - _SEARCH_WINDOW_DB
    # a spec that the samples already violate clearly needs one search (for the counterexample), not three
    n_max = 1 if worst > tol_db + _VIOLATED_DB else _SEARCH_STARTS
    starts: list[SearchStart] = []
    for p in peaks:
        if len(starts) >= n_max or not np.isfinite(p.margin_db) or p.margin_db < floor:
            continue
        th = fam.samples.values[p.plant, unc]
        th_low = fam.samples.values[p.plant_low, unc] if spread and p.plant_low >= 0 else None
        if spread and th_low is None:
            continue
        starts.append(SearchStart(th, p.omega, th_low))
    for end, vals in lim.items():
        if spread or not np.any(np.isfinite(vals)):
            continue
        j = int(np.nanargmax(np.where(np.isfinite(vals), vals, -np.inf)))
        if np.isfinite(vals[j]) and vals[j] >= floor:
            w = grid[0] * _LIMIT_PROXY if end == "0" else (grid[-1] / _LIMIT_PROXY if nyquist is None else nyquist)
            starts.append(SearchStart(fam.samples.values[j, unc], w, None, fixed_omega=True))
    return starts


def _search(fam: Family, specs: Sequence[Any], peaks: list[list[Peak]], limits: list[dict], worst: list[float],
            tol_db: float, grid: np.ndarray, g_eval: Any, f_eval: Any, nyquist: float | None = None
            ) -> list[SearchOutcome]:
    """The worst-case search of every spec (box families with uncertain parameters only); a sampled
    family's search stays below ``nyquist = pi/T`` (its limit at z = -1 is searched at pi/T)."""
    from ..specs import Tracking

    out = []
    top = grid[-1] / _LIMIT_PROXY if nyquist is None else nyquist
    for k, s in enumerate(specs):
        spread = isinstance(s, Tracking) and f_eval is None
        starts = _search_starts(fam, peaks[k], limits[k], worst[k], tol_db, grid, spread, nyquist)
        if not _searchable(s, grid):
            starts = []         # a bilinear spec's coefficients exist for the sampled plants only
        band = (s.omega[0], s.omega[-1]) if getattr(s, "omega", None) is not None else (grid[0] * _LIMIT_PROXY, top)
        out.append(search_box(fam.plant, s, starts, g_eval, f_eval, band))
    return out


def _searchable(spec: Any, grid: np.ndarray) -> bool:
    """Whether the box search can evaluate ``spec`` at plants off the samples: not a bilinear spec whose
    coefficients have a column per sampled plant (they do not broadcast to a new plant)."""
    from ..exceptions import SpecError

    if getattr(spec, "numerator", None) != "AB":
        return True
    try:
        spec.coefficients_at(grid[:1], 1)
    except SpecError:
        return False
    return True


def _visited_stability(fam: Family, outcomes: list[SearchOutcome], ctrl: tuple, dom: np.ndarray | None
                       ) -> tuple[list[dict], int, list[str]]:
    """Stability of every plant the search visited: (unstable parameter dicts, plants checked, notes)."""
    pts = [v for o in outcomes for v in o.visited]
    if not pts or not fam.plant.is_rational:
        return [], len(pts), ([] if not pts else ["the plant is not rational: the plants visited by the search "
                                                   "were not checked for stability"])
    X = np.unique(np.round(np.array(pts), 12), axis=0)
    names = fam.plant.uncertain_names
    models = fam.plant.rational_models({k: X[:, j] for j, k in enumerate(names)})
    if models is None:
        return [], len(X), ["no rational models for the searched plants: their stability was not checked"]
    from .stability import plant_rows

    ref = dom if dom is not None else np.array([1.0])
    st = family_stability(plant_rows(models), ctrl, w_lo=float(ref.min()), w_hi=float(ref.max()), nyquist=False)
    bad = [j for j, s in enumerate(st.status) if s is False]
    unstable = [{k: float(X[j, i]) for i, k in enumerate(names)} for j in bad]
    return unstable, len(X), []


def _spec_worst(k: int, spec: Any, curve: SpecCurve, peaks: list[Peak], lim: dict, search: SearchOutcome | None,
                fam: Family, tol_db: float, w_inf: float = math.inf) -> list[WorstCase]:
    """Every candidate worst point of one spec, largest margin first (the limit at the top end is
    reported at ``w_inf``: ``inf``, or ``pi/T`` for a sampled loop)."""
    names = fam.plant.uncertain_names if fam.plant is not None else ()
    cands = [WorstCase(spec.kind, k, p.margin_db, p.omega, p.plant, fam.parameters(p.plant), "refined",
                       p.plant_low, fam.parameters(p.plant_low) if p.plant_low >= 0 else None) for p in peaks]
    for end, vals in lim.items():
        if np.size(vals):
            j = int(np.argmax(np.where(np.isnan(vals), -np.inf, vals)))
            cands.append(WorstCase(spec.kind, k, float(vals[j]), 0.0 if end == "0" else w_inf, j,
                                   fam.parameters(j), "limit"))
    if search is not None:
        best_sampled = max((c.margin_db for c in cands), default=-math.inf)
        for m, w, th, tl in zip(search.margin_db, search.omega, search.theta, search.theta_low):
            if not m > best_sampled + 1e-9:
                continue        # nothing beyond the sampled plants
            par = {n: float(v) for n, v in zip(names, th)}
            low = None if tl is None else {n: float(v) for n, v in zip(names, tl)}
            cands.append(WorstCase(spec.kind, k, float(m), float(w), _sample_index(fam, th), par, "search",
                                   -1 if tl is None else _sample_index(fam, tl), low))
    if curve.omega.size:
        i = int(np.argmax(curve.margin))
        pl = -1 if curve.plant_low is None else int(curve.plant_low[i])
        cands.append(WorstCase(spec.kind, k, float(curve.margin[i]), float(curve.omega[i]), int(curve.plant[i]),
                               fam.parameters(int(curve.plant[i])), "grid", pl,
                               fam.parameters(pl) if pl >= 0 else None))
    return sorted(cands, key=lambda c: -c.margin_db if not math.isnan(c.margin_db) else math.inf)


def _sample_index(fam: Family, theta: np.ndarray) -> int:
    """Index of the sampled plant with these uncertain parameters (-1 if none)."""
    unc = [fam.samples.names.index(k) for k in fam.plant.uncertain_names]
    hit = np.flatnonzero(np.all(np.isclose(fam.samples.values[:, unc], theta, rtol=1e-12, atol=1e-14), axis=1))
    return int(hit[0]) if hit.size else -1


def _spec_check(spec: Any, curve: SpecCurve, cands: list[WorstCase], design_row: dict, lim: dict,
                tol_db: float, spread: bool = False, w_inf: float = math.inf) -> SpecCheck:
    from ..specs import Tracking

    band = (spec.omega[0], spec.omega[-1]) if getattr(spec, "omega", None) is not None else (0.0, w_inf)
    desc = spec.describe(spread=True) if spread and isinstance(spec, Tracking) else spec.describe()
    lim_db = {e: float(np.max(v)) for e, v in lim.items() if np.size(v)}
    if not cands:
        return SpecCheck(spec.kind, desc, float("nan"), float("nan"), -1, design_row, 0.0,
                         np.empty(0), np.empty(0), tol_db, band, lim_db, None)
    w = cands[0]
    frac = 0.0
    if curve.omega.size:
        wts = log_weights(curve.omega)
        frac = float(np.sum(wts[curve.margin > tol_db]) / np.sum(wts))
    return SpecCheck(spec.kind, desc, float(w.margin_db), float(w.omega), int(w.plant), design_row,
                     frac, curve.omega, curve.margin, tol_db, band, lim_db, w)


def _verdicts(stab: FamilyStability | None, n: int, pf_ok: bool | None, unstable_visited: list,
              box: BoxStability | None = None) -> tuple[bool | None, list[int], list[int]]:
    if stab is None:
        unstable, unproven = [], list(range(n))
    else:
        unstable, unproven = list(stab.unstable), list(stab.unproven)
    if unstable or pf_ok is False or unstable_visited or (box is not None and box.status == "violated"):
        return False, unstable, unproven
    return (None if unproven else True), unstable, unproven


def _message(checks: list[SpecCheck], feasible: bool, stable: bool | None, unstable: list[int],
             unproven: list[int], stab: FamilyStability | None, pf_ok: bool | None, n: int, n_omega: int,
             assumed: bool, unstable_visited: list[dict], coverage: Coverage, box: BoxStability | None = None,
             fam: Family | None = None) -> str:
    dt = coverage.dt
    parts = []
    for c in checks:
        if np.isnan(c.worst_margin_db):
            parts.append(f"{c.kind} was not checked (no grid frequency in its band)")
        elif not c.ok:
            where = c.worst.describe() if c.worst is not None else f"at omega = {c.at_omega:.4g} rad/s"
            parts.append(f"{c.kind} is violated by {c.worst_margin_db:.3g} dB {where}"
                         + (f", {100 * c.violated_fraction:.1f}% of the grid band" if c.violated_fraction else ""))
    if unstable:
        j = unstable[0]
        if stab is not None and j in stab.ill_posed:
            what = ("ill-posed: 1 + G(inf)P(inf) = 0, or a neutral delay loop" if dt is None else
                    "ill-posed: 1 + G(inf)H(inf) = 0, a non-causal sampled loop")
        elif dt is None:
            what = f"max real pole {stab.max_real_pole[j]:.4g}"
        else:
            what = f"largest closed-loop |z| {1.0 + stab.max_real_pole[j]:.6g} >= 1"
        par = fam.parameters(j) if fam is not None and dt is not None else None
        who = f"plant {j}" + (" (" + ", ".join(f"{k} = {v:.6g}" for k, v in par.items()) + ")" if par else "")
        parts.append(f"the closed loop is unstable for {len(unstable)} of {n} plants (e.g. {who}: {what})")
    if unstable_visited:
        p = unstable_visited[0]
        parts.append(f"the closed loop is unstable for {len(unstable_visited)} plants found by the worst-case "
                     "search (e.g. " + ", ".join(f"{k} = {v:.6g}" for k, v in p.items()) + ")")
    if box is not None and box.status == "violated":
        par = ", ".join(f"{k} = {v:.8g}" for k, v in box.counterexample.items())
        pole = (f"max real pole {box.counterexample_max_real_pole:.3g}" if dt is None else
                f"largest closed-loop |z| {1.0 + box.counterexample_max_real_pole:.6g}")
        parts.append(f"the closed loop is unstable for a plant of the box between the samples ({par}: {pole}; "
                     f"{box.reason})")
    if pf_ok is False:
        parts.append("the prefilter is unstable")
    if stable is None and not assumed:
        why = ("Padé and Nyquist disagree or are inconclusive" if stab is not None and stab.disagreements
               else "no usable rational model" if stab is None else "a pole too close to the axis to decide")
        parts.append(f"closed-loop stability of {len(unproven) or n} plants is not proven ({why})")
    at = "" if dt is None else f" (the sampled loop at the sampling instants, T = {dt:g} s)"
    if parts:
        return f"Failed{at}: " + "; ".join(parts) + "."
    worst = max((c.worst_margin_db for c in checks), default=-np.inf)
    nspec = f"{len(checks)} spec{' holds' if len(checks) == 1 else 's hold'}"
    stab_txt = (f"closed-loop stability of {len(unproven) or n} plants is assumed, not proven" if assumed
                else _stability_text(box, n, coverage))
    cov = {"box": f"{n} plants of the box and a worst-case search ({coverage.search_plants} more plants)",
           "sampled": f"{n} sampled plants", "frd": f"{n} plants (design frequencies only)"}[coverage.family]
    hi = f"{coverage.omega_range[1]:.3g}" if dt is None else f"{coverage.omega_range[1]:.6g}"    # pi/T in full
    span = f"[{coverage.omega_range[0]:.3g}, {hi}] rad/s"
    lim = ("" if coverage.limits not in ("exact", "models") else " and the limits omega -> 0, inf" if dt is None
           else " and the limits omega -> 0 (z = 1), pi/T (z = -1)")
    if lim and any(c.kind == "bilinear" for c in checks):
        lim += " (not those of the bilinear specs)"
    return (f"Verified{at}: {nspec} on {n_omega} frequencies in {span}{lim} x {cov} (worst margin {worst:.3g} dB) "
            f"and {stab_txt}.")


def _stability_text(box: BoxStability | None, n: int, coverage: Coverage) -> str:
    """What the success message says of stability: proved for the box, or for the samples only."""
    if box is not None and box.status == "proved":
        if coverage.dt is not None:
            return "the closed loop of the plant is stable (|z| < 1)"
        return "closed-loop stability is proved for every plant of the box (zero exclusion)"
    more = f" and the {coverage.search_plants} searched plants" if coverage.search_plants else ""
    why = f" ({box.reason})" if box is not None else ""
    unit = "" if coverage.dt is None else " (|z| < 1)"
    return (f"the closed loops of the {n} sampled plants{more} are stable{unit}; stability between them is not "
            f"proven{why}")


def _box_stability(fam: Family, stab: FamilyStability | None, grid: np.ndarray, ctrl: tuple, g_eval: Any,
                   dom: np.ndarray | None, enabled: bool, node_budget: int) -> BoxStability:
    """Stability over the box (:mod:`.zero_exclusion`), or why only the samples were checked."""
    if fam.kind == "frd":
        return BoxStability("sampled", "frequency-response data: the plants are known at the design frequencies only")
    if fam.kind != "box" or fam.plant is None:
        return BoxStability("sampled", "the family is given by its samples (no parameter box between them)")
    if stab is None:
        return BoxStability("sampled", "no rational plant models")
    if not fam.plant.uncertain_names:
        return (BoxStability("proved", "the box is a single plant, checked by eigenvalues")
                if all(s is True for s in stab.status) else
                BoxStability("sampled", "the plant's closed loop is not proven stable"))
    if not enabled:
        return BoxStability("sampled", "the box check was not requested (prove_stability=False)")
    names = fam.plant.uncertain_names
    cols = [fam.samples.names.index(k) for k in names]
    theta = np.asarray(fam.samples.values[:, cols], dtype=float)
    ref = dom if dom is not None else np.array([float(grid[0]), float(grid[-1])])
    return box_stability(fam.plant, theta, stab.status, grid, fam.evaluate, ctrl, g_eval,
                         (float(np.min(ref)), float(np.max(ref))), anchor_index=fam.nominal_index,
                         node_budget=node_budget)


@single_blas_threaded
def verify(templates_or_plant: Any, specs: Sequence[Any], controller: Any, *, prefilter: Any = None,
           omega: Any = None, plants: Mapping[str, Any] | str | None = None, tol_db: float = 1e-6,
           design_omega: Any = None, pade_order: int | None = None, assume_stable: bool = False,
           nyquist: bool | None = None, extra_omega: Any = None, search: bool = True,
           prove_stability: bool = True, node_budget: int = NODE_BUDGET,
           intersample: bool | Mapping[str, Any] = False) -> Verification:
    """Verify a QFT design on the whole frequency axis, for the worst plant of the box, with stability.

    A sampled family (a :class:`~qftopt.sampled.SampledPlant`, or a
    :class:`~qftopt.templates.TemplateSet` with ``dt = T``) is verified in z
    with a discrete controller (:mod:`.discrete`): the same checks and result
    on ``(0, pi/T]``, frequencies physical, the limits at ``z = 1`` and
    ``z = -1``, stability by the closed-loop roots in z (``|z| < 1``); it
    certifies the loop at the sampling instants.

    Parameters
    ----------
    templates_or_plant : TemplateSet, UncertainPlant or SampledPlant
        The plant family.  An :class:`~qftopt.plant.UncertainPlant` (or a
        :class:`~qftopt.sampled.SampledPlant`) is a parameter box, sampled
        with ``plants`` and searched between the samples; a
        :class:`~qftopt.templates.TemplateSet` is evaluated at any frequency
        through its plant, rational models or response function (a
        TemplateSet with a plant is searched like a box).
    specs : sequence of Spec
        The specifications; each is checked on its band (a spec without one
        on all of ``(0, inf)``).
    controller : control.TransferFunction or float
        The controller ``G`` (SISO, proper; continuous for a continuous
        family, discrete with the family's ``dt`` for a sampled one: a
        mismatch is an InputError).
    prefilter : control.TransferFunction or float, optional
        The prefilter ``F`` (same time base as the family).  With it,
        :class:`~qftopt.specs.Tracking` checks the absolute tolerances
        ``|T_l| <= |F T_k| <= |T_u|``; without, the spread of ``|T_k|`` over
        the plants.  Its own stability is checked.
    omega : array_like, optional
        A grid used *as given* instead of the coverage described in the
        module docstring (no limits; the search stays within its range).
    plants : dict or "dense", optional
        ``"dense"`` (the default for an UncertainPlant): every edge of the
        box densely sampled plus an interior grid
        (:func:`~qftopt.verify.family.dense_samples`); or sampling options
        ``{"method", "points", "samples", "seed"}`` of
        :meth:`UncertainPlant.sample`.  Given with a TemplateSet, its plant
        is resampled (the default there is the templates' own plants).
    tol_db : float
        A spec holds where its margin is ``<= tol_db``.
    design_omega : array_like, optional
        Design frequencies (rad/s) for the per-design-frequency margins;
        default: the templates' frequencies, else the union of the specs'
        frequency lists.
    pade_order : int, optional
        Order of the diagonal Padé approximants of the delays (default: the
        smallest with phase error <= 1 deg up to three times the highest
        frequency where some ``|L_k|`` is >= 1).
    assume_stable : bool
        Treat plants *without a rational model* as closed-loop stable for
        ``success`` (nothing is proven: ``stable`` stays None).
    nyquist : bool, optional
        Nyquist count for every rational plant (True), none (False), or the
        plants with a delay only (None, default).
    extra_omega : array_like, optional
        Frequencies added to the grid (a problem file's ``verify_frequencies``).
    search : bool
        Run the worst-case search over the parameter box (default True).
    prove_stability : bool
        Check stability over the whole box (default True,
        :mod:`.zero_exclusion`): search for plants on the stability boundary
        and, for an expression plant, prove zero exclusion; the outcome is
        ``Verification.box_stability``.
    node_budget : int
        Boxes of (parameters, frequency) the proof may evaluate (a
        deterministic budget; when spent, stability is reported as checked
        on the sampled plants only).
    intersample : bool or dict
        Sampled families only: also simulate the hybrid loop (continuous
        plants, zero-order hold, the discrete controller) for the box's
        edges and nominal (:func:`.discrete.intersample`; a dict passes its
        options) and report the inter-sample ripple in
        ``Verification.intersample`` (information: it does not change
        ``success``).  Off by default (it costs a simulation).

    Returns
    -------
    Verification

    Raises
    ------
    InputError
        Bad controller or prefilter (improper, MIMO, a time base other than
        the family's), no frequencies to build a grid from, an explicit
        ``omega`` where the family cannot be evaluated; for a sampled family
        a design frequency or spec band at or above ``pi/T``.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)},
    ...                                            {"k": 1, "a": 1})
    >>> G = control.tf([30 / 5, 30], [1 / 300, 1])
    >>> v = qft.verify(plant, [qft.RobustStability(1.2)], G, design_omega=[0.1, 1, 10])
    >>> v.stable, v.feasible
    (True, False)
    >>> c = v.specs[0]
    >>> round(c.worst_margin_db, 2), round(c.at_omega), c.worst.parameters  # far above the design band
    (1.84, 367, {'k': 10.0, 'a': 10.0})
    >>> max(c.design_margins_db.values()) < 0
    True

    The same design sampled at 1 kHz (Tustin), verified in z on ``(0, pi/T]``:

    >>> vd = qft.verify(plant.discretize(0.001), [qft.RobustStability(1.2)], qft.discretize_controller(G, 0.001),
    ...                 design_omega=[0.1, 1, 10])
    >>> vd.dt, vd.stable, float(vd.omega[-1]) == np.pi / 0.001, round(vd.specs[0].worst_margin_db, 2)
    (0.001, True, True, 4.73)
    """
    from ..timebase import check_timebase
    from . import discrete as zd
    from ..mimo.plant import MatrixPlant, MatrixTemplateSet

    if isinstance(templates_or_plant, (MatrixPlant, MatrixTemplateSet)):     # MIMO: a list of controllers
        from ..mimo.verify import verify_mimo

        return verify_mimo(templates_or_plant, specs, controller, prefilters=prefilter, omega=omega, plants=plants,
                           tol_db=tol_db, design_omega=design_omega, search=search, pade_order=pade_order,
                           nyquist=nyquist, extra_omega=extra_omega, prove_stability=prove_stability)
    specs = list(specs)
    tol_db = float(tol_db)
    fam = family_of(templates_or_plant, plants, design_omega)
    dom = _design_frequencies(fam, specs)
    T = fam.dt
    loop = sstab = None
    if T is None:
        check_timebase(controller, None, "controller", "the plant family")
        if prefilter is not None:
            check_timebase(prefilter, None, "prefilter", "the plant family")
        ctrl = _system_coefficients(controller, "controller")
        pf = None if prefilter is None else _system_coefficients(prefilter, "prefilter")
        g_eval, f_eval = _evaluator(ctrl), _evaluator(pf)
    else:
        zd.check_sampled_frequencies(specs, dom, omega, extra_omega, T)
        loop = zd.sampled_loop(controller, prefilter, T)
        ctrl, pf, g_eval, f_eval = loop.ctrl_z, loop.pf_z, loop.g_eval, loop.f_eval
    notes: list[str] = []

    # 1. stability of the sampled plants; 2. the grid
    if T is None:
        stab = _stability(fam, ctrl, dom, omega, pade_order, nyquist)
        plan, limit_mode = _grid(fam, specs, dom, omega, extra_omega, ctrl, pf, stab, g_eval)
    else:
        ref = zd._reference_band(dom, np.atleast_1d(np.asarray(omega if omega is not None else [0.5 * math.pi / T],
                                                                float)), T)
        sstab = zd.sampled_stability(fam.models, fam.w_models, loop, ref) if fam.models is not None else None
        stab = None if sstab is None else sstab.family
        plan, limit_mode = zd.sampled_grid(fam, specs, dom, omega, extra_omega, loop, sstab)
    grid = plan.omega
    # 3. margins on the grid, at the design frequencies, in the limits
    curves, L0, dropped = evaluate_on_grid(fam, specs, grid, g_eval, f_eval, phase_free_above=plan.phase_free_above)
    if np.any(dropped):
        notes.append(f"{int(dropped.sum())} grid frequencies dropped (a plant or the controller has a pole "
                     f"on the imaginary axis there), e.g. omega = {grid[dropped][0]:.6g} rad/s")
    rows_d = design_margins(fam, specs, dom, g_eval, f_eval)
    lims = _limits(fam, specs, ctrl, pf, limit_mode) if T is None else zd.sampled_limits(fam, specs, loop, limit_mode)
    if limit_mode in ("exact", "models") and any((getattr(s, "numerator", None) == "AB" or getattr(s, "bilinear_like", False)) and s.omega is None
                                                  for s in specs):
        notes.append("the limits omega -> 0, inf of the bilinear specs are not analysed (their coefficients are "
                     "not rational functions): the grid alone covers them")
    # 4. local refinement of the peaks; 5. the worst-case search over the box
    refine = fam.response is not None and omega is None
    peaks = [refine_peaks(fam, s, c, g_eval, f_eval, tol_db=tol_db, max_peaks=8 if fam.exact_models else 3)
             if refine else [] for s, c in zip(specs, curves)]
    pre_worst = [max([p.margin_db for p in pk] + [float(np.max(c.margin)) if c.margin.size else -np.inf]
                     + [float(np.max(v)) for v in lm.values() if np.size(v)]) for pk, c, lm in zip(peaks, curves, lims)]
    searches: list[SearchOutcome | None] = [None] * len(specs)
    unstable_visited: list[dict] = []
    n_visited = 0
    if search and fam.kind == "box" and fam.plant is not None and fam.plant.uncertain_names and refine:
        searches = _search(fam, specs, peaks, lims, pre_worst, tol_db, grid, g_eval, f_eval,
                           None if T is None else math.pi / T)
        unstable_visited, n_visited, more = (_visited_stability(fam, searches, ctrl, dom) if T is None else
                                             zd.sampled_visited_stability(fam, searches, loop, ref))
        notes += more
        skipped = [s.label for s in specs if not _searchable(s, grid)]
        if skipped:
            notes.append("the worst-case search over the box skips the bilinear spec(s) " + ", ".join(skipped)
                         + " (their coefficients are given for the sampled plants only): the samples alone cover "
                           "them")
    # 6. the rows, the verdicts, the coverage
    w_inf = math.inf if T is None else math.pi / T
    cands = [_spec_worst(k, s, curves[k], peaks[k], lims[k], searches[k], fam, tol_db, w_inf)
             for k, s in enumerate(specs)]
    checks = [_spec_check(s, curves[k], cands[k], rows_d[k], lims[k], tol_db, spread=pf is None, w_inf=w_inf)
              for k, s in enumerate(specs)]
    worst_cases = tuple(w for c in cands for w in _keep_worst(c, tol_db))
    finite = [c.worst_margin_db for c in checks if not np.isnan(c.worst_margin_db)]
    worst = max(finite) if finite else (float("nan") if checks else -np.inf)
    feasible = all(c.ok for c in checks)
    pf_ok = None if pf is None else (prefilter_stable(*pf) if T is None else zd.z_stable(pf[1]))
    box = (_box_stability(fam, stab, grid, ctrl, g_eval, dom, prove_stability, int(node_budget)) if T is None else
           zd.sampled_box_stability(fam, sstab, grid, loop, ref, prove_stability))
    stable, unstable, unproven = _verdicts(stab, fam.n_plants, pf_ok, unstable_visited, box)
    assumed = bool(assume_stable and stable is None and stab is None)
    success = bool(feasible and (stable is True or assumed))
    if stab is not None:
        notes = list(stab.notes) + notes
    else:
        notes.append(("no rational plant models" if T is None else "no pulse transfer functions of the plants")
                     + ": closed-loop stability cannot be proven" + (" (assumed, as requested)" if assume_stable else ""))
    nm = _nominal(fam, grid[~dropped], L0[~dropped], g_eval)
    ss = [s for s in searches if s is not None]
    coverage = Coverage((float(grid[0]), float(grid[-1])), int(grid.size), limit_mode, plan.description, fam.kind,
                        fam.n_plants, fam.n_edge, fam.n_interior, sum(s.starts for s in ss),
                        sum(s.evaluations for s in ss), n_visited, float(sum(s.time_s for s in ss)),
                        extra_omega=() if extra_omega is None or omega is not None else
                        tuple(float(w) for w in np.atleast_1d(np.asarray(extra_omega, float))), dt=T)
    message = _message(checks, feasible, stable, unstable, unproven, stab, pf_ok, fam.n_plants, int(grid.size),
                       assumed, unstable_visited, coverage, box, fam)
    n = fam.n_plants
    inter = None
    if intersample and T is not None:
        opts = dict(intersample) if isinstance(intersample, Mapping) else {}
        try:
            inter = zd.intersample(templates_or_plant, controller, prefilter, **opts)
        except InputError as exc:       # e.g. a plant given in z: no continuous plant to simulate
            notes.append(f"the inter-sample check was not run: {exc}")
    elif intersample:
        notes.append("intersample=True applies to sampled families only: nothing to simulate between samples")
    return Verification(
        feasible=bool(feasible), stable=stable, success=success, worst_margin_db=float(worst), specs=tuple(checks),
        unstable_plants=tuple(unstable), max_real_pole=stab.max_real_pole if stab else np.full(n, np.nan),
        n_plants=int(n), omega=grid, nominal_margins=nm, message=message, tol_db=tol_db, design_omega=dom,
        unproven_plants=tuple(unproven), stability_assumed=assumed,
        ill_posed_plants=stab.ill_posed if stab else (), delay_plants=stab.delay_plants if stab else (),
        pade_order=stab.pade_order if stab else None,
        nyquist_rhp=stab.nyquist_rhp if stab else np.full(n, np.nan),
        nyquist_disagreements=stab.disagreements if stab else (), prefilter_stable=pf_ok,
        dense=fam.response is not None, closed_loop_poles=stab.poles if stab else tuple(np.empty(0) for _ in range(n)),
        notes=tuple(notes), worst_cases=worst_cases, coverage=coverage,
        unstable_parameters=tuple(unstable_visited) + ((box.counterexample,) if box.status == "violated" else ()),
        box_stability=box, dt=T, max_pole_magnitude=None if sstab is None else sstab.magnitude,
        intersample=inter,
        **_parameter_table(fam))


def _parameter_table(fam: Family) -> dict:
    """``parameter_names`` and ``plant_parameters`` of a box family (empty otherwise)."""
    if fam.plant is None or fam.samples is None:
        return {}
    names = fam.plant.uncertain_names
    cols = [fam.samples.names.index(k) for k in names]
    return {"parameter_names": tuple(names), "plant_parameters": np.array(fam.samples.values[:, cols])}


def _keep_worst(cands: list[WorstCase], tol_db: float, limit: int = 6) -> list[WorstCase]:
    """The worst point of a spec and every violating one (at most ``limit``)."""
    if not cands:
        return []
    out: list[WorstCase] = []
    seen: set = set()
    for c in [cands[0]] + [c for c in cands[1:] if c.violated(tol_db)]:
        key = (round(math.log10(c.omega), 4) if 0 < c.omega < math.inf else c.omega, c.plant, c.plant_low,
               None if c.parameters is None else tuple(round(v, 9) for v in c.parameters.values()))
        if key not in seen:
            seen.add(key)
            out.append(c)
    return out[:limit]


def _nominal(fam: Family, grid: np.ndarray, L0: np.ndarray, g_eval: Any) -> NominalMargins:
    """Classical margins of the nominal loop (information only): from its rational model when it has
    one (for a family whose models fit its responses, the fit: the crossings are refined by bisection,
    and an expensive response, e.g. an LTI equivalent by quadrature, would cost seconds per point)."""
    nom = fam.nominal_index
    if fam.rows and fam.rows[nom][0].size <= fam.rows[nom][1].size:
        num0, den0, tau0 = fam.rows[nom]

        def p_eval(w: np.ndarray) -> np.ndarray:
            s = 1j * w
            return np.polyval(num0, s) / np.polyval(den0, s) * np.exp(-s * tau0)
    elif fam.response is not None:
        def p_eval(w: np.ndarray) -> np.ndarray:
            return fam.evaluate(w)[:, nom]
    else:
        return NominalMargins(float("nan"), float("nan"), float("nan"))
    return nominal_margins(grid, L0, g_eval, p_eval)


def _sampling_options(plant: Any, plants: Mapping[str, Any] | str | None) -> dict:
    """Compatibility shim for the synthesis: the sampling of ``plants`` (``"dense"`` resolved)."""
    return sampling_options(plant, plants)


# ``qft.verify`` is this function (qftopt re-exports it): the sampled-loop helpers are reachable from it as
# ``qft.verify.c2d_check`` and ``qft.verify.intersample`` too (also ``from qftopt.verify import c2d_check``).
verify.c2d_check = c2d_check            # type: ignore[attr-defined]
verify.intersample = intersample        # type: ignore[attr-defined]
