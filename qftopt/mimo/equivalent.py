"""Equivalent plants of sequential loop closing and the bilinear loop bounds.

With a diagonal controller ``G = diag(g_1, ..., g_n)`` and every loop but ``k`` fixed
(``G0``: ``G`` with ``g_k = 0``; loops not designed yet are open, ``g = 0``), the
Sherman-Morrison formula gives every closed-loop element as a bilinear function of ``g_k``::

    S0 = (I + P G0)^-1,   p_e = (S0 P)_kk,   L = p_e g_k
    S_ij = (S0_ij + g_k M_ij) / (1 + L),    M_ij = S0_ij p_e - (S0 P)_ik S0_kj

so ``|S_ij| <= W`` is ``|(alpha + beta L)/(1 + L)| <= W`` with ``alpha = S0_ij``,
``beta = M_ij / p_e`` (exact).  ``T = I - S``, ``P S`` and ``G S`` follow by linearity
(:func:`element_coefficients`).  ``p_e`` is the equivalent plant of loop ``k``: for 2 x 2 with
loop 1 closed, ``p_22 - p_12 p_21 g_1 / (1 + p_11 g_1)``.

For a loop designed while later loops are still unknown, :mod:`.loops` covers them with the
inverse-plant relation on the plant of the remaining loops (:func:`close_loops`).

The rational model of ``p_e`` used by the in-solve stability conditions is exact polynomial
algebra on a right matrix-fraction description ``P = N D^-1`` with ``D = diag(c_j)``, ``c_j``
the least common multiple of the denominators of column ``j``: the closed-loop characteristic
polynomial is ``det(D_G D + N_G N)`` and ``p_e = N_e / Delta_0`` with ``Delta_0`` that polynomial
for ``G0`` and ``N_e`` the same determinant with row ``k`` replaced by row ``k`` of ``N``
(:func:`equivalent_models`).

Examples
--------
>>> import numpy as np
>>> P = np.array([[[[2.0, 1.0], [0.5, 3.0]]]], dtype=complex)       # (n_w=1, n_p=1, 2, 2)
>>> g = np.array([[4.0, 0.0]])                                        # loop 1 closed with g_1 = 4
>>> complex(equivalent_plant(P, g, 1)[0, 0]).real                    # 3 - 1*4*0.5/(1 + 2*4)
2.7777777777777777
"""
from __future__ import annotations

import itertools
from typing import Any, Sequence

import numpy as np

from ..exceptions import InputError
from ..plant import RationalModels

__all__ = ["close_loops", "controller_values", "element_coefficients",
           "equivalent_models", "equivalent_plant", "sensitivity_bounds"]

_KINDS = ("S", "T", "PS", "GS")


def controller_values(controllers: Sequence[Any], omega: Any) -> np.ndarray:
    """``g_i(j omega)`` of a diagonal controller, shape ``(n_w, n)``; ``None`` entries (open loops) are 0.

    Examples
    --------
    >>> import control
    >>> controller_values([control.tf([2.0], [1.0]), None], [1.0]).tolist()
    [[(2+0j), 0j]]
    """
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    out = np.zeros((om.size, len(controllers)), dtype=complex)
    for i, g in enumerate(controllers):
        if g is None:
            continue
        if np.isscalar(g):
            out[:, i] = complex(g)
        else:
            num, den = np.asarray(g.num[0][0], float), np.asarray(g.den[0][0], float)
            s = 1j * om
            out[:, i] = np.polyval(num, s) / np.polyval(den, s)
    return out


def _open(g: np.ndarray, k: int) -> np.ndarray:
    g0 = np.array(g, dtype=complex, copy=True)
    g0[:, k] = 0.0
    return g0


def _s0(P: np.ndarray, g0: np.ndarray) -> np.ndarray:
    """``(I + P G0)^-1`` batched over (n_w, n_p)."""
    n = P.shape[-1]
    A = np.eye(n) + P * g0[:, None, None, :]
    return np.linalg.inv(A)


def equivalent_plant(P: np.ndarray, g: np.ndarray, k: int) -> np.ndarray:
    """The equivalent plant ``p_e = ((I + P G0)^-1 P)_kk`` of loop ``k`` (0-based), shape (n_w, n_p).

    ``g`` (n_w, n) holds the other loops' controllers (0 = open); ``g[:, k]`` is ignored.
    """
    S0 = _s0(P, _open(g, k))
    return np.einsum("wpm,wpm->wp", S0[:, :, k, :], P[:, :, :, k])


def element_coefficients(P: np.ndarray, g: np.ndarray, k: int, kind: str, i: int, j: int
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(alpha, beta, p_e)`` of element ``(i, j)`` (0-based) of ``kind`` in {"S", "T", "PS", "GS"}:
    ``X_ij = (alpha + beta L) / (1 + L)``, ``L = p_e g_k``, exact, shapes (n_w, n_p).

    Examples
    --------
    >>> P = np.array([[[[2.0, 1.0], [0.5, 3.0]]]], dtype=complex)
    >>> g = np.array([[4.0, 5.0]])
    >>> a, b, pe = element_coefficients(P, g, 1, "S", 0, 0)
    >>> L = pe * 5.0
    >>> S = np.linalg.inv(np.eye(2) + P[0, 0] * g[0])
    >>> bool(np.isclose((a + b * L) / (1 + L), S[0, 0]).all())
    True
    """
    if kind not in _KINDS:
        raise InputError(f"element kind must be one of {_KINDS}, got {kind!r}")
    g0 = _open(g, k)
    S0 = _s0(P, g0)
    S0P = S0 @ P
    pe = S0P[:, :, k, k]
    # M = S0 p_e - (S0 P)[:, k] S0[k, :]  (all i, j)
    M = S0 * pe[..., None, None] - S0P[:, :, :, k][..., :, None] * S0[:, :, k, :][..., None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == "S":
            a, b = S0[:, :, i, j], M[:, :, i, j] / pe
        elif kind == "T":
            d = 1.0 if i == j else 0.0
            a, b = d - S0[:, :, i, j], d - M[:, :, i, j] / pe
        elif kind == "PS":
            a = np.einsum("wpm,wpm->wp", P[:, :, i, :], S0[:, :, :, j])
            b = np.einsum("wpm,wpm->wp", P[:, :, i, :], M[:, :, :, j]) / pe
        else:  # GS: g_i s_ij; for i == k, g_k s_kj = (S0_kj / p_e) L / (1 + L) (M_kj = 0)
            if i == k:
                a, b = np.zeros_like(pe), S0[:, :, k, j] / pe
            else:
                gi = g[:, i][:, None]
                a, b = gi * S0[:, :, i, j], gi * M[:, :, i, j] / pe
    return a, b, pe


def close_loops(P: np.ndarray, g: np.ndarray, closed: Sequence[int]) -> tuple[np.ndarray, list[int]]:
    """The plant seen by the remaining loops with the loops ``closed`` (0-based) closed, one at a time
    (``Q' = Q - Q[:, d] g_d Q[d, :] / (1 + Q_dd g_d)``); returns it, shape (n_w, n_p, r, r), and the
    remaining loop indices in order.

    Examples
    --------
    >>> P = np.array([[[[2.0, 1.0], [0.5, 3.0]]]], dtype=complex)
    >>> Q, rest = close_loops(P, np.array([[4.0, 0.0]]), [0])
    >>> rest, complex(Q[0, 0, 0, 0]).real
    ([1], 2.7777777777777777)
    """
    Q = np.array(P, dtype=complex, copy=True)
    idx = list(range(P.shape[-1]))
    for d in closed:
        p = idx.index(d)
        gd = g[:, d][:, None]
        denom = 1.0 + Q[:, :, p, p] * gd
        Q = Q - (Q[:, :, :, p][..., :, None] * Q[:, :, p, :][..., None, :]) * (gd / denom)[..., None, None]
        keep = [m for m in range(len(idx)) if m != p]
        Q = Q[:, :, keep][:, :, :, keep]
        idx.pop(p)
    return Q, idx


def sensitivity_bounds(specs: Sequence[Any], omega: np.ndarray, n: int) -> np.ndarray:
    """``b_ij(omega)``: the smallest bound of the Sensitivity specs on element ``(i, j)`` that apply at
    each frequency (their band), ``inf`` where none does; shape (n_w, n, n) (0-based indices).
    """
    from ..specs import Sensitivity

    om = np.asarray(omega, dtype=float)
    b = np.full((om.size, n, n), np.inf)
    for spec in specs:
        if type(spec) is not Sensitivity or spec.element is None:
            continue
        i, j = spec.element[0] - 1, spec.element[1] - 1
        m = spec.applies(om, design=False)
        if m.any():
            b[m, i, j] = np.minimum(b[m, i, j], spec.weight(om[m]))
    return b


# ------------------------------------------------------------------ rational models
def _pmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise polynomial product (rows broadcast), highest power first."""
    m = max(a.shape[0], b.shape[0])
    a = np.broadcast_to(a, (m, a.shape[1]))
    b = np.broadcast_to(b, (m, b.shape[1]))
    out = np.zeros((m, a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i:i + b.shape[1]] += a[:, i:i + 1] * b
    return out


def _padd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    m = max(a.shape[0], b.shape[0])
    w = max(a.shape[1], b.shape[1])
    out = np.zeros((m, w))
    out[:, w - a.shape[1]:] += a
    out[:, w - b.shape[1]:] += b
    return out


def _pade_rows(tau: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Padé approximant of ``exp(-tau s)`` per row: numerator and denominator (n, order + 1)."""
    from math import factorial

    c = np.array([factorial(2 * order - i) * factorial(order) / (factorial(2 * order) * factorial(i)
                                                                 * factorial(order - i)) for i in range(order + 1)])
    powers = tau[:, None] ** np.arange(order + 1)[None, :]
    den = (c * powers)[:, ::-1]
    num = (c * powers * (-1.0) ** np.arange(order + 1))[:, ::-1]
    return num, den


def _trim(a: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(np.any(np.abs(a) > 0, axis=0))
    return a[:, nz[0]:] if nz.size else a[:, -1:]


def _same_rows(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = _trim(a), _trim(b)
    if a.shape != b.shape:
        return False
    scale = np.maximum(np.max(np.abs(a), axis=1, keepdims=True), 1e-300)
    return bool(np.allclose(a / scale, b / scale, rtol=1e-12, atol=1e-14))


def _element_fractions(models: Sequence[Sequence[RationalModels]], pade_order: int) -> list[list[tuple]]:
    out = []
    for row in models:
        orow = []
        for m in row:
            num, den = np.asarray(m.num, float), np.asarray(m.den, float)
            if np.any(m.delay > 0):
                pn, pd = _pade_rows(np.asarray(m.delay, float), pade_order)
                num, den = _pmul(num, pn), _pmul(den, pd)
            if np.all(num == 0):
                den = np.ones((num.shape[0], 1))
            orow.append((_trim(num), _trim(den)))
        out.append(orow)
    return out


def _column_mfd(fr: list[list[tuple]]) -> tuple[list[list[np.ndarray]], list[np.ndarray]]:
    """``N`` (n x n of (n_p, .)) and the column denominators ``c_j`` with ``P = N diag(c)^-1``: ``c_j``
    the product of the distinct denominators of column ``j`` (identical rows detected)."""
    n = len(fr)
    N = [[None] * n for _ in range(n)]
    cols = []
    for j in range(n):
        distinct: list[np.ndarray] = []
        for i in range(n):
            d = fr[i][j][1]
            if d.shape[1] == 1 and np.all(d == d[:, :1]):
                continue
            if not any(_same_rows(d, e) for e in distinct):
                distinct.append(d)
        c = np.ones((fr[0][0][0].shape[0], 1))
        for d in distinct:
            c = _pmul(c, d)
        cols.append(c)
        for i in range(n):
            num, d = fr[i][j]
            if d.shape[1] == 1:                       # a constant denominator (a zero or constant element)
                N[i][j] = _pmul(num / d, c)
                continue
            pos = next(q for q, e in enumerate(distinct) if _same_rows(d, e))
            other = np.ones((1, 1))
            for q, e in enumerate(distinct):
                if q != pos:
                    other = _pmul(other, e)
            e = _trim(distinct[pos])
            N[i][j] = _pmul(num * (e[:, :1] / _trim(d)[:, :1]), other)
    return N, cols


def _pdet(M: list[list[np.ndarray]]) -> np.ndarray:
    """Determinant of a polynomial matrix (rows of polynomials per plant), Leibniz expansion."""
    n = len(M)
    if n > 5:
        raise InputError(f"rational equivalent plants are built for plant matrices up to 5 x 5, not {n} x {n}")
    total = np.zeros((M[0][0].shape[0], 1))
    for perm in itertools.permutations(range(n)):
        sign = np.linalg.det(np.eye(n)[list(perm)])
        term = np.ones((1, 1))
        for i, j in enumerate(perm):
            term = _pmul(term, M[i][j])
        total = _padd(total, np.round(sign) * term)
    return total


def _tf_rows(g: Any) -> tuple[np.ndarray, np.ndarray]:
    if g is None:
        return np.zeros((1, 1)), np.ones((1, 1))
    return np.atleast_2d(np.asarray(g.num[0][0], float)), np.atleast_2d(np.asarray(g.den[0][0], float))


def equivalent_models(models: Sequence[Sequence[RationalModels]], controllers: Sequence[Any], k: int, *,
                      pade_order: int = 3) -> RationalModels:
    """Rational models ``N_e / Delta_0`` of the equivalent plant of loop ``k`` (0-based) for every plant:
    ``Delta_0 = det(D_G0 D + N_G0 N)`` (the characteristic polynomial with loop ``k`` open) and
    ``N_e`` the same with row ``k`` replaced by row ``k`` of ``N``. Delays by Padé (``pade_order``).

    Examples
    --------
    >>> import control
    >>> from qftopt.mimo import MatrixPlant
    >>> P = MatrixPlant.from_expressions([["1/(s+1)", "0.5/(s+1)"], ["0.2/(s+2)", "1/(s+2)"]], {})
    >>> m = equivalent_models(P.rational_models(), [control.tf([3.0], [1.0]), None], 1)
    >>> w = 1j * 0.7
    >>> Pw = P.frequency_response([0.7])
    >>> ref = equivalent_plant(Pw, np.array([[3.0, 0.0]]), 1)[0, 0]
    >>> bool(np.isclose(np.polyval(m.num[0], w) / np.polyval(m.den[0], w), ref))
    True
    """
    fr = _element_fractions(models, pade_order)
    n = len(fr)
    N, cols = _column_mfd(fr)
    # an open loop m != k contributes the factor c_m to both determinants (its row is c_m e_m):
    # drop it, so that p_e has no common factor (a hidden mode of the open loop)
    active = [i for i in range(n) if i == k or controllers[i] is not None]
    rows0, rowsk = [], []
    for i in active:
        gn, gd = _tf_rows(None if i == k else controllers[i])
        row = []
        for j in active:
            e = _pmul(gn, N[i][j])
            if i == j:
                e = _padd(e, _pmul(gd, cols[j]))
            row.append(e)
        rows0.append(row)
        rowsk.append(row if i != k else [N[k][j] for j in active])
    delta0 = _trim(_pdet(rows0))
    ne = _trim(_pdet(rowsk))
    lead = delta0[:, :1]
    if np.any(lead == 0):
        raise InputError(f"loop {k + 1}: the characteristic polynomial with this loop open vanishes identically")
    return RationalModels(ne / lead, delta0 / lead, np.zeros(delta0.shape[0]))
