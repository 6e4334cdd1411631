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
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_btl="self,vader", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
CASES = {
    "free": ["--area", "1", "--volume", "0.9", "--initial", "prolate", "--no-container", "--level", "2"],
    # 60 steps of the growth protocol (not converged: the comparison is step by step)
    "confined": ["--area", "1.1", "--volume", "0.9", "--level", "3", "--seed-depth", "0.2",
                 "--ramp-steps", "40", "--max-steps", "60"],
}


def run(args, out, ranks):
    cmd = [sys.executable, "-m", "fenics_membrane.cli", "run", *args, "--out", str(out), "--quiet", "--no-picture"]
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
    assert r.stdout.count("summary:") == 1            # one rank talks
    assert parallel["n_steps"] == serial["n_steps"]
    assert parallel["e_b"] == pytest.approx(serial["e_b"], rel=1e-8)
    for key in ("a", "v", "tension", "pressure", "max_radius"):
        assert parallel[key] == pytest.approx(serial[key], rel=1e-6, abs=1e-9)
    assert parallel["self_intersections"] == serial["self_intersections"] == 0
