"""
Example 2: templates and bounds from a problem file
===================================================

QFT Toolbox Example 2 (Borghesani, Chait & Yaniv) is the servo

.. math:: P(s) = \\frac{k a}{s (s + a)}, \\qquad k \\in [1, 10],\\ a \\in [1, 10],

with robust stability :math:`|L/(1+L)| \\le 1.2` and a two-degree-of-freedom
tracking spec.  The whole problem is the TOML file
``examples/benchmark_ex2.toml`` (format: :doc:`/problem-files`).  This script
reads it, computes the plant templates and the QFT bounds, and draws both on
the Nichols chart with :mod:`qftopt.plotting`.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless

import matplotlib.pyplot as plt

import qftopt as qft
from qftopt import plotting



def find_example(name: str) -> Path:
    """``examples/<name>``, looked up from this script's folder (or the working directory) upwards."""
    start = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
    for base in (start, *start.parents):
        for candidate in (base / name, base / "examples" / name):
            if candidate.is_file():
                return candidate
    raise FileNotFoundError(f"examples/{name} not found above {start}")


problem = qft.load_problem(find_example("benchmark_ex2.toml"))
print(problem)

# %%
# Templates
# ---------
# The 10 x 10 grid of the parameter box gives 100 plants; at each design
# frequency their responses (phase in degrees, magnitude in dB) form one
# template; the nominal plant (k = a = 1) is the black-edged square.

templates = problem.templates
print("design frequencies (rad/s):", templates.omega.tolist())
print("plants per template:", templates.values.shape[1])

ax = plotting.plot_templates(templates)
ax.set_title("Example 2: plant templates")
plt.tight_layout()

# %%
# Bounds
# ------
# The bounds of both specs combined, one colour per design frequency: a solid
# line is a lower bound (the nominal loop must pass above it), a dashed line an
# upper bound.

bounds = problem.compute_bounds()
print("feasible:", bounds.feasible)

fig, ax = plt.subplots(figsize=(10, 6))  # room for the legend beside the chart
plotting.plot_bounds(bounds, ax)
ax.set_title("Example 2: combined QFT bounds")
plt.tight_layout()

# %%
# Each spec's own bounds, at the tracking frequencies only.

fig, ax = plt.subplots(figsize=(10, 6))
plotting.plot_bounds(bounds, ax, per_spec=True, omega=[0.1, 0.5, 1, 15])
ax.set_title("Example 2: bounds per spec")
plt.tight_layout()
