"""Self-contact and remeshing that switch on by themselves when a run needs them.

``AutoEngage.observe`` runs after every accepted step (and once before the first):

* self-contact (``contact.auto`` with ``contact.enabled`` false): once the oracle
  (``count_self_intersections``) finds crossing triangles, the run goes back to the last
  accepted state in which no two facing sheets beyond the exclusion rings came within d̂, where
  the barrier is zero, and goes on from there with the barrier and the fold barriers on (the
  pair search that tells is skipped while a ``GapBound`` proves its answer);
* remeshing (``stepper.remesh_auto`` with ``remesh_min_angle_deg`` 0): once no step size keeps
  every triangle angle above the floor (``rescue``, on the stepper's ``StepCollapse``), the run
  goes back to the last accepted state whose angles were all ≥ ``REMESH_ANGLE_DEG`` and goes on
  with remeshing below that angle, the target edges those the policy fixes at the start.

Until it engages the rule only reads the state, so a run that needs neither is the run without
them, step for step. ``explain_divergence`` turns a run's last rejection into why the point was
not reached and what to try. Why these rules and numbers: docs/design/auto.md.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..geometry import surface
from ..geometry.intersection import count_self_intersections
from ..geometry.remesh import smallest_angle_deg
from ..model.bending import DiscreteModel
from ..model.contact import SelfContact
from ..model.hinge import HingeBarrier
from ..params import RunParams
from .step_records import Rejection, StepCollapse, StepState
from .stepper import Stepper

log = logging.getLogger(__name__)

REMESH_ANGLE_DEG = 12.0  # remeshing, once on, below this angle (the phase-diagram protocol's)
CLEAR_GAP = 1.0  # a state to go back to: no facing pair within this many d̂
GAP_REACH = 2.0  # ρ: a GapBound's search radius in d̂ (0: the pair search after every step)
GAP_FACING = 0.15  # μ: pairs with facing margin below this count in a GapBound
GAP_BACKOFF = 8  # searches without a GapBound after bounds that answered for no state, at most
ROUND_OFF = 1e-9  # a GapBound's slack, in d̂ and in units of the facing margin


@dataclass
class Snapshot:
    """An accepted state to go back to: positions (N,3), the stepper's model and its state."""

    x: np.ndarray
    model: DiscreteModel
    state: StepState
    clock: int  # ``AutoEngage.clock`` when it was taken


@dataclass
class GapBound:
    """A proof that the probe's pair search finds no pair within d̂, for states near a searched one.

    At the searched state x⁰ every pair the search could see on these cells (``SelfContact.
    clearance``: vertex–triangle and edge–edge, beyond the exclusion rings) whose facing margin
    is c⁰ < μ lies at distance d⁰ ≥ g d̂ (g ≤ ρ; those not counted are beyond ρ d̂ or have
    c⁰ ≥ μ). At a state x on the same cells, with δ = max_k |x_k − x⁰_k| and the largest chords
    C_f = max_T |ν_T − ν⁰_T| of the triangle normals and C_v = max_k |ω_k − ω⁰_k| of the vertex
    normals, the search finds no pair if

        2δ < (g − 1) d̂,   2 C_f < μ,   2 C_v < μ:

    a pair's distance is d ≥ d⁰ − 2δ > d̂ (its closest points are convex combinations of
    corners that moved at most δ), and its margin c ≥ c⁰ − 2C (ν'_f·ν'_T ≥ ν_f·ν_T − 2C_f; w'_a·
    w'_b ≥ w_a·w_b − 8C_v for w = ω₀ + ω₁, |w| ≤ 2), so a pair facing at x (c < 0) had
    c⁰ < μ and was counted. δ ≤ Σ_steps max_k |Δx_k|, so 2 Σ_steps max|Δx| < (g − 1) d̂ is
    enough. docs/design/auto.md#contact-after-a-crossing-from-the-last-open-state.
    """

    x: np.ndarray  # (N,3) the searched state x⁰
    cells: np.ndarray  # (T,3) its triangles
    face_normals: np.ndarray  # (T,3) ν⁰
    vertex_normals: np.ndarray  # (N,3) ω⁰
    slack: float  # (g − 1) d̂, a length
    facing: float  # μ
    steps: int = 0  # states it has answered for

    @classmethod
    def of(cls, probe: SelfContact, x, cells, g: float, facing: float) -> GapBound:
        """The bound at x (N,3), cells of ``probe.clearance(x, cells, ρ, facing)`` = g > 1."""
        nu, om = _normals(x, cells)
        slack = (g - 1.0 - ROUND_OFF) * probe.dhat
        return cls(x.copy(), np.array(cells), nu, om, slack, facing)

    def holds(self, x, cells) -> bool:
        """The search at x (N,3), cells would find no pair within d̂ (the inequalities above)."""
        if cells.shape != self.cells.shape or x.shape != self.x.shape:
            return False
        if not np.array_equal(cells, self.cells):
            return False
        if 2.0 * float(np.linalg.norm(x - self.x, axis=1).max()) >= self.slack:
            return False
        nu, om = _normals(x, cells)
        limit = 0.5 * self.facing * (1.0 - ROUND_OFF)
        chord = max(_largest_chord(nu, self.face_normals), _largest_chord(om, self.vertex_normals))
        return chord < limit


def _normals(x, cells) -> tuple[np.ndarray, np.ndarray]:
    """(ν (T,3) unit triangle normals, ω (N,3) unit vertex normals)."""
    fa = surface.face_area_vectors(x, cells)
    return fa / np.linalg.norm(fa, axis=1)[:, None], surface.vertex_normals(x, cells)


def _largest_chord(a, b) -> float:
    """max_k |a_k − b_k| over rows of (M,3) arrays."""
    return float(np.linalg.norm(a - b, axis=1).max())


class AutoEngage:
    """The automatic rule of one run; ``on_change(section, changes, terms)`` follows it.

    ``on_change`` gets the RunParams section and fields that engaging set (so that checkpoints
    and the summary hold the model the run now has) and the (contact, hinge) terms in use.
    """

    def __init__(
        self,
        p: RunParams,
        contact_h: float,
        x,
        cells,
        on_change: Callable[[str, dict, tuple | None], None] | None = None,
    ):
        """The rule for the parameters ``p``, barrier length ``contact_h``, start x (N,3), cells."""
        self.contact_params, self.contact_h = p.contact, contact_h
        self.watch_contact = p.contact.auto and not p.contact.enabled
        self.watch_remesh = p.stepper.remesh_auto and p.stepper.remesh_min_angle_deg == 0
        probe = dataclasses.replace(
            p.contact,
            enabled=True,
            distance=CLEAR_GAP * p.contact.distance,
            fold_range=0.0,
            hinge_angle_deg=0.0,
        )
        self.probe = SelfContact(probe, h=contact_h)
        self.gap_reach = GAP_REACH  # 0: the pair search after every step, no GapBound
        self.gap_bound: GapBound | None = None
        self.gap_searches = self.gap_skips = 0  # states searched / answered by a GapBound
        self._backoff = self._wait = 0  # searches to go with the probe's own search
        edges = surface.edge_lengths(x, cells)
        self.start_edges = (float(edges.mean()), float(edges.max()))
        # the states to go back to: open gaps (contact), every angle >= REMESH_ANGLE_DEG (remesh)
        self.snapshots: dict[str, Snapshot] = {}
        self.clock = 0  # observations so far (a snapshot's time; steps repeat after going back)
        self.on_change = on_change

    @property
    def watching(self) -> bool:
        """Something may still switch on."""
        return self.watch_contact or self.watch_remesh

    def observe(self, stepper: Stepper, x, state: StepState) -> np.ndarray:
        """After an accepted step: engage what the state needs; the positions to go on from.

        These are x itself, or a snapshot's after engaging (``state`` is then restored in
        place, and the stepper's model with it).
        """
        self.clock += 1
        if self.watch_contact:
            x = self._watch_contact(stepper, x, state)
        if self.watch_remesh and smallest_angle_deg(x, stepper.cells) >= REMESH_ANGLE_DEG:
            self._keep("remesh", stepper, x, state)
        return x

    def rescue(self, stepper: Stepper, error: StepCollapse, x, state: StepState):
        """After a step from x (N,3) collapsed: the positions to go on from, or None.

        A collapse at the angle floor with remeshing off turns remeshing on from the last state
        with every angle ≥ ``REMESH_ANGLE_DEG``; any other collapse is the run's end (None).
        """
        if not (self.watch_remesh and error.reason is Rejection.MIN_ANGLE):
            return None
        return self._engage_remesh(stepper, state, x)

    def _keep(self, what: str, stepper: Stepper, x, state: StepState) -> None:
        self.snapshots[what] = Snapshot(x.copy(), stepper.model, state.copy(), self.clock)

    def _go_back(self, what: str, stepper: Stepper, state: StepState, event: list):
        """Restore the snapshot of ``what`` (None: stay) and record ``event``; its positions."""
        snap = self.snapshots.pop(what, None)
        events = list(state.engaged)
        self.gap_bound = None
        if snap is not None:
            stepper.restore(snap.model)
            for f in dataclasses.fields(state):
                setattr(state, f.name, getattr(snap.state.copy(), f.name))
            later = [k for k, s in self.snapshots.items() if s.clock > snap.clock]
            for k in later:  # taken after the state gone back to: not in this run's past
                del self.snapshots[k]
        state.engaged = events + [[what, state.step, *event]]
        return None if snap is None else snap.x.copy()

    # ------------------------------------------------------------------ self-contact
    def _watch_contact(self, stepper: Stepper, x, state: StepState) -> np.ndarray:
        cells = stepper.cells
        if self._gaps_open(x, cells):  # the barrier would be zero here
            self._keep("contact", stepper, x, state)
            return x
        crossings = int(count_self_intersections(x, cells))
        if not crossings:
            return x
        self.watch_contact = False
        a, step = surface.surface_area(x, cells) / (4 * math.pi), state.step
        if "contact" not in self.snapshots:
            log.warning(
                "step %d: %d crossing triangle pairs at a = %.3f and no earlier state with "
                "open gaps to go back to; self-contact stays off (rerun with --contact)",
                step,
                crossings,
                a,
            )
            return x
        x = self._go_back("contact", stepper, state, [step, crossings])
        log.info(
            "step %d: %d crossing triangle pairs at a = %.3f; back to step %d (no sheets "
            "within d̂), self-contact barrier on",
            step,
            crossings,
            a,
            state.step,
        )
        params = dataclasses.replace(self.contact_params, enabled=True)
        contact, hinge = SelfContact(params, h=self.contact_h), HingeBarrier(params)
        stepper.penalties.extend([contact] + ([hinge] if hinge.enabled else []))
        if stepper.params.remesh_min_angle_deg > 0:  # the restored state may predate them
            self._set_remesh_targets(stepper, state)
        if self.on_change is not None:
            self.on_change("contact", {"enabled": True}, (contact, hinge))
        return x

    def _gaps_open(self, x, cells) -> bool:
        """No facing pair within d̂ at x (N,3): the probe's pair search's answer, or a proof of it.

        With ``gap_reach`` ρ > 0 the search is ``SelfContact.clearance`` to ρ d̂, whose g > 1
        proves the answer (it sees every pair the probe's search sees, at the same distance)
        and gives the GapBound for the states after; the probe's own search answers where
        g ≤ 1. After a bound that answered for no state, or a search with g ≤ 1 or a pair, the
        next 1, 2, 4 … ``GAP_BACKOFF`` searches are the probe's own (the cheaper one).
        """
        bound = self.gap_bound
        if bound is not None and bound.holds(x, cells):
            bound.steps += 1
            self.gap_skips += 1
            return True
        if bound is not None:
            self._back_off(bound.steps > 0)
        self.gap_bound, self.gap_searches = None, self.gap_searches + 1
        if self.gap_reach <= 0 or self._wait > 0:
            self._wait = max(self._wait - 1, 0)
            return self.probe.smallest_gap(x, cells) >= 1.0
        g = self.probe.clearance(x, cells, self.gap_reach, GAP_FACING)
        if g <= 1.0 + ROUND_OFF:
            self._back_off(False)
            return self.probe.smallest_gap(x, cells) >= 1.0
        self.gap_bound = GapBound.of(self.probe, x, cells, g, GAP_FACING)
        return True

    def _back_off(self, useful: bool) -> None:
        """After a bound that answered for some state (useful) or none: the searches to wait."""
        self._backoff = 0 if useful else min(max(2 * self._backoff, 1), GAP_BACKOFF)
        self._wait = self._backoff

    # ------------------------------------------------------------------ remeshing
    def _engage_remesh(self, stepper: Stepper, state: StepState, x) -> np.ndarray:
        """Remeshing on below ``REMESH_ANGLE_DEG``, from the kept state (else from x)."""
        self.watch_remesh = False
        angle = smallest_angle_deg(x, stepper.cells)
        a, step = surface.surface_area(x, stepper.cells) / (4 * math.pi), state.step
        back = self._go_back("remesh", stepper, state, [step, angle])
        if back is None:
            stepper.restore(stepper.model)  # fresh step matrices and mixing history
        stepper.set_params(
            dataclasses.replace(stepper.params, remesh_min_angle_deg=REMESH_ANGLE_DEG)
        )
        self._set_remesh_targets(stepper, state)
        log.info(
            "step %d: no step keeps the triangle angles above the floor (smallest %.1f°) at "
            "a = %.3f; back to step %d (every angle >= %g°), remeshing on below %g°",
            step + 1,
            angle,
            a,
            state.step,
            REMESH_ANGLE_DEG,
            REMESH_ANGLE_DEG,
        )
        if self.on_change is not None:
            self.on_change("stepper", {"remesh_min_angle_deg": REMESH_ANGLE_DEG}, None)
        return x if back is None else back

    def _set_remesh_targets(self, stepper: Stepper, state: StepState) -> None:
        """The target and long edges the policy would have fixed on the start mesh."""
        if state.target_edge <= 0:
            stepper.remesh_policy.set_targets(state, *self.start_edges)


#: what a run's last rejection means, and what to try
WHY = {
    Rejection.MIN_ANGLE: "the mesh cannot follow the shape (a triangle at the angle floor)",
    Rejection.CONTACT_LIMIT: "two sheets are pressed together and every step closes their gap",
    Rejection.ENERGY_ROSE: "no step size lowers the energy",
    Rejection.ENERGY_NOT_FINITE: "every step crosses a barrier",
    Rejection.DISPLACEMENT: "every step moves a vertex too far",
    Rejection.INVERTED: "every step inverts a triangle",
    Rejection.NON_FINITE: "the linear solve fails",
}


def from_the_start(p: RunParams, engaged) -> RunParams | None:
    """``p`` with what switched on by itself in a run (``StepState.engaged``) on from step 0.

    None when nothing did. For a run whose step size collapsed after that: level-3 (1.7, 0.9)
    stopped at the angle floor with remeshing from step 20 and the barrier from step 30, and
    converges with both from step 0 (docs/design/auto.md).
    """
    switched = {event[0] for event in engaged}
    if not switched:
        return None
    if "contact" in switched:
        p = p.replace("contact", enabled=True)
    if "remesh" in switched:
        p = p.replace("stepper", remesh_min_angle_deg=REMESH_ANGLE_DEG)
    return p


def advice(p: RunParams, reason: Rejection | None, engaged=()) -> str:
    """What to try after a run of ``p`` whose steps ended on ``reason``: options to rerun with.

    ``engaged``: what switched on by itself during the run (``StepState.engaged``); then both
    from the start come first (level-3 (1.7, 0.9): stopped at the floor with the barrier from
    step 30, converged with both from step 0).
    """
    remesh_off = p.stepper.remesh_min_angle_deg == 0
    if reason is Rejection.MIN_ANGLE and remesh_off:
        return f"rerun with --remesh {REMESH_ANGLE_DEG:g}"
    if reason in (Rejection.CONTACT_LIMIT, Rejection.ENERGY_NOT_FINITE) and not p.contact.enabled:
        return "rerun with --contact"
    finer = f"rerun with --level {p.initial.level + 1}" if not p.initial.mesh else "refine the mesh"
    tries = [finer, "continue from a converged neighbour (--mesh DIR/shape.vtu --keep-size)"]
    if engaged:
        tries.insert(0, f"rerun with --contact --remesh {REMESH_ANGLE_DEG:g} (both from the start)")
    if remesh_off:
        tries.append(f"--remesh {REMESH_ANGLE_DEG:g}")
    return "; or ".join(tries)


def explain_divergence(error: Exception, p: RunParams, x, cells, engaged=()) -> str:
    """The status reason of a run that stopped on ``error`` at the last accepted x (N,3), cells.

    "step size collapsed at step 105 (triangle angle below min_angle_deg) at a = 1.530,
    v = 0.712: the mesh cannot follow the shape …; rerun with --remesh 12".
    """
    reason = error.reason if isinstance(error, StepCollapse) else None
    a = surface.surface_area(x, cells) / (4 * math.pi)
    where = f"a = {a:.3f}"
    if p.target.v is not None:
        where += f", v = {surface.enclosed_volume(x, cells) / (4 * math.pi / 3):.3f}"
    modes = []
    if not p.contact.enabled:
        modes.append("self-contact off")
    if p.stepper.remesh_min_angle_deg == 0:
        modes.append("remeshing off")
    why = WHY.get(reason, "no acceptable step") if reason is not None else "no acceptable step"
    with_modes = f" with {' and '.join(modes)}" if modes else ""
    return f"{error} at {where}{with_modes}: {why}; {advice(p, reason, engaged)}"
