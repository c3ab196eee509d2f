"""An independent brute-force checker of a QFT design (numpy only).

Nothing here uses qftopt: no verification, no spec margin functions, no bounds,
no plant or template code.  A design is checked from the textbook definitions
on a very wide frequency grid and a dense set of plants of the parameter box:

* plants: a rational model given by coefficient functions of the parameters
  (:class:`BrutePlant`), with an optional pure delay;
* frequencies: a log grid (default 1e-5 to 1e6 rad/s, 300 points a decade),
  the exact limit omega = 0 (from the polynomials: integrators are handled
  exactly), the limit omega -> inf (from the leading coefficients), a linear
  grid where a delay makes the phase turn fast, and, for the worst points of
  each spec, a local zoom over (log omega, parameters) that stays in the box;
* parameters: an interior grid (``points`` per axis) and every edge of the box
  sampled with ``edge_points`` points;
* stability: the roots of ``n_G n_P + d_G d_P`` of every plant of the set
  (companion-matrix eigenvalues, vectorized); with a delay, of the
  characteristic polynomial with a diagonal Padé approximant of order
  ``pade_order`` (an approximation, and said so in ``notes``).

Closed-loop functions are evaluated as ratios of polynomials, e.g.
``T = n_G n_P e / (d_G d_P + n_G n_P e)`` with ``e = exp(-tau s)``, so that
``omega = 0`` with integrators in the loop is exact.

Margins are in dB, positive = violated: ``20 log10(|N/(1+L)| / bound)`` for
the closed-loop specs, ``20 log10(max_k |T_k| / min_k |T_k|) - 20
log10(|Tu| / |Tl|)`` for the tracking spread.

Examples
--------
>>> plant = BrutePlant(num=lambda k: [k], den=lambda k: [1.0, 1.0], parameters={"k": (1.0, 2.0)})
>>> res = brute_check(plant, [BruteSpec("sensitivity", 2.0)], ([1.0], [1.0]))
>>> res.stable, round(res.margin("sensitivity"), 3)        # |S| <= 1 < 2: -6.02 dB at omega -> inf
(True, -6.021)
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

__all__ = ["BrutePlant", "BruteSpec", "BruteTracking", "SpecWorst", "BruteResult", "brute_check",
           "parameter_set", "pade", "default_points"]

KINDS = ("robust_stability", "sensitivity", "input_disturbance", "control_effort")


# ----------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class BrutePlant:
    """A rational plant ``num(s)/den(s) * exp(-delay s)`` over a parameter box.

    Parameters
    ----------
    num, den : callable
        ``num(**params)`` returns the numerator coefficients, highest power
        first; each coefficient is a number or an array broadcasting with the
        parameter arrays it is given.
    parameters : mapping
        ``{name: (lo, hi)}`` (``lo == hi``: a fixed value; a number is accepted).
    delay : float, str or None
        A pure delay in seconds, or the name of the parameter that is the delay
        (that parameter is not passed to ``num``/``den``).
    """

    num: Callable[..., Sequence[Any]]
    den: Callable[..., Sequence[Any]]
    parameters: Mapping[str, Any] = field(default_factory=dict)
    delay: float | str | None = None

    def box(self) -> dict[str, tuple[float, float]]:
        out = {}
        for k, v in self.parameters.items():
            lo, hi = (float(v), float(v)) if np.isscalar(v) else (float(v[0]), float(v[1]))
            out[k] = (lo, hi)
        return out

    def rational_names(self) -> list[str]:
        return [k for k in self.box() if k != self.delay]


@dataclass(frozen=True)
class BruteSpec:
    """A closed-loop bound ``|N/(1+L)| <= bound`` (linear) on ``band`` (rad/s; None: all of [0, inf])."""

    kind: str
    bound: float
    band: tuple[float, float] | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown kind {self.kind!r}")


@dataclass(frozen=True)
class BruteTracking:
    """Tracking spread ``max_k |T_k| / min_k |T_k| <= |Tu| / |Tl|`` on ``band``.

    ``lower``/``upper`` are ``(num, den)`` coefficient lists, highest power first.

    >>> plant = BrutePlant(lambda k: [k], lambda k: [1.0, 1.0], {"k": (1.0, 2.0)})
    >>> res = brute_check(plant, [BruteTracking(([1], [1]), ([2], [1]), band=(0.1, 10))], ([1.0], [1.0]))
    >>> round(res.margin("tracking"), 4)     # 20 log10(2 |10j+2| / |10j+3|) - 20 log10 2, at 10 rad/s
    -0.2039
    """

    lower: tuple[Sequence[float], Sequence[float]]
    upper: tuple[Sequence[float], Sequence[float]]
    band: tuple[float, float] | None = None
    kind: str = "tracking"


@dataclass
class SpecWorst:
    """The worst point found for one spec."""

    kind: str
    margin_db: float
    omega: float                      # rad/s; 0.0 for DC, inf for the limit omega -> inf
    params: dict                      # the plant (tracking: the plant of largest |T|)
    source: str                       # "grid", "dc", "inf", "refined"
    params_low: dict | None = None    # tracking: the plant of smallest |T|
    design_ok: bool | None = None

    def __repr__(self) -> str:
        p = ", ".join(f"{k}={v:.5g}" for k, v in self.params.items())
        return f"SpecWorst({self.kind}: {self.margin_db:+.4f} dB at omega={self.omega:.6g} [{self.source}], {p})"


@dataclass
class BruteResult:
    specs: list[SpecWorst]
    stable: bool | None
    max_real_pole: float
    worst_pole_params: dict
    n_unstable: int
    n_plants: int
    n_omega: int
    notes: list[str]

    def margin(self, kind: str) -> float:
        """Worst margin (dB) of the first spec of that kind."""
        return self.spec(kind).margin_db

    def spec(self, kind: str) -> SpecWorst:
        for s in self.specs:
            if s.kind == kind:
                return s
        raise KeyError(kind)

    @property
    def worst_margin_db(self) -> float:
        return max((s.margin_db for s in self.specs), default=-math.inf)

    def passes(self, tol_db: float = 1e-3) -> bool:
        return bool(self.worst_margin_db <= tol_db and self.stable is True)


# ----------------------------------------------------------------------------- sets
def default_points(n_uncertain: int) -> int:
    """Interior grid points per uncertain axis (about 400-12000 plants)."""
    return {0: 1, 1: 41, 2: 21, 3: 13, 4: 8, 5: 6}.get(n_uncertain, 4)


def parameter_set(box: Mapping[str, tuple[float, float]], points: int | None = None,
                  edge_points: int = 50) -> dict[str, np.ndarray]:
    """Interior grid with ``points`` per uncertain axis plus every box edge with ``edge_points`` points.

    >>> ps = parameter_set({"k": (1, 2), "a": (0, 1)}, points=3, edge_points=5)
    >>> len(ps["k"])       # 3x3 grid + 4 edges of 5 points, duplicates removed
    17
    """
    names = list(box)
    unc = [k for k in names if box[k][1] > box[k][0]]
    if points is None:
        points = default_points(len(unc))
    if not unc:
        return {k: np.array([box[k][0]]) for k in names}
    axes = {k: np.linspace(box[k][0], box[k][1], points if k in unc else 1) for k in names}
    grid = np.array(list(itertools.product(*[axes[k] for k in names])), dtype=float)
    rows = [grid]
    if edge_points and len(unc) >= 1:
        for k in unc:
            others = [j for j in unc if j != k]
            line = np.linspace(box[k][0], box[k][1], edge_points)
            for corner in itertools.product(*[(box[j][0], box[j][1]) for j in others]):
                blk = np.empty((edge_points, len(names)))
                for c, name in enumerate(names):
                    if name == k:
                        blk[:, c] = line
                    elif name in others:
                        blk[:, c] = corner[others.index(name)]
                    else:
                        blk[:, c] = box[name][0]
                rows.append(blk)
    allp = np.unique(np.round(np.vstack(rows), 12), axis=0)
    return {k: allp[:, i] for i, k in enumerate(names)}


# ----------------------------------------------------------------------------- polynomials
def _coeff_array(fn: Callable, params: Mapping[str, np.ndarray], shape: tuple) -> np.ndarray:
    """Coefficients as an array ``shape + (deg+1,)``, highest power first."""
    cs = fn(**params)
    return np.stack([np.broadcast_to(np.asarray(c, dtype=float), shape) for c in cs], axis=-1)


def _polyval(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Horner over the last axis of ``c`` (broadcast with ``s``)."""
    acc = np.zeros(np.broadcast_shapes(c.shape[:-1], s.shape), dtype=complex)
    for i in range(c.shape[-1]):
        acc = acc * s + c[..., i]
    return acc


def _polymul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of batched polynomials (last axis, highest power first)."""
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    out = np.zeros(shape + (a.shape[-1] + b.shape[-1] - 1,))
    for i in range(a.shape[-1]):
        out[..., i:i + b.shape[-1]] += a[..., i:i + 1] * b
    return out


def _polyadd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = max(a.shape[-1], b.shape[-1])
    pad = lambda x: np.concatenate([np.zeros(x.shape[:-1] + (n - x.shape[-1],)), x], axis=-1)  # noqa: E731
    return pad(a) + pad(b)


def pade(order: int) -> np.ndarray:
    """Coefficients ``c_k`` (k = 0..order) of the diagonal Padé approximant
    ``exp(-x) ~ sum c_k (-x)^k / sum c_k x^k``.

    >>> np.round(pade(1), 3)
    array([1. , 0.5])
    """
    n = order
    return np.array([math.factorial(2 * n - k) * math.factorial(n)
                     / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k)) for k in range(n + 1)])


def _roots_batched(c: np.ndarray, sigma: np.ndarray | None = None) -> np.ndarray:
    """Roots of every row of ``c`` (n, deg+1) via companion-matrix eigenvalues (vectorized).

    ``sigma`` (n,) rescales the variable, ``s = sigma x``, before the eigenvalue
    problem (a Padé factor in ``tau s`` is best solved in ``x = tau s``).
    Leading zeros must have been removed by the caller (rows of one degree).
    """
    c = np.asarray(c, dtype=float)
    n, d1 = c.shape
    d = d1 - 1
    if d <= 0:
        return np.empty((n, 0), complex)
    if sigma is not None:
        c = c * sigma[:, None] ** np.arange(d, -1, -1)[None, :]
    c = c / c[:, :1]
    comp = np.zeros((n, d, d))
    comp[:, 0, :] = -c[:, 1:]
    if d > 1:
        comp[:, np.arange(1, d), np.arange(d - 1)] = 1.0
    r = np.linalg.eigvals(comp)
    return r if sigma is None else r * sigma[:, None]


# ----------------------------------------------------------------------------- evaluation
class _Family:
    """Evaluates the closed loop of a plant family with a fixed controller."""

    def __init__(self, plant: BrutePlant, controller: tuple[Sequence[float], Sequence[float]]):
        self.plant = plant
        self.nG = np.trim_zeros(np.asarray(controller[0], dtype=float), "f")
        self.dG = np.trim_zeros(np.asarray(controller[1], dtype=float), "f")
        if self.nG.size == 0:
            self.nG = np.zeros(1)
        if self.nG.size > self.dG.size:
            raise ValueError("controller must be proper")
        self.box = plant.box()
        self.rnames = plant.rational_names()

    def tau(self, params: Mapping[str, np.ndarray], shape) -> np.ndarray:
        d = self.plant.delay
        if d is None:
            return np.zeros(shape)
        if isinstance(d, str):
            return np.broadcast_to(np.asarray(params[d], dtype=float), shape)
        return np.full(shape, float(d))

    def coeffs(self, params: Mapping[str, np.ndarray], shape) -> tuple[np.ndarray, np.ndarray]:
        rp = {k: params[k] for k in self.rnames}
        return _coeff_array(self.plant.num, rp, shape), _coeff_array(self.plant.den, rp, shape)

    def parts(self, s: np.ndarray, params: Mapping[str, np.ndarray]):
        """(nG, dG, nP e, dP) evaluated at ``s`` broadcast with the parameter arrays."""
        pshape = np.broadcast_shapes(*[np.shape(v) for v in params.values()]) if params else ()
        nPc, dPc = self.coeffs(params, pshape)
        nP = _polyval(nPc, s)
        dP = _polyval(dPc, s)
        tau = self.tau(params, pshape)
        if self.plant.delay is not None:
            nP = nP * np.exp(-tau * s)
        nG = np.polyval(self.nG, s)
        dG = np.polyval(self.dG, s)
        return nG, dG, nP, dP

    def closed_loops(self, s: np.ndarray, params: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``|N/(1+L)|`` of every kind (and |L|) at ``s`` for the parameters (broadcast)."""
        nG, dG, nP, dP = self.parts(s, params)
        char = dG * dP + nG * nP
        with np.errstate(divide="ignore", invalid="ignore"):
            ac = np.abs(char)
            out = {"robust_stability": np.abs(nG * nP) / ac, "sensitivity": np.abs(dG * dP) / ac,
                   "input_disturbance": np.abs(nP * dG) / ac, "control_effort": np.abs(nG * dP) / ac,
                   "loop": np.abs(nG * nP) / np.abs(dG * dP)}
        for k in KINDS:
            out[k] = np.where(np.isnan(out[k]), np.inf, out[k])
        return out

    def limits_inf(self, params: Mapping[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
        """``lim_{omega -> inf}`` (sup over the delay phase) of every closed-loop magnitude."""
        nPc, dPc = self.coeffs(params, (n,))
        nG = np.broadcast_to(self.nG, (n, self.nG.size))
        dG = np.broadcast_to(self.dG, (n, self.dG.size))
        A = _polymul(dG, dPc)            # d_G d_P
        B = _polymul(nG, nPc)            # n_G n_P
        C = _polymul(dG, nPc)            # d_G n_P
        D = _polymul(nG, dPc)            # n_G d_P
        deg = max(A.shape[1], B.shape[1], C.shape[1], D.shape[1])

        A, B, C, D = (_polyadd(x, np.zeros((n, deg))) for x in (A, B, C, D))
        # the effective degree of each plant's characteristic polynomial: its first nonzero coefficient
        tot = np.abs(A) + np.abs(B)
        j = np.argmax(tot > 0, axis=1)
        r = np.arange(n)
        aa, bb, cc, dd = A[r, j], B[r, j], C[r, j], D[r, j]
        if self.plant.delay is not None:
            den = np.abs(aa) - np.abs(bb)       # sup over the phase of exp(-j omega tau)
        else:
            den = np.abs(aa + bb)
        out = {}
        with np.errstate(divide="ignore", invalid="ignore"):
            for k, v in (("robust_stability", bb), ("sensitivity", aa), ("input_disturbance", cc),
                         ("control_effort", dd)):
                v = np.abs(v)
                out[k] = np.where(den > 0, v / np.where(den > 0, den, 1.0), np.where(v == 0, 0.0, np.inf))
        return out

    def char_poly(self, params: Mapping[str, np.ndarray], n: int, pade_order: int):
        """``(d_G d_P, n_G n_P)`` (times the Padé denominator / numerator with a delay), padded alike."""
        nPc, dPc = self.coeffs(params, (n,))
        nG = np.broadcast_to(self.nG, (n, self.nG.size))
        dG = np.broadcast_to(self.dG, (n, self.dG.size))
        A = _polymul(dG, dPc)
        B = _polymul(nG, nPc)
        if self.plant.delay is not None:
            tau = self.tau(params, (n,))
            c = pade(pade_order)
            k = np.arange(pade_order + 1)
            # highest power first: coefficient of s^k is c_k tau^k (den) and c_k (-tau)^k (num)
            pd = (c * tau[:, None] ** k)[:, ::-1]
            pn = (c * (-tau[:, None]) ** k)[:, ::-1]
            A = _polymul(A, pd)
            B = _polymul(B, pn)
        n = max(A.shape[1], B.shape[1])
        pad = lambda x: np.concatenate([np.zeros((x.shape[0], n - x.shape[1])), x], axis=1)  # noqa: E731
        return pad(A), pad(B)


def _log_grid(lo: float, hi: float, per_decade: int) -> np.ndarray:
    n = int(round(per_decade * math.log10(hi / lo))) + 1
    return np.logspace(math.log10(lo), math.log10(hi), n)


def _in_band(omega: np.ndarray, band) -> np.ndarray:
    if band is None:
        return np.ones(omega.shape, bool)
    lo, hi = band
    return (omega >= lo * (1 - 1e-9)) & (omega <= hi * (1 + 1e-9))


def _tf_mag(nd, omega: np.ndarray) -> np.ndarray:
    num, den = nd
    s = 1j * omega
    return np.abs(np.polyval(np.asarray(num, float), s) / np.polyval(np.asarray(den, float), s))


# ----------------------------------------------------------------------------- the check
def brute_check(plant: BrutePlant, specs: Sequence[BruteSpec | BruteTracking],
                controller: tuple[Sequence[float], Sequence[float]], *,
                omega: Sequence[float] | None = None, omega_range: tuple[float, float] = (1e-5, 1e6),
                per_decade: int = 300, points: int | None = None, edge_points: int = 50,
                params: Mapping[str, Sequence[float]] | None = None, stability: bool = True,
                pade_order: int = 10, refine: bool = True, limits: bool = True,
                chunk: int = 2_000_000, top: int = 10) -> BruteResult:
    """Worst margin of every spec over a wide grid and a dense plant set; closed-loop stability.

    Parameters
    ----------
    plant : BrutePlant
    specs : list of BruteSpec / BruteTracking
    controller : (num, den)
        Coefficients, highest power first.
    omega : array_like, optional
        Use exactly these frequencies (rad/s): no DC / infinite limit, no
        delay refinement, no resonance frequencies and no zoom (e.g. to check
        the design frequencies only).
    omega_range, per_decade
        The log grid otherwise (DC and the infinite limit are added).
    points, edge_points
        Interior grid points per uncertain axis (default :func:`default_points`)
        and points on every box edge (0: no edges).
    params : mapping, optional
        An explicit plant set ``{name: array}`` (all the same length) instead of
        the grid; the zoom then stays on those plants (frequency only).
    stability : bool
        Compute the closed-loop poles of every plant of the set.  Their
        lightly damped frequencies are also evaluated for every plant.
    refine : bool
        Zoom over (log omega, parameters) from the worst points found.
    chunk : int
        Frequencies x plants evaluated at once.
    top : int
        Starting points of the zoom per spec.
    """
    fam = _Family(plant, controller)
    box = fam.box
    names = list(box)
    unc = [k for k in names if box[k][1] > box[k][0]]
    notes: list[str] = []
    explicit_params = params is not None
    if explicit_params:
        pset = {k: np.atleast_1d(np.asarray(params[k], dtype=float)) for k in names}
    else:
        pset = parameter_set(box, points, edge_points)
    n_pl = len(next(iter(pset.values()))) if names else 1
    npts = points if points is not None else default_points(len(unc))

    explicit_omega = omega is not None
    if explicit_omega:
        om = np.sort(np.atleast_1d(np.asarray(omega, dtype=float)))
    else:
        ends = [e for sp in specs if sp.band is not None for e in sp.band if 0 < e < math.inf]
        om = np.unique(np.concatenate([[0.0], _log_grid(omega_range[0], omega_range[1], per_decade), ends]))
    # delay: a linear grid where the phase turns fast and the loop is not negligible
    if plant.delay is not None and not explicit_omega:
        tmax = float(np.max(fam.tau(pset, (n_pl,))))
        if tmax > 0:
            Lmax = _reduce_max_loop(fam, om, pset, n_pl, chunk)
            big = np.flatnonzero(Lmax >= 0.02)
            if big.size:
                w_hi = float(om[big[-1]]) * 1.5
                step = 0.02 / tmax
                w_lo = min(w_hi, 0.1 / tmax)
                n_lin = int(min(200_000, math.ceil((w_hi - w_lo) / step) + 1))
                if n_lin > 1:
                    om = np.unique(np.concatenate([om, np.linspace(w_lo, w_hi, n_lin)]))
                    notes.append(f"delay: {n_lin} linear points in [{w_lo:.3g}, {w_hi:.3g}] rad/s "
                                 f"(phase step <= 0.02 rad)")
    n_om = om.size

    def pdict(i: int) -> dict:
        return {k: float(pset[k][i]) for k in names}

    # --- stability of every plant of the set (first: its resonances feed the candidates)
    stable, mrp, wpp, n_unst, roots = None, math.nan, {}, 0, None
    if stability:
        if plant.delay is not None:
            notes.append(f"stability of delayed plants from a Padé approximant of order {pade_order}")
        A, B = fam.char_poly(pset, n_pl, pade_order)
        cp = A + B
        ref = np.abs(A[:, 0]) + np.abs(B[:, 0])
        if np.any(ref == 0):
            raise ValueError("the degree of d_G d_P + n_G n_P drops for some plants: not supported")
        # ill-posed (1 + L(inf) = 0): the leading coefficient cancels
        ill = np.abs(cp[:, 0]) <= 1e-12 * ref
        cp = np.where(ill[:, None], np.concatenate([np.ones((n_pl, 1)), cp[:, 1:]], axis=1), cp)
        taus = fam.tau(pset, (n_pl,))
        sigma = np.where(taus > 0, 1.0 / np.where(taus > 0, taus, 1.0), 1.0) if plant.delay is not None else None
        roots = _roots_batched(cp, sigma)
        re = np.max(roots.real, axis=1) if roots.shape[1] else np.full(n_pl, -np.inf)
        re = np.where(ill, np.inf, re)
        i = int(np.argmax(re))
        mrp, wpp = float(re[i]), pdict(i)
        n_unst = int(np.count_nonzero(re >= 0))
        stable = n_unst == 0

    closed = [sp for sp in specs if sp.kind in KINDS]
    tracks = [sp for sp in specs if sp.kind == "tracking"]
    masks = {id(sp): _in_band(om, sp.band) for sp in specs}
    logW = {id(sp): 20 * math.log10(sp.bound) for sp in closed}
    cand: dict[int, list] = {id(sp): [] for sp in closed}   # (margin, omega, plant index)
    tmaxv = {id(sp): np.full(n_om, -np.inf) for sp in tracks}
    tminv = {id(sp): np.full(n_om, np.inf) for sp in tracks}
    tmaxi = {id(sp): np.zeros(n_om, int) for sp in tracks}
    tmini = {id(sp): np.zeros(n_om, int) for sp in tracks}

    # --- grid pass (chunks of plants, vectorized)
    per = max(1, chunk // max(1, n_om))
    for start in range(0, n_pl, per):
        idx = np.arange(start, min(n_pl, start + per))
        pp = {k: v[idx][None, :] for k, v in pset.items()}
        cl = fam.closed_loops(1j * om[:, None], pp)
        for sp in closed:
            with np.errstate(divide="ignore"):
                m = 20 * np.log10(cl[sp.kind]) - logW[id(sp)]
            m[~masks[id(sp)]] = -np.inf
            cand[id(sp)].extend((a, float(om[b]), c) for a, b, c in _top_local_maxima(m, idx, top))
        if tracks:
            T = cl["robust_stability"]
            r = np.arange(n_om)
            for sp in tracks:
                for arg, vals, inds, better in ((np.argmax, tmaxv, tmaxi, np.greater),
                                                (np.argmin, tminv, tmini, np.less)):
                    j = arg(T, axis=1)
                    v = T[r, j]
                    upd = better(v, vals[id(sp)])
                    vals[id(sp)][upd] = v[upd]
                    inds[id(sp)][upd] = idx[j[upd]]

    # --- every plant at the frequencies of its lightly damped closed-loop poles
    if roots is not None and roots.shape[1] and not explicit_omega and closed:
        wr = np.abs(roots.imag)
        zeta = -roots.real / np.maximum(np.abs(roots), 1e-300)
        sel = (wr > 0) & (zeta < 0.3) & (zeta > 0)
        ip, jr = np.nonzero(sel)
        if ip.size:
            w0 = wr[ip, jr]
            dz = zeta[ip, jr]
            offs = np.array([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0])
            ww = (w0[:, None] * (1 + dz[:, None] * offs[None, :])).ravel()
            pi = np.repeat(ip, offs.size)
            pp = {k: v[pi] for k, v in pset.items()}
            cl = fam.closed_loops(1j * ww, pp)
            for sp in closed:
                with np.errstate(divide="ignore"):
                    m = 20 * np.log10(cl[sp.kind]) - logW[id(sp)]
                m[~_in_band(ww, sp.band)] = -np.inf
                for t in np.argsort(-m)[:top]:
                    if np.isfinite(m[t]):
                        cand[id(sp)].append((float(m[t]), float(ww[t]), int(pi[t])))

    results: list[SpecWorst] = []
    for sp in specs:
        if sp.kind == "tracking":
            mk = masks[id(sp)] & (om > 0)
            w = np.where(om > 0, om, 1.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                spread = 20 * np.log10(tmaxv[id(sp)] / tminv[id(sp)])
                delta = 20 * np.log10(_tf_mag(sp.upper, w) / _tf_mag(sp.lower, w))
            m = np.where(mk, spread - delta, -np.inf)
            i = int(np.argmax(m))
            results.append(SpecWorst("tracking", float(m[i]), float(om[i]), pdict(tmaxi[id(sp)][i]), "grid",
                                     params_low=pdict(tmini[id(sp)][i])))
            continue
        cs = sorted(cand[id(sp)], key=lambda c: -c[0])
        if not cs:
            results.append(SpecWorst(sp.kind, -math.inf, math.nan, {}, "grid"))
            continue
        best = SpecWorst(sp.kind, float(cs[0][0]), cs[0][1], pdict(cs[0][2]), "dc" if cs[0][1] == 0 else "grid")
        if refine and not explicit_omega:
            seen = set()
            zoom_unc = [] if explicit_params else unc
            for mval, w0, ip in cs[:3 * top]:
                key = (round(math.log10(w0), 3) if w0 > 0 else None, ip)
                if key in seen or not np.isfinite(mval) or w0 == 0 or len(seen) >= top:
                    continue
                seen.add(key)
                w, p, m = _zoom(fam, sp, logW[id(sp)], w0, pdict(ip), box, zoom_unc, 1.0 / per_decade, npts)
                if m > best.margin_db + 1e-12:
                    best = SpecWorst(sp.kind, m, w, p, "refined")
        results.append(best)

    # --- the infinite limit (exact, from the leading coefficients), for specs without an upper band end
    if limits and not explicit_omega:
        lim = None
        for r, sp in zip(results, specs):
            if sp.kind not in KINDS or (sp.band is not None and math.isfinite(sp.band[1])):
                continue
            if lim is None:
                lim = fam.limits_inf(pset, n_pl)
            with np.errstate(divide="ignore"):
                m = 20 * np.log10(lim[sp.kind]) - logW[id(sp)]
            i = int(np.argmax(m))
            if m[i] > r.margin_db + 1e-9:
                r.margin_db, r.omega, r.params, r.source = float(m[i]), math.inf, pdict(i), "inf"
    return BruteResult(results, stable, mrp, wpp, n_unst, n_pl, n_om, notes)


def _reduce_max_loop(fam: _Family, om: np.ndarray, pset, n_pl: int, chunk: int) -> np.ndarray:
    out = np.zeros(om.size)
    per = max(1, chunk // max(1, om.size))
    for start in range(0, n_pl, per):
        idx = np.arange(start, min(n_pl, start + per))
        pp = {k: v[idx][None, :] for k, v in pset.items()}
        cl = fam.closed_loops(1j * om[:, None], pp)
        out = np.maximum(out, np.max(np.where(np.isfinite(cl["loop"]), cl["loop"], 0.0), axis=1))
    return out


def _top_local_maxima(m: np.ndarray, idx: np.ndarray, k: int) -> list:
    """Large entries of ``m`` (n_om, n) that are local maxima in omega: (margin, i_om, plant index).

    The ``k`` largest overall and the best frequency of each of the ``k`` worst plants.
    """
    if m.shape[0] >= 3:
        loc = np.ones(m.shape, bool)
        loc[1:] &= m[1:] >= m[:-1]
        loc[:-1] &= m[:-1] >= m[1:]
        mm = np.where(loc, m, -np.inf)
    else:
        mm = m
    flat = mm.ravel()
    kk = min(k, flat.size)
    sel = np.argpartition(-flat, kk - 1)[:kk]
    jo = np.argmax(mm, axis=0)
    bestp = mm[jo, np.arange(mm.shape[1])]
    kp = min(k, bestp.size)
    selp = np.argpartition(-bestp, kp - 1)[:kp]
    out = [(float(flat[t]), int(t // m.shape[1]), int(idx[t % m.shape[1]])) for t in sel]
    out += [(float(bestp[t]), int(jo[t]), int(idx[t])) for t in selp]
    return [c for c in out if c[0] > -np.inf]


def _zoom(fam: _Family, sp: BruteSpec, logW: float, w0: float, p0: dict, box, unc: list, rw: float,
          points: int, iters: int = 40) -> tuple[float, dict, float]:
    """Local maximization of one spec's margin over (log omega, parameters), inside the box.

    An outer shrinking stencil over the uncertain parameters; at every stencil
    point an inner 1-D maximization over log omega (nested zoom grids), all
    vectorized over the stencil.
    """
    x, p = math.log10(w0), dict(p0)
    rp = {k: (box[k][1] - box[k][0]) / max(2, points - 1) for k in unc}
    offs_p = np.array([-1.0, -0.5, 0.0, 0.5, 1.0]) if len(unc) <= 2 else np.array([-1.0, 0.0, 1.0])
    inner = np.linspace(-1.0, 1.0, 21)

    def margins(xs: np.ndarray, pars: dict) -> np.ndarray:
        w = 10 ** xs
        cl = fam.closed_loops(1j * w, pars)
        with np.errstate(divide="ignore"):
            m = 20 * np.log10(cl[sp.kind]) - logW
        return np.where(_in_band(w, sp.band), m, -np.inf)

    def best_over_omega(pars: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
        xc = np.full(n, x)
        r = 2.0 * rw
        mbest = np.full(n, -np.inf)
        for _ in range(8):
            xs = xc[:, None] + r * inner[None, :]
            m = margins(xs, {k: v[:, None] for k, v in pars.items()})
            j = np.argmax(m, axis=1)
            mj = m[np.arange(n), j]
            upd = mj >= mbest
            xc = np.where(upd, xs[np.arange(n), j], xc)
            mbest = np.maximum(mbest, mj)
            r *= 0.15
        return xc, mbest

    best = -math.inf
    for _ in range(iters if unc else 1):
        axes = [np.clip(p[k] + rp[k] * offs_p, *box[k]) for k in unc]
        if unc:
            mesh = [g.ravel() for g in np.meshgrid(*axes, indexing="ij")]
            n = mesh[0].size
        else:
            mesh, n = [], 1
        pars = {k: np.full(n, v) for k, v in p.items()}
        for j, k in enumerate(unc):
            pars[k] = mesh[j]
        xs, m = best_over_omega(pars, n)
        t = int(np.argmax(m))
        if m[t] > best + 1e-12:
            best = float(m[t])
            newp = {k: float(pars[k][t]) for k in p}
            center = all(abs(newp[k] - p[k]) <= 1e-15 * max(1.0, abs(p[k])) for k in unc)
            x, p = float(xs[t]), newp
            if not center:
                continue
        rp = {k: v * 0.5 for k, v in rp.items()}
        if all(v <= 1e-7 * (box[k][1] - box[k][0]) for k, v in rp.items()):
            break
    return 10 ** x, p, best
