"""The study commands (``table1``, ``phase-diagram``, ``fig3``, ``stability``, ``profile``,
``status``): their options records, their help, SIGTERM to a sweep."""

import json
import signal
import subprocess
import time

import pytest

from fenics_membrane.cli import SIGTERM_MESSAGE
from tests.cli.conftest import EXE, cli

STUDIES = [
    (["table1"], "Table1Options", {}),
    (["phase-diagram"], "PhaseDiagramOptions", {}),
    (["fig3"], "Fig3Options", {}),
    (
        ["fig3", "--level", "3", "--coarse-level", "2"],
        "Fig3Options",
        {"level": 3, "coarse_level": 2},
    ),
    (
        ["phase-diagram", "--level", "4", "--coarse-level", "none"],
        "PhaseDiagramOptions",
        {"level": 4, "coarse_level": "none"},
    ),
    (["stability", "D"], "StabilityOptions", {"run_dir": "D"}),
    (["profile", "D", "--q", "0.1"], "ProfileOptions", {"run_dir": "D", "q": "0.1"}),
    (["status", "D"], "StatusOptions", {"dirs": ["D"]}),
    (
        [
            "table1",
            "--level",
            "3",
            "--stiffness",
            "2e3",
            "--workers",
            "2",
            "--ranks-per-point",
            "2",
            "--max-steps",
            "9",
            "--out",
            "o",
        ],
        "Table1Options",
        {
            "level": 3,
            "stiffness": 2e3,
            "workers": 2,
            "ranks_per_point": 2,
            "max_steps": 9,
            "out": "o",
        },
    ),
    (
        [
            "phase-diagram",
            "--a",
            "1.2,1.3",
            "--v",
            "0.8",
            "--continue-factor",
            "2",
            "--contact",
            "off",
            "--remesh",
            "10",
            "--no-fold-barriers",
        ],
        "PhaseDiagramOptions",
        {
            "a": "1.2,1.3",
            "v": "0.8",
            "continue_factor": 2.0,
            "contact": "off",
            "remesh": 10.0,
            "fold_barriers": False,
        },
    ),
    (
        [
            "stability",
            "D",
            "--kicks",
            "2",
            "--amplitude",
            "0.01",
            "--energy-tol",
            "1e-4",
            "--out",
            "o",
        ],
        "StabilityOptions",
        {"run_dir": "D", "kicks": 2, "amplitude": 0.01, "energy_tol": 1e-4, "out": "o"},
    ),
    (
        ["profile", "D", "--q", "0.1", "--area", "1.2", "--volume", "0.8", "--max-steps", "5"],
        "ProfileOptions",
        {"run_dir": "D", "q": "0.1", "a": 1.2, "v": 0.8, "max_steps": 5},
    ),
    (["status", "--json", "D", "E"], "StatusOptions", {"dirs": ["D", "E"], "as_json": True}),
]


@pytest.mark.parametrize("args,record,fields", STUDIES)
def test_a_study_gets_the_options_given_and_its_records_defaults_for_the_rest(args, record, fields):
    from fenics_membrane import cli as cli_module
    from fenics_membrane.studies import options

    cls = getattr(options, record)
    opts = cli_module._options(cls, cli_module.parse_args(args))
    assert opts == cls(**fields)


def test_the_help_shows_the_records_defaults():
    from fenics_membrane.studies.options import PhaseDiagramOptions, StabilityOptions

    _, out, _ = cli("phase-diagram", "--help")
    words = " ".join(out.split())
    assert f"(default {PhaseDiagramOptions.continue_factor:g}; 1: no continuation)" in words
    assert f"(default {PhaseDiagramOptions.out})" in words
    _, out, _ = cli("stability", "--help")
    assert f"(default {StabilityOptions.amplitude})" in " ".join(out.split())


def test_sigterm_to_a_sweep_says_how_to_resume(tmp_path):
    """SIGTERM to a serial sweep's own process (``kill PID``) ends it by the signal, as before,
    but first prints one line saying how to resume; its worker stops the point it was running
    with a checkpoint and an 'interrupted' summary."""
    out = tmp_path / "t1"
    p = subprocess.Popen(
        EXE + ["table1", "--level", "3", "--workers", "1", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t0 = time.time()
    while not list(out.glob("*/checkpoint.npz")) and time.time() - t0 < 180:
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == -signal.SIGTERM
    assert SIGTERM_MESSAGE in err.splitlines()
    t0 = time.time()
    summaries = []
    while time.time() - t0 < 60:
        summaries = [json.loads(s.read_text()) for s in out.glob("*/summary.json")]
        if any(s.get("status") == "interrupted" for s in summaries):
            break
        time.sleep(0.2)
    assert [s["status"] for s in summaries] == ["interrupted"]
