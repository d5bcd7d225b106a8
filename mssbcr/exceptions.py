"""Every exception mssbcr raises on purpose.

Each class also inherits the built-in exception it refines, so ``except ValueError`` keeps working for
callers that do not know this module. Messages are one sentence that names the field, the index and the
offending value, e.g. ``agents[2].budget must be finite and >= 0, got -1.0``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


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


class InstanceTooLargeError(MssbcrError, ValueError):
    """The instance is too large for what was asked: its dense distance matrix (above
    :data:`mssbcr.instance.DENSE_LIMIT` locations), or a method whose size limit it exceeds. The message
    names the size, the limit and the methods that scale."""


class SolverError(MssbcrError, RuntimeError):
    """A backend failed, or returned something the checker refuses (infeasible, wrong claimed value,
    a bound below its own solution, OPTIMAL without a matching bound)."""


def shown(value: object, width: int = 60) -> str:
    """``value`` as it belongs in a one-line message: short, and never an error of its own.

    A list or dict is named by its kind and size (its ``repr`` may be huge or nested too deeply to print),
    an integer of more than 20 digits by its digit count (``str`` of one with over 4300 digits raises), and
    anything else by its ``repr`` cut to ``width`` characters.
    """
    if isinstance(value, list | tuple):
        return f"a list of {len(value)} entr{'y' if len(value) == 1 else 'ies'}"
    if isinstance(value, dict):
        return f"an object with {len(value)} field{'' if len(value) == 1 else 's'}"
    if isinstance(value, int) and not isinstance(value, bool) and not -(10**20) < value < 10**20:
        digits = value.bit_length() * 0.30103  # log10(2): no str() of a huge integer
        return f"an integer of about {int(digits) + 1} digits"
    try:
        text = repr(value)
    except (RecursionError, ValueError):  # a nested container or an oversized int inside an object
        return f"a {type(value).__name__}"
    return text if len(text) <= width else text[: width - 3] + "..."


def error_message(exc: BaseException) -> str:
    """The one line that stands for ``exc`` wherever an error is shown: the CLI's ``mssbcr: error: ...``, a
    results row's ``error`` column, a plugin or a warm-up that failed.

    An mssbcr error is its message (it names the field and the value); an ``OSError`` with a reason is
    ``<file>: <reason>`` (``out.csv: Permission denied``); anything else is ``<type>: <message>``
    (``ZeroDivisionError: division by zero``). Whitespace runs become one space; an empty message gives the
    type name alone.
    """
    text = " ".join(str(exc).split())
    name = type(exc).__name__
    if isinstance(exc, MssbcrError):
        return text or name
    if isinstance(exc, OSError) and exc.strerror:
        reason = " ".join(str(exc.strerror).split())
        return f"{exc.filename}: {reason}" if exc.filename not in (None, "") else reason
    return f"{name}: {text}" if text else name


@contextlib.contextmanager
def file_errors(path: object, unusable: str | None = None) -> Iterator[None]:
    """Read a file inside this block: every reason it cannot be read (missing, a directory, not UTF-8, no
    permission, a bad name) becomes one :class:`FormatError` sentence naming ``path`` (``unusable``: how the
    sentence names something that is no usable file name at all; default its quoted text)."""
    try:
        yield
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise FormatError(f"{path}: is a directory, not a file") from None
    except UnicodeDecodeError as exc:
        raise FormatError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:  # no permission, a name too long, a device error, ...
        raise FormatError(f"{path}: cannot be read ({exc.strerror or type(exc).__name__})") from None
    except (TypeError, ValueError) as exc:  # not a path; "embedded null byte" in the name
        raise FormatError(f"{unusable or repr(str(path))}: not a usable file name ({exc})") from None
