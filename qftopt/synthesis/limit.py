"""The lowest cost of feedback any order reaches, estimated by a high-order convex design.

:func:`hf_gain_limit` designs a controller with ``n_poles`` fixed real poles
log-spaced over and above the design band and a numerator of the same degree
(biproper, every coefficient free) by the convex backend
(:mod:`qftopt.synthesis.convex`, ``move_poles=False``), from a lower-order
design fitted into that basis, and verifies it like every synthesis result.
With the poles fixed the programme is convex in the numerator, and with 8-12
poles spread over the band it can shape the loop almost freely: its verified
``k_hf`` is the asymptote an order sweep is drawn against (``docs/convex.md``).

Sampled templates (``dt = T``): the same in the w' plane (the poles log-spaced over the w'
image of the band, at most the structure's root cap; the start's w' form fitted), the result a
discrete controller.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..controllers import ControllerStructure
from ..exceptions import InputError
from ..specs import Spec
from ..templates import TemplateSet
from .result import SynthesisResult

__all__ = ["hf_gain_limit", "sweep_asymptote", "limit_row", "start_in_basis", "limit_poles", "fit_numerator"]

#: The fixed poles span ``[lo, POLE_SPAN * hi]`` of the design band ``[lo, hi]`` (the convex backend's
#: root range ends at 10 hi: Example 2's 1/2 optimum has ``|p|`` = 840 for a band ending at 100 rad/s).
POLE_SPAN = 10.0


def limit_poles(omega_band: tuple[float, float], n_poles: int) -> np.ndarray:
    """``n_poles`` real poles log-spaced from the band's lower end to :data:`POLE_SPAN` times its top.

    Examples
    --------
    >>> limit_poles((1.0, 100.0), 4).round(1).tolist()
    [-1.0, -10.0, -100.0, -1000.0]
    """
    lo, hi = (float(v) for v in omega_band)
    if n_poles < 1 or not (0 < lo < hi):
        raise InputError(f"hf_gain_limit: need n_poles >= 1 and a band 0 < lo < hi, got {n_poles}, {omega_band}")
    return -np.geomspace(lo, POLE_SPAN * hi, int(n_poles))


def fit_numerator(G: Any, poles: np.ndarray, n_zeros: int, omega: np.ndarray, dt: float | None = None) -> np.ndarray:
    """Numerator (highest power first) of the controller ``N(s) / prod(s - p)`` closest to ``G`` on
    ``omega`` in relative least squares: ``min sum |N(jw)/D(jw) - G(jw)|^2 / |G(jw)|^2``
    (``dt``: ``G`` discrete, the basis in w', both evaluated at ``z = exp(j omega dt)``).

    Examples
    --------
    >>> import control
    >>> num = fit_numerator(control.tf([2.0], [1.0, 1.0]), np.array([-1.0]), 0, np.logspace(-1, 1, 20))
    >>> np.round(num, 9).tolist()
    [2.0]
    """
    from .convex import FixedPoleBasis

    b = FixedPoleBasis(poles, n_zeros, omega, dt)
    om = np.asarray(omega, float)
    g = np.asarray(G(1j * om if dt is None else np.exp(1j * om * dt)), complex).ravel()
    A = b.response(omega) / np.abs(g)[:, None]
    rhs = g / np.abs(g)
    y, *_ = np.linalg.lstsq(np.vstack([A.real, A.imag]), np.r_[rhs.real, rhs.imag], rcond=None)
    return b.numerator(y)


def start_in_basis(start: Any, omega_band: tuple[float, float], n_poles: int) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of ``start`` written with ``n_poles`` poles: its own poles and
    ``n_poles - deg(den)`` more log-spaced inside ``(lo, POLE_SPAN hi)`` of the band ``(lo, hi)``, each
    cancelled by a zero, so the start is represented exactly (stable and minimum phase if it is).

    Examples
    --------
    >>> import control
    >>> num, den = start_in_basis(control.tf([2.0], [1.0, 1.0]), (1.0, 10.0), 2)
    >>> np.roots(den).real.round(3).tolist(), np.roots(num).real.round(3).tolist()
    ([-10.0, -1.0], [-10.0])
    """
    num0 = np.trim_zeros(np.asarray(start.num[0][0], float), "f")
    den0 = np.trim_zeros(np.asarray(start.den[0][0], float), "f")
    extra = int(n_poles) - (den0.size - 1)
    if extra < 0:
        raise InputError(f"hf_gain_limit: the start has {den0.size - 1} poles, more than n_poles = {n_poles}")
    if extra == 0:
        return num0 / den0[0], den0 / den0[0]
    lo, hi = (float(v) for v in omega_band)
    pe = -np.geomspace(lo, POLE_SPAN * hi, extra + 2)[1:-1] if extra > 0 else np.zeros(0)
    cancel = np.real(np.poly(pe))
    return np.polymul(num0, cancel) / den0[0], np.polymul(den0, cancel) / den0[0]


def hf_gain_limit(templates: TemplateSet, specs: Sequence[Spec], start: Any, n_poles: int = 10, *,
                  options: dict | None = None, progress: Any = None) -> SynthesisResult:
    """Verified high-order convex design: the estimate of the lowest ``k_hf`` any order reaches.

    Parameters
    ----------
    templates, specs
        The problem, as for :func:`qftopt.synthesize`.
    start : control.TransferFunction
        A design of lower order that meets the specs (a verified result's ``controller``): it is
        fitted into the fixed-pole basis (:func:`fit_numerator`) and the convex programme starts
        there (phase 1 when the fit violates some row).
    n_poles : int
        Fixed poles: the start's own and log-spaced ones (:func:`start_in_basis`); the numerator
        has as many zeros less the start's relative degree (the same degree for a biproper start:
        ``k_hf`` is compared within one relative degree).
    options : dict, optional
        Options of :func:`qftopt.synthesize` (``time_limit``, ...); ``options["convex"]`` is
        merged over this function's (fixed poles, the warm start only).

    Returns
    -------
    SynthesisResult
        ``structure`` ``n_poles/n_poles``; a success is verified on the whole axis like every
        synthesis result.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
    >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)
    >>> specs = [qft.RobustStability(1.3)]
    >>> low = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1))
    >>> lim = hf_gain_limit(ts, specs, low.controller, n_poles=4)
    >>> bool(lim.success and lim.hf_gain <= low.hf_gain * 1.01)
    True
    """
    import control

    from . import synthesize
    from ..problem import DesignProblem
    from .discrete import plane_tf, templates_dt

    n = int(n_poles)
    dt = templates_dt(templates)
    probe = DesignProblem(templates, list(specs), ControllerStructure(0, 1, dt=dt), "hf_gain")
    band = probe.omega_band
    if dt is not None:          # the basis lives in w': the band's image, the top at most the root cap
        lo_w, hi_w = probe.structure.root_range(band[0], band[1])
        band = (lo_w, min(hi_w, probe.structure.root_cap() / POLE_SPAN))
    num, den = start_in_basis(plane_tf(start), band, n)
    rel = (den.size - 1) - (num.size - 1)      # k_hf is defined per relative degree: keep the start's
    # every coefficient free: the zeros (and the start's poles) may be complex; explore_pairs=False keeps
    # this one structure (the convex backend keeps a structure with complex_pairs=False real)
    st = ControllerStructure(n - rel, n, complex_pairs=True, dt=dt)
    opts = dict(options or {})
    conv = {"move_poles": False, "placements": 0, "presolved": 0, "pole_search": False, "max_iter": 150,
            **dict(opts.pop("convex", {}) or {})}
    warm = control.tf(num, den)
    if dt is not None:
        from ..wplane import tf_from_w

        warm = tf_from_w(warm, dt)
    return synthesize(templates, specs, st, backend="convex", warm_start=warm,
                      options={**opts, "convex": conv, "explore_pairs": False}, raise_on_failure=False,
                      progress=progress)


def limit_row(res: SynthesisResult) -> dict:
    """The JSON row of a limit design: ``success``, ``status``, ``structure``, ``hf_gain``, ``hf_gain_db``,
    ``worst_margin_db``, ``stable``, ``message`` (None where there is no verified design)."""
    v = res.verification
    return {"success": bool(res.success), "status": res.status.value,
            "structure": res.structure.label if res.structure is not None else None,
            "hf_gain": res.hf_gain if res.success else None, "hf_gain_db": res.hf_gain_db if res.success else None,
            "worst_margin_db": None if v is None else v.worst_margin_db,
            "stable": None if v is None else bool(v.stable), "message": res.message}


def sweep_asymptote(templates: TemplateSet, specs: Sequence[Spec], points: Sequence[dict], n_poles: int = 10, *,
                    options: dict | None = None) -> list[dict]:
    """The high-order limit of an order sweep, one per relative degree among its verified points.

    Each relative degree's start is its verified point of lowest ``k_hf`` (``points`` in the form of
    ``qftopt sweep --json``: ``zeros``, ``poles``, ``success``, ``hf_gain``, ``controller``);
    :func:`hf_gain_limit` with ``max(n_poles, poles of the start)`` poles designs from it.

    Returns
    -------
    list of dict
        ``{"relative_degree", "start": "Z/P", "n_poles", "success", "status", "hf_gain",
        "hf_gain_db", "worst_margin_db", "time_s", "message"}``: the asymptote a sweep is drawn
        against (``success`` False: no verified high-order design, the message says why).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
    >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)
    >>> specs = [qft.RobustStability(1.3)]
    >>> r = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1))
    >>> pt = {"zeros": 1, "poles": 1, "success": True, "hf_gain": r.hf_gain,
    ...       "controller": {"num": list(r.controller.num[0][0]), "den": list(r.controller.den[0][0])}}
    >>> lim = sweep_asymptote(ts, specs, [pt], n_poles=4)
    >>> lim[0]["relative_degree"], lim[0]["success"], lim[0]["hf_gain"] <= r.hf_gain * 1.01
    (0, True, True)
    """
    import time

    import control

    best: dict[int, dict] = {}
    for p in points:
        if not p.get("success") or not p.get("controller"):
            continue
        rel = int(p["poles"]) - int(p["zeros"])
        if rel not in best or p["hf_gain"] < best[rel]["hf_gain"]:
            best[rel] = p
    out = []
    for rel, p in sorted(best.items()):
        n = max(int(n_poles), int(p["poles"]))
        t0 = time.perf_counter()
        dt = p["controller"].get("dt")
        start = control.tf(p["controller"]["num"], p["controller"]["den"], *([] if dt is None else [float(dt)]))
        res = hf_gain_limit(templates, specs, start, n, options=options)
        out.append({"relative_degree": rel, "start": f"{p['zeros']}/{p['poles']}", "n_poles": n,
                    **limit_row(res), "time_s": time.perf_counter() - t0})
    return out
