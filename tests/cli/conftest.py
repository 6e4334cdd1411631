"""Set-up shared by the command-line tests: the command as a subprocess and in this process,
its one error line, a small free run's arguments, and bad mesh files.

The helpers are plain functions (``from tests.cli.conftest import cli, error_line``); the mesh
files are the module-scoped fixture ``bad_meshes``.
"""

import subprocess
import sys

import meshio
import numpy as np
import pytest

from fenics_membrane.geometry import surface

EXE = [sys.executable, "-m", "fenics_membrane.cli"]


def cli(*args, cwd=None):
    r = subprocess.run(EXE + list(args), capture_output=True, text=True, cwd=cwd)
    return r.returncode, r.stdout, r.stderr


def error_line(stderr):
    lines = [l for l in stderr.splitlines() if l.startswith("fenics-membrane: error:")]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


def main_error(capsys, *args):
    """(exit status, the one error line) of ``fenics-membrane ARGS`` run in this process."""
    from fenics_membrane import cli as cli_module

    code = cli_module.main(list(args))
    return code, error_line(capsys.readouterr().err)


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


OFF_TETRA = "OFF\n4 4 0\n{v0}\n0 1 0\n0 0 1\n1 1 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"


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
