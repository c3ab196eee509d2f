"""The flexible-joint robot under a sampled slow controller (issue 19, point 5).

The slow QFT controller ``G_d(z)`` and the prefilter ``F_d(z)`` run at a sample time ``T``;
the robot stays nonlinear and continuous, and the composite law's fast PD and
integral-manifold corrective term stay continuous (:func:`qftopt.fjr.simulate` with a
discrete controller, :func:`qftopt.fjr.simulate.simulate_sampled`).

* **Sampled LTIE templates** (:func:`sampled_ltie_templates`). The LTIE plants are known by
  their frequency responses and their rational (Golubev-style) fits; a frequency response
  has no zero-order-hold equivalent of its own, so the *fits* are sampled: every fit's exact
  ZOH equivalent (:func:`qftopt.zoh.zoh_equivalent`) evaluated at ``z = exp(j omega T)``.
  What that costs is measured against the exact ZOH equivalent of the LTIE response, the
  aliasing sum :func:`aliased_zoh_response` (:func:`sampled_fit_error`).
* **The paper's problem at a rate** (:func:`sampled_paper_problem`): the design frequencies
  and the tracking band below ``pi/T``; robust stability on the whole ``(0, pi/T]``.

See ``docs/fjr.md``, section "Under a sampled controller".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from qftopt._results import compact_repr
from ..exceptions import InputError
from ..specs import RobustStability, Spec, Tracking
from ..templates import TemplateSet, unwrap_family_phase
from ..zoh import check_sample_time, zoh_equivalent
from .paper import DESIGN_FREQUENCIES, tolerance_lower, tolerance_upper

__all__ = ["sampled_design_frequencies", "sampled_paper_specs", "sampled_ltie_templates",
           "sampled_paper_problem", "aliased_zoh_response", "SampledFitReport", "sampled_fit_error"]

#: The sampled templates' dense phase-unwrapping grid stops this fraction below pi/T.
_TOP = 0.999


def sampled_design_frequencies(T: float, omega: Any = None) -> np.ndarray:
    """The design frequencies (default: the paper's) strictly below the Nyquist frequency ``pi/T``.

    Parameters
    ----------
    T : float
        Sample time (s).
    omega : array_like, optional
        Frequencies (rad/s); default :data:`qftopt.fjr.paper.DESIGN_FREQUENCIES`.

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    InputError
        ``T`` not finite and > 0, or no frequency below ``pi/T``.

    Examples
    --------
    >>> sampled_design_frequencies(1 / 200).tolist()          # pi/T = 628 rad/s at 200 Hz
    [0.1, 1.0, 5.0, 8.0, 20.0, 50.0, 100.0, 200.0, 500.0]
    """
    T = check_sample_time(T)
    om = DESIGN_FREQUENCIES if omega is None else np.atleast_1d(np.asarray(omega, dtype=float))
    keep = om[om < np.pi / T]
    if keep.size == 0:
        raise InputError(f"no design frequency below pi/T = {np.pi / T:.6g} rad/s (T = {T:g} s)")
    return keep


def sampled_paper_specs(T: float) -> list[Spec]:
    """The paper's specs for a loop sampled at ``T``: ``|T| <= 1.2`` and the tracking band below ``pi/T``.

    Robust stability holds at every frequency of ``(0, pi/T]``; tracking is imposed at the
    design frequencies below ``pi/T`` (:func:`sampled_design_frequencies`), which is the
    paper's band ``[0.1, 1000]`` rad/s cut at the Nyquist frequency.

    Examples
    --------
    >>> [s.kind for s in sampled_paper_specs(1e-3)]
    ['robust_stability', 'tracking']
    >>> float(sampled_paper_specs(1 / 200)[1].omega[-1])
    500.0
    """
    return [RobustStability(1.2), Tracking(tolerance_lower(), tolerance_upper(),
                                           omega=sampled_design_frequencies(T))]


def sampled_ltie_templates(omega: Any, T: float, *, continuous: TemplateSet | None = None,
                           dense: np.ndarray | None = None, **ltie_kwargs: Any) -> TemplateSet:
    """LTIE templates of the robot under a slow controller sampled at ``T``.

    Every plant's rational fit (the ``models`` of :func:`qftopt.fjr.ltie_templates`) is
    replaced by its exact zero-order-hold equivalent (:func:`qftopt.zoh.zoh_equivalent`), and
    the template values are those equivalents at ``z = exp(j omega T)``. The fits, not the
    raw LTIE responses, are sampled (a response known only on the imaginary axis has no ZOH
    equivalent short of the aliasing sum, :func:`aliased_zoh_response`; the difference is
    measured by :func:`sampled_fit_error`). Phases: the nominal's is unwrapped along a dense
    grid of ``(0, pi/T)``, every other plant is placed within 180 degrees of it (the
    convention of the continuous LTIE templates).

    The sampled plant is what the slow controller sees when the composite law differentiates
    the held ``u0`` exactly (``derivatives="impulsive"`` in
    :func:`qftopt.fjr.simulate.simulate_sampled`; for a linear robot the two are identical).

    Parameters
    ----------
    omega : array_like
        Design frequencies (rad/s), all below ``pi/T``.
    T : float
        Sample time (s).
    continuous : TemplateSet, optional
        Continuous LTIE templates with fits to sample (default: computed by
        :func:`qftopt.fjr.ltie_templates` with ``ltie_kwargs``).
    dense : ndarray, optional
        Phase-unwrapping grid (default: 400 points from 0.01 rad/s to ``0.999 pi/T``).
    **ltie_kwargs
        Passed to :func:`qftopt.fjr.ltie_templates` (``a_points``, ``extra_samples``,
        ``seed``, ``sensing`` ...).

    Returns
    -------
    TemplateSet
        ``dt = T``, ``models`` the :class:`~qftopt.zoh.SampledModels`, parameters and nominal
        index of the continuous set.

    Raises
    ------
    InputError
        A frequency at or above ``pi/T`` (naming it), bad ``T``, templates without fits.

    Examples
    --------
    >>> ts = sampled_ltie_templates([1.0, 100.0], 1e-3, a_points=1)   # doctest: +SKIP
    >>> ts.dt, ts.n_plants                                           # doctest: +SKIP
    (0.001, 33)
    """
    T = check_sample_time(T)
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    nyq = np.pi / T
    if np.any(om >= nyq):
        raise InputError(f"design frequency {float(om[om >= nyq][0]):g} rad/s is at or above pi/T = {nyq:.6g} "
                         f"rad/s (T = {T:g} s): sampled templates are taken on (0, pi/T)")
    if continuous is None:
        from .equivalent import ltie_templates

        continuous = ltie_templates(om, **ltie_kwargs)
    elif ltie_kwargs:
        raise InputError("give either continuous templates or ltie_templates arguments, not both")
    if continuous.models is None or continuous.dt is not None:
        raise InputError("sampled_ltie_templates needs continuous LTIE templates with rational fits (fit=True)")
    models = zoh_equivalent(continuous.models, T)
    grid = np.geomspace(1e-2, _TOP * nyq, 400) if dense is None else np.asarray(dense, dtype=float)
    grid = np.union1d(grid[(grid > 0) & (grid < nyq)], om)
    vals_dense = models.freqresp(grid)
    idx = np.searchsorted(grid, om)
    nom = continuous.nominal_index
    nom_ph = np.degrees(np.unwrap(np.angle(vals_dense[:, nom])))[idx]
    rel = np.degrees(np.angle(vals_dense[idx] / vals_dense[idx, nom][:, None]))
    phase = unwrap_family_phase(nom_ph[:, None] + rel, nom)
    return TemplateSet(omega=om, values=vals_dense[idx], nominal_index=nom, phase_deg=phase, models=models,
                       parameters=continuous.parameters, parameter_names=continuous.parameter_names, dt=T)


def sampled_paper_problem(T: float, **ltie_kwargs: Any) -> tuple[TemplateSet, list[Spec]]:
    """The paper's QFT problem for a slow controller sampled at ``T``: sampled LTIE templates and specs.

    The design frequencies are the paper's below ``pi/T`` (:func:`sampled_design_frequencies`).

    Examples
    --------
    >>> ts, specs = sampled_paper_problem(1e-3)                       # doctest: +SKIP
    >>> ts.dt, ts.omega.size                                          # doctest: +SKIP
    (0.001, 10)
    """
    om = sampled_design_frequencies(T)
    return sampled_ltie_templates(om, T, **ltie_kwargs), sampled_paper_specs(T)


def aliased_zoh_response(response: Callable[[np.ndarray], np.ndarray], omega: Any, T: float, *,
                         aliases: int = 200) -> np.ndarray:
    """The exact ZOH equivalent of a family known by its frequency response, by the aliasing sum.

    ``H(exp(j w T)) = (1 - exp(-j w T)) / T * sum_n P(j w_n) / (j w_n)``, ``w_n = w + 2 pi n / T``,
    summed symmetrically over ``|n| <= aliases`` (``P(-j w) = conj P(j w)``). This is the
    z-transform of the sampled step response (Poisson's formula), valid for a strictly proper
    ``P`` (step response continuous at ``t = 0``); the symmetric sum also converges for
    unstable poles (partial fractions: ``sum_n 1/(s - p + j n w_s) = (T/2) coth((s - p) T/2)``).
    For ``P ~ c/s^2`` the truncation error is ``O(aliases^-3)``.

    Parameters
    ----------
    response : callable
        ``response(omega) -> (n_omega, n_plants)`` for ``omega > 0``.
    omega : array_like
        Frequencies in ``(0, pi/T]`` (rad/s).
    T : float
        Sample time (s).
    aliases : int
        Number of aliases on each side.

    Returns
    -------
    numpy.ndarray, shape (n_omega, n_plants)

    Examples
    --------
    >>> import numpy as np
    >>> P = lambda w: (1.0 / (1j * np.asarray(w) + 1.0))[:, None] ** 2     # 1/(s+1)^2
    >>> from qftopt.plant import RationalModels
    >>> from qftopt.zoh import zoh_equivalent
    >>> exact = zoh_equivalent(RationalModels(np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 2.0, 1.0]]),
    ...                                       np.zeros(1)), 0.1).freqresp([1.0, 20.0])
    >>> bool(np.max(np.abs(aliased_zoh_response(P, [1.0, 20.0], 0.1) / exact - 1)) < 1e-6)
    True
    """
    T = check_sample_time(T)
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    if np.any(om <= 0) or np.any(om > np.pi / T * (1 + 1e-12)):
        raise InputError(f"aliased_zoh_response: frequencies must lie in (0, pi/T] = (0, {np.pi / T:.6g}] rad/s")
    if isinstance(aliases, bool) or not isinstance(aliases, (int, np.integer)) or aliases < 1:
        raise InputError(f"aliases must be an integer >= 1, got {aliases!r}")
    ws = 2 * np.pi / T
    n = np.arange(-int(aliases), int(aliases) + 1)
    wn = om[:, None] + ws * n[None, :]                              # (n_omega, n_alias)
    flat = wn.ravel()
    mag = np.abs(flat)
    uniq, inv = np.unique(mag, return_inverse=True)
    vals = np.asarray(response(uniq), dtype=complex)[inv]          # (n_omega * n_alias, n_plants)
    vals = np.where((flat < 0)[:, None], np.conj(vals), vals)
    terms = vals / (1j * flat)[:, None]
    total = terms.reshape(om.size, n.size, -1).sum(axis=1)
    return (1.0 - np.exp(-1j * om * T))[:, None] / T * total


@dataclass(frozen=True)
class SampledFitReport:
    """How far the sampled fits are from the exact ZOH equivalent of the LTIE responses.

    Attributes
    ----------
    T : float
        Sample time (s).
    omega_range : tuple of float
        The grid's band (rad/s), below ``pi/T``.
    max_rel_error, median_rel_error : float
        Over the grid and the plants (per plant its largest error, then max and median over
        plants), of ``|H_fit / H_exact - 1|``.
    max_db, max_deg : float
        The largest gain (dB) and phase (degrees) error.
    continuous_max_rel_error : float
        The continuous fits' largest error ``|P_fit / P_exact - 1|`` on the same band, for
        comparison.
    worst_plant : int
    aliases : int
    """

    __repr__ = compact_repr

    T: float
    omega_range: tuple
    max_rel_error: float
    median_rel_error: float
    max_db: float
    max_deg: float
    continuous_max_rel_error: float
    worst_plant: int
    aliases: int

    def to_dict(self) -> dict:
        """Plain data.

        Examples
        --------
        >>> SampledFitReport(1e-3, (0.1, 3000.0), 1e-3, 5e-4, 0.01, 0.05, 1e-3, 3, 100).to_dict()["T"]
        0.001
        """
        return {"T": self.T, "omega_range": list(self.omega_range), "max_rel_error": self.max_rel_error,
                "median_rel_error": self.median_rel_error, "max_db": self.max_db, "max_deg": self.max_deg,
                "continuous_max_rel_error": self.continuous_max_rel_error, "worst_plant": self.worst_plant,
                "aliases": self.aliases}


def sampled_fit_error(continuous: TemplateSet, T: float, omega: Any = None, *,
                      aliases: int = 200) -> SampledFitReport:
    """Error of the sampled fits (what :func:`sampled_ltie_templates` uses) against the exact sampled LTIE.

    The exact ZOH equivalent of each LTIE plant is the aliasing sum
    (:func:`aliased_zoh_response`) over ``continuous.response``, i.e. the exact LTIE response
    inside its band (up to 1e4 rad/s) and the fit above it, where the aliases are small;
    it is compared with the fits' ZOH equivalents on ``omega`` (default: 60 points from
    0.1 rad/s to ``0.99 pi/T``).

    Examples
    --------
    >>> from qftopt.fjr import ltie_templates
    >>> rep = sampled_fit_error(ltie_templates([1.0], a_points=1), 1e-3)   # doctest: +SKIP
    >>> rep.max_rel_error < 1e-2                                           # doctest: +SKIP
    True
    """
    T = check_sample_time(T)
    if continuous.models is None or continuous.dt is not None:
        raise InputError("sampled_fit_error needs continuous LTIE templates with rational fits")
    om = np.geomspace(0.1, 0.99 * np.pi / T, 60) if omega is None else np.atleast_1d(np.asarray(omega, float))
    exact = aliased_zoh_response(continuous.response, om, T, aliases=aliases)
    fit = zoh_equivalent(continuous.models, T).freqresp(om)
    ratio = fit / exact
    err = np.abs(ratio - 1.0)
    per_plant = err.max(axis=0)
    cont = np.abs(continuous.models.freqresp(om) / continuous.response(om) - 1.0)
    return SampledFitReport(T=T, omega_range=(float(om[0]), float(om[-1])), max_rel_error=float(per_plant.max()),
                            median_rel_error=float(np.median(per_plant)),
                            max_db=float(np.max(np.abs(20 * np.log10(np.abs(ratio))))),
                            max_deg=float(np.max(np.abs(np.degrees(np.angle(ratio))))),
                            continuous_max_rel_error=float(cont.max()), worst_plant=int(per_plant.argmax()),
                            aliases=int(aliases))
