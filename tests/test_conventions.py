"""Ecosystem conventions: compact reprs, verified designs read as a success."""
from __future__ import annotations

import qftopt as qft


def test_reprs_are_compact_and_informative():
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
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


def test_library_code_never_prints_by_default():
    """Progress goes through callbacks: no library function defaults to print."""
    import ast
    from pathlib import Path

    root = Path(qft.__file__).resolve().parent
    offenders = []
    for f in root.rglob("*.py"):
        if f.name in ("cli.py", "__main__.py"):
            continue
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print":
                offenders.append(f"{f.name}:{node.lineno} print()")
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for d in node.args.defaults + node.args.kw_defaults:
                    if isinstance(d, ast.Name) and d.id == "print":
                        offenders.append(f"{f.name}:{node.lineno} {node.name}(... = print)")
    assert not offenders, offenders
