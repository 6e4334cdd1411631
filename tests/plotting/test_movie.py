"""Growth movies (``plotting.movie``) and the camera's axis (``plotting.render.view_frame``).

* A movie of a short level-2 run has one frame per trajectory frame (every K-th, the last
  always) plus the final state, at the size asked for: read back with Pillow.
* A run directory without a trajectory gives one error line and exit status 2.
* The axis finder on a made axisymmetric stomatocyte-like shape (a unit sphere whose cap opens
  into an inner spherical sheet, revolved about a known axis ê₀ and turned) returns ê₀, mouth
  side included: with the outer sheet on the container (contact vector area) and, shrunk away
  from it, by the principal axis whose sign the axis crossings set.
* The label's a = A/4π, v = V/(4π/3) and e_b = ∫2H² dA / 8π against the regular octahedron
  (A = 4√3, V = 4/3).
* ``render_shape``: the cut-open view (default) is two panels of 550 × 560 pixels, the
  fixed-axes view (``xyz``) two of 500 × 800, both drawn; an unknown view is refused.
"""

import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from PIL import Image

from fenics_membrane import cli
from fenics_membrane.errors import InputError
from fenics_membrane.geometry.slice import revolve_profile
from fenics_membrane.io import write_vtu
from fenics_membrane.plotting import movie
from fenics_membrane.plotting.render import axis_crossings, render_shape, view_frame

RUN = ["run", "--area", "1.1", "--volume", "0.85", "--level", "2", "--max-steps", "30"]
RUN += ["--no-picture", "--quiet"]


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A confined level-2 run of 30 steps: trajectory frames at steps 10, 20, 30."""
    out = tmp_path_factory.mktemp("run")
    assert cli.main(RUN + ["--out", str(out)]) == 0
    return out


def listed_steps(run_dir) -> list[int]:
    root = ET.parse(os.path.join(run_dir, "trajectory.pvd")).getroot()
    return [int(float(d.attrib["timestep"])) for d in root.iter("DataSet")]


@pytest.mark.parametrize("every, frames", [(1, 4), (2, 3)])
def test_movie_of_a_short_run_has_a_frame_per_trajectory_frame(short_run, tmp_path, every, frames):
    """Steps 10, 20, 30 and the final state: every 1 → 4 frames; every 2 → 10, 30, final."""
    assert listed_steps(short_run) == [10, 20, 30]
    gif = tmp_path / "growth.gif"
    args = ["movie", str(short_run), "--out", str(gif), "--every", str(every)]
    assert cli.main(args + ["--size", "320x240", "--fps", "5"]) == 0
    with Image.open(gif) as im:
        assert (im.n_frames, im.size) == (frames, (320, 240))
        assert im.info["duration"] == 200
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert last.std() > 10  # a picture, not a blank frame


def test_default_movie_goes_into_the_run_directory(short_run, capsys):
    assert cli.main(["movie", str(short_run), "--size", "64x48"]) == 0
    path = short_run / "growth.gif"
    assert capsys.readouterr().out.strip() == str(path)
    with Image.open(path) as im:
        assert im.size == (64, 48)


def error_of(capsys, *args) -> tuple[int, str]:
    code = cli.main(list(args))
    return code, capsys.readouterr().err.strip()


def test_missing_trajectory_is_one_line_and_status_2(tmp_path, capsys):
    assert error_of(capsys, "movie", str(tmp_path)) == (
        2,
        f"fenics-membrane: error: {tmp_path} has no trajectory frames (trajectory.pvd, "
        "traj/frame_*.vtu): a run writes one every trajectory_every accepted steps ([output] of "
        "--config; 0: none)",
    )
    missing = tmp_path / "nope"
    assert error_of(capsys, "movie", str(missing)) == (
        2,
        f"fenics-membrane: error: run directory {missing} does not exist (or is not a directory)",
    )


def test_listed_frames_that_are_gone_count_as_no_trajectory(tmp_path):
    (tmp_path / "trajectory.pvd").write_text(
        '<?xml version="1.0"?>\n<VTKFile type="Collection"><Collection>'
        '<DataSet timestep="10" file="traj/frame_000010.vtu"/></Collection></VTKFile>\n'
    )
    with pytest.raises(InputError, match="has no trajectory frames"):
        movie.trajectory_frames(str(tmp_path))


def test_bad_options_are_input_errors(short_run, tmp_path, monkeypatch):
    with pytest.raises(InputError, match="must end in .gif or .mp4"):
        movie.make_movie(str(short_run), str(tmp_path / "m.avi"))
    with pytest.raises(InputError, match="--every must be an integer ≥ 1"):
        movie.make_movie(str(short_run), str(tmp_path / "m.gif"), every=0)
    with pytest.raises(InputError, match="--size must be WIDTHxHEIGHT"):
        movie.parse_size("640")
    monkeypatch.setattr(movie.shutil, "which", lambda name: None)
    with pytest.raises(InputError, match="an .mp4 needs the ffmpeg program on the PATH"):
        movie.make_movie(str(short_run), str(tmp_path / "m.mp4"))


def test_label_measures_the_octahedron():
    """Regular octahedron of vertices ±ê_i: A = 4√3, V = 4/3 (analytic); 2H² = 3 everywhere."""
    x = np.vstack([np.eye(3), -np.eye(3)])
    cells = np.array(
        [[0, 1, 2], [1, 3, 2], [3, 4, 2], [4, 0, 2], [1, 0, 5], [3, 1, 5], [4, 3, 5], [0, 4, 5]]
    )
    label = movie.frame_label(7, x, cells, {"energy_density": np.full(6, 3.0)}, final=True)
    a, v, eb = np.sqrt(3) / np.pi, 1 / np.pi, 3 * 4 * np.sqrt(3) / (8 * np.pi)
    assert label == f"final, step 7   a={a:.3f}  v={v:.3f}  e_b={eb:.3f}"


# ---------------------------------------------------------------- the camera's axis


def made_stomatocyte(scale: float = 1.0, n: int = 60, n_phi: int = 48):
    """A unit sphere opening at polar angle 0.3 into an inner sphere of radius 0.5, about z.

    Profile from the bottom pole up the outer sheet to the rim (sin 0.3, cos 0.3), then down
    the inner sheet (0.5 sin φ, c + 0.5 cos φ), φ: φ₀ → π, to the tip on the axis, the inner
    circle's centre c chosen so that it passes through the rim. The mouth is at +z.
    """
    th = np.linspace(np.pi, 0.3, n)
    rim = np.array([np.sin(0.3), np.cos(0.3)])
    rho = 0.5
    phi0 = np.arcsin(rim[0] / rho)
    c = rim[1] - rho * np.cos(phi0)
    ph = np.linspace(phi0, np.pi, n)[1:]
    r = np.concatenate([np.sin(th), rho * np.sin(ph)])
    z = np.concatenate([np.cos(th), c + rho * np.cos(ph)])
    r[0] = r[-1] = 0.0
    x, cells = revolve_profile(r, z, n_phi)
    return scale * x, cells


def rotation_taking_z_to(e) -> np.ndarray:
    """A rotation matrix R (3,3) with R ê_z = e (Rodrigues about ê_z × e)."""
    e = np.asarray(e, float) / np.linalg.norm(e)
    k = np.cross([0.0, 0.0, 1.0], e)
    s, c = np.linalg.norm(k), e[2]
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + K + K @ K * ((1 - c) / s**2)


@pytest.mark.parametrize("scale", [1.0, 0.8], ids=["on the container", "shrunk off it"])
@pytest.mark.parametrize("axis", [(0.3, -0.2, 0.93), (-0.5, 0.6, -0.62)], ids=["up", "down"])
def test_axis_finder_returns_the_axis_of_a_made_stomatocyte(scale, axis):
    x, cells = made_stomatocyte(scale)
    R = rotation_taking_z_to(axis)
    e, u, w = view_frame(x @ R.T, cells, 1.0)
    e0 = R[:, 2]
    assert np.degrees(np.arccos(np.clip(e @ e0, -1, 1))) < 1e-6
    assert abs(u @ e) < 1e-12 and abs(w @ e) < 1e-12 and abs(u @ w) < 1e-12


def test_axis_crossings_of_the_made_stomatocyte():
    """Along its axis: the outer sheet's bottom pole (−1) and the inner tip (c − 0.5)."""
    x, cells = made_stomatocyte()
    rim = np.array([np.sin(0.3), np.cos(0.3)])
    tip = rim[1] - 0.5 * np.cos(np.arcsin(rim[0] / 0.5)) - 0.5
    z = np.unique(np.round(axis_crossings(x, cells, (0, 0, 1)), 12))
    np.testing.assert_allclose(z, [-1.0, tip], atol=1e-12)


# ---------------------------------------------------------------- the pictures


@pytest.fixture(scope="module")
def stomatocyte_vtu(tmp_path_factory):
    x, cells = made_stomatocyte()
    path = tmp_path_factory.mktemp("shape") / "shape.vtu"
    write_vtu(str(path), x, cells, {"energy_density": 2 * x[:, 2] ** 2})
    return str(path)


@pytest.mark.parametrize("view, size", [("cutaway", (1100, 560)), ("xyz", (1000, 800))])
def test_each_view_writes_a_picture(stomatocyte_vtu, tmp_path, view, size):
    png = tmp_path / f"{view}.png"
    assert render_shape(stomatocyte_vtu, str(png), 1.0, "made", view=view)
    with Image.open(png) as im:
        assert im.size == size
        pixels = np.asarray(im.convert("RGB"), float)
    half = size[0] // 2
    assert pixels[:, :half].std() > 10 and pixels[:, half:].std() > 10  # both panels drawn
    assert not (tmp_path / f"{view}.png.tmp.png").exists()


def test_a_given_axis_and_azimuth_are_used(stomatocyte_vtu, tmp_path):
    """Turning the cut plane by 90° about the axis of a shape that is symmetric about it
    changes nothing but the triangulation's phase: the two pictures agree closely."""
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert render_shape(stomatocyte_vtu, str(a), 1.0, "", axis=(0, 0, 1), azimuth=0.0)
    assert render_shape(stomatocyte_vtu, str(b), 1.0, "", axis=(0, 0, 1), azimuth=np.pi / 2)
    pa, pb = (np.asarray(Image.open(p).convert("L"), float) for p in (a, b))
    assert np.mean(np.abs(pa - pb) > 40) < 0.02


def test_unknown_view_is_refused(stomatocyte_vtu, tmp_path):
    with pytest.raises(ValueError, match="view must be one of cutaway, xyz, not 'side'"):
        render_shape(stomatocyte_vtu, str(tmp_path / "x.png"), view="side")
