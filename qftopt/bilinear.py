"""The bilinear closed-loop bound ``|(alpha + beta L) / (1 + delta L)| <= W`` (spec kind ``"bilinear"``).

Sequential MIMO loop closing reduces loop ``k`` to a SISO problem on its
equivalent plant ``p_e`` (the loop ``L = p_e g_k``), and every element of the
MIMO closed loop becomes a bilinear function of ``L``::

    s_ij = (alpha + beta L) / (1 + L)            (exact, the other loops known)

with complex ``alpha, beta`` per frequency and plant. For loops not designed
yet, the unknown phase of a coupling term is covered conservatively::

    (|alpha| + |beta| |L|) / |1 + L| <= W         (worst_phase=True)

which is the maximum over an unknown phase ``phi`` of
``|alpha + exp(j phi) beta L| / |1 + L|``.

The denominator may be general, ``1 + delta L`` with ``delta`` complex per
frequency and plant (the coefficients callable then returns ``(alpha, beta,
delta)``): the Yaniv-Horowitz covering of the loops closed first, from row
``k`` of ``(P^-1 + G) S = P^-1``, has the denominator ``pi_kk + g_k = pi_kk (1 +
delta L)`` with ``L = p_e g_k`` and ``delta = 1 / (p_e pi_kk)``. Without
``delta`` (a 2-tuple) it is ``1 + L``, computed exactly as before.

The standard closed-loop bounds are special cases: ``alpha = 1, beta = 0`` is
:class:`~qftopt.specs.Sensitivity`, ``alpha = 0, beta = 1`` is
:class:`~qftopt.specs.RobustStability` and ``alpha = P, beta = 0`` is
:class:`~qftopt.specs.InputDisturbance`.

In the log domain (``u = |L|``, ``ph = arg L``, ``A = |alpha|``, ``B = |beta|``,
``psi = arg beta - arg alpha``)::

    |N|^2 = (A + B u cos(ph + psi))^2 + (B u sin(ph + psi))^2     (exact)
    |N|^2 = (A + B u)^2                                             (worst_phase)

and ``|1 + delta L|^2`` is the exact ``|N|^2`` with ``alpha = 1, beta = delta``
(:func:`denominator_sq`, without the floor: ``1 + delta L = 0`` is an infinite
margin, as ``1 + L = 0``). Each is a sum of squares, never negative by rounding; a floor of ``1e-20 (A^2 + B^2
u^2) + 1e-300`` (below the rounding of any nonzero ``|N|^2``) keeps
``log |N|^2`` finite where ``N = 0`` exactly. The same formulas serve numpy and
CasADi (an ``ops`` namespace, as in :mod:`qftopt.problem`).

At a fixed nominal phase ``phi`` of the Nichols chart (a template point
``L_k = g r_k exp(j (phi + psi_k))``) the spec is the quadratic inequality
``a2 g^2 + a1 g + a0 <= 0`` (:func:`bilinear_quadratic`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np

from .exceptions import SpecError
from .specs import ClosedLoopBound, _band_text, _broadcast_inputs, db

__all__ = ["BilinearBound", "WeightedSensitivity", "BilinearRows", "numerator_sq", "numerator_sq_derivatives", "denominator_sq",
           "denominator_sq_derivatives", "bilinear_closed_loop_db", "bilinear_quadratic", "FLOOR_REL", "FLOOR_ABS"]

DB = 20.0 / math.log(10.0)
#: Relative floor of ``|N|^2`` (times ``A^2 + B^2 u^2``): below the rounding of any nonzero value.
FLOOR_REL = 1e-20
#: Absolute floor of ``|N|^2`` (``alpha = beta = 0``).
FLOOR_ABS = 1e-300


@dataclass(frozen=True, eq=False)
class BilinearRows:
    """The coefficients of a :class:`BilinearBound` on a set of (frequency, plant) points, in the
    forms the formulas use: ``A = |alpha|``, ``B = |beta|``, ``cos psi``, ``sin psi`` with
    ``psi = arg beta - arg alpha`` (0 where either vanishes); with a general denominator
    ``1 + delta L`` also ``D = |delta|``, ``cos chi``, ``sin chi`` with ``chi = arg delta`` (0 where
    ``delta = 0``). ``delta is None`` is the denominator ``1 + L`` (``D, cchi, schi`` are ``None``).

    Examples
    --------
    >>> r = BilinearRows(np.array([[1j]]), np.array([[2.0 + 0j]]), False)
    >>> float(r.A[0, 0]), float(r.B[0, 0]), round(float(r.spsi[0, 0]), 12), r.delta is None
    (1.0, 2.0, -1.0, True)
    >>> r = BilinearRows(np.array([[1.0]]), np.array([[0.0]]), False, np.array([[-0.5j]]))
    >>> float(r.D[0, 0]), abs(round(float(r.cchi[0, 0]), 12)), round(float(r.schi[0, 0]), 12)
    (0.5, 0.0, -1.0)
    """

    alpha: np.ndarray
    beta: np.ndarray
    worst_phase: bool = False
    delta: np.ndarray | None = None

    def __post_init__(self) -> None:
        a = np.asarray(self.alpha, dtype=complex)
        b = np.asarray(self.beta, dtype=complex)
        if self.delta is None:
            a, b = np.broadcast_arrays(a, b)
        else:
            a, b, dl = np.broadcast_arrays(a, b, np.asarray(self.delta, dtype=complex))
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "beta", b)
        A, B = np.abs(a), np.abs(b)
        rot = np.where((A > 0) & (B > 0), b * np.conj(a), 1.0 + 0j)
        rot = rot / np.where(np.abs(rot) > 0, np.abs(rot), 1.0)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "cpsi", rot.real)
        object.__setattr__(self, "spsi", rot.imag)
        if self.delta is None:
            D = cchi = schi = None
        else:
            object.__setattr__(self, "delta", dl)
            D = np.abs(dl)
            u = np.where(D > 0, dl / np.where(D > 0, D, 1.0), 1.0 + 0j)
            cchi, schi = u.real, u.imag
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "cchi", cchi)
        object.__setattr__(self, "schi", schi)

    def take(self, rows: Any, cols: Any = None) -> "BilinearRows":
        """The rows ``rows`` (and plant columns ``cols``)."""
        a, b = self.alpha[rows], self.beta[rows]
        d = None if self.delta is None else self.delta[rows]
        if cols is not None:
            c = np.asarray(cols, dtype=int)
            a, b = a[:, c], b[:, c]
            d = None if d is None else d[:, c]
        return BilinearRows(a, b, self.worst_phase, d)

    def points(self, fi: Any, pi: Any) -> "BilinearRows":
        """The points ``(fi[j], pi[j])`` as 1-D rows."""
        return BilinearRows(self.alpha[fi, pi], self.beta[fi, pi], self.worst_phase,
                            None if self.delta is None else self.delta[fi, pi])


def numerator_sq(ops: Any, A: Any, B: Any, cpsi: Any, spsi: Any, u: Any, c: Any, s: Any,
                 worst_phase: bool) -> Any:
    """``|alpha + beta L|^2`` (exact) or ``(|alpha| + |beta| |L|)^2`` (``worst_phase``), floored.

    ``u = |L|``, ``c, s = cos, sin(arg L)``; ``A, B, cpsi, spsi`` as in :class:`BilinearRows`.
    ``ops`` is unused (the formula is polynomial) but kept for symmetry with the CasADi callers.

    Examples
    --------
    >>> float(numerator_sq(np, 1.0, 1.0, 1.0, 0.0, 1.0, -1.0, 0.0, False)) < 1e-19   # 1 + L = 0
    True
    >>> float(numerator_sq(np, 1.0, 1.0, 1.0, 0.0, 1.0, -1.0, 0.0, True))           # (1 + 1)^2
    4.0
    """
    v = B * u
    floor = FLOOR_REL * (A * A + v * v) + FLOOR_ABS
    if worst_phase:
        t = A + v
        return t * t + floor
    ct = c * cpsi - s * spsi
    st = s * cpsi + c * spsi
    re = A + v * ct
    im = v * st
    return re * re + im * im + floor


def numerator_sq_derivatives(A: np.ndarray, B: np.ndarray, cpsi: np.ndarray, spsi: np.ndarray, u: np.ndarray,
                             c: np.ndarray, s: np.ndarray, worst_phase: bool
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(n2, d n2 / d ln|G|, d n2 / d arg G)`` of :func:`numerator_sq` (numpy; ``d u/d ln|G| = u``,
    ``d arg L / d arg G = 1``).

    Examples
    --------
    >>> n2, dl, dp = numerator_sq_derivatives(*(np.array([x]) for x in (0.0, 1.0, 1.0, 0.0, 2.0, 1.0, 0.0)), False)
    >>> float(n2[0]), float(dl[0]), abs(float(dp[0]))     # |L|^2 = 4: d/dln|G| = 2 |L|^2
    (4.0, 8.0, 0.0)
    """
    v = B * u
    floor = FLOOR_REL * (A * A + v * v) + FLOOR_ABS
    dfloor = 2.0 * FLOOR_REL * v * v
    if worst_phase:
        t = A + v
        return t * t + floor, 2.0 * t * v + dfloor, np.zeros(np.shape(t))
    ct = c * cpsi - s * spsi
    st = s * cpsi + c * spsi
    re = A + v * ct
    im = v * st
    n2 = re * re + im * im + floor
    return n2, 2.0 * v * (A * ct + v) + dfloor, -2.0 * v * A * st


def denominator_sq(ops: Any, D: Any, cchi: Any, schi: Any, u: Any, c: Any, s: Any) -> Any:
    """``|1 + delta L|^2`` (no floor: an exact zero gives an infinite margin, as ``1 + L = 0``).

    ``u = |L|``, ``c, s = cos, sin(arg L)``; ``D, cchi, schi`` as in :class:`BilinearRows`
    (``D = |delta|``, ``chi = arg delta``). ``ops`` is unused (kept for the CasADi callers).

    Examples
    --------
    >>> float(denominator_sq(np, 0.5, 1.0, 0.0, 2.0, -1.0, 0.0))          # 1 + 0.5 (-2) = 0
    0.0
    >>> round(float(denominator_sq(np, 2.0, 0.0, 1.0, 1.0, 1.0, 0.0)), 12)  # |1 + 2j|^2
    5.0
    """
    v = D * u
    ct = c * cchi - s * schi
    st = s * cchi + c * schi
    re = 1.0 + v * ct
    im = v * st
    return re * re + im * im


def denominator_sq_derivatives(D: np.ndarray, cchi: np.ndarray, schi: np.ndarray, u: np.ndarray, c: np.ndarray,
                               s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(d2, d d2 / d ln|G|, d d2 / d arg G)`` of :func:`denominator_sq` (numpy).

    With ``v = |delta||L|`` and ``theta = arg L + arg delta``, ``d2 = 1 + 2 v cos theta + v^2``:
    ``d d2/d ln|G| = 2 v (cos theta + v)``, ``d d2/d arg G = -2 v sin theta``.

    Examples
    --------
    >>> d2, dl, dp = denominator_sq_derivatives(*(np.array([x]) for x in (2.0, 0.0, 1.0, 1.0, 1.0, 0.0)))
    >>> round(float(d2[0]), 12), round(float(dl[0]), 12), round(float(dp[0]), 12)    # 1 + 2j: 1 + 4, 8, -4
    (5.0, 8.0, -4.0)
    """
    v = D * u
    ct = c * cchi - s * schi
    st = s * cchi + c * schi
    re = 1.0 + v * ct
    im = v * st
    return re * re + im * im, 2.0 * v * (ct + v), -2.0 * v * st


def bilinear_closed_loop_db(ops: Any, lg: Any, pg: Any, lp: Any, pp: Any, A: Any, B: Any, cpsi: Any, spsi: Any,
                            worst_phase: bool, D: Any = None, cchi: Any = None, schi: Any = None) -> Any:
    """``20 log10 |N / (1 + L)|`` (or ``|N / (1 + delta L)|`` given ``D, cchi, schi``) from ``ln|G|, arg G,
    ln|P|, arg P`` and the coefficients (vectorized; ``ops`` numpy or a CasADi namespace), the
    bilinear counterpart of :func:`qftopt.problem.closed_loop_db`.

    Examples
    --------
    >>> round(float(bilinear_closed_loop_db(np, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, False)), 6)  # |1/(1+1)|
    -6.0206
    >>> round(float(bilinear_closed_loop_db(np, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, False, 3.0, 1.0, 0.0)), 6)
    -12.0412
    """
    l = lg + lp
    ph = pg + pp
    u = ops.exp(l)
    c = ops.cos(ph)
    s = ops.sin(ph)
    d = (u + c) * (u + c) + s * s if D is None else denominator_sq(ops, D, cchi, schi, u, c, s)
    n2 = numerator_sq(ops, A, B, cpsi, spsi, u, c, s, worst_phase)
    return (0.5 * DB) * (ops.log(n2) - ops.log(d))


def bilinear_quadratic(alpha: Any, beta: Any, W: Any, r: Any, phase: Any, worst_phase: bool = False,
                       delta: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients ``(a2, a1, a0)`` of the spec at a fixed nominal phase on the Nichols chart.

    With ``L = g r exp(j phase)`` (``g = |L0|`` the nominal loop magnitude, ``r = |P_k/P_0|``,
    ``phase = phi + psi_k`` the phase of ``L_k``), ``|N|^2 - W^2 |1 + delta L|^2 = a2 g^2 + a1 g + a0``:

    * exact: ``a2 = (|beta|^2 - W^2 |delta|^2) r^2``,
      ``a1 = 2 r (Re(conj(alpha) beta e^{j phase}) - W^2 Re(delta e^{j phase}))``, ``a0 = |alpha|^2 - W^2``;
    * ``worst_phase``: the same with ``Re(conj(alpha) beta e^{j phase})`` replaced by ``|alpha| |beta|``.

    ``delta=None`` is ``delta = 1`` (``Re(e^{j phase}) = cos phase``). ``g`` is forbidden where
    ``a2 g^2 + a1 g + a0 > 0``.

    Examples
    --------
    >>> a2, a1, a0 = bilinear_quadratic(1.0, 0.0, 2.0, 1.0, np.pi)   # |1/(1+L)| <= 2 on the negative axis
    >>> float(a2), float(a1), float(a0)                                  # -4 g^2 + 8 g - 3: forbidden for g in (0.5, 1.5)
    (-4.0, 8.0, -3.0)
    >>> a2, a1, a0 = bilinear_quadratic(1.0, 0.0, 2.0, 1.0, np.pi, delta=0.5)   # |1/(1 + L/2)| <= 2
    >>> float(a2), float(a1), float(a0)                                          # forbidden for g in (1, 3)
    (-1.0, 4.0, -3.0)
    """
    a = np.asarray(alpha, dtype=complex)
    b = np.asarray(beta, dtype=complex)
    W2 = np.asarray(W, dtype=float) ** 2
    r = np.asarray(r, dtype=float)
    ph = np.asarray(phase, dtype=float)
    cross = np.abs(a) * np.abs(b) if worst_phase else np.real(np.conj(a) * b * np.exp(1j * ph))
    if delta is None:
        a2 = (np.abs(b) ** 2 - W2) * r * r
        a1 = 2.0 * r * (cross - W2 * np.cos(ph))
    else:
        dl = np.asarray(delta, dtype=complex)
        a2 = (np.abs(b) ** 2 - W2 * np.abs(dl) ** 2) * r * r
        a1 = 2.0 * r * (cross - W2 * np.real(dl * np.exp(1j * ph)))
    a0 = np.abs(a) ** 2 - W2
    return np.broadcast_arrays(a2, a1, a0)


class BilinearBound(ClosedLoopBound):
    """``|(alpha + beta L) / (1 + L)| <= W`` (exact), or ``(|alpha| + |beta| |L|) / |1 + L| <= W``
    with ``worst_phase=True``: an element of a MIMO closed loop seen from one loop. The
    denominator is ``1 + delta L`` when the coefficients include ``delta``.

    Parameters
    ----------
    bound : float, array_like or control.TransferFunction
        ``W`` (linear; a scalar, an array over ``omega`` or a transfer function, growing weights
        such as ``control.tf([0.01, 0], [1])`` included).
    coefficients : callable
        ``coefficients(omega) -> (alpha, beta)`` or ``-> (alpha, beta, delta)``: complex arrays of
        shape ``(n_omega, n_plants)`` for the plant columns of the template set the spec is used
        with (a single column broadcasts over every plant; scalars broadcast too). ``delta``
        makes the denominator ``1 + delta L`` (without it, ``1 + L``).
    omega : array_like, optional
        Band of the spec (see :class:`~qftopt.specs.Spec`).
    worst_phase : bool
        Cover an unknown phase between the two terms (conservative).
    label : str
        Name of the element in descriptions and errors (``"s_12"``).

    Notes
    -----
    Supported by every SISO engine: the constraint pool and its gradients
    (:mod:`qftopt.problem`), both synthesis backends, the global phase, the
    Nichols bounds and the SISO :func:`qftopt.verify` margins. The verification
    does not analyse its limits ``omega -> 0, inf`` (the coefficients are a
    callable, not rational functions): a band-less spec is checked on the
    verification grid only; nor does the structural-limit analysis of synthesis
    (:func:`qftopt.limits.structural_violations`) consider it. Coefficients with a
    column per sampled plant exist for those plants only: the worst-case search of
    :func:`qftopt.verify` over a parameter box skips the spec (a note says so).

    Examples
    --------
    >>> spec = BilinearBound(2.0, lambda w: (np.ones((np.size(w), 1)), np.zeros((np.size(w), 1))), label="s_11")
    >>> spec.margin_db([1.0], [[1.0]]).round(3).item()          # the Sensitivity of L = 1: |S| = 0.5
    -12.041
    >>> spec.describe()
    'bilinear: |s_11| = |(alpha + beta L)/(1+L)| <= 2 (all omega)'
    >>> half = BilinearBound(2.0, lambda w: (1.0, 0.0, 0.5 * np.ones((np.size(w), 1))))
    >>> half.margin_db([1.0], [[2.0]]).round(3).item()          # |1/(1 + L/2)| = 0.5 at L = 2
    -12.041
    """

    kind: ClassVar[str] = "bilinear"
    numerator: ClassVar[str] = "AB"

    def __init__(self, bound: Any, coefficients: Callable[[np.ndarray], tuple], omega: Any = None, *,
                 worst_phase: bool = False, label: str = "s_ij"):
        if not callable(coefficients):
            raise SpecError(f"bilinear ({label}): coefficients must be a callable omega -> (alpha, beta[, delta]), "
                            f"got {type(coefficients).__name__}")
        object.__setattr__(self, "coefficients", coefficients)
        object.__setattr__(self, "worst_phase", bool(worst_phase))
        object.__setattr__(self, "label", str(label))
        super().__init__(bound, omega)

    # -- coefficients ----------------------------------------------------------------
    def coefficients_at(self, omega: Any, n_plants: int | None = None, *, with_delta: bool = False) -> tuple:
        """``(alpha, beta)`` at ``omega``, validated: complex, finite, shape ``(n_omega, n_plants)``;
        with ``with_delta=True`` ``(alpha, beta, delta)``, ``delta`` ``None`` when the callable
        returns no denominator coefficient (the denominator ``1 + L``).

        Raises
        ------
        SpecError
            The callable fails, returns arrays of the wrong shape (or plant count), or a
            non-finite value (naming the spec's label and the frequency).

        Examples
        --------
        >>> spec = BilinearBound(1.0, lambda w: (1.0, np.zeros((np.size(w), 3))))
        >>> [x.shape for x in spec.coefficients_at([1.0, 2.0], 3)]
        [(2, 3), (2, 3)]
        >>> spec.coefficients_at([1.0, 2.0], 3, with_delta=True)[2] is None
        True
        """
        om = np.atleast_1d(np.asarray(omega, dtype=float)).ravel()
        what = f"bilinear ({self.label})"
        try:
            out = self.coefficients(om)
            n_out = len(out)
            if n_out not in (2, 3):
                raise ValueError(f"got {n_out} values")
            alpha, beta = out[0], out[1]
            delta = out[2] if n_out == 3 else None
        except SpecError:
            raise
        except (TypeError, ValueError) as exc:
            raise SpecError(f"{what}: coefficients(omega) must return (alpha, beta) or (alpha, beta, delta): "
                            f"{exc}") from exc
        names = ("alpha", "beta") if delta is None else ("alpha", "beta", "delta")
        try:
            xs = [np.asarray(x, dtype=complex) for x in ((alpha, beta) if delta is None else (alpha, beta, delta))]
        except (TypeError, ValueError) as exc:
            raise SpecError(f"{what}: {', '.join(names)} must be complex arrays: {exc}") from exc
        for name, x in zip(names, xs):
            if x.ndim > 2 or (x.ndim >= 1 and x.shape[0] not in (1, om.size)):
                raise SpecError(f"{what}: {name} has shape {x.shape}, expected ({om.size}, n_plants) "
                                f"for {om.size} frequencies")
        xs = [x.reshape(x.shape + (1,) * (2 - x.ndim)) if x.ndim < 2 else x for x in xs]
        try:
            xs = np.broadcast_arrays(*xs)
        except ValueError:
            shapes = " and ".join(f"{n} {x.shape}" for n, x in zip(names, xs))
            raise SpecError(f"{what}: {shapes} do not have the same plant columns") from None
        cols = xs[0].shape[1]
        if n_plants is not None and cols not in (1, n_plants):
            raise SpecError(f"{what}: the coefficients have {cols} plant columns but the family has {n_plants} "
                            "plants (the coefficients belong to the template set they were made for)")
        shape = (om.size, cols if n_plants is None else n_plants)
        xs = [np.broadcast_to(x, shape) for x in xs]
        bad = ~np.logical_and.reduce([np.isfinite(x) for x in xs])
        if np.any(bad):
            i, k = np.argwhere(bad)[0]
            raise SpecError(f"{what}: {' or '.join(names) if len(names) == 2 else 'alpha, beta or delta'} "
                            f"is not finite at omega = {om[i]:g} rad/s (plant {k})")
        a, b = np.array(xs[0]), np.array(xs[1])
        if not with_delta:
            return a, b
        return a, b, None if delta is None else np.array(xs[2])

    def rows(self, omega: Any, n_plants: int | None = None) -> BilinearRows:
        """:class:`BilinearRows` at ``omega`` (validated as :meth:`coefficients_at`; ``delta`` included)."""
        a, b, d = self.coefficients_at(omega, n_plants, with_delta=True)
        return BilinearRows(a, b, self.worst_phase, d)

    def has_delta(self) -> bool:
        """Whether the denominator is a general ``1 + delta L`` (the callable returns 3 values;
        probed at ``omega = 1``).

        Examples
        --------
        >>> BilinearBound(1.0, lambda w: (1.0, 0.0)).has_delta()
        False
        """
        try:
            return len(self.coefficients(np.array([1.0]))) == 3
        except Exception:       # the probe only names the form; errors are reported where it is used
            return False

    # -- evaluation --------------------------------------------------------------------
    def numerator_value(self, L: Any, P: Any, G: Any) -> Any:
        raise SpecError(f"bilinear ({self.label}): the numerator alpha + beta L needs the frequencies "
                        "(use closed_loop or margin_db)")

    def closed_loop(self, omega: Any, loop: Any, plant: Any = None, controller: Any = None) -> np.ndarray:
        """``|alpha + beta L| / |1 + delta L|`` (or ``(|alpha| + |beta||L|)/|1 + delta L|``; ``delta = 1``
        without it), shape (n_omega, n_plants).

        Examples
        --------
        >>> spec = BilinearBound(1.0, lambda w: (0.0, np.ones((np.size(w), 1))))
        >>> float(spec.closed_loop([1.0], [[1.0]])[0, 0])      # |L/(1+L)| at L = 1
        0.5
        """
        om, L, _, _ = _broadcast_inputs(omega, loop, None, None)
        a, b, dl = self.coefficients_at(om, L.shape[1], with_delta=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            N = np.abs(a) + np.abs(b) * np.abs(L) if self.worst_phase else np.abs(a + b * L)
            return N / np.abs(1.0 + L) if dl is None else N / np.abs(1.0 + dl * L)

    def margin_db(self, omega: Any, loop: Any, plant: Any = None, controller: Any = None,
                  prefilter: Any = None) -> np.ndarray:
        """Margin ``20 log10(|N/(1 + delta L)| / W)`` in dB, shape (n_omega, n_plants) (``N = 0``: a
        finite, very negative margin; a zero denominator: ``+inf``).

        Examples
        --------
        >>> spec = BilinearBound(1.0, lambda w: (np.ones((np.size(w), 1)), np.ones((np.size(w), 1))))
        >>> float(spec.margin_db([1.0], [[3.0]])[0, 0])        # |(1 + 3)/(1 + 3)| = 1 = W
        0.0
        """
        om, L, _, _ = _broadcast_inputs(omega, loop, None, None)
        r = self.rows(om, L.shape[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.abs(L)
            c = np.where(u > 0, L.real / np.where(u > 0, u, 1.0), 1.0)
            s = np.where(u > 0, L.imag / np.where(u > 0, u, 1.0), 0.0)
            n2 = numerator_sq(np, r.A, r.B, r.cpsi, r.spsi, u, c, s, self.worst_phase)
            d = (u + c) ** 2 + s ** 2 if r.delta is None else denominator_sq(np, r.D, r.cchi, r.schi, u, c, s)
            out = 0.5 * DB * (np.log(n2) - np.log(d)) - db(self.weight(om))[:, None]
        return np.where(np.isnan(out), np.inf, out)

    def phase_free_margin_db(self, omega: Any, loop: Any) -> np.ndarray:
        """The margin's supremum over every phase of ``L`` (and of ``beta L`` against ``alpha``),
        ``20 log10((|alpha| + |beta||L|) / ||delta||L| - 1| / W)``: what the verification uses where a
        delay makes the phase of ``L`` unknown (above its phase-free frequency).

        Notes
        -----
        Over the phases, ``|alpha + beta L| <= |alpha| + |beta||L|`` (equality when ``beta L`` is in
        phase with ``alpha``) and ``|1 + delta L| >= ||delta||L| - 1|`` (equality when ``delta L`` is
        real, of the sign that cancels): with both phases free the two extremes are reached
        together, so the ratio of the bounds is the supremum (``delta = 1`` without it;
        ``|delta||L| = 1``: ``+inf``).

        Examples
        --------
        >>> spec = BilinearBound(1.0, lambda w: (np.ones((np.size(w), 1)), np.ones((np.size(w), 1))))
        >>> round(float(spec.phase_free_margin_db([1.0], [[3.0j]])[0, 0]), 4)     # (1 + 3)/(3 - 1) = 2
        6.0206
        """
        om, L, _, _ = _broadcast_inputs(omega, loop, None, None)
        a, b, dl = self.coefficients_at(om, L.shape[1], with_delta=True)
        u = np.abs(L)
        with np.errstate(divide="ignore", invalid="ignore"):
            den = np.abs(u - 1.0) if dl is None else np.abs(np.abs(dl) * u - 1.0)
            out = db((np.abs(a) + np.abs(b) * u) / den) - db(self.weight(om))[:, None]
        return np.where(np.isnan(out), np.inf, out)

    def describe(self) -> str:
        w = self.bound
        wtxt = f"{w.value:g}" if w.kind == "scalar" else ("W(s)" if w.kind == "tf" else "W(omega)")
        band = "all omega" if self.omega is None else _band_text(self.omega)
        den = "1+delta L" if self.has_delta() else "1+L"
        form = f"(|alpha| + |beta||L|)/|{den}|" if self.worst_phase else f"|(alpha + beta L)/({den})|"
        return f"bilinear: |{self.label}| = {form} <= {wtxt} ({band})"

    def to_dict(self) -> dict:
        d = ClosedLoopBound.to_dict(self)
        d["label"] = self.label
        d["worst_phase"] = self.worst_phase
        return d


class WeightedSensitivity(BilinearBound):
    """``|alpha| / |1 + L| <= W``: a sensitivity bound with a per-plant (and per-frequency) factor, the
    :class:`BilinearBound` with ``beta = 0`` and no ``delta``.

    The synthesis engines impose it as a :class:`~qftopt.specs.Sensitivity` row with the per-plant
    weight ``W / |alpha_k|`` (the numerator ``"1"`` path, as :class:`~qftopt.specs.TrackingError`'s
    rows), the Nichols bounds, the verification margins and the limits treat it as the bilinear bound
    it is (``bilinear_like``). The covering rows of a MIMO loop closed first are of this form.

    Examples
    --------
    >>> spec = WeightedSensitivity(2.0, lambda w: (np.full((np.size(w), 2), 0.5 + 0j), np.zeros((np.size(w), 2))),
    ...                            label="s_11")
    >>> spec.numerator, float(spec.closed_loop([1.0], [[1.0, 3.0]])[0, 1])
    ('1', 0.125)
    """

    kind = "weighted_sensitivity"
    numerator = "1"
    bilinear_like = True

    def coefficients_at(self, omega: Any, n_plants: int | None = None, *, with_delta: bool = False) -> tuple:
        out = super().coefficients_at(omega, n_plants, with_delta=with_delta)
        if np.any(out[1] != 0) or (with_delta and out[2] is not None):
            raise SpecError(f"{self.label}: a WeightedSensitivity has beta = 0 and no delta")
        return out
