"""The qftopt pipeline, from the plant model to the nonlinear validation (docs/qft.md)."""

import matplotlib.pyplot as plt
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

STEPS = [  # (title, what it does, the qftopt call)
    ("Plant + box", "parametric model,\nFRD data, or LTIE of\na nonlinear plant", "UncertainPlant"),
    ("Templates", "every plant's response\nat the design\nfrequencies", "TemplateSet"),
    ("Specs", "|T|, |S|, |P/(1+L)|,\n|G/(1+L)|, tracking\nper band", "RobustStability, ..."),
    ("Bounds", "exact quadratic\ninequalities on the\nNichols chart", "compute_bounds"),
    ("Loop shaping", "least k_hf controller\nof a fixed order:\nIPOPT or convex", "synthesize"),
    ("Verification", "whole ω axis and limits,\nworst plant of the box,\nclosed-loop stability", "verify"),
    ("Prefilter", "F between the\ntracking tolerances\n(a linear programme)", "synthesize_prefilter"),
    ("Nonlinear\nvalidation", "simulation of the\nnonlinear plant\n(FJR case study)", "fjr.simulate"),
]

W, H = 2.15, 1.55           # box size (data units)
XS = [0.2 + i * 2.65 for i in range(4)]
Y_TOP, Y_BOT = 2.35, 0.0
COLORS = ["#dbe9f6", "#dbe9f6", "#dbe9f6", "#e8e3f3", "#fde6cf", "#d9efd9", "#fde6cf", "#f3dede"]

fig, ax = plt.subplots(figsize=(10.0, 4.7))
ax.set_xlim(0, XS[-1] + W + 0.2)
ax.set_ylim(-0.95, Y_TOP + H + 0.15)
ax.set_axis_off()

centers = []
for i, (title, text, call) in enumerate(STEPS):
    x, y = XS[i % 4], (Y_TOP if i < 4 else Y_BOT)
    ax.add_patch(FancyBboxPatch((x, y), W, H, boxstyle="round,pad=0.02,rounding_size=0.12",
                                fc=COLORS[i], ec="0.35", lw=1.0))
    ax.text(x + W / 2, y + H - 0.2, title, ha="center", va="top", fontsize=10.5, weight="bold",
            linespacing=1.0)
    ax.text(x + W / 2, y + H / 2 - 0.18 - (0.1 if "\n" in title else 0.0), text, ha="center", va="center",
            fontsize=8.3, linespacing=1.15, color="0.15")
    ax.text(x + W / 2, y + 0.1, call, ha="center", va="bottom", fontsize=7.6, family="monospace", color="#1f4e79")
    centers.append((x, y))


def arrow(p, q, **kw):
    style = dict(arrowstyle="-|>", mutation_scale=14, lw=1.4, color="0.25")
    style.update(kw)
    ax.add_patch(FancyArrowPatch(p, q, **style))


for i in (0, 1, 2, 4, 5, 6):                     # left to right within a row
    x, y = centers[i]
    arrow((x + W + 0.03, y + H / 2), (centers[i + 1][0] - 0.03, y + H / 2))
# from the top row to the bottom row (an elbow through the gap between the rows)
x3, y3 = centers[3]
x4, y4 = centers[4]
y_mid = (y3 + y4 + H) / 2 + 0.12
ax.plot([x3 + W / 2, x3 + W / 2, x4 + W / 2], [y3 - 0.03, y_mid, y_mid], color="0.25", lw=1.4,
        solid_joinstyle="round")
arrow((x4 + W / 2, y_mid), (x4 + W / 2, y4 + H + 0.03))
ax.text((x3 + x4 + W) / 2, y_mid - 0.22,
        "specs proven infeasible (at a design frequency, or in a limit ω → 0, ∞) stop here, before any solve",
        ha="center", va="center", fontsize=7.8, style="italic", color="0.3")
# counterexamples: verification -> loop shaping
x5, y5 = centers[5]
arrow((x5 + W / 2, y5 - 0.03), (x4 + W / 2, y4 - 0.03), connectionstyle="arc3,rad=-0.45",
      color="#b03a2e", lw=1.2)
ax.text((x4 + x5 + W) / 2, y4 - 0.74, "counterexamples (frequencies, plants) → re-solve",
        ha="center", va="center", fontsize=8, color="#b03a2e")

fig.tight_layout(pad=0.3)
