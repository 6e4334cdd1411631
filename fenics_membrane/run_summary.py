"""The summary of a relaxed run: summary.json's fields measured on its final state.

``summarise(prep, rel)`` → ``summary.Summary``: energies (e_b = E_h/8π, e_total with the wall,
contact and hinge penalties), area, volume and multipliers, mesh quality, how the run ended, the
Newton finish and its stability, and the shape analysis of a confined shape (L1…h3, class).
Fields: docs/outputs.md. ``reanalyse(run_dir)`` redoes the shape fields of a finished run.

    summary = summarise(prep, rel)          # prep, rel: simulation.prepare, simulation.relax
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import time
from dataclasses import fields
from typing import TYPE_CHECKING

from .analysis.classify import classify_shape
from .analysis.measures import measure_shape
from .errors import InputError
from .finish import NewtonFinish
from .geometry import surface
from .geometry.intersection import count_self_intersections
from .io import load_run
from .summary import (
    Constraints,
    Contact,
    Convergence,
    Energies,
    MeshQuality,
    Provenance,
    Shape,
    Summary,
)

if TYPE_CHECKING:
    from .simulation import Prepared, Relaxed

log = logging.getLogger(__name__)


def shape_report(x, cells, container_radius: float = 1.0) -> dict:
    """The summary's shape fields of a confined shape x (N,3), cells (T,3).

    ``measurements`` (L1…h3), ``axisymmetry_deviation``, ``invagination``, ``shape_analysis``
    (axis, profile, classification details), ``shape_class``; lengths in the container radius.
    """
    shape = measure_shape(x, cells, container_radius=container_radius)
    rep = {
        "measurements": shape["measurements"],
        "axisymmetry_deviation": shape["axisymmetry_deviation"],
        "invagination": shape["invagination"],
        "shape_analysis": {
            k: shape[k]
            for k in ("reason", "axis", "measurements_spread", "profile", "split_azimuths")
        },
    }
    cls = classify_shape(x, cells, shape, container_radius=container_radius)
    rep["shape_class"] = cls.pop("shape_class")
    rep["shape_analysis"]["classification"] = cls
    return rep


def reanalyse(run_dir: str, container_radius: float = 1.0) -> dict:
    """Recompute the shape fields of a finished run from its shape.vtu and rewrite summary.json.

    For a run analysed before the analysis changed; returns the new summary (flat, by JSON name).
    """
    run = load_run(run_dir)
    if not run["summary"]:
        raise InputError(f"no summary.json in {run_dir}")
    try:
        summary = Summary.from_json(run["summary"])
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"summary.json in {run_dir} is not a run summary: {e!r}") from None
    summary = summary.replace(**shape_report(run["x"], run["cells"], container_radius))
    summary.write(os.path.join(run_dir, "summary.json"))
    return summary.to_json()


def order_report(prep: Prepared, rel: Relaxed) -> dict:
    """The held Q and the profile's slope de_total/dQ* = −λ_Q/8π (λ fitted at the final shape)."""
    order, lam = prep.order, rel.multipliers
    return {
        "quadrupole": order.value(rel.x, rel.cells),
        "target": order.target,
        "multiplier": float(lam[-1]),
        "de_total_dQ": -float(lam[-1]) / (8 * math.pi),
        "axis": order.axis.tolist(),
        "direction": order.e1.tolist(),
        "rotations": prep.p.quadrupole.rotations,
    }


def measured_terms(prep: Prepared, rel: Relaxed) -> tuple[Energies, Contact]:
    """The energies and the wall, contact and hinge reports of the final shape."""
    container, contact, hinge = prep.terms
    x, cells, st = rel.x, rel.cells, rel.state
    e_b = rel.model.energy(x, rel.kappa) / (8 * math.pi)
    wall, sheets = container.energy(x, cells), contact.energy(x, cells)  # sheets: 0 when off
    hinges = hinge.report(x, cells)
    h = hinges.pop("hinge_energy")
    # the energy the run minimises, in the units of e_b: branches at one (a, v) are compared by
    # it (a state pressed into the soft wall pays there what a folded one pays in bending)
    energies = Energies(
        e_b=e_b,
        e_total=e_b + (wall + sheets + h) / (8 * math.pi),
        container_energy=wall,
        contact_energy=sheets,
        hinge_energy=h,
    )
    return energies, Contact(
        **container.report(x, cells),
        contact_enabled=prep.p.contact.enabled,
        contact_h=st.contact_h,
        **contact.report(x, cells),
        **hinges,
    )


def shape_records(prep: Prepared, rel: Relaxed) -> tuple[Constraints, MeshQuality]:
    """Area, volume, multipliers and the mesh quality of the final shape."""
    p, x, cells, st = prep.p, rel.x, rel.cells, rel.state
    angles = surface.triangle_angles_deg(x, cells)
    A, V = surface.surface_area(x, cells), surface.enclosed_volume(x, cells)
    constraints = Constraints(
        a=A / (4 * math.pi),
        v=V / (4 * math.pi / 3),
        a_target=p.target.a,
        v_target=p.target.v,
        reduced_volume=surface.reduced_volume(x, cells),
        tension=st.tension,
        pressure=st.pressure,
    )
    mesh = MeshQuality(
        n_vertices=len(x),
        min_angle_deg=float(angles.min()),
        max_angle_deg=float(angles.max()),
        remeshes=st.remeshes,
        remesh_energy_jumps=st.remesh_jumps,
    )
    return constraints, mesh


def convergence_record(prep: Prepared, rel: Relaxed) -> Convergence:
    """How the run ended, its stationarity (last step's and recomputed) and timings."""
    p, st = prep.p, rel.state
    return Convergence(
        status=rel.status,
        converged=bool(st.converged and rel.status == "finished"),
        stationarity=rel.stationarity,
        step_stationarity=st.stationarity,
        tol=p.stepper.tol,
        n_steps=st.step,
        n_rejected=st.rejected,
        scheme=p.stepper.scheme,
        phase=st.phase,
        wall_s=time.perf_counter() - prep.t_start,
        setup_s=prep.t_setup,
        stepping_s=rel.t_run,
        finish=p.stepper.finish,
        growth=p.stepper.growth,
    )


#: the summary fields of the Newton finish, left out of a flow-finished run's summary
NEWTON_FIELDS = frozenset(
    {"newton_iterations", "newton_factorisations", "newton_history", "newton_converged"}
    | {"newton_s", "stability"}
)
#: the summary fields of a continuation path, left out of a ramp run's summary
PATH_FIELDS = frozenset(
    {"continuation_points", "continuation_factorisations", "continuation_s", "bifurcations"}
    | {"continuation_fallback"}
)


def newton_record(convergence: Convergence, newton: NewtonFinish | None):
    """(convergence with the Newton finish's and the path's fields, the fields left out)."""
    if newton is None:
        return convergence, NEWTON_FIELDS | PATH_FIELDS
    if newton.path is not None:
        convergence = dataclasses.replace(convergence, **newton.path)
    filled = dataclasses.replace(
        convergence,
        newton_iterations=newton.iterations,
        newton_factorisations=newton.factorisations,
        newton_history=newton.history,
        newton_converged=newton.converged,
        newton_s=newton.seconds,
        stability=newton.stability,
    )
    return filled, frozenset() if newton.path is not None else PATH_FIELDS


def summarise(prep: Prepared, rel: Relaxed) -> Summary | None:
    """The run's Summary on rank 0 of its communicator, None on the others.

    ``converged`` tests the last step's stationarity; ``stationarity`` is recomputed at the
    final shape (BGN measure, least-squares multipliers), comparable across runs. A final shape
    that intersects itself is flagged ``valid: false``: it is never a result.
    """
    constraints, mesh = shape_records(prep, rel)
    energies, contact = measured_terms(prep, rel)
    convergence = convergence_record(prep, rel)
    convergence, newton_fields = newton_record(convergence, rel.newton)
    held = prep.order is not None
    shape = Shape(order_parameter=order_report(prep, rel) if held else None)
    unset = {"self_intersections", "valid"} | newton_fields
    unset |= {f.name for f in fields(Shape)} - ({"order_parameter"} if held else set())
    summary = Summary(
        energies,
        constraints,
        convergence,
        mesh,
        contact,
        shape,
        Provenance(n_ranks=prep.comm.size),
        absent=frozenset(unset),
    )
    if prep.comm.rank != 0:  # the analysis is deterministic numpy on replicated data: done once
        return None
    x, cells = rel.x, rel.cells
    crossings = int(count_self_intersections(x, cells))
    if crossings:
        log.warning("final shape has %d intersecting triangle pairs: not a valid result", crossings)
    summary = summary.replace(
        self_intersections=crossings, valid=crossings == 0 and convergence.converged
    )
    if prep.p.container.enabled:
        summary = summary.replace(**shape_report(x, cells, prep.p.container.radius))
    return summary
