"""Uncertain plant models: parameter box, nominal, sampling, safe expressions.

An :class:`UncertainPlant` is a family of SISO plants ``P(s; p)`` indexed by a box of
real parameters ``p`` (each either an interval ``(lo, hi)`` or a fixed value), with a
nominal point inside the box and an optional pure delay ``exp(-tau*s)``. The plant is
given either as a broadcasting Python callable ``func(s, **params)`` or as a *safe
expression string* (parsed with :mod:`ast` against a whitelist, never executed).

:meth:`UncertainPlant.sample` draws a finite set of plants (:class:`PlantSamples`) from
the box and :meth:`UncertainPlant.frequency_response` evaluates them on a frequency
grid, which is what templates are made of. Where the plant is rational times a pure
delay, every sample also carries its numerator and denominator
(:class:`RationalModels`), which stability checks need. The rational models are
extracted symbolically with the vectorized :class:`RationalArray` type and verified
against direct numeric evaluation.
"""

from __future__ import annotations

import ast
import keyword
import numbers
import operator
import unicodedata
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qftopt.exceptions import ExpressionError, InputError

__all__ = [
    "SAMPLING_METHODS",
    "UncertainPlant",
    "PlantSamples",
    "RationalModels",
    "RationalArray",
]

#: Valid values of ``method`` in :meth:`UncertainPlant.sample`.
SAMPLING_METHODS: tuple[str, ...] = ("grid", "edges", "random", "list")

_DEFAULT_POINTS = 5
_DEFAULT_SAMPLES = 100
_MAX_DEGREE = 200  # symbolic extraction gives up above this polynomial degree
_MAX_POWER = 64  # largest |n| of an integer power of a rational function
_MAX_EXPRESSION_LENGTH = 10_000
# Frequencies (rad/s) at which an extracted rational model is checked against direct
# numeric evaluation; deliberately "odd" values, unlikely to be poles of a user model.
_VERIFY_OMEGA = np.array([0.0731, 0.519, 1.93, 7.37, 43.1])
_VERIFY_RTOL = 1e-8
_NOMINAL_RTOL = 1e-12  # a sample this close to the nominal point *is* the nominal


# --------------------------------------------------------------------------------------
# Vectorized rational functions of s (times a pure delay)
# --------------------------------------------------------------------------------------


class _NotRational(Exception):
    """Internal: the model cannot be written as rational(s) * exp(-tau*s)."""


def _trim_columns(c: np.ndarray) -> np.ndarray:
    """Drop leading coefficient columns that are exactly zero for every row."""
    nonzero = np.any(c != 0, axis=0)
    if not nonzero.any():
        return c[:, -1:]
    first = int(np.argmax(nonzero))
    return c[:, first:] if first else c


def _pad_left(c: np.ndarray, width: int) -> np.ndarray:
    if c.shape[1] == width:
        return c
    return np.concatenate([np.zeros((c.shape[0], width - c.shape[1])), c], axis=1)


def _common_rows(*arrays: np.ndarray) -> int:
    rows = {a.shape[0] for a in arrays}
    rows.discard(1)
    if len(rows) > 1:
        raise _NotRational("sample counts do not broadcast")
    return rows.pop() if rows else 1


def _rows_to(a: np.ndarray, m: int) -> np.ndarray:
    if a.shape[0] == m:
        return a
    return np.broadcast_to(a, (m,) + a.shape[1:])


def _poly_add(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    m = _common_rows(a, b)
    width = max(a.shape[1], b.shape[1])
    return _pad_left(_rows_to(a, m), width) + _pad_left(_rows_to(b, m), width)


def _poly_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise polynomial product (convolution), looping over the shorter degree."""
    m = _common_rows(a, b)
    if a.shape[1] > b.shape[1]:
        a, b = b, a
    p, q = a.shape[1], b.shape[1]
    if p + q - 2 > _MAX_DEGREE:
        raise _NotRational("degree too high")
    a = _rows_to(a, m)
    b = _rows_to(b, m)
    out = np.zeros((m, p + q - 1))
    for i in range(p):
        out[:, i:i + q] += a[:, i:i + 1] * b
    return out


def _polyval_rows(coef: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Evaluate the polynomial of every row of ``coef`` (n, p) at ``s`` (k, 1) -> (k, n)."""
    acc = np.empty((s.shape[0], coef.shape[0]), dtype=complex)
    acc[...] = coef[:, 0]
    for j in range(1, coef.shape[1]):
        acc = acc * s + coef[:, j]
    return acc


def _is_real_number(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


class RationalArray:
    """Vectorized rational functions of ``s`` times a pure delay, one per sample.

    Row ``i`` represents ``num[i](s) / den[i](s) * exp(-delay[i] * s)``, coefficients
    highest power first (python-control order). Arithmetic (``+ - * /``, integer
    ``**`` including negative powers, unary ``-``/``+``) and :meth:`exp` work
    row-wise, with numbers and parameter arrays of shape ``(n_samples,)`` broadcast as
    constants; numpy ufuncs (``np.add``, ``np.multiply``, ``np.exp``, ...) dispatch
    here through ``__array_ufunc__``, so a plant callable written with numpy can be
    called with the symbolic variable :meth:`variable` to extract its rational model.
    Operations that leave the rational-times-delay class (adding terms with different
    delays, a non-integer power of ``s``, ``exp`` of a non-linear argument, an
    unsupported ufunc...) raise an internal error (or ``TypeError`` for unsupported
    ufuncs), which :class:`UncertainPlant` reads as "not rational".

    Parameters
    ----------
    num, den : array_like
        Coefficient arrays of shape ``(m, p)`` and ``(m, q)`` (1-D means one row);
        ``m`` may be 1 for either, broadcasting over the other.
    delay : array_like, optional
        Delays in seconds, shape ``(m,)`` or scalar; default 0.

    Examples
    --------
    >>> import numpy as np
    >>> s = RationalArray.variable()
    >>> a = np.array([1.0, 2.0])
    >>> g = 3 / (s * (s + a)) * np.exp(-0.5 * s)
    >>> g.num.tolist(), g.den.tolist(), g.delay.tolist()
    ([[3.0], [3.0]], [[1.0, 1.0, 0.0], [1.0, 2.0, 0.0]], [0.5, 0.5])
    """

    __slots__ = ("num", "den", "delay")
    __hash__ = None  # type: ignore[assignment]

    def __init__(self, num: ArrayLike, den: ArrayLike, delay: ArrayLike = 0.0):
        arrays = []
        for label, value in (("num", num), ("den", den)):
            arr = np.asarray(value)
            if arr.dtype.kind not in "iuf":
                raise InputError(f"RationalArray: {label} must be real numbers")
            arr = np.atleast_2d(arr.astype(float))
            if arr.ndim != 2 or arr.shape[1] == 0:
                raise InputError(f"RationalArray: {label} must have shape (m, degree+1)")
            if not np.all(np.isfinite(arr)):
                raise InputError(f"RationalArray: {label} must be finite")
            arrays.append(arr)
        tau = np.atleast_1d(np.asarray(delay, dtype=float))
        if tau.ndim != 1 or not np.all(np.isfinite(tau)):
            raise InputError("RationalArray: delay must be a finite scalar or (m,) array")
        try:
            m = _common_rows(arrays[0], arrays[1], tau)
        except _NotRational:
            raise InputError("RationalArray: num, den and delay have inconsistent "
                             "numbers of rows") from None
        self.num = _rows_to(arrays[0], m)
        self.den = _rows_to(arrays[1], m)
        self.delay = _rows_to(tau, m)

    # -- construction helpers ----------------------------------------------------------
    @classmethod
    def _make(cls, num: np.ndarray, den: np.ndarray, delay: np.ndarray) -> RationalArray:
        """Internal constructor: tidy, check, no input validation."""
        num = _trim_columns(num)
        den = _trim_columns(den)
        if den.shape[1] == 1:
            d0 = den[:, 0]
            if np.any(d0 == 0):
                raise _NotRational("division by zero")
            num = num / d0[:, None]
            den = np.ones((den.shape[0], 1))
        if num.shape[1] - 1 > _MAX_DEGREE or den.shape[1] - 1 > _MAX_DEGREE:
            raise _NotRational("degree too high")
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))
                and np.all(np.isfinite(delay))):
            raise _NotRational("non-finite coefficient")
        obj = cls.__new__(cls)
        obj.num, obj.den, obj.delay = num, den, delay
        return obj

    @classmethod
    def variable(cls) -> RationalArray:
        """The Laplace variable ``s`` (one row).

        Returns
        -------
        RationalArray

        Examples
        --------
        >>> s = RationalArray.variable()
        >>> (s * s + 1).num.tolist()
        [[1.0, 0.0, 1.0]]
        """
        return cls._make(np.array([[1.0, 0.0]]), np.array([[1.0]]), np.zeros(1))

    @classmethod
    def constant(cls, value: ArrayLike) -> RationalArray:
        """A constant (per sample): a real scalar or an ``(m,)`` array.

        Parameters
        ----------
        value : float or array_like of shape (m,)

        Returns
        -------
        RationalArray

        Examples
        --------
        >>> RationalArray.constant([1.0, 2.0]).num.tolist()
        [[1.0], [2.0]]
        """
        try:
            return cls._coerce(value)
        except _NotRational:
            raise InputError("RationalArray.constant: value must be a finite real "
                             "scalar or 1-D array") from None

    @classmethod
    def _coerce(cls, x: Any) -> RationalArray:
        if isinstance(x, RationalArray):
            return x
        arr = np.asarray(x)
        if arr.dtype == object and arr.shape == () and isinstance(arr.item(), RationalArray):
            return arr.item()  # e.g. np.polyval on the symbolic variable
        if arr.dtype.kind == "c":
            if np.any(arr.imag != 0):
                raise _NotRational("complex constant")
            arr = arr.real
        if arr.dtype.kind not in "iuf" or arr.ndim > 1:
            raise _NotRational(f"unsupported operand {type(x).__name__}")
        arr = np.atleast_1d(arr.astype(float))
        if not np.all(np.isfinite(arr)):
            raise _NotRational("non-finite constant")
        m = arr.shape[0]
        return cls._make(arr[:, None], np.ones((m, 1)), np.zeros(m))

    def __len__(self) -> int:
        return self.num.shape[0]

    def __repr__(self) -> str:
        return (f"RationalArray(rows={self.num.shape[0]}, num_degree={self.num.shape[1] - 1}, "
                f"den_degree={self.den.shape[1] - 1})")

    def __bool__(self) -> bool:
        raise _NotRational("truth value of a symbolic plant")

    # -- arithmetic --------------------------------------------------------------------
    def _is_zero(self) -> bool:
        return not np.any(self.num)

    def _add(self, other: RationalArray) -> RationalArray:
        m = _common_rows(self.num, other.num, self.delay, other.delay)
        d1, d2 = _rows_to(self.delay, m), _rows_to(other.delay, m)
        if not np.allclose(d1, d2, rtol=1e-12, atol=1e-15):
            if self._is_zero():
                return other
            if other._is_zero():
                return self
            raise _NotRational("sum of terms with different delays")
        if self.den.shape == other.den.shape and np.array_equal(self.den, other.den):
            num, den = _poly_add(self.num, other.num), self.den
        else:
            num = _poly_add(_poly_mul(self.num, other.den), _poly_mul(other.num, self.den))
            den = _poly_mul(self.den, other.den)
        return RationalArray._make(num, _rows_to(den, num.shape[0]), np.array(d1))

    def _mul(self, other: RationalArray) -> RationalArray:
        num = _poly_mul(self.num, other.num)
        den = _poly_mul(self.den, other.den)
        m = _common_rows(num, self.delay, other.delay)
        return RationalArray._make(_rows_to(num, m), _rows_to(den, m),
                                   _rows_to(self.delay, m) + _rows_to(other.delay, m))

    def _reciprocal(self) -> RationalArray:
        if np.any(np.all(self.num == 0, axis=1)):
            raise _NotRational("division by a zero function")
        return RationalArray._make(self.den, self.num, -self.delay)

    def __add__(self, other: Any) -> RationalArray:
        return self._add(RationalArray._coerce(other))

    def __radd__(self, other: Any) -> RationalArray:
        return RationalArray._coerce(other)._add(self)

    def __sub__(self, other: Any) -> RationalArray:
        return self._add(-RationalArray._coerce(other))

    def __rsub__(self, other: Any) -> RationalArray:
        return RationalArray._coerce(other)._add(-self)

    def __mul__(self, other: Any) -> RationalArray:
        return self._mul(RationalArray._coerce(other))

    def __rmul__(self, other: Any) -> RationalArray:
        return RationalArray._coerce(other)._mul(self)

    def __truediv__(self, other: Any) -> RationalArray:
        return self._mul(RationalArray._coerce(other)._reciprocal())

    def __rtruediv__(self, other: Any) -> RationalArray:
        return RationalArray._coerce(other)._mul(self._reciprocal())

    def __neg__(self) -> RationalArray:
        return RationalArray._make(-self.num, self.den, self.delay)

    def __pos__(self) -> RationalArray:
        return self

    def __pow__(self, exponent: Any) -> RationalArray:
        n = _integer_exponent(exponent)
        base = self
        if n < 0:
            base, n = self._reciprocal(), -n
        if n * max(base.num.shape[1] - 1, base.den.shape[1] - 1) > _MAX_DEGREE:
            raise _NotRational("degree too high")
        result = RationalArray._coerce(np.ones(len(base)))
        while n:  # binary exponentiation
            if n & 1:
                result = result._mul(base)
            n >>= 1
            if n:
                base = base._mul(base)
        return result

    def __rpow__(self, base: Any) -> RationalArray:
        return RationalArray._coerce(base) ** self

    def exp(self) -> RationalArray:
        """``exp`` of a constant (a numeric factor) or of ``c0 - tau*s``, ``tau >= 0``.

        Returns
        -------
        RationalArray
            ``exp(c0)`` with delay ``tau``.

        Raises
        ------
        TypeError
            (internal subclass) if the argument is non-linear in ``s``, has a
            positive ``s`` coefficient or carries a delay itself.

        Examples
        --------
        >>> s = RationalArray.variable()
        >>> float((-0.25 * s).exp().delay[0])
        0.25
        """
        if np.any(self.delay != 0):
            raise _NotRational("exp of a delayed function")
        num, den = self.num, self.den
        if den.shape[1] > 1 and np.any(den[:, :-1] != 0):
            raise _NotRational("exp of a non-polynomial argument")
        d0 = den[:, -1]
        if np.any(d0 == 0):
            raise _NotRational("division by zero")
        if num.shape[1] > 2 and np.any(num[:, :-2] != 0):
            raise _NotRational("exp of an argument non-linear in s")
        c1 = num[:, -2] / d0 if num.shape[1] >= 2 else np.zeros_like(d0)
        c0 = num[:, -1] / d0
        if np.any(c1 > 0):
            raise _NotRational("exp with a positive s coefficient (prediction)")
        with np.errstate(over="ignore"):
            factor = np.exp(c0)
        m = len(factor)
        return RationalArray._make(factor[:, None], np.ones((m, 1)), -c1 + 0.0)

    # -- numpy dispatch ------------------------------------------------------------------
    def __array_ufunc__(self, ufunc: np.ufunc, method: str, *inputs: Any, **kwargs: Any):
        if method != "__call__" or kwargs:
            return NotImplemented
        op = _UFUNC_OPS.get(ufunc)
        if op is None:
            return NotImplemented
        return op(*inputs)


def _integer_exponent(exponent: Any) -> int:
    if isinstance(exponent, RationalArray):
        if (exponent.num.shape[1] != 1 or exponent.den.shape[1] != 1
                or np.any(exponent.delay != 0)):
            raise _NotRational("power with an exponent depending on s")
        values = exponent.num[:, 0] / exponent.den[:, 0]
    else:
        values = np.asarray(exponent)
        if values.dtype.kind == "c":
            if np.any(values.imag != 0):
                raise _NotRational("complex exponent")
            values = values.real
        if values.dtype.kind not in "iuf":
            raise _NotRational("non-numeric exponent")
        values = values.astype(float).ravel()
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise _NotRational("invalid exponent")
    n = values[0]
    if np.any(values != n) or n != np.round(n) or abs(n) > _MAX_POWER:
        raise _NotRational("non-integer (or varying, or huge) power")
    return int(n)


_UFUNC_OPS: dict[np.ufunc, Callable[..., RationalArray]] = {
    np.add: lambda a, b: RationalArray._coerce(a)._add(RationalArray._coerce(b)),
    np.subtract: lambda a, b: RationalArray._coerce(a)._add(-RationalArray._coerce(b)),
    np.multiply: lambda a, b: RationalArray._coerce(a)._mul(RationalArray._coerce(b)),
    np.true_divide: lambda a, b: RationalArray._coerce(a)._mul(
        RationalArray._coerce(b)._reciprocal()),
    np.power: lambda a, b: RationalArray.__pow__(RationalArray._coerce(a), b),
    np.negative: lambda a: -RationalArray._coerce(a),
    np.positive: lambda a: RationalArray._coerce(a),
    np.exp: lambda a: RationalArray._coerce(a).exp(),
    np.square: lambda a: RationalArray._coerce(a)._mul(RationalArray._coerce(a)),
    np.reciprocal: lambda a: RationalArray._coerce(a)._reciprocal(),
}


def _rational_exp(x: Any) -> Any:
    if isinstance(x, RationalArray):
        return x.exp()
    return np.exp(x)


# --------------------------------------------------------------------------------------
# Value objects
# --------------------------------------------------------------------------------------


def _as_index_array(indices: ArrayLike, n: int, what: str) -> np.ndarray:
    idx = np.asarray(indices)
    if idx.dtype == bool:
        if idx.shape != (n,):
            raise InputError(f"{what}: a boolean mask must have shape ({n},), got {idx.shape}")
        return np.flatnonzero(idx)
    if idx.ndim == 0:
        idx = idx[None]
    if idx.ndim != 1 or (idx.size and idx.dtype.kind not in "iu"):
        raise InputError(f"{what}: indices must be a 1-D sequence of integers or a boolean mask")
    idx = idx.astype(int)
    if idx.size and (idx.min() < -n or idx.max() >= n):
        raise InputError(f"{what}: index out of range for {n} samples")
    if idx.size == 0:
        raise InputError(f"{what}: no index selected")
    return np.where(idx < 0, idx + n, idx)


def _as_omega(omega: ArrayLike) -> np.ndarray:
    w = np.asarray(omega)
    if w.dtype.kind not in "iuf":
        raise InputError("omega must be real frequencies in rad/s")
    w = np.atleast_1d(w.astype(float))
    if w.ndim != 1 or w.size == 0:
        raise InputError(f"omega must be a non-empty 1-D array (rad/s), got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise InputError("omega must be finite")
    return w


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)  # own copy
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RationalModels:
    """Rational models (times a pure delay) of ``n`` sampled plants.

    Sample ``i`` is ``polyval(num[i], s) / polyval(den[i], s) * exp(-delay[i] * s)``.
    Coefficients are highest power first (python-control order), each row normalized
    so that the leading nonzero denominator coefficient is 1. Rows are zero-padded on
    the left to a common width: a leading coefficient that vanishes for some samples
    (a parameter equal to 0 multiplying ``s**n``) leaves leading zeros, which
    :meth:`tf` strips.

    Parameters
    ----------
    num : ndarray, shape (n, dn + 1)
    den : ndarray, shape (n, dd + 1)
    delay : ndarray, shape (n,)
        Pure delays in seconds (>= 0).

    Examples
    --------
    >>> import numpy as np
    >>> m = RationalModels(np.array([[2.0]]), np.array([[1.0, 1.0]]), np.array([0.1]))
    >>> len(m), m.tf(0).den[0][0].tolist()
    (1, [1.0, 1.0])
    """

    num: np.ndarray
    den: np.ndarray
    delay: np.ndarray

    def __post_init__(self) -> None:
        num = np.asarray(self.num)
        den = np.asarray(self.den)
        delay = np.atleast_1d(np.asarray(self.delay))
        for label, arr in (("num", num), ("den", den), ("delay", delay)):
            if arr.dtype.kind not in "iuf":
                raise InputError(f"RationalModels: {label} must be real numbers")
            if not np.all(np.isfinite(arr)):
                raise InputError(f"RationalModels: {label} must be finite")
        if num.ndim != 2 or den.ndim != 2 or num.shape[1] == 0 or den.shape[1] == 0:
            raise InputError("RationalModels: num and den must have shape (n, degree + 1)")
        n = num.shape[0]
        if den.shape[0] != n or delay.shape != (n,):
            raise InputError(f"RationalModels: num has {n} rows but den has "
                             f"{den.shape[0]} and delay has shape {delay.shape}")
        if np.any(np.all(den == 0, axis=1)):
            bad = int(np.flatnonzero(np.all(den == 0, axis=1))[0])
            raise InputError(f"RationalModels: denominator of sample {bad} is zero")
        if np.any(delay < 0):
            raise InputError("RationalModels: delays must be >= 0")
        object.__setattr__(self, "num", _readonly(num.astype(float)))
        object.__setattr__(self, "den", _readonly(den.astype(float)))
        object.__setattr__(self, "delay", _readonly(delay.astype(float)))

    def __len__(self) -> int:
        return self.num.shape[0]

    def tf(self, i: int):
        """Transfer function of sample ``i`` (leading zeros stripped, delay excluded).

        Parameters
        ----------
        i : int
            Sample index (negative counts from the end).

        Returns
        -------
        control.TransferFunction
            The delay-free part; the delay is ``self.delay[i]`` seconds.

        Examples
        --------
        >>> import numpy as np
        >>> m = RationalModels(np.array([[0.0, 3.0]]), np.array([[0.0, 1.0, 2.0]]),
        ...                    np.zeros(1))
        >>> g = m.tf(0)
        >>> g.num[0][0].tolist(), g.den[0][0].tolist()
        ([3.0], [1.0, 2.0])
        """
        import control

        n = len(self)
        if not isinstance(i, (numbers.Integral, np.integer)) or isinstance(i, bool):
            raise InputError(f"RationalModels.tf: sample index must be an int, got {i!r}")
        if not -n <= i < n:
            raise InputError(f"RationalModels.tf: sample index {i} out of range for {n} samples")
        num = np.trim_zeros(self.num[i], "f")
        den = np.trim_zeros(self.den[i], "f")
        if num.size == 0:
            num = np.zeros(1)
        return control.TransferFunction(num, den)

    def freqresp(self, omega: ArrayLike, *, check_finite: bool = True) -> np.ndarray:
        """Frequency response ``P_i(j*omega)`` of every sample, delay included.

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s, shape ``(n_omega,)``.
        check_finite : bool, default True
            Raise :class:`~qftopt.exceptions.InputError` if a value is not finite (a
            pole on the imaginary axis at one of the frequencies).

        Returns
        -------
        ndarray of complex, shape (n_omega, n)

        Examples
        --------
        >>> import numpy as np
        >>> m = RationalModels(np.array([[1.0]]), np.array([[1.0, 1.0]]), np.zeros(1))
        >>> np.round(m.freqresp([1.0]), 6).tolist()
        [[(0.5-0.5j)]]
        """
        w = _as_omega(omega)
        s = 1j * w[:, None]
        with np.errstate(all="ignore"):
            resp = _polyval_rows(self.num, s) / _polyval_rows(self.den, s)
            if np.any(self.delay):
                resp = resp * np.exp(-s * self.delay)
        if check_finite and not np.all(np.isfinite(resp)):
            k, i = np.argwhere(~np.isfinite(resp))[0]
            raise InputError(f"RationalModels.freqresp: sample {i} has a pole on the "
                             f"imaginary axis at omega={w[k]:g} rad/s (non-finite response)")
        return resp

    def subset(self, indices: ArrayLike) -> RationalModels:
        """The models of the selected samples.

        Parameters
        ----------
        indices : array_like of int or bool mask

        Returns
        -------
        RationalModels

        Examples
        --------
        >>> import numpy as np
        >>> m = RationalModels(np.array([[1.0], [2.0]]), np.ones((2, 1)), np.zeros(2))
        >>> m.subset([1]).num.tolist()
        [[2.0]]
        """
        idx = _as_index_array(indices, len(self), "RationalModels.subset")
        return RationalModels(self.num[idx], self.den[idx], self.delay[idx])


@dataclass(frozen=True, eq=False)
class PlantSamples:
    """A finite set of parameter points drawn from an :class:`UncertainPlant` box.

    Parameters
    ----------
    names : tuple of str
        All parameter names (fixed ones included), in the plant's box order.
    values : ndarray, shape (n_samples, n_params)
        One row per sample.
    nominal_index : int or None
        Row holding the nominal point (None if it is not among the samples).
    models : RationalModels, SampledModels or None
        Rational model of every sample, or None when the plant is not rational; the pulse
        transfer functions in z (:class:`qftopt.zoh.SampledModels`) for samples of a
        :class:`qftopt.sampled.SampledPlant`.
    method : str
        How the samples were drawn (``"grid"``, ``"edges"``, ``"random"``, ``"list"``).

    Examples
    --------
    >>> plant = UncertainPlant.from_expression("k/(s+a)", {"k": (1, 2), "a": 3.0})
    >>> samples = plant.sample("grid", points=3)
    >>> len(samples), samples.nominal_index, samples.param_arrays()["k"].tolist()
    (3, 1, [1.0, 1.5, 2.0])
    """

    names: tuple[str, ...]
    values: np.ndarray
    nominal_index: int | None
    models: RationalModels | None = None
    method: str = "list"

    def __post_init__(self) -> None:
        names = tuple(self.names)
        values = np.asarray(self.values)
        if values.dtype.kind not in "iuf":
            raise InputError("PlantSamples: values must be real numbers")
        values = values.astype(float)
        if values.ndim != 2 or values.shape[1] != len(names) or values.shape[0] == 0:
            raise InputError(f"PlantSamples: values must have shape (n_samples >= 1, "
                             f"{len(names)}), got {values.shape}")
        if not np.all(np.isfinite(values)):
            raise InputError("PlantSamples: values must be finite")
        n = values.shape[0]
        idx = self.nominal_index
        if idx is not None:
            if not isinstance(idx, (numbers.Integral, np.integer)) or isinstance(idx, bool) \
                    or not 0 <= idx < n:
                raise InputError(f"PlantSamples: nominal_index {idx!r} is not a sample index "
                                 f"in [0, {n})")
            idx = int(idx)
        if self.models is not None:
            from qftopt.zoh import SampledModels  # zoh imports this module

            if not isinstance(self.models, (RationalModels, SampledModels)) or len(self.models) != n:
                raise InputError(f"PlantSamples: models must be RationalModels (or SampledModels) "
                                 f"of {n} samples")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "values", _readonly(values))
        object.__setattr__(self, "nominal_index", idx)

    def __len__(self) -> int:
        return self.values.shape[0]

    def as_dicts(self) -> list[dict[str, float]]:
        """The samples as a list of ``{name: value}`` dicts.

        Returns
        -------
        list of dict

        Examples
        --------
        >>> import numpy as np
        >>> PlantSamples(("k",), np.array([[1.0], [2.0]]), 0).as_dicts()
        [{'k': 1.0}, {'k': 2.0}]
        """
        return [dict(zip(self.names, map(float, row))) for row in self.values]

    def param_arrays(self) -> dict[str, np.ndarray]:
        """One ``(n_samples,)`` array per parameter (copies).

        Returns
        -------
        dict of str to ndarray

        Examples
        --------
        >>> import numpy as np
        >>> PlantSamples(("k", "a"), np.array([[1.0, 5.0]]), 0).param_arrays()["a"].tolist()
        [5.0]
        """
        return {name: self.values[:, j].copy() for j, name in enumerate(self.names)}

    def subset(self, indices: ArrayLike) -> PlantSamples:
        """The selected samples; the nominal must be kept if these samples have one.

        Parameters
        ----------
        indices : array_like of int or bool mask

        Returns
        -------
        PlantSamples
            With ``nominal_index`` recomputed (first occurrence of the nominal row).

        Raises
        ------
        InputError
            If the nominal sample would be dropped.

        Examples
        --------
        >>> import numpy as np
        >>> ps = PlantSamples(("k",), np.array([[1.0], [2.0], [3.0]]), 1)
        >>> ps.subset([2, 1]).nominal_index
        1
        """
        idx = _as_index_array(indices, len(self), "PlantSamples.subset")
        nominal = None
        if self.nominal_index is not None:
            hits = np.flatnonzero(idx == self.nominal_index)
            if hits.size == 0:
                raise InputError(f"PlantSamples.subset: the nominal sample (index "
                                 f"{self.nominal_index}) must be kept")
            nominal = int(hits[0])
        models = self.models.subset(idx) if self.models is not None else None
        return PlantSamples(self.names, self.values[idx], nominal, models, self.method)


# --------------------------------------------------------------------------------------
# Safe expressions
# --------------------------------------------------------------------------------------

_BINOPS: dict[type, str] = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/",
                            ast.Pow: "**"}
_BAD_BINOPS: dict[type, str] = {ast.FloorDiv: "//", ast.Mod: "%", ast.MatMult: "@",
                                ast.BitXor: "^", ast.BitAnd: "&", ast.BitOr: "|",
                                ast.LShift: "<<", ast.RShift: ">>"}
_UNARYOPS: dict[type, str] = {ast.UAdd: "+", ast.USub: "-"}
_BAD_UNARYOPS: dict[type, str] = {ast.Not: "not", ast.Invert: "~"}
_COMPARE: dict[type, str] = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=",
                             ast.Gt: ">", ast.GtE: ">=", ast.Is: "is", ast.IsNot: "is not",
                             ast.In: "in", ast.NotIn: "not in"}
_CONSTRUCTS: dict[type, str] = {
    ast.Subscript: "subscript", ast.List: "list display", ast.Tuple: "tuple",
    ast.Set: "set display", ast.Dict: "dict display", ast.ListComp: "list comprehension",
    ast.SetComp: "set comprehension", ast.DictComp: "dict comprehension",
    ast.GeneratorExp: "generator expression", ast.Starred: "starred expression",
    ast.NamedExpr: "assignment expression ':='", ast.JoinedStr: "f-string",
    ast.Await: "await", ast.Yield: "yield", ast.YieldFrom: "yield from",
    ast.Slice: "slice",
}
_BIN_FUNCS: dict[str, Callable[[Any, Any], Any]] = {
    "+": operator.add, "-": operator.sub, "*": operator.mul, "/": operator.truediv,
    "**": operator.pow,
}


@dataclass(frozen=True)
class _Program:
    """A validated expression compiled to a postfix program (a stack machine)."""

    text: str
    code: tuple[tuple[str, Any], ...]
    names: frozenset[str]

    def run(self, s: Any, params: Mapping[str, Any], exp: Callable[[Any], Any] = np.exp):
        stack: list[Any] = []
        for op, arg in self.code:
            if op == "const":
                stack.append(arg)
            elif op == "s":
                stack.append(s)
            elif op == "param":
                try:
                    stack.append(params[arg])
                except KeyError:
                    raise InputError(f"plant expression: no value given for parameter "
                                     f"{arg!r}") from None
            elif op == "exp":
                stack[-1] = exp(stack[-1])
            elif op == "neg":
                stack[-1] = -stack[-1]
            elif op == "pos":
                stack[-1] = +stack[-1]
            else:
                b = stack.pop()
                stack[-1] = _BIN_FUNCS[op](stack[-1], b)
        return stack[0]


class _ExpressionFunction:
    """``func(s, **params)`` evaluating a compiled expression with numpy."""

    def __init__(self, program: _Program):
        self.program = program

    def __call__(self, s: Any, **params: Any) -> Any:
        return self.program.run(s, params, np.exp)

    def __repr__(self) -> str:
        return f"<plant expression {self.program.text!r}>"


def _compile_expression(expression: Any, names: Collection[str], *,
                        delay_name: str | None = None, variable: str = "s") -> _Program:
    """Parse and validate ``expression`` against the whitelist; compile to postfix.

    ``variable`` is the name of the transform variable (``"s"``; ``"z"`` for a plant given in z,
    :class:`qftopt.sampled.SampledPlant`): it compiles to the ``"s"`` op of the program."""
    if not isinstance(expression, str):
        raise ExpressionError(f"plant expression must be a string, got "
                              f"{type(expression).__name__}")
    if len(expression) > _MAX_EXPRESSION_LENGTH:
        raise ExpressionError(f"plant expression is too long ({len(expression)} characters, "
                              f"at most {_MAX_EXPRESSION_LENGTH})")
    text = expression.translate({ord("\n"): " ", ord("\r"): " ", ord("\t"): " "})
    stripped = text.strip()
    lead = len(text) - len(text.lstrip())
    if not stripped:
        raise ExpressionError("plant expression is empty")
    encoded = stripped.encode("utf-8")
    declared = ", ".join(sorted(set(names) - {delay_name})) or "none"

    def column(node: ast.AST | int) -> int:
        offset = node if isinstance(node, int) else node.col_offset
        return lead + len(encoded[:offset].decode("utf-8", "replace")) + 1

    def segment(node: ast.AST) -> str:
        seg = ast.get_source_segment(stripped, node) or type(node).__name__
        return seg if len(seg) <= 40 else seg[:37] + "..."

    def fail(what: str, token: str, where: ast.AST | int) -> ExpressionError:
        return ExpressionError(f"plant expression: {what} (column {column(where)})", token=token)

    try:
        tree = ast.parse(stripped, mode="eval")
    except SyntaxError as exc:
        offset = exc.offset or 1
        near = stripped[offset - 1:offset] if 0 < offset <= len(stripped) else ""
        token = near or (stripped[-1:] if stripped else "")
        msg = (exc.msg or "invalid syntax").split(" (")[0]
        raise ExpressionError(f"plant expression: syntax error: {msg} "
                              f"(column {lead + offset}{', near ' + repr(near) if near else ''})",
                              token=token) from None
    except (RecursionError, MemoryError):
        raise ExpressionError("plant expression is too deeply nested") from None
    except ValueError as exc:  # e.g. null bytes
        raise ExpressionError(f"plant expression: {exc}") from None

    def between(symbol: str, left: ast.AST, right: ast.AST, default: ast.AST) -> int:
        """Byte offset of ``symbol`` between two nodes (an operator), if findable."""
        start, stop = left.end_col_offset, right.col_offset
        if start is not None and stop is not None:
            pos = encoded.find(symbol.encode(), start, stop)
            if pos >= 0:
                return pos
        return default.col_offset

    code: list[tuple[str, Any]] = []
    depends_on_s: list[bool] = []
    todo: list[tuple[ast.AST, bool]] = [(tree.body, False)]
    while todo:
        node, leaving = todo.pop()
        if leaving:
            if isinstance(node, ast.BinOp):
                symbol = _BINOPS[type(node.op)]
                right_s = depends_on_s.pop()
                left_s = depends_on_s.pop()
                if symbol == "**" and right_s:
                    raise fail(f"exponent {segment(node.right)!r} of '**' must not depend "
                               f"on {variable}", segment(node.right), node.right)
                code.append((symbol, None))
                depends_on_s.append(left_s or right_s)
            elif isinstance(node, ast.UnaryOp):
                code.append(("neg" if isinstance(node.op, ast.USub) else "pos", None))
            else:  # exp call
                code.append(("exp", None))
            continue

        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or value is None or value is Ellipsis:
                raise fail(f"constant {value!r} is not allowed", repr(value), node)
            if isinstance(value, complex):
                raise fail(f"complex literal {segment(node)!r} is not allowed", segment(node),
                           node)
            if isinstance(value, (str, bytes)):
                kind = "string" if isinstance(value, str) else "bytes"
                raise fail(f"{kind} literal {segment(node)} is not allowed", segment(node), node)
            if not isinstance(value, (int, float)):
                raise fail(f"literal {segment(node)!r} is not allowed", segment(node), node)
            try:
                number = np.float64(float(value))
            except OverflowError:
                number = np.float64(np.inf)
            if not np.isfinite(number):
                raise fail(f"numeric literal {segment(node)!r} is not finite", segment(node),
                           node)
            code.append(("const", number))
            depends_on_s.append(False)
        elif isinstance(node, ast.Name):
            ident = node.id
            if ident == variable:
                code.append(("s", None))
                depends_on_s.append(True)
            elif delay_name is not None and ident == delay_name:
                raise fail(f"parameter {ident!r} is the delay (delay={ident!r}); it multiplies "
                           f"the plant as exp(-{ident}*s) and must not appear in the expression",
                           ident, node)
            elif ident in names:
                code.append(("param", ident))
                depends_on_s.append(False)
            elif ident == "exp":
                raise fail("'exp' must be called with one argument, as exp(...)", ident, node)
            else:
                raise fail(f"name {ident!r} is not {variable}, a parameter or exp; declared "
                           f"parameters: {declared}", ident, node)
        elif isinstance(node, ast.BinOp):
            op_type = type(node.op)
            if op_type not in _BINOPS:
                symbol = _BAD_BINOPS.get(op_type, op_type.__name__)
                hint = " (use ** for powers)" if symbol == "^" else ""
                raise fail(f"operator {symbol!r} is not allowed, only + - * / **{hint}",
                           symbol, between(symbol, node.left, node.right, node))
            todo.append((node, True))
            todo.append((node.right, False))
            todo.append((node.left, False))
        elif isinstance(node, ast.UnaryOp):
            op_type = type(node.op)
            if op_type not in _UNARYOPS:
                symbol = _BAD_UNARYOPS.get(op_type, op_type.__name__)
                raise fail(f"unary operator {symbol!r} is not allowed, only + and -", symbol,
                           node)
            todo.append((node, True))
            todo.append((node.operand, False))
        elif isinstance(node, ast.Call):
            func = node.func
            if not (isinstance(func, ast.Name) and func.id == "exp"):
                fname = func.id if isinstance(func, ast.Name) else segment(func)
                raise fail(f"call of {fname!r} is not allowed, only exp(...)", fname, node)
            if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
                n_args = len(node.args) + len(node.keywords)
                what = "keyword arguments" if node.keywords else f"{n_args} arguments"
                if len(node.args) == 1 and isinstance(node.args[0], ast.Starred):
                    what = "a starred argument"
                raise fail(f"exp() takes exactly one positional argument, got {what}", "exp",
                           node)
            # exp(...) keeps the s-dependence flag of its argument (pushed by the child)
            todo.append((node, True))
            todo.append((node.args[0], False))
        elif isinstance(node, ast.Attribute):
            # point at the attribute name, after the dot
            attr_col = max(node.end_col_offset - len(node.attr.encode("utf-8")), node.col_offset)
            raise fail(f"attribute access '.{node.attr}' is not allowed", node.attr, attr_col)
        elif isinstance(node, ast.Lambda):
            raise fail("'lambda' is not allowed", "lambda", node)
        elif isinstance(node, ast.IfExp):
            raise fail("conditional expression 'if ... else' is not allowed", "if",
                       between("if", node.body, node.test, node))
        elif isinstance(node, ast.Compare):
            symbol = _COMPARE.get(type(node.ops[0]), "comparison")
            raise fail(f"comparison {symbol!r} is not allowed", symbol,
                       between(symbol.split()[0], node.left, node.comparators[0], node))
        elif isinstance(node, ast.BoolOp):
            symbol = "and" if isinstance(node.op, ast.And) else "or"
            raise fail(f"boolean operator {symbol!r} is not allowed", symbol,
                       between(symbol, node.values[0], node.values[1], node))
        else:
            kind = _CONSTRUCTS.get(type(node), type(node).__name__)
            raise fail(f"{kind} {segment(node)!r} is not allowed", segment(node), node)

    used = frozenset(arg for op, arg in code if op == "param")
    return _Program(text=expression, code=tuple(code), names=used)


# --------------------------------------------------------------------------------------
# Parameter box helpers
# --------------------------------------------------------------------------------------


def _parse_interval(spec: Any, what: str) -> tuple[float, float]:
    if _is_real_number(spec) or (isinstance(spec, np.ndarray) and spec.ndim == 0
                                 and spec.dtype.kind in "iuf"):
        lo = hi = float(spec)
    else:
        if isinstance(spec, (str, bytes)) or not isinstance(spec, (Sequence, np.ndarray)):
            raise InputError(f"{what}: expected an interval (lo, hi) or a number, got {spec!r}")
        items = list(spec)
        if len(items) != 2 or not all(_is_real_number(v) for v in items):
            raise InputError(f"{what}: expected an interval (lo, hi) of two numbers, "
                             f"got {spec!r}")
        lo, hi = float(items[0]), float(items[1])
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise InputError(f"{what}: bounds must be finite, got ({lo}, {hi})")
    if lo > hi:
        raise InputError(f"{what}: lower bound {lo:g} is greater than upper bound {hi:g}")
    return lo, hi


def _parse_parameters(parameters: Any, *, reserved: Collection[str] = ("s",),
                      error: type[InputError] = InputError) -> dict[str, tuple[float, float]]:
    if parameters is None:
        parameters = {}
    if not isinstance(parameters, Mapping):
        raise InputError(f"parameters must be a mapping name -> (lo, hi) or value, got "
                         f"{type(parameters).__name__}")
    box: dict[str, tuple[float, float]] = {}
    for name, spec in parameters.items():
        if (not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name)
                or unicodedata.normalize("NFKC", name) != name):
            raise InputError(f"parameter name {name!r} is not a valid identifier")
        if name in reserved:
            raise error(f"parameter name {name!r} is reserved (it would shadow "
                        f"{'the Laplace variable s' if name == 's' else 'the function exp'})",
                        **({"token": name} if error is ExpressionError else {}))
        box[name] = _parse_interval(spec, f"parameter {name!r}")
    return box


def _positive_int(value: Any, option: str, default: int, minimum: int = 1) -> int:
    if value is None:
        return default
    if (not isinstance(value, (numbers.Integral, np.integer))
            or isinstance(value, (bool, np.bool_))):
        raise InputError(f"{option} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise InputError(f"{option} must be an integer >= {minimum}, got {value}")
    return int(value)


class _PolynomialRatio:
    """``polyval(num, s) / polyval(den, s)`` by Horner's rule (numeric or symbolic s)."""

    def __init__(self, num: np.ndarray, den: np.ndarray):
        self.num = num
        self.den = den

    @staticmethod
    def _horner(c: np.ndarray, s: Any) -> Any:
        acc: Any = np.float64(c[0])
        for coef in c[1:]:
            acc = acc * s + np.float64(coef)
        return acc

    def __call__(self, s: Any) -> Any:
        return self._horner(self.num, s) / self._horner(self.den, s)

    def __repr__(self) -> str:
        return f"<transfer function num={self.num.tolist()} den={self.den.tolist()}>"


# --------------------------------------------------------------------------------------
# UncertainPlant
# --------------------------------------------------------------------------------------


class UncertainPlant:
    """A SISO plant family over a box of real parameters, with a nominal point.

    The plant value is ``func(s, **p) * exp(-tau*s)``.

    Parameters
    ----------
    func : callable
        ``func(s, **params)``; must broadcast over numpy arrays (``s`` complex, each
        parameter a float array), e.g. ``s`` of shape ``(n_omega, 1)`` with parameter
        arrays of shape ``(n_samples,)`` gives ``(n_omega, n_samples)``. It receives
        every parameter except the delay parameter.
    parameters : mapping
        ``name -> (lo, hi)`` interval, or ``name -> value`` for a fixed parameter.
        Names must be identifiers (and not ``s``).
    nominal : mapping, optional
        ``name -> value`` inside the box; missing names take the interval midpoint.
    delay : None, float, (lo, hi) or str, optional
        None: no delay. A float ``tau >= 0``: a fixed delay of ``tau`` seconds. An
        interval: an uncertain delay, added to the box as the parameter ``"delay"``
        (nominal from ``nominal["delay"]``, else the midpoint). A str: the name of an
        existing parameter (bounds >= 0) that is the delay; it is not passed to
        ``func``.
    name : str, optional
        A label for reports.

    Raises
    ------
    InputError
        Naming the offending parameter, or if ``func`` fails on array input or does
        not broadcast (checked once at construction, with ``s`` of shape ``(2, 1)`` and
        parameter arrays of shape ``(3,)``).

    Notes
    -----
    At construction the plant is probed with the symbolic :class:`RationalArray`
    variable to find out whether it is rational times a delay (:attr:`is_rational`);
    if so, :meth:`sample` attaches the rational model of every sample. This never
    fails for the user: a plant that is not rational is still evaluated numerically.

    Examples
    --------
    >>> import numpy as np
    >>> plant = UncertainPlant(lambda s, k, a: k * a / (s * (s + a)),
    ...                        {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    >>> plant.parameter_names, plant.is_rational
    (('k', 'a'), True)
    >>> complex(np.round(plant.evaluate(1j), 6))
    (-0.5-0.5j)
    """

    def __init__(self, func: Callable[..., Any], parameters: Mapping[str, Any],
                 nominal: Mapping[str, float] | None = None, *,
                 delay: float | tuple[float, float] | str | None = None,
                 name: str | None = None):
        self._setup(func, parameters, nominal, delay, name, program=None)

    # -- construction ---------------------------------------------------------------------
    def _setup(self, func: Callable[..., Any], parameters: Mapping[str, Any],
               nominal: Mapping[str, float] | None, delay: Any, name: str | None,
               program: _Program | None) -> None:
        if not callable(func):
            raise InputError(f"func must be callable as func(s, **params), got "
                             f"{type(func).__name__}")
        if name is not None and not isinstance(name, str):
            raise InputError(f"name must be a str, got {type(name).__name__}")
        box = _parse_parameters(parameters)
        fixed_delay = 0.0
        delay_parameter: str | None = None
        if delay is None:
            pass
        elif isinstance(delay, str):
            if delay not in box:
                raise InputError(f"delay={delay!r} is not a parameter (parameters: "
                                 f"{', '.join(box) or 'none'})")
            if box[delay][0] < 0:
                raise InputError(f"delay parameter {delay!r} must be >= 0, its interval is "
                                 f"[{box[delay][0]:g}, {box[delay][1]:g}]")
            delay_parameter = delay
        elif _is_real_number(delay):
            fixed_delay = float(delay)
            if not np.isfinite(fixed_delay) or fixed_delay < 0:
                raise InputError(f"delay must be a finite number >= 0 (seconds), got {delay!r}")
        else:
            lo, hi = _parse_interval(delay, "delay")
            if lo < 0:
                raise InputError(f"delay: the interval [{lo:g}, {hi:g}] must be >= 0 (seconds)")
            if "delay" in box:
                raise InputError("delay: an uncertain delay interval adds a parameter named "
                                 "'delay', but one already exists; pass delay='delay' to use it")
            box["delay"] = (lo, hi)
            delay_parameter = "delay"

        if nominal is None:
            nominal = {}
        if not isinstance(nominal, Mapping):
            raise InputError(f"nominal must be a mapping name -> value, got "
                             f"{type(nominal).__name__}")
        nom: dict[str, float] = {}
        for key, value in nominal.items():
            if key not in box:
                raise InputError(f"nominal: {key!r} is not a parameter (parameters: "
                                 f"{', '.join(box) or 'none'})")
            if not _is_real_number(value) or not np.isfinite(float(value)):
                raise InputError(f"nominal value of parameter {key!r} must be a finite "
                                 f"number, got {value!r}")
            lo, hi = box[key]
            if not lo <= float(value) <= hi:
                raise InputError(f"nominal value of parameter {key!r} = {float(value):g} is "
                                 f"outside its interval [{lo:g}, {hi:g}]")
        for key, (lo, hi) in box.items():
            nom[key] = float(nominal[key]) if key in nominal else (lo if lo == hi else
                                                                   0.5 * (lo + hi))

        self._func = func
        self._program = program
        self._box = box
        self._names = tuple(box)
        self._nominal = nom
        self._fixed_delay = fixed_delay
        self._delay_parameter = delay_parameter
        self._name = name
        self._lo = np.array([box[k][0] for k in self._names], dtype=float)
        self._hi = np.array([box[k][1] for k in self._names], dtype=float)
        self._nominal_vec = np.array([nom[k] for k in self._names], dtype=float)

        # Probe: nominal, all-lower and all-upper corners. Checks broadcasting once.
        probe = {k: np.array([nom[k], box[k][0], box[k][1]]) for k in self._names}
        self._raw_evaluate(1j * np.array([[0.5], [2.0]]), probe, shape=(2, 3))
        # Rationality is structural, but a probe point may be singular (e.g. a division
        # by k - a with k = a at a corner): the plant is rational if any probe point is.
        self._is_rational = self._build_models(probe) is not None or any(
            self._build_models({k: v[j:j + 1] for k, v in probe.items()}) is not None
            for j in range(3))

    @classmethod
    def from_expression(cls, expression: str, parameters: Mapping[str, Any],
                        nominal: Mapping[str, float] | None = None, *,
                        delay: float | tuple[float, float] | str | None = None,
                        name: str | None = None) -> UncertainPlant:
        """A plant from a safe arithmetic expression in ``s`` and the parameters.

        The expression is parsed with :mod:`ast` and checked against a whitelist
        (never evaluated as Python code): numeric literals (int/float; no complex),
        the name ``s``, parameter names, binary ``+ - * / **`` (the exponent must not
        depend on ``s``), unary ``+ -``, parentheses and ``exp(x)`` with exactly one
        positional argument. Newlines and tabs count as spaces.

        Parameters
        ----------
        expression : str
            E.g. ``"k*a/(s*(s+a))"`` or ``"exp(-tau*s)/(s+1)"``.
        parameters, nominal, delay, name
            As in :class:`UncertainPlant`. A parameter named ``s`` or ``exp`` is an
            error. With ``delay="name"`` that parameter must not appear in the
            expression (it multiplies it as ``exp(-name*s)``).

        Returns
        -------
        UncertainPlant

        Raises
        ------
        ExpressionError
            On a syntax error or a construct outside the whitelist; the message names
            the offending token and its (1-based) column, and ``.token`` holds it.

        Examples
        --------
        >>> plant = UncertainPlant.from_expression(
        ...     "k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
        >>> plant.nominal
        {'k': 1.0, 'a': 1.0}
        >>> try:
        ...     UncertainPlant.from_expression("os.system('ls')", {})
        ... except ExpressionError as err:
        ...     print(err.token)
        os.system
        """
        box = _parse_parameters(parameters, reserved=("s", "exp"), error=ExpressionError)
        delay_name = delay if isinstance(delay, str) else None
        program = _compile_expression(expression, box, delay_name=delay_name)
        plant = cls.__new__(cls)
        plant._setup(_ExpressionFunction(program), parameters, nominal, delay, name,
                     program=program)
        plant._check_proper(f"plant {expression!r}")
        return plant

    @classmethod
    def from_matrix(cls, matrix: Sequence[Sequence[str]], parameters: Mapping[str, Any],
                    nominal: Mapping[str, float] | None = None, *,
                    delay: float | tuple[float, float] | str | None = None, name: str | None = None) -> Any:
        """An ``n x n`` uncertain plant matrix: an alias of
        :meth:`qftopt.mimo.MatrixPlant.from_expressions` (it returns a MatrixPlant).

        Examples
        --------
        >>> P = UncertainPlant.from_matrix([["k/(s+1)", "0"], ["1/(s+2)", "1/(s+3)"]], {"k": (1, 2)})
        >>> type(P).__name__, P.n
        ('MatrixPlant', 2)
        """
        from .mimo.plant import MatrixPlant

        return MatrixPlant.from_expressions(matrix, parameters, nominal, delay=delay, name=name)

    def _check_proper(self, what: str) -> None:
        """Raise :class:`InputError` when the (rational) plant is improper at the nominal point or at
        either corner of the box (all parameters low, all high): QFT needs ``|P(jw)|`` bounded as
        ``w -> inf``, and an improper plant lets the synthesis buy every spec with a vanishing gain."""
        if not self._is_rational:
            return
        points = {"nominal": dict(self._nominal),
                  "all parameters low": {k: v[0] for k, v in self._box.items()},
                  "all parameters high": {k: v[1] for k, v in self._box.items()}}
        for where, vals in points.items():
            m = self.rational_models({k: float(v) for k, v in vals.items()})
            if m is None:  # singular at this point (e.g. 1/(k-1) at k=1): evaluation reports it
                continue
            num = np.trim_zeros(m.num[0], "f")
            den = np.trim_zeros(m.den[0], "f")
            if num.size > den.size:
                raise InputError(f"{what} is improper: numerator degree {num.size - 1} > denominator degree "
                                 f"{den.size - 1} (at the {where} parameters); QFT needs a proper plant")

    @classmethod
    def from_transfer_function(cls, tf: Any, *, delay: float | tuple[float, float] | None = None,
                               name: str | None = None) -> UncertainPlant:
        """A single fixed plant (no parameters) from a SISO continuous-time LTI system.

        Parameters
        ----------
        tf : control.TransferFunction or control.StateSpace
            SISO, continuous time.
        delay : float or (lo, hi), optional
            As in :class:`UncertainPlant`.
        name : str, optional

        Returns
        -------
        UncertainPlant

        Examples
        --------
        >>> import control
        >>> plant = UncertainPlant.from_transfer_function(control.tf([2], [1, 3, 0]))
        >>> plant.parameter_names, plant.is_rational
        ((), True)
        """
        import control

        if isinstance(tf, control.StateSpace):
            tf = control.ss2tf(tf)
        if not isinstance(tf, control.TransferFunction):
            raise InputError(f"from_transfer_function needs a control.TransferFunction, got "
                             f"{type(tf).__name__}")
        if tf.ninputs != 1 or tf.noutputs != 1:
            raise InputError(f"from_transfer_function needs a SISO system, got "
                             f"{tf.noutputs} outputs x {tf.ninputs} inputs")
        if tf.isdtime(strict=True):
            raise InputError("from_transfer_function needs a continuous-time system "
                             f"(dt={tf.dt!r})")
        num_list, den_list = control.tfdata(tf)
        num = np.asarray(num_list[0][0])
        den = np.asarray(den_list[0][0])
        if num.dtype.kind == "c" or den.dtype.kind == "c":
            raise InputError("from_transfer_function: complex coefficients are not supported")
        num = np.atleast_1d(num.astype(float))
        den = np.atleast_1d(den.astype(float))
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise InputError("from_transfer_function: coefficients must be finite")
        den = np.trim_zeros(den, "f")
        num = np.trim_zeros(num, "f")
        if den.size == 0:
            raise InputError("from_transfer_function: the denominator is zero")
        if num.size == 0:
            num = np.zeros(1)
        if num.size > den.size:
            raise InputError(f"from_transfer_function: the plant is improper: numerator degree {num.size - 1} > "
                             f"denominator degree {den.size - 1}; QFT needs a proper plant")
        return cls(_PolynomialRatio(num, den), {}, delay=delay, name=name)

    # -- properties -----------------------------------------------------------------------
    @property
    def func(self) -> Callable[..., Any]:
        """The plant callable ``func(s, **params)`` (without the delay factor)."""
        return self._func

    @property
    def expression(self) -> str | None:
        """The expression string, for plants built by :meth:`from_expression`."""
        return self._program.text if self._program is not None else None

    @property
    def name(self) -> str | None:
        """The plant's label (or None)."""
        return self._name

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """All parameter names, in box order (the uncertain delay last, if any)."""
        return self._names

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        """``name -> (lo, hi)`` for every parameter (``lo == hi`` when fixed)."""
        return dict(self._box)

    @property
    def nominal(self) -> dict[str, float]:
        """``name -> value`` of the nominal point."""
        return dict(self._nominal)

    @property
    def uncertain_names(self) -> tuple[str, ...]:
        """Names of the parameters with ``lo < hi`` (the sampled ones)."""
        return tuple(k for k in self._names if self._box[k][0] < self._box[k][1])

    @property
    def is_rational(self) -> bool:
        """Whether a rational-times-delay model could be extracted (and verified)."""
        return self._is_rational

    @property
    def delay_parameter(self) -> str | None:
        """Name of the parameter that is the delay, or None."""
        return self._delay_parameter

    @property
    def fixed_delay(self) -> float:
        """The fixed delay in seconds (0 when none or when the delay is a parameter)."""
        return self._fixed_delay

    def __repr__(self) -> str:
        what = repr(self.expression) if self._program is not None else repr(self._func)
        parts = [what, f"parameters={self._box!r}", f"nominal={self._nominal!r}"]
        if self._delay_parameter is not None:
            parts.append(f"delay={self._delay_parameter!r}")
        elif self._fixed_delay:
            parts.append(f"delay={self._fixed_delay!r}")
        if self._name is not None:
            parts.append(f"name={self._name!r}")
        return f"UncertainPlant({', '.join(parts)})"

    # -- evaluation -----------------------------------------------------------------------
    def _raw_evaluate(self, s: ArrayLike, params: Mapping[str, Any],
                      shape: tuple[int, ...] | None = None) -> np.ndarray:
        """``func(s, **params) * exp(-tau*s)`` broadcast to the common shape, unchecked."""
        s = np.asarray(s, dtype=complex)
        full = {k: np.asarray(params[k], dtype=float) for k in self._names}
        shapes = [s.shape] + [v.shape for v in full.values()]
        if shape is not None:
            shapes.append(shape)
        try:
            target = np.broadcast_shapes(*shapes)
        except ValueError:
            raise InputError(f"s of shape {s.shape} and parameter arrays of shapes "
                             f"{ {k: v.shape for k, v in full.items()} } do not "
                             "broadcast together") from None
        func_params = {k: v for k, v in full.items() if k != self._delay_parameter}
        with np.errstate(all="ignore"):
            try:
                out = self._func(s, **func_params)
            except InputError:
                raise
            except Exception as exc:
                raise InputError(
                    f"plant function failed when called with s of shape {s.shape} and "
                    f"parameter arrays of shapes { {k: v.shape for k, v in func_params.items()} }"
                    f" (it must broadcast over numpy arrays): {type(exc).__name__}: {exc}"
                ) from exc
            try:
                out = np.asarray(out)
            except Exception:
                out = np.asarray(None)
            if out.dtype.kind not in "biufc":
                raise InputError(f"plant function returned {type(out).__name__} of dtype "
                                 f"{out.dtype}, not numbers")
            out = out.astype(complex)
            if out.shape != target:
                try:
                    out = np.broadcast_to(out, target).copy()
                except ValueError:
                    raise InputError(
                        f"plant function does not broadcast correctly: called with s of shape "
                        f"{s.shape} and parameter arrays of shapes "
                        f"{ {k: v.shape for k, v in func_params.items()} } it returned shape "
                        f"{out.shape}, expected {target}") from None
            if self._delay_parameter is not None:
                out = out * np.exp(-s * full[self._delay_parameter])
            elif self._fixed_delay:
                out = out * np.exp(-s * self._fixed_delay)
        return out

    def _complete_params(self, params: Mapping[str, Any] | None) -> dict[str, np.ndarray]:
        if params is None:
            params = {}
        if not isinstance(params, Mapping):
            raise InputError(f"params must be a mapping name -> value(s), got "
                             f"{type(params).__name__}")
        out: dict[str, np.ndarray] = {}
        for key, value in params.items():
            if key not in self._box:
                raise InputError(f"params: {key!r} is not a parameter (parameters: "
                                 f"{', '.join(self._names) or 'none'})")
            arr = np.asarray(value)
            if arr.dtype.kind not in "iuf":
                raise InputError(f"params: parameter {key!r} must be real numbers")
            out[key] = arr.astype(float)
        for key in self._names:
            out.setdefault(key, np.asarray(self._nominal[key]))
        return out

    def evaluate(self, s: ArrayLike, params: Mapping[str, ArrayLike] | None = None, *,
                 check_finite: bool = True) -> np.ndarray:
        """Plant values ``P(s; params)``, delay included.

        Parameters
        ----------
        s : array_like of complex
            Any shape.
        params : mapping, optional
            ``name -> value or array``, broadcastable with ``s`` (e.g. ``s`` of shape
            ``(n_omega, 1)`` and arrays of shape ``(n_samples,)``); missing names take
            their nominal values.
        check_finite : bool, default True
            Raise instead of returning a non-finite value (a pole at one of the ``s``).

        Returns
        -------
        ndarray of complex
            Shape: the broadcast of ``s`` and the parameter arrays.

        Raises
        ------
        InputError
            Unknown parameter, shapes that do not broadcast, a failing ``func``, or a
            non-finite value (with ``check_finite``).

        Examples
        --------
        >>> import numpy as np
        >>> plant = UncertainPlant.from_expression("k/(s+1)", {"k": (1, 3)})
        >>> plant.evaluate(np.array([[0.0], [1j]]), {"k": [1.0, 3.0]}).shape
        (2, 2)
        >>> complex(plant.evaluate(0.0))
        (2+0j)
        """
        full = self._complete_params(params)
        out = self._raw_evaluate(s, full)
        if check_finite and not np.all(np.isfinite(out)):
            pos = np.unravel_index(int(np.argmax(~np.isfinite(out))), out.shape)
            s_b = np.broadcast_to(np.asarray(s, dtype=complex), out.shape)[pos]
            at = ", ".join(f"{k}={float(np.broadcast_to(v, out.shape)[pos]):g}"
                           for k, v in full.items())
            raise InputError(f"plant value is not finite at s={complex(s_b)}"
                             f"{' (' + at + ')' if at else ''}: a pole at that point?")
        return out

    def frequency_response(self, omega: ArrayLike, samples: PlantSamples | None = None, *,
                           check_finite: bool = True) -> np.ndarray:
        """``P(j*omega)`` of every sample, in one vectorized call of ``func``.

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s, shape ``(n_omega,)``.
        samples : PlantSamples, optional
            Drawn from this plant (:meth:`sample`); default: the nominal plant only.
        check_finite : bool, default True
            Raise if a value is not finite (a pole on the imaginary axis).

        Returns
        -------
        ndarray of complex, shape (n_omega, n_samples)

        Raises
        ------
        InputError
            If ``samples`` has other parameter names, if ``func`` does not broadcast
            to ``(n_omega, n_samples)``, or on a non-finite value.

        Examples
        --------
        >>> plant = UncertainPlant.from_expression("k/(s+1)", {"k": (1, 3)})
        >>> plant.frequency_response([0.1, 1.0, 10.0], plant.sample("grid", points=3)).shape
        (3, 3)
        """
        w = _as_omega(omega)
        if samples is None:
            samples = self._nominal_samples()
        elif not isinstance(samples, PlantSamples):
            raise InputError(f"samples must be PlantSamples (from UncertainPlant.sample), got "
                             f"{type(samples).__name__}")
        if samples.names != self._names:
            raise InputError(f"samples have parameters {samples.names}, but this plant has "
                             f"{self._names}: they were drawn from another plant")
        params = samples.param_arrays()
        out = self._raw_evaluate(1j * w[:, None], params, shape=(w.size, len(samples)))
        if check_finite and not np.all(np.isfinite(out)):
            k, i = np.argwhere(~np.isfinite(out))[0]
            at = ", ".join(f"{name}={samples.values[i, j]:g}"
                           for j, name in enumerate(self._names))
            raise InputError(f"plant response is not finite at omega={w[k]:g} rad/s for "
                             f"sample {i}{' (' + at + ')' if at else ''}: a pole on the "
                             "imaginary axis?")
        return out

    # -- rational models ----------------------------------------------------------------
    def _build_models(self, params: Mapping[str, np.ndarray]) -> RationalModels | None:
        """Extract and verify the rational models of the given parameter rows, or None."""
        full = {k: np.atleast_1d(np.asarray(params[k], dtype=float)) for k in self._names}
        n = max((v.shape[0] for v in full.values()), default=1)
        func_params = {k: v for k, v in full.items() if k != self._delay_parameter}
        try:
            with np.errstate(all="ignore"):
                if self._program is not None:
                    out = self._program.run(RationalArray.variable(), func_params, _rational_exp)
                else:
                    out = self._func(RationalArray.variable(), **func_params)
                r = RationalArray._coerce(out)
            m = _common_rows(r.num, r.delay, np.empty((n, 0)))
            if m != n:
                return None
            delay = np.array(_rows_to(r.delay, n), dtype=float)
            if self._delay_parameter is not None:
                delay = delay + full[self._delay_parameter]
            else:
                delay = delay + self._fixed_delay
            models = _normalized_models(_rows_to(r.num, n), _rows_to(r.den, n), delay)
        except Exception:  # any failure of the symbolic probe means "not rational"
            return None
        # verify against direct numeric evaluation
        k = _VERIFY_OMEGA.size
        try:
            ref = self._raw_evaluate(1j * _VERIFY_OMEGA[:, None], full, shape=(k, n))
        except InputError:
            return None
        got = models.freqresp(_VERIFY_OMEGA, check_finite=False)
        fin_ref, fin_got = np.isfinite(ref), np.isfinite(got)
        if np.any(fin_ref != fin_got):
            return None
        both = fin_ref & fin_got
        err = np.abs(got[both] - ref[both])
        # relative to |P|, or to 1e-3 of the family's largest |P| at that frequency where a value cancels to
        # rounding noise (an element of a decoupled plant matrix P Kp vanishes at the nominal point)
        with np.errstate(invalid="ignore"):
            top = np.nanmax(np.where(fin_ref, np.abs(ref), np.nan), axis=1, initial=0.0)
        scale = np.maximum(np.abs(ref), 1e-3 * top[:, None])
        if np.any(err > _VERIFY_RTOL * scale[both]):
            return None
        return models

    def rational_models(self, params: Mapping[str, ArrayLike] | None = None
                        ) -> RationalModels | None:
        """Verified rational models at given parameter points, or None if not rational.

        Parameters
        ----------
        params : mapping, optional
            ``name -> (n,) array`` (scalars broadcast; missing names: nominal);
            default: the nominal point.

        Returns
        -------
        RationalModels or None

        Examples
        --------
        >>> plant = UncertainPlant.from_expression("k/(s+a)", {"k": (1, 2), "a": (1, 5)})
        >>> plant.rational_models({"k": [1.0, 2.0], "a": 2.0}).num.tolist()
        [[1.0], [2.0]]
        """
        if not self._is_rational:
            return None
        full = self._complete_params(params)
        if any(v.ndim > 1 for v in full.values()):
            raise InputError("rational_models: parameter values must be scalars or 1-D arrays")
        try:
            n = np.broadcast_shapes(*(np.atleast_1d(v).shape for v in full.values()), (1,))[0]
        except ValueError:
            raise InputError("rational_models: parameter arrays have different lengths") from None
        return self._build_models({k: np.broadcast_to(np.atleast_1d(v), (n,))
                                   for k, v in full.items()})

    def discretize(self, T: float, method: str = "zoh") -> Any:
        """The sampled plant family: the exact zero-order-hold equivalent of every plant of the box.

        Parameters
        ----------
        T : float
            Sample time in seconds (finite, > 0).
        method : {"zoh"}
            The discretization of the plant (a plant is driven through a zero-order hold, so
            ``"zoh"`` is the only exact one).

        Returns
        -------
        qftopt.sampled.SampledPlant
            With the same parameter box and nominal; a delay (fixed or uncertain, a multiple of
            ``T`` or not) is inside the pulse transfer functions (modified z-transform).

        Raises
        ------
        InputError
            ``T`` not a finite number > 0, an unknown ``method`` (the valid ones are listed), or a
            plant that is not rational times a delay (its ZOH equivalent has no exact form).

        Examples
        --------
        >>> plant = UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
        >>> sp = plant.discretize(0.1)
        >>> sp.dt, sp.parameter_names
        (0.1, ('k',))
        """
        from qftopt.sampled import SampledPlant

        return SampledPlant.from_continuous(self, T, method=method)

    # -- sampling ---------------------------------------------------------------------------
    def _nominal_samples(self) -> PlantSamples:
        cached = getattr(self, "_nominal_cache", None)
        if cached is None:
            models = (self._build_models({k: np.array([v]) for k, v in self._nominal.items()})
                      if self._is_rational else None)
            cached = PlantSamples(self._names, self._nominal_vec[None, :], 0, models, "nominal")
            self._nominal_cache = cached
        return cached

    def _point_counts(self, points: Any, default: int, minimum: int) -> list[int]:
        unc = self.uncertain_names
        if isinstance(points, Mapping):
            for key in points:
                if key not in self._box:
                    raise InputError(f"points: {key!r} is not a parameter (uncertain "
                                     f"parameters: {', '.join(unc) or 'none'})")
                if key not in unc:
                    raise InputError(f"points: parameter {key!r} is fixed; it is not sampled")
            return [_positive_int(points.get(k), f"points[{k!r}]", default, minimum)
                    for k in unc]
        count = _positive_int(points, "points", default, minimum)
        return [count] * len(unc)

    def _list_points(self, points: Any) -> np.ndarray:
        unc = self.uncertain_names
        n_all = len(self._names)
        if points is None:
            raise InputError("method 'list' needs points=[{name: value, ...}, ...] or an "
                             "array of shape (n, n_uncertain) or (n, n_params)")
        if isinstance(points, Mapping):
            raise InputError("points must be a list of dicts or an array, not a single dict")
        if isinstance(points, (list, tuple)) and points and all(
                isinstance(p, Mapping) for p in points):
            values = np.tile(self._nominal_vec, (len(points), 1))
            col = {k: j for j, k in enumerate(self._names)}
            for i, point in enumerate(points):
                for key, value in point.items():
                    if key not in col:
                        raise InputError(f"points[{i}]: {key!r} is not a parameter "
                                         f"(parameters: {', '.join(self._names) or 'none'})")
                    if not _is_real_number(value):
                        raise InputError(f"points[{i}]: parameter {key!r} must be a number, "
                                         f"got {value!r}")
                    values[i, col[key]] = float(value)
        else:
            if isinstance(points, (list, tuple)) and any(isinstance(p, Mapping) for p in points):
                raise InputError("points: mix of dicts and non-dicts; give a list of dicts or "
                                 "an array")
            try:
                arr = np.asarray(points, dtype=float)
            except (TypeError, ValueError):
                raise InputError("points must be a list of dicts or a numeric array of shape "
                                 "(n, n_uncertain) or (n, n_params)") from None
            if arr.ndim == 1 and len(unc) == 1:
                arr = arr[:, None]
            if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] not in (len(unc), n_all):
                raise InputError(f"points array must have shape (n >= 1, {len(unc)}) "
                                 f"(uncertain parameters {unc}) or (n, {n_all}) (all parameters "
                                 f"{self._names}), got {arr.shape}")
            if arr.shape[1] == n_all:
                values = arr.copy()
            else:
                values = np.tile(self._nominal_vec, (arr.shape[0], 1))
                values[:, [self._names.index(k) for k in unc]] = arr
        if values.shape[0] == 0:
            raise InputError("points must contain at least one point")
        bad = ~np.isfinite(values) | (values < self._lo) | (values > self._hi)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            name = self._names[j]
            lo, hi = self._box[name]
            raise InputError(f"points[{i}]: parameter {name!r} = {values[i, j]:g} is outside "
                             f"its interval [{lo:g}, {hi:g}]")
        return values

    def sample(self, method: str = "grid", *, points: Any = None, samples: int | None = None,
               seed: Any = None, include_nominal: bool = True) -> PlantSamples:
        """Draw a finite set of plants from the parameter box.

        Only uncertain parameters (``lo < hi``) are sampled; fixed ones keep their
        value. With no uncertain parameter, ``"grid"``, ``"edges"`` and ``"random"``
        give one sample, the nominal.

        Parameters
        ----------
        method : {"grid", "edges", "random", "list"}
            ``"grid"``: full factorial of ``points`` (int, default 5, or dict
            ``name -> int``) equally spaced values per uncertain parameter (1 point
            means the nominal value). ``"edges"``: every vertex of the box plus
            ``points`` (default 5, >= 2, vertices included; int or dict) equally
            spaced points along every edge, deduplicated. ``"random"``: ``samples``
            (default 100) uniform points, ``numpy.random.default_rng(seed)``.
            ``"list"``: ``points`` is a list of dicts (missing names: nominal) or an
            array of shape ``(n, n_uncertain)`` (uncertain names in box order) or
            ``(n, n_params)``; every point must lie in the box.
        points : int, dict or list, optional
            See ``method``.
        samples : int, optional
            Number of random points (``"random"`` only).
        seed : int, numpy Generator or None, optional
            ``"random"`` only (ignored otherwise).
        include_nominal : bool, default True
            Insert the nominal point at index 0 if it is not already a sample.

        Returns
        -------
        PlantSamples
            With ``nominal_index`` (a sample within 1e-12 relative of the nominal is
            taken as the nominal and set exactly to it) and, for rational plants, the
            rational model of every sample.

        Raises
        ------
        InputError
            Unknown method (listing the valid ones), invalid ``points``/``samples``
            (naming the option), or a listed point outside the box (naming its index
            and the parameter).

        Examples
        --------
        >>> plant = UncertainPlant.from_expression(
        ...     "k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
        >>> ps = plant.sample("grid", points=10)
        >>> len(ps), ps.nominal_index
        (100, 0)
        >>> len(plant.sample("edges")), len(plant.sample("random", samples=20, seed=1))
        (16, 21)
        """
        if not isinstance(method, str) or method not in SAMPLING_METHODS:
            raise InputError(f"unknown sampling method {method!r}; valid methods: "
                             f"{', '.join(repr(m) for m in SAMPLING_METHODS)}")
        unc = self.uncertain_names
        unc_cols = [self._names.index(k) for k in unc]
        lo, hi = self._lo[unc_cols], self._hi[unc_cols]
        if method != "random" and samples is not None:
            raise InputError(f"samples= is only used by method 'random', not {method!r} "
                             "(use points=)")
        if method == "random" and points is not None:
            raise InputError("method 'random' takes samples=N (number of random points), "
                             "not points=")

        if method == "list":
            values = self._list_points(points)
        else:
            if method == "grid":
                counts = self._point_counts(points, _DEFAULT_POINTS, 1)
            elif method == "edges":
                counts = self._point_counts(points, _DEFAULT_POINTS, 2)
            else:
                count = _positive_int(samples, "samples", _DEFAULT_SAMPLES, 1)
                try:
                    rng = np.random.default_rng(seed)
                except (TypeError, ValueError) as exc:
                    raise InputError(f"seed: {exc}") from None
            if not unc:
                unc_values = np.empty((1, 0))
            elif method == "grid":
                axes = [np.linspace(lo[j], hi[j], c) if c > 1
                        else np.array([self._nominal_vec[unc_cols[j]]])
                        for j, c in enumerate(counts)]
                mesh = np.meshgrid(*axes, indexing="ij")
                unc_values = np.stack([g.ravel() for g in mesh], axis=1)
            elif method == "edges":
                unc_values = _box_edges(lo, hi, counts)
            else:
                unc_values = lo + (hi - lo) * rng.random((count, len(unc)))
            values = np.tile(self._nominal_vec, (unc_values.shape[0], 1))
            values[:, unc_cols] = unc_values

        # locate (or insert) the nominal point
        tol = _NOMINAL_RTOL * ((self._hi - self._lo) + np.abs(self._nominal_vec))
        match = np.all(np.abs(values - self._nominal_vec) <= tol, axis=1)
        nominal_index: int | None
        if match.any():
            nominal_index = int(np.argmax(match))
            values[nominal_index] = self._nominal_vec
        elif include_nominal:
            values = np.concatenate([self._nominal_vec[None, :], values], axis=0)
            nominal_index = 0
        else:
            nominal_index = None

        models = None
        if self._is_rational:
            models = self._build_models({k: values[:, j] for j, k in enumerate(self._names)})
        return PlantSamples(self._names, values, nominal_index, models, method)


def _box_edges(lo: np.ndarray, hi: np.ndarray, counts: Sequence[int]) -> np.ndarray:
    """Vertices of the box and ``counts[i]`` points along every edge parallel to axis i."""
    d = lo.size
    corners = np.indices((2,) * d).reshape(d, -1).T.astype(bool)  # (2**d, d)
    blocks = [np.where(corners, hi, lo)]
    for i in range(d):
        other = [j for j in range(d) if j != i]
        if d == 1:
            ends = np.empty((1, 0))
        else:
            sub = np.indices((2,) * (d - 1)).reshape(d - 1, -1).T.astype(bool)
            ends = np.where(sub, hi[other], lo[other])  # (2**(d-1), d-1)
        t = np.linspace(lo[i], hi[i], counts[i])
        block = np.empty((ends.shape[0] * t.size, d))
        block[:, other] = np.repeat(ends, t.size, axis=0)
        block[:, i] = np.tile(t, ends.shape[0])
        blocks.append(block)
    allpts = np.concatenate(blocks, axis=0)
    _, first = np.unique(allpts, axis=0, return_index=True)
    return allpts[np.sort(first)]


def _normalized_models(num: np.ndarray, den: np.ndarray, delay: np.ndarray) -> RationalModels:
    """Scale every row so that the leading nonzero denominator coefficient is 1."""
    num = np.array(num, dtype=float)
    den = np.array(den, dtype=float)
    if np.any(delay < -1e-12 * np.maximum(1.0, np.abs(delay))):
        raise _NotRational("negative delay (prediction)")
    delay = np.maximum(delay, 0.0)
    nonzero = den != 0
    if not np.all(nonzero.any(axis=1)):
        raise _NotRational("zero denominator")
    lead = den[np.arange(den.shape[0]), np.argmax(nonzero, axis=1)]
    num = _trim_columns(num / lead[:, None])
    den = _trim_columns(den / lead[:, None])
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise _NotRational("non-finite coefficient")
    return RationalModels(num, den, delay)
