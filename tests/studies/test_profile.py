"""``fenics-membrane profile``: a point's row and validity read from its run's summary (the
walk itself runs in the command tests, tests/cli/, and the slow studies)."""

import math

from fenics_membrane.studies.profile import PROFILE_COLUMNS, ProfilePoint, profile_row
from fenics_membrane.summary import Summary

HELD = {
    "quadrupole": 0.0201,
    "target": 0.02,
    "multiplier": -0.4,
    "de_total_dQ": 0.4 / (8 * math.pi),
    "axis": [0.0, 0.0, 1.0],
    "direction": [1.0, 0.0, 0.0],
    "rotations": 0,
}
POINT = {
    "status": "finished",
    "converged": True,
    "self_intersections": 0,
    "e_total": 1.71,
    "e_b": 1.69,
    "shape_class": "ellipsoid-like",
    "axisymmetry_deviation": 0.02,
    "n_steps": 39,
    "wall_s": 2.0,
    "n_vertices": 162,
    "min_gap": 0.03,
    "a": 1.1,
    "v": 0.9,
    "order_parameter": HELD,
}


def test_a_points_row_has_the_profile_columns_read_from_its_summary():
    """Every column but the point's own is the summary.json value of that name (read by name
    here, by attribute in the row); Q and the slope come from the held order parameter."""
    row = profile_row(0.02, Summary.from_json(POINT), "out/q_0.02")
    assert sorted(row) == sorted(PROFILE_COLUMNS)
    assert (row["q_target"], row["run_dir"]) == (0.02, "out/q_0.02")
    assert (row["quadrupole"], row["de_total_dQ"]) == (HELD["quadrupole"], HELD["de_total_dQ"])
    assert {c: row[c] for c in PROFILE_COLUMNS if c in POINT} == {
        c: POINT[c] for c in PROFILE_COLUMNS if c in POINT
    }
    assert len([c for c in PROFILE_COLUMNS if c in POINT]) == len(PROFILE_COLUMNS) - 4


def test_a_point_is_valid_only_if_its_run_converged_without_crossings():
    good = ProfilePoint(0.02, Summary.from_json(POINT), "d")
    assert (
        good.valid and good.slope == HELD["de_total_dQ"] and good.quadrupole == HELD["quadrupole"]
    )
    crossing = ProfilePoint(0.02, Summary.from_json(dict(POINT, self_intersections=2)), "d")
    failed = ProfilePoint(0.02, Summary.of_status("error: RuntimeError: x"), "d")
    assert not crossing.valid and not failed.valid
    assert math.isnan(failed.slope) and math.isnan(failed.e_total)
