"""``fenics-membrane stability DIR``: the verdict rule on hand-made kick ends, and the command
as a user runs it (the kicks' parameters, outputs, resumption, bad input)."""

import csv
import json
import os

import pytest

from fenics_membrane.io import read_checkpoint
from fenics_membrane.studies.stability import STABILITY_COLUMNS, kick_records, stability_verdict
from fenics_membrane.summary import Summary
from tests.cli.conftest import cli, error_line

BASE = Summary.from_json({"e_total": 2.0, "shape_class": "ellipsoid-like"})


def kick(k, de, cls="ellipsoid-like", converged=True, crossings=0, status="finished"):
    """Kick k as stability sees it: a summary ending at e_total 2 + de, beside BASE."""
    s = Summary.from_json(
        {
            "e_total": 2.0 + de,
            "shape_class": cls,
            "converged": converged,
            "self_intersections": crossings,
            "status": status,
        }
    )
    return kick_records(BASE, {k: s}, "out")[0]


@pytest.mark.parametrize(
    "rows, verdict, words",
    [
        ([kick(1, 2e-4), kick(2, -3e-4)], "stable", "came back"),
        ([kick(1, 2e-4), kick(2, -7e-3, "axisymmetric")], "unstable", "kick 2 ended axisymmetric"),
        (
            [kick(1, -2e-3), kick(2, 1e-4)],
            "unstable",
            "kick 1 ended ellipsoid-like, e_total -2.00e-03",
        ),
        (
            [kick(1, 1e-4, "axisymmetric")],
            "unstable",
            "kick 1 ended axisymmetric",
        ),  # same energy, other class
        (
            [kick(1, 1e-4), kick(2, 3e-3, "axisymmetric")],
            "undecided",
            "more than 0.001 above",
        ),  # other class, higher
        (
            [kick(1, 1e-4), kick(2, -0.2, converged=False, status="diverged: step size collapsed")],
            "undecided",
            "1 of 2 kicks did not converge",
        ),
        (
            [kick(1, 1e-4), kick(2, -0.1, crossings=3)],
            "undecided",
            "did not converge without self-intersections",
        ),
        ([kick(1, 1e-4), kick(2, 3e-3)], "undecided", "more than 0.001 above"),
    ],
)
def test_the_verdict_follows_the_documented_rule(rows, verdict, words):
    """stable: all valid, same class, |Δ| ≤ δ; unstable: a valid kick lower than −δ, or in another
    class not above +δ (it wins over invalid kicks: a lower state was found); undecided: otherwise.
    The spread counts the state and its valid kicks only."""
    v = stability_verdict(BASE, rows, 1e-3)
    assert v["verdict"] == verdict and words in v["reason"], v
    valid = [
        r.e_total
        for r in rows
        if r.summary.convergence.converged and r.summary.contact.self_intersections == 0
    ]
    assert v["energy_spread"] == pytest.approx(max(valid + [2.0]) - min(valid + [2.0]), abs=1e-15)


@pytest.mark.parametrize(
    "control, rows, verdict, words",
    [
        (kick(0, 5e-4), [kick(1, 2e-4)], "stable", "came back"),
        (
            kick(0, 4.6e-3),
            [kick(1, 2e-4)],
            "undecided",
            "unkicked restart (kick 0) does not stay: it ended ellipsoid-like, e_total +4.60e-03",
        ),
        (
            kick(0, 1e-4, "axisymmetric"),
            [kick(1, 2e-4)],
            "undecided",
            "does not stay: it ended axisymmetric",
        ),
        (
            kick(0, 0.0, converged=False, status="finished"),
            [kick(1, 2e-4)],
            "undecided",
            "does not stay: it ended finished",
        ),
        (
            kick(0, 4.6e-3),
            [kick(1, -8e-3, "axisymmetric")],
            "unstable",
            "kick 1 ended axisymmetric",
        ),  # a lower state wins
    ],
)
def test_stable_needs_the_unkicked_control_to_stay(control, rows, verdict, words):
    """The restart alone (kick 0) can move a level-3 state by 10⁻³: a kick that 'comes back'
    means nothing unless the control does too; a lower state found by a kick still counts."""
    v = stability_verdict(BASE, rows, 1e-3, control)
    assert v["verdict"] == verdict and words in v["reason"], v


def test_a_kicks_row_has_the_table_columns_read_from_its_summary():
    """Kick.row: STABILITY_COLUMNS in order, each summary column the value summary.json holds
    under that name (read by name here, by attribute in the row), the kick's own three beside."""
    d = {
        "e_total": 2.004,
        "e_b": 1.9,
        "shape_class": "axisymmetric",
        "axisymmetry_deviation": 0.01,
        "converged": True,
        "self_intersections": 0,
        "n_steps": 40,
        "wall_s": 3.5,
        "status": "finished",
        "min_angle_deg": 21.0,
        "n_vertices": 642,
        "tension": 0.3,
    }
    (k,) = kick_records(BASE, {3: Summary.from_json(d)}, "out")
    row = k.row()
    assert list(row) == STABILITY_COLUMNS
    assert (row["kick"], row["run_dir"]) == (3, os.path.join("out", "kick_3"))
    assert row["delta_e_total"] == pytest.approx(0.004, abs=1e-15) and k.valid
    assert {c: row[c] for c in STABILITY_COLUMNS if c in d} == {
        c: d[c] for c in STABILITY_COLUMNS if c in d
    }
    assert len([c for c in STABILITY_COLUMNS if c in d]) == len(STABILITY_COLUMNS) - 3


def test_stability_kicks_the_runs_state_with_its_model_and_resumes(tmp_path):
    """Each kick is the run's final shape, kicked with seed k (kick 0: not kicked, the control),
    relaxed at the run's (a, v) with the run's parameters and contact length; the table, report
    and figure are written; a second call runs nothing again. Not converged within the step
    cap: 'undecided', exit status 1."""
    base = str(tmp_path / "base")
    rc, _, err = cli(
        "run",
        "--area",
        "1.1",
        "--volume",
        "0.9",
        "--level",
        "2",
        "--contact",
        "--ramp-steps",
        "3",
        "--stiffness",
        "2e3",
        "--max-steps",
        "200",
        "--tol",
        "1e-3",
        "--no-picture",
        "--quiet",
        "--out",
        base,
    )
    assert rc == 0, err
    with open(os.path.join(base, "summary.json")) as f:
        s = json.load(f)
    assert s["converged"], s["status"]
    rc, out, err = cli(
        "stability", base, "--kicks", "2", "--amplitude", "0.004", "--max-steps", "2"
    )
    assert rc == 1, err
    st = os.path.join(base, "stability")
    with open(os.path.join(st, "stability.json")) as f:
        rep = json.load(f)
    assert rep["verdict"] == "undecided" and rep["state"]["e_total"] == s["e_total"]
    assert f"stability of {base}: undecided" in out
    h_base = read_checkpoint(base)[2]["contact_h"]
    assert rep["control"]["kick"] == 0 and len(rep["kicks"]) == 2
    for k in (0, 1, 2):
        d = os.path.join(st, f"kick_{k}")
        with open(os.path.join(d, "sweep_params.json")) as f:
            p = json.load(f)
        assert (
            p["initial"]["mesh"] == os.path.join(os.path.abspath(base), "shape.vtu")
            and p["initial"]["keep_size"]
        )
        assert (
            p["initial"]["perturb"] == (0.004 if k else 0.0) and p["initial"]["perturb_seed"] == k
        )
        assert (
            p["container"]["stiffness"] == 2e3
            and p["contact"]["enabled"]
            and p["stepper"]["tol"] == 1e-3
        )
        assert p["stepper"]["max_steps"] == 2 and p["stepper"]["start_phase"] == "normal"
        with open(os.path.join(d, "summary.json")) as f:
            ks = json.load(f)
        assert ks["contact_h"] == h_base and ks["n_steps"] == (
            1 if k == 0 else 2
        )  # the control stays at once
        row = rep["kicks"][k - 1] if k else rep["control"]
        assert row["delta_e_total"] == pytest.approx(ks["e_total"] - s["e_total"], abs=1e-15)
    with open(os.path.join(st, "stability.csv")) as f:
        assert [r["kick"] for r in csv.DictReader(f)] == ["0", "1", "2"]
    assert os.path.getsize(os.path.join(st, "stability.png")) > 0
    mtime = os.path.getmtime(os.path.join(st, "kick_1", "summary.json"))
    rc, _, err = cli("stability", base, "--kicks", "2", "--amplitude", "0.004", "--max-steps", "2")
    assert rc == 1 and "kick_1: finished earlier, skipped" in err
    assert os.path.getmtime(os.path.join(st, "kick_1", "summary.json")) == mtime


def test_stability_refuses_what_it_cannot_test(tmp_path):
    rc, _, err = cli("stability", str(tmp_path))
    assert rc == 2 and "no summary.json" in error_line(err)
    run = str(tmp_path / "r")
    rc, _, err = cli(
        "run",
        "--area",
        "1",
        "--volume",
        "0.9",
        "--initial",
        "prolate",
        "--no-container",
        "--level",
        "2",
        "--max-steps",
        "2",
        "--no-picture",
        "--quiet",
        "--out",
        run,
    )
    assert rc == 0, err
    rc, _, err = cli("stability", run)
    assert rc == 2 and "needs a converged run" in error_line(err)
    for opt, val in (("--kicks", "0"), ("--amplitude", "0"), ("--energy-tol", "-1")):
        rc, _, err = cli("stability", run, opt, val)
        assert rc == 2 and opt in error_line(err)


def test_a_converged_confined_state_comes_back_from_its_kicks(tmp_path):
    """The (1.1, 0.9) invagination (the paper's Table 1, level 2 here) is a stable state. Its
    restart in normal-only steps (``start_phase`` normal, what the kicks use) stays put: one
    step, e_total to rounding; kicked by 0.004 (about h/60) it comes back within 1e-4, so the
    verdict is 'stable'. (Restarted with BGN steps, the same state leaves: at the angle floor
    after 10 steps, e_total 2.085 against 1.714.)"""
    base = str(tmp_path / "base")
    rc, _, err = cli(
        "run",
        "--area",
        "1.1",
        "--volume",
        "0.9",
        "--level",
        "2",
        "--ramp-steps",
        "20",
        "--no-picture",
        "--quiet",
        "--out",
        base,
    )
    assert rc == 0, err
    rc, out, err = cli("stability", base, "--kicks", "2", "--amplitude", "0.004", "--workers", "2")
    assert rc == 0, err
    with open(os.path.join(base, "stability", "stability.json")) as f:
        rep = json.load(f)
    assert rep["verdict"] == "stable", rep["reason"]
    assert rep["control"]["n_steps"] == 1 and abs(rep["control"]["delta_e_total"]) < 1e-12
    assert all(r["n_steps"] > 5 and abs(r["delta_e_total"]) < 1e-4 for r in rep["kicks"])
    assert rep["energy_spread"] < 1e-4
