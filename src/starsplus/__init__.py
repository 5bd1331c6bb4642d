"""STaRS+: fleet simulation and dispatch for ride-pooling (RP) and ride-pooling with meeting points (RPMP)."""

from starsplus._jitcache import ensure_consistent as _ensure_jit_cache

__version__ = "0.1.0"

_ensure_jit_cache()
