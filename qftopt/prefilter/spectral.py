"""Numpy side of prefilter synthesis: closed-loop extremes, spectral bases, spectral factorization.

With the poles of ``F = N/D`` fixed, the squared magnitude on the axis is

.. math::  |F(j\\omega)|^2 = \\frac{R(\\omega^2)}{|D(j\\omega)|^2}, \\qquad
           R(x) = \\sum_{i=0}^{m} r_i x^i ,

where ``R(omega^2) = |N(j omega)|^2`` is the numerator's *spectral polynomial*:
``|F|^2`` is linear in ``r``, so magnitude tolerances ``Tl <= |F T_k| <= Tu`` for
every plant are linear inequalities (per frequency only the extremes
``min_k |T_k|`` and ``max_k |T_k|`` matter).  Any ``R`` that is nonnegative on
``[0, inf)`` is ``|N|^2`` of a real polynomial ``N`` (spectral factorization:
the roots of ``R(-s^2)``, taken in the left half-plane, with half of every
double root on the axis), so the optimum of the linear programme is a
realizable, minimum-phase numerator.

For a sampled loop (``dt = T``) the same algebra runs in the w' plane
(:mod:`qftopt.wplane`): ``F(z)`` is ``F_w(w)`` with ``w = (2/T)(z - 1)/(z + 1)``
and ``|F(exp(j omega T))| = |F_w(j nu)|``, ``nu = warp(omega, T)``; the bases
take ``nu`` (``nu = inf`` at ``omega = pi/T``, ``z = -1``, is the exact limit)
and :func:`closed_loop_family` evaluates the controller at ``z = exp(j omega T)``.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..exceptions import InputError

__all__ = ["controller_response", "closed_loop_family", "spectral_basis", "spectral_factor", "numerator_basis", "real_poles",
           "pole_pairs", "nonnegative_on_axis"]


def controller_response(controller: tuple, omega: np.ndarray, dt: float | None = None) -> np.ndarray:
    """``G(j omega)`` of ``controller = (num, den)`` (coefficients in s), or ``G(exp(j omega dt))``
    (coefficients in z) when ``dt`` is a sample time; ``omega`` physical (rad/s).

    Examples
    --------
    >>> np.round(controller_response((np.array([1.0]), np.array([1.0, 1.0])), np.array([1.0])), 12).tolist()
    [(0.5-0.5j)]
    >>> round(float(controller_response((np.array([1.0]), np.array([1.0, 0.5])), np.array([np.pi]), 1.0)[0].real), 12)
    -2.0
    """
    w = np.asarray(omega, float)
    x = 1j * w if dt is None else np.exp(1j * w * float(dt))
    with np.errstate(all="ignore"):
        return np.polyval(controller[0], x) / np.polyval(controller[1], x)


def closed_loop_family(fam: Any, controller: tuple, omega: np.ndarray, dt: float | None = None) -> np.ndarray:
    """Complementary sensitivities ``T_k(j omega) = L_k / (1 + L_k)`` of every plant, (n_omega, n_plants).

    With ``dt`` (a sampled family and a discrete controller in z) ``T_k(exp(j omega dt))``.

    Examples
    --------
    >>> from qftopt.verify.family import family_of
    >>> import qftopt as qft
    >>> fam = family_of(qft.UncertainPlant.from_expression("1/s", {}), None, [1.0])
    >>> round(float(abs(closed_loop_family(fam, (np.array([1.0]), np.array([1.0])), np.array([1.0]))[0, 0])), 12)
    0.707106781187
    """
    G = controller_response(controller, omega, dt)
    L = G[:, None] * fam.evaluate(np.asarray(omega, float))
    with np.errstate(all="ignore"):
        return L / (1.0 + L)


def spectral_basis(omega: np.ndarray, degree: int, den: np.ndarray) -> np.ndarray:
    """``A[j, i] = omega_j^(2 i) / |D(j omega_j)|^2``: ``|F(j omega_j)|^2 = A @ r``, shape (n_omega, degree + 1).

    An infinite ``omega`` (``z = -1`` of a w' prefilter) is the limit: ``r_m / d_0^2`` when
    ``degree`` equals the degree of ``D`` (a biproper ``F``), else 0.

    Examples
    --------
    >>> A = spectral_basis(np.array([0.0, 1.0, np.inf]), 1, np.array([1.0, 1.0]))   # D = s + 1
    >>> np.round(A, 12).tolist()
    [[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]]
    """
    w = np.asarray(omega, float)
    inf = np.isinf(w)
    wf = np.where(inf, 1.0, w)
    d2 = np.abs(np.polyval(den, 1j * wf)) ** 2
    A = (wf[:, None] ** (2 * np.arange(degree + 1))[None, :]) / d2[:, None]
    if inf.any():
        den = np.trim_zeros(np.asarray(den, float), "f")
        lim = np.zeros(degree + 1)
        if degree == den.size - 1:
            lim[-1] = 1.0 / den[0] ** 2
        A[inf] = lim
    return A


def numerator_basis(omega: np.ndarray, degree: int, den: np.ndarray) -> np.ndarray:
    """``B[j, i] = (j omega_j)^i / D(j omega_j)``: ``F(j omega_j) = B @ n`` for the numerator
    ``N(s) = sum_i n_i s^i`` (lowest power first), complex (n_omega, degree + 1)."""
    s = 1j * np.asarray(omega, float)
    return (s[:, None] ** np.arange(degree + 1)[None, :]) / np.polyval(den, s)[:, None]


def nonnegative_on_axis(r: np.ndarray, tol: float = 1e-12) -> tuple[bool, np.ndarray]:
    """Whether ``R(x) = sum r_i x^i >= 0`` for every ``x >= 0``; and the ``x >= 0`` where it dips below.

    Examples
    --------
    >>> nonnegative_on_axis(np.array([1.0, -2.0, 1.0]))[0]        # (1 - x)^2
    True
    >>> ok, where = nonnegative_on_axis(np.array([1.0, -3.0, 1.0]))
    >>> ok, np.round(where, 3).tolist()            # negative between the roots 0.38 and 2.62
    (False, [1.5])
    """
    r = np.asarray(r, float)
    scale = max(float(np.max(np.abs(r))), 1e-300)
    if r[-1] < -tol * scale or r[0] < -tol * scale:
        return False, np.array([0.0 if r[0] < 0 else 1e6])
    roots = np.roots(r[::-1]) if np.count_nonzero(r) > 1 else np.zeros(0)
    real = np.sort(roots[(np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots))) & (roots.real > 0)].real)
    if real.size == 0:
        return True, np.zeros(0)
    edges = np.concatenate([[0.0], real, [real[-1] * 2 + 1.0]])
    mids = 0.5 * (edges[1:] + edges[:-1])
    vals = np.polyval(r[::-1], mids)
    bad = mids[vals < -tol * scale * np.maximum(1.0, mids) ** (r.size - 1)]
    return bad.size == 0, bad


def spectral_factor(r: np.ndarray) -> np.ndarray:
    """The minimum-phase numerator ``N`` (highest power first, ``N(0) > 0``) with
    ``|N(j omega)|^2 = R(omega^2)``.

    ``R(-s^2)`` (a polynomial in ``s`` with roots symmetric about both axes)
    is factored; ``N`` takes the left-half-plane roots, and one of each pair
    of (double) roots on the imaginary axis.

    Examples
    --------
    >>> np.round(spectral_factor(np.array([4.0, 1.0])), 12).tolist()     # |s + 2|^2 = w^2 + 4
    [1.0, 2.0]
    """
    r = np.trim_zeros(np.asarray(r, float), "b")
    if r.size == 0 or np.all(r == 0):
        raise InputError("spectral_factor: R is zero")
    m = r.size - 1
    if m == 0:
        return np.array([math.sqrt(max(r[0], 0.0))])
    # R(-s^2) = sum r_i (-1)^i s^(2i), highest power first
    c = np.zeros(2 * m + 1)
    for i, ri in enumerate(r):
        c[2 * m - 2 * i] = ri * (-1) ** i
    roots = np.roots(c)
    lead = abs(r[-1])
    scale = max(1.0, float(np.max(np.abs(roots)))) if roots.size else 1.0
    left = roots[roots.real < -1e-9 * scale]
    axis = roots[np.abs(roots.real) <= 1e-9 * scale]
    axis = np.sort_complex(axis)
    keep = np.concatenate([left, axis[::2]])        # one of each double root on the axis
    n = np.real(np.poly(keep)) * math.sqrt(lead)
    if n.size and np.polyval(n, 0.0) < 0:
        n = -n
    return n


def real_poles(scale: float, count: int, spread: float) -> np.ndarray:
    """``count`` real pole magnitudes log-spaced over ``[scale, scale * spread]`` (``spread = 1``:
    a repeated pole), as the monic denominator's coefficients.

    Examples
    --------
    >>> real_poles(100.0, 2, 1.0).tolist()
    [1.0, 200.0, 10000.0]
    """
    if count == 0:
        return np.array([1.0])
    mags = scale * (spread ** (np.arange(count) / max(count - 1, 1)) if count > 1 else np.ones(1))
    return np.real(np.poly(-mags))


def pole_pairs(scale: float, count: int, damping: float, spread: float = 2.0) -> np.ndarray:
    """``count`` poles as complex pairs of damping ``damping`` (one real pole more when ``count`` is
    odd), natural frequencies log-spaced over ``[scale, scale * spread]``; monic denominator.

    Examples
    --------
    >>> np.round(pole_pairs(10.0, 2, 0.5), 6).tolist()                  # s^2 + 10 s + 100
    [1.0, 10.0, 100.0]
    """
    n_pairs = count // 2
    wn = scale * (spread ** (np.arange(n_pairs) / max(n_pairs - 1, 1)) if n_pairs > 1 else np.ones(max(n_pairs, 1)))
    den = np.array([1.0])
    for w in wn[:n_pairs]:
        den = np.polymul(den, [1.0, 2.0 * damping * w, w * w])
    if count % 2:
        den = np.polymul(den, [1.0, scale])
    return den
