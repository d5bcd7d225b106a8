"""One route for time: the :class:`Deadline` of a call, its reserve and its shares.

Every backend turns its ``time_limit`` into a :class:`Deadline` with :meth:`Deadline.after` (which also
accepts a :class:`Deadline`, so a pipeline can hand a stage the exact end it must keep) and asks it, never
the wall clock, how much time is left. A deadline is immutable: a callee gets a *child*
(:meth:`Deadline.share`, :meth:`Deadline.less`) that ends no later than its parent, and cannot move the
parent's end.

The one rule for reserves: a method stops its search :func:`reserve` seconds before the end (2% of the
limit plus 5 ms, at most 0.5 s), to leave time to build and return its answer; :meth:`Deadline.working` is
the deadline with that reserve taken off.

>>> from mssbcr import Deadline
>>> d = Deadline.after(10.0)
>>> d.share(0.1, cap=5.0).remaining() <= 1.0
True
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from .exceptions import InvalidParameterError

#: Fraction of the limit a method keeps back to return its answer (see :func:`reserve`).
RESERVE_FRACTION = 0.02
#: Fixed seconds a method keeps back to return its answer.
RESERVE_FIXED = 0.005
#: The reserve never exceeds this many seconds.
RESERVE_MAX = 0.5
#: The smallest ``time_limit`` :meth:`Deadline.limit` hands a callee (a positive number, as ``solve`` needs).
MIN_LIMIT = 1e-3


def reserve(seconds: float) -> float:
    """The seconds a method keeps back of a limit of ``seconds`` to return its answer."""
    if not math.isfinite(seconds):
        return 0.0
    return min(RESERVE_MAX, RESERVE_FRACTION * max(seconds, 0.0) + RESERVE_FIXED)


def check_time_limit(time_limit: object) -> float | None:
    """``time_limit`` as a float of seconds, or ``None``; one clear sentence for anything else."""
    if time_limit is None:
        return None
    if isinstance(time_limit, bool) or not isinstance(time_limit, int | float):
        raise InvalidParameterError(f"time_limit must be a number of seconds or None, got {time_limit!r:.60}")
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise InvalidParameterError(f"time_limit must be finite and > 0, got {time_limit}")
    return float(time_limit)


@dataclass(frozen=True)
class Deadline:
    """The end of one call in :func:`time.perf_counter` seconds (``math.inf``: no limit).

    Make one with :meth:`after`; ``seconds`` is the limit it was made with (``None``: none).
    """

    seconds: float | None = None
    start: float = field(default_factory=time.perf_counter)

    @classmethod
    def after(cls, time_limit: float | Deadline | None) -> Deadline:
        """A deadline ``time_limit`` seconds from now (validated), or ``time_limit`` itself if it is one."""
        if isinstance(time_limit, Deadline):
            return time_limit
        return cls(check_time_limit(time_limit))

    @property
    def end(self) -> float:
        return math.inf if self.seconds is None else self.start + self.seconds

    @property
    def limited(self) -> bool:
        return self.seconds is not None

    def elapsed(self) -> float:
        """Seconds since the deadline was made."""
        return time.perf_counter() - self.start

    def remaining(self) -> float:
        """Seconds left (``math.inf`` without a limit; never negative)."""
        return max(0.0, self.end - time.perf_counter()) if self.limited else math.inf

    def expired(self, margin: float = 0.0) -> bool:
        """Whether no more than ``margin`` seconds are left."""
        return self.limited and self.remaining() <= margin

    def limit(self) -> float | None:
        """The time left as a ``time_limit`` for a callee: ``None`` without a limit, else at least
        :data:`MIN_LIMIT`."""
        return None if not self.limited else max(MIN_LIMIT, self.remaining())

    def less(self, seconds: float) -> Deadline:
        """A child that ends ``seconds`` earlier (no earlier than now)."""
        if not self.limited:
            return self
        now = time.perf_counter()
        return Deadline(max(0.0, self.end - seconds - now), now)

    def working(self) -> Deadline:
        """The child a method searches within: this deadline less its :func:`reserve`."""
        return self if self.seconds is None else self.less(reserve(self.seconds))

    def share(self, fraction: float, cap: float | None = None) -> Deadline:
        """A child with ``fraction`` of the time left, at most ``cap`` seconds; without a limit, ``cap``
        seconds (or no limit when ``cap`` is ``None``). Never ends after this deadline."""
        if not 0.0 <= fraction <= 1.0:
            raise InvalidParameterError(f"a deadline's share must be in [0, 1], got {fraction}")
        now = time.perf_counter()
        if not self.limited:
            return Deadline(cap, now)
        seconds = fraction * max(0.0, self.end - now)
        if cap is not None:
            seconds = min(seconds, cap)
        return Deadline(seconds, now)


__all__ = ["MIN_LIMIT", "RESERVE_FIXED", "RESERVE_FRACTION", "RESERVE_MAX", "Deadline", "check_time_limit", "reserve"]
