"""The phase diagram's passes over the grid: a tiny real diagram, the retries, the step-cap
continuation, the rescue from neighbours, and which run each row shows."""

import csv
import json
import os

import pytest

from fenics_membrane.errors import InputError
from fenics_membrane.params import RunParams
from fenics_membrane.studies import branches, phase_diagram, sweep
from fenics_membrane.studies.options import PhaseDiagramOptions
from fenics_membrane.summary import Summary
from tests.studies.conftest import is_png, md_grid


def test_phase_diagram_tiny(tmp_path):
    """End to end on a 2-point grid at level 2 with 6 steps and 2 workers: CSV, figure; both
    points stop at the cap, so both continue from their checkpoints to 2.5 × 6 = 15 steps in
    OUT/continued/; a second call runs nothing (resumable)."""
    opts = PhaseDiagramOptions(
        a="1.2,1.5",
        v="0.8",
        level=2,
        workers=2,
        max_steps=6,
        continue_factor=2.5,
        out=str(tmp_path),
    )
    res = phase_diagram.phase_diagram(opts)
    assert not res.ok  # 6 steps: not converged → invalid
    assert [(r["a"], r["v"]) for r in res.rows] == [(1.2, 0.8), (1.5, 0.8)]
    assert res.files == tuple(
        str(tmp_path / f) for f in ("phase_diagram.csv", "phase_diagram.png", "phase_diagram.md")
    )
    grid = md_grid((tmp_path / "phase_diagram.md").read_text())
    assert [c[:3] for c in grid["0.8"]] == ["— ("] * 2  # neither state is a result
    with open(tmp_path / "phase_diagram.csv") as f:
        table = list(csv.reader(f))
    assert len(table) == 3 and table[0] == phase_diagram.PHASE_COLUMNS
    for r in table[1:]:
        d = dict(zip(table[0], r, strict=True))
        assert d["shape_class"] == "invalid" and d["measured_class"] and d["n_steps"] == "15"
        assert d["run_dir"].endswith(
            os.path.join("continued", sweep.case_name((float(d["a"]), 0.8)))
        )
    first = json.loads((tmp_path / "a1.2_v0.8" / "summary.json").read_text())
    assert first["n_steps"] == 6 and not first["converged"]
    assert is_png(tmp_path / "phase_diagram.png")
    assert json.loads((tmp_path / "a1.5_v0.8" / "sweep_params.json").read_text())["contact"][
        "enabled"
    ]

    def no_pool(*a, **k):
        raise AssertionError("a finished point was run again")

    import pytest as _pt

    mp = _pt.MonkeyPatch()
    mp.setattr(sweep.cf, "ProcessPoolExecutor", no_pool)
    try:
        again = phase_diagram.phase_diagram(opts)
    finally:
        mp.undo()
    assert not again.ok and again.message.startswith("phase-diagram: 0/2 points valid, ")


def test_finished_run_recorded_before_a_new_option_is_still_finished(tmp_path):
    """A sweep_params.json written before an option existed (the option missing) matches the
    same parameters now (the new option at its default); a changed value does not."""
    from fenics_membrane.params import RunParams

    p = RunParams().replace("target", a=1.2, v=0.8)
    old = sweep._params_key(p)
    del old["solver"]["method"], old["stepper"]["bgn_stall_steps"]  # both added later
    (tmp_path / "sweep_params.json").write_text(json.dumps(old))
    (tmp_path / "summary.json").write_text(json.dumps({"status": "finished"}))
    assert sweep.is_finished(str(tmp_path), p)
    assert not sweep.is_finished(str(tmp_path), p.replace("target", a=1.3))


def test_phase_diagram_retries_escalate_barrier_then_remeshing():
    """Which points each retry pass takes and what it changes: a self-intersecting run without
    the barrier → barrier; a barrier retry that diverged (collapsing triangle) → barrier and
    remeshing; a converged or not-converged-but-finished run is never retried."""
    (name1, needs1, ch1), (name2, needs2, ch2) = phase_diagram.RETRIES
    make = phase_diagram.phase_params()
    low, high = make((1.2, 0.6)), make((1.5, 0.7))

    def crossing(n):
        return Summary.from_json({"status": "finished", "self_intersections": n})

    assert needs1(crossing(14), low, None) and not needs1(crossing(0), low, None)
    assert not needs1(crossing(3), high, None)  # the barrier was on already
    assert ch1 == {"contact": {"enabled": True}}
    diverged = Summary.of_status("diverged: step size collapsed at step 141")
    assert needs2(diverged, low, name1) and not needs2(Summary.of_status("finished"), low, name1)
    assert not needs2(diverged, low, None)  # a first-pass divergence stays
    assert ch2["contact"]["enabled"] and ch2["stepper"]["remesh_min_angle_deg"] > 0


def test_capped_point_continues_and_a_rerun_source_is_continued_again(tmp_path):
    """Only a run that finished at its cap unconverged is continued (to CONTINUE_FACTOR × the cap);
    a continued run counts as done only if it is newer than its source's checkpoint."""
    p = phase_diagram.phase_params(level=2, max_steps=40)((1.5, 0.8))
    capped = Summary.from_json({"status": "finished", "converged": False, "n_steps": 40})
    assert phase_diagram.needs_continue(capped, p)
    assert not phase_diagram.needs_continue(capped.replace(converged=True), p)
    assert not phase_diagram.needs_continue(
        capped.replace(n_steps=12), p
    )  # stopped early: not the cap
    assert not phase_diagram.needs_continue(capped.replace(status="diverged: x"), p)
    assert (
        phase_diagram.continued_params(p).stepper.max_steps
        == round(phase_diagram.CONTINUE_FACTOR * 40)
        == 200
    )
    with pytest.raises(InputError, match="--continue-factor 0.5 must be >= 1"):
        PhaseDiagramOptions(a="1.2", v="0.8", continue_factor=0.5, out=str(tmp_path / "x"))
    src, cont = tmp_path / "src", tmp_path / "cont"
    for d in (src, cont):
        d.mkdir()
    (src / "checkpoint.npz").write_bytes(b"")
    (cont / "summary.json").write_text("{}")
    os.utime(src / "checkpoint.npz", (1e9, 1e9))
    assert sweep._continued_after(str(cont), str(src))
    os.utime(src / "checkpoint.npz", (4e9, 4e9))  # source rerun since
    assert not sweep._continued_after(str(cont), str(src))
    assert sweep._continued_after(str(cont), None)


def _scripted_grid(tmp_path, ends: dict, default: dict):
    """(run_grid, saved_params, calls, ran): a run_grid that makes no run.

    Each point (or rescue job (point, route)) ends as ``ends[(stage, point)]`` (else
    ``default``), stage "" for the first pass, else the pass's directory name or the rescue
    route; the points start ``workers`` at a time, all runs taking equally long, each only if
    ``wanted`` accepts it then; ``calls`` lists (stage, jobs run, restarts) per call, ``ran``
    {run_dir: RunParams}.
    """
    calls, ran = [], {}

    def scripted_run_grid(
        points, make, out, restarts=None, name=sweep.case_name, wanted=None, workers=1, **grid
    ):
        stage = "" if out == str(tmp_path) else os.path.basename(out)
        done: dict = {}
        for start in range(0, len(points), workers):  # runs of equal length, workers at once
            before = dict(done)
            for key in points[start : start + workers]:
                if wanted is None or wanted(key, before):
                    ran[os.path.join(out, name(key))] = make(key)
                    at = (key[1], key[0]) if stage == "rescue" else (stage, key)
                    done[key] = Summary.from_json(ends.get(at, default))
        calls.append((stage, list(done), dict(restarts or {})))
        return done

    def scripted_saved_params(run_dir):
        if run_dir not in ran:
            raise InputError(run_dir)
        return ran[run_dir]

    return scripted_run_grid, scripted_saved_params, calls, ran


def _script(monkeypatch, tmp_path, ends: dict, default: dict):
    """``_scripted_grid`` patched into the phase diagram and its rescue: (calls, ran)."""
    run, saved, calls, ran = _scripted_grid(tmp_path, ends, default)
    monkeypatch.setattr(phase_diagram, "run_grid", run)
    monkeypatch.setattr(branches, "run_grid", run)
    monkeypatch.setattr(phase_diagram, "saved_params", saved)
    return calls, ran


VALID = {"status": "finished", "converged": True, "self_intersections": 0, "n_steps": 5}
CAPPED = {"status": "finished", "converged": False, "n_steps": 1000}


def test_the_passes_rerun_the_points_they_take_and_the_rows_show_the_last_run(
    tmp_path, monkeypatch
):
    """The whole pass sequence on scripted run ends (no run is made), largest growth first: a
    self-intersecting point goes to contact_retry; the one of those that diverges there to
    remesh_retry, with remeshing; that one, capped there, is tried from its valid neighbours,
    both routes at once on two workers (rescue/, both stop at their cap too), and is not
    continued; every row reports the point's last run and its directory."""
    cross, capped = (1.2, 0.6), (1.3, 0.6)
    ends = {
        ("", cross): dict(VALID, self_intersections=14),
        ("", capped): dict(VALID, self_intersections=3),
        ("contact_retry", capped): {"status": "diverged: step size collapsed", "converged": False},
        ("remesh_retry", capped): CAPPED,
        ("from_a-", capped): CAPPED,
        ("from_v+", capped): CAPPED,
    }
    calls, ran = _script(monkeypatch, tmp_path, ends, VALID)
    res = phase_diagram.phase_diagram(
        PhaseDiagramOptions(a="1.2,1.3", v="0.6,0.8", workers=2, out=str(tmp_path))
    )
    assert [(c[0], c[1]) for c in calls] == [
        ("", [(1.3, 0.8), (1.3, 0.6), (1.2, 0.8), (1.2, 0.6)]),
        ("contact_retry", [cross, capped]),
        ("remesh_retry", [capped]),
        ("rescue", [(capped, "from_a-"), (capped, "from_v+")]),  # (1.3, 0.5): off the grid
    ]
    rescue = ran[str(tmp_path / "rescue" / "from_a-" / "a1.3_v0.6")].initial
    assert rescue.from_run == str(tmp_path / "contact_retry" / "a1.2_v0.6")
    remeshed = ran[str(tmp_path / "remesh_retry" / "a1.3_v0.6")]
    assert remeshed.contact.enabled and remeshed.stepper.remesh_min_angle_deg == 12.0
    dirs = {(r["a"], r["v"]): os.path.relpath(r["run_dir"], tmp_path) for r in res.rows}
    assert dirs == {
        (1.2, 0.6): os.path.join("contact_retry", "a1.2_v0.6"),
        (1.2, 0.8): "a1.2_v0.8",
        (1.3, 0.6): os.path.join("remesh_retry", "a1.3_v0.6"),
        (1.3, 0.8): "a1.3_v0.8",
    }
    assert not res.ok and [r["valid"] for r in res.rows].count(False) == 1


def test_a_capped_point_no_route_can_start_continues_from_its_last_run(tmp_path, monkeypatch):
    """Scripted: (1.3, 0.6) self-intersects, diverges with the barrier, stops at the cap with
    remeshing; (1.3, 0.8) stops at the cap. Neither has a valid neighbour, so both continue
    (5× the cap), each from its own last run's directory."""
    low, high = (1.3, 0.6), (1.3, 0.8)
    ends = {
        ("", low): dict(VALID, self_intersections=3),
        ("contact_retry", low): {"status": "diverged: step size collapsed", "converged": False},
        ("remesh_retry", low): CAPPED,
        ("", high): CAPPED,
    }
    calls, ran = _script(monkeypatch, tmp_path, ends, VALID)
    res = phase_diagram.phase_diagram(PhaseDiagramOptions(a="1.3", v="0.6,0.8", out=str(tmp_path)))
    assert [c[0] for c in calls] == ["", "contact_retry", "remesh_retry", "continued"]
    assert calls[-1][2] == {
        low: str(tmp_path / "remesh_retry" / "a1.3_v0.6"),
        high: str(tmp_path / "a1.3_v0.8"),
    }
    assert ran[str(tmp_path / "continued" / "a1.3_v0.6")].stepper.max_steps == 5000
    dirs = {(r["a"], r["v"]): os.path.relpath(r["run_dir"], tmp_path) for r in res.rows}
    assert dirs == {pt: os.path.join("continued", sweep.case_name(pt)) for pt in (low, high)}
    assert res.ok


def test_points_not_valid_are_rescued_from_neighbours_made_valid_before_them(tmp_path, monkeypatch):
    """Scripted run ends: (1.3, 0.6) and (1.3, 0.8) stop at their cap; from their a − Δa
    neighbours (1.3, 0.6) converges and (1.3, 0.8) does not; (1.3, 0.8) then converges from
    (1.3, 0.6)'s rescued state (route from_v-), on the study's level (no coarse level), and
    neither is continued."""
    ends = {("", (1.3, 0.6)): CAPPED, ("", (1.3, 0.8)): CAPPED, ("from_a-", (1.3, 0.8)): CAPPED}
    calls, ran = _script(monkeypatch, tmp_path, ends, VALID)
    opts = PhaseDiagramOptions(a="1.2,1.3", v="0.6,0.8", level=4, coarse_level=3, out=str(tmp_path))
    res = phase_diagram.phase_diagram(opts)
    assert [c[:2] for c in calls if c[0]] == [
        ("rescue", [((1.3, 0.6), "from_a-"), ((1.3, 0.8), "from_a-")]),
        ("rescue", [((1.3, 0.8), "from_v-")]),
    ]
    second = ran[str(tmp_path / "rescue" / "from_v-" / "a1.3_v0.8")].initial
    assert second.from_run == str(tmp_path / "rescue" / "from_a-" / "a1.3_v0.6")
    assert second.coarse_level is None and second.level == 4
    dirs = {(r["a"], r["v"]): os.path.relpath(r["run_dir"], tmp_path) for r in res.rows}
    assert dirs[(1.3, 0.6)] == os.path.join("rescue", "from_a-", "a1.3_v0.6")
    assert dirs[(1.3, 0.8)] == os.path.join("rescue", "from_v-", "a1.3_v0.8")
    assert res.ok


def test_a_rescue_round_queues_every_route_and_keeps_the_first_that_converges(
    tmp_path, monkeypatch
):
    """One point, (1.5, 0.7), not valid, with its three rescue neighbours valid; from (1.4, 0.7)
    it stops at the cap, from the other two it converges. One round queues the three routes in
    RESCUE_ROUTES order: on one worker from_v+ is not started, because from_v- has made the
    point valid by then; on three all start at once, and of the two that converge the earlier
    route is kept."""
    pts = [(a, v) for a in (1.4, 1.5) for v in (0.6, 0.7, 0.8)]
    current = {pt: (Summary.from_json(VALID), f"/src/{sweep.case_name(pt)}") for pt in pts}
    target = (1.5, 0.7)
    current[target] = (Summary.from_json(CAPPED), "/own")
    ends = {("from_a-", target): CAPPED}
    for workers, started in (
        (1, ["from_a-", "from_v-"]),
        (3, ["from_a-", "from_v-", "from_v+"]),
    ):
        run, _, calls, _ = _scripted_grid(tmp_path, ends, VALID)
        monkeypatch.setattr(branches, "run_grid", run)
        rescued, tried = branches.rescue_runs(
            pts,
            lambda pt: RunParams(),
            current,
            str(tmp_path),
            {"workers": workers},
            (1.4, 1.5),
            (0.6, 0.7, 0.8),
        )
        assert [[r for _, r in c[1]] for c in calls] == [started]
        assert tried == {target} and rescued[target][2] == "from_v-"
        assert rescued[target][1] == str(tmp_path / "rescue" / "from_v-" / "a1.5_v0.7")
