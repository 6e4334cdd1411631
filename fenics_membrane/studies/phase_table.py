"""The phase diagram's table: a row per grid point, ``phase_diagram.csv`` and ``phase_diagram.md``.

A row (``phase_rows``) holds the columns ``PHASE_COLUMNS`` of one point's summary: its class and
energies, whether the state is a result (converged, no self-intersections), and the Newton
finish's stability. ``phase_diagram.md`` shows the grid of classes and e_b ± e_b_error, and with
ranked routes every route's state (``branches.branch_table_lines``).
"""

from __future__ import annotations

from ..summary import Summary
from . import branches
from .error_bar import energy_text
from .sweep import finite_number, invalid_reason, write_csv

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

# points where the paper observed a metastable symmetry-broken (ellipsoid-like) state above an
# axisymmetric global minimum (paper.tex, "High surface growth and symmetry breaking")
PAPER_METASTABLE = {(1.5, 0.7), (1.6, 0.6)}


def two_sphere_nu(a: float, v: float) -> float | None:
    """ν of the two-sphere estimate v = 1 − ν(a − 1)^{3/2} (the paper's theoretical estimate).

    The reduced volume the invagination would need; None at a ≤ 1.
    """
    return (1 - v) / (a - 1) ** 1.5 if a > 1 else None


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
    if r.get("stability") == "saddle":  # converged, but not a minimum (design/newton.md)
        text += " (saddle)"
    return text + " ?" if r.get("undecided") else text
