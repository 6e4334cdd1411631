"""Newton–KKT relaxation in normal coordinates X + ψω on the exact Hessian (docs/method.md §9).

One iteration at X with multipliers λ = (λ_A, λ_V), ω the BGN vertex normals at X:

    [ J + σM   b_A  b_V ] [ψ  ]   [ −Wᵀ∇L ]        J = WᵀHW + D,  H = ∇²L (model.hessian),
    [ b_Aᵀ     0    0   ] [δλ_A] = [ A* − A ]        b = Wᵀ∇A, Wᵀ∇V,  M = diag(m_k),
    [ b_Vᵀ     0    0   ] [δλ_V]   [ V* − V ]        D_kl = (P_k ∇_kL/|n_k|)·(∂n_k/∂x_l) ω_l,

n_k = 3∇_kV the unnormalised vertex normal: D is the turn of ω under the step acting on the
tangential force, the term that makes the step the exact Newton step of Ωᵀ∇L = 0 (without it
the convergence is linear, ×5·10⁻³ per step at level 2). The symmetric matrix (D left out) is
factored once per try by LDLᵀ (``kkt.SymmetricFactor``); its inertia, completed by the Schur
complement of the normal parts R of the rigid motions, tells whether the Hessian reduced to
the A, V and rigid-motion complement is positive definite; if not, σ is raised and the matrix
refactored. At σ = 0 the step solves the full system by GMRES preconditioned by that factor.
A backtracking line search accepts a step that lowers the ℓ1 merit W + Σ ν_j |c_j| or the
residual θ (Armijo), bounded by a largest vertex move and the contact limiter. Why each
choice: docs/design/newton.md.

    res = newton_relax(x, cells, area, volume, penalties)      # NewtonResult
    res.x, res.multipliers, res.history                          # table: format_history(res)
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from .. import compat
from ..analysis.modes import azimuthal_mode
from ..errors import DivergenceError, InputError, SolverError
from ..geometry import surface
from ..geometry.remesh import smallest_angle_deg, smooth_tangential
from ..model import hessian as hs
from .kkt import SymmetricFactor

log = logging.getLogger(__name__)
RIGID_RANK_TOL = 1e-8  # rigid normal modes with a smaller singular value are dropped


@dataclass(frozen=True)
class NewtonParams:
    """Options of ``newton_relax``."""

    tol: float = 1e-8  # stop when the stationarity (Scheme.stationarity) is below this
    constraint_tol: float = 1e-12  # ... and |A − A*|/A*, |V − V*|/V* below this
    max_iterations: int = 60
    shift_first: float = 1.0  # first σ tried when the inertia is wrong (units 1/R⁴, metric M)
    shift_growth: float = 10.0  # σ ← growth·σ until the inertia is right ...
    shift_growth_first: float = 100.0  # ... ×100 when the last iteration was not shifted
    shift_max: float = 1e10
    max_displacement: float = 1.0  # largest vertex move of a step, in mean edge lengths
    armijo: float = 1e-4  # sufficient decrease of the merit functions
    min_step: float = 1e-8  # backtracking below this step length: DivergenceError
    min_angle_deg: float = 1.0  # a step may not take the smallest triangle angle below this
    exact_jacobian: bool = True  # include D (quadratic convergence); False: WᵀHW only
    smooth_every: int = 0  # tangential smoothing after every k-th accepted step (0: never)
    smooth_until: float = 1e-3  # ... only while the stationarity is above this

    def __post_init__(self):
        """Check every field (InputError naming it)."""
        for name in ("tol", "shift_first", "max_displacement", "armijo", "min_step"):
            if not getattr(self, name) > 0:
                raise InputError(f"newton.{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.min_angle_deg < 60:
            raise InputError(f"newton.min_angle_deg must be in [0, 60), got {self.min_angle_deg}")
        for name in ("shift_growth", "shift_growth_first"):
            if not getattr(self, name) > 1:
                raise InputError(f"newton.{name} must be > 1, got {getattr(self, name)}")
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 0):
            raise InputError(
                f"newton.max_iterations must be an integer >= 0, got {self.max_iterations}"
            )
        if not (isinstance(self.smooth_every, int) and self.smooth_every >= 0):
            raise InputError(
                f"newton.smooth_every must be an integer >= 0, got {self.smooth_every}"
            )


#: a start far from equilibrium (a refined level, a flow stopped at its step limit): tangential
#: smoothing after every FAR_SMOOTH_EVERY-th step while the stationarity is above
#: FAR_SMOOTH_UNTIL (κ/R³), at most FAR_MAX_ITERATIONS (docs/design/multilevel.md)
FAR_SMOOTH_EVERY, FAR_SMOOTH_UNTIL, FAR_MAX_ITERATIONS = 3, 1.0, 150


def smoothed_while_far(params: NewtonParams) -> NewtonParams:
    """``params`` for a start far from equilibrium: the FAR_* smoothing and iteration cap.

    Normal steps alone shear the triangles over the tens of steps such a start needs; smoothing
    while the stationarity is above FAR_SMOOTH_UNTIL repairs them, and the plain Newton steps
    below it converge to the fixed point of the final mesh.
    """
    return dataclasses.replace(
        params,
        max_iterations=max(params.max_iterations, FAR_MAX_ITERATIONS),
        smooth_every=FAR_SMOOTH_EVERY,
        smooth_until=FAR_SMOOTH_UNTIL,
    )


@dataclass
class Iterate:
    """One row of the residual-per-iteration table (the state before the step)."""

    iteration: int
    stationarity: float  # Scheme.stationarity with the iterate's λ (κ/R³)
    constraint: float  # max(|A − A*|/A*, |V − V*|/V*)
    e_total: float  # (E_h + Σ P)/8π
    shift: float = 0.0  # σ of the accepted factorisation
    negative: int = 0  # negative eigenvalues of the KKT matrix at σ = 0
    factorisations: int = 0  # LDLᵀ factorisations of this iteration
    step: float = 0.0  # line-search step length α


@dataclass
class NewtonResult:
    """x (N,3), multipliers (λ_A, λ_V), converged, history (``Iterate`` per iteration)."""

    x: np.ndarray
    multipliers: np.ndarray
    converged: bool
    history: list = field(default_factory=list)
    factorisations: int = 0


@dataclass
class Point:
    """Everything an iteration needs at X with multipliers λ."""

    x: np.ndarray  # (N,3)
    lam: np.ndarray  # (2,) λ_A, λ_V (λ_V = 0 when V is free)
    omega: np.ndarray  # (N,3) vertex normals
    m: np.ndarray  # (N,) lumped masses
    grad_w: np.ndarray  # (N,3) ∇(E_h + Σ P)
    grad_c: list  # [(N,3)] ∇A, ∇V
    c: np.ndarray  # (2,) A − A*, V − V*
    energy: float  # W = E_h + Σ P

    @property
    def force(self) -> np.ndarray:
        """(N,3) ∇L = ∇W + Σ λ_j ∇c_j."""
        return self.grad_w + sum(lm * g for lm, g in zip(self.lam, self.grad_c, strict=True))

    @property
    def normal_force(self) -> np.ndarray:
        """(N,) F_k·ω_k."""
        return np.einsum("ij,ij->i", self.force, self.omega)

    def normal(self, f: np.ndarray) -> np.ndarray:
        """(N,) f_k·ω_k of a vertex field f (N,3)."""
        return np.einsum("ij,ij->i", f, self.omega)

    @property
    def stationarity(self) -> float:
        """sqrt(Σ_k (F_k·ω_k)²/m_k / Σ_k m_k), the measure of ``Scheme.stationarity``."""
        return float(np.sqrt(np.sum(self.normal_force**2 / self.m) / np.sum(self.m)))


def rigid_normal_modes(x, omega, m, translations: bool) -> np.ndarray:
    """(N,k) M-orthonormal basis of the normal parts ω·(t + a × (x − x̄)) of rigid motions.

    Rotations about the mass centre x̄ (about the origin, the container's centre, when
    ``translations`` is False), translations if asked; modes of (near) zero normal part, such as
    the rotation about a symmetry axis, are dropped (singular value < RIGID_RANK_TOL × largest).
    """
    centre = np.sum(m[:, None] * x, 0) / m.sum() if translations else np.zeros(3)
    e = np.eye(3)
    modes = [np.einsum("ij,ij->i", np.cross(e[a], x - centre), omega) for a in range(3)]
    modes += [omega[:, a] for a in range(3)] if translations else []
    R = np.sqrt(m)[:, None] * np.stack(modes, 1)
    U, s, _ = np.linalg.svd(R, full_matrices=False)
    keep = s > RIGID_RANK_TOL * s.max()
    return U[:, keep] / np.sqrt(m)[:, None]


def normal_turn_jacobian(hess: hs.HessianAssembler, p: Point) -> sp.csr_matrix:
    """(N,N) D_kl = (P_k F_k/|n_k|)·(∂n_k/∂x_l) ω_l, n_k = 3∇_kV, ∂n_k/∂x_l = 3∇²V_kl.

    The derivative of ω_k = n_k/|n_k| along x + ψω applied to the force F = ∇L: the part of
    d(Ωᵀ∇L)/dψ that WᵀHW leaves out (nonsymmetric; zero where the force is normal).
    """
    f, w = p.force, p.omega
    n = 3.0 * surface.volume_gradient(p.x, hess.cells)
    ft = f - np.einsum("ij,ij->i", f, w)[:, None] * w
    T = hs.normal_basis(3.0 * ft / np.linalg.norm(n, axis=1)[:, None])
    W = hs.normal_basis(w)
    return (T.T @ hess.volume(p.x) @ W).tocsr()


class NewtonKKT:
    """Newton–KKT iterations for one connectivity, targets and set of penalty terms."""

    def __init__(self, cells, n, area, volume, penalties=(), params: NewtonParams | None = None):
        """Set up for ``cells`` (T,3) on ``n`` vertices, targets A* (R²), V* (R³ or None)."""
        self.cells, self.area, self.volume = np.asarray(cells), area, volume
        self.penalties = list(penalties)
        self.params = params or NewtonParams()
        self.hess = hs.HessianAssembler(self.cells, n)
        self.factor = SymmetricFactor()
        self.n_held = 1 if volume is None else 2
        self.sigma_last = 0.0

    # ------------------------------------------------------------------ evaluation
    def energy(self, x) -> float:
        """W = E_h + Σ P at x (N,3)."""
        return hs.bending_energy(x, self.cells) + sum(
            t.energy(x, self.cells) for t in self.penalties
        )

    def bending_gradient(self, x) -> np.ndarray:
        """(N,3) ∇E_h (8.1) on the assembler's patterns (``hessian.bending_gradient``)."""
        y, m = surface.area_gradient(x, self.cells), surface.lumped_masses(x, self.cells)
        g = self.hess.area(x) @ (y / m[:, None]).ravel()
        g -= self.hess.mass_jacobian(x).T @ (0.5 * np.sum(y**2, 1) / m**2)
        return g.reshape(-1, 3)

    def point(self, x, lam) -> Point:
        """The iteration data at x (N,3) with multipliers lam (2,)."""
        c = self.cells
        grad_w = self.bending_gradient(x) + sum(
            (t.gradient(x, c) for t in self.penalties), np.zeros_like(x)
        )
        grad_c = [surface.area_gradient(x, c), surface.volume_gradient(x, c)]
        cv = [surface.surface_area(x, c) - self.area]
        cv.append(0.0 if self.volume is None else surface.enclosed_volume(x, c) - self.volume)
        return Point(
            x=x,
            lam=np.asarray(lam, float),
            omega=surface.vertex_normals(x, c),
            m=surface.lumped_masses(x, c),
            grad_w=grad_w,
            grad_c=grad_c[: self.n_held] + ([np.zeros_like(x)] if self.n_held == 1 else []),
            c=np.array(cv),
            energy=self.energy(x),
        )

    def fitted_multipliers(self, x) -> np.ndarray:
        """(2,) λ minimising the stationarity at x (least squares, as ``Stepper.residual``)."""
        p = self.point(x, np.zeros(2))
        w = 1.0 / np.sqrt(p.m)
        rows = np.stack([p.normal(g) * w for g in p.grad_c[: self.n_held]], 1)
        lam = np.linalg.lstsq(rows, -p.normal(p.grad_w) * w, rcond=None)[0]
        return np.r_[lam, np.zeros(2 - self.n_held)]

    def constraint(self, p: Point) -> float:
        """The relative constraint violation max_j |c_j|/target_j."""
        scale = [self.area] + ([self.volume] if self.volume is not None else [])
        return float(np.max(np.abs(p.c[: self.n_held]) / np.abs(scale)))

    def theta(self, p: Point) -> float:
        """Residual merit θ = (stationarity² + Σ_j (c_j/target_j)²)^½."""
        return math.hypot(p.stationarity, self.constraint(p))

    # ------------------------------------------------------------------ linear algebra
    def kkt_blocks(self, p: Point):
        """(WᵀHW (N,N), B (N,k) = [Wᵀ∇A, Wᵀ∇V], rhs (N+k,)) at p."""
        H = self.hess.lagrangian(p.x, p.lam[0], p.lam[1], self.penalties)
        W = hs.normal_basis(p.omega)
        Hn = (W.T @ H @ W).tocsr()
        B = np.stack([p.normal(g) for g in p.grad_c[: self.n_held]], 1)
        rhs = np.r_[-p.normal_force, -p.c[: self.n_held]]
        return 0.5 * (Hn + Hn.T), B, rhs

    @staticmethod
    def bordered(Hn, B, shift_diag=None) -> sp.csr_matrix:
        """[[Hn + diag, B], [Bᵀ, 0]] as CSR (the explicit zero block keeps one pattern)."""
        k = B.shape[1]
        A = Hn if shift_diag is None else Hn + sp.diags(shift_diag)
        return sp.bmat([[A, sp.csr_matrix(B)], [sp.csr_matrix(B.T), sp.csr_matrix((k, k))]]).tocsr()

    def reduced_positive(self, p: Point, B, inertia) -> bool:
        """Whether WᵀHW + σM is positive definite on {Bᵀψ = 0, Rᵀ M ψ = 0}.

        In([[K, R̃], [R̃ᵀ, 0]]) = In(K) + In(−R̃ᵀK⁻¹R̃) (Haynsworth), R̃ = [M R; 0]; the
        bordered matrix has N positive eigenvalues exactly when the reduced Hessian is PD.
        """
        neg, zero, pos = inertia
        if zero:
            return False
        return pos + int(np.sum(self.rigid_schur_eigenvalues(p, B) > 0)) == len(p.m)

    def rigid_schur_eigenvalues(self, p: Point, B) -> np.ndarray:
        """Eigenvalues (k,) of −R̃ᵀK⁻¹R̃, R̃ = [M R; 0], with the current factor of K (9.3)."""
        R = rigid_normal_modes(p.x, p.omega, p.m, translations=True)
        Rt = np.vstack([p.m[:, None] * R, np.zeros((B.shape[1], R.shape[1]))])
        S = -Rt.T @ self.factor.solve(Rt)
        return np.linalg.eigvalsh(0.5 * (S + S.T))

    def factor_with_shift(self, p: Point, Hn, B):
        """Factor the KKT matrix at σ = 0, then at growing σ until ``reduced_positive``.

        Returns (σ, factorisations, negative eigenvalues at σ = 0). Raises DivergenceError
        when σ exceeds ``shift_max``.
        """
        prm, sigma = self.params, 0.0
        inertia = self.factor.factor(self.bordered(Hn, B))
        count, neg0 = 1, inertia[0]
        while not self.reduced_positive(p, B, inertia):
            sigma = max(prm.shift_first, self.sigma_last / 3.0) if sigma == 0 else sigma
            growth = prm.shift_growth if self.sigma_last else prm.shift_growth_first
            sigma = sigma if count == 1 else sigma * growth
            if sigma > prm.shift_max:
                raise DivergenceError(f"inertia correction failed: shift above {prm.shift_max:g}")
            log.debug("inertia %s: shift σ = %.2e", inertia, sigma)
            inertia = self.factor.factor(self.bordered(Hn, B, sigma * p.m))
            count += 1
        self.sigma_last = sigma
        return sigma, count, neg0

    def direction(self, p: Point, Hn, B, rhs, sigma: float) -> np.ndarray:
        """(N+k,) the step (ψ, δλ): the symmetric solve, or at σ = 0 the exact Jacobian's.

        The exact system (J = WᵀHW + D) by GMRES (relative residual 10⁻¹⁰, near the LDLᵀ
        solve's own accuracy) preconditioned by the LDLᵀ factor, started from the symmetric
        step; whichever of the two has the smaller residual in the exact system is returned.
        """
        z = self.factor.solve(rhs)
        if sigma > 0 or not self.params.exact_jacobian:
            return z
        D = normal_turn_jacobian(self.hess, p)
        Jf = self.bordered((Hn + D).tocsr(), B)
        prec = sla.LinearOperator(Jf.shape, matvec=self.factor.solve)
        y, info = compat.gmres(Jf, rhs, x0=z, rtol=1e-10, atol=0.0, restart=30, maxiter=3, M=prec)
        if info != 0:
            log.debug("GMRES on the exact Jacobian: info %d", info)
        if not np.all(np.isfinite(y)):
            return z
        return y if np.linalg.norm(Jf @ y - rhs) < np.linalg.norm(Jf @ z - rhs) else z

    # ------------------------------------------------------------------ line search
    def step_bound(self, x, d) -> float:
        """Largest α ≤ 1 with max|α d_k| ≤ ``max_displacement`` × mean edge and the limiters."""
        h = float(np.mean(surface.edge_lengths(x, self.cells)))
        dmax = float(np.max(np.linalg.norm(d, axis=1)))
        alpha = min(1.0, self.params.max_displacement * h / dmax) if dmax > 0 else 1.0
        for t in self.penalties:
            if hasattr(t, "max_step_fraction"):
                alpha *= t.max_step_fraction(x, alpha * d, self.cells)
        return alpha

    def mesh_reference(self, x_old) -> tuple[np.ndarray, float]:
        """(face area vectors (T,3), angle floor) of the state x_old (N,3) a step starts from.

        The floor is min(``min_angle_deg``, the smallest angle at x_old): a step may not make a
        sliver, whose Hessian entries grow as 1/area beyond any inertia shift up to
        ``shift_max`` (docs/design/newton.md).
        """
        c = self.cells
        floor = min(self.params.min_angle_deg, smallest_angle_deg(x_old, c))
        return surface.face_area_vectors(x_old, c), floor

    def keeps_mesh(self, x, reference: tuple[np.ndarray, float]) -> bool:
        """Whether x (N,3) keeps the orientations and angle floor of ``mesh_reference``'s start."""
        n_old, floor = reference
        n_new = surface.face_area_vectors(x, self.cells)
        if not np.all(np.einsum("ij,ij->i", n_new, n_old) > 0):
            return False
        return smallest_angle_deg(x, self.cells) >= floor

    def merit(self, p: Point, nu: np.ndarray) -> float:
        """ℓ1 merit W + Σ ν_j |c_j|."""
        return p.energy + float(np.sum(nu * np.abs(p.c)))

    def line_search(self, p: Point, z: np.ndarray):
        """(new Point, α): backtracking from the bound until the ℓ1 merit or θ drops enough.

        Only steps that keep the mesh (``keeps_mesh``: orientation, angle floor) are tried.
        """
        n, prm = len(p.m), self.params
        psi, dlam = z[:n], np.r_[z[n:], np.zeros(2 - self.n_held)]
        d = psi[:, None] * p.omega
        lam_new = p.lam + dlam
        nu = 2.0 * np.abs(lam_new) + 1.0
        phi0, theta0 = self.merit(p, nu), self.theta(p)
        slope = float(p.normal(p.grad_w) @ psi) - float(np.sum(nu * np.abs(p.c)))
        reference = self.mesh_reference(p.x)
        alpha = self.step_bound(p.x, d)
        while alpha >= prm.min_step:
            x = p.x + alpha * d
            if self.keeps_mesh(x, reference):
                q = self.point(x, p.lam + alpha * dlam)
                if math.isfinite(q.energy) and (
                    self.merit(q, nu) <= phi0 + prm.armijo * alpha * min(slope, 0.0)
                    and slope < 0
                    or self.theta(q) <= (1.0 - prm.armijo * alpha) * theta0
                ):
                    return q, alpha
            alpha *= 0.5
        raise DivergenceError("line search failed: no step lowers the merit or the residual")

    # ------------------------------------------------------------------ loop
    def iterate(self, p: Point, k: int) -> tuple[Point, Iterate]:
        """One Newton–KKT step from p; returns (new point, this iteration's table row)."""
        row = Iterate(k, p.stationarity, self.constraint(p), p.energy / (8 * math.pi))
        Hn, B, rhs = self.kkt_blocks(p)
        before = self.factor.factorisations
        row.shift, _, row.negative = self.factor_with_shift(p, Hn, B)
        row.factorisations = self.factor.factorisations - before
        z = self.direction(p, Hn, B, rhs, row.shift)
        q, row.step = self.line_search(p, z)
        return q, row

    def smooth(self, q: Point, k: int) -> Point:
        """Tangential smoothing of q (``remesh.smooth_tangential``) on its schedule."""
        prm = self.params
        due = prm.smooth_every and (k + 1) % prm.smooth_every == 0
        if due and q.stationarity > prm.smooth_until:
            xs, _, moved = smooth_tangential(q.x, self.cells)
            if moved:
                return self.point(xs, q.lam)
        return q

    def converged(self, p: Point) -> bool:
        """Stationarity below ``tol`` and the constraints below ``constraint_tol``."""
        return p.stationarity < self.params.tol and self.constraint(p) < self.params.constraint_tol

    def relax(self, x, lam=None) -> NewtonResult:
        """Iterate from x (N,3) (λ: given, or fitted) to convergence or ``max_iterations``."""
        lam = self.fitted_multipliers(x) if lam is None else np.r_[lam, np.zeros(2)][:2]
        p = self.point(np.array(x, float), lam)
        res = NewtonResult(x=p.x, multipliers=p.lam, converged=False)
        for k in range(self.params.max_iterations):
            if self.converged(p):
                break
            p, row = self.iterate(p, k)
            res.history.append(row)
            log.info(format_row(row))
            p = self.smooth(p, k)
        res.history.append(
            Iterate(len(res.history), p.stationarity, self.constraint(p), p.energy / (8 * math.pi))
        )
        res.x, res.multipliers, res.converged = p.x, p.lam[: self.n_held], self.converged(p)
        res.factorisations = self.factor.factorisations
        return res


def newton_relax(
    x, cells, area: float, volume: float | None, penalties=(), lam=None, params=None
) -> NewtonResult:
    """Relax x (N,3) on cells (T,3) to Ωᵀ∇L = 0, A = ``area``, V = ``volume`` by Newton–KKT.

    Args:
        x: start positions (R).
        cells: triangles, counter-clockwise from outside.
        area: target area A* (R²).
        volume: target volume V* (R³), or None (V free).
        penalties: Container, SelfContact, HingeBarrier terms (``simulation.penalty_terms``).
        lam: start multipliers (λ_A, λ_V) = (tension, −pressure); None: least squares at x.
        params: ``NewtonParams``.

    Returns:
        ``NewtonResult`` (positions, multipliers, converged, the per-iteration history).

    Raises:
        DivergenceError: the line search or the inertia correction failed.
        SolverError: a factorisation failed.
    """
    solver = NewtonKKT(cells, len(x), area, volume, penalties, params)
    try:
        return solver.relax(x, lam)
    except sl.LinAlgError as e:
        raise SolverError(f"Newton–KKT: {e}") from None


def format_row(r: Iterate) -> str:
    """One table row: k, stationarity, constraint, e_total, σ, negative count, LDLᵀ, α."""
    return (
        f"{r.iteration:3d}  {r.stationarity:10.3e}  {r.constraint:9.2e}  {r.e_total:.12f}  "
        f"{r.shift:8.1e}  {r.negative:4d}  {r.factorisations:3d}  {r.step:6.3f}"
    )


def format_history(res: NewtonResult) -> str:
    """The residual-per-iteration table of a result (with r_{k+1}/r_k² in the last column)."""
    lines = ["  k  stationarity  constraint  e_total         shift  neg  LDL  step   r+/r²"]
    rows = res.history
    for i, r in enumerate(rows):
        ratio = ""
        if i + 1 < len(rows) and r.stationarity > 0:
            ratio = f"{rows[i + 1].stationarity / r.stationarity**2:9.2e}"
        lines.append(format_row(r) + "  " + ratio)
    return "\n".join(lines)


@dataclass
class Stability:
    """The constrained normal Hessian's spectrum at a stationary state (docs/method.md §9.2).

    ``eigenvalues``: the ``count`` eigenvalues μ nearest zero of WᵀHW ψ = μ M ψ on
    {Bᵀψ = 0, Rᵀ M ψ = 0} (A, V and the rigid normal modes R removed), ascending, 1/R⁴ (κ = 1);
    ``negative``: how many eigenvalues of that reduced problem are negative (the inertia count,
    all of them, not only those listed); ``removed``: the rigid modes removed; ``modes``: the
    azimuthal mode number of each eigenvector about the symmetry axis (``analysis.modes``).
    """

    eigenvalues: list
    negative: int
    removed: int
    modes: list = field(default_factory=list)

    @property
    def kind(self) -> str:
        """'minimum' without a negative direction, 'saddle' with one."""
        return "saddle" if self.negative else "minimum"

    def to_json(self) -> dict:
        """{kind, negative, eigenvalues, azimuthal_modes, removed_rigid_modes} for summary.json."""
        return {
            "kind": self.kind,
            "negative": self.negative,
            "eigenvalues": self.eigenvalues,
            "azimuthal_modes": [mode.to_json() for mode in self.modes],
            "removed_rigid_modes": self.removed,
        }


def constrained_stability(
    x, cells, area: float, volume: float | None, penalties, lam, count: int = 6
) -> Stability:
    """The ``Stability`` of x (N,3) with multipliers lam (λ_A, λ_V), one LDLᵀ at σ = 0.

    The bordered matrix K = [[WᵀHW, C], [Cᵀ, 0]], C = [B, M R] (N × c), has inertia
    In(reduced) + (c, 0, c) (Haynsworth), so its negative count minus c is the reduced
    problem's; the eigenvalues nearest zero by Lanczos shift-invert at σ = 0 with K⁻¹ as the
    constrained inverse. Why the rigid modes go: docs/design/newton.md (inertia section).
    """
    solver = NewtonKKT(cells, len(x), area, volume, penalties)
    p = solver.point(np.asarray(x, float), np.r_[lam, np.zeros(2)][:2])
    negative, mu, vec, removed = reduced_spectrum(solver, solver.factor, p, count)
    modes = [azimuthal_mode(vec[:, j], p.x, cells) for j in range(len(mu))]
    return Stability([float(v) for v in mu], negative, removed, modes)


def reduced_spectrum(solver: NewtonKKT, factor: SymmetricFactor, p: Point, count: int):
    """(negative count, eigenvalues (k,) ascending, eigenvectors (N, k), rigid modes removed).

    Of WᵀHW ψ = μ M ψ on {Bᵀψ = 0, Rᵀ M ψ = 0} at the point p, by one LDLᵀ (with ``factor``) of
    K = [[WᵀHW, C], [Cᵀ, 0]], C = [B, M R]: the reduced negative count is K's minus the c
    columns of C, the k ≤ ``count`` eigenvalues nearest 0 by shift-invert Lanczos with K⁻¹.
    """
    Hn, B, _ = solver.kkt_blocks(p)
    R = rigid_normal_modes(p.x, p.omega, p.m, translations=True)
    C = np.hstack([B, p.m[:, None] * R])
    n, c = len(p.m), C.shape[1]
    neg, zero, _ = factor.factor(NewtonKKT.bordered(Hn, C))
    if zero:
        raise SolverError("constrained Hessian singular at σ = 0: no stability count")

    def inverse(b):
        return factor.solve(np.r_[b, np.zeros(c)])[:n]

    k = min(count, n - c - 2)
    op = sla.LinearOperator((n, n), matvec=inverse, dtype=float)
    mu, vec = sla.eigsh(Hn, k=k, M=sp.diags(p.m), sigma=0.0, OPinv=op, which="LM", tol=1e-10)
    order = np.argsort(mu)
    return int(neg - c), mu[order], vec[:, order], R.shape[1]
