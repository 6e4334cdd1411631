"""Azimuthal mode numbers of vertex fields (analysis.modes) against fields of known m."""

import numpy as np
import pytest

from fenics_membrane.analysis.modes import (
    azimuthal_coordinates,
    azimuthal_mode,
    ring_spectrum,
)
from fenics_membrane.geometry.slice import revolve_profile_even
from fenics_membrane.geometry.surface import ellipsoid, icosphere
from tests.analysis.test_measures import bulb_profile, rotation


def even_bulb(C, h):
    """The bulb of test_measures (sphere, neck torus about C, inner bud) meshed with edges ≈ h.

    Returns x, cells and the neck (radius, height): the torus' point nearest the axis.
    """
    P, _, par = bulb_profile(C, 0.0, h=h / 10)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    x, cells = revolve_profile_even(s, P[:, 0], P[:, 1], h)
    return x, cells, (C[0] - par["rho"], C[1])


@pytest.mark.parametrize("n", [1, 2, 3, 6, 11, 12, 17, 30])
def test_a_ring_of_n_equal_spaced_vertices_resolves_m_up_to_n_minus_1_over_2(n):
    """μ_r = (n − 1)//2 (capped at max_mode = 8), and a field cos(μ_r φ) on it is all in μ_r:
    its 2μ_r + 1 functions are orthonormal on the ring, the next degree's are not independent."""
    phi = 2 * np.pi * np.arange(n) / n + 0.1
    mass = np.full(n, 0.3)
    mu, power = ring_spectrum(np.cos((n - 1) // 2 * phi), phi, mass, max_mode=8)
    assert mu == min((n - 1) // 2, 8)
    if mu == (n - 1) // 2:
        assert power[mu] == pytest.approx(np.sum(mass * np.cos(mu * phi) ** 2), rel=1e-12)
        assert power.sum() == pytest.approx(power[mu], rel=1e-12)


@pytest.mark.parametrize("m", [0, 1, 2, 3, 4, 5, 6])
def test_cos_m_phi_on_an_icosphere_is_mode_m(m):
    """ψ = cos(mφ + 0.3) about a tilted axis, full amplitude up to the poles (where the rings are
    too small to resolve m, and are counted only for the m they resolve): mode m, purity > 0.98
    (m = 0 with 0.5 z added, which is not constant on a ring)."""
    x, cells = icosphere(4)
    axis = np.array([0.3, -0.2, 0.93])
    _, z, phi = azimuthal_coordinates(x, axis)
    psi = np.cos(m * phi + 0.3) + (0.5 * z if m == 0 else 0.0)
    mode = azimuthal_mode(psi, x, cells, axis=axis)
    assert mode.m == m
    assert mode.purity > 0.98


@pytest.mark.parametrize("m", [0, 1, 2, 3, 5])
def test_a_field_of_one_azimuthal_mode_is_found_with_high_purity(m):
    """ψ = sin^m θ cos(mφ + 0.3) (the azimuthal part of Y_l^m) has mode number m."""
    x, cells = icosphere(4)
    axis = np.array([0.3, -0.2, 0.93])
    rho, z, phi = azimuthal_coordinates(x, axis)
    psi = rho**m * np.cos(m * phi + 0.3) + (0.5 * z if m == 0 else 0.0)
    mode = azimuthal_mode(psi, x, cells, axis=axis)
    assert mode.m == m
    assert mode.purity > 0.95


def test_a_mixture_is_labelled_by_its_stronger_mode_with_lower_purity():
    """ψ = 2 cos 2φ + cos 3φ on the equator band: m = 2, share 4/5 of the power."""
    x, cells = icosphere(4)
    axis = np.array([0.0, 0.0, 1.0])
    rho, _, phi = azimuthal_coordinates(x, axis)
    psi = rho**2 * (2 * np.cos(2 * phi) + np.cos(3 * phi) * rho)
    mode = azimuthal_mode(psi, x, cells, axis=axis)
    assert mode.m == 2
    assert 0.55 < mode.purity < 0.95


def test_the_default_axis_of_a_prolate_spheroid_is_its_long_axis():
    """Without an axis, the spheroid's isolated principal axis is used: cos φ about z is m = 1."""
    x, cells = ellipsoid(3, axes=(0.7, 0.7, 1.4))
    rho, _, phi = azimuthal_coordinates(x, [0.0, 0.0, 1.0])
    mode = azimuthal_mode(rho * np.cos(phi), x, cells)
    assert mode.m == 1
    assert mode.purity > 0.9


def test_a_mode_localised_in_a_narrow_neck_is_labelled_by_the_neck():
    """ψ = cos 5φ · exp(−d²/w²) (d the distance to the neck, w = 0.08) plus a weak tilt
    0.02 ρ cos φ everywhere, on the bulb with a neck of radius 0.088 meshed with edges ≈ 0.05,
    one vertex row per ring: the neck's rows have 11–13 vertices (resolving m ≤ 5–6) and hold
    94 % of the power, so the mode is m = 5 (purity > 0.9).

    The labeller that left out every ring of fewer than 2·8 + 2 = 18 vertices said m = 1
    (purity 1.00): without the neck, only the tilt was left. The neck of a converged invaginated
    state is such a set of short rows (6–14 vertices at levels 3–4)."""
    h = 0.05
    x, cells, (r_neck, z_neck) = even_bulb((0.35, 0.65), h)
    rho, z, phi = azimuthal_coordinates(x, [0.0, 0.0, 1.0])
    d = np.hypot(rho - r_neck, z - z_neck)
    neck = np.exp(-((d / 0.08) ** 2))
    psi = np.cos(5 * phi) * neck + 0.02 * rho * np.cos(phi)
    in_neck = neck > 0.1
    assert np.all(rho[in_neck] < 18 * h / (2 * np.pi))  # every neck row is shorter than 18
    mode = azimuthal_mode(psi, x, cells, axis=[0.0, 0.0, 1.0], ring_width=h / 2)
    assert mode.m == 5
    assert mode.purity > 0.9


def test_a_ring_never_votes_for_an_m_it_cannot_resolve():
    """On one row of 6 vertices cos φ and cos 5φ take the same values (5 = 6 − 1); the row
    resolves m ≤ 2, so a field cos mφ on the two 6-vertex rows of a thin neck (and 0 elsewhere)
    is m = 1 for m = 1 and 5 with one row per ring. Both rows in one ring (the default width)
    give 12 distinct angles (the rows are staggered by half a step), which resolve m ≤ 5: there
    cos 5φ is m = 5. (Polar bands without this rule called the level-3 growth bifurcation's
    mode m = 5: its neck is a 6-vertex row, and every ring that resolves m = 5 shows m = 1.)"""
    h = 0.05
    x, cells, (_, z_neck) = even_bulb((0.26, 0.74), h)
    rho, z, phi = azimuthal_coordinates(x, [0.0, 0.0, 1.0])
    six = (rho < 6.5 * h / (2 * np.pi)) & (np.abs(z - z_neck) < 0.2)
    assert six.sum() == 12 and len(np.unique(np.round(z[six], 6))) == 2
    for m in (1, 5):
        row = azimuthal_mode(np.cos(m * phi) * six, x, cells, axis=[0, 0, 1.0], ring_width=h / 2)
        assert (row.m, row.purity) == (1, pytest.approx(1.0))
        both = azimuthal_mode(np.cos(m * phi) * six, x, cells, axis=[0, 0, 1.0])
        assert both.m == m and both.purity > 0.95


@pytest.mark.parametrize("m", [2, 3])
def test_an_m_field_on_an_invaginated_state_is_found_about_its_own_axis(m):
    """ψ = cos(mφ + 0.4)·(1 + z)/2 on the rotated bulb (sphere, neck, bud; an axisymmetric
    invaginated state of the confined problem): the default axis (the contact vector, pointing
    to the mouth) finds mode m with purity > 0.95 (m = 2 squeezes a round neck)."""
    x, cells, _ = even_bulb((0.4, 0.6), 0.06)
    R = rotation([1.0, 2.0, 0.5], 1.1)
    _, z, phi = azimuthal_coordinates(x, [0.0, 0.0, 1.0])
    psi = np.cos(m * phi + 0.4) * (1 + z) / 2
    mode = azimuthal_mode(psi, x @ R.T, cells)
    assert mode.m == m
    assert mode.purity > 0.95
