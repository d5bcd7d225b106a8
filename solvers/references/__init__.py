"""solvers.references"""
