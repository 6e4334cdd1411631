"""Command line: parse, build parameters or a study's options, call one library function.

  fenics-membrane run [options]      relax one membrane (summary.json, shape.vtu, shape.png, ...)
  fenics-membrane config             print the commented default configuration (TOML)
  fenics-membrane check MESH         count self-intersections of any triangle mesh
  fenics-membrane analyse DIR...     recompute shape measures/class of finished runs
  fenics-membrane table1             the paper's Table 1 (six confined cases)
  fenics-membrane phase-diagram      the morphological phase diagram over an (a, v) grid
  fenics-membrane fig3               the symmetry-broken states of Fig. 3, both branches
  fenics-membrane status DIR...      where runs stand (a run's or a sweep's directory), also while
                                     they go on
  fenics-membrane stability DIR      kick a converged state N times (and once not), relax each:
                                     does it come back?
  fenics-membrane profile DIR --q …  the energy profile along the quadrupole order parameter Q
  fenics-membrane movie DIR          a run's growth off-screen to an animated GIF (or MP4)
  fenics-membrane validate CMD …     the independent references (= python -m validation CMD …)
  fenics-membrane hessian DIR        second variation at a run's state (= python -m
                                     validation.hessian)

Each subcommand has its ``add_<command>_parser``; an option of ``run`` is stored under the
name ``section.field`` of the RunParams field it sets, and a study's options under the names
of its options record (``studies.options``), whose defaults the parser shows: the defaults are
written once, in ``params`` and in the records.

Bad input gives one line ``fenics-membrane: error: ...`` and exit status 2; a failed run
exit status 1; a run interrupted by Ctrl-C or SIGTERM keeps its checkpoint and writes its
summary (exit status 130; resume with ``--restart DIR``); output into a closed pipe
(``config | head -1``) ends quietly with status 141, as a process ended by SIGPIPE.

``run`` owns its output directory: not while another process writes there (its lock file),
and not over the results of another case without ``--overwrite`` (``--restart`` continues).

The package, each module importing only those before it: ``arguments`` (the program's name,
the parser class, numbers), ``rank`` (the rank that talks), ``run_params`` (``run``'s options
to a RunParams), ``run_dir`` (the output directory ``run`` claims), ``commands`` (the handlers
and what they print), ``run_options`` and ``parsers`` (each subcommand's parser,
``build_parser``), ``sigterm`` (a sweep's SIGTERM), and here ``parse_args`` and ``main``.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from ..errors import InputError
from .arguments import PROG
from .commands import study_options
from .parsers import (
    add_analyse_parser,
    add_check_parser,
    add_config_parser,
    add_fig3_parser,
    add_hessian_parser,
    add_movie_parser,
    add_phase_diagram_parser,
    add_profile_parser,
    add_stability_parser,
    add_status_parser,
    add_table1_parser,
    add_validate_parser,
    build_parser,
)
from .rank import is_root
from .run_options import add_run_parser
from .run_params import RUN_SECTIONS, params_from_args
from .sigterm import SIGTERM_MESSAGE, announce_sigterm

_options = study_options  # also importable by its earlier name

__all__ = [
    "PROG",
    "RUN_SECTIONS",
    "SIGTERM_MESSAGE",
    "add_analyse_parser",
    "add_check_parser",
    "add_config_parser",
    "add_fig3_parser",
    "add_hessian_parser",
    "add_movie_parser",
    "add_phase_diagram_parser",
    "add_profile_parser",
    "add_run_parser",
    "add_stability_parser",
    "add_status_parser",
    "add_table1_parser",
    "add_validate_parser",
    "announce_sigterm",
    "build_parser",
    "main",
    "params_from_args",
    "parse_args",
    "study_options",
]


def parse_args(argv=None) -> argparse.Namespace:
    """Parse ``argv``.

    The arguments of a forwarding subcommand (validate, hessian) are kept, unparsed, in
    ``forwarded``; any other subcommand refuses arguments it does not know.
    """
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if rest and not getattr(args, "forward", False):
        shown = (a if a.isprintable() and a.strip() == a and a else repr(a) for a in rest)
        parser.error(f"unrecognized arguments: {' '.join(shown)}")
    args.forwarded = rest
    return args


def main(argv=None) -> int:
    """``fenics-membrane``: the exit status of the subcommand (2: bad input, 130: interrupted)."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    # ffcx's INFO noise stays hidden; under mpirun only rank 0 logs progress
    logging.getLogger("fenics_membrane").setLevel(logging.INFO if is_root() else logging.WARNING)
    args = None
    try:
        args = parse_args(argv)
        if getattr(args, "quiet", False):  # warnings and the result only
            logging.getLogger("fenics_membrane").setLevel(logging.WARNING)
        if getattr(args, "announce_sigterm", False):
            announce_sigterm()
        status = args.func(args)
        sys.stdout.flush()  # a gone reader shows here, not at exit (3.13 may still hold the text)
        return status
    except InputError as e:
        if is_root():  # one line, whatever the message quotes (a file name with a newline)
            print(f"{PROG}: error: " + str(e).replace("\n", "\\n"), file=sys.stderr)
        return 2
    except BrokenPipeError:  # `fenics-membrane config | head -1`: the reader has gone
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the exit's flush does not fail again
        return 128 + 13  # as a process ended by SIGPIPE
    except KeyboardInterrupt:  # outside a run's stepping loop (set-up, final output, sweeps)
        if is_root():
            run = args is not None and args.command == "run"
            out = vars(args).get("output.out") if run else None
            ckpt = out and os.path.exists(os.path.join(out, "checkpoint.npz"))
            print(
                f"interrupted; resume with: {PROG} run --restart {out}"
                if ckpt
                else f"{PROG}: interrupted"
            )
        return 130
