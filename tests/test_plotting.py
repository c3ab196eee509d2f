"""Tests of qftopt.plotting on the classic QFT Toolbox Example 2 (Agg backend, no display).

P = k a / (s (s + a)), k, a in [1, 10], nominal k = a = 1, a 10 x 10 grid; design
frequencies 0.1, 0.5, 1, 15, 100 rad/s; RobustStability(1.2) at all, Tracking at
0.1 .. 15 rad/s.  The controller G = 30 (s/5 + 1)/(s/300 + 1) meets every bound and
stabilizes the whole family.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import control  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

import qftopt as qft  # noqa: E402
from qftopt import plotting as qp  # noqa: E402
from qftopt.exceptions import InputError  # noqa: E402
from qftopt.templates import loop_response  # noqa: E402

OMEGA = [0.1, 0.5, 1.0, 15.0, 100.0]
TOL = 1e-9


@pytest.fixture(scope="module")
def ex2():
    plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    ts = qft.TemplateSet.from_plant(plant, OMEGA, points=10)
    tracking = qft.Tracking(control.tf([120], [1, 17, 82, 120]),
                            control.tf([0.6584, 0.6584 * 30], [1, 4, 19.752]), omega=[0.1, 0.5, 1, 15])
    specs = [qft.RobustStability(1.2), tracking]
    bs = qft.compute_bounds(ts, specs)
    G = control.tf([30 / 5, 30], [1 / 300, 1])
    F = control.tf([1], [1 / 4.78, 1]) * control.tf([1], [1 / 4.64, 1])
    return {"plant": plant, "ts": ts, "bs": bs, "tracking": tracking, "G": G, "F": F}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def by_gid(ax, prefix):
    """Artists of the axes whose gid starts with ``prefix``."""
    arts = list(ax.collections) + list(ax.lines) + list(ax.texts)
    return [a for a in arts if (a.get_gid() or "").startswith(prefix)]


def one(ax, gid):
    hits = [a for a in list(ax.collections) + list(ax.lines) if a.get_gid() == gid]
    assert len(hits) == 1, f"{gid}: {len(hits)} artists"
    return hits[0]


def vertices(lc):
    segs = lc.get_segments()
    return np.concatenate(segs) if segs else np.zeros((0, 2))


def values_at(fb, kind):
    """{phase index: finite lo (or hi) values} of a FrequencyBound."""
    arr = fb.lo_db if kind == "lower" else fb.hi_db
    return {i: arr[i][np.isfinite(arr[i])] for i in range(arr.shape[0])}


def phase_index(fb, x):
    i = int(np.argmin(np.abs(fb.phases_deg - x)))
    assert abs(fb.phases_deg[i] - x) < 1e-9, f"vertex phase {x} is not on the bound grid"
    return i


def is_dashed(lc):
    return all(dashes is not None for _, dashes in lc.get_linestyle())


def is_solid(lc):
    return all(dashes is None for _, dashes in lc.get_linestyle())


# ----------------------------------------------------------------------------- bounds
def test_bound_vertices_are_bound_endpoints_and_all_endpoints_are_drawn(ex2):
    bs = ex2["bs"]
    ax = qp.plot_bounds(bs)
    for fb in bs.bounds:
        w = f"{fb.omega:g}"
        lower = one(ax, f"qft-bound-lower:{w}")
        upper = one(ax, f"qft-bound-upper:{w}")
        closure = one(ax, f"qft-bound-closure:{w}")
        drawn = {"lower": vertices(lower), "upper": vertices(upper)}
        closure_v = vertices(closure)
        for kind in ("lower", "upper"):
            vals = values_at(fb, kind)
            # every drawn vertex is a finite lo (hi) value at its phase
            for x, y in drawn[kind]:
                i = phase_index(fb, x)
                assert np.isfinite(y)
                assert np.min(np.abs(vals[i] - y)) < TOL, f"{kind} vertex ({x}, {y}) at {w} rad/s is no endpoint"
            # every finite lo (hi) value is drawn (as a curve vertex or a closure end)
            both = np.concatenate([drawn[kind], closure_v])
            for i, vs in vals.items():
                here = both[np.abs(both[:, 0] - fb.phases_deg[i]) < 1e-9, 1]
                for v in vs:
                    assert here.size and np.min(np.abs(here - v)) < TOL, \
                        f"{kind} endpoint {v} at phase {fb.phases_deg[i]} ({w} rad/s) is not drawn"
        # closures are vertical and join a lo and a hi value at their phase
        for seg in closure.get_segments():
            assert seg.shape == (2, 2) and abs(seg[0, 0] - seg[1, 0]) < 1e-12
            i = phase_index(fb, seg[0, 0])
            lo_v, hi_v = values_at(fb, "lower")[i], values_at(fb, "upper")[i]
            assert np.min(np.abs(lo_v - seg[0, 1])) < TOL and np.min(np.abs(hi_v - seg[1, 1])) < TOL


def test_styles_and_colours(ex2):
    bs, ts = ex2["bs"], ex2["ts"]
    ax = qp.plot_bounds(bs)
    qp.plot_templates(ts, ax=ax)
    colours = {}
    for fb in bs.bounds:
        w = f"{fb.omega:g}"
        lower, upper = one(ax, f"qft-bound-lower:{w}"), one(ax, f"qft-bound-upper:{w}")
        assert is_solid(lower), "lower bounds must be solid"
        if upper.get_segments():
            assert is_dashed(upper), "upper bounds must be dashed"
        cs = {tuple(np.round(c, 6)) for lc in (lower, upper, one(ax, f"qft-bound-closure:{w}"))
              for c in lc.get_colors()}
        assert len(cs) == 1, f"{w} rad/s is drawn in several colours"
        colours[w] = cs.pop()
        # the template of the same frequency has the same colour
        tmpl = one(ax, f"qft-template:{w}")
        assert {tuple(np.round(c, 6)) for c in tmpl.get_facecolors()} == {colours[w]}
    assert len(set(colours.values())) == len(colours), "two frequencies share a colour"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "ω = 0.1 rad/s" in labels and "ω = 100 rad/s" in labels


def test_upper_bound_present_and_dashed_at_100(ex2):
    ax = qp.plot_bounds(ex2["bs"], omega=[100])
    upper = one(ax, "qft-bound-upper:100")
    assert len(upper.get_segments()) >= 1 and is_dashed(upper)
    y = vertices(upper)[:, 1]
    assert y.min() < -40  # the bottom of the M-circle-like region is near -45 dB
    assert not by_gid(ax, "qft-bound-lower:15")


def _odd_nodes(ax, w, phases):
    """Endpoints of the drawn curves that are not shared by exactly an even number of pieces."""
    from collections import Counter

    cnt = Counter()
    for kind in ("lower", "upper", "closure"):
        for seg in one(ax, f"qft-bound-{kind}:{w}").get_segments():
            for x, y in (seg[0], seg[-1]):
                cnt[(round(x, 6), round(y, 6))] += 1
    ends = {round(phases[0], 6), round(phases[-1], 6)}
    return [k for k, n in cnt.items() if n % 2 and k[0] not in ends]


def test_closed_regions_are_closed(ex2):
    bs = ex2["bs"]
    ax = qp.plot_bounds(bs, omega=[100])
    assert _odd_nodes(ax, "100", bs.phases_deg) == []
    # the robust-stability bound alone at 1 rad/s is a closed contour too
    ax = qp.plot_bounds(bs, omega=[1], per_spec=0)
    assert len(one(ax, "qft-bound-upper:1:spec0").get_segments()) >= 1
    assert len(one(ax, "qft-bound-closure:1:spec0").get_segments()) >= 2
    from collections import Counter

    cnt = Counter()
    for kind in ("lower", "upper", "closure"):
        for seg in one(ax, f"qft-bound-{kind}:1:spec0").get_segments():
            for x, y in (seg[0], seg[-1]):
                cnt[(round(x, 6), round(y, 6))] += 1
    assert all(n % 2 == 0 for k, n in cnt.items() if k[0] not in (-360.0, 0.0))


def test_no_jumps_along_a_curve(ex2):
    """Consecutive vertices of a polyline are one grid step apart in phase (no spurious jumps)."""
    bs = ex2["bs"]
    ax = qp.plot_bounds(bs)
    step = np.diff(bs.phases_deg).max()
    for fb in bs.bounds:
        for kind in ("lower", "upper"):
            for seg in one(ax, f"qft-bound-{kind}:{fb.omega:g}").get_segments():
                assert np.all(np.abs(np.diff(seg[:, 0]) - step) < 1e-9)
    # single-valued bounds (0.1 .. 1 rad/s) are one continuous lower curve over the whole grid
    for w in ("0.1", "0.5", "1"):
        segs = one(ax, f"qft-bound-lower:{w}").get_segments()
        assert len(segs) == 1 and len(segs[0]) == bs.phases_deg.size


def test_phase_range_repeats_periodically(ex2):
    bs = ex2["bs"]
    ax1 = qp.plot_bounds(bs, omega=[15])
    ax2 = qp.plot_bounds(bs, omega=[15], phase_range=(-540, 0))
    assert ax2.get_xlim() == (-540.0, 0.0)
    v1, v2 = vertices(one(ax1, "qft-bound-lower:15")), vertices(one(ax2, "qft-bound-lower:15"))
    assert len(one(ax2, "qft-bound-lower:15").get_segments()) == 2 * len(one(ax1, "qft-bound-lower:15").get_segments())
    shifted = v1 - np.array([360.0, 0.0])
    assert np.allclose(np.sort(v2[v2[:, 0] < -360.0 - 1e-9], axis=0),
                       np.sort(shifted[shifted[:, 0] < -360.0 - 1e-9], axis=0))
    assert v2[:, 0].min() < -360.0


def test_per_spec_layers(ex2):
    bs = ex2["bs"]
    ax = qp.plot_bounds(bs, per_spec=True, omega=[15])
    rs, tr = one(ax, "qft-bound-lower:15:spec0"), one(ax, "qft-bound-lower:15:spec1")
    assert rs.get_linewidths()[0] > tr.get_linewidths()[0]
    ax = qp.plot_bounds(bs, per_spec="tracking", omega=[100])  # tracking does not apply at 100 rad/s
    assert not by_gid(ax, "qft-bound-lower:100")
    with pytest.raises(InputError):
        qp.plot_bounds(bs, per_spec="sensitivity")


# ----------------------------------------------------------------------------- bound_curves (synthetic)
def test_bound_curves_disk_is_closed():
    ph = np.arange(-200.0, -159.0, 1.0)
    x = (ph + 180.0) / 12.0
    h = 10.0 * np.sqrt(np.clip(1 - x * x, 0, None))
    inside = h > 0
    lo = np.where(inside[:, None], np.column_stack([np.full(ph.size, -np.inf), h]),
                  np.column_stack([np.full(ph.size, -np.inf), np.full(ph.size, np.nan)]))
    hi = np.where(inside[:, None], np.column_stack([-h, np.full(ph.size, np.inf)]),
                  np.column_stack([np.full(ph.size, np.inf), np.full(ph.size, np.nan)]))
    c = qp.bound_curves(ph, lo, hi)
    assert len(c["lower"]) == 1 and len(c["upper"]) == 1 and len(c["closure"]) == 2
    assert np.allclose(c["lower"][0][:, 1], h[inside]) and np.allclose(c["upper"][0][:, 1], -h[inside])
    tips = sorted(s[0, 0] for s in c["closure"])
    assert tips == [ph[inside][0], ph[inside][-1]]


def test_bound_curves_steep_thin_band_stays_connected():
    ph = np.arange(-200.0, -159.0, 1.0)
    c0 = 3.0 * (ph + 180.0)  # moves 3 dB per degree, 1 dB thick: no overlap between columns
    lo = np.column_stack([np.full(ph.size, -np.inf), c0 + 0.5])
    hi = np.column_stack([c0 - 0.5, np.full(ph.size, np.inf)])
    c = qp.bound_curves(ph, lo, hi)
    assert [p.shape[0] for p in c["lower"]] == [ph.size] and [p.shape[0] for p in c["upper"]] == [ph.size]


def test_bound_curves_distant_islands_are_not_joined():
    ph = np.arange(5.0)
    lo = np.array([[-np.inf, 1.0]] * 2 + [[-np.inf, 41.0]] * 3)
    hi = np.array([[0.0, np.inf]] * 2 + [[40.0, np.inf]] * 3)
    c = qp.bound_curves(ph, lo, hi)
    assert len(c["lower"]) == 2 and len(c["upper"]) == 2
    assert sorted(s[0, 0] for s in c["closure"]) == [1.0, 2.0]


def test_bound_curves_split_and_merge():
    # one forbidden band (0, 10) splits into (0, 4) and (6, 10) for two phases, then merges back
    ph = np.arange(6.0)
    lo = np.array([[-np.inf, 10.0, np.nan]] * 2 + [[-np.inf, 4.0, 10.0]] * 2 + [[-np.inf, 10.0, np.nan]] * 2)
    hi = np.array([[0.0, np.inf, np.nan]] * 2 + [[0.0, 6.0, np.inf]] * 2 + [[0.0, np.inf, np.nan]] * 2)
    c = qp.bound_curves(ph, lo, hi)
    # outer edges are continuous over the whole grid; the allowed island [4, 6] is closed at both ends
    assert any(p.shape[0] == 6 and np.allclose(p[:, 1], 10.0) for p in c["lower"])
    assert any(p.shape[0] == 6 and np.allclose(p[:, 1], 0.0) for p in c["upper"])
    assert sorted((s[0, 0], min(s[:, 1]), max(s[:, 1])) for s in c["closure"]) == [(2.0, 4.0, 6.0), (3.0, 4.0, 6.0)]


def test_bound_curves_rejects_bad_shapes():
    with pytest.raises(InputError):
        qp.bound_curves([0.0, 1.0], np.zeros((3, 1)), np.zeros((3, 1)))


# ----------------------------------------------------------------------------- Nichols chart
def test_nichols_loop_passes_through_design_points(ex2, tmp_path):
    ts, bs, G = ex2["ts"], ex2["bs"], ex2["G"]
    ax = qp.plot_nichols(ts, bs, G, title="Example 2")
    line = one(ax, "qft-loop")
    x, y = line.get_xdata(), line.get_ydata()
    L, ph = loop_response(ts, G, ts.omega)
    for w, p, v in zip(ts.omega, ph, L):
        d = np.hypot(x - p, y - 20 * np.log10(abs(v)))
        assert d.min() < 1e-9, f"loop misses L0 at {w:g} rad/s"
        mk = one(ax, f"qft-loop-marker:{w:g}")
        assert np.allclose([mk.get_xdata()[0], mk.get_ydata()[0]], [p, 20 * np.log10(abs(v))])
        colour = one(ax, f"qft-bound-lower:{w:g}").get_colors()[0]
        assert np.allclose(matplotlib.colors.to_rgba(mk.get_color()), colour)
    # dense grid: a decade beyond the design band on both sides
    assert len(x) > 1000
    # this controller satisfies every bound at the design frequencies
    assert np.all(bs.contains(ts.omega, ph, 20 * np.log10(np.abs(L))))
    xl, yl = ax.get_xlim(), ax.get_ylim()
    assert np.all(np.isfinite(xl + yl)) and xl == (-360.0, 0.0)
    # with a loop the chart zooms to the bounds and the loop's design band (not the plant templates)
    finite = np.concatenate([np.r_[np.ravel(b.lo_db), np.ravel(b.hi_db)] for b in bs.bounds])
    finite = finite[np.isfinite(finite)]
    band = 20 * np.log10(np.abs(L))
    assert yl[0] <= min(finite.min(), band.min()) and yl[1] >= max(finite.max(), band.max())
    assert yl[1] - yl[0] <= 1.3 * (max(finite.max(), band.max()) - min(finite.min(), band.min(), -30)) + 20
    assert yl[0] > ts.mag_db.min()           # the 100 rad/s template (about -80 dB) lies below the zoom
    # without a loop, the templates are held
    yl2 = qp.plot_nichols(ts, bs).get_ylim()
    assert yl2[0] <= ts.mag_db.min() and yl2[1] >= finite.max()
    crit = one(ax, "qft-critical")
    assert list(crit.get_xdata()) == [-180.0] and list(crit.get_ydata()) == [0.0]
    assert len(by_gid(ax, "qft-mcontour:")) == len(qp.DEFAULT_M_CONTOURS_DB)
    assert ax.get_title() == "Example 2"
    p = qp.save_figure(ax.figure, tmp_path / "ex2_nichols.png", dpi=40)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_nichols_wide_phase_and_limits(ex2):
    ts, bs = ex2["ts"], ex2["bs"]
    G = ex2["G"] * control.tf([1], [1 / 3, 1]) ** 3  # extra lag: the loop goes below -360 deg
    ax = qp.plot_nichols(ts, bs, G, m_contours=[3.0, -6.0])
    xl = ax.get_xlim()
    assert xl[0] <= -450 and xl[1] == 0.0
    assert list(one(ax, "qft-critical").get_xdata()) == [-180.0]
    # bounds were repeated into the widened window
    v = vertices(one(ax, "qft-bound-lower:0.1"))
    assert v[:, 0].min() <= xl[0] + 1e-9
    ax = qp.plot_nichols(bounds=bs, controller=G, phase_range=(-720, 0), mag_range=(-60, 60), m_contours=False)
    assert ax.get_xlim() == (-720.0, 0.0) and ax.get_ylim() == (-60.0, 60.0)
    assert list(one(ax, "qft-critical").get_xdata()) == [-540.0, -180.0]
    assert not by_gid(ax, "qft-template:") and not by_gid(ax, "qft-mcontour")


def test_m_contours_are_iso_lines():
    ax = qp.plot_nichols(m_contours=[-6.0, 0.0, 3.0], phase_range=(-360, 0), mag_range=(-40, 40))
    for m in (-6.0, 0.0, 3.0):
        v = vertices(one(ax, f"qft-mcontour:{m:g}"))
        L = 10 ** (v[:, 1] / 20) * np.exp(1j * np.radians(v[:, 0]))
        assert np.allclose(20 * np.log10(np.abs(L / (1 + L))), m, atol=1e-6)


def test_nichols_input_errors(ex2):
    with pytest.raises(InputError):
        qp.plot_nichols(controller=ex2["G"])
    with pytest.raises(InputError):
        qp.plot_nichols(ex2["ts"], phase_range=(0, -360))
    with pytest.raises(InputError):
        qp.plot_nichols(ex2["ts"], mag_range=(np.inf, 0))
    with pytest.raises(InputError):
        qp.plot_nichols(ex2["bs"])
    with pytest.raises(InputError):
        qp.plot_bounds(ex2["bs"], omega=[2.0])
    with pytest.raises(InputError):
        qp.plot_bounds(ex2["bs"], colors=["r", "g"])
    with pytest.raises(InputError):
        qp.plot_templates(ex2["bs"])


# ----------------------------------------------------------------------------- templates
def test_templates_points_and_active(ex2):
    ts = ex2["ts"]
    ax = qp.plot_templates(ts, omega=[1.0, 100.0], colors="viridis")
    pts = one(ax, "qft-template:1").get_offsets()
    assert len(pts) == ts.n_plants - 1
    nom = one(ax, "qft-template-nominal:1").get_offsets()[0]
    i = ts.index_of(1.0)
    assert np.allclose(nom, [ts.phase_deg[i, ts.nominal_index], ts.mag_db[i, ts.nominal_index]])
    assert not by_gid(ax, "qft-template:0.1")
    assert [t.get_text() for t in by_gid(ax, "qft-template-label")] == ["1", "100"]
    # a reduction mask (as TemplateSet.reduced() sets it; built by hand here to stay fast)
    mask = np.zeros(ts.values.shape, dtype=bool)
    mask[:, ::3] = True
    red = dataclasses.replace(ts, active=mask)
    ax = qp.plot_templates(red, omega=[15.0], annotate=False)
    j = red.index_of(15.0)
    n_active = int(red.active[j].sum())
    assert len(one(ax, "qft-template:15").get_offsets()) == n_active - 1
    faint = one(ax, "qft-template-inactive:15")
    assert len(faint.get_offsets()) == red.n_plants - n_active
    assert faint.get_alpha() < 1 and not by_gid(ax, "qft-template-label")


def test_frequency_colors():
    c = qp.frequency_colors(np.arange(1.0, 13.0))  # > 10 frequencies: sequential colormap
    assert len(set(c.values())) == 12
    c = qp.frequency_colors([1.0, 2.0], {2.0: "k"})
    assert c[2.0] == (0.0, 0.0, 0.0, 1.0)
    with pytest.raises(InputError):
        qp.frequency_colors([1.0], {3.0: "k"})
    with pytest.raises(InputError):
        qp.frequency_colors([1.0], "not-a-colour")


# ----------------------------------------------------------------------------- Bode / step
def test_closed_loop_bode_with_models(ex2, tmp_path):
    ts, G, F, tr = ex2["ts"], ex2["G"], ex2["F"], ex2["tracking"]
    ax = qp.plot_closed_loop_bode(ts, G, tr, F)
    fam = one(ax, "qft-family")
    assert isinstance(fam, LineCollection) and len(fam.get_segments()) == ts.n_plants
    seg = fam.get_segments()[7]
    w = seg[:, 0]
    P = ts.models.freqresp(w)[:, 7]
    L = np.asarray(G(1j * w)).ravel() * P
    T = np.asarray(F(1j * w)).ravel() * L / (1 + L)
    assert np.allclose(seg[:, 1], 20 * np.log10(np.abs(T)))
    tl, tu = tr.tolerances(w)
    assert np.allclose(one(ax, "qft-tolerance-lower").get_ydata(), 20 * np.log10(tl))
    assert np.allclose(one(ax, "qft-tolerance-upper").get_ydata(), 20 * np.log10(tu))
    assert ax.get_xscale() == "log" and np.isclose(w[0], 0.01) and np.isclose(w[-1], 1000.0)
    assert np.all(np.isfinite(ax.get_ylim()))
    # with this prefilter the family lies within the tolerances over the tracking band
    band = (w >= 0.1) & (w <= 15)
    ydb = np.stack([s[:, 1] for s in fam.get_segments()], axis=1)
    assert ydb.shape == (w.size, ts.n_plants)
    assert np.all(ydb[band] <= 20 * np.log10(tu[band])[:, None] + 0.01)
    assert np.all(ydb[band] >= 20 * np.log10(tl[band])[:, None] - 0.01)
    qp.save_figure(ax, tmp_path / "ex2_bode.png", dpi=40)
    assert (tmp_path / "ex2_bode.png").stat().st_size > 0


def test_closed_loop_bode_fallbacks(ex2):
    ts, G, tr = ex2["ts"], ex2["G"], ex2["tracking"]
    # no rational models: the templates' plant at their parameter points
    no_models = dataclasses.replace(ts, models=None)
    ax = qp.plot_closed_loop_bode(no_models, G, tr, omega=np.logspace(-1, 2, 50))
    segs = one(ax, "qft-family").get_segments()
    assert len(segs) == ts.n_plants
    ref = qft.TemplateSet.from_plant(ex2["plant"], [0.1, 100.0], points=10)
    for k in (0, 55, 99):
        L = np.asarray(G(1j * 100.0)).ravel() * ref.values[1, k]
        assert np.isclose(segs[k][-1, 1], 20 * np.log10(abs(L / (1 + L))))
    # frequency-response data only: markers at the design frequencies
    frd = qft.TemplateSet.from_frd(ts.omega, ts.values, ts.nominal_index)
    ax = qp.plot_closed_loop_bode(frd, G, tr)
    fam = one(ax, "qft-family")
    assert fam.get_linestyle() == "None" and len(fam.get_xdata()) == ts.n_omega * ts.n_plants
    assert set(np.round(fam.get_xdata(), 9)) == set(np.round(ts.omega, 9))
    with pytest.raises(InputError):
        qp.plot_closed_loop_bode(ts, G, qft.RobustStability(1.2))


def test_step_family():
    t = np.linspace(0, 5, 60)
    y = 1 - np.exp(-np.outer([1.0, 2.0, 3.0], t))  # (n_plants, n_t): transposed automatically
    ax = qp.plot_step_family(t, y, lower=1 - np.exp(-0.5 * t), upper=1 - np.exp(-4 * t))
    segs = one(ax, "qft-family").get_segments()
    assert len(segs) == 3 and np.allclose(segs[1][:, 1], y[1])
    assert np.allclose(one(ax, "qft-tolerance-upper").get_ydata(), 1 - np.exp(-4 * t))
    assert ax.get_xlim() == (0.0, 5.0)
    with pytest.raises(InputError):
        qp.plot_step_family(t, np.zeros((4, 7)))
    with pytest.raises(InputError):
        qp.plot_step_family(t, y, lower=np.zeros(3))


def test_draws_on_given_axes(ex2):
    fig, axes = plt.subplots(1, 2)
    out = qp.plot_bounds(ex2["bs"], ax=axes[1], legend=False)
    assert out.ax is axes[1] and axes[1].get_legend() is None and not axes[0].collections
    assert isinstance(out, qp.QFTPlot) and out.figure is fig
    # the plot's artists are exactly the bound artists it added, grouped by role
    bound_artists = [a for a in axes[1].get_children() if str(a.get_gid()).startswith("qft-bound")]
    assert sorted(map(id, bound_artists)) == sorted(id(a) for k, v in out.artists.items()
                                                    if k.startswith("bound") for a in v)
    assert "bound-robust_stability" in out.artists or any(k.startswith("bound-") for k in out.artists)
    # a second call on the same Axes reports only what it added
    more = qp.plot_templates(ex2["ts"], ax=out)              # a QFTPlot is accepted as ax
    assert more.ax is axes[1] and not any(k.startswith("bound") for k in more.artists)
    assert len(more.artists["template"]) >= 1
    assert out.get_xlim() == axes[1].get_xlim()                # it answers Axes calls itself
    with pytest.raises(InputError):
        qp.plot_bounds(ex2["bs"], ax="not an axes")


def test_import_does_not_touch_matplotlib():
    code = ("import sys, qftopt; assert 'matplotlib' not in sys.modules, 'qftopt imports matplotlib';"
            "import qftopt.plotting; assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_nichols_frequency_labels_do_not_overlap(ex2):
    """Loop and template labels of Example 2 (five frequencies, clustered templates) end up apart."""
    p = qp.plot_nichols(ex2["ts"], ex2["bs"], ex2["G"])
    renderer = p.figure.canvas.get_renderer()
    labels = p.artists["loop-label"] + p.artists["template-label"]
    assert len(labels) == 2 * ex2["ts"].n_omega
    boxes = [t.get_window_extent(renderer) for t in labels]
    clashes = [(labels[i].get_text(), labels[j].get_text()) for i in range(len(boxes))
               for j in range(i + 1, len(boxes)) if boxes[i].overlaps(boxes[j])]
    assert not clashes
    frame = p.ax.get_window_extent(renderer)
    assert all(frame.x0 <= b.x0 and b.x1 <= frame.x1 for b in boxes)


def test_new_figure_keeps_its_outside_legend(ex2, tmp_path):
    p = ex2["bs"].plot()                            # BoundSet.plot: the full chart, templates and M-contours
    assert p.artists["template"] and p.artists["mcontour"]
    p.figure.savefig(tmp_path / "b.png")            # no bbox_inches="tight": the layout must hold the legend
    renderer = p.figure.canvas.get_renderer()
    assert p.ax.get_legend().get_window_extent(renderer).x1 <= p.figure.bbox.x1 + 0.5
