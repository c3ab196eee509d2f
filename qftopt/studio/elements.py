"""Controller and prefilter *elements* of the studio: the loop-shaping vocabulary.

A controller (or prefilter) is a :class:`Shape`: a gain times DC-normalized factors (the QFT
Toolbox's convention), so ``G(s) = k * prod(factors)`` and ``k`` is the low-frequency gain (times
``1/s^n`` with integrators)::

    Gain(k)                          k                                   k finite, != 0
    RealPole(omega)                  1/(s/omega + 1)                     omega > 0
    RealZero(omega)                  s/omega + 1                         omega > 0
    ComplexPole(wn, zeta)            1/(s^2/wn^2 + 2 zeta s/wn + 1)      wn > 0, zeta in (0, 1]
    ComplexZero(wn, zeta)            s^2/wn^2 + 2 zeta s/wn + 1          wn > 0, zeta in (0, 1]
    LeadLag(omega_zero, omega_pole)  (s/omega_zero + 1)/(s/omega_pole + 1)   both > 0, not equal
    Notch(wn, zeta_zero, zeta_pole)  (s^2/wn^2 + 2 zeta_zero s/wn + 1)/(s^2/wn^2 + 2 zeta_pole s/wn + 1)
                                                                         wn > 0, 0 <= zeta_zero < zeta_pole <= 1
    Integrator(count)                1/s^count                           count >= 1
    Differentiator(count)            s^count                             count >= 1

Roots in the closed right half-plane (an unstable pole, a non-minimum-phase zero, a pair on the
imaginary axis) are kept by :func:`shape_from_tf` with the flag ``rhp=True``: the same formulas with a
negative ``omega`` (real roots) or a ``zeta`` in ``[-1, 0]`` (pairs). Typed values never carry the
flag: ``RealPole(-2)`` is refused.

The drag helpers :func:`gain_for` (vertical drag of a loop marker) and :func:`retarget` (move one
element so that the nominal loop at a frequency goes to the pointer, the toolbox's graphics protocol)
are pure numpy. The browser re-implements :meth:`Element.value` from exactly these formulas.

Examples
--------
>>> G = Shape((Gain(10.0), RealZero(2.0), RealPole(20.0)))
>>> float(abs(G.value(0j))), G.tf().num[0][0].tolist()
(10.0, [100.0, 200.0])
"""
from __future__ import annotations

import abc
import cmath
import math
from dataclasses import MISSING, dataclass, fields
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from ..exceptions import InputError

__all__ = ["Element", "Gain", "RealPole", "RealZero", "ComplexPole", "ComplexZero", "LeadLag", "Notch",
           "Integrator", "Differentiator", "ELEMENT_KINDS", "element_from_dict", "Shape", "shape_from_tf",
           "shape_from_dict", "gain_for", "retarget", "retarget_info", "Retarget", "RETARGET_DECADES"]

#: retarget keeps the moved element's root frequencies within this many decades of the dragged frequency
RETARGET_DECADES = 4.0
_EXACT_REL = 1e-9


# ----------------------------------------------------------------------------- validation
def _real(label: str, name: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{label}: {name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{label}: {name} = {v:g} must be finite")
    return v


def _count(label: str, value: Any) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"{label}: count = {value!r} must be an integer >= 1")
    return int(value)


def _root_frequency(label: str, name: str, value: Any, rhp: bool) -> float:
    v = _real(label, name, value)
    if rhp and v >= 0:
        raise InputError(f"{label} (right half-plane): {name} = {v:g} must be < 0")
    if not rhp and v <= 0:
        raise InputError(f"{label}: {name} = {v:g} must be > 0")
    return v


def _damping(label: str, name: str, value: Any, rhp: bool) -> float:
    v = _real(label, name, value)
    if rhp and not -1.0 <= v <= 0.0:
        raise InputError(f"{label} (right half-plane): {name} = {v:g} is outside [-1, 0]")
    if not rhp and not 0.0 < v <= 1.0:
        raise InputError(f"{label}: {name} = {v:g} is outside (0, 1]")
    return v


def _flag(label: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{label}: rhp must be true or false, got {value!r}")
    return bool(value)


def _s(s: Any) -> np.ndarray:
    return np.asarray(s, dtype=complex)


def _quad(s: np.ndarray, wn: float, zeta: float) -> np.ndarray:
    x = s / wn
    return x * x + 2.0 * zeta * x + 1.0


# ----------------------------------------------------------------------------- elements
class Element(abc.ABC):
    """Base of the elements: ``kind``, ``value(s)``, ``num_den()``, ``tf()``, ``to_dict()``.

    Examples
    --------
    >>> RealPole(2.0).to_dict()
    {'kind': 'real_pole', 'omega': 2.0}
    """

    kind: ClassVar[str] = ""
    label: ClassVar[str] = ""
    n_zeros: ClassVar[int] = 0
    n_poles: ClassVar[int] = 0

    @abc.abstractmethod
    def value(self, s: Any) -> np.ndarray:
        """The factor at the complex frequencies ``s`` (vectorized, same shape)."""

    @abc.abstractmethod
    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator coefficients (highest power first)."""

    def tf(self) -> Any:
        """The element as a ``control.TransferFunction``.

        Examples
        --------
        >>> RealZero(4.0).tf().num[0][0].tolist()
        [0.25, 1.0]
        """
        import control

        num, den = self.num_den()
        return control.tf(num, den)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": ..., parameters...}`` (``rhp`` only when set); :func:`element_from_dict` reads it.

        Examples
        --------
        >>> ComplexPole(3.0, 0.5).to_dict()
        {'kind': 'complex_pole', 'wn': 3.0, 'zeta': 0.5}
        """
        out: dict[str, Any] = {"kind": self.kind}
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if f.name == "rhp" and not v:
                continue
            out[f.name] = v
        return out


@dataclass(frozen=True)
class Gain(Element):
    """The gain ``k`` (finite, nonzero; negative flips the sign of the loop).

    Examples
    --------
    >>> Gain(2.5).value([1j]).tolist()
    [(2.5+0j)]
    """

    k: float
    kind: ClassVar[str] = "gain"
    label: ClassVar[str] = "gain"

    def __post_init__(self) -> None:
        k = _real(self.label, "k", self.k)
        if k == 0:
            raise InputError("gain: k = 0 is not allowed (the loop would vanish)")
        object.__setattr__(self, "k", k)

    def value(self, s: Any) -> np.ndarray:
        return np.full(_s(s).shape, self.k, dtype=complex)

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([self.k]), np.array([1.0])


@dataclass(frozen=True)
class RealPole(Element):
    """``1/(s/omega + 1)``: a real pole at ``s = -omega`` (``omega > 0``; ``rhp=True``: ``omega < 0``).

    Examples
    --------
    >>> float(abs(RealPole(2.0).value(2j)) ** 2).__round__(12)
    0.5
    """

    omega: float
    rhp: bool = False
    kind: ClassVar[str] = "real_pole"
    label: ClassVar[str] = "real pole"
    n_poles: ClassVar[int] = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "rhp", _flag(self.label, self.rhp))
        object.__setattr__(self, "omega", _root_frequency(self.label, "omega", self.omega, self.rhp))

    def value(self, s: Any) -> np.ndarray:
        return 1.0 / (_s(s) / self.omega + 1.0)

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1.0]), np.array([1.0 / self.omega, 1.0])


@dataclass(frozen=True)
class RealZero(Element):
    """``s/omega + 1``: a real zero at ``s = -omega`` (``omega > 0``; ``rhp=True``: ``omega < 0``).

    Examples
    --------
    >>> RealZero(2.0).value(0j).tolist()
    (1+0j)
    """

    omega: float
    rhp: bool = False
    kind: ClassVar[str] = "real_zero"
    label: ClassVar[str] = "real zero"
    n_zeros: ClassVar[int] = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "rhp", _flag(self.label, self.rhp))
        object.__setattr__(self, "omega", _root_frequency(self.label, "omega", self.omega, self.rhp))

    def value(self, s: Any) -> np.ndarray:
        return _s(s) / self.omega + 1.0

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1.0 / self.omega, 1.0]), np.array([1.0])


@dataclass(frozen=True)
class ComplexPole(Element):
    """``1/(s^2/wn^2 + 2 zeta s/wn + 1)`` (``wn > 0``, ``zeta`` in (0, 1]; ``rhp=True``: ``zeta`` in [-1, 0]).

    Examples
    --------
    >>> float(abs(ComplexPole(1.0, 0.5).value(1j)))
    1.0
    """

    wn: float
    zeta: float
    rhp: bool = False
    kind: ClassVar[str] = "complex_pole"
    label: ClassVar[str] = "complex pole pair"
    n_poles: ClassVar[int] = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "rhp", _flag(self.label, self.rhp))
        object.__setattr__(self, "wn", _root_frequency(self.label, "wn", self.wn, False))
        object.__setattr__(self, "zeta", _damping(self.label, "zeta", self.zeta, self.rhp))

    def value(self, s: Any) -> np.ndarray:
        return 1.0 / _quad(_s(s), self.wn, self.zeta)

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1.0]), np.array([1.0 / self.wn ** 2, 2.0 * self.zeta / self.wn, 1.0])


@dataclass(frozen=True)
class ComplexZero(Element):
    """``s^2/wn^2 + 2 zeta s/wn + 1`` (``wn > 0``, ``zeta`` in (0, 1]; ``rhp=True``: ``zeta`` in [-1, 0]).

    Examples
    --------
    >>> ComplexZero(2.0, 0.25).value(2j).tolist()
    0.5j
    """

    wn: float
    zeta: float
    rhp: bool = False
    kind: ClassVar[str] = "complex_zero"
    label: ClassVar[str] = "complex zero pair"
    n_zeros: ClassVar[int] = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "rhp", _flag(self.label, self.rhp))
        object.__setattr__(self, "wn", _root_frequency(self.label, "wn", self.wn, False))
        object.__setattr__(self, "zeta", _damping(self.label, "zeta", self.zeta, self.rhp))

    def value(self, s: Any) -> np.ndarray:
        return _quad(_s(s), self.wn, self.zeta)

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1.0 / self.wn ** 2, 2.0 * self.zeta / self.wn, 1.0]), np.array([1.0])


@dataclass(frozen=True)
class LeadLag(Element):
    """``(s/omega_zero + 1)/(s/omega_pole + 1)``: a lead (``omega_zero < omega_pole``) or a lag.

    Examples
    --------
    >>> float(abs(LeadLag(1.0, 10.0).value(1e9j)).round(6))
    10.0
    """

    omega_zero: float
    omega_pole: float
    kind: ClassVar[str] = "lead_lag"
    label: ClassVar[str] = "lead/lag"
    n_zeros: ClassVar[int] = 1
    n_poles: ClassVar[int] = 1

    def __post_init__(self) -> None:
        z = _root_frequency(self.label, "omega_zero", self.omega_zero, False)
        p = _root_frequency(self.label, "omega_pole", self.omega_pole, False)
        if z == p:
            raise InputError(f"lead/lag: omega_zero = {z:g} equals omega_pole (the factor would be 1)")
        object.__setattr__(self, "omega_zero", z)
        object.__setattr__(self, "omega_pole", p)

    def value(self, s: Any) -> np.ndarray:
        s = _s(s)
        return (s / self.omega_zero + 1.0) / (s / self.omega_pole + 1.0)

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1.0 / self.omega_zero, 1.0]), np.array([1.0 / self.omega_pole, 1.0])


@dataclass(frozen=True)
class Notch(Element):
    """``(s^2/wn^2 + 2 zeta_zero s/wn + 1)/(s^2/wn^2 + 2 zeta_pole s/wn + 1)``, ``0 <= zeta_zero < zeta_pole <= 1``.

    Its depth at ``wn`` is ``zeta_zero/zeta_pole`` (0: a perfect notch).

    Examples
    --------
    >>> float(abs(Notch(5.0, 0.05, 0.5).value(5j)).round(12))
    0.1
    """

    wn: float
    zeta_zero: float
    zeta_pole: float
    kind: ClassVar[str] = "notch"
    label: ClassVar[str] = "notch"
    n_zeros: ClassVar[int] = 2
    n_poles: ClassVar[int] = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "wn", _root_frequency(self.label, "wn", self.wn, False))
        zz = _real(self.label, "zeta_zero", self.zeta_zero)
        zp = _damping(self.label, "zeta_pole", self.zeta_pole, False)
        if not 0.0 <= zz < zp:
            raise InputError(f"notch: zeta_zero = {zz:g} is outside [0, zeta_pole = {zp:g})")
        object.__setattr__(self, "zeta_zero", zz)
        object.__setattr__(self, "zeta_pole", zp)

    def value(self, s: Any) -> np.ndarray:
        s = _s(s)
        return _quad(s, self.wn, self.zeta_zero) / _quad(s, self.wn, self.zeta_pole)

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        w = self.wn
        return (np.array([1.0 / w ** 2, 2.0 * self.zeta_zero / w, 1.0]),
                np.array([1.0 / w ** 2, 2.0 * self.zeta_pole / w, 1.0]))


@dataclass(frozen=True)
class Integrator(Element):
    """``1/s^count`` (``count >= 1``).

    Examples
    --------
    >>> Integrator(2).value(1j).tolist()
    (-1-0j)
    """

    count: int = 1
    kind: ClassVar[str] = "integrator"
    label: ClassVar[str] = "integrator"

    def __post_init__(self) -> None:
        object.__setattr__(self, "count", _count(self.label, self.count))

    def value(self, s: Any) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return 1.0 / _s(s) ** self.count

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1.0]), np.concatenate([[1.0], np.zeros(self.count)])


@dataclass(frozen=True)
class Differentiator(Element):
    """``s^count`` (``count >= 1``): zeros at the origin (a washout, say).

    Examples
    --------
    >>> Differentiator(1).value(2j).tolist()
    2j
    """

    count: int = 1
    kind: ClassVar[str] = "differentiator"
    label: ClassVar[str] = "differentiator"

    def __post_init__(self) -> None:
        object.__setattr__(self, "count", _count(self.label, self.count))

    def value(self, s: Any) -> np.ndarray:
        return _s(s) ** self.count

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate([[1.0], np.zeros(self.count)]), np.array([1.0])


_KINDS: dict[str, type[Element]] = {c.kind: c for c in (Gain, RealPole, RealZero, ComplexPole, ComplexZero,
                                                        LeadLag, Notch, Integrator, Differentiator)}
#: the element kinds (the ``kind`` of :meth:`Element.to_dict`)
ELEMENT_KINDS = tuple(_KINDS)


def element_from_dict(d: Mapping[str, Any]) -> Element:
    """The element of a ``to_dict()`` document (validated).

    Raises
    ------
    InputError
        An unknown kind or key, a missing parameter, or an invalid value (named).

    Examples
    --------
    >>> element_from_dict({"kind": "notch", "wn": 5.0, "zeta_zero": 0.0, "zeta_pole": 0.4})
    Notch(wn=5.0, zeta_zero=0.0, zeta_pole=0.4)
    >>> element_from_dict({"kind": "complex_pole", "wn": 1, "zeta": 1.3})
    Traceback (most recent call last):
    ...
    qftopt.exceptions.InputError: complex pole pair: zeta = 1.3 is outside (0, 1]
    """
    if not isinstance(d, Mapping) or "kind" not in d:
        raise InputError(f"an element must be a table with a 'kind', got {d!r}")
    cls = _KINDS.get(d["kind"])
    if cls is None:
        raise InputError(f"unknown element kind {d['kind']!r} (known: {', '.join(ELEMENT_KINDS)})")
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    extra = sorted(set(d) - set(names) - {"kind"})
    if extra:
        raise InputError(f"{cls.label}: unknown key(s) {extra} (keys: {', '.join(names)})")
    required = [f.name for f in fields(cls) if f.default is MISSING]  # type: ignore[arg-type]
    missing = [n for n in required if n not in d]
    if missing:
        raise InputError(f"{cls.label}: missing {', '.join(missing)}")
    return cls(**{n: d[n] for n in names if n in d})


# ----------------------------------------------------------------------------- shapes
@dataclass(frozen=True)
class Shape:
    """A controller or prefilter: a :class:`Gain` first, then factors; ``value(s)`` is their product.

    Examples
    --------
    >>> G = Shape((Gain(2.0), Integrator(1), RealZero(1.0)))
    >>> G.value(1j).round(12).tolist(), G.counts()
    ((2-2j), (1, 0, 1))
    """

    elements: tuple[Element, ...]

    def __post_init__(self) -> None:
        els = tuple(self.elements)
        if not els or not isinstance(els[0], Gain):
            raise InputError("a shape needs a gain as its first element")
        for i, e in enumerate(els):
            if not isinstance(e, Element):
                raise InputError(f"shape element {i}: expected an element, got {e!r}")
            if i and isinstance(e, Gain):
                raise InputError(f"shape element {i}: a shape has exactly one gain (the first element)")
        object.__setattr__(self, "elements", els)

    def __len__(self) -> int:
        return len(self.elements)

    def __getitem__(self, i: int) -> Element:
        return self.elements[i]

    @property
    def gain(self) -> float:
        """The low-frequency gain ``k`` (the first element)."""
        return self.elements[0].k  # type: ignore[attr-defined]

    def value(self, s: Any) -> np.ndarray:
        """``G(s)``, vectorized over ``s``.

        Examples
        --------
        >>> Shape((Gain(3.0),)).value([0j, 1j]).tolist()
        [(3+0j), (3+0j)]
        """
        s = _s(s)
        out = np.ones(s.shape, dtype=complex)
        for e in self.elements:
            out = out * e.value(s)
        return out

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator (highest power first; the denominator monic).

        Examples
        --------
        >>> [c.tolist() for c in Shape((Gain(2.0), RealPole(4.0))).num_den()]
        [[8.0], [1.0, 4.0]]
        """
        num, den = np.array([1.0]), np.array([1.0])
        for e in self.elements:
            n, d = e.num_den()
            num, den = np.polymul(num, n), np.polymul(den, d)
        return num / den[0], den / den[0]

    def tf(self) -> Any:
        """The shape as a ``control.TransferFunction`` (monic denominator).

        Examples
        --------
        >>> Shape((Gain(2.0), RealPole(4.0))).tf().den[0][0].tolist()
        [1.0, 4.0]
        """
        import control

        return control.tf(*self.num_den())

    def counts(self) -> tuple[int, int, int]:
        """``(zeros, poles, integrators)``: finite nonzero zeros, non-integrator poles, net poles at 0.

        Examples
        --------
        >>> Shape((Gain(1.0), Notch(2.0, 0.1, 0.5), LeadLag(1.0, 3.0))).counts()
        (3, 3, 0)
        """
        z = sum(e.n_zeros for e in self.elements)
        p = sum(e.n_poles for e in self.elements)
        n = sum(e.count for e in self.elements if isinstance(e, Integrator))
        n -= sum(e.count for e in self.elements if isinstance(e, Differentiator))
        return z, p, n

    def structure(self) -> Any:
        """The :class:`qftopt.ControllerStructure` of the shape (for a warm-started synthesis).

        Its complex pairs are the shape's (complex zeros/poles, a notch's two pairs); a lead/lag is a
        real zero and a real pole.

        Raises
        ------
        InputError
            A differentiator, a right-half-plane root, or an improper shape (the structures are
            stable, minimum-phase and proper).

        Examples
        --------
        >>> st = Shape((Gain(1.0), RealZero(1.0), ComplexPole(5.0, 0.5))).structure()
        >>> st.label, st.pole_pairs
        ('1/2', 1)
        """
        from ..controllers import ControllerStructure

        if any(isinstance(e, Differentiator) for e in self.elements):
            raise InputError("a controller structure has no zeros at the origin (remove the differentiator)")
        if any(getattr(e, "rhp", False) for e in self.elements):
            raise InputError("a controller structure is stable and minimum-phase: remove the right-half-plane roots")
        z, p, n = self.counts()
        if z > p + n:
            raise InputError(f"the shape is improper ({z} zeros, {p} poles, {n} integrators)")
        zp = sum(isinstance(e, (ComplexZero, Notch)) for e in self.elements)
        pp = sum(isinstance(e, (ComplexPole, Notch)) for e in self.elements)
        return ControllerStructure(z, p, integrators=n, zero_pairs=zp, pole_pairs=pp)

    def replace(self, index: int, element: Element) -> Shape:
        """A copy with element ``index`` replaced (index 0 only by a gain).

        Examples
        --------
        >>> Shape((Gain(1.0), RealPole(1.0))).replace(1, RealPole(2.0))[1]
        RealPole(omega=2.0, rhp=False)
        """
        self._check_index(index)
        els = list(self.elements)
        els[index] = element
        return Shape(tuple(els))

    def insert(self, element: Element, index: int | None = None) -> Shape:
        """A copy with ``element`` added (at the end, or before ``index`` >= 1).

        Examples
        --------
        >>> len(Shape((Gain(1.0),)).insert(RealZero(3.0)))
        2
        """
        els = list(self.elements)
        if index is None:
            index = len(els)
        if not 1 <= index <= len(els):
            raise InputError(f"an element is inserted at 1..{len(els)} (after the gain), got {index}")
        els.insert(index, element)
        return Shape(tuple(els))

    def remove(self, index: int) -> Shape:
        """A copy without element ``index`` (the gain cannot be removed).

        Examples
        --------
        >>> len(Shape((Gain(1.0), RealPole(1.0))).remove(1))
        1
        """
        self._check_index(index)
        if index == 0:
            raise InputError("the gain cannot be removed (set it instead)")
        return Shape(self.elements[:index] + self.elements[index + 1:])

    def with_gain(self, k: float) -> Shape:
        """A copy with the gain set to ``k``.

        Examples
        --------
        >>> Shape((Gain(1.0),)).with_gain(4.0).gain
        4.0
        """
        return self.replace(0, Gain(k))

    def to_dict(self) -> list[dict[str, Any]]:
        """The elements' dicts, in order (:func:`shape_from_dict` reads it).

        Examples
        --------
        >>> Shape((Gain(1.5), Integrator(1))).to_dict()
        [{'kind': 'gain', 'k': 1.5}, {'kind': 'integrator', 'count': 1}]
        """
        return [e.to_dict() for e in self.elements]

    def _check_index(self, index: int) -> None:
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < len(self):
            raise InputError(f"element index {index!r} is outside 0..{len(self) - 1}")


def shape_from_dict(items: Sequence[Mapping[str, Any]]) -> Shape:
    """The shape of a :meth:`Shape.to_dict` list.

    Examples
    --------
    >>> shape_from_dict([{"kind": "gain", "k": 2}, {"kind": "real_pole", "omega": 3}]).gain
    2.0
    """
    if isinstance(items, (str, bytes, Mapping)) or not isinstance(items, Sequence):
        raise InputError(f"a shape is a list of elements, got {items!r}")
    return Shape(tuple(element_from_dict(d) for d in items))


def _coefficients(G: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        import control

        if isinstance(G, (int, float, np.integer, np.floating)) and not isinstance(G, bool):
            G = control.tf([float(G)], [1.0])
        if G.ninputs != 1 or G.noutputs != 1:
            raise InputError(f"shape_from_tf: a SISO transfer function is needed, got {G.noutputs}x{G.ninputs}")
        if G.dt not in (0, None):
            raise InputError(f"shape_from_tf: a continuous-time transfer function is needed (dt = {G.dt})")
        num = np.trim_zeros(np.atleast_1d(np.asarray(G.num[0][0], float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(G.den[0][0], float)), "f")
    except AttributeError:
        raise InputError(f"shape_from_tf: expected a control.TransferFunction, got {type(G).__name__}") from None
    if num.size == 0:
        raise InputError("shape_from_tf: the numerator is zero")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError("shape_from_tf: the coefficients must be finite")
    if num.size > den.size:
        raise InputError(f"shape_from_tf: improper transfer function (numerator degree {num.size - 1} > "
                         f"denominator degree {den.size - 1})")
    return num, den


def _origin_count(c: np.ndarray) -> tuple[np.ndarray, int]:
    n = 0
    while c.size > 1 and c[-1] == 0.0:
        c, n = c[:-1], n + 1
    return c, n


def _factors(roots: np.ndarray, pole: bool) -> list[tuple[float, Element]]:
    out: list[tuple[float, Element]] = []
    for r in roots:
        if r.imag == 0.0:
            omega = -float(r.real)
            el: Element = (RealPole if pole else RealZero)(omega, rhp=bool(omega < 0))
            out.append((abs(omega), el))
        elif r.imag > 0.0:
            wn = abs(complex(r))
            zeta = min(max(-float(r.real) / wn, -1.0), 1.0)
            out.append((wn, (ComplexPole if pole else ComplexZero)(wn, zeta, rhp=bool(zeta <= 0.0))))
    return out


def shape_from_tf(G: Any) -> Shape:
    """Decompose a proper transfer function into a shape (real roots, complex pairs, roots at 0).

    Roots at the origin (exact zero trailing coefficients) become an :class:`Integrator` or a
    :class:`Differentiator` (cancelled against each other); roots in the closed right half-plane are
    kept, with ``rhp=True``. Factors are ordered by root magnitude, zeros before poles.

    Parameters
    ----------
    G : control.TransferFunction or float
        SISO, continuous time, proper.

    Returns
    -------
    Shape
        ``shape.value(s) == G(s)`` up to rounding.

    Examples
    --------
    >>> import control
    >>> shape_from_tf(control.tf([6, 30], [0.00333, 1, 0])).to_dict()
    [{'kind': 'gain', 'k': 30.0}, {'kind': 'integrator', 'count': 1}, {'kind': 'real_zero', 'omega': 5.0}, {'kind': 'real_pole', 'omega': 300.3003003003003}]
    """
    num, den = _coefficients(G)
    num, nz0 = _origin_count(num)
    den, np0 = _origin_count(den)
    zeros, poles = np.roots(num), np.roots(den)
    k = num[0] / den[0] * np.prod(-zeros) / np.prod(-poles)
    els: list[Element] = [Gain(float(np.real(k)))]
    if np0 > nz0:
        els.append(Integrator(np0 - nz0))
    elif nz0 > np0:
        els.append(Differentiator(nz0 - np0))
    facs = [(m, 0, e) for m, e in _factors(zeros, False)] + [(m, 1, e) for m, e in _factors(poles, True)]
    facs.sort(key=lambda t: (t[0], t[1]))
    return Shape(tuple(els + [e for _, _, e in facs]))


# ----------------------------------------------------------------------------- drag helpers
def gain_for(shape: Shape, P0_value: complex, target_db: float, *, omega: float) -> Shape:
    """The shape with its gain set so that ``|L0(j omega)| = |P0 G(j omega)|`` is ``target_db``.

    The vertical drag of a loop marker: the phase is unchanged (the gain keeps its sign).

    Parameters
    ----------
    shape : Shape
    P0_value : complex
        The nominal plant's response ``P0(j omega)``.
    target_db : float
        The wanted ``20 log10 |L0(j omega)|``.
    omega : float
        The marker's frequency (rad/s, > 0).

    Examples
    --------
    >>> G = Shape((Gain(1.0), RealPole(1.0)))
    >>> G2 = gain_for(G, 1.0 + 0j, 20.0, omega=1.0)
    >>> round(float(20 * np.log10(abs(G2.value(1j)))), 12)
    20.0
    """
    w = _real("gain_for", "omega", omega)
    if w <= 0:
        raise InputError(f"gain_for: omega = {w:g} must be > 0")
    t = _real("gain_for", "target_db", target_db)
    L = complex(P0_value) * complex(shape.value(1j * w))
    if not (math.isfinite(abs(L)) and abs(L) > 0):
        raise InputError(f"gain_for: the loop at omega = {w:g} rad/s is {L} (cannot scale it)")
    return shape.with_gain(shape.gain * 10.0 ** ((t - 20.0 * math.log10(abs(L))) / 20.0))


@dataclass(frozen=True)
class Retarget:
    """What :func:`retarget_info` did.

    Attributes
    ----------
    shape : Shape
        The new shape.
    status : str
        ``"exact"`` (the loop is at the target), ``"clamped"`` (a parameter reached its limit; the loop is
        at the closest reachable point, the magnitude matched by the gain) or ``"magnitude only"`` (the
        element cannot change the phase: only the magnitude moved).
    message : str
        What was done, and which limit bound.
    achieved, target : complex
        ``L0(j omega)`` of the new shape, and the target.
    """

    shape: Shape
    status: str
    message: str
    achieved: complex
    target: complex


def _wrap(phi: float) -> float:
    return math.atan2(math.sin(phi), math.cos(phi))


def _clamp_angle(phi: float, lo: float, hi: float) -> tuple[float, bool]:
    """``phi`` clamped to ``[lo, hi]`` (``hi - lo < 2 pi``) by circular distance; (angle, clamped)."""
    if lo <= phi <= hi:
        return phi, False
    d_lo, d_hi = abs(_wrap(phi - lo)), abs(_wrap(phi - hi))
    return (lo if d_lo <= d_hi else hi), True


def _bisect(f: Any, lo: float, hi: float, target: float, log: bool = True) -> float:
    """The ``p`` in ``[lo, hi]`` with ``f(p) = target`` for a monotone ``f`` (target within the range)."""
    a, b = (math.log(lo), math.log(hi)) if log else (lo, hi)
    g = (lambda u: f(math.exp(u))) if log else f
    inc = g(b) >= g(a)
    for _ in range(200):
        m = 0.5 * (a + b)
        if m in (a, b):
            break
        if (g(m) < target) == inc:
            a = m
        else:
            b = m
    m = 0.5 * (a + b)
    return math.exp(m) if log else m


def _limits(omega: float) -> tuple[float, float]:
    r = 10.0 ** RETARGET_DECADES
    return omega / r, omega * r


def _solve_real(el: Any, omega: float, t: complex) -> tuple[Element, str]:
    """A real pole/zero: the root frequency giving the phase of ``t`` (the gain takes the magnitude)."""
    lo, hi = _limits(omega)
    a_lo, a_hi = math.atan(omega / hi), math.atan(omega / lo)       # |phase| range of the factor
    zero = isinstance(el, RealZero)
    sign = 1.0 if zero != el.rhp else -1.0                           # phase sign of the factor
    rng = (a_lo, a_hi) if sign > 0 else (-a_hi, -a_lo)
    phi, clamped = _clamp_angle(cmath.phase(t), *rng)
    mag = omega / math.tan(abs(phi))
    new = type(el)(-mag if el.rhp else mag, rhp=el.rhp)
    note = (f"{el.label}: the phase is limited to ({math.degrees(rng[0]):.4g}, {math.degrees(rng[1]):.4g}) deg "
            f"at omega = {omega:g} rad/s (|omega| within {RETARGET_DECADES:g} decades); clamped") if clamped else ""
    return new, note


def _pair_phase(x: float, zeta: float) -> float:
    return math.atan2(2.0 * zeta * x, 1.0 - x * x)


def _solve_pair(el: Any, omega: float, t: complex) -> tuple[Element, str]:
    """A complex pair: (wn, zeta) matching ``t`` exactly if the ranges allow, else wn for the phase."""
    pole = isinstance(el, ComplexPole)
    v = 1.0 / t if pole else t                                     # wanted value of the quadratic factor
    lo, hi = _limits(omega)
    cls = type(el)
    if v.real < 1.0:
        x = math.sqrt(1.0 - v.real)
        zeta = v.imag / (2.0 * x)
        wn = omega / x
        ok = (-1.0 <= zeta <= 0.0) if el.rhp else (0.0 < zeta <= 1.0)
        if ok and lo <= wn <= hi:
            return cls(wn, zeta, rhp=el.rhp), ""
    if el.zeta == 0.0:
        return el, f"{el.label}: zero damping, the phase at omega = {omega:g} rad/s cannot move; clamped"
    xl, xh = omega / hi, omega / lo
    p_lo, p_hi = sorted((_pair_phase(xl, el.zeta), _pair_phase(xh, el.zeta)))
    phi, clamped = _clamp_angle(cmath.phase(v), p_lo, p_hi)
    x = _bisect(lambda xx: _pair_phase(xx, el.zeta), xl, xh, phi)
    note = (f"{el.label}: with zeta = {el.zeta:g} (kept) the phase is limited to "
            f"({math.degrees(-p_hi if pole else p_lo):.4g}, {math.degrees(-p_lo if pole else p_hi):.4g}) deg; "
            "clamped") if clamped else ""
    return cls(omega / x, el.zeta, rhp=el.rhp), note


def _solve_leadlag(el: LeadLag, omega: float, t: complex) -> tuple[Element, str]:
    """A lead/lag: both corners matching ``t`` exactly if possible, else the zero's corner for the phase."""
    lo, hi = _limits(omega)
    if t.imag != 0.0:
        v = (t.real - 1.0) / t.imag
        u = t.imag + t.real * v
        if u > 0 and v > 0 and u != v:
            wz, wp = omega / u, omega / v
            if lo <= wz <= hi and lo <= wp <= hi:
                return LeadLag(wz, wp), ""
    ap = math.atan(omega / el.omega_pole)
    rng = (math.atan(omega / hi) - ap, math.atan(omega / lo) - ap)
    phi, clamped = _clamp_angle(cmath.phase(t), *rng)
    wz = omega / math.tan(phi + ap)
    if wz == el.omega_pole:
        wz *= 1.0 + 1e-9
    note = (f"lead/lag: with omega_pole = {el.omega_pole:g} (kept) the phase is limited to "
            f"({math.degrees(rng[0]):.4g}, {math.degrees(rng[1]):.4g}) deg; clamped") if clamped else ""
    return LeadLag(wz, el.omega_pole), note


def _solve_notch(el: Notch, omega: float, t: complex) -> tuple[Element, str]:
    """A notch: the dampings matching ``t`` exactly (wn kept) if possible, else zeta_zero for the phase."""
    x = omega / el.wn
    d, q = 1.0 - x * x, 2.0 * x
    if t.imag != 0.0 and d != 0.0:
        zp = d * (t.real - 1.0) / (t.imag * q)
        zz = (t.imag * d + t.real * q * zp) / q
        if 0.0 <= zz < zp <= 1.0:
            return Notch(el.wn, zz, zp), ""
    top = el.zeta_pole * (1.0 - 1e-9)
    ph = (lambda z: math.atan2(q * z, d) - math.atan2(q * el.zeta_pole, d))
    p_lo, p_hi = sorted((ph(0.0), ph(top)))
    if d == 0.0:
        zz = min(el.zeta_pole * abs(t), top)
        return Notch(el.wn, zz, el.zeta_pole), "notch: at its centre frequency the notch only sets the depth"
    phi, clamped = _clamp_angle(cmath.phase(t), p_lo, p_hi)
    zz = _bisect(ph, 0.0, top, phi, log=False)
    note = (f"notch: with wn = {el.wn:g} and zeta_pole = {el.zeta_pole:g} (kept) the phase is limited to "
            f"({math.degrees(p_lo):.4g}, {math.degrees(p_hi):.4g}) deg; clamped") if clamped else ""
    return Notch(el.wn, zz, el.zeta_pole), note


def _solve(el: Element, omega: float, t: complex) -> tuple[Element, str]:
    if isinstance(el, (RealPole, RealZero)):
        return _solve_real(el, omega, t)
    if isinstance(el, (ComplexPole, ComplexZero)):
        return _solve_pair(el, omega, t)
    if isinstance(el, LeadLag):
        return _solve_leadlag(el, omega, t)
    if isinstance(el, Notch):
        return _solve_notch(el, omega, t)
    return el, f"{el.label} has no parameter that moves the phase: only the magnitude follows (by the gain)"


def retarget_info(shape: Shape, index: int, omega: float, L_target: complex, *, P0_value: complex) -> Retarget:
    """Move element ``index`` so that ``L0(j omega) = P0(j omega) G(j omega)`` goes to ``L_target``.

    The toolbox's graphics protocol: a real pole or zero moves its corner frequency for the wanted
    phase change and the gain compensates the magnitude; a complex pair, a lead/lag or a notch
    matches the target exactly when its ranges allow (the gain unchanged), else moves one parameter
    for the phase (the others kept) with the gain compensating; a gain, an integrator or a
    differentiator moves the magnitude only. Root frequencies stay within :data:`RETARGET_DECADES`
    decades of ``omega`` and dampings in their ranges: a target beyond them is clamped to the
    closest reachable phase, and the result says so.

    Parameters
    ----------
    shape : Shape
    index : int
        The element to move (0: the gain).
    omega : float
        The dragged marker's frequency (rad/s).
    L_target : complex
        The pointer as a loop value (``10**(dB/20) * exp(1j * radians(phase_deg))``).
    P0_value : complex
        ``P0(j omega)``, the nominal plant's response.

    Returns
    -------
    Retarget

    Examples
    --------
    >>> G = Shape((Gain(1.0), RealPole(1.0)))
    >>> r = retarget_info(G, 1, 1.0, 2.0 * np.exp(-0.3j), P0_value=1.0 + 0j)
    >>> r.status, round(float(abs(r.achieved - 2.0 * np.exp(-0.3j))), 12)
    ('exact', 0.0)
    """
    shape._check_index(index)
    w = _real("retarget", "omega", omega)
    if w <= 0:
        raise InputError(f"retarget: omega = {w:g} must be > 0")
    Lt, P0 = complex(L_target), complex(P0_value)
    s = 1j * w
    L0 = P0 * complex(shape.value(s))
    if not (cmath.isfinite(L0) and L0 != 0 and cmath.isfinite(Lt) and Lt != 0):
        raise InputError(f"retarget: the loop ({L0}) and the target ({Lt}) must be finite and nonzero")
    el = shape[index]
    t = complex(el.value(s)) * (Lt / L0)                           # the element's wanted value
    new, note = _solve(el, w, t)
    new_shape = shape.replace(index, new)
    k = new_shape.gain * abs(t) / abs(complex(new.value(s)))
    new_shape = new_shape.with_gain(k)
    got = P0 * complex(new_shape.value(s))
    if abs(got / Lt - 1.0) <= _EXACT_REL:
        status, msg = "exact", note or f"{el.label} moved: the loop is at the target"
    elif isinstance(new, (Gain, Integrator, Differentiator)):
        status, msg = "magnitude only", note or f"{el.label}: only the magnitude moved"
    else:
        status, msg = "clamped", note or f"{el.label}: the target is out of reach; the closest point is taken"
    return Retarget(new_shape, status, msg, got, Lt)


def retarget(shape: Shape, index: int, omega: float, L_target: complex, *, P0_value: complex) -> Shape:
    """The shape of :func:`retarget_info` (use that for the status and the message).

    Examples
    --------
    >>> G = Shape((Gain(1.0), RealZero(1.0)))
    >>> G2 = retarget(G, 1, 1.0, np.exp(0.5j), P0_value=1.0 + 0j)
    >>> round(float(np.angle(G2.value(1j))), 12)
    0.5
    """
    return retarget_info(shape, index, omega, L_target, P0_value=P0_value).shape
