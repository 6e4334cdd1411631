"""Several routes per phase-diagram point, and the ranking of the states they end in.

A point (a, v) is reached by growth from the sphere (the phase diagram's own runs), by the flow
from each finished grid neighbour (a ± Δa, v ± Δv: ``initial.from_run`` = the neighbour's run
directory, the growth ramp from its state) and by growth from a symmetry-broken seed (a trough,
``initial.seed_aspect`` ``BROKEN_SEED_ASPECT``). ``rank_states`` orders the valid, non-saddle
states of a point by e_total: the lowest is the point's state, the others are metastable.
Design: docs/reproduce/phase_diagram.md#branches-ranked.
"""

from __future__ import annotations

import logging
import os

from ..errors import InputError
from ..io import CHECKPOINT, source_checkpoint
from ..summary import Summary
from .error_bar import energy_text
from .options import ROUTES
from .sweep import case_name, finite_number, invalid_reason, run_grid, saved_params

log = logging.getLogger(__name__)

__all__ = [
    "BRANCH_COLUMNS",
    "BROKEN_SEED_ASPECT",
    "MERGE_TOL",
    "NEIGHBOURS",
    "POINT_COLUMNS",
    "ROUTES",
    "branch_row",
    "branch_table_lines",
    "neighbour_of",
    "rank_states",
    "RESCUE_ROUTES",
    "rescue_runs",
    "route_runs",
]

# the trough seed of the symmetry-broken branch (``named_states.SEEDS['trough']``)
BROKEN_SEED_ASPECT = 3.0
# neighbour routes: name → (grid step in a, grid step in v) from the point to its source
NEIGHBOURS = {"from_a-": (-1, 0), "from_a+": (1, 0), "from_v-": (0, -1), "from_v+": (0, 1)}
# the neighbour routes that rescue a point whose own runs are not valid, in the order tried
# (evidence: docs/reproduce/phase_diagram.md, the protocol)
RESCUE_ROUTES = ("from_a-", "from_v-", "from_v+")
# two states of one class whose e_total differ by less than this (or their combined error
# bar) are one branch
MERGE_TOL = 1e-4
# the columns of OUT/branches.csv: one row per state of every route
BRANCH_COLUMNS = [
    "a",
    "v",
    "route",
    "shape_class",
    "e_b",
    "e_total",
    "e_b_error",
    "e_total_error",
    "stability",
    "lowest_eigenvalue",
    "valid",
    "role",
    "branch",
    "reason",
    "run_dir",
]
# the columns the ranking adds to phase_diagram.csv
POINT_COLUMNS = ["n_branches", "metastable_classes", "undecided", "winner_route"]


def neighbour_of(point, route: str, a_values, v_values):
    """The grid point ``route`` (a key of ``NEIGHBOURS``) starts ``point`` from; None at an edge.

    Args:
        point: (a, v) on the grid.
        route: e.g. 'from_a-': the neighbour at a − Δa, same v.
        a_values: the grid's areas, ascending.
        v_values: the grid's volumes, ascending.
    """
    da, dv = NEIGHBOURS[route]
    i, j = _index(a_values, point[0]) + da, _index(v_values, point[1]) + dv
    if not (0 <= i < len(a_values) and 0 <= j < len(v_values)):
        return None
    return (a_values[i], v_values[j])


def _index(values, x: float) -> int:
    return min(range(len(values)), key=lambda k: abs(values[k] - x))


def branch_row(a: float, v: float, route: str, s: Summary | None, run_dir: str | None) -> dict:
    """One row of branches.csv (``BRANCH_COLUMNS`` but role and branch) of a route's state."""
    reason = invalid_reason(s)
    s = s or Summary()
    e, stab = s.energies, s.convergence.stability or {}
    eig = stab.get("eigenvalues") or []
    return {
        "a": a,
        "v": v,
        "route": route,
        "shape_class": s.shape.shape_class or "unknown",
        "e_b": finite_number(e.e_b),
        "e_total": finite_number(e.e_total),
        "e_b_error": finite_number(e.e_b_error),
        "e_total_error": finite_number(e.e_total_error),
        "stability": stab.get("kind"),
        "lowest_eigenvalue": finite_number(eig[0]) if eig else None,
        "valid": reason is None,
        "reason": reason,
        "run_dir": run_dir,
    }


def _err(r: dict) -> float:
    return r.get("e_total_error") or 0.0


def rank_states(states: list[dict], tol: float = MERGE_TOL) -> dict:
    """Rank a point's states; sets each one's ``role`` and ``branch`` (in place).

    Valid states (``branch_row``'s ``valid``) that are not saddles and have an e_total are
    candidates; sorted by e_total, a state joins the first branch of its class with
    |Δe_total| ≤ max(σ₁ + σ₂, ``tol``) (σ: e_total_error, 0 when missing; the error bars
    overlap), else it opens a new branch. Branch 0 wins; the others are metastable. The point
    is undecided when the two lowest branches differ by less than σ₁ + σ₂ (both errors known).

    Args:
        states: dicts with route, shape_class, e_total, e_total_error, stability, valid.
        tol: the merge tolerance where error bars are missing or smaller.

    Returns:
        {winner: the winning state or None, n_branches, metastable_classes (';'-joined, in
        energy order), undecided (bool), winner_route}. Roles: 'invalid', 'saddle', 'winner',
        'metastable', 'duplicate' (merged into a lower state of its branch).
    """
    cands = []
    for r in states:
        r["branch"] = None
        if not r.get("valid") or finite_number(r.get("e_total")) is None:
            r["role"] = "invalid"
        elif r.get("stability") == "saddle":
            r["role"] = "saddle"
        else:
            cands.append(r)
    heads: list[dict] = []  # the lowest state of each branch, in energy order
    for r in sorted(cands, key=lambda r: r["e_total"]):
        same = next((h for h in heads if _merges(h, r, tol)), None)
        r["branch"] = heads.index(same) if same else len(heads)
        r["role"] = "duplicate" if same else ("winner" if not heads else "metastable")
        if same is None:
            heads.append(r)
    undecided = (
        len(heads) >= 2
        and heads[0].get("e_total_error") is not None
        and heads[1].get("e_total_error") is not None
        and heads[1]["e_total"] - heads[0]["e_total"] < _err(heads[0]) + _err(heads[1])
    )
    meta = list(dict.fromkeys(h["shape_class"] for h in heads[1:]))
    return {
        "winner": heads[0] if heads else None,
        "n_branches": len(heads),
        "metastable_classes": ";".join(meta),
        "undecided": bool(undecided),
        "winner_route": heads[0]["route"] if heads else None,
    }


def _merges(head: dict, r: dict, tol: float) -> bool:
    """``r`` is the state of ``head``'s branch: same class, e_total within the merge bound."""
    bound = max(_err(head) + _err(r), tol)
    return head["shape_class"] == r["shape_class"] and abs(r["e_total"] - head["e_total"]) <= bound


def branch_table_lines(states: list[dict]) -> list[str]:
    """The markdown table of ranked states (``rank_states``): a line per point, a column per route.

    A cell: the class and e_total ± e_total_error (bare where not estimated), the winner in
    bold, a saddle marked; '—' and why for an invalid state; '–' a route not run there.
    """
    routes = list(dict.fromkeys(s["route"] for s in states))
    by = {(s["a"], s["v"], s["route"]): s for s in states}
    L = ["| (a, v) | " + " | ".join(routes) + " |", "|---" * (len(routes) + 1) + "|"]
    for a, v in dict.fromkeys((s["a"], s["v"]) for s in states):
        cells = [_branch_cell(by.get((a, v, route))) for route in routes]
        L.append(f"| ({a:g}, {v:g}) | " + " | ".join(cells) + " |")
    return L


def _branch_cell(s: dict | None) -> str:
    """One state's cell of ``branch_table_lines``."""
    if s is None:
        return "–"
    if s.get("role") == "invalid":
        return f"— ({s.get('reason') or 'no energy'})".replace("|", "\\|")
    text = f"{s['shape_class']} {energy_text(s.get('e_total'), s.get('e_total_error'))}"
    if s.get("role") == "saddle":
        return text + " (saddle)"
    return f"**{text}**" if s.get("role") == "winner" else text


def _finished_source(run_dir: str, s: Summary | None) -> bool:
    """A run a neighbour route can start from: it finished and left its checkpoint."""
    return (
        s is not None
        and s.convergence.status == "finished"
        and os.path.exists(os.path.join(run_dir, CHECKPOINT))
    )


def _from_neighbour(make, source: str):
    """make_params of a point grown from the run in ``source`` (its contact switched on there).

    With the study's coarse level K: from the level-K state ``source`` kept, if it did (its
    growth, then the refinements); else from its result, on the study's level.
    """

    def make_from(pt):
        p = make(pt).replace("initial", from_run=source, seed_depth=0.0)
        try:
            source_checkpoint(source, p.initial.coarse_level)
        except InputError:  # no level-K state kept there (it grew again, or an older run)
            p = p.replace("initial", coarse_level=None)
        try:
            src = saved_params(source)
        except InputError:
            return p
        if src.contact.enabled and not p.contact.enabled:
            p = p.replace("contact", enabled=True)
        return p

    return make_from


def route_runs(routes, points, make, grown: dict, out: str, grid: dict, a_values, v_values):
    """Run the routes other than growth: {(point, route): (Summary | None, run_dir)}.

    Args:
        routes: route names of ``options.ROUTES`` ('neighbours' stands for every
            ``NEIGHBOURS`` route).
        points: the grid's points.
        make: their make_params (the growth protocol).
        grown: {point: (Summary, run_dir)} of the growth route (pass 1).
        out: the study's directory; each route runs in OUT/routes/<route>/aA_vV/.
        grid: run_grid's keyword arguments (workers, …).
        a_values: the grid's areas, ascending (for the neighbours).
        v_values: the grid's volumes, ascending.
    """
    done: dict = {}
    if "broken" in routes:
        d = os.path.join(out, "routes", "broken")
        seeded = {pt: make(pt).replace("initial", seed_aspect=BROKEN_SEED_ASPECT) for pt in points}
        for pt, s in run_grid(points, seeded.__getitem__, d, **grid).items():
            done[(pt, "broken")] = (s, os.path.join(d, case_name(pt)))
    if "neighbours" not in routes:
        return done
    for route in NEIGHBOURS:
        d = os.path.join(out, "routes", route)
        sources = {}
        for pt in points:
            nb = neighbour_of(pt, route, a_values, v_values)
            if nb in grown and _finished_source(grown[nb][1], grown[nb][0]):
                sources[pt] = grown[nb][1]
        if not sources:
            continue
        log.info("%s: %d point(s) from their neighbours' states", route, len(sources))
        res = run_grid(
            list(sources), lambda pt, src=sources: _from_neighbour(make, src[pt])(pt), d, **grid
        )
        for pt, s in res.items():
            done[(pt, route)] = (s, os.path.join(d, case_name(pt)))
    return done


def rescue_runs(points, make, current: dict, out: str, grid: dict, a_values, v_values):
    """Run the points not valid in ``current`` from a valid neighbour's state.

    In rounds until none is left (``_rescue_round``): each round queues, for every point still
    not valid, each route of ``RESCUE_ROUTES`` not yet tried whose neighbour is valid, first
    routes first; a route starts when a worker comes free, unless another route has made its
    point valid by then. A point rescued in a round is a source for the next ((1.7, 0.9) from
    (1.7, 0.8) from (1.7, 0.7)). Of the routes that made a point valid in one round, the first
    in ``RESCUE_ROUTES`` order is kept. Each runs in OUT/rescue/<route>/aA_vV/.

    Args:
        points: the grid's points.
        make: their make_params (the growth protocol).
        current: {point: (Summary | None, run_dir)}: each point's current run.
        out: the study's directory.
        grid: run_grid's keyword arguments (workers, …).
        a_values: the grid's areas, ascending.
        v_values: the grid's volumes, ascending.

    Returns:
        ({point: (Summary, run_dir, route)} of the points a route made valid, the set of
        points some route was run for).
    """
    valid = {pt: current[pt][1] for pt in points if invalid_reason(current[pt][0]) is None}
    tried: dict = {route: set() for route in RESCUE_ROUTES}
    rescued: dict = {}
    d = os.path.join(out, "rescue")
    while jobs := _rescue_round(points, valid, tried, a_values, v_values):
        log.info(
            "rescue: %s from valid neighbours",
            ", ".join(f"{case_name(pt)} {route}" for pt, route in jobs),
        )
        res = run_grid(
            list(jobs),
            lambda job: _from_neighbour(make, jobs[job])(job[0]),
            d,
            name=_rescue_dir,
            wanted=_not_yet_rescued,
            **grid,
        )
        for job in jobs:
            tried[job[1]].add(job[0])
        for route in RESCUE_ROUTES:  # the first route that made a point valid is kept
            for (pt, r), s in res.items():
                if r == route and pt not in valid and invalid_reason(s) is None:
                    valid[pt] = os.path.join(d, _rescue_dir((pt, r)))
                    rescued[pt] = (s, valid[pt], r)
    return rescued, set().union(*tried.values())


def _not_yet_rescued(job, done: dict) -> bool:
    """Whether the rescue ``job`` (point, route) is still needed.

    It is unless a route in ``done`` ({(point, route): Summary}) has made its point valid.
    """
    return not any(j[0] == job[0] and invalid_reason(s) is None for j, s in done.items())


def _rescue_dir(job) -> str:
    """<route>/aA_vV: the directory, under OUT/rescue, of the rescue ``job`` (point, route)."""
    pt, route = job
    return os.path.join(route, case_name(pt))


def _rescue_round(points, valid: dict, tried: dict, a_values, v_values) -> dict:
    """{(point, route): the neighbour's run_dir}: the rescue runs of the next round.

    For every point not valid (``valid``: {point: run_dir}), each route not yet tried
    (``tried``: {route: points}) whose neighbour is valid; every point's first such route
    comes before any point's second, and so on.
    """
    options = {}  # point: [(route, source)] in RESCUE_ROUTES order
    for pt in points:
        if pt in valid:
            continue
        nbs = {route: neighbour_of(pt, route, a_values, v_values) for route in RESCUE_ROUTES}
        options[pt] = [
            (route, valid[nb])
            for route, nb in nbs.items()
            if pt not in tried[route] and nb in valid
        ]
    jobs: dict = {}
    for depth in range(len(RESCUE_ROUTES)):
        for pt, routes in options.items():
            if depth < len(routes):
                route, source = routes[depth]
                jobs[(pt, route)] = source
    return jobs
