"""Self-contact barrier between sheets close in space but far on the surface, in numpy.

Lumped to vertices (docs/method.md §2.2). Potential, a lumped single surface integral of the
IPC barrier of the gap to the other sheet:

  P_s = (μ d̂ / 2) Σ_i m_i β(d_i / d̂),   β(s) = −(s − 1)² ln s  (0 < s < 1),  β = 0  (s ≥ 1)

  * μ = ``ContactParams.stiffness`` has the units of a pressure. Two sheets at soft gap d_i
    press on each other with the pressure p = −μ β'(d_i/d̂) |Σ_T w_T n_T| (each sheet carries
    half of P_s, hence the ½; the factor is ∂d_i/∂gap, ≈ 1 with one triangle near, k^(−1/p) at a
    k-fold tie, see the soft minimum below), so a sheet pushed with pressure p comes to rest
    where that equals p.
  * d̂ = ``ContactParams.distance`` · h, h the mean edge length (passed in, or fixed from the
    first mesh seen). β is the IPC barrier b(d) = −(d − d̂)² ln(d/d̂) (Li et al. 2020) scaled,
    b(d) = d̂² β(d/d̂): C² at d̂, +∞ as d → 0.
  * m_i lumped mass, d_i a soft minimum of the distances d_T = dist(x_i, T) from vertex i to
    the closest points of its *candidate* triangles T ∈ C(i) (facet level), a p-norm with the
    tangent at d̂ taken off each term (p = ``ContactParams.soft_power``):

      d_i^−p = d̂^−p + Σ_T f(d_T),   f(d) = d^−p − d̂^−p − p d̂^−p−1 (d̂ − d)  (≥ 0 on (0, d̂]),

    so a triangle enters at d̂ with f = f' = 0 (C¹), d_i = d̂ with no candidate, d_i > 0 while
    every d_T > 0, and d_i → 0 only as some d_T → 0: the barrier is infinite at true contact
    and only there, so the step limiter's bound on true distances keeps the energy finite. The
    plain minimum is only Lipschitz where two triangles tie (across an edge or at a vertex of
    the other sheet): β(min d) is a max of smooth functions, and minimisers settle on its
    kinks, where the normal force cannot vanish. The soft minimum is C¹, lies within a factor
    k^(−1/p) of the minimum for a k-fold tie well inside d̂, and its weights w_T = ∂d_i/∂d_T =
    d_i^(p+1) (d_T^(−p−1) − d̂^(−p−1)) enter the gradient and the Gauss–Newton matrix
    (``hessian``). Why a p-norm, not an exponential soft minimum: docs/design/contact.md.
  * C(i): triangles with no vertex in the k-ring of i (k = ``exclusion_rings``) that face i —
    some triangle f of i's fan has ν_f · ν_T < 0 (the vertex normal alone, ω_i · ν_T < 0, misses
    the tip of a sharp fold, whose ω_i lies along the other sheet) — and dist < d̂ (the gap
    outside the membrane, e.g. a neck slit, and inside it, e.g. two flattened sheets, alike).
    There is no side test on r = x_i − p_T: it would flip where r turns perpendicular to ω_i,
    a jump of P_s (docs/design/contact.md).
  * Fold pairs: a facing triangle within the k rings (but not at i itself) enters with its
    distance stretched, d_T = |x_i − p_T| / ε, ε = ``ContactParams.fold_range`` (default 0.1;
    0, ``params.NO_FOLD_BARRIERS``, leaves them out), so its barrier acts below ε d̂ only. A
    smooth surface has no such pair (its neighbours are ~h away and do not face each other); a
    fold that closes within one ring does (docs/design/contact.md).

Edge–edge term: two creases can touch with every vertex still far from the other sheet
(crossed ridge edges, docs/design/contact.md). So

  P_e = (μ d̂ / 2) h² Σ_{(a,b)} β(d_ab / d_ref,ab),   d_ref = (Σ_{k ∈ ends} g_k^−p)^(−1/p),

over pairs of non-neighbouring edges of facing sheets (edge normals ω_a0 + ω_a1), d_ab their
segment distance, g_k = min(d_k, d̂) the soft gaps of the four ends, p = ``soft_power`` (a
smooth minimum within 4^(−1/p) = 0.84 of the smallest, at any scale). It vanishes (C²) wherever
an edge pair is no closer than its ends, so flat or smoothly curved contact, whose vertex gaps
are its edge gaps, keeps the pressure balance of P_s; it grows without bound as a crease pair
closes.

Exact gradient (Danskin: the closest point p = Σ λ_j y_j of T = (y_0, y_1, y_2) is optimal),
per candidate pair (i, T) with n = (x_i − p)/d_iT:
  ∂P_s/∂x_i  += (μ/2) m_i β'(s_i) w_T n,   ∂P_s/∂y_j −= (μ/2) m_i β'(s_i) w_T λ_j n,
  plus the mass variation (μ d̂/2) Σ_T (⅓ Σ_{j∈T} β_j) ∂|T|/∂x; for an edge pair with closest
  points c_a = (1 − s) a₀ + s a₁, c_b = (1 − t) b₀ + t b₁ and n = (c_a − c_b)/d_ab, ∂d_ab is
  n (1 − s, s, −(1 − t), −t) on (a₀, a₁, b₀, b₁), and d_ref contributes through the ends' d_k.
C(i) is piecewise constant in x: the facing filter switching on inside d̂ is a jump of P_s (a
set of measure zero); a triangle entering at d̂ changes d_i by at most ε e^{−(d̂ − min d)/ε}.

Step limiting (``max_step_fraction``): a conservative continuous collision check, the one that
guarantees no step carries one sheet through another, nor a fold through itself.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy import sparse

from ..geometry import surface
from ..geometry.proximity import (
    bounding_spheres,
    closest_point_triangle,
    dot,
    edge_balls,
    edge_edge_candidates,
    member,
    ring_keys,
    segment_segment_closest,
    segment_segment_offset,
    sphere_overlaps,
    vertex_triangle_candidates,
)
from ..params import ContactParams

log = logging.getLogger(__name__)
# the fraction of its distance a k-ring pair keeps in one step (``max_step_fraction``)
LOCAL_ETA = 0.1
FACING_MARGIN = 1e-12  # above round-off: the facing bound drops only pairs the exact test drops

__all__ = ["SelfContact", "barrier", "barrier_derivative", "barrier_second_derivative"]


# ---------------------------------------------------------------- 3×3 blocks of a (3N,3N) matrix


def diagonal_blocks(H: sparse.spmatrix, n: int) -> np.ndarray:
    """(n,3,3) the blocks H_kk of a matrix in interleaved (3k+α) numbering."""
    H = H.tocoo()
    on = H.row // 3 == H.col // 3
    out = np.zeros((n, 3, 3))
    np.add.at(out, (H.row[on] // 3, H.row[on] % 3, H.col[on] % 3), H.data[on])
    return out


def off_diagonal_blocks(H: sparse.spmatrix) -> sparse.csr_matrix:
    """The blocks H_kl, k ≠ l, of a matrix in interleaved (3k+α) numbering (the rest zero)."""
    H = H.tocoo()
    off = H.row // 3 != H.col // 3
    return sparse.csr_matrix((H.data[off], (H.row[off], H.col[off])), shape=H.shape)


# ---------------------------------------------------------------- barrier β(s), s = d/d̂


def barrier(s):
    """β(s) = −(s−1)² ln s for 0 < s < 1, 0 for s ≥ 1, +∞ for s ≤ 0.

    s ≤ 0 is a soft distance that a trial step has pushed through zero: the stepper rejects the
    step.
    """
    s = np.asarray(s, float)
    out = np.zeros_like(s)
    a = (s < 1) & (s > 0)
    out[a] = -((s[a] - 1) ** 2) * np.log(s[a])
    out[s <= 0] = np.inf
    return out


def barrier_derivative(s):
    """β'(s) = −2(s−1) ln s − (s−1)²/s (≤ 0), 0 for s ≥ 1."""
    s = np.asarray(s, float)
    out = np.zeros_like(s)
    a = s < 1
    out[a] = -2 * (s[a] - 1) * np.log(s[a]) - (s[a] - 1) ** 2 / s[a]
    return out


def barrier_second_derivative(s):
    """β''(s) = −2 ln s − 3 + 2/s + 1/s² (≥ 0), 0 for s ≥ 1."""
    s = np.asarray(s, float)
    out = np.zeros_like(s)
    a = s < 1
    out[a] = -2 * np.log(s[a]) - 3 + 2 / s[a] + 1 / s[a] ** 2
    return out


# ---------------------------------------------------------------- the term


class SelfContact:
    """Self-contact barrier P_s for given parameters (disabled: all zeros), see module docstring.

    Args:
        params: ContactParams (stiffness μ, range ``distance`` in mean edge lengths, k rings).
        h: mean edge length defining d̂ = distance · h; None: fixed from the first mesh seen.
    """

    def __init__(self, params: ContactParams, h: float | None = None):
        """The term of ``params`` with length scale ``h`` (see the class docstring)."""
        self.params = params
        self.h = h
        self._topology = None  # (cells signature, k-ring keys, the triangles at each vertex (CSR))
        self._last: tuple | None = None  # (x copy, cells signature, evaluation)
        self._hess: tuple | None = None  # (the pairs() result it was built from, the matrix)
        # pair searches (new x) with a fold pair in range: 0, the run is the one without them
        self.fold_evaluations = 0

    COUNT_KEYS = ("fold_pair_evaluations",)  # counts() under the summary's names

    def counts(self) -> dict:
        """How often the fold pairs acted, under the summary's name (kept in a checkpoint)."""
        return {"fold_pair_evaluations": self.fold_evaluations}

    def restore_counts(self, counts: dict) -> None:
        """Go on counting from a checkpoint's ``counts()`` (missing: 0)."""
        self.fold_evaluations = int(counts.get("fold_pair_evaluations", 0))

    @property
    def _length(self) -> float:
        """h, the barrier's length scale (RuntimeError while unset: no mesh seen yet)."""
        if self.h is None:
            raise RuntimeError("SelfContact.h is unset until the first mesh is seen")
        return self.h

    @property
    def dhat(self) -> float:
        """d̂ = ``distance`` · h, the barrier range."""
        return self.params.distance * self._length

    @property
    def edge_coefficient(self) -> float:
        """c₀ = (μ d̂/2) h², the weight of an edge–edge term (an area h² in place of m_i)."""
        return 0.5 * self.params.stiffness * self.dhat * self._length**2

    # ------------------------------------------------------------ topology and candidates
    def _setup(self, x, cells):
        """Fix h from the first mesh seen; (cells signature, k-ring keys), rebuilt on new cells."""
        if self.h is None:
            self.h = float(surface.edge_lengths(x, cells).mean())
        sig = (cells.shape, hash(cells.tobytes()), len(x))
        if self._topology is None or self._topology[0] != sig:
            self._topology = (
                sig,
                ring_keys(cells, len(x), self.params.exclusion_rings),
                surface.vertex_faces(cells, len(x)),
            )
        return sig, self._topology[1]

    def _fan_spread(self, nu, om):
        """(N,) s_k = max over the triangles f at vertex k of |ν_f − ω_k|."""
        ptr, faces = self._topology[2]
        k = np.repeat(np.arange(len(om)), np.diff(ptr))
        return np.maximum.reduceat(np.linalg.norm(nu[faces] - om[k], axis=1), ptr[:-1])

    def _fan_min_dot(self, nu, i, normals):
        """(M,) min over the triangles f at vertex i[m] of ν_f · normals[m].

        Vertex i faces a triangle T when some triangle of its fan does (ν_f · ν_T < 0).
        """
        ptr, faces = self._topology[2]
        if not len(i):
            return np.full(0, np.inf)
        cnt = ptr[i + 1] - ptr[i]  # ≥ 1: every vertex of a closed surface has a fan
        first = np.cumsum(cnt) - cnt  # where pair m's run of fan triangles starts
        pair = np.repeat(np.arange(len(i)), cnt)
        start = np.repeat(ptr[i] - first, cnt)
        d = dot(nu[faces[start + np.arange(len(pair))]], normals[pair])
        return np.minimum.reduceat(d, first)

    def excluded(self, i, verts, n, keys):
        """(M,) True where some vertex of verts (M,k) is in the k-ring of vertex i (M,)."""
        out = np.zeros(len(i), bool)
        for j in range(verts.shape[1]):
            out |= member(keys, i * n + verts[:, j])
        return out

    def pairs(self, x, cells) -> dict:
        """Active vertex–triangle pairs (every candidate triangle within d̂) and the soft distances.

        Returns dict with, per pair: i (P,) vertices, t (P,) triangles, gap (P,) distances
        |x_i − p|, d (P,) barrier distances (gap, or gap/ε for a fold pair), lam (P,3)
        barycentric coordinates of the closest point p, n (P,3) their gradients ∂d/∂x_i (unit
        vectors (x_i − p)/gap, times 1/ε for a fold pair), w (P,) soft-minimum weights, grp (P,)
        index of the pair's vertex in vi;
        per active vertex: vi (V,) vertex ids, ds (V,) soft distances d_i; and "ee", the
        active edge–edge pairs (``_edge_pairs``).
        """
        x = np.asarray(x, float)
        cells = np.asarray(cells, np.int64)
        sig, keys = self._setup(x, cells)
        if self._last is not None and self._last[1] == sig and np.array_equal(self._last[0], x):
            return self._last[2]
        dhat, n = self.dhat, len(x)
        P = x[cells]
        i, t = vertex_triangle_candidates(x, P, dhat)
        fa = surface.face_area_vectors(x, cells)
        nu = fa / np.linalg.norm(fa, axis=1)[:, None]
        om = surface.vertex_normals(x, cells)
        # plane distance |r·ν_T| ≤ dist (the same for any foot point): a cheap prefilter
        keep = np.abs(dot(x[i] - P[t, 0], nu[t])) < dhat
        i, t = i[keep], t[keep]
        # ν_f·ν_T ≥ ω_i·ν_T − s_i over i's fan (s_i = max_f |ν_f − ω_i|): where that bound is
        # positive no fan triangle faces T, which drops the same-sheet neighbours unexpanded
        keep = dot(om[i], nu[t]) - self._fan_spread(nu, om)[i] <= FACING_MARGIN
        i, t = i[keep], t[keep]
        keep = self._fan_min_dot(nu, i, nu[t]) < 0  # sheets face each other
        i, t = i[keep], t[keep]
        fold = self.excluded(i, cells[t], n, keys)  # a k-ring neighbour: ...
        keep = ~fold | ((self.params.fold_range > 0) & np.all(cells[t] != i[:, None], axis=1))
        i, t, fold = i[keep], t[keep], fold[keep]
        q, lam = closest_point_triangle(x[i], P[t, 0], P[t, 1], P[t, 2])
        r = x[i] - q
        gap = np.linalg.norm(r, axis=1)
        stretch = np.where(fold, 1.0 / max(self.params.fold_range, 1e-300), 1.0)  # ... range ε d̂
        d = stretch * gap
        keep = (d < dhat) & (d > 0)
        i, t, d, gap, lam, r, stretch = (a[keep] for a in (i, t, d, gap, lam, r, stretch))
        self.fold_evaluations += bool(np.any(fold[keep]))
        r = r / gap[:, None] * stretch[:, None]  # ∂d/∂x_i (× 1.0 is exact: r/gap bit for bit)
        # soft minimum over each vertex's candidate triangles (module docstring), in units of
        # each vertex's smallest distance (no overflow of d^−p at tiny gaps)
        vi, grp = np.unique(i, return_inverse=True)
        dmin = np.full(len(vi), np.inf)
        np.minimum.at(dmin, grp, d)
        p, rho = self.params.soft_power, dmin / dhat
        u = dmin[grp] / d
        S = rho**p + np.bincount(
            grp, u**p - rho[grp] ** p * (1 + p * (1 - d / dhat)), minlength=len(vi)
        )
        ds = dmin * S ** (-1.0 / p)
        w = (ds / dmin)[grp] ** (p + 1) * (u ** (p + 1) - rho[grp] ** (p + 1))
        out = {
            "i": i,
            "t": t,
            "d": d,
            "gap": gap,
            "lam": lam,
            "n": r,
            "w": w,
            "grp": grp,
            "vi": vi,
            "ds": ds,
        }
        out["ee"] = self._edge_pairs(x, cells, keys, om, vi, out["ds"])
        self._last = (x.copy(), sig, out)
        return out

    def _edge_pairs(self, x, cells, keys, om, vi, ds) -> dict:
        """Edge–edge pairs (a, b) of facing sheets closer than the reference gap of their ends.

        d_ab < d_ref = (Σ_k g_k^−p)^(−1/p), g_k = min(d_k, d̂) the four ends' soft gaps,
        p = ``soft_power`` (module docstring). Returns a dict: a (M,2), b (M,2) edges, ends
        (M,4) = (a, b), d (M,), n (M,3) unit c_a − c_b, s, t (M,) closest-point parameters along
        a and b, dref (M,), wref (M,4) the soft-minimum weights of the ends in d_ref.
        """
        n, dhat = len(x), self.dhat
        a, b, _ = edge_edge_candidates(x, cells, dhat, vertex_normals=om)  # sheets face each other
        keep = ~(self.excluded(a[:, 0], b, n, keys) | self.excluded(a[:, 1], b, n, keys))
        a, b = a[keep], b[keep]
        r, sa, tb = segment_segment_closest(x[a[:, 0]], x[a[:, 1]], x[b[:, 0]], x[b[:, 1]])
        d = np.linalg.norm(r, axis=1)
        g = np.full(n, dhat)
        g[vi] = np.minimum(ds, dhat)
        ends = np.column_stack([a, b])
        G = np.maximum(g[ends], 1e-300)
        Gmin, p = G.min(1), self.params.soft_power  # in units of the smallest end gap: no overflow
        dref = Gmin * np.sum((Gmin[:, None] / G) ** p, axis=1) ** (-1.0 / p)
        keep = (d > 0) & (d < dref)
        return {
            "a": a[keep],
            "b": b[keep],
            "ends": ends[keep],
            "d": d[keep],
            "n": r[keep] / d[keep, None],
            "s": sa[keep],
            "t": tb[keep],
            "dref": dref[keep],
            "wref": ((dref[:, None] / G) ** (p + 1))[keep],
        }

    def _edge_jacobian(self, ee) -> tuple[np.ndarray, np.ndarray]:
        """(nodes (M,4), vec (M,4,3)): ∂d_ab/∂x on the ends a₀, a₁, b₀, b₁ (Danskin).

        vec = n ⊗ (1 − s, s, −(1 − t), −t).
        """
        coef = np.column_stack([1 - ee["s"], ee["s"], -(1 - ee["t"]), -ee["t"]])
        return ee["ends"], coef[:, :, None] * ee["n"][:, None, :]

    # ------------------------------------------------------------ energy and derivatives
    def energy(self, x, cells) -> float:
        """P_s + P_e = (μ d̂/2) Σ_i m_i β(d_i/d̂) + c₀ Σ_(a,b) β(d_ab/d_ref) (module docstring)."""
        if not self.params.enabled:
            return 0.0
        pr = self.pairs(x, cells)
        m = surface.lumped_masses(x, cells)
        ee = pr["ee"]
        mu, dhat = self.params.stiffness, self.dhat
        vertex = 0.5 * mu * dhat * float(np.sum(m[pr["vi"]] * barrier(pr["ds"] / dhat)))
        return vertex + self.edge_coefficient * float(np.sum(barrier(ee["d"] / ee["dref"])))

    def gradient(self, x, cells) -> np.ndarray:
        """(N,3) exact gradient of P_s (for the current candidate set)."""
        if not self.params.enabled:
            return np.zeros_like(x)
        pr = self.pairs(x, cells)
        cells = np.asarray(cells)
        N, mu, dhat = len(x), self.params.stiffness, self.dhat
        m = surface.lumped_masses(x, cells)
        s = pr["ds"] / dhat
        coef = 0.5 * mu * m[pr["vi"]] * barrier_derivative(s)  # ∂P/∂d_i per vertex
        # edge–edge terms c₀ β(q), q = d_ab/d_ref, c₀ = (μ d̂/2) h²: ∂/∂d_ab on the edge ends,
        # and −q/d_ref · ∂/∂q through d_ref = soft-min of the ends' soft gaps d_k
        ee = pr["ee"]
        # ∂/∂d_ab
        gq = self.edge_coefficient * barrier_derivative(ee["d"] / ee["dref"]) / ee["dref"]
        nodes, vec = self._edge_jacobian(ee)
        via = np.zeros(N, bool)
        via[pr["vi"]] = True
        through = via[ee["ends"]]  # ends with a soft gap
        np.add.at(
            coef,
            np.searchsorted(pr["vi"], ee["ends"][through]),
            (-gq[:, None] * ee["d"][:, None] / ee["dref"][:, None] * ee["wref"])[through],
        )
        g = (coef[pr["grp"]] * pr["w"])[:, None] * pr["n"]  # (P,3) on x_i
        idx = np.concatenate([pr["i"], cells[pr["t"]].T.ravel(), nodes.ravel()])
        val = np.concatenate(
            [g]
            + [-pr["lam"][:, j : j + 1] * g for j in range(3)]
            + [(gq[:, None, None] * vec).reshape(-1, 3)]
        )
        grad = np.stack([np.bincount(idx, val[:, a], minlength=N) for a in range(3)], 1)
        beta = np.zeros(N)
        beta[pr["vi"]] = barrier(s)
        w = beta[cells].sum(1) / 3.0
        return grad + 0.5 * mu * dhat * surface.area_gradient(x, cells, w)

    def normal_stiffness(self, x, cells) -> tuple[np.ndarray, np.ndarray]:
        """(N,) coefficients c_k = ω_kᵀ H_kk ω_k and the (N,3) directions ω_k.

        The diagonal of the Gauss–Newton matrix (``hessian_blocks``) for normal motion
        δx_k = ψ_k ω_k.
        """
        om = surface.vertex_normals(x, cells)
        return np.einsum("ka,kab,kb->k", om, self.hessian_blocks(x, cells), om), om

    def hessian(self, x, cells) -> sparse.csr_matrix:
        """(3N,3N) Gauss–Newton matrix of P_s in interleaved (3k+α) numbering (PSD).

          H = Σ_i [γ_i J_iᵀJ_i + κ_i (Σ_T v_T J_TᵀJ_T − J_iᵀJ_i / Q_i)],
          γ_i = (μ/(2d̂)) m_i β''(s_i),  κ_i = (p + 1)/d_i · (μ/2) m_i |β'(s_i)|,
          v_T = (d_i/d_T)^(p+2),  Q_i = Σ_T w_T²/v_T,

        J_T the Jacobian of the vertex–triangle distance, δd_T = n_T·(δx_i − Σ_j λ_j δy_j), and
        J_i = Σ_T w_T J_T that of the soft distance. The second term is the curvature of the soft
        minimum, ∂²d_i/∂d_T∂d_U = −(p + 1)/d_i (v_T δ_TU − w_T w_U) (what smooths the kink where
        two triangles tie), with w wᵀ scaled by 1/Q_i: a sum of squares Σ_T v_T (J_T − a_T J_i)ᵀ(…),
        a_T = w_T/(v_T Q_i), so PSD; Q_i = 1 − O(p (d_T/d̂)^p), exact well inside d̂. Only the
        distances' own curvature is dropped. Assembled as Gᵀ diag(Γ) G with rows J_i (weight
        γ_i − κ_i/Q_i) and J_T (weight κ_i v_T).
        Plus, per edge–edge pair, c₀ β''(q)/d_ref² J_abᵀJ_ab (J_ab of d_ab, d_ref held fixed).
        """
        N = len(x)
        if not self.params.enabled:
            return sparse.csr_matrix((3 * N, 3 * N))
        pr = self.pairs(x, cells)
        if self._hess is not None and self._hess[0] is pr:  # blocks and coupling of one state
            return self._hess[1]
        P = len(pr["i"])
        if P == 0 and not len(pr["ee"]["d"]):
            return sparse.csr_matrix((3 * N, 3 * N))
        cells = np.asarray(cells)
        mu, dhat, p = self.params.stiffness, self.dhat, self.params.soft_power
        m = surface.lumped_masses(x, cells)[pr["vi"]]
        s = pr["ds"] / dhat
        gam = 0.5 * mu / dhat * m * barrier_second_derivative(s)
        kap = (p + 1) / pr["ds"] * 0.5 * mu * m * np.abs(barrier_derivative(s))
        v = (pr["ds"][pr["grp"]] / pr["d"]) ** (p + 2)
        Q = np.bincount(pr["grp"], pr["w"] ** 2 / v, minlength=len(pr["vi"]))
        nodes = np.column_stack([pr["i"], cells[pr["t"]]])  # (P,4)
        coef = np.column_stack([np.ones(P), -pr["lam"]])  # (P,4)
        vec = coef[:, :, None] * pr["n"][:, None, :]  # (P,4,3): J_T
        cols = (3 * nodes[:, :, None] + np.arange(3)).ravel()
        # rows 0..V-1: J_i = Σ_T w_T J_T; rows V..V+P-1: J_T
        V = len(pr["vi"])
        rows = np.concatenate([np.repeat(pr["grp"], 12), V + np.repeat(np.arange(P), 12)])
        vals = np.concatenate([(pr["w"][:, None, None] * vec).ravel(), vec.ravel()])
        # rows V+P…: the edge–edge distances, weight c₀ β''(q)/d_ref² (d_ref held fixed)
        ee = pr["ee"]
        enodes, evec = self._edge_jacobian(ee)
        M = len(ee["d"])
        rows = np.concatenate([rows, V + P + np.repeat(np.arange(M), 12)])
        vals = np.concatenate([vals, evec.ravel()])
        cols = np.r_[cols, cols, (3 * enodes[:, :, None] + np.arange(3)).ravel()]
        G = sparse.csr_matrix((vals, (rows, cols)), shape=(V + P + M, 3 * N))
        edge = self.edge_coefficient * barrier_second_derivative(ee["d"] / ee["dref"])
        Gam = np.r_[gam - kap / Q, kap[pr["grp"]] * v, edge / ee["dref"] ** 2]
        H = (G.T @ sparse.diags(Gam) @ G).tocsr()
        self._hess = (pr, H)
        return H

    def hessian_blocks(self, x, cells) -> np.ndarray:
        """(N,3,3) diagonal blocks H_kk of ``hessian`` (the interface of Stepper penalties)."""
        return diagonal_blocks(self.hessian(x, cells), len(x))

    def hessian_coupling(self, x, cells) -> sparse.csr_matrix:
        """(3N,3N) off-diagonal blocks H_kl (k ≠ l) of ``hessian``.

        Without them a vertex pressed on a vertex of the other sheet sees half the stiffness of
        their relative motion, and the implicit step overshoots to its mirror image (a period-2
        stall).
        """
        return off_diagonal_blocks(self.hessian(x, cells))

    def report(self, x, cells) -> dict:
        """Summary values: contact_area, contact_force, min_gap, n_pairs and ``counts()``.

        contact_area = Σ m_i over vertices within d̂ of the other sheet; contact_force =
        Σ_i (μ/2) m_i |β'(s_i)| |Σ_T w_T n_T|, the total normal force the sheets exchange (each
        vertex's own pull; the same again reaches the other sheet's triangles); min_gap the
        smallest vertex–triangle distance (inf if none within d̂); n_pairs the active vertices.
        """
        if not self.params.enabled:
            return {
                "contact_area": 0.0,
                "contact_force": 0.0,
                "min_gap": float("inf"),
                "n_pairs": 0,
                **self.counts(),
            }
        pr = self.pairs(x, cells)
        m = surface.lumped_masses(x, cells)[pr["vi"]]
        pull = np.stack(
            [np.bincount(pr["grp"], pr["w"] * pr["n"][:, a], minlength=len(m)) for a in range(3)], 1
        )
        slope = np.abs(barrier_derivative(pr["ds"] / self.dhat))
        f = 0.5 * self.params.stiffness * m * slope * np.linalg.norm(pull, axis=1)
        return {
            "contact_area": float(m.sum()),
            "contact_force": float(f.sum()),
            "min_gap": float(pr["gap"].min()) if len(pr["gap"]) else float("inf"),
            "n_pairs": int(len(pr["vi"])),
            **self.counts(),
        }

    def smallest_gap(self, x, cells) -> float:
        """The smallest gap in barrier units: min over i of s_i = d_i/d̂ and over edges of d_ab/d̂.

        s_i is the soft gap of vertex i, d_ab an active edge–edge distance; ∞: no pair within
        d̂; ≤ 0: an infinite barrier.
        """
        if not self.params.enabled:
            return float("inf")
        pr = self.pairs(x, cells)
        return float(np.min(np.r_[pr["ds"], pr["ee"]["d"]], initial=np.inf) / self.dhat)

    def clearance(self, x, cells, reach: float, facing_below: float) -> float:
        """The smallest distance/d̂, capped at ``reach``, over the pairs that might face.

        Every vertex–triangle and edge–edge pair that the search of ``pairs`` could ever see
        on these cells (no vertex in the other's k rings, sharing no vertex) counts when it
        faces or nearly does, c < ``facing_below``: c = min_f ν_f·ν_T over the triangles f at
        the vertex (vertex–triangle), c = (ω_a₀ + ω_a₁)·(ω_b₀ + ω_b₁)/4 (edge–edge); facing
        is c < 0. Fold pairs are not counted (the search of a term with ``fold_range`` 0).
        It sees every pair that ``pairs`` of such a term sees, at the same distance, so a result
        > 1 means that search finds none; ``AutoEngage`` turns it into a bound on later states
        (``GapBound``, docs/design/auto.md).

        Args:
            x: (N,3) positions.
            cells: (T,3) triangles.
            reach: the search radius R/d̂ (≥ 1); farther pairs give ``reach``.
            facing_below: the facing margin, in (0, 1].

        Returns:
            min(reach, min d/d̂) over the counted pairs, d their Euclidean distances.
        """
        x = np.asarray(x, float)
        cells = np.asarray(cells, np.int64)
        _, keys = self._setup(x, cells)
        n, R, below = len(x), reach * self.dhat, facing_below + FACING_MARGIN
        P = x[cells]
        cen, rad = bounding_spheres(P)
        i, t, _ = sphere_overlaps(x, np.full(n, R), cen, rad)  # ⊇ the pairs within R
        fa = surface.face_area_vectors(x, cells)
        nu = fa / np.linalg.norm(fa, axis=1)[:, None]
        om = surface.vertex_normals(x, cells)
        keep = np.abs(dot(x[i] - P[t, 0], nu[t])) < R  # the plane distance: ≤ the distance
        i, t = i[keep], t[keep]
        keep = dot(om[i], nu[t]) - self._fan_spread(nu, om)[i] < below  # ≤ min_f ν_f·ν_T
        i, t = i[keep], t[keep]
        keep = self._fan_min_dot(nu, i, nu[t]) < below
        i, t = i[keep], t[keep]
        keep = ~self.excluded(i, cells[t], n, keys)
        i, t = i[keep], t[keep]
        q, _ = closest_point_triangle(x[i], P[t, 0], P[t, 1], P[t, 2])
        d_vt = np.linalg.norm(x[i] - q, axis=1)
        e = surface.unique_edges(cells)
        mid, half = edge_balls(x, e)
        a, b, _ = sphere_overlaps(mid, half + 0.5 * R)  # ⊇ the edge pairs within R
        w = om[e[:, 0]] + om[e[:, 1]]
        keep = dot(w[a], w[b]) < 4 * below
        a, b = e[a[keep]], e[b[keep]]
        keep = np.all(a[:, :, None] != b[:, None, :], axis=(1, 2))  # sharing no vertex
        a, b = a[keep], b[keep]
        keep = ~(self.excluded(a[:, 0], b, n, keys) | self.excluded(a[:, 1], b, n, keys))
        a, b = a[keep], b[keep]
        r, _, _ = segment_segment_closest(x[a[:, 0]], x[a[:, 1]], x[b[:, 0]], x[b[:, 1]])
        d_ee = np.linalg.norm(r, axis=1)
        return float(min(reach, np.min(np.r_[d_vt, d_ee], initial=R) / self.dhat))

    def points_closer_than(self, x, cells, s: float) -> np.ndarray:
        """(M,3) points where the two sheets come within s·d̂ of each other.

        The vertices with soft gap s_i < s and the closest points of their candidate triangles,
        and both closest points of the edge–edge pairs within s·d̂.
        """
        if not self.params.enabled:
            return np.zeros((0, 3))
        x = np.asarray(x, float)
        pr = self.pairs(x, cells)
        close = np.flatnonzero(pr["ds"] < s * self.dhat)
        pair = np.isin(pr["grp"], close)
        feet = np.einsum("pj,pjk->pk", pr["lam"][pair], x[np.asarray(cells)[pr["t"][pair]]])
        ee = pr["ee"]
        k = ee["d"] < s * self.dhat
        on_a = x[ee["a"][k, 0]] + ee["s"][k, None] * (x[ee["a"][k, 1]] - x[ee["a"][k, 0]])
        return np.vstack([x[pr["vi"][close]], feet, on_a, on_a - ee["d"][k, None] * ee["n"][k]])

    # ------------------------------------------------------------ step limiting
    def max_step_fraction(
        self, x, dx, cells, eta: float = 0.5, reach: float | None = None
    ) -> float:
        """Largest α ∈ (0, 1] for which no pair comes closer than η times its distance.

        Along x + a·dx, 0 ≤ a ≤ α, no non-neighbouring vertex–triangle or edge–edge pair comes
        closer than η times its current distance.

        Conservative CCD: for a pair with current distance d₀ and closest points c₁, c₂, the
        plane through c₂ normal to n = (c₁ − c₂)/d₀ separates the two (convex) pieces,
        n·(y₁ − y₂) ≥ d₀ for all their points; moving their corners linearly, the distance along
        the step stays ≥ n·(y₁(a) − y₂(a)) ≥ d₀ − a·u, u = max_q n·dx_q − min_p n·dx_p (p the
        corners of the first piece, q of the second; the points move by convex combinations of
        their corners' steps), so α_pair = (1 − η) d₀ / u is safe. Only the approach along n
        counts: two sheets sliding along each other are not cut (docs/design/contact.md). Pairs
        farther than ρ = min(2 max|dx| / (1 − η), reach) are covered by
        α ≤ (1 − η) ρ / (2 max|dx|). Nearer ones are searched by each piece's own step: a pair
        whose lower distance bound exceeds α (s₁ + s₂)/(1 − η), with s the largest corner step
        of a piece, cannot limit α (``sphere_overlaps``; steps vary ~20× over a surface, so
        this finds far fewer pairs than a search of all within ρ, and the same α). Independent
        of the facing filter (a sheet passing through another has flipped facing). k-ring
        pairs, which the barrier ignores, keep ``LOCAL_ETA`` of their distance (only pairs
        sharing a vertex are left out): a fold whose sides are within k rings can close but not
        pass through itself. A disabled term does not limit (returns 1).

        Args:
            x: (N,3) positions.
            dx: (N,3) the full step.
            cells: (T,3) triangles.
            eta: kept fraction of every pair distance, in (0, 1).
            reach: ρ's cap, a length (default 2·max(h, d̂)).
        """
        if not self.params.enabled:
            return 1.0
        x = np.asarray(x, float)
        dx = np.asarray(dx, float)
        cells = np.asarray(cells, np.int64)
        _, keys = self._setup(x, cells)
        n = len(x)
        M = float(np.linalg.norm(dx, axis=1).max()) if n else 0.0
        if M == 0.0:
            return 1.0
        reach = 2.0 * max(self._length, self.dhat) if reach is None else reach
        rho = min(2.0 * M / (1.0 - eta), reach)
        alpha = min(1.0, (1.0 - eta) * rho / (2.0 * M))
        sp = np.linalg.norm(dx, axis=1)
        alpha = self._vertex_triangle_alpha(x, dx, cells, sp, alpha, eta, keys)
        alpha = self._edge_edge_alpha(x, dx, cells, sp, alpha, eta, keys)
        return float(alpha)

    def _vertex_triangle_alpha(self, x, dx, cells, sp, alpha, eta, keys) -> float:
        """``max_step_fraction``'s bound α ≤ … over the vertex–triangle pairs (sp = |dx| (N,)).

        A pair limits α only if (1 − η) d₀ < α u. With d₀ ≥ |x_i − c_T| − r_T and
        u ≤ |dx_i| + max_T |dx|, only balls of radius α|dx_i|/(1 − η) about the vertices that
        overlap balls of radius r_T + α max_T|dx|/(1 − η) about the triangles can.
        """
        P = x[cells]
        cen, rad = bounding_spheres(P)
        st = sp[cells].max(1)
        i, t, dc = sphere_overlaps(x, alpha / (1 - eta) * sp, cen, rad + alpha / (1 - eta) * st)
        keep = np.all(cells[t] != i[:, None], axis=1)
        i, t, dc = i[keep], t[keep], dc[keep]
        keep = (1 - eta) * (dc - rad[t]) < alpha * (sp[i] + st[t])
        i, t = i[keep], t[keep]
        if not len(i):
            return alpha
        q, _ = closest_point_triangle(x[i], P[t, 0], P[t, 1], P[t, 2])
        d0, u = _approach(x[i] - q, dx[i][:, None], dx[cells[t]])
        keep = (1 - eta) * d0 < alpha * u
        i, t, d0, u = i[keep], t[keep], d0[keep], u[keep]
        local = self.excluded(i, cells[t], len(x), keys)
        return min(alpha, _pair_alpha(d0, u, np.where(local, LOCAL_ETA, eta)))

    def _edge_edge_alpha(self, x, dx, cells, sp, alpha, eta, keys) -> float:
        """The same bound over edge–edge pairs: balls (midpoint, half-length), larger end step."""
        e = surface.unique_edges(cells)
        mid, half = edge_balls(x, e)
        se = np.maximum(sp[e[:, 0]], sp[e[:, 1]])
        a, b, dm = sphere_overlaps(mid, half + alpha / (1 - eta) * se)
        ea, eb = e[a], e[b]
        (a0, a1), (b0, b1) = ea.T, eb.T
        disjoint = (a0 != b0) & (a0 != b1) & (a1 != b0) & (a1 != b1)
        keep = disjoint & ((1 - eta) * (dm - half[a] - half[b]) < alpha * (se[a] + se[b]))
        ea, eb = ea[keep], eb[keep]
        if not len(ea):
            return alpha
        d0, u = _approach(
            segment_segment_offset(x[ea[:, 0]], x[ea[:, 1]], x[eb[:, 0]], x[eb[:, 1]]),
            dx[ea],
            dx[eb],
        )
        keep = (1 - eta) * d0 < alpha * u
        ea, eb, d0, u = ea[keep], eb[keep], d0[keep], u[keep]
        n = len(x)
        local = self.excluded(ea[:, 0], eb, n, keys) | self.excluded(ea[:, 1], eb, n, keys)
        return min(alpha, _pair_alpha(d0, u, np.where(local, LOCAL_ETA, eta)))


def _approach(r, d1, d2):
    """Distances d₀ = |r| (M,) of pairs and bounds u ≥ 0 (M,) on their approach rate along r/d₀.

    r = c₁ − c₂ (M,3) are the closest-point offsets, d1 (M,k,3) the corner steps of the first
    piece and d2 (M,l,3) of the second: u = max(0, max_q n·d2_q − min_p n·d1_p) with n = r/d₀;
    pairs at d₀ = 0 get u = max |d1_p − d2_q| (no direction).
    """
    d0 = np.linalg.norm(r, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.where(d0[:, None] > 0, r / d0[:, None], 0.0)
    u = np.maximum(
        0.0, np.einsum("mqk,mk->mq", d2, n).max(1) - np.einsum("mpk,mk->mp", d1, n).min(1)
    )
    touch = d0 == 0
    if touch.any():
        u[touch] = np.linalg.norm(d1[touch][:, :, None] - d2[touch][:, None], axis=-1).max((1, 2))
    return d0, u


def _pair_alpha(d0, u, eta):
    """The smallest (1 − η) d₀ / u over pairs, at most 1 (u = 0: no limit).

    η is a scalar or one kept fraction per pair.
    """
    with np.errstate(divide="ignore"):
        a = np.where(u > 0, (1.0 - eta) * d0 / u, np.inf)
    return float(min(1.0, a.min())) if len(a) else 1.0
