"""The phase-diagram figure (paper Fig. 2): each state's vertical slice drawn at its (a, v).

A non-axisymmetric state is cut by the plane through the axis perpendicular to its slit-like neck
(``slit_azimuth``); a state that is not a result is drawn red and dashed, a failed run is a cross.
"""

from __future__ import annotations

import logging
import os

from ..errors import InputError
from ..summary import Summary

log = logging.getLogger(__name__)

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
            label=f"v = 1 − {nu:g}(a−1)$^{{3/2}}$",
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
