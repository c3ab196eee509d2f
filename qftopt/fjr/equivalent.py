"""LTI equivalents (LTIE) of the flexible-joint robot as seen by the slow controller.

The plant the QFT controller ``G`` sees is the robot closed by the fast PD and
the integral-manifold corrective term (:mod:`qftopt.fjr.model`), from the
slow input ``u0`` to the link angle ``q1``.  For an acceptable output
``y = q1`` (a step response ``Y_a = T_a/s``) the input that produces it
follows from the robot's inverse dynamics and the composite law, exactly, in
the Laplace domain (zero state at ``t = 0-``; true parameters ``I, J, k, mgL``,
controller's nominal ones with hats, ``S^ = A^ + B^``, ``g^ = m^ g L^ / I^``,
``pd(s) = kp + kd s``)::

    z  = -(I y'' + mgL sin y)                     (link equation)
    u  = J q2'' - z,   q2 = y - z/k               (motor equation)
    u  = pd (z - h0) + u0 + eps^ u1,  h0 = -(g^ sin y + B^ u0)/S^,  u1 = -h0''/B^

    U0(s) = [M_Y(s) Y(s) + M_S(s) S(s)] / D(s),   S = L[sin y],

    M_Y = J s^2 + (1 + pd + J s^2/k) I s^2
    M_S = (1 + pd + J s^2/k) mgL - g^ (pd + eps^ s^2 / B^) / S^
    D   = (S^ + B^ pd + eps^ s^2) / S^ .

The derivatives of ``y`` (up to ``y''''``, which has an impulse at ``t = 0``)
enter only through the polynomial multipliers, so no impulse is lost; the one
non-rational term, ``S(j w) = L[sin y](j w)``, is computed by quadrature with
its final value ``sin(1)/(j w)`` split off (:func:`qftopt.ltie.laplace_transform`).
The LTIE is ``P(j w) = Y(j w) / U0(j w)``.  With nominal parameters the
multipliers reduce to ``U0 = 2 s^2 Y + 9.8 S``, i.e. ``u0 = 2 y'' + 9.8 sin y``:
the rigid robot, as the paper intends.

**Sensing.** The PD term above is written for a joint-torque sensor (the law
sees the true ``z``).  With link and motor encoders (``sensing="encoders"``)
the law forms ``z_hat = k^ (q1 - q2) = rho z``, ``rho = k^/k`` (the true
``k`` varies with ``eps`` in the box, the controller uses the nominal ``k^``),
so the PD term is ``pd (rho z - h0)``.  Carrying ``rho`` through the same
elimination changes one factor, in ``M_Y`` and ``M_S`` only::

    fac = 1 + rho pd + J s^2/k          (torque sensing: rho = 1)

``D`` (the law's own dynamics in ``u0``) is unchanged, and so are the
nominal-parameter plants (``rho = 1`` when ``k = k^``).

The derivatives of ``u0`` in ``u1`` are the true ones (ideal differentiation,
``acceleration="true"`` in :func:`qftopt.fjr.simulate`): an LTIE must not
depend on the controller, and with a model-based acceleration estimate the
corrective term injects ``eps^ D_G (q'' - q''^)`` (``D_G`` the controller's
feedthrough) into the torque — see ``docs/fjr.md``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qftopt._results import compact_repr
from ..exceptions import InputError
from ..plant import RationalModels
from ..templates import TemplateSet, unwrap_family_phase
from .model import FJRParameters, Sensing, _check_sensing, sensing_gain
from .paper import A_RANGE, acceptable_output_tf

__all__ = ["composite_multipliers", "LTIEFamily", "ltie_templates", "paper_family"]


def composite_multipliers(params: FJRParameters, nominal: FJRParameters = FJRParameters(), *,
                          kp: float = 1.0, kd: float = 1.0, sensing: Sensing = "torque"):
    """Polynomials ``(M_Y, M_S, D)`` of ``U0 = (M_Y Y + M_S L[sin y]) / D`` (see module docstring).

    Parameters
    ----------
    params : FJRParameters
        True robot.
    nominal : FJRParameters
        Parameters the composite law is built with.
    kp, kd : float
        Fast PD gains.
    sensing : {"torque", "encoders"}
        Spring torque seen by the law: the true ``z``, or ``z_hat = rho z``
        with ``rho = k_nominal / k`` (encoders); only the factor
        ``fac = 1 + rho pd + J s^2 / k`` of ``M_Y`` and ``M_S`` depends on it.

    Returns
    -------
    tuple of numpy.polynomial.Polynomial

    Examples
    --------
    >>> MY, MS, D = composite_multipliers(FJRParameters())   # nominal: U0 = 2 s^2 Y + 9.8 S
    >>> np.round(MY.coef, 9).tolist(), np.round(D.coef, 9).tolist()
    ([0.0, 0.0, 3.0, 1.0, 0.01], [1.5, 0.5, 0.005])
    >>> soft = FJRParameters().perturbed(eps=0.1)            # rho = 1.1 with encoders
    >>> MYe, _, _ = composite_multipliers(soft, sensing="encoders")
    >>> MYt, _, _ = composite_multipliers(soft)
    >>> np.round((MYe - MYt).coef, 9).tolist()                # 0.1 pd I s^2 = 0.1 (1 + s) s^2
    [0.0, 0.0, 0.1, 0.1]
    """
    _check_sensing(sensing)
    P = np.polynomial.Polynomial
    s = P([0.0, 1.0])
    one = P([1.0])
    p, n = params, nominal
    Sh = n.A + n.B
    gh = n.mgl / n.I
    pd = kp * one + kd * s
    if sensing == "torque":
        fac = one + pd + p.J * s ** 2 / p.k
    else:
        fac = one + sensing_gain(p, n, sensing) * pd + p.J * s ** 2 / p.k
    MY = p.J * s ** 2 + fac * p.I * s ** 2
    MS = fac * p.mgl - gh * (pd + n.eps * s ** 2 / n.B) / Sh
    D = (Sh * one + n.B * pd + n.eps * s ** 2) / Sh
    return MY, MS, D


def _multiplier_values(params: tuple[FJRParameters, ...], nominal: FJRParameters, s: np.ndarray,
                       kp: float, kd: float,
                       sensing: str = "torque") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M_Y, M_S, D at complex ``s`` for every parameter set, shape (n_params, n_s) (vectorized)."""
    I = np.array([p.I for p in params])[:, None]
    J = np.array([p.J for p in params])[:, None]
    k = np.array([p.k for p in params])[:, None]
    mgl = np.array([p.mgl for p in params])[:, None]
    n = nominal
    Sh = n.A + n.B
    gh = n.mgl / n.I
    s = s[None, :]
    pd = kp + kd * s
    if sensing == "torque":
        fac = 1.0 + pd + J * s ** 2 / k
    else:                                   # z_hat = rho z, rho = k_hat / k
        rho = np.array([sensing_gain(p, n, sensing) for p in params])[:, None]
        fac = 1.0 + rho * pd + J * s ** 2 / k
    MY = J * s ** 2 + fac * I * s ** 2
    MS = fac * mgl - gh * (pd + n.eps * s ** 2 / n.B) / Sh
    D = (Sh + n.B * pd + n.eps * s ** 2) / Sh
    return MY, MS, np.broadcast_to(D, MY.shape)


#: ``L[sin y_a](j omega)`` by output ``a`` and frequency, shared by every family: the transform
#: depends on the acceptable output only, and the design, verification and report families
#: share their outputs (a 9-point log grid of ``a`` is every other point of a 17-point one)
_SIN_TRANSFORMS: dict = {}

#: ``(Y_a, t_final)`` by output ``a``, built once per process: the :class:`AcceptableOutput` keeps
#: its matrix exponentials (:meth:`AcceptableOutput.derivatives`), and the quadrature horizon
#: ``decay_time(1e-16)`` scans 20000 points; both are functions of ``a`` alone, and rebuilding them
#: for every new frequency cost a verification of the paper's G two thirds of its time.
_OUTPUTS: dict = {}
_OUTPUTS_LOCK = threading.Lock()


def _acceptable_output(a: float) -> tuple[Any, float]:
    """``(AcceptableOutput of Y_a, its quadrature horizon)``, cached per process (:data:`_OUTPUTS`).

    Examples
    --------
    >>> out, t_final = _acceptable_output(10.0)
    >>> _acceptable_output(10.0)[0] is out, bool(1.0 < t_final < 5.0)
    (True, True)
    """
    from ..ltie import AcceptableOutput

    key = float(a)
    hit = _OUTPUTS.get(key)
    if hit is None:
        with _OUTPUTS_LOCK:
            hit = _OUTPUTS.get(key)
            if hit is None:
                out = AcceptableOutput.step(acceptable_output_tf(key))
                hit = _OUTPUTS[key] = (out, out.decay_time(1e-16))
    return hit


@dataclass(frozen=True, eq=False)
class LTIEFamily:
    """The LTIE plants of the robot for a set of acceptable outputs and parameter sets.

    Plants are ordered output-major: plant ``i * n_params + j`` is output
    ``a_values[i]`` with parameters ``params[j]``.

    Attributes
    ----------
    a_values : ndarray
        Zeros ``a`` of the acceptable outputs ``Y_a``.
    params : tuple of FJRParameters
        True robot parameters.
    nominal : FJRParameters
        Parameters the composite law is built with.
    kp, kd : float
        Fast PD gains.
    sensing : {"torque", "encoders"}
        How the law gets the spring torque: a torque sensor (the true ``z``)
        or link and motor encoders (``z_hat = k_nominal (q1 - q2)``); see
        the module docstring.

    Examples
    --------
    >>> soft = FJRParameters().perturbed(eps=0.1)
    >>> w = np.array([8.0])
    >>> Pt = LTIEFamily(np.array([10.0]), (soft,)).response(w)
    >>> Pe = LTIEFamily(np.array([10.0]), (soft,), sensing="encoders").response(w)
    >>> bool(abs(Pe[0, 0] / Pt[0, 0] - 1) > 1e-3)
    True
    """

    a_values: np.ndarray
    params: tuple
    nominal: FJRParameters = FJRParameters()
    kp: float = 1.0
    kd: float = 1.0
    sensing: str = "torque"
    _cache: dict = field(default_factory=lambda: _SIN_TRANSFORMS, repr=False)

    def __post_init__(self) -> None:
        _check_sensing(self.sensing)

    def __reduce__(self) -> tuple:
        # to another process: the transforms known here travel along and join that process's shared
        # cache (:data:`_SIN_TRANSFORMS`), where the family then keeps adding to them (so the
        # structures a worker runs one after the other share them); a transform depends on its
        # output and frequency only (:func:`qftopt.ltie.laplace_transform` does not depend on the
        # batch), so where it was computed changes nothing
        known = {float(a): dict(self._cache.get(float(a), {})) for a in self.a_values}
        return (_shared_family, (self.a_values, self.params, self.nominal, self.kp, self.kd, self.sensing, known))

    @property
    def n_plants(self) -> int:
        """Number of plants (outputs x parameter sets)."""
        return len(self.a_values) * len(self.params)

    def labels(self) -> list[dict]:
        """``{"a": ..., **parameters}`` of every plant, in order."""
        return [{"a": float(a), **p.to_dict()} for a in self.a_values for p in self.params]

    def _sin_transform(self, a: float, omega: np.ndarray) -> np.ndarray:
        """``L[sin y_a](j omega)``, cached per output and per frequency (only new
        frequencies are integrated: verification grids differ from call to call
        by a few refinement points)."""
        from ..ltie import laplace_transform

        known = self._cache.setdefault(float(a), {})
        missing = np.array(sorted({float(w) for w in omega} - known.keys()))
        if missing.size:
            out, t_final = _acceptable_output(a)
            S = laplace_transform(lambda t: np.sin(out.derivatives(t, 0)[0]), missing, t_final=t_final,
                                  final_value=float(np.sin(out.final_value)))
            known.update(zip(missing.tolist(), S))
        return np.array([known[float(w)] for w in omega])

    def response(self, omega: Any) -> np.ndarray:
        """LTIE responses ``P(j omega)`` of every plant, shape (n_omega, n_plants).

        Examples
        --------
        >>> fam = LTIEFamily(np.array([10.0]), (FJRParameters(),))
        >>> P = fam.response(np.array([100.0]))
        >>> bool(abs(P[0, 0] * (-2 * 100.0 ** 2) - 1) < 0.01)   # ~ 1/(2 s^2) well above 2.2 rad/s
        True
        """
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        if np.any(om <= 0):
            raise InputError("LTIE responses need positive frequencies")
        s = 1j * om
        MY, MS, D = _multiplier_values(tuple(self.params), self.nominal, s, self.kp, self.kd, self.sensing)
        cols = []
        for a in self.a_values:
            Y = _acceptable_output(a)[0].laplace(s)
            S = self._sin_transform(a, om)
            cols.append((Y[None, :] * D / (MY * Y[None, :] + MS * S[None, :])).T)  # (n_omega, n_params)
        return np.concatenate(cols, axis=1)


def _shared_family(a_values: np.ndarray, params: tuple, nominal: FJRParameters, kp: float, kd: float,
                   sensing: str, known: dict) -> "LTIEFamily":
    """Unpickle an :class:`LTIEFamily`: its transforms join this process's shared cache."""
    for a, values in known.items():
        cache = _SIN_TRANSFORMS.setdefault(float(a), {})
        for w, v in values.items():
            cache.setdefault(w, v)
    return LTIEFamily(a_values, params, nominal, kp, kd, sensing)


def paper_family(*, a_points: int = 9, rel: float = 0.1, extra_samples: int = 0, seed: int = 0,
                 nominal: FJRParameters = FJRParameters(),
                 sensing: Sensing = "torque") -> tuple[LTIEFamily, int]:
    """The paper's LTIE family: ``a`` log-spaced over [10, 200], the ±``rel`` box in I, J, m, L, eps.

    Parameter sets: the nominal, the 32 corners of the box and
    ``extra_samples`` seeded uniform samples.  The nominal plant is the
    nominal robot with the geometric-mean output ``a = sqrt(10 * 200)``
    (``a_points`` odd puts it on the grid).

    Parameters
    ----------
    a_points : int
        Number of acceptable outputs ``a`` (log-spaced over [10, 200]).
    rel : float
        Relative half-width of the parameter box.
    extra_samples, seed : int
        Seeded uniform samples added to the nominal and the corners.
    nominal : FJRParameters
        Centre of the box and the parameters of the composite law.
    sensing : {"torque", "encoders"}
        Spring-torque sensing of the law (:class:`LTIEFamily`): ``"torque"``
        (default, the paper's assumption) or ``"encoders"``
        (``z_hat = k_nominal (q1 - q2)``, in error by ``k_nominal/k`` on the
        box's ``eps`` edges).

    Returns
    -------
    family : LTIEFamily
    nominal_index : int

    Raises
    ------
    InputError
        ``a_points < 1`` or a bad ``sensing``.

    Examples
    --------
    >>> fam, k = paper_family(a_points=3)
    >>> fam.n_plants, k
    (99, 33)
    >>> paper_family(a_points=3, sensing="encoders")[0].sensing
    'encoders'
    """
    _check_sensing(sensing)
    if a_points < 1:
        raise InputError("a_points must be >= 1")
    a = np.geomspace(A_RANGE[0], A_RANGE[1], a_points) if a_points > 1 else np.array([np.sqrt(2000.0)])
    mid = int(np.argmin(np.abs(np.log(a) - 0.5 * np.log(A_RANGE[0] * A_RANGE[1]))))
    params = [nominal] + list(nominal.box_corners(rel))
    if extra_samples:
        params += list(nominal.monte_carlo(extra_samples, rel=rel, seed=seed, include_corners=False))
    fam = LTIEFamily(a, tuple(params), nominal, sensing=sensing)
    return fam, mid * len(params)


@dataclass(frozen=True)
class FitReport:
    """Quality of the rational fits of the LTIE plants (relative errors on the fit grid)."""

    __repr__ = compact_repr

    zeros: int
    poles: int
    max_rel_error: float
    median_rel_error: float
    worst_plant: int
    omega_range: tuple

    def to_dict(self) -> dict:
        return {"zeros": self.zeros, "poles": self.poles, "max_rel_error": self.max_rel_error,
                "median_rel_error": self.median_rel_error, "worst_plant": self.worst_plant,
                "omega_range": list(self.omega_range)}


#: A fitted right-half-plane pole with a fitted zero closer than this (relative to
#: ``max(1, |p|)``) is a redundant pole-zero pair of an over-parameterized fit.
_CANCEL_TOL = 1e-2


def _cancelling_rhp_pair(num: np.ndarray, den: np.ndarray, tol: float = _CANCEL_TOL) -> bool:
    """Whether a closed-right-half-plane pole of ``num/den`` is (nearly) cancelled by a zero."""
    poles = np.roots(np.trim_zeros(np.asarray(den, float), "f"))
    zeros = np.roots(np.trim_zeros(np.asarray(num, float), "f"))
    if zeros.size == 0:
        return False
    return any(np.min(np.abs(zeros - p)) <= tol * max(1.0, abs(p)) for p in poles[poles.real >= 0])


def _without_cancelling_rhp_pairs(grid: np.ndarray, values: np.ndarray, fit: Any) -> Any:
    """Refit one order lower (zeros and poles) while the fit has a near-cancelling RHP pole-zero pair.

    When the exact LTIE's fast pole and zero nearly cancel (e.g. encoder
    sensing with a stiffness close to the nominal), the 2/4 fit is
    over-parameterized and the Sanathanan-Koerner iteration may park the
    redundant pair in the right half plane (measured: pole +2.3063, zero
    +2.3059); the pair leaves the response unchanged but puts a spurious
    closed-loop pole at the zero.  The lower-order refit is kept when its
    error is at most twice the original's (the pair carried no information).
    Fits without such a pair are returned unchanged (genuine RHP poles of the
    family lie > 1.3 |p| from every zero).
    """
    from ..ltie import fit_rational

    while _cancelling_rhp_pair(fit.num, fit.den):
        nz = len(np.trim_zeros(np.asarray(fit.num, float), "f")) - 1
        npo = len(np.trim_zeros(np.asarray(fit.den, float), "f")) - 1
        if nz < 1 or npo < 1:
            break
        lower = fit_rational(grid, values, zeros=nz - 1, poles=npo - 1, stable=False)
        if not lower.max_rel_error <= 2.0 * fit.max_rel_error:
            break
        fit = lower
    return fit


def ltie_templates(omega: Any, *, a_points: int = 9, rel: float = 0.1, extra_samples: int = 0, seed: int = 0,
                   fit: bool = True, fit_zeros: int = 2, fit_poles: int = 4,
                   dense: np.ndarray | None = None, sensing: Sensing = "torque") -> TemplateSet:
    """LTIE templates of the robot at ``omega``, with Golubev-style rational fits as models.

    Parameters
    ----------
    omega : array_like
        Design frequencies (rad/s).
    a_points, rel, extra_samples, seed
        The family (see :func:`paper_family`).
    fit : bool
        Fit a rational model to every plant (needed for stability checks).
    fit_zeros, fit_poles : int
        Order of the fits.  The linearized loop seen by ``u0`` has exactly
        2 zeros and 4 poles (the composite multipliers), so that is the
        natural order.  A fit whose right-half-plane pole is cancelled by a
        zero (to 1e-2 relative: a redundant pair of an over-parameterized
        fit, seen with encoder sensing) is replaced by the fit one order
        lower in both (its rows are then zero-padded on the left).
    dense : ndarray, optional
        Grid for phase unwrapping and fitting (default: 400 points from
        0.01 to 1e4 rad/s).
    sensing : {"torque", "encoders"}
        Spring-torque sensing of the composite law (:func:`paper_family`):
        a torque sensor (default) or link and motor encoders.

    Returns
    -------
    TemplateSet
        ``response_fn`` evaluates the exact LTIE at any frequency up to the top of
        the fit grid (``response_band``: above it the quadrature is costly and the
        responses come from the fits, which are asymptotically ``~1/(2 s^2)``); ``models``
        holds the fits; ``fit_report`` (attribute set on the object's
        ``parameters`` names) is available via :func:`fit_quality`.

    Raises
    ------
    InputError
        A bad ``sensing`` (or family arguments).

    Examples
    --------
    >>> ts = ltie_templates([8.0], a_points=1, sensing="encoders", fit=False)
    >>> ts.values.shape
    (1, 33)
    """
    from ..ltie import fit_rational

    om = np.atleast_1d(np.asarray(omega, dtype=float))
    fam, nom = paper_family(a_points=a_points, rel=rel, extra_samples=extra_samples, seed=seed,
                            sensing=sensing)
    grid = np.geomspace(1e-2, 1e4, 400) if dense is None else np.asarray(dense, dtype=float)
    grid = np.union1d(grid, om)
    vals_dense = fam.response(grid)
    idx = np.searchsorted(grid, om)
    # the nominal's phase is continuous along the dense grid; every other plant is placed within
    # 180 deg of it (templates are small: the phase of an LTIE near the undamped resonance is
    # ambiguous by 360 deg from plant to plant, and only its value modulo 360 matters for bounds)
    nom_ph = np.degrees(np.unwrap(np.angle(vals_dense[:, nom])))[idx]
    rel = np.degrees(np.angle(vals_dense[idx] / vals_dense[idx, nom][:, None]))
    phase = unwrap_family_phase(nom_ph[:, None] + rel, nom)
    models = None
    if fit:
        nums, dens = [], []
        for k in range(fam.n_plants):
            # right-half-plane poles are kept: with parameter mismatch the composite law leaves the
            # slow resonance slightly unstable (the linearized loop confirms it), and reflecting them
            # would ruin the fit's phase at the resonance
            f = fit_rational(grid, vals_dense[:, k], zeros=fit_zeros, poles=fit_poles, stable=False)
            f = _without_cancelling_rhp_pairs(grid, vals_dense[:, k], f)
            nums.append(np.asarray(f.num, float))
            dens.append(np.asarray(f.den, float))
        dn = max(len(x) for x in nums)
        dd = max(len(x) for x in dens)
        num = np.array([np.pad(x, (dn - len(x), 0)) for x in nums])
        den = np.array([np.pad(x, (dd - len(x), 0)) for x in dens])
        models = RationalModels(num, den, np.zeros(fam.n_plants))
    labels = fam.labels()
    names = tuple(labels[0].keys())
    pars = np.array([[lab[n] for n in names] for lab in labels])
    return TemplateSet(omega=om, values=vals_dense[idx], nominal_index=nom, phase_deg=phase, models=models,
                       parameters=pars, parameter_names=names, response_fn=fam.response,
                       response_band=(0.0, float(grid[-1])) if models is not None else None)


def fit_quality(templates: TemplateSet, omega: np.ndarray | None = None) -> FitReport:
    """Relative error of the rational models against the exact LTIE responses.

    Examples
    --------
    >>> ts = ltie_templates([1.0, 10.0], a_points=1)          # doctest: +SKIP
    >>> fit_quality(ts).max_rel_error < 0.05                 # doctest: +SKIP
    True
    """
    if templates.models is None or templates.response_fn is None:
        raise InputError("fit quality needs rational models and the exact response function")
    grid = np.geomspace(1e-2, 1e4, 400) if omega is None else np.asarray(omega, dtype=float)
    exact = templates.response_fn(grid)
    approx = templates.models.freqresp(grid)
    err = np.abs(approx / exact - 1.0)
    per_plant = err.max(axis=0)
    z = int(np.sum(np.any(templates.models.num != 0, axis=0))) - 1
    p = int(np.sum(np.any(templates.models.den != 0, axis=0))) - 1
    return FitReport(z, p, float(per_plant.max()), float(np.median(per_plant)), int(per_plant.argmax()),
                     (float(grid[0]), float(grid[-1])))
