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

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from qftopt._results import compact_repr
from ..exceptions import InputError
from ..specs import RobustStability, Spec, Tracking
from ..templates import TemplateSet, unwrap_family_phase
from ..zoh import check_sample_time, zoh_equivalent
from .paper import DESIGN_FREQUENCIES, tolerance_lower, tolerance_upper

__all__ = ["sampled_design_frequencies", "sampled_paper_specs", "sampled_ltie_templates",
           "sampled_paper_problem", "aliased_zoh_response", "SampledFitReport", "sampled_fit_error", "RATES_HZ",
           "ContinuousInputs", "continuous_inputs", "nyquist_cost", "SampledDesign", "SampledStudy", "z_domain_design",
           "sampled_study", "z_domain_prefilter", "RateSearch", "lowest_rate", "SampledReport", "run_sampled_report"]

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


# ---------------------------------------------------------------------------
# The study at one rate
# ---------------------------------------------------------------------------

#: The rates of the study (Hz); the lowest rate with a verified z-domain design is searched below them.
RATES_HZ = (1000.0, 500.0, 200.0)
#: Horizon of the Table-1 sin(8t) metrics (s), as in the continuous report.
SINE_T_FINAL = 5.0
#: The prefilter of every sin(8t) run: the paper's F3 by the bilinear map prewarped at the reference's 8 rad/s.
PREFILTER_PREWARP = 8.0
#: Structures (zeros, poles) tried in turn for the z-domain design's own prefilter (``qft.synthesize_prefilter``
#: in z): the first verified one is kept (a 0/4 one like the paper's F1 cannot meet the tolerances on 0.1 to
#: 1000 rad/s with the automatic loops, continuous or sampled).
PREFILTER_STRUCTURES = ((2, 4), (3, 5), (4, 6))


def _quiet(message: str) -> None:
    """The default progress callback (library code never prints)."""


@dataclass(frozen=True)
class ContinuousInputs:
    """What the sampled study takes from the continuous case study (computed once, shared by every rate).

    Attributes
    ----------
    templates : TemplateSet
        The continuous LTIE templates of the paper's problem (297 plants, with fits).
    verification : TemplateSet
        The denser LTIE family the designs are verified on (833 plants,
        :data:`qftopt.fjr.report.VERIFICATION_FAMILY`), with fits.
    controllers : dict
        ``{name: continuous controller}``: the automatic design of ``qftopt fjr`` and the paper's ``G``.
    structure : ControllerStructure
        The structure of the continuous automatic design (its z-domain counterpart is designed).
    prefilter : control.TransferFunction
        The continuous sin(8t) prefilter (the paper's F3).
    sensing : str
    info : dict
        How the automatic design was obtained, its ``k_hf`` and worst margin.
    """

    __repr__ = compact_repr

    templates: TemplateSet
    verification: TemplateSet
    controllers: dict
    structure: Any
    prefilter: Any
    sensing: str = "torque"
    info: dict = field(default_factory=dict)


def continuous_inputs(*, sensing: str = "torque", automatic: Any = None,
                      progress: Callable[[str], None] = _quiet) -> ContinuousInputs:
    """The continuous templates, the verification family and the continuous designs of the study.

    Parameters
    ----------
    sensing : {"torque", "encoders"}
    automatic : control.TransferFunction, optional
        The continuous automatic design; default: synthesized as ``qftopt fjr`` does (the
        least-``k_hf`` 2/2 controller, IPOPT, warm-started at the paper's ``G``, verified on
        the 833-plant family; :func:`qftopt.fjr.report.automatic_designs` without the front).

    Examples
    --------
    >>> ci = continuous_inputs(automatic=paper_design()["G"])      # doctest: +SKIP
    >>> sorted(ci.controllers)                                    # doctest: +SKIP
    ['paper G', 'qftopt 2/2']
    """
    import time

    from ..controllers import ControllerStructure
    from .model import _check_sensing
    from .paper import paper_design, paper_specs
    from .report import VERIFICATION_FAMILY, automatic_designs

    sensing = _check_sensing(sensing)
    t0 = time.perf_counter()
    from .equivalent import ltie_templates

    templates = ltie_templates(DESIGN_FREQUENCIES, sensing=sensing)
    verification = ltie_templates(DESIGN_FREQUENCIES, sensing=sensing, **VERIFICATION_FAMILY)
    progress(f"continuous LTIE templates: {templates.n_plants} design plants, {verification.n_plants} "
             f"verification plants ({time.perf_counter() - t0:.1f} s)")
    d = paper_design()
    structure = ControllerStructure(2, 2)
    if automatic is None:
        designs = automatic_designs(templates, paper_specs(), progress, verification=verification, sensing=sensing,
                                    front=False)
        if not designs:
            raise InputError("the continuous automatic 2/2 design was not found; give automatic=")
        G = designs[0].controller
        syn = designs[0].info.get("synthesis", {})
        info = {"source": "synthesized (qftopt.fjr.report.automatic_designs, 2/2, IPOPT)",
                "hf_gain": syn.get("hf_gain"), "status": syn.get("status")}
    else:
        G = automatic
        info = {"source": "given"}
    return ContinuousInputs(templates=templates, verification=verification,
                            controllers={"qftopt 2/2": G, "paper G": d["G"]}, structure=structure,
                            prefilter=d["F3"], sensing=sensing, info=info)


def nyquist_cost(G: Any) -> tuple[float, str]:
    """The high-frequency cost of a discrete controller: ``|G(-1)|``, or the w' ``k_hf`` if ``G(-1) = 0``.

    ``|G(-1)|`` is the gain at the Nyquist frequency (the w' high-frequency gain of a w'-biproper
    controller); a controller with zeros at ``z = -1`` has ``G(-1) = 0`` and its cost is the w'
    ``k_hf = lim nu^r |G_w(j nu)|`` (``docs/discrete.md``).

    Returns
    -------
    (float, str)
        The value and what it is (``"|G(-1)|"`` or ``"w' k_hf"``).

    Examples
    --------
    >>> import control
    >>> nyquist_cost(control.tf([1.0, 0.5], [1.0, -0.5], 0.1))
    (0.3333333333333333, '|G(-1)|')
    >>> nyquist_cost(control.tf([1.0, 1.0], [1.0, -0.5], 0.1))[1]
    "w' k_hf"
    """
    num = np.asarray(G.num[0][0], dtype=float)
    den = np.asarray(G.den[0][0], dtype=float)
    g = abs(np.polyval(num, -1.0) / np.polyval(den, -1.0))
    if g > 1e-12 * np.sum(np.abs(num)) / max(abs(np.polyval(den, -1.0)), 1e-300):
        return float(g), "|G(-1)|"
    from ..wplane import tf_to_w

    Gw = tf_to_w(G)
    nw = np.trim_zeros(np.asarray(Gw.num[0][0], float), "f")
    dw = np.trim_zeros(np.asarray(Gw.den[0][0], float), "f")
    return float(abs(nw[0] / dw[0])), "w' k_hf"


@dataclass(frozen=True)
class SampledDesign:
    """One discrete slow controller of the study at one rate: verification and the Table-1 metrics.

    Attributes
    ----------
    name : str
        ``"z-domain 2/2"``, ``"qftopt 2/2, tustin"``, ``"paper G, zoh"``, ...
    kind : {"z-domain", "discretized"}
    method : str or None
        The :func:`qftopt.discretize_controller` method (``None`` for the z-domain design).
    controller : control.TransferFunction or None
        ``G_d(z)`` (``None`` when the z-domain synthesis found nothing).
    status : str
        ``"verified"``, ``"violated"`` (specs missed, every closed loop stable), ``"unstable"``
        (some sampled closed loop unstable) or the synthesis status when nothing was found.
    worst_margin_db : float
        The verification's largest margin (``> 0``: violated by that much).
    stable : bool or None
        Every sampled closed loop of the verification family stable.
    nyquist_gain, nyquist_gain_what : float, str
        :func:`nyquist_cost`.
    noise_rms_gain : float
        :func:`qftopt.discretize.noise_rms_gain` of ``G_d``.
    metrics : dict
        The Table-1 metrics of the nominal sin(8t) run (:func:`qftopt.fjr.simulate`, 5 s, from
        rest) for each way the law differentiates the held ``u0``: ``{"differences": {"e2",
        "e_inf", "u_inf"}, "impulsive": {"e2", "e_inf", "u_inf", "spring_torque_jump"}}``, a
        ``None`` entry if that run diverged. ``"differences"`` has a finite torque (``u_inf`` is
        the whole torque); ``"impulsive"`` is the loop the sampled templates describe (its
        ``u_inf`` is the regular part of the torque, the impulses are measured by the jump).
    message : str
        The verification's (or synthesis') message; the simulation error if it diverged.
    info : dict
        Extra data (prewarp frequency, synthesis timings, the held-derivative run...).
    """

    __repr__ = compact_repr

    name: str
    kind: str
    method: str | None
    controller: Any
    status: str
    worst_margin_db: float
    stable: bool | None
    nyquist_gain: float
    nyquist_gain_what: str
    noise_rms_gain: float
    metrics: dict
    message: str
    info: dict

    @property
    def verified(self) -> bool:
        """The design meets every spec on the sampled family, every closed loop stable."""
        return self.status == "verified"

    def to_dict(self) -> dict:
        """Plain data (the controller as ``num``, ``den`` in z and ``dt``)."""
        ctrl = None
        if self.controller is not None:
            ctrl = {"num": np.asarray(self.controller.num[0][0], float).tolist(),
                    "den": np.asarray(self.controller.den[0][0], float).tolist(), "dt": float(self.controller.dt)}
        return {"name": self.name, "kind": self.kind, "method": self.method, "controller": ctrl,
                "status": self.status, "verified": self.verified, "worst_margin_db": self.worst_margin_db,
                "stable": self.stable, "nyquist_gain": self.nyquist_gain,
                "nyquist_gain_db": 20 * np.log10(self.nyquist_gain) if self.nyquist_gain > 0 else -np.inf,
                "nyquist_gain_what": self.nyquist_gain_what, "noise_rms_gain": self.noise_rms_gain,
                "metrics": self.metrics, "message": self.message, "info": self.info}


@dataclass(frozen=True)
class SampledStudy:
    """The study at one sample time: the z-domain design and the discretized continuous designs.

    Attributes
    ----------
    T : float
        Sample time (s).
    omega : numpy.ndarray
        Design frequencies (below ``pi/T``).
    designs : tuple of SampledDesign
        The z-domain design first, then each continuous design by each method.
    continuous : dict
        ``{name: metrics}`` of each continuous design with the continuous F3 (the reference).
    prefilter : dict
        The discrete sin(8t) prefilter (``num``, ``den`` in z, how it was obtained).
    fit_error : SampledFitReport or None
    timings : dict
    sensing : str
    """

    __repr__ = compact_repr

    T: float
    omega: np.ndarray
    designs: tuple
    continuous: dict
    prefilter: dict
    fit_error: SampledFitReport | None
    timings: dict
    sensing: str = "torque"

    @property
    def rate_hz(self) -> float:
        """``1 / T``."""
        return 1.0 / self.T

    @property
    def z_design(self) -> SampledDesign:
        """The z-domain design's row."""
        return self.designs[0]

    def to_dict(self) -> dict:
        """Plain data (``json.dumps``-able after :func:`qftopt.io.to_jsonable`)."""
        return {"T": self.T, "rate_hz": self.rate_hz, "nyquist_omega": float(np.pi / self.T),
                "omega": [float(w) for w in self.omega], "sensing": self.sensing,
                "designs": [d.to_dict() for d in self.designs], "continuous": self.continuous,
                "prefilter": self.prefilter,
                "fit_error": None if self.fit_error is None else self.fit_error.to_dict(), "timings_s": self.timings}

    def to_markdown(self, *, heading: bool = True) -> str:
        """The table of the study (markdown).

        Examples
        --------
        >>> print(study.to_markdown())                                # doctest: +SKIP
        """
        L = []
        if heading:
            L += [f"## Sample time T = {self.T * 1e3:.4g} ms ({self.rate_hz:.4g} Hz, pi/T = {np.pi / self.T:.4g} "
                  "rad/s)", ""]
        L += [f"Design frequencies below pi/T: {', '.join(f'{w:g}' for w in self.omega)} rad/s; "
              f"{self.designs[0].info.get('n_verify_plants', 833)} sampled LTIE plants in the verification; "
              f"sin(8t) prefilter: {self.prefilter['how']}.", ""]
        L += ["Metrics: sin(8t), nominal robot, from rest, 5 s. *Differences*: the law is fed backward differences "
              "of u0 (finite torque, ‖u‖∞ the whole torque). *Impulsive*: the law differentiates the held u0 exactly "
              "(the loop the sampled templates describe; ‖u‖∞ is the regular part, the impulses show as the jump of "
              "the spring torque at the instants).", "",
              "| design | status | worst margin (dB) | \\|G(-1)\\| (dB) | noise RMS gain | "
              "‖e‖₂ | ‖e‖∞ | ‖u‖∞ | impulsive ‖e‖₂ | impulsive ‖e‖∞ | impulsive ‖u‖∞ | spring-torque jump (N m) |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for d in self.designs:
            cost = "n/a" if not np.isfinite(d.nyquist_gain) else f"{20 * np.log10(d.nyquist_gain):.2f}"
            if d.nyquist_gain_what != "|G(-1)|":
                cost += " (w' k_hf)"
            if d.controller is None:
                met = ["—"] * 7
            else:
                md, mi = d.metrics.get("differences"), d.metrics.get("impulsive")
                met = (["diverged"] * 3 if md is None else [_fmt(md["e2"]), _fmt(md["e_inf"]), _fmt(md["u_inf"])])
                met += (["diverged"] * 4 if mi is None else [_fmt(mi["e2"]), _fmt(mi["e_inf"]), _fmt(mi["u_inf"]),
                                                             _fmt(mi["spring_torque_jump"])])
            L.append(f"| {d.name} | {d.status} | {_fmt(d.worst_margin_db)} | {cost} | "
                     f"{_fmt(d.noise_rms_gain)} | " + " | ".join(met) + " |")
        for name, m in self.continuous.items():
            L.append(f"| {name} (continuous, F3) | — | — | — | — | {_fmt(m['e2'])} | {_fmt(m['e_inf'])} | "
                     f"{_fmt(m['u_inf'])} | — | — | — | — |")
        pf = self.designs[0].info.get("prefilter")
        if pf is not None:
            L += ["", f"The z-domain design's own prefilter (`qft.synthesize_prefilter` in z, structures "
                      f"{', '.join(f'{z}/{p}' for z, p in PREFILTER_STRUCTURES)} in turn): "
                      + (f"{pf['structure']}, {pf['status']} with the controller on the sampled family (absolute "
                         f"tolerances, worst margin {_fmt(pf['worst_margin_db'])} dB)." if pf["structure"] else
                         f"none found ({pf['message']}).")]
        held = self.designs[0].info.get("held")
        if held is not None:
            L += ["", f"The z-domain design with the law fed the held u0 alone (u0' = u0'' = 0, "
                      f"`derivatives=\"held\"`): {held}."]
        if self.fit_error is not None:
            f = self.fit_error
            L += ["", f"Sampled fits against the exact ZOH equivalent of the LTIE responses (aliasing sum, "
                      f"{f.aliases} aliases each side, {f.omega_range[0]:g} to {f.omega_range[1]:.4g} rad/s): "
                      f"max relative error {f.max_rel_error:.3g} ({f.max_db:.3g} dB, {f.max_deg:.3g} deg), median "
                      f"{f.median_rel_error:.3g}; the continuous fits on the same band: {f.continuous_max_rel_error:.3g}."]
        return "\n".join(L) + "\n"


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return "n/a"
    x = float(x)
    if not np.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "n/a")
    return f"{x:.{digits}g}"


def _status(v: Any) -> str:
    if v.success:
        return "verified"
    return "unstable" if v.stable is False else "violated"


def _sine_metrics(G: Any, F: Any, sensing: str, derivatives: str = "impulsive") -> tuple[dict | None, str]:
    from ..exceptions import SimulationError
    from .simulate import simulate

    try:
        sim = simulate(G, F, "sin8", t_final=SINE_T_FINAL, sensing=sensing, derivatives=derivatives)
    except SimulationError as exc:
        return None, str(exc)
    m = sim.metrics()
    if derivatives == "impulsive":
        m["spring_torque_jump"] = sim.stats["max_spring_torque_jump"]
    return m, ""


def _row(name: str, kind: str, method: str | None, Gd: Any, vts: TemplateSet, specs: list, Fd: Any, sensing: str,
         info: dict) -> SampledDesign:
    from ..discretize import noise_rms_gain
    from ..verify import verify

    v = verify(vts, specs, Gd)
    cost, what = nyquist_cost(Gd)
    metrics, errs = {}, []
    for mode in ("differences", "impulsive"):
        metrics[mode], err = _sine_metrics(Gd, Fd, sensing, mode)
        if err:
            errs.append(f"{mode}: {err}")
    err = "; ".join(errs)
    info = {**info, "n_verify_plants": v.n_plants, "max_pole_magnitude": float(np.max(v.max_pole_magnitude))
            if v.max_pole_magnitude is not None else None}
    return SampledDesign(name=name, kind=kind, method=method, controller=Gd, status=_status(v),
                         worst_margin_db=float(v.worst_margin_db), stable=v.stable, nyquist_gain=cost,
                         nyquist_gain_what=what, noise_rms_gain=float(noise_rms_gain(Gd)), metrics=metrics,
                         message=v.message + (f" Simulation: {err}" if err else ""), info=info)


def z_domain_design(T: float, inputs: ContinuousInputs, *, templates: TemplateSet | None = None,
                    verification: TemplateSet | None = None,
                    progress: Callable[[str], None] = _quiet) -> Any:
    """``qft.synthesize`` on the sampled LTIE templates with the structure of the continuous automatic design.

    ``ControllerStructure(2, 2, dt=T)`` (every real/complex split), warm-started at the
    continuous automatic design discretized by the bilinear map, verified on the sampled
    verification family.

    Returns
    -------
    SynthesisResult

    Examples
    --------
    >>> res = z_domain_design(1e-3, continuous_inputs())             # doctest: +SKIP
    >>> res.status.value                                             # doctest: +SKIP
    'verified'
    """
    from dataclasses import replace

    from ..discretize import discretize_controller
    from ..synthesis import synthesize

    T = check_sample_time(T)
    om = sampled_design_frequencies(T)
    ts = sampled_ltie_templates(om, T, continuous=inputs.templates) if templates is None else templates
    vts = sampled_ltie_templates(om, T, continuous=inputs.verification) if verification is None else verification
    structure = replace(inputs.structure, dt=T)
    warm = discretize_controller(inputs.controllers["qftopt 2/2"], T, "tustin")
    return synthesize(ts, sampled_paper_specs(T), structure, warm_start=warm, raise_on_failure=False,
                      verification=vts, progress=progress)


def z_domain_prefilter(templates: TemplateSet, verification: TemplateSet, specs: list, controller: Any) -> dict:
    """The z-domain design's own prefilter: ``qft.synthesize_prefilter`` in z for the tracking tolerances.

    The structures :data:`PREFILTER_STRUCTURES` are tried in turn; the first verified one is
    kept and verified with the controller on ``verification`` (``qft.verify`` with the
    prefilter: the absolute tolerances ``|Tl| <= |F T| <= |Tu|`` on the sampled family).

    Returns
    -------
    dict
        ``structure``, ``status`` (``"verified"``, or the last failure), ``worst_margin_db``,
        ``num``, ``den`` (in z), ``message``.

    Examples
    --------
    >>> z_domain_prefilter(ts, vts, specs, Gz)["structure"]         # doctest: +SKIP
    '3/5'
    """
    from ..prefilter import PrefilterStructure, synthesize_prefilter
    from ..verify import verify

    tracking = next(sp for sp in specs if isinstance(sp, Tracking))
    out: dict[str, Any] = {"structure": None, "status": "not found", "worst_margin_db": float("nan"),
                           "num": None, "den": None, "message": ""}
    for z, p in PREFILTER_STRUCTURES:
        res = synthesize_prefilter(templates, controller, tracking, PrefilterStructure(z, p), raise_on_failure=False)
        out["message"] = str(res.message).splitlines()[0]
        if not res.success:
            continue
        F = res.prefilter
        v = verify(verification, specs, controller, prefilter=F)
        out.update({"structure": f"{z}/{p}", "status": _status(v), "worst_margin_db": float(v.worst_margin_db),
                    "num": np.asarray(F.num[0][0], float).tolist(), "den": np.asarray(F.den[0][0], float).tolist(),
                    "message": v.message})
        if v.success:
            break
    return out


def sampled_study(T: float, inputs: ContinuousInputs | None = None, *, fit_error: bool = True,
                  held: bool = True, progress: Callable[[str], None] = _quiet) -> SampledStudy:
    """The FJR under a slow controller sampled at ``T``: z-domain design against discretized continuous designs.

    At the rate ``1/T``:

    * the z-domain design (:func:`z_domain_design`), verified on the 833 sampled LTIE plants, and
      its own prefilter in z (:func:`z_domain_prefilter`, for the tracking tolerances);
    * the continuous automatic design of ``qftopt fjr`` and the paper's ``G``, each discretized
      by the four methods of :func:`qftopt.discretize_controller` (``tustin_prewarp`` at the
      design's nominal crossover, or ``0.9 pi/T`` if that is higher), each verified on the same
      sampled family;
    * for every controller: the Nyquist gain ``|G(-1)|`` (:func:`nyquist_cost`), the sensor-noise
      RMS gain, the verification status and worst margin, and the Table-1 sin(8t) metrics on
      the nonlinear nominal robot (:func:`qftopt.fjr.simulate` with the discrete controller and
      the discrete prefilter, 5 s, from rest; the composite law's fast PD and corrective term
      continuous), with the law fed backward differences of ``u0`` and with the exact
      (impulsive) derivatives of the held ``u0`` (:func:`qftopt.fjr.simulate.simulate_sampled`).

    The sin(8t) prefilter is the paper's F3 by the bilinear map prewarped at 8 rad/s (so that
    ``F_d(exp(j 8 T)) = F3(8 j)``), the same for every controller of a rate (Table 1's F3 row;
    the comparison stays on the loops). The z-domain design's own prefilter, synthesized in z
    for the tracking tolerances (:func:`z_domain_prefilter`, the paper's F1 role), is reported
    with its verification.

    Parameters
    ----------
    T : float
        Sample time (s).
    inputs : ContinuousInputs, optional
        Default: :func:`continuous_inputs` (synthesizes the continuous design).
    fit_error : bool
        Measure the sampled fits against the aliasing sum (:func:`sampled_fit_error`, on the
        297 design plants).
    held : bool
        Also simulate the z-domain design with ``derivatives="held"``.
    progress : callable

    Returns
    -------
    SampledStudy

    Examples
    --------
    >>> study = sampled_study(1e-3)                                 # doctest: +SKIP
    >>> study.z_design.status                                       # doctest: +SKIP
    'verified'
    """
    import time

    from ..discretize import METHODS, discretize_controller
    from .simulate import simulate

    T = check_sample_time(T)
    t0 = time.perf_counter()
    inputs = continuous_inputs(progress=progress) if inputs is None else inputs
    timings: dict[str, float] = {"inputs": time.perf_counter() - t0}
    om = sampled_design_frequencies(T)
    specs = sampled_paper_specs(T)
    ts = sampled_ltie_templates(om, T, continuous=inputs.templates)
    vts = sampled_ltie_templates(om, T, continuous=inputs.verification)
    Fd = discretize_controller(inputs.prefilter, T, "tustin_prewarp", prewarp_omega=PREFILTER_PREWARP)
    prefilter = {"num": np.asarray(Fd.num[0][0], float).tolist(), "den": np.asarray(Fd.den[0][0], float).tolist(),
                 "dt": T, "how": "the paper's F3 = 0.9965e8/(s+100)^4 by tustin_prewarp at 8 rad/s"}
    progress(f"T = {T:g} s ({1 / T:.4g} Hz, pi/T = {np.pi / T:.4g} rad/s): {ts.n_plants} sampled design plants, "
             f"{vts.n_plants} verification plants, {om.size} design frequencies")
    rows = []
    t1 = time.perf_counter()
    res = z_domain_design(T, inputs, templates=ts, verification=vts, progress=lambda m: progress("  " + m))
    timings["z_domain_synthesis"] = time.perf_counter() - t1
    if res.success:
        info: dict[str, Any] = {"hf_gain": res.hf_gain, "structure": res.structure.label,
                                "synthesis_s": timings["z_domain_synthesis"]}
        t1 = time.perf_counter()
        info["prefilter"] = z_domain_prefilter(ts, vts, specs, res.controller)
        timings["z_domain_prefilter"] = time.perf_counter() - t1
        progress(f"  z-domain prefilter: {info['prefilter']['structure'] or 'none'} {info['prefilter']['status']}")
        if held:
            m, err = _sine_metrics(res.controller, Fd, inputs.sensing, "held")
            info["held"] = (f"diverged ({err})" if m is None else
                            f"‖e‖₂ = {m['e2']:.4g}, ‖e‖∞ = {m['e_inf']:.4g}, ‖u‖∞ = {m['u_inf']:.4g}")
        rows.append(_row(f"z-domain {inputs.structure.label}", "z-domain", None, res.controller, vts, specs, Fd,
                         inputs.sensing, info))
    else:
        rows.append(SampledDesign(name=f"z-domain {inputs.structure.label}", kind="z-domain", method=None,
                                  controller=None, status=res.status.value, worst_margin_db=float("nan"),
                                  stable=None, nyquist_gain=float("nan"), nyquist_gain_what="|G(-1)|",
                                  noise_rms_gain=float("nan"), metrics={}, message=res.message,
                                  info={"synthesis_s": timings["z_domain_synthesis"]}))
    progress(f"  z-domain design: {rows[0].status}, |G(-1)| = {_fmt(rows[0].nyquist_gain)}")
    t1 = time.perf_counter()
    continuous = {}
    for name, G in inputs.controllers.items():
        continuous[name] = simulate(G, inputs.prefilter, "sin8", t_final=SINE_T_FINAL,
                                    sensing=inputs.sensing).metrics()
        wc = _crossover(G, inputs.templates)
        for method in METHODS:
            kw: dict[str, Any] = {}
            info = {}
            if method == "tustin_prewarp":
                kw["prewarp_omega"] = info["prewarp_omega"] = min(wc, 0.9 * np.pi / T)
            Gd = discretize_controller(G, T, method, **kw)
            row = _row(f"{name}, {method}", "discretized", method, Gd, vts, specs, Fd, inputs.sensing, info)
            rows.append(row)
            md = row.metrics["differences"]
            progress(f"  {row.name}: {row.status} (worst margin {row.worst_margin_db:+.4g} dB), sin(8t) "
                     + ("diverged" if md is None else f"e2 = {_fmt(md['e2'])}, u_inf = {_fmt(md['u_inf'])}"))
    timings["discretized"] = time.perf_counter() - t1
    rep = None
    if fit_error:
        t1 = time.perf_counter()
        rep = sampled_fit_error(inputs.templates, T)
        timings["fit_error"] = time.perf_counter() - t1
    timings["total"] = time.perf_counter() - t0
    return SampledStudy(T=T, omega=om, designs=tuple(rows), continuous=continuous, prefilter=prefilter,
                        fit_error=rep, timings=timings, sensing=inputs.sensing)


def _crossover(G: Any, templates: TemplateSet) -> float:
    """The nominal loop's crossover (rad/s) of a continuous controller on the continuous templates."""
    w = np.geomspace(1e-2, 1e5, 4000)
    L = np.abs(G(1j * w)) * np.abs(templates.models.subset([templates.nominal_index]).freqresp(w)[:, 0])
    i = np.flatnonzero((L[:-1] >= 1) & (L[1:] < 1))
    if i.size == 0:
        return float(w[-1])
    k = i[-1]
    return float(np.exp(np.interp(0.0, [np.log(L[k + 1]), np.log(L[k])], [np.log(w[k + 1]), np.log(w[k])])))


# ---------------------------------------------------------------------------
# The lowest rate, and the report
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class RateSearch:
    """The search for the lowest rate at which the z-domain synthesis finds a verified design.

    From ``T_start`` the sample time is doubled while the design is verified, then the
    interval between the last verified and the first failed ``T`` is bisected (geometric
    midpoints) ``bisections`` times. Deterministic. A failure is the synthesis' answer (no
    verified design found), not a proof that none exists, and the bisection assumes that a
    slower rate is never easier.

    Attributes
    ----------
    tried : tuple of dict
        ``{"T", "rate_hz", "status", "hf_gain", "n_omega", "seconds", "message", "proof"}`` in the
        order tried (``status`` ``"infeasible (no proof)"``: the synthesis found no feasible
        point, which proves nothing; ``proof`` names a proof of infeasibility when there is one).
    lowest_T : float or None
        The largest ``T`` with a verified design (the lowest rate).
    first_failed_T : float or None
        The smallest ``T`` above it that failed.
    """

    __repr__ = compact_repr

    tried: tuple
    lowest_T: float | None
    first_failed_T: float | None

    def to_dict(self) -> dict:
        return {"tried": list(self.tried), "lowest_T": self.lowest_T,
                "lowest_rate_hz": None if self.lowest_T is None else 1.0 / self.lowest_T,
                "first_failed_T": self.first_failed_T}

    def to_markdown(self) -> str:
        """The search as a markdown table."""
        L = ["| T (ms) | rate (Hz) | design frequencies | z-domain 2/2 | k at Nyquist (dB) | synthesis (s) |",
             "|---:|---:|---:|---|---:|---:|"]
        for r in self.tried:
            k = "—" if r["hf_gain"] is None else f"{20 * np.log10(r['hf_gain']):.2f}"
            L.append(f"| {r['T'] * 1e3:.4g} | {r['rate_hz']:.4g} | {r['n_omega']} | {r['status']} | {k} | "
                     f"{r['seconds']:.1f} |")
        return "\n".join(L) + "\n"


def lowest_rate(inputs: ContinuousInputs, *, T_start: float = 5e-3, factor: float = 2.0, bisections: int = 4,
                T_max: float = 1.0, progress: Callable[[str], None] = _quiet) -> RateSearch:
    """Search the lowest rate at which :func:`z_domain_design` gives a verified design (see :class:`RateSearch`).

    Examples
    --------
    >>> lowest_rate(continuous_inputs()).lowest_T                    # doctest: +SKIP
    """
    import time

    T = check_sample_time(T_start, "T_start")
    if not (factor > 1):
        raise InputError(f"factor must be > 1, got {factor!r}")
    tried = []

    def attempt(T: float) -> bool:
        t0 = time.perf_counter()
        message, proof = "", ""
        try:
            res = z_domain_design(T, inputs)
            ok, status, k = res.success, res.status.value, (res.hf_gain if res.success else None)
            message, proof = str(res.message).splitlines()[0], str(getattr(res, "proof", "") or "")
            if not ok and status == "infeasible" and not proof:
                status = "infeasible (no proof)"    # the solver found no feasible point: nothing is proven
        except InputError as exc:          # e.g. no design frequency left below pi/T
            ok, status, k, message = False, "impossible", None, str(exc)
        n = int(np.sum(DESIGN_FREQUENCIES < np.pi / T))
        tried.append({"T": T, "rate_hz": 1.0 / T, "status": status, "hf_gain": k, "n_omega": n,
                      "seconds": time.perf_counter() - t0, "message": message, "proof": proof})
        progress(f"  T = {T * 1e3:.4g} ms ({1 / T:.4g} Hz): z-domain 2/2 {status}"
                 + (f", k at Nyquist {20 * np.log10(k):.2f} dB" if k else ""))
        return ok

    ok_T = fail_T = None
    while T <= T_max:
        if attempt(T):
            ok_T = T
            T *= factor
        else:
            fail_T = T
            break
    if ok_T is None:                        # T_start itself failed: go faster
        while T >= 1e-5:
            T /= factor
            if attempt(T):
                ok_T = T
                break
            fail_T = T
    if ok_T is not None and fail_T is not None:
        for _ in range(int(bisections)):
            mid = float(np.sqrt(ok_T * fail_T))
            if attempt(mid):
                ok_T = mid
            else:
                fail_T = mid
    return RateSearch(tried=tuple(tried), lowest_T=ok_T, first_failed_T=fail_T)


@dataclass(frozen=True)
class SampledReport:
    """The studies at several rates (and the rate search), as written by :func:`run_sampled_report`."""

    __repr__ = compact_repr

    studies: tuple
    search: RateSearch | None
    inputs: dict
    timings: dict

    def to_dict(self) -> dict:
        return {"studies": [s.to_dict() for s in self.studies],
                "search": None if self.search is None else self.search.to_dict(), "inputs": self.inputs,
                "timings_s": self.timings}

    def to_markdown(self) -> str:
        L = ["# Flexible-joint robot under a sampled slow controller", "",
             "The slow controller and the prefilter run at the sampling instants; the robot (nonlinear), the fast "
             "PD and the integral-manifold corrective term stay continuous. Verification: the sampled loop at the "
             "sampling instants, 833 sampled LTIE plants, robust stability on (0, pi/T], tracking at the design "
             "frequencies below pi/T.", "",
             f"Continuous automatic design: {self.inputs.get('automatic')}; sensing: {self.inputs.get('sensing')}.", ""]
        if self.search is not None:
            s = self.search
            L += ["## Lowest rate with a verified z-domain design", "",
                  (f"Lowest rate found: **{1 / s.lowest_T:.4g} Hz** (T = {s.lowest_T * 1e3:.4g} ms)" if s.lowest_T
                   else "No verified design found") +
                  (f"; the synthesis found none at {1 / s.first_failed_T:.4g} Hz (T = {s.first_failed_T * 1e3:.4g} "
                   "ms)." if s.first_failed_T else "."), "", s.to_markdown()]
        for st in self.studies:
            L += [st.to_markdown()]
        return "\n".join(L)


def run_sampled_report(out: Any, sample_times: Any = None, *, search: bool = False,
                       inputs: ContinuousInputs | None = None, sensing: str = "torque", fit_error: bool = True,
                       progress: Callable[[str], None] = _quiet) -> SampledReport:
    """Run the sampled study at each sample time (and the rate search) and write ``sampled.md``, ``sampled.json``.

    Parameters
    ----------
    out : path
        Output folder (created).
    sample_times : float or sequence of float, optional
        Default: :data:`RATES_HZ` (1 kHz, 500 Hz, 200 Hz).
    search : bool
        Also search the lowest rate with a verified z-domain design (:func:`lowest_rate`, from
        the slowest of ``sample_times``) and run the study there.
    inputs : ContinuousInputs, optional
        Default: :func:`continuous_inputs` with ``sensing``.

    Returns
    -------
    SampledReport

    Examples
    --------
    >>> rep = run_sampled_report("fjr-sampled", 1e-3)                # doctest: +SKIP
    """
    import time
    from pathlib import Path

    from ..io import write_json

    t0 = time.perf_counter()
    Ts = [1.0 / r for r in RATES_HZ] if sample_times is None else [
        check_sample_time(T) for T in np.atleast_1d(np.asarray(sample_times, dtype=float))]
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    inputs = continuous_inputs(sensing=sensing, progress=progress) if inputs is None else inputs
    timings = {"inputs": time.perf_counter() - t0}
    studies = []
    for T in Ts:
        studies.append(sampled_study(T, inputs, fit_error=fit_error, progress=progress))
    rs = None
    if search:
        t1 = time.perf_counter()
        progress("searching the lowest rate with a verified z-domain design")
        rs = lowest_rate(inputs, T_start=max(Ts), progress=progress)
        timings["search"] = time.perf_counter() - t1
        if rs.lowest_T is not None and not any(np.isclose(rs.lowest_T, T, rtol=1e-12) for T in Ts):
            studies.append(sampled_study(rs.lowest_T, inputs, fit_error=fit_error, progress=progress))
    timings["total"] = time.perf_counter() - t0
    G = inputs.controllers["qftopt 2/2"]
    info = {"automatic": f"{inputs.info.get('source', '')}: num {np.asarray(G.num[0][0], float).tolist()}, "
                         f"den {np.asarray(G.den[0][0], float).tolist()}", "sensing": inputs.sensing, **inputs.info}
    rep = SampledReport(studies=tuple(studies), search=rs, inputs=info, timings=timings)
    (outp / "sampled.md").write_text(rep.to_markdown())
    write_json(outp / "sampled.json", rep.to_dict())
    progress(f"wrote {outp / 'sampled.md'} and {outp / 'sampled.json'} ({timings['total']:.1f} s)")
    return rep
