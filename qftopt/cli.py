"""The ``qftopt`` command line: a thin shell over the library.

Every command accepts ``--json PATH`` for a machine-readable result and exits
non-zero with a one-line error (``qftopt: error: ...``) on bad input or when a
computation fails.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .exceptions import QFTError

__all__ = ["main", "build_parser"]


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _use_agg() -> None:
    import matplotlib

    matplotlib.use("Agg")


# ----------------------------------------------------------------------------- bounds
def _cmd_bounds(args: argparse.Namespace) -> int:
    from .bounds import compute_bounds
    from .io import load_problem, write_json

    problem = load_problem(args.problem)
    t0 = time.perf_counter()
    templates = problem.templates
    t1 = time.perf_counter()
    bounds = compute_bounds(templates, problem.specs, phases_deg=problem.phases_deg, raise_on_infeasible=False)
    t2 = time.perf_counter()
    print(f"{problem.source or 'problem'}: {templates.n_plants} plants x {templates.n_omega} design frequencies, "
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
    cs = run_case_study(args.out, n_random=args.random, progress=lambda m: print(m, flush=True))
    if args.json:
        write_json(args.json, json.loads((Path(args.out) / "report.json").read_text()))
        print(f"wrote {args.json}")
    return 0


# ----------------------------------------------------------------------------- parser
_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {"bounds": _cmd_bounds, "fjr": _cmd_fjr}


def _non_negative_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {n}")
    return n


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests).

    Examples
    --------
    >>> p = build_parser()
    >>> p.parse_args(["bounds", "x.toml"]).command
    'bounds'
    """
    parser = argparse.ArgumentParser(prog="qftopt", description="Automatic QFT robust-control design.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    b = sub.add_parser("bounds", help="compute QFT bounds of a problem file and plot them on the Nichols chart")
    b.add_argument("problem", help="TOML problem file")
    b.add_argument("--plot", metavar="FILE.png", help="write the Nichols chart (templates, bounds, M-contours)")
    b.add_argument("--json", metavar="PATH", help="write the bounds as JSON")
    f = sub.add_parser("fjr", help="the flexible-joint-robot case study end to end (the main job)")
    f.add_argument("--out", default="fjr-report", metavar="DIR", help="output folder (default: fjr-report)")
    f.add_argument("--random", type=_non_negative_int, default=8, metavar="N",
                   help="random parameter sets in the Monte Carlo besides the 32 box corners (default 8)")
    f.add_argument("--json", metavar="PATH", help="also write the report's JSON here")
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
    try:
        return _COMMANDS[args.command](args)
    except QFTError as exc:
        print(f"qftopt: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as exc:
        print(f"qftopt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # pragma: no cover
        print("qftopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
