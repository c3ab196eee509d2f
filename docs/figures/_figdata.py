"""Shared, cached computations of the documentation figures (docs/figures/*.py).

The matplotlib plot directive runs every figure script in the Sphinx process with this
folder on ``sys.path``; a script that imports this module gets the cached objects that an
earlier script of the same build computed (the FJR's LTIE templates take ~5 s).  Nothing here
is pasted data: everything is computed by qftopt, or read from the committed benchmark
results in ``benchmarks/results/*.json``.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"


def results(name: str):
    """A committed benchmark result, ``benchmarks/results/<name>.json``."""
    return json.loads((RESULTS / f"{name}.json").read_text())


@functools.cache
def example2():
    """QFT Toolbox Example 2 (``qftopt.examples.path("benchmark_ex2")``): the problem and its bounds."""
    import qftopt as qft

    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    bounds = qft.compute_bounds(pr.templates, pr.specs, phases_deg=pr.phases_deg)
    return pr, bounds


@functools.cache
def example2_design():
    """The verified 1/2 design of Example 2 and its 0/2 prefilter, synthesized by qftopt (~2 s)."""
    import qftopt as qft

    pr, _ = example2()
    res = qft.synthesize(pr.templates, pr.specs, qft.ControllerStructure(1, 2))
    pre = qft.synthesize_prefilter(pr.templates, res.controller, pr.tracking[0], qft.PrefilterStructure(0, 2))
    return res, pre


@functools.cache
def fjr_problem():
    """The paper's LTIE templates (297 plants, rational fits) and specs, with their bounds (~5 s)."""
    import qftopt as qft
    from qftopt import fjr

    ts, specs = fjr.paper_problem()
    return ts, specs, qft.compute_bounds(ts, specs)


def fjr_automatic_2_2():
    """The automatic FJR 2/2 controller recorded in ``benchmarks/results/synthesis.json``
    (``python benchmarks/synthesis.py --fjr``), rebuilt from its gain, zeros and poles."""
    import control
    import numpy as np

    row = next(r for r in results("synthesis") if r["case"] == "fjr" and r["structure"] == "2/2")
    z = [complex(v) for v in row["zeros"]]
    p = [complex(v) for v in row["poles"]]
    return control.tf(row["hf_gain"] * np.real(np.poly(z)), np.real(np.poly(p))), row
