"""Where runs on disk stand: ``fenics-membrane status DIR...``.

Reads only what a run leaves in its directory, so it can look at a long run, a restarted one,
or a whole sweep (``phase-diagram``, ``table1``, ``fig3``: every run directory below DIR) from
another shell while they go on:

* ``summary.json`` newer than ``checkpoint.npz``: the run has ended (finished, interrupted or
  diverged), and the summary says how;
* otherwise the run is unfinished: it goes on, or it was killed before it could write its
  summary, and the checkpoint's age tells which. The checkpoint, written every
  ``output.checkpoint_every`` accepted steps, gives the step reached, the ramp's progress, the
  stationarity against ``tol``, and ``e_total = (E_h + penalties)/8π``, the energy the flow
  decreases.
"""

from __future__ import annotations

import json
import math
import os
import time

from ..errors import InputError
from ..io import CHECKPOINT, read_checkpoint
from ..summary import Summary
from .options import StatusOptions, StudyResult

__all__ = ["StatusOptions", "run_dirs", "run_status", "status", "status_line", "tally"]

SUMMARY = "summary.json"
PHASES = {"bgn": "BGN steps", "normal": "normal-only steps"}


def run_dirs(top: str) -> list[str]:
    """``top`` and the directories below it that hold a run (a summary or a checkpoint), sorted.

    The frame folders ``traj/`` are not searched.
    """
    if not os.path.isdir(top):
        raise InputError(f"not a directory: {top}")
    found = []
    for d, subdirs, files in os.walk(top):
        subdirs[:] = sorted(s for s in subdirs if s != "traj")
        if SUMMARY in files or CHECKPOINT in files:
            found.append(d)
    if not found:
        raise InputError(f"no run in {top} (no {SUMMARY} or {CHECKPOINT} at or below it)")
    return found


def run_status(run_dir: str) -> dict:
    """One run's standing: ``{"dir", "state": "ended" | "unfinished" | "unreadable", ...}``."""
    summary, ckpt = os.path.join(run_dir, SUMMARY), os.path.join(run_dir, CHECKPOINT)
    ended = os.path.exists(summary) and (
        not os.path.exists(ckpt) or os.path.getmtime(summary) >= os.path.getmtime(ckpt)
    )
    try:
        if ended:
            with open(summary) as f:  # the JSON error itself is the line of a broken file
                return _ended(run_dir, Summary.from_json(json.load(f)))
        _, _, st, params = read_checkpoint(ckpt)
    except (InputError, OSError, ValueError) as e:
        return {"dir": run_dir, "state": "unreadable", "why": str(e).splitlines()[0]}
    stepper = params.get("stepper", {})
    return {
        "dir": run_dir,
        "state": "unfinished",
        "step": st["step"],
        "max_steps": stepper.get("max_steps"),
        "phase": st["phase"],
        "ramp": st["ramp_s"],
        "stationarity": st["stationarity"],
        "tol": stepper.get("tol"),
        "e_total": st["energy"] / (8 * math.pi),
        "rejected": st["rejected"],
        "remeshes": st["remeshes"],
        "checkpoint_age_s": time.time() - os.path.getmtime(ckpt),
    }


def _ended(run_dir: str, s: Summary) -> dict:
    """The standing of a run that has ended, from its summary."""
    c = s.convergence
    return {
        "dir": run_dir,
        "state": "ended",
        "status": c.status,
        "converged": c.converged,
        "valid": s.contact.valid,
        "n_steps": c.n_steps,
        "shape_class": s.shape.shape_class,
        "e_b": s.energies.e_b,
        "e_total": s.energies.e_total,
        "stationarity": c.stationarity,
        "tol": c.tol,
        "self_intersections": s.contact.self_intersections,
        "wall_s": c.wall_s,
    }


def status_line(r: dict) -> str:
    """One line a person reads: how the run ended, or where it is now."""
    d = r["dir"]
    if r["state"] == "unreadable":
        return f"{d}: unreadable ({r['why']})"
    if r["state"] == "ended":
        conv = "converged" if r["converged"] else "NOT converged"
        return (
            f"{d}: {r['status']}, {conv}, {r['n_steps']} steps, "
            f"{r['shape_class'] or 'unclassified'}, "
            f"e_b {_num(r['e_b'], '.6f')}, e_total {_num(r['e_total'], '.6f')}, "
            f"{r['self_intersections']} self-intersections"
        )
    ramp = f"ramp {100 * r['ramp']:.0f} %, " if r["ramp"] < 1 else ""
    return (
        f"{d}: unfinished, step {r['step']} of {r['max_steps']} "
        f"(checkpoint {r['checkpoint_age_s']:.0f} s old), "
        f"{ramp}{PHASES.get(r['phase'], r['phase'])}, stationarity {r['stationarity']:.1e} "
        f"(tol {_num(r['tol'], '.0e')}), e_total {r['e_total']:.6f}, {r['rejected']} rejected, "
        f"{r['remeshes']} remeshes"
    )


def _num(v, fmt: str) -> str:
    return "—" if v is None else format(v, fmt)


def tally(reports: list[dict]) -> str:
    """The count under a sweep's lines.

    How many runs ended (of them converged, valid), are unfinished, or could not be read.
    """
    ended = [r for r in reports if r["state"] == "ended"]
    n = {k: sum(r["state"] == k for r in reports) for k in ("unfinished", "unreadable")}
    n_conv, n_valid = (sum(bool(r[k]) for r in ended) for k in ("converged", "valid"))
    return (
        f"{len(reports)} runs: {len(ended)} ended ({n_conv} converged, "
        f"{n_valid} valid), {n['unfinished']} unfinished, "
        f"{n['unreadable']} unreadable"
    )


def status(opts: StatusOptions) -> StudyResult:
    """The standing of every run at or below ``opts.dirs`` (``run_status``).

    Returns:
        The rows of ``run_status``; the message has one line per run (``status_line``) and,
        for more than one run, the ``tally`` under them, or with ``opts.as_json`` the rows as
        one JSON list. ``ok`` always (a run's trouble is its line's news, not an error).

    Raises:
        InputError: a directory that is not one, or holds no run.
    """
    found = [d for top in opts.dirs for d in run_dirs(top)]
    reports = [run_status(d) for d in found]
    if opts.as_json:
        return StudyResult(ok=True, rows=reports, message=json.dumps(reports, indent=1))
    lines = [status_line(s) for s in reports] + ([tally(reports)] if len(reports) > 1 else [])
    return StudyResult(ok=True, rows=reports, message="\n".join(lines))
