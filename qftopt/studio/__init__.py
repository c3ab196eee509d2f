"""qftopt studio: interactive QFT loop shaping in the browser (Panel + Bokeh).

A thin front end over the library (nothing in the library imports it): the Nichols chart with
the bounds, templates and the nominal loop; the controller as a list of elements edited by typing
or by dragging (the loop follows the pointer in the browser); every released edit verified by
:func:`qftopt.verify` in a background worker; the optimizer, the order sweep and the prefilter
design one click away; undo/redo; save and load.

* ``qftopt studio FILE.toml [--port N] [--no-browser] [--host H]`` serves it (:func:`serve`);
* ``qft.studio(problem)`` returns the page as a Panel object (shown inline in Jupyter).

Panel and Bokeh are the optional extra ``qftopt[studio]``; importing this package does not import
them (only :func:`studio` and :func:`serve` do).

Examples
--------
>>> import qftopt as qft
>>> page = qft.studio(qft.examples.load("benchmark_ex2"), verify_on_start=False)  # doctest: +SKIP
"""
from __future__ import annotations

import sys
import types
from typing import Any

__all__ = ["studio", "serve", "Session"]


def studio(problem: Any = None, *, controller: Any = None, prefilter: Any = None, verify_on_start: bool = True) -> Any:
    """The studio page of ``problem`` (a :class:`qftopt.Problem`, a path, or a bundled example's
    name; None: the chooser of the bundled examples) as a Panel object.

    In Jupyter it renders inline (after ``pn.extension()``); ``.servable()`` or :func:`serve` serve it.

    Examples
    --------
    >>> import qftopt as qft
    >>> page = qft.studio("benchmark_ex2", verify_on_start=False)   # doctest: +SKIP
    """
    from .server import Session

    return Session(problem, controller=controller, prefilter=prefilter, verify_on_start=verify_on_start).container


def serve(problem: Any = None, *, port: int = 0, host: str = "127.0.0.1", open_browser: bool = True,
          controller: Any = None, prefilter: Any = None, block: bool = True,
          announce: Any = None) -> Any:
    """Serve the studio on ``http://host:port/`` (one independent session per browser tab).

    See :func:`qftopt.studio.server.serve`.
    """
    from .server import serve as _serve

    return _serve(problem, port=port, host=host, open_browser=open_browser, controller=controller,
                  prefilter=prefilter, block=block, announce=announce)


def __getattr__(name: str) -> Any:
    if name == "Session":
        from .server import Session

        return Session
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class _CallableModule(types.ModuleType):
    """``qft.studio(problem)``: the package itself calls :func:`studio`."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return studio(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
