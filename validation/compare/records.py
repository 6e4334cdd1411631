"""The cross-method report's records: one row per (case, method, level), and its arithmetic.

A record (``record``) has every column of ``COLUMNS``; the case names are ``free_case`` and
``confined_case``; ``mesh_size`` and ``richardson`` give the FEM's h and its extrapolation.
"""

from __future__ import annotations

import math

MEASURES = ("L1", "L2", "L3", "h1", "h2", "h3")
COLUMNS = (
    ["case", "method", "level", "e_b"]
    + list(MEASURES)
    + ["h", "n_points", "branch_reached", "converged", "error_bar", "source", "note"]
)
MU_C = 1e3


def richardson(e_coarse: float, e_fine: float, order: float = 2.0, ratio: float = 2.0) -> float:
    """Extrapolated value for an error C h^order when h shrinks by ``ratio`` from coarse to fine."""
    r = ratio**order
    return (r * e_fine - e_coarse) / (r - 1)


def mesh_size(level: int, a: float = 1.0) -> float:
    """Mesh size h of level L: the edge of an equilateral triangulation of area a·4π.

    With the icosphere's T = 20·4^L triangles, h = sqrt(4A/(√3 T)); it halves per level.
    """
    return math.sqrt(4 * 4 * math.pi * a / (math.sqrt(3) * 20 * 4**level))


def free_case(nu: float, branch: str) -> str:
    """Case name of the free vesicle at ν started on ``branch``: 'free_<branch>_nu<ν>'."""
    return f"free_{branch}_nu{nu:g}"


def confined_case(a: float, v: float) -> str:
    """Case name of the confined (a, v): 'confined_a<a>_v<v>'."""
    return f"confined_a{a:g}_v{v:g}"


def record(case, method, level, e_b, **kw) -> dict:
    """A report row: every column of COLUMNS, '' unless given; an unknown column is a KeyError."""
    r = {c: "" for c in COLUMNS}
    r.update(case=case, method=method, level=level, e_b=e_b)
    for k, val in kw.items():
        if k not in r:
            raise KeyError(f"unknown report column {k!r}")
        r[k] = val
    return r


def to_float(x) -> float:
    """``x`` as a float, nan when it is not a number ('' of an empty CSV cell, None)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")
