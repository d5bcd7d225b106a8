"""Dask worker preload for the LocalCluster :class:`mssbcr.dask_executor.DaskExecutor` starts itself.

Ctrl-C in a terminal sends SIGINT to the whole foreground process group, worker processes included.
The client handles it (:func:`mssbcr.batch.run_batch` stops, cancels what is in flight and closes the
cluster, which stops the workers); a worker that took the signal itself would die with a
``KeyboardInterrupt`` traceback on the terminal. So the workers ignore SIGINT; SIGTERM and SIGKILL still
end them.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """Ignore SIGINT in this worker process (dask runs this on the worker's main thread)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
