"""Verification of Example 2's automatic 1/2 design on the whole frequency axis (docs/formulations.md).

qftopt.verify on the parameter box of qftopt.examples.load("benchmark_ex2") (box edges, interior grid and
a worst-case search), drawn by qftopt.plotting.plot_verification: the worst margin over the
plants of each spec at every frequency of the verification grid.
"""

import matplotlib.pyplot as plt

import qftopt as qft
from _figdata import example2, example2_design
from qftopt.plotting import plot_verification

pr, _ = example2()
res, _ = example2_design()
v = qft.verify(pr.plant, pr.specs, res.controller, design_omega=pr.omega)
fig, ax = plt.subplots(figsize=(9.0, 4.2))
plot_verification(v, ax=ax, title=f"Example 2, 1/2 design: {v.coverage.n_omega} frequencies × "
                                   f"{v.coverage.n_plants} plants + worst-case search")
ax.set_ylim(-30, 3)
fig.tight_layout()
