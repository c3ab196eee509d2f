"""Dense-grid verification of a QFT design, including closed-loop stability of every plant.

Every controller that qftopt reports as a success is re-checked here, because
QFT bounds imposed at a handful of design frequencies prove neither that the
specifications hold *between* those frequencies nor that the closed loops are
stable:

* **Specifications.**  Every spec is evaluated with its own
  :meth:`~qftopt.specs.Spec.margin_db` on a dense frequency grid (within its
  band, :meth:`~qftopt.specs.Spec.applies` with ``design=False``) for every
  plant of a (possibly denser) plant set.
* **Stability.**  For every plant with a rational model, the plant and the
  controller are realized *separately* (scaled controller-canonical forms),
  connected in negative unity feedback, and the eigenvalues of the
  closed-loop state matrix decide.  Roots of the characteristic polynomial
  ``d_G d_P + n_G n_P`` are deliberately not used: at high order (or high
  gain) its coefficients lose the information the roots depend on.  Plants
  are grouped by state dimension and each group's closed-loop matrices are
  stacked into one ``(n_plants, m, m)`` array for a single
  :func:`numpy.linalg.eigvals` call (LAPACK ``geev``, which also balances).
  Eigenvalues of such matrices can still be ill-conditioned (a high-gain
  controller around a double integrator: condition numbers ~1e10), so each
  one is then polished by Newton's method on ``d_G d_P + n_G n_P`` with every
  block polynomial evaluated on its own (the product is never expanded), and
  carries a first-order error bound; a pole counts as stable only if its
  real part is negative beyond that bound.
  A pure delay is replaced by a diagonal Padé approximant (realized as its own
  block in series with the plant), and the result is cross-checked by an
  independent Nyquist count of the encirclements of ``-1``.  Frequency-domain
  margins alone never prove stability.

Examples
--------
>>> import control, qftopt as qft
>>> plant = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
>>> v = verify(plant, [qft.RobustStability(1.3)], control.tf([0.5], [1]), design_omega=[0.1, 1, 10])
>>> v.success, v.stable, v.n_plants
(True, True, 21)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from ..exceptions import InputError

__all__ = ["verify", "Verification", "SpecCheck", "NominalMargins", "closed_loop_poles", "pade_coefficients"]

# ---------------------------------------------------------------------------- constants
_PER_DECADE = 200          # default dense grid density (log-spaced points per decade)
_MIN_POINTS = 1000         # ... and at least this many points
_MAX_DEFAULT_PLANT_POINTS = 20   # default dense grid: points per uncertain parameter (cap)
_MAX_DEFAULT_PLANTS = 4000       # ... and roughly at most this many plants
_CHUNK_ELEMENTS = 2_000_000      # frequency x plant elements evaluated at once
_STAB_RTOL = 1e3 * np.finfo(float).eps  # |Re p| below this x max|p| is "on the axis"
_AXIS_RTOL = 1e-8          # open-loop root on the jw axis (Nyquist indentation) if |Re| <= this x |root|
_PADE_TOL_DEG = 1.0        # Padé order: phase error below this ...
_PADE_FACTOR = 3.0         # ... up to this multiple of the highest gain-one frequency
_PADE_MAX = 20
_REFINE_ZETA = 0.05        # refine the default grid near closed-loop poles lighter damped than this
_MAX_REFINE = 3000


# ============================================================================ results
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


@dataclass(frozen=True, eq=False)
class SpecCheck:
    """Dense-grid result of one specification.

    Attributes
    ----------
    kind : str
        The spec's ``kind`` (``"robust_stability"``, ``"tracking"``, ...).
    description : str
        The spec's one-line description.
    worst_margin_db : float
        Largest margin (dB) over the band and the plants; positive = violated.
        ``nan`` when the band holds no grid point (the spec was not checked).
    at_omega : float
        Frequency (rad/s) of the worst margin.
    at_plant : int
        Plant index of the worst margin.
    design_margins_db : dict
        ``{omega: worst margin over the plants (dB)}`` at each design
        frequency where the spec applies.
    violated_fraction : float
        Fraction of the band (measured in log frequency) where some plant
        violates the spec by more than the tolerance.
    omega : ndarray
        The grid frequencies inside the band (rad/s).
    margin_db : ndarray
        Worst margin over the plants at each of ``omega`` (dB).  (With the
        default grid, ``worst_margin_db`` comes from a local zoom and may
        exceed ``margin_db.max()`` slightly.)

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
        ``design_margins_db`` (list of ``{omega, margin_db}``), ``violated_fraction``.

        Examples
        --------
        >>> SpecCheck("sensitivity", "s", -1.0, 2.0, 0, {1.0: -2.0}, 0.0).to_dict()["design_margins_db"]
        [{'omega': 1.0, 'margin_db': -2.0}]
        """
        return {
            "kind": self.kind,
            "description": self.description,
            "worst_margin_db": _jsonable_float(self.worst_margin_db),
            "at_omega": _jsonable_float(self.at_omega),
            "at_plant": int(self.at_plant),
            "design_margins_db": [{"omega": float(w), "margin_db": _jsonable_float(m)}
                                  for w, m in self.design_margins_db.items()],
            "violated_fraction": float(self.violated_fraction),
        }


@dataclass(frozen=True, eq=False)
class Verification:
    """Result of :func:`verify` (in the spirit of scipy's ``OptimizeResult``).

    Attributes
    ----------
    feasible : bool
        Every spec margin is ``<= tol_db`` on the dense grid for every plant.
    stable : bool or None
        ``True``: every closed loop is proven (internally, asymptotically)
        stable.  ``False``: at least one plant's closed loop is unstable (or
        ill-posed, or the prefilter is unstable).  ``None``: nothing is known
        to be unstable but stability of some plants could not be decided (no
        rational model, Padé/Nyquist disagreement, ...).
    success : bool
        ``feasible and stable is True`` (or, with ``assume_stable=True``,
        ``feasible`` and only unmodeled plants undecided).
    worst_margin_db : float
        Largest margin over all specs (dB); ``-inf`` without specs.
    specs : tuple of SpecCheck
        One row per spec, in the order given.
    unstable_plants : tuple of int
        Plants whose closed loop is unstable (or ill-posed).
    max_real_pole : ndarray, shape (n_plants,)
        Largest real part of the closed-loop poles of each plant (Padé model
        for plants with a delay); ``nan`` without a rational model.
    n_plants : int
        Number of plants checked.
    omega : ndarray
        The dense frequency grid (rad/s).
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
        The closed-loop poles of every plant (empty array without a model).
    notes : tuple of str
        Further remarks (grid refinements, dropped frequencies, Padé accuracy...).

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("1/(s-1)", {})
    >>> v = verify(p, [qft.RobustStability(1.2)], 0.5, design_omega=[1.0, 10.0])
    >>> v.feasible, v.stable, v.unstable_plants
    (True, False, (0,))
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

    def __repr__(self) -> str:
        return (f"Verification(success={self.success}, feasible={self.feasible}, stable={self.stable}, "
                f"worst_margin_db={self.worst_margin_db:.4g}, n_plants={self.n_plants}, "
                f"n_omega={self.omega.size}, message={self.message!r})")

    def __bool__(self) -> bool:
        return bool(self.success)

    # ------------------------------------------------------------------ exports
    def to_dict(self) -> dict:
        """JSON-ready dict.

        Holds the keys of the ``verification`` block of ``qftopt design
        --json`` (``feasible``, ``stable``, ``worst_margin_db``, ``specs``:
        ``[{kind, worst_margin_db, at_omega, ...}]``) and the stability details.
        Non-finite floats follow :func:`qftopt.io.to_jsonable` (``"inf"``,
        ``"-inf"``, ``null`` for NaN).

        Examples
        --------
        >>> import json, qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("1/(s+1)", {})
        >>> d = verify(p, [qft.Sensitivity(2.0)], 1.0, design_omega=[1.0]).to_dict()
        >>> sorted(d)[:4], d["specs"][0]["kind"]
        (['delay_plants', 'dense', 'design_omega', 'feasible'], 'sensitivity')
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
            "n_plants": int(self.n_plants),
            "n_omega": int(self.omega.size),
            "omega_range": [float(self.omega[0]), float(self.omega[-1])] if self.omega.size else None,
            "design_omega": None if self.design_omega is None else [float(w) for w in self.design_omega],
            "unstable_plants": [int(i) for i in self.unstable_plants],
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
        }

    def summary(self) -> str:
        """Markdown text: a spec table, margins per design frequency, stability.

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("1/(s+1)", {})
        >>> print(verify(p, [qft.Sensitivity(2.0)], 1.0, design_omega=[1.0]).summary().splitlines()[0])
        | spec | worst margin (dB) | at omega (rad/s) | plant | band violated | verdict |
        """
        lines = ["| spec | worst margin (dB) | at omega (rad/s) | plant | band violated | verdict |",
                 "|---|---:|---:|---:|---:|---|"]
        for s in self.specs:
            verdict = "ok" if s.ok else ("not checked" if np.isnan(s.worst_margin_db) else "VIOLATED")
            lines.append(f"| {s.description} | {s.worst_margin_db:.3f} | {s.at_omega:.4g} | {s.at_plant} | "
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
        lines.append("")
        stab = {True: "stable", False: "UNSTABLE", None: "not proven"}[self.stable]
        finite = self.max_real_pole[~np.isnan(self.max_real_pole)] if self.max_real_pole.size else np.empty(0)
        mrp = f"; max real part of the closed-loop poles {finite.max():.4g}" if finite.size else ""
        lines.append(f"Closed-loop stability over {self.n_plants} plants: {stab}{mrp}.")
        if self.unstable_plants:
            lines.append(f"Unstable plants: {_index_list(self.unstable_plants)}.")
        if self.unproven_plants:
            lines.append(f"Undecided plants: {_index_list(self.unproven_plants)}"
                         + (" (stability assumed)." if self.stability_assumed else "."))
        if self.pade_order is not None:
            lines.append(f"Delays: Padé order {self.pade_order}, cross-checked by a Nyquist count; "
                         f"disagreements: {_index_list(self.nyquist_disagreements) or 'none'}.")
        gm, pm, wc = self.nominal_margins
        lines.append(f"Nominal loop: gain margin {gm:.3g} dB, phase margin {pm:.3g} deg, crossover {wc:.4g} rad/s.")
        lines.append(f"Grid: {self.omega.size} frequencies in [{self.omega[0]:.3g}, {self.omega[-1]:.3g}] rad/s"
                     + ("" if self.dense else " (design frequencies only)") + ".")
        for n in self.notes:
            lines.append(f"Note: {n}")
        lines.append("")
        lines.append(f"**{'SUCCESS' if self.success else 'FAILURE'}**: {self.message}")
        return "\n".join(lines)

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """Plot the margins over frequency with ``qftopt.plotting.plot_verification``.

        Raises
        ------
        NotImplementedError
            If :mod:`qftopt.plotting` provides no ``plot_verification``.

        Examples
        --------
        >>> ax = v.plot()  # doctest: +SKIP
        """
        from .. import plotting

        fn = getattr(plotting, "plot_verification", None)
        if fn is None:
            raise NotImplementedError("qftopt.plotting has no plot_verification(verification, ax=None); "
                                      "plot v.specs[i].omega against v.specs[i].margin_db instead")
        return fn(self, ax=ax, **kwargs)


# ============================================================================ helpers
def _jsonable_float(x: Any) -> Any:
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def _index_list(idx: Sequence[int], limit: int = 12) -> str:
    idx = list(idx)
    txt = ", ".join(str(i) for i in idx[:limit])
    return txt + (f", ... ({len(idx)} in all)" if len(idx) > limit else "")


def _principal(x: np.ndarray | float) -> Any:
    """Angle wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(x), 2 * np.pi)


def _system_coefficients(system: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(num, den), leading zeros stripped, of a proper SISO continuous system or a number."""
    import control

    if isinstance(system, (bool, np.bool_)):
        raise InputError(f"{what} must be a control.TransferFunction or a number, not a bool")
    if isinstance(system, (int, float, np.integer, np.floating)):
        g = float(system)
        if not np.isfinite(g):
            raise InputError(f"{what} gain must be finite, got {system!r}")
        return np.array([g]), np.array([1.0])
    if isinstance(system, control.StateSpace):
        system = control.ss2tf(system)
    if not isinstance(system, control.TransferFunction):
        raise InputError(f"{what} must be a control.TransferFunction or a number, got {type(system).__name__}")
    if system.ninputs != 1 or system.noutputs != 1:
        raise InputError(f"{what} must be SISO, got {system.noutputs} outputs x {system.ninputs} inputs")
    if system.isdtime(strict=True):
        raise InputError(f"{what} must be continuous-time (dt={system.dt!r})")
    num = np.atleast_1d(np.asarray(system.num[0][0]))
    den = np.atleast_1d(np.asarray(system.den[0][0]))
    if num.dtype.kind == "c" or den.dtype.kind == "c":
        raise InputError(f"{what}: complex coefficients are not supported")
    num = np.trim_zeros(num.astype(float), "f")
    den = np.trim_zeros(den.astype(float), "f")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError(f"{what}: coefficients must be finite")
    if den.size == 0:
        raise InputError(f"{what}: the denominator is zero")
    if num.size == 0:
        num = np.zeros(1)
    if num.size > den.size:
        raise InputError(f"{what} is improper (numerator degree {num.size - 1} > denominator degree "
                         f"{den.size - 1}): it cannot be realized")
    return num, den


def _strip(c: np.ndarray) -> np.ndarray:
    c = np.trim_zeros(np.asarray(c, dtype=float), "f")
    return c if c.size else np.zeros(1)


def pade_coefficients(tau: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal Padé approximant of ``exp(-tau s)``: ``(num, den)``, highest power first.

    ``den(x) = sum_k q_k x^k`` with ``q_k = (2n-k)! n! / ((2n)! k! (n-k)!)`` and
    ``x = tau s``; ``num(x) = den(-x)``.  Normalized so that ``den(0) = 1``.

    Parameters
    ----------
    tau : float
        Delay in seconds (> 0).
    order : int
        Order ``n >= 1``.

    Returns
    -------
    num, den : ndarray

    Examples
    --------
    >>> num, den = pade_coefficients(1.0, 1)
    >>> num.tolist(), den.tolist()
    ([-0.5, 1.0], [0.5, 1.0])
    """
    n = int(order)
    if n < 1:
        raise InputError(f"Padé order must be >= 1, got {order!r}")
    k = np.arange(n + 1)
    q = np.array([math.factorial(2 * n - j) * math.factorial(n)
                  / (math.factorial(2 * n) * math.factorial(j) * math.factorial(n - j)) for j in k])
    q = q * float(tau) ** k
    den = q[::-1].copy()
    num = (q * (-1.0) ** k)[::-1].copy()
    return num, den


def _pade_phase_error_deg(order: int, x_max: float) -> float:
    """Largest phase error (deg) of the order-n diagonal Padé of exp(-x s) for s = j y, y in [0, x_max]."""
    y = np.linspace(0.0, x_max, 4000)
    _, den = pade_coefficients(1.0, order)
    ph = -2.0 * np.unwrap(np.angle(np.polyval(den, 1j * y)))
    return float(np.degrees(np.max(np.abs(ph + y))))


def _choose_pade_order(x_max: float) -> tuple[int, float]:
    """Smallest order (>= 2) with phase error <= _PADE_TOL_DEG up to x_max = omega tau; (order, error)."""
    x_max = max(float(x_max), 1.0)
    err = np.inf
    for n in range(2, _PADE_MAX + 1):
        err = _pade_phase_error_deg(n, x_max)
        if err <= _PADE_TOL_DEG:
            return n, err
    return _PADE_MAX, err


# ------------------------------------------------------------------ realizations
def _realize(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Scaled controller-canonical realizations of ``num[k]/den[k]`` (rows of equal degree).

    ``den`` has shape (k, n+1) with nonzero leading column; ``num`` at most
    n+1 columns (zero-padded on the left).  With ``sigma`` the largest
    ``|a_{n-i}|^(1/i)`` (an estimate of the largest root magnitude), the
    realization is that of the frequency-scaled system ``H(sigma s~)``: every
    companion coefficient is at most 1 in magnitude, then ``A = sigma A~``,
    ``B = sqrt(sigma) e1``, ``C = sqrt(sigma) c~``.

    Returns
    -------
    A : (k, n, n), B : (k, n), C : (k, n), D : (k,)
    """
    den = np.asarray(den, dtype=float)
    num = np.asarray(num, dtype=float)
    k, n1 = den.shape
    n = n1 - 1
    if num.shape[1] < n1:
        num = np.concatenate([np.zeros((k, n1 - num.shape[1])), num], axis=1)
    lead = den[:, :1]
    a = den[:, 1:] / lead
    b = num / lead
    D = b[:, 0].copy()
    if n == 0:
        return np.zeros((k, 0, 0)), np.zeros((k, 0)), np.zeros((k, 0)), D
    c = b[:, 1:] - D[:, None] * a
    i = np.arange(1, n + 1, dtype=float)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        sig = np.max(np.abs(a) ** (1.0 / i)[None, :], axis=1)
    sig = np.where(np.isfinite(sig) & (sig > 0), sig, 1.0)
    pw = sig[:, None] ** i[None, :]
    at = a / pw
    ct = c / pw
    A = np.zeros((k, n, n))
    A[:, 0, :] = -at
    if n > 1:
        A[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    A *= sig[:, None, None]
    r = np.sqrt(sig)
    B = np.zeros((k, n))
    B[:, 0] = r
    C = ct * r[:, None]
    return A, B, C, D


def _series(first: tuple, second: tuple) -> tuple:
    """Series connection ``u -> first -> second`` of stacked realizations."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    k, n1 = B1.shape
    n2 = B2.shape[1]
    A = np.zeros((k, n1 + n2, n1 + n2))
    A[:, :n1, :n1] = A1
    A[:, n1:, :n1] = B2[:, :, None] * C1[:, None, :]
    A[:, n1:, n1:] = A2
    B = np.concatenate([B1, B2 * D1[:, None]], axis=1)
    C = np.concatenate([D2[:, None] * C1, C2], axis=1)
    return A, B, C, D2 * D1


def _feedback_matrices(plant: tuple, ctrl: tuple) -> np.ndarray:
    """Closed-loop state matrices, shape (k, m, m), of plants (stacked) with one controller, ``u = -G y``.

    With ``Delta = 1/(1 + D_p D_c)``::

        A = [[A_p - Delta D_c B_p C_p,   Delta B_p C_c          ],
             [-Delta B_c C_p,            A_c - Delta D_p B_c C_c]]
    """
    Ap, Bp, Cp, Dp = plant
    Ac, Bc, Cc, Dc = ctrl  # single controller: Ac (nc, nc), Bc (nc,), Cc (nc,), Dc scalar
    k, n_p = Bp.shape
    nc = Bc.shape[0]
    delta = 1.0 / (1.0 + Dp * Dc)
    A = np.zeros((k, n_p + nc, n_p + nc))
    A[:, :n_p, :n_p] = Ap - (delta * Dc)[:, None, None] * Bp[:, :, None] * Cp[:, None, :]
    A[:, :n_p, n_p:] = delta[:, None, None] * Bp[:, :, None] * Cc[None, None, :]
    A[:, n_p:, :n_p] = -delta[:, None, None] * Bc[None, :, None] * Cp[:, None, :]
    A[:, n_p:, n_p:] = Ac[None, :, :] - (delta * Dp)[:, None, None] * Bc[None, :, None] * Cc[None, None, :]
    return A


def _plant_rows(models: Any) -> list[tuple[np.ndarray, np.ndarray, float]]:
    return [(_strip(models.num[i]), _strip(models.den[i]), float(models.delay[i])) for i in range(len(models))]


def closed_loop_poles(plant: Any, controller: Any, *, pade_order: int | None = None) -> list[np.ndarray]:
    """Poles of the negative unity-feedback loops of one controller with several rational plants.

    Each plant (and a Padé approximant of its delay, as a separate block in
    series) and the controller are realized separately in scaled
    controller-canonical form and connected; the poles are the eigenvalues of
    the closed-loop state matrix, computed group-wise (plants of equal state
    dimension stacked into one array), then Newton-polished on the
    separately evaluated block polynomials.

    Parameters
    ----------
    plant : control.TransferFunction, RationalModels or sequence of (num, den[, delay])
        The plants.
    controller : control.TransferFunction or float
        The controller ``G`` (proper).
    pade_order : int, optional
        Padé order for plants with a delay (default 6).

    Returns
    -------
    list of ndarray
        The closed-loop poles of each plant.

    Raises
    ------
    InputError
        For an improper plant or controller, or an ill-posed loop
        (``1 + G(inf) P(inf) = 0``).

    Examples
    --------
    >>> import control
    >>> p = closed_loop_poles(control.tf([1], [1, 0]), 2.0)[0]
    >>> p.round(12).tolist()
    [(-2+0j)]
    """
    import control

    if isinstance(plant, control.TransferFunction):
        num, den = _system_coefficients(plant, "plant")
        rows = [(num, den, 0.0)]
    elif hasattr(plant, "num") and hasattr(plant, "den") and hasattr(plant, "delay"):
        rows = _plant_rows(plant)
    else:
        rows = []
        for r in plant:
            num, den = _strip(r[0]), _strip(r[1])
            rows.append((num, den, float(r[2]) if len(r) > 2 else 0.0))
    for j, (num, den, _) in enumerate(rows):
        if num.size > den.size:
            raise InputError(f"plant {j} is improper: it cannot be realized")
    nc, dc = _system_coefficients(controller, "controller")
    order = 6 if pade_order is None else int(pade_order)
    poles, _, ill = _eig_poles(rows, nc, dc, order)
    if ill:
        raise InputError(f"the loop with plant {ill[0]} is ill-posed: 1 + G(inf) P(inf) = 0")
    return poles


def _horner(coef: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise polynomial values, derivatives and absolute-value bounds.

    ``coef`` (k, d+1) highest power first (or (d+1,) shared by all rows),
    ``s`` (k, m).  Returns ``p(s)``, ``p'(s)`` and ``sum |c_i| |s|^i``.
    """
    coef = np.asarray(coef, dtype=float)
    if coef.ndim == 1:
        coef = np.broadcast_to(coef, (s.shape[0], coef.size))
    a = np.abs(s)
    p = np.broadcast_to(coef[:, :1], s.shape).astype(complex)
    pa = np.broadcast_to(np.abs(coef[:, :1]), s.shape).astype(float)
    dp = np.zeros(s.shape, dtype=complex)
    for c in coef[:, 1:].T:
        dp = dp * s + p
        p = p * s + c[:, None]
        pa = pa * a + np.abs(c)[:, None]
    return p, dp, pa


def _polish(lam: np.ndarray, factors: list[tuple[np.ndarray, np.ndarray]], iters: int = 8
            ) -> tuple[np.ndarray, np.ndarray]:
    """Newton refinement of closed-loop poles on ``f = sum_t prod_u p_tu(s)`` (blocks evaluated separately).

    ``factors`` lists the terms of the characteristic function, e.g.
    ``[(d_G, d_P), (n_G, n_P)]``, each polynomial evaluated on its own (the
    product polynomial is never formed).  A refined pole is kept only if the
    iteration converged, lowered the residual and stayed within half the
    distance to the nearest other eigenvalue (so no two poles can merge);
    otherwise the eigenvalue is kept.  Returns the poles and a first-order
    error bound ``(|f| + rounding error of f) / |f'|`` for each.
    """
    eps = np.finfo(float).eps
    nterms = sum(sum(np.shape(c)[-1] for c in t) for t in factors)

    def evaluate(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = np.zeros(s.shape, dtype=complex)
        df = np.zeros(s.shape, dtype=complex)
        fa = np.zeros(s.shape)
        for term in factors:
            vals = [_horner(c, s) for c in term]
            prod = np.ones(s.shape, dtype=complex)
            aprod = np.ones(s.shape)
            for v, _, va in vals:
                prod = prod * v
                aprod = aprod * va
            dprod = np.zeros(s.shape, dtype=complex)
            for i, (_, dv, _) in enumerate(vals):
                t = dv
                for j, (v, _, _) in enumerate(vals):
                    if j != i:
                        t = t * v
                dprod = dprod + t
            f, df, fa = f + prod, df + dprod, fa + aprod
        return f, df, 4.0 * nterms * eps * fa

    with np.errstate(all="ignore"):
        f0, df0, e0 = evaluate(lam)
        x = lam.copy()
        for _ in range(iters):
            f, df, _ = evaluate(x)
            step = f / df
            good = np.isfinite(step)
            x = np.where(good, x - np.where(good, step, 0), x)
            if np.all(~good | (np.abs(step) <= 4 * eps * np.abs(x))):
                break
        f1, df1, e1 = evaluate(x)
        m = lam.shape[1]
        if m > 1:
            dist = np.abs(lam[:, :, None] - lam[:, None, :])
            dist[:, np.arange(m), np.arange(m)] = np.inf
            sep = dist.min(axis=2)
        else:
            sep = np.full(lam.shape, np.inf)
        ok = (np.isfinite(x) & np.isfinite(f1) & (np.abs(x - lam) <= 0.5 * sep)
              & (np.abs(f1) <= np.abs(f0)) & (np.abs(df1) > 0))
        out = np.where(ok, x, lam)
        bound = np.where(ok, (np.abs(f1) + e1) / np.abs(df1), (np.abs(f0) + e0) / np.abs(df0))
    bound = np.where(np.isfinite(bound), bound, np.inf)
    return out, bound


def _eig_poles(rows: list, nc: np.ndarray, dc: np.ndarray, pade_order: int
               ) -> tuple[list[np.ndarray], list[np.ndarray], list[int]]:
    """Closed-loop poles of every row (num, den, delay) with the controller (nc, dc).

    Returns (poles, error bounds, ill-posed indices).  Plants of equal state
    dimension are stacked and their closed-loop matrices go through one
    ``eigvals`` call; the eigenvalues are then polished (:func:`_polish`).
    """
    ctrl = _realize(nc[None, :], dc[None, :])
    ctrl1 = (ctrl[0][0], ctrl[1][0], ctrl[2][0], float(ctrl[3][0]))
    n = len(rows)
    poles: list[np.ndarray] = [np.empty(0, dtype=complex)] * n
    bounds: list[np.ndarray] = [np.empty(0)] * n
    ill: list[int] = []
    groups: dict[tuple[int, int], list[int]] = {}
    for j, (num, den, tau) in enumerate(rows):
        groups.setdefault((den.size - 1, pade_order if tau > 0 else 0), []).append(j)
    for (deg, nd), idx in groups.items():
        num = np.stack([np.concatenate([np.zeros(deg + 1 - rows[j][0].size), rows[j][0]]) for j in idx])
        den = np.stack([rows[j][1] for j in idx])
        plant = _realize(num, den)
        pn = pd = None
        if nd:
            pn, pd = (np.stack(x) for x in zip(*(pade_coefficients(rows[j][2], nd) for j in idx)))
            plant = _series(_realize(pn, pd), plant)
        loop_d = plant[3] * ctrl1[3]
        bad = np.abs(1.0 + loop_d) <= 1e-12 * np.maximum(1.0, np.abs(loop_d))
        ill.extend(j for j, b in zip(idx, bad) if b)
        good = ~bad
        if not np.any(good):
            continue
        gidx = [j for j, g in zip(idx, good) if g]
        A = _feedback_matrices(tuple(x[good] for x in plant), ctrl1)
        if A.shape[1] == 0:
            continue
        ev = np.linalg.eigvals(A).astype(complex)
        if nd:
            factors = [(dc, den[good], pd[good]), (nc, num[good], pn[good])]
        else:
            factors = [(dc, den[good]), (nc, num[good])]
        ev, eb = _polish(ev, factors)
        for r, j in enumerate(gidx):
            poles[j] = ev[r]
            bounds[j] = eb[r]
    return poles, bounds, sorted(ill)


# ------------------------------------------------------------------ Nyquist
def _axis_roots(roots: np.ndarray) -> tuple[int, list[float], np.ndarray]:
    """Split roots: (# strictly in the RHP, list of omega0 > 0 of roots on the +j axis, all nonzero magnitudes)."""
    if roots.size == 0:
        return 0, [], np.empty(0)
    mag = np.abs(roots)
    on_axis = np.abs(roots.real) <= _AXIS_RTOL * mag
    rhp = int(np.sum((roots.real > 0) & ~on_axis))
    w0 = sorted(float(r.imag) for r in roots[on_axis] if r.imag > 0)
    return rhp, w0, mag[mag > 0]


def _cluster(values: list[float], rtol: float = 1e-6) -> list[tuple[float, int]]:
    out: list[list[float]] = []
    for v in sorted(values):
        if out and abs(v - out[-1][0]) <= rtol * max(abs(v), 1e-300):
            out[-1][1] += 1
        else:
            out.append([v, 1])
    return [(float(a), int(b)) for a, b in out]


def _trailing_zeros(c: np.ndarray) -> tuple[int, np.ndarray]:
    c = _strip(c)
    if not np.any(c):
        return 0, c
    r = c.size - 1 - int(np.flatnonzero(c)[-1])
    return r, c[:c.size - r] if r else c


def _gain_one_frequency(eval_loop: Callable[[np.ndarray], np.ndarray], lo: float, hi: float) -> float:
    """Highest frequency in [lo, hi] where |L| >= 1 on a log grid (0 if never)."""
    w = np.logspace(np.log10(lo), np.log10(hi), 3000)
    mag = np.abs(eval_loop(w))
    hit = np.flatnonzero(mag >= 1.0)
    return float(w[hit[-1]]) if hit.size else 0.0


class _LoopData:
    """Open-loop facts of one plant with the controller (for Nyquist and the Padé order)."""

    def __init__(self, num_p: np.ndarray, den_p: np.ndarray, tau: float, nc: np.ndarray, dc: np.ndarray):
        self.np_, self.dp, self.tau, self.nc, self.dc = num_p, den_p, tau, nc, dc
        r_dp, dp0 = _trailing_zeros(den_p)
        r_dc, dc0 = _trailing_zeros(dc)
        r_np, np0 = _trailing_zeros(num_p)
        r_nc, nc0 = _trailing_zeros(nc)
        self.zero_loop = not (np.any(num_p) and np.any(nc))
        rd = [np.roots(dp0) if dp0.size > 1 else np.empty(0), np.roots(dc0) if dc0.size > 1 else np.empty(0)]
        rn = [np.roots(np0) if np0.size > 1 and np.any(np0) else np.empty(0),
              np.roots(nc0) if nc0.size > 1 and np.any(nc0) else np.empty(0)]
        droots = np.concatenate(rd)
        nroots = np.concatenate(rn)
        self.p_ol, w_d, mag_d = _axis_roots(droots)
        _, w_n, mag_n = _axis_roots(nroots)
        # self.p_ol: RHP open-loop poles, including any cancelled by zeros (they stay closed-loop poles)
        nz0 = (r_np + r_nc) if not self.zero_loop else 0
        self.r0 = max(r_dp + r_dc - nz0, 0)
        self.zero_at_origin = nz0 > r_dp + r_dc  # L(0) = 0
        self.hidden = min(r_dp + r_dc, nz0)  # modes at s = 0 cancelled between G and P
        # the gain of the lowest-order term at s -> 0 (for the start of the contour)
        if self.zero_loop:
            self.k0 = 0.0
        else:
            self.k0 = float(np0[-1] * nc0[-1] / (dp0[-1] * dc0[-1]))
        self.axis: list[tuple[float, int]] = []
        dcl, ncl = _cluster(w_d), _cluster(w_n)
        for w0, md in dcl:
            mn = sum(m for w, m in ncl if abs(w - w0) <= 1e-6 * w0) if not self.zero_loop else 0
            if md > mn:
                self.axis.append((w0, md - mn))
            self.hidden += min(md, mn)
        self.scales = np.concatenate([mag_d, mag_n, [1.0 / tau] if tau > 0 else []])
        self.light = [(abs(r.imag), abs(r.real) / abs(r)) for r in np.concatenate([droots, nroots])
                      if r.imag > 0 and abs(r.real) < 0.1 * abs(r)]
        # loop value at infinity (rational part)
        dl = nc[0] / dc[0] if nc.size == dc.size else 0.0
        dpp = num_p[0] / den_p[0] if num_p.size == den_p.size else 0.0
        self.d_inf = float(dl * dpp)

    def loop(self, w: np.ndarray, delay: bool = True) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        with np.errstate(all="ignore"):
            val = np.polyval(self.nc, s) / np.polyval(self.dc, s) * np.polyval(self.np_, s) / np.polyval(self.dp, s)
            if delay and self.tau > 0:
                val = val * np.exp(-s * self.tau)
        return val

    def frequency_range(self, w_lo: float, w_hi: float) -> tuple[float, float]:
        sc = self.scales[np.isfinite(self.scales) & (self.scales > 0)]
        lo = min([w_lo] + list(sc)) * 1e-3
        hi = max([w_hi] + list(sc)) * 1e3
        if self.r0 > 0 and self.k0 != 0:
            lo = min(lo, (abs(self.k0) / 1e3) ** (1.0 / self.r0))
        return lo, hi


def _nyquist_rhp(ld: _LoopData, w_lo: float, w_hi: float) -> tuple[int | None, str]:
    """Closed-loop poles in the closed RHP by the Nyquist criterion (None if inconclusive), and a note.

    The upper half of the Nyquist contour (indented to the right of the
    open-loop poles on the imaginary axis) is traversed with an adaptively
    refined grid; the phase change of ``1 + L`` over it is ``pi (P - Z)`` by
    the argument principle (conjugate symmetry gives the lower half).
    """
    if ld.zero_loop:  # the closed-loop poles are the open-loop ones
        return ld.p_ol + ld.r0 + sum(r for _, r in ld.axis), "zero loop"
    if ld.tau > 0 and ld.d_inf != 0:
        return None, "neutral-type loop (biproper with a delay): Nyquist count not attempted"
    lo, hi = ld.frequency_range(w_lo, w_hi)
    base = np.logspace(np.log10(lo), np.log10(hi), int(np.ceil(200 * np.log10(hi / lo))) + 1)
    extra = []
    for w0, z in ld.light:
        z = max(z, 1e-9)
        extra.append(w0 * (1.0 + z * np.linspace(-30, 30, 121)))
        extra.append(w0 * (1.0 + np.array([-1, 1])[:, None] * np.logspace(-9, -1, 33)[None, :]).ravel())
    if ld.tau > 0:
        wg = _gain_one_frequency(lambda w: 2.0 * ld.loop(w, delay=False), lo, hi)
        if wg > 0:
            npts = min(int(np.ceil(1.5 * wg * ld.tau / 0.1)) + 2, 400_000)
            extra.append(np.linspace(lo, 1.5 * wg, npts))
    w = np.concatenate([base] + extra) if extra else base
    w = np.unique(w[(w > 0) & (w >= lo) & (w <= hi)])
    for w0, _ in ld.axis:  # never evaluate on an axis pole
        w = w[np.abs(w - w0) > 1e-12 * w0]
    f = 1.0 + ld.loop(w)
    for _ in range(10):
        ok = np.isfinite(f)
        if not np.all(ok):
            w, f = w[ok], f[ok]
        d = np.angle(f[1:] / f[:-1])
        big = np.abs(d) > np.pi / 4
        for w0, _ in ld.axis:
            k = np.searchsorted(w, w0)
            if 0 < k < w.size:
                big[k - 1] = False
        if not np.any(big) or w.size > 2_000_000:
            break
        i = np.flatnonzero(big)
        t = np.linspace(0, 1, 9)[1:-1]
        new = (w[i, None] * (w[i + 1, None] / w[i, None]) ** t[None, :]).ravel()
        w2 = np.concatenate([w, new])
        order = np.argsort(w2)
        w = w2[order]
        f = np.concatenate([f, 1.0 + ld.loop(new)])[order]
    d = np.angle(f[1:] / f[:-1])
    if np.any(np.abs(d) > np.pi / 2):
        worst = np.abs(d)
        for w0, _ in ld.axis:
            k = np.searchsorted(w, w0)
            if 0 < k < w.size:
                worst[k - 1] = 0
        if np.any(worst > np.pi / 2):
            return None, "phase of 1+L not resolved (closed-loop pole on or very near the imaginary axis?)"
    for w0, r in ld.axis:
        k = np.searchsorted(w, w0)
        if 0 < k < w.size:
            d[k - 1] = _principal(d[k - 1] + r * np.pi) - r * np.pi
    total = float(np.sum(d))
    if ld.r0 == 0:
        f0 = 1.0 + (0.0 if ld.zero_at_origin else ld.k0)  # L(0) from the reduced polynomials
        if abs(f0) <= 1e-12:
            return None, "1 + L(0) = 0: closed-loop pole at s = 0"
        theta0 = 0.0 if f0 > 0 else np.pi
        total += float(_principal(np.angle(f[0]) - theta0))
    else:
        theta0 = 0.0 if ld.k0 > 0 else np.pi
        target = theta0 - ld.r0 * np.pi / 2
        total += -ld.r0 * np.pi / 2 + float(_principal(np.angle(f[0]) - target))
    f_inf = 1.0 + ld.d_inf
    if f_inf == 0:
        return None, "1 + L(inf) = 0"
    total += float(_principal(np.angle(f_inf / f[-1])))
    wind = total / np.pi
    n_int = int(round(wind))
    if abs(wind - n_int) > 0.05:
        return None, f"non-integer winding {wind:.3f}"
    z = ld.p_ol - n_int + ld.hidden
    if z < 0:
        return None, f"inconsistent count (Z = {z})"
    return z, f"{w.size} frequencies"


# ------------------------------------------------------------------ plant family
@dataclass
class _Family:
    response: Callable[[np.ndarray], np.ndarray] | None
    n_plants: int
    nominal_index: int
    models: Any
    design_omega: np.ndarray | None
    fixed_values: tuple[np.ndarray, np.ndarray] | None = None  # (omega, values) for FRD-only data

    def evaluate(self, omega: np.ndarray) -> np.ndarray:
        if self.response is not None:
            vals = np.asarray(self.response(omega), dtype=complex)
            if vals.shape != (omega.size, self.n_plants):
                raise InputError(f"plant response has shape {vals.shape}, expected {(omega.size, self.n_plants)}")
            return vals
        om0, vals0 = self.fixed_values
        idx = np.array([int(np.argmin(np.abs(om0 - w))) for w in omega])
        if not np.allclose(om0[idx], omega, rtol=1e-9, atol=0):
            raise InputError("this template set is frequency-response data known only at its design frequencies: "
                             "it cannot be evaluated on another grid (give a plant, rational models or a "
                             "response function)")
        return vals0[idx]


_SAMPLING_KEYS = ("method", "points", "samples", "seed")


def _sampling_options(plant: Any, plants: Mapping[str, Any] | str | None) -> dict:
    if plants is None or (isinstance(plants, str) and plants == "dense"):
        d = len(plant.uncertain_names)
        pts = _MAX_DEFAULT_PLANT_POINTS
        if d:
            pts = max(2, min(_MAX_DEFAULT_PLANT_POINTS, int(math.floor(_MAX_DEFAULT_PLANTS ** (1.0 / d) + 1e-9))))
        return {"method": "grid", "points": pts}
    if not isinstance(plants, Mapping):
        raise InputError(f"plants must be \"dense\" or a dict of sampling options (method, points, samples, "
                         f"seed), got {plants!r}")
    bad = [k for k in plants if k not in _SAMPLING_KEYS]
    if bad:
        raise InputError(f"plants: unknown sampling option {bad[0]!r} (valid: {', '.join(_SAMPLING_KEYS)})")
    opts = dict(plants)
    opts.setdefault("method", "grid")
    return opts


def _family_from_plant(plant: Any, plants: Mapping[str, Any] | None, design_omega: np.ndarray | None) -> _Family:
    opts = _sampling_options(plant, plants)
    method = opts.pop("method")
    samples = plant.sample(method, **opts)
    fn = lambda w: plant.frequency_response(w, samples, check_finite=False)  # noqa: E731
    return _Family(fn, len(samples), int(samples.nominal_index), samples.models, design_omega)


def _family(obj: Any, plants: Mapping[str, Any] | None, design_omega: Any) -> _Family:
    from ..plant import UncertainPlant
    from ..templates import TemplateSet

    dom = None
    if design_omega is not None:
        dom = np.unique(np.atleast_1d(np.asarray(design_omega, dtype=float)).ravel())
        if dom.size == 0 or not np.all(np.isfinite(dom)) or np.any(dom <= 0):
            raise InputError("design_omega must be positive finite frequencies in rad/s")
    if isinstance(obj, UncertainPlant):
        return _family_from_plant(obj, plants, dom)
    if isinstance(obj, TemplateSet):
        if dom is None:
            dom = obj.omega
        if plants is not None:
            if obj.plant is None:
                raise InputError("plants= resamples the templates' plant, but this TemplateSet has no plant "
                                 "(it was not built with TemplateSet.from_plant)")
            return _family_from_plant(obj.plant, plants, dom)
        if obj.response_fn is not None:
            fn = obj.response_fn
        elif obj.plant is not None and obj.samples is not None:
            plant, samples = obj.plant, obj.samples
            fn = lambda w: plant.frequency_response(w, samples, check_finite=False)  # noqa: E731
        elif obj.models is not None:
            models = obj.models
            fn = lambda w: models.freqresp(w, check_finite=False)  # noqa: E731
        else:
            return _Family(None, obj.n_plants, obj.nominal_index, None, dom, (obj.omega, obj.values))
        return _Family(fn, obj.n_plants, obj.nominal_index, obj.models, dom)
    raise InputError(f"verify needs a TemplateSet or an UncertainPlant, got {type(obj).__name__}")


def log_grid(design: np.ndarray, per_decade: float, min_points: int = 2) -> np.ndarray:
    """Log-spaced grid from a decade below to a decade above ``design`` (rad/s).

    Examples
    --------
    >>> log_grid(np.array([1.0, 10.0]), 10).size
    31
    """
    lo, hi = np.log10(design.min()) - 1.0, np.log10(design.max()) + 1.0
    n = max(min_points, int(np.ceil(per_decade * (hi - lo))) + 1)
    return np.logspace(lo, hi, n)


def _default_grid(design: np.ndarray) -> np.ndarray:
    return np.union1d(log_grid(design, _PER_DECADE, _MIN_POINTS), design)


def _log_weights(w: np.ndarray) -> np.ndarray:
    if w.size == 1:
        return np.ones(1)
    lw = np.log(w)
    edges = np.concatenate([[lw[0]], 0.5 * (lw[1:] + lw[:-1]), [lw[-1]]])
    return np.diff(edges)


# ------------------------------------------------------------------ nominal margins
def _bisect(fun: Callable[[float], float], a: float, b: float, iters: int = 60) -> float:
    fa = fun(a)
    for _ in range(iters):
        m = math.sqrt(a * b)
        fm = fun(m)
        if (fm > 0) == (fa > 0):
            a, fa = m, fm
        else:
            b = m
        if b / a - 1 < 1e-13:
            break
    return math.sqrt(a * b)


def _nominal_margins(omega: np.ndarray, L0: np.ndarray, g_eval: Callable, p_eval: Callable) -> NominalMargins:
    def loop_at(w: float) -> complex:
        return complex(g_eval(np.array([w]))[0] * p_eval(np.array([w]))[0])

    mag = np.abs(L0)
    fin = np.isfinite(L0)
    above = mag >= 1.0
    crossings = [i for i in range(omega.size - 1) if fin[i] and fin[i + 1] and above[i] != above[i + 1]]
    gain_w = [_bisect(lambda w: abs(loop_at(w)) - 1.0, omega[i], omega[i + 1]) for i in crossings]
    falling = [w for w, i in zip(gain_w, crossings) if above[i]]
    crossover = float(falling[0]) if falling else float("nan")
    pms = [float(np.degrees(np.angle(-loop_at(w)))) for w in gain_w]
    pm = min(pms) if pms else float("inf")
    im = L0.imag
    gms = []
    for i in range(omega.size - 1):
        if not (fin[i] and fin[i + 1]) or np.sign(im[i]) == np.sign(im[i + 1]) or im[i] == 0 and im[i + 1] == 0:
            continue
        if not (L0[i].real < 0 or L0[i + 1].real < 0):
            continue
        w = _bisect(lambda x: loop_at(x).imag, omega[i], omega[i + 1])
        v = loop_at(w)
        if v.real < 0 and abs(v.imag) <= 1e-6 * abs(v):
            gms.append(float(-20.0 * np.log10(abs(v))))
    gm = min(gms, key=abs) if gms else float("inf")
    return NominalMargins(float(gm), float(pm), crossover)


# ============================================================================ verify
def verify(templates_or_plant: Any, specs: Sequence[Any], controller: Any, *, prefilter: Any = None,
           omega: Any = None, plants: Mapping[str, Any] | str | None = None, tol_db: float = 1e-6,
           design_omega: Any = None, pade_order: int | None = None, assume_stable: bool = False,
           nyquist: bool | None = None) -> Verification:
    """Verify a QFT design on a dense frequency grid and a dense plant set, with closed-loop stability.

    Parameters
    ----------
    templates_or_plant : TemplateSet or UncertainPlant
        The plant family.  A :class:`~qftopt.templates.TemplateSet` is
        evaluated at any frequency through its plant, rational models or
        response function; an :class:`~qftopt.plant.UncertainPlant` is sampled
        with ``plants``.
    specs : sequence of Spec
        The specifications; each is checked on the grid points of its band.
    controller : control.TransferFunction or float
        The controller ``G`` (SISO, continuous, proper).
    prefilter : control.TransferFunction or float, optional
        The prefilter ``F``.  With it, :class:`~qftopt.specs.Tracking` checks
        the absolute tolerances ``|T_l| <= |F T_k| <= |T_u|``; without, the
        spread of ``|T_k|`` over the plants.  Its own stability is checked.
    omega : array_like, optional
        The dense grid (rad/s), used as given.  Default: at least 1000
        log-spaced points (200 per decade) from a decade below the lowest to a
        decade above the highest design frequency, united with the design
        frequencies and refined near lightly damped closed-loop poles (where a
        resonance peak could fall between grid points).
    plants : dict or "dense", optional
        Sampling options ``{"method", "points", "samples", "seed"}`` of
        :meth:`UncertainPlant.sample` for an UncertainPlant; ``"dense"`` (the
        default for an UncertainPlant) is a grid with up to 20 points per
        uncertain parameter and about 4000 plants at most.  Given with a
        TemplateSet, its plant is resampled (the default there is the
        templates' own plants).
    tol_db : float
        A spec holds where its margin is ``<= tol_db``.
    design_omega : array_like, optional
        Design frequencies (rad/s) for the per-design-frequency margins and
        the default grid; default: the templates' frequencies, else the union
        of the specs' frequency lists.
    pade_order : int, optional
        Order of the diagonal Padé approximants of the delays.  Default: the
        smallest order (>= 2) with phase error <= 1 deg up to three times the
        highest frequency where some ``|L_k|`` is >= 1.
    assume_stable : bool
        Treat plants *without a rational model* (FRD data, non-rational
        plants) as closed-loop stable for ``success``.  Nothing is proven:
        ``stable`` stays None and ``stability_assumed`` is set.
    nyquist : bool, optional
        Run the Nyquist count for every rational plant (True), for none
        (False), or for the plants with a delay only (None, default).  For
        delay-free plants the eigenvalues decide and a disagreement is only
        flagged; for plants with a delay both methods must agree.

    Returns
    -------
    Verification

    Raises
    ------
    InputError
        Bad controller or prefilter (improper, discrete, MIMO), no frequencies
        to build a grid from, an explicit ``omega`` where the family cannot be
        evaluated.

    Notes
    -----
    Stability is internal (hidden modes of pole-zero cancellations between
    ``G`` and ``P`` count) and asymptotic: a pole counts as stable only if
    its real part is below minus its error bound (plus ``1e3 eps max|p|``),
    so poles on the imaginary axis make the loop unstable.

    With the default grid, the worst point of each spec is refined by two
    zooms on the grid cell around it, so ``SpecCheck.worst_margin_db`` and
    ``at_omega`` may lie (slightly) off the grid.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)},
    ...                                            {"k": 1, "a": 1})
    >>> G = control.tf([30 / 5, 30], [1 / 300, 1])
    >>> v = verify(plant, [qft.RobustStability(1.2)], G, design_omega=[0.1, 1, 10], plants={"points": 5})
    >>> v.stable, v.n_plants, v.feasible
    (True, 25, False)
    >>> c = v.specs[0]      # the M-circle is crossed between the design frequencies
    >>> round(c.worst_margin_db, 2), round(c.at_omega, 2), c.at_plant
    (0.27, 4.25, 0)
    >>> max(c.design_margins_db.values()) < 0
    True
    """
    from ..specs import Tracking

    specs = list(specs)
    tol_db = float(tol_db)
    fam = _family(templates_or_plant, plants, design_omega)
    lists = [s.omega for s in specs if getattr(s, "omega", None) is not None]
    if omega is None and fam.response is not None and fam.design_omega is None and not lists:
        raise InputError("no frequencies to build the dense grid from: give omega= or design_omega= "
                         "(or specs with frequency lists)")
    nc, dc = _system_coefficients(controller, "controller")
    pf = None if prefilter is None else _system_coefficients(prefilter, "prefilter")
    notes: list[str] = []
    n = fam.n_plants

    dom = fam.design_omega
    if dom is None:
        if lists:
            dom = np.unique(np.concatenate(lists))
    if dom is not None:
        dom = np.unique(np.asarray(dom, dtype=float))

    def g_eval(w: np.ndarray) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        return np.polyval(nc, s) / np.polyval(dc, s)

    # ---------------------------------------------------------------- stability
    models = fam.models
    rows = _plant_rows(models) if models is not None else []
    max_re = np.full(n, np.nan)
    cl_poles: list[np.ndarray] = [np.empty(0, dtype=complex)] * n
    status: list[bool | None] = [None] * n
    ill_posed: list[int] = []
    improper = [j for j, r in enumerate(rows) if r[0].size > r[1].size]
    delay_plants = [j for j, r in enumerate(rows) if r[2] > 0]
    nyq = np.full(n, np.nan)
    disagree: list[int] = []
    used_pade: int | None = None
    w_lo_ref = float(dom.min()) if dom is not None else (float(np.min(omega)) if omega is not None else 1.0)
    w_hi_ref = float(dom.max()) if dom is not None else (float(np.max(omega)) if omega is not None else 1.0)
    if improper:
        notes.append(f"plants {_index_list(improper)} are improper and cannot be realized: stability not decided")
    if rows:
        ok_rows = [j for j in range(n) if j not in set(improper)]
        loopdata: dict[int, _LoopData] = {}
        check_nyq = [j for j in ok_rows if (nyquist is None and rows[j][2] > 0) or nyquist is True]
        for j in set(check_nyq) | set(delay_plants):
            loopdata[j] = _LoopData(rows[j][0], rows[j][1], rows[j][2], nc, dc)
        if delay_plants:
            if pade_order is not None:
                used_pade = int(pade_order)
                if used_pade < 1:
                    raise InputError(f"pade_order must be >= 1, got {pade_order!r}")
            else:
                x_max = 0.0
                for j in delay_plants:
                    ld = loopdata[j]
                    lo, hi = ld.frequency_range(w_lo_ref, w_hi_ref)
                    wg = _gain_one_frequency(lambda w: ld.loop(w, delay=False), lo, hi)
                    x_max = max(x_max, _PADE_FACTOR * wg * ld.tau)
                used_pade, err = _choose_pade_order(x_max)
                if err > _PADE_TOL_DEG:
                    notes.append(f"Padé order {used_pade} has a {err:.2g} deg phase error up to omega*tau = "
                                 f"{x_max:.3g}: the Padé stability verdict is approximate")
        poles, pbounds, ill = _eig_poles([rows[j] for j in ok_rows], nc, dc, used_pade or 2)
        ill_set = {ok_rows[i] for i in ill}
        dc_inf = nc[0] / dc[0] if nc.size == dc.size else 0.0
        for i, j in enumerate(ok_rows):
            if j in ill_set:
                ill_posed.append(j)
                status[j] = False
                continue
            p = poles[i]
            cl_poles[j] = p
            mr = float(np.max(p.real)) if p.size else -np.inf
            max_re[j] = mr
            # a pole counts as stable only if its real part is negative beyond its error bound
            slack = pbounds[i] + _STAB_RTOL * (np.max(np.abs(p)) if p.size else 0.0)
            stab = bool(np.all(p.real < -slack))
            if rows[j][2] > 0:
                dp_inf = rows[j][0][0] / rows[j][1][0] if rows[j][0].size == rows[j][1].size else 0.0
                if abs(dc_inf * dp_inf) >= 1.0:
                    ill_posed.append(j)
                    status[j] = False
                    continue
            status[j] = stab
        for j in check_nyq:
            if status[j] is False and j in ill_posed:
                continue
            z, why = _nyquist_rhp(loopdata[j], w_lo_ref, w_hi_ref)
            if z is None:
                if rows[j][2] > 0:
                    status[j] = None
                    notes.append(f"plant {j}: Nyquist check inconclusive ({why})")
                continue
            nyq[j] = z
            if (z == 0) != bool(status[j]):
                disagree.append(j)
                if rows[j][2] > 0:
                    status[j] = None
        if disagree:
            notes.append(f"eigenvalue and Nyquist verdicts disagree for plants {_index_list(disagree)}")
        if used_pade is not None:
            notes.append(f"delays of {len(delay_plants)} plants replaced by order-{used_pade} Padé approximants "
                         "for the eigenvalues" + ("" if nyquist is False else ", cross-checked by a Nyquist count"))
    else:
        notes.append("no rational plant models: closed-loop stability cannot be proven"
                     + (" (assumed, as requested)" if assume_stable else ""))
    ill_posed = sorted(set(ill_posed))

    pf_stable: bool | None = None
    if pf is not None:
        A, _, _, _ = _realize(pf[0][None, :], pf[1][None, :])
        ev = np.linalg.eigvals(A[0]) if A.shape[1] else np.empty(0)
        pf_stable = bool(ev.size == 0 or np.max(ev.real) < -_STAB_RTOL * max(np.max(np.abs(ev)), 1e-300))

    # ---------------------------------------------------------------- grid
    dense = True
    if omega is not None:
        grid = np.unique(np.atleast_1d(np.asarray(omega, dtype=float)).ravel())
        if grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
            raise InputError("omega must be positive finite frequencies in rad/s")
    elif fam.response is None:
        grid = np.asarray(fam.fixed_values[0], dtype=float)
        dense = False
        notes.append("the plant family is known only at its design frequencies: specs checked there only")
    else:
        if dom is None:
            raise InputError("no frequencies to build the dense grid from: give omega= or design_omega= "
                             "(or specs with frequency lists)")
        grid = _default_grid(dom)
        lo, hi = grid[0], grid[-1]
        extra = []
        for j in range(n):
            p = cl_poles[j]
            if p.size == 0:
                continue
            mag = np.abs(p)
            with np.errstate(invalid="ignore", divide="ignore"):
                zeta = -p.real / mag
            sel = (p.imag > 0) & (zeta < _REFINE_ZETA) & (p.imag >= lo) & (p.imag <= hi)
            for wd, z in zip(p.imag[sel], zeta[sel]):
                extra.append((abs(z), wd))
        if pf is not None and pf[1].size > 1:
            for r in np.roots(pf[1]):
                z = -r.real / abs(r)
                if r.imag > 0 and z < _REFINE_ZETA and lo <= r.imag <= hi:
                    extra.append((abs(z), r.imag))
        if extra:
            extra.sort()
            extra = extra[:_MAX_REFINE // 5]
            pts = np.concatenate([wd * (1.0 + max(z, 1e-6) * np.array([-1.0, -0.5, 0.0, 0.5, 1.0]))
                                  for z, wd in extra])
            pts = pts[(pts > lo) & (pts < hi)]
            grid = np.union1d(grid, pts)
            notes.append(f"grid refined near {len(extra)} lightly damped closed-loop pole frequencies")

    # ---------------------------------------------------------------- spec evaluation
    Gw = g_eval(grid)
    Fw = None if pf is None else np.polyval(pf[0], 1j * grid) / np.polyval(pf[1], 1j * grid)
    ns = len(specs)
    masks = [np.asarray(s.applies(grid, design=False), dtype=bool) for s in specs]
    curve = [np.full(grid.size, np.nan) for _ in specs]
    argp = [np.full(grid.size, -1, dtype=int) for _ in specs]
    L0 = np.empty(grid.size, dtype=complex)
    bad_rows = np.zeros(grid.size, dtype=bool)
    chunk = max(1, _CHUNK_ELEMENTS // max(n, 1))
    for start in range(0, grid.size, chunk):
        sl = slice(start, min(start + chunk, grid.size))
        P = fam.evaluate(grid[sl])
        G = Gw[sl]
        L = G[:, None] * P
        fin = np.all(np.isfinite(P), axis=1) & np.isfinite(G)
        bad_rows[sl] = ~fin
        L0[sl] = L[:, fam.nominal_index]
        for k, s in enumerate(specs):
            m_sub = masks[k][sl] & fin
            if not np.any(m_sub):
                continue
            w_sub = grid[sl][m_sub]
            F_sub = None
            if isinstance(s, Tracking) and Fw is not None:
                F_sub = Fw[sl][m_sub]
            with np.errstate(all="ignore"):
                m = np.asarray(s.margin_db(w_sub, L[m_sub], P[m_sub], G[m_sub], F_sub), dtype=float)
            m = np.where(np.isnan(m), np.inf, m)
            idx = np.flatnonzero(m_sub) + start
            argp[k][idx] = np.argmax(m, axis=1)
            curve[k][idx] = np.max(m, axis=1)
    if np.any(bad_rows):
        notes.append(f"{int(bad_rows.sum())} grid frequencies dropped (a plant or the controller has a pole "
                     f"on the imaginary axis there), e.g. omega = {grid[bad_rows][0]:.6g} rad/s")
        keep = ~bad_rows
        grid, L0, Gw = grid[keep], L0[keep], Gw[keep]
        masks = [mk[keep] for mk in masks]
        curve = [c[keep] for c in curve]
        argp = [a[keep] for a in argp]

    # design-frequency margins
    design_rows: list[dict] = [dict() for _ in specs]
    if dom is not None and ns:
        try:
            Pd = fam.evaluate(dom)
        except InputError:
            Pd = None
        if Pd is not None:
            Gd = g_eval(dom)
            Ld = Gd[:, None] * Pd
            Fd = None if pf is None else np.polyval(pf[0], 1j * dom) / np.polyval(pf[1], 1j * dom)
            for k, s in enumerate(specs):
                ap = np.asarray(s.applies(dom, design=True), dtype=bool)
                if not np.any(ap):
                    continue
                F_sub = Fd[ap] if (isinstance(s, Tracking) and Fd is not None) else None
                with np.errstate(all="ignore"):
                    m = np.asarray(s.margin_db(dom[ap], Ld[ap], Pd[ap], Gd[ap], F_sub), dtype=float)
                m = np.where(np.isnan(m), np.inf, m)
                design_rows[k] = {float(w): float(v) for w, v in zip(dom[ap], np.max(m, axis=1))}

    checks: list[SpecCheck] = []
    for k, s in enumerate(specs):
        mk = masks[k] & ~np.isnan(curve[k])
        if not np.any(mk):
            checks.append(SpecCheck(s.kind, s.describe(), float("nan"), float("nan"), -1, design_rows[k], 0.0,
                                    np.empty(0), np.empty(0), tol_db))
            continue
        wb, cb, pb = grid[mk], curve[k][mk], argp[k][mk]
        i = int(np.argmax(cb))
        wts = _log_weights(wb)
        frac = float(np.sum(wts[cb > tol_db]) / np.sum(wts))
        w_star, m_star, p_star = float(wb[i]), float(cb[i]), int(pb[i])
        if fam.response is not None and omega is None and np.isfinite(m_star) and wb.size > 2:
            w_star, m_star, p_star = _refine_peak(s, fam, g_eval, pf, wb, i, (w_star, m_star, p_star))
        checks.append(SpecCheck(s.kind, s.describe(), m_star, w_star, p_star, design_rows[k],
                                frac, wb, cb, tol_db))

    worst = max((c.worst_margin_db for c in checks), default=-np.inf)
    if any(np.isnan(c.worst_margin_db) for c in checks):
        worst = float("nan") if all(np.isnan(c.worst_margin_db) for c in checks) else \
            max(c.worst_margin_db for c in checks if not np.isnan(c.worst_margin_db))
    feasible = all(c.ok for c in checks)

    # ---------------------------------------------------------------- verdicts
    no_model = rows == []
    unstable = sorted(j for j in range(n) if status[j] is False)
    unproven = sorted(j for j in range(n) if status[j] is None)
    if unstable or pf_stable is False:
        stable: bool | None = False
    elif unproven:
        stable = None
    else:
        stable = True
    assumed = bool(assume_stable and stable is None and no_model)
    success = bool(feasible and (stable is True or assumed))

    # nominal margins
    nom = fam.nominal_index
    if models is not None and nom not in improper:
        num0, den0, tau0 = rows[nom]

        def p_eval(w: np.ndarray) -> np.ndarray:
            s = 1j * w
            return np.polyval(num0, s) / np.polyval(den0, s) * np.exp(-s * tau0)
    elif fam.response is not None:
        def p_eval(w: np.ndarray) -> np.ndarray:
            return fam.evaluate(w)[:, nom]
    else:
        p_eval = None
    if p_eval is not None:
        nm = _nominal_margins(grid, L0, g_eval, p_eval)
    else:
        nm = NominalMargins(float("nan"), float("nan"), float("nan"))

    message = _message(checks, feasible, stable, unstable, unproven, ill_posed, pf_stable, max_re, n, grid,
                       assumed, disagree, tol_db)
    return Verification(
        feasible=bool(feasible), stable=stable, success=success, worst_margin_db=float(worst),
        specs=tuple(checks), unstable_plants=tuple(int(j) for j in unstable), max_real_pole=max_re,
        n_plants=int(n), omega=grid, nominal_margins=nm, message=message, tol_db=tol_db,
        design_omega=dom, unproven_plants=tuple(int(j) for j in unproven), stability_assumed=assumed,
        ill_posed_plants=tuple(int(j) for j in ill_posed), delay_plants=tuple(int(j) for j in delay_plants),
        pade_order=used_pade, nyquist_rhp=nyq, nyquist_disagreements=tuple(int(j) for j in disagree),
        prefilter_stable=pf_stable, dense=dense, closed_loop_poles=tuple(cl_poles), notes=tuple(notes))


def _refine_peak(spec: Any, fam: _Family, g_eval: Callable, pf: Any, wb: np.ndarray, i: int,
                 best: tuple[float, float, int]) -> tuple[float, float, int]:
    """Zoom twice on the grid cell around the worst margin of a spec (within its band)."""
    from ..specs import Tracking

    lo, hi = wb[max(i - 1, 0)], wb[min(i + 1, wb.size - 1)]
    for _ in range(2):
        w = np.geomspace(lo, hi, 41)
        w = w[np.asarray(spec.applies(w, design=False), dtype=bool)]
        if w.size == 0:
            break
        P = fam.evaluate(w)
        if not np.all(np.isfinite(P)):
            break
        G = g_eval(w)
        F = None
        if pf is not None and isinstance(spec, Tracking):
            F = np.polyval(pf[0], 1j * w) / np.polyval(pf[1], 1j * w)
        with np.errstate(all="ignore"):
            m = np.asarray(spec.margin_db(w, G[:, None] * P, P, G, F), dtype=float)
        m = np.where(np.isnan(m), np.inf, m)
        mw = np.max(m, axis=1)
        j = int(np.argmax(mw))
        if mw[j] > best[1]:
            best = (float(w[j]), float(mw[j]), int(np.argmax(m[j])))
        lo, hi = w[max(j - 1, 0)], w[min(j + 1, w.size - 1)]
        if hi <= lo:
            break
    return best


def _message(checks: list[SpecCheck], feasible: bool, stable: bool | None, unstable: list[int],
             unproven: list[int], ill_posed: list[int], pf_stable: bool | None, max_re: np.ndarray, n: int,
             grid: np.ndarray, assumed: bool, disagree: list[int], tol_db: float) -> str:
    parts = []
    for c in checks:
        if np.isnan(c.worst_margin_db):
            parts.append(f"{c.kind} was not checked (no grid frequency in its band)")
        elif not c.ok:
            parts.append(f"{c.kind} is violated by {c.worst_margin_db:.3g} dB at omega = {c.at_omega:.4g} rad/s "
                         f"(plant {c.at_plant}, {100 * c.violated_fraction:.1f}% of its band)")
    if unstable:
        j = unstable[0]
        if j in ill_posed:
            what = "ill-posed: 1 + G(inf)P(inf) = 0, or a neutral delay loop"
        else:
            what = f"max real pole {max_re[j]:.4g}"
        parts.append(f"the closed loop is unstable for {len(unstable)} of {n} plants (e.g. plant {j}: {what})")
    if pf_stable is False:
        parts.append("the prefilter is unstable")
    if stable is None and not assumed:
        why = "Padé and Nyquist disagree or are inconclusive" if disagree else "no usable rational model"
        parts.append(f"closed-loop stability of {len(unproven) or n} plants is not proven ({why})")
    if parts:
        return "Failed: " + "; ".join(parts) + "."
    worst = max((c.worst_margin_db for c in checks), default=-np.inf)
    nspec = f"{len(checks)} spec{' holds' if len(checks) == 1 else 's hold'}"
    stab = (f"closed-loop stability of {len(unproven) or n} plants is assumed, not proven" if assumed
            else "every closed loop is stable")
    return (f"Verified: {nspec} on {grid.size} frequencies x {n} plants (worst margin {worst:.3g} dB) and {stab}.")
