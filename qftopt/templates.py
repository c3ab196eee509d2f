"""Plant templates: the frequency responses of an uncertain plant family.

A :class:`TemplateSet` is the single currency between plant models and
everything downstream: an ``omega`` vector (rad/s), a complex array
``values[n_omega, n_plants]``, the index of the nominal plant, continuous
(unwrapped) phases, and, where known, the rational model of each plant.

A template set has a time base :attr:`TemplateSet.dt`: ``None`` for continuous
plants (``P(j omega)``), the sample time ``T`` for sampled plants (the pulse
transfer functions ``H(exp(j omega T))`` of a :class:`~qftopt.sampled.SampledPlant`,
``omega`` physical, in ``(0, pi/T)``); sets of different time bases never mix.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from .exceptions import InputError
from .timebase import check_timebase, describe_timebase, timebase_of

__all__ = ["TemplateSet", "unwrap_family_phase", "tf_phase_deg", "loop_response"]


def _check_below_nyquist(omega: np.ndarray, dt: float, what: str) -> None:
    """Raise unless every frequency is below ``pi/dt`` (naming the first that is not, and ``pi/T``)."""
    nyq = np.pi / dt
    bad = omega >= nyq * (1 - 1e-12)
    if np.any(bad):
        raise InputError(f"{what}: omega = {float(omega[bad][0]):g} rad/s is at or above the Nyquist frequency "
                         f"pi/T = {nyq:.6g} rad/s of the sampled plants (T = {dt:g} s); sampled templates are taken "
                         "on (0, pi/T)")


def _as_design_omega(omega: Any) -> np.ndarray:
    om = np.atleast_1d(np.asarray(omega, dtype=float)).ravel()
    if om.size == 0:
        raise InputError("omega is empty: give at least one design frequency")
    bad = ~np.isfinite(om) | (om <= 0)
    if np.any(bad):
        raise InputError(f"omega must be positive finite frequencies in rad/s; got {om[bad][0]!r}")
    if np.any(np.diff(om) <= 0):
        raise InputError("omega must be strictly increasing (sorted, no repeats)")
    return om


def _rational_phase_deg(models: Any, omega: np.ndarray) -> np.ndarray | None:
    """Continuous phase (deg) of every rational model, as a sum of factor angles.

    ``arg P(j w) = arg(k) + sum arg(j w - z_i) - sum arg(j w - p_i) - tau w``: each
    factor angle is continuous in ``w`` (except for roots on the imaginary
    axis, where the phase is undefined), so the sum is the unwrapped phase
    without any sampling assumption.  Returns None when roots cannot be
    obtained.
    """
    num = np.asarray(models.num, dtype=float)
    den = np.asarray(models.den, dtype=float)
    delay = np.asarray(models.delay, dtype=float)
    n = num.shape[0]
    jw = 1j * omega[:, None]
    out = np.empty((omega.size, n))

    def factor_phase(coefs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # strip leading zeros row-wise by grouping samples with equal effective degree
        nz = coefs != 0
        lead = np.where(nz.any(axis=1), nz.argmax(axis=1), coefs.shape[1] - 1)
        ang = np.zeros((omega.size, n))
        k = np.zeros(n)
        for first in np.unique(lead):
            idx = np.flatnonzero(lead == first)
            c = coefs[idx, first:]
            k[idx] = c[:, 0]
            deg = c.shape[1] - 1
            if deg == 0:
                continue
            comp = np.zeros((idx.size, deg, deg))
            comp[:, 0, :] = -c[:, 1:] / c[:, :1]
            if deg > 1:
                comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
            roots = np.linalg.eigvals(comp)  # (m, deg)
            ang[:, idx] = np.sum(np.angle(jw[:, :, None] - roots[None, :, :]), axis=2)
        return ang, k

    try:
        an, kn = factor_phase(num)
        ad, kd = factor_phase(den)
    except np.linalg.LinAlgError:
        return None
    if np.any(kn == 0) or np.any(kd == 0):
        return None
    gain_angle = np.where(kn / kd < 0, -np.pi, 0.0)
    out = gain_angle[None, :] + an - ad - delay[None, :] * omega[:, None]
    return np.degrees(out)


def _tf_coefficients(system: Any, *, discrete: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
    """(num, den, delay) of a SISO transfer function or a plain gain (``discrete``: a discrete one is
    accepted too; its coefficients are in z)."""
    import control

    if isinstance(system, (int, float, np.floating, np.integer)):
        return np.array([float(system)]), np.array([1.0]), 0.0
    if isinstance(system, control.StateSpace):
        system = control.ss2tf(system)
    if not isinstance(system, control.TransferFunction):
        raise InputError(f"expected a control.TransferFunction or a number, got {type(system).__name__}")
    if system.ninputs != 1 or system.noutputs != 1:
        raise InputError("expected a SISO transfer function")
    if not system.isctime() and not discrete:
        raise InputError("expected a continuous-time transfer function")
    return (np.asarray(system.num[0][0], dtype=float), np.asarray(system.den[0][0], dtype=float), 0.0)


def _sampled_phase_deg(models: Any, omega: np.ndarray) -> np.ndarray | None:
    """Continuous phase (deg) of sampled models (``num``, ``den`` in z, ``dt``) at ``omega`` in
    ``[0, pi/T)``: the factor-angle sum of their exact w' images at ``nu = warp(omega, T)``
    (``exp(j omega T)`` is ``w = j nu``; the map is monotone on ``[0, pi/T)``, so continuity in
    ``nu`` is continuity in ``omega``)."""
    from .wplane import warp, z_to_w

    try:
        nw, dw = z_to_w(models.num, models.den, models.dt)
    except InputError:
        return None
    nu = warp(np.minimum(omega, np.nextafter(np.pi / models.dt, 0.0)), models.dt)
    return _rational_phase_deg(_Models(nw, dw, np.zeros(nw.shape[0])), nu)


class _Models:
    """Minimal stand-in for RationalModels (num, den, delay arrays)."""

    def __init__(self, num: np.ndarray, den: np.ndarray, delay: np.ndarray):
        self.num, self.den, self.delay = num, den, delay


class _SampledStandIn:
    """Minimal stand-in for SampledModels (num, den in z, dt)."""

    def __init__(self, num: np.ndarray, den: np.ndarray, dt: float):
        self.num, self.den, self.dt = num, den, dt


def tf_phase_deg(system: Any, omega: Any) -> tuple[np.ndarray, np.ndarray]:
    """Frequency response and continuous phase of a SISO transfer function.

    The phase is the sum of the angles of gain, zeros and poles, continuous
    in ``omega`` whatever the damping (no sampling assumption), starting at
    the principal phase of the low-frequency asymptote's sign.

    Parameters
    ----------
    system : control.TransferFunction or float
        The system.
    omega : array_like
        Frequencies in rad/s.

    Returns
    -------
    values : ndarray, complex
    phase_deg : ndarray

    Examples
    --------
    >>> import control
    >>> _, ph = tf_phase_deg(control.tf([1], [1, 0.002, 1]), [0.5, 2.0])
    >>> np.round(ph, 2).tolist()
    [-0.08, -179.92]
    """
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    num, den, delay = _tf_coefficients(system, discrete=True)
    dt = timebase_of(system)
    if isinstance(dt, float):
        nyq = np.pi / dt
        bad = ~(np.isfinite(om) & (om >= 0) & (om <= nyq * (1 + 4 * np.finfo(float).eps)))
        if np.any(bad):
            raise InputError(f"omega = {float(om[bad][0])!r} rad/s is outside [0, pi/T] = [0, {nyq:.6g}] rad/s "
                             f"of the discrete transfer function (T = {dt:g} s)")
        z = np.exp(1j * om * dt)
        vals = np.polyval(num, z) / np.polyval(den, z)
        width = max(num.size, den.size)
        pad = lambda c: np.concatenate([np.zeros(width - c.size), c])[None, :]  # noqa: E731
        ph = _sampled_phase_deg(_SampledStandIn(pad(num), pad(den), dt), om)
    else:
        vals = np.polyval(num, 1j * om) / np.polyval(den, 1j * om)
        ph = _rational_phase_deg(_Models(num[None, :], den[None, :], np.array([delay])), om)
    if ph is None:  # pragma: no cover - zero gain
        ph = np.degrees(np.unwrap(np.angle(vals)))[:, None]
    return vals, ph[:, 0]


def loop_response(templates: "TemplateSet", controller: Any, omega: Any) -> tuple[np.ndarray, np.ndarray]:
    """Nominal loop ``L0 = G P0`` on any frequency grid, with a continuous phase.

    The phase is consistent (modulo 360, and exactly at the design
    frequencies) with the template phases, so the loop can be drawn against
    the bounds.

    For sampled templates (``templates.dt = T``) the controller must be
    discrete with the same sample time (a number fits both) and the loop is
    ``G(exp(j omega T)) P0(exp(j omega T))``; a sampled loop is defined on
    ``[0, pi/T]`` only, so at frequencies above ``pi/T`` the values and phases
    are NaN (a plot of the loop stops at the Nyquist frequency).

    Parameters
    ----------
    templates : TemplateSet
        Supplies the nominal plant (its rational model, or the plant).
    controller : control.TransferFunction or float
        The controller ``G``.
    omega : array_like
        Frequencies in rad/s.

    Returns
    -------
    values : ndarray, complex
    phase_deg : ndarray

    Raises
    ------
    InputError
        A controller whose time base is not the templates' (naming both).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("1/(s*(s+1))", {})
    >>> ts = qft.TemplateSet.from_plant(p, [1.0])
    >>> L, ph = loop_response(ts, 2.0, [1.0])
    >>> round(float(ph[0]), 1)
    -135.0
    """
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    dt = templates.dt
    if not isinstance(controller, (int, float, np.floating, np.integer)):
        check_timebase(controller, dt, "the controller", "the templates")
    if dt is None:
        p0, ph0 = templates.nominal_response(om)
        g, phg = tf_phase_deg(controller, om)
        return g * p0, phg + ph0
    inside = om <= (np.pi / dt) * (1 + 4 * np.finfo(float).eps)
    L = np.full(om.shape, np.nan, dtype=complex)
    ph = np.full(om.shape, np.nan)
    if np.any(inside):
        p0, ph0 = templates.nominal_response(om[inside])
        g, phg = tf_phase_deg(controller, om[inside])
        L[inside], ph[inside] = g * p0, phg + ph0
    return L, ph


def _dense_unwrapped_phase(evaluate, omega: np.ndarray, per_decade: int = 400) -> np.ndarray:
    """Phase (deg) unwrapped along a dense log grid from omega[0]/100 to omega[-1]."""
    lo, hi = np.log10(omega[0]) - 2.0, np.log10(omega[-1])
    ndense = max(int(np.ceil((hi - lo) * per_decade)) + 1, 2)
    dense = np.union1d(np.logspace(lo, hi, ndense), omega)
    vals = evaluate(dense)
    ph = np.unwrap(np.angle(vals), axis=0)
    idx = np.searchsorted(dense, omega)
    return np.degrees(ph[idx])


def unwrap_family_phase(phase_deg: np.ndarray, nominal_index: int) -> np.ndarray:
    """Normalize continuous family phases to the Nichols-chart convention.

    Shifts every plant's (already frequency-continuous) phase by a multiple of
    360 deg so that, at the first frequency, the nominal lies in
    ``(-360, 0]`` and every other plant lies within 180 deg of the nominal.
    Phases stay continuous along frequency for each plant, and each template
    is a contiguous cloud around the nominal.

    Parameters
    ----------
    phase_deg : ndarray, shape (n_omega, n_plants)
        Phases continuous along axis 0.
    nominal_index : int
        Column of the nominal plant.

    Returns
    -------
    ndarray
        Shifted phases, same shape.

    Examples
    --------
    >>> ph = np.array([[90.0, 450.0 - 5.0]])
    >>> unwrap_family_phase(ph, 0)
    array([[-270., -275.]])
    """
    ph = np.array(phase_deg, dtype=float, copy=True)
    nom0 = ph[0, nominal_index]
    shift_nom = -360.0 * np.ceil(nom0 / 360.0)  # nominal into (-360, 0]
    ref = nom0 + shift_nom
    rel = ph[0, :] - ref
    shifts = -360.0 * np.round(rel / 360.0)
    ph += shifts[None, :]
    ph[:, nominal_index] = ph[:, nominal_index] - ph[0, nominal_index] + ref
    return ph


@dataclass(frozen=True, eq=False)
class TemplateSet:
    """Frequency responses of a plant family at the design frequencies.

    Parameters
    ----------
    omega : ndarray, shape (n_omega,)
        Design frequencies in rad/s, strictly increasing.
    values : ndarray, shape (n_omega, n_plants)
        Complex plant responses ``P_k(j omega_i)``.
    nominal_index : int
        Column of the nominal plant ``P_0``.
    phase_deg : ndarray, optional
        Continuous phases in degrees (same shape as ``values``); computed
        from the values if omitted.  Consistent modulo 360 with ``values``.
    models : RationalModels, optional
        The rational model (numerator, denominator, delay) of every plant,
        where known (see :mod:`qftopt.plant`); stability checks use them.
    parameters : ndarray, optional
        Parameter values of every plant, shape (n_plants, n_params).
    parameter_names : tuple of str
        Names of the parameter columns.
    active : ndarray of bool, optional
        Shape (n_omega, n_plants): the points that matter at each frequency
        (set by :meth:`reduced`); ``None`` means all.
    plant : UncertainPlant, optional
        The plant the templates were computed from (for denser re-sampling).
    samples : PlantSamples, optional
        The parameter samples of ``plant`` behind the columns.
    response_fn : callable, optional
        ``response_fn(omega) -> (n_omega, n_plants)`` complex responses of the
        same plants at any frequencies (for families that are neither an
        :class:`UncertainPlant` nor rational, e.g. LTI equivalents of a
        nonlinear plant).
    response_band : (float, float), optional
        Frequencies (rad/s) where ``response_fn`` is to be used; outside them
        the rational ``models`` give the responses (e.g. an LTI equivalent
        known accurately, or cheaply, only over its fit range).  ``None``:
        ``response_fn`` everywhere.
    dt : float, optional
        The time base: ``None`` for continuous plants, the sample time ``T``
        (s) for sampled ones (``values`` are ``H(exp(j omega T))``, every
        ``omega`` in ``(0, pi/T)``).  Taken from ``models`` (a
        :class:`~qftopt.zoh.SampledModels`) or ``plant`` (a
        :class:`~qftopt.sampled.SampledPlant`) when not given; given, it must
        agree with them (an :class:`InputError` names both otherwise).

    Examples
    --------
    >>> import numpy as np
    >>> ts = TemplateSet.from_frd([1.0, 10.0], np.array([[1 - 1j, 2 - 1j], [-0.1j, -0.2j]]))
    >>> ts.n_plants, ts.nominal_index
    (2, 0)
    >>> ts.phase_deg[1].round(1).tolist()
    [-90.0, -90.0]
    """

    omega: np.ndarray
    values: np.ndarray
    nominal_index: int = 0
    phase_deg: np.ndarray | None = None
    models: Any = None
    parameters: np.ndarray | None = None
    parameter_names: tuple[str, ...] = ()
    active: np.ndarray | None = None
    plant: Any = field(default=None, repr=False)
    samples: Any = field(default=None, repr=False)
    response_fn: Any = field(default=None, repr=False)
    response_band: tuple | None = None
    dt: float | None = None

    def __post_init__(self) -> None:
        om = _as_design_omega(self.omega)
        dt = self._resolve_timebase()
        object.__setattr__(self, "dt", dt)
        if dt is not None:
            _check_below_nyquist(om, dt, "the design frequencies")
        vals = np.asarray(self.values, dtype=complex)
        if vals.ndim == 1:
            vals = vals[:, None]
        if vals.ndim != 2 or vals.shape[0] != om.size:
            raise InputError(
                f"values must have shape (n_omega, n_plants) = ({om.size}, n); got {np.shape(self.values)}")
        if vals.shape[1] == 0:
            raise InputError("the template set has no plants")
        bad = ~np.isfinite(vals)
        if np.any(bad):
            i, k = np.argwhere(bad)[0]
            raise InputError(f"plant {k} has a non-finite response at omega={om[i]:g} rad/s (pole on the jw axis?)")
        zero = vals == 0
        if np.any(zero):
            i, k = np.argwhere(zero)[0]
            raise InputError(f"plant {k} has a zero response at omega={om[i]:g} rad/s: its template point "
                             "has no phase; move the design frequency")
        nom = int(self.nominal_index)
        if not 0 <= nom < vals.shape[1]:
            raise InputError(f"nominal_index {nom} out of range for {vals.shape[1]} plants")
        object.__setattr__(self, "omega", om)
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "nominal_index", nom)
        if self.phase_deg is None:
            ph = np.degrees(np.unwrap(np.angle(vals), axis=0))
            ph = unwrap_family_phase(ph, nom)
        else:
            ph = np.asarray(self.phase_deg, dtype=float)
            if ph.shape != vals.shape:
                raise InputError(f"phase_deg has shape {ph.shape}, values {vals.shape}")
            err = np.angle(np.exp(1j * np.radians(ph)) / np.exp(1j * np.angle(vals)))
            if np.max(np.abs(err)) > 1e-6:
                raise InputError("phase_deg is not consistent (modulo 360) with values")
        object.__setattr__(self, "phase_deg", ph)
        if self.active is not None:
            act = np.asarray(self.active, dtype=bool)
            if act.shape != vals.shape:
                raise InputError(f"active mask has shape {act.shape}, values {vals.shape}")
            act = act.copy()
            act[:, nom] = True
            object.__setattr__(self, "active", act)
        if self.parameters is not None:
            p = np.asarray(self.parameters, dtype=float)
            if p.ndim != 2 or p.shape[0] != vals.shape[1]:
                raise InputError(f"parameters must have shape (n_plants, n_params); got {p.shape}")
            object.__setattr__(self, "parameters", p)
        if self.models is not None and len(self.models) != vals.shape[1]:
            raise InputError(f"models has {len(self.models)} entries for {vals.shape[1]} plants")

    def _resolve_timebase(self) -> float | None:
        """The time base of the set: ``dt`` if given, else that of ``models`` / ``plant``; all must agree."""
        from .plant import RationalModels
        from .zoh import SampledModels, check_sample_time

        given = None if self.dt is None else check_sample_time(self.dt, "TemplateSet: dt")
        sources = []
        if isinstance(self.models, SampledModels):
            sources.append((self.models.dt, "the templates' models"))
        elif isinstance(self.models, RationalModels):
            sources.append((None, "the templates' models"))
        if self.plant is not None and not isinstance(timebase_of(self.plant), str):
            sources.append((timebase_of(self.plant), "the templates' plant"))
        ref, ref_what = (given, "dt") if given is not None else (sources[0] if sources else (None, "dt"))
        for value, what in sources:
            if (value is None) != (ref is None) or (value is not None and not np.isclose(value, ref, rtol=1e-9, atol=0.0)):
                raise InputError(f"TemplateSet: {what} {'are' if what.endswith('s') else 'is'} "
                                 f"{describe_timebase(value)} but {ref_what} is {describe_timebase(ref)}: continuous "
                                 "and sampled plants do not mix in one template set")
        return ref

    @functools.cached_property
    def w_models(self) -> Any:
        """The plants' models in the w' plane for a sampled set (:func:`qftopt.wplane.sampled_to_w`:
        continuous-looking :class:`~qftopt.plant.RationalModels`, exact, no delay), ``models`` itself for
        a continuous set (None without models). What s-polynomial machinery (stability, limits) takes.

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
        >>> ts = qft.TemplateSet.from_plant(p.discretize(0.1), [1.0], points=3)
        >>> type(ts.w_models).__name__, ts.w_models.delay.tolist()
        ('RationalModels', [0.0, 0.0, 0.0])
        """
        if self.dt is None or self.models is None:
            return self.models
        from .wplane import sampled_to_w

        return sampled_to_w(self.models)

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_plant(cls, plant: Any, omega: Any, *, sampling: str = "grid", points: Any = None,
                   samples: int | None = None, seed: int | None = None) -> "TemplateSet":
        """Templates of an :class:`~qftopt.plant.UncertainPlant` at ``omega``.

        Parameters
        ----------
        plant : UncertainPlant or SampledPlant
            The uncertain plant; a :class:`~qftopt.sampled.SampledPlant`
            gives sampled templates (``dt = T``, values ``H(exp(j omega T))``,
            ``models`` its :class:`~qftopt.zoh.SampledModels`).
        omega : array_like
            Design frequencies in rad/s (sorted, positive; below ``pi/T``
            for a sampled plant).
        sampling : {"grid", "edges", "random", "list"}
            How the parameter box is sampled (see
            :meth:`UncertainPlant.sample`).
        points, samples, seed
            Passed to :meth:`UncertainPlant.sample`.

        Returns
        -------
        TemplateSet

        Notes
        -----
        Phases are continuous along frequency for every plant: from the sum
        of the angles of the plant's poles, zeros, gain and delay when its
        rational model is known (exact for any damping), otherwise by
        unwrapping along a dense grid (400 points per decade, from two
        decades below the first design frequency).  For a sampled plant the
        angles are those of the exact w' image at ``nu = warp(omega, T)``.

        Raises
        ------
        InputError
            A design frequency at or above ``pi/T`` of a sampled plant
            (naming the frequency and ``pi/T``), and as
            :meth:`UncertainPlant.sample`.

        Examples
        --------
        >>> from qftopt.plant import UncertainPlant
        >>> p = UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)},
        ...                                    {"k": 1, "a": 1})
        >>> ts = TemplateSet.from_plant(p, [0.1, 1, 10], points=5)
        >>> ts.values.shape
        (3, 25)
        """
        om = _as_design_omega(omega)
        dt = timebase_of(plant)
        dt = None if isinstance(dt, str) else dt
        if dt is not None:
            _check_below_nyquist(om, dt, "TemplateSet.from_plant")
        ps = plant.sample(sampling, points=points, samples=samples, seed=seed)
        values = plant.frequency_response(om, ps)
        ph = None
        if ps.models is not None:
            ph = _rational_phase_deg(ps.models, om) if dt is None else _sampled_phase_deg(ps.models, om)
        if ph is None:
            ph = _dense_unwrapped_phase(lambda w: plant.frequency_response(w, ps), om)
        ph = unwrap_family_phase(ph, ps.nominal_index)
        return cls(omega=om, values=values, nominal_index=ps.nominal_index, phase_deg=ph,
                   models=ps.models, parameters=ps.values, parameter_names=tuple(ps.names), plant=plant,
                   samples=ps, dt=dt)

    @classmethod
    def from_frd(cls, omega: Any, values: Any, nominal_index: int = 0, *, models: Any = None,
                 dt: float | None = None) -> "TemplateSet":
        """Templates from frequency-response data.

        Parameters
        ----------
        omega : array_like, shape (n_omega,)
            Frequencies in rad/s.
        values : array_like, shape (n_omega, n_plants)
            Complex responses; phases are unwrapped along ``omega`` for each
            plant, so the frequencies must be dense enough for that.
        nominal_index : int
            Column of the nominal plant.
        models : RationalModels or SampledModels, optional
            Rational models of the plants, if known.
        dt : float, optional
            Sample time of sampled data (``values`` at ``z = exp(j omega T)``).

        Examples
        --------
        >>> ts = TemplateSet.from_frd([1.0], [[1j, 2j]], nominal_index=1)
        >>> ts.nominal.tolist()
        [2j]
        """
        return cls(omega=omega, values=values, nominal_index=nominal_index, models=models, dt=dt)

    # ---------------------------------------------------------------- views
    def __repr__(self) -> str:
        w = ", ".join(f"{v:g}" for v in np.asarray(self.omega)[:8]) + (", ..." if len(self.omega) > 8 else "")
        params = f", parameters={list(self.parameter_names)}" if self.parameter_names else ""
        sampled = f", dt={self.dt:g} s" if self.dt is not None else ""
        return (f"TemplateSet({self.n_plants} plants x {self.n_omega} frequencies, omega=[{w}] rad/s{params}, "
                f"nominal={self.nominal_index}, models={'yes' if self.models is not None else 'no'}{sampled})")

    @property
    def n_omega(self) -> int:
        """Number of design frequencies."""
        return self.omega.size

    @property
    def n_plants(self) -> int:
        """Number of plants in the family."""
        return self.values.shape[1]

    @property
    def nominal(self) -> np.ndarray:
        """Nominal plant response ``P_0(j omega)``, shape (n_omega,)."""
        return self.values[:, self.nominal_index]

    @property
    def nominal_phase_deg(self) -> np.ndarray:
        """Continuous nominal phase in degrees, shape (n_omega,)."""
        return self.phase_deg[:, self.nominal_index]

    @property
    def mag_db(self) -> np.ndarray:
        """Magnitudes in dB, shape (n_omega, n_plants)."""
        return 20.0 * np.log10(np.abs(self.values))

    @property
    def relative(self) -> np.ndarray:
        """Template normalized by the nominal, ``P_k / P_0``, shape (n_omega, n_plants)."""
        return self.values / self.nominal[:, None]

    def response(self, omega: Any) -> np.ndarray:
        """Responses of every plant of the family at any frequencies, shape (n_omega, n_plants).

        From, in order of preference: ``response_fn``, the plant and its
        samples, the rational models.  Raises :class:`InputError` when the
        family is known only at its design frequencies (FRD data).

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
        >>> ts = qft.TemplateSet.from_plant(p, [1.0], points=2)
        >>> ts.response([1.0]).shape == ts.values.shape
        True
        """
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        if self.response_fn is not None:
            vals = self._banded_response(om)
        elif self.plant is not None and self.samples is not None:
            vals = self.plant.frequency_response(om, self.samples)
        elif self.models is not None:
            vals = self.models.freqresp(om)
        else:
            hit = np.isclose(om[:, None], self.omega[None, :], rtol=1e-12, atol=0).any(axis=1)
            if np.all(hit):
                return self.values[[self.index_of(w) for w in om]]
            raise InputError("this template set is frequency-response data known only at its design "
                             "frequencies; give a plant, rational models or a response function to evaluate it "
                             "elsewhere")
        if vals.shape != (om.size, self.n_plants):
            raise InputError(f"response has shape {vals.shape}, expected {(om.size, self.n_plants)}")
        return vals

    def _banded_response(self, om: np.ndarray) -> np.ndarray:
        """``response_fn`` inside ``response_band``, the rational models outside it."""
        band = self.response_band
        if band is None or self.models is None:
            return np.asarray(self.response_fn(om), dtype=complex)
        inside = (om >= band[0]) & (om <= band[1])
        vals = np.empty((om.size, self.n_plants), dtype=complex)
        if np.any(inside):
            vals[inside] = np.asarray(self.response_fn(om[inside]), dtype=complex)
        if np.any(~inside):
            vals[~inside] = self.models.freqresp(om[~inside], check_finite=False)
        return vals

    def nominal_response(self, omega: Any) -> tuple[np.ndarray, np.ndarray]:
        """Nominal plant response and continuous phase at any frequencies.

        Uses the nominal's rational model when known (exact phase), else the
        plant (dense unwrapping), else interpolates the template data (only
        within the design band).  The phase is shifted by a multiple of 360
        deg to agree with :attr:`nominal_phase_deg` at the design frequencies.

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("1/(s+1)", {})
        >>> ts = qft.TemplateSet.from_plant(p, [1.0])
        >>> v, ph = ts.nominal_response([1.0, 1000.0])
        >>> np.round(ph, 1).tolist()
        [-45.0, -89.9]
        """
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        k = self.nominal_index
        if self.dt is not None and self.models is not None:
            nm = self.models.subset([k])
            vals = nm.freqresp(om, check_finite=False)[:, 0]
            ph = _sampled_phase_deg(nm, om)[:, 0]
            ref = _sampled_phase_deg(nm, self.omega[:1])[0, 0]
        elif self.models is not None:
            nm = _Models(self.models.num[k:k + 1], self.models.den[k:k + 1], self.models.delay[k:k + 1])
            vals = (np.polyval(nm.num[0], 1j * om) / np.polyval(nm.den[0], 1j * om)
                    * np.exp(-1j * om * nm.delay[0]))
            ph = _rational_phase_deg(nm, om)[:, 0]
            ref = _rational_phase_deg(nm, self.omega[:1])[0, 0]
        elif self.plant is not None:
            if self.dt is not None:
                nominal_eval = lambda w: self.plant.frequency_response(np.asarray(w))[:, 0]  # noqa: E731
            else:
                nominal_eval = lambda w: self.plant.evaluate(1j * np.asarray(w))  # noqa: E731
            grid = np.union1d(om, self.omega)
            vals_g = nominal_eval(grid)
            ph_g = _dense_unwrapped_phase(nominal_eval, grid)
            vals = vals_g[np.searchsorted(grid, om)]
            ph = ph_g[np.searchsorted(grid, om)]
            ref = ph_g[np.searchsorted(grid, self.omega[0])]
        else:
            if om.min() < self.omega[0] * (1 - 1e-9) or om.max() > self.omega[-1] * (1 + 1e-9):
                raise InputError("the nominal response outside the design band needs a plant or a rational model")
            lw = np.log(self.omega)
            mag = np.interp(np.log(om), lw, np.log(np.abs(self.nominal)))
            ph = np.interp(np.log(om), lw, self.nominal_phase_deg)
            return np.exp(mag) * np.exp(1j * np.radians(ph)), ph
        shift = 360.0 * np.round((self.nominal_phase_deg[0] - ref) / 360.0)
        return vals, ph + shift

    def active_indices(self, i: int) -> np.ndarray:
        """Indices of the plants that matter at frequency index ``i``."""
        if self.active is None:
            return np.arange(self.n_plants)
        return np.flatnonzero(self.active[i])

    def index_of(self, omega: float) -> int:
        """Index of the design frequency ``omega`` (relative tolerance 1e-9)."""
        hit = np.flatnonzero(np.isclose(self.omega, float(omega), rtol=1e-9, atol=0.0))
        if hit.size == 0:
            raise InputError(f"omega={omega:g} rad/s is not a design frequency "
                             f"({', '.join(f'{w:g}' for w in self.omega)})")
        return int(hit[0])

    def select(self, omega: Any) -> "TemplateSet":
        """The templates at a subset of the design frequencies.

        Examples
        --------
        >>> ts = TemplateSet.from_frd([1.0, 2.0], [[1j], [2j]])
        >>> ts.select([2.0]).omega.tolist()
        [2.0]
        """
        idx = [self.index_of(w) for w in np.atleast_1d(omega)]
        return replace(self, omega=self.omega[idx], values=self.values[idx], phase_deg=self.phase_deg[idx],
                       active=None if self.active is None else self.active[idx])

    def subset(self, indices: Any) -> "TemplateSet":
        """The templates of a subset of the plants (the nominal must be kept).

        Examples
        --------
        >>> ts = TemplateSet.from_frd([1.0], [[1j, 2j, 3j]])
        >>> ts.subset([0, 2]).n_plants
        2
        """
        idx = np.asarray(indices, dtype=int).ravel()
        hit = np.flatnonzero(idx == self.nominal_index)
        if hit.size == 0:
            raise InputError("subset must keep the nominal plant")
        models = None if self.models is None else self.models.subset(idx)
        samples = None if self.samples is None else self.samples.subset(idx)
        fn = None
        if self.response_fn is not None:
            base = self.response_fn
            fn = lambda w: np.asarray(base(w))[:, idx]  # noqa: E731
        return replace(self, values=self.values[:, idx], phase_deg=self.phase_deg[:, idx], nominal_index=int(hit[0]),
                       models=models, parameters=None if self.parameters is None else self.parameters[idx],
                       active=None if self.active is None else self.active[:, idx], samples=samples,
                       response_fn=fn)

    def with_plants_of(self, other: "TemplateSet", indices: Any) -> "TemplateSet":
        """These templates followed by plants ``indices`` of ``other`` (same design frequencies,
        or ``other`` evaluable there). The added phases are placed within 180 degrees of
        this set's nominal; rational models are kept when both sets have them.

        Examples
        --------
        >>> a = TemplateSet.from_frd([1.0], [[1j, 2j]])
        >>> b = TemplateSet.from_frd([1.0], [[3j, 4j, 5j]])
        >>> a.with_plants_of(b, [2]).values.tolist()
        [[1j, 2j, 5j]]
        """
        from .plant import RationalModels
        from .zoh import SampledModels

        if not isinstance(other, TemplateSet):
            raise InputError(f"with_plants_of needs a TemplateSet, got {type(other).__name__}")
        check_timebase(other, self.dt, "the added templates", "these templates")
        idx = np.asarray(indices, dtype=int).ravel()
        same = other.omega.shape == self.omega.shape and np.allclose(other.omega, self.omega, rtol=1e-12, atol=0)
        vals = other.values[:, idx] if same else other.response(self.omega)[:, idx]
        ph = other.phase_deg[:, idx] if same else np.degrees(np.angle(vals))
        ref = self.phase_deg[:, [self.nominal_index]]
        ph = ph + 360.0 * np.round((ref - ph) / 360.0)
        models = None
        if self.models is not None and other.models is not None:
            b = other.models.subset(idx)
            dn = max(self.models.num.shape[1], b.num.shape[1])
            dd = max(self.models.den.shape[1], b.den.shape[1])

            def pad(m: np.ndarray, w: int) -> np.ndarray:
                return np.pad(m, ((0, 0), (w - m.shape[1], 0)))

            if isinstance(self.models, SampledModels) and isinstance(b, SampledModels):
                w = max(dn, dd)
                models = SampledModels(np.vstack([pad(self.models.num, w), pad(b.num, w)]),
                                       np.vstack([pad(self.models.den, w), pad(b.den, w)]), self.dt)
            elif isinstance(self.models, RationalModels) and isinstance(b, RationalModels):
                models = RationalModels(np.vstack([pad(self.models.num, dn), pad(b.num, dn)]),
                                        np.vstack([pad(self.models.den, dd), pad(b.den, dd)]),
                                        np.concatenate([self.models.delay, b.delay]))
        fn = None
        if self.response_fn is not None or other.response_fn is not None:
            fn = lambda w: np.hstack([self.response(w), other.response(w)[:, idx]])  # noqa: E731
        return TemplateSet(omega=self.omega, values=np.hstack([self.values, vals]), nominal_index=self.nominal_index,
                           phase_deg=np.hstack([self.phase_deg, ph]), models=models, response_fn=fn, dt=self.dt)

    # ---------------------------------------------------------------- reduction
    def reduced(self, *, factor: float = 1.0) -> "TemplateSet":
        """The same templates, marked with the points that can matter for bounds.

        Every QFT spec is the modulus of a holomorphic function of the template
        point with its only pole at the critical point, and the worst plant
        for a nominal loop ``L0`` is the point of ``1/q`` nearest to ``-L0``,
        the point of ``q`` nearest to ``-1/L0``, or (for the smallest ``|T|``)
        the point of ``1/q`` farthest from ``-L0`` (``q = P/P_0``; see
        :mod:`qftopt.geometry`).  This keeps, at each frequency, the points
        whose Voronoi cell (in the ``1/q`` or the ``q`` plane) leaves the
        region the template samples, the convex-hull vertices and the nominal.

        The reduction is exact (it gives the same bounds as the whole
        template) for every nominal loop that keeps the critical point
        outside the template region; a loop that puts it inside makes some
        plant of the family reach ``L = -1`` and is forbidden by any robust
        stability spec of a densely sampled family anyway.

        The values are unchanged; :attr:`active` marks the kept points.

        Parameters
        ----------
        factor : float
            Scale of the region's alpha radius (smaller is more conservative).

        Returns
        -------
        TemplateSet

        Examples
        --------
        >>> import numpy as np
        >>> k, a = np.meshgrid(np.linspace(1, 10, 8), np.linspace(1, 10, 8))
        >>> w = np.array([1.0])
        >>> vals = (k * a).ravel() / (1j * w[:, None] * (1j * w[:, None] + a.ravel()))
        >>> ts = TemplateSet.from_frd(w, vals).reduced()
        >>> int(ts.active.sum()) < ts.n_plants
        True
        """
        from .geometry import cells_leaving_region, hull_indices

        act = np.zeros(self.values.shape, dtype=bool)
        q = self.relative
        for i in range(self.n_omega):
            keep = cells_leaving_region(q[i], factor=factor) | cells_leaving_region(1.0 / q[i], factor=factor)
            keep[hull_indices(q[i])] = True
            keep[hull_indices(1.0 / q[i])] = True
            act[i] = keep
        return replace(self, active=act)

    # ---------------------------------------------------------------- misc
    def to_dict(self) -> dict:
        """JSON-ready summary (frequencies, magnitudes in dB, phases in degrees; ``dt`` when sampled)."""
        out = {
            "omega": self.omega.tolist(),
            "nominal_index": self.nominal_index,
            "mag_db": self.mag_db.tolist(),
            "phase_deg": self.phase_deg.tolist(),
        }
        if self.dt is not None:
            out["dt"] = self.dt
        return out

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """Templates on the Nichols chart (see :func:`qftopt.plotting.plot_templates`)."""
        from .plotting import plot_templates

        return plot_templates(self, ax=ax, **kwargs)
