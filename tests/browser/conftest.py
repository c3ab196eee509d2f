"""Fixtures of the studio's browser tests (issue 18): a studio server and the system Chromium.

* :func:`studio_server` starts ``qftopt studio PROBLEM --no-browser --port N`` as a subprocess,
  waits for its line ``qftopt studio: http://127.0.0.1:N/`` and stops it (SIGINT, then SIGTERM,
  then SIGKILL of the process it started) at the end.  :func:`start_studio` does the same for the
  benchmark script.
* The browser is pytest-playwright's ``browser`` fixture launched on Debian's ``/usr/bin/chromium``
  (``playwright install`` downloads a browser and cannot work here): the launch arguments are set
  by overriding ``browser_type_launch_args``.  Every ``page`` gets a fresh context (its own studio
  session).
* :class:`StudioPage` wraps a page with the DOM hooks of the studio spec (``qs-badge``,
  ``qs-state``, ``qs-version``, ...) and reads the Bokeh sources through the arguments of the
  loop-redraw ``CustomJS`` (``p0``, ``el``, ``loop``, ``markers``, ``pz``:
  :mod:`qftopt.studio.nichols_js`).

No assertion here or in the tests is timed: timeouts only bound how long a test waits for the
page before it fails, and they are generous (the CI machine is two loaded cores).
"""
from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import pytest

CHROMIUM = Path("/usr/bin/chromium")
#: Chromium's arguments: headless, no sandbox (containers), nothing that reaches the network.
CHROMIUM_ARGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
#: How long a test waits for the server's URL line / the page / a verification (s): bounds, not measurements.
SERVER_START_S = 120.0
PAGE_READY_S = 120.0
VERIFY_S = 120.0
URL_LINE = re.compile(r"^qftopt studio: (http://\S+/)\s*$")
REPO = Path(__file__).resolve().parents[2]
SCREENSHOTS = REPO / "docs" / "_static" / "studio"

#: Injected into every page: the studio's Bokeh sources and the page coordinates of data points.
HELPERS_JS = r"""
(() => {
  const doc = () => {
    if (typeof Bokeh === 'undefined' || !Bokeh.documents || Bokeh.documents.length === 0)
      throw new Error('no Bokeh document in the page');
    return Bokeh.documents[Bokeh.documents.length - 1];
  };
  const models = () => [...doc()._all_models.values()];
  const redraw = () => {
    // the loop redraw's arguments; after a page rebuild (a loaded file), the one whose figure is shown
    const cj = models().filter(m => m.type === 'CustomJS' && m.args && ['p0', 'el', 'loop', 'markers', 'pz'].every(k => k in m.args));
    if (cj.length === 0)
      throw new Error('no CustomJS with the arguments p0, el, loop, markers, pz (the loop redraw of qftopt.studio.nichols_js)');
    const live = cj.filter(m => {
      const p = models().find(f => f.type === 'Figure' && f.renderers.some(r => r.data_source === m.args.loop));
      return p != null && Bokeh.index.find_one(p) != null;
    });
    return (live.length ? live : cj)[0].args;
  };
  const plotOf = (src) => {
    const p = models().find(m => m.type === 'Figure' && m.renderers.some(r => r.data_source === src));
    if (p == null) throw new Error('no figure draws this source');
    return p;
  };
  const toPage = (plot, x, y) => {
    const v = Bokeh.index.find_one(plot);
    if (v == null) throw new Error('the figure has no view (not rendered)');
    const r = v.canvas_view.el.getBoundingClientRect();
    return [r.left + v.frame.x_scale.compute(x), r.top + v.frame.y_scale.compute(y)];
  };
  const toData = (plot, px, py) => {
    const v = Bokeh.index.find_one(plot);
    const r = v.canvas_view.el.getBoundingClientRect();
    return [v.frame.x_scale.invert(px - r.left), v.frame.y_scale.invert(py - r.top)];
  };
  window.qs_t = {
    ready() { try { return redraw().loop.data.x.length > 0; } catch (e) { return false; } },
    data(name) { return JSON.parse(JSON.stringify(redraw()[name].data)); },
    bounds() {   // the bound curves of the Nichols chart (multi-lines with an omega column)
      const plot = plotOf(redraw().loop);
      return plot.renderers.filter(r => r.glyph.type === 'MultiLine' && 'omega' in r.data_source.data)
        .map(r => ({visible: r.visible, lines: r.data_source.data.xs.length,
                    points: Array.from(r.data_source.data.xs).reduce((a, xs) => a + xs.length, 0),
                    omega: Array.from(r.data_source.data.omega)}));
    },
    selected() { return Array.from(redraw().el.selected.indices); },
    rootPoint(j) { const pz = redraw().pz; return toPage(plotOf(pz), pz.data.x[j], pz.data.y[j]); },
    markerPoint(j) { const m = redraw().markers; return toPage(plotOf(m), m.data.x[j], m.data.y[j]); },
    pzData(px, py) { return toData(plotOf(redraw().pz), px, py); },
    nicholsData(px, py) { return toData(plotOf(redraw().loop), px, py); },
  };
})();
"""


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class StudioServer:
    """A running ``qftopt studio`` subprocess: its URL, process and when it was started."""

    url: str
    process: subprocess.Popen
    started: float                      # time.time() just before the process was started
    url_seen: float                     # time.time() when the URL line was read
    stdout: list[str] = field(default_factory=list)
    stderr_path: Path | None = None

    def stderr(self) -> str:
        """What the server wrote on stderr so far."""
        if self.stderr_path is None or not self.stderr_path.exists():
            return ""
        return self.stderr_path.read_text(errors="replace")


def _stop(proc: subprocess.Popen) -> None:
    """Stop the server we started: SIGINT (the server's own shutdown), SIGTERM, SIGKILL."""
    for sig, wait in ((signal.SIGINT, 10.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            return
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue


@contextmanager
def start_studio(problem: str | Path, *, port: int | None = None, timeout: float = SERVER_START_S
                 ) -> Iterator[StudioServer]:
    """Run ``qftopt studio PROBLEM --no-browser --port N`` until the block ends.

    Fails (``pytest.fail``) with the server's stderr if it exits or prints no URL line in time.
    """
    port = free_port() if port is None else port
    cmd = [sys.executable, "-m", "qftopt", "studio", str(problem), "--no-browser", "--port", str(port)]
    errfile = tempfile.NamedTemporaryFile(prefix="qftopt-studio-stderr-", suffix=".txt", delete=False)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    started = time.time()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=errfile, text=True, cwd=REPO, env=env)
    lines: list[str] = []
    url_box: list[tuple[str, float]] = []
    got = threading.Event()

    def drain() -> None:            # read stdout to the end (a full pipe would block the server)
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            m = URL_LINE.match(line.strip())
            if m and not url_box:
                url_box.append((m.group(1), time.time()))
                got.set()
        got.set()

    threading.Thread(target=drain, daemon=True).start()
    try:
        got.wait(timeout)
        if not url_box:
            _stop(proc)
            err = Path(errfile.name).read_text(errors="replace")
            pytest.fail(f"`{' '.join(cmd)}` printed no line 'qftopt studio: http://...' within {timeout:.0f} s "
                        f"(exit code {proc.poll()}); stdout: {''.join(lines)[-2000:]!r}; stderr: {err[-4000:]}")
        url, seen = url_box[0]
        yield StudioServer(url, proc, started, seen, lines, Path(errfile.name))
    finally:
        _stop(proc)
        errfile.close()
        try:
            os.unlink(errfile.name)
        except OSError:
            pass


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args: dict) -> dict:
    """pytest-playwright launches the system Chromium (no downloaded browser)."""
    return {**browser_type_launch_args, "executable_path": str(CHROMIUM), "args": CHROMIUM_ARGS, "headless": True}


@pytest.fixture(scope="session")
def browser_context_args(browser_context_args: dict) -> dict:
    """A window large enough for the whole studio page."""
    return {**browser_context_args, "viewport": {"width": 1600, "height": 1200}}


@pytest.fixture(scope="module")
def studio_ex2() -> Iterator[StudioServer]:
    """``qftopt studio benchmark_ex2`` (Example 2, 100 plants) for the module's tests."""
    with start_studio("benchmark_ex2") as server:
        yield server


# ---------------------------------------------------------------------------------------------- the page
BADGE = re.compile(r"^\s*(PASS|FAIL) v(\d+):")
#: The text of an element and of the shadow roots below it.
DEEP_TEXT_JS = r"""(el) => {
  const walk = (n) => {
    if (n.nodeType === Node.TEXT_NODE) return n.textContent;
    let t = n.shadowRoot ? walk(n.shadowRoot) : "";
    for (const c of n.childNodes) if (c.nodeName !== "STYLE" && c.nodeName !== "SCRIPT") t += walk(c);
    return t;
  };
  return walk(el);
}"""


@dataclass
class StudioPage:
    """A Playwright page showing the studio, with the spec's DOM hooks."""

    page: Any
    server: StudioServer | None = None

    # -------------------------------------------------------------- opening
    def open(self, url: str, *, timeout: float = PAGE_READY_S) -> "StudioPage":
        """Go to ``url``; wait until the loop is drawn and the first verification badge is shown."""
        self.page.goto(url, timeout=timeout * 1000)
        self.wait_ready(timeout=timeout)
        return self

    def wait_ready(self, *, timeout: float = PAGE_READY_S) -> None:
        """The page's hooks are there, the loop is drawn and the current version's badge is shown."""
        for hook in ("qs-nichols", "qs-pzmap", "qs-elements", "qs-badge", "qs-state", "qs-version", "qs-message"):
            try:
                self.page.locator(f".{hook}").first.wait_for(state="attached", timeout=timeout * 1000)
            except Exception as exc:  # noqa: BLE001 - the message names the missing hook
                raise AssertionError(f"the studio page has no element with the CSS class {hook!r} "
                                     f"(DOM hook of the studio spec) after {timeout:.0f} s: {exc}") from None
        self.page.evaluate(HELPERS_JS)
        self.page.wait_for_function("() => window.qs_t && window.qs_t.ready()", timeout=timeout * 1000)
        self.wait_text("qs-badge", BADGE.pattern, timeout=timeout)
        self.wait_badge(self.version(), timeout=timeout)

    # -------------------------------------------------------------- hooks
    def hook(self, name: str) -> Any:
        """The first element with CSS class ``name`` (Playwright pierces the shadow roots)."""
        return self.page.locator(f".{name}").first

    def button(self, name: str) -> Any:
        """The ``<button>`` of the widget with CSS class ``name``."""
        loc = self.page.locator(f".{name} button")
        return loc.first if loc.count() else self.hook(name)

    def text(self, name: str) -> str:
        """The text of the hook ``name``, shadow roots included (Panel renders panes in them)."""
        loc = self.hook(name)
        if not loc.count():
            raise AssertionError(f"the studio page has no element with the CSS class {name!r}")
        return loc.evaluate(DEEP_TEXT_JS)

    def wait_text(self, name: str, pattern: str, *, timeout: float = 60.0) -> str:
        """Wait until the text of ``name`` matches the regular expression ``pattern``; the text."""
        stop = time.monotonic() + timeout
        text = ""
        while True:
            text = self.text(name)
            if re.search(pattern, text):
                return text
            if time.monotonic() > stop:
                raise AssertionError(f"{name} shows {text[:500]!r}, not /{pattern}/, after {timeout:.0f} s")
            self.page.wait_for_timeout(100)

    def state(self) -> dict[str, Any]:
        """The hidden ``qs-state`` JSON: ``{"version", "controller": {"num", "den"}, "prefilter"}``."""
        text = self.text("qs-state").strip()
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise AssertionError(f"qs-state does not hold JSON: {text[:300]!r} ({exc})") from None

    def version(self) -> int:
        """The current version (from ``qs-state``; ``qs-version`` must show the same)."""
        v = int(self.state()["version"])
        shown = self.text("qs-version")
        assert re.search(rf"\bv{v}\b", shown), f"qs-version shows {shown!r}, qs-state has version {v}"
        return v

    def wait_version(self, v: int, *, timeout: float = 60.0) -> dict[str, Any]:
        """Wait until ``qs-state`` has version ``v`` (and ``qs-version`` shows it); the state."""
        self.wait_text("qs-state", rf'"version":\s*{v}\b', timeout=timeout)
        self.wait_text("qs-version", rf"\bv{v}\b", timeout=timeout)
        return self.state()

    def wait_new_version(self, after: int, *, timeout: float = 60.0) -> dict[str, Any]:
        """Wait for a state newer than version ``after`` (versions only grow: a new state after an
        undo skips the versions of the dropped redo branch); the state."""
        stop = time.monotonic() + timeout
        while True:
            st = self.state()
            if int(st["version"]) > after:
                return self.wait_version(int(st["version"]), timeout=timeout)
            if time.monotonic() > stop:
                raise AssertionError(f"no state newer than v{after} after {timeout:.0f} s: qs-state {st}")
            self.page.wait_for_timeout(100)

    def wait_badge(self, v: int, *, timeout: float = VERIFY_S) -> str:
        """Wait for the verification badge of version ``v``; its text (the error names the state and
        the last message when it does not come)."""
        try:
            return self.wait_text("qs-badge", rf"^\s*(PASS|FAIL) v{v}:", timeout=timeout).strip()
        except AssertionError as exc:
            log = self.server.stderr()[-3000:] if self.server is not None else ""
            raise AssertionError(f"{exc}; qs-state {self.text('qs-state')[:300]}; qs-message "
                                 f"{self.message()[:300]!r}; the server's log:\n{log}") from None

    def data(self, name: str) -> dict[str, list]:
        """A Bokeh source of the loop redraw as the browser has it: ``p0``, ``el``, ``loop``, ``markers``, ``pz``."""
        return self.page.evaluate("(n) => qs_t.data(n)", name)

    def elements_text(self) -> str:
        """What the element list shows."""
        return self.text("qs-elements")

    def message(self) -> str:
        """The text of ``qs-message``."""
        return self.text("qs-message")

    # -------------------------------------------------------------- actions
    def click(self, name: str) -> None:
        """Click the button with CSS class ``name``."""
        self.button(name).click()

    def drag(self, start: tuple[float, float], end: tuple[float, float], steps: int = 12) -> None:
        """Press at ``start``, move to ``end`` in ``steps`` pointer moves, release (page pixels)."""
        mouse = self.page.mouse
        mouse.move(*start)
        mouse.down()
        for k in range(1, steps + 1):
            t = k / steps
            mouse.move(start[0] + t * (end[0] - start[0]), start[1] + t * (end[1] - start[1]))
        mouse.up()

    def fill(self, name: str, text: str) -> None:
        """Type ``text`` into the text input with CSS class ``name``."""
        box = self.page.locator(f".{name} input").first
        box.fill(text)
        box.press("Enter")

    def screenshot(self, name: str, hook: str | None = None) -> Path:
        """Save a screenshot (of the element ``hook``, or the viewport) to docs/_static/studio/NAME.png."""
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        path = SCREENSHOTS / f"{name}.png"
        target = self.hook(hook) if hook else self.page
        target.screenshot(path=str(path))
        return path


@pytest.fixture(scope="module")
def open_tab(studio_ex2: StudioServer) -> Any:
    """``open_tab(page)``: the page on the Example 2 server, loop drawn and first badge shown."""
    def go(page: Any) -> StudioPage:
        page.set_default_timeout(60_000)
        return StudioPage(page, studio_ex2).open(studio_ex2.url)

    return go


@pytest.fixture(scope="module")
def tab(browser: Any, browser_context_args: dict, open_tab: Any) -> Iterator[StudioPage]:
    """One tab on Example 2 for the whole module (its own browser context: its own studio session;
    opening Example 2 computes its bounds, so the tests share it and each works from the version it finds)."""
    context = browser.new_context(**browser_context_args)
    try:
        yield open_tab(context.new_page())
    finally:
        context.close()
