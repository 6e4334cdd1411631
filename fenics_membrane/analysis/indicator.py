"""Where the bending energy's discretisation error sits: indicators per triangle, a size field.

The discrete energy E_h = ½ Σ_k |y_k|²/m_k (y = ∇A^h, m the lumped masses) is split over the
triangles, e_T = Σ_{k∈T} (½|y_k|²/m_k)·(|T|/3)/m_k, so Σ_T e_T = E_h. Two indicators:

* ``two_level_shares``: η_T = e_T(h) − Σ_{children} e_T'(h/2) of a mesh and its relaxed 1-to-4
  refinement; Σ_T η_T = E_h − E_{h/2}, the two-level difference (``accuracy``) itself.
* ``curvature_indicator``: one mesh, η_T = c h_T² |T| (|∇κ|²_T + β |κ|⁴_T), κ = y/m the lumped
  curvature vector (|κ| = 2|H|) and ∇κ the gradient of its P1 interpolant on T; c, β are
  calibrated against the two-level shares (docs/design/adaptivity.md).

``size_field`` equidistributes an O(h²) indicator at a vertex budget:
h_k ∝ (η/h⁴)_k^(−1/4) (derivation in docs/design/adaptivity.md).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import surface

#: calibrated weight β of |κ|⁴ against |∇κ|² in ``curvature_indicator``
CURVATURE_WEIGHT = 0.05
#: calibrated constant c of ``curvature_indicator`` (its sum against E_h − E_{h/2})
INDICATOR_SCALE = 0.03
#: vertices per unit area of an equilateral mesh of edge h: 2/(√3 h²)
VERTICES_PER_AREA = 2.0 / math.sqrt(3.0)


def vertex_energy(x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(N,) e_k = ½|y_k|²/m_k, the vertex shares of E_h (units κ; Σ_k e_k = E_h)."""
    y, m = surface.area_gradient(x, cells), surface.lumped_masses(x, cells)
    return 0.5 * np.sum(y**2, 1) / m


def triangle_energy(x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(T,) e_T = Σ_{k∈T} e_k·(|T|/3)/m_k: each vertex share split by area (Σ_T e_T = E_h)."""
    e, m = vertex_energy(x, cells), surface.lumped_masses(x, cells)
    area = surface.face_areas(x, cells)
    return (e / m)[cells].sum(1) * area / 3.0


def two_level_shares(x_c, cells_c, x_f, cells_f) -> np.ndarray:
    """(T,) η_T = e_T(coarse) − Σ of its four children's e_T (fine); Σ η_T = E_h − E_{h/2}.

    ``cells_f`` (4T,3) in ``surface.refine_midpoint``'s order: child j of triangle t is
    j·T + t (``geometry.remesh.refine_uniform`` keeps it; the fine positions x_f may be relaxed).
    """
    n = len(cells_c)
    if len(cells_f) != 4 * n:
        raise ValueError(f"the fine mesh has {len(cells_f)} triangles, not 4 × {n}")
    fine = triangle_energy(x_f, cells_f).reshape(4, n).sum(0)
    return triangle_energy(x_c, cells_c) - fine


def curvature_gradient(x: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((T,) |∇κ|²_T, (T,) |κ|²_T): the P1 κ = y/m's surface gradient and mean square on T.

    ∇κ^α = Σ_i κ_i^α ∇φ_i, ∇φ_i = ν × e_i/(2|T|) (e_i the edge opposite corner i, ν the unit
    normal); units 1/R⁴ and 1/R².
    """
    kappa = surface.area_gradient(x, cells) / surface.lumped_masses(x, cells)[:, None]
    p = x[cells]
    fa = surface.face_area_vectors(x, cells)
    twice = 2.0 * np.linalg.norm(fa, axis=1)
    nu = fa / (0.5 * twice)[:, None]
    grad = np.zeros((len(cells), 3, 3))  # [T, component α, direction]
    for i in range(3):
        e = p[:, (i + 2) % 3] - p[:, (i + 1) % 3]
        dphi = np.cross(nu, e) / twice[:, None]
        grad += kappa[cells[:, i]][:, :, None] * dphi[:, None, :]
    k2 = np.mean(np.sum(kappa[cells] ** 2, 2), 1)
    return np.sum(grad**2, axis=(1, 2)), k2


def curvature_density(x, cells, weight: float = CURVATURE_WEIGHT) -> np.ndarray:
    """(T,) s_T = |∇κ|²_T + β|κ|⁴_T (1/R⁴): the h-free part of the O(h²) error density."""
    g2, k2 = curvature_gradient(x, cells)
    return g2 + weight * k2**2


def curvature_indicator(
    x, cells, scale: float = INDICATOR_SCALE, weight: float = CURVATURE_WEIGHT
) -> np.ndarray:
    """(T,) η_T = c h_T² |T| s_T, h_T the mean edge of T (units κ, like E_h)."""
    area = surface.face_areas(x, cells)
    h = triangle_mean_edge(x, cells)
    return scale * h**2 * area * curvature_density(x, cells, weight)


def triangle_mean_edge(x, cells) -> np.ndarray:
    """(T,) the mean of each triangle's three edge lengths."""
    p = x[cells]
    return np.mean([np.linalg.norm(p[:, i] - p[:, (i + 1) % 3], axis=1) for i in range(3)], 0)


def vertex_density(x, cells, per_triangle: np.ndarray) -> np.ndarray:
    """(N,) area-weighted vertex means of a per-triangle density (T,)."""
    area = surface.face_areas(x, cells)
    n = len(x)
    return surface.scatter_to_vertices(cells, area * per_triangle, n) / surface.scatter_to_vertices(
        cells, area, n
    )


def size_field(
    x,
    cells,
    density: np.ndarray,
    n_vertices: int,
    h_max: float = 0.3,
    grading: float = 1.5,
    floor: float = 1e-2,
) -> np.ndarray:
    """(N,) target edges h_k = C s_k^(−1/4) with about ``n_vertices`` vertices in all.

    Equidistribution of an O(h²) error: per area, error h²s and vertices 2/(√3h²); minimising
    ∫ h² s dA at fixed ∫ 2/(√3h²) dA gives h⁴ s = const, so C² = (2/√3) Σ_k m_k √s_k / n.
    ``density`` (N,) is s per vertex (1/R⁴), floored at ``floor`` × its area mean; h is
    capped at ``h_max`` (R) and then graded: neighbours' targets differ by at most ``grading``×.
    C is re-fitted after the cap and grading so that Σ_k m_k·2/(√3 h_k²) = n.
    """
    m = surface.lumped_masses(x, cells)
    s = np.maximum(density, floor * float(np.sum(m * density) / np.sum(m)))
    base = s**-0.25
    edges = surface.unique_edges(cells)
    c = math.sqrt(VERTICES_PER_AREA * float(np.sum(m / base**2)) / n_vertices)
    for _ in range(8):
        h = _graded(np.minimum(c * base, h_max), edges, grading)
        count = VERTICES_PER_AREA * float(np.sum(m / h**2))
        c *= math.sqrt(count / n_vertices)
    return _graded(np.minimum(c * base, h_max), edges, grading)


def _graded(h: np.ndarray, edges: np.ndarray, ratio: float, sweeps: int = 50) -> np.ndarray:
    """The sizes h (N,) lowered until h_a ≤ ratio·h_b on every edge ab (Jacobi sweeps)."""
    h = h.copy()
    a, b = edges.T
    for _ in range(sweeps):
        lim = np.full_like(h, np.inf)
        np.minimum.at(lim, a, ratio * h[b])
        np.minimum.at(lim, b, ratio * h[a])
        if np.all(h <= lim * (1 + 1e-12)):
            break
        h = np.minimum(h, lim)
    return h


def nearest_size(points: np.ndarray, h: np.ndarray):
    """A size field (M,3) → (M,): the target ``h`` (N,) of the nearest of ``points`` (N,3)."""
    tree = cKDTree(points)
    return lambda y: h[tree.query(y)[1]]
