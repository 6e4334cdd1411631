"""What a run starts from: the starting surface, and the checks that refuse a bad start.

Growth protocol (confined runs): start from the unit sphere (area 4π, touching the container)
with a small inward Gaussian dimple at the +z pole (``initial.seed_depth``, default 0.2 of the
radius, width 0.35 rad; it selects one axisymmetric invagination; ``initial.seed_aspect`` > 1
stretches it into a trough along x, widths 0.35·√aspect × 0.35/√aspect, the seed of the
symmetry-broken branch), then move the targets linearly from the start's (A, V) to
(a·4π, v·4π/3) over ``stepper.ramp_steps`` steps while the flow relaxes, then relax at fixed
targets to stationarity. Free runs start from the spheroid of the target reduced volume at the
target area, so no ramp is needed. A mesh start is scaled to the target area, unless
``initial.keep_size`` (continuation from a neighbouring state: no seed, and the ramp carries
A and V from the mesh's values to the targets). ``initial.perturb`` > 0 adds a smooth normal
displacement of that largest size to the start (a stability test: does a relaxed state come
back after a small kick?).

``start`` gives (x, cells, stepper state or None, contact h) of a new run, a restart or a
``--from`` run; ``simulation.prepare`` builds the model on it.
"""

from __future__ import annotations

import logging
import math
import os

import numpy as np
from scipy.optimize import brentq

from .errors import InputError
from .geometry import surface
from .geometry.intersection import count_self_intersections
from .geometry.remesh import refine_uniform
from .io import CHECKPOINT, read_checkpoint, read_summary, read_surface, source_checkpoint
from .model.contact import SelfContact
from .params import ContactParams, RunParams
from .solve.step_records import StepState

log = logging.getLogger(__name__)


def refined_start(x, cells, times: int, contact: ContactParams):
    """``times`` uniform refinements of x (N,3), cells (T,3) at curved midpoints.

    Curved midpoints smooth a grown shape's creases. With self-contact on, midpoints are flat
    within one edge of where two sheets are within the barrier range d̂ = ``contact.distance`` ·
    mean edge (a gap must not close), and flat everywhere if the curved ones still make the
    surface intersect itself.
    """
    if not contact.enabled:
        return refine_uniform(x, cells, times)
    h = float(surface.edge_lengths(x, cells).mean())
    close = SelfContact(contact, h=h).points_closer_than(x, cells, 1.0)
    y, c = refine_uniform(x, cells, times, flat_near=(close, h))
    if count_self_intersections(y, c):
        log.info("curved refinement intersects itself; flat midpoints everywhere")
        return refine_uniform(x, cells, times, curved=False)
    return y, c


def initial_surface(p: RunParams) -> tuple[np.ndarray, np.ndarray]:
    """The starting surface (x, cells) for the parameters (see the module docstring)."""
    ini, tg = p.initial, p.target
    if ini.mesh:
        x, cells = read_surface(ini.mesh)
    else:
        x, cells = surface.icosphere(ini.start_level)
    if ini.shape != "sphere":
        c = x - x.mean(0)
        unit = c / np.linalg.norm(c, axis=1).mean()
        stretch = lambda aspect: unit * np.array([1.0, 1.0, aspect])
        aspect = ini.aspect
        if aspect is None:
            # the spheroid *mesh* of the target ν (the smooth formula's aspect, corrected for the
            # polyhedron), so that a free run starts on its constraints and needs no ramp
            nu = tg.reduced_volume if tg.reduced_volume is not None else 0.9
            guess = surface.spheroid_aspect(min(nu, 0.999999), ini.shape)
            lo, hi = (
                (1.0 + 1e-9, 2 * guess) if ini.shape == "prolate" else (0.5 * guess, 1.0 - 1e-9)
            )
            f = lambda a: surface.reduced_volume(stretch(a), cells) - nu
            if f(lo) * f(hi) < 0:
                aspect = brentq(f, lo, hi, xtol=1e-14)
            else:
                aspect = guess
        x = stretch(aspect)
    if ini.refine:
        x, cells = refined_start(x, cells, ini.refine, p.contact)
    if ini.seed_depth > 0 and p.container.enabled and ini.shape == "sphere" and not ini.keep_size:
        c = x - x.mean(0)
        r = np.linalg.norm(c, axis=1)
        theta = np.arccos(np.clip(c[:, 2] / r, -1, 1))
        phi = np.arctan2(c[:, 1], c[:, 0])
        wx, wy = 0.35 * np.sqrt(ini.seed_aspect), 0.35 / np.sqrt(ini.seed_aspect)
        g = np.exp(-0.5 * theta**2 * (np.cos(phi) ** 2 / wx**2 + np.sin(phi) ** 2 / wy**2))
        x = x.mean(0) + c * (1 - ini.seed_depth * g)[:, None]
    if ini.keep_size:  # continuation: the ramp carries A and V from the shape's to the targets
        pass
    elif p.container.enabled and ini.shape == "sphere" and not ini.mesh:
        scale = p.container.radius * np.sqrt(
            4 * np.pi / surface.surface_area(*surface.icosphere(ini.start_level))
        )
        x = x * scale  # the unit sphere: touches the container, grows by the ramp
    else:
        x = x * np.sqrt(tg.area / surface.surface_area(x, cells))
    return x, cells


def perturbed_start(p: RunParams, x, cells) -> np.ndarray:
    """The start x (N,3) kicked by ``initial.perturb`` (``surface.smooth_normal_perturbation``).

    Refused if the kick makes the surface intersect itself. Applied after the model's lengths
    (the contact h) are fixed from the unkicked start, so the kick changes the shape only.
    """
    ini = p.initial
    if ini.perturb <= 0:
        return x
    x = surface.smooth_normal_perturbation(x, cells, ini.perturb, ini.perturb_seed)
    if count_self_intersections(x, cells):
        raise InputError(
            f"the perturbation of size {ini.perturb:g} makes the starting surface "
            "intersect itself; give a smaller --perturb"
        )
    return x


def contact_length(p: RunParams, x, cells) -> float:
    """The length h of the self-contact range d̂ = distance·h (units R).

    ``contact.length`` if set; for a ``--mesh`` start written by a run (its checkpoint beside
    it), that run's h times the start's mean edge over the file's (1 for ``--keep-size``; ½ per
    ``--refine``); otherwise the start's mean edge. A continuation from a run's shape.vtu thus
    keeps its model: with the mean edge of a grown level-3 (1.6, 0.7) state instead (5 %
    longer), the same state converged 7.4e-4 higher in e_total, the size of the gaps between
    competing states at level 4.
    """
    if p.contact.length > 0:
        return p.contact.length
    mean_edge = float(surface.edge_lengths(x, cells).mean())
    mesh = p.initial.mesh
    source = os.path.dirname(os.path.abspath(mesh)) if mesh else ""
    if mesh and os.path.exists(os.path.join(source, CHECKPOINT)):
        h = read_checkpoint(source)[2].get("contact_h", 0.0)
        if h > 0:
            x_file, cells_file = read_surface(mesh)
            h *= mean_edge / float(surface.edge_lengths(x_file, cells_file).mean())
            log.info(
                "self-contact length h = %.6g: the one of the run %s, which wrote the start mesh",
                h,
                source,
            )
            return h
    return mean_edge


def check_feasible(p: RunParams, x, cells) -> None:
    """Reject targets no polyhedron with this many vertices can reach."""
    nu = p.target.reduced_volume
    if nu is None:
        return
    n = len(x)
    level = int(np.clip(round(np.log((n - 2) / 10) / np.log(4)), 0, 7))
    nu_max = surface.reduced_volume(*surface.icosphere(level))
    if nu > nu_max:
        raise InputError(
            f"reduced volume {nu:.6g} cannot be reached by a polyhedron with {n} vertices "
            f"(the icosphere of that size has {nu_max:.6f}); hold the area only "
            f"(omit --volume) or lower v"
        )


#: a start mesh whose farthest vertex lies beyond this many container radii is refused
#: (unless ``initial.allow_bad_start``); beyond 1 + ``START_OUTSIDE_WARN`` it is reported
START_OUTSIDE_REFUSE, START_OUTSIDE_WARN = 1.5, 0.05


def check_start_mesh(p: RunParams, x, cells) -> None:
    """Refuse a mesh start x (N,3), cells (T,3) that crosses itself or lies far outside.

    Both are accepted with ``initial.allow_bad_start`` (logged). The messages give the number
    of crossing triangle pairs, the largest radius and how many vertices lie outside.
    """
    ini, bad = p.initial, []
    crossings = int(count_self_intersections(x, cells))
    if crossings:
        bad.append(f"the starting shape intersects itself ({crossings} crossing triangle pairs)")
    if p.container.enabled:
        R = p.container.radius
        r = np.linalg.norm(x, axis=1)
        outside = int(np.sum(r > R * (1 + START_OUTSIDE_WARN)))
        far = f"max radius {r.max():.4g} (container radius {R:g}), {outside} of {len(x)} vertices"
        if r.max() > START_OUTSIDE_REFUSE * R:
            bad.append(f"the starting shape lies far outside the container: {far} outside")
        elif outside:
            log.warning("the starting shape reaches outside the container: %s outside", far)
    if bad and ini.allow_bad_start:
        log.warning("%s: run anyway (allow_bad_start)", "; ".join(bad))
    elif bad:
        raise InputError(
            f"{'; '.join(bad)}; repair or move the mesh {ini.mesh}, or give --allow-bad-start "
            "to run it anyway"
        )


def start(p: RunParams, restart: str | None):
    """(x, cells, stepper state or None, contact h) of a new run or of a restart."""
    p.check_consistent()
    if restart:
        x, cells, state_d, _ = read_checkpoint(restart)
        state = StepState(**state_d)
        contact_h = state.contact_h or float(surface.edge_lengths(x, cells).mean())  # older ckpt
        return x, cells, state, contact_h
    if p.initial.from_run:  # a converged neighbour, as it is (its model's contact length)
        source, coarse = p.initial.from_run, p.initial.coarse_level
        if not os.path.exists(os.path.join(source, CHECKPOINT)):
            raise InputError(f"--from {source}: no checkpoint.npz (not a run directory)")
        x, cells, state_d, _ = read_checkpoint(source_checkpoint(source, coarse))
        if coarse is None:
            warn_if_not_the_result(source, len(x))
        mean_edge = float(surface.edge_lengths(x, cells).mean())
        return x, cells, None, p.contact.length or state_d.get("contact_h") or mean_edge
    x, cells = initial_surface(p)
    if p.initial.mesh:
        check_start_mesh(p, x, cells)
    contact_h = contact_length(p, x, cells)
    x = perturbed_start(p, x, cells)
    check_feasible(p, x, cells)
    return x, cells, None, contact_h


def warn_if_not_the_result(source: str, n_vertices: int) -> None:
    """Warn when ``source``'s checkpoint (n_vertices) is not the state its summary reports.

    A coarse-level run made before refined results were checkpointed left its coarse level's.
    """
    reported = read_summary(source).get("n_vertices")
    if reported is not None and reported != n_vertices:
        log.warning(
            "--from %s: its checkpoint holds %d vertices, its result %d (a coarse level's state "
            "from an older run); starting from the checkpoint",
            source,
            n_vertices,
            reported,
        )


def check_gaps_open(p: RunParams, contact: SelfContact, x, cells) -> None:
    """Refuse a start x (N,3), cells (T,3) that the self-contact barrier cannot separate.

    With self-contact on, a start that intersects itself or has touching sheets (an infinite
    barrier energy) has no gap for the barrier to keep open.
    """
    if p.contact.enabled and (
        count_self_intersections(x, cells) or not math.isfinite(contact.energy(x, cells))
    ):
        raise InputError(
            "the starting shape intersects itself or has touching sheets, which the "
            "self-contact barrier cannot separate; start from a shape with open gaps"
        )
