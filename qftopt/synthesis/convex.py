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

Pole selection (:func:`convex_multistart`): the real pole placements of the
IPOPT backend's deterministic starts (:func:`~qftopt.synthesis.starts.scored_starts`
on the all-real variant, each with its stabilizing gain, which is the start of
the numerator), one SCP per placement, then a coordinate search over the log
poles of the best design (each pole moved by a factor, the SCP re-run from the
current numerator; kept when ``k_hf`` falls). See ``docs/convex.md``.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

import cvxpy as cp

from ..controllers import ControllerStructure
from ..exceptions import InputError
from ..problem import DB, DesignProblem, tracking_backoff, tracking_scale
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
    tol: float = 1e-5               #: stop when an accepted step lowers k_hf by less than this (relative)
    active_db: float = -20.0        #: closed-loop rows with a margin above this (dB) are in the programme
    placements: int = 8             #: pole placements tried (best deterministic starts)
    pole_search: bool = True        #: coordinate search over the log poles of the best design
    gain_scan: bool = True          #: start from the best of zero placements x GAIN_SCAN (see _gain_scan)
    presolved: int = 3              #: placements from the shared pre-solve (SLSQP) per structure variant
    pole_factors: tuple = (2.0, 1.25)  #: step factors of the coordinate search
    merit_tol: float = 1e-6         #: phase-2 acceptance tolerance of a row (normalized units)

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

    def __init__(self, poles: Sequence[complex], n_zeros: int, omega: Any = None):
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
        """``q_i(j w) / D(j w)``, shape (n_w, n_zeros + 1)."""
        s = 1j * np.asarray(omega, dtype=float)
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
        for spec, m, wl, dl in zip(prob.specs, pool.applies, pool.weight_log, pool.delta_db):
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
            N = {"1": np.ones_like(L), "P": data.P, "L": L, "G": np.broadcast_to(G[:, None], L.shape)}[spec.numerator]
            W = np.exp(wl if np.ndim(wl) == 2 else wl[:, None])
            M = DB * (np.log(np.abs(N)) - np.log(np.abs(d)) - np.log(W))
            M = np.where(m[:, None], M, np.nan)
            viol = np.abs(N) / (W * 10 ** (-backoff_db / 20) * np.abs(d)) - 1.0
            out.append({"margin": M, "viol": np.where(m[:, None], viol, np.nan)})
    return out


def _worst(rows: list[dict], key: str) -> float:
    vals = [np.nanmax(r[key]) for r in rows if np.any(np.isfinite(r[key]))]
    return float(max(vals)) if vals else -math.inf


# ----------------------------------------------------------------------------- checks
def _stability_rows(prob: DesignProblem) -> list | None:
    """(num, den, delay) of every template plant with a rational model (None: no models)."""
    models = prob.templates.models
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
    if np.any(z.real >= 0) or np.any(np.abs(z) < zero_range[0]) or np.any(np.abs(z) > zero_range[1]):
        return False
    cplx = z[np.abs(z.imag) > 1e-6 * np.abs(z)]
    return bool(np.all(-cplx.real / np.abs(cplx) >= damping_min - 1e-9)) if cplx.size else True


# ----------------------------------------------------------------------------- one step
def _step(data: _Pool, y0: np.ndarray, rows0: list[dict], active: list, rho: float, phase1: bool,
          backoff_db: float, zero_max: float = math.inf) -> tuple[np.ndarray | None, str]:
    """One convex programme around ``y0``: returns the new point (or None) and the solver status."""
    prob = data.prob
    pool = prob.pool
    nb = y0.size
    y = cp.Variable(nb)
    s = cp.Variable() if phase1 else None
    cons = []
    beta = 10 ** (-backoff_db / 20)
    Phi, P = data.Phi, data.P
    L0 = P * (Phi @ y0)[:, None]
    for spec, m, wl, dl, r0, act in zip(prob.specs, pool.applies, pool.weight_log, pool.delta_db, rows0, active):
        if isinstance(spec, Tracking):
            fi = np.flatnonzero(m)
            if fi.size == 0:
                continue
            fr, pk = np.repeat(fi, pool.n_plants), np.tile(np.arange(pool.n_plants), fi.size)
            a = P[fr, pk][:, None] * Phi[fr]                            # dL/dy
            l0 = L0[fr, pk]
            g = DB * np.real(a / (l0 * (1 + l0))[:, None])              # d 20log10|T| / dy
            t0 = r0["t"][fr, pk]
            tl = t0 - g @ y0 + g @ y
            tmax, tmin = cp.Variable(fi.size), cp.Variable(fi.size)
            sel = np.repeat(np.arange(fi.size), pool.n_plants)
            cons += [tl <= tmax[sel], tl >= tmin[sel]]
            sc = tracking_scale(dl[fi])
            lhs = cp.multiply(sc, tmax - tmin - dl[fi] + tracking_backoff(backoff_db, dl[fi]))
            cons.append(lhs <= (s if phase1 else 0.0))
            continue
        fr, pk = np.nonzero(act & m[:, None])
        if fr.size == 0:
            continue
        a = P[fr, pk][:, None] * Phi[fr]                                # L = a y
        d0 = 1.0 + L0[fr, pk]
        u0 = d0 / np.abs(d0)
        W = beta * np.exp(wl[fr] if np.ndim(wl) == 1 else wl[fr, pk])
        norm = W * np.abs(d0)                                           # row scaling
        # W Re(conj(u0) (1 + L)) / norm
        rhs = cp.multiply(W / norm, np.real(np.conj(u0)) + np.real(np.conj(u0)[:, None] * a) @ y)
        slack = s if phase1 else 0.0
        if spec.numerator in ("1", "P"):
            nval = np.ones(fr.size) if spec.numerator == "1" else np.abs(P[fr, pk])
            cons.append(nval / norm <= rhs + slack)
        else:
            A = a if spec.numerator == "L" else Phi[fr]
            disk = (spec.numerator == "L") & (W < 1.0)
            tang = ~disk
            if np.any(tang):
                rhs_t = rhs if tang.all() else cp.multiply(
                    W[tang] / norm[tang], np.real(np.conj(u0[tang])) + np.real(np.conj(u0[tang])[:, None] * a[tang]) @ y)
                Ar, Ai = np.real(A[tang]) / norm[tang, None], np.imag(A[tang]) / norm[tang, None]
                X = cp.hstack([cp.reshape(Ar @ y, (int(tang.sum()), 1), order="C"),
                               cp.reshape(Ai @ y, (int(tang.sum()), 1), order="C")])
                cons.append(cp.SOC(rhs_t + slack, X, axis=1))
            if np.any(disk):
                # |L| <= W |1 + L| with W < 1  <=>  |L - c| <= R, c = W^2 / (1 - W^2), R = W / (1 - W^2): exact
                Wd = W[disk]
                c, R = Wd ** 2 / (1 - Wd ** 2), Wd / (1 - Wd ** 2)
                Ad = a[disk]
                Xr = cp.multiply(1 / R, np.real(Ad) @ y - c)
                Xi = cp.multiply(1 / R, np.imag(Ad) @ y)
                k = int(disk.sum())
                X = cp.hstack([cp.reshape(Xr, (k, 1), order="C"), cp.reshape(Xi, (k, 1), order="C")])
                cons.append(cp.SOC(np.ones(k) + slack, X, axis=1))
    # trust region: |G - G0| <= rho |G0| at every pool frequency
    G0 = Phi @ y0
    keep = np.abs(G0) > 0
    Tr = Phi[keep] / np.abs(G0[keep])[:, None]
    dy = y - y0
    X = cp.hstack([cp.reshape(np.real(Tr) @ dy, (int(keep.sum()), 1), order="C"),
                   cp.reshape(np.imag(Tr) @ dy, (int(keep.sum()), 1), order="C")])
    cons.append(cp.SOC(np.full(int(keep.sum()), rho), X, axis=1))
    cons.append(y[-1] >= 1e-6 * y0[-1])
    nz = data.basis.n_zeros
    if nz >= 1 and math.isfinite(zero_max):
        # sum of the zeros' magnitudes-with-sign (c_{nz-1} / c_nz) <= nz * zero_max: linear, a necessary
        # condition of the root range that keeps k_hf from being lowered by a zero escaping upwards
        Mnum = np.stack([data.basis.numerator(e) for e in np.eye(nb)], axis=1)   # num = Mnum @ y
        cons.append(Mnum[1] @ y <= nz * zero_max * (Mnum[0] @ y))
    if phase1:
        cons.append(s >= -0.05)
        objective = cp.Minimize(s)
    else:
        objective = cp.Minimize(y[-1] / y0[-1])
    pr = cp.Problem(objective, cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # inaccurate solutions are rejected below
            pr.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return None, f"solver error: {exc}"
    # an inaccurate solution is only a proposal like any other: the acceptance test measures it
    if pr.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or y.value is None or not np.all(np.isfinite(y.value)):
        return None, str(pr.status)
    return np.asarray(y.value, float), pr.status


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
    for _, y in keyed:          # the first stable, minimum-phase one in that order (rows miss instability)
        _, _, _, mr, mp = measure(y)
        if mr < -sigma and mp:
            return y
    return np.asarray(y0, float)


def scp(prob: DesignProblem, basis: FixedPoleBasis, y0: np.ndarray, *, options: ConvexOptions | None = None,
        backoff_db: float = 1e-2, deadline: float | None = None, zero_range: tuple | None = None,
        repair_start: bool = False) -> ScpOutcome:
    """Sequential convex programming for ``k_hf`` with the poles of ``basis`` fixed, from ``y0``.

    ``y0`` must give stable closed loops for every template plant with a rational model (the start
    is rejected otherwise, unless ``repair_start``: then the start scan looks for a valid one,
    as the pole search needs after moving a pole). Phase 1 (while some row is violated) minimizes the largest violation;
    phase 2 minimizes ``k_hf``; each accepted iterate is stable, minimum phase and (phase 2) meets
    every pool row with its backoff.
    """
    o = options or ConvexOptions()
    t0 = time.perf_counter()
    data = _Pool(prob, basis)
    srows = _stability_rows(prob)
    sigma = float(prob.stability_margin)
    damping_min = 0.05
    zero_range = (0.0, math.inf) if zero_range is None else zero_range

    def measure(y: np.ndarray) -> tuple:
        rows = _rows(data, y, backoff_db)
        num = basis.numerator(y)
        mr = closed_loop_max_real(srows, num, basis.den) if srows else -math.inf
        return rows, _worst(rows, "viol"), _worst(rows, "margin"), mr, _minimum_phase(num, damping_min, zero_range)

    _, _, _, mr0, mp0 = measure(np.asarray(y0, float))
    if o.gain_scan and ((mr0 < -sigma and mp0) or repair_start):   # else an invalid start is refused below
        y = _gain_scan(measure, lambda v: _worst(_rows(data, v, backoff_db), "viol"), basis,
                       np.asarray(y0, float), sigma, getattr(prob, "omega_band", None))
    else:
        y = np.asarray(y0, float)
    rows, merit, worst, mr, mp = measure(y)
    history = [Iterate(y.copy(), 1 if merit > 0 else 2, True, "start", basis.hf_gain(y), worst, merit, mr, o.rho0)]
    if not (mr < -sigma) or not mp:
        why = "the start is not stable" if not mr < -sigma else "the start is not minimum phase"
        return ScpOutcome(basis, y, False, False, basis.hf_gain(y), worst, mr, history,
                          time.perf_counter() - t0, 0, why)
    active = [np.isfinite(r["margin"]) & (r["margin"] > o.active_db) for r in rows]
    rho, n_prog, converged, message = o.rho0, 0, False, "max_iter SCP steps"
    small = 0
    for _ in range(o.max_iter):
        if deadline is not None and time.perf_counter() >= deadline:
            message = "time limit"
            break
        phase1 = merit > o.merit_tol
        yn, status = _step(data, y, rows, active, rho, phase1, backoff_db, zero_range[1])
        n_prog += 1
        if yn is None:
            history.append(Iterate(y.copy(), 1 if phase1 else 2, False, f"programme {status}", basis.hf_gain(y),
                                   worst, merit, mr, rho))
            rho *= 0.5
            if rho < o.rho_min:
                message = f"trust region below {o.rho_min:g} (last programme: {status})"
                converged = not phase1
                break
            continue
        rn, meritn, worstn, mrn, mpn = measure(yn)
        if phase1:
            ok_rows = meritn < merit - 1e-9
        else:
            ok_rows = meritn <= o.merit_tol
        stable = mrn < -sigma
        accepted = bool(ok_rows and stable and mpn)
        reason = "accepted" if accepted else ", ".join(w for w, bad in (
            ("rows", not ok_rows), ("unstable", not stable), ("non-minimum-phase", not mpn)) if bad)
        history.append(Iterate(yn.copy(), 1 if phase1 else 2, accepted, reason, basis.hf_gain(yn), worstn, meritn,
                               mrn, rho))
        if not accepted:
            # rows outside the programme that the step violated join it (no shrink for those)
            grew = False
            if not ok_rows:
                for i, r in enumerate(rn):
                    if "t" in r:
                        continue
                    new = np.isfinite(r["viol"]) & (r["viol"] > -1e-3) & ~active[i]
                    if new.any():
                        active[i] |= new
                        grew = True
            if not grew:
                rho *= 0.5
            if rho < o.rho_min:
                message = f"trust region below {o.rho_min:g}"
                converged = not phase1
                break
            continue
        dec = (basis.hf_gain(y) - basis.hf_gain(yn)) / basis.hf_gain(y)
        y, rows, merit, worst, mr = yn, rn, meritn, worstn, mrn
        for i, r in enumerate(rows):
            active[i] |= np.isfinite(r["margin"]) & (r["margin"] > o.active_db)
        rho = min(o.rho_max, rho * 2.0)
        if not phase1 and merit <= o.merit_tol and dec < o.tol:
            small += 1
            if small >= 2:
                converged, message = True, "converged"
                break
        else:
            small = 0
    feasible = merit <= o.merit_tol and mr < -sigma
    return ScpOutcome(basis, y, feasible, converged and feasible, basis.hf_gain(y), worst, mr, history,
                      time.perf_counter() - t0, n_prog, message)


# ----------------------------------------------------------------------------- mapping
def to_structure(num: np.ndarray, den: np.ndarray, integrators: int = 0) -> tuple[ControllerStructure, np.ndarray]:
    """The :class:`ControllerStructure` variant (real/complex split of the roots) and its parameters
    for ``num / den`` (stable, minimum phase; raises :class:`InputError` otherwise)."""
    import control

    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    z = np.roots(num) if num.size > 1 else np.zeros(0)
    p = np.roots(den) if den.size > 1 else np.zeros(0)
    tolp = 1e-9 * max(1.0, float(np.max(np.abs(p)))) if p.size else 0.0
    p = p[np.abs(p) > tolp]
    zp = int(np.sum(z.imag > 1e-6 * np.abs(z))) if z.size else 0
    pp = int(np.sum(p.imag > 1e-6 * np.abs(p))) if p.size else 0
    st = ControllerStructure(num.size - 1, den.size - 1 - integrators, integrators, True, zp, pp)
    return st, st.from_tf(control.tf(num, den))


def _basis_of(num: np.ndarray, den: np.ndarray, n_zeros: int, omega: np.ndarray) -> tuple[FixedPoleBasis, np.ndarray]:
    den = np.asarray(den, float)
    b = FixedPoleBasis(np.roots(den / den[0]) if den.size > 1 else [], n_zeros, omega)
    return b, b.coefficients_of(np.asarray(num, float) / den[0])


# ----------------------------------------------------------------------------- the backend
def zero_range(settings: Any, prob: DesignProblem) -> tuple[float, float]:
    """Zero magnitudes allowed (rad/s): the ``root_range`` of the IPOPT backend times the design band."""
    lo, hi = prob.omega_band
    return lo * settings.root_range[0], hi * settings.root_range[1]


def _candidate(ctx: RunContext, templates: Any, specs: Sequence[Spec], pool: Any, stability: bool,
               out: ScpOutcome, integrators: int, what: str) -> Candidate | None:
    """An SCP outcome as a candidate of the synthesis (its structure variant's problem).

    An infeasible outcome (the least violation phase 1 reached) is a candidate
    with status ``"infeasible"``: never verified or returned as a design, it
    lets the result name the binding spec and frequency instead of saying that
    no solver ran."""
    try:
        st, x = to_structure(out.num, out.den, integrators)
    except InputError:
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


def convex_multistart(ctx: RunContext, problems: list[DesignProblem], warm_start: Any = None) -> list[Candidate]:
    """The convex backend's candidates: one SCP per pole placement, then the pole search from the best."""
    from .starts import scored_starts

    s = ctx.settings
    o = ConvexOptions.from_mapping(s.convex)
    if s.objective != "hf_gain":
        raise InputError(f"backend='convex' minimizes hf_gain only, not {s.objective!r}")
    base = problems[0]
    st = base.structure
    real = ControllerStructure(st.zeros, st.poles, st.integrators, complex_pairs=False)
    with ctx.timed("build_s"):
        rprob = DesignProblem(base.templates, base.specs, real, s.objective, pool=base.pool, stability=base.stability)
        starts = []
        if warm_start is not None:
            num = np.asarray(warm_start.num[0][0], float)
            den = np.asarray(warm_start.den[0][0], float)
            if np.trim_zeros(den, "f").size - 1 == st.poles + st.integrators and \
                    np.trim_zeros(num, "f").size - 1 <= st.zeros:
                starts.append(("warm start", num / den[0], den / den[0]))
        # the deterministic starts of every real/complex split (pole pairs too: Example 2's 1/2
        # optimum has poles -597 +- 590j), best scores first over all splits
        scored = []
        for pr in problems:
            for unstable, score, x in scored_starts(pr)[:o.placements]:
                if not unstable:
                    scored.append((float(score), pr.structure, x))
            scored += _high_placements(pr)
        if not scored:
            scored = [(float(sc), real, x) for un, sc, x in scored_starts(rprob)[:o.placements] if not un]
        scored.sort(key=lambda it: it[0])
        for label, num, den in _presolved_placements(ctx, problems, o.presolved):
            starts.append((label, num, den))
        for _, stv, x in scored[:o.placements]:
            num, den = stv.polynomials(x)
            poles = np.sort_complex(np.roots(den))
            starts.append((f"poles {np.round(poles, 3).tolist()}", num, den))
    omega = base.pool.omega
    outcomes: list[Candidate] = []
    runs: list[ScpOutcome] = []
    for what, num, den in starts:
        if ctx.out_of_time(f"the convex run from {what}"):
            break
        ctx.doing(f"convex SCP from {what}")
        with ctx.timed("solve_s"):
            b, y0 = _basis_of(num, den, st.zeros, omega)
            out = scp(rprob, b, y0, options=o, backoff_db=s.backoff_db, deadline=ctx.deadline,
                      zero_range=zero_range(s, rprob))
        ctx.n_starts += 1
        ctx.n_solves += out.n_programs
        ctx.rounds += len(out.history) - 1
        runs.append(out)
        c = _candidate(ctx, base.templates, base.specs, base.pool, base.stability, out, st.integrators, what)
        ctx.say(f"convex SCP from {what}: {out.message}, " +
                (f"k_hf {out.hf_gain:.5g}" if out.feasible else "no feasible point") + f" ({out.n_programs} SOCPs)")
        if c is not None:
            outcomes.append(c)
            ctx.note_objective(c.outcome.objective)
    if o.pole_search and runs:
        best = min(runs, key=_key)          # the least violation when no run is feasible (phase 1)
        best = pole_search(ctx, rprob, best, o)
        c = _candidate(ctx, base.templates, base.specs, base.pool, base.stability, best, st.integrators,
                       "pole search")
        if c is not None:
            outcomes.append(c)
            ctx.note_objective(c.outcome.objective)
    return outcomes


def _merit_of(out: ScpOutcome) -> float:
    """The violation of the run's last accepted iterate (0 when feasible)."""
    acc = [h for h in out.history if h.accepted]
    return 0.0 if out.feasible else (float(acc[-1].merit) if acc else math.inf)


def _key(out: ScpOutcome) -> tuple:
    """Feasible designs by ``k_hf``, after every infeasible one ranked by its violation."""
    return (0, out.hf_gain) if out.feasible else (1, _merit_of(out))


def _pole_groups(poles: np.ndarray) -> list[np.ndarray]:
    """Indices of each real pole and each conjugate pair (a pair moves together, damping kept)."""
    poles = np.asarray(poles, complex)
    used, groups = set(), []
    for i, p in enumerate(poles):
        if i in used:
            continue
        if abs(p.imag) > 1e-9 * max(1.0, abs(p)):
            j = int(np.argmin(np.abs(poles - np.conj(p)) + np.array([math.inf if k in used or k == i else 0.0
                                                                         for k in range(poles.size)])))
            used |= {i, j}
            groups.append(np.array([i, j]))
        else:
            used.add(i)
            groups.append(np.array([i]))
    return groups


def pole_search(ctx: RunContext, prob: DesignProblem, best: ScpOutcome, o: ConvexOptions) -> ScpOutcome:
    """Coordinate search over the log magnitudes of the fixed poles (a pair's magnitude, its damping
    kept): each real pole or pair moved up and down by each factor of ``pole_factors``, the SCP re-run
    from the current numerator; a move is kept when it ranks better (:func:`_key`): less violation
    while no design is feasible (phase 1 moves the poles too), then a lower ``k_hf``."""
    s = ctx.settings
    omega = prob.pool.omega
    lo, hi = s.root_bounds(prob)
    pmin, pmax = float(np.exp(lo[-1])), float(np.exp(hi[-1]))
    n_zeros = best.basis.n_zeros
    for f in o.pole_factors:
        improved = True
        while improved:
            improved = False
            poles = np.asarray(best.basis.poles, complex)
            for g in _pole_groups(poles):
                if abs(poles[g[0]]) == 0:
                    continue
                for mult in (f, 1.0 / f):
                    if ctx.out_of_time("the convex pole search"):
                        return best
                    trial = poles.copy()
                    trial[g] = poles[g] * mult
                    if not (pmin <= abs(trial[g[0]]) <= pmax):
                        continue
                    ctx.doing(f"convex pole search: |p| = {abs(poles[g[0]]):.4g} x {mult:.3g}")
                    with ctx.timed("solve_s"):
                        b = FixedPoleBasis(trial, n_zeros, omega)
                        y0 = b.coefficients_of(best.num)
                        out = scp(prob, b, y0, options=o, backoff_db=s.backoff_db, deadline=ctx.deadline,
                                  zero_range=zero_range(s, prob), repair_start=True)
                    ctx.n_solves += out.n_programs
                    ctx.rounds += len(out.history) - 1
                    kb, ko = _key(best), _key(out)
                    if ko[0] < kb[0] or (ko[0] == kb[0] and ko[1] < kb[1] * (1 - o.tol)):
                        ctx.say(f"convex pole search: |p| {abs(trial[g[0]]):.4g} -> " +
                                (f"k_hf {out.hf_gain:.5g}" if out.feasible else f"violation {ko[1]:.3g}"))
                        best, improved = out, True
                        break
                if improved:
                    break
    return best


def convex_resolve(ctx: RunContext, trial: Any) -> bool:
    """Re-solve a refined problem (:func:`qftopt.synthesis.refine.refine`) by SCP with the
    candidate's poles fixed, from its numerator (phase 1 first when it violates the new rows)."""
    s = ctx.settings
    o = ConvexOptions.from_mapping(s.convex)
    prob = trial.problem
    num, den = prob.structure.polynomials(trial.x)
    ctx.doing(f"refinement {ctx.refinements}: convex SCP")
    with ctx.timed("solve_s"):
        b, y0 = _basis_of(num, den, prob.structure.zeros, prob.pool.omega)
        out = scp(prob, b, y0, options=o, backoff_db=s.backoff_db, deadline=ctx.deadline,
                      zero_range=zero_range(s, prob))
    ctx.n_solves += out.n_programs
    c = _candidate(ctx, prob.templates, prob.specs, prob.pool, prob.stability, out, prob.structure.integrators,
                   "refinement")
    if c is None or not out.feasible:      # an infeasible re-solve is a failed refinement, never the new trial
        ctx.refine_failures.append(f"with the counterexamples added, the convex SCP found no feasible point "
                                   f"with the candidate's poles ({out.message})")
        return False
    trial.problem, trial.x, trial.status, trial.objective = c.problem, c.outcome.x, c.outcome.status, \
        c.outcome.objective
    ctx.note_objective(trial.objective)
    return True
