r"""Surface Evolver input for the fenics_membrane model: datafile, relaxation script, log parsing.

The model in Evolver's terms (docs/method.md §0 and §2.1 for the fenics_membrane side):

* bending: ``quantity bend energy method star_perp_sq_mean_curvature``, Σ_v H_v² A_v ≈ ∫H² dA,
  i.e. bend = E/2 with E = ∫2H² dA;
* soft wall: ``quantity wall energy modulus μ_c/4 method facet_scalar_integral`` of
  g² = max(0, |x| − R)², i.e. wall = P_c/2 with P_c = (μ_c/2)∫g² dA, so Evolver's total
  energy is (E + P_c)/2 and e_total = (E + P_c)/8π = total/4π, e_b = bend/4π;
* area ``fixed`` by a ``facet_area`` quantity, volume by the body: both Lagrange-multiplier
  constraints, as in fenics_membrane.

``vertex_scalar_integral`` would be a plain sum over vertices (no area weight), hence the facet
integral. It is evaluated by Gaussian quadrature inside each flat facet, whereas fenics_membrane
lumps g² to the vertices (P_c^h = (μ_c/2) Σ_k m_k g_k²); the two agree to O(h²) (on a sphere of
radius 1.05 both converge to the continuum value, the facet rule from below because facets sag
inside the sphere by ~h²/8R).
"""

from __future__ import annotations

import math
import re

import numpy as np

ETOL = 1e-8

EB_CMD = (
    r'eb := {printf "V=%d e_b=%.10f e_total=%.10f A=%.10f vol=%.10f clock=%.3f\n", '
    r"vertex_count, bend.value/(4*pi), total_energy/(4*pi), total_area, body[1].volume, clock}"
)
HCONV_CMD = r"""hconv := { olde := 1e30; hcnt := 0;
  while (abs(total_energy/(4*pi) - olde) > etol && hcnt < 40) do
  { olde := total_energy/(4*pi); hessian_seek; hcnt := hcnt + 1; };
  printf "hessian_seek x%d: ", hcnt; eb }"""
STAGE_RE = re.compile(r"V=(\d+) e_b=(\S+) e_total=(\S+) A=(\S+) vol=(\S+) clock=(\S+)")
HSEEK_RE = re.compile(r"hessian_seek x(\d+)")
WALL_RE = re.compile(r"^wall=(\S+)", re.M)


def signed_edges(cells: np.ndarray) -> tuple[list[tuple[int, int]], list[list[int]]]:
    """Evolver's edge list and faces as oriented edge loops.

    Args:
        cells: (F, 3) vertex indices (0-based), counter-clockwise seen from outside.

    Returns:
        edges: (a, b) 0-based vertex pairs, each undirected edge once; faces: per triangle the
        1-based edge ids of (v0→v1, v1→v2, v2→v0), negative where the edge runs b→a.
    """
    ids: dict[tuple[int, int], int] = {}
    edges: list[tuple[int, int]] = []

    def eid(a: int, b: int) -> int:
        if (b, a) in ids:
            return -ids[(b, a)]
        edges.append((a, b))
        ids[(a, b)] = len(edges)
        return len(edges)

    faces = [
        [eid(int(t[0]), int(t[1])), eid(int(t[1]), int(t[2])), eid(int(t[2]), int(t[0]))]
        for t in cells
    ]
    return edges, faces


def datafile_text(
    x: np.ndarray,
    cells: np.ndarray,
    a: float,
    v: float,
    wall_stiffness: float | None = None,
    radius: float = 1.0,
    comment: str = "",
) -> str:
    """The Evolver datafile of a closed surface with area a·4π and volume v·4π/3 held.

    Args:
        x: (N, 3) vertex positions.
        cells: (F, 3) triangles, counter-clockwise seen from outside (positive body volume).
        a: scaled area target, A* = a·4π.
        v: scaled volume target, V* = v·4π/3.
        wall_stiffness: fenics_membrane's μ_c; None: no wall (free vesicle). Evolver's modulus
            is μ_c/4 (module docstring).
        radius: the container radius R.
        comment: first line of the file.
    """
    edges, faces = signed_edges(cells)
    out = [f"// {comment}"] if comment else []
    out.append(f"parameter etol = {ETOL}")
    out.append("quantity bend energy method star_perp_sq_mean_curvature global")
    if wall_stiffness is not None:
        out.append(f"parameter mu_wall = {wall_stiffness / 4:.17g}  // mu_c/4")
        out.append(f"parameter r_wall = {radius:.17g}")
        out.append("quantity wall energy modulus mu_wall method facet_scalar_integral global")
        out.append("scalar_integrand: maximum(0, sqrt(x^2 + y^2 + z^2) - r_wall)^2")
    out.append(f"quantity farea fixed = {a * 4 * math.pi:.17g} method facet_area global")
    out.append("vertices")
    out += [f"{i + 1} {q[0]:.17g} {q[1]:.17g} {q[2]:.17g}" for i, q in enumerate(x)]
    out.append("edges")
    out += [f"{i + 1} {p + 1} {q + 1}" for i, (p, q) in enumerate(edges)]
    out.append("faces")
    out += [f"{i + 1} {t[0]} {t[1]} {t[2]} tension 0" for i, t in enumerate(faces)]
    out.append("bodies")
    body = " ".join(str(i + 1) for i in range(len(faces)))
    out.append(f"1 {body} volume {v * 4 * math.pi / 3:.17g}")
    return "\n".join(out) + "\n"


def script_text(n_refine: int, cg_steps: int = 100) -> str:
    """The relaxation script: converge, refine ``n_refine`` times (×4 faces each), final CG.

    ``g 20; V 2; u; hconv`` (20 conjugate-gradient steps, vertex averaging, equiangulation,
    ``hessian_seek`` until |Δe_total| < ETOL), then ``r; V 2; u; hconv`` per refinement, then
    ``g cg_steps; eb; hconv`` (tangential and normal motion; ``hessian_seek`` alone moves
    vertices along normals only).
    """
    lines = [EB_CMD, HCONV_CMD, "quiet on", "U", "g 20; V 2; u; hconv"]
    lines += ["r; V 2; u; hconv"] * n_refine
    lines += [f"g {cg_steps}; eb; hconv", "q", ""]
    return "\n".join(lines)


def energy_script_text(wall: bool) -> str:
    """A script printing the energies of the datafile's mesh as it is (bend, wall), then q."""
    lines = [EB_CMD, "eb", r'printf "bend=%.15g\n", bend.value']
    if wall:
        lines.append(r'printf "wall=%.15g\n", wall.value')
    return "\n".join(lines + ["q", ""])


def parse_stages(log: str) -> list[dict]:
    """The ``eb`` lines of an Evolver log: vertex count, e_b, e_total, area, volume, clock (s)."""
    return [
        dict(
            n=int(m[0]),
            e_b=float(m[1]),
            e_total=float(m[2]),
            area=float(m[3]),
            vol=float(m[4]),
            clock=float(m[5]),
        )
        for m in STAGE_RE.findall(log)
    ]
