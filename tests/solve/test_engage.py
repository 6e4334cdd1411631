"""The automatic contact and remeshing rule, its overrides, and the message of a point not reached.

The rule is tested on a stand-in stepper (the attributes ``AutoEngage`` touches) with surfaces
whose answer is known by construction: two spheres apart (no sheet within d̂), the same two
pushed into each other (they cross: the oracle's count is the reference), one sphere (no facing
sheets at all). The message is tested on a real level-2 run.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fenics_membrane.cli import params_from_args, parse_args
from fenics_membrane.geometry import surface
from fenics_membrane.geometry.intersection import count_self_intersections
from fenics_membrane.model.contact import SelfContact
from fenics_membrane.model.hinge import HingeBarrier
from fenics_membrane.params import RunParams
from fenics_membrane.solve.engage import (
    GAP_FACING,
    REMESH_ANGLE_DEG,
    AutoEngage,
    GapBound,
    explain_divergence,
)
from fenics_membrane.solve.remesh_policy import RemeshParams, RemeshPolicy
from fenics_membrane.solve.step_records import Rejection, StepCollapse, StepState


class FakeStepper(SimpleNamespace):
    """What ``AutoEngage`` uses of a Stepper: cells, model, penalties, params, the policy."""

    def __init__(self, cells, params):
        super().__init__(cells=cells, model="model", penalties=["container"], params=params)
        self.remesh_policy = RemeshPolicy(RemeshParams(), params, self.penalties)
        self.restored = []

    def restore(self, model):
        self.restored.append(model)

    def set_params(self, params):
        self.params = self.remesh_policy.stepping = params


def two_spheres(offset: float):
    """Two level-2 spheres of radius 0.3 whose centres are ``offset`` apart along x."""
    x, c = surface.icosphere(2)
    x = 0.3 * x
    return np.vstack([x, x + [offset, 0, 0]]), np.vstack([c, c + len(x)])


def watch(x, cells, p=None):
    p = p or RunParams()
    changes = []
    h = float(surface.edge_lengths(x, cells).mean())
    rule = AutoEngage(p, h, x, cells, on_change=lambda *a: changes.append(a))
    return rule, FakeStepper(cells, p.stepper), changes


def test_sphere_engages_nothing():
    x, c = surface.icosphere(3)
    rule, stepper, changes = watch(x, c)
    state = StepState(step=7)
    assert rule.observe(stepper, x, state) is x
    assert changes == [] and stepper.penalties == ["container"] and state.engaged == []
    assert {k: s.state.step for k, s in rule.snapshots.items()} == {"contact": 7, "remesh": 7}


def test_crossing_sheets_go_back_to_open_gaps_and_switch_contact_on():
    x_far, c = two_spheres(0.9)  # gap 0.3, about 2.5 mean edges: no sheet within d̂
    x_in, _ = two_spheres(0.55)  # the spheres overlap
    assert count_self_intersections(x_in, c) > 0 and count_self_intersections(x_far, c) == 0
    rule, stepper, changes = watch(x_far, c)
    rule.observe(stepper, x_far, StepState(step=10))
    state = StepState(step=25, ramp_s=0.5)
    x_next = rule.observe(stepper, x_in, state)
    np.testing.assert_array_equal(x_next, x_far)  # back to the snapshot ...
    assert (state.step, state.ramp_s) == (10, 0.0)  # ... and to its state
    assert state.engaged[0][:3] == ["contact", 10, 25]
    assert stepper.restored == ["model"]
    contact, hinge = stepper.penalties[1:]
    assert isinstance(contact, SelfContact) and contact.params.enabled
    assert isinstance(hinge, HingeBarrier) and hinge.enabled
    assert changes[0][:2] == ("contact", {"enabled": True})
    assert not rule.watch_contact  # once


def test_close_sheets_that_do_not_cross_keep_the_run_as_it_is():
    x_far, c = two_spheres(0.9)
    x_near, _ = two_spheres(0.62)  # gap 0.02: within d̂, not crossing
    assert count_self_intersections(x_near, c) == 0
    rule, stepper, changes = watch(x_far, c)
    rule.observe(stepper, x_far, StepState(step=3))
    state = StepState(step=4)
    assert rule.observe(stepper, x_near, state) is x_near
    assert changes == [] and len(stepper.penalties) == 1
    assert rule.snapshots["contact"].state.step == 3  # no place to switch the barrier on


def approach(rule, stepper, offsets):
    """Observe two spheres at ``offsets``, one state a step; per step (the step of the kept
    open state, the engaged events, whether a GapBound answered), and the last positions."""
    trace, x = [], None
    for k, off in enumerate(offsets):
        x, _ = two_spheres(off)
        skips = rule.gap_skips
        state = StepState(step=k)
        x = rule.observe(stepper, x, state)
        kept = rule.snapshots.get("contact")
        trace.append((kept.state.step if kept else None, state.engaged, rule.gap_skips > skips))
    return trace, x


def test_a_gap_bound_keeps_the_states_and_finds_the_crossing_of_a_search_every_step():
    """Two spheres pushed into each other 0.01 a step (~0.15 d̂) from a gap of 0.3 (~4 d̂) to
    crossing: with the skip the same states are kept and the same crossing sends the run back
    to the same state as with the pair search after every step, in fewer searches; every state
    a bound answered for is one where the search finds no pair within d̂."""
    offsets = np.arange(0.9, 0.549, -0.01)
    x0, c = two_spheres(offsets[0])
    runs = []
    for reach in (0.0, 2.0):
        rule, stepper, changes = watch(x0, c)
        rule.gap_reach = reach
        runs.append((approach(rule, stepper, offsets), rule, changes))
    (every, x_every), rule_every, changes_every = runs[0]
    (skip, x_skip), rule_skip, changes_skip = runs[1]
    assert [t[:2] for t in skip] == [t[:2] for t in every]
    np.testing.assert_array_equal(x_skip, x_every)
    # the reference: the oracle's first crossing, and the last state before it in which the
    # search finds no pair
    probe = rule_skip.probe
    states = [two_spheres(o)[0] for o in offsets]
    crossing = next(k for k, x in enumerate(states) if count_self_intersections(x, c))
    back = max(k for k in range(crossing) if probe.smallest_gap(states[k], c) == np.inf)
    n = int(count_self_intersections(states[crossing], c))
    assert [t[1] for t in skip if t[1]] == [[["contact", back, crossing, n]]]
    assert len(changes_skip) == len(changes_every) == 1
    assert rule_every.gap_skips == 0 and rule_every.gap_searches == crossing + 1
    assert rule_skip.gap_skips > 5 and rule_skip.gap_searches < rule_every.gap_searches
    answered = [two_spheres(o)[0] for o, t in zip(offsets, skip, strict=True) if t[2]]
    assert all(probe.smallest_gap(x, c) == np.inf for x in answered)


def open_bound(gap=0.3):
    """Two spheres ``gap`` apart, the probe of the default rule, and its GapBound there."""
    x, c = two_spheres(0.6 + gap)
    rule, _, _ = watch(x, c)
    g = rule.probe.clearance(x, c, 2.0, GAP_FACING)
    return x, c, rule.probe, GapBound.of(rule.probe, x, c, g, GAP_FACING)


def test_motion_beyond_the_bound_forces_a_search():
    """Sliding one sphere along y (normals unchanged): within δ < slack/2 the bound holds, just
    beyond it does not (2δ < (g − 1) d̂ is the condition)."""
    x, c, _, bound = open_bound()
    assert bound.slack > 0
    moved = len(x) // 2 + np.arange(len(x) // 2)
    for frac, holds in ((0.49, True), (0.51, False)):
        y = x.copy()
        y[moved, 1] += frac * bound.slack
        assert bound.holds(y, c) is holds


def rotated(x, theta):
    """x with its second sphere turned by theta about its own centre's z axis."""
    y, n = x.copy(), len(x) // 2
    cen = y[n:].mean(0)
    co, si = np.cos(theta), np.sin(theta)
    R = np.array([[co, -si, 0], [si, co, 0], [0, 0, 1]])
    y[n:] = (y[n:] - cen) @ R.T + cen
    return y


def test_turning_normals_force_a_search():
    """A sphere turned in place moves little but turns every normal by θ (chord 2 sin(θ/2)):
    below half the facing margin μ the bound holds, above it does not."""
    x, c, _, bound = open_bound()
    for chord, holds in ((0.9 * GAP_FACING / 2, True), (1.1 * GAP_FACING / 2, False)):
        y = rotated(x, 2 * np.arcsin(chord / 2))
        assert 2 * np.linalg.norm(y - x, axis=1).max() < bound.slack
        assert bound.holds(y, c) is holds


def flipped(c, t0=0):
    """Cells with the edge between triangle t0 and a neighbour flipped (same vertices)."""
    a, b, v = c[t0]
    t1 = next(t for t in range(len(c)) if t != t0 and {a, b} <= set(c[t]))
    d = next(k for k in c[t1] if k not in (a, b))
    out = c.copy()
    out[t0], out[t1] = (v, a, d), (d, b, v)
    return out


def test_a_remesh_or_a_restore_resets_the_bound():
    """New cells (an edge flip; more vertices) void the bound at once, and the rule searches
    again; going back to a snapshot drops it."""
    x, c, _, bound = open_bound()
    assert bound.holds(x, c)
    f = flipped(c)
    assert surface.edge_lengths(x, f).shape == surface.edge_lengths(x, c).shape
    assert not bound.holds(x, f)
    assert not bound.holds(np.vstack([x, x[:1]]), np.vstack([c, [[0, 1, len(x)]]]))
    rule, stepper, _ = watch(x, c)
    rule.observe(stepper, x, StepState(step=1))
    rule.observe(stepper, x, StepState(step=2))
    assert (rule.gap_searches, rule.gap_skips) == (1, 1)
    stepper.cells = f
    rule.observe(stepper, x, StepState(step=3))
    assert (rule.gap_searches, rule.gap_skips) == (2, 1)
    assert rule.gap_bound is not None
    rule._go_back("contact", stepper, StepState(step=3), [])
    assert rule.gap_bound is None


def test_a_run_with_the_skip_is_the_run_with_a_search_every_step(tmp_path):
    """A free level-2 prolate flow (ν = 0.8, 30 steps): the same e_b to the last bit, the same
    steps and the same kept state with the skip as with the pair search after every step, in
    fewer searches."""
    from fenics_membrane.simulation import run
    from fenics_membrane.solve import engage

    rules, init = [], engage.AutoEngage.__init__

    def keep(self, *a, **k):
        init(self, *a, **k)
        rules.append(self)

    p = (
        RunParams()
        .replace("target", a=1.0, v=0.8)
        .replace("initial", shape="prolate", level=2)
        .replace("container", enabled=False)
        .replace("stepper", max_steps=30)
        .replace("output", picture=False, trajectory_every=0)
    )
    out = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(engage.AutoEngage, "__init__", keep)
        for reach, name in ((0.0, "every"), (2.0, "skip")):
            mp.setattr(engage, "GAP_REACH", reach)
            s = run(p.replace("output", out=str(tmp_path / name)), progress=False)
            out.append((s["e_b"], s["n_steps"], rules[-1].snapshots["contact"].state.step))
    assert out[0] == out[1]
    every, skip = rules
    assert every.gap_searches == every.clock and skip.gap_skips > 10
    assert skip.gap_searches + skip.gap_skips == every.gap_searches


def sliver_sphere(angle_deg: float):
    """A level-2 sphere with one vertex moved towards a neighbour until its smallest angle."""
    x, c = surface.icosphere(2)
    x = x.copy()
    i, j = c[0, 0], c[0, 1]
    for t in np.linspace(0, 0.95, 400):
        y = x.copy()
        y[i] = x[i] + t * (x[j] - x[i])
        if surface.triangle_angles_deg(y, c).min() < angle_deg:
            return y, c
    raise AssertionError("no sliver")


def test_a_collapse_at_the_angle_floor_goes_back_to_12_degrees_and_remeshes():
    x2, c2 = surface.icosphere(2)
    mid, _ = sliver_sphere(REMESH_ANGLE_DEG - 1)  # degraded: no state to go back to
    floor, _ = sliver_sphere(6.0)
    rule, stepper, changes = watch(x2, c2)
    rule.observe(stepper, x2, StepState(step=20))
    assert rule.observe(stepper, mid, StepState(step=25)) is mid and changes == []
    assert stepper.params.remesh_min_angle_deg == 0  # degraded is not yet a failure
    state = StepState(step=30)
    limited = StepCollapse("step size collapsed at step 31 (y)", Rejection.CONTACT_LIMIT)
    assert rule.rescue(stepper, limited, floor, state) is None  # not the mesh's fault
    at_floor = StepCollapse("step size collapsed at step 31 (x)", Rejection.MIN_ANGLE)
    back = rule.rescue(stepper, at_floor, floor, state)
    np.testing.assert_array_equal(back, x2)  # the last state with every angle >= 12°
    assert state.step == 20 and stepper.restored == ["model"]
    assert stepper.params.remesh_min_angle_deg == REMESH_ANGLE_DEG
    assert stepper.remesh_policy.active
    start_mean = float(surface.edge_lengths(x2, c2).mean())
    assert state.target_edge == pytest.approx(start_mean)  # the start's, not the grown mesh's
    assert state.engaged[0][:3] == ["remesh", 20, 30]
    assert changes == [("stepper", {"remesh_min_angle_deg": REMESH_ANGLE_DEG}, None)]
    assert rule.rescue(stepper, at_floor, floor, state) is None  # once


@pytest.mark.parametrize(
    "argv, contact, remesh",
    [
        ([], True, True),  # the default: both automatic
        (["--contact"], False, True),  # on from the start: nothing to switch on
        (["--no-contact"], False, True),
        (["--remesh", "0"], True, False),  # explicit never
        (["--remesh", "12"], True, False),  # on from the start
    ],
)
def test_an_explicit_switch_wins_over_auto(argv, contact, remesh):
    p = params_from_args(parse_args(["run", "--area", "1.6", "--volume", "0.7", *argv]))
    x, c = sliver_sphere(6.0)
    rule = AutoEngage(p, 0.1, x, c)
    assert (rule.watch_contact, rule.watch_remesh) == (contact, remesh)
    if not remesh:
        stepper = FakeStepper(c, p.stepper)
        e = StepCollapse("step size collapsed at step 1 (x)", Rejection.MIN_ANGLE)
        assert rule.rescue(stepper, e, x, StepState()) is None
        assert stepper.params.remesh_min_angle_deg == p.stepper.remesh_min_angle_deg


def test_contact_and_no_contact_together_are_refused():
    from fenics_membrane.errors import InputError

    with pytest.raises(InputError, match="--no-contact"):
        params_from_args(parse_args(["run", "--contact", "--no-contact"]))


def test_the_message_of_a_collapse_names_the_reason_and_what_to_try():
    x, c = surface.icosphere(2)
    p = RunParams().replace("target", a=1.6, v=0.7).replace("initial", level=3)
    off = p.replace("stepper", remesh_auto=False)
    e = StepCollapse("step size collapsed at step 9 (x)", Rejection.MIN_ANGLE)
    text = explain_divergence(e, off, x, c)
    a = surface.surface_area(x, c) / (4 * math.pi)
    v = surface.enclosed_volume(x, c) / (4 * math.pi / 3)
    assert text.startswith(f"step size collapsed at step 9 (x) at a = {a:.3f}, v = {v:.3f}")
    assert "remeshing off" in text and "rerun with --remesh 12" in text
    on = p.replace("stepper", remesh_min_angle_deg=12.0).replace("contact", enabled=True)
    text = explain_divergence(e, on, x, c)
    assert "remeshing off" not in text and "--level 4" in text and "--keep-size" in text
    assert "both from the start" not in text
    switched = explain_divergence(e, on, x, c, engaged=[["contact", 30, 31, 6]])
    first = "rerun with --contact --remesh 12 (both from the start); or rerun with --level 4"
    assert first in switched
    limited = StepCollapse("step size collapsed at step 9 (y)", Rejection.CONTACT_LIMIT)
    assert "pressed together" in explain_divergence(limited, on, x, c)


def test_a_point_not_reached_ends_with_the_reason(tmp_path):
    """A level-2 growth to (1.6, 0.7) with remeshing off cannot reach the target.

    Its triangles reach the 5° floor during the ramp (the level-3 run of the same point stops
    there at a = 1.39); the run must end 'diverged: …' with the reason and the option to try.
    """
    from fenics_membrane.simulation import run

    p = (
        RunParams()
        .replace("target", a=1.6, v=0.7)
        .replace("initial", level=2)
        .replace("stepper", remesh_auto=False)
        .replace("output", out=str(tmp_path), picture=False, trajectory_every=0)
    )
    s = run(p, progress=False)
    assert s["status"].startswith("diverged: step size collapsed")
    assert "triangle angle below min_angle_deg" in s["status"]
    assert "rerun with --remesh 12" in s["status"]
    assert not s["converged"] and s["a"] < 1.6 - 1e-3
    assert math.isfinite(s["e_b"])


def _collapsing_once(monkeypatch, at_step: int, engaged: list) -> list:
    """Make the first run's step ``at_step`` collapse, with ``engaged`` recorded as what had
    switched on by itself before it; the list of the runs' starts (their contact switch)."""
    from fenics_membrane import simulation
    from fenics_membrane.solve.stepper import Stepper

    real_step, real_prepare, starts = Stepper.step, simulation.prepare, []

    def step(self, x, state):
        if len(starts) == 1 and state.step + 1 == at_step:
            state.engaged = [list(e) for e in engaged]
            raise StepCollapse(f"step size collapsed at step {at_step} (forced)", None)
        return real_step(self, x, state)

    def prepare(p, *args):
        starts.append(p.contact.enabled)
        return real_prepare(p, *args)

    monkeypatch.setattr(Stepper, "step", step)
    monkeypatch.setattr(simulation, "prepare", prepare)
    return starts


def _free_prolate(out) -> RunParams:
    return RunParams.from_dict(
        {
            "target": {"a": 1.0, "v": 0.9},
            "initial": {"shape": "prolate", "level": 2},
            "container": {"enabled": False},
            "output": {"out": str(out), "picture": False, "trajectory_every": 0},
        }
    )


def test_a_run_that_collapses_after_contact_switched_on_runs_again_with_it_from_the_start(
    tmp_path, monkeypatch, caplog
):
    """The step size collapses at step 11, after the barrier had switched on by itself: the
    run goes again from its start with the barrier on from step 0, and that run's state is the
    result (converged; nothing switched on by itself in it)."""
    from fenics_membrane.io import read_checkpoint
    from fenics_membrane.simulation import run

    starts = _collapsing_once(monkeypatch, 11, [["contact", 9, 10, 3]])
    s = run(_free_prolate(tmp_path), progress=False)
    assert starts == [False, True]
    assert s["converged"] and s["contact_enabled"] and s["status"] == "finished"
    _, _, state, params = read_checkpoint(str(tmp_path))
    assert state["engaged"] == [] and params["contact"]["enabled"]
    assert "running again from the start with contact on from step 0" in caplog.text


def test_a_run_that_collapses_with_nothing_switched_on_is_not_run_again(tmp_path, monkeypatch):
    from fenics_membrane.simulation import run

    starts = _collapsing_once(monkeypatch, 11, [])
    s = run(_free_prolate(tmp_path), progress=False)
    assert starts == [False] and s["status"].startswith("diverged: step size collapsed")
