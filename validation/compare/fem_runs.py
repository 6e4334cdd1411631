"""The FEM's records of the cross-method report: free and confined runs, and their extrapolation.

Finished run directories are reused (``fem_free``, ``fem_confined``); ``extrapolate`` turns the
two finest valid levels of a case into the ``fem_richardson`` record.
"""

from __future__ import annotations

import logging
import math
import os

from .records import MEASURES, confined_case, free_case, mesh_size, record, richardson, to_float

log = logging.getLogger(__name__)


def fem_free(
    nu: float,
    branch: str,
    level: int,
    out: str,
    reuse: list[str],
    run: bool = True,
    max_steps: int = 3000,
) -> dict | None:
    """FEM free vesicle at ``level`` (fem_study.run_case), reusing finished runs in ``reuse``."""
    from . import fem_study

    name = f"{branch}_nu{nu:g}_L{level}"
    for d in reuse:
        if os.path.exists(os.path.join(d, name, "summary.json")):
            r = fem_study.run_case(nu, branch, level, d)
            src = d
            break
        if os.path.isdir(os.path.join(d, name)):
            log.warning(
                "%s/%s: run in progress (no summary.json yet): level %d skipped", d, name, level
            )
            return None
    else:
        if not run and not os.path.exists(os.path.join(out, name, "summary.json")):
            return None
        log.info("FEM free %s level %d (-> %s)", name, level, out)
        r = fem_study.run_case(nu, branch, level, out, max_steps=max_steps)
        src = out
    return record(
        free_case(nu, branch),
        "fem",
        level,
        r["e_b"],
        h=mesh_size(level),
        n_points=10 * 4**level + 2,
        branch_reached=r["final_shape"],
        converged=bool(r["converged"]),
        source=os.path.join(src, name),
        note=f"axis ratio {r['shape_axis_ratio']:.3f}, {r['n_steps']} steps",
    )


def fem_confined(
    a: float,
    v: float,
    level: int,
    out: str,
    reuse: dict,
    run: bool = True,
    max_steps: int | None = None,
) -> dict | None:
    """FEM Table 1 case (growth protocol, μ_c = 10³) at ``level``, as a report record.

    A run whose summary exists in ``reuse[level]`` or in ``out`` is read. Invalid runs (not
    converged or self-intersecting) are recorded with converged = False and take no part in the
    extrapolation.
    """
    from fenics_membrane.studies import sweep, table1

    name = sweep.case_name((a, v))
    dirs = ([reuse[level]] if level in reuse else []) + [out]
    for d in dirs:
        s = sweep.read_summary(os.path.join(d, name))
        if s is not None:
            src = d
            break
    else:
        if not run:
            return None
        from fenics_membrane.simulation import run as run_sim

        p = table1.table1_params(level=level, max_steps=max_steps)((a, v)).replace(
            "output", out=os.path.join(out, name), picture=False, trajectory_every=0
        )
        log.info("FEM confined %s level %d (-> %s)", name, level, out)
        s = run_sim(p, progress=False)
        src = out
    m = s.get("measurements") or {}
    ok = bool(s.get("converged")) and s.get("self_intersections", 1) == 0
    note = (
        ""
        if ok
        else f"INVALID: {s.get('status')}, stationarity {s.get('stationarity', float('nan')):.2g}"
    )
    return record(
        confined_case(a, v),
        "fem",
        level,
        s["e_b"],
        h=mesh_size(level, a),
        n_points=s.get("n_vertices", ""),
        converged=ok,
        source=os.path.join(src, name),
        note=note,
        **{k: m.get(k, "") for k in MEASURES},
    )


def extrapolate(recs: list[dict]) -> dict | None:
    """fem_richardson record from the two finest valid (converged) FEM levels of one case.

    The levels must be consecutive and, for free cases, have reached the same branch; else None.
    """
    ok = sorted((r for r in recs if r["converged"] is True), key=lambda r: r["level"])
    if len(ok) < 2:
        return None
    c, f = ok[-2], ok[-1]
    if f["level"] - c["level"] != 1 or c["branch_reached"] != f["branch_reached"]:
        return None
    e = richardson(c["e_b"], f["e_b"])
    meas = {
        k: richardson(to_float(c[k]), to_float(f[k])) for k in MEASURES if c[k] != "" and f[k] != ""
    }
    note = f"(4 e_L{f['level']} - e_L{c['level']})/3"
    if (
        len(ok) >= 3
        and ok[-3]["level"] == c["level"] - 1
        and ok[-3]["branch_reached"] == c["branch_reached"]
    ):
        d1, d2 = c["e_b"] - ok[-3]["e_b"], f["e_b"] - c["e_b"]
        if d1 * d2 > 0:
            note += (
                f"; observed order log2(dE_{c['level'] - 1}{c['level']}"
                f"/dE_{c['level']}{f['level']}) = {math.log2(d1 / d2):.2f}"
            )
    return record(
        f["case"],
        "fem_richardson",
        f"{c['level']}-{f['level']}",
        e,
        branch_reached=f["branch_reached"],
        converged=True,
        error_bar=abs(e - f["e_b"]),
        note=note,
        **meas,
    )
