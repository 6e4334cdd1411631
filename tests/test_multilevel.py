"""A run grown on a coarse level and refined to its own (fenics_membrane.multilevel).

References: the axisymmetric generating-curve minimisers (validation/axisym, converged to
< 10⁻⁹): the free ν = 0.8 prolate vesicle, e_b* = 1.3874404; the confined (1.2, 0.8) case,
e_b* = 1.9760 (docs/reproduce/accuracy.md). The refined result's bar must hold against them.
"""

import json

import pytest

from fenics_membrane.errors import InputError
from fenics_membrane.io import read_checkpoint
from fenics_membrane.params import RunParams
from fenics_membrane.studies.options import Table1Options

FREE_NU08 = 1.3874404324438228  # validation/axisym/results.json, free-prolate ν = 0.8
CONFINED_12_08 = 1.97600  # validation/axisym reference of Table 1's (1.2, 0.8), 4 decimals


def coarse_run(tmp_path, level, coarse_level, confined=False, **sections):
    from fenics_membrane.simulation import run

    d = {
        "target": {"a": 1.2, "v": 0.8} if confined else {"a": 1.0, "v": 0.8},
        "initial": {"level": level, "coarse_level": coarse_level},
        "output": {"out": str(tmp_path), "picture": False, "trajectory_every": 0},
    }
    if not confined:
        d["container"] = {"enabled": False}
        d["initial"]["shape"] = "prolate"
    for sec, changes in sections.items():
        d.setdefault(sec, {}).update(changes)
    s = run(RunParams.from_dict(d), progress=False)
    return s, json.loads((tmp_path / "summary.json").read_text())


def test_a_free_run_refined_two_levels_holds_its_bar_against_the_axisymmetric_reference(tmp_path):
    newton = {"stepper": {"finish": "newton"}}
    s, written = coarse_run(tmp_path / "ml", 4, 2, **newton)
    plain, _ = coarse_run(tmp_path / "plain", 2, None, **newton)
    assert written["n_vertices"] == 2562 and written["coarse_level"] == 2
    rows = written["levels"]
    assert [r["level"] for r in rows] == [2, 3, 4]
    assert [r["n_vertices"] for r in rows] == [162, 642, 2562]
    assert rows[-1]["e_b"] == pytest.approx(s["e_b"], abs=1e-12)
    assert all(r["solver"] == "newton" for r in rows[1:])
    # the bar of the finest level from its three levels: the larger of the last refinement's
    # |e_L − e_{L−1}|/(r − 1) and the previous one's |e_{L−1} − e_{L−2}|/(r(r − 1)), r = 3
    d1, d2 = (abs(rows[k + 1]["e_b"] - rows[k]["e_b"]) for k in (0, 1))
    assert s["e_b_error"] == pytest.approx(max(d2 / 2, d1 / 6), rel=1e-9)
    assert abs(s["e_b"] - FREE_NU08) <= s["e_b_error"]
    assert s["converged"] and s["valid"] and s["refine_s"] > 0
    assert written["total_s"] == written["wall_s"] + written["refine_s"]  # grown on level 2 once
    x, cells, state, params = read_checkpoint(str(tmp_path / "ml"))  # what --from starts from
    assert len(x) == 2562 and len(cells) == 5120 and params["initial"]["coarse_level"] is None
    assert state["contact_h"] == pytest.approx(written["contact_h"], rel=1e-12)
    assert rows[0]["e_b"] == plain["e_b"]  # the coarse level is the plain level-2 run
    eig, coarse_eig = written["stability"]["eigenvalues"], plain["stability"]["eigenvalues"]
    assert eig != pytest.approx(coarse_eig, rel=1e-2)  # the finest level's own spectrum


def test_a_flow_finished_run_refined_reports_the_finest_levels_newton_and_stability(tmp_path):
    s, written = coarse_run(tmp_path, 3, 2, stepper={"finish": "flow"})
    assert written["levels"][-1]["solver"] == "newton"
    assert written["stability"]["kind"] == "minimum"  # the free prolate ν = 0.8 is a minimum
    assert written["newton_converged"] and written["newton_iterations"] >= 1
    assert written["newton_factorisations"] == written["levels"][-1]["factorisations"]


def test_a_coarse_run_stopped_at_max_steps_is_relaxed_by_newton_and_refined(tmp_path):
    s, written = coarse_run(tmp_path, 3, 2, stepper={"finish": "flow", "max_steps": 8})
    rows = written["levels"]
    assert rows[0]["solver"] == "newton (smoothed while far)" and rows[0]["stationarity"] < 1e-6
    assert [r["level"] for r in rows] == [2, 3]
    assert s["converged"] and s["valid"] and s["n_vertices"] == 642
    assert abs(s["e_b"] - FREE_NU08) <= s["e_b_error"]  # the bar holds against the reference


def test_a_coarse_run_whose_far_newton_finish_failed_is_not_relaxed_twice(tmp_path, monkeypatch):
    """finish = newton at the step limit tried Newton from both starts already: the ladder
    does not repeat it, and the unconverged coarse run is not refined."""
    from fenics_membrane import finish, multilevel
    from fenics_membrane.errors import DivergenceError

    def refused(*args):
        raise DivergenceError("refused by the test")

    monkeypatch.setattr(finish, "newton_relax", refused)
    monkeypatch.setattr(multilevel, "converged_coarse", lambda *a: pytest.fail("relaxed twice"))
    s, written = coarse_run(tmp_path, 3, 2, stepper={"finish": "newton", "max_steps": 8})
    assert not s["converged"] and written["n_vertices"] == 162
    assert written["error_method"] == f"none: {multilevel.NOT_CONVERGED}"


def test_an_interrupted_coarse_run_stops_there_and_resumes_to_the_refined_result(
    tmp_path, monkeypatch
):
    """Ctrl-C during the coarse level's flow: the run stops there (no Newton on the interrupted
    state, no refinement), its checkpoint is the coarse level's, and the restart finishes the
    flow and refines as the uninterrupted run does (same e_b to round-off)."""
    from fenics_membrane import multilevel
    from fenics_membrane.solve.stepper import Stepper

    ref, _ = coarse_run(tmp_path / "ref", 3, 2, stepper={"finish": "flow"})
    real = Stepper._update_phase

    def interrupted(self, state, *args):
        if state.step == 6:
            raise KeyboardInterrupt
        return real(self, state, *args)

    monkeypatch.setattr(Stepper, "_update_phase", interrupted)
    monkeypatch.setattr(multilevel, "converged_coarse", lambda *a: pytest.fail("relaxed"))
    part, written = coarse_run(tmp_path / "part", 3, 2, stepper={"finish": "flow"})
    monkeypatch.undo()
    assert part["status"] == "interrupted" and written["n_vertices"] == 162
    x, _, _, saved = read_checkpoint(str(tmp_path / "part"))
    assert len(x) == 162 and saved["initial"]["coarse_level"] == 2
    from fenics_membrane.simulation import run

    res = run(RunParams.from_dict(saved), restart=str(tmp_path / "part"), progress=False)
    assert res["converged"] and res["n_vertices"] == 642
    assert res["e_b"] == pytest.approx(ref["e_b"], abs=1e-9)


@pytest.mark.slow
def test_a_confined_run_refined_from_level_3_beats_the_level_4_run(tmp_path):
    """(1.2, 0.8) at level 4 grown on level 3 lies within its bar of the reference, and closer
    to it than the run grown on level 4 itself (measured: −0.009 against −0.030)."""
    newton = {"stepper": {"finish": "newton"}}
    s, written = coarse_run(tmp_path / "ml", 4, 3, confined=True, **newton)
    direct, _ = coarse_run(tmp_path / "direct", 4, None, confined=True, **newton)
    assert abs(s["e_b"] - CONFINED_12_08) <= s["e_b_error"]
    assert abs(s["e_b"] - CONFINED_12_08) < abs(direct["e_b"] - CONFINED_12_08)
    assert written["stability"]["kind"] == "minimum"


@pytest.mark.parametrize(
    "initial, other, words",
    [
        ({"level": 3, "coarse_level": 3}, {}, "below level = 3"),
        ({"level": 3, "coarse_level": -1}, {}, "0..2"),
        ({"mesh": "x.vtu", "coarse_level": 2}, {}, "does not apply to --mesh"),
        ({"coarse_level": 3}, {"output": {"accuracy": 0.01}}, "give one of them"),
        ({"coarse_level": 3}, {"quadrupole": {"target": 0.1}}, "order parameter"),
    ],
)
def test_a_coarse_level_that_cannot_be_refined_is_refused(initial, other, words):
    with pytest.raises(InputError, match=words):
        RunParams.from_dict({"initial": initial, **other}).check_consistent()


def test_table1_refuses_a_coarse_level_at_or_above_its_level():
    with pytest.raises(InputError, match="--coarse-level must be an integer in 0..3"):
        Table1Options(level=4, coarse_level=4)
    assert Table1Options(level=4, coarse_level=3).coarse_level == 3


def test_a_level_that_does_not_refine_grows_again_one_level_finer(tmp_path, monkeypatch, caplog):
    from fenics_membrane import multilevel
    from fenics_membrane.errors import DivergenceError

    real = multilevel.level_relaxer

    def failing_below_level_3(p, x, cells, contact_h, smooth_passes, flow_fallback):
        assert not flow_fallback  # a ladder never falls back to the flow
        relax = real(p, x, cells, contact_h, smooth_passes, flow_fallback)

        def relax_level(coarse):
            if len(coarse.x) < 642:  # a level-2 state: its refinement "does not relax"
                raise DivergenceError("refused by the test")
            return relax(coarse)

        return relax_level

    monkeypatch.setattr(multilevel, "level_relaxer", failing_below_level_3)
    s, written = coarse_run(tmp_path, 4, 2, stepper={"finish": "newton"})
    assert written["coarse_level"] == 2 and written["grown_level"] == 3
    assert [r["level"] for r in written["levels"]] == [3, 4]
    assert written["n_vertices"] == 2562 and s["valid"]
    assert abs(s["e_b"] - FREE_NU08) <= s["e_b_error"]
    assert "growing again on level 3" in caplog.text


def test_growing_again_starts_from_the_given_options_not_the_coarse_runs_engaged_ones(
    tmp_path, monkeypatch
):
    """Self-contact that switched on by itself on level 2 is not on from step 0 on level 3.

    Measured: (1.2, 0.8) with --coarse-level 2 --level 4 --finish newton grew again on level 3
    with the level-2 run's contact and remeshing on from the start and stopped at 2000 steps
    (stationarity 0.88, 346 s), where the plain level-3 run converges in 128 steps.
    """
    from types import SimpleNamespace

    from fenics_membrane import multilevel
    from fenics_membrane import simulation as sim

    given = RunParams.from_dict(
        {"initial": {"level": 4, "coarse_level": 2}, "output": {"out": str(tmp_path)}}
    )
    engaged = given.replace("contact", enabled=True)
    seen = []
    monkeypatch.setattr(sim, "prepare", lambda p, *a: seen.append(p) or "prep")
    monkeypatch.setattr(sim, "relax", lambda *a, **k: "rel")
    monkeypatch.setattr(sim, "summarise", lambda *a: "summary")
    multilevel.regrow(SimpleNamespace(p=engaged, given=given), 3)
    assert not seen[0].contact.enabled and seen[0].initial.coarse_level == 3


def test_a_restart_refines_from_the_level_its_checkpoint_grew_on(tmp_path):
    from fenics_membrane.geometry import surface
    from fenics_membrane.io import write_checkpoint
    from fenics_membrane.multilevel import resumed_params

    x, cells = surface.icosphere(3)
    asked = RunParams().replace("initial", level=5, coarse_level=2)
    for saved in (3, None):  # regrown on level 3; regrown on level 5 itself: the plain run
        grown = asked.replace("initial", coarse_level=saved)
        write_checkpoint(str(tmp_path / "checkpoint.npz"), x, cells, {}, grown.to_dict())
        assert resumed_params(asked, str(tmp_path)).initial.coarse_level == saved
    assert resumed_params(asked, None) is asked


def test_a_run_from_an_older_coarse_level_run_warns_its_checkpoint_is_not_the_result(
    tmp_path, caplog
):
    """A summary that reports 2562 vertices beside a 642-vertex checkpoint (a coarse-level run
    made before refined results were checkpointed): the start says so; a match says nothing."""
    from fenics_membrane.start import warn_if_not_the_result

    (tmp_path / "summary.json").write_text(json.dumps({"n_vertices": 2562}))
    with caplog.at_level("WARNING"):
        warn_if_not_the_result(str(tmp_path), 2562)
        assert not caplog.messages
        warn_if_not_the_result(str(tmp_path), 642)
    assert "642 vertices, its result 2562" in caplog.text


def test_a_run_from_a_coarse_level_run_grows_on_its_coarse_state_and_refines(tmp_path):
    """--from a level-4 run grown on level 2, with --coarse-level 2: the flow starts from the
    162-vertex state the source kept (not its 2562-vertex result) and the ladder refines it;
    its own bar holds against the axisymmetric ν = 0.8 reference. Another coarse level is
    refused, naming the one kept."""
    coarse_run(tmp_path / "src", 4, 2, target={"v": 0.79})
    s, written = coarse_run(
        tmp_path / "next", 4, 2, initial={"from_run": str(tmp_path / "src"), "shape": "sphere"}
    )
    rows = [(r["level"], r["n_vertices"]) for r in written["levels"]]
    assert rows == [(2, 162), (3, 642), (4, 2562)]
    assert s["converged"] and s["valid"] and abs(s["e_b"] - FREE_NU08) <= s["e_b_error"]
    with pytest.raises(InputError, match="kept the state of level 2"):
        coarse_run(tmp_path / "bad", 4, 1, initial={"from_run": str(tmp_path / "src")})


def test_a_run_from_a_plain_run_on_the_coarse_level_grows_on_its_result(tmp_path):
    """--from a plain level-2 run with --coarse-level 2: that run's result is its level-2
    state, so the flow starts there and the ladder refines it to level 3. A plain run on
    another level is refused."""
    coarse_run(tmp_path / "plain", 2, None, target={"v": 0.79})
    source = {"from_run": str(tmp_path / "plain"), "shape": "sphere"}
    s, written = coarse_run(tmp_path / "next", 3, 2, initial=source)
    assert [(r["level"], r["n_vertices"]) for r in written["levels"]] == [(2, 162), (3, 642)]
    assert s["converged"] and s["valid"]
    with pytest.raises(InputError, match="kept no coarse level's state"):
        coarse_run(tmp_path / "bad", 4, 3, initial=source)


def test_a_run_from_a_coarse_state_that_does_not_refine_ends_there(tmp_path, monkeypatch, caplog):
    """--from a plain level-2 run with --coarse-level 2 --level 3, its refinement refused: the
    source holds no level-3 state to grow again from, so the run ends on level 2 with a
    warning, and says so (it does not grow "level 3" on the source's 162-vertex mesh)."""
    from fenics_membrane import multilevel
    from fenics_membrane.errors import DivergenceError

    def refused(*args, **kwargs):
        def relax_level(coarse):
            raise DivergenceError("refused by the test")

        return relax_level

    coarse_run(tmp_path / "plain", 2, None, target={"v": 0.79})
    monkeypatch.setattr(multilevel, "level_relaxer", refused)
    monkeypatch.setattr(multilevel, "regrow", lambda *a: pytest.fail("grown again"))
    source = {"from_run": str(tmp_path / "plain"), "shape": "sphere"}
    s, written = coarse_run(tmp_path / "next", 3, 2, initial=source)
    assert [(r["level"], r["n_vertices"]) for r in written["levels"]] == [(2, 162)]
    assert written["n_vertices"] == 162 and written["grown_level"] == 2
    assert written["error_method"].startswith("none: the refined state did not relax")
    assert "holds no level-3 state to grow again from" in caplog.text
