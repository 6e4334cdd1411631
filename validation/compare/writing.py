"""Writing the cross-method report: report.csv, report.md and the energy-error figure.

``case_summary`` compares each method's best value of a case with the axisymmetric reference of
the branch it reached; ``write_md`` tabulates it against the targets ``TOL_FEM``, ``TOL_LOOP``.
"""

from __future__ import annotations

import csv
import math

import numpy as np

from .records import COLUMNS, MEASURES, MU_C, to_float

TOL_FEM, TOL_LOOP = 1e-3, 1e-2


def _fmt(x, nd=6):
    """``x`` with ``nd`` decimals, '—' when it is not a finite number."""
    x = to_float(x)
    return "—" if not math.isfinite(x) else f"{x:.{nd}f}"


def _pm(x):
    """' ± x' (one digit) of an error bar, '' when there is none."""
    x = to_float(x)
    return "" if not math.isfinite(x) else f" ± {abs(x):.0e}"


def _dev(x, nd=1):
    """A signed deviation in e-notation, '—' when there is none."""
    x = to_float(x)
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
            out["dev"][m] = to_float(r["e_b"]) - to_float(ref["e_b"])
            if r["branch_reached"] and start and r["branch_reached"] != start:
                out["notes"].append(
                    f"{m} reached the {r['branch_reached']} branch (compared with "
                    f"axisym {r['branch_reached']})"
                )
    same = [
        to_float(r["e_b"])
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


def group_by_case(records: list[dict]) -> dict[str, list[dict]]:
    """{case: its records, in the order given}."""
    by_case: dict[str, list[dict]] = {}
    for r in records:
        by_case.setdefault(r["case"], []).append(r)
    return by_case


def write_md(records: list[dict], path: str, title: str = "Cross-method report") -> str:
    """Write report.md (per-case tables of e_b by method, notes, shape measures); its text."""
    by_case = group_by_case(records)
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
        if cases:
            lines += _section_lines(kind, label, cases, by_case, levels)
    text = "\n".join(lines) + "\n"
    with open(path, "w") as f:
        f.write(text)
    return text


def _section_lines(kind: str, label: str, cases: list[str], by_case: dict, levels: list) -> list:
    """One section of report.md: the table of ``cases``, their notes, (confined) shape measures."""
    lines = [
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
        lines.append(_case_line(c, s, levels, by_case))
        notes += _case_notes(c, s, by_case)
    lines += [""] + notes + ([""] if notes else [])
    if kind == "confined_":
        lines += _measure_lines(cases, by_case)
    return lines


def _level_cell(case: str, r: dict | None) -> str:
    """The FEM e_b of one level, '(invalid)' or the other branch it reached after it; '—': none."""
    if r is None:
        return "—"
    t = _fmt(r["e_b"])
    if r["converged"] not in (True, "True"):
        t += " (invalid)"
    elif (
        r["branch_reached"]
        and case.startswith("free_")
        and r["branch_reached"] != case.split("_")[1]
    ):
        t += f" ({r['branch_reached']})"
    return t


def _case_line(c: str, s: dict, levels: list, by_case: dict) -> str:
    """The table line of case ``c`` (``s``: its ``case_summary``)."""
    fem = {int(r["level"]): r for r in s["fem"]}
    cells = [_level_cell(c, fem.get(L)) for L in levels]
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
    return (
        f"| {c} | "
        + " | ".join(cells)
        + f" | {fr_cell} | {lp_cell} | {ax_cell}"
        + f" | {_dev(s['dev'].get('fem_richardson'))} | {_dev(s['dev'].get('loop'))}"
        + f" | {spread} | {s['verdict']} |"
    )


def _case_notes(c: str, s: dict, by_case: dict) -> list[str]:
    """The notes under the table of case ``c``: branches, invalid runs, orders, errors by mesh."""
    fr, ax = s["best"].get("fem_richardson"), s["best"].get("axisym")
    notes = [f"* {c}: {n}" for n in s["notes"]]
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
                f"{r['n_points']} points {to_float(r['e_b']) - to_float(ax['e_b']):+.2e}"
                for r in loops
            )
        )
    return notes + _fem_error_notes(c, s, by_case)


def _fem_error_notes(c: str, s: dict, by_case: dict) -> list[str]:
    """'FEM − axisym per level' of case ``c`` with the ratios of consecutive levels (4: order 2)."""
    errs = [
        (int(r["level"]), to_float(r["e_b"]) - to_float(ref["e_b"]))
        for r in s["fem"]
        if r["converged"] in (True, "True") and (ref := reference_for(r, by_case)) is not None
    ]
    if len(errs) < 2:
        return []
    ratios = [
        e0 / e1
        for (l0, e0), (l1, e1) in zip(errs, errs[1:], strict=False)
        if l1 == l0 + 1 and e1 != 0
    ]
    return [
        f"* {c} FEM − axisym per level: "
        + ", ".join(f"L{L} {e:+.2e}" for L, e in errs)
        + (" (ratios " + ", ".join(f"{q:.2f}" for q in ratios) + "; 4 = order 2)" if ratios else "")
    ]


def _measure_lines(cases: list[str], by_case: dict) -> list[str]:
    """The table of shape measures of the confined ``cases`` (best record per method)."""
    lines = [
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
    return lines


def plot_energy_error(records: list[dict], path: str) -> None:
    """|e_b(FEM, L) − e_b(axisym)| against h, one line per case, with a slope-2 guide."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_case = group_by_case(records)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    hs_all, es_all = [], []
    colours = plt.cm.tab20(np.linspace(0, 1, 20))
    for i, (c, recs) in enumerate(by_case.items()):
        pts = []
        for r in sorted((q for q in recs if q["method"] == "fem"), key=lambda q: int(q["level"])):
            ref = reference_for(r, by_case)
            if ref is None:
                continue
            err = abs(to_float(r["e_b"]) - to_float(ref["e_b"]))
            if err > 0 and math.isfinite(err):
                pts.append((to_float(r["h"]), err, r["converged"] in (True, "True")))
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
