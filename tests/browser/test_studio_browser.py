"""The studio in a real browser (issue 18): Example 2 served by ``qftopt studio``, driven in Chromium.

One tab (a module-scoped page: one studio session, opened once, since opening Example 2 computes its
bounds) goes through the issue's checks in order; each test works from the version it finds, so a
failure in one does not change what the next one checks:

* the bounds and the nominal loop are drawn (the Bokeh sources are non-empty; the loop's markers
  are at 20 log10 |P0(j w) G(j w)| of the controller in ``qs-state``, computed here);
* a pole dragged with the mouse on the pole-zero map changes the element list and the loop while the
  pointer moves, and the release commits it; the verification badge then agrees with ``qft.verify``
  computed here on the controller of ``qs-state`` (PASS/FAIL, worst spec, worst margin to 1e-6 dB);
* undo and redo with the buttons and with Ctrl+Z / Ctrl+Shift+Z;
* a bad value typed in the element list is refused with a message in ``qs-message``;
* a second tab is an independent session;
* "Optimize from here" (structure 1/2) gives a verified design as a new step of the history (8.6 s
  on the loaded 2-core machine, so not marked slow);
* save (TOML and JSON) and load: the saved files re-verify with ``qftopt verify`` identically.

Screenshots for docs/studio.md are written to docs/_static/studio/.  No assertion is timed.
"""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip(f"{CHROMIUM} is absent (Debian's chromium package; .ci/run installs it with apt-get)",
                allow_module_level=True)

import control  # noqa: E402

import qftopt as qft  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
MARGIN_TOL_DB = 1e-6
PROBLEM = "benchmark_ex2"          # the problem of the conftest's studio_ex2 server
StudioPage = Any                   # conftest.StudioPage (the fixtures hand it out)


@pytest.fixture(scope="module")
def problem() -> Any:
    return qft.examples.load(PROBLEM)


# ---------------------------------------------------------------------------------------------- helpers
def controller_of(state: dict[str, Any]) -> control.TransferFunction:
    c = state.get("controller")
    assert c and "num" in c and "den" in c, f"qs-state has no controller num/den: {state}"
    return control.tf([float(x) for x in c["num"]], [float(x) for x in c["den"]])


def prefilter_of(state: dict[str, Any]) -> control.TransferFunction | None:
    f = state.get("prefilter")
    return None if not f else control.tf([float(x) for x in f["num"]], [float(x) for x in f["den"]])


def verify_state(problem: Any, state: dict[str, Any]) -> Any:
    """``qft.verify`` as ``qftopt verify`` runs it, on the design of ``state``."""
    return qft.verify(problem.plant, problem.specs, controller_of(state), prefilter=prefilter_of(state),
                      design_omega=problem.omega, extra_omega=problem.verify_omega)


def worst_row(v: Any) -> Any:
    rows = [c for c in v.specs if not math.isnan(c.worst_margin_db)]
    return max(rows, key=lambda c: c.worst_margin_db)


def badge_margin(tab: StudioPage, text: str) -> float:
    """The worst margin (dB) the badge shows, at a precision that can be compared to 1e-6 dB.

    Either the badge holds an element with ``data-worst-margin-db`` (the exact value), or its text
    prints ``margin <number> dB`` with at least 6 decimals."""
    exact = tab.page.locator(".qs-badge [data-worst-margin-db]")
    if exact.count():
        return float(exact.first.get_attribute("data-worst-margin-db"))
    m = re.search(r"margin\s+([+-]?\d+(?:\.(\d*))?(?:e[+-]?\d+)?)\s*dB", text)
    assert m, f"the badge shows no 'margin <number> dB': {text!r}"
    decimals = len(m.group(2) or "")
    assert decimals >= 6, (
        f"the badge prints the worst margin with {decimals} decimals ({m.group(1)} dB in {text!r}): it cannot be "
        f"compared to qft.verify to {MARGIN_TOL_DB:g} dB. studio-ui: print it with at least 6 decimals, or put the "
        "exact value in a data-worst-margin-db attribute of an element inside qs-badge")
    return float(m.group(1))


def check_badge(tab: StudioPage, problem: Any, version: int) -> tuple[str, Any]:
    """The badge of ``version`` against ``qft.verify`` of the controller in ``qs-state``."""
    text = tab.wait_badge(version)
    state = tab.state()
    assert state["version"] == version, (f"qs-state moved to v{state['version']} while checking v{version}; the "
                                         f"server's log:\n{tab.server.stderr()[-3000:] if tab.server else ''}")
    v = verify_state(problem, state)
    assert text.startswith("PASS" if v.success else "FAIL"), \
        f"badge {text!r}, qft.verify: success={v.success} ({v.message})"
    row = worst_row(v)
    assert re.search(rf"\b{re.escape(row.kind)}\b", text), f"badge {text!r} does not name the worst spec {row.kind}"
    shown = badge_margin(tab, text)
    assert abs(shown - v.worst_margin_db) <= MARGIN_TOL_DB, \
        f"badge margin {shown!r} dB, qft.verify {v.worst_margin_db!r} dB ({text!r})"
    m = re.search(r"omega\s*=\s*([0-9.eE+-]+)", text)
    assert m, f"the badge gives no frequency 'omega = ...': {text!r}"
    assert math.isclose(float(m.group(1)), row.at_omega, rel_tol=1e-3), \
        f"badge frequency {m.group(1)} rad/s, qft.verify's worst at {row.at_omega:.6g} rad/s"
    assert ("UNSTABLE" in text) == (v.stable is False), f"badge {text!r}, qft.verify stable={v.stable}"
    return text, v


def same_tf(a: dict[str, Any], b: dict[str, Any], rtol: float = 1e-9) -> bool:
    """Two ``{"num", "den"}`` as the same transfer function (coefficients scaled by den's leading one)."""
    if a is None or b is None:
        return a is b
    an, ad = np.asarray(a["num"], float), np.asarray(a["den"], float)
    bn, bd = np.asarray(b["num"], float), np.asarray(b["den"], float)
    if an.shape != bn.shape or ad.shape != bd.shape:
        return False
    return bool(np.allclose(an / ad[0], bn / bd[0], rtol=rtol, atol=0)
                and np.allclose(ad / ad[0], bd / bd[0], rtol=rtol, atol=0))


def add_element(tab: StudioPage, kind: str) -> dict[str, Any]:
    """Add an element of ``kind`` with qs-add-kind / qs-add; the new state."""
    v = tab.version()
    tab.page.locator(".qs-add-kind select").first.select_option(kind)
    tab.click("qs-add")
    return tab.wait_new_version(v)


def neutral_focus(tab: StudioPage) -> None:
    """Focus the page outside any text field (keyboard shortcuts of the page)."""
    tab.page.locator("h2").first.click()


# ---------------------------------------------------------------------------------------------- tests
def test_bounds_and_loop_drawn(tab: StudioPage, problem: Any) -> None:
    loop = tab.data("loop")
    assert len(loop["x"]) >= 400 and len(loop["x"]) == len(loop["y"]), f"loop of {len(loop['x'])} points"
    assert all(math.isfinite(x) for x in loop["x"] + loop["y"]), "the loop has non-finite points"
    bounds = tab.page.evaluate("qs_t.bounds()")
    shown = [b for b in bounds if b["visible"] and b["points"] > 0]
    assert shown, f"no bound curve drawn on the Nichols chart: {bounds}"
    drawn = {float(w) for b in shown for w in b["omega"]}
    missing = [w for w in problem.omega if not any(math.isclose(w, d) for d in drawn)]
    assert not missing, f"no bound drawn at the design frequencies {missing} (drawn: {sorted(drawn)})"
    markers = tab.data("markers")
    np.testing.assert_allclose(markers["omega"], problem.omega, rtol=1e-12)
    # the markers sit on the nominal loop of the controller in qs-state: 20 log10 |P0 G|, phase mod 360
    state = tab.state()
    G = controller_of(state)
    w = np.asarray(problem.omega, float)
    P0, _ = problem.templates.nominal_response(w)
    L = np.asarray(P0) * np.asarray(G(1j * w)).ravel()
    np.testing.assert_allclose(markers["y"], 20 * np.log10(np.abs(L)), atol=1e-6)
    dphi = (np.asarray(markers["x"]) - np.degrees(np.angle(L)) + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(dphi, 0.0, atol=1e-6)
    tab.screenshot("nichols", "qs-nichols")
    tab.screenshot("page")
    check_badge(tab, problem, state["version"])


def test_drag_pole_changes_elements_and_loop_and_badge_agrees(tab: StudioPage, problem: Any) -> None:
    state = add_element(tab, "real_pole")
    v1 = state["version"]
    tab.page.wait_for_function("() => qs_t.data('pz').x.length > 0")
    el0, pz0, loop0 = tab.data("el"), tab.data("pz"), tab.data("loop")
    text0 = tab.elements_text()
    j = max(i for i, what in enumerate(pz0["what"]) if what == "pole"
            and el0["kind"][pz0["element"][i]] == "real_pole")
    i = pz0["element"][j]
    x, y = tab.page.evaluate("(j) => qs_t.rootPoint(j)", j)
    end = (x - 60.0, y)                                  # to the left: a faster pole
    target = tab.page.evaluate("([px, py]) => qs_t.pzData(px, py)", list(end))
    mouse = tab.page.mouse
    mouse.move(x, y)
    mouse.down()
    for k in range(1, 13):
        mouse.move(x + k * (end[0] - x) / 12, y)
    # while the pointer is down: the browser has redrawn, nothing is committed yet
    el_mid, loop_mid = tab.data("el"), tab.data("loop")
    assert tab.state()["version"] == v1, "a state was committed before the release"
    assert el_mid["p1"][i] != el0["p1"][i], "the element did not follow the pointer while dragging"
    assert max(abs(a - b) for a, b in zip(loop_mid["y"], loop0["y"])) > 1e-3, "the loop was not redrawn while dragging"
    mouse.up()
    state = tab.wait_new_version(v1)
    v2 = state["version"]
    el1, loop1 = tab.data("el"), tab.data("loop")
    omega_new = el1["p1"][i]
    assert el1["kind"] == el0["kind"], f"element kinds changed: {el0['kind']} -> {el1['kind']}"
    assert math.isclose(omega_new, -target[0], rel_tol=0.02), \
        f"real pole at omega = {omega_new}, released at s = {target[0]:.6g}"
    assert omega_new > el0["p1"][i], f"the pole moved right ({el0['p1'][i]} -> {omega_new}), dragged left"
    tab.wait_text("qs-elements", "^(?!" + re.escape(text0) + "$)", timeout=30.0)   # the list shows the new value
    assert max(abs(a - b) for a, b in zip(loop1["y"], loop0["y"])) > 1e-3, "the loop did not change"
    poles = np.roots(state["controller"]["den"])
    assert np.isclose(poles, -omega_new, rtol=1e-6).any(), f"qs-state's poles {poles}, element at -{omega_new}"
    tab.wait_badge(v2)
    tab.screenshot("drag")
    check_badge(tab, problem, v2)


def test_undo_redo_buttons_and_keys(tab: StudioPage, problem: Any) -> None:
    s0 = tab.state()
    s1 = add_element(tab, "real_zero")
    s2 = add_element(tab, "real_pole")
    v0, v1, v2 = s0["version"], s1["version"], s2["version"]
    n0 = len(tab.data("el")["kind"]) - 2
    count = {v0: n0, v1: n0 + 1, v2: n0 + 2}

    def at(v: int, s: dict[str, Any]) -> None:
        got = tab.wait_version(v)
        assert same_tf(got["controller"], s["controller"]), f"v{v}: {got['controller']} != {s['controller']}"
        tab.page.wait_for_function("(n) => qs_t.data('el').kind.length === n", arg=count[v])   # the list follows

    tab.click("qs-undo")
    at(v1, s1)
    tab.click("qs-undo")
    at(v0, s0)
    tab.click("qs-redo")
    at(v1, s1)
    neutral_focus(tab)
    tab.page.keyboard.press("Control+z")
    at(v0, s0)
    tab.page.keyboard.press("Control+Shift+z")
    at(v1, s1)
    tab.page.keyboard.press("Control+Shift+z")
    at(v2, s2)
    assert tab.button("qs-redo").is_disabled(), "redo is enabled at the newest state"
    assert tab.button("qs-undo").is_enabled(), "undo is disabled with states behind"
    check_badge(tab, problem, v2)


def _edit_cell(tab: StudioPage, row_text: str, column: int, value: str, expect: str, *, open_with: str = "dblclick"
               ) -> str:
    """Type ``value`` into column ``column`` (0: #, 1: element, 2: names, 3..5: parameters) of the row
    of the element list whose text contains ``row_text``; wait for ``expect`` (a pattern) in
    ``qs-message`` and return the message.  The cell's editor is opened as a user does
    (``open_with``: a double click, or a click then Enter) and typed into with the keyboard; a
    redraw of the table that closes the editor before Enter (right after the row was added) is
    retried, twice at most."""
    last: AssertionError | None = None
    for _ in range(3):
        cell = tab.page.locator(".qs-elements .slick-row", has_text=row_text).first.locator(f".slick-cell.l{column}")
        if open_with == "dblclick":
            cell.dblclick()
        else:
            cell.click()
            tab.page.keyboard.press("Enter")
        tab.page.keyboard.press("Control+a")
        tab.page.keyboard.type(value)
        tab.page.keyboard.press("Enter")
        try:
            return tab.wait_text("qs-message", expect, timeout=10.0)
        except AssertionError as exc:
            last = exc
    raise AssertionError(f"typing {value!r} into the {row_text} row: {last}")


def test_bad_value_refused_with_message(tab: StudioPage) -> None:
    state = add_element(tab, "complex_pole")
    v = state["version"]
    el = tab.data("el")
    i = el["kind"].index("complex_pole")
    zeta = el["p2"][i]
    msg = _edit_cell(tab, "complex pole", 4, "1.3", r"1\.3")
    assert re.search(r"zeta|ζ", msg) and "(0, 1]" in msg, f"qs-message: {msg!r}"
    assert tab.state()["version"] == v, "a refused value made a new state"
    assert same_tf(tab.state()["controller"], state["controller"]), "a refused value changed the controller"
    tab.page.wait_for_function("([i, z]) => qs_t.data('el').p2[i] === z", arg=[i, zeta])
    msg = _edit_cell(tab, "complex pole", 3, "-2", r"-2\b", open_with="enter")
    assert "must be > 0" in msg, f"qs-message: {msg!r}"
    assert tab.state()["version"] == v, "a refused value made a new state"
    tab.screenshot("refused", "qs-message")


def test_two_tabs_are_independent(tab: StudioPage, open_tab: Any) -> None:
    page_b = tab.page.context.new_page()
    try:
        b = open_tab(page_b)
        a_before = tab.state()
        b0 = b.state()
        assert b0["version"] == 0 and b0["controller"]["num"] == [1.0] and b0["controller"]["den"] == [1.0], \
            f"a new tab does not start at the file's design (v0, G = 1): {b0}"
        a1 = add_element(tab, "real_pole")
        assert b.state() == b0, "an edit in tab A changed tab B"
        b1 = add_element(b, "lead_lag")
        assert b1["version"] == 1
        assert same_tf(tab.state()["controller"], a1["controller"]), "an edit in tab B changed tab A"
        tab.click("qs-undo")
        tab.wait_version(a_before["version"])
        assert b.state() == b1, "undo in tab A moved tab B"
        b.click("qs-undo")
        b.wait_version(0)
        assert tab.state()["version"] == a_before["version"], "undo in tab B moved tab A"
    finally:
        page_b.close()


def test_optimize_from_here_gives_a_verified_step(tab: StudioPage, problem: Any) -> None:
    s0 = tab.state()
    v0 = s0["version"]
    tab.fill("qs-structure", "1/2")
    tab.click("qs-optimize")
    state = tab.wait_new_version(v0, timeout=600.0)
    v1 = state["version"]
    assert not same_tf(state["controller"], s0["controller"]), "the optimizer left the controller as it was"
    tab.wait_badge(v1)
    tab.screenshot("optimized")
    text, v = check_badge(tab, problem, v1)
    assert text.startswith("PASS") and v.success, f"the optimized design does not verify: {text!r}"
    tab.click("qs-undo")                                 # the optimized design is one more step of the history
    back = tab.wait_version(v0)
    assert same_tf(back["controller"], s0["controller"])
    tab.click("qs-redo")
    tab.wait_version(v1)


def _qftopt_verify(*args: str, out: Path) -> dict[str, Any]:
    proc = subprocess.run([sys.executable, "-m", "qftopt", "verify", *args, "--json", str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode in (0, 1), f"qftopt verify {' '.join(args)}: exit {proc.returncode}\n{proc.stderr}"
    return json.loads(out.read_text())


def _same_verification(doc: dict[str, Any], v: Any, what: str) -> None:
    assert doc["success"] == v.success, f"{what}: success {doc['success']}, in the page's design {v.success}"
    assert abs(doc["worst_margin_db"] - v.worst_margin_db) <= MARGIN_TOL_DB, \
        f"{what}: worst margin {doc['worst_margin_db']!r}, qft.verify {v.worst_margin_db!r}"
    for d, c in zip(doc["specs"], v.specs, strict=True):
        assert d["kind"] == c.kind
        if not math.isnan(c.worst_margin_db):
            assert abs(d["worst_margin_db"] - c.worst_margin_db) <= MARGIN_TOL_DB, f"{what}: {c.kind}"


def test_save_and_load(tab: StudioPage, problem: Any, tmp_path: Path) -> None:
    state = tab.state()
    v = verify_state(problem, state)
    saved: dict[str, Path] = {}
    for fmt in ("json", "toml"):
        path = tmp_path / f"design.{fmt}"
        tab.page.locator(".qs-save-format select").first.select_option(fmt)
        tab.fill("qs-save-path", str(path))
        tab.click("qs-save")
        tab.wait_text("qs-message", re.escape(f"saved v{state['version']} to {path}"))
        assert path.exists(), f"qs-message says saved, no file {path}"
        saved[fmt] = path
    _same_verification(_qftopt_verify(str(saved["toml"]), out=tmp_path / "v_toml.json"), v, "qftopt verify SAVED.toml")
    _same_verification(_qftopt_verify(PROBLEM, "--design", str(saved["json"]), out=tmp_path / "v_json.json"), v,
                       "qftopt verify benchmark_ex2 --design SAVED.json")
    # load the saved TOML back: the same design, verified the same
    tab.fill("qs-load-path", str(saved["toml"]))
    tab.click("qs-load")
    loaded = _wait_for_design(tab, state["controller"], saved["toml"])
    _, v_loaded = check_badge(tab, problem, loaded["version"])
    assert same_tf(tab.state()["controller"], state["controller"])
    assert abs(v_loaded.worst_margin_db - v.worst_margin_db) <= MARGIN_TOL_DB


def _wait_for_design(tab: StudioPage, controller: dict[str, Any], path: Path, timeout_s: float = 120.0
                     ) -> dict[str, Any]:
    """Wait until the page says it loaded ``path`` (``loaded PATH as vN`` in ``qs-message``: the state
    shown before the load may already hold the same controller, so it cannot be the signal), then for
    the badge of vN; the state, which holds ``controller``."""
    msg = tab.wait_text("qs-message", rf"loaded {re.escape(str(path))} as v\d+", timeout=timeout_s)
    v = int(re.search(r" as v(\d+)", msg).group(1))
    state = tab.wait_version(v, timeout=timeout_s)
    tab.wait_badge(v, timeout=timeout_s)
    assert same_tf(state["controller"], controller, rtol=1e-9), \
        f"after loading {path}, v{v} holds {state['controller']}, not the saved {controller}"
    return state
