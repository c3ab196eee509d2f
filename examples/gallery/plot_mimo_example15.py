"""
MIMO: the QFT toolbox's Example 15, published design against qftopt's
=====================================================================

A 2 x 2 plant matrix with one uncertain parameter (the MATLAB QFT toolbox's
Example 15, bundled as ``qft_toolbox_ex15``):

.. math::

   P(s) = \\frac{1}{d(s)} \\begin{bmatrix} a & 3 + 0.5 a \\\\ 1 & 8 \\end{bmatrix},
   \\qquad d(s) = s^2 + 0.03 a s + 10, \\qquad a \\in [6, 8],

a diagonal controller :math:`G = \\mathrm{diag}(g_1, g_2)` and element specs on
:math:`S = (I + P G)^{-1}`: :math:`|s_{ii}| \\le 1.8` at every frequency,
:math:`|s_{ii}| \\le 0.01\\,\\omega` and :math:`|s_{ij}| \\le 0.005\\,\\omega`
(:math:`i \\ne j`) for :math:`\\omega \\le 10` rad/s.

This example

1. verifies the toolbox's published :math:`g_1, g_2` on the whole MIMO loop
   (:func:`qftopt.mimo.verify_mimo`: every element on its whole band, the worst
   plant of the box, the eigenvalues of the interconnection);
2. gets an automatic design by sequential loop closing
   (:func:`qftopt.mimo.synthesize_mimo`, loop 1 first, 4 zeros, 4 poles and an
   integrator per loop). The full synthesis on the problem's 11 plants takes
   minutes, longer than a gallery example should, so the example reads the
   design that ``benchmarks/mimo_example15.py`` stored in
   ``benchmarks/results/mimo_example15.json`` when that file is there (and says
   so when the benchmark found no verified design). Without the file, it runs
   the synthesis on 3 plants of the box (a = 6, 7, 8). Either way a design it
   gets is verified again below on the dense box;
3. plots the worst :math:`|s_{ij}|` over the family for both designs, and the
   step responses of the family.

The method and the formulas are on the MIMO page of the documentation
(``docs/mimo.md``).
"""

import matplotlib

matplotlib.use("Agg")  # headless

import json
import time
from pathlib import Path

import control
import numpy as np

import qftopt as qft
from qftopt.mimo.design_file import read_mimo_design
from qftopt.mimo.equivalent import controller_values
from qftopt.plotting import plot_mimo_elements, plot_mimo_steps

problem = qft.examples.load("qft_toolbox_ex15")
plant = problem.plant
for spec in problem.specs:
    print(" -", spec.describe())

# %%
# The published design
# --------------------
#
# The toolbox's hand design, as published in ``qftex15.m``, ships with the
# package as a design document (what ``qftopt verify qft_toolbox_ex15 --design
# qft_toolbox_ex15_published.json`` reads).

published_file = Path(qft.examples.path("qft_toolbox_ex15")).with_name("qft_toolbox_ex15_published.json")
published = list(read_mimo_design(published_file, n=2).controllers)
t0 = time.perf_counter()
v_pub = qft.mimo.verify_mimo(plant, problem.specs, published, design_omega=problem.omega)
print(f"verified in {time.perf_counter() - t0:.1f} s")
print(v_pub.report())

# %%
# The automatic design
# --------------------


def _stored_design():
    """The benchmark's results: its verified qftopt design, or what its qftopt runs ended with."""
    here = Path(globals().get("__file__", "examples/gallery/plot_mimo_example15.py")).resolve().parent
    for root in (here.parents[1], Path.cwd(), Path.cwd().parent.parent):
        path = root / "benchmarks" / "results" / "mimo_example15.json"
        if not path.exists():
            continue
        rows = [r for r in json.loads(path.read_text())["rows"] if r["design"].startswith("qftopt")]
        for row in rows:
            if row.get("verified") and "controller" in row:
                loops = row["controller"]["loops"]
                return [control.tf(g["num"], g["den"]) for g in loops], f"{row['design']}, from {path.name}", True
        return None, "; ".join(f"{r['design']}: {r.get('message', 'not verified')}" for r in rows), True
    return None, None, False


automatic, source, stored = _stored_design()
if stored and automatic is None:
    print(f"the benchmark's results hold no verified qftopt design ({source})")
elif not stored:
    t0 = time.perf_counter()
    res = qft.mimo.synthesize_mimo(plant, problem.specs, problem.structures, omega=problem.omega,
                                   order=problem.order, sampling={"method": "grid", "points": 3})
    print(f"synthesize_mimo on 3 plants: {res.status} in {time.perf_counter() - t0:.1f} s: {res.message}")
    if all(g is not None for g in res.controllers):
        automatic, source = list(res.controllers), "synthesize_mimo on 3 plants"

designs = {"toolbox (published)": published}
if automatic is not None:
    v_auto = qft.mimo.verify_mimo(plant, problem.specs, automatic, design_omega=problem.omega)
    print(f"automatic design ({source}): verified on the dense box: {v_auto.success}, "
          f"worst margin {v_auto.worst_margin_db:.3f} dB")
    designs["qftopt"] = automatic
else:
    print("no automatic design to compare (the synthesis did not return both loops)")


def _hf_gain(g):
    num = np.trim_zeros(np.asarray(g.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(g.den[0][0], float), "f")
    return num[0] / den[0]


for label, ctrls in designs.items():
    print(f"{label:>20}: k_hf = " + ", ".join(f"{_hf_gain(g):.4g}" for g in ctrls))

# %%
# The worst element magnitudes over the family
# --------------------------------------------
#
# ``max`` over 41 plants of :math:`|s_{ij}(j\omega)|`, computed directly from
# :math:`(I + P G)^{-1}`, with the spec bounds dashed.

omega = np.logspace(-2, 3, 500)
samples = plant.sample("grid", points=41)
Pw = plant.frequency_response(omega, samples)
curves = {}
for label, ctrls in designs.items():
    g = controller_values(ctrls, omega)
    S = np.linalg.inv(np.eye(2) + Pw * g[:, None, None, :])
    curves[label] = np.abs(S).max(axis=1)
bounds = []
for spec in problem.specs:
    band = omega[spec.applies(omega, design=False)] if spec.omega is not None else omega
    bounds.append((spec.element[0], spec.element[1], band, spec.weight(band), spec.describe()))
fig = plot_mimo_elements(omega, curves, bounds, title="Example 15: worst |s_ij| over the family")

# %%
# The element margins of the verification
# ---------------------------------------
#
# ``MimoVerification.plot()``: every element spec's worst margin over the
# plants against frequency (0 dB: the bound), on the verification's own grid.

fig = v_pub.plot(title="The published design: element margins (dB; > 0 violated)")

# %%
# Step responses of the family
# ----------------------------
#
# Output :math:`i` for a unit step on reference :math:`j` (no prefilter), one
# thin line per plant of 11, one colour per design; the off-diagonal panels are
# the coupling.

t = np.linspace(0.0, 1.0, 1001)
steps = {label: qft.mimo.step_responses(plant, plant.sample("grid", points=11), ctrls, t)
         for label, ctrls in designs.items()}
fig = plot_mimo_steps(t, steps, kind="reference")

# %%
# And for a unit step of the output disturbance :math:`d_j` (:math:`y = S d`).

fig = plot_mimo_steps(t, steps, kind="disturbance")
for label, r in steps.items():
    summary = r.summary()
    print(label, {k: round(v, 4) for k, v in summary.items() if "overshoot" in k or "peak" in k})
