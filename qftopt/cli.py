"""The ``qftopt`` command line: a thin shell over the library.

Every command accepts ``--json PATH`` for a machine-readable result and exits
non-zero with an error whose first line (``qftopt: error: ...``, under 200
characters) says what is wrong on bad input or when a computation fails; the
details, if any, follow on their own lines, indented. ``design`` and ``sweep``
run under a default time limit (``--time-limit``).

A problem file with ``[design] sample_time = T`` is a digital design: the
templates are the sampled plant's, ``design`` builds the discrete structure
``ControllerStructure(..., dt=T)``, ``verify`` verifies on the sampled box, and
every controller or prefilter given (``--num/--den``, ``--fnum/--fden``, the
file's ``num``/``den``) is in z. A continuous design given to a sampled problem,
or the reverse, is bad input (exit 2).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .examples import names as example_names
from .examples import resolve_problem_argument
from .design_file import design_document, time_limit_reached, worst_violation  # noqa: F401 (re-exported)
from .exceptions import QFTError

__all__ = ["main", "build_parser"]


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _message_progress(keep: bool) -> tuple[Callable[[str], None], Callable[[], None]]:
    """The library's progress messages: on a terminal a tqdm status bar showing the latest message and
    the elapsed time (``keep``: each message also stays above the bar, as a log); plain lines otherwise.
    Returns (callback, close)."""
    if not sys.stdout.isatty():
        return (lambda m: print(m, flush=True)), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=None, bar_format="{elapsed} {desc}", file=sys.stderr, leave=False)

    def cb(msg: str) -> None:
        if keep:
            bar.write(msg, file=sys.stdout)
        bar.set_description_str(msg.strip()[:100])
    return cb, bar.close


def _use_agg() -> None:
    import matplotlib

    matplotlib.use("Agg")


# ----------------------------------------------------------------------------- bounds
def _cmd_bounds(args: argparse.Namespace) -> int:
    from .bounds import compute_bounds
    from .io import load_problem, write_json

    problem = load_problem(args.problem)
    if _is_mimo(problem):
        return _mimo_bounds(problem)
    t0 = time.perf_counter()
    templates = problem.templates
    t1 = time.perf_counter()
    bounds = compute_bounds(templates, problem.specs, phases_deg=problem.phases_deg, raise_on_infeasible=False)
    t2 = time.perf_counter()
    sampled = f" (sampled plants, T = {problem.sample_time:g} s)" if problem.sample_time is not None else ""
    print(f"{problem.source or 'problem'}: {templates.n_plants} plants x {templates.n_omega} design frequencies{sampled}, "
          f"{len(problem.specs)} specs, bounds in {t2 - t1:.3f} s (templates {t1 - t0:.3f} s)")
    for fb in bounds.bounds:
        lo = fb.lower_bound_db()
        finite = lo[(lo > -1e300) & (lo < 1e300)]
        low_txt = (f"lower bound {finite.min():7.2f} .. {finite.max():7.2f} dB" if finite.size
                   else "no finite lower bound")
        multi = int(np.max(np.sum(~np.isnan(fb.lo_db), axis=1)))
        print(f"  omega = {fb.omega:8.4g} rad/s: {low_txt}; up to {multi} allowed interval(s) per phase"
              + ("  INFEASIBLE" if fb.empty.all() else ""))
    if args.plot:
        _use_agg()
        from .plotting import plot_nichols, save_figure

        ax = plot_nichols(templates=templates, bounds=bounds, title=f"QFT bounds: {Path(args.problem).name}")
        save_figure(ax.figure, args.plot)
        print(f"wrote {args.plot}")
    if args.json:
        out = bounds.to_dict()
        out["timings"] = {"templates_s": t1 - t0, "bounds_s": t2 - t1}
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if not bounds.feasible:
        w, names = bounds.infeasible[0]
        raise QFTError(f"specs are infeasible at omega={w:g} rad/s ({'; '.join(names)})")
    return 0


# ----------------------------------------------------------------------------- fjr
def _cmd_fjr(args: argparse.Namespace) -> int:
    from .fjr.report import run_case_study
    from .io import write_json

    _use_agg()
    from .fjr.report import automatic_designs

    if args.sample_time is not None:                  # the study under a sampled slow controller, one rate
        from .fjr.sampled import run_sampled_report
        from .zoh import check_sample_time

        T = check_sample_time(args.sample_time, "--sample-time")   # InputError (a QFTError): exit 2
        cb, close_bar = _message_progress(keep=True)
        try:
            run_sampled_report(args.out, T, sensing=args.sensing, progress=cb)
        finally:
            close_bar()
        if args.json:
            write_json(args.json, json.loads((Path(args.out) / "sampled.json").read_text()))
            print(f"wrote {args.json}")
        return 0
    hook = automatic_designs if args.synthesis else None
    cb, close_bar = _message_progress(keep=True)
    try:
        cs = run_case_study(args.out, n_random=args.random, progress=cb, design_hook=hook,
                            sensing=args.sensing, sweep=args.synthesis and args.sweep)
    finally:
        close_bar()
    if args.json:
        write_json(args.json, json.loads((Path(args.out) / "report.json").read_text()))
        print(f"wrote {args.json}")
    return 0


# ----------------------------------------------------------------------------- design
def _structure_from(problem: Any, args: argparse.Namespace) -> Any:
    from .controllers import ControllerStructure

    table = problem.controller
    zeros = args.zeros if args.zeros is not None else (table.zeros if table else None)
    poles = args.poles if args.poles is not None else (table.poles if table else None)
    if zeros is None or poles is None:
        raise QFTError("no controller structure: give --zeros and --poles or a [controller] table")
    kwargs = {} if problem.sample_time is None else {"dt": problem.sample_time}   # discrete: in the w' plane
    return ControllerStructure(zeros, poles, integrators=table.integrators if table else 0,
                               complex_pairs=table.complex_pairs if table else True, **kwargs)


def _split_message(message: str) -> tuple[str, list[str]]:
    """(first line, detail lines) of a failure message (one line saying what failed, then details)."""
    lines = [ln for ln in str(message).splitlines() if ln.strip()]
    return (lines[0] if lines else ""), lines[1:]


_was_cut = time_limit_reached   # whether the run's time limit stopped the search (qftopt.design_file)


def _print_controller(res: Any, title: str) -> None:
    G = res.controller
    dt = getattr(G, "dt", None)
    where = " (coefficients in z)" if dt not in (None, 0) else ""
    print(f"{title} {res.structure.label}{where}: num {np.asarray(G.num[0][0]).tolist()}")
    print(f"{'':>{len(title) + 1}}den {np.asarray(G.den[0][0]).tolist()}")


def _print_result(res: Any) -> None:
    first, details = _split_message(res.message)
    if res.success:
        print(f"status: {res.status.value}  ({first})")
        for d in details:
            print(f"  {d}")
        _print_controller(res, "controller")
        print(f"k_hf = {res.hf_gain:.6g} ({res.hf_gain_db:.2f} dB), crossover {res.crossover:.4g} rad/s")
    else:
        print(f"status: {res.status.value}: no design")
        print(f"  {first}")
        for d in details:
            print(f"  {d}")
        if res.controller is not None:
            _print_controller(res, "best infeasible candidate (not a design)")
            w = worst_violation(res)
            if w is not None:
                print(f"  its worst violation: {w['spec']} by {w['margin_db']:.4g} dB at omega = {w['omega']:.4g} rad/s")
    if _was_cut(res):
        print(f"cut: the run stopped at its time limit ({'the verified design found by then' if res.success else 'no verified design by then'}; --time-limit to change it)")
    if res.verification is not None:
        print(res.verification.summary())
    for w in getattr(res, "warnings", ()):
        print(f"warning: {w}")
    print(f"time: {res.timings.get('total_s', float('nan')):.2f} s "
          f"(build {res.timings.get('build_s', 0):.2f}, solve {res.timings.get('solve_s', 0):.2f}, "
          f"verify {res.timings.get('verify_s', 0):.2f})")


def _cmd_design(args: argparse.Namespace) -> int:
    from .io import load_problem, write_json
    from .synthesis import synthesize

    problem = load_problem(args.problem)
    if _is_mimo(problem):
        return _mimo_design(problem, args)
    structure = _structure_from(problem, args)
    if problem.sample_time is not None:
        print(f"sampled design: T = {problem.sample_time:g} s, templates of the ZOH-equivalent plants on "
              f"(0, pi/T = {np.pi / problem.sample_time:.4g} rad/s)")
    syn = dict(problem.synthesis or {})
    backend = args.backend or syn.get("backend", "ipopt")
    objective = args.objective or syn.get("objective", "hf_gain")
    options = dict(syn.get("options") or {})
    options = _with_time_limit(options, args.time_limit, DEFAULT_DESIGN_TIME_LIMIT_S)
    if problem.verify_omega is not None:   # added to the verification's own coverage
        options["verify"] = {**dict(options.get("verify") or {}), "extra_omega": problem.verify_omega}
    cb, close_bar = _message_progress(keep=False)
    try:
        res = synthesize(problem.templates, problem.specs, structure, backend=backend, objective=objective,
                         options=options or None, raise_on_failure=False, progress=cb)
    finally:
        close_bar()
    _print_result(res)
    out = _design_json(res)
    pres = _design_prefilter(problem, res) if res.success else None
    if pres is not None:
        out["prefilter"] = pres.to_dict()
    rres = _reference_prefilter(problem, res) if res.success else None
    if rres is not None:
        out["reference_prefilter"] = rres.to_dict()
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.plot and res.controller is not None:
        _use_agg()
        from .bounds import compute_bounds
        from .plotting import plot_nichols, save_figure

        bounds = compute_bounds(problem.templates, problem.specs, raise_on_infeasible=False)
        ax = plot_nichols(problem.templates, bounds, res.controller, title=f"{Path(args.problem).name}: "
                          f"{structure.label} design" + ("" if res.success else f" (FAILED: {res.status.value})"))
        save_figure(ax.figure, args.plot)
        print(f"wrote {args.plot}")
    return _design_exit(res, pres, rres)


def _design_json(res: Any) -> dict:
    """The ``--json`` of ``design`` (:func:`qftopt.design_file.design_document`)."""
    return design_document(res)


def _proven_infeasible(res: Any) -> bool:
    """Infeasibility proven (the bounds, the limits, parity interlacing or the root locus of a gain, on
    the templates or on a plant the verification saw), not a search that found nothing."""
    from .synthesis import Status

    if res.success or res.status is not Status.INFEASIBLE:
        return False
    return res.n_solves == 0 or bool(getattr(res, "proof", "")) or any(
        b.get("spec") == "closed-loop stability" or "limit" in b for b in res.binding or [])


def _design_exit(res: Any, pres: Any, rres: Any) -> int:
    """Exit code of ``design``: 2 when the specs are proven infeasible (the bounds, the limits, or a plant
    of the templates or of the verification that no controller of the structure stabilizes), 1 when a
    design, a prefilter or a verification fails, 0 otherwise. The message's first line is the error,
    its details follow, indented."""
    failure = None if res.success else res.message
    if failure is None and pres is not None and not pres.success:
        failure = f"prefilter: {pres.message}"
    if failure is None and rres is not None and not rres.success:
        failure = f"reference prefilter: {rres.message}"
    if failure is None:
        return 0
    if not res.success and _proven_infeasible(res):
        raise QFTError(failure)                       # proven: exit 2
    first, details = _split_message(failure)
    print(f"qftopt: design failed: {first}", file=sys.stderr)
    for d in details:
        print(f"  {d}", file=sys.stderr)
    return 1


def _reference_prefilter(problem: Any, res: Any) -> Any:
    """The least-peak-input prefilter of a problem with a ``[reference]`` table (None otherwise)."""
    from .prefilter.reference import reference_prefilter
    from .prefilter.time_domain import ReferenceSignal

    tab = problem.reference
    if tab is None:
        return None
    kind = "a step" if tab.omega == 0 else f"{tab.amplitude:g} sin({tab.omega:g} t)"
    T = problem.sample_time
    print(f"reference prefilter{'' if T is None else f' in z (T = {T:g} s, at the sampling instants)'}: {kind}, "
          f"|r - y| <= {tab.e_max:g} from t = {tab.from_time:g} s, least peak input ...")
    rres = reference_prefilter(problem.templates, res.controller, tab.e_max,
                               reference=ReferenceSignal(tab.amplitude, tab.omega), t_final=tab.t_final,
                               n_poles=tab.poles, relative_degree=tab.relative_degree, from_time=tab.from_time)
    print(f"reference prefilter: {rres.status} ({rres.message})")
    return rres


def _design_prefilter(problem: Any, res: Any) -> Any:
    """The prefilter of a problem with a ``[prefilter]`` table and a tracking spec (None otherwise)."""
    from .prefilter import PrefilterStructure, synthesize_prefilter

    table = problem.prefilter
    tracking = problem.tracking
    if table is None:
        return None
    if not tracking:
        raise QFTError("[prefilter] needs a tracking spec: there is no tolerance for the prefilter to meet")
    T = problem.sample_time
    print(f"prefilter {table.zeros}/{table.poles}" + ("" if T is None else f" in z (T = {T:g} s, designed in the w' "
                                                       "plane)") + f" ({table.objective}"
          + (f", tolerances up to {table.bandwidth:g} rad/s" if table.bandwidth else "") + ") ...", flush=True)
    pres = synthesize_prefilter(problem.templates, res.controller, tracking[0],
                                PrefilterStructure(table.zeros, table.poles), objective=table.objective,
                                bandwidth=table.bandwidth, raise_on_failure=False)
    first, details = _split_message(pres.message)
    print(f"prefilter status: {pres.status.value} ({first})")
    for d in details:
        print(f"  {d}")
    if pres.prefilter is not None:
        F = pres.prefilter
        print(f"prefilter {pres.structure.label}: num {np.asarray(F.num[0][0]).tolist()}")
        print(f"{'':>14}den {np.asarray(F.den[0][0]).tolist()}" + ("" if T is None else f"  (in z, dt = {T:g} s)"))
    return pres


def _parse_coefficients(text: str, what: str) -> list[float]:
    try:
        vals = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise QFTError(f"--{what}: expected numbers separated by spaces, got {text!r}") from None
    if not vals:
        raise QFTError(f"--{what}: no coefficients")
    return vals


def _verify_designs(problem: Any, args: argparse.Namespace) -> tuple[Any, Any, str]:
    """(controller, prefilter, where they come from) of ``verify``: --num/--den (and --fnum/--fden), or
    --design DESIGN.json, or the file's [controller] and [prefilter] num/den; --fnum/--fden override."""
    import control

    from .design_file import read_design

    if (args.num is None) != (args.den is None):
        raise QFTError("--num and --den go together (the controller's numerator and denominator)")
    if (args.fnum is None) != (args.fden is None):
        raise QFTError("--fnum and --fden go together (the prefilter's numerator and denominator)")
    if args.design is not None and args.num is not None:
        raise QFTError("--design and --num/--den both give a controller: give one of them")
    from .design_file import check_design_timebase

    # coefficients given here are in z (dt = T) for a sampled problem
    dt = () if problem.sample_time is None else (problem.sample_time,)
    if args.num is not None:
        G = control.tf(_parse_coefficients(args.num, "num"), _parse_coefficients(args.den, "den"), *dt)
        F, where = None, "--num/--den"
    elif args.design is not None:
        saved = read_design(args.design, candidate=True)
        G, F, where = saved.controller, saved.prefilter, f"the design {args.design}"
        check_design_timebase(problem, G, F, where=where)
        if saved.candidate:
            where = f"the best infeasible candidate of the failed design {args.design} (status {saved.status})"
    elif problem.controller is not None and problem.controller.tf is not None:
        G = problem.controller.tf
        F = problem.prefilter.tf if problem.prefilter is not None else None
        where = f"[controller] num/den of {args.problem}"
    else:
        raise QFTError(f"no controller to verify: give --num and --den, --design DESIGN.json, or "
                       f"[controller] num/den in {args.problem}")
    if args.fnum is not None:
        F = control.tf(_parse_coefficients(args.fnum, "fnum"), _parse_coefficients(args.fden, "fden"), *dt)
    return G, F, where


def _cmd_verify(args: argparse.Namespace) -> int:
    from .design_file import verify_design
    from .io import load_problem, to_jsonable, write_json

    problem = load_problem(args.problem)
    if _is_mimo(problem):
        return _mimo_verify(problem, args)
    G, F, where = _verify_designs(problem, args)
    if args.num is None:
        print(f"verifying the controller{' and prefilter' if F is not None else ''} of {where}")
    v = verify_design(problem, G, F)
    print(v.summary())
    if args.json:
        write_json(args.json, to_jsonable(v.to_dict()))
        print(f"wrote {args.json}")
    return 0 if v.success else 1


# ----------------------------------------------------------------------------- MIMO (a plant matrix)
def _is_mimo(problem: Any) -> bool:
    from .mimo.problem_file import MimoProblem

    return isinstance(problem, MimoProblem)


def _mimo_summary(problem: Any) -> str:
    ts = problem.templates          # a plant matrix singular for some plant of the box: ProblemFileError, exit 2
    return (f"{problem.source or 'problem'}: {problem.n} x {problem.n} plant matrix, {ts.n_plants} plants x "
            f"{ts.n_omega} design frequencies, {len(problem.specs)} element specs")


def _mimo_bounds(problem: Any) -> int:
    print(_mimo_summary(problem))
    raise QFTError(f"bounds of a {problem.n} x {problem.n} plant matrix: the bounds of each loop depend on the loops "
                   "closed before it (sequential loop closing), so there are no bounds of the problem alone; "
                   "qftopt design reports each loop's bounds (loop_designs in its --json) and qftopt verify checks "
                   "a design's elements")


def _mimo_design(problem: Any, args: argparse.Namespace) -> int:
    """``qftopt design`` on a plant matrix: :func:`qftopt.mimo.design_file.design_mimo_problem`."""
    from .io import write_json
    from .mimo.design_file import design_mimo_problem, mimo_design_document

    if args.objective not in (None, "hf_gain"):
        raise QFTError(f"--objective {args.objective}: a MIMO (sequential) design minimizes each loop's "
                       "high-frequency gain; only hf_gain is supported")
    print(_mimo_summary(problem) + f"; sequential loop closing, order "
          f"{list(problem.order) if problem.order else list(range(1, problem.n + 1))}")
    options = _with_time_limit(dict((problem.synthesis or {}).get("options") or {}), args.time_limit,
                               DEFAULT_DESIGN_TIME_LIMIT_S)       # the limit of each loop's synthesis
    cb, close_bar = _message_progress(keep=False)
    try:
        res = design_mimo_problem(problem, backend=args.backend, options=options, zeros=args.zeros,
                                  poles=args.poles, progress=cb)
    finally:
        close_bar()
    print(res.report())
    if args.json:
        write_json(args.json, mimo_design_document(res))
        print(f"wrote {args.json}")
    if args.plot:
        print("qftopt: --plot: no Nichols chart is drawn for a MIMO design", file=sys.stderr)
    if res.success:
        return 0
    first, details = _split_message(res.message)
    print(f"qftopt: design failed: {first}", file=sys.stderr)
    for d in details:
        print(f"  {d}", file=sys.stderr)
    return 1


def _mimo_verify(problem: Any, args: argparse.Namespace) -> int:
    """``qftopt verify`` on a plant matrix: --design DESIGN.json (controller.loops) or [controller] loops num/den."""
    from .io import to_jsonable, write_json
    from .mimo.design_file import read_mimo_design, verify_mimo_problem

    n = problem.n
    if args.num is not None or args.den is not None or args.fnum is not None or args.fden is not None:
        raise QFTError(f"--num/--den and --fnum/--fden give one SISO controller or prefilter; a {n} x {n} plant "
                       "matrix takes --design DESIGN.json (controller.loops) or [controller] loops with num/den")
    if args.design is not None:
        saved = read_mimo_design(args.design, n=n)
        G, F, where = saved.controllers, saved.prefilters, f"the design {args.design}"
    elif problem.controllers is not None:
        G, F, where = problem.controllers, problem.given_prefilters, f"[controller] loops num/den of {args.problem}"
    else:
        raise QFTError(f"no controllers to verify: give --design DESIGN.json or num/den in every [controller] loops "
                       f"entry of {args.problem}")
    print(_mimo_summary(problem))
    print(f"verifying the {n} loop controllers{' and prefilters' if F is not None else ''} of {where}")
    v = verify_mimo_problem(problem, G, F)
    print(v.report())
    if args.json:
        write_json(args.json, to_jsonable(v.to_dict()))
        print(f"wrote {args.json}")
    return 0 if v.success else 1


def _sweep_executor(args: argparse.Namespace) -> tuple[Any, Any]:
    """(executor or Client, closer): ``--scheduler`` connects to a Dask cluster, ``--jobs`` sizes a pool."""
    if args.scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise QFTError("--scheduler needs Dask: pip install 'qftopt[dask]'") from None
        client = Client(args.scheduler)
        return client, client.close
    if args.jobs is not None:
        import concurrent.futures as cf

        ex = cf.ProcessPoolExecutor(max_workers=max(1, args.jobs))
        return ex, lambda: ex.shutdown(wait=True)
    return None, lambda: None


def _sweep_progress(total_hint: int) -> tuple[Callable, Callable]:
    """A progress bar on a terminal (tqdm), plain lines otherwise; returns (callback, close)."""
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total_hint, unit="structure", file=sys.stderr)

        def cb(pt, done, total):
            bar.n = done
            bar.set_postfix_str(f"{pt.label} {pt.status}")
            bar.refresh()
        return cb, bar.close

    def line(pt, done, total):
        k = f"k_hf {pt.hf_gain_db:8.2f} dB" if pt.success else _split_message(pt.message)[0][:160]
        print(f"[{done}/{total}] {pt.label}: {pt.status} {k} ({pt.time_s:.1f} s)", flush=True)
    return line, lambda: None


def _sweep_prefilter(problem: Any, args: argparse.Namespace) -> Any:
    """The prefilter structure of a problem with a ``[prefilter]`` table and a tracking spec."""
    if not args.prefilter or problem.prefilter is None or not problem.tracking:
        return None
    from .prefilter import PrefilterStructure

    return PrefilterStructure(problem.prefilter.zeros, problem.prefilter.poles)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .io import load_problem, write_json
    from .sweep import order_sweep, parse_orders

    problem = load_problem(args.problem)
    if _is_mimo(problem):
        raise QFTError(f"sweep of a {problem.n} x {problem.n} plant matrix: the order sweep is for SISO problems; "
                       "qftopt design with [controller] loops sets each loop's order")
    orders = parse_orders(args.orders)
    ex, close = _sweep_executor(args)
    cb, close_bar = _sweep_progress(len(orders))
    try:
        # each structure is written as it finishes: to --store, else beside --json (a rerun resumes)
        store = args.store or (f"{args.json}.partial.jsonl" if args.json else None)
        # the synthesis options of qftopt design on the same file: a structure design verifies, the sweep does
        syn = dict(problem.synthesis or {})
        options = _with_time_limit(dict(syn.get("options") or {}), args.time_limit, DEFAULT_SWEEP_TIME_LIMIT_S)
        if problem.verify_omega is not None:
            options["verify"] = {**dict(options.get("verify") or {}), "extra_omega": problem.verify_omega}
        res = order_sweep(problem.templates, problem.specs, orders, executor=ex,
                          backend=args.backend or syn.get("backend", "ipopt"),
                          prefilter=_sweep_prefilter(problem, args), progress=cb, store=store, limit_poles=args.limit,
                          options=options or None)
    finally:
        close_bar()
        close()
    print(res.to_markdown(), end="")
    if args.json:
        write_json(args.json, res.to_dict())
        print(f"wrote {args.json}")
    if args.markdown:
        Path(args.markdown).write_text(res.to_markdown())
        print(f"wrote {args.markdown}")
    if args.plot:
        from .plotting import save_figure

        print(f"wrote {save_figure(res.plot()[0].figure, args.plot)}")
    return 0 if res.success else 1


# ----------------------------------------------------------------------------- parser
def _cmd_studio(args: argparse.Namespace) -> int:
    from .studio.cli import run

    return run(args)


_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "bounds": _cmd_bounds, "fjr": _cmd_fjr, "design": _cmd_design, "verify": _cmd_verify, "sweep": _cmd_sweep,
    "studio": _cmd_studio}


#: default ``--time-limit`` of ``qftopt design`` (s of wall-clock time for the synthesis)
DEFAULT_DESIGN_TIME_LIMIT_S = 600.0
#: default ``--time-limit`` of ``qftopt sweep`` (s for each structure's synthesis)
DEFAULT_SWEEP_TIME_LIMIT_S = 600.0
_NO_LIMIT = "none"


def time_limit_arg(text: str) -> float | str:
    """``--time-limit``: positive seconds, or ``none`` (also ``0``) for no limit.

    Examples
    --------
    >>> time_limit_arg("90"), time_limit_arg("none"), time_limit_arg("0")
    (90.0, 'none', 'none')
    """
    t = text.strip().lower()
    if t in (_NO_LIMIT, "off", "inf"):
        return _NO_LIMIT
    try:
        v = float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds (a positive number) or 'none', got {text!r}") from None
    if not np.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"expected seconds (a positive number) or 'none', got {text!r}")
    return _NO_LIMIT if v == 0 else v


def _with_time_limit(options: dict, flag: float | str | None, default: float) -> dict:
    """``options`` with the synthesis option ``time_limit``: the flag's value, else the problem file's
    ``[synthesis] options.time_limit``, else ``default``; ``none`` removes it (no limit)."""
    out = dict(options)
    if flag is None:
        out.setdefault("time_limit", default)
    elif flag == _NO_LIMIT:
        out["time_limit"] = None
    else:
        out["time_limit"] = float(flag)
    if out.get("time_limit") is None:
        out.pop("time_limit", None)
    return out


def _non_negative_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {n}")
    return n


_PROBLEM_HELP = "TOML problem file, or the name of a bundled example: " + ", ".join(example_names())
_EXIT = "exit codes: 0 success; 1 a design or verification that fails; 2 bad input, or specs proven infeasible"
_EXAMPLES = {
    "bounds": "Compute the QFT bounds of every spec at the design frequencies; exit 2 if some frequency\n"
              "admits no loop value.\n\nexample:\n"
              "  qftopt bounds benchmark_ex2 --plot bounds.png --json bounds.json\n\n" + _EXIT,
    "design": "Synthesize the fixed-order controller with the least high-frequency gain (or another objective),\n"
              "verify it on the whole frequency axis against the worst plant of the box, then the [prefilter]\n"
              "and [reference] of the file.\n\nexamples:\n"
              "  qftopt design benchmark_ex2 --json design.json --plot design.png\n"
              "  qftopt design benchmark_ex2 --zeros 2 --poles 3 --backend convex\n\n" + _EXIT,
    "verify": "Verify a given controller (and prefilter) against the specs of a problem file: --num/--den,\n"
              "a design JSON (--design), or the file's own [controller] and [prefilter] num/den.\n\nexamples:\n"
              "  qftopt verify benchmark_ex2 --num \"6 30\" --den \"0.00333 1\"\n"
              "  qftopt verify benchmark_ex2 --design design.json\n"
              "  qftopt verify saved_design.toml\n\n" + _EXIT,
    "sweep": "Synthesize every structure of a list of orders in parallel: k_hf and crossover against order,\n"
             "with the high-order limit as the asymptote.\n\nexamples:\n"
             "  qftopt sweep benchmark_ex2 --orders 0/1..3/4 --plot sweep.png --json sweep.json\n"
             "  qftopt sweep benchmark_ex2 --orders 1/2,2/3 --scheduler tcp://host:8786\n\n" + _EXIT,
    "fjr": "The flexible-joint-robot case study of Taghirad & Rahimi (2005) end to end: LTIE templates,\n"
           "bounds, the paper's design and automatic designs (verified), nonlinear simulations, Table 1,\n"
           "the effort-accuracy front and the order sweep; writes report.md, report.json and figures.\n\n"
           "examples:\n  qftopt fjr\n  qftopt fjr --no-synthesis --out paper-only\n\n" + _EXIT,
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests).

    Examples
    --------
    >>> p = build_parser()
    >>> p.parse_args(["bounds", "x.toml"]).command
    'bounds'
    """
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="qftopt", description="Automatic QFT robust-control design.",
        epilog="exit codes: 0 success; 1 a design or verification that fails; 2 bad input, or specs proven "
               "infeasible before any solve. Example: qftopt design benchmark_ex2 --json d.json")
    parser.add_argument("--version", action="version", version=f"qftopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    raw = argparse.RawDescriptionHelpFormatter
    b = sub.add_parser("bounds", help="compute QFT bounds of a problem file and plot them on the Nichols chart",
                       formatter_class=raw, description=_EXAMPLES["bounds"])
    b.add_argument("problem", help=_PROBLEM_HELP)
    b.add_argument("--plot", metavar="FILE.png", help="write the Nichols chart (templates, bounds, M-contours)")
    b.add_argument("--json", metavar="PATH", help="write the bounds as JSON")
    d = sub.add_parser("design", help="synthesize a controller for a problem file (verified)",
                       formatter_class=raw, description=_EXAMPLES["design"])
    d.add_argument("problem", help=_PROBLEM_HELP)
    d.add_argument("--backend", choices=["ipopt", "convex"], default=None,
                   help="synthesis backend (default ipopt; convex: fixed poles, cvxpy + Clarabel)")
    d.add_argument("--objective", choices=["hf_gain", "crossover", "noise"], default=None)
    d.add_argument("--zeros", type=_non_negative_int, default=None, help="controller zeros (overrides the file)")
    d.add_argument("--poles", type=_non_negative_int, default=None, help="controller poles (overrides the file)")
    d.add_argument("--json", metavar="PATH", help="write the result as JSON")
    d.add_argument("--plot", metavar="FILE.png", help="Nichols chart with the designed loop")
    d.add_argument("--time-limit", type=time_limit_arg, default=None, metavar="SECONDS",
                   help=f"wall-clock limit of the synthesis (default {DEFAULT_DESIGN_TIME_LIMIT_S:g} s, or the file's "
                        "[synthesis] options.time_limit; 'none' or 0: no limit). A cut run says so and reports "
                        "the verified design found by then, if any")
    v = sub.add_parser("verify", help="verify a controller against a problem file on a dense grid",
                       formatter_class=raw, description=_EXAMPLES["verify"])
    v.add_argument("problem", help=_PROBLEM_HELP)
    v.add_argument("--num", default=None, help='numerator coefficients, highest power first ("c0 c1 ..."; in z '
                                               "for a problem with [design] sample_time); default: --design, else "
                                               "the file's [controller] num/den")
    v.add_argument("--den", default=None, help='denominator coefficients, highest power first ("d0 d1 ...")')
    v.add_argument("--design", metavar="DESIGN.json", default=None,
                   help="verify the controller and prefilter of a qftopt design --json document")
    v.add_argument("--fnum", default=None, help="prefilter numerator (with --fden): tracking checks |Tl| <= |F T| <= |Tu|")
    v.add_argument("--fden", default=None, help="prefilter denominator, highest power first")
    v.add_argument("--json", metavar="PATH", help="write the verification as JSON")
    w = sub.add_parser("sweep", help="synthesize several controller orders (order vs cost of feedback)",
                       formatter_class=raw, description=_EXAMPLES["sweep"])
    w.add_argument("problem", help=_PROBLEM_HELP)
    w.add_argument("--orders", required=True, help="Z/P pairs (0/1,1/1,1/2) or a range (0/1..4/5: z <= p)")
    w.add_argument("--json", metavar="PATH", help="write the sweep as JSON")
    w.add_argument("--markdown", metavar="PATH", help="write the sweep table as markdown")
    w.add_argument("--limit", type=_non_negative_int, default=10, metavar="N",
                   help="poles of the high-order convex limit drawn as the asymptote (default 10; 0: none)")
    w.add_argument("--plot", metavar="PATH", help="write the order/k_hf chart (with the asymptote) here")
    w.add_argument("--jobs", type=_non_negative_int, default=None, metavar="N",
                   help="worker processes (default: one per CPU)")
    w.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster (e.g. tcp://host:8786)")
    w.add_argument("--store", metavar="PATH", help="JSON lines file: each structure is written as it finishes "
                                                   "and a rerun resumes from it (default with --json: "
                                                   "JSON.partial.jsonl)")
    w.add_argument("--backend", default=None, choices=["ipopt", "convex"],
                   help="default: the file's [synthesis] backend, else ipopt (as qftopt design)")
    w.add_argument("--time-limit", type=time_limit_arg, default=None, metavar="SECONDS",
                   help=f"wall-clock limit of each structure's synthesis (default {DEFAULT_SWEEP_TIME_LIMIT_S:g} s; "
                        "'none' or 0: no limit); a structure cut by it is reported as such")
    w.add_argument("--no-prefilter", dest="prefilter", action="store_false",
                   help="skip the [prefilter] of every verified point (designed when the file has one)")
    from .studio.cli import DESCRIPTION as _STUDIO, add_arguments as _studio_arguments

    _studio_arguments(sub.add_parser("studio", help="interactive loop shaping in the browser (qftopt[studio])",
                                     formatter_class=raw, description=_STUDIO))
    f = sub.add_parser("fjr", help="the flexible-joint-robot case study end to end (the main job)",
                       formatter_class=raw, description=_EXAMPLES["fjr"])
    f.add_argument("--out", default="fjr-report", metavar="DIR", help="output folder (default: fjr-report)")
    f.add_argument("--random", type=_non_negative_int, default=8, metavar="N",
                   help="random parameter sets in the Monte Carlo besides the 32 box corners (default 8)")
    f.add_argument("--json", metavar="PATH", help="also write the report's JSON here")
    f.add_argument("--sensing", choices=("torque", "encoders"), default="torque",
                   help="spring-torque sensing of the composite law: a joint-torque sensor (default, the paper's "
                        "assumption) or link and motor encoders (z_hat = k_nominal (q1 - q2)); the templates, the "
                        "automatic designs and every simulation use it")
    f.add_argument("--no-sweep", dest="sweep", action="store_false",
                   help="skip the order sweep 0/1 ... 4/5 (with its sin(8t) metrics)")
    f.add_argument("--no-synthesis", dest="synthesis", action="store_false",
                   help="the paper's design only (default: also synthesize the automatic 2/2 design with "
                        "IPOPT and put it beside the paper's in every table and figure)")
    f.add_argument("--synthesis", dest="synthesis", action="store_true", help=argparse.SUPPRESS)
    f.add_argument("--sample-time", type=float, default=None, metavar="T",
                   help="instead, the study under a slow controller sampled every T seconds (the robot, the fast PD "
                        "and the corrective term continuous): the z-domain design on sampled LTIE templates against "
                        "the discretized continuous designs, verified, with the sin(8t) metrics; writes sampled.md "
                        "and sampled.json (--sensing and --json apply)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``qftopt`` console script.

    Examples
    --------
    >>> main(["bounds", "/nonexistent.toml"])  # doctest: +SKIP
    qftopt: error: ...
    2
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "problem", None):  # a bundled example's name stands for its file
        args.problem = resolve_problem_argument(args.problem)
    try:
        return _COMMANDS[args.command](args)
    except QFTError as exc:
        first, details = _split_message(str(exc))
        print(f"qftopt: error: {first}", file=sys.stderr)
        for d in details:
            print(f"  {d}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as exc:
        print(f"qftopt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # pragma: no cover
        print("qftopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
