"""The rank that talks: under ``mpirun`` only rank 0 prints, checks the output and logs."""

from __future__ import annotations

from ..errors import InputError


def is_root() -> bool:
    """Rank 0 of an ``mpirun`` launch (or a serial run): the one rank that talks."""
    from mpi4py import MPI

    return MPI.COMM_WORLD.rank == 0


def on_root(check, *args) -> None:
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
