"""Azimuthal mode number of a normal displacement field about a symmetry axis.

A vertex field ψ (N,) on a surface that is axisymmetric about the unit axis ê through c is
split into rings: vertices binned by their meridional coordinates (ρ, z), ρ the distance to
the axis, z the height along it, in square cells of side ``ring_width``. On each ring the
mass-weighted Fourier coefficients

    ψ̂_m = Σ_k m_k ψ_k e^{−i m φ_k} / Σ_k m_k,        φ_k the azimuth of vertex k,

give the power P_m = Σ_rings (Σ_k m_k) |ψ̂_m|² (m ≥ 1 counted twice, cos and sin); a ring
with fewer than 2·``max_mode`` + 2 vertices cannot tell m from its aliases and is left out
(near the axis, where the field's mass is small). The mode
number is the m with the largest share of Σ_m P_m over m = 0 … ``max_mode``, and that share
is its purity (1 for a pure mode; low where the state is not axisymmetric or the mode is not
azimuthally pure). Used to label the eigenvectors of the stability analysis (docs/method.md §9.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.surface import lumped_masses
from .measures import slice_frame, symmetry_axis


@dataclass(frozen=True)
class AzimuthalMode:
    """The dominant azimuthal mode number m of a field and its share of the power."""

    m: int
    purity: float

    def to_json(self) -> dict:
        """{m, purity} for summary.json."""
        return {"m": self.m, "purity": round(self.purity, 4)}


def azimuthal_coordinates(x, axis, center=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, ...]:
    """(ρ, z, φ) (N,) each: distance to the axis, height along it, azimuth about it."""
    e, u, w = slice_frame(axis)
    d = np.asarray(x, float) - np.asarray(center, float)
    z = d @ e
    a, b = d @ u, d @ w
    return np.hypot(a, b), z, np.arctan2(b, a)


def azimuthal_power(psi, x, cells, axis, ring_width: float, max_mode: int = 8) -> np.ndarray:
    """P_m (max_mode + 1,) of the vertex field psi (N,), the rings of the module docstring."""
    psi = np.asarray(psi, float)
    mass = lumped_masses(x, cells)
    rho, z, phi = azimuthal_coordinates(x, axis)
    ring = np.floor(rho / ring_width).astype(np.int64) * 1_000_003 + np.floor(
        z / ring_width
    ).astype(np.int64)
    _, ring = np.unique(ring, return_inverse=True)
    ms = np.arange(max_mode + 1)
    waves = np.exp(-1j * np.outer(phi, ms)) * (mass * psi)[:, None]  # (N, M)
    coeff = np.zeros((ring.max() + 1, len(ms)), complex)
    np.add.at(coeff, ring, waves)
    ring_mass = np.bincount(ring, weights=mass)
    resolved = np.bincount(ring) >= 2 * max_mode + 2
    power = (np.abs(coeff[resolved]) ** 2 / ring_mass[resolved, None]).sum(axis=0)
    power[1:] *= 2.0
    return power


def azimuthal_mode(
    psi, x, cells, axis=None, ring_width: float | None = None, max_mode: int = 8
) -> AzimuthalMode:
    """The dominant m of psi (N,) about ``axis`` (default ``measures.symmetry_axis``).

    ``ring_width`` defaults to three mean edge lengths, so that a ring holds two to three
    rows of vertices of a roughly uniform mesh.
    """
    x = np.asarray(x, float)
    if axis is None:
        axis = symmetry_axis(x, cells)[0]
    if ring_width is None:
        edges = x[cells] - x[np.roll(cells, 1, axis=1)]
        ring_width = 3.0 * float(np.linalg.norm(edges, axis=2).mean())
    power = azimuthal_power(psi, x, cells, axis, ring_width, max_mode)
    total = power.sum()
    if not total > 0:
        return AzimuthalMode(0, 0.0)
    m = int(np.argmax(power))
    return AzimuthalMode(m, float(power[m] / total))
