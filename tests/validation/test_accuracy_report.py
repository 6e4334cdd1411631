"""validation.compare.accuracy, error_bars and error_figure on synthetic summaries (no runs).

The rows' true errors come from the stored axisymmetric reference; the synthetic summaries
sit a chosen distance from it, so honesty is decided by that distance against the estimate.
"""

import csv
import json
import os

import pytest

from validation.compare import accuracy as acc
from validation.compare import error_bars, error_figure


def _summary(case, mesh, dist, est, n=None):
    """A summary.json dict whose e_b, e_total lie ``dist`` below the reference, estimate ``est``."""
    ref_b, ref_t = acc.references()[case]
    return {
        "e_b": ref_b - dist,
        "e_total": ref_t - dist,
        "e_b_error": est,
        "e_total_error": est,
        "error_method": "two-level" if est is not None else "none: test",
        "n_vertices": n or 10 * 4**mesh.level + 2,
        "wall_s": 2.0,
        "adapt_s": 3.0 if mesh.adapt else None,
        "error_s": 1.5,
    }


def _write(root, case, mesh, **kw):
    d = acc.run_dir(root, case, mesh)
    os.makedirs(d)
    with open(os.path.join(d, "summary.json"), "w") as f:
        json.dump(_summary(case, mesh, **kw), f)


def test_references_hold_free_and_the_six_table1_cases():
    refs = acc.references()
    assert set(acc.CASES) <= set(refs)
    # axisymmetric free prolate ν = 0.8 (validation/README.md: 1.38744043)
    assert refs["free"][0] == pytest.approx(1.38744043, abs=1e-7)


def test_mesh_names_and_kinds():
    assert acc.Mesh(4).name == "L4" and acc.Mesh(4).kind == "uniform"
    m = acc.Mesh(3, 3, 8000)
    assert m.name == "L3+a3x8000" and m.kind == "adaptive"
    assert acc.run_dir("out", "1.2,0.8", m) == os.path.join("out", "1.2_0.8_L3+a3x8000")


def test_a_row_is_honest_exactly_when_the_estimate_covers_the_true_error():
    mesh = acc.Mesh(3, 2, 2562)
    refs = acc.references()
    good = acc.row("1.2,0.8", mesh, _summary("1.2,0.8", mesh, 0.01, 0.012), refs)
    assert good["e_b_true_error"] == pytest.approx(0.01)
    assert good["honest"] is True and good["seconds"] == pytest.approx(6.5)
    bad = acc.row("1.2,0.8", mesh, _summary("1.2,0.8", mesh, 0.01, 0.008), refs)
    assert bad["honest"] is False
    none = acc.row("free", acc.Mesh(3), _summary("free", acc.Mesh(3), 0.01, None), refs)
    assert none["honest"] is None
    assert not acc.all_honest([good, bad]) and acc.all_honest([good, none])
    text = acc.markdown([good, bad, none])
    assert "yes (0.83)" in text and "**no** (1.25)" in text and "no estimate: test" in text
    assert "1 of 3 estimates honest" in text


@pytest.mark.parametrize("est, status", [(0.02, 0), (0.005, 1)])
def test_report_accuracy_only_exit_status(tmp_path, est, status):
    from validation.__main__ import main

    runs = tmp_path / "accuracy_runs"
    for mesh in acc.MESHES:
        _write(runs, "free", mesh, dist=0.01, est=0.02 if mesh.level == 4 else est)
    argv = ["report", "--out", str(tmp_path), "--accuracy-only", "--no-run"]
    assert main(argv + ["--accuracy-cases", "free"]) == status
    rows = json.loads((tmp_path / "accuracy.json").read_text())["rows"]
    assert [r["mesh"] for r in rows] == [m.name for m in acc.MESHES]
    assert "Uniform and adapted meshes" in (tmp_path / "report.md").read_text()
    assert os.path.getsize(tmp_path / "accuracy_error.png") > 5000
    error_figure.main([str(tmp_path / "accuracy.json"), "--out", str(tmp_path / "fig.png")])
    assert os.path.getsize(tmp_path / "fig.png") > 5000


def test_error_bars_entry_point_reads_uniform_levels(tmp_path):
    for level in (3, 4):
        _write(tmp_path, "1.1,0.9", acc.Mesh(level), dist=0.03, est=0.04)
    argv = ["--cases", "1.1,0.9", "--levels", "3", "4", "--out", str(tmp_path)]
    assert error_bars.main(argv) == 0
    rows = list(csv.DictReader(open(tmp_path / "error_bars.csv")))
    assert [r["mesh"] for r in rows] == ["L3", "L4"]
    assert all(r["honest"] == "True" for r in rows)
