"""Pre-solve of starting points: dense SQP (SciPy SLSQP) on the worst-plant constraints of the pool.

The synthesis NLP has few variables (the controller parameters) and many
nearly parallel constraints (every pool frequency x plant). An interior-point
method pays for every row in every iteration and, from a poor start, needs
hundreds of iterations (we measured 200-600 IPOPT iterations of 10-20 ms on
the FJR problem). The pre-solve instead works on one row per spec and pool
frequency, the worst plant's margin (:meth:`DesignProblem.pool_constraints`,
exact gradient wherever the worst plant is unique), plus the Routh rows of
the stability plants (hard), in an *elastic* form

    minimize   ln k_hf + rho * t
    subject to worst margin(spec, w) <= t - backoff,   t >= 0,
               Routh first column / reference >= 0 (stability plants),

which is feasible from any start. A pre-solved point with ``t = 0`` meets
the whole pool; it is a *starting point* for the backend (IPOPT polishes it
on the exact per-plant formulation, with the requested objective) and is
verified like any other candidate. Nothing here is reported as a result.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..problem import DesignProblem, routh_first_column

__all__ = ["PresolveOutcome", "presolve"]


@dataclass(frozen=True)
class PresolveOutcome:
    """One pre-solve: the point reached and what it satisfies."""

    x: np.ndarray
    slack: float            #: final elastic violation (dB); 0 = the pool is met
    worst_margin: float     #: worst pool margin at ``x`` (dB), recomputed
    stable: bool            #: every template closed loop with a rational model stable
    iterations: int
    time_s: float
    message: str

    @property
    def feasible(self) -> bool:
        """Meets the whole pool (within 1e-6 dB) with every closed loop stable."""
        return self.stable and self.worst_margin <= 1e-6


class _Routh:
    """Routh first columns of the shifted, scaled characteristic polynomials, normalized at ``x_ref``."""

    def __init__(self, problem: DesignProblem, x_ref: np.ndarray, plants: np.ndarray):
        self.problem = problem
        self.system = problem.stability_system(x_ref, plants) if problem.groups and plants.size else []
        self.ref = None
        self.n_rows = 0
        if self.system:
            r = [v[:, 0, :] for v in self.raw(x_ref)]
            self.ref = [np.maximum(np.abs(v), 1e-6 * max(float(np.abs(v).max()), 1e-300)) for v in r]
            self.n_rows = int(sum(v.size for v in r))

    def raw(self, X: np.ndarray) -> list[np.ndarray]:
        """Routh entries (after the constant leading one) for a batch ``X`` of shape ``(b, n_params)``:
        per group an array ``(entries, b, plants)``."""
        st = self.problem.structure
        X = np.atleast_2d(np.asarray(X, dtype=float))
        numg, deng = st.polynomial_coefficients(X.T[:, :, None])
        out = []
        for g, M, _ in self.system:
            coef = self.problem.char_coefficients(g, numg, deng)
            c = np.stack([np.broadcast_to(np.asarray(v, float), (X.shape[0], len(g.plants))) for v in coef], axis=-1)
            c = c @ M
            with np.errstate(all="ignore"):
                col = np.array(routh_first_column([c[..., j] for j in range(c.shape[-1])]))
            out.append(col[1:])  # the leading entry is a positive constant (monic factors)
        return out

    def batch(self, X: np.ndarray) -> np.ndarray:
        """Normalized Routh rows for every point of ``X``, shape ``(b, rows)``."""
        X = np.atleast_2d(X)
        if not self.system:
            return np.zeros((X.shape[0], 0))
        parts = [np.moveaxis(r / ref[:, None, :], 1, 0).reshape(X.shape[0], -1)
                 for r, ref in zip(self.raw(X), self.ref)]
        vals = np.concatenate(parts, axis=1)
        return np.where(np.isfinite(vals), vals, -1e6)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.batch(x)[0]

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Forward differences, all perturbations in one batch."""
        h = 1e-7 * np.maximum(1.0, np.abs(x))
        X = np.vstack([x, x + np.diag(h)])
        V = self.batch(X)
        return ((V[1:] - V[0]) / h[:, None]).T


def _columns(problem: DesignProblem, active) -> np.ndarray:
    """Plants that appear in an ActiveSet (any spec, any frequency)."""
    cols = np.zeros(problem.pool.n_plants, dtype=bool)
    for m in active.masks:
        cols |= m.any(axis=0)
    cols[problem.templates.nominal_index] = True
    return np.flatnonzero(cols)


def _rows_of(active) -> np.ndarray:
    """Pool frequencies that appear in an ActiveSet (any spec, any plant)."""
    out = None
    for m in active.masks:
        r = m.any(axis=1)
        out = r if out is None else out | r
    return out


def _frequencies(problem: DesignProblem, x: np.ndarray, window_db: float = 3.0) -> np.ndarray:
    """The pool frequencies whose rows the pre-solve starts with: the design frequencies, the
    dense part of the pool (a decade around the design band) and, beyond it, where some spec is
    within ``window_db`` of active at ``x`` (the rest joins as it gets violated: SLSQP stalls on
    many nearly identical rows, e.g. |T| ~ 1 at every low frequency of a wide pool)."""
    pool = problem.pool
    lo, hi = problem.omega_band
    freqs = pool.is_design | ((pool.omega >= lo / 10 * (1 - 1e-9)) & (pool.omega <= hi * 10 * (1 + 1e-9)))
    for M in problem.margins(x):
        with np.errstate(invalid="ignore"):
            freqs |= np.nanmax(np.where(np.isnan(M), -np.inf, M), axis=1) > -window_db
    return freqs


def presolve(problem: DesignProblem, x0: np.ndarray, stability_plants: np.ndarray, lower: np.ndarray,
             upper: np.ndarray, *, backoff_db: float = 1e-3, rho: float = 100.0, max_iter: int = 200,
             max_rounds: int = 8, deadline: float | None = None) -> PresolveOutcome:
    """Elastic SLSQP from ``x0`` on the worst-plant pool rows and the Routh rows of ``stability_plants``.

    Cutting planes over the plants: the rows take their maximum over a subset
    of the pool plants (at first those that are worst somewhere at ``x0``);
    after each SLSQP run the whole pool is checked, the plants that are worst
    where it is violated or nearly active join the subset, the plants whose
    closed loop is unstable join the stability set, and SLSQP continues from
    the point reached (at most ``max_rounds`` runs; no new run once the
    ``time.perf_counter()`` value ``deadline`` is passed).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    >>> prob = DesignProblem(ts, [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])],
    ...                      qft.ControllerStructure(1, 1))
    >>> lo, hi = prob.structure.bounds(5e-3, 100.0)
    >>> x0 = prob.structure.spread_start(0.2, 30.0, gain=1.0)
    >>> out = presolve(prob, x0, prob.initial_stability_plants(), lo, hi)
    >>> out.feasible, bool(out.worst_margin <= 0)
    (True, True)
    """
    from scipy.optimize import minimize

    t0 = time.perf_counter()
    x = np.clip(np.asarray(x0, dtype=float), lower, upper)
    n = x.size
    plants = np.asarray(stability_plants, dtype=int)
    cols = _columns(problem, problem.initial_active(x))
    freqs = _frequencies(problem, x)
    iters, msg = 0, ""
    grad = np.zeros(n + 1)
    grad[0], grad[n] = 1.0, rho
    for rnd in range(max_rounds):
        back = problem.row_backoff(backoff_db, freqs)
        if rnd and deadline is not None and time.perf_counter() >= deadline:
            msg = "time limit reached"
            break
        routh = _Routh(problem, x, plants)
        cache: dict = {}

        def pool_rows(z: np.ndarray, cols: np.ndarray = cols, freqs: np.ndarray = freqs
                      ) -> tuple[np.ndarray, np.ndarray]:
            key = z.tobytes()
            if key not in cache:
                cache.clear()
                v, J, _ = problem.pool_constraints(z[:n], plants=cols, freqs=freqs)
                cache[key] = (v, J)
            return cache[key]

        v0, _ = pool_rows(np.r_[x, 0.0])
        z0 = np.r_[x, max(float((v0 + back).max()), 0.0) + 1e-3]
        cons = [{"type": "ineq", "fun": lambda z: z[n] - pool_rows(z)[0] - back,
                 "jac": lambda z: np.c_[-pool_rows(z)[1], np.ones(pool_rows(z)[0].size)]}]
        if routh.system:
            cons.append({"type": "ineq", "fun": lambda z: routh(z[:n]),
                         "jac": lambda z: np.c_[routh.jacobian(z[:n]), np.zeros(routh.n_rows)]})
        with np.errstate(all="ignore"):
            res = minimize(lambda z: z[0] + rho * z[n], z0, jac=lambda z: grad, method="SLSQP",
                           bounds=list(zip(lower, upper)) + [(0.0, None)], constraints=cons,
                           options={"maxiter": max_iter, "ftol": 1e-10})
        iters += int(res.nit)
        msg = str(res.message)
        z = np.asarray(res.x, float)
        if not np.all(np.isfinite(z)):
            break
        x = np.clip(z[:n], lower, upper)
        if float(z[n]) > 1e-6:
            break  # the elastic optimum violates the subset already: infeasible from this start
        grow = False
        if problem.groups:
            unstable = np.flatnonzero(~problem.closed_loop_stable(x))
            new = np.setdiff1d(unstable, plants)
            if new.size:
                plants, grow = np.union1d(plants, new), True
        add, worst = problem.violations(x, near_db=0.05)
        new_cols = np.setdiff1d(_columns(problem, add), cols)
        if worst > 0 and new_cols.size:
            cols, grow = np.union1d(cols, new_cols), True
        new_freqs = _rows_of(add) & ~freqs
        if worst > 0 and np.any(new_freqs):
            freqs, grow = freqs | new_freqs, True
        if not grow:
            break
    worst = problem.worst_margin(x)
    stable = (not problem.groups) or bool(problem.closed_loop_stable(x).all())
    slack = max(worst, 0.0)
    return PresolveOutcome(x, float(slack), float(worst), bool(stable), iters, time.perf_counter() - t0, msg)
