"""The studies' printed energies (``studies.error_bar.energy_text``): the digits of ``run`` and
``table1`` when the error is known, the table's own bare format when it is not."""

import math

import pytest

from fenics_membrane.analysis.error_estimate import plus_minus
from fenics_membrane.studies.error_bar import energy_text


@pytest.mark.parametrize(
    "value, error",
    [(1.97603, 0.00031), (1.9465, 0.0671), (1.38744043, 2.2e-6), (2.0, 0.5), (2.0, 12.3)],
)
def test_a_known_error_is_printed_by_the_rule_of_run_and_table1(value, error):
    text = energy_text(value, error)
    assert text == plus_minus(value, error)
    shown, bar = text.split(" ± ")
    assert len(shown.split(".")[1]) == len(bar.split(".")[1])  # the same decimal place
    assert float(bar) >= error  # rounded up, never down
    assert abs(float(shown) - value) <= 0.5 * 10 ** -len(shown.split(".")[1])


def test_a_large_error_keeps_the_value_at_four_decimals():
    assert energy_text(2.0, 12.3) == "2.0000 ± 12.3000"
    assert energy_text(1.0, 0.5) == "1.0000 ± 0.5000"


def test_an_error_of_zero_is_shown_as_zero():
    assert energy_text(1.5, 0.0) == "1.5000 ± 0.0000"


@pytest.mark.parametrize("error", [None, math.nan, math.inf, "x", True])
def test_no_error_bar_prints_the_bare_value_in_the_tables_format(error):
    assert energy_text(1.97603, error) == "1.9760"
    assert energy_text(1.97603, error, bare=".6f") == "1.976030"
    assert "±" not in energy_text(1.97603, error, bare=".3f")


@pytest.mark.parametrize("value", [None, "", "x"])
def test_a_missing_value_is_the_tables_mark_with_or_without_an_error(value):
    assert energy_text(value, 0.001) == "—"
    assert energy_text(value, None, missing="-") == "-"


def test_a_nan_value_is_printed_as_nan():
    assert energy_text(math.nan, None) == "nan"
    assert energy_text(math.nan, 0.001).startswith("nan ± ")
