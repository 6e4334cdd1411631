"""Several routes per phase-diagram point: the ranking on made states, the neighbours of a grid
point, and one real ``--routes growth,neighbours`` run at level 2 end to end."""

import csv
import json
import os

import numpy as np
import pytest

from fenics_membrane.analysis.error_estimate import plus_minus
from fenics_membrane.errors import InputError
from fenics_membrane.studies import branches, phase_diagram, sweep
from fenics_membrane.studies.options import PhaseDiagramOptions


def state(route, cls, e, err=None, kind="minimum", valid=True):
    """A made branches.csv row (the fields rank_states reads)."""
    return {
        "route": route,
        "shape_class": cls,
        "e_total": e,
        "e_total_error": err,
        "stability": kind,
        "valid": valid,
    }


def test_the_lowest_stable_state_wins_and_the_others_are_metastable():
    states = [
        state("growth", "axisymmetric", 2.10),
        state("broken", "ellipsoid-like", 2.05),
        state("from_a-", "stomatocyte-like", 2.20),
    ]
    rk = branches.rank_states(states)
    assert rk["winner"] is states[1] and rk["winner_route"] == "broken"
    assert rk["n_branches"] == 3 and not rk["undecided"]
    assert rk["metastable_classes"] == "axisymmetric;stomatocyte-like"  # in energy order
    assert [s["role"] for s in states] == ["metastable", "winner", "metastable"]
    assert [s["branch"] for s in states] == [1, 0, 2]


def test_a_saddle_and_an_invalid_state_are_dropped_however_low():
    states = [
        state("growth", "axisymmetric", 2.10),
        state("broken", "ellipsoid-like", 1.90, kind="saddle"),
        state("from_v+", "ellipsoid-like", 1.80, valid=False),
        state("from_v-", "axisymmetric", None),
    ]
    rk = branches.rank_states(states)
    assert rk["winner"] is states[0] and rk["n_branches"] == 1 and rk["metastable_classes"] == ""
    assert [s["role"] for s in states] == ["winner", "saddle", "invalid", "invalid"]
    assert states[1]["branch"] is None


def test_a_near_tie_of_two_classes_is_undecided_beyond_the_error_bars_it_is_not():
    tie = [
        state("growth", "axisymmetric", 2.100, 0.01),
        state("broken", "ellipsoid-like", 2.115, 0.01),
    ]
    assert branches.rank_states(tie)["undecided"]  # 0.015 < 0.01 + 0.01
    apart = [
        state("growth", "axisymmetric", 2.10, 0.01),
        state("broken", "ellipsoid-like", 2.13, 0.01),
    ]
    rk = branches.rank_states(apart)
    assert not rk["undecided"] and rk["n_branches"] == 2
    no_bars = [state("growth", "axisymmetric", 2.1000), state("broken", "ellipsoid-like", 2.1001)]
    assert not branches.rank_states(no_bars)["undecided"]  # no error bars: nothing to compare


def test_states_of_one_class_within_the_error_or_the_tolerance_merge():
    states = [
        state("growth", "axisymmetric", 2.10000),
        state("from_a-", "axisymmetric", 2.10005),  # within MERGE_TOL
        state("from_a+", "axisymmetric", 2.13, 0.02),  # 0.03 from 2.10: beyond its 0.02 bar
        state("from_v-", "axisymmetric", 2.1150, 0.02),  # within its own error bar of 2.10
        state("broken", "ellipsoid-like", 2.10002),  # another class: its own branch
    ]
    rk = branches.rank_states(states)
    assert [s["role"] for s in states] == [
        "winner",
        "duplicate",
        "metastable",
        "duplicate",
        "metastable",
    ]
    assert [s["branch"] for s in states] == [0, 0, 2, 0, 1]
    assert rk["n_branches"] == 3 and rk["metastable_classes"] == "ellipsoid-like;axisymmetric"


def test_the_branch_table_shows_e_total_with_its_error_bar_where_estimated():
    """branches' markdown table: a line per point, a column per route; e_total ± e_total_error
    where the state has it (the digits of ``run``), bare where not; the winner bold."""
    states = [
        dict(state("growth", "axisymmetric", 2.02917, 0.0012), a=1.5, v=0.7),
        dict(state("broken", "ellipsoid-like", 2.04665), a=1.5, v=0.7),
        dict(state("growth", "axisymmetric", 2.26764, valid=False), a=1.5, v=0.8, reason="r"),
        dict(state("broken", "axisymmetric", 2.25582, 0.004, kind="saddle"), a=1.5, v=0.8),
    ]
    for pt in ((1.5, 0.7), (1.5, 0.8)):
        branches.rank_states([s for s in states if (s["a"], s["v"]) == pt])
    header, rule, *lines = branches.branch_table_lines(states)
    assert header == "| (a, v) | growth | broken |" and rule == "|---|---|---|"
    cells = [ln.strip("| ").split(" | ")[1:] for ln in lines]
    assert cells[0] == [
        f"**axisymmetric {plus_minus(2.02917, 0.0012)}**",
        "ellipsoid-like 2.0467",  # no error bar: bare
    ]
    assert cells[1] == ["— (r)", f"axisymmetric {plus_minus(2.25582, 0.004)} (saddle)"]


def test_the_neighbours_of_a_grid_point():
    a, v = (1.5, 1.6, 1.7), (0.7, 0.8)
    assert branches.neighbour_of((1.6, 0.7), "from_a-", a, v) == (1.5, 0.7)
    assert branches.neighbour_of((1.6, 0.7), "from_a+", a, v) == (1.7, 0.7)
    assert branches.neighbour_of((1.6, 0.7), "from_v+", a, v) == (1.6, 0.8)
    assert branches.neighbour_of((1.6, 0.7), "from_v-", a, v) is None  # the grid's edge
    assert branches.neighbour_of((1.5, 0.8), "from_a-", a, v) is None


def test_routes_must_include_growth_and_be_known():
    assert PhaseDiagramOptions(routes="growth, broken").route_list == ("growth", "broken")
    with pytest.raises(InputError, match="--routes"):
        PhaseDiagramOptions(routes="neighbours")
    with pytest.raises(InputError, match="--routes"):
        PhaseDiagramOptions(routes="growth,sideways")


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_routes_growth_neighbours_end_to_end(tmp_path):
    """A 2×1 grid at level 2, 8 steps a run: growth at both points, then each point from the
    other's state in OUT/routes/from_a±/ (initial.from_run = the neighbour's run); every state
    in branches.csv; a second call runs nothing (resumable)."""
    opts = PhaseDiagramOptions(
        a="1.2,1.3",
        v="0.8",
        level=2,
        max_steps=8,
        continue_factor=1,
        routes="growth,neighbours",
        out=str(tmp_path),
    )
    res = phase_diagram.phase_diagram(opts)
    assert str(tmp_path / "branches.csv") in res.files
    rows = read_csv(tmp_path / "branches.csv")
    assert [(r["a"], r["route"]) for r in rows] == [
        ("1.2", "growth"),
        ("1.2", "from_a+"),
        ("1.3", "growth"),
        ("1.3", "from_a-"),
    ]
    nb = tmp_path / "routes" / "from_a+" / "a1.2_v0.8"
    assert rows[1]["run_dir"] == str(nb)
    src = json.loads((nb / "sweep_params.json").read_text())["initial"]["from_run"]
    assert src == os.path.join(str(tmp_path), "a1.3_v0.8")
    assert json.loads((nb / "summary.json").read_text())["n_steps"] == 8
    # 8 steps: nothing converged, so no candidate; the point keeps its growth run
    assert {r["role"] for r in rows} == {"invalid"}
    table = read_csv(tmp_path / "phase_diagram.csv")
    assert list(table[0])[-4:] == branches.POINT_COLUMNS
    assert [r["n_branches"] for r in table] == ["0", "0"]
    assert table[0]["run_dir"] == os.path.join(str(tmp_path), "a1.2_v0.8")
    md = (tmp_path / "phase_diagram.md").read_text()
    assert "## Branches" in md and md.count("| — (") == 2 + 4  # no cell is a result

    def no_pool(*a, **k):
        raise AssertionError("a finished run was run again")

    mp = pytest.MonkeyPatch()
    mp.setattr(sweep.cf, "ProcessPoolExecutor", no_pool)
    try:
        phase_diagram.phase_diagram(opts)
    finally:
        mp.undo()


def test_the_ranked_figure_draws_metastable_states_dotted_and_marks_undecided(
    tmp_path, monkeypatch
):
    """The winner's slice solid, a metastable state's slice dotted over it, a '?' at an
    undecided point (a torus about z: each slice is two circles)."""
    import matplotlib.axes
    import meshio

    from validation.loop.reference_shapes import torus_grid

    x, c = torus_grid(16, 32, R=0.6, r=0.25)
    d = tmp_path / "torus"
    d.mkdir()
    meshio.write(str(d / "shape.vtu"), meshio.Mesh(x, [("triangle", c)]))
    (d / "summary.json").write_text(json.dumps({"shape_analysis": {"axis": [0.0, 0.0, 1.0]}}))
    styles, texts = [], []
    plot, text = matplotlib.axes.Axes.plot, matplotlib.axes.Axes.text
    monkeypatch.setattr(
        matplotlib.axes.Axes,
        "plot",
        lambda self, *a, **k: (styles.append((k.get("color"), k.get("ls"))), plot(self, *a, **k))[
            1
        ],
    )
    monkeypatch.setattr(
        matplotlib.axes.Axes,
        "text",
        lambda self, *a, **k: (texts.append(a[2]), text(self, *a, **k))[1],
    )
    row = {"a": 1.5, "v": 0.7, "run_dir": str(d), "undecided": True, "linestyle": "-"}
    winner = dict(row, shape_class="axisymmetric", measured_class="axisymmetric")
    meta = dict(row, shape_class="ellipsoid-like", measured_class="ellipsoid-like", linestyle=":")
    phase_diagram.phase_figure([winner], str(tmp_path / "pd.png"), overlays=[meta])
    slices = [s for s in styles if s[0] != "tab:orange"]  # not the ν curves
    assert slices == [("black", "-")] * 2 + [("0.4", ":")] * 2
    assert texts == ["?"]


def test_a_neighbour_route_grows_on_the_coarse_state_its_source_kept_else_on_the_level(tmp_path):
    """With the study's coarse level 3: from a source that kept a level-3 checkpoint the route
    keeps coarse level 3; from one that kept none (it grew again on level 4) it runs on level
    4 from the source's result."""
    from fenics_membrane.io import COARSE_CHECKPOINT, write_checkpoint

    make = phase_diagram.phase_params(level=4, coarse_level=3)
    kept, none = tmp_path / "kept", tmp_path / "none"
    kept.mkdir()
    none.mkdir()
    x, cells = np.eye(3), np.array([[0, 1, 2]])
    params = make((1.6, 0.8)).to_dict()
    write_checkpoint(str(kept / COARSE_CHECKPOINT), x, cells, {}, params)
    assert branches._from_neighbour(make, str(kept))((1.7, 0.8)).initial.coarse_level == 3
    assert branches._from_neighbour(make, str(none))((1.7, 0.8)).initial.coarse_level is None
