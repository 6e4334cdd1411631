"""Two-level error bars of an energy and their printed form ``1.9760 ± 0.0004`` (numpy only).

With the discretisation error O(h²), h halved per level, the error ratio per level is r = 4;
the bounds take r = ``BOUND_RATIO`` = 3, a margin below the ratios measured against the
axisymmetric reference (docs/design/error_bars.md):

    |e_h − e*| ≤ |Δ|·r/(r − 1),   |e_{h/2} − e*| ≤ |Δ|/(r − 1),   Δ = e_{h/2} − e_h,
    e* ≈ e_{h/2} + Δ/3                                    (Richardson, order 2).
"""

from __future__ import annotations

import math

#: error ratio per level assumed by the bounds (measured 3.98 free, ≥ 4.4 confined)
BOUND_RATIO = 3.0
#: error ratio per level of the extrapolated value (order 2, h halved)
EXTRAPOLATION_RATIO = 4.0


def richardson(
    e_coarse: float, e_fine: float, ratio: float = BOUND_RATIO
) -> tuple[float, float, float]:
    """(bound of |e_coarse − e*|, bound of |e_fine − e*|, extrapolated e*) of levels h, h/2.

    Args:
        e_coarse: the energy at mesh size h.
        e_fine: the energy at h/2, the same problem.
        ratio: r > 1, the error ratio per level the bounds assume.

    Returns:
        |Δ|·r/(r − 1), |Δ|/(r − 1) and e_fine + Δ/(``EXTRAPOLATION_RATIO`` − 1),
        Δ = e_fine − e_coarse, in the energies' unit.
    """
    if not ratio > 1:
        raise ValueError(f"the error ratio per level must be > 1, got {ratio}")
    d = e_fine - e_coarse
    return (
        abs(d) * ratio / (ratio - 1),
        abs(d) / (ratio - 1),
        e_fine + d / (EXTRAPOLATION_RATIO - 1),
    )


def plus_minus(value: float, error: float | None, digits: int = 4) -> str:
    """``value ± error`` with both at the error's first significant decimal (≥ ``digits``).

    The error is rounded up, never down: ``plus_minus(1.97603, 0.00031)`` is
    ``'1.9760 ± 0.0004'``. No (or a non-finite) error: the value alone at ``digits`` decimals.
    """
    if error is None or not math.isfinite(error):
        return f"{value:.{digits}f}"
    d = digits if error <= 0 else max(digits, math.ceil(-math.log10(error) - 1e-12))
    up = math.ceil(error * 10**d - 1e-9) / 10**d
    return f"{value:.{d}f} ± {up:.{d}f}"
