"""Peak torque against peak error for sin(8t) on the nominal robot, from rest, T = 5 s (docs/fjr.md).

The floor (the least peak torque of any torque signal that keeps |sin 8t - q1| <= e_max, an LP with
nonlinear corrections, qftopt.fjr.torque_floor_curve) is read from the committed
benchmarks/results/fjr_floor.json (python benchmarks/fjr_floor.py, ~70 s); the paper's Table 1 rows
are qftopt.fjr.TABLE1; the paper's design with F3 (from rest) and F2 (manifold start) is simulated
here by qftopt.fjr.simulate.  Drawn by qftopt.plotting.plot_effort_accuracy.
"""

import matplotlib.pyplot as plt

from _figdata import results
from qftopt import fjr
from qftopt.plotting import plot_effort_accuracy

floor = results("fjr_floor")
pairs = [(p["e_inf"], p["u_peak"]) for p in floor["points"] if p["success"]]
rows = [{"name": f"paper: {name}", "e_inf": r["e_inf"], "u_inf": r["u_inf"], "kind": "paper"}
        for name, r in fjr.TABLE1.items()]
d = fjr.paper_design()
for name, F, initial in (("paper's G, F3, simulated", d["F3"], "rest"), ("paper's G, F2, simulated", d["F2"], "manifold")):
    m = fjr.simulate(d["G"], F, "sin8", initial=initial).metrics()
    rows.append({"name": name, "e_inf": m["e_inf"], "u_inf": m["u_inf"], "kind": "qftopt"})
fig, ax = plt.subplots(figsize=(8.4, 5.4))
plot_effort_accuracy(pairs, rows, ax=ax)
for text in ax.get_legend().get_texts():          # the circles are the paper's design, simulated here
    if text.get_text() == "qftopt":
        text.set_text("paper's design, simulated (qftopt.fjr.simulate)")
    elif text.get_text() == "paper":
        text.set_text("paper, Table 1")
ax.set_title("sin(8t), nominal robot from rest: peak torque against peak error", fontsize=10.5)
fig.tight_layout()
