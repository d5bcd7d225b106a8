"""The tiny named instances in ``tests/data/`` for the backend tests (the file name says what it holds).

Import as ``from fixtures import tiny`` (pytest puts ``tests/`` on the path through its conftest.py).

- ``OpenPathsOneStranded``: agent 0 a closed tour at (0, 0) with budget 2; agent 1 must go (0, 0) -> (10, 0)
  with budget 3, so it can only stay idle. The optimum is 3 (agent 0 serves nodes 0 and 1).
- ``StartEndDifferBothServe``: two agents, both from depot 0 to depot 1 (one unit apart), budget 1.8 each,
  seven random nodes.
- ``AgentReachesNothing``: agent 1 has budget 0 and must stay idle; agent 0 serves a few of five nodes.
- ``AsymmetricNonMetricExplicit``: an explicit asymmetric, non-metric matrix over 2 depots + 6 nodes.
"""

from __future__ import annotations

from pathlib import Path

from mssbcr import Instance, read_instance

DATA = Path(__file__).parent / "data"


def tiny(name: str) -> Instance:
    """``tests/data/<name>.json`` (read as a user's file is: some of them are suspicious on purpose, and reading
    reports it as an :class:`~mssbcr.InstanceWarning`)."""
    return read_instance(DATA / f"{name}.json")
