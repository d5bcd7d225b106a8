"""``refine``: local search from an initial solution, always within budget.

Moves, applied in rounds until none applies (a local optimum) or the time limit passes:

1. intra-tour 2-opt and or-opt on every tour that changed;
2. cost-benefit insertion of unvisited nodes (the ``insertion`` greedy's step, into the current tours);
3. exchange of a visited node for an unvisited one of higher reward, and eject-and-refill: remove one
   visited node and refill its tour greedily with other unvisited nodes, kept when the reward rises
   ("one out, several in");
4. inter-agent relocate of one node, and swap of two nodes, where that shortens the total length (the freed
   budget lets step 2 insert more in the next round).

Every state it passes through is feasible; the reward never decreases and, at equal reward, the total length
strictly decreases, so the search terminates. The result is never worse than ``initial``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, InvalidParameterError, Outcome, Solution, Status, evaluate
from mssbcr.params import check_bool, check_choice, check_int, make_params

from . import _local_search as ls
from .insertion import RATIOS, greedy_fill


@dataclass(frozen=True)
class RefineParams:
    """Parameters of ``refine``.

    - ``inter``: use the inter-agent moves (relocate, swap).
    - ``exchange``: use the visited-for-unvisited exchange.
    - ``eject``: use eject-and-refill.
    - ``ratio``: the insertion key (as for ``insertion``).
    - ``max_rounds``: cap on the number of rounds (``None``: until a local optimum).
    """

    inter: bool = True
    exchange: bool = True
    eject: bool = True
    ratio: str = "reward_per_length"
    max_rounds: int | None = None

    def __post_init__(self) -> None:
        for name in ("inter", "exchange", "eject"):
            check_bool(name, getattr(self, name))
        check_choice("ratio", self.ratio, RATIOS)
        check_int("max_rounds", self.max_rounds, 1, none=True)

    @classmethod
    def from_kwargs(cls, **params: Any) -> RefineParams:
        return make_params(cls, "refine", params)


class _Sweep:
    """What a neighbourhood saw at its last sweep, to skip agents whose moves cannot have changed.

    ``depends_on_unvisited``: ``"gained"`` (the moves of an unchanged tour change only when a node becomes
    unvisited: exchange), ``"any"`` (they change whenever the unvisited set does: eject-and-refill, whose
    greedy refill is not monotone in the candidate set) or ``None`` (they depend on the tours only:
    relocate, swap).
    """

    def __init__(self, depends_on_unvisited: str | None) -> None:
        self.depends = depends_on_unvisited
        self.cnt: np.ndarray | None = None
        self.lens: np.ndarray | None = None
        self.visited: np.ndarray | None = None

    def active(self, cnt: np.ndarray, lens: np.ndarray, visited: np.ndarray) -> np.ndarray:
        """The agents to try now (and remember the state for the next sweep)."""
        if self.cnt is None or self.lens is None or self.visited is None:
            act = np.ones(cnt.shape[0], dtype=np.bool_)
        else:
            act = (cnt != self.cnt) | (lens != self.lens)
            if self.depends == "gained" and bool((self.visited & ~visited).any()):
                act[:] = True
            elif self.depends == "any" and bool((self.visited != visited).any()):
                act[:] = True
        self.cnt, self.lens, self.visited = cnt.copy(), lens.copy(), visited.copy()
        return act


def checked_initial(instance: Instance, initial: Solution | None) -> Solution | None:
    """``initial`` when it is ``None`` or a feasible :class:`~mssbcr.Solution` of ``instance``; otherwise one
    sentence (:class:`~mssbcr.InvalidParameterError`, or the checker's for a malformed solution)."""
    if initial is None:
        return None
    if not isinstance(initial, Solution):
        raise InvalidParameterError(f"initial must be a mssbcr.Solution or None, got {type(initial).__name__}")
    ev = evaluate(instance, initial)  # structural errors raise InvalidSolutionError here
    if not ev.feasible:
        j = next(k for k, e in enumerate(ev.excess) if e > 0)
        raise InvalidParameterError(
            f"initial solution is infeasible: agents[{j}] tour length {ev.lengths[j]:.10g} exceeds its "
            f"budget {float(instance.budgets[j]):.10g}"
        )
    return initial


def _initial_state(instance: Instance, initial: Solution | None):
    initial = checked_initial(instance, initial)
    return ls.empty_state(instance) if initial is None else ls.state_from_solution(instance, initial)


@dataclass
class _Search:
    """The arrays of one ``refine`` call and its move counters; :meth:`round` is one pass of every move."""

    instance: Instance
    p: RefineParams
    T: np.ndarray
    cnt: np.ndarray
    lens: np.ndarray
    visited: np.ndarray
    caps: np.ndarray
    deadline: float | None
    counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            ("rounds", "insertions", "exchanges", "ejections", "relocates", "swaps"), 0
        )
    )

    def __post_init__(self) -> None:
        inst = self.instance
        self.rewards = np.asarray(inst.rewards, dtype=np.float64)
        self.dist = inst.dist
        self.starts = np.asarray(inst.starts, dtype=np.int64)
        self.ends = np.asarray(inst.ends, dtype=np.int64)
        N = inst.num_nodes
        self.rbuf = np.empty(N + 2, dtype=np.int64)
        self.changed = np.ones(inst.num_agents, dtype=np.bool_)
        self.saved = np.empty(max(N, 1), dtype=np.int64)
        self.added = np.empty(max(N, 1), dtype=np.int64)
        self.sweeps = {
            name: _Sweep(dep)
            for name, dep in (("exchange", "gained"), ("eject", "any"), ("relocate", None), ("swap", None))
        }

    def out_of_time(self) -> bool:
        return self.deadline is not None and time.perf_counter() >= self.deadline

    def reward(self) -> float:
        return float(self.rewards[self.visited].sum())

    def improve_changed(self) -> None:
        """The intra-tour local search on every tour a move changed since the last call."""
        for j in np.flatnonzero(self.changed):
            ls.improve_agent_nb(self.dist, self.starts, self.ends, self.T, self.cnt, self.lens, int(j), self.rbuf)
        self.changed[:] = False

    def _count(self, name: str, k: int) -> int:
        self.counts[name] += int(k)
        return int(k)

    def round(self) -> int:
        """One round of the moves (see the module docstring); returns how many moves it made."""
        p, inst, c = self.p, self.instance, self.counts
        args = (self.dist, self.starts, self.ends, self.caps)
        state = (self.T, self.cnt, self.lens)
        c["rounds"] += 1
        self.improve_changed()
        moved = self._count(
            "insertions",
            greedy_fill(inst, *state, self.visited, self.caps, improve=True, ratio=p.ratio, deadline=self.deadline),
        )
        D, vis, ch = inst.num_depots, self.visited, self.changed
        if p.exchange and not self.out_of_time():
            act = self.sweeps["exchange"].active(self.cnt, self.lens, vis)
            moved += self._count("exchanges", ls.exchange_nb(*args, self.rewards, D, *state, vis, ch, act))
        if p.eject and not self.out_of_time():
            act = self.sweeps["eject"].active(self.cnt, self.lens, vis)
            moved += self._count(
                "ejections",
                ls.eject_refill_nb(
                    *args, self.rewards, D, *state, vis, ch, act, RATIOS[p.ratio], self.saved, self.added
                ),
            )
        if p.inter and inst.num_agents > 1 and not self.out_of_time():
            act = self.sweeps["relocate"].active(self.cnt, self.lens, vis)
            moved += self._count("relocates", ls.relocate_nb(*args, *state, ch, act))
            if not self.out_of_time():
                act = self.sweeps["swap"].active(self.cnt, self.lens, vis)
                moved += self._count("swaps", ls.swap_nb(*args, *state, ch, act))
        return moved


def run(
    instance: Instance,
    *,
    time_limit: float | None,
    seed: int,
    initial: Solution | None = None,
    **params: Any,
) -> Outcome:
    """Backend of ``method="refine"`` (see the module docstring); ``seed`` is unused (deterministic)."""
    clock = Deadline.after(time_limit)
    t0 = clock.start
    p = RefineParams.from_kwargs(**params)
    T, cnt, lens, visited = _initial_state(instance, initial)
    # a tour the checker accepted may sit a hair above our cap: let it keep (never exceed) its length
    caps = np.maximum(ls.caps_for(instance), lens)
    search = _Search(instance, p, T, cnt, lens, visited, caps, clock.working().end if clock.limited else None)
    start_reward = search.reward()
    incumbents = [(0.0, start_reward)]
    converged = False
    while not search.out_of_time():
        if p.max_rounds is not None and search.counts["rounds"] >= p.max_rounds:
            break
        moved = search.round()
        reward = search.reward()
        if reward > incumbents[-1][1]:
            incumbents.append((time.perf_counter() - t0, reward))
        if moved == 0:
            converged = True
            break
    search.improve_changed()  # a final intra-tour pass over tours the last moves touched (it only shortens them)
    return Outcome(
        solution=ls.state_to_solution(T, cnt, instance.num_depots),
        status=Status.FEASIBLE,
        objective=search.reward(),
        incumbents=incumbents,
        stats={
            **search.counts,
            "initial_reward": start_reward,
            "length": float(lens.sum()),
            "local_optimum": converged,
            "time_s": time.perf_counter() - t0,
        },
    )
