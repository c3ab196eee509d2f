"""Every result object: a readable repr (short, bulky fields summarized), to_dict() that json can write,
and .plot() drawing on a given Axes and returning a QFTPlot of what it drew."""
from __future__ import annotations

import json

import control
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import qftopt as qft  # noqa: E402
from qftopt import plotting  # noqa: E402
from qftopt.fjr import FJRParameters  # noqa: E402
from qftopt.fjr.floor import FloorCurve, FloorResult, PeakInputResult  # noqa: E402
from qftopt.fjr.front import EffortFront, EffortPrefilterResult  # noqa: E402
from qftopt.prefilter.reference import ReferenceSignal, reference_prefilter  # noqa: E402
import importlib  # noqa: E402

MonteCarloResult = importlib.import_module("qftopt.fjr.simulate").MonteCarloResult

REPR_MAX = 400


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def _check(obj, *plot_args, **plot_kwargs):
    text = repr(obj)
    assert len(text) <= REPR_MAX and "\n" not in text, text[:200]
    json.dumps(qft.io.to_jsonable(obj.to_dict()), allow_nan=False)     # the documented JSON encoding
    fig, axes = plt.subplots(1, 2)
    out = obj.plot(*plot_args, ax=axes[1], **plot_kwargs)
    assert isinstance(out, plotting.QFTPlot) and out.ax is axes[1] and not axes[0].get_children()[:0]
    assert sum(len(v) for v in out.artists.values()) >= 1 and not axes[0].lines
    return out


@pytest.fixture(scope="module")
def small():
    p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 2), "a": (1, 2)})
    ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 5.0], points=3)
    spec = qft.Tracking(control.tf([4.0], [1, 3, 4]), control.tf([9.0], [1, 3.6, 9]), omega=[0.1, 1.0, 5.0])
    G = control.tf([20.0, 20.0], [0.01, 1.0])
    return ts, spec, G


def test_core_results(small):
    ts, spec, G = small
    bounds = qft.compute_bounds(ts, [qft.RobustStability(1.3), spec])
    _check(ts)
    _check(bounds)
    res = qft.synthesize(ts, [qft.RobustStability(1.3)], qft.ControllerStructure(1, 1))
    _check(res)
    _check(res.verification)


def test_prefilter_results(small):
    ts, spec, G = small
    pre = qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(1, 3))
    assert pre.success
    out = _check(pre)
    assert "prefilter" in out.ax.get_title()
    plants = [control.tf([k], [1.0, 1.0, 0.0]) for k in (1.0, 2.0)]
    ref = reference_prefilter(plants, control.tf([10.0, 10.0], [0.05, 1.0]), 0.05,
                              reference=ReferenceSignal(1.0, 0.0), t_final=5.0, from_time=1.0)
    out = _check(ref)
    fam = out.artists["family"][0].get_segments()
    # the plotted error is |r - y| of both plants, within e_max after from_time (up to the decimation)
    assert len(fam) == 2 and max(np.max(s[s[:, 0] >= 1.0, 1]) for s in fam) <= 0.05 * (1 + 1e-9)
    _check(ref, signal="input")
    assert ref.signals["y"].shape == (2, ref.signals["t"].size)


def test_fjr_results():
    t = np.linspace(0.0, 5.0, 5001)
    u = np.sin(8 * t[:-1])
    fr = FloorResult("optimal", True, "ok", 0.1, 1.0, t, u, 0.099, 1.0, 0.1, 2, 10, 0.5, 1.0)
    out = _check(fr)
    assert out.ax.get_title().endswith("peak 1 N m")
    pk = PeakInputResult("optimal", True, "ok", 1.0, u, t, np.zeros((4, t.size)), 1, 0.1)
    _check(pk)
    curve = FloorCurve((fr, FloorResult("optimal", True, "ok", 0.5, 0.1, t, u / 10, 0.5, 0.1, 0.5, 1, 5, 0.1, 0.2)),
                       -1.4, 0.04, 0.01, 1.0)
    _check(curve, [{"name": "QFT (F3)", "e_inf": 0.323, "u_inf": 1e4, "kind": "paper"}])
    pt = EffortPrefilterResult(True, qft.Status.OPTIMAL, "ok", "F_auto", 0.2, control.tf([1], [1, 1]),
                               control.tf([1], [0.1, 1]), 1.5, 0.2, 1.3, 1.2, (1.0, 2.0))
    front = EffortFront((pt,), 1.0)
    _check(front, curve)
    m = {"e2": 0.1, "e_inf": 0.05, "u_inf": 3.0}
    mc = MonteCarloResult((FJRParameters(),) * 3, (m, {**m, "e_inf": 0.07}, m), {**m, "e_inf": 0.07},
                          {"e_inf": FJRParameters()}, m)
    out = _check(mc)
    assert "worst e_inf = 0.07" in out.ax.get_title()
    assert mc.to_dict()["runs"][1]["e_inf"] == 0.07
