"""Seeds, the two-stage protocol and the outputs of ``fenics-membrane fig3`` (named_states)."""

import csv
import json
import os
import shutil

import numpy as np
import pytest

from fenics_membrane.analysis.error_estimate import plus_minus
from fenics_membrane.geometry import surface
from fenics_membrane.params import RunParams
from fenics_membrane.simulation import initial_surface
from fenics_membrane.studies import named_states
from fenics_membrane.summary import Summary


def _dent(p):
    """Inward displacement of the seeded unit sphere against the plain one, per vertex."""
    x, c = initial_surface(p)
    x0, _ = initial_surface(p.replace("initial", seed_depth=0.0))
    return x0, np.linalg.norm(x0, axis=1) - np.linalg.norm(x, axis=1)


def test_round_seed_is_the_growth_protocol_dimple():
    """seed_aspect 1: depth·exp(−θ²/(2·0.35²)) of the radius, θ the polar angle from +z."""
    p = RunParams().replace("target", a=1.2, v=0.8).replace("initial", level=3)
    x0, dent = _dent(p)
    r = np.linalg.norm(x0, axis=1)
    theta = np.arccos(np.clip(x0[:, 2] / r, -1, 1))
    np.testing.assert_allclose(dent, r * 0.2 * np.exp(-(theta**2) / (2 * 0.35**2)), atol=1e-12)


def test_trough_seed_is_elongated_along_x():
    """seed_aspect 3: the half-depth contour spans √3·0.35 along x and 0.35/√3 along y
    (Gaussian widths), so its extents differ by the aspect 3."""
    p = RunParams().replace("target", a=1.6, v=0.7).replace("initial", level=5, seed_aspect=3.0)
    x0, dent = _dent(p)
    deep = dent > 0.5 * dent.max()
    ang = np.arctan2(np.abs(x0[deep, :2]), x0[deep, 2:3])  # angles from +z in the xz and yz planes
    ratio = ang[:, 0].max() / ang[:, 1].max()
    assert 2.6 < ratio < 3.4, ratio
    assert dent.max() > 0.19 * np.linalg.norm(x0, axis=1).max()


def test_fig3_two_stages_tiny(tmp_path, monkeypatch):
    """One named point, both seeds, 6 steps per stage on level 2 → 3 (2-step ramp): stage 2
    starts from the subdivided stage-1 shape (4V − 6 vertices unless it remeshed), the slit
    start from the dimple's stage 2; CSV/markdown/pictures written."""
    monkeypatch.setattr(named_states, "NAMED_STATES", {(1.02, 0.98): "test"})
    monkeypatch.setattr(named_states, "GROWTH_RAMP_STEPS", 2)  # on the targets after 2-3 steps
    monkeypatch.setattr(
        named_states, "REFINED_RAMP_STEPS", 2
    )  # stage 2 too (the slit starts need it)
    # 6 steps grow no neck to squeeze: the slit start is the dimple's shape itself here
    # (slit_start has its own test below)
    monkeypatch.setattr(
        named_states,
        "slit_start",
        lambda run_dir, vtu, eps, radius: (
            shutil.copy(os.path.join(run_dir, "shape.vtu"), vtu) and True
        ),
    )
    res = named_states.fig3(
        named_states.Fig3Options(level=3, workers=2, max_steps=6, out=str(tmp_path))
    )
    assert not res.ok  # 6 steps: not converged → not valid
    assert res.files == (str(tmp_path / "named_states.csv"), str(tmp_path / "named_states.md"))
    with open(tmp_path / "named_states.csv") as f:
        table = list(csv.DictReader(f))
    assert [(r["seed"], r["shape_class"]) for r in table] == [
        (b, "invalid") for b in named_states.BRANCHES
    ]
    for start in named_states.SLIT_STARTS:
        slit = json.loads((tmp_path / f"{start}_L3" / "a1.02_v0.98" / "summary.json").read_text())
        assert slit["n_steps"] == 6 and slit["a"] == pytest.approx(1.02, rel=1e-9)
    for seed in named_states.SEEDS:
        s1 = tmp_path / f"{seed}_L2" / "a1.02_v0.98"
        s2 = tmp_path / f"{seed}_L3" / "a1.02_v0.98"
        j1, j2 = (json.loads((d / "summary.json").read_text()) for d in (s1, s2))
        assert j2["n_vertices"] > 3 * j1["n_vertices"]
        assert j2["a"] == pytest.approx(1.02, rel=1e-9)
        assert os.path.getsize(s2 / "cuts.png") > 2000 and os.path.getsize(s2 / "shape.png") > 2000
    md = (tmp_path / "named_states.md").read_text()
    assert "## Branches" in md and "trough" in md
    assert res.message.startswith(f"fig3: 0/{len(named_states.BRANCHES)} runs valid, ")


def test_branches_are_ranked_by_total_energy_not_bending_alone(tmp_path):
    """The Branches section marks the valid branch of lowest e_total (bending + wall + contact),
    not of lowest e_b: (1.6, 0.9) numbers of two branches where the two orders disagree
    (docs/design/container.md#ranking-by-e_total)."""
    base = {
        "a": 1.6,
        "v": 0.9,
        "paper_state": "x",
        "valid": True,
        "reason": None,
        "n_vertices": 1,
        "n_steps": 1,
        "stationarity": 1e-7,
        "sheets": 6,
        "axisymmetry_deviation": 0.5,
        "neck_aspect": 2.0,
        "contact_area": 1.0,
        "min_gap": 0.01,
        "run_dir": None,
        **{m: None for m in named_states.MEASURES},
    }
    rows = [
        dict(base, seed="dimple", shape_class="ellipsoid-like", e_b=2.2446, e_total=3.2296),
        dict(base, seed="trough", shape_class="stomatocyte-like", e_b=3.0188, e_total=3.0329),
        dict(
            base,
            seed="slit",
            shape_class="invalid",
            e_b=1.0,
            e_total=1.0,
            valid=False,
            reason="not converged",
        ),
    ]
    path = tmp_path / "named_states.md"
    named_states.write_named_md(rows, str(path), 4, 1.0)
    label = named_states.NAMED_STATES[(1.6, 0.9)]
    branch = [
        line
        for line in path.read_text().splitlines()
        if line.startswith(f"| (1.6, 0.9) | {label} |")
    ]
    assert len(branch) == 3
    assert branch[1].endswith("| ◀ |") and not any(
        b.endswith("| ◀ |") for b in (branch[0], branch[2])
    )


# a valid run's summary.json fields (named_rows reads)
FINISHED = {
    "status": "finished",
    "converged": True,
    "self_intersections": 0,
    "shape_class": "ellipsoid-like",
}


def test_the_markdown_shows_e_b_and_e_total_with_their_error_bars_where_estimated(tmp_path):
    """named_states.md: e_b and e_total ± their errors (the digits of ``run``) for a run whose
    summary has them, bare for one without, '—' for an invalid run, in both tables."""
    rows = named_states.named_rows(
        {
            (1.6, 0.7, "dimple"): Summary.from_json(
                dict(FINISHED, e_b=2.2446, e_b_error=0.0031, e_total=2.3, e_total_error=0.0042)
            ),
            (1.6, 0.7, "trough"): Summary.from_json(dict(FINISHED, e_b=2.25, e_total=2.31)),
            (1.6, 0.7, "slit"): Summary.from_json(dict(FINISHED, converged=False)),
        },
        {},
        {},
    )
    path = tmp_path / "named_states.md"
    named_states.write_named_md(rows, str(path), 3, 1.0)
    lines = path.read_text().splitlines()
    table = [ln.split(" | ") for ln in lines if ln.startswith("| (1.6, 0.7) | dimple")]
    assert table[0][3] == plus_minus(2.2446, 0.0031) and " ± " in table[0][3]
    label = named_states.NAMED_STATES[(1.6, 0.7)]
    branch = [ln.split(" | ")[3:5] for ln in lines if ln.startswith(f"| (1.6, 0.7) | {label} |")]
    assert branch == [
        [plus_minus(2.2446, 0.0031), plus_minus(2.3, 0.0042)],
        ["2.2500", "2.3100"],  # no error bar: bare, as before
        ["—", "—"],  # not converged: not a result
    ]


def test_the_final_level_runs_estimate_their_error_bar_the_growth_stage_does_not(tmp_path):
    """``output.error_bar`` is on for the level-L relaxations (the results) of every branch,
    off for the level L − 1 growth (only a start)."""
    for seed in named_states.BRANCHES:
        stage1, stage2 = named_states.stage_params(seed, 3, str(tmp_path))
        assert stage2((1.6, 0.7)).output.error_bar
        assert stage1 is None or not stage1((1.6, 0.7)).output.error_bar


def test_slit_start_squeezes_the_neck(tmp_path):
    """A round neck (circle of radius 0.1 at z_neck = 0.8) becomes an ellipse with semi-axes
    0.1(1 ± ε) at the neck height; far from the neck nothing moves."""
    from fenics_membrane.io import write_summary, write_vtu
    from fenics_membrane.plotting.figures import load_run

    x, c = surface.icosphere(3)
    x = x / np.linalg.norm(x, axis=1)[:, None]
    write_vtu(str(tmp_path / "shape.vtu"), x, c)
    write_summary(
        str(tmp_path / "summary.json"),
        {"shape_analysis": {"axis": [0, 0, 1], "profile": {"z_neck": 0.8}}},
    )
    assert named_states.slit_start(str(tmp_path), str(tmp_path / "start.vtu"), eps=0.3)
    run = load_run(str(tmp_path))
    y = __import__("meshio").read(str(tmp_path / "start.vtu")).points
    g = np.exp(-(((x[:, 2] - 0.8) / 0.2) ** 2))
    assert np.allclose(y[:, 0], x[:, 0] * (1 + 0.3 * g)) and np.allclose(
        y[:, 1], x[:, 1] * (1 - 0.3 * g)
    )
    assert np.allclose(y[:, 2], x[:, 2]) and np.allclose(run["x"], x)
    assert np.abs(y - x)[x[:, 2] < -0.5].max() < 1e-3
    # with a radial window only the part near the axis moves (the 'slit_closed' start)
    assert named_states.slit_start(
        str(tmp_path), str(tmp_path / "closed.vtu"), eps=0.9, radius=0.12
    )
    z = __import__("meshio").read(str(tmp_path / "closed.vtu")).points
    w = g * np.exp(-((np.hypot(x[:, 0], x[:, 1]) / 0.12) ** 2))
    assert np.allclose(z[:, 0], x[:, 0] * (1 + 0.9 * w)) and np.allclose(
        z[:, 1], x[:, 1] * (1 - 0.9 * w)
    )
    assert np.abs(z - x)[np.hypot(x[:, 0], x[:, 1]) > 0.5].max() < 1e-6


def test_axis_ignores_inner_sheets_pressed_to_the_wall():
    """A unit sphere with a mouth at +z (cap θ < 0.3 removed from the 'contact' part by pulling
    it inwards) plus an inner sheet pressed against the wall at −x (normals facing inwards):
    the axis is +z; counting the inward-facing sheet as contact would tilt it towards −x."""
    from fenics_membrane.analysis.measures import symmetry_axis

    x, c = surface.icosphere(4)
    x = x / np.linalg.norm(x, axis=1)[:, None]
    theta = np.arccos(np.clip(x[:, 2], -1, 1))
    y = x * np.where(theta < 0.3, 0.7, 1.0)[:, None]  # the mouth: off the wall
    # an inward-facing copy of the −x cap (reversed orientation) just inside the wall
    cap = np.all(x[c][:, :, 0] < -0.8, axis=1)
    used = np.unique(c[cap])  # only the cap's vertices
    cells2 = np.searchsorted(used, c[cap][:, ::-1]) + len(y)
    X = np.vstack([y, y[used] * 0.999])
    C = np.vstack([c, cells2])
    axis, info = symmetry_axis(X, C, contact_tol=0.02)
    assert axis @ np.array([0, 0, 1.0]) > 0.999, axis


def test_refined_start_is_flat_only_where_sheets_are_close():
    """Stage 2's subdivision (``simulation.refined_start``) with the barrier on: a pancake
    (level-3 spheroid with semi-axes 1, 1, 0.1) has its two sheets within d̂ of each other over
    most of its faces; there the midpoints stay flat, so its smallest soft gap is the flat
    subdivision's; the curved midpoints elsewhere (the rim) smooth the coarse creases."""
    from fenics_membrane.geometry.intersection import count_self_intersections
    from fenics_membrane.model.contact import SelfContact
    from fenics_membrane.params import ContactParams
    from fenics_membrane.simulation import refined_start

    x, c = surface.ellipsoid(3, (1.0, 1.0, 0.1))
    on = ContactParams(enabled=True)
    y, d = refined_start(x, c, 1, on)
    e = surface.unique_edges(c)
    flat = np.all(
        np.isclose(y[len(x) :], 0.5 * (x[e[:, 0]] + x[e[:, 1]]), rtol=0, atol=1e-14), axis=1
    )
    assert 0.5 * len(e) < flat.sum() < len(e)
    h = surface.edge_lengths(y, d).mean()
    assert SelfContact(on, h=h).smallest_gap(y, d) == pytest.approx(
        SelfContact(on, h=h).smallest_gap(*surface.refine_midpoint(x, c)), rel=1e-12
    )
    assert count_self_intersections(y, d) == 0
    y_off, _ = refined_start(x, c, 1, ContactParams(enabled=False))  # no barrier: curved everywhere
    assert not np.any(
        np.all(
            np.isclose(y_off[len(x) :], 0.5 * (x[e[:, 0]] + x[e[:, 1]]), rtol=0, atol=1e-14), axis=1
        )
    )


@pytest.mark.parametrize(
    "stiffness,expected", [(None, RunParams().container.stiffness), (3e3, 3e3)]
)
def test_fig3_stiffness_reaches_every_stage(tmp_path, stiffness, expected):
    """``fig3 --stiffness`` sets the container's μ_c of the growth stage and of the refined (and
    slit) relaxations alike; without it both use the default."""
    pt = (1.6, 0.7)
    for seed in named_states.BRANCHES:
        stage1, stage2 = named_states.stage_params(seed, 4, str(tmp_path), stiffness=stiffness)
        for make in ([stage1] if stage1 else []) + [stage2]:
            assert make(pt).container.stiffness == expected
