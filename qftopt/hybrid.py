"""Hybrid loop simulation: continuous plants, zero-order hold, sampled controller.

:func:`hybrid_step` simulates the unit-step response of the sampled-data loop

* ``r[k]``: the unit step, through the discrete prefilter ``F(z)`` if given;
* ``e[k] = r[k] - y(kT)``, ``u[k] = G_d(z) e`` (a discrete controller, ``dt = T``);
* ``u`` held constant on ``[kT, (k+1)T)`` (zero-order hold);
* each continuous plant ``P_i(s) = num_i(s) / den_i(s) * exp(-tau_i s)`` driven by the
  held ``u``, its output computed on ``points_per_sample`` points per period.

The propagation is exact between the samples (no integrator): with the delay split as
``tau = kd T + theta`` (:func:`qftopt.zoh.split_delay`, ``0 <= theta < T``), the plant's
input on ``[kT, (k+1)T)`` is ``u[k-kd-1]`` before ``kT + theta`` and ``u[k-kd]`` after
(``u[j] = 0`` for ``j < 0``). At ``t = kT + s``, ``0 <= s <= T``,

``x(kT + s) = e^{A s} x(kT) + e^{A (s - a)} Gamma(a) u_old + Gamma(s - a) u_new``

with ``a = min(s, theta)`` and ``Gamma(s) = int_0^s e^{A r} dr B``, all read off the
matrix exponential of the augmented matrix ``[[A, B], [0, 0]]``
(:func:`qftopt.zoh._expm_batched`), computed once for the fine points of one period and
stacked over the plants that share a state dimension. The only loops run over the state
dimensions present and over the sampling periods.

A biproper plant without delay (``D != 0``, ``tau = 0``) closes an algebraic loop at the
instants (``y(kT)`` depends on ``u[k]``); it is solved exactly,
``u[k] = (C_c x_c + D_c (r[k] - C x)) / (1 + D_c D)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from qftopt.exceptions import InputError
from qftopt.plant import RationalModels
from qftopt.zoh import _degrees, _expm_batched, _normalized, split_delay

__all__ = ["HybridResponse", "hybrid_step"]

# relative tolerance when two sample times are compared
_DT_RTOL = 1e-12


@dataclass(frozen=True, eq=False)
class HybridResponse:
    """Unit-step response of the hybrid loop, one row per plant.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
        Fine time grid ``j T / points_per_sample``, ``j = 0 .. N * points_per_sample``;
        it contains every sampling instant ``kT``, ``k = 0 .. N`` (``N T >= t_end``).
    y : ndarray, shape (n_plants, n_t)
        Plant output on ``t`` (right-continuous: at a switching instant, the value with
        the new input).
    u : ndarray, shape (n_plants, n_t)
        The held controller output ``u[k]`` on ``[kT, (k+1)T)`` (before the delay).
    y_samples : ndarray, shape (n_plants, N + 1)
        ``y(kT)``, the output at the sampling instants (what the controller sees).
    ripple : ndarray, shape (n_plants,)
        Inter-sample excursion: the largest distance, over every period ``k`` and every
        grid point ``t`` of ``[kT, (k+1)T]``, from ``y(t)`` to the interval between
        ``y(kT)`` and ``y((k+1)T)``, i.e. ``max(0, y(t) - max(y_k, y_k+1),
        min(y_k, y_k+1) - y(t))``. It is the part of the motion that the samples do not
        show (0 for a monotone motion within every period, hence for a pure gain).
    status : str
        ``"ok"``, or ``"nonfinite"`` if the response overflowed (an unstable loop).
    message : str
        Human-readable summary.
    dt : float
        The sample time ``T``.

    Examples
    --------
    >>> import control, numpy as np
    >>> from qftopt.plant import RationalModels
    >>> m = RationalModels(np.array([[1.0]]), np.array([[1.0, 1.0]]), np.zeros(1))
    >>> r = hybrid_step(m, control.tf([0.5], [1, -1], 0.1), t_end=1.0, points_per_sample=4)
    >>> r.status, r.y.shape, r.y_samples.shape
    ('ok', (1, 41), (1, 11))
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    y_samples: np.ndarray
    ripple: np.ndarray
    status: str
    message: str
    dt: float

    def __repr__(self) -> str:
        return (f"HybridResponse(status={self.status!r}, {self.y.shape[0]} plants, "
                f"{self.y_samples.shape[1] - 1} periods of T={self.dt:g} s, "
                f"{self.t.size} points, max ripple={np.max(self.ripple, initial=0.0):.3g})")

    @property
    def success(self) -> bool:
        """``True`` if ``status == "ok"``."""
        return self.status == "ok"


def hybrid_step(plants: RationalModels, controller: Any, prefilter: Any = None, *,
                t_end: float, points_per_sample: int = 20,
                dt: float | None = None) -> HybridResponse:
    """Unit-step response of continuous plants under ZOH with a sampled controller.

    Parameters
    ----------
    plants : RationalModels
        ``n`` proper continuous plants (with their delays, any delay >= 0).
    controller : control.TransferFunction
        The discrete SISO controller ``G_d(z)``, proper, ``dt = T > 0``.
    prefilter : control.TransferFunction, optional
        A discrete SISO prefilter ``F(z)`` on the reference, with the same ``dt``.
    t_end : float
        Simulated time (> 0); the grid ends at the first instant ``N T >= t_end``.
    points_per_sample : int, optional
        Grid points per sampling period (>= 1); 1 gives the instants only.
    dt : float, optional
        The expected sample time; if given, the controller's ``dt`` must equal it.

    Returns
    -------
    HybridResponse

    Raises
    ------
    InputError
        A controller or prefilter that is not a discrete SISO proper transfer function,
        sample times that differ, ``t_end <= 0``, ``points_per_sample < 1``, plants that
        are not a RationalModels, or an improper plant (the message names it).

    Examples
    --------
    >>> import control, numpy as np
    >>> from qftopt.plant import RationalModels
    >>> m = RationalModels(np.array([[2.0]]), np.array([[1.0, 2.0]]), np.array([0.15]))
    >>> r = hybrid_step(m, control.tf([0.2, 0.0], [1, -1], 0.1), t_end=20.0)
    >>> bool(abs(r.y_samples[0, -1] - 1.0) < 1e-3)
    True
    """
    T = _check_discrete(controller, "controller")
    if dt is not None and not np.isclose(float(dt), T, rtol=_DT_RTOL, atol=0.0):
        raise InputError(f"hybrid_step: the controller's dt = {T!r} differs from the "
                         f"sample time given, dt = {dt!r}")
    if prefilter is not None:
        Tf = _check_discrete(prefilter, "prefilter")
        if not np.isclose(Tf, T, rtol=_DT_RTOL, atol=0.0):
            raise InputError(f"hybrid_step: the prefilter's dt = {Tf!r} differs from the "
                             f"controller's dt = {T!r}")
    n_per, m_pts = _check_grid(t_end, points_per_sample, T)
    num, den, order, kd, theta = _check_plants(plants, T)
    ctrl = _companion(*_tf_coefs(controller))
    ref = _step_sequence(prefilter, n_per)
    n_plants, n_t = len(plants), n_per * m_pts + 1
    y = np.zeros((n_plants, n_t))
    u = np.zeros((n_plants, n_per + 1))
    for n_states in np.unique(order):
        rows = np.flatnonzero(order == n_states)
        w = int(n_states) + 1
        y[rows], u[rows] = _simulate_group(num[rows, -w:], den[rows, -w:], kd[rows],
                                           theta[rows], ctrl, ref, T, m_pts)
    return _response(y, u, n_per, m_pts, T)


# -- checks -----------------------------------------------------------------------------
def _check_discrete(G: Any, what: str) -> float:
    """Return the sample time of a discrete SISO proper finite transfer function."""
    import control   # here, not at import: python-control imports matplotlib
    if not isinstance(G, control.TransferFunction):
        raise InputError(f"hybrid_step: the {what} must be a control.TransferFunction, "
                         f"got {type(G).__name__}")
    if not G.issiso():
        raise InputError(f"hybrid_step: the {what} must be SISO, got {G.noutputs} "
                         f"outputs x {G.ninputs} inputs")
    if G.dt in (0, None) or G.dt is True or G.dt is False:
        raise InputError(f"hybrid_step: the {what} must be discrete with a numeric "
                         f"dt = T > 0, got dt = {G.dt!r} (continuous or unspecified)")
    T = float(G.dt)
    if not np.isfinite(T) or T <= 0:
        raise InputError(f"hybrid_step: the {what}'s dt must be finite and > 0, got "
                         f"{G.dt!r}")
    num, den = _tf_coefs(G, what)
    if num.size > den.size:
        raise InputError(f"hybrid_step: the {what} is improper (numerator degree "
                         f"{num.size - 1} > denominator degree {den.size - 1}); a sampled "
                         "controller must be causal")
    return T


def _tf_coefs(G: Any, what: str = "controller") -> tuple[np.ndarray, np.ndarray]:
    """Trimmed real (num, den) of a SISO transfer function."""
    num = np.atleast_1d(np.asarray(G.num[0][0], dtype=float))
    den = np.atleast_1d(np.asarray(G.den[0][0], dtype=float))
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError(f"hybrid_step: the {what} has non-finite coefficients")
    den = np.trim_zeros(den, "f")
    num = np.trim_zeros(num, "f")
    if den.size == 0:
        raise InputError(f"hybrid_step: the {what} has a zero denominator")
    return (num if num.size else np.zeros(1)), den


def _check_grid(t_end: Any, points: Any, T: float) -> tuple[int, int]:
    """Number of periods ``N`` (``N T >= t_end``) and points per period."""
    if isinstance(t_end, bool) or not isinstance(t_end, (int, float, np.integer,
                                                         np.floating)):
        raise InputError(f"hybrid_step: t_end must be a real number of seconds, got "
                         f"{t_end!r}")
    if not np.isfinite(t_end) or t_end <= 0:
        raise InputError(f"hybrid_step: t_end must be finite and > 0, got {t_end!r}")
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) \
            or points < 1:
        raise InputError(f"hybrid_step: points_per_sample must be an integer >= 1, got "
                         f"{points!r}")
    return max(1, int(np.ceil(float(t_end) / T * (1 - 1e-12)))), int(points)


def _check_plants(plants: Any, T: float) -> tuple[np.ndarray, ...]:
    """Normalized num, den, order, whole delay periods and fractional delays."""
    if not isinstance(plants, RationalModels):
        raise InputError(f"hybrid_step: plants must be a RationalModels, got "
                         f"{type(plants).__name__}")
    order, deg_num = _degrees(plants.den), _degrees(plants.num)
    if np.any(deg_num > order):
        i = int(np.flatnonzero(deg_num > order)[0])
        raise InputError(f"hybrid_step: plant {i} is improper (numerator degree "
                         f"{deg_num[i]} > denominator degree {order[i]}); a plant "
                         "driven by a held input must be proper")
    num, den, order = _normalized(plants)
    kd, theta = split_delay(plants.delay, T)
    return num, den, order, kd, theta


# -- realizations -----------------------------------------------------------------------
@dataclass(frozen=True)
class _StateSpace:
    a: np.ndarray   # (n, n) or (m, n, n)
    b: np.ndarray   # (n,)
    c: np.ndarray   # (n,) or (m, n)
    d: Any          # float or (m,)


def _companion(num: np.ndarray, den: np.ndarray) -> _StateSpace:
    """Controllable canonical realization of one proper ``num/den`` (any variable)."""
    n = den.size - 1
    num = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    den = den / den[0]
    a = np.zeros((n, n))
    if n:
        a[0] = -den[1:]
        a[np.arange(1, n), np.arange(n - 1)] = 1.0
    b = np.zeros(n)
    if n:
        b[0] = 1.0
    return _StateSpace(a, b, num[1:] - num[0] * den[1:], float(num[0]))


def _step_sequence(prefilter: Any, n_per: int) -> np.ndarray:
    """``r[k]``, ``k = 0..N``: the unit step, through the prefilter if given."""
    if prefilter is None:
        return np.ones(n_per + 1)
    f = _companion(*_tf_coefs(prefilter, "prefilter"))
    x = np.zeros(f.b.size)
    r = np.empty(n_per + 1)
    for k in range(n_per + 1):
        r[k] = f.c @ x + f.d
        x = f.a @ x + f.b
    return r


# -- the simulation ---------------------------------------------------------------------
def _period_maps(a_mat: np.ndarray, theta: np.ndarray, T: float, m_pts: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``e^{A s}``, old- and new-input vectors at ``s = j T / m_pts``, ``j = 0..m_pts``.

    Returns (m, m_pts + 1, n, n), (m, m_pts + 1, n), (m, m_pts + 1, n).
    """
    m, n = a_mat.shape[0], a_mat.shape[1]
    s = np.arange(m_pts + 1) * (T / m_pts)
    s[-1] = T
    a_old = np.minimum(s[None, :], theta[:, None])              # (m, J)
    a_new = s[None, :] - a_old
    aug = np.zeros((m, n + 1, n + 1))
    aug[:, :n, :n] = a_mat
    aug[:, 0, n] = 1.0                                          # B = e1
    stack = np.concatenate([s[None, :].repeat(m, 0), a_old, a_new], axis=1)  # (m, 3J)
    e = _expm_batched((aug[:, None] * stack[:, :, None, None]).reshape(-1, n + 1, n + 1))
    e = e.reshape(m, 3, m_pts + 1, n + 1, n + 1)
    phi = e[:, 0, :, :n, :n]
    gamma_old = np.einsum("mjik,mjk->mji", e[:, 2, :, :n, :n], e[:, 1, :, :n, n])
    gamma_new = e[:, 2, :, :n, n]
    return phi, gamma_old, gamma_new


def _simulate_group(num: np.ndarray, den: np.ndarray, kd: np.ndarray, theta: np.ndarray,
                    ctrl: _StateSpace, ref: np.ndarray, T: float, m_pts: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Fine output and held input of ``m`` plants of one order ``n`` (monic ``den``)."""
    m, n = num.shape[0], num.shape[1] - 1
    n_per = ref.size - 1
    d_p = num[:, 0]
    c_p = num[:, 1:] - d_p[:, None] * den[:, 1:]
    a_mat = np.zeros((m, n, n))
    if n:
        a_mat[:, 0, :] = -den[:, 1:]
        a_mat[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        phi, g_old, g_new = _period_maps(a_mat, theta, T, m_pts)
    j_old = (np.arange(m_pts + 1)[None, :] * (T / m_pts)) < theta[:, None]   # (m, J)
    alg = (kd == 0) & (theta == 0)          # y(kT) depends on u[k]: algebraic loop
    gain = 1.0 + ctrl.d * d_p * alg
    if np.any(gain == 0):
        i = int(np.flatnonzero(gain == 0)[0])
        raise InputError(f"hybrid_step: the loop is ill-posed for plant {i} "
                         "(1 + D_c D_p = 0: y(kT) and u[k] determine each other)")
    x = np.zeros((m, n))
    xc = np.zeros((m, ctrl.b.size))
    u = np.zeros((m, n_per + 1 + int(kd.max(initial=0)) + 1))   # u[k] at column k + off
    off = int(kd.max(initial=0)) + 1
    y = np.zeros((m, n_per * m_pts + 1))
    rows = np.arange(m)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n_per + 1):
            v_old = u[rows, k - kd - 1 + off]
            at_instant = np.where(theta > 0, v_old, u[rows, k - kd + off])  # alg: 0 yet
            y_known = np.einsum("mi,mi->m", c_p, x) + d_p * at_instant
            uk = (xc @ ctrl.c + ctrl.d * (ref[k] - y_known)) / gain
            y_k = y_known + alg * d_p * uk
            u[:, k + off] = uk
            xc = xc @ ctrl.a.T + np.outer(ref[k] - y_k, ctrl.b)
            if k == n_per:
                y[:, -1] = y_k
                break
            v_new = u[rows, k - kd + off]
            v = np.where(j_old, v_old[:, None], v_new[:, None])                # (m, J)
            if n:
                xs = (np.einsum("mjik,mk->mji", phi, x) + g_old * v_old[:, None, None]
                      + g_new * v_new[:, None, None])
                y_fine = np.einsum("mi,mji->mj", c_p, xs) + d_p[:, None] * v
                x = xs[:, -1]
            else:
                y_fine = d_p[:, None] * v
            y[:, k * m_pts:(k + 1) * m_pts] = y_fine[:, :-1]
    return y, u[:, off:]


def _response(y: np.ndarray, u_k: np.ndarray, n_per: int, m_pts: int, T: float
              ) -> HybridResponse:
    """Assemble the result: grid, held input, samples, ripple and status."""
    t = np.arange(n_per * m_pts + 1) * (T / m_pts)
    t[::m_pts] = np.arange(n_per + 1) * T                       # exact instants
    u = np.concatenate([np.repeat(u_k[:, :-1], m_pts, axis=1), u_k[:, -1:]], axis=1)
    ys = y[:, ::m_pts].copy()
    with np.errstate(invalid="ignore"):
        seg = np.concatenate([y[:, :-1].reshape(y.shape[0], n_per, m_pts),
                              ys[:, 1:, None]], axis=2)
        lo = np.minimum(ys[:, :-1], ys[:, 1:])[:, :, None]
        hi = np.maximum(ys[:, :-1], ys[:, 1:])[:, :, None]
        excess = np.maximum(np.maximum(seg - hi, lo - seg), 0.0)
        ripple = excess.reshape(y.shape[0], -1).max(axis=1, initial=0.0)
    finite = bool(np.all(np.isfinite(y)))
    status = "ok" if finite else "nonfinite"
    msg = (f"hybrid step response of {y.shape[0]} plant(s): {n_per} periods of "
           f"T = {T:g} s, {m_pts} points per period" if finite else
           "the hybrid response overflowed (the sampled loop is unstable for at least "
           f"one plant: {int(np.sum(~np.all(np.isfinite(y), axis=1)))} of {y.shape[0]})")
    for a in (t, y, u, ys, ripple):
        a.setflags(write=False)
    return HybridResponse(t, y, u, ys, ripple, status, msg, T)
