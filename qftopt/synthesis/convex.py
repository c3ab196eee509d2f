"""The convex backend: fixed controller poles, free numerator, sequential convex programming
(cvxpy + Clarabel). The only module that imports cvxpy.

With the poles of ``G = N / D`` fixed, ``G(j w)`` is linear in the numerator
coefficients, and so is every loop value ``L_k(j w) = P_k(j w) G(j w)`` of the
constraint pool and the high-frequency gain ``k_hf`` (the leading numerator
coefficient, ``D`` is monic). Every closed-loop spec ``|N_k / (1 + L_k)| <= W``
(``N`` = 1, ``P``, ``L`` or ``G``, each linear in the variables or constant) is
written as

    |N_k| <= beta W Re(conj(u0) (1 + L_k)),   u0 = (1 + L0) / |1 + L0|,

the tangent half-plane of the disk exterior ``|1 + L| >= |N| / (beta W)`` at the
current iterate ``L0`` (``beta`` = the backoff). Since ``Re(conj(u0) z) <= |z|``
the programme is an *inner* approximation that is exact at ``L0``
(convex-concave procedure): a point that meets it meets the spec. Where the
set is convex (``|L| <= W |1 + L|`` with ``beta W < 1`` is a disk) the exact
second-order cone is used. Tracking (the spread of ``20 log10 |T_k|`` over the
plants) is linearized around ``L0``; it is the only inexact row. Each step is an
SOCP (an LP when only ``N = 1`` or ``P`` rows are active) solved by Clarabel,
inside a trust region ``|G(j w) - G0(j w)| <= rho |G0(j w)|`` at every pool
frequency (a relative bound on how far every Nyquist point moves).

A step is accepted only when (1) every closed loop of a template plant with a
rational model is stable (eigenvalues of a state-space realization,
:func:`qftopt.verify.stability.closed_loop_poles`: frequency-domain rows do not
see a Nyquist curve that jumps across -1 between two iterates), (2) the
numerator is minimum phase (the controller stays a
:class:`~qftopt.controllers.ControllerStructure`), and (3) the true pool rows
hold (phase 2: every row with its backoff; phase 1: the worst violation fell).
Otherwise the trust region shrinks; a row outside the active set that the
step violated joins it first (cutting planes). Phase 1 minimizes the largest
violation ``s`` from a stable start; phase 2 minimizes ``k_hf``. Once an iterate
is feasible every later iterate is: feasibility and stability are preserved by
the acceptance test, not hoped for.

Moving poles (``ConvexOptions.move_poles``, the default in :func:`convex_multistart`):
the poles' log magnitudes and their pairs' log dampings are variables of every
step too, to first order (``dG/dtheta = -G dD/dtheta / D``); those rows are then
a model, not an inner approximation, and are tightened by :data:`MODEL_DB`; the
acceptance test measures the true rows as always, a step that misses them by a
little is restored by one fixed-pole programme at the new poles, and a
converged run is polished with its poles fixed (exact rows again). Pole
placements (:func:`convex_multistart`): the shared pre-solve's, the IPOPT
backend's deterministic starts of every real/complex split and placements
above the band, one SCP each, until two runs agree on the best ``k_hf``; a
pattern search over the poles (:func:`pole_search`) when no run is feasible.
:mod:`qftopt.synthesis.limit` uses the fixed-pole programme at high order. See
``docs/convex.md``.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

import cvxpy as cp

from ..controllers import ControllerStructure
from ..exceptions import InputError
from ..problem import DB, DesignProblem, is_bilinear, pool_bilinear, tracking_backoff, tracking_scale
from ..specs import Spec, Tracking
from .candidates import Candidate
from .context import RunContext
from .ipopt import SolveOutcome

__all__ = ["ConvexOptions", "FixedPoleBasis", "ScpOutcome", "scp", "convex_multistart", "convex_resolve",
           "to_structure"]


@dataclass(frozen=True)
class ConvexOptions:
    """Options of the convex backend (``options={"convex": {...}}`` of :func:`qftopt.synthesize`)."""

    max_iter: int = 60              #: SCP steps (accepted or not) per run
    rho0: float = 0.3               #: initial trust region (relative change of G at every pool frequency)
    rho_max: float = 0.8
    rho_min: float = 1e-4           #: stop when the trust region is smaller
    phase1_rho_min: float = 1e-2    #: phase 1 stops (stalled) when the trust region is smaller
    tol: float = 1e-5               #: stop when an accepted step lowers k_hf by less than this (relative)
    active_db: float = -20.0        #: closed-loop rows with a margin above this (dB) are in the programme
    placements: int = 8             #: pole placements tried (best deterministic starts)
    pole_search: bool = True        #: pattern search over the poles of the best design
    move_poles: bool = True         #: the poles are variables of every step (first order) within the root range
    enough: int = 2                 #: stop trying placements once this many runs agree on the best k_hf (0: try all)
    gain_scan: bool = True          #: start from the best of zero placements x GAIN_SCAN (see _gain_scan)
    presolved: int = 3              #: placements from the shared pre-solve (SLSQP) per structure variant
    pole_factors: tuple = (2.0, 1.25)  #: step factors of the coordinate search
    merit_tol: float = 1e-6         #: phase-2 acceptance tolerance of a row (normalized units)
    #: every pole stays real (the pole pairs' damping at least 1); set by the backend from a structure with
    #: ``complex_pairs=False``: a backend never changes the structure asked for
    real_poles: bool = False

    @classmethod
    def from_mapping(cls, opts: Any) -> "ConvexOptions":
        opts = dict(opts or {})
        known = set(cls.__dataclass_fields__)
        unknown = set(opts) - known
        if unknown:
            raise InputError(f"unknown convex option(s) {sorted(unknown)}; known: {sorted(known)}")
        if "pole_factors" in opts:
            opts["pole_factors"] = tuple(float(v) for v in opts["pole_factors"])
        return cls(**opts)


# ----------------------------------------------------------------------------- basis
class FixedPoleBasis:
    """``G(s) = sum_i c_i q_i(s) / D(s)`` with ``D`` fixed and monic and ``q_i`` monic of degree ``i``
    (``i = 0..n_zeros``): products of the first factors of ``D`` (integrators, then real roots and pairs
    by increasing magnitude), a well-conditioned basis; ``k_hf = c_{n_zeros}``. The variables are
    ``y_i = c_i * scale_i`` with ``scale_i`` the peak of ``|q_i / D|`` over the pool.

    Examples
    --------
    >>> b = FixedPoleBasis([-1.0, -10.0], 1)
    >>> b.den.tolist(), [q.tolist() for q in b.q]
    ([1.0, 11.0, 10.0], [[1.0], [1.0, 1.0]])
    """

    def __init__(self, poles: Sequence[complex], n_zeros: int, omega: Any = None, dt: float | None = None):
        #: a discrete controller (``dt = T``): the poles and ``q_i`` are in w', evaluated at ``j warp(omega, T)``
        self.dt = None if dt is None else float(dt)
        poles = np.asarray(poles, dtype=complex)
        if n_zeros > poles.size:
            raise InputError(f"{n_zeros} zeros over {poles.size} poles: improper")
        tol = 1e-9 * max(1.0, float(np.max(np.abs(poles)))) if poles.size else 0.0
        integ = [p for p in poles if abs(p) <= tol]
        rest = sorted((p for p in poles if abs(p) > tol and p.imag >= -tol), key=abs)
        factors = [np.array([1.0, 0.0])] * len(integ)
        for p in rest:
            if abs(p.imag) <= tol:
                factors.append(np.array([1.0, -p.real]))
            else:
                factors.append(np.array([1.0, -2 * p.real, abs(p) ** 2]))
        den = np.array([1.0])
        for f in factors:
            den = np.polymul(den, f)
        if den.size - 1 != poles.size:
            raise InputError("fixed poles: complex poles must come in conjugate pairs")
        q = _monic_by_degree(factors, n_zeros)
        self.poles, self.n_zeros, self.den, self.q = poles, int(n_zeros), den, q
        self.integrators = len(integ)
        self.scale = np.ones(len(q))
        if omega is not None:
            self.scale = 1.0 / np.max(np.abs(self.raw_response(omega)), axis=0)

    def raw_response(self, omega: Any) -> np.ndarray:
        """``q_i(j w) / D(j w)``, shape (n_w, n_zeros + 1) (discrete: at ``j warp(omega, T)``, the value
        at ``z = exp(j omega T)``)."""
        from .discrete import to_plane

        s = 1j * to_plane(omega, self.dt)
        d = np.polyval(self.den, s)
        return np.stack([np.polyval(qi, s) / d for qi in self.q], axis=1)

    def response(self, omega: Any) -> np.ndarray:
        """Basis of the scaled variables: ``G(j w) = response(w) @ y``."""
        return self.raw_response(omega) * self.scale[None, :]

    def numerator(self, y: np.ndarray) -> np.ndarray:
        """Numerator coefficients (highest power first) of ``y``."""
        c = np.asarray(y, float) * self.scale
        num = np.zeros(self.n_zeros + 1)
        for ci, qi in zip(c, self.q):
            num[num.size - qi.size:] += ci * qi
        return num

    def hf_gain(self, y: np.ndarray) -> float:
        return float(y[-1] * self.scale[-1])

    def coefficients_of(self, num: np.ndarray) -> np.ndarray:
        """``y`` of a numerator (highest power first, degree <= n_zeros): a triangular solve."""
        num = np.trim_zeros(np.asarray(num, float), "f")
        if num.size - 1 > self.n_zeros:
            raise InputError(f"numerator of degree {num.size - 1} in a basis of degree {self.n_zeros}")
        n = self.n_zeros + 1
        Q = np.zeros((n, n))
        for i, qi in enumerate(self.q):
            Q[n - qi.size:, i] = qi
        full = np.r_[np.zeros(n - num.size), num]
        return np.linalg.solve(Q, full) / self.scale


def _monic_by_degree(factors: list, n_zeros: int) -> list:
    """Monic polynomials of degree 0..n_zeros, each a product of leading factors (a pair factor is
    entered as ``(s + w)`` first, then the pair)."""
    q = [np.array([1.0])]
    base = np.array([1.0])
    for f in factors:
        if len(q) > n_zeros:
            break
        if f.size == 3:
            q.append(np.polymul(base, [1.0, math.sqrt(f[2])]))
            if len(q) > n_zeros:
                break
        base = np.polymul(base, f)
        q.append(base)
    return q[: n_zeros + 1]


# ----------------------------------------------------------------------------- data
@dataclass(eq=False)
class _Pool:
    """Pool data of a problem for one basis: the plants' responses and ``Phi`` (G = Phi y)."""

    prob: DesignProblem
    basis: FixedPoleBasis
    P: np.ndarray = field(init=False)
    Phi: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        pool = self.prob.pool
        self.P = np.exp(pool.log_mag + 1j * pool.phase)
        self.Phi = self.basis.response(pool.omega)


def _rows(data: _Pool, y: np.ndarray, backoff_db: float) -> list[dict]:
    """Per spec: true margins (dB, NaN where it does not apply) and the normalized violation
    (``<= 0``: met with the backoff); tracking also gives ``t = 20 log10 |T|``."""
    prob = data.prob
    pool = prob.pool
    G = data.Phi @ y
    L = data.P * G[:, None]
    d = 1.0 + L
    out = []
    with np.errstate(all="ignore"):
        for i, (spec, m, wl, dl) in enumerate(zip(prob.specs, pool.applies, pool.weight_log, pool.delta_db)):
            if isinstance(spec, Tracking):
                t = DB * np.log(np.abs(L / d))
                t = np.where(m[:, None], t, np.nan)
                spread = np.full(pool.n_omega, np.nan)
                spread[m] = np.nanmax(t[m], axis=1) - np.nanmin(t[m], axis=1)
                M = np.where(m, spread - dl, np.nan)
                viol = (spread - dl + tracking_backoff(backoff_db, dl)) * tracking_scale(dl)
                out.append({"margin": np.repeat(M[:, None], pool.n_plants, axis=1), "t": t,
                            "viol": np.where(m, viol, np.nan)})
                continue
            den = d
            if is_bilinear(spec):       # |alpha + beta L| (exact) or |alpha| + |beta| |L| (worst phase)
                br = pool_bilinear(pool, i)
                N = (br.A + br.B * np.abs(L)) if br.worst_phase else (br.alpha + br.beta * L)
                if br.delta is not None:        # a general denominator 1 + delta L
                    den = 1.0 + br.delta * L
            else:
                N = {"1": np.ones_like(L), "P": data.P, "L": L, "G": np.broadcast_to(G[:, None], L.shape)}[spec.numerator]
            W = np.exp(wl if np.ndim(wl) == 2 else wl[:, None])
            M = DB * (np.log(np.abs(N)) - np.log(np.abs(den)) - np.log(W))
            M = np.where(m[:, None], M, np.nan)
            viol = np.abs(N) / (W * 10 ** (-backoff_db / 20) * np.abs(den)) - 1.0
            out.append({"margin": M, "viol": np.where(m[:, None], viol, np.nan)})
    return out


#: Tracking rows in the programme: at frequencies whose spread is at least this fraction of the
#: allowed one, the plants within this fraction of the allowed spread of the top or the bottom
#: (the spread is set by the extreme plants; a step that makes another plant extreme and violates
#: the row brings that plant in, like any cutting plane).
TRACKING_ACTIVE = 0.25
#: At most this many plants per frequency and spec enter the programme (the closest to active; for
#: tracking, half at the top and half at the bottom). At low frequency every plant of Example 2 has
#: ``|T| = 1`` and the same margin: 100 nearly parallel rows per frequency that never bind made each
#: SOCP cost ~0.5 s. Rows left out are checked after every step and join when violated.
ROWS_PER_FREQUENCY = 10


def _top(score: np.ndarray, k: int) -> np.ndarray:
    """Mask of the ``k`` largest finite entries of every row of ``score``."""
    score = np.where(np.isfinite(score), score, -np.inf)
    if score.shape[1] <= k:
        return np.isfinite(score)
    idx = np.argpartition(-score, k - 1, axis=1)[:, :k]
    mask = np.zeros(score.shape, bool)
    np.put_along_axis(mask, idx, True, axis=1)
    return mask & np.isfinite(score)


def _active(row: dict, delta_db: np.ndarray, active_db: float) -> np.ndarray:
    """The (frequency x plant) rows of one spec that the programme carries: closed-loop rows with a
    margin above ``active_db``; tracking rows of the plants near the extremes (:data:`TRACKING_ACTIVE`);
    at most :data:`ROWS_PER_FREQUENCY` per frequency."""
    k = ROWS_PER_FREQUENCY
    if "t" not in row:
        M = row["margin"]
        return _top(np.where(M > active_db, M, np.nan), k)
    t = row["t"]
    with np.errstate(all="ignore"):
        hi, lo = np.nanmax(t, axis=1, initial=-np.inf), np.nanmin(t, axis=1, initial=np.inf)
        w = TRACKING_ACTIVE * np.asarray(delta_db, float)
        freq = np.isfinite(hi) & (hi - lo >= w)
        top = _top(np.where(t >= (hi - w)[:, None], t, np.nan), k // 2)
        bottom = _top(np.where(t <= (lo + w)[:, None], -t, np.nan), k // 2)
    return freq[:, None] & (top | bottom)


def _worst(rows: list[dict], key: str) -> float:
    vals = [np.nanmax(r[key]) for r in rows if np.any(np.isfinite(r[key]))]
    return float(max(vals)) if vals else -math.inf


# ----------------------------------------------------------------------------- checks
def _stability_rows(prob: DesignProblem) -> list | None:
    """(num, den, delay) of every template plant with a rational model (None: no models)."""
    from .discrete import plane_models

    models = plane_models(prob.templates)    # w' rows of sampled plants (with the w' controller)
    if models is None or not prob.stability:
        return None
    from ..verify.stability import plant_rows

    return plant_rows(models)


def closed_loop_max_real(rows: list, num: np.ndarray, den: np.ndarray) -> float:
    """Rightmost closed-loop pole over the plants ``rows`` with ``G = num / den``: eigenvalues of the
    connected state-space realizations (:func:`qftopt.verify.stability.closed_loop_poles`)."""
    import control

    from ..verify.stability import closed_loop_poles

    try:
        poles = closed_loop_poles(rows, control.tf(num, den))
    except InputError:
        return math.inf
    return float(max(np.max(p.real) if p.size else -math.inf for p in poles))


def _minimum_phase(num: np.ndarray, damping_min: float, zero_range: tuple = (0.0, math.inf)) -> bool:
    """Numerator zeros in the open left half plane with magnitudes in ``zero_range``, complex pairs
    damped at least ``damping_min`` (the controller stays a :class:`ControllerStructure` within the
    IPOPT backend's ``root_range``)."""
    num = np.trim_zeros(np.asarray(num, float), "f")
    if num.size == 0 or num[0] <= 0 or not np.all(np.isfinite(num)):
        return False
    if num.size == 1:
        return True
    z = np.roots(num)
    tol = 1e-6                    # a root parked on the range's edge (IPOPT's bound) is inside it
    if np.any(z.real >= 0) or np.any(np.abs(z) < zero_range[0] * (1 - tol)) or \
            np.any(np.abs(z) > zero_range[1] * (1 + tol)):
        return False
    cplx = z[np.abs(z.imag) > 1e-6 * np.abs(z)]
    return bool(np.all(-cplx.real / np.abs(cplx) >= damping_min - 1e-9)) if cplx.size else True


# ----------------------------------------------------------------------------- one step
def _pole_jacobian(factors: list[tuple], omega: np.ndarray, G0: np.ndarray,
                   dt: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Parameters ``theta`` of the movable poles (log magnitude of each real pole, log natural frequency
    and log damping of each pair) and ``dG/dtheta`` at fixed numerator, shape (n_w, n_theta) (discrete:
    the w' poles, at ``j warp(omega, T)``)."""
    from .discrete import to_plane

    s = 1j * to_plane(omega, dt)
    theta, cols = [], []
    for f in factors:
        if f[0] == "real":
            p = f[1]
            theta.append(math.log(p))
            cols.append(p / (s + p))
        elif f[0] == "pair":
            w, z = f[1], f[2]
            q = s * s + 2 * z * w * s + w * w
            theta += [math.log(w), math.log(z)]
            cols += [(2 * z * w * s + 2 * w * w) / q, 2 * z * w * s / q]
    if not cols:
        return np.zeros(0), np.zeros((s.size, 0), complex)
    return np.asarray(theta), -G0[:, None] * np.stack(cols, axis=1)


@dataclass(frozen=True)
class _Motion:
    """The pole parameters of one step: ``theta0``, ``dG/dtheta`` on the pool and their bounds."""

    factors: list
    theta0: np.ndarray
    J: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def of(cls, basis: FixedPoleBasis, omega: np.ndarray, G0: np.ndarray, pole_range: tuple,
           damping: tuple = None) -> "_Motion":
        damping = PAIR_DAMPING if damping is None else damping
        factors = _pole_factors(basis.poles)
        theta0, J = _pole_jacobian(factors, omega, G0, basis.dt)
        lo, hi = [], []
        for f in factors:
            if f[0] != "int":
                lo.append(math.log(pole_range[0]))
                hi.append(math.log(pole_range[1]))
            if f[0] == "pair":
                lo.append(math.log(damping[0]))
                hi.append(math.log(damping[1]))
        return cls(factors, theta0, J, np.asarray(lo), np.asarray(hi))

    def poles(self, theta: np.ndarray) -> np.ndarray:
        out, k = [], 0
        for f in self.factors:
            if f[0] == "int":
                out.append(f)
            elif f[0] == "real":
                out.append(("real", math.exp(theta[k])))
                k += 1
            else:
                out.append(("pair", math.exp(theta[k]), math.exp(theta[k + 1])))
                k += 2
        return _poles_of(out)


def _step(data: _Pool, y0: np.ndarray, rows0: list[dict], active: list, rho: float, phase1: bool,
          backoff_db: float, zero_max: float = math.inf,
          motion: _Motion | None = None, elastic: bool = False,
          guard_zeros: bool = False) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """One convex programme around ``y0`` (and the poles ``motion.theta0`` when they move): returns
    the new numerator variables, the new pole parameters (None when fixed) and the solver status.

    ``G`` is affine in the variables ``v = (y, theta)``: exactly in ``y``, to first order in
    ``theta``; with fixed poles every row is an inner approximation, with moving poles a first-order
    model that the acceptance test of :func:`scp` measures."""
    prob = data.prob
    pool = prob.pool
    nb = y0.size
    Phi, P = data.Phi, data.P
    G0 = Phi @ y0
    if motion is not None and motion.theta0.size:
        Ge = np.hstack([Phi, motion.J])
        v0 = np.r_[y0, motion.theta0]
        ge = -motion.J @ motion.theta0
    else:
        motion, Ge, v0, ge = None, Phi, y0, np.zeros(Phi.shape[0], complex)
    # the programme's variables are v / sv: every column of Ge then has the size of |G| (the pole
    # columns already have it; the numerator's are scaled by the start's largest variable)
    sv = np.ones(v0.size)
    sv[:nb] = max(float(np.max(np.abs(y0))), 1e-300)
    Ge, v0 = Ge * sv, v0 / sv
    v = cp.Variable(v0.size)
    y = v[:nb]
    s = cp.Variable() if phase1 else None
    cons = []
    # the rows a first-order model carries (tracking; every row when the poles move) are tightened by
    # up to MODEL_DB more than the acceptance test's backoff, so that a model error below it still
    # passes; never beyond the current point's own slack (the current point stays feasible)
    beta = 10 ** (-(backoff_db + (MODEL_DB if motion is not None else 0.0)) / 20)
    if elastic:     # phase 2 with every row softened by s >= 0 (penalized): the tightening can exclude v0
        s = cp.Variable(nonneg=True)
    slack = s if s is not None else 0.0
    L0 = P * G0[:, None]
    for i_spec, (spec, m, wl, dl, r0, act) in enumerate(zip(prob.specs, pool.applies, pool.weight_log, pool.delta_db,
                                                            rows0, active)):
        if isinstance(spec, Tracking):
            tact = act & m[:, None]
            fi = np.flatnonzero(tact.any(axis=1))
            if fi.size == 0:
                continue
            fr, pk = np.nonzero(tact[fi])                                # rows of the active plants
            sel, fr = fr, fi[fr]
            a = P[fr, pk][:, None] * Ge[fr]                             # dL/dv
            l0 = L0[fr, pk]
            g = DB * np.real(a / (l0 * (1 + l0))[:, None])              # d 20log10|T| / dv
            tl = r0["t"][fr, pk] - g @ v0 + g @ v
            tmax, tmin = cp.Variable(fi.size), cp.Variable(fi.size)
            cons += [tl <= tmax[sel], tl >= tmin[sel]]
            sc = tracking_scale(dl[fi])
            back = tracking_backoff(backoff_db, dl[fi]) + tracking_backoff(MODEL_DB, dl[fi])
            lhs = cp.multiply(sc, tmax - tmin - dl[fi] + back)
            cons.append(lhs <= slack)
            continue
        fr, pk = np.nonzero(act & m[:, None])
        if fr.size == 0:
            continue
        W = beta * np.exp(wl[fr] if np.ndim(wl) == 1 else wl[fr, pk])
        if is_bilinear(spec):
            cons += _bilinear_rows(pool_bilinear(pool, i_spec).points(fr, pk), P[fr, pk], Ge[fr], ge[fr], L0[fr, pk],
                                   v, W, slack)
            continue
        cons += _closed_loop_rows(spec.numerator, P[fr, pk], Ge[fr], ge[fr], L0[fr, pk], v, W, slack)
    # trust region: |G - G0| <= rho |G0| at every pool frequency, and |theta - theta0| <= rho / 2
    keep = np.abs(G0) > 0
    cons.append(_soc_rows(np.full(int(keep.sum()), rho), Ge[keep] / np.abs(G0[keep])[:, None], v,
                          -(Ge[keep] @ v0) / np.abs(G0[keep])))
    if motion is not None:
        th = v[nb:]
        cons += [cp.abs(th - motion.theta0) <= rho / 2, th >= motion.lower, th <= motion.upper]
    cons.append(y[-1] >= 1e-6 * v0[nb - 1])
    nz = data.basis.n_zeros
    if nz >= 1 and math.isfinite(zero_max):
        # sum of the zeros' magnitudes-with-sign (c_{nz-1} / c_nz) <= nz * zero_max: linear, a necessary
        # condition of the root range that keeps k_hf from being lowered by a zero escaping upwards
        Mnum = np.stack([data.basis.numerator(e) for e in np.eye(nb)], axis=1)   # num = Mnum @ y
        cons.append(Mnum[1] @ y <= nz * zero_max * (Mnum[0] @ y))
        if guard_zeros:
            cons += _zero_guards(Mnum * sv[:nb], v0[:nb], y, zero_max)
    if phase1:
        cons.append(s >= -0.05)
        objective = cp.Minimize(s)
    elif elastic:
        objective = cp.Minimize(y[-1] / v0[nb - 1] + ELASTIC * s)
    else:
        objective = cp.Minimize(y[-1] / v0[nb - 1])
    pr = cp.Problem(objective, cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # inaccurate solutions are rejected below
            pr.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return None, None, f"solver error: {exc}"
    # an inaccurate solution is only a proposal like any other: the acceptance test measures it
    if pr.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or v.value is None or not np.all(np.isfinite(v.value)):
        return None, None, str(pr.status)
    val = np.asarray(v.value, float) * sv
    return val[:nb], (val[nb:] if motion is not None else None), pr.status


def _zero_guards(Mnum: np.ndarray, y0: np.ndarray, y: Any, zero_max: float) -> list:
    """Linearized rows keeping the large real zeros of the numerator inside the root range:
    ``z_i(y0) + dz_i/dy (y - y0) >= -zero_max`` for every simple real zero with ``|z_i| > zero_max / 3``
    (``dz/dy = -(dN/dy)(z) / N'(z)``, ``N = Mnum @ y``). Added once a step was rejected because a zero
    left the range: the row on the zeros' sum alone lets one zero escape when there are many."""
    num = Mnum @ y0
    z = np.roots(np.trim_zeros(num, "f")) if np.count_nonzero(num) > 1 else np.zeros(0)
    dnum = np.polyder(num)
    out = []
    for zi in z:
        if abs(zi.imag) > 1e-9 * abs(zi) or abs(zi) <= zero_max / 3:
            continue
        zr = float(zi.real)
        d = float(np.polyval(dnum, zr))
        if d == 0.0 or not math.isfinite(d):
            continue
        g = -(np.vander([zr], Mnum.shape[0]) @ Mnum).ravel() / d
        out.append(zr + g @ (y - y0) >= -zero_max * (1 - 1e-3))
    return out


def _soc_rows(t: Any, A: np.ndarray, v: Any, c: np.ndarray) -> Any:
    """``|A_k v + c_k| <= t_k`` for complex rows ``A_k``: one second-order cone per row."""
    k = A.shape[0]
    X = cp.hstack([cp.reshape(np.real(A) @ v + np.real(c), (k, 1), order="C"),
                   cp.reshape(np.imag(A) @ v + np.imag(c), (k, 1), order="C")])
    return cp.SOC(t, X, axis=1)


def _closed_loop_rows(numerator: str, Pr: np.ndarray, Ge: np.ndarray, ge: np.ndarray, l0: np.ndarray, v: Any,
                      W: np.ndarray, slack: Any) -> list:
    """The rows ``|N| <= W |1 + L|`` of one spec at its active (frequency, plant) pairs, ``L = a v + lc``:
    the tangent half-plane of the disk exterior at ``l0`` (``N = 1, P``: linear; ``N = L, G``: a cone),
    and the exact cone ``|L - c| <= R`` where ``N = L`` and ``W < 1`` (a disk)."""
    a, lc = Pr[:, None] * Ge, Pr * ge
    d0 = 1.0 + l0
    u0 = d0 / np.abs(d0)
    norm = W * np.abs(d0)                                               # row scaling
    cu = np.conj(u0)

    def rhs(sel):   # W Re(conj(u0) (1 + L)) / norm
        return cp.multiply(W[sel] / norm[sel], np.real(cu[sel] * (1 + lc[sel])) + np.real(cu[sel][:, None] * a[sel]) @ v)

    every = np.ones(a.shape[0], bool)
    if numerator in ("1", "P"):
        nval = np.ones(a.shape[0]) if numerator == "1" else np.abs(Pr)
        return [nval / norm <= rhs(every) + slack]
    out = []
    disk = (W < 1.0) if numerator == "L" else ~every
    tang = ~disk
    if np.any(tang):
        A, c = (a, lc) if numerator == "L" else (Ge, ge)
        out.append(_soc_rows(rhs(tang) + slack, A[tang] / norm[tang, None], v, c[tang] / norm[tang]))
    if np.any(disk):
        # |L| <= W |1 + L| with W < 1  <=>  |L - c| <= R, c = W^2 / (1 - W^2), R = W / (1 - W^2): exact
        Wd = W[disk]
        c, R = Wd ** 2 / (1 - Wd ** 2), Wd / (1 - Wd ** 2)
        out.append(_soc_rows(np.ones(int(disk.sum())) + slack, a[disk] / R[:, None], v, (lc[disk] - c) / R))
    return out


def _bilinear_rows(br: Any, Pr: np.ndarray, Ge: np.ndarray, ge: np.ndarray, l0: np.ndarray, v: Any,
                   W: np.ndarray, slack: Any) -> list:
    """The rows of a :class:`~qftopt.bilinear.BilinearBound` at its active points (coefficients ``br``, one
    per row), ``L = a v + lc``, with the tangent half-plane ``W Re(conj(u0) (1 + L))`` of the disk exterior
    at ``l0`` as the right-hand side (an inner approximation, exact at ``l0``), one cone per row:

    * exact: ``|alpha + beta L| <= W Re(conj(u0) (1 + L))``;
    * worst phase: ``|beta| |L| <= W Re(conj(u0) (1 + L)) - |alpha|``.

    With a general denominator ``1 + delta L`` the same tangent half-plane of ``|1 + delta L|`` at
    ``l0``: ``u0 = (1 + delta l0)/|1 + delta l0|`` and ``W Re(conj(u0) (1 + delta L))``.
    """
    a, lc = Pr[:, None] * Ge, Pr * ge
    dl = br.delta
    d0 = 1.0 + l0 if dl is None else 1.0 + dl * l0
    u0 = d0 / np.abs(d0)
    norm = W * np.abs(d0)                                               # row scaling
    cu = np.conj(u0)
    if br.delta is None:
        rhs = cp.multiply(W / norm, np.real(cu * (1 + lc)) + np.real(cu[:, None] * a) @ v)
    else:
        rhs = cp.multiply(W / norm, np.real(cu * (1 + dl * lc)) + np.real((cu * dl)[:, None] * a) @ v)
    if br.worst_phase:
        B = br.B
        return [_soc_rows(rhs + slack - br.A / norm, (B / norm)[:, None] * a, v, B * lc / norm)]
    b = br.beta
    return [_soc_rows(rhs + slack, (b / norm)[:, None] * a, v, (br.alpha + b * lc) / norm)]


# ----------------------------------------------------------------------------- the SCP
@dataclass
class Iterate:
    """One SCP step: the point tried, whether it was accepted, and what was measured there."""

    y: np.ndarray
    phase: int
    accepted: bool
    reason: str
    hf_gain: float
    worst_margin_db: float      #: true worst pool margin (dB, without backoff)
    merit: float                #: largest normalized violation with the backoff (<= 0: feasible)
    max_real_pole: float        #: rightmost closed-loop pole over the template plants (state space)
    rho: float
    num: np.ndarray = None      #: the controller tried (numerator and denominator, highest power first)
    den: np.ndarray = None


@dataclass
class ScpOutcome:
    """A sequential-convex run: the last accepted point, its status and the history."""

    basis: FixedPoleBasis
    y: np.ndarray
    feasible: bool
    converged: bool
    hf_gain: float
    worst_margin_db: float
    max_real_pole: float
    history: list
    time_s: float
    n_programs: int
    message: str

    @property
    def num(self) -> np.ndarray:
        return self.basis.numerator(self.y)

    @property
    def den(self) -> np.ndarray:
        return self.basis.den


#: Gain factors tried on the start's numerator (the numerator is linear: ``c y`` is ``c G``).
GAIN_SCAN = np.geomspace(1e-3, 1e7, 41)
#: Zero placements tried with the start's poles: real zeros log-spaced from this fraction of the
#: band's lower end up to the band's upper end (8 positions, each with the whole gain scan).
ZERO_SCAN = 8
#: The start scan checks closed-loop stability (~10 ms on Example 2) of at most this many of the best.
GAIN_SCAN_CHECKS = 40


def _start_candidates(basis: FixedPoleBasis, y0: np.ndarray, band: tuple | None) -> list[np.ndarray]:
    """The start and, with zeros, numerators with real zeros placed across the band (DC gain kept)."""
    out = [np.asarray(y0, float)]
    nz = basis.n_zeros
    if nz == 0 or band is None:
        return out
    lo, hi = band
    num0 = basis.numerator(y0)
    dc = abs(num0[-1]) if num0[-1] != 0 else 1.0
    for a in np.geomspace(lo / 10.0, hi, ZERO_SCAN):
        zeros = -a * np.geomspace(1.0, 10.0, nz) if nz > 1 else np.array([-a])
        num = np.real(np.poly(zeros))
        num = num * dc / abs(num[-1])
        try:
            out.append(basis.coefficients_of(num))
        except (InputError, np.linalg.LinAlgError):
            continue
    return out


def _gain_scan(measure: Any, rows_merit: Any, basis: FixedPoleBasis, y0: np.ndarray, sigma: float,
               band: tuple | None) -> np.ndarray:
    """The best start over zero placements x gain factors: least violation, then least ``k_hf``.

    The trust region bounds the relative change of ``G`` per step, so a start
    whose gain is decades off the feasible region, or whose zeros sit far from
    where they are needed, would take tens of steps just to get there (phase 1
    stalls first: measured on Example 2 1/2, no feasible point from any of 14
    placements, feasible in three steps from a zero at -3.8). The pool rows are
    evaluated for every candidate (cheap); closed-loop stability and minimum
    phase in that order until one passes (the rows alone rank unstable loops
    first: with poles at -562 +- 573j the nine best by the rows are unstable).
    """
    cands = [c * y for y in _start_candidates(basis, y0, band) for c in GAIN_SCAN]
    keyed = []
    for y in cands:
        merit = rows_merit(y)
        keyed.append(((max(merit, 0.0), basis.hf_gain(y) if merit <= 0 else 0.0), y))
    keyed.sort(key=lambda it: it[0])
    for _, y in keyed[:GAIN_SCAN_CHECKS]:   # the first stable, minimum-phase one (rows miss instability)
        _, _, _, mr, mp = measure(y)
        if mr < -sigma and mp:
            return y
    return np.asarray(y0, float)


#: Extra tightening (dB) of the rows of the programme that are first-order models (see :func:`_step`).
MODEL_DB = 0.01
#: Weight of the softening variable of the elastic programme (k_hf is normalized to 1 at the start).
ELASTIC = 100.0
#: A phase-2 step with moving poles that violates the rows by less than this (normalized) is
#: restored by one fixed-pole programme at the new poles before it is judged.
RESTORE_BELOW = 0.2


def _stopped(phase1: bool, o: ConvexOptions, detail: str) -> str:
    if phase1:
        return f"phase 1 stalled (trust region below {o.phase1_rho_min:g}{detail})"
    return f"trust region below {o.rho_min:g}{detail}"


def scp(prob: DesignProblem, basis: FixedPoleBasis, y0: np.ndarray, *, options: ConvexOptions | None = None,
        backoff_db: float = 1e-2, deadline: float | None = None, zero_range: tuple | None = None,
        repair_start: bool = False, pole_range: tuple | None = None) -> ScpOutcome:
    """Sequential convex programming for ``k_hf`` from the numerator ``y0`` over the poles of ``basis``.

    ``y0`` must give stable closed loops for every template plant with a rational model (the start
    is rejected otherwise, unless ``repair_start``: then the start scan looks for a valid one).
    Phase 1 (while some row is violated) minimizes the largest violation; phase 2 minimizes
    ``k_hf``; each accepted iterate is stable, minimum phase and (phase 2) meets every pool row
    with its backoff. With ``pole_range=(lo, hi)`` the poles move too (their log magnitudes and
    the log dampings of their pairs are variables of every step, to first order, within
    ``[lo, hi]`` rad/s); without it they stay fixed.
    """
    o = options or ConvexOptions()
    t0 = time.perf_counter()
    data = _Pool(prob, basis)
    srows = _stability_rows(prob)
    sigma = float(prob.stability_margin)
    zero_range = (0.0, math.inf) if zero_range is None else zero_range
    from .problems import rolls_off

    # the crossover check needs a pool reaching well above the design frequencies (not frequency data)
    top = int(np.argmax(prob.pool.omega))
    rolls = bool(prob.pool.omega[top] > 10.0 * float(np.max(prob.templates.omega))) and \
        rolls_off(prob.templates, prob.structure)
    band = getattr(prob, "omega_band", None)
    if band is not None and basis.dt is not None:    # the start scan's zeros live in w' (nu units)
        band = tuple(float(v) for v in prob.structure.plane_frequency(np.asarray(band, float)))

    def measure(d: _Pool, y: np.ndarray) -> tuple:
        rows = _rows(d, y, backoff_db)
        num = d.basis.numerator(y)
        mr = closed_loop_max_real(srows, num, d.basis.den) if srows else -math.inf
        mp = _minimum_phase(num, 0.05, zero_range)
        if rolls:           # a strictly proper loop must cross over inside the pool (see guarded_pool)
            mp = mp and float(np.max(np.abs(d.P[top] * (d.Phi[top] @ y)))) < 1.0
        if pole_range is not None:
            mags = np.abs(d.basis.poles[np.abs(d.basis.poles) > 0])
            mp = mp and (mags.size == 0 or (mags.min() >= pole_range[0] * (1 - 1e-9)
                                            and mags.max() <= pole_range[1] * (1 + 1e-9)))
        return rows, _worst(rows, "viol"), _worst(rows, "margin"), mr, mp

    y = np.asarray(y0, float)
    _, _, _, mr0, mp0 = measure(data, y)
    if o.gain_scan and ((mr0 < -sigma and mp0) or repair_start):   # else an invalid start is refused below
        y = _gain_scan(lambda v: measure(data, v), lambda v: _worst(_rows(data, v, backoff_db), "viol"), basis,
                       y, sigma, band)
    rows, merit, worst, mr, mp = measure(data, y)

    def iterate(d, yv, phase, accepted, reason, worst_, merit_, mr_, rho_):
        return Iterate(yv.copy(), phase, accepted, reason, d.basis.hf_gain(yv), worst_, merit_, mr_, rho_,
                       d.basis.numerator(yv), d.basis.den.copy())

    history = [iterate(data, y, 1 if merit > 0 else 2, True, "start", worst, merit, mr, o.rho0)]
    if not (mr < -sigma) or not mp:
        why = "the start is not stable" if not mr < -sigma else "the start is not minimum phase"
        return ScpOutcome(data.basis, y, False, False, data.basis.hf_gain(y), worst, mr, history,
                          time.perf_counter() - t0, 0, why)
    delta = prob.pool.delta_db
    active = [_active(r, dl, o.active_db) for r, dl in zip(rows, delta)]
    rho, n_prog, converged, message = o.rho0, 0, False, "max_iter SCP steps"
    small, guard = 0, False
    for _ in range(o.max_iter):
        if deadline is not None and time.perf_counter() >= deadline:
            message = "time limit"
            break
        phase1 = merit > o.merit_tol
        motion = None if pole_range is None else _Motion.of(data.basis, prob.pool.omega, data.Phi @ y, pole_range,
                                                            damping=pair_damping(o))
        yn, thn, status = _step(data, y, rows, active, rho, phase1, backoff_db, zero_range[1], motion,
                                guard_zeros=guard)
        n_prog += 1
        if yn is None and not phase1:
            # the tightened rows (MODEL_DB) can exclude the current point: the elastic programme keeps it
            yn, thn, status = _step(data, y, rows, active, rho, phase1, backoff_db, zero_range[1], motion,
                                    elastic=True, guard_zeros=guard)
            n_prog += 1
        if yn is None:
            history.append(iterate(data, y, 1 if phase1 else 2, False, f"programme {status}", worst, merit, mr, rho))
            rho *= 0.5
            if rho < (o.phase1_rho_min if phase1 else o.rho_min):
                message = _stopped(phase1, o, f" (last programme: {status})")
                converged = not phase1
                break
            continue
        dn, yn = _moved(data, yn, motion, thn)
        rn, meritn, worstn, mrn, mpn = measure(dn, yn)
        ok_rows = meritn < merit - 1e-9 if phase1 else meritn <= o.merit_tol
        stable = mrn < -sigma
        if motion is not None and not phase1 and not ok_rows and stable and mpn and meritn < RESTORE_BELOW:
            # the poles' first-order model missed by a little: the fixed-pole programme around the new
            # point (an inner approximation even there) restores feasibility at the new poles
            act_r = [a.copy() for a in active]
            _grow(act_r, rn, delta, o.active_db)
            yr, _, _ = _step(dn, yn, rn, act_r, rho, False, backoff_db, zero_range[1], None)
            n_prog += 1
            if yr is not None:
                rr = measure(dn, yr)
                if rr[1] <= o.merit_tol and rr[3] < -sigma and rr[4] and \
                        dn.basis.hf_gain(yr) < data.basis.hf_gain(y):
                    yn, (rn, meritn, worstn, mrn, mpn) = yr, rr
                    ok_rows, stable = True, True
        accepted = bool(ok_rows and stable and mpn)
        reason = "accepted" if accepted else ", ".join(w for w, bad in (
            ("rows", not ok_rows), ("unstable", not stable), ("non-minimum-phase, roots out of range or crossover above the pool", not mpn))
            if bad)
        history.append(iterate(dn, yn, 1 if phase1 else 2, accepted, reason, worstn, meritn, mrn, rho))
        if not accepted:
            if not mpn and not guard and _zero_escaped(dn.basis.numerator(yn), zero_range[1]):
                guard = True            # a zero left the range: guard the large zeros from now on
                history[-1].reason += " (zero guards on)"
                continue
            # rows outside the programme that the step violated join it (no shrink for those)
            grew = not ok_rows and _grow(active, rn, delta, o.active_db)
            if not grew:
                rho *= 0.5
            if rho < (o.phase1_rho_min if phase1 else o.rho_min):
                message = _stopped(phase1, o, "")
                converged = not phase1
                break
            continue
        dec = (data.basis.hf_gain(y) - dn.basis.hf_gain(yn)) / data.basis.hf_gain(y)
        data, y, rows, merit, worst, mr = dn, yn, rn, meritn, worstn, mrn
        for i, (r, dl) in enumerate(zip(rows, delta)):
            active[i] |= _active(r, dl, o.active_db)
        rho = min(o.rho_max, rho * 2.0)
        if not phase1 and merit <= o.merit_tol and dec < o.tol:
            small += 1
            if small >= 2:
                converged, message = True, "converged"
                break
        else:
            small = 0
    feasible = merit <= o.merit_tol and mr < -sigma
    out = ScpOutcome(data.basis, y, feasible, converged and feasible, data.basis.hf_gain(y), worst, mr, history,
                     time.perf_counter() - t0, n_prog, message)
    if pole_range is None or not feasible or (deadline is not None and time.perf_counter() >= deadline):
        return out
    # polish with the poles fixed where they ended: the rows are exact inner approximations again
    # (no MODEL_DB), which recovers what the tightening of the moving-pole steps cost
    pol = scp(prob, data.basis, y, options=replace(o, gain_scan=False), backoff_db=backoff_db, deadline=deadline,
              zero_range=zero_range)
    if not pol.feasible or pol.hf_gain > out.hf_gain:
        return out
    return ScpOutcome(pol.basis, pol.y, True, out.converged or pol.converged, pol.hf_gain, pol.worst_margin_db,
                      pol.max_real_pole, history + pol.history[1:], time.perf_counter() - t0,
                      n_prog + pol.n_programs, f"{message}; polished with the poles fixed: {pol.message}")


def _zero_escaped(num: np.ndarray, zero_max: float) -> bool:
    num = np.trim_zeros(np.asarray(num, float), "f")
    return bool(math.isfinite(zero_max) and num.size > 1 and np.max(np.abs(np.roots(num))) > zero_max)


def _moved(data: _Pool, y: np.ndarray, motion: _Motion | None, theta: np.ndarray | None) -> tuple[_Pool, np.ndarray]:
    """The pool data and numerator variables after a step: with moving poles, the basis of the new
    poles and the same numerator polynomial in it."""
    if motion is None or theta is None or theta.size == 0:
        return data, y
    basis = FixedPoleBasis(motion.poles(theta), data.basis.n_zeros, data.prob.pool.omega, data.basis.dt)
    return _Pool(data.prob, basis), basis.coefficients_of(data.basis.numerator(y))


def _grow(active: list, rows: list, delta: list, active_db: float) -> bool:
    """Add the rows that a rejected step violated and the programme did not carry; True if any."""
    grew = False
    for i, (r, dl) in enumerate(zip(rows, delta)):
        if "t" in r:
            new = _active(r, dl, active_db) & (r["viol"][:, None] > -1e-3) & ~active[i]
        else:
            new = np.isfinite(r["viol"]) & (r["viol"] > -1e-3) & ~active[i]
        if new.any():
            active[i] |= new
            grew = True
    return grew


# ----------------------------------------------------------------------------- mapping
def to_structure(num: np.ndarray, den: np.ndarray, integrators: int = 0,
                 complex_pairs: bool = True, dt: float | None = None) -> tuple[ControllerStructure, np.ndarray]:
    """The :class:`ControllerStructure` variant (real/complex split of the roots) and its parameters
    for ``num / den`` (stable, minimum phase; raises :class:`InputError` otherwise, and when
    ``complex_pairs`` is False and a root is complex: the structure asked for is never changed).
    With ``dt`` the polynomials are in w' and the structure is discrete.

    Examples
    --------
    >>> st, x = to_structure([1.0, 2.0], [1.0, 3.0, 2.0], complex_pairs=False)
    >>> st.label, st.complex_pairs
    ('1/2', False)
    >>> to_structure([1.0], [1.0, 1.0, 1.0], complex_pairs=False)
    Traceback (most recent call last):
    ...
    qftopt.exceptions.InputError: 1 complex pole pair(s) and 0 zero pair(s) in a structure with complex_pairs=False
    """
    import control

    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    z = np.roots(num) if num.size > 1 else np.zeros(0)
    p = np.roots(den) if den.size > 1 else np.zeros(0)
    tolp = 1e-9 * max(1.0, float(np.max(np.abs(p)))) if p.size else 0.0
    p = p[np.abs(p) > tolp]
    zp = int(np.sum(z.imag > 1e-6 * np.abs(z))) if z.size else 0
    pp = int(np.sum(p.imag > 1e-6 * np.abs(p))) if p.size else 0
    if not complex_pairs and (zp or pp):
        raise InputError(f"{pp} complex pole pair(s) and {zp} zero pair(s) in a structure with complex_pairs=False")
    st = ControllerStructure(num.size - 1, den.size - 1 - integrators, integrators, complex_pairs,
                             zp if complex_pairs else None, pp if complex_pairs else None, dt=dt)
    return st, st.from_polynomials(num, den)


def _basis_of(num: np.ndarray, den: np.ndarray, n_zeros: int, omega: np.ndarray,
              dt: float | None = None) -> tuple[FixedPoleBasis, np.ndarray]:
    den = np.asarray(den, float)
    b = FixedPoleBasis(np.roots(den / den[0]) if den.size > 1 else [], n_zeros, omega, dt)
    return b, b.coefficients_of(np.asarray(num, float) / den[0])


# ----------------------------------------------------------------------------- the backend
def zero_range(settings: Any, prob: DesignProblem) -> tuple[float, float]:
    """Zero magnitudes allowed (rad/s): the ``root_range`` of the IPOPT backend times the design band
    (discrete: its w' image, :meth:`~qftopt.controllers.ControllerStructure.root_range`)."""
    lo, hi = prob.omega_band
    return prob.structure.root_range(lo * settings.root_range[0], hi * settings.root_range[1])


def pole_range(settings: Any, prob: DesignProblem, o: "ConvexOptions") -> tuple[float, float] | None:
    """Pole magnitudes the steps may move the poles within (the zeros' range), None when they are fixed."""
    return zero_range(settings, prob) if o.move_poles else None


def _candidate(ctx: RunContext, templates: Any, specs: Sequence[Spec], pool: Any, stability: bool,
               out: ScpOutcome, integrators: int, what: str, complex_pairs: bool = True) -> Candidate | None:
    """An SCP outcome as a candidate of the synthesis (its structure variant's problem).

    An infeasible outcome (the least violation phase 1 reached) is a candidate
    with status ``"infeasible"``: never verified or returned as a design, it
    lets the result name the binding spec and frequency instead of saying that
    no solver ran. An outcome with complex roots for a structure without pairs is
    no candidate (the numerator is free: its zeros can turn complex)."""
    try:
        st, x = to_structure(out.num, out.den, integrators, complex_pairs=complex_pairs, dt=out.basis.dt)
    except InputError as exc:
        if not complex_pairs:
            ctx.say(f"convex: {what}: not a candidate ({exc})")
        return None
    prob = DesignProblem(templates, specs, st, ctx.settings.objective, pool=pool, stability=stability)
    status = ("optimal" if out.converged else "optimal_inaccurate") if out.feasible else "infeasible"
    o = SolveOutcome(x, prob.objective_value(x), status, f"{what}: {out.message}", len(out.history) - 1, out.time_s)
    return Candidate.of(prob, o)


def _presolved_placements(ctx: RunContext, problems: list[DesignProblem], per_variant: int) -> list[tuple]:
    """Pole placements from the shared pre-solve (:func:`~qftopt.synthesis.presolve.presolve`: SLSQP on
    the worst-plant pool rows, poles and zeros free) of the best deterministic starts of every variant.

    With the poles fixed the convex programme cannot find them, and its
    phase 1 stalls when they are far off (Example 2 1/2); the pre-solve moves
    poles and zeros together on the pool and hands its pole placement and
    numerator over (a feasible start when it meets the pool). Cost: one
    pre-solve per placement (about a second on Example 2).
    """
    from .presolve import presolve
    from .starts import scored_starts

    out = []
    if per_variant <= 0:
        return out
    s = ctx.settings
    for pr in problems:
        lo, hi = s.root_bounds(pr)
        for unstable, _, x0 in scored_starts(pr)[:per_variant]:
            if unstable or ctx.out_of_time("the pre-solved placements"):
                continue
            with ctx.timed("solve_s"):
                p = presolve(pr, x0, pr.nearly_unstable_plants(x0), lo, hi, backoff_db=s.backoff_db,
                             deadline=ctx.deadline)
            if not p.stable:
                continue
            num, den = pr.structure.polynomials(p.x)
            out.append((float(p.slack), f"pre-solved poles {np.round(np.sort_complex(np.roots(den)), 3).tolist()}",
                        num, den))
    out.sort(key=lambda it: it[0])
    return [(label, num, den) for _, label, num, den in out]


def _high_placements(prob: DesignProblem) -> list[tuple]:
    """Placements with the poles above the design band (``(score, structure, x)``, stable ones only).

    The deterministic starts keep every root within three times the band; with
    the poles fixed the convex programme cannot move them, and a high-gain
    design (Example 2 1/2: poles at |p| = 840 for a band ending at 100 rad/s)
    needs them well above it.
    """
    lo, hi = prob.omega_band
    st = prob.structure
    out = []
    for top in (10.0, 30.0, 100.0):
        for pos in (0.3, 0.6):
            x, score, stable = prob.gain_for_start(st.spread_start(lo / 3.0, hi * top, position=pos))
            if stable:
                out.append((float(score), st, x))
    return out


def _confirmed(runs: list, rel: float = 1e-2) -> int:
    """How many feasible runs reached the best ``k_hf`` so far (within ``rel``)."""
    k = [r.hf_gain for r in runs if r.feasible]
    return sum(v <= min(k) * (1 + rel) for v in k) if k else 0


def _distinct(starts: list[tuple]) -> list[tuple]:
    """The starts without repeats (the same poles and numerator to 1e-6; the pre-solve of two structure
    variants often lands on the same point)."""
    out: list[tuple] = []
    for st in starts:
        a = np.r_[st[1] / st[2][0], st[2] / st[2][0]]
        if not any(a.size == b.size and np.allclose(a, b, rtol=1e-6, atol=0.0) for b in
                   (np.r_[o[1] / o[2][0], o[2] / o[2][0]] for o in out)):
            out.append(st)
    return out


#: Once a run is feasible, placements stop at this share of the time limit (the rest: verification).
RUNS_SHARE = 0.6


#: The convex backend's pool reaches this many decades above the shared pool's top, with
#: OUTER_PER_DECADE frequencies a decade (when the templates have a model to evaluate there).
OUTER_DECADES = 4
OUTER_PER_DECADE = 5


def guarded_pool(prob: DesignProblem, per_decade: float) -> Any:
    """The pool of ``prob`` with frequencies up to :data:`OUTER_DECADES` decades above its top.

    A numerator with fixed poles can buy every pool row at once with a huge
    gain: ``|L| >> 1`` on the whole pool makes ``T ~ 1`` and ``S ~ 0`` there,
    and the loop crosses over above the pool (measured on the FJR 2/2 problem:
    the start scan took ``k_hf = 1.6e13``, which met every pool row and
    violated robust stability by 68 dB at 3.3e6 rad/s). The outer rows make
    that crossover visible to the acceptance test and, when close to active,
    to the programme."""
    top = float(prob.pool.omega.max())
    outer = top * np.logspace(1.0 / OUTER_PER_DECADE, OUTER_DECADES, OUTER_DECADES * OUTER_PER_DECADE)
    from .discrete import templates_dt

    if templates_dt(prob.templates) is not None:
        return prob.pool          # a sampled pool ends at the Nyquist frequency: nothing above it
    try:
        prob.templates.response(outer[:1])
    except InputError:
        return prob.pool          # frequency-response data: no model above the pool
    from ..problem import build_pool

    return build_pool(prob.templates, prob.specs, per_decade=per_decade,
                      extra_omega=np.union1d(prob.pool.omega, outer))


def convex_multistart(ctx: RunContext, problems: list[DesignProblem], warm_start: Any = None) -> list[Candidate]:
    """The convex backend's candidates: one SCP per pole placement, then the pole search from the best."""
    from .starts import scored_starts

    s = ctx.settings
    o = ConvexOptions.from_mapping(s.convex)
    if s.objective != "hf_gain":
        raise InputError(f"backend='convex' minimizes hf_gain only, not {s.objective!r}")
    base = problems[0]
    st = base.structure
    o = replace(o, real_poles=o.real_poles or not st.complex_pairs)   # never a pair the structure forbids
    real = ControllerStructure(st.zeros, st.poles, st.integrators, complex_pairs=False, dt=st.dt)
    with ctx.timed("build_s"):
        pool = guarded_pool(base, s.per_decade)
        rprob = DesignProblem(base.templates, base.specs, real, s.objective, pool=pool, stability=base.stability)
        starts = []
        if warm_start is not None:
            from .discrete import plane_tf

            w0 = plane_tf(warm_start)       # a discrete warm start: its w' form (the basis' plane)
            num = np.asarray(w0.num[0][0], float)
            den = np.asarray(w0.den[0][0], float)
            if np.trim_zeros(den, "f").size - 1 == st.poles + st.integrators and \
                    np.trim_zeros(num, "f").size - 1 <= st.zeros and (st.complex_pairs or _real_roots(den)):
                starts.append(("warm start", num / den[0], den / den[0]))
        # the deterministic starts of every real/complex split (pole pairs too: Example 2's 1/2
        # optimum has poles -597 +- 590j), best scores first over all splits
        scored = []
        for pr in problems if o.placements > 0 else []:
            for unstable, score, x in scored_starts(pr)[:o.placements]:
                if not unstable:
                    scored.append((float(score), pr.structure, x))
            scored += _high_placements(pr)
        if not scored and o.placements > 0:
            scored = [(float(sc), real, x) for un, sc, x in scored_starts(rprob)[:o.placements] if not un]
        scored.sort(key=lambda it: it[0])
        for label, num, den in _presolved_placements(ctx, problems, o.presolved):
            starts.append((label, num, den))
        for _, stv, x in scored[:o.placements]:
            num, den = stv.polynomials(x)
            poles = np.sort_complex(np.roots(den))
            starts.append((f"poles {np.round(poles, 3).tolist()}", num, den))
        starts = _distinct(starts)
    omega = base.pool.omega
    outcomes: list[Candidate] = []
    runs: list[ScpOutcome] = []
    limit = s.time_limit
    runs_deadline = None if limit is None else ctx.t_start + RUNS_SHARE * limit
    for what, num, den in starts:
        if o.enough and _confirmed(runs) >= o.enough:
            ctx.say(f"convex: {o.enough} runs agree on the best k_hf, the other placements are not tried")
            break
        if any(r.feasible for r in runs) and runs_deadline is not None and time.perf_counter() >= runs_deadline:
            ctx.say(f"convex: {RUNS_SHARE:.0%} of the time limit spent on placements; the rest is kept for "
                    "verification and refinement")
            break
        if ctx.out_of_time(f"the convex run from {what}"):
            break
        ctx.doing(f"convex SCP from {what}")
        with ctx.timed("solve_s"):
            b, y0 = _basis_of(num, den, st.zeros, omega, st.dt)
            out = scp(rprob, b, y0, options=o, backoff_db=s.backoff_db,
                      deadline=runs_deadline if any(r.feasible for r in runs) else ctx.deadline,
                      zero_range=zero_range(s, rprob), pole_range=pole_range(s, rprob, o))
        ctx.n_starts += 1
        ctx.n_solves += out.n_programs
        ctx.rounds += len(out.history) - 1
        runs.append(out)
        c = _candidate(ctx, base.templates, base.specs, pool, base.stability, out, st.integrators, what,
                       complex_pairs=st.complex_pairs)
        ctx.say(f"convex SCP from {what}: {out.message}, " +
                (f"k_hf {out.hf_gain:.5g}" if out.feasible else "no feasible point") + f" ({out.n_programs} SOCPs)")
        if c is not None:
            outcomes.append(c)
            ctx.note_objective(c.outcome.objective)
    # the pattern search over the poles: when no run is feasible (phase 1 over the poles), and with
    # fixed poles (the steps cannot move them); moving poles are optimized by the steps themselves
    if o.pole_search and runs and not (o.move_poles and any(r.feasible for r in runs)):
        best = min(runs, key=_key)          # the least violation when no run is feasible (phase 1)
        best = pole_search(ctx, rprob, best, o)
        c = _candidate(ctx, base.templates, base.specs, pool, base.stability, best, st.integrators,
                       "pole search", complex_pairs=st.complex_pairs)
        if c is not None:
            outcomes.append(c)
            ctx.note_objective(c.outcome.objective)
    return outcomes


def _real_roots(den: np.ndarray) -> bool:
    """Whether every root of ``den`` is real (relative imaginary part below 1e-6)."""
    r = np.roots(np.trim_zeros(np.asarray(den, float), "f"))
    return bool(np.all(np.abs(r.imag) <= 1e-6 * np.maximum(1.0, np.abs(r))))


def _merit_of(out: ScpOutcome) -> float:
    """The violation of the run's last accepted iterate (0 when feasible)."""
    acc = [h for h in out.history if h.accepted]
    return 0.0 if out.feasible else (float(acc[-1].merit) if acc else math.inf)


def _key(out: ScpOutcome) -> tuple:
    """Feasible designs by ``k_hf``, after every infeasible one ranked by its violation."""
    return (0, out.hf_gain) if out.feasible else (1, _merit_of(out))


def _pole_factors(poles: np.ndarray) -> list[tuple]:
    """The fixed poles as factors the search moves: ``("pair", w, zeta)`` for conjugate pairs and for
    adjacent real poles (``zeta >= 1``: real roots), ``("real", p)`` for a real pole left over,
    ``("int",)`` for an integrator. A pair's damping move lets two real poles become a complex pair
    and back (Example 2 1/2: the pre-solve's double pole at -902 against IPOPT's -597 +- 590j)."""
    poles = np.asarray(poles, complex)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(poles)))) if poles.size else 0.0
    out: list[tuple] = [("int",) for p in poles if abs(p) <= tol]
    cplx = [p for p in poles if abs(p) > tol and p.imag > tol]
    real = sorted(-p.real for p in poles if abs(p) > tol and abs(p.imag) <= tol)
    out += [("pair", abs(p), -p.real / abs(p)) for p in cplx]
    while len(real) >= 2:
        a, b = real.pop(0), real.pop(0)
        w = math.sqrt(a * b)
        out.append(("pair", w, (a + b) / (2 * w)))
    out += [("real", r) for r in real]
    return out


def _poles_of(factors: list[tuple]) -> np.ndarray:
    out = []
    for f in factors:
        if f[0] == "int":
            out.append(0.0)
        elif f[0] == "real":
            out.append(-f[1])
        else:
            w, z = f[1], f[2]
            if z >= 1.0:
                big = w * (z + math.sqrt(z * z - 1.0))
                out += [-w * w / big, -big]          # the small root without cancellation
            else:
                r = w * math.sqrt(1.0 - z * z)
                out += [complex(-w * z, r), complex(-w * z, -r)]
    return np.asarray(out, complex)


#: Damping range of the pole pairs that move (above 1: two real poles, of ratio ~ 4 zeta^2; the
#: FJR 2/2 optimum has poles at -50 and -0.004, zeta = 56).
PAIR_DAMPING = (0.1, 1e4)


def pair_damping(o: ConvexOptions) -> tuple[float, float]:
    """The damping range of the moving pole pairs: :data:`PAIR_DAMPING`, or from 1 (two real poles)
    with ``real_poles`` (a structure with ``complex_pairs=False``).

    Examples
    --------
    >>> pair_damping(ConvexOptions()), pair_damping(ConvexOptions(real_poles=True))
    ((0.1, 10000.0), (1.0, 10000.0))
    """
    return (1.0, PAIR_DAMPING[1]) if o.real_poles else PAIR_DAMPING


def _moves(factors: list[tuple], f: float, damping: tuple = PAIR_DAMPING) -> list[tuple]:
    """(label, moved factors) of every single move by ``f``: each pair's natural frequency and damping
    (within ``damping``), each real pole's magnitude, up and down."""
    out = []
    for i, fac in enumerate(factors):
        if fac[0] == "int":
            continue
        for mult in (f, 1.0 / f):
            if fac[0] == "real":
                out.append((f"|p| = {fac[1]:.4g} x {mult:.3g}", factors[:i] + [("real", fac[1] * mult)] + factors[i + 1:]))
                continue
            out.append((f"w = {fac[1]:.4g} x {mult:.3g}", factors[:i] + [("pair", fac[1] * mult, fac[2])] + factors[i + 1:]))
            z = fac[2] * mult
            if damping[0] <= z <= damping[1]:
                out.append((f"zeta = {fac[2]:.3g} x {mult:.3g}", factors[:i] + [("pair", fac[1], z)] + factors[i + 1:]))
    return out


def pole_search(ctx: RunContext, prob: DesignProblem, best: ScpOutcome, o: ConvexOptions) -> ScpOutcome:
    """Pattern search over the fixed poles, written as quadratic factors ``s^2 + 2 zeta w s + w^2``
    (:func:`_pole_factors`): each natural frequency and damping (and each real pole left over) moved up
    and down by each factor of ``pole_factors``, the SCP re-run from the current numerator; a move is
    kept when it ranks better (:func:`_key`): less violation while no design is feasible (phase 1
    moves the poles too), then a lower ``k_hf``. Poles stay within the backend's root bounds."""
    s = ctx.settings
    omega = prob.pool.omega
    lo, hi = s.root_bounds(prob)
    pmin, pmax = float(np.exp(lo[-1])), float(np.exp(hi[-1]))
    n_zeros = best.basis.n_zeros
    for f in o.pole_factors:
        improved = True
        while improved:
            improved = False
            for label, moved in _moves(_pole_factors(best.basis.poles), f, pair_damping(o)):
                trial = _poles_of(moved)
                mags = np.abs(trial[np.abs(trial) > 0])
                if mags.size and not (pmin <= mags.min() and mags.max() <= pmax):
                    continue
                if ctx.out_of_time("the convex pole search"):
                    return best
                ctx.doing(f"convex pole search: {label}")
                with ctx.timed("solve_s"):
                    b = FixedPoleBasis(trial, n_zeros, omega, best.basis.dt)
                    y0 = b.coefficients_of(best.num)
                    out = scp(prob, b, y0, options=o, backoff_db=s.backoff_db, deadline=ctx.deadline,
                              zero_range=zero_range(s, prob), repair_start=True, pole_range=pole_range(s, prob, o))
                ctx.n_solves += out.n_programs
                ctx.rounds += len(out.history) - 1
                kb, ko = _key(best), _key(out)
                if ko[0] < kb[0] or (ko[0] == kb[0] and ko[1] < kb[1] * (1 - o.tol)):
                    ctx.say(f"convex pole search: {label} -> " +
                            (f"k_hf {out.hf_gain:.5g}" if out.feasible else f"violation {ko[1]:.3g}"))
                    best, improved = out, True
                    break
    return best


def convex_resolve(ctx: RunContext, trial: Any) -> bool:
    """Re-solve a refined problem (:func:`qftopt.synthesis.refine.refine`) by SCP with the
    candidate's poles fixed, from its numerator (phase 1 first when it violates the new rows)."""
    s = ctx.settings
    o = ConvexOptions.from_mapping(s.convex)
    prob = trial.problem
    o = replace(o, real_poles=o.real_poles or not prob.structure.complex_pairs)
    num, den = prob.structure.polynomials(trial.x)
    ctx.doing(f"refinement {ctx.refinements}: convex SCP")
    with ctx.timed("solve_s"):
        b, y0 = _basis_of(num, den, prob.structure.zeros, prob.pool.omega, prob.structure.dt)
        out = scp(prob, b, y0, options=o, backoff_db=s.backoff_db, deadline=ctx.deadline,
                  zero_range=zero_range(s, prob), pole_range=pole_range(s, prob, o))
    ctx.n_solves += out.n_programs
    c = _candidate(ctx, prob.templates, prob.specs, prob.pool, prob.stability, out, prob.structure.integrators,
                   "refinement", complex_pairs=prob.structure.complex_pairs)
    if c is None or not out.feasible:      # an infeasible re-solve is a failed refinement, never the new trial
        ctx.refine_failures.append(f"with the counterexamples added, the convex SCP found no feasible point "
                                   f"with the candidate's poles ({out.message})")
        return False
    trial.problem, trial.x, trial.status, trial.objective = c.problem, c.outcome.x, c.outcome.status, \
        c.outcome.objective
    ctx.note_objective(trial.objective)
    return True
