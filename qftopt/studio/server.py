"""Serving the studio: one :class:`Session` per browser tab on Panel's (Tornado) server.

The server binds ``127.0.0.1`` unless told otherwise (another host prints a warning: anyone who
can reach it can run the optimizer on this machine); Bokeh's websocket origins are restricted to
the address served.  Each tab gets its own :class:`Session` (its own history and
:class:`~qftopt.studio.jobs.JobRunner`); when the tab closes the session's runner is shut down.
"""
from __future__ import annotations

import socket
import warnings
import webbrowser
from pathlib import Path
from typing import Any, Callable

from ..exceptions import InputError

__all__ = ["Session", "serve", "resolve_problem", "origins_for", "LOOPBACK"]

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def resolve_problem(problem: Any) -> tuple[Any, Any, Any]:
    """``(Problem, controller, prefilter)`` from a Problem, a path (a saved design's controller and
    prefilter come with it) or a bundled example's name; ``(None, None, None)`` for None.

    Examples
    --------
    >>> resolve_problem("benchmark_ex2")[0].name
    'QFT Toolbox Example 2'
    """
    from ..io import Problem

    if problem is None or isinstance(problem, Problem):
        return problem, None, None
    from .. import examples

    text = str(problem)
    path = Path(examples.resolve_problem_argument(text))
    if not path.exists() and Path(text).stem in examples.names():   # examples/NAME.toml of a checkout
        path = examples.path(Path(text).stem)
    if not path.exists():
        raise InputError(f"no problem file {text!r} (and no bundled example of that name: "
                         f"{', '.join(examples.names())})")
    from . import files

    return files.load_design(path)


class Session:
    """One browser tab: a container whose content is the chooser or a :class:`~qftopt.studio.app.Studio`.

    Parameters
    ----------
    problem : Problem, path, example name or None
    controller, prefilter : optional
        Starting design (default: the file's saved design, else the gain 1).
    """

    def __init__(self, problem: Any = None, *, controller: Any = None, prefilter: Any = None,
                 verify_on_start: bool = True, prebuilt: Any = None) -> None:
        import panel as pn

        from .jobs import JobRunner

        self.runner = prebuilt.runner if prebuilt is not None else JobRunner()
        self.doc = pn.state.curdoc if pn.state.curdoc is not None and pn.state.curdoc.session_context else None
        self.verify_on_start = verify_on_start
        self.studio: Any = None
        self.container = pn.Column(sizing_mode="stretch_width")
        if prebuilt is not None:
            self._adopt(prebuilt)
        else:
            prob, G, F = resolve_problem(problem)
            if prob is None:
                self.container.objects = [self._chooser()]
            else:
                self.open(prob, controller if controller is not None else G,
                          prefilter if prefilter is not None else F)
        if self.doc is not None:
            pn.state.on_session_destroyed(lambda ctx: self.close())

    def _chooser(self) -> Any:
        import panel as pn

        from .. import examples

        opts = {f"{n}: {examples.describe(n)}": n for n in examples.names()}
        sel = pn.widgets.Select(label="bundled examples", options=opts, css_classes=["qs-chooser"], width=640)
        btn = pn.widgets.Button(label="Open", color="primary", css_classes=["qs-open"])
        msg = pn.pane.HTML("", css_classes=["qs-message"])

        def go(_: Any) -> None:
            try:
                self.open(examples.load(sel.value), None, None)
            except Exception as exc:  # noqa: BLE001 - reported in the page
                msg.object = f"{type(exc).__name__}: {exc}"

        btn.on_click(go)
        return pn.Column("## qftopt studio: choose an example problem", sel, btn, msg)

    def open(self, problem: Any, controller: Any, prefilter: Any) -> Any:
        """Show a new studio page for ``problem`` (replacing the current one)."""
        from .app import Studio

        later = self.doc is not None and self.verify_on_start and self.studio is None
        first = 0 if self.studio is None else self.studio.history.new_state().version   # versions only grow
        studio = Studio(problem, controller=controller, prefilter=prefilter, runner=self.runner, doc=self.doc,
                        verify_on_start=self.verify_on_start and not later, first_version=first)
        if later:       # the first page: verify once it is being drawn (not competing with its building)
            self.doc.add_timeout_callback(lambda: studio.schedule_verification(immediate=True), 1000)
        studio.on_open = self.open
        if self.studio is not None:
            self.studio.close()             # the old page's results are not applied to the new one
        self.studio = studio
        self.container.objects = [studio.view()]
        return studio

    @staticmethod
    def prebuild(problem: Any, *, controller: Any = None, prefilter: Any = None) -> Any:
        """A studio page for ``problem`` built before any tab asks for it (its own runner, no
        document, not yet verified), for :func:`serve` to hand to the first tab; None for the
        chooser (no problem)."""
        from .app import Studio
        from .jobs import JobRunner

        prob, G, F = resolve_problem(problem)
        if prob is None:
            return None
        studio = Studio(prob, controller=controller if controller is not None else G,
                        prefilter=prefilter if prefilter is not None else F, runner=JobRunner(),
                        verify_on_start=False)
        studio.view()
        return studio

    def _adopt(self, studio: Any) -> None:
        """Show the prebuilt ``studio`` in this tab: attached to the session's document, verified
        once its page is being drawn."""
        if self.doc is not None:
            studio.attach(self.doc)
        if self.verify_on_start:
            if self.doc is not None:
                self.doc.add_timeout_callback(lambda: studio.schedule_verification(immediate=True), 1000)
            else:
                studio.schedule_verification(immediate=True)
        studio.on_open = self.open
        self.studio = studio
        self.container.objects = [studio.view()]

    def close(self) -> None:
        """Stop this tab's background work (its results are no longer applied, its processes killed)."""
        if self.studio is not None:
            self.studio.close()
        self.runner.shutdown()


def _free_port(host: str) -> int:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def origins_for(host: str, port: int) -> list[str]:
    """The websocket origins allowed for a server on ``host:port`` (loopback: both spellings).

    Examples
    --------
    >>> origins_for("127.0.0.1", 5077)
    ['127.0.0.1:5077', 'localhost:5077']
    """
    if host in LOOPBACK:
        return [f"127.0.0.1:{port}", f"localhost:{port}"]
    return [f"{host}:{port}"]


def serve(problem: Any = None, *, port: int = 0, host: str = "127.0.0.1", open_browser: bool = True,
          controller: Any = None, prefilter: Any = None, block: bool = True,
          announce: Callable[[str], None] | None = None) -> Any:
    """Serve the studio; ``announce`` gets the line ``qftopt studio: http://HOST:PORT/``.

    Parameters
    ----------
    problem : Problem, path, example name or None
        None: the chooser of the bundled examples.
    port : int
        0: a free port.
    host : str
        The address to bind (default loopback; another one prints a warning).
    open_browser : bool
        Open the URL in the default browser.
    block : bool
        Run the server's loop here (until interrupted); else return the started server.
    announce : callable, optional
        Receives the URL line once the server listens (``qftopt studio`` passes ``print``; library
        code never prints). A non-loopback ``host`` is warned about with :func:`warnings.warn`.

    Returns
    -------
    bokeh.server.server.Server
    """
    import panel as pn

    from . import keys  # noqa: F401 - its component's model must exist before the first page is served

    # a wrong file or name fails here, before the server starts; the first tab's page is built now
    # (the page on screen 2.5 -> ... s after the URL line, measured: docs/studio.md)
    ready = [Session.prebuild(problem, controller=controller, prefilter=prefilter)]
    if host not in LOOPBACK:
        warnings.warn(f"qftopt studio: serving on {host}: anyone who can reach this address can use the "
                      "studio (and run the optimizer on this machine)", UserWarning, stacklevel=2)
    port = int(port) or _free_port(host)

    def make() -> Any:
        first = ready.pop() if ready else None
        return Session(problem, controller=controller, prefilter=prefilter, prebuilt=first).container

    server = pn.serve(make, port=port, address=host, websocket_origin=origins_for(host, port), show=False,
                      start=False, title="qftopt studio", verbose=False,
                      check_unused_sessions_milliseconds=1000, unused_session_lifetime_milliseconds=2000)
    server.start()
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{shown}:{port}/"
    if announce is not None:
        announce(f"qftopt studio: {url}")
    if open_browser:
        webbrowser.open(url)
    if block:
        try:
            server.io_loop.start()
        except KeyboardInterrupt:
            pass
        finally:
            server.stop()
            for unused in ready:         # no tab came: the prebuilt page's worker
                if unused is not None:
                    unused.runner.shutdown()
    return server
