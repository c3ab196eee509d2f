"""Result objects of :func:`qftopt.verify`: the per-spec rows, the worst cases found, the coverage."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ._common import _index_list, _jsonable_float

__all__ = ["NominalMargins", "SpecCheck", "WorstCase", "Coverage", "Verification"]


class NominalMargins(NamedTuple):
    """Classical stability margins of the nominal loop ``L0 = G P0`` (information only).

    Attributes
    ----------
    gm_db : float
        Gain margin in dB at the phase crossover (``arg L0 = -180`` mod 360)
        whose margin is closest to 0 dB: positive means the gain may grow by
        that much; ``inf`` without a phase crossover on the grid.
    pm_deg : float
        Smallest phase margin over the gain crossovers, ``180 + arg L0``
        wrapped to (-180, 180]; ``inf`` when ``|L0|`` never crosses 1.
    crossover : float
        First frequency (rad/s) where ``|L0|`` falls to 1; ``nan`` if none.

    Examples
    --------
    >>> NominalMargins(6.0, 45.0, 1.0).pm_deg
    45.0
    """

    gm_db: float
    pm_deg: float
    crossover: float

    def to_dict(self) -> dict:
        """JSON-ready dict (non-finite values as in :func:`qftopt.io.to_jsonable`).

        Examples
        --------
        >>> NominalMargins(float("inf"), 45.0, 1.0).to_dict()
        {'gm_db': 'inf', 'pm_deg': 45.0, 'crossover': 1.0}
        """
        return {"gm_db": _jsonable_float(self.gm_db), "pm_deg": _jsonable_float(self.pm_deg),
                "crossover": _jsonable_float(self.crossover)}


@dataclass(frozen=True)
class WorstCase:
    """A worst point of one spec: where (frequency, plant) its margin is largest.

    Attributes
    ----------
    kind : str
        The spec's kind.
    spec_index : int
        Position of the spec in the list given to :func:`qftopt.verify`.
    margin_db : float
        The margin there (dB; positive = violated).
    omega : float
        Frequency (rad/s); ``0.0`` for the limit ``omega -> 0`` and ``inf``
        for ``omega -> inf``.
    plant : int
        Index of the plant in the checked family, ``-1`` for a plant found by
        the worst-case search (then ``parameters`` says which).
    parameters : dict or None
        Parameter values of the plant (``UncertainPlant`` families).
    source : str
        ``"grid"`` (dense grid), ``"refined"`` (local frequency maximization),
        ``"limit"`` (``omega -> 0`` or ``inf`` from the rational models) or
        ``"search"`` (local maximization over parameters and frequency).
    plant_low, parameters_low : int, dict or None
        For a tracking spread without prefilter: the plant of smallest ``|T|``
        (``plant``/``parameters`` is the plant of largest ``|T|``).

    Examples
    --------
    >>> w = WorstCase("robust_stability", 0, 0.4, 12.0, -1, {"k": 2.0}, "search")
    >>> w.to_dict()["parameters"], w.violated(1e-6)
    ({'k': 2.0}, True)
    """

    kind: str
    spec_index: int
    margin_db: float
    omega: float
    plant: int
    parameters: dict | None
    source: str
    plant_low: int = -1
    parameters_low: dict | None = None

    def violated(self, tol_db: float) -> bool:
        """Whether this point violates the spec by more than ``tol_db``."""
        return bool(not math.isnan(self.margin_db) and self.margin_db > tol_db)

    def describe(self) -> str:
        """Where, in words: frequency and plant."""
        if self.omega == 0.0:
            where = "as omega -> 0"
        elif math.isinf(self.omega):
            where = "as omega -> inf"
        else:
            where = f"at omega = {self.omega:.5g} rad/s"
        who = _plant_text(self.plant, self.parameters)
        if self.plant_low >= 0 or self.parameters_low is not None:
            who += f" vs {_plant_text(self.plant_low, self.parameters_low)}"
        return f"{where} ({who})"

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        d = {"kind": self.kind, "spec_index": int(self.spec_index), "margin_db": _jsonable_float(self.margin_db),
             "omega": _jsonable_float(self.omega), "plant": int(self.plant),
             "parameters": None if self.parameters is None else {k: float(v) for k, v in self.parameters.items()},
             "source": self.source}
        if self.plant_low >= 0 or self.parameters_low is not None:
            d["plant_low"] = int(self.plant_low)
            d["parameters_low"] = (None if self.parameters_low is None else
                                   {k: float(v) for k, v in self.parameters_low.items()})
        return d


def _plant_text(index: int, params: dict | None) -> str:
    if params:
        return "plant " + ", ".join(f"{k} = {v:.6g}" for k, v in params.items())
    return f"plant {index}" if index >= 0 else "a searched plant"


@dataclass(frozen=True)
class Coverage:
    """What the verification looked at, and how.

    Attributes
    ----------
    omega_range : (float, float)
        Lowest and highest grid frequency (rad/s).
    n_omega : int
        Grid points (after refinement).
    limits : str
        How ``omega -> 0`` and ``omega -> inf`` were checked for the specs
        without a band: ``"exact"`` (from the rational models), ``"models"``
        (from rational models that fit the responses), ``"sampled"``
        (the family has no rational model: the grid ends only), ``"none"``
        (every spec has a band), or ``"grid"`` (an explicit ``omega`` was given).
    frequency : str
        One sentence on how the grid was built.
    family : str
        ``"box"`` (an UncertainPlant: edges, interior grid and worst-case
        search), ``"sampled"`` (a fixed set of plants, checked as sampled)
        or ``"frd"`` (frequency-response data at the design frequencies only).
    n_plants : int
        Plants of the checked set.
    n_edge_plants, n_interior_plants : int
        Of those, on the edges of the box and inside it (box families).
    search_starts, search_evaluations, search_plants : int
        Worst-case search: local maximizations run, plant evaluations, and
        distinct plants visited (every one checked for stability).
    search_s : float
        Time of the worst-case search (s).
    notes : tuple of str
    extra_omega : tuple of float
        Frequencies added on request (``verify_frequencies``), all in the grid.
    dt : float or None
        ``None``: a continuous loop.  The sample time ``T`` of a sampled loop
        (:mod:`.discrete`): the frequencies are physical, on ``(0, pi/T]``,
        the limits are ``z = 1`` and ``z = -1``, and what is certified is the
        loop at the sampling instants.
    """

    omega_range: tuple
    n_omega: int
    limits: str
    frequency: str
    family: str
    n_plants: int
    n_edge_plants: int = 0
    n_interior_plants: int = 0
    search_starts: int = 0
    search_evaluations: int = 0
    search_plants: int = 0
    search_s: float = 0.0
    notes: tuple = ()
    extra_omega: tuple = ()
    dt: float | None = None

    def describe(self) -> str:
        """A short paragraph: the frequency range, the limits, the plants, the search.

        Examples
        --------
        >>> c = Coverage((1e-3, 1e4), 1500, "exact", "log grid", "sampled", 12)
        >>> "12 plants" in c.describe()
        True
        """
        lim = {"exact": "the limits omega -> 0 and omega -> inf checked exactly from the rational models",
               "models": "the limits omega -> 0 and omega -> inf checked from the family's rational models "
                         "(fits of its responses)",
               "sampled": "no rational model: the limits are not checked beyond the grid ends",
               "none": "every spec has a band",
               "grid": "the given grid only",
               "extreme": "the limits omega -> 0 and omega -> inf evaluated on the MIMO loop at 1e-6 x the lowest "
                          "and 1e6 x the highest grid frequency"}.get(self.limits, self.limits)
        if self.dt is not None and self.limits in ("exact", "models"):
            lim = ("the limits omega -> 0 (z = 1) and omega -> pi/T (z = -1) checked exactly from the w' images "
                   "of the " + ("pulse transfer functions" if self.limits == "exact" else
                                "family's rational models (fits of its responses)"))
        extra = f", with the {len(self.extra_omega)} verify_frequencies" if self.extra_omega else ""
        txt = (f"Frequencies: {self.n_omega} points in [{self.omega_range[0]:.3g}, {self.omega_range[1]:.3g}] "
               f"rad/s ({self.frequency}{extra}); {lim}. ")
        if self.family == "box":
            txt += (f"Plants: {self.n_plants} of the parameter box ({self.n_edge_plants} on its edges, "
                    f"{self.n_interior_plants} inside), then a worst-case search: {self.search_starts} local "
                    f"maximizations over parameters and frequency, {self.search_evaluations} evaluations, "
                    f"{self.search_plants} plants visited, each checked for stability ({self.search_s:.2f} s).")
        elif self.family == "sampled":
            txt += (f"Plants: a sampled check of the {self.n_plants} plants of the family (no parameter box to "
                    f"search between them).")
        else:
            txt += f"Plants: {self.n_plants}, known at the design frequencies only."
        if self.dt is not None:
            txt += (f" Sampled loop (T = {self.dt:g} s): this certifies the loop at the sampling instants "
                    f"(z = exp(j omega T), omega on (0, pi/T = {math.pi / self.dt:.6g}] rad/s); what happens between "
                    "the samples is a separate check, a simulation of the hybrid loop (verify(..., intersample=True)).")
            if self.family == "box":
                txt += " Stability between the sampled plants: searched, not proven (no interval proof for sampled plants)."
        return txt

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {"omega_range": [float(self.omega_range[0]), float(self.omega_range[1])],
                "n_omega": int(self.n_omega), "limits": self.limits, "frequency": self.frequency,
                "family": self.family, "n_plants": int(self.n_plants), "n_edge_plants": int(self.n_edge_plants),
                "n_interior_plants": int(self.n_interior_plants), "search_starts": int(self.search_starts),
                "search_evaluations": int(self.search_evaluations), "search_plants": int(self.search_plants),
                "search_s": float(self.search_s), "notes": list(self.notes),
                "extra_omega": [float(w) for w in self.extra_omega], "dt": self.dt, "text": self.describe()}


@dataclass(frozen=True, eq=False)
class SpecCheck:
    """Result of one specification over its whole band.

    Attributes
    ----------
    kind : str
        The spec's ``kind`` (``"robust_stability"``, ``"tracking"``, ...).
    description : str
        The spec's one-line description.
    worst_margin_db : float
        Largest margin (dB) over the band and the plants, including the
        limits, the local refinements and the worst-case search; positive =
        violated.  ``nan`` when the band holds no grid point (not checked).
    at_omega : float
        Frequency (rad/s) of the worst margin (``0.0`` / ``inf`` for a limit).
    at_plant : int
        Plant index of the worst margin (``-1``: a plant found by the search).
    design_margins_db : dict
        ``{omega: worst margin over the plants (dB)}`` at each design
        frequency where the spec applies.
    violated_fraction : float
        Fraction of the band (measured in log frequency on the grid) where
        some plant violates the spec by more than the tolerance.
    omega : ndarray
        The grid frequencies inside the band (rad/s).
    margin_db : ndarray
        Worst margin over the sampled plants at each of ``omega`` (dB).
    tol_db : float
    band : (float, float)
        The band checked (rad/s): ``(0, inf)`` for a spec without one (``(0, pi/T)``
        for a sampled loop).
    limits_db : dict
        ``{"0": margin, "inf": margin}`` of the limits where they were checked.
    worst : WorstCase or None
        The worst point, with its plant's parameters when known.

    Examples
    --------
    >>> c = SpecCheck("sensitivity", "s", -1.0, 2.0, 0, {1.0: -2.0}, 0.0)
    >>> c.ok
    True
    """

    kind: str
    description: str
    worst_margin_db: float
    at_omega: float
    at_plant: int
    design_margins_db: dict
    violated_fraction: float
    omega: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    margin_db: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    tol_db: float = 1e-6
    band: tuple = (0.0, math.inf)
    limits_db: dict = field(default_factory=dict)
    worst: WorstCase | None = None

    @property
    def ok(self) -> bool:
        """Whether the spec holds (within ``tol_db``) on the whole band.

        Examples
        --------
        >>> SpecCheck("sensitivity", "s", 0.5, 2.0, 0, {}, 0.1).ok
        False
        """
        return bool(not np.isnan(self.worst_margin_db) and self.worst_margin_db <= self.tol_db)

    def to_dict(self) -> dict:
        """JSON-ready dict: ``kind``, ``description``, ``worst_margin_db``, ``at_omega``, ``at_plant``,
        ``design_margins_db`` (list of ``{omega, margin_db}``), ``violated_fraction``, ``band``,
        ``limits_db``, ``worst``.

        Examples
        --------
        >>> SpecCheck("sensitivity", "s", -1.0, 2.0, 0, {1.0: -2.0}, 0.0).to_dict()["design_margins_db"]
        [{'omega': 1.0, 'margin_db': -2.0}]
        """
        return {
            "kind": self.kind,
            "description": self.description,
            "ok": self.ok,
            "worst_margin_db": _jsonable_float(self.worst_margin_db),
            "at_omega": _jsonable_float(self.at_omega),
            "at_plant": int(self.at_plant),
            "at_parameters": None if self.worst is None or self.worst.parameters is None else
            {k: float(v) for k, v in self.worst.parameters.items()},
            "design_margins_db": [{"omega": float(w), "margin_db": _jsonable_float(m)}
                                  for w, m in self.design_margins_db.items()],
            "violated_fraction": float(self.violated_fraction),
            "band": [_jsonable_float(self.band[0]), _jsonable_float(self.band[1])],
            "limits_db": {k: _jsonable_float(v) for k, v in self.limits_db.items()},
            "worst": None if self.worst is None else self.worst.to_dict(),
        }


@dataclass(frozen=True, eq=False)
class Verification:
    """Result of :func:`qftopt.verify` (in the spirit of scipy's ``OptimizeResult``).

    Attributes
    ----------
    feasible : bool
        Every spec margin is ``<= tol_db`` on its whole band (the limits, the
        dense grid, the refined peaks and the worst-case search) for every
        plant checked.
    stable : bool or None
        ``True``: every closed loop checked is proven (internally,
        asymptotically) stable (whether that reaches the whole box:
        ``box_stability``).  ``False``: at least one plant's closed loop is
        unstable (a checked plant, a plant visited by the search, or the box
        check's counterexample), or ill-posed, or the prefilter is unstable.  ``None``:
        nothing is known to be unstable but stability of some plants could
        not be decided (no rational model, Padé/Nyquist disagreement, ...).
    success : bool
        ``feasible and stable is True`` (or, with ``assume_stable=True``,
        ``feasible`` and only unmodeled plants undecided).
    worst_margin_db : float
        Largest margin over all specs (dB); ``-inf`` without specs.
    specs : tuple of SpecCheck
        One row per spec, in the order given.
    unstable_plants : tuple of int
        Plants of the checked set whose closed loop is unstable (or ill-posed).
    max_real_pole : ndarray, shape (n_plants,)
        Largest real part of the closed-loop poles of each plant (Padé model
        for plants with a delay); ``nan`` without a rational model.  For a
        sampled loop (``dt`` set) the largest ``|z|`` minus 1 (negative:
        stable, as in continuous time); ``max_pole_magnitude`` is ``|z|``.
    n_plants : int
        Number of plants in the checked set (the search visits more: see
        ``coverage``).
    omega : ndarray
        The frequency grid (rad/s).
    nominal_margins : NominalMargins
        ``(gm_db, pm_deg, crossover)`` of the nominal loop (information).
    message : str
        One sentence: what failed, and where.
    tol_db : float
        Feasibility tolerance (dB).
    design_omega : ndarray or None
        The design frequencies (rad/s) of ``SpecCheck.design_margins_db``.
    unproven_plants : tuple of int
        Plants whose stability could not be decided.
    stability_assumed : bool
        ``assume_stable=True`` was used for unmodeled plants (nothing proven).
    ill_posed_plants : tuple of int
        Plants with ``1 + G(inf) P(inf) = 0`` (or, with a delay, a neutral
        loop with ``|G(inf) P(inf)| >= 1``).
    delay_plants : tuple of int
        Plants with a pure delay.
    pade_order : int or None
        Order of the diagonal Padé approximant of the delays (None: no delay).
    nyquist_rhp : ndarray, shape (n_plants,)
        Number of closed-loop poles in the closed right half-plane from the
        Nyquist count; ``nan`` where the check was not run or was inconclusive.
    nyquist_disagreements : tuple of int
        Plants where the eigenvalue and the Nyquist verdicts differ.
    prefilter_stable : bool or None
        Stability of the prefilter (None: no prefilter).
    dense : bool
        False when the family is known only at its design frequencies (FRD
        data): then the specs were checked there only.
    closed_loop_poles : tuple of ndarray
        The closed-loop poles of every plant (empty array without a model);
        in z for a sampled loop.
    notes : tuple of str
        Further remarks (grid refinements, dropped frequencies, Padé accuracy...).
    worst_cases : tuple of WorstCase
        The worst points found for every spec (the largest first within each
        spec), including every violation the worst-case search found.
    coverage : Coverage or None
        What was checked and how.
    unstable_parameters : tuple of dict
        Parameter values of plants visited by the worst-case search whose
        closed loop is unstable (not part of ``unstable_plants``).
    parameter_names : tuple of str
        The uncertain parameters (box families).
    plant_parameters : ndarray or None
        Their values for every checked plant, shape (n_plants, n_uncertain).
    box_stability : BoxStability or None
        Stability over the whole parameter box (:mod:`.zero_exclusion`):
        ``status`` ``"proved"`` (every plant of the box), ``"violated"`` (an
        unstable plant between the samples: then ``stable`` is False and its
        parameters are in ``unstable_parameters``) or ``"sampled"`` (the
        sampled plants only; ``reason`` says why).
    dt : float or None
        ``None`` for a continuous loop; the sample time ``T`` of a sampled
        loop (:mod:`.discrete`).  Then every frequency is physical, on
        ``(0, pi/T]`` (``z = exp(j omega T)``; a limit at ``z = -1`` is
        reported at ``omega = pi/T``), and the verification certifies the
        loop *at the sampling instants* only.
    max_pole_magnitude : ndarray or None
        Sampled loops: the largest closed-loop ``|z|`` of every plant
        (stable: ``< 1``); ``None`` for a continuous loop.
    intersample : IntersampleCheck or None
        The hybrid-loop simulation between the samples
        (``verify(..., intersample=True)``, :func:`.discrete.intersample`).

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("1/(s-1)", {})
    >>> v = qft.verify(p, [qft.RobustStability(1.2)], 0.5, design_omega=[1.0, 10.0])
    >>> v.stable, v.unstable_plants
    (False, (0,))
    """

    feasible: bool
    stable: bool | None
    success: bool
    worst_margin_db: float
    specs: tuple[SpecCheck, ...]
    unstable_plants: tuple[int, ...]
    max_real_pole: np.ndarray
    n_plants: int
    omega: np.ndarray
    nominal_margins: NominalMargins
    message: str
    tol_db: float = 1e-6
    design_omega: np.ndarray | None = None
    unproven_plants: tuple[int, ...] = ()
    stability_assumed: bool = False
    ill_posed_plants: tuple[int, ...] = ()
    delay_plants: tuple[int, ...] = ()
    pade_order: int | None = None
    nyquist_rhp: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    nyquist_disagreements: tuple[int, ...] = ()
    prefilter_stable: bool | None = None
    dense: bool = True
    closed_loop_poles: tuple[np.ndarray, ...] = field(default=(), repr=False)
    notes: tuple[str, ...] = ()
    worst_cases: tuple[WorstCase, ...] = ()
    coverage: Coverage | None = None
    unstable_parameters: tuple[dict, ...] = ()
    parameter_names: tuple[str, ...] = ()
    plant_parameters: np.ndarray | None = field(default=None, repr=False)
    box_stability: Any = None
    dt: float | None = None
    max_pole_magnitude: np.ndarray | None = field(default=None, repr=False)
    intersample: Any = None

    @property
    def stability_coverage(self) -> str:
        """``"proved"``, ``"violated"`` or ``"sampled"``: how far the stability verdict reaches (the box,
        or the checked plants only).

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
        >>> qft.verify(p, [qft.Sensitivity(2.0)], 1.0, design_omega=[1.0]).stability_coverage
        'proved'
        """
        return "sampled" if self.box_stability is None else self.box_stability.status

    def __repr__(self) -> str:
        dt = "" if self.dt is None else f"dt={self.dt:g}, "
        return (f"Verification(success={self.success}, feasible={self.feasible}, stable={self.stable}, "
                f"worst_margin_db={self.worst_margin_db:.4g}, {dt}n_plants={self.n_plants}, "
                f"n_omega={self.omega.size}, message={self.message!r})")

    def __bool__(self) -> bool:
        return bool(self.success)

    @property
    def counterexamples(self) -> tuple[WorstCase, ...]:
        """The worst cases that violate their spec by more than ``tol_db``."""
        return tuple(w for w in self.worst_cases if w.violated(self.tol_db))

    def parameters_of(self, plant: int) -> dict | None:
        """Uncertain parameter values of checked plant ``plant`` (None when unknown).

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
        >>> qft.verify(p, [qft.Sensitivity(2.0)], 1.0, design_omega=[1.0], plants={"points": 3}).parameters_of(2)
        {'k': 2.0}
        """
        if self.plant_parameters is None or not 0 <= plant < self.n_plants:
            return None
        return {k: float(v) for k, v in zip(self.parameter_names, self.plant_parameters[plant])}

    # ------------------------------------------------------------------ exports
    def to_dict(self) -> dict:
        """JSON-ready dict.

        Holds the keys of the ``verification`` block of ``qftopt design
        --json`` (``feasible``, ``stable``, ``worst_margin_db``, ``specs``:
        ``[{kind, worst_margin_db, at_omega, ...}]``), the worst cases, the
        coverage and the stability details.  Non-finite floats follow
        :func:`qftopt.io.to_jsonable` (``"inf"``, ``"-inf"``, ``null`` for NaN).

        Examples
        --------
        >>> import json, qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("1/(s+1)", {})
        >>> d = qft.verify(p, [qft.Sensitivity(2.0)], 1.0, design_omega=[1.0]).to_dict()
        >>> d["specs"][0]["kind"], d["coverage"]["limits"]
        ('sensitivity', 'exact')
        >>> _ = json.dumps(d, allow_nan=False)
        """
        mrp = [_jsonable_float(x) for x in np.asarray(self.max_real_pole, dtype=float)]
        finite = np.asarray(self.max_real_pole, dtype=float)
        finite = finite[~np.isnan(finite)]
        return {
            "success": bool(self.success),
            "feasible": bool(self.feasible),
            "stable": self.stable,
            "worst_margin_db": _jsonable_float(self.worst_margin_db),
            "specs": [s.to_dict() for s in self.specs],
            "worst_cases": [w.to_dict() for w in self.worst_cases],
            "coverage": None if self.coverage is None else self.coverage.to_dict(),
            "n_plants": int(self.n_plants),
            "n_omega": int(self.omega.size),
            "omega_range": [float(self.omega[0]), float(self.omega[-1])] if self.omega.size else None,
            "design_omega": None if self.design_omega is None else [float(w) for w in self.design_omega],
            "unstable_plants": [int(i) for i in self.unstable_plants],
            "unstable_parameters": [{k: float(v) for k, v in p.items()} for p in self.unstable_parameters],
            "unproven_plants": [int(i) for i in self.unproven_plants],
            "ill_posed_plants": [int(i) for i in self.ill_posed_plants],
            "stability_assumed": bool(self.stability_assumed),
            "max_real_pole": _jsonable_float(float(finite.max())) if finite.size else None,
            "max_real_pole_per_plant": mrp,
            "delay_plants": [int(i) for i in self.delay_plants],
            "pade_order": self.pade_order,
            "nyquist_disagreements": [int(i) for i in self.nyquist_disagreements],
            "prefilter_stable": self.prefilter_stable,
            "nominal_margins": self.nominal_margins.to_dict(),
            "dense": bool(self.dense),
            "tol_db": float(self.tol_db),
            "message": self.message,
            "notes": list(self.notes),
            "stability_coverage": self.stability_coverage,
            "box_stability": None if self.box_stability is None else self.box_stability.to_dict(),
            "dt": self.dt,
            "max_pole_magnitude": None if self.max_pole_magnitude is None else
            _jsonable_float(float(np.nanmax(self.max_pole_magnitude))) if np.any(~np.isnan(self.max_pole_magnitude))
            else None,
            "intersample": None if self.intersample is None else self.intersample.to_dict(),
        }

    def summary(self) -> str:
        """Markdown text: a spec table, margins per design frequency, worst cases, stability, coverage.

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("1/(s+1)", {})
        >>> print(qft.verify(p, [qft.Sensitivity(2.0)], 1.0, design_omega=[1.0]).summary().splitlines()[0])
        | spec | band (rad/s) | worst margin (dB) | at omega (rad/s) | plant | band violated | verdict |
        """
        lines = ["| spec | band (rad/s) | worst margin (dB) | at omega (rad/s) | plant | band violated | verdict |",
                 "|---|---|---:|---:|---|---:|---|"]
        for s in self.specs:
            verdict = "ok" if s.ok else ("not checked" if np.isnan(s.worst_margin_db) else "VIOLATED")
            who = (_plant_text(s.at_plant, s.worst.parameters) if s.worst is not None
                   else str(s.at_plant)).replace("plant ", "")
            band = f"[{s.band[0]:.3g}, {s.band[1]:.3g}]"
            lines.append(f"| {s.description} | {band} | {s.worst_margin_db:.4f} | {s.at_omega:.5g} | {who} | "
                         f"{100 * s.violated_fraction:.1f}% | {verdict} |")
        if self.design_omega is not None and self.specs:
            dom = [float(w) for w in self.design_omega]
            lines += ["", "Margin (dB, worst over plants) at the design frequencies:", "",
                      "| spec | " + " | ".join(f"{w:g}" for w in dom) + " |",
                      "|---|" + "---:|" * len(dom)]
            for s in self.specs:
                cells = []
                for w in dom:
                    m = s.design_margins_db.get(w)
                    cells.append("" if m is None else f"{m:.3f}")
                lines.append(f"| {s.kind} | " + " | ".join(cells) + " |")
        bad = self.counterexamples
        if bad:
            lines += ["", "Violations found:", ""]
            lines += [f"* {w.kind}: {w.margin_db:.4g} dB {w.describe()} [{w.source}]" for w in bad[:12]]
        lines.append("")
        stab = {True: "stable", False: "UNSTABLE", None: "not proven"}[self.stable]
        finite = self.max_real_pole[~np.isnan(self.max_real_pole)] if self.max_real_pole.size else np.empty(0)
        if self.dt is None:
            mrp = f"; max real part of the closed-loop poles {finite.max():.4g}" if finite.size else ""
            lines.append(f"Closed-loop stability over {self.n_plants} plants: {stab}{mrp}.")
        else:
            mrp = f"; largest closed-loop |z| {1.0 + finite.max():.6g}" if finite.size else ""
            lines.append(f"Closed-loop stability over {self.n_plants} sampled plants (roots in z, cross-checked in "
                         f"w'): {stab}{mrp}.")
        if self.box_stability is not None:
            lines.append(self.box_stability.describe())
        if self.unstable_plants:
            lines.append(f"Unstable plants: {_index_list(self.unstable_plants)}.")
        if self.unstable_parameters:
            lines.append("Unstable plants found by the search: " + "; ".join(
                ", ".join(f"{k} = {v:.6g}" for k, v in p.items()) for p in self.unstable_parameters[:5]) + ".")
        if self.unproven_plants:
            lines.append(f"Undecided plants: {_index_list(self.unproven_plants)}"
                         + (" (stability assumed)." if self.stability_assumed else "."))
        if self.pade_order is not None:
            lines.append(f"Delays: Padé order {self.pade_order}, cross-checked by a Nyquist count; "
                         f"disagreements: {_index_list(self.nyquist_disagreements) or 'none'}.")
        gm, pm, wc = self.nominal_margins
        lines.append(f"Nominal loop: gain margin {gm:.3g} dB, phase margin {pm:.3g} deg, crossover {wc:.4g} rad/s.")
        if self.coverage is not None:
            lines.append(f"Coverage: {self.coverage.describe()}")
        else:
            lines.append(f"Grid: {self.omega.size} frequencies in [{self.omega[0]:.3g}, {self.omega[-1]:.3g}] rad/s"
                         + ("" if self.dense else " (design frequencies only)") + ".")
        if self.dt is not None:
            lines.append(f"This certifies the loop at the sampling instants (T = {self.dt:g} s); "
                         + ("between them: " + self.intersample.describe() if self.intersample is not None else
                            "between them it is not checked here (verify(..., intersample=True) simulates the "
                            "hybrid loop)."))
        for n in self.notes:
            lines.append(f"Note: {n}")
        lines.append("")
        lines.append(f"**{'SUCCESS' if self.success else 'FAILURE'}**: {self.message}")
        return "\n".join(lines)

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """Plot the margins over frequency with :func:`qftopt.plotting.plot_verification`.

        Examples
        --------
        >>> ax = v.plot()  # doctest: +SKIP
        """
        from ..plotting import plot_verification

        return plot_verification(self, ax=ax, **kwargs)
