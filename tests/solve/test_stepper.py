"""Gradient flow: fixed points, constrained relaxation, monotone energy, both schemes."""

import math

import numpy as np
import pytest

from fenics_membrane.geometry import surface
from fenics_membrane.model.bending import DiscreteModel
from fenics_membrane.model.container import Container
from fenics_membrane.model.mesh import MembraneMesh
from fenics_membrane.params import ContainerParams, SolverParams, StepperParams, TargetParams
from fenics_membrane.solve.remesh_policy import RemeshParams, RemeshPolicy
from fenics_membrane.solve.solver import LinearSolver
from fenics_membrane.solve.stepper import Stepper, StepState

REMESH = RemeshParams()

FREE = Container(ContainerParams(enabled=False))


def relax(x, cells, target, penalties=(FREE,), **stepper):
    mesh = MembraneMesh(x, cells)
    stepper.setdefault("ramp_steps", 0)  # targets enforced from the first step
    st = Stepper(
        DiscreteModel(mesh),
        list(penalties),
        target,
        StepperParams(**stepper),
        LinearSolver(SolverParams()),
    )
    x1, state = st.run(mesh.x0)
    return st, mesh.x0, x1, state


def energies(state):
    return np.array([h[2] for h in state.history])


def test_sphere_stays_a_sphere():
    x, c = surface.icosphere(3)
    target = TargetParams(surface.surface_area(x, c) / (4 * math.pi))
    st, x0, x1, state = relax(x, c, target, max_steps=50)
    # the icosphere is not exactly a discrete critical point (its 12 valence-5 vertices), so it
    # settles into a nearby one: round to 3e-3 (the valence-5 vertices sink by 0.17 % at level 3),
    # energy moved by < 1e-3
    r = np.linalg.norm(x1 - x1.mean(0), axis=1)
    assert state.converged
    assert np.ptp(r) / r.mean() < 3e-3
    assert abs(energies(state)[-1] - 0.9955600) < 1e-3


def test_ellipsoid_relaxes_to_sphere_with_area_held():
    x, c = surface.ellipsoid(3, (1.0, 0.9, 1.25), area=4 * math.pi)
    st, x0, x1, state = relax(x, c, TargetParams(1.0), max_steps=300)
    assert state.converged
    assert surface.surface_area(x1, st.cells) == pytest.approx(4 * math.pi, rel=1e-10)
    r = np.linalg.norm(x1 - x1.mean(0), axis=1)
    assert np.ptp(r) / r.mean() < 2e-2  # round (the mesh is level 3)
    assert surface.reduced_volume(x1, st.cells) > 0.995
    e = energies(state)
    assert e[-1] < 1.0 and e[-1] > 0.99  # the level-3 icosphere's value: 0.99556
    assert np.all(np.diff(e) <= 1e-5 * e[:-1])  # monotone up to the accepted BGN slack


def test_no_penalty_terms_is_a_disabled_container():
    """A stepper given no penalty terms at all (the Python API's free membrane) takes the same
    steps as one with a disabled container (it used to fail building the empty C blocks)."""
    x, c = surface.ellipsoid(2, (1.0, 0.9, 1.25), area=4 * math.pi)
    runs = [relax(x, c, TargetParams(1.0, 0.95), penalties=p, max_steps=40) for p in ((), (FREE,))]
    (_, _, x_none, s_none), (_, _, x_free, s_free) = runs
    assert s_none.step == s_free.step and np.array_equal(x_none, x_free)


@pytest.mark.parametrize("scheme", ["bgn", "dziuk"])
def test_near_sphere_equilibrium_holds_both_constraints(scheme):
    nu = 0.99
    x, c = surface.ellipsoid(3, (1, 1, surface.spheroid_aspect(nu, "prolate")), area=4 * math.pi)
    st, x0, x1, state = relax(
        x,
        c,
        TargetParams(1.0, nu),
        max_steps=300 if scheme == "bgn" else 60,
        tol=1e-6 if scheme == "bgn" else 1e-3,
    )
    assert surface.surface_area(x1, st.cells) == pytest.approx(4 * math.pi, rel=1e-10)
    assert surface.enclosed_volume(x1, st.cells) == pytest.approx(nu * 4 * math.pi / 3, rel=1e-10)
    e = energies(state)
    assert e[-1] < e[0]
    if scheme == "bgn":
        assert state.converged and state.stationarity < 1e-6
        assert np.all(np.diff(e) <= 1e-5 * e[:-1])
        # small deformations cost e_b − 1 ≈ 2(1 − ν) (docs/method.md §3.2), on top of the L3 offset
        assert 0.5 * 2 * (1 - nu) < e[-1] - 0.99556 < 2 * 2 * (1 - nu)
        assert surface.triangle_angles_deg(x1, st.cells).min() > 30


@pytest.mark.parametrize("stall_steps, phase", [(0, "normal"), (1000, "bgn")])
def test_bgn_stall_hands_over_to_normal_steps(stall_steps, phase):
    """With the tangential-motion switch out of reach, only the stall rule (no 0.7× drop of
    the residual in ``bgn_stall_steps`` post-ramp steps) moves BGN to normal-only steps."""
    x, c = surface.ellipsoid(2, (1.0, 1.0, 1.3), area=4 * math.pi)
    st, _, _, state = relax(
        x, c, TargetParams(1.0), max_steps=2, normal_switch_steps=10**6, bgn_stall_steps=stall_steps
    )
    assert state.phase == phase


def test_anderson_point_must_keep_the_angle_floor():
    """The Anderson-mixed point replaces a step only if it passes the step's own checks: one
    that squashes a triangle below min_angle_deg (even with a lower energy) is refused —
    otherwise every later trial, however small, fails the angle test (a stalled run)."""
    st, x, state = _free_sphere_stepper()
    k = st.cells[0]
    squashed = x.copy()
    squashed[k[0]] = 0.98 * x[k[1]] + 0.02 * x[k[0]]  # corner k0 onto the edge's end: a sliver
    assert surface.triangle_angles_deg(squashed, st.cells).min() < st.params.min_angle_deg
    st.mixer.mix = lambda x_prev, x_step: squashed
    st.total_energy = lambda y, geo=None: 0.0  # the energy test alone would accept it
    assert st._accelerate(x, x, state) is x
    st.mixer.mix = lambda x_prev, x_step: x * 1.0  # a regular point is taken
    assert st._accelerate(x, x, state) is not x


def test_anderson_point_must_not_raise_the_energy_above_the_plain_step():
    """The mixed point is kept only if its energy is no higher than the plain step's: a
    tolerance of 10⁻⁶ relative let accepted mixed points raise the energy every few steps and a
    level-4 run wander at a flat energy (docs/design/stepping.md)."""
    st, x, state = _free_sphere_stepper()
    st.mixer.mix = lambda x_prev, x_step: x * 1.0
    st.total_energy = lambda y, geo=None: state.energy * (1 + 1e-9)  # slightly uphill
    assert st._accelerate(x, x, state) is x
    st.total_energy = lambda y, geo=None: state.energy * (1 - 1e-9)  # slightly downhill
    assert st._accelerate(x, x, state) is not x


def _free_sphere_stepper():
    """A stepper on the level-2 icosphere (area only, no penalties), its positions and a state."""
    mesh = MembraneMesh(*surface.icosphere(2))
    st = Stepper(
        DiscreteModel(mesh),
        [FREE],
        TargetParams(a=1.0, v=None),
        StepperParams(ramp_steps=0),
        LinearSolver(SolverParams()),
    )
    return st, mesh.x0, _state_at(st, mesh.x0)


def _state_at(st, x):
    return StepState(
        area0=surface.surface_area(x, st.cells),
        volume0=surface.enclosed_volume(x, st.cells),
        energy=1.0,
        ramp_s=1.0,
    )


def _sliver_sphere(min_angle):
    """Level-2 icosphere with one vertex slid along an edge until the smallest triangle angle is
    ≈ min_angle (degrees)."""
    x, c = surface.icosphere(2)
    k0, k1 = c[0][0], c[0][1]
    fracs = np.linspace(0.0, 0.99, 400)
    angles = []
    for f in fracs:
        y = x.copy()
        y[k0] = (1 - f) * x[k0] + f * x[k1]
        angles.append(surface.triangle_angles_deg(y, c).min())
    f = fracs[np.argmin(np.abs(np.array(angles) - min_angle))]
    y = x.copy()
    y[k0] = (1 - f) * x[k0] + f * x[k1]
    return y, c


def _remeshing_stepper(x, c, target=None, **params):
    """Free stepper remeshing below 12° (no ramp unless ``ramp_steps`` is given); target: the
    mesh's own area unless given."""
    target = target or TargetParams(a=surface.surface_area(x, c) / (4 * math.pi))
    return Stepper(
        DiscreteModel(MembraneMesh(x, c)),
        [FREE],
        target,
        StepperParams(**{"ramp_steps": 0, "remesh_min_angle_deg": 12.0, **params}),
        LinearSolver(SolverParams()),
        model_factory=rebuild,
    )


def rebuild(xs, cs):
    """The model factory of a remeshing stepper."""
    return DiscreteModel(MembraneMesh(xs, cs))


def _sliver_mid_ramp():
    """A 9° sliver sphere (remesh threshold 12°) growing towards 1.2 A, 0.9 V over a 10-step ramp:
    (stepper factory, state at ramp progress 0.3 whose targets there are the sphere's own A, V,
    A, V, and the sphere's raw remesh (unprojected), with its cells)."""
    x, c = _sliver_sphere(9.0)
    A, V = surface.surface_area(x, c), surface.enclosed_volume(x, c)
    target = TargetParams(a=1.2 * A / (4 * math.pi), v=0.9 * V / (4 * math.pi / 3))
    make = lambda: _remeshing_stepper(x, c, target=target, ramp_steps=10)
    st = make()
    state = StepState(
        area0=(A - 0.3 * st.target.area) / 0.7,
        volume0=(V - 0.3 * st.target.volume) / 0.7,
        energy=1.0,
        ramp_s=0.3,
        step=5,
    )
    raw, raw_cells, _ = _raw_remesh(st)
    return make, state, A, V, raw, raw_cells


def _raw_remesh(st):
    """The stepper's start mesh remeshed at its mean edge, aiming at 17°, not projected."""
    x0 = st.model.mesh.x0
    h = surface.edge_lengths(x0, st.cells).mean()
    return st.remesh_policy.remesh_keeping_gaps(x0, st.cells, h, min_angle_deg=17.0, max_passes=3)


def test_normal_steps_remesh_only_at_the_angle_floor():
    """Normal-only steps keep the mesh (a remesh restarts the tangential relaxation) — unless a
    triangle is within floor_band_deg of min_angle_deg (5°), where every trial moving it is
    rejected and the run sat at τ ~ 1e-14 until it collapsed ((1.6, 0.9) level 4). Such floor
    remeshes have their own budget: they happen after the two post-ramp remeshes are spent."""
    for angle, remeshed in ((9.0, False), (5.0 + 0.5 * REMESH.floor_band_deg, True)):
        x, c = _sliver_sphere(angle)
        st = _remeshing_stepper(x, c)
        state = _state_at(st, st.model.mesh.x0)
        state.phase, state.step = "normal", 100
        state.remeshes_after_ramp = 2  # post-ramp budget spent
        x0 = st.model.mesh.x0
        before = surface.triangle_angles_deg(x0, st.cells).min()
        assert abs(before - angle) < 0.3
        y = st.maybe_remesh(x0, state)
        assert (y is not x0) == remeshed and state.remeshes == state.floor_remeshes == int(remeshed)
        if remeshed:
            assert surface.triangle_angles_deg(y, st.cells).min() > before + 5


def test_stalled_normal_phase_is_remeshed_whatever_its_angles():
    """A normal-only phase whose residual has not dropped 0.7× (nor its energy) in
    normal_stall_steps steps is remeshed although its 9° triangle is above the floor band and the
    post-ramp budget is spent; the stall counter restarts, and after stall_remeshes_max such
    remeshes it is left alone."""
    stall, budget = REMESH.normal_stall_steps, REMESH.stall_remeshes_max
    x, c = _sliver_sphere(9.0)
    for since, tried, remeshed in ((stall - 1, 0, False), (stall, 0, True), (stall, budget, False)):
        st = _remeshing_stepper(x, c)
        state = _state_at(st, st.model.mesh.x0)
        state.phase, state.step, state.remeshes_after_ramp = "normal", 500, 2
        state.normal_best, state.normal_best_step, state.stall_remeshes = 1e-3, 500 - since, tried
        state.normal_best_energy = 1.0
        x0 = st.model.mesh.x0
        y = st.maybe_remesh(x0, state)
        assert (y is not x0) == remeshed and state.remeshes == int(remeshed)
        if remeshed:
            assert state.stall_remeshes == 1 and state.normal_best_step == 500
            assert surface.triangle_angles_deg(y, st.cells).min() > 14


def test_a_falling_energy_is_progress_for_the_stall_test():
    """A normal-only step counts as progress if its residual fell 0.7× or its energy fell by
    stall_energy_drop relative (a slowly descending fold); a flat energy with a flat residual
    is not; a BGN step clears the reference."""
    note_normal_progress = RemeshPolicy(REMESH, StepperParams(), []).note_progress
    drop = REMESH.stall_energy_drop
    state = StepState(step=300, stationarity=0.9, energy=10.0 * (1 - 2 * drop))
    state.normal_best, state.normal_best_step, state.normal_best_energy = 1.0, 100, 10.0
    note_normal_progress(state, "normal")
    assert state.normal_best_step == 300 and state.normal_best_energy == state.energy
    state.step, state.energy = 301, state.energy * (1 - 0.1 * drop)
    note_normal_progress(state, "normal")
    assert state.normal_best_step == 300  # flat: no progress
    state.step, state.stationarity = 302, 0.5  # 0.5 < 0.7 · 0.9
    note_normal_progress(state, "normal")
    assert (state.normal_best_step, state.normal_best) == (302, 0.5)
    note_normal_progress(state, "bgn")
    assert state.normal_best == math.inf


def test_start_mesh_below_the_remesh_threshold_is_remeshed_first():
    """A start mesh with a 9° triangle (threshold 12°) is remeshed before the first step, and the
    caller's on_step sees the new cells (a step that switches to normal-only steps at once would
    otherwise keep the sliver for the whole run). The ramp starts from the remeshed surface's area
    and volume (the remesh moves them; a ramp then restores them gradually, not in one step)."""
    x, c = _sliver_sphere(9.0)
    st = _remeshing_stepper(x, c, max_steps=1)
    seen = []
    A_start = surface.surface_area(st.model.mesh.x0, st.cells)
    x1, state = st.run(
        st.model.mesh.x0,
        on_step=lambda xs, cs, s: seen.append(
            (
                len(xs),
                len(cs),
                s.step,
                surface.surface_area(xs, cs),
                surface.enclosed_volume(xs, cs),
            )
        ),
    )
    assert state.remeshes >= 1 and seen[0][2] == 0
    assert seen[0][3] != A_start
    assert (state.area0, state.volume0) == (seen[0][3], seen[0][4])
    assert state.remeshes_after_ramp == 0  # the start's remesh does not use up the budget
    assert seen[-1][:2] == (len(x1), len(st.cells))
    assert surface.triangle_angles_deg(x1, st.cells).min() > 12


def test_a_start_mesh_is_not_remeshed_for_the_edge_lengths_it_comes_with():
    """A start mesh whose longest edge is already beyond 1.6 mean edges, with good angles (a
    grown shape given as --mesh), is kept before the first step; an edge that then grows past
    1.05× the start's longest is remeshed as before. (A continuation from a converged state at
    its own (a, v) was otherwise remeshed at once and converged to another discretisation.)"""
    x, c = surface.icosphere(2)
    cap = x[:, 2] > 0.5
    x[cap, 2] = 0.5 + 3.0 * (x[cap, 2] - 0.5)  # a stretched cap: long edges, angles > 19°
    e = surface.edge_lengths(x, c)
    assert e.max() > 2 * e.mean() and surface.triangle_angles_deg(x, c).min() > 19
    st = _remeshing_stepper(x, c)
    x0 = st.model.mesh.x0
    state = _state_at(st, x0)
    state.ramp_s, state.step = 0.0, 0
    assert st.maybe_remesh(x0, state) is x0 and state.remeshes == 0
    assert state.long_edge == pytest.approx(1.05 * e.max())
    grown = 1.1 * x0  # the surface grows: every edge by 10 %
    state.step = 1
    y = st.maybe_remesh(grown, state)
    assert y is not grown and state.remeshes == 1


def _closing_remesher(respect_frozen: bool, dhat: float):
    """improve_mesh followed by a defect: the top-sheet vertex nearest the axis of a pancake
    dropped to 0.05 d̂ above the bottom sheet (as a split midpoint or a smoothed vertex at a fold
    can land next to the opposite sheet) — unless ``respect_frozen`` and it is frozen."""
    from fenics_membrane.geometry.remesh import frozen_mask, improve_mesh

    def remesher(x, cells, keep_near=None, **kw):
        y, c, rep = improve_mesh(x, cells, keep_near=keep_near, **kw)
        top = np.flatnonzero(y[:, 2] > 0)
        i = top[np.argmin(np.linalg.norm(y[top, :2], axis=1))]
        frozen = frozen_mask(y, keep_near)
        if not (respect_frozen and frozen is not None and frozen[i]):
            y = y.copy()
            y[i, 2] = -0.1 + 0.05 * dhat
        return y, c, rep

    return remesher


@pytest.mark.parametrize("respect_frozen", [True, False])
def test_a_remesh_closes_no_gap_between_sheets(monkeypatch, respect_frozen):
    """A remesh that would bring a vertex within 0.05 d̂ of the other sheet of a pancake (its
    smallest soft gap is 0.33 d̂) is redone with the surface frozen where the gap closed; the
    result keeps every gap ≥ gap_keep × the old one. A remesh that closes the gap
    wherever it is frozen leaves the surface unchanged (at a soft gap ≤ 0 the run could not take
    another step: infinite barrier, NaN gradient)."""
    from fenics_membrane.model.contact import SelfContact
    from fenics_membrane.params import ContactParams
    from fenics_membrane.solve import remesh_policy

    x, c = surface.ellipsoid(3, (1.0, 1.0, 0.1))
    h = surface.edge_lengths(x, c).mean()
    # exclusion_rings=2: with 1 ring the rim's sheets face each other at 0.19 d̂
    contact = SelfContact(ContactParams(enabled=True, exclusion_rings=2), h=h)
    st = Stepper(
        DiscreteModel(MembraneMesh(x, c)),
        [FREE, contact],
        TargetParams(a=surface.surface_area(x, c) / (4 * math.pi)),
        StepperParams(ramp_steps=0, remesh_min_angle_deg=12.0),
        LinearSolver(SolverParams()),
        model_factory=rebuild,
    )
    x0 = st.model.mesh.x0
    s0 = contact.smallest_gap(x0, st.cells)
    assert 0.3 < s0 < 1
    closing = _closing_remesher(False, contact.dhat)
    y, cells, _ = closing(x0, st.cells, min_angle_deg=17.0, max_passes=1)
    assert contact.smallest_gap(y, cells) < 0.1
    monkeypatch.setattr(
        remesh_policy, "improve_mesh", _closing_remesher(respect_frozen, contact.dhat)
    )
    y, cells, rep = st.remesh_policy.remesh_keeping_gaps(
        x0, st.cells, h, min_angle_deg=17.0, max_passes=1
    )
    if respect_frozen:
        assert y is not x0
        assert contact.smallest_gap(y, cells) >= REMESH.gap_keep * s0
    else:
        assert y is x0 and cells is st.cells
        assert rep["splits"] == rep["collapses"] == rep["flips"] == 0


def test_projection_onto_the_constraints_moves_only_the_mobile_vertices():
    """project_constraints with a mobile mask (the upper half of an ellipsoid) reaches A and V
    off by 1e-4 (a remesh moves them by about that) to 1e-12 and leaves the other vertices
    exactly where they were."""
    from fenics_membrane.solve.acceleration import area_volume, project_constraints

    x, c = surface.ellipsoid(3, (1.0, 0.8, 1.2))
    A, V = (1 + 1e-4) * surface.surface_area(x, c), (1 - 1e-4) * surface.enclosed_volume(x, c)
    up = x[:, 2] > 0
    y = project_constraints(x, c, area_volume(A, V), mobile=up)
    assert surface.surface_area(y, c) == pytest.approx(A, rel=1e-12)
    assert surface.enclosed_volume(y, c) == pytest.approx(V, rel=1e-12)
    assert np.array_equal(y[~up], x[~up]) and np.abs(y[up] - x[up]).max() > 1e-5


def test_a_remeshs_projection_leaves_the_surface_in_contact_where_it_is():
    """The projection of a remeshed pancake onto (A, V) moves only the surface farther than one
    edge from where its sheets are within d̂ (its rim), and still lands on the targets. A global
    normal move of ~1e-4 carries sheets pressed closer than that through each other: at level-3
    (1.5, 0.9), μ_c = 3·10³, floor remeshes were thrown away for it ("its projection onto A, V
    intersects itself") until the run stopped at the angle floor."""
    from fenics_membrane.geometry.remesh import frozen_mask, improve_mesh
    from fenics_membrane.model.contact import SelfContact
    from fenics_membrane.params import ContactParams
    from fenics_membrane.solve.acceleration import area_volume

    x, c = surface.ellipsoid(3, (1.0, 1.0, 0.1))
    h = surface.edge_lengths(x, c).mean()
    contact = SelfContact(ContactParams(enabled=True, exclusion_rings=2), h=h)
    A, V = surface.surface_area(x, c), surface.enclosed_volume(x, c)
    st = Stepper(
        DiscreteModel(MembraneMesh(x, c)),
        [FREE, contact],
        TargetParams(a=A / (4 * math.pi), v=V / (4 * math.pi / 3)),
        StepperParams(ramp_steps=0, remesh_min_angle_deg=12.0),
        LinearSolver(SolverParams()),
        model_factory=rebuild,
    )
    x0 = st.model.mesh.x0
    raw, raw_cells, _ = improve_mesh(x0, st.cells, target_edge=h, min_angle_deg=17.0, max_passes=1)
    held = area_volume((1 + 1e-4) * A, (1 - 1e-4) * V)
    y, cells, rep = st.remesh_policy.remesh_keeping_gaps(
        x0, st.cells, h, held=held, min_angle_deg=17.0, max_passes=1
    )
    assert rep["projected"] and np.array_equal(cells, raw_cells)
    assert surface.surface_area(y, cells) == pytest.approx((1 + 1e-4) * A, rel=1e-12)
    assert surface.enclosed_volume(y, cells) == pytest.approx((1 - 1e-4) * V, rel=1e-12)
    still = frozen_mask(raw, (contact.points_closer_than(raw, raw_cells, 1.0), h))
    assert 0 < still.sum() < len(raw)
    assert np.array_equal(y[still], raw[still]) and np.abs(y[~still] - raw[~still]).max() > 1e-6


def test_a_remesh_after_the_ramp_lands_on_the_constraints():
    """A floor remesh in the normal-only phase (targets fixed) moves A and V by the splits and
    collapses; the remeshed surface is projected back onto them, so the next step needs no
    τ-independent restoring move (after a level-4 stall remesh that move raised the energy by
    1.2e-2 at every τ and the run stopped). Checked: A, V on their targets to 1e-12 after the
    remesh, off them by > 1e-6 without the projection."""
    x, c = _sliver_sphere(5.0 + 0.5 * REMESH.floor_band_deg)
    A, V = surface.surface_area(x, c), surface.enclosed_volume(x, c)
    st = _remeshing_stepper(x, c, target=TargetParams(a=A / (4 * math.pi), v=V / (4 * math.pi / 3)))
    state = _state_at(st, st.model.mesh.x0)
    state.phase, state.step, state.remeshes_after_ramp = "normal", 100, 2
    x0 = st.model.mesh.x0
    raw, raw_cells, _ = _raw_remesh(st)
    assert abs(surface.surface_area(raw, raw_cells) / A - 1) > 1e-6
    y = st.maybe_remesh(x0, state)
    assert y is not x0 and state.floor_remeshes == 1
    assert surface.surface_area(y, st.cells) == pytest.approx(A, rel=1e-12)
    assert surface.enclosed_volume(y, st.cells) == pytest.approx(V, rel=1e-12)


def test_a_remesh_records_the_energy_change_of_the_new_mesh():
    """Each remesh appends [step, Δe_total] to ``remesh_jumps`` (the summary's
    ``remesh_energy_jumps``): the new mesh's energy, computed here by a model built afresh on
    it, minus the last step's, in units of 8π; the state's energy becomes the new mesh's. For a
    sliver on a level-2 sphere the change is a discretisation change, small against e_b ≈ 1."""
    x, c = _sliver_sphere(5.0 + 0.5 * REMESH.floor_band_deg)
    st = _remeshing_stepper(x, c)
    x0 = st.model.mesh.x0
    state = _state_at(st, x0)
    state.phase, state.step, state.remeshes_after_ramp = "normal", 100, 2
    state.energy = e_old = st.total_energy(x0)
    y = st.maybe_remesh(x0, state)
    assert y is not x0
    fresh = MembraneMesh(y, st.cells)
    e_new = DiscreteModel(fresh).energy(fresh.x0)
    assert len(state.remesh_jumps) == 1 and state.remesh_jumps[0][0] == 100
    expected = (e_new - e_old) / (8 * math.pi)
    assert state.remesh_jumps[0][1] == pytest.approx(expected, rel=1e-9, abs=1e-14)
    assert state.energy == pytest.approx(e_new, rel=1e-12)
    assert 0 < abs(state.remesh_jumps[0][1]) < 0.05 * e_old / (8 * math.pi)


def test_a_remesh_during_the_ramp_lands_on_the_ramps_current_targets():
    """A remesh while the growth ramp runs (here a 9° sliver, threshold 12°, at ramp progress
    0.3) is projected onto the ramp's targets at that progress, A(s) = A₀ + s (A* − A₀) and the
    same for V: unprojected, every trial carries a τ-independent restoring move, which the step
    limiter cuts (docs/design/stepping.md). Checked: off the targets by > 1e-6 without the
    projection."""
    make, state, A, V, raw, raw_cells = _sliver_mid_ramp()
    st = make()
    x0 = st.model.mesh.x0
    # the ramp started at (A₀, V₀) and has reached this surface's A, V at s = 0.3
    assert st.ramping(state) and st.targets(state, 0.3) == pytest.approx((A, V), rel=1e-14)
    assert abs(surface.enclosed_volume(raw, raw_cells) / V - 1) > 1e-6
    y = st.maybe_remesh(x0, state)
    assert y is not x0 and state.remeshes == 1 and state.remeshes_after_ramp == 0
    assert surface.surface_area(y, st.cells) == pytest.approx(A, rel=1e-12)
    assert surface.enclosed_volume(y, st.cells) == pytest.approx(V, rel=1e-12)


def test_a_ramp_remesh_whose_projection_crosses_sheets_re_anchors_the_ramp(monkeypatch):
    """Where the projection onto the ramp's targets would make sheets cross (stood in for here by
    an oracle that reports a crossing), the remeshed surface is kept unprojected and the ramp's
    start (A₀, V₀) is moved so that its targets at the current progress are that surface's A, V;
    the final targets stay (keeping the old surface instead lets the mesh degrade). After the
    ramp the old surface is kept: there is no ramp to re-anchor."""
    from fenics_membrane.solve import remesh_policy

    make, state, A, V, raw, raw_cells = _sliver_mid_ramp()
    st = make()
    x0 = st.model.mesh.x0
    monkeypatch.setattr(remesh_policy, "count_self_intersections", lambda xs, cs: 1)
    y = st.maybe_remesh(x0, state)
    assert y is not x0 and state.remeshes == 1
    # the raw remesh (reordered by dolfinx), unprojected:
    assert len(y) == len(raw)
    V_raw = surface.enclosed_volume(raw, raw_cells)
    assert surface.enclosed_volume(y, st.cells) == pytest.approx(V_raw, rel=1e-12)
    A_t, V_t = st.targets(state, 0.3)
    assert A_t == pytest.approx(surface.surface_area(y, st.cells), rel=1e-12)
    assert V_t == pytest.approx(surface.enclosed_volume(y, st.cells), rel=1e-12)
    assert abs(V_t / V - 1) > 1e-6 and st.targets(state, 1.0) == (st.target.area, st.target.volume)
    st = make()
    done = StepState(area0=A, volume0=V, energy=1.0, ramp_s=1.0, step=50)
    assert st.maybe_remesh(st.model.mesh.x0, done) is st.model.mesh.x0 and done.area0 == A


def test_a_degraded_normal_phase_is_remeshed_not_sent_back_to_bgn():
    """A normal-only phase whose smallest angle fell below 0.6× its value at the switch (9° <
    0.6·30°, above the floor band, post-ramp and floor budgets spent) is remeshed from its own
    budget and stays normal-only, with the new smallest angle as its reference: sent back to BGN
    steps, a level-3 (1.7, 0.9) run wanted a τ-independent tangential snap > 0.5 h and stopped."""
    x, c = _sliver_sphere(9.0)
    st = _remeshing_stepper(x, c)
    state = _state_at(st, st.model.mesh.x0)
    state.phase, state.step, state.remeshes_after_ramp = "normal", 100, 2
    state.switch_min_angle = 30.0
    state.floor_remeshes = REMESH.floor_remeshes_max  # spent
    assert st.remesh_policy.degraded(state, 9.0) and st.can_remesh_degraded(state)
    x0 = st.model.mesh.x0
    y = st.maybe_remesh(x0, state)
    assert y is not x0 and state.degraded_remeshes == 1 and state.phase == "normal"
    assert state.switch_min_angle == pytest.approx(surface.triangle_angles_deg(y, st.cells).min())
    assert not st.remesh_policy.degraded(state, surface.triangle_angles_deg(y, st.cells).min())


def _one_step_with_a_bgn_snap(snap, **params):
    """One step of a free level-2 sphere whose BGN trials get ``snap(xn, x0, cells)`` added
    whatever τ (a τ-independent snap); returns (the schemes tried, in order, and the state)."""
    x, c = surface.icosphere(2)
    target = TargetParams(a=surface.surface_area(x, c) / (4 * math.pi))
    st = Stepper(
        DiscreteModel(MembraneMesh(x, c)),
        [FREE],
        target,
        StepperParams(ramp_steps=0, **params),
        LinearSolver(SolverParams()),
    )
    x0 = st.model.mesh.x0
    calls = []
    real = st._trial

    def trial(geo, scheme, tau, F0, held, lam0=None):
        calls.append(scheme.name)
        xn, lam, F = real(geo, scheme, tau, F0, held, lam0)
        return (snap(xn, x0, st.cells) if scheme.name == "bgn" else xn), lam, F

    st._trial = trial
    state = _state_at(st, x0)
    state.tau = 1e-3
    st.step(x0, state)
    return calls, state


def test_a_bgn_snap_that_inverts_a_triangle_at_every_tau_switches_to_normal_steps():
    """A BGN trial that inverts a triangle whatever τ, with a displacement within max_displacement
    (its τ-independent snap), is treated like a too-large snap: retried SNAP_REJECTS_TO_NORMAL + 1
    times, then taken normal-only (cutting τ alone ends in a collapsed step size)."""
    from fenics_membrane.solve.step_records import SNAP_REJECTS_TO_NORMAL

    def swap_two_corners(xn, x0, cells):  # the corners swapped: that triangle inverted
        i, j = cells[0][:2]
        xn = xn.copy()
        xn[[i, j]] = xn[[j, i]]
        return xn

    calls, state = _one_step_with_a_bgn_snap(swap_two_corners, max_displacement=5.0)
    assert calls[: SNAP_REJECTS_TO_NORMAL + 1] == ["bgn"] * (SNAP_REJECTS_TO_NORMAL + 1)
    assert calls[SNAP_REJECTS_TO_NORMAL + 1] == "normal"
    assert state.phase == "normal" and state.step == 1


def test_a_bgn_snap_too_large_at_every_tau_switches_to_normal_steps():
    """A BGN trial whose displacement exceeds max_displacement and does not shrink with τ (its
    tangential snap) is retried SNAP_REJECTS_TO_NORMAL + 1 times, then the step is taken
    normal-only (cutting τ alone ends in a collapsed step size)."""
    from fenics_membrane.solve.step_records import SNAP_REJECTS_TO_NORMAL

    def push_by_0_8_h(xn, x0, cells):  # a snap of 0.8 h
        h = surface.edge_lengths(x0, cells).mean()
        return xn + 0.8 * h * surface.vertex_normals(x0, cells) * np.sign(x0[:, :1])

    calls, state = _one_step_with_a_bgn_snap(push_by_0_8_h)
    assert calls[: SNAP_REJECTS_TO_NORMAL + 1] == ["bgn"] * (SNAP_REJECTS_TO_NORMAL + 1)
    assert calls[SNAP_REJECTS_TO_NORMAL + 1] == "normal"
    assert state.phase == "normal" and state.step == 1


def test_remesh_params_name_the_bad_field():
    """RemeshParams checks itself: a count must be an integer >= 0, a threshold positive; the
    message names the field."""
    from fenics_membrane.errors import InputError

    with pytest.raises(InputError, match="remesh floor_band_deg must be a positive number, got -1"):
        RemeshParams(floor_band_deg=-1.0)
    with pytest.raises(InputError, match="remesh gap_tries must be an integer >= 0, got 1.5"):
        RemeshParams(gap_tries=1.5)


def test_a_shorter_stall_window_given_to_the_stepper_is_the_one_used():
    """The stepper's ``remesh`` record is the policy's: with normal_stall_steps = 10 a normal-only
    phase without progress for 10 steps is remeshed, which the default (200) leaves alone."""
    x, c = _sliver_sphere(9.0)
    for params, remeshed in ((RemeshParams(normal_stall_steps=10), True), (None, False)):
        st = _remeshing_stepper(x, c)
        st = Stepper(
            st.model,
            st.penalties,
            st.target,
            st.params,
            st.solver,
            model_factory=st.model_factory,
            remesh=params,
        )
        state = _state_at(st, st.model.mesh.x0)
        state.phase, state.step, state.remeshes_after_ramp = "normal", 500, 2
        state.normal_best, state.normal_best_step, state.normal_best_energy = 1e-3, 490, 1.0
        x0 = st.model.mesh.x0
        assert (st.maybe_remesh(x0, state) is not x0) == remeshed
        assert state.stall_remeshes == int(remeshed)


def test_a_collapsed_step_size_names_the_last_rejection():
    """Every trial of a level-2 sphere moves it more than max_displacement = 1e-15 h: τ is cut
    by 4 per trial until below 1e-14, and the error names the step and the last reason, the
    text users see ("step size collapsed at step N (reason)")."""
    from fenics_membrane.errors import DivergenceError

    x, c = surface.icosphere(2)
    st = Stepper(
        DiscreteModel(MembraneMesh(x, c)),
        [FREE],
        TargetParams(a=1.0, v=0.95),
        StepperParams(ramp_steps=0, max_displacement=1e-15),
        LinearSolver(SolverParams()),
    )
    state = _state_at(st, st.model.mesh.x0)
    with pytest.raises(
        DivergenceError,
        match=r"^step size collapsed at step 1 \(displacement "
        r"\d\.\d\de-\d\d > 1e-15 h\)$",
    ):
        st.step(st.model.mesh.x0, state)
    # τ from 1e-3 by factors of 4 to below 1e-14: 19 cuts, the last one raising
    assert state.rejected == math.ceil(math.log(1e-3 / 1e-14, 4)) and state.step == 0


def test_a_failed_solve_is_a_non_finite_trial_retried_at_a_smaller_tau():
    """A linear solve that fails (SolverError) rejects the trial as non-finite; the step is
    retried at τ/4 and taken there, as an unbroken solve at that τ is."""
    from fenics_membrane.errors import SolverError
    from fenics_membrane.solve.step_records import Rejection

    st, x, state = _free_sphere_stepper()
    state.tau = 4e-3
    real, taus = st._trial, []

    def failing_once(geo, scheme, tau, F0, held, lam0=None):
        taus.append(tau)
        if len(taus) == 1:
            raise SolverError("KSP diverged (reason -3)")
        return real(geo, scheme, tau, F0, held, lam0)

    st._trial = failing_once
    f = st._frame(x, state)
    trial = st._attempt(f, state.tau, state)
    assert st._judge(f, trial, None).reason is Rejection.NON_FINITE
    taus.clear()
    y = st.step(x, state)
    assert taus == [4e-3, 1e-3] and state.rejected == 1 and state.step == 1
    st2, x2, state2 = _free_sphere_stepper()
    state2.tau = 1e-3
    assert np.array_equal(y, st2.step(x2, state2))
