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
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import os
import re
import signal
import sys

from .errors import InputError
from .params import ContainerParams, InitialParams, SolverParams, StepperParams
from .studies.options import (
    Fig3Options,
    PhaseDiagramOptions,
    ProfileOptions,
    StabilityOptions,
    StatusOptions,
    StudyResult,
    Table1Options,
)

PROG = "fenics-membrane"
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


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # a value such as -1e-6 is a (negative) number, not an option (argparse: -1, -.5 only)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.IGNORECASE
        )

    def error(self, message):  # one line, exit 2 (argparse would print the usage block too)
        # argparse quotes the choices on Python 3.11 but not on 3.13: print them one way
        message = re.sub(
            r"\(choose from (.*)\)",
            lambda m: "(choose from " + m.group(1).replace("'", "") + ")",
            message,
        )
        raise InputError(message)


def _number(kind):
    what = "an integer" if kind is int else "a number"

    def conv(text):
        try:
            return kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {what}: {text!r}") from None

    return conv


def _volume(text):
    from .params import is_free

    return None if is_free(text) else _number(float)(text)


def _field(group, flag: str, dest: str, **kw):
    """Add an option of ``run`` that sets the RunParams field ``dest`` ('section.field').

    Its metavar is the flag's name, as argparse would make it from a plain dest.
    """
    if kw.get("action") is None and "choices" not in kw:
        kw.setdefault("metavar", flag.lstrip("-").replace("-", "_").upper())
    group.add_argument(flag, dest=dest, **kw)


def _record_defaults(record) -> dict:
    """{field: default} of an options record: the defaults the parser shows and passes on."""
    return {
        f.name: f.default
        for f in dataclasses.fields(record)
        if f.default is not dataclasses.MISSING
    }


def _options(record, args):
    """The options record built from the parsed arguments of its subcommand."""
    return record(
        **{
            f.name: getattr(args, f.name)
            for f in dataclasses.fields(record)
            if hasattr(args, f.name)
        }
    )


# ---------------------------------------------------------------- the subcommands' parsers


def add_run_parser(sub) -> None:
    """``run``: every option sets one RunParams field (only when given)."""
    r = sub.add_parser("run", help="relax one membrane", argument_default=argparse.SUPPRESS)
    r.set_defaults(func=_cmd_run)
    r.add_argument("--config", help="TOML configuration file (see 'fenics-membrane config')")
    r.add_argument("--restart", metavar="DIR", help="continue the run saved in DIR")
    r.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the results of another case in the output directory",
    )
    _add_target_options(r)
    _add_start_options(r)
    _add_model_options(r)
    _add_numerics_options(r)
    _add_output_options(r)


def _add_target_options(r) -> None:
    """``run``'s options of the targets A and V."""
    t = r.add_argument_group("target", "A = a·4π and V = v·4π/3 held (the growth ramp's end)")
    _field(t, "--area", "target.a", type=_number(float), metavar="a", help="target area A = a·4π")
    _field(
        t,
        "--volume",
        "target.v",
        type=_volume,
        metavar="v",
        help="target volume V = v·4π/3 ('free': hold the area only)",
    )


def _add_start_options(r) -> None:
    """``run``'s options of the initial surface."""
    s = r.add_argument_group("start", "the initial surface")
    _field(
        s, "--level", "initial.level", type=_number(int), help="icosphere level (4: 2562 vertices)"
    )
    _field(
        s,
        "--coarse-level",
        "initial.coarse_level",
        type=_number(int),
        metavar="K",
        help="grow and relax on icosphere level K < --level, then refine 1-to-4 up to --level "
        "with Newton-KKT at each level; the result carries the error bar of its last refinement",
    )
    _field(s, "--mesh", "initial.mesh", help="initial mesh file (meshio/gmsh formats)")
    _field(
        s,
        "--initial",
        "initial.shape",
        choices=["sphere", "prolate", "oblate"],
        help="initial shape",
    )
    _field(
        s,
        "--aspect",
        "initial.aspect",
        type=_number(float),
        help="spheroid axis ratio c/a (default: from the target ν)",
    )
    _field(
        s,
        "--seed-depth",
        "initial.seed_depth",
        type=_number(float),
        help="depth of the inward seed dimple at +z",
    )
    _field(
        s,
        "--seed-aspect",
        "initial.seed_aspect",
        type=_number(float),
        help="length/width of the seed dimple (> 1: a trough along x, the symmetry-broken seed)",
    )
    _field(
        s,
        "--refine",
        "initial.refine",
        type=_number(int),
        help="1-to-4 subdivisions of the initial mesh (e.g. a grown --mesh)",
    )
    _field(
        s,
        "--keep-size",
        "initial.keep_size",
        action="store_const",
        const=True,
        help="start from --mesh as it is (not scaled to the target area, no seed): the ramp "
        "carries area and volume from the mesh's to the targets (continuation from a "
        "neighbouring state)",
    )
    _field(
        s,
        "--from",
        "initial.from_run",
        metavar="RUN_DIR",
        help="start from the final state of the run in RUN_DIR (its checkpoint.npz, as it is): "
        "area and volume go from its values to the targets (--growth)",
    )
    _field(
        s,
        "--perturb",
        "initial.perturb",
        type=_number(float),
        metavar="AMP",
        help="stability test: add a smooth normal displacement of largest size AMP to the start",
    )
    _field(
        s,
        "--perturb-seed",
        "initial.perturb_seed",
        type=_number(int),
        metavar="N",
        help=f"its random modes (default {InitialParams.perturb_seed})",
    )
    _field(
        s,
        "--allow-bad-start",
        "initial.allow_bad_start",
        action="store_const",
        const=True,
        help="run a --mesh start that intersects itself or lies far outside the container",
    )


def _add_model_options(r) -> None:
    """``run``'s options of the container, self-contact and a held order parameter."""
    m = r.add_argument_group("model", "the container, self-contact and a held order parameter")
    _field(
        m,
        "--no-container",
        "container.enabled",
        action="store_const",
        const=False,
        help="free membrane (no container)",
    )
    _field(
        m, "--stiffness", "container.stiffness", type=_number(float), help="container penalty μ_c"
    )
    _field(
        m,
        "--contact",
        "contact.enabled",
        action="store_const",
        const=True,
        help="self-contact barrier between sheets from the start (default: it switches on "
        "when sheets cross, from the last state with open gaps)",
    )
    _field(
        m,
        "--no-contact",
        "contact.auto",
        action="store_const",
        const=False,
        help="no self-contact barrier, not even when sheets cross",
    )
    _field(
        m,
        "--contact-h",
        "contact.length",
        type=_number(float),
        metavar="H",
        help="the barrier's length scale h (d̂ = distance·h; default: a --mesh run's own, "
        "else the mean edge)",
    )
    _field(
        m,
        "--quadrupole",
        "quadrupole.target",
        type=_number(float),
        metavar="Q",
        help="hold the quadrupole order parameter Q at this value (energy profiles along "
        "symmetry breaking; axis and direction: [quadrupole] in --config, default from "
        "the start shape)",
    )


def _add_numerics_options(r) -> None:
    """``run``'s options of time stepping, the finish and the linear solver."""
    n = r.add_argument_group("numerics", "time stepping and the linear solver")
    _field(n, "--scheme", "stepper.scheme", choices=["bgn", "dziuk"], help="time-stepping scheme")
    _field(
        n,
        "--solver",
        "solver.method",
        choices=["lu", "gmres-block"],
        help="linear solver: lu (MUMPS) or gmres-block (GMRES + block AMG); default "
        f"{SolverParams.method}",
    )
    _field(n, "--max-steps", "stepper.max_steps", type=_number(int), help="step limit")
    _field(n, "--tol", "stepper.tol", type=_number(float), help="stationarity tolerance")
    _field(
        n,
        "--finish",
        "stepper.finish",
        choices=["flow", "newton"],
        help="flow: the gradient flow to --tol; newton: the flow to --newton-from after the "
        "ramp, then Newton–KKT to --tol (not converged: the flow goes on); default "
        f"{StepperParams.finish}",
    )
    _field(
        n,
        "--newton-from",
        "stepper.newton_from",
        type=_number(float),
        help="--finish newton: the flow's stationarity at which Newton takes over; default "
        f"{StepperParams.newton_from:g}",
    )
    _field(
        n,
        "--growth",
        "stepper.growth",
        choices=["ramp", "continuation"],
        help="ramp: the flow with the growth ramp; continuation (needs --from): Newton–KKT "
        "continuation in area and volume to the targets, the flow's ramp from the last good "
        f"point if it fails; default {StepperParams.growth}",
    )
    _field(
        n,
        "--ramp-steps",
        "stepper.ramp_steps",
        type=_number(int),
        help="growth ramp length in steps",
    )
    _field(
        n,
        "--remesh",
        "stepper.remesh_min_angle_deg",
        type=_number(float),
        metavar="DEG",
        help="remesh when a triangle angle falls below DEG from the start (0: never; default: "
        "remeshing switches on at 12° when a step collapses at the angle floor)",
    )


def _add_output_options(r) -> None:
    """``run``'s options of the run directory, pictures, error bars and adaptivity."""
    o = r.add_argument_group("output")
    _field(o, "--out", "output.out", help="output directory")
    _field(
        o,
        "--no-picture",
        "output.picture",
        action="store_const",
        const=False,
        help="skip shape.png",
    )
    _field(
        o,
        "--error-bar",
        "output.error_bar",
        action="store_const",
        const=True,
        help="estimate the discretisation error of e_b and e_total: the final mesh refined "
        "once and relaxed again (two-level; about 1-2x the run's time)",
    )
    _field(
        o,
        "--accuracy",
        "output.accuracy",
        type=_number(float),
        metavar="TOL",
        help="refine the relaxed state uniformly until the estimated error of e_total is "
        "below TOL; the finest level is the result",
    )
    _field(
        o,
        "--adapt",
        "output.adapt",
        type=_number(int),
        metavar="N",
        help="N adapt-relax cycles after the run: remesh graded by the curvature error "
        "indicator, relax by Newton-KKT; the adapted mesh is the result",
    )
    _field(
        o,
        "--adapt-vertices",
        "output.adapt_vertices",
        type=_number(int),
        metavar="M",
        help="vertex budget of --adapt (default: 4x the run's vertices)",
    )
    o.add_argument("--quiet", action="store_true", help="no progress output")


def add_config_parser(sub) -> None:
    """``config``: no options."""
    sub.add_parser("config", help="print the commented default configuration").set_defaults(
        func=_cmd_config
    )


def add_check_parser(sub) -> None:
    """``check MESH``."""
    c = sub.add_parser("check", help="count self-intersecting triangle pairs of a mesh")
    c.set_defaults(func=_cmd_check)
    c.add_argument("mesh")


def add_analyse_parser(sub) -> None:
    """``analyse DIR...``."""
    an = sub.add_parser("analyse", help="recompute the shape measures and class of finished runs")
    an.set_defaults(func=_cmd_analyse)
    an.add_argument("run_dirs", nargs="+", metavar="DIR")


def _study_parser(sub, name: str, record, func, help: str):
    """A study's subparser, its defaults those of its options record."""
    p = sub.add_parser(name, help=help)
    p.set_defaults(func=func, announce_sigterm=True, **_record_defaults(record))
    return p


SIGTERM_MESSAGE = (
    f"{PROG}: stopped by SIGTERM; finished points are kept and interrupted ones keep their "
    "checkpoints: call the same command again to resume"
)


def _announce_sigterm_and_stop(signum, frame) -> None:
    """Say how to resume, then end by SIGTERM as before (a scheduler sees the signal)."""
    print(SIGTERM_MESSAGE, file=sys.stderr, flush=True)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)


def announce_sigterm() -> None:
    """Make SIGTERM to a serial sweep print how to resume before it ends the process.

    The sweep's workers notice their parent's end and stop their points with a checkpoint
    (``sweep.run_grid``); under ``mpirun`` SIGTERM keeps its default.
    """
    if not any(
        os.environ.get(v, "1") not in ("", "1") for v in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE")
    ):
        signal.signal(signal.SIGTERM, _announce_sigterm_and_stop)


def _add_workers(p) -> None:
    p.add_argument("--workers", type=_number(int), help="parallel worker processes")


def _add_ranks_per_point(p, what: str) -> None:
    p.add_argument(
        "--ranks-per-point",
        type=_number(int),
        metavar="K",
        help=f"under mpirun -n N: N/K groups of K ranks, one {what} per group at a time",
    )


def add_table1_parser(sub) -> None:
    """``table1``: ``Table1Options``."""
    t = _study_parser(
        sub,
        "table1",
        Table1Options,
        _cmd_table1,
        "the paper's Table 1: six confined cases beside the paper's values",
    )
    t.add_argument("--level", type=_number(int), help="icosphere level (default %(default)s)")
    t.add_argument(
        "--stiffness", type=_number(float), help="container penalty μ_c (default: the run default)"
    )
    _add_workers(t)
    _add_ranks_per_point(t, "case")
    t.add_argument("--max-steps", type=_number(int), help="step limit per case")
    t.add_argument(
        "--adapt",
        type=_number(int),
        help="adapt-relax cycles after each case (run --adapt; default %(default)s: uniform mesh)",
    )
    t.add_argument("--adapt-vertices", type=_number(int), help="vertex budget of --adapt (as run)")
    t.add_argument(
        "--coarse-level",
        type=_number(int),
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
        _cmd_phase_diagram,
        "the morphological phase diagram over an (a, v) grid",
    )
    d.add_argument("--a", help="a grid start:stop:step (inclusive; default %(default)s)")
    d.add_argument("--v", help="v grid start:stop:step (inclusive; default %(default)s)")
    d.add_argument("--level", type=_number(int), help="icosphere level (default %(default)s)")
    _add_workers(d)
    _add_ranks_per_point(d, "point")
    d.add_argument("--max-steps", type=_number(int), help="step limit per point")
    d.add_argument(
        "--continue-factor",
        type=_number(float),
        metavar="F",
        help="points at the step limit continue to F × the limit "
        "(default %(default)g; 1: no continuation)",
    )
    d.add_argument("--stiffness", type=_number(float), help="container penalty μ_c")
    d.add_argument(
        "--contact", help="self-contact: on, off, or a0 (points with a ≥ a0; default 1.4)"
    )
    d.add_argument("--remesh", type=_number(float), metavar="DEG", help="remesh below DEG degrees")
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
        type=_number(int),
        metavar="K",
        help="grow each point on level K, then refine to --level (as run)",
    )
    d.add_argument("--out", help="output directory (default %(default)s)")


def add_fig3_parser(sub) -> None:
    """``fig3``: ``Fig3Options``."""
    f = _study_parser(
        sub,
        "fig3",
        Fig3Options,
        _cmd_fig3,
        "the paper's symmetry-broken states (Fig. 3), both branches",
    )
    f.add_argument(
        "--level",
        type=_number(int),
        help="final icosphere level (default %(default)s; growth on level - 1)",
    )
    _add_workers(f)
    f.add_argument("--max-steps", type=_number(int), help="step limit per stage")
    f.add_argument(
        "--stiffness",
        type=_number(float),
        help=f"container penalty μ_c (default {ContainerParams.stiffness:g})",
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
        _cmd_stability,
        "kick a converged run's state N times and relax each: does it come back?",
    )
    _add_run_dir(k)
    k.add_argument(
        "--kicks", type=_number(int), help="number of kicks, seeds 1..N (default %(default)s)"
    )
    k.add_argument(
        "--amplitude",
        type=_number(float),
        help="largest normal displacement of a kick (default %(default)s)",
    )
    k.add_argument(
        "--energy-tol",
        type=_number(float),
        metavar="DELTA",
        help="a kick has come back if it ends within DELTA in e_total, in the same "
        "class (default %(default)g)",
    )
    _add_workers(k)
    k.add_argument(
        "--max-steps", type=_number(int), help="step limit per kick (default: the run's)"
    )
    k.add_argument("--out", help="output directory (default DIR/stability)")


def add_profile_parser(sub) -> None:
    """``profile DIR --q …``: ``ProfileOptions``."""
    q = _study_parser(
        sub,
        "profile",
        ProfileOptions,
        _cmd_profile,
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
        type=_number(float),
        metavar="a",
        help="target area (default: the run's)",
    )
    q.add_argument(
        "--volume",
        dest="v",
        type=_number(float),
        metavar="v",
        help="target volume (default: the run's)",
    )
    q.add_argument(
        "--max-steps", type=_number(int), help="step limit per point (default: the run's)"
    )
    q.add_argument("--out", help="output directory (default DIR/profile)")


def add_status_parser(sub) -> None:
    """``status DIR...``: ``StatusOptions``."""
    s = _study_parser(
        sub,
        "status",
        StatusOptions,
        _cmd_status,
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
    m.set_defaults(func=_cmd_movie)
    m.add_argument("run_dir", metavar="RUN_DIR", help="a run's (or a study point's) directory")
    m.add_argument("--out", help="FILE.gif or FILE.mp4 (default RUN_DIR/growth.gif)")
    m.add_argument("--fps", type=_number(float), default=8.0, help="default %(default)s")
    m.add_argument("--every", type=_number(int), default=1, help="every K-th frame")
    m.add_argument("--size", default="640x480", help="WIDTHxHEIGHT (default %(default)s)")


def add_validate_parser(sub) -> None:
    """``validate CMD …``: its arguments go to ``python -m validation`` as they are."""
    v = sub.add_parser(
        "validate",
        add_help=False,
        help="the independent references (python -m validation): validate report "
        "--out DIR, …; validate --help lists them",
    )
    v.set_defaults(func=_cmd_validate, forward=True)


def add_hessian_parser(sub) -> None:
    """``hessian RUN_DIR [--full] [--json OUT]``: parsed by ``validation.hessian``."""
    h = sub.add_parser(
        "hessian",
        add_help=False,
        help="second variation of the discrete energy at a run's final state "
        "(python -m validation.hessian): hessian RUN_DIR [--full] [--json OUT]",
    )
    h.set_defaults(func=_cmd_hessian, forward=True)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (``add_<command>_parser``)."""
    p = _Parser(
        prog=PROG, description="Helfrich membranes in a spherical container (mixed P1 BGN FEM)."
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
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


# ---------------------------------------------------------------- building a run's parameters


def params_from_args(args):
    """The RunParams of ``run``.

    The checkpoint's (``--restart``), the ``--config`` file's or the defaults, with the field of
    every option given replaced (the section order of ``RUN_SECTIONS``).
    """
    from .params import RunParams

    given = {sec: {} for sec in RUN_SECTIONS}
    for dest, value in vars(args).items():
        if "." in dest:
            section, name = dest.split(".")
            given[section][name] = value
    restart = getattr(args, "restart", None)
    _refuse_conflicts(args, given)
    _explicit_wins(given)
    if restart:
        from .io import read_checkpoint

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


# ---------------------------------------------------------------- the subcommands


def _is_root() -> bool:
    """Rank 0 of an ``mpirun`` launch (or a serial run): the one rank that talks."""
    from mpi4py import MPI

    return MPI.COMM_WORLD.rank == 0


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


def _claim_out_dir(args, p) -> None:
    """Make sure ``run`` may write into its output directory (rank 0 checks).

    Not while another process writes there (its lock); not over the results of another case
    without ``--overwrite`` (which removes them first); a run of the same case is replaced, with
    a word. ``--restart`` into its own directory continues it.
    """
    from . import io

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
    logging.getLogger(__name__).warning(
        "%s holds a run of the same case: its results are replaced (--restart %s continues it "
        "instead)",
        out,
        out,
    )


def _on_root(check, *args) -> None:
    """Run ``check`` on rank 0; its InputError is raised on every rank (none waits for it)."""
    from mpi4py import MPI

    error = None
    if MPI.COMM_WORLD.rank == 0:
        try:
            check(*args)
        except InputError as e:
            error = str(e)
    error = MPI.COMM_WORLD.bcast(error, root=0)
    if error is not None:
        raise InputError(error)


def _newton_note(s: dict) -> str:
    """' + k Newton iterations' of a Newton-finished run's summary ('' for the flow)."""
    if s.get("finish") != "newton":
        return ""
    k = s.get("newton_iterations") or 0
    failed = k and not s.get("newton_converged")
    return f" + {k} Newton iterations" + (" (not converged: the flow went on)" if failed else "")


def _levels_note(s: dict) -> str:
    """' at level K, refined to level L (n vertices)' of a coarse-level run ('' otherwise)."""
    rows = s.get("levels") or []
    if not rows:
        return ""
    return (
        f" at level {rows[0]['level']}, refined to level {rows[-1]['level']} "
        f"({rows[-1]['n_vertices']} vertices, {s.get('refine_s') or 0.0:.1f} s)"
    )


def _e_b_text(s: dict) -> str:
    """e_b of a run's summary, '1.9465 ± 0.0671' with its error bar (6 decimals without)."""
    from .analysis.error_estimate import plus_minus

    if s.get("e_b_error") is None:
        return f"{s['e_b']:.6f}"
    return f"{plus_minus(s['e_b'], s['e_b_error'])} ({s['error_method']}, {s['error_s']:.1f} s)"


def _cmd_run(args) -> int:
    p = params_from_args(args)
    out = p.output.out
    existed = os.path.isdir(out)
    try:
        _on_root(_claim_out_dir, args, p)
        from .simulation import run, stop_on_sigterm  # imports dolfinx: only now

        stop_on_sigterm()
        s = run(
            p, restart=getattr(args, "restart", None), progress=not getattr(args, "quiet", False)
        )
    except InputError:
        if not existed and _is_root():  # refused before writing: leave no empty directory
            with contextlib.suppress(OSError):
                os.rmdir(out)
        raise
    if _is_root():
        newton = _newton_note(s)
        print(
            f"{'converged' if s['converged'] else 'NOT converged'} ({s['status']}) after "
            f"{s['n_steps']} steps{newton}, {s['wall_s']:.1f} s{_levels_note(s)}: "
            f"e_b = {_e_b_text(s)}, "
            f"a = {s['a']:.6f}, "
            f"v = {s['v']:.6f}, stationarity = {s['stationarity']:.2e} (last step "
            f"{s['step_stationarity']:.2e}, tol {s['tol']:.0e}), "
            f"self-intersections = {s['self_intersections']}"
        )
        png = os.path.join(out, "shape.png")
        picture = f"  picture: {png}" if p.output.picture and os.path.exists(png) else ""
        print(f"summary: {os.path.join(out, 'summary.json')}{picture}")
    if s["status"] == "interrupted":
        if _is_root():
            print(f"interrupted; resume with: {PROG} run --restart {out}")
        return 130
    return 0 if s["status"] == "finished" else 1


def _cmd_config(args) -> int:
    from .params import default_config_text

    print(default_config_text())
    return 0


def _cmd_check(args) -> int:
    from .geometry.intersection import count_self_intersections
    from .io import read_surface

    x, cells = read_surface(args.mesh, require_sphere=False)
    n = count_self_intersections(x, cells)
    print(
        json.dumps(
            {
                "mesh": args.mesh,
                "n_vertices": len(x),
                "n_triangles": len(cells),
                "self_intersections": int(n),
                "valid": n == 0,
            }
        )
    )
    return 0 if n == 0 else 1


def _cmd_analyse(args) -> int:
    from .simulation import reanalyse

    for d in args.run_dirs:
        s = reanalyse(d)
        print(
            f"{d}: {s.get('shape_class')} (axisymmetry deviation {s.get('axisymmetry_deviation')})"
        )
    return 0


def _finish(result: StudyResult) -> int:
    """Print a study's closing message (on the one rank that talks); 0 if it is ok, else 1."""
    if result.message and _is_root():
        print(result.message)
    return 0 if result.ok else 1


def _cmd_table1(args) -> int:
    from .studies.table1 import table1

    return _finish(table1(_options(Table1Options, args)))


def _cmd_phase_diagram(args) -> int:
    from .studies.phase_diagram import phase_diagram

    return _finish(phase_diagram(_options(PhaseDiagramOptions, args)))


def _cmd_fig3(args) -> int:
    from .studies.named_states import fig3

    return _finish(fig3(_options(Fig3Options, args)))


def _cmd_stability(args) -> int:
    from .studies.stability import stability

    return _finish(stability(_options(StabilityOptions, args)))


def _cmd_profile(args) -> int:
    from .studies.profile import profile

    return _finish(profile(_options(ProfileOptions, args)))


def _cmd_status(args) -> int:
    from .studies.status import status

    return _finish(status(_options(StatusOptions, args)))


def _cmd_movie(args) -> int:
    from .plotting.movie import RenderError, make_movie, parse_size

    try:
        path = make_movie(args.run_dir, args.out, args.fps, args.every, parse_size(args.size))
    except RenderError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 1
    print(path)
    return 0


def _validation(module: str, command: str):
    """A module of the validation package, which lives beside the package in its source tree."""
    import importlib

    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name not in ("validation", module):
            raise
        raise InputError(
            f"{command} needs the validation package ({module}), which is part of "
            "the source tree, not of the installed package: run it from the "
            "checkout, or put the checkout on PYTHONPATH"
        ) from None


def _cmd_validate(args) -> int:
    main = _validation("validation.__main__", "validate").main
    return main(args.forwarded, prog=f"{PROG} validate", parser_class=_Parser)


def _cmd_hessian(args) -> int:
    hessian = _validation("validation.hessian", "hessian")
    parser = hessian.build_parser(prog=f"{PROG} hessian", parser_class=_Parser)
    return hessian.run(parser.parse_args(args.forwarded))


def main(argv=None) -> int:
    """``fenics-membrane``: the exit status of the subcommand (2: bad input, 130: interrupted)."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    # ffcx's INFO noise stays hidden; under mpirun only rank 0 logs progress
    logging.getLogger("fenics_membrane").setLevel(logging.INFO if _is_root() else logging.WARNING)
    args = None
    try:
        args = parse_args(argv)
        if getattr(args, "announce_sigterm", False):
            announce_sigterm()
        status = args.func(args)
        sys.stdout.flush()  # a gone reader shows here, not at exit (3.13 may still hold the text)
        return status
    except InputError as e:
        if _is_root():  # one line, whatever the message quotes (a file name with a newline)
            print(f"{PROG}: error: " + str(e).replace("\n", "\\n"), file=sys.stderr)
        return 2
    except BrokenPipeError:  # `fenics-membrane config | head -1`: the reader has gone
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the exit's flush does not fail again
        return 128 + 13  # as a process ended by SIGPIPE
    except KeyboardInterrupt:  # outside a run's stepping loop (set-up, final output, sweeps)
        if _is_root():
            run = args is not None and args.command == "run"
            out = vars(args).get("output.out") if run else None
            ckpt = out and os.path.exists(os.path.join(out, "checkpoint.npz"))
            print(
                f"interrupted; resume with: {PROG} run --restart {out}"
                if ckpt
                else f"{PROG}: interrupted"
            )
        return 130


if __name__ == "__main__":
    sys.exit(main())
