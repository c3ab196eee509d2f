"""Synthesis on sampled plants: the time base of the templates and the w' rows of the machinery.

A sampled :class:`~qftopt.templates.TemplateSet` (``dt = T``, its ``models`` a
:class:`~qftopt.zoh.SampledModels`) is designed for with a discrete
:class:`~qftopt.controllers.ControllerStructure` (the same ``dt``). Everything the
synthesis evaluates at a frequency uses the physical ``omega`` (``z = exp(j omega T)``,
equal to the w' rational at ``j warp(omega, T)``); everything written for s-polynomials
(in-solve stability, the parity-interlacing and pure-gain tests, the structural limits,
the convex backend's state-space stability check, the diagnostics) runs unchanged on the
w' images of the plants (:func:`plane_models`) and of the controller
(:meth:`~qftopt.controllers.ControllerStructure.polynomials`): a closed loop is stable in
z if and only if its w' image is Hurwitz.

The constraint pool of a sampled problem (:func:`qftopt.problem.build_pool`) is laid out
in ``nu = warp(omega, T)`` (so that it is as dense near the Nyquist frequency, in the
variable where the controller's roots live, as at low frequency) and mapped back to
``omega``; it ends at ``omega = POOL_TOP pi/T`` (``nu = 1273/T``, far beyond the largest
root, :data:`qftopt.controllers.ROOT_CAP_FACTOR`): at ``pi/T`` itself a controller of w'
relative degree ``r >= 1`` has a zero (``ln|G| = -inf``) and a ZOH plant may have one.
The verification checks ``pi/T`` exactly.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..exceptions import InputError

__all__ = ["POOL_TOP", "templates_dt", "plane_models", "rational_rows", "pool_top", "to_plane", "from_plane",
           "check_structure", "plane_tf", "is_sampled_models"]

#: The constraint pool of a sampled problem ends at ``POOL_TOP * pi/T`` (see the module docstring).
POOL_TOP = 0.999


def is_sampled_models(models: Any) -> bool:
    """Whether ``models`` are pulse transfer functions in z (a :class:`~qftopt.zoh.SampledModels`).

    Examples
    --------
    >>> import numpy as np
    >>> from qftopt.zoh import SampledModels
    >>> is_sampled_models(SampledModels(np.array([[0.0, 1.0]]), np.array([[1.0, -0.5]]), 0.1)), is_sampled_models(None)
    (True, False)
    """
    from ..zoh import SampledModels

    return isinstance(models, SampledModels)


def templates_dt(templates: Any) -> float | None:
    """The sample time of a template set (``None``: continuous): its ``dt``, else that of its
    sampled models.

    Examples
    --------
    >>> import numpy as np, qftopt as qft
    >>> templates_dt(qft.TemplateSet.from_frd([1.0], [[1j]])) is None
    True
    """
    dt = getattr(templates, "dt", None)
    if dt is not None:
        return float(dt)
    models = getattr(templates, "models", None)
    return float(models.dt) if is_sampled_models(models) else None


def rational_rows(models: Any) -> Any:
    """Rational models for the s-polynomial machinery: the w' images
    (:func:`qftopt.wplane.sampled_to_w`) of sampled models, the models themselves otherwise.

    Examples
    --------
    >>> import numpy as np
    >>> from qftopt.zoh import SampledModels
    >>> m = rational_rows(SampledModels(np.array([[0.0, 0.5]]), np.array([[1.0, -0.5]]), 0.1))
    >>> m.den.round(6).tolist(), m.delay.tolist()
    ([[1.0, 6.666667]], [0.0])
    """
    if is_sampled_models(models):
        from ..wplane import sampled_to_w

        return sampled_to_w(models)
    return models


def plane_models(templates: Any) -> Any:
    """The template plants' rational models in the controller's plane: ``templates.w_models`` (w') for
    a sampled set, ``templates.models`` (s) otherwise (``None`` without models)."""
    if templates_dt(templates) is None:
        return templates.models
    w = getattr(type(templates), "w_models", None)
    if w is not None:
        return templates.w_models
    return rational_rows(templates.models)


def pool_top(dt: float) -> float:
    """The highest frequency (rad/s) of a sampled problem's constraint pool: ``POOL_TOP * pi/dt``.

    Examples
    --------
    >>> round(pool_top(0.01), 4)
    313.8451
    """
    return POOL_TOP * math.pi / float(dt)


def to_plane(omega: Any, dt: float | None) -> np.ndarray:
    """``omega`` (continuous) or ``warp(omega, dt)`` (sampled)."""
    om = np.asarray(omega, dtype=float)
    if dt is None:
        return om
    from ..wplane import warp

    return warp(om, dt)


def from_plane(nu: Any, dt: float | None) -> np.ndarray:
    """The inverse of :func:`to_plane`: ``unwarp(nu, dt)`` (sampled) or ``nu`` itself."""
    v = np.asarray(nu, dtype=float)
    if dt is None:
        return v
    from ..wplane import unwarp

    return unwarp(v, dt)


def check_structure(templates: Any, structure: Any, warm_start: Any = None) -> float | None:
    """The time base shared by the templates, the structure and the warm start (InputError when they
    differ: a continuous structure for sampled templates, two sample times, ...).

    Examples
    --------
    >>> import numpy as np, qftopt as qft
    >>> from qftopt.zoh import SampledModels
    >>> m = SampledModels(np.array([[0.0, 0.5]]), np.array([[1.0, -0.5]]), 0.1)
    >>> ts = qft.TemplateSet.from_frd([1.0], m.freqresp([1.0]), models=m)
    >>> try:
    ...     check_structure(ts, qft.ControllerStructure(1, 1))
    ... except qft.InputError as e:
    ...     print(str(e).split(":")[0])
    the controller structure 1/1 is continuous but the templates are discrete (dt = 0.1 s)
    """
    from ..timebase import check_timebase

    dt = templates_dt(templates)
    check_timebase(structure, dt, f"the controller structure {structure.label}", "the templates")
    if warm_start is not None:
        check_timebase(warm_start, dt, "warm_start", "the templates")
    return dt


def plane_tf(G: Any) -> Any:
    """A controller in its plane: the w' form of a discrete transfer function
    (:func:`qftopt.wplane.tf_to_w`), a continuous one as it is."""
    from ..timebase import timebase_of

    dt = timebase_of(G)
    if dt is None or isinstance(dt, str):
        return G
    from ..wplane import tf_to_w

    return tf_to_w(G)


def _check_omega_below_nyquist(omega: np.ndarray, dt: float, what: str) -> None:
    """InputError naming the first frequency at or above ``pi/dt``."""
    bad = np.asarray(omega, float) >= math.pi / dt
    if np.any(bad):
        w = float(np.asarray(omega, float)[bad][0])
        raise InputError(f"{what}: omega = {w:g} rad/s is at or above the Nyquist frequency pi/T = "
                         f"{math.pi / dt:g} rad/s (T = {dt:g} s)")
