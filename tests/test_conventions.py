"""Ecosystem conventions: compact reprs, verified designs read as a success."""
from __future__ import annotations

import qftopt as qft

from problems import EXAMPLES


def test_reprs_are_compact_and_informative():
    pr = qft.load_problem(EXAMPLES / "benchmark_ex2.toml")
    r = repr(pr.templates)
    assert len(r) < 300 and "100 plants x 5 frequencies" in r and "['k', 'a']" in r
    b = repr(qft.compute_bounds(pr.templates, pr.specs))
    assert len(b) < 300 and "5 frequencies" in b and "robust_stability" in b and "feasible=True" in b


def test_a_verified_design_reads_as_a_success():
    p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    res = qft.synthesize(ts, [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])],
                         qft.ControllerStructure(1, 1))
    assert res.success and res.verification.success
    assert res.status in (qft.Status.OPTIMAL, qft.Status.VERIFIED)
    assert res.status.value in ("optimal", "verified")
