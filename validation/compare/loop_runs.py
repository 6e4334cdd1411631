"""The Loop reference's records of the cross-method report: cached ``loop.relax`` runs.

Each run is cached as ``<case>_k<k>.json`` (with the control net in ``.npz``); every cached net of
a case becomes a record.
"""

from __future__ import annotations

import json
import logging
import os

import numpy as np

from .records import MU_C, record

log = logging.getLogger(__name__)


def principal_shape(x: np.ndarray) -> tuple[str, float]:
    """('prolate' | 'oblate', long/short axis ratio) from the principal extents (as fem_study)."""
    x = np.asarray(x, float)
    x = x - x.mean(0)
    e = np.sqrt(np.linalg.eigvalsh(x.T @ x / len(x)))
    return ("prolate" if e[1] / e[0] < e[2] / e[1] else "oblate"), float(e[2] / e[0])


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
