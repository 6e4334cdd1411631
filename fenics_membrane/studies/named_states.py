"""The paper's symmetry-broken states (its Fig. 3) and both branches at its metastable points.

``fenics-membrane fig3 --out DIR [--level 4] [--coarse-level K] [--workers N] [--stiffness μ_c]``.

Every named (a, v) is grown from two seeds (``SEEDS``): the round dimple of the growth protocol
(the axisymmetric branch) and a trough elongated along x (``initial.seed_aspect`` 3: the seed of
the symmetry-broken branch). Two stages per run (``stage_params``):

1. growth on icosphere level L − 1: the phase-diagram protocol at high growth (seed depth 0.2,
   ramp 100 steps, self-contact barrier, remeshing below 12°), in DIR/<seed>_L<L-1>/a…_v…;
2. its final shape subdivided once (``simulation.refined_start``: 4× the triangles, the vertex
   count of level L; curved edge midpoints, flat ones where two sheets are within the barrier
   range) and relaxed with the same barrier and remeshing, the targets ramped back over
   ``REFINED_RAMP_STEPS`` steps (the curved midpoints move A and V), in DIR/<seed>_L<L>/a…_v… .
   Stage 2 runs only from a stage-1 shape free of self-intersections; its result counts only if
   it is valid (converged, 0 intersections).

   With ``--coarse-level K`` the two stages are one run instead: the stage-1 protocol with
   ``initial.level`` L and ``initial.coarse_level`` K (``run --coarse-level``: growth on level K,
   refined 1-to-4 and relaxed by Newton–KKT at each level up to L, grown again one level finer
   where a level does not relax; docs/design/multilevel.md), in DIR/<seed>_L<L>/a…_v…; no
   DIR/<seed>_L<L-1>.
3. two more starts test whether a slit-like neck is a local minimum: the final level-L dimple
   shape with its neck squeezed by a mode-2 deformation (``slit_start``), 'slit' (section
   aspect ≈ 2) and 'slit_closed' (the neck's middle pressed to ≈ 0.2 d̂, inside the barrier),
   relaxed the same way, in DIR/slit_L<L>/a…_v… and DIR/slit_closed_L<L>/a…_v… (the start
   ``start.vtu``; ``start_c<K>.vtu`` when the dimple grew on level K, so that the sweep's
   parameter check reruns a slit whose dimple was made the other way).

Writes DIR/named_states.csv (``NAMED_COLUMNS``, one row per (a, v, seed) at level L),
DIR/named_states.md (the table, the two branches' energies per point, the pictures; e_b and
e_total ± their two-level errors: the level-L runs have ``output.error_bar`` on, as Table 1's;
a coarse-level run keeps the bar of its last refinement) and per run
``shape.png`` (3D) and ``cuts.png``: the vertical cuts across the slit-like neck (the plane
through the axis and the neck section's short axis, ``phase_figure.slit_azimuth``) and along
it — the paper's Fig. 3 (c)/(d) views.
"""

from __future__ import annotations

import logging
import os
import time

import numpy as np

from ..analysis.measures import MEASURES
from ..errors import InputError
from ..summary import Summary
from . import parallel
from .error_bar import energy_text
from .options import Fig3Options, StudyResult
from .phase_diagram import phase_params, slit_azimuth
from .sweep import case_name, finite_number, invalid_reason, is_finished, run_grid, write_csv

log = logging.getLogger(__name__)

__all__ = [
    "BRANCHES",
    "NAMED_COLUMNS",
    "NAMED_STATES",
    "SEEDS",
    "Fig3Options",
    "cuts_figure",
    "fig3",
    "named_rows",
    "slit_start",
    "stage_params",
]

# (a, v) → what the paper reports there (paper.tex, "High surface growth and symmetry breaking",
# Fig. 3)
NAMED_STATES = {
    (1.6, 0.7): "ellipsoid-like invagination with a slit neck (Fig. 3a)",
    (1.6, 0.9): "stomatocyte-like second invagination (Fig. 3b-d)",
    (1.5, 0.7): "metastable ellipsoid-like; axisymmetric global minimum",
    (1.6, 0.6): "metastable ellipsoid-like; axisymmetric global minimum",
}
SEEDS = {"dimple": 1.0, "trough": 3.0}  # seed name → initial.seed_aspect
SLIT_SQUEEZE = 0.35  # ε of the neck squeeze of the 'slit' start
# squeezed starts → (ε, radial window): 'slit' (neck section aspect ≈ 2; the outer sheet at the
# neck's height is squeezed too) and 'slit_closed': only the neck tube (window 0.12 R), its
# middle pressed shut to within the barrier range (the paper's slit whose middle touches: "two
# holes")
SLIT_STARTS = {"slit": (SLIT_SQUEEZE, None), "slit_closed": (0.9, 0.12)}
BRANCHES = tuple(SEEDS) + tuple(SLIT_STARTS)
STAGE_MAX_STEPS = 1500
GROWTH_RAMP_STEPS = 100  # stage 1 ramp (the phase-diagram protocol's)
# stage 2 ramp: the curved midpoints of the subdivision move A and V by O(h²); restored in one
# step, the jump raised the energy by 7 whatever τ (level-4 (1.7, 0.9): the run stopped at step 1)
REFINED_RAMP_STEPS = 10
NAMED_COLUMNS = (
    [
        "a",
        "v",
        "seed",
        "shape_class",
        "e_b",
        "converged",
        "self_intersections",
        "valid",
        "paper_state",
        "n_vertices",
        "n_steps",
        "stationarity",
        "sheets",
        "axisymmetry_deviation",
        "neck_aspect",
        "contact_area",
        "min_gap",
        "remeshes",
    ]
    + list(MEASURES)
    + ["wall_s", "stage1_wall_s", "reason", "run_dir", "e_total"]
)
SLIT_START_FILE = "start.vtu"  # a slit run's start, in its run directory (``slit_start_file``)


def stage_dir(out: str, seed: str, level: int) -> str:
    """The directory of a seed's runs at a level: OUT/<seed>_L<level>."""
    return os.path.join(out, f"{seed}_L{level}")


def slit_start_file(coarse_level: int | None = None) -> str:
    """The file name of a slit run's start: ``start.vtu``, or ``start_c<K>.vtu`` (coarse K)."""
    return SLIT_START_FILE if coarse_level is None else f"start_c{coarse_level}.vtu"


def stage_params(
    seed: str,
    level: int,
    out: str,
    max_steps: int | None = None,
    stiffness: float | None = None,
    coarse_level: int | None = None,
):
    """(make_stage1, make_stage2): make_params for run_grid (see the module docstring).

    For the slit starts only stage 2 (from DIR/slit_L<L>/a…_v…/``slit_start_file``, written by
    ``slit_start``; make_stage1 is None). ``stiffness``: the container's μ_c in both stages
    (None: the default 10³). ``coarse_level`` K: the seeds' single run grows on level K and is
    refined to ``level`` (make_stage1 is None, make_stage2 that run).
    """
    steps = max_steps or STAGE_MAX_STEPS

    def protocol(at: int, coarse: int | None = None):  # the phase-diagram's high growth
        return phase_params(
            at, stiffness, steps, contact=True, remesh_deg=12.0, coarse_level=coarse
        )

    grow = protocol(level - 1)

    def seeded(make):
        return lambda pt: (
            make(pt)
            .replace("initial", seed_aspect=SEEDS[seed])
            .replace("stepper", ramp_steps=GROWTH_RAMP_STEPS)
        )

    stage1 = seeded(grow)
    # on level K refined to L; the error bar is its last refinement's (``with_error_bar``)
    on_coarse = seeded(protocol(level, coarse_level))

    def relax(pt, start, refine):  # the final level: e_b ± its two-level error, as table1's
        return (
            grow(pt)
            .replace("initial", mesh=start, refine=refine, seed_depth=0.0, level=level)
            .replace("stepper", ramp_steps=REFINED_RAMP_STEPS if refine else 0)
            .replace("output", error_bar=True)
        )

    if seed in SLIT_STARTS:
        start = slit_start_file(coarse_level)
        return None, lambda pt: relax(
            pt, os.path.join(stage_dir(out, seed, level), case_name(pt), start), 0
        )
    if coarse_level is not None:
        return None, lambda pt: on_coarse(pt).replace("output", error_bar=True)
    return stage1, lambda pt: relax(
        pt, os.path.join(stage_dir(out, seed, level - 1), case_name(pt), "shape.vtu"), 1
    )


def slit_start(
    run_dir: str, vtu: str, eps: float = SLIT_SQUEEZE, radius: float | None = None
) -> bool:
    """Write the final shape of ``run_dir`` with its neck squeezed towards a slit into ``vtu``.

    In the frame (ê, u, w) of its symmetry axis, x += ε g ((x·u) u − (x·w) w) with
    g = exp(−((x·ê − z_neck)/0.2)²) (a cos 2φ deformation centred on the neck), times
    exp(−(ρ/radius)²) (ρ the distance from the axis) when ``radius`` is given: then only the neck
    tube is squeezed, not the outer sheet at the neck's height. False if the run has no
    measured neck.
    """
    from ..analysis.measures import slice_frame
    from ..io import write_vtu
    from ..plotting.figures import load_run

    run = load_run(run_dir)
    shape = Summary.from_json(run["summary"]).shape
    axis, z = shape.axis, shape.z_neck
    if axis is None or z is None:
        return False
    e, u, w = slice_frame(axis)
    x = run["x"]
    g = np.exp(-(((x @ e - z) / 0.2) ** 2))
    if radius is not None:
        g = g * np.exp(-((np.linalg.norm(x - np.outer(x @ e, e), axis=1) / radius) ** 2))
    write_vtu(vtu, x + eps * g[:, None] * (np.outer(x @ u, u) - np.outer(x @ w, w)), run["cells"])
    return True


def named_rows(summaries: dict, run_dirs: dict, stage1: dict) -> list[dict]:
    """One dict per (a, v, seed) with NAMED_COLUMNS.

    ``summaries`` and ``stage1``: {(a, v, seed): Summary or None}, the final and the stage-1
    runs. 'shape_class' is 'invalid' unless the state is valid (converged, no
    self-intersections). 'wall_s' is the sum of the stages' wall_s, 'stage1_wall_s' the first's;
    for a coarse-level run (no stage 1, its summary has ``refine_s``): its wall_s + refine_s
    and its wall_s, the growth on its grown_level (a run grown again counts that growth in
    both: it is part of ``refine_s``).
    """
    return [_named_row(key, s, stage1.get(key), run_dirs.get(key)) for key, s in summaries.items()]


def _named_row(key: tuple, s: Summary | None, s1: Summary | None, run_dir: str | None) -> dict:
    """The row of ``named_rows`` of ``key`` = (a, v, seed): final summary ``s``, stage 1 ``s1``."""
    (a, v, seed), reason = key, invalid_reason(s)
    s = s or Summary()
    c, k, cl = s.convergence, s.contact, s.shape.classification
    meas = s.shape.measurements or {}
    w1, w2 = _stage_walls(s, s1)
    row = {
        "a": a,
        "v": v,
        "seed": seed,
        "paper_state": NAMED_STATES.get((a, v), ""),
        "shape_class": (s.shape.shape_class or "unknown") if reason is None else "invalid",
        "e_b": finite_number(s.energies.e_b),
        "e_total": finite_number(s.energies.e_total),
        "e_b_error": finite_number(s.energies.e_b_error),
        "e_total_error": finite_number(s.energies.e_total_error),
        "converged": bool(c.converged),
        "self_intersections": k.self_intersections,
        "valid": reason is None,
        "reason": reason,
        "n_vertices": s.mesh.n_vertices,
        "n_steps": c.n_steps,
        "stationarity": finite_number(c.stationarity),
        "sheets": cl.sheets,
        "axisymmetry_deviation": finite_number(cl.axisymmetry_deviation),
        "neck_aspect": finite_number(cl.neck_aspect),
        "contact_area": finite_number(k.contact_area),
        "min_gap": finite_number(k.min_gap),
        "remeshes": s.mesh.remeshes,
        "wall_s": (w1 or 0.0) + (w2 or 0.0) if (w1 or w2) else None,
        "stage1_wall_s": w1,
        "run_dir": run_dir,
    }
    row.update({m: finite_number(meas.get(m)) for m in MEASURES})
    return row


def _stage_walls(s: Summary, s1: Summary | None) -> tuple[float | None, float | None]:
    """(first part, second part) of a row's wall time (``named_rows``)."""
    c = s.convergence
    if s1 is not None:
        return finite_number(s1.convergence.wall_s), finite_number(c.wall_s)
    refine = finite_number(c.refine_s)
    if refine is not None:  # a coarse-level run: its growth, then its refinements
        return finite_number(c.wall_s), refine
    return None, finite_number(c.wall_s)


def cuts_figure(run_dir: str, png: str, container_radius: float = 1.0) -> str:
    """Draw the vertical cuts across the slit and along it into ``png``: Fig. 3 (c), (d).

    Across: the azimuth ``slit_azimuth``; along: +90°. Every loop of each cut is drawn (the
    sheets of a nested invagination are separate loops).
    """
    from ..analysis.measures import slice_frame, vertical_profile
    from ..plotting.figures import load_run, pyplot, run_title

    plt = pyplot()
    run = load_run(run_dir)
    s = Summary.from_json(run["summary"])
    axis = s.shape.axis or [0.0, 0.0, 1.0]
    az = slit_azimuth(run)
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 4.8))
    th = np.linspace(0, 2 * np.pi, 361)
    cuts = (("across the slit", az), ("along the slit", az + np.pi / 2))
    for ax, (label, phi) in zip(axes, cuts, strict=True):
        e, u, _ = slice_frame(axis, phi)
        loops = vertical_profile(run["x"], run["cells"], axis, phi)
        for lp in loops:
            P = np.vstack([lp, lp[:1]])
            ax.plot(P[:, 0], P[:, 1], "k-", lw=1.3)
        ax.plot(
            container_radius * np.cos(th),
            container_radius * np.sin(th),
            color="0.6",
            lw=0.8,
            ls="--",
        )
        ax.set_xlim(-1.15 * container_radius, 1.15 * container_radius)
        ax.set_ylim(-1.15 * container_radius, 1.15 * container_radius)
        ax.set_aspect("equal")
        ax.set_xlabel("r (in the cut plane)")
        ax.set_title(
            f"{label}: azimuth {np.degrees(phi) % 360:.0f}°, {len(loops)} loop(s)", fontsize=9
        )
    axes[0].set_ylabel("z (along the symmetry axis)")
    fig.suptitle(run_title(s) + f"   class {s.shape.shape_class}", fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return png


def _pictures(run_dir: str) -> None:
    """shape.png (cut across the slit, from the summary's axis) and cuts.png of a run."""
    from ..plotting.figures import load_run, run_title
    from ..plotting.render import render_shape

    vtu = os.path.join(run_dir, "shape.vtu")
    if not os.path.exists(vtu):
        return
    try:  # a picture must not lose the table
        run = load_run(run_dir)
        axis, az = Summary.from_json(run["summary"]).shape.axis, slit_azimuth(run)
        png = os.path.join(run_dir, "shape.png")
        title = run_title(run["summary"]) + f"   class {run['summary'].get('shape_class')}"
        render_shape(vtu, png, 1.0, title, axis=axis, azimuth=az)
        cuts_figure(run_dir, os.path.join(run_dir, "cuts.png"))
    except Exception as e:
        log.warning("%s: shape.png or cuts.png not drawn: %s", run_dir, e)


def _fmt(x, f=".4f"):
    return "—" if x is None else format(x, f)


def write_named_md(
    rows: list[dict], path: str, level: int, wall: float, coarse_level: int | None = None
) -> None:
    """``named_states.md``: the table of ``named_rows``, the branches ranked, the pictures."""
    grown = "" if coarse_level is None else f" --coarse-level {coarse_level}"
    L = [
        f"# The paper's symmetry-broken states (Fig. 3), level {level}"
        + ("" if coarse_level is None else f", grown on level {coarse_level}"),
        "",
        f"Command: `fenics-membrane fig3 --level {level}{grown} --out DIR` (protocol: "
        f"fenics_membrane/studies/named_states.py). Wall time of this call: {wall:.0f} s.",
        "",
    ]
    L += _table_lines(rows)
    L += [
        "",
        "e_b and e_total ± their estimated discretisation errors (two-level: e_b_error and "
        "e_total_error of summary.json; bare where a run has none). Invalid runs (not converged, "
        "or intersecting) have no e_b here: they are not results.",
        "",
        "## Branches",
        "",
        "Ranked by e_total = e_b + (wall + contact)/8π, the energy the runs minimise: a state "
        "pressed into the soft wall pays there what a folded one pays in bending (at (1.6, 0.9) "
        "the order by e_b alone is the reverse).",
        "",
    ]
    L += _branch_lines(rows) + [""] + _picture_lines(rows, os.path.dirname(path))
    with open(path, "w") as f:
        f.write("\n".join(L) + "\n")


def _table_lines(rows: list[dict]) -> list[str]:
    """The markdown table of the runs: one line per (a, v, seed)."""
    L = [
        "| (a, v) | seed | class | e_b | valid | vertices | steps | stationarity | axisym. dev. "
        "| neck aspect | sheets | contact area | min gap | L1 | L2 | L3 | h1 | h2 | h3 | paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        valid = "yes" if r["valid"] else "no: " + str(r["reason"])
        sheets = r["sheets"] if r["sheets"] is not None else "—"
        L.append(
            f"| ({r['a']:g}, {r['v']:g}) | {r['seed']} | {r['shape_class']} | "
            f"{_energy(r, 'e_b')} | {valid} | "
            f"{r['n_vertices'] or '—'} | {r['n_steps'] or '—'} | "
            f"{_fmt(r['stationarity'], '.1e')} | {_fmt(r['axisymmetry_deviation'], '.3f')} | "
            f"{_fmt(r['neck_aspect'], '.2f')} | {sheets} | {_fmt(r['contact_area'], '.3f')} | "
            f"{_fmt(r['min_gap'], '.3f')} | "
            + " | ".join(_fmt(r[m], ".3f") for m in MEASURES)
            + f" | {r['paper_state']} |"
        )
    return L


def _branch_lines(rows: list[dict]) -> list[str]:
    """The branches at each named point, the valid one of lowest e_total marked ◀."""
    L = [
        "| (a, v) | paper | branch (seed → class) | e_b | e_total | lowest e_total |",
        "|---|---|---|---|---|---|",
    ]
    for pt, label in NAMED_STATES.items():
        pr = [r for r in rows if (r["a"], r["v"]) == pt]
        ok = [r for r in pr if r["valid"] and r.get("e_total") is not None]
        low = min(ok, key=lambda r: r["e_total"]) if ok else None
        for r in pr:
            L.append(
                f"| ({pt[0]:g}, {pt[1]:g}) | {label} | {r['seed']} → {r['shape_class']} | "
                f"{_energy(r, 'e_b')} | {_energy(r, 'e_total')} | {'◀' if r is low else ''} |"
            )
    return L


def _energy(r: dict, name: str) -> str:
    """Row ``r``'s energy ``name`` ± its error (``name``_error) if valid, else '—'."""
    return energy_text(r.get(name), r.get(f"{name}_error")) if r["valid"] else "—"


def _picture_lines(rows: list[dict], base: str) -> list[str]:
    """Each run's pictures, paths relative to ``base`` (the md file's directory)."""
    L = []
    for r in rows:
        d = r["run_dir"]
        if d and os.path.isdir(d):
            rel = os.path.relpath(d, base)
            L += [f"### ({r['a']:g}, {r['v']:g}), {r['seed']} seed: {r['shape_class']}", ""]
            for png, what in (("shape.png", "3D"), ("cuts.png", "cuts across / along the slit")):
                if os.path.exists(os.path.join(d, png)):
                    L.append(f"![{what}]({rel}/{png})")
            L.append("")
    return L


def _usable(s: Summary | None) -> bool:
    """A start for the next stage: ended normally on its targets, no self-intersections.

    On its targets: |a − a_target| ≤ 10⁻⁶ a_target, the same for v.
    """
    if s is None:
        return False
    c = s.constraints
    pairs = ((c.a, c.a_target), (c.v, c.v_target))
    on_target = all(
        isinstance(x, (int, float)) and isinstance(x0, (int, float)) and abs(x - x0) <= 1e-6 * x0
        for x, x0 in pairs
    )
    return (
        str(s.convergence.status) == "finished" and s.contact.self_intersections == 0 and on_target
    )


def _slit_starts(seed: str, points: list, make, summaries: dict, run_dirs: dict) -> list:
    """The points whose slit start ``seed`` is ready: the file ``make(pt).initial.mesh``.

    A start is the dimple's final shape squeezed (``slit_start``), written when that shape is
    ``_usable``; a slit run finished with the parameters ``make(pt)`` keeps the start it was
    made from.
    """
    ready = []
    for pt in points:
        p = make(pt)
        vtu = str(p.initial.mesh)
        d = os.path.dirname(vtu)
        if _usable(summaries.get(pt + ("dimple",))):
            os.makedirs(d, exist_ok=True)
            kept = os.path.exists(vtu) and is_finished(d, p, accept_diverged=True)
            if kept or slit_start(run_dirs[pt + ("dimple",)], vtu, *SLIT_STARTS[seed]):
                ready.append(pt)
    return ready


def _ready(seed: str, points: list, makers: dict, stage1: dict, done: tuple) -> tuple:
    """(the points ready for ``seed``'s final-level run, {point: the run its start came from}).

    ``done`` = (summaries, run_dirs) of the final-level runs so far. Without a stage 1
    (``--coarse-level``) a seed's run starts from the seed itself: every point, no source.
    """
    if seed in SLIT_STARTS:
        ready = _slit_starts(seed, points, makers[seed][1], *done)
        return ready, {pt: done[0].get(pt + ("dimple",)) for pt in points}
    if makers[seed][0] is None:
        return list(points), {}
    ready = [pt for pt in points if _usable(stage1[pt + (seed,)])]
    return ready, {pt: stage1[pt + (seed,)] for pt in points}


def fig3(opts: Fig3Options) -> StudyResult:
    """Both seeds at the named points, in two stages, then the slit starts (module docstring).

    With ``opts.coarse_level`` the seeds' two stages are one coarse-level run each. Writes
    ``OUT/named_states.csv``, ``OUT/named_states.md`` and each run's pictures.
    Resumable: finished runs with the same parameters are not run again. Not under mpirun: its
    stages write start files between the grids.

    Returns:
        The rows of ``named_rows``; ``ok`` if every run is valid.

    Raises:
        InputError: under mpirun.
    """
    t0 = time.perf_counter()
    level, out, workers = opts.level, opts.out, opts.workers
    if parallel.world_size() > 1:  # the stages write start files between the grids: no MPI groups
        raise InputError("fig3 does not run under mpirun; use --workers")
    points = list(NAMED_STATES)
    stage1: dict = {}
    summaries: dict = {}
    run_dirs: dict = {}
    makers = {
        seed: stage_params(seed, level, out, opts.max_steps, opts.stiffness, opts.coarse_level)
        for seed in BRANCHES
    }
    for seed in SEEDS:
        if makers[seed][0] is None:  # --coarse-level: no stage 1
            continue
        for pt, s in run_grid(
            points, makers[seed][0], stage_dir(out, seed, level - 1), workers, accept_diverged=True
        ).items():
            stage1[pt + (seed,)] = s
    for seed in BRANCHES:
        ready, before = _ready(seed, points, makers, stage1, (summaries, run_dirs))
        for pt in points:
            if pt not in ready:
                b = before.get(pt)
                start = b.convergence.status if b else None
                summaries[pt + (seed,)] = Summary.of_status(f"not run: its start ended {start}")
        for pt, s in run_grid(
            ready, makers[seed][1], stage_dir(out, seed, level), workers, accept_diverged=True
        ).items():
            summaries[pt + (seed,)] = s
            run_dirs[pt + (seed,)] = os.path.join(stage_dir(out, seed, level), case_name(pt))
            _pictures(run_dirs[pt + (seed,)])
    keys = [pt + (seed,) for pt in points for seed in BRANCHES]
    rows = named_rows({k: summaries[k] for k in keys}, run_dirs, stage1)
    csv_path, md_path = os.path.join(out, "named_states.csv"), os.path.join(out, "named_states.md")
    write_csv(rows, csv_path, NAMED_COLUMNS)
    wall = time.perf_counter() - t0
    write_named_md(rows, md_path, level, wall, opts.coarse_level)
    n_bad = sum(not r["valid"] for r in rows)
    return StudyResult(
        ok=n_bad == 0,
        rows=rows,
        files=(csv_path, md_path),
        message=f"fig3: {len(rows) - n_bad}/{len(rows)} runs valid, {wall:.0f} s; "
        f"{csv_path}, {md_path}",
    )
