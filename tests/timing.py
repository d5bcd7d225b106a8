"""The suite's one rule for testing a time promise on shared, possibly loaded CI cores.

A method keeps its limit by checking a :class:`mssbcr.Deadline`; what it cannot interrupt (the last compiled
slice, building the answer, the checker) slows down with the machine. A test therefore allows 25% + 1 s over the
limit: enough for two busy neighbours on two cores, far below what a broken promise costs (a search that ignores
its limit runs for minutes or hours; the ones tested here would).
"""

from __future__ import annotations

#: Relative allowance over a time limit.
SLACK_FRACTION = 0.25
#: Seconds allowed over a time limit.
SLACK_SECONDS = 1.0


def allowed(limit: float, extra: float = 0.0) -> float:
    """The wall-clock seconds a call with ``limit`` may take in a test (``extra``: documented fixed costs)."""
    return limit * (1.0 + SLACK_FRACTION) + SLACK_SECONDS + extra
