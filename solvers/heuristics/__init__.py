"""solvers.heuristics"""
