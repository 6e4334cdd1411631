"""Real ``mpirun -n 2`` runs against serial runs of the same problem (replicated-data MPI:
MUMPS factors in parallel, rank 0 writes). Same summary to solver round-off."""

import json
import os
import shutil
import subprocess
import sys

import pytest

pytestmark = pytest.mark.mpi

MPIRUN = shutil.which("mpirun")
ENV = dict(
    os.environ,
    OMPI_ALLOW_RUN_AS_ROOT="1",
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
    OMPI_MCA_btl="self,vader",
    OMP_NUM_THREADS="1",
    OPENBLAS_NUM_THREADS="1",
)
CASES = {
    "free": [
        "--area",
        "1",
        "--volume",
        "0.9",
        "--initial",
        "prolate",
        "--no-container",
        "--level",
        "2",
    ],
    # the flow hands over to Newton–KKT (serial LDLᵀ on every rank's replicated data)
    "free-newton": [
        "--area",
        "1",
        "--volume",
        "0.9",
        "--initial",
        "prolate",
        "--no-container",
        "--level",
        "2",
        "--finish",
        "newton",
    ],
    # 60 steps of the growth protocol (not converged: the comparison is step by step)
    "confined": [
        "--area",
        "1.1",
        "--volume",
        "0.9",
        "--level",
        "3",
        "--seed-depth",
        "0.2",
        "--ramp-steps",
        "40",
        "--max-steps",
        "60",
    ],
}


def run(args, out, ranks):
    cmd = [
        sys.executable,
        "-m",
        "fenics_membrane.cli",
        "run",
        *args,
        "--out",
        str(out),
        "--quiet",
        "--no-picture",
    ]
    if ranks > 1:
        cmd = [MPIRUN, "-n", str(ranks)] + cmd
    r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return r, json.loads((out / "summary.json").read_text())


@pytest.mark.skipif(MPIRUN is None, reason="mpirun not installed")
@pytest.mark.parametrize("case", sorted(CASES))
def test_two_ranks_give_the_serial_summary(case, tmp_path):
    _, serial = run(CASES[case], tmp_path / "serial", 1)
    r, parallel = run(CASES[case], tmp_path / "parallel", 2)
    assert parallel["n_ranks"] == 2 and serial["n_ranks"] == 1
    assert r.stdout.count("summary:") == 1  # one rank talks
    assert parallel["n_steps"] == serial["n_steps"]
    assert parallel["e_b"] == pytest.approx(serial["e_b"], rel=1e-8)
    for key in ("a", "v", "tension", "pressure", "max_radius"):
        assert parallel[key] == pytest.approx(serial[key], rel=1e-6, abs=1e-9)
    assert parallel["self_intersections"] == serial["self_intersections"] == 0
    if serial["finish"] == "newton":
        assert parallel["newton_converged"] and serial["newton_converged"]
        assert parallel["newton_iterations"] == serial["newton_iterations"]
        assert parallel["stability"]["kind"] == serial["stability"]["kind"]
        assert parallel["stability"]["eigenvalues"] == pytest.approx(
            serial["stability"]["eigenvalues"], rel=1e-8
        )


# ---------------------------------------------------------------- sweeps over MPI groups

# 12 steps, not continued (the continuation of such unconverged level-2 shapes amplifies MUMPS's
# 2-rank rounding in the slice measures beyond 1e-6; continuation is tested serially in test_sweep)
GRID = [
    "phase-diagram",
    "--a",
    "1.1,1.2",
    "--v",
    "0.8",
    "--level",
    "2",
    "--max-steps",
    "12",
    "--continue-factor",
    "1",
]
SAME_AS_SERIAL = (
    "e_b",
    "reduced_volume",
    "stationarity",
    "n_steps",
    "shape_class",
    "measured_class",
    "self_intersections",
    "converged",
    "sheets",
    "axisymmetry_deviation",
    "n_vertices",
)


def sweep(out, ranks, *extra):
    cmd = [sys.executable, "-m", "fenics_membrane.cli", *GRID, "--out", str(out), *extra]
    if ranks > 1:
        cmd = [MPIRUN, "-n", str(ranks)] + cmd
    return subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=600)


def table(out):
    import csv

    with open(out / "phase_diagram.csv") as f:
        return {(r["a"], r["v"]): r for r in csv.DictReader(f)}


def assert_same_rows(got, ref, rel):
    assert sorted(got) == sorted(ref) == [("1.1", "0.8"), ("1.2", "0.8")]
    for pt in ref:
        for key in SAME_AS_SERIAL:
            g, r = got[pt][key], ref[pt][key]
            try:
                assert float(g) == pytest.approx(float(r), rel=rel, abs=1e-12), (pt, key)
            except ValueError:
                assert g == r, (pt, key)


@pytest.mark.skipif(MPIRUN is None, reason="mpirun not installed")
def test_phase_diagram_over_mpi_groups_matches_serial_and_resumes(tmp_path):
    serial = sweep(tmp_path / "s", 1)
    assert serial.returncode in (0, 1), serial.stderr[-2000:]
    ref = table(tmp_path / "s")
    # two groups of one rank: one point each, every point's run on its own 1-rank communicator
    par = sweep(tmp_path / "p", 2)
    assert par.returncode == serial.returncode, par.stderr[-2000:]
    assert par.stdout.count("phase-diagram:") == 1  # world rank 0 reports
    assert_same_rows(table(tmp_path / "p"), ref, rel=1e-12)
    for case in ("a1.1_v0.8", "a1.2_v0.8"):
        assert json.loads((tmp_path / "p" / case / "summary.json").read_text())["n_ranks"] == 1
        assert (tmp_path / "p" / case / "run.log").stat().st_size > 0
    # resume with one group of two ranks: only the point without a summary runs (MUMPS on 2 ranks)
    kept = tmp_path / "p" / "a1.1_v0.8" / "summary.json"
    t_kept = kept.stat().st_mtime_ns
    (tmp_path / "p" / "a1.2_v0.8" / "summary.json").unlink()
    res = sweep(tmp_path / "p", 2, "--ranks-per-point", "2")
    assert res.returncode == serial.returncode, res.stderr[-2000:]
    assert (
        "a1.1_v0.8: finished earlier, skipped" in res.stderr
        and "a1.2_v0.8: finished earlier" not in res.stderr
    )
    assert kept.stat().st_mtime_ns == t_kept
    assert json.loads((tmp_path / "p" / "a1.2_v0.8" / "summary.json").read_text())["n_ranks"] == 2
    assert_same_rows(table(tmp_path / "p"), ref, rel=1e-6)


@pytest.mark.skipif(MPIRUN is None, reason="mpirun not installed")
@pytest.mark.parametrize(
    "extra, message",
    [
        (["--workers", "2"], "--workers 2 cannot be combined with MPI groups (mpirun -n 2)"),
        (
            ["--ranks-per-point", "3"],
            "--ranks-per-point 3 must be a positive divisor of the number of MPI ranks (2)",
        ),
    ],
)
def test_mpi_sweep_bad_options_one_line(extra, message, tmp_path):
    r = sweep(tmp_path, 2, *extra)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    # the tool's own lines only (mpirun adds its own note)
    ours = [l for l in r.stderr.splitlines() if l.startswith("fenics-membrane")]
    assert len(ours) == 1 and ours[0].startswith("fenics-membrane: error: ") and message in ours[0]
    assert not (tmp_path / "a1.1_v0.8").exists()
