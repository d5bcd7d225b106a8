"""The signal plumbing of a batch: how :func:`mssbcr.batch.run_batch` stops on SIGINT/SIGTERM and how its
worker processes keep out of the way.

- :class:`StopSignals` (the parent, main thread): the first SIGINT or SIGTERM marks the batch stopped and
  raises :class:`KeyboardInterrupt`; a wakeup pipe also sees a signal that a backend caught and swallowed
  (OR-Tools does), and :meth:`StopSignals.held` keeps a row's write and its count together.
- :func:`sigint_ignored` (the parent, while it spawns workers): a worker inherits an ignored SIGINT, so a
  Ctrl-C while it still imports cannot print a traceback from it.
- :func:`ignore_sigint` (a worker): the parent handles Ctrl-C and stops the workers.
- :func:`forked_helper` (a process forked to compute for its parent): no inherited handler or wakeup fd.

Signal handlers can only be set in the main thread; elsewhere these are no-ops and the defaults apply.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from typing import Any


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def ignore_sigint() -> None:
    """Ignore SIGINT in this process from now on (no-op outside the main thread)."""
    with contextlib.suppress(ValueError, OSError):
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def forked_helper() -> None:
    """The initializer of a process forked to compute for its parent (GRIP's cell workers): SIGINT ignored (the
    parent handles Ctrl-C), SIGTERM back to the default (the parent's ``terminate`` ends it without running an
    inherited handler that raises), and no wakeup fd (the parent's :class:`StopSignals` pipe is inherited; a
    signal to the helper written there would read as one to the parent)."""
    with contextlib.suppress(ValueError, OSError):
        signal.set_wakeup_fd(-1)
    for signum, disposition in ((signal.SIGINT, signal.SIG_IGN), (signal.SIGTERM, signal.SIG_DFL)):
        with contextlib.suppress(ValueError, OSError):
            signal.signal(signum, disposition)


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT in this process for the block (main thread only).

    A worker process spawned in the block inherits the ignored disposition (it survives ``exec``, and Python
    keeps an ignored SIGINT), so a Ctrl-C that lands while the worker is still importing cannot print a
    ``KeyboardInterrupt`` traceback from it; the worker's initializer then ignores SIGINT for good. The block
    only starts processes (milliseconds each); a Ctrl-C inside it is ignored, and the next one stops the batch.
    """
    if not _in_main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class StopSignals:
    """While active (main thread only): the first SIGINT/SIGTERM sets ``signum`` and raises
    :class:`KeyboardInterrupt`; later ones only count. A wakeup pipe (:func:`signal.set_wakeup_fd`) also
    sees a signal that a backend caught with a handler of its own and swallowed; :meth:`check` reads it."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None
        self._held = self._deferred = False
        self._old: dict[int, Any] = {}
        self._pipe: tuple[int, int] | None = None
        self._old_fd = -1

    def __enter__(self) -> StopSignals:
        if not _in_main_thread():
            return self  # signal handlers can only be set in the main thread: default behaviour there
        r, w = os.pipe()
        os.set_blocking(r, False)
        os.set_blocking(w, False)
        try:
            self._old_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        except ValueError:
            os.close(r)
            os.close(w)
        else:
            self._pipe = (r, w)
        self._old = {s: signal.getsignal(s) for s in self.SIGNALS}
        self.arm()
        return self

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is None:
            self.signum = signum
            if self._held:
                self._deferred = True
                return
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """A block a stop signal does not cut: one arriving inside it is raised (as :class:`KeyboardInterrupt`)
        when the block ends, so a row is written *and* counted, or neither."""
        self._held, self._deferred = True, False
        try:
            yield
        finally:
            self._held = False
        if self._deferred:
            self._deferred = False
            raise KeyboardInterrupt

    def arm(self) -> None:
        """(Re)install the handlers: a backend such as OR-Tools resets SIGINT to the default after solving."""
        for s in self._old:
            with contextlib.suppress(ValueError, OSError):
                signal.signal(s, self._handler)

    def check(self) -> bool:
        """Whether a stop signal arrived (also one a backend swallowed)."""
        if self._pipe is not None:
            with contextlib.suppress(BlockingIOError, InterruptedError, OSError):
                while data := os.read(self._pipe[0], 512):
                    for b in data:
                        if b in self.SIGNALS and self.signum is None:
                            self.signum = b
        return self.signum is not None

    def __exit__(self, *exc: object) -> None:
        for s, old in self._old.items():
            with contextlib.suppress(ValueError, OSError, TypeError):
                signal.signal(s, old if old is not None else signal.SIG_DFL)
        if self._pipe is not None:
            with contextlib.suppress(ValueError):
                signal.set_wakeup_fd(self._old_fd)
            for fd in self._pipe:
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._pipe = None


__all__ = ["StopSignals", "ignore_sigint", "sigint_ignored"]
