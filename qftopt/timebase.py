"""Continuous or sampled: the time base of an object, and the check where two of them meet.

Every object of qftopt that holds a frequency response has a time base: ``dt = None`` for a
continuous one (``s = j omega``), ``dt = T > 0`` for a sampled one (``z = exp(j omega T)``,
``omega`` in ``[0, pi/T]``). A ``control.TransferFunction`` has ``dt = 0`` (continuous) or
``dt = T``; a plain number (a gain) fits either. Continuous and discrete objects never mix
silently: :func:`check_timebase` raises an :class:`~qftopt.exceptions.InputError` naming
both sides.
"""
from __future__ import annotations

import math
import numbers
from typing import Any

from .exceptions import InputError

__all__ = ["timebase_of", "check_timebase", "describe_timebase", "ANY"]

#: The time base of a plain number (a gain): compatible with both.
ANY = "any"


def timebase_of(obj: Any) -> float | None | str:
    """``None`` (continuous), the sample time ``T`` (discrete) or :data:`ANY` (a number).

    Examples
    --------
    >>> import control
    >>> timebase_of(control.tf([1], [1, 1])), timebase_of(control.tf([1], [1, -0.5], 0.1)), timebase_of(2.0)
    (None, 0.1, 'any')
    """
    if obj is None or (isinstance(obj, numbers.Real) and not isinstance(obj, bool)):
        return ANY
    dt = getattr(obj, "dt", None)
    if dt is None or (isinstance(dt, numbers.Real) and not isinstance(dt, bool) and dt == 0):
        return None
    if dt is True:
        raise InputError(f"{type(obj).__name__} has an unspecified sample time (dt=True): give dt in seconds")
    t = float(dt)
    if not math.isfinite(t) or t <= 0:
        raise InputError(f"sample time must be a finite number > 0 (seconds), got {dt!r}")
    return t


def describe_timebase(dt: float | None | str) -> str:
    """``"continuous"``, ``"discrete (dt = 0.01 s)"`` or ``"a constant"``.

    Examples
    --------
    >>> describe_timebase(None), describe_timebase(0.01)
    ('continuous', 'discrete (dt = 0.01 s)')
    """
    if dt == ANY:
        return "a constant"
    return "continuous" if dt is None else f"discrete (dt = {dt:g} s)"


def check_timebase(obj: Any, reference: float | None, what: str, reference_what: str) -> float | None | str:
    """Raise unless ``obj`` has the time base ``reference`` (a number fits either).

    Parameters
    ----------
    obj : object
        A transfer function, a template set, a plant, a structure, or a number.
    reference : float or None
        The time base it must have (``None``: continuous).
    what, reference_what : str
        Names for the message, e.g. ``"controller"`` and ``"the templates"``.

    Returns
    -------
    float, None or ANY
        The time base of ``obj``.

    Raises
    ------
    InputError
        ``"controller is discrete (dt = 0.01 s) but the templates are continuous"``, and the
        like; two different sample times are named both.

    Examples
    --------
    >>> import control
    >>> check_timebase(control.tf([1], [1, -0.5], 0.1), 0.1, "controller", "the templates")
    0.1
    >>> try:
    ...     check_timebase(control.tf([1], [1, 1]), 0.1, "controller", "the templates")
    ... except Exception as e:
    ...     print(e)
    controller is continuous but the templates are discrete (dt = 0.1 s): discretize one of them (qft.discretize_controller, UncertainPlant.discretize)
    """
    dt = timebase_of(obj)
    if dt == ANY:
        return dt
    same = (dt is None and reference is None) or (
        dt is not None and reference is not None and math.isclose(dt, reference, rel_tol=1e-9, abs_tol=0.0))
    if not same:
        raise InputError(f"{what} is {describe_timebase(dt)} but {reference_what} "
                         f"{'are' if reference_what.endswith('s') else 'is'} {describe_timebase(reference)}: "
                         "discretize one of them (qft.discretize_controller, UncertainPlant.discretize)")
    return dt
