"""The end of a run's stepping: the flow to ``stepper.tol``, or the flow then Newton–KKT.

With ``stepper.finish = "newton"`` the flow relaxes only to ``stepper.newton_from`` after the
ramp, and Newton–KKT (``solve.newton``) finishes to ``stepper.tol`` (``flow_and_finish``; the
flow goes on if Newton does not converge). The converged state's constrained stability
(``solve.newton.constrained_stability``) goes into the record. Why the flow first:
docs/design/newton.md#which-fixed-point.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .errors import DivergenceError, SolverError
from .solve.newton import (
    NewtonParams,
    NewtonResult,
    constrained_stability,
    format_history,
    newton_relax,
    smoothed_while_far,
)
from .solve.step_records import StepState

if TYPE_CHECKING:
    from .simulation import Prepared

log = logging.getLogger(__name__)


@dataclass
class NewtonFinish:
    """What the Newton–KKT finish did (``stepper.finish = "newton"``).

    Its iterations, LDLᵀ factorisations, the stationarity (κ/R³) before each iteration and
    after the last, whether it reached ``stepper.tol`` (else the flow went on), its wall time (s),
    and the final state's ``Stability.to_json()`` (None unless converged).
    """

    iterations: int = 0
    factorisations: int = 0
    history: list = field(default_factory=list)
    converged: bool = False
    seconds: float = 0.0
    stability: dict | None = None
    #: ``stepper.growth = "continuation"``: the path's summary fields (``route.path_fields``)
    path: dict | None = None
    #: started far from equilibrium (the flow at its step limit; ``newton_finish``)
    far: bool = False

    @classmethod
    def of(cls, res: NewtonResult) -> NewtonFinish:
        """The record of a ``newton_relax`` result."""
        return cls(
            iterations=len(res.history) - 1,
            factorisations=res.factorisations,
            history=[r.stationarity for r in res.history],
            converged=res.converged,
        )

    def plus(self, later: NewtonFinish) -> NewtonFinish:
        """This try followed by ``later`` from the same state: counts and seconds summed.

        The histories are joined (its last entry is the final stationarity).
        """
        return dataclasses.replace(
            later,
            history=self.history + later.history,
            iterations=self.iterations + later.iterations,
            factorisations=self.factorisations + later.factorisations,
            seconds=self.seconds + later.seconds,
            far=self.far,
        )


def newton_finish(
    prep: Prepared, x, state: StepState, far: bool = False
) -> tuple[np.ndarray | None, NewtonFinish]:
    """Newton–KKT (``solve.newton``) from the flow's state x (N,3) to ``stepper.tol``.

    Starts from the flow's multipliers; the penalty terms are the flow's (a disabled container
    left out). ``far``: a start far from equilibrium (``newton.smoothed_while_far``), tried from
    the flow's multipliers, then from x's own least-squares ones (``NewtonKKT.fitted_multipliers``)
    if that does not converge. Returns (positions, record) when it converged, (None, record)
    when it did not within ``stepper.newton_max_iterations`` (``far``: at least
    ``FAR_MAX_ITERATIONS`` per start) or failed; the record sums the tries.
    Why the flow first: docs/design/newton.md#which-fixed-point.
    """
    p, stepper = prep.p, prep.stepper
    container = prep.terms[0]
    terms = [t for t in stepper.penalties if t is not container or p.container.enabled]
    params = NewtonParams(tol=p.stepper.tol, max_iterations=p.stepper.newton_max_iterations)
    params = smoothed_while_far(params) if far else params
    problem = (x, stepper.cells, p.target.area, p.target.volume, terms)
    starts = (stepper.multipliers(state), None) if far else (stepper.multipliers(state),)
    record, res = NewtonFinish(far=far), None
    for lam in starts:
        res, tried = newton_try(problem, lam, params)
        record = record.plus(tried)
        if res is not None and res.converged:
            break
    if res is None or not res.converged:
        then = "the run ends as the flow left it" if far else "the flow goes on"
        log.warning("Newton–KKT did not converge from the flow's state; %s", then)
        return None, record
    record.stability = final_stability(problem, res)
    state.tension = float(res.multipliers[0])
    if p.target.volume is not None:
        state.pressure = -float(res.multipliers[1])
    state.stationarity = record.history[-1]
    state.energy = stepper.total_energy(res.x)
    state.converged = True
    return res.x, record


def newton_try(
    problem: tuple, lam, params: NewtonParams
) -> tuple[NewtonResult | None, NewtonFinish]:
    """(result or None if it failed, its record): ``newton_relax(*problem, lam, params)``.

    ``lam``: start multipliers, None for x's least-squares ones.
    """
    start = "the flow's multipliers" if lam is not None else "fitted multipliers"
    x, cells, area, volume, terms = problem
    t0 = time.perf_counter()
    try:
        res = newton_relax(x, cells, area, volume, terms, lam, params)
    except (DivergenceError, SolverError) as e:
        log.warning("Newton–KKT from %s failed (%s)", start, e)
        return None, NewtonFinish(seconds=time.perf_counter() - t0)
    log.info("Newton–KKT finish from %s:\n%s", start, format_history(res))
    record = dataclasses.replace(NewtonFinish.of(res), seconds=time.perf_counter() - t0)
    if not res.converged:
        log.warning(
            "Newton–KKT from %s not converged in %d iterations (stationarity %.2e)",
            start,
            record.iterations,
            record.history[-1],
        )
    return res, record


def final_stability(problem: tuple, res: NewtonResult) -> dict | None:
    """``constrained_stability`` of Newton's converged state (None, logged, if it fails)."""
    _, cells, area, volume, terms = problem
    return stability_record(res.x, cells, area, volume, terms, res.multipliers)


def stability_record(
    x, cells, area, volume, terms, lam, what: str = "the final state"
) -> dict | None:
    """``constrained_stability(...).to_json()`` of x (N,3) with multipliers lam; None if it fails.

    A failure and a saddle are logged, naming ``what``.
    """
    try:
        stability = constrained_stability(x, cells, area, volume, terms, lam)
    except (SolverError, ArithmeticError, RuntimeError) as e:  # ARPACK: RuntimeError
        log.warning("no stability of %s: %s", what, e)
        return None
    if stability.negative:
        log.warning("%s is a saddle: %d negative directions", what, stability.negative)
    return stability.to_json()


def flow_and_finish(prep: Prepared, state: StepState, on_step, show):
    """(x, state, Newton record or None): the flow to tol, or the flow then Newton–KKT.

    ``finish = "newton"``: the flow (ramp included) to ``newton_from``, Newton to ``tol``; if
    Newton does not converge, the flow goes on from the hand-over state exactly as the flow
    alone would, so the run never ends worse than the flow. A flow that reaches its step limit
    after its growth ramp but before the hand-over gets Newton smoothed while far
    (``newton.smoothed_while_far``) from its last state; if that does not converge either, or
    the limit came within the ramp (the targets not yet reached: no growth path to follow),
    the run ends as the flow left it.
    """
    p, stepper = prep.p, prep.stepper
    if p.stepper.growth == "continuation":
        from .route import continuation_growth  # imports this module

        return continuation_growth(prep, state, on_step, show)
    if p.stepper.finish == "flow":
        return (*stepper.run(prep.x, state, on_step=on_step, on_progress=show), None)
    stepper.params = dataclasses.replace(p.stepper, tol=max(p.stepper.newton_from, p.stepper.tol))
    try:
        x, state = stepper.run(prep.x, state, on_step=on_step, on_progress=show)
    finally:
        stepper.set_params(prep.p.stepper)  # prep.p: with what switched on by itself
    if not state.converged and stepper.ramping(state):  # the step limit within the ramp
        return x, state, NewtonFinish()
    if not state.converged:  # the step limit after the ramp, before the hand-over
        log.info(
            "the flow stopped at its step limit at stationarity %.2e; Newton–KKT from there, "
            "smoothed while far",
            state.stationarity,
        )
        x_newton, record = newton_finish(prep, x, state, far=True)
        return (x, state, record) if x_newton is None else (x_newton, state, record)
    x_newton, record = newton_finish(prep, x, state)
    if x_newton is not None:
        return x_newton, state, record
    state.converged = False
    x, state = stepper.run(x, state, on_step=on_step, on_progress=show)
    return x, state, record
