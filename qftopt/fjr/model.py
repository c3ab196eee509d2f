"""Single-link flexible-joint robot (FJR): model, singular-perturbation form,
integral manifold and composite control.

The robot is Spong's single-link flexible-joint arm used by Taghirad and
Rahimi (2005)::

    I q1'' + m g L sin(q1) + k (q1 - q2) = 0
    J q2'' - k (q1 - q2)                 = u

with the link angle ``q1``, the motor angle ``q2`` and the motor torque ``u``.
With ``q = q1``, the spring torque ``z = k (q1 - q2)`` and ``eps = 1/k`` it is
in the singular-perturbation standard form (paper eq. 3)::

    q''       = -A z - G(q)
    eps z''   = -(A + B) z - G(q) - B u

with ``A = 1/I``, ``B = 1/J`` and ``G(q) = m g L sin(q) / I``.

The composite control law of the paper is ``u = u_f + u0 + eps u1`` with the
zeroth-order integral manifold ``h0``, the corrective term ``u1`` and the
fast PD ``u_f = kp eta + kd eta'`` on ``eta = z - h0``. Solving the
paper's own equations (3), (10) and (12) gives (``convention="derived"``)::

    h0 = -(G(q) + B u0) / (A + B)          (nominal: -4.9 sin q - u0/2)
    u1 = -h0'' / B                          (nominal: -h0'')

and then the manifold ``z = h0`` is invariant and the slow model is the
rigid robot ``(I + J) q'' + m g L sin q = u0``. The paper *prints*
``h0 = -4.9 sin q + u0/2`` and ``u1 = h0''`` (``convention="printed"``);
with those signs the slow plant acquires right-half-plane zeros (see
:func:`composite_slow_plant`). ``docs/fjr.md`` has the full derivation.

Sensing (``sensing=``): the fast PD needs the spring torque. With
``"torque"`` (default; a joint-torque sensor) the law sees the true
``z = k (q1 - q2)``. With ``"encoders"`` (link and motor encoders) it forms
``z_hat = k_hat (q1 - q2)`` with the controller's (nominal) stiffness, i.e.
``z_hat = rho z`` with ``rho = k_hat / k`` (:func:`sensing_gain`); ``z_hat``
replaces ``z`` everywhere in the law (``eta = z_hat - h0`` and, with the
model acceleration, ``q''_hat = -A_hat z_hat - G_hat(q)``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal

import control
import numpy as np
from numpy.typing import ArrayLike

from qftopt.exceptions import InputError

__all__ = [
    "FJRParameters",
    "Convention",
    "Sensing",
    "SENSINGS",
    "sensing_gain",
    "PARAMETER_NAMES",
    "UNCERTAIN_PARAMETERS",
    "CompositeTerms",
    "singular_perturbation_rhs",
    "manifold_h0",
    "composite_terms",
    "reduced_acceleration",
    "rigid_plant",
    "fast_poles",
    "composite_slow_plant",
]

Convention = Literal["derived", "printed"]
#: How the composite law obtains the spring torque: a joint-torque sensor (the true
#: ``z = k (q1 - q2)``) or link and motor encoders (``z_hat = k_hat (q1 - q2)``, nominal ``k_hat``).
Sensing = Literal["torque", "encoders"]
#: The accepted values of ``sensing``.
SENSINGS: tuple[str, ...] = ("torque", "encoders")

#: Names of the physical parameters, in dataclass order.
PARAMETER_NAMES: tuple[str, ...] = ("m", "I", "J", "L", "g", "k")
#: The parameters the paper perturbs by +/-10 % (``eps = 1/k`` rather than ``k``).
UNCERTAIN_PARAMETERS: tuple[str, ...] = ("I", "J", "m", "L", "eps")


def _check_convention(convention: str) -> None:
    if convention not in ("derived", "printed"):
        raise InputError(
            f"convention must be 'derived' or 'printed', got {convention!r}")


def _check_sensing(sensing: Any) -> str:
    """Validate ``sensing`` (``"torque"`` or ``"encoders"``) and return it."""
    if not isinstance(sensing, str) or sensing not in SENSINGS:
        raise InputError(f"sensing must be 'torque' or 'encoders', got {sensing!r}")
    return sensing


@dataclass(frozen=True)
class FJRParameters:
    """Physical parameters of the single-link flexible-joint robot.

    Parameters
    ----------
    m : float
        Link mass (kg). Default 1.
    I : float
        Link inertia (kg m^2). Default 1.
    J : float
        Motor (rotor) inertia (kg m^2). Default 1.
    L : float
        Distance from the joint to the link's centre of mass (m). Default 1.
    g : float
        Gravitational acceleration (m/s^2), ``>= 0`` (``g = 0`` makes the
        model linear). Default 9.8.
    k : float
        Joint stiffness (N m/rad). Default 100, so ``eps = 1/k = 0.01``.

    Raises
    ------
    InputError
        If a value is not a finite real number, or if ``m, I, J, L, k`` are
        not positive or ``g`` is negative.

    Examples
    --------
    >>> p = FJRParameters()
    >>> p.eps, p.A, p.B
    (0.01, 1.0, 1.0)
    >>> FJRParameters(k=1000).eps
    0.001
    """

    m: float = 1.0
    I: float = 1.0  # noqa: E741 (the paper's symbol)
    J: float = 1.0
    L: float = 1.0
    g: float = 9.8
    k: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool):
                raise InputError(f"FJRParameters.{f.name} must be a number, got {value!r}")
            try:
                fvalue = float(value)
            except (TypeError, ValueError):
                raise InputError(
                    f"FJRParameters.{f.name} must be a real number, got {value!r}") from None
            if not math.isfinite(fvalue):
                raise InputError(f"FJRParameters.{f.name} must be finite, got {value!r}")
            if f.name == "g":
                if fvalue < 0:
                    raise InputError(f"FJRParameters.g must be >= 0, got {value!r}")
            elif fvalue <= 0:
                raise InputError(f"FJRParameters.{f.name} must be > 0, got {value!r}")
            object.__setattr__(self, f.name, fvalue)

    # ------------------------------------------------------------------ derived
    @property
    def eps(self) -> float:
        """Singular-perturbation parameter ``eps = 1/k`` (rad/(N m))."""
        return 1.0 / self.k

    @property
    def A(self) -> float:  # noqa: N802 (paper symbol)
        """``A = 1/I`` of the singular-perturbation form (eq. 3)."""
        return 1.0 / self.I

    @property
    def B(self) -> float:  # noqa: N802 (paper symbol)
        """``B = 1/J`` of the singular-perturbation form (eq. 3)."""
        return 1.0 / self.J

    @property
    def mgl(self) -> float:
        """Gravity torque amplitude ``m g L`` (N m)."""
        return self.m * self.g * self.L

    def gravity(self, q: ArrayLike) -> np.ndarray:
        """The term ``G(q) = m g L sin(q) / I`` of eq. (3) (rad/s^2).

        Examples
        --------
        >>> float(FJRParameters().gravity(np.pi / 2))
        9.8
        """
        return self.mgl / self.I * np.sin(np.asarray(q, dtype=float))

    def to_dict(self) -> dict[str, float]:
        """The parameters as a plain dict ``{"m": ..., ..., "k": ...}``.

        Examples
        --------
        >>> FJRParameters().to_dict()["k"]
        100.0
        """
        return asdict(self)

    # ------------------------------------------------------------- variations
    def replace(self, **values: float) -> "FJRParameters":
        """A copy with some parameters replaced by absolute values.

        ``eps=`` is accepted and sets ``k = 1/eps``.

        Examples
        --------
        >>> FJRParameters().replace(g=0.0, eps=0.001).k
        1000.0
        """
        data = self.to_dict()
        for name, value in values.items():
            if name == "eps":
                if "k" in values:
                    raise InputError("give either k or eps, not both")
                value = float(value)
                if not (math.isfinite(value) and value > 0):
                    raise InputError(f"eps must be finite and > 0, got {value!r}")
                data["k"] = 1.0 / value
            elif name in data:
                data[name] = value
            else:
                raise InputError(
                    f"unknown FJR parameter {name!r}; expected one of "
                    f"{PARAMETER_NAMES + ('eps',)}")
        return FJRParameters(**data)

    def perturbed(self, **relative: float) -> "FJRParameters":
        """A copy with parameters scaled by ``(1 + relative)``.

        Keys are parameter names (``m, I, J, L, g, k``) or ``eps``: the
        paper perturbs ``eps = 1/k``, so ``eps=0.1`` means ``eps -> 1.1 eps``,
        i.e. ``k -> k / 1.1``.

        Parameters
        ----------
        **relative : float
            Relative changes, each ``> -1``.

        Returns
        -------
        FJRParameters

        Examples
        --------
        >>> p = FJRParameters().perturbed(I=0.1, eps=-0.1)
        >>> round(p.I, 12), round(p.eps, 12)
        (1.1, 0.009)
        """
        new: dict[str, float] = {}
        for name, rel in relative.items():
            rel = float(rel)
            if not (math.isfinite(rel) and rel > -1.0):
                raise InputError(f"relative change of {name!r} must be finite and > -1, got {rel!r}")
            if name == "eps":
                if "k" in relative:
                    raise InputError("perturb either k or eps, not both")
                new["eps"] = self.eps * (1.0 + rel)
            elif name in PARAMETER_NAMES:
                new[name] = getattr(self, name) * (1.0 + rel)
            else:
                raise InputError(
                    f"unknown FJR parameter {name!r}; expected one of "
                    f"{PARAMETER_NAMES + ('eps',)}")
        return self.replace(**new)

    def box_corners(self, rel: float = 0.1,
                    names: tuple[str, ...] = UNCERTAIN_PARAMETERS) -> tuple["FJRParameters", ...]:
        """The ``2**len(names)`` corners of the relative uncertainty box.

        Each named parameter is scaled by ``1 - rel`` or ``1 + rel``; the
        default box is the paper's: +/-10 % in ``I, J, m, L`` and ``eps``.

        Parameters
        ----------
        rel : float
            Relative half-width of the box, ``0 <= rel < 1``.
        names : tuple of str
            Which parameters vary (``eps`` for ``1/k``).

        Returns
        -------
        tuple of FJRParameters
            In lexicographic order of the signs (first corner all ``-rel``).

        Examples
        --------
        >>> corners = FJRParameters().box_corners(0.1)
        >>> len(corners), round(corners[0].I, 12), round(corners[-1].eps, 12)
        (32, 0.9, 0.011)
        """
        rel = _check_rel(rel)
        _check_names(names)
        out = []
        for signs in itertools.product((-1.0, 1.0), repeat=len(names)):
            out.append(self.perturbed(**{n: s * rel for n, s in zip(names, signs)}))
        return tuple(out)

    def monte_carlo(self, n: int, rel: float = 0.1, seed: int | None = 0, *,
                    include_corners: bool = True,
                    names: tuple[str, ...] = UNCERTAIN_PARAMETERS) -> tuple["FJRParameters", ...]:
        """Seeded random parameter sets in the relative box (plus its corners).

        Parameters
        ----------
        n : int
            Number of random (uniform) samples, ``>= 0``.
        rel : float
            Relative half-width of the box, ``0 <= rel < 1``.
        seed : int or None
            Seed of :func:`numpy.random.default_rng`.
        include_corners : bool
            Prepend the ``2**len(names)`` box corners (:meth:`box_corners`).
        names : tuple of str
            Which parameters vary (``eps`` for ``1/k``).

        Returns
        -------
        tuple of FJRParameters
            The corners (if requested) first, then the ``n`` random samples:
            ``32 + n`` sets for the default box.

        Examples
        --------
        >>> sets = FJRParameters().monte_carlo(8, rel=0.1, seed=1)
        >>> len(sets)
        40
        >>> all(0.9 - 1e-12 <= p.I <= 1.1 + 1e-12 for p in sets)
        True
        """
        rel = _check_rel(rel)
        _check_names(names)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise InputError(f"n must be a non-negative integer, got {n!r}")
        rng = np.random.default_rng(seed)
        out = list(self.box_corners(rel, names)) if include_corners else []
        draws = rng.uniform(-rel, rel, size=(int(n), len(names)))
        for row in draws:
            out.append(self.perturbed(**dict(zip(names, row.tolist()))))
        return tuple(out)

    # ----------------------------------------------------------------- physics
    def rhs(self, state: ArrayLike, u: ArrayLike = 0.0) -> np.ndarray:
        """Time derivative of the robot state ``(q1, q1', q2, q2')`` (eq. 2).

        Parameters
        ----------
        state : array_like, shape (4,) or (4, n)
            ``q1`` (rad), ``q1'`` (rad/s), ``q2`` (rad), ``q2'`` (rad/s).
        u : array_like
            Motor torque (N m).

        Returns
        -------
        numpy.ndarray
            ``(q1', q1'', q2', q2'')``, same shape as ``state``.

        Examples
        --------
        >>> FJRParameters().rhs([0.0, 1.0, 0.01, 0.0], u=1.0).tolist()
        [1.0, 1.0, 0.0, 0.0]
        """
        x = np.asarray(state, dtype=float)
        if x.shape[0] != 4:
            raise InputError(f"state must have 4 rows (q1, q1', q2, q2'), got shape {x.shape}")
        q1, dq1, q2, dq2 = x
        spring = self.k * (q1 - q2)
        ddq1 = -(self.mgl * np.sin(q1) + spring) / self.I
        ddq2 = (spring + np.asarray(u, dtype=float)) / self.J
        return np.array([dq1 * np.ones_like(ddq1), ddq1, dq2 * np.ones_like(ddq2), ddq2])

    def energy(self, state: ArrayLike) -> np.ndarray:
        """Total mechanical energy (J) of the robot state ``(q1, q1', q2, q2')``.

        ``E = I q1'^2/2 + J q2'^2/2 + k (q1 - q2)^2/2 + m g L (1 - cos q1)``;
        it is conserved when ``u = 0`` (the model has no damping).

        Examples
        --------
        >>> float(FJRParameters().energy([0.0, 1.0, 0.0, 0.0]))
        0.5
        """
        x = np.asarray(state, dtype=float)
        if x.shape[0] != 4:
            raise InputError(f"state must have 4 rows (q1, q1', q2, q2'), got shape {x.shape}")
        q1, dq1, q2, dq2 = x
        return (0.5 * self.I * dq1**2 + 0.5 * self.J * dq2**2
                + 0.5 * self.k * (q1 - q2) ** 2 + self.mgl * (1.0 - np.cos(q1)))


def _check_rel(rel: float) -> float:
    try:
        rel = float(rel)
    except (TypeError, ValueError):
        raise InputError(f"rel must be a number, got {rel!r}") from None
    if not (0.0 <= rel < 1.0):
        raise InputError(f"rel must satisfy 0 <= rel < 1, got {rel!r}")
    return rel


def _check_names(names: tuple[str, ...]) -> None:
    allowed = set(PARAMETER_NAMES) | {"eps"}
    bad = [n for n in names if n not in allowed]
    if bad:
        raise InputError(f"unknown FJR parameter(s) {bad}; expected some of {sorted(allowed)}")
    if "eps" in names and "k" in names:
        raise InputError("vary either k or eps, not both")
    if len(set(names)) != len(names):
        raise InputError(f"repeated parameter names in {names}")


# ---------------------------------------------------------------------------
# Singular-perturbation form and composite control
# ---------------------------------------------------------------------------

def singular_perturbation_rhs(params: FJRParameters, q: ArrayLike, z: ArrayLike,
                              u: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Accelerations ``(q'', z'')`` from the singular-perturbation form, eq. (3).

    ``q'' = -A z - G(q)`` and ``z'' = (-(A + B) z - G(q) - B u) / eps``.
    Equivalent to :meth:`FJRParameters.rhs` with ``z = k (q1 - q2)``.

    Examples
    --------
    >>> ddq, ddz = singular_perturbation_rhs(FJRParameters(), 0.0, 1.0, 0.0)
    >>> float(ddq), float(ddz)
    (-1.0, -200.0)
    """
    q = np.asarray(q, dtype=float)
    z = np.asarray(z, dtype=float)
    u = np.asarray(u, dtype=float)
    G = params.gravity(q)
    ddq = -params.A * z - G
    ddz = (-(params.A + params.B) * z - G - params.B * u) / params.eps
    return ddq, ddz


def sensing_gain(params: FJRParameters, nominal: FJRParameters = FJRParameters(),
                 sensing: Sensing = "torque") -> float:
    """Ratio ``rho = z_sensed / z`` of the spring torque the composite law sees to the true one.

    ``sensing="torque"``: a joint-torque sensor measures ``z = k (q1 - q2)``
    itself, ``rho = 1``. ``sensing="encoders"``: link and motor encoders give
    ``q1`` and ``q2`` and the controller forms ``z_hat = k_hat (q1 - q2)``
    with its nominal stiffness ``k_hat``, so ``z_hat = (k_hat / k) z``,
    ``rho = k_hat / k = k_hat eps`` (and ``z_hat' = rho z'``).

    Parameters
    ----------
    params : FJRParameters
        True robot.
    nominal : FJRParameters
        Parameters the controller is built with (its ``k`` is ``k_hat``).
    sensing : {"torque", "encoders"}

    Returns
    -------
    float

    Raises
    ------
    InputError
        If ``sensing`` is neither ``"torque"`` nor ``"encoders"``.

    Examples
    --------
    >>> p = FJRParameters().perturbed(eps=0.1)          # k = 100/1.1
    >>> sensing_gain(p, FJRParameters(), "torque")
    1.0
    >>> round(sensing_gain(p, FJRParameters(), "encoders"), 12)
    1.1
    """
    _check_sensing(sensing)
    if sensing == "torque":
        return 1.0
    return float(nominal.k / params.k)


def manifold_h0(params: FJRParameters, q: ArrayLike, u0: ArrayLike,
                convention: Convention = "derived") -> np.ndarray:
    """Zeroth-order integral manifold ``h0(q, u0)`` (eq. 10).

    ``derived``: ``h0 = -(G(q) + B u0) / (A + B)`` (nominal
    ``-4.9 sin q - u0/2``); ``printed``: the paper's printed
    ``-(G(q) - B u0)/(A + B)`` (nominal ``-4.9 sin q + u0/2``).

    Examples
    --------
    >>> float(manifold_h0(FJRParameters(), np.pi / 2, 2.0))
    -5.9
    >>> round(float(manifold_h0(FJRParameters(), np.pi / 2, 2.0, "printed")), 12)
    -3.9
    """
    _check_convention(convention)
    sigma = 1.0 if convention == "derived" else -1.0
    q = np.asarray(q, dtype=float)
    u0 = np.asarray(u0, dtype=float)
    return -(params.gravity(q) + sigma * params.B * u0) / (params.A + params.B)


@dataclass(frozen=True)
class CompositeTerms:
    """The pieces of the composite control law at one instant (or on arrays).

    Attributes
    ----------
    u : numpy.ndarray
        Total motor torque ``u = u_f + u0 + eps u1`` (N m).
    u0 : numpy.ndarray
        Slow (QFT) control ``u0`` (N m).
    eps_u1 : numpy.ndarray
        Corrective term ``eps u1`` (N m).
    u_f : numpy.ndarray
        Fast PD ``kp eta + kd eta'`` (N m).
    h0, h0_dot, h0_ddot : numpy.ndarray
        Manifold and its first two time derivatives (N m, N m/s, N m/s^2).
    eta, eta_dot : numpy.ndarray
        Deviation from the manifold as the controller sees it, ``z_s - h0``
        (``z_s`` the sensed spring torque), and its rate.
    z_sensed : numpy.ndarray or None
        The spring torque the law used: ``z`` (torque sensing) or
        ``z_hat = (k_hat / k) z`` (encoders).
    """

    u: np.ndarray
    u0: np.ndarray
    eps_u1: np.ndarray
    u_f: np.ndarray
    h0: np.ndarray
    h0_dot: np.ndarray
    h0_ddot: np.ndarray
    eta: np.ndarray
    eta_dot: np.ndarray
    z_sensed: np.ndarray | None = None


def composite_terms(nominal: FJRParameters, q: ArrayLike, dq: ArrayLike, z: ArrayLike,
                    dz: ArrayLike, u0: ArrayLike, du0: ArrayLike, ddu0: ArrayLike, *,
                    convention: Convention = "derived", kp: float = 1.0,
                    kd: float = 1.0, sensing: Sensing = "torque",
                    params: FJRParameters | None = None) -> CompositeTerms:
    """Evaluate the composite control law ``u = u_f + u0 + eps u1``.

    The controller knows only the ``nominal`` parameters and measures ``q,
    q'`` and the spring torque. It cannot measure ``q''``; it uses the model value
    ``q''_hat = -A z_s - G(q)`` (nominal ``A, G``) inside ``G''``. The slow
    control ``u0`` and its derivatives ``u0', u0''`` are inputs here (the
    simulator computes them from the controller's state-space realization).

    ``z, z'`` are the true spring torque and rate. With
    ``sensing="torque"`` the law sees them (``z_s = z``); with
    ``sensing="encoders"`` it sees ``z_s = k_hat (q1 - q2) = (k_hat/k) z``
    (:func:`sensing_gain`), which needs the true stiffness: pass ``params``.

    Parameters
    ----------
    nominal : FJRParameters
        Parameters the controller is built with.
    q, dq, z, dz : array_like
        Link angle (rad), rate (rad/s), spring torque ``k (q1 - q2)`` (N m)
        and its rate (N m/s).
    u0, du0, ddu0 : array_like
        Slow control and its first two derivatives.
    convention : {"derived", "printed"}
        Signs of ``h0`` and ``u1``; see the module docstring.
    kp, kd : float
        Fast PD gains, ``u_f = kp eta + kd eta'`` (paper: 1 and 1).
    sensing : {"torque", "encoders"}
        How the spring torque is obtained (see above).
    params : FJRParameters, optional
        True robot; required with ``sensing="encoders"`` (ignored otherwise).

    Returns
    -------
    CompositeTerms

    Raises
    ------
    InputError
        Bad ``convention`` or ``sensing``, or ``sensing="encoders"`` without ``params``.

    Examples
    --------
    >>> t = composite_terms(FJRParameters(), 0.0, 0.0, -1.0, 0.0, 2.0, 0.0, 0.0)
    >>> float(t.h0), float(t.eta), round(float(t.u), 12)
    (-1.0, 0.0, 2.049)
    >>> soft = FJRParameters().perturbed(eps=0.1)        # true k = 100/1.1: z_hat = 1.1 z
    >>> te = composite_terms(FJRParameters(), 0.0, 0.0, -1.0, 0.0, 2.0, 0.0, 0.0,
    ...                      sensing="encoders", params=soft)
    >>> round(float(te.z_sensed), 12), round(float(te.eta), 12)
    (-1.1, -0.1)
    """
    _check_convention(convention)
    _check_sensing(sensing)
    if sensing == "encoders" and not isinstance(params, FJRParameters):
        raise InputError("sensing='encoders' needs the true robot parameters (params=...): "
                         "the law's z_hat = k_hat (q1 - q2) = (k_hat / k) z")
    p = nominal
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    z = np.asarray(z, dtype=float)
    dz = np.asarray(dz, dtype=float)
    u0 = np.asarray(u0, dtype=float)
    du0 = np.asarray(du0, dtype=float)
    ddu0 = np.asarray(ddu0, dtype=float)
    if sensing == "encoders":
        rho = sensing_gain(params, p, sensing)  # type: ignore[arg-type]
        z, dz = rho * z, rho * dz
    t = _law(p, q, dq, z, dz, u0, du0, ddu0, convention, kp, kd, np.sin, np.cos)
    return CompositeTerms(u=t["u"], u0=u0, eps_u1=t["eps_u1"], u_f=t["u_f"], h0=t["h0"],
                          h0_dot=t["h0_dot"], h0_ddot=t["h0_ddot"], eta=t["eta"],
                          eta_dot=t["eta_dot"], z_sensed=z)


def _manifold(p: FJRParameters, q: Any, dq: Any, ddq: Any, u0: Any, du0: Any, ddu0: Any,
              convention: str, sin: Callable, cos: Callable) -> tuple[Any, Any, Any]:
    """``h0`` and its first two time derivatives, given ``q, q', q''`` and ``u0, u0', u0''``.

    Backend-agnostic (numpy arrays or CasADi expressions: pass the matching
    ``sin``/``cos``). ``ddq`` may be ``None`` when only ``h0, h0'`` are needed.
    """
    gc = p.mgl / p.I
    sq, cq = sin(q), cos(q)
    sigma = 1.0 if convention == "derived" else -1.0
    S = p.A + p.B
    h0 = -(gc * sq + sigma * p.B * u0) / S
    dh0 = -(gc * cq * dq + sigma * p.B * du0) / S
    ddh0 = None
    if ddq is not None:
        ddh0 = -(gc * (cq * ddq - sq * dq**2) + sigma * p.B * ddu0) / S
    return h0, dh0, ddh0


def _law(p: FJRParameters, q: Any, dq: Any, z: Any, dz: Any, u0: Any, du0: Any, ddu0: Any,
         convention: str, kp: float, kd: float, sin: Callable, cos: Callable,
         ddq: Any = None, corrective: bool = True) -> dict:
    """The composite law (single implementation shared by numpy and CasADi code).

    ``z, dz`` are the spring torque and rate *as sensed* (the true ones with
    torque sensing, ``(k_hat/k)`` times them with encoders: the caller scales).
    ``q''`` is not measured: unless ``ddq`` is given, the controller uses
    ``q''_hat = -A z - G(q)`` with its (nominal) parameters ``p``; ``ddu0``
    must have been computed with the same acceleration.
    """
    ddq_hat = -p.A * z - (p.mgl / p.I) * sin(q) if ddq is None else ddq
    h0, dh0, ddh0 = _manifold(p, q, dq, ddq_hat, u0, du0, ddu0, convention, sin, cos)
    u1 = -ddh0 / p.B if convention == "derived" else ddh0
    eta = z - h0
    deta = dz - dh0
    u_f = kp * eta + kd * deta
    eps_u1 = p.eps * u1 if corrective else 0.0 * u1
    return {"u": u_f + u0 + eps_u1, "eps_u1": eps_u1, "u_f": u_f, "h0": h0, "h0_dot": dh0,
            "h0_ddot": ddh0, "eta": eta, "eta_dot": deta, "ddq_hat": ddq_hat}


def reduced_acceleration(params: FJRParameters, q: ArrayLike, u0: ArrayLike) -> np.ndarray:
    """Link acceleration of the reduced (slow) model on the manifold, eq. (11).

    ``q'' = -B G(q)/(A + B) + A B u0/(A + B)``; identical to the rigid robot
    ``(I + J) q'' + m g L sin q = u0`` (nominal ``-4.9 sin q + u0/2``).

    Examples
    --------
    >>> float(reduced_acceleration(FJRParameters(), 0.0, 2.0))
    1.0
    """
    q = np.asarray(q, dtype=float)
    u0 = np.asarray(u0, dtype=float)
    A, B = params.A, params.B
    return (-B * params.gravity(q) + A * B * u0) / (A + B)


def rigid_plant(params: FJRParameters = FJRParameters(), *,
                linearize: bool = True) -> control.TransferFunction:
    """Transfer function ``q/u0`` of the rigid (reduced) robot.

    ``1/((I + J) s^2 + m g L)`` linearized about ``q = 0`` (``linearize=True``),
    or ``1/((I + J) s^2)`` without the gravity term (``linearize=False``).

    Examples
    --------
    >>> P = rigid_plant()
    >>> [float(c) for c in P.den[0][0]]
    [2.0, 0.0, 9.8]
    """
    mgl = params.mgl if linearize else 0.0
    return control.tf([1.0], [params.I + params.J, 0.0, mgl])


def fast_poles(params: FJRParameters = FJRParameters(), kp: float = 1.0,
               kd: float = 1.0) -> np.ndarray:
    """Poles of the fast subsystem with the PD ``u_f = kp eta + kd eta'``.

    From eq. (7), ``eps eta'' = -(A + B) eta - B u_f``, i.e.
    ``eps s^2 + B kd s + (A + B + B kp) = 0``. For the nominal robot and the
    paper's ``kp = kd = 1``: ``0.01 s^2 + s + 3``, poles ``-3.096`` and
    ``-96.904`` rad/s: only one of them is fast; the PD leaves a slow mode
    (time constant 0.32 s) in the deviation from the manifold.

    Returns
    -------
    numpy.ndarray
        The two poles (rad/s), sorted by decreasing real part.

    Examples
    --------
    >>> np.round(fast_poles(), 3).tolist()
    [-3.096, -96.904]
    """
    roots = np.roots([params.eps, params.B * kd, params.A + params.B + params.B * kp])
    roots = roots[np.argsort(-roots.real)]
    if np.all(np.abs(roots.imag) == 0):
        roots = roots.real
    return roots


def composite_slow_plant(params: FJRParameters = FJRParameters(),
                         nominal: FJRParameters | None = None, *,
                         controller_feedthrough: float = 0.0,
                         convention: Convention = "derived", kp: float = 1.0,
                         kd: float = 1.0, linearize: bool = True,
                         acceleration: Literal["model", "true"] = "true",
                         simplify: bool = False,
                         sensing: Sensing = "torque") -> control.TransferFunction:
    """Linear transfer function ``q/u0`` seen by the slow controller.

    The robot (true ``params``) linearized about ``q = 0`` (``sin q ~ q``;
    exact when ``g = 0``), closed by the composite law as implemented by
    :func:`composite_terms` and the simulator (nominal parameters,
    ``q''_hat = -A z - G(q)``), with zero initial state. The simulator
    computes ``u0''`` with the model acceleration, so ``u0''`` as computed
    differs from the true ``s^2 u0`` by ``D (q'' - q''_hat)``, where ``D``
    is the controller's feedthrough ``lim_{s->oo} G(s)``; this is why the
    effective plant depends on ``controller_feedthrough`` when
    ``params != nominal``.

    With ``params == nominal`` and ``convention="derived"`` the result is
    exactly the rigid plant :func:`rigid_plant` (the fast poles cancel);
    with ``convention="printed"`` it has right-half-plane zeros.

    Parameters
    ----------
    params : FJRParameters
        True robot.
    nominal : FJRParameters, optional
        Parameters the controller uses (default: ``params``).
    controller_feedthrough : float
        ``D = lim G(s)`` of the slow controller (``2889567.08`` for the
        paper's G, which is biproper).
    convention : {"derived", "printed"}
    kp, kd : float
        Fast PD gains.
    linearize : bool
        Keep the linearized gravity (True) or drop it (False, same as
        ``g = 0``).
    acceleration : {"true", "model"}
        Acceleration used by the controller in ``u0''`` and ``G''``: the
        true ``q''`` (default; then the feedthrough term vanishes) or the
        model value ``q''_hat``.
    simplify : bool
        Cancel common poles and zeros (``control.minreal``).
    sensing : {"torque", "encoders"}
        Spring torque seen by the law: the true ``z`` (default) or
        ``z_hat = k_hat (q1 - q2) = rho z``, ``rho = k_hat/k``
        (:func:`sensing_gain`). With encoders the PD term becomes
        ``pd (rho Z q - h0)`` and the model acceleration
        ``q''_hat = -A_hat rho z - g_hat q``; nothing else changes.

    Returns
    -------
    control.TransferFunction

    Examples
    --------
    >>> P = composite_slow_plant(simplify=True)
    >>> np.allclose(P.den[0][0] / P.num[0][0][-1], [2.0, 0.0, 9.8])
    True
    >>> Pp = composite_slow_plant(convention="printed")
    >>> bool(np.any(Pp.zeros().real > 0))
    True
    >>> soft = FJRParameters().perturbed(eps=0.1)
    >>> Pt = composite_slow_plant(soft, FJRParameters())
    >>> Pe = composite_slow_plant(soft, FJRParameters(), sensing="encoders")
    >>> bool(abs(Pe(8j) / Pt(8j) - 1) > 1e-3)
    True
    """
    _check_convention(convention)
    _check_sensing(sensing)
    nominal = params if nominal is None else nominal
    P = np.polynomial.Polynomial
    s = P([0.0, 1.0])
    one = P([1.0])
    p, n = params, nominal
    gt = p.mgl / p.I if linearize else 0.0          # true linearized G(q)/q
    gc = n.mgl / n.I if linearize else 0.0          # controller's
    mgl = p.mgl if linearize else 0.0
    sigma = 1.0 if convention == "derived" else -1.0
    S = n.A + n.B
    D = float(controller_feedthrough)
    # Laplace relations, all signals as polynomial(s) * q or * u0 (zero initial state):
    Z = -(p.I * s**2 + mgl)                          # z = Z q      (link equation)
    U = p.J * s**2 - (one + p.J * s**2 / p.k) * Z    # u = U q      (motor equation)
    if acceleration not in ("model", "true"):
        raise InputError(f"acceleration must be 'model' or 'true', got {acceleration!r}")
    if sensing == "torque":
        Delta = -(p.A - n.A) * Z - (gt - gc) * one   # q'' - q''_hat = Delta q
    else:                                            # the law sees z_hat = rho Z q
        rho = sensing_gain(p, n, sensing)
        Delta = -(p.A - rho * n.A) * Z - (gt - gc) * one
    if acceleration == "true":
        Delta = 0.0 * one
    # h0 = -(gc q + sigma B u0)/S, h0' = s h0,
    # h0'' = -(gc (s^2 q - Delta q) + sigma B (s^2 u0 + D Delta q))/S
    # u = kp (z_s - h0) + kd (z_s' - h0') + u0 + eps_hat u1, z_s = z (torque) or rho z (encoders),
    # u1 = kappa h0'' with kappa = -1/B (derived) or +1 (printed)
    kappa = -1.0 / n.B if convention == "derived" else 1.0
    pd = kp * one + kd * s
    ek = n.eps * kappa
    # collect q and u0 terms: U q = pd (rho) Z q + pd (gc q + sigma B u0)/S + u0
    #                             - ek/S (gc (s^2 - Delta) q + sigma B (s^2 u0 + D Delta q))
    pd_z = pd * Z if sensing == "torque" else rho * pd * Z
    den_q = U - pd_z - pd * gc / S + ek / S * (gc * (s**2 - Delta) + sigma * n.B * D * Delta)
    num_u = pd * sigma * n.B / S + one - ek * sigma * n.B * s**2 / S
    num = num_u.coef[::-1]
    den = den_q.coef[::-1]
    num = np.trim_zeros(np.where(np.abs(num) < 1e-14 * np.max(np.abs(num)), 0.0, num), "f")
    den = np.trim_zeros(np.where(np.abs(den) < 1e-14 * np.max(np.abs(den)), 0.0, den), "f")
    tf = control.tf(num, den)
    if simplify:
        tf = control.minreal(tf, tol=1e-6, verbose=False)
    return tf
