"""Newton–KKT in normal coordinates (``solve.newton``, docs/method.md §9): the LDLᵀ inertia
against numpy eigenvalues, the normal-turn Jacobian D against differences, quadratic
convergence from a prolate start, the same states as the flow (free and confined), and the
inertia correction at a start whose reduced Hessian is indefinite."""

import math

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.sparse as sp

from fenics_membrane.errors import InputError
from fenics_membrane.geometry import surface
from fenics_membrane.geometry.remesh import smooth_tangential
from fenics_membrane.io import read_checkpoint
from fenics_membrane.model import hessian as hs
from fenics_membrane.model.bending import DiscreteModel
from fenics_membrane.model.container import Container
from fenics_membrane.model.mesh import MembraneMesh
from fenics_membrane.params import (
    ContainerParams,
    RunParams,
    SolverParams,
    StepperParams,
    TargetParams,
)
from fenics_membrane.simulation import initial_surface, run
from fenics_membrane.solve.kkt import SymmetricFactor
from fenics_membrane.solve.newton import (
    NewtonKKT,
    NewtonParams,
    constrained_stability,
    format_history,
    newton_relax,
    normal_turn_jacobian,
    rigid_normal_modes,
)
from fenics_membrane.solve.scheme import Geometry, Scheme
from fenics_membrane.solve.solver import LinearSolver
from fenics_membrane.solve.stepper import Stepper, StepState

FREE = RunParams().replace("target", a=1.0, v=0.8).replace("container", enabled=False)


def free_params(level: int, out: str = "") -> RunParams:
    """Free ν = 0.8 from the prolate spheroid of that ν at the target area (no ramp)."""
    return FREE.replace("initial", level=level, shape="prolate").replace(
        "output", out=out or "results/none", picture=False
    )


def targets(p: RunParams):
    """(A*, V*) of a run's parameters."""
    return p.target.area, p.target.volume


@pytest.mark.parametrize("seed", [0, 1])
def test_ldlt_inertia_equals_numpy_eigenvalue_signs(seed):
    """MUMPS's LDLᵀ inertia (PETSc MatGetInertia) of a sparse symmetric indefinite matrix and
    of a KKT matrix [[A, B], [Bᵀ, 0]] equals the signs of numpy's eigenvalues (Sylvester)."""
    rng = np.random.default_rng(seed)
    n = 60
    A = sp.random(n, n, density=0.08, random_state=seed) + sp.diags(rng.normal(size=n))
    A = ((A + A.T) / 2).tocsr()
    B = rng.normal(size=(n, 3))
    K = sp.bmat([[A, sp.csr_matrix(B)], [sp.csr_matrix(B.T), sp.csr_matrix((3, 3))]]).tocsr()
    f = SymmetricFactor()
    for M in (A, K):
        ev = np.linalg.eigvalsh(M.toarray())
        assert np.min(np.abs(ev)) > 1e-8
        assert f.factor(M) == ((ev < 0).sum(), 0, (ev > 0).sum())
        b = rng.normal(size=M.shape[0])
        assert np.allclose(M @ f.solve(b), b, atol=1e-10)


def test_normal_turn_jacobian_equals_differences_of_the_normals():
    """D ψ = d/dε [Ω(x + εψω)ᵀ F] at ε = 0 with F held (central differences, ε = 10⁻⁶), on
    a perturbed level-2 ellipsoid with a force F that has tangential parts."""
    x, c = surface.ellipsoid(2, (1.3, 0.8, 1.0))
    rng = np.random.default_rng(4)
    x = x + 0.02 * rng.normal(size=x.shape)
    solver = NewtonKKT(c, len(x), 4 * math.pi, None)
    p = solver.point(x, np.array([0.3, 0.0]))
    D = normal_turn_jacobian(solver.hess, p)
    psi = rng.normal(size=len(x))
    F = p.force

    def turned(e):
        return np.einsum("ij,ij->i", surface.vertex_normals(x + e * psi[:, None] * p.omega, c), F)

    fd = (turned(1e-6) - turned(-1e-6)) / 2e-6
    assert np.abs(D @ psi - fd).max() < 1e-6 * np.abs(fd).max()
    assert np.abs(fd).max() > 1e-3 * np.abs(F).max()


def test_stationarity_is_the_scheme_measure():
    """``Point.stationarity`` is ``Scheme.stationarity`` of the same force and normals."""
    x, c = surface.ellipsoid(2, (1.3, 0.8, 1.0))
    solver = NewtonKKT(c, len(x), 4 * math.pi, 4.0)
    p = solver.point(x, np.array([0.3, -0.2]))
    geo = Geometry(x, sp.csr_matrix((len(x), len(x))), p.m, p.omega, x, np.zeros((len(x), 3, 3)))
    assert p.stationarity == pytest.approx(Scheme().stationarity(geo, p.force), rel=1e-14)


@pytest.fixture(scope="module")
def free_newton():
    """Newton from the level-3 prolate start of ν = 0.8 (x, cells, result)."""
    p = free_params(3)
    x, c = initial_surface(p)
    return x, c, newton_relax(x, c, *targets(p))


def test_quadratic_convergence_from_a_prolate_start(free_newton):
    """Free ν = 0.8, level 3, prolate start: stationarity below 10⁻⁸ with A and V held; in
    the tail (r_k < 1) r_{k+1}/r_k² stays bounded (quadratic), until the round-off floor
    (r_{k+1} < 10⁻¹⁰); fewer than 25 factorisations."""
    x, c, res = free_newton
    print(format_history(res))
    r = np.array([row.stationarity for row in res.history])
    assert res.converged and r[-1] < 1e-8
    A, V = targets(free_params(3))
    assert surface.surface_area(res.x, c) == pytest.approx(A, rel=1e-12)
    assert surface.enclosed_volume(res.x, c) == pytest.approx(V, rel=1e-12)
    tail = (r[:-1] < 1.0) & (r[1:] > 1e-10)
    assert tail.sum() >= 2
    assert np.all(r[1:][tail] / r[:-1][tail] ** 2 < 1.0)
    assert res.factorisations < 25


@pytest.fixture(scope="module")
def free_flow(tmp_path_factory):
    """The flow's free ν = 0.8 level-2 states at tol 10⁻⁶ and 10⁻⁹: {tol: (x, cells, state,
    summary)}."""
    out = {}
    for tol in (1e-6, 1e-9):
        d = str(tmp_path_factory.mktemp("flow"))
        s = run(free_params(2, d).replace("stepper", tol=tol), progress=False)
        assert s["converged"]
        out[tol] = read_checkpoint(d)[:3] + (s,)
    return out


def test_without_the_turn_term_convergence_is_linear(free_flow):
    """Leaving D out (J = WᵀHW): from the flow's state at 10⁻⁶ the first step gains only
    ×10⁻³…5·10⁻² (linear), with D it reaches the round-off floor (< 10⁻¹¹)."""
    x, c, st, _ = free_flow[1e-6]
    ratios, last = [], []
    for exact in (False, True):
        res = newton_relax(
            x,
            c,
            *targets(FREE),
            lam=(st["tension"], -st["pressure"]),
            params=NewtonParams(tol=1e-14, max_iterations=1, exact_jacobian=exact),
        )
        ratios.append(res.history[1].stationarity / res.history[0].stationarity)
        last.append(res.history[1].stationarity)
    assert 1e-3 < ratios[0] < 0.05 and last[1] < 1e-11


@pytest.mark.parametrize("tension_shift", [0.0, -40.0])
def test_stability_equals_dense_eigenvalues_on_the_constrained_complement(free_flow, tension_shift):
    """The sparse spectrum (LDLᵀ inertia, shift-invert Lanczos) against scipy's dense
    generalised eigh of QᵀWᵀHWQ, QᵀMQ, Q a basis of {Bᵀψ = 0, RᵀMψ = 0}: the flow's free level-2
    state (a minimum), and the same with λ_A lowered by 40 (a saddle: negative directions)."""
    x, c, st, _ = free_flow[1e-9]
    A, V = targets(free_params(2))
    lam = np.array([st["tension"] + tension_shift, -st["pressure"]])
    got = constrained_stability(x, c, A, V, [], lam)
    solver = NewtonKKT(c, len(x), A, V)
    p = solver.point(x, lam)
    Hn, B, _ = solver.kkt_blocks(p)
    R = rigid_normal_modes(p.x, p.omega, p.m, translations=True)
    Q = sl.null_space(np.hstack([B, p.m[:, None] * R]).T)
    mu = sl.eigh(Q.T @ Hn.toarray() @ Q, Q.T @ np.diag(p.m) @ Q, eigvals_only=True)
    nearest = np.sort(mu[np.argsort(np.abs(mu))[:6]])
    assert got.negative == int(np.sum(mu < 0)) and got.removed == R.shape[1] == 6
    assert np.allclose(got.eigenvalues, nearest, rtol=1e-8, atol=1e-8)
    assert got.kind == ("saddle" if tension_shift else "minimum") and (got.negative > 0) == bool(
        tension_shift
    )


def test_the_shift_corrects_an_indefinite_start_and_descends():
    """At the level-2 prolate start the A, V-constrained normal Hessian, rigid motions removed,
    has a negative eigenvalue (dense eigh); the first iterations shift it (σ > 0) and lower
    e_total; the run still converges."""
    p = free_params(2)
    x, c = initial_surface(p)
    solver = NewtonKKT(c, len(x), *targets(p))
    pt = solver.point(x, solver.fitted_multipliers(x))
    Hn, B, _ = solver.kkt_blocks(pt)
    R = rigid_normal_modes(x, pt.omega, pt.m, translations=True)
    Q = sl.null_space(np.hstack([B, pt.m[:, None] * R]).T)
    mu = sl.eigh(Q.T @ Hn.toarray() @ Q, Q.T @ (pt.m[:, None] * Q), eigvals_only=True)
    assert mu[0] < 0
    res = solver.relax(x)
    assert res.history[0].shift > 0 and res.history[0].factorisations > 1
    e = [row.e_total for row in res.history]
    shifted = [k for k, row in enumerate(res.history) if row.shift > 0]
    assert all(e[k + 1] < e[k] for k in shifted)
    assert res.converged


def flow_stepper(x, cells, p: RunParams, penalties, **stepper):
    """A Stepper on (x, cells) for the run's targets, no ramp (``tests/solve/test_stepper``)."""
    mesh = MembraneMesh(x, cells)
    st = Stepper(
        DiscreteModel(mesh),
        list(penalties),
        TargetParams(p.target.a, p.target.v),
        StepperParams(ramp_steps=0, **stepper),
        LinearSolver(SolverParams()),
    )
    return st, mesh.x0


def test_newton_and_flow_share_the_free_fixed_point(free_flow):
    """Free ν = 0.8 at level 2. Newton from the flow's converged state (tol 10⁻⁶) gives the
    flow's e_b to 10⁻⁸ (the flow's own e_b at tol 10⁻⁹ is the reference); the flow's normal-
    only steps from Newton's state (prolate start) stay at its e_b to 10⁻⁸ and find it
    stationary by their own measure (the dolfinx gradient) below 10⁻⁸."""
    p = free_params(2)
    x6, c6, st6, _ = free_flow[1e-6]
    res = newton_relax(x6, c6, *targets(p), lam=(st6["tension"], -st6["pressure"]))
    assert res.converged
    assert abs(hs.bending_energy(res.x, c6) / (8 * math.pi) - free_flow[1e-9][3]["e_b"]) < 1e-8

    x0, c0 = initial_surface(p)
    newton = newton_relax(x0, c0, *targets(p))
    e_newton = hs.bending_energy(newton.x, c0) / (8 * math.pi)
    stepper, x = flow_stepper(newton.x, c0, p, [], start_phase="normal", tol=1e-300, max_steps=5)
    state = StepState(
        tau=1e-3,
        tension=newton.multipliers[0],
        pressure=-newton.multipliers[1],
        area0=p.target.area,
        volume0=p.target.volume,
    )
    assert stepper.residual(x, state)[0] < 1e-8
    x1, state = stepper.run(x, state)
    assert state.step == 5
    assert abs(stepper.model.energy(x1) / (8 * math.pi) - e_newton) < 1e-8


def test_newton_finishes_the_confined_flow(tmp_path):
    """Confined (1.2, 0.8) at level 3, the default protocol: Newton from the flow's state at
    stationarity 10⁻² reaches 10⁻⁸ with A, V held, in the flow's state: e_total equal to 10⁻⁸
    to the flow's own at tol 10⁻⁹, in at most 10 iterations."""
    base = RunParams().replace("target", a=1.2, v=0.8).replace("initial", level=3)
    ref = run(
        base.replace("output", out=str(tmp_path / "ref"), picture=False).replace(
            "stepper", tol=1e-9
        ),
        progress=False,
    )
    run(
        base.replace("output", out=str(tmp_path / "far"), picture=False).replace(
            "stepper", tol=1e-2
        ),
        progress=False,
    )
    x, c, st, _ = read_checkpoint(str(tmp_path / "far"))
    wall = Container(ContainerParams())
    res = newton_relax(x, c, *targets(base), [wall], lam=(st["tension"], -st["pressure"]))
    print(format_history(res))
    assert res.converged and len(res.history) <= 11
    e_total = (hs.bending_energy(res.x, c) + wall.energy(res.x, c)) / (8 * math.pi)
    assert abs(e_total - ref["e_total"]) < 1e-8


def test_tangential_smoothing_moves_the_discrete_fixed_point_by_a_discretisation_amount():
    """One ``smooth_tangential`` pass at Newton's converged free ν = 0.8 state, then Newton
    again: converged, with e_b changed by less than 10⁻² at level 2 and by 4× less at level 3
    (measured 2.7·10⁻³, 3.5·10⁻⁴, 3.5·10⁻⁵ at levels 2–4: the vertex distribution is part of
    the discrete state, so smoothing moves it by an amount that vanishes under refinement)."""
    jumps = []
    for level in (2, 3):
        p = free_params(level)
        x, c = initial_surface(p)
        res = newton_relax(x, c, *targets(p))
        xs, _, moved = smooth_tangential(res.x, c)
        assert moved == len(x)
        again = newton_relax(xs, c, *targets(p), lam=res.multipliers)
        assert res.converged and again.converged
        jumps.append(
            abs(hs.bending_energy(again.x, c) - hs.bending_energy(res.x, c)) / (8 * math.pi)
        )
    assert 0 < jumps[0] < 1e-2 and jumps[1] < jumps[0] / 4


@pytest.mark.slow
def test_newton_finishes_a_flow_in_self_contact(tmp_path):
    """Confined (1.5, 0.7) with self-contact at level 3, remeshing below 12° (≈ 40 contact
    pairs, the flow ≈ 25 s): Newton from the flow's state at stationarity 10⁻³, with the
    container, contact and hinge terms and the contact limiter, reaches 10⁻⁸ in at most 5
    iterations, changes e_total by less than 10⁻⁸ and leaves no intersection."""
    from fenics_membrane.geometry.intersection import count_self_intersections
    from fenics_membrane.simulation import penalty_terms

    p = (
        RunParams()
        .replace("target", a=1.5, v=0.7)
        .replace("initial", level=3)
        .replace("contact", enabled=True)
        .replace("stepper", remesh_min_angle_deg=12.0, tol=1e-3)
        .replace("output", out=str(tmp_path), picture=False)
    )
    s = run(p, progress=False)
    assert s["n_pairs"] > 10
    x, c, st, _ = read_checkpoint(str(tmp_path))
    _, pen = penalty_terms(p, st["contact_h"])
    res = newton_relax(x, c, *targets(p), pen, lam=(st["tension"], -st["pressure"]))
    assert res.converged and len(res.history) <= 6
    e_total = (hs.bending_energy(res.x, c) + sum(t.energy(res.x, c) for t in pen)) / (8 * math.pi)
    assert abs(e_total - s["e_total"]) < 1e-8
    assert count_self_intersections(res.x, c) == 0


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("tol", 0.0, "newton.tol must be > 0, got 0.0"),
        ("shift_growth", 1.0, "newton.shift_growth must be > 1, got 1.0"),
        ("max_iterations", -1, "newton.max_iterations must be an integer >= 0, got -1"),
        ("smooth_every", 0.5, "newton.smooth_every must be an integer >= 0, got 0.5"),
        ("min_angle_deg", 60.0, "newton.min_angle_deg must be in [0, 60), got 60.0"),
    ],
)
def test_newton_params_name_the_bad_field(field, value, message):
    """A bad option is refused with the field, its range and the value."""
    with pytest.raises(InputError) as e:
        NewtonParams(**{field: value})
    assert str(e.value) == message


def test_a_step_that_makes_a_sliver_or_flips_a_triangle_does_not_keep_the_mesh():
    """The line search's admissibility: orientation kept, smallest angle ≥ min(1°, current)."""
    x, cells = surface.icosphere(2)
    solver = NewtonKKT(cells, len(x), 4 * math.pi, None)
    k = int(cells[0, 0])
    b, c = x[cells[0, 1]], x[cells[0, 2]]
    mid = 0.5 * (b + c)
    sliver = x.copy()
    sliver[k] = mid + 0.005 * (x[k] - mid)  # the apex almost on the opposite edge: angle < 1°
    assert surface.triangle_angles_deg(sliver, cells).min() < 1.0
    flipped = x.copy()
    flipped[k] = mid - 0.5 * (x[k] - mid)  # through the opposite edge
    nudged = x + 0.01 * np.random.default_rng(0).standard_normal(x.shape) * 0.1
    start = solver.mesh_reference(x)
    assert solver.keeps_mesh(nudged, start)
    assert not solver.keeps_mesh(sliver, start)
    assert not solver.keeps_mesh(flipped, start)
    # a mesh already below the floor may go on from its own smallest angle, not lower
    assert solver.keeps_mesh(sliver, solver.mesh_reference(sliver))
    no_floor = NewtonKKT(cells, len(x), 4 * math.pi, None, params=NewtonParams(min_angle_deg=0.0))
    assert no_floor.keeps_mesh(sliver, no_floor.mesh_reference(x))
