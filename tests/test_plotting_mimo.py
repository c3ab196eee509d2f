"""MIMO plots (qftopt.plotting.plot_mimo_elements / plot_mimo_steps / plot_mimo_verification) and the
public MIMO API (qft.mimo re-exports, UncertainPlant.from_matrix): the figures carry the data given,
checked against closed forms."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import control  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import qftopt as qft  # noqa: E402
from qftopt.exceptions import InputError  # noqa: E402
from qftopt.mimo import MatrixPlant, StepResponses, step_responses, verify_mimo  # noqa: E402
from qftopt.plotting import plot_mimo_elements, plot_mimo_steps, plot_mimo_verification  # noqa: E402


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def _lines(ax, prefix):
    return [ln for ln in ax.get_lines() if str(ln.get_gid() or "").startswith(prefix)]


# ------------------------------------------------------------------ plot_mimo_elements
def test_elements_panels_carry_each_design_and_bound():
    rng = np.random.default_rng(3)
    w = np.logspace(-2, 2, 40)
    a = rng.uniform(0.01, 2.0, (40, 2, 2))
    b = rng.uniform(0.01, 2.0, (40, 2, 2))
    band = w[w <= 10]
    bounds = [(1, 1, w, np.full(w.size, 1.8), "|s_11| <= 1.8"),
              (1, 2, band, 0.005 * band, "|s_12| <= 0.005 w")]
    fig = plot_mimo_elements(w, {"toolbox": a, "qftopt": b}, bounds, title="x")
    assert len(fig.axes) == 4
    for i in range(2):
        for j in range(2):
            ax = fig.axes[2 * i + j]
            assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
            assert ax.get_title() == f"|s_{i + 1}{j + 1}|"
            (la,) = _lines(ax, "qft-mimo-element:toolbox")
            (lb,) = _lines(ax, "qft-mimo-element:qftopt")
            np.testing.assert_array_equal(la.get_xdata(), w)
            np.testing.assert_array_equal(la.get_ydata(), a[:, i, j])
            np.testing.assert_array_equal(lb.get_ydata(), b[:, i, j])
            assert la.get_color() != lb.get_color()
            bl = _lines(ax, "qft-mimo-bound:")
            if (i, j) == (0, 0):
                assert len(bl) == 1 and bl[0].get_linestyle() == "--"
                np.testing.assert_array_equal(bl[0].get_ydata(), 1.8)
            elif (i, j) == (0, 1):
                assert len(bl) == 1
                np.testing.assert_array_equal(bl[0].get_xdata(), band)
                np.testing.assert_allclose(bl[0].get_ydata(), 0.005 * band, rtol=0, atol=0)
            else:
                assert bl == []


def test_elements_complex_input_is_its_magnitude_and_zero_panel_is_said():
    w = np.logspace(-1, 1, 7)
    S = np.zeros((7, 2, 2), dtype=complex)
    S[:, 0, 0] = 1j * w / (1j * w + 1)              # |s_11| = w / sqrt(1 + w^2)
    S[:, 1, 1] = 0.5
    fig = plot_mimo_elements(w, {"d": S})
    (ln,) = _lines(fig.axes[0], "qft-mimo-element:d")
    np.testing.assert_allclose(ln.get_ydata(), w / np.sqrt(1 + w ** 2), rtol=1e-14)
    assert fig.axes[1].get_yscale() == "linear"     # s_12 identically 0: no log axis
    assert any(t.get_text() == "identically 0" for t in fig.axes[1].texts)


def test_elements_on_given_axes():
    fig, axes = plt.subplots(2, 2)
    w = np.logspace(0, 1, 3)
    out = plot_mimo_elements(w, {"d": np.ones((3, 2, 2))}, axes=axes)
    assert out is fig
    assert len(_lines(axes[1, 0], "qft-mimo-element:d")) == 1


@pytest.mark.parametrize("args, match", [
    (dict(curves={}), "non-empty mapping"),
    (dict(curves={"d": np.ones((5, 2, 2))}), r"shape \(5, 2, 2\)"),
    (dict(curves={"d": np.ones((3, 2, 2)), "e": np.ones((3, 3, 3))}), "3 x 3, the first one 2 x 2"),
    (dict(curves={"d": np.ones((3, 2, 2))}, bounds=[(3, 1, [1.0], [1.0], "b")]), r"element \(3, 1\) is outside"),
    (dict(curves={"d": np.ones((3, 2, 2))}, bounds=[(1, 1)]), r"\(i, j, omega_band, W, label\)"),
    (dict(curves={"d": np.ones((3, 2, 2))}, axes=[1, 2, 3, 4]), "2 x 2 array of matplotlib Axes"),
])
def test_elements_bad_input(args, match):
    with pytest.raises(InputError, match=match):
        plot_mimo_elements(np.logspace(0, 1, 3), **args)


# ------------------------------------------------------------------ plot_mimo_steps
@pytest.fixture(scope="module")
def steps():
    """A decoupled 2 x 2 family with integral loops: closed forms for every panel."""
    P = MatrixPlant.from_expressions([["k/(s+1)", "0"], ["0", "2/(s+1)"]], {"k": (1, 3)})
    smp = P.sample("grid", points=3)
    t = np.linspace(0.0, 12.0, 601)
    g = [control.tf([1.0], [1.0, 0.0])] * 2
    return P, smp, t, step_responses(P, smp, g, t)


def test_steps_reference_panels_carry_every_plant_and_match_closed_form(steps):
    P, smp, t, r = steps
    fig = plot_mimo_steps(t, {"A": r, "B": r}, kind="reference")
    assert len(fig.axes) == 4
    k = smp.values[:, 0]
    for i in range(2):
        for j in range(2):
            ax = fig.axes[2 * i + j]
            assert ax.get_title() == f"r_{j + 1} → y_{i + 1}"
            cols = [c for c in ax.collections if c.get_gid() == "qft-mimo-step:A"]
            assert len(cols) == 1 and len(cols[0].get_segments()) == 3
            for p, seg in enumerate(cols[0].get_segments()):
                np.testing.assert_array_equal(seg[:, 0], t)
                np.testing.assert_array_equal(seg[:, 1], r.reference[p, :, i, j])
            assert len([c for c in ax.collections if c.get_gid() == "qft-mimo-step:B"]) == 1
            assert bool(_lines(ax, "qft-mimo-target")) == (i == j)
    # independent: y_1 for r_1 is the step of k / (s^2 + s + k) (python-control)
    seg = [c for c in fig.axes[0].collections if c.get_gid() == "qft-mimo-step:A"][0].get_segments()
    for p, kp in enumerate(k):
        _, y = control.step_response(control.tf([kp], [1.0, 1.0, kp]), t)
        np.testing.assert_allclose(seg[p][:, 1], y, atol=1e-8)
    np.testing.assert_allclose(seg[0][:, 1] * 0, 0)
    off = [c for c in fig.axes[1].collections if c.get_gid() == "qft-mimo-step:A"][0].get_segments()
    assert max(np.abs(s[:, 1]).max() for s in off) < 1e-12        # decoupled: r_2 does not reach y_1


def test_steps_disturbance_panels(steps):
    P, smp, t, r = steps
    fig = plot_mimo_steps(None, {"A": r}, kind="disturbance")
    ax = fig.axes[3]
    assert ax.get_title() == "d_2 → y_2"
    (col,) = [c for c in ax.collections if c.get_gid() == "qft-mimo-step:A"]
    _, y = control.step_response(control.tf([1.0, 1.0, 0.0], [1.0, 1.0, 2.0]), t)   # s(s+1)/(s^2+s+2)
    for seg in col.get_segments():
        np.testing.assert_allclose(seg[:, 1], y, atol=1e-8)
    assert not _lines(ax, "qft-mimo-target")


def test_steps_bad_input(steps):
    _, _, t, r = steps
    with pytest.raises(InputError, match="kind must be"):
        plot_mimo_steps(t, {"A": r}, kind="noise")
    with pytest.raises(InputError, match="not a StepResponses"):
        plot_mimo_steps(t, {"A": np.ones(3)})
    with pytest.raises(InputError, match="n_t = 5"):
        plot_mimo_steps(t[:5], {"A": r})
    bad = StepResponses(t, np.zeros((1, t.size, 3, 3)), np.zeros((1, t.size, 3, 3)), np.zeros((1, 1)))
    with pytest.raises(InputError, match="3 x 3, the first one 2 x 2"):
        plot_mimo_steps(t, {"A": r, "B": bad})


# ------------------------------------------------------------------ plot_mimo_verification
@pytest.fixture(scope="module")
def verification():
    P = MatrixPlant.from_expressions([["k/(s+1)", "0"], ["0", "2/(s+1)"]], {"k": (1, 3)})
    specs = [qft.Sensitivity(2.0, element=(1, 1)), qft.Sensitivity(1.5, element=(1, 1)),
             qft.Sensitivity(2.0, element=(2, 2)), qft.Sensitivity(0.5, element=(1, 2), omega=[0.1, 1.0])]
    g = [control.tf([1.0], [1.0, 0.0])] * 2
    v = verify_mimo(P, specs, g, design_omega=[0.1, 1.0, 10.0], plants={"method": "grid", "points": 5})
    return P, v


def test_verification_panels_carry_the_margins(verification):
    P, v = verification
    assert v.stable and not v.feasible          # |s_11| <= 1.5 fails near the resonance of k = 3
    fig = v.plot()
    assert len(fig.axes) == 4
    panel = {(0, 0): [0, 1], (0, 1): [3], (1, 1): [2], (1, 0): []}
    for (i, j), rows in panel.items():
        ax = fig.axes[2 * i + j]
        assert ax.get_title() == f"element ({i + 1},{j + 1})"
        got = sorted(int(ln.get_gid().split(":")[1]) for ln in _lines(ax, "qft-mimo-margin:"))
        assert got == rows
        for k in rows:
            row = v.specs[k]
            (ln,) = _lines(ax, f"qft-mimo-margin:{k}")
            np.testing.assert_array_equal(ln.get_xdata(), row.omega)
            np.testing.assert_array_equal(ln.get_ydata(), np.clip(row.margin_db, -200, 200))
            crosses = _lines(ax, f"qft-mimo-worst:{k}")
            if np.isfinite(row.worst_margin_db):
                (x,) = crosses
                assert x.get_xdata()[0] == row.at_omega and x.get_ydata()[0] == pytest.approx(row.worst_margin_db)
            else:                                   # s_12 = 0 identically: -inf dB, no worst point to mark
                assert crosses == [] and (i, j) == (0, 1) and np.all(ln.get_ydata() == -200)
            (d,) = _lines(ax, f"qft-mimo-design:{k}")
            assert list(d.get_xdata()) == list(row.design_margins_db)
        if not rows:
            assert any(t.get_text() == "no spec" for t in ax.texts)
    # independent: |s_11| = |jw (jw + 1) / ((jw)^2 + jw + k)| worst over the 5 plants, against 2
    row = v.specs[0]
    s = 1j * np.asarray(row.omega)[:, None]
    k = np.linspace(1, 3, 5)[None, :]
    ref = 20 * np.log10(np.abs(s * (s + 1) / (s * s + s + k)).max(axis=1) / 2.0)
    (ln,) = _lines(fig.axes[0], "qft-mimo-margin:0")
    np.testing.assert_allclose(ln.get_ydata(), np.clip(ref, -200, 200), atol=1e-9)
    assert "FAILED, stable" in fig._suptitle.get_text()


def test_verification_on_given_axes_and_bad_input(verification):
    _, v = verification
    fig, axes = plt.subplots(2, 2)
    assert plot_mimo_verification(v, axes=axes, title="t") is fig
    assert fig._suptitle.get_text() == "t"
    with pytest.raises(InputError, match="MimoVerification"):
        plot_mimo_verification(qft.verify(qft.TemplateSet.from_plant(
            qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)}), [1.0], points=2),
            [qft.Sensitivity(2.0)], 1.0))


# ------------------------------------------------------------------ the public API
def test_qft_mimo_namespace_and_from_matrix():
    assert qft.mimo.MatrixPlant is MatrixPlant and "mimo" in qft.__all__
    for name in qft.mimo.__all__:
        assert getattr(qft.mimo, name) is not None
    P = qft.UncertainPlant.from_matrix([["a/(s+1)", "1/(s+2)"], ["0", "2/(s+a)"]], {"a": (1, 2)}, {"a": 1.5})
    Q = qft.mimo.MatrixPlant.from_expressions([["a/(s+1)", "1/(s+2)"], ["0", "2/(s+a)"]], {"a": (1, 2)},
                                              {"a": 1.5})
    assert isinstance(P, MatrixPlant) and P.nominal == {"a": 1.5}
    smp = P.sample("grid", points=3)
    w = np.array([0.3, 3.0])
    np.testing.assert_array_equal(P.frequency_response(w, smp), Q.frequency_response(w, smp))
    a = smp.values[:, 0]
    np.testing.assert_allclose(P.frequency_response(w, smp)[:, :, 1, 1], 2 / (1j * w[:, None] + a[None, :]),
                               rtol=1e-14)
