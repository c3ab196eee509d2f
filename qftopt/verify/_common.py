"""Small helpers shared by the verification modules."""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..exceptions import InputError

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


