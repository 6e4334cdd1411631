"""PETSc linear solver for the step systems: sees matrices and options, never physics.

Parallel runs are replicated-data: every rank holds the whole (small) CSR matrix and the
right-hand sides; the matrix is handed to PETSc row-distributed over ``comm`` so that MUMPS
factors it in parallel, and the solution is gathered back to every rank.

The matrix is handed over as scipy CSR with a pattern that is fixed for a given mesh, so the
PETSc Mat is created once and refilled in place: MUMPS then redoes only the numeric
factorisation. One factorisation serves several right-hand sides (the multiplier solves).
Options are scoped by a prefix (default ``membrane_``); ``PETSC_OPTIONS`` overrides them,
e.g. ``PETSC_OPTIONS="-membrane_pc_factor_mat_solver_type superlu"``.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from petsc4py import PETSc

from .errors import SolverError
from .params import SolverParams


class LinearSolver:
    """KSP (default: MUMPS LU) on a replicated CSR matrix with in-place refills."""

    def __init__(self, params: SolverParams, comm=PETSc.COMM_WORLD):
        self.params = params
        self.comm = comm
        self._mat = None
        self._pattern = None
        opts = PETSc.Options()
        defaults = {"ksp_type": params.ksp_type, "pc_type": params.pc_type,
                    "pc_factor_mat_solver_type": params.factor_solver}
        for key, val in defaults.items():
            if not opts.hasName(params.prefix + key):
                opts.setValue(params.prefix + key, val)
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOptionsPrefix(params.prefix)

    def set_matrix(self, A: sp.csr_matrix) -> None:
        """Load A (square CSR); the factorisation happens at the next solve."""
        A = A.tocsr()
        if not A.has_sorted_indices:
            A.sort_indices()
        pattern = (A.shape, hash(A.indptr.tobytes()), hash(A.indices.tobytes()))
        n, size, rank = A.shape[0], self.comm.getSize(), self.comm.getRank()
        r0, r1 = n * rank // size, n * (rank + 1) // size        # this rank's rows
        indptr = (A.indptr[r0:r1 + 1] - A.indptr[r0]).astype(PETSc.IntType)
        indices = A.indices[A.indptr[r0]:A.indptr[r1]].astype(PETSc.IntType)
        data = A.data[A.indptr[r0]:A.indptr[r1]]
        self._rows = (r0, r1)
        if self._mat is None or pattern != self._pattern:
            if self._mat is not None:
                self.ksp.reset()
                self._mat.destroy()
            self._mat = PETSc.Mat().createAIJ(((r1 - r0, n), (r1 - r0, n)), csr=(indptr, indices, data),
                                              comm=self.comm)
            self._pattern = pattern
            self.ksp.setOperators(self._mat)
            self.ksp.setFromOptions()
        else:
            self._mat.zeroEntries()
            self._mat.setValuesCSR(indptr, indices, data)
            self._mat.assemble()
            self.ksp.setOperators(self._mat)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve A z = rhs for one or several right-hand sides (columns)."""
        rhs = np.asarray(rhs, float)
        cols = rhs.reshape(rhs.shape[0], -1)
        out = np.empty_like(cols)
        b, z = self._mat.createVecs()
        r0, r1 = self._rows
        gather, z_all = PETSc.Scatter.toAll(z)
        for j in range(cols.shape[1]):
            b.setArray(cols[r0:r1, j])
            self.ksp.solve(b, z)
            reason = self.ksp.getConvergedReason()
            if reason < 0:
                raise SolverError(f"linear solve failed: KSP reason {reason}, "
                                  f"{self.ksp.getIterationNumber()} iterations, residual {self.ksp.getResidualNorm():.3e}")
            gather.scatter(z, z_all, addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            out[:, j] = z_all.getArray()
        if not np.all(np.isfinite(out)):
            raise SolverError("linear solve returned NaN (singular step matrix?)")
        return out.reshape(rhs.shape)
