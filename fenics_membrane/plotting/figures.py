"""The paper's 2D figures from a run directory (matplotlib only; never imports dolfinx).

A run directory holds ``shape.vtu`` (point data ``energy_density`` = 2H², ``mean_curvature`` H,
``normal``) and ``summary.json`` (``measurements`` L1..h3, ``shape_analysis.axis`` and
``shape_analysis.profile``, the details of the measured vertical slice).

* ``slice_energy_figure``: the vertical slice through the symmetry axis (azimuth 0 of
  ``analysis.vertical_profile``, coordinates (r, z) with z along the axis, the mouth on top),
  each segment coloured by 2H² linearly interpolated from the triangle vertices along the cut
  edges, the container circle, and the measures L1..h3 drawn where they were taken (Fig. 1b).
* ``slice_curvature_figure``: H along the same slice against arc length s/(2π), s = 0 at the
  bottom of the slice, running counter-clockwise (up the right side, down the neck, round the
  tip, up and down the left side) (Fig. 2 inset). Sign: the tool's H = −κ⃗·ω/2 with ω the
  outward normal, +1 on the unit sphere (so + on the container, − on the invagination); the
  paper's inset has the opposite sign.
(The phase-diagram figure, Fig. 2, is ``studies.phase_figure.phase_figure``.)
The 3D picture is ``plotting.render.render_shape`` (container as a wireframe), in a subprocess.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..analysis.error_estimate import plus_minus
from ..analysis.measures import slice_frame, symmetry_axis
from ..errors import InputError
from ..geometry.curvature import signed_area
from ..geometry.slice import slice_plane
from ..io import load_run
from ..summary import Summary

__all__ = ["load_run", "slice_with_data", "slice_energy_figure", "slice_curvature_figure"]


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (figures are only written to files)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _profile(summary: Mapping) -> dict:
    """The measured slice's details (``shape_analysis.profile``) of a summary, {} if none."""
    return (Summary.from_json(summary).shape.shape_analysis or {}).get("profile") or {}


def slice_with_data(
    run: dict,
    names=("energy_density", "mean_curvature"),
    azimuth: float = 0.0,
    center=(0.0, 0.0, 0.0),
) -> tuple[np.ndarray, dict]:
    """The longest loop of the vertical slice and the point data interpolated along it.

    Returns (rz (M,2), data): the loop as (r, z) in the container radius, counter-clockwise, and
    each of ``names`` linearly interpolated along the cut edges, {name: (M,)}. Point data ride
    along as extra coordinates of ``slice.slice_plane`` (the plane normal has no component along
    them), scaled down so that they do not change which loop is longest.
    """
    x, cells, pd = run["x"], run["cells"], run["point_data"]
    axis = (Summary.from_json(run["summary"]).shape.shape_analysis or {}).get("axis")
    if axis is None:
        axis, _ = symmetry_axis(x, cells, center)
    c0 = np.asarray(center, float)
    e, u, w = slice_frame(axis, azimuth)
    names = [n for n in names if n in pd]
    eps = 1e-9
    extra = [pd[n].reshape(len(x), -1)[:, 0] * eps for n in names]
    X = np.column_stack([x] + extra) if extra else x
    pad = np.zeros(len(names))
    loops = slice_plane(X, cells, np.concatenate([c0, pad]), np.concatenate([w, pad]))
    if not loops:
        raise InputError("the vertical slice misses the surface")
    P = loops[0]
    rz = np.column_stack([(P[:, :3] - c0) @ u, (P[:, :3] - c0) @ e])
    data = {n: P[:, 3 + i] / eps for i, n in enumerate(names)}
    if signed_area(rz) < 0:
        rz = rz[::-1]
        data = {n: d[::-1] for n, d in data.items()}
    return rz, data


def _draw_measures(ax, summary: Mapping, radius):
    meas = Summary.from_json(summary).shape.measurements or {}
    det = _profile(summary)
    if not det.get("z_uppermost"):
        return
    (rp, rm), (zp, zm) = det["r_uppermost"], det["z_uppermost"]
    kw = dict(color="crimson", lw=1.0)
    txt = dict(color="crimson", fontsize=8)
    fmt = lambda k: f"{k}={meas[k]:.2f}" if meas.get(k) is not None else f"{k}=—"
    ax.plot([rp, rm], [zp, zm], "o", color="crimson", ms=3)
    ax.annotate(
        "",
        (rp, max(zp, zm) + 0.06),
        (rm, max(zp, zm) + 0.06),
        arrowprops=dict(arrowstyle="<->", **kw),
    )
    ax.text(0.5 * (rp + rm), max(zp, zm) + 0.08, fmt("L1"), ha="center", va="bottom", **txt)
    rc = 0.5 * (rp + rm)
    for key, zkey in (("L2", "z_neck"), ("L3", "z_broadest")):
        if meas.get(key) is not None and det.get(zkey) is not None:
            half = 0.5 * meas[key]
            ax.annotate(
                "",
                (rc - half, det[zkey]),
                (rc + half, det[zkey]),
                arrowprops=dict(arrowstyle="<->", **kw),
            )
            ax.text(rc, det[zkey] + 0.015, fmt(key), ha="center", va="bottom", **txt)
    if abs(rp) < radius:
        zw = np.sqrt(radius**2 - rp**2)
        ax.annotate("", (rp + 0.04, zp), (rp + 0.04, zw), arrowprops=dict(arrowstyle="<->", **kw))
        ax.text(rp + 0.07, 0.5 * (zp + zw), fmt("h1"), va="center", **txt)
    zi = [z for z in det.get("z_inflection") or [] if z is not None]
    if zi:
        zinf, ztip = float(np.mean(zi)), det["z_tip"]
        xl = rm - 0.12
        ax.annotate("", (xl, zm), (xl, zinf), arrowprops=dict(arrowstyle="<->", **kw))
        ax.text(xl - 0.03, 0.5 * (zm + zinf), fmt("h2"), ha="right", va="center", **txt)
        ax.annotate("", (xl, zinf), (xl, ztip), arrowprops=dict(arrowstyle="<->", **kw))
        ax.text(xl - 0.03, 0.5 * (zinf + ztip), fmt("h3"), ha="right", va="center", **txt)
        ax.axhline(zinf, color="crimson", lw=0.5, ls=":")
        ax.axhline(ztip, color="crimson", lw=0.5, ls=":")


def _target(s: Mapping, name: str) -> float | None:
    """The target ``name`` (a or v) of a summary, else its final value, else 0; None if null.

    A null target (``v_target`` of a run with ``--volume free``) is not held, so it is not shown.
    """
    if f"{name}_target" in s:
        return s[f"{name}_target"]
    return s.get(name, 0)


def run_title(summary: Mapping) -> str:
    """'a=… v=…  e_b=…' of a summary (a summary.json dict or a Summary), and why it is invalid.

    e_b ± e_b_error where the run estimated its error bar (``plus_minus``), else 3 decimals. A
    quantity whose target is null (the volume of an area-only run) is left out.
    """
    s = summary
    if not s:
        return ""
    held = {n: _target(s, n) for n in ("a", "v")}
    t = " ".join(f"{n}={x:g}" for n, x in held.items() if x is not None)
    err = s.get("e_b_error")
    if isinstance(s.get("e_b"), (int, float)) and isinstance(err, (int, float)):
        t += f"  e_b={plus_minus(s['e_b'], err)}"
    elif isinstance(s.get("e_b"), (int, float)):
        t += f"  e_b={s['e_b']:.3f}"
    if not s.get("valid", True):
        t += (
            "  (INVALID: "
            + ("not converged" if not s.get("converged") else "")
            + (f" {s.get('self_intersections')} self-int." if s.get("self_intersections") else "")
            + ")"
        )
    return t


def slice_energy_figure(
    run_dir: str, png: str, container_radius: float = 1.0, annotate: bool = True
) -> str:
    """Vertical slice coloured by 2H² with the container circle and the measures L1..h3."""
    from matplotlib.collections import LineCollection

    plt = pyplot()
    run = load_run(run_dir)
    rz, data = slice_with_data(run)
    ed = data.get("energy_density")
    seg = list(np.stack([rz, np.roll(rz, -1, axis=0)], axis=1))  # (N, 2, 2) as N segments
    fig, ax = plt.subplots(figsize=(5.6, 5.2))
    th = np.linspace(0, 2 * np.pi, 361)
    ax.plot(
        container_radius * np.cos(th),
        container_radius * np.sin(th),
        color="0.6",
        lw=0.8,
        ls="--",
        label="container",
    )
    if ed is not None:
        vals = 0.5 * (ed + np.roll(ed, -1))
        vmax = float(np.percentile(ed, 98)) or 1.0
        lc = LineCollection(seg, array=vals, cmap="viridis", linewidths=3, clim=(0, vmax))
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, shrink=0.8, label="bending energy density 2H²")
    else:
        ax.add_collection(LineCollection(seg, colors="k", linewidths=2))
    ax.axvline(0, color="0.85", lw=0.5)
    if annotate:
        _draw_measures(ax, run["summary"], container_radius)
    lim = 1.15 * max(container_radius, np.abs(rz).max())
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("r (in the slice plane)")
    ax.set_ylabel("z (along the symmetry axis)")
    ax.set_title(run_title(run["summary"]), fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=130)
    plt.close(fig)
    return png


def slice_curvature_figure(run_dir: str, png: str) -> str:
    """Mean curvature H (vertex values interpolated along the slice) against s/(2π)."""
    plt = pyplot()
    run = load_run(run_dir)
    rz, data = slice_with_data(run)
    if "mean_curvature" not in data:
        raise InputError(f"{run_dir}/shape.vtu has no mean_curvature point data")
    H = data["mean_curvature"]
    # start at the bottom point of the slice (max distance from the mouth, on the axis side)
    k0 = int(np.argmin(rz[:, 1] + 1e-3 * np.abs(rz[:, 0])))
    rz, H = np.roll(rz, -k0, axis=0), np.roll(H, -k0)
    closed = np.vstack([rz, rz[:1]])
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    Hc = np.concatenate([H, H[:1]])
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    ax.plot(s / (2 * np.pi), Hc, color="k", lw=1.2)
    ax.axhline(0, color="0.7", lw=0.6)
    det = _profile(run["summary"])
    if det.get("z_uppermost"):
        for rr, zz, lab in (
            (det["r_uppermost"][0], det["z_uppermost"][0], "P+"),
            (det["r_uppermost"][1], det["z_uppermost"][1], "P−"),
        ):
            k = int(np.argmin(np.hypot(closed[:, 0] - rr, closed[:, 1] - zz)))
            ax.axvline(s[k] / (2 * np.pi), color="crimson", lw=0.6, ls=":")
            ax.text(
                s[k] / (2 * np.pi),
                ax.get_ylim()[1],
                lab,
                color="crimson",
                fontsize=8,
                ha="center",
                va="top",
            )
    ax.set_xlabel("scaled arc length s/(2π)  (s = 0 at the bottom, counter-clockwise)")
    ax.set_ylabel("mean curvature H")
    ax.set_title(
        run_title(run["summary"]) + "   (H = +1 on the unit sphere; paper: −H)", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(png, dpi=130)
    plt.close(fig)
    return png


# Grey levels of the shape classes (analysis.classify) for figures that colour points by class.
CLASS_COLOURS = {
    "axisymmetric": "black",
    "ellipsoid-like": "0.35",
    "ellipsoid": "0.35",
    "stomatocyte-like": "0.65",
    "stomatocyte": "0.65",
    "unknown": "tab:blue",
}
