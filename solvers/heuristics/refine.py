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
from dataclasses import dataclass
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


def _initial_state(instance: Instance, initial: Solution | None):
    if initial is None:
        return ls.empty_state(instance)
    if not isinstance(initial, Solution):
        raise InvalidParameterError(
            f"initial must be a mssbcr.Solution or None, got {type(initial).__name__}"
        )
    ev = evaluate(instance, initial)  # structural errors raise InvalidSolutionError here
    if not ev.feasible:
        j = next(k for k, e in enumerate(ev.excess) if e > 0)
        raise InvalidParameterError(
            f"initial solution is infeasible: agents[{j}] tour length {ev.lengths[j]:.10g} exceeds its "
            f"budget {float(instance.budgets[j]):.10g}"
        )
    return ls.state_from_solution(instance, initial)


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
    deadline = clock.working().end if clock.limited else None
    T, cnt, lens, visited = _initial_state(instance, initial)
    # a tour the checker accepted may sit a hair above our cap: let it keep (never exceed) its length
    caps = np.maximum(ls.caps_for(instance), lens)
    rewards = np.asarray(instance.rewards, dtype=np.float64)
    start_reward = float(rewards[visited].sum())
    dist = instance.dist
    D, M, N = instance.num_depots, instance.num_agents, instance.num_nodes
    starts = np.asarray(instance.starts, dtype=np.int64)
    ends = np.asarray(instance.ends, dtype=np.int64)
    rbuf = np.empty(N + 2, dtype=np.int64)
    changed = np.ones(M, dtype=np.bool_)
    saved = np.empty(max(N, 1), dtype=np.int64)
    added = np.empty(max(N, 1), dtype=np.int64)
    counts = {"rounds": 0, "insertions": 0, "exchanges": 0, "ejections": 0, "relocates": 0, "swaps": 0}
    incumbents = [(0.0, start_reward)]
    converged = False
    sweeps = {name: _Sweep(dep) for name, dep in
              (("exchange", "gained"), ("eject", "any"), ("relocate", None), ("swap", None))}

    def out_of_time() -> bool:
        return deadline is not None and time.perf_counter() >= deadline

    while not out_of_time():
        if p.max_rounds is not None and counts["rounds"] >= p.max_rounds:
            break
        counts["rounds"] += 1
        moved = 0
        for j in np.flatnonzero(changed):
            ls.improve_agent_nb(dist, starts, ends, T, cnt, lens, int(j), rbuf)
        changed[:] = False
        k = greedy_fill(instance, T, cnt, lens, visited, caps, improve=True, ratio=p.ratio, deadline=deadline)
        counts["insertions"] += k
        moved += k
        if p.exchange and not out_of_time():
            act = sweeps["exchange"].active(cnt, lens, visited)
            k = int(ls.exchange_nb(dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, changed, act))
            counts["exchanges"] += k
            moved += k
        if p.eject and not out_of_time():
            act = sweeps["eject"].active(cnt, lens, visited)
            k = int(
                ls.eject_refill_nb(
                    dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, changed, act,
                    RATIOS[p.ratio], saved, added,
                )
            )
            counts["ejections"] += k
            moved += k
        if p.inter and M > 1 and not out_of_time():
            act = sweeps["relocate"].active(cnt, lens, visited)
            k = int(ls.relocate_nb(dist, starts, ends, caps, T, cnt, lens, changed, act))
            counts["relocates"] += k
            moved += k
            if not out_of_time():
                act = sweeps["swap"].active(cnt, lens, visited)
                k = int(ls.swap_nb(dist, starts, ends, caps, T, cnt, lens, changed, act))
                counts["swaps"] += k
                moved += k
        reward = float(rewards[visited].sum())
        if reward > incumbents[-1][1]:
            incumbents.append((time.perf_counter() - t0, reward))
        if moved == 0:
            converged = True
            break
    # a final intra-tour pass over tours the last moves touched (it only shortens them)
    for j in np.flatnonzero(changed):
        ls.improve_agent_nb(dist, starts, ends, T, cnt, lens, int(j), rbuf)
    solution = ls.state_to_solution(T, cnt, D)
    reward = float(rewards[visited].sum())
    return Outcome(
        solution=solution,
        status=Status.FEASIBLE,
        objective=reward,
        incumbents=incumbents,
        stats={
            **counts,
            "initial_reward": start_reward,
            "length": float(lens.sum()),
            "local_optimum": converged,
            "time_s": time.perf_counter() - t0,
        },
    )
