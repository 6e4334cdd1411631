"""The figures and slices of a study, on one small real run made through ``run_grid`` (a spawned
worker process, ``small_run``) and on synthetic slices."""

import json

import numpy as np
import pytest

from fenics_membrane.studies import phase_diagram
from fenics_membrane.summary import Summary
from tests.studies.conftest import is_png


def test_figures_on_small_run(small_run, tmp_path):
    from fenics_membrane.plotting.figures import slice_curvature_figure, slice_energy_figure

    out, s = small_run
    d = out / "a1.2_v0.8"
    assert s["status"] == "finished" and s["n_steps"] == 25
    assert (d / "run.log").stat().st_size > 0 and (d / "sweep_params.json").exists()
    slice_energy_figure(str(d), str(tmp_path / "e.png"))
    slice_curvature_figure(str(d), str(tmp_path / "h.png"))
    phase_diagram.phase_figure(
        [{"a": 1.2, "v": 0.8, "shape_class": "unknown", "valid": False, "run_dir": str(d)}],
        str(tmp_path / "pd.png"),
    )
    for name in ("e.png", "h.png", "pd.png"):
        assert is_png(tmp_path / name), name
    assert is_png(d / "shape.png")  # the run's own 3D picture (container wireframe)


def test_summary_total_energy_is_bending_plus_wall_plus_contact(small_run):
    """e_total, the energy a run minimises (in units of 8π), is e_b plus the wall and contact
    penalties; the wall's part recomputed from shape.vtu by the container term itself (the
    confined run pushes into the wall, so it is not zero), and the phase-diagram row carries it."""
    import math

    import meshio

    from fenics_membrane.model.container import Container
    from fenics_membrane.params import ContainerParams

    out, s = small_run
    m = meshio.read(str(out / "a1.2_v0.8" / "shape.vtu"))
    wall = Container(ContainerParams()).energy(
        np.asarray(m.points, float), m.cells[0].data.astype(np.int64)
    )
    assert s["contact_energy"] == 0.0 and wall > 1e-3
    assert s["container_energy"] == pytest.approx(wall, rel=1e-6)
    assert s["e_total"] == pytest.approx(s["e_b"] + wall / (8 * math.pi), rel=1e-6)
    row = phase_diagram.phase_rows({(1.2, 0.8): s})[0]
    assert row["e_total"] == s["e_total"] and "e_total" in phase_diagram.PHASE_COLUMNS
    # contact is off at (1.2, 0.8), so no fold barrier acts: the counts are 0; a row without
    # them (older runs) has None
    assert row["fold_barrier_evaluations"] == 0
    older = Summary.from_json({"e_b": 1.0})
    assert phase_diagram.phase_rows({(1.2, 0.8): older})[0]["fold_barrier_evaluations"] is None


def test_slice_data_interpolation(small_run):
    """The point data along the slice are the linear interpolants of the vertex values."""
    import numpy as np

    from fenics_membrane.plotting.figures import load_run, slice_with_data

    out, _ = small_run
    run = load_run(str(out / "a1.2_v0.8"))
    run["point_data"]["lin"] = run["x"] @ np.array([0.3, -0.2, 0.7]) + 1.0
    rz, data = slice_with_data(run, names=("lin", "energy_density"))
    e, u, _ = __import__("fenics_membrane.analysis.measures", fromlist=["slice_frame"]).slice_frame(
        run["summary"]["shape_analysis"]["axis"]
    )
    X = np.outer(rz[:, 0], u) + np.outer(rz[:, 1], e)
    np.testing.assert_allclose(data["lin"], X @ np.array([0.3, -0.2, 0.7]) + 1.0, atol=1e-6)
    ed = run["point_data"]["energy_density"]
    assert (
        ed.min() - 1e-9 <= data["energy_density"].min()
        and data["energy_density"].max() <= ed.max() + 1e-9
    )


def _record_plot_colours(monkeypatch) -> list:
    """The colour of every Axes.plot call from now on (the plot still happens)."""
    import matplotlib.axes

    drawn = []
    plot = matplotlib.axes.Axes.plot
    monkeypatch.setattr(
        matplotlib.axes.Axes,
        "plot",
        lambda self, *a, **k: (drawn.append(k.get("color")), plot(self, *a, **k))[1],
    )
    return drawn


def test_phase_figure_draws_every_loop_of_the_slice(tmp_path, monkeypatch):
    """A state whose vertical slice is several loops (a fold's sheets cut apart, e.g. the
    ellipsoid-like (1.6, 0.9) of v16, whose tilted invagination was left out: only the longest
    loop was drawn) has every loop drawn. A torus about z: its axial slice is two circles."""

    import meshio

    from validation.loop.reference_shapes import torus_grid

    x, c = torus_grid(16, 32, R=0.6, r=0.25)
    d = tmp_path / "torus"
    d.mkdir()
    meshio.write(str(d / "shape.vtu"), meshio.Mesh(x, [("triangle", c)]))
    (d / "summary.json").write_text(json.dumps({"shape_analysis": {"axis": [0.0, 0.0, 1.0]}}))
    drawn = _record_plot_colours(monkeypatch)
    phase_diagram.phase_figure(
        [
            {
                "a": 1.2,
                "v": 0.8,
                "shape_class": "axisymmetric",
                "measured_class": "axisymmetric",
                "run_dir": str(d),
            }
        ],
        str(tmp_path / "pd.png"),
    )
    assert drawn.count("black") == 2 and is_png(tmp_path / "pd.png")


def test_phase_figure_marks_runs_it_cannot_draw_and_says_why(tmp_path, monkeypatch, caplog):
    """A failed run (no shape.vtu) is a red cross; so is a run whose shape.vtu cannot be read,
    but that one is also named in a warning, so that a broken file is not mistaken for a failed
    run."""
    import logging

    failed, broken = tmp_path / "failed", tmp_path / "broken"
    failed.mkdir()
    broken.mkdir()
    (broken / "shape.vtu").write_text("<VTKFile truncated")
    drawn = _record_plot_colours(monkeypatch)
    rows = [
        {"a": 1.2, "v": 0.8, "shape_class": "invalid", "run_dir": str(failed)},
        {"a": 1.3, "v": 0.8, "shape_class": "axisymmetric", "run_dir": str(broken)},
    ]
    with caplog.at_level(logging.WARNING, logger="fenics_membrane.studies.phase_figure"):
        phase_diagram.phase_figure(rows, str(tmp_path / "pd.png"))
    assert drawn.count("red") == 2 and is_png(tmp_path / "pd.png")
    warned = [r.getMessage() for r in caplog.records]
    assert len(warned) == 1 and str(broken) in warned[0]
