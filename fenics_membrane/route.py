"""Growth by continuation from a converged neighbour: ``stepper.growth = "continuation"``.

From the final state of the run in ``initial.from_run`` (its x and multipliers), the targets
move along the straight line from its (A, V) to (A*, V*),

    (A*, V*)(s) = (A₀, V₀) + s (A* − A₀, V* − V₀),   s ∈ [0, 1],

by ``solve.continuation`` (tangent predictor, Newton–KKT corrector, losses of stability
located, a stalled corrector passed by a snap: a descent a step further) to the targets;
then the flow at the targets, whose BGN tangential motion redistributes the vertices that
Newton's normal steps dragged along, and the Newton finish. If the path does not reach the
targets as a minimum (a stall without a snap, a crossing without a step-off, a surface that
intersects itself, an end with a negative direction), the flow's ramp takes the run from the
path's last minimum, and ``continuation_fallback`` says why. path.csv and path.png go into
the run directory.
Why and the measurements: docs/design/continuation.md#a-run-route-from-a-neighbour.

    fenics-membrane run --from results/a1.2_v0.8 --area 1.3 --volume 0.8 --growth continuation
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os

import numpy as np

from .errors import DivergenceError, SolverError
from .finish import NewtonFinish, flow_and_finish
from .geometry import surface
from .io import read_checkpoint, source_checkpoint
from .simulation import Prepared
from .solve.continuation import (
    ContinuationParams,
    LinePath,
    PathResult,
    continue_path,
    write_path_csv,
)
from .solve.step_records import StepState

log = logging.getLogger(__name__)

#: Δs below which a failed corrector is taken for a fold and the path snaps through it: at
#: confined level 3 the halvings from 0.05 to 10⁻⁴ cost 200 factorisations and ended stalled
SNAP_BELOW = 0.02


def start_multipliers(prep: Prepared, state: StepState) -> np.ndarray:
    """(λ_A, λ_V) of the start: the stepper state's on a restart, else the source run's."""
    source, coarse = prep.p.initial.from_run, prep.p.initial.coarse_level
    if state.step > 0 or not source:
        return np.array([state.tension, -state.pressure])
    st = read_checkpoint(source_checkpoint(source, coarse))[2]
    return np.array([st.get("tension", 0.0), -st.get("pressure", 0.0)])


def target_path(prep: Prepared) -> LinePath:
    """The straight path from the start's (A, V) to the targets (V None: free)."""
    x, cells, t = prep.x, prep.cells, prep.p.target
    volume = None if t.volume is None else surface.enclosed_volume(x, cells)
    return LinePath((surface.surface_area(x, cells), volume), (t.area, t.volume))


def failure(res: PathResult | None, error: str | None) -> str | None:
    """Why the path is not the run's result (None: it reached the targets as a minimum)."""
    if error:
        return error
    assert res is not None
    end = res.points[-1]
    if not res.reached:
        return f"the path stopped at s = {res.s:.4f} ({res.stopped})"
    if end.negative:
        return f"the path ends on a saddle ({end.negative} negative directions)"
    return None


def path_fields(res: PathResult | None, why: str | None) -> dict:
    """The summary's continuation fields of a path (``summary.Convergence``)."""
    points = res.points if res else []
    return {
        "continuation_points": len(points),
        "continuation_factorisations": res.factorisations if res else 0,
        "continuation_s": res.s if res else 0.0,
        "bifurcations": [crossing_record(c) for c in (res.crossings if res else [])],
        "continuation_fallback": why,
    }


def crossing_record(c) -> dict:
    """One ``bifurcations`` entry: s (the far side), the bracket, eigenvalues, kind, m, e_total."""
    d = c.to_json()
    return {
        "s": d.pop("s_after"),
        "a": d.pop("a"),
        "v": d.pop("v"),
        "eigenvalue_before": d.pop("eigenvalue_before"),
        "eigenvalue_after": d.pop("eigenvalue_after"),
        "kind": d.pop("kind"),
        "m": d.pop("mode_m"),
        **d,
    }


def follow(prep: Prepared, state: StepState, terms) -> tuple[PathResult | None, str | None]:
    """``continue_path`` from the start to the targets: (result or None, error or None)."""
    p = prep.p
    params = ContinuationParams(tol=p.stepper.tol, snap_below=SNAP_BELOW, check_intersections=True)
    lam = start_multipliers(prep, state)
    try:
        return continue_path(prep.x, prep.cells, target_path(prep), terms, lam, params=params), None
    except (DivergenceError, SolverError, np.linalg.LinAlgError) as e:
        return None, f"no converged start: {e}"


def continuation_growth(prep: Prepared, state: StepState, on_step, show):
    """(x, state, record): the path to the targets, then the flow there and Newton.

    The flow starts on the path's end, or on its last minimum when the path failed (then with
    the ramp from that point's area and volume); the record is the flow's ``NewtonFinish``
    with the summary's continuation fields in ``path``.
    """
    p, stepper = prep.p, prep.stepper
    container = prep.terms[0]
    terms = [t for t in stepper.penalties if t is not container or p.container.enabled]
    res, error = follow(prep, state, terms)
    why = failure(res, error)
    if res is not None and prep.comm.rank == 0:
        write_path(res, p.output.out)
    if why is None:
        assert res is not None
        x = res.x
    else:
        s, x, _ = res.last_minimum if res and res.last_minimum else (0.0, prep.x, None)
        log.warning("continuation: %s; the flow's ramp from s = %.4f to the targets", why, s)
    x, state, record = flow_from(prep, state, x, on_step, show)
    record.path = path_fields(res, why)
    return x, state, record


def flow_from(prep: Prepared, state: StepState, x, on_step, show):
    """The flow (its ramp from x's A, V; none on the targets) and the Newton finish, from x."""
    p = prep.p.replace("stepper", growth="ramp", finish="newton")
    fresh = StepState(
        tau=p.stepper.tau0,
        area0=surface.surface_area(x, prep.cells),
        volume0=surface.enclosed_volume(x, prep.cells),
        contact_h=state.contact_h,
        barrier_counts=state.barrier_counts,
    )
    x, fresh, record = flow_and_finish(dataclasses.replace(prep, p=p, x=x), fresh, on_step, show)
    return x, fresh, record or NewtonFinish()


def write_path(res: PathResult, out: str) -> None:
    """path.csv and path.png of a path into the run directory ``out``."""
    write_path_csv(res.points, os.path.join(out, "path.csv"))
    try:
        plot_path(res, os.path.join(out, "path.png"))
    except (ImportError, RuntimeError, ValueError) as e:  # a picture is never the result
        log.warning("no path.png: %s", e)


def plot_path(res: PathResult, filename: str) -> None:
    """path.png: e_total and the lowest eigenvalue against s, the branch changes marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = [q.s for q in res.points]
    fig, (ax, bx) = plt.subplots(2, 1, sharex=True, figsize=(6, 5))
    ax.plot(s, [q.e_total for q in res.points], "o-", ms=3)
    ax.set_ylabel("e_total (8πκ)")
    bx.plot(s, [q.lowest for q in res.points], "o-", ms=3)
    bx.axhline(0.0, color="k", lw=0.5)
    bx.set_yscale("symlog", linthresh=1.0)
    bx.set_ylabel("lowest eigenvalue (κ/R⁴)")
    bx.set_xlabel("s (0: the start's area and volume, 1: the targets)")
    for c in res.crossings:
        for axis in (ax, bx):
            axis.axvline(c.s_after, color="r", lw=0.5)
    ends = [q for q in res.points if math.isfinite(q.e_total)]
    ax.set_title(f"{len(ends)} points, {res.factorisations} LDLᵀ, {len(res.crossings)} changes")
    fig.tight_layout()
    fig.savefig(filename, dpi=120)
    plt.close(fig)
