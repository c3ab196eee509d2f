"""Poles and zeros of the prefilter together: a smooth max-min margin programme (SciPy SLSQP).

The LP of :mod:`.lp` needs the poles fixed; when the tolerance band is thin
(the FJR's is 0.009 dB wide at 3.2 rad/s, and the required ``|F|`` has a
0.03 dB bump near the plant's resonance) no pole set of a grid leaves room,
although poles a little elsewhere would.  Here ``F`` is parametrized like a
controller (:class:`~qftopt.controllers.ControllerStructure`: gain, real roots
``-exp(theta)``, pairs ``(log omega_n, zeta)``: stable and minimum phase by
construction) and

    maximize mu   subject to   L_j + mu w_j <= 20 log10 |F(j omega_j)| <= U_j - mu w_j

with ``[L_j, U_j]`` the allowed interval of ``|F|`` in dB at every LP row and
``w_j`` half its width, so that ``mu`` is the fraction of the room kept as
margin (the LP's ``t``); rows without room (the DC gain) are equalities.  The
gradients are analytic (``log_response_jacobian``); the starts are the best
pole sets of the LP search (their spectral factors), for every real/complex
split of the roots.

For a sampled loop (``dt = T``) the structure is the discrete one
(``ControllerStructure(zeros, poles, dt=T)``: roots in the left half
w'-plane, inside the unit circle in z): the rows stay at the physical
frequencies (``log_response`` evaluates ``F_w(j warp(omega, T))``, with the
exact limit at ``omega = pi/T``), the starts and the result are the w'
forms ``F_w`` (continuous-looking transfer functions).
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..controllers import ControllerStructure
from ..exceptions import InputError

__all__ = ["refine_roots"]

DB = 20.0 / math.log(10.0)


def _rows_db(rows: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    L = 10.0 * np.log10(rows.lo)
    U = 10.0 * np.log10(rows.hi)
    w = 0.5 * (U - L)
    tight = w < 1e-9
    return L, U, w, tight


def _start(structure: ControllerStructure, F: Any, band: tuple) -> np.ndarray | None:
    """The parameters of the start ``F`` (in the structure's plane: s, or w' when discrete)."""
    try:
        return structure.from_polynomials(np.asarray(F.num[0][0], float), np.asarray(F.den[0][0], float))
    except InputError:
        return None


def _plane_tf(structure: ControllerStructure, x: np.ndarray) -> Any:
    """``F`` of the parameters, in the structure's plane (s, or the w' form of a discrete one)."""
    import control

    return structure.to_tf(x) if structure.dt is None else control.tf(*structure.polynomials(x))


def _solve(structure: ControllerStructure, x0: np.ndarray, omega: np.ndarray, L: np.ndarray, U: np.ndarray,
           w: np.ndarray, tight: np.ndarray, bounds: tuple, max_iter: int) -> tuple[np.ndarray, float]:
    from scipy.optimize import minimize

    n = x0.size
    free = ~tight

    def mag(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lm, _ = structure.log_response(x, omega)
        Jm, _ = structure.log_response_jacobian(x, omega)
        return DB * lm, DB * Jm

    m0, _ = mag(x0)
    mu0 = float(np.min(np.minimum(m0[free] - L[free], U[free] - m0[free]) / w[free])) if np.any(free) else 0.0
    z0 = np.r_[x0, max(mu0, -1e3) - 1e-3]

    def cons_ineq(z: np.ndarray) -> np.ndarray:
        m, _ = mag(z[:n])
        mu = z[n]
        return np.r_[m[free] - L[free] - mu * w[free], U[free] - m[free] - mu * w[free]]

    def jac_ineq(z: np.ndarray) -> np.ndarray:
        _, J = mag(z[:n])
        Jf = J[free]
        return np.vstack([np.c_[Jf, -w[free]], np.c_[-Jf, -w[free]]])

    cons = [{"type": "ineq", "fun": cons_ineq, "jac": jac_ineq}]
    if np.any(tight):
        c = 0.5 * (L[tight] + U[tight])
        cons.append({"type": "eq", "fun": lambda z: mag(z[:n])[0][tight] - c,
                     "jac": lambda z: np.c_[mag(z[:n])[1][tight], np.zeros(int(tight.sum()))]})
    lo, hi = bounds
    with np.errstate(all="ignore"):
        res = minimize(lambda z: -z[n], z0, jac=lambda z: np.r_[np.zeros(n), -1.0], method="SLSQP",
                       bounds=list(zip(lo, hi)) + [(-1e3, 1.0)], constraints=cons,
                       options={"maxiter": max_iter, "ftol": 1e-12})
    z = np.asarray(res.x, float)
    x = np.clip(z[:n], lo, hi)
    m, _ = mag(x)
    mu = float(np.min(np.minimum(m[free] - L[free], U[free] - m[free]) / w[free])) if np.any(free) else 0.0
    if np.any(tight) and np.max(np.abs(m[tight] - 0.5 * (L[tight] + U[tight]))) > 1e-7:
        mu = min(mu, -1.0)      # the DC gain is off: not a solution
    return x, mu


def refine_roots(rows: Any, zeros: int, poles: int, starts: Sequence[Any], band: tuple, *,
                 max_iter: int = 200, accept: float = 0.5, dt: float | None = None
                 ) -> tuple[Any, float, ControllerStructure | None]:
    """The prefilter ``F`` (zeros/poles) with the largest margin fraction ``mu`` on the LP rows.

    Parameters
    ----------
    rows : object with ``omega``, ``lo``, ``hi``
        The tolerance rows (allowed interval of ``|F|^2``).
    zeros, poles : int
    starts : sequence of control.TransferFunction
        Starting prefilters (the LP's best pole sets); every real/complex split
        of the structure is tried from each that fits it.
    band : (float, float)
        Root magnitudes stay within ``[band[0] / 100, band[1] * 100]``.
    accept : float
        Stop trying further starts and splits once this margin fraction is reached.
    dt : float, optional
        Sample time of a sampled loop: ``rows.omega`` and ``band`` stay physical,
        ``starts`` and ``F`` are w' forms (module docstring).

    Returns
    -------
    F : control.TransferFunction or None
    mu : float
        Margin fraction (``>= 0``: every row met; ``nan`` without a result).
    structure : ControllerStructure or None
        The split found.

    Examples
    --------
    >>> import control
    >>> from types import SimpleNamespace
    >>> w = np.array([1e-4, 1.0, 10.0])                      # |F|^2: 1 at DC, ~0.5 at 1, ~0.01 at 10 rad/s
    >>> rows = SimpleNamespace(omega=w, lo=np.array([1.0, 0.45, 0.008]), hi=np.array([1.0, 0.55, 0.012]))
    >>> F, mu, st = refine_roots(rows, 0, 1, [control.tf([2.0], [1.0, 2.0])], (1e-4, 10.0))
    >>> bool(mu > 0), round(float(abs(F(1e-4j))), 6)
    (True, 1.0)
    """
    L, U, w, tight = _rows_db(rows)
    base = ControllerStructure(zeros, poles, dt=dt)
    best: tuple[Any, float, Any] = (None, -math.inf, None)
    # the splits that fit a start come first (they start where the LP was); half the room is enough
    tries = [(st, F0, _start(st, F0, band)) for F0 in starts for st in base.variants()]
    tries.sort(key=lambda it: it[2] is None)
    for st, F0, x0 in tries:
        if best[1] >= accept:
            break
        bounds = st.bounds(band[0] / 100.0, band[1] * 100.0)
        if x0 is None:
            x0 = st.spread_start(band[0], band[1] * 10.0, gain=1.0)
            lm, _ = st.log_response(x0, np.array([rows.omega[0]]))
            x0[0] -= lm[0] - 0.25 * math.log(rows.lo[0] * rows.hi[0])    # the DC row's centre
        x, mu = _solve(st, np.clip(x0, *bounds), rows.omega, L, U, w, tight, bounds, max_iter)
        if mu > best[1]:
            best = (_plane_tf(st, x), mu, st)
    if best[0] is None:
        return None, math.nan, None
    return best
