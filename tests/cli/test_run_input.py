"""``fenics-membrane run`` (and ``check``) refuse bad input: messages word for word, exit
status 2, nothing written where it should not be.

Many tests here pin one defect of bad input that once passed as valid or ended in a traceback.
"""

import json
import os

import meshio
import numpy as np
import pytest

from fenics_membrane.geometry import surface
from fenics_membrane.io import read_surface
from fenics_membrane.params import RunParams
from tests.cli.conftest import FREE_RUN, OFF_TETRA, cli, error_line, main_error

BAD = [
    (["run", "--area", "-1"], "a (area A = a·4π) must be a positive number, got -1.0"),
    (
        ["run", "--area", "1", "--volume", "0"],
        "v (volume V = v·4π/3) must be a positive number, got 0.0",
    ),
    (
        ["run", "--area", "1", "--volume", "1.2"],
        "reduced volume v/a^(3/2) = 1.2 > 1: no closed surface has it (isoperimetric "
        "inequality); lower v or raise a",
    ),
    (["run", "--area", "abc"], "argument --area: not a number: 'abc'"),
    (["run", "--bogus"], "unrecognized arguments: --bogus"),
    (["run", "--level", "12"], "level (icosphere refinement) must be an integer in 0..8, got 12"),
    (["run", "--mesh", "/nonexistent.msh"], "mesh file not found: /nonexistent.msh"),
    (
        ["run", "--area", "1", "--volume", "1", "--no-container", "--level", "3"],
        "reduced volume 1 cannot be reached by a polyhedron with 642 vertices (the icosphere "
        "of that size "
        "has 0.998522); hold the area only (omit --volume) or lower v",
    ),
    (["run", "--restart", "/nonexistent"], "no checkpoint to restart from: /nonexistent"),
    (
        ["run", "--solver", "cg"],
        "argument --solver: invalid choice: 'cg' (choose from lu, gmres-block)",
    ),
    (
        ["run", "--finish", "nope"],
        "argument --finish: invalid choice: 'nope' (choose from flow, newton)",
    ),
    (
        ["run", "--finish", "newton", "--scheme", "dziuk"],
        "stepper.finish newton needs stepper.scheme bgn (Newton's fixed point is the BGN "
        "scheme's normal stationarity), got scheme 'dziuk'",
    ),
    (
        ["run", "--newton-from", "0"],
        "stepper.newton_from (hand-over stationarity) must be a positive number, got 0.0",
    ),
    (
        ["run", "--finish", "newton", "--quadrupole", "0.02"],
        "stepper.finish newton cannot hold the order parameter (quadrupole.target): "
        "use finish flow",
    ),
    (
        ["phase-diagram", "--a", "1.1", "--v", "0.8", "--ranks-per-point", "2"],
        "--ranks-per-point 2 must be a positive divisor of the number of MPI ranks (1)",
    ),
    (
        ["frobnicate"],
        "argument command: invalid choice: 'frobnicate' (choose from run, config, "
        "check, analyse, table1, phase-diagram, fig3, stability, profile, status, movie, "
        "validate, hessian)",
    ),
    (["table1", "--bogus"], "unrecognized arguments: --bogus"),
    (["table1", "--workers", "0"], "--workers must be >= 1, got 0"),
    (
        ["phase-diagram", "--continue-factor", "0.5"],
        "--continue-factor 0.5 must be >= 1 (1: no continuation)",
    ),
    (
        ["phase-diagram", "--a", "1.1:x"],
        "grid '1.1:x': expected start:stop:step or numbers separated by commas",
    ),
    (["fig3", "--level", "1"], "--level must be >= 2 (stage 1 runs on level - 1), got 1"),
    (
        ["profile", "/nonexistent", "--q", "0.01,nan"],
        "--q '0.01,nan': the values must be finite numbers",
    ),
    (["validate", "frobnicate"], "unknown command 'frobnicate' (choose from report)"),
    (["validate", "report"], "the following arguments are required: --out"),
    (["hessian"], "the following arguments are required: RUN_DIR"),
    (["hessian", "/nonexistent"], "no checkpoint to restart from: /nonexistent"),
    (["hessian", "/nonexistent", "--bogus"], "unrecognized arguments: --bogus"),
]


@pytest.mark.parametrize("args,message", BAD)
def test_bad_input_gives_one_line_and_status_2(args, message, tmp_path):
    code, out, err = cli(*args, "--out", str(tmp_path)) if args[0] == "run" else cli(*args)
    assert code == 2
    assert error_line(err) == f"fenics-membrane: error: {message}"


@pytest.mark.parametrize(
    "name,message",
    [
        ("open.obj", "is not closed (4 boundary edges)"),
        ("torus.obj", "has the wrong topology (Euler characteristic 0, a sphere has 2)"),
        ("garbage.stl", None),
        ("truncated.vtu", None),
        ("flat.obj", None),
    ],
)
def test_bad_mesh_files(bad_meshes, name, message, tmp_path):
    path = str(bad_meshes / name)
    if name == "flat.obj":  # a valid mesh, but not a valid start for a contact run
        code, out, err = cli(
            "run",
            "--mesh",
            path,
            "--contact",
            "--area",
            "1",
            "--volume",
            "0.01",
            "--out",
            str(tmp_path),
        )
        assert code == 2
        assert error_line(err).startswith(
            "fenics-membrane: error: the starting shape intersects itself"
        )
        return
    code, out, err = cli("run", "--mesh", path, "--out", str(tmp_path))
    assert code == 2
    line = error_line(err)
    if message:
        assert line == f"fenics-membrane: error: mesh {path}: {message}"
    else:
        assert line.startswith(f"fenics-membrane: error: cannot read mesh {path}: ")


@pytest.mark.parametrize(
    "v0,face,message",
    [
        (
            "1 0 nan",
            "",
            "1 vertex coordinate(s) are NaN or infinite (first: vertex 0, [1.0, 0.0, nan])",
        ),
        (
            "1 0 inf",
            "",
            "1 vertex coordinate(s) are NaN or infinite (first: vertex 0, [1.0, 0.0, inf])",
        ),
        (
            "1e300 0 0",
            "",
            "1 vertex coordinate(s) beyond ±1e+06 (first: vertex 0, [1e+300, 0.0, 0.0]); "
            "lengths are in container radii",
        ),
        (
            "1 0 0",
            "3 1 2 7\n",
            "1 triangle(s) index vertices that do not exist (first: triangle 4, "
            "[1, 2, 7]; there are 4 vertices)",
        ),
    ],
)
def test_a_corrupt_mesh_is_named_by_check_and_run_alike(tmp_path, capsys, v0, face, message):
    """The finiteness, size and index checks come before the vertex merge, which once cast a
    NaN to an integer: check printed "n_vertices": 1, "valid": true and run blamed "a
    repeated vertex"."""
    text = OFF_TETRA.format(v0=v0)
    if face:
        text = text.replace("4 4 0", "4 5 0") + face
    mesh = tmp_path / "bad.off"
    mesh.write_text(text)
    for args in (["check", str(mesh)], ["run", "--mesh", str(mesh), "--out", str(tmp_path / "r")]):
        code, line = main_error(capsys, *args)
        assert (code, line) == (2, f"fenics-membrane: error: mesh {mesh}: {message}")
    assert not (tmp_path / "r").exists()


def test_bad_output_directories_give_one_line(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    long_name = tmp_path / ("x" * 300)
    for out, message in [
        (afile, f"output directory {afile} is an existing file, not a directory"),
        (afile / "sub", f"output directory {afile / 'sub'} cannot be created: Not a directory"),
        (long_name, f"output directory {long_name} cannot be created: File name too long"),
        ("", "output.out (the output directory) must not be empty"),
        ("  ", "output.out (the output directory) must not be empty"),
    ]:
        assert main_error(capsys, "run", "--level", "1", "--out", str(out)) == (
            2,
            f"fenics-membrane: error: {message}",
        )
    assert afile.read_text() == "x"


def test_bad_config_files_give_one_line(tmp_path, capsys):
    binary = tmp_path / "b.toml"
    binary.write_bytes(bytes(range(256)))
    scalar = tmp_path / "s.toml"
    scalar.write_text("target = 3\n")
    for path, message in [
        (tmp_path, f"config file {tmp_path} is a directory"),
        (binary, f"config file {binary} is not valid TOML: not UTF-8 text"),
        (scalar, "config section [target] must be a table"),
    ]:
        assert main_error(capsys, "run", "--config", str(path)) == (
            2,
            f"fenics-membrane: error: {message}",
        )


@pytest.mark.parametrize(
    "toml,message",
    [
        (
            '[container]\nenabled = "no"\n',
            "container.enabled must be true or false, got 'no' (str)",
        ),
        ("[stepper]\nmax_steps = true\n", "stepper.max_steps must be an integer, got True (bool)"),
        ("[stepper]\nmax_steps = 2.5\n", "stepper.max_steps must be an integer, got 2.5 (float)"),
        ('[target]\na = "1.2"\n', "target.a must be a number, got '1.2' (str)"),
        ("[target]\nv = [0.8]\n", "target.v must be a number (or unset), got [0.8] (list)"),
        ("[output]\npicture = 1\n", "output.picture must be true or false, got 1 (int)"),
        ('[solver]\nmethod = "cg"\n', "solver method must be lu or gmres-block, got 'cg'"),
        ("[stepper]\nfinish = 1\n", "stepper.finish must be a string, got 1 (int)"),
        ('[stepper]\nfinish = "lbfgs"\n', "stepper.finish must be flow or newton, got 'lbfgs'"),
        (
            "[stepper]\nnewton_max_iterations = 0\n",
            "stepper.newton_max_iterations must be an integer >= 1, got 0",
        ),
        (
            "[stepper]\nnewton_from = true\n",
            "stepper.newton_from must be a number, got True (bool)",
        ),
    ],
)
def test_toml_values_of_the_wrong_type_are_refused(tmp_path, capsys, toml, message):
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    assert main_error(capsys, "run", "--config", str(cfg)) == (
        2,
        f"fenics-membrane: error: {message}",
    )


def test_the_python_api_checks_types_as_toml_does():
    from fenics_membrane.errors import InputError
    from fenics_membrane.params import ContainerParams, StepperParams

    with pytest.raises(
        InputError, match=r"^container.enabled must be true or false, got 'no' \(str\)$"
    ):
        ContainerParams(enabled="no")
    with pytest.raises(
        InputError, match=r"^stepper.max_steps must be an integer, got True \(bool\)$"
    ):
        StepperParams(max_steps=True)
    assert StepperParams(tol=np.float64(1e-5)).tol == 1e-5  # numpy's float64 is a float
    assert RunParams.from_dict({"target": {"a": 2, "v": 1}}).target.a == 2  # an integer is a number


@pytest.mark.parametrize(
    "field,value",
    [("ksp_type", "frobnicate"), ("pc_type", "frobnicate"), ("factor_solver", "frobnicate")],
)
def test_an_unknown_petsc_solver_name_is_an_input_error(tmp_path, field, value):
    """Not a divergence ("step size collapsed … non-finite positions"): refused before the first
    step, naming the settings."""
    from fenics_membrane import simulation
    from fenics_membrane.errors import InputError

    p = RunParams.from_dict(
        {
            "initial": {"level": 1},
            "solver": {field: value},
            "output": {"out": str(tmp_path), "picture": False},
        }
    )
    with pytest.raises(InputError, match=rf"^solver settings PETSc cannot use \(.*{field} {value}"):
        simulation.run(p, progress=False)
    assert not (tmp_path / "summary.json").exists()


def test_cli_numbers_integers_and_free(capsys):
    from fenics_membrane.cli import params_from_args, parse_args

    assert main_error(capsys, "run", "--level", "2.5") == (
        2,
        "fenics-membrane: error: argument --level: not an integer: '2.5'",
    )
    p = params_from_args(parse_args(["run", "--tol", "-1e-6"])) if False else None  # noqa: F841
    assert main_error(capsys, "run", "--tol", "-1e-6") == (
        2,
        "fenics-membrane: error: tol (stationarity tolerance) must be a positive number, got "
        "-1e-06",
    )
    assert params_from_args(parse_args(["run", "--volume", " FREE "])).target.v is None
    assert main_error(capsys, "run", "--aspect", "1.5") == (
        2,
        "fenics-membrane: error: aspect (spheroid axis ratio c/a) applies to a prolate or oblate "
        "start only (give --initial prolate or oblate)",
    )


def test_a_confined_volume_beyond_the_containers_is_refused(capsys):
    """v ≤ a^{3/2} holds for a = 4, v = 3, but V = 3·(4π/3) does not fit in the unit ball."""
    from fenics_membrane.cli import params_from_args, parse_args

    assert main_error(capsys, "run", "--area", "4", "--volume", "3") == (
        2,
        "fenics-membrane: error: v = 3: a confined volume V = v·4π/3 must fit in the container "
        "(v ≤ R³ = 1); lower v, or free the membrane (--no-container)",
    )
    assert (
        params_from_args(
            parse_args(["run", "--area", "4", "--volume", "3", "--no-container"])
        ).target.v
        == 3
    )


@pytest.mark.parametrize(
    "args,message",
    [
        (
            ["--mesh", "m.obj", "--level", "3"],
            "--mesh gives the start, --level an icosphere start: give one of them",
        ),
        (
            ["--restart", "D", "--level", "3"],
            "--restart continues the saved state; --level would not change it "
            "(a new start or target needs a new run, e.g. --mesh DIR/shape.vtu --keep-size)",
        ),
        (
            ["--restart", "D", "--area", "1.3", "--volume", "0.7"],
            "--restart continues the saved state; --area, "
            "--volume would not change it (a new start or target needs a new run, e.g. --mesh "
            "DIR/shape.vtu "
            "--keep-size)",
        ),
        (
            ["--restart", "D", "--initial", "oblate"],
            "--restart continues the saved state; --initial would not "
            "change it (a new start or target needs a new run, e.g. --mesh DIR/shape.vtu "
            "--keep-size)",
        ),
        (
            ["--restart", "D", "--config", "c.toml"],
            "--restart continues with the parameters of its checkpoint, "
            "not of --config: change them with options (e.g. --max-steps)",
        ),
    ],
)
def test_conflicting_options_are_refused_with_the_reason(capsys, args, message):
    assert main_error(capsys, "run", *args) == (2, f"fenics-membrane: error: {message}")


def test_a_level_beside_a_configured_mesh_is_refused(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[initial]\nmesh = "m.obj"\n')
    assert main_error(capsys, "run", "--config", str(cfg), "--level", "3") == (
        2,
        "fenics-membrane: error: --level sets an icosphere start, but the configuration starts "
        "from the mesh m.obj: give one of them",
    )


def test_suspect_mesh_starts_are_refused_with_the_counts(bad_meshes, tmp_path, capsys):
    """A start that already crosses itself (counted as ``check`` counts) or lies far outside
    the container needs --allow-bad-start."""
    from fenics_membrane.cli import params_from_args, parse_args
    from fenics_membrane.geometry.intersection import count_self_intersections
    from fenics_membrane.simulation import initial_surface

    flat = str(bad_meshes / "flat.obj")
    n = count_self_intersections(
        *initial_surface(params_from_args(parse_args(["run", "--mesh", flat])))
    )
    assert n > 0 and count_self_intersections(*read_surface(flat)) > 0  # the file's own, too
    code, line = main_error(capsys, "run", "--mesh", flat, "--out", str(tmp_path / "a"))
    assert (code, line) == (
        2,
        f"fenics-membrane: error: the starting shape intersects itself ({n} crossing "
        f"triangle pairs); repair or move the mesh {flat}, or give --allow-bad-start "
        "to run it anyway",
    )
    x, c = surface.icosphere(1)
    big = str(tmp_path / "big.obj")
    meshio.write_points_cells(big, 10 * x, [("triangle", c)])
    code, line = main_error(
        capsys, "run", "--mesh", big, "--keep-size", "--out", str(tmp_path / "b")
    )
    assert (code, line) == (
        2,
        "fenics-membrane: error: the starting shape lies far outside the container: "
        "max radius 10 (container radius 1), 42 of 42 vertices outside; repair or "
        f"move the mesh {big}, or give --allow-bad-start to run it anyway",
    )
    from fenics_membrane import cli as cli_module

    assert (
        cli_module.main(
            [
                "run",
                "--mesh",
                big,
                "--keep-size",
                "--allow-bad-start",
                "--max-steps",
                "1",
                "--no-picture",
                "--quiet",
                "--out",
                str(tmp_path / "c"),
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["n_steps"] == 1


def _saved_case(out, p):
    """A run directory holding the checkpoint of the parameters p (as a run leaves it)."""
    from fenics_membrane.io import write_checkpoint

    os.makedirs(out, exist_ok=True)
    x, c = surface.icosphere(1)
    write_checkpoint(os.path.join(out, "checkpoint.npz"), x, c, {}, p.to_dict())
    (out / "summary.json").write_text("{}")


def test_another_cases_run_directory_needs_overwrite(tmp_path, capsys, caplog):
    from fenics_membrane import cli as cli_module

    out = tmp_path / "run"
    _saved_case(out, RunParams().replace("target", a=1.2, v=0.8))
    assert main_error(capsys, "run", "--area", "1.3", "--volume", "0.8", "--out", str(out)) == (
        2,
        f"fenics-membrane: error: output directory {out} holds a run of another case (target.a 1.2 "
        "there, 1.3 here); give --overwrite to replace it, --restart to continue it, or "
        "another --out",
    )
    (out / "notes.txt").write_text("mine")
    args = FREE_RUN + ["--max-steps", "2", "--out", str(out)]
    assert cli_module.main([*args, "--overwrite"]) == 0
    assert (out / "notes.txt").read_text() == "mine"  # only a run's files go
    assert json.loads((out / "summary.json").read_text())["a_target"] == 1.0
    caplog.clear()
    assert cli_module.main(args) == 0  # the same case: replaced,
    assert "holds a run of the same case" in caplog.text  # with a word


def test_results_without_a_checkpoint_need_overwrite(tmp_path, capsys):
    (tmp_path / "summary.json").write_text("{}")
    assert main_error(capsys, "run", "--out", str(tmp_path)) == (
        2,
        f"fenics-membrane: error: output directory {tmp_path} holds the results of another run (no "
        "checkpoint to tell which case); give --overwrite to replace them, or another --out",
    )


def test_an_error_quoting_a_newline_stays_one_line(capsys):
    """Found by the fuzz test: 'unrecognized arguments: \\n' printed two lines."""
    assert main_error(capsys, "run", "--mesh", "a\nb") == (
        2,
        "fenics-membrane: error: mesh file not found: a\\nb",
    )
    assert main_error(capsys, "run", "\n") == (
        2,
        "fenics-membrane: error: unrecognized arguments: '\\n'",
    )
