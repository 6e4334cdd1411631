"""Files in and out: surface meshes, checkpoints, trajectory, summary (rank 0 writes).

Mesh reading goes through meshio (any format it knows, gmsh ``.msh`` included); writing uses
VTK XML ``.vtu`` files (ParaView opens them) with a ``.pvd`` collection for the trajectory.
Every file is written under a temporary name and renamed, so a killed run leaves whole files.
A run holds its directory by a lock file (``run_dir_lock``).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import socket
import xml.etree.ElementTree as ET
from collections.abc import Iterator

import numpy as np

from .errors import InputError
from .geometry import surface


def read_mesh(path: str):
    """``meshio.read``, failing with one ``InputError`` line.

    meshio raises many types, and for a file no reader can parse (e.g. a truncated ``.vtu``) it
    prints and calls ``sys.exit(1)``.
    """
    import meshio

    if not os.path.exists(path):
        raise InputError(f"mesh file not found: {path}")
    try:
        return meshio.read(path)
    except (Exception, SystemExit) as e:
        why = (
            str(e).splitlines()[0]
            if isinstance(e, Exception) and str(e)
            else "no reader could parse it"
        )
        raise InputError(f"cannot read mesh {path}: {why}") from None


def read_surface(path: str, require_sphere: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle surface as (x (N,3), cells (T,3)), merging duplicate points.

    By default check it is a closed, oriented, manifold sphere (and orient it outward).
    """
    m = read_mesh(path)
    tris = [c.data for c in m.cells if c.type == "triangle"]
    if not tris:
        raise InputError(f"mesh {path} has no triangles")
    # finite, bounded, in range: before the merge below casts coordinates to integers
    surface.check_mesh_arrays(m.points, np.concatenate(tris), name=f"mesh {path}")
    x = np.asarray(m.points, float)
    if x.shape[1] == 2:
        x = np.hstack([x, np.zeros((len(x), 1))])
    cells = np.concatenate(tris).astype(np.int64)
    # merge coincident points (files often duplicate vertices on patch seams)
    scale = max(np.ptp(x), 1e-300)
    key = np.round(x / scale * 1e9).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    cells = inverse.ravel()[cells]
    used = np.unique(cells)
    remap = np.full(len(first), -1)
    remap[used] = np.arange(len(used))
    x, cells = x[first][used], remap[cells]
    if not require_sphere:
        return x, cells
    surface.check_closed_sphere(x, cells, name=f"mesh {path}")
    return x, surface.orient_outward(x, cells)


def write_vtu(path: str, x: np.ndarray, cells: np.ndarray, point_data: dict | None = None) -> None:
    """Write a triangle surface with point data as a VTK XML unstructured grid, atomically."""
    import meshio

    tmp = path + ".tmp"
    meshio.write_points_cells(
        tmp, x, [("triangle", cells)], point_data=point_data or {}, file_format="vtu", binary=True
    )
    os.replace(tmp, path)


class TrajectoryWriter:
    """Appends frames ``traj/frame_NNNNN.vtu`` and keeps ``trajectory.pvd`` valid after each."""

    def __init__(self, out_dir: str, restart: bool = False):
        """Start a trajectory in ``out_dir`` (on restart, go on with the frames it lists)."""
        self.dir = os.path.join(out_dir, "traj")
        self.pvd = os.path.join(out_dir, "trajectory.pvd")
        os.makedirs(self.dir, exist_ok=True)
        self.frames = []
        if restart and os.path.exists(self.pvd):
            root = ET.parse(self.pvd).getroot()
            self.frames = [
                (float(d.attrib["timestep"]), d.get("file")) for d in root.iter("DataSet")
            ]

    def write(self, step: int, x, cells, point_data=None) -> None:
        """Write the frame of ``step`` (frames of later steps, from before a restart, dropped)."""
        name = f"traj/frame_{step:06d}.vtu"
        write_vtu(os.path.join(os.path.dirname(self.pvd), name), x, cells, point_data)
        self.frames = [f for f in self.frames if f[0] < step] + [(float(step), name)]
        items = "\n".join(
            f'    <DataSet timestep="{t:g}" part="0" file="{f}"/>' for t, f in self.frames
        )
        text = (
            '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
            f"{items}\n  </Collection>\n</VTKFile>\n"
        )
        _atomic_write(self.pvd, text)


def _atomic_write(path: str, text: str) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def write_checkpoint(path: str, x, cells, state: dict, params: dict) -> None:
    """Positions, connectivity, stepper state and parameters; written atomically."""
    tmp = path + ".tmp.npz"
    np.savez(tmp, x=x, cells=cells, state=json.dumps(state), params=json.dumps(params))
    os.replace(tmp, path)


#: a run directory's checkpoint: the state to restart from, the run's result at its end
CHECKPOINT = "checkpoint.npz"


def read_checkpoint(path: str) -> tuple[np.ndarray, np.ndarray, dict, dict]:
    """(x (N,3), cells (T,3), stepper state, parameters) of a checkpoint file or run directory."""
    if os.path.isdir(path):
        path = os.path.join(path, CHECKPOINT)
    if not os.path.exists(path):
        raise InputError(f"no checkpoint to restart from: {path}")
    try:
        d = np.load(path)
        return d["x"], d["cells"], json.loads(str(d["state"])), json.loads(str(d["params"]))
    except Exception as e:
        raise InputError(f"checkpoint {path} is unreadable: {e}") from None


def checkpoint_initial(path: str) -> dict:
    """The ``initial`` section of the parameters saved in the checkpoint ``path`` ({} if none)."""
    return read_checkpoint(path)[3].get("initial", {})


#: a coarse-level run's checkpoint of its coarse level (``CHECKPOINT`` is its result's)
COARSE_CHECKPOINT = "checkpoint_coarse.npz"


def source_checkpoint(run_dir: str, coarse_level: int | None) -> str:
    """The checkpoint a run ``--from run_dir`` starts from.

    Its result's (``checkpoint.npz``); with ``coarse_level`` K, the level-K state the run in
    ``run_dir`` grew before its refinements (``COARSE_CHECKPOINT``), or its result when it is a
    plain run on level K.

    Raises:
        InputError: with ``coarse_level``, ``run_dir`` kept no level-K state.
    """
    result = os.path.join(run_dir, CHECKPOINT)
    if coarse_level is None:
        return result
    path = os.path.join(run_dir, COARSE_CHECKPOINT)
    saved = None
    if os.path.exists(path):
        saved = checkpoint_initial(path).get("coarse_level")
    if saved != coarse_level and plain_level(result) == coarse_level:
        return result
    if saved != coarse_level:
        kept = "no coarse level's state" if saved is None else f"the state of level {saved}"
        raise InputError(
            f"--from {run_dir} --coarse-level {coarse_level}: that run kept {kept}; give the "
            "coarse level it grew on, or no --coarse-level to start from its result"
        )
    return path


def plain_level(checkpoint: str) -> int | None:
    """The icosphere level of the plain run that wrote ``checkpoint``.

    None for a coarse-level run's checkpoint, or when there is none.
    """
    if not os.path.exists(checkpoint):
        return None
    initial = checkpoint_initial(checkpoint)
    return None if initial.get("coarse_level") is not None else initial.get("level")


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(w) for k, w in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(w) for w in v]
    if isinstance(v, (np.floating, float)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def write_summary(path: str, summary: dict) -> None:
    """Write a summary dict as indented JSON (inf and nan as null), atomically."""
    _atomic_write(path, json.dumps(_jsonable(summary), indent=2) + "\n")


def read_summary(run_dir: str) -> dict:
    """The summary.json of a run directory as a dict ({} if there is none).

    Raises:
        InputError: the file is not a JSON object (truncated or overwritten).
    """
    sp = os.path.join(run_dir, "summary.json")
    if not os.path.exists(sp):
        return {}
    try:
        with open(sp) as f:
            summary = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"{sp} is unreadable (truncated?): {e}") from None
    if not isinstance(summary, dict):
        raise InputError(f"{sp} is not a run summary (a JSON object)")
    return summary


def load_run(run_dir: str) -> dict:
    """{"x" (N,3), "cells" (T,3), "point_data" {name: array}, "summary" dict} of a run directory.

    The shape is shape.vtu's; the summary is summary.json's ({} if there is none).
    """
    vtu = os.path.join(run_dir, "shape.vtu")
    if not os.path.exists(vtu):
        raise InputError(f"no shape.vtu in {run_dir}")
    m = read_mesh(vtu)
    cells = np.concatenate([c.data for c in m.cells if c.type == "triangle"]).astype(np.int64)
    summary = read_summary(run_dir)
    return {
        "x": np.asarray(m.points, float),
        "cells": cells,
        "point_data": {k: np.asarray(v, float) for k, v in m.point_data.items()},
        "summary": summary,
    }


# ---------------------------------------------------------------- owning a run directory

LOCK_NAME = ".fenics-membrane.lock"
#: the files a run writes into its directory (removed when another case overwrites it)
RUN_FILES = (
    "summary.json",
    CHECKPOINT,
    COARSE_CHECKPOINT,
    "shape.vtu",
    "shape.png",
    "trajectory.pvd",
    "traj",
    "growth.gif",
)


def make_run_dir(out: str) -> None:
    """Create the output directory ``out`` (and its parents) or say in one line why not."""
    if not out or not out.strip():
        raise InputError("the output directory must not be empty (give --out DIR)")
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(f"output directory {out} is an existing file, not a directory")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise InputError(f"output directory {out} cannot be created: {e.strerror}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"output directory {out} is not writable")


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def lock_holder(out: str) -> dict | None:
    """{"pid", "host"} of the live process that holds ``out``'s lock, else None.

    A lock of a dead process on this host is stale (a run killed by SIGKILL): None. A lock
    being written (empty) or of another host counts as held.
    """
    path = os.path.join(out, LOCK_NAME)
    try:
        with open(path) as f:
            holder = json.load(f)
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {"pid": None, "host": None}
    if not isinstance(holder, dict):
        return {"pid": None, "host": None}
    pid = holder.get("pid")
    here = holder.get("host") == socket.gethostname()
    if here and isinstance(pid, int) and not _process_alive(pid):
        return None
    return holder


def in_use_error(out: str, holder: dict) -> InputError:
    """The one-line error for an output directory held by ``holder`` ({"pid", "host"})."""
    return InputError(
        f"output directory {out} is in use by process {holder.get('pid')} on "
        f"{holder.get('host')} (lock file {os.path.join(out, LOCK_NAME)}); give another --out, "
        "or wait for that run to end"
    )


def _take_lock(path: str) -> bool:
    """Create the lock file atomically with this process's pid and host; False if it exists."""
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as f:
        json.dump({"pid": os.getpid(), "host": socket.gethostname()}, f)
    return True


@contextlib.contextmanager
def run_dir_lock(out: str) -> Iterator[None]:
    """Hold ``out`` (an existing directory) for this process while the block writes into it.

    The lock file ``LOCK_NAME`` is created atomically (O_EXCL) and holds {"pid", "host"}; a
    stale one (a dead pid on this host) is taken over. A sweep holds its own directory the
    same way while its points hold theirs.

    Raises:
        InputError: another live process holds the directory.
    """
    path = os.path.join(out, LOCK_NAME)
    if not _take_lock(path):
        holder = lock_holder(out)
        if holder is not None:
            raise in_use_error(out, holder)
        stale = f"{path}.stale-{os.getpid()}"
        with contextlib.suppress(FileNotFoundError):  # another process took it over first
            os.rename(path, stale)
            os.unlink(stale)
        if not _take_lock(path):
            raise in_use_error(out, lock_holder(out) or {})
    try:
        yield
    finally:
        with contextlib.suppress(OSError, ValueError):
            with open(path) as f:
                mine = json.load(f).get("pid") == os.getpid()
            if mine:
                os.unlink(path)


def stored_case(out: str) -> dict | None:
    """The parameters of the run saved in ``out`` (its checkpoint's), None if there is none.

    Raises:
        InputError: ``out`` holds run files but no readable checkpoint (``RUN_FILES``).
    """
    ckpt = os.path.join(out, CHECKPOINT)
    if os.path.exists(ckpt):
        return read_checkpoint(ckpt)[3]
    if any(os.path.exists(os.path.join(out, f)) for f in ("summary.json", "shape.vtu")):
        raise InputError(
            f"output directory {out} holds the results of another run (no checkpoint to tell "
            "which case); give --overwrite to replace them, or another --out"
        )
    return None


def clear_run_files(out: str) -> None:
    """Remove the files a run writes (``RUN_FILES``) from ``out``; other files stay."""
    for name in RUN_FILES:
        path = os.path.join(out, name)
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path)
        elif os.path.lexists(path):
            os.unlink(path)
