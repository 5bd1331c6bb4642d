"""The run directory: the one contract between the simulator and everything after it.

Writing (tables from the simulation state, metrics) and reading back (:class:`~starsplus.rundir.read.RunDir`).
"""
