"""QFT specifications.

Every specification is a frozen value object with its own band (``omega``)
and a single evaluation function, :meth:`Spec.margin_db`, which returns the
margin in dB for given loop, plant and controller frequency responses:
negative means satisfied with room, positive means violated.  Verification,
the Nichols bounds and the synthesis constraints all derive from the same
definitions.

Closed-loop magnitude specs (``|N / (1 + L)| <= W``) share one structure,
:class:`ClosedLoopBound`, and differ only in the numerator ``N``:

==================  =====================  =========
spec                closed-loop function   numerator
==================  =====================  =========
RobustStability     ``|L / (1 + L)|``      ``L``
Sensitivity         ``|1 / (1 + L)|``      ``1``
InputDisturbance    ``|P / (1 + L)|``      ``P``
ControlEffort       ``|G / (1 + L)|``      ``G``
NoiseRejection      ``|L / (1 + L)|``      ``L``
==================  =====================  =========

:class:`Tracking` bounds the spread of the closed-loop magnitude over the
plant family, ``max_k |T_k| / min_k |T_k| <= |T_u| / |T_l|`` (the feedback part
of a two-degree-of-freedom design), and, when a prefilter is given, the
absolute tolerance ``|T_l| <= |F T_k| <= |T_u|``.
"""

from __future__ import annotations

import copy

from dataclasses import dataclass, field
from typing import Any, ClassVar, Sequence

import numpy as np

from .exceptions import SpecError

__all__ = [
    "Weight",
    "Spec",
    "check_elements",
    "ClosedLoopBound",
    "RobustStability",
    "Sensitivity",
    "InputDisturbance",
    "ControlEffort",
    "NoiseRejection",
    "Tracking",
    "TrackingError",
    "SPEC_KINDS",
    "db",
]


def db(x: Any) -> np.ndarray:
    """Magnitude in dB, ``20 log10 |x|``; ``-inf`` for zero (no warning).

    Examples
    --------
    >>> float(db(10.0))
    20.0
    """
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(x))


def _is_tf(obj: Any) -> bool:
    try:
        import control
    except ImportError:  # pragma: no cover - control is a hard dependency
        return False
    return isinstance(obj, (control.TransferFunction, control.StateSpace))


def _freqresp(sys: Any, omega: np.ndarray) -> np.ndarray:
    """Complex frequency response of a SISO python-control system."""
    val = np.asarray(sys(1j * np.asarray(omega, dtype=float)), dtype=complex)
    return val.reshape(np.shape(omega))


def _as_omega(omega: Any, what: str) -> np.ndarray | None:
    if omega is None:
        return None
    arr = np.atleast_1d(np.asarray(omega, dtype=float)).ravel()
    if arr.size == 0:
        raise SpecError(f"{what}: omega is empty")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise SpecError(f"{what}: omega must be positive finite frequencies in rad/s, got {arr.tolist()}")
    if np.any(np.diff(np.sort(arr)) == 0):
        raise SpecError(f"{what}: omega has repeated frequencies")
    return np.sort(arr)


def _band_text(omega: np.ndarray) -> str:
    """``"omega in [0.1, 15]"``, or ``"omega = 1"`` for a single frequency (rad/s)."""
    lo, hi = float(omega[0]), float(omega[-1])
    return f"omega = {lo:g}" if lo == hi else f"omega in [{lo:g}, {hi:g}]"


@dataclass(frozen=True, eq=False)
class Weight:
    """A magnitude weight: a scalar, an array over a spec's ``omega``, or a transfer function.

    Parameters
    ----------
    value : float, array_like or control.TransferFunction
        The weight.  A scalar holds at every frequency; an array gives one
        linear magnitude per frequency of ``omega`` (interpolated log-log
        between them, constant beyond the ends); a transfer function is
        evaluated as ``|W(j omega)|``.
    omega : array_like, optional
        The frequencies of an array weight (rad/s).
    what : str
        Name used in error messages.

    Examples
    --------
    >>> Weight(1.2).at([1.0, 10.0])
    array([1.2, 1.2])
    """

    value: Any
    omega: np.ndarray | None = None
    what: str = "weight"

    def __post_init__(self) -> None:
        v = self.value
        if _is_tf(v):
            if v.ninputs != 1 or v.noutputs != 1:
                raise SpecError(f"{self.what}: transfer-function weight must be SISO")
            return
        arr = np.asarray(v, dtype=float) if not isinstance(v, (str, bytes)) else None
        if arr is None or arr.dtype.kind not in "fiu":
            raise SpecError(f"{self.what}: must be a number, an array over omega or a TransferFunction, got {v!r}")
        if arr.ndim == 0:
            if not np.isfinite(arr) or arr <= 0:
                raise SpecError(f"{self.what}: must be positive and finite, got {float(arr)!r}")
            object.__setattr__(self, "value", float(arr))
            return
        arr = arr.ravel()
        if self.omega is None:
            raise SpecError(f"{self.what}: an array weight needs the spec's omega (one value per frequency)")
        if arr.size != self.omega.size:
            raise SpecError(
                f"{self.what}: array weight has {arr.size} values but omega has {self.omega.size} frequencies")
        bad = ~np.isfinite(arr) | (arr <= 0)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise SpecError(f"{self.what}: value {arr[i]!r} at omega={self.omega[i]:g} rad/s is not positive and finite")
        object.__setattr__(self, "value", arr)

    @property
    def kind(self) -> str:
        """``"scalar"``, ``"array"`` or ``"tf"``."""
        if _is_tf(self.value):
            return "tf"
        return "scalar" if isinstance(self.value, float) else "array"

    def at(self, omega: Any) -> np.ndarray:
        """Linear magnitude of the weight at ``omega`` (rad/s).

        Examples
        --------
        >>> import control
        >>> w = Weight(control.tf([1], [1, 1]))
        >>> np.round(w.at([1.0]), 4)
        array([0.7071])
        """
        om = np.asarray(omega, dtype=float)
        kind = self.kind
        if kind == "scalar":
            return np.full(om.shape, self.value)
        if kind == "tf":
            mag = np.abs(_freqresp(self.value, om))
            bad = ~np.isfinite(mag) | (mag <= 0)
            if np.any(bad):
                w = float(om.ravel()[np.flatnonzero(bad.ravel())[0]])
                raise SpecError(f"{self.what}: transfer-function weight is zero or infinite at omega={w:g} rad/s")
            return mag
        logw = np.log(self.omega)
        return np.exp(np.interp(np.log(om), logw, np.log(self.value)))

    def to_dict(self) -> Any:
        """JSON-ready description."""
        kind = self.kind
        if kind == "scalar":
            return self.value
        if kind == "array":
            return self.value.tolist()
        num, den = self.value.num[0][0], self.value.den[0][0]
        return {"num": np.asarray(num, float).tolist(), "den": np.asarray(den, float).tolist()}


_MATRIX_NAME = {"1": "S", "L": "T", "P": "PS", "G": "GS"}
"""The MIMO closed-loop matrix a ClosedLoopBound numerator names: S = (I+PG)^-1, T = S P G, P S, G S."""


def _as_element(element: Any, kind: str) -> tuple[int, int] | None:
    """``None`` or a validated 1-based ``(i, j)`` pair."""
    if element is None:
        return None
    if isinstance(element, (str, bytes)) or not hasattr(element, "__len__") or len(element) != 2:
        raise SpecError(f"{kind}: element must be a pair [i, j] of 1-based indices, got {element!r}")
    out = []
    for v in element:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise SpecError(f"{kind}: element indices are integers >= 1 (1-based, as s_ij), got {list(element)!r}")
        out.append(int(v))
    return (out[0], out[1])


def check_elements(specs: Any, n: int | None) -> None:
    """Raise :class:`SpecError` for an element spec on a SISO plant (``n is None``) or an element index
    outside an ``n x n`` plant matrix.

    Examples
    --------
    >>> check_elements([Sensitivity(2.0, element=(1, 1))], 2)
    >>> try:
    ...     check_elements([Sensitivity(2.0, element=(3, 1))], 2)
    ... except SpecError as err:
    ...     print(err)
    spec 1 (sensitivity): element (3, 1) is outside the 2 x 2 plant matrix
    """
    for k, spec in enumerate(specs):
        el = getattr(spec, "element", None)
        if el is None:
            continue
        if n is None:
            raise SpecError(f"spec {k + 1} ({spec.kind}): element {list(el)} is given but the plant is SISO "
                            "(element specs need a plant matrix)")
        if not (1 <= el[0] <= n and 1 <= el[1] <= n):
            raise SpecError(f"spec {k + 1} ({spec.kind}): element ({el[0]}, {el[1]}) is outside the {n} x {n} "
                            "plant matrix")


@dataclass(frozen=True, eq=False)
class Spec:
    """Base class of QFT specifications.

    Parameters
    ----------
    omega : array_like, optional
        The design frequencies (rad/s) at which the spec is imposed.  ``None``
        (default) imposes it at every design frequency, and, in dense-grid
        verification, at every frequency.  With an explicit list, dense
        verification checks the band ``[min(omega), max(omega)]``.
    """

    omega: Any = None
    element: Any = None
    kind: ClassVar[str] = "spec"

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", _as_omega(self.omega, self.kind))
        object.__setattr__(self, "element", _as_element(self.element, self.kind))

    def at_element(self, i: int, j: int) -> "Spec":
        """A copy of the spec on element ``(i, j)`` (1-based) of a MIMO closed loop.

        Examples
        --------
        >>> Sensitivity(1.8).at_element(1, 2).element
        (1, 2)
        """
        out = copy.copy(self)
        object.__setattr__(out, "element", _as_element((i, j), self.kind))
        return out

    @property
    def element_label(self) -> str:
        """``""`` for a SISO spec, ``" on (i,j)"`` for an element spec."""
        return "" if self.element is None else f" on ({self.element[0]},{self.element[1]})"

    # -- band ---------------------------------------------------------------
    def applies(self, omega: Any, *, design: bool = True) -> np.ndarray:
        """Boolean mask: where does the spec apply?

        Parameters
        ----------
        omega : array_like
            Frequencies (rad/s).
        design : bool
            ``True``: ``omega`` are design frequencies; the spec applies at
            those in its list (relative tolerance 1e-9).  ``False``: a dense
            verification grid; the spec applies within its band.

        Examples
        --------
        >>> RobustStability(1.2, omega=[1, 10]).applies([1, 5, 10]).tolist()
        [True, False, True]
        >>> RobustStability(1.2, omega=[1, 10]).applies([1, 5, 10], design=False).tolist()
        [True, True, True]
        """
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        if self.omega is None:
            return np.ones(om.shape, dtype=bool)
        if design:
            return np.any(np.isclose(om[:, None], self.omega[None, :], rtol=1e-9, atol=0.0), axis=1)
        lo, hi = self.omega[0], self.omega[-1]
        return (om >= lo * (1 - 1e-9)) & (om <= hi * (1 + 1e-9))

    def check_frequencies(self, design_omega: Any) -> None:
        """Raise :class:`SpecError` if a frequency of the spec is not a design frequency."""
        if self.omega is None:
            return
        dom = np.asarray(design_omega, dtype=float)
        ok = np.any(np.isclose(self.omega[:, None], dom[None, :], rtol=1e-9, atol=0.0), axis=1)
        if not np.all(ok):
            w = float(self.omega[np.flatnonzero(~ok)[0]])
            raise SpecError(
                f"{self.kind}: frequency {w:g} rad/s is not one of the design frequencies "
                f"({', '.join(f'{x:g}' for x in dom)})")

    # -- evaluation -----------------------------------------------------------
    def margin_db(self, omega: Any, loop: Any, plant: Any, controller: Any = None,
                  prefilter: Any = None) -> np.ndarray:  # pragma: no cover - abstract
        """Margin in dB (negative = satisfied) for each frequency and plant."""
        raise NotImplementedError

    def describe(self) -> str:
        """One-line human-readable description."""
        return self.kind

    def to_dict(self) -> dict:
        """JSON-ready description (with ``"element": [i, j]`` for an element spec)."""
        d = {"kind": self.kind, "omega": None if self.omega is None else self.omega.tolist()}
        if self.element is not None:
            d["element"] = list(self.element)
        return d


def _broadcast_inputs(omega: Any, loop: Any, plant: Any, controller: Any):
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    L = np.asarray(loop, dtype=complex)
    if L.ndim == 1:
        L = L[:, None]
    if L.shape[0] != om.size:
        raise SpecError(f"loop has {L.shape[0]} frequencies but omega has {om.size}")
    P = None if plant is None else np.asarray(plant, dtype=complex)
    if P is not None:
        if P.ndim == 1:
            P = P[:, None]
        P = np.broadcast_to(P, L.shape)
    G = None
    if controller is not None:
        if _is_tf(controller):
            G = _freqresp(controller, om)[:, None]
        else:
            G = np.asarray(controller, dtype=complex)
            if G.ndim == 1:
                G = G[:, None]
        G = np.broadcast_to(G, L.shape)
    return om, L, P, G


@dataclass(frozen=True, eq=False)
class ClosedLoopBound(Spec):
    """A closed-loop magnitude bound ``|N / (1 + L)| <= W(omega)``.

    Subclasses fix the numerator ``N`` (``"L"``, ``"1"``, ``"P"`` or ``"G"``).

    Parameters
    ----------
    bound : float, array_like or control.TransferFunction
        ``W``: a scalar, an array over ``omega`` or a transfer function
        (``|W(j omega)|``), linear magnitude.
    omega : array_like, optional
        Band of the spec (see :class:`Spec`).
    """

    bound: Any = None
    numerator: ClassVar[str] = "L"
    label: ClassVar[str] = "|L/(1+L)|"

    def __init__(self, bound: Any, omega: Any = None, *, element: Any = None):
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "element", element)
        object.__setattr__(self, "bound", bound)
        self.__post_init__()

    def __post_init__(self) -> None:
        Spec.__post_init__(self)
        if self.bound is None:
            raise SpecError(f"{self.kind}: a bound is required")
        if not isinstance(self.bound, Weight):
            object.__setattr__(self, "bound", Weight(self.bound, self.omega, what=f"{self.kind} bound"))

    def weight(self, omega: Any) -> np.ndarray:
        """Linear bound ``W`` at ``omega`` (rad/s).

        Examples
        --------
        >>> RobustStability(1.2).weight([1.0, 2.0])
        array([1.2, 1.2])
        """
        return self.bound.at(omega)

    def numerator_value(self, L: Any, P: Any, G: Any) -> Any:
        """The numerator ``N`` of the closed-loop function for loop, plant, controller."""
        n = self.numerator
        if n == "L":
            return L
        if n == "1":
            return 1.0
        if n == "P":
            if P is None:
                raise SpecError(f"{self.kind}: needs the plant response")
            return P
        if G is None:
            if P is None:
                raise SpecError(f"{self.kind}: needs the controller (or plant) response")
            return L / P
        return G

    def closed_loop(self, omega: Any, loop: Any, plant: Any = None, controller: Any = None) -> np.ndarray:
        """Closed-loop magnitude ``|N / (1 + L)|`` (linear), shape ``(n_omega, n_plants)``.

        Examples
        --------
        >>> float(Sensitivity(2.0).closed_loop([1.0], [[1.0]])[0, 0])
        0.5
        """
        om, L, P, G = _broadcast_inputs(omega, loop, plant, controller)
        N = self.numerator_value(L, P, G)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.abs(N) / np.abs(1.0 + L) * np.ones(L.shape)

    def margin_db(self, omega: Any, loop: Any, plant: Any = None, controller: Any = None,
                  prefilter: Any = None) -> np.ndarray:
        """Margin ``20 log10(|N/(1+L)| / W)`` in dB, shape ``(n_omega, n_plants)``.

        Parameters
        ----------
        omega : array_like, shape (n_omega,)
            Frequencies in rad/s.
        loop : array_like, shape (n_omega, n_plants) or (n_omega,)
            Loop responses ``L = G P``.
        plant : array_like, optional
            Plant responses ``P`` (needed by :class:`InputDisturbance`; used to
            recover ``G = L/P`` when ``controller`` is not given).
        controller : array_like or control.TransferFunction, optional
            Controller response ``G``.
        prefilter : ignored
            Closed-loop bounds do not depend on the prefilter.

        Returns
        -------
        ndarray
            Negative where the spec holds with room, positive where violated.
            A loop value at exactly ``-1`` gives ``+inf``.

        Examples
        --------
        >>> m = RobustStability(1.2).margin_db([1.0], [[1.0]])
        >>> round(float(m[0, 0]), 3)   # |T| = 0.5 against 1.2
        -7.604
        """
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        cl = self.closed_loop(om, loop, plant, controller)
        out = db(cl) - db(self.weight(om))[:, None]
        return np.where(np.isnan(out), np.inf, out)

    def describe(self) -> str:
        w = self.bound
        wtxt = f"{w.value:g}" if w.kind == "scalar" else ("W(s)" if w.kind == "tf" else "W(omega)")
        band = "all omega" if self.omega is None else _band_text(self.omega)
        if self.element is not None:
            i, j = self.element
            return f"{self.kind}: |{_MATRIX_NAME.get(self.numerator, 'N')}_{i}{j}| <= {wtxt} ({band})"
        return f"{self.kind}: {self.label} <= {wtxt} ({band})"

    def to_dict(self) -> dict:
        d = Spec.to_dict(self)
        d["bound"] = self.bound.to_dict()
        return d


class RobustStability(ClosedLoopBound):
    """Robust stability margin ``|L / (1 + L)| <= M`` (an M-circle on the Nichols chart).

    Examples
    --------
    >>> spec = RobustStability(1.2)
    >>> round(spec.margin_db([1.0], [[-0.5 + 0j]]).item(), 3)   # |T| = |-0.5 / 0.5| = 1 < 1.2
    -1.584
    """

    kind: ClassVar[str] = "robust_stability"
    numerator: ClassVar[str] = "L"
    label: ClassVar[str] = "|L/(1+L)|"


class Sensitivity(ClosedLoopBound):
    """Output-disturbance rejection ``|1 / (1 + L)| <= W_s``.

    Examples
    --------
    >>> Sensitivity(2.0).margin_db([1.0], [[1.0]]).round(3).item()
    -12.041
    """

    kind: ClassVar[str] = "sensitivity"
    numerator: ClassVar[str] = "1"
    label: ClassVar[str] = "|1/(1+L)|"


class InputDisturbance(ClosedLoopBound):
    """Input (plant-input) disturbance rejection ``|P / (1 + L)| <= W``.

    Examples
    --------
    >>> InputDisturbance(1.0).margin_db([1.0], [[1.0]], plant=[[0.5]]).round(3).item()
    -12.041
    """

    kind: ClassVar[str] = "input_disturbance"
    numerator: ClassVar[str] = "P"
    label: ClassVar[str] = "|P/(1+L)|"


class ControlEffort(ClosedLoopBound):
    """Control effort ``|G / (1 + L)| <= W`` (reference or noise to plant input).

    Examples
    --------
    >>> ControlEffort(10.0).margin_db([1.0], [[1.0]], plant=[[0.1]]).round(3).item()  # |G/(1+L)| = 5
    -6.021
    """

    kind: ClassVar[str] = "control_effort"
    numerator: ClassVar[str] = "G"
    label: ClassVar[str] = "|G/(1+L)|"


class NoiseRejection(ClosedLoopBound):
    """Sensor-noise rejection ``|L / (1 + L)| <= W_n(omega)``, usually with a frequency weight.

    Examples
    --------
    >>> NoiseRejection(0.1, omega=[100.0]).margin_db([100.0], [[0.05]]).round(2).item()
    -6.44
    """

    kind: ClassVar[str] = "noise_rejection"
    numerator: ClassVar[str] = "L"
    label: ClassVar[str] = "|L/(1+L)|"


def _tolerance_response(obj: Any, omega_list: np.ndarray | None, what: str):
    """Validate a tracking tolerance: a transfer function or an array of magnitudes over omega."""
    if _is_tf(obj):
        if obj.ninputs != 1 or obj.noutputs != 1:
            raise SpecError(f"tracking: {what} must be SISO")
        return obj
    return Weight(obj, omega_list, what=f"tracking {what}")


@dataclass(frozen=True, eq=False)
class Tracking(Spec):
    """Tracking tolerances ``|T_l| <= |F G P / (1 + G P)| <= |T_u|``.

    Parameters
    ----------
    lower, upper : control.TransferFunction or array_like
        Lower and upper tolerance models ``T_l``, ``T_u`` (or their linear
        magnitudes over ``omega``).
    omega : array_like, optional
        Band of the spec.

    Notes
    -----
    Without a prefilter, the spec is the feedback part of the design: the
    spread of closed-loop magnitudes over the plant family must not exceed the
    tolerance width, ``max_k |T_k| / min_k |T_k| <= |T_u| / |T_l|``.  Its
    per-plant margin is ``max(t_max - t_k, t_k - t_min) - delta`` (dB, with
    ``t = 20 log10 |T|``), whose maximum over plants is the spread margin.
    With a prefilter ``F`` each plant must satisfy
    ``|T_l| <= |F T_k| <= |T_u|``; the margin is the larger excess.

    Examples
    --------
    >>> spec = Tracking(0.9, 1.1)
    >>> float(spec.delta_db([1.0])[0].round(3))
    1.743
    """

    lower: Any = None
    upper: Any = None
    kind: ClassVar[str] = "tracking"

    def __init__(self, lower: Any, upper: Any, omega: Any = None, *, element: Any = None):
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "element", element)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        self.__post_init__()

    def __post_init__(self) -> None:
        Spec.__post_init__(self)
        if self.lower is None or self.upper is None:
            raise SpecError("tracking: both lower and upper tolerances are required")
        object.__setattr__(self, "lower", _tolerance_response(self.lower, self.omega, "lower"))
        object.__setattr__(self, "upper", _tolerance_response(self.upper, self.omega, "upper"))
        if self.omega is not None:
            self.delta_db(self.omega)  # validates upper >= lower on the listed frequencies

    def _mag(self, which: Any, omega: np.ndarray) -> np.ndarray:
        if isinstance(which, Weight):
            return which.at(omega)
        return np.abs(_freqresp(which, omega))

    def tolerances(self, omega: Any) -> tuple[np.ndarray, np.ndarray]:
        """Linear magnitudes ``(|T_l|, |T_u|)`` at ``omega``."""
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        return self._mag(self.lower, om), self._mag(self.upper, om)

    def delta_db(self, omega: Any) -> np.ndarray:
        """Allowed spread ``20 log10(|T_u| / |T_l|)`` in dB at ``omega``.

        Raises
        ------
        SpecError
            Where ``|T_u| < |T_l|`` (the tolerances cross) or either is zero.

        Examples
        --------
        >>> Tracking(1.0, 2.0).delta_db([3.0]).round(3)
        array([6.021])
        """
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        lo, hi = self.tolerances(om)
        bad = ~(np.isfinite(lo) & np.isfinite(hi) & (lo > 0) & (hi > 0))
        if np.any(bad):
            w = float(om[np.flatnonzero(bad)[0]])
            raise SpecError(f"tracking: tolerance is zero or not finite at omega={w:g} rad/s")
        d = db(hi) - db(lo)
        if np.any(d < -1e-12):
            i = int(np.flatnonzero(d < -1e-12)[0])
            raise SpecError(
                f"tracking: upper tolerance is below the lower one at omega={om[i]:g} rad/s "
                f"(|Tu|={hi[i]:.4g} < |Tl|={lo[i]:.4g})")
        return np.maximum(d, 0.0)

    def margin_db(self, omega: Any, loop: Any, plant: Any = None, controller: Any = None,
                  prefilter: Any = None) -> np.ndarray:
        """Tracking margin in dB, shape ``(n_omega, n_plants)``.

        Without ``prefilter``: the per-plant spread margin (see class notes).
        With ``prefilter`` (complex response over omega, or a transfer
        function): ``max(20log|F T_k| - 20log|T_u|, 20log|T_l| - 20log|F T_k|)``.

        Examples
        --------
        >>> spec = Tracking(0.5, 1.0)
        >>> L = np.array([[1.0, 3.0]])          # |T| = 0.5 and 0.75: spread 3.5 dB <= 6 dB
        >>> bool(np.all(spec.margin_db([1.0], L) < 0))
        True
        """
        om, L, _, _ = _broadcast_inputs(omega, loop, None, None)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = db(L) - db(1.0 + L)
        t = np.where(np.isnan(t), np.inf, t)
        if prefilter is None:
            delta = self.delta_db(om)[:, None]
            tmax = np.max(t, axis=1, keepdims=True)
            tmin = np.min(t, axis=1, keepdims=True)
            with np.errstate(invalid="ignore"):
                m = np.maximum(tmax - t, t - tmin) - delta
            return np.where(np.isnan(m), np.inf, m)
        F = _freqresp(prefilter, om) if _is_tf(prefilter) else np.asarray(prefilter, dtype=complex)
        F = np.broadcast_to(np.atleast_1d(F).reshape(-1, 1) if np.ndim(F) <= 1 else F, L.shape)
        lo, hi = self.tolerances(om)
        tf_ = t + db(F)
        return np.maximum(tf_ - db(hi)[:, None], db(lo)[:, None] - tf_)

    def describe(self, spread: bool = False) -> str:
        """One line: the absolute tolerances, or (``spread=True``, no prefilter) the spread check.

        Examples
        --------
        >>> Tracking(0.9, 1.1, omega=[1.0]).describe(spread=True)
        'tracking spread: max|T|/min|T| <= |Tu/Tl| (omega = 1)'
        """
        band = "all omega" if self.omega is None else _band_text(self.omega)
        if self.element is not None:
            i = self.element[0]
            return f"tracking: |Tl| <= |(T F)_{i}{i}| <= |Tu| ({band})"
        if spread:
            return f"tracking spread: max|T|/min|T| <= |Tu/Tl| ({band})"
        return f"tracking: |Tl| <= |F T| <= |Tu| ({band})"

    def to_dict(self) -> dict:
        d = Spec.to_dict(self)
        for name in ("lower", "upper"):
            obj = getattr(self, name)
            d[name] = obj.to_dict() if isinstance(obj, Weight) else Weight(obj).to_dict()
        return d


class TrackingError(ClosedLoopBound):
    """Reference accuracy ``|1 - F T_k(j omega)| <= e`` for every plant (a sinusoidal reference at
    ``omega`` is followed with a relative error of at most ``e`` in steady state).

    With a prefilter ``F`` (verification of a two-degree-of-freedom design) the
    margin is ``20 log10(|1 - F T_k| / e)``.  Without one (the loop design,
    before ``F`` exists) the spec asks what a prefilter equal to ``1/T_0`` at
    these frequencies would give, ``|T_k/T_0 - 1| = |P_k/P_0 - 1| |S_k| <= e``
    (``T_0``, ``P_0`` the nominal): a sensitivity bound with a per-plant weight
    ``e / |P_k/P_0 - 1|``, which the synthesis imposes on every template point,
    and which :func:`qftopt.compute_bounds` draws as the union of one circle
    per plant.  It complements :class:`Tracking`, which bounds magnitudes only:
    following ``sin(8 t)`` within 0.041 rad needs the phase of ``F T_k`` too.

    Parameters
    ----------
    error : float, array_like or control.TransferFunction
        The allowed ``|1 - F T_k|`` (linear; a scalar or per frequency).
    omega : array_like
        The frequencies of the reference (rad/s; design frequencies).

    Examples
    --------
    >>> spec = TrackingError(0.05, omega=[8.0])
    >>> L = np.array([[20.0 + 0j, 25.0 + 0j]])          # |T_k / T_0 - 1| = 0.0018 < 0.05
    >>> bool(np.all(spec.margin_db([8.0], L, reference=L[:, :1] / (1 + L[:, :1])) < 0))
    True
    """

    kind: ClassVar[str] = "tracking_error"
    numerator: ClassVar[str] = "1"
    label: ClassVar[str] = "|1 - F T|"
    needs_reference: ClassVar[bool] = True

    def __init__(self, error: Any, omega: Any = None, *, element: Any = None):
        super().__init__(error, omega, element=element)
        if self.omega is None:
            raise SpecError("tracking_error: give the reference frequencies (omega=[...])")

    def margin_db(self, omega: Any, loop: Any, plant: Any = None, controller: Any = None,
                  prefilter: Any = None, reference: Any = None) -> np.ndarray:
        """Margin ``20 log10(|1 - F T_k| / e)`` (dB); without ``prefilter``, ``F = 1/reference``
        (``reference``: the nominal ``T_0`` at ``omega``, shape (n_omega,) or (n_omega, 1))."""
        om, L, _, _ = _broadcast_inputs(omega, loop, None, None)
        with np.errstate(divide="ignore", invalid="ignore"):
            T = L / (1.0 + L)
            if prefilter is not None:
                F = _freqresp(prefilter, om) if _is_tf(prefilter) else np.asarray(prefilter, dtype=complex)
                F = np.reshape(F, (-1, 1)) if np.ndim(F) <= 1 else F
                err = np.abs(1.0 - F * T)
            else:
                if reference is None:
                    raise SpecError("tracking_error: without a prefilter the margin needs the nominal "
                                    "closed loop T_0 (reference=)")
                ref = np.asarray(reference, dtype=complex).reshape(-1, 1)
                err = np.abs(T / ref - 1.0)
            out = db(err) - db(self.weight(om))[:, None]
        return np.where(np.isnan(out), np.inf, out)

    def describe(self) -> str:
        w = self.bound
        wtxt = f"{w.value:g}" if w.kind == "scalar" else ("W(s)" if w.kind == "tf" else "W(omega)")
        return f"tracking_error: |1 - F T| <= {wtxt} ({_band_text(self.omega)})"


SPEC_KINDS: dict[str, type[Spec]] = {
    cls.kind: cls
    for cls in (RobustStability, Sensitivity, InputDisturbance, ControlEffort, NoiseRejection, Tracking,
                TrackingError)
}
"""Map from a spec's ``kind`` (as in problem files) to its class."""
