"""The convex programmes of prefilter synthesis (cvxpy + Clarabel; ``cvxpy`` is imported here only).

* :class:`MagnitudeLP`: the spectral coefficients ``r`` of ``|N|^2`` for fixed
  poles: per tolerance row ``lo_j + t (c_j - lo_j) <= A_j r <= hi_j - t (hi_j - c_j)``
  (``c_j`` the centre of the allowed interval, ``t`` in ``[0, 1]`` the fraction
  of the room used as margin, ``t = 1`` puts ``|F|`` at the centre), ``A_pos r >= 0``
  on a wide grid (so that ``R`` can be factored), and either ``maximize t`` or,
  with ``t`` fixed, a linear cost (high-frequency gain, peak effort).
* :func:`reference_lp`: the numerator coefficients of ``F`` for fixed poles, the
  time-domain responses of a linear closed loop to a reference being linear in
  them: ``minimize max_t |u(t)|`` subject to ``|r(t) - y(t)| <= e_max``.
* :func:`envelope_lp`: the same coefficients putting a family of step
  responses inside a tolerance envelope with the most room.

Rows are scaled to O(1) before the solve; a solve that Clarabel does not
report as optimal is returned as a failure (never used by accident).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MagnitudeLP", "LPOutcome", "reference_lp", "envelope_lp"]


@dataclass(frozen=True)
class LPOutcome:
    """One convex solve: the solution (``None`` unless optimal), the objective and the status."""

    x: np.ndarray | None
    t: float
    value: float
    status: str

    @property
    def ok(self) -> bool:
        return self.x is not None


def _solve(prob) -> str:
    import cvxpy as cp

    import warnings

    try:
        with warnings.catch_warnings():      # "Solution may be inaccurate": the status says it, and
            warnings.simplefilter("ignore", UserWarning)      # every prefilter is verified independently
            prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:     # pragma: no cover - reported as a failed solve
        return f"solver_error: {exc}"
    return str(prob.status)


class MagnitudeLP:
    """``|F|^2 = A r`` between the tolerance rows, for one pole set (see the module docstring).

    Parameters
    ----------
    A : ndarray (n_rows, m + 1)
        Spectral basis at the tolerance frequencies.
    lo, hi : ndarray (n_rows,)
        Allowed interval of ``|F|^2`` at each row (``lo <= hi``).
    A_pos : ndarray (n_pos, m + 1)
        Spectral basis on the positivity grid.
    cost : ndarray (m + 1,), optional
        Linear cost ``cost @ r`` (with ``t`` fixed).
    effort : ndarray (n_eff, m + 1), optional
        Rows ``E_j r`` whose maximum is minimized (with ``t`` fixed).

    Examples
    --------
    >>> A = np.array([[1.0, 0.0], [0.5, 0.5]])         # D = s + 1 at omega = 0, 1
    >>> lp = MagnitudeLP(A, np.array([1.0, 0.4]), np.array([1.0, 0.6]), A)
    >>> out = lp.maximize_margin()
    >>> out.ok, round(out.t, 6), np.round(out.x, 4).tolist()     # |F(j1)|^2 = (1 + r1)/2 = sqrt(0.4 * 0.6)
    (True, 1.0, [1.0, -0.0202])
    """

    def __init__(self, A: np.ndarray, lo: np.ndarray, hi: np.ndarray, A_pos: np.ndarray):
        self.A, self.lo, self.hi, self.A_pos = (np.asarray(v, float) for v in (A, lo, hi, A_pos))
        self.center = np.sqrt(self.lo * self.hi)
        # scale rows by the centre value and columns by their largest entry
        self.col = np.maximum(np.max(np.abs(np.vstack([self.A / self.center[:, None], self.A_pos])), axis=0), 1e-300)
        self.As = self.A / self.center[:, None] / self.col[None, :]
        ps = np.maximum(np.max(np.abs(self.A_pos), axis=1), 1e-300)
        self.Ps = self.A_pos / ps[:, None] / self.col[None, :]
        self.los, self.his = self.lo / self.center, self.hi / self.center

    def _base(self, t):
        import cvxpy as cp

        z = cp.Variable(self.A.shape[1])
        y = self.As @ z
        cons = [y >= self.los + t * (1.0 - self.los), y <= self.his - t * (self.his - 1.0), self.Ps @ z >= 0]
        return z, cons

    def maximize_margin(self, t_min: float = 0.0) -> LPOutcome:
        """Largest fraction ``t`` of the room that every row can keep as margin (``t_min < 0``:
        elastic, the rows may be violated by ``|t|`` times their half-width: the least-violating
        point when no ``F`` with these poles meets them)."""
        import cvxpy as cp

        t = cp.Variable()
        z, cons = self._base(t)
        prob = cp.Problem(cp.Maximize(t), cons + [t >= t_min, t <= 1])
        st = _solve(prob)
        if st != "optimal" or z.value is None:
            return LPOutcome(None, float("nan"), float("nan"), st)
        return LPOutcome(np.asarray(z.value) / self.col, float(t.value), float(t.value), st)

    def minimize(self, t: float, cost: np.ndarray | None = None, effort: np.ndarray | None = None) -> LPOutcome:
        """Least ``cost @ r`` or least ``max(effort @ r)`` with margin fraction ``t``."""
        import cvxpy as cp

        z, cons = self._base(float(t))
        if effort is not None:
            E = np.asarray(effort, float) / self.col[None, :]
            es = np.maximum(np.max(np.abs(E), axis=1), 1e-300)
            tau = cp.Variable()
            cons.append((E / es.max()) @ z <= tau)
            prob = cp.Problem(cp.Minimize(tau), cons)
        else:
            c = np.asarray(cost, float) / self.col
            prob = cp.Problem(cp.Minimize((c / max(np.max(np.abs(c)), 1e-300)) @ z), cons)
        st = _solve(prob)
        if st != "optimal" or z.value is None:
            return LPOutcome(None, float(t), float("nan"), st)
        r = np.asarray(z.value) / self.col
        value = float(np.max(np.asarray(effort, float) @ r)) if effort is not None else float(np.asarray(cost) @ r)
        return LPOutcome(r, float(t), value, st)


def _whitening(*blocks: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    """``V`` with orthonormal scaled columns: ``x = V z`` (near-dependent basis directions dropped).

    The basis responses of a fixed-pole prefilter are nearly collinear
    (condition numbers 1e3-1e12); solving for ``z`` keeps the programme well scaled.
    """
    rows = [b.reshape(-1, b.shape[-1]) / max(float(np.max(np.abs(b))), 1e-300) for b in blocks]
    _, s, vt = np.linalg.svd(np.vstack(rows), full_matrices=False)
    keep = s > s[0] * rcond
    return vt[keep].T / s[keep]


def _epigraph_lp(G: np.ndarray, h: np.ndarray, s: np.ndarray, equality: tuple | None = None, *,
                 first: int = 4000, tol: float = 1e-7, max_rounds: int = 40) -> tuple:
    """``min t`` s.t. ``G z - s t <= h`` (many rows, few columns) by constraint generation.

    Each round solves the LP (Clarabel) on the active rows, evaluates every row
    with numpy and adds the most violated ones; it stops when no row is
    violated by more than ``tol (1 + |h|)``: the optimum of the full programme.
    Returns ``(z, t, status)``.
    """
    import cvxpy as cp

    N, n = G.shape
    active = np.unique(np.concatenate([np.linspace(0, N - 1, min(N, first)).astype(int),
                                       np.argsort(h)[: max(1, first // 4)]]))
    for _ in range(max_rounds):
        z, t = cp.Variable(n), cp.Variable()
        cons = [G[active] @ z - s[active] * t <= h[active]]
        if equality is not None:
            cons.append(equality[0] @ z == equality[1])
        st = _solve(cp.Problem(cp.Minimize(t), cons))
        if st != "optimal" or z.value is None:
            return None, float("nan"), st
        zv, tv = np.asarray(z.value), float(t.value)
        res = G @ zv - s * tv - h
        viol = np.flatnonzero(res > tol * (1.0 + np.abs(h)))
        if viol.size == 0:
            return zv, tv, "optimal"
        new = viol[np.argsort(-res[viol])[: max(500, first // 4)]]
        active = np.union1d(active, new)
    return None, float("nan"), "constraint generation did not converge"


def reference_lp(Y: np.ndarray, U: np.ndarray, r: np.ndarray, e_max: float | None = None, *,
                 offsets: tuple[np.ndarray, np.ndarray] | None = None,
                 equality: tuple[np.ndarray, float] | None = None, u_weight: np.ndarray | None = None,
                 error_rows: np.ndarray | None = None, settle_rows: np.ndarray | None = None,
                 peak_slack: float = 1e-6) -> LPOutcome:
    """Least peak input (or least peak error) of a linear loop driven through ``F = sum n_i B_i``.

    Parameters
    ----------
    Y, U : ndarray (n_cases, n_t, n_basis)
        Output and input responses to the reference through each basis
        prefilter ``B_i`` (cases: plants).
    r : ndarray (n_t,)
        The reference on the same time grid.
    e_max : float, optional
        ``|r - y| <= e_max`` on the grid (every case), minimizing the peak
        ``|u|``; ``None``: minimize the peak error instead (no input bound).
    offsets : (dy, du), optional
        Arrays (n_cases, n_t) added to the linear responses (``y = Y n + dy``):
        the part of a nonlinear response the linear model misses.
    equality : (a, b), optional
        ``a @ n = b`` (e.g. the DC gain).
    u_weight : ndarray (n_cases,), optional
        Scale of each case's input in the peak (default 1).
    error_rows : ndarray of bool (n_t,), optional
        Times at which the error bound applies (default all).
    settle_rows : ndarray of bool (n_t,), optional
        A second stage (with ``e_max``): among the prefilters whose peak input
        is within ``peak_slack`` of the optimum, the one with the least peak
        error at these times (the peak alone leaves the error after the
        transient free to use the whole bound).
    peak_slack : float
        Relative slack on the optimal peak in the second stage.

    Returns
    -------
    LPOutcome
        ``x`` the numerator coefficients, ``value`` the peak.

    Examples
    --------
    >>> t = np.linspace(0, 1, 11); r = t.copy()
    >>> Y = np.stack([t, t ** 2], axis=1)[None]; U = Y.copy()          # two basis responses
    >>> out = reference_lp(Y, U, r, 0.0)
    >>> out.ok, np.round(out.x, 6).tolist() == [1.0, 0.0]
    (True, True)
    """
    if not (np.all(np.isfinite(Y)) and np.all(np.isfinite(U)) and np.all(np.isfinite(r))):
        return LPOutcome(None, float("nan"), float("nan"), "non-finite responses (an unstable or overflowing loop)")
    V = _whitening(Y, U)
    Yz, Uz = Y @ V, U @ V
    dy, du = (np.zeros(Y.shape[:2]), np.zeros(U.shape[:2])) if offsets is None else offsets
    w = np.ones(U.shape[0]) if u_weight is None else np.asarray(u_weight, float)
    scale = max(float(np.max(np.abs(U))), 1e-300)
    rows = np.ones(r.shape, bool) if error_rows is None else np.asarray(error_rows, bool)
    nb = Yz.shape[-1]
    # every case stacked into one matrix, solved by constraint generation (few columns, many rows)
    Ye = Yz[:, rows].reshape(-1, nb)
    ye = (r[None, rows] - dy[:, rows]).reshape(-1)
    eq = None if equality is None else (equality[0] @ V, equality[1])
    if e_max is None:
        G = np.vstack([-Ye, Ye])
        h = np.concatenate([-ye, ye])
        sv = np.ones(h.size)
    else:
        Us = (Uz * (w[:, None, None] / scale)).reshape(-1, nb)
        us = (du * (w[:, None] / scale)).reshape(-1)
        G = np.vstack([Ye, -Ye, Us, -Us])
        h = np.concatenate([e_max + ye, e_max - ye, -us, us])
        sv = np.concatenate([np.zeros(2 * ye.size), np.ones(2 * us.size)])
    zv, tv, st = _epigraph_lp(G, h, sv, eq)
    if zv is None:
        return LPOutcome(None, float("nan"), float("nan"), st)
    if e_max is not None and settle_rows is not None and np.any(settle_rows):
        cap = tv * (1.0 + peak_slack) + 1e-12
        late = np.asarray(settle_rows, bool)
        Yl = Yz[:, late].reshape(-1, nb)
        yl = (r[None, late] - dy[:, late]).reshape(-1)
        G2 = np.vstack([G, -Yl, Yl])
        h2 = np.concatenate([np.where(sv > 0, h + cap, h), -yl, yl])
        s2 = np.concatenate([np.zeros(h.size), np.ones(2 * yl.size)])
        z2, _, _ = _epigraph_lp(G2, h2, s2, eq)
        if z2 is not None:
            zv = z2
    xv = V @ zv
    if e_max is not None:
        value = float(np.max(np.abs(U @ xv + du)))
    else:
        value = float(np.max(np.abs(r[None] - dy - Y @ xv)))
    return LPOutcome(xv, float("nan"), value, st)


def envelope_lp(Y: np.ndarray, lower: np.ndarray, upper: np.ndarray, *, offsets: np.ndarray | None = None,
                width_floor: float = 1e-3) -> LPOutcome:
    """Put every response ``Y[k] n + offsets[k]`` inside ``[lower, upper]`` with the most room.

    ``minimize v`` subject to ``lower - v w <= Y[k] n + dy[k] <= upper + v w``
    on every case and time, ``w = max(upper - lower, width_floor)``: ``v < 0``
    is a response inside the envelope with ``|v|`` of its width to spare
    (where the envelope is narrower than ``width_floor``, ``|v| width_floor``),
    ``v > 0`` the least relative violation.

    Parameters
    ----------
    Y : ndarray (n_cases, n_t, n_basis)
        Responses through each basis prefilter.
    lower, upper : ndarray (n_t,)
        The envelope (``lower <= upper``).
    offsets : ndarray (n_cases, n_t), optional
        Added to the linear responses (nonlinear corrections).
    width_floor : float
        Least width used to normalize the room.

    Returns
    -------
    LPOutcome
        ``x`` the coefficients, ``t`` the optimal ``v``, ``value`` the largest
        absolute excursion outside the envelope (0 if inside).

    Examples
    --------
    >>> t = np.linspace(0.25, 1.0, 4)
    >>> Y = t[None, :, None] * np.array([1.0, 1.2])[:, None, None]        # two cases, one basis element
    >>> out = envelope_lp(Y, 0.9 * t, 1.3 * t)          # n = 1: 0.1 t of room on both sides
    >>> out.ok, round(float(out.x[0]), 6), round(out.t, 6)
    (True, 1.0, -0.25)
    """
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    if np.any(lo > hi):
        raise ValueError("envelope_lp needs lower <= upper")
    dy = np.zeros(Y.shape[:2]) if offsets is None else np.asarray(offsets, float)
    if not (np.all(np.isfinite(Y)) and np.all(np.isfinite(dy))):
        return LPOutcome(None, float("nan"), float("nan"), "non-finite responses (an unstable or overflowing loop)")
    w = np.maximum(hi - lo, width_floor)
    V = _whitening(Y)
    Yz = Y @ V
    iw = np.tile(1.0 / w, Y.shape[0])
    A = Yz.reshape(-1, Yz.shape[-1]) * iw[:, None]          # every case stacked
    d = dy.reshape(-1) * iw
    G = np.vstack([A, -A])
    h = np.concatenate([np.tile(hi, Y.shape[0]) * iw - d, d - np.tile(lo, Y.shape[0]) * iw])
    zv, v, st = _epigraph_lp(G, h, np.ones(h.size))
    if zv is None:
        return LPOutcome(None, float("nan"), float("nan"), st)
    xv = V @ zv
    y = Y @ xv + dy
    excess = float(np.max(np.maximum(np.maximum(y - hi, lo - y), 0.0)))
    return LPOutcome(xv, float(v), excess, st)
