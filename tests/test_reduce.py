"""A structure in disguise (qftopt.synthesis.reduce): a controller root parked on the upper bound of the
root search range that the loop does not need is reported as the lower structure it is, verified again,
and its k_hf (at its own relative degree) does not depend on where the search range ends."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.controllers import ControllerStructure
from qftopt.synthesis import reduce as red
from qftopt.synthesis.settings import Settings


def _lag_problem():
    """P = k/(s+1), k in [1, 2]; |S| <= 0.1 at 0.1 rad/s and |T| <= 1.3: the best loop rolls off (relative
    degree 1). Asked for 2/2, IPOPT parks one zero on the top of the root range: measured, the zero sits at
    100 rad/s with root_range (0.01, 10) and at 1000 rad/s with (0.01, 100), k_hf -64.25 and -84.24 dB,
    crossover 0.14600 and 0.14602 rad/s: the same loop, k_hf 20 dB apart."""
    p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)}, nominal={"k": 1})
    ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=4)
    return p, ts, [qft.RobustStability(1.3), qft.Sensitivity(0.1, omega=[0.1])]


@pytest.fixture(scope="module")
def lag_designs():
    p, ts, specs = _lag_problem()
    ranges = ((0.01, 10.0), (0.01, 100.0))
    return p, ts, specs, {rr: qft.synthesize(ts, specs, ControllerStructure(2, 2), options={"root_range": rr})
                          for rr in ranges}


def test_remove_root_keeps_the_low_frequency_loop_and_lowers_the_structure():
    st = ControllerStructure(3, 3, complex_pairs=True)          # real zero, zero pair, real pole, pole pair
    x = np.array([np.log(2.0), np.log(3.0), np.log(500.0), 0.4, np.log(0.5), np.log(7.0), 0.3])
    assert [f[:2] for f in red.parked_roots(st, x, 500.0)] == [("zero", 2)]
    low, xl, rem = red.remove_root(st, x, ("zero", 2, True))
    assert (low.zeros, low.poles, low.zero_pairs, low.pole_pairs) == (1, 3, 0, 1) and low.relative_degree == 2
    assert rem.pair and math.isclose(rem.constant, 500.0 ** 2) and math.isclose(rem.damping, 0.4)
    G, Gl = st.to_tf(x), low.to_tf(xl)
    assert math.isclose(control.dcgain(G), control.dcgain(Gl), rel_tol=1e-12)
    w = np.array([0.01, 0.1, 1.0])                                 # far below the removed pair: the same loop
    np.testing.assert_allclose(Gl(1j * w), G(1j * w), rtol=3e-3)   # 2 zeta w / 500 = 1.6e-3 at 1 rad/s
    assert math.isclose(low.hf_gain(xl), st.hf_gain(x) * 500.0 ** 2, rel_tol=1e-12)
    lowp, xp, remp = red.remove_root(low, xl, ("pole", 2, False))   # a real pole: the gain divided by it
    assert lowp.label == "1/2" and math.isclose(lowp.hf_gain(xp), low.hf_gain(xl) / 0.5) and remp.kind == "pole"
    assert not red._removable(st, ("pole", 5, False))               # 3/2 would be improper: the pole stays


def test_widening_the_range_moved_the_zero_and_the_reduced_design_does_not_depend_on_it(lag_designs):
    p, ts, specs, res = lag_designs
    a, b = res[(0.01, 10.0)], res[(0.01, 100.0)]
    # what the search found (the original structure, recorded in the reduction): the zero on each top
    # bound, k_hf (at relative degree 0) about 20 dB apart, the same loop (crossover)
    for r, top in ((a, 100.0), (b, 1000.0)):
        assert r.success and r.reduction is not None
        assert r.reduction.original_structure.label == "2/2" and r.reduction.original_relative_degree == 0
        [z] = r.reduction.removed
        assert z.kind == "zero" and not z.pair and math.isclose(z.magnitude, top, rel_tol=1e-6)
        assert math.isclose(r.reduction.root_bound, top, rel_tol=1e-12)
    drop = 20 * math.log10(a.reduction.original_hf_gain / b.reduction.original_hf_gain)
    assert 19.0 < drop < 21.0, drop
    assert math.isclose(a.crossover, b.crossover, rel_tol=1e-3)
    # what is reported: the lower structure, verified, k_hf at its relative degree, the same under both ranges
    for r in (a, b):
        assert r.structure.label == "1/2" and r.relative_degree == 1 and r.status == qft.Status.VERIFIED
        assert r.verification.success and "reduced from the 2/2 design" in r.message
        assert len(r.controller.zeros()) == 1 and len(r.controller.poles()) == 2
        assert math.isclose(r.hf_gain, r.structure.hf_gain(r.params), rel_tol=1e-12)
        assert not any("search range" in w for w in r.warnings)
        v = qft.verify(p, specs, r.controller, design_omega=ts.omega)          # independent of the synthesis
        assert v.success and v.stable, v.message
        d = r.to_dict()
        assert d["structure"]["zeros"] == 1 and d["relative_degree"] == 1
        assert d["reduction"]["original_structure"]["zeros"] == 2 and d["reduction"]["removed"][0]["kind"] == "zero"
    assert abs(a.hf_gain_db - b.hf_gain_db) < 0.05, (a.hf_gain_db, b.hf_gain_db)
    # and it is the 1/2 structure's own design (searched directly): within 0.05 dB
    direct = qft.synthesize(ts, specs, ControllerStructure(1, 2))
    assert direct.relative_degree == 1 and abs(direct.hf_gain_db - a.hf_gain_db) < 0.05


def test_a_needed_root_stays_and_the_warning_says_why(lag_designs, monkeypatch):
    """When neither the reduced controller nor the lower structure's re-solve verifies, the design keeps
    its structure and the range warning says why the root is needed (the failed verification)."""
    p, ts, specs, _ = lag_designs
    monkeypatch.setattr(red, "_polish", lambda *a, **k: None)
    monkeypatch.setattr(red, "_verify", lambda *a, **k: qft.verify(p, [qft.Sensitivity(1e-4, omega=[0.1])],
                                                                  a[2], design_omega=ts.omega))
    r = qft.synthesize(ts, specs, ControllerStructure(2, 2), options={"root_range": (0.01, 100.0)})
    assert r.reduction is None and r.structure.label == "2/2" and r.relative_degree == 0
    [w] = [s for s in r.warnings if "search range" in s]
    assert "upper bound" in w and "it is needed" in w and "sensitivity" in w and "root_range = (0.01, 100)" in w


def test_other_objectives_and_failures_are_not_reduced():
    _, ts, specs = _lag_problem()
    s = Settings.from_options({"root_range": (0.01, 100.0)}, objective="crossover", backend="ipopt")
    res = qft.synthesize(ts, specs, ControllerStructure(2, 2), options={"root_range": (0.01, 100.0)})
    assert red.reduce_structure(res, ts, specs, s) is res
    import dataclasses

    failed = dataclasses.replace(res, success=False, status=qft.Status.VERIFICATION_FAILED)
    s_hf = Settings.from_options({"root_range": (0.01, 100.0)}, objective="hf_gain", backend="ipopt")
    assert red.reduce_structure(failed, ts, specs, s_hf) is failed
    # the options handed to the lower structure's re-solve are the synthesis' own (valid, complete)
    opts = red._options(s_hf, n_starts=0)
    assert opts["root_range"] == (0.01, 100.0) and opts["n_starts"] == 0
    assert Settings.from_options(opts, objective="hf_gain", backend="ipopt").root_range == (0.01, 100.0)


@pytest.mark.slow
def test_example2_2_2_with_a_wide_range_is_the_1_2_design():
    """Example 2, 2/2 with root_range (0.01, 100): the zero parks at 1e4 rad/s (47.84 dB at relative degree 0
    before); reported as 1/2 at the 1/2 structure's own k_hf (128.85 dB measured)."""
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    r = qft.synthesize(pr.templates, pr.specs, ControllerStructure(2, 2), options={"root_range": (0.01, 100.0)})
    assert r.structure.label == "1/2" and r.reduction is not None and r.reduction.original_structure.label == "2/2"
    direct = qft.synthesize(pr.templates, pr.specs, ControllerStructure(1, 2))
    assert r.hf_gain_db <= direct.hf_gain_db + 0.05
    v = qft.verify(pr.plant, pr.specs, r.controller, design_omega=pr.omega)
    assert v.success and v.stable
