"""Run parameters: one frozen dataclass per physical term or numerical stage.

Each checks itself in ``__post_init__`` and names the field, its meaning and the allowed range.
``RunParams.from_toml`` is the one place where configuration text becomes typed values;
``default_config_text`` is what ``fenics-membrane config`` prints.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tomllib
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

log = logging.getLogger(__name__)
# options of earlier versions that saved runs may still carry: dropped with a warning on reading
RETIRED = {
    "contact": {
        "smoothing": "the exponential soft minimum of the contact distance became "
        "a p-norm (contact.soft_power)"
    }
}


def _check(cond: bool, msg: str) -> None:
    """Raise InputError(msg) unless ``cond``."""
    if not cond:
        raise InputError(msg)


def _is_kind(value, kind: str) -> bool:
    """Whether ``value`` is of the annotation's ``kind`` (bool never counts as a number)."""
    if kind == "bool":
        return isinstance(value, (bool, np.bool_))
    if isinstance(value, (bool, np.bool_)):
        return False
    if kind == "int":
        return isinstance(value, int)
    if kind == "float":
        return isinstance(value, (int, float))  # numpy's float64 is a float
    if kind == "str":
        return isinstance(value, str)
    return isinstance(value, (list, tuple))  # list


_KIND_NAMES = {
    "float": "a number",
    "int": "an integer",
    "bool": "true or false",
    "str": "a string",
    "list": "a list",
}


def _check_types(obj, section: str) -> None:
    """Raise InputError unless every field of the dataclass ``obj`` has its annotated type.

    Strict, as TOML and JSON are typed: "no" is not a boolean, true is not an integer, 1.5 is
    not an integer; an integer is a number. The message names ``section.field``.
    """
    for f in dataclasses.fields(obj):
        kinds = [k.strip() for k in str(f.type).split("|")]
        value = getattr(obj, f.name)
        if value is None and "None" in kinds:
            continue
        wanted = [k for k in kinds if k != "None"]
        if not any(_is_kind(value, k) for k in wanted):
            want = " or ".join(_KIND_NAMES[k] for k in wanted)
            unset = " (or unset)" if "None" in kinds else ""
            raise InputError(
                f"{section}.{f.name} must be {want}{unset}, got {value!r} ({type(value).__name__})"
            )


def _positive(name, value, meaning):
    """Check that ``value`` is a finite number > 0; the message names the field and its meaning."""
    _check(
        isinstance(value, (int, float)) and math.isfinite(value) and value > 0,
        f"{name} ({meaning}) must be a positive number, got {value}",
    )


@dataclass(frozen=True)
class TargetParams:
    """Targets A* = a·4π and V* = v·4π/3; v = None holds the area only."""

    a: float = 1.0  # target area A = a·4π
    v: float | None = None  # target volume V = v·4π/3 (unset or "free": area only)

    def __post_init__(self):
        """Check a > 0, v > 0 and the isoperimetric bound v ≤ a^{3/2}."""
        _check_types(self, "target")
        _positive("a", self.a, "area A = a·4π")
        if self.v is not None:
            _positive("v", self.v, "volume V = v·4π/3")
            nu = self.v / self.a**1.5
            _check(
                nu <= 1.0,
                f"reduced volume v/a^(3/2) = {nu:.6g} > 1: no closed surface has it "
                f"(isoperimetric inequality); lower v or raise a",
            )

    @property
    def area(self) -> float:
        """A* = a·4π."""
        return 4 * math.pi * self.a

    @property
    def volume(self) -> float | None:
        """V* = v·4π/3 (None: the volume is free)."""
        return None if self.v is None else 4 * math.pi / 3 * self.v

    @property
    def reduced_volume(self) -> float | None:
        """ν = v/a^{3/2} = 6√π V*/A*^{3/2} (None: the volume is free)."""
        return None if self.v is None else self.v / self.a**1.5


@dataclass(frozen=True)
class InitialParams:
    """Initial surface: an icosphere of ``level`` mapped to ``shape``, or a mesh file."""

    shape: str = "sphere"  # sphere | prolate | oblate
    aspect: float | None = None  # c/a of the spheroid; None: the spheroid of the target ν
    level: int = 4  # icosphere level (level 4 = 2562 vertices)
    #: grow and relax on this coarser icosphere level, then refine 1-to-4 up to ``level``
    #: with Newton–KKT at each level (unset: the whole run at ``level``)
    coarse_level: int | None = None
    mesh: str | None = None  # mesh file (any format meshio or gmsh reads)
    seed_depth: float = 0.2  # inward dimple at +z (growth seed; confined sphere starts only)
    #: dimple length/width; > 1: a trough along x (seeds the symmetry-broken branch)
    seed_aspect: float = 1.0
    #: 1-to-4 subdivisions of the initial mesh (curved midpoints; flat with contact on)
    refine: int = 0
    #: a mesh start as it is, not scaled to the target area: the ramp moves
    #: A and V from the mesh's to the targets (continuation from a neighbouring (a, v))
    keep_size: bool = False
    #: a run directory: start from its final state (checkpoint.npz: shape, multipliers,
    #: contact length) as it is, not scaled; the growth carries A and V to the targets
    from_run: str | None = None
    #: > 0: a smooth normal displacement of this largest size applied to the start
    perturb: float = 0.0
    perturb_seed: int = 1  # ... its random mode coefficients (surface.smooth_normal_perturbation)
    #: run a --mesh start that intersects itself or lies far outside the container (refused
    #: otherwise, with the counts)
    allow_bad_start: bool = False

    @property
    def start_level(self) -> int:
        """The icosphere level the run starts on: ``coarse_level`` if set, else ``level``."""
        return self.level if self.coarse_level is None else self.coarse_level

    def __post_init__(self):
        """Check every field against its range (InputError naming it)."""
        _check_types(self, "initial")
        _check(
            self.shape in ("sphere", "prolate", "oblate"),
            f"initial shape must be sphere, prolate or oblate, got {self.shape!r}",
        )
        _check(
            isinstance(self.level, int) and 0 <= self.level <= 8,
            f"level (icosphere refinement) must be an integer in 0..8, got {self.level}",
        )
        if self.coarse_level is not None:
            _check(
                isinstance(self.coarse_level, int) and 0 <= self.coarse_level < self.level,
                f"coarse_level (the level the run grows on) must be an integer in "
                f"0..{self.level - 1}, below level = {self.level}, got {self.coarse_level}",
            )
            _check(
                not self.mesh,
                "coarse_level refines an icosphere start (or, with --from, the coarse level "
                "of the run it starts from): it does not apply to --mesh",
            )
        if self.aspect is not None:
            _positive("aspect", self.aspect, "spheroid axis ratio c/a")
            _check(
                self.shape != "sphere",
                "aspect (spheroid axis ratio c/a) applies to a prolate or oblate start only "
                "(give --initial prolate or oblate)",
            )
            _check(
                self.shape != "prolate" or self.aspect > 1,
                f"a prolate aspect must be > 1, got {self.aspect}",
            )
            _check(
                self.shape != "oblate" or self.aspect < 1,
                f"an oblate aspect must be < 1, got {self.aspect}",
            )
        _check(
            0 <= self.seed_depth < 1,
            f"seed_depth (dimple depth) must be in [0, 1), got {self.seed_depth}",
        )
        _positive("seed_aspect", self.seed_aspect, "length/width of the seed dimple")
        _check(
            isinstance(self.refine, int) and 0 <= self.refine <= 3,
            "refine (subdivisions of the initial mesh) must be an integer in 0..3, "
            f"got {self.refine}",
        )
        _check(
            not self.keep_size or self.mesh, "keep_size applies to a mesh start only (give --mesh)"
        )
        _check(
            not (self.from_run and self.mesh),
            "initial.from_run and initial.mesh are two starts: give one of --from and --mesh",
        )
        _check(
            isinstance(self.perturb, (int, float))
            and math.isfinite(self.perturb)
            and self.perturb >= 0,
            "perturb (largest normal displacement of the start) must be a number >= 0, "
            f"got {self.perturb}",
        )
        _check(
            isinstance(self.perturb_seed, int) and self.perturb_seed >= 0,
            f"perturb_seed must be an integer >= 0, got {self.perturb_seed}",
        )


@dataclass(frozen=True)
class ContainerParams:
    """Soft spherical container P_c = (μ_c/2) ∫ (|x| − R)₊² dA (docs/method.md §2.1)."""

    enabled: bool = True  # false: a free membrane
    radius: float = 1.0  # container radius R
    stiffness: float = 1.0e3  # μ_c; 1e3 reproduces the paper's soft wall (Table 1)

    def __post_init__(self):
        """Check R > 0 and μ_c > 0."""
        _check_types(self, "container")
        _positive("container.radius", self.radius, "container radius R")
        _positive("container.stiffness", self.stiffness, "container penalty μ_c")


@dataclass(frozen=True)
class ContactParams:
    """Self-contact penalty between sheets that are close in space but not on the surface.

    Active below the distance ``distance`` (in units of the mean edge length h), neighbours
    within ``exclusion_rings`` rings excluded (docs/method.md §2.2). One ring: pairs two rings
    apart face each other only across a fold, as a smooth surface turns < 90° over two edges
    (docs/design/contact.md).
    """

    enabled: bool = False  # self-contact penalty on from the start
    #: with enabled false: switch the barrier on when sheets cross, from the last state where
    #: no two sheets were within d̂ (false: off for the whole run; docs/design/auto.md)
    auto: bool = True
    stiffness: float = 1.0  # strength of the barrier
    distance: float = 1.0  # barrier range d̂ in mean edge lengths h
    length: float = 0.0  # h itself (0: from the start: a --mesh run's own h, else the mean edge)
    #: surface neighbours within this many rings interact only across a fold:
    exclusion_rings: int = 1
    #: their facing pairs' barrier range, in units of d̂ (0: they never interact)
    fold_range: float = 0.1
    soft_power: float = 8.0  # p of the p-norm soft minimum of the distance to the other sheet
    #: two triangles at an edge whose normals part by more get a barrier (0: off)
    hinge_angle_deg: float = 150.0
    hinge_stiffness: float = 1.0  # its strength, in units of the bending energy

    def __post_init__(self):
        """Check every field against its range (InputError naming it)."""
        _check_types(self, "contact")
        _positive("contact.stiffness", self.stiffness, "self-contact penalty strength")
        _positive("contact.distance", self.distance, "self-contact range in mean edge lengths")
        _check(
            isinstance(self.length, (int, float))
            and math.isfinite(self.length)
            and self.length >= 0,
            "contact.length (the barrier's length scale h) must be a number >= 0, "
            f"got {self.length}",
        )
        _check(self.soft_power >= 1, f"contact.soft_power must be >= 1, got {self.soft_power}")
        _check(
            isinstance(self.fold_range, (int, float)) and 0 <= self.fold_range <= 1,
            f"contact.fold_range must be in [0, 1], got {self.fold_range}",
        )
        _check(
            isinstance(self.hinge_angle_deg, (int, float)) and 0 <= self.hinge_angle_deg < 180,
            f"contact.hinge_angle_deg must be in [0, 180), got {self.hinge_angle_deg}",
        )
        _positive("contact.hinge_stiffness", self.hinge_stiffness, "hinge barrier strength")
        _check(
            isinstance(self.exclusion_rings, int) and self.exclusion_rings >= 1,
            f"contact.exclusion_rings must be an integer >= 1, got {self.exclusion_rings}",
        )


def _unit_vector_or_unset(name, value, meaning):
    """Check that ``value`` is None or three finite numbers, not all 0."""
    if value is None:
        return
    ok = (
        isinstance(value, (list, tuple))
        and len(value) == 3
        and all(isinstance(c, (int, float)) and math.isfinite(c) for c in value)
    )
    _check(
        ok and math.hypot(*value) > 0,
        f"{name} ({meaning}) must be three numbers, not all 0, got {value}",
    )


@dataclass(frozen=True)
class QuadrupoleParams:
    """The quadrupole order parameter Q, or its in-plane size Δ, held at ``target``.

    Q = (1/4π) ∫ ((y·e₁)² − (y·e₂)²) dA about the symmetry axis n̂ (y = x − the area centroid,
    e₂ = n̂ × e₁); Δ is its size over all in-plane directions (``rotations = "free"``). Held
    like A and V, it gives the lowest state at given Q, for energy profiles along the path of
    symmetry breaking (``order_parameter``).
    """

    target: float | None = None  # Q* (unset: Q is free); ramped from the start's Q with A and V
    axis: list | None = None  # n̂ (unset: the start shape's symmetry axis)
    #: e₁, made orthogonal to n̂ (unset: the start's in-plane direction of largest second moment)
    direction: list | None = None
    #: free: hold the size Δ of the in-plane quadrupole (turning the shape about n̂ leaves it);
    #: fixed: Q along e₁
    rotations: str = "free"

    def __post_init__(self):
        """Check the target, the rotations mode and the frame (InputError naming the field)."""
        _check_types(self, "quadrupole")
        _check(
            self.target is None
            or (isinstance(self.target, (int, float)) and math.isfinite(self.target)),
            f"quadrupole.target (the held order parameter Q*) must be a number, got {self.target}",
        )
        _check(
            self.rotations in ("free", "fixed"),
            f"quadrupole.rotations must be free or fixed, got {self.rotations!r}",
        )
        _check(
            self.rotations == "fixed" or self.target is None or self.target > 0,
            "quadrupole.target must be > 0 with rotations = free (the size Δ ≥ 0 has no "
            f"gradient at 0), got {self.target}",
        )
        _unit_vector_or_unset("quadrupole.axis", self.axis, "the symmetry axis")
        _unit_vector_or_unset("quadrupole.direction", self.direction, "the in-plane direction e₁")
        if self.axis is not None and self.direction is not None:
            n, d = (math.hypot(*self.axis), math.hypot(*self.direction))
            cos = abs(sum(a * b for a, b in zip(self.axis, self.direction, strict=True))) / (n * d)
            _check(
                cos < 0.99, "quadrupole.direction must not be (nearly) parallel to quadrupole.axis"
            )


# the fold barriers (``fold_range``, ``hinge_angle_deg``) are on wherever contact is: facing pairs
# within the exclusion rings at 0.1 of the barrier range, and the hinge barrier beyond 150°. These
# contact settings switch them off (``phase-diagram --no-fold-barriers``, or in a config). On by
# default: they keep folds from crossing at μ_c = 3·10³ (docs/design/contact.md).
NO_FOLD_BARRIERS = {"fold_range": 0.0, "hinge_angle_deg": 0.0}


@dataclass(frozen=True)
class StepperParams:
    """Implicit gradient flow: scheme, adaptive step τ, stopping rule, growth ramp."""

    scheme: str = "bgn"  # bgn (B1 + normal-only finish) | dziuk (full L² metric)
    max_steps: int = 2000
    tol: float = 1e-6  # stop when the stationarity residual is below this
    tau0: float = 1e-3
    tau_max: float = 1e3
    tau_growth: float = 2.0
    max_displacement: float = 0.5  # largest vertex move per step, in units of the mean edge
    energy_slack: float = 1e-5  # accepted relative energy increase per step (BGN snaps)
    #: the same for normal-only steps (never a snap: displacement ∝ τ)
    energy_slack_normal: float = 1e-5
    ramp_steps: int = 100  # steps over which A, V go linearly from start to targets
    ramp_tau_max: float = 1.0e-2  # largest step size while the targets are still moving
    normal_switch_steps: int = 3  # steps of tangential-dominated motion before normal-only
    #: after the ramp, BGN steps without a 0.7x drop of the residual before normal-only
    bgn_stall_steps: int = 40
    min_angle_deg: float = 5.0  # smallest triangle angle allowed
    anderson_depth: int = 5  # Anderson mixing of normal-only steps (0: off)
    #: bgn | normal: normal-only steps from the first step (keeps a converged start's mesh gauge)
    start_phase: str = "bgn"
    remesh_min_angle_deg: float = 0.0  # remesh when a triangle angle falls below this (0: never)
    #: with remesh_min_angle_deg 0: switch remeshing on (at 12°, from the last state with every
    #: angle >= 12°) when no step keeps the angles above the floor (false: never remesh)
    remesh_auto: bool = True
    #: flow | newton: Newton–KKT (solve.newton) finishes from the flow's state at newton_from
    finish: str = "flow"
    #: finish newton: the flow's stationarity after the ramp at which Newton takes over
    newton_from: float = 1e-2
    #: finish newton: Newton's iteration cap (not converged in it: the flow goes on from the
    #: hand-over state)
    newton_max_iterations: int = 20
    #: ramp | continuation: from initial.from_run, Newton–KKT continuation in (A*, V*) to the
    #: targets (solve.continuation), the flow's ramp from the last good point if it fails
    growth: str = "ramp"

    def __post_init__(self):
        """Check every field against its range (InputError naming it)."""
        _check_types(self, "stepper")
        _check(
            self.finish in ("flow", "newton"),
            f"stepper.finish must be flow or newton, got {self.finish!r}",
        )
        _check(
            self.growth in ("ramp", "continuation"),
            f"stepper.growth must be ramp or continuation, got {self.growth!r}",
        )
        _check(
            self.growth == "ramp" or self.scheme == "bgn",
            "stepper.growth continuation needs stepper.scheme bgn (Newton's fixed point), "
            f"got scheme {self.scheme!r}",
        )
        _positive("stepper.newton_from", self.newton_from, "hand-over stationarity")
        _check(
            self.newton_max_iterations >= 1,
            f"stepper.newton_max_iterations must be an integer >= 1, "
            f"got {self.newton_max_iterations}",
        )
        _check(
            self.finish == "flow" or self.scheme == "bgn",
            "stepper.finish newton needs stepper.scheme bgn (Newton's fixed point is the BGN "
            f"scheme's normal stationarity), got scheme {self.scheme!r}",
        )
        _check(self.scheme in ("bgn", "dziuk"), f"scheme must be bgn or dziuk, got {self.scheme!r}")
        _check(
            self.start_phase in ("bgn", "normal"),
            f"start_phase must be bgn or normal, got {self.start_phase!r}",
        )
        _check(
            isinstance(self.max_steps, int) and self.max_steps >= 0,
            f"max_steps must be a non-negative integer, got {self.max_steps}",
        )
        _positive("tol", self.tol, "stationarity tolerance")
        _positive("tau0", self.tau0, "initial step size")
        _positive("tau_max", self.tau_max, "largest step size")
        _check(self.tau_growth >= 1, f"tau_growth must be >= 1, got {self.tau_growth}")
        _positive("max_displacement", self.max_displacement, "step limit in edge lengths")
        _check(self.energy_slack >= 0, f"energy_slack must be >= 0, got {self.energy_slack}")
        _check(
            self.energy_slack_normal >= 0,
            f"energy_slack_normal must be >= 0, got {self.energy_slack_normal}",
        )
        _check(
            isinstance(self.ramp_steps, int) and self.ramp_steps >= 0,
            f"ramp_steps must be a non-negative integer, got {self.ramp_steps}",
        )


@dataclass(frozen=True)
class SolverParams:
    """PETSc linear solver, options scoped by ``prefix`` (override with PETSC_OPTIONS).

    ``method`` lu: ksp_type/pc_type/factor_solver below; gmres-block: GMRES preconditioned by
    AMG (``amg``) on the scheme's block-diagonal matrix (``Scheme.preconditioner``).
    """

    prefix: str = "membrane_"  # PETSc options prefix
    method: str = "lu"  # lu (direct, MUMPS) | gmres-block (Krylov + block AMG)
    ksp_type: str = "preonly"  # KSP type of method lu
    pc_type: str = "lu"  # preconditioner of method lu (lu: direct solve)
    factor_solver: str = "mumps"  # LU package (mumps, superlu_dist, petsc)
    symmetric: bool = True  # lu: factor symmetric step matrices by LDLᵀ (pc cholesky; MUMPS only)
    rtol: float = 1e-10  # gmres-block: relative residual tolerance
    max_it: int = 500  # gmres-block: iteration limit (then the step is rejected)
    amg: str = "hypre"  # gmres-block: AMG of the diagonal blocks (hypre | gamg)

    def __post_init__(self):
        """Check every field against its range (InputError naming it)."""
        _check_types(self, "solver")
        _check(
            self.method in ("lu", "gmres-block"),
            f"solver method must be lu or gmres-block, got {self.method!r}",
        )
        _check(
            isinstance(self.rtol, float) and 0 < self.rtol < 1,
            f"solver.rtol (relative residual) must be in (0, 1), got {self.rtol}",
        )
        _check(
            isinstance(self.max_it, int) and self.max_it >= 1,
            f"solver.max_it must be an integer >= 1, got {self.max_it}",
        )
        _check(self.amg in ("hypre", "gamg"), f"solver.amg must be hypre or gamg, got {self.amg!r}")
        _check(
            isinstance(self.symmetric, bool),
            f"solver.symmetric must be true or false, got {self.symmetric!r}",
        )


@dataclass(frozen=True)
class OutputParams:
    """Where and how often to write."""

    out: str = "results/run"  # output directory
    trajectory_every: int = 10  # write the moving mesh every N accepted steps (0: never)
    checkpoint_every: int = 20
    picture: bool = True  # render shape.png
    #: estimate the discretisation error of e_b, e_total (the final mesh refined once, relaxed)
    error_bar: bool = False
    #: refine (uniformly) until the estimated error of e_total is below this (unset: no)
    accuracy: float | None = None
    #: adapt–relax cycles after the run: the mesh graded by the curvature indicator (0: none)
    adapt: int = 0
    #: vertex budget of the adapted mesh (unset: 4 × the run's vertices)
    adapt_vertices: int | None = None

    def __post_init__(self):
        """Check the directory name and the write intervals (InputError naming the field)."""
        _check_types(self, "output")
        _check(self.out.strip() != "", "output.out (the output directory) must not be empty")
        if self.accuracy is not None:
            _positive("output.accuracy", self.accuracy, "the e_total error to refine to")
        for name in ("trajectory_every", "checkpoint_every", "adapt"):
            value = getattr(self, name)
            _check(value >= 0, f"output.{name} must be an integer >= 0, got {value}")
        if self.adapt_vertices is not None:
            _check(
                self.adapt_vertices >= 12,
                f"output.adapt_vertices (the adapted mesh's vertex budget) must be an integer "
                f">= 12, got {self.adapt_vertices}",
            )


@dataclass(frozen=True)
class RunParams:
    """All parameters of one run, a section per term or stage (the TOML tables)."""

    target: TargetParams = field(default_factory=TargetParams)
    initial: InitialParams = field(default_factory=InitialParams)
    container: ContainerParams = field(default_factory=ContainerParams)
    contact: ContactParams = field(default_factory=ContactParams)
    quadrupole: QuadrupoleParams = field(default_factory=QuadrupoleParams)
    stepper: StepperParams = field(default_factory=StepperParams)
    solver: SolverParams = field(default_factory=SolverParams)
    output: OutputParams = field(default_factory=OutputParams)

    def check_consistent(self) -> None:
        """Refuse targets the sections allow one by one but not together.

        A confined volume V = v·4π/3 beyond the container's 4πR³/3 (v > R³): no shape inside
        the container holds it. (An area beyond the container's can still fold inside it.)
        The Newton finish with a held order parameter (its Hessian is not bordered); the
        continuation growth without a run to start from, or with a held order parameter.
        """
        t, c = self.target, self.container
        if c.enabled and t.v is not None:
            _check(
                t.v <= c.radius**3 * (1 + 1e-12),
                f"v = {t.v:g}: a confined volume V = v·4π/3 must fit in the container "
                f"(v ≤ R³ = {c.radius**3:g}); lower v, or free the membrane (--no-container)",
            )
        _check(
            self.stepper.finish == "flow" or self.quadrupole.target is None,
            "stepper.finish newton cannot hold the order parameter (quadrupole.target): "
            "use finish flow",
        )
        _check(
            self.stepper.growth == "ramp" or bool(self.initial.from_run),
            "stepper.growth continuation starts from a converged run: give --from RUN_DIR",
        )
        _check(
            self.stepper.growth == "ramp" or self.quadrupole.target is None,
            "stepper.growth continuation cannot hold the order parameter (quadrupole.target)",
        )
        if self.initial.coarse_level is not None:
            _check(
                self.quadrupole.target is None,
                "initial.coarse_level relaxes the refined levels by Newton–KKT, which cannot "
                "hold the order parameter (quadrupole.target)",
            )
            _check(
                self.output.accuracy is None,
                "initial.coarse_level and output.accuracy both refine the run: give one of them",
            )

    def replace(self, section: str, **changes) -> RunParams:
        """A copy with fields of one section changed (validated again)."""
        return dataclasses.replace(
            self, **{section: dataclasses.replace(getattr(self, section), **changes)}
        )

    def to_dict(self) -> dict:
        """Nested plain dict {section: {field: value}} (JSON and TOML ready)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RunParams:
        """Typed, validated parameters from {section: {field: value}}; missing ones default.

        Retired options (``RETIRED``) are dropped with a warning; unknown sections or options
        raise InputError.
        """
        defaults = cls()
        kinds = {f.name: type(getattr(defaults, f.name)) for f in dataclasses.fields(cls)}
        unknown = set(d) - set(kinds)
        _check(not unknown, f"unknown config section(s): {', '.join(map(repr, sorted(unknown)))}")
        sections = {}
        for name, kind in kinds.items():
            sec = d.get(name, {})
            _check(isinstance(sec, dict), f"config section [{name}] must be a table")
            known = {f.name for f in dataclasses.fields(kind)}
            for key in set(sec) & set(RETIRED.get(name, {})):  # e.g. a checkpoint of an older run
                log.warning("[%s] %s is no longer used: %s", name, key, RETIRED[name][key])
                sec = {k: v for k, v in sec.items() if k != key}
            bad = set(sec) - known
            _check(not bad, f"unknown option(s) in [{name}]: {', '.join(map(repr, sorted(bad)))}")
            try:
                sections[name] = kind(**{**dataclasses.asdict(kind()), **sec})
            except TypeError as e:
                raise InputError(f"config section [{name}]: {e}") from None
        return cls(**sections)

    @classmethod
    def from_toml(cls, path: str) -> RunParams:
        """Parameters from a TOML file (``v = "free"`` for an unset volume), see ``from_dict``."""
        try:
            with open(path, "rb") as f:
                d = tomllib.load(f)
        except FileNotFoundError:
            raise InputError(f"config file not found: {path}") from None
        except IsADirectoryError:
            raise InputError(f"config file {path} is a directory") from None
        except OSError as e:
            raise InputError(f"config file {path} cannot be read: {e.strerror}") from None
        except UnicodeDecodeError:
            raise InputError(f"config file {path} is not valid TOML: not UTF-8 text") from None
        except tomllib.TOMLDecodeError as e:
            raise InputError(f"config file {path} is not valid TOML: {e}") from None
        target = d.get("target")
        if isinstance(target, dict) and is_free(target.get("v")):
            target["v"] = None
        return cls.from_dict(d)


def is_free(value) -> bool:
    """Whether a volume value is the word ``free`` (any case, spaces around): the area only."""
    return isinstance(value, str) and value.strip().lower() == "free"


def _field_comments(cls) -> dict:
    """The note of each field in the class source: its trailing ``# comment`` or ``#:`` lines.

    ``#:`` lines just above a field (Sphinx's attribute comments) hold the notes too long to
    trail the field on one line; they are joined by spaces.
    """
    import inspect
    import re

    out, above = {}, []
    for line in inspect.getsource(cls).splitlines():
        doc = re.match(r"\s+#:\s?(.*)$", line)
        if doc:
            above.append(doc.group(1).strip())
            continue
        m = re.match(r"\s+(\w+):[^=]*=.*?#\s*(.*)$", line)
        f = re.match(r"\s+(\w+):[^=]*=", line)
        if m:
            out[m.group(1)] = m.group(2)
        elif f and above:
            out[f.group(1)] = " ".join(above)
        above = []
    return out


def default_config_text() -> str:
    """Commented TOML with every option at its default."""
    lines = [
        "# fenics-membrane configuration (all values are the defaults).",
        "# Units: bending rigidity κ = 1, container radius R = 1.",
        "",
    ]
    defaults = RunParams()
    for f in dataclasses.fields(RunParams):
        obj = getattr(defaults, f.name)
        doc = " ".join((type(obj).__doc__ or "").split())
        lines.append(f"[{f.name}]")
        lines.append(f"# {doc}")
        notes = _field_comments(type(obj))
        for g in dataclasses.fields(obj):
            val = getattr(obj, g.name)
            note = f"  # {notes[g.name]}" if g.name in notes else ""
            if val is None:
                lines.append(f"# {g.name} = (unset){note}")
                continue
            text = (
                ("true" if val else "false")
                if isinstance(val, bool)
                else (f'"{val}"' if isinstance(val, str) else repr(val))
            )
            lines.append(f"{g.name} = {text}{note}")
        lines.append("")
    return "\n".join(lines)
