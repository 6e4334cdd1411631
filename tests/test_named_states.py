"""Seeds, the two-stage protocol and the outputs of ``fenics-membrane fig3`` (named_states)."""
import csv
import json
import os
import types

import numpy as np
import pytest

from fenics_membrane import named_states
from fenics_membrane.params import RunParams
from fenics_membrane.simulation import initial_surface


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
    np.testing.assert_allclose(dent, r * 0.2 * np.exp(-theta**2 / (2 * 0.35**2)), atol=1e-12)


def test_trough_seed_is_elongated_along_x():
    """seed_aspect 3: the half-depth contour spans √3·0.35 along x and 0.35/√3 along y
    (Gaussian widths), so its extents differ by the aspect 3."""
    p = RunParams().replace("target", a=1.6, v=0.7).replace("initial", level=5, seed_aspect=3.0)
    x0, dent = _dent(p)
    deep = dent > 0.5 * dent.max()
    ang = np.arctan2(np.abs(x0[deep, :2]), x0[deep, 2:3])     # angles from +z in the xz and yz planes
    ratio = ang[:, 0].max() / ang[:, 1].max()
    assert 2.6 < ratio < 3.4, ratio
    assert dent.max() > 0.19 * np.linalg.norm(x0, axis=1).max()


def test_fig3_two_stages_tiny(tmp_path, monkeypatch, capsys):
    """One named point, both seeds, 4 steps per stage on level 2 → 3: stage 2 starts from the
    subdivided stage-1 shape (4V − 6 vertices unless it remeshed), CSV/markdown/pictures written."""
    monkeypatch.setattr(named_states, "NAMED_STATES", {(1.6, 0.7): "test"})
    args = types.SimpleNamespace(level=3, workers=2, max_steps=4, out=str(tmp_path))
    rc = named_states.fig3_command(args)
    assert rc == 1                                       # 4 steps: not converged → not valid
    with open(tmp_path / "named_states.csv") as f:
        table = list(csv.DictReader(f))
    assert [(r["seed"], r["shape_class"]) for r in table] == [("dimple", "invalid"), ("trough", "invalid")]
    for seed in named_states.SEEDS:
        s1 = tmp_path / f"{seed}_L2" / "a1.6_v0.7"
        s2 = tmp_path / f"{seed}_L3" / "a1.6_v0.7"
        j1, j2 = (json.loads((d / "summary.json").read_text()) for d in (s1, s2))
        assert j2["n_vertices"] > 3 * j1["n_vertices"]
        assert j2["a"] == pytest.approx(1.6, rel=1e-9)
        assert os.path.getsize(s2 / "cuts.png") > 2000 and os.path.getsize(s2 / "shape.png") > 2000
    md = (tmp_path / "named_states.md").read_text()
    assert "## Branches" in md and "trough" in md
    assert "0/2 runs valid" in capsys.readouterr().out
