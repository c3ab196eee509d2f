"""Benchmark: the studio's latencies in the browser (issue 18), measured in the page with the Performance API.

Three measurements, each in the system Chromium (``/usr/bin/chromium``, Playwright) against
``qftopt studio FILE --no-browser --port N`` started as a subprocess:

1. **Pointer move -> redrawn loop** (target: median <= 50 ms), on Example 2 with 10 design
   frequencies (0.1 ... 100 rad/s) and the 400-point loop grid (plus the 10 design frequencies),
   starting from a 6-element controller (gain, two real zeros, two real poles, a complex pole pair).
   For every one of ``--moves`` pointer moves of a drag, the page records the pointer event's
   ``timeStamp``, the end of the loop-redraw callback (``performance.now()`` pushed by the
   callback of :mod:`qftopt.studio.nichols_js` into ``window.qs_perf``) and the end of the next
   paint of the Nichols chart (``performance.now()`` after Bokeh's ``_actual_paint`` of that
   figure).  One move at a time: the next move starts after the paint.  Three drags: a loop
   marker dragged vertically (the gain), a loop marker dragged with the complex-pole row selected
   (the element's two parameters retargeted in JavaScript), and a pole dragged on the pole-zero map.
2. **Release -> verification badge** (target <= 2 s), on Example 2 as shipped (100 plants):
   from the ``pointerup`` event's ``timeStamp`` to the first animation frame at which the badge
   shows PASS/FAIL of the new version (the release is debounced, then verified with
   ``qft.verify`` in the session's worker).  ``--releases`` gain drags of a loop marker.
3. **Page ready after the server starts** (target <= 3 s), on Example 2 as shipped:
   ``--starts`` fresh servers, the browser navigating as soon as the server prints its URL line
   (the server listens); from that line to the Performance-API time
   (``performance.timeOrigin + performance.now()``) of the first animation frame at which the loop
   and the bounds are drawn (an in-page mark, :data:`READY_JS`: polling from Playwright added about
   1 s).  Also from just before the subprocess starts (its Python imports, about 2.5 s on this
   machine, are in it) to the URL line, the page ready and the first badge.

Usage::

    python benchmarks/studio_latency.py [--moves 60] [--releases 10] [--starts 5] [--out benchmarks/results]

Writes ``studio_latency.json`` and ``studio_latency.md``.  The machine's load is recorded with them
(``os.getloadavg``): the numbers are from a shared 2-core machine unless it says otherwise.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import qftopt as qft

REPO = Path(__file__).resolve().parents[1]
TARGETS_MS = {"move": 50.0, "release": 2000.0, "ready": 3000.0}
OMEGA10 = [0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 30.0, 100.0]


def _browser_helpers() -> Any:
    """tests/browser/conftest.py (server start/stop, page hooks, Chromium arguments) as a module."""
    path = REPO / "tests" / "browser" / "conftest.py"
    spec = importlib.util.spec_from_file_location("qftopt_studio_browser_conftest", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def controller_tf() -> Any:
    """The benchmark's starting controller: 6 elements (studio ``Shape``), as a transfer function."""
    from qftopt.studio.elements import ComplexPole, Gain, RealPole, RealZero, Shape

    return Shape((Gain(40.0), RealZero(2.0), RealZero(5.0), RealPole(15.0), RealPole(400.0),
                  ComplexPole(2000.0, 0.6))).tf()


def ten_frequency_problem(folder: Path) -> Path:
    """Example 2 with 10 design frequencies and the 6-element controller as its ``[controller]``."""
    text = qft.examples.path("benchmark_ex2").read_text()
    text, n = re.subn(r"(?m)^frequencies = \[0\.1, 0\.5, 1, 15, 100\]",
                      "frequencies = [" + ", ".join(f"{w:g}" for w in OMEGA10) + "]", text)
    assert n == 1, "benchmark_ex2.toml's design frequencies line changed"
    G = controller_tf()
    num = ", ".join(repr(float(x)) for x in np.ravel(G.num[0][0]))
    den = ", ".join(repr(float(x)) for x in np.ravel(G.den[0][0]))
    text, n = re.subn(r"(?ms)^\[controller\]\nzeros = 1\npoles = 2\n", f"[controller]\nnum = [{num}]\nden = [{den}]\n",
                      text)
    assert n == 1, "benchmark_ex2.toml's [controller] table changed"
    path = folder / "benchmark_ex2_10w.toml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------------------------------------ in-page probes
PROBE_JS = r"""
() => {
  const d = Bokeh.documents[Bokeh.documents.length - 1];
  const models = [...d._all_models.values()];
  const args = models.find(m => m.type === 'CustomJS' && m.args && 'loop' in m.args && 'pz' in m.args).args;
  const nichols = models.find(m => m.type === 'Figure' && m.renderers.some(r => r.data_source === args.loop));
  const view = Bokeh.index.find_one(nichols);
  const P = window.qs_probe = {event: null, callback: null, paints: 0, samples: [], up: null};
  document.addEventListener('pointermove', (e) => { if (e.buttons) { P.event = e.timeStamp; P.callback = null; } }, true);
  document.addEventListener('pointerup', (e) => { P.up = e.timeStamp; }, true);
  window.qs_perf = {push: (t) => { if (P.event != null && P.callback == null) P.callback = t; }};
  const paint = view._actual_paint.bind(view);
  view._actual_paint = function () {
    const r = paint();
    const t = performance.now();
    P.paints += 1;
    if (P.event != null && P.callback != null) {
      P.samples.push({event_to_callback: P.callback - P.event, event_to_paint: t - P.event});
      P.event = null;
    }
    return r;
  };
  return {loop_points: args.loop.data.x.length, markers: args.markers.data.x.length};
}
"""

BADGE_JS = r"""
(v) => new Promise((resolve, reject) => {
  const t0 = performance.now();
  const find = (root) => {
    const el = root.querySelector('.qs-badge');
    if (el) return el;
    for (const n of root.querySelectorAll('*')) if (n.shadowRoot) { const f = find(n.shadowRoot); if (f) return f; }
    return null;
  };
  const deep = (n) => n.nodeType === 3 ? n.textContent :
    (n.shadowRoot ? deep(n.shadowRoot) : '') + [...n.childNodes].map(deep).join('');
  const re = new RegExp('^\\s*(PASS|FAIL) v' + v + ':');
  const tick = () => {
    const el = find(document);
    if (el && re.test(deep(el))) resolve({t: performance.now(), up: window.qs_probe.up, text: deep(el).trim()});
    else if (performance.now() - t0 > 120000) reject(new Error('no badge of v' + v + ' in 120 s: ' + (el ? deep(el) : 'no qs-badge')));
    else requestAnimationFrame(tick);
  };
  tick();
})
"""


def _stats(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs, float)
    if a.size == 0:
        return {"n": 0, "median": float("nan"), "p25": float("nan"), "p75": float("nan"), "min": float("nan"),
                "max": float("nan")}
    return {"n": int(a.size), "median": float(np.median(a)), "p25": float(np.percentile(a, 25)),
            "p75": float(np.percentile(a, 75)), "min": float(a.min()), "max": float(a.max())}


def _drag_moves(tab: Any, start: tuple[float, float], step: tuple[float, float], moves: int) -> list[dict]:
    """Press at ``start``, start the drag (Bokeh's pan starts past a few pixels: 4 moves of 3 px, not
    timed), then ``moves`` timed pointer moves of ``step`` px, each after the previous paint; release.

    Returns the samples and the number of moves not redrawn within 5 s (not timed, reported)."""
    page = tab.page
    page.mouse.move(*start)
    page.mouse.down()
    x, y = start
    norm = max(float(np.hypot(*step)), 1e-9)
    for _ in range(4):
        x, y = x + 3.0 * step[0] / norm, y + 3.0 * step[1] / norm
        page.mouse.move(x, y)
    page.wait_for_function("() => window.qs_probe.samples.length > 0", timeout=30_000)
    page.evaluate("() => { window.qs_probe.samples = []; }")
    missed = 0
    for _ in range(moves):
        x, y = x + step[0], y + step[1]
        n = page.evaluate("() => window.qs_probe.samples.length")
        page.mouse.move(x, y)
        try:
            page.wait_for_function("(n) => window.qs_probe.samples.length > n", arg=n, timeout=5_000)
        except Exception:  # noqa: BLE001 - a move the page did not redraw within 5 s: counted, not timed
            missed += 1
            page.evaluate("() => { window.qs_probe.event = null; }")
    samples = page.evaluate("() => window.qs_probe.samples")
    page.mouse.up()
    return {"samples": samples, "missed": missed}


FRAME_JS = r"""
() => {   // the Nichols chart's frame (plot area) in page pixels: [left, top, right, bottom]
  const d = Bokeh.documents[Bokeh.documents.length - 1];
  const ms = [...d._all_models.values()];
  const cj = ms.find(m => m.type === 'CustomJS' && m.args && 'loop' in m.args && 'markers' in m.args);
  const fig = ms.find(f => f.type === 'Figure' && f.renderers.some(r => r.data_source === cj.args.loop));
  const v = Bokeh.index.find_one(fig);
  const r = v.canvas_view.el.getBoundingClientRect();
  const b = v.frame.bbox;
  return [r.left + b.left, r.top + b.top, r.left + b.right, r.top + b.bottom];
}
"""


def _inward(page: Any, start: tuple[float, float], step: tuple[float, float], moves: int) -> tuple[float, float]:
    """``step`` with its components' signs turned so that ``moves`` steps from ``start`` stay inside the
    Nichols chart's frame (a pointer that leaves the canvas ends Bokeh's drag: those moves were counted
    as not redrawn in the first runs of this benchmark)."""
    left, top, right, bottom = page.evaluate(FRAME_JS)
    sx, sy = step
    if not left + 5 <= start[0] + moves * sx <= right - 5:
        sx = -sx
    if not top + 5 <= start[1] + moves * sy <= bottom - 5:
        sy = -sy
    return sx, sy


def measure_moves(h: Any, browser: Any, moves: int, folder: Path) -> dict[str, Any]:
    problem_file = ten_frequency_problem(folder)
    with h.start_studio(problem_file) as server:
        context = browser.new_context(viewport={"width": 1600, "height": 1200})
        try:
            page = context.new_page()
            page.set_default_timeout(120_000)
            tab = h.StudioPage(page, server).open(server.url)
            info = page.evaluate(PROBE_JS)
            assert info["markers"] == len(OMEGA10) and info["loop_points"] >= 400, info
            el = tab.data("el")
            assert len(el["kind"]) == 6, f"the benchmark's controller has {len(el['kind'])} elements: {el['kind']}"
            out: dict[str, Any] = {"loop_points": info["loop_points"], "design_frequencies": info["markers"],
                                   "elements": el["kind"]}
            j = OMEGA10.index(1.0)
            # 1. a loop marker dragged vertically: the gain
            v = tab.version()
            start = tuple(page.evaluate("(j) => qs_t.markerPoint(j)", j))
            out["marker_gain"] = _drag_moves(tab, start, _inward(page, start, (0.0, -1.5), moves + 4), moves)
            v = tab.wait_new_version(v)["version"]
            tab.wait_badge(v)
            # 2. the same marker with the complex pole selected: the element retargeted in the browser
            tab.page.locator(".qs-elements .slick-row", has_text="complex pole").first.locator(".slick-cell.l1").click()
            page.wait_for_function("() => qs_t.selected().length === 1")
            start = tuple(page.evaluate("(j) => qs_t.markerPoint(j)", j))
            out["marker_element"] = _drag_moves(tab, start, _inward(page, start, (-1.0, -2.0), moves + 4), moves)
            v = tab.wait_new_version(v)["version"]
            tab.wait_badge(v)
            # 3. the real pole on the pole-zero map
            pz = tab.data("pz")
            kinds = tab.data("el")["kind"]
            r = next(i for i, (e, w) in enumerate(zip(pz["element"], pz["what"])) if kinds[e] == "real_pole")
            out["pz_pole"] = _drag_moves(tab, tuple(page.evaluate("(j) => qs_t.rootPoint(j)", r)), (-1.0, 0.0), moves)
            tab.wait_new_version(v)
        finally:
            context.close()
    return out


def measure_releases(h: Any, browser: Any, releases: int) -> tuple[list[float], int]:
    with h.start_studio("benchmark_ex2") as server:
        context = browser.new_context(viewport={"width": 1600, "height": 1200})
        try:
            page = context.new_page()
            page.set_default_timeout(120_000)
            tab = h.StudioPage(page, server).open(server.url)
            page.evaluate(PROBE_JS)
            out: list[float] = []
            missed = 0
            for k in range(releases):
                v = tab.version()
                x, y = page.evaluate("(j) => qs_t.markerPoint(j)", 2)
                dy = -6.0 if k % 2 == 0 else 6.0
                page.mouse.move(x, y)
                page.mouse.down()
                for s in range(1, 6):
                    page.mouse.move(x, y + dy * s)
                page.mouse.up()
                try:
                    new = tab.wait_new_version(v)["version"]
                    res = page.evaluate(BADGE_JS, new)
                except Exception as exc:  # noqa: BLE001 - reported with the results, not timed
                    print(f"release {k}: {exc}", file=sys.stderr)
                    missed += 1
                    continue
                out.append(res["t"] - res["up"])
        finally:
            context.close()
    return out, missed


#: Injected before the page's own scripts: on every animation frame, the first Performance-API time at which
#: the Nichols chart has its view, the loop holds points and a bound curve is drawn (``window.qs_ready``).
READY_JS = r"""
(() => {
  const tick = () => {
    try {
      if (typeof Bokeh !== 'undefined' && Bokeh.documents && Bokeh.documents.length) {
        const d = Bokeh.documents[Bokeh.documents.length - 1];
        const ms = [...d._all_models.values()];
        const cj = ms.find(m => m.type === 'CustomJS' && m.args && 'loop' in m.args && 'markers' in m.args);
        const fig = cj && ms.find(f => f.type === 'Figure' && f.renderers.some(r => r.data_source === cj.args.loop));
        if (fig && cj.args.loop.data.x.length > 0 && Bokeh.index.find_one(fig) != null
            && fig.renderers.some(r => r.glyph.type === 'MultiLine' && 'omega' in r.data_source.data && r.visible
                                       && r.data_source.data.xs.length > 0)) {
          window.qs_ready = performance.timeOrigin + performance.now();
          return;
        }
      }
    } catch (e) { /* the document is still being built */ }
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
})();
"""


def measure_ready(h: Any, browser: Any, starts: int) -> dict[str, list[float]]:
    """``starts`` fresh servers, each with a fresh browser context navigating as soon as the URL line is
    printed: the wall-clock times (ms) from the process start to the URL line, to the page ready (the
    in-page mark of :data:`READY_JS`) and to the first badge; and from the URL line to the page ready."""
    rec: dict[str, list[float]] = {"url_line_ms": [], "page_ready_ms": [], "first_badge_ms": [],
                                   "url_to_ready_ms": []}
    for _ in range(starts):
        with h.start_studio("benchmark_ex2") as server:
            context = browser.new_context(viewport={"width": 1600, "height": 1200})
            try:
                context.add_init_script(READY_JS)
                page = context.new_page()
                page.set_default_timeout(120_000)
                page.goto(server.url)
                page.wait_for_function("() => window.qs_ready != null")
                ready = page.evaluate("() => window.qs_ready")
                page.evaluate(h.HELPERS_JS)
                res = page.evaluate(BADGE_JS.replace("window.qs_probe.up", "0"), h.StudioPage(page, server).version())
                badge = page.evaluate("() => performance.timeOrigin") + res["t"]
                rec["url_line_ms"].append(1000 * (server.url_seen - server.started))
                rec["page_ready_ms"].append(ready - 1000 * server.started)
                rec["first_badge_ms"].append(badge - 1000 * server.started)
                rec["url_to_ready_ms"].append(ready - 1000 * server.url_seen)
            finally:
                context.close()
    return rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--moves", type=int, default=60, help="pointer moves per drag (>= 50)")
    ap.add_argument("--releases", type=int, default=10, help="released drags timed to their badge")
    ap.add_argument("--starts", type=int, default=5, help="server starts timed to the page ready")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    args = ap.parse_args(argv)
    if args.moves < 50:
        ap.error("--moves must be >= 50")
    from playwright.sync_api import sync_playwright

    h = _browser_helpers()
    load_before = os.getloadavg()
    t0 = time.time()
    with sync_playwright() as pw, tempfile.TemporaryDirectory(prefix="qftopt-studio-bench-") as tmp:
        browser = pw.chromium.launch(executable_path=str(h.CHROMIUM), args=h.CHROMIUM_ARGS, headless=True)
        try:
            moves = measure_moves(h, browser, args.moves, Path(tmp))
            releases, releases_missed = measure_releases(h, browser, args.releases)
            ready = measure_ready(h, browser, args.starts)
        finally:
            version = browser.version
            browser.close()
    result = {
        "benchmark": "studio_latency",
        "chromium": version, "python": platform.python_version(), "machine": platform.machine(),
        "cpus": os.cpu_count(), "loadavg_before": load_before, "loadavg_after": os.getloadavg(),
        "wall_s": time.time() - t0, "targets_ms": TARGETS_MS,
        "move": {"problem": "benchmark_ex2 with 10 design frequencies " + str(OMEGA10),
                 "loop_points": moves["loop_points"], "design_frequencies": moves["design_frequencies"],
                 "elements": moves["elements"],
                 **{kind: {"event_to_callback_ms": _stats([s["event_to_callback"] for s in moves[kind]["samples"]]),
                           "event_to_paint_ms": _stats([s["event_to_paint"] for s in moves[kind]["samples"]]),
                           "moves": args.moves, "missed": moves[kind]["missed"]}
                    for kind in ("marker_gain", "marker_element", "pz_pole")}},
        "release_to_badge_ms": {"problem": "benchmark_ex2 (100 plants)", **_stats(releases), "samples": releases,
                                "missed": releases_missed},
        "page_ready": {"problem": "benchmark_ex2", **{k: {**_stats(v), "samples": v} for k, v in ready.items()}},
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "studio_latency.json").write_text(json.dumps(result, indent=2) + "\n")
    (args.out / "studio_latency.md").write_text(markdown(result))
    print(markdown(result))
    return 0


def _row(name: str, s: dict[str, float], target: float | None) -> str:
    ok = "" if target is None else ("yes" if s["median"] <= target else "**no**")
    return (f"| {name} | {s['median']:.1f} | {s['p25']:.1f} - {s['p75']:.1f} | {s['min']:.1f} - {s['max']:.1f} | "
            f"{s['n']} | {'' if target is None else f'{target:g}'} | {ok} |")


def markdown(r: dict[str, Any]) -> str:
    m = r["move"]
    lines = [
        "# Studio latency in the browser (benchmarks/studio_latency.py)", "",
        f"Chromium {r['chromium']}, Python {r['python']}, {r['cpus']} CPUs, load average "
        f"{r['loadavg_before'][0]:.2f} before / {r['loadavg_after'][0]:.2f} after; {r['wall_s']:.0f} s in all. "
        "Times in ms, measured in the page with the Performance API.", "",
        "| measurement | median | p25 - p75 | min - max | n | target | met |",
        "|---|---|---|---|---|---|---|",
    ]
    names = {"marker_gain": "loop marker, vertical (gain)", "marker_element": "loop marker, complex pole selected",
             "pz_pole": "real pole on the pole-zero map"}
    for kind, label in names.items():
        lines.append(_row(f"move -> redrawn loop painted: {label}", m[kind]["event_to_paint_ms"], TARGETS_MS["move"]))
        lines.append(_row(f"move -> redraw callback done: {label}", m[kind]["event_to_callback_ms"], None))
    lines.append(_row("release -> verification badge (Example 2, 100 plants)", r["release_to_badge_ms"],
                      TARGETS_MS["release"]))
    pr = r["page_ready"]
    lines.append(_row("server started (its URL line) -> page ready (loop and bounds drawn)", pr["url_to_ready_ms"],
                      TARGETS_MS["ready"]))
    lines.append(_row("process start -> URL line (Python imports, problem loaded, server listening)",
                      pr["url_line_ms"], None))
    lines.append(_row("process start -> page ready", pr["page_ready_ms"], None))
    lines.append(_row("process start -> first verification badge", pr["first_badge_ms"], None))
    missed = {names[k]: m[k]["missed"] for k in names if m[k]["missed"]}
    lines += ["", f"Moves not redrawn within 5 s (not timed): {missed or 'none'}."]
    lines += ["", f"Moves: {m['problem']}, a {m['loop_points']}-point loop ({m['design_frequencies']} design "
              f"frequencies among them), controller elements {', '.join(m['elements'])}; one move at a time, "
              "from the pointer event's timeStamp to the end of the Nichols chart's next paint.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
