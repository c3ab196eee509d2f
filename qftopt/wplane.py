"""The bilinear (w') plane: an exact change of variable between z and a continuous-looking w.

A discrete transfer function ``H(z)`` with sample time ``T`` is, written in the variable

    w = (2/T) (z - 1) / (z + 1),        z = (1 + w T/2) / (1 - w T/2),

a rational function ``H_w(w) = H(z(w))`` of the same degree. This is not an approximation
(Tustin's rule *approximates* a continuous system; here nothing continuous is involved): it is
the same function in another coordinate. The map sends the open unit disc ``|z| < 1`` onto the
open left half plane, the unit circle onto the imaginary axis, ``z = 1`` to ``w = 0`` and
``z = -1`` to ``w = infinity``, and the point ``z = exp(j omega T)`` of the unit circle to
``w = j nu`` with the warped frequency ``nu = (2/T) tan(omega T / 2)`` (:func:`warp`), so that
``omega`` in ``[0, pi/T)`` covers ``nu`` in ``[0, inf)`` once.

qftopt uses it to run its continuous machinery on sampled loops exactly: a closed loop is stable
in z (every root in ``|z| < 1``) if and only if its w' image is stable in the continuous sense;
the limits ``omega -> 0`` and ``omega -> pi/T`` of a sampled loop are the w' limits
``nu -> 0`` and ``nu -> inf``; a discrete controller structure with its roots in the left half
w'-plane is stable and minimum-phase in z by construction.

Coefficients are highest power first (python-control order), as everywhere in qftopt; the
conversions are batched over rows (plants).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .exceptions import InputError

__all__ = ["warp", "unwarp", "z_to_w", "w_to_z", "sampled_to_w", "tf_to_w", "tf_from_w"]


def _check_T(T: Any) -> float:
    try:
        t = float(T)
    except (TypeError, ValueError):
        raise InputError(f"sample time must be a number of seconds, got {T!r}") from None
    if not math.isfinite(t) or t <= 0:
        raise InputError(f"sample time must be a finite number > 0 (seconds), got {T!r}")
    return t


def warp(omega: ArrayLike, T: float) -> np.ndarray:
    """The w' frequency ``nu = (2/T) tan(omega T / 2)`` of the physical frequency ``omega``.

    ``exp(j omega T)`` on the unit circle is ``w = j nu`` on the imaginary axis of the w' plane;
    ``omega = pi/T`` (the Nyquist frequency) is ``nu = inf``.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``[0, pi/T]``.
    T : float
        Sample time (s).

    Returns
    -------
    ndarray

    Examples
    --------
    >>> import numpy as np
    >>> float(np.round(warp(1.0, 0.01), 6)), bool(np.isinf(warp(np.pi / 0.01, 0.01)))
    (1.000008, True)
    """
    t = _check_T(T)
    w = np.asarray(omega, dtype=float)
    x = w * t / 2.0
    with np.errstate(all="ignore"):
        out = (2.0 / t) * np.tan(x)
    return np.where(np.isclose(x, np.pi / 2, rtol=4 * np.finfo(float).eps, atol=0), np.inf, out)


def unwarp(nu: ArrayLike, T: float) -> np.ndarray:
    """The physical frequency ``omega = (2/T) arctan(nu T / 2)`` of the w' frequency ``nu``.

    Examples
    --------
    >>> import numpy as np
    >>> float(np.round(unwarp(warp(3.0, 0.1), 0.1), 12)), float(unwarp(np.inf, 0.1) * 0.1 / np.pi)
    (3.0, 1.0)
    """
    t = _check_T(T)
    return (2.0 / t) * np.arctan(np.asarray(nu, dtype=float) * t / 2.0)


def _binomial_products(n: int, a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
    """Row ``k``: coefficients (highest power first, length ``n + 1``) of
    ``(a0 x + a1)^k (b0 x + b1)^(n - k)``."""
    out = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        p = np.array([1.0])
        for _ in range(k):
            p = np.convolve(p, a)
        for _ in range(n - k):
            p = np.convolve(p, b)
        out[k] = p
    return out


def _as_rows(c: ArrayLike, what: str) -> np.ndarray:
    arr = np.asarray(c, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] == 0:
        raise InputError(f"{what} must be coefficient rows of shape (n, degree + 1), got {np.shape(c)}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must be finite")
    return arr


def _pad(a: np.ndarray, width: int) -> np.ndarray:
    return np.concatenate([np.zeros((a.shape[0], width - a.shape[1])), a], axis=1) if a.shape[1] < width else a


def _zero_small(c: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Zero the coefficients of ``c`` below ``1e-13`` of ``ref`` (per row): cancellation noise."""
    scale = np.max(np.abs(ref), axis=1, keepdims=True)
    return np.where(np.abs(c) <= 1e-13 * np.where(scale == 0, 1.0, scale), 0.0, c)


def _powers(deg: int, factor: float) -> np.ndarray:
    """``factor ** j`` for the coefficient of ``x ** j``, highest power first."""
    return factor ** np.arange(deg, -1, -1, dtype=float)


def z_to_w(num: ArrayLike, den: ArrayLike, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients in w' of ``num(z) / den(z)`` (rows: one transfer function each).

    Both polynomials are taken of the common degree ``n`` (the width minus one) and multiplied by
    ``(1 - w T/2)^n``: ``num_w(w) / den_w(w) = num(z(w)) / den(z(w))`` exactly. Each row is
    scaled so that the leading nonzero coefficient of ``den_w`` is 1; coefficients below
    ``1e-14`` of a row's largest are zeroed (a root at ``z = -1`` lowers the degree in w').

    Parameters
    ----------
    num, den : array_like, shape (n_rows, width) or (width,)
        Coefficients in z, highest power first.
    T : float
        Sample time (s).

    Returns
    -------
    num_w, den_w : ndarray, shape (n_rows, width')

    Raises
    ------
    InputError
        A row with a pole at ``z = -1`` (improper in w'), or a bad sample time.

    Examples
    --------
    >>> import numpy as np
    >>> nw, dw = z_to_w([0.0, 1.0], [1.0, -0.5], 0.1)      # 1/(z - 0.5)
    >>> np.round(nw, 6).tolist(), np.round(dw, 6).tolist()
    ([[-0.666667, 13.333333]], [[1.0, 6.666667]])
    """
    t = _check_T(T)
    n_arr, d_arr = _as_rows(num, "num"), _as_rows(den, "den")
    width = max(n_arr.shape[1], d_arr.shape[1])
    n_arr, d_arr = _pad(n_arr, width), _pad(d_arr, width)
    if n_arr.shape[0] != d_arr.shape[0]:
        raise InputError(f"num has {n_arr.shape[0]} rows, den {d_arr.shape[0]}")
    # each row at its own degree: a row padded with leading zeros multiplied by (1 - w T/2)^width
    # would carry a common factor (1 - w T/2) in num and den, a spurious pole at w = 2/T
    nz_any = n_arr != 0
    own = width - np.minimum(np.argmax((d_arr != 0) | nz_any, axis=1), width - 1)     # own width per row
    nw, dw = np.zeros((n_arr.shape[0], width)), np.zeros((n_arr.shape[0], width))
    for w_i in np.unique(own):
        rows = np.flatnonzero(own == w_i)
        bn, bd = _z_to_w_block(n_arr[rows, width - w_i:], d_arr[rows, width - w_i:], int(w_i) - 1, t, rows)
        nw[rows, width - w_i:], dw[rows, width - w_i:] = bn, bd
    return nw, dw


def _z_to_w_block(n_arr: np.ndarray, d_arr: np.ndarray, deg: int, t: float,
                  rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`z_to_w` of rows of one common degree ``deg`` (``rows``: their indices, for messages)."""
    # in the dimensionless u = w T/2 (z = (1 + u)/(1 - u)) the cancellation noise is relative to the
    # z coefficients; only then scale to w
    basis = _binomial_products(deg, (1.0, 1.0), (-1.0, 1.0))    # row k: z^k
    ref = np.abs(n_arr[:, ::-1]) @ np.abs(basis) + np.abs(d_arr[:, ::-1]) @ np.abs(basis)
    nu_ = _zero_small(n_arr[:, ::-1] @ basis, ref)
    du_ = _zero_small(d_arr[:, ::-1] @ basis, ref)
    if np.any(np.all(du_ == 0, axis=1)):
        raise InputError("z_to_w: a denominator is zero")
    lead_d = np.argmax(du_ != 0, axis=1)
    lead_n = np.where(np.any(nu_ != 0, axis=1), np.argmax(nu_ != 0, axis=1), deg)
    if np.any(lead_n < lead_d):
        i = int(rows[np.flatnonzero(lead_n < lead_d)[0]])
        raise InputError(f"z_to_w: row {i} has a pole at z = -1 (w = infinity): its w' form is improper")
    scale = _powers(deg, t / 2.0)
    nw, dw = nu_ * scale, du_ * scale
    lead = dw[np.arange(dw.shape[0]), lead_d][:, None]
    return nw / lead + 0.0, dw / lead + 0.0


def w_to_z(num: ArrayLike, den: ArrayLike, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients in z of ``num(w) / den(w)`` (the inverse of :func:`z_to_w`).

    ``w = (2/T)(z - 1)/(z + 1)``; both polynomials are multiplied by ``(z + 1)^n``. A proper
    ``num/den`` gives a proper (causal) ``H(z)``; a w' relative degree ``r`` gives ``r`` zeros at
    ``z = -1``. Rows are scaled so that the leading coefficient of ``den_z`` is 1.

    Examples
    --------
    >>> import numpy as np
    >>> nz, dz = w_to_z(*z_to_w([0.0, 1.0], [1.0, -0.5], 0.1), 0.1)
    >>> (np.round(nz, 12) + 0.0).tolist(), (np.round(dz, 12) + 0.0).tolist()
    ([[0.0, 1.0]], [[1.0, -0.5]])
    """
    t = _check_T(T)
    n_arr, d_arr = _as_rows(num, "num"), _as_rows(den, "den")
    width = max(n_arr.shape[1], d_arr.shape[1])
    n_arr, d_arr = _pad(n_arr, width), _pad(d_arr, width)
    deg = width - 1
    scale = _powers(deg, 2.0 / t)              # w = (2/T) u, u = (z - 1)/(z + 1)
    nu_, du_ = n_arr * scale, d_arr * scale
    basis = _binomial_products(deg, (1.0, -1.0), (1.0, 1.0))   # row k: u^k
    ref = np.abs(nu_[:, ::-1]) @ np.abs(basis) + np.abs(du_[:, ::-1]) @ np.abs(basis)
    nz = _zero_small(nu_[:, ::-1] @ basis, ref)
    dz = _zero_small(du_[:, ::-1] @ basis, ref)
    lead = dz[:, :1]
    if np.any(lead == 0):
        raise InputError("w_to_z: an improper w' transfer function (more zeros than poles) is not causal in z")
    return nz / lead + 0.0, dz / lead + 0.0


def sampled_to_w(models: Any) -> Any:
    """The w' form of a :class:`~qftopt.zoh.SampledModels`, as continuous
    :class:`~qftopt.plant.RationalModels` (no delay: the delay's powers of z are rational in w').

    Examples
    --------
    >>> import numpy as np
    >>> from qftopt.zoh import SampledModels
    >>> m = sampled_to_w(SampledModels(np.array([[0.0, 0.5]]), np.array([[1.0, -0.5]]), 0.1))
    >>> complex(np.round(m.freqresp([0.0])[0, 0], 12))
    (1+0j)
    """
    from .plant import RationalModels

    nw, dw = z_to_w(models.num, models.den, models.dt)
    return RationalModels(nw, dw, np.zeros(len(models)))


def _tf_coefs(G: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        num = np.asarray(G.num[0][0], dtype=float)
        den = np.asarray(G.den[0][0], dtype=float)
    except (AttributeError, IndexError, TypeError):
        raise InputError(f"{what} must be a SISO control.TransferFunction, got {type(G).__name__}") from None
    if G.ninputs != 1 or G.noutputs != 1:
        raise InputError(f"{what} must be SISO")
    return num, den


def tf_to_w(G: Any) -> Any:
    """A discrete SISO ``control.TransferFunction`` (``dt > 0``) in w', as a continuous one.

    Examples
    --------
    >>> import control, numpy as np
    >>> Gw = tf_to_w(control.tf([1.0, -0.5], [1.0, -1.0], 0.1))    # integrator at z = 1
    >>> float(np.round(Gw.den[0][0][-1], 12))
    0.0
    """
    import control

    num, den = _tf_coefs(G, "controller")
    dt = G.dt
    if dt is None or dt is True or not dt:
        raise InputError("tf_to_w: the transfer function is continuous (dt = 0 or None); give a discrete one")
    nw, dw = z_to_w(num, den, float(dt))
    return control.tf(np.trim_zeros(nw[0], "f") if np.any(nw[0]) else [0.0], np.trim_zeros(dw[0], "f"))


def tf_from_w(G_w: Any, T: float) -> Any:
    """A continuous w' ``control.TransferFunction`` as the discrete one with sample time ``T``.

    Examples
    --------
    >>> import control
    >>> H = tf_from_w(control.tf([1.0], [1.0, 0.0]), 0.1)       # 1/w: an integrator
    >>> H.dt, [round(float(c), 6) for c in H.den[0][0]]
    (0.1, [1.0, -1.0])
    """
    import control

    num, den = _tf_coefs(G_w, "controller")
    if G_w.dt not in (0, None):
        raise InputError("tf_from_w: the w' transfer function must be continuous (dt = 0)")
    nz, dz = w_to_z(num, den, T)
    return control.tf(np.trim_zeros(nz[0], "f") if np.any(nz[0]) else [0.0], np.trim_zeros(dz[0], "f"), float(T))
