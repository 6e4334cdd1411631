"""Adaptive implicit gradient flow with area/volume multipliers: the time stepping of one run.

One step on the frozen surface Γ^m (``Stepper.step``: attempt → verdict → update):
 1. assemble K and δE_h (dolfinx), normals, masses, penalty forces (container, contact; numpy);
 2. factor the scheme's matrix once and solve for three right-hand sides: the force
    F₀ = δE_h + δP_c (with the geometric curvature residual), δA and δV;
 3. δX(λ) = δX₀ + λ_A δX_A + λ_V δX_V is affine in the multipliers: Newton on
    (A(X+δX(λ)) − A*, V(X+δX(λ)) − V*) = 0 holds the constraints to round-off;
 4. judge the trial (``Rejection``): finite, max |δX| ≤ ``max_displacement``·h, no inverted
    triangle, passed by the contact limiter, W = E_h + P_c up by at most the energy slack
    × |W| (after the ramp), θ_min ≥ ``min_angle_deg``. A BGN or Dziuk rise above the slack
    that stays > 0.5× the last one as τ is cut is a tangential snap, accepted. A rejection
    cuts τ by 4 (by 2 during the ramp, which also halves the target increment); an accepted
    step sets τ ← min(``tau_growth``·τ, ``tau_max``), ``ramp_tau_max`` while the targets move.
Phases: BGN steps (B1, mesh-regularising) until the motion is tangential-dominated
(rms δX·ω < 0.1 rms tangential δX) ``normal_switch_steps`` steps in a row, or no 0.7× drop of
the residual in ``bgn_stall_steps`` post-ramp steps, or no τ makes a BGN trial acceptable
(``SNAP_REJECTS_TO_NORMAL``, ``LIMITER_REJECTS_TO_NORMAL``); then normal-only steps, whose
residual falls geometrically. Growth ramp: the targets A*, V* (and a held order parameter Q*,
one more affine multiplier λ_Q) move linearly from the start's over ``ramp_steps`` steps.
Converged when the stationarity residual (``Scheme.stationarity``) is below ``tol`` after the
ramp. Tension σ = λ_A, pressure p = −λ_V (δE + σδA − pδV = 0). When to remesh:
``remesh_policy``; the state, trial and verdict records: ``step_records``. The stepper never
writes files: writers are passed in as callbacks.
Why each rule: docs/design/stepping.md.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from ..errors import SolverError
from ..geometry import surface
from ..geometry.remesh import smallest_angle_deg
from ..model.bending import DiscreteModel
from ..params import StepperParams, TargetParams
from .acceleration import AndersonMixer, area_volume, project_constraints
from .remesh_policy import RemeshParams, RemeshPolicy
from .scheme import SCHEMES, Geometry
from .solver import LinearSolver
from .step_records import (
    Rejection,
    RejectionStreaks,
    StepCollapse,
    StepFrame,
    StepState,
    Trial,
    Verdict,
)

log = logging.getLogger(__name__)
MAX_ATTEMPTS = 60  # trials per step before the step is given up
TAU_MIN = 1e-14  # τ below this: the step size has collapsed
RAMP_DS_MIN = 1e-10  # the ramp increment below this: the same during the ramp


class Stepper:
    """Drives positions x (N,3, dof order) towards a constrained stationary point."""

    def __init__(
        self,
        model: DiscreteModel,
        penalties: list,
        target: TargetParams,
        params: StepperParams,
        solver: LinearSolver,
        model_factory=None,
        order=None,
        remesh: RemeshParams | None = None,
        engage=None,
    ):
        """Stepper of one run.

        Args:
            model: the discrete bending model on the start mesh.
            penalties: terms with energy, gradient and hessian_blocks(x, cells) (container,
                self-contact); ``hessian_coupling(x, cells)`` adds the off-diagonal blocks of
                a term's Gauss–Newton matrix, ``max_step_fraction(x, dx, cells)`` limits steps.
            target: the targets A*, V*.
            params: the stepping options.
            solver: the linear solver of the step matrices.
            model_factory: ``(x, cells) → DiscreteModel`` after a remesh (None: never remesh).
            order: an order parameter with value, gradient(x, cells) and target
                (``order_parameter``), held like A and V with its own multiplier.
            remesh: remesh thresholds and budgets (default ``RemeshParams()``).
            engage: the automatic contact and remeshing rule (``engage.AutoEngage``), whose
                ``observe(stepper, x, state)`` runs after every accepted step and
                ``rescue(stepper, error, x, state)`` after a ``StepCollapse`` (None: none).
        """
        self.penalties, self.target, self.order = list(penalties), target, order
        self.params, self.solver = params, solver
        self.model_factory = model_factory
        self.remesh_policy = RemeshPolicy(remesh or RemeshParams(), params, self.penalties)
        self.mixer = AndersonMixer(params.anderson_depth)
        self.engage = engage
        self._use(model)

    def set_params(self, params: StepperParams) -> None:
        """Step with ``params`` from the next step on (the remesh policy reads them too)."""
        self.params = self.remesh_policy.stepping = params

    def restore(self, model: DiscreteModel) -> None:
        """Go back to ``model``'s mesh (an earlier state's), with fresh step matrices."""
        if model is not self.model:
            self._use(model)
        self.mixer.reset()

    def _use(self, model: DiscreteModel):
        self.model, self.cells = model, model.cells
        self.schemes = {name: cls() for name, cls in SCHEMES.items()}  # fresh CSR patterns
        self.mixer.reset()

    def use_mesh(self, x, cells) -> np.ndarray:
        """Go back to the mesh of an earlier step (x (N,3), cells); returns x in its dof order.

        For an interrupt that came within a remesh, after the new mesh was adopted.
        """
        self._use(self.model_factory(x, cells))
        return self.model.mesh.x0.copy()

    # ------------------------------------------------------------------ remeshing
    def maybe_remesh(self, x, state: StepState) -> np.ndarray:
        """Remesh where ``RemeshPolicy.plan`` says so; returns positions in the new dof order.

        The remesh (flips, splits, collapses, smoothing; ``improve_mesh``) lands on the held
        constraints at the ramp's current progress; a ramp remesh it could not project
        re-anchors the ramp. A degraded phase whose remesh changes nothing goes back to BGN
        steps. Also called before the first step. κ⃗ is recomputed from (1.1) at the next step.
        Returns x itself where nothing changed (always without ``model_factory``).
        """
        policy = self.remesh_policy
        if not policy.active or self.model_factory is None:
            return x
        plan = policy.plan(x, self.cells, state, self.ramping(state))
        if plan is None:
            return x
        held = self.held(state, state.ramp_s if plan.ramp else 1.0)
        xn, cn, rep = policy.remesh(x, self.cells, state, plan, held)
        if not policy.changed(rep):
            if plan.degraded:  # nothing to gain here: BGN steps, as before
                self._back_to_bgn(state)
            return x
        if plan.ramp and not rep["projected"]:
            self._reanchor_ramp(state, xn, cn)
        policy.spend(state, plan, xn, cn)
        return self._adopt_mesh(xn, cn, state, rep, plan.stalled)

    def _adopt_mesh(self, xn, cn, state: StepState, rep: dict, stalled: bool) -> np.ndarray:
        """Rebuild the model on the new mesh; record Δe_total = (W_new − W_old)/8π of the change.

        The same surface on another mesh differs in energy by discretisation (and by the
        projection onto A, V), which no step accounts for: hence ``remesh_jumps``.
        """
        self._use(self.model_factory(xn, cn))
        xn = self.model.mesh.x0.copy()
        energy = self.total_energy(xn)
        jump = (energy - state.energy) / (8 * math.pi)  # nan before the first step
        if math.isfinite(jump):
            state.remesh_jumps.append([state.step, jump])
        state.energy = energy
        log.info(
            "step %d: remeshed%s (%d splits, %d collapses, %d flips; min angle %.1f° → "
            "%.1f°; %d → %d vertices; e_total %+.2e)",
            state.step,
            " (stalled normal-only phase)" if stalled else "",
            rep["splits"],
            rep["collapses"],
            rep["flips"],
            rep["min_angle_before"],
            rep["min_angle_after"],
            rep["n_vertices_before"],
            rep["n_vertices_after"],
            jump,
        )
        return xn

    def _reanchor_ramp(self, state: StepState, x, cells) -> None:
        """Move the ramp's start so that its targets at progress s are the surface's A, V.

        A₀ = (A − s A*)/(1 − s), the same for V and Q: for a ramp remesh whose projection onto
        the targets would make sheets cross.
        """
        s, A, V = state.ramp_s, surface.surface_area(x, cells), surface.enclosed_volume(x, cells)
        state.area0 = (A - s * self.target.area) / (1.0 - s)
        if self.target.volume is not None:
            state.volume0 = (V - s * self.target.volume) / (1.0 - s)
        if self.order is not None:
            state.order0 = (self.order.value(x, cells) - s * self.order.target) / (1.0 - s)
        log.info(
            "step %d: remesh not projected onto A, V (the projection crosses sheets); the "
            "ramp is re-anchored at the remeshed surface",
            state.step,
        )

    def can_remesh_degraded(self, state: StepState) -> bool:
        """Remeshing is on and the degraded-phase remesh budget not spent."""
        return self.model_factory is not None and self.remesh_policy.degraded_budget_left(state)

    @staticmethod
    def _enter_normal(state: StepState, min_angle: float, step: int, why: str) -> None:
        """Switch to normal-only steps; ``min_angle`` is the reference of ``degraded``."""
        state.phase, state.switch_min_angle = "normal", min_angle
        log.info("step %d: %s; switching to normal-only steps", step, why)

    @staticmethod
    def _back_to_bgn(state: StepState) -> None:
        """Switch to BGN steps, with a fresh stall window."""
        state.phase, state.tangential_streak = "bgn", 0
        state.bgn_best, state.bgn_best_step = math.inf, state.step

    # ------------------------------------------------------------------ pieces
    def geometry(self, x) -> Geometry:
        """Stiffness, masses, normals, κ⃗ = −K x / m and penalty blocks at x (N,3)."""
        K = self.model.stiffness(x)
        m = surface.lumped_masses(x, self.cells)
        coupling = [
            t.hessian_coupling(x, self.cells)
            for t in self.penalties
            if hasattr(t, "hessian_coupling")
        ]
        return Geometry(
            x=x,
            K=K,
            m=m,
            omega=surface.vertex_normals(x, self.cells),
            kappa=-(K @ x) / m[:, None],
            C=sum(
                (t.hessian_blocks(x, self.cells) for t in self.penalties), np.zeros((len(x), 3, 3))
            ),
            C_coupling=sum(coupling[1:], coupling[0]) if coupling else None,
        )

    def total_energy(self, x, geo=None) -> float:
        """E_h + P_c: the merit function of the flow (the constraints hold exactly)."""
        kappa = None if geo is None else geo.kappa
        return self.model.energy(x, kappa) + sum(t.energy(x, self.cells) for t in self.penalties)

    def base_force(self, geo) -> np.ndarray:
        """(N,3) δE_h + Σ δP of the penalty terms at ``geo.x``."""
        return self.model.bending_gradient(geo.x, geo.kappa) + sum(
            t.gradient(geo.x, self.cells) for t in self.penalties
        )

    def _ramp_progress(self, s: float) -> float:
        """The ramp's progress s clamped to 1 (1 at once without a ramp)."""
        return 1.0 if self.params.ramp_steps == 0 else min(1.0, s)

    def targets(self, state: StepState, s: float) -> tuple[float, float | None]:
        """Ramped targets at progress s: linear from (area0, volume0) to (A*, V*)."""
        s = self._ramp_progress(s)
        A = state.area0 + s * (self.target.area - state.area0)
        V = (
            None
            if self.target.volume is None
            else state.volume0 + s * (self.target.volume - state.volume0)
        )
        return A, V

    def held(self, state: StepState, s: float) -> list:
        """[(value, gradient, target)] of every held quantity at ramp progress s.

        A, V (if held), the order parameter (if any, ramped linearly from order0 like A, V);
        the order of the multipliers λ.
        """
        out = area_volume(*self.targets(state, s))
        if self.order is not None:
            q = state.order0 + self._ramp_progress(s) * (self.order.target - state.order0)
            out.append((self.order.value, self.order.gradient, q))
        return out

    def multipliers(self, state: StepState) -> list:
        """The last step's λ in ``held`` order (σ = λ_A, p = −λ_V, λ_Q)."""
        return (
            [state.tension]
            + ([-state.pressure] if self.target.volume is not None else [])
            + ([state.order_multiplier] if self.order is not None else [])
        )

    def ramping(self, state: StepState) -> bool:
        """True while the targets still move (never when the start already meets them)."""
        if self.params.ramp_steps == 0 or state.ramp_s >= 1.0:
            return False
        dA = abs(self.target.area - state.area0) / self.target.area
        dV = (
            0.0
            if self.target.volume is None
            else abs(self.target.volume - state.volume0) / self.target.volume
        )
        dQ = 0.0 if self.order is None else abs(self.order.target - state.order0)  # absolute
        return max(dA, dV, dQ) > 1e-12

    def residual(self, x, state: StepState) -> tuple[float, np.ndarray]:
        """Stationarity of the final shape with multipliers fitted by least squares."""
        geo = self.geometry(x)
        F0 = self.base_force(geo)
        G = [grad(x, self.cells) for _, grad, _ in self.held(state, 1.0)]
        w = 1 / np.sqrt(geo.m)
        rows = np.stack([np.einsum("ij,ij->i", g, geo.omega) * w for g in G], 1)
        lam = np.linalg.lstsq(rows, -np.einsum("ij,ij->i", F0, geo.omega) * w, rcond=None)[0]
        F = F0 + sum(lm * g for lm, g in zip(lam, G, strict=True))
        scheme = self.schemes["dziuk" if self.params.scheme == "dziuk" else "bgn"]
        return scheme.stationarity(geo, F), lam

    def _step_fraction(self, x, d) -> float:
        """Largest safe fraction of the move x → x + d (1: all of it) by the limiters.

        The penalty terms' ``max_step_fraction`` (self-contact: no sheet carried through
        another).
        """
        return min(
            (
                t.max_step_fraction(x, d, self.cells)
                for t in self.penalties
                if hasattr(t, "max_step_fraction")
            ),
            default=1.0,
        )

    # ------------------------------------------------------------------ one step: attempt
    def _trial(self, geo, scheme, tau, F0, held, lam0=None):
        """Solve the step for given τ; returns (x_new, lam, F_full).

        The force solve uses F0 + Σ lam0_j G_j (the last step's multipliers) and the Newton
        finds the change Δλ: the same affine family δX(λ), without cancelling large multiples
        of the δA, δV solutions, whose solver error would set a floor on the residual.
        """
        x, cells = geo.x, self.cells
        G = [grad(x, cells) for _, grad, _ in held]
        lam0 = np.zeros(len(G)) if lam0 is None else np.asarray(lam0, float)
        F0 = F0 + sum(lm * g for lm, g in zip(lam0, G, strict=True))
        P = scheme.preconditioner(geo, tau) if self.solver.wants_preconditioner else None
        self.solver.set_matrix(scheme.matrix(geo, tau), P)
        rhs = np.stack(
            [scheme.rhs(geo, tau, F0, True)] + [scheme.rhs(geo, tau, g, False) for g in G], 1
        )
        z = self.solver.solve(rhs)
        d0 = scheme.displacement(geo, z[:, 0])
        dG = [scheme.displacement(geo, z[:, j + 1]) for j in range(len(G))]
        lam = np.zeros(len(G))
        scale = np.maximum(np.abs([t for _, _, t in held]), 1.0)  # relative; absolute below 1
        for _ in range(12):
            xn = x + d0 + sum(lm * d for lm, d in zip(lam, dG, strict=True))
            res = np.array([f(xn, cells) - t for f, _, t in held])
            if np.all(np.abs(res) <= 1e-13 * scale):
                break
            J = np.array([[np.sum(g(xn, cells) * d) for d in dG] for _, g, _ in held])
            lam = lam - np.linalg.solve(J, res)
        xn = x + d0 + sum(lm * d for lm, d in zip(lam, dG, strict=True))
        return xn, lam0 + lam, F0 + sum(lm * g for lm, g in zip(lam, G, strict=True))

    def _frame(self, x, state: StepState) -> StepFrame:
        """The step's shared data at Γ^m = x (N,3)."""
        p = self.params
        phase = "dziuk" if p.scheme == "dziuk" else state.phase
        geo = self.geometry(x)
        F0 = self.base_force(geo)
        W0 = self.total_energy(x, geo)
        ramp = self.ramping(state)
        ds_max = 1.0 / max(p.ramp_steps, 1)
        return StepFrame(
            phase=phase,
            scheme=self.schemes[phase],
            geo=geo,
            F0=F0,
            W0=W0,
            ramp=ramp,
            ds=min(state.ramp_ds or ds_max, ds_max) if ramp else 0.0,
            ds_max=ds_max,
            h=float(np.mean(surface.edge_lengths(x, self.cells))),
            n_old=surface.face_area_vectors(x, self.cells),
        )

    def _attempt(self, f: StepFrame, tau: float, state: StepState) -> Trial:
        """Solve at τ for the targets at ramp progress s + ds; a failed solve gives NaN."""
        x = f.geo.x
        held = self.held(state, state.ramp_s + f.ds)
        try:
            xn, lam, F = self._trial(f.geo, f.scheme, tau, f.F0, held, self.multipliers(state))
        except (SolverError, np.linalg.LinAlgError) as e:  # e.g. MUMPS on a singular step
            xn, lam, F = np.full_like(x, np.nan), np.zeros(len(held)), f.F0
            log.debug("step %d: %s", state.step + 1, e)
        d = xn - x
        dmax = float(np.max(np.linalg.norm(d, axis=1))) if np.all(np.isfinite(d)) else math.inf
        return Trial(x=xn, lam=lam, F=F, d=d, dmax=dmax)

    # ------------------------------------------------------------------ one step: verdict
    def _judge(self, f: StepFrame, t: Trial, rise_prev: float | None) -> Verdict:
        """Accept or reject a trial; the tests in order, the first that fails is the reason."""
        p = self.params
        if not math.isfinite(t.dmax):
            return Verdict.reject(Rejection.NON_FINITE)
        if t.dmax > p.max_displacement * f.h:
            return Verdict.reject(Rejection.DISPLACEMENT, dmax=t.dmax, limit=p.max_displacement)
        n_new = surface.face_area_vectors(t.x, self.cells)
        if np.any(np.einsum("ij,ij->i", n_new, f.n_old) <= 0):
            return Verdict.reject(Rejection.INVERTED)
        if self._step_fraction(f.geo.x, t.d) < 1.0:
            return Verdict.reject(Rejection.CONTACT_LIMIT)
        return self._judge_energy(f, t, rise_prev)

    def _judge_energy(self, f: StepFrame, t: Trial, rise_prev: float | None) -> Verdict:
        """The energy and angle tests: W₁ finite, W₁ − W₀ ≤ slack·|W₀|, θ_min ≥ min_angle_deg.

        A BGN/Dziuk rise above the slack that stays > 0.5× the previous trial's does not
        shrink with τ: a tangential snap (the curvature identity re-projecting the mesh),
        accepted without the angle test.
        """
        p = self.params
        W1 = self.total_energy(t.x)
        rise = W1 - f.W0
        if not math.isfinite(W1):
            return Verdict.reject(Rejection.ENERGY_NOT_FINITE)
        slack = p.energy_slack_normal if f.phase == "normal" else p.energy_slack
        if not f.ramp and rise > slack * abs(f.W0):
            if f.phase != "normal" and rise_prev is not None and rise > 0.5 * rise_prev:
                return Verdict(excess_rise=rise, snap=True)
            return Verdict(
                Rejection.ENERGY_ROSE, Rejection.ENERGY_ROSE.text(rise=rise), excess_rise=rise
            )
        if surface.triangle_angles_deg(t.x, self.cells).min() < p.min_angle_deg:
            return Verdict.reject(Rejection.MIN_ANGLE)
        return Verdict()

    def _after_rejection(
        self,
        f: StepFrame,
        state: StepState,
        streaks: RejectionStreaks,
        v: Verdict,
        dmax: float,
        tau: float,
    ) -> float:
        """Count a rejection, leave BGN steps where no τ helps, and return the cut τ.

        τ ← τ/4 (τ/2 and ds ← ds/2 during the ramp). Raises DivergenceError once τ < TAU_MIN
        (or ds < RAMP_DS_MIN during the ramp).
        """
        state.rejected += 1
        log.debug("step %d rejected (%s), tau %.2e", state.step + 1, v.text, tau)
        blocked = streaks.note(v.reason, dmax)
        if blocked and f.phase == "bgn":  # normal-only steps: their displacement is ∝ τ
            f.phase, f.scheme = "normal", self.schemes["normal"]
            self._enter_normal(
                state, smallest_angle_deg(f.geo.x, self.cells), state.step + 1, blocked
            )
            streaks.snapped = 0
        tau *= 0.5 if f.ramp else 0.25
        f.ds *= 0.5  # during the ramp, a smaller target increment is what helps
        if tau < TAU_MIN or (f.ramp and f.ds < RAMP_DS_MIN):
            raise StepCollapse(f"step size collapsed at step {state.step + 1} ({v.text})", v.reason)
        return tau

    def step(self, x, state: StepState) -> np.ndarray:
        """One accepted step (retrying with smaller τ); updates ``state`` in place.

        Attempt (``_attempt``) → verdict (``_judge``: a ``Rejection`` or none) → on
        rejection a smaller τ (``_after_rejection``), on acceptance the update (``_record``).
        Returns the new positions (N,3).
        """
        f = self._frame(x, state)
        tau, streaks = state.tau, RejectionStreaks()
        for _ in range(MAX_ATTEMPTS):
            trial = self._attempt(f, tau, state)
            verdict = self._judge(f, trial, streaks.rise_prev)
            if verdict.excess_rise is not None:
                streaks.rise_prev = verdict.excess_rise
            if verdict.snap:
                state.snaps += 1
                log.debug(
                    "step %d: tangential snap accepted (energy +%.2e)",
                    state.step + 1,
                    verdict.excess_rise,
                )
            if verdict.reason is None:
                break
            tau = self._after_rejection(f, state, streaks, verdict, trial.dmax, tau)
        else:
            raise StepCollapse(f"no acceptable step at step {state.step + 1}", verdict.reason)
        self._record(f, state, trial, tau)
        return trial.x

    # ------------------------------------------------------------------ one step: update
    def _record(self, f: StepFrame, state: StepState, t: Trial, tau: float) -> None:
        """Book the accepted trial: residual, ramp, multipliers, energy, phase, τ, history."""
        p = self.params
        state.stationarity = f.scheme.stationarity(f.geo, t.F)
        tangential = self._is_tangential(t.d, f.geo.omega)
        state.step += 1
        if f.ramp:
            state.ramp_s = min(1.0, state.ramp_s + f.ds)
            state.ramp_ds = min(2 * f.ds, f.ds_max)
        state.tension = float(t.lam[0])
        state.pressure = float(-t.lam[1]) if self.target.volume is not None else 0.0
        state.order_multiplier = float(t.lam[-1]) if self.order is not None else 0.0
        state.energy = self.total_energy(t.x)
        min_angle = float(surface.triangle_angles_deg(t.x, self.cells).min())
        self.remesh_policy.note_progress(state, f.phase)
        self._update_phase(state, f.phase, tangential, min_angle)
        state.tau = min(
            tau * p.tau_growth, p.tau_max if not self.ramping(state) else p.ramp_tau_max
        )
        state.history.append(
            [state.step, tau, state.energy / (8 * math.pi), state.stationarity, min_angle, f.phase]
        )

    @staticmethod
    def _is_tangential(d, omega) -> bool:
        """rms(d·ω) < 0.1 rms|d − (d·ω)ω| for the step d (N,3), normals ω (N,3)."""
        dn = np.einsum("ij,ij->i", d, omega)
        dt = d - dn[:, None] * omega
        return bool(np.sqrt(np.mean(dn**2)) < 0.1 * np.sqrt(np.mean(np.sum(dt**2, 1))))

    def _update_phase(
        self, state: StepState, phase: str, tangential: bool, min_angle: float
    ) -> None:
        """Phase control after a step taken in ``phase``.

        BGN → normal-only after ``normal_switch_steps`` tangential steps in a row past the ramp,
        or after ``bgn_stall_steps`` post-ramp steps without a 0.7× drop of the residual.
        Normal-only → BGN when degraded (``RemeshPolicy.degraded``) and no remesh is left.
        """
        p = self.params
        if phase == "bgn":
            ramp = self.ramping(state)
            streak = state.tangential_streak + 1 if (tangential and not ramp) else 0
            state.tangential_streak = streak
            if ramp or state.stationarity < 0.7 * state.bgn_best:
                state.bgn_best = math.inf if ramp else state.stationarity
                state.bgn_best_step = state.step
            stalled = not ramp and state.step - state.bgn_best_step >= p.bgn_stall_steps
            if state.tangential_streak >= p.normal_switch_steps or stalled:
                self._enter_normal(
                    state,
                    min_angle,
                    state.step,
                    "BGN steps stalled" if stalled else "motion is tangential",
                )
        elif (
            phase == "normal"
            and self.remesh_policy.degraded(state, min_angle)
            and not self.can_remesh_degraded(state)
        ):
            self._back_to_bgn(state)
            log.info(
                "step %d: mesh quality fell (min angle %.1f°); back to BGN steps",
                state.step,
                min_angle,
            )

    def _accelerate(self, x_prev, x_step, state: StepState):
        """The Anderson-mixed point if it passes the step's checks and W(x_a) ≤ W(x_step).

        Checks: finite, no face turned against the plain step's, the contact limiter, the
        angle floor. Strictly no higher: the steps' energy slack let it wander.
        """
        xa = self.mixer.mix(x_prev, x_step)
        if xa is None:
            return x_step
        xa = project_constraints(xa, self.cells, self.held(state, 1.0))
        ok = (
            np.all(np.isfinite(xa))
            and np.all(
                np.einsum(
                    "ij,ij->i",
                    surface.face_area_vectors(xa, self.cells),
                    surface.face_area_vectors(x_step, self.cells),
                )
                > 0
            )
            and self._step_fraction(x_step, xa - x_step) >= 1.0
            and surface.triangle_angles_deg(xa, self.cells).min() >= self.params.min_angle_deg
        )
        energy = self.total_energy(xa) if ok else math.nan
        if not energy <= state.energy:
            self.mixer.reset()
            return x_step
        state.energy = energy
        return xa

    # ------------------------------------------------------------------ loop
    def _start(self, x, state: StepState, on_step) -> np.ndarray:
        """Before the first step: remesh a start mesh below the threshold (not counted).

        The ramp then starts at the remeshed surface; ``start_phase`` normal enters
        normal-only steps at once (keeps a converged start's mesh gauge).
        """
        p = self.params
        x_start, x = x, self.maybe_remesh(x, state)
        if x is not x_start:
            # the remesh projected onto the ramp's start or re-anchored the ramp at it (the
            # same to rounding); without a ramp, targets(·, 1) ignores area0, volume0
            state.area0 = surface.surface_area(x, self.cells)
            state.volume0 = surface.enclosed_volume(x, self.cells)
            if self.order is not None:
                state.order0 = self.order.value(x, self.cells)
            if on_step is not None:
                on_step(x, self.cells, state)  # the caller's copy must follow the new cells
        if p.start_phase == "normal" and state.phase == "bgn" and p.scheme != "dziuk":
            self._enter_normal(state, smallest_angle_deg(x, self.cells), 0, "start_phase normal")
        return x

    def run(self, x, state: StepState | None = None, on_step=None, on_progress=None):
        """Step until converged or ``max_steps``; returns (x (N,3), state).

        ``on_step(x, cells, state)`` after each step (and after a remesh before the first),
        ``on_progress(state)`` after each step.
        """
        p = self.params
        if state is None:
            state = StepState(
                tau=p.tau0,
                area0=surface.surface_area(x, self.cells),
                volume0=surface.enclosed_volume(x, self.cells),
            )
        if self.order is not None and not math.isfinite(state.order0):  # its ramp starts here
            state.order0 = self.order.value(x, self.cells)
        if state.step == 0:
            x = self._start(x, state, on_step)
        if self.engage is not None:
            x = self.engage.observe(self, x, state)
        while state.step < p.max_steps:
            if not self.ramping(state) and state.stationarity < p.tol:
                state.converged = True
                break
            x_prev, was_normal = x, state.phase == "normal" and p.scheme != "dziuk"
            try:
                x = self.step(x, state)
            except StepCollapse as e:  # what switches on by itself may go on from earlier
                x = self.engage.rescue(self, e, x, state) if self.engage is not None else None
                if x is None:
                    raise
            else:
                if was_normal and state.phase == "normal" and p.anderson_depth > 0:
                    x = self._accelerate(x_prev, x, state)
                else:
                    self.mixer.reset()
                if self.engage is not None:
                    x = self.engage.observe(self, x, state)
            x = self.maybe_remesh(x, state)
            if on_step is not None:
                on_step(x, self.cells, state)
            if on_progress is not None:
                on_progress(state)
        else:
            state.converged = state.stationarity < p.tol and not self.ramping(state)
        return x, state
