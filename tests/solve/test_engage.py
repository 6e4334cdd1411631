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
    REMESH_ANGLE_DEG,
    AutoEngage,
    explain_divergence,
)
from fenics_membrane.solve.remesh_policy import RemeshParams, RemeshPolicy
from fenics_membrane.solve.stepper import Rejection, StepCollapse, StepState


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
