"""Simulation: the event loop over rebalancing intervals, the rebalancers, and the pipeline that loads
the inputs, builds the oracle and runs the loop.
"""
