"""The symmetry-breaking bifurcation at v = 0.7 (docs/stability.md, "Twentieth session").
Left: the softest m = 2 normal mode of the axisymmetric states (validation.hessian's
lowest_mu_by_m) against a, levels 3 and 4, with the straight line through the last two points
and where it crosses μ = 0 (the axisymmetric branch's loss of stability). Right: the
axisymmetry deviation of the converged states (filled: ≥ AXISYMMETRIC, open: below).
Usage: python plot_bifurcation.py RUNS OUT.png   (RUNS as written by runs.sh beside this file)."""
import glob
import json
import os
import sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

AXISYMMETRIC = 0.02     # deviation below which a state's modes are labelled by m (left panel)


def states(root, level):
    """[(summary, hessian or None)] of the converged, intersection-free runs of one level."""
    dirs = sorted(glob.glob(os.path.join(root, "L3", "*")) + [os.path.join(root, "G3")]) if level == 3 else \
        sorted(glob.glob(os.path.join(root, "L4", "*")))
    out = []
    for d in dirs:
        f = os.path.join(d, "summary.json")
        if not os.path.isdir(d) or not os.path.exists(f):
            continue
        with open(f) as fh:
            s = json.load(fh)
        if abs(s["v_target"] - 0.7) > 1e-9 or not s.get("converged") or s.get("self_intersections") != 0:
            continue
        h = None
        if os.path.exists(d + ".hessian.json"):
            with open(d + ".hessian.json") as fh:
                h = json.load(fh)
        out.append((s, h))
    return out


def main(root, png):
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for level, colour in ((3, "C0"), (4, "C3")):
        runs = states(root, level)
        # m labels need a round neck: states the classifier calls axisymmetric up to deviation
        # 0.1 (level-3 (1.57, 0.7): 0.079, its modes half m = 1, half m = 2) are left out
        axi = sorted((s["a_target"], h["lowest_mu_by_m"]["2"]) for s, h in runs
                     if s["axisymmetry_deviation"] < AXISYMMETRIC and h and "2" in h["lowest_mu_by_m"])
        if axi:
            a, mu = np.array(axi).T
            ax1.plot(a, mu, "o-", color=colour, label=f"level {level}, axisymmetric states")
            if len(a) >= 2:
                a0 = a[-1] - mu[-1] * (a[-1] - a[-2]) / (mu[-1] - mu[-2])
                ax1.plot([a[-1], a0], [mu[-1], 0], ":", color=colour,
                         label=f"level {level}: line through the last two (an upper bound)")
                ax1.annotate(f"{a0:.3f}", (a0, 0), textcoords="offset points", xytext=(-12, 8), color=colour)
        for s, _ in runs:
            ell = s["axisymmetry_deviation"] >= AXISYMMETRIC
            ax2.plot(s["a_target"], s["axisymmetry_deviation"], "o", color=colour,
                     mfc=colour if ell else "none", ms=7)
        ax2.plot([], [], "o", color=colour, label=f"level {level}")
    ax1.axhline(0, color="k", lw=0.6)
    ax1.set(xlabel="a (v = 0.7)", ylabel="lowest m = 2 eigenvalue μ of the normal Hessian",
            title="axisymmetric branch: stability to m = 2")
    ax1.legend(fontsize=8)
    ax2.plot([], [], "ko", mfc="k", label=f"deviation ≥ {AXISYMMETRIC} (filled)")
    ax2.plot([], [], "ko", mfc="none", label=f"deviation < {AXISYMMETRIC} (open)")
    ax2.set(xlabel="a (v = 0.7)", ylabel="axisymmetry deviation", title="converged states, both branches")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
