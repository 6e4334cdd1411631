"""``fenics-membrane validate`` and ``hessian``: the validation package under the command
line's name."""

import json
import subprocess
import sys

import pytest

from tests.cli.conftest import FREE_RUN, cli


@pytest.mark.parametrize(
    "args,usage",
    [
        (["validate", "--help"], "usage: fenics-membrane validate COMMAND [ARGS ...]"),
        (["validate", "report", "--help"], "usage: fenics-membrane validate report [-h] --out OUT"),
        (
            ["hessian", "--help"],
            "usage: fenics-membrane hessian [-h] [--full] [--json OUT] RUN_DIR",
        ),
    ],
)
def test_validate_and_hessian_pass_their_arguments_on(args, usage):
    """``validate CMD …`` is ``python -m validation CMD …`` and ``hessian …`` is ``python -m
    validation.hessian …``, under the command line's own name."""
    code, out, err = cli(*args)
    assert code == 0, err
    assert out.startswith(usage)


@pytest.mark.parametrize(
    "command,module", [("validate", "validation.__main__"), ("hessian", "validation.hessian")]
)
def test_without_the_validation_package_the_command_says_where_it_is(
    command, module, monkeypatch, capsys
):
    """An installed package has no ``validation`` beside it: one line, status 2."""
    from fenics_membrane import cli as cli_module

    for name in ("validation", module):
        monkeypatch.setitem(sys.modules, name, None)  # import of it fails
    assert cli_module.main([command, "--help"]) == 2
    assert capsys.readouterr().err == (
        f"fenics-membrane: error: {command} needs the validation package ({module}), which is "
        "part of the source tree, not of the installed package: run it from the checkout, or "
        "put the checkout on PYTHONPATH\n"
    )


def test_validate_without_a_command_lists_the_commands():
    code, out, _ = cli("validate")
    assert code == 2 and "report" in out and out.startswith("usage: fenics-membrane validate")


def test_hessian_is_the_validation_module_on_a_run(tmp_path):
    """The same second variation, printed and written the same, by both entry points."""
    run = tmp_path / "run"
    assert cli(*FREE_RUN, "--out", str(run))[0] == 0
    code, out, err = cli("hessian", str(run), "--json", str(tmp_path / "a.json"))
    assert code == 0, err
    r = subprocess.run(
        [sys.executable, "-m", "validation.hessian", str(run), "--json", str(tmp_path / "b.json")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert out == r.stdout and out.startswith(f"{run}: 162 vertices")
    a, b = (json.loads((tmp_path / f"{x}.json").read_text()) for x in "ab")
    assert a == b
