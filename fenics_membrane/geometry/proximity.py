"""Distance queries between pieces of a triangulated surface (numpy + scipy, no dolfinx).

For the self-contact barrier and its step limiter (``model.contact``): closest points of
point–triangle and segment–segment pairs (Ericson, *Real-Time Collision Detection*, §5.1.5,
§5.1.9), the k-ring neighbourhood keys that exclude pairs near on the surface, and the
bounding-sphere candidate searches (k-d trees; balls of varying radius by radius bins,
``sphere_overlaps``).

The self-intersection oracle (``intersection``) keeps its own tests on purpose: it certifies the
results of the code that uses these.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from . import surface

__all__ = [
    "dot",
    "closest_point_triangle",
    "segment_segment_distance",
    "segment_segment_offset",
    "segment_segment_closest",
    "ring_keys",
    "member",
    "bounding_spheres",
    "vertex_triangle_candidates",
    "edge_balls",
    "edge_edge_candidates",
    "sphere_overlaps",
    "pair_distances",
]
# ``sphere_overlaps``: the radii of one bin lie within this factor of its largest, and radii
# below ratio^-(bins-1) of the largest share the last bin
OVERLAP_BIN_RATIO = 2.0
OVERLAP_MAX_BINS = 6


def dot(a, b):
    """Row-wise dot products of (M,3) arrays."""
    return np.einsum("ij,ij->i", a, b)


def closest_point_triangle(p, a, b, c):
    """Closest points of triangles (a, b, c) to points p, all (M,3) (Ericson, RTCD §5.1.5).

    Returns (q (M,3), lam (M,3)) with q = Σ lam_j (a, b, c)_j, lam ≥ 0, Σ lam = 1.
    """
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = dot(ab, ap), dot(ac, ap)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    M = len(p)
    lam = np.empty((M, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v, w = vb / den, vc / den
        lam[:] = np.stack([1 - v - w, v, w], 1)  # interior
        # Voronoi regions, applied in reverse of Ericson's order so the first test wins
        m = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)  # edge BC
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        lam[m] = np.stack([np.zeros(m.sum()), 1 - t[m], t[m]], 1)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)  # edge AC
        t = d2 / (d2 - d6)
        lam[m] = np.stack([1 - t[m], np.zeros(m.sum()), t[m]], 1)
        lam[(d6 >= 0) & (d5 <= d6)] = (0, 0, 1)  # vertex C
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)  # edge AB
        t = d1 / (d1 - d3)
        lam[m] = np.stack([1 - t[m], t[m], np.zeros(m.sum())], 1)
        lam[(d3 >= 0) & (d4 <= d3)] = (0, 1, 0)  # vertex B
        lam[(d1 <= 0) & (d2 <= 0)] = (1, 0, 0)  # vertex A
    q = lam[:, :1] * a + lam[:, 1:2] * b + lam[:, 2:] * c
    return q, lam


def segment_segment_distance(p1, q1, p2, q2):
    """(M,) distances between segments p1q1 and p2q2 (M,3) (Ericson, RTCD §5.1.9)."""
    return np.linalg.norm(segment_segment_offset(p1, q1, p2, q2), axis=1)


def segment_segment_offset(p1, q1, p2, q2):
    """(M,3) c₁ − c₂ for the closest points c₁ ∈ p1q1, c₂ ∈ p2q2 (Ericson, RTCD §5.1.9)."""
    return segment_segment_closest(p1, q1, p2, q2)[0]


def segment_segment_closest(p1, q1, p2, q2):
    """Closest points of segments p1q1 and p2q2, all (M,3) (Ericson, RTCD §5.1.9).

    Returns (r (M,3), s (M,), t (M,)): r = c₁ − c₂ for the closest points c₁ = p1 + s(q1 − p1),
    c₂ = p2 + t(q2 − p2), s, t ∈ [0, 1].
    """
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = dot(d1, d1), dot(d2, d2), dot(d2, r)
    c, b = dot(d1, r), dot(d1, d2)
    den = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > 1e-14 * a * e, np.clip((b * f - c * e) / den, 0, 1), 0.0)
        t = (b * s + f) / e
        lo, hi = t < 0, t > 1
        s = np.where(lo, np.clip(-c / a, 0, 1), np.where(hi, np.clip((b - c) / a, 0, 1), s))
        t = np.clip(t, 0, 1)
    return p1 + s[:, None] * d1 - p2 - t[:, None] * d2, s, t


def ring_keys(cells: np.ndarray, n: int, k: int) -> np.ndarray:
    """Sorted int64 keys i·n + j of all vertex pairs at graph distance ≤ k (i = j included)."""
    e = surface.unique_edges(cells)
    A = sparse.coo_matrix(
        (np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)
    ).tocsr() + sparse.identity(n, format="csr")
    R = A.copy()
    for _ in range(k - 1):
        R = R @ A
        R.data[:] = 1.0
    R = R.tocoo()
    return np.sort(R.row.astype(np.int64) * n + R.col)


def member(keys, q):
    """Boolean: q (int64) in the sorted array keys (needles sorted first: cache-friendly)."""
    if not len(q):
        return np.zeros(0, bool)
    o = np.argsort(q)
    pos = np.minimum(np.searchsorted(keys, q[o]), len(keys) - 1)
    out = np.empty(len(q), bool)
    out[o] = keys[pos] == q[o]
    return out


def bounding_spheres(P):
    """(centres (T,3), radii (T,)) of triangles P (T,3,3): centroids, largest corner distance."""
    cen = P.mean(1)
    return cen, np.linalg.norm(P - cen[:, None], axis=2).max(1)


def vertex_triangle_candidates(x, P, radius):
    """Vertex–triangle pairs whose bounding spheres come within ``radius``.

    Pairs (i, t) (int64 arrays) of vertices x (N,3) and triangles P (T,3,3) with
    |x_i − c_t| ≤ radius + r_t (``bounding_spheres(P)``); pairs with i ∈ t are not excluded yet.
    """
    cen, rad = bounding_spheres(P)
    sd = cKDTree(x).sparse_distance_matrix(cKDTree(cen), radius + rad.max(), output_type="ndarray")
    keep = sd["v"] <= radius + rad[sd["j"]]
    return sd["i"][keep].astype(np.int64), sd["j"][keep].astype(np.int64)


def edge_balls(x, e):
    """(midpoints (E,3), half-lengths (E,)) of the edges e (E,2): their smallest balls."""
    return 0.5 * (x[e[:, 0]] + x[e[:, 1]]), 0.5 * np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)


def edge_edge_candidates(x, cells, radius, vertex_normals=None):
    """Pairs of edges sharing no vertex that may come within ``radius``.

    Returns (ea (M,2), eb (M,2), lb (M,)) with lb = |m_a − m_b| − ½|a| − ½|b| < radius, a lower
    bound on their distance (midpoints m; searched within radius + 2 max half-length). With
    ``vertex_normals`` ω (N,3): only edges of sheets that face each other,
    (ω_a₀ + ω_a₁)·(ω_b₀ + ω_b₁) < 0, tested first (it drops a sheet's own neighbours, nearly
    all the pairs, before the distance bound).
    """
    e = surface.unique_edges(cells)
    mid, half = edge_balls(x, e)
    pp = cKDTree(mid).query_pairs(radius + 2 * half.max(), output_type="ndarray").astype(np.int64)
    a, b = pp[:, 0], pp[:, 1]
    if vertex_normals is not None:
        w = vertex_normals[e[:, 0]] + vertex_normals[e[:, 1]]
        keep = dot(w[a], w[b]) < 0
        a, b = a[keep], b[keep]
    lb = pair_distances(mid, a, mid, b) - half[a] - half[b]
    keep = lb < radius
    a, b, lb = a[keep], b[keep], lb[keep]
    a0, a1, b0, b1 = e[a, 0], e[a, 1], e[b, 0], e[b, 1]
    keep = (a0 != b0) & (a0 != b1) & (a1 != b0) & (a1 != b1)
    return e[a[keep]], e[b[keep]], lb[keep]


def _radius_bins(r, ratio=OVERLAP_BIN_RATIO, max_bins=OVERLAP_MAX_BINS):
    """Index arrays grouping radii r by size, empty bins left out.

    Bin k holds ratio^-(k+1) < r/r.max() ≤ ratio^-k; the last bin everything smaller, zeros
    included.
    """
    top = r.max()
    with np.errstate(divide="ignore"):
        k = np.floor(np.log(top / r) / np.log(ratio)) if top > 0 else np.zeros(len(r))
    k = np.minimum(np.nan_to_num(k, posinf=max_bins), max_bins - 1).astype(np.int64)
    return [g for g in (np.flatnonzero(k == q) for q in range(max_bins)) if len(g)]


def sphere_overlaps(ca, ra, cb=None, rb=None):
    """Pairs of balls that overlap, |ca_i − cb_j| ≤ ra_i + rb_j, with their centre distances.

    Returns (i, j, d) int64, int64, float arrays (d bit for bit ``pair_distances(ca, i, cb,
    j)``). With cb None, the pairs i < j among the balls (ca, ra) themselves.

    The balls are binned by radius (``_radius_bins``) and each pair of bins searched at the sum
    of its own largest radii; the exact test then keeps the pairs that overlap (a relative 10⁻⁹
    of slack makes the result a superset of what a caller's own test with its own rounding
    keeps). Why bins: radii vary ~20× over a step limiter's pieces, and one search at twice the
    largest radius would collect mostly pairs out of reach (docs/design/contact.md).
    """
    same = cb is None
    cb, rb = (ca, ra) if same else (cb, rb)
    ra, rb = np.asarray(ra, float), np.asarray(rb, float)
    if not len(ra) or not len(rb):
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    ga = _radius_bins(ra)
    gb = ga if same else _radius_bins(rb)
    ta = [cKDTree(ca[g]) for g in ga]
    tb = ta if same else [cKDTree(cb[g]) for g in gb]
    I, J = [], []
    for p, (g, t) in enumerate(zip(ga, ta, strict=True)):
        for q, (h, u) in enumerate(zip(gb, tb, strict=True)):
            if same and q < p:
                continue
            reach = (ra[g].max() + rb[h].max()) * (1 + 1e-9)
            if same and q == p:
                pp = t.query_pairs(reach, output_type="ndarray").astype(np.int64)
                i, j = g[pp[:, 0]], g[pp[:, 1]]
            else:
                sd = t.sparse_distance_matrix(u, reach, output_type="ndarray")
                i, j = g[sd["i"]], h[sd["j"]]
            I.append(i)
            J.append(j)
    i, j = np.concatenate(I), np.concatenate(J)
    if same:
        i, j = np.minimum(i, j), np.maximum(i, j)
    d = pair_distances(ca, i, cb, j)
    keep = d <= (ra[i] + rb[j]) * (1 + 1e-9)
    return i[keep], j[keep], d[keep]


def pair_distances(p, a, q, b):
    """|p_a − q_b| (M,) for index arrays a into points p (N,3) and b into q (K,3).

    The value of ``np.linalg.norm(p[a] − q[b], axis=1)``, bit for bit, computed a coordinate at
    a time: 4× faster on the ~10⁵–10⁶ candidate pairs of a level-4 surface.
    """
    s = np.zeros(len(a))
    for pc, qc in zip(np.ascontiguousarray(p.T), np.ascontiguousarray(q.T), strict=True):
        d = pc[a] - qc[b]
        s += d * d
    return np.sqrt(s)
