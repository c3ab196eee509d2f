"""Server-side tests of the studio page (no browser): Example 2's sources hold the library's bounds,
templates and loop; typed edits, released drags, verification, undo/redo, save and load go through
the Python callbacks as the browser would trigger them."""
from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

pytest.importorskip("panel")
pytest.importorskip("bokeh")

import qftopt as qft  # noqa: E402
from qftopt.plotting import bound_curves  # noqa: E402
from qftopt.studio import views  # noqa: E402
from qftopt.studio.app import Studio, badge_text  # noqa: E402
from qftopt.studio.elements import (ComplexPole, Gain, RealPole, RealZero, Shape, gain_for,  # noqa: E402
                                    retarget, shape_from_tf)
from qftopt.templates import loop_response  # noqa: E402

# a verified 1/2 design of Example 2 (qft.synthesize, k_hf 128.85 dB)
G_PASS = control.tf([2770224.3284581583, 10523726.912535653], [1.0, 1193.7122915660416, 704320.1774318471])


@pytest.fixture(scope="module")
def problem():
    return qft.examples.load("benchmark_ex2")


@pytest.fixture
def studio(problem):
    st = Studio(problem, controller=Shape((Gain(2.0), RealZero(1.0), RealPole(50.0))), verify_on_start=False)
    st.view()                         # the page builds (figures, widgets, callbacks)
    yield st
    st.close()


def _db(x):
    return 20.0 * np.log10(np.abs(x))


def test_bounds_sources_are_the_librarys_curves(studio, problem):
    bounds = qft.compute_bounds(problem.templates, problem.specs, phases_deg=problem.phases_deg)
    shifts = views._shifts(bounds.phases_deg, studio.window)
    for kind in ("lower", "upper", "closure"):
        src = studio.sources[f"bound-{kind}"].data
        expected = []
        for w, fb in zip(bounds.omega, bounds.bounds):
            for s in shifts:
                expected += [(float(w), (p + [s, 0.0])[:, 0].tolist()) for p in bound_curves(fb.phases_deg, fb.lo_db,
                                                                                               fb.hi_db)[kind]]
        assert sorted((w, tuple(x)) for w, x in zip(src["omega"], src["xs"])) == \
            sorted((w, tuple(x)) for w, x in expected)
        assert set(src["color"]) <= set(studio.colors.values())
    assert len(studio.sources["bound-lower"].data["xs"]) > 0


def test_toggles_show_one_spec_and_some_frequencies(studio, problem):
    studio.show_bounds(1, [0.1, 15.0], templates=False)
    d = studio.sources["bound-lower"].data
    assert set(d["omega"]) <= {0.1, 15.0} and d["omega"]
    fb = studio.bounds.per_spec[1][0]                        # the tracking bound at 0.1 rad/s
    first = bound_curves(fb.phases_deg, fb.lo_db, fb.hi_db)["lower"][0]
    assert any(np.allclose(np.array(x), first[:, 0]) for x in d["xs"])
    assert studio.sources["templates"].data["x"] == []
    studio.show_bounds(None, problem.omega, templates=True)
    assert len(studio.sources["templates"].data["x"]) == problem.templates.values.size


def test_loop_markers_and_nominal_plant_match_the_library(studio, problem):
    G = studio.state.controller.tf()
    ts = problem.templates
    loop = studio.sources["loop"].data
    L, ph = loop_response(ts, G, np.asarray(loop["omega"]))
    assert np.allclose(loop["x"], ph) and np.allclose(loop["y"], _db(L))
    assert len(loop["omega"]) == views.LOOP_POINTS + len(problem.omega)
    m = studio.sources["markers"].data
    Lw, phw = loop_response(ts, G, problem.omega)
    assert m["omega"] == list(problem.omega)
    assert np.allclose(m["x"], phw) and np.allclose(m["y"], _db(Lw))
    p0 = studio.sources["p0"].data
    v, ph0 = ts.nominal_response(np.asarray(p0["omega"]))
    assert np.allclose(p0["mag_db"], _db(v)) and np.allclose(p0["phase_deg"], ph0)
    # the browser's loop = P0 + G (dB, deg) from the element formulas: G's own response on the same grid
    g = studio.state.controller.value(1j * np.asarray(p0["omega"]))
    assert np.allclose(np.asarray(p0["mag_db"]) + _db(g), loop["y"])
    tmpl = studio.sources["templates"].data
    assert np.allclose(sorted(tmpl["x"]), sorted(np.asarray(ts.phase_deg).ravel()))


def test_typed_edit_is_validated(studio):
    data = {k: list(v) for k, v in studio.sources["elements"].data.items()}
    data["p1"][2] = -3.0                                   # a real pole at omega = -3 is refused
    st = studio.edit_table(data)
    assert st.version == 0 and "real pole: omega = -3" in studio.messages[-1]
    assert studio.sources["elements"].data["p1"][2] == 50.0     # the table shows the design again
    data["p1"][2] = 20.0
    st = studio.edit_table(data)
    assert st.version == 1 and studio.state.controller[2] == RealPole(20.0)
    studio.add_element("complex_pole")
    data = {k: list(v) for k, v in studio.sources["elements"].data.items()}
    data["p2"][3] = 1.3
    studio.edit_table(data)
    assert "zeta = 1.3 is outside (0, 1]" in studio.messages[-1]
    assert isinstance(studio.state.controller[3], ComplexPole) and studio.state.controller[3].zeta == 0.7


def test_table_edit_from_the_browser_goes_through_the_source(studio):
    src = studio.sources["elements"]
    src.patch({"p1": [(0, 4.0)]})                          # what a DataTable cell edit sends
    assert studio.state.controller.gain == 4.0 and studio.state.version == 1


def test_marker_release_moves_the_gain(studio, problem):
    m = {k: list(v) for k, v in studio.sources["markers"].data.items()}
    j = 2                                                   # omega = 1 rad/s
    m["drag"][j], m["ty"][j] = 1, m["y"][j] + 6.0
    target = m["ty"][j]
    before = studio.state.controller
    studio.sources["markers"].data = m                       # the PointDrawTool's release
    P0 = complex(problem.templates.nominal_response([1.0])[0][0])
    assert studio.state.version == 1
    assert studio.state.controller == gain_for(before, P0, target, omega=1.0)
    assert math.isclose(studio.sources["markers"].data["y"][j], target, abs_tol=1e-9)
    assert studio.sources["markers"].data["drag"] == [0] * len(problem.omega)


def test_marker_release_with_an_element_selected_retargets_it(studio, problem):
    studio.sources["elements"].selected.indices = [2]        # the real pole
    m = {k: list(v) for k, v in studio.sources["markers"].data.items()}
    j = 3                                                   # omega = 15 rad/s
    m["drag"][j], m["tx"][j], m["ty"][j] = 1, m["x"][j] - 10.0, m["y"][j] + 2.0
    before = studio.state.controller
    studio.sources["markers"].data = m
    P0 = complex(problem.templates.nominal_response([15.0])[0][0])
    L_target = 10 ** (m["ty"][j] / 20) * np.exp(1j * np.radians(m["tx"][j]))
    assert studio.state.controller == retarget(before, 2, 15.0, complex(L_target), P0_value=P0)
    assert studio.state.controller[2].omega < 50.0           # more phase lag at 15 rad/s: a lower pole
    mk = studio.sources["markers"].data
    assert math.isclose(mk["x"][j], m["tx"][j], abs_tol=1e-6) and math.isclose(mk["y"][j], m["ty"][j], abs_tol=1e-6)


def test_pole_zero_release(studio):
    pz = {k: list(v) for k, v in studio.sources["pz"].data.items()}
    j = pz["what"].index("pole")
    assert pz["x"][j] == pytest.approx(-50.0)
    pz["drag"][j], pz["x"][j], pz["y"][j] = 1, -12.5, 0.0
    studio.sources["pz"].data = pz
    assert studio.state.controller[2] == RealPole(12.5)
    assert studio.sources["pz"].data["x"][j] == pytest.approx(-12.5)
    # a root dragged into the right half-plane is refused (typed and dragged values are never RHP)
    pz = {k: list(v) for k, v in studio.sources["pz"].data.items()}
    pz["drag"][j], pz["x"][j] = 1, 3.0
    studio.sources["pz"].data = pz
    assert studio.state.controller[2] == RealPole(12.5) and "must be > 0" in studio.messages[-1]


def test_verification_round_trip_and_stale_results(problem):
    st = Studio(problem, controller=G_PASS, verify_on_start=True)
    try:
        assert st.wait_idle(120)
        v = qft.verify(problem.plant, problem.specs, G_PASS, design_omega=problem.omega,
                       extra_omega=problem.verify_omega)
        badge = st.w["badge"].object
        assert v.success and "PASS v0:" in badge and badge_text(v, 0).split(" dB")[0][:40] in badge
        assert f"{max(c.worst_margin_db for c in v.specs):+.6f} dB" in badge
        import re

        exact = float(re.search(r'data-worst-margin-db="([^"]+)"', badge).group(1))
        assert exact == pytest.approx(max(c.worst_margin_db for c in v.specs), abs=1e-9)
        assert 'data-version="0"' in badge and 'data-status="PASS"' in badge
        assert "<table" in st.w["table"].object
        assert st.last_verification.success
        # a new state: the old result is never shown for it
        st.commit(controller=st.state.controller.with_gain(st.state.controller.gain * 30))
        assert "v1" in st.w["version"].object and "PASS" not in st.w["badge"].object.split("v1")[0]
        assert st.wait_idle(120)
        assert "FAIL v1:" in st.w["badge"].object
        old = type("R", (), {"kind": "verify", "tag": 0, "status": "done", "value": (v, []), "message": ""})()
        st._verified(old)                                    # a late result of v0 while v1 is shown
        assert "FAIL v1:" in st.w["badge"].object and "stale" in st.messages[-1]
        # undo shows v0's cached result at once
        st.undo()
        assert "PASS v0:" in st.w["badge"].object
        st.redo()
        assert "FAIL v1:" in st.w["badge"].object
        state = json.loads(st.state_json() and json.dumps(st.state_json()))
        G = control.tf(state["controller"]["num"], state["controller"]["den"])
        assert np.allclose(G(1j), st.state.controller.tf()(1j))
    finally:
        st.close()


def test_undo_redo_buttons_state(studio):
    assert studio.w["undo"].disabled and studio.w["redo"].disabled
    studio.commit(controller=studio.state.controller.with_gain(3.0))
    studio.commit(controller=studio.state.controller.with_gain(4.0))
    assert not studio.w["undo"].disabled
    assert studio.undo().version == 1 and studio.undo().version == 0 and studio.undo() is None
    assert studio.redo().version == 1 and not studio.w["redo"].disabled
    studio.commit(controller=studio.state.controller.with_gain(7.0))   # drops the redo branch
    assert studio.state.version == 3 and studio.w["redo"].disabled


def test_save_and_load(studio, tmp_path):
    studio.commit(controller=shape_from_tf(G_PASS),
                  prefilter=Shape((Gain(1.0), RealPole(3.0), RealPole(8.0))))
    for name in ("d.toml", "d.json", "d.py"):
        assert studio.save(str(tmp_path / name)) == tmp_path / name
    assert "control.tf(" in (tmp_path / "d.py").read_text()
    doc = json.loads((tmp_path / "d.json").read_text())       # this prefilter misses the tolerances
    assert doc["status"] == "verification_failed" and doc["controller"] is None
    assert doc["best_infeasible_candidate"]["num"] and doc["prefilter"] is not None
    studio.commit(controller=studio.state.controller.with_gain(1.0))
    v_before = studio.state.version
    studio.load(str(tmp_path / "d.toml"))
    assert studio.state.version == v_before + 1
    assert np.allclose(studio.state.controller.tf()(2j), G_PASS(2j))
    assert studio.state.prefilter is not None and np.isclose(studio.state.prefilter.tf()(1j),
                                                               1.0 / ((1j / 3 + 1) * (1j / 8 + 1)))
    studio.commit(controller=studio.state.controller.with_gain(1.0), prefilter=None)
    studio.load(str(tmp_path / "d.json"))
    assert np.allclose(studio.state.controller.tf()(2j), G_PASS(2j)) and studio.state.prefilter is not None
    opened = []
    studio.on_open = lambda *a: opened.append(a)          # a served session: another problem opens a page
    studio.load(str(tmp_path / "d.toml"))                # the same problem: a new state of this history
    assert not opened and studio.state.version == v_before + 3
    (tmp_path / "other.toml").write_text(qft.examples.path("qft_toolbox_ex1").read_text())
    studio.load(str(tmp_path / "other.toml"))
    assert len(opened) == 1 and opened[0][0].name != studio.problem.name
    studio.on_open = None
    studio.load(str(tmp_path / "nope.toml"))
    assert studio.messages[-1].startswith("load:")
    assert studio.save(str(tmp_path / "d.txt")) is None and "save:" in studio.messages[-1]


def test_views_of_the_family(studio, problem):
    ft = studio.sources["ft"].data
    lo, up = problem.tracking[0].tolerances(np.asarray(ft["omega"]))
    assert np.allclose(ft["tl"], _db(lo)) and np.allclose(ft["tu"], _db(up))
    w = np.asarray(ft["omega"])
    P = problem.templates.response(w)
    L = studio.state.controller.value(1j * w)[:, None] * P
    T = _db(L / (1 + L))
    assert np.allclose(ft["max"], T.max(axis=1)) and np.allclose(studio.sources["S"].data["min"],
                                                                 _db(1 / (1 + L)).min(axis=1))


def test_session_and_server_helpers(problem):
    from qftopt.studio.server import Session, origins_for, resolve_problem

    assert origins_for("127.0.0.1", 5077) == ["127.0.0.1:5077", "localhost:5077"]
    assert origins_for("10.0.0.2", 80) == ["10.0.0.2:80"]
    p, G, F = resolve_problem("examples/benchmark_ex2.toml")       # a checkout's path: the bundled file
    assert p.name == problem.name and G is None and F is None
    with pytest.raises(qft.InputError, match="no problem file"):
        resolve_problem("no_such_problem.toml")
    s = Session(problem, verify_on_start=False)
    assert s.studio is not None and s.container.objects
    s.studio.commit(controller=s.studio.state.controller.with_gain(2.0))
    old = s.studio
    s.open(qft.examples.load("qft_toolbox_ex1"), None, None)          # another problem, same session
    assert s.studio is not old and s.studio.state.version == 2 and old._closed
    s.close()
    with pytest.raises(qft.InputError):
        s.runner.submit("verify", abs, -1)                       # the tab closed: its runner is shut down
    chooser = Session(None)
    assert chooser.studio is None
    chooser.close()


@pytest.mark.slow
def test_optimize_from_here_and_prefilter(problem):
    st = Studio(problem, controller=Shape((Gain(10.0), RealZero(2.0), RealPole(100.0), RealPole(300.0))),
                verify_on_start=False)
    try:
        st.optimize()
        assert st.wait_idle(300)
        assert st.state.version == 1 and st.last_result["optimize"].success
        assert st.wait_idle(120) and "PASS v1:" in st.w["badge"].object
        st.design_prefilter()
        assert st.wait_idle(300) and st.state.prefilter is not None and st.state.version == 2
    finally:
        st.close()


def test_prefilter_table_and_job_errors(studio):
    studio.add_element("real_pole", prefilter=True)
    f = {k: list(v) for k, v in studio.sources["prefilter"].data.items()}
    assert f["kind"] == ["gain", "real_pole"]
    f["p1"][1] = 4.0
    studio.edit_prefilter_table(f)
    assert studio.state.prefilter[1] == RealPole(4.0)
    f["p1"][1] = 0.0
    studio.edit_prefilter_table(f)
    assert "refused (prefilter)" in studio.messages[-1] and studio.state.prefilter[1] == RealPole(4.0)
    # an improper controller: the verification job fails, its message is shown, nothing crashes
    studio.commit(controller=Shape((Gain(1.0), RealZero(1.0))))
    assert studio.wait_idle(120)
    assert "verification of v" in studio.w["badge"].object and "improper" in " ".join(studio.messages[-3:])
    assert studio.optimize() is None and "optimize:" in studio.messages[-1]


def test_serve_announces_the_url():
    from qftopt.studio.server import serve

    lines = []
    server = serve("benchmark_ex2", port=0, open_browser=False, block=False, announce=lines.append)
    try:
        assert lines == [f"qftopt studio: http://127.0.0.1:{server.port}/"]
        assert server.address == "127.0.0.1"
    finally:
        server.stop()


@pytest.mark.parametrize("name", [n for n in qft.examples.names() if not hasattr(qft.examples.load(n), "loops")])   # SISO
def test_every_bundled_example_opens(name):
    p = qft.examples.load(name)
    st = Studio(p, verify_on_start=False)
    try:
        st.view()
        loop = st.sources["loop"].data
        L, ph = loop_response(p.templates, 1.0, np.asarray(loop["omega"]))
        assert np.allclose(loop["x"], ph) and np.allclose(loop["y"], np.clip(_db(L), -1e3, 1e3))
        assert st.sources["bound-lower"].data["xs"] or st.sources["bound-upper"].data["xs"]
    finally:
        st.close()


def test_cancel_the_optimizer(problem):
    import time

    st = Studio(problem, verify_on_start=False)
    try:
        assert st.optimize("2/3") is not None
        time.sleep(0.5)
        st.cancel()
        assert st.wait_idle(60)
        assert st.messages[-1].startswith("optimizer cancelled") and "cancelled" in st.w["progress"].object
        assert st.runner.live_processes() == 0 and st.state.version == 0
    finally:
        st.close()


def _node(script: str) -> str:
    import shutil
    import subprocess

    node = shutil.which("node") or shutil.which("nodejs")
    if node is None:
        pytest.skip("node is not installed (the JavaScript formulas are checked in the browser tests too)")
    out = subprocess.run([node, "-e", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_the_browsers_formulas_are_the_elements(studio, problem):
    """The JavaScript of the live redraw (nichols_js) against elements.Shape.value and loop_response."""
    from qftopt.studio import nichols_js
    from qftopt.studio.app import shape_columns
    from qftopt.studio.elements import ComplexZero, Integrator, LeadLag, Notch

    shape = Shape((Gain(-3.0), Integrator(1), RealZero(0.7), RealPole(40.0), ComplexPole(8.0, 0.3),
                   ComplexZero(2.0, 0.6), LeadLag(1.5, 9.0), Notch(5.0, 0.05, 0.5),
                   RealPole(-2.0, rhp=True)))
    w = np.logspace(-2, 3, 2001)
    el = shape_columns(shape)
    js = nichols_js.ELEMENT_JS + f"""
const el = {{data: {json.dumps({k: el[k] for k in ("kind", "p1", "p2", "p3")}, allow_nan=True).replace("NaN", "null")}}};
const w = {json.dumps(w.tolist())};
console.log(JSON.stringify(w.map((x) => qs_controller(el, x, -1, null))));
"""
    got = np.array(json.loads(_node(js)))
    G = shape.value(1j * w)
    assert np.allclose(got[:, 0], _db(G), atol=1e-9)
    dphi = (got[:, 1] - np.degrees(np.angle(G)) + 180.0) % 360.0 - 180.0
    assert np.allclose(dphi, 0.0, atol=1e-7)
    assert np.all(np.abs(np.diff(got[:, 1])) < 45.0)            # continuous along the grid

    # a gain drag as the browser does it: the loop, the markers and the gain follow (Python's gain_for)
    src = {k: studio.sources[k].data for k in ("p0", "elements", "loop", "markers", "pz")}
    j, up = 2, 7.5
    js = nichols_js.ELEMENT_JS + f"""
globalThis.window = {{}};
const mk = (d) => ({{data: d, selected: {{indices: []}}, change: {{emit: () => null}}}});
const p0 = mk({json.dumps(src["p0"])}), el = mk({json.dumps(dict(src["elements"]), allow_nan=True).replace("NaN", "null")});
const loop = mk({json.dumps(src["loop"])}), markers = mk({json.dumps(src["markers"])}), pz = mk({json.dumps(src["pz"])});
const params = {json.dumps({k: list(v) for k, v in nichols_js.PARAMS.items()})}, hover = null;
markers.selected.indices = [{j}];
markers.data.y[{j}] += {up};
(function () {{ {nichols_js._MARKER_DRAG} }})();
console.log(JSON.stringify({{k: el.data.p1[0], x: loop.data.x, y: loop.data.y, drag: markers.data.drag, ty: markers.data.ty}}));
"""
    out = json.loads(_node(js))
    w_j = float(problem.omega[j])
    P0 = complex(problem.templates.nominal_response([w_j])[0][0])
    target = src["markers"]["y"][j] + up
    expect = gain_for(studio.state.controller, P0, target, omega=w_j)
    assert out["k"] == pytest.approx(expect.gain, rel=1e-9)
    assert out["drag"][j] == 1 and out["ty"][j] == pytest.approx(target)
    L, ph = loop_response(problem.templates, expect.tf(), np.asarray(src["loop"]["omega"]))
    assert np.allclose(out["x"], ph, atol=1e-7) and np.allclose(out["y"], _db(L), atol=1e-7)


def test_the_browsers_pole_drag(studio, problem):
    from qftopt.studio import nichols_js

    src = {k: studio.sources[k].data for k in ("p0", "elements", "loop", "markers", "pz")}
    j = src["pz"]["what"].index("pole")
    js = nichols_js.ELEMENT_JS + f"""
globalThis.window = {{}};
const mk = (d) => ({{data: d, selected: {{indices: []}}, change: {{emit: () => null}}}});
const p0 = mk({json.dumps(src["p0"])}), el = mk({json.dumps(dict(src["elements"]), allow_nan=True).replace("NaN", "null")});
const loop = mk({json.dumps(src["loop"])}), markers = mk({json.dumps(src["markers"])}), pz = mk({json.dumps(src["pz"])});
pz.selected.indices = [{j}];
pz.data.x[{j}] = -12.5; pz.data.y[{j}] = 0.3;
(function () {{ {nichols_js._PZ_DRAG} }})();
console.log(JSON.stringify({{p1: el.data.p1, x: loop.data.x, y: loop.data.y, pz: [pz.data.x[{j}], pz.data.y[{j}]],
                             drag: pz.data.drag, my: markers.data.y}}));
"""
    out = json.loads(_node(js))
    assert out["p1"][2] == pytest.approx(12.5) and out["pz"] == [-12.5, 0] and out["drag"][j] == 1
    expect = studio.state.controller.replace(2, RealPole(12.5))
    L, ph = loop_response(problem.templates, expect.tf(), np.asarray(src["loop"]["omega"]))
    assert np.allclose(out["x"], ph, atol=1e-7) and np.allclose(out["y"], _db(L), atol=1e-7)
    Lm, _ = loop_response(problem.templates, expect.tf(), problem.omega)
    assert np.allclose(out["my"], _db(Lm), atol=1e-7)
    # the release then gives the same controller on the server
    pz = {k: list(v) for k, v in src["pz"].items()}
    pz["x"][j], pz["y"][j], pz["drag"][j] = -12.5, 0.0, 1
    studio.sources["pz"].data = pz
    assert studio.state.controller == expect


def test_prefilter_pole_drag(studio, problem):
    """F's roots on its own map: the browser shifts the |F T| band by |F| (node), the release sets F."""
    from qftopt.studio import nichols_js

    studio.commit(prefilter=Shape((Gain(1.0), RealPole(3.0), RealPole(8.0))))
    src = {k: studio.sources[k].data for k in ("prefilter", "fpz", "T", "ft")}
    j = 0                                                    # the pole at -3
    assert src["fpz"]["x"][j] == pytest.approx(-3.0)
    js = nichols_js.ELEMENT_JS + f"""
globalThis.window = {{}};
const mk = (d) => ({{data: d, selected: {{indices: []}}, change: {{emit: () => null}}}});
const el = mk({json.dumps(dict(src["prefilter"]), allow_nan=True).replace("NaN", "null")});
const pz = mk({json.dumps(src["fpz"])}), T = mk({json.dumps(src["T"])}), ft = mk({json.dumps(src["ft"])});
pz.selected.indices = [{j}];
pz.data.x[{j}] = -1.5;
(function () {{ {nichols_js._FPZ_DRAG} }})();
console.log(JSON.stringify({{p1: el.data.p1, max: ft.data.max, min: ft.data.min}}));
"""
    out = json.loads(_node(js))
    assert out["p1"][1] == pytest.approx(1.5)
    F = Shape((Gain(1.0), RealPole(1.5), RealPole(8.0)))
    d = views.closed_loop_data(problem.templates, studio.state.controller.value, F.value, np.asarray(src["T"]["omega"]))
    assert np.allclose(out["max"], d["FT"]["max"], atol=1e-7) and np.allclose(out["min"], d["FT"]["min"], atol=1e-7)
    fpz = {k: list(v) for k, v in src["fpz"].items()}
    fpz["x"][j], fpz["drag"][j] = -1.5, 1
    studio.sources["fpz"].data = fpz
    assert studio.state.prefilter == F
    assert np.allclose(studio.sources["ft"].data["max"], d["FT"]["max"])


def test_serve_on_another_address_warns():
    from qftopt.studio.server import serve

    with pytest.warns(UserWarning, match="anyone who can reach this address"):
        server = serve("benchmark_ex2", port=0, host="0.0.0.0", open_browser=False, block=False)
    server.stop()


def test_inline_in_jupyter_renders_the_page():
    """``qft.studio(problem)`` in a notebook: Panel's notebook bundle of the page (the HTML of the Bokeh
    document with the studio's hooks and sources, and the exec MIME type that JupyterLab's Panel
    extension runs).  A live kernel's comm is not exercised here."""
    pytest.importorskip("IPython")
    import panel as pn

    pn.extension()
    page = qft.studio("benchmark_ex2", verify_on_start=False)
    data, meta = page._repr_mimebundle_()
    html = data["text/html"]
    assert "application/vnd.holoviews_exec.v0+json" in data and meta["application/vnd.holoviews_exec.v0+json"]["id"]
    for hook in ("qs-nichols", "qs-elements", "qs-pzmap", "qs-badge", "qs-state", "qs-src-loop"):
        assert hook in html, f"the notebook bundle has no {hook!r}"
    # the loop's points are in the bundle: the first phase of the nominal loop of G = 1, to 12 digits
    p = qft.examples.load("benchmark_ex2")
    w0 = float(views.loop_grid(np.asarray(p.omega, float))[0])
    _, ph = loop_response(p.templates, 1.0, np.array([w0]))
    assert f"{float(ph[0]):.12g}"[:12] in html


def test_studio_without_panel_is_a_clear_error(monkeypatch, capsys):
    """``qftopt studio`` without the ``studio`` extra: exit 2 with the install command, no traceback."""
    import builtins

    from qftopt import cli

    real_import = builtins.__import__

    def no_panel(name, *args, **kwargs):
        if name == "panel" or name.startswith("panel."):
            raise ImportError(f"No module named {name!r}", name=name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_panel)
    code = cli.main(["studio", "benchmark_ex2", "--no-browser"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "needs Panel and Bokeh (panel is missing)" in err and "pip install 'qftopt[studio]'" in err
    assert "Traceback" not in err


def test_the_first_tab_gets_the_prebuilt_page():
    """``serve`` builds the first tab's page before it announces the URL; the tab adopts it (same
    studio, same page, its runner) and verifies it; a tab after it builds its own."""
    from qftopt.studio.server import Session

    pre = Session.prebuild("benchmark_ex2")
    assert pre is not None and pre.state.version == 0 and not pre._results      # not verified yet
    first = Session("benchmark_ex2", prebuilt=pre)
    second = Session("benchmark_ex2", verify_on_start=False)
    try:
        assert first.studio is pre and first.container.objects == [pre.view()] and first.runner is pre.runner
        assert pre.wait_idle(120) and 0 in pre._results and "v0:" in pre.w["badge"].object
        assert second.studio is not pre and second.runner is not pre.runner
        assert Session.prebuild(None) is None                                  # the chooser: nothing to build
    finally:
        first.close()
        second.close()


def test_prefilter_bode_marker_drag(studio, problem):
    """A marker of the prefilter's Bode view dragged up by 4 dB: in the browser (node) F's gain, the
    |F T| band and every marker move by 4 dB; the release gives that F on the server, and max |F T|
    at the dragged frequency is then where the pointer was (computed here from the templates)."""
    from qftopt.studio import nichols_js

    studio.commit(prefilter=Shape((Gain(1.0), RealPole(3.0), RealPole(8.0))))
    src = {k: studio.sources[k].data for k in ("prefilter", "fmarkers", "ft")}
    j, up = 2, 4.0
    y0 = list(src["fmarkers"]["y"])
    js = nichols_js.ELEMENT_JS + f"""
globalThis.window = {{}};
const mk = (d) => ({{data: d, selected: {{indices: []}}, change: {{emit: () => null}}}});
const el = mk({json.dumps(dict(src["prefilter"]), allow_nan=True).replace("NaN", "null")});
const markers = mk({json.dumps(src["fmarkers"])}), ft = mk({json.dumps(src["ft"], allow_nan=True).replace("NaN", "null")});
markers.selected.indices = [{j}];
markers.data.y[{j}] += {up / 2}; markers.data.x[{j}] *= 1.1;      // two moves of the tool
(function () {{ {nichols_js._FMARKER_DRAG} }})();
markers.data.y[{j}] += {up / 2};
(function () {{ {nichols_js._FMARKER_DRAG} }})();
console.log(JSON.stringify({{k: el.data.p1[0], y: markers.data.y, x: markers.data.x, drag: markers.data.drag,
                             ty: markers.data.ty, max: ft.data.max}}));
"""
    out = json.loads(_node(js))
    assert out["k"] == pytest.approx(10 ** (up / 20), rel=1e-12)
    assert np.allclose(out["y"], np.asarray(y0) + up, atol=1e-9) and out["x"] == src["fmarkers"]["omega"]
    assert out["drag"] == [int(q == j) for q in range(len(y0))] and out["ty"][j] == pytest.approx(y0[j] + up)
    assert np.allclose(out["max"], np.asarray(src["ft"]["max"]) + up, atol=1e-9)
    fm = {k: list(v) for k, v in src["fmarkers"].items()}
    fm["y"], fm["ty"], fm["drag"] = out["y"], out["ty"], out["drag"]
    studio.sources["fmarkers"].data = fm                       # the release
    F = studio.state.prefilter
    assert F.gain == pytest.approx(10 ** (up / 20), rel=1e-9) and F[1] == RealPole(3.0) and F[2] == RealPole(8.0)
    w = np.asarray(problem.omega, float)
    s = 1j * w
    T = (studio.state.controller.value(s)[:, None] * problem.templates.response(w))
    FT = np.abs(F.value(s)[:, None] * T / (1 + T))
    assert 20 * np.log10(FT[j].max()) == pytest.approx(y0[j] + up, abs=1e-9)
    assert studio.sources["fmarkers"].data["y"][j] == pytest.approx(y0[j] + up, abs=1e-9)


def test_the_pole_zero_map_shows_every_root(problem):
    """A pole pair at 800 rad/s (beyond the map's default 1.5 x 100 rad/s): the map widens to show it;
    a view that shows every root is kept (the user's zoom)."""
    from qftopt.studio.elements import ComplexPole

    G = Shape((Gain(10.0), RealZero(3.0), ComplexPole(800.0, 0.7))).tf()
    st = Studio(problem, controller=G, verify_on_start=False)
    try:
        st.view()
        xr, yr = st.pz_ranges["pz"]
        d = st.sources["pz"].data
        assert all(xr.start <= x <= xr.end and yr.start <= y <= yr.end for x, y in zip(d["x"], d["y"]))
        assert xr.start == pytest.approx(-1.3 * 800.0)
        xr.start, xr.end = -900.0, 50.0                     # a zoom that still shows every root
        st.commit(controller=st.state.controller.with_gain(20.0))
        assert (xr.start, xr.end) == (-900.0, 50.0)
    finally:
        st.close()


def test_a_plant_typed_in_the_page(problem):
    """The plant editor: a new expression opens the problem with that plant (the controller kept),
    through the problem files' reader; code, bad TOML and unknown parameters are refused with a
    message naming what is wrong, and nothing is opened."""
    st = Studio(problem, verify_on_start=False)
    opened = []
    st.on_open = lambda p, G, F: opened.append((p, G, F))
    try:
        text = st.plant_text()
        assert 'expression = "k*a/(s*(s+a))"' in text
        new = st.apply_plant(text.replace("k*a/(s*(s+a))", "k*a/(s*(s+a)*(s/50+1))"))
        assert new is not None and len(opened) == 1 and opened[0][0] is new
        w = np.array([1.0, 10.0])
        P = np.asarray(new.templates.nominal_response(w)[0])
        s = 1j * w
        assert np.allclose(P, 1 * 1 / (s * (s + 1) * (s / 50 + 1)), rtol=1e-12)    # nominal k = a = 1
        assert np.allclose(opened[0][1](1j), st.state.controller.tf()(1j))
        for bad, why in (('expression = "__import__(\'os\').system(\'true\')"\nparameters = {}', "__import__"),
                         ("expression = \"k/(s+1)\"\nparameters = { k = [1.0, ", "not TOML"),
                         ('expression = "k/(s+b)"\nparameters = { k = [1.0, 2.0] }', "b")):
            assert st.apply_plant(bad) is None, bad
            assert st.messages[-1].startswith("plant: ") and why in st.messages[-1], st.messages[-1]
        assert len(opened) == 1
    finally:
        st.close()


def test_two_tabs_optimize_at_the_same_time_and_a_closed_tab_stops_its_worker():
    """Two sessions (two tabs) run "Optimize from here" at once, each in its own worker process: both
    end with the same verified design as a new state of their own history; a third session closed
    while its optimizer runs has no worker process left and no new state."""
    import time

    from qftopt.studio.server import Session

    a, b, c = (Session("benchmark_ex2", verify_on_start=False) for _ in range(3))
    try:
        assert a.studio.optimize("1/2") is not None and b.studio.optimize("1/2") is not None
        assert c.studio.optimize("2/3") is not None
        time.sleep(0.5)
        assert c.runner.live_processes() == 1
        c.close()
        assert a.studio.wait_idle(300) and b.studio.wait_idle(300)
        for s in (a, b):
            assert s.studio.state.version == 1 and s.studio.state.label.startswith("optimized"), s.studio.messages
        Ga, Gb = a.studio.state.controller.tf(), b.studio.state.controller.tf()
        assert np.allclose(Ga.num[0][0], Gb.num[0][0], rtol=1e-9) and np.allclose(Ga.den[0][0], Gb.den[0][0], rtol=1e-9)
        p = qft.examples.load("benchmark_ex2")
        v = qft.verify(p.plant, p.specs, Ga, design_omega=p.omega, extra_omega=p.verify_omega)
        assert v.success
        stop = time.monotonic() + 30
        while c.runner.live_processes() and time.monotonic() < stop:
            time.sleep(0.1)
        assert c.runner.live_processes() == 0 and c.studio.state.version == 0
    finally:
        for s in (a, b, c):
            s.close()


@pytest.mark.slow          # two order sweeps of Example 2 (the page's and the reference): 89 s on the loaded machine
def test_the_order_sweep_in_the_page_and_loading_a_point(problem):
    """"Order sweep" on 1/2 (0/1 costs a minute): the Pareto chart's source holds the verified point
    (that of qft.order_sweep on the same problem, computed here), the chooser lists it, and "Load
    point" puts that controller into the editor as a new state, which verifies."""
    st = Studio(problem, verify_on_start=False)
    try:
        assert st.sweep("1/2") is not None
        assert st.wait_idle(600)
        ref = qft.order_sweep(problem.templates, problem.specs, "1/2")
        ok = [p for p in ref.points if p.success]
        src = st.sources["sweep"].data
        assert src["label"] == [p.label for p in ok] and ok, (src, [p.status for p in ref.points])
        assert np.allclose(src["hf_gain_db"], [p.hf_gain_db for p in ok], rtol=1e-9)
        assert "sweep done" in st.w["progress"].object
        index = src["index"][0]
        assert list(st.w["sweep_select"].options.values()) == src["index"]
        state = st.load_sweep_point(index)
        G = control.tf(ok[0].controller["num"], ok[0].controller["den"])
        assert state.version == 1 and np.allclose(state.controller.tf()(1j * np.array([0.1, 1.0, 10.0])),
                                                  G(1j * np.array([0.1, 1.0, 10.0])), rtol=1e-9)
        assert st.wait_idle(120) and st.last_verification.success
    finally:
        st.close()
