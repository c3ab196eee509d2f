"""Decoupling pre-compensators: a fixed matrix ``Kp`` before the diagonal controller, ``G = Kp diag(g)``.

Sequential loop closing of a strongly coupled plant (a nearly singular gain matrix, large relative
gains) struggles: the equivalent plants of the later loops change with the loops already closed and
the covering bounds of the earlier loops are loose. A pre-compensator that approximates the inverse
of the nominal plant makes ``P' = P Kp`` nearly diagonal around the nominal, and the diagonal design
then runs on ``P'``. The closed loop is the same: ``S = (I + P Kp diag(g))^-1 = (I + P' diag(g))^-1``
and ``T = S P Kp diag(g)``, so element specs on S, T and tracking ``(T F)_ii`` are unchanged;
``P S`` and ``G S`` are not (they need the full controller) and are refused with a precompensator.

Two kinds (:func:`decoupling_precompensator`):

``"constant"``
    The inverse of the nominal DC gain matrix, ``Kp = P0(0)^-1`` (``omega=None`` or 0), or at a
    chosen frequency the real matrix closest to a common rotation of ``P0(j omega)^-1``:
    ``Kp = Re(e^{j phi} P0(j omega)^-1)`` with ``phi`` maximizing ``||Kp||_F`` (so the dropped imaginary
    part is the smallest), taken in ``(-pi, 0]`` so that ``P0(j omega) Kp ~ e^{j phi} I`` is a common
    phase lag of at most 180 degrees (Kouvaritakis' ALIGN idea with one phase for every channel).
``"dynamic"``
    The exact inverse of the nominal rational plant times a common low-pass filter that makes it
    proper: ``Kp(s) = P0(s)^-1 / (s/w_f + 1)^q``, ``q`` the largest relative-degree deficit of the
    inverse's elements. The nominal plant is then decoupled at every frequency,
    ``P0 Kp = I/(s/w_f + 1)^q`` (a common scalar filter keeps ``P0 Kp`` exactly diagonal, which fast
    poles per element would not), and ``Kp`` is stable when the nominal plant has no transmission
    zero in the closed right half-plane (else an InputError: use the constant kind). ``P0^-1`` is
    computed from a column matrix-fraction ``P0 = N D^-1`` (``D`` the column denominators):
    ``P0^-1 = D adj(N) / det N``. The default ``w_f`` is 100 times the fastest pole or zero of the
    nominal plant and of its inverse: far above the crossovers a QFT design of such a plant reaches
    (a few times its fastest pole), so the filter's phase lag at crossover stays at a few degrees,
    while ``Kp``'s high-frequency gain stays finite.

Examples
--------
>>> from qftopt.mimo import MatrixPlant
>>> P = MatrixPlant.from_expressions([["k/(s+1)", "1/(s+1)"], ["1/(s+2)", "4/(s+2)"]], {"k": (1, 3)}, {"k": 2})
>>> Kp = decoupling_precompensator(P)
>>> np.round(Kp.dc_gain(), 4).tolist()
[[0.5714, -0.2857], [-0.1429, 0.5714]]
>>> Pp = Kp.apply(P)
>>> np.round(Pp.evaluate(0.0).real, 6).tolist()
[[1.0, 0.0], [0.0, 1.0]]
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..exceptions import InputError
from .plant import MatrixPlant

__all__ = ["Precompensator", "decoupling_precompensator"]

_KINDS = ("constant", "dynamic")


# ----------------------------------------------------------------------------- polynomials
def _trim(p: np.ndarray) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(np.abs(p) > 0)
    return p[nz[0]:] if nz.size else np.zeros(1)


def _pmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return _trim(np.convolve(a, b))


def _padd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    m = max(a.size, b.size)
    return _trim(np.pad(a, (m - a.size, 0)) + np.pad(b, (m - b.size, 0)))


def _is_zero(p: np.ndarray) -> bool:
    return not np.any(np.abs(p) > 0)


def _pdet(M: list[list[np.ndarray]]) -> np.ndarray:
    """Determinant of a small polynomial matrix (Laplace expansion along the first row)."""
    n = len(M)
    if n == 1:
        return M[0][0]
    out = np.zeros(1)
    for j in range(n):
        if _is_zero(M[0][j]):
            continue
        minor = [row[:j] + row[j + 1:] for row in M[1:]]
        term = _pmul(M[0][j], _pdet(minor))
        out = _padd(out, term if j % 2 == 0 else -term)
    return out


def _adjugate(M: list[list[np.ndarray]]) -> list[list[np.ndarray]]:
    n = len(M)
    if n == 1:
        return [[np.ones(1)]]
    adj = [[np.zeros(1)] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            minor = [row[:j] + row[j + 1:] for k, row in enumerate(M) if k != i]
            c = _pdet(minor)
            adj[j][i] = c if (i + j) % 2 == 0 else -c
    return adj


def _poly_text(p: np.ndarray) -> str:
    deg = p.size - 1
    terms = []
    for k, c in enumerate(p):
        if c == 0:
            continue
        power = deg - k
        val = repr(float(c))
        terms.append(f"({val})" if power == 0 else f"({val})*s" if power == 1 else f"({val})*s**{power}")
    return " + ".join(terms) if terms else "0"


def _tf(num: np.ndarray, den: np.ndarray) -> Any:
    import control

    return control.tf(np.asarray(num, float), np.asarray(den, float))


# ----------------------------------------------------------------------------- the object
@dataclass(frozen=True, eq=False)
class Precompensator:
    """A decoupling pre-compensator ``Kp`` (``n x n`` real-rational, stable, proper).

    Attributes
    ----------
    kind : str
        ``"constant"`` or ``"dynamic"``.
    num, den : tuple of tuple of ndarray
        Element ``(i, j)`` (0-based) is ``polyval(num[i][j], s) / polyval(den[i][j], s)`` (highest power
        first; a constant element has ``den = [1]``).
    omega : float or None
        The frequency of a constant pre-compensator (0: the DC gain).
    fast_pole : float or None
        The pole ``w_f`` (rad/s) of the filter of a dynamic one.
    filter_order : int
        ``q``, the order of that filter.
    note : str
        How it was made (for reports).

    Examples
    --------
    >>> Kp = Precompensator("constant", ((np.array([2.0]), np.array([0.0])), (np.array([0.0]), np.array([1.0]))),
    ...                     ((np.ones(1),) * 2,) * 2, 0.0, None, 0, "")
    >>> Kp.n, Kp.frequency_response([1.0]).shape
    (2, (1, 2, 2))
    """

    kind: str
    num: tuple
    den: tuple
    omega: float | None
    fast_pole: float | None
    filter_order: int
    note: str

    @classmethod
    def from_matrix(cls, matrix: Sequence[Sequence[Any]], note: str = "given") -> "Precompensator":
        """A given pre-compensator (a hand design): an n x n matrix of python-control TFs or numbers.

        Examples
        --------
        >>> import control
        >>> Kp = Precompensator.from_matrix([[control.tf([1.24, 0.16], [1, 0.01]), 0], [0, 1]])
        >>> Kp.kind, round(float(Kp.dc_gain()[0, 0]), 6)
        ('given', 16.0)
        """
        import control

        rows = [list(r) for r in matrix]
        n = len(rows)
        if n == 0 or any(len(r) != n for r in rows):
            raise InputError("Precompensator.from_matrix: expected a square n x n matrix of transfer functions")
        num, den = [], []
        for i, r in enumerate(rows):
            nr, dr = [], []
            for j, e in enumerate(r):
                g = e if isinstance(e, control.TransferFunction) else control.tf([float(e)], [1.0])
                if g.dt not in (0, None) or g.ninputs != 1 or g.noutputs != 1:
                    raise InputError(f"Precompensator.from_matrix: element ({i + 1}, {j + 1}) must be a continuous "
                                     "SISO transfer function")
                a, b = _trim(g.num[0][0]), _trim(g.den[0][0])
                if a.size > b.size:
                    raise InputError(f"Precompensator.from_matrix: element ({i + 1}, {j + 1}) is improper")
                nr.append(a / b[0])
                dr.append(b / b[0])
            num.append(tuple(nr))
            den.append(tuple(dr))
        return cls("given", tuple(num), tuple(den), None, None, 0, note)

    @property
    def n(self) -> int:
        return len(self.num)

    def tf(self, i: int, j: int) -> Any:
        """Element ``(i, j)`` (0-based) as a python-control TransferFunction."""
        return _tf(self.num[i][j], self.den[i][j])

    @property
    def matrix(self) -> list[list[Any]]:
        """The elements as python-control TransferFunctions, ``matrix[i][j]`` (0-based)."""
        return [[self.tf(i, j) for j in range(self.n)] for i in range(self.n)]

    def frequency_response(self, omega: Any) -> np.ndarray:
        """``Kp(j omega)``, shape ``(n_omega, n, n)``."""
        s = 1j * np.atleast_1d(np.asarray(omega, dtype=float))
        out = np.empty((s.size, self.n, self.n), dtype=complex)
        for i in range(self.n):
            for j in range(self.n):
                out[:, i, j] = np.polyval(self.num[i][j], s) / np.polyval(self.den[i][j], s)
        return out

    def dc_gain(self) -> np.ndarray:
        """``Kp(0)`` (real ``n x n``)."""
        return np.array([[float(np.polyval(self.num[i][j], 0.0) / np.polyval(self.den[i][j], 0.0))
                          for j in range(self.n)] for i in range(self.n)])

    @property
    def expressions(self) -> list[list[str]]:
        """The elements as plant expressions in ``s`` (exact: ``repr`` of every coefficient)."""
        out = []
        for i in range(self.n):
            row = []
            for j in range(self.n):
                num, den = self.num[i][j], self.den[i][j]
                if _is_zero(num):
                    row.append("0")
                elif den.size == 1:
                    row.append(_poly_text(num / den[0]))
                else:
                    row.append(f"({_poly_text(num)})/({_poly_text(den)})")
            out.append(row)
        return out

    def apply(self, plant: MatrixPlant) -> MatrixPlant:
        """The plant ``P Kp`` as a :class:`MatrixPlant` over the same box, composed from the element
        expressions (exact: element ``(i, j)`` is ``sum_m p_im kp_mj`` as an expression).

        Raises
        ------
        InputError
            A plant of another size or whose elements are not expressions (callables).

        Examples
        --------
        >>> P = MatrixPlant.from_expressions([["1/(s+a)", "0"], ["0", "2/(s+1)"]], {"a": (1, 2)}, {"a": 1})
        >>> decoupling_precompensator(P).apply(P).expressions[1][1]
        '(2/(s+1))*((0.5))'
        """
        if not isinstance(plant, MatrixPlant):
            raise InputError(f"Precompensator.apply needs a MatrixPlant, got {type(plant).__name__}")
        if plant.n != self.n:
            raise InputError(f"a {self.n} x {self.n} pre-compensator cannot follow a {plant.n} x {plant.n} plant matrix")
        exprs = plant.expressions
        for i, row in enumerate(exprs):
            for j, e in enumerate(row):
                if e is None:
                    raise InputError(f"Precompensator.apply: plant matrix element ({i + 1}, {j + 1}) is a callable, "
                                     "not an expression; P Kp is composed from the element expressions")
        kx = self.expressions
        out = []
        for i in range(self.n):
            row = []
            for j in range(self.n):
                terms = [f"({exprs[i][m]})*({kx[m][j]})" for m in range(self.n)
                         if kx[m][j] != "0" and exprs[i][m].strip() != "0"]
                row.append(" + ".join(terms) if terms else "0")
            out.append(row)
        ref = plant.elements[0][0]
        delay = ref.delay_parameter if ref.delay_parameter is not None else (ref.fixed_delay or None)
        params = {name: (lo if lo == hi else (lo, hi)) for name, (lo, hi) in plant.bounds.items()}
        name = f"{plant.name or 'P'} Kp"
        return MatrixPlant.from_expressions(out, params, plant.nominal, delay=delay, name=name)

    def controller(self, controllers: Sequence[Any]) -> list[list[Any]]:
        """The full controller ``G = Kp diag(g)``: ``G[i][j] = kp_ij g_j`` (python-control TFs).

        Examples
        --------
        >>> import control
        >>> P = MatrixPlant.from_expressions([["1/(s+1)", "0"], ["0", "2/(s+1)"]], {})
        >>> G = decoupling_precompensator(P).controller([control.tf([1], [1, 0]), 3.0])
        >>> float(G[1][1].num[0][0][0]), float(G[0][1].num[0][0][0])
        (1.5, 0.0)
        """
        if len(controllers) != self.n:
            raise InputError(f"{len(controllers)} loop controllers for a {self.n} x {self.n} pre-compensator")
        import control

        gs = [g if isinstance(g, control.TransferFunction) else control.tf([float(g)], [1.0]) for g in controllers]
        return [[control.minreal(self.tf(i, j) * gs[j], verbose=False) if not _is_zero(self.num[i][j])
                 else control.tf([0.0], [1.0]) for j in range(self.n)] for i in range(self.n)]

    def to_dict(self) -> dict:
        """JSON-ready: kind, how it was made, and the elements ``{"num", "den"}`` row by row."""
        return {"kind": self.kind, "omega": self.omega, "fast_pole": self.fast_pole,
                "filter_order": self.filter_order, "note": self.note,
                "elements": [[{"num": self.num[i][j].tolist(), "den": self.den[i][j].tolist()}
                              for j in range(self.n)] for i in range(self.n)]}


# ----------------------------------------------------------------------------- construction
def _nominal_models(plant: MatrixPlant) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    models = plant.rational_models(None)
    if models is None:
        raise InputError("a dynamic pre-compensator needs a rational plant matrix (expressions in s); "
                         "use kind=\"constant\"")
    out = []
    for i, row in enumerate(models):
        r = []
        for j, m in enumerate(row):
            if float(m.delay[0]) != 0.0:
                raise InputError(f"plant matrix element ({i + 1}, {j + 1}) has a delay: the dynamic pre-compensator "
                                 "inverts a delay-free nominal plant; use kind=\"constant\"")
            r.append((_trim(m.num[0]), _trim(m.den[0])))
        out.append(r)
    return out


def _constant(plant: MatrixPlant, omega: float | None) -> tuple[np.ndarray, str]:
    w = 0.0 if omega is None else float(omega)
    if not np.isfinite(w) or w < 0:
        raise InputError(f"decoupling_precompensator: omega = {omega!r} must be a frequency >= 0 rad/s")
    try:
        P0 = plant.evaluate(np.array(1j * w))
    except InputError:
        P0 = np.full((plant.n, plant.n), np.nan)
    if not np.all(np.isfinite(P0)):
        raise InputError(f"the nominal plant matrix is not finite at omega = {w:g} rad/s (an integrator?): give a "
                         "frequency omega > 0 for a constant pre-compensator")
    cond = np.linalg.cond(P0)
    if not np.isfinite(cond) or cond > 1e12:
        raise InputError(f"the nominal plant matrix is singular at omega = {w:g} rad/s (condition number "
                         f"{cond:.3g}): no decoupling pre-compensator there")
    M = np.linalg.inv(P0)
    if w == 0.0:
        return M.real, "inverse of the nominal plant's DC gain matrix"
    A, B = M.real, M.imag
    a, b, c = np.sum(A * A), np.sum(B * B), np.sum(A * B)
    phi = 0.5 * np.arctan2(-2.0 * c, a - b)
    phi = (phi + np.pi) % np.pi - np.pi            # in [-pi, 0): P0 Kp ~ e^{j phi} I, a common phase lag
    if phi == -np.pi:
        phi = 0.0
    K = np.real(np.exp(1j * phi) * M)
    return K, (f"real approximation of the nominal inverse at {w:g} rad/s: Re(e^(j phi) P0(j w)^-1), "
               f"phi = {np.degrees(phi):.2f} deg")


def _round(p: np.ndarray, digits: int | None) -> np.ndarray:
    if digits is None:
        return p
    return np.array([float(f"{c:.{digits}g}") for c in p])


def _dynamic(plant: MatrixPlant, fast_pole: float | None, digits: int | None
             ) -> tuple[list, list, float | None, int, str]:
    n = plant.n
    el = _nominal_models(plant)
    # column MFD P0 = N D^-1, D = diag(d_j): d_j the product of the distinct denominators of column j
    N = [[np.zeros(1)] * n for _ in range(n)]
    d = []
    for j in range(n):
        uniq: list[np.ndarray] = []
        which = []
        for i in range(n):
            den = el[i][j][1] / el[i][j][1][0]
            hit = next((u for u, q in enumerate(uniq) if q.size == den.size and np.allclose(q, den, rtol=1e-12)),
                       None)
            if hit is None:
                uniq.append(den)
                hit = len(uniq) - 1
            which.append(hit)
        dj = np.ones(1)
        for q in uniq:
            dj = _pmul(dj, q)
        d.append(dj)
        for i in range(n):
            num = el[i][j][0] / el[i][j][1][0]
            rest = np.ones(1)
            for u, q in enumerate(uniq):
                if u != which[i]:
                    rest = _pmul(rest, q)
            N[i][j] = _pmul(num, rest)
    detN = _pdet(N)
    if _is_zero(detN):
        raise InputError("the nominal plant matrix is singular (det P0(s) = 0 for every s): it has no inverse")
    adj = _adjugate(N)
    zeros = np.roots(detN) if detN.size > 1 else np.zeros(0)
    if np.any(zeros.real >= 0):
        bad = ", ".join(f"{z:.4g}" for z in zeros[zeros.real >= 0])
        raise InputError(f"the nominal plant matrix has transmission zeros in the closed right half-plane ({bad}): "
                         "its inverse is unstable; use kind=\"constant\"")
    nums = [[_pmul(d[i], adj[i][j]) for j in range(n)] for i in range(n)]
    rel = [detN.size - nums[i][j].size for i in range(n) for j in range(n) if not _is_zero(nums[i][j])]
    q = max(0, -min(rel))
    if fast_pole is None:
        freqs = [np.abs(zeros)] + [np.abs(np.roots(x)) for row in el for (nu, de) in row for x in (nu, de)
                                   if x.size > 1]
        allf = np.concatenate(freqs) if freqs else np.zeros(0)
        allf = allf[allf > 0]
        fastest = float(allf.max()) if allf.size else 1.0
        wf = 100.0 * fastest
    else:
        wf = float(fast_pole)
        if not np.isfinite(wf) or wf <= 0:
            raise InputError(f"decoupling_precompensator: fast_pole = {fast_pole!r} must be a frequency > 0 rad/s")
    filt = np.ones(1)
    for _ in range(q):
        filt = _pmul(filt, np.array([1.0 / wf, 1.0]))
    den = _pmul(detN, filt)
    lead = den[0]
    den = _round(den / lead, digits)
    nums = [[_round(x / lead, digits) for x in row] for row in nums]
    dens = [[den for _ in range(n)] for _ in range(n)]
    note = (f"nominal inverse P0(s)^-1{'' if digits is None else f' ({digits} significant digits)'} (stable: det N zeros {', '.join(f'{z:.4g}' for z in zeros)}) times "
            + (f"1/(s/{wf:.4g} + 1)^{q}" if q else "1 (already proper)"))
    return nums, dens, wf if q else None, q, note


def decoupling_precompensator(plant: MatrixPlant, kind: str = "constant", omega: float | None = None, *,
                              fast_pole: float | None = None, digits: int | None = 5) -> Precompensator:
    """A decoupling pre-compensator from the nominal plant (see the module docstring for the kinds).

    Parameters
    ----------
    plant : MatrixPlant
        The plant matrix (its nominal point is inverted).
    kind : {"constant", "dynamic"}
    omega : float, optional
        Constant kind: the frequency (rad/s) of the inverse (None or 0: the DC gain).
    fast_pole : float, optional
        Dynamic kind: the pole ``w_f`` (rad/s) of the filter that makes the inverse proper
        (default: 100 times the fastest pole or zero of the nominal plant and its inverse).
    digits : int or None, default 5
        Dynamic kind: significant digits of its coefficients (monic denominator), as an implemented
        controller would have them; the nominal is then decoupled to about ``10^-digits``. None keeps
        every digit: the off-diagonal elements of ``P Kp`` then cancel to rounding noise at the
        nominal point, where no rational model of them can be checked (the in-solve stability and the
        eigenvalue check need one), so exact decoupling is not the default.

    Returns
    -------
    Precompensator

    Raises
    ------
    InputError
        An unknown kind; a singular (or infinite) nominal matrix at ``omega``; for the dynamic kind a
        non-rational or delayed plant, or transmission zeros of the nominal in the closed right
        half-plane (its inverse would be unstable).

    Examples
    --------
    >>> P = MatrixPlant.from_expressions([["7/(4*s+1)", "9/(5*s+1)"], ["3/(8*s+1)", "5/(2*s+1)"]], {})
    >>> Kp = decoupling_precompensator(P, "dynamic")
    >>> s = 1j * 0.3
    >>> np.allclose(P.evaluate(s) @ Kp.frequency_response([0.3])[0], np.eye(2) / (s / Kp.fast_pole + 1), atol=1e-3)
    True
    """
    if not isinstance(plant, MatrixPlant):
        raise InputError(f"decoupling_precompensator needs a MatrixPlant, got {type(plant).__name__}")
    if kind not in _KINDS:
        raise InputError(f"decoupling_precompensator: kind = {kind!r}: expected one of {', '.join(_KINDS)}")
    n = plant.n
    if kind == "constant":
        if fast_pole is not None:
            raise InputError("decoupling_precompensator: fast_pole is for kind=\"dynamic\"")
        K, note = _constant(plant, omega)
        num = tuple(tuple(np.array([float(K[i, j])]) for j in range(n)) for i in range(n))
        den = tuple(tuple(np.ones(1) for _ in range(n)) for _ in range(n))
        return Precompensator("constant", num, den, 0.0 if omega is None else float(omega), None, 0, note)
    if omega is not None:
        raise InputError("decoupling_precompensator: omega is for kind=\"constant\" (the dynamic kind inverts "
                         "the nominal at every frequency)")
    if digits is not None and (isinstance(digits, bool) or not isinstance(digits, int) or not 1 <= digits <= 17):
        raise InputError(f"decoupling_precompensator: digits = {digits!r} must be an integer 1..17 or None")
    nums, dens, wf, q, note = _dynamic(plant, fast_pole, digits)
    return Precompensator("dynamic", tuple(tuple(r) for r in nums), tuple(tuple(r) for r in dens), None, wf, q, note)
