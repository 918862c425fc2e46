"""The simulator's compiled step: the records (work), the step (begin / advance / record / update),
the sampled controller (servo), the implicit law, the inclusion solvers.
"""
