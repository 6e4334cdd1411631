#!/usr/bin/env python3
"""Scaling benchmark: free prolate vesicle, reduced volume ν = 0.8, a = 1, no container.

    export XDG_CACHE_HOME=$PWD/.cache OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
    .venv/bin/python benchmarks/bench_free.py            # levels 3-6 (level 6 = 40962 vertices)
    .venv/bin/python benchmarks/bench_free.py --quick    # levels 3-4
    .venv/bin/python benchmarks/bench_free.py --levels 4 5 --json results/free.json

Each level runs in its own subprocess (so ``ru_maxrss`` is that level's peak) and is driven by
``fenics_membrane.simulation.run`` with the default stepper (BGN then normal-only steps,
stationarity tol 1e-6). Reported per level:

* ``import``: interpreter + dolfinx/petsc4py import; ``setup``: mesh, form compilation/JIT load
  (``summary['setup_s']``); ``post``: final residual, self-intersection oracle, VTU/summary
  writing. None of these is in ``t_conv``, the wall time of ``Stepper.run`` (time to
  convergence). ``cpu`` is the process CPU time over the same interval (≈ wall when the machine
  is not loaded: compare with the load average printed alongside).
* per-step cost = t_conv / accepted steps, split by timers wrapped (``step_timers.py``,
  monkeypatched; the package is not edited) around ``DiscreteModel.stiffness`` +
  ``bending_gradient`` (dolfinx assembly), ``LinearSolver.set_matrix`` (PETSc refill),
  ``KSP.setUp`` inside ``LinearSolver.solve`` (MUMPS numeric factorisation), the rest of
  ``LinearSolver.solve`` (triangular solves); ``numpy`` is the remainder (matrix building,
  normals, masses, multiplier Newton, acceptance tests). Rejected trial steps are included in the
  cost of the accepted ones; ``trials`` counts factorisations.
* the exponent p of per-step cost ∝ N^p from a least-squares fit over the levels run, and the
  local exponents between successive levels.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time

from provenance import provenance
from step_timers import install_step_timers

TARGETS = (
    "targets: t_conv < 2 s at level 4, < 10 s at level 5; "
    "per-step cost ~N^1.2 or better; peak memory < 2 GB at level 6"
)


EB_TOL = 1e-8


def worker(level: int, out: str, max_steps: int) -> dict:
    """One level's run in this process, timed by part; the result row (times in s, memory MB)."""
    t0 = time.perf_counter()
    c0 = time.process_time()
    from fenics_membrane.params import RunParams
    from fenics_membrane.simulation import run
    from fenics_membrane.solve import stepper as stepper_mod

    t_import = time.perf_counter() - t0

    T, active = install_step_timers()

    orig_run = stepper_mod.Stepper.run
    orig_step = stepper_mod.Stepper.step
    R = {"trace": []}

    def sstep(self, x, state):
        xn = orig_step(self, x, state)
        R["trace"].append(
            (
                time.perf_counter() - R["t0"],
                time.process_time() - R["c0"],
                state.energy / (8 * math.pi),
                state.stationarity,
            )
        )
        return xn

    stepper_mod.Stepper.step = sstep

    def srun(self, *a, **k):
        R["load_before"] = os.getloadavg()
        active["on"] = True
        t, c = time.perf_counter(), time.process_time()
        R["t0"], R["c0"] = t, c
        try:
            return orig_run(self, *a, **k)
        finally:
            R["t_conv"] = time.perf_counter() - t
            R["cpu_conv"] = time.process_time() - c
            R["load_after"] = os.getloadavg()
            active["on"] = False

    stepper_mod.Stepper.run = srun

    p = (
        RunParams()
        .replace("target", a=1.0, v=0.8)
        .replace("initial", shape="prolate", level=level)
        .replace("container", enabled=False)
        .replace("stepper", max_steps=max_steps)
        .replace("output", out=out, picture=False, trajectory_every=0)
    )
    s = run(p, progress=False)
    ru = resource.getrusage(resource.RUSAGE_SELF)
    n = s["n_steps"]
    lin = T["set_matrix"] + T["factor"] + T["solves"]
    # first step after which e_b stays within EB_TOL of its final value (Evolver's stopping rule)
    tr = R["trace"]
    k = len(tr)
    while k > 0 and abs(tr[k - 1][2] - s["e_b"]) < EB_TOL:
        k -= 1
    t_eb, c_eb = (tr[k][0], tr[k][1]) if k < len(tr) else (R["t_conv"], R["cpu_conv"])
    return {
        "level": level,
        "n_vertices": s["n_vertices"],
        "n_steps": n,
        "n_rejected": s["n_rejected"],
        "trials": T["trials"],
        "converged": s["converged"],
        "stationarity": s["stationarity"],
        "e_b": s["e_b"],
        "reduced_volume": s["reduced_volume"],
        "min_angle_deg": s["min_angle_deg"],
        "t_import": t_import,
        "t_setup": s["setup_s"],
        "t_conv": R["t_conv"],
        "cpu_conv": R["cpu_conv"],
        "steps_eb": k + 1,
        "t_eb": t_eb,
        "cpu_eb": c_eb,
        "trace": tr,
        "t_post": s["wall_s"] - s["setup_s"] - s["stepping_s"],
        "t_step": R["t_conv"] / max(n, 1),
        "t_trial": R["t_conv"] / max(T["trials"], 1),
        "assembly": T["assembly"],
        "set_matrix": T["set_matrix"],
        "factor": T["factor"],
        "solves": T["solves"],
        "numpy": R["t_conv"] - T["assembly"] - lin,
        "maxrss_mb": ru.ru_maxrss / 1024,
        "cpu_total": time.process_time() - c0,
        "wall_total": time.perf_counter() - t0,
        "load_before": R["load_before"],
        "load_after": R["load_after"],
        "phase": s["phase"],
        "status": s["status"],
        "code": provenance(),
    }


def fit_exponent(ns, ts):
    """Least-squares exponent p of ts ∝ ns^p (log-log fit); nan for fewer than two points."""
    import numpy as np

    if len(ns) < 2:
        return math.nan
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def main():
    """Run each level in a subprocess (or read a saved --json) and print the report."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="levels 3-4 only")
    ap.add_argument("--levels", type=int, nargs="+")
    ap.add_argument("--max-steps", type=int, default=2000)
    ap.add_argument("--json", help="write all results here")
    ap.add_argument("--report", metavar="JSON", help="only print the tables of a saved --json file")
    ap.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker is not None:
        print("RESULT " + json.dumps(worker(a.worker, a.out, a.max_steps)))
        return
    if a.report:
        with open(a.report) as f:
            return report(json.load(f))
    levels = a.levels or ([3, 4] if a.quick else [3, 4, 5, 6])
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault(
        "XDG_CACHE_HOME",
        os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), ".cache"),
    )
    rows = []
    tmp = tempfile.mkdtemp(prefix="bench_free_")
    print(
        f"# bench_free: nu=0.8 prolate, free, tol 1e-6; {os.cpu_count()} cores; "
        f"load at start {tuple(round(x, 2) for x in os.getloadavg())}; code {provenance()}",
        flush=True,
    )
    for L in levels:
        cmd = [
            sys.executable,
            os.path.abspath(__file__),
            "--worker",
            str(L),
            "--out",
            os.path.join(tmp, f"L{L}"),
            "--max-steps",
            str(a.max_steps),
        ]
        pr = subprocess.run(cmd, env=env, capture_output=True, text=True)
        line = [l for l in pr.stdout.splitlines() if l.startswith("RESULT ")]
        if pr.returncode or not line:
            print(f"level {L}: worker failed (rc {pr.returncode})\n{pr.stderr[-2000:]}", flush=True)
            continue
        r = json.loads(line[0][7:])
        rows.append(r)
        print(
            f"  level {L} done: N={r['n_vertices']} steps={r['n_steps']} "
            f"t_conv={r['t_conv']:.2f}s cpu={r['cpu_conv']:.2f}s load={r['load_after'][0]:.2f}",
            flush=True,
        )
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return report(rows)


def report(rows):
    """Print the per-level table, the cost exponents and the targets; 1 if there are no rows."""
    if not rows:
        return 1
    print()
    print(
        "code: "
        + ", ".join(
            f"L{r['level']} {r.get('code', {}).get('head', '?')}"
            f"{'+' + r['code']['dirty'] if r.get('code', {}).get('dirty') else ''}"
            for r in rows
        )
    )
    print(
        "| level | N | steps (rej) | trials | conv | e_b | t_conv s | cpu s "
        "| e_b±1e-8: s (cpu, steps) | import+setup s | post s | per step s "
        "| asm | refill | factor | solves | numpy | peak MB | load1 |"
    )
    print("|" + "---|" * 19)
    for r in rows:
        print(
            f"| {r['level']} | {r['n_vertices']} | {r['n_steps']} ({r['n_rejected']}) "
            f"| {r['trials']} | {'y' if r['converged'] else 'NO'} | {r['e_b']:.6f} "
            f"| {r['t_conv']:.2f} | {r['cpu_conv']:.2f} "
            f"| {r.get('t_eb', math.nan):.2f} ({r.get('cpu_eb', math.nan):.2f}, "
            f"{r.get('steps_eb', 0)}) "
            f"| {r['t_import']:.1f}+{r['t_setup']:.1f} | {r['t_post']:.1f} | {r['t_step']:.4f} | "
            + " | ".join(
                f"{r[k] / max(r['n_steps'], 1):.4f}"
                for k in ("assembly", "set_matrix", "factor", "solves", "numpy")
            )
            + f" | {r['maxrss_mb']:.0f} | {r['load_before'][0]:.1f}/{r['load_after'][0]:.1f} |"
        )
    ns = [r["n_vertices"] for r in rows]
    print()
    for r in rows:
        r["cpu_step"] = r["cpu_conv"] / max(r["n_steps"], 1)
    for key, lab in (
        ("t_step", "per accepted step (wall)"),
        ("t_trial", "per trial (wall)"),
        ("cpu_step", "per accepted step (CPU)"),
    ):
        ts = [r[key] for r in rows]
        loc = ", ".join(
            f"{math.log(ts[i + 1] / ts[i]) / math.log(ns[i + 1] / ns[i]):.2f}"
            for i in range(len(ns) - 1)
        )
        print(f"cost {lab} ~ N^{fit_exponent(ns, ts):.2f} (fit), local exponents: {loc}")
    for key in ("assembly", "factor", "solves", "numpy"):
        ts = [r[key] / max(r["trials"], 1) for r in rows]
        print(f"  {key:8s} per trial ~ N^{fit_exponent(ns, ts):.2f}")
    print()
    print(TARGETS)
    by = {r["level"]: r for r in rows}
    checks = [(4, "t_conv", 2.0, "s"), (5, "t_conv", 10.0, "s")]
    for L, k, lim, u in checks:
        if L in by:
            v = by[L][k]
            c = by[L]["cpu_conv"]
            print(
                f"  level {L}: t_conv {v:.2f} {u} (CPU {c:.2f} {u}) vs < {lim} {u}: "
                f"{'met' if v < lim else 'NOT met'}"
                f"{'' if v < lim or c >= lim else ' (met in CPU time)'}"
            )
    e = fit_exponent(ns, [r["t_step"] for r in rows])
    ec = fit_exponent(ns, [r["cpu_step"] for r in rows])
    print(
        f"  per-step exponent {e:.2f} (wall), {ec:.2f} (CPU) vs <= 1.2: "
        f"{'met' if max(e, ec) <= 1.2 else 'NOT met'}"
    )
    if 5 in by and 6 in by:
        print(
            "  Richardson e_b* from levels 5, 6 (O(h^2)): "
            f"{(4 * by[6]['e_b'] - by[5]['e_b']) / 3:.8f}"
        )
    if 6 in by:
        v = by[6]["maxrss_mb"]
        print(f"  level 6 peak RSS {v:.0f} MB vs < 2048 MB: {'met' if v < 2048 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
