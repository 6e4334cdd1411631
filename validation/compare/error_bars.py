"""Is the FEM's error bar honest? Its estimate beside the true error against the axisymmetric one.

    python -m validation.compare.error_bars --cases free 1.2,0.8 --levels 3 4 --out DIR

Each case runs with ``output.error_bar`` (``fenics_membrane.accuracy``: the final mesh refined
once and relaxed again) and is compared with ``axisym/results.json`` (free ν = 0.8: N = 48;
confined, μ_c = 10³: N = 160). Writes ``DIR/error_bars.csv`` and ``DIR/error_bars.md``: case,
level, vertices, e_b, its true error, its estimate, the same for e_total, honest (true ≤
estimate for both), the run's and the estimate's seconds. Resumable: a case whose summary.json
exists is read.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import pathlib

RESULTS = pathlib.Path(__file__).resolve().parents[1] / "axisym" / "results.json"
TABLE1 = ["1.1,0.9", "1.2,0.9", "1.3,0.9", "1.1,0.8", "1.2,0.8", "1.3,0.8"]
COLUMNS = [
    "case",
    "level",
    "n_vertices",
    "e_b",
    "e_b_true_error",
    "e_b_error",
    "e_total",
    "e_total_true_error",
    "e_total_error",
    "honest",
    "error_method",
    "run_s",
    "error_s",
]


def references() -> dict:
    """{case: (e_b, e_total)} of the axisymmetric reference (free ν = 0.8; Table 1, μ_c = 10³)."""
    refs = {}
    for r in json.loads(RESULTS.read_text())["records"]:
        if r["case"] == "free-prolate" and abs(r["nu"] - 0.8) < 1e-9:
            refs["free"] = (r["e_b"], r["e_total"])
        if r["case"].startswith("confined") and r["mu_c"] == 1000.0 and r["resolution"] == 160:
            refs[f"{r['a']:g},{r['v']:g}"] = (r["e_b"], r["e_total"])
    return refs


def case_params(case: str, level: int, out: str):
    """The RunParams of a case: free ν = 0.8 from its spheroid, or the Table 1 protocol."""
    from fenics_membrane.params import RunParams
    from fenics_membrane.studies.table1 import table1_params

    if case == "free":
        return RunParams.from_dict(
            {
                "target": {"a": 1.0, "v": 0.8},
                "container": {"enabled": False},
                "initial": {"shape": "prolate", "level": level},
                "output": {"out": out, "picture": False, "error_bar": True},
            }
        )
    a, v = map(float, case.split(","))
    p = table1_params(level)((a, v))
    return p.replace("output", out=out, picture=False, error_bar=True)


def run_case(case: str, level: int, out: str) -> dict:
    """The row of one case and level (run, or read from ``out/summary.json``)."""
    path = os.path.join(out, "summary.json")
    if not os.path.exists(path):
        from fenics_membrane.simulation import run

        run(case_params(case, level, out), progress=False)
    s = json.loads(pathlib.Path(path).read_text())
    ref_b, ref_t = references()[case]
    true_b, true_t = abs(s["e_b"] - ref_b), abs(s["e_total"] - ref_t)
    est_b, est_t = s.get("e_b_error"), s.get("e_total_error")
    honest = None if est_b is None else bool(true_b <= est_b and true_t <= est_t)
    return {
        "case": case,
        "level": level,
        "n_vertices": s["n_vertices"],
        "e_b": s["e_b"],
        "e_b_true_error": true_b,
        "e_b_error": est_b,
        "e_total": s["e_total"],
        "e_total_true_error": true_t,
        "e_total_error": est_t,
        "honest": honest,
        "error_method": s.get("error_method"),
        "run_s": s["wall_s"],
        "error_s": s.get("error_s"),
    }


def _num(x, fmt):
    return "—" if x is None else format(x, fmt)


def write_md(rows: list[dict], path: str) -> None:
    """``error_bars.md``: one table row per case and level, then how many are honest."""
    head = "| case | level | vertices | e_b | true error | estimate | e_total | true error | "
    head += "estimate | honest | run s | estimate s |"
    lines = [
        "# Error bars against the axisymmetric reference",
        "",
        head,
        "|" + "---|" * 12,
    ]
    for r in rows:
        honest = {True: "yes", False: "**no**", None: r["error_method"]}[r["honest"]]
        lines.append(
            f"| {r['case']} | {r['level']} | {r['n_vertices']} | {r['e_b']:.6f} | "
            f"{r['e_b_true_error']:.2e} | {_num(r['e_b_error'], '.2e')} | {r['e_total']:.6f} | "
            f"{r['e_total_true_error']:.2e} | {_num(r['e_total_error'], '.2e')} | {honest} | "
            f"{r['run_s']:.1f} | {_num(r['error_s'], '.1f')} |"
        )
    n = sum(r["honest"] is True for r in rows)
    lines += [
        "",
        f"{n} of {len(rows)} estimates honest (true error ≤ estimate for e_b and e_total).",
    ]
    pathlib.Path(path).write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    """Run (or read) the cases and write the two tables; exit 1 if an estimate is not honest."""
    ap = argparse.ArgumentParser(
        prog="python -m validation.compare.error_bars", description=__doc__
    )
    ap.add_argument("--cases", nargs="+", default=["free", *TABLE1], help="free or a,v")
    ap.add_argument("--levels", nargs="+", type=int, default=[3, 4])
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    rows = [
        run_case(case, level, os.path.join(args.out, f"{case.replace(',', '_')}_L{level}"))
        for level in args.levels
        for case in args.cases
    ]
    with open(os.path.join(args.out, "error_bars.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    write_md(rows, os.path.join(args.out, "error_bars.md"))
    print(pathlib.Path(args.out, "error_bars.md").read_text(), end="")
    return 0 if all(r["honest"] is not False for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
