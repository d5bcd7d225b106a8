"""solvers.exact"""
