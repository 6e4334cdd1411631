"""Azimuthal mode number of a normal displacement field about a symmetry axis.

A vertex field ψ (N,) on a surface that is axisymmetric about the unit axis ê through c is
split into rings: vertices binned by their meridional coordinates (ρ, z), ρ the distance to
the axis, z the height along it, in square cells of side ``ring_width``. On each ring r (n_r
vertices, masses m_k, azimuths φ_k, M_r = Σ_k m_k) the trigonometric polynomial of degree μ

    f(φ) = c_0 + Σ_{j=1…μ} √2 (c_j cos jφ + s_j sin jφ)

is fitted to ψ by mass-weighted least squares. The ring *resolves* μ when the Gram matrix
G = Σ_k m_k F_k F_kᵀ / M_r (F_k the 2μ + 1 functions at φ_k) has its smallest eigenvalue
≥ ``RESOLVE_TOL`` (G = I on n_r ≥ 2μ + 1 equally spaced vertices of equal mass, singular on
fewer): a ring of n equally spaced vertices resolves μ_r = (n − 1)//2, a pole vertex only
m = 0; above μ_r, m and its aliases (n − m, n + m, …) take the same values on the ring. The
fit of degree μ_r gives the ring's power P_{m,r} = M_r (c_m² + s_m²) for m ≤ μ_r (M_r c_0² for
m = 0) and none above. The share of m is

    S_m = Σ_{r: μ_r ≥ m} P_{m,r} / Σ_{r: μ_r ≥ m} Σ_{j ≤ μ_r} P_{j,r},

its power among the rings that could carry it. The mode number is the m with the largest
S_m, among those whose resolving rings hold at least ``MIN_RESOLVED_SHARE`` of the field's
power, and S_m is its purity (1 for a pure mode; low where the state is not axisymmetric or
the mode not azimuthally pure). Labels the stability eigenvectors (docs/method.md §9.2) and the
continuation's critical modes; why: docs/design/analysis.md#azimuthal-mode-numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.surface import lumped_masses
from .measures import slice_frame, symmetry_axis

RESOLVE_TOL = 0.25  # smallest Gram eigenvalue of a ring's functions up to degree μ to resolve μ
MIN_RESOLVED_SHARE = 0.25  # a label m needs this share of the power on rings resolving m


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


def ring_index(rho, z, ring_width: float) -> np.ndarray:
    """Ring (N,) of each vertex, 0 … R − 1: its (ρ, z) cell of side ``ring_width``."""
    cell = np.floor(np.column_stack([rho, z]) / ring_width).astype(np.int64)
    return np.unique(cell, axis=0, return_inverse=True)[1].ravel()


def trig_basis(phi, max_mode: int) -> np.ndarray:
    """(N, 2·max_mode + 1) functions 1, √2 cos φ, √2 sin φ, …, √2 sin(max_mode·φ) at phi (N,)."""
    j = np.arange(1, max_mode + 1)
    cs = np.sqrt(2.0) * np.stack([np.cos(np.outer(phi, j)), np.sin(np.outer(phi, j))], axis=2)
    return np.hstack([np.ones((len(phi), 1)), cs.reshape(len(phi), -1)])


def ring_spectrum(psi, phi, mass, max_mode: int = 8) -> tuple[int, np.ndarray]:
    """Resolved degree μ_r and power P_{m,r} (max_mode + 1,) of one ring (module docstring).

    Args: psi, phi, mass (n,): the field, the azimuths (rad) and the masses of its vertices.
    P_{m,r} = 0 for m > μ_r.
    """
    total = mass.sum()
    F = trig_basis(phi, max_mode)
    G = F.T @ (mass[:, None] * F) / total
    mu = 0
    while mu < max_mode and np.linalg.eigvalsh(G[: 2 * mu + 3, : 2 * mu + 3])[0] >= RESOLVE_TOL:
        mu += 1
    n = 2 * mu + 1
    c = np.linalg.solve(G[:n, :n], F[:, :n].T @ (mass * psi) / total)
    power = np.zeros(max_mode + 1)
    power[0] = c[0] ** 2
    power[1 : mu + 1] = c[1::2] ** 2 + c[2::2] ** 2
    return mu, total * power


def azimuthal_power(
    psi, x, cells, axis, ring_width: float, max_mode: int = 8, center=(0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """(P_m, E_m) (max_mode + 1,) each: the power of m and of all m' on the rings resolving m.

    S_m = P_m / E_m is the share of the module docstring; E_0 is the field's whole resolved
    power.
    """
    psi, mass = np.asarray(psi, float), lumped_masses(x, cells)
    rho, z, phi = azimuthal_coordinates(x, axis, center)
    ring = ring_index(rho, z, ring_width)
    power, carried = np.zeros(max_mode + 1), np.zeros(max_mode + 1)
    for k in np.split(np.argsort(ring, kind="stable"), np.cumsum(np.bincount(ring))[:-1]):
        mu, p = ring_spectrum(psi[k], phi[k], mass[k], max_mode)
        power += p
        carried[: mu + 1] += p.sum()
    return power, carried


def azimuthal_mode(
    psi,
    x,
    cells,
    axis=None,
    ring_width: float | None = None,
    max_mode: int = 8,
    center=(0.0, 0.0, 0.0),
) -> AzimuthalMode:
    """The dominant m of psi (N,) about ``axis`` through ``center`` (default: the symmetry axis).

    ``axis`` defaults to ``measures.symmetry_axis``; ``ring_width`` to three mean edge lengths,
    so that a ring holds two to three rows of vertices of a roughly uniform mesh.
    """
    x = np.asarray(x, float)
    if axis is None:
        axis = symmetry_axis(x, cells)[0]
    if ring_width is None:
        edges = x[cells] - x[np.roll(cells, 1, axis=1)]
        ring_width = 3.0 * float(np.linalg.norm(edges, axis=2).mean())
    power, carried = azimuthal_power(psi, x, cells, axis, ring_width, max_mode, center)
    if not carried[0] > 0:
        return AzimuthalMode(0, 0.0)
    share = np.where(carried >= MIN_RESOLVED_SHARE * carried[0], power, 0.0) / np.maximum(
        carried, np.finfo(float).tiny
    )
    m = int(np.argmax(share))
    return AzimuthalMode(m, float(share[m]))
