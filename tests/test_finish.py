"""The Newton–KKT finish of a run (``stepper.finish = "newton"``) against the flow alone.

The reference is the flow (the other method, same model and mesh) run to the same tighter
tolerance: Newton started from the flow's state at ``newton_from`` must reach the flow's
fixed point (e_b equal to ~1e-8, docs/design/newton.md#which-fixed-point) in fewer steps, and
when it fails the run must end exactly as the flow alone.
"""

import json

import pytest

from fenics_membrane.params import RunParams
from fenics_membrane.simulation import run

TOL = 1e-9


def free(out, **stepper) -> RunParams:
    """Free ν = 0.8 from the prolate spheroid mesh, level 3, to ``TOL``."""
    return (
        RunParams()
        .replace("target", a=1.0, v=0.8)
        .replace("container", enabled=False)
        .replace("initial", level=3, shape="prolate")
        .replace("stepper", tol=TOL, **stepper)
        .replace("output", out=str(out), picture=False, trajectory_every=0)
    )


def confined(out, **stepper) -> RunParams:
    """Confined (1.2, 0.8) from the seeded sphere with the growth ramp, level 3, to ``TOL``."""
    return (
        RunParams()
        .replace("target", a=1.2, v=0.8)
        .replace("initial", level=3)
        .replace("stepper", tol=TOL, **stepper)
        .replace("output", out=str(out), picture=False, trajectory_every=0)
    )


@pytest.fixture(scope="module")
def free_flow(tmp_path_factory):
    return run(free(tmp_path_factory.mktemp("flow")), progress=False)


def assert_newton_finished(s: dict) -> None:
    """Converged by Newton: below tol, its table ending there with a quadratic last step."""
    assert s["finish"] == "newton" and s["newton_converged"] and s["converged"] and s["valid"]
    h = s["newton_history"]
    assert len(h) == s["newton_iterations"] + 1 >= 2 and h[-1] < TOL < h[0]
    assert h[-1] < 10 * h[-2] ** 2  # r_{k+1} ≤ C r_k², C = 10 (measured ≈ 4, method.md §9)
    assert s["newton_factorisations"] >= s["newton_iterations"]
    st = s["stability"]  # both cases are stable states (the flow's branch, design/newton.md)
    assert st["kind"] == "minimum" and st["negative"] == 0 and 0 < st["eigenvalues"][0]


def test_free_newton_finish_reaches_the_flows_energy_in_fewer_steps(free_flow, tmp_path):
    s = run(free(tmp_path, finish="newton"), progress=False)
    assert_newton_finished(s)
    assert s["e_b"] == pytest.approx(free_flow["e_b"], abs=1e-8)
    assert (s["a"], s["v"]) == pytest.approx((1.0, 0.8), abs=1e-10)
    assert s["n_steps"] + s["newton_iterations"] < 0.7 * free_flow["n_steps"]
    assert s["tension"] == pytest.approx(free_flow["tension"], rel=1e-5)


def test_a_newton_that_does_not_converge_hands_back_to_the_flow_unchanged(free_flow, tmp_path):
    """One Newton iteration cannot reach 1e-9 from 1e-2: the flow goes on from the hand-over
    state, and the run ends bit for bit as the flow alone."""
    s = run(free(tmp_path, finish="newton", newton_max_iterations=1), progress=False)
    assert s["newton_iterations"] == 1 and not s["newton_converged"] and s["stability"] is None
    assert s["converged"] and s["finish"] == "newton"
    assert (s["e_total"], s["n_steps"]) == (free_flow["e_total"], free_flow["n_steps"])


def test_a_restart_of_a_newton_finished_run_is_a_converged_run(tmp_path):
    first = run(free(tmp_path, finish="newton"), progress=False)
    again = run(free(tmp_path, finish="newton"), restart=str(tmp_path), progress=False)
    assert again["converged"] and again["newton_iterations"] == 0
    assert again["n_steps"] == first["n_steps"]
    assert again["e_total"] == pytest.approx(first["e_total"], abs=1e-14)  # summation order


def test_an_interrupt_during_newton_keeps_the_hand_over_state_to_resume(tmp_path, monkeypatch):
    """Ctrl-C in Newton: status interrupted, the checkpoint holds the flow's hand-over state,
    and the restart finishes by Newton to the uninterrupted run's energy."""
    import fenics_membrane.finish as finish

    real = finish.newton_relax

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(finish, "newton_relax", interrupted)
    stopped = run(free(tmp_path / "a", finish="newton"), progress=False)
    assert stopped["status"] == "interrupted" and not stopped["converged"]
    assert stopped["newton_iterations"] == 0 and not stopped["newton_converged"]
    assert 1e-3 < stopped["step_stationarity"] < 1e-2  # the hand-over state, newton_from 1e-2
    monkeypatch.setattr(finish, "newton_relax", real)
    resumed = run(free(tmp_path / "a", finish="newton"), restart=str(tmp_path / "a"))
    whole = run(free(tmp_path / "b", finish="newton"), progress=False)
    assert_newton_finished(resumed)
    assert resumed["e_total"] == pytest.approx(whole["e_total"], abs=1e-12)
    assert resumed["n_steps"] == whole["n_steps"]
    written = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert written["newton_history"] == resumed["newton_history"]


def test_confined_newton_finish_reaches_the_flows_energy_in_fewer_steps(tmp_path):
    """(1.2, 0.8) level 3: the ramp by the flow, then Newton; the flow alone as reference."""
    ref = run(confined(tmp_path / "flow"), progress=False)
    s = run(confined(tmp_path / "newton", finish="newton"), progress=False)
    assert ref["converged"]
    assert_newton_finished(s)
    assert s["e_total"] == pytest.approx(ref["e_total"], abs=1e-8)
    assert s["e_b"] == pytest.approx(ref["e_b"], abs=1e-8)
    assert s["shape_class"] == ref["shape_class"]
    assert s["n_steps"] + s["newton_iterations"] < 0.9 * ref["n_steps"]
    # the lowest eigenvalue with all six rigid normal modes removed, +74.6 in design/newton.md
    assert s["stability"]["eigenvalues"][0] == pytest.approx(74.6, abs=0.1)
    # axisymmetry: the two nearly equal lowest eigenvalues are the cos and sin of one m ≥ 1
    lowest, second = s["stability"]["azimuthal_modes"][:2]
    assert s["stability"]["eigenvalues"][1] == pytest.approx(74.6, rel=0.1)
    assert lowest["m"] == second["m"] >= 1
    assert min(lowest["purity"], second["purity"]) > 0.5  # 0.94 at level 4


def test_a_flow_stopped_at_its_step_limit_is_finished_by_newton_smoothed_while_far(
    free_flow, tmp_path
):
    """Five flow steps leave the prolate start far from the hand-over (stationarity > 10⁻²);
    Newton smoothed while far converges from there to a minimum of its own mesh, whose e_b
    lies within a level-3 discretisation amount of the flow's (the tangential distribution
    differs, docs/design/newton.md#no-smoothing-by-default)."""
    s = run(free(tmp_path, finish="newton", max_steps=5), progress=False)
    assert s["n_steps"] == 5 and s["step_stationarity"] < TOL
    assert s["converged"] and s["newton_converged"] and s["newton_iterations"] > 1
    assert s["stability"]["kind"] == "minimum"
    assert s["e_b"] == pytest.approx(free_flow["e_b"], abs=5e-3)


def test_a_far_newton_failing_from_the_flows_multipliers_starts_again_from_fitted_ones(
    free_flow, tmp_path, monkeypatch
):
    """The step-limit case above with the first start (the flow's multipliers) refused: the
    second, x's least-squares multipliers, converges to the same minimum, and the record sums
    both tries."""
    from fenics_membrane import finish
    from fenics_membrane.errors import DivergenceError

    starts, real = [], finish.newton_relax

    def refusing_the_flows_multipliers(*args):
        starts.append(args[5])
        if args[5] is not None:
            raise DivergenceError("refused by the test")
        return real(*args)

    monkeypatch.setattr(finish, "newton_relax", refusing_the_flows_multipliers)
    s = run(free(tmp_path, finish="newton", max_steps=5), progress=False)
    assert len(starts) == 2 and starts[0] is not None and starts[1] is None
    assert s["converged"] and s["newton_converged"] and s["stability"]["kind"] == "minimum"
    assert s["newton_s"] > 0 and s["e_b"] == pytest.approx(free_flow["e_b"], abs=5e-3)


def test_a_flow_stopped_within_its_growth_ramp_is_not_finished_by_newton(tmp_path):
    """Ten steps of a 100-step ramp: the targets are not reached, there is no growth path for
    Newton to follow, and the run ends as the flow left it (not converged)."""
    s = run(confined(tmp_path, finish="newton", max_steps=10), progress=False)
    assert s["n_steps"] == 10 and not s["converged"]
    assert s["newton_iterations"] == 0 and not s["newton_converged"]
