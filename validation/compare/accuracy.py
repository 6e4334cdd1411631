"""Uniform and adapted meshes side by side: vertices, seconds, e_b, true error, its estimate.

    python -m validation report --out DIR --accuracy-only [--accuracy-level5]
    python -m validation.compare.error_bars --cases free 1.2,0.8 --levels 3 4 --out DIR

Each case (free ν = 0.8 from its prolate spheroid; the six Table 1 cases by their protocol,
μ_c = 10³) runs on every mesh of ``MESHES`` with ``output.error_bar`` (``fenics_membrane.accuracy``:
the final mesh refined once and relaxed again; docs/design/error_bars.md), the adapted ones with
``--adapt N --adapt-vertices M`` (docs/design/adaptivity.md). The true error is |e − e_ref|
against ``axisym/results.json`` (free: N = 48; confined: N = 160); an estimate is honest when
true ≤ estimate for both e_b and e_total. Run directories ``DIR/<case>_<mesh>/`` are reused
when their ``summary.json`` exists.
"""

from __future__ import annotations

import csv
import json
import math
import os
import pathlib
from dataclasses import dataclass

RESULTS = pathlib.Path(__file__).resolve().parents[1] / "axisym" / "results.json"
CASES = ["free", "1.1,0.9", "1.2,0.9", "1.3,0.9", "1.1,0.8", "1.2,0.8", "1.3,0.8"]
COLUMNS = [
    "case",
    "mesh",
    "kind",
    "level",
    "adapt",
    "adapt_vertices",
    "n_vertices",
    "e_b",
    "e_b_true_error",
    "e_b_error",
    "e_total",
    "e_total_true_error",
    "e_total_error",
    "honest",
    "error_method",
    "seconds",
    "run_s",
    "adapt_s",
    "error_s",
]


@dataclass(frozen=True)
class Mesh:
    """One mesh of the study: a uniform icosphere level, optionally adapted after the run."""

    level: int
    adapt: int = 0
    adapt_vertices: int | None = None

    @property
    def name(self) -> str:
        """'L4' (uniform) or 'L3+a3x8000' (level 3, 3 adapt cycles to 8000 vertices)."""
        tail = f"+a{self.adapt}x{self.adapt_vertices}" if self.adapt else ""
        return f"L{self.level}{tail}"

    @property
    def kind(self) -> str:
        """'uniform' or 'adaptive'."""
        return "adaptive" if self.adapt else "uniform"


UNIFORM = [Mesh(3), Mesh(4)]
LEVEL5 = Mesh(5)
ADAPTIVE = [Mesh(3, 2, 2562), Mesh(3, 3, 8000)]
MESHES = UNIFORM + ADAPTIVE


def references() -> dict:
    """{case: (e_b, e_total)} of the axisymmetric reference (free ν = 0.8; Table 1, μ_c = 10³)."""
    refs = {}
    for r in json.loads(RESULTS.read_text())["records"]:
        if r["case"] == "free-prolate" and abs(r["nu"] - 0.8) < 1e-9:
            refs["free"] = (r["e_b"], r["e_total"])
        if r["case"].startswith("confined") and r["mu_c"] == 1000.0 and r["resolution"] == 160:
            refs[f"{r['a']:g},{r['v']:g}"] = (r["e_b"], r["e_total"])
    return refs


def case_params(case: str, mesh: Mesh, out: str):
    """The RunParams of a case on ``mesh``, with the error bar on and no picture."""
    from fenics_membrane.params import RunParams
    from fenics_membrane.studies.table1 import table1_params

    extra: dict = dict(picture=False, error_bar=True, adapt=mesh.adapt)
    if mesh.adapt_vertices is not None:
        extra["adapt_vertices"] = mesh.adapt_vertices
    if case == "free":
        return RunParams.from_dict(
            {
                "target": {"a": 1.0, "v": 0.8},
                "container": {"enabled": False},
                "initial": {"shape": "prolate", "level": mesh.level},
                "output": {"out": out, "trajectory_every": 0, **extra},
            }
        )
    a, v = map(float, case.split(","))
    p = table1_params(mesh.level)((a, v))
    return p.replace("output", out=out, trajectory_every=0, **extra)


def run_dir(out: str, case: str, mesh: Mesh) -> str:
    """``out/<case>_<mesh>``, e.g. results/accuracy/1.2_0.8_L3+a3x8000."""
    return os.path.join(out, f"{case.replace(',', '_')}_{mesh.name}")


def summary_of(case: str, mesh: Mesh, out: str, run: bool = True) -> dict | None:
    """The summary.json of a case on ``mesh`` (read, else run unless ``run`` is False)."""
    path = os.path.join(run_dir(out, case, mesh), "summary.json")
    if not os.path.exists(path):
        if not run:
            return None
        from fenics_membrane.simulation import run as run_sim

        run_sim(case_params(case, mesh, run_dir(out, case, mesh)), progress=False)
    return json.loads(pathlib.Path(path).read_text())


def row(case: str, mesh: Mesh, s: dict, refs: dict) -> dict:
    """A table row from a summary: true errors against ``refs[case]``, estimate, honesty."""
    ref_b, ref_t = refs[case]
    true_b, true_t = abs(s["e_b"] - ref_b), abs(s["e_total"] - ref_t)
    est_b, est_t = s.get("e_b_error"), s.get("e_total_error")
    honest = None if est_b is None else bool(true_b <= est_b and true_t <= est_t)
    secs = [s.get(k) or 0.0 for k in ("wall_s", "adapt_s", "error_s")]
    return {
        "case": case,
        "mesh": mesh.name,
        "kind": mesh.kind,
        "level": mesh.level,
        "adapt": mesh.adapt,
        "adapt_vertices": mesh.adapt_vertices,
        "n_vertices": s["n_vertices"],
        "e_b": s["e_b"],
        "e_b_true_error": true_b,
        "e_b_error": est_b,
        "e_total": s["e_total"],
        "e_total_true_error": true_t,
        "e_total_error": est_t,
        "honest": honest,
        "error_method": s.get("error_method"),
        "seconds": sum(secs),
        "run_s": secs[0],
        "adapt_s": secs[1],
        "error_s": secs[2],
    }


def build(out: str, cases=CASES, meshes=MESHES, run: bool = True) -> list[dict]:
    """Run (or read) every case on every mesh; the rows, case by case (missing runs skipped)."""
    os.makedirs(out, exist_ok=True)
    refs = references()
    rows = []
    for case in cases:
        for mesh in meshes:
            s = summary_of(case, mesh, out, run)
            if s is not None:
                rows.append(row(case, mesh, s, refs))
    return rows


def _num(x, fmt: str) -> str:
    """``x`` formatted, '—' when it is missing."""
    return "—" if x in (None, "") else format(float(x), fmt)


def _honest(r: dict) -> str:
    """'yes (0.85)' with the larger ratio true/estimate, '**no** (1.20)', or 'no estimate: …'."""
    if r["honest"] is None:
        return "no estimate: " + str(r["error_method"]).removeprefix("none: ").split(" (")[0]
    ratio = max(
        r["e_b_true_error"] / r["e_b_error"] if r["e_b_error"] else math.inf,
        r["e_total_true_error"] / r["e_total_error"] if r["e_total_error"] else math.inf,
    )
    return f"{'yes' if r['honest'] else '**no**'} ({ratio:.2f})"


def markdown(rows: list[dict]) -> str:
    """The section's table, one row per case and mesh, and the count of honest estimates."""
    head = (
        "| case | mesh | vertices | s | e_b | true error e_b | estimate e_b | "
        "true error e_total | estimate e_total | honest (true/estimate) |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['mesh']} | {r['n_vertices']} | {r['seconds']:.1f} | "
            f"{r['e_b']:.6f} | {r['e_b_true_error']:.2e} | {_num(r['e_b_error'], '.2e')} | "
            f"{r['e_total_true_error']:.2e} | {_num(r['e_total_error'], '.2e')} | {_honest(r)} |"
        )
    n = sum(r["honest"] is True for r in rows)
    lines += [
        "",
        f"{n} of {len(rows)} estimates honest (true error ≤ estimate for e_b and e_total);",
        "s = run + adapt cycles + error bar.",
    ]
    return "\n".join(lines) + "\n"


def section(rows: list[dict]) -> str:
    """The report.md section: heading, what the columns are, the table."""
    return (
        "## Uniform and adapted meshes: true error and estimate\n\n"
        "Mesh L<n>: uniform icosphere level n; L3+a<N>x<M>: level 3, then N adapt-relax cycles "
        "to M vertices. True error: |e − e(axisym)| (free ν = 0.8: N = 48; confined μ_c = 10³: "
        "N = 160). Estimate: the run's two-level bar (e_b_error, e_total_error).\n\n"
        + markdown(rows)
    )


def write(rows: list[dict], out: str) -> None:
    """``out/accuracy.csv`` and ``out/accuracy.json`` (the figure's input) from the rows."""
    with open(os.path.join(out, "accuracy.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    pathlib.Path(out, "accuracy.json").write_text(json.dumps({"rows": rows}, indent=1) + "\n")


def all_honest(rows: list[dict]) -> bool:
    """True unless some estimate is below its true error (a missing estimate is not dishonest)."""
    return all(r["honest"] is not False for r in rows)
