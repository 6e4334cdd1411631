"""``fenics-membrane status``: a run's standing read from the files it leaves, the way a person
looks at a long run or a sweep from another shell."""

import json
import math
import os

import pytest

from fenics_membrane import cli
from fenics_membrane.errors import InputError
from fenics_membrane.geometry import surface
from fenics_membrane.io import write_checkpoint, write_summary
from fenics_membrane.params import RunParams
from fenics_membrane.solve.step_records import StepState
from fenics_membrane.studies.status import run_dirs, run_status, status_line


def _checkpoint(d, step=140, ramp_s=0.5, energy=8 * math.pi * 2.25, max_steps=900):
    """A checkpoint as ``simulation.run`` writes it: the real StepState and RunParams dicts."""
    os.makedirs(d, exist_ok=True)
    x, cells = surface.icosphere(1)
    st = StepState(
        step=step,
        phase="normal",
        ramp_s=ramp_s,
        stationarity=3.5e-3,
        energy=energy,
        rejected=7,
        remeshes=2,
    )
    p = RunParams().replace("stepper", max_steps=max_steps, tol=1e-6)
    write_checkpoint(os.path.join(d, "checkpoint.npz"), x, cells, st.to_dict(), p.to_dict())


def _summary(d, **fields):
    s = {
        "status": "finished",
        "converged": True,
        "valid": True,
        "n_steps": 512,
        "shape_class": "axisymmetric",
        "e_b": 1.5,
        "e_total": 1.75,
        "stationarity": 4e-7,
        "tol": 1e-6,
        "self_intersections": 0,
        "wall_s": 12.0,
        **fields,
    }
    write_summary(os.path.join(d, "summary.json"), s)


def _age(path, seconds_ago):
    t = os.path.getmtime(path) - seconds_ago
    os.utime(path, (t, t))


def test_a_run_in_progress_is_read_from_its_checkpoint(tmp_path):
    _checkpoint(tmp_path, step=140, ramp_s=0.5, energy=8 * math.pi * 2.25, max_steps=900)
    s = run_status(str(tmp_path))
    assert s["state"] == "unfinished"
    assert (s["step"], s["max_steps"], s["phase"], s["tol"]) == (140, 900, "normal", 1e-6)
    assert s["e_total"] == pytest.approx(2.25, rel=1e-14)  # E/8π
    line = status_line(s)
    assert "step 140 of 900" in line and "ramp 50 %" in line and "e_total 2.250000" in line
    assert "normal-only steps" in line and "stationarity 3.5e-03" in line


def test_a_summary_newer_than_the_checkpoint_means_ended_and_an_older_one_a_restart(tmp_path):
    _checkpoint(tmp_path, ramp_s=1.0)
    _summary(tmp_path, status="interrupted", converged=False, shape_class=None)
    _age(tmp_path / "checkpoint.npz", 5)  # run() writes the checkpoint, then the summary
    s = run_status(str(tmp_path))
    assert s["state"] == "ended"
    assert status_line(s) == (
        f"{tmp_path}: interrupted, NOT converged, 512 steps, unclassified, "
        "e_b 1.500000, e_total 1.750000, 0 self-intersections"
    )
    _age(tmp_path / "summary.json", 60)  # a restart has written checkpoints since
    s = run_status(str(tmp_path))
    assert s["state"] == "unfinished" and "ramp" not in status_line(s)


def test_a_sweep_directory_lists_every_run_below_it_and_skips_the_frames(tmp_path):
    for name in ["a1.1_v0.9", "a1.2_v0.8", "dimple_L4/a1.6_v0.7"]:
        _checkpoint(tmp_path / name)
    (tmp_path / "a1.1_v0.9" / "traj" / "x").mkdir(parents=True)
    _summary(tmp_path / "a1.1_v0.9" / "traj" / "x")  # not a run: inside the frames
    (tmp_path / "empty").mkdir()
    assert run_dirs(str(tmp_path)) == [
        str(tmp_path / n) for n in ["a1.1_v0.9", "a1.2_v0.8", "dimple_L4/a1.6_v0.7"]
    ]


def test_a_truncated_checkpoint_is_reported_not_raised(tmp_path):
    (tmp_path / "checkpoint.npz").write_bytes(b"PK\x03\x04 truncated")
    s = run_status(str(tmp_path))
    assert s["state"] == "unreadable" and "unreadable" in status_line(s)


def test_a_directory_without_runs_is_one_error_line(tmp_path, capsys):
    with pytest.raises(InputError, match="no run in"):
        run_dirs(str(tmp_path))
    assert cli.main(["status", str(tmp_path / "missing")]) == 2
    assert (
        capsys.readouterr().err.strip()
        == f"fenics-membrane: error: not a directory: {tmp_path / 'missing'}"
    )


def test_the_command_prints_one_line_per_run_or_json(tmp_path, capsys):
    _checkpoint(tmp_path / "r1")
    _checkpoint(tmp_path / "r2")
    _summary(tmp_path / "r2")
    _age(tmp_path / "r2" / "checkpoint.npz", 5)
    assert cli.main(["status", str(tmp_path)]) == 0
    *lines, last = capsys.readouterr().out.splitlines()
    assert [l.split(": ")[1].split(",")[0] for l in lines] == ["unfinished", "finished"]
    assert last == "2 runs: 1 ended (1 converged, 1 valid), 1 unfinished, 0 unreadable"
    assert cli.main(["status", "--json", str(tmp_path / "r2")]) == 0
    (r,) = json.loads(capsys.readouterr().out)
    assert (r["state"], r["e_b"], r["n_steps"]) == ("ended", 1.5, 512)
