"""The FJR's LTIE templates and bounds, with the paper's G and the automatic 2/2 loop (docs/fjr.md).

Templates: qftopt.fjr.paper_problem() (297 LTI equivalents: 9 acceptable outputs x the nominal and
the 32 corners of the +-10 % box).  Bounds: qftopt.compute_bounds on the paper's specs.  Loops: the
paper's hand design (qftopt.fjr.paper_design) and the 2/2 controller of
benchmarks/results/synthesis.json (python benchmarks/synthesis.py --fjr).
"""

import matplotlib.pyplot as plt

from _figdata import fjr_automatic_2_2, fjr_problem
from qftopt import fjr
from qftopt.plotting import plot_nichols
from qftopt.specs import db

ts, specs, bounds = fjr_problem()
G_paper = fjr.paper_design()["G"]
G_auto, row = fjr_automatic_2_2()
k_paper = float(G_paper.num[0][0][0] / G_paper.den[0][0][0])
fig, ax = plt.subplots(figsize=(9.0, 7.0))
plot_nichols(ts, bounds, {f"paper's G (k_hf {db(k_paper):.1f} dB)": G_paper,
                          f"qftopt 2/2 (k_hf {row['hf_gain_db']:.1f} dB)": G_auto},
             ax=ax, omega=[1, 5, 20, 100, 1000], phase_range=(-315, 45), mag_range=(-135, 95),
             title="FJR: LTIE templates (297 plants), bounds and two nominal loops")
fig.tight_layout()
