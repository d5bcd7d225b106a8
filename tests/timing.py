"""The suite's one rule for testing a time promise on shared, possibly loaded CI cores.

A method keeps its limit by checking a :class:`mssbcr.Deadline`; what it cannot interrupt (the last compiled
slice, building the answer, the checker) slows down with the machine. A test therefore allows 25% over the limit
plus 1 s of such fixed costs, and the fixed costs scale with how loaded the machine is right now
(:func:`load_factor`: 1 on idle cores, about 10 for a test at ``nice 10`` beside two CPU-bound jobs on two cores).
That is far below what a broken promise costs: a search that ignores its limit runs for minutes or hours (the
ones tested here would), whatever the load.
"""

from __future__ import annotations

import time

#: Relative allowance over a time limit.
SLACK_FRACTION = 0.25
#: Seconds of fixed (uninterruptible) costs allowed over a time limit on idle cores.
SLACK_SECONDS = 1.0
#: CPU seconds of the probe behind :func:`load_factor`.
PROBE_CPU_S = 0.05


def load_factor() -> float:
    """Wall over CPU seconds of a short CPU-bound loop in this process: 1 on idle cores, about ``1 / share``
    when other jobs take the cores (measured now, beside whatever else runs)."""
    t0, c0 = time.perf_counter(), time.process_time()
    n = 0
    while time.process_time() - c0 < PROBE_CPU_S:
        n += 1
    return max(1.0, (time.perf_counter() - t0) / max(time.process_time() - c0, 1e-9))


def allowed(limit: float, extra: float = 0.0) -> float:
    """The wall-clock seconds a call with ``limit`` may take in a test (``extra``: documented fixed costs)."""
    return limit * (1.0 + SLACK_FRACTION) + (SLACK_SECONDS + extra) * load_factor()
