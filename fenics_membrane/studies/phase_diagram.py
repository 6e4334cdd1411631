"""The morphological phase diagram (``fenics-membrane phase-diagram``, paper Fig. 2).

Every grid point (a, v) is one ``simulation.run`` through ``sweep.run_grid`` (own directory,
resumable, worker processes); the table ``phase_diagram.csv`` and the figure are written from
the run directories. Protocol and its measured reasons: ``PHASE_PROTOCOL`` below,
docs/reproduce/phase_diagram.md and docs/design/contact.md#a-barrier-not-on-by-default.

Here: the protocol, its passes and the driver. The rows, CSV and markdown are in
``phase_table``, the figure in ``phase_figure``; their public names are imported from here too.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass

from ..errors import InputError
from ..params import NO_FOLD_BARRIERS
from ..summary import Summary
from . import branches, parallel
from .options import CONTINUE_FACTOR, PhaseDiagramOptions, StudyResult, parse_range
from .phase_figure import phase_figure, slit_azimuth
from .phase_table import (
    PAPER_METASTABLE,
    PHASE_COLUMNS,
    phase_rows,
    two_sphere_nu,
    write_phase_csv,
    write_phase_md,
)
from .sweep import case_name, finite_number, protocol_params, run_grid, saved_params, write_csv

log = logging.getLogger(__name__)

__all__ = [
    "CONTINUE_FACTOR",
    "PAPER_METASTABLE",
    "PHASE_COLUMNS",
    "PHASE_PROTOCOL",
    "PhaseDiagramOptions",
    "parse_range",
    "phase_diagram",
    "phase_figure",
    "phase_params",
    "phase_rows",
    "slit_azimuth",
    "two_sphere_nu",
    "write_phase_csv",
    "write_phase_md",
]

# Phase-diagram protocol: the Table 1 growth protocol (seed 0.2, ramp 100) plus, for a ≥ 1.4
# only (``HIGH_GROWTH_FROM``), the self-contact barrier and remeshing below 12°: at a = 1.6 the
# ramp stalls on collapsing triangles without remeshing, while at a ≤ 1.2 remeshing keeps the
# relaxation from converging, and the barrier is only needed where the neck sheets would cross
# (docs/design/remeshing.md#remeshing-as-a-fallback).
# max_steps: the sweep's cap per point (1000: at a ≥ 1.4 points converge in 300–900 steps).
# finish: Newton–KKT from stationarity 1e-2 (the flow's fixed point, a quadratic tail and each
# state's stability: minimum or saddle; if Newton fails the flow goes on, docs/design/newton.md).
PHASE_PROTOCOL = {
    "initial": {"seed_depth": 0.2},
    "stepper": {"ramp_steps": 100, "max_steps": 1000, "finish": "newton"},
    "high_growth": {"contact": {"enabled": True}, "stepper": {"remesh_min_angle_deg": 12.0}},
}
HIGH_GROWTH_FROM = 1.4
# Retries, in order (stage directory, which points, what changes): a point below
# HIGH_GROWTH_FROM whose final state intersects itself (the neck sheets cross at small v) is run
# again from scratch with the barrier on, in OUT/contact_retry/; one whose barrier run then
# ends on a collapsing triangle (e.g. (1.3, 0.5)) once more with remeshing as well, in
# OUT/remesh_retry/. Remeshing is not the first resort: at a ≤ 1.2 it keeps the BGN phase from
# converging (docs/design/remeshing.md#remeshing-as-a-fallback). Every pass runs to the same
# tolerance (with the soft-minimum contact distance, barrier runs converge to 1e-6).
# A pass's test takes the point's current summary, the parameters of its first run and the
# stage its current run was made in (None: the first pass).
RETRY_DIR = "contact_retry"
RETRIES = [
    (
        RETRY_DIR,
        lambda s, p, stage: bool(s.contact.self_intersections) and not p.contact.enabled,
        {"contact": {"enabled": True}},
    ),
    (
        "remesh_retry",
        lambda s, p, stage: (
            str(s.convergence.status or "").startswith("diverged") and stage == RETRY_DIR
        ),
        PHASE_PROTOCOL["high_growth"],
    ),
]
# Last pass: a point that reached its step cap without converging, and that no rescue route
# could start (no valid neighbour), continues from its checkpoint, with the parameters it ran
# with, up to CONTINUE_FACTOR × the cap (the default of ``PhaseDiagramOptions.continue_factor``,
# with its evidence), in OUT/continued/. A point the rescue routes tried is not continued: on
# the level-3 grid the rescue left no point for it, and at level 4 continuing its level-3 state
# would cost about as much as the routes, before any level-4 solve (docs/reproduce/
# phase_diagram.md, the protocol).
CONTINUE_DIR = "continued"


@dataclass(frozen=True)
class PointRun:
    """A grid point's current run: its summary (None: none), its directory, the pass it is of.

    ``stage``: None for the first pass, else the directory name of a ``RETRIES`` pass or
    ``CONTINUE_DIR``.
    """

    summary: Summary | None
    run_dir: str
    stage: str | None = None


def needs_continue(s: Summary, p) -> bool:
    """A run (made with ``p``) that ended normally at its step cap without converging."""
    c = s.convergence
    return (
        c.status == "finished"
        and not c.converged
        and (finite_number(c.n_steps) or 0) >= p.stepper.max_steps
    )


def continued_params(p, factor: float = CONTINUE_FACTOR):
    """``p`` with the step cap raised ``factor`` times (for ``needs_continue`` runs)."""
    return p.replace("stepper", max_steps=int(round(factor * p.stepper.max_steps)))


def phase_params(
    level: int = 3,
    stiffness: float | None = None,
    max_steps: int | None = None,
    contact: bool | float | None = None,
    remesh_deg: float | None = None,
    protocol: dict | None = None,
    high_from: float = HIGH_GROWTH_FROM,
    fold_barriers: bool = True,
    coarse_level: int | None = None,
):
    """make_params for phase-diagram points: ``PHASE_PROTOCOL`` at icosphere ``level``.

    ``coarse_level``: every point grows on that level and is refined to ``level``
    (``run --coarse-level``).

    Points with a ≥ ``high_from`` get the protocol's 'high_growth' settings (contact barrier,
    remeshing).

    ``contact``: None (the protocol: a ≥ high_from), True (every point), False (never), or a
    number a₀ (points with a ≥ a₀). ``remesh_deg``: remeshing threshold angle for every point
    (0: off; None: the protocol, 12° for a ≥ high_from). ``fold_barriers``: False sets
    ``params.NO_FOLD_BARRIERS`` for every point (the barriers act only where contact is on).
    """
    proto = PHASE_PROTOCOL if protocol is None else protocol
    high = proto.get("high_growth", {})
    base = protocol_params({k: v for k, v in proto.items() if k != "high_growth"}, level, stiffness)

    def make(pt):
        p = base(pt)
        is_high = pt[0] >= high_from - 1e-9
        if is_high:
            for sec, ch in high.items():
                p = p.replace(sec, **ch)
        if contact is not None:
            on = contact if isinstance(contact, bool) else pt[0] >= float(contact) - 1e-9
            p = p.replace("contact", enabled=bool(on))
        if not fold_barriers:
            p = p.replace("contact", **NO_FOLD_BARRIERS)
        if remesh_deg is not None:
            p = p.replace("stepper", remesh_min_angle_deg=float(remesh_deg))
        if max_steps is not None:
            p = p.replace("stepper", max_steps=max_steps)
        if coarse_level is not None:
            p = p.replace("initial", coarse_level=coarse_level)
        return p

    return make


def largest_growth_first(points) -> list:
    """``points`` (a, v) in the order a worker pool should start them: a, then v, descending.

    The large invaginations cost the most (at level 4: 556–914 s at (1.6, 0.9) and a = 1.7,
    v ≥ 0.7, against 5–105 s elsewhere); started last, as the grid's own order does, they
    finish alone on one core. Measured times of the level-4 grid replayed on two workers:
    2138 s to the end of the first pass in grid order, 1836 s in this one (ideal: 1829 s).
    """
    return sorted(points, key=lambda pt: (-pt[0], -pt[1]))


def _grid_points(a_values, v_values) -> tuple[list, list[str]]:
    """The points (a, v) of the grid with v/a^(3/2) <= 1, and a note for each one left out."""
    points, notes = [], []
    for a in a_values:
        for v in v_values:
            if v / a**1.5 > 1:
                nu = v / a**1.5
                log.info("(a, v) = (%g, %g) skipped: reduced volume v/a^(3/2) = %.3f > 1", a, v, nu)
                notes.append(f"note: (a, v) = ({a:g}, {v:g}) skipped, v/a^(3/2) = {nu:.3f} > 1")
                continue
            points.append((a, v))
    return points, notes


def phase_diagram(opts: PhaseDiagramOptions) -> StudyResult:
    """Run the (a, v) grid and write ``OUT/phase_diagram.csv`` and ``OUT/phase_diagram.png``.

    The protocol is ``PHASE_PROTOCOL`` (seeded growth; self-contact barrier and remeshing at
    high growth), then the ``RETRIES`` passes, then the points still not valid from valid
    neighbours (``branches.rescue_runs``), then the points at the step cap that no rescue route
    tried continued (``needs_continue``) to ``opts.continue_factor`` × the cap. The first pass
    starts the points of largest growth first (``largest_growth_first``). With routes beyond growth
    (``opts.routes``) every run also estimates its error bar, the other routes run from the
    growth states (``branches.route_runs``) and each point shows its lowest stable state
    (``branches.rank_states``), with OUT/branches.csv. Resumable: points that finished
    (or diverged) with the same parameters are not run again. Under mpirun the points are dealt
    to MPI groups of ``opts.ranks_per_point`` ranks and world rank 0 writes the table and figure
    (the other ranks' result has no files and no message).

    Returns:
        The rows of ``phase_rows``; ``ok`` if every point is valid.
    """
    t0 = time.perf_counter()
    root = parallel.is_world_root()
    points, notes = _grid_points(opts.a_values, opts.v_values)
    make = _point_params(opts)
    grid: dict = {
        "workers": opts.workers,
        "accept_diverged": True,
        "ranks_per_point": opts.ranks_per_point,
    }
    grown = run_grid(largest_growth_first(points), make, opts.out, **grid)
    runs = {pt: PointRun(grown[pt], os.path.join(opts.out, case_name(pt))) for pt in points}
    _retry(points, make, opts, runs, grid)
    tried = _rescue(points, make, opts, runs, grid)
    _continue_capped(opts, runs, grid, skip=tried)
    ranked = None
    if opts.route_list != ("growth",):
        ranked = _rank_routes(opts, points, make, runs, grid)
    run_dirs = {pt: r.run_dir for pt, r in runs.items()}
    rows = phase_rows({pt: r.summary for pt, r in runs.items()}, run_dirs=run_dirs)
    n_bad = sum(not r["valid"] for r in rows)
    if not root:
        return StudyResult(ok=n_bad == 0, message="", rows=rows)
    files = _write_results(opts.out, rows, ranked, run_dirs)
    wall = time.perf_counter() - t0
    _append_wall(opts, len(rows), wall)
    csv_path, md, png = (os.path.join(opts.out, f"phase_diagram.{x}") for x in ("csv", "md", "png"))
    line = (
        f"phase-diagram: {len(rows) - n_bad}/{len(rows)} points valid, {wall:.0f} s; "
        f"{csv_path}, {md}, {png}"
    )
    return StudyResult(ok=n_bad == 0, rows=rows, files=files, message="\n".join(notes + [line]))


def _point_params(opts: PhaseDiagramOptions):
    """The make_params of ``opts``' points (``phase_params``; with its error bar when ranked)."""
    make = phase_params(
        opts.level,
        opts.stiffness,
        opts.max_steps,
        opts.contact_rule,
        opts.remesh,
        fold_barriers=opts.fold_barriers,
        coarse_level=opts.grown_on,
    )
    if opts.route_list != ("growth",):  # the ranking compares states within their error bars
        make = _with_error_bar(make)
    return make


def _write_results(out: str, rows: list[dict], ranked, run_dirs: dict) -> tuple[str, ...]:
    """Write OUT/phase_diagram.csv, .png (and branches.csv when ranked), .md; their paths.

    ``ranked``: what ``_rank_routes`` returns, or None (growth only). A figure that cannot be
    drawn is a warning, not an error.
    """
    csv_path = os.path.join(out, "phase_diagram.csv")
    png = os.path.join(out, "phase_diagram.png")
    files: tuple[str, ...] = (csv_path, png)
    overlays: list[dict] | None = None
    if ranked is None:
        write_phase_csv(rows, csv_path)
    else:
        overlays = _add_branch_columns(rows, *ranked)
        write_csv(rows, csv_path, PHASE_COLUMNS + branches.POINT_COLUMNS)
        files += (_write_branches(ranked[1], out),)
    md = os.path.join(out, "phase_diagram.md")
    write_phase_md(rows, md, None if ranked is None else ranked[1])
    files += (md,)
    for r in rows:
        r["run_dir"] = run_dirs[(r["a"], r["v"])]
    try:
        phase_figure(rows, png, overlays=overlays)
    except Exception as e:
        log.warning("phase diagram figure not drawn: %s", e)
    return files


def _append_wall(opts: PhaseDiagramOptions, n_points: int, wall: float) -> None:
    """Append the sweep's wall time (s) and its workers and ranks to OUT/sweep_wall.json."""
    with open(os.path.join(opts.out, "sweep_wall.json"), "a") as f:
        f.write(
            json.dumps(
                {
                    "points": n_points,
                    "wall_s": wall,
                    "workers": opts.workers,
                    "mpi_ranks": parallel.world_size(),
                    "ranks_per_point": opts.ranks_per_point,
                }
            )
            + "\n"
        )


def _with_error_bar(make):
    """``make`` with ``output.error_bar`` on (every state gets e_total_error; the state stays)."""
    return lambda pt: make(pt).replace("output", error_bar=True)


def _rank_routes(opts: PhaseDiagramOptions, points, make, runs: dict, grid: dict):
    """Run the routes of ``opts.routes`` beyond growth and rank every point's states.

    ``runs`` ({point: PointRun}) is updated in place to each point's winning state (its
    growth run if no state is a candidate, ``branches.rank_states``).

    Returns:
        ({point: the ranking's record}, [every state's branches.csv row]).
    """
    grown = {pt: (r.summary, r.run_dir) for pt, r in runs.items()}
    others = branches.route_runs(
        opts.route_list, points, make, grown, opts.out, grid, opts.a_values, opts.v_values
    )
    ranking, rows = {}, []
    for pt in points:
        a, v = pt
        states = [branches.branch_row(a, v, "growth", grown[pt][0], grown[pt][1])]
        states += [
            branches.branch_row(a, v, route, s, d)
            for (p2, route), (s, d) in others.items()
            if p2 == pt
        ]
        ranking[pt] = branches.rank_states(states)
        rows += states
        win = ranking[pt]["winner"]
        if win is not None and win["run_dir"] != runs[pt].run_dir:
            summary = grown[pt][0] if win["route"] == "growth" else others[(pt, win["route"])][0]
            runs[pt] = PointRun(summary, win["run_dir"], win["route"])
    return ranking, rows


def _add_branch_columns(rows: list[dict], ranking: dict, states: list[dict]) -> list[dict]:
    """Add ``branches.POINT_COLUMNS`` to the phase rows; the metastable states to draw dotted."""
    for r in rows:
        rk = ranking[(r["a"], r["v"])]
        r.update({c: rk[c] for c in branches.POINT_COLUMNS})
        if r["valid"]:
            r["linestyle"] = "-"
    return [
        {**s, "measured_class": s["shape_class"], "linestyle": ":"}
        for s in states
        if s["role"] == "metastable"
    ]


def _write_branches(states: list[dict], out: str) -> str:
    """OUT/branches.csv: every route's state of every point (``branches.BRANCH_COLUMNS``)."""
    path = os.path.join(out, "branches.csv")
    write_csv(states, path, branches.BRANCH_COLUMNS)
    return path


def _retry(points, make, opts: PhaseDiagramOptions, runs: dict, grid: dict) -> None:
    """Run the ``RETRIES`` passes, in order; ``runs`` ({point: PointRun}) is updated in place.

    Each point a pass takes runs again from scratch in OUT/<stage>/ (an explicit
    ``opts.remesh`` still rules).
    """
    for stage, needs_retry, changes in RETRIES:
        retry = [
            pt
            for pt in points
            if needs_retry(runs[pt].summary or Summary(), make(pt), runs[pt].stage)
        ]
        if not retry:
            continue

        def make_retry(pt, changes=changes):
            p = make(pt)
            for sec, ch in changes.items():
                p = p.replace(sec, **ch)
            if opts.remesh is not None:
                p = p.replace("stepper", remesh_min_angle_deg=float(opts.remesh))
            return p

        log.info(
            "%s: %d point(s) again from scratch: %s",
            stage,
            len(retry),
            ", ".join(case_name(pt) for pt in retry),
        )
        rdir = os.path.join(opts.out, stage)
        for pt, s in run_grid(retry, make_retry, rdir, **grid).items():
            runs[pt] = PointRun(s, os.path.join(rdir, case_name(pt)), stage)


def _rescue(points, make, opts: PhaseDiagramOptions, runs: dict, grid: dict) -> set:
    """Run the points still not valid from valid neighbours (``branches.rescue_runs``).

    ``runs`` ({point: PointRun}) is updated in place for every point a route made valid.
    Returns the points some route started from a neighbour (made valid or not).
    """
    current = {pt: (r.summary, r.run_dir) for pt, r in runs.items()}
    rescued, tried = branches.rescue_runs(
        points, make, current, opts.out, grid, opts.a_values, opts.v_values
    )
    for pt, (s, run_dir, route) in rescued.items():
        runs[pt] = PointRun(s, run_dir, f"rescue/{route}")
    return tried


def _continue_capped(opts: PhaseDiagramOptions, runs: dict, grid: dict, skip=()) -> None:
    """Continue the points not in ``skip`` whose run ended at its step cap (``needs_continue``).

    Each goes on from its checkpoint, with the parameters it ran with, to
    ``opts.continue_factor`` × the cap, in OUT/continued/; ``runs`` ({point: PointRun}) is
    updated in place.
    """
    factor = opts.continue_factor
    ran_with = {}  # the parameters each point's current run was made with (retries changed some)
    for pt, r in runs.items():
        if pt in skip:
            continue
        try:
            ran_with[pt] = saved_params(r.run_dir)
        except InputError:  # no run there (a worker that died) or an unreadable record
            continue
    capped = (
        [pt for pt in ran_with if needs_continue(runs[pt].summary or Summary(), ran_with[pt])]
        if factor > 1
        else []
    )
    if not capped:
        return
    log.info(
        "%s: %d point(s) at the step cap continue to %g× the cap: %s",
        CONTINUE_DIR,
        len(capped),
        factor,
        ", ".join(case_name(pt) for pt in capped),
    )
    cdir = os.path.join(opts.out, CONTINUE_DIR)
    for pt, s in run_grid(
        capped,
        lambda pt: continued_params(ran_with[pt], factor),
        cdir,
        restarts={pt: runs[pt].run_dir for pt in capped},
        **grid,
    ).items():
        runs[pt] = PointRun(s, os.path.join(cdir, case_name(pt)), CONTINUE_DIR)
