"""Parameter sweeps: the grid runner that Table 1, the phase diagram and the other studies use.

Every grid point (a, v) is one ``simulation.run`` in its own directory ``OUT/a1.2_v0.8/``;
a point whose ``summary.json`` says ``status: finished`` (with the same run parameters, kept in
``sweep_params.json``) is not run again, so an interrupted sweep is continued by repeating the
command. Points run in worker processes (``concurrent.futures.ProcessPoolExecutor``, 'spawn'
start method: each worker imports dolfinx itself, the sweep process never does), one log file
``run.log`` per point. After the runs the tables and figures are written from the run
directories alone (``figures`` reads ``summary.json`` and ``shape.vtu``).
Under ``mpirun -n N`` the points are dealt to N/K groups of K = ``ranks_per_point`` ranks
instead (``parallel``: one sub-communicator per group, its rank 0 writes the point's files);
world rank 0 writes the tables. Worker processes and MPI groups are not combined.
"""

from __future__ import annotations

import _thread
import concurrent.futures as cf
import csv
import json
import logging
import math
import multiprocessing
import os
import signal
import threading
import time

from ..errors import InputError
from ..io import CHECKPOINT
from ..params import RunParams
from ..summary import Summary
from . import parallel
from .error_bar import energy_text
from .options import check_workers

log = logging.getLogger(__name__)

__all__ = [
    "as_float",
    "case_name",
    "finite_number",
    "invalid_reason",
    "is_finished",
    "protocol_params",
    "read_summary",
    "run_grid",
    "saved_params",
    "write_csv",
]

# ---------------------------------------------------------------- running a grid


def case_name(point) -> str:
    """Directory name of a grid point: (1.2, 0.8) → 'a1.2_v0.8'."""
    a, v = point
    return f"a{a:g}_v{v:g}"


def _params_key(p: RunParams) -> dict:
    d = p.to_dict()
    d.pop("output", None)
    return d


def read_summary(case_dir: str) -> Summary | None:
    """The run's ``summary.json``; None if there is none or it cannot be read."""
    path = os.path.join(case_dir, "summary.json")
    if not os.path.exists(path):
        return None
    try:
        return Summary.read(path)
    except InputError:
        return None


def is_finished(case_dir: str, p: RunParams | None = None, accept_diverged: bool = False) -> bool:
    """True if ``case_dir`` holds a finished run made with the parameters ``p``.

    Finished: summary.json with status 'finished'; with ``accept_diverged`` also 'diverged: …',
    a deterministic end that a rerun repeats. The parameters are compared when
    ``sweep_params.json`` records them.
    """
    s = read_summary(case_dir)
    if s is None:
        return False
    st = str(s.convergence.status)
    if not (st == "finished" or (accept_diverged and st.startswith("diverged"))):
        return False
    if p is not None and os.path.exists(os.path.join(case_dir, "sweep_params.json")):
        return _same_params(case_dir, p)
    return True


def _same_params(case_dir: str, p: RunParams) -> bool:
    """``case_dir`` was run with the parameters ``p`` (its sweep_params.json)."""
    try:  # options added since the run was made take their defaults on both sides
        saved = _params_key(saved_params(case_dir))
    except InputError:
        return False
    return json.loads(json.dumps(saved)) == json.loads(json.dumps(_params_key(p)))


def _own_checkpoint(case_dir: str, p: RunParams, source: str | None) -> str | None:
    """``case_dir`` if the point goes on from its own checkpoint there, else None.

    That is when it holds the checkpoint of an unfinished run of this point with these
    parameters (a sweep interrupted while it ran), newer than its source's checkpoint when it is
    a continuation.
    """
    ckpt = os.path.join(case_dir, CHECKPOINT)
    if (
        os.path.exists(ckpt)
        and os.path.exists(os.path.join(case_dir, "sweep_params.json"))
        and _same_params(case_dir, p)
        and _newer_than_source(ckpt, source)
    ):
        return case_dir
    return None


def saved_params(case_dir: str) -> RunParams:
    """The RunParams a sweep ran ``case_dir`` with (its sweep_params.json)."""
    path = os.path.join(case_dir, "sweep_params.json")
    try:
        with open(path) as f:
            return RunParams.from_dict(json.load(f))
    except (OSError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: {e}") from None


ORPHANED = threading.Event()  # set in a worker whose sweep process has died
RUNNING = threading.Event()  # set while a worker runs a point
ORPHAN_GRACE_S = 300.0  # the time an orphaned run has to write its checkpoint and summary


def _worker(params: dict, out: str, comm=None, restart: str | None = None) -> Summary:
    """Run one grid point; its summary (status 'error: …' if the run raised).

    In a worker process (dolfinx is imported here, via simulation) or, with ``comm``, on that
    MPI group in this process (its rank 0 writes and logs to run.log); ``restart``: a run
    directory whose checkpoint the point continues from.
    """
    root = comm is None or comm.rank == 0
    RUNNING.set()
    lg = logging.getLogger("fenics_membrane")
    saved = lg.level, lg.propagate
    lg.setLevel(logging.INFO if root else logging.WARNING)
    handler = None
    if root:
        os.makedirs(out, exist_ok=True)
        handler = logging.FileHandler(os.path.join(out, "run.log"))
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        lg.addHandler(handler)
    lg.propagate = False
    try:
        from ..simulation import run

        p = RunParams.from_dict(params).replace("output", out=out)
        if root:
            with open(os.path.join(out, "sweep_params.json"), "w") as f:
                json.dump(_params_key(p), f, indent=1)
        lg.info(
            "start: a=%g v=%g level %d, μ_c %g, seed %g, ramp %d, max %d steps%s",
            p.target.a,
            p.target.v,
            p.initial.level,
            p.container.stiffness,
            p.initial.seed_depth,
            p.stepper.ramp_steps,
            p.stepper.max_steps,
            f", continuing {restart}" if restart else "",
        )
        # stderr is not a tty: progress (every 50 steps) goes to run.log
        s = Summary.from_json(run(p, restart=restart, progress=True, comm=comm))
        c = s.convergence
        lg.info(
            "end: %s after %d steps, %.0f s, converged %s, e_b %s, stationarity %.2e, "
            "%d self-intersections",
            c.status,
            c.n_steps,
            c.wall_s,
            c.converged,
            energy_text(s.energies.e_b, s.energies.e_b_error, ".6f", "-"),
            c.stationarity,
            s.contact.self_intersections,
        )
        return s
    except Exception as e:  # one failed point must not stop the sweep
        lg.exception("point %s failed", out)
        return Summary.of_status(f"error: {type(e).__name__}: {e}")
    finally:
        if handler is not None:
            lg.removeHandler(handler)
            handler.close()
        lg.setLevel(saved[0])
        lg.propagate = saved[1]
        RUNNING.clear()
        if ORPHANED.is_set():  # no sweep left to report to (``_worker_init``)
            os._exit(130)


def _worker_init(poll_s: float = 1.0) -> None:
    """Stop the worker's run on SIGTERM or when the sweep's process dies (an initializer).

    SIGTERM (sent to the whole process group by a scheduler or
    ``timeout``) stops the worker's run as Ctrl-C does (``simulation.stop_on_sigterm``); and
    when the sweep's own process dies (killed, its terminal closed), the run stops the same way
    and the worker exits, instead of going on alone. Either way the checkpoint and summary are
    written, and the next call of the sweep resumes the point from that checkpoint.
    """
    from ..simulation import stop_on_sigterm

    stop_on_sigterm()
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(poll_s)
        ORPHANED.set()
        if RUNNING.is_set():
            _thread.interrupt_main(interrupt_signal())
        t0 = time.monotonic()  # _worker exits once the run has written its files
        while RUNNING.is_set() and time.monotonic() - t0 < ORPHAN_GRACE_S:
            time.sleep(0.1)
        os._exit(130)

    threading.Thread(target=watch, daemon=True, name="orphan-watch").start()


def interrupt_signal() -> int:
    """The signal that stops this worker's run: SIGTERM if a Python handler takes it, else SIGINT.

    SIGTERM's handler is ``stop_on_sigterm``'s. ``_thread.interrupt_main`` does nothing for a
    signal set to SIG_IGN, and a sweep started in the background (``cmd &`` without job
    control, ``nohup``) ignores SIGINT: an orphaned worker would then run on.
    """
    return signal.SIGTERM if callable(signal.getsignal(signal.SIGTERM)) else signal.SIGINT


def _log_done(name: str, s: Summary, t0: float) -> None:
    """Log how the point ``name`` ended (``t0``: when it was submitted, for a missing wall_s).

    The time is the run's ``wall_s``, for a coarse-level run its ``total_s``.
    """
    c, e, n_si = s.convergence, s.energies, s.contact.self_intersections
    w = finite_number(c.total_s)
    w = finite_number(c.wall_s) if w is None else w
    log.info(
        "%s: %s in %.0f s: %s, e_b %s, %s self-intersections",
        name,
        c.status,
        w if w is not None else time.perf_counter() - t0,
        "converged" if c.converged else "NOT converged",
        energy_text(e.e_b, e.e_b_error, ".4f", "-"),
        "?" if n_si is None else n_si,
    )


def _continued_after(case_dir: str, restart: str | None) -> bool:
    """False if the run in ``case_dir`` continued an older checkpoint of ``restart``.

    Older than the one there now: its source was rerun since.
    """
    return _newer_than_source(os.path.join(case_dir, "summary.json"), restart)


def _newer_than_source(path: str, source: str | None) -> bool:
    """False if ``source`` (a continuation's source) has no checkpoint, or one newer than ``path``.

    True when there is no source (None).
    """
    if source is None:
        return True
    src = os.path.join(source, CHECKPOINT)
    return os.path.exists(src) and os.path.getmtime(path) >= os.path.getmtime(src)


def run_grid(
    points,
    make_params,
    out: str,
    workers: int = 1,
    accept_diverged: bool = False,
    ranks_per_point: int = 1,
    restarts: dict | None = None,
    name=case_name,
    wanted=None,
) -> dict:
    """Run ``make_params(point)`` (a RunParams) for every point in ``OUT/name(point)``.

    A point in ``restarts`` ({point: run directory}) continues from that directory's
    checkpoint. Points already finished with the same parameters (and, when continued, after
    their source's checkpoint was written) are skipped (resumable; with ``accept_diverged`` also
    points whose run diverged); a point whose run was interrupted goes on from its own
    checkpoint (``_own_checkpoint``). Serially the runs go to a pool of ``workers`` spawned
    processes, in the order of ``points``, one per free worker; under mpirun to the MPI groups
    of ``ranks_per_point`` ranks (``parallel``). With ``wanted(point, done)`` a point is run
    only if, when a worker comes free for it, ``wanted`` says so given the summaries ``done``
    so far ({point: Summary}, finished earlier ones included); MPI groups run every point.

    Returns:
        {point: Summary} in the order of ``points``, on every rank (a failed point has a
        summary with status 'error: …'; a finished point whose summary.json has become
        unreadable since, None); a point ``wanted`` declined is left out.
    """
    check_workers(workers)
    mpi = parallel.world_size() > 1 or ranks_per_point != 1
    if mpi and workers > 1:
        raise InputError(
            f"--workers {workers} cannot be combined with MPI groups (mpirun -n "
            f"{parallel.world_size()}): the points are dealt to the MPI ranks; use "
            "one or the other"
        )
    group = parallel.split_groups(ranks_per_point) if mpi else None
    restarts = dict(restarts or {})
    results: dict = {}
    todo: list = []
    if parallel.is_world_root():  # one rank decides what is finished, before anyone writes
        todo = _sort_out(points, make_params, out, accept_diverged, restarts, results, name)
    if group is not None:
        results, todo, restarts = parallel.broadcast((results, todo, restarts))
        results.update(_run_on_groups(todo, make_params, out, restarts, name, group))
    elif todo:
        results.update(
            _run_on_workers(todo, make_params, out, restarts, name, workers, wanted, results)
        )
    return {pt: results[pt] for pt in points if pt in results}


def _sort_out(
    points, make_params, out: str, accept_diverged: bool, restarts: dict, results: dict, name
) -> list:
    """The points still to run; the finished ones' summaries go to ``results``.

    A point whose run was interrupted gets its own directory in ``restarts`` (both updated in
    place).
    """
    os.makedirs(out, exist_ok=True)
    todo = []
    for pt in points:
        d = os.path.join(out, name(pt))
        p = make_params(pt).replace("output", out=d)
        if is_finished(d, p, accept_diverged) and _continued_after(d, restarts.get(pt)):
            log.info("%s: finished earlier, skipped", name(pt))
            results[pt] = read_summary(d)
        else:
            todo.append(pt)
            own = _own_checkpoint(d, p, restarts.get(pt))
            if own:
                log.info("%s: unfinished earlier, going on from its checkpoint", name(pt))
                restarts[pt] = own
    return todo


def _run_on_groups(todo: list, make_params, out: str, restarts: dict, name, group) -> dict:
    """Run ``todo`` dealt to the MPI groups (``group``: ``parallel.split_groups``'s triple).

    Every rank gets the {point: summary} of all of them.
    """
    comm, g, n_groups = group
    mine, t_start = {}, time.perf_counter()
    if todo and parallel.is_world_root():
        log.info(
            "running %d point(s) on %d MPI group(s) of %d rank(s)", len(todo), n_groups, comm.size
        )
    for pt in parallel.deal(todo, g, n_groups):
        d = os.path.join(out, name(pt))
        p = make_params(pt).replace("output", out=d)
        mine[pt] = _worker(p.to_dict(), d, comm, restarts.get(pt))
    done = parallel.gather(mine, comm)
    comm.Free()
    if parallel.is_world_root():
        for pt in todo:
            _log_done(name(pt), done[pt], t_start)
    return {pt: done[pt] for pt in todo}


def _run_on_workers(
    todo: list, make_params, out: str, restarts: dict, name, workers: int, wanted, earlier: dict
) -> dict:
    """Run ``todo`` in a pool of ``workers`` spawned processes: {point: summary}.

    A point is submitted when a worker comes free (in ``todo``'s order), and only if
    ``wanted(point, done)`` (when given) accepts it; ``done`` holds ``earlier``'s summaries and
    those finished here so far.
    """
    pending = list(todo)
    log.info("running %d point(s) with %d worker(s)", len(pending), workers)
    ctx = multiprocessing.get_context("spawn")
    results: dict = {}
    t0: dict = {}
    running: dict = {}
    with cf.ProcessPoolExecutor(
        max_workers=min(workers, len(pending)), mp_context=ctx, initializer=_worker_init
    ) as ex:
        while pending or running:
            while pending and len(running) < workers:
                pt = pending.pop(0)
                if wanted is not None and not wanted(pt, {**earlier, **results}):
                    log.info("%s: not needed any more, skipped", name(pt))
                    continue
                d = os.path.join(out, name(pt))
                p = make_params(pt).replace("output", out=d)
                running[ex.submit(_worker, p.to_dict(), d, None, restarts.get(pt))] = pt
                t0[pt] = time.perf_counter()
            if not running:
                break
            finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                pt = running.pop(fut)
                try:
                    s = fut.result()
                except Exception as e:  # worker process died
                    s = Summary.of_status(f"error: worker died: {e}")
                results[pt] = s
                _log_done(name(pt), s, t0[pt])
    return results


def protocol_params(
    protocol: dict, level: int, stiffness: float | None = None, max_steps: int | None = None
):
    """make_params for a grid of points (a, v): a study's protocol at icosphere ``level``.

    Args:
        protocol: {RunParams section: {field: value}}, applied in order to the defaults.
        level: icosphere level of the start.
        stiffness: container penalty μ_c (None: the protocol's or the default).
        max_steps: step limit (None: the protocol's or the default).

    Returns:
        ``make(pt)``: the RunParams of the point ``pt = (a, v)``.
    """

    def make(pt):
        a, v = pt
        p = RunParams().replace("target", a=a, v=v).replace("initial", level=level)
        for sec, ch in protocol.items():
            p = p.replace(sec, **ch)
        if stiffness is not None:
            p = p.replace("container", stiffness=stiffness)
        if max_steps is not None:
            p = p.replace("stepper", max_steps=max_steps)
        return p

    return make


def finite_number(x) -> float | None:
    """``x`` as a float if it is a finite number (not a bool), else None."""
    ok = isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
    return float(x) if ok else None


def as_float(x: float | None) -> float:
    """``x``, or NaN for None (a missing number: every comparison with it is false)."""
    return math.nan if x is None else float(x)


def invalid_reason(s: Summary | None) -> str | None:
    """Why a run's result is not a result (None if it is valid).

    Valid: status 'finished', converged, 0 self-intersections; None or a summary without a
    field: 'no summary (not run)'.
    """
    if not s:
        return "no summary (not run)"
    why = []
    c = s.convergence
    if not str(c.status or "").startswith("finished"):
        why.append(f"status {c.status}")
    if not c.converged:
        st = finite_number(c.stationarity)
        why.append(
            "not converged"
            + (f" (stationarity {st:.1e} after {c.n_steps} steps)" if st is not None else "")
        )
    n_si = s.contact.self_intersections
    if n_si is None:
        why.append("self-intersections not checked")
    elif n_si > 0:
        why.append(f"{n_si} self-intersecting triangle pairs")
    return "; ".join(why) or None


def _csv_value(x):
    if x is None:
        return ""
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def write_csv(rows: list[dict], path: str, columns) -> None:
    """One row per record, the given columns in order (missing values empty)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_csv_value(r.get(c)) for c in columns])
