#!/usr/bin/env python3
r"""``fenics-membrane run`` with default options at every point of the default phase-diagram grid.

    export XDG_CACHE_HOME=$PWD/.cache OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
    nice -n 5 .venv/bin/python benchmarks/run_grid.py --out results/run_grid \
        --markdown results/run_grid/run_grid.md

One process at a time, one point after the other: ``fenics-membrane run --area a --volume v
--level L --out OUT/a<a>_v<v> --no-picture --quiet`` for a in 1.1…1.7, v in 0.5…0.9 (the grid of
``PhaseDiagramOptions``) and the extra points (1.6, 0.7), (1.6, 0.9) of Fig. 3 (already on the
grid at step 0.1), the hard corners first. Nothing else is set: self-contact and remeshing
switch on by themselves (docs/design/auto.md). A point whose directory holds a summary.json is
read, not run again. The table: valid, converged, self-intersections, class, e_b, steps,
seconds (the run's wall_s), exit status, and what switched on at which step (from the
checkpoint's state).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

A_VALUES = (1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7)
V_VALUES = (0.5, 0.6, 0.7, 0.8, 0.9)
EXTRA = ((1.6, 0.7), (1.6, 0.9))
FIRST = ((1.6, 0.7), (1.7, 0.5), (1.1, 0.5), (1.6, 0.9))  # the hard corners: run first


def points() -> list[tuple[float, float]]:
    """The hard corners, the other grid points, then the extra ones not on the grid."""
    grid = [(a, v) for a in A_VALUES for v in V_VALUES]
    rest = [pt for pt in grid + [pt for pt in EXTRA if pt not in grid] if pt not in FIRST]
    return list(FIRST) + rest


def run_point(a: float, v: float, level: int, out: str) -> int:
    """Run one point with the command line (skipped if finished); its exit status (-1: read)."""
    if os.path.exists(os.path.join(out, "summary.json")):
        return -1
    cmd = [sys.executable, "-m", "fenics_membrane.cli", "run", "--area", f"{a:g}"]
    cmd += ["--volume", f"{v:g}", "--level", str(level), "--out", out, "--no-picture", "--quiet"]
    with open(os.path.join(os.path.dirname(out) or ".", f"{os.path.basename(out)}.log"), "w") as f:
        return subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode


def engaged(out: str) -> str:
    """What switched on by itself, from the run's checkpoint: 'contact@47 remesh@23' or '–'."""
    path = os.path.join(out, "checkpoint.npz")
    if not os.path.exists(path):
        return "?"
    with np.load(path) as z:
        state = json.loads(str(z["state"]))
    return " ".join(f"{e[0]}@{e[1]}" for e in state.get("engaged", [])) or "–"


def row(a: float, v: float, out: str, code: int) -> dict:
    """The table's row of the point run into ``out``."""
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    return {
        "a": a,
        "v": v,
        "valid": s.get("valid"),
        "converged": s.get("converged"),
        "self_intersections": s.get("self_intersections"),
        "shape_class": s.get("shape_class"),
        "e_b": s.get("e_b"),
        "n_steps": s.get("n_steps"),
        "wall_s": s.get("wall_s"),
        "exit": code,
        "engaged": engaged(out),
        "status": s.get("status"),
    }


def markdown(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    head = "| a | v | valid | converged | self-int. | class | e_b | steps | s | switched on |"
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        lines.append(
            f"| {r['a']:g} | {r['v']:g} | {r['valid']} | {r['converged']} | "
            f"{r['self_intersections']} | {r['shape_class']} | {r['e_b']:.4f} | {r['n_steps']} | "
            f"{r['wall_s']:.0f} | {r['engaged']} |"
        )
    bad = [r for r in rows if not r["valid"]]
    lines.append("")
    lines.append(f"{len(rows) - len(bad)} of {len(rows)} valid.")
    for r in bad:
        lines.append(f"* ({r['a']:g}, {r['v']:g}): {r['status']}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    """Run (or read) every point and write the table; exit status 0 if every point is valid."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/run_grid")
    ap.add_argument("--level", type=int, default=3)
    ap.add_argument("--markdown", help="write the table here too")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for a, v in points():
        out = os.path.join(args.out, f"a{a:g}_v{v:g}")
        code = run_point(a, v, args.level, out)
        rows.append(row(a, v, out, code))
        r = rows[-1]
        print(
            f"({a:g}, {v:g}) valid {r['valid']} {r['shape_class']} e_b {r['e_b']:.4f} "
            f"{r['n_steps']} steps {r['wall_s']:.0f} s [{r['engaged']}]",
            flush=True,
        )
    with open(os.path.join(args.out, "run_grid.json"), "w") as f:
        json.dump(rows, f, indent=1)
    text = markdown(rows)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text)
    print(text)
    return 0 if all(r["valid"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
