"""The flexible-joint-robot case study end to end: ``qftopt fjr``.

LTIE templates and the paper's specs -> bounds -> verification of every design
(the paper's hand design, and automatic designs when given) on the whole frequency axis
and every template plant -> nonlinear validation (step family against the
tolerances, Table 1 with sin(8t), Monte Carlo over the ±10 % box) ->
``report.md``, ``report.json`` and figures.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import control
import numpy as np

from qftopt._results import compact_repr
from ..bounds import compute_bounds
from ..exceptions import SimulationError
from ..io import write_json
from ..verify import verify
from .equivalent import fit_quality
from .model import FJRParameters, _check_sensing, composite_slow_plant
from .paper import TABLE1, paper_design, paper_problem, tolerance_lower, tolerance_upper
from .simulate import simulate

__all__ = ["Design", "CaseStudy", "run_case_study", "paper_designs", "automatic_designs"]

STEP_T_FINAL = 3.0
SINE_T_FINAL = 5.0
# Parameter sets away from the nominal excite the fast (boundary-layer) modes
# and cost 10-70x more integrator steps; the families run at 1e-9, where the
# worst-case metrics agree with 1e-10 to better than 1e-4 (tests).
MC_TOL = 1e-9


def _quiet(message: str) -> None:
    """The default progress callback: library code never prints (the CLI passes ``print``)."""


@dataclass(frozen=True)
class Design:
    """A slow controller with the prefilters used for the step and the sin(8t) tests.

    Attributes
    ----------
    name : str
    controller : control.TransferFunction
    step_prefilter : control.TransferFunction
        Prefilter for the unit-step tests (the paper's F1 role).
    sine_prefilters : dict
        ``{label: prefilter}`` for the sin(8t) tests (the paper's F2, F3 roles).
    source : str
        Where the design comes from (``"paper"``, ``"qftopt ipopt 2/2"``...).
    """

    name: str
    controller: control.TransferFunction
    step_prefilter: Any
    sine_prefilters: dict
    source: str = "paper"
    info: dict = field(default_factory=dict)


def paper_designs() -> list[Design]:
    """The paper's design: G with F1 (step) and F2, F3 (sin 8t).

    Examples
    --------
    >>> [d.name for d in paper_designs()]
    ['paper G']
    """
    d = paper_design()
    return [Design("paper G", d["G"], d["F1"], {"F2": d["F2"], "F3": d["F3"]}, "paper")]


#: The denser LTIE family the automatic designs are verified on: 17 acceptable outputs (the
#: design's 9 and the 8 between them) x (nominal + 32 box corners + 16 seeded random parameter
#: sets) = 833 plants, a superset of the 297 design plants.
VERIFICATION_FAMILY = {"a_points": 17, "extra_samples": 16, "seed": 1}


def automatic_designs(templates: Any, specs: Any, progress: Callable[[str], None] = _quiet,
                      structures: tuple = ((2, 2),), verification: Any = "dense", *, sensing: str = "torque",
                      parameter_sets: list | None = None, front: bool = True) -> list[Design]:
    """Automatic (qftopt, IPOPT) controllers for the paper's problem, warm-started at the paper's G.

    The prefilters are the paper's F1 (step), F2 and F3 (sin 8t): prefilter
    synthesis is not part of this design step, so the step tests of an
    automatic design measure its feedback with the paper's step prefilter.

    ``verification="dense"`` verifies (and refines) every design on the denser
    LTIE family :data:`VERIFICATION_FAMILY` (a TemplateSet, or ``None`` for the
    design templates, may be given instead), built with the same ``sensing``
    as the templates. Failures are reported (a design that is not verified is
    not returned).

    ``front=True`` adds the effort-accuracy front's design
    (:func:`qftopt.fjr.front_study.front_design`: a 2/2 loop with a
    low-frequency spread spec, a time-domain step prefilter for
    ``parameter_sets`` and least-effort sin(8t) prefilters).
    """
    from ..controllers import ControllerStructure
    from ..synthesis import synthesize

    d = paper_design()
    if isinstance(verification, str) and verification == "dense":
        t0 = time.perf_counter()
        verification, _ = paper_problem(sensing=sensing, **VERIFICATION_FAMILY)
        progress(f"  verification family: {verification.n_plants} LTIE plants "
                 f"({time.perf_counter() - t0:.1f} s)")
    out = []
    for z, p in structures:
        res = synthesize(templates, specs, ControllerStructure(z, p), warm_start=d["G"], raise_on_failure=False,
                         verification=verification, progress=lambda m: progress("  " + m))
        if not res.success:
            progress(f"  qftopt {z}/{p}: {res.status.value}: {res.message}")
            continue
        progress(f"  qftopt {z}/{p}: k_hf = {res.hf_gain:.4g} ({res.hf_gain_db:.1f} dB) in {res.timings['total_s']:.1f} s")
        out.append(Design(f"qftopt {z}/{p}", res.controller, d["F1"], {"F2": d["F2"], "F3": d["F3"]},
                          f"qftopt ipopt {res.structure.label}",
                          {"synthesis": {k: v for k, v in res.to_dict().items() if k != "verification"}}))
    if front:
        from .front_study import front_design

        fd = front_design(templates, specs, verification=verification, sensing=sensing,
                          parameter_sets=parameter_sets if parameter_sets is not None else _param_sets(8, 0),
                          progress=progress)
        if fd is not None:
            out.append(fd)
    return out


def hf_gain(G: control.TransferFunction) -> tuple[float, int]:
    """``(k_hf, r)``: ``k_hf = lim s^r G(s)``, ``r`` the relative degree.

    Examples
    --------
    >>> hf_gain(control.tf([2.0, 1.0], [1.0, 3.0, 0.0]))
    (2.0, 1)
    """
    num = np.trim_zeros(np.asarray(G.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(G.den[0][0], float), "f")
    return float(num[0] / den[0]), int(den.size - num.size)


@dataclass
class CaseStudy:
    """Everything ``qftopt fjr`` computed (also written to ``report.json``)."""

    __repr__ = compact_repr

    out: Path
    timings: dict = field(default_factory=dict)
    problem: dict = field(default_factory=dict)
    designs: list = field(default_factory=list)
    table1: list = field(default_factory=list)
    figures: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    front: list = field(default_factory=list)
    front_summary: dict = field(default_factory=dict)
    sweep: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"timings_s": self.timings, "problem": self.problem, "designs": self.designs,
                "table1": self.table1, "front": self.front, "front_summary": self.front_summary,
                "sweep": self.sweep,
                "figures": {k: str(v) for k, v in self.figures.items()}, "notes": self.notes}


def _tol_steps(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact step responses of T_l and T_u on any time grid."""
    from ..ltie import AcceptableOutput

    lo = AcceptableOutput.step(tolerance_lower()).derivatives(t, 0)[0]
    hi = AcceptableOutput.step(tolerance_upper()).derivatives(t, 0)[0]
    return lo, hi


def _envelope_violation(y: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Largest excursion (rad) of a step response outside [min(lo, hi), max(lo, hi)]."""
    a, b = np.minimum(lo, hi), np.maximum(lo, hi)
    return float(np.max(np.maximum(np.maximum(y - b, a - y), 0.0)))


def _param_sets(n_random: int, seed: int) -> list[FJRParameters]:
    nominal = FJRParameters()
    return [nominal] + list(nominal.monte_carlo(n_random, rel=0.1, seed=seed))


def _verify_design(templates, specs, design: Design) -> dict:
    v = verify(templates, specs, design.controller)
    vf = verify(templates, specs, design.controller, prefilter=design.step_prefilter)
    k, r = hf_gain(design.controller)
    return {
        "name": design.name, "source": design.source,
        "controller": {"num": np.asarray(design.controller.num[0][0], float).tolist(),
                       "den": np.asarray(design.controller.den[0][0], float).tolist(),
                       "zeros": np.sort_complex(design.controller.zeros()).tolist(),
                       "poles": np.sort_complex(design.controller.poles()).tolist()},
        "hf_gain": k, "hf_gain_db": 20 * math.log10(abs(k)), "relative_degree": r,
        "crossover": v.nominal_margins.crossover,
        "verification": v.to_dict(), "verification_with_step_prefilter": vf.to_dict(),
        "_v": v, "_vf": vf, **design.info,
    }


def _set_runs(design: Design, sets: list[FJRParameters], sensing: str, first: bool) -> list[dict]:
    """The nonlinear runs of each parameter set: ``{"step": (t, q1) or None, "step_error",
    "step_info"`` (the first set when ``first``), ``"sine"``: the sin(8t) metrics with the last sine
    prefilter, or ``None`` if it diverged; ``"sine"`` is skipped for the nominal (``first``)}."""
    F = list(design.sine_prefilters.values())[-1]
    runs = []
    for i, p in enumerate(sets):
        r: dict[str, Any] = {"step": None, "sine": None}
        try:
            sim = simulate(design.controller, design.step_prefilter, "step", params=p, t_final=STEP_T_FINAL,
                           rtol=MC_TOL, atol=MC_TOL, sensing=sensing)
            r["step"] = (sim.t, sim.q1)
            if first and i == 0:
                info = sim.step_info()
                r["step_info"] = {"rise_time": info.rise_time, "settling_time": info.settling_time,
                                  "overshoot_pct": info.overshoot, "final_value": float(sim.q1[-1]),
                                  "u_inf": float(np.max(np.abs(sim.u)))}
        except SimulationError as exc:
            r["step_error"] = {"params": p.to_dict(), "error": str(exc)}
        if not (first and i == 0):
            try:
                r["sine"] = simulate(design.controller, F, "sin8", params=p, t_final=SINE_T_FINAL,
                                     rtol=MC_TOL, atol=MC_TOL, sensing=sensing).metrics()
            except SimulationError:
                pass
        runs.append(r)
    return runs


def _step_section(runs: list[dict]) -> dict:
    """The step-family entries of :func:`_simulate_design` from the per-set runs."""
    out: dict[str, Any] = {}
    ok = [r for r in runs if r["step"] is not None]
    failures = [r["step_error"] for r in runs if r["step"] is None]
    family, viol = [], []
    if ok:
        t_step = ok[0]["step"][0]
        lo, hi = _tol_steps(t_step)
        if "step_info" in ok[0]:
            out["step_nominal"] = ok[0]["step_info"]
        for r in ok:
            y = np.interp(t_step, *r["step"])
            family.append(y)
            viol.append(_envelope_violation(y, lo, hi))
    out["step_family"] = {"n": len(family), "failures": failures,
                          "worst_envelope_violation_rad": float(max(viol)) if viol else math.inf,
                          "nominal_envelope_violation_rad": float(viol[0]) if viol else math.inf}
    out["_step"] = (t_step, np.array(family), lo, hi) if family else None
    return out


def _sine_section(design: Design, runs: list[dict], sensing: str) -> dict:
    """The sin(8t) entries: nominal rows for every sine prefilter (rest, and the manifold start for a
    static one), the Monte Carlo of the per-set runs with the last prefilter (the paper's F3 role)."""
    rows, traces = [], {}
    for label, F in design.sine_prefilters.items():
        for initial in (("rest", "manifold") if _is_static(F) else ("rest",)):
            sim = simulate(design.controller, F, "sin8", t_final=SINE_T_FINAL, initial=initial, sensing=sensing)
            rows.append({"design": design.name, "prefilter": label, "initial": initial, **sim.metrics()})
            traces[f"{label} ({initial})"] = sim
    mc = [r["sine"] for r in runs[1:] if r["sine"] is not None]
    fails = len(runs) - 1 - len(mc)
    return {"sine_nominal": rows, "_sine": traces, "sine_monte_carlo": {
        "prefilter": list(design.sine_prefilters)[-1], "n": len(runs) - 1, "diverged": fails,
        "worst": {k: (max(m[k] for m in mc) if mc and not fails else math.inf) for k in ("e2", "e_inf", "u_inf")},
        "worst_among_converged": {k: (max(m[k] for m in mc) if mc else math.inf)
                                  for k in ("e2", "e_inf", "u_inf")}}}


def _simulate_design(design: Design, sets: list[FJRParameters], progress: Callable[[str], None],
                     sensing: str = "torque", runs: list[dict] | None = None) -> dict:
    """Step family, sin(8t) rows and Monte Carlo, and the model-acceleration check of one design
    (``runs``: the per-set runs of :func:`_set_runs`, computed here when not given)."""
    runs = _set_runs(design, sets, sensing, True) if runs is None else runs
    out = _step_section(runs)
    progress(f"    step family: {out['step_family']['n']} parameter sets, worst excursion outside the tolerance "
             f"envelope {out['step_family']['worst_envelope_violation_rad']:.4f} rad")
    out.update(_sine_section(design, runs, sensing))
    out["model_acceleration"] = ma = _model_acceleration_stability(design.controller, sets, sensing)
    progress(f"    sin(8t) with {out['sine_monte_carlo']['prefilter']}: Monte Carlo over {len(sets) - 1} sets, "
             f"{out['sine_monte_carlo']['diverged']} diverged; with a model-based acceleration in the corrective "
             f"term {ma['unstable']} of {ma['n']} linearized loops would be unstable")
    return out


#: Parameter sets per pool task of :func:`_simulate_designs`.
_SETS_PER_TASK = 6


def _simulate_designs(designs: list[Design], sets: list[FJRParameters], progress: Callable[[str], None],
                      sensing: str, pool: Any = None, while_waiting: Callable[[], None] = lambda: None) -> list[dict]:
    """:func:`_simulate_design` of every design, in order. With a process ``pool`` the per-set runs
    go to it in chunks of :data:`_SETS_PER_TASK` sets, and this process calls ``while_waiting``
    and then assembles each design (the simulations are deterministic, so the results are those
    computed in place)."""
    if pool is None:
        while_waiting()
        out = []
        for d in designs:
            progress(f"  {d.name}")
            out.append(_simulate_design(d, sets, progress, sensing))
        return out
    slim = [replace(d, info={}) for d in designs]
    n = _SETS_PER_TASK
    futures = [[pool.submit(_set_runs, d, sets[i:i + n], sensing, i == 0) for i in range(0, len(sets), n)]
               for d in slim]
    while_waiting()
    out = []
    for d, fs in zip(designs, futures):
        runs = [r for f in fs for r in f.result()]
        progress(f"  {d.name}")
        out.append(_simulate_design(d, sets, progress, sensing, runs=runs))
    return out


def _model_acceleration_stability(G: control.TransferFunction, sets: list[FJRParameters],
                                  sensing: str = "torque") -> dict:
    """Linearized closed-loop stability if ``u0''`` used the model acceleration.

    The composite law as the paper writes it needs ``u0''``; computed from
    the model acceleration instead of the true one, the controller's
    feedthrough multiplies the model error (see
    :func:`qftopt.fjr.model.composite_slow_plant`). This checks, for every
    parameter set, the poles of the linearized loop ``G P_model/(1 + G P_model)``.
    """
    num, den = (np.atleast_1d(np.asarray(c[0][0], float)) for c in (G.num, G.den))
    D = float(num[0] / den[0]) if num.size == den.size else 0.0
    worst, unstable = -math.inf, 0
    for p in sets:
        P = composite_slow_plant(p, FJRParameters(), controller_feedthrough=D, acceleration="model",
                                 sensing=sensing)
        pn, pd = (np.atleast_1d(np.asarray(c[0][0], float)) for c in (P.num, P.den))
        char = np.polyadd(np.polymul(den, pd), np.polymul(num, pn))
        re_max = float(np.max(np.roots(char).real))
        worst = max(worst, re_max)
        unstable += re_max >= 0
    return {"n": len(sets), "unstable": int(unstable), "max_real_pole": worst,
            "controller_feedthrough": D}


def _is_static(F: Any) -> bool:
    if isinstance(F, (int, float)):
        return True
    return np.asarray(F.den[0][0]).size == 1 and np.asarray(F.num[0][0]).size == 1


def _figures(cs: CaseStudy, templates, bounds, designs, sims) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plotting import plot_step_family, plot_time_series, save_figure

    for d, s in zip(designs, sims):
        tag = d.name.replace(" ", "_").replace("/", "-")
        if s.get("_step") is not None:
            t, fam, lo, hi = s["_step"]
            ax = plot_step_family(t, fam.T, lower=lo, upper=hi)
            ax.set_title(f"{d.name}: nonlinear step responses ({fam.shape[0]} parameter sets) and tolerances")
            ax.set_ylabel("Link angle q1 (rad)")
            cs.figures[f"step_{tag}"] = save_figure(ax.figure, cs.out / f"step_{tag}.png")
            plt.close(ax.figure)
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8.0, 7.0), sharex=True)
        traces = s["_sine"]
        plot_time_series({k: v.t for k, v in traces.items()}, {k: v.e for k, v in traces.items()}, ax=a1,
                         ylabel="Tracking error r - q1 (rad)", title=f"{d.name}: sin(8t) tracking")
        plot_time_series({k: v.t for k, v in traces.items()}, {k: v.u for k, v in traces.items()}, ax=a2,
                         ylabel="|u| (N m)", logy=True)
        cs.figures[f"sin8_{tag}"] = save_figure(fig, cs.out / f"sin8_{tag}.png")
        plt.close(fig)
    if cs.front:
        from ..plotting import plot_effort_accuracy

        curve = cs.front_summary.get("_curve")
        rows = [{"name": f"paper {k}", "e_inf": v["e_inf"], "u_inf": v["u_inf"], "kind": "paper"}
                for k, v in TABLE1.items()]
        rows += [{"name": r["name"], "e_inf": r["e_inf"], "u_inf": r["u_inf"], "kind": "qftopt"} for r in cs.front]
        floor_pts = curve if curve is not None else [(r["e_inf"], r["u_inf"]) for r in cs.front]
        ax = plot_effort_accuracy(floor_pts, rows)
        ax.set_title("sin(8t) from rest: peak torque against peak error (nominal robot, T = 5 s)")
        cs.figures["effort_accuracy"] = save_figure(ax.figure, cs.out / "effort_accuracy.png")
        plt.close(ax.figure)


def _loop_figures(cs: CaseStudy, templates, bounds, designs) -> None:
    """The figures that need no simulation: the Nichols chart and every design's margins."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plotting import plot_nichols, plot_verification, save_figure

    ax = plot_nichols(templates, bounds, {d.name: d.controller for d in designs},
                      title="FJR: LTIE templates, QFT bounds and nominal loops")
    cs.figures["nichols"] = save_figure(ax.figure, cs.out / "nichols.png")
    plt.close(ax.figure)
    for d in cs.designs:
        ax = plot_verification(d["_v"], title=f"{d['name']}: worst margins over the whole axis")
        tag = d["name"].replace(" ", "_").replace("/", "-")
        cs.figures[f"margins_{tag}"] = save_figure(ax.figure, cs.out / f"margins_{tag}.png")
        plt.close(ax.figure)


def run_case_study(out: str | Path = "fjr-report", *, designs: list[Design] | None = None, n_random: int = 8,
                   seed: int = 0, progress: Callable[[str], None] = _quiet,
                   design_hook: Callable[..., list[Design]] | None = None, sensing: str = "torque",
                   floor: bool = True, sweep: bool = False) -> CaseStudy:
    """Run the whole case study and write ``report.md``, ``report.json`` and figures to ``out``.

    Parameters
    ----------
    out : path
        Output folder (created).
    designs : list of Design, optional
        Designs to evaluate; default: the paper's (:func:`paper_designs`).
    n_random : int
        Random parameter sets in the ±10 % box besides the 32 corners and the
        nominal (nonlinear Monte Carlo).
    seed : int
        Seed of the random parameter sets.
    progress : callable
        Receives one line per step (the CLI prints them).
    design_hook : callable, optional
        ``design_hook(templates, specs, progress, sensing=, parameter_sets=)
        -> list[Design]``: extra (automatic) designs computed from the
        problem, placed beside the paper's.
    sensing : {"torque", "encoders"}
        How the composite law gets the spring torque (``docs/fjr.md``,
        "Sensing"): the LTIE templates, the verification family and every
        simulation use it, and the report states it.
    floor : bool
        Compute the physical floor (:func:`qftopt.fjr.floor.torque_floor_curve`)
        when a design carries an effort-accuracy front.
    sweep : bool
        The order sweep (``SWEEP_ORDERS``, 0/1 ... 3/3) with the sin(8t) metrics of every verified
        structure (:func:`qftopt.fjr.sweep_study.sweep_study`, ``sweep.png``).

    Returns
    -------
    CaseStudy
    """
    t0 = time.perf_counter()
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    cs = CaseStudy(out=outp)
    _check_sensing(sensing)
    with _Background(sweep, floor and design_hook is not None) as bg:
        _run(cs, bg, t0, designs=designs, n_random=n_random, seed=seed, progress=progress,
             design_hook=design_hook, sensing=sensing, floor=floor, sweep=sweep)
    return cs


class _Background:
    """The process pool of a case study and the work that needs none of its other results: the
    order sweep (:class:`~qftopt.fjr.sweep_study.BackgroundSweep`) and the points of the physical
    floor, started early so that they fill the cores while the calling process designs, verifies
    and simulates (every result is the same as computed in place: the tasks are deterministic and
    their inputs fixed when they are submitted)."""

    def __init__(self, sweep: bool, floor: bool) -> None:
        self.sweep_wanted, self.floor_wanted = sweep, floor
        self.pool = None
        self.sweep = None
        self.floor: list = []
        self._floor_t0 = math.nan

    def __enter__(self) -> "_Background":
        import concurrent.futures as cf
        import os

        if self.sweep_wanted or self.floor_wanted:
            self.pool = cf.ProcessPoolExecutor(max_workers=max(1, os.cpu_count() or 1))
            self.pool.submit(int).result()      # the workers are forked now, by this thread
        if self.floor_wanted:
            from .floor import torque_floor
            from .front_study import FLOOR_E_VALUES

            self._floor_t0 = time.perf_counter()
            self.floor = [self.pool.submit(torque_floor, e) for e in FLOOR_E_VALUES]
        return self

    def start_sweep(self, templates: Any, specs: Any) -> None:
        """Start the order sweep (after the templates; its structures queue behind the floor's points)."""
        if self.sweep_wanted:
            from .sweep_study import BackgroundSweep

            self.sweep = BackgroundSweep(templates, specs, self.pool)

    def floor_curve(self) -> Any:
        """The floor curve from the submitted points (waits), or ``None`` when none was started."""
        if not self.floor:
            return None
        from .floor import curve_of

        points = [f.result() for f in self.floor]
        return curve_of(points, time.perf_counter() - self._floor_t0)

    def __exit__(self, *exc: Any) -> None:
        if self.pool is not None:
            for f in self.floor:
                f.cancel()
            self.pool.shutdown(wait=True, cancel_futures=True)


def _run(cs: CaseStudy, bg: _Background, t0: float, *, designs, n_random, seed, progress, design_hook, sensing,
         floor, sweep) -> None:
    """The steps of :func:`run_case_study` (``bg`` holds the pool and what runs in the background)."""
    outp = cs.out

    def step(msg: str) -> None:
        progress(f"[{time.perf_counter() - t0:6.1f} s] {msg}")

    step("LTIE templates of the robot (acceptable outputs x ±10 % parameter box) ...")
    t = time.perf_counter()
    templates, specs = paper_problem(sensing=sensing)
    bg.start_sweep(templates, specs)
    fq = fit_quality(templates)
    cs.timings["templates"] = time.perf_counter() - t
    cs.problem = {
        "n_plants": templates.n_plants, "omega": templates.omega.tolist(),
        "nominal_index": templates.nominal_index, "sensing": sensing,
        "nominal_plant": dict(zip(templates.parameter_names, templates.parameters[templates.nominal_index].tolist())),
        "fit": fq.to_dict(), "specs": [s.describe() for s in specs],
        "template_height_db": (templates.mag_db.max(1) - templates.mag_db.min(1)).tolist(),
        "template_width_deg": (templates.phase_deg.max(1) - templates.phase_deg.min(1)).tolist(),
    }
    step(f"  {templates.n_plants} LTIE plants at {templates.n_omega} design frequencies; rational fits "
         f"({fq.zeros}/{fq.poles}) max relative error {fq.max_rel_error:.2e}")
    step("QFT bounds ...")
    t = time.perf_counter()
    bounds = compute_bounds(templates, specs)
    cs.timings["bounds"] = time.perf_counter() - t
    all_designs = list(designs if designs is not None else paper_designs())
    sets = _param_sets(n_random, seed)
    if design_hook is not None:
        step("automatic designs ...")
        t = time.perf_counter()
        all_designs += list(design_hook(templates, specs, step, sensing=sensing, parameter_sets=sets))
        cs.timings["automatic_designs"] = time.perf_counter() - t
    step("verification of every design on the whole frequency axis and every template plant ...")
    t = time.perf_counter()
    for d in all_designs:
        row = _verify_design(templates, specs, d)
        cs.designs.append(row)
        v = row["_v"]
        step(f"  {d.name}: k_hf = {row['hf_gain']:.4g} ({row['hf_gain_db']:.1f} dB), worst margin "
             f"{v.worst_margin_db:+.3f} dB, closed loops {'stable' if v.stable else 'NOT all stable'}")
    cs.timings["verification"] = time.perf_counter() - t
    step("nonlinear simulations (step family, sin 8t, Monte Carlo) ...")
    t = time.perf_counter()
    sims = _simulate_designs(all_designs, sets, step, sensing, bg.pool,
                             while_waiting=lambda: _loop_figures(cs, templates, bounds, all_designs))
    cs.timings["simulation"] = time.perf_counter() - t
    for d, s, row in zip(all_designs, sims, cs.designs):
        row["nonlinear"] = {k: v for k, v in s.items() if not k.startswith("_")}
        for r in s["sine_nominal"]:
            cs.table1.append(r)
    if sweep:
        from ..plotting import plot_order_sweep, save_figure
        from .sweep_study import SWEEP_ORDERS, sweep_study

        step(f"order sweep {SWEEP_ORDERS.replace('..', ' ... ')} (process pool, started after the templates) ...")
        t = time.perf_counter()
        cs.sweep = sweep_study(templates, specs, step, sensing=sensing, executor=bg.pool, background=bg.sweep)
        cs.figures["sweep"] = save_figure(plot_order_sweep(cs.sweep["sweep"]["points"]), outp / "sweep.png")
        cs.timings["sweep"] = time.perf_counter() - t
    fronts = [d for d in all_designs if "_front" in d.info]
    if fronts:
        step("effort-accuracy front and the physical floor ...")
        t = time.perf_counter()
        _front_section(cs, fronts[0], floor, step, bg.floor_curve)
        cs.timings["front_floor"] = time.perf_counter() - t
    step("figures and report ...")
    t = time.perf_counter()
    _figures(cs, templates, bounds, all_designs, sims)
    cs.timings["figures"] = time.perf_counter() - t
    cs.timings["total"] = time.perf_counter() - t0
    _write_report(cs, templates, specs)
    write_json(outp / "report.json", _strip_private(cs.to_dict()))
    step(f"done: {outp / 'report.md'}, {outp / 'report.json'}")


def _front_section(cs: CaseStudy, design: Design, with_floor: bool, step: Callable[[str], None],
                   computed: Callable[[], Any] = lambda: None) -> None:
    """``cs.front`` (the report.json entries) and ``cs.front_summary`` (floor, paper comparison);
    ``computed()`` gives the floor curve when it was computed in the background."""
    from .floor import torque_floor_curve
    from .front_study import FLOOR_E_VALUES, front_rows, paper_comparison

    curve = None
    if with_floor:
        curve = computed() or torque_floor_curve(FLOOR_E_VALUES)
        step(f"  floor at {len(curve.points)} accuracies in {curve.wall_s:.1f} s: u_peak ~ e_max^"
             f"{curve.exponent:.2f}")
    rows = front_rows(design.info["_front"], curve, design.info["_step"])
    cs.front = rows
    cs.front_summary = {"design": design.name, "loop_spread_spec": design.info.get("loop_spread_spec"),
                        "step_prefilter": design.info["_step"].to_dict(),
                        "floor": curve.to_dict() if curve is not None else None,
                        "paper_comparison": paper_comparison(rows), "_curve": curve}
    for c in cs.front_summary["paper_comparison"]:
        if c["ours"] is None:
            step(f"  {c['paper']}: no front design reaches ||e||inf <= {c['paper_e_inf']:g}")
        else:
            step(f"  {c['paper']} (||e||inf {c['paper_e_inf']:g}, ||u||inf {c['paper_u_inf']:.3g}): {c['ours']} "
                 f"||e||inf {c['e_inf']:.4g}, ||u||inf {c['u_inf']:.4g} ({c['u_reduction']:.1f}x lower, "
                 f"{c['ratio_to_floor']:.2f}x the floor){'' if c['meets_targets'] else ' -- MISSES a target'}")


def _strip_private(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip_private(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, list):
        return [_strip_private(v) for v in obj]
    return obj


def _fmt(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "diverged" if x == math.inf else "n/a"
    return f"{x:.{digits}g}"


def _write_report(cs: CaseStudy, templates, specs) -> None:
    p = cs.problem
    L: list[str] = []
    L += ["# Flexible-joint robot: QFT case study (Taghirad & Rahimi, 2005)", "",
          f"Generated by `qftopt fjr` in {cs.timings['total']:.1f} s.", ""]
    L += ["## Problem", "",
          f"* LTI-equivalent templates: {p['n_plants']} plants = 9 acceptable outputs Y_a "
          "(a log-spaced in [10, 200]) x 33 parameter sets (nominal and the 32 corners of the ±10 % box in "
          "I, J, m, L, eps), at the design frequencies " + ", ".join(f"{w:g}" for w in p["omega"]) + " rad/s.",
          f"* Nominal plant: {', '.join(f'{k} = {v:.4g}' for k, v in p['nominal_plant'].items())}.",
          f"* Golubev-style rational fits ({p['fit']['zeros']} zeros / {p['fit']['poles']} poles) of every "
          f"plant: max relative error {p['fit']['max_rel_error']:.2e}, median {p['fit']['median_rel_error']:.2e} "
          f"over {p['fit']['omega_range'][0]:g}–{p['fit']['omega_range'][1]:g} rad/s.",
          "* Specs: " + "; ".join(p["specs"]) + ".",
          f"* Sensing: {p['sensing']} (the fast PD's spring torque: "
          + ("a joint-torque sensor, the law sees the true z = k (q1 - q2)" if p["sensing"] == "torque" else
             "link and motor encoders, the law forms z_hat = k_nominal (q1 - q2)")
          + "); templates, verification family and simulations all use it (`--sensing`).",
          "* Template height (dB) per design frequency: " + ", ".join(f"{x:.2f}" for x in p["template_height_db"]),
          ""]
    L += ["## Designs", "",
          "| design | source | k_hf | k_hf (dB) | crossover (rad/s) | worst margin, whole axis (dB) | "
          "closed loops stable | verdict |", "|---|---|---:|---:|---:|---:|---|---|"]
    for d in cs.designs:
        v = d["_v"]
        L.append(f"| {d['name']} | {d['source']} | {d['hf_gain']:.4g} | {d['hf_gain_db']:.1f} | "
                 f"{_fmt(d['crossover'])} | {v.worst_margin_db:+.3f} | "
                 f"{'yes' if v.stable else 'no'} ({v.n_plants} plants) | {'meets' if v.feasible else 'violates'} "
                 "the specs |")
    L += [""]
    for d in cs.designs:
        v, vf = d["_v"], d["_vf"]
        L += [f"### {d['name']}: margins per spec", "",
              "Feedback specs (robust stability, tracking spread), worst over plants, dB "
              "(negative = met with that much room):", "", v.summary(), "",
              f"With the step prefilter (absolute tracking tolerances |Tl| <= |F T| <= |Tu|): "
              f"{vf.message}", ""]
    L += ["## Nonlinear validation", "",
          "Simulator: the 4-state robot with the composite law (fast PD, integral-manifold corrective term "
          "with the true derivatives, slow controller and prefilter in state space), CVODES (rtol = atol = 1e-10 for the "
          "nominal runs, 1e-9 for the parameter families; tenfold tighter changes the metrics by < 1e-5 / 1e-4 relative). Step tests: 3 s; sin(8t) tests: 5 s. Monte Carlo: the nominal, the 32 box corners and "
          "random sets of the ±10 % box (seed 0).", ""]
    for d in cs.designs:
        nl = d["nonlinear"]
        sn = nl.get("step_nominal", {})
        sf = nl["step_family"]
        L += [f"### {d['name']}", "",
              f"* Step (nominal robot): rise time {_fmt(sn.get('rise_time'))} s, overshoot "
              f"{_fmt(sn.get('overshoot_pct'))} %, final value {_fmt(sn.get('final_value'), 5)}, "
              f"max |u| {_fmt(sn.get('u_inf'))} N m.",
              f"* Step family ({sf['n']} parameter sets, {len(sf['failures'])} diverged): largest excursion "
              f"outside the envelope of the step responses of Tl and Tu: {sf['worst_envelope_violation_rad']:.4f} rad "
              f"(nominal {sf['nominal_envelope_violation_rad']:.4f} rad).",
              ]
        m = nl["sine_monte_carlo"]
        L.append(f"* sin(8t), prefilter {m['prefilter']}, Monte Carlo over {m['n']} sets: {m['diverged']} diverged; "
                 f"worst ||e||2 {_fmt(m['worst_among_converged']['e2'])}, ||e||inf "
                 f"{_fmt(m['worst_among_converged']['e_inf'])}, ||u||inf {_fmt(m['worst_among_converged']['u_inf'])}.")
        ma = nl["model_acceleration"]
        L.append(f"* With a model-based acceleration in u0'' instead of the true one: {ma['unstable']} of "
                 f"{ma['n']} linearized loops unstable (largest closed-loop real part {ma['max_real_pole']:.4g}).")
        L += [""]
    L += ["## Table 1 (sin 8t, nominal robot, T = 5 s)", "",
          "||e||2 = sqrt(int_0^T e^2 dt), ||e||inf = max |e|, ||u||inf = max |u|, e = sin(8t) - q1.", "",
          "| method | start | ||e||2 | ||e||inf | ||u||inf | paper ||e||2 | paper ||e||inf | paper ||u||inf |",
          "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name in ("Robust PID", "Composite H-infinity"):
        ref = TABLE1[name]
        L.append(f"| {name} (paper only) | | | | | {ref['e2']:g} | {ref['e_inf']:g} | {ref['u_inf']:.3g} |")
    for r in cs.table1:
        key = f"QFT ({r['prefilter']})"
        ref = TABLE1.get(key) if r["design"] == "paper G" else None
        refs = (f"{ref['e2']:g} | {ref['e_inf']:g} | {ref['u_inf']:.3g}" if ref else " | | ")
        L.append(f"| {r['design']} with {r['prefilter']} | {r['initial']} | {r['e2']:.4g} | {r['e_inf']:.4g} | "
                 f"{r['u_inf']:.3g} | {refs} |")
    L += ["", _TABLE1_NOTES, ""]
    if cs.front:
        L += _front_markdown(cs)
    if cs.sweep:
        from .sweep_study import sweep_markdown

        L += sweep_markdown(cs.sweep) + [""]
    L += ["## Conventions", "", _CONVENTIONS, ""]
    L += ["## Figures", ""] + [f"* `{Path(v).name}`" for v in cs.figures.values()] + [""]
    L += ["## Timings (s)", "", "| step | s |", "|---|---:|"] + [f"| {k} | {v:.2f} |" for k, v in cs.timings.items()]
    (cs.out / "report.md").write_text("\n".join(L) + "\n")


def _front_markdown(cs: CaseStudy) -> list[str]:
    fs = cs.front_summary
    st = fs["step_prefilter"]
    L = ["## Effort-accuracy front (sin 8t from rest, nominal robot, T = 5 s)", "",
         f"Loop: {fs['design']} (the paper's specs plus {fs['loop_spread_spec']}); step prefilter: time-domain "
         f"LP over the step family: {st['message']}. Each row's sine prefilter is the least-peak-torque "
         "prefilter for its accuracy target (an LP on the linearized composite loop with nonlinear "
         "corrections; every number below is from the nonlinear simulation). Floor: the least peak torque "
         "of any input (piecewise constant, the LP of `qftopt.fjr.floor`), at the row's ||e||inf.", "",
         "| design | ||e||2 | ||e||inf | ||u||inf | floor at ||e||inf | / floor | step family worst excursion (rad) |",
         "|---|---:|---:|---:|---:|---:|---:|"]
    for r in cs.front:
        L.append(f"| {r['name']} | {r['e2']:.4g} | {r['e_inf']:.4g} | {r['u_inf']:.4g} | {_fmt(r['floor_u'])} | "
                 f"{_fmt(r['ratio_to_floor'], 3)} | {r['step_family_worst_excursion_rad']:.2e} |")
    L += ["", "Beside the paper's QFT rows (targets: ||e||inf no worse, ||u||inf at least 2x lower, within 3x "
          "of the floor, the step family inside the tolerances):", "",
          "| paper row | paper ||e||2 / ||e||inf / ||u||inf | ours | ours ||e||2 / ||e||inf / ||u||inf | "
          "||u||inf lower by | / floor | wins (e2, e_inf, u_inf) | targets |", "|---|---|---|---|---:|---:|---|---|"]
    for c in fs["paper_comparison"]:
        if c["ours"] is None:
            L.append(f"| {c['paper']} | {c['paper_e2']:g} / {c['paper_e_inf']:g} / {c['paper_u_inf']:.3g} | none | "
                     "| | | | missed |")
            continue
        w = c["wins"]
        L.append(f"| {c['paper']} | {c['paper_e2']:g} / {c['paper_e_inf']:g} / {c['paper_u_inf']:.3g} | "
                 f"{c['ours']} | {c['e2']:.3g} / {c['e_inf']:.4g} / {c['u_inf']:.3g} | {c['u_reduction']:.1f}x | "
                 f"{_fmt(c['ratio_to_floor'], 3)} | {w['e2']}, {w['e_inf']}, {w['u_inf']} | "
                 f"{'met' if c['meets_targets'] else 'missed'} |")
    fl = fs.get("floor")
    if fl:
        L += ["", "Physical floor (least peak torque keeping |sin 8t - q1| <= e_max from rest; fit "
              f"u_peak ~ e_max^{fl['exponent']:.2f}):", "", fs["_curve"].to_markdown()]
    return L + [""]


_TABLE1_NOTES = """Where ours differ from the paper by more than 20 %:

* **QFT (F2), ||e||2 and ||e||inf.** With a pure-gain prefilter, r_f' = 0.9803 * 8 cos(8t) jumps to 7.84 at
  t = 0; the corrective term eps*u1 contains u0'' and hence that jump. Started at rest, the robot is thrown
  off the integral manifold (eta reaches ~1e5 N m) and the error only decays through the slow fast-PD mode
  (-3.1 rad/s): ||e||2 ~ 13, ||e||inf ~ 28. Started on the manifold (the state an ideal impulsive torque
  would create, which is what the transfer-function analysis assumes), the errors match the paper
  (0.0137 vs 0.014, 0.042 vs 0.041). The paper does not state its initial state; the manifold start is the
  one consistent with its numbers.
* **QFT (F2), ||u||inf.** The peak is the corrective term at t = 0+, eps*|C_G B_G| * 7.84/2 = 2.64e8 N m
  (C_G B_G the first Markov parameter of G); it is gone within a few milliseconds (3.3e7 after 1 ms). The
  paper's 1.99e7 depends on how its simulation resolved the first milliseconds (its integrator or derivative
  blocks), which it does not state; we resolve them (a logarithmic output grid on (0, 10 ms]).
* **QFT (F3)** matches (0.507, 0.323; ||u||inf 9.2e3 vs the paper's 1e4, which it prints as 0.001 x 1e7,
  i.e. one significant digit).
* The paper's horizon is not printed; T = 5 s is implied by the F3 row (a steady sinusoidal error of
  amplitude A gives ||e||2 = A sqrt(T/2))."""

_CONVENTIONS = """* Signs of the integral manifold and corrective term derived from the paper's eqs. (3), (10), (12):
  h0 = -(G(q) + B u0)/(A + B) = -4.9 sin q - u0/2 and u1 = -h0''/B (the paper prints +u0/2 and u1 = +h0'';
  with those the slow plant is non-minimum phase and the loop is unstable). With the derived signs the
  slow model is exactly the rigid robot (I+J) q'' + mgL sin q = u0 (`docs/fjr.md`).
* The corrective term uses the true derivatives of u0 (ideal differentiation / measured acceleration):
  the LTI equivalents, and so the QFT design, assume that law. With a model-based acceleration estimate
  the paper's biproper G multiplies the estimation error by eps*D_G/(A+B) ~ 1.4e4, and the ±10 % box
  is not robustly stable (the linearized check reported above).
* LTIE: P(jw) = Y(jw)/U0(jw) with U0 from the exact Laplace-domain inverse dynamics; the only
  non-rational term L[sin y] is computed by quadrature with its final value split off
  (`qftopt.fjr.equivalent`, `qftopt.ltie`).
* Tracking is imposed at the design frequencies (0.1 to 1000 rad/s) and verified on that band; robust
  stability on the whole axis: a grid that follows the loop (four decades beyond every pole and zero)
  and the limits omega -> 0 and inf from the rational fits (`docs/verification.md`).
* ||e||2 is the continuous L2 norm over [0, 5 s]; e is measured against the raw reference sin(8t)."""
