#!/usr/bin/env python3
"""Newton–KKT (``solve.newton``) against the flow, in the same process, one case at a time.

    export XDG_CACHE_HOME=$PWD/.cache OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
    .venv/bin/python benchmarks/bench_newton.py                  # free L4, confined L3, ~1 min
    .venv/bin/python benchmarks/bench_newton.py --quick          # free L3, confined L3
    .venv/bin/python benchmarks/bench_newton.py --free-levels 4 5 --confined-levels 3 4 \
        --json results/newton.json
    .venv/bin/python benchmarks/bench_newton.py --free-levels 4 5 --confined-levels 4 5 \
        --coarse-drops 1 2      # coarse→newton grown on L−1 and (L ≥ 5) L−2

Cases (docs/method.md §9):

* free ν = 0.8 (a = 1, v = 0.8, no container), prolate spheroid start of that ν at the target
  area. ``flow``: ``simulation.run`` to stationarity ``--tol`` (B1, then normal-only steps with
  Anderson mixing; one factorisation per accepted step, more for rejected trials). ``newton``:
  ``newton_relax`` from the same start to the same tolerance. ``flow→newton``: the flow to
  stationarity ``--handover``, then Newton.
* confined (1.2, 0.8), the default protocol (unit sphere with the dimple seed, growth ramp):
  ``flow`` and ``flow→newton`` as above (the ramp is part of the flow; Newton finishes).
* ``coarse→newton`` (free and confined): ``run`` with ``initial.coarse_level`` = L − d for each
  ``--coarse-drops`` d (d = 2 only from level 5 on; no level below ``--coarse-from``, 3): the
  start, the ramp and the flow to ``--handover`` then Newton to ``--tol`` on level L − d, then
  each finer level refined 1-to-4 and relaxed by Newton–KKT to 10⁻⁶
  (``fenics_membrane.multilevel``, docs/design/multilevel.md).
* contact (``--contact-levels``): confined (1.5, 0.7) with self-contact on, remeshing below
  12°, as confined (a few dozen contact pairs at level 3; ≈ 1 min).

Reported: steps or iterations, LDLᵀ factorisations (Newton: with the inertia-correction
retries), wall seconds of the relaxation alone (set-up, JIT and output excluded), the final
e_b and e_total and their difference from the flow's, and Newton's residual-per-iteration
table (``format_history``; last column r_{k+1}/r_k²). For ``coarse→newton`` also: the flow
steps and factorisations on the coarse level, the factorisations of each finer level (the
summary's ``levels``), the seconds of the run and of its refinements (``refine_s``: Newton,
smoothing and the finest level's stability), and e_b against the axisymmetric reference
(free ν = 0.8: 1.3874404324; confined (1.2, 0.8), μ_c = 10³: validation/axisym/results.json,
N = 160, 1.97603747), beside the flow's.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time

from fenics_membrane.io import read_checkpoint
from fenics_membrane.model import hessian as hs
from fenics_membrane.params import RunParams
from fenics_membrane.simulation import initial_surface, penalty_terms, run
from fenics_membrane.solve.newton import NewtonParams, format_history, newton_relax

FREE_REFERENCE = 1.3874404324  # e_b*, free ν = 0.8 (validation/axisym, 48 modes)
AXISYM_RESULTS = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
    "validation",
    "axisym",
    "results.json",
)


def reference_e_b(case: str) -> float | None:
    """e_b* of a case: the axisymmetric minimiser (the finest confined record on file)."""
    if case == "free":
        return FREE_REFERENCE
    if case != "confined":
        return None
    with open(AXISYM_RESULTS) as f:
        recs = [
            r for r in json.load(f)["records"] if r["case"] == "confined(a=1.2,v=0.8,mu_c=1000)"
        ]
    return max(recs, key=lambda r: r["resolution"])["e_b"]


def case_params(case: str, level: int, out: str, tol: float) -> RunParams:
    """The run parameters of a case at a level, writing into ``out``."""
    p = RunParams().replace("output", out=out, picture=False).replace("stepper", tol=tol)
    if case == "free":
        return (
            p.replace("target", a=1.0, v=0.8)
            .replace("container", enabled=False)
            .replace("initial", level=level, shape="prolate")
        )
    if case == "contact":
        return (
            p.replace("target", a=1.5, v=0.7)
            .replace("initial", level=level)
            .replace("contact", enabled=True)
            .replace("stepper", remesh_min_angle_deg=12.0)
        )
    return p.replace("target", a=1.2, v=0.8).replace("initial", level=level)


def flow(case: str, level: int, tol: float) -> dict:
    """One flow run: its summary fields and final state (x, cells, λ)."""
    out = tempfile.mkdtemp(prefix=f"bench_newton_{case}{level}_")
    cpu0 = time.process_time()
    s = run(case_params(case, level, out, tol), progress=False)
    cpu = time.process_time() - cpu0
    x, cells, st, _ = read_checkpoint(out)
    return {
        "steps": s["n_steps"],
        "rejected": s["n_rejected"],
        "wall_s": s["stepping_s"],
        "cpu_s": cpu,
        "e_b": s["e_b"],
        "e_total": s["e_total"],
        "stationarity": s["stationarity"],
        "converged": s["converged"],
        "state": (x, cells, (st["tension"], -st["pressure"])),
        "contact_h": st["contact_h"],
    }


def newton(case: str, p: RunParams, x, cells, lam, tol: float, contact_h: float = 0.0) -> dict:
    """Newton from (x, cells, λ): iterations, factorisations, wall seconds, energies, table."""
    wall = penalty_terms(p, contact_h)[1] if p.container.enabled else []
    t0 = time.perf_counter()
    res = newton_relax(x, cells, p.target.area, p.target.volume, wall, lam, NewtonParams(tol=tol))
    t = time.perf_counter() - t0
    e_b = hs.bending_energy(res.x, cells) / (8 * math.pi)
    extra = sum(term.energy(res.x, cells) for term in wall) / (8 * math.pi)
    return {
        "iterations": len(res.history) - 1,
        "factorisations": res.factorisations,
        "wall_s": t,
        "e_b": e_b,
        "e_total": e_b + extra,
        "stationarity": res.history[-1].stationarity,
        "converged": res.converged,
        "table": format_history(res),
    }


def coarse(case: str, level: int, coarse_level: int, tol: float, handover: float) -> dict:
    """One run grown on ``coarse_level`` (flow to ``handover``, Newton) refined to ``level``."""
    out = tempfile.mkdtemp(prefix=f"bench_newton_{case}{level}_from{coarse_level}_")
    p = (
        case_params(case, level, out, tol)
        .replace("initial", coarse_level=coarse_level)
        .replace("stepper", finish="newton", newton_from=handover)
    )
    cpu0 = time.process_time()
    s = run(p, progress=False)
    cpu = time.process_time() - cpu0
    rows = s["levels"] or []
    keys = ("level", "factorisations", "seconds", "solver")
    fine = [{k: r[k] for k in keys} for r in rows[1:]]
    coarse_fact = s["n_steps"] + s["n_rejected"] + (s["newton_factorisations"] or 0)
    return {
        "coarse_level": coarse_level,
        "grown_level": s["grown_level"],
        "flow_steps": s["n_steps"],
        "flow_rejected": s["n_rejected"],
        "newton_iterations": s["newton_iterations"] or 0,
        "coarse_factorisations": coarse_fact,
        "levels": fine,
        "factorisations": coarse_fact + sum(r["factorisations"] for r in fine),
        "run_s": s["stepping_s"],
        "refine_s": s["refine_s"] or 0.0,
        "wall_s": s["stepping_s"] + (s["refine_s"] or 0.0),
        "process_s": s["wall_s"] + (s["refine_s"] or 0.0),
        "cpu_s": cpu,
        "load": os.getloadavg()[0],
        "e_b": s["e_b"],
        "e_total": s["e_total"],
        "e_b_bar": s.get("e_b_error"),
        "stationarity": s["stationarity"],
        "converged": s["converged"],
        "n_vertices": s["n_vertices"],
    }


def bench_case(
    case: str, level: int, tol: float, handover: float, drops=(), coarsest: int = 3
) -> dict:
    """flow, newton (free only), flow→newton and coarse→newton for one case and level."""
    p = case_params(case, level, tempfile.gettempdir(), tol)  # out unused: no run here
    ref = flow(case, level, tol)
    out = {"case": case, "level": level, "flow": {k: v for k, v in ref.items() if k != "state"}}
    if case == "free":
        x, cells = initial_surface(p)
        out["newton"] = newton(case, p, x, cells, None, tol)
    part = flow(case, level, handover)
    x, cells, lam = part["state"]
    nt = newton(case, p, x, cells, lam, tol, part["contact_h"])
    nt["flow_steps"], nt["flow_wall_s"] = part["steps"], part["wall_s"]
    out["flow→newton"] = nt
    out["coarse→newton"] = [
        coarse(case, level, level - d, tol, handover)
        for d in drops
        if case != "contact" and coarsest <= level - d and (d == 1 or level >= 5)
    ]
    out["reference_e_b"] = reference_e_b(case)
    out["load_after"] = os.getloadavg()[0]
    return out


def report(results: list) -> None:
    """The comparison table, the coarse routes' table and Newton's residual tables."""
    print(
        f"{'case':10s} {'lvl':>3s} {'method':13s} {'steps':>6s} {'LDLᵀ':>5s} {'wall s':>7s} "
        f"{'e_b':>16s} {'e_total':>16s} {'Δe_total':>9s} {'stat':>8s}"
    )
    for r in results:
        ref = r["flow"]
        for name, m in rows_of(r):
            if name == "flow":
                steps, fact, wall = m["steps"], m["steps"] + m["rejected"], m["wall_s"]
            elif name == "newton":
                steps, fact, wall = m["iterations"], m["factorisations"], m["wall_s"]
            elif name == "flow→newton":
                steps = f"{m['flow_steps']}+{m['iterations']}"
                fact = m["flow_steps"] + m["factorisations"]
                wall = m["flow_wall_s"] + m["wall_s"]
            else:
                steps = f"{m['flow_steps']}+{m['newton_iterations']}"
                fact, wall = m["factorisations"], m["wall_s"]
            print(
                f"{r['case']:10s} {r['level']:3d} {name:13s} {steps!s:>6s} {fact:5d} "
                f"{wall:7.2f} {m['e_b']:16.12f} {m['e_total']:16.12f} "
                f"{m['e_total'] - ref['e_total']:+9.1e} {m['stationarity']:8.1e}"
            )
    report_coarse(results)
    for r in results:
        for name in ("newton", "flow→newton"):
            if name in r:
                print(f"\n{r['case']} level {r['level']}, {name}:\n{r[name]['table']}")


def rows_of(r: dict) -> list[tuple[str, dict]]:
    """(method, row) of one case and level, the coarse routes named ``coarse K→L``."""
    rows = [(n, r[n]) for n in ("flow", "newton", "flow→newton") if n in r]
    for m in r.get("coarse→newton", []):
        rows.append((f"coarse {m['coarse_level']}→{r['level']}", m))
    return rows


def level_cell(lv: dict) -> str:
    """'L:factorisations' of a refined level ('L:flow' where the flow relaxed it)."""
    n = lv["factorisations"] if lv["solver"].startswith("newton") else lv["solver"]
    return f"{lv['level']}:{n}"


def report_coarse(results: list) -> None:
    """Each coarse route: its levels' factorisations and seconds, e_b against the reference."""
    routes = [(r, m) for r in results for m in r.get("coarse→newton", [])]
    if not routes:
        return
    print(
        f"\n{'case':10s} {'lvl':>3s} {'grown':>5s} {'steps':>7s} {'LDLᵀ coarse':>11s} "
        f"{'LDLᵀ per finer level':>20s} {'total':>5s} {'run s':>6s} {'refine s':>8s} "
        f"{'total s':>7s} {'CPU s':>6s} {'e_b':>9s} {'err e_b':>9s} {'flow err':>9s} {'bar':>7s}"
    )
    for r, m in routes:
        e_ref = r["reference_e_b"]
        err = m["e_b"] / e_ref - 1 if e_ref else math.nan
        flow_err = r["flow"]["e_b"] / e_ref - 1 if e_ref else math.nan
        per = " ".join(level_cell(lv) for lv in m["levels"]) or "—"
        grown = f"{m['grown_level']}" + ("" if m["grown_level"] == m["coarse_level"] else "*")
        bar = f"{m['e_b_bar']:7.1e}" if m["e_b_bar"] is not None else f"{'—':>7s}"
        print(
            f"{r['case']:10s} {r['level']:3d} {grown:>5s} "
            f"{m['flow_steps']:>4d}+{m['newton_iterations']:<2d} {m['coarse_factorisations']:11d} "
            f"{per:>20s} {m['factorisations']:5d} {m['run_s']:6.2f} {m['refine_s']:8.2f} "
            f"{m['wall_s']:7.2f} {m['cpu_s']:6.2f} {m['e_b']:9.6f} {err:+9.2e} {flow_err:+9.2e} "
            f"{bar}"
        )
    print(
        "(grown *: grown again finer than asked; run s: stepping on the grown level; "
        "L:flow: the flow relaxed level L, its steps not counted; CPU s: the whole run(), "
        "set-up included)"
    )


def main(argv=None) -> None:
    """Run the cases and print (and optionally save) the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--free-levels", type=int, nargs="*", default=[4])
    ap.add_argument("--confined-levels", type=int, nargs="*", default=[3])
    ap.add_argument("--contact-levels", type=int, nargs="*", default=[], help="(1.5, 0.7)")
    ap.add_argument("--tol", type=float, default=1e-8, help="stationarity to reach")
    ap.add_argument("--handover", type=float, default=1e-2, help="flow→newton: flow's tol")
    ap.add_argument(
        "--coarse-drops",
        type=int,
        nargs="*",
        default=[1],
        help="coarse→newton grown on level L − d for each d (d ≥ 2 only from level 5)",
    )
    ap.add_argument(
        "--coarse-from", type=int, default=3, help="coarse→newton: grow on no level below this"
    )
    ap.add_argument("--quick", action="store_true", help="free level 3, confined level 3")
    ap.add_argument("--json", help="write the results here")
    a = ap.parse_args(argv)
    free = [3] if a.quick else a.free_levels
    load0 = os.getloadavg()[0]
    route = (a.tol, a.handover, tuple(a.coarse_drops), a.coarse_from)
    results = [bench_case("free", lv, *route) for lv in free]
    results += [bench_case("confined", lv, *route) for lv in a.confined_levels]
    results += [bench_case("contact", lv, *route) for lv in a.contact_levels]
    report(results)
    print(f"\nload average {load0:.2f} at start, {os.getloadavg()[0]:.2f} at end")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
