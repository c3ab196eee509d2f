"""Step 3a of the synthesis: the global phase, a deterministic coarse-to-fine scan of root placements.

The local multistart (a few deterministic starts per structure variant, each
pre-solved and the best polished) lands in the basin of its starts. For the
low orders that users sweep (at most :data:`MAX_POLES` controller poles besides
the integrators, objective ``hf_gain``) the global phase scans the placements
of the controller's roots over the same root range as the IPOPT bounds
(:meth:`~qftopt.synthesis.settings.Settings.root_bounds`: root magnitudes in
``root_range`` x the design band, dampings in ``structure.damping``):

1. **coarse grid**: real poles log-spaced (:data:`POLE_POINTS` points over the
   root range, every unordered combination), pole pairs as ``(omega_n, zeta)``
   with ``omega_n`` on the same grid and ``zeta`` in :data:`ZETAS` (clipped to
   the damping bounds), crossed with a coarser numerator grid (zeros on
   :data:`ZERO_POINTS` log-spaced magnitudes, zero pairs likewise);
2. for every placement the numerator's gain is optimized exactly for the
   scan's rows: with every root fixed, ``k_hf = k`` and every row is a function
   of ``ln k`` alone, so the least ``ln k`` that meets every row (with the run's
   backoff) and keeps the checked closed loops stable is found by a vectorized
   scan of ``ln k`` and a bisection (placements evaluated in batches, no
   Python loop over plants or gains);
3. **refinement**: the best distinct placements of the coarse grid are moved
   by a pattern search whose step halves at every level (:data:`LEVELS`), on
   every root and damping, the whole batch of neighbours evaluated at once;
4. the best :data:`HANDOFF` distinct placements of every variant become
   starts of the local phase (SLSQP pre-solve with every parameter free, then
   the IPOPT polish of the best distinct points; :mod:`~qftopt.synthesis.multistart`).

The scan's rows: at the coarse level the design frequencies, at the refinement
also every :data:`THIN`-th pool frequency within a decade of the design band,
both on the plants of the templates' outlines (:func:`extremal_plants`); the
handed-off placements get their gain from every pool row and plant. Stability
is checked (batched Hurwitz tests) on the plants that
:meth:`~qftopt.problem.DesignProblem.initial_stability_plants` names. What it
guarantees: every placement of the grid is evaluated, so the local phase starts
from the best grid placements, not from wherever three fixed starts lie; the
whole scan is a deterministic function of the problem (no clock, no random
numbers). What it does not: the grid is finite, so a narrow basin between grid
points can be missed, and the scan's optimum on its rows is not the pool's
(the local phase and verification decide). Structures with more poles, and
the objectives ``crossover`` and ``noise``, keep the local multistart only;
:class:`GlobalCoverage` says which variants were scanned and how.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..bilinear import denominator_sq, numerator_sq
from ..problem import (_NUMERATOR, DB, DesignProblem, _hurwitz_shifted, is_bilinear, pool_bilinear, tracking_backoff,
                       weight_rows)
from ..specs import Tracking
from .context import RunContext, variant_label

__all__ = ["GlobalCoverage", "VariantCoverage", "GainScan", "extremal_plants", "placement_grid", "skip_reason",
           "global_phase", "MAX_POLES"]

#: Structures with at most this many (non-integrator) poles are scanned.
MAX_POLES = 3
#: Log-spaced magnitudes of the coarse pole grid over the root range.
POLE_POINTS = 7
#: Log-spaced magnitudes of the coarse zero grid over the root range.
ZERO_POINTS = 5
#: Damping ratios of the coarse pair grid (clipped to the structure's damping bounds).
ZETAS = (0.15, 0.4, 0.8)
#: Refinement levels of the pattern search (the step halves at each).
LEVELS = 3
#: Pattern-search moves per refinement level.
MOVES = 2
#: Distinct coarse placements refined per variant.
REFINE = 3
#: Distinct refined placements handed to the local phase per variant.
HANDOFF = 2
#: Every THIN-th pool frequency within a decade of the design band joins the refinement's rows (the
#: design frequencies always do; the coarse level has the design frequencies only).
THIN = 8
#: Points of the ``ln k`` scan of one placement, and bisection steps after it.
GAIN_POINTS = 13
BISECT = 10
#: Placements evaluated per batch times gains times rows (memory of one batch, in float64 values).
BATCH_VALUES = 4_000_000


@dataclass(frozen=True)
class VariantCoverage:
    """What the global phase scanned for one structure variant.

    ``best_objective`` is the least ``ln k_hf`` over the scanned placements on
    the scan's rows (NaN: no placement met them), ``feasible`` how many coarse
    placements did.
    """

    structure: str
    zero_pairs: int
    pole_pairs: int
    coarse_placements: int
    refined_placements: int
    feasible: int
    levels: int
    pole_grid_points: int
    zero_grid_points: int
    zetas: tuple
    root_range: tuple
    best_objective: float
    handed_off: int

    def to_dict(self) -> dict:
        return {"structure": self.structure, "zero_pairs": self.zero_pairs, "pole_pairs": self.pole_pairs,
                "coarse_placements": self.coarse_placements, "refined_placements": self.refined_placements,
                "feasible": self.feasible, "levels": self.levels, "pole_grid_points": self.pole_grid_points,
                "zero_grid_points": self.zero_grid_points, "zetas": list(self.zetas),
                "root_range": list(self.root_range), "best_objective": self.best_objective,
                "best_hf_gain_db": DB * self.best_objective if math.isfinite(self.best_objective) else math.nan,
                "handed_off": self.handed_off}


@dataclass(frozen=True)
class GlobalCoverage:
    """What the global phase of one :func:`~qftopt.synthesis.synthesize` call covered.

    ``variants``: one :class:`VariantCoverage` per scanned structure variant;
    ``skipped``: why the scan did not run (empty when it did); ``polished``: the
    IPOPT polishes of the local phase that followed.

    Examples
    --------
    >>> GlobalCoverage((), skipped="objective 'crossover'").to_dict()["skipped"]
    "objective 'crossover'"
    """

    variants: tuple = ()
    skipped: str = ""
    polished: int = 0

    @property
    def placements(self) -> int:
        """Placements evaluated in all (coarse and refinement)."""
        return sum(v.coarse_placements + v.refined_placements for v in self.variants)

    def to_dict(self) -> dict:
        return {"variants": [v.to_dict() for v in self.variants], "skipped": self.skipped,
                "polished": self.polished, "placements": self.placements}


# ----------------------------------------------------------------------------- grid
def _block(n_real: int, n_pairs: int, mags: np.ndarray, zetas: np.ndarray) -> np.ndarray:
    """Every unordered placement of ``n_real`` real roots on ``mags`` and ``n_pairs`` pairs on
    ``mags x zetas``: rows ``[ln r..., (ln omega_n, zeta)...]``."""
    logs = np.log(mags)
    reals = list(itertools.combinations_with_replacement(logs[::-1], n_real))
    pairs_items = [(w, z) for w in logs[::-1] for z in zetas]
    pairs = list(itertools.combinations_with_replacement(range(len(pairs_items)), n_pairs))
    rows = [list(r) + [v for i in p for v in pairs_items[i]] for r in reals for p in pairs]
    return np.array(rows, dtype=float).reshape(len(rows), n_real + 2 * n_pairs)


def placement_grid(problem: DesignProblem, lower: np.ndarray, upper: np.ndarray, *,
                   pole_points: int = POLE_POINTS, zero_points: int = ZERO_POINTS,
                   zetas: tuple = ZETAS) -> np.ndarray:
    """The coarse grid of root placements of ``problem``'s structure (gain parameter 0).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)})
    >>> prob = DesignProblem(qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=3),
    ...                      [qft.RobustStability(1.3)], qft.ControllerStructure(1, 1))
    >>> lo, hi = prob.structure.bounds(5e-3, 100.0)
    >>> placement_grid(prob, lo, hi, pole_points=4, zero_points=3).shape
    (12, 3)
    """
    st = problem.structure
    rlo, rhi = math.exp(float(lower[1])), math.exp(float(upper[1]))   # index 1: a root's log magnitude
    z = np.unique(np.clip(np.asarray(zetas, float), *st.damping))
    zb = _block(st.real_zeros, st.zero_pairs, np.geomspace(rlo, rhi, zero_points), z)
    pb = _block(st.real_poles, st.pole_pairs, np.geomspace(rlo, rhi, pole_points), z)
    # the parameter layout: gain, real zeros, zero pairs, real poles, pole pairs
    return np.array([np.r_[0.0, a, b] for a in zb for b in pb], dtype=float).reshape(-1, st.n_params)


# ----------------------------------------------------------------------------- gain scan
def extremal_plants(problem: DesignProblem, freqs: np.ndarray, directions: int = 8) -> np.ndarray:
    """The nominal and, at every pool frequency of ``freqs``, the plants extreme along ``directions``
    directions of the ``(ln|P|, arg P)`` plane (the template's outline, where the worst plant of a
    closed-loop row or the extremes of a tracking spread lie for most controllers).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 4), "a": (1, 3)})
    >>> prob = DesignProblem(qft.TemplateSet.from_plant(p, [0.5, 2.0], points=5), [qft.RobustStability(1.3)],
    ...                      qft.ControllerStructure(1, 1))
    >>> bool(extremal_plants(prob, np.flatnonzero(prob.pool.is_design)).size < prob.pool.n_plants)
    True
    """
    pool = problem.pool
    lm, ph = pool.log_mag[freqs], pool.phase[freqs]
    span = lambda a: np.maximum(np.ptp(a, axis=1, keepdims=True), 1e-12)  # noqa: E731
    u, v = (lm - lm.mean(axis=1, keepdims=True)) / span(lm), (ph - ph.mean(axis=1, keepdims=True)) / span(ph)
    ang = np.linspace(0.0, 2 * math.pi, directions, endpoint=False)
    proj = u[:, :, None] * np.cos(ang) + v[:, :, None] * np.sin(ang)        # (f, p, directions)
    pick = np.unique(np.argmax(proj, axis=1))
    return np.union1d(pick, [int(problem.templates.nominal_index)]).astype(int)


class GainScan:
    """The least ``ln k`` meeting the rows of the pool frequencies ``freqs`` for a batch of root placements.

    With the roots fixed, ``G = k g`` and every row of the pool is a function of
    ``ln k`` alone: ``least(X)`` scans ``ln k`` over a range that puts the
    nominal crossover anywhere from a decade below to a decade above the
    design band, keeps the gains that meet every row (tightened by
    ``backoff_db``) and keep the closed loops of ``stability_plants`` stable,
    and bisects the first feasible gain against the one below it.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    >>> prob = DesignProblem(qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4),
    ...                      [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])],
    ...                      qft.ControllerStructure(1, 1))
    >>> scan = GainScan(prob, prob.pool.is_design, backoff_db=0.01)
    >>> lnk, viol = scan.least(np.array([[0.0, np.log(0.5), np.log(20.0)]]))
    >>> bool(np.isfinite(lnk[0])), bool(prob.worst_margin(np.array([lnk[0], np.log(0.5), np.log(20.0)])) < 0.5)
    (True, True)
    """

    def __init__(self, problem: DesignProblem, freqs: np.ndarray, *, backoff_db: float, extremal: bool = False):
        pool = problem.pool
        self.problem = problem
        self.freqs = np.flatnonzero(np.asarray(freqs, bool))
        self.omega = pool.omega[self.freqs]
        _, mag, cos_p, sin_p = problem._pool_trig()
        f = self.freqs
        self.plants = extremal_plants(problem, f) if extremal else np.arange(pool.n_plants)
        c = self.plants
        self.lp, self.cos_p, self.sin_p = pool.log_mag[f][:, c], cos_p[f][:, c], sin_p[f][:, c]
        self.specs = []
        for i, (spec, m, wl, dl) in enumerate(zip(problem.specs, pool.applies, pool.weight_log, pool.delta_db)):
            sel = np.flatnonzero(m[f])
            if sel.size == 0:
                continue
            if is_bilinear(spec):       # |alpha + beta L|: the coefficients of the scanned rows and plants
                bound = DB * weight_rows(wl, f[sel], c) - backoff_db
                self.specs.append(("ab", sel, pool_bilinear(problem.pool, i).take(f[sel], c), bound))
            elif isinstance(spec, Tracking):
                bound = dl[f][sel] - tracking_backoff(backoff_db, dl[f][sel])
                self.specs.append(("track", sel, _NUMERATOR["L"], bound[:, None]))
            else:
                bound = DB * weight_rows(wl, f[sel], c) - backoff_db
                self.specs.append(("cl", sel, _NUMERATOR[spec.numerator], bound))
        self.n_rows = sum(s[1].size for s in self.specs) * c.size
        k0 = problem.templates.nominal_index
        self.lp0 = pool.log_mag[:, k0][f]
        band = (self.omega >= problem.omega_band[0] / 10) & (self.omega <= problem.omega_band[1] * 10)
        self.band = band if band.any() else np.ones(self.omega.size, bool)
        self.stab = problem.initial_stability_plants() if problem.groups else None
        self.evaluations = 0

    def _prepare(self, lg: np.ndarray, pg: np.ndarray) -> list:
        """Per spec, the gain-independent parts of its rows at placements' responses ``lg, pg`` (b, n_f):
        ``|L|/k``, ``cos arg L`` and ``20 log10 |N|`` at ``k = 1``, each (b, f, p)."""
        cg, sg = np.cos(pg), np.sin(pg)
        out = []
        with np.errstate(all="ignore"):
            for kind, sel, coef, bound in self.specs:
                l1 = lg[:, sel, None] + self.lp[sel]
                c = cg[:, sel, None] * self.cos_p[sel] - sg[:, sel, None] * self.sin_p[sel]
                if kind == "ab":        # (|L|/k, cos arg L, sin arg L, the coefficients in the slope's place)
                    s = sg[:, sel, None] * self.cos_p[sel] + cg[:, sel, None] * self.sin_p[sel]
                    out.append((kind, np.exp(l1), c, s, coef, bound))
                    continue
                cl, cp, cgn = coef
                a = DB * (cl * l1 + cp * self.lp[sel] + cgn * lg[:, sel, None])
                out.append((kind, np.exp(l1), c, a, DB * (cl + cgn), bound))
        return out

    def _worst(self, prep: list, lnk: np.ndarray) -> np.ndarray:
        """Worst row margin (dB, backoff included) for the prepared placements and gains ``lnk``
        (b, n_k): shape (b, n_k)."""
        out = np.full(lnk.shape, -np.inf)
        ek = np.exp(lnk)[:, :, None, None]
        with np.errstate(all="ignore"):
            for kind, u1, c, a, slope, bound in prep:
                u = u1[:, None] * ek                                           # |L| (b, k, f, p)
                if kind == "ab":
                    s, br = a, slope
                    n2 = numerator_sq(np, br.A, br.B, br.cpsi, br.spsi, u, c[:, None], s[:, None], br.worst_phase)
                    if br.delta is None:
                        val = (0.5 * DB) * (np.log(n2) - np.log1p(u * (u + 2.0 * c[:, None])))
                    else:       # the denominator |1 + delta L|^2
                        val = (0.5 * DB) * (np.log(n2) - np.log(denominator_sq(np, br.D, br.cchi, br.schi, u,
                                                                                 c[:, None], s[:, None])))
                else:
                    val = a[:, None] + slope * lnk[:, :, None, None] - (0.5 * DB) * np.log1p(u * (u + 2.0 * c[:, None]))
                if kind == "track":
                    m = val.max(axis=3) - val.min(axis=3) - bound[:, 0]
                else:
                    m = (val - bound).max(axis=3)
                m = np.where(np.isnan(m), np.inf, m)
                out = np.maximum(out, m.max(axis=2))
        self.evaluations += int(lnk.size)
        return out

    def _stable(self, X0: np.ndarray, lnk: np.ndarray) -> np.ndarray:
        """Whether every closed loop of the stability plants has its poles left of ``-stability_margin``,
        for placements ``X0`` (b, n; gain parameter 0) and log-gains ``lnk`` (b, n_k): one batched
        Hurwitz test per stability group, shape (b, n_k)."""
        prob = self.problem
        ok = np.ones(lnk.shape, dtype=bool)
        if self.stab is None:
            return ok
        numg, deng = prob.structure.polynomial_coefficients(X0.T[:, :, None])   # each (b, 1)
        k = np.exp(lnk)[:, :, None]                                                # (b, n_k, 1)
        for g in prob._groups_for(self.stab):
            shape = (X0.shape[0], len(g.plants))
            num = [np.broadcast_to(np.asarray(c, float), shape) for c in
                   prob.char_coefficients(g, list(numg), [0.0] * len(deng))]
            den = [np.broadcast_to(np.asarray(c, float), shape) for c in
                   prob.char_coefficients(g, [0.0] * len(numg), list(deng))]
            coef = np.stack([k * n_[:, None, :] + d_[:, None, :] for n_, d_ in zip(num, den)], axis=-1)
            ok &= np.all(_hurwitz_shifted(coef, float(prob.stability_margin)), axis=2)
        return ok

    def least(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(ln k, violation)`` for every placement (row) of ``X``: the least feasible, stable log-gain
        (``inf`` when none in the range) and the least worst margin over the scanned gains (dB)."""
        X = np.atleast_2d(np.asarray(X, float))
        b_max = max(1, BATCH_VALUES // max(1, GAIN_POINTS * self.n_rows))
        lnk = np.full(X.shape[0], np.inf)
        viol = np.full(X.shape[0], np.inf)
        for i in range(0, X.shape[0], b_max):
            lnk[i:i + b_max], viol[i:i + b_max] = self._least(X[i:i + b_max])
        return lnk, viol

    def _least(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        st = self.problem.structure
        X0 = X.copy()
        X0[:, 0] = 0.0
        with np.errstate(all="ignore"):
            lg, pg = st.log_response(X0.T[:, :, None], self.omega)
        lg = np.broadcast_to(lg, (X.shape[0], self.omega.size))
        pg = np.broadcast_to(pg, (X.shape[0], self.omega.size))
        l0 = np.where(self.band, lg + self.lp0, np.nan)
        lo, hi = -np.nanmax(l0, axis=1) - 2.0, -np.nanmin(l0, axis=1) + 2.0
        t = np.linspace(0.0, 1.0, GAIN_POINTS)
        grid = lo[:, None] + t[None, :] * (hi - lo)[:, None]
        prep = self._prepare(lg, pg)
        worst = self._worst(prep, grid)
        viol = np.min(worst, axis=1)
        feas = worst <= 0.0
        if feas.any():
            bi, ki = np.nonzero(feas)            # only the feasible (placement, gain) pairs
            feas[bi, ki] = self._stable(X0[bi], grid[bi, ki][:, None])[:, 0]
        has = feas.any(axis=1)
        lnk = np.full(X.shape[0], np.inf)
        if not has.any():
            return lnk, viol
        rows = np.flatnonzero(has)
        j = np.argmax(feas[rows], axis=1)
        hi_k = grid[rows, j]
        lo_k = np.where(j > 0, grid[rows, np.maximum(j - 1, 0)], hi_k)
        sub = [(kd, u1[rows], c[rows], a[rows], sl, bd) for kd, u1, c, a, sl, bd in prep]
        for _ in range(BISECT):
            mid = 0.5 * (lo_k + hi_k)
            ok = self._worst(sub, mid[:, None])[:, 0] <= 0.0
            hi_k, lo_k = np.where(ok, mid, hi_k), np.where(ok, lo_k, mid)
        # the bisected gain must keep the closed loops stable too (else the grid gain above it)
        stable = self._stable(X0[rows], hi_k[:, None])[:, 0]
        lnk[rows] = np.where(stable, hi_k, grid[rows, j])
        return lnk, viol


# ----------------------------------------------------------------------------- search
def _distinct(X: np.ndarray, order: np.ndarray, count: int, tol: float) -> list[int]:
    picked: list[int] = []
    for i in order:
        if all(np.max(np.abs(X[i, 1:] - X[j, 1:])) > tol for j in picked):
            picked.append(int(i))
        if len(picked) >= count:
            break
    return picked


def _rank(lnk: np.ndarray, viol: np.ndarray) -> np.ndarray:
    """Feasible placements by least ``ln k``, then infeasible ones by least violation (stable order)."""
    return np.lexsort((viol, lnk, ~np.isfinite(lnk)))


def _refine(scan: GainScan, X: np.ndarray, lnk: np.ndarray, viol: np.ndarray, lower: np.ndarray,
            upper: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Pattern search from the placements ``X`` (all moved in one batch): at each level every root
    and damping tries ``+-step``, a placement moves to its best improving neighbour (at most
    :data:`MOVES` times), then the step halves. Returns the refined placements, their scores and
    the number of placements evaluated."""
    n = X.shape[1]
    dirs = np.vstack([np.eye(n)[1:], -np.eye(n)[1:]])
    evaluated = 0
    for _ in range(LEVELS):
        step = step / 2.0
        for _ in range(MOVES):
            cand = X[:, None, :] + dirs[None] * step[None, None, :]
            cand = np.clip(cand, lower, upper).reshape(-1, n)
            cl, cv = scan.least(cand)
            evaluated += cand.shape[0]
            cl, cv = cl.reshape(X.shape[0], -1), cv.reshape(X.shape[0], -1)
            moved = False
            for i in range(X.shape[0]):
                key = [(not np.isfinite(a), a if np.isfinite(a) else 0.0, v) for a, v in zip(cl[i], cv[i])]
                j = min(range(len(key)), key=lambda q: key[q])
                cur = (not np.isfinite(lnk[i]), lnk[i] if np.isfinite(lnk[i]) else 0.0, viol[i])
                if key[j] < cur and (np.isfinite(cl[i, j]) and cl[i, j] < lnk[i] - 1e-9 or
                                     not np.isfinite(lnk[i])):
                    X[i] = cand.reshape(X.shape[0], -1, n)[i, j]
                    lnk[i], viol[i] = cl[i, j], cv[i, j]
                    moved = True
            if not moved:
                break
    return X, lnk, viol, evaluated


def _scan_variant(ctx: RunContext, prob: DesignProblem) -> tuple[list[np.ndarray], VariantCoverage]:
    s = ctx.settings
    lower, upper = s.root_bounds(prob)
    pool = prob.pool
    lo, hi = prob.omega_band
    dense = np.zeros(pool.n_omega, bool)
    dense[::THIN] = True
    near = (pool.omega >= lo / 10 * (1 - 1e-9)) & (pool.omega <= hi * 10 * (1 + 1e-9))
    coarse = GainScan(prob, pool.is_design, backoff_db=s.backoff_db, extremal=True)
    fine = GainScan(prob, pool.is_design | (dense & near), backoff_db=s.backoff_db, extremal=True)
    X = placement_grid(prob, lower, upper)
    lnk, viol = coarse.least(X)
    order = _rank(lnk, viol)
    st = prob.structure
    root_step = (float(upper[1]) - float(lower[1])) / (POLE_POINTS - 1) if st.n_params > 1 else 1.0
    step = np.full(st.n_params, root_step)
    step[0] = 0.0
    d = st.damping_indices()
    if d.size:
        step[d] = max((st.damping[1] - st.damping[0]) / 4.0, 1e-3)
    picked = _distinct(X, order, REFINE, 0.5 * root_step)
    Xr = X[picked].copy()
    lr, vr = fine.least(Xr)
    Xr, lr, vr, n_ref = _refine(fine, Xr, lr, vr, lower, upper, step)
    order_r = _rank(lr, vr)
    hand = _distinct(Xr, order_r, HANDOFF, 1e-3)
    # the handed-off placements get the least gain that meets the whole pool (every frequency and plant)
    full = GainScan(prob, np.ones(pool.n_omega, bool), backoff_db=s.backoff_db)
    lf, _ = full.least(Xr[hand])
    starts = []
    for i, lnk_full in zip(hand, lf):
        x = Xr[i].copy()
        if np.isfinite(lnk_full):
            x[0] = lnk_full
        elif np.isfinite(lr[i]):
            x[0] = lr[i]
        else:
            x, _, _ = prob.gain_for_start(x)
        starts.append(x)
    best = float(np.min(lr)) if np.isfinite(lr).any() else math.nan
    cov = VariantCoverage(structure=st.label, zero_pairs=st.zero_pairs, pole_pairs=st.pole_pairs,
                          coarse_placements=int(X.shape[0]), refined_placements=int(n_ref),
                          feasible=int(np.isfinite(lnk).sum()), levels=LEVELS, pole_grid_points=POLE_POINTS,
                          zero_grid_points=ZERO_POINTS,
                          zetas=tuple(float(v) for v in np.unique(np.clip(ZETAS, *st.damping))),
                          root_range=(math.exp(float(lower[1])), math.exp(float(upper[1]))) if st.n_params > 1
                          else (math.nan, math.nan),
                          best_objective=best, handed_off=len(starts))
    return starts, cov


def skip_reason(ctx: RunContext, problems: list[DesignProblem]) -> str:
    """Why the global phase does not run for these problems ("" when it does)."""
    if ctx.settings.objective != "hf_gain":
        return f"objective {ctx.settings.objective!r} (the scan minimizes hf_gain)"
    if not ctx.settings.global_phase:
        return "global_phase=False"
    st = problems[0].structure if problems else None
    if st is None or st.poles > MAX_POLES:
        return f"{st.poles if st else 0} poles (the scan covers at most {MAX_POLES})"
    if st.zeros + st.poles == 0:
        return "no roots to place"
    return ""


def global_phase(ctx: RunContext, problems: list[DesignProblem]) -> tuple[dict, GlobalCoverage]:
    """Scan every variant of ``problems``; the starts it hands to the local phase (by variant index) and
    what it covered.

    Examples
    --------
    >>> import qftopt as qft
    >>> from qftopt.synthesis.settings import Settings
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    >>> prob = DesignProblem(qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4),
    ...                      [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])],
    ...                      qft.ControllerStructure(1, 1))
    >>> ctx = RunContext(Settings.from_options(None, objective="hf_gain", backend="ipopt"))
    >>> starts, cov = global_phase(ctx, [prob])
    >>> len(starts[0]) >= 1, cov.variants[0].coarse_placements
    (True, 35)
    """
    reason = skip_reason(ctx, problems)
    if reason:
        return {}, GlobalCoverage((), skipped=reason)
    out, covs = {}, []
    with ctx.timed("solve_s"):
        for i, prob in enumerate(problems):
            label = variant_label(prob.structure)
            if ctx.out_of_time(f"the global phase of {label}"):
                break
            ctx.doing(f"{label}: global phase")
            starts, cov = _scan_variant(ctx, prob)
            out[i] = starts
            covs.append(cov)
            best = f"{DB * cov.best_objective:.2f} dB" if math.isfinite(cov.best_objective) else "none feasible"
            ctx.say(f"{label}: global phase, {cov.coarse_placements} + {cov.refined_placements} placements, "
                    f"{cov.feasible} coarse feasible, best k_hf {best}")
    return out, GlobalCoverage(tuple(covs))
