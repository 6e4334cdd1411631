"""The grid runner and the phase diagram: resumability, interruption, the phase table on
synthetic summaries, and the figures on one small real run made through ``run_grid`` (a
spawned worker process, ``small_run``)."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fenics_membrane.analysis.error_estimate import plus_minus
from fenics_membrane.errors import InputError
from fenics_membrane.studies import branches, phase_diagram, sweep
from fenics_membrane.studies.options import PhaseDiagramOptions, contact_option
from fenics_membrane.studies.table1 import table1_params
from fenics_membrane.summary import Summary

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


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


def _is_png(path):
    with open(path, "rb") as f:
        head = f.read(8)
    return head == PNG_MAGIC and os.path.getsize(path) > 2000


def test_figures_on_small_run(small_run, tmp_path):
    from fenics_membrane.plotting.figures import slice_curvature_figure, slice_energy_figure

    out, s = small_run
    d = out / "a1.2_v0.8"
    assert s["status"] == "finished" and s["n_steps"] == 25
    assert (d / "run.log").stat().st_size > 0 and (d / "sweep_params.json").exists()
    slice_energy_figure(str(d), str(tmp_path / "e.png"))
    slice_curvature_figure(str(d), str(tmp_path / "h.png"))
    phase_diagram.phase_figure(
        [{"a": 1.2, "v": 0.8, "shape_class": "unknown", "valid": False, "run_dir": str(d)}],
        str(tmp_path / "pd.png"),
    )
    for name in ("e.png", "h.png", "pd.png"):
        assert _is_png(tmp_path / name), name
    assert _is_png(d / "shape.png")  # the run's own 3D picture (container wireframe)


def test_summary_total_energy_is_bending_plus_wall_plus_contact(small_run):
    """e_total, the energy a run minimises (in units of 8π), is e_b plus the wall and contact
    penalties; the wall's part recomputed from shape.vtu by the container term itself (the
    confined run pushes into the wall, so it is not zero), and the phase-diagram row carries it."""
    import math

    import meshio

    from fenics_membrane.model.container import Container
    from fenics_membrane.params import ContainerParams

    out, s = small_run
    m = meshio.read(str(out / "a1.2_v0.8" / "shape.vtu"))
    wall = Container(ContainerParams()).energy(
        np.asarray(m.points, float), m.cells[0].data.astype(np.int64)
    )
    assert s["contact_energy"] == 0.0 and wall > 1e-3
    assert s["container_energy"] == pytest.approx(wall, rel=1e-6)
    assert s["e_total"] == pytest.approx(s["e_b"] + wall / (8 * math.pi), rel=1e-6)
    row = phase_diagram.phase_rows({(1.2, 0.8): s})[0]
    assert row["e_total"] == s["e_total"] and "e_total" in phase_diagram.PHASE_COLUMNS
    # contact is off at (1.2, 0.8), so no fold barrier acts: the counts are 0; a row without
    # them (older runs) has None
    assert row["fold_barrier_evaluations"] == 0
    older = Summary.from_json({"e_b": 1.0})
    assert phase_diagram.phase_rows({(1.2, 0.8): older})[0]["fold_barrier_evaluations"] is None


def test_slice_data_interpolation(small_run):
    """The point data along the slice are the linear interpolants of the vertex values."""
    import numpy as np

    from fenics_membrane.plotting.figures import load_run, slice_with_data

    out, _ = small_run
    run = load_run(str(out / "a1.2_v0.8"))
    run["point_data"]["lin"] = run["x"] @ np.array([0.3, -0.2, 0.7]) + 1.0
    rz, data = slice_with_data(run, names=("lin", "energy_density"))
    e, u, _ = __import__("fenics_membrane.analysis.measures", fromlist=["slice_frame"]).slice_frame(
        run["summary"]["shape_analysis"]["axis"]
    )
    X = np.outer(rz[:, 0], u) + np.outer(rz[:, 1], e)
    np.testing.assert_allclose(data["lin"], X @ np.array([0.3, -0.2, 0.7]) + 1.0, atol=1e-6)
    ed = run["point_data"]["energy_density"]
    assert (
        ed.min() - 1e-9 <= data["energy_density"].min()
        and data["energy_density"].max() <= ed.max() + 1e-9
    )


def test_the_fold_barrier_count_sums_the_barriers_own_counts():
    """fold_barrier_evaluations adds up the counts the barriers report (their COUNT_KEYS, the
    summary's names); a summary missing any of them (an older run) has None."""
    from fenics_membrane.model.contact import SelfContact
    from fenics_membrane.model.hinge import HingeBarrier

    keys = SelfContact.COUNT_KEYS + HingeBarrier.COUNT_KEYS
    counts = {k: 10**i for i, k in enumerate(keys)}
    row = phase_diagram.phase_rows({(1.2, 0.8): Summary.from_json(counts)})[0]
    assert row["fold_barrier_evaluations"] == sum(counts.values())
    for k in keys:
        older = Summary.from_json({n: c for n, c in counts.items() if n != k})
        assert phase_diagram.phase_rows({(1.2, 0.8): older})[0]["fold_barrier_evaluations"] is None


def test_phase_rows_csv_synthetic(tmp_path):
    """phase_rows/write_phase_csv on synthetic summaries: a self-intersecting or unconverged
    state is 'invalid' (its measured class kept aside); ν of the two-sphere estimate."""
    base = {
        "status": "finished",
        "e_b": 2.0,
        "converged": True,
        "self_intersections": 0,
        "stationarity": 1e-7,
        "wall_s": 10.0,
        "n_steps": 50,
        "n_vertices": 642,
        "contact_area": 0.01,
        "min_gap": 0.05,
        "remeshes": 3,
        "shape_analysis": {
            "classification": {"sheets": 4, "axisymmetry_deviation": 0.01, "neck_aspect": 1.05}
        },
    }
    summ = {
        (1.2, 0.8): dict(base, shape_class="axisymmetric"),
        (1.6, 0.6): dict(base, shape_class="ellipsoid-like"),
        (1.6, 0.9): dict(base, shape_class="stomatocyte-like", self_intersections=3),
        (1.7, 0.9): dict(base, shape_class="axisymmetric", converged=False, stationarity=1e-2),
    }
    rows = phase_diagram.phase_rows({pt: Summary.from_json(s) for pt, s in summ.items()})
    phase_diagram.write_phase_csv(rows, str(tmp_path / "pd.csv"))
    with open(tmp_path / "pd.csv") as f:
        table = list(csv.reader(f))
    assert table[0][:7] == [
        "a",
        "v",
        "shape_class",
        "e_b",
        "converged",
        "self_intersections",
        "wall_s",
    ]
    by = {(float(r[0]), float(r[1])): dict(zip(table[0], r, strict=True)) for r in table[1:]}
    assert by[(1.2, 0.8)]["shape_class"] == "axisymmetric" and by[(1.2, 0.8)]["valid"] == "true"
    assert (
        by[(1.6, 0.6)]["metastable_paper"] == "true"
        and by[(1.2, 0.8)]["metastable_paper"] == "false"
    )
    assert (
        by[(1.6, 0.9)]["shape_class"] == "invalid"
        and by[(1.6, 0.9)]["measured_class"] == "stomatocyte-like"
    )
    assert "3 self-intersecting" in by[(1.6, 0.9)]["reason"]
    assert by[(1.7, 0.9)]["shape_class"] == "invalid" and by[(1.7, 0.9)]["converged"] == "false"
    assert float(by[(1.2, 0.8)]["nu_two_sphere"]) == pytest.approx(0.2 / 0.2**1.5)
    assert by[(1.2, 0.8)]["neck_aspect"] == "1.05" and by[(1.2, 0.8)]["sheets"] == "4"


SADDLE = {"kind": "saddle", "negative": 1, "eigenvalues": [-1.7, 106.1]}


def test_the_markdown_grid_shows_e_b_with_its_error_bar_where_the_run_estimated_one(tmp_path):
    """phase_diagram.md on synthetic summaries: e_b ± e_b_error where the summary has the
    error (the digits of ``run``), the bare e_b where it has none, why for an invalid state,
    a converged saddle marked so."""
    base = {"status": "finished", "converged": True, "self_intersections": 0, "e_b": 2.1}
    summ = {
        (1.2, 0.8): dict(base, shape_class="axisymmetric", e_b=1.97603, e_b_error=0.00031),
        (1.5, 0.8): dict(base, shape_class="ellipsoid-like"),
        (1.2, 0.9): dict(base, shape_class="axisymmetric", converged=False),
        (1.5, 0.9): dict(base, shape_class="stomatocyte-like", stability=SADDLE),
    }
    rows = phase_diagram.phase_rows({pt: Summary.from_json(s) for pt, s in summ.items()})
    phase_diagram.write_phase_md(rows, str(tmp_path / "pd.md"))
    grid = _md_grid((tmp_path / "pd.md").read_text())
    assert grid["v \\ a"] == ["1.2", "1.5"]
    assert grid["0.8"] == [f"axisym. {plus_minus(1.97603, 0.00031)}", "ellipsoid-like 2.1000"]
    assert " ± " in grid["0.8"][0] and "±" not in grid["0.8"][1]
    assert grid["0.9"][0].startswith("— (axisymmetric: not converged")
    assert grid["0.9"][1] == "stomatocyte-like 2.1000 (saddle)"
    assert [k for k in grid if k[:2] == "0."] == ["0.9", "0.8"]  # highest v first


def _md_grid(text: str) -> dict:
    """{first cell: the other cells} of every markdown table line of ``text``."""
    rows = [ln.strip()[1:-1].split(" | ") for ln in text.splitlines() if ln.startswith("| ")]
    return {r[0].strip(): [c.strip() for c in r[1:]] for r in rows}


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


def test_phase_params():
    p = phase_diagram.phase_params(level=2, max_steps=7)((1.5, 0.7))
    assert p.contact.enabled and p.stepper.remesh_min_angle_deg == 12 and p.stepper.max_steps == 7
    assert p.initial.level == 2 and p.target.a == 1.5 and p.target.v == 0.7
    low = phase_diagram.phase_params()((1.3, 0.8))  # below HIGH_GROWTH_FROM: the Table 1 protocol
    assert not low.contact.enabled and low.stepper.remesh_min_angle_deg == 0
    assert low.stepper.max_steps == phase_diagram.PHASE_PROTOCOL["stepper"]["max_steps"]
    assert phase_diagram.phase_params()((1.4, 0.8)).contact.enabled
    every = phase_diagram.phase_params(contact=True)
    assert every((1.1, 0.8)).contact.enabled and every((1.1, 0.8)).stepper.remesh_min_angle_deg == 0
    assert phase_diagram.phase_params(remesh_deg=0)((1.2, 0.8)).stepper.remesh_min_angle_deg == 0
    assert contact_option("off") is False and contact_option("1.4") == 1.4
    assert contact_option(None) is None
    assert (p.contact.fold_range, p.contact.hinge_angle_deg) == (0.1, 150.0)  # fold barriers on
    bare = phase_diagram.phase_params(fold_barriers=False)((1.5, 0.7)).contact
    assert bare.fold_range == 0 and bare.hinge_angle_deg == 0 and bare.enabled
    # a diverged run counts as done for the phase diagram (deterministic), not for Table 1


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
    grid = _md_grid((tmp_path / "phase_diagram.md").read_text())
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
    assert _is_png(tmp_path / "phase_diagram.png")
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


def _record_plot_colours(monkeypatch) -> list:
    """The colour of every Axes.plot call from now on (the plot still happens)."""
    import matplotlib.axes

    drawn = []
    plot = matplotlib.axes.Axes.plot
    monkeypatch.setattr(
        matplotlib.axes.Axes,
        "plot",
        lambda self, *a, **k: (drawn.append(k.get("color")), plot(self, *a, **k))[1],
    )
    return drawn


def test_phase_figure_draws_every_loop_of_the_slice(tmp_path, monkeypatch):
    """A state whose vertical slice is several loops (a fold's sheets cut apart, e.g. the
    ellipsoid-like (1.6, 0.9) of v16, whose tilted invagination was left out: only the longest
    loop was drawn) has every loop drawn. A torus about z: its axial slice is two circles."""
    import json

    import meshio

    from validation.loop.reference_shapes import torus_grid

    x, c = torus_grid(16, 32, R=0.6, r=0.25)
    d = tmp_path / "torus"
    d.mkdir()
    meshio.write(str(d / "shape.vtu"), meshio.Mesh(x, [("triangle", c)]))
    (d / "summary.json").write_text(json.dumps({"shape_analysis": {"axis": [0.0, 0.0, 1.0]}}))
    drawn = _record_plot_colours(monkeypatch)
    phase_diagram.phase_figure(
        [
            {
                "a": 1.2,
                "v": 0.8,
                "shape_class": "axisymmetric",
                "measured_class": "axisymmetric",
                "run_dir": str(d),
            }
        ],
        str(tmp_path / "pd.png"),
    )
    assert drawn.count("black") == 2 and _is_png(tmp_path / "pd.png")


def test_phase_figure_marks_runs_it_cannot_draw_and_says_why(tmp_path, monkeypatch, caplog):
    """A failed run (no shape.vtu) is a red cross; so is a run whose shape.vtu cannot be read,
    but that one is also named in a warning, so that a broken file is not mistaken for a failed
    run."""
    import logging

    failed, broken = tmp_path / "failed", tmp_path / "broken"
    failed.mkdir()
    broken.mkdir()
    (broken / "shape.vtu").write_text("<VTKFile truncated")
    drawn = _record_plot_colours(monkeypatch)
    rows = [
        {"a": 1.2, "v": 0.8, "shape_class": "invalid", "run_dir": str(failed)},
        {"a": 1.3, "v": 0.8, "shape_class": "axisymmetric", "run_dir": str(broken)},
    ]
    with caplog.at_level(logging.WARNING, logger="fenics_membrane.studies.phase_figure"):
        phase_diagram.phase_figure(rows, str(tmp_path / "pd.png"))
    assert drawn.count("red") == 2 and _is_png(tmp_path / "pd.png")
    warned = [r.getMessage() for r in caplog.records]
    assert len(warned) == 1 and str(broken) in warned[0]


def test_the_passes_rerun_the_points_they_take_and_the_rows_show_the_last_run(
    tmp_path, monkeypatch
):
    """The whole pass sequence on scripted run ends (no run is made): a self-intersecting
    point goes to contact_retry; the one of those that diverges there to remesh_retry, with
    remeshing; that one, capped there, is tried from its valid neighbours (rescue/, both stop
    at their cap too), then continues from its own directory in continued/; every row reports
    the point's last run and its directory."""
    cross, capped = (1.2, 0.6), (1.3, 0.6)
    valid = {"status": "finished", "converged": True, "self_intersections": 0}
    ends = {
        ("", cross): dict(valid, self_intersections=14),
        ("", capped): dict(valid, self_intersections=3),
        ("contact_retry", capped): {"status": "diverged: step size collapsed", "converged": False},
        ("remesh_retry", capped): {"status": "finished", "converged": False, "n_steps": 1000},
        ("from_a-", capped): {"status": "finished", "converged": False, "n_steps": 1000},
        ("from_v+", capped): {"status": "finished", "converged": False, "n_steps": 1000},
    }
    calls, ran = [], {}

    def scripted_run_grid(points, make, out, restarts=None, **grid):
        stage = "" if out == str(tmp_path) else os.path.basename(out)  # "": the first pass
        calls.append((stage, list(points), dict(restarts or {})))
        for pt in points:
            ran[os.path.join(out, sweep.case_name(pt))] = make(pt)
        return {
            pt: Summary.from_json(ends.get((stage, pt), dict(valid, n_steps=5))) for pt in points
        }

    def scripted_saved_params(run_dir):
        if run_dir not in ran:
            raise InputError(run_dir)
        return ran[run_dir]

    monkeypatch.setattr(phase_diagram, "run_grid", scripted_run_grid)
    monkeypatch.setattr(branches, "run_grid", scripted_run_grid)
    monkeypatch.setattr(phase_diagram, "saved_params", scripted_saved_params)
    res = phase_diagram.phase_diagram(
        PhaseDiagramOptions(a="1.2,1.3", v="0.6,0.8", out=str(tmp_path))
    )
    assert [(c[0], c[1]) for c in calls] == [
        ("", [(1.2, 0.6), (1.2, 0.8), (1.3, 0.6), (1.3, 0.8)]),
        ("contact_retry", [cross, capped]),
        ("remesh_retry", [capped]),
        ("from_a-", [capped]),  # rescue/: (1.3, 0.5) is off the grid, so no from_v-
        ("from_v+", [capped]),
        ("continued", [capped]),
    ]
    rescue = ran[str(tmp_path / "rescue" / "from_a-" / "a1.3_v0.6")].initial
    assert rescue.from_run == str(tmp_path / "contact_retry" / "a1.2_v0.6")
    assert calls[5][2] == {capped: str(tmp_path / "remesh_retry" / "a1.3_v0.6")}
    remeshed = ran[str(tmp_path / "remesh_retry" / "a1.3_v0.6")]
    assert remeshed.contact.enabled and remeshed.stepper.remesh_min_angle_deg == 12.0
    assert ran[str(tmp_path / "continued" / "a1.3_v0.6")].stepper.max_steps == 5000
    dirs = {(r["a"], r["v"]): os.path.relpath(r["run_dir"], tmp_path) for r in res.rows}
    assert dirs == {
        (1.2, 0.6): os.path.join("contact_retry", "a1.2_v0.6"),
        (1.2, 0.8): "a1.2_v0.8",
        (1.3, 0.6): os.path.join("continued", "a1.3_v0.6"),
        (1.3, 0.8): "a1.3_v0.8",
    }
    assert res.ok and all(r["valid"] for r in res.rows)


def test_points_not_valid_are_rescued_from_neighbours_made_valid_before_them(tmp_path, monkeypatch):
    """Scripted run ends: (1.3, 0.6) and (1.3, 0.8) stop at their cap; from their a − Δa
    neighbours (1.3, 0.6) converges and (1.3, 0.8) does not; (1.3, 0.8) then converges from
    (1.3, 0.6)'s rescued state (route from_v-), on the study's level (no coarse level), and
    neither is continued."""
    capped = {"status": "finished", "converged": False, "n_steps": 1000}
    valid = {"status": "finished", "converged": True, "self_intersections": 0, "n_steps": 5}
    ends = {("", (1.3, 0.6)): capped, ("", (1.3, 0.8)): capped, ("from_a-", (1.3, 0.8)): capped}
    calls, ran = [], {}

    def scripted_run_grid(points, make, out, restarts=None, **grid):
        stage = "" if out == str(tmp_path) else os.path.basename(out)
        calls.append((stage, list(points)))
        for pt in points:
            ran[os.path.join(out, sweep.case_name(pt))] = make(pt)
        return {pt: Summary.from_json(ends.get((stage, pt), valid)) for pt in points}

    monkeypatch.setattr(phase_diagram, "run_grid", scripted_run_grid)
    monkeypatch.setattr(branches, "run_grid", scripted_run_grid)
    monkeypatch.setattr(phase_diagram, "saved_params", lambda d: ran[d])
    opts = PhaseDiagramOptions(a="1.2,1.3", v="0.6,0.8", level=4, coarse_level=3, out=str(tmp_path))
    res = phase_diagram.phase_diagram(opts)
    assert [c for c in calls if c[0]] == [
        ("from_a-", [(1.3, 0.6), (1.3, 0.8)]),
        ("from_v-", [(1.3, 0.8)]),
    ]
    second = ran[str(tmp_path / "rescue" / "from_v-" / "a1.3_v0.8")].initial
    assert second.from_run == str(tmp_path / "rescue" / "from_a-" / "a1.3_v0.6")
    assert second.coarse_level is None and second.level == 4
    dirs = {(r["a"], r["v"]): os.path.relpath(r["run_dir"], tmp_path) for r in res.rows}
    assert dirs[(1.3, 0.6)] == os.path.join("rescue", "from_a-", "a1.3_v0.6")
    assert dirs[(1.3, 0.8)] == os.path.join("rescue", "from_v-", "a1.3_v0.8")
    assert res.ok
