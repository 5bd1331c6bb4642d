"""STaRS+: fleet simulation and dispatch for ride-pooling (RP) and ride-pooling with meeting points (RPMP).

Importing the package does nothing but define its version: each stage lives in its sub-package
(see ``docs/architecture.md``), and numba's cache is set up by the modules that define kernels
(:mod:`starsplus._compile`).
"""

__version__ = "0.1.0"
