"""The physical floor: the least peak torque that can keep ``|r - q1| <= e_max``.

For the full nonlinear single-link flexible-joint robot (:mod:`qftopt.fjr.model`)
started from rest, the least ``max |u(t)|`` with which the link can follow
``r(t) = a sin(omega t)`` within ``|r(t) - q1(t)| <= e_max`` on ``[0, T]`` is
(after discretization) a linear programme:

* the torque is piecewise constant on a time grid (:func:`floor_grid`: a
  geometric grading from ``h_min`` up to a uniform step, because from rest the
  catch-up transient lasts about ``e_max / (a omega)`` seconds);
* the dynamics are linearized about a trajectory ``q_bar`` (first the
  reference, then the nonlinear trajectory of the previous torque), frozen per
  interval and discretized exactly (matrix exponential);
* ``min t`` subject to ``-t <= u_i <= t`` and the error bound at the grid
  points and ``n_check`` intermediate points per interval;
* a second LP stage picks, among the torques with the optimal peak, the one
  closest to the inverse-dynamics torque of the reference and with the least
  mean error (the peak alone leaves the torque after the transient free);
* a sequential correction re-linearizes about the nonlinear trajectory of the
  previous torque (in deviation form: the previous torque reproduces its
  nonlinear trajectory exactly), until the nonlinear simulation of the LP
  torque keeps ``|e| <= e_max (1 + tol)`` (the LP bound is tightened if the
  residual excess, between the LP's constraint points, persists).

The LP core (:func:`min_peak_input`) is generic: any LTI or piecewise-frozen
LTV system ``x' = A x + B u + d`` with a scalar input and a scalar output.
See ``docs/fjr.md`` ("The physical floor").
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp
from scipy.optimize import linprog

from qftopt._results import compact_repr
from qftopt.exceptions import InputError
from qftopt.fjr.model import FJRParameters

__all__ = [
    "Discretization",
    "PeakInputResult",
    "FloorResult",
    "FloorCurve",
    "curve_of",
    "discretize",
    "min_peak_input",
    "floor_grid",
    "steady_state_torque",
    "torque_floor",
    "torque_floor_curve",
]

_SOLVERS = ("highs", "highs-ds", "highs-ipm")
_SECOND = (None, "input", "centre", "input+centre")
_LINPROG_STATUS = {0: "optimal", 1: "iteration_limit", 2: "infeasible", 3: "unbounded", 4: "numerical"}


# ---------------------------------------------------------------------------
# Validation helpers
# ---------------------------------------------------------------------------

def _positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool):
        raise InputError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InputError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


def _count(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_solver(solver: Any) -> str:
    if solver not in _SOLVERS:
        raise InputError(f"solver must be one of {_SOLVERS}, got {solver!r}")
    return str(solver)


def _check_reference(reference: Any) -> tuple[float, float]:
    try:
        a, w = reference
    except (TypeError, ValueError):
        raise InputError(f"reference must be a pair (amplitude, omega), got {reference!r}") from None
    return _positive("reference amplitude", a), _positive("reference omega", w)


# ---------------------------------------------------------------------------
# Generic LP core
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Discretization:
    """Exact per-interval discretization of ``x' = A_j x + B_j u_j + d_j``.

    On interval ``j`` (``t_j <= t < t_{j+1}``, constant ``u_j``) the state at
    ``t_j + s`` is ``Phi(s) x_j + Gamma(s) u_j + c(s)``; this holds it at the
    interval's end and at the intermediate fractions ``theta`` of the step.

    Attributes
    ----------
    t : numpy.ndarray, shape (N + 1,)
        The time grid.
    phi, gamma, c : numpy.ndarray, shapes (N, n, n), (N, n), (N, n)
        Transition to the end of each interval.
    theta : numpy.ndarray, shape (m,)
        Fractions in ``(0, 1)`` of the intermediate (check) points.
    phi_c, gamma_c, c_c : numpy.ndarray, shapes (N, m, n, n), (N, m, n), (N, m, n)
        Transition to the intermediate points.
    """

    t: np.ndarray
    phi: np.ndarray
    gamma: np.ndarray
    c: np.ndarray
    theta: np.ndarray
    phi_c: np.ndarray
    gamma_c: np.ndarray
    c_c: np.ndarray

    @property
    def n_intervals(self) -> int:
        """Number of intervals ``N``."""
        return int(self.t.size - 1)

    @property
    def n_states(self) -> int:
        """State dimension ``n``."""
        return int(self.phi.shape[1])

    def check_times(self) -> np.ndarray:
        """Times of the intermediate points, shape ``(N, m)``."""
        h = np.diff(self.t)
        return self.t[:-1, None] + h[:, None] * self.theta[None, :]


def _per_interval(name: str, value: Any, n_int: int, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == shape:
        arr = np.broadcast_to(arr, (n_int,) + shape)
    elif arr.shape != (n_int,) + shape:
        raise InputError(f"{name} must have shape {shape} or {(n_int,) + shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr


def _check_grid(t_grid: Any) -> np.ndarray:
    t = np.asarray(t_grid, dtype=float).ravel()
    if t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise InputError("t_grid must hold at least 2 finite, strictly increasing times")
    return t


def _expm_batch(M: np.ndarray, order: int = 14) -> np.ndarray:
    """Matrix exponentials of a stack ``(K, n, n)``: scaling and squaring with a Taylor core.

    Each matrix is scaled by ``2^-s`` to a 1-norm ``<= 1/4`` (truncation error
    ``< 0.25^15 / 15! ~ 7e-22``), its Taylor polynomial evaluated by Horner's rule,
    and squared ``s`` times. Vectorized: :func:`scipy.linalg.expm` on the
    ``~3000`` small matrices of a floor LP took ~13 s (measured), this ~15 ms; it
    agrees with it to ~2e-15 absolute on those matrices.
    """
    nrm = np.max(np.sum(np.abs(M), axis=-2), axis=-1)
    s = np.maximum(0, np.ceil(np.log2(np.maximum(nrm, 1e-300) / 0.25))).astype(int)
    X = M / (2.0 ** s)[:, None, None]
    eye = np.eye(M.shape[-1])
    E = np.broadcast_to(eye, M.shape).copy()
    for k in range(order, 0, -1):
        E = eye + np.matmul(X, E) / k
    for i in range(int(s.max()) if s.size else 0):
        sel = s > i
        E[sel] = np.matmul(E[sel], E[sel])
    return E


def discretize(A: ArrayLike, B: ArrayLike, t_grid: ArrayLike, *, d: ArrayLike | None = None,
               n_check: int = 4) -> Discretization:
    """Exact (matrix-exponential) discretization of a piecewise-frozen LTV system.

    Parameters
    ----------
    A : array_like, shape (n, n) or (N, n, n)
        System matrix, constant or one per interval.
    B : array_like, shape (n,) or (N, n)
        Input vector (scalar input), constant or one per interval.
    t_grid : array_like, shape (N + 1,)
        Strictly increasing times; ``u`` is constant on each interval.
    d : array_like, shape (n,) or (N, n), optional
        Constant affine term per interval (default 0).
    n_check : int
        Number of equally spaced intermediate points per interval
        (fractions ``k / (n_check + 1)``, ``k = 1..n_check``).

    Returns
    -------
    Discretization

    Raises
    ------
    InputError
        Bad shapes or non-finite values.

    Examples
    --------
    >>> D = discretize([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], [0.0, 1.0], n_check=1)
    >>> D.phi[0].tolist(), D.gamma[0].tolist(), D.gamma_c[0, 0].tolist()
    ([[1.0, 1.0], [0.0, 1.0]], [0.5, 1.0], [0.125, 0.5])
    """
    t = _check_grid(t_grid)
    n_int = t.size - 1
    n_check = _count("n_check", n_check, 0)
    A0 = np.asarray(A, dtype=float)
    if A0.ndim not in (2, 3) or A0.shape[-1] != A0.shape[-2]:
        raise InputError(f"A must have shape (n, n) or (N, n, n), got {A0.shape}")
    n = A0.shape[-1]
    Aj = _per_interval("A", A0, n_int, (n, n))
    Bj = _per_interval("B", B, n_int, (n,))
    dj = _per_interval("d", np.zeros(n) if d is None else d, n_int, (n,))
    h = np.diff(t)
    theta = np.arange(1, n_check + 1, dtype=float) / (n_check + 1)
    fracs = np.concatenate([theta, [1.0]])                       # (m + 1,)
    M = np.zeros((n_int, n + 2, n + 2))
    M[:, :n, :n] = Aj
    M[:, :n, n] = Bj
    M[:, :n, n + 1] = dj
    Ms = M[:, None, :, :] * (h[:, None] * fracs[None, :])[:, :, None, None]
    E = _expm_batch(Ms.reshape(-1, n + 2, n + 2)).reshape(n_int, fracs.size, n + 2, n + 2)
    return Discretization(t=t, phi=E[:, -1, :n, :n].copy(), gamma=E[:, -1, :n, n].copy(),
                          c=E[:, -1, :n, n + 1].copy(), theta=theta, phi_c=E[:, :-1, :n, :n].copy(),
                          gamma_c=E[:, :-1, :n, n].copy(), c_c=E[:, :-1, :n, n + 1].copy())


def plot_torque(res: Any, ax: Any = None) -> Any:
    """A torque result's ``u(t)``, piecewise constant on ``res.t``, titled with its peak and status
    (:class:`FloorResult`, :class:`PeakInputResult`)."""
    from qftopt.plotting import plot_time_series

    t = np.repeat(np.asarray(res.t, float), 2)[1:-1]
    u = np.repeat(np.asarray(res.u, float), 2)
    return plot_time_series(t, {"u (N m)": u}, ax=ax, ylabel="torque u (N m)",
                            title=f"{type(res).__name__}: peak {np.max(np.abs(res.u)):.4g} N m"
                                  + ("" if res.success else f" (FAILED: {res.status})"))


@dataclass(frozen=True)
class PeakInputResult:
    """Solution of the least-peak-input LP (:func:`min_peak_input`).

    Attributes
    ----------
    status : str
        ``"optimal"``, ``"infeasible"``, ``"unbounded"``, ``"iteration_limit"``
        or ``"numerical"`` (HiGHS via :func:`scipy.optimize.linprog`).
    success : bool
        ``status == "optimal"``.
    message : str
    u_peak : float
        The LP optimum ``t = max |u_i|`` (``nan`` unless optimal).
    u : numpy.ndarray, shape (N,)
        Piecewise-constant input (empty unless optimal).
    t : numpy.ndarray, shape (N + 1,)
        Time grid.
    x : numpy.ndarray, shape (N + 1, n)
        States predicted by the discrete model (empty unless optimal).
    iterations : int
        Solver iterations (summed over the LP stages).
    solve_s : float
        Wall time in :func:`scipy.optimize.linprog` (s).
    n_variables, n_constraints : int
        LP size (first stage).
    """

    __repr__ = compact_repr

    status: str
    success: bool
    message: str
    u_peak: float
    u: np.ndarray
    t: np.ndarray
    x: np.ndarray
    iterations: int
    solve_s: float
    n_variables: int = 0
    n_constraints: int = 0

    def plot(self, ax: Any = None) -> Any:
        """The torque ``u(t)`` (piecewise constant on its grid) and its peak (:func:`plot_torque`).

        Examples
        --------
        >>> p = res.plot()  # doctest: +SKIP
        """
        return plot_torque(self, ax)

    def to_dict(self, signals: bool = True) -> dict[str, Any]:
        """Plain-data summary (the signals as lists when ``signals``).

        Examples
        --------
        >>> r = min_peak_input([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], [0.0, 0.5, 1.0], [0.0, 0.0],
        ...                    x_final=[1.0, 0.0])
        >>> sorted(r.to_dict(signals=False))[:3]
        ['iterations', 'message', 'n_constraints']
        """
        out = {"status": self.status, "success": self.success, "message": self.message,
               "u_peak": self.u_peak, "iterations": self.iterations, "solve_s": self.solve_s,
               "n_variables": self.n_variables, "n_constraints": self.n_constraints}
        if signals:
            out["t"] = self.t.tolist()
            out["u"] = self.u.tolist()
        return out


def _bounds_at(name: str, bound: Any, times: np.ndarray, default: float) -> np.ndarray:
    if bound is None:
        return np.full(times.shape, default)
    val = bound(times) if callable(bound) else bound
    arr = np.asarray(val, dtype=float)
    try:
        arr = np.broadcast_to(arr, times.shape).astype(float)
    except ValueError:
        raise InputError(f"{name} must be a scalar, a callable of t or an array of shape {times.shape}, "
                         f"got shape {arr.shape}") from None
    if np.any(np.isnan(arr)):
        raise InputError(f"{name} must not be NaN")
    return arr


def _linprog(cost: np.ndarray, A_ub: Any, b_ub: np.ndarray, A_eq: Any, b_eq: np.ndarray, bounds: list,
             solver: str, opts: dict) -> tuple[Any, float, int]:
    """:func:`scipy.optimize.linprog`; on a numerical failure (HiGHS status 4) or an iteration
    limit of the IPM, once more with the dual simplex (measured: the IPM can fail where the
    simplex solves, e.g. a coarse grid at e_max = 0.04)."""
    solve_s, iters = 0.0, 0
    for method in dict.fromkeys((solver, "highs-ds")):
        wall = time.perf_counter()
        res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method=method,
                      options=opts)
        solve_s += time.perf_counter() - wall
        iters += int(getattr(res, "nit", 0) or 0)
        if res.status not in (1, 4):
            break
    return res, solve_s, iters


def _solve_peak_lp(disc: Discretization, x0: np.ndarray, C: np.ndarray, lo_grid: np.ndarray,
                   hi_grid: np.ndarray, lo_chk: np.ndarray, hi_chk: np.ndarray, *,
                   x_final: np.ndarray | None, second: str | None = None, u_ref: np.ndarray | None = None,
                   peak_slack: float = 1e-6, u_scale: float, x_scale: np.ndarray, solver: str,
                   options: dict | None) -> PeakInputResult:
    """Build and solve the sparse, scaled LP (states as variables).

    Variables ``[X_0..X_N (scaled states), V_0..V_{N-1} (scaled input), tau]``;
    ``x = x_scale * X``, ``u = u_scale * V``, ``t = u_scale * tau``. With ``second`` a
    second stage keeps ``tau <= tau* (1 + peak_slack)`` and minimizes, time-weighted,
    ``sum |u_i - u_ref_i| / tau*`` (``"input"``), ``sum |y_j - (lo_j + hi_j)/2| / half-width``
    at the grid points (``"centre"``) or their sum (``"input+centre"``): a well-placed
    optimum among the ties.
    """
    N, n = disc.n_intervals, disc.n_states
    m = disc.theta.size
    nx = (N + 1) * n
    iv = nx                     # first input variable
    it = nx + N                 # tau
    nvar = it + 1
    sx = x_scale
    rows, cols, vals = [], [], []
    # dynamics: X_{j+1} - S^-1 Phi S X_j - S^-1 Gamma U V_j = S^-1 c_j
    j = np.arange(N)
    Pj = disc.phi * sx[None, None, :] / sx[None, :, None]          # (N, n, n)
    Gj = disc.gamma * u_scale / sx[None, :]
    r_idx = (j[:, None] * n + np.arange(n)[None, :])                # (N, n) row indices
    rows.append(r_idx.ravel())
    cols.append(((j + 1)[:, None] * n + np.arange(n)[None, :]).ravel())
    vals.append(np.ones(N * n))
    rows.append(np.repeat(r_idx[:, :, None], n, axis=2).ravel())
    cols.append(np.broadcast_to((j[:, None] * n + np.arange(n)[None, :])[:, None, :], (N, n, n)).ravel())
    vals.append(-Pj.ravel())
    rows.append(r_idx.ravel())
    cols.append(np.repeat(iv + j, n))
    vals.append(-Gj.ravel())
    A_eq = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(N * n, nvar))
    b_eq = (disc.c / sx[None, :]).ravel()

    # inequalities: output bounds at grid and check points, epigraph
    ub_rows, ub_cols, ub_vals, ub_rhs = [], [], [], []
    n_rows = 0

    def add(coef_cols: np.ndarray, coef_vals: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        # one constraint per row of coef_vals: lo <= coef . z <= hi, rows normalized
        nonlocal n_rows
        scale = np.max(np.abs(coef_vals), axis=1)
        scale[scale == 0] = 1.0
        cv = coef_vals / scale[:, None]
        for sign, bound in ((1.0, hi), (-1.0, -lo)):
            keep = np.isfinite(bound)
            k = int(keep.sum())
            if not k:
                continue
            rr = n_rows + np.arange(k)
            ub_rows.append(np.repeat(rr, cv.shape[1]))
            ub_cols.append(coef_cols[keep].ravel())
            ub_vals.append((sign * cv[keep]).ravel())
            ub_rhs.append(bound[keep] / scale[keep])
            n_rows += k

    Cs = C * sx                                                     # y = Cs . X
    gcols = np.arange(N + 1)[:, None] * n + np.arange(n)[None, :]
    add(gcols, np.broadcast_to(Cs, (N + 1, n)).copy(), lo_grid, hi_grid)
    if m:
        coef_x = np.einsum("k,jpkl,l->jpl", C, disc.phi_c, sx)      # (N, m, n)
        coef_u = np.einsum("k,jpk->jp", C, disc.gamma_c) * u_scale
        off = np.einsum("k,jpk->jp", C, disc.c_c)
        ccols = np.concatenate([np.broadcast_to(gcols[:-1, None, :], (N, m, n)),
                                np.broadcast_to((iv + j)[:, None, None], (N, m, 1))], axis=2)
        cvals = np.concatenate([coef_x, coef_u[:, :, None]], axis=2)
        add(ccols.reshape(N * m, n + 1), cvals.reshape(N * m, n + 1), (lo_chk - off).ravel(),
            (hi_chk - off).ravel())
    ecols = np.stack([iv + j, np.full(N, it)], axis=1)
    add(ecols, np.stack([np.ones(N), -np.ones(N)], axis=1), np.full(N, -np.inf), np.zeros(N))
    add(ecols, np.stack([-np.ones(N), -np.ones(N)], axis=1), np.full(N, -np.inf), np.zeros(N))
    A_ub = sp.csr_matrix((np.concatenate(ub_vals), (np.concatenate(ub_rows), np.concatenate(ub_cols))),
                         shape=(n_rows, nvar))
    b_ub = np.concatenate(ub_rhs)

    bounds = [(None, None)] * nvar
    for i in range(n):
        bounds[i] = (x0[i] / sx[i], x0[i] / sx[i])
    if x_final is not None:
        for i in range(n):
            if np.isfinite(x_final[i]):
                bounds[N * n + i] = (x_final[i] / sx[i], x_final[i] / sx[i])
    bounds[it] = (0.0, None)
    cost = np.zeros(nvar)
    cost[it] = 1.0
    opts = dict(options or {})
    res, solve_s, iters = _linprog(cost, A_ub, b_ub, A_eq, b_eq, bounds, solver, opts)
    status = _LINPROG_STATUS.get(res.status, "error")
    empty = np.zeros(0)
    if status != "optimal":
        return PeakInputResult(status=status, success=False, message=str(res.message), u_peak=math.nan,
                               u=empty, t=disc.t, x=empty.reshape(0, n), iterations=iters, solve_s=solve_s,
                               n_variables=nvar, n_constraints=n_rows + N * n)
    z = res.x
    message = str(res.message)
    if second is not None:
        # second stage: among the (near-)optimal peaks, minimize a secondary L1 objective
        tau_star = float(z[it])
        terms_w, terms_c, terms_v, terms_t = [], [], [], []
        if "input" in second:      # the input closest to u_ref (time-weighted, relative to the peak)
            rel = max(tau_star, 1e-300)
            terms_w.append(np.diff(disc.t) / (disc.t[-1] - disc.t[0]))
            terms_c.append((iv + j)[:, None])
            terms_v.append(np.full((N, 1), 1.0 / rel))
            terms_t.append(u_ref / u_scale / rel)
        if "centre" in second:     # the output closest to the centre of its band at the grid points
            idx = np.flatnonzero(np.isfinite(lo_grid) & np.isfinite(hi_grid))
            half = np.maximum((hi_grid[idx] - lo_grid[idx]) / 2, 1e-300)
            tw = np.zeros(N + 1)
            hh = np.diff(disc.t)
            tw[:-1] += hh / 2
            tw[1:] += hh / 2
            terms_w.append(tw[idx] / (disc.t[-1] - disc.t[0]))
            terms_c.append(gcols[idx])
            terms_v.append(Cs[None, :] / half[:, None])
            terms_t.append((hi_grid[idx] + lo_grid[idx]) / 2 / half)
        width = max(c.shape[1] for c in terms_c)
        k_cols = np.concatenate([np.pad(c, ((0, 0), (0, width - c.shape[1])), constant_values=-1)
                                 for c in terms_c])
        k_vals = np.concatenate([np.pad(v, ((0, 0), (0, width - v.shape[1]))) for v in terms_v])
        target = np.concatenate(terms_t)
        w = np.concatenate(terms_w)
        K = w.size
        s0 = nvar
        nvar2 = nvar + K
        keep = k_cols >= 0
        kc = k_cols[keep]
        kv = k_vals[keep]
        rr = np.broadcast_to(np.arange(K)[:, None], k_cols.shape)[keep]
        extra = sp.csr_matrix((np.concatenate([kv, -np.ones(K), -kv, -np.ones(K)]),
                               (np.concatenate([rr, np.arange(K), K + rr, K + np.arange(K)]),
                                np.concatenate([kc, s0 + np.arange(K), kc, s0 + np.arange(K)]))),
                              shape=(2 * K, nvar2))
        A_ub2 = sp.vstack([sp.hstack([A_ub, sp.csr_matrix((n_rows, K))]), extra]).tocsr()
        b_ub2 = np.concatenate([b_ub, target, -target])
        A_eq2 = sp.hstack([A_eq, sp.csr_matrix((N * n, K))]).tocsr()
        bounds2 = bounds + [(0.0, None)] * K
        bounds2[it] = (0.0, tau_star * (1.0 + peak_slack))
        cost2 = np.zeros(nvar2)
        cost2[s0:] = w
        res2, s2, i2 = _linprog(cost2, A_ub2, b_ub2, A_eq2, b_eq, bounds2, solver, opts)
        solve_s += s2
        iters += i2
        if res2.status == 0:
            z = res2.x[:nvar]
        else:   # keep the first-stage optimum: it is a valid solution
            message += f"; second stage ({second}) failed: {res2.message}"
    X = z[:nx].reshape(N + 1, n) * sx[None, :]
    u = z[iv:iv + N] * u_scale
    return PeakInputResult(status="optimal", success=True, message=message,
                           u_peak=float(np.max(np.abs(u))) if N else 0.0, u=u, t=disc.t, x=X,
                           iterations=iters, solve_s=solve_s, n_variables=nvar, n_constraints=n_rows + N * n)


def _lp_inputs(disc: Discretization, x0: Any, C: Any, lower: Any, upper: Any, x_final: Any,
               u_scale: Any, x_scale: Any) -> tuple:
    n = disc.n_states
    x0 = np.asarray(x0, dtype=float).ravel()
    if x0.shape != (n,) or not np.all(np.isfinite(x0)):
        raise InputError(f"x0 must be {n} finite numbers, got {x0!r}")
    if C is None:
        C = np.eye(n)[0]
    C = np.asarray(C, dtype=float).ravel()
    if C.shape != (n,) or not np.all(np.isfinite(C)):
        raise InputError(f"C must be {n} finite numbers (a scalar output), got shape {C.shape}")
    if x_final is not None:
        x_final = np.asarray(x_final, dtype=float).ravel()
        if x_final.shape != (n,) or np.any(np.isinf(x_final)):
            raise InputError(f"x_final must be {n} numbers (NaN = free), got {x_final!r}")
    u_scale = _positive("u_scale", 1.0 if u_scale is None else u_scale)
    x_scale = np.ones(n) if x_scale is None else np.asarray(x_scale, dtype=float).ravel()
    if x_scale.shape != (n,) or not np.all(np.isfinite(x_scale)) or np.any(x_scale <= 0):
        raise InputError(f"x_scale must be {n} finite positive numbers, got {x_scale!r}")
    tc = disc.check_times()
    lo_g = _bounds_at("lower", lower, disc.t, -np.inf)
    hi_g = _bounds_at("upper", upper, disc.t, np.inf)
    lo_c = _bounds_at("lower", lower, tc, -np.inf)
    hi_c = _bounds_at("upper", upper, tc, np.inf)
    return x0, C, lo_g, hi_g, lo_c, hi_c, x_final, u_scale, x_scale


def min_peak_input(A: ArrayLike, B: ArrayLike, t_grid: ArrayLike, x0: ArrayLike, *,
                   d: ArrayLike | None = None, C: ArrayLike | None = None,
                   lower: float | ArrayLike | Callable[[np.ndarray], ArrayLike] | None = None,
                   upper: float | ArrayLike | Callable[[np.ndarray], ArrayLike] | None = None,
                   x_final: ArrayLike | None = None, n_check: int = 4,
                   second: str | None = None, u_ref: ArrayLike | None = None,
                   peak_slack: float = 1e-6, u_scale: float | None = None,
                   x_scale: ArrayLike | None = None, solver: str = "highs",
                   options: dict | None = None) -> PeakInputResult:
    """Least peak ``max |u_i|`` of a piecewise-constant input, as a linear programme.

    For ``x' = A_j x + B_j u + d_j`` on ``[t_j, t_{j+1})`` (LTI when ``A``, ``B``
    and ``d`` are single matrices), ``u = u_j`` constant there and
    ``x(t_0) = x0``::

        min  t   s.t.  -t <= u_j <= t,
                       lower(s) <= C x(s) <= upper(s)   at the grid points and
                                                        n_check points per interval,
                       x(t_N) = x_final                 (where given, NaN = free).

    The dynamics are discretized exactly (:func:`discretize`); the states are
    LP variables (sparse equality constraints), solved by HiGHS through
    :func:`scipy.optimize.linprog`.

    Parameters
    ----------
    A, B, t_grid, d, n_check
        As in :func:`discretize`.
    x0 : array_like, shape (n,)
        Initial state.
    C : array_like, shape (n,), optional
        Output row (default: the first state).
    lower, upper : float, array_like or callable, optional
        Output bounds: a scalar, a callable ``f(times)`` (vectorized), or
        ``None`` (unbounded); ``+-inf`` disables a side.
    x_final : array_like, shape (n,), optional
        Terminal state (``NaN`` entries free).
    second : {None, "input", "centre"}
        A second LP that picks, among the inputs whose peak is within
        ``peak_slack`` (relative) of the optimum, the one with the least
        time-weighted ``sum |u_j - u_ref_j|`` (``"input"``) or
        ``sum |C x_j - (lower_j + upper_j) / 2| / half-width`` over the grid
        points with both bounds (``"centre"``). The peak alone has many optimal
        inputs; this makes the choice well defined.
    u_ref : array_like, shape (N,), optional
        Reference input of ``second="input"`` (default 0: the least "fuel").
    peak_slack : float
        Relative slack on the peak in the second stage, ``>= 0``.
    u_scale : float, optional
        Expected size of ``u`` (variables are scaled by it; HiGHS ignores
        matrix entries below ``1e-9``).
    x_scale : array_like, shape (n,), optional
        Expected size of each state.
    solver : {"highs", "highs-ds", "highs-ipm"}
        The :func:`scipy.optimize.linprog` method.
    options : dict, optional
        Passed to :func:`scipy.optimize.linprog`.

    Returns
    -------
    PeakInputResult
        A failure (infeasible, ...) is a status, never ``success``.

    Raises
    ------
    InputError
        Bad shapes, values or solver name.

    Examples
    --------
    Move a double integrator ``x'' = u`` from rest to rest over ``d = 1`` in
    ``T = 2``: the bang-bang optimum is ``4 d / T^2 = 1``.

    >>> r = min_peak_input([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], np.linspace(0.0, 2.0, 11),
    ...                    [0.0, 0.0], x_final=[1.0, 0.0])
    >>> r.status, round(r.u_peak, 6)
    ('optimal', 1.0)
    """
    solver = _check_solver(solver)
    disc = discretize(A, B, t_grid, d=d, n_check=n_check)
    x0, C, lo_g, hi_g, lo_c, hi_c, x_final, u_scale, x_scale = _lp_inputs(
        disc, x0, C, lower, upper, x_final, u_scale, x_scale)
    if second not in _SECOND:
        raise InputError(f"second must be one of {_SECOND}, got {second!r}")
    if u_ref is not None or (second is not None and "input" in second):
        u_ref = np.zeros(disc.n_intervals) if u_ref is None else np.asarray(u_ref, dtype=float).ravel()
        if u_ref.shape != (disc.n_intervals,) or not np.all(np.isfinite(u_ref)):
            raise InputError(f"u_ref must be {disc.n_intervals} finite numbers")
    peak_slack = _positive("peak_slack", peak_slack, allow_zero=True)
    return _solve_peak_lp(disc, x0, C, lo_g, hi_g, lo_c, hi_c, x_final=x_final, second=second, u_ref=u_ref,
                          peak_slack=peak_slack, u_scale=u_scale, x_scale=x_scale, solver=solver,
                          options=options)


# ---------------------------------------------------------------------------
# FJR: grid, steady state, nonlinear check
# ---------------------------------------------------------------------------

def floor_grid(t_final: float = 5.0, *, n_intervals: int = 500, h_min: float = 1e-5,
               growth: float = 1.05) -> np.ndarray:
    """Time grid of the floor LP: geometric from ``h_min``, then uniform.

    Steps ``h_min, h_min growth, h_min growth^2, ...`` until they reach the
    uniform step ``h = t_final / n_intervals``, then steps of (about) ``h``;
    the uniform part is stretched slightly to end exactly at ``t_final``.

    Parameters
    ----------
    t_final : float
        Horizon (s), ``> 0``.
    n_intervals : int
        ``t_final / h`` (the uniform step); the grid has a few more intervals
        (the geometric part).
    h_min : float
        First step (s), ``0 < h_min <= h``.
    growth : float
        Ratio of consecutive geometric steps, ``> 1``.

    Returns
    -------
    numpy.ndarray
        Strictly increasing times from 0 to ``t_final``.

    Examples
    --------
    >>> g = floor_grid(1.0, n_intervals=10, h_min=1e-3, growth=2.0)
    >>> g[:5].tolist(), bool(g[-1] == 1.0)
    ([0.0, 0.001, 0.003, 0.007, 0.015], True)
    """
    t_final = _positive("t_final", t_final)
    n_intervals = _count("n_intervals", n_intervals, 1)
    h_min = _positive("h_min", h_min)
    growth = _positive("growth", growth)
    if growth <= 1.0:
        raise InputError(f"growth must be > 1, got {growth!r}")
    h = t_final / n_intervals
    if h_min > h:
        raise InputError(f"h_min must be <= t_final / n_intervals = {h:g}, got {h_min!r}")
    steps = []
    s, total = h_min, 0.0
    while s < h and total + s < t_final:
        steps.append(s)
        total += s
        s *= growth
    rest = t_final - total
    n_u = max(int(math.ceil(rest / h - 1e-9)), 1)
    steps += [rest / n_u] * n_u
    t = np.concatenate([[0.0], np.cumsum(steps)])
    t[-1] = t_final
    return t


def steady_state_torque(t: ArrayLike, *, params: FJRParameters = FJRParameters(),
                        reference: tuple[float, float] = (1.0, 8.0)) -> np.ndarray:
    """Torque of the exact tracking ``q1 = a sin(omega t)`` (inverse dynamics).

    ``q2 = q1 + (I q1'' + m g L sin q1) / k`` and
    ``u = J q2'' - k (q1 - q2) = J q2'' + I q1'' + m g L sin q1``; it needs
    the matching (non-rest) initial state, so it is a comparison, not a floor.

    Parameters
    ----------
    t : array_like
        Times (s).
    params : FJRParameters
    reference : (float, float)
        ``(a, omega)``.

    Returns
    -------
    numpy.ndarray

    Examples
    --------
    >>> t = np.linspace(0.0, 2 * np.pi / 8, 2001)
    >>> round(float(np.max(np.abs(steady_state_torque(t)))), 1)
    82.2
    """
    a, w = _check_reference(reference)
    if not isinstance(params, FJRParameters):
        raise InputError(f"params must be FJRParameters, got {type(params).__name__}")
    t = np.asarray(t, dtype=float)
    p = params
    q = a * np.sin(w * t)
    dq = a * w * np.cos(w * t)
    ddq = -w**2 * q
    d4q = w**4 * q
    # (sin q)'' = cos q q'' - sin q q'^2
    dd_sin = np.cos(q) * ddq - np.sin(q) * dq**2
    ddq2 = ddq + (p.I * d4q + p.mgl * dd_sin) / p.k
    return p.J * ddq2 + p.I * ddq + p.mgl * np.sin(q)


def _fjr_matrices(p: FJRParameters, qbar: np.ndarray, affine: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-interval (A_j, B, d_j) of the FJR linearized about ``q_bar`` (one value per interval)."""
    N = qbar.size
    A = np.zeros((N, 4, 4))
    A[:, 0, 1] = 1.0
    A[:, 1, 0] = -(p.mgl * np.cos(qbar) + p.k) / p.I
    A[:, 1, 2] = p.k / p.I
    A[:, 2, 3] = 1.0
    A[:, 3, 0] = p.k / p.J
    A[:, 3, 2] = -p.k / p.J
    B = np.array([0.0, 0.0, 0.0, 1.0 / p.J])
    d = np.zeros((N, 4))
    if affine:
        d[:, 1] = -p.mgl / p.I * (np.sin(qbar) - np.cos(qbar) * qbar)
    return A, B, d


def _simulate_pwc(p: FJRParameters, t: np.ndarray, u: np.ndarray, fracs: np.ndarray, *,
                  rtol: float = 1e-11, atol: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Nonlinear robot from rest under the piecewise-constant ``u``, segment by segment.

    Returns the states at ``t_j + f h_j`` for every ``f`` in ``fracs`` (shape
    ``(N, len(fracs), 4)``) and the states at the grid points (``(N + 1, 4)``).
    """
    mgl, I, J, k = p.mgl, p.I, p.J, p.k
    x = np.zeros(4)
    N = u.size
    out = np.empty((N, fracs.size, 4))
    grid = np.empty((N + 1, 4))
    grid[0] = x
    ev = np.concatenate([fracs, [1.0]])
    for j in range(N):
        uj = float(u[j])

        def f(_t: float, s: np.ndarray, uj: float = uj) -> np.ndarray:
            spring = k * (s[0] - s[2])
            return np.array([s[1], -(mgl * math.sin(s[0]) + spring) / I, s[3], (spring + uj) / J])

        t0, t1 = float(t[j]), float(t[j + 1])
        te = t0 + (t1 - t0) * ev
        te[-1] = t1
        te[0] = t0
        sol = solve_ivp(f, (t0, t1), x, method="DOP853", t_eval=te, rtol=rtol,
                        atol=1e-12 if atol is None else atol)
        if sol.status != 0 or sol.y.shape[1] != te.size:
            raise RuntimeError(f"nonlinear simulation failed on interval {j}: {sol.message}")
        out[j] = sol.y[:, :-1].T
        x = sol.y[:, -1]
        grid[j + 1] = x
    return out, grid


# ---------------------------------------------------------------------------
# FJR floor
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class FloorResult:
    """The least peak torque for ``|r - q1| <= e_max`` (:func:`torque_floor`).

    Attributes
    ----------
    status : str
        ``"optimal"`` (LP optimal and its torque keeps the nonlinear error within
        ``e_max (1 + tol)``), ``"not_converged"`` (LP optimal, nonlinear check
        still above), or the LP's failure (``"infeasible"``, ``"numerical"``, ...).
    success : bool
    message : str
    e_max : float
        The requested bound (rad).
    u_peak : float
        The LP optimum ``max |u_i|`` of the last LP (N m); ``nan`` on failure.
    t : numpy.ndarray, shape (N + 1,)
        Time grid (s).
    u : numpy.ndarray, shape (N,)
        Torque samples (piecewise constant on the grid).
    e_inf : float
        ``max |r - q1|`` of the nonlinear robot under ``u``, on ``n_verify``
        points per interval (``nan`` if not simulated).
    u_inf : float
        ``max |u|`` applied in that simulation.
    e_lp : float
        Error bound used in the last LP (``<= e_max``: tightened if needed).
    iterations : int
        Number of LPs solved (correction iterations).
    lp_iterations : int
        HiGHS iterations, summed.
    solve_s : float
        Time in the LP solver (s), summed.
    wall_s : float
        Total wall time (s).
    history : tuple of dict
        Per correction iteration: ``e_lp``, ``u_peak``, ``e_inf`` and
        ``e_lp_points`` (the nonlinear error at the LP's constraint points).
    params : FJRParameters
    reference : (float, float)
    t_final : float
    """

    __repr__ = compact_repr

    status: str
    success: bool
    message: str
    e_max: float
    u_peak: float
    t: np.ndarray
    u: np.ndarray
    e_inf: float
    u_inf: float
    e_lp: float
    iterations: int
    lp_iterations: int
    solve_s: float
    wall_s: float
    history: tuple = ()
    params: FJRParameters = field(default_factory=FJRParameters)
    reference: tuple = (1.0, 8.0)
    t_final: float = 5.0

    @property
    def n_intervals(self) -> int:
        """Number of torque intervals."""
        return int(self.u.size)

    def plot(self, ax: Any = None) -> Any:
        """The torque ``u(t)`` (piecewise constant on its grid) and its peak (:func:`plot_torque`).

        Examples
        --------
        >>> p = res.plot()  # doctest: +SKIP
        """
        return plot_torque(self, ax)

    def to_dict(self, signals: bool = False) -> dict[str, Any]:
        """Plain-data summary; the time grid and torque too when ``signals``.

        Examples
        --------
        >>> r = torque_floor(0.3, t_final=0.3, n_intervals=15, growth=1.2, n_check=4)
        >>> d = r.to_dict()
        >>> d["success"], d["e_max"]
        (True, 0.3)
        """
        out = {"status": self.status, "success": self.success, "message": self.message,
               "e_max": self.e_max, "u_peak": self.u_peak, "e_inf": self.e_inf, "u_inf": self.u_inf,
               "e_lp": self.e_lp, "iterations": self.iterations, "lp_iterations": self.lp_iterations,
               "solve_s": self.solve_s, "wall_s": self.wall_s, "n_intervals": self.n_intervals,
               "t_final": self.t_final, "reference": list(self.reference), "params": self.params.to_dict(),
               "history": [dict(h) for h in self.history]}
        if signals:
            out["t"] = self.t.tolist()
            out["u"] = self.u.tolist()
        return out


def torque_floor(e_max: float, *, params: FJRParameters = FJRParameters(), t_final: float = 5.0,
                 reference: tuple[float, float] = (1.0, 8.0), n_intervals: int = 500,
                 h_min: float = 1e-5, growth: float = 1.05, n_check: int = 9, n_verify: int = 16,
                 max_iter: int = 8, tol: float = 1e-3, solver: str = "highs-ipm",
                 options: dict | None = None) -> FloorResult:
    """Least peak torque with which the nonlinear FJR, from rest, keeps ``|r - q1| <= e_max``.

    ``r(t) = a sin(omega t)`` on ``[0, t_final]``. A piecewise-constant torque on
    :func:`floor_grid` and the LP of :func:`min_peak_input` on the robot
    linearized about ``q_bar`` (``sin q1 ~ sin q_bar + cos q_bar (q1 - q_bar)``,
    frozen at each interval's midpoint). Iteration 0 linearizes about the
    reference; each following one about the nonlinear trajectory of the previous
    torque, in deviation form (the previous torque reproduces its nonlinear
    trajectory exactly). Every LP has a second stage that picks, among the
    torques with the optimal peak (to ``1e-6`` relative), the one that minimizes
    ``mean |u - u_ss| / u_peak + mean |e| / e_lp`` (``u_ss``: the inverse-dynamics
    torque of the reference, :func:`steady_state_torque`): the peak alone leaves
    the torque after the transient undetermined, and without this the LP picks
    chattering or boundary-hugging torques. It stops when the nonlinear
    simulation (DOP853, segment by segment, ``n_verify`` points per interval)
    keeps ``max |e| <= e_max (1 + tol)``. If the nonlinear error at the LP's own
    constraint points is within ``e_lp (1 + tol/2)`` (the linearization is
    accurate) but the excess persists between them, the LP bound ``e_lp`` is
    tightened by ``e_max / e_inf``.

    Parameters
    ----------
    e_max : float
        Error bound (rad), finite and ``> 0``.
    params : FJRParameters
        The robot.
    t_final : float
        Horizon (s).
    reference : (float, float)
        ``(amplitude, omega)`` of ``r = a sin(omega t)``.
    n_intervals, h_min, growth
        The grid (:func:`floor_grid`).
    n_check : int
        Intermediate constraint points per interval (default 9: the nonlinear
        error between them exceeded ``e_max`` by up to 9e-4 relative with 4, by
        1.4e-4 with 9, measured at ``e_max = 0.04``).
    n_verify : int
        Points per interval of the nonlinear check (in addition to the check points).
    max_iter : int
        Maximum number of LPs (correction iterations), ``>= 1``.
    tol : float
        Relative tolerance of the nonlinear check.
    solver : {"highs", "highs-ds", "highs-ipm"}
        :func:`scipy.optimize.linprog` method. Default the interior point
        (measured 1.1 s against 4.7 s for the simplex that ``"highs"`` chose on
        the first LP at ``e_max = 0.3``); a numerical failure is retried with the
        dual simplex.
    options : dict, optional
        Passed to :func:`scipy.optimize.linprog`.

    Returns
    -------
    FloorResult
        LP failures and an unmet nonlinear check are statuses, never ``success``.

    Raises
    ------
    InputError
        Bad arguments (named).

    Examples
    --------
    >>> r = torque_floor(0.3, t_final=0.3, n_intervals=15, growth=1.2,
    ...                  n_check=4)
    >>> r.success, bool(r.e_inf <= 0.3 * 1.001), bool(500 < r.u_peak < 5000)
    (True, True, True)
    """
    wall0 = time.perf_counter()
    e_max = _positive("e_max", e_max)
    t_final = _positive("t_final", t_final)
    a, w = _check_reference(reference)
    if not isinstance(params, FJRParameters):
        raise InputError(f"params must be FJRParameters, got {type(params).__name__}")
    n_check = _count("n_check", n_check, 0)
    n_verify = _count("n_verify", n_verify, 1)
    max_iter = _count("max_iter", max_iter, 1)
    tol = _positive("tol", tol, allow_zero=True)
    solver = _check_solver(solver)
    t = floor_grid(t_final, n_intervals=n_intervals, h_min=h_min, growth=growth)
    p = params
    N = t.size - 1
    h = np.diff(t)
    ref = lambda s: a * np.sin(w * s)  # noqa: E731
    # scales: the catch-up transient lasts tau ~ e / (a w); q1 is a 4th integral of u
    tau = min(e_max / (a * w), t_final)
    u_scale = max(6.0 * p.I * p.J * (a * w) / (p.k * tau**3), p.mgl, 1.0)
    x_scale = np.array([a, a * w, max(a, u_scale * tau**2 / (2 * p.J)), max(a * w, u_scale * tau / p.J)])
    atol = 1e-13 * x_scale
    theta = np.arange(1, n_check + 1, dtype=float) / (n_check + 1)
    fver = np.arange(n_verify, dtype=float) / n_verify
    fracs = np.unique(np.concatenate([fver, theta, [0.5]]))
    i_theta = np.searchsorted(fracs, theta)
    i_mid = int(np.searchsorted(fracs, 0.5))
    C = np.array([1.0, 0.0, 0.0, 0.0])
    tc = t[:-1, None] + h[:, None] * theta[None, :]
    bands = lambda e: (ref(t) - e, ref(t) + e, ref(tc) - e, ref(tc) + e)  # noqa: E731

    # the secondary objective: among the optimal peaks, the torque closest to the
    # inverse-dynamics torque of the reference (smooth after the transient)
    u_ss = steady_state_torque(t[:-1] + h / 2, params=p, reference=(a, w))
    e_lp = e_max
    history: list[dict[str, float]] = []
    lp_iters, solve_s = 0, 0.0
    u_prev: np.ndarray | None = None
    sim_pts = sim_grid = None
    last: PeakInputResult | None = None
    e_inf = u_inf = math.nan
    status, message = "not_converged", ""
    for k in range(max_iter):
        if u_prev is None:
            A, B, d = _fjr_matrices(p, ref(t[:-1] + h / 2), affine=True)
            disc = discretize(A, B, t, d=d, n_check=n_check)
        else:
            A, B, _ = _fjr_matrices(p, sim_pts[:, i_mid, 0], affine=False)
            d0 = discretize(A, B, t, n_check=n_check)
            # deviation form: the previous torque reproduces its nonlinear trajectory
            c = sim_grid[1:] - np.einsum("jkl,jl->jk", d0.phi, sim_grid[:-1]) - d0.gamma * u_prev[:, None]
            c_c = (sim_pts[:, i_theta, :] - np.einsum("jpkl,jl->jpk", d0.phi_c, sim_grid[:-1])
                   - d0.gamma_c * u_prev[:, None, None])
            disc = Discretization(t=t, phi=d0.phi, gamma=d0.gamma, c=c, theta=d0.theta, phi_c=d0.phi_c,
                                  gamma_c=d0.gamma_c, c_c=c_c)
        lo_g, hi_g, lo_c, hi_c = bands(e_lp)
        last = _solve_peak_lp(disc, np.zeros(4), C, lo_g, hi_g, lo_c, hi_c, x_final=None,
                              second="input+centre", u_ref=u_ss,
                              u_scale=u_scale, x_scale=x_scale, solver=solver, options=options)
        lp_iters += last.iterations
        solve_s += last.solve_s
        if not last.success:
            status, message = last.status, f"LP (iteration {k}, e_lp = {e_lp:.6g}): {last.message}"
            e_inf = u_inf = math.nan
            break
        try:
            sim_pts, sim_grid = _simulate_pwc(p, t, last.u, fracs, atol=atol)
        except RuntimeError as exc:
            status, message = "simulation_failed", str(exc)
            e_inf = u_inf = math.nan
            break
        tv = t[:-1, None] + h[:, None] * fracs[None, :]
        e_inf = float(max(np.max(np.abs(ref(tv) - sim_pts[:, :, 0])), abs(ref(t[-1]) - sim_grid[-1, 0])))
        u_inf = float(np.max(np.abs(last.u)))
        # the nonlinear error at the LP's own constraint points (grid and check points)
        e_pts = float(max(np.max(np.abs(ref(t) - sim_grid[:, 0])),
                          np.max(np.abs(ref(tc) - sim_pts[:, i_theta, 0])) if n_check else 0.0))
        history.append({"e_lp": e_lp, "u_peak": last.u_peak, "e_inf": e_inf, "e_lp_points": e_pts})
        if e_inf <= e_max * (1.0 + tol):
            status = "optimal"
            message = (f"nonlinear check: max|e| = {e_inf:.6g} <= e_max (1 + {tol:g}) after {k + 1} LP(s); "
                       f"LP bound {e_lp:.6g}")
            break
        if e_pts <= e_lp * (1.0 + tol / 2):
            # the linear model held at the LP's points: the excess is between them; tighten
            e_lp *= e_max / e_inf
        u_prev = last.u
        message = (f"nonlinear check not met after {k + 1} LP(s): max|e| = {e_inf:.6g} > e_max (1 + {tol:g}) "
                   f"= {e_max * (1 + tol):.6g}")
    ok = status == "optimal"
    have_u = last is not None and last.success
    return FloorResult(status=status, success=ok, message=message, e_max=e_max,
                       u_peak=last.u_peak if have_u else math.nan, t=t,
                       u=last.u if have_u else np.zeros(0), e_inf=e_inf, u_inf=u_inf, e_lp=e_lp,
                       iterations=len(history) if have_u else len(history) + 1, lp_iterations=lp_iters,
                       solve_s=solve_s, wall_s=time.perf_counter() - wall0, history=tuple(history),
                       params=p, reference=(a, w), t_final=t_final)


# ---------------------------------------------------------------------------
# Curve and power-law fit
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class FloorCurve:
    """The floor at several ``e_max`` and a power-law fit ``u_peak ~ c e_max^p``.

    Attributes
    ----------
    points : tuple of FloorResult
    exponent : float
        ``p`` of the log-log least-squares fit over the successful points
        (``nan`` with fewer than two).
    coefficient : float
        ``c``.
    fit_rms : float
        RMS of the log10 residuals of the fit.
    wall_s : float
    """

    __repr__ = compact_repr

    points: tuple
    exponent: float
    coefficient: float
    fit_rms: float
    wall_s: float

    @property
    def e_values(self) -> np.ndarray:
        """The requested ``e_max``."""
        return np.array([r.e_max for r in self.points])

    @property
    def u_values(self) -> np.ndarray:
        """The LP optima ``u_peak`` (``nan`` where failed)."""
        return np.array([r.u_peak for r in self.points])

    def plot(self, rows: Sequence[Any] = (), ax: Any = None) -> Any:
        """The floor on the effort-accuracy chart, with designs ``rows`` (:func:`qftopt.plotting.plot_effort_accuracy`).

        Examples
        --------
        >>> p = curve.plot([{"name": "QFT (F3)", "e_inf": 0.323, "u_inf": 1e4, "kind": "paper"}])  # doctest: +SKIP
        """
        from qftopt.plotting import plot_effort_accuracy

        return plot_effort_accuracy(self, rows, ax=ax)

    def to_dict(self, signals: bool = False) -> dict[str, Any]:
        """Plain-data summary.

        Examples
        --------
        >>> c = torque_floor_curve([0.3, 0.5], t_final=0.3, n_intervals=15, growth=1.2,
        ...                        n_check=4)
        >>> sorted(c.to_dict())
        ['coefficient', 'exponent', 'fit_rms', 'points', 'wall_s']
        """
        return {"points": [r.to_dict(signals=signals) for r in self.points], "exponent": self.exponent,
                "coefficient": self.coefficient, "fit_rms": self.fit_rms, "wall_s": self.wall_s}

    def to_markdown(self) -> str:
        """A markdown table (e_max, u_peak, achieved e_inf, status, time) and the fit.

        Examples
        --------
        >>> c = torque_floor_curve([0.3, 0.5], t_final=0.3, n_intervals=15, growth=1.2,
        ...                        n_check=4)
        >>> c.to_markdown().splitlines()[0]
        '| e_max (rad) | u_peak (N m) | nonlinear e_inf (rad) | e_inf / e_max - 1 | LPs | status | time (s) |'
        """
        lines = ["| e_max (rad) | u_peak (N m) | nonlinear e_inf (rad) | e_inf / e_max - 1 | LPs | status | time (s) |",
                 "|---:|---:|---:|---:|---:|---|---:|"]
        for r in self.points:
            rel = r.e_inf / r.e_max - 1.0 if math.isfinite(r.e_inf) else math.nan
            lines.append(f"| {r.e_max:g} | {r.u_peak:.4g} | {r.e_inf:.6g} | {rel:+.1e} | {r.iterations} | "
                         f"{r.status} | {r.wall_s:.2f} |")
        lines += ["", f"Power-law fit (log-log least squares over the successful points): "
                      f"u_peak = {self.coefficient:.4g} e_max^{self.exponent:.3f} "
                      f"(rms log10 residual {self.fit_rms:.3g})."]
        return "\n".join(lines)


def torque_floor_curve(e_values: Sequence[float], **kwargs: Any) -> FloorCurve:
    """:func:`torque_floor` at several ``e_max`` and the exponent of ``u_peak ~ e_max^p``.

    Parameters
    ----------
    e_values : sequence of float
        The bounds (rad), each finite and ``> 0``.
    **kwargs
        Passed to :func:`torque_floor`.

    Returns
    -------
    FloorCurve

    Raises
    ------
    InputError
        An empty ``e_values`` or a bad value.

    Examples
    --------
    >>> c = torque_floor_curve([0.3, 0.5], t_final=0.3, n_intervals=15, growth=1.2,
    ...                        n_check=4)
    >>> bool(c.u_values[0] > c.u_values[1]), bool(-4.0 < c.exponent < -2.0)
    (True, True)
    """
    wall0 = time.perf_counter()
    try:
        values = [float(e) for e in e_values]
    except (TypeError, ValueError):
        raise InputError(f"e_values must be a sequence of numbers, got {e_values!r}") from None
    if not values:
        raise InputError("e_values must not be empty")
    for e in values:
        _positive("e_values entry", e)
    return curve_of(tuple(torque_floor(e, **kwargs) for e in values), time.perf_counter() - wall0)


def curve_of(points: Sequence["FloorResult"], wall_s: float) -> "FloorCurve":
    """The :class:`FloorCurve` of floor points computed elsewhere (e.g. one per worker process):
    the same curve as :func:`torque_floor_curve` of their accuracies, in the same order.

    Examples
    --------
    >>> pts = [torque_floor(e, t_final=0.3, n_intervals=15, growth=1.2, n_check=4) for e in (0.3, 0.5)]
    >>> c = curve_of(pts, 0.0)
    >>> ref = torque_floor_curve([0.3, 0.5], t_final=0.3, n_intervals=15, growth=1.2, n_check=4)
    >>> bool(np.array_equal(c.u_values, ref.u_values)), c.exponent == ref.exponent
    (True, True)
    """
    points = tuple(points)
    ok = [r for r in points if r.success and math.isfinite(r.u_peak) and r.u_peak > 0]
    expo = coef = rms = math.nan
    if len({r.e_max for r in ok}) >= 2:
        x = np.log10([r.e_max for r in ok])
        y = np.log10([r.u_peak for r in ok])
        slope, icpt = np.polyfit(x, y, 1)
        expo, coef = float(slope), float(10**icpt)
        rms = float(np.sqrt(np.mean((y - (slope * x + icpt)) ** 2)))
    return FloorCurve(points=points, exponent=expo, coefficient=coef, fit_rms=rms, wall_s=float(wall_s))
