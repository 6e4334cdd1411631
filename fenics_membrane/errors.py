"""Errors that reach the user as one line and exit status 2 (bad input) or 1 (failed run)."""


class InputError(ValueError):
    """Bad user input: option values, impossible targets, unusable meshes."""


class DivergenceError(RuntimeError):
    """A run that produced NaN or inverted triangles; the last good checkpoint is kept."""


class SolverError(RuntimeError):
    """A linear solve that did not converge; carries PETSc's reason and iteration count."""
