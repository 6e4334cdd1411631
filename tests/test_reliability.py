"""Nothing lost: a run directory has one writer, and a run killed at any moment (SIGKILL, no
chance to clean up) leaves only readable files from which ``--restart`` goes on."""

import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from fenics_membrane.errors import InputError
from fenics_membrane.io import LOCK_NAME, lock_holder, read_checkpoint, run_dir_lock
from tests.cli.conftest import EXE, FREE_RUN

# a free level-2 run (tests/cli's) whose tolerance is out of reach: it steps until it is stopped
ENDLESS = FREE_RUN + ["--tol", "1e-30", "--max-steps", "1000000"]


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _write_lock(d, pid, host=None):
    (d / LOCK_NAME).write_text(json.dumps({"pid": pid, "host": host or socket.gethostname()}))


def test_a_live_lock_is_refused_and_a_stale_one_taken_over(tmp_path):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        _write_lock(tmp_path, sleeper.pid)
        assert lock_holder(str(tmp_path)) == {"pid": sleeper.pid, "host": socket.gethostname()}
        with pytest.raises(
            InputError,
            match=rf"^output directory {tmp_path} is in use by process "
            rf"{sleeper.pid} on ",
        ):
            with run_dir_lock(str(tmp_path)):
                pass
    finally:
        sleeper.kill()
        sleeper.wait()
    _write_lock(tmp_path, _dead_pid())  # a run killed by SIGKILL left it
    assert lock_holder(str(tmp_path)) is None
    with run_dir_lock(str(tmp_path)):
        assert json.loads((tmp_path / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert not (tmp_path / LOCK_NAME).exists()  # released
    _write_lock(tmp_path, _dead_pid(), host="elsewhere")  # another host's pid cannot be tested
    with pytest.raises(InputError, match="is in use by process"):
        with run_dir_lock(str(tmp_path)):
            pass


def test_a_second_run_on_one_out_is_refused(tmp_path):
    """Two runs on one --out once interleaved their files; the second now stops at once."""
    out = tmp_path / "run"
    first = subprocess.Popen(
        EXE + ENDLESS + ["--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        t0 = time.time()
        while not (out / "checkpoint.npz").exists() and time.time() - t0 < 120:
            time.sleep(0.05)
        assert (out / LOCK_NAME).exists()
        second = subprocess.run(EXE + ENDLESS + ["--out", str(out)], capture_output=True, text=True)
        assert second.returncode == 2
        assert second.stderr.splitlines() == [
            f"fenics-membrane: error: output directory {out} is in use by process {first.pid} on "
            f"{socket.gethostname()} (lock file {out / LOCK_NAME}); give another --out, or wait "
            "for that run to end"
        ]
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=120)
    assert first.returncode == 130 and not (out / LOCK_NAME).exists()


def _readable(out):
    """Every file a run leaves in ``out`` reads; returns the checkpoint's step."""
    x, c, state, params = read_checkpoint(str(out))
    assert np.all(np.isfinite(x)) and c.shape[1] == 3 and params["target"]["v"] == 0.9
    pvd = out / "trajectory.pvd"
    if pvd.exists():
        for d in ET.parse(pvd).getroot().iter("DataSet"):
            assert len(meshio.read(str(out / d.get("file"))).points) == len(x)
    if (out / "summary.json").exists():
        json.loads((out / "summary.json").read_text())
    if (out / "shape.vtu").exists():
        meshio.read(str(out / "shape.vtu"))
    return state["step"]


def test_sigkill_at_random_moments_leaves_readable_files_and_a_restart_goes_on(tmp_path):
    """Three SIGKILLs at random moments (seeded) of a run that writes a checkpoint every 2 steps
    and a frame every step: after each, every file reads and the stale lock is taken over by
    the restart; the last restart ends at its step limit, beyond every step reached before."""
    rng = random.Random(31)
    out = tmp_path / "run"
    cfg = tmp_path / "c.toml"
    cfg.write_text("[output]\ncheckpoint_every = 2\ntrajectory_every = 1\n")
    cmd = EXE + ENDLESS + ["--config", str(cfg), "--out", str(out)]
    steps = []
    for _kill in range(3):
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t0 = time.time()
        while not (out / "checkpoint.npz").exists() and time.time() - t0 < 120:
            time.sleep(0.02)
        time.sleep(rng.uniform(0.0, 1.5))
        p.send_signal(signal.SIGKILL)
        p.wait()
        assert (out / LOCK_NAME).exists()  # left behind: stale
        steps.append(_readable(out))
        cmd = EXE + ["run", "--restart", str(out), "--quiet", "--no-picture"]
    final = subprocess.run(
        cmd + ["--max-steps", str(steps[-1] + 4)], capture_output=True, text=True
    )
    assert final.returncode == 0, final.stderr
    s = json.loads((out / "summary.json").read_text())
    assert (s["status"], s["n_steps"]) == ("finished", steps[-1] + 4)
    assert steps == sorted(steps)  # each restart went on
    assert _readable(out) == steps[-1] + 4 and not (out / LOCK_NAME).exists()


def test_summary_is_the_last_file_written_and_the_picture_is_named_when_written(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        EXE
        + [
            "run",
            "--area",
            "1",
            "--volume",
            "0.9",
            "--initial",
            "prolate",
            "--no-container",
            "--level",
            "1",
            "--max-steps",
            "3",
            "--quiet",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    mtime = {
        f: os.stat(out / f).st_mtime_ns for f in ("shape.vtu", "checkpoint.npz", "summary.json")
    }
    if (out / "shape.png").exists():
        mtime["shape.png"] = os.stat(out / "shape.png").st_mtime_ns
        assert f"picture: {out / 'shape.png'}" in r.stdout
    else:
        assert "picture:" not in r.stdout
    assert max(mtime, key=mtime.get) == "summary.json"
    assert not [f for f in os.listdir(out) if ".tmp" in f or f == LOCK_NAME]


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_setup_pins_numpy_to_the_systems_own_version():
    """Not a version written into constraints.txt: Debian 13's Python 3.13 has no wheel of
    Debian 12's numpy 1.24.2, and pip tried to build it."""
    system = subprocess.run(
        ["/usr/bin/python3", "-c", "import numpy; print(numpy.__version__)"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    r = subprocess.run(["bash", "dev", "constraints"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert [l for l in r.stdout.splitlines() if l.startswith("numpy")] == [f"numpy=={system}"]
    with open(os.path.join(ROOT, "constraints.txt")) as f:
        assert not [l for l in f if l.startswith("numpy")]


def test_a_picture_that_cannot_be_rendered_leaves_no_file(tmp_path, caplog):
    from fenics_membrane.plotting.render import render_shape

    png = tmp_path / "shape.png"
    assert render_shape(str(tmp_path / "missing.vtu"), str(png)) is False
    assert os.listdir(tmp_path) == [] and "not rendered" in caplog.text
