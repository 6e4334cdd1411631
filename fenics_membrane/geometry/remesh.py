"""Mesh-quality operations on a closed oriented triangle surface (docs/method.md §1.5 fallback).

Each operation takes and returns ``(x, cells)`` (x (N,3) float, cells (T,3) int, outward
counter-clockwise) and keeps the surface closed, manifold, consistently oriented and free of
new self-intersections:

* ``flip_edges``: flip edge ab (faces abc, bad) to cd when the Delaunay criterion fails
  (∠c + ∠d > π), the smallest angle of the pair rises, and the dihedral angle of both the old
  and the new pair is below ``max_dihedral_deg`` (so the shape is kept).
* ``flip_valence``: flip edge ab to cd when that brings the four valences closer to 6 (valence
  ≤ 4 ruled out) and the pair's smallest angle stays ≥ min(old, 20°).
* ``split_edges``: split edges longer than ``factor``·target at the curved midpoint
  m = (a+b)/2 − ((b−a)·(ω_a−ω_b))/8 · ω̄ (exact to O(h⁴) on a sphere; ω BGN vertex normals),
  unless the four new triangles' smallest angle is below min(the old pair's, 20°).
* ``collapse_edges``: collapse edges shorter than ``factor``·target to the curved midpoint, if
  the link condition holds (a and b share exactly the two opposite vertices), the merged vertex
  has valence ≤ ``max_valence`` (if given), no triangle of
  the new fan turns by more than ``max_normal_turn_deg`` or loses min-angle quality, and no
  new edge is longer than the split threshold.
* ``refine_uniform``: every triangle split into four at the curved edge midpoints (above),
  e.g. to continue a shape grown on a coarse mesh at the next resolution.
* ``smooth_tangential``: x_i += λ (I − ω_iω_iᵀ)(c_i − x_i), c_i the area-weighted mean of the
  centroids of the triangles at i (moves in the tangent plane only: O(δ²) off the surface).

Batches of operations are applied at once on disjoint vertex neighbourhoods; any operation whose
new triangles intersect another triangle (oracle ``intersection.find_self_intersections``) is
undone and the batch re-applied. Every operation takes an optional ``frozen`` (N,) mask of
vertices it must leave as they are (no split, collapse or flip touches them, smoothing does not
move them). ``improve_mesh`` drives the passes; ``needs_remesh`` is the trigger.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial import cKDTree

from . import surface
from .intersection import find_self_intersections

log = logging.getLogger(__name__)

__all__ = [
    "flip_edges",
    "flip_valence",
    "split_edges",
    "collapse_edges",
    "smooth_tangential",
    "improve_mesh",
    "needs_remesh",
    "edge_topology",
    "smallest_angle_deg",
]


# ---------------------------------------------------------------- topology


def edge_topology(cells: np.ndarray, n: int) -> dict:
    """Unique edges with their two faces and opposite vertices.

    Only edges with two faces are listed: on a closed surface all of them; a border edge of an
    open patch has none and is left out.

    Returns dict: e (E,2) with e[:,0] → e[:,1] directed in face f1 (opposite vertex c) and
    reversed in face f2 (opposite vertex d); keys (sorted int64 a·n+b of both directions);
    valence (n,).
    """
    T = len(cells)
    a = cells.ravel()
    b = np.roll(cells, -1, axis=1).ravel()
    opp = np.roll(cells, -2, axis=1).ravel()
    face = np.repeat(np.arange(T), 3)
    key = a.astype(np.int64) * n + b
    order = np.argsort(key)
    skey = key[order]
    fwd = np.flatnonzero(a < b)
    twin_key = b[fwd].astype(np.int64) * n + a[fwd]
    pos = np.minimum(np.searchsorted(skey, twin_key), len(skey) - 1)
    has_twin = skey[pos] == twin_key
    fwd, tw = fwd[has_twin], order[pos[has_twin]]
    return {
        "e": np.stack([a[fwd], b[fwd]], 1),
        "f1": face[fwd],
        "c": opp[fwd],
        "f2": face[tw],
        "d": opp[tw],
        "keys": skey,
        "valence": np.bincount(a, minlength=n),
    }


def _angles(p0, p1, p2):
    """(M,3) interior angles (radians) of triangles (p0, p1, p2)."""
    out = []
    for a, b, c in ((p0, p1, p2), (p1, p2, p0), (p2, p0, p1)):
        u, v = b - a, c - a
        cs = np.einsum("ij,ij->i", u, v) / (
            np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1) + 1e-300
        )
        out.append(np.arccos(np.clip(cs, -1, 1)))
    return np.stack(out, 1)


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _curved_midpoint(x, om, a, b):
    """(M,3) edge midpoints lifted along the mean normal: (a+b)/2 − ((b−a)·(ω_a−ω_b))/8 ω̄."""
    lift = -np.einsum("ij,ij->i", x[b] - x[a], om[a] - om[b]) / 8.0
    return 0.5 * (x[a] + x[b]) + lift[:, None] * _unit(om[a] + om[b])


# ---------------------------------------------------------------- applying a batch


def _apply(x, cells, ops):
    """Apply a batch of operations, undoing those whose new faces create intersections.

    Each op is a dict: remove (face ids), add ((k,3) faces, −1 = the op's new vertex), move
    ({v: pos}), new (position or None). Returns (x, cells, number of ops applied), unused
    vertices removed.
    """
    n0 = len(x)
    while True:
        X = x.copy()
        keep = np.ones(len(cells), bool)
        newv, add, tag = [], [], []
        for k, op in enumerate(ops):
            keep[op["remove"]] = False
            f = np.array(op["add"], np.int64).reshape(-1, 3)
            if op.get("new") is not None:
                f[f < 0] = n0 + len(newv)
                newv.append(op["new"])
            for v, p in op.get("move", {}).items():
                X[v] = p
            add.append(f)
            tag += [k] * len(f)
        X = np.vstack([X] + [np.asarray(newv).reshape(-1, 3)])
        C = np.vstack([cells[keep]] + add) if ops else cells
        ftag = np.r_[-np.ones(int(keep.sum()), int), np.array(tag, int)]
        hits = find_self_intersections(X, C) if ops else np.zeros((0, 2), int)
        bad = (
            set(ftag[hits[ftag[hits].max(1) >= 0]].ravel().tolist()) - {-1} if len(hits) else set()
        )
        if not bad:
            break
        log.debug("undoing %d of %d operations that create intersections", len(bad), len(ops))
        ops = [op for k, op in enumerate(ops) if k not in bad]
    used = np.zeros(len(X), bool)
    used[C.ravel()] = True
    new_index = np.cumsum(used) - 1
    return X[used], new_index[C], len(ops)


def _greedy(order, locks):
    """Indices from ``order`` whose vertex lock sets (list of arrays) are pairwise disjoint."""
    taken = set()
    chosen = []
    for k in order:
        s = set(locks(k).tolist())
        if s & taken:
            continue
        taken |= s
        chosen.append(k)
    return chosen


# ---------------------------------------------------------------- operations


def _flippable(x, cells, max_dihedral_deg, frozen=None):
    """Which edge flips ab → cd are admissible, and what they would change.

    Returns the edge topology and, per edge ab (faces abc, bad): whether the flip to cd is
    admissible (both old and new pairs within ``max_dihedral_deg``, the new faces not folded
    over the old ones, cd not an edge yet, a and b keep valence ≥ 3), the Delaunay violation
    ∠c + ∠d − π, and the smallest angle of the pair before and after.
    """
    n = len(x)
    top = edge_topology(cells, n)
    (a, b), c, d = top["e"].T, top["c"], top["d"]
    xa, xb, xc, xd = x[a], x[b], x[c], x[d]
    ang1, ang2 = _angles(xa, xb, xc), _angles(xb, xa, xd)
    n1, n2 = _unit(np.cross(xb - xa, xc - xa)), _unit(np.cross(xa - xb, xd - xb))
    m1, m2 = _unit(np.cross(xd - xa, xc - xa)), _unit(np.cross(xb - xd, xc - xd))
    cmax = np.cos(np.radians(max_dihedral_deg))
    dots = np.einsum
    ok = (dots("ij,ij->i", n1, n2) > cmax) & (dots("ij,ij->i", m1, m2) > cmax)
    ok &= (dots("ij,ij->i", m1, n1 + n2) > 0) & (dots("ij,ij->i", m2, n1 + n2) > 0)
    ok &= (top["valence"][a] > 3) & (top["valence"][b] > 3)
    cd = c.astype(np.int64) * n + d
    pos = np.minimum(np.searchsorted(top["keys"], cd), len(top["keys"]) - 1)
    ok &= top["keys"][pos] != cd
    if frozen is not None:
        ok &= ~(frozen[a] | frozen[b] | frozen[c] | frozen[d])
    old_min = np.minimum(ang1.min(1), ang2.min(1))
    new_min = np.minimum(_angles(xa, xd, xc).min(1), _angles(xd, xb, xc).min(1))
    return top, ok, ang1[:, 2] + ang2[:, 2] - np.pi, old_min, new_min


def _flip(x, cells, top, cand):
    """Apply the flips of edges ``cand`` (in priority order) on disjoint quads."""
    (a, b), c, d = top["e"].T, top["c"], top["d"]
    quad = np.stack([a, b, c, d], 1)
    chosen = _greedy(cand, lambda k: quad[k])
    ops = [
        {"remove": [top["f1"][k], top["f2"][k]], "add": [[a[k], d[k], c[k]], [d[k], b[k], c[k]]]}
        for k in chosen
    ]
    return _apply(x, cells, ops)


def flip_edges(x, cells, max_dihedral_deg: float = 15.0, tol_deg: float = 1e-3, frozen=None):
    """One batch of Delaunay / min-angle improving flips with small dihedral angles.

    Returns (x, cells, number of flips).
    """
    top, ok, viol, old_min, new_min = _flippable(x, cells, max_dihedral_deg, frozen)
    cand = np.flatnonzero(ok & (viol > np.radians(tol_deg)) & (new_min > old_min))
    return _flip(x, cells, top, cand[np.argsort(-viol[cand])])


def _valence_cost(v):
    """(v − 6)² + 10·[v ≤ 4]: the regular valence 6, and valence ≤ 4 ruled out."""
    return (v - 6) ** 2 + 10 * (v <= 4)


def flip_valence(
    x, cells, max_dihedral_deg: float = 15.0, min_angle_deg: float = 20.0, frozen=None
):
    """One batch of flips ab → cd that bring the valences closer to 6.

    A flip is taken if it lowers Σ_{a,b,c,d} ``_valence_cost`` (a, b lose an edge, c, d gain
    one) while the pair's smallest angle stays ≥ min(its old value, ``min_angle_deg``).
    Irregular vertices are weak spots of the lumped-curvature energy (docs/design/remeshing.md).

    Returns (x, cells, number of flips).
    """
    top, ok, _, old_min, new_min = _flippable(x, cells, max_dihedral_deg, frozen)
    (a, b), c, d = top["e"].T, top["c"], top["d"]
    v = top["valence"]
    gain = np.asarray(
        sum(
            _valence_cost(v[p]) - _valence_cost(v[p] + s)
            for p, s in ((a, -1), (b, -1), (c, 1), (d, 1))
        )
    )
    ok &= (gain > 0) & (new_min >= np.minimum(old_min, np.radians(min_angle_deg)))
    cand = np.flatnonzero(ok)
    return _flip(x, cells, top, cand[np.lexsort((-new_min[cand], -gain[cand]))])


def _edge_target(target, a, b):
    """The target length of edges ab: ``target`` itself, or the mean of (N,) per-vertex ones."""
    if np.ndim(target) == 0:
        return target
    return 0.5 * (target[a] + target[b])


def _fan_target(target, k, nbrs, a, b):
    """Target length of the new edges p–nbrs of collapsing edge k = ab (scalar or per edge)."""
    if np.ndim(target) == 0:
        return target
    return 0.5 * (0.5 * (target[a[k]] + target[b[k]]) + target[nbrs])


def split_edges(x, cells, target, factor: float = 4.0 / 3.0, frozen=None):
    """Split edges longer than factor·target at the curved midpoint (one batch, longest first).

    ``target``: one edge length, or (N,) per vertex (an edge's is the mean of its ends').

    A split that would lower the pair's smallest angle below min(its old value, 20°) is skipped:
    the midpoint's lift off a sharply curved pair can make thin triangles
    (docs/design/remeshing.md).

    Returns (x, cells, number of splits).
    """
    top = edge_topology(cells, len(x))
    (a, b), c, d = top["e"].T, top["c"], top["d"]
    L = np.linalg.norm(x[a] - x[b], axis=1)
    long = L > factor * _edge_target(target, a, b)
    if frozen is not None:
        long &= ~(frozen[a] | frozen[b] | frozen[c] | frozen[d])  # nor the triangles at them
    cand = np.flatnonzero(long)
    cand = cand[np.argsort(-L[cand])]
    quad = np.stack([a, b, c, d], 1)
    chosen = _greedy(cand, lambda k: quad[k])
    if not chosen:
        return x, cells, 0
    chosen = np.array(chosen)
    mid = _curved_midpoint(x, surface.vertex_normals(x, cells), a[chosen], b[chosen])
    ca, cb, cc, cd = (x[v[chosen]] for v in (a, b, c, d))
    amin_old = np.minimum(_angles(ca, cb, cc).min(1), _angles(cb, ca, cd).min(1))
    amin_new = np.min(
        [_angles(*q).min(1) for q in ((ca, mid, cc), (mid, cb, cc), (cb, mid, cd), (mid, ca, cd))],
        0,
    )
    good = amin_new >= np.minimum(amin_old, np.radians(20.0))  # a split never lowers the quality
    ops = [
        {
            "remove": [top["f1"][k], top["f2"][k]],
            "new": mid[s],
            "add": [[a[k], -1, c[k]], [-1, b[k], c[k]], [b[k], -1, d[k]], [-1, a[k], d[k]]],
        }
        for s, k in enumerate(chosen)
        if good[s]
    ]
    return _apply(x, cells, ops)


def collapse_edges(
    x,
    cells,
    target,
    factor: float = 0.8,
    split_factor: float = 4.0 / 3.0,
    max_normal_turn_deg: float = 30.0,
    max_valence: int | None = None,
    frozen=None,
):
    """Collapse edges shorter than factor·target to the curved midpoint (one batch, shortest first).

    ``target``: one edge length, or (N,) per vertex (an edge's is the mean of its ends').

    With the link condition and fold / quality / long-edge checks; with ``max_valence`` the
    merged vertex keeps valence ≤ it: collapses at a narrow neck make valence-9/10 vertices that
    no flip undoes at the neck's dihedral angles (docs/design/remeshing.md).

    Returns (x, cells, number of collapses).
    """
    n = len(x)
    top = edge_topology(cells, n)
    (a, b), c, d = top["e"].T, top["c"], top["d"]
    L = np.linalg.norm(x[a] - x[b], axis=1)
    cand = np.flatnonzero(L < factor * _edge_target(target, a, b))
    if not len(cand) or n <= 4:
        return x, cells, 0
    cand = cand[np.argsort(L[cand])]
    ptr, vf = surface.vertex_faces(cells, n)
    om = surface.vertex_normals(x, cells)
    val = top["valence"]
    cmin = np.cos(np.radians(max_normal_turn_deg))
    taken = np.zeros(n, bool) if frozen is None else frozen.copy()  # a frozen ring is never taken
    ops = []
    for k in cand:
        ia, ib = a[k], b[k]
        fa, fb = vf[ptr[ia] : ptr[ia + 1]], vf[ptr[ib] : ptr[ib + 1]]
        Na, Nb = set(cells[fa].ravel()) - {ia}, set(cells[fb].ravel()) - {ib}
        ring = np.array(sorted(Na | Nb | {ia, ib}))
        if taken[ring].any():
            continue
        if (
            (Na & Nb) != {c[k], d[k]}
            or val[c[k]] <= 3
            or val[d[k]] <= 3
            or not 3 <= val[ia] + val[ib] - 4 <= (max_valence or n)
        ):
            continue
        p = _curved_midpoint(x, om, np.array([ia]), np.array([ib]))[0]
        faces = np.unique(np.r_[fa, fb])
        faces = faces[~np.isin(faces, [top["f1"][k], top["f2"][k]])]
        old = cells[faces]
        new = np.where(old == ib, ia, old)
        X = x.copy()
        X[ia] = p
        nold = _unit(np.cross(x[old[:, 1]] - x[old[:, 0]], x[old[:, 2]] - x[old[:, 0]]))
        nnew = np.cross(X[new[:, 1]] - X[new[:, 0]], X[new[:, 2]] - X[new[:, 0]])
        if np.any(np.linalg.norm(nnew, axis=1) <= 0) or np.any(
            np.einsum("ij,ij->i", _unit(nnew), nold) < cmin
        ):
            continue
        amin_old = _angles(*(x[old[:, j]] for j in range(3))).min()
        amin_new = _angles(*(X[new[:, j]] for j in range(3))).min()
        if amin_new < min(amin_old, np.radians(20.0)):
            continue
        nbrs = np.array(sorted((Na | Nb) - {ia, ib}))
        reach = split_factor * _fan_target(target, k, nbrs, a, b)
        if np.any(np.linalg.norm(x[nbrs] - p, axis=1) > reach):
            continue
        taken[ring] = True
        ops.append(
            {"remove": faces.tolist() + [top["f1"][k], top["f2"][k]], "add": new, "move": {ia: p}}
        )
    return _apply(x, cells, ops)


def smooth_tangential(
    x, cells, lam: float = 0.5, max_normal_turn_deg: float = 30.0, frozen=None, target=None
):
    """One tangential smoothing step towards area-weighted centroids.

    x_i += λ (I − ω_iω_iᵀ)(c_i − x_i) (module docstring). With ``target`` (N,) per-vertex edge
    lengths t, the centroids are weighted by |T|/t_T³ (t_T the mean at T's corners), which
    balances ℓ/t rather than ℓ: a graded mesh keeps its grading. Moves that fold a triangle,
    turn its normal by more than ``max_normal_turn_deg``, shrink an angle below min(its old
    value, 1°) or create an intersection are undone vertex-wise, for up to 20 rounds (then
    nothing moves). Returns (x, cells, number of moved vertices).
    """
    n = len(x)
    fa = surface.face_area_vectors(x, cells)
    A = np.linalg.norm(fa, axis=1)
    cen = x[cells].mean(1)
    w = A if target is None else A / target[cells].mean(1) ** 3
    wsum = surface.scatter_to_vertices(cells, w, n)
    cbar = surface.scatter_to_vertices(cells, w[:, None] * cen, n) / wsum[:, None]
    om = surface.vertex_normals(x, cells)
    dv = cbar - x
    dv -= np.einsum("ij,ij->i", dv, om)[:, None] * om
    dv *= lam
    if frozen is not None:
        dv[frozen] = 0.0
    nold = fa / A[:, None]
    cmin = np.cos(np.radians(max_normal_turn_deg))
    amin_old = _angles(*(x[cells[:, j]] for j in range(3))).min(1)
    T = len(cells)
    old_hits = find_self_intersections(x, cells)
    before = set((old_hits[:, 0] * T + old_hits[:, 1]).tolist())
    for _ in range(20):
        X = x + dv
        fn = surface.face_area_vectors(X, cells)
        An = np.linalg.norm(fn, axis=1)
        amin_new = _angles(*(X[cells[:, j]] for j in range(3))).min(1)
        bad = (
            (An <= 0)
            | (np.einsum("ij,ij->i", fn, nold) < cmin * An)
            | (amin_new < np.minimum(amin_old, np.radians(1.0)))
        )
        hits = find_self_intersections(X, cells)
        hits = hits[[k not in before for k in (hits[:, 0] * T + hits[:, 1]).tolist()]]
        badf = np.r_[np.flatnonzero(bad), hits.ravel()]
        if not len(badf):
            break
        dv[np.unique(cells[badf])] = 0.0
    else:
        return x, cells, 0
    return X, cells, int(np.count_nonzero(np.any(dv != 0, axis=1)))


# ---------------------------------------------------------------- driver


def refine_uniform(x, cells, times: int = 1, curved: bool = True, flat_near=None):
    """``times`` 1-to-4 subdivisions at the curved (or, ``curved=False``, flat) edge midpoints.

    Returns (x, cells) with 4^times the triangles. Flat midpoints keep the surface itself, hence
    every gap between sheets, but not its discrete energy: a coarse polyhedron's creases stay
    creases, resolved by finer edges. Curved ones smooth the creases but move the surface by
    O(h²) and may close a gap narrower than that; ``flat_near`` = (points, radius) keeps the
    flat midpoint on the edges with an end within radius of a point (where two sheets are
    close). Measured effect on the energy: docs/design/remeshing.md.
    """
    for _ in range(times):
        om = surface.vertex_normals(x, cells)
        e = surface.unique_edges(cells)
        n = len(x)
        flat = frozen_mask(x, flat_near)
        x, cells = surface.refine_midpoint(x, cells)
        if curved:
            lifted = np.ones(len(e), bool) if flat is None else ~(flat[e[:, 0]] | flat[e[:, 1]])
            x[n + np.flatnonzero(lifted)] = _curved_midpoint(x, om, e[lifted, 0], e[lifted, 1])
    return x, cells


def smallest_angle_deg(x, cells) -> float:
    """Smallest interior angle of the mesh in degrees."""
    return float(surface.triangle_angles_deg(x, cells).min())


def needs_remesh(
    x, cells, min_angle_deg: float = 15.0, max_edge_ratio: float | None = None
) -> bool:
    """True if some angle is below min_angle_deg (or, if given, longest/shortest edge > ratio)."""
    if smallest_angle_deg(x, cells) < min_angle_deg:
        return True
    if max_edge_ratio is not None:
        L = surface.edge_lengths(x, cells)
        return bool(L.max() > max_edge_ratio * L.min())
    return False


def frozen_mask(x, keep_near) -> np.ndarray | None:
    """(N,) True for the vertices within ``radius`` of one of ``points``.

    keep_near = (points (M,3), radius), or None (then the result is None).
    """
    if keep_near is None:
        return None
    points, radius = keep_near
    if not len(points):
        return np.zeros(len(x), bool)
    d, _ = cKDTree(np.asarray(points, float).reshape(-1, 3)).query(x, distance_upper_bound=radius)
    return np.isfinite(d)


def _remesh_pass(
    x,
    cells,
    target,
    split_factor,
    collapse_factor,
    max_dihedral_deg,
    smooth_lam,
    regular_valence,
    keep_near,
    size=None,
):
    """One pass of ``improve_mesh`` (its arguments): (x, cells, (splits, collapses, flips, moved)).

    Flips repeat (at most 5 sweeps each) until a sweep flips nothing; vertices near
    ``keep_near`` are frozen in every operation (the mask recomputed after each, as the
    vertex numbering changes). With ``size`` the per-vertex targets size(x) replace ``target``
    (re-evaluated after each operation, for the same reason).
    """

    def at(x):
        return target if size is None else np.asarray(size(x), float)

    x, cells, ns = split_edges(x, cells, at(x), split_factor, frozen=frozen_mask(x, keep_near))
    x, cells, nc = collapse_edges(
        x,
        cells,
        at(x),
        collapse_factor,
        split_factor,
        max_valence=8 if regular_valence else None,
        frozen=frozen_mask(x, keep_near),
    )
    nf = 0
    for flip in (flip_edges, flip_valence) if regular_valence else (flip_edges,):
        for _ in range(5):
            x, cells, k = flip(x, cells, max_dihedral_deg, frozen=frozen_mask(x, keep_near))
            nf += k
            if not k:
                break
    t = None if size is None else at(x)
    x, cells, nm = smooth_tangential(
        x, cells, smooth_lam, frozen=frozen_mask(x, keep_near), target=t
    )
    return x, cells, (ns, nc, nf, nm)


def improve_mesh(
    x,
    cells,
    target_edge: float | None = None,
    min_angle_deg: float = 20.0,
    max_passes: int = 10,
    split_factor: float = 4.0 / 3.0,
    collapse_factor: float = 0.8,
    max_dihedral_deg: float = 15.0,
    smooth_lam: float = 0.5,
    check: bool = True,
    regular_valence: bool = False,
    keep_near=None,
    size=None,
):
    """Passes of split → collapse → flip → tangential smoothing until the mesh is good.

    Stops when the smallest angle reaches ``min_angle_deg`` with no edge left to split or
    collapse, or when a pass changes no connectivity and no longer raises the smallest angle.

    Args:
        x: (N,3) vertex positions of a closed oriented surface.
        cells: (T,3) its triangles.
        target_edge: target edge length (default: the current mean edge length).
        min_angle_deg: smallest triangle angle to reach (degrees).
        max_passes: passes at most.
        split_factor: split edges longer than split_factor·target_edge.
        collapse_factor: collapse edges shorter than collapse_factor·target_edge.
        max_dihedral_deg: flips only between triangles within this dihedral angle (degrees).
        smooth_lam: step λ of the tangential smoothing.
        check: verify closed/oriented sphere topology at the end (surface.check_closed_sphere).
        regular_valence: also drive valences towards 6 — collapses keep valence ≤ 8, and the
            Delaunay flips are followed by ``flip_valence``. Off for the remeshing during
            growth, on for the stepper's stall remeshes (docs/design/remeshing.md).
        keep_near: None or (points (M,3), radius): vertices within radius of a point are frozen
            in every operation (the stepper's remesh keeps the surface as it is where a change
            would close a gap between sheets).
        size: None, or a size field: (M,3) points → (M,) target edge lengths there, which
            replaces ``target_edge`` (adaptive meshes, docs/design/adaptivity.md).

    Returns:
        (x, cells, report) with report = {passes, splits, collapses, flips, smoothed,
        min_angle_before, min_angle_after, n_vertices_before, n_vertices_after}.
    """
    x = np.asarray(x, float)
    cells = np.asarray(cells, np.int64)
    target = (
        float(surface.edge_lengths(x, cells).mean()) if target_edge is None else float(target_edge)
    )
    rep = {
        "passes": 0,
        "splits": 0,
        "collapses": 0,
        "flips": 0,
        "smoothed": 0,
        "min_angle_before": smallest_angle_deg(x, cells),
        "n_vertices_before": len(x),
    }
    last = rep["min_angle_before"]
    for p in range(max_passes):
        x, cells, (ns, nc, nf, nm) = _remesh_pass(
            x,
            cells,
            target,
            split_factor,
            collapse_factor,
            max_dihedral_deg,
            smooth_lam,
            regular_valence,
            keep_near,
            size,
        )
        rep["passes"] = p + 1
        rep["splits"] += ns
        rep["collapses"] += nc
        rep["flips"] += nf
        rep["smoothed"] += nm
        now = smallest_angle_deg(x, cells)
        log.debug(
            "remesh pass %d: %d splits, %d collapses, %d flips, min angle %.2f", p, ns, nc, nf, now
        )
        if (now >= min_angle_deg and ns + nc == 0) or (ns + nc + nf == 0 and now - last < 0.05):
            break
        last = now
    rep["min_angle_after"] = smallest_angle_deg(x, cells)
    rep["n_vertices_after"] = len(x)
    if check:
        surface.check_closed_sphere(x, cells, "remeshed surface")
    return x, cells, rep
