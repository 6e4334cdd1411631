"""The Surface Evolver datafile writer of benchmarks/bench_evolver.py.

Without Evolver: the datafile's topology (every edge once, every face a closed loop of its
edges, Euler characteristic 2). With Evolver installed (``apt-get install evolver-nox``): on
icospheres of radius 1.05, Evolver's body volume and area equal fenics_membrane's, and twice its
wall energy converges to the continuum (μ_c/2)(R − 1)²·4πR² at second order, as does
fenics_membrane's lumped container energy (analytic reference).
"""

import math
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "benchmarks"))

import evolver_files as ef  # noqa: E402

from fenics_membrane.geometry import surface  # noqa: E402
from fenics_membrane.model.container import Container  # noqa: E402
from fenics_membrane.params import ContainerParams  # noqa: E402

EVOLVER = shutil.which("evolver-nox-d")
R = 1.05
MU = 1e3


def sphere(level):
    """Icosphere of level ``level`` with its vertices on the sphere of radius R."""
    x, cells = surface.icosphere(level)
    return R * x / np.linalg.norm(x, axis=1)[:, None], cells


def edge_head(edges, e):
    """Head vertex of a signed 1-based edge id."""
    a, b = edges[abs(e) - 1]
    return b if e > 0 else a


def edge_tail(edges, e):
    """Tail vertex of a signed 1-based edge id."""
    a, b = edges[abs(e) - 1]
    return a if e > 0 else b


@pytest.mark.parametrize("level", [1, 3])
def test_every_face_is_a_closed_loop_of_its_triangle_s_edges(level):
    x, cells = sphere(level)
    edges, faces = ef.signed_edges(cells)
    assert len({frozenset(e) for e in edges}) == len(edges)
    assert len(x) - len(edges) + len(faces) == 2
    for t, f in zip(cells, faces, strict=True):
        assert [edge_tail(edges, e) for e in f] == list(t)
        assert [edge_head(edges, f[i]) for i in range(3)] == [
            edge_tail(edges, f[(i + 1) % 3]) for i in range(3)
        ]


def test_the_wall_appears_only_with_a_stiffness_and_with_modulus_mu_over_4():
    x, cells = sphere(1)
    free = ef.datafile_text(x, cells, 1.0, 0.8)
    walled = ef.datafile_text(x, cells, 1.2, 0.8, wall_stiffness=MU)
    assert "wall" not in free
    assert f"parameter mu_wall = {MU / 4:.17g}" in walled
    assert "facet_scalar_integral" in walled


def evolver_energies(tmp_path, level):
    """Evolver's (2·wall, area, volume) of the level-``level`` sphere's datafile."""
    x, cells = sphere(level)
    fe, cmd = tmp_path / f"s{level}.fe", tmp_path / "e.cmd"
    fe.write_text(ef.datafile_text(x, cells, 1.0, 1.0, wall_stiffness=MU))
    cmd.write_text(ef.energy_script_text(wall=True))
    out = subprocess.run(
        [EVOLVER, "-x", "-f", str(cmd), str(fe)],
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
    ).stdout
    stage = ef.parse_stages(out)[-1]
    return 2 * float(ef.WALL_RE.findall(out)[-1]), stage["area"], stage["vol"], x, cells


@pytest.mark.skipif(EVOLVER is None, reason="Surface Evolver (evolver-nox) not installed")
def test_evolver_reads_the_surface_and_both_walls_converge_to_the_continuum(tmp_path):
    exact = 0.5 * MU * (R - 1) ** 2 * 4 * math.pi * R**2
    err_evolver, err_fenics = [], []
    for level in (3, 4, 5):
        wall, area, vol, x, cells = evolver_energies(tmp_path, level)
        assert area == pytest.approx(surface.surface_area(x, cells), rel=1e-9)
        assert vol == pytest.approx(surface.enclosed_volume(x, cells), rel=1e-9)
        err_evolver.append(wall - exact)
        err_fenics.append(Container(ContainerParams(stiffness=MU)).energy(x, cells) - exact)
    for err in (err_evolver, err_fenics):
        rates = np.log2(np.abs(np.array(err[:-1]) / np.array(err[1:])))
        assert np.all(rates > 1.9), (err, rates)
        assert abs(err[-1]) < 0.02 * exact
