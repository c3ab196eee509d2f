"""Verification in z: a sampled plant family under a discrete controller.

A sampled loop ``L(z) = G(z) H(z)`` (``H`` the pulse transfer function of a
plant driven through a zero-order hold, :mod:`qftopt.zoh`) is verified by
:func:`qftopt.verify` exactly as a continuous one, with the frequency
physical, ``z = exp(j omega T)``, ``omega`` in ``(0, pi/T]``:

* **the frequency interval** ``(0, pi/T]``: the grid is planned in the w'
  frequency ``nu = warp(omega) = (2/T) tan(omega T / 2)`` by the continuous
  planner (:func:`~.frequency.plan_grid`) on the w' images of the plants and
  the controller (an exact change of variable, :mod:`qftopt.wplane`), mapped
  back with ``unwarp``: dense near ``omega = 0`` and near ``pi/T`` alike;
  ``pi/T`` itself (``z = -1``) is a grid point;
* **the limits**: ``omega -> 0`` (``z = 1``) is the w' limit ``nu -> 0``
  (:func:`qftopt.limits.spec_limits` on the w' models: an integrator at
  ``z = 1`` is a pole at ``w = 0``); ``omega -> pi/T`` (``z = -1``) is the
  w' limit ``nu -> inf`` with the spec tolerances evaluated at ``pi/T``,
  which equals the value at ``z = -1`` (also on the grid) and stays defined
  when ``L`` has a pole there;
* **stability** of every plant: the roots in z of the closed-loop
  characteristic polynomial ``d_G d_H + n_G n_H`` (delays exact: they are
  powers of z), all plants of one degree in one batched eigenvalue call on
  stacked companion matrices, ``|z| < 1``; cross-checked by the continuous
  eigenvalue machinery (error bounds, :mod:`.stability`) on the w' images,
  where the stability region is ``Re w < 0``; a disagreement leaves the
  plant undecided;
* **the box** (a :class:`~qftopt.sampled.SampledPlant`): the worst-case
  search between the sampled plants (:mod:`.worst_case`) and the search for
  a plant on the stability boundary, ``1 + L(exp(j omega T)) = 0``, by
  minimizing ``|1 + L| / (1 + |L|)`` over (parameters, omega)
  (:mod:`.zero_exclusion`); there is *no* interval proof of zero exclusion
  for sampled plants (their coefficients are matrix exponentials of the
  parameters), and the coverage says so.

What this certifies: the loop **at the sampling instants**.  Between them
the continuous plant runs open loop on a held input; :func:`intersample`
(or ``verify(..., intersample=True)``) simulates the hybrid loop
(:func:`qftopt.hybrid.hybrid_step`) for the family's edges and nominal and
reports the inter-sample ripple.

:func:`c2d_check` verifies the discretizations of a continuous design
(:func:`qftopt.discretize_controller`, every method) on the sampled family.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..exceptions import InputError
from ._common import _index_list, _jsonable_float

__all__ = ["SampledBox", "SampledLoop", "SampledStability", "sampled_dt", "sampled_family", "sampled_loop",
           "sampled_stability", "z_closed_loop_roots", "w_image", "IntersampleCheck", "intersample",
           "C2DRow", "C2DCheck", "c2d_check", "C2D_METHODS"]

C2D_METHODS = ("zoh", "tustin", "tustin_prewarp", "matched")
_UNIT_TOL = 1e-9          # |z| within this of 1: the z roots alone do not decide
_LEAD_RTOL = 1e-12        # a characteristic leading coefficient below this x its terms: ill-posed
_INTERSAMPLE_MAX = 50     # plants simulated by the inter-sample check


# ------------------------------------------------------------------ time base of the inputs
def sampled_dt(obj: Any) -> float | None:
    """The sample time of a plant family (``None`` for a continuous one).

    A :class:`~qftopt.sampled.SampledPlant` or a sampled
    :class:`~qftopt.templates.TemplateSet` (its ``dt``, else its models' or
    plant's) gives ``T``.

    Examples
    --------
    >>> import numpy as np, qftopt as qft
    >>> from qftopt.zoh import SampledModels
    >>> h = SampledModels(np.array([[0.0, 0.5]]), np.array([[1.0, -0.5]]), 0.1)
    >>> ts = qft.TemplateSet(np.array([1.0]), h.freqresp([1.0]), models=h)
    >>> sampled_dt(ts), sampled_dt(qft.UncertainPlant.from_expression("1/(s+1)", {}))
    (0.1, None)
    """
    from ..templates import TemplateSet
    from ..timebase import ANY, timebase_of

    if obj is None or isinstance(obj, numbers.Real):
        return None
    dt = timebase_of(obj)
    if dt in (None, ANY) and isinstance(obj, TemplateSet):
        for src in (obj.models, obj.plant):
            d = timebase_of(src) if src is not None else None
            if d not in (None, ANY):
                dt = d
                break
    return None if dt in (None, ANY) else float(dt)


def _eval_rows(num: np.ndarray, den: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``num[i](z) / den[i](z)`` broadcasting ``z`` against the rows (last axis)."""
    n = num.shape[0]
    if n == 1:
        with np.errstate(all="ignore"):
            return np.polyval(num[0], z) / np.polyval(den[0], z)
    shape = np.broadcast_shapes(np.shape(z), (n,))
    zb = np.broadcast_to(z, shape)
    p = np.zeros(shape, dtype=complex)
    q = np.zeros(shape, dtype=complex)
    with np.errstate(all="ignore"):
        for j in range(num.shape[1]):
            p = p * zb + num[:, j]
        for j in range(den.shape[1]):
            q = q * zb + den[:, j]
        return p / q


class SampledBox:
    """A :class:`~qftopt.sampled.SampledPlant` box as the verifier's search code sees it.

    The worst-case search (:mod:`.worst_case`) and the stability-boundary
    search (:mod:`.zero_exclusion`) evaluate a plant as ``evaluate(1j *
    omega, params)``: here that is ``H(exp(j omega T))``, the sampled plant at
    the physical frequency.  :meth:`rational_models` gives the *w' images*
    (continuous :class:`~qftopt.plant.RationalModels`, :func:`w_image`), on
    which the continuous eigenvalue checks decide stability in z exactly
    (``|z| < 1`` is ``Re w < 0``); :meth:`z_models` the pulse transfer
    functions themselves.  Sampling, bounds and names are the plant's.

    Examples
    --------
    >>> import numpy as np
    >>> class Toy:                         # the SampledPlant interface, one plant 0.5/(z - a)
    ...     dt, uncertain_names, bounds, nominal, parameter_names = 0.1, ("a",), {"a": (0.1, 0.5)}, {"a": 0.3}, ("a",)
    ...     def rational_models(self, params=None):
    ...         from qftopt.zoh import SampledModels
    ...         a = np.atleast_1d((params or {}).get("a", 0.3)).astype(float)
    ...         return SampledModels(np.column_stack([0 * a, 0.5 + 0 * a]), np.column_stack([1 + 0 * a, -a]), 0.1)
    >>> box = SampledBox(Toy())
    >>> complex(np.round(box.evaluate(0.0, {"a": 0.5}), 12))     # H(1) = 0.5/(1 - 0.5)
    (1+0j)
    """

    is_rational = True
    expression = None          # no interval proof of zero exclusion for a sampled box
    delay_parameter = None     # the delay is inside the pulse transfer functions
    fixed_delay = 0.0

    def __init__(self, plant: Any):
        self.sampled = plant
        self.dt = float(plant.dt)

    def __getattr__(self, name: str) -> Any:       # names, bounds, nominal, continuous, sample, ...
        if name == "sampled":
            raise AttributeError(name)
        return getattr(self.sampled, name)

    def __repr__(self) -> str:
        return f"SampledBox({self.sampled!r})"

    def sample(self, *args: Any, **kwargs: Any) -> Any:
        """The plant's :meth:`sample` (``PlantSamples`` with ``SampledModels``)."""
        return self.sampled.sample(*args, **kwargs)

    def z_models(self, params: Mapping[str, Any] | None = None) -> Any:
        """``SampledModels`` of the plants ``params`` (the plant's ``rational_models``)."""
        return self.sampled.rational_models(params)

    def rational_models(self, params: Mapping[str, Any] | None = None) -> Any:
        """The w' images of the plants ``params`` (None if not available)."""
        z = self.z_models(params)
        return None if z is None else w_image(z)

    def frequency_response(self, omega: Any, samples: Any = None, *, check_finite: bool = True) -> np.ndarray:
        """``H(exp(j omega T))`` of the samples (their ``SampledModels``), omega in ``[0, pi/T]``."""
        if hasattr(self.sampled, "models_of"):          # SampledPlant: the samples' pulse transfer functions, cached
            models = self.sampled.models_of(samples)
        elif samples is not None and hasattr(samples.models, "dt"):
            models = samples.models
        else:
            models = self.z_models(None if samples is None else
                                   {k: samples.values[:, j] for j, k in enumerate(samples.names)})
        return models.freqresp(omega, check_finite=check_finite)

    def evaluate(self, s: Any, params: Mapping[str, Any] | None = None, *, check_finite: bool = True) -> np.ndarray:
        """``H(exp(s T); params)`` (``s = j omega``: the sampled plant at the physical frequency),
        the parameter rows broadcast against the last axis of ``s``."""
        with np.errstate(all="ignore"):
            z = np.exp(np.asarray(s, dtype=complex) * self.dt)
        if hasattr(self.sampled, "evaluate"):
            return self.sampled.evaluate(z, params, check_finite=check_finite)
        m = self.z_models(params)
        out = _eval_rows(np.asarray(m.num, float), np.asarray(m.den, float), z)
        if check_finite and not np.all(np.isfinite(out)):
            raise InputError("sampled plant value is not finite: a pole on the unit circle at that frequency?")
        return out


# ------------------------------------------------------------------ the w' image
def w_image(models: Any) -> Any:
    """The w' images of sampled models, as continuous :class:`~qftopt.plant.RationalModels`.

    :func:`qftopt.wplane.sampled_to_w`, except that a row with a pole at
    ``z = -1`` (improper in w', ``nu -> inf``) is kept, as ``num_w/den_w``
    from the reciprocal (its asymptotes and its characteristic polynomial
    are still right; the eigenvalue code calls it improper and leaves it to
    the z roots).

    Examples
    --------
    >>> import numpy as np
    >>> from qftopt.zoh import SampledModels
    >>> m = w_image(SampledModels(np.array([[0.0, 1.0]]), np.array([[1.0, 1.0]]), 0.1))   # 1/(z + 1)
    >>> m.num.round(6).tolist(), m.den.round(6).tolist()      # (1 - w T/2)/2: a zero at w = 2/T, no pole
    ([[-0.025, 0.5]], [[0.0, 1.0]])
    """
    from ..plant import RationalModels
    from ..wplane import z_to_w

    num, den, T = np.asarray(models.num, float), np.asarray(models.den, float), float(models.dt)
    try:
        nw, dw = z_to_w(num, den, T)
    except InputError:
        nw, dw = _w_rows(num, den, T)
    return RationalModels(nw, dw, np.zeros(nw.shape[0]))


def _w_rows(num: np.ndarray, den: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise w' coefficients, the rows with a pole at ``z = -1`` from their reciprocal."""
    from ..wplane import z_to_w

    width = max(num.shape[1], den.shape[1])
    num = np.pad(num, ((0, 0), (width - num.shape[1], 0)))
    den = np.pad(den, ((0, 0), (width - den.shape[1], 0)))
    alt = (-1.0) ** np.arange(width - 1, -1, -1)
    at_m1 = np.abs(den @ alt) <= 1e-13 * np.sum(np.abs(den), axis=1)
    nw = np.zeros((num.shape[0], width))
    dw = np.zeros((num.shape[0], width))
    if np.any(~at_m1):
        nw[~at_m1], dw[~at_m1] = z_to_w(num[~at_m1], den[~at_m1], T)
    if np.any(at_m1):
        try:
            d2, n2 = z_to_w(den[at_m1], num[at_m1], T)
        except InputError:
            raise InputError("a sampled plant has a pole and a zero at z = -1: cancel them first") from None
        lead = d2[np.arange(d2.shape[0]), np.argmax(d2 != 0, axis=1)][:, None]
        nw[at_m1], dw[at_m1] = n2 / lead + 0.0, d2 / lead + 0.0
    return nw, dw


def _coef_w(coef: tuple[np.ndarray, np.ndarray], T: float) -> tuple[np.ndarray, np.ndarray]:
    """The w' coefficients (leading zeros stripped) of one discrete ``(num, den)``."""
    from ..zoh import SampledModels

    w = max(coef[0].size, coef[1].size)
    pad = lambda c: np.concatenate([np.zeros(w - c.size), c])[None, :]  # noqa: E731
    m = w_image(SampledModels(pad(coef[0]), pad(coef[1]), T))
    strip = lambda c: np.trim_zeros(c, "f") if np.any(c) else np.zeros(1)  # noqa: E731
    return strip(m.num[0]), strip(m.den[0])


# ------------------------------------------------------------------ the family
def sampled_family(obj: Any, plants: Any, dom: np.ndarray | None, dt: float) -> Any:
    """The :class:`~.family.Family` of a sampled plant or sampled template set (``fam.dt = T``).

    A :class:`~qftopt.sampled.SampledPlant` (or a template set built on one)
    is a box: densely sampled and searched between the samples
    (:class:`SampledBox`); a template set of ``SampledModels`` only is a
    sampled set.  Responses are ``H(exp(j omega T))`` at the physical
    ``omega``.
    """
    from ..templates import TemplateSet
    from .family import Family, _box_family

    if isinstance(obj, TemplateSet):
        dom = obj.omega if dom is None else dom
        if plants is not None:
            if obj.plant is None:
                raise InputError("plants= resamples the templates' plant, but this TemplateSet has no plant "
                                 "(it was not built with TemplateSet.from_plant)")
            fam = _box_family(SampledBox(obj.plant), plants, dom)
        elif obj.plant is not None and obj.samples is not None:
            box = SampledBox(obj.plant)
            samples = obj.samples
            fam = Family(lambda w: box.frequency_response(w, samples, check_finite=False), obj.n_plants,
                         obj.nominal_index, obj.models if obj.models is not None else samples.models, dom,
                         plant=box, samples=samples, kind="box", exact_models=True, n_interior=obj.n_plants)
        elif obj.response_fn is not None:
            fam = Family(obj.response, obj.n_plants, obj.nominal_index, obj.models, dom, kind="sampled",
                         n_interior=obj.n_plants)
        elif obj.models is not None:
            models = obj.models
            fam = Family(lambda w: models.freqresp(w, check_finite=False), obj.n_plants, obj.nominal_index,
                         models, dom, kind="sampled", exact_models=True, n_interior=obj.n_plants)
        else:
            fam = Family(None, obj.n_plants, obj.nominal_index, None, dom, (obj.omega, obj.values), kind="frd",
                         n_interior=obj.n_plants)
    elif hasattr(obj, "sample") and hasattr(obj, "uncertain_names"):
        fam = _box_family(SampledBox(obj), plants, dom)
    else:
        raise InputError(f"verify needs a TemplateSet, an UncertainPlant or a SampledPlant, got {type(obj).__name__}")
    fam.dt = dt
    if fam.models is not None and not hasattr(fam.models, "dt"):
        raise InputError("a sampled template set needs SampledModels (coefficients in z) as its models, got "
                         f"{type(fam.models).__name__}")
    return fam


# ------------------------------------------------------------------ the loop: controller and prefilter
@dataclass(frozen=True)
class SampledLoop:
    """The discrete controller and prefilter of a sampled verification.

    ``ctrl_z``/``pf_z``: coefficients in z; ``ctrl_w``/``pf_w``: their w'
    images; ``g_eval``/``f_eval``: responses at the physical ``omega``
    (``z = exp(j omega T)``).
    """

    T: float
    ctrl_z: tuple
    ctrl_w: tuple
    g_eval: Callable
    pf_z: tuple | None = None
    pf_w: tuple | None = None
    f_eval: Callable | None = None

    @property
    def nyquist(self) -> float:
        """``pi/T`` (rad/s)."""
        return math.pi / self.T

    @property
    def w_improper(self) -> bool:
        """The controller has a pole at ``z = -1`` (its w' image is improper: no w' eigenvalue check)."""
        return self.ctrl_w[0].size > self.ctrl_w[1].size


def _z_evaluator(coef: tuple[np.ndarray, np.ndarray], T: float) -> Callable:
    num, den = coef

    def ev(w: np.ndarray) -> np.ndarray:
        z = np.exp(1j * np.asarray(w, dtype=float) * T)
        with np.errstate(all="ignore"):
            return np.polyval(num, z) / np.polyval(den, z)
    return ev


def discrete_coefficients(system: Any, what: str, T: float, family_what: str = "the plant family"
                          ) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) in z, leading zeros stripped, of a causal SISO discrete system with ``dt = T`` or a number.

    Raises
    ------
    InputError
        A continuous system (or another sample time), MIMO, non-finite or
        complex coefficients, or a non-causal (improper in z) system.

    Examples
    --------
    >>> import control
    >>> [c.tolist() for c in discrete_coefficients(control.tf([1, 0], [1, -0.5], 0.1), "controller", 0.1)]
    [[1.0, 0.0], [1.0, -0.5]]
    """
    import control

    from ..timebase import check_timebase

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
    check_timebase(system, T, what, family_what)
    if system.ninputs != 1 or system.noutputs != 1:
        raise InputError(f"{what} must be SISO, got {system.noutputs} outputs x {system.ninputs} inputs")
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
        raise InputError(f"{what} is not causal (numerator degree {num.size - 1} > denominator degree "
                         f"{den.size - 1} in z)")
    return num, den


def sampled_loop(controller: Any, prefilter: Any, T: float) -> SampledLoop:
    """The :class:`SampledLoop` of a discrete controller and prefilter (checked against ``T``).

    Examples
    --------
    >>> import control
    >>> sl = sampled_loop(control.tf([0.5], [1, -1], 0.1), None, 0.1)     # 0.5/(z - 1) = (5 - 0.25 w)/w
    >>> [c.round(6).tolist() for c in sl.ctrl_w]
    [[-0.25, 5.0], [1.0, 0.0]]
    """
    cz = discrete_coefficients(controller, "controller", T)
    pz = None if prefilter is None else discrete_coefficients(prefilter, "prefilter", T)
    return SampledLoop(T, cz, _coef_w(cz, T), _z_evaluator(cz, T), pz,
                       None if pz is None else _coef_w(pz, T), None if pz is None else _z_evaluator(pz, T))


def check_sampled_frequencies(specs: Sequence[Any], dom: np.ndarray | None, omega: Any, extra: Any,
                              T: float) -> None:
    """Design frequencies and spec bands must lie below ``pi/T``; ``omega=``/``extra_omega=`` in ``(0, pi/T]``."""
    nyq = math.pi / T
    tail = f"the Nyquist frequency pi/T = {nyq:.6g} rad/s of the sampled plants (T = {T:g} s)"
    if dom is not None and np.any(dom >= nyq * (1 - 1e-12)):
        w = float(dom[dom >= nyq * (1 - 1e-12)][0])
        raise InputError(f"design frequency {w:g} rad/s is at or above {tail}")
    for k, s in enumerate(specs):
        band = getattr(s, "omega", None)
        if band is not None and band[-1] >= nyq * (1 - 1e-12):
            raise InputError(f"spec {k} ({s.kind}): its band reaches {float(band[-1]):g} rad/s, at or above {tail}")
    for name, arr in (("omega", omega), ("extra_omega", extra)):
        if arr is None:
            continue
        a = np.atleast_1d(np.asarray(arr, dtype=float)).ravel()
        if np.any(a > nyq * (1 + 1e-12)):
            raise InputError(f"{name}: {float(a[a > nyq * (1 + 1e-12)][0]):g} rad/s is above {tail}; a sampled "
                             "loop is verified on (0, pi/T]")


# ------------------------------------------------------------------ stability
def z_closed_loop_roots(num_p: np.ndarray, den_p: np.ndarray, nc: np.ndarray, dc: np.ndarray
                        ) -> tuple[list[np.ndarray], list[int], np.ndarray]:
    """Roots in z of ``d_G d_H + n_G n_H`` for every plant row, the ill-posed rows, and each row's largest ``|z|``.

    Rows of equal degree are solved together: their monic companion
    matrices are stacked into one ``(k, N, N)`` array for one
    :func:`numpy.linalg.eigvals` call (no loop over the plants).  A row whose
    leading coefficient cancels (``1 + G(inf) H(inf) = 0``: a non-causal
    closed loop) is ill-posed and gets no roots.

    Examples
    --------
    >>> r, ill, mag = z_closed_loop_roots(np.array([[0.0, 1.0]]), np.array([[1.0, -1.0]]), np.array([0.5]),
    ...                                   np.array([1.0]))
    >>> r[0].round(12).tolist(), ill, mag.tolist()             # z - 1 + 0.5 = 0
    ([(0.5+0j)], [], [0.5])
    """
    from ..limits import polymul_rows

    dd = polymul_rows(np.atleast_2d(den_p), dc)
    nn = polymul_rows(np.atleast_2d(num_p), nc)
    w = max(dd.shape[1], nn.shape[1])
    dd = np.pad(dd, ((0, 0), (w - dd.shape[1], 0)))
    nn = np.pad(nn, ((0, 0), (w - nn.shape[1], 0)))
    char, scale = dd + nn, np.abs(dd) + np.abs(nn)
    n = char.shape[0]
    has = scale > 0
    first = np.where(has.any(axis=1), np.argmax(has, axis=1), w - 1)
    lead = char[np.arange(n), first]
    ill = np.abs(lead) <= _LEAD_RTOL * scale[np.arange(n), first]
    roots: list[np.ndarray] = [np.empty(0, dtype=complex)] * n
    mag = np.where(ill, np.inf, 0.0)
    for f in np.unique(first[~ill]):
        idx = np.flatnonzero((first == f) & ~ill)
        c = char[idx, f:] / char[idx, f:f + 1]
        deg = c.shape[1] - 1
        if deg == 0:
            continue
        comp = np.zeros((idx.size, deg, deg))
        comp[:, 0, :] = -c[:, 1:]
        if deg > 1:
            comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
        ev = np.linalg.eigvals(comp).astype(complex)
        mag[idx] = np.max(np.abs(ev), axis=1)
        for i, j in enumerate(idx):
            roots[j] = ev[i]
    return roots, [int(j) for j in np.flatnonzero(ill)], mag


@dataclass(frozen=True, eq=False)
class SampledStability:
    """Closed-loop stability of a sampled family: the z roots, and the w' cross-check.

    Attributes
    ----------
    family : FamilyStability
        The verdicts (``status``), the closed-loop poles in z (``poles``) and
        ``max_real_pole`` = largest ``|z|`` minus 1 (negative: stable).
    magnitude : ndarray
        Largest ``|z|`` of every plant's closed-loop poles (``nan`` without a model).
    w : FamilyStability or None
        The w' cross-check (its poles are in the w' plane).
    """

    family: Any
    magnitude: np.ndarray
    w: Any = None


def sampled_stability(z_models: Any, w_models: Any, loop: SampledLoop, ref: tuple[float, float]
                      ) -> SampledStability:
    """Stability of every plant of ``z_models`` with the discrete controller of ``loop``.

    Per plant: the z roots (:func:`z_closed_loop_roots`) say stable if every
    ``|z| < 1 - 1e-9``, unstable if some ``|z| > 1 + 1e-9`` or the loop is
    ill-posed, and nothing in between; the w' cross-check
    (:func:`~.stability.family_stability` on the w' images, with its error
    bounds) says stable if every ``Re w < 0``.  Where one of them is silent
    the other decides; where they disagree the plant is undecided (noted).

    Examples
    --------
    >>> import control
    >>> from qftopt.zoh import SampledModels
    >>> m = SampledModels(np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[1.0, -1.0], [1.0, -1.0]]), 0.1)
    >>> sl = sampled_loop(control.tf([0.5], [1.0], 0.1), None, 0.1)
    >>> st = sampled_stability(m, w_image(m), sl, (0.1, 10.0))
    >>> st.family.status, st.magnitude.round(12).tolist()
    ((True, True), [0.5, 0.5])
    """
    from .stability import FamilyStability, family_stability, plant_rows

    num, den = np.asarray(z_models.num, float), np.asarray(z_models.den, float)
    n = num.shape[0]
    roots, ill, mag = z_closed_loop_roots(num, den, *loop.ctrl_z)
    # verdicts as codes: 1 stable, 0 unstable, -1 undecided
    zc = np.where(mag < 1 - _UNIT_TOL, 1, np.where(mag > 1 + _UNIT_TOL, 0, -1))
    notes: list[str] = []
    w_st = None
    if loop.w_improper:
        notes.append("the controller (or prefilter) has a pole at z = -1, improper in w': the closed-loop roots "
                     "in z decide alone (no w' cross-check)")
    else:
        try:
            w_st = family_stability(plant_rows(w_models), loop.ctrl_w, w_lo=ref[0], w_hi=ref[1], nyquist=False)
        except (InputError, np.linalg.LinAlgError) as exc:     # pragma: no cover - defensive
            notes.append(f"the w' cross-check of stability failed ({exc}); the z roots decide alone")
    wc = (np.full(n, -1) if w_st is None else
          np.array([-1 if s is None else int(bool(s)) for s in w_st.status], dtype=int))
    ill_mask = np.zeros(n, bool)
    ill_mask[ill] = True
    clash = (zc >= 0) & (wc >= 0) & (zc != wc) & ~ill_mask
    code = np.where(ill_mask, 0, np.where(clash, -1, np.where(zc >= 0, zc, wc)))
    status = [None if c < 0 else bool(c) for c in code]
    disagree = [int(j) for j in np.flatnonzero(clash)]
    if disagree:
        notes.append(f"the closed-loop roots in z and the w' eigenvalue check disagree for plants "
                     f"{_index_list(disagree)}: stability undecided")
    near = [int(j) for j in np.flatnonzero((zc < 0) & ~ill_mask)]
    if near:
        notes.append(f"plants {_index_list(near)}: a closed-loop pole within 1e-9 of the unit circle; decided by "
                     "the w' eigenvalue check" + ("" if w_st is not None else " (not available)"))
    if ill:
        notes.append(f"plants {_index_list(ill)}: 1 + G(inf) H(inf) = 0, the sampled closed loop is not causal "
                     "(ill-posed)")
    fs = FamilyStability(tuple(status), mag - 1.0, tuple(roots), tuple(ill), (), (), tuple(disagree), None,
                         np.asarray(w_st.nyquist_rhp) if w_st is not None else np.full(n, np.nan), tuple(notes),
                         tuple(np.full(r.size, np.nan) for r in roots))
    return SampledStability(fs, mag, w_st)


def z_stable(den: np.ndarray) -> bool:
    """Whether a discrete system with denominator ``den`` (in z) is asymptotically stable (``|z| < 1``).

    Examples
    --------
    >>> z_stable(np.array([1.0, -0.5])), z_stable(np.array([1.0, -1.0]))
    (True, False)
    """
    d = np.trim_zeros(np.asarray(den, float), "f")
    if d.size <= 1:
        return True
    return bool(np.max(np.abs(np.roots(d))) < 1 - _UNIT_TOL)


# ------------------------------------------------------------------ the frequency grid and the limits
def _weight_scales(specs: Sequence[Any]) -> np.ndarray:
    """Pole and zero magnitudes (rad/s) of the specs' transfer-function tolerances."""
    from ..specs import Tracking
    from .frequency import _root_magnitudes

    parts = []
    for spec in specs:
        tfs = [spec.lower, spec.upper] if isinstance(spec, Tracking) else [getattr(spec, "bound", None)]
        for t in tfs:
            t = getattr(t, "value", t)
            if hasattr(t, "num") and hasattr(t, "den"):
                parts += [_root_magnitudes(np.asarray(t.num[0][0], float)),
                          _root_magnitudes(np.asarray(t.den[0][0], float))]
    sc = np.concatenate(parts) if parts else np.zeros(0)
    return sc[np.isfinite(sc) & (sc > 0)]


def _merge(grid: np.ndarray, anchors: np.ndarray, rtol: float = 1e-11) -> np.ndarray:
    """``grid`` and ``anchors`` sorted, grid points within ``rtol`` of an anchor dropped (the anchor stays)."""
    a = np.unique(anchors)
    g = np.unique(grid)
    if a.size and g.size:
        i = np.clip(np.searchsorted(a, g), 1, a.size) - 1
        j = np.clip(i + 1, 0, a.size - 1)
        near = (np.abs(g - a[i]) <= rtol * g) | (np.abs(g - a[j]) <= rtol * g)
        g = g[~near]
    if g.size > 1:          # the rounding of unwarp(warp(.)) leaves near-copies of the lattice points
        g = g[np.r_[True, np.diff(g) > rtol * g[1:]]]
    return np.unique(np.concatenate([g, a]))


def sampled_grid(fam: Any, specs: Sequence[Any], dom: np.ndarray | None, omega: Any, extra: Any,
                 loop: SampledLoop, stab: SampledStability | None) -> tuple[Any, str]:
    """The verification grid on ``(0, pi/T]`` and the limit mode (``Coverage.limits``).

    Planned in the w' frequency ``nu = warp(omega)`` by
    :func:`~.frequency.plan_grid` on the w' images of the plants, the
    controller and the prefilter (the design frequencies, the spec bands'
    ends, ``extra`` and the spec tolerances' corner frequencies below
    ``pi/T`` warped as anchors; the w' closed-loop poles for the resonance
    refinement), mapped back with ``unwarp``; the physical anchors and
    ``pi/T`` itself are grid points.
    """
    from ..wplane import unwarp, warp
    from .frequency import GridPlan, plan_grid
    from .stability import plant_rows

    T, nyq = loop.T, loop.nyquist
    banded = all(getattr(s, "omega", None) is not None for s in specs)
    if omega is not None:
        grid = np.unique(np.atleast_1d(np.asarray(omega, dtype=float)).ravel())
        if grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
            raise InputError("omega must be positive finite frequencies in rad/s")
        return GridPlan(grid, (grid[0], grid[-1]), math.inf, "the grid given (omega=)"), "grid"
    if fam.response is None:
        return GridPlan(np.asarray(fam.fixed_values[0], float), (0, 0), math.inf,
                        "the design frequencies (frequency-response data)"), "none" if banded else "sampled"
    anchors = [np.asarray(dom, float)] if dom is not None else []
    anchors += [s.omega[[0, -1]] for s in specs if getattr(s, "omega", None) is not None]
    if extra is not None:
        anchors.append(np.atleast_1d(np.asarray(extra, float)).ravel())
    if not anchors:
        raise InputError("no frequencies to build the grid from: give omega= or design_omega= "
                         "(or specs with frequency lists)")
    phys = np.concatenate(anchors)
    phys = phys[(phys > 0) & (phys <= nyq)]
    sc = _weight_scales(specs)
    below = np.concatenate([phys, sc])
    below = below[(below > 0) & (below < nyq * (1 - 1e-9))]
    wm = fam.w_models
    rows = plant_rows(wm) if wm is not None else []
    poles = list(stab.w.poles) if stab is not None and stab.w is not None else []
    probe = None
    if not rows:
        def probe(nu: np.ndarray) -> np.ndarray:
            w = np.minimum(unwarp(nu, T), nyq)
            return np.nanmax(np.abs(loop.g_eval(w)[:, None] * fam.evaluate(w)), axis=1)
    nu_anchor = warp(below, T) if below.size else np.array([warp(0.5 * nyq, T)])
    plan = plan_grid(design_omega=nu_anchor, specs=[], rows=rows, controller=loop.ctrl_w, prefilter=loop.pf_w,
                     poles=poles, extra=None, probe=probe, models=wm)
    grid = unwarp(plan.omega, T)
    grid = _merge(grid[(grid > 0) & (grid < nyq)], np.concatenate([phys, [nyq]]))
    d_lo, d_hi = (float(x) for x in unwarp(np.array(plan.dense, float), T))
    desc = (f"planned in the w' frequency nu = (2/T) tan(omega T/2) ({plan.description}, in nu) and mapped back: "
            f"dense over [{d_lo:.3g}, {d_hi:.4g}] rad/s and toward pi/T = {nyq:.6g} rad/s, which is a grid point")
    if banded:
        return GridPlan(grid, (d_lo, d_hi), math.inf, desc), "none"
    if not rows:
        return GridPlan(grid, (d_lo, d_hi), math.inf, desc), "sampled"
    return GridPlan(grid, (d_lo, d_hi), math.inf, desc), "exact" if fam.exact_models else "models"


def sampled_limits(fam: Any, specs: Sequence[Any], loop: SampledLoop, mode: str) -> list[dict]:
    """Limit margins ``{"0": z = 1, "inf": z = -1}`` (per plant) of every band-less spec, from the w' images
    (:func:`qftopt.limits.spec_limits` with ``nyquist_omega = pi/T``)."""
    from ..limits import spec_limits

    out: list[dict] = []
    for s in specs:
        if mode not in ("exact", "models") or getattr(s, "omega", None) is not None:
            out.append({})
            continue
        out.append(spec_limits(s, fam.w_models, loop.ctrl_w, loop.pf_w, nyquist_omega=loop.nyquist))
    return out


# ------------------------------------------------------------------ stability of the searched plants and of the box
def _reference_band(dom: np.ndarray | None, grid: np.ndarray, T: float) -> tuple[float, float]:
    """The w' reference band (nu) of the eigenvalue checks (Nyquist contour of a tie-break)."""
    from ..wplane import warp

    ref = dom if dom is not None and dom.size else grid
    ref = np.asarray(ref, float)
    ref = ref[(ref > 0) & (ref < math.pi / T * (1 - 1e-9))]
    if not ref.size:
        ref = np.array([0.5 * math.pi / T])
    nu = warp(ref, T)
    return float(nu.min()), float(nu.max())


def sampled_visited_stability(fam: Any, outcomes: Sequence[Any], loop: SampledLoop, ref: tuple[float, float]
                              ) -> tuple[list[dict], int, list[str]]:
    """Stability (z roots, w' cross-check) of every plant the worst-case search visited."""
    pts = [v for o in outcomes for v in o.visited]
    if not pts:
        return [], 0, []
    X = np.unique(np.round(np.array(pts), 12), axis=0)
    names = fam.plant.uncertain_names
    zm = fam.plant.z_models({k: X[:, j] for j, k in enumerate(names)})
    if zm is None:
        return [], len(X), ["no models for the searched plants: their stability was not checked"]
    st = sampled_stability(zm, w_image(zm), loop, ref)
    bad = [j for j, s in enumerate(st.family.status) if s is False]
    return [{k: float(X[j, i]) for i, k in enumerate(names)} for j in bad], len(X), []


_NO_PROOF = "no interval proof of zero exclusion for sampled plants"


def sampled_box_stability(fam: Any, stab: SampledStability | None, grid: np.ndarray, loop: SampledLoop,
                          ref: tuple[float, float], enabled: bool) -> Any:
    """Stability over a sampled box: the search for a plant with ``1 + L(exp(j omega T)) = 0`` between the
    samples (:func:`~.zero_exclusion.box_stability` without the proof), an unstable one confirmed by its
    z roots; else ``"sampled"``, saying that no proof exists for sampled plants."""
    from .zero_exclusion import BoxStability, box_stability

    T = loop.T
    if fam.kind == "frd":
        return BoxStability("sampled", "frequency-response data: the plants are known at the design frequencies only",
                            dt=T)
    if fam.kind != "box" or fam.plant is None:
        return BoxStability("sampled", "the family is given by its samples (no parameter box between them)", dt=T)
    if stab is None:
        return BoxStability("sampled", "no plant models", dt=T)
    status = stab.family.status
    if not fam.plant.uncertain_names:
        return (BoxStability("proved", "the box is a single plant, checked by its closed-loop roots in z", dt=T)
                if all(s is True for s in status) else
                BoxStability("sampled", "the plant's closed loop is not proven stable", dt=T))
    if not enabled:
        return BoxStability("sampled", f"the box check was not requested (prove_stability=False); {_NO_PROOF}",
                            dt=T)
    if loop.w_improper:
        return BoxStability("sampled", f"{_NO_PROOF}; the controller has a pole at z = -1, so the search between "
                            "the samples was not run", dt=T)
    names = fam.plant.uncertain_names
    cols = [fam.samples.names.index(k) for k in names]
    theta = np.asarray(fam.samples.values[:, cols], dtype=float)
    box = box_stability(fam.plant, theta, status, grid, fam.evaluate, loop.ctrl_w, loop.g_eval, ref,
                        anchor_index=fam.nominal_index, prove=False)
    if box.status == "violated":
        th = np.array([[box.counterexample[k] for k in names]])
        zm = fam.plant.z_models({k: th[:, j] for j, k in enumerate(names)})
        _, _, mag = z_closed_loop_roots(np.asarray(zm.num, float), np.asarray(zm.den, float), *loop.ctrl_z)
        return replace(box, counterexample_max_real_pole=float(mag[0]) - 1.0, dt=T)
    if box.status == "sampled":
        if box.reason != "the proof was not requested":        # e.g. no stable sampled plant to start from
            return replace(box, reason=f"{_NO_PROOF}; {box.reason}", dt=T)
        found = ("" if not np.isfinite(box.min_distance) else
                 f"; the search between the samples found no plant on the stability boundary (smallest "
                 f"|1 + L|/(1 + |L|) = {box.min_distance:.3g} at omega = {box.at_omega:.5g} rad/s)")
        return replace(box, reason=_NO_PROOF + found, dt=T)
    return replace(box, dt=T)


# ------------------------------------------------------------------ between the samples: the hybrid loop
@dataclass(frozen=True, eq=False)
class IntersampleCheck:
    """The hybrid loop (continuous plants, zero-order hold, the discrete controller) between the samples.

    Unit-step responses of the simulated plants by
    :func:`qftopt.hybrid.hybrid_step` (exact between the samples at the
    grid points, delays included).

    Attributes
    ----------
    dt : float
        The sample time ``T``.
    t_end : float
        Simulated time (s).
    points_per_sample : int
    parameters : tuple of dict
        The uncertain parameters of every simulated plant (the box's edges and
        its nominal; empty dicts for plants given as models).
    ripple : ndarray
        Per plant, the inter-sample ripple of :class:`~qftopt.hybrid.HybridResponse`
        (the excursion of ``y(t)`` beyond the interval spanned by the two
        neighbouring samples; a fraction of the unit step).
    peak, peak_samples : ndarray
        Per plant, ``max_t y(t)`` on the fine grid and ``max_k y(kT)``.
    status : str
        ``"ok"``, or ``"nonfinite"`` (an unstable loop overflowed).
    time_s : float
        Time of the simulation (information).
    response : HybridResponse
        The simulation itself (``t``, ``y``, ``u``, ``y_samples``).

    Examples
    --------
    >>> c = IntersampleCheck(0.1, 5.0, 20, ({"k": 1.0},), np.array([0.02]), np.array([1.1]), np.array([1.05]), "ok")
    >>> round(c.worst_ripple, 3), round(c.peak_excess, 3), c.worst_parameters
    (0.02, 0.05, {'k': 1.0})
    """

    dt: float
    t_end: float
    points_per_sample: int
    parameters: tuple
    ripple: np.ndarray
    peak: np.ndarray
    peak_samples: np.ndarray
    status: str
    time_s: float = 0.0
    response: Any = field(default=None, repr=False)
    notes: tuple = ()

    @property
    def n_plants(self) -> int:
        """Plants simulated."""
        return int(np.size(self.ripple))

    @property
    def worst_plant(self) -> int:
        """Index of the plant of largest ripple."""
        r = np.where(np.isfinite(self.ripple), self.ripple, np.inf)
        return int(np.argmax(r)) if r.size else -1

    @property
    def worst_ripple(self) -> float:
        """The largest inter-sample ripple (``inf`` if a loop overflowed)."""
        j = self.worst_plant
        return float(self.ripple[j]) if j >= 0 and np.isfinite(self.ripple[j]) else (math.inf if j >= 0 else 0.0)

    @property
    def worst_parameters(self) -> dict | None:
        """Parameters of the plant of largest ripple."""
        j = self.worst_plant
        return dict(self.parameters[j]) if 0 <= j < len(self.parameters) else None

    @property
    def peak_excess(self) -> float:
        """Largest ``max_t y(t) - max_k y(kT)`` over the plants: the overshoot the samples do not show."""
        d = np.asarray(self.peak, float) - np.asarray(self.peak_samples, float)
        return float(np.nanmax(d)) if d.size and np.any(np.isfinite(d)) else math.nan

    def describe(self) -> str:
        """One sentence.

        Examples
        --------
        >>> c = IntersampleCheck(0.1, 5.0, 20, ({},), np.array([0.02]), np.array([1.1]), np.array([1.05]), "ok")
        >>> c.describe()[:48]
        'hybrid-loop step responses of 1 plants (continuo'
        """
        par = self.worst_parameters
        who = ("plant " + ", ".join(f"{k} = {v:.6g}" for k, v in par.items())) if par else f"plant {self.worst_plant}"
        if self.status != "ok":
            return (f"hybrid-loop step responses of {self.n_plants} plants: a response overflowed (an unstable "
                    f"loop), {self.t_end:.4g} s simulated.")
        return (f"hybrid-loop step responses of {self.n_plants} plants (continuous plants, zero-order hold, the "
                f"sampled controller; {self.t_end:.4g} s, {self.points_per_sample} points a period): largest "
                f"inter-sample ripple {self.worst_ripple:.3g} of the unit step ({who}), largest peak between the "
                f"samples above the sampled peak {self.peak_excess:.3g}.")

    def to_dict(self) -> dict:
        """JSON-ready dict (without the simulated signals)."""
        return {"dt": self.dt, "t_end": float(self.t_end), "points_per_sample": int(self.points_per_sample),
                "n_plants": self.n_plants, "status": self.status,
                "worst_ripple": _jsonable_float(self.worst_ripple), "worst_parameters": self.worst_parameters,
                "peak_excess": _jsonable_float(self.peak_excess),
                "ripple": [_jsonable_float(r) for r in np.asarray(self.ripple, float)],
                "parameters": [dict(p) for p in self.parameters], "time_s": float(self.time_s),
                "notes": list(self.notes), "text": self.describe()}


def _continuous_of(family: Any) -> Any:
    """The continuous plant (UncertainPlant) or models (RationalModels) behind a family, or None."""
    from ..plant import RationalModels, UncertainPlant
    from ..templates import TemplateSet

    if isinstance(family, (UncertainPlant, RationalModels)):
        return family
    if isinstance(family, TemplateSet):
        if family.plant is not None:
            return _continuous_of(family.plant)
        return family.models if isinstance(family.models, RationalModels) else None
    return getattr(family, "continuous", None)


def _edge_samples(plant: Any, max_plants: int) -> tuple[Any, list[str]]:
    """The box's vertices and edge points, with the nominal: at most ``max_plants`` plants."""
    d = len(plant.uncertain_names)
    notes: list[str] = []
    if d == 0:
        return plant.sample("grid"), notes
    n_vert, n_edges = 2 ** d, d * 2 ** (d - 1)
    m = 2
    while n_vert + n_edges * (m + 1 - 2) + 1 <= max_plants:
        m += 1
    pts = plant.sample("edges", points=m, include_nominal=False).values
    unc = [plant.parameter_names.index(k) for k in plant.uncertain_names]
    nominal = np.array([[plant.nominal[k] for k in plant.parameter_names]])
    if pts.shape[0] + 1 > max_plants:
        notes.append(f"{pts.shape[0]} vertices and edge points exceed max_plants = {max_plants}: the first "
                     f"{max_plants - 1} are simulated")
        pts = pts[:max_plants - 1]
    allpts = np.concatenate([nominal, pts])
    _, first = np.unique(np.round(allpts[:, unc], 12), axis=0, return_index=True)
    return plant.sample("list", points=allpts[np.sort(first)]), notes


def intersample(family: Any, controller: Any, prefilter: Any = None, *, t_end: float | None = None,
                points_per_sample: int = 20, max_plants: int = _INTERSAMPLE_MAX) -> IntersampleCheck:
    """Simulate the hybrid loop between the samples for the family's edges and nominal.

    The continuous plants (a :class:`~qftopt.sampled.SampledPlant`'s
    ``continuous``, a template set's plant, an
    :class:`~qftopt.plant.UncertainPlant` or :class:`~qftopt.plant.RationalModels`
    given directly) are driven by the discrete controller through a
    zero-order hold (:func:`qftopt.hybrid.hybrid_step`, exact, delays
    included); for a box, its vertices, points on its edges and its nominal,
    ``max_plants`` at most.

    Parameters
    ----------
    family : SampledPlant, TemplateSet, UncertainPlant or RationalModels
    controller, prefilter : control.TransferFunction
        Discrete (``dt = T``); the prefilter optional.
    t_end : float, optional
        Simulated time (s).  Default: ten time constants of the slowest
        closed-loop pole in z of the simulated plants (``-T / ln |z|``), at
        least 50 and at most 2000 periods.
    points_per_sample : int
        Grid points a period (the ripple is measured on them).
    max_plants : int

    Returns
    -------
    IntersampleCheck

    Raises
    ------
    InputError
        No continuous plant is known (a plant given in z, sampled templates
        without a plant), or a controller that is not discrete.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("100/(s**2 + s + 100)", {})
    >>> c = intersample(p, control.tf([0.375, 0.0], [1.0, -1.0], 0.25), t_end=4.0)   # slow sampling, light mode
    >>> c.status, round(c.worst_ripple, 2)
    ('ok', 0.25)
    """
    import time

    from ..hybrid import hybrid_step
    from ..plant import RationalModels
    from ..timebase import timebase_of
    from ..zoh import zoh_equivalent

    T = timebase_of(controller)
    if not isinstance(T, float):
        raise InputError("intersample: the controller must be discrete (a control.TransferFunction with dt = T > 0)")
    fdt = sampled_dt(family)
    if fdt is not None and not math.isclose(fdt, T, rel_tol=1e-9):
        raise InputError(f"intersample: the controller's dt = {T:g} s differs from the family's dt = {fdt:g} s")
    cont = _continuous_of(family)
    if cont is None:
        raise InputError("intersample: the continuous plants are not known (a plant given in z, or sampled "
                         "templates without their continuous plant): the loop between the samples cannot be "
                         "simulated")
    notes: list[str] = []
    if isinstance(cont, RationalModels):
        models, params = cont, tuple({} for _ in range(len(cont)))
        if len(models) > max_plants:
            notes.append(f"the first {max_plants} of {len(models)} plants are simulated")
            idx = np.arange(max_plants)
            models = RationalModels(models.num[idx], models.den[idx], models.delay[idx])
            params = params[:max_plants]
    else:
        if not cont.is_rational:
            raise InputError("intersample: the continuous plant is not rational times a delay: no exact simulation")
        samples, more = _edge_samples(cont, int(max_plants))
        notes += more
        models = samples.models
        unc = [samples.names.index(k) for k in cont.uncertain_names]
        params = tuple({k: float(samples.values[j, c]) for k, c in zip(cont.uncertain_names, unc)}
                       for j in range(len(samples)))
    if t_end is None:
        zm = zoh_equivalent(models, T)
        cz = discrete_coefficients(controller, "controller", T)
        roots, _, _ = z_closed_loop_roots(np.asarray(zm.num, float), np.asarray(zm.den, float), *cz)
        mags = np.concatenate([np.abs(r) for r in roots] + [np.zeros(1)])
        slow = float(np.max(mags[mags < 1.0], initial=0.0))
        tau = -T / math.log(slow) if slow > 0 else T
        t_end = float(np.clip(10.0 * tau, 50 * T, 2000 * T))
    t0 = time.perf_counter()
    r = hybrid_step(models, controller, prefilter, t_end=float(t_end), points_per_sample=int(points_per_sample), dt=T)
    with np.errstate(all="ignore"):
        peak = np.max(np.where(np.isfinite(r.y), r.y, np.inf), axis=1)
        peak_s = np.max(np.where(np.isfinite(r.y_samples), r.y_samples, np.inf), axis=1)
    return IntersampleCheck(T, float(t_end), int(points_per_sample), params, np.asarray(r.ripple, float), peak, peak_s,
                            r.status, time.perf_counter() - t0, r, tuple(notes))


# ------------------------------------------------------------------ the c2d of a continuous design
@dataclass(frozen=True, eq=False)
class C2DRow:
    """One discretization of a continuous design and its verification on the sampled family.

    Attributes
    ----------
    method : str
        ``"zoh"``, ``"tustin"``, ``"tustin_prewarp"``, ``"matched"`` (or
        ``"continuous"``: the continuous design on the continuous family, for reference).
    controller, prefilter : control.TransferFunction or None
        ``G_d`` (and ``F_d``), or None when the method failed.
    verification : Verification or None
    k_nyquist : float
        ``|G_d(-1)|``, the controller's gain at the Nyquist frequency (what
        multiplies sensor noise just below ``pi/T``); ``nan`` for the
        continuous row.
    error : str or None
        Why the method gave no controller (e.g. a pole at ``s = 2/T``).
    """

    method: str
    controller: Any
    prefilter: Any
    verification: Any
    k_nyquist: float
    error: str | None = None

    @property
    def success(self) -> bool:
        """The discrete design is verified (specs and stability)."""
        return bool(self.verification is not None and self.verification.success)

    @property
    def worst_margin_db(self) -> float:
        """Worst spec margin (dB; positive: violated by that much)."""
        return float("nan") if self.verification is None else float(self.verification.worst_margin_db)

    @property
    def misses_by_db(self) -> float:
        """How much the specs are missed by (dB, 0 when they hold)."""
        m = self.worst_margin_db
        return m if math.isnan(m) else max(0.0, m)

    @property
    def k_nyquist_db(self) -> float:
        """``20 log10 |G_d(-1)|`` (``-inf`` for a zero at ``z = -1``)."""
        with np.errstate(divide="ignore"):
            return float(20.0 * np.log10(self.k_nyquist)) if np.isfinite(self.k_nyquist) else float("nan")

    def to_dict(self) -> dict:
        """JSON-ready dict (the controller as ``num``, ``den``, ``dt``)."""
        def tf(g: Any) -> dict | None:
            if g is None:
                return None
            return {"num": [float(c) for c in np.asarray(g.num[0][0], float)],
                    "den": [float(c) for c in np.asarray(g.den[0][0], float)], "dt": None if not g.dt else float(g.dt)}
        return {"method": self.method, "success": self.success, "worst_margin_db": _jsonable_float(self.worst_margin_db),
                "misses_by_db": _jsonable_float(self.misses_by_db), "k_nyquist": _jsonable_float(self.k_nyquist),
                "k_nyquist_db": _jsonable_float(self.k_nyquist_db), "controller": tf(self.controller),
                "prefilter": tf(self.prefilter), "error": self.error,
                "verification": None if self.verification is None else self.verification.to_dict()}


@dataclass(frozen=True, eq=False)
class C2DCheck:
    """Result of :func:`c2d_check`: every discretization of a continuous design, verified in z.

    Attributes
    ----------
    dt : float
    rows : tuple of C2DRow
        One per method, in the order asked.
    continuous : C2DRow or None
        The continuous design verified on the continuous family (when one was given).
    prewarp_omega : float or None
        The frequency of ``"tustin_prewarp"`` (rad/s).
    notes : tuple of str
        E.g. the design frequencies at or above ``pi/T`` left out of the sampled verifications.

    Examples
    --------
    >>> r = C2DCheck(0.1, (C2DRow("zoh", None, None, None, float("nan"), "failed"),))
    >>> r.summary().splitlines()[0].startswith("| design ")
    True
    """

    dt: float
    rows: tuple
    continuous: Any = None
    prewarp_omega: float | None = None
    notes: tuple = ()

    def __getitem__(self, method: str) -> C2DRow:
        for r in self.rows:
            if r.method == method:
                return r
        raise KeyError(method)

    @property
    def success(self) -> tuple[str, ...]:
        """The methods whose discrete design is verified."""
        return tuple(r.method for r in self.rows if r.success)

    def summary(self) -> str:
        """A markdown table: per method, verified or not, by how much it misses, where, and ``|G_d(-1)|``."""
        lines = ["| design | verified | stable (largest closed-loop pole) | worst margin (dB) | misses by (dB) "
                 "| worst point | k at Nyquist, abs(G(-1)) (dB) |", "|---|---|---|---:|---:|---|---:|"]
        for r in ([self.continuous] if self.continuous is not None else []) + list(self.rows):
            v = r.verification
            if v is None:
                lines.append(f"| {r.method} | error | | | | {r.error} | |")
                continue
            if v.dt is None:
                fin = v.max_real_pole[~np.isnan(v.max_real_pole)]
                pole = f"Re s = {fin.max():.4g}" if fin.size else ""
            else:
                mag = v.max_pole_magnitude
                pole = f"abs(z) = {np.nanmax(mag):.6g}" if mag is not None and np.any(~np.isnan(mag)) else ""
            stab = {True: "yes", False: "NO", None: "undecided"}[v.stable]
            worst = max(v.specs, key=lambda c: -math.inf if math.isnan(c.worst_margin_db) else c.worst_margin_db,
                        default=None)
            where = "" if worst is None else f"{worst.kind} " + (worst.worst.describe() if worst.worst is not None
                                                                 else f"at omega = {worst.at_omega:.5g} rad/s")
            kn = "" if math.isnan(r.k_nyquist_db) else f"{r.k_nyquist_db:.2f}"
            lines.append(f"| {r.method} | {'yes' if v.success else 'NO'} | {stab}, {pole} | {v.worst_margin_db:.4g} | "
                         f"{r.misses_by_db:.4g} | {where} | {kn} |")
        lines.append("")
        lines.append(f"T = {self.dt:g} s (pi/T = {math.pi / self.dt:.6g} rad/s); the discrete rows certify the loop "
                     "at the sampling instants" + (f"; tustin_prewarp at {self.prewarp_omega:.5g} rad/s"
                                                   if self.prewarp_omega is not None else "") + ".")
        lines += [f"Note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {"dt": self.dt, "prewarp_omega": self.prewarp_omega, "rows": [r.to_dict() for r in self.rows],
                "continuous": None if self.continuous is None else self.continuous.to_dict(),
                "notes": list(self.notes)}


def _sampled_target(family: Any, T: float) -> tuple[Any, Any, np.ndarray | None]:
    """(sampled family, continuous family or None, design frequencies or None) of :func:`c2d_check`."""
    from ..plant import RationalModels, UncertainPlant
    from ..templates import TemplateSet
    from ..zoh import zoh_equivalent

    dt = sampled_dt(family)
    if dt is not None:
        if not math.isclose(dt, T, rel_tol=1e-9):
            raise InputError(f"c2d_check: the sampled family has dt = {dt:g} s but T = {T:g} s was given")
        return family, None, family.omega if isinstance(family, TemplateSet) else None
    if isinstance(family, UncertainPlant):
        return family.discretize(T), family, None
    if isinstance(family, TemplateSet):
        if family.plant is not None:
            return family.plant.discretize(T), family, family.omega
        if isinstance(family.models, RationalModels):
            zm = zoh_equivalent(family.models, T)
            return (TemplateSet(family.omega, zm.freqresp(family.omega), family.nominal_index, models=zm),
                    family, family.omega)
        raise InputError("c2d_check: these templates have no plant or rational models to sample")
    raise InputError(f"c2d_check needs an UncertainPlant, a TemplateSet or a SampledPlant, got {type(family).__name__}")


def _default_prewarp(G: Any, cont: Any, sampled: Any, T: float) -> float | None:
    """The nominal loop's crossover (first fall of ``|G(j omega) P0|`` through 1) below ``pi/T``."""
    nyq = math.pi / T
    w = np.logspace(math.log10(nyq) - 5, math.log10(0.999 * nyq), 2000)
    g = np.asarray(G(1j * w), dtype=complex).ravel()
    if cont is not None:
        from .family import family_of

        fam = family_of(cont, {"method": "grid", "points": 2} if hasattr(cont, "uncertain_names") else None, None)
    else:
        from .family import family_of

        fam = family_of(sampled, None, None)
    try:
        p0 = fam.evaluate(w)[:, fam.nominal_index]
    except InputError:
        return None
    mag = np.abs(g * p0)
    down = np.flatnonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))
    return float(w[down[0]]) if down.size else None


def c2d_check(family: Any, specs: Sequence[Any], controller: Any, T: float, methods: Sequence[str] = C2D_METHODS,
              *, prefilter: Any = None, prewarp_omega: float | None = None, continuous: bool = True,
              **verify_kwargs: Any) -> C2DCheck:
    """Verify the discretizations of a continuous design on the sampled family.

    For each method, ``G_d = qft.discretize_controller(G, T, method)`` (and
    the prefilter by the same method) is verified with :func:`qftopt.verify`
    on the sampled family (``UncertainPlant.discretize(T)``: the ZOH
    equivalents of the box), i.e. in z on ``(0, pi/T]``: a user sees at once
    whether the c2d of the continuous design still meets the specs, by how
    much it misses, and what it costs at the Nyquist frequency,
    ``|G_d(-1)|``.

    Parameters
    ----------
    family : UncertainPlant, TemplateSet or SampledPlant
        The continuous family (sampled here with a zero-order hold), or the
        sampled one (``dt = T``).
    specs : sequence of Spec
    controller : control.TransferFunction
        The continuous design ``G``.
    T : float
        Sample time (s).
    methods : sequence of str
        Of ``"zoh"``, ``"tustin"``, ``"tustin_prewarp"``, ``"matched"``.
    prefilter : control.TransferFunction, optional
        The continuous prefilter, discretized by the same method.
    prewarp_omega : float, optional
        Frequency of ``"tustin_prewarp"``; default: the crossover of the
        nominal loop ``|G(j omega) P0| = 1`` (the first fall through 1 below
        ``pi/T``).
    continuous : bool
        Also verify the continuous design on the continuous family (a
        reference row; only when a continuous family is given).
    **verify_kwargs
        Passed to :func:`qftopt.verify` (``design_omega``, ``plants``, ...).  The
        design frequencies at or above ``pi/T`` are left out of the sampled
        verifications (said in ``notes``); a spec band reaching ``pi/T`` is an
        InputError.

    Returns
    -------
    C2DCheck

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
    >>> G = control.tf([2.0, 1.0], [0.05, 1.0])
    >>> r = c2d_check(p, [qft.RobustStability(1.5)], G, 0.05, ("tustin", "zoh"), design_omega=[0.5, 2.0])  # doctest: +SKIP
    >>> print(r.summary())  # doctest: +SKIP
    """
    import control

    from ..discretize import discretize_controller
    from . import verify

    if not isinstance(controller, control.TransferFunction) or not controller.isctime(strict=True):
        raise InputError("c2d_check: the design must be a continuous control.TransferFunction (dt = 0); "
                         "a discrete one is verified directly with qft.verify")
    bad = [m for m in methods if m not in C2D_METHODS]
    if bad:
        raise InputError(f"c2d_check: unknown method {bad[0]!r}; the methods are {', '.join(C2D_METHODS)}")
    sampled, cont, dom = _sampled_target(family, float(T))
    kw = dict(verify_kwargs)
    if dom is not None:
        kw.setdefault("design_omega", dom)
    pw = prewarp_omega
    if "tustin_prewarp" in methods and pw is None:
        pw = _default_prewarp(controller, cont, sampled, float(T))
    ref = None
    if continuous and cont is not None:
        v = verify(cont, specs, controller, prefilter=prefilter, **kw)
        ref = C2DRow("continuous", controller, prefilter, v, float("nan"))
    notes: list[str] = []
    if kw.get("design_omega") is not None:
        d = np.atleast_1d(np.asarray(kw["design_omega"], float)).ravel()
        above = d >= math.pi / T * (1 - 1e-12)
        if np.any(above):
            notes.append(f"design frequencies {', '.join(f'{w:g}' for w in d[above])} rad/s are at or above pi/T = "
                         f"{math.pi / T:.6g} rad/s: left out of the sampled verifications")
            kw["design_omega"] = d[~above] if np.any(~above) else None
    rows = []
    for m in methods:
        opt = {"prewarp_omega": pw} if m == "tustin_prewarp" else {}
        try:
            if m == "tustin_prewarp" and pw is None:
                raise InputError("no crossover of the nominal loop below pi/T to prewarp at: give prewarp_omega")
            Gd = discretize_controller(controller, T, m, **opt)
            Fd = None if prefilter is None else discretize_controller(prefilter, T, m, **opt)
        except InputError as exc:
            rows.append(C2DRow(m, None, None, None, float("nan"), str(exc)))
            continue
        v = verify(sampled, specs, Gd, prefilter=Fd, **kw)
        num, den = (np.asarray(c, float) for c in (Gd.num[0][0], Gd.den[0][0]))
        with np.errstate(all="ignore"):
            k = float(abs(np.polyval(num, -1.0) / np.polyval(den, -1.0)))
        rows.append(C2DRow(m, Gd, Fd, v, k))
    return C2DCheck(float(T), tuple(rows), ref, pw, tuple(notes))
