"""The parser of every subcommand but ``run`` (``run_options``), and ``build_parser``.

A study's options are stored under the names of its options record (``studies.options``), whose
defaults the parser shows: the defaults are written once, in the records.
"""

from __future__ import annotations

import argparse
import dataclasses

from ..params import ContainerParams
from ..studies.options import (
    Fig3Options,
    PhaseDiagramOptions,
    ProfileOptions,
    StabilityOptions,
    StatusOptions,
    Table1Options,
)
from .arguments import PROG, Parser, coarse_level_value, number
from .commands import (
    cmd_analyse,
    cmd_check,
    cmd_config,
    cmd_fig3,
    cmd_hessian,
    cmd_movie,
    cmd_phase_diagram,
    cmd_profile,
    cmd_stability,
    cmd_status,
    cmd_table1,
    cmd_validate,
)
from .run_options import add_run_parser


def _record_defaults(record) -> dict:
    """{field: default} of an options record: the defaults the parser shows and passes on."""
    return {
        f.name: f.default
        for f in dataclasses.fields(record)
        if f.default is not dataclasses.MISSING
    }


def add_config_parser(sub) -> None:
    """``config``: no options."""
    sub.add_parser("config", help="print the commented default configuration").set_defaults(
        func=cmd_config
    )


def add_check_parser(sub) -> None:
    """``check MESH``."""
    c = sub.add_parser("check", help="count self-intersecting triangle pairs of a mesh")
    c.set_defaults(func=cmd_check)
    c.add_argument("mesh")


def add_analyse_parser(sub) -> None:
    """``analyse DIR...``."""
    an = sub.add_parser("analyse", help="recompute the shape measures and class of finished runs")
    an.set_defaults(func=cmd_analyse)
    an.add_argument("run_dirs", nargs="+", metavar="DIR")


def _study_parser(sub, name: str, record, func, help: str):
    """A study's subparser, its defaults those of its options record."""
    p = sub.add_parser(name, help=help)
    p.set_defaults(func=func, announce_sigterm=True, **_record_defaults(record))
    return p


def _add_workers(p) -> None:
    p.add_argument("--workers", type=number(int), help="parallel worker processes")


def _add_ranks_per_point(p, what: str) -> None:
    p.add_argument(
        "--ranks-per-point",
        type=number(int),
        metavar="K",
        help=f"under mpirun -n N: N/K groups of K ranks, one {what} per group at a time",
    )


def add_table1_parser(sub) -> None:
    """``table1``: ``Table1Options``."""
    t = _study_parser(
        sub,
        "table1",
        Table1Options,
        cmd_table1,
        "the paper's Table 1: six confined cases beside the paper's values",
    )
    t.add_argument("--level", type=number(int), help="icosphere level (default %(default)s)")
    t.add_argument(
        "--stiffness", type=number(float), help="container penalty μ_c (default: the run default)"
    )
    _add_workers(t)
    _add_ranks_per_point(t, "case")
    t.add_argument("--max-steps", type=number(int), help="step limit per case")
    t.add_argument(
        "--adapt",
        type=number(int),
        help="adapt-relax cycles after each case (run --adapt; default %(default)s: uniform mesh)",
    )
    t.add_argument("--adapt-vertices", type=number(int), help="vertex budget of --adapt (as run)")
    t.add_argument(
        "--coarse-level",
        type=number(int),
        metavar="K",
        help="grow each case on level K, then refine to --level (as run)",
    )
    t.add_argument("--out", help="output directory (default %(default)s)")


def add_phase_diagram_parser(sub) -> None:
    """``phase-diagram``: ``PhaseDiagramOptions``."""
    d = _study_parser(
        sub,
        "phase-diagram",
        PhaseDiagramOptions,
        cmd_phase_diagram,
        "the morphological phase diagram over an (a, v) grid",
    )
    d.add_argument("--a", help="a grid start:stop:step (inclusive; default %(default)s)")
    d.add_argument("--v", help="v grid start:stop:step (inclusive; default %(default)s)")
    d.add_argument("--level", type=number(int), help="icosphere level (default %(default)s)")
    _add_workers(d)
    _add_ranks_per_point(d, "point")
    d.add_argument("--max-steps", type=number(int), help="step limit per point")
    d.add_argument(
        "--continue-factor",
        type=number(float),
        metavar="F",
        help="points at the step limit that no rescue route could start continue to F × "
        "the limit (default %(default)g; 1: no continuation)",
    )
    d.add_argument("--stiffness", type=number(float), help="container penalty μ_c")
    d.add_argument(
        "--contact", help="self-contact: on, off, or a0 (points with a ≥ a0; default 1.4)"
    )
    d.add_argument("--remesh", type=number(float), metavar="DEG", help="remesh below DEG degrees")
    d.add_argument(
        "--fold-barriers",
        action=argparse.BooleanOptionalAction,
        help="barriers on folds within the contact exclusion rings and on hinges "
        "folded beyond 150° (default on; --no-fold-barriers: off)",
    )
    d.add_argument(
        "--routes",
        help="routes per point, comma-separated: growth, neighbours (the flow from each "
        "grid neighbour's state), broken (a trough seed); the lowest stable state wins "
        "(default %(default)s)",
    )
    d.add_argument(
        "--coarse-level",
        type=coarse_level_value,
        metavar="K",
        help="grow each point on level K, then refine to --level (as run); auto: level 3 "
        "at --level 4 and finer, else none; none: grow on --level (default %(default)s)",
    )
    d.add_argument("--out", help="output directory (default %(default)s)")


def add_fig3_parser(sub) -> None:
    """``fig3``: ``Fig3Options``."""
    f = _study_parser(
        sub,
        "fig3",
        Fig3Options,
        cmd_fig3,
        "the paper's symmetry-broken states (Fig. 3), both branches",
    )
    f.add_argument(
        "--level",
        type=number(int),
        help="final icosphere level (default %(default)s; growth on level - 1)",
    )
    _add_workers(f)
    f.add_argument("--max-steps", type=number(int), help="step limit per stage")
    f.add_argument(
        "--stiffness",
        type=number(float),
        help=f"container penalty μ_c (default {ContainerParams.stiffness:g})",
    )
    f.add_argument(
        "--coarse-level",
        type=number(int),
        metavar="K",
        help="grow the dimple and trough seeds on level K, then refine to --level by "
        "Newton-KKT (as run; no growth on level - 1, no flow stage)",
    )
    f.add_argument("--out", help="output directory (default %(default)s)")


def _add_run_dir(p) -> None:
    p.add_argument(
        "run_dir",
        metavar="DIR",
        help="a converged run directory (summary.json, shape.vtu, checkpoint.npz)",
    )


def add_stability_parser(sub) -> None:
    """``stability DIR``: ``StabilityOptions``."""
    k = _study_parser(
        sub,
        "stability",
        StabilityOptions,
        cmd_stability,
        "kick a converged run's state N times and relax each: does it come back?",
    )
    _add_run_dir(k)
    k.add_argument(
        "--kicks", type=number(int), help="number of kicks, seeds 1..N (default %(default)s)"
    )
    k.add_argument(
        "--amplitude",
        type=number(float),
        help="largest normal displacement of a kick (default %(default)s)",
    )
    k.add_argument(
        "--energy-tol",
        type=number(float),
        metavar="DELTA",
        help="a kick has come back if it ends within DELTA in e_total, in the same "
        "class (default %(default)g)",
    )
    _add_workers(k)
    k.add_argument("--max-steps", type=number(int), help="step limit per kick (default: the run's)")
    k.add_argument("--out", help="output directory (default DIR/stability)")


def add_profile_parser(sub) -> None:
    """``profile DIR --q …``: ``ProfileOptions``."""
    q = _study_parser(
        sub,
        "profile",
        ProfileOptions,
        cmd_profile,
        "energy profile e(Q*) along the quadrupole order parameter from a converged state",
    )
    _add_run_dir(q)
    q.add_argument(
        "--q",
        required=True,
        metavar="Q1,Q2,…",
        help="the held values Q*, walked in the order given (or start:stop:step, ascending)",
    )
    q.add_argument(
        "--area",
        dest="a",
        type=number(float),
        metavar="a",
        help="target area (default: the run's)",
    )
    q.add_argument(
        "--volume",
        dest="v",
        type=number(float),
        metavar="v",
        help="target volume (default: the run's)",
    )
    q.add_argument(
        "--max-steps", type=number(int), help="step limit per point (default: the run's)"
    )
    q.add_argument("--out", help="output directory (default DIR/profile)")


def add_status_parser(sub) -> None:
    """``status DIR...``: ``StatusOptions``."""
    s = _study_parser(
        sub,
        "status",
        StatusOptions,
        cmd_status,
        "where runs stand: ended (from summary.json) or unfinished (from the checkpoint)",
    )
    s.add_argument(
        "dirs", nargs="+", metavar="DIR", help="a run directory, or a sweep's: every run below it"
    )
    s.add_argument(
        "--json",
        dest="as_json",
        action="store_true",
        help="one JSON list instead of one line per run",
    )


def add_movie_parser(sub) -> None:
    """``movie RUN_DIR [--out FILE] [--fps N] [--every K] [--size WxH]``."""
    m = sub.add_parser("movie", help="render a run's trajectory to an animated GIF (or MP4)")
    m.set_defaults(func=cmd_movie)
    m.add_argument("run_dir", metavar="RUN_DIR", help="a run's (or a study point's) directory")
    m.add_argument("--out", help="FILE.gif or FILE.mp4 (default RUN_DIR/growth.gif)")
    m.add_argument("--fps", type=number(float), default=8.0, help="default %(default)s")
    m.add_argument("--every", type=number(int), default=1, help="every K-th frame")
    m.add_argument("--size", default="640x480", help="WIDTHxHEIGHT (default %(default)s)")


def add_validate_parser(sub) -> None:
    """``validate CMD …``: its arguments go to ``python -m validation`` as they are."""
    v = sub.add_parser(
        "validate",
        add_help=False,
        help="the independent references (python -m validation): validate report "
        "--out DIR, …; validate --help lists them",
    )
    v.set_defaults(func=cmd_validate, forward=True)


def add_hessian_parser(sub) -> None:
    """``hessian RUN_DIR [--full] [--json OUT]``: parsed by ``validation.hessian``."""
    h = sub.add_parser(
        "hessian",
        add_help=False,
        help="second variation of the discrete energy at a run's final state "
        "(python -m validation.hessian): hessian RUN_DIR [--full] [--json OUT]",
    )
    h.set_defaults(func=cmd_hessian, forward=True)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (``add_<command>_parser``)."""
    p = Parser(
        prog=PROG, description="Helfrich membranes in a spherical container (mixed P1 BGN FEM)."
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in (
        add_run_parser,
        add_config_parser,
        add_check_parser,
        add_analyse_parser,
        add_table1_parser,
        add_phase_diagram_parser,
        add_fig3_parser,
        add_stability_parser,
        add_profile_parser,
        add_status_parser,
        add_movie_parser,
        add_validate_parser,
        add_hessian_parser,
    ):
        add(sub)
    return p
