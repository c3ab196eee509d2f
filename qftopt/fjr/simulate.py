"""Nonlinear closed-loop simulation of the flexible-joint robot (FJR).

The robot (true parameters) is closed by the composite law
``u = u_f + u0 + eps u1`` of :mod:`qftopt.fjr.model` (nominal parameters),
with the slow controller ``G(s)`` acting on ``r_f - q1`` and the
prefilter ``F(s)`` producing ``r_f`` from the reference ``r`` (the reported
tracking error ``FJRSimulation.e`` is ``r - q1``, against the raw reference)::

    r --F--> r_f --(+)--> e --G--> u0 --[composite law]--> u --> robot --> q1
                    ^-                                                     |
                    +------------------------------------------------------+

The closed-loop right-hand side is written once as a CasADi expression;
it is integrated by SUNDIALS CVODES through CasADi (default) or by SciPy's
``solve_ivp`` (``Radau``, ``BDF``, ``LSODA``, ...) with the CasADi-generated
Jacobian. See ``docs/fjr.md`` for the conventions and the measurements that
chose the defaults.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import control
import numpy as np
from numpy.typing import ArrayLike

from qftopt._results import compact_repr
from qftopt.exceptions import InputError, SimulationError
from qftopt.fjr.model import (Convention, FJRParameters, Sensing, _check_convention, _check_sensing,
                               _law, _manifold, sensing_gain)

__all__ = [
    "Realization",
    "realize",
    "FJRSimulation",
    "StepInfo",
    "OpenLoopSimulation",
    "MonteCarloResult",
    "simulate",
    "simulate_sampled",
    "simulate_rigid",
    "simulate_open_loop",
    "monte_carlo",
    "DEFAULT_T_FINAL",
    "DEFAULT_RTOL",
    "DEFAULT_ATOL",
    "DEFAULT_METHOD",
    "DERIVATIVES",
]

#: Default horizon (s) of the Table-1 metrics. The paper does not state it; for a
#: steady sinusoidal error of amplitude a, ``||e||_2 = a sqrt(T/2)``, and the
#: paper's QFT(F3) row (0.507 / 0.323) gives T ~ 5 s.
DEFAULT_T_FINAL = 5.0
#: Default relative / absolute tolerances (see docs/fjr.md for the measurement).
DEFAULT_RTOL = 1e-10
DEFAULT_ATOL = 1e-10
# The open-loop robot is cheap and not stiff: it keeps tighter defaults
# (energy conservation to 1e-6 needs them).
OPEN_LOOP_RTOL = 1e-10
OPEN_LOOP_ATOL = 1e-12
#: Default integrator: SUNDIALS CVODES (BDF, Newton, dense LU) through CasADi.
DEFAULT_METHOD = "cvodes"

_SCIPY_METHODS = ("Radau", "BDF", "LSODA", "RK45", "DOP853", "RK23")
_METHODS = ("cvodes", "idas") + _SCIPY_METHODS

Reference = Literal["step", "sin8"] | Callable[..., Any]


# ---------------------------------------------------------------------------
# State-space realization
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Realization:
    """A SISO state-space realization ``x' = A x + B w, y = C x + D w``.

    Attributes
    ----------
    A : numpy.ndarray, shape (n, n)
    B : numpy.ndarray, shape (n,)
    C : numpy.ndarray, shape (n,)
    D : float
    form : str
        How it was built (``"cascade"``, ``"tf2ss"``, ``"gain"``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    form: str = "cascade"

    @property
    def order(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    def markov(self, n: int) -> np.ndarray:
        """The first ``n`` Markov parameters ``C A^i B`` (``i = 0..n-1``).

        Examples
        --------
        >>> R = realize(control.tf([1.0], [1.0, 2.0]))
        >>> R.markov(2).tolist()
        [1.0, -2.0]
        """
        out = np.zeros(n)
        v = self.B.copy()
        for i in range(n):
            out[i] = self.C @ v if self.order else 0.0
            v = self.A @ v if self.order else v
        return out

    def frequency_response(self, omega: ArrayLike) -> np.ndarray:
        """Complex response ``C (j omega I - A)^{-1} B + D``.

        Examples
        --------
        >>> R = realize(control.tf([1.0], [1.0, 1.0]))
        >>> complex(np.round(R.frequency_response([1.0])[0], 12))
        (0.5-0.5j)
        """
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        if self.order == 0:
            return np.full(omega.shape, complex(self.D))
        eye = np.eye(self.order)
        return np.array([self.C @ np.linalg.solve(1j * w * eye - self.A, self.B) + self.D
                         for w in omega])

    def to_statespace(self) -> control.StateSpace:
        """As a :class:`control.StateSpace`.

        Examples
        --------
        >>> realize(control.tf([2.0], [1.0, 3.0])).to_statespace().nstates
        1
        """
        n = self.order
        return control.ss(self.A.reshape(n, n), self.B.reshape(n, 1),
                          self.C.reshape(1, n), [[self.D]])


def _as_tf(sys: Any, what: str) -> control.TransferFunction | float:
    """Validate a controller / prefilter argument: a SISO TF or a real gain."""
    if sys is None:
        return 1.0
    if isinstance(sys, (int, float, np.floating, np.integer)) and not isinstance(sys, bool):
        g = float(sys)
        if not math.isfinite(g):
            raise InputError(f"{what} gain must be finite, got {sys!r}")
        return g
    if isinstance(sys, control.StateSpace):
        sys = control.ss2tf(sys)
    if not isinstance(sys, control.TransferFunction):
        raise InputError(
            f"{what} must be a control.TransferFunction, a real gain or None, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise InputError(f"{what} must be SISO")
    if not sys.isctime():
        raise InputError(f"{what} must be a continuous-time transfer function")
    num = np.atleast_1d(np.trim_zeros(np.asarray(sys.num[0][0], dtype=float), "f"))
    den = np.atleast_1d(np.trim_zeros(np.asarray(sys.den[0][0], dtype=float), "f"))
    if den.size == 0 or not np.all(np.isfinite(den)) or not np.all(np.isfinite(num)):
        raise InputError(f"{what} has a zero or non-finite denominator/numerator")
    if num.size > den.size:
        raise InputError(f"{what} must be proper (numerator degree {num.size - 1} "
                         f"> denominator degree {den.size - 1})")
    return sys


def _is_discrete(sys: Any) -> bool:
    """Whether ``sys`` is a discrete-time python-control system (``dt`` a number > 0 or True)."""
    if not isinstance(sys, (control.TransferFunction, control.StateSpace)):
        return False
    return sys.dt is not None and sys.dt is not False and (sys.dt is True or sys.dt != 0)


def _pairs(roots: np.ndarray, tol: float = 1e-9) -> tuple[list[float], list[complex]]:
    """Split roots into real ones and complex ones with positive imaginary part."""
    reals: list[float] = []
    cplx: list[complex] = []
    for r in roots:
        if abs(r.imag) <= tol * max(1.0, abs(r)):
            reals.append(float(r.real))
        elif r.imag > 0:
            cplx.append(complex(r))
    return reals, cplx


def realize(sys: control.TransferFunction | float | None, *,
            form: Literal["cascade", "tf2ss"] = "cascade") -> Realization:
    """Well-scaled state-space realization of a proper SISO transfer function.

    ``form="cascade"`` (default) writes the transfer function as a gain times
    a series of first-order (real poles) and second-order (complex pairs)
    sections, each normalized to unit DC gain (or unit gain at its corner
    frequency when it has a root at ``s = 0``) and realized with a scaled
    state, so that every state has the magnitude of the signal entering the
    controller (``e``) and the overall gain sits in the output map. This
    avoids the companion form's large coefficients (the paper's G(s) has
    ``den(0) ~ 1e6`` and a gain ~ 3e6) and handles repeated poles such as
    ``(s + 100)^4``. ``form="tf2ss"`` uses :func:`control.tf2ss` (for
    comparison).

    Parameters
    ----------
    sys : control.TransferFunction, float or None
        Proper SISO transfer function, or a static gain (``None`` means 1).
    form : {"cascade", "tf2ss"}

    Returns
    -------
    Realization

    Raises
    ------
    InputError
        If ``sys`` is not proper, not SISO or not continuous-time.

    Examples
    --------
    >>> G = control.tf([2.0, 2.0], [1.0, 3.0, 2.0])
    >>> R = realize(G)
    >>> R.order, bool(np.allclose(R.frequency_response([0.5]), G(0.5j)))
    (2, True)
    """
    sys = _as_tf(sys, "system")
    if isinstance(sys, float):
        return Realization(np.zeros((0, 0)), np.zeros(0), np.zeros(0), sys, "gain")
    num = np.trim_zeros(np.asarray(sys.num[0][0], dtype=float), "f")
    den = np.trim_zeros(np.asarray(sys.den[0][0], dtype=float), "f")
    if num.size == 0:
        return Realization(np.zeros((0, 0)), np.zeros(0), np.zeros(0), 0.0, "gain")
    if den.size == 1:
        return Realization(np.zeros((0, 0)), np.zeros(0), np.zeros(0),
                           float(num[-1] / den[0]), "gain")
    if form == "tf2ss":
        ss = control.tf2ss(sys)
        return Realization(np.asarray(ss.A, float), np.asarray(ss.B, float).ravel(),
                           np.asarray(ss.C, float).ravel(), float(np.asarray(ss.D)[0, 0]),
                           "tf2ss")
    if form != "cascade":
        raise InputError(f"form must be 'cascade' or 'tf2ss', got {form!r}")
    gain = num[0] / den[0]
    zr, zc = _pairs(np.roots(num))
    pr, pc = _pairs(np.roots(den))
    mags = [abs(x) for x in zr + pr if x != 0] + [abs(x) for x in zc + pc]
    w_s = float(np.exp(np.mean(np.log(mags)))) if mags else 1.0
    # sections: list of (numerator poly (high first), denominator poly (monic, high first))
    sections: list[tuple[np.ndarray, np.ndarray]] = []
    pr = sorted(pr, key=abs)
    zr = sorted(zr, key=abs)
    # complex zero pairs need two poles each
    for zz in sorted(zc, key=abs):
        nz = np.array([1.0, -2 * zz.real, abs(zz) ** 2])
        if pc:
            pp = pc.pop(0)
            dz = np.array([1.0, -2 * pp.real, abs(pp) ** 2])
        else:
            a, b = pr.pop(0), pr.pop(0)
            dz = np.array([1.0, -(a + b), a * b])
        sections.append((nz, dz))
    for pp in sorted(pc, key=abs):
        dz = np.array([1.0, -2 * pp.real, abs(pp) ** 2])
        nz = np.array([1.0])
        for _ in range(2):
            if zr:
                nz = np.polymul(nz, [1.0, -zr.pop(0)])
        sections.append((nz, dz))
    for pp in pr:
        nz = np.array([1.0, -zr.pop(0)]) if zr else np.array([1.0])
        sections.append((nz, np.array([1.0, -pp])))
    if zr:  # cannot happen for a proper TF
        raise InputError("internal error: unassigned zeros in cascade realization")

    A = np.zeros((0, 0))
    B = np.zeros(0)
    C = np.zeros(0)
    D = 1.0
    rest = gain
    for nz, dz in sections:
        # normalize the section to unit DC gain (or unit gain at its corner)
        if abs(np.polyval(nz, 0.0)) > 0 and abs(np.polyval(dz, 0.0)) > 0:
            scale = np.polyval(dz, 0.0) / np.polyval(nz, 0.0)
        else:
            wc = abs(dz[-1]) ** (1.0 / (dz.size - 1)) if dz[-1] != 0 else w_s
            scale = abs(np.polyval(dz, 1j * wc)) / abs(np.polyval(nz, 1j * wc))
        nz = nz * scale
        rest /= scale
        Ai, Bi, Ci, Di = _section(nz, dz, w_s)
        # series connection: previous output feeds this section
        n1, n2 = A.shape[0], Ai.shape[0]
        An = np.zeros((n1 + n2, n1 + n2))
        An[:n1, :n1] = A
        An[n1:, :n1] = np.outer(Bi, C)
        An[n1:, n1:] = Ai
        A = An
        B = np.concatenate([B, Bi * D])
        C = np.concatenate([Di * C, Ci])
        D = Di * D
    return Realization(A, B, C * rest, float(D * rest), "cascade")


def _section(nz: np.ndarray, dz: np.ndarray, w_s: float) -> tuple[np.ndarray, ...]:
    """Scaled realization of one first- or second-order section ``nz/dz`` (dz monic)."""
    if dz.size == 2:
        a0 = dz[1]
        b = np.concatenate([np.zeros(2 - nz.size), nz])  # b1 s + b0
        w = abs(a0) if a0 != 0 else w_s
        A = np.array([[-a0]])
        B = np.array([w])
        C = np.array([(b[1] - b[0] * a0) / w])
        return A, B, C, float(b[0])
    a1, a0 = dz[1], dz[2]
    b = np.concatenate([np.zeros(3 - nz.size), nz])  # b2 s^2 + b1 s + b0
    wn = math.sqrt(a0) if a0 > 0 else w_s
    A = np.array([[0.0, wn], [-a0 / wn, -a1]])
    B = np.array([0.0, wn])
    C = np.array([(b[2] - b[0] * a0) / wn**2, (b[1] - b[0] * a1) / wn])
    return A, B, C, float(b[0])


# ---------------------------------------------------------------------------
# References
# ---------------------------------------------------------------------------

def _reference_expr(reference: Reference, t_expr: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX] | None:
    """Symbolic (r, r', r'') of a reference at time ``t_expr``, or None if a
    callable cannot be traced by CasADi."""
    import casadi as ca  # the CVODES integrator and its symbolic model

    if isinstance(reference, str):
        if reference == "step":
            return ca.SX(1.0), ca.SX(0.0), ca.SX(0.0)
        if reference == "sin8":
            return ca.sin(8 * t_expr), 8 * ca.cos(8 * t_expr), -64 * ca.sin(8 * t_expr)
        raise InputError(f"reference must be 'step', 'sin8' or a callable, got {reference!r}")
    if not callable(reference):
        raise InputError(f"reference must be 'step', 'sin8' or a callable, got {reference!r}")
    t = ca.SX.sym("t_ref")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out = reference(t)
        vals = [v if isinstance(v, ca.SX) else ca.SX(v) for v in out]
    except Exception:  # noqa: BLE001 - any failure means "not traceable"
        return None
    if len(vals) != 3:
        raise InputError("reference(t) must return a 3-tuple (r, dr/dt, d2r/dt2)")
    # check the trace against numeric evaluation: e.g. np.asarray(t, float) on a
    # symbol "succeeds" with NaN
    try:
        probe = ca.Function("ref_probe", [t], [ca.vertcat(*vals)])
        ts = np.array([0.0, 0.1, 0.37, 1.3])
        traced = np.hstack([np.asarray(probe(tk)) for tk in ts])
        numeric = _reference_numeric(reference, ts)
    except Exception:  # noqa: BLE001
        return None
    if traced.shape != numeric.shape or not np.allclose(traced, numeric, rtol=1e-9,
                                                        atol=1e-12):
        return None
    return tuple(ca.substitute(v, t, t_expr) for v in vals)  # type: ignore[return-value]


def _reference_numeric(reference: Reference, t: np.ndarray) -> np.ndarray:
    """Numeric (3, n) array of (r, r', r'') on the grid t."""
    if isinstance(reference, str):
        if reference == "step":
            return np.vstack([np.ones_like(t), np.zeros_like(t), np.zeros_like(t)])
        return np.vstack([np.sin(8 * t), 8 * np.cos(8 * t), -64 * np.sin(8 * t)])
    out = [np.broadcast_to(np.asarray(v, dtype=float), t.shape) for v in reference(t)]
    if len(out) != 3:
        raise InputError("reference(t) must return a 3-tuple (r, dr/dt, d2r/dt2)")
    arr = np.vstack(out)
    if not np.all(np.isfinite(arr)):
        raise InputError("reference(t) returned non-finite values")
    return arr


# ---------------------------------------------------------------------------
# Closed-loop model
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class _Loop:
    """The CasADi closed-loop model: state layout and functions."""

    n_robot: int
    n_c: int
    n_f: int
    rhs: ca.Function      # (x, t, ref[3]) -> xdot
    jac: ca.Function      # (x, t, ref[3]) -> d xdot / dx
    out: ca.Function      # (x, t, ref[3]) -> [q1, u, u0, r_f, eta, eps_u1, u_f, z, q2]
    x0: np.ndarray
    coordinates: str

    @property
    def n(self) -> int:
        return self.n_robot + self.n_c + self.n_f


def _build_loop(Rc: Realization, Rf: Realization, params: FJRParameters,
                nominal: FJRParameters, convention: Convention, kp: float, kd: float,
                rigid: bool, initial: str, ref0: np.ndarray,
                coordinates: str = "manifold", acceleration: str = "true",
                corrective: bool = True, sensing: str = "torque") -> _Loop:
    """Closed-loop right-hand side.

    Robot coordinates (full model): ``coordinates="physical"`` integrates
    ``(q1, q1', q2, q2')``; ``coordinates="manifold"`` integrates
    ``(q1, q1', eta, eta')`` with ``eta = z - h0_hat(q1, u0)`` (the controller's
    manifold). The change of variables is exact (``z = eta + h0_hat``,
    ``q2 = q1 - z/k``); it removes the gains ~6e10 that the composite law puts
    between the controller states and ``q2''`` in physical coordinates, which
    make the Newton matrix of the implicit integrator ill-conditioned (CVODES
    then needs ~1e-6 s steps with the paper's G and F2). Without the
    corrective term (``corrective=False``) the roles swap: the manifold
    coordinates carry the uncancelled ``h0''`` and the physical ones are
    better; ``"auto"`` picks accordingly.

    ``sensing="encoders"``: the law sees ``z_hat = rho z``, ``rho = k_hat/k``
    (:func:`qftopt.fjr.model.sensing_gain`), instead of the true ``z``; the
    manifold coordinates keep the *true* ``eta = z - h0_hat``.
    """
    import casadi as ca  # the CVODES integrator and its symbolic model

    sensing = _check_sensing(sensing)

    if coordinates == "auto":
        coordinates = "manifold" if corrective else "physical"
    if acceleration not in ("model", "true"):
        raise InputError(f"acceleration must be 'model' or 'true', got {acceleration!r}")
    if coordinates not in ("manifold", "physical"):
        raise InputError(
            f"coordinates must be 'auto', 'manifold' or 'physical', got {coordinates!r}")
    nr = 2 if rigid else 4
    nc, nf = Rc.order, Rf.order
    x = ca.SX.sym("x", nr + nc + nf)
    t = ca.SX.sym("t")
    ref = ca.SX.sym("ref", 3)
    xr = x[:nr]
    xc = x[nr:nr + nc]
    xf = x[nr + nc:]
    r, dr, ddr = ref[0], ref[1], ref[2]

    def dot(vec: np.ndarray, sym: ca.SX) -> ca.SX:
        return ca.mtimes(ca.DM(vec.reshape(1, -1)), sym)

    def matvec(mat: np.ndarray, sym: ca.SX) -> ca.SX:
        return ca.mtimes(ca.DM(mat), sym)

    # Derivatives are evaluated in nested form, x' = A x + B w, x'' = A x' + B w',
    # y' = C x' + D w', y'' = C x'' + D w'' (the expanded C A^2 x + C A B w + ...
    # adds large terms that cancel).
    if nf:
        dxf = matvec(Rf.A, xf) + ca.DM(Rf.B) * r
        ddxf = matvec(Rf.A, dxf) + ca.DM(Rf.B) * dr
        rf = dot(Rf.C, xf) + Rf.D * r
        drf = dot(Rf.C, dxf) + Rf.D * dr
        ddrf = dot(Rf.C, ddxf) + Rf.D * ddr
    else:
        rf, drf, ddrf = Rf.D * r, Rf.D * dr, Rf.D * ddr
        dxf = ca.SX(0, 1)

    q, dq = xr[0], xr[1]
    e = rf - q
    de = drf - dq
    if nc:
        dxc = matvec(Rc.A, xc) + ca.DM(Rc.B) * e
        ddxc_e = matvec(Rc.A, dxc) + ca.DM(Rc.B) * de      # x_c'' (exact, no q'' needed)
        u0 = dot(Rc.C, xc) + Rc.D * e
        du0 = dot(Rc.C, dxc) + Rc.D * de
        Cddx = dot(Rc.C, ddxc_e)
    else:
        dxc = ca.SX(0, 1)
        u0, du0, Cddx = Rc.D * e, Rc.D * de, ca.SX(0.0)

    zero = ca.SX(0.0)
    if rigid:
        ddq = (u0 - params.mgl * ca.sin(q)) / (params.I + params.J)
        dxr = ca.vertcat(dq, ddq)
        outs = [q, u0, u0, rf, zero, zero, zero, zero, q]
    else:
        # controller's manifold and its first derivative (need only q, q', u0, u0')
        h0, dh0, _ = _manifold(nominal, q, dq, None, u0, du0, None, convention, ca.sin, ca.cos)
        if coordinates == "physical":
            q2, dq2 = xr[2], xr[3]
            z = params.k * (q - q2)            # measured spring torque (true k)
            dz = params.k * (dq - dq2)
        else:
            eta_s, deta_s = xr[2], xr[3]
            z = eta_s + h0
            dz = deta_s + dh0
            q2 = q - z / params.k
        # spring torque as the controller senses it: the true z (torque sensor), or
        # z_hat = k_hat (q1 - q2) = rho z from the link and motor encoders
        if sensing == "torque":
            z_s, dz_s = z, dz
        else:
            rho = sensing_gain(params, nominal, sensing)
            z_s, dz_s = rho * z, rho * dz
        # robot link acceleration (true parameters)
        ddq = -(params.mgl * ca.sin(q) + z) / params.I
        # controller: u0'' with the model acceleration q''_hat (nominal parameters),
        # or with the true q'' (ideal acceleration measurement / differentiation)
        if acceleration == "model":
            ddq_c = -nominal.A * z_s - (nominal.mgl / nominal.I) * ca.sin(q)
        else:
            ddq_c = ddq
        ddu0_hat = Cddx + Rc.D * (ddrf - ddq_c)
        law = _law(nominal, q, dq, z_s, dz_s, u0, du0, ddu0_hat, convention, kp, kd,
                   ca.sin, ca.cos, ddq=ddq_c, corrective=corrective)
        u = law["u"]
        ddq2 = (z + u) / params.J
        if coordinates == "physical":
            dxr = ca.vertcat(dq, ddq, dq2, ddq2)
        else:
            ddz = params.k * (ddq - ddq2)
            ddu0_true = Cddx + Rc.D * (ddrf - ddq)
            _, _, ddh0_true = _manifold(nominal, q, dq, ddq, u0, du0, ddu0_true, convention,
                                        ca.sin, ca.cos)
            dxr = ca.vertcat(dq, ddq, deta_s, ddz - ddh0_true)
        outs = [q, u, u0, rf, law["eta"], law["eps_u1"], law["u_f"], z, q2]
    xdot = ca.vertcat(dxr, dxc, dxf)
    rhs = ca.Function("rhs", [x, t, ref], [xdot])
    jac = ca.Function("rhs_jac", [x, t, ref], [ca.jacobian(xdot, x)])
    out = ca.Function("out", [x, t, ref], [ca.vertcat(*outs)])

    x0 = np.zeros(nr + nc + nf)
    if not rigid:
        hfun = ca.Function("h", [x, t, ref], [h0, dh0])
        h, dh = (float(v) for v in hfun(x0, 0.0, ref0))
        if initial == "rest":
            if coordinates == "manifold":       # z = z' = 0  <=>  eta = -h0, eta' = -h0'
                x0[2], x0[3] = -h, -dh
        elif sensing == "torque":               # on the manifold: z = h0, z' = h0'
            if coordinates == "physical":
                x0[2], x0[3] = -h / params.k, -dh / params.k
        else:                                   # the sensed z_hat = rho z on the manifold:
            rho = sensing_gain(params, nominal, sensing)   # z = h0/rho, q2 = -h0/k_hat
            if coordinates == "physical":
                x0[2], x0[3] = -h / (rho * params.k), -dh / (rho * params.k)
            else:
                x0[2], x0[3] = h / rho - h, dh / rho - dh
    return _Loop(nr, nc, nf, rhs, jac, out, x0, coordinates)


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class StepInfo:
    """Step-response characteristics of ``q1`` (towards a final value ``y_final``).

    Attributes
    ----------
    rise_time : float
        10 % -> 90 % rise time (s); ``inf`` if 90 % is never reached.
    settling_time : float
        Time after which ``|q1 - y_final| <= 2 % |y_final|`` (s).
    overshoot : float
        Percent overshoot ``100 (max q1 - y_final)/|y_final|`` (>= 0).
    peak : float
        ``max q1``.
    peak_time : float
        Time of the peak (s).
    y_final : float
        The final value used (the reference's final value by default).
    """

    rise_time: float
    settling_time: float
    overshoot: float
    peak: float
    peak_time: float
    y_final: float


@dataclass(frozen=True)
class FJRSimulation:
    """Result of a closed-loop FJR simulation.

    Attributes
    ----------
    t : numpy.ndarray
        Time grid (s): uniform 1 ms steps plus a logarithmic refinement on
        ``(0, 10 ms]`` so that the initial torque peaks are resolved.
    q1 : numpy.ndarray
        Link angle (rad).
    q2 : numpy.ndarray
        Motor angle (rad) (equal to ``q1`` for the rigid model).
    u : numpy.ndarray
        Total motor torque ``u_f + u0 + eps u1`` (N m); for the rigid model
        :func:`simulate_rigid`, ``u = u0``.
    u0 : numpy.ndarray
        Slow (QFT) control.
    r : numpy.ndarray
        Raw reference ``r(t)`` (before the prefilter).
    r_f : numpy.ndarray
        Prefiltered reference ``F r``.
    e : numpy.ndarray
        Tracking error ``r - q1`` against the RAW reference (Table 1 of the
        paper compares ``q1`` with ``sin(8t)`` itself).
    eta, eps_u1, u_f, z : numpy.ndarray
        Deviation from the manifold as the controller sees it (``z_s - h0``,
        ``z_s`` the sensed spring torque), corrective term, fast PD and the
        true spring torque ``k (q1 - q2)`` (zeros for the rigid model).
    states : numpy.ndarray, shape (n_states, n_t)
        Integrated closed-loop state: robot (``q1, q1', eta, eta'`` for
        ``coordinates="manifold"``, ``q1, q1', q2, q2'`` for ``"physical"``,
        ``q, q'`` for the rigid model), then the controller's and the
        prefilter's states (:func:`realize`).
    e2_quadrature : float
        ``sqrt(int_0^T e^2 dt)`` integrated by the ODE solver (a quadrature
        state), independent of the output grid.
    params, nominal : FJRParameters
        True robot parameters and the controller's (nominal) ones.
    method : str
    rtol, atol : float
    initial : str
    convention : str
    reference : str
    coordinates : str
        Robot coordinates used by the integrator.
    acceleration : str
        ``"model"`` or ``"true"`` (see :func:`simulate`).
    corrective : bool
        Whether the corrective term ``eps u1`` was applied.
    sensing : str
        ``"torque"`` or ``"encoders"`` (see :func:`simulate`; ``"torque"`` for the rigid model).
    stats : dict
        Integrator statistics (``wall_s``, ``n_steps`` or ``nfev`` ...).
    sample_time : float or None
        ``None`` for a continuous slow controller; the sample time ``T`` (s)
        of a discrete one (:func:`simulate_sampled`). Then ``t`` holds every
        sampling instant ``kT`` twice, the values just before and just after
        the controller's update (``u0``, ``u`` and, with
        ``derivatives="held"``, ``eta`` jump there), and ``states`` holds the
        robot's state followed by the held state of the discrete controller.
    derivatives : str or None
        How the composite law differentiates the held ``u0`` (sampled only):
        ``"impulsive"`` or ``"held"`` (see :func:`simulate_sampled`).
    """

    t: np.ndarray
    q1: np.ndarray
    q2: np.ndarray
    u: np.ndarray
    u0: np.ndarray
    r: np.ndarray
    r_f: np.ndarray
    e: np.ndarray
    eta: np.ndarray
    eps_u1: np.ndarray
    u_f: np.ndarray
    z: np.ndarray
    states: np.ndarray
    e2_quadrature: float
    params: FJRParameters
    nominal: FJRParameters
    method: str
    rtol: float
    atol: float
    initial: str
    convention: str
    reference: str
    coordinates: str
    acceleration: str = "true"
    corrective: bool = True
    sensing: str = "torque"
    stats: dict = field(default_factory=dict)
    sample_time: float | None = None
    derivatives: str | None = None

    def metrics(self, t_final: float | None = None) -> dict[str, float]:
        """Table-1 norms over ``[0, t_final]`` (default: the whole horizon).

        ``e2 = sqrt(int_0^T e(t)^2 dt)`` (continuous L2 norm; the ODE
        quadrature when ``t_final`` is the horizon, else the trapezoidal
        rule on the output grid), ``e_inf = max |e|`` and ``u_inf = max |u|``
        on the output grid, with ``e = r - q1`` against the raw reference.

        Returns
        -------
        dict
            ``{"e2": float, "e_inf": float, "u_inf": float}``.

        Examples
        --------
        >>> import control
        >>> sim = simulate(control.tf([100.0], [1.0]), 1.0, "step", t_final=0.5)
        >>> sorted(sim.metrics())
        ['e2', 'e_inf', 'u_inf']
        """
        if t_final is None or t_final >= self.t[-1]:
            mask = slice(None)
            e2 = self.e2_quadrature
        else:
            if not (t_final > 0):
                raise InputError(f"t_final must be > 0, got {t_final!r}")
            mask = self.t <= t_final
            e2 = float(np.sqrt(np.trapezoid(self.e[mask] ** 2, self.t[mask])))
        return {"e2": float(e2), "e_inf": float(np.max(np.abs(self.e[mask]))),
                "u_inf": float(np.max(np.abs(self.u[mask])))}

    def step_info(self, y_final: float | None = None, *, settling: float = 0.02) -> StepInfo:
        """Rise time, settling time and overshoot of ``q1``.

        Parameters
        ----------
        y_final : float, optional
            Target value (default: the final raw reference value).
        settling : float
            Settling band, relative to ``|y_final|``.

        Returns
        -------
        StepInfo

        Examples
        --------
        >>> import control
        >>> sim = simulate(control.tf([100.0], [1.0]), 1.0, "step", t_final=1.0)
        >>> info = sim.step_info()
        >>> info.y_final
        1.0
        """
        yf = float(self.r[-1]) if y_final is None else float(y_final)
        if yf == 0 or not math.isfinite(yf):
            raise InputError(f"step_info needs a finite non-zero final value, got {yf!r}")
        y = self.q1 / yf
        t = self.t

        def first_cross(level: float) -> float:
            idx = np.nonzero(y >= level)[0]
            if idx.size == 0:
                return math.inf
            i = idx[0]
            if i == 0:
                return float(t[0])
            # linear interpolation between samples
            return float(t[i - 1] + (level - y[i - 1]) * (t[i] - t[i - 1]) / (y[i] - y[i - 1]))

        t90 = first_cross(0.9)
        rise = math.inf if math.isinf(t90) else t90 - first_cross(0.1)
        outside = np.nonzero(np.abs(y - 1.0) > settling)[0]
        if outside.size == 0:
            ts = float(t[0])
        elif outside[-1] == t.size - 1:
            ts = math.inf
        else:
            ts = float(t[outside[-1] + 1])
        ipk = int(np.argmax(self.q1 * np.sign(yf)))
        overshoot = max(0.0, 100.0 * float(y[ipk] - 1.0))
        return StepInfo(rise_time=rise, settling_time=ts, overshoot=overshoot,
                        peak=float(self.q1[ipk]), peak_time=float(t[ipk]), y_final=yf)


# ---------------------------------------------------------------------------
# Integration
# ---------------------------------------------------------------------------

def _time_grid(t_final: float, dt: float = 1e-3) -> np.ndarray:
    n = max(int(round(t_final / dt)), 1)
    uniform = np.linspace(0.0, t_final, n + 1)
    fine = np.geomspace(1e-7, min(1e-2, t_final), 200)
    return np.unique(np.concatenate([uniform, fine]))


def _check_tol(rtol: float, atol: float) -> tuple[float, float]:
    try:
        rtol, atol = float(rtol), float(atol)
    except (TypeError, ValueError):
        raise InputError("rtol and atol must be numbers") from None
    if not (0 < rtol < 1) or not (atol > 0) or not math.isfinite(atol):
        raise InputError(f"need 0 < rtol < 1 and atol > 0, got rtol={rtol!r}, atol={atol!r}")
    return rtol, atol


#: A closed loop whose link angle exceeds this (rad) is declared diverged.
_BLOWUP_RAD = 100.0
#: CVODES/IDAS integrate in segments of this length (s), checking for divergence.
_SEGMENT_S = 0.25


def _integrate(loop: _Loop, reference: Reference, t_grid: np.ndarray, rtol: float,
               atol: float, method: str, max_steps: int = 5_000,
               max_angle: float = _BLOWUP_RAD) -> tuple[np.ndarray, float, dict]:
    """Integrate the loop; returns states (n, nt), the quadrature int e^2 dt, stats.

    The quadrature ``int (r - q1)^2 dt`` is integrated alongside the state.
    SUNDIALS runs in segments of :data:`_SEGMENT_S` seconds (time offset as a
    parameter), so that a diverging loop is stopped and reported with the
    time at which it diverged; ``max_steps`` bounds the steps between two
    output times.
    """
    import casadi as ca  # the CVODES integrator and its symbolic model

    n = loop.n
    wall0 = time.perf_counter()
    if method in ("cvodes", "idas"):
        tau = ca.SX.sym("tau")
        t0s = ca.SX.sym("t0")
        ref_sym = _reference_expr(reference, t0s + tau)
        if ref_sym is None:
            raise InputError(
                "the reference callable could not be traced by CasADi (write it with "
                "numpy ufuncs or casadi functions), or use a SciPy method such as "
                "method='Radau'")
        x = ca.SX.sym("x", n)
        ref = ca.vertcat(*ref_sym)
        xdot = loop.rhs(x, t0s + tau, ref)
        q1 = loop.out(x, t0s + tau, ref)[0]
        dae = {"x": x, "t": tau, "p": t0s, "ode": xdot, "quad": (ref_sym[0] - q1) ** 2}
        opts = {"abstol": atol, "reltol": rtol, "max_num_steps": int(max_steps)}
        if method == "cvodes":
            opts["newton_scheme"] = "direct"
        cache: dict[tuple, ca.Function] = {}
        # segment boundaries: grid points closest to multiples of _SEGMENT_S
        marks = np.arange(_SEGMENT_S, t_grid[-1], _SEGMENT_S)
        cuts = np.unique(np.concatenate([[0], np.searchsorted(t_grid, marks),
                                         [t_grid.size - 1]]))
        cuts = cuts[cuts < t_grid.size]
        xs = [loop.x0.reshape(-1, 1)]
        xk = loop.x0
        quad = 0.0
        n_steps = nfev = 0
        for i0, i1 in zip(cuts[:-1], cuts[1:]):
            ts, te = float(t_grid[i0]), float(t_grid[i1])
            rel = t_grid[i0 + 1:i1 + 1] - ts
            key = tuple(np.round(rel, 12))
            if key not in cache:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    cache[key] = ca.integrator("F", method, dae, 0.0, rel, opts)
            F = cache[key]
            try:
                res = F(x0=xk, p=ts)
            except RuntimeError as exc:
                raise SimulationError(
                    f"{method} failed between t = {ts:g} s and t = {te:g} s: more than "
                    f"max_steps={max_steps} steps between two output times, or a "
                    f"convergence failure (an unstable closed loop, or tolerances too tight "
                    f"for the signal magnitudes). |q1| = {abs(xk[0]):.3g} rad at "
                    f"t = {ts:g} s") from exc
            seg = np.asarray(res["xf"])
            st = F.stats()
            n_steps += int(st.get("nsteps", 0))
            nfev += int(st.get("nfevals", 0))
            if not np.all(np.isfinite(seg)):
                raise SimulationError(f"non-finite state between t = {ts:g} s and {te:g} s")
            if np.max(np.abs(seg[0])) > max_angle:
                k = int(np.argmax(np.abs(seg[0]) > max_angle))
                raise SimulationError(
                    f"the closed loop diverged: |q1| > {max_angle:g} rad at "
                    f"t = {ts + rel[k]:.4g} s")
            xs.append(seg)
            quad += float(np.asarray(res["qf"])[0, -1])
            xk = seg[:, -1]
        xs = np.hstack(xs)
        stats = {"n_steps": n_steps, "nfev": nfev, "segments": int(cuts.size - 1)}
    elif method in _SCIPY_METHODS:
        from scipy.integrate import solve_ivp

        numeric_ref = _reference_numeric

        def f(tt: float, xx: np.ndarray) -> np.ndarray:
            rv = numeric_ref(reference, np.array([tt]))[:, 0]
            xdot = np.asarray(loop.rhs(xx[:n], tt, rv)).ravel()
            q1 = float(np.asarray(loop.out(xx[:n], tt, rv))[0, 0])
            return np.concatenate([xdot, [(rv[0] - q1) ** 2]])

        def jac(tt: float, xx: np.ndarray) -> np.ndarray:
            rv = numeric_ref(reference, np.array([tt]))[:, 0]
            J = np.zeros((n + 1, n + 1))
            J[:n, :n] = np.asarray(loop.jac(xx[:n], tt, rv))
            # d(e^2)/dx: e = r - q1, q1 = x[0]
            q1 = xx[0]
            J[n, 0] = -2.0 * (rv[0] - q1)
            return J

        def blowup(tt: float, xx: np.ndarray) -> float:
            return max_angle - abs(xx[0])

        blowup.terminal = True  # type: ignore[attr-defined]
        kwargs: dict[str, Any] = {"rtol": rtol, "atol": atol, "t_eval": t_grid,
                                  "events": blowup}
        if method in ("Radau", "BDF", "LSODA"):
            kwargs["jac"] = jac
        sol = solve_ivp(f, (float(t_grid[0]), float(t_grid[-1])),
                        np.concatenate([loop.x0, [0.0]]), method=method, **kwargs)
        if sol.status == 1:
            raise SimulationError(f"the closed loop diverged: |q1| > {max_angle:g} rad at "
                                  f"t = {sol.t_events[0][0]:.4g} s")
        if sol.status != 0:
            raise SimulationError(f"solve_ivp({method}) failed at t = {sol.t[-1]:.4g} s: "
                                  f"{sol.message}")
        xs = sol.y[:n]
        quad = float(sol.y[n, -1])
        stats = {"nfev": int(sol.nfev), "njev": int(sol.njev), "nlu": int(sol.nlu)}
    else:
        raise InputError(f"method must be one of {_METHODS}, got {method!r}")
    stats["wall_s"] = time.perf_counter() - wall0
    if not np.all(np.isfinite(xs)) or not math.isfinite(quad):
        raise SimulationError(f"{method}: the closed loop produced non-finite states "
                              "(unstable or blown up)")
    return xs, quad, stats


def _run(controller: Any, prefilter: Any, reference: Reference, *, params: FJRParameters,
         nominal: FJRParameters, t_final: float, rtol: float, atol: float, method: str,
         convention: Convention, initial: str, kp: float, kd: float, rigid: bool,
         realization: str, dt: float, coordinates: str = "auto",
         max_steps: int = 5_000, max_angle: float = _BLOWUP_RAD,
         acceleration: str = "true", corrective: bool = True,
         sensing: str = "torque") -> FJRSimulation:
    if not isinstance(params, FJRParameters) or not isinstance(nominal, FJRParameters):
        raise InputError("params and nominal must be FJRParameters")
    _check_convention(convention)
    _check_sensing(sensing)
    if initial not in ("rest", "manifold"):
        raise InputError(f"initial must be 'rest' or 'manifold', got {initial!r}")
    try:
        t_final = float(t_final)
    except (TypeError, ValueError):
        raise InputError(f"t_final must be a number, got {t_final!r}") from None
    if not (t_final > 0 and math.isfinite(t_final)):
        raise InputError(f"t_final must be finite and > 0, got {t_final!r}")
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt must be finite and > 0, got {dt!r}")
    rtol, atol = _check_tol(rtol, atol)
    if method not in _METHODS:
        raise InputError(f"method must be one of {_METHODS}, got {method!r}")
    for name, val in (("kp", kp), ("kd", kd)):
        try:
            ok = math.isfinite(float(val))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"{name} must be a finite number, got {val!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) \
            or max_steps < 1:
        raise InputError(f"max_steps must be a positive integer, got {max_steps!r}")
    if not (float(max_angle) > 0):
        raise InputError(f"max_angle must be > 0, got {max_angle!r}")
    if controller is None:
        raise InputError("controller must be given (a control.TransferFunction or a gain)")
    G = _as_tf(controller, "controller")
    F = _as_tf(prefilter, "prefilter")
    Rc = realize(G, form=realization)  # type: ignore[arg-type]
    Rf = realize(F, form=realization)  # type: ignore[arg-type]
    if isinstance(reference, str) and reference not in ("step", "sin8"):
        raise InputError(f"reference must be 'step', 'sin8' or a callable, got {reference!r}")
    if not isinstance(reference, str) and not callable(reference):
        raise InputError(f"reference must be 'step', 'sin8' or a callable, got {reference!r}")
    ref0 = _reference_numeric(reference, np.array([0.0]))[:, 0]
    loop = _build_loop(Rc, Rf, params, nominal, convention, float(kp), float(kd), rigid,
                       initial, ref0, coordinates, acceleration, bool(corrective), sensing)
    t_grid = _time_grid(t_final, dt)
    xs, quad, stats = _integrate(loop, reference, t_grid, rtol, atol, method,
                                 int(max_steps), float(max_angle))
    refs = _reference_numeric(reference, t_grid)
    outs = np.asarray(loop.out.map(t_grid.size)(xs, t_grid.reshape(1, -1), refs))
    q1, u, u0, r_f, eta, eps_u1, u_f, z, q2 = outs
    if not np.all(np.isfinite(outs)):
        raise SimulationError("non-finite outputs (torque) in the simulation")
    ref_name = reference if isinstance(reference, str) else getattr(reference, "__name__", "callable")
    return FJRSimulation(
        t=t_grid, q1=q1, q2=q2, u=u, u0=u0, r=refs[0], r_f=r_f, e=refs[0] - q1, eta=eta,
        eps_u1=eps_u1, u_f=u_f, z=z, states=xs, e2_quadrature=math.sqrt(max(quad, 0.0)),
        params=params, nominal=nominal, method=method, rtol=rtol, atol=atol,
        initial=initial if not rigid else "rest", convention=convention if not rigid else "rigid",
        reference=str(ref_name), coordinates=loop.coordinates if not rigid else "rigid",
        acceleration=acceleration, corrective=bool(corrective),
        sensing=sensing if not rigid else "torque", stats=stats)


def simulate(controller: control.TransferFunction | float,
             prefilter: control.TransferFunction | float | None = None,
             reference: Reference = "step", *,
             params: FJRParameters = FJRParameters(),
             nominal: FJRParameters = FJRParameters(),
             t_final: float = DEFAULT_T_FINAL, rtol: float = DEFAULT_RTOL,
             atol: float = DEFAULT_ATOL, method: str = DEFAULT_METHOD,
             convention: Convention = "derived",
             initial: Literal["rest", "manifold"] = "rest",
             kp: float = 1.0, kd: float = 1.0,
             realization: Literal["cascade", "tf2ss"] = "cascade",
             corrective: bool = True,
             coordinates: Literal["auto", "manifold", "physical"] = "auto",
             acceleration: Literal["model", "true"] = "true",
             dt: float = 1e-3, max_steps: int = 5_000,
             max_angle: float = _BLOWUP_RAD, sensing: Sensing = "torque",
             derivatives: Literal["impulsive", "held"] | None = None,
             points_per_sample: int | None = None) -> FJRSimulation:
    """Simulate the nonlinear FJR closed by the composite QFT control law.

    A discrete controller or prefilter (``dt = T > 0``) runs the sampled loop of
    :func:`simulate_sampled` (with ``derivatives`` and ``points_per_sample``; ``realization``
    is not used there); everything below is the continuous loop.

    Parameters
    ----------
    controller : control.TransferFunction or float
        Slow controller ``G(s)`` (proper), acting on ``e_f = r_f - q1``.
    prefilter : control.TransferFunction, float or None
        Prefilter ``F(s)`` (proper); a float is a pure gain, ``None`` is 1.
    reference : {"step", "sin8"} or callable
        ``"step"``: ``r = 1`` for ``t >= 0``; ``"sin8"``: ``r = sin(8 t)``.
        A callable ``reference(t) -> (r, dr/dt, d2r/dt2)`` must accept a
        numpy array ``t`` (and, for ``method="cvodes"``, a CasADi symbol:
        use numpy ufuncs such as ``np.sin``, which dispatch to CasADi; the
        trace is checked against numeric evaluation). The derivatives matter
        when the prefilter's relative degree is below 2 (then ``u0'`` and
        ``u0''`` involve ``r'`` and ``r''``).
    params : FJRParameters
        True robot parameters.
    nominal : FJRParameters
        Parameters the controller is built with (``h0``, ``u1`` and the model
        acceleration ``q''_hat = -A z - G(q)``). Default: the paper's nominal.
    t_final : float
        Horizon (s); default :data:`DEFAULT_T_FINAL` = 5 s.
    rtol, atol : float
        Integrator tolerances (defaults :data:`DEFAULT_RTOL` = 1e-10, :data:`DEFAULT_ATOL` = 1e-10).
    method : str
        ``"cvodes"`` (default; SUNDIALS through CasADi), ``"idas"``, or a
        :func:`scipy.integrate.solve_ivp` method (``"Radau"``, ``"BDF"``,
        ``"LSODA"``, ...).
    convention : {"derived", "printed"}
        Signs of ``h0`` and ``u1`` (see :mod:`qftopt.fjr.model`).
    initial : {"rest", "manifold"}
        ``"rest"``: robot at rest at ``q1 = q2 = 0``, controller and
        prefilter states zero (the physical start; any jump of the reference
        or of its derivative at ``t = 0`` is seen only through the values of
        ``r, r', r''`` for ``t >= 0``: impulses are not applied).
        ``"manifold"``: the motor state is set so that ``z(0) = h0(0)`` and
        ``z'(0) = h0'(0)`` (the state an ideal impulsive torque would create;
        this is what the linear transfer-function analysis assumes).
    kp, kd : float
        Fast PD gains (paper: 1, 1).
    realization : {"cascade", "tf2ss"}
        State-space realization of ``G`` and ``F`` (see :func:`realize`).
    acceleration : {"true", "model"}
        The link acceleration in ``u0''`` and ``G''(q)``: ``"true"``
        (default) uses the robot's actual ``q''`` (an ideal accelerometer,
        or what ideal differentiation blocks of a block-diagram
        implementation give): the law the LTI equivalents, and hence the
        QFT design, assume.  ``"model"`` uses ``q''_hat = -A z - G(q)`` with
        nominal parameters (``q''`` not measured); with the paper's
        biproper ``G`` it is not robust to the ±10 % box (``docs/fjr.md``,
        section 9).  They coincide when ``params == nominal``.
    corrective : bool
        Include the corrective term ``eps u1`` (default). ``False`` gives
        the zeroth-order composite law ``u = u_f + u0``, whose slow model is
        rigid only up to O(eps).
    coordinates : {"auto", "manifold", "physical"}
        Robot state integrated: ``(q1, q1', eta, eta')`` with ``eta = z -
        h0_hat`` (exact change of variables; far better conditioned with the
        corrective term) or the physical ``(q1, q1', q2, q2')`` (better
        without it). ``"auto"``: manifold if ``corrective`` else physical.
    dt : float
        Spacing (s) of the uniform part of the output grid.
    max_steps : int
        SUNDIALS: maximum number of steps between two output times.
    max_angle : float
        The simulation stops with :class:`SimulationError` when
        ``|q1| > max_angle`` (rad): a diverged (or physically meaningless)
        closed loop.
    sensing : {"torque", "encoders"}
        How the fast PD gets the spring torque. ``"torque"`` (default): a
        joint-torque sensor, the law sees the true ``z = k (q1 - q2)``.
        ``"encoders"``: link and motor encoders, the law forms
        ``z_hat = k_hat (q1 - q2) = (k_hat/k) z`` with the nominal
        stiffness (in ``eta = z_hat - h0`` and, with
        ``acceleration="model"``, in ``q''_hat``). ``initial="manifold"``
        then puts ``z_hat`` (what the PD sees) on ``h0``. Identical to
        ``"torque"`` when ``params.k == nominal.k``.

    Returns
    -------
    FJRSimulation

    Raises
    ------
    InputError
        Bad arguments.
    SimulationError
        Integrator failure or a blow-up (non-finite state).

    Examples
    --------
    >>> import control
    >>> G = control.tf([2889567.08 * 1, 2889567.08 * 105.93, 2889567.08 * 2538.459],
    ...                [1, 2438.2, 1074181.2])
    >>> sim = simulate(G, control.tf([0.9965e8], [1, 400, 6e4, 4e6, 1e8]), "sin8", t_final=1.0)
    >>> bool(sim.metrics()["e_inf"] < 0.4)
    True
    >>> soft = FJRParameters().perturbed(eps=0.1)        # true k = 90.9, the controller uses 100
    >>> enc = simulate(1000.0, 1.0, "step", params=soft, sensing="encoders", t_final=0.2)
    >>> enc.sensing
    'encoders'
    """
    if _is_discrete(controller) or _is_discrete(prefilter):
        return simulate_sampled(controller, prefilter, reference, params=params, nominal=nominal,
                                t_final=t_final, rtol=rtol, atol=atol, method=method,
                                convention=convention, initial=initial, kp=kp, kd=kd,
                                corrective=corrective, coordinates=coordinates,
                                acceleration=acceleration,
                                derivatives="impulsive" if derivatives is None else derivatives,
                                points_per_sample=points_per_sample, dt=dt, max_steps=max_steps,
                                max_angle=max_angle, sensing=sensing)
    if derivatives is not None or points_per_sample is not None:
        raise InputError("derivatives and points_per_sample are options of a sampled simulation: "
                         "give a discrete controller (dt = T > 0; qft.discretize_controller)")
    return _run(controller, prefilter, reference, params=params, nominal=nominal,
                t_final=t_final, rtol=rtol, atol=atol, method=method, convention=convention,
                initial=initial, kp=kp, kd=kd, rigid=False, realization=realization, dt=dt,
                coordinates=coordinates, max_steps=max_steps, max_angle=max_angle,
                acceleration=acceleration, corrective=corrective, sensing=sensing)


def simulate_rigid(controller: control.TransferFunction | float,
                   prefilter: control.TransferFunction | float | None = None,
                   reference: Reference = "step", *,
                   params: FJRParameters = FJRParameters(),
                   t_final: float = DEFAULT_T_FINAL, rtol: float = DEFAULT_RTOL,
                   atol: float = DEFAULT_ATOL, method: str = DEFAULT_METHOD,
                   realization: Literal["cascade", "tf2ss"] = "cascade",
                   dt: float = 1e-3) -> FJRSimulation:
    """Simulate the reduced (rigid) model ``(I + J) q'' + m g L sin q = u0``.

    The slow model of eq. (11) on the integral manifold, closed by
    ``u0 = G (F r - q)``; ``u = u0``. Same arguments as :func:`simulate`.

    Examples
    --------
    >>> import control
    >>> sim = simulate_rigid(control.tf([400.0, 400.0 * 2], [1.0, 40.0]), 1.0, "step",
    ...                      t_final=2.0)
    >>> sim.convention
    'rigid'
    """
    return _run(controller, prefilter, reference, params=params, nominal=params,
                t_final=t_final, rtol=rtol, atol=atol, method=method, convention="derived",
                initial="rest", kp=1.0, kd=1.0, rigid=True, realization=realization, dt=dt)


# ---------------------------------------------------------------------------
# Sampled slow controller
# ---------------------------------------------------------------------------

#: How the composite law differentiates the held slow control (see :func:`simulate_sampled`).
DERIVATIVES = ("impulsive", "differences", "held")
_SAMPLED_METHODS = ("cvodes", "idas")
#: Points per sampling period of the output grid are at least this many.
_MIN_POINTS_PER_SAMPLE = 4


def _discrete_tf(sys: Any, what: str) -> tuple[float | None, np.ndarray, np.ndarray]:
    """``(T, num, den)`` of a discrete SISO causal transfer function, or ``(None, [g], [1])`` of a gain.

    ``num`` and ``den`` are trimmed, ``den`` monic, ``num`` zero-padded on the left to the
    length of ``den``.
    """
    if sys is None:
        return None, np.ones(1), np.ones(1)
    if isinstance(sys, (int, float, np.floating, np.integer)) and not isinstance(sys, bool):
        g = float(sys)
        if not math.isfinite(g):
            raise InputError(f"{what} gain must be finite, got {sys!r}")
        return None, np.array([g]), np.ones(1)
    if isinstance(sys, control.StateSpace):
        sys = control.ss2tf(sys)
    if not isinstance(sys, control.TransferFunction):
        raise InputError(
            f"{what} must be a control.TransferFunction, a real gain or None, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise InputError(f"{what} must be SISO")
    from ..timebase import timebase_of

    T = timebase_of(sys)
    if T is None:
        raise InputError(f"{what} is continuous; a sampled simulation needs a discrete {what} "
                         "(dt = T > 0; qft.discretize_controller)")
    num = np.atleast_1d(np.trim_zeros(np.asarray(sys.num[0][0], dtype=float), "f"))
    den = np.atleast_1d(np.trim_zeros(np.asarray(sys.den[0][0], dtype=float), "f"))
    if den.size == 0 or not np.all(np.isfinite(den)) or not np.all(np.isfinite(num)):
        raise InputError(f"{what} has a zero or non-finite denominator/numerator")
    if num.size > den.size:
        raise InputError(f"{what} is not causal (numerator degree {num.size - 1} > denominator "
                         f"degree {den.size - 1} in z)")
    if num.size == 0:
        num = np.zeros(1)
    num = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    return float(T), num, den / den[0]


def _companion_z(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, ...]:
    """Controllable canonical form ``x[k+1] = A x[k] + B e[k]``, ``y[k] = C x[k] + D e[k]``.

    ``num``, ``den`` as returned by :func:`_discrete_tf` (same length, ``den`` monic).
    """
    n = den.size - 1
    A = np.zeros((n, n))
    if n:
        A[0] = -den[1:]
        A[np.arange(1, n), np.arange(n - 1)] = 1.0
    B = np.zeros(n)
    if n:
        B[0] = 1.0
    return A, B, num[1:] - num[0] * den[1:], float(num[0])


def _prefilter_samples(num: np.ndarray, den: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The discrete prefilter's output sequence for the input sequence ``r`` (zero initial state)."""
    from scipy.signal import lfilter

    return lfilter(num, den, r)


@dataclass(frozen=True)
class _SampledRobot:
    """The robot closed by the continuous part of the composite law, with the slow control held."""

    rhs: Any              # casadi Function (x[4], u0, u0', u0'') -> x'
    out: Any              # casadi Function (x[4], u0, u0', u0'') -> [q1, u, u0, eta, eps_u1, u_f, z, q2]
    manifold: Any         # casadi Function (x[4], u0, u0') -> [h0, h0']
    jump_impulsive: Any   # state jump per unit jump of u0 with impulsive derivatives
    jump_u: np.ndarray    # coordinate jump per unit jump of u0, the physical state continuous
    coordinates: str


def _sampled_robot(params: FJRParameters, nominal: FJRParameters, convention: Convention, kp: float,
                   kd: float, coordinates: str, acceleration: str, corrective: bool, sensing: str,
                   derivatives: str) -> _SampledRobot:
    """The robot and the continuous fast PD + corrective term, driven by a held ``u0`` (and ``u0', u0''``).

    The right-hand side is that of :func:`_build_loop` with the law's ``u0, u0', u0''`` free
    inputs instead of the continuous controller's outputs. The manifold coordinates are
    ``eta = z - h0(q, u0)`` and its time derivative ``eta' = z' - dh0/dq q'`` (the held ``u0``
    is constant between the instants, whatever ``u0'`` the law is fed). At an instant where
    ``u0`` jumps by ``Delta``:

    * the physical state is continuous (``"held"``, ``"differences"``); in manifold
      coordinates ``eta`` jumps by ``-dh0/du0 Delta`` (``jump_u``);
    * ``"impulsive"``: the law differentiates the staircase exactly, ``u0' = Delta delta``,
      ``u0'' = Delta delta'`` (zero between the instants). They enter only the last state
      equation, as ``x4' = f(x, u0) + a1 u0' + a2 u0''`` with ``x3' = x4`` (checked), ``a1,
      a2`` and ``c = df4/dx4`` constant (checked), hence the distributional jump
      ``x3 += a2 Delta``, ``x4 += (a1 + c a2) Delta`` (``jump_impulsive``; in manifold
      coordinates it includes the move of ``h0``).
    """
    import casadi as ca  # the CVODES integrator and its symbolic model

    if coordinates == "auto":
        coordinates = "manifold" if corrective else "physical"
    if acceleration not in ("model", "true"):
        raise InputError(f"acceleration must be 'model' or 'true', got {acceleration!r}")
    if coordinates not in ("manifold", "physical"):
        raise InputError(
            f"coordinates must be 'auto', 'manifold' or 'physical', got {coordinates!r}")
    x = ca.SX.sym("x", 4)
    u0 = ca.SX.sym("u0")
    du0 = ca.SX.sym("du0")            # the law's u0' and u0''
    ddu0 = ca.SX.sym("ddu0")
    du0c = ca.SX.sym("du0c")          # the time derivatives of the held u0 (0 between the instants)
    ddu0c = ca.SX.sym("ddu0c")
    q, dq = x[0], x[1]
    h0, dh0c, _ = _manifold(nominal, q, dq, None, u0, du0c, None, convention, ca.sin, ca.cos)
    if coordinates == "physical":
        q2, dq2 = x[2], x[3]
        z = params.k * (q - q2)
        dz = params.k * (dq - dq2)
    else:
        z = x[2] + h0
        dz = x[3] + dh0c
        q2 = q - z / params.k
    if sensing == "torque":
        z_s, dz_s = z, dz
    else:
        rho = sensing_gain(params, nominal, sensing)
        z_s, dz_s = rho * z, rho * dz
    ddq = -(params.mgl * ca.sin(q) + z) / params.I
    ddq_c = -nominal.A * z_s - (nominal.mgl / nominal.I) * ca.sin(q) if acceleration == "model" else ddq
    law = _law(nominal, q, dq, z_s, dz_s, u0, du0, ddu0, convention, kp, kd, ca.sin, ca.cos,
               ddq=ddq_c, corrective=corrective)
    ddq2 = (z + law["u"]) / params.J
    if coordinates == "physical":
        xdot = ca.vertcat(dq, ddq, x[3], ddq2)
    else:
        _, _, ddh0c = _manifold(nominal, q, dq, ddq, u0, du0c, ddu0c, convention, ca.sin, ca.cos)
        xdot = ca.vertcat(dq, ddq, x[3], params.k * (ddq - ddq2) - ddh0c)

    def held(expr: Any) -> Any:         # between the instants the held u0 has zero derivatives
        return ca.substitute(ca.substitute(expr, du0c, ca.SX(0.0)), ddu0c, ca.SX(0.0))

    rhs = ca.Function("sampled_rhs", [x, u0, du0, ddu0], [held(xdot)])
    outs = [q, law["u"], u0, law["eta"], law["eps_u1"], law["u_f"], z, q2]
    out = ca.Function("sampled_out", [x, u0, du0, ddu0], [held(ca.vertcat(*outs))])
    _, dh0_law, _ = _manifold(nominal, q, dq, None, u0, du0, None, convention, ca.sin, ca.cos)
    manifold = ca.Function("sampled_h", [x, u0, du0], [ca.vertcat(h0, dh0_law, held(dh0c))])
    allsym = ca.vertcat(x, u0, du0, ddu0, du0c, ddu0c)
    jump_u = np.zeros(4)
    if coordinates == "manifold":
        dh = ca.jacobian(held(ca.vertcat(h0, dh0c)), u0)
        if ca.depends_on(dh, allsym):
            raise RuntimeError("internal error: the manifold is not affine in u0")
        jump_u[2:] = -np.asarray(ca.evalf(dh)).ravel()
    jump_imp = jump_u.copy()
    if derivatives == "impulsive":
        # the exact law: its u0', u0'' are the distributional derivatives of the held u0
        same = ca.substitute(ca.substitute(xdot, du0c, du0), ddu0c, ddu0)
        a1 = ca.jacobian(same, du0)
        a2 = ca.jacobian(same, ddu0)
        c = ca.jacobian(same[3], x[3])
        structure = (not any(ca.depends_on(v, allsym) for v in (a1, a2, c))
                     and not ca.depends_on(same[2] - x[3], allsym))
        a1v = np.asarray(ca.evalf(a1)).ravel()
        a2v = np.asarray(ca.evalf(a2)).ravel()
        if not structure or np.any(a1v[:3] != 0) or np.any(a2v[:3] != 0):
            raise RuntimeError("internal error: the derivatives of u0 do not enter the robot's last "
                               "state equation linearly with constant coefficients")
        cv = float(ca.evalf(c))
        jump_imp = np.array([0.0, 0.0, a2v[3], a1v[3] + cv * a2v[3]])
    return _SampledRobot(rhs, out, manifold, jump_imp, jump_u, coordinates)


def _period_step(robot: _SampledRobot, reference: Reference, Ac: np.ndarray, Bc: np.ndarray,
                 Cc: np.ndarray, Dc: float, T: float, h: float, m: int, rtol: float, atol: float,
                 method: str, max_steps: int, derivatives: str) -> Any:
    """One sampling period as a CasADi function ``(X, P) -> (X_next, Y, U)``.

    ``X = [robot state just before the instant (4), controller state (nc), u0[k-1], u0[k-2],
    int e^2 dt]``, ``P = [r_f[k], t_k, impulsive flag]`` (the
    flag is 0 at ``k = 0``: no impulse at the start); ``Y`` is the robot state just after the
    instant and at the ``m`` points ``t_k + h j/m`` (the last one just before the next
    instant), ``U = [u0[k], u0'[k], u0''[k]]`` as the law sees them on the period (``h = T``,
    or a last partial period). The period is one integrator call. ``derivatives="differences"``:
    ``u0' = (u0[k] - u0[k-1])/T``, ``u0'' = (u0[k] - 2 u0[k-1] + u0[k-2])/T^2``; else zero.
    """
    import casadi as ca  # the CVODES integrator and its symbolic model

    nc = Ac.shape[0]
    tau = ca.SX.sym("tau")
    t0s = ca.SX.sym("t0")
    us = ca.SX.sym("u", 3)
    xs = ca.SX.sym("x", 4)
    ref_sym = _reference_expr(reference, t0s + tau)
    if ref_sym is None:
        raise InputError(
            "the reference callable could not be traced by CasADi (write it with numpy ufuncs or "
            "casadi functions); a sampled simulation integrates with SUNDIALS only")
    dae = {"x": xs, "t": tau, "p": ca.vertcat(us, t0s), "ode": robot.rhs(xs, us[0], us[1], us[2]),
           "quad": (ref_sym[0] - xs[0]) ** 2}
    # the quadrature is error-controlled: each period restarts the integrator, and without the
    # control its first steps (order 1, chosen for the state only) cost 5e-6 relative in ||e||_2
    opts: dict[str, Any] = {"abstol": atol, "reltol": rtol, "max_num_steps": int(max_steps),
                            "quad_err_con": True}
    if method == "cvodes":
        opts["newton_scheme"] = "direct"
    grid = h * np.arange(1, m + 1) / m
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        F = ca.integrator("period", method, dae, 0.0, grid, opts)
    X = ca.MX.sym("X", 4 + nc + 3)
    P = ca.MX.sym("P", 3)
    xr, xc = X[:4], X[4:4 + nc]
    u_prev, u_prev2, quad = X[4 + nc], X[5 + nc], X[6 + nc]
    e = P[0] - xr[0]
    if nc:
        u0 = ca.mtimes(ca.DM(Cc.reshape(1, -1)), xc) + Dc * e
        xc_next = ca.mtimes(ca.DM(Ac), xc) + ca.DM(Bc) * e
    else:
        u0 = Dc * e
        xc_next = ca.MX(0, 1)
    if derivatives == "differences":
        du0 = (u0 - u_prev) / T
        ddu0 = (u0 - 2 * u_prev + u_prev2) / T ** 2
    else:
        du0 = ddu0 = ca.MX(0.0)
    flag = P[2]
    jump = flag * ca.DM(robot.jump_impulsive) + (1 - flag) * ca.DM(robot.jump_u)
    x_plus = xr + jump * (u0 - u_prev)
    res = F(x0=x_plus, p=ca.vertcat(u0, du0, ddu0, P[1]))
    xf, qf = res["xf"], res["qf"]
    X_next = ca.vertcat(xf[:, -1], xc_next, u0, u_prev, quad + qf[0, -1])
    return ca.Function("sampled_period", [X, P], [X_next, ca.horzcat(x_plus, xf),
                                                  ca.vertcat(u0, du0, ddu0)])


def simulate_sampled(controller: control.TransferFunction | float,
                     prefilter: control.TransferFunction | float | None = None,
                     reference: Reference = "step", *,
                     params: FJRParameters = FJRParameters(),
                     nominal: FJRParameters = FJRParameters(),
                     t_final: float = DEFAULT_T_FINAL, rtol: float = DEFAULT_RTOL,
                     atol: float = DEFAULT_ATOL, method: str = DEFAULT_METHOD,
                     convention: Convention = "derived",
                     initial: Literal["rest", "manifold"] = "rest",
                     kp: float = 1.0, kd: float = 1.0, corrective: bool = True,
                     coordinates: Literal["auto", "manifold", "physical"] = "auto",
                     acceleration: Literal["model", "true"] = "true",
                     derivatives: Literal["impulsive", "differences", "held"] = "impulsive",
                     points_per_sample: int | None = None, dt: float = 1e-3,
                     sample_time: float | None = None, max_steps: int = 5_000,
                     max_angle: float = _BLOWUP_RAD, sensing: Sensing = "torque") -> FJRSimulation:
    """Simulate the nonlinear FJR under a sampled (discrete) slow controller.

    The robot and the composite law's fast PD and corrective term stay continuous; the
    slow controller ``G_d(z)`` and the prefilter ``F_d(z)`` run at the sampling instants
    ``t_k = k T`` on the sampled measurement, and ``u0`` is held between them (ZOH)::

        r(kT) --F_d--> r_f[k] --(+)--> e[k] --G_d--> u0[k] --ZOH--> [composite law] --> robot --> q1(t)
                                 ^-                                                          |
                                 +------------------------ q1(kT) <--------------------------+

    ``e[k] = r_f[k] - q1(kT)`` and ``u0[k]`` is applied at ``t = kT`` (no computation delay;
    a biproper ``G_d`` acts on ``e[k]`` at once). The reported error ``e = r - q1`` is the
    continuous one against the raw reference, so the Table-1 metrics have the conventions
    of :func:`simulate`.

    **The derivatives of the held u0.** The corrective term ``eps u1 = -eps h0''/B`` and the
    PD's ``h0'`` contain ``u0'`` and ``u0''``; the held ``u0`` is a staircase:

    * ``derivatives="impulsive"`` (default): the law differentiates the staircase exactly,
      as the ideal continuous law would: ``u0' = u0'' = 0`` between the instants, an impulse
      ``Delta delta`` in ``u0'`` and a doublet in ``u0''`` at an instant where ``u0`` jumps by
      ``Delta``; the robot's state jumps accordingly (the motor angle and velocity; for the
      nominal robot the spring torque follows the jump of ``h0`` exactly and ``eta`` is
      continuous). This is the loop whose linearization is the zero-order-hold equivalent of
      the LTIE plant (:func:`qftopt.fjr.sampled.sampled_ltie_templates`). The torque
      impulses are not in ``u`` (``u`` is its regular part); ``stats`` reports the largest
      jump of the spring torque, ``max_spring_torque_jump`` (a jump ``Delta z`` takes a
      motor-angle jump ``Delta z / k``).
    * ``derivatives="differences"``: a finite torque. The digital controller also outputs
      backward differences, held like ``u0``: ``u0' = (u0[k] - u0[k-1])/T``,
      ``u0'' = (u0[k] - 2 u0[k-1] + u0[k-2])/T^2`` (``u0[j] = 0`` for ``j < 0``); the physical
      state is continuous and every jump of ``u0`` moves the manifold ``h0`` away from the
      spring torque, which the fast PD then sees as ``eta``.
    * ``derivatives="held"``: ``u0' = u0'' = 0`` throughout (the law sees the held ``u0``
      alone): a finite torque, but the corrective term loses ``u0''`` and the loop is not the
      one the LTIE describes (unstable for the FJR designs, ``docs/fjr.md``).

    Parameters
    ----------
    controller : control.TransferFunction or float
        Discrete slow controller ``G_d(z)`` (``dt = T > 0``, causal), or a gain.
    prefilter : control.TransferFunction, float or None
        Discrete prefilter ``F_d(z)`` with the same ``dt``, a gain, or ``None`` (1).
    reference : {"step", "sin8"} or callable
        As in :func:`simulate` (a callable must be traceable by CasADi).
    params, nominal, t_final, rtol, atol, convention, initial, kp, kd, corrective, coordinates,
    acceleration, max_steps, max_angle, sensing
        As in :func:`simulate`. ``initial`` sets the robot's state when ``u0[0]`` is applied
        (no impulse is applied at ``t = 0``): ``"rest"``, or ``"manifold"`` (the sensed spring
        torque and its rate on ``h0, h0'`` of ``u0[0]`` and the law's ``u0'[0]``).
    method : {"cvodes", "idas"}
        SUNDIALS integrator; each sampling period is one integrator call, the periods are
        folded in CasADi (``mapaccum``) in chunks of about 0.25 s, between which divergence
        is checked.
    derivatives : {"impulsive", "differences", "held"}
        See above.
    points_per_sample : int, optional
        Output points per period (besides the instant itself); default
        ``max(4, ceil(T / dt))``.
    dt : float
        Largest output spacing (s) for the default ``points_per_sample``.
    sample_time : float, optional
        ``T`` (s) when both the controller and the prefilter are gains (else taken from them).

    Returns
    -------
    FJRSimulation
        With ``sample_time = T`` and ``derivatives`` set; ``t`` holds every instant twice
        (just before and just after the update).

    Raises
    ------
    InputError
        Bad arguments: a continuous controller or prefilter, two different sample times, a
        SciPy ``method``, ``points_per_sample < 1``, ...
    SimulationError
        Integrator failure or a blow-up.

    Examples
    --------
    >>> import control
    >>> from qftopt.discretize import discretize_controller
    >>> G = control.tf(2840.45 * np.array([1.0, 3.794, 10.514]), np.polymul([1, 50.28], [1, 0.00405]))
    >>> Gd = discretize_controller(G, 1e-3, "tustin")
    >>> sim = simulate_sampled(Gd, 1.0, "sin8", t_final=0.5)
    >>> sim.sample_time, sim.derivatives
    (0.001, 'impulsive')
    >>> round(sim.metrics()["e2"], 3)
    0.145
    """
    import casadi as ca  # the CVODES integrator and its symbolic model

    if not isinstance(params, FJRParameters) or not isinstance(nominal, FJRParameters):
        raise InputError("params and nominal must be FJRParameters")
    _check_convention(convention)
    sensing = _check_sensing(sensing)
    if initial not in ("rest", "manifold"):
        raise InputError(f"initial must be 'rest' or 'manifold', got {initial!r}")
    if derivatives not in DERIVATIVES:
        raise InputError(f"derivatives must be one of {DERIVATIVES}, got {derivatives!r}")
    if method not in _SAMPLED_METHODS:
        raise InputError(f"a sampled simulation integrates with SUNDIALS: method must be one of "
                         f"{_SAMPLED_METHODS}, got {method!r}")
    try:
        t_final = float(t_final)
    except (TypeError, ValueError):
        raise InputError(f"t_final must be a number, got {t_final!r}") from None
    if not (t_final > 0 and math.isfinite(t_final)):
        raise InputError(f"t_final must be finite and > 0, got {t_final!r}")
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt must be finite and > 0, got {dt!r}")
    rtol, atol = _check_tol(rtol, atol)
    for name, val in (("kp", kp), ("kd", kd)):
        try:
            ok = math.isfinite(float(val))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"{name} must be a finite number, got {val!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise InputError(f"max_steps must be a positive integer, got {max_steps!r}")
    if not (float(max_angle) > 0):
        raise InputError(f"max_angle must be > 0, got {max_angle!r}")
    if controller is None:
        raise InputError("controller must be given (a discrete control.TransferFunction or a gain)")
    if isinstance(reference, str) and reference not in ("step", "sin8"):
        raise InputError(f"reference must be 'step', 'sin8' or a callable, got {reference!r}")
    if not isinstance(reference, str) and not callable(reference):
        raise InputError(f"reference must be 'step', 'sin8' or a callable, got {reference!r}")
    Tc, num_c, den_c = _discrete_tf(controller, "controller")
    Tf, num_f, den_f = _discrete_tf(prefilter, "prefilter")
    from ..timebase import check_timebase
    from ..zoh import check_sample_time

    T = Tc if Tc is not None else Tf
    if sample_time is not None:
        Ts = check_sample_time(sample_time, "sample_time")
        if T is not None:
            check_timebase(controller if Tc is not None else prefilter, Ts,
                           "controller" if Tc is not None else "prefilter", "sample_time")
        T = Ts
    if T is None:
        raise InputError("controller and prefilter are gains: give sample_time=T (s)")
    if Tc is not None and Tf is not None:
        check_timebase(prefilter, Tc, "prefilter", "the controller")
    if points_per_sample is None:
        m = max(_MIN_POINTS_PER_SAMPLE, int(math.ceil(T / dt * (1 - 1e-12))))
    elif isinstance(points_per_sample, bool) or not isinstance(points_per_sample, (int, np.integer)) \
            or points_per_sample < 1:
        raise InputError(f"points_per_sample must be an integer >= 1, got {points_per_sample!r}")
    else:
        m = int(points_per_sample)
    n_full = int(math.floor(t_final / T * (1 + 1e-12)))
    rest = t_final - n_full * T
    if rest <= 1e-9 * T:
        rest = 0.0
    n_per = n_full + (1 if rest > 0 else 0)
    if n_full == 0:
        raise InputError(f"t_final = {t_final:g} s is shorter than one sampling period T = {T:g} s")

    robot = _sampled_robot(params, nominal, convention, float(kp), float(kd), coordinates,
                           acceleration, bool(corrective), sensing, derivatives)
    Ac, Bc, Cc, Dc = _companion_z(num_c, den_c)
    nc = Ac.shape[0]
    t_k = T * np.arange(n_per)
    r_k = _reference_numeric(reference, t_k)[0]
    rf_k = _prefilter_samples(num_f, den_f, r_k)
    # before t = 0 the robot is at rest with u0 = u0' = 0 (then eta = z - h0 = 0 too: q = 0);
    # the first period's update moves the coordinates by jump_u u0[0]
    x0 = np.zeros(4)
    if initial == "manifold":
        u00 = Dc * rf_k[0]                           # u0[0]: controller at rest, q1(0) = 0
        du00 = u00 / T if derivatives == "differences" else 0.0
        h, dh, dh_c = (float(v) for v in np.asarray(robot.manifold(x0, u00, du00)).ravel())
        rho = sensing_gain(params, nominal, sensing) if sensing != "torque" else 1.0
        if robot.coordinates == "physical":          # q2 such that the sensed rho z, rho z' = h0, h0'
            x0[2], x0[3] = -h / (rho * params.k), -dh / (rho * params.k)
        else:                                        # eta = z - h0, eta' = z' - h0'_held, just after t = 0
            x0[2], x0[3] = h / rho - h, dh / rho - dh_c
            x0 -= robot.jump_u * u00
    flags = np.ones(n_per)
    flags[0] = 0.0
    P_all = np.vstack([rf_k, t_k, flags])

    wall0 = time.perf_counter()
    step = _period_step(robot, reference, Ac, Bc, Cc, Dc, T, T, m, rtol, atol, method, max_steps, derivatives)
    chunk = max(1, int(round(_SEGMENT_S / T)))
    folded: dict[int, Any] = {}
    X = np.concatenate([x0, np.zeros(nc), [0.0, 0.0, 0.0]])
    Xs, Ys, Us = [], [], []
    k = 0
    while k < n_per:
        last = rest > 0 and k == n_full
        if last:
            fun = _period_step(robot, reference, Ac, Bc, Cc, Dc, T, rest, m, rtol, atol, method, max_steps,
                               derivatives)
            n = 1
        else:
            n = min(chunk, n_full - k)
            if n not in folded:
                folded[n] = step.mapaccum("sampled_chunk", n)
            fun = folded[n]
        try:
            Xa, Ya, Ua = fun(X, P_all[:, k:k + n])
        except RuntimeError as exc:
            raise SimulationError(
                f"{method} failed between t = {t_k[k]:g} s and t = {t_k[k] + n * T:g} s: more than "
                f"max_steps={max_steps} steps between two output times, or a convergence failure "
                f"(an unstable closed loop). |q1| = {abs(X[0]):.3g} rad at t = {t_k[k]:g} s") from exc
        Xa, Ya, Ua = np.asarray(Xa), np.asarray(Ya), np.asarray(Ua).reshape(3, -1)
        if not (np.all(np.isfinite(Xa)) and np.all(np.isfinite(Ya))):
            raise SimulationError(f"non-finite state between t = {t_k[k]:g} s and "
                                  f"{t_k[k] + n * T:g} s")
        if np.max(np.abs(Ya[0])) > max_angle:
            j = int(np.argmax(np.abs(Ya[0]) > max_angle)) // (m + 1)
            raise SimulationError(f"the closed loop diverged: |q1| > {max_angle:g} rad in the "
                                  f"period starting at t = {t_k[k + j]:.4g} s")
        Xs.append(Xa)
        Ys.append(Ya)
        Us.append(Ua)
        X = Xa[:, -1]
        k += n
    wall = time.perf_counter() - wall0
    Xs_all = np.hstack(Xs)
    states = np.hstack(Ys)
    U_k = np.hstack(Us)
    u0_k = U_k[0]
    quad = float(X[6 + nc])
    lengths = np.full(n_per, T)
    if rest > 0:
        lengths[-1] = rest
    frac = np.arange(m + 1) / m
    t = t_k[:, None] + lengths[:, None] * frac[None, :]
    t[:, -1] = np.append(t_k[1:], t_final)            # the next instant exactly: t is monotone
    t = t.ravel()
    U_cols = np.repeat(U_k, m + 1, axis=1)
    outs = np.asarray(robot.out.map(t.size)(states, U_cols[0:1], U_cols[1:2], U_cols[2:3]))
    if not np.all(np.isfinite(outs)):
        raise SimulationError("non-finite outputs (torque) in the simulation")
    q1, u, u0, eta, eps_u1, u_f, z, q2 = outs
    xc_k = np.hstack([np.zeros((nc, 1)), Xs_all[4:4 + nc, :-1]]) if nc else np.zeros((0, n_per))
    states = np.vstack([states, np.repeat(xc_k, m + 1, axis=1)])
    refs = _reference_numeric(reference, t)
    zc = z.reshape(n_per, m + 1)
    z_jump = np.abs(zc[1:, 0] - zc[:-1, -1])
    stats = {"wall_s": wall, "periods": n_per, "chunks": len(Xs), "points_per_sample": m,
             "max_spring_torque_jump": float(np.max(z_jump, initial=0.0)),
             "max_u0_jump": float(np.max(np.abs(np.diff(u0_k)), initial=0.0))}
    ref_name = reference if isinstance(reference, str) else getattr(reference, "__name__", "callable")
    return FJRSimulation(
        t=t, q1=q1, q2=q2, u=u, u0=u0, r=refs[0], r_f=np.repeat(rf_k, m + 1), e=refs[0] - q1,
        eta=eta, eps_u1=eps_u1, u_f=u_f, z=z, states=states, e2_quadrature=math.sqrt(max(quad, 0.0)),
        params=params, nominal=nominal, method=method, rtol=rtol, atol=atol, initial=initial,
        convention=convention, reference=str(ref_name), coordinates=robot.coordinates,
        acceleration=acceleration, corrective=bool(corrective), sensing=sensing, stats=stats,
        sample_time=T, derivatives=derivatives)


# ---------------------------------------------------------------------------
# Open loop
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class OpenLoopSimulation:
    """Open-loop FJR trajectory under a prescribed torque.

    Attributes
    ----------
    t : numpy.ndarray
    states : numpy.ndarray, shape (4, n_t)
        ``q1, q1', q2, q2'``.
    energy : numpy.ndarray
        Mechanical energy :meth:`FJRParameters.energy` along the trajectory.
    params : FJRParameters
    stats : dict
    """

    t: np.ndarray
    states: np.ndarray
    energy: np.ndarray
    params: FJRParameters
    stats: dict = field(default_factory=dict)

    @property
    def q1(self) -> np.ndarray:
        """Link angle (rad)."""
        return self.states[0]

    def energy_drift(self) -> float:
        """``max |E(t) - E(0)| / |E(0)|`` (relative energy drift)."""
        e0 = self.energy[0]
        if e0 == 0:
            raise InputError("energy drift is undefined for a zero-energy initial state")
        return float(np.max(np.abs(self.energy - e0)) / abs(e0))


def simulate_open_loop(x0: ArrayLike, *, params: FJRParameters = FJRParameters(),
                       torque: Callable[[Any], Any] | float = 0.0,
                       t_final: float = DEFAULT_T_FINAL, rtol: float = OPEN_LOOP_RTOL,
                       atol: float = OPEN_LOOP_ATOL, method: str = DEFAULT_METHOD,
                       dt: float = 1e-3) -> OpenLoopSimulation:
    """Integrate the open-loop robot (eq. 2) from ``x0`` with a given torque.

    Parameters
    ----------
    x0 : array_like, shape (4,)
        Initial ``(q1, q1', q2, q2')``.
    params : FJRParameters
    torque : float or callable
        Constant torque, or ``torque(t)`` (numpy- and, for CVODES,
        CasADi-traceable).
    t_final, rtol, atol, method, dt
        As in :func:`simulate`.

    Returns
    -------
    OpenLoopSimulation

    Examples
    --------
    >>> sim = simulate_open_loop([0.5, 0.0, 0.5, 0.0], t_final=1.0)
    >>> bool(sim.energy_drift() < 1e-6)
    True
    """
    import casadi as ca  # the CVODES integrator and its symbolic model

    x0 = np.asarray(x0, dtype=float).ravel()
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise InputError("x0 must be 4 finite numbers (q1, q1', q2, q2')")
    rtol, atol = _check_tol(rtol, atol)
    t_final = float(t_final)
    if not (t_final > 0 and math.isfinite(t_final)):
        raise InputError(f"t_final must be finite and > 0, got {t_final!r}")
    x = ca.SX.sym("x", 4)
    t = ca.SX.sym("t")
    if callable(torque):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            u = torque(t)
    else:
        u = float(torque)
    p = params
    spring = p.k * (x[0] - x[2])
    xdot = ca.vertcat(x[1], -(p.mgl * ca.sin(x[0]) + spring) / p.I, x[3], (spring + u) / p.J)
    t_grid = np.linspace(0.0, t_final, max(int(round(t_final / dt)), 1) + 1)
    wall0 = time.perf_counter()
    if method in ("cvodes", "idas"):
        opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 2_000_000}
        F = ca.integrator("F", method, {"x": x, "t": t, "ode": xdot}, 0.0, t_grid[1:], opts)
        try:
            xs = np.hstack([x0.reshape(-1, 1), np.asarray(F(x0=x0)["xf"])])
        except RuntimeError as exc:
            raise SimulationError(f"{method} failed: {exc}") from exc
    elif method in _SCIPY_METHODS:
        from scipy.integrate import solve_ivp

        f = ca.Function("f", [t, x], [xdot])
        jf = ca.Function("f_jac", [t, x], [ca.jacobian(xdot, x)])
        kwargs: dict[str, Any] = {"rtol": rtol, "atol": atol, "t_eval": t_grid}
        if method in ("Radau", "BDF", "LSODA"):
            kwargs["jac"] = lambda tt, xx: np.asarray(jf(tt, xx))
        sol = solve_ivp(lambda tt, xx: np.asarray(f(tt, xx)).ravel(), (0.0, t_final), x0,
                        method=method, **kwargs)
        if sol.status != 0:
            raise SimulationError(f"solve_ivp({method}) failed: {sol.message}")
        xs = sol.y
    else:
        raise InputError(f"method must be one of {_METHODS}, got {method!r}")
    wall = time.perf_counter() - wall0
    if not np.all(np.isfinite(xs)):
        raise SimulationError("non-finite open-loop state")
    return OpenLoopSimulation(t=t_grid, states=xs, energy=np.asarray(params.energy(xs)),
                              params=params, stats={"wall_s": wall})


# ---------------------------------------------------------------------------
# Monte Carlo
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class MonteCarloResult:
    """Worst case of the Table-1 metrics over a set of parameter vectors.

    Attributes
    ----------
    params : tuple of FJRParameters
        The parameter sets simulated (box corners first).
    metrics : tuple of dict
        ``metrics()`` of each simulation, in the same order.
    worst : dict
        Per metric, the largest value; ``inf`` for every metric if any
        simulation failed (a diverged closed loop is the worst case).
    worst_params : dict
        Per metric, the successful parameter set with the largest value.
    nominal_metrics : dict
        Metrics of the nominal robot (``params == nominal``).
    failures : tuple of (FJRParameters, str)
        Parameter sets whose simulation failed (and the error message);
        they are not in ``metrics``.
    """

    __repr__ = compact_repr

    params: tuple
    metrics: tuple
    worst: dict
    worst_params: dict
    nominal_metrics: dict
    failures: tuple = ()

    @property
    def n(self) -> int:
        """Number of successful simulations."""
        return len(self.metrics)

    @property
    def success(self) -> bool:
        """Every simulation ran (none diverged or failed)."""
        return not self.failures

    def to_dict(self) -> dict[str, Any]:
        """Plain data: the worst metrics with their parameter sets, the nominal metrics, every run.

        Examples
        --------
        >>> r = MonteCarloResult((FJRParameters(),), ({"e2": 1.0, "e_inf": 0.5, "u_inf": 3.0},),
        ...                      {"e2": 1.0, "e_inf": 0.5, "u_inf": 3.0}, {}, {"e2": 1.0, "e_inf": 0.5, "u_inf": 3.0})
        >>> r.to_dict()["worst"]["u_inf"], r.to_dict()["n"]
        (3.0, 1)
        """
        from dataclasses import asdict

        return {"success": self.success, "n": self.n, "worst": dict(self.worst),
                "worst_params": {k: asdict(v) for k, v in self.worst_params.items()},
                "nominal_metrics": dict(self.nominal_metrics),
                "runs": [{"params": asdict(p), **m} for p, m in zip(self.params, self.metrics)],
                "failures": [{"params": asdict(p), "error": str(e)} for p, e in self.failures]}

    def plot(self, ax: Any = None, *, metric: str = "e_inf") -> Any:
        """One metric over the runs, sorted, with the nominal robot's value and the worst marked.

        Examples
        --------
        >>> p = mc.plot(metric="u_inf")  # doctest: +SKIP
        """
        if metric not in ("e2", "e_inf", "u_inf"):
            raise InputError(f"metric must be 'e2', 'e_inf' or 'u_inf', got {metric!r}")
        from ..plotting import plot_time_series

        vals = np.sort([m[metric] for m in self.metrics])
        p = plot_time_series(np.arange(1, vals.size + 1), {f"{metric} of {vals.size} robots": vals}, ax=ax,
                             ylabel=metric, title=f"Monte Carlo: worst {metric} = {self.worst[metric]:.4g}, "
                                                  f"nominal {self.nominal_metrics[metric]:.4g}"
                                                  + (f", {len(self.failures)} FAILED" if self.failures else ""))
        p.ax.axhline(self.nominal_metrics[metric], color="k", ls="--", lw=1, label="nominal robot")
        p.ax.set_xlabel("run (sorted by the metric)")
        p.ax.legend(fontsize=8)
        return p


def monte_carlo(controller: control.TransferFunction | float,
                prefilter: control.TransferFunction | float | None = None,
                reference: Reference = "sin8", *, n: int = 20, rel: float = 0.1,
                seed: int | None = 0, nominal: FJRParameters = FJRParameters(),
                include_corners: bool = True, **simulate_kwargs: Any) -> MonteCarloResult:
    """Table-1 metrics over random +/-rel perturbations of ``I, J, m, L, eps``.

    Runs :func:`simulate` for the ``2**5`` box corners (if
    ``include_corners``) and ``n`` seeded uniform samples from
    :meth:`FJRParameters.monte_carlo`, the controller always using
    ``nominal``; reports the worst case of each metric.

    Parameters
    ----------
    controller, prefilter, reference
        As in :func:`simulate`.
    n : int
        Number of random samples (in addition to the corners).
    rel : float
        Relative half-width of the box (paper: 0.1).
    seed : int or None
        Seed of the sampler.
    nominal : FJRParameters
        Centre of the box and the controller's parameters.
    include_corners : bool
    **simulate_kwargs
        Passed to :func:`simulate` (``t_final``, ``rtol``, ...).

    Returns
    -------
    MonteCarloResult

    Examples
    --------
    >>> import control
    >>> mc = monte_carlo(control.tf([100.0], [1.0]), 1.0, "step", n=2,
    ...                  include_corners=False, t_final=0.5)
    >>> mc.n
    2
    """
    for bad in ("params", "nominal"):
        if bad in simulate_kwargs:
            raise InputError(f"pass {bad!r} to monte_carlo directly, not via simulate kwargs")
    sets = nominal.monte_carlo(n, rel=rel, seed=seed, include_corners=include_corners)
    nominal_metrics = simulate(controller, prefilter, reference, params=nominal,
                               nominal=nominal, **simulate_kwargs).metrics()
    ok_params = []
    ok_metrics = []
    failures = []
    for p in sets:
        try:
            m = simulate(controller, prefilter, reference, params=p, nominal=nominal,
                         **simulate_kwargs).metrics()
        except SimulationError as exc:
            failures.append((p, str(exc)))
            continue
        ok_params.append(p)
        ok_metrics.append(m)
    worst: dict[str, float] = {}
    worst_params: dict[str, FJRParameters] = {}
    for key in ("e2", "e_inf", "u_inf"):
        if ok_metrics:
            i = int(np.argmax([m[key] for m in ok_metrics]))
            worst[key] = ok_metrics[i][key]
            worst_params[key] = ok_params[i]
        else:
            worst[key] = math.inf
    if failures:
        for key in worst:
            worst[key] = math.inf
    return MonteCarloResult(params=tuple(ok_params), metrics=tuple(ok_metrics), worst=worst,
                            worst_params=worst_params, nominal_metrics=nominal_metrics,
                            failures=tuple(failures))
