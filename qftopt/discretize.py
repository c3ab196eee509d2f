"""Discretizing a continuous controller (c2d), issue 19 point 4.

:func:`discretize_controller` turns a continuous SISO transfer function
``G(s)`` into a discrete one ``G_d(z)`` with sample time ``dt = T``:

``"zoh"``
    The exact zero-order-hold equivalent ``G_d(z) = (1 - z^-1) Z{G(s)/s}``
    (step invariance). The numerator comes from :func:`control.c2d` (the
    matrix exponential of the controllable realization); the denominator is
    ``prod_j (z - exp(p_j T))``, which is what the ZOH does to every pole, so
    that an integrator is the factor ``(z - 1)`` itself.
``"tustin"``
    The bilinear map ``s = (2/T) (z - 1)/(z + 1)``.
``"tustin_prewarp"``
    The bilinear map ``s = c (z - 1)/(z + 1)`` with ``c = w / tan(w T / 2)``,
    ``w = prewarp_omega`` in ``(0, pi/T)``: ``G_d(exp(j w T)) = G(j w)``
    exactly.
``"matched"``
    The matched pole-zero method: every finite pole and zero ``s_i`` is
    mapped to ``exp(s_i T)``. Of the ``r = n - m`` zeros at infinity of a
    strictly proper ``G`` (n poles, m finite zeros), ``r - 1`` are mapped to
    ``z = -1`` and one stays at infinity, so that ``G_d`` is strictly proper
    (one sample of computation time; Franklin, Powell & Workman, *Digital
    Control of Dynamic Systems*, section 6.3.2). A biproper ``G`` gives a
    biproper ``G_d``. The gain is matched at low frequency:
    ``G_d(exp(j w T)) / G(j w) -> 1`` as ``w -> 0``. Without a pole or zero
    at ``s = 0`` this is the DC match ``G_d(1) = G(0)``; with ``q``
    integrators (or ``-q`` zeros at the origin), ``G = s^-q G_0(s)`` and
    ``G_d = (z - 1)^-q G_d0(z)`` with ``G_d0(1) = T^q G_0(0)``: an integrator
    ``k/s`` becomes ``k T/(z - 1)``.

For the bilinear methods every finite pole and zero ``a`` goes to
``(c + a)/(c - a)`` and every zero at infinity to ``z = -1``; a pole at
``s = c`` itself would go to infinity (an improper ``G_d``) and is refused.
For every method the poles and zeros are mapped one by one (from the roots
of ``G``'s numerator and denominator), so that a pole at ``s = 0`` (an exact
trailing zero coefficient of the denominator) becomes the factor ``z - 1``
exactly. The returned denominator is monic.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .exceptions import InputError

__all__ = ["discretize_controller", "noise_rms_gain", "METHODS"]

#: The methods accepted by :func:`discretize_controller`.
METHODS = ("zoh", "tustin", "tustin_prewarp", "matched")


def _check_controller(G: Any) -> tuple[np.ndarray, np.ndarray]:
    """Return the trimmed real (num, den) of a continuous, proper SISO ``G``."""
    import control   # here, not at import: python-control imports matplotlib
    if not isinstance(G, control.TransferFunction):
        raise InputError(
            f"G must be a control.TransferFunction, got {type(G).__name__}")
    if not G.issiso():
        raise InputError(
            f"G must be SISO, got {G.noutputs} outputs x {G.ninputs} inputs")
    if G.dt not in (0, None):
        raise InputError(
            f"G is already discrete (dt = {G.dt!r}); give a continuous G (dt = 0)")
    num = np.atleast_1d(np.asarray(G.num[0][0], dtype=float))
    den = np.trim_zeros(np.atleast_1d(np.asarray(G.den[0][0], dtype=float)), "f")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError(f"G has non-finite coefficients: num = {num}, den = {den}")
    num = np.trim_zeros(num, "f")
    if num.size == 0:
        num = np.zeros(1)
    if num.size > den.size:
        raise InputError(
            f"G is improper (numerator degree {num.size - 1} > denominator degree "
            f"{den.size - 1}); only proper controllers can be discretized")
    return num, den


def _check_sample_time(T: Any) -> float:
    """Return ``T`` as a float after checking it is real, finite and > 0."""
    if isinstance(T, bool) or not isinstance(T, (int, float, np.integer, np.floating)):
        raise InputError(f"sample time T must be a real number, got {T!r}")
    if not math.isfinite(T) or T <= 0:
        raise InputError(f"sample time T must be finite and > 0, got {T!r}")
    return float(T)


def _check_method(method: Any, prewarp_omega: Any, T: float) -> float | None:
    """Validate ``method`` and return the prewarp frequency (or None)."""
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; known methods: {', '.join(METHODS)}")
    if method != "tustin_prewarp":
        if prewarp_omega is not None:
            raise InputError(
                f"prewarp_omega = {prewarp_omega!r} is only used by method='tustin_prewarp' "
                f"(method is {method!r})")
        return None
    if prewarp_omega is None:
        raise InputError("method='tustin_prewarp' needs prewarp_omega (rad/s) in (0, pi/T)")
    if isinstance(prewarp_omega, bool) or not isinstance(
            prewarp_omega, (int, float, np.integer, np.floating)):
        raise InputError(f"prewarp_omega must be a real number, got {prewarp_omega!r}")
    w = float(prewarp_omega)
    if not math.isfinite(w) or not 0.0 < w < math.pi / T:
        raise InputError(
            f"prewarp_omega = {prewarp_omega!r} rad/s must be in (0, pi/T) = "
            f"(0, {math.pi / T:.6g}) for T = {T:g}")
    return w


def _roots(poly: np.ndarray) -> tuple[int, np.ndarray]:
    """Split a polynomial's roots into (number of exact roots at 0, the other roots)."""
    nonzero = np.flatnonzero(poly)
    n_origin = poly.size - 1 - nonzero[-1]
    return int(n_origin), np.roots(poly[: nonzero[-1] + 1])


def _real_poly(roots: np.ndarray) -> np.ndarray:
    """Monic real polynomial with the given (conjugate-closed) roots."""
    return np.real(np.poly(roots)) if roots.size else np.ones(1)


def _make_tf(gain: float, zeros: np.ndarray, poles: np.ndarray,
             T: float) -> control.TransferFunction:
    import control   # here, not at import: python-control imports matplotlib
    num = gain * _real_poly(zeros)
    return control.tf(num, _real_poly(poles), T)


def _all_roots(poly: np.ndarray) -> np.ndarray:
    """Every root, those at the origin exactly 0."""
    n_origin, others = _roots(poly)
    return np.concatenate([np.zeros(n_origin), others])


def _bilinear(num: np.ndarray, den: np.ndarray, c: float,
              T: float) -> control.TransferFunction:
    """``G(s)`` at ``s = c (z - 1)/(z + 1)``, root by root.

    ``s - a = ((c - a) z - (c + a))/(z + 1)``: a root ``a`` goes to
    ``(c + a)/(c - a)`` with the factor ``c - a``; ``a = c`` leaves the
    constant ``-2c``; the ``n - m`` surplus ``(z + 1)`` factors are zeros at -1.
    """
    import control   # here, not at import: python-control imports matplotlib
    ps = _all_roots(den)
    if np.any(ps == c):
        raise InputError(
            f"G has a pole at s = {c:g}, which the bilinear map with T = {T:g} sends to "
            "z = infinity; choose another sample time or prewarp frequency")
    if num[0] == 0:
        return control.tf([0.0], [1.0], T)
    zs = _all_roots(num)
    finite = zs[zs != c]                       # a zero at s = c goes to z = infinity
    gain = (num[0] / den[0]) * np.prod(c - finite) * (-2.0 * c) ** (zs.size - finite.size)
    gain = float(np.real(gain / np.prod(c - ps)))
    zd = np.concatenate([(c + finite) / (c - finite), -np.ones(ps.size - zs.size)])
    return _make_tf(gain, zd, (c + ps) / (c - ps), T)


def _matched(num: np.ndarray, den: np.ndarray, T: float) -> control.TransferFunction:
    """Matched pole-zero method, gain matched as w -> 0 (see the module docstring)."""
    import control   # here, not at import: python-control imports matplotlib
    if num[0] == 0:
        return control.tf([0.0], [1.0], T)
    nz0, zs = _roots(num)
    np0, ps = _roots(den)
    q = np0 - nz0                     # G = s^-q G0(s), G0(0) finite and nonzero
    n_inf = (den.size - 1) - (num.size - 1)
    zd = np.concatenate([np.ones(nz0), np.exp(zs * T), -np.ones(max(n_inf - 1, 0))])
    pd = np.concatenate([np.ones(np0), np.exp(ps * T)])
    g0 = (num[0] / den[0]) * np.prod(-zs) / np.prod(-ps)
    gd0 = np.prod(1.0 - np.exp(zs * T)) * 2.0 ** max(n_inf - 1, 0) / np.prod(1.0 - np.exp(ps * T))
    gain = np.real(g0 * T ** q / gd0)
    return _make_tf(float(gain), zd, pd, T)


def _zoh(G: control.TransferFunction, den: np.ndarray, T: float) -> control.TransferFunction:
    """Exact ZOH: control.c2d's numerator over the exactly mapped poles."""
    import control   # here, not at import: python-control imports matplotlib
    if den.size == 1:                 # a static gain is its own ZOH equivalent
        return control.tf(G.num[0][0] / den[0], [1.0], T)
    sampled = control.c2d(G, T, method="zoh")
    num_d = np.asarray(sampled.num[0][0], dtype=float)
    den_d = np.asarray(sampled.den[0][0], dtype=float)
    np0, ps = _roots(den)
    pd = np.concatenate([np.ones(np0), np.exp(ps * T)])
    return control.tf(num_d / den_d[0], _real_poly(pd), T)


def discretize_controller(G: control.TransferFunction, T: float, method: str = "tustin", *,
                          prewarp_omega: float | None = None) -> control.TransferFunction:
    """Discretize a continuous SISO controller with sample time ``T``.

    Parameters
    ----------
    G : control.TransferFunction
        Continuous (``dt = 0``), proper, SISO controller.
    T : float
        Sample time in seconds, finite and > 0.
    method : {"tustin", "tustin_prewarp", "matched", "zoh"}
        ``"zoh"``: exact zero-order hold; ``"tustin"``: bilinear;
        ``"tustin_prewarp"``: bilinear exact at ``prewarp_omega``;
        ``"matched"``: matched pole-zero, one zero at infinity kept, the
        others at ``z = -1``, gain matched as ``omega -> 0`` (``G_d(1) = G(0)``
        without poles or zeros at ``s = 0``). Details in
        :mod:`qftopt.discretize`.
    prewarp_omega : float, optional
        Frequency in rad/s, in ``(0, pi/T)``, at which ``"tustin_prewarp"``
        matches ``G`` exactly; required by that method, refused by the others.

    Returns
    -------
    control.TransferFunction
        ``G_d(z)`` with ``dt = T`` and a monic denominator.

    Raises
    ------
    InputError
        ``G`` not a continuous proper SISO ``control.TransferFunction``, ``T``
        not finite and > 0, an unknown method, a bad or missing
        ``prewarp_omega``, or (bilinear methods) a pole of ``G`` at
        ``s = 2/T`` (resp. ``omega/tan(omega T/2)``).

    Examples
    --------
    >>> import control
    >>> import qftopt as qft
    >>> G = control.tf([2.0, 2.0], [1.0, 0.0])          # PI: 2 (s + 1)/s
    >>> Gd = qft.discretize_controller(G, 0.1, "tustin")
    >>> Gd.dt
    0.1
    >>> [round(float(c), 6) for c in Gd.num[0][0]], [float(c) for c in Gd.den[0][0]]
    ([2.1, -1.9], [1.0, -1.0])
    """
    import control   # here, not at import: python-control imports matplotlib
    num, den = _check_controller(G)
    T = _check_sample_time(T)
    w = _check_method(method, prewarp_omega, T)
    if method == "tustin":
        return _bilinear(num, den, 2.0 / T, T)
    if method == "tustin_prewarp":
        return _bilinear(num, den, w / math.tan(w * T / 2.0), T)
    if method == "matched":
        return _matched(num, den, T)
    return _zoh(control.tf(num, den), den, T)


def noise_rms_gain(G: Any) -> float:
    """Sensor-noise RMS gain of a discrete transfer function: its H2 norm in discrete time.

    .. math::

        \\|G\\|_2 = \\sqrt{\\frac{1}{\\pi} \\int_0^\\pi |G(e^{j\\theta})|^2 \\, d\\theta},

    the RMS of the output when the input is unit-variance white noise at the sample rate (e.g. the
    controller's output, or the plant input through ``G S``, from sensor noise). Computed exactly:
    ``D^2 + C P C^T`` of a state-space realization ``(A, B, C, D)`` with ``P`` the solution of the
    discrete Lyapunov equation ``P = A P A^T + B B^T`` (Parseval: the sum of the squared impulse
    response; the Lyapunov equation solved by the bilinear method). A pole outside the unit circle is first reflected to ``1 / conj(p)`` (the factor
    ``z - p`` has the magnitude of ``1 - conj(p) z`` on the unit circle), so the value is the
    integral above for any ``G`` without a pole on the unit circle; a pole on it (an integrator)
    gives ``inf``.

    Parameters
    ----------
    G : control.TransferFunction or float
        Discrete (``dt > 0``), causal, SISO; a number is a constant gain.

    Returns
    -------
    float

    Raises
    ------
    InputError
        ``G`` continuous, non-causal or not SISO.

    Examples
    --------
    >>> import control
    >>> round(noise_rms_gain(control.tf([1.0], [1.0, -0.5], 0.1)), 6)     # sqrt(1 + 0.25 + ...) = sqrt(4/3)
    1.154701
    >>> noise_rms_gain(control.tf([1.0], [1.0, -1.0], 0.1))                 # an integrator
    inf
    """
    import control
    import scipy.linalg
    import scipy.signal

    if isinstance(G, (int, float, np.integer, np.floating)) and not isinstance(G, bool):
        return abs(float(G))
    if not isinstance(G, control.TransferFunction) or G.ninputs != 1 or G.noutputs != 1:
        raise InputError(f"noise_rms_gain: G must be a SISO control.TransferFunction, got {type(G).__name__}")
    dt = G.dt
    if dt is None or dt is True or not dt:
        raise InputError("noise_rms_gain: G is continuous; the noise RMS gain is defined for a discrete G "
                         "(discretize it first: qft.discretize_controller)")
    num = np.trim_zeros(np.asarray(G.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(G.den[0][0], float), "f")
    if num.size == 0:
        return 0.0
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))) or den.size == 0:
        raise InputError("noise_rms_gain: G has non-finite or zero coefficients")
    if num.size > den.size:
        raise InputError(f"noise_rms_gain: G is not causal (numerator degree {num.size - 1} > denominator "
                         f"degree {den.size - 1})")
    if den.size == 1:
        return abs(float(num[0] / den[0]))
    poles = np.roots(den)
    mag = np.abs(poles)
    if np.any(np.abs(mag - 1.0) <= 1e-10):
        return math.inf
    out = mag > 1.0
    if np.any(out):
        # |z - p| = |1 - conj(p) z| = |conj(p)| |z - 1/conj(p)| on |z| = 1
        lead = den[0] * float(np.prod(np.abs(poles[out])))
        refl = np.where(out, 1.0 / np.conj(np.where(out, poles, 1.0)), poles)
        den = lead * np.real(np.poly(refl))
    A, B, C, D = scipy.signal.tf2ss(num, den)
    # the bilinear method (to a continuous Lyapunov equation): the direct Kronecker solve loses ~1e-7
    # relative for lightly damped poles near the unit circle (measured: |p| = 0.995, 1.2e-7; bilinear 7e-12)
    P = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T, method="bilinear")
    h2 = float((C @ P @ C.T).item() + D.item() ** 2)
    return math.sqrt(max(h2, 0.0))
