"""Order sweeps (qftopt.sweep): monotone along nested structures, every executor path (thread pool,
process pool, Dask LocalCluster), resume after an interruption, fast infeasible answers with a
reason, and every verified row re-verified independently."""
from __future__ import annotations

import concurrent.futures as cf
import json
import math

import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import InputError
from qftopt.sweep import SweepPoint, chains, pad, parse_orders


@pytest.fixture(scope="module")
def ex2():
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    return pr.templates, list(pr.specs)


def _small():
    p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    return ts, [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])]


def test_parse_orders_chains_and_pad():
    assert parse_orders("0/1..4/5") == [(z, p) for p in range(1, 6) for z in range(0, 5) if z <= p]
    assert chains([(0, 1), (1, 2), (1, 1), (2, 3), (2, 2)]) == [[(1, 1), (2, 2)], [(0, 1), (1, 2), (2, 3)]]
    for bad, what in (("2/1", "improper"), ("a/b", "Z/P"), ("", "no structure")):
        with pytest.raises(InputError, match=what):
            parse_orders(bad)
    c = pad({"num": [3.0, 6.0], "den": [1.0, 4.0, 3.0]}, 2, 7.0)
    w = np.logspace(-2, 3, 50)
    np.testing.assert_allclose(np.polyval(c["num"], 1j * w) / np.polyval(c["den"], 1j * w),
                               np.polyval([3.0, 6.0], 1j * w) / np.polyval([1.0, 4.0, 3.0], 1j * w), rtol=1e-12)


@pytest.mark.slow
def test_monotone_along_nested_structures_on_example2_and_every_row_verified(ex2):
    """Within a relative degree, a larger structure starts from the smaller one's design padded with a
    cancelling pair: k_hf never rises along 1/1 -> 2/2 -> 3/3 and 0/1 -> 1/2 -> 2/3. Every verified row
    is re-verified here with qft.verify (the whole axis, the plant box)."""
    ts, specs = ex2
    with cf.ThreadPoolExecutor(2) as ex:
        r = qft.order_sweep(ts, specs, "1/1,2/2,3/3,0/1,1/2,2/3", executor=ex, limit_poles=0)
    assert [p.label for p in r.points] == ["1/1", "2/2", "3/3", "0/1", "1/2", "2/3"]
    for chain in (["1/1", "2/2", "3/3"], ["1/2", "2/3"]):
        pts = [r.point(*map(int, c.split("/"))) for c in chain]
        assert all(p.success and np.isfinite(p.hf_gain) for p in pts)
        # monotone at the effective relative degree: a higher one first, then k_hf
        k = [p.rank() for p in pts]
        assert all(b[0] < a[0] or (b[0] == a[0] and b[1] <= a[1] * (1 + 1e-9)) for a, b in zip(k, k[1:])), (chain, k)
    assert r.point(2, 2).warm_from == "1/1" and r.point(2, 3).warm_from == "1/2"
    assert r.point(1, 1).source == "cold" and r.point(2, 2).source in ("cold", "warm", "inherited")
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    for p in r.points:
        if p.success:
            v = qft.verify(pr.plant, specs, p.tf(), design_omega=pr.omega)
            assert v.success and v.stable, (p.label, v.message)
            assert p.controller["den"] and len(p.controller["den"]) - 1 == p.effective_structure[1]
            assert len(p.controller["num"]) - 1 == p.effective_structure[0]
    bad = r.point(0, 1)             # no proof: the search found nothing (tracking violated by ~28 dB)
    assert not bad.success and bad.status == "not_found" and "violated by" in bad.message
    assert bad.evidence["least_violation_db"] > 20 and bad.evidence["binding"][0]["kind"] == "tracking"
    d = r.to_dict()
    assert len(d["points"]) == 6 and d["points"][0]["zeros"] == 1
    # each point carries its design's warnings, and they survive the JSON round trip of the store
    one = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1), raise_on_failure=False)
    assert r.point(1, 1).warnings == tuple(one.warnings)
    assert all(SweepPoint.from_dict(q).warnings == p.warnings for q, p in zip(d["points"], r.points))
    assert "| 2/3 |" in r.to_markdown()


def test_process_pool_and_dask_local_cluster_give_the_same_points():
    distributed = pytest.importorskip("distributed")
    ts, specs = _small()
    orders = "0/1,1/1,1/2,2/2"
    with cf.ThreadPoolExecutor(1) as ex:
        ref = qft.order_sweep(ts, specs, orders, executor=ex, limit_poles=0)
    pool = qft.order_sweep(ts, specs, orders, executor=cf.ProcessPoolExecutor(2), limit_poles=0)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as lc, \
            distributed.Client(lc) as client:
        dk = qft.order_sweep(ts, specs, orders, executor=client, limit_poles=0)
    assert dk.workers == 2
    for a, b, c in zip(ref.points, pool.points, dk.points):
        assert a.label == b.label == c.label and a.success == b.success == c.success
        if a.success:
            assert math.isclose(a.hf_gain, b.hf_gain, rel_tol=1e-6) and math.isclose(a.hf_gain, c.hf_gain, rel_tol=1e-6)


def test_resume_after_an_interruption(tmp_path):
    ts, specs = _small()
    store = tmp_path / "sweep.jsonl"
    orders = "0/1,1/1,1/2,2/2"

    def stop_after_two(pt, done, total):
        if done == 2:
            raise KeyboardInterrupt

    with cf.ThreadPoolExecutor(1) as ex, pytest.raises(KeyboardInterrupt):
        qft.order_sweep(ts, specs, orders, executor=ex, store=store, progress=stop_after_two, limit_poles=0)
    kept = [json.loads(l) for l in store.read_text().splitlines()]
    assert len(kept) == 2
    computed = []
    with cf.ThreadPoolExecutor(1) as ex:
        r = qft.order_sweep(ts, specs, orders, executor=ex, store=store, limit_poles=0,
                            progress=lambda pt, d, n: computed.append(pt.label))
    done_before = {f"{k['point']['zeros']}/{k['point']['poles']}" for k in kept}
    assert set(computed) == {p.label for p in r.points} - done_before      # only what was missing
    assert len(store.read_text().splitlines()) == 4
    # another problem does not reuse the stored points
    other = [qft.RobustStability(1.25), qft.Sensitivity(0.5, omega=[0.5])]
    computed.clear()
    with cf.ThreadPoolExecutor(1) as ex:
        qft.order_sweep(ts, other, "1/1", executor=ex, store=store, limit_poles=0,
                        progress=lambda pt, d, n: computed.append(pt.label))
    assert computed == ["1/1"]


def test_inherited_point_is_the_padded_predecessor():
    """When the larger structure's own synthesis is no better, its row is the predecessor's controller
    with a cancelling pair (status inherited), so the chain stays monotone."""
    from qftopt.sweep import design_point

    ts, specs = _small()
    # the selection, unit-tested: the predecessor is a verified 1/1 controller (no pair to add) with a
    # k_hf no synthesis can beat (on this problem 2/2 and 2/3 are reduced to 1/2 and 1/3, which outrank
    # any relative-degree-0 predecessor, so the chain is 1/1 -> 1/1 here)
    small = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1))
    c = {"num": list(small.controller.num[0][0]), "den": list(small.controller.den[0][0])}
    padded = pad(c, 0, 10.0)
    warm = {**padded, "warm_num": padded["num"], "warm_den": padded["den"], "hf_gain": small.hf_gain * 1e-6,
            "crossover": small.crossover, "worst_margin_db": -0.01, "prefilter": None, "effective": (1, 1)}
    pt = design_point(ts, specs, 1, 1, "ipopt", None, warm, "1/1", None)
    assert isinstance(pt, SweepPoint) and pt.status == "inherited" and pt.success and pt.source == "inherited"
    assert pt.hf_gain == warm["hf_gain"] and pt.controller["num"] == warm["num"]
    # the cold and the warm-started syntheses both ran (the cold one did not beat the predecessor)
    assert pt.effective_structure == (1, 1) and pt.message.count("k_hf") == 2, pt.message


def test_a_structure_that_synthesize_verifies_is_verified_by_the_sweep():
    """The sweep runs each structure's own synthesis with the same options (no fallback=False, no warm
    start alone): every structure qft.synthesize verifies is verified, at least as good (effective
    relative degree first, then k_hf)."""
    ts, specs = _small()
    orders = [(0, 1), (1, 1), (1, 2), (2, 2)]
    with cf.ThreadPoolExecutor(2) as ex:
        r = qft.order_sweep(ts, specs, orders, executor=ex, limit_poles=0)
    for z, p in orders:
        res = qft.synthesize(ts, specs, qft.ControllerStructure(z, p), raise_on_failure=False)
        pt = r.point(z, p)
        if res.success:
            assert pt.success, (pt.label, pt.status, pt.message)
            mine = (-res.relative_degree, res.hf_gain)
            assert pt.rank()[0] < mine[0] or (pt.rank()[0] == mine[0] and pt.hf_gain <= res.hf_gain * (1 + 1e-9))
    # monotone along the chains 1/1 -> 2/2 and 0/1 -> 1/2 (effective relative degree first, then k_hf)
    for a, b in (((1, 1), (2, 2)), ((0, 1), (1, 2))):
        pa, pb = r.point(*a), r.point(*b)
        if pa.success:
            assert pb.success and pb.warm_from == pa.label
            assert pb.rank()[0] < pa.rank()[0] or pb.rank()[1] <= pa.rank()[1] * (1 + 1e-9), (pa, pb)


def _examples_quick():
    out = []
    for name, orders in (("benchmark_ex2.toml", "0/1,1/1,1/2,2/2,2/3"), ("operating_points.toml", "0/1,1/1,1/2,2/2"),
                         ("random_three_param.toml", "0/1,1/1,1/2"), ("unstable_nmp_delay.toml", "1/2,2/2,2/3")):
        out.append(pytest.param(name, orders, marks=pytest.mark.slow, id=name))
    return out


@pytest.mark.parametrize("name, orders", _examples_quick())
def test_sweep_finds_every_structure_that_synthesize_verifies_on_the_shipped_examples(name, orders):
    pr = qft.load_problem(qft.examples.path(name))
    syn = dict(pr.synthesis or {})
    backend, options = syn.get("backend", "ipopt"), dict(syn.get("options") or {})
    with cf.ThreadPoolExecutor(2) as ex:
        r = qft.order_sweep(pr.templates, pr.specs, orders, executor=ex, backend=backend, options=options or None,
                            limit_poles=0)
    for pt in r.points:
        res = qft.synthesize(pr.templates, pr.specs, qft.ControllerStructure(pt.zeros, pt.poles), backend=backend,
                             options=options or None, raise_on_failure=False)
        if res.success:
            assert pt.success, (name, pt.label, pt.status, pt.message)
            assert pt.rank()[0] < -res.relative_degree or pt.hf_gain <= res.hf_gain * (1 + 1e-9), (name, pt.label)
        if pt.status == "infeasible":
            assert res.proof and pt.evidence["proof"] == res.proof


def test_not_found_point_carries_the_search_evidence_and_infeasible_one_its_proof():
    """P = k/(s+1): |S| <= 0.001 at 1 rad/s with |T| <= 1.2 is beyond a 0/1 controller (the search misses by
    8.6 dB) but no early check proves it: ``not_found``. |T| <= 0.4 with |S| <= 0.5 at 1 rad/s is impossible
    at that frequency (|S| + |T| >= |S + T| = 1): ``infeasible``, with the proof."""
    p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)}, nominal={"k": 1})
    ts = qft.TemplateSet.from_plant(p, [1.0, 10.0], points=3)
    hard = [qft.RobustStability(1.2), qft.Sensitivity(0.001, omega=[1.0])]
    impossible = [qft.RobustStability(0.4), qft.Sensitivity(0.5, omega=[1.0])]
    with cf.ThreadPoolExecutor(1) as ex:
        nf = qft.order_sweep(ts, hard, "0/1", executor=ex, limit_poles=0).point(0, 1)
        inf = qft.order_sweep(ts, impossible, "0/1", executor=ex, limit_poles=0).point(0, 1)
    assert not nf.success and nf.status == "not_found"
    e = nf.evidence
    assert "proof" not in e and e["least_violation_db"] > 1.0 and e["synthesis_status"] == "infeasible"
    assert e["binding"][0]["kind"] in ("sensitivity", "robust_stability") and e["binding"][0]["omega"] > 0
    assert e["searched"]["starts"] > 0 and e["searched"]["solves"] > 0
    assert "least violation" in qft.order_sweep.__globals__["SweepResult"]((nf,)).to_markdown()
    assert not inf.success and inf.status == "infeasible"
    assert inf.evidence["proof"] == "specs" and inf.evidence["binding"][0]["omega"] == 1.0
    assert SweepPoint.from_dict(json.loads(json.dumps(inf.to_dict()))).evidence == inf.evidence


def test_sweep_cli_resumes_and_writes_json_markdown_and_chart(tmp_path):
    from qftopt.cli import main

    problem = tmp_path / "servo.toml"
    problem.write_text('[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [1, 4] }\nnominal = { k = 1 }\n'
                       'sampling = { method = "grid", points = 4 }\n[design]\nfrequencies = [0.5, 2, 10]\n'
                       '[[specs]]\nkind = "robust_stability"\nbound = 1.3\n'
                       '[[specs]]\nkind = "sensitivity"\nbound = 0.5\nfrequencies = [0.5]\n')
    out, md, png, store = (tmp_path / n for n in ("s.json", "s.md", "s.png", "s.jsonl"))
    args = ["sweep", str(problem), "--orders", "0/1..1/2", "--jobs", "1", "--limit", "0", "--json", str(out),
            "--markdown", str(md), "--plot", str(png), "--store", str(store)]
    assert main(args) == 0
    d = json.loads(out.read_text())
    assert [(p["zeros"], p["poles"]) for p in d["points"]] == [(0, 1), (1, 1), (0, 2), (1, 2)]
    assert "| 1/1 |" in md.read_text() and png.stat().st_size > 1000
    n = len(store.read_text().splitlines())
    assert main(args) == 0 and len(store.read_text().splitlines()) == n      # resumed: nothing recomputed
    assert main(["sweep", str(problem), "--orders", "2/1"]) == 2


def test_pareto_chart_has_both_panels_and_the_asymptote():
    import matplotlib

    matplotlib.use("Agg")
    from qftopt.sweep import SweepResult

    pts = (SweepPoint(0, 1, False, "not_found", math.nan, math.nan, math.nan, None, None, None, 0.1, "why"),
           SweepPoint(1, 2, True, "optimal", 1e3, 60.0, 5.0, -0.01, None, None, 1.0),
           SweepPoint(2, 3, True, "optimal", 1e2, 40.0, 4.0, -0.01, None, None, 1.0, "", "1/2"))
    r = SweepResult(pts, ({"relative_degree": 1, "n_poles": 10, "success": True, "hf_gain_db": 30.0,
                           "start": "2/3"},))
    a0, a1 = r.plot()
    assert {l.get_gid() for l in a0.get_lines()} == {"qft-sweep:r1", "qft-asymptote:r1"}
    assert a1.get_yscale() == "log" and "crossover" in a1.get_ylabel()
    assert [l.get_gid() for l in a1.get_lines()] == ["qft-sweep:r1"]
    np.testing.assert_allclose(a1.get_lines()[0].get_ydata(), [5.0, 4.0])
    with pytest.raises(InputError, match="quantity"):
        qft.plotting.plot_order_sweep([], quantity="noise")


def test_pareto_chart_compares_k_hf_at_the_effective_relative_degree():
    """A 2/2 design that is the 1/2 structure (a zero removed) joins the relative-degree-1 series, ringed and
    labelled "2/2 = 1/2"; a proved-infeasible point is drawn apart from a not-found one."""
    import matplotlib

    matplotlib.use("Agg")
    from qftopt.sweep import SweepResult

    pts = (SweepPoint(1, 1, True, "verified", 10.0, 20.0, 1.0, -0.01, None, None, 1.0),
           SweepPoint(1, 2, True, "verified", 1e3, 60.0, 1.0, -0.01, None, None, 1.0),
           SweepPoint(2, 2, True, "verified", 900.0, 59.1, 1.0, -0.01, None, None, 1.0, effective_zeros=1,
                      effective_poles=2),
           SweepPoint(0, 1, False, "infeasible", math.nan, math.nan, math.nan, None, None, None, 0.1, "proof"),
           SweepPoint(0, 2, False, "not_found", math.nan, math.nan, math.nan, None, None, None, 0.1, "none"))
    a0, _ = SweepResult(pts).plot()
    lines = {l.get_gid(): l for l in a0.get_lines()}
    assert set(lines) == {"qft-sweep:r0", "qft-sweep:r1"}
    np.testing.assert_allclose(lines["qft-sweep:r0"].get_ydata(), [20.0])      # 2/2 is not in the r0 series
    np.testing.assert_allclose(lines["qft-sweep:r1"].get_ydata(), [60.0, 59.1])
    gids = {c.get_gid() for c in a0.collections}
    assert {"qft-sweep-reduced:r1", "qft-sweep-infeasible", "qft-sweep-failed"} <= gids
    assert "2/2 = 1/2" in [t.get_text() for t in a0.texts]
    d = pts[2].to_dict()
    assert (d["effective_zeros"], d["effective_poles"], d["effective_relative_degree"]) == (1, 2, 1)
    assert "| 2/2 | verified | 1/2 (1) |" in SweepResult(pts).to_markdown()
