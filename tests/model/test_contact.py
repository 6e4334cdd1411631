"""Self-contact barrier (docs/method.md §2.2): exact gradient, neighbour exclusion, the step limiter
never lets one sheet pass through another, and pressed sheets rest where the barrier pressure
−μ β'(d/d̂) balances the applied pressure."""

import dataclasses

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial import cKDTree

from fenics_membrane.geometry import surface
from fenics_membrane.geometry.intersection import count_self_intersections
from fenics_membrane.geometry.proximity import closest_point_triangle, segment_segment_distance
from fenics_membrane.model.contact import (
    LOCAL_ETA,
    SelfContact,
    barrier,
    barrier_derivative,
    barrier_second_derivative,
)
from fenics_membrane.params import NO_FOLD_BARRIERS, ContactParams

ON = ContactParams(enabled=True, stiffness=1.0, distance=1.0, exclusion_rings=2)
NO_FOLDS = dataclasses.replace(ON, **NO_FOLD_BARRIERS)  # fold pairs off (default: range 0.1 d̂)


def grid(n, h):
    """Square patch [0, nh]² at z = 0 of 2n² triangles, normals +z."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    x = np.c_[i.ravel() * h, j.ravel() * h, np.zeros(i.size)]
    v = (i * (n + 1) + j)[:-1, :-1].ravel()
    cells = np.concatenate(
        [np.stack([v, v + n + 1, v + n + 2], 1), np.stack([v, v + n + 2, v + 1], 1)]
    )
    return x, cells


def soft_gap(d, dhat, p=ON.soft_power):
    """The p-norm soft minimum of the distances d (all < d̂), written out as in the module
    docstring: (d̂^−p + Σ [d^−p − d̂^−p − p d̂^−p−1 (d̂ − d)])^(−1/p)."""
    d = np.asarray(d, float)
    return (dhat**-p + np.sum(d**-p - dhat**-p - p * dhat ** (-p - 1) * (dhat - d))) ** (-1 / p)


def distances_to(x, k, x_other, c_other, dhat):
    """Distances from vertex k to every triangle of another sheet that lie below d̂."""
    P = x_other[c_other]
    q, _ = closest_point_triangle(np.repeat(x[[k]], len(c_other), 0), P[:, 0], P[:, 1], P[:, 2])
    d = np.linalg.norm(x[k] - q, axis=1)
    return d[d < dhat]


def two_sheets(n=8, h=0.1, gap=0.15, shift=(0.0, 0.0)):
    """Two parallel patches facing each other across the gap (normals pointing into it)."""
    x, c = grid(n, h)
    y = x + np.array([shift[0], shift[1], gap])
    return np.vstack([x, y]), np.vstack([c, c[:, ::-1] + len(x)]), len(x)


def test_barrier_closed_forms():
    s = np.linspace(0.05, 0.99, 50)
    e = 1e-6
    assert np.allclose(
        barrier_derivative(s), (barrier(s + e) - barrier(s - e)) / (2 * e), atol=1e-6
    )
    assert np.allclose(
        barrier_second_derivative(s),
        (barrier_derivative(s + e) - barrier_derivative(s - e)) / (2 * e),
        rtol=1e-5,
    )
    # C² at s = 1, zero beyond, +∞ at 0, monotone
    one = np.array([1.0, 1.5])
    assert np.all(barrier(one) == 0) and np.all(barrier_derivative(one) == 0)
    assert abs(barrier_second_derivative(np.array([1 - 1e-9]))[0]) < 1e-6
    assert barrier(np.array([1e-12]))[0] > 20 and np.all(np.diff(barrier(s)) < 0)


def _sheets_perturbed():
    x, c, _ = two_sheets(8, 0.1, 0.06, (0.031, 0.017))
    return x + 0.01 * np.random.default_rng(0).normal(size=x.shape), c, 0.1


def _curved_sheets():
    """Two non-matching curved sheets facing each other with a varying gap (0.016–0.08, no
    crossing: the oracle is checked in the Taylor test)."""
    lo, c1 = grid(8, 0.1)
    hi, c2 = grid(7, 0.11)
    lo[:, 2] = 0.15 * ((lo[:, 0] - 0.4) ** 2 + (lo[:, 1] - 0.4) ** 2)
    hi[:, :2] += 0.015
    hi[:, 2] = 0.08 + 0.1 * ((hi[:, 0] - 0.4) ** 2 - (hi[:, 1] - 0.4) ** 2)
    return np.vstack([lo, hi]), np.vstack([c1, c2[:, ::-1] + len(lo)]), 0.1


def _crossed_ridges(gap=0.03):
    """Two sheets with a crease each, pointing at each other and crossed at right angles along
    mesh edges: the two crease edges are gap apart at their midpoints, closer than any of their
    ends is to the other sheet (only an edge–edge term sees this contact)."""
    lo, c1 = grid(8, 0.1)
    hi, c2 = grid(8, 0.1)
    lo[:, 2] = -0.3 * np.abs(lo[:, 0] - 0.4)
    hi[:, :2] += 0.05
    hi[:, 2] = gap + 0.3 * np.abs(hi[:, 1] - 0.45)
    return np.vstack([lo, hi]), np.vstack([c1, c2[:, ::-1] + len(lo)]), 0.1


def _sheets_aligned():
    """Every vertex on a 6-fold tie (facing a vertex of the other sheet): a kink of the plain
    minimum distance in every lateral direction, smooth for the soft minimum."""
    x, c, _ = two_sheets(8, 0.1, 0.06)
    return x, c, 0.1


def _closing_fold():
    """A hairpin folded to 0.08 d̂, perturbed: its arms face each other both within the 2
    exclusion rings (fold pairs, range ε d̂ = 0.1 d̂) and beyond them (the full barrier)."""
    x, c, _ = hairpin(n_arm=1, width=8, gap=0.008)
    return x + 3e-4 * np.random.default_rng(2).normal(size=x.shape), c, 0.1


@pytest.mark.parametrize(
    "make",
    [_sheets_perturbed, _curved_sheets, _sheets_aligned, _crossed_ridges, _closing_fold],
    ids=["facing-sheets", "curved-sheets", "aligned-ties", "crossed-ridges", "closing-fold"],
)
def test_energy_gradient_taylor(make, taylor_rates):
    """|P(x+εv) − P(x) − ε ∇P·v| falls like ε² (exact gradient incl. the mass variation, and
    no kink where triangles tie for the closest point)."""
    x, c, h = make()
    assert count_self_intersections(x, c) == 0
    sc = SelfContact(ON, h=h)
    E, g = sc.energy(x, c), sc.gradient(x, c)
    rep = sc.report(x, c)
    assert E > 0 and rep["n_pairs"] > 10 and 0 < rep["min_gap"] < sc.dhat
    if make is _crossed_ridges:
        assert len(sc.pairs(x, c)["ee"]["d"]) > 0  # the edge–edge term
    if make is _closing_fold:
        pr = sc.pairs(x, c)
        fold = sc.excluded(pr["i"], c[pr["t"]], len(x), sc._topology[1])
        assert 0 < fold.sum() < len(fold)  # both kinds of pair
    v = np.random.default_rng(1).normal(size=x.shape) * sc.h
    eps = 2e-3 * 0.5 ** np.arange(5)
    rates, r = taylor_rates(lambda y: sc.energy(y, c), x, v, g, eps)
    assert np.all(rates > 1.8), rates
    assert r[-1] < 1e-2 * abs(eps[-1] * np.sum(g * v))


@pytest.mark.parametrize("shape", [("ico", 3), ("ico", 4), ("ell", 3)])
def test_single_smooth_surface_has_no_contact(shape):
    kind, lev = shape
    x, c = surface.icosphere(lev) if kind == "ico" else surface.ellipsoid(lev, (1.0, 0.7, 1.3))
    sc = SelfContact(ON)
    assert sc.energy(x, c) == 0.0
    assert np.all(sc.gradient(x, c) == 0.0)
    assert sc.report(x, c)["n_pairs"] == 0
    # a step far smaller than the mesh is never limited by the CCD on a smooth sphere
    dx = 0.05 * sc.h * surface.vertex_normals(x, c)
    assert sc.max_step_fraction(x, dx, c) == 1.0


def test_sheets_touching_across_the_interior_are_detected():
    """A flattened closed ellipsoid: the faces meet back to back (outward normals apart)."""
    x, c = surface.ellipsoid(3, (1.0, 1.0, 0.05))
    sc = SelfContact(ON)
    rep = sc.report(x, c)
    assert rep["n_pairs"] > 50 and rep["min_gap"] < sc.dhat and sc.energy(x, c) > 0


def test_disabled_term_is_zero():
    x, c, _ = two_sheets(4, 0.1, 0.03)
    sc = SelfContact(ContactParams(enabled=False), h=0.1)
    assert sc.energy(x, c) == 0.0 and not np.any(sc.gradient(x, c))
    assert not np.any(sc.normal_stiffness(x, c)[0])


def test_soft_distance_of_a_vertex_facing_a_vertex():
    """Aligned sheets: each interior vertex faces a valence-6 vertex of the other sheet, where
    its 6 triangles tie for the closest point; its soft distance is the p-norm soft minimum
    over all the upper sheet's triangles within d̂ (brute force), within 6^(−1/p) of the gap,
    and always positive."""
    x, c, n = two_sheets(6, 0.1, 0.05)
    sc = SelfContact(ON, h=0.1)
    pr = sc.pairs(x, c)
    k = 3 * 7 + 3  # an interior vertex of the lower sheet
    ds = pr["ds"][np.searchsorted(pr["vi"], k)]
    d = distances_to(x, k, x, c[len(c) // 2 :], sc.dhat)
    assert np.sum(pr["i"] == k) == len(d) and np.sum(np.isclose(d, 0.05)) == 6
    assert ds == pytest.approx(soft_gap(d, sc.dhat), rel=1e-12)
    assert 0 < ds < 0.05
    assert sc.report(x, c)["min_gap"] == pytest.approx(0.05, rel=1e-12)


def test_smallest_gap_and_where_the_sheets_are_closer():
    """Aligned sheets 0.05 apart, d̂ = 0.1: the smallest soft gap is that of an interior vertex
    (facing a valence-6 vertex, above; a rim vertex has fewer triangles near); points_closer_than(s)
    gives, for s just above it, points on both sheets (vertices and their feet on the other
    sheet), for s at it none."""
    x, c, n = two_sheets(6, 0.1, 0.05)
    sc = SelfContact(ON, h=0.1)
    s = sc.smallest_gap(x, c)
    k = 3 * 7 + 3
    assert s == pytest.approx(
        soft_gap(distances_to(x, k, x, c[len(c) // 2 :], 0.1), 0.1) / 0.1, rel=1e-9
    )
    assert len(sc.points_closer_than(x, c, s)) == 0
    P = sc.points_closer_than(x, c, s + 1e-9)
    assert len(P) >= 2 and set(np.round(P[:, 2], 12)) == {0.0, 0.05}
    assert SelfContact(ContactParams(enabled=False), h=0.1).smallest_gap(x, c) == np.inf


def test_crossed_creases_are_kept_apart_by_the_edge_edge_term():
    """Two crease edges crossing at a gap g, their ends farther from the other sheet: the
    vertex–triangle gaps stay > 0.01 as g → 0 (they alone would let the creases touch and the
    step limiter freeze, docs/design/contact.md), while the edge–edge term c₀ β(g/d_ref),
    c₀ = μ d̂ h²/2, grows without bound: at least c₀ ln 1000 from g = 10⁻³ to 10⁻⁶. Flat aligned
    sheets have no edge–edge term (their edges are no closer than their ends)."""
    sc = SelfContact(ON, h=0.1)
    c0 = 0.5 * ON.stiffness * sc.dhat * sc.h**2
    E = []
    for g in (3e-2, 1e-3, 1e-6):
        x, c, _ = _crossed_ridges(g)
        pr = sc.pairs(x, c)
        assert pr["ds"].min() > 0.01 and pr["ee"]["d"].min() == pytest.approx(g, rel=1e-9)
        E.append(sc.energy(x, c))
    assert E[0] < E[1] and E[2] - E[1] > 0.9 * c0 * np.log(1e3)
    x, c, _ = _sheets_aligned()
    assert len(sc.pairs(x, c)["ee"]["d"]) == 0


def test_gauss_newton_matrix_is_the_curvature_of_rigid_approaches():
    """Aligned sheets (every pair's normal along z, masses fixed under translation): P(δ)
    depends only on the soft distances, so d²P/dδ² = vᵀHv for (i) the lower sheet translated
    towards the upper one and (ii) both sheets approaching each other, exactly up to the
    O(p (d/d̂)^p) part of the soft minimum's curvature that the PSD form leaves out (gap 0.1 d̂:
    ~1e-7). In (ii) the couplings between a vertex and the triangle it presses on
    (``hessian_coupling``) carry half of the curvature: the diagonal blocks alone would let the
    implicit step overshoot 2×."""
    x, c, n = two_sheets(6, 0.1, 0.01)
    sc = SelfContact(ON, h=0.1)
    cgn, om = sc.normal_stiffness(x, c)
    assert np.allclose(om[:n], [0, 0, 1])
    blocks = sc.hessian_blocks(x, c)
    assert np.allclose(np.einsum("ki,kij,kj->k", om, blocks, om), cgn)
    H = sc.hessian(x, c)
    assert abs(H - H.T).max() < 1e-12 * abs(H).max()
    assert np.linalg.eigvalsh(H.toarray()).min() > -1e-9 * abs(H).max()
    e = 1e-5
    for sign in (0.0, -1.0):  # (i) lower sheet only, (ii) both towards each other
        v = np.zeros_like(x)
        v[:n, 2], v[n:, 2] = 1.0, sign
        P = lambda t, v=v: sc.energy(x + t * v, c)
        fd = (P(e) - 2 * P(0) + P(-e)) / e**2
        full = v.ravel() @ (H @ v.ravel())
        diag = np.einsum("ka,kab,kb->", v, blocks, v)
        assert full == pytest.approx(fd, rel=1e-5)
        assert diag == pytest.approx(fd if sign == 0 else 0.5 * fd, rel=1e-5)


def test_step_limiter_is_a_conservative_ccd():
    """A step that would carry one sheet through the other is cut so that every gap keeps at
    least η of its size, and a gap-opening or parallel step is not cut."""
    x, c, n = two_sheets(6, 0.1, 0.08, (0.02, 0.03))
    sc = SelfContact(ON, h=0.1)
    dx = np.zeros_like(x)
    dx[:n, 2] = 0.3 * x[:n, 0] / x[:n, 0].max()  # lower sheet tilts up through the upper one
    a = sc.max_step_fraction(x, dx, c, eta=0.5)
    assert count_self_intersections(x + dx, c) > 0
    assert 0.5 * 0.5 * 0.08 / 0.3 < a <= 0.5 * 0.08 / 0.3 + 1e-12
    for s in np.linspace(0, a, 6):
        y = x + s * dx
        assert np.max(y[:n, 2]) <= 0.08 - 0.5 * 0.08 + 1e-12
        assert count_self_intersections(y, c) == 0
    away = np.zeros_like(x)
    away[:n, 2] = -0.03
    assert sc.max_step_fraction(x, away, c) == 1.0
    glide = np.zeros_like(x)
    glide[:, 0] = 0.04  # both sheets slide together
    assert sc.max_step_fraction(x, glide, c) == 1.0


def test_step_limiter_counts_only_the_approach_along_the_gap():
    """Sheets 0.02 apart, the lower one sliding by 0.04 along them (towards −x, where the other
    patch's border recedes): not cut (only the approach along the closest-point direction
    counts; a bound on |dx_p − dx_q| would cut it to 0.25).
    For random smooth steps (sliding, tilting, approaching), every cross-sheet vertex–triangle
    and edge–edge distance stays ≥ η times its start along the allowed fraction (brute force)."""
    x, c, n = two_sheets(5, 0.1, 0.02, (0.02, 0.03))
    sc = SelfContact(ON, h=0.1)
    slide = np.zeros_like(x)
    slide[:n, 0] = -0.04
    assert sc.max_step_fraction(x, slide, c) == 1.0
    lower = np.arange(len(c)) < len(c) // 2
    e = surface.unique_edges(c)
    e_low = e[:, 0] < n

    vi, vt = np.nonzero(
        (np.arange(len(x)) < n)[:, None] != lower[None, :]
    )  # vertex, other sheet's triangle
    ea, eb = np.nonzero(e_low[:, None] & ~e_low[None, :])  # lower edge, upper edge

    def cross_distances(y):
        q, _ = closest_point_triangle(y[vi], y[c[vt, 0]], y[c[vt, 1]], y[c[vt, 2]])
        return np.r_[
            np.linalg.norm(y[vi] - q, axis=1),
            segment_segment_distance(y[e[ea, 0]], y[e[ea, 1]], y[e[eb, 0]], y[e[eb, 1]]),
        ]

    d_start = cross_distances(x)
    rng = np.random.default_rng(3)
    weight = np.where(np.arange(len(x)) < n, 1.0, -0.5)[:, None]  # the sheets move differently
    for _ in range(4):
        dx = weight * (
            rng.normal(size=3) * 0.15 + x @ (rng.normal(size=(3, 3)) * 0.5)
        )  # affine per sheet
        a = sc.max_step_fraction(x, dx, c, eta=0.5)
        assert 0 < a <= 1
        for f in np.linspace(0, a, 5):
            assert np.all(cross_distances(x + f * dx) >= 0.5 * d_start - 1e-12)


def _brute_force_step_fraction(sc, x, dx, c, eta, reach):
    """min(1, (1 − η) ρ / 2 max|dx|, min over every vertex–triangle and edge–edge pair sharing no
    vertex of (1 − η_pair) d₀/u): the step limiter's α without any search (see max_step_fraction),
    and which of the three it is (0, 1, 2)."""
    from fenics_membrane.geometry.proximity import segment_segment_offset
    from fenics_membrane.model.contact import _approach, _pair_alpha

    n = len(x)
    _, keys = sc._setup(x, c)
    i, t = np.divmod(np.arange(n * len(c)), len(c))
    keep = np.all(c[t] != i[:, None], axis=1)
    i, t = i[keep], t[keep]
    q, _ = closest_point_triangle(x[i], x[c[t, 0]], x[c[t, 1]], x[c[t, 2]])
    d0, u = _approach(x[i] - q, dx[i][:, None], dx[c[t]])
    a_vt = _pair_alpha(d0, u, np.where(sc.excluded(i, c[t], n, keys), LOCAL_ETA, eta))
    e = surface.unique_edges(c)
    ia, ib = np.triu_indices(len(e), 1)
    keep = ~(e[ia][:, :, None] == e[ib][:, None, :]).any((1, 2))
    ea, eb = e[ia[keep]], e[ib[keep]]
    d0, u = _approach(
        segment_segment_offset(x[ea[:, 0]], x[ea[:, 1]], x[eb[:, 0]], x[eb[:, 1]]), dx[ea], dx[eb]
    )
    local = sc.excluded(ea[:, 0], eb, n, keys) | sc.excluded(ea[:, 1], eb, n, keys)
    a_ee = _pair_alpha(d0, u, np.where(local, LOCAL_ETA, eta))
    M = np.linalg.norm(dx, axis=1).max()
    rho = min(2 * M / (1 - eta), 2 * max(sc.h, sc.dhat) if reach is None else reach)
    cands = [min(1.0, (1 - eta) * rho / (2 * M)), a_vt, a_ee]
    return min(cands), int(np.argmin(cands))


def test_step_limiter_equals_the_minimum_over_every_pair():
    """The limiter searches each piece only as far as its own step reaches (steps vary ~20× over
    a surface). Against brute force, with a few fast spots, the same number: on a crumpled
    pancake (gaps below an edge, the default reach) and on two sheets four edges apart that one
    fast spot closes (reach unlimited: there a search shorter than the steps misses the pair
    that limits), and a vertex far below a small triangle (checked: each fails with its balls'
    step term scaled by 0.5)."""
    rng = np.random.default_rng(7)
    eta = 0.5
    limited_by = []
    xp, cp = surface.icosphere(2)
    xp = xp * np.array([1.0, 1.0, 0.06])
    xs, cs, ns = two_sheets(6, 0.1, 0.4, (0.03, 0.02))
    for x, c, reach in ((xp, cp, None), (xs, cs, 1e3)):
        x = x + 0.1 * surface.edge_lengths(x, c).mean() * rng.uniform(-1, 1, x.shape)
        h = surface.edge_lengths(x, c).mean()
        sc = SelfContact(ON, h=h)
        for _ in range(4):
            fast = np.exp(
                -(np.linalg.norm(x - x[rng.integers(len(x), size=3)][:, None], axis=2) ** 2) / 0.05
            ).sum(0)
            dx = (
                h
                * (0.01 + (0.6 if reach is None else 0.02) * fast)[:, None]
                * rng.normal(size=x.shape)
            )
            if reach is not None:  # the lower sheet rises by 0.25 under one spot
                spot = np.exp(-np.sum((x[:, :2] - x[rng.integers(ns), :2]) ** 2, 1) / 0.2)
                dx[:ns, 2] += 0.25 * spot[:ns]
            want, which = _brute_force_step_fraction(sc, x, dx, c, eta, reach)
            limited_by.append(which)
            assert sc.max_step_fraction(x, dx, c, eta=eta, reach=reach) == want
    assert {1, 2} <= set(limited_by)  # both kinds of pair limit in some trial
    # a far vertex–triangle pair that limits: a vertex rising by 0.25 towards a small triangle
    # 0.4 above it (every edge–edge pair is a little farther)
    x = np.array(
        [
            [0, 0, 0],
            [0.1, 0, -0.05],
            [0, 0.1, -0.05],
            [0.04, -0.02, 0.4],
            [-0.02, 0.04, 0.4],
            [-0.03, -0.03, 0.4],
        ],
        float,
    )
    c = np.array([[0, 1, 2], [3, 4, 5]])
    dx = np.zeros_like(x)
    dx[0, 2] = 0.25
    sc = SelfContact(ON, h=0.1)
    want, which = _brute_force_step_fraction(sc, x, dx, c, eta, 1e3)
    assert which == 1 and sc.max_step_fraction(x, dx, c, eta=eta, reach=1e3) == want


def hairpin(n_arm=1, width=4, h=0.1, gap=0.02):
    """A strip folded shut: two arms of n_arm segments at z = ±gap/2 along +x, joined by a row of
    bend vertices at x = −h/2. With one segment per arm every vertex–triangle pair of the two arms
    is within 2 rings while the arms face each other at the gap. Returns (x, cells,
    the number of vertices of the upper arm, which come first)."""
    s = np.r_[np.arange(n_arm, 0, -1), 0, np.arange(1, n_arm + 1)]  # along the strip
    px = np.where(s == 0, -0.5 * h, s * h)
    pz = np.where(np.arange(len(s)) < n_arm, 0.5 * gap, np.where(s == 0, 0.0, -0.5 * gap))
    i, j = np.meshgrid(np.arange(len(s)), np.arange(width + 1), indexing="ij")
    x = np.c_[px[i.ravel()], j.ravel() * h, pz[i.ravel()]]
    v = (i * (width + 1) + j)[:-1, :-1].ravel()
    cells = np.concatenate(
        [np.stack([v, v + width + 1, v + width + 2], 1), np.stack([v, v + width + 2, v + 1], 1)]
    )
    return x, cells, (width + 1) * n_arm


def test_step_limiter_keeps_a_hairpin_fold_from_closing_through_itself():
    """The arms of a hairpin fold lie within 2 exclusion rings of each other, so that barrier
    ignores them; the limiter still must not let the fold close through itself (a limiter that
    skips k-ring pairs returns fraction 1 here, docs/design/contact.md). The full step here
    ends in a flipped fold the oracle does not see; half of it makes the arms coincide. A k-ring
    pair keeps ≥ LOCAL_ETA of its distance along the allowed fraction."""
    x, c, n_upper = hairpin()
    assert count_self_intersections(x, c) == 0
    sc = SelfContact(ON, h=0.1)  # 2 exclusion rings
    assert sc.report(x, c)["n_pairs"] == 0  # the barrier does not see the fold
    dx = np.zeros_like(x)
    dx[:n_upper, 2] = -0.04  # the upper arm through the lower
    assert count_self_intersections(x + 0.5 * dx, c) > 0
    a = sc.max_step_fraction(x, dx, c)
    assert 0 < a <= (1 - LOCAL_ETA) * 0.02 / 0.04 + 1e-12
    for f in np.linspace(0, a, 6):
        assert count_self_intersections(x + f * dx, c) == 0
    y = x.copy()  # full allowed steps, repeated:
    for _ in range(10):  # closer every time, never through
        y = y + sc.max_step_fraction(y, dx, c) * dx
        assert count_self_intersections(y, c) == 0 and y[0, 2] > -0.01


def test_default_barrier_sees_a_fold_two_rings_across():
    """Across a hairpin's bend the arms' first rows are 2 rings apart and 0.4 d̂ from each other
    (d̂ = h/2: only the pairs straight across): the default (1 exclusion ring) barrier acts on
    them, a 2-ring exclusion does not, and neither sees anything on a smooth closed surface
    (test_single_smooth_surface_has_no_contact for 2 rings)."""
    x, c, n_upper = hairpin(n_arm=2)
    width = n_upper // 2 - 1
    first_row = np.arange(n_upper - width - 1, n_upper)  # the upper arm's row at the bend
    default = SelfContact(ContactParams(enabled=True, distance=0.5), h=0.1)
    assert default.params.exclusion_rings == 1
    assert set(first_row) <= set(default.pairs(x, c)["vi"])
    two_rings = SelfContact(ContactParams(enabled=True, distance=0.5, exclusion_rings=2), h=0.1)
    assert not set(first_row) & set(two_rings.pairs(x, c)["vi"])
    for lev in (3, 4):
        y, cy = surface.ellipsoid(lev, (1.0, 0.7, 1.3))
        assert SelfContact(ContactParams(enabled=True)).report(y, cy)["n_pairs"] == 0


def test_a_fold_within_the_exclusion_rings_rests_at_the_fold_barrier():
    """One arm of a hairpin pressed onto the other (p = 2, lower arm fixed): every pair across
    it is within the 2 exclusion rings, so with the fold pairs (default fold_range ε = 0.1) the
    barrier sees it only below ε d̂ (at 0.2 d̂ there is no pair). It rests there, 0 < gap < ε d̂,
    never crossing, with the contact force equal to the applied one (p·A, 1 %). With ε = 0 (the
    step limiter alone) the arm closes onto the other until the oracle counts them touching, as
    a fold 1 ring across does in a level-3 run (docs/design/contact.md)."""
    x, c, n_upper = hairpin(n_arm=1, width=4, gap=0.02)
    sc = SelfContact(ON, h=0.1)
    assert sc.params.fold_range == 0.1 and sc.report(x, c)["n_pairs"] == 0
    m = surface.lumped_masses(x, c)
    F = np.zeros_like(x)
    F[:n_upper, 2] = -2.0 * m[:n_upper]
    y, cut = _press(x, c, sc, F, np.arange(n_upper), steps=150)  # checks the oracle
    rep = sc.report(y, c)
    assert cut > 0 and 0 < rep["min_gap"] < 0.1 * sc.dhat
    assert rep["fold_pair_evaluations"] > 0  # the count a run reports: the fold pairs acted
    assert rep["contact_force"] == pytest.approx(-F[:, 2].sum(), rel=0.01)
    bare = SelfContact(NO_FOLDS, h=0.1)  # no fold pairs
    assert bare.params.fold_range == 0.0
    y, _ = _press(x, c, bare, F, np.arange(n_upper), steps=150, oracle=False)
    assert count_self_intersections(y, c) > 0 and bare.report(y, c)["fold_pair_evaluations"] == 0


def _press(x, c, sc, F, mobile, steps=80, tau=0.2, oracle=True):
    """Explicit mass-scaled gradient steps on P_s − F·x (z components of the mobile vertices),
    cut by max_step_fraction and then by Armijo backtracking (trial fraction at most twice the
    last accepted one); the oracle checks every step (``oracle``)."""
    m = surface.lumped_masses(x, c)
    phi = lambda y: sc.energy(y, c) - np.sum(F * y)
    cut, last = 0, 1.0
    for _ in range(steps):
        g = sc.gradient(x, c) - F
        dx = np.zeros_like(x)
        dx[mobile, 2] = -tau * g[mobile, 2] / m[mobile]
        a = sc.max_step_fraction(x, dx, c)
        cut += a < 1
        a = min(a, 2 * last)
        f0 = phi(x)
        while phi(x + a * dx) > f0 + 1e-4 * a * np.sum(g * dx) and a > 1e-12:  # Armijo
            a *= 0.5
        x, last = x + a * dx, a
        assert not oracle or count_self_intersections(x, c) == 0
    return x, cut


def _balance(p, mu):
    """s* with −μ β'(s*) = p, from the closed form of β' (independent of the module)."""
    return brentq(lambda s: -mu * (-2 * (s - 1) * np.log(s) - (s - 1) ** 2 / s) - p, 1e-6, 1 - 1e-9)


P_APPLIED = 2.0  # s* ≈ 0.4 for μ = 1


def test_pressed_aligned_sheets_never_cross_and_rest_at_the_barrier_balance():
    """Constant pressure p on both sheets towards each other (a step of τ = 0.2 would cross
    them at once). They never intersect and rest flat where −μ β'(d_i/d̂) W = p, d_i the soft
    gap and W = ∂d_i/∂gap (both by brute force over the other sheet's triangles), exchanging
    the force p·A."""
    h, mu = 0.1, 1.0
    x, c, n = two_sheets(6, h, 0.15)
    sc = SelfContact(ON, h=h)
    m = surface.lumped_masses(x, c)
    F = np.zeros_like(x)
    F[:, 2] = P_APPLIED * m * np.r_[np.ones(n), -np.ones(n)]
    x, cut = _press(x, c, sc, F, np.arange(2 * n))
    assert cut > 0
    gap = x[n:, 2].mean() - x[:n, 2].mean()
    # interior vertices (each facing a vertex: 6 tied triangles) are in balance
    pr = sc.pairs(x, c)
    inner = np.flatnonzero(np.all((x[:n, :2] > 1.5 * h) & (x[:n, :2] < 4.5 * h), axis=1))
    up, cu = x[n:], c[len(c) // 2 :] - n
    for k in inner[::4]:
        sg = lambda dz, k=k: soft_gap(distances_to(x, k, up + [0, 0, dz], cu, sc.dhat), sc.dhat)
        W = (sg(1e-7) - sg(-1e-7)) / 2e-7
        assert pr["ds"][np.searchsorted(pr["vi"], k)] == pytest.approx(sg(0.0), rel=1e-12)
        assert -mu * barrier_derivative(np.array([sg(0.0) / sc.dhat]))[0] * W == pytest.approx(
            P_APPLIED, rel=0.01
        )
    assert np.ptp(x[inner, 2]) < 0.01 * gap  # (the rim faces fewer triangles: a wider gap)
    assert sc.report(x, c)["contact_force"] == pytest.approx(P_APPLIED * m[:n].sum(), rel=0.01)


def test_pressed_sheet_on_a_non_matching_wall():
    """A smaller, laterally shifted sheet (non-matching vertices) pressed onto a fixed one:
    no crossing, and the interior gap is the balance gap to within a few per cent."""
    h, mu = 0.1, 1.0
    a_x, a_c = grid(8, h)
    b_x, b_c = grid(5, h)
    b_x = b_x + np.array([2 * h + 0.033, 2 * h + 0.021, 0.15])
    x, c, n = np.vstack([a_x, b_x]), np.vstack([a_c, b_c[:, ::-1] + len(a_x)]), len(a_x)
    sc = SelfContact(ON, h=h)
    m = surface.lumped_masses(x, c)
    F = np.zeros_like(x)
    F[n:, 2] = -P_APPLIED * m[n:]
    x, cut = _press(x, c, sc, F, np.arange(n, len(x)))
    assert cut > 0
    inner = n + np.flatnonzero(
        np.all(
            (b_x[:, :2] > b_x[:, :2].min(0) + 1.5 * h) & (b_x[:, :2] < b_x[:, :2].max(0) - 1.5 * h),
            axis=1,
        )
    )
    gap = x[inner, 2].mean()
    assert gap / sc.dhat == pytest.approx(_balance(P_APPLIED, mu), rel=0.03)
    assert np.ptp(x[inner, 2]) < 0.05 * gap


def test_vertex_near_the_other_sheet_with_a_tilted_normal_is_seen():
    """A vertex 0.002 above a flat sheet, its normal tilted ~35° (the tip of a tilted cone, as a
    sheet pressed on the outer one at (1.6, 0.9)): every triangle within d̂ counts, so its soft
    distance is the soft minimum over all of them. (A side prefilter with a triangle corner as
    foot point would flip the sign by the corner's in-plane offset times the tilt and drop the
    pair: the vertex would walk onto the sheet unseen by the barrier.)"""
    xl, cl = grid(8, 0.1)
    g, h, n0 = 0.002, 0.1, len(xl)
    tip = np.array([0.43, 0.41, g])
    th = np.linspace(0, 2 * np.pi, 7)[:-1]
    ring = tip + h * np.c_[np.cos(th), np.sin(th), 0.75 * np.cos(th) + 0.8]
    fan = np.array([[0, 1 + (k + 1) % 6, 1 + k] for k in range(6)]) + n0
    x, c = np.vstack([xl, tip, ring]), np.vstack([cl, fan])
    om = surface.vertex_normals(x, c)[n0]
    assert om[2] < 0 and 20 < np.degrees(np.arccos(-om[2])) < 50  # faces the sheet, tilted
    sc = SelfContact(ON, h=0.1)
    pr = sc.pairs(x, c)
    P = x[cl]
    q, _ = closest_point_triangle(np.repeat(x[[n0]], len(cl), 0), P[:, 0], P[:, 1], P[:, 2])
    r = x[n0] - q
    d = np.linalg.norm(r, axis=1)
    d = d[d < sc.dhat]
    want = soft_gap(d, sc.dhat)
    k = np.searchsorted(pr["vi"], n0)
    assert pr["vi"][k] == n0 and np.sum(pr["i"] == n0) == len(d)
    assert pr["ds"][k] == pytest.approx(want, rel=1e-12)
    assert sc.report(x, c)["min_gap"] == pytest.approx(g, rel=1e-9)


def test_vertex_at_a_sharp_fold_is_seen_though_its_normal_points_away():
    """The tip p of a hairpin fold (valence 4, half-planes 30° apart) 0.2 d̂ above the edge of
    a flat patch: the fold's lower half faces the patch, but the fan's mean normal ω_p is
    nearly parallel to it and tilted away (ω_p · ν = +0.1). A vertex faces a triangle when some
    triangle of its fan does, so p is seen; with ω_p alone it is not, and such a tip walks onto
    the other sheet unseen (docs/design/contact.md)."""
    h, g, beta, gamma = 0.1, 0.02, np.radians(15), -np.arcsin(0.1)
    xs, cs = grid(8, h)
    xs -= np.array([0.4, 0.8, 0.0])  # x ∈ [−0.4, 0.4], y ∈ [−0.8, 0]
    rot = np.array(
        [[1, 0, 0], [0, np.cos(gamma), -np.sin(gamma)], [0, np.sin(gamma), np.cos(gamma)]]
    )
    u_low, u_up = (
        np.array([0, np.cos(beta), -np.sin(beta)]),
        np.array([0, np.cos(beta), np.sin(beta)]),
    )
    tip = np.array([0.0, 0.0, g])
    fold = tip + h * np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0], u_low, u_up]) @ rot.T
    n0 = len(xs)
    fan = n0 + np.array([[0, 3, 1], [0, 2, 3], [0, 4, 2], [0, 1, 4]])
    x, c = np.vstack([xs, fold]), np.vstack([cs, fan])
    assert count_self_intersections(x, c) == 0
    nu = surface.face_area_vectors(x, fan)
    assert np.all(nu[:2, 2] < 0) and np.all(nu[2:, 2] > 0)  # lower half faces the patch
    assert surface.vertex_normals(x, c)[n0] @ [0, 0, 1] == pytest.approx(0.1)
    sc = SelfContact(ON, h=h)
    pr = sc.pairs(x, c)
    assert n0 in pr["vi"]
    d = distances_to(x, n0, xs, cs, sc.dhat)
    assert d.min() == pytest.approx(g) and len(d) == np.sum(pr["i"] == n0)
    assert pr["ds"][np.searchsorted(pr["vi"], n0)] == pytest.approx(soft_gap(d, sc.dhat), rel=1e-12)


def test_the_facing_bound_drops_only_pairs_the_fan_test_drops(monkeypatch):
    """``pairs`` first drops vertex–triangle candidates whose bound ω_i·ν_T − max_f |ν_f − ω_i|
    is positive, then tests each fan. On a crumpled pancake (two faces within d̂, vertices
    jittered by a fifth of an edge: folds everywhere) every array equals that of the fan test
    alone (the bound switched off by an infinite margin)."""
    import fenics_membrane.model.contact as contact

    x, c = surface.icosphere(3)
    h = surface.edge_lengths(x, c).mean()
    x = x * np.array([1.0, 1.0, 0.05]) + 0.2 * h * np.random.default_rng(5).uniform(-1, 1, x.shape)
    with_bound = SelfContact(ON, h=h).pairs(x, c)
    monkeypatch.setattr(contact, "FACING_MARGIN", np.inf)
    fan_only = SelfContact(ON, h=h).pairs(x, c)
    assert len(with_bound["vi"]) > 100
    for k in ("i", "t", "d", "lam", "w", "vi", "ds"):
        assert np.array_equal(with_bound[k], fan_only[k]), k


def test_contact_energy_is_continuous_where_the_closest_point_turns_sideways():
    """A vertex beside a sheet's border edge (closest point on the edge, r = x_i − p with an
    in-plane part) whose normal tilts through r ⊥ ω_i: P_s must not jump there. (A side test
    (r·ν_T)(r·ω_i) < 0 on the pairs switched the pair off at that tilt: +30 % of P_s for a
    10⁻⁹ change of the tilt; at level-3 (1.6, 0.9) the flow pressed into such a jump and froze.)"""
    from scipy.optimize import brentq

    xl, cl = grid(8, 0.1)
    n0, tip = len(xl), np.array([0.81, 0.4, 0.004])  # 0.01 beside the edge x = 0.8
    th = np.linspace(0, 2 * np.pi, 7)[:-1]
    c = np.vstack([cl, np.array([[0, 1 + (k + 1) % 6, 1 + k] for k in range(6)]) + len(xl)])
    shape = lambda k: np.vstack(
        [xl, tip, tip + 0.05 * np.c_[np.cos(th), np.sin(th), k * np.cos(th) + 0.8]]
    )
    sideways = lambda k: (tip - np.array([0.8, 0.4, 0.0])) @ surface.vertex_normals(shape(k), c)[n0]
    k0 = brentq(sideways, -0.7, 0.7, xtol=1e-14)  # r ⊥ ω_i at this tilt
    sc = SelfContact(ON, h=0.1)
    e = [sc.energy(shape(k0 + s), c) for s in (-1e-9, 1e-9)]
    assert e[0] > 0 and abs(e[1] - e[0]) < 1e-6 * e[0], e


def _wall_under_a_crease(tilt):
    """The top edge a of a small wall (along y, through the origin, the wall hanging below it)
    0.01 under the crease edge b of a sheet, crossing at 45° in plan; the wall is tilted about a
    by ``tilt``. Both closest points are interior, so r = c_a − c_b is vertical, and the wall's
    edge normal is horizontal at tilt 0: r ⊥ n_a there, with the sheets still facing."""
    wall = np.array([[0, -0.1, 0], [0, 0.1, 0], [0, -0.1, -0.1], [0, 0.1, -0.1]], float)
    R = np.array([[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]])
    t, s = np.array([1, 1, 0]) / np.sqrt(2), np.array([-1, 1, 0]) / np.sqrt(2)
    z = np.array([0, 0, 0.01])
    sheet = np.array(
        [z - 0.1 * t, z + 0.1 * t, z + 0.06 * s + [0, 0, 0.07], z - 0.06 * s + [0, 0, 0.04]]
    )
    return np.vstack([wall @ R.T, sheet]), np.array([[0, 2, 1], [1, 2, 3], [6, 5, 4], [7, 4, 5]])


def test_edge_edge_term_is_continuous_where_the_gap_turns_perpendicular_to_an_edge_normal():
    """The edge–edge term must not jump where r ⊥ n_a (a side test (r·n_b)(r·n_a) < 0 on the
    pairs switched the only pair off there: P from 3.4e-7 to 0 across a 1e-9 change of tilt,
    the jump already removed from the vertex–triangle pairs)."""
    edge_normal = lambda tilt: surface.vertex_normals(*_wall_under_a_crease(tilt))[[0, 1]].sum(0)
    tilt0 = brentq(lambda tilt: edge_normal(tilt)[2], -0.5, 0.5, xtol=1e-15)
    sc = SelfContact(ON, h=0.02)
    e = []
    for tilt in (tilt0 - 1e-9, tilt0 + 1e-9):
        x, c = _wall_under_a_crease(tilt)
        assert count_self_intersections(x, c) == 0 and sc.pairs(x, c)["ee"][
            "d"
        ].min() == pytest.approx(0.01)
        e.append(sc.energy(x, c))
    assert e[0] > 0 and abs(e[1] - e[0]) < 1e-6 * e[0], e


def _brute_force_clearance(sc, x, c, reach, below):
    """min(reach, min d/d̂) over every vertex–triangle and edge–edge pair beyond the k rings with
    facing margin below ``below`` (min over the vertex's triangles of ν_f·ν_T; (ω_a₀ + ω_a₁)·
    (ω_b₀ + ω_b₁)/4), written out without any search or prefilter (``clearance``'s reference)."""
    n = len(x)
    _, keys = sc._setup(x, c)
    fa = surface.face_area_vectors(x, c)
    nu = fa / np.linalg.norm(fa, axis=1)[:, None]
    om = surface.vertex_normals(x, c)
    i, t = np.divmod(np.arange(n * len(c)), len(c))
    keep = ~sc.excluded(i, c[t], n, keys)
    i, t = i[keep], t[keep]
    at = (c[None] == np.arange(n)[:, None, None]).any(2)  # (n, T): triangle at vertex
    fan = np.full((n, at.sum(1).max()), -1)
    for k in range(n):
        fan[k, : at[k].sum()] = np.flatnonzero(at[k])
    dots = np.einsum("pfd,pd->pf", nu[fan[i]], nu[t])
    margin = np.where(fan[i] >= 0, dots, np.inf).min(1)
    i, t = i[margin < below], t[margin < below]
    q, _ = closest_point_triangle(x[i], x[c[t, 0]], x[c[t, 1]], x[c[t, 2]])
    d = [np.linalg.norm(x[i] - q, axis=1)]
    e = surface.unique_edges(c)
    ia, ib = np.triu_indices(len(e), 1)
    ea, eb = e[ia], e[ib]
    w = om[e[:, 0]] + om[e[:, 1]]
    keep = ~(ea[:, :, None] == eb[:, None, :]).any((1, 2))
    keep &= ~(sc.excluded(ea[:, 0], eb, n, keys) | sc.excluded(ea[:, 1], eb, n, keys))
    keep &= np.einsum("ij,ij->i", w[ia], w[ib]) / 4 < below
    ea, eb = ea[keep], eb[keep]
    d.append(segment_segment_distance(x[ea[:, 0]], x[ea[:, 1]], x[eb[:, 0]], x[eb[:, 1]]))
    return min(reach, np.concatenate(d).min(initial=np.inf) / sc.dhat)


def _two_spheres(gap):
    """Two level-2 spheres of radius 0.3, ``gap`` apart along x."""
    x, c = surface.icosphere(2)
    x = 0.3 * x
    return np.vstack([x, x + [0.6 + gap, 0, 0]]), np.vstack([c, c + len(x)])


@pytest.mark.parametrize(
    "make",
    [
        lambda: (*_two_spheres(0.12), 0.3),
        lambda: (*_two_spheres(0.3), 0.3),
        lambda: (*_sheets_perturbed()[:2], 0.5),
        lambda: (*_crossed_ridges(0.03)[:2], 0.15),
        lambda: (*_closing_fold()[:2], 0.15),
    ],
    ids=["spheres-near", "spheres-far", "facing-sheets", "crossed-ridges", "closing-fold"],
)
def test_clearance_is_the_smallest_distance_of_the_pairs_that_might_face(make):
    """``clearance`` equals the brute-force minimum over every pair (no search, no prefilter) on
    sheets near, far (capped at ρ), crossed and folded within the exclusion rings, and is at
    most the probe's smallest gap wherever that finds a pair (it sees every pair the probe
    sees), and > 1 only where the probe finds none."""
    x, c, below = make()
    sc = SelfContact(NO_FOLDS, h=0.1)
    for reach in (2.0, 3.0):
        got = sc.clearance(x, c, reach, below)
        assert got == pytest.approx(_brute_force_clearance(sc, x, c, reach, below), rel=1e-12)
        gap = sc.smallest_gap(x, c)
        assert (gap == np.inf) if got > 1 else (gap < 1 or got == pytest.approx(1.0))


def test_clearance_of_two_spheres_lies_between_their_gap_and_a_sampled_distance():
    """Two inscribed polyhedra of spheres a gap g apart: their distance is ≥ g (each lies inside
    its sphere) and ≤ the smallest distance between points sampled on their near triangles; one
    sphere alone (no pair faces another) gives the cap ρ."""
    g = 0.12
    x, c = _two_spheres(g)
    sc = SelfContact(NO_FOLDS, h=0.1)
    s = 4  # samples per edge
    bary = np.array([(i, j, s - i - j) for i in range(s + 1) for j in range(s + 1 - i)]) / s
    half = len(c) // 2
    pts = [np.einsum("kj,tjd->tkd", bary, x[cc]).reshape(-1, 3) for cc in (c[:half], c[half:])]
    sampled = cKDTree(pts[1]).query(pts[0])[0].min()
    got = sc.clearance(x, c, 3.0, 0.15) * sc.dhat
    assert g - 1e-12 <= got <= sampled + 1e-12 and sampled - g < 0.02
    one, c1 = surface.icosphere(2)
    assert sc.clearance(0.3 * one, c1, 3.0, 0.15) == 3.0
