"""The axisymmetric reference's records of the cross-method report.

Read from ``validation/axisym/results.json`` when it holds the case, else computed
(``axisym.free_branch``, ``axisym.solve_confined``).
"""

from __future__ import annotations

import json
import os

import numpy as np

from .records import MEASURES, MU_C, confined_case, free_case, record

HERE = os.path.dirname(os.path.abspath(__file__))
AXISYM_JSON = os.path.join(os.path.dirname(HERE), "axisym", "results.json")


def stored_axisym() -> list[dict]:
    """The records of validation/axisym/results.json, [] if it is missing."""
    if not os.path.exists(AXISYM_JSON):
        return []
    with open(AXISYM_JSON) as f:
        return json.load(f)["records"]


def axisym_free(
    nu: float, branch: str, stored=None, n_modes: int = 48, compute: bool = True
) -> dict | None:
    """The axisymmetric free vesicle of ``branch`` at ν (stored, or by continuation from 0.99)."""
    stored = stored_axisym() if stored is None else stored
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
    stored = stored_axisym() if stored is None else stored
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
