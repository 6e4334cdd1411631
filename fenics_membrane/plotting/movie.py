"""Growth movies: a run's trajectory rendered off-screen to an animated GIF (or an MP4).

A run directory holds its trajectory as ``trajectory.pvd`` listing ``traj/frame_NNNNNN.vtu``
(one frame every ``output.trajectory_every`` accepted steps) and its final state ``shape.vtu``.
``make_movie`` draws each chosen frame, and the final state last, in one pyvista process
(``python -m fenics_membrane.plotting.movie SPEC.json``, as ``render`` does: VTK must not share
a process with dolfinx), into PNGs that Pillow joins into a GIF; an MP4 is encoded by the
``ffmpeg`` program if it is on the PATH.

Every frame has the same camera: the cut view of ``render`` (the shape cut open by the
half-space through the symmetry axis, the container's back half as a wireframe and its circle
in the cut plane), with the axis ê of the *last* frame (``render.view_frame``). On each frame:
its step, a = A/4π and v = V/(4π/3) of the frame's mesh, and e_b = Σ_i m_i 2H²_i / 8π (lumped
vertex areas m_i) where the frame has the point data ``energy_density`` (the final state).
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import numpy as np

from ..errors import InputError
from ..geometry import surface
from . import render

log = logging.getLogger(__name__)

FORMATS = (".gif", ".mp4")
DEFAULT_SIZE = (640, 480)
MAX_SIDE = 4096  # pixels
SHAPE_COLOUR = "lightsteelblue"
PROGRESS = re.compile(r"^frame (\d+)/(\d+)$")


class RenderError(RuntimeError):
    """No off-screen window could draw the frames (no EGL, no OSMesa), or the encoder failed."""


# ---------------------------------------------------------------- the frames of a run


def _pvd_frames(run_dir: str, pvd: str) -> list[tuple[int, str]]:
    try:
        root = ET.parse(pvd).getroot()
    except (ET.ParseError, OSError) as e:
        raise InputError(f"{pvd} is unreadable (truncated?): {e}") from None
    frames = []
    for d in root.iter("DataSet"):
        try:
            step = int(float(d.attrib["timestep"]))
        except (KeyError, ValueError):
            continue
        frames.append((step, os.path.join(run_dir, d.get("file", ""))))
    return frames


def trajectory_frames(run_dir: str) -> list[tuple[int, str]]:
    """(step, path) of each trajectory frame of ``run_dir`` that exists, by step.

    The frames are those ``trajectory.pvd`` lists, else the files ``traj/frame_*.vtu``.

    Raises:
        InputError: ``run_dir`` is not a directory or holds no trajectory frame.
    """
    if not os.path.isdir(run_dir):
        raise InputError(f"run directory {run_dir} does not exist (or is not a directory)")
    pvd = os.path.join(run_dir, "trajectory.pvd")
    if os.path.exists(pvd):
        frames = _pvd_frames(run_dir, pvd)
    else:
        tdir = os.path.join(run_dir, "traj")
        names = sorted(os.listdir(tdir)) if os.path.isdir(tdir) else []
        found = [re.fullmatch(r"frame_(\d+)\.vtu", n) for n in names]
        frames = [(int(m.group(1)), os.path.join(tdir, m.group(0))) for m in found if m]
    have = sorted((s, p) for s, p in frames if os.path.isfile(p))
    if len(have) < len(frames):
        log.warning("%s: %d listed frame(s) missing", run_dir, len(frames) - len(have))
    if not have:
        raise InputError(
            f"{run_dir} has no trajectory frames (trajectory.pvd, traj/frame_*.vtu): a run "
            "writes one every trajectory_every accepted steps ([output] of --config; 0: none)"
        )
    return have


def choose_frames(frames: list[tuple[int, str]], every: int, final: str | None, n_steps=None):
    """Every ``every``-th frame and the last one, then the final state ``final`` if given.

    Returns [(label step, path, is_final)]; the final state's step is ``n_steps`` if known.
    """
    picked = frames[::every]
    if picked[-1] != frames[-1]:
        picked.append(frames[-1])
    out = [(s, p, False) for s, p in picked]
    if final:
        out.append((int(n_steps) if isinstance(n_steps, int) else frames[-1][0], final, True))
    return out


def frame_label(step: int, x: np.ndarray, cells: np.ndarray, point_data: dict, final: bool):
    """'step N  a=…  v=…' of a frame's mesh (x (N,3), cells (T,3)), with e_b if it has 2H²."""
    a = surface.surface_area(x, cells) / (4 * np.pi)
    v = surface.enclosed_volume(x, cells) / (4 * np.pi / 3)
    text = f"{'final, ' if final else ''}step {step}   a={a:.3f}  v={v:.3f}"
    ed = point_data.get("energy_density")
    if ed is not None and len(ed) == len(x):
        eb = float(surface.lumped_masses(x, cells) @ np.asarray(ed, float).ravel()) / (8 * np.pi)
        text += f"  e_b={eb:.3f}"
    return text


def _read_frame(path: str) -> tuple[np.ndarray, np.ndarray, dict]:
    from ..io import read_mesh

    m = read_mesh(path)
    tris = [c.data for c in m.cells if c.type == "triangle"]
    if not tris:
        raise InputError(f"trajectory frame {path} has no triangles")
    pd = {k: np.asarray(v, float) for k, v in m.point_data.items()}
    return np.asarray(m.points, float), np.concatenate(tris).astype(np.int64), pd


def container_radius(run_dir: str) -> float:
    """R of the run's container from its checkpoint's parameters (0: none; 1 if unknown)."""
    from ..io import CHECKPOINT, read_checkpoint

    ckpt = os.path.join(run_dir, CHECKPOINT)
    if not os.path.exists(ckpt):
        return 1.0
    try:
        c = read_checkpoint(ckpt)[3].get("container", {})
    except InputError:
        return 1.0
    return float(c.get("radius", 1.0)) if c.get("enabled", True) else 0.0


# ---------------------------------------------------------------- options


def parse_size(text: str) -> tuple[int, int]:
    """(width, height) of 'WxH' in pixels, each 16 … ``MAX_SIDE``."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text)
    if not m:
        raise InputError(f"--size must be WIDTHxHEIGHT in pixels (e.g. 640x480), not {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (16 <= w <= MAX_SIDE and 16 <= h <= MAX_SIDE):
        raise InputError(f"--size: each side must be 16 … {MAX_SIDE} pixels, got {w}x{h}")
    return w, h


def _check_options(out: str, fps: float, every: int) -> str:
    """The movie's format ('.gif' or '.mp4') from ``out``; InputError for a bad option."""
    ext = os.path.splitext(out)[1].lower()
    if ext not in FORMATS:
        raise InputError(f"--out must end in {' or '.join(FORMATS)}, not {out!r}")
    if not (isinstance(fps, (int, float)) and 0 < fps <= 100):
        raise InputError(f"--fps must be in (0, 100] frames per second, got {fps}")
    if not (isinstance(every, int) and every >= 1):
        raise InputError(f"--every must be an integer ≥ 1, got {every}")
    if ext == ".mp4" and shutil.which("ffmpeg") is None:
        raise InputError(
            "an .mp4 needs the ffmpeg program on the PATH (not found); write a .gif instead "
            "(--out FILE.gif), or install ffmpeg (e.g. apt-get install ffmpeg)"
        )
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK):
        raise InputError(f"cannot write {out}: {parent} is not a writable directory")
    return ext


# ---------------------------------------------------------------- the movie


def make_movie(
    run_dir: str,
    out: str | None = None,
    fps: float = 8.0,
    every: int = 1,
    size: tuple[int, int] = DEFAULT_SIZE,
) -> str:
    """Render the trajectory of ``run_dir`` (and its final shape.vtu) into the movie ``out``.

    Args:
        run_dir: a run's directory (also a study point's).
        out: FILE.gif or FILE.mp4 (default ``run_dir``/growth.gif).
        fps: frames per second.
        every: take every K-th frame (the last one always).
        size: (width, height) in pixels.

    Returns:
        The movie's path (written under a temporary name and renamed).

    Raises:
        InputError: no trajectory, or a bad option; RenderError: no window, or ffmpeg failed.
    """
    from ..io import read_summary

    listed = trajectory_frames(run_dir)
    out = out or os.path.join(run_dir, "growth.gif")
    ext = _check_options(out, fps, every)
    final = os.path.join(run_dir, "shape.vtu")
    n_steps = read_summary(run_dir).get("n_steps") if os.path.exists(final) else None
    frames = choose_frames(listed, every, final if os.path.exists(final) else None, n_steps)
    radius = container_radius(run_dir)
    x, cells, _ = _read_frame(frames[-1][1])
    e, _, _ = render.view_frame(x, cells, radius or 1.0)
    with tempfile.TemporaryDirectory(prefix="movie-") as tmp:
        spec = _spec(frames, tmp, radius, e, size)
        _render_frames(spec, os.path.join(tmp, "spec.json"))
        pngs = [f["png"] for f in spec["frames"]]
        part = out + ".tmp" + ext
        (_write_gif if ext == ".gif" else _write_mp4)(pngs, part, fps)
        os.replace(part, out)
    log.info("movie %s: %d frames, %.1f s", out, len(frames), len(frames) / fps)
    return out


def _spec(frames, tmp: str, radius: float, axis, size) -> dict:
    """The subprocess's job: each frame's vtu, png and label; the camera; the picture size."""
    items = []
    for i, (step, path, final) in enumerate(frames):
        x, cells, pd = _read_frame(path)
        items.append(
            {
                "vtu": os.path.abspath(path),
                "png": os.path.join(tmp, f"frame_{i:05d}.png"),
                "label": frame_label(step, x, cells, pd, final),
            }
        )
    return {"frames": items, "radius": radius, "axis": list(map(float, axis)), "size": size}


def _render_frames(spec: dict, spec_path: str) -> None:
    """Run the frames' subprocess with each window of ``render.WINDOWS``; progress to the log."""
    with open(spec_path, "w") as f:
        json.dump(spec, f)
    n, why = len(spec["frames"]), "?"
    for window in render.WINDOWS:
        env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW=window)
        cmd = [sys.executable, "-m", "fenics_membrane.plotting.movie", spec_path]
        proc = subprocess.Popen(
            cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        assert proc.stderr is not None
        for line in proc.stderr:
            m = PROGRESS.match(line.strip())
            if m and (int(m.group(1)) % max(1, n // 10) == 0 or int(m.group(1)) == n):
                log.info("movie: frame %s of %d rendered", m.group(1), n)
            elif not m and line.strip():
                why = line.strip()
        if proc.wait() == 0 and all(os.path.exists(f["png"]) for f in spec["frames"]):
            return
    raise RenderError(f"the movie's frames were not rendered (no off-screen window?): {why}")


def _write_gif(pngs: list[str], path: str, fps: float) -> None:
    """Join the PNGs into a looping GIF on one 255-colour palette (first, middle, last frame).

    One palette for all frames: the shading of a surface does not flicker from frame to frame.
    The last frame is held for at least 1.5 s.
    """
    from PIL import Image

    def rgb(p):
        with Image.open(p) as im:
            return im.convert("RGB")

    keys = [rgb(pngs[k]) for k in sorted({0, len(pngs) // 2, len(pngs) - 1})]
    w, h = keys[0].size
    strip = Image.new("RGB", (w, h * len(keys)))
    for i, im in enumerate(keys):
        strip.paste(im, (0, h * i))
    palette = strip.quantize(colors=255, dither=Image.Dither.NONE)
    frames = [rgb(p).quantize(palette=palette, dither=Image.Dither.NONE) for p in pngs]
    hold = [round(1000 / fps)] * (len(pngs) - 1) + [max(1500, round(1000 / fps))]
    frames[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=hold,
        loop=0,
        optimize=True,
    )


def _write_mp4(pngs: list[str], path: str, fps: float) -> None:
    """Encode the PNGs (frame_00000.png, …) to H.264 with ffmpeg (even sides, yuv420p)."""
    pattern = os.path.join(os.path.dirname(pngs[0]), "frame_%05d.png")
    cmd = ["ffmpeg", "-y", "-loglevel", "error", "-framerate", f"{fps:g}", "-i", pattern]
    cmd += ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", "-f", "mp4", path]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or not os.path.exists(path):
        why = (r.stderr.strip().splitlines() or ["?"])[-1]
        raise RenderError(f"ffmpeg could not encode {path}: {why}")


# ---------------------------------------------------------------- the subprocess


def _draw_frames(spec: dict) -> None:
    """Draw each frame of ``spec`` with one plotter and one fixed camera (pyvista)."""
    import pyvista as pv

    pv.OFF_SCREEN = True
    radius = float(spec["radius"])
    frame = render.view_frame(np.zeros((0, 3)), np.zeros((0, 3), int), 1.0, spec["axis"])
    pl = pv.Plotter(off_screen=True, window_size=list(spec["size"]))
    pl.set_background("white")
    render.draw_container(pl, frame, radius)
    render.set_camera(pl, frame, radius, render.CUT_ELEVATION_DEG, "w")
    fs = max(8, int(spec["size"][1]) // 40)
    n = len(spec["frames"])
    for i, f in enumerate(spec["frames"]):
        mesh = pv.read(f["vtu"]).extract_surface(algorithm="dataset_surface")
        render.draw_cut_shape(pl, mesh, frame, None, None, colour=SHAPE_COLOUR, bar=False)
        pl.add_text(f["label"], font_size=fs, color="black", name="label")
        pl.screenshot(f["png"])
        print(f"frame {i + 1}/{n}", file=sys.stderr, flush=True)


if __name__ == "__main__":
    with open(sys.argv[1]) as fh:
        _draw_frames(json.load(fh))
