"""How the studies print an energy: ``1.9760 ± 0.0004`` when its error is known, bare if not.

The digits are those of ``analysis.error_estimate.plus_minus``, the rule ``run`` and ``table1``
print e_b by: the error rounded up at its first significant decimal (at least the fourth), the
value at the same decimal. This module adds what a table or a log line needs around it: its own
format for a value without an error bar, and its mark for a value that is missing.
"""

from __future__ import annotations

import math

from ..analysis.error_estimate import plus_minus

__all__ = ["energy_text"]


def energy_text(value, error, bare: str = ".4f", missing: str = "—") -> str:
    """``value ± error`` by ``plus_minus``; ``value`` in ``bare`` format when ``error`` is unknown.

    Args:
        value: the energy (e_b or e_total, in units of 8πκ); None or a non-number: ``missing``.
        error: its estimated discretisation error (e_b_error, e_total_error), ≥ 0; None or
            non-finite: no error bar.
        bare: the format of a value without an error bar (the table's or log line's own).
        missing: the text of a missing value.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return missing
    if isinstance(error, bool) or not isinstance(error, (int, float)) or not math.isfinite(error):
        return format(value, bare)
    return plus_minus(value, error)
