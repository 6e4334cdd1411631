"""Error indicators and the equidistributing size field (fenics_membrane.analysis.indicator).

References: the discrete energy E_h = ½ Σ|y|²/m (model.hessian.bending_energy, independent code),
the sphere (κ constant: ∇κ = 0), and the equidistribution condition h⁴s = const (the
size field's definition, checked against its own budget and grading limits).
"""

import math

import numpy as np
import pytest

from fenics_membrane.analysis import indicator as ind
from fenics_membrane.geometry import surface
from fenics_membrane.geometry.remesh import refine_uniform
from fenics_membrane.model.hessian import bending_energy


def test_triangle_energies_sum_to_the_discrete_bending_energy():
    x, cells = surface.ellipsoid(2, (1.0, 0.8, 1.4))
    assert ind.triangle_energy(x, cells).sum() == pytest.approx(bending_energy(x, cells), 1e-12)


def test_two_level_shares_sum_to_the_energy_change_of_the_refinement():
    x, cells = surface.ellipsoid(2, (1.0, 0.8, 1.4))
    xf, cf = refine_uniform(x, cells, 1)
    eta = ind.two_level_shares(x, cells, xf, cf)
    want = bending_energy(x, cells) - bending_energy(xf, cf)
    assert eta.sum() == pytest.approx(want, rel=1e-10)
    # local: moving fine vertices of one child changes only its parent's share
    moved = xf.copy()
    moved[cf[5]] *= 1.01
    diff = np.flatnonzero(np.abs(ind.two_level_shares(x, cells, moved, cf) - eta) > 1e-14)
    assert 5 in diff and len(diff) < 20


@pytest.mark.parametrize("radius", [1.0, 2.0])
def test_the_curvature_gradient_of_a_sphere_is_that_of_its_turning_normal(radius):
    # κ = 2ν/R on a sphere: |∇κ|² = 4|∇ν|²/R² = 8/R⁴, |κ|² = 4/R² (analytic)
    x, cells = surface.icosphere(4)
    g2, k2 = ind.curvature_gradient(radius * x, cells)
    area = surface.face_areas(x, cells)
    assert np.average(g2, weights=area) == pytest.approx(8 / radius**4, rel=0.05)
    assert np.average(k2, weights=area) == pytest.approx(4 / radius**2, rel=1e-3)


def test_the_size_field_equidistributes_at_the_vertex_budget():
    x, cells = surface.ellipsoid(3, (1.0, 1.0, 2.0))
    s = ind.vertex_density(x, cells, ind.curvature_density(x, cells))
    h = ind.size_field(x, cells, s, 2000, h_max=10.0, grading=10.0, floor=0.0)
    m = surface.lumped_masses(x, cells)
    assert ind.VERTICES_PER_AREA * np.sum(m / h**2) == pytest.approx(2000, rel=1e-6)
    assert np.ptp(np.log(h**4 * s)) < 1e-9  # h⁴ s constant: the error per triangle is equal
    graded = ind.size_field(x, cells, s, 2000, h_max=0.2, grading=1.2)
    a, b = surface.unique_edges(cells).T
    assert graded.max() <= 0.2 + 1e-12
    assert np.all(graded[a] <= 1.2 * graded[b] * (1 + 1e-9))
    assert ind.VERTICES_PER_AREA * np.sum(m / graded**2) == pytest.approx(2000, rel=0.02)


def test_nearest_size_reads_the_target_of_the_nearest_point():
    pts = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    size = ind.nearest_size(pts, np.array([0.1, 0.5]))
    assert list(size(np.array([[0.2, 0, 0], [0.9, 0.1, 0]]))) == [0.1, 0.5]
    assert math.isclose(ind.VERTICES_PER_AREA, 2 / math.sqrt(3))
