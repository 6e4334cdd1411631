"""Stability test of a converged state (``fenics-membrane stability DIR``).

Stationarity to the tolerance does not make a state a local minimum: near the end of the
ellipsoid-like branch, states 10⁻³ apart in e_total move to one another under kicks an order
of magnitude smaller than an edge (docs/reproduce/stability.md). This module makes that test
one command. Kick k (seed k = 1…N) is the run's final
shape displaced along its normals by the smooth field of ``surface.smooth_normal_perturbation``
(largest displacement ``amplitude``), relaxed at the run's own (a, v) with the run's model (its
parameters from the checkpoint, its contact length h: ``start.contact_length``), in
normal-only steps from the first step (``stepper.start_phase``), which keep the state's mesh
gauge (BGN steps re-project the mesh, and the state then converges elsewhere). Each kick
is one ``simulation.run`` in ``OUT/kick_k`` through ``sweep.run_grid`` (resumable, workers).
``OUT/kick_0`` is the control: the same restart without a kick. Restarted with BGN steps, five
of six level-3 states moved by +1.9·10⁻³ to +9.4·10⁻³ (E_h depends on where the vertices sit
along the surface; docs/design/stepping.md#restarts-in-normal-only-steps); with
normal-only steps the control stays.

Verdict, with Δ_k = e_total(kick k) − e_total(state) and tolerance δ (``energy_tol``):
* ``stable``: the control and every kick converged, without self-intersections, to the
  state's class with |Δ_k| ≤ δ (it comes back);
* ``unstable``: some valid kick ended with Δ_k < −δ, or in another class with Δ_k ≤ δ: a lower
  (or no higher) state lies within the kick's reach, so the state is not a local minimum at
  this resolution;
* ``undecided``: otherwise (a kick or the control did not converge, or ended more than δ above
  the state: at level 3 a kicked relaxation can converge to another stationary state of the
  same shape class up to 10⁻² higher, because E_h depends on where the vertices sit along the
  surface; docs/reproduce/stability.md).
``energy_spread`` = max − min of e_total over the state and its valid kicks: the error bar
that the landscape's flatness puts on the state's energy.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

from ..errors import InputError
from ..io import read_checkpoint
from ..params import RunParams
from ..summary import Summary
from .options import StabilityOptions, StudyResult
from .sweep import as_float, invalid_reason, read_summary, run_grid, write_csv

__all__ = [
    "STABILITY_COLUMNS",
    "Kick",
    "StabilityOptions",
    "base_state",
    "kick_params",
    "kick_records",
    "stability",
    "stability_rows",
    "stability_verdict",
]

STABILITY_COLUMNS = [
    "kick",
    "e_total",
    "delta_e_total",
    "shape_class",
    "axisymmetry_deviation",
    "converged",
    "self_intersections",
    "n_steps",
    "wall_s",
    "status",
    "run_dir",
    "e_b",
    "min_angle_deg",
    "n_vertices",
]
# the ramp back from the kicked shape's A, V to the targets (the kick changes them by ~1e-3)
KICK_RAMP_STEPS = 10


def kick_name(k: int) -> str:
    """The directory of kick ``k``: 'kick_3' (kick 0: the control)."""
    return f"kick_{k}"


def base_state(run_dir: str) -> tuple[Summary, RunParams]:
    """The summary and the parameters of the run in ``run_dir``.

    Raises:
        InputError: unless it is a converged state without self-intersections, with its
            shape.vtu and checkpoint.
    """
    s = read_summary(run_dir)
    if s is None:
        raise InputError(f"{run_dir}: no summary.json (not a finished run directory)")
    if not _valid(s):
        raise InputError(
            f"{run_dir}: a stability test needs a converged run without "
            f"self-intersections; this one: {invalid_reason(s)}"
        )
    if not os.path.exists(os.path.join(run_dir, "shape.vtu")):
        raise InputError(f"{run_dir}: no shape.vtu")
    return s, RunParams.from_dict(read_checkpoint(run_dir)[3])


def kick_params(
    p: RunParams, run_dir: str, k: int, amplitude: float, max_steps: int | None = None
) -> RunParams:
    """The run's parameters, started from its shape.vtu as it is, kicked with seed ``k``."""
    p = p.replace(
        "initial",
        mesh=os.path.join(os.path.abspath(run_dir), "shape.vtu"),
        keep_size=True,
        refine=0,
        shape="sphere",
        perturb=amplitude,
        perturb_seed=k,
    )
    st = {"ramp_steps": KICK_RAMP_STEPS, "start_phase": "normal"}
    if max_steps is not None:
        st["max_steps"] = max_steps
    return p.replace("stepper", **st).replace("output", picture=False)


def _valid(s: Summary | None) -> bool:
    """Ended normally, converged, without self-intersections (``sweep.invalid_reason``)."""
    return invalid_reason(s) is None


@dataclass(frozen=True)
class Kick:
    """One relaxed kick (``k`` = 0: the unkicked control), its summary beside the state's.

    ``delta_e_total`` = e_total(kick) − e_total(state), 8πκ (None: the kick has no e_total;
    then it is not valid).
    """

    k: int
    summary: Summary
    delta_e_total: float | None
    run_dir: str

    @property
    def valid(self) -> bool:
        """The kick's run ended valid (``sweep.invalid_reason``), with an e_total."""
        return _valid(self.summary) and self.delta_e_total is not None

    @property
    def change(self) -> float:
        """``delta_e_total`` as a number (NaN when there is none)."""
        return as_float(self.delta_e_total)

    @property
    def e_total(self) -> float:
        """e_total of the kick's final shape, 8πκ (NaN when there is none)."""
        return as_float(self.summary.energies.e_total)

    @property
    def shape_class(self) -> str | None:
        """The class of the kick's final shape."""
        return self.summary.shape.shape_class

    def row(self) -> dict:
        """The kick's row of stability.csv and stability.json (``STABILITY_COLUMNS``)."""
        s = self.summary
        c = s.convergence
        return {
            "kick": self.k,
            "e_total": s.energies.e_total,
            "delta_e_total": self.delta_e_total,
            "shape_class": self.shape_class,
            "axisymmetry_deviation": s.shape.axisymmetry_deviation,
            "converged": c.converged,
            "self_intersections": s.contact.self_intersections,
            "n_steps": c.n_steps,
            "wall_s": c.wall_s,
            "status": c.status,
            "run_dir": self.run_dir,
            "e_b": s.energies.e_b,
            "min_angle_deg": s.mesh.min_angle_deg,
            "n_vertices": s.mesh.n_vertices,
        }


def kick_records(base: Summary, summaries: dict, out: str) -> list[Kick]:
    """The kicks of ``summaries`` ({k: Summary}, in ``OUT/kick_k``) beside the state ``base``."""
    kicks = []
    for k, s in summaries.items():
        s = s or Summary()
        e = s.energies.e_total
        delta = e - as_float(base.energies.e_total) if isinstance(e, (int, float)) else None
        kicks.append(Kick(k, s, delta, os.path.join(out, kick_name(k))))
    return kicks


def stability_rows(base: Summary, summaries: dict, out: str) -> list[dict]:
    """One row per kick: its end beside the state's (``delta_e_total``; ``Kick.row``)."""
    return [kick.row() for kick in kick_records(base, summaries, out)]


def stability_verdict(
    base: Summary, kicks: list[Kick], energy_tol: float, control: Kick | None = None
) -> dict:
    """The verdict of the module docstring, its reason, and the energy spread.

    ``control`` is the unkicked restart, which must come back too for ``stable``.
    """
    valid = [r for r in kicks if r.valid]
    energies = [as_float(base.energies.e_total)] + [r.e_total for r in valid]
    verdict, reason = _verdict(base, kicks, valid, energy_tol, control)
    return {
        "verdict": verdict,
        "reason": reason,
        "energy_spread": max(energies) - min(energies),
        "lowest_e_total": min(energies),
    }


def _verdict(
    base: Summary, kicks: list[Kick], valid: list[Kick], energy_tol: float, control: Kick | None
) -> tuple[str, str]:
    """(verdict, reason) by the rule of the module docstring, its cases in that order."""
    cls = base.shape.shape_class
    moved = [
        r
        for r in valid
        if r.change < -energy_tol or (r.shape_class != cls and r.change <= energy_tol)
    ]
    if moved:
        low = min(moved, key=lambda r: r.e_total)
        return "unstable", (
            f"kick {low.k} ended {low.shape_class}, e_total "
            f"{low.delta_e_total:+.2e} from the state's"
        )
    if control is not None and not (
        control.valid and abs(control.change) <= energy_tol and control.shape_class == cls
    ):
        end = (
            f"{control.shape_class}, e_total {control.delta_e_total:+.2e} from the state's"
            if control.valid
            else str(control.summary.convergence.status)
        )
        return "undecided", f"the unkicked restart (kick 0) does not stay: it ended {end}"
    if len(valid) < len(kicks):
        return "undecided", (
            f"{len(kicks) - len(valid)} of {len(kicks)} kicks did not converge "
            "without self-intersections"
        )
    if any(r.change > energy_tol for r in valid):
        return "undecided", (
            f"a kick ended more than {energy_tol:g} above the state: the "
            "relaxation does not resolve it"
        )
    return "stable", f"every kick came back to {cls} within {energy_tol:g} in e_total"


def _held_targets(s: Summary) -> tuple:
    """(a, v) a run held: its targets, or its final values where a target is missing or null."""
    c = s.constraints
    return (c.a if c.a_target is None else c.a_target, c.v if c.v_target is None else c.v_target)


def stability_figure(
    base: Summary, kicks: list[Kick], verdict: dict, energy_tol: float, png: str
) -> str:
    """Draw Δe_total of each kick and the band ±δ into ``png``.

    Filled: same class as the state, open: another class; crosses: not valid.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    ax.axhspan(-energy_tol, energy_tol, color="0.9", label=f"±δ = {energy_tol:g}")
    ax.axhline(0.0, color="0.5", lw=0.8)
    for r in kicks:  # (the control, kick 0, is drawn at k = 0 like the kicks)
        if r.delta_e_total is None:
            continue
        if not r.valid:
            ax.plot(r.k, r.delta_e_total, "kx")
        else:
            same = r.shape_class == base.shape.shape_class
            ax.plot(
                r.k, r.delta_e_total, "o", mfc="C0" if same else "none", mec="C0" if same else "C3"
            )
            ax.annotate(
                f"{r.shape_class or '?'} {r.delta_e_total:+.1e}",
                (r.k, r.delta_e_total),
                fontsize=7,
                xytext=(4, 3),
                textcoords="offset points",
            )
    ax.set_xticks([r.k for r in kicks])
    ax.margins(x=0.3)
    ax.set_xlabel("kick (seed; 0: the unkicked control)")
    ax.set_ylabel("e_total(kick) − e_total(state)")
    a, v = _held_targets(base)
    ax.set_title(
        f"(a, v) = ({a:g}, {v:g}), {base.shape.shape_class}: {verdict['verdict']}", fontsize=9
    )
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return png


def stability(opts: StabilityOptions) -> StudyResult:
    """Kick, relax, compare (module docstring).

    Writes ``OUT/stability.json`` (the verdict, the control and the kicks), ``stability.csv``
    (kick 0: the control) and ``stability.png``; OUT is ``opts.out`` or RUN_DIR/stability.

    Returns:
        The rows of the control and the kicks; ``ok`` if every one is valid.

    Raises:
        InputError: ``opts.run_dir`` is not a converged state (``base_state``).
    """
    run_dir = opts.run_dir
    base, p = base_state(run_dir)
    out = opts.out or os.path.join(run_dir, "stability")

    def make(k):
        return kick_params(p, run_dir, k, opts.amplitude if k else 0.0, opts.max_steps)

    kicks = kick_records(
        base, run_grid(list(range(0, opts.kicks + 1)), make, out, opts.workers, name=kick_name), out
    )
    control, *kicked = kicks
    verdict = stability_verdict(base, kicked, opts.energy_tol, control)
    all_rows = [kick.row() for kick in kicks]
    report = {
        "run_dir": run_dir,
        "a": base.constraints.a_target,
        "v": base.constraints.v_target,
        "amplitude": opts.amplitude,
        "energy_tol": opts.energy_tol,
        "state": _state(base),
        **verdict,
        "control": all_rows[0],
        "kicks": all_rows[1:],
    }
    files = tuple(os.path.join(out, f"stability.{ext}") for ext in ("json", "csv", "png"))
    with open(files[0], "w") as f:
        json.dump(report, f, indent=1)
    write_csv(all_rows, files[1], STABILITY_COLUMNS)
    stability_figure(base, kicks, verdict, opts.energy_tol, files[2])
    message = (
        f"stability of {run_dir}: {verdict['verdict']} ({verdict['reason']}); e_total "
        f"{base.energies.e_total:.7f}, spread {verdict['energy_spread']:.2e} over the state "
        f"and its valid kicks; {files[0]}"
    )
    return StudyResult(
        ok=all(kick.valid for kick in kicks), rows=all_rows, files=files, message=message
    )


def _state(s: Summary) -> dict:
    """The state's entry of stability.json: its energies, class, roundness and mesh."""
    return {
        "e_total": s.energies.e_total,
        "e_b": s.energies.e_b,
        "shape_class": s.shape.shape_class,
        "axisymmetry_deviation": s.shape.axisymmetry_deviation,
        "n_vertices": s.mesh.n_vertices,
        "min_angle_deg": s.mesh.min_angle_deg,
    }
