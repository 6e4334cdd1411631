"""The morphological phase diagram (``fenics-membrane phase-diagram``, paper Fig. 2).

Every grid point (a, v) is one ``simulation.run`` through ``sweep.run_grid`` (own directory,
resumable, worker processes); the table ``phase_diagram.csv`` and the figure are written from
the run directories. Protocol and its measured reasons: ``PHASE_PROTOCOL`` below,
docs/reproduce/phase_diagram.md and docs/design/contact.md#a-barrier-not-on-by-default.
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
from .error_bar import energy_text
from .options import CONTINUE_FACTOR, PhaseDiagramOptions, StudyResult, parse_range
from .sweep import (
    case_name,
    finite_number,
    invalid_reason,
    protocol_params,
    run_grid,
    saved_params,
    write_csv,
)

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
    "two_sphere_nu",
    "write_phase_csv",
    "write_phase_md",
]

# the first seven columns are the table's original ones, in this order; new ones go at the end
PHASE_COLUMNS = [
    "a",
    "v",
    "shape_class",
    "e_b",
    "converged",
    "self_intersections",
    "wall_s",
    "valid",
    "measured_class",
    "nu_two_sphere",
    "reduced_volume",
    "n_steps",
    "n_vertices",
    "stationarity",
    "sheets",
    "axisymmetry_deviation",
    "neck_aspect",
    "contact_area",
    "min_gap",
    "remeshes",
    "metastable_paper",
    "status",
    "reason",
    "classify_note",
    "contact_enabled",
    "tol",
    "run_dir",
    "slice_spread",
    "e_total",
    "fold_barrier_evaluations",
    "e_b_error",
    "e_total_error",
    "stability",
    "lowest_eigenvalue",
    "lowest_mode",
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
# Last pass: a point that reached its step cap without converging continues from its
# checkpoint, with the parameters it ran with, up to CONTINUE_FACTOR × the cap (the default of
# ``PhaseDiagramOptions.continue_factor``, with its evidence), in OUT/continued/.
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


# points where the paper observed a metastable symmetry-broken (ellipsoid-like) state above an
# axisymmetric global minimum (paper.tex, "High surface growth and symmetry breaking")
PAPER_METASTABLE = {(1.5, 0.7), (1.6, 0.6)}


# ---------------------------------------------------------------- phase diagram


def two_sphere_nu(a: float, v: float) -> float | None:
    """ν of the two-sphere estimate v = 1 − ν(a − 1)^{3/2} (the paper's theoretical estimate).

    The reduced volume the invagination would need; None at a ≤ 1.
    """
    return (1 - v) / (a - 1) ** 1.5 if a > 1 else None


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


def write_phase_csv(rows: list[dict], path: str) -> None:
    """``phase_diagram.csv``: the rows of ``phase_rows``, the columns ``PHASE_COLUMNS``."""
    write_csv(rows, path, PHASE_COLUMNS)


def write_phase_md(rows: list[dict], path: str, states: list[dict] | None = None) -> None:
    """``phase_diagram.md``: each point's class and e_b ± e_b_error; the routes' states ranked.

    ``rows``: those of ``phase_rows`` (with ``branches.POINT_COLUMNS`` when ranked);
    ``states``: every route's state, ranked (``branches.rank_states``), or None (growth only).
    """
    L = [
        "# Morphological phase diagram",
        "",
        "Class and e_b of each point's state, ± its estimated discretisation error (e_b_error) "
        "where the run estimated one; — a state that is not a result, and why; ? a point "
        "undecided between its two lowest branches.",
        "",
        *phase_table_lines(rows),
    ]
    if states is not None:
        L += [
            "",
            "## Branches",
            "",
            "e_total ± e_total_error of every route's state; **bold** the point's state (the "
            "lowest branch), the others metastable.",
            "",
            *branches.branch_table_lines(states),
        ]
    with open(path, "w") as f:
        f.write("\n".join(L) + "\n")


def phase_table_lines(rows: list[dict]) -> list[str]:
    """The markdown grid of ``phase_rows``: a line per v (highest first), a column per a."""
    a_values = sorted({r["a"] for r in rows})
    by = {(r["a"], r["v"]): r for r in rows}
    L = ["| v \\ a | " + " | ".join(f"{a:g}" for a in a_values) + " |"]
    L.append("|---" * (len(a_values) + 1) + "|")
    for v in sorted({r["v"] for r in rows}, reverse=True):
        cells = [_phase_cell(by.get((a, v))) for a in a_values]
        L.append(f"| {v:g} | " + " | ".join(cells) + " |")
    return L


def _phase_cell(r: dict | None) -> str:
    """One point's cell of ``phase_table_lines`` ('' for a point not on the grid)."""
    if r is None:
        return ""
    if not r["valid"]:
        return f"— ({r['measured_class']}: {r['reason']})".replace("|", "\\|")
    cls = {"axisymmetric": "axisym."}.get(r["shape_class"], r["shape_class"])
    text = f"{cls} {energy_text(r['e_b'], r.get('e_b_error'))}"
    return text + " ?" if r.get("undecided") else text


def phase_rows(
    summaries: dict, metastable=PAPER_METASTABLE, run_dirs: dict | None = None
) -> list[dict]:
    """One dict per point of ``summaries`` ({(a, v): Summary or None}) with PHASE_COLUMNS.

    ``shape_class`` is the classifier's class of a valid state (converged, no
    self-intersections), 'invalid' otherwise (a self-intersecting or unconverged final state is
    not a result); ``measured_class`` is the classifier's verdict on whatever state the run
    ended in; ``classify_note`` is the classifier's reason (its six-sheet test already needs a
    band of lines 0.1 R wide, ``classify.count_sheets``).
    """
    return [
        _phase_row(a, v, s, metastable, (run_dirs or {}).get((a, v)))
        for (a, v), s in summaries.items()
    ]


def _phase_row(a: float, v: float, s: Summary | None, metastable, run_dir: str | None) -> dict:
    """The row of ``phase_rows`` of the point (a, v) with summary ``s`` (None: not run)."""
    reason = invalid_reason(s)
    s = s or Summary()
    e, c, k, cl = s.energies, s.convergence, s.contact, s.shape.classification
    measured = s.shape.shape_class or "unknown"
    num = {
        "e_b": e.e_b,
        "e_total": e.e_total,
        "wall_s": c.wall_s,
        "reduced_volume": s.constraints.reduced_volume,
        "stationarity": c.stationarity,
        "contact_area": k.contact_area,
        "min_gap": k.min_gap,
        "tol": c.tol,
        "axisymmetry_deviation": cl.axisymmetry_deviation,
        "neck_aspect": cl.neck_aspect,
        "slice_spread": cl.slice_spread,
    }
    return {
        "a": a,
        "v": v,
        "shape_class": measured if reason is None else "invalid",
        "measured_class": measured,
        **{n: finite_number(x) for n, x in num.items()},
        "converged": bool(c.converged),
        "self_intersections": k.self_intersections,
        "valid": reason is None,
        "reason": reason,
        "status": c.status,
        "nu_two_sphere": two_sphere_nu(a, v),
        "n_steps": c.n_steps,
        "n_vertices": s.mesh.n_vertices,
        "sheets": cl.sheets,
        "remeshes": s.mesh.remeshes,
        "classify_note": cl.reason,
        "contact_enabled": k.contact_enabled,
        "run_dir": run_dir,
        # evaluations where a fold barrier acted (0: the run is the one without them)
        "fold_barrier_evaluations": _fold_barrier_evaluations(s),
        "metastable_paper": any(abs(a - ma) < 1e-9 and abs(v - mv) < 1e-9 for ma, mv in metastable),
        "e_b_error": finite_number(e.e_b_error),
        "e_total_error": finite_number(e.e_total_error),
        **_stability_columns(c.stability),
    }


def _stability_columns(stability: dict | None) -> dict:
    """{stability: 'minimum' | 'saddle' | None, lowest_eigenvalue, lowest_mode (its m)}.

    From the Newton finish's ``stability`` record (None when Newton did not converge).
    """
    if not stability:
        return {"stability": None, "lowest_eigenvalue": None, "lowest_mode": None}
    eigenvalues, modes = stability.get("eigenvalues") or [], stability.get("azimuthal_modes") or []
    return {
        "stability": stability.get("kind"),
        "lowest_eigenvalue": finite_number(eigenvalues[0]) if eigenvalues else None,
        "lowest_mode": modes[0].get("m") if modes else None,
    }


def _fold_barrier_evaluations(s: Summary) -> int | None:
    """fold_pair_evaluations + hinge_active_evaluations + hinge_refused_steps of a summary.

    None for summaries written before the counts existed.
    """
    k = s.contact
    fold, active, refused = (
        k.fold_pair_evaluations,
        k.hinge_active_evaluations,
        k.hinge_refused_steps,
    )
    if fold is None or active is None or refused is None:
        return None
    return fold + active + refused


def slit_azimuth(run: dict) -> float:
    """Azimuth of the vertical plane perpendicular to the slit (``analysis.slice_frame``).

    The plane through the axis and the *short* principal direction of the horizontal section at
    the neck (0 for a round neck or when there is no neck).
    """
    import numpy as np

    from ..analysis.measures import slice_frame as _frame
    from ..geometry.slice import slice_plane

    shape = Summary.from_json(run["summary"]).shape
    axis, z = shape.axis, shape.z_neck
    if axis is None or z is None:
        return 0.0
    e, u0, w0 = _frame(axis, 0.0)
    loops = slice_plane(run["x"], run["cells"], z * e, e)
    if not loops:
        return 0.0
    loop = min(loops, key=lambda lp: np.linalg.norm(lp.mean(0) - (lp.mean(0) @ e) * e))
    c = loop - loop.mean(0)
    c2 = np.column_stack([c @ u0, c @ w0])
    val, vec = np.linalg.eigh(c2.T @ c2 / len(c2))
    if val[1] < 1.3**2 * max(val[0], 1e-300):
        return 0.0
    d = vec[:, 0]  # short axis of the neck section
    return float(np.arctan2(d[1], d[0]))


PHASE_STYLE = {
    "axisymmetric": "black",
    "ellipsoid-like": "0.4",
    "stomatocyte-like": "0.7",
    "no-invagination": "tab:blue",
    "unknown": "tab:blue",
    "invalid": "red",
}


def phase_figure(
    rows: list[dict],
    png: str,
    scale: float = 0.042,
    nus=(1.0, 0.65, 0.59),
    overlays: list[dict] | None = None,
) -> str:
    """Fig. 2: each state's vertical slice (every loop) at its (a, v), drawn into ``png``.

    ``scale`` per unit length, coloured by its class (black axisymmetric, dark grey
    ellipsoid-like, light grey stomatocyte-like); the slice of a non-axisymmetric state lies in
    the plane through the axis perpendicular to the slit-like neck. Dotted: a point where the
    paper saw a metastable ellipsoid-like state; red dashed with a cross: invalid state (not
    converged or self-intersecting; its measured class in the label). Grey lines:
    v = 1 − ν(a − 1)^{3/2} for ``nus``. ``overlays``: more states drawn over the rows' (each
    with its ``linestyle``: the metastable states of a ranked diagram, dotted); a row whose
    ``undecided`` is true is marked with a '?'.
    """
    import numpy as np

    from ..plotting.figures import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9.6, 6.2))
    a_all = [r["a"] for r in rows] or [1.0, 1.7]
    v_all = [r["v"] for r in rows] or [0.5, 0.9]
    aa = np.linspace(1.0, max(a_all) + 0.1, 300)
    for nu, ls in zip(nus, (":", "--", "-."), strict=False):
        ax.plot(
            aa,
            1 - nu * (aa - 1) ** 1.5,
            color="tab:orange",
            lw=0.8,
            ls=ls,
            label=f"v = 1 − {nu:g}(a−1)^{{3/2}}",
        )
    seen: set = set()
    for r in rows:
        _draw_state(ax, r, _state_loops(r), scale, seen)
        if r.get("undecided"):
            ax.text(r["a"] + scale, r["v"] + scale, "?", color="tab:orange", fontsize=9)
    for r in overlays or []:
        _draw_state(ax, r, _state_loops(r), scale, seen)
    ax.set_xlim(min(a_all) - 0.08, max(a_all) + 0.08)
    ax.set_ylim(min(v_all) - 0.08, max(v_all) + 0.08)
    ax.set_aspect("equal")
    ax.set_xlabel("scaled area a")
    ax.set_ylabel("scaled volume v")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    ax.set_title(
        "morphological phase diagram (dotted slice: paper's metastable point)"
        if overlays is None
        else "phase diagram, lowest state per point (dotted: metastable; ?: undecided)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(png, dpi=150)
    plt.close(fig)
    return png


def _state_loops(r: dict) -> list:
    """The loops (each (M, 2)) of the vertical slice of the state of row ``r``.

    None for a failed run (no shape.vtu) or an unreadable shape (then with a warning).
    """
    from ..analysis.measures import vertical_profile
    from ..plotting.figures import load_run

    if not (r.get("run_dir") and os.path.exists(os.path.join(r["run_dir"], "shape.vtu"))):
        return []
    try:
        run = load_run(r["run_dir"])
    except InputError as e:  # an unreadable shape: say so, and draw the cross
        log.warning("%s: slice not drawn: %s", r["run_dir"], e)
        return []
    axis = Summary.from_json(run["summary"]).shape.axis or [0.0, 0.0, 1.0]
    broken = r.get("measured_class") in ("ellipsoid-like", "stomatocyte-like")
    return vertical_profile(run["x"], run["cells"], axis, slit_azimuth(run) if broken else 0.0)


def _draw_state(ax, r: dict, loops: list, scale: float, seen: set) -> None:
    """Draw the slice ``loops`` of row ``r`` at its (a, v), a red cross if there are none.

    ``seen``: the legend labels drawn so far (updated).
    """
    import numpy as np

    if not loops:  # nothing to draw: a failed run, or a slice that misses the surface
        ax.plot(r["a"], r["v"], "x", color="red", ms=6)
        return
    cls = r.get("shape_class") or "unknown"
    lab = cls if cls != "invalid" else "invalid (not a result)"
    ls = "--" if cls == "invalid" else (":" if r.get("metastable_paper") else "-")
    if r.get("linestyle"):  # a ranked diagram's states: its winners solid, metastable dotted
        ls = r["linestyle"]
        lab = f"{cls} (metastable)" if ls == ":" else lab
    for k, rz in enumerate(loops):  # every loop: a fold's sheets off the plane's neck are apart
        P = np.vstack([rz, rz[:1]])
        ax.plot(
            r["a"] + scale * P[:, 0],
            r["v"] + scale * P[:, 1],
            color=PHASE_STYLE.get(cls, "tab:blue"),
            lw=1.0 if cls != "invalid" else 0.6,
            ls=ls,
            label=None if (lab in seen or k) else lab,
        )
    seen.add(lab)
    if cls == "invalid":
        ax.plot(r["a"], r["v"], "x", color="red", ms=4)
        ax.text(
            r["a"],
            r["v"] - 1.25 * scale,
            (r.get("measured_class") or "?")[:5],
            fontsize=5,
            color="red",
            ha="center",
            va="top",
        )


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
    neighbours (``branches.rescue_runs``), then the points at the step cap continued
    (``needs_continue``) to ``opts.continue_factor`` × the cap. With routes beyond growth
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
    make = phase_params(
        opts.level,
        opts.stiffness,
        opts.max_steps,
        opts.contact_rule,
        opts.remesh,
        fold_barriers=opts.fold_barriers,
        coarse_level=opts.coarse_level,
    )
    if opts.route_list != ("growth",):  # the ranking compares states within their error bars
        make = _with_error_bar(make)
    grid: dict = {
        "workers": opts.workers,
        "accept_diverged": True,
        "ranks_per_point": opts.ranks_per_point,
    }
    runs = {
        pt: PointRun(s, os.path.join(opts.out, case_name(pt)))
        for pt, s in run_grid(points, make, opts.out, **grid).items()
    }
    _retry(points, make, opts, runs, grid)
    _rescue(points, make, opts, runs, grid)
    _continue_capped(opts, runs, grid)
    ranked = None
    if opts.route_list != ("growth",):
        ranked = _rank_routes(opts, points, make, runs, grid)
    run_dirs = {pt: r.run_dir for pt, r in runs.items()}
    rows = phase_rows({pt: r.summary for pt, r in runs.items()}, run_dirs=run_dirs)
    n_bad = sum(not r["valid"] for r in rows)
    if not root:
        return StudyResult(ok=n_bad == 0, message="", rows=rows)
    csv_path = os.path.join(opts.out, "phase_diagram.csv")
    png = os.path.join(opts.out, "phase_diagram.png")
    files: tuple[str, ...] = (csv_path, png)
    overlays: list[dict] | None = None
    if ranked is None:
        write_phase_csv(rows, csv_path)
    else:
        overlays = _add_branch_columns(rows, *ranked)
        write_csv(rows, csv_path, PHASE_COLUMNS + branches.POINT_COLUMNS)
        files += (_write_branches(ranked[1], opts.out),)
    md = os.path.join(opts.out, "phase_diagram.md")
    write_phase_md(rows, md, None if ranked is None else ranked[1])
    files += (md,)
    for r in rows:
        r["run_dir"] = run_dirs[(r["a"], r["v"])]
    try:
        phase_figure(rows, png, overlays=overlays)
    except Exception as e:
        log.warning("phase diagram figure not drawn: %s", e)
    wall = time.perf_counter() - t0
    with open(os.path.join(opts.out, "sweep_wall.json"), "a") as f:
        f.write(
            json.dumps(
                {
                    "points": len(rows),
                    "wall_s": wall,
                    "workers": opts.workers,
                    "mpi_ranks": parallel.world_size(),
                    "ranks_per_point": opts.ranks_per_point,
                }
            )
            + "\n"
        )
    line = (
        f"phase-diagram: {len(rows) - n_bad}/{len(rows)} points valid, {wall:.0f} s; "
        f"{csv_path}, {md}, {png}"
    )
    return StudyResult(ok=n_bad == 0, rows=rows, files=files, message="\n".join(notes + [line]))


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


def _rescue(points, make, opts: PhaseDiagramOptions, runs: dict, grid: dict) -> None:
    """Run the points still not valid from valid neighbours (``branches.rescue_runs``).

    ``runs`` ({point: PointRun}) is updated in place for every point a route made valid.
    """
    current = {pt: (r.summary, r.run_dir) for pt, r in runs.items()}
    rescued = branches.rescue_runs(
        points, make, current, opts.out, grid, opts.a_values, opts.v_values
    )
    for pt, (s, run_dir, route) in rescued.items():
        runs[pt] = PointRun(s, run_dir, f"rescue/{route}")


def _continue_capped(opts: PhaseDiagramOptions, runs: dict, grid: dict) -> None:
    """Continue the points whose current run ended at its step cap (``needs_continue``).

    Each goes on from its checkpoint, with the parameters it ran with, to
    ``opts.continue_factor`` × the cap, in OUT/continued/; ``runs`` ({point: PointRun}) is
    updated in place.
    """
    factor = opts.continue_factor
    ran_with = {}  # the parameters each point's current run was made with (retries changed some)
    for pt, r in runs.items():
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
