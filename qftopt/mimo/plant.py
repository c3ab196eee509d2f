"""Uncertain plant matrices: an n x n matrix of plant expressions over one parameter box.

Every element is an :class:`~qftopt.plant.UncertainPlant` built on the *same* parameter box,
nominal point and delay parameter, so that one :class:`~qftopt.plant.PlantSamples` indexes
the same plants in every element. Responses are vectorized over frequencies x plants and
stacked into ``values[n_omega, n_plants, n, n]``.

Examples
--------
>>> P = MatrixPlant.from_expressions([["a/(s+1)", "1/(s+2)"], ["0", "2/(s+a)"]], {"a": (1, 2)})
>>> P.n, P.parameter_names
(2, ('a',))
>>> P.frequency_response([1.0], P.sample("grid", points=3)).shape
(1, 3, 2, 2)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..exceptions import InputError
from ..plant import PlantSamples, UncertainPlant

__all__ = ["MatrixPlant", "MatrixTemplateSet", "check_square_matrix"]


def check_square_matrix(matrix: Any, what: str = "plant matrix") -> list[list[Any]]:
    """The rows of a square matrix given as nested sequences, or an InputError naming the fault.

    Examples
    --------
    >>> check_square_matrix([["1", "2"], ["3", "4"]])
    [['1', '2'], ['3', '4']]
    >>> try:
    ...     check_square_matrix([["1", "2"], ["3"]])
    ... except InputError as err:
    ...     print(err)
    plant matrix: row 2 has 1 element but row 1 has 2 (rows of unequal length)
    """
    if isinstance(matrix, (str, bytes)) or not isinstance(matrix, Sequence) or len(matrix) == 0:
        raise InputError(f"{what}: expected a non-empty list of rows, got {type(matrix).__name__}")
    rows = []
    for i, row in enumerate(matrix):
        if isinstance(row, (str, bytes)) or not isinstance(row, Sequence):
            raise InputError(f"{what}: row {i + 1} is not a list of elements ({row!r})")
        rows.append(list(row))
    width = len(rows[0])
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != width:
            raise InputError(f"{what}: row {i} has {len(row)} element{'s' if len(row) != 1 else ''} but row 1 "
                             f"has {width} (rows of unequal length)")
    if width != len(rows):
        raise InputError(f"{what}: {len(rows)} x {width} is not square (sequential loop closing with a diagonal "
                         "controller needs as many inputs as outputs)")
    if width == 0:
        raise InputError(f"{what}: the rows are empty")
    return rows


class MatrixPlant:
    """An ``n x n`` uncertain plant matrix over one parameter box.

    Parameters
    ----------
    elements : list of list of UncertainPlant
        ``elements[i][j]`` is ``p_(i+1)(j+1)``; all over the same parameter names (in the
        same order) and nominal point.
    name : str, optional

    Examples
    --------
    >>> P = MatrixPlant.from_expressions([["1/(s+k)"]], {"k": (1, 2)})
    >>> P.n, P.siso().expression
    (1, '1/(s+k)')
    """

    def __init__(self, elements: Sequence[Sequence[UncertainPlant]], *, name: str | None = None):
        rows = check_square_matrix(elements, "plant matrix")
        first = rows[0][0]
        for i, row in enumerate(rows):
            for j, el in enumerate(row):
                if not isinstance(el, UncertainPlant):
                    raise InputError(f"plant matrix element ({i + 1}, {j + 1}) is not an UncertainPlant")
                if el.parameter_names != first.parameter_names:
                    raise InputError(f"plant matrix element ({i + 1}, {j + 1}) has parameters {el.parameter_names}, "
                                     f"element (1, 1) has {first.parameter_names}: one box for the whole matrix")
                if el.nominal != first.nominal:
                    raise InputError(f"plant matrix element ({i + 1}, {j + 1}) has another nominal point")
        self._rows = tuple(tuple(r) for r in rows)
        self.name = name

    # -------------------------------------------------------------- constructors
    @classmethod
    def from_expressions(cls, matrix: Sequence[Sequence[str]], parameters: Mapping[str, Any],
                         nominal: Mapping[str, float] | None = None, *,
                         delay: float | tuple[float, float] | str | None = None,
                         name: str | None = None) -> "MatrixPlant":
        """A plant matrix from safe expressions in ``s`` and the parameters (one box).

        Each element is parsed by :meth:`UncertainPlant.from_expression` with the same
        ``parameters``, ``nominal`` and ``delay`` (a delay common to every element); a delay
        of one element is written in it, ``exp(-0.5*s)/(s+1)``. ``"0"`` is an exact zero.
        A parse error names the element.

        Examples
        --------
        >>> P = MatrixPlant.from_expressions([["a/(s*s+0.03*a*s+10)", "(3+0.5*a)/(s*s+0.03*a*s+10)"],
        ...                                   ["1/(s*s+0.03*a*s+10)", "8/(s*s+0.03*a*s+10)"]],
        ...                                  {"a": (6, 8)}, {"a": 6})
        >>> P.nominal
        {'a': 6.0}
        """
        rows = check_square_matrix(matrix, "plant matrix")
        names = list(parameters)
        out = []
        for i, row in enumerate(rows):
            prow = []
            for j, expr in enumerate(row):
                if not isinstance(expr, str):
                    raise InputError(f"plant matrix element ({i + 1}, {j + 1}) must be an expression string, "
                                     f"got {type(expr).__name__}")
                if not expr.strip():
                    raise InputError(f"plant matrix element ({i + 1}, {j + 1}) is empty (write \"0\" for a zero)")
                try:
                    el = UncertainPlant.from_expression(expr, parameters, nominal, delay=delay,
                                                        name=f"p{i + 1}{j + 1}")
                except InputError as err:
                    raise type(err)(f"plant matrix element ({i + 1}, {j + 1}) {expr!r}: {err}") from None
                prow.append(el)
            out.append(prow)
        del names
        return cls(out, name=name)

    # -------------------------------------------------------------- properties
    @property
    def n(self) -> int:
        """Number of inputs (= outputs)."""
        return len(self._rows)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n, self.n)

    @property
    def elements(self) -> tuple[tuple[UncertainPlant, ...], ...]:
        return self._rows

    def element(self, i: int, j: int) -> UncertainPlant:
        """Element ``(i, j)``, 0-based (``p_(i+1)(j+1)``)."""
        if not (0 <= i < self.n and 0 <= j < self.n):
            raise InputError(f"element ({i + 1}, {j + 1}) is outside the {self.n} x {self.n} plant matrix")
        return self._rows[i][j]

    @property
    def _ref(self) -> UncertainPlant:
        return self._rows[0][0]

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self._ref.parameter_names

    @property
    def uncertain_names(self) -> tuple[str, ...]:
        return self._ref.uncertain_names

    @property
    def nominal(self) -> dict:
        return self._ref.nominal

    @property
    def bounds(self) -> dict:
        return self._ref.bounds

    @property
    def is_rational(self) -> bool:
        return all(el.is_rational for row in self._rows for el in row)

    @property
    def expressions(self) -> list[list[str | None]]:
        return [[el.expression for el in row] for row in self._rows]

    def __repr__(self) -> str:
        return f"MatrixPlant({self.n}x{self.n}, parameters={self.parameter_names})"

    def siso(self) -> UncertainPlant:
        """The element of a 1 x 1 matrix (the SISO plant); an InputError for n > 1."""
        if self.n != 1:
            raise InputError(f"a {self.n} x {self.n} plant matrix is not SISO")
        return self._rows[0][0]

    # -------------------------------------------------------------- sampling / responses
    def sample(self, method: str = "grid", **kwargs: Any) -> PlantSamples:
        """Plants of the box, as :meth:`UncertainPlant.sample` (the same points for every element)."""
        s = self._ref.sample(method, **kwargs)
        return PlantSamples(s.names, s.values, s.nominal_index, None, s.method)

    def _samples(self, samples: PlantSamples | None) -> PlantSamples:
        if samples is None:
            return self.sample("grid", points=1)
        if not isinstance(samples, PlantSamples):
            raise InputError(f"samples must be PlantSamples (from MatrixPlant.sample), got {type(samples).__name__}")
        return samples

    def frequency_response(self, omega: Any, samples: PlantSamples | None = None, *,
                           check_finite: bool = True) -> np.ndarray:
        """``P(j omega)`` of every sample, shape ``(n_omega, n_samples, n, n)``.

        Examples
        --------
        >>> P = MatrixPlant.from_expressions([["1/(s+k)", "0"], ["1", "2/(s+1)"]], {"k": (1, 2)})
        >>> np.round(P.frequency_response([1.0])[0, 0], 3).tolist()
        [[(0.462-0.308j), 0j], [(1+0j), (1-1j)]]
        """
        smp = self._samples(samples)
        blocks = []
        for i, row in enumerate(self._rows):
            for j, el in enumerate(row):
                try:
                    blocks.append(el.frequency_response(omega, smp, check_finite=check_finite))
                except InputError as err:
                    raise InputError(f"plant matrix element ({i + 1}, {j + 1}): {err}") from None
        vals = np.stack(blocks, axis=-1)
        return vals.reshape(vals.shape[:2] + (self.n, self.n))

    def evaluate(self, s: Any, params: Mapping[str, Any] | None = None) -> np.ndarray:
        """``P(s)`` at complex ``s`` (any shape), one parameter point (default nominal): shape ``s.shape + (n, n)``."""
        vals = [np.asarray(el.evaluate(s, params)) for row in self._rows for el in row]
        out = np.stack(np.broadcast_arrays(*vals), axis=-1)
        return out.reshape(out.shape[:-1] + (self.n, self.n))

    def rational_models(self, samples: PlantSamples | None = None) -> list[list[Any]] | None:
        """The rational models (:class:`~qftopt.plant.RationalModels`) of every element at the samples,
        ``models[i][j]``; None when some element is not rational times a delay."""
        if not self.is_rational:
            return None
        smp = self._samples(samples)
        params = smp.param_arrays()
        return [[el.rational_models(params) for el in row] for row in self._rows]

    def singular_plants(self, omega: Any, samples: PlantSamples, rtol: float = 1e-10) -> np.ndarray:
        """Boolean (n_omega, n_samples): where ``P(j omega)`` is numerically singular (``|det P|`` below
        ``rtol`` times the product of its row norms)."""
        V = self.frequency_response(omega, samples)
        det = np.abs(np.linalg.det(V))
        scale = np.prod(np.linalg.norm(V, axis=-1), axis=-1)
        return det <= rtol * np.maximum(scale, 1e-300)


@dataclass(frozen=True, eq=False)
class MatrixTemplateSet:
    """Templates of a plant matrix: ``values[n_omega, n_plants, n, n]`` at the design frequencies.

    Parameters
    ----------
    omega : ndarray, shape (n_omega,)
    values : ndarray, shape (n_omega, n_plants, n, n)
    nominal_index : int
    plant : MatrixPlant, optional
    samples : PlantSamples, optional

    Examples
    --------
    >>> P = MatrixPlant.from_expressions([["1/(s+k)", "0.1"], ["0.2", "2/(s+1)"]], {"k": (1, 2)})
    >>> ts = MatrixTemplateSet.from_plant(P, [0.1, 1.0], points=3)
    >>> ts.values.shape, ts.n
    ((2, 3, 2, 2), 2)
    """

    omega: np.ndarray
    values: np.ndarray
    nominal_index: int = 0
    plant: Any = field(default=None, repr=False)
    samples: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        om = np.asarray(self.omega, dtype=float).ravel()
        if om.size == 0 or np.any(~np.isfinite(om)) or np.any(om <= 0) or np.any(np.diff(om) <= 0):
            raise InputError("design frequencies must be positive, finite and strictly increasing")
        vals = np.asarray(self.values, dtype=complex)
        if vals.ndim != 4 or vals.shape[0] != om.size or vals.shape[2] != vals.shape[3]:
            raise InputError(f"values must have shape (n_omega, n_plants, n, n) = ({om.size}, m, n, n); "
                             f"got {vals.shape}")
        if not np.all(np.isfinite(vals)):
            i, k = np.argwhere(~np.all(np.isfinite(vals), axis=(2, 3)))[0]
            raise InputError(f"plant {k} has a non-finite response at omega={om[i]:g} rad/s")
        if not 0 <= int(self.nominal_index) < vals.shape[1]:
            raise InputError(f"nominal_index {self.nominal_index} out of range for {vals.shape[1]} plants")
        object.__setattr__(self, "omega", om)
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "nominal_index", int(self.nominal_index))

    @classmethod
    def from_plant(cls, plant: MatrixPlant, omega: Any, *, sampling: str = "grid", points: Any = None,
                   samples: int | None = None, seed: Any = None, check_singular: bool = True) -> "MatrixTemplateSet":
        """Templates of every sampled plant of the box at ``omega`` (a singular plant matrix is an
        InputError naming the plant and the frequency).

        Examples
        --------
        >>> P = MatrixPlant.from_expressions([["1", "1"], ["1", "k"]], {"k": (0.5, 1.5)})
        >>> try:
        ...     MatrixTemplateSet.from_plant(P, [1.0], points=3)
        ... except InputError as err:
        ...     print(str(err)[:59])
        the plant matrix is singular at omega = 1 rad/s for plant 1
        """
        kw = {"points": points} if sampling in ("grid", "edges", "list") else {"samples": samples, "seed": seed}
        if sampling in ("grid", "edges") and points is None:
            kw = {}
        smp = plant.sample(sampling, **kw)
        om = np.asarray(omega, dtype=float).ravel()
        vals = plant.frequency_response(om, smp)
        if check_singular:
            sing = plant.singular_plants(om, smp)
            if np.any(sing):
                i, k = np.argwhere(sing)[0]
                at = ", ".join(f"{n}={v:g}" for n, v in zip(smp.names, smp.values[k]))
                raise InputError(f"the plant matrix is singular at omega = {om[i]:g} rad/s for plant {k} ({at}): "
                                 "det P(j omega) = 0; sequential loop closing and its equivalent plants need "
                                 "an invertible plant matrix")
        nom = smp.nominal_index if smp.nominal_index is not None else 0
        return cls(om, vals, nom, plant, smp)

    @property
    def n(self) -> int:
        return self.values.shape[2]

    @property
    def n_omega(self) -> int:
        return self.values.shape[0]

    @property
    def n_plants(self) -> int:
        return self.values.shape[1]

    @property
    def dt(self) -> None:
        return None

    def response(self, omega: Any) -> np.ndarray:
        """Responses of the same plants at any frequencies, shape ``(n_omega, n_plants, n, n)``."""
        if self.plant is None or self.samples is None:
            om = np.atleast_1d(np.asarray(omega, dtype=float))
            hit = [np.flatnonzero(np.isclose(self.omega, w, rtol=1e-12, atol=0)) for w in om]
            if all(h.size for h in hit):
                return self.values[[int(h[0]) for h in hit]]
            raise InputError("these matrix templates are known only at their design frequencies")
        return self.plant.frequency_response(omega, self.samples)

    def element(self, i: int, j: int) -> np.ndarray:
        """Values of element ``(i, j)`` (0-based), shape (n_omega, n_plants)."""
        if not (0 <= i < self.n and 0 <= j < self.n):
            raise InputError(f"element ({i + 1}, {j + 1}) is outside the {self.n} x {self.n} plant matrix")
        return self.values[:, :, i, j]
