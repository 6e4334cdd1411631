"""When the stepper remeshes, which budget a remesh draws on, and a remesh that keeps gaps.

After every accepted step (and once before the first) ``RemeshPolicy.plan`` looks at the mesh:
θ_min its smallest triangle angle (degrees), ℓ_max its longest edge. A remesh is due when

* quality: θ_min < ``remesh_min_angle_deg`` or ℓ_max > ``long_edge`` — BGN steps only: during the
  growth ramp, before the first step, and ``after_ramp_remeshes_max`` times after the ramp;
* angle floor: θ_min < ``min_angle_deg`` + ``floor_band_deg`` (either phase, its own budget);
* degraded: a normal-only phase with θ_min < ``degraded_angle_ratio`` × θ_min at the switch;
* stalled: a normal-only phase without progress for ``normal_stall_steps`` steps.

Normal-only steps keep their mesh otherwise: a remesh restarts the tangential relaxation. The
remesh itself (``remesh_keeping_gaps``) closes no gap between sheets and lands on the held
constraints. Why each rule and budget: docs/design/stepping.md.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..geometry import surface
from ..geometry.intersection import count_self_intersections
from ..geometry.remesh import frozen_mask, improve_mesh, smallest_angle_deg
from ..params import StepperParams
from .acceleration import project_constraints

if TYPE_CHECKING:
    from .step_records import StepState

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RemeshParams:
    """Thresholds and budgets of the remesh policy (internal: not a config section).

    The one user switch, ``stepper.remesh_min_angle_deg`` (0: never remesh), and the angle floor
    ``stepper.min_angle_deg`` stay in ``StepperParams``. Budgets count remeshes per run.
    """

    long_edge_ratio: float = 1.6  # an edge this many target edges long is remeshed ...
    long_edge_start_margin: float = 1.05  # ... or this × the start's longest edge, if longer
    floor_band_deg: float = 1.0  # degrees above min_angle_deg that count as the floor
    floor_remeshes_max: int = 10  # budget of angle-floor remeshes
    degraded_angle_ratio: float = 0.6  # degraded: θ_min below this × θ_min at the switch
    degraded_remeshes_max: int = 10  # budget of degraded normal-only phase remeshes
    after_ramp_remeshes_max: int = 2  # budget of quality remeshes after the ramp
    normal_stall_steps: int = 200  # normal-only steps without progress: a stall
    stall_residual_ratio: float = 0.7  # progress: residual below this × the reference ...
    stall_energy_drop: float = 1e-3  # ... or energy below it by this, relative
    stall_remeshes_max: int = 5  # budget of stall remeshes
    angle_margin_deg: float = 5.0  # improve_mesh aims at remesh_min_angle_deg + this
    passes: int = 3  # improve_mesh passes per remesh
    gap_keep: float = 0.5  # kept soft gap s = d/d̂: ≥ this × min(s_min before, 1)
    gap_tries: int = 3  # remeshes redone, frozen where a gap closed
    gap_freeze_edges: float = 2.0  # ... frozen within this many target edges

    def __post_init__(self):
        """Check every field: counts are integers ≥ 0, the rest positive numbers."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "int":
                ok = isinstance(value, int) and value >= 0
                need = "an integer >= 0"
            else:
                ok = isinstance(value, (int, float)) and math.isfinite(value) and value > 0
                need = "a positive number"
            if not ok:
                raise InputError(f"remesh {f.name} must be {need}, got {value}")


@dataclass(frozen=True)
class RemeshPlan:
    """Why a remesh is due and which budget it draws on (at most one of the last three)."""

    ramp: bool  # the targets still move: land on the ramp's current targets
    stalled: bool  # a stalled normal-only phase: valences driven to 6, stall budget
    degraded: bool  # a degraded normal-only phase: degraded budget
    floor: bool  # a triangle near the angle floor (not degraded): floor budget
    counted: bool  # a quality remesh after the ramp: the after-ramp budget


class RemeshPolicy:
    """The remesh triggers and budgets of one run, and the remesh that keeps gaps.

    Reads and updates the budget counters and the stall window of a ``StepState``; the stepper
    builds the new model on the mesh it returns.
    """

    def __init__(self, params: RemeshParams, stepping: StepperParams, penalties: list):
        """Policy from its thresholds, the stepper's angles and the run's penalty terms.

        Args:
            params: thresholds and budgets.
            stepping: ``remesh_min_angle_deg`` (quality trigger, 0: off) and ``min_angle_deg``
                (the angle floor), degrees.
            penalties: the stepper's penalty terms; those with ``smallest_gap`` and
                ``points_closer_than`` (self-contact) have gaps a remesh must keep.
        """
        self.params, self.stepping, self.penalties = params, stepping, penalties

    @property
    def active(self) -> bool:
        """Remeshing is on (``remesh_min_angle_deg`` > 0)."""
        return self.stepping.remesh_min_angle_deg > 0

    # ------------------------------------------------------------------ triggers
    def plan(self, x, cells, state: StepState, ramp: bool) -> RemeshPlan | None:
        """The remesh due for the surface after ``state.step`` steps, or None.

        The first call fixes the target edge (the mean edge) and ``long_edge``. A stall remesh
        is counted here, whether or not the mesh then changes.

        Args:
            x: (N,3) positions.
            cells: (M,3) triangles.
            state: the run's state (phase, budgets, stall window; updated).
            ramp: whether the growth ramp still moves the targets.
        """
        p = self.params
        min_angle = smallest_angle_deg(x, cells)
        degraded = self.degraded(state, min_angle)
        near_floor = min_angle < self.stepping.min_angle_deg + p.floor_band_deg
        at_floor = near_floor or degraded
        stalled = not at_floor and self._stalled(state)
        if state.phase == "normal" and not (at_floor or stalled):
            return None
        plan = RemeshPlan(
            ramp=ramp,
            stalled=stalled,
            degraded=degraded,
            floor=near_floor and not degraded,
            counted=state.step > 0 and not ramp and not (at_floor or stalled),
        )
        if self._budget_spent(state, plan):
            return None
        edges = surface.edge_lengths(x, cells)
        if state.target_edge <= 0:  # the first call: the start mesh
            self.set_targets(state, float(np.mean(edges)), float(edges.max()))
        too_long = edges.max() > (state.long_edge or p.long_edge_ratio * state.target_edge)
        if not (too_long or min_angle < self.stepping.remesh_min_angle_deg or stalled or degraded):
            return None
        if stalled:  # the next try is a full stall window away
            state.stall_remeshes += 1
            self.restart_stall_window(state)
        return plan

    def set_targets(self, state: StepState, mean_edge: float, max_edge: float) -> None:
        """Fix the target edge (the start's mean edge) and ``long_edge`` from the start mesh."""
        p = self.params
        state.target_edge = mean_edge
        state.long_edge = max(p.long_edge_ratio * mean_edge, p.long_edge_start_margin * max_edge)

    def degraded(self, state: StepState, min_angle: float) -> bool:
        """A normal-only phase whose θ_min (degrees) fell below the ratio × its switch value."""
        return (
            state.phase == "normal"
            and min_angle < self.params.degraded_angle_ratio * state.switch_min_angle
        )

    def degraded_budget_left(self, state: StepState) -> bool:
        """Remeshing is on and the degraded-phase budget not spent."""
        return self.active and state.degraded_remeshes < self.params.degraded_remeshes_max

    def _stalled(self, state: StepState) -> bool:
        """A normal-only phase without progress for ``normal_stall_steps``, budget left."""
        return (
            state.phase == "normal"
            and math.isfinite(state.normal_best)
            and state.step - state.normal_best_step >= self.params.normal_stall_steps
            and state.stall_remeshes < self.params.stall_remeshes_max
        )

    def _budget_spent(self, state: StepState, plan: RemeshPlan) -> bool:
        """The budget ``plan`` draws on is spent."""
        p = self.params
        return (
            (plan.counted and state.remeshes_after_ramp >= p.after_ramp_remeshes_max)
            or (plan.degraded and state.degraded_remeshes >= p.degraded_remeshes_max)
            or (plan.floor and state.floor_remeshes >= p.floor_remeshes_max)
        )

    def spend(self, state: StepState, plan: RemeshPlan, x_new, cells_new) -> None:
        """Count a remesh that changed the mesh; a degraded phase's reference is its new θ_min."""
        if plan.degraded:
            state.switch_min_angle = smallest_angle_deg(x_new, cells_new)
        state.remeshes += 1
        state.remeshes_after_ramp += int(plan.counted)
        state.floor_remeshes += int(plan.floor)
        state.degraded_remeshes += int(plan.degraded)

    # ------------------------------------------------------------------ stall window
    @staticmethod
    def restart_stall_window(state: StepState) -> None:
        """No reference yet: the stall window of the normal-only phase starts at this step."""
        state.normal_best, state.normal_best_step = math.inf, state.step
        state.normal_best_energy = math.inf

    def note_progress(self, state: StepState, phase: str) -> None:
        """After a step taken in ``phase``: move the stall window's reference on progress.

        Progress of a normal-only step: r < ``stall_residual_ratio`` · r_ref or
        E < E_ref − ``stall_energy_drop`` · |E_ref| (r the stationarity residual, E the
        energy); it becomes the new reference. Any other phase clears the reference.
        """
        p = self.params
        if phase != "normal":
            self.restart_stall_window(state)
        elif (
            state.stationarity < p.stall_residual_ratio * state.normal_best
            or state.energy
            < state.normal_best_energy - p.stall_energy_drop * abs(state.normal_best_energy)
        ):
            state.normal_best, state.normal_best_step = state.stationarity, state.step
            state.normal_best_energy = state.energy

    # ------------------------------------------------------------------ the remesh
    def remesh(self, x, cells, state: StepState, plan: RemeshPlan, held: list):
        """The remesh ``plan`` asks for: ``remesh_keeping_gaps`` at the state's target edge.

        Aims at θ_min ≥ ``remesh_min_angle_deg`` + ``angle_margin_deg``, valences driven
        towards 6 for a stalled phase; during the ramp an unprojected result is accepted.
        Returns (positions (N',3), cells (M',3), report) as ``remesh_keeping_gaps``.
        """
        return self.remesh_keeping_gaps(
            x,
            cells,
            state.target_edge,
            held=held,
            unprojected_ok=plan.ramp,
            min_angle_deg=self.stepping.remesh_min_angle_deg + self.params.angle_margin_deg,
            max_passes=self.params.passes,
            regular_valence=plan.stalled,
        )

    @staticmethod
    def changed(rep: dict) -> bool:
        """The remesh changed something: an operation done or θ_min raised."""
        return not (
            rep["splits"] + rep["collapses"] + rep["flips"] == 0
            and rep["min_angle_after"] <= rep["min_angle_before"]
        )

    def remesh_keeping_gaps(
        self, x, cells, target_edge: float, held=None, unprojected_ok: bool = False, **kw
    ):
        """``improve_mesh`` that closes no gap between sheets, projected onto ``held``.

        With s = d/d̂ the soft gaps of the penalties that have them, the new surface keeps
        s ≥ ``gap_keep`` · min(s_min(old), 1); where a gap closed the surface within
        ``gap_freeze_edges`` target edges is frozen and the remesh redone, at most
        ``gap_tries`` times. The projection (``project_constraints``) moves only the surface
        farther than one target edge from where sheets are within d̂. If no try keeps the gaps,
        or the projection makes the surface intersect itself, (x, cells) come back unchanged,
        unless ``unprojected_ok``: then the remesh comes back unprojected.

        Args:
            x: (N,3) positions.
            cells: (M,3) triangles.
            target_edge: the edge length to aim at.
            held: ``Stepper.held`` list [(value, gradient, target)], or None: no projection.
            unprojected_ok: accept a remesh whose projection intersects itself, unprojected.
            **kw: passed to ``improve_mesh``.

        Returns:
            (positions (N',3), cells (M',3), report): ``improve_mesh``'s report with
            ``projected``; an unchanged surface reports no operations.
        """
        gapped = [t for t in self.penalties if hasattr(t, "smallest_gap")]
        floor = self.params.gap_keep * min([t.smallest_gap(x, cells) for t in gapped] + [1.0])
        keep = np.zeros((0, 3))
        for _ in range(self.params.gap_tries + 1):
            freeze = (keep, self.params.gap_freeze_edges * target_edge) if len(keep) else None
            xn, cn, rep = improve_mesh(x, cells, target_edge=target_edge, keep_near=freeze, **kw)
            xn, rep["projected"], usable = self._project(
                xn, cn, held, target_edge, gapped, unprojected_ok
            )
            if not usable:
                break
            hits = [t.points_closer_than(xn, cn, floor) for t in gapped]
            closed = np.vstack(hits) if hits else np.zeros((0, 3))
            if not len(closed):
                return xn, cn, rep
            log.info(
                "remesh closed a gap between sheets below %.3g d̂ at %d points; frozen "
                "there, remeshing again",
                floor,
                len(closed),
            )
            keep = np.vstack([keep, closed])
        else:
            log.warning(
                "remesh kept the old surface: it closes a gap between sheets wherever it is frozen"
            )
        rep = dict(
            rep,
            splits=0,
            collapses=0,
            flips=0,
            min_angle_after=rep["min_angle_before"],
            projected=False,
        )
        return x, cells, rep

    @staticmethod
    def _project(xn, cn, held, target_edge: float, gapped: list, unprojected_ok: bool):
        """(positions, projected, usable): ``xn`` moved onto ``held`` away from contact.

        Unusable: the projection intersects the surface itself and ``unprojected_ok`` is off.
        """
        if held is None:
            return xn, False, True
        near = [t.points_closer_than(xn, cn, 1.0) for t in gapped]
        still = frozen_mask(xn, (np.vstack(near), target_edge)) if near else None
        xp = project_constraints(xn, cn, held, mobile=None if still is None else ~still)
        if not count_self_intersections(xp, cn):
            return xp, True, True
        if not unprojected_ok:
            log.warning("remesh kept the old surface: its projection onto A, V intersects itself")
            return xn, False, False
        return xn, False, True
