"""What every exact backend's ``run`` shares around its native solver: running it so that Ctrl-C and a deadline stop
it (:func:`interruptible`, for HiGHS :func:`run_highs`), a quiet HiGHS, the incumbent and bound bookkeeping that
ends in the :class:`mssbcr.Outcome` (:class:`Incumbent`), the outcome when the time runs out before the solver
could start (:func:`out_of_time`), and the meaning of the native statuses (each backend's ``STATUS_MAP``,
:func:`native_status`)."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Solution, SolverError, Status, evaluate
from mssbcr.metrics import meets

from ._common import ExactParams, initial_start, make_feasible, order_for_symmetry


def interruptible(call: Any, stop: Any, deadline: float | None = None) -> Any:
    """``call()``, run so that Ctrl-C (SIGINT) interrupts it: the solver runs in a worker thread while the
    calling thread waits (a wait that Python's signal handling interrupts); on :class:`KeyboardInterrupt`,
    ``stop()`` asks the solver to end its search, the worker is waited for a moment and the interrupt is
    raised again, so a backend never turns Ctrl-C into a normal return. With ``deadline`` (``perf_counter``
    seconds) ``stop()`` is also called once that moment has passed, for solvers without a clock of their own.
    Off the main thread (which never sees SIGINT) and without a deadline, ``call()`` runs directly."""
    import threading

    if deadline is None and threading.current_thread() is not threading.main_thread():
        return call()
    box: dict[str, Any] = {}
    # An Event, not Thread.join: on Python 3.11 a KeyboardInterrupt that lands inside join() can leave the
    # thread marked finished while the native solver still runs, and the process then aborts at exit.
    done = threading.Event()

    def target() -> None:
        try:
            box["value"] = call()
        except BaseException as exc:  # handed to the caller below
            box["error"] = exc
        finally:
            done.set()

    worker = threading.Thread(target=target, name="mssbcr-exact-solve", daemon=True)
    worker.start()
    poll = 0.02 if deadline is not None else 0.05
    stopped = False
    try:
        while not done.wait(poll):
            if deadline is not None and not stopped and time.perf_counter() > deadline:
                stop()
                stopped = True
    except KeyboardInterrupt:
        stop()
        with contextlib.suppress(KeyboardInterrupt):  # a second Ctrl-C must not leave the solver running
            done.wait(STOP_WAIT_S)
        raise
    if "error" in box:
        raise box["error"]
    return box["value"]


def run_highs(h: Any, seconds: float | None) -> None:
    """``h.run()`` stopped ``seconds`` from now (``None``: no limit) and on Ctrl-C (the KeyboardInterrupt is
    raised again, :func:`interruptible`): HiGHS checks its own ``time_limit`` coarsely (a MIP of a million columns
    ran 5 minutes past it), so its simplex, IPM and MIP callbacks interrupt it at the deadline."""
    end = math.inf if seconds is None else time.perf_counter() + max(float(seconds), 0.01)
    halt = {"now": False}

    def stop(e: Any) -> None:
        if halt["now"] or time.perf_counter() > end:
            e.interrupt()

    for callback in (h.cbMipInterrupt, h.cbSimplexInterrupt, h.cbIpmInterrupt):
        callback.subscribe(stop)
    interruptible(h.run, lambda: halt.__setitem__("now", True))


def new_highs(verbose: bool = False) -> Any:
    """A ``highspy.Highs`` without its copyright banner on stdout (highspy 1.16 prints it in the constructor,
    before any option can be set; HiGHS issue #1932), unless ``verbose``: stdout's file descriptor is pointed
    at /dev/null for the constructor only."""
    import os
    import sys

    import highspy

    if verbose:
        return highspy.Highs()
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            return highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


#: How long an interrupted solve waits for the native solver to end its search before re-raising.
STOP_WAIT_S = 1.0


def out_of_time(
    instance: Instance,
    candidates: Sequence[np.ndarray] | None,
    start: Solution | None,
    incumbents: list[tuple[float, float]],
    stats: dict[str, Any],
) -> Any:
    """The outcome when the time limit is spent before the solver could run (model building included).

    The bound is the total reward of the nodes some agent can reach at all (valid: preprocessing keeps
    every node of every float-feasible tour; all nodes when ``candidates`` is None); the solution is the
    warm start, or none (NO_SOLUTION).
    """
    reach = np.zeros(instance.num_nodes, dtype=bool)
    for c in candidates if candidates is not None else [np.arange(instance.num_nodes)]:
        reach[np.asarray(c, dtype=np.int64)] = True
    bound = float(instance.rewards[reach].sum())
    stats = {**stats, "timed_out_before_solve": True}
    if start is None:
        return Outcome(None, Status.NO_SOLUTION, bound=bound, incumbents=incumbents, stats=stats)
    value = evaluate(instance, start).reward
    return Outcome(start, Status.FEASIBLE, objective=value, bound=max(bound, value), incumbents=incumbents, stats=stats)


@dataclass
class Incumbent:
    """What every exact backend tracks during a call: the best float-feasible solution, its value (-1 while
    there is none), the incumbent history and the bound trace, and an optional ``cutoff`` (:attr:`level`);
    :meth:`outcome` turns them into the result."""

    deadline: Deadline
    best: Solution | None = None
    value: float = -1.0
    incumbents: list[tuple[float, float]] = field(default_factory=list)
    trace: list[tuple[float, float]] = field(default_factory=list)
    #: a value the caller asks to beat (``bnp``'s ``cutoff``): no solution worth at most it is searched for
    cutoff: float = -math.inf

    @property
    def level(self) -> float:
        """What a node's bound must exceed to be searched: the incumbent's value or the cutoff, the larger
        (-inf with neither)."""
        return max(self.value if self.best is not None else -math.inf, self.cutoff)

    @classmethod
    def warm(
        cls, instance: Instance, params: ExactParams, deadline: Deadline, classes: list[list[int]] | None = None
    ) -> tuple[Incumbent, Solution | None]:
        """The incumbent that starts from ``initial`` (:func:`initial_start`, put in the symmetry order of
        ``classes``), and that start (or None)."""
        start = initial_start(instance, params)
        if start is not None and classes:
            start = order_for_symmetry(start, instance, classes)
        inc = cls(deadline)
        if start is not None:
            inc.take(start, evaluate(instance, start).reward)
        return inc, start

    @property
    def found(self) -> bool:
        return self.best is not None

    def take(self, solution: Solution, value: float, at: float | None = None) -> bool:
        """Keep ``solution`` (of float-feasible ``value``) when it beats the incumbent by more than 1e-12;
        ``at`` is the moment to record (default: now)."""
        if value > self.value + 1e-12:
            self.best, self.value = solution, value
            self.incumbents.append((self.deadline.elapsed() if at is None else at, value))
            return True
        return False

    def repair(self, instance: Instance, solution: Solution, bound: float | None = None) -> int:
        """Offer a solver's solution made float-feasible (:func:`make_feasible`); with ``bound``, the solver's
        bound at that moment joins the trace. Returns the number of tours that needed fixing."""
        sol, fixed = make_feasible(instance, solution)
        value = evaluate(instance, sol).reward
        t = self.deadline.elapsed()
        if bound is not None:
            self.trace.append((t, bound))
        self.take(sol, value, at=t)
        return fixed

    def outcome(self, bound: float, stats: dict[str, Any]) -> Outcome:
        """The final :class:`mssbcr.Outcome`: ``bound`` ends the trace (``stats["bound_trace"]``); a bound met
        within the optimality tolerance is raised to the incumbent's value and the status is OPTIMAL, otherwise
        FEASIBLE (NO_SOLUTION without an incumbent)."""
        self.trace.append((self.deadline.elapsed(), bound))
        stats["bound_trace"] = self.trace
        if self.best is None:
            return Outcome(None, Status.NO_SOLUTION, bound=bound, incumbents=self.incumbents, stats=stats)
        value = self.value
        if meets(value, bound):
            bound = max(bound, value)
        status = Status.OPTIMAL if meets(value, bound) else Status.FEASIBLE
        return Outcome(self.best, status, objective=value, bound=bound, incumbents=self.incumbents, stats=stats)


#: What a native solver status means to a backend's ``STATUS_MAP`` (native status name -> one of these): the
#: solver ran (its bound and solution are read), it proved nothing (the bound falls back to the reachable
#: rewards), it found the relaxed model infeasible, or it failed. A name not in the table means RAN.
RAN, UNPROVEN, INFEASIBLE, FAILED = "ran", "unproven", "infeasible", "failed"


def native_status(method: str, name: str, table: dict[str, str], detail: Any = None) -> str:
    """The meaning of native status ``name`` in ``table``; raise :class:`mssbcr.SolverError` for INFEASIBLE (the
    relaxed model always has the all-idle solution, so that is a modelling error) and FAILED (``detail()``, when
    given, says what failed)."""
    kind = table.get(name, RAN)
    if kind == INFEASIBLE:
        raise SolverError(f"{method} finds the relaxed model infeasible, yet all-idle is feasible")
    if kind == FAILED:
        raise SolverError(f"{method} failed: {detail() if detail is not None else name}")
    return kind
