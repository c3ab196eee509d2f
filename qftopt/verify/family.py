"""The plant family a verification checks: dense samples of a parameter box, or a fixed set.

An :class:`~qftopt.plant.UncertainPlant` is a *box*: its default dense set is
every edge of the parameter box densely sampled (the vertices included) plus
an interior grid, and the worst-case search (:mod:`.worst_case`) then looks
between those samples.  A :class:`~qftopt.templates.TemplateSet` without a
plant (FRD data, LTI equivalents of a nonlinear plant) is a fixed *sampled*
set: it is checked plant by plant and says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from ..exceptions import InputError
from .stability import plant_rows

__all__ = ["Family", "family_of", "dense_samples", "sampling_options"]

_SAMPLING_KEYS = ("method", "points", "samples", "seed")
_INTERIOR_BUDGET = 1000     # interior grid: about this many plants at most ...
_INTERIOR_MAX_POINTS = 20   # ... and at most this many points per parameter
_EDGE_BUDGET = 1000         # points on the edges of the box, about
_EDGE_MAX_POINTS = 65       # points per edge at most


@dataclass(eq=False)
class Family:
    """The plants checked, and how they can be evaluated.

    Attributes
    ----------
    response : callable or None
        ``response(omega) -> (n_omega, n_plants)`` complex responses.
    n_plants, nominal_index : int
    models : RationalModels or None
    design_omega : ndarray or None
    fixed_values : (omega, values) or None
        Frequency-response data known at its design frequencies only.
    plant : UncertainPlant or None
        The box (for the worst-case search).
    samples : PlantSamples or None
        The parameter values behind the columns.
    kind : {"box", "sampled", "frd"}
    exact_models : bool
        The responses *are* the rational models (limits are exact); False
        when the models only approximate the responses (fits).
    n_edge, n_interior : int
    dt : float or None
        ``None`` for continuous plants; the sample time ``T`` of a sampled
        family (:mod:`.discrete`): ``response`` and :meth:`evaluate` then
        give ``H(exp(j omega T))`` at the physical ``omega`` in ``[0, pi/T]``,
        ``models`` is a :class:`~qftopt.zoh.SampledModels` and :attr:`rows`
        is empty (the s-plane machinery does not apply; the w' image is
        :attr:`w_models`).
    """

    response: Callable[[np.ndarray], np.ndarray] | None
    n_plants: int
    nominal_index: int
    models: Any
    design_omega: np.ndarray | None
    fixed_values: tuple | None = None
    plant: Any = None
    samples: Any = None
    kind: str = "sampled"
    exact_models: bool = False
    n_edge: int = 0
    n_interior: int = 0
    dt: float | None = None

    def evaluate(self, omega: np.ndarray) -> np.ndarray:
        """Responses of every plant at ``omega`` (rad/s), shape (n_omega, n_plants)."""
        omega = np.asarray(omega, dtype=float)
        if self.response is not None:
            vals = np.asarray(self.response(omega), dtype=complex)
            if vals.shape != (omega.size, self.n_plants):
                raise InputError(f"plant response has shape {vals.shape}, expected {(omega.size, self.n_plants)}")
            return vals
        om0, vals0 = self.fixed_values
        idx = np.array([int(np.argmin(np.abs(om0 - w))) for w in omega], dtype=int)
        if not np.allclose(om0[idx], omega, rtol=1e-9, atol=0):
            raise InputError("this template set is frequency-response data known only at its design frequencies: "
                             "it cannot be evaluated on another grid (give a plant, rational models or a "
                             "response function)")
        return vals0[idx]

    @property
    def rows(self) -> list[tuple]:
        """Rational models as ``[(num, den, delay), ...]`` (empty without models)."""
        cached = self.__dict__.get("_rows")
        if cached is None:
            cached = plant_rows(self.models) if self.models is not None and self.dt is None else []
            self.__dict__["_rows"] = cached
        return cached

    @property
    def w_models(self) -> Any:
        """The w' image of a sampled family's models (:func:`.discrete.w_image`); the models
        themselves when continuous (None without models)."""
        if self.dt is None or self.models is None:
            return self.models
        cached = self.__dict__.get("_w_models")
        if cached is None:
            from .discrete import w_image

            cached = w_image(self.models)
            self.__dict__["_w_models"] = cached
        return cached

    def parameters(self, j: int) -> dict | None:
        """Parameter values of plant ``j`` (``None`` when unknown)."""
        if self.samples is None or j < 0:
            return None
        return {k: float(v) for k, v in zip(self.samples.names, self.samples.values[j])}


def sampling_options(plant: Any, plants: Mapping[str, Any] | str | None) -> dict:
    """Sampling options of ``verify(plants=...)``: ``"dense"`` (default) or a dict for
    :meth:`UncertainPlant.sample`.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+a)", {"k": (1, 2), "a": (1, 2)})
    >>> sampling_options(p, None)["method"], sampling_options(p, {"points": 3})
    ('dense', {'points': 3, 'method': 'grid'})
    """
    if plants is None or (isinstance(plants, str) and plants == "dense"):
        return {"method": "dense"}
    if not isinstance(plants, Mapping):
        raise InputError(f"plants must be \"dense\" or a dict of sampling options (method, points, samples, "
                         f"seed), got {plants!r}")
    bad = [k for k in plants if k not in _SAMPLING_KEYS]
    if bad:
        raise InputError(f"plants: unknown sampling option {bad[0]!r} (valid: {', '.join(_SAMPLING_KEYS)})")
    opts = dict(plants)
    opts.setdefault("method", "grid")
    return opts


def dense_samples(plant: Any) -> tuple[Any, int, int]:
    """The default dense set of a box: its edges and an interior grid.

    Every edge of the box gets ``m`` equally spaced points (vertices
    included; ``m`` from a budget of about 1000 edge points, at most 65 an
    edge), the interior a full grid of ``n`` points a parameter (``n`` at
    most 20, about 1000 plants at most, at least 3): the worst-case search
    looks between them.

    Returns
    -------
    samples : PlantSamples
    n_edge, n_interior : int
        How many of the samples lie on the edges, and elsewhere.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+a)", {"k": (1, 2), "a": (1, 2)})
    >>> s, n_edge, n_int = dense_samples(p)
    >>> len(s), n_edge, n_int
    (653, 328, 325)
    """
    d = len(plant.uncertain_names)
    if d == 0:
        s = plant.sample("grid")
        return s, 0, len(s)
    n = max(3, min(_INTERIOR_MAX_POINTS, int(math.floor(_INTERIOR_BUDGET ** (1.0 / d) + 1e-9))))
    n_edges = d * 2 ** (d - 1)
    m = int(np.clip(math.ceil(_EDGE_BUDGET / n_edges), 2, _EDGE_MAX_POINTS))
    edges = plant.sample("edges", points=max(m, 2), include_nominal=False).values
    grid = plant.sample("grid", points=n, include_nominal=False).values
    allpts = np.concatenate([edges, grid])
    _, first = np.unique(allpts, axis=0, return_index=True)
    allpts = allpts[np.sort(first)]
    samples = plant.sample("list", points=allpts)
    lo = np.array([plant.bounds[k][0] for k in samples.names])
    hi = np.array([plant.bounds[k][1] for k in samples.names])
    unc = [samples.names.index(k) for k in plant.uncertain_names]
    v = samples.values[:, unc]
    at_bound = (np.isclose(v, lo[unc]) | np.isclose(v, hi[unc])).sum(axis=1)
    n_edge = int(np.sum(at_bound >= d - 1))
    return samples, n_edge, len(samples) - n_edge


def _box_family(plant: Any, plants: Mapping[str, Any] | str | None, design_omega: np.ndarray | None) -> Family:
    opts = sampling_options(plant, plants)
    method = opts.pop("method")
    if method == "dense":
        samples, n_edge, n_int = dense_samples(plant)
    else:
        samples = plant.sample(method, **opts)
        n_edge, n_int = 0, len(samples)
    fn = lambda w: plant.frequency_response(w, samples, check_finite=False)  # noqa: E731
    return Family(fn, len(samples), int(samples.nominal_index), samples.models, design_omega, plant=plant,
                  samples=samples, kind="box", exact_models=samples.models is not None, n_edge=n_edge,
                  n_interior=n_int)


def _template_family(obj: Any, dom: np.ndarray | None) -> Family:
    if obj.response_fn is not None:
        fn, exact = obj.response, False
    elif obj.plant is not None and obj.samples is not None:
        plant, samples = obj.plant, obj.samples
        fn, exact = (lambda w: plant.frequency_response(w, samples, check_finite=False)), True  # noqa: E731
    elif obj.models is not None:
        models = obj.models
        fn, exact = (lambda w: models.freqresp(w, check_finite=False)), True  # noqa: E731
    else:
        return Family(None, obj.n_plants, obj.nominal_index, None, dom, (obj.omega, obj.values), kind="frd",
                      n_interior=obj.n_plants)
    box = obj.plant is not None and obj.samples is not None
    return Family(fn, obj.n_plants, obj.nominal_index, obj.models, dom, plant=obj.plant if box else None,
                  samples=obj.samples, kind="box" if box else "sampled",
                  exact_models=exact and obj.models is not None, n_interior=obj.n_plants)


def family_of(obj: Any, plants: Mapping[str, Any] | str | None, design_omega: Any) -> Family:
    """The family to verify: an UncertainPlant (box), or a TemplateSet (its plant resampled with
    ``plants``, else its own plants as a sampled set).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    >>> fam = family_of(p, {"points": 4}, [1.0])
    >>> fam.kind, fam.n_plants
    ('box', 5)
    """
    from ..plant import UncertainPlant
    from ..templates import TemplateSet
    from .discrete import sampled_dt, sampled_family

    dom = None
    if design_omega is not None:
        dom = np.unique(np.atleast_1d(np.asarray(design_omega, dtype=float)).ravel())
        if dom.size == 0 or not np.all(np.isfinite(dom)) or np.any(dom <= 0):
            raise InputError("design_omega must be positive finite frequencies in rad/s")
    dt = sampled_dt(obj)
    if dt is not None:
        return sampled_family(obj, plants, dom, dt)
    if isinstance(obj, UncertainPlant):
        return _box_family(obj, plants, dom)
    if isinstance(obj, TemplateSet):
        dom = obj.omega if dom is None else dom
        if plants is not None:
            if obj.plant is None:
                raise InputError("plants= resamples the templates' plant, but this TemplateSet has no plant "
                                 "(it was not built with TemplateSet.from_plant)")
            return _box_family(obj.plant, plants, dom)
        return _template_family(obj, dom)
    raise InputError(f"verify needs a TemplateSet or an UncertainPlant, got {type(obj).__name__}")
