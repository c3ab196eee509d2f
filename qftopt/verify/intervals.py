"""Interval enclosures of a plant expression over boxes of parameters and frequencies, vectorized.

Two small arithmetics, both on numpy arrays with one entry per box:

* :class:`IntervalRational` — a rational function of ``s`` times a delay,
  ``num(s) / den(s) * exp(-tau s)``, whose polynomial coefficients and delay
  are *real intervals* (``lo``/``hi`` arrays of shape ``(n_boxes, degree+1)``).
  The plant's compiled expression (:class:`qftopt.plant._Program`, the same
  stack machine that evaluates it with numpy) is run with the parameters as
  intervals over a box, so every coefficient interval encloses the
  coefficient's values over that box.  Supported: ``+ - * /``, integer powers,
  unary signs and ``exp`` of ``c0 - tau s`` (a delay); a sum of terms with
  different delays, or a delay in a denominator, is not (:class:`Unsupported`).
* discs ``(centre, radius)`` of complex numbers (circular arithmetic): the
  polynomials are evaluated by Horner's rule at a disc of ``s = j omega``
  values, ``omega`` in a frequency interval, and the delay factor
  ``exp(-j omega tau)`` is enclosed by a disc around the midpoint phase.

The product and sum rules of disc arithmetic give enclosures (every value
of the exact operation lies in the result); rounding errors are not tracked
by directed rounding but by the caller's margin (see
:mod:`.zero_exclusion`: a disc proves ``p != 0`` only if ``|centre|``
exceeds the radius by ``1e-10`` of an absolute-value bound of the terms,
many orders above the floating-point error of these evaluations).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Unsupported", "IntervalRational", "interval_plant", "disc_horner", "disc_mul", "disc_add",
           "delay_disc", "poly_abs_bound"]


class Unsupported(Exception):
    """The expression is outside what the interval evaluator encloses (the reason is the message)."""


# ------------------------------------------------------------------ real interval polynomials
def _imul(alo: np.ndarray, ahi: np.ndarray, blo: np.ndarray, bhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval product, elementwise."""
    p = np.stack([alo * blo, alo * bhi, ahi * blo, ahi * bhi])
    return p.min(axis=0), p.max(axis=0)


def _pmul(a: tuple, b: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Product of interval polynomials (rows: boxes, columns: highest power first)."""
    alo, ahi = a
    blo, bhi = b
    n = alo.shape[0]
    m = alo.shape[1] + blo.shape[1] - 1
    lo, hi = np.zeros((n, m)), np.zeros((n, m))
    for i in range(alo.shape[1]):
        plo, phi = _imul(alo[:, i:i + 1], ahi[:, i:i + 1], blo, bhi)
        lo[:, i:i + blo.shape[1]] += plo
        hi[:, i:i + blo.shape[1]] += phi
    return lo, hi


def _padd(a: tuple, b: tuple) -> tuple[np.ndarray, np.ndarray]:
    alo, ahi = a
    blo, bhi = b
    m = max(alo.shape[1], blo.shape[1])

    def pad(x: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros((x.shape[0], m - x.shape[1])), x], axis=1)
    return pad(alo) + pad(blo), pad(ahi) + pad(bhi)


def _trim(p: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Drop leading columns that are exactly zero in every box (structural zeros)."""
    lo, hi = p
    nz = np.any((lo != 0) | (hi != 0), axis=0)
    if not nz.any():
        return lo[:, -1:], hi[:, -1:]
    k = int(np.argmax(nz))
    return lo[:, k:], hi[:, k:]


def _is_point(p: tuple) -> bool:
    return bool(np.array_equal(p[0], p[1]))


@dataclass(frozen=True, eq=False)
class IntervalRational:
    """``num(s)/den(s) * exp(-tau s)`` with interval coefficients and delay, one row per box.

    Attributes
    ----------
    num, den : (lo, hi) pairs of arrays, shape (n_boxes, degree + 1), highest power first
    tau : (lo, hi) pair of arrays, shape (n_boxes,)

    Examples
    --------
    >>> s = IntervalRational.variable(1)
    >>> a = IntervalRational.constant(np.array([1.0]), np.array([2.0]))
    >>> g = 1 / (s + a)
    >>> g.den[0].tolist(), g.den[1].tolist()
    ([[1.0, 1.0]], [[1.0, 2.0]])
    """

    num: tuple
    den: tuple
    tau: tuple

    @classmethod
    def constant(cls, lo: Any, hi: Any = None) -> "IntervalRational":
        lo = np.atleast_1d(np.asarray(lo, dtype=float))
        hi = lo if hi is None else np.atleast_1d(np.asarray(hi, dtype=float))
        n = lo.shape[0]
        z = np.zeros(n)
        return cls((lo[:, None].copy(), hi[:, None].copy()), (np.ones((n, 1)), np.ones((n, 1))), (z, z.copy()))

    @classmethod
    def variable(cls, n: int) -> "IntervalRational":
        c = np.tile([1.0, 0.0], (n, 1))
        z = np.zeros(n)
        return cls((c, c.copy()), (np.ones((n, 1)), np.ones((n, 1))), (z, z.copy()))

    @property
    def n(self) -> int:
        return self.num[0].shape[0]

    def _coerce(self, x: Any) -> "IntervalRational":
        if isinstance(x, IntervalRational):
            return x
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
            raise Unsupported(f"operand {x!r} is not a real number")
        return IntervalRational.constant(np.full(self.n, float(x)))

    def _no_delay(self) -> bool:
        return bool(np.all(self.tau[0] == 0) and np.all(self.tau[1] == 0))

    def _is_zero(self) -> bool:
        return bool(np.all(self.num[0] == 0) and np.all(self.num[1] == 0))

    def __add__(self, other: Any) -> "IntervalRational":
        o = self._coerce(other)
        if o._is_zero():
            return self
        if self._is_zero():
            return o
        if not (_is_point(self.tau) and _is_point(o.tau) and np.array_equal(self.tau[0], o.tau[0])):
            raise Unsupported("a sum of terms with different (or uncertain) delays")
        if _is_point(self.den) and _is_point(o.den) and self.den[0].shape == o.den[0].shape \
                and np.array_equal(self.den[0], o.den[0]):
            return IntervalRational(_trim(_padd(self.num, o.num)), self.den, self.tau)
        num = _trim(_padd(_pmul(self.num, o.den), _pmul(o.num, self.den)))
        return IntervalRational(num, _trim(_pmul(self.den, o.den)), self.tau)

    __radd__ = __add__

    def __neg__(self) -> "IntervalRational":
        return IntervalRational((-self.num[1], -self.num[0]), self.den, self.tau)

    def __pos__(self) -> "IntervalRational":
        return self

    def __sub__(self, other: Any) -> "IntervalRational":
        return self + (-self._coerce(other))

    def __rsub__(self, other: Any) -> "IntervalRational":
        return self._coerce(other) + (-self)

    def __mul__(self, other: Any) -> "IntervalRational":
        o = self._coerce(other)
        tau = (self.tau[0] + o.tau[0], self.tau[1] + o.tau[1])
        return IntervalRational(_trim(_pmul(self.num, o.num)), _trim(_pmul(self.den, o.den)), tau)

    __rmul__ = __mul__

    def reciprocal(self) -> "IntervalRational":
        if not self._no_delay():
            raise Unsupported("a delay in a denominator (prediction)")
        if self._is_zero():
            raise Unsupported("division by zero")
        return IntervalRational(self.den, self.num, self.tau)

    def __truediv__(self, other: Any) -> "IntervalRational":
        return self * self._coerce(other).reciprocal()

    def __rtruediv__(self, other: Any) -> "IntervalRational":
        return self._coerce(other) * self.reciprocal()

    def __pow__(self, exponent: Any) -> "IntervalRational":
        if isinstance(exponent, IntervalRational):
            if not (_is_point(exponent.num) and exponent.num[0].shape[1] == 1 and _is_point(exponent.den)
                    and exponent.den[0].shape[1] == 1 and exponent._no_delay()):
                raise Unsupported("a power with an uncertain exponent")
            vals = exponent.num[0][:, 0] / exponent.den[0][:, 0]
            if not np.all(vals == vals[0]):
                raise Unsupported("a power with an uncertain exponent")
            exponent = float(vals[0])
        e = float(exponent)
        if e != round(e):
            raise Unsupported(f"a non-integer power {e:g}")
        k = int(round(e))
        base = self if k >= 0 else self.reciprocal()
        k = abs(k)
        out = IntervalRational.constant(np.ones(self.n))
        while k:
            if k & 1:
                out = out * base
            base = base * base
            k >>= 1
        return out

    def __rpow__(self, base: Any) -> "IntervalRational":
        raise Unsupported("a power whose exponent is an expression")

    def exp(self) -> "IntervalRational":
        """``exp`` of a constant or of ``c0 - tau s`` (``tau >= 0``): a factor and a delay."""
        if not self._no_delay() or self.den[0].shape[1] != 1 or self.num[0].shape[1] > 2:
            raise Unsupported("exp of an argument that is not c0 - tau*s")
        dlo, dhi = self.den[0][:, 0], self.den[1][:, 0]
        if np.any((dlo <= 0) & (dhi >= 0)):
            raise Unsupported("exp of an argument with a vanishing denominator")
        inv = (1.0 / dhi, 1.0 / dlo)
        c0 = _imul(self.num[0][:, -1], self.num[1][:, -1], *inv)
        factor = IntervalRational.constant(np.exp(c0[0]), np.exp(c0[1]))
        if self.num[0].shape[1] == 1:
            return factor
        b = _imul(self.num[0][:, 0], self.num[1][:, 0], *inv)
        if np.any(b[1] > 0):
            raise Unsupported("exp with a positive s coefficient (prediction)")
        z = IntervalRational.constant(np.ones(self.n))
        return factor * IntervalRational(z.num, z.den, (-b[1], -b[0]))


def _iexp(x: Any) -> Any:
    if isinstance(x, IntervalRational):
        return x.exp()
    return float(np.exp(float(x)))


def interval_plant(plant: Any, lo: np.ndarray, hi: np.ndarray) -> IntervalRational:
    """Enclosure of an expression plant's coefficients and delay over parameter boxes.

    Parameters
    ----------
    plant : UncertainPlant
        Built with :meth:`~qftopt.plant.UncertainPlant.from_expression`.
    lo, hi : ndarray, shape (n_boxes, n_uncertain)
        The boxes, over ``plant.uncertain_names``; the other parameters are at
        their (fixed) values.

    Returns
    -------
    IntervalRational

    Raises
    ------
    Unsupported
        The plant is not an expression, or the expression is outside the
        supported class (see the module docstring).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+a)", {"k": (1, 2), "a": (1, 3)})
    >>> r = interval_plant(p, np.array([[1.0, 1.0]]), np.array([[2.0, 3.0]]))
    >>> r.num[0].tolist(), r.num[1].tolist(), r.den[1].tolist()
    ([[1.0]], [[2.0]], [[1.0, 3.0]])
    """
    program = getattr(plant, "_program", None)
    if program is None:
        raise Unsupported("the plant is a Python function, not an expression")
    lo, hi = np.atleast_2d(lo), np.atleast_2d(hi)
    n = lo.shape[0]
    unc = list(plant.uncertain_names)
    params: dict[str, Any] = {}
    for k in plant.parameter_names:
        if k == plant.delay_parameter:
            continue
        if k in unc:
            j = unc.index(k)
            params[k] = IntervalRational.constant(lo[:, j], hi[:, j])
        else:
            params[k] = IntervalRational.constant(np.full(n, plant.bounds[k][0]))
    with np.errstate(all="ignore"):
        try:
            out = program.run(IntervalRational.variable(n), params, _iexp)
        except Unsupported:
            raise
        except (ArithmeticError, TypeError, ValueError) as exc:
            raise Unsupported(f"interval evaluation failed: {exc}") from None
    if not isinstance(out, IntervalRational):
        out = IntervalRational.constant(np.full(n, float(out)))
    tlo, thi = out.tau
    if plant.delay_parameter is not None:
        j = unc.index(plant.delay_parameter) if plant.delay_parameter in unc else None
        dlo = lo[:, j] if j is not None else np.full(n, plant.bounds[plant.delay_parameter][0])
        dhi = hi[:, j] if j is not None else dlo
        tlo, thi = tlo + dlo, thi + dhi
    elif plant.fixed_delay:
        tlo, thi = tlo + plant.fixed_delay, thi + plant.fixed_delay
    for a in (out.num[0], out.num[1], out.den[0], out.den[1], tlo, thi):
        if not np.all(np.isfinite(a)):
            raise Unsupported("a coefficient is not finite over the box")
    return IntervalRational(out.num, out.den, (tlo, thi))


# ------------------------------------------------------------------ complex discs
def disc_add(a: tuple, b: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Sum of discs ``(centre, radius)``."""
    return a[0] + b[0], a[1] + b[1]


def disc_mul(a: tuple, b: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Product of discs: ``|a b - ca cb| <= |ca| rb + |cb| ra + ra rb``."""
    return a[0] * b[0], np.abs(a[0]) * b[1] + np.abs(b[0]) * a[1] + a[1] * b[1]


def disc_horner(coef: tuple, s: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Disc enclosing ``sum_i c_i s^i`` for interval coefficients ``c`` and a disc ``s``.

    ``coef`` is ``(lo, hi)`` of shape (n, d+1) (or (d+1,) shared), ``s`` a disc
    of arrays of shape (n,).

    Examples
    --------
    >>> c, r = disc_horner((np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]])), (np.array([2j]), np.array([0.5])))
    >>> complex(c[0]), float(r[0])
    (2j, 0.5)
    """
    lo, hi = coef
    lo, hi = np.atleast_2d(lo), np.atleast_2d(hi)
    cc, cr = 0.5 * (lo + hi), 0.5 * (hi - lo)
    p = (cc[:, 0] + 0j, cr[:, 0].copy())
    for i in range(1, lo.shape[1]):
        p = disc_add(disc_mul(p, s), (cc[:, i] + 0j, cr[:, i]))
    return p


def poly_abs_bound(coef: tuple, w: np.ndarray) -> np.ndarray:
    """``sum_i max|c_i| w^i``: a bound on ``|poly(s)|`` for ``|s| <= w``."""
    lo, hi = coef
    a = np.maximum(np.abs(np.atleast_2d(lo)), np.abs(np.atleast_2d(hi)))
    out = np.zeros(np.shape(w))
    for i in range(a.shape[1]):
        out = out * w + a[:, i]
    return out


def delay_disc(w_lo: np.ndarray, w_hi: np.ndarray, tau_lo: np.ndarray, tau_hi: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Disc enclosing ``exp(-j omega tau)`` for ``omega in [w_lo, w_hi]``, ``tau in [tau_lo, tau_hi]`` (>= 0).

    The phase ``omega tau`` is in ``[w_lo tau_lo, w_hi tau_hi]``; around its
    midpoint ``m`` with half-width ``h``, ``|exp(-j phi) - exp(-j m)| <= 2 sin(min(h, pi) / 2)``.

    Examples
    --------
    >>> c, r = delay_disc(np.array([1.0]), np.array([1.0]), np.array([0.5]), np.array([0.5]))
    >>> bool(abs(c[0] - np.exp(-0.5j)) < 1e-15), float(r[0])
    (True, 0.0)
    """
    a, b = w_lo * tau_lo, w_hi * tau_hi
    m, h = 0.5 * (a + b), 0.5 * (b - a)
    return np.exp(-1j * m), 2.0 * np.sin(0.5 * np.minimum(h, np.pi))

