"""solvers.grip"""
