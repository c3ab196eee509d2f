"""Batched MIMO closed-loop matrices of a diagonal controller, and the element margins of specs.

For plant matrices ``P`` of shape ``(n_omega, n_plants, n, n)`` and a diagonal controller
``G = diag(g_1, ..., g_n)`` given by its diagonal ``(n_omega, n)`` (one row per frequency), the
loop ``u = G (r - y)``, ``y = P u + d`` has

* ``S = (I + P G)^-1`` (output sensitivity, ``d -> y``),
* ``T = S P G = I - S`` (complementary sensitivity, ``r -> y``; computed as ``(I + P G)^-1 P G``,
  not as ``I - S``, so that a small ``T`` keeps its relative accuracy),
* ``P S`` (the numerator ``P`` of SISO input disturbance; element-wise as the design notes
  define it), ``G S`` (control effort, ``r -> u``) and, with a diagonal prefilter
  ``F = diag(f_i)``, ``T F``.

Both ``S`` and ``T`` come from one batched :func:`numpy.linalg.solve` of ``I + P G`` with the
right-hand side ``[I, P G]``.

A spec names its element ``(i, j)`` (1-based, as ``s_ij``) and its closed-loop matrix through
its numerator, as in SISO (:data:`qftopt.specs._MATRIX_NAME`): ``"1"`` -> ``S``
(:class:`~qftopt.specs.Sensitivity`), ``"L"`` -> ``T`` (:class:`~qftopt.specs.RobustStability`,
:class:`~qftopt.specs.NoiseRejection`), ``"P"`` -> ``P S``
(:class:`~qftopt.specs.InputDisturbance`), ``"G"`` -> ``G S``
(:class:`~qftopt.specs.ControlEffort`). :class:`~qftopt.specs.Tracking` applies to a diagonal
element ``(T F)_ii`` (without a prefilter: the spread of ``|T_ii|`` over the plants, as in
SISO) and :class:`~qftopt.specs.TrackingError` to ``|1 - (T F)_ii|`` (without a prefilter:
``|T_ii / T_ii,0 - 1|`` against the nominal plant, as in SISO); on an off-diagonal element both
are a :class:`~qftopt.exceptions.SpecError` (a cross-coupling bound is a ``RobustStability`` on
``T_ij``).

A spec without ``element`` is an error on an ``n x n`` plant with ``n > 1`` (say which element it
bounds); on a 1 x 1 matrix it is element ``(1, 1)``, so that a 1 x 1 matrix plant is exactly the
SISO problem.

Margins follow :meth:`qftopt.specs.Spec.margin_db`: ``20 log10(|x| / W)`` in dB, negative = met,
``+inf`` where undefined (a singular ``I + P G``).

Examples
--------
>>> P = np.array([[[[2.0, 1.0], [0.0, 1.0]]]], dtype=complex)      # one frequency, one plant
>>> G = np.array([[1.0, 3.0]], dtype=complex)
>>> cl = closed_loop(P, G)
>>> np.round(cl.S[0, 0].real, 4).tolist()
[[0.3333, -0.25], [0.0, 0.25]]
>>> bool(np.allclose(cl.S + cl.T, np.eye(2)))
True
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import InputError, SpecError

__all__ = ["ClosedLoop", "closed_loop", "loop_matrix", "element_response", "element_of", "element_values",
           "element_margins", "MATRICES"]

MATRICES = ("S", "T", "PS", "GS", "TF")
"""The closed-loop matrices :func:`element_response` knows."""

_NUMERATOR_MATRIX = {"1": "S", "L": "T", "P": "PS", "G": "GS"}


def _as_arrays(P: Any, G: Any, F: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``P`` as (n_w, n_p, n, n), ``G`` (and ``F``) as (n_w, 1, n) complex, shapes checked."""
    P = np.asarray(P, dtype=complex)
    if P.ndim != 4 or P.shape[2] != P.shape[3]:
        raise InputError(f"plant responses must have shape (n_omega, n_plants, n, n), got {P.shape}")
    n_w, _, n, _ = P.shape

    def diag(X: Any, what: str) -> np.ndarray:
        X = np.asarray(X, dtype=complex)
        if X.ndim == 1 and n_w == 1 and X.size == n:
            X = X[None, :]
        if X.ndim == 2:
            X = X[:, None, :]
        if X.ndim != 3 or X.shape[0] != n_w or X.shape[2] != n:
            raise InputError(f"{what} responses must have shape (n_omega, n) = ({n_w}, {n}) (the diagonal, one "
                             f"row per frequency), got {X.shape}")
        return X

    return P, diag(G, "controller"), None if F is None else diag(F, "prefilter")


def loop_matrix(P: Any, G: Any) -> np.ndarray:
    """The loop matrix ``P G`` of a diagonal controller (column ``j`` of ``P`` times ``g_j``).

    Examples
    --------
    >>> loop_matrix(np.ones((1, 1, 2, 2)), np.array([[1.0, 2.0]])).real[0, 0].tolist()
    [[1.0, 2.0], [1.0, 2.0]]
    """
    P, Gd, _ = _as_arrays(P, G)
    return P * Gd[:, :, None, :]


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The closed-loop matrices of a batch of plants with one diagonal controller.

    Attributes
    ----------
    P : ndarray, shape (n_omega, n_plants, n, n)
    G, F : ndarray, shape (n_omega, 1, n)
        Diagonals of the controller and of the prefilter (``F`` None without one).
    S, T : ndarray, shape (n_omega, n_plants, n, n)
        ``(I + P G)^-1`` and ``(I + P G)^-1 P G``; NaN where ``I + P G`` is singular.
    singular : ndarray of bool, shape (n_omega, n_plants)
        Where ``I + P G`` is (numerically) singular.
    """

    P: np.ndarray
    G: np.ndarray
    F: np.ndarray | None
    S: np.ndarray
    T: np.ndarray
    singular: np.ndarray

    @property
    def n(self) -> int:
        return self.P.shape[-1]

    @property
    def PS(self) -> np.ndarray:
        """``P S`` (plant input disturbance to output, as the SISO ``P/(1+L)``)."""
        return self.P @ self.S

    @property
    def GS(self) -> np.ndarray:
        """``G S`` (reference to plant input): row ``i`` of ``S`` times ``g_i``."""
        return self.G[:, :, :, None] * self.S

    @property
    def TF(self) -> np.ndarray:
        """``T F`` (reference through the prefilter to output): column ``j`` of ``T`` times ``f_j``."""
        if self.F is None:
            raise InputError("T F needs a prefilter")
        return self.T * self.F[:, :, None, :]

    def matrix(self, name: str) -> np.ndarray:
        """One of :data:`MATRICES` by name."""
        if name not in MATRICES:
            raise InputError(f"unknown closed-loop matrix {name!r} (valid: {', '.join(MATRICES)})")
        return getattr(self, name)


def closed_loop(P: Any, G: Any, F: Any = None) -> ClosedLoop:
    """``S = (I + P G)^-1`` and ``T = S P G`` of every plant and frequency, batched.

    Parameters
    ----------
    P : array_like, shape (n_omega, n_plants, n, n)
        Plant matrices (:meth:`MatrixPlant.frequency_response`).
    G : array_like, shape (n_omega, n)
        The diagonal of the controller at the same frequencies.
    F : array_like, shape (n_omega, n), optional
        The diagonal of the prefilter.

    Returns
    -------
    ClosedLoop

    Examples
    --------
    >>> P = np.full((1, 1, 1, 1), 3.0 + 0j)
    >>> cl = closed_loop(P, np.array([[1.0]]))
    >>> complex(cl.S[0, 0, 0, 0]), complex(cl.T[0, 0, 0, 0])
    ((0.25+0j), (0.75+0j))
    """
    P, Gd, Fd = _as_arrays(P, G, F)
    n = P.shape[-1]
    L = P * Gd[:, :, None, :]
    eye = np.eye(n, dtype=complex)
    A = eye + L
    rhs = np.concatenate([np.broadcast_to(eye, L.shape), L], axis=-1)
    with np.errstate(all="ignore"):
        fin = np.all(np.isfinite(A), axis=(-2, -1))
        # singular to working precision: a NaN result there
        ok = fin.copy()
        if np.any(fin):
            Af = np.where(fin[..., None, None], A, eye)
            if n == 1:
                ok &= Af[..., 0, 0] != 0
            else:       # |det| against the product of the row norms (Hadamard's bound)
                det = np.abs(np.linalg.det(Af))
                ok &= det > 1e-14 * np.prod(np.linalg.norm(Af, axis=-1), axis=-1)
        Asafe = np.where(ok[..., None, None], A, eye)
        X = np.linalg.solve(Asafe, np.where(ok[..., None, None], rhs, 0.0))
    X = np.where(ok[..., None, None], X, np.nan)
    return ClosedLoop(P, Gd, Fd, X[..., :n], X[..., n:], ~ok)


def element_response(kind: str, P: Any, G: Any, i: int, j: int, F: Any = None) -> np.ndarray:
    """Element ``(i, j)`` (1-based) of the closed-loop matrix ``kind`` (``"S"``, ``"T"``, ``"PS"``,
    ``"GS"``, ``"TF"``), shape (n_omega, n_plants).

    Examples
    --------
    >>> P = np.array([[[[1.0, 1.0], [0.0, 1.0]]]], dtype=complex)
    >>> complex(element_response("S", P, np.array([[1.0, 1.0]]), 1, 2)[0, 0])
    (-0.25+0j)
    """
    cl = closed_loop(P, G, F)
    n = cl.n
    if not (1 <= i <= n and 1 <= j <= n):
        raise InputError(f"element ({i}, {j}) is outside the {n} x {n} closed loop")
    return cl.matrix(kind)[..., i - 1, j - 1]


def element_of(spec: Any, n: int, index: int | None = None) -> tuple[int, int]:
    """The 1-based element a spec bounds on an ``n x n`` loop (a spec without one: ``(1, 1)`` if
    ``n == 1``, else a SpecError; a tracking spec off the diagonal: a SpecError).

    Examples
    --------
    >>> from qftopt.specs import Sensitivity
    >>> element_of(Sensitivity(2.0, element=(2, 1)), 2), element_of(Sensitivity(2.0), 1)
    ((2, 1), (1, 1))
    """
    from ..specs import Tracking, TrackingError

    who = f"spec {index + 1} ({spec.kind})" if index is not None else f"{spec.kind}"
    el = getattr(spec, "element", None)
    if el is None:
        if n == 1:
            return (1, 1)
        raise SpecError(f"{who} has no element on a {n} x {n} plant matrix: give element = [i, j] (1-based, "
                        "e.g. [1, 1] for s_11) for each element it bounds")
    i, j = el
    if not (1 <= i <= n and 1 <= j <= n):
        raise SpecError(f"{who}: element ({i}, {j}) is outside the {n} x {n} plant matrix")
    if isinstance(spec, (Tracking, TrackingError)) and i != j:
        raise SpecError(f"{who}: tracking applies to a diagonal element (T F)_ii with a diagonal prefilter, "
                        f"not ({i}, {j}); bound a cross-coupling term with robust_stability on T_{i}{j}")
    return (i, j)


def _matrix_of(spec: Any) -> str:
    from ..specs import ClosedLoopBound, Tracking, TrackingError

    if isinstance(spec, (Tracking, TrackingError)):
        return "T"
    if isinstance(spec, ClosedLoopBound):
        return _NUMERATOR_MATRIX[spec.numerator]
    raise SpecError(f"{spec.kind}: no MIMO closed-loop element is defined for this spec kind")


def element_values(spec: Any, P: Any, G: Any, F: Any = None, *, cl: ClosedLoop | None = None) -> np.ndarray:
    """The complex values ``(n_omega, n_plants)`` of the element the spec bounds.

    ``Sensitivity`` -> ``S_ij``, ``RobustStability``/``NoiseRejection`` -> ``T_ij``,
    ``InputDisturbance`` -> ``(P S)_ij``, ``ControlEffort`` -> ``(G S)_ij``; ``Tracking`` and
    ``TrackingError`` -> ``(T F)_ii`` with a prefilter, ``T_ii`` without.

    Examples
    --------
    >>> from qftopt.specs import Sensitivity
    >>> P = np.full((1, 2, 1, 1), 1.0 + 0j)
    >>> element_values(Sensitivity(2.0), P, np.array([[1.0]])).real.tolist()
    [[0.5, 0.5]]
    """
    from ..specs import Tracking, TrackingError

    if cl is None:
        cl = closed_loop(P, G, F)
    i, j = element_of(spec, cl.n)
    name = _matrix_of(spec)
    if isinstance(spec, (Tracking, TrackingError)) and cl.F is not None:
        name = "TF"
    return cl.matrix(name)[..., i - 1, j - 1]


def element_margins(spec: Any, omega: Any, P: Any, G: Any, F: Any = None, *, nominal: int = 0,
                    cl: ClosedLoop | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Margins (dB) ``(n_omega, n_plants)`` of a spec on its element, with SISO's conventions.

    Returns ``(margin, t)``: ``t = 20 log10 |T_ii|`` for a tracking spread (a tracking spec without
    a prefilter), else None. ``+inf`` where undefined.

    * closed-loop bounds: ``20 log10(|x_ij| / W)``;
    * tracking with a prefilter: ``max(t_F - 20 log10|Tu|, 20 log10|Tl| - t_F)``,
      ``t_F = 20 log10 |(T F)_ii|``; without: ``max(t_max - t, t - t_min) - delta`` over the plants;
    * tracking error: ``20 log10(|1 - (T F)_ii| / e)``; without a prefilter
      ``20 log10(|T_ii / T_ii(nominal) - 1| / e)``.

    Examples
    --------
    >>> from qftopt.specs import Sensitivity
    >>> m, t = element_margins(Sensitivity(2.0), [1.0], np.full((1, 1, 1, 1), 1.0 + 0j), np.array([[1.0]]))
    >>> round(float(m[0, 0]), 3), t
    (-12.041, None)
    """
    from ..specs import Tracking, TrackingError, db

    om = np.atleast_1d(np.asarray(omega, dtype=float))
    if cl is None:
        cl = closed_loop(P, G, F)
    if cl.P.shape[0] != om.size:
        raise InputError(f"the responses have {cl.P.shape[0]} frequencies but omega has {om.size}")
    x = element_values(spec, None, None, cl=cl)
    t = None
    with np.errstate(all="ignore"):
        if isinstance(spec, TrackingError):
            if cl.F is not None:
                err = np.abs(1.0 - x)
            else:
                ref = x[:, nominal:nominal + 1]
                err = np.abs(x / ref - 1.0)
            m = db(err) - db(spec.weight(om))[:, None]
        elif isinstance(spec, Tracking):
            tt = db(x)
            tt = np.where(np.isnan(tt), np.inf, tt)
            if cl.F is None:
                delta = spec.delta_db(om)[:, None]
                m = np.maximum(np.max(tt, axis=1, keepdims=True) - tt, tt - np.min(tt, axis=1, keepdims=True)) - delta
                t = 20.0 * np.log10(np.abs(x))
            else:
                lo, hi = spec.tolerances(om)
                m = np.maximum(tt - db(hi)[:, None], db(lo)[:, None] - tt)
        else:
            m = db(x) - db(spec.weight(om))[:, None]
    return np.where(np.isnan(m), np.inf, m), t
