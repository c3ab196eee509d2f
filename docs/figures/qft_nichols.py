"""A QFT Nichols chart made by qftopt: Example 2's templates, bounds and a synthesized loop."""

import matplotlib.pyplot as plt

from _figdata import example2, example2_design
from qftopt.plotting import plot_nichols

pr, bounds = example2()
res, _ = example2_design()
fig, ax = plt.subplots(figsize=(8.6, 5.6))
plot_nichols(pr.templates, bounds, res.controller, ax=ax, omega=[0.1, 1, 15, 100],
             phase_range=(-270, -45), mag_range=(-85, 65),
             title=f"Example 2: automatic 1/2 controller, k_hf = {res.hf_gain_db:.1f} dB")
fig.tight_layout()
