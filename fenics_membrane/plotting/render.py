"""Off-screen pictures of a shape, rendered with pyvista in a separate process.

VTK crashes when it renders in a process that imported dolfinx first (``std::bad_alloc``), so
pictures are made by ``python -m fenics_membrane.plotting.render VTU PNG RADIUS TITLE [VIEW]``
reading a ``.vtu`` file; ``render_shape`` starts that process. This module never imports dolfinx
(pyvista only inside the subprocess's functions). Why and the evidence:
docs/design/layout.md#pictures-in-a-subprocess.

Views (``VIEWS``):

* ``cutaway`` (default): the camera is set from the shape's symmetry axis ê (``view_frame``).
  Left, the shape cut open by the half-space through ê (the outer sheet's near half removed, the
  cut face towards the camera, mouth on top, seen from 20° above the cut plane), with the
  container's back half as a wireframe and its circle in the cut plane; right, the whole shape
  seen from the mouth's side, 40° off ê, so that the invagination's opening shows (as the paper's
  Fig. 1a and 3a, b).
* ``xyz``: the fixed-axes view of earlier versions (left the whole shape, right the cut y = 0,
  both seen from −y).
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys

import numpy as np

log = logging.getLogger(__name__)


#: VTK's off-screen windows, tried in turn: EGL (a GPU or Mesa's EGL), then OSMesa (software,
#: libOSMesa: the one a fresh Debian 13 has once ./dev installs libosmesa6)
WINDOWS = ("vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow")
VIEWS = ("cutaway", "xyz")
#: the colour bar of 2H², upright at the panel's right edge
BAR = {
    "title": "2H²",
    "vertical": True,
    "position_x": 0.9,
    "position_y": 0.2,
    "height": 0.6,
    "width": 0.05,
    "color": "black",
    "fmt": "%.1f",
    "n_labels": 4,
}
CUT_ELEVATION_DEG = 20.0  # camera above the cut plane, towards the mouth
MOUTH_TILT_DEG = 40.0  # camera of the mouth view, off the axis
CAMERA_DISTANCE = 4.6  # container radii from the centre (the container fills ~ 4/5 of a panel)


# ---------------------------------------------------------------- the camera from the shape


def axis_crossings(x: np.ndarray, cells: np.ndarray, axis, center=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Heights z = (p − c)·ê where the line c + zê crosses the surface, sorted.

    A triangle is crossed iff the origin lies in its projection onto the plane ⊥ ê (barycentric
    coordinates ≥ 0); z is interpolated linearly from its vertices.

    Args:
        x: vertices (N, 3).
        cells: triangles (T, 3).
        axis: the line's direction (3,).
        center: a point of the line (3,).

    Returns:
        The crossing heights (K,), in the units of ``x``.
    """
    from ..analysis.measures import slice_frame

    e, u, w = slice_frame(axis)
    p = np.asarray(x, float) - np.asarray(center, float)
    q, z = np.column_stack([p @ u, p @ w])[cells], (p @ e)[cells]  # (T,3,2), (T,3)
    d1, d2 = q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    ok = np.abs(det) > 1e-300
    det = np.where(ok, det, 1.0)
    b1 = (-q[:, 0, 0] * d2[:, 1] + q[:, 0, 1] * d2[:, 0]) / det
    b2 = (-d1[:, 0] * q[:, 0, 1] + d1[:, 1] * q[:, 0, 0]) / det
    hit = ok & (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1)
    zc = (1 - b1 - b2) * z[:, 0] + b1 * z[:, 1] + b2 * z[:, 2]
    return np.sort(zc[hit])


def view_frame(
    x: np.ndarray, cells: np.ndarray, container_radius: float = 1.0, axis=None, azimuth=0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ê, u, w): the symmetry axis towards the mouth, the cut direction and the cut's normal.

    ê is ``analysis.measures.symmetry_axis`` (the contact part's vector area, else the principal
    axis of the second-moment tensor) unless ``axis`` is given. The principal axis has no sign:
    ê is turned away from the axis crossing farthest from the centre, which for an
    invagination is the outer sheet's pole opposite the mouth (the line leaves through the
    mouth without crossing a sheet there). u, w = ``slice_frame(ê, azimuth)``.

    Args:
        x: vertices (N, 3).
        cells: triangles (T, 3).
        container_radius: R.
        axis: a known axis (3,), used as it is.
        azimuth: of the cut plane about ê, radians.
    """
    from ..analysis.measures import slice_frame, symmetry_axis

    if axis is None:
        axis, info = symmetry_axis(x, cells, container_radius=container_radius)
        if info["method"] == "principal_axis":
            z = axis_crossings(x, cells, axis)
            if len(z) and z[np.argmax(np.abs(z))] > 0:
                axis = -axis
    return slice_frame(axis, azimuth)


# ---------------------------------------------------------------- the subprocess


def offscreen_python(args: list[str], out: str) -> tuple[bool, str]:
    """Run ``python args`` with each of ``WINDOWS`` until one writes ``out``; (ok, why not).

    Its stderr is kept for the reason of a failure (the last line of the last window's).
    """
    why = "?"
    for window in WINDOWS:
        env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW=window)
        r = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True)
        if r.returncode == 0 and os.path.exists(out):
            return True, ""
        why = (r.stderr.strip().splitlines() or ["?"])[-1]
    return False, why


def render_shape(
    vtu: str,
    png: str,
    container_radius: float | None = 1.0,
    title: str = "",
    view: str = "cutaway",
    axis=None,
    azimuth: float = 0.0,
) -> bool:
    """Render ``vtu`` to ``png`` in a subprocess; False (and a warning) if no window could.

    The picture is written under a temporary name and renamed: ``png`` exists only if whole.

    Args:
        vtu: the shape.
        png: the picture.
        container_radius: R (None or 0: no container drawn).
        title: text on the picture.
        view: one of ``VIEWS``.
        axis: the symmetry axis (3,) if known (else ``view_frame`` finds it).
        azimuth: of the cut plane about the axis, radians (e.g. across a slit neck).
    """
    if view not in VIEWS:
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, not {view!r}")
    tmp = png + ".tmp.png"
    known = None if axis is None else [float(c) for c in axis]
    spec = {"view": view, "axis": known, "azimuth": float(azimuth)}
    args = ["-m", "fenics_membrane.plotting.render", vtu, tmp]
    args += [str(container_radius or 0), title, json.dumps(spec)]
    ok, why = offscreen_python(args, tmp)
    if ok:
        os.replace(tmp, png)
        return True
    if os.path.exists(tmp):
        os.unlink(tmp)
    log.warning("picture %s not rendered: %s", png, why)
    return False


def energy_scalars(mesh) -> tuple[str | None, list | None]:
    """("energy_density", [0, 98th percentile]) if the mesh has 2H², else (None, None)."""
    if "energy_density" not in mesh.point_data:
        return None, None
    return "energy_density", [0.0, float(np.percentile(mesh.point_data["energy_density"], 98))]


def set_camera(pl, frame, radius: float, elevation_deg: float, toward: str = "w") -> None:
    """Look at the centre from ``CAMERA_DISTANCE``·R along w (or ê) tilted towards ê (or u).

    ``toward="w"``: the cut view, from the cut plane's normal raised by ``elevation_deg``
    towards the mouth; ``"e"``: the mouth view, from ê tilted by ``elevation_deg`` towards w.
    The view-up vector is the one in the picture's plane with a positive ê component (the
    mouth on top).
    """
    e, _, w = frame
    t = np.radians(elevation_deg)
    if toward == "w":
        d, up = np.cos(t) * w + np.sin(t) * e, -np.sin(t) * w + np.cos(t) * e
    else:
        d, up = np.cos(t) * e + np.sin(t) * w, np.sin(t) * e - np.cos(t) * w
    dist = CAMERA_DISTANCE * (radius if radius > 0 else 1.0)
    pl.camera_position = [tuple(dist * d), (0.0, 0.0, 0.0), tuple(up)]
    pl.camera.view_angle = 30.0


def draw_cut_shape(pl, mesh, frame, scalars, clim, colour=None, bar: bool = True) -> None:
    """The shape with the half-space in front of the cut (p·w > 0) removed (actor "shape")."""
    w = frame[2]
    cut = mesh.clip(normal=tuple(w), origin=(0, 0, 0), invert=True)  # keeps p·w ≤ 0
    pl.add_mesh(
        cut if cut.n_points else mesh,
        scalars=scalars,
        clim=clim,
        color=colour,
        cmap="viridis",
        smooth_shading=True,
        split_sharp_edges=True,
        show_scalar_bar=bar and scalars is not None,
        scalar_bar_args=BAR if scalars else None,
        name="shape",
        reset_camera=False,
    )


def draw_container(pl, frame, radius: float) -> None:
    """The container's back half (p·w ≤ 0) as a wireframe and its circle in the cut plane."""
    import pyvista as pv

    if radius <= 0:
        return
    e, u, w = frame
    sph = pv.Sphere(radius=radius, theta_resolution=36, phi_resolution=24, direction=tuple(e))
    pl.add_mesh(
        sph.clip(normal=tuple(w), origin=(0, 0, 0), invert=True),
        style="wireframe",
        color="gray",
        opacity=0.3,
        reset_camera=False,
    )
    th = np.linspace(0, 2 * np.pi, 121)
    ring = radius * (np.outer(np.cos(th), u) + np.outer(np.sin(th), e)).astype(float)
    pl.add_mesh(pv.lines_from_points(ring), color="black", line_width=2, reset_camera=False)


def draw_whole(
    pl, mesh, radius: float, scalars, clim, frame=None, edges: bool = True, opacity=1.0
) -> None:
    """The whole shape; the container's wireframe (its far half only if ``frame`` is given)."""
    import pyvista as pv

    pl.add_mesh(
        mesh,
        opacity=opacity,
        scalars=scalars,
        clim=clim,
        cmap="viridis",
        smooth_shading=frame is not None,
        show_edges=edges and mesh.n_points < 5000,
        edge_color="gray",
        show_scalar_bar=False,
    )
    if radius > 0:
        sph = pv.Sphere(radius=radius, theta_resolution=32, phi_resolution=32)
        if frame is not None:
            e, _, w = frame
            sph = sph.clip(normal=tuple(np.cos(0.7) * e + np.sin(0.7) * w), invert=True)
        pl.add_mesh(sph, style="wireframe", color="lightgray", opacity=0.35)


def _render_cutaway(mesh, png: str, radius: float, title: str, spec: dict) -> None:
    import pyvista as pv

    x = np.asarray(mesh.points, float)
    frame = view_frame(
        x, triangles(mesh), radius or 1.0, spec.get("axis"), spec.get("azimuth", 0.0)
    )
    scalars, clim = energy_scalars(mesh)
    pl = pv.Plotter(off_screen=True, window_size=[1100, 560], shape=(1, 2), border=False)
    pl.set_background("white")
    pl.subplot(0, 0)
    draw_container(pl, frame, radius)
    draw_cut_shape(pl, mesh, frame, scalars, clim)
    pl.add_text(title or "", font_size=10, color="black")
    set_camera(pl, frame, radius, CUT_ELEVATION_DEG, "w")
    pl.subplot(0, 1)
    draw_whole(pl, mesh, radius, scalars, clim, frame, edges=False, opacity=0.6)
    pl.add_text("from the mouth", font_size=10, color="black")
    set_camera(pl, frame, radius, MOUTH_TILT_DEG, "e")
    pl.screenshot(png)


def _render_xyz(mesh, png: str, radius: float, title: str) -> None:
    import pyvista as pv

    pl = pv.Plotter(off_screen=True, window_size=[1000, 800], shape=(1, 2))
    scalars, clim = energy_scalars(mesh)
    for col, clip in enumerate([False, True]):
        pl.subplot(0, col)
        # keep y ≥ 0 and look from −y: the cut face (the vertical slice) faces the camera
        m = mesh.clip(normal="y", origin=(0, 0, 0), invert=False) if clip else mesh
        pl.add_mesh(
            m,
            scalars=scalars,
            clim=clim,
            cmap="viridis",
            smooth_shading=False,
            show_edges=not clip and mesh.n_points < 5000,
            edge_color="gray",
            scalar_bar_args={"title": "2H²"} if scalars else None,
        )
        if radius > 0:
            sph = pv.Sphere(radius=radius, theta_resolution=32, phi_resolution=32)
            if clip:
                sph = sph.clip(normal="y", origin=(0, 0, 0), invert=False)
            pl.add_mesh(sph, style="wireframe", color="lightgray", opacity=0.35)
        pl.add_text(("cut y = 0" if clip else title) or "", font_size=10)
        pl.camera_position = "xz"
        if not clip:
            pl.camera.elevation = 15
            pl.camera.azimuth = 30
    pl.screenshot(png)


def triangles(mesh) -> np.ndarray:
    """The triangles (T, 3) of a pyvista triangle mesh (an UnstructuredGrid or a PolyData)."""
    import pyvista as pv

    surf = (
        mesh.extract_surface(algorithm="dataset_surface")
        if isinstance(mesh, pv.UnstructuredGrid)
        else mesh
    )
    return np.asarray(surf.faces).reshape(-1, 4)[:, 1:]


def _render(vtu: str, png: str, radius: float, title: str, spec: dict) -> None:
    import pyvista as pv

    pv.OFF_SCREEN = True
    mesh = pv.read(vtu)
    if spec.get("view", "cutaway") == "xyz":
        _render_xyz(mesh, png, radius, title)
    else:
        _render_cutaway(mesh.extract_surface(algorithm="dataset_surface"), png, radius, title, spec)


if __name__ == "__main__":
    _render(
        sys.argv[1],
        sys.argv[2],
        float(sys.argv[3]),
        sys.argv[4] if len(sys.argv) > 4 else "",
        json.loads(sys.argv[5]) if len(sys.argv) > 5 else {"view": "cutaway"},
    )
