#!/usr/bin/env python3
"""Continuation in (A*, V*) (``solve.continuation``) against the flow's growth ramp, confined.

    export XDG_CACHE_HOME=$PWD/.cache OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
    .venv/bin/python benchmarks/bench_continuation.py --levels 3 --out results/continuation
    .venv/bin/python benchmarks/bench_continuation.py --levels 3 4 --json results/cont.json

Case: confined (1.2, 0.8), the default start (unit sphere with the dimple seed). The path is
the ramp's line: (A*, V*)(s) from the start's (A, V) at s = 0 to (1.2·4π, 0.8·4π/3) at s = 1.

* ``flow``: ``simulation.run`` (ramp, flow, Newton finish at ``--tol``): steps, wall seconds,
  e_total and the final state's stability (the reference state).
* ``forward``: ``continue_path`` from the start (Newton at s = 0 first) towards s = 1, with the
  step-off along the critical mode after a loss of stability (kick, Newton descent).
* ``backward``: ``continue_path`` from the flow's final state, s = 1 → 0: how far the flow's
  branch extends towards the sphere.

Reported per path: the s reached, LDLᵀ factorisations (corrector, tangent, spectra), wall
seconds, the points, the crossings (s, a, v, eigenvalues both sides, kind, azimuthal m), and
e_total at the end against the flow's. With ``--out``: path.csv and path.png (e_total and the
lowest eigenvalue against s) of each path under ``out/<path>_L<level>/``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time

import numpy as np

from fenics_membrane.geometry import surface
from fenics_membrane.io import read_checkpoint
from fenics_membrane.params import RunParams
from fenics_membrane.route import plot_path
from fenics_membrane.simulation import initial_surface, penalty_terms, run
from fenics_membrane.solve.continuation import (
    ContinuationParams,
    LinePath,
    PathResult,
    continue_path,
    write_path_csv,
)


def case_params(level: int, out: str, tol: float) -> RunParams:
    """Confined (1.2, 0.8) at a level, the default protocol, Newton finish."""
    return (
        RunParams()
        .replace("target", a=1.2, v=0.8)
        .replace("initial", level=level)
        .replace("output", out=out, picture=False)
        .replace("stepper", tol=tol, finish="newton")
    )


def flow(level: int, tol: float) -> dict:
    """The flow's run: summary figures and final state (x, cells, λ, contact h)."""
    out = tempfile.mkdtemp(prefix=f"bench_cont_L{level}_")
    s = run(case_params(level, out, tol), progress=False)
    x, cells, st, _ = read_checkpoint(out)
    lam = np.array([st["tension"], -st["pressure"]])
    return {
        "steps": s["n_steps"],
        "wall_s": s["stepping_s"],
        "e_total": s["e_total"],
        "stability": s.get("stability"),
        "state": (x, cells, lam, st["contact_h"]),
    }


def summary(res: PathResult, e_flow: float) -> dict:
    """The figures of a path."""
    end = res.points[-1]
    return {
        "s_reached": res.s,
        "reached": res.reached,
        "factorisations": res.factorisations,
        "wall_s": res.seconds,
        "points": len(res.points),
        "e_total_end": end.e_total,
        "negative_end": end.negative,
        "e_total_minus_flow": end.e_total - e_flow if res.reached else math.nan,
        "crossings": [c.to_json() for c in res.crossings],
    }


def write(res: PathResult, out: str | None, name: str) -> None:
    """path.csv and path.png of a path under out/name (nothing without out)."""
    if not out:
        return
    d = os.path.join(out, name)
    os.makedirs(d, exist_ok=True)
    write_path_csv(res.points, os.path.join(d, "path.csv"))
    plot_path(res, os.path.join(d, "path.png"))


def bench_level(level: int, tol: float, out: str | None) -> dict:
    """flow, forward and backward at one level."""
    p = case_params(level, "unused", tol)
    ref = flow(level, tol)
    x_ref, cells, lam_ref, h = ref.pop("state")
    x0, cells0 = initial_surface(p)
    terms = penalty_terms(p, float(surface.edge_lengths(x0, cells0).mean()))[1]
    start = (surface.surface_area(x0, cells0), surface.enclosed_volume(x0, cells0))
    path = LinePath(start, (p.target.area, p.target.volume))
    prm = ContinuationParams(tol=tol)
    t0 = time.perf_counter()
    fwd = continue_path(x0, cells0, path, terms, params=prm)
    fwd.seconds = time.perf_counter() - t0
    write(fwd, out, f"forward_L{level}")
    terms_ref = penalty_terms(p, h)[1]
    t0 = time.perf_counter()
    back = continue_path(x_ref, cells, path, terms_ref, lam_ref, 1.0, 0.0, params=prm)
    back.seconds = time.perf_counter() - t0
    write(back, out, f"backward_L{level}")
    return {
        "level": level,
        "flow": ref,
        "forward": summary(fwd, ref["e_total"]),
        "backward": summary(back, ref["e_total"]),
    }


def report(results: list) -> None:
    """One table row per path, then the crossings."""
    print(f"{'lvl':>3s} {'path':9s} {'s end':>8s} {'LDLᵀ':>5s} {'wall s':>7s} {'e_total':>14s} neg")
    for r in results:
        f = r["flow"]
        neg = (f["stability"] or {}).get("negative", "?")
        print(
            f"{r['level']:3d} {'flow':9s} {1.0:8.5f} {f['steps']:5d} {f['wall_s']:7.2f} "
            f"{f['e_total']:14.10f} {neg}"
        )
        for name in ("forward", "backward"):
            m = r[name]
            print(
                f"{r['level']:3d} {name:9s} {m['s_reached']:8.5f} {m['factorisations']:5d} "
                f"{m['wall_s']:7.2f} {m['e_total_end']:14.10f} {m['negative_end']}"
            )
            for c in m["crossings"]:
                off = f"e_total {c['e_after']:.8f}" if c["switched"] else "failed"
                print(
                    f"      crossing s ∈ [{c['s_before']:.6f}, {c['s_after']:.6f}] a {c['a']:.5f} "
                    f"v {c['v']:.5f}: lowest {c['eigenvalue_before']:+.3e} → "
                    f"{c['eigenvalue_after']:+.3e}, negative {c['negative_before']} → "
                    f"{c['negative_after']}, {c['kind']}, m = {c['mode_m']}, e_total "
                    f"{c['e_before']:.8f}, step-off {off}"
                )


def main(argv=None) -> None:
    """Run the levels and print (and optionally save) the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, nargs="*", default=[3])
    ap.add_argument("--tol", type=float, default=1e-8)
    ap.add_argument("--out", help="write path.csv and path.png of each path under this")
    ap.add_argument("--json", help="write the results here")
    a = ap.parse_args(argv)
    results = [bench_level(lv, a.tol, a.out) for lv in a.levels]
    report(results)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1, default=float)


if __name__ == "__main__":
    main()
