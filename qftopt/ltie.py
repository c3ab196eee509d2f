r"""Linear time-invariant equivalents (LTIE) of a nonlinear plant.

For a nonlinear plant and an *acceptable output* ``y_a(t)`` (a response the
closed loop is allowed to produce), the LTIE is the transfer function

.. math:: P(s) = \frac{\mathcal{L}[y_a](s)}{\mathcal{L}[u_a](s)},

where ``u_a`` is the plant input that produces ``y_a`` (from the inverse
dynamics, or from a simulation).  One acceptable output per member of the
output family, and one plant per member of the uncertainty set, give a family
of LTI plants whose frequency responses at the design frequencies are the QFT
templates (Taghirad & Rahimi 2005, sections 3 and 4; Horowitz 1976, Golubev &
Horowitz 1982).

What is here
------------
* :class:`AcceptableOutput` -- ``Y(s)`` as a rational function, e.g. the
  step responses of the paper, ``Y_a(s) = 231000 (s+a)/a / (s (s+20) (s+21)
  (s+22) (s+25))``; exact values of ``y, y', ..., y^(m)`` for ``t >= 0``.
* :func:`laplace_transform` -- ``X(jw)`` of a callable ``x(t)`` by composite
  Gauss-Legendre quadrature with an error check;
  :func:`laplace_transform_samples` -- the same for sampled data (exact
  integration of a piecewise-polynomial interpolant, Filon type).
* :class:`InverseDynamics`, :func:`ltie_response`, :func:`transform_terms`,
  :func:`ltie_from_transforms` -- the plant input written in the Laplace
  domain, ``U(s) = sum_j M_j(s) L[f_j(y, y', ..., y^(m))](s)``, and the LTIE
  ``P(jw) = Y(jw) / U(jw)``; :func:`ltie_from_signals` -- the LTIE from
  simulated (sampled) input and output.
* :func:`fit_rational`, :func:`fit_rational_auto` -- a Golubev-style rational
  fit of frequency-response data (equation error, Sanathanan-Koerner
  iterations, stable-pole reflection, known integrators).

Why it is right
---------------
*Non-decaying signals.*  The acceptable outputs are step responses: ``y(t) ->
y_inf`` (``y_inf = 1``) and the input tends to a constant, so the Fourier
integral ``int_0^oo x(t) e^{-jwt} dt`` does not converge, and an FFT of a
finite record computes something else (the transform of a truncated, or
periodically extended, signal).  What the LTIE needs is the Laplace transform
``X(s)``, which converges for ``Re s > 0``, evaluated on its boundary
``s = jw``, ``w > 0``.  Split off the final value: with ``x - x_inf``
decaying (exponentially, for the signals here),

.. math:: X(s) = \frac{x_\infty}{s} + \int_0^\infty (x(t) - x_\infty) e^{-st} dt,

and the integral converges absolutely on ``Re s >= 0``, so it is continuous up
to the axis and its value at ``s = jw`` *is* the boundary value of ``X``.
Equivalently ``X(jw) = (L[x'](jw) + x(0)) / (jw)`` ("transform the
derivative": ``x'`` decays).  Both functions here compute the first form:
the exact ``x_inf / (jw)`` plus a quadrature of the decaying part.  The tail
beyond ``t_final`` (or beyond the last sample) is not integrated: the caller
guarantees that ``x - x_inf`` is negligible there (``laplace_transform``
checks the value at ``t_final``; :meth:`AcceptableOutput.decay_time` gives a
safe ``t_final``).

*Derivatives and impulses.*  A step response of relative degree ``r`` has
``y, ..., y^(r-2)`` continuous at ``t = 0``, a jump in ``y^(r-1)`` and
impulses (and derivatives of impulses) in ``y^(r)``, ``y^(r+1)``, ...  With
zero initial conditions at ``t = 0-`` the Laplace rule ``L[y^(n)] = s^n Y(s)``
holds exactly, impulses included.  A time-domain quadrature of ``y^(n)`` over
``t > 0`` would miss the impulse at ``t = 0`` (by ``y^(n-1)(0+)``, e.g. the
23100 of the paper's ``y'''(0+)`` for ``a = 10``).  So linear derivative terms
belong in the multiplier (``M(s) = c s^n`` with ``f = None``: the exact
``Y(jw)`` is used), and a nonlinear function ``f(y, ..., y^(m))`` is only
accepted for ``m <= r - 1``, where every argument is an ordinary function on
``t > 0`` (a jump at ``t = 0`` does not affect the integral over ``(0, oo)``).

*Exact output derivatives.*  ``y = y_inf + y_tr`` with ``Y_tr(s) = Y(s) -
y_inf/s`` strictly proper and stable.  ``Y_tr`` is realized as a cascade of
first-order sections ``|p_k| / (s - p_k)`` (a lower-bidiagonal ``A`` whose
diagonal holds the poles, each stage with unit DC gain) with the numerator in
the Newton basis of the poles; ``y_tr^(k)(t) = C A^k e^{At} b`` for ``t > 0``.
This is the divided-difference form of the partial-fraction expansion: it has
no ``1/(p_i - p_j)`` factors, so it stays accurate for clustered and repeated
poles (a partial-fraction sum of nearly-repeated poles cancels huge residues).
``e^{At} b`` is computed at anchors ``t_j = j Delta`` by products of
``expm(A 2^i Delta)`` (binary powers, each computed by ``scipy.linalg.expm``)
and in between by the Taylor series ``y^(k)(t_j + d) = sum_m y^(k+m)(t_j)
d^m / m!`` with ``||A Delta|| <= 1/2`` (truncation below ``1e-17``).  Because
the transient is computed without the pole at ``s = 0``, ``y - y_inf`` decays
to zero with full relative accuracy instead of hitting a ``1e-16`` floor.

*Oscillatory quadrature.*  Panels of length ``h = 2^-p`` with ``w h <= pi``
and 10 Gauss-Legendre nodes (20 nodes per period at the highest frequency of a
group) integrate ``g(t) e^{-jwt}`` with a truncation error far below ``1e-15``;
the result is compared with the rule on panels of half the length, and
frequencies whose two estimates differ by more than ``rtol |X| + 16 eps
int|g|`` are refined, up to a node budget, after which an ``InputError`` is
raised.  For ``w t`` up to ``1e4 * 10`` the phase ``w t`` itself carries a
rounding error ``eps w t ~ 1e-11``; as a per-node random error it would
limit the relative accuracy at high frequency, where ``|X|`` is small.  The
phase is therefore formed exactly: panel starts ``k h`` are exact floats
(``h`` is a power of two), and ``w t`` is split into an exact product of
26-bit halves (Dekker) plus a small remainder, so ``exp(-j w t)`` is correct
to a few ulps.

*Rational fit.*  ``P = N/D`` is fitted by minimizing the equation error
``w_k |N(s_k) - P_k D(s_k)| / |D_prev(s_k)|`` (linear least squares in the
real coefficients, real and imaginary parts stacked), with ``s`` normalized by
a reference frequency so that the Vandermonde columns are O(1) at mid band.
Dividing by the previous denominator (Sanathanan & Koerner 1963) makes the
fixed point approximate the output error ``w_k |N/D - P_k|``; the default
weight ``1/|P_k|`` makes that the relative error.  Noise-free data of a
rational function of the requested orders make the equations consistent, and
the fit recovers the coefficients to rounding.

Examples
--------
>>> import numpy as np
>>> import control
>>> from qftopt.ltie import AcceptableOutput, InverseDynamics, ltie_response
>>> y = AcceptableOutput.paper(a=50.0)            # the paper's Y_a(s)
>>> plant_inverse = InverseDynamics([(control.tf([2.0, 0.0, 9.8], [1.0]), None)])
>>> w = np.array([1.0, 10.0, 100.0])
>>> P = ltie_response(y, plant_inverse, w)        # = 1 / (2 (jw)^2 + 9.8)
>>> bool(np.allclose(P, 1 / (2 * (1j * w) ** 2 + 9.8), rtol=1e-12))
True
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike
from scipy.interpolate import PPoly, make_interp_spline

from .exceptions import InputError

__all__ = [
    "AcceptableOutput",
    "laplace_transform",
    "laplace_transform_samples",
    "InverseTerm",
    "InverseDynamics",
    "transform_terms",
    "multiplier_response",
    "ltie_from_transforms",
    "ltie_response",
    "ltie_from_signals",
    "RationalFit",
    "fit_rational",
    "fit_rational_auto",
]

_EPS = float(np.finfo(float).eps)

#: Gauss-Legendre rule on [0, 1] used by :func:`laplace_transform`.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
_GL_U = (_GL_X + 1.0) / 2.0
_GL_WU = _GL_W / 2.0

#: Elements of one (frequency x panel) block, to bound memory.
_BLOCK = 2_000_000
_POWERS_LOCK = threading.Lock()     # AcceptableOutput._powers grows lazily


# --------------------------------------------------------------------------- helpers
def _split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dekker split ``x = hi + lo`` with ``hi`` holding at most 26 significant bits."""
    c = 134217729.0 * x  # 2**27 + 1
    hi = c - (c - x)
    return hi, x - hi


def _expmj(omega: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``exp(-1j * omega[:, None] * t[None, :])`` accurate to a few ulps for large ``omega t``.

    ``omega t = oh th + (oh tl + ol th + ol tl)`` where ``oh th`` is an exact
    floating-point product (26 x 26 bits) and the remainder is small, so no
    rounding error proportional to ``omega t`` enters the phase.
    """
    oh, ol = _split(np.asarray(omega, dtype=float))
    th, tl = _split(np.asarray(t, dtype=float))
    big = oh[:, None] * th[None, :]
    small = oh[:, None] * tl[None, :] + ol[:, None] * (th + tl)[None, :]
    return np.exp(-1j * big) * np.exp(-1j * small)


def _as_omega(omega: ArrayLike, *, allow_zero: bool) -> np.ndarray:
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    if om.ndim != 1 or om.size == 0:
        raise InputError("omega must be a non-empty 1-D array of frequencies in rad/s")
    if not np.all(np.isfinite(om)):
        raise InputError("omega must be finite")
    if allow_zero:
        if np.any(om < 0):
            raise InputError(f"omega must be >= 0 rad/s; got {om[om < 0][0]!r}")
    elif np.any(om <= 0):
        raise InputError(
            f"omega must be > 0 rad/s (X(jw) has the term x_inf/(jw)); got {om[om <= 0][0]!r}")
    return om


def _trim(c: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(c != 0)
    return c[nz[0]:] if nz.size else np.zeros(1)


def _tf_coefficients(sys: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of a SISO continuous-time transfer function, leading zeros trimmed."""
    if isinstance(sys, control.TransferFunction):
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise InputError(f"{what} must be SISO; got {sys.noutputs}x{sys.ninputs}")
        if not sys.isctime():
            raise InputError(f"{what} must be a continuous-time transfer function")
        num = np.asarray(sys.num[0][0], dtype=float).ravel()
        den = np.asarray(sys.den[0][0], dtype=float).ravel()
    elif isinstance(sys, (int, float, np.integer, np.floating)) and not isinstance(sys, bool):
        num, den = np.array([float(sys)]), np.array([1.0])
    elif isinstance(sys, tuple) and len(sys) == 2:
        num = np.atleast_1d(np.asarray(sys[0], dtype=float)).ravel()
        den = np.atleast_1d(np.asarray(sys[1], dtype=float)).ravel()
    else:
        raise InputError(
            f"{what} must be a control.TransferFunction, a number or a (num, den) tuple; "
            f"got {type(sys).__name__}")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError(f"{what} has non-finite coefficients")
    num, den = _trim(num), _trim(den)
    if not np.any(den):
        raise InputError(f"{what} has a zero denominator")
    return num, den


def _polyval(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    acc = np.full(np.shape(s), c[0], dtype=complex)
    for ck in c[1:]:
        acc = acc * s + ck
    return acc


# ------------------------------------------------------------------ acceptable outputs
@dataclass(frozen=True, eq=False)
class AcceptableOutput:
    r"""An acceptable output ``y(t)`` given by its Laplace transform ``Y(s)``.

    ``Y`` must be strictly proper, with all poles in the open left half plane
    except at most a simple pole at ``s = 0`` (a step response), so that
    ``y(t)`` converges to :attr:`final_value`.  The signal is zero for
    ``t < 0`` (zero initial conditions at ``t = 0-``).

    Parameters
    ----------
    tf : control.TransferFunction
        ``Y(s)`` (SISO, continuous time, strictly proper).

    Attributes
    ----------
    num, den : numpy.ndarray
        Coefficients of ``Y`` (highest power first, ``den`` monic; common
        factors ``s`` cancelled).
    relative_degree : int
        ``deg den - deg num`` (>= 1); ``y^(k)`` is an ordinary function for
        ``k <= relative_degree - 1`` and has impulses at ``t = 0`` beyond.
    poles : numpy.ndarray
        Poles of the decaying part ``Y(s) - y_inf/s``.

    Examples
    --------
    >>> import numpy as np, control
    >>> y = AcceptableOutput.step(control.tf([2.0], [1.0, 2.0]))   # y = 1 - exp(-2t)
    >>> y.final_value
    1.0
    >>> d = y.derivatives([0.0, 0.5], order=1)                    # rows: y, y'
    >>> bool(np.allclose(d, [[0, 1 - np.exp(-1)], [2, 2 * np.exp(-1)]], rtol=1e-14, atol=1e-15))
    True
    """

    tf: control.TransferFunction
    num: np.ndarray = field(init=False, repr=False)
    den: np.ndarray = field(init=False, repr=False)
    relative_degree: int = field(init=False, repr=False)
    poles: np.ndarray = field(init=False, repr=False)
    _final: float = field(init=False, repr=False)
    _A: np.ndarray = field(init=False, repr=False)
    _b: np.ndarray = field(init=False, repr=False)
    _C: np.ndarray = field(init=False, repr=False)
    _delta: float = field(init=False, repr=False)
    _powers: list = field(init=False, repr=False)

    def __post_init__(self) -> None:
        num, den = _tf_coefficients(self.tf, "Y(s)")
        if not np.any(num):
            raise InputError("Y(s) is identically zero")
        num, den = num / den[0], den / den[0]
        # cancel common factors s
        nz_num = num.size - 1 - np.flatnonzero(num)[-1]
        nz_den = den.size - 1 - np.flatnonzero(den)[-1]
        common = min(nz_num, nz_den)
        if common:
            num, den = num[:-common], den[:-common]
            nz_den -= common
        if num.size >= den.size:
            raise InputError(
                "Y(s) must be strictly proper (deg num < deg den): an output with an "
                "impulse at t = 0 is not an acceptable output; for a step response use "
                "AcceptableOutput.step(T) with T proper")
        if nz_den > 1:
            raise InputError(
                f"Y(s) has a pole of multiplicity {nz_den} at s = 0: y(t) grows without "
                "bound (at most a simple pole at 0, a step response, is allowed)")
        if nz_den == 1:
            den1 = den[:-1]
            final = float(num[-1] / den1[-1])
            rem = np.polysub(num, final * den1)          # divisible by s up to rounding
            rem = np.concatenate([np.zeros(den1.size - rem.size), rem])
            q = rem[:-1]
        else:
            den1 = den
            final = 0.0
            q = num
        poles = np.roots(den1) if den1.size > 1 else np.zeros(0, dtype=complex)
        poles = np.asarray(poles, dtype=complex)
        if poles.size and np.max(poles.real) >= 0:
            bad = poles[np.argmax(poles.real)]
            raise InputError(
                f"Y(s) has a pole at {bad:.6g} (Re >= 0) besides the simple pole at s = 0: "
                "y(t) does not converge, and its transform on the jw axis is not the "
                "limit of a convergent integral")
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)
        object.__setattr__(self, "relative_degree", int(den.size - num.size))
        object.__setattr__(self, "poles", poles)
        object.__setattr__(self, "_final", final)
        A, b, C = _cascade_realization(q, poles)
        object.__setattr__(self, "_A", A)
        object.__setattr__(self, "_b", b)
        object.__setattr__(self, "_C", C)
        norm = float(np.linalg.norm(A, 2)) if A.size else 0.0
        object.__setattr__(self, "_delta", 0.5 / norm if norm > 0 else 1.0)
        object.__setattr__(self, "_powers", [])

    # ---------------------------------------------------------------- constructors
    @classmethod
    def step(cls, T: control.TransferFunction) -> "AcceptableOutput":
        """The step response of a proper ``T(s)``: ``Y(s) = T(s)/s``.

        Examples
        --------
        >>> import control
        >>> AcceptableOutput.step(control.tf([3.0], [1.0, 3.0])).final_value
        1.0
        """
        num, den = _tf_coefficients(T, "T(s)")
        if num.size > den.size:
            raise InputError("T(s) must be proper (deg num <= deg den) for Y = T/s")
        return cls(control.tf(num, np.concatenate([den, [0.0]])))

    @classmethod
    def paper(cls, a: float) -> "AcceptableOutput":
        """Taghirad & Rahimi's acceptable output, ``a`` in [10, 200]:
        ``Y_a(s) = 231000 (s + a)/a / (s (s+20)(s+21)(s+22)(s+25))``.

        Examples
        --------
        >>> y = AcceptableOutput.paper(10.0)
        >>> round(y.final_value, 12), y.relative_degree
        (1.0, 4)
        """
        a = float(a)
        if not (np.isfinite(a) and a > 0):
            raise InputError(f"the zero parameter a must be positive; got {a!r}")
        den = np.poly([0.0, -20.0, -21.0, -22.0, -25.0])
        return cls(control.tf([231000.0 / a, 231000.0], den))

    # ---------------------------------------------------------------- evaluation
    @property
    def final_value(self) -> float:
        """``lim_{t->oo} y(t) = lim_{s->0} s Y(s)``."""
        return self._final

    def laplace(self, s: ArrayLike) -> np.ndarray:
        """``Y(s)`` at complex ``s`` (any shape).

        Examples
        --------
        >>> import control
        >>> y = AcceptableOutput(control.tf([1.0], [1.0, 1.0]))
        >>> complex(y.laplace(1j))
        (0.5-0.5j)
        """
        s = np.asarray(s, dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            return _polyval(self.num, s) / _polyval(self.den, s)

    def derivatives(self, t: ArrayLike, order: int = 0) -> np.ndarray:
        """``y, y', ..., y^(order)`` at times ``t >= 0`` (right limits at ``t = 0``).

        Parameters
        ----------
        t : array_like
            Times in seconds, ``t >= 0`` (1-D or scalar).
        order : int
            Highest derivative.  For ``order >= relative_degree`` the values are
            those of the smooth part for ``t > 0``; the impulses at ``t = 0``
            are not representable as samples (use ``s^n Y(s)`` instead).

        Returns
        -------
        numpy.ndarray
            Shape ``(order + 1, n_t)``, row ``k`` holds ``y^(k)(t)``.

        Examples
        --------
        >>> import numpy as np, control
        >>> y = AcceptableOutput(control.tf([1.0], [1.0, 2.0, 1.0]))   # t exp(-t)
        >>> bool(np.allclose(y.derivatives([1.0], 2)[:, 0],
        ...                  [np.exp(-1), 0.0, -np.exp(-1)], atol=1e-15))
        True
        """
        order = _check_order(order)
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if tt.ndim != 1:
            raise InputError("t must be a scalar or a 1-D array of times")
        if not np.all(np.isfinite(tt)) or np.any(tt < 0):
            raise InputError("t must be finite and >= 0 (y is given for t >= 0 only)")
        out = np.zeros((order + 1, tt.size))
        n = self._A.shape[0]
        if n:
            nterm = 16
            j = np.floor(tt / self._delta)
            d = tt - j * self._delta
            jj, inv = np.unique(j.astype(np.int64), return_inverse=True)
            X = self._anchor_states(jj)                     # (n, n_anchor)
            # rows C A^l, l = 0 .. order + nterm
            rows = [self._C]
            for _ in range(order + nterm):
                rows.append(rows[-1] @ self._A)
            R = np.array(rows)                              # (L, n)
            S = (R @ X).real                                # y_tr^(l)(t_j), (L, n_anchor)
            inv_fact = 1.0 / np.array([math.factorial(m) for m in range(nterm + 1)])
            for k in range(order + 1):
                coef = S[k:k + nterm + 1] * inv_fact[:, None]   # (nterm+1, n_anchor)
                acc = coef[nterm][inv]
                for m in range(nterm - 1, -1, -1):
                    acc = acc * d + coef[m][inv]
                out[k] = acc
        out[0] += self._final
        return out

    def _anchor_states(self, jj: np.ndarray) -> np.ndarray:
        """``exp(A j Delta) b`` for integer anchors ``jj`` by binary powers."""
        jmax = int(jj.max()) if jj.size else 0
        nbits = max(jmax.bit_length(), 1)
        powers = self._powers
        if len(powers) < nbits:
            with _POWERS_LOCK:                  # an output may be shared by threads (cached by callers)
                while len(powers) < nbits:
                    i = len(powers)
                    powers.append(scipy.linalg.expm(self._A * (self._delta * 2.0 ** i)))
        X = np.repeat(self._b[:, None], jj.size, axis=1).astype(complex)
        for i in range(nbits):
            sel = ((jj >> i) & 1).astype(bool)
            if np.any(sel):
                X[:, sel] = powers[i] @ X[:, sel]
        return X

    def decay_time(self, tol: float = 1e-14, order: int | None = None) -> float:
        """Time after which ``|y - y_inf|`` and ``|y^(k)|`` (``k <= order``) stay below ``tol``.

        The transient is a sum of modes ``t^m e^{p t}``; the slowest pole sets the
        search horizon, and the last time the transient exceeds ``tol`` is located
        on a grid of 20000 points (an estimate: a peak narrower than the grid
        spacing may be missed, which only matters for fast modes that are
        negligible by then).

        Parameters
        ----------
        tol : float
            Absolute tolerance in the units of ``y`` (per second^k for ``y^(k)``).
        order : int, optional
            Highest derivative included; default ``relative_degree - 1`` (all
            derivatives that are ordinary functions).

        Examples
        --------
        >>> import control
        >>> y = AcceptableOutput.step(control.tf([1.0], [1.0, 1.0]))   # e^-t transient
        >>> bool(abs(y.decay_time(1e-6, order=0) - 6 * np.log(10)) < 2e-3)
        True
        """
        if not (np.isfinite(tol) and tol > 0):
            raise InputError(f"tol must be positive; got {tol!r}")
        if order is None:
            order = max(self.relative_degree - 1, 0)
        order = _check_order(order)
        if self.poles.size == 0:
            return 0.0
        alpha = float(np.min(-self.poles.real))
        horizon = (30.0 + math.log(max(1.0, 1.0 / tol))) / alpha
        npts = 20000
        for _ in range(12):
            t = np.linspace(0.0, horizon, npts)
            D = self.derivatives(t, order)
            D[0] -= self._final
            E = np.max(np.abs(D), axis=0)
            above = np.flatnonzero(E > tol)
            if above.size == 0:
                return 0.0
            last = int(above[-1])
            if last < 0.75 * (npts - 1):
                return float(t[min(last + 1, npts - 1)])
            horizon *= 2.0
        raise InputError("decay_time: the transient does not fall below tol (tol too small?)")


def _check_order(order: Any) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise InputError(f"order must be a non-negative integer; got {order!r}")
    return int(order)


def _cascade_realization(q: np.ndarray, poles: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Well-conditioned realization ``(A, b, C)`` of ``q(s) / prod(s - p_k)``.

    States ``x_k = prod_{i<=k} |p_i| / (s - p_i) * u``: a lower-bidiagonal ``A``
    with the poles on the diagonal and ``|p_k|`` below it, ``b = |p_1| e_1``.
    The numerator in the Newton basis, ``q(s) = sum_k d_k prod_{i>k} (s - p_i)``
    (by synthetic division), gives ``C_k = d_k / prod_{i<=k} |p_i|``.
    """
    n = poles.size
    if n == 0:
        return np.zeros((0, 0), complex), np.zeros(0, complex), np.zeros(0, complex)
    p = poles[np.argsort(np.abs(poles), kind="stable")]
    mag = np.abs(p)
    qc = np.concatenate([np.zeros(max(n - q.size, 0)), q]).astype(complex)
    if qc.size > n:                       # leading zeros only (strictly proper)
        qc = qc[-n:]
    d = np.zeros(n, dtype=complex)
    cur = qc
    for k in range(n - 1, 0, -1):         # divide by (s - p_k), k = n..2 (0-based n-1..1)
        quo = np.zeros(cur.size - 1, dtype=complex)
        acc = 0.0 + 0.0j
        for i in range(cur.size - 1):
            acc = acc * p[k] + cur[i]
            quo[i] = acc
        d[k] = acc * p[k] + cur[-1]
        cur = quo
    d[0] = cur[-1] if cur.size else 0.0
    A = np.diag(p) + np.diag(mag[1:], k=-1)
    b = np.zeros(n, dtype=complex)
    b[0] = mag[0]
    C = d / np.cumprod(mag)
    return A.astype(complex), b, C


# ------------------------------------------------------------------ transforms
def laplace_transform(f: Callable[[np.ndarray], ArrayLike], omega: ArrayLike, *,
                      t_final: float, final_value: complex = 0.0, rtol: float = 1e-12,
                      check_tail: bool = True, max_nodes: int = 2 ** 23) -> np.ndarray:
    r"""``X(jw)`` of a signal ``x = f(t)``, ``t >= 0``, that tends to ``final_value``.

    .. math:: X(j\omega) = \frac{x_\infty}{j\omega}
              + \int_0^{T} (f(t) - x_\infty) e^{-j\omega t} dt ,

    the boundary value of the Laplace transform (see the module notes).  The
    tail beyond ``T = t_final`` is **assumed negligible**: choose ``t_final``
    where ``f - x_inf`` has decayed below the accuracy you need (e.g. with
    :meth:`AcceptableOutput.decay_time`); with ``check_tail`` an ``InputError``
    is raised when ``|f(T) - x_inf| > 10 rtol max|f - x_inf|``.

    The integral uses composite 10-point Gauss-Legendre panels of length
    ``2^-p <= min(pi/w, T/16)`` (at least 20 nodes per period) per group of
    frequencies, compared with the rule on half-length panels; frequencies
    where ``|X_h - X_{h/2}| > rtol |X| + 16 eps int|f - x_inf|`` are refined
    (the second term is the rounding floor of any double-precision quadrature:
    when ``x_inf/(jw)`` and the integral nearly cancel, relative accuracy is
    limited by it).  The finer estimate is returned.

    Parameters
    ----------
    f : callable
        Vectorized ``f(t)`` for a 1-D array of times, returning an array of the
        same length (real or complex), smooth on ``(0, T]``.  It is evaluated
        on ``[0, T + T/16)`` (the last panel may reach past ``T``).
    omega : array_like
        Frequencies in rad/s, ``> 0`` (``0`` is allowed when ``final_value == 0``).
    t_final : float
        Integration horizon ``T`` in seconds.
    final_value : complex
        ``lim_{t->oo} f(t)``.
    rtol : float
        Requested relative accuracy.
    check_tail : bool
        Check that ``f`` has settled at ``t_final``.
    max_nodes : int
        Largest number of nodes of one rule before giving up.

    Returns
    -------
    numpy.ndarray
        Complex ``X(j omega)``, same length as ``omega``.

    Raises
    ------
    InputError
        Bad arguments, ``f`` not settled at ``t_final``, non-finite values, or
        the accuracy not reached within ``max_nodes``.

    Examples
    --------
    >>> import numpy as np
    >>> w = np.array([0.1, 10.0, 1e4])
    >>> X = laplace_transform(lambda t: np.exp(-5 * t), w, t_final=8.0)
    >>> bool(np.allclose(X, 1 / (1j * w + 5), rtol=1e-11, atol=0))
    True
    >>> X = laplace_transform(lambda t: 1 - np.exp(-5 * t), w, t_final=8.0, final_value=1.0)
    >>> bool(np.allclose(X, 1 / (1j * w) - 1 / (1j * w + 5), rtol=1e-11, atol=0))
    True
    """
    if not callable(f):
        raise InputError("f must be a callable f(t)")
    fv = complex(final_value)
    if not np.isfinite(fv):
        raise InputError("final_value must be finite")
    om = _as_omega(omega, allow_zero=(fv == 0))
    T = float(t_final)
    if not (np.isfinite(T) and T > 0):
        raise InputError(f"t_final must be a positive time in s; got {t_final!r}")
    if not (np.isfinite(rtol) and rtol > 0):
        raise InputError(f"rtol must be positive; got {rtol!r}")

    levels: dict[int, tuple[float, np.ndarray, np.ndarray, float]] = {}

    def call(t: np.ndarray) -> np.ndarray:
        v = np.asarray(f(t))
        if v.shape != t.shape:
            raise InputError(f"f(t) must return an array of shape {t.shape}; got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise InputError("f(t) returned non-finite values on [0, t_final]")
        return v

    def level(p: int) -> tuple[float, np.ndarray, np.ndarray, float]:
        if p not in levels:
            h = 2.0 ** (-p)
            K = int(math.ceil(T / h))
            if K * _GL_U.size > max_nodes:
                raise _Budget()
            a = np.arange(K) * h                                 # exact multiples
            t = (a[:, None] + h * _GL_U[None, :]).ravel()
            g = call(t).reshape(K, _GL_U.size) - fv
            l1 = h * float(np.sum(np.abs(g) * _GL_WU[None, :]))
            levels[p] = (h, a, g, l1)
        return levels[p]

    def integrate(p: int, w: np.ndarray) -> tuple[np.ndarray, float]:
        h, a, g, l1 = level(p)
        out = np.empty(w.size, dtype=complex)
        chunk = max(1, _BLOCK // max(a.size, 1))
        wg = g.T                                                  # (M, K)
        for i in range(0, w.size, chunk):
            wc = w[i:i + chunk]
            e2 = np.exp(-1j * wc[:, None] * (h * _GL_U)[None, :]) * _GL_WU[None, :]
            # (nc, K); a single row goes through the same matrix-matrix product as two (the
            # matrix-vector one rounds differently), so X(jw) does not depend on the batch
            inner = e2 @ wg if wc.size > 1 else (np.repeat(e2, 2, axis=0) @ wg)[:1]
            out[i:i + chunk] = h * np.sum(_expmj(wc, a) * inner, axis=1)
        return out, l1

    if check_tail:
        tail = call(np.array([T]))[0] - fv
        p_chk = int(math.ceil(math.log2(16.0 / T)))
        scale = float(np.max(np.abs(level(p_chk)[2])))
        if abs(tail) > 10.0 * rtol * max(scale, np.finfo(float).tiny):
            raise InputError(
                f"f(t) - final_value = {abs(tail):.3g} at t_final = {T:g} s "
                f"(max |f - final_value| = {scale:.3g}): the signal has not settled, "
                "so the neglected tail would spoil the transform; increase t_final, "
                "check final_value, or pass check_tail=False")

    p_cur = np.array([int(math.ceil(math.log2(max(w / math.pi, 16.0 / T)))) for w in om])
    with np.errstate(divide="ignore", invalid="ignore"):
        term = np.where(om > 0, fv / (1j * np.where(om > 0, om, 1.0)), 0.0)
    result = np.empty(om.size, dtype=complex)
    prev = np.zeros(om.size, dtype=complex)          # estimate on the current level
    have_prev = np.zeros(om.size, dtype=bool)
    pending = np.arange(om.size)
    try:
        while pending.size:
            still = []
            for p in np.unique(p_cur[pending]):
                p = int(p)
                idx = pending[p_cur[pending] == p]
                need = idx[~have_prev[idx]]
                if need.size:
                    prev[need] = integrate(p, om[need])[0]
                    have_prev[need] = True
                fine, l1 = integrate(p + 1, om[idx])
                X = term[idx] + fine
                ok = np.abs(fine - prev[idx]) <= rtol * np.abs(X) + 16.0 * _EPS * l1
                result[idx[ok]] = X[ok]
                bad = idx[~ok]
                prev[bad] = fine[~ok]
                p_cur[bad] = p + 1
                still.append(bad)
            pending = np.concatenate(still)
            if pending.size:                          # free levels no longer needed
                lowest = int(np.min(p_cur[pending]))
                for key in [k for k in levels if k < lowest]:
                    del levels[key]
    except _Budget:
        raise InputError(
            f"laplace_transform: rtol = {rtol:g} would need more than max_nodes = "
            f"{max_nodes} quadrature nodes at omega = {om[pending].tolist()[:5]} rad/s; "
            "f may be non-smooth, t_final too long for the frequency, or rtol too small"
        ) from None
    return result


class _Budget(Exception):
    """Internal: node budget exceeded."""


def _filon_moments(kappa: np.ndarray, mom: np.ndarray, cpow: np.ndarray) -> np.ndarray:
    """``int_0^1 p(u) e^{-j kappa u} du`` per (frequency, interval).

    ``p(u) = sum_n cpow[n] u^n`` (``cpow`` (k+1, n_int), already scaled by
    ``h^n``).  For ``kappa <= 1`` a Taylor series in ``-j kappa`` with the
    moments ``mom[m] = int_0^1 p(u) u^m du`` (no cancellation); beyond, the
    closed form ``J_0 = (1 - e^{-jk})/(jk)``, ``J_n = (n J_{n-1} - e^{-jk})/(jk)``
    (error amplification at most ``n!/kappa^n <= 120``).
    """
    small = kappa <= 1.0
    any_small = bool(np.any(small))
    all_small = any_small and bool(np.all(small))
    out = None
    if any_small:
        ks = kappa if all_small else np.where(small, kappa, 0.0)
        kmax = float(np.max(ks))
        nterm, term = 1, 1.0
        while nterm < mom.shape[0] and term > 1e-18:
            term *= kmax / nterm
            nterm += 1
        # sum_m mom_m (-j k)^m / m! = E(k^2) - j k O(k^2), even and odd parts
        # evaluated by Horner in x = k^2 (real arithmetic for real data)
        x = ks * ks
        ev = [(-1) ** (m // 2) * mom[m] / math.factorial(m) for m in range(0, nterm, 2)]
        od = [(-1) ** (m // 2) * mom[m] / math.factorial(m) for m in range(1, nterm, 2)]
        E = np.broadcast_to(ev[-1], ks.shape)
        for c in ev[-2::-1]:
            E = E * x + c
        if od:
            O = np.broadcast_to(od[-1], ks.shape)
            for c in od[-2::-1]:
                O = O * x + c
            acc = E - 1j * (ks * O)
        else:
            acc = E + 0j
        if all_small:
            return acc
        out = acc
    kl = kappa if out is None else np.where(small, 1.0, kappa)
    e = np.exp(-1j * kl)
    jk = 1j * kl
    J = (2.0 * np.sin(kl / 2.0) ** 2 + 1j * np.sin(kl)) / jk      # 1 - e^{-jk}, no cancellation
    acc = cpow[0] * J
    for n in range(1, cpow.shape[0]):
        J = (n * J - e) / jk
        acc = acc + cpow[n] * J
    return acc if out is None else np.where(small, out, acc)


def laplace_transform_samples(t: ArrayLike, x: ArrayLike, omega: ArrayLike, *,
                              final_value: complex | None = None,
                              degree: int = 3) -> np.ndarray:
    r"""``X(jw)`` from samples ``x(t_i)``, ``t_0 = 0 < t_1 < ...`` (non-uniform allowed).

    The samples are interpolated by a spline of odd ``degree`` (3: not-a-knot
    cubic; 1: piecewise linear; 5: quintic), and ``x_inf/(jw) + int_0^{t_N}
    (S(t) - x_inf) e^{-jwt} dt`` is integrated **exactly**, interval by
    interval, in closed form (Filon type); for ``w h <= 1`` the closed form
    is replaced by its Taylor series, which is free of cancellation.  The
    signal is assumed settled at ``x_inf`` after the last sample (the tail is
    not integrated), and impulses cannot be represented by samples.

    Accuracy is that of the interpolant: ``O(h^4 max|x''''|)`` for cubics, so
    sample densely near fast transients (e.g. near ``t = 0``).  Where ``w h > 1``
    the interpolant's own jumps in ``x'''`` at the knots add ``O(h x'''' / w^4)``
    content; for signals whose transform decays fast (step responses of high
    relative degree) keep ``w h <~ 1`` wherever ``x''''`` is not negligible.

    Parameters
    ----------
    t : array_like
        Strictly increasing sample times in seconds, ``t[0] == 0``.
    x : array_like
        Samples (real or complex), ``x[0]`` the right limit ``x(0+)``.
    omega : array_like
        Frequencies in rad/s, ``> 0`` (``0`` allowed when the final value is 0).
    final_value : complex, optional
        ``x_inf``; default ``x[-1]``.
    degree : {1, 3, 5}
        Spline degree.

    Returns
    -------
    numpy.ndarray
        Complex ``X(j omega)``.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 8.0, 8001)
    >>> X = laplace_transform_samples(t, 1 - np.exp(-5 * t), [1.0, 100.0])
    >>> exact = 1 / (1j * np.array([1.0, 100.0])) - 1 / (1j * np.array([1.0, 100.0]) + 5)
    >>> bool(np.allclose(X, exact, rtol=1e-9, atol=0))
    True
    """
    tt = np.asarray(t, dtype=float)
    xx = np.asarray(x)
    if tt.ndim != 1 or xx.shape != tt.shape:
        raise InputError(f"t and x must be 1-D arrays of equal length; got {tt.shape}, {xx.shape}")
    if degree not in (1, 3, 5):
        raise InputError(f"degree must be 1, 3 or 5; got {degree!r}")
    if tt.size < degree + 1:
        raise InputError(f"need at least {degree + 1} samples for degree {degree}")
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(xx))):
        raise InputError("t and x must be finite")
    if tt[0] != 0.0:
        raise InputError(f"t[0] must be 0 (the transform integrates from t = 0); got {tt[0]!r}")
    if np.any(np.diff(tt) <= 0):
        raise InputError("t must be strictly increasing")
    xinf = complex(xx[-1]) if final_value is None else complex(final_value)
    om = _as_omega(omega, allow_zero=(xinf == 0))
    is_complex = np.iscomplexobj(xx) or xinf.imag != 0

    def pieces(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if degree == 1:
            c = np.vstack([np.diff(values) / np.diff(tt), values[:-1]])
            return c, tt
        spl = make_interp_spline(tt, values, k=degree)
        pp = PPoly.from_spline(spl)
        return pp.c, pp.x

    if is_complex:
        cr, br = pieces(np.real(xx).astype(float))
        ci, _ = pieces(np.imag(xx).astype(float))
        c = cr + 1j * ci
    else:
        c, br = pieces(xx.astype(float))
    h_all = np.diff(br)
    keep = h_all > 0
    # only intervals inside [0, t_N]
    keep &= (br[:-1] >= tt[0]) & (br[1:] <= tt[-1])
    c = c[:, keep]
    left = br[:-1][keep]
    h = h_all[keep]
    c = c.astype(complex) if is_complex else c.copy()
    c[-1] = c[-1] - (xinf if is_complex else xinf.real)
    k = c.shape[0] - 1
    # cpow[n] = c_n h^n for the power u^n of u = (t - t_i)/h in [0, 1]
    cpow = np.array([c[k - n] * h ** n for n in range(k + 1)])
    nmom = 24                                  # enough for kappa <= 1 to 1e-18
    mom = np.array([sum(cpow[n] / (n + m + 1) for n in range(k + 1)) for m in range(nmom)])
    out = np.empty(om.size, dtype=complex)
    order = np.argsort(om, kind="stable")      # similar kappa within a block
    chunk = max(1, _BLOCK // max(h.size, 1))
    for i in range(0, om.size, chunk):
        sel = order[i:i + chunk]
        wc = om[sel]
        kappa = wc[:, None] * h[None, :]
        J = _filon_moments(kappa, mom, cpow)
        out[sel] = np.sum(_expmj(wc, left) * (h[None, :] * J), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        out += np.where(om > 0, xinf / (1j * om), 0.0)
    return out


# ------------------------------------------------------------------ inverse dynamics
TermFunc = Callable[[np.ndarray], ArrayLike]


@dataclass(frozen=True, eq=False)
class InverseTerm:
    """One term ``M(s) L[f(y, y', ..., y^(order))](s)`` of the plant input.

    Parameters
    ----------
    multiplier : control.TransferFunction or float or (num, den)
        ``M(s)``, possibly improper (a polynomial in ``s``: linear derivatives).
    func : callable or None
        ``None`` means ``f = y`` and the exact ``Y(s)`` is used; otherwise a
        vectorized ``func(D) -> (n_t,)`` of the derivative array ``D`` of shape
        ``(order + 1, n_t)`` (rows ``y, y', ...``), e.g. ``lambda D: np.sin(D[0])``.
    order : int
        Highest derivative ``func`` uses (``<= relative_degree - 1`` of the
        output; ignored for ``func=None``).

    Examples
    --------
    >>> import numpy as np
    >>> term = InverseTerm(9.8, lambda D: np.sin(D[0]), 0)
    >>> complex(term.multiplier_response([1.0])[0])
    (9.8+0j)
    """

    multiplier: Any
    func: TermFunc | None = None
    order: int = 0
    num: np.ndarray = field(init=False, repr=False)
    den: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        num, den = _tf_coefficients(self.multiplier, "multiplier M(s)")
        if self.func is not None and not callable(self.func):
            raise InputError("func must be None (f = y) or a callable of the derivative array")
        object.__setattr__(self, "order", _check_order(self.order))
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)

    def multiplier_response(self, omega: ArrayLike) -> np.ndarray:
        """``M(j omega)``."""
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        s = 1j * om
        with np.errstate(divide="ignore", invalid="ignore"):
            return _polyval(self.num, s) / _polyval(self.den, s)


def _as_term(term: Any) -> InverseTerm:
    if isinstance(term, InverseTerm):
        return term
    if isinstance(term, tuple) and len(term) in (2, 3):
        return InverseTerm(*term)
    raise InputError(
        "each inverse-dynamics term must be an InverseTerm or a tuple (M, f) / (M, f, order); "
        f"got {term!r}")


@dataclass(frozen=True, eq=False)
class InverseDynamics:
    r"""The plant input in the Laplace domain: ``U(s) = sum_j M_j(s) L[f_j](s)``.

    Parameters
    ----------
    terms : sequence
        :class:`InverseTerm` objects or tuples ``(M, f)`` / ``(M, f, order)``.

    Examples
    --------
    The rigid slow model ``2 q'' + 9.8 sin q = u`` of the flexible-joint robot:

    >>> import numpy as np, control
    >>> inv = InverseDynamics([(control.tf([2.0, 0.0, 0.0], [1.0]), None),
    ...                        (9.8, lambda D: np.sin(D[0]), 0)])
    >>> len(inv.terms)
    2
    """

    terms: tuple[InverseTerm, ...]

    def __post_init__(self) -> None:
        raw = self.terms
        if isinstance(raw, InverseTerm) or (
                isinstance(raw, tuple) and raw and not isinstance(raw[0], (InverseTerm, tuple))):
            raise InputError("terms must be a sequence of terms, e.g. [(M, None)], not one term")
        if not isinstance(raw, (list, tuple)):
            raise InputError(f"terms must be a list or tuple of terms; got {type(raw).__name__}")
        terms = tuple(_as_term(t) for t in self.terms)
        if not terms:
            raise InputError("InverseDynamics needs at least one term")
        object.__setattr__(self, "terms", terms)

    def input_transform(self, output: AcceptableOutput, omega: ArrayLike, *,
                        t_final: float | None = None, rtol: float = 1e-12) -> np.ndarray:
        """``U(j omega)`` for the acceptable output ``output``."""
        om = _as_omega(omega, allow_zero=False)
        F = transform_terms(output, [(t.func, t.order) for t in self.terms], om,
                            t_final=t_final, rtol=rtol)
        return np.sum([t.multiplier_response(om) * Fj for t, Fj in zip(self.terms, F)], axis=0)


def _default_t_final(output: AcceptableOutput, order: int) -> float:
    tol = 1e-15 * max(1.0, abs(output.final_value))
    return max(output.decay_time(tol, order=min(order, max(output.relative_degree - 1, 0))), 1e-3)


def transform_terms(output: AcceptableOutput,
                    funcs: Sequence[TermFunc | None | tuple[TermFunc | None, int]],
                    omega: ArrayLike, *, t_final: float | None = None,
                    rtol: float = 1e-12) -> list[np.ndarray]:
    """Transforms ``F_j(j omega) = L[f_j(y, ..., y^(m_j))]`` of an acceptable output.

    Compute these once and reuse them with many multipliers
    (:func:`ltie_from_transforms`): the nonlinear terms of a plant family
    usually share ``f_j`` and differ only in the coefficients ``M_j``.

    Parameters
    ----------
    output : AcceptableOutput
    funcs : sequence
        ``None`` (``f = y``: the exact ``Y(j omega)``), or ``(f, order)`` pairs
        (a bare callable means ``order = 0``).
    omega : array_like
        Frequencies in rad/s, ``> 0``.
    t_final : float, optional
        Integration horizon; default ``output.decay_time(1e-15 max(1, |y_inf|))``.
    rtol : float
        Passed to :func:`laplace_transform`.

    Returns
    -------
    list of numpy.ndarray
        One complex array per entry of ``funcs``.

    Raises
    ------
    InputError
        If a callable needs ``order >= relative_degree``: those derivatives
        contain impulses at ``t = 0`` that no time-domain quadrature sees; write
        linear derivative terms as ``s^n`` factors of the multiplier instead.

    Examples
    --------
    >>> import numpy as np
    >>> y = AcceptableOutput.paper(50.0)
    >>> w = np.array([1.0, 100.0])
    >>> Fy, Fdd = transform_terms(y, [None, (lambda D: D[2], 2)], w)
    >>> bool(np.allclose(Fdd, (1j * w) ** 2 * Fy, rtol=1e-10))
    True
    """
    if not isinstance(output, AcceptableOutput):
        raise InputError("output must be an AcceptableOutput")
    om = _as_omega(omega, allow_zero=False)
    Y = output.laplace(1j * om)
    result: list[np.ndarray] = []
    for item in funcs:
        if item is None:
            result.append(Y.copy())
            continue
        if isinstance(item, tuple):
            if len(item) != 2:
                raise InputError("each entry of funcs must be None, f, or (f, order)")
            func, order = item
            if func is None:
                result.append(Y.copy())
                continue
        else:
            func, order = item, 0
        if not callable(func):
            raise InputError(f"f must be callable; got {type(func).__name__}")
        order = _check_order(order)
        if order >= output.relative_degree:
            raise InputError(
                f"f uses y^({order}) but Y(s) has relative degree {output.relative_degree}: "
                f"y^({output.relative_degree}) and beyond contain impulses at t = 0 that a "
                "time-domain quadrature misses; put linear derivative terms in the "
                "multiplier (M(s) = c s^n with f = None)")
        final_state = np.zeros((order + 1, 1))
        final_state[0, 0] = output.final_value
        fin = np.asarray(func(final_state)).ravel()
        if fin.size != 1:
            raise InputError("f(D) must return one value per column of D")
        T = _default_t_final(output, order) if t_final is None else float(t_final)

        def g(t: np.ndarray, func: TermFunc = func, order: int = order) -> np.ndarray:
            return np.asarray(func(output.derivatives(t, order)))

        result.append(laplace_transform(g, om, t_final=T, final_value=complex(fin[0]),
                                        rtol=rtol))
    return result


def multiplier_response(multiplier: Any, omega: ArrayLike) -> np.ndarray:
    """``M(j omega)`` of a multiplier (transfer function, number, or (num, den)).

    Examples
    --------
    >>> import control
    >>> complex(multiplier_response(control.tf([2.0, 0.0, 9.8], [1.0]), [1.0])[0])
    (7.800000000000001+0j)
    """
    return InverseTerm(multiplier).multiplier_response(omega)


def ltie_from_transforms(Y: ArrayLike, terms: Sequence[tuple[ArrayLike, ArrayLike]]
                         ) -> np.ndarray:
    """``P = Y / sum_j M_j F_j`` from precomputed frequency-domain values.

    Parameters
    ----------
    Y : array_like
        ``Y(j omega)`` (complex, length ``n_omega``).
    terms : sequence of (M_values, F_values)
        ``M_j(j omega)`` (array or scalar) and ``F_j(j omega)`` pairs.

    Examples
    --------
    >>> import numpy as np
    >>> Y = np.array([0.5 - 0.5j])
    >>> P = ltie_from_transforms(Y, [(2.0, Y), (1j, Y)])       # 1 / (2 + 1j)
    >>> bool(np.allclose(P, 1 / (2 + 1j)))
    True
    """
    Yv = np.atleast_1d(np.asarray(Y, dtype=complex))
    if Yv.ndim != 1:
        raise InputError("Y must be a 1-D array over omega")
    if len(terms) == 0:
        raise InputError("at least one (M, F) term is needed")
    U = np.zeros_like(Yv)
    for j, pair in enumerate(terms):
        if len(pair) != 2:
            raise InputError(f"term {j} must be a pair (M_values, F_values)")
        M = np.asarray(pair[0], dtype=complex)
        F = np.asarray(pair[1], dtype=complex)
        try:
            U = U + np.broadcast_to(M, Yv.shape) * np.broadcast_to(F, Yv.shape)
        except ValueError:
            raise InputError(
                f"term {j}: shapes {M.shape}, {F.shape} do not match Y {Yv.shape}") from None
    if np.any(U == 0) or not np.all(np.isfinite(U)):
        raise InputError("U(j omega) is zero or non-finite at some frequency: no LTIE there")
    return Yv / U


def ltie_response(output: AcceptableOutput, inverse: InverseDynamics, omega: ArrayLike, *,
                  t_final: float | None = None, rtol: float = 1e-12) -> np.ndarray:
    """The LTIE ``P(j omega) = Y(j omega) / U(j omega)`` of one acceptable output.

    Parameters
    ----------
    output : AcceptableOutput
        ``Y(s)``.
    inverse : InverseDynamics
        ``U(s) = sum_j M_j(s) L[f_j]``.
    omega : array_like
        Design frequencies in rad/s, ``> 0``.
    t_final : float, optional
        Horizon of the nonlinear terms' quadrature (default from
        :meth:`AcceptableOutput.decay_time`).
    rtol : float
        Accuracy of each nonlinear transform.

    Returns
    -------
    numpy.ndarray
        Complex ``P(j omega)``.

    Examples
    --------
    >>> import numpy as np, control
    >>> y = AcceptableOutput.paper(10.0)
    >>> inv = InverseDynamics([(2.0, lambda D: D[2], 2), (9.8, lambda D: D[0], 0)])
    >>> w = np.array([0.1, 8.0, 1000.0])
    >>> P = ltie_response(y, inv, w)
    >>> float(np.max(np.abs(P * (2 * (1j * w) ** 2 + 9.8) - 1))) < 1e-9
    True
    """
    if not isinstance(inverse, InverseDynamics):
        raise InputError("inverse must be an InverseDynamics")
    om = _as_omega(omega, allow_zero=False)
    F = transform_terms(output, [(t.func, t.order) for t in inverse.terms], om,
                        t_final=t_final, rtol=rtol)
    pairs = [(t.multiplier_response(om), Fj) for t, Fj in zip(inverse.terms, F)]
    return ltie_from_transforms(output.laplace(1j * om), pairs)


def ltie_from_signals(t: ArrayLike, y: ArrayLike, u: ArrayLike, omega: ArrayLike, *,
                      y_final: float | None = None, u_final: float | None = None,
                      degree: int = 3) -> np.ndarray:
    """Simulation-based LTIE ``P(j omega) = L[y] / L[u]`` from sampled signals.

    Both signals must have settled by the last sample (final values default to
    the last samples) and start at ``t = 0``; see
    :func:`laplace_transform_samples`.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 10.0, 20001)
    >>> u = np.ones_like(t)                      # step input
    >>> y = 1 - np.exp(-2 * t)                   # through P = 2/(s+2)
    >>> P = ltie_from_signals(t, y, u, [1.0, 10.0])
    >>> bool(np.allclose(P, 2 / (1j * np.array([1.0, 10.0]) + 2), rtol=1e-8))
    True
    """
    Y = laplace_transform_samples(t, y, omega, final_value=y_final, degree=degree)
    U = laplace_transform_samples(t, u, omega, final_value=u_final, degree=degree)
    if np.any(U == 0):
        raise InputError("L[u](j omega) is zero at some frequency: no LTIE there")
    return Y / U


# ------------------------------------------------------------------ rational fit
@dataclass(frozen=True, eq=False)
class RationalFit:
    """A rational model ``P(s) = num(s) / den(s)`` fitted to frequency-response data.

    Attributes
    ----------
    num, den : numpy.ndarray
        Coefficients, highest power first; ``den`` is monic and includes the
        ``integrators`` factor ``s^i``.
    zeros, poles : numpy.ndarray
        Roots of ``num`` and ``den`` (the poles include the integrators).
    max_rel_error, rms_rel_error : float
        ``max_k`` and RMS of ``|P_fit(j w_k) - P_k| / |P_k|`` over the data.
    stable : bool
        No pole in the open right half plane (integrators and poles on the
        imaginary axis count as stable, i.e. at most marginal).
    integrators : int
        Fixed poles at ``s = 0``.
    reflected : int
        Number of unstable poles mirrored into the left half plane.
    iterations : int
        Sanathanan-Koerner iterations performed.
    omega_ref : float
        Frequency (rad/s) used to normalize ``s`` in the least squares.
    cond : float
        Condition number of the last (column-scaled) least-squares matrix.
    """

    num: np.ndarray
    den: np.ndarray
    zeros: np.ndarray
    poles: np.ndarray
    max_rel_error: float
    rms_rel_error: float
    stable: bool
    integrators: int
    reflected: int
    iterations: int
    omega_ref: float
    cond: float

    @property
    def tf(self) -> control.TransferFunction:
        """The fit as a ``control.TransferFunction``."""
        return control.tf(self.num, self.den)

    def frequency_response(self, omega: ArrayLike) -> np.ndarray:
        """``P_fit(j omega)``."""
        s = 1j * np.atleast_1d(np.asarray(omega, dtype=float))
        with np.errstate(divide="ignore", invalid="ignore"):
            return _polyval(self.num, s) / _polyval(self.den, s)


def _vander(s: np.ndarray, deg: int) -> np.ndarray:
    """Columns ``s^deg, ..., s, 1``."""
    return s[:, None] ** np.arange(deg, -1, -1)[None, :]


def _solve_real(rows: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, float]:
    """Real least squares of complex equations (real and imaginary parts stacked),
    with unit-norm column scaling; returns (x, condition number)."""
    A = np.vstack([rows.real, rows.imag])
    b = np.concatenate([rhs.real, rhs.imag])
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    As = A / scale
    x, *_ = np.linalg.lstsq(As, b, rcond=None)
    sv = np.linalg.svd(As, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0 else float("inf")
    return x / scale, cond


def fit_rational(omega: ArrayLike, values: ArrayLike, *, zeros: int, poles: int,
                 weights: ArrayLike | None = None, iterations: int = 20, stable: bool = True,
                 integrators: int = 0, refine: bool = False) -> RationalFit:
    r"""Golubev-style rational fit ``P(s) ~ N(s) / (s^i D(s))`` of frequency-response data.

    Golubev & Horowitz (1982) fit a rational transfer function to input/output
    transform data through equations that are linear in the coefficients.  Here:
    with ``H_k = P_k (j w_k)^i`` and ``s`` normalized by ``omega_ref =
    sqrt(min w * max w)``, minimize ``sum_k |rho_k (N(s_k) - H_k D(s_k))|^2``
    over real coefficients, ``D`` monic of degree ``poles``, ``N`` of degree
    ``zeros``, ``rho_k = w_k / |D_prev(s_k)|`` (Sanathanan-Koerner; first pass
    ``D_prev = 1``), until ``D`` stops changing.  With ``stable=True`` poles in
    the open right half plane are mirrored (``p -> -conj(p)``) and ``N`` is
    re-solved for the mirrored ``D`` (a linear output-error problem).  With
    ``refine=True`` a Levenberg-Marquardt polish of the weighted output error
    ``w_k |N/D - H_k|`` follows the iterations (before the reflection).

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s (> 0).
    values : array_like
        Complex ``P(j omega)``.
    zeros, poles : int
        Degrees of ``N`` and ``D``; ``poles`` excludes the integrators.
    weights : array_like, optional
        Positive weights over ``omega``; default ``1/|P|`` (relative error).
    iterations : int
        Maximum Sanathanan-Koerner iterations (>= 1).
    stable : bool
        Reflect unstable poles.
    integrators : int
        Known poles at ``s = 0`` (e.g. 2 for a double integrator).
    refine : bool
        Polish the output error by nonlinear least squares.

    Returns
    -------
    RationalFit

    Examples
    --------
    >>> import numpy as np
    >>> w = np.logspace(-1, 2, 30)
    >>> s = 1j * w
    >>> fit = fit_rational(w, 5 * (s + 2) / (s ** 2 * (s ** 2 + 3 * s + 10)),
    ...                    zeros=1, poles=2, integrators=2)
    >>> np.round(fit.num, 8).tolist(), np.round(fit.den, 8).tolist()
    ([5.0, 10.0], [1.0, 3.0, 10.0, 0.0, 0.0])
    >>> fit.max_rel_error < 1e-10
    True
    """
    om = _as_omega(omega, allow_zero=False)
    P = np.atleast_1d(np.asarray(values, dtype=complex))
    if P.shape != om.shape:
        raise InputError(f"values must match omega in shape; got {P.shape} vs {om.shape}")
    if not np.all(np.isfinite(P)) or np.any(P == 0):
        raise InputError("values must be finite and nonzero")
    for name, v in (("zeros", zeros), ("poles", poles), ("integrators", integrators)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InputError(f"{name} must be a non-negative integer; got {v!r}")
    zeros, poles, integrators = int(zeros), int(poles), int(integrators)
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) \
            or iterations < 1:
        raise InputError(f"iterations must be a positive integer; got {iterations!r}")
    nunk = zeros + 1 + poles
    if 2 * om.size < nunk:
        raise InputError(
            f"{nunk} real coefficients but only {2 * om.size} real equations: "
            "give more frequencies or lower orders")
    if weights is None:
        wts = 1.0 / np.abs(P)
    else:
        wts = np.atleast_1d(np.asarray(weights, dtype=float))
        if wts.shape != om.shape or not np.all(np.isfinite(wts)) or np.any(wts <= 0):
            raise InputError("weights must be positive finite values, one per frequency")
    w_ref = float(np.sqrt(om.min() * om.max()))
    s = 1j * om / w_ref
    H = P * (1j * om) ** integrators
    # w |P_fit - P| = (w / w^i) |N/D - H|: weights of the H residual
    wts = wts / om ** integrators
    Vn = _vander(s, zeros)
    Vd = _vander(s, poles)                               # s^poles ... 1
    d = np.zeros(poles + 1)
    d[0] = 1.0
    Dprev = np.ones_like(s)
    cond = float("nan")
    it = 0
    n_coef = np.zeros(zeros + 1)
    for it in range(1, int(iterations) + 1):
        rho = wts / np.abs(Dprev)
        rows = np.hstack([Vn, -H[:, None] * Vd[:, 1:]]) * rho[:, None]
        rhs = H * Vd[:, 0] * rho
        x, cond = _solve_real(rows, rhs)
        n_coef = x[:zeros + 1]
        d_new = np.concatenate([[1.0], x[zeros + 1:]])
        change = np.linalg.norm(d_new - d) / max(np.linalg.norm(d_new), 1.0)
        d = d_new
        Dprev = Vd @ d
        if change < 1e-13:
            break
    if refine:
        n_coef, d = _refine_output_error(Vn, Vd, H, wts, n_coef, d)
    reflected = 0
    roots = np.roots(d) if poles else np.zeros(0, dtype=complex)
    if stable and roots.size and np.any(roots.real > 0):
        reflected = int(np.sum(roots.real > 0))
        roots = np.where(roots.real > 0, -roots.conj(), roots)
        d = np.real(np.poly(roots))
        Dv = Vd @ d
        rho = wts / np.abs(Dv)
        n_coef, cond = _solve_real(Vn * rho[:, None], H * Dv * rho)
    # back to unscaled s: N(s/w_ref) / D(s/w_ref), D made monic in s
    num = n_coef * w_ref ** (poles - zeros + np.arange(zeros + 1))
    den = d * w_ref ** np.arange(poles + 1)
    den_full = np.concatenate([den, np.zeros(integrators)])
    fitted = (Vn @ n_coef) / (Vd @ d) / (1j * om) ** integrators
    rel = np.abs(fitted - P) / np.abs(P)
    num_t = _trim(num)
    zeros_r = np.roots(num_t) if num_t.size > 1 else np.zeros(0, dtype=complex)
    poles_r = np.concatenate([roots * w_ref, np.zeros(integrators)]).astype(complex)
    tol_rhp = 1e-9 * max(1.0, float(np.max(np.abs(poles_r)))) if poles_r.size else 0.0
    is_stable = bool(not poles_r.size or np.all(poles_r.real <= tol_rhp))
    return RationalFit(num=num, den=den_full, zeros=zeros_r, poles=poles_r,
                       max_rel_error=float(np.max(rel)),
                       rms_rel_error=float(np.sqrt(np.mean(rel ** 2))),
                       stable=is_stable, integrators=integrators, reflected=reflected,
                       iterations=it, omega_ref=w_ref, cond=cond)


def _refine_output_error(Vn: np.ndarray, Vd: np.ndarray, H: np.ndarray, wts: np.ndarray,
                         n0: np.ndarray, d0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on ``w |N/D - H|`` in the normalized coefficients."""
    nz = n0.size

    def resid(x: np.ndarray) -> np.ndarray:
        N = Vn @ x[:nz]
        D = Vd @ np.concatenate([[1.0], x[nz:]])
        r = wts * (N / D - H)
        return np.concatenate([r.real, r.imag])

    x0 = np.concatenate([n0, d0[1:]])
    try:
        sol = scipy.optimize.least_squares(resid, x0, method="lm", xtol=1e-15, ftol=1e-15,
                                           gtol=1e-15, max_nfev=200 * (x0.size + 1))
    except ValueError:                       # fewer residuals than unknowns for "lm"
        return n0, d0
    if np.sum(sol.fun ** 2) <= np.sum(resid(x0) ** 2):
        return sol.x[:nz], np.concatenate([[1.0], sol.x[nz:]])
    return n0, d0


def fit_rational_auto(omega: ArrayLike, values: ArrayLike, *, max_order: int = 8,
                      tol: float = 1e-3, relative_degree: int | None = None,
                      integrators: int = 0, weights: ArrayLike | None = None,
                      stable: bool = True, iterations: int = 20,
                      refine: bool = False) -> RationalFit:
    """The lowest-order :func:`fit_rational` with ``max_rel_error <= tol``.

    For ``n = 0, 1, ..., max_order`` free poles (the integrators come on top)
    and the numerator degree ``n + integrators - relative_degree`` (when
    ``relative_degree``, the relative degree of the whole ``P``, is None:
    ``0, 1, ..., n`` in turn), the first fit whose maximum relative error is
    at most ``tol`` is returned: the fewest poles, then the fewest zeros.

    Raises
    ------
    InputError
        When no order up to ``max_order`` reaches ``tol`` (the message gives
        the best error found).

    Examples
    --------
    >>> import numpy as np
    >>> w = np.logspace(-1, 3, 40)
    >>> s = 1j * w
    >>> fit = fit_rational_auto(w, 1 / (2 * s ** 2 + 9.8), tol=1e-6)
    >>> len(fit.poles), len(fit.zeros)
    (2, 0)
    """
    if isinstance(max_order, bool) or not isinstance(max_order, (int, np.integer)) \
            or max_order < 0:
        raise InputError(f"max_order must be a non-negative integer; got {max_order!r}")
    if not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol must be positive; got {tol!r}")
    if relative_degree is not None and (isinstance(relative_degree, bool) or not isinstance(
            relative_degree, (int, np.integer)) or relative_degree < 0):
        raise InputError(f"relative_degree must be a non-negative integer; got {relative_degree!r}")
    om = _as_omega(omega, allow_zero=False)
    best: RationalFit | None = None
    for n in range(int(max_order) + 1):
        if relative_degree is None:
            choices = range(0, n + 1)
        else:
            nz = n + int(integrators) - int(relative_degree)
            choices = range(nz, nz + 1) if nz >= 0 else range(0)
        for nz in choices:                       # fewest zeros first
            if 2 * om.size < nz + 1 + n:
                continue
            fit = fit_rational(om, values, zeros=nz, poles=n, weights=weights,
                               iterations=iterations, stable=stable,
                               integrators=integrators, refine=refine)
            if best is None or fit.max_rel_error < best.max_rel_error:
                best = fit
            if fit.max_rel_error <= tol:
                return fit
    got = "no admissible order" if best is None else \
        f"best max relative error {best.max_rel_error:.3g} with {len(best.poles)} poles"
    raise InputError(
        f"fit_rational_auto: no model with at most {max_order} free poles fits to "
        f"tol = {tol:g} ({got}); raise max_order or tol, or check the data")
