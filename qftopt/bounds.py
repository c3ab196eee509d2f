"""QFT bounds on the Nichols chart, computed exactly from quadratic inequalities.

For a design frequency, write the nominal loop as ``L0 = g exp(j phi)`` and a
template point relative to the nominal as ``q_k = P_k / P_0 = r_k exp(j psi_k)``,
so that ``L_k = g r_k exp(j (phi + psi_k))``.  At a fixed nominal phase ``phi``
every spec becomes a quadratic inequality in the magnitude ``g``
(Chait & Yaniv, 1993):

* closed-loop bounds ``|N_k| <= W |1 + L_k|``::

      (n2 - W^2 r^2) g^2 - 2 W^2 r cos(phi + psi) g + (n0 - W^2) <= 0

  with ``n2 = r^2`` (``N = L``), ``1/|P_0|^2`` (``N = G``) or 0, and
  ``n0 = 1`` (``N = 1``), ``|P_k|^2`` (``N = P``) or 0;

* tracking, for a pair ``(i, k)``, ``|T_i| <= delta |T_k|`` with
  ``delta = |T_u| / |T_l|``::

      r_i^2 r_k^2 (1 - delta^2) g^2
        + 2 r_i r_k (r_i cos a_k - delta^2 r_k cos a_i) g + (r_i^2 - delta^2 r_k^2) <= 0.

Each inequality forbids at most two intervals of ``g``; the allowed set at
each phase is the complement of their union, a union of intervals, kept
multi-valued.  Everything is vectorized over phases x template points.

Only a few template points can be worst at each phase (see
:mod:`qftopt.geometry`): every spec is a monotone function of the distance
from ``-L0`` to the points ``1/q_k`` (or from ``-1/L0`` to ``q_k``), and at a
fixed phase these query points run along a ray from the origin, so the points
whose Voronoi cells the ray crosses are an exact candidate set.  ``min_k |T_k|``
is attained at a vertex of the convex hull of the points ``1/q_k`` (the
farthest point of a set from any point is a hull vertex), so tracking needs
only the pairs (candidate, hull vertex): exact, with ``O(c h)`` pairs per
phase instead of ``O(n^2)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .bilinear import bilinear_quadratic
from .exceptions import InfeasibleSpecError, InputError, SpecError
from .specs import ClosedLoopBound, Spec, Tracking, TrackingError, db
from .geometry import hull_indices, ray_candidates
from .templates import TemplateSet

__all__ = ["BoundSet", "compute_bounds", "DEFAULT_PHASES_DEG"]

DEFAULT_PHASES_DEG = np.linspace(-360.0, 0.0, 361)
"""Default nominal-loop phase grid: 1 degree steps over [-360, 0]."""


# ----------------------------------------------------------------------------- kernels
def _to_db(g: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(g > 0, 20.0 * np.log10(np.where(g > 0, g, 1.0)), -np.inf)


def quadratic_forbidden_db(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Forbidden magnitudes of ``A g^2 + B g + C <= 0`` over ``g > 0``, in dB.

    Parameters
    ----------
    A, B, C : ndarray
        Coefficients, broadcast together.

    Returns
    -------
    ndarray, shape (..., 2, 2)
        Up to two forbidden intervals ``[lo, hi]`` (dB, ``-inf``/``inf`` for
        open ends) per inequality; empty intervals have ``lo >= hi`` or NaN.

    Examples
    --------
    >>> iv = quadratic_forbidden_db(np.array(-1.0), np.array(3.0), np.array(-2.0))
    >>> np.round(iv[0], 4).tolist()       # -(g-1)(g-2) > 0 for 1 < g < 2
    [0.0, 6.0206]
    """
    A, B, C = np.broadcast_arrays(np.asarray(A, float), np.asarray(B, float), np.asarray(C, float))
    shape = A.shape
    out = np.full(shape + (2, 2), np.nan)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        D = B * B - 4.0 * A * C
        sq = np.sqrt(np.maximum(D, 0.0))
        qq = -0.5 * (B + np.where(B >= 0, sq, -sq))
        ra = qq / A
        rb = C / qq
        r1 = np.fmin(ra, rb)
        r2 = np.fmax(ra, rb)
        lin_root = -C / B
    inf = np.inf
    pos, neg, lin = A > 0, A < 0, A == 0
    real = D > 0
    # A > 0: forbidden outside [r1, r2] (everything when no real roots)
    m = pos & real
    out[..., 0, 0] = np.where(m, -inf, out[..., 0, 0])
    out[..., 0, 1] = np.where(m, _to_db(r1), out[..., 0, 1])
    out[..., 1, 0] = np.where(m, _to_db(r2), out[..., 1, 0])
    out[..., 1, 1] = np.where(m, inf, out[..., 1, 1])
    m = pos & ~real
    out[..., 0, 0] = np.where(m, -inf, out[..., 0, 0])
    out[..., 0, 1] = np.where(m, inf, out[..., 0, 1])
    # A < 0: forbidden between the roots
    m = neg & real
    out[..., 0, 0] = np.where(m, _to_db(r1), out[..., 0, 0])
    out[..., 0, 1] = np.where(m, _to_db(r2), out[..., 0, 1])
    # A == 0: linear
    m = lin & (B > 0)
    out[..., 0, 0] = np.where(m, _to_db(lin_root), out[..., 0, 0])
    out[..., 0, 1] = np.where(m, inf, out[..., 0, 1])
    m = lin & (B < 0)
    out[..., 0, 0] = np.where(m, -inf, out[..., 0, 0])
    out[..., 0, 1] = np.where(m, _to_db(lin_root), out[..., 0, 1])
    m = lin & (B == 0) & (C > 0)
    out[..., 0, 0] = np.where(m, -inf, out[..., 0, 0])
    out[..., 0, 1] = np.where(m, inf, out[..., 0, 1])
    return out


_SENTINEL = 1.0e5  # |dB| beyond this is treated as infinite
_ROW_OFFSET = 4.0e5


def _encode(row: np.ndarray, v: np.ndarray) -> np.ndarray:
    return row * _ROW_OFFSET + np.clip(v, -_SENTINEL, _SENTINEL)


def _decode(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    row = np.floor((key + 0.5 * _ROW_OFFSET) / _ROW_OFFSET).astype(np.int64)
    v = key - row * _ROW_OFFSET
    v = np.where(v >= _SENTINEL * (1 - 1e-12), np.inf, np.where(v <= -_SENTINEL * (1 - 1e-12), -np.inf, v))
    return row, v


def union_flat(row: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Union of intervals grouped by row, on flat (ragged) arrays.

    Parameters
    ----------
    row : ndarray of int
        Row (phase index) of each interval.
    lo, hi : ndarray
        Interval ends in dB (``-inf``/``inf`` allowed); empty where
        ``lo >= hi`` or NaN.

    Returns
    -------
    row, start, end : ndarray
        Disjoint components sorted by row then start.

    Examples
    --------
    >>> r, s, e = union_flat(np.array([0, 0, 1]), np.array([0., 1., 5.]), np.array([2., 3., 6.]))
    >>> r.tolist(), s.tolist(), e.tolist()
    ([0, 1], [0.0, 5.0], [3.0, 6.0])
    """
    ok = lo < hi
    row, lo, hi = row[ok], lo[ok], hi[ok]
    if row.size == 0:
        return row.astype(np.int64), lo, hi
    klo = _encode(row, lo)
    khi = _encode(row, hi)
    order = np.argsort(klo, kind="stable")
    ks, kh = klo[order], khi[order]
    run = np.maximum.accumulate(kh)
    start = np.empty(ks.size, dtype=bool)
    start[0] = True
    start[1:] = ks[1:] > run[:-1]
    first = np.flatnonzero(start)
    last = np.append(first[1:] - 1, ks.size - 1)
    r, s0 = _decode(ks[first])
    _, e0 = _decode(run[last])
    return r, s0, e0


def complement_flat(n_rows: int, row: np.ndarray, start: np.ndarray, end: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Allowed intervals (complement of sorted components) padded to ``(n_rows, K)``.

    Examples
    --------
    >>> lo, hi = complement_flat(2, np.array([0]), np.array([0.0]), np.array([1.0]))
    >>> lo.tolist(), hi.tolist()
    ([[-inf, 1.0], [-inf, nan]], [[0.0, inf], [inf, nan]])
    """
    m = row.size
    same_prev = np.zeros(m, dtype=bool)
    same_prev[1:] = row[1:] == row[:-1]
    prev_end = np.full(m, -np.inf)
    prev_end[1:] = end[:-1]
    gap_lo = np.where(same_prev, prev_end, -np.inf)
    gap_hi = start
    # the gap after the last component of each row, and rows without components
    last_of_row = np.ones(m, dtype=bool)
    last_of_row[:-1] = row[1:] != row[:-1]
    empty_rows = np.setdiff1d(np.arange(n_rows), row)
    rows = np.concatenate([row, row[last_of_row], empty_rows])
    los = np.concatenate([gap_lo, end[last_of_row], np.full(empty_rows.size, -np.inf)])
    his = np.concatenate([gap_hi, np.full(int(last_of_row.sum()), np.inf), np.full(empty_rows.size, np.inf)])
    ok = los < his
    rows, los, his = rows[ok], los[ok], his[ok]
    order = np.lexsort((los, rows))
    rows, los, his = rows[order], los[order], his[order]
    counts = np.bincount(rows, minlength=n_rows)
    K = max(int(counts.max()) if counts.size else 0, 1)
    firsts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(rows.size) - firsts[rows]
    lo_out = np.full((n_rows, K), np.nan)
    hi_out = np.full((n_rows, K), np.nan)
    lo_out[rows, rank] = los
    hi_out[rows, rank] = his
    return lo_out, hi_out


def _negative_quadratic_forbidden(A: np.ndarray, B: np.ndarray, C: np.ndarray, row: np.ndarray
                                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fast path of :func:`quadratic_forbidden_db` when every ``A < 0``: one interval (r1, r2).

    Only inequalities with real roots forbid anything; they are selected
    first so the roots are computed for those alone.
    """
    D = B * B - 4.0 * A * C
    sel = np.flatnonzero(D > 0)
    A, B, C, D, row = A[sel], B[sel], C[sel], D[sel], row[sel]
    sq = np.sqrt(D)
    qq = -0.5 * (B + np.copysign(sq, B))
    with np.errstate(invalid="ignore", divide="ignore"):
        ra = qq / A
        rb = C / qq
    r1 = np.fmin(ra, rb)
    r2 = np.fmax(ra, rb)
    keep = r2 > 0
    r1, r2, row = r1[keep], r2[keep], row[keep]
    with np.errstate(divide="ignore"):
        lo = np.where(r1 > 0, 20.0 * np.log10(np.abs(r1)), -np.inf)
        hi = 20.0 * np.log10(r2)
    return row, lo, hi


def _forbidden_intervals(A: np.ndarray, B: np.ndarray, C: np.ndarray, row: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat forbidden intervals (row, lo, hi) of ``A g^2 + B g + C <= 0`` (arrays are flat)."""
    if np.all(A < 0):
        return _negative_quadratic_forbidden(A, B, C, row)
    iv = quadratic_forbidden_db(A, B, C)  # (n, 2, 2)
    return np.repeat(row, 2), iv[:, :, 0].ravel(), iv[:, :, 1].ravel()


# ----------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class FrequencyBound:
    """Allowed nominal-loop magnitudes at one design frequency.

    Attributes
    ----------
    omega : float
        Design frequency (rad/s).
    phases_deg : ndarray, shape (n_phase,)
        Nominal-loop phase grid (deg).
    lo_db, hi_db : ndarray, shape (n_phase, K)
        Allowed intervals ``[lo, hi]`` of ``|L0|`` in dB at each phase (a
        union; NaN padding; ``-inf``/``inf`` for unbounded ends).
    """

    omega: float
    phases_deg: np.ndarray
    lo_db: np.ndarray
    hi_db: np.ndarray

    @property
    def empty(self) -> np.ndarray:
        """Phases where nothing is allowed, shape (n_phase,)."""
        return np.all(np.isnan(self.lo_db), axis=1)

    def allowed(self, mag_db: Any) -> np.ndarray:
        """Is ``mag_db`` allowed at each grid phase? ``mag_db`` broadcasts to (n_phase, ...)."""
        m = np.asarray(mag_db, float)[..., None]
        lo = self.lo_db.reshape(self.lo_db.shape[:1] + (1,) * (m.ndim - 2) + self.lo_db.shape[1:])
        hi = self.hi_db.reshape(lo.shape)
        return np.any((m >= lo) & (m <= hi), axis=-1)

    def lower_bound_db(self) -> np.ndarray:
        """The smallest allowed magnitude at each phase (``-inf`` if unbounded below, NaN if none)."""
        return np.nanmin(np.where(np.isnan(self.lo_db), np.inf, self.lo_db), axis=1, initial=np.inf) \
            if self.lo_db.size else np.full(self.phases_deg.shape, np.nan)


@dataclass(frozen=True, eq=False)
class BoundSet:
    """QFT bounds: for each design frequency and nominal phase, the allowed ``|L0|`` set.

    Produced by :func:`compute_bounds`.  Multi-valued bounds are kept: at each
    phase the allowed set is a union of intervals.

    Attributes
    ----------
    omega : ndarray
        Design frequencies (rad/s) that carry bounds.
    phases_deg : ndarray
        Nominal-loop phase grid (deg).
    bounds : tuple of FrequencyBound
        Combined bounds (all specs) per frequency.
    per_spec : tuple of tuple of FrequencyBound or None
        ``per_spec[j][i]``: bound of spec ``j`` alone at frequency ``i`` (None
        where the spec does not apply).
    specs : tuple of Spec
    templates : TemplateSet
    infeasible : tuple of (float, tuple of str)
        Frequencies where no ``|L0|`` at any phase is allowed, with the specs
        that cause it.
    """

    omega: np.ndarray
    phases_deg: np.ndarray
    bounds: tuple
    per_spec: tuple
    specs: tuple
    templates: TemplateSet = field(repr=False)
    infeasible: tuple = ()

    def __repr__(self) -> str:
        w = ", ".join(f"{v:g}" for v in np.asarray(self.omega)[:8]) + (", ..." if len(self.omega) > 8 else "")
        specs = ", ".join(getattr(sp, "kind", type(sp).__name__) for sp in self.specs)
        return (f"BoundSet({len(self.omega)} frequencies [{w}] rad/s x {len(self.phases_deg)} phases, "
                f"specs=[{specs}], feasible={self.feasible})")

    @property
    def feasible(self) -> bool:
        """True when every design frequency allows some nominal loop value."""
        return not self.infeasible

    def at(self, omega: float) -> FrequencyBound:
        """The combined bound at design frequency ``omega``."""
        hit = np.flatnonzero(np.isclose(self.omega, float(omega), rtol=1e-9, atol=0))
        if hit.size == 0:
            raise InputError(f"no bound at omega={omega:g} rad/s; bounds exist at "
                             f"{', '.join(f'{w:g}' for w in self.omega)}")
        return self.bounds[int(hit[0])]

    def contains(self, omega: Any, phase_deg: Any, mag_db: Any, *, tol_db: float = 0.0) -> np.ndarray:
        """Is a nominal loop value allowed by every spec at that design frequency?

        Evaluated exactly (not interpolated on the phase grid): the nominal
        loop value ``L0 = 10^(mag/20) exp(j phase)`` is applied to every plant
        of the template at ``omega`` and each spec's margin is checked.

        Parameters
        ----------
        omega, phase_deg, mag_db : array_like
            Broadcast together; ``omega`` must be design frequencies.
        tol_db : float
            Accept margins up to ``tol_db``.

        Returns
        -------
        ndarray of bool

        Examples
        --------
        >>> import numpy as np, qftopt as qft
        >>> ts = qft.TemplateSet.from_frd([1.0], [[1.0 + 0j, 1.2 + 0j]])
        >>> bs = qft.compute_bounds(ts, [qft.RobustStability(1.2)])
        >>> bs.contains(1.0, -180.0, [0.0, 30.0]).tolist()
        [False, True]
        """
        om, ph, mg = np.broadcast_arrays(np.asarray(omega, float), np.asarray(phase_deg, float),
                                         np.asarray(mag_db, float))
        shape = om.shape
        om, ph, mg = om.ravel(), ph.ravel(), mg.ravel()
        ts = self.templates
        idx = np.array([ts.index_of(w) for w in om], dtype=int) if om.size else np.zeros(0, int)
        L0 = 10.0 ** (mg / 20.0) * np.exp(1j * np.radians(ph))
        q = ts.relative[idx]                      # (n_q, n_p)
        L = L0[:, None] * q
        P = ts.values[idx]
        G = (L0 / ts.nominal[idx])[:, None]
        ok = np.ones(om.size, dtype=bool)
        for spec in self.specs:
            applies = spec.applies(om)
            if not np.any(applies):
                continue
            if isinstance(spec, TrackingError):     # against the nominal closed loop T_0
                L0a = L0[applies]
                m = spec.margin_db(om[applies], L[applies], reference=L0a / (1.0 + L0a))
            else:
                m = spec.margin_db(om[applies], L[applies], P[applies], G[applies])
            ok[applies] &= np.all(m <= tol_db, axis=1)
        return ok.reshape(shape)

    def plot(self, ax: Any = None, *, templates: bool = True, controller: Any = None, **kwargs: Any) -> Any:
        """The Nichols chart of these bounds: M-contours, bounds, their templates (``templates=True``) and,
        given a ``controller``, the nominal loop (:func:`qftopt.plotting.plot_nichols`; ``omega=``,
        ``phase_range=``, ``mag_range=``, ``m_contours=``, ``title=`` as there).

        Examples
        --------
        >>> p = bounds.plot(omega=[0.1, 1.0])  # doctest: +SKIP
        """
        from .plotting import plot_nichols

        return plot_nichols(self.templates if templates else None, self, controller, ax=ax, **kwargs)

    def to_dict(self) -> dict:
        """JSON-ready bounds: per frequency, per phase, the allowed intervals in dB."""

        def enc(x: np.ndarray) -> list:
            return [[None if np.isnan(v) else (float(v) if np.isfinite(v) else ("inf" if v > 0 else "-inf"))
                     for v in row] for row in x]

        return {
            "feasible": self.feasible,
            "infeasible": [{"omega": w, "specs": list(s)} for w, s in self.infeasible],
            "phases_deg": self.phases_deg.tolist(),
            "specs": [s.to_dict() for s in self.specs],
            "bounds": [{"omega": fb.omega, "lo_db": enc(fb.lo_db), "hi_db": enc(fb.hi_db)} for fb in self.bounds],
        }


# ----------------------------------------------------------------------------- driver
class _FrequencyGeometry:
    """Template geometry at one design frequency, shared by all specs there."""

    def __init__(self, ts: TemplateSet, i: int, idx: np.ndarray, phases_rad: np.ndarray):
        self.omega = float(ts.omega[i])
        self.idx = np.asarray(idx, dtype=int)
        self.n_all = int(ts.n_plants)
        q = ts.relative[i, idx]
        self.q = q
        self.r = np.abs(q)
        self.psi = np.radians(ts.phase_deg[i, idx] - ts.phase_deg[i, ts.nominal_index])
        self.pmag = np.abs(ts.values[i, idx])
        self.p0mag = float(np.abs(ts.nominal[i]))
        self.phases = phases_rad
        self._cand: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._hull_w: np.ndarray | None = None

    def candidates(self, plane: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact per-phase candidates as flat arrays ``(row, point, r, cos(phi + psi))``.

        ``"w"``: points of 1/q that can be nearest to -L0; ``"q"``: points of q
        that can be nearest to -1/L0 (see :mod:`qftopt.geometry`).
        """
        if plane not in self._cand:
            if plane == "w":
                row, k = ray_candidates(1.0 / self.q, self.phases + np.pi)
            else:
                row, k = ray_candidates(self.q, np.pi - self.phases)
            self._cand[plane] = (row, k, self.r[k], np.cos(self.phases[row] + self.psi[k]))
        return self._cand[plane]

    def hull_w(self) -> np.ndarray:
        """Convex-hull vertices of 1/q: the only points that can minimize |T|."""
        if self._hull_w is None:
            self._hull_w = hull_indices(1.0 / self.q)
        return self._hull_w

    def forbidden(self, spec: Spec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Flat forbidden dB intervals (row, lo, hi) of one spec."""
        if isinstance(spec, TrackingError):
            # |q_k - 1| / |1 + L0 q_k| <= e for every plant: one circle in the L0-plane per plant,
            # violated where |q_k - 1|^2 - e^2 |1 + g e^{j phi} q_k|^2 > 0 (g = |L0|; the same
            # sign convention as the other closed-loop bounds: A g^2 + B g + C > 0 is forbidden)
            e2 = float(spec.weight(np.array([self.omega]))[0]) ** 2
            q = self.q
            row = np.repeat(np.arange(self.phases.size), q.size)
            qa, qp = np.tile(np.abs(q), self.phases.size), np.tile(np.angle(q), self.phases.size)
            A = -e2 * qa * qa
            B = -2.0 * e2 * qa * np.cos(self.phases[row] + qp)
            C = np.tile(np.abs(q - 1.0), self.phases.size) ** 2 - e2
            keep = C > 0        # the nominal (q = 1) and plants within e of it forbid nothing
            if not np.any(keep):
                return np.zeros(0, dtype=int), np.zeros(0), np.zeros(0)
            return _forbidden_intervals(A[keep], B[keep], C[keep], row[keep])
        if getattr(spec, "numerator", None) == "AB" or getattr(spec, "bilinear_like", False):
            # |alpha + beta L_k|^2 - W^2 |1 + delta L_k|^2 > 0, L_k = g r_k e^{j(phi + psi_k)}: exact quadratics in g at
            # every phase and every template point (no geometric candidate pruning: alpha, beta differ per plant)
            W = float(spec.weight(np.array([self.omega]))[0])
            a, b, dl = spec.coefficients_at(np.array([self.omega]), self.n_all, with_delta=True)
            a, b = a[0, self.idx], b[0, self.idx]
            nph, nq = self.phases.size, self.q.size
            row = np.repeat(np.arange(nph), nq)
            k = np.tile(np.arange(nq), nph)
            dk = None if dl is None else dl[0, self.idx][k]         # a general denominator 1 + delta L_k
            A, B, C = bilinear_quadratic(a[k], b[k], W, self.r[k], self.phases[row] + self.psi[k], spec.worst_phase,
                                         dk)
            return _forbidden_intervals(A, B, C, row)
        if isinstance(spec, ClosedLoopBound):
            W2 = float(spec.weight(np.array([self.omega]))[0]) ** 2
            row, k, r, ca = self.candidates("w" if spec.numerator in ("L", "P") else "q")
            kind = spec.numerator
            r2 = r * r
            n2 = r2 if kind == "L" else (1.0 / self.p0mag ** 2 if kind == "G" else 0.0)
            n0 = 1.0 if kind == "1" else (self.pmag[k] ** 2 if kind == "P" else 0.0)
            A = np.broadcast_to(n2 - W2 * r2, r.shape)
            B = (-2.0 * W2) * r * ca
            C = np.broadcast_to(n0 - W2, r.shape)
            return _forbidden_intervals(A, B, C, row)
        if isinstance(spec, Tracking):
            d2 = 10.0 ** (float(spec.delta_db(np.array([self.omega]))[0]) / 10.0)
            row, i, ri, cai = self.candidates("w")
            hk = self.hull_w()
            rk = self.r[hk]
            cak_rows = np.cos(self.phases[:, None] + self.psi[hk][None, :])  # (n_phase, h)
            pairs = np.flatnonzero((i[:, None] != hk[None, :]).ravel())
            m, h = np.divmod(pairs, hk.size)
            ri_, rk_ = ri[m], rk[h]
            rr = ri_ * rk_
            A = rr * rr * (1.0 - d2)
            B = 2.0 * rr * (ri_ * cak_rows[row[m], h] - d2 * rk_ * cai[m])
            C = ri_ * ri_ - d2 * rk_ * rk_
            return _forbidden_intervals(A, B, C, row[m])
        raise SpecError(f"compute_bounds: no bound computation for spec kind {spec.kind!r}")


def _describe(spec: Spec) -> str:
    """A spec's description as a bound (a tracking bound is the spread of |T|)."""
    return spec.describe(spread=True) if isinstance(spec, Tracking) else spec.describe()


def compute_bounds(templates: TemplateSet, specs: Sequence[Spec], *, phases_deg: Any = None,
                   raise_on_infeasible: bool = True) -> BoundSet:
    """QFT bounds of ``specs`` for ``templates`` on a nominal-phase grid.

    Parameters
    ----------
    templates : TemplateSet
        Plant templates at the design frequencies.
    specs : sequence of Spec
        Specifications; each applies at the design frequencies of its band.
    phases_deg : array_like, optional
        Nominal-loop phase grid in degrees (default: 1 degree steps over
        [-360, 0]).
    raise_on_infeasible : bool
        Raise :class:`~qftopt.exceptions.InfeasibleSpecError` (naming the
        frequency and the specs) if some design frequency allows no nominal
        loop value at any phase; otherwise record it in ``.infeasible``.

    Returns
    -------
    BoundSet

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)},
    ...                                        {"k": 1, "a": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [1.0, 10.0], points=6)
    >>> bs = qft.compute_bounds(ts, [qft.RobustStability(1.2)])
    >>> bs.at(1.0).lo_db.shape[0]
    361
    """
    if not isinstance(templates, TemplateSet):
        raise InputError(f"templates must be a TemplateSet, got {type(templates).__name__}")
    specs = tuple(specs)
    if not specs:
        raise SpecError("compute_bounds: no specs given")
    for s in specs:
        if not isinstance(s, Spec):
            raise SpecError(f"compute_bounds: {s!r} is not a Spec")
        s.check_frequencies(templates.omega)
    phases = DEFAULT_PHASES_DEG if phases_deg is None else np.atleast_1d(np.asarray(phases_deg, float))
    if phases.ndim != 1 or phases.size == 0 or not np.all(np.isfinite(phases)):
        raise InputError("phases_deg must be a non-empty 1-D array of finite phases in degrees")
    ts = templates
    ph_rad = np.radians(phases)
    applies = np.array([s.applies(ts.omega) for s in specs])  # (n_spec, n_omega)
    freq_idx = np.flatnonzero(applies.any(axis=0))
    combined, per_spec, infeasible = [], [[None] * freq_idx.size for _ in specs], []
    nph = phases.size
    for col, i in enumerate(freq_idx):
        geo = _FrequencyGeometry(ts, i, ts.active_indices(i), ph_rad)
        comps = []
        for j, spec in enumerate(specs):
            if not applies[j, i]:
                continue
            comp = union_flat(*geo.forbidden(spec))
            comps.append(comp)
            lo, hi = complement_flat(nph, *comp)
            per_spec[j][col] = FrequencyBound(geo.omega, phases, lo, hi)
        if len(comps) == 1:
            fb = per_spec[[j for j in range(len(specs)) if applies[j, i]][0]][col]
        else:
            comp = union_flat(*(np.concatenate(x) for x in zip(*comps)))
            lo, hi = complement_flat(nph, *comp)
            fb = FrequencyBound(geo.omega, phases, lo, hi)
        combined.append(fb)
        if np.all(fb.empty):
            alone = tuple(_describe(specs[j]) for j in range(len(specs))
                          if per_spec[j][col] is not None and np.all(per_spec[j][col].empty))
            if alone:
                why = "no nominal loop magnitude at any phase satisfies " + "; ".join(alone)
            else:
                active = tuple(_describe(specs[j]) for j in range(len(specs)) if applies[j, i])
                why = ("each spec alone can be met, but no nominal loop magnitude at any phase satisfies "
                       "them together: " + "; ".join(active))
                alone = active
            infeasible.append((float(ts.omega[i]), alone, why))
    result = BoundSet(omega=ts.omega[freq_idx], phases_deg=phases, bounds=tuple(combined),
                      per_spec=tuple(tuple(x) for x in per_spec), specs=specs, templates=templates,
                      infeasible=tuple((w, names) for w, names, _ in infeasible))
    if infeasible and raise_on_infeasible:
        w, names, why = infeasible[0]
        msg = f"specs are infeasible at omega={w:g} rad/s: {why}"
        more = [f"{x:g}" for x, _, _ in infeasible[1:]]
        if more:
            msg += f" (also infeasible at omega = {', '.join(more)} rad/s)"
        raise InfeasibleSpecError(msg, omega=w, specs=names, result=result)
    return result
