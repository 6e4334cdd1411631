"""The level-3 routes at mu_c = 2e3 of the eighteenth/nineteenth sessions (docs/symmetry_breaking.md):
e_total above the lowest state found at each point, by route; filled markers ellipsoid-like,
open ones axisymmetric (the classifier's shape_class); kicks: ``fenics-membrane stability``'s
kick_k directories. Usage: python plot_branches.py RUNS_DIR OUT.png   (RUNS_DIR as written by
runs.sh beside this file, then stability of the states named in KICKED)."""
import json
import os
import sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

MARKERS = {"growth from the sphere": "o", "continued from G3 (1.6, 0.7), downwards": "v",
           "continued from growth (1.56, 0.7), upwards": "^", "kicked (0.005) and relaxed": "x"}
KICKED = {"a": [("1.56", "L3/da1.56"), ("1.56", "L3/ga1.56")], "v": [("0.68", "L3/dv0.68"), ("0.68", "L3/gv0.68"),
                                                                 ("0.66", "L3/dv0.66"), ("0.66", "L3/gv0.66")]}


def kicks(x, state, route):
    return [(x, route, f"{state}/stability/kick_{k}") for k in (1, 2)]


def runs_of(sweep):
    """[(x, route, run directory)] of one panel: sweep 'a' (v = 0.7) or 'v' (a = 1.6)."""
    grow, down, up, kick = MARKERS
    if sweep == "a":
        xs = ["1.5", "1.52", "1.54", "1.56", "1.58"]
        out = [(x, grow, f"L3/ga{x}") for x in xs] + [(x, down, f"L3/da{x}") for x in xs]
        out += [("1.58", up, "L3/ua1.58")]
        x0 = "1.6"
    else:
        xs = ["0.6", "0.62", "0.64", "0.66", "0.68"]
        out = [(x, grow, f"L3/gv{x}") for x in xs] + [(x, down, f"L3/dv{x}") for x in xs]
        x0 = "0.7"
    out += [r for x, d in KICKED[sweep] for r in kicks(x, d, kick)]
    return out + [(x0, grow, "G3"), (x0, up, "L3/ua1.6")] + kicks(x0, "G3", kick)


def main(root, png):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, sweep in zip(axes, ("a", "v")):
        runs = []
        for x, route, d in runs_of(sweep):
            f = os.path.join(root, d, "summary.json")
            if os.path.exists(f):
                with open(f) as fh:
                    s = json.load(fh)
                if s.get("converged") and s.get("self_intersections") == 0:   # results only
                    runs.append((float(x), route, s))
        low = {}
        for x, _, s in runs:
            low[x] = min(low.get(x, 9.0), s["e_total"])
        for route, marker in MARKERS.items():
            for ell in (True, False):
                sel = [(x, s["e_total"] - low[x]) for x, r, s in runs
                       if r == route and (s["shape_class"] == "ellipsoid-like") == ell]
                if not sel:
                    continue
                colour = "C3" if ell else "C0"
                style = {"c": colour} if marker == "x" else {"facecolors": colour if ell else "none", "edgecolors": colour}
                ax.scatter(*zip(*sel), marker=marker, s=50, label=f"{route}, {'ellipsoid-like' if ell else 'axisymmetric'}",
                           **style)
        ax.set_xlabel(sweep)
        ax.set_ylabel("e_total − lowest found there")
        ax.set_title(f"level 3, μ_c = 2·10³, {'v = 0.7' if sweep == 'a' else 'a = 1.6'}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(png, dpi=120)


if __name__ == "__main__":
    main(*sys.argv[1:3])
