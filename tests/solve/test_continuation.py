"""Continuation in the targets (``solve.continuation``, docs/method.md §10): the tangent
against a difference of converged states, a path that reaches its targets where Newton from
scratch lands, and a loss of stability located by bisection (dense eigenvalues on both sides)."""

import math

import numpy as np
import pytest
import scipy.linalg as sl

from fenics_membrane.geometry import surface
from fenics_membrane.model import hessian as hs
from fenics_membrane.params import RunParams
from fenics_membrane.simulation import initial_surface
from fenics_membrane.solve.continuation import (
    Continuation,
    ContinuationParams,
    LinePath,
    write_path_csv,
)
from fenics_membrane.solve.newton import NewtonKKT, NewtonParams, newton_relax, rigid_normal_modes

FREE = (
    RunParams()
    .replace("target", a=1.0, v=0.8)
    .replace("container", enabled=False)
    .replace("initial", level=2, shape="prolate")
)


@pytest.fixture(scope="module")
def free_start():
    """Newton's converged free ν = 0.8 state at level 2 (prolate start): x, cells, λ, A*, V*."""
    x, c = initial_surface(FREE)
    A, V = FREE.target.area, FREE.target.volume
    res = newton_relax(x, c, A, V, (), None, NewtonParams(tol=1e-10))
    assert res.converged
    return res.x, c, res.multipliers, A, V


def v_path(start, nu_end: float) -> LinePath:
    """The path in V at fixed A from ν = 0.8 to ``nu_end`` (a = 1: ν = v)."""
    _, _, _, A, V = start
    return LinePath((A, V), (A, nu_end / 0.8 * V))


def dense_spectrum(x, c, targets, lam):
    """All eigenvalues of WᵀHW on {Bᵀψ = 0, RᵀMψ = 0} (dense generalised eigh, null space)."""
    solver = NewtonKKT(c, len(x), *targets)
    p = solver.point(x, lam)
    Hn, B, _ = solver.kkt_blocks(p)
    R = rigid_normal_modes(p.x, p.omega, p.m, translations=True)
    Q = sl.null_space(np.hstack([B, p.m[:, None] * R]).T)
    return sl.eigh(Q.T @ Hn.toarray() @ Q, Q.T @ (p.m[:, None] * Q), eigvals_only=True)


def test_the_tangent_equals_a_difference_of_converged_states(free_start):
    """dX/ds·ω and dλ/ds from the one extra back-substitution against (X(ε) − X(0))·ω/ε of two
    Newton-converged states (ε = 2·10⁻³, 10⁻³ in s, ν 0.8 → 0.7): the difference falls at first
    order in ε (the quotient's own error), below 10⁻³ of |dX/ds| at ε = 10⁻³."""
    x, c, lam, *_ = free_start
    cont = Continuation(c, len(x), v_path(free_start, 0.7), (), ContinuationParams(tol=1e-11))
    st = cont.state(0.0, x, lam)
    dx, dlam = cont.tangent(st)
    omega = surface.vertex_normals(x, c)
    tangent = np.einsum("ij,ij->i", dx, omega)
    errors = []
    for eps in (2e-3, 1e-3):
        xe, le, *_ = cont.correct(x, lam, eps, allowed=0)
        fd = np.einsum("ij,ij->i", xe - x, omega) / eps
        errors.append(np.abs(fd - tangent).max() / np.abs(tangent).max())
        assert np.allclose((le - lam) / eps, dlam, rtol=20 * eps)
    assert errors[1] < 1e-3 and 1.8 < errors[0] / errors[1] < 2.2


def test_the_path_reaches_its_targets_where_newton_from_scratch_lands(free_start, tmp_path):
    """ν 0.8 → 0.75 (stable all the way): the path ends at s = 1 on the targets, stationary, a
    minimum, Δs adapted (more than one step size); Newton from the ν = 0.8 state straight to
    ν = 0.75 reaches the same state up to the vertex distribution, which Newton's normal steps
    take along (e_b within 10⁻³; tangential smoothing moves the level-2 fixed point by
    2.7·10⁻³, docs/design/newton.md). path.csv holds one row per point."""
    x, c, lam, A, _ = free_start
    path = v_path(free_start, 0.75)
    cont = Continuation(c, len(x), path, (), ContinuationParams(tol=1e-10))
    res = cont.run(x, lam, 0.0, 1.0)
    end = res.points[-1]
    assert res.reached and end.s == 1.0 and not res.crossings
    assert abs(end.v - 0.75) < 1e-10 and abs(end.a - 1.0) < 1e-10
    assert all(q.negative == 0 for q in res.points) and end.lowest > 0
    s = np.array([q.s for q in res.points])
    assert len(np.unique(np.round(np.diff(s), 12))) > 1
    scratch = newton_relax(x, c, A, path.at(1.0)[1], (), lam, NewtonParams(tol=1e-10))
    assert scratch.converged
    e_scratch = hs.bending_energy(scratch.x, c) / (8 * math.pi)
    assert abs(e_scratch - end.e_b) < 1e-3
    write_path_csv(res.points, tmp_path / "path.csv")
    rows = (tmp_path / "path.csv").read_text().splitlines()
    assert len(rows) == len(res.points) + 1 and rows[0].startswith("s,a,v,e_total")


def test_a_loss_of_stability_is_located_by_bisection(free_start):
    """ν 0.8 → 0.7 at level 2: the prolate branch loses stability on the way (the reduced
    negative count rises); six bisections bracket the crossing to < 2·10⁻³ in s, and dense
    eigenvalues (an independent solve) agree: none negative before, the recorded count after."""
    x, c, lam, *_ = free_start
    path = v_path(free_start, 0.7)
    prm = ContinuationParams(tol=1e-10, switch=False)
    res = Continuation(c, len(x), path, (), prm).run(x, lam, 0.0, 1.0)
    assert len(res.crossings) == 1 and not res.reached
    cr = res.crossings[0]
    lo, hi = cr.bracket
    assert 0 < cr.s_after - cr.s_before < 2e-3 and cr.kind == "bifurcation"
    mu_lo = dense_spectrum(lo.x, c, path.at(lo.s), lo.lam)
    mu_hi = dense_spectrum(hi.x, c, path.at(hi.s), hi.lam)
    assert np.sum(mu_lo < 0) == cr.negative_before == 0
    assert np.sum(mu_hi < 0) == cr.negative_after > 0
    assert np.isclose(mu_lo.min(), cr.eigenvalue_before, rtol=1e-6)
    assert np.isclose(mu_hi.min(), cr.eigenvalue_after, rtol=1e-6)


def test_the_critical_mode_is_labelled_about_z_through_the_mass_centre(free_start):
    """ψ = ρ³ cos 3φ about the z axis through the mass centre of the prolate state moved off the
    origin by (0.5, −0.3, 0.1): m = 3 (analysis.modes; about the z axis through the origin the
    rings cut across the field and the label is 2)."""
    x, c, *_ = free_start
    d = x - np.mean(x, axis=0)
    rho, phi = np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])
    cont = Continuation(c, len(x), v_path(free_start, 0.7))
    assert cont.mode_number(x + [0.5, -0.3, 0.1], rho**3 * np.cos(3 * phi)) == 3
