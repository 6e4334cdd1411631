"""The phase diagram's table on synthetic summaries: CSV rows, the markdown grid with error
bars and saddles, the fold-barrier count, and the per-point protocol."""

import csv

import pytest

from fenics_membrane.analysis.error_estimate import plus_minus
from fenics_membrane.studies import phase_diagram
from fenics_membrane.studies.options import contact_option
from fenics_membrane.summary import Summary
from tests.studies.conftest import md_grid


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
    grid = md_grid((tmp_path / "pd.md").read_text())
    assert grid["v \\ a"] == ["1.2", "1.5"]
    assert grid["0.8"] == [f"axisym. {plus_minus(1.97603, 0.00031)}", "ellipsoid-like 2.1000"]
    assert " ± " in grid["0.8"][0] and "±" not in grid["0.8"][1]
    assert grid["0.9"][0].startswith("— (axisymmetric: not converged")
    assert grid["0.9"][1] == "stomatocyte-like 2.1000 (saddle)"
    assert [k for k in grid if k[:2] == "0."] == ["0.9", "0.8"]  # highest v first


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
