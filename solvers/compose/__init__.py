"""The composition module: every pipeline of the shipped methods is declared here, and only here.

A backend in ``solvers/heuristics``, ``solvers/exact``, ``solvers/grip`` or ``solvers/references`` is one
algorithm: it never calls :func:`mssbcr.solve`, the registry, or another backend family (a test,
``tests/test_architecture.py``, enforces it). Where a method is several algorithms in turn (a warm start
before an exact solver, a local search after GRIP, PyVRP at the end of GRIP's search mode), the steps are
:class:`mssbcr.compose.Stage`\\ s of a :class:`mssbcr.compose.Pipeline` declared in this package and registered
under the name users already use; each stage's share of the time comes from one :class:`mssbcr.Deadline`.
"""
