"""Figure titles from a run's summary (``plotting.figures.run_title``).

The title shows the held targets a and v: a target that is null (the volume of a run with
``--volume free``) is not held and is left out instead of being formatted.
"""

import pytest

from fenics_membrane.analysis.error_estimate import plus_minus
from fenics_membrane.plotting.figures import run_title
from fenics_membrane.summary import Summary

AREA_ONLY = {"a_target": 1.2, "v_target": None, "a": 1.2, "v": 0.731, "e_b": 1.5, "valid": True}
BOTH = {"a_target": 1.2, "v_target": 0.8, "a": 1.2, "v": 0.8, "e_b": 1.5, "valid": True}


@pytest.mark.parametrize("wrap", [dict, Summary.from_json], ids=["json", "Summary"])
def test_area_only_run_shows_the_area_and_not_the_free_volume(wrap):
    title = run_title(wrap(AREA_ONLY))
    assert title.split()[0] == "a=1.2"
    assert "v=" not in title
    assert "e_b=1.500" in title


@pytest.mark.parametrize("wrap", [dict, Summary.from_json], ids=["json", "Summary"])
def test_held_volume_is_shown_after_the_area(wrap):
    assert run_title(wrap(BOTH)).split()[:2] == ["a=1.2", "v=0.8"]


def test_summary_without_targets_shows_the_final_values():
    old = {"a": 1.1, "v": 0.75, "e_b": 1.0}
    assert run_title(old).split()[:2] == ["a=1.1", "v=0.75"]
    assert run_title(Summary.from_json(old)).split()[:2] == ["a=1.1", "v=0.75"]


def test_invalid_run_says_why():
    bad = {**BOTH, "valid": False, "converged": False, "self_intersections": 3}
    title = run_title(bad)
    assert "INVALID" in title and "not converged" in title and "3 self-int." in title


@pytest.mark.parametrize("wrap", [dict, Summary.from_json], ids=["json", "Summary"])
def test_e_b_carries_its_error_bar_when_the_run_estimated_one(wrap):
    """e_b ± e_b_error by the digits ``run`` prints (``plus_minus``); 3 decimals without one."""
    title = run_title(wrap({**BOTH, "e_b": 1.97603, "e_b_error": 0.00031}))
    assert f"e_b={plus_minus(1.97603, 0.00031)}" in title and " ± " in title
    assert "±" not in run_title(wrap({**BOTH, "e_b_error": None}))
