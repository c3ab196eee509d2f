"""``qftopt studio [FILE.toml] [--port N] [--no-browser] [--host H]``: the command's arguments and run.

:mod:`qftopt.cli` registers the subcommand with :func:`add_arguments` and calls :func:`run`.

Examples
--------
>>> import argparse
>>> p = argparse.ArgumentParser()
>>> add_arguments(p)
>>> a = p.parse_args(["benchmark_ex2", "--port", "5077", "--no-browser"])
>>> a.problem, a.port, a.no_browser, a.host
('benchmark_ex2', 5077, True, '127.0.0.1')
"""
from __future__ import annotations

import argparse
import sys

__all__ = ["DESCRIPTION", "add_arguments", "run"]

DESCRIPTION = ("Interactive loop shaping in the browser: the Nichols chart with the bounds and the nominal loop, "
               "the controller as elements edited by typing or dragging, live verification, the optimizer one "
               "click away, undo/redo, save and load. Serves http://127.0.0.1:PORT/ (one session per tab) and "
               "opens it; no FILE: a chooser of the bundled examples.\n\nExamples:\n"
               "  qftopt studio benchmark_ex2\n"
               "  qftopt studio my_problem.toml --port 5077 --no-browser")


def _port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"a port is in 0..65535, got {v}")
    return v


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``qftopt studio``."""
    parser.add_argument("problem", nargs="?", default=None,
                        help="problem file (a saved design's controller and prefilter come with it) or a bundled "
                             "example's name; omitted: choose an example in the page")
    parser.add_argument("--port", type=_port, default=0, help="port (default: a free one)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default 127.0.0.1; another address is reachable from the network: "
                             "a warning is printed)")
    parser.add_argument("--no-browser", action="store_true", help="do not open the page in a browser")


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted (the URL line ``qftopt studio: http://HOST:PORT/`` comes first)."""
    try:
        import bokeh  # noqa: F401
        import panel  # noqa: F401
    except ImportError as exc:
        from ..exceptions import QFTError

        raise QFTError(f"qftopt studio needs Panel and Bokeh ({exc.name} is missing): "
                       "pip install 'qftopt[studio]'") from None
    from . import serve

    import logging
    import warnings

    log = logging.getLogger("qftopt.studio")      # the session's states and failures, on stderr
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("qftopt studio: %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = lambda m, *a, **k: print(f"warning: {m}", file=sys.stderr, flush=True)
        serve(args.problem, port=args.port, host=args.host, open_browser=not args.no_browser,
              announce=lambda line: print(line, flush=True))
    return 0
