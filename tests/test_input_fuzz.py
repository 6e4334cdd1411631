"""Property-based tests (Hypothesis) of the input layer: any text for any numeric option, any
TOML value for any configuration field, any corruption of a small mesh file gives a valid
configuration (or mesh) or one ``InputError`` line, never another exception.

The parser and the parameter classes are called in this process (no subprocess per case), so
that a few hundred cases run in seconds. Each test records how many cases it generated in
``CASES``; ``test_zz_cases_were_generated`` prints them (``pytest -s``) and checks the floor.
"""

import argparse
import dataclasses
import math
import os
import tempfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fenics_membrane import cli
from fenics_membrane.errors import InputError
from fenics_membrane.geometry import surface
from fenics_membrane.geometry.intersection import count_self_intersections
from fenics_membrane.io import read_surface
from fenics_membrane.params import RunParams

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")  # meshio's OFF reader
CASES: dict[str, int] = {}
FUZZ = settings(
    max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)


def _count(name):
    CASES[name] = CASES.get(name, 0) + 1


def _subparsers():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def _numeric_options():
    """(subcommand, flag) of every option whose value is converted to a number."""
    out = []
    for name, p in _subparsers().items():
        for a in p._actions:
            numeric = a.type is not None and getattr(a.type, "__name__", "") in ("conv", "_volume")
            if numeric and a.option_strings:
                out.append((name, a.option_strings[0]))
    return out


NUMERIC = _numeric_options()
RECORDS = {
    "table1": "Table1Options",
    "phase-diagram": "PhaseDiagramOptions",
    "fig3": "Fig3Options",
    "stability": "StabilityOptions",
    "profile": "ProfileOptions",
}
POSITIONAL = {"stability": ["D"], "profile": ["D", "--q", "0.1"]}


def test_every_numeric_option_is_fuzzed():
    flags = {f for _, f in NUMERIC}
    assert {
        "--area",
        "--volume",
        "--level",
        "--max-steps",
        "--tol",
        "--workers",
        "--continue-factor",
        "--kicks",
    } <= flags and len(NUMERIC) >= 30


def _one_line(e: InputError) -> None:
    text = str(e)
    assert text and "\n" not in text and "Traceback" not in text


@FUZZ
@given(
    option=st.sampled_from(NUMERIC),
    text=st.one_of(
        st.text(max_size=12),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.integers(-(10**6), 10**6).map(str),
        st.sampled_from(
            [
                "free",
                "FREE",
                "nan",
                "-inf",
                "1e400",
                "0",
                "-0",
                "1_0",
                " 1 ",
                "0x10",
                "1e-6",
                "-1e-6",
                "True",
                "",
                "--",
                "--area",
            ]
        ),
    ),
)
def test_any_text_for_a_numeric_option_gives_a_configuration_or_one_line(option, text):
    _count("numeric options")
    command, flag = option
    argv = [command, *POSITIONAL.get(command, []), f"{flag}={text}"]
    try:
        args = cli.parse_args(argv)
        if command == "run":
            p = cli.params_from_args(args)
            assert isinstance(p, RunParams)
            value = getattr(
                getattr(p, args_dest(flag).split(".")[0]), args_dest(flag).split(".")[1]
            )
            assert value is None or math.isfinite(value)  # no NaN or inf accepted
        elif command in RECORDS:
            from fenics_membrane.studies import options

            cli._options(getattr(options, RECORDS[command]), args)
    except InputError as e:
        _one_line(e)


def args_dest(flag: str) -> str:
    """The RunParams field ('section.field') a run option sets."""
    run = _subparsers()["run"]
    return next(a.dest for a in run._actions if flag in a.option_strings)


def _field_cases():
    """(section, field) of every RunParams field."""
    p = RunParams()
    return [
        (f.name, g.name)
        for f in dataclasses.fields(p)
        for g in dataclasses.fields(getattr(p, f.name))
    ]


FIELDS = _field_cases()
SCALARS = st.one_of(
    st.booleans(),
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=10),
    st.sampled_from(["free", "lu", "mumps", "bgn", "sphere", "no", "yes", ""]),
    st.datetimes(),
)
TOML_VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=6,
)


@FUZZ
@given(cases=st.lists(st.tuples(st.sampled_from(FIELDS), TOML_VALUES), min_size=1, max_size=3))
def test_any_value_for_any_field_gives_a_configuration_or_one_line(cases):
    _count("TOML values")
    d: dict = {}
    for (section, name), value in cases:
        d.setdefault(section, {})[name] = value
    try:
        p = RunParams.from_dict(d)
        p.check_consistent()
        for (section, name), value in dict(cases).items():  # a field given twice: the last
            got = getattr(getattr(p, section), name)
            if isinstance(value, bool):
                assert got is value  # never "no" read as True
            elif isinstance(got, bool):
                raise AssertionError(f"{section}.{name}: {value!r} read as the boolean {got}")
    except InputError as e:
        _one_line(e)


@FUZZ
@given(
    section=st.sampled_from([f.name for f in dataclasses.fields(RunParams)] + ["bogus"]),
    value=TOML_VALUES,
)
def test_a_section_of_any_value_gives_a_configuration_or_one_line(section, value):
    _count("TOML sections")
    try:
        p = RunParams.from_dict({section: value})
    except InputError as e:
        _one_line(e)
    else:  # accepted only as a table of a known section, and then it is that section's record
        assert section != "bogus" and isinstance(value, dict), (section, value)
        assert isinstance(p, RunParams)


RUN_FLAGS = sorted(
    {
        f
        for a in cli.build_parser()._subparsers._group_actions[0].choices["run"]._actions
        for f in a.option_strings
    }
    - {"-h", "--help"}
)


@FUZZ
@given(
    argv=st.lists(
        st.one_of(
            st.sampled_from(RUN_FLAGS),
            st.sampled_from(RUN_FLAGS),
            st.text(max_size=8),
            st.sampled_from(["1", "0.8", "3", "free", "-1"]),
        ),
        max_size=8,
    )
)
def test_any_run_command_line_gives_a_configuration_or_one_line(argv):
    """Random sequences of run's flags and values (conflicts, repeats, missing values)."""
    _count("run command lines")
    try:
        p = cli.params_from_args(cli.parse_args(["run", *argv]))
        assert isinstance(p, RunParams)
    except InputError as e:
        _one_line(e)


def _off_text(x, cells):
    lines = ["OFF", f"{len(x)} {len(cells)} 0"]
    lines += [" ".join(repr(float(c)) for c in p) for p in x]
    lines += ["3 " + " ".join(str(int(i)) for i in c) for c in cells]
    return "\n".join(lines) + "\n"


SPHERE = _off_text(*surface.icosphere(1))
TOKENS = ["nan", "inf", "-inf", "1e308", "1e9", "-1", "999", "0", "x", "", "3 0 0 0", "1.5", "\n"]


@settings(
    max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    edits=st.lists(
        st.tuples(
            st.integers(0, 10**6),
            st.sampled_from(["replace", "delete", "insert"]),
            st.sampled_from(TOKENS),
        ),
        min_size=1,
        max_size=4,
    ),
    truncate=st.one_of(st.none(), st.integers(0, len(SPHERE))),
)
def test_any_corruption_of_a_mesh_file_gives_a_mesh_or_one_line(edits, truncate):
    """Random token edits (or a truncation) of an icosphere's OFF file: read_surface (the
    sphere checks) and the ``check`` reading (no sphere checks) return finite, in-range arrays
    or raise one InputError line."""
    _count("mesh corruptions")
    tokens = SPHERE.split(" ")
    for pos, op, tok in edits:
        i = pos % len(tokens)
        if op == "replace":
            tokens[i] = tok
        elif op == "delete" and len(tokens) > 1:
            del tokens[i]
        else:
            tokens.insert(i, tok)
    text = " ".join(tokens)[:truncate]
    fd, path = tempfile.mkstemp(suffix=".off")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        for sphere in (True, False):
            try:
                x, cells = read_surface(path, require_sphere=sphere)
            except InputError as e:
                _one_line(e)
                continue
            assert np.all(np.isfinite(x)) and np.abs(x).max() <= surface.COORDINATE_BOUND
            assert cells.min() >= 0 and cells.max() < len(x)
            if not sphere:  # what ``check`` counts next
                assert int(count_self_intersections(x, cells)) >= 0
    finally:
        os.unlink(path)


def test_zz_cases_were_generated():
    """Runs last in this module: each fuzz test generated its cases (printed with -s)."""
    print("\nHypothesis cases generated:", CASES)
    if len(CASES) < 4:
        pytest.skip("run with the whole module to count the cases")
    assert all(n >= 100 for n in CASES.values()), CASES
