"""``run``'s parameters from its parsed options: a RunParams, refusing options that contradict.

An option of ``run`` is stored under the name ``section.field`` of the RunParams field it sets
(``run_options``); a given field replaces the field of the checkpoint, the ``--config`` file or
the defaults.
"""

from __future__ import annotations

import dataclasses
import os

from ..errors import InputError

# the RunParams sections in the order a run's options are applied (a bad value in an earlier
# section is the one reported)
RUN_SECTIONS = (
    "target",
    "initial",
    "container",
    "contact",
    "stepper",
    "solver",
    "quadrupole",
    "output",
)


def params_from_args(args):
    """The RunParams of ``run``.

    The checkpoint's (``--restart``), the ``--config`` file's or the defaults, with the field of
    every option given replaced (the section order of ``RUN_SECTIONS``).
    """
    from ..params import RunParams

    given = {sec: {} for sec in RUN_SECTIONS}
    for dest, value in vars(args).items():
        if "." in dest:
            section, name = dest.split(".")
            given[section][name] = value
    restart = getattr(args, "restart", None)
    _refuse_conflicts(args, given)
    _explicit_wins(given)
    if restart:
        from ..io import read_checkpoint

        p = RunParams.from_dict(read_checkpoint(restart)[3])
    else:
        config = getattr(args, "config", None)
        p = RunParams.from_toml(config) if config else RunParams()
    if restart and "out" not in given["output"]:
        given["output"]["out"] = (
            restart if os.path.isdir(restart) else os.path.dirname(restart) or "."
        )
    if "level" in given["initial"] and "mesh" not in given["initial"] and p.initial.mesh:
        raise InputError(
            f"--level sets an icosphere start, but the configuration starts from "
            f"the mesh {p.initial.mesh}: give one of them"
        )
    # every section replaced at once, then checked together (v against the container, ...)
    sections = {
        sec: dataclasses.replace(getattr(p, sec), **changes)
        for sec, changes in given.items()
        if changes
    }
    p = dataclasses.replace(p, **sections)
    p.check_consistent()
    return p


def _explicit_wins(given: dict) -> None:
    """An explicit on/off of contact or remeshing turns its automatic switch off."""
    if "remesh_min_angle_deg" in given["stepper"]:
        given["stepper"].setdefault("remesh_auto", False)
    if given["contact"].get("auto") is False:
        if given["contact"].get("enabled"):
            raise InputError("--contact and --no-contact: give one of them")
        given["contact"]["enabled"] = False


def _refuse_conflicts(args, given: dict) -> None:
    """Refuse options that contradict each other: one of them would be ignored."""
    ini = given["initial"]
    if "mesh" in ini and "level" in ini:
        raise InputError("--mesh gives the start, --level an icosphere start: give one of them")
    if not getattr(args, "restart", None):
        return
    if getattr(args, "config", None):
        raise InputError(
            "--restart continues with the parameters of its checkpoint, not of "
            "--config: change them with options (e.g. --max-steps)"
        )
    flag = {"shape": "--initial", "a": "--area", "v": "--volume"}
    ignored = [flag.get(name, f"--{name.replace('_', '-')}") for name in [*ini, *given["target"]]]
    if ignored:
        raise InputError(
            f"--restart continues the saved state; {', '.join(ignored)} would not "
            "change it (a new start or target needs a new run, e.g. --mesh "
            "DIR/shape.vtu --keep-size)"
        )
