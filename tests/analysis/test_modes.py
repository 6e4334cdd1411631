"""Azimuthal mode numbers of vertex fields (analysis.modes) against fields of known m."""

import numpy as np
import pytest

from fenics_membrane.analysis.modes import azimuthal_coordinates, azimuthal_mode
from fenics_membrane.geometry.surface import ellipsoid, icosphere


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
