"""Every exception mssbcr raises on purpose.

Each class also inherits the built-in exception it refines, so ``except ValueError`` keeps working for
callers that do not know this module. Messages are one sentence that names the field, the index and the
offending value, e.g. ``agents[2].budget must be finite and >= 0, got -1.0``.
"""

from __future__ import annotations


class MssbcrError(Exception):
    """Base class of every error raised by mssbcr."""


class InvalidInstanceError(MssbcrError, ValueError):
    """The instance data is malformed: wrong shape, NaN/inf, negative reward or budget, bad index, ..."""


class InvalidSolutionError(MssbcrError, ValueError):
    """The solution is structurally wrong for its instance (wrong number of tours, a node twice, ...).

    Budget violations are *not* structural: :func:`mssbcr.evaluate` measures them instead.
    """


class FormatError(MssbcrError, ValueError):
    """A file could not be read: unknown format tag, malformed JSON, missing or mistyped field."""


class UnknownMethodError(MssbcrError, KeyError):
    """``solve(method=...)`` names a method that no installed backend registers."""

    def __str__(self) -> str:  # KeyError would repr() the message and add quotes
        return str(self.args[0]) if self.args else ""


class MissingDependencyError(MssbcrError, ImportError):
    """The method exists but a module it needs is not installed; the message names the pip extra."""


class DataNotFoundError(MssbcrError, FileNotFoundError):
    """The shipped data folder (``instances/``) or a file in it cannot be found; the message says where it
    looked and how to point ``$MSSBCR_DATA`` at a copy."""


class InvalidParameterError(MssbcrError, ValueError):
    """A solver parameter (time limit, seed, backend option) is out of range or unknown."""


class ResultsBusyError(MssbcrError, BlockingIOError):
    """Another batch is writing the same results CSV right now (two writers would duplicate rows)."""


class SolverError(MssbcrError, RuntimeError):
    """A backend failed, or returned something the checker refuses (infeasible, wrong claimed value,
    a bound below its own solution, OPTIMAL without a matching bound)."""
