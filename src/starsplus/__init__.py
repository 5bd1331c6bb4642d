"""STaRS+: fleet simulation and dispatch for ride-pooling (RP) and ride-pooling with meeting points (RPMP)."""

__version__ = "0.1.0"
