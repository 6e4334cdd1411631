"""Mesh-quality operations: every one keeps a closed oriented intersection-free sphere; the
driver raises the smallest angle of a distorted icosphere and keeps vertices on the sphere."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fenics_membrane.geometry import remesh, surface
from fenics_membrane.geometry.intersection import count_self_intersections


def distorted_icosphere(level, stretch=2.0, noise=0.1):
    """Icosphere pulled towards the poles (x·(1,1,s) projected back) plus a tangential random
    jitter of noise·h, projected: every vertex on the unit sphere, no fold, small angles."""
    x, c = surface.icosphere(level)
    h = surface.edge_lengths(x, c).mean()
    y = x * np.array([1.0, 1.0, stretch])
    y /= np.linalg.norm(y, axis=1)[:, None]
    d = np.random.default_rng(1).normal(size=x.shape) * noise * h
    d -= np.einsum("ij,ij->i", d, y)[:, None] * y
    y += d
    return y / np.linalg.norm(y, axis=1)[:, None], c, h


def assert_valid(x, c):
    surface.check_closed_sphere(x, c)
    assert surface.enclosed_volume(x, c) > 0
    assert count_self_intersections(x, c) == 0


@pytest.fixture(scope="module")
def bad():
    x, c, h = distorted_icosphere(3)
    assert_valid(x, c)
    assert remesh.smallest_angle_deg(x, c) < 10
    return x, c, h


@pytest.mark.parametrize("op", ["split", "collapse", "flip", "smooth"])
def test_each_operation_keeps_a_closed_oriented_sphere(bad, op):
    x, c, h = bad
    if op == "split":
        y, d, k = remesh.split_edges(x, c, target=0.8 * h)
        assert len(y) == len(x) + k
    elif op == "collapse":
        y, d, k = remesh.collapse_edges(x, c, target=1.1 * h)
        assert len(y) == len(x) - k
    elif op == "flip":
        y, d, k = remesh.flip_edges(x, c)
        assert len(y) == len(x)
    else:
        y, d, k = remesh.smooth_tangential(x, c)
        assert np.array_equal(d, c)
    assert k > 0
    assert_valid(y, d)
    # no operation takes vertices off the sphere by more than O(h²)
    assert np.abs(np.linalg.norm(y, axis=1) - 1).max() < 0.5 * h**2


def test_flip_restores_a_delaunay_edge():
    """Flip one icosphere edge by hand (non-Delaunay, small dihedral): flip_edges undoes it."""
    x, c = surface.icosphere(3)
    top = remesh.edge_topology(c, len(x))
    k = 100
    a, b, cc, d = top["e"][k, 0], top["e"][k, 1], top["c"][k], top["d"][k]
    bad = c.copy()
    bad[top["f1"][k]] = [a, d, cc]
    bad[top["f2"][k]] = [d, b, cc]
    assert_valid(x, bad)
    y, fixed, n = remesh.flip_edges(x, bad)
    assert n >= 1
    assert_valid(y, fixed)
    assert remesh.smallest_angle_deg(y, fixed) == pytest.approx(
        remesh.smallest_angle_deg(x, c), abs=1e-9
    )
    assert np.array_equal(
        np.sort(surface.unique_edges(fixed), 0), np.sort(surface.unique_edges(c), 0)
    )


def test_valence_flips_remove_the_valence_4_vertices_of_edge_splits():
    """Every edge split makes a valence-4 vertex; on an icosphere with 20 isolated splits,
    flip_valence (angle floor 15°: unsmoothed, the best flip of a split vertex makes a
    ≈ 20° angle) raises all 20 to valence ≥ 5 without a vertex below 5 elsewhere, keeps a valid
    sphere and the smallest angle ≥ min(before, 15°); improve_mesh(regular_valence=True) does it
    too."""
    x, c = surface.icosphere(3)
    top = remesh.edge_topology(c, len(x))
    picked, used = [], set()
    for k in range(len(top["e"])):  # 20 edges with disjoint quads
        quad = {*top["e"][k], top["c"][k], top["d"][k]}
        if not quad & used and min(top["valence"][list(quad)]) == 6:
            picked.append(k)
            used |= quad
        if len(picked) == 20:
            break
    L = surface.edge_lengths(x, c).mean()
    xs, cs, n = remesh._apply(
        x,
        c,
        [
            {
                "remove": [top["f1"][k], top["f2"][k]],
                "new": 0.5 * (x[top["e"][k, 0]] + x[top["e"][k, 1]]),
                "add": [
                    [top["e"][k, 0], -1, top["c"][k]],
                    [-1, top["e"][k, 1], top["c"][k]],
                    [top["e"][k, 1], -1, top["d"][k]],
                    [-1, top["e"][k, 0], top["d"][k]],
                ],
            }
            for k in picked
        ],
    )
    assert n == 20
    val = np.bincount(cs.ravel())
    assert (val == 4).sum() == 20 and val.min() == 4
    y, d, k = remesh.flip_valence(xs, cs, min_angle_deg=15.0)
    assert_valid(y, d)
    assert k >= 20 and np.bincount(d.ravel()).min() >= 5
    assert remesh.smallest_angle_deg(y, d) >= min(remesh.smallest_angle_deg(xs, cs), 15.0) - 1e-9
    y2, d2, rep = remesh.improve_mesh(xs, cs, target_edge=L, max_passes=2, regular_valence=True)
    assert_valid(y2, d2)
    assert np.bincount(d2.ravel()).min() >= 5


def test_a_split_never_lowers_the_smallest_angle():
    """A rough sphere (radii jittered by 0.5 h): split at the curved midpoint, an edge between
    vertices whose normals differ strongly gets lifted far off its triangles' plane, and the
    new triangles can be thinner than the old ones (on this mesh 22.8° → 17.8°). Such splits
    are skipped: no split takes the smallest angle below min(the old one, 20°); otherwise a
    remesh can take a folded run below the steps' angle floor (docs/design/remeshing.md)."""
    x, c = surface.icosphere(3)
    h = surface.edge_lengths(x, c).mean()
    x = x * (1 + 0.5 * h * np.random.default_rng(5).normal(size=len(x)))[:, None]
    assert_valid(x, c)
    y, d, k = remesh.split_edges(x, c, target=0.6 * h)
    assert_valid(y, d)
    assert k > 100
    assert remesh.smallest_angle_deg(y, d) >= min(remesh.smallest_angle_deg(x, c), 20.0) - 1e-9


def test_improve_mesh_raises_the_smallest_angle(bad):
    x, c, h = bad
    assert remesh.needs_remesh(x, c, min_angle_deg=15)
    y, d, rep = remesh.improve_mesh(x, c, min_angle_deg=25, max_passes=4)
    assert_valid(y, d)
    assert rep["min_angle_before"] < 10 and rep["min_angle_after"] > 25
    assert rep["min_angle_after"] == pytest.approx(remesh.smallest_angle_deg(y, d))
    assert not remesh.needs_remesh(y, d, min_angle_deg=15)
    assert np.abs(np.linalg.norm(y, axis=1) - 1).max() < 0.5 * h**2
    assert surface.surface_area(y, d) == pytest.approx(4 * np.pi, rel=0.02)


@pytest.mark.parametrize("level", [3, 4])
def test_good_icosphere_is_left_on_the_sphere(level):
    """A good mesh needs no remeshing, and improve_mesh moves its vertices off the sphere by
    a small multiple of h² only (tangential moves of size δ leave it by δ²/2)."""
    x, c = surface.icosphere(level)
    h = surface.edge_lengths(x, c).mean()
    assert not remesh.needs_remesh(x, c, min_angle_deg=20)
    y, d, rep = remesh.improve_mesh(x, c)
    assert_valid(y, d)
    assert rep["splits"] == rep["collapses"] == rep["flips"] == 0
    assert np.abs(np.linalg.norm(y, axis=1) - 1).max() < 0.02 * h**2
    assert rep["min_angle_after"] > rep["min_angle_before"] - 0.1


def test_refine_uniform_curved_midpoints():
    """4× the triangles, closed; on the unit sphere the curved midpoints stay 8× closer to it
    than flat midpoints at level 2 (O(h⁴) against O(h²))."""
    from fenics_membrane.geometry.remesh import refine_uniform

    x, c = surface.icosphere(2)
    x = x / np.linalg.norm(x, axis=1)[:, None]
    y, d = refine_uniform(x, c)
    yf, _ = surface.refine_midpoint(x, c)
    assert len(d) == 4 * len(c) and len(y) == 4 * len(x) - 6
    surface.check_closed_sphere(y, d)
    err, err_flat = (np.abs(np.linalg.norm(z, axis=1) - 1).max() for z in (y, yf))
    assert err < err_flat / 7, (err, err_flat)


def test_refine_uniform_keeps_flat_midpoints_near_given_points():
    """flat_near = (points, r): the edges with an end within r of a point get the flat
    midpoint (inside the unit sphere by ≈ L²/8), all others the curved one (5× closer to it)."""
    from fenics_membrane.geometry.remesh import frozen_mask, refine_uniform

    x, c = surface.icosphere(2)
    x = x / np.linalg.norm(x, axis=1)[:, None]
    near = (x[:1], 1e-6)  # vertex 0 only
    y, d = refine_uniform(x, c, flat_near=near)
    e = surface.unique_edges(c)
    at0 = np.any(e == 0, axis=1)
    mid = y[len(x) :]
    assert np.allclose(mid[at0], 0.5 * (x[e[at0, 0]] + x[e[at0, 1]]), atol=1e-15)
    chord = 1 - np.linalg.norm(0.5 * (x[e[:, 0]] + x[e[:, 1]]), axis=1)  # flat: ≈ L²/8 inside
    assert np.all(np.abs(1 - np.linalg.norm(mid[~at0], axis=1)) < chord[~at0] / 5)
    assert frozen_mask(x, near).sum() == 1


def test_frozen_vertices_are_left_as_they_are(bad):
    """improve_mesh with keep_near = (points, r): every vertex within r of a point keeps its
    position and its triangles (no split, collapse or flip touches it, smoothing does not move
    it), while the rest of the distorted sphere is remeshed."""
    x, c, h = bad
    keep = (x[:3], 2.5 * h)
    inside = remesh.frozen_mask(x, keep)
    assert 5 < inside.sum() < len(x) // 4
    y, d, rep = remesh.improve_mesh(x, c, min_angle_deg=25, max_passes=4, keep_near=keep)
    assert_valid(y, d)
    assert rep["splits"] + rep["collapses"] > 0
    # each frozen vertex is still there, at the same position ...
    dist, where = cKDTree(y).query(x[inside])
    assert dist.max() == 0.0
    new_id = np.full(len(x), -1)
    new_id[inside] = where
    # ... with as many triangles around it, and every triangle of frozen vertices kept
    assert np.array_equal(
        np.bincount(c.ravel(), minlength=len(x))[inside],
        np.bincount(d.ravel(), minlength=len(y))[where],
    )
    kept = {tuple(sorted(t)) for t in d.tolist()}
    assert all(tuple(sorted(new_id[t])) in kept for t in c[inside[c].all(1)])


def test_a_constant_per_vertex_target_splits_and_collapses_as_the_scalar_one(bad):
    x, c, t = bad
    flat = np.full(len(x), t)
    for op in (remesh.split_edges, remesh.collapse_edges):
        xs, cs, ns = op(x, c, t)
        xv, cv, nv = op(x, c, flat)
        assert ns == nv > 0 and np.array_equal(cs, cv) and np.array_equal(xs, xv)


def test_a_size_field_grades_the_mesh_towards_it():
    # target edges 0.1 on the upper half of the unit sphere, 0.3 on the lower
    x, c = surface.icosphere(3)
    size = lambda y: np.where(y[:, 2] > 0, 0.1, 0.3)  # noqa: E731
    xn, cn, rep = remesh.improve_mesh(x, c, 0.1, max_passes=20, size=size, max_dihedral_deg=30)
    assert_valid(xn, cn)
    a, b = surface.unique_edges(cn).T
    length = np.linalg.norm(xn[a] - xn[b], axis=1)
    zmid = 0.5 * (xn[a, 2] + xn[b, 2])
    up, down = np.median(length[zmid > 0.3]), np.median(length[zmid < -0.3])
    assert 0.08 < up < 0.13 and 0.22 < down < 0.36, (up, down)
    assert rep["min_angle_after"] > 20
    # still the sphere: within the sag h²/8 = 0.011 of the 0.3 edges (curved midpoints)
    assert np.abs(np.linalg.norm(xn, axis=1) - 1).max() < 0.3**2 / 8 * 1.5
