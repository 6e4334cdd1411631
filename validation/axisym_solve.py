"""Constrained minimisation of the axisymmetric Helfrich energy (numpy/scipy only).

Problem: minimise (E + P_c + P_s)/(8π) over the generating-curve parameters x of
``axisym_curve`` subject to the equality constraints A(x) = A*, V(x) = V* (relative residuals).
E is the bending energy ∫2H² dA, P_c the optional soft-container penalty (μ_c/2)∫(|x| − 1)_+² dA
(container of radius 1 centred at z = 0; the curve's offset z_off along the axis is a free
parameter, so the container centre relative to the vesicle is optimised, not fixed by symmetry),
P_s the optional short-range branch repulsion.

Solver: SLSQP with exact gradients to get close, then Newton–KKT polish with a Hessian of the
Lagrangian from central differences of the exact gradient, solving
[[H, Jᵀ], [J, 0]] (δx, λ) = −(∇f, c); converged when the KKT residual ‖∇f + Jᵀλ‖ < tol_grad and
|c| < tol_con. Near the optimum the polish converges quadratically (up to the FD Hessian error).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from . import axisym_curve as ac

log = logging.getLogger(__name__)
EIGHT_PI = 8.0 * np.pi


@dataclass(frozen=True)
class Container:
    """Soft spherical container of radius 1 at the origin: penalty (μ_c/2)∫(|x| − 1)_+² dA.

    Args:
        mu_c: stiffness μ_c in units κ = R = 1 (> 0).
    """

    mu_c: float = 1e3

    def __post_init__(self):
        if not self.mu_c > 0:
            raise ValueError(f"mu_c (container stiffness, units kappa=R=1) must be > 0, got {self.mu_c}")


@dataclass(frozen=True)
class Repulsion:
    """Branch repulsion μ_s Σ L² w_i w_j χ φ(d_ij), active below the distance d_hat.

    Args:
        mu_s: strength (≥ 0; 0 switches it off).
        d_hat: range d̂ (> 0, in units of the container radius).
    """

    mu_s: float = 1e2
    d_hat: float = 0.03

    def __post_init__(self):
        if self.mu_s < 0:
            raise ValueError(f"mu_s (branch repulsion strength) must be >= 0, got {self.mu_s}")
        if not self.d_hat > 0:
            raise ValueError(f"d_hat (branch repulsion range) must be > 0, got {self.d_hat}")


@dataclass(frozen=True)
class Problem:
    """Targets A* = a·4π, V* = v·4π/3 and the optional container and repulsion terms."""

    disc: ac.Discretisation
    a: float
    v: float
    container: Container | None = None
    repulsion: Repulsion | None = None

    def __post_init__(self):
        if not self.a > 0 or not self.v > 0:
            raise ValueError(f"a and v (area/4pi, volume/(4pi/3)) must be > 0, got a={self.a}, v={self.v}")
        if self.v > self.a ** 1.5:
            raise ValueError(f"v={self.v} > a^(3/2)={self.a ** 1.5:.6g}: reduced volume above 1 violates "
                             "the isoperimetric inequality")
        if self.container is not None and not self.disc.with_offset:
            raise ValueError("a container needs Discretisation(with_offset=True) (z_off is free)")

    @property
    def A_target(self):
        return 4.0 * np.pi * self.a

    @property
    def V_target(self):
        return 4.0 * np.pi / 3.0 * self.v

    def objective(self, x):
        """(E + P_c + P_s)/(8π) and gradient."""
        cv = ac.evaluate_curve(self.disc, x)
        f, g = ac.bending_energy(cv)
        if self.container is not None:
            p, gp = ac.container_penalty(cv, self.container.mu_c)
            f, g = f + p, g + gp
        if self.repulsion is not None and self.repulsion.mu_s > 0:
            p, gp = ac.repulsion_penalty(cv, self.repulsion.mu_s, self.repulsion.d_hat)
            f, g = f + p, g + gp
        if not np.isfinite(f):
            return 1e10, np.zeros_like(g)
        return f / EIGHT_PI, g / EIGHT_PI

    def constraints(self, x):
        """Relative residuals (A/A* − 1, V/V* − 1), shape (2,), and Jacobian (2, n)."""
        cv = ac.evaluate_curve(self.disc, x)
        A, gA = ac.area(cv)
        V, gV = ac.volume(cv)
        return (np.array([A / self.A_target - 1.0, V / self.V_target - 1.0]),
                np.vstack([gA / self.A_target, gV / self.V_target]))


@dataclass
class SolveInfo:
    """Outcome of ``minimise``: converged flag, KKT residual, constraint residual, iterations."""

    converged: bool
    kkt: float
    con: float
    slsqp_iter: int
    newton_iter: int
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(2))
    min_eig_reduced: float = np.nan


def _multipliers(g, J):
    lam, *_ = np.linalg.lstsq(J.T, -g, rcond=None)
    return lam


def _hessian(prob: Problem, x, lam, h=1e-6):
    n = len(x)
    H = np.empty((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = h * max(1.0, abs(x[k])) if k == 0 else h
        gp = prob.objective(x + e)[1] + lam @ prob.constraints(x + e)[1]
        gm = prob.objective(x - e)[1] + lam @ prob.constraints(x - e)[1]
        H[:, k] = (gp - gm) / (2 * e[k])
    return 0.5 * (H + H.T)


def _reduced_min_eig(H, J):
    """Smallest eigenvalue of H on the null space of J (second-order optimality check)."""
    _, _, Vt = np.linalg.svd(J)
    Z = Vt[J.shape[0]:].T
    return float(np.linalg.eigvalsh(Z.T @ H @ Z).min())


def minimise(prob: Problem, x0, *, slsqp_iter=400, newton_iter=25, tol_grad=1e-9, tol_con=1e-11):
    """Minimise prob from x0; returns (x, SolveInfo). Raises nothing: check ``info.converged``."""
    x = np.asarray(x0, float).copy()
    cons = {"type": "eq", "fun": lambda y: prob.constraints(y)[0], "jac": lambda y: prob.constraints(y)[1]}
    nit = 0
    if slsqp_iter > 0:
        res = minimize(lambda y: prob.objective(y), x, jac=True, method="SLSQP", constraints=[cons],
                       options={"maxiter": slsqp_iter, "ftol": 1e-13})
        x, nit = res.x, res.nit
        log.debug("SLSQP: %s after %d iterations, f=%.10f", res.message, res.nit, res.fun)
    f, g = prob.objective(x)
    c, J = prob.constraints(x)
    lam = _multipliers(g, J)
    kkt = np.linalg.norm(g + J.T @ lam)
    it = 0
    H = None
    n = len(x)
    for it in range(1, newton_iter + 1):
        if kkt < tol_grad and np.abs(c).max() < tol_con:
            it -= 1
            break
        H = _hessian(prob, x, lam)
        Kmat = np.block([[H, J.T], [J, np.zeros((2, 2))]])
        sol = np.linalg.lstsq(Kmat, -np.concatenate([g + J.T @ lam, c]), rcond=1e-14)[0]
        dx, dlam = sol[:n], sol[n:]
        merit0 = np.hypot(kkt, np.linalg.norm(c))
        t = 1.0
        while t > 1e-4:
            xt = x + t * dx
            ft, gt = prob.objective(xt)
            ct, Jt = prob.constraints(xt)
            lt = lam + t * dlam
            kt = np.linalg.norm(gt + Jt.T @ lt)
            if np.isfinite(ft) and np.hypot(kt, np.linalg.norm(ct)) < merit0 * (1 - 1e-4 * t):
                break
            t *= 0.5
        else:
            log.debug("Newton polish: no decrease of the KKT residual at iteration %d", it)
            break
        x, f, g, c, J, lam, kkt = xt, ft, gt, ct, Jt, lt, kt
        lam = _multipliers(g, J)
        kkt = np.linalg.norm(g + J.T @ lam)
        log.debug("Newton %d: f=%.12f kkt=%.2e con=%.2e step=%g", it, f, kkt, np.abs(c).max(), t)
    converged = bool(kkt < tol_grad and np.abs(c).max() < tol_con)
    mineig = _reduced_min_eig(H, J) if H is not None else np.nan
    return x, SolveInfo(converged, float(kkt), float(np.abs(c).max()), nit, it, lam, mineig)
