"""fenics_membrane: closed Helfrich membranes in a spherical container.

Pipeline (each module imports only from those before it, plus ``errors``, ``params``, ``compat``):
params → surface (numpy) → mesh (dolfinx) → forms → solver → stepper → analysis → io/plot → cli.
"""
__version__ = "0.1.0"
