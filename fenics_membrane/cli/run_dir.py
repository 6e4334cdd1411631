"""``run`` owns its output directory: one process at a time, one case unless told otherwise."""

from __future__ import annotations

import logging
import os

from ..errors import InputError

_CASE_SECTIONS = ("target", "initial", "container", "contact", "quadrupole")


def _case_differences(stored: dict, p) -> list[str]:
    """The case fields (``_CASE_SECTIONS``) in which a saved run's parameters differ from p's."""
    new = p.to_dict()
    diffs = []
    for sec in _CASE_SECTIONS:
        for name, value in new[sec].items():
            if sec == "quadrupole" and name in ("axis", "direction") and value is None:
                continue  # resolved on the start shape and saved: unset here is the same case
            old = stored.get(sec, {}).get(name, value)
            if old != value and not (isinstance(old, list) and list(value or []) == old):
                diffs.append(f"{sec}.{name} {old!r} there, {value!r} here")
    return diffs


def claim_out_dir(args, p) -> None:
    """Make sure ``run`` may write into its output directory (rank 0 checks).

    Not while another process writes there (its lock); not over the results of another case
    without ``--overwrite`` (which removes them first); a run of the same case is replaced, with
    a word. ``--restart`` into its own directory continues it.
    """
    from .. import io

    out = p.output.out
    io.make_run_dir(out)
    holder = io.lock_holder(out)
    if holder is not None:
        raise io.in_use_error(out, holder)
    restart = getattr(args, "restart", None)
    if restart and os.path.samefile(
        out, restart if os.path.isdir(restart) else os.path.dirname(restart) or "."
    ):
        return
    if getattr(args, "overwrite", False):
        io.clear_run_files(out)
        return
    stored = io.stored_case(out)
    if stored is None:
        return
    diffs = _case_differences(stored, p)
    if diffs:
        shown = "; ".join(diffs[:3]) + ("; …" if len(diffs) > 3 else "")
        raise InputError(
            f"output directory {out} holds a run of another case ({shown}); give "
            "--overwrite to replace it, --restart to continue it, or another --out"
        )
    logging.getLogger(__package__).warning(  # the command line's logger, fenics_membrane.cli
        "%s holds a run of the same case: its results are replaced (--restart %s continues it "
        "instead)",
        out,
        out,
    )
