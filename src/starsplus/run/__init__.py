"""One run, from a config to its run directory: the tables from the simulation's state
(:mod:`~starsplus.run.tables`), the run itself (:mod:`~starsplus.run.scenario`) and the check of
its inputs before it (:mod:`~starsplus.run.check`). Above :mod:`starsplus.rundir`, the run
directory's contract, which imports nothing of the simulator.
"""
