"""SIGTERM to a serial sweep: say how to resume, then end by the signal as before."""

from __future__ import annotations

import os
import signal
import sys

from .arguments import PROG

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
