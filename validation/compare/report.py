"""Cross-method report: the same cases with the P1 FEM, the Loop reference and the axisymmetric one.

    python -m validation report --out DIR [--quick] [--fem-free-dir results/fem_free]
                                [--confined-levels 3 4] [--optional-levels 5]
                                [--reuse-confined 4=results/table1_l4] [--loop-k 6] [--no-run]
                                [--accuracy | --accuracy-only] [--accuracy-level5]

Methods (one record each; ``DIR/report.csv`` holds them all):

* ``fem`` — mixed P1 BGN FEM at icosphere levels (free: ``fem_study.run_case``; confined: the
  Table 1 growth protocol ``table1.table1_params`` at μ_c = 10³). Finished run directories are
  reused: free runs are looked up first in ``--fem-free-dir`` (read only; a directory there
  without ``summary.json`` is a run in progress and that level is skipped, not duplicated), then
  in ``DIR/fem_free``; confined runs in the ``--reuse-confined LEVEL=DIR`` directories, then in
  ``DIR/fem_confined_L<level>``. Missing runs are computed into DIR, except at the
  ``--optional-levels`` (confined level 5 by default: ≈ 10–15 min per case on 2 loaded cores),
  which are only read where a finished run exists.
* ``fem_richardson`` — e_∞ = (4 e_fine − e_coarse)/3 from the two finest valid levels (order 2,
  h halves per level); its error bar is |e_∞ − e_fine|.
* ``loop`` — ``loop.relax`` on a geodesic control net (free: ``spheroid_net(k, ν, branch)``;
  confined (1.2, 0.8) only: ``dimpled_sphere_net`` with a 4-stage ramp at μ_c = 10³), cached as
  ``DIR/loop/<case>_k<k>.json``.
* ``axisym`` — ``validation/axisym/results.json`` when it holds the case (free: branch and ν;
  confined: (a, v, μ_c), finest N), else computed with ``axisym.free_branch`` /
  ``axisym.solve_confined``. Its error bar is the change between the two finest N when stored.

Free vesicles: the branch *reached* (principal extents of the final shape, ``fem_study.shape_of``
convention) decides which axisymmetric branch a result is compared with, since an oblate start
may relax to the prolate branch. ``DIR/report.md`` has e_b per method, deviations from the
axisymmetric reference, the spread between methods, and error bars; ``DIR/energy_error.png``
plots |e_b(FEM, L) − e_b(axisym)| against the mesh size h (log-log, slope-2 guide).

``--accuracy`` adds the section of ``compare/accuracy.py`` (uniform and adapted meshes, true
error beside the estimate; exit status 1 if an estimate is dishonest); ``--accuracy-only`` runs
only that section.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import os
import time

import numpy as np

log = logging.getLogger(__name__)

HERE = os.path.dirname(os.path.abspath(__file__))
AXISYM_JSON = os.path.join(os.path.dirname(HERE), "axisym", "results.json")
MEASURES = ("L1", "L2", "L3", "h1", "h2", "h3")
COLUMNS = (
    ["case", "method", "level", "e_b"]
    + list(MEASURES)
    + ["h", "n_points", "branch_reached", "converged", "error_bar", "source", "note"]
)
FREE_NUS = (0.9, 0.8, 0.7)
BRANCHES = ("prolate", "oblate")
TABLE1 = [(a, v) for v in (0.9, 0.8) for a in (1.1, 1.2, 1.3)]
MU_C = 1e3
TOL_FEM, TOL_LOOP = 1e-3, 1e-2


# ---------------------------------------------------------------- helpers


def richardson(e_coarse: float, e_fine: float, order: float = 2.0, ratio: float = 2.0) -> float:
    """Extrapolated value for an error C h^order when h shrinks by ``ratio`` from coarse to fine."""
    r = ratio**order
    return (r * e_fine - e_coarse) / (r - 1)


def mesh_size(level: int, a: float = 1.0) -> float:
    """Mesh size h of level L: the edge of an equilateral triangulation of area a·4π.

    With the icosphere's T = 20·4^L triangles, h = sqrt(4A/(√3 T)); it halves per level.
    """
    return math.sqrt(4 * 4 * math.pi * a / (math.sqrt(3) * 20 * 4**level))


def free_case(nu: float, branch: str) -> str:
    """Case name of the free vesicle at ν started on ``branch``: 'free_<branch>_nu<ν>'."""
    return f"free_{branch}_nu{nu:g}"


def confined_case(a: float, v: float) -> str:
    """Case name of the confined (a, v): 'confined_a<a>_v<v>'."""
    return f"confined_a{a:g}_v{v:g}"


def record(case, method, level, e_b, **kw) -> dict:
    """A report row: every column of COLUMNS, '' unless given; an unknown column is a KeyError."""
    r = {c: "" for c in COLUMNS}
    r.update(case=case, method=method, level=level, e_b=e_b)
    for k, val in kw.items():
        if k not in r:
            raise KeyError(f"unknown report column {k!r}")
        r[k] = val
    return r


def _num(x) -> float:
    """``x`` as a float, nan when it is not a number ('' of an empty CSV cell, None)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def principal_shape(x: np.ndarray) -> tuple[str, float]:
    """('prolate' | 'oblate', long/short axis ratio) from the principal extents (as fem_study)."""
    x = np.asarray(x, float)
    x = x - x.mean(0)
    e = np.sqrt(np.linalg.eigvalsh(x.T @ x / len(x)))
    return ("prolate" if e[1] / e[0] < e[2] / e[1] else "oblate"), float(e[2] / e[0])


# ---------------------------------------------------------------- FEM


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
    meas = {k: richardson(_num(c[k]), _num(f[k])) for k in MEASURES if c[k] != "" and f[k] != ""}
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


# ---------------------------------------------------------------- Loop


def loop_result(case: str, out: str, k: int, run: bool = True, **kw) -> dict | None:
    """Cached ``loop.relax`` run: ``out/<case>_k<k>.json`` (+ .npz with the control net)."""
    from ..loop import relax as loop_relax

    path = os.path.join(out, f"{case}_k{k}.json")
    if os.path.exists(path):
        with open(path) as f:
            d = json.load(f)
    else:
        if not run:
            return None
        os.makedirs(out, exist_ok=True)
        log.info("Loop %s k=%d", case, k)
        if case.startswith("free_"):
            _, branch, nu = case.split("_")
            r = loop_relax.relax_free(float(nu[2:]), k, branch, **kw)
            mu = None
        else:
            a, v = (float(t[1:]) for t in case.split("_")[1:])
            mu = kw.pop("mu", MU_C)
            r = loop_relax.relax_confined(a, v, k, mu=mu, ramp=kw.pop("ramp", 4), **kw)
        np.savez(path[:-5] + ".npz", x=r["x"], cells=r["cells"])
        d = {
            key: (
                bool(val)
                if isinstance(val, (bool, np.bool_))
                else int(val)
                if isinstance(val, (int, np.integer))
                else float(val)
            )
            for key, val in r.items()
            if key not in ("x", "cells")
        }
        d.update(case=case, k=k, mu_c=mu)
        with open(path, "w") as f:
            json.dump(d, f, indent=1)
    npz = path[:-5] + ".npz"
    if os.path.exists(npz):
        d["shape"], d["axis_ratio"] = principal_shape(np.load(npz)["x"])
    return d


def loop_records(case: str, out: str, k: int, run: bool = True, **kw) -> list[dict]:
    """Records of the Loop runs of ``case``, coarse to fine.

    The run at net size k (computed if missing) and any other cached net of the same case in
    ``out`` (e.g. a finer one run by hand).
    """
    import glob

    ks = {k} | {
        int(p.rsplit("_k", 1)[1][:-5]) for p in glob.glob(os.path.join(out, f"{case}_k*.json"))
    }
    recs = []
    for kk in sorted(ks):
        d = loop_result(case, out, kk, run and kk == k, **kw)
        if d is not None:
            recs.append(loop_record(case, d))
    return recs


def loop_record(case: str, d: dict) -> dict:
    """The report record of one cached Loop result ``d`` (``loop_result``)."""
    note = (
        f"|c| {d.get('constraint_residual', float('nan')):.1e}, "
        f"{d.get('iterations')} L-BFGS its, {d.get('seconds', 0):.0f} s"
    )
    if d.get("mu_c"):
        note += f", mu_c {d['mu_c']:g}, container term {d.get('container', float('nan')):.2e}"
    return record(
        case,
        "loop",
        f"k{d['k']}",
        d["e_b"],
        n_points=d["n_control"],
        branch_reached=d.get("shape", "") if case.startswith("free_") else "",
        converged=bool(d["converged"]),
        note=note,
    )


# ---------------------------------------------------------------- axisymmetric


def _stored_axisym() -> list[dict]:
    """The records of validation/axisym/results.json, [] if it is missing."""
    if not os.path.exists(AXISYM_JSON):
        return []
    with open(AXISYM_JSON) as f:
        return json.load(f)["records"]


def axisym_free(
    nu: float, branch: str, stored=None, n_modes: int = 48, compute: bool = True
) -> dict | None:
    """The axisymmetric free vesicle of ``branch`` at ν (stored, or by continuation from 0.99)."""
    stored = _stored_axisym() if stored is None else stored
    hits = [r for r in stored if r["case"] == f"free-{branch}" and abs(r["nu"] - nu) < 1e-9]
    src = "axisym/results.json"
    if hits:
        rec = max(hits, key=lambda r: r["resolution"])
    elif compute:
        from ..axisym import reference as axisym

        nus = list(np.arange(0.99, nu, -0.05)) + [nu]
        rec = axisym.free_branch(branch, nus, n_modes=n_modes)[-1][0]
        src = "computed"
    else:
        return None
    return record(
        free_case(nu, branch) + "",
        "axisym",
        rec["resolution"],
        rec["e_b"],
        branch_reached=branch,
        converged=bool(rec["converged"]),
        source=src,
    )


def axisym_confined(
    a: float, v: float, mu_c: float = MU_C, stored=None, ladder=(32, 48), compute: bool = True
) -> dict | None:
    """The axisymmetric confined shape (one invagination) at (a, v, μ_c), finest stored N."""
    stored = _stored_axisym() if stored is None else stored
    name = f"confined(a={a:g},v={v:g},mu_c={mu_c:g})"
    hits = sorted((r for r in stored if r["case"] == name), key=lambda r: r["resolution"])
    src = "axisym/results.json"
    if not hits:
        if not compute:
            return None
        from ..axisym import reference as axisym

        hits = [r for r, _ in axisym.solve_confined(a, v, mu_c, ladder=ladder)]
        src = "computed"
    fine = hits[-1]
    err = abs(fine["e_b"] - hits[-2]["e_b"]) if len(hits) > 1 else ""
    return record(
        confined_case(a, v),
        "axisym",
        fine["resolution"],
        fine["e_b"],
        converged=bool(fine["converged"]),
        error_bar=err,
        source=src,
        note=f"mu_c {mu_c:g}",
        **{k: fine[k] for k in MEASURES},
    )


# ---------------------------------------------------------------- writing


def _fmt(x, nd=6):
    """``x`` with ``nd`` decimals, '—' when it is not a finite number."""
    x = _num(x)
    return "—" if not math.isfinite(x) else f"{x:.{nd}f}"


def _pm(x):
    """' ± x' (one digit) of an error bar, '' when there is none."""
    x = _num(x)
    return "" if not math.isfinite(x) else f" ± {abs(x):.0e}"


def _dev(x, nd=1):
    """A signed deviation in e-notation, '—' when there is none."""
    x = _num(x)
    return "—" if not math.isfinite(x) else f"{x:+.{nd}e}"


def write_csv(records: list[dict], path: str) -> None:
    """Write the records as CSV with the columns COLUMNS (nan as an empty cell)."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in records:
            w.writerow(
                {
                    k: ("" if isinstance(r.get(k), float) and math.isnan(r[k]) else r.get(k, ""))
                    for k in COLUMNS
                }
            )


def read_csv(path: str) -> list[dict]:
    """The records of a report CSV (every value a string, as written)."""
    with open(path) as f:
        return list(csv.DictReader(f))


def reference_for(r: dict, by_case: dict) -> dict | None:
    """The axisymmetric record a result is compared with: for free cases the branch it reached."""
    if r["case"].startswith("free_"):
        nu = r["case"].split("_nu")[1]
        br = r["branch_reached"] or r["case"].split("_")[1]
        cands = [q for q in by_case.get(f"free_{br}_nu{nu}", []) if q["method"] == "axisym"]
    else:
        cands = [q for q in by_case.get(r["case"], []) if q["method"] == "axisym"]
    return cands[0] if cands else None


def case_summary(case: str, recs: list[dict], by_case: dict) -> dict:
    """Best value per method, deviations from the axisymmetric reference, spread, verdict."""
    fem = sorted((r for r in recs if r["method"] == "fem"), key=lambda r: int(r["level"]))
    rich = [r for r in recs if r["method"] == "fem_richardson"]
    loop = [r for r in recs if r["method"] == "loop"]
    ax = [r for r in recs if r["method"] == "axisym"]
    start = case.split("_")[1] if case.startswith("free_") else ""
    best = {}
    if rich:
        best["fem_richardson"] = rich[0]
    valid_fem = [r for r in fem if r["converged"] in (True, "True")]
    if valid_fem:
        best["fem"] = valid_fem[-1]
    if loop:
        best["loop"] = loop[-1]
    if ax:
        best["axisym"] = ax[0]
    out = {"case": case, "fem": fem, "best": best, "dev": {}, "notes": []}
    for m, r in best.items():
        ref = reference_for(r, by_case)
        if ref is not None and m != "axisym":
            out["dev"][m] = _num(r["e_b"]) - _num(ref["e_b"])
            if r["branch_reached"] and start and r["branch_reached"] != start:
                out["notes"].append(
                    f"{m} reached the {r['branch_reached']} branch (compared with "
                    f"axisym {r['branch_reached']})"
                )
    same = [
        _num(r["e_b"])
        for m, r in best.items()
        if m != "fem" and (not start or (r["branch_reached"] or start) == start)
    ]
    out["spread"] = (max(same) - min(same)) if len(same) > 1 else float("nan")
    ok_f = abs(out["dev"].get("fem_richardson", np.nan)) <= TOL_FEM
    ok_l = abs(out["dev"].get("loop", np.nan)) <= TOL_LOOP
    out["verdict"] = (
        "FEM∞ "
        + ("ok" if ok_f else "—" if "fem_richardson" not in out["dev"] else "MISS")
        + ", Loop "
        + ("ok" if ok_l else "—" if "loop" not in out["dev"] else "MISS")
    )
    return out


def _other_refs(case: str, best: dict, by_case: dict) -> str:
    """'; prolate ref 1.18…' when a result of an oblate start reached the other branch."""
    if not case.startswith("free_"):
        return ""
    start, out = case.split("_")[1], ""
    for br in sorted({r["branch_reached"] for r in best.values() if r["branch_reached"]} - {start}):
        ref = reference_for({"case": case, "branch_reached": br}, by_case)
        if ref is not None:
            out += f"; {br} ref {_fmt(ref['e_b'], 7)}"
    return out


def write_md(records: list[dict], path: str, title: str = "Cross-method report") -> str:
    """Write report.md (per-case tables of e_b by method, notes, shape measures); its text."""
    by_case: dict[str, list[dict]] = {}
    for r in records:
        by_case.setdefault(r["case"], []).append(r)
    levels = sorted({int(r["level"]) for r in records if r["method"] == "fem"})
    lines = [
        f"# {title}",
        "",
        "e_b = E/8π (bending only). Deviations are from the axisymmetric reference of the branch "
        "each result reached; "
        f"targets |FEM∞ − axisym| ≤ {TOL_FEM:g}, |Loop − axisym| ≤ {TOL_LOOP:g}. "
        "Error bars: FEM∞ |e_∞ − e_finest| (Richardson difference), axisym |e(N) − e(N_prev)|. "
        "Spread: max − min over FEM∞, Loop and axisym values on the start branch.",
        "",
    ]
    for kind, label in (
        ("free_", "Free vesicles (a = 1, v = ν)"),
        ("confined_", f"Confined, Table 1 cases (μ_c = {MU_C:g})"),
    ):
        # references alone: no row
        cases = [
            c
            for c in by_case
            if c.startswith(kind) and any(r["method"] != "axisym" for r in by_case[c])
        ]
        if not cases:
            continue
        lines += [
            f"## {label}",
            "",
            "| case | "
            + " | ".join(f"FEM L{L}" for L in levels)
            + " | FEM∞ (±) | Loop (N) | axisym (±) | FEM∞ − ax | Loop − ax | spread | verdict |",
            "|" + "---|" * (len(levels) + 8),
        ]
        notes = []
        for c in cases:
            s = case_summary(c, by_case[c], by_case)
            fem = {int(r["level"]): r for r in s["fem"]}
            cells = []
            for L in levels:
                r = fem.get(L)
                if r is None:
                    cells.append("—")
                    continue
                t = _fmt(r["e_b"])
                if r["converged"] not in (True, "True"):
                    t += " (invalid)"
                elif (
                    r["branch_reached"]
                    and c.startswith("free_")
                    and r["branch_reached"] != c.split("_")[1]
                ):
                    t += f" ({r['branch_reached']})"
                cells.append(t)
            b = s["best"]
            fr, lp, ax = b.get("fem_richardson"), b.get("loop"), b.get("axisym")
            fr_cell = _fmt(fr["e_b"]) + _pm(fr["error_bar"]) if fr else "—"
            lp_cell = "—"
            if lp:
                other = lp["branch_reached"] and lp["branch_reached"] != c.split("_")[1]
                lp_cell = f"{_fmt(lp['e_b'])} ({lp['n_points']}"
                lp_cell += (", " + lp["branch_reached"] if other else "") + ")"
            ax_cell = "—"
            if ax:
                ax_cell = _fmt(ax["e_b"], 7) + _pm(ax["error_bar"]) + _other_refs(c, b, by_case)
            spread = _fmt(s["spread"], 6) if math.isfinite(s["spread"]) else "—"
            lines.append(
                f"| {c} | "
                + " | ".join(cells)
                + f" | {fr_cell} | {lp_cell} | {ax_cell}"
                + f" | {_dev(s['dev'].get('fem_richardson'))} | {_dev(s['dev'].get('loop'))}"
                + f" | {spread} | {s['verdict']} |"
            )
            notes += [f"* {c}: {n}" for n in s["notes"]]
            notes += [
                f"* {c} FEM L{r['level']}: {r['note']}"
                for r in s["fem"]
                if str(r["note"]).startswith("INVALID")
            ]
            if fr and "observed order" in str(fr["note"]):
                notes.append(f"* {c} FEM∞: {fr['note']}")
            loops = [r for r in by_case[c] if r["method"] == "loop"]
            if len(loops) > 1 and ax:
                notes.append(
                    f"* {c} Loop − axisym by net: "
                    + ", ".join(
                        f"{r['n_points']} points {_num(r['e_b']) - _num(ax['e_b']):+.2e}"
                        for r in loops
                    )
                )
            errs = [
                (int(r["level"]), _num(r["e_b"]) - _num(ref["e_b"]))
                for r in s["fem"]
                if r["converged"] in (True, "True")
                and (ref := reference_for(r, by_case)) is not None
            ]
            if len(errs) >= 2:
                ratios = [
                    e0 / e1
                    for (l0, e0), (l1, e1) in zip(errs, errs[1:], strict=False)
                    if l1 == l0 + 1 and e1 != 0
                ]
                notes.append(
                    f"* {c} FEM − axisym per level: "
                    + ", ".join(f"L{L} {e:+.2e}" for L, e in errs)
                    + (
                        " (ratios " + ", ".join(f"{q:.2f}" for q in ratios) + "; 4 = order 2)"
                        if ratios
                        else ""
                    )
                )
        lines += [""] + notes + ([""] if notes else [])
        if kind == "confined_":
            lines += [
                "Shape measures (finest valid FEM level, FEM∞ where two levels are valid, axisym):",
                "",
                "| case | method | " + " | ".join(MEASURES) + " |",
                "|" + "---|" * (2 + len(MEASURES)),
            ]
            for c in cases:
                s = case_summary(c, by_case[c], by_case)
                for m in ("fem", "fem_richardson", "loop", "axisym"):
                    r = s["best"].get(m)
                    if r is not None and r[MEASURES[0]] not in ("", None):
                        lines.append(
                            f"| {c} | {m} {r['level']} | "
                            + " | ".join(_fmt(r[k], 3) for k in MEASURES)
                            + " |"
                        )
            lines.append("")
    text = "\n".join(lines) + "\n"
    with open(path, "w") as f:
        f.write(text)
    return text


def plot_energy_error(records: list[dict], path: str) -> None:
    """|e_b(FEM, L) − e_b(axisym)| against h, one line per case, with a slope-2 guide."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_case: dict[str, list[dict]] = {}
    for r in records:
        by_case.setdefault(r["case"], []).append(r)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    hs_all, es_all = [], []
    colours = plt.cm.tab20(np.linspace(0, 1, 20))
    for i, (c, recs) in enumerate(by_case.items()):
        pts = []
        for r in sorted((q for q in recs if q["method"] == "fem"), key=lambda q: int(q["level"])):
            ref = reference_for(r, by_case)
            if ref is None:
                continue
            err = abs(_num(r["e_b"]) - _num(ref["e_b"]))
            if err > 0 and math.isfinite(err):
                pts.append((_num(r["h"]), err, r["converged"] in (True, "True")))
        if not pts:
            continue
        h, e, ok = map(np.array, zip(*pts, strict=True))
        style = "-" if c.startswith("free_") else "--"
        (line,) = ax.loglog(
            h, e, style, marker="o", label=c, lw=1, color=colours[(2 * i) % 20 + (2 * i) // 20 % 2]
        )
        if (~ok).any():
            ax.loglog(h[~ok], e[~ok], "x", color=line.get_color(), ms=9)
        hs_all += list(h)
        es_all += list(e)
    if hs_all:
        h0 = np.array([min(hs_all), max(hs_all)])
        e0 = np.exp(np.median(np.log(es_all))) * (h0 / np.exp(np.mean(np.log(h0)))) ** 2
        ax.loglog(h0, e0, "k:", lw=2, label="slope 2")
    ax.set_xlabel("mesh size h")
    ax.set_ylabel("|e_b(FEM) − e_b(axisym)|")
    ax.set_title("FEM energy error vs the axisymmetric reference (x: invalid run)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------- driver


def build(
    out: str,
    *,
    quick: bool = False,
    fem_free_dirs=(),
    free_levels=(3, 4, 5),
    confined_levels=(3, 4),
    optional_levels=(),
    reuse_confined=None,
    nus=FREE_NUS,
    branches=BRANCHES,
    confined=TABLE1,
    loop_k: int = 6,
    loop_confined=((1.2, 0.8),),
    run: bool = True,
    loop_kw=None,
) -> list[dict]:
    """Run (or read) every case with every method and return the records."""
    os.makedirs(out, exist_ok=True)
    stored = [] if quick else _stored_axisym()  # --quick exercises the axisym solver itself
    loop_kw = dict(depth=6, max_outer=20) if loop_kw is None else loop_kw
    records = []
    for branch in branches:
        for nu in nus:
            case = free_case(nu, branch)
            fem = [
                r
                for L in free_levels
                if (
                    r := fem_free(
                        nu, branch, L, os.path.join(out, "fem_free"), list(fem_free_dirs), run
                    )
                )
                is not None
            ]
            records += fem
            if (e := extrapolate(fem)) is not None:
                records.append(e)
            if loop_k:
                records += loop_records(case, os.path.join(out, "loop"), loop_k, run, **loop_kw)
    # axisymmetric references for both branches of every ν (a result may reach the other branch)
    for nu in nus:
        for branch in BRANCHES:
            if (r := axisym_free(nu, branch, stored, n_modes=16 if quick else 48)) is not None:
                records.append(r)
    reuse_confined = reuse_confined or {}
    for a, v in confined:
        fem = [
            r
            for L in sorted(set(confined_levels) | set(optional_levels))
            if (
                r := fem_confined(
                    a,
                    v,
                    L,
                    os.path.join(out, f"fem_confined_L{L}"),
                    reuse_confined,
                    run and L not in optional_levels,
                )
            )
            is not None
        ]
        records += fem
        if (e := extrapolate(fem)) is not None:
            records.append(e)
        if loop_k and (a, v) in loop_confined:
            records += loop_records(
                confined_case(a, v), os.path.join(out, "loop"), loop_k, run, mu=MU_C, **loop_kw
            )
        if (r := axisym_confined(a, v, MU_C, stored)) is not None:
            records.append(r)
    return records


def main(
    argv=None,
    prog: str = "python -m validation report",
    parser_class: type[argparse.ArgumentParser] = argparse.ArgumentParser,
) -> int:
    """``python -m validation report``: build the records, write report.csv, .md and the figure.

    ``fenics-membrane validate report`` passes its own ``prog`` and one-line-error parser class.
    """
    ap = parser_class(prog=prog, description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument(
        "--quick",
        action="store_true",
        help="one free case (prolate ν = 0.9) at FEM levels 2-3, a tiny Loop net, N = 16 axisym",
    )
    ap.add_argument(
        "--fem-free-dir",
        action="append",
        default=None,
        help="finished fem_study run directories to reuse (default results/fem_free)",
    )
    ap.add_argument("--free-levels", type=int, nargs="+", default=[3, 4, 5])
    ap.add_argument("--confined-levels", type=int, nargs="+", default=[3, 4])
    ap.add_argument(
        "--optional-levels",
        type=int,
        nargs="+",
        default=[5],
        help="confined levels read where a finished run exists, never computed (default 5)",
    )
    ap.add_argument(
        "--reuse-confined",
        action="append",
        default=[],
        metavar="LEVEL=DIR",
        help="Table 1 run directories (a1.2_v0.8/summary.json …) to reuse at LEVEL",
    )
    ap.add_argument(
        "--loop-k",
        type=int,
        default=6,
        help="geodesic net size (10k²+2 control points); 0: no Loop",
    )
    ap.add_argument(
        "--accuracy",
        action="store_true",
        help="add the section of uniform (levels 3-4) and adapted meshes with true error and "
        "estimate per case (compare/accuracy.py; exit status 1 if an estimate is dishonest)",
    )
    ap.add_argument(
        "--accuracy-only",
        action="store_true",
        help="only that section (report.md, accuracy.csv, accuracy.json), no other methods",
    )
    ap.add_argument(
        "--accuracy-level5",
        action="store_true",
        help="uniform level 5 in that section too (≈ 2-4 min per confined case)",
    )
    ap.add_argument(
        "--accuracy-cases",
        nargs="+",
        default=None,
        metavar="CASE",
        help="cases of that section: free or a,v (default: free and the six Table 1 cases)",
    )
    ap.add_argument("--no-confined", action="store_true")
    ap.add_argument("--no-run", action="store_true", help="only read finished runs and caches")
    ap.add_argument("-v", "--verbose", action="store_true")
    a = ap.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if a.verbose else logging.WARNING, format="%(asctime)s %(message)s"
    )
    t0 = time.perf_counter()
    if a.accuracy or a.accuracy_only:
        status = accuracy_section(a, t0)
        if a.accuracy_only:
            return status
    else:
        status = 0
    reuse = {int(s.split("=", 1)[0]): s.split("=", 1)[1] for s in a.reuse_confined}
    if a.quick:
        recs = build(
            a.out,
            quick=True,
            fem_free_dirs=a.fem_free_dir or [],
            free_levels=(2, 3),
            nus=(0.9,),
            branches=("prolate",),
            confined=(),
            loop_k=3,
            loop_kw=dict(depth=3, max_outer=3, max_inner=150, etol=1e-4),
            run=not a.no_run,
        )
    else:
        recs = build(
            a.out,
            fem_free_dirs=a.fem_free_dir or ["results/fem_free"],
            free_levels=a.free_levels,
            confined_levels=a.confined_levels,
            optional_levels=a.optional_levels,
            reuse_confined=reuse,
            confined=() if a.no_confined else TABLE1,
            loop_k=a.loop_k,
            run=not a.no_run,
        )
    write_csv(recs, os.path.join(a.out, "report.csv"))
    text = write_md(recs, os.path.join(a.out, "report.md"))
    if a.accuracy:
        text += "\n" + _append_accuracy(a.out)
    plot_energy_error(recs, os.path.join(a.out, "energy_error.png"))
    print(text)
    print(
        f"wrote {a.out}/report.csv, report.md, energy_error.png in {time.perf_counter() - t0:.0f} s"
    )
    return status


def accuracy_section(a: argparse.Namespace, t0: float) -> int:
    """Run (or read) the uniform/adapted section into ``a.out``; 1 if an estimate is dishonest.

    Writes accuracy.csv, accuracy.json, accuracy.md, accuracy_error.png (``error_figure``) and,
    with ``--accuracy-only``, report.md.
    """
    from . import accuracy

    meshes = accuracy.UNIFORM + ([accuracy.LEVEL5] if a.accuracy_level5 else [])
    rows = accuracy.build(
        os.path.join(a.out, "accuracy_runs"),
        cases=a.accuracy_cases or accuracy.CASES,
        meshes=meshes + accuracy.ADAPTIVE,
        run=not a.no_run,
    )
    accuracy.write(rows, a.out)
    if rows:
        from .error_figure import plot

        plot(rows, os.path.join(a.out, "accuracy_error.png"))
    text = accuracy.section(rows)
    with open(os.path.join(a.out, "accuracy.md"), "w") as f:
        f.write(text)
    if a.accuracy_only:
        with open(os.path.join(a.out, "report.md"), "w") as f:
            f.write("# Cross-method report\n\n" + text)
        print(text)
        print(
            f"wrote {a.out}/accuracy.csv, accuracy.json, accuracy_error.png, report.md in "
            f"{time.perf_counter() - t0:.0f} s"
        )
    return 0 if accuracy.all_honest(rows) else 1


def _append_accuracy(out: str) -> str:
    """Append accuracy.md to report.md; the appended text."""
    with open(os.path.join(out, "accuracy.md")) as f:
        text = f.read()
    with open(os.path.join(out, "report.md"), "a") as f:
        f.write("\n" + text)
    return text
