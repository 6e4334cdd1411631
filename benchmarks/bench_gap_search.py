#!/usr/bin/env python3
"""Cost of watching for self-contact in a plain run, with and without the GapBound skip.

    export XDG_CACHE_HOME=$PWD/.cache OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
    .venv/bin/python benchmarks/bench_gap_search.py             # both cases, ~3 min
    .venv/bin/python benchmarks/bench_gap_search.py --cases golden

``solve/engage.py`` runs the barrier's pair search after every accepted step of a run whose
self-contact is automatic, unless a ``GapBound`` from an earlier search proves its answer
(docs/design/auto.md, "Contact after a crossing"). Two cases, each run three ways, one process
at a time (each in its own subprocess):

* ``free5``: the free prolate ν = 0.8, a = 1, level 5 flow of ``bench_free.py`` (no container);
* ``golden``: the level-3 (1.2, 0.8) default run of ``tests/test_golden.py``;

* ``no-contact``: ``contact.auto`` off (no watching at all);
* ``every``: the pair search after every step (``AutoEngage.gap_reach`` = 0);
* ``skip``: the default, searches skipped while a GapBound holds.

Per run: accepted steps, e_b (the three must agree to every digit), the stepping time
(summary ``stepping_s``), the time inside the watcher (pair search, bound and oracle), the
states searched and those a bound answered for, and the load average before the run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

CASES = ("free5", "golden")
MODES = ("no-contact", "every", "skip")


def params(case: str, mode: str, out: str):
    """The RunParams of one case and mode, writing into ``out``."""
    from fenics_membrane.params import RunParams

    p = RunParams().replace("output", out=out, picture=False, trajectory_every=0)
    if case == "free5":
        p = (
            p.replace("target", a=1.0, v=0.8)
            .replace("initial", shape="prolate", level=5)
            .replace("container", enabled=False)
        )
    else:
        p = p.replace("target", a=1.2, v=0.8).replace("initial", level=3)
    return p.replace("contact", auto=False) if mode == "no-contact" else p


def worker(case: str, mode: str) -> dict:
    """One run in this process; its row."""
    from fenics_membrane.simulation import run
    from fenics_membrane.solve import engage

    rules, watch = [], {"s": 0.0}
    init, observe = engage.AutoEngage.__init__, engage.AutoEngage._watch_contact

    def timed_init(self, *a, **k):
        init(self, *a, **k)
        if mode == "every":
            self.gap_reach = 0.0
        rules.append(self)

    def timed_watch(self, *a, **k):
        t = time.perf_counter()
        try:
            return observe(self, *a, **k)
        finally:
            watch["s"] += time.perf_counter() - t

    engage.AutoEngage.__init__ = timed_init
    engage.AutoEngage._watch_contact = timed_watch
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_gap_") as out:
        s = run(params(case, mode, out), progress=False)
    rule = rules[0] if rules else None
    return {
        "case": case,
        "mode": mode,
        "n_vertices": s["n_vertices"],
        "n_steps": s["n_steps"],
        "e_b": s["e_b"],
        "stepping_s": s["stepping_s"],
        "watch_s": watch["s"],
        "searches": rule.gap_searches if rule else 0,
        "skipped": rule.gap_skips if rule else 0,
        "load": load,
    }


def main() -> None:
    """Run every case and mode in its own subprocess; print the table (and --json)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(*args.worker)))
        return
    rows = []
    print(
        f"{'case':7} {'mode':10} {'N':>6} {'steps':>5} {'e_b':>18} {'stepping':>8} "
        f"{'watch':>7} {'searched':>8} {'skipped':>7} {'load':>5}"
    )
    for case in args.cases:
        for mode in MODES:
            cmd = [sys.executable, __file__, "--worker", case, mode]
            res = subprocess.run(cmd, capture_output=True, text=True, check=True)
            r = json.loads(res.stdout.strip().splitlines()[-1])
            rows.append(r)
            print(
                f"{case:7} {mode:10} {r['n_vertices']:6d} {r['n_steps']:5d} {r['e_b']:18.15f} "
                f"{r['stepping_s']:8.2f} {r['watch_s']:7.2f} {r['searches']:8d} "
                f"{r['skipped']:7d} {r['load']:5.2f}",
                flush=True,
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
