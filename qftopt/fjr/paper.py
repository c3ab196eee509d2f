"""The paper's QFT problem and hand design (Taghirad & Rahimi, 2005).

* Specs: robust stability ``|L/(1+L)| <= 1.2`` at every frequency (eq. 14)
  and tracking between ``T_l`` and ``T_u`` (eq. 15) at the design
  frequencies ``{0.1, 1, 5, 8, 20, 50, 100, 200, 500, 1000}`` rad/s (and on
  their band in dense verification).
* Templates: LTI equivalents of the robot as seen by the slow controller
  (:mod:`qftopt.fjr.equivalent`), for the acceptable outputs ``Y_a``,
  ``a in [10, 200]``, and the ±10 % box in ``I, J, m, L, eps``.
* Hand design: ``G(s)`` and the prefilters ``F1``, ``F2``, ``F3``.
"""

from __future__ import annotations

import control
import numpy as np

from ..specs import RobustStability, Spec, Tracking
from ..templates import TemplateSet

__all__ = [
    "DESIGN_FREQUENCIES",
    "A_RANGE",
    "tolerance_lower",
    "tolerance_upper",
    "acceptable_output_tf",
    "paper_specs",
    "paper_design",
    "paper_problem",
    "TABLE1",
]

DESIGN_FREQUENCIES = np.array([0.1, 1.0, 5.0, 8.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0])
"""The paper's design (template) frequencies in rad/s."""

A_RANGE = (10.0, 200.0)
"""Range of the zero parameter ``a`` of the acceptable outputs."""

_POLES = np.poly([-20.0, -21.0, -22.0, -25.0])  # (s+20)(s+21)(s+22)(s+25) = s^4 + 88 s^3 + ... + 231000

TABLE1 = {
    "Robust PID": {"e2": 0.232, "e_inf": 0.153, "u_inf": 0.106e7},
    "Composite H-infinity": {"e2": 0.586, "e_inf": 0.399, "u_inf": 0.005e7},
    "QFT (F2)": {"e2": 0.014, "e_inf": 0.041, "u_inf": 1.99e7},
    "QFT (F3)": {"e2": 0.507, "e_inf": 0.323, "u_inf": 0.001e7},
}
"""Table 1 of the paper: sin(8t) tracking, ``||e||_2``, ``||e||_inf``, ``||u||_inf``."""


def acceptable_output_tf(a: float) -> control.TransferFunction:
    """``T_a(s) = 231000 (s + a)/a / ((s+20)(s+21)(s+22)(s+25))`` (unit DC gain).

    The acceptable outputs are the step responses ``Y_a = T_a / s``.

    Examples
    --------
    >>> T = acceptable_output_tf(10.0)
    >>> round(float(abs(T(0.0))), 12)
    1.0
    """
    a = float(a)
    if not A_RANGE[0] <= a <= A_RANGE[1]:
        raise ValueError(f"a = {a:g} is outside the paper's range [{A_RANGE[0]:g}, {A_RANGE[1]:g}]")
    return control.tf([231000.0 / a, 231000.0], _POLES)


def tolerance_upper() -> control.TransferFunction:
    """``T_u(s) = 23100 (s + 10) / ((s+20)(s+21)(s+22)(s+25))`` (the output for ``a = 10``).

    Examples
    --------
    >>> round(float(abs(tolerance_upper()(0.0))), 12)
    1.0
    """
    return control.tf([23100.0, 231000.0], _POLES)


def tolerance_lower() -> control.TransferFunction:
    """``T_l(s) = 1155 (s + 200) / ((s+20)(s+21)(s+22)(s+25))`` (the output for ``a = 200``).

    Examples
    --------
    >>> round(float(abs(tolerance_lower()(0.0))), 12)
    1.0
    """
    return control.tf([1155.0, 231000.0], _POLES)


def paper_specs() -> list[Spec]:
    """The paper's specs: ``|T| <= 1.2`` (eq. 14) and ``|T_l| <= |T| <= |T_u|`` (eq. 15).

    Robust stability holds at every frequency (``omega=None``: every design
    frequency, and the whole dense verification grid).  Tracking is imposed
    at the design frequencies and verified on their band, 0.1 to 1000 rad/s:
    eq. (15) reads "for all omega", but at omega -> 0 the allowed spread
    ``|T_u|/|T_l| -> 1`` can only be met by a loop with an integrator, and
    the paper's templates stop at 0.1 and 1000 rad/s.

    Examples
    --------
    >>> [s.kind for s in paper_specs()]
    ['robust_stability', 'tracking']
    >>> paper_specs()[1].omega[[0, -1]].tolist()
    [0.1, 1000.0]
    """
    return [RobustStability(1.2), Tracking(tolerance_lower(), tolerance_upper(), omega=DESIGN_FREQUENCIES)]


def paper_design() -> dict[str, control.TransferFunction]:
    """The paper's hand design: slow controller ``G`` and prefilters ``F1``, ``F2``, ``F3``.

    ``G(s) = 2889567.08 (s + 69.3)(s + 36.63) / ((s + 1861)(s + 577.2))``,
    ``F1(s) = 1012079 / ((s + 53.91)(s + 47.84)(s + 28.29)(s + 13.87))``,
    ``F2 = 0.9803``, ``F3(s) = 0.9965e8 / (s + 100)^4``.

    Examples
    --------
    >>> d = paper_design()
    >>> sorted(d)
    ['F1', 'F2', 'F3', 'G']
    >>> round(float(d["G"].num[0][0][0]), 2)     # k_hf of G
    2889567.08
    """
    G = control.tf(2889567.08 * np.poly([-69.3, -36.63]), np.poly([-1861.0, -577.2]))
    F1 = control.tf([1012079.0], np.poly([-53.91, -47.84, -28.29, -13.87]))
    F2 = control.tf([0.9803], [1.0])
    F3 = control.tf([0.9965e8], np.poly([-100.0] * 4))
    return {"G": G, "F1": F1, "F2": F2, "F3": F3}


def paper_problem(*, sensing: str = "torque", **kwargs) -> tuple[TemplateSet, list[Spec]]:
    """The paper's QFT problem: LTIE templates of the robot and the paper's specs.

    Parameters
    ----------
    sensing : {"torque", "encoders"}
        How the composite law's fast PD gets the spring torque: a joint-torque
        sensor (default; the paper's assumption, the law sees the true
        ``z = k (q1 - q2)``) or link and motor encoders (the law forms
        ``z_hat = k_nominal (q1 - q2) = (k_nominal/k) z``). See
        :mod:`qftopt.fjr.equivalent` and ``docs/fjr.md`` (section "Sensing").
    **kwargs
        Passed to :func:`qftopt.fjr.equivalent.ltie_templates` (``a_points``,
        ``rel``, ``extra_samples``, ``seed``, ...).

    Returns
    -------
    templates : TemplateSet
        LTIE templates at :data:`DESIGN_FREQUENCIES`, with the rational
        (Golubev-style) fit of every plant as its model and the exact LTIE
        response available at any frequency (``templates.response``).
    specs : list of Spec

    Raises
    ------
    InputError
        A bad ``sensing`` value.

    Examples
    --------
    >>> ts, specs = paper_problem()                      # doctest: +SKIP
    >>> ts.omega.tolist()                                # doctest: +SKIP
    [0.1, 1.0, 5.0, 8.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0]
    >>> ts_enc, _ = paper_problem(sensing="encoders")    # doctest: +SKIP
    """
    from .equivalent import ltie_templates

    return ltie_templates(DESIGN_FREQUENCIES, sensing=sensing, **kwargs), paper_specs()
