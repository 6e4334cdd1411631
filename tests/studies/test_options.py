"""The studies' options records: their checks (the messages the command line prints, word for
word), the grids they read, and what they hold by default."""

import math

import pytest

from fenics_membrane.errors import InputError
from fenics_membrane.params import InitialParams
from fenics_membrane.studies.options import (
    CONTINUE_FACTOR,
    Fig3Options,
    PhaseDiagramOptions,
    ProfileOptions,
    StabilityOptions,
    StatusOptions,
    Table1Options,
    contact_option,
    parse_range,
)

BAD = [
    (Table1Options, {"workers": 0}, "--workers must be >= 1, got 0"),
    (
        Table1Options,
        {"level": 12},
        "level (icosphere refinement) must be an integer in 0..8, got 12",
    ),
    (
        Table1Options,
        {"stiffness": -1.0},
        "container.stiffness (container penalty μ_c) must be a positive number, got -1.0",
    ),
    (Table1Options, {"max_steps": -3}, "max_steps must be a non-negative integer, got -3"),
    (
        PhaseDiagramOptions,
        {"a": "1.1:x:0.1"},
        "grid '1.1:x:0.1': expected start:stop:step or numbers separated by commas",
    ),
    (
        PhaseDiagramOptions,
        {"v": "0.9:0.5:0.1"},
        "grid '0.9:0.5:0.1': need step > 0 and stop >= start",
    ),
    (
        PhaseDiagramOptions,
        {"continue_factor": 0.5},
        "--continue-factor 0.5 must be >= 1 (1: no continuation)",
    ),
    (
        PhaseDiagramOptions,
        {"contact": "sometimes"},
        "--contact 'sometimes': expected on, off or a number a0",
    ),
    (PhaseDiagramOptions, {"workers": 0}, "--workers must be >= 1, got 0"),
    (Fig3Options, {"level": 1}, "--level must be >= 2 (stage 1 runs on level - 1), got 1"),
    (Fig3Options, {"level": 10}, "level (icosphere refinement) must be an integer in 0..8, got 9"),
    (Fig3Options, {"level": 9}, "level (icosphere refinement) must be an integer in 0..8, got 9"),
    (StabilityOptions, {"run_dir": "r", "kicks": 0}, "--kicks must be >= 1, got 0"),
    (StabilityOptions, {"run_dir": "r", "amplitude": 0.0}, "--amplitude must be > 0, got 0.0"),
    (StabilityOptions, {"run_dir": "r", "energy_tol": -1.0}, "--energy-tol must be > 0, got -1.0"),
    (StabilityOptions, {"run_dir": "r", "workers": 0}, "--workers must be >= 1, got 0"),
    (
        ProfileOptions,
        {"run_dir": "r", "q": "0.01:0.0:0.01"},
        "grid '0.01:0.0:0.01': need step > 0 and stop >= start",
    ),
    (
        ProfileOptions,
        {"run_dir": "r", "q": "0.01,inf"},
        "--q '0.01,inf': the values must be finite numbers",
    ),
    (StatusOptions, {"dirs": []}, "status needs a list of directories, got []"),
]


@pytest.mark.parametrize("record,kwargs,message", BAD)
def test_a_bad_option_is_named_in_one_message(record, kwargs, message):
    with pytest.raises(InputError) as e:
        record(**kwargs)
    assert str(e.value) == message


def test_the_first_bad_option_is_the_one_reported():
    """In the order the command line reported them before it built records: the grids, then
    the continuation factor, then the workers."""
    with pytest.raises(InputError, match="^grid 'x'"):
        PhaseDiagramOptions(a="x", continue_factor=0.1, workers=0)
    with pytest.raises(InputError, match="^--continue-factor"):
        PhaseDiagramOptions(continue_factor=0.1, workers=0)
    with pytest.raises(InputError, match="^--kicks"):
        StabilityOptions("r", kicks=0, amplitude=0.0)


def test_parse_range():
    assert parse_range("1.1:1.7:0.1") == [1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7]
    assert parse_range("0.5:0.9:0.1") == [0.5, 0.6, 0.7, 0.8, 0.9]
    assert parse_range("0.02:0.1:0.04") == [0.02, 0.06, 0.1]
    assert parse_range("1.2") == [1.2]
    assert parse_range("0.03,0.01") == [0.03, 0.01]  # walked in the order given


def test_grids_as_text_or_numbers_are_the_same():
    text = PhaseDiagramOptions(a="1.2:1.4:0.1", v="0.8")
    numbers = PhaseDiagramOptions(a=(1.2, 1.3, 1.4), v=[0.8])
    assert text.a_values == numbers.a_values == (1.2, 1.3, 1.4)
    assert text.v_values == numbers.v_values == (0.8,)
    assert (
        ProfileOptions("r", q="0.02,0.01").q_values
        == ProfileOptions("r", q=[0.02, 0.01]).q_values
        == (0.02, 0.01)
    )
    assert PhaseDiagramOptions().a_values == tuple(parse_range("1.1:1.7:0.1"))


def test_contact_rule():
    assert contact_option(None) is None
    assert contact_option("on") is True and contact_option(True) is True
    assert contact_option("off") is False and contact_option(False) is False
    assert contact_option("1.45") == 1.45 and contact_option(1.5) == 1.5
    assert PhaseDiagramOptions(contact="1.3").contact_rule == 1.3


def test_defaults():
    """What a study does when it is told nothing (the command line shows these, tests/cli/)."""
    assert (Table1Options().level, Table1Options().out) == (4, "results/table1")
    assert PhaseDiagramOptions().continue_factor == CONTINUE_FACTOR == 5.0
    assert PhaseDiagramOptions().fold_barriers and PhaseDiagramOptions().contact_rule is None
    assert Fig3Options().level == InitialParams().level
    s = StabilityOptions("r")
    assert (s.kicks, s.amplitude, s.energy_tol, s.workers, s.out) == (4, 0.005, 1e-3, 1, None)
    assert math.isfinite(ProfileOptions("r", q="0.1").q_values[0])


def test_the_phase_diagram_grows_on_level_3_at_level_4_unless_told_otherwise():
    """--coarse-level auto (the default): level 3 under a grid at level 4 or finer, none at
    level 3 or coarser; none (or None) grows on --level itself; an integer is taken as given."""
    assert PhaseDiagramOptions(level=4).grown_on == 3 == PhaseDiagramOptions(level=5).grown_on
    assert PhaseDiagramOptions().grown_on is None and PhaseDiagramOptions(level=2).grown_on is None
    assert PhaseDiagramOptions(level=4, coarse_level="none").grown_on is None
    assert PhaseDiagramOptions(level=4, coarse_level=None).grown_on is None
    assert PhaseDiagramOptions(level=5, coarse_level=4).grown_on == 4
    with pytest.raises(InputError, match="an integer, auto or none, got 'coarse'"):
        PhaseDiagramOptions(level=4, coarse_level="coarse")
    with pytest.raises(InputError, match="below --level 4"):
        PhaseDiagramOptions(level=4, coarse_level=4)


def test_records_are_frozen():
    with pytest.raises(AttributeError):
        Table1Options().level = 3
