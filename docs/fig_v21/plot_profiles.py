"""The energy profiles of docs/fig_v21/runs.sh, one figure per chain (``profile.profile_figure``).
Usage: python plot_profiles.py RUNS STAR_L4a STAR_L4b OUT_DIR — STAR_*: the converged state drawn
as the star of each chain (L4a: the level-4 axisymmetric (1.54, 0.7) state; L4b: G4), its Q
measured in the chain's frame (RUNS/g4_frame.toml)."""
import glob
import json
import os
import sys
import tomllib

from fenics_membrane.io import read_surface
from fenics_membrane.order_parameter import Quadrupole
from fenics_membrane.profile import _row, profile_figure

runs, stars, out = sys.argv[1], {"L4a": sys.argv[2], "L4b": sys.argv[3]}, sys.argv[4]
with open(os.path.join(runs, "g4_frame.toml"), "rb") as f:
    frame = tomllib.load(f)["quadrupole"]
for chain, star in stars.items():
    rows = []
    for d in glob.glob(os.path.join(runs, chain, "q*")):
        f = os.path.join(d, "summary.json")
        if os.path.isdir(d) and os.path.exists(f):
            with open(f) as fh:
                s = json.load(fh)
            rows.append(_row(s["order_parameter"]["target"], s, d))
    rows.sort(key=lambda r: r["q_target"])
    with open(os.path.join(star, "summary.json")) as fh:
        base = json.load(fh)
    x, cells = read_surface(os.path.join(star, "shape.vtu"))
    q = Quadrupole(frame["axis"], frame["direction"], 0.0).value(x, cells)
    png = profile_figure(base, q, rows, os.path.join(out, f"profile_{chain}.png"))
    print(png, f"star Q = {q:.5f}", [(r["q_target"], round(r["e_total"], 6), round(r["de_total_dQ"], 4)) for r in rows])
