"""solvers.routing"""
