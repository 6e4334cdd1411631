"""What the studies take and return: one frozen options record per study, and its result.

Each record holds a study's options with their defaults, the only place they are written: the
command line takes its defaults from here (``cli``), and a caller of ``table1(opts)``,
``phase_diagram(opts)`` … from the library gets the same. Each record checks itself in
``__post_init__`` with the message the command line prints (the options are named as on the
command line). The records import only ``params`` and ``errors``, so that the command line can
read them while it builds its parser without importing the studies themselves (mpi4py, scipy).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from ..errors import InputError
from ..params import ContainerParams, InitialParams, StepperParams

__all__ = [
    "CONTINUE_FACTOR",
    "Fig3Options",
    "PhaseDiagramOptions",
    "ProfileOptions",
    "ROUTES",
    "StabilityOptions",
    "StatusOptions",
    "StudyResult",
    "Table1Options",
    "check_coarse_level",
    "check_workers",
    "contact_option",
    "parse_range",
]

# A point of the phase diagram that reached its step cap without converging, and that no rescue
# route could start, continues from its checkpoint up to CONTINUE_FACTOR × the cap (on the
# level-3 grid some points converged only there, between 1.1 and 3 times the cap, before the
# rescue routes existed; docs/reproduce/phase_diagram.md).
CONTINUE_FACTOR = 5.0

Grid = str | Sequence[float]

# the phase diagram's routes to a point (``studies.branches``): growth from the sphere, the flow
# from each finished grid neighbour, growth from a symmetry-broken (trough) seed
ROUTES = ("growth", "neighbours", "broken")


#: ``phase-diagram --coarse-level auto`` (its default): every point of a grid at level 4 or
#: finer grows on this level and is refined (level 4: 34 of 35 points in 32 min on 2 cores,
#: where the points grown on level 4 would take hours; docs/reproduce/phase_diagram.md)
AUTO_COARSE_LEVEL = 3


def resolved_coarse_level(coarse_level: int | str | None, level: int) -> int | None:
    """The coarse level of ``--coarse-level`` K, "auto" or "none" at ``--level`` ``level``.

    "auto": ``AUTO_COARSE_LEVEL`` below a finer ``level``, else none; "none" or None: none.
    """
    if coarse_level == "auto":
        return AUTO_COARSE_LEVEL if isinstance(level, int) and level > AUTO_COARSE_LEVEL else None
    return None if coarse_level == "none" else coarse_level  # type: ignore[return-value]


def check_coarse_level(coarse_level: int | None, level: int) -> None:
    """Refuse a ``--coarse-level`` that is not an integer below ``--level`` (InputError)."""
    if coarse_level is None:
        return
    if not (isinstance(coarse_level, int) and 0 <= coarse_level < level):
        raise InputError(
            f"--coarse-level must be an integer in 0..{level - 1} (below --level {level}), "
            f"got {coarse_level!r}"
        )


def parse_range(text: str) -> list[float]:
    """Grid values from text: 'start:stop:step' inclusive, or numbers separated by commas.

    '1.1:1.7:0.1' gives [1.1, 1.2, …, 1.7], each rounded to two decimals beyond the step's;
    '1.2' gives [1.2].

    Raises:
        InputError: text that is neither form, or a range with step <= 0 or stop < start.
    """
    try:
        if ":" not in text:
            return [float(t) for t in text.split(",")]
        start, stop, step = (float(t) for t in text.split(":"))
    except ValueError:
        raise InputError(
            f"grid {text!r}: expected start:stop:step or numbers separated by commas"
        ) from None
    if step <= 0 or stop < start:
        raise InputError(f"grid {text!r}: need step > 0 and stop >= start")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    dec = max(0, -int(math.floor(math.log10(step))) + 2)
    return [round(start + i * step, dec) for i in range(n)]


def grid_values(grid: Grid) -> tuple[float, ...]:
    """The values of a grid given as text (``parse_range``) or as numbers."""
    return tuple(parse_range(grid) if isinstance(grid, str) else (float(g) for g in grid))


def contact_option(x: bool | float | str | None) -> bool | float | None:
    """The phase diagram's contact rule from ``--contact``.

    None: the protocol's (points with a >= 1.4); 'on' or True: every point; 'off' or False: no
    point; a number a₀ (or its text): the points with a >= a₀.
    """
    if x is None:
        return None
    if x is True or x in ("on", "true", "yes"):
        return True
    if x is False or x in ("off", "false", "no"):
        return False
    try:
        return float(x)
    except (TypeError, ValueError):
        raise InputError(f"--contact {x!r}: expected on, off or a number a0") from None


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise InputError(message)


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _positive(x) -> bool:
    return _is_number(x) and x > 0


def check_workers(workers) -> None:
    """Worker processes: an integer >= 1."""
    _check(_is_int(workers) and workers >= 1, f"--workers must be >= 1, got {workers}")


def _check_run_fields(
    level: int | None = None, stiffness: float | None = None, max_steps: int | None = None
) -> None:
    """The run parameters a study sets, checked as a run checks them (``params``)."""
    if level is not None:
        InitialParams(level=level)
    if stiffness is not None:
        ContainerParams(stiffness=stiffness)
    if max_steps is not None:
        StepperParams(max_steps=max_steps)


@dataclass(frozen=True)
class Table1Options:
    """The paper's Table 1: its six confined cases (``studies.table1``)."""

    level: int = 4  # icosphere level
    stiffness: float | None = None  # container penalty μ_c (None: the run default)
    workers: int = 1  # parallel worker processes
    ranks_per_point: int = 1  # under mpirun -n N: N/K groups of K ranks, a case per group
    max_steps: int | None = None  # step limit per case (None: the protocol's)
    adapt: int = 0  # adapt-relax cycles after each case's run (run --adapt)
    adapt_vertices: int | None = None  # their vertex budget (None: the run default)
    #: grow each case on this coarser level, then refine to ``level`` (run --coarse-level)
    coarse_level: int | None = None
    out: str = "results/table1"  # output directory

    def __post_init__(self):
        """Raise InputError naming the first bad option."""
        check_workers(self.workers)
        _check_run_fields(self.level, self.stiffness, self.max_steps)
        check_coarse_level(self.coarse_level, self.level)
        if not (isinstance(self.adapt, int) and self.adapt >= 0):
            raise InputError(f"table1: adapt must be an integer >= 0, got {self.adapt!r}")
        if self.adapt_vertices is not None and not (
            isinstance(self.adapt_vertices, int) and self.adapt_vertices > 0
        ):
            raise InputError(
                f"table1: adapt_vertices must be a positive integer, got {self.adapt_vertices!r}"
            )


@dataclass(frozen=True)
class PhaseDiagramOptions:
    """The morphological phase diagram over an (a, v) grid (``studies.phase_diagram``).

    ``a`` and ``v`` are grids as numbers or as text ('start:stop:step' or 'x,y,…');
    ``contact`` is the rule of ``contact_option``.
    """

    a: Grid = "1.1:1.7:0.1"  # scaled areas
    v: Grid = "0.5:0.9:0.1"  # scaled volumes
    level: int = 3  # icosphere level
    workers: int = 1  # parallel worker processes
    ranks_per_point: int = 1  # under mpirun -n N: N/K groups of K ranks, a point per group
    max_steps: int | None = None  # step limit per point (None: the protocol's)
    continue_factor: float = CONTINUE_FACTOR  # points at the cap continue to F × the cap (1: no)
    stiffness: float | None = None  # container penalty μ_c (None: the run default)
    contact: bool | float | str | None = None  # self-contact: on, off, a₀ (None: the protocol's)
    remesh: float | None = None  # remesh below this angle in degrees (None: the protocol's)
    fold_barriers: bool = True  # barriers on folds and hinges wherever contact is on
    routes: str = "growth"  # routes per point, comma-separated ROUTES (growth: one state each)
    #: grow each point on this coarser level, then refine to ``level`` (run --coarse-level);
    #: "auto": ``AUTO_COARSE_LEVEL`` at level 4 and finer; "none" or None: grow on ``level``
    coarse_level: int | str | None = "auto"
    out: str = "results/phase_diagram"  # output directory

    def __post_init__(self):
        """Raise InputError naming the first bad option."""
        grid_values(self.a)
        grid_values(self.v)
        f = self.continue_factor
        _check(_is_number(f), f"--continue-factor must be a number, got {f!r}")
        _check(f >= 1, f"--continue-factor {f:g} must be >= 1 (1: no continuation)")
        check_workers(self.workers)
        contact_option(self.contact)
        _check_run_fields(self.level, self.stiffness, self.max_steps)
        c = self.coarse_level
        _check(
            not isinstance(c, str) or c in ("auto", "none"),
            f"--coarse-level must be an integer, auto or none, got {c!r}",
        )
        check_coarse_level(self.grown_on, self.level)
        bad = [r for r in self.route_list if r not in ROUTES]
        _check(
            isinstance(self.routes, str) and not bad and "growth" in self.route_list,
            f"--routes {self.routes!r}: expected growth and any of {', '.join(ROUTES[1:])}, "
            "comma-separated (the other routes start from the growth states)",
        )

    @property
    def grown_on(self) -> int | None:
        """The level every point grows on before its refinement (None: on ``level`` itself)."""
        return resolved_coarse_level(self.coarse_level, self.level)

    @property
    def route_list(self) -> tuple[str, ...]:
        """The routes of ``routes``, in the order given."""
        return tuple(r.strip() for r in str(self.routes).split(",") if r.strip())

    @property
    def a_values(self) -> tuple[float, ...]:
        """The grid's scaled areas a."""
        return grid_values(self.a)

    @property
    def v_values(self) -> tuple[float, ...]:
        """The grid's scaled volumes v."""
        return grid_values(self.v)

    @property
    def contact_rule(self) -> bool | float | None:
        """``contact`` as ``contact_option`` reads it."""
        return contact_option(self.contact)


@dataclass(frozen=True)
class Fig3Options:
    """The paper's symmetry-broken states of Fig. 3, both branches (``studies.named_states``)."""

    level: int = 4  # final icosphere level (the growth stage runs on level - 1)
    workers: int = 1  # parallel worker processes
    max_steps: int | None = None  # step limit per stage (None: the protocol's)
    stiffness: float | None = None  # container penalty μ_c (None: the run default)
    #: grow the dimple and trough seeds on this coarser level, then refine to ``level`` (run
    #: --coarse-level), one stage per run instead of the growth on level - 1 and the flow
    coarse_level: int | None = None
    out: str = "results/fig3"  # output directory

    def __post_init__(self):
        """Raise InputError naming the first bad option."""
        _check(
            _is_int(self.level) and self.level >= 2,
            f"--level must be >= 2 (stage 1 runs on level - 1), got {self.level}",
        )
        check_workers(self.workers)
        _check_run_fields(self.level - 1, self.stiffness, self.max_steps)
        _check_run_fields(self.level)
        check_coarse_level(self.coarse_level, self.level)


@dataclass(frozen=True)
class StabilityOptions:
    """Kicks of a converged run's state, each relaxed (``studies.stability``)."""

    run_dir: str  # a converged run (summary.json, shape.vtu, checkpoint.npz)
    kicks: int = 4  # number of kicks, seeds 1..N
    amplitude: float = 0.005  # largest normal displacement of a kick
    energy_tol: float = 1e-3  # δ: a kick has come back within δ in e_total, same class
    workers: int = 1  # parallel worker processes
    max_steps: int | None = None  # step limit per kick (None: the run's)
    out: str | None = None  # output directory (None: RUN_DIR/stability)

    def __post_init__(self):
        """Raise InputError naming the first bad option."""
        _check(_is_int(self.kicks) and self.kicks >= 1, f"--kicks must be >= 1, got {self.kicks}")
        _check(_positive(self.amplitude), f"--amplitude must be > 0, got {self.amplitude}")
        _check(_positive(self.energy_tol), f"--energy-tol must be > 0, got {self.energy_tol}")
        check_workers(self.workers)
        _check_run_fields(max_steps=self.max_steps)


@dataclass(frozen=True)
class ProfileOptions:
    """The energy profile along the quadrupole order parameter Q (``studies.profile``).

    ``q`` holds the values Q* in the order walked, as numbers or as text ('start:stop:step' or
    'Q1,Q2,…').
    """

    run_dir: str  # a converged run (summary.json, shape.vtu, checkpoint.npz)
    q: Grid  # the held values Q*
    a: float | None = None  # target area (None: the run's)
    v: float | None = None  # target volume (None: the run's)
    max_steps: int | None = None  # step limit per point (None: the run's)
    out: str | None = None  # output directory (None: RUN_DIR/profile)

    def __post_init__(self):
        """Raise InputError naming the first bad option."""
        _check(
            all(math.isfinite(q) for q in self.q_values),
            f"--q {self.q!r}: the values must be finite numbers",
        )
        _check_run_fields(max_steps=self.max_steps)

    @property
    def q_values(self) -> tuple[float, ...]:
        """The held values Q*, in the order walked."""
        return grid_values(self.q)


@dataclass(frozen=True)
class StatusOptions:
    """Where runs on disk stand (``studies.status``)."""

    dirs: Sequence[str]  # run directories, or sweeps' (every run below each)
    as_json: bool = False  # one JSON list instead of one line per run

    def __post_init__(self):
        """Raise InputError naming the first bad option."""
        _check(
            not isinstance(self.dirs, str) and len(self.dirs) > 0,
            f"status needs a list of directories, got {self.dirs!r}",
        )


@dataclass(frozen=True)
class StudyResult:
    """What a study did: its rows, the files it wrote, and the message it ends with."""

    ok: bool  # every run valid (the command's exit status 0, else 1)
    message: str  # what the command prints at the end
    rows: list[dict] = field(default_factory=list)  # one record per run (the table's rows)
    files: tuple[str, ...] = ()  # the tables, reports and figures written
