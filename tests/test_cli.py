"""The command line as a user runs it (subprocesses): messages word for word, exit codes,
outputs, restart after interruption."""

import json
import os
import signal
import subprocess
import sys
import time

import meshio
import numpy as np
import pytest

from fenics_membrane.cli import SIGTERM_MESSAGE
from fenics_membrane.geometry import surface
from fenics_membrane.io import read_surface
from fenics_membrane.params import RunParams

EXE = [sys.executable, "-m", "fenics_membrane.cli"]


def cli(*args, cwd=None):
    r = subprocess.run(EXE + list(args), capture_output=True, text=True, cwd=cwd)
    return r.returncode, r.stdout, r.stderr


def error_line(stderr):
    lines = [l for l in stderr.splitlines() if l.startswith("fenics-membrane: error:")]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


@pytest.fixture(scope="module")
def bad_meshes(tmp_path_factory):
    d = tmp_path_factory.mktemp("meshes")
    x, c = surface.icosphere(1)
    meshio.write_points_cells(str(d / "open.obj"), x, [("triangle", c[2:])])
    from tests.geometry.test_surface import _torus

    xt, ct = _torus()
    meshio.write_points_cells(str(d / "torus.obj"), xt, [("triangle", ct)])
    (d / "garbage.stl").write_text("garbage\n")
    (d / "truncated.vtu").write_text(
        "<VTKFile truncated"
    )  # meshio prints and calls sys.exit for this one
    xf, cf = surface.ellipsoid(3, (1.0, 1.0, 0.05))  # a lens whose middle is pushed through:
    xf[np.hypot(xf[:, 0], xf[:, 1]) < 0.5, 2] *= -1  # its two faces cross
    meshio.write_points_cells(str(d / "flat.obj"), xf, [("triangle", cf)])
    return d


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


def test_config_prints_valid_commented_defaults(tmp_path):
    code, out, err = cli("config")
    assert code == 0 and out.startswith("#")
    cfg = tmp_path / "c.toml"
    cfg.write_text(out)
    assert RunParams.from_toml(str(cfg)) == RunParams()
    cfg.write_text("[stepper]\nmax_stepz = 3\n")
    code, _, err = cli("run", "--config", str(cfg))
    assert (
        code == 2
        and error_line(err) == "fenics-membrane: error: unknown option(s) in [stepper]: 'max_stepz'"
    )


FREE_RUN = [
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
    "--no-picture",
    "--quiet",
]


def test_run_writes_summary_shape_trajectory_checkpoint(tmp_path):
    code, out, err = cli(*FREE_RUN, "--out", str(tmp_path))
    assert code == 0, err
    s = json.loads((tmp_path / "summary.json").read_text())
    for key in [
        "a",
        "v",
        "a_target",
        "v_target",
        "reduced_volume",
        "e_b",
        "n_vertices",
        "n_steps",
        "wall_s",
        "converged",
        "stationarity",
        "tension",
        "pressure",
        "min_angle_deg",
        "max_radius",
        "self_intersections",
    ]:
        assert key in s
    assert s["converged"] and s["stationarity"] < 1e-6 and s["n_vertices"] == 162
    assert s["step_stationarity"] < s["tol"] == 1e-6  # what `converged` was judged on
    assert abs(s["a"] - 1) < 1e-10 and abs(s["v"] - 0.9) < 1e-10
    for f in ["shape.vtu", "checkpoint.npz", "trajectory.pvd"]:
        assert (tmp_path / f).exists()
    assert len(meshio.read(str(tmp_path / "shape.vtu")).points) == 162


def test_the_newton_finish_by_option_and_by_config_file(tmp_path):
    """``--finish newton`` and ``[stepper] finish = "newton"`` give the same Newton-finished
    run, and the closing line counts Newton's iterations."""
    code, out, err = cli(*FREE_RUN, "--finish", "newton", "--out", str(tmp_path / "opt"))
    assert code == 0, err
    by_option = json.loads((tmp_path / "opt" / "summary.json").read_text())
    k = by_option["newton_iterations"]
    assert by_option["finish"] == "newton" and by_option["newton_converged"] and k >= 1
    assert f"steps + {k} Newton iterations, " in out
    cfg = tmp_path / "c.toml"
    cfg.write_text('[stepper]\nfinish = "newton"\n')
    code, out, err = cli(*FREE_RUN, "--config", str(cfg), "--out", str(tmp_path / "cfg"))
    assert code == 0, err
    by_config = json.loads((tmp_path / "cfg" / "summary.json").read_text())
    same = ("e_total", "n_steps", "newton_history", "finish")
    assert {f: by_config[f] for f in same} == {f: by_option[f] for f in same}


def test_interrupted_run_resumes_to_the_same_result(tmp_path):
    """Ctrl-C during the steps, then --restart, ends where the uninterrupted run ends. The run
    checkpoints every 2 steps, so the interrupt lands well before its 28th and last step."""
    ref, part = tmp_path / "ref", tmp_path / "part"
    cfg = tmp_path / "often.toml"
    cfg.write_text("[output]\ncheckpoint_every = 2\n")
    assert cli(*FREE_RUN, "--config", str(cfg), "--out", str(ref))[0] == 0
    p = subprocess.Popen(
        EXE + FREE_RUN + ["--config", str(cfg), "--out", str(part)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t0 = time.time()
    while not (part / "checkpoint.npz").exists() and time.time() - t0 < 60:
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    if p.returncode == 0:
        pytest.skip("the run finished before the interrupt arrived")
    assert p.returncode == 130 and "resume with" in out, (p.returncode, out, err[-3000:])
    code, out, err = cli("run", "--restart", str(part), "--quiet", "--no-picture")
    assert code == 0, err
    a = json.loads((ref / "summary.json").read_text())
    b = json.loads((part / "summary.json").read_text())
    assert b["converged"] and abs(a["e_b"] - b["e_b"]) < 1e-7


def test_sigterm_stops_a_background_run_like_ctrl_c(tmp_path):
    """``kill`` (SIGTERM, also what a batch scheduler sends at its time limit) reaches a run
    started in the background, which ignores SIGINT: the run stops with its checkpoint and an
    'interrupted' summary, exit 130, and ``--restart`` goes on from the checkpoint's step. The
    run's tolerance is out of reach, so it is still stepping when the signal comes."""
    out = tmp_path / "bg"
    p = subprocess.Popen(
        EXE + FREE_RUN + ["--tol", "1e-30", "--max-steps", "1000000", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    t0 = time.time()
    while not (out / "checkpoint.npz").exists() and time.time() - t0 < 120:
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)  # ignored, as in a background job
    time.sleep(0.5)
    assert p.poll() is None
    p.send_signal(signal.SIGTERM)
    stdout, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "resume with" in stdout, (p.returncode, stdout, err[-3000:])
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["n_steps"] >= 20
    code, _, err = cli(
        "run",
        "--restart",
        str(out),
        "--max-steps",
        str(s["n_steps"] + 5),
        "--quiet",
        "--no-picture",
    )
    r = json.loads((out / "summary.json").read_text())
    assert code == 0 and (r["status"], r["converged"], r["n_steps"]) == (
        "finished",
        False,
        s["n_steps"] + 5,
    ), err


def test_a_run_interrupted_after_a_checkpoint_resumes_to_the_same_run(tmp_path, monkeypatch):
    """Ctrl-C right after the first checkpoint (raised from the checkpoint writer, so it does
    not depend on timing as the CLI test above does): the interrupted run keeps step 10, and
    the restart goes on to the uninterrupted run's steps and e_b (to round-off)."""
    from fenics_membrane import simulation
    from fenics_membrane.io import read_checkpoint

    def params(out):
        return RunParams.from_dict(
            {
                "target": {"a": 1.0, "v": 0.9},
                "initial": {"shape": "prolate", "level": 2},
                "container": {"enabled": False},
                "output": {"out": str(out), "picture": False, "checkpoint_every": 10},
            }
        )

    ref = simulation.run(params(tmp_path / "ref"), progress=False)
    real, written = simulation.write_checkpoint, []

    def interrupted_after_first(*args, **kwargs):
        real(*args, **kwargs)
        written.append(args[0])
        if len(written) == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(simulation, "write_checkpoint", interrupted_after_first)
    part = simulation.run(params(tmp_path / "part"), progress=False)
    monkeypatch.setattr(simulation, "write_checkpoint", real)
    assert (
        not part["converged"]
        and part["n_steps"] == 10 == read_checkpoint(str(tmp_path / "part"))[2]["step"]
    )
    assert ref["converged"] and ref["n_steps"] > 10
    res = simulation.run(params(tmp_path / "part"), restart=str(tmp_path / "part"), progress=False)
    assert res["converged"] and res["n_steps"] == ref["n_steps"]
    assert res["e_b"] == pytest.approx(ref["e_b"], abs=1e-12)


def test_restarted_contact_run_keeps_its_barrier_range(tmp_path):
    """d̂ = distance·h with h the mean edge of the *starting* mesh, saved in the checkpoint: a
    restart (whose mesh has grown) must not re-derive it from the restart mesh. The fold
    barriers' counts go on from the checkpoint's (a continued run reports the whole run's)."""
    from fenics_membrane import simulation
    from fenics_membrane.io import read_checkpoint, write_checkpoint

    p = RunParams.from_dict(
        {
            "target": {"a": 1.2, "v": 0.8},
            "initial": {"level": 2, "seed_depth": 0.2},
            "contact": {"enabled": True},
            "stepper": {"max_steps": 30, "ramp_steps": 20},
            "output": {"out": str(tmp_path), "picture": False},
        }
    )
    simulation.run(p, progress=False)
    h0 = surface.edge_lengths(*simulation.initial_surface(p)).mean()
    x, c, st, _ = read_checkpoint(str(tmp_path))
    assert st["contact_h"] == pytest.approx(h0, rel=1e-12)
    assert surface.edge_lengths(x, c).mean() > 1.05 * h0  # the restart mesh has grown
    counts = {"fold_pair_evaluations": 3, "hinge_active_evaluations": 5, "hinge_refused_steps": 2}
    assert set(st["barrier_counts"]) == set(counts)
    write_checkpoint(
        str(tmp_path / "checkpoint.npz"), x, c, {**st, "barrier_counts": counts}, p.to_dict()
    )
    s = simulation.run(p.replace("stepper", max_steps=35), restart=str(tmp_path), progress=False)
    assert read_checkpoint(str(tmp_path))[2]["contact_h"] == pytest.approx(h0, rel=1e-12)
    assert s["n_steps"] > 30  # it went on from step 30
    assert all(s[k] >= n for k, n in counts.items())


def test_keep_size_continues_from_the_mesh_area_and_volume(tmp_path):
    """--keep-size: the mesh is not rescaled to the target area and gets no seed, so the ramp
    starts at the mesh's own (A, V) and carries them to the targets (continuation in a, v)."""
    from fenics_membrane import simulation
    from fenics_membrane.io import read_checkpoint

    x, c = surface.icosphere(2)
    x = 0.9 * x
    mesh = str(tmp_path / "start.vtu")
    meshio.write(mesh, meshio.Mesh(x, [("triangle", c)]))
    a0, v0 = (
        surface.surface_area(x, c) / (4 * np.pi),
        surface.enclosed_volume(x, c) / (4 * np.pi / 3),
    )
    args = [
        "run",
        "--mesh",
        mesh,
        "--area",
        f"{a0 * 1.03:.6f}",
        "--volume",
        f"{v0:.6f}",
        "--keep-size",
        "--ramp-steps",
        "10",
        "--max-steps",
        "40",
        "--no-picture",
        "--quiet",
    ]
    from fenics_membrane.cli import build_parser, params_from_args

    p = params_from_args(build_parser().parse_args(args + ["--out", str(tmp_path / "run")]))
    xs, cs = simulation.initial_surface(p)
    np.testing.assert_allclose(np.linalg.norm(xs, axis=1), 0.9)  # as it is: no rescale, no seed
    s = simulation.run(p, progress=False)
    st = read_checkpoint(str(tmp_path / "run"))[2]
    assert st["area0"] == pytest.approx(a0 * 4 * np.pi, rel=1e-12)  # the ramp's start
    assert s["a"] == pytest.approx(a0 * 1.03, rel=1e-3) and s["v"] == pytest.approx(v0, rel=1e-3)
    rc, _, err = cli("run", "--keep-size", "--no-picture")
    assert rc == 2 and "--mesh" in error_line(err)


def test_perturb_kicks_the_start_by_a_smooth_normal_field_of_the_given_size(tmp_path):
    """--perturb AMP (a stability test): the start moves along its vertex normals, by a field in
    the span of the eight low-order modes (smooth), whose largest value is AMP; the seed picks
    the modes' weights. A kick that makes the surface cross itself is refused with a clear error."""
    from fenics_membrane import simulation
    from fenics_membrane.cli import build_parser, params_from_args

    x, c = surface.icosphere(3)
    x = 0.9 * x * np.array([1.0, 1.0, 0.8])
    mesh = str(tmp_path / "start.vtu")
    meshio.write(mesh, meshio.Mesh(x, [("triangle", c)]))
    base = [
        "run",
        "--mesh",
        mesh,
        "--area",
        "1.1",
        "--volume",
        "0.7",
        "--keep-size",
        "--out",
        str(tmp_path),
    ]

    def start(*extra):
        p = params_from_args(build_parser().parse_args(base + list(extra)))
        x, c = simulation.initial_surface(p)
        return simulation.perturbed_start(p, x, c), c

    x, cr = start()  # as read (orientation, order)
    start_x = lambda *extra: start(*extra)[0]
    n = surface.vertex_normals(x, cr)
    kicks = {}
    for seed in ("1", "2"):
        d = start_x("--perturb", "0.004", "--perturb-seed", seed) - x
        s = np.einsum("ij,ij->i", d, n)
        np.testing.assert_allclose(d, s[:, None] * n, atol=1e-15)  # normal only
        assert np.abs(s).max() == pytest.approx(0.004, rel=1e-12)
        X, Y, Z = x.T
        modes = np.stack([X, Y, Z, X * Y, X * Z, Y * Z, X**2 - Y**2, 3 * Z**2 - 1], 1)
        fit = np.linalg.lstsq(modes, s, rcond=None)[0]
        np.testing.assert_allclose(modes @ fit, s, atol=1e-14)  # smooth: in the modes' span
        kicks[seed] = s
    assert np.abs(kicks["1"] - kicks["2"]).max() > 1e-3  # the seed matters
    np.testing.assert_allclose(
        start_x("--perturb", "0.004") - x, kicks["1"][:, None] * n, atol=1e-16
    )  # default seed 1
    flat = str(tmp_path / "flat.vtu")
    meshio.write(flat, meshio.Mesh(x * np.array([1.0, 1.0, 0.25]), [("triangle", cr)]))
    rc, _, err = cli(
        "run",
        "--mesh",
        flat,
        "--area",
        "1.1",
        "--keep-size",
        "--perturb",
        "0.1",
        "--no-picture",
        "--out",
        str(tmp_path / "r"),
    )
    assert rc == 2 and "intersect itself" in error_line(err) and "--perturb" in error_line(err)
    rc, _, err = cli("run", "--perturb", "-1", "--no-picture", "--out", str(tmp_path / "r"))
    assert rc == 2 and "perturb" in error_line(err)


def test_a_continuation_from_a_runs_shape_keeps_its_contact_length(tmp_path):
    """The barrier range d̂ = distance·h is part of the model: a --mesh start written by a run
    takes that run's h (scaled by the start's mean edge over the file's: ½ for one --refine),
    --contact-h sets it, and any other mesh gets its mean edge; the summary reports it."""
    from fenics_membrane import simulation
    from fenics_membrane.cli import build_parser, params_from_args
    from fenics_membrane.io import read_checkpoint

    src = str(tmp_path / "src")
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
        "--max-steps",
        "6",
        "--no-picture",
        "--quiet",
        "--out",
        src,
    )
    assert rc == 0, err
    h_src = read_checkpoint(src)[2]["contact_h"]
    with open(os.path.join(src, "summary.json")) as f:
        assert json.load(f)["contact_h"] == h_src
    shape = os.path.join(src, "shape.vtu")
    x_file, c_file = surface.icosphere(2)
    mean = lambda x, c: surface.edge_lengths(x, c).mean()
    assert mean(*read_surface(shape)) > 1.01 * h_src  # the grown mesh's edges are longer than h

    def h_of(*extra):
        p = params_from_args(
            build_parser().parse_args(
                [
                    "run",
                    "--area",
                    "1.1",
                    "--volume",
                    "0.9",
                    "--contact",
                    "--out",
                    str(tmp_path / "r"),
                    *extra,
                ]
            )
        )
        x, c = simulation.initial_surface(p)
        return simulation.contact_length(p, x, c), mean(x, c)

    assert h_of("--mesh", shape, "--keep-size")[0] == h_src
    h_ref, e_ref = h_of("--mesh", shape, "--keep-size", "--refine", "1")
    assert h_ref == pytest.approx(h_src * e_ref / mean(*read_surface(shape)), rel=1e-12)
    assert 0.45 * h_src < h_ref < 0.55 * h_src
    kicked = str(tmp_path / "kicked")  # a stability test: the kick changes the shape, not h
    rc, _, err = cli(
        "run",
        "--mesh",
        shape,
        "--keep-size",
        "--perturb",
        "0.01",
        "--area",
        "1.1",
        "--volume",
        "0.9",
        "--contact",
        "--max-steps",
        "1",
        "--no-picture",
        "--quiet",
        "--out",
        kicked,
    )
    assert rc == 0, err
    with open(os.path.join(kicked, "summary.json")) as f:
        assert json.load(f)["contact_h"] == h_src
    assert h_of("--mesh", shape, "--keep-size", "--contact-h", "0.2")[0] == 0.2
    other = str(tmp_path / "other.vtu")
    meshio.write(other, meshio.Mesh(1.05 * x_file, [("triangle", c_file)]))
    h, e = h_of("--mesh", other, "--keep-size")
    assert h == e
    rc, _, err = cli("run", "--contact-h", "-1", "--no-picture", "--out", str(tmp_path / "r"))
    assert rc == 2 and "contact.length" in error_line(err)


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


STUDIES = [
    (["table1"], "Table1Options", {}),
    (["phase-diagram"], "PhaseDiagramOptions", {}),
    (["fig3"], "Fig3Options", {}),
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


def _run_parser():
    import argparse

    from fenics_membrane.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["run"]


def test_every_run_option_names_a_field_of_the_run_parameters():
    import dataclasses

    p = RunParams()
    dests = [a.dest for a in _run_parser()._actions if "." in a.dest]
    assert len(dests) == 35  # + --error-bar, --accuracy, --adapt(-vertices), --from, --growth, …
    for dest in dests:
        section, name = dest.split(".")
        assert name in {f.name for f in dataclasses.fields(getattr(p, section))}, dest


def test_run_options_set_their_fields_and_only_those(tmp_path):
    from fenics_membrane.cli import build_parser, params_from_args

    def parse(*a):
        return params_from_args(build_parser().parse_args(["run", *a]))

    assert parse() == RunParams()
    given = parse(
        "--area",
        "1.3",
        "--volume",
        "0.7",
        "--level",
        "3",
        "--initial",
        "oblate",
        "--aspect",
        "0.5",
        "--seed-depth",
        "0.1",
        "--seed-aspect",
        "2",
        "--refine",
        "1",
        "--perturb",
        "0.01",
        "--perturb-seed",
        "3",
        "--no-container",
        "--stiffness",
        "2e3",
        "--contact",
        "--contact-h",
        "0.1",
        "--quadrupole",
        "0.02",
        "--scheme",
        "dziuk",
        "--solver",
        "gmres-block",
        "--max-steps",
        "7",
        "--tol",
        "1e-5",
        "--ramp-steps",
        "9",
        "--remesh",
        "11",
        "--out",
        "o",
        "--no-picture",
    )
    expected = (
        RunParams()
        .replace("target", a=1.3, v=0.7)
        .replace(
            "initial",
            level=3,
            shape="oblate",
            aspect=0.5,
            seed_depth=0.1,
            seed_aspect=2.0,
            refine=1,
            perturb=0.01,
            perturb_seed=3,
        )
        .replace("container", enabled=False, stiffness=2e3)
        .replace("contact", enabled=True, length=0.1)
        .replace("quadrupole", target=0.02)
        .replace(
            "stepper",
            scheme="dziuk",
            max_steps=7,
            tol=1e-5,
            ramp_steps=9,
            remesh_min_angle_deg=11.0,
            remesh_auto=False,  # an explicit --remesh wins over the automatic switch
        )
        .replace("solver", method="gmres-block")
        .replace("output", out="o", picture=False)
    )
    assert given == expected
    assert parse("--volume", "free").target.v is None
    assert parse("--no-contact") == RunParams().replace("contact", enabled=False, auto=False)
    newton = RunParams().replace("stepper", finish="newton", newton_from=1e-3)
    assert parse("--finish", "newton", "--newton-from", "1e-3") == newton
    cfg = tmp_path / "c.toml"
    cfg.write_text("[stepper]\nmax_steps = 12\n[target]\na = 1.2\n")
    from_file = RunParams().replace("target", a=1.1).replace("stepper", max_steps=12)
    assert parse("--config", str(cfg), "--area", "1.1") == from_file


# ---------------------------------------------------------------- nothing silently wrong
# Each test below pins one defect of bad input that once passed as valid or ended in a
# traceback: the exact one line, exit status 2, nothing written where it should not be.


def main_error(capsys, *args):
    """(exit status, the one error line) of ``fenics-membrane ARGS`` run in this process."""
    from fenics_membrane import cli as cli_module

    code = cli_module.main(list(args))
    return code, error_line(capsys.readouterr().err)


OFF_TETRA = "OFF\n4 4 0\n{v0}\n0 1 0\n0 0 1\n1 1 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"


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


def test_check_of_a_good_mesh_still_counts(tmp_path, capsys):
    from fenics_membrane import cli as cli_module

    mesh = tmp_path / "good.off"
    mesh.write_text(OFF_TETRA.format(v0="1 0 0"))
    assert cli_module.main(["check", str(mesh)]) == 0
    assert json.loads(capsys.readouterr().out) == {
        "mesh": str(mesh),
        "n_vertices": 4,
        "n_triangles": 4,
        "self_intersections": 0,
        "valid": True,
    }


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


def test_analyse_of_a_truncated_summary_gives_one_line(tmp_path, capsys):
    x, c = surface.icosphere(1)
    meshio.write(str(tmp_path / "shape.vtu"), meshio.Mesh(x, [("triangle", c)]))
    (tmp_path / "summary.json").write_text('{"e_b": 1.0, "a"')
    code, line = main_error(capsys, "analyse", str(tmp_path))
    assert code == 2 and line.startswith(
        f"fenics-membrane: error: {tmp_path / 'summary.json'} is unreadable (truncated?): "
    )


def test_config_into_a_closed_pipe_exits_quietly():
    """``fenics-membrane config | head -1``: the reader has gone before the text is written
    (here: the pipe's read end is closed first, so the write fails every time)."""
    r, w = os.pipe()
    os.close(r)
    p = subprocess.run(EXE + ["config"], stdout=w, stderr=subprocess.PIPE, text=True)
    os.close(w)
    assert (p.returncode, p.stderr) == (141, "")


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


def test_no_picture_path_is_printed_unless_the_picture_was_written(tmp_path, capsys, monkeypatch):
    from fenics_membrane import cli as cli_module
    from fenics_membrane.plotting import render

    assert cli_module.main(FREE_RUN + ["--max-steps", "2", "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert f"summary: {tmp_path / 'a' / 'summary.json'}\n" in out and "picture:" not in out
    monkeypatch.setattr(render, "render_shape", lambda *a, **k: False)  # e.g. no OpenGL
    args = [a for a in FREE_RUN if a != "--no-picture"] + [
        "--max-steps",
        "2",
        "--out",
        str(tmp_path / "b"),
    ]
    assert cli_module.main(args) == 0
    assert "picture:" not in capsys.readouterr().out and not (tmp_path / "b" / "shape.png").exists()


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


def test_a_restart_from_a_checkpoint_file_in_the_current_directory(tmp_path, monkeypatch, capsys):
    """Its directory is '' (os.path.dirname): the output goes to '.', not to an empty name."""
    from fenics_membrane import cli as cli_module

    assert cli_module.main(FREE_RUN + ["--max-steps", "2", "--out", str(tmp_path)]) == 0
    monkeypatch.chdir(tmp_path)
    assert (
        cli_module.main(["run", "--restart", "checkpoint.npz", "--max-steps", "4", "--quiet"]) == 0
    )
    assert "summary: ./summary.json" in capsys.readouterr().out
    assert json.loads((tmp_path / "summary.json").read_text())["n_steps"] == 4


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
