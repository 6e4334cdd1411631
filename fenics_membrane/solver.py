"""PETSc linear solver for the step systems: sees matrices and options, never physics.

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
    """KSP (default: MUMPS LU) on a serial CSR matrix with in-place refills."""

    def __init__(self, params: SolverParams, comm=PETSc.COMM_SELF):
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
        indptr, indices = A.indptr.astype(PETSc.IntType), A.indices.astype(PETSc.IntType)
        if self._mat is None or pattern != self._pattern:
            if self._mat is not None:
                self.ksp.reset()
                self._mat.destroy()
            self._mat = PETSc.Mat().createAIJ(A.shape, csr=(indptr, indices, A.data), comm=self.comm)
            self._pattern = pattern
            self.ksp.setOperators(self._mat)
            self.ksp.setFromOptions()
        else:
            self._mat.zeroEntries()
            self._mat.setValuesCSR(indptr, indices, A.data)
            self._mat.assemble()
            self.ksp.setOperators(self._mat)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve A z = rhs for one or several right-hand sides (columns)."""
        rhs = np.asarray(rhs, float)
        cols = rhs.reshape(rhs.shape[0], -1)
        out = np.empty_like(cols)
        b, z = self._mat.createVecs()
        for j in range(cols.shape[1]):
            b.setArray(cols[:, j])
            self.ksp.solve(b, z)
            reason = self.ksp.getConvergedReason()
            if reason < 0:
                raise SolverError(f"linear solve failed: KSP reason {reason}, "
                                  f"{self.ksp.getIterationNumber()} iterations, residual {self.ksp.getResidualNorm():.3e}")
            out[:, j] = z.getArray()
        if not np.all(np.isfinite(out)):
            raise SolverError("linear solve returned NaN (singular step matrix?)")
        return out.reshape(rhs.shape)
