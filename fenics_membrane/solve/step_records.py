"""The records of the time stepping: the state a run carries, one trial and its verdict.

``StepState`` is everything a run needs to go on exactly (it is what a checkpoint saves);
``Trial`` is one solve of a step at a given τ, ``Verdict`` its acceptance or ``Rejection``,
``StepFrame`` what the trials of one step share, and ``RejectionStreaks`` the rejections in a
row that no τ cures, which end the BGN phase. The rules that use them: ``stepper``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field
from enum import Enum

import numpy as np

from ..errors import DivergenceError
from .scheme import Geometry, Scheme

LIMITER_REJECTS_TO_NORMAL = 6  # contact-limiter rejections of BGN trials in a row: normal-only
SNAP_REJECTS_TO_NORMAL = 8  # ... or too large/inverting ones not shrinking (> 0.8×) with τ


@dataclass
class StepState:
    """Everything needed to continue a run exactly (saved in checkpoints)."""

    step: int = 0
    tau: float = 1e-3
    phase: str = "bgn"
    tangential_streak: int = 0
    switch_min_angle: float = 0.0
    tension: float = 0.0
    pressure: float = 0.0
    stationarity: float = math.inf
    energy: float = math.nan
    area0: float = math.nan  # start of the growth ramp
    volume0: float = math.nan
    order0: float = math.nan  # the held order parameter's ramp start (nan: none held)
    order_multiplier: float = 0.0  # its multiplier λ_Q (dE/dQ* = −λ_Q)
    ramp_s: float = 0.0  # ramp progress in [0, 1]
    ramp_ds: float = 0.0  # current ramp increment per step (adaptive)
    rejected: int = 0
    remeshes: int = 0
    remeshes_after_ramp: int = 0
    floor_remeshes: int = 0  # remeshes of a triangle at the angle floor (own budget)
    degraded_remeshes: int = 0  # remeshes of a degraded normal-only phase (own budget)
    target_edge: float = 0.0  # remeshing target edge (0: the mean edge at the first remesh)
    long_edge: float = 0.0  # an edge longer than this is remeshed (``RemeshParams``)
    contact_h: float = 0.0  # self-contact length scale h (d̂ = distance·h), kept across restarts
    snaps: int = 0  # accepted τ-independent energy rises (BGN tangential snaps)
    bgn_best: float = math.inf  # lowest residual of the current post-ramp BGN phase ...
    bgn_best_step: int = 0  # ... and the step that reached it (stall detection)
    normal_best: float = math.inf  # residual, step and energy at the last progress of the
    normal_best_step: int = 0  # current normal-only phase (stall remeshing)
    normal_best_energy: float = math.inf
    stall_remeshes: int = 0
    remesh_jumps: list = field(default_factory=list)  # [step, Δe_total] of each remesh
    barrier_counts: dict = field(default_factory=dict)  # the fold barriers' counts() so far
    #: what switched on by itself (``engage``): [what, step gone back to, step it was seen,
    #: crossing pairs (contact) or smallest angle (remesh)]
    engaged: list = field(default_factory=list)
    converged: bool = False
    history: list = field(default_factory=list)

    def to_dict(self):
        """The state as a plain dict (checkpoints)."""
        return asdict(self)

    def copy(self) -> StepState:
        """A copy that later steps do not change (they append to its lists and dict)."""
        return dataclasses.replace(
            self,
            remesh_jumps=list(self.remesh_jumps),
            barrier_counts=dict(self.barrier_counts),
            engaged=list(self.engaged),
            history=list(self.history),
        )


class Rejection(Enum):
    """Why a trial step is rejected; the value is the text of the log and of DivergenceError."""

    NON_FINITE = "non-finite positions"  # NaN/inf positions (also a failed solve)
    DISPLACEMENT = "displacement {dmax:.2e} > {limit} h"
    INVERTED = "inverted triangle"  # a face normal turned by more than 90°
    CONTACT_LIMIT = "step would carry a sheet too close to another"
    ENERGY_NOT_FINITE = "energy not finite (a barrier crossed)"
    ENERGY_ROSE = "energy up {rise:.2e}"
    MIN_ANGLE = "triangle angle below min_angle_deg"

    def text(self, **values) -> str:
        """The message, with the trial's numbers filled in."""
        return self.value.format(**values)


class StepCollapse(DivergenceError):
    """No τ gives an acceptable step; ``reason`` is the last trial's ``Rejection``."""

    def __init__(self, message: str, reason: Rejection | None = None):
        """The error's text and the rejection it ended on."""
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class Trial:
    """One solve of the step at a given τ."""

    x: np.ndarray  # (N,3) new positions (NaN where the solve failed)
    lam: np.ndarray  # (k,) multipliers in ``Stepper.held`` order
    F: np.ndarray  # (N,3) the force with the multipliers' terms
    d: np.ndarray  # (N,3) displacement from the old positions
    dmax: float  # largest vertex displacement (inf if not finite)


@dataclass(frozen=True)
class Verdict:
    """A trial accepted (``reason`` None) or rejected, and why."""

    reason: Rejection | None = None
    text: str = ""
    excess_rise: float | None = None  # the energy rise W₁ − W₀, where it exceeded the slack
    snap: bool = False  # accepted as a tangential snap

    @classmethod
    def reject(cls, reason: Rejection, **values) -> Verdict:
        """A rejection with its message."""
        return cls(reason, reason.text(**values))


@dataclass
class StepFrame:
    """What the trials of one step share: Γ^m, its forces and energy, the phase, the ramp."""

    phase: str  # bgn | normal | dziuk (switches to normal where BGN is blocked)
    scheme: Scheme
    geo: Geometry
    F0: np.ndarray  # (N,3) bending and penalty force at Γ^m
    W0: float  # E_h + P_c at Γ^m
    ramp: bool  # the targets move during this step
    ds: float  # the ramp increment tried (halved with τ)
    ds_max: float  # 1 / ramp_steps
    h: float  # mean edge length
    n_old: np.ndarray  # (M,3) face area vectors at Γ^m


@dataclass
class RejectionStreaks:
    """Consecutive rejections that no τ cures, and the last energy rise above the slack."""

    limited: int = 0  # by the contact limiter
    snapped: int = 0  # too large or inverting, not shrinking (> 0.8×) with τ
    snap_prev: float | None = None  # the last such trial's largest displacement
    rise_prev: float | None = None

    def note(self, reason: Rejection | None, dmax: float) -> str | None:
        """Count a rejection; the reason to leave BGN steps, once a streak is long enough."""
        self.limited = self.limited + 1 if reason is Rejection.CONTACT_LIMIT else 0
        snap_like = reason in (Rejection.DISPLACEMENT, Rejection.INVERTED)
        self.snapped = (
            self.snapped + 1
            if (snap_like and self.snap_prev is not None and dmax > 0.8 * self.snap_prev)
            else 0
        )
        self.snap_prev = dmax if snap_like else None
        if self.snapped >= SNAP_REJECTS_TO_NORMAL:
            return "BGN's tangential snap is too large or inverts a triangle at every τ"
        if self.limited >= LIMITER_REJECTS_TO_NORMAL:
            return "BGN steps blocked by the contact limiter"
        return None
