#!/usr/bin/env python3
"""Table 1 with the Newton–KKT finish against the flow alone: same e_b, and at what cost.

    export XDG_CACHE_HOME=$PWD/.cache OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
    .venv/bin/python benchmarks/bench_finish.py --levels 3                 # ~1 min
    .venv/bin/python benchmarks/bench_finish.py --levels 3 --cases 1.2,0.8  # one case
    .venv/bin/python benchmarks/bench_finish.py --out results/bench_finish \
        --json benchmarks/data/finish_l5.json                             # level 5, ~40 min
    .venv/bin/python benchmarks/bench_finish.py --report benchmarks/data/finish_l5.json

The six cases of ``fenics-membrane table1`` (``studies.table1.TABLE1_CASES``, (a, v) ∈
{1.1, 1.2, 1.3} × {0.9, 0.8}) with the study's protocol (``TABLE1_PROTOCOL``: seed dimple,
growth ramp, step limit), each run twice by ``fenics-membrane run`` in a subprocess, one process
at a time:

* ``flow``: ``--finish flow``, the gradient flow to stationarity ``--tol``;
* ``newton``: ``--finish newton``, the flow to stationarity 10⁻² after the ramp, then
  Newton–KKT to ``--tol`` (docs/design/newton.md#which-fixed-point).

Both get the same tight ``--tol`` (default 10⁻⁸, the study's default is 10⁻⁶) so that both end
at the same stationarity, and ``--no-picture``. The study's ``output.error_bar`` is left out
unless ``--error-bar``: without ``--accuracy`` it estimates e_b's discretisation error on a
refined copy after the run and leaves e_b as it is (``accuracy.with_error_bar``), so it would
only add time. Reported per case: accepted flow steps, the run's own ``wall_s`` (set-up to
summary; imports and JIT-cache load excluded), e_b = E/8π of each and |Δe_b|, the final
stationarity (κ/R³), remeshes, and whether each summary is ``valid`` (converged, no
self-intersections). Claim checked: |Δe_b| ≤ 10⁻⁶ for every case.

Resumable: a run whose directory ``OUT/L<level>/<case>/<finish>`` has a ``summary.json`` is not
run again; its load averages and code hash are those stored beside it when it ran
(``<finish>.bench.json``). The JSON (``--json``, default ``OUT/finish.json``) is rewritten after
every run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from provenance import provenance

from fenics_membrane.studies.sweep import case_name
from fenics_membrane.studies.table1 import TABLE1_CASES, TABLE1_PROTOCOL

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EB_AGREEMENT = 1e-6  # the claim: Table 1's e_b the same with either finish to this
FINISHES = ("flow", "newton")
# TABLE1_PROTOCOL's fields as `run` options; a field missing here stops the benchmark
PROTOCOL_FLAGS = {
    ("initial", "seed_depth"): "--seed-depth",
    ("stepper", "ramp_steps"): "--ramp-steps",
    ("stepper", "max_steps"): "--max-steps",
}
SKIPPED = {("stepper", "finish"): "set per run", ("output", "error_bar"): "--error-bar"}


def protocol_flags(error_bar: bool) -> list[str]:
    """``fenics-membrane run`` options for ``TABLE1_PROTOCOL`` (``--finish`` set per run)."""
    flags = []
    for sec, fields in TABLE1_PROTOCOL.items():
        for name, value in fields.items():
            if (sec, name) in SKIPPED:
                continue
            if (sec, name) not in PROTOCOL_FLAGS:
                raise SystemExit(f"bench_finish: no run option for TABLE1_PROTOCOL {sec}.{name}")
            flags += [PROTOCOL_FLAGS[sec, name], str(value)]
    if error_bar and TABLE1_PROTOCOL.get("output", {}).get("error_bar"):
        flags.append("--error-bar")
    return flags


def run_once(case: tuple, level: int, finish: str, out: str, tol: float, flags: list) -> dict:
    """One ``fenics-membrane run`` of ``case`` into ``out`` (skipped if it has a summary).

    Returns:
        {"summary": summary.json as a dict (None if the run wrote none), "bench": load average
        before and after, process wall seconds, return code, code provenance, command}.
    """
    side = out + ".bench.json"
    if os.path.exists(os.path.join(out, "summary.json")):
        bench = json.load(open(side)) if os.path.exists(side) else {"resumed": True}
        return {"summary": json.load(open(os.path.join(out, "summary.json"))), "bench": bench}
    a, v = case
    cmd = [sys.executable, "-m", "fenics_membrane.cli", "run", "--area", f"{a:g}"]
    cmd += ["--volume", f"{v:g}", "--level", str(level), *flags, "--tol", f"{tol:g}"]
    cmd += ["--finish", finish, "--no-picture", "--quiet", "--out", out]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")]))
    for k, val in (("OMP_NUM_THREADS", "1"), ("OPENBLAS_NUM_THREADS", "1")):
        env.setdefault(k, val)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    bench = {"load_before": os.getloadavg(), "code": provenance(), "command": cmd[2:]}
    t0 = time.perf_counter()
    with open(out + ".log", "w") as log:
        rc = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
    bench.update(process_s=time.perf_counter() - t0, load_after=os.getloadavg(), rc=rc)
    with open(side, "w") as f:
        json.dump(bench, f, indent=1)
    path = os.path.join(out, "summary.json")
    return {"summary": json.load(open(path)) if os.path.exists(path) else None, "bench": bench}


FIELDS = (
    "e_b",
    "e_total",
    "stationarity",
    "step_stationarity",
    "converged",
    "valid",
    "status",
    "n_steps",
    "n_rejected",
    "wall_s",
    "stepping_s",
    "newton_iterations",
    "newton_factorisations",
    "newton_converged",
    "newton_s",
    "newton_history",
    "remeshes",
    "n_vertices",
    "self_intersections",
)


def row_of(case: tuple, level: int, runs: dict) -> dict:
    """One case's row: each finish's summary fields and bench record, and |Δe_b|."""
    row: dict = {"a": case[0], "v": case[1], "level": level}
    for finish, r in runs.items():
        s = r["summary"] or {}
        row[finish] = {k: s.get(k) for k in FIELDS} | r["bench"]
        row[finish]["stability"] = (s.get("stability") or {}).get("kind")
    eb = [row[f]["e_b"] for f in FINISHES if f in row]
    row["de_b"] = abs(eb[1] - eb[0]) if len(eb) == 2 and None not in eb else None
    return row


def bench(levels, cases, tol: float, out: str, json_path: str, error_bar: bool) -> dict:
    """Run (or resume) every level and case, flow then newton; the JSON after every run."""
    flags = protocol_flags(error_bar)
    data = {
        "benchmark": "bench_finish",
        "cores": os.cpu_count(),
        "code": provenance(),
        "tol": tol,
        "protocol": flags,
        "load_start": os.getloadavg(),
        "rows": [],
    }
    for level in levels:
        for case in cases:
            runs = {}
            for finish in FINISHES:
                d = os.path.join(out, f"L{level}", case_name(case), finish)
                runs[finish] = run_once(case, level, finish, d, tol, flags)
                print(f"L{level} {case} {finish}: done", file=sys.stderr, flush=True)
            data["rows"].append(row_of(case, level, runs))
            data["load_end"] = os.getloadavg()
            with open(json_path, "w") as f:
                json.dump(data, f, indent=1)
    return data


def _num(x, fmt: str) -> str:
    return "—" if x is None else format(x, fmt)


def report(data: dict) -> int:
    """Print the table and the verdict; 1 if some case differs by more than EB_AGREEMENT."""
    print(
        f"# bench_finish: tol {data['tol']:g}, code {data['code']}, "
        f"load {data['load_start'][0]:.2f} → {data.get('load_end', [float('nan')])[0]:.2f}"
    )
    head = "| level | (a, v) | flow steps | flow wall s | newton steps + it. | newton wall s "
    head += "| e_b flow | e_b newton | abs Δe_b | stat. flow | stat. newton | remeshes | valid |"
    print(head)
    print("|" + "---|" * head.count(" |"))
    worst = 0.0
    for r in data["rows"]:
        f, n = r["flow"], r["newton"]
        it = n.get("newton_iterations")
        nsteps = f"{n['n_steps']} + {it}" + ("" if n.get("newton_converged") else " (no conv.)")
        valid = "/".join("yes" if x.get("valid") else "no" for x in (f, n))
        print(
            f"| {r['level']} | ({r['a']:g}, {r['v']:g}) | {f['n_steps']} | "
            f"{_num(f['wall_s'], '.0f')} | {nsteps} | {_num(n['wall_s'], '.0f')} | "
            f"{_num(f['e_b'], '.10f')} | {_num(n['e_b'], '.10f')} | {_num(r['de_b'], '.1e')} | "
            f"{_num(f['stationarity'], '.1e')} | {_num(n['stationarity'], '.1e')} | "
            f"{f['remeshes']}/{n['remeshes']} | {valid} |"
        )
        worst = max(worst, r["de_b"] if r["de_b"] is not None else float("inf"))
    ok = worst <= EB_AGREEMENT
    print(f"largest |Δe_b| {worst:.1e} against {EB_AGREEMENT:g}: " + ("met" if ok else "missed"))
    return 0 if ok else 1


def parse_case(text: str) -> tuple[float, float]:
    """``"1.2,0.8"`` → (1.2, 0.8), one of TABLE1_CASES."""
    try:
        a, v = (float(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a case is a,v (e.g. 1.2,0.8), got {text!r}") from None
    if (a, v) not in TABLE1_CASES:
        raise argparse.ArgumentTypeError(f"({a:g}, {v:g}) is not a Table 1 case")
    return a, v


def main(argv=None) -> int:
    """Run (or read) the benchmark and print its table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", "--level", type=int, nargs="+", default=[5])
    ap.add_argument("--cases", type=parse_case, nargs="+", default=TABLE1_CASES, metavar="A,V")
    ap.add_argument("--tol", type=float, default=1e-8, help="stationarity for both finishes")
    ap.add_argument("--out", default="results/bench_finish", help="the runs' directories")
    ap.add_argument("--json", help="write the rows here (default OUT/finish.json)")
    ap.add_argument("--error-bar", action="store_true", help="keep the study's --error-bar")
    ap.add_argument("--report", metavar="JSON", help="only print the table of a saved --json")
    a = ap.parse_args(argv)
    if a.report:
        with open(a.report) as f:
            return report(json.load(f))
    os.makedirs(a.out, exist_ok=True)
    json_path = a.json or os.path.join(a.out, "finish.json")
    return report(bench(a.levels, a.cases, a.tol, a.out, json_path, a.error_bar))


if __name__ == "__main__":
    sys.exit(main())
