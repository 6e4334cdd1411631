"""Continuation of Newton–KKT equilibria along a path in the targets (A*, V*) (docs/method.md §10).

The targets follow a path s ↦ (A*(s), V*(s)), s ∈ [s0, s1] (``LinePath``: a straight line).
At a converged state (X, λ) of parameter s the tangent solves, with the Newton matrix of
``solve.newton`` (one factorisation, one more back-substitution):

    [ J    b_A  b_V ] [ψ' ]   [ 0       ]
    [ b_Aᵀ  0    0  ] [λ_A'] = [ dA*/ds ],        X(s + Δs) ≈ X + Δs ψ'ω,  λ ≈ λ + Δs λ',
    [ b_Vᵀ  0    0  ] [λ_V'] = [ dV*/ds ]

(the derivative of the constraint rows c = (A − A*(s), V − V*(s)) in s), and the Newton corrector
converges at s + Δs. Δs is scaled by (target iterations / corrector iterations), halved on a
failure. Every accepted point records its reduced inertia (negative count of the Hessian on the
A, V and rigid-motion complement) and lowest eigenvalues; when the count rises, the crossing is
located by bisection in s, and the path steps off along the critical mode (a kick along the
negative eigenvector, then a descent at fixed targets) and goes on.
Why: docs/design/continuation.md.

    path = LinePath((A0, V0), (A1, V1))
    res = continue_path(x, cells, path, penalties, lam=lam0)     # PathResult
    res.points, res.crossings                                      # PathPoint, Crossing lists
"""

from __future__ import annotations

import csv
import logging
import math
import time
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from ..analysis.modes import azimuthal_mode
from ..errors import DivergenceError, InputError, SolverError
from ..geometry import surface
from ..geometry.intersection import count_self_intersections
from ..geometry.remesh import smooth_tangential
from ..model import hessian as hs
from .kkt import SymmetricFactor
from .newton import NewtonKKT, NewtonParams, Point, reduced_spectrum

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ContinuationParams:
    """Options of ``continue_path``."""

    ds_first: float = 0.05  # first step in s
    ds_min: float = 1e-4  # below this the path stops (stalled)
    ds_max: float = 0.25
    target_iterations: int = 4  # the corrector's iteration count Δs is adapted to
    max_corrector_iterations: int = 8  # more: the step failed, Δs halved
    tol: float = 1e-8  # the corrector's stationarity (``NewtonParams.tol``)
    eigenvalues: int = 3  # lowest eigenvalues recorded per point
    bisections: int = 6  # a crossing is located to Δs / 2^bisections
    switch: bool = True  # step off along the critical mode after a crossing (else stop)
    kick: float = 0.5  # the kick's largest vertex move, in mean edges
    descent_iterations: int = 200  # Newton iterations of the descent after the kick
    max_points: int = 400
    #: > 0: when Δs falls below this after a failed corrector, snap through the stall (a
    #: Newton descent at the targets of the failed step from the last state; 0: stop)
    snap_below: float = 0.0
    #: tangential smoothing passes (``remesh.smooth_tangential``) after each accepted point,
    #: then the corrector again at its s (0: none; Newton keeps the vertex distribution)
    smooth: int = 0
    #: stop before the first accepted point whose surface intersects itself
    check_intersections: bool = False

    def __post_init__(self):
        """Check every field (InputError naming it)."""
        if not self.snap_below >= 0:
            raise InputError(f"continuation.snap_below must be >= 0, got {self.snap_below}")
        for name in ("ds_first", "ds_min", "ds_max", "tol", "kick"):
            if not getattr(self, name) > 0:
                raise InputError(f"continuation.{name} must be > 0, got {getattr(self, name)}")
        if not self.ds_min <= self.ds_first <= self.ds_max:
            raise InputError("continuation: need ds_min <= ds_first <= ds_max")
        for name in ("target_iterations", "max_corrector_iterations", "eigenvalues"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise InputError(f"continuation.{name} must be an integer >= 1")


@dataclass(frozen=True)
class LinePath:
    """The straight path (A*, V*)(s) = start + s (end − start) (R², R³; V None: free)."""

    start: tuple
    end: tuple

    def at(self, s: float) -> tuple[float, float | None]:
        """The targets (A*, V*) at s."""
        a = self.start[0] + s * (self.end[0] - self.start[0])
        if self.start[1] is None:
            return a, None
        return a, self.start[1] + s * (self.end[1] - self.start[1])

    def rate(self, s: float) -> np.ndarray:
        """(2,) d(A*, V*)/ds."""
        dv = 0.0 if self.start[1] is None else self.end[1] - self.start[1]
        return np.array([self.end[0] - self.start[0], dv])


@dataclass
class PathPoint:
    """One accepted point of a path.

    s, the reduced a, v, e_total, e_b, tension λ_A, pressure −λ_V, the reduced negative count,
    the eigenvalues nearest zero, ascending (1/R⁴; the lowest ones while the count is small),
    the corrector's iterations, the LDLᵀ factorisations so far, and the branch (0, then +1 at
    every step-off).
    """

    s: float
    a: float
    v: float
    e_total: float
    e_b: float
    tension: float
    pressure: float
    negative: int
    eigenvalues: list
    iterations: int
    factorisations: int
    branch: int = 0

    @property
    def lowest(self) -> float:
        """The lowest recorded eigenvalue."""
        return self.eigenvalues[0] if self.eigenvalues else math.nan


@dataclass
class Crossing:
    """A located change of the reduced negative count between s_before and s_after.

    ``kind``: 'bifurcation' when the branch continues past it with the count changed (the
    corrector converged there), 'fold' when no nearby state exists beyond it (the corrector
    failed at every bisection step above s_before), 'snap' when the corrector stalled at
    s_before with the count unchanged and a descent at s_after found another state
    (``ContinuationParams.snap_below``). ``mode_m``: the azimuthal number about z of the
    critical eigenvector (the lowest one's, for a snap); ``e_before``, ``e_after``: e_total
    there.
    """

    s_before: float
    s_after: float
    a: float
    v: float
    eigenvalue_before: float
    eigenvalue_after: float
    negative_before: int
    negative_after: int
    kind: str
    mode_m: int
    e_before: float
    e_after: float = math.nan  # e_total after stepping off (nan: no step-off)
    switched: bool = False
    bracket: tuple = field(default=(), repr=False)  # the two ``State``s (not in the JSON)

    def to_json(self) -> dict:
        """All fields but the bracket, for summary.json."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "bracket"}


@dataclass
class PathResult:
    """The end of a path: x (N,3), multipliers λ (2,), reached s1, points, crossings, cost."""

    x: np.ndarray
    multipliers: np.ndarray
    reached: bool
    points: list = field(default_factory=list)
    crossings: list = field(default_factory=list)
    factorisations: int = 0
    seconds: float = 0.0
    s: float = 0.0
    #: (s, x, λ) of the last accepted point without a negative direction (None: none)
    last_minimum: tuple | None = None
    stationarity: float = math.nan  # the corrector's at the end (nan: the end is a snap's)
    #: why the path stopped before s1: 'stalled', 'no snap', 'no step-off', 'point limit',
    #: 'self-intersection'
    stopped: str = ""


@dataclass
class State:
    """A converged state at s with its spectrum (eigenvectors (N,k), M-normalised)."""

    s: float
    x: np.ndarray
    lam: np.ndarray
    negative: int
    eigenvalues: np.ndarray
    vectors: np.ndarray
    iterations: int = 0
    stationarity: float = math.nan  # the corrector's last (κ/R³; nan: not from a corrector)


class CorrectorKKT(NewtonKKT):
    """Newton–KKT that accepts an unshifted factor whose reduced negative count ≤ ``allowed``.

    The continuation's corrector starts near a state of known index (negative count), also past
    a loss of stability, where the shift of ``NewtonKKT`` would turn the step into a descent
    away from the branch; ``allowed = 0`` is ``NewtonKKT``'s own rule.
    """

    allowed = 0
    strict = False  # a wrong inertia fails the corrector at once instead of shifting

    def factor_with_shift(self, p: Point, Hn, B):
        """``NewtonKKT.factor_with_shift``; when ``strict``, DivergenceError on a wrong inertia."""
        if not self.strict:
            return super().factor_with_shift(p, Hn, B)
        inertia = self.factor.factor(self.bordered(Hn, B))
        if not self.reduced_positive(p, B, inertia):
            raise DivergenceError(f"more than {self.allowed} negative directions")
        return 0.0, 1, inertia[0]

    def reduced_positive(self, p: Point, B, inertia) -> bool:
        """Whether the reduced Hessian has at most ``allowed`` negative and no zero eigenvalue."""
        if self.allowed == 0:
            return super().reduced_positive(p, B, inertia)
        neg, zero, _ = inertia
        if zero:
            return False
        schur = self.rigid_schur_eigenvalues(p, B)
        neg_s = int(np.sum(schur < 0))
        return neg + neg_s - B.shape[1] - len(schur) <= self.allowed


class Continuation:
    """A path of equilibria for one connectivity and set of penalty terms."""

    def __init__(self, cells, n, path, penalties=(), params=None, newton=None, descend=None):
        """Set up on ``cells`` (T,3), ``n`` vertices, a path (``LinePath``), penalty terms.

        ``descend(x, lam, (A*, V*)) -> (x, lam)``: the descent after a kick (default: Newton
        with its inertia correction, ``descent_iterations``).
        """
        self.cells, self.path, self.params = np.asarray(cells), path, params or ContinuationParams()
        prm = self.params
        self.newton = newton or NewtonParams(
            tol=prm.tol, max_iterations=prm.max_corrector_iterations
        )
        area, volume = path.at(0.0)
        self.solver = CorrectorKKT(self.cells, n, area, volume, penalties, self.newton)
        self.spectral = SymmetricFactor(prefix="membrane_spectrum_")
        self.descend = descend or self.newton_descent
        self.t0 = time.perf_counter()

    # ------------------------------------------------------------------ pieces
    @property
    def factorisations(self) -> int:
        """LDLᵀ factorisations so far (corrector, tangent and spectra)."""
        return self.solver.factor.factorisations + self.spectral.factorisations

    def set_targets(self, s: float) -> None:
        """Hold the targets of parameter s."""
        self.solver.area, self.solver.volume = self.path.at(s)

    def correct(self, x, lam, s: float, allowed: int, iterations=None, strict=False):
        """Newton at the targets of s from (x, λ): (x, λ, iterations) or None if not converged."""
        self.set_targets(s)
        self.solver.allowed, self.solver.sigma_last = allowed, 0.0
        self.solver.strict = strict
        cap = self.newton.max_iterations if iterations is None else iterations
        self.solver.params = NewtonParams(**{**asdict(self.newton), "max_iterations": cap})
        try:
            res = self.solver.relax(x, lam)
        except (DivergenceError, SolverError, np.linalg.LinAlgError) as e:
            log.info("corrector at s = %.6f failed: %s", s, e)
            return None
        if not res.converged:
            return None
        lam = np.r_[res.multipliers, np.zeros(2)][:2]
        return res.x, lam, len(res.history) - 1, res.history[-1].stationarity

    def tangent(self, st: State) -> tuple[np.ndarray, np.ndarray]:
        """(dX/ds (N,3), dλ/ds (2,)) at a converged state: one LDLᵀ, rhs (0, dA*/ds, dV*/ds)."""
        self.set_targets(st.s)
        sv = self.solver
        p = sv.point(st.x, st.lam)
        Hn, B, _ = sv.kkt_blocks(p)
        sv.factor.factor(sv.bordered(Hn, B))
        rhs = np.r_[np.zeros(len(p.m)), self.path.rate(st.s)[: sv.n_held]]
        z = sv.direction(p, Hn, B, rhs, 0.0)
        n = len(p.m)
        return z[:n, None] * p.omega, np.r_[z[n:], np.zeros(2 - sv.n_held)]

    def spectrum(self, s: float, x, lam):
        """(reduced negative count, lowest eigenvalues (k,), eigenvectors (N,k)) at x, λ.

        ``newton.reduced_spectrum``: K = [[WᵀHW, C], [Cᵀ, 0]], C = [B, M R], one LDLᵀ;
        the negative count minus the c columns of C; Lanczos shift-invert at σ = 0.
        """
        self.set_targets(s)
        p = self.solver.point(np.asarray(x, float), lam)
        neg, mu, vec, _ = reduced_spectrum(self.solver, self.spectral, p, self.params.eigenvalues)
        return neg, mu, vec

    def state(self, s: float, x, lam, iterations: int = 0, stationarity=math.nan) -> State:
        """The ``State`` of a converged (x, λ) at s, with its spectrum."""
        neg, mu, vec = self.spectrum(s, x, lam)
        return State(s, x, lam, neg, mu, vec, iterations, stationarity)

    def point(self, st: State, branch: int) -> PathPoint:
        """The ``PathPoint`` record of a state."""
        x, c = st.x, self.cells
        e_b = hs.bending_energy(x, c) / (8 * math.pi)
        extra = sum(t.energy(x, c) for t in self.solver.penalties) / (8 * math.pi)
        return PathPoint(
            s=st.s,
            a=surface.surface_area(x, c) / (4 * math.pi),
            v=surface.enclosed_volume(x, c) / (4 * math.pi / 3),
            e_total=e_b + extra,
            e_b=e_b,
            tension=float(st.lam[0]),
            pressure=-float(st.lam[1]),
            negative=st.negative,
            eigenvalues=[float(v) for v in st.eigenvalues],
            iterations=st.iterations,
            factorisations=self.factorisations,
            branch=branch,
        )

    def advance(self, st: State, ds: float, extra: int = 0) -> State | None:
        """Predictor along the tangent and corrector at st.s + ds (None: failed).

        ``extra`` = 0: Newton with its inertia correction (robust across contact events);
        ``extra`` > 0: unshifted steps with up to st.negative + extra negative directions, a
        wrong inertia fails at once (``CorrectorKKT.strict``): the branch past a crossing.
        """
        dx, dlam = self.tangent(st)
        h = float(np.mean(surface.edge_lengths(st.x, self.cells)))
        move = float(np.max(np.linalg.norm(dx, axis=1))) * ds
        scale = min(1.0, 2.0 * h / move) if move > 0 else 1.0  # a predictor of ≤ 2 edges
        out = self.correct(
            st.x + scale * ds * dx,
            st.lam + scale * ds * dlam,
            st.s + ds,
            st.negative + extra,
            strict=extra > 0,
        )
        if out is None:
            return None
        return self.state(st.s + ds, *out)

    # ------------------------------------------------------------------ crossings
    def locate(self, lo: State, hi: State) -> tuple[State, State, str]:
        """Bisect s between a state of count lo.negative and one of a higher count.

        Returns the bracketing states and the kind ('bifurcation' when the corrector
        converged on the far side at every step of the bisection it was asked to, else 'fold').
        """
        failures = 0
        for _ in range(self.params.bisections):
            mid = self.advance(lo, 0.5 * (hi.s - lo.s), extra=hi.negative - lo.negative)
            if mid is None:
                failures += 1
                break
            if mid.negative > lo.negative:
                hi = mid
            else:
                lo = mid
        return lo, hi, "fold" if failures else "bifurcation"

    def kicked(self, st: State, sign: float) -> np.ndarray:
        """st.x moved along ±(critical eigenvector)·ω, largest move ``kick`` mean edges."""
        p = self.solver.point(st.x, st.lam)
        phi = st.vectors[:, 0]
        h = float(np.mean(surface.edge_lengths(st.x, self.cells)))
        return st.x + sign * self.params.kick * h / np.max(np.abs(phi)) * phi[:, None] * p.omega

    def newton_descent(self, x, lam, targets):
        """Newton with the inertia correction (a descent while indefinite) at fixed targets."""
        self.solver.area, self.solver.volume = targets
        self.solver.allowed, self.solver.sigma_last, self.solver.strict = 0, 0.0, False
        prm = {**asdict(self.newton), "max_iterations": self.params.descent_iterations}
        self.solver.params = NewtonParams(**prm)
        res = self.solver.relax(x, lam)
        if not res.converged:
            raise DivergenceError(
                f"descent not converged in {len(res.history) - 1} iterations "
                f"(stationarity {res.history[-1].stationarity:.2e})"
            )
        return res.x, np.r_[res.multipliers, np.zeros(2)][:2]

    def step_off(self, st: State) -> State:
        """Kick along the critical mode (the sign of lower energy) and descend at fixed s."""
        kicks = [self.kicked(st, sg) for sg in (1.0, -1.0)]
        energies = [self.solver.energy(k) for k in kicks]
        x0 = kicks[int(np.argmin(energies))]
        x, lam = self.descend(x0, st.lam, self.path.at(st.s))
        crossings = count_self_intersections(x, self.cells)
        if crossings:
            raise DivergenceError(f"the descent ends intersecting itself ({crossings} pairs)")
        return self.state(st.s, x, lam)

    # ------------------------------------------------------------------ loop
    def run(self, x, lam, s0: float = 0.0, s1: float = 1.0) -> PathResult:
        """Continue from (x, λ) (corrected at s0 first) to s1; every accepted point recorded."""
        prm = self.params
        first = self.correct(x, lam, s0, 0, prm.descent_iterations)
        if first is None:
            raise DivergenceError(f"no converged start at s = {s0}")
        st = self.state(s0, *first)
        res = PathResult(x=st.x, multipliers=st.lam, reached=False)
        branch, ds = 0, prm.ds_first
        res.points.append(self.point(st, branch))
        last_minimum, direction = None, 1.0 if s1 >= s0 else -1.0
        while direction * (s1 - st.s) > 1e-12 and len(res.points) < prm.max_points:
            if st.negative == 0:
                last_minimum = (st.s, st.x, st.lam)
            ds = min(ds, direction * (s1 - st.s))
            nxt = self.advance(st, direction * ds)
            if nxt is None:  # a second chance past a loss of stability: one more negative
                nxt = self.advance(st, direction * ds, extra=1)
            if nxt is None:
                ds *= 0.5
                if 0 < ds < prm.snap_below:
                    new, branch = self.snap(st, direction * 2 * ds, res, branch)
                    if new is None:
                        res.stopped = "no snap"
                        break
                    st, ds = new, prm.ds_first
                    res.points.append(self.point(st, branch))
                    continue
                if ds < prm.ds_min:
                    log.warning("continuation stalled at s = %.6f", st.s)
                    res.stopped = "stalled"
                    break
                continue
            if nxt.negative > st.negative:
                new, branch = self.cross(st, nxt, res, branch)
                if new is None:
                    res.stopped = "no step-off"
                    break
                st = new
                res.points.append(self.point(st, branch))
                ds = prm.ds_first
                continue
            if prm.check_intersections and count_self_intersections(nxt.x, self.cells):
                log.warning("the path's state at s = %.6f intersects itself", nxt.s)
                res.stopped = "self-intersection"
                break
            st = self.redistributed(nxt) if prm.smooth else nxt
            res.points.append(self.point(st, branch))
            ds = min(prm.ds_max, ds * self.step_factor(st.iterations))
            log.info(
                "s = %.5f  e_total %.10f  negative %d  lowest %.3e  iterations %d",
                st.s,
                res.points[-1].e_total,
                st.negative,
                st.eigenvalues[0],
                st.iterations,
            )
        res.x, res.multipliers, res.s, res.stationarity = st.x, st.lam, st.s, st.stationarity
        res.last_minimum = last_minimum if st.negative else (st.s, st.x, st.lam)
        res.reached = abs(st.s - s1) <= 1e-12
        if not (res.reached or res.stopped):
            res.stopped = "point limit"
        res.factorisations, res.seconds = self.factorisations, time.perf_counter() - self.t0
        return res

    def redistributed(self, st: State) -> State:
        """The state st after ``smooth`` tangential smoothing passes and the corrector at its s.

        The smoothing moves the discrete fixed point by O(h³) (docs/design/newton.md); st
        itself if the corrector fails there.
        """
        x = st.x
        for _ in range(self.params.smooth):
            x = smooth_tangential(x, self.cells)[0]
        out = self.correct(x, st.lam, st.s, st.negative)
        if out is None:
            log.info("no corrector after smoothing at s = %.6f; the unsmoothed point kept", st.s)
            return st
        return self.state(st.s, *out)

    def snap(self, st: State, ds: float, res: PathResult, branch: int):
        """Past a stall at st.s: descend at the targets of st.s + ds from st, record a 'snap'.

        The new state must not intersect itself nor have more negative directions than st
        (else (None, branch), logged). Returns (state, branch + 1).
        """
        s = st.s + ds
        try:
            x, lam = self.descend(st.x, st.lam, self.path.at(s))
            crossings = count_self_intersections(x, self.cells)
            if crossings:
                raise DivergenceError(f"the descent ends intersecting itself ({crossings} pairs)")
            new = self.state(s, x, lam)
        except (DivergenceError, SolverError, np.linalg.LinAlgError) as e:
            log.warning("continuation stalled at s = %.6f; no snap to s = %.6f: %s", st.s, s, e)
            return None, branch
        if new.negative > st.negative:
            log.warning("the snap to s = %.6f ends on a saddle (%d negative)", s, new.negative)
            return None, branch
        before, after = self.point(st, branch), self.point(new, branch + 1)
        m = self.mode_number(st.x, st.vectors[:, 0])
        res.crossings.append(
            Crossing(
                st.s,
                s,
                after.a,
                after.v,
                before.lowest,
                after.lowest,
                st.negative,
                new.negative,
                "snap",
                m,
                before.e_total,
                after.e_total,
                True,
            )
        )
        log.info(
            "snap from s = %.6f to %.6f: e_total %.8f → %.8f",
            st.s,
            s,
            before.e_total,
            after.e_total,
        )
        return new, branch + 1

    def mode_number(self, x, phi) -> int:
        """The azimuthal number m of a normal mode phi (N,) about z through the mass centre of x.

        ``analysis.modes.azimuthal_mode``: rings of vertices, each ring counted for the m it
        resolves.
        """
        mass = surface.lumped_masses(x, self.cells)
        centre = mass @ x / mass.sum()
        return azimuthal_mode(phi, x, self.cells, axis=(0.0, 0.0, 1.0), center=centre).m

    def step_factor(self, iterations: int) -> float:
        """Δs ← Δs × target/iterations, clamped to [½, 2]."""
        return min(2.0, max(0.5, self.params.target_iterations / max(iterations, 1)))

    def cross(self, st: State, nxt: State, res: PathResult, branch: int):
        """Locate a crossing between st and nxt, record it, step off (or stop): (state, branch)."""
        lo, hi, kind = self.locate(st, nxt)
        pl, ph = self.point(lo, branch), self.point(hi, branch)
        m = self.mode_number(hi.x, hi.vectors[:, 0])
        c = Crossing(
            lo.s,
            hi.s,
            ph.a,
            ph.v,
            pl.lowest,
            ph.lowest,
            lo.negative,
            hi.negative,
            kind,
            m,
            ph.e_total,
        )
        c.bracket = (lo, hi)
        res.crossings.append(c)
        res.points += [pl, ph]
        log.info(
            "stability lost between s = %.6f and %.6f (%s, m = %d): lowest %.3e → %.3e",
            lo.s,
            hi.s,
            kind,
            m,
            pl.lowest,
            ph.lowest,
        )
        if not self.params.switch:
            return None, branch
        try:
            new = self.step_off(hi)
        except (DivergenceError, SolverError) as e:
            log.warning("step-off along the critical mode failed: %s", e)
            return None, branch
        c.switched, c.e_after = True, self.point(new, branch + 1).e_total
        return new, branch + 1


def continue_path(
    x, cells, path, penalties=(), lam=None, s0=0.0, s1=1.0, params=None, newton=None, descend=None
) -> PathResult:
    """Continue an equilibrium along ``path`` from s0 to s1 (module docstring).

    Args:
        x: (N,3) start positions (R), corrected at s0 first (need not be converged).
        cells: (T,3) triangles.
        path: ``LinePath`` (or any object with at(s) -> (A*, V*), rate(s) -> (2,)).
        penalties: the penalty terms (``simulation.penalty_terms``).
        lam: start multipliers (λ_A, λ_V), None: least squares.
        s0: the start's parameter.
        s1: the end's (s1 < s0: backwards).
        params: ``ContinuationParams``.
        newton: the corrector's ``NewtonParams`` (default: ``params.tol``, its iteration cap).
        descend: the descent after a kick (``Continuation``).

    Returns:
        ``PathResult``.

    Raises:
        DivergenceError: no converged state at s0.
    """
    cont = Continuation(cells, len(x), path, penalties, params, newton, descend)
    return cont.run(np.asarray(x, float), lam, s0, s1)


PATH_COLUMNS = [f.name for f in fields(PathPoint) if f.name != "eigenvalues"]


def write_path_csv(points: list, filename: str, eigenvalues: int = 3) -> None:
    """path.csv: one row per ``PathPoint`` (its fields, then mu_1 … mu_k)."""
    with open(filename, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(PATH_COLUMNS + [f"mu_{j + 1}" for j in range(eigenvalues)])
        for p in points:
            mu = (p.eigenvalues + [math.nan] * eigenvalues)[:eigenvalues]
            w.writerow([getattr(p, c) for c in PATH_COLUMNS] + [f"{v:.10g}" for v in mu])
