"""The studio on a sampled problem (issue 19), server side (no browser): the loop L0 = G P0 at
z = exp(j omega T) up to pi/T, the elements of G in the w' plane (the DC-normalized factors of
ControllerStructure(dt=T), mapped to z by qftopt.wplane.tf_from_w), the browser's redraw at the w'
frequency nu = warp(omega) (node), released drags, verification through qft.verify in z, the optimizer
and the order sweep with discrete structures, the prefilter designed in z, save and load in z.

The references are computed independently: the plant in closed form k (1 - a)/(z - a), the elements
evaluated at w = (2/T)(z - 1)/(z + 1) directly, closed-loop polynomials multiplied out by numpy, step
responses by scipy.signal.lfilter."""
from __future__ import annotations

import json
import math
import shutil
import subprocess

import control
import numpy as np
import pytest

pytest.importorskip("panel")
pytest.importorskip("bokeh")

import qftopt as qft  # noqa: E402
from qftopt.cli import main  # noqa: E402
from qftopt.studio import views  # noqa: E402
from qftopt.studio.app import Studio  # noqa: E402
from qftopt.studio.elements import ComplexPole, Gain, Integrator, RealPole, RealZero, Shape, gain_for  # noqa: E402
from qftopt.templates import loop_response  # noqa: E402

T = 0.1
NYQ = math.pi / T
ZFILE = """
[plant]
expression = "k*(1-a)/(z-a)"
variable = "z"
parameters = { k = [1, 3], a = [0.5, 0.8] }
nominal = { k = 1, a = 0.5 }
sampling = { method = "grid", points = 4 }

[design]
name = "a plant in z"
frequencies = [0.5, 2, 10]
sample_time = 0.1

[[specs]]
kind = "robust_stability"
bound = 1.3

[[specs]]
kind = "sensitivity"
bound = 0.6
frequencies = [0.5]
"""
TRACKING = """
[[specs]]
kind = "tracking"
lower = { num = [0.25], den = [1, 1, 0.25] }
upper = { num = [4], den = [1, 4] }
frequencies = [0.5, 2]
"""
# 0.09 z/(z - 1): in w' 0.9 (1 + w/20)/w (a gain, an integrator at z = 1, the zero at z = 0 at w' = -2/T);
# it passes both specs (tests/test_problem_zplant.py checks it by numpy: margins -0.40 and -0.77 dB)
G_PASS = control.tf([0.09, 0.0], [1.0, -1.0], T)
SHAPE = Shape((Gain(0.5), Integrator(1), RealZero(20.0), RealPole(60.0), ComplexPole(25.0, 0.6)))


@pytest.fixture(scope="module")
def problem():
    return qft.load_problem(ZFILE)


@pytest.fixture
def studio(problem):
    st = Studio(problem, controller=SHAPE, verify_on_start=False)
    st.view()
    yield st
    st.close()


def _wp(w):
    """w' = (2/T)(z - 1)/(z + 1) at z = exp(j w T), directly."""
    z = np.exp(1j * np.asarray(w, float) * T)
    return (2 / T) * (z - 1) / (z + 1)


def _P(w, k=1.0, a=0.5):
    z = np.exp(1j * np.asarray(w, float) * T)
    return k * (1 - a) / (z - a)


def _db(x):
    return 20 * np.log10(np.abs(x))


def _dphase(a, b):
    return (np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0


def _state_tf(st, which="controller"):
    d = st.state_json()[which]
    return np.asarray(d["num"]), np.asarray(d["den"])


def _eval(num, den, w):
    z = np.exp(1j * np.asarray(w, float) * T)
    return np.polyval(num, z) / np.polyval(den, z)


# --------------------------------------------------------------------------- the loop in z
def test_the_loop_is_the_sampled_loop_up_to_nyquist(studio, problem):
    g = np.asarray(studio.sources["loop"].data["omega"])
    assert g.max() == pytest.approx(views.NYQUIST_FRACTION * NYQ) and g.max() < NYQ
    assert set(problem.omega.tolist()) <= set(g.tolist()) and g.size == views.LOOP_POINTS + 3
    p0 = studio.sources["p0"].data
    np.testing.assert_allclose(p0["nu"], (2 / T) * np.tan(g * T / 2), rtol=1e-12)
    np.testing.assert_allclose(p0["mag_db"], _db(_P(g)), atol=1e-9)
    assert np.allclose(_dphase(p0["phase_deg"], np.degrees(np.angle(_P(g)))), 0, atol=1e-7)
    L = SHAPE.value(_wp(g)) * _P(g)                        # the elements at w', the plant in z
    loop = studio.sources["loop"].data
    np.testing.assert_allclose(loop["y"], _db(L), atol=1e-8)
    assert np.allclose(_dphase(loop["x"], np.degrees(np.angle(L))), 0, atol=1e-6)
    assert np.all(np.abs(np.diff(loop["x"])) < 30)          # continuous along the grid
    # the discrete controller of the state (qs-state, coefficients in z) is the same function
    num, den = _state_tf(studio)
    Gw = SHAPE.value(_wp(g))          # relative 1e-9, absolute 1e-12 of the peak (its tail near z = -1: 1e-10)
    np.testing.assert_allclose(_eval(num, den, g), Gw, rtol=1e-9, atol=1e-12 * np.abs(Gw).max())
    Gd = studio.tf(studio.state.controller)
    assert Gd.dt == T and np.allclose(np.asarray(Gd.den[0][0]) / Gd.den[0][0][0], den, rtol=1e-12)
    m = studio.sources["markers"].data
    idx = [int(np.argmin(np.abs(g - w))) for w in problem.omega]
    assert m["y"] == [loop["y"][i] for i in idx]


def test_a_discrete_controller_becomes_w_prime_elements(problem):
    st = Studio(problem, controller=G_PASS, verify_on_start=False)
    try:
        els = st.state.controller.elements
        assert [type(e) for e in els] == [Gain, Integrator, RealZero]
        assert els[0].k == pytest.approx(0.9, rel=1e-12) and els[2].omega == pytest.approx(2 / T, rel=1e-12)
        num, den = _state_tf(st)
        np.testing.assert_allclose(num, [0.09, 0.0], atol=1e-14)
        np.testing.assert_allclose(den, [1.0, -1.0], atol=1e-14)
    finally:
        st.close()
    with pytest.raises(qft.InputError, match="continuous but the problem is discrete"):
        Studio(problem, controller=control.tf([1.0], [1.0, 1.0]), verify_on_start=False)
    with pytest.raises(qft.InputError, match="dt = 0.05"):
        Studio(problem, controller=control.tf([1.0], [1.0, -0.5], 0.05), verify_on_start=False)


def test_a_sampled_continuous_plant_against_c2d():
    """A continuous plant with [design] sample_time: the studio's loop against control.c2d."""
    text = qft.examples.path("benchmark_ex2").read_text().replace("phase_step_deg = 1.0",
                                                                  "phase_step_deg = 1.0\nsample_time = 0.001")
    p = qft.load_problem(text)
    st = Studio(p, controller=Shape((Gain(30.0), RealZero(5.0), RealPole(300.0))), verify_on_start=False)
    try:
        g = np.asarray(st.sources["loop"].data["omega"])
        assert g.max() <= views.NYQUIST_FRACTION * math.pi / 0.001 * (1 + 1e-12)
        P0 = control.c2d(control.tf([1.0], [1.0, 1.0, 0.0]), 0.001, "zoh")     # k = a = 1
        z = np.exp(1j * g * 0.001)
        w = (2 / 0.001) * (z - 1) / (z + 1)
        L = st.state.controller.value(w) * P0(z)
        np.testing.assert_allclose(st.sources["loop"].data["y"], _db(L), atol=1e-6)
        assert st.tf(st.state.controller).dt == 0.001
    finally:
        st.close()


# --------------------------------------------------------------------------- the browser (node)
def _node(script: str) -> str:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed")
    out = subprocess.run([node, "-e", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def _js_sources(st, names):
    return {k: json.dumps(dict(st.sources[k].data), allow_nan=True).replace("NaN", "null") for k in names}


def test_the_browser_redraws_at_the_w_prime_frequency(studio, problem):
    from qftopt.studio import nichols_js

    src = _js_sources(studio, ("p0", "elements", "loop", "markers", "pz"))
    j, up = 1, 6.0
    before = list(studio.sources["markers"].data["y"])
    js = nichols_js.ELEMENT_JS + f"""
globalThis.window = {{}};
const mk = (d) => ({{data: d, selected: {{indices: []}}, change: {{emit: () => null}}}});
const p0 = mk({src["p0"]}), el = mk({src["elements"]}), loop = mk({src["loop"]});
const markers = mk({src["markers"]}), pz = mk({src["pz"]});
qs_redraw(p0, el, loop, markers, false);
const x0 = loop.data.x.slice(), y0 = loop.data.y.slice();
const params = {json.dumps({k: list(v) for k, v in nichols_js.PARAMS.items()})}, hover = null;
markers.selected.indices = [{j}];
markers.data.y[{j}] += {up};
(function () {{ {nichols_js._MARKER_DRAG} }})();
console.log(JSON.stringify({{x0: x0, y0: y0, k: el.data.p1[0], x: loop.data.x, y: loop.data.y, ty: markers.data.ty}}));
"""
    out = json.loads(_node(js))
    g = np.asarray(studio.sources["loop"].data["omega"])
    L = SHAPE.value(_wp(g)) * _P(g)
    np.testing.assert_allclose(out["y0"], _db(L), atol=1e-7)
    assert np.allclose(_dphase(out["x0"], studio.sources["loop"].data["x"]), 0, atol=1e-7)
    # the gain drag: the browser's gain is gain_for at the w' frequency of the marker
    w_j = float(problem.omega[j])
    nu_j = (2 / T) * math.tan(w_j * T / 2)
    expect = gain_for(SHAPE, complex(_P(w_j)), before[j] + up, omega=nu_j)
    assert out["k"] == pytest.approx(expect.gain, rel=1e-9) and out["ty"][j] == pytest.approx(before[j] + up)
    L2 = expect.value(_wp(g)) * _P(g)
    np.testing.assert_allclose(out["y"], _db(L2), atol=1e-7)
    assert _db(L2[np.argmin(np.abs(g - w_j))]) == pytest.approx(before[j] + up, abs=1e-9)


def test_the_browsers_prefilter_band_uses_nu(studio):
    from qftopt.studio import nichols_js

    studio.commit(prefilter=Shape((Gain(1.0), RealPole(3.0))))
    src = _js_sources(studio, ("prefilter", "fpz", "T", "ft"))
    js = nichols_js.ELEMENT_JS + f"""
globalThis.window = {{}};
const mk = (d) => ({{data: d, selected: {{indices: []}}, change: {{emit: () => null}}}});
const el = mk({src["prefilter"]}), pz = mk({src["fpz"]}), T = mk({src["T"]}), ft = mk({src["ft"]});
pz.selected.indices = [0];
pz.data.x[0] = -1.5;
(function () {{ {nichols_js._FPZ_DRAG} }})();
console.log(JSON.stringify({{max: ft.data.max}}));
"""
    out = json.loads(_node(js))
    w = np.asarray(studio.sources["T"].data["omega"])
    F = Shape((Gain(1.0), RealPole(1.5))).value(_wp(w))
    np.testing.assert_allclose(out["max"], np.asarray(studio.sources["T"].data["max"]) + _db(F), atol=1e-7)


# --------------------------------------------------------------------------- released drags
def test_marker_release_gain_and_retarget_in_z(studio, problem):
    j = 2
    w_j = float(problem.omega[j])
    target = studio.sources["markers"].data["y"][j] - 4.0
    studio.release_marker(j, studio.sources["markers"].data["x"][j], target)
    num, den = _state_tf(studio)
    assert _db(_eval(num, den, w_j) * _P(w_j)) == pytest.approx(target, abs=1e-9)
    # the real pole (element 3) selected: the loop at w_j goes to the pointer (phase and magnitude)
    x = studio.sources["markers"].data["x"][j] - 10.0
    y = studio.sources["markers"].data["y"][j] + 1.0
    studio.release_marker(j, x, y, element=3)
    num, den = _state_tf(studio)
    L = complex(_eval(num, den, w_j) * _P(w_j))
    assert _db(L) == pytest.approx(y, abs=1e-8)
    assert _dphase(np.degrees(np.angle(L)), x) == pytest.approx(0.0, abs=1e-7)
    assert "exact" in studio.messages[-1]


def test_pole_release_moves_a_w_prime_root(studio):
    pz = {k: list(v) for k, v in studio.sources["pz"].data.items()}
    j = next(i for i, (e, what) in enumerate(zip(pz["element"], pz["what"])) if e == 3 and what == "pole")
    assert pz["x"][j] == pytest.approx(-60.0)                       # the map is the w' plane
    pz["x"][j], pz["y"][j], pz["drag"][j] = -30.0, 0.0, 1
    studio.sources["pz"].data = pz
    assert studio.state.controller[3] == RealPole(30.0)
    _, den = _state_tf(studio)
    roots = np.roots(den)
    # w' = -30 is z = (1 + w T/2)/(1 - w T/2) = -0.2; the integrator is z = 1
    assert np.min(np.abs(roots - (-0.2))) < 1e-10 and np.min(np.abs(roots - 1.0)) < 1e-10
    assert np.all(np.abs(roots) <= 1 + 1e-12)


# --------------------------------------------------------------------------- verification, views
def test_verification_in_z(problem):
    st = Studio(problem, controller=G_PASS, verify_on_start=True)
    try:
        assert st.wait_idle(120)
        v = st.last_verification
        ref = qft.verify(problem.design_plant, problem.specs, G_PASS, design_omega=problem.omega)
        assert v.success and ref.success and "PASS v0:" in st.w["badge"].object
        for a, b in zip(v.specs, ref.specs):
            assert a.worst_margin_db == pytest.approx(b.worst_margin_db, abs=1e-9)
        assert max(c.worst_margin_db for c in v.specs) == pytest.approx(-0.4038, abs=0.01)   # numpy: -0.40 dB
        assert "sampling instants" in v.message
        # the analysis views: |T|, |S| of the 16 plants (closed form) and the step responses at t = k T
        w = np.asarray(st.sources["T"].data["omega"])
        assert w.max() < NYQ
        k, a = problem.templates.parameters[:, 0], problem.templates.parameters[:, 1]
        L = _eval([0.09, 0.0], [1.0, -1.0], w)[:, None] * _P(w[:, None], k, a)
        np.testing.assert_allclose(st.sources["T"].data["max"], _db(L / (1 + L)).max(axis=1), atol=1e-8)
        np.testing.assert_allclose(st.sources["S"].data["min"], _db(1 / (1 + L)).min(axis=1), atol=1e-8)
        from scipy.signal import lfilter

        steps = st.sources["step"].data
        t = np.asarray(steps["xs"][0])
        np.testing.assert_allclose(np.diff(t), T, rtol=1e-9)
        kk, aa = k[0], a[0]                                  # T(z) = G P/(1 + G P), multiplied out
        b = np.polymul([0.09, 0.0], [kk * (1 - aa)])
        den = np.polyadd(np.polymul([1.0, -1.0], [1.0, -aa]), b)
        y = lfilter(np.r_[np.zeros(den.size - b.size), b], den, np.ones(t.size))
        np.testing.assert_allclose(steps["ys"][0], y, atol=1e-9)
    finally:
        st.close()


def test_optimize_from_here_with_a_discrete_structure(problem):
    st = Studio(problem, verify_on_start=False)
    try:
        st.optimize("1/1")                               # ControllerStructure(1, 1, dt=T), from the gain 1
        assert st.wait_idle(300) and st.last_result["optimize"].success and st.state.version == 1
        r = st.last_result["optimize"]
        assert r.controller.dt == T and r.structure.dt == T
        num, den = _state_tf(st)
        G = control.tf(num, den, T)
        v = qft.verify(problem.design_plant, problem.specs, G, design_omega=problem.omega)
        assert v.success
    finally:
        st.close()


@pytest.mark.slow
def test_the_order_sweep_with_discrete_structures(problem):
    st = Studio(problem, verify_on_start=False)
    try:
        st.sweep("0/1,1/1")
        assert st.wait_idle(300) and "sweep done: 2 of 2" in st.w["progress"].object
        before = st.state.version
        st.load_sweep_point(0)
        num, den = _state_tf(st)
        p = st.sweep_points[0]
        assert st.state.version == before + 1
        np.testing.assert_allclose(num / num[0], np.asarray(p.controller["num"]) / p.controller["num"][0], rtol=1e-9)
        np.testing.assert_allclose(den, np.asarray(p.controller["den"]) / p.controller["den"][0], rtol=1e-9)
    finally:
        st.close()


def test_prefilter_design_and_a_typed_prefilter_in_z():
    """'Design prefilter' on the sampled family (qft.synthesize_prefilter in w'): F in z opens as its w'
    elements and meets the tracking tolerances, checked by the closed form on the 16 plants."""
    p = qft.load_problem(ZFILE + TRACKING)
    st = Studio(p, controller=G_PASS, verify_on_start=False)
    try:
        st.add_element("real_pole", prefilter=True)               # typed by hand: in w', evaluated in z
        num, den = _state_tf(st, "prefilter")
        nu = (2 / T) * math.tan(1.0 * T / 2)
        assert _eval(num, den, 1.0) == pytest.approx(complex(st.state.prefilter.value(1j * nu)), rel=1e-10)
        assert st.design_prefilter() is not None and st.wait_idle(300)
        r = st.last_result["prefilter"]
        assert r.success and r.prefilter.dt == T and st.state.label == "prefilter designed"
        num, den = _state_tf(st, "prefilter")
        np.testing.assert_allclose(num * r.prefilter.den[0][0][0], np.trim_zeros(r.prefilter.num[0][0], "f"),
                                   rtol=1e-8, atol=1e-12)
        w = np.array([0.5, 2.0])
        k, a = p.templates.parameters[:, 0], p.templates.parameters[:, 1]
        L = _eval([0.09, 0.0], [1.0, -1.0], w)[:, None] * _P(w[:, None], k, a)
        FT = np.abs(_eval(num, den, w)[:, None] * L / (1 + L))
        lo = np.abs(0.25 / ((1j * w) ** 2 + 1j * w + 0.25))[:, None]
        up = np.abs(4 / (1j * w + 4))[:, None]
        assert np.all(FT >= lo * (1 - 1e-6)) and np.all(FT <= up * (1 + 1e-6))
        assert st.wait_idle(120) and st.last_verification.prefilter_stable is True
        assert "PASS v" in st.w["badge"].object
    finally:
        st.close()


# --------------------------------------------------------------------------- files
def test_save_and_load_in_z(problem, tmp_path, capsys):
    st = Studio(problem, controller=G_PASS, verify_on_start=True)
    try:
        assert st.wait_idle(120)
        worst = max(c.worst_margin_db for c in st.last_verification.specs)
        toml_path = st.save(str(tmp_path / "saved.toml"))
        q = qft.load_problem(toml_path)
        assert q.plant_variable == "z" and q.sample_time == T and q.controller.tf.dt == T
        np.testing.assert_allclose(np.asarray(q.controller.tf.num[0][0]), [0.09, 0.0], atol=1e-14)
        js = tmp_path / "v.json"
        assert main(["verify", str(toml_path), "--json", str(js)]) == 0
        v = json.loads(js.read_text())
        assert max(c["worst_margin_db"] for c in v["specs"]) == pytest.approx(worst, abs=1e-9)
        d_path = st.save(str(tmp_path / "design.json"))
        d = json.loads(d_path.read_text())
        assert d["status"] == "verified" and d["controller"]["dt"] == T
        assert d["hf_gain"] == pytest.approx(abs(complex(_eval([0.09, 0.0], [1.0, -1.0], NYQ))), rel=1e-9)  # |G(-1)|
        assert main(["verify", str(toml_path), "--design", str(d_path)]) == 0
        py = st.save(str(tmp_path / "design.py"))
        ns: dict = {}
        exec(py.read_text(), ns)
        assert ns["G"].dt == T and np.allclose(np.asarray(ns["G"].num[0][0]), [0.09, 0.0])
        capsys.readouterr()
        st.commit(controller=st.state.controller.with_gain(2.0))
        st.load(str(toml_path))
        num, den = _state_tf(st)
        np.testing.assert_allclose(num, [0.09, 0.0], atol=1e-14)
        assert "variable = \"z\"" in st.plant_text()
        newp = st.apply_plant(st.plant_text().replace("k = [1.0, 3.0]", "k = [1.0, 2.0]"))
        assert newp.plant_variable == "z" and newp.plant.bounds["k"] == (1.0, 2.0) and newp.sample_time == T
    finally:
        st.close()


def test_the_page_names_the_w_prime_plane(problem):
    import panel as pn

    st = Studio(problem, controller=SHAPE, verify_on_start=False)
    try:
        page = st.view()
        figs = [b.object for b in page.select(pn.pane.Bokeh) if hasattr(b.object, "xaxis")]
        labels = sorted((f.xaxis[0].axis_label, f.yaxis[0].axis_label) for f in figs
                        if str(f.xaxis[0].axis_label).startswith("Re"))
        assert labels == [("Re w' (rad/s)", "Im w' (rad/s)")] * 2          # G's map and F's map
        assert st.pz_ranges["pz"][0].start <= -60.0                 # the w' roots are in view
        texts = [str(m.object) for m in page.select(pn.pane.Markdown)]
        assert any("Controller G" in t and "factors in w'" in t and "T = 0.1 s" in t for t in texts)
    finally:
        st.close()


def test_a_session_and_the_server_on_a_sampled_problem_file(tmp_path):
    """What ``qftopt studio FILE`` does with a sampled file: the file's controller in z opens as its w'
    elements, and the server starts."""
    from qftopt.studio.server import Session, serve

    path = tmp_path / "z.toml"
    path.write_text(ZFILE + "[controller]\nnum = [0.09, 0.0]\nden = [1.0, -1.0]\n")
    s = Session(str(path), verify_on_start=False)
    try:
        assert s.studio.dt == T and [type(e) for e in s.studio.state.controller] == [Gain, Integrator, RealZero]
        assert s.container.objects
    finally:
        s.close()
    lines: list[str] = []
    server = serve(str(path), port=0, open_browser=False, block=False, announce=lines.append)
    try:
        assert lines == [f"qftopt studio: http://127.0.0.1:{server.port}/"]
    finally:
        server.stop()
