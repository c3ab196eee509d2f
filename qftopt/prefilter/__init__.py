"""The second degree of freedom: automatic prefilter synthesis (:func:`synthesize_prefilter`).

The loop ``G`` makes the closed-loop family ``T_k = L_k/(1 + L_k)`` tight enough
(the tracking *spread*); the prefilter ``F`` then puts every ``F T_k`` between the
tolerances: ``|Tl| <= |F T_k| <= |Tu|`` on the tracking band, for every plant.

With the poles of ``F`` fixed, ``|F(j omega)|^2`` is linear in the coefficients
of the numerator's spectral polynomial (:mod:`.spectral`), and per frequency
only ``min_k |T_k|`` and ``max_k |T_k|`` matter: the tolerances are a linear
programme (:mod:`.lp`, cvxpy + Clarabel) whose solution is factored into a
stable, minimum-phase, proper ``F``.  The poles are searched over a grid of
scales (from the band's lower end to 30 times its upper end) of real poles
(log-spaced over a spread) and of complex pairs (a damping), each candidate
costing one small LP.  Objectives:

* ``"margin"``: the largest fraction ``t`` of the room (the gap between the
  tolerance ratio and the spread, at every frequency) kept as margin;
* ``"bandwidth"``: least ``|F|^2`` over the two decades above the band where
  the tolerances are imposed (the roll-off of the paper's F3), at a fixed
  margin fraction;
* ``"effort"``: least peak over frequency of ``max_k |F G/(1 + L_k)|`` (the
  reference-to-input gain of the worst plant), at a fixed margin fraction.

``bandwidth=`` imposes the tolerances only up to that frequency (the paper's
F2, a gain that meets them up to 8 rad/s).  The DC gain is the one the
tolerances imply (their ratio to ``T_k(0)``).  The result is verified with
:func:`qftopt.verify` (the dense grid, the worst-case plant search for a
parameter box, the prefilter's stability); a counterexample's frequency
and plant join the LP and it is solved again.  A tracking spec that no ``F``
can meet (the spread of ``|T_k|`` exceeds the tolerance ratio somewhere) is
reported as infeasible, naming the frequency.

A tracking spec without a band holds on the whole axis, as the verification
checks it: the fit covers the design frequencies, the verification's
counterexamples join it wherever they lie (not only inside the design
frequencies' range), and the limit omega -> inf is checked first from the
asymptotic slopes (:func:`high_frequency_obstruction`: ``|F T_k|`` must fall
between ``|Tu|`` and ``|Tl|``, a condition on the prefilter's relative
degree); a failure says which band the fit used and why.

**Sampled loops** (a sampled family, ``dt = T``: a
:class:`~qftopt.sampled.SampledPlant` or a sampled
:class:`~qftopt.templates.TemplateSet`, with a discrete controller ``G(z)`` of
the same sample time): ``F(z)`` is designed in the w' plane
(:mod:`qftopt.wplane`, an exact change of variable): ``|F(exp(j omega T))| =
|F_w(j nu)|``, ``nu = warp(omega, T) = (2/T) tan(omega T / 2)``.  The
tolerances ``|Tl(j omega)|``, ``|Tu(j omega)|`` and the family's
``|T_k(exp(j omega T))|`` are taken at the physical ``omega``; the spectral
basis, the positivity grid, the pole search (real poles and pairs of ``F_w``
in the left half w'-plane) and the root refinement run in ``nu``; the LP grid
is log-spaced in ``nu``.  The result is ``F = tf_from_w(F_w, T)``: stable and
minimum phase in z (every pole and zero inside the unit circle), ``dt = T``,
verified with :func:`qftopt.verify` on the sampled family (the loop at the
sampling instants).  A tracking spec without a band holds on the whole
interval ``(0, pi/T]``: the fit covers it (log-spaced in ``nu`` up to
``0.999 pi/T``, and ``pi/T`` itself when ``F T_k`` can be nonzero there),
and the limit at ``z = -1`` (``omega = pi/T``, ``nu = inf``) is checked first
(:func:`nyquist_obstruction`, the w' counterpart of
:func:`high_frequency_obstruction`): the tolerances are finite there, so
``F T_k`` must not vanish at ``z = -1``, which needs a closed loop of w'
relative degree 0 (``G(-1) != 0`` and ``P_k(-1) != 0``) and a prefilter with
as many zeros as poles.  The time base is the family's; a continuous
controller with a sampled family (or the reverse, or two sample times) is an
:class:`~qftopt.exceptions.InputError`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .._blas import single_blas_threaded
from ..exceptions import InputError, SpecError, SynthesisError
from ..specs import Tracking
from .spectral import (closed_loop_family, controller_response, nonnegative_on_axis, pole_pairs, real_poles,
                       spectral_basis, spectral_factor)

__all__ = ["PrefilterStructure", "PrefilterResult", "synthesize_prefilter", "PREFILTER_OBJECTIVES",
           "high_frequency_obstruction", "nyquist_obstruction"]

PREFILTER_OBJECTIVES = ("margin", "bandwidth", "effort")
_OPTIONS = {"margin_fraction": 0.25, "per_decade": 40, "max_refinements": 3, "scales": 24,
            "spreads": (1.0, 2.0, 4.0), "dampings": (0.5, 0.8), "verify": {}}


@dataclass(frozen=True)
class PrefilterStructure:
    """A prefilter ``F(s) = N(s)/D(s)`` with ``zeros`` finite zeros and ``poles`` poles.

    Parameters
    ----------
    zeros, poles : int
        Degrees of ``N`` and ``D`` (``zeros <= poles``: proper).
    poles_at : sequence of float, optional
        Fixed pole magnitudes (rad/s; real poles at ``-p``); default: searched.
        For a sampled family they are the poles of the w' form ``F_w``: ``w = -p``,
        ``z = (1 - p T/2) / (1 + p T/2)``.

    The time base is the plant family's (a sampled family gives a prefilter in z).

    Examples
    --------
    >>> PrefilterStructure(0, 4).label
    '0/4'
    >>> PrefilterStructure(1, 2, poles_at=(10.0, 20.0)).denominator().tolist()
    [1.0, 30.0, 200.0]
    """

    zeros: int = 0
    poles: int = 2
    poles_at: tuple | None = None

    def __post_init__(self) -> None:
        for name in ("zeros", "poles"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InputError(f"PrefilterStructure: {name} must be a non-negative integer, got {v!r}")
        if self.zeros > self.poles:
            raise InputError(f"PrefilterStructure {self.zeros}/{self.poles}: more zeros than poles is improper")
        if self.poles_at is not None:
            p = tuple(float(x) for x in self.poles_at)
            if len(p) != self.poles or not all(math.isfinite(x) and x > 0 for x in p):
                raise InputError(f"PrefilterStructure: poles_at must hold {self.poles} positive pole magnitudes "
                                 f"(rad/s), got {self.poles_at!r}")
            object.__setattr__(self, "poles_at", p)

    @property
    def label(self) -> str:
        return f"{self.zeros}/{self.poles}"

    def denominator(self) -> np.ndarray:
        """``D(s)`` of the fixed poles (monic, highest power first)."""
        if self.poles_at is None:
            raise InputError("PrefilterStructure: the poles are not fixed")
        return np.real(np.poly(-np.array(self.poles_at))) if self.poles else np.array([1.0])

    def to_dict(self) -> dict:
        return {"zeros": int(self.zeros), "poles": int(self.poles),
                "poles_at": None if self.poles_at is None else list(self.poles_at)}


@dataclass(frozen=True, eq=False)
class PrefilterResult:
    """Result of :func:`synthesize_prefilter` (like :class:`~qftopt.synthesis.SynthesisResult`).

    Attributes
    ----------
    success : bool
        The prefilter passed :func:`qftopt.verify` (tolerances on the band,
        every plant, the worst-case search; ``F`` stable).
    status : Status
    message : str
    prefilter : control.TransferFunction or None
    structure : PrefilterStructure
        With the poles found.
    margin_fraction : float
        The fraction of the room kept as margin by the LP (``t``).
    worst_margin_db : float
        The verification's worst tracking margin (dB; negative = met).
    objective, objective_value : str, float
    band : (float, float)
        Where the tolerances are imposed (rad/s).
    verification : Verification or None
    timings : dict
    refinements : int
    candidates : list
        The pole search's log.
    dt : float or None
        The sample time of a prefilter in z (``None``: continuous).
    """

    success: bool
    status: Any
    message: str
    prefilter: Any
    structure: PrefilterStructure
    margin_fraction: float
    worst_margin_db: float
    objective: str
    objective_value: float
    band: tuple
    verification: Any
    timings: dict
    refinements: int = 0
    candidates: list = field(default_factory=list)
    dt: float | None = None

    def __bool__(self) -> bool:
        return self.success

    def __repr__(self) -> str:
        return (f"PrefilterResult(success={self.success}, status={self.status.value!r}, structure="
                f"{self.structure.label!r}, worst_margin_db={self.worst_margin_db:.4g})")

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """The tracking margins over frequency of the verification (:func:`qftopt.plotting.plot_verification`).

        Examples
        --------
        >>> p = pre.plot()  # doctest: +SKIP
        """
        if self.verification is None:
            raise InputError(f"this prefilter result ({self.status.value}) has no verification to plot")
        from ..plotting import plot_verification

        kwargs.setdefault("title", f"prefilter {self.structure.label}: tracking margins"
                          + ("" if self.success else f" (FAILED: {self.status.value})"))
        return plot_verification(self.verification, ax=ax, **kwargs)

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``prefilter`` block of ``qftopt design --json``); a prefilter in z
        carries ``dt`` (its ``num``, ``den`` are coefficients in z), a continuous one has no ``dt`` key."""
        F = self.prefilter
        v = self.verification
        return {"status": self.status.value, "success": self.success, "message": self.message,
                **({} if self.dt is None else {"dt": float(self.dt)}),
                "structure": self.structure.to_dict(),
                "num": None if F is None else np.asarray(F.num[0][0], float).tolist(),
                "den": None if F is None else np.asarray(F.den[0][0], float).tolist(),
                "margin_fraction": self.margin_fraction, "worst_margin_db": self.worst_margin_db,
                "objective": self.objective, "objective_value": self.objective_value,
                "band": [float(self.band[0]), float(self.band[1])], "refinements": self.refinements,
                "verification": None if v is None else {"success": v.success, "feasible": v.feasible,
                                                        "worst_margin_db": v.worst_margin_db,
                                                        "prefilter_stable": v.prefilter_stable,
                                                        "message": v.message},
                "timings": dict(self.timings)}


# ----------------------------------------------------------------------------- the steps
def _check(tracking: Any, objective: str, options: dict | None) -> dict:
    if not isinstance(tracking, Tracking):
        raise SpecError(f"synthesize_prefilter needs a qft.Tracking spec, got {type(tracking).__name__}")
    if objective not in PREFILTER_OBJECTIVES:
        raise InputError(f"objective must be one of {PREFILTER_OBJECTIVES}, got {objective!r}")
    opts = dict(_OPTIONS)
    bad = set(options or {}) - set(opts)
    if bad:
        raise InputError(f"unknown prefilter option(s) {sorted(bad)}; known: {sorted(opts)}")
    opts.update(options or {})
    return opts


def _lp_family(obj: Any, design_omega: Any) -> Any:
    """The plants the LP sees: a box densely sampled, else the family's own plants."""
    from ..plant import UncertainPlant
    from ..templates import TemplateSet
    from ..verify.family import family_of

    box = isinstance(obj, UncertainPlant) or (isinstance(obj, TemplateSet) and obj.plant is not None)
    return family_of(obj, "dense" if box else None, design_omega)


@dataclass(frozen=True)
class _Plane:
    """Where the polynomial machinery runs: the s plane (``dt = None``: ``nu = omega``) or the w' plane
    of a sampled loop (``nu = warp(omega, dt)``, ``inf`` at ``pi/dt``)."""

    dt: float | None = None

    @property
    def nyquist(self) -> float:
        return math.inf if self.dt is None else math.pi / self.dt

    def nu(self, omega: Any) -> np.ndarray:
        """The plane frequency of the physical ``omega`` (rad/s)."""
        from ..wplane import warp

        w = np.asarray(omega, float)
        return w if self.dt is None else warp(w, self.dt)

    def omega(self, nu: Any) -> np.ndarray:
        """The physical frequency of the plane frequency ``nu``."""
        from ..wplane import unwarp

        v = np.asarray(nu, float)
        return v if self.dt is None else unwarp(v, self.dt)

    def band(self, band: tuple) -> tuple[float, float]:
        """The physical ``band`` in plane frequencies (the upper end at most the discrete root cap)."""
        if self.dt is None:
            return band
        from ..controllers import ControllerStructure

        cap = ControllerStructure(0, 0, dt=self.dt).root_cap()
        lo, hi = (float(v) for v in self.nu(np.array(band, float)))
        return lo, min(hi, cap)

    def output(self, F: Any) -> Any:
        """The prefilter of the plane's ``F``: itself, or ``F(z) = tf_from_w(F_w, dt)``."""
        if F is None or self.dt is None:
            return F
        from ..wplane import tf_from_w

        return tf_from_w(F, self.dt)


@dataclass
class _Rows:
    """Tolerance rows of the LP: frequencies (physical ``omega`` and the plane's ``nu``) and the allowed
    interval of ``|F|^2``."""

    omega: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    room_db: np.ndarray
    nu: np.ndarray | None = None

    @property
    def plane(self) -> np.ndarray:
        """The frequencies of the spectral basis (``nu``; ``omega`` when continuous)."""
        return self.omega if self.nu is None else self.nu


def _rows(fam: Any, ctrl: tuple, spec: Tracking, omega: np.ndarray, extra_T: list, plane: _Plane = _Plane()
          ) -> _Rows:
    """``lo = (|Tl| / min_k |T_k|)^2`` and ``hi = (|Tu| / max_k |T_k|)^2`` at ``omega`` (plus the
    extra plants' ``T``), and the room ``20 log10(|Tu/Tl|) - spread`` in dB (physical ``omega``)."""
    T = np.abs(closed_loop_family(fam, ctrl, omega, plane.dt))
    for f in extra_T:
        T = np.hstack([T, np.abs(f(omega))])
    tmin, tmax = T.min(axis=1), T.max(axis=1)
    l, u = spec.tolerances(omega)
    room = 20 * np.log10(u / l) - 20 * np.log10(tmax / tmin)
    lo, hi = (l / tmin) ** 2, (u / tmax) ** 2
    # no room (e.g. at DC with Tl(0) = Tu(0)): the centre.  The DC row (below the band) always takes the
    # centre, the DC gain the tolerances imply, whatever the spread of T_k(0) there
    tight = (room < 1e-9) | (omega < omega.min() * (1 + 1e-12))
    c = np.sqrt(lo * hi)
    return _Rows(omega, np.where(tight, c, lo), np.where(tight, c, np.maximum(hi, lo)), room,
                 None if plane.dt is None else plane.nu(omega))


def _band(spec: Tracking, design_omega: Any, bandwidth: float | None, dt: float | None = None
          ) -> tuple[float, float]:
    om = spec.omega if spec.omega is not None else (None if design_omega is None else np.asarray(design_omega))
    if om is None:
        raise InputError("the tracking spec has no band and no design frequencies were given")
    lo, hi = float(np.min(om)), float(np.max(om))
    if dt is not None:
        nyq = math.pi / dt
        tail = f"the Nyquist frequency pi/T = {nyq:.6g} rad/s of the sampled plants (T = {dt:g} s)"
        if spec.omega is not None and hi >= nyq * (1 - 1e-12):
            raise InputError(f"the tracking spec's band reaches {hi:g} rad/s, at or above {tail} (a band-less "
                             "spec holds on the whole interval (0, pi/T])")
        if design_omega is not None:
            d = np.atleast_1d(np.asarray(design_omega, float))
            if np.any(d >= nyq * (1 - 1e-12)):
                raise InputError(f"design frequency {float(d[d >= nyq * (1 - 1e-12)][0]):g} rad/s is at or above "
                                 f"{tail}")
        if bandwidth is not None and not bandwidth < nyq:
            raise InputError(f"bandwidth = {bandwidth!r} rad/s is at or above {tail}")
    if bandwidth is not None:
        if not (math.isfinite(bandwidth) and bandwidth > lo):
            raise InputError(f"bandwidth must be a frequency above the band's lower end {lo:g} rad/s, "
                             f"got {bandwidth!r}")
        hi = min(hi, float(bandwidth))
    return lo, hi


def _band_text(spec: Tracking, band: tuple, bandwidth: float | None, dt: float | None = None) -> str:
    """``"the band [0.01, 1000] rad/s (...)"``: the band the fit used, and why."""
    text = f"the band [{band[0]:g}, {band[1]:g}] rad/s"
    if bandwidth is not None:
        return text + f" (the tolerances up to bandwidth = {bandwidth:g} rad/s)"
    if spec.omega is None and dt is not None:
        return text + (f" (the spec has no band: it holds on the whole interval (0, pi/T = {math.pi / dt:g}] rad/s "
                       f"of the sampled loop, T = {dt:g} s; the fit covers it, log-spaced in the w' frequency "
                       "nu = (2/T) tan(omega T/2), with z = -1 where F T_k can be nonzero there)")
    if spec.omega is None:
        return text + (" of the design frequencies (the spec has no band: it holds on the whole axis; the fit "
                       "covers the design frequencies and the verification's counterexamples wherever they are, "
                       "the verification the whole axis, the limit omega -> inf is checked from the slopes)")
    return text + " (the spec's frequencies)"


def _slope(f: Any, w: float) -> float:
    """The log-log slope of ``|f|`` at ``w`` (from ``w`` to ``10 w``); NaN where it vanishes."""
    a, b = np.abs(f(np.array([w]))).ravel()[0], np.abs(f(np.array([10.0 * w]))).ravel()[0]
    with np.errstate(all="ignore"):
        return float(np.log10(b / a)) if a > 0 and b > 0 and np.isfinite(a * b) else math.nan


def high_frequency_obstruction(fam: Any, ctrl: tuple, spec: Tracking, structure: PrefilterStructure,
                               band: tuple) -> str:
    """Why no prefilter of ``structure`` can meet a band-less tracking spec as omega -> inf (``""``:
    no obstruction proven): ``|F T_k|`` falls as ``omega^-(r_F + r_T)`` (``r_F`` the prefilter's
    relative degree, ``r_T`` the closed loop's, read from the slopes far above the band), and it must
    stay between ``|Tl| ~ omega^-r_l`` and ``|Tu| ~ omega^-r_u``: ``r_u <= r_F + r_T <= r_l``.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> from qftopt.verify.family import family_of
    >>> fam = family_of(qft.UncertainPlant.from_expression("1/(s*(s+1))", {}), None, [1.0])
    >>> spec = qft.Tracking(control.tf([1.0], [1.0, 2.0, 1.0]), control.tf([2.0], [1.0, 1.0]))
    >>> high_frequency_obstruction(fam, ([1.0], [1.0]), spec, PrefilterStructure(0, 2), (0.1, 10.0))[:60]
    'as omega -> inf |F T| falls as omega^-4 (prefilter relative '
    >>> high_frequency_obstruction(fam, ([1.0], [1.0]), spec, PrefilterStructure(0, 0), (0.1, 10.0))
    ''
    """
    if spec.omega is not None or fam.response is None:
        return ""
    w = band[1] * 1e6
    try:
        t_slope = [_slope(lambda om, k=k: closed_loop_family(fam, ctrl, om)[:, k], w) for k in range(fam.n_plants)]
        l_slope = _slope(lambda om: spec.tolerances(om)[0], w)
        u_slope = _slope(lambda om: spec.tolerances(om)[1], w)
    except Exception:       # noqa: BLE001  (tolerances or responses that cannot be evaluated there)
        return ""
    q = np.array(t_slope + [l_slope, u_slope])
    if not np.all(np.isfinite(q)) or np.any(np.abs(q - np.round(q)) > 0.05):
        return ""           # not yet asymptotic (or a delay's ripple): no claim
    r_f = structure.poles - structure.zeros
    r_t = -np.round(q[:-2]).astype(int)
    r_l, r_u = -int(round(l_slope)), -int(round(u_slope))
    lo, hi = int(r_t.min()) + r_f, int(r_t.max()) + r_f
    if hi <= r_l and lo >= r_u:
        return ""
    a, b = max(0, r_u - int(r_t.min())), r_l - int(r_t.max())
    need = ("no proper prefilter can" if b < a else
            f"a prefilter of relative degree {a} can" if a == b else f"a prefilter of relative degree {a} to {b} can")
    side = "below |Tl|" if hi > r_l else "above |Tu|"
    return (f"as omega -> inf |F T| falls as omega^-{hi if hi > r_l else lo} (prefilter relative degree {r_f} + "
            f"closed loop {int(r_t.max()) if hi > r_l else int(r_t.min())}), {side} (|Tl| ~ omega^-{r_l}, "
            f"|Tu| ~ omega^-{r_u}): {need} stay between them (the spec has no band: it holds on the whole axis)")


def _degree(rows: np.ndarray) -> np.ndarray:
    """Degrees of polynomial rows (highest power first, zero-padded on the left); -1 for a zero row."""
    rows = np.atleast_2d(np.asarray(rows, float))
    nz = rows != 0
    first = np.where(nz.any(axis=1), np.argmax(nz, axis=1), rows.shape[1])
    return rows.shape[1] - 1 - first


def nyquist_degrees(fam: Any, ctrl: tuple, dt: float) -> np.ndarray | None:
    """The w' relative degree of every closed loop ``T_k = L_k / (1 + L_k)`` of a sampled family: the
    order of the zero of ``T_k`` at ``z = -1`` (``omega = pi/T``, ``nu = inf``); ``None`` when the
    family has no models (no claim).

    ``L_k = G P_k`` in w' (exact: :func:`qftopt.wplane.z_to_w`); its relative degree is the
    controller's plus the plant's; a controller pole at ``z = -1`` (an improper ``G_w``) gives
    ``T_k(-1) = 1``: degree 0.

    Examples
    --------
    >>> import numpy as np, qftopt as qft
    >>> from qftopt.verify.family import family_of
    >>> fam = family_of(qft.SampledPlant.from_expression("k/(z - 0.5)", {"k": (1, 2)}, dt=0.1), None, [1.0])
    >>> nyquist_degrees(fam, (np.array([1.0]), np.array([1.0])), 0.1).tolist()[:2]     # G = 1: T(-1) != 0
    [0, 0]
    >>> nyquist_degrees(fam, (np.array([1.0, 1.0]), np.array([1.0, 0.0])), 0.1).max()  # G = (z + 1)/z
    np.int64(1)
    """
    from ..wplane import z_to_w

    try:
        wm = fam.w_models
    except InputError:
        return None
    if wm is None:
        return None
    r_h = _degree(wm.den) - _degree(wm.num)
    r_h = np.where(_degree(wm.num) < 0, 10 ** 6, r_h)                # a zero plant: T_k = 0 everywhere
    try:
        nw, dw = z_to_w(ctrl[0], ctrl[1], dt)
        r_g = int(_degree(dw)[0] - _degree(nw)[0]) if _degree(nw)[0] >= 0 else 10 ** 6
    except InputError:                                               # a pole at z = -1: G_w improper
        r_g = -(10 ** 6)
    return np.maximum(r_h + r_g, 0).astype(int)


def nyquist_obstruction(fam: Any, ctrl: tuple, spec: Tracking, structure: PrefilterStructure, dt: float) -> str:
    """Why no prefilter of ``structure`` can meet a band-less tracking spec of a sampled loop at
    ``z = -1`` (``""``: no obstruction proven).

    The w' counterpart of :func:`high_frequency_obstruction`: ``z = -1`` (``omega = pi/T``) is the w'
    limit ``nu -> inf``, where ``|F T_k|`` behaves as ``nu^-(r_F + r_T)`` (``r_F = poles - zeros``
    the prefilter's w' relative degree, ``r_T`` the closed loop's, :func:`nyquist_degrees`), while the
    tolerances are taken at the physical ``pi/T``, where ``|Tl(j pi/T)|`` and ``|Tu(j pi/T)|`` are
    finite: ``F T_k`` must not vanish at ``z = -1`` when ``|Tl(j pi/T)| > 0`` (``r_F + r_T = 0`` for
    every plant), and must vanish when ``|Tu(j pi/T)| = 0``.

    Examples
    --------
    >>> import control, numpy as np, qftopt as qft
    >>> from qftopt.verify.family import family_of
    >>> fam = family_of(qft.SampledPlant.from_expression("k/(z - 0.5)", {"k": (1, 2)}, dt=0.1), None, [1.0])
    >>> spec = qft.Tracking(control.tf([1.0], [0.1, 1.0]), control.tf([2.0], [0.1, 1.0]))
    >>> print(nyquist_obstruction(fam, (np.array([1.0]), np.array([1.0])), spec, PrefilterStructure(0, 1), 0.1))
    at z = -1 (omega = pi/T = 31.4159 rad/s) |F T_k| = 0 for every plant: the prefilter 0/1 has w' relative degree 1 (F(-1) = 0), below |Tl(j pi/T)| = 0.3033 (the spec has no band: it holds on the whole interval (0, pi/T]): a prefilter with as many zeros as poles (w' relative degree 0) can stay between |Tl| and |Tu| there
    >>> nyquist_obstruction(fam, (np.array([1.0]), np.array([1.0])), spec, PrefilterStructure(1, 1), 0.1)
    ''
    """
    if spec.omega is not None:
        return ""
    r_t = nyquist_degrees(fam, ctrl, dt)
    if r_t is None or r_t.size == 0:
        return ""
    nyq = math.pi / dt
    try:
        tl, tu = (float(np.abs(np.asarray(v, complex)).ravel()[0]) for v in spec.tolerances(np.array([nyq])))
    except Exception:       # noqa: BLE001  (tolerances that cannot be evaluated there: no claim)
        return ""
    r_f = structure.poles - structure.zeros
    head = f"at z = -1 (omega = pi/T = {nyq:.6g} rad/s)"
    tail = "(the spec has no band: it holds on the whole interval (0, pi/T])"
    if tl > 0 and int(r_t.max()) + r_f > 0:
        n0 = int(np.sum(r_t + r_f > 0))
        who = "every plant" if n0 == r_t.size else f"{n0} of {r_t.size} plants"
        if r_t.max() > 0:
            return (f"{head} |F T_k| = 0 for {who}: the closed loop T_k vanishes there (w' relative degree "
                    f"{int(r_t.max())}: the loop G P_k is zero at z = -1), below |Tl(j pi/T)| = {tl:.4g} {tail}: "
                    "no prefilter can; a controller with G(-1) != 0 (w' relative degree 0: as many zeros as "
                    "poles) on plants with P(-1) != 0, or a band for the spec below pi/T, can")
        return (f"{head} |F T_k| = 0 for {who}: the prefilter {structure.label} has w' relative degree {r_f} "
                f"(F(-1) = 0), below |Tl(j pi/T)| = {tl:.4g} {tail}: a prefilter with as many zeros as poles "
                "(w' relative degree 0) can stay between |Tl| and |Tu| there")
    if tu == 0 and int(r_t.min()) + r_f == 0:
        return (f"{head} |Tu(j pi/T)| = 0 but |F T_k| != 0 for some plant (prefilter w' relative degree {r_f}, "
                f"closed loop {int(r_t.min())}) {tail}: a prefilter of w' relative degree 1 or more can")
    return ""


def _nyquist_row(fam: Any, ctrl: tuple, structure: PrefilterStructure, dt: float) -> bool:
    """Whether ``pi/T`` (``z = -1``) is an LP row: ``F`` of w' relative degree 0 and every ``T_k(-1) != 0``
    (otherwise ``F T_k(-1) = 0`` whatever ``F``: :func:`nyquist_obstruction` decides)."""
    r_t = nyquist_degrees(fam, ctrl, dt)
    return r_t is not None and structure.poles == structure.zeros and bool(np.all(r_t == 0))


def _sampled_grid(band: tuple, per_decade: float, design_omega: Any, extra: Any, whole_axis: bool,
                  plane: _Plane, nyquist_row: bool) -> np.ndarray:
    """:func:`_grid` of a sampled loop: log-spaced in ``nu`` (mapped back to ``omega``) on ``band``, or,
    for a band-less spec, from ``band[0]`` to ``0.999 pi/T`` and ``pi/T`` itself (``nyquist_row``)."""
    lo, hi = band
    nyq = plane.nyquist
    top = 0.999 * nyq if whole_axis else hi
    nlo, nhi = (float(v) for v in plane.nu(np.array([lo, top])))
    n = int(math.ceil(per_decade * math.log10(nhi / nlo))) + 1
    parts = [plane.omega(np.geomspace(nlo, nhi, max(n, 2))), [lo, top, lo * 1e-4]]
    if whole_axis and nyquist_row:
        parts.append([nyq])
    if design_omega is not None:
        d = np.asarray(design_omega, float)
        parts.append(d[(d >= lo) & (d <= top)])
    if extra is not None:
        e = np.asarray(extra, float)
        if whole_axis:
            keep = (e > 0) & (e < nyq * (1 - 1e-12)) | ((np.abs(e - nyq) <= 1e-12 * nyq) & nyquist_row)
        else:
            keep = (e >= lo * (1 - 1e-9)) & (e <= hi * (1 + 1e-9))
        parts.append(np.where(np.abs(e - nyq) <= 1e-12 * nyq, nyq, e)[keep])
    return np.unique(np.concatenate([np.asarray(p, float) for p in parts]))


def _grid(band: tuple, per_decade: float, design_omega: Any, extra: Any = None, whole_axis: bool = False
          ) -> np.ndarray:
    """The LP's frequencies: log-spaced on ``band``, a DC proxy, the design frequencies in the band and
    ``extra`` (the verification's counterexamples: inside the band, or anywhere for a ``whole_axis`` spec)."""
    lo, hi = band
    n = int(math.ceil(per_decade * math.log10(hi / lo))) + 1
    parts = [np.geomspace(lo, hi, max(n, 2)), [lo * 1e-4]]          # and a DC proxy
    if design_omega is not None:
        d = np.asarray(design_omega, float)
        parts.append(d[(d >= lo) & (d <= hi)])
    if extra is not None:
        e = np.asarray(extra, float)
        parts.append(e[(e > 0) & np.isfinite(e)] if whole_axis else e[(e >= lo * (1 - 1e-9)) & (e <= hi * (1 + 1e-9))])
    return np.unique(np.concatenate([np.asarray(p, float) for p in parts]))


def _pole_sets(structure: PrefilterStructure, band: tuple, opts: dict) -> list[np.ndarray]:
    """The candidate denominators (monic, in the plane: ``band`` in plane frequencies)."""
    if structure.poles_at is not None or structure.poles == 0:
        return [structure.denominator() if structure.poles else np.array([1.0])]
    lo, hi = band
    scales = np.geomspace(lo, 30.0 * hi, int(opts["scales"]))
    sets = [real_poles(float(sc), structure.poles, float(sp)) for sc in scales for sp in opts["spreads"]]
    if structure.poles >= 2:    # complex pairs: a prefilter may need to peak (|F| > |F(0)|)
        sets += [pole_pairs(float(sc), structure.poles, float(z)) for sc in scales for z in opts["dampings"]]
    return sets


def _costs(objective: str, fam: Any, ctrl: tuple, band: tuple, m: int, D: np.ndarray, plane: _Plane = _Plane()
           ) -> dict:
    """The LP cost of the cost objectives for denominator ``D`` (``band`` physical; the cost grids
    log-spaced in the plane frequency: for a sampled loop they stay below ``pi/T``)."""
    lo, hi = plane.band(band)
    if objective == "bandwidth":
        w = np.geomspace(hi, 100.0 * hi, 40)
        return {"cost": spectral_basis(w, m, D).sum(axis=0)}
    w = np.geomspace(lo / 10.0, 100.0 * hi, 200)
    om = plane.omega(w)
    G = controller_response(ctrl, om, plane.dt)
    with np.errstate(all="ignore"):
        c = np.max(np.abs(G[:, None] / (1.0 + G[:, None] * fam.evaluate(om))) ** 2, axis=1)
    return {"effort": spectral_basis(w, m, D) * c[:, None]}


def _solve_pole_set(rows: _Rows, D: np.ndarray, m: int, objective: str, t_req: float | None, costs: dict | None,
                    pos_grid: np.ndarray, t_min: float = 0.0) -> tuple[Any, float]:
    """One pole set: the LP's best margin fraction, or the least cost at ``t_req``; (outcome, score)."""
    from .lp import MagnitudeLP

    lp = MagnitudeLP(spectral_basis(rows.plane, m, D), rows.lo, rows.hi, spectral_basis(pos_grid, m, D))
    if objective == "margin" or costs is None:
        out = lp.maximize_margin(t_min)
        return out, (-out.t if out.ok else math.inf)
    out = lp.minimize(t_req, **costs)
    return out, (out.value if out.ok else math.inf)


def _pos_grid(band: tuple) -> np.ndarray:
    return np.concatenate([[0.0], np.geomspace(band[0] * 1e-3, band[1] * 1e4, 300)])


def _search_poles(rows: _Rows, structure: PrefilterStructure, band: tuple, opts: dict, plane: _Plane = _Plane()
                  ) -> tuple[Any, np.ndarray, float, list]:
    """The pole sets of the grid ranked by the LP's margin fraction (elastic: the least violation
    when no pole set meets every row).  Returns the best (outcome, D, t), and the log (poles in the
    plane: w' for a sampled loop)."""
    m = structure.zeros
    pband = plane.band(band)
    pos = _pos_grid(pband)
    log, ranked = [], []
    for D in _pole_sets(structure, pband, opts):
        out, _ = _solve_pole_set(rows, D, m, "margin", None, None, pos, t_min=-50.0)
        log.append({"poles": (-np.roots(D)).real.tolist() if D.size > 1 else [], "t": out.t, "status": out.status})
        if out.ok:
            ranked.append((out.t, out, D))
    ranked.sort(key=lambda it: -it[0])
    return ranked, log


def _shape(rows: _Rows, structure: PrefilterStructure, band: tuple, ranked: list, opts: dict,
           plane: _Plane = _Plane()) -> tuple[Any, np.ndarray, float]:
    """Poles and zeros together (:func:`~qftopt.prefilter.shape.refine_roots`) from the LP's best pole
    sets: ``(F, D, mu)``; with fixed poles, the LP's best."""
    if structure.poles_at is not None or structure.poles == 0 or not ranked:
        if not ranked:
            return None, np.array([1.0]), math.nan
        t, out, D = ranked[0]
        F = _factor(out, D)
        return F, D, t
    from .shape import refine_roots

    starts = [F for F in (_factor(out, D) for _, out, D in ranked[:2]) if F is not None]
    F, mu, _ = refine_roots(rows, structure.zeros, structure.poles, starts, band, dt=plane.dt)
    t0, out0, D0 = ranked[0]
    if F is None or not mu > t0:
        return _factor(out0, D0), D0, t0
    return F, np.asarray(F.den[0][0], float), mu


def _cost_step(rows: _Rows, structure: PrefilterStructure, band: tuple, objective: str, fam: Any, ctrl: tuple,
               D: np.ndarray, t: float, opts: dict, plane: _Plane = _Plane()) -> tuple[Any, float, float]:
    """With the poles found, the least cost at margin fraction ``min(margin_fraction, 0.9 t)``:
    ``(F, t_used, cost)`` (the margin design when the cost LP fails)."""
    t_req = min(float(opts["margin_fraction"]), 0.9 * t)
    costs, pos = _costs(objective, fam, ctrl, band, structure.zeros, D, plane), _pos_grid(plane.band(band))
    out, _ = _solve_pole_set(rows, D, structure.zeros, objective, t_req, costs, pos)
    if not out.ok:
        # ``t`` of the root refinement is a fraction of the room in dB; the LP's is linear in |F|^2, smaller
        # where the room is wide: retry at the LP's own margin fraction for these poles
        best, _ = _solve_pole_set(rows, D, structure.zeros, "margin", None, None, pos)
        if best.ok and best.t > 0:
            t_req = min(float(opts["margin_fraction"]), 0.9 * best.t)
            out, _ = _solve_pole_set(rows, D, structure.zeros, objective, t_req, costs, pos)
    if not out.ok:
        return None, t, math.nan
    return _factor(out, D), t_req, out.value


def _factor(out: Any, D: np.ndarray) -> Any:
    """``F = N/D`` with ``N`` the spectral factor of the LP's ``R`` (None if ``R`` dips below 0)."""
    import control

    ok, _ = nonnegative_on_axis(out.x)
    if not ok:
        return None
    N = spectral_factor(out.x)
    return control.tf(N, D)


def _verify_prefilter(obj: Any, spec: Tracking, ctrl_tf: Any, F: Any, design_omega: Any, kw: dict) -> Any:
    from ..verify import verify

    kw = dict(kw)
    from ..plant import UncertainPlant
    from ..templates import TemplateSet

    if isinstance(obj, TemplateSet) and obj.plant is not None:
        obj = obj.plant
    if isinstance(obj, UncertainPlant):
        kw.setdefault("plants", "dense")
    return verify(obj, [spec], ctrl_tf, prefilter=F, design_omega=design_omega, **kw)


def _banded_spec(spec: Tracking, band: tuple) -> Tracking:
    """The tracking spec on ``band`` only (for ``bandwidth=``)."""
    if spec.omega is not None and spec.omega[0] >= band[0] and spec.omega[-1] <= band[1]:
        return spec
    om = [] if spec.omega is None else [w for w in spec.omega if band[0] <= w <= band[1]]
    om = sorted(set(om) | {band[0], band[1]})
    return Tracking(spec.lower, spec.upper, omega=om)


def _extra_plants(fam: Any, v: Any, ctrl: tuple, plane: _Plane = _Plane()) -> list:
    """Closed-loop responses (callables of the physical omega) of the plants where ``v`` failed (box
    families)."""
    if fam.plant is None:
        return []
    pts = [w.parameters for w in v.counterexamples if w.parameters]
    if not pts:
        return []
    samples = fam.plant.sample("list", points=pts, include_nominal=False)
    plant = fam.plant

    def T(omega: np.ndarray) -> np.ndarray:
        G = controller_response(ctrl, omega, plane.dt)
        L = G[:, None] * plant.frequency_response(omega, samples, check_finite=False)
        with np.errstate(all="ignore"):
            return L / (1.0 + L)
    return [T]


@single_blas_threaded
def synthesize_prefilter(templates: Any, controller: Any, tracking: Tracking,
                         structure: PrefilterStructure = PrefilterStructure(0, 4), *, objective: str = "margin",
                         bandwidth: float | None = None, design_omega: Any = None, verification: Any = None,
                         raise_on_failure: bool = True, options: dict | None = None) -> PrefilterResult:
    """Design the prefilter ``F`` of a two-degree-of-freedom QFT loop for a tracking spec.

    Parameters
    ----------
    templates : TemplateSet, UncertainPlant or SampledPlant
        The plant family (a parameter box is densely sampled for the LP and
        searched by the verification). A sampled family (``dt = T``) gives a
        prefilter in z (module docstring).
    controller : control.TransferFunction
        The loop controller ``G``: continuous for a continuous family, discrete
        with the family's sample time for a sampled one (a number fits both).
    tracking : Tracking
        The tolerances ``Tl``, ``Tu`` and their band.
    structure : PrefilterStructure
        Zeros and poles of ``F`` (poles fixed with ``poles_at``, else searched).
    objective : {"margin", "bandwidth", "effort"}
        See the module docstring.
    bandwidth : float, optional
        Impose the tolerances only up to this frequency (rad/s).
    design_omega : array_like, optional
        Frequencies that must be in the LP grid (default: the templates').
    verification : TemplateSet, UncertainPlant or SampledPlant, optional
        The family to verify on (default: ``templates``; a box densely), of the
        same time base.
    raise_on_failure : bool
        Raise :class:`~qftopt.exceptions.SynthesisError` carrying the result on failure.
    options : dict, optional
        ``margin_fraction`` (0.25: the margin kept with the cost objectives, as
        a fraction of the room), ``per_decade`` (40: LP grid density),
        ``max_refinements`` (3), ``scales`` (24), ``spreads`` ((1, 2, 4): real
        poles) and ``dampings`` ((0.5, 0.8): complex pairs): the pole search,
        ``verify`` (keywords of :func:`qftopt.verify`).

    Returns
    -------
    PrefilterResult
        For a sampled family ``prefilter`` is ``F(z)`` (``dt = T``) and ``dt`` is set.

    Raises
    ------
    InputError
        Bad arguments; mixed time bases (a continuous controller with a sampled family, a discrete
        one with a continuous family, two sample times, a verification family of another time base);
        for a sampled family, a band, design frequency or ``bandwidth`` at or above ``pi/T``.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 2), "a": (1, 2)})
    >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 5.0], points=3)
    >>> spec = qft.Tracking(control.tf([4.0], [1, 3, 4]), control.tf([9.0], [1, 3.6, 9]), omega=[0.1, 1.0, 5.0])
    >>> res = qft.synthesize_prefilter(ts, control.tf([20.0, 20.0], [0.01, 1.0]), spec, qft.PrefilterStructure(1, 3))
    >>> res.success, res.verification.prefilter_stable, bool(res.worst_margin_db < 0)
    (True, True, True)

    The same loop sampled at ``T = 0.05`` s (the controller discretized): a prefilter in z.

    >>> T = 0.05
    >>> tz = qft.TemplateSet.from_plant(p.discretize(T), [0.1, 1.0, 5.0], points=3)
    >>> Gd = qft.discretize_controller(control.tf([20.0, 20.0], [0.01, 1.0]), T, "tustin")
    >>> rz = qft.synthesize_prefilter(tz, Gd, spec, qft.PrefilterStructure(1, 3))
    >>> rz.success, rz.prefilter.dt, bool(np.all(np.abs(rz.prefilter.poles()) < 1))
    (True, 0.05, True)
    """
    import control

    t0 = time.perf_counter()
    opts = _check(tracking, objective, options)
    if not isinstance(structure, PrefilterStructure):
        raise InputError("structure must be a qft.PrefilterStructure")
    dt, ctrl = _timebase(templates, controller, verification)
    plane = _Plane(dt)
    G = control.tf(*ctrl) if dt is None else control.tf(*ctrl, dt)
    dom = design_omega if design_omega is not None else getattr(templates, "omega", None)
    band = _band(tracking, dom, bandwidth, dt)
    spec = _banded_spec(tracking, band) if bandwidth is not None else tracking
    fam = _lp_family(templates, dom)
    whole = tracking.omega is None and bandwidth is None
    fit = (band[0], plane.nyquist) if whole and dt is not None else band       # where the tolerances are imposed
    if whole and dt is not None:
        why_hf = nyquist_obstruction(fam, ctrl, tracking, structure, dt)
        where = f"at z = -1 (omega = pi/T = {plane.nyquist:.6g} rad/s)"
    else:
        why_hf = high_frequency_obstruction(fam, ctrl, tracking, structure, band) if whole else ""
        where = "as omega -> inf"
    if why_hf:
        return _failure(_lines(f"no {structure.label} prefilter can meet the tracking spec {where}", why_hf),
                        "infeasible", structure, fit, objective, {"lp_s": 0.0, "verify_s": 0.0}, t0,
                        raise_on_failure, dt=dt)
    nyq_row = dt is not None and whole and _nyquist_row(fam, ctrl, structure, dt)
    vobj = templates if verification is None else verification
    timings = {"lp_s": 0.0, "verify_s": 0.0}
    extra_w, extra_T, refinements, v, F, t_star, value, log = None, [], 0, None, None, math.nan, math.nan, []
    D = np.array([1.0])
    for rnd in range(int(opts["max_refinements"]) + 1):
        ta = time.perf_counter()
        grid = (_grid(band, float(opts["per_decade"]), dom, extra_w, whole) if dt is None else
                _sampled_grid(band, float(opts["per_decade"]), dom, extra_w, whole, plane, nyq_row))
        rows = _rows(fam, ctrl, spec, grid, extra_T, plane)
        bad = np.flatnonzero((rows.room_db < -1e-6) & (rows.omega >= band[0] * (1 - 1e-9)))
        if bad.size:
            j = bad[np.argmin(rows.room_db[bad])]
            return _failure(f"no prefilter can meet the tracking spec: the spread of |T_k| exceeds the tolerance "
                            f"ratio |Tu/Tl| by {-rows.room_db[j]:.3g} dB at omega = {rows.omega[j]:.4g} rad/s "
                            "(the loop G must be tighter there)", "infeasible", structure, fit, objective,
                            timings, t0, raise_on_failure, rows.omega[j], dt=dt)
        ranked, log = _search_poles(rows, structure, band, opts, plane)
        F, D, t_star = _shape(rows, structure, band, ranked, opts, plane)
        value = t_star
        if F is not None and t_star >= 0 and objective != "margin":
            Fc, t_star, value = _cost_step(rows, structure, band, objective, fam, ctrl, D, t_star, opts, plane)
            F = Fc if Fc is not None else F
        timings["lp_s"] += time.perf_counter() - ta
        if F is None or not t_star >= 0:
            worst = "" if F is None else f" (the best keeps {t_star:.3g} of the room: negative = violated)"
            return _failure(_lines(f"no {structure.label} prefilter meets the tolerances at every frequency of the "
                                   f"band [{fit[0]:g}, {fit[1]:g}] rad/s{worst}: try more zeros and poles",
                                   f"the fit used {_band_text(tracking, fit, bandwidth, dt)}"), "infeasible",
                            structure, fit, objective, timings, t0, raise_on_failure, dt=dt)
        D = np.asarray(F.den[0][0], float)
        tv = time.perf_counter()
        v = _verify_prefilter(vobj, spec, G, plane.output(F), dom, opts["verify"])
        timings["verify_s"] += time.perf_counter() - tv
        if v.success or rnd == int(opts["max_refinements"]):
            break
        refinements += 1
        new_w = [w.omega for w in v.counterexamples if 0 < w.omega < math.inf]
        extra_w = np.union1d(extra_w if extra_w is not None else [], new_w)
        extra_T += _extra_plants(fam, v, ctrl, plane)
    return _finish(v, plane.output(F), D, t_star, value, structure, fit, objective, timings, t0, refinements, log,
                   raise_on_failure, dt)


def _timebase(templates: Any, controller: Any, verification: Any) -> tuple[float | None, tuple]:
    """The family's time base (``None`` or ``T``) and the controller's coefficients (in s, or in z),
    refusing mixed time bases."""
    from ..timebase import check_timebase
    from ..verify.discrete import discrete_coefficients, sampled_dt

    dt = sampled_dt(templates)
    check_timebase(controller, dt, "controller", "the plant family")
    if verification is not None:
        vdt = sampled_dt(verification)
        if not ((vdt is None and dt is None) or (vdt is not None and dt is not None and math.isclose(vdt, dt))):
            from ..timebase import describe_timebase

            raise InputError(f"the verification family is {describe_timebase(vdt)} but the plant family is "
                             f"{describe_timebase(dt)}: give both of the same time base")
    if dt is None:
        from ..verify._common import _system_coefficients

        return None, _system_coefficients(controller, "controller")
    return dt, discrete_coefficients(controller, "controller", dt)


def _lines(first: str, *details: str) -> str:
    """A failure message: one line saying what failed, then the details, one a line."""
    return "\n".join([first, *(d for d in details if d)])


def _result_structure(structure: PrefilterStructure, D: np.ndarray) -> PrefilterStructure:
    mags = sorted(float(abs(r)) for r in np.roots(D)) if D.size > 1 else []
    return PrefilterStructure(structure.zeros, structure.poles, poles_at=tuple(mags) if mags else None)


def _finish(v: Any, F: Any, D: np.ndarray, t_star: float, value: float, structure: PrefilterStructure, band: tuple,
            objective: str, timings: dict, t0: float, refinements: int, log: list,
            raise_on_failure: bool, dt: float | None = None) -> PrefilterResult:
    """The result of a verified (or not) prefilter ``F``; ``D`` its denominator in the plane (w' when
    sampled), whose root magnitudes are the result structure's ``poles_at``."""
    from ..synthesis.result import Status

    timings["total_s"] = time.perf_counter() - t0
    ok = bool(v.success)
    msg = (f"verified: {v.message}" if ok else f"the prefilter fails verification after {refinements} "
           f"refinement(s): {v.message}")
    res = PrefilterResult(ok, Status.OPTIMAL if ok else Status.VERIFICATION_FAILED, msg, F,
                          _result_structure(structure, D), float(t_star),
                          float(v.worst_margin_db), objective, float(value), band, v, timings, refinements, log, dt)
    if not ok and raise_on_failure:
        raise SynthesisError(res.message, res)
    return res


def _failure(message: str, status: str, structure: PrefilterStructure, band: tuple, objective: str, timings: dict,
             t0: float, raise_on_failure: bool, omega: float | None = None, dt: float | None = None
             ) -> PrefilterResult:
    from ..synthesis.result import Status

    timings["total_s"] = time.perf_counter() - t0
    res = PrefilterResult(False, Status(status), message, None, structure, math.nan, math.nan, objective, math.nan,
                          band, None, timings, dt=dt)
    if raise_on_failure:
        raise SynthesisError(message, res)
    return res
