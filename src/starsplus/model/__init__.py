"""Model: the fleet and request state as a struct of arrays, the paper's vehicle state machine, and
the layouts (parameter and counter vectors) the kernels share.
"""
