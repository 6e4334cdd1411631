"""The grid runner: finished points skipped, interrupted ones resumed from their checkpoint, a
killed sweep stopping its workers, and the per-point log line."""

import concurrent.futures as cf
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from fenics_membrane.analysis.error_estimate import plus_minus
from fenics_membrane.studies import sweep
from fenics_membrane.studies.table1 import table1_params
from fenics_membrane.summary import Summary

FINISHED = {"status": "finished", "e_b": 1.98, "converged": True, "self_intersections": 0}


def test_finished_case_is_skipped(tmp_path, monkeypatch):
    make = table1_params(level=2, max_steps=5)
    done = tmp_path / "a1.2_v0.8"
    done.mkdir()
    (done / "summary.json").write_text(json.dumps(FINISHED))

    def no_pool(*a, **k):
        raise AssertionError("a finished case was run again")

    monkeypatch.setattr(sweep.cf, "ProcessPoolExecutor", no_pool)
    out = sweep.run_grid([(1.2, 0.8)], make, str(tmp_path), workers=2)
    assert out[(1.2, 0.8)]["e_b"] == 1.98
    # ... but not when it was run with other parameters, nor when it did not finish
    (done / "sweep_params.json").write_text(json.dumps(sweep._params_key(make((1.2, 0.8)))))
    assert sweep.is_finished(str(done), make((1.2, 0.8)).replace("output", out=str(done)))
    assert not sweep.is_finished(str(done), make((1.2, 0.8)).replace("container", stiffness=1e4))
    (done / "summary.json").write_text(json.dumps(dict(FINISHED, status="interrupted")))
    assert not sweep.is_finished(str(done))


class _Threads(cf.ThreadPoolExecutor):
    """A thread pool in the place of the process pool (the patched ``_worker`` is seen)."""

    def __init__(self, max_workers, mp_context=None, initializer=None):
        super().__init__(max_workers)


def test_wanted_decides_when_a_worker_comes_free_and_declined_points_are_left_out(
    tmp_path, monkeypatch
):
    """One worker, runs replaced by a stand-in: each point is offered to ``wanted`` in the
    given order, with the summaries so far (the one finished earlier included); the one it
    declines is not run and not in the result."""
    make = table1_params(level=2, max_steps=5)
    first = tmp_path / sweep.case_name((1.1, 0.8))
    first.mkdir()
    (first / "summary.json").write_text(json.dumps(FINISHED))
    (first / "sweep_params.json").write_text(json.dumps(sweep._params_key(make((1.1, 0.8)))))
    started, seen = [], {}

    def stand_in(params, run_dir, comm=None, restart=None):
        started.append(os.path.basename(run_dir))
        return Summary.from_json(FINISHED)

    def wanted(pt, done):
        seen[pt] = list(done)
        return pt != (1.4, 0.8)

    monkeypatch.setattr(sweep.cf, "ProcessPoolExecutor", _Threads)
    monkeypatch.setattr(sweep, "_worker", stand_in)
    pts = [(1.1, 0.8), (1.3, 0.8), (1.4, 0.8), (1.2, 0.8)]
    out = sweep.run_grid(pts, make, str(tmp_path), workers=1, wanted=wanted)
    assert started == ["a1.3_v0.8", "a1.2_v0.8"]
    assert list(out) == [(1.1, 0.8), (1.3, 0.8), (1.2, 0.8)]
    assert seen == {
        (1.3, 0.8): [(1.1, 0.8)],
        (1.4, 0.8): [(1.1, 0.8), (1.3, 0.8)],
        (1.2, 0.8): [(1.1, 0.8), (1.3, 0.8)],
    }


def test_two_workers_run_two_points_at_once(tmp_path, monkeypatch):
    """Two workers, two stand-in runs that each wait for the other to have started (a barrier
    with a timeout): both finish, so both ran at the same time."""
    together = threading.Barrier(2, timeout=20)

    def stand_in(params, run_dir, comm=None, restart=None):
        together.wait()
        return Summary.from_json(FINISHED)

    monkeypatch.setattr(sweep.cf, "ProcessPoolExecutor", _Threads)
    monkeypatch.setattr(sweep, "_worker", stand_in)
    pts = [(1.2, 0.8), (1.3, 0.8)]
    out = sweep.run_grid(pts, table1_params(level=2, max_steps=5), str(tmp_path), workers=2)
    assert [s["status"] for s in out.values()] == ["finished", "finished"]


def test_a_point_interrupted_mid_run_goes_on_from_its_checkpoint(small_run, tmp_path, monkeypatch):
    """A sweep killed while a point ran: the next call continues that point from its own
    checkpoint (step 20 of 25) instead of starting it again, and ends where the uninterrupted
    run (``small_run``, the same parameters) ends."""
    from fenics_membrane import simulation

    make = table1_params(level=2, max_steps=25)
    d = tmp_path / "a1.2_v0.8"
    real = simulation.write_checkpoint

    def interrupt_after_first(*args, **kwargs):
        real(*args, **kwargs)
        monkeypatch.setattr(simulation, "write_checkpoint", real)
        raise KeyboardInterrupt

    monkeypatch.setattr(simulation, "write_checkpoint", interrupt_after_first)
    part = sweep._worker(make((1.2, 0.8)).replace("output", out=str(d)).to_dict(), str(d))
    assert part["status"] == "interrupted" and part["n_steps"] == 20
    res = sweep.run_grid([(1.2, 0.8)], make, str(tmp_path), workers=1)[(1.2, 0.8)]
    assert "continuing " + str(d) in (d / "run.log").read_text()
    ref = small_run[1]
    assert (res["status"], res["n_steps"]) == ("finished", 25)
    assert res["e_b"] == pytest.approx(ref["e_b"], abs=1e-12)


ORPHANED_PARENT = """
import sys
from fenics_membrane.studies import sweep
from fenics_membrane.params import RunParams
if __name__ == "__main__":   # a free prolate vesicle, level 2, stepping to an unreachable tol
    p = RunParams.from_dict({"target": {"a": 1.0, "v": 0.9},
                             "initial": {"shape": "prolate", "level": 2},
                             "container": {"enabled": False},
                             "stepper": {"max_steps": 10 ** 6, "tol": 1e-30},
                             "output": {"picture": False}})
    sweep.run_grid([(1.0, 0.9)], lambda pt: p, sys.argv[1], workers=1)
"""


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize(
    "how", ["kill -9 the sweep", "SIGTERM the group", "kill -9 the sweep started in background"]
)
def test_killing_a_sweep_stops_its_worker_with_its_checkpoint(tmp_path, how):
    """``kill -9`` of the sweep's own process (its worker, orphaned, notices), or SIGTERM to the
    whole process group (a scheduler, ``timeout``): the worker stops the point as on Ctrl-C
    (checkpoint and an 'interrupted' summary) and exits, instead of running on alone or dying
    without its summary (the point's tolerance is out of reach, so only that can end it). Also
    when the sweep ignores SIGINT, as a background job (``cmd &``, ``nohup``) does."""
    script = tmp_path / "parent.py"
    script.write_text(ORPHANED_PARENT)
    d = tmp_path / "grid" / "a1_v0.9"
    p = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / "grid")],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=_ignore_sigint if how.endswith("background") else None,
    )
    try:
        assert _wait_for(lambda: (d / "checkpoint.npz").exists(), 180)
        if how.startswith("kill -9"):
            p.kill()
        else:
            os.killpg(p.pid, signal.SIGTERM)
        p.wait()
        assert _wait_for(lambda: (d / "summary.json").exists(), 60)
        s = json.loads((d / "summary.json").read_text())
        assert s["status"] == "interrupted" and s["n_steps"] >= 20
        assert _wait_for(lambda: not _group_alive(p.pid), 60)  # the worker has exited
    finally:
        if _group_alive(p.pid):
            os.killpg(p.pid, signal.SIGKILL)


def _wait_for(cond, seconds):
    t0 = time.time()
    while not cond():
        if time.time() - t0 > seconds:
            return False
        time.sleep(0.1)
    return True


def _group_alive(pgid) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


DONE = {"status": "finished", "converged": True, "e_b": 1.97603, "wall_s": 26.0}


def _done_lines(caplog, *extras) -> list[str]:
    """The sweep's per-point log lines of DONE with each dict of ``extras`` added."""
    with caplog.at_level("INFO", logger=sweep.log.name):
        for extra in extras:
            sweep._log_done("a1.2_v0.8", Summary.from_json(dict(DONE, **extra)), 0.0)
    return caplog.messages[-len(extras) :]


def test_the_per_point_log_line_shows_e_b_with_its_error_bar(caplog):
    """The sweep's line per finished point: e_b ± e_b_error when known, bare e_b otherwise."""
    with_bar, bare = _done_lines(caplog, {"e_b_error": 0.00031}, {})
    assert f"converged, e_b {plus_minus(1.97603, 0.00031)}, " in with_bar
    assert "converged, e_b 1.9760, " in bare and "±" not in bare


def test_the_per_point_log_line_counts_a_coarse_level_runs_refinements(caplog):
    """A coarse-level point's time is its total_s (growth, then refine_s, which holds a growth
    again: wall_s is then that growth's and is not counted twice)."""
    refined, plain = _done_lines(caplog, {"refine_s": 45.0, "total_s": 60.0}, {})
    assert "finished in 60 s" in refined and "finished in 26 s" in plain
