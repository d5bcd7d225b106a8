"""``insertion``: the cost-benefit insertion greedy.

Repeatedly insert the (node, agent, position) with the highest reward per unit of added tour length that
keeps the agent within its budget, re-optimise the changed tour with 2-opt + or-opt (after which more may
fit), until nothing fits. Insertion costs live in an ``(M, N)`` matrix of which only the changed agent's
row is recomputed after each step. Deterministic: ties go to the higher reward, the smaller added length,
the lower node, the lower agent (see :func:`solvers.heuristics._local_search.select_insertion_nb`);
``seed`` is unused.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Status
from mssbcr.params import check_bool, check_choice, check_int, make_params
from solvers.routing.granular import DEFAULT_K

from . import _local_search as ls
from ._granular import LS_MOVES

RATIOS = {"reward_per_length": ls.RATIO_REWARD_PER_LENGTH, "reward": ls.RATIO_REWARD}

#: Insertions done per compiled call between two checks of the time limit.
STEPS_PER_CHECK = 64


@dataclass(frozen=True)
class InsertionParams:
    """Parameters of ``insertion``.

    - ``improve``: re-optimise the changed tour with 2-opt + or-opt after every insertion (granular: the
      tours are re-optimised once per round instead, and ``False`` stops after the first round).
    - ``ratio``: the greedy key, ``"reward_per_length"`` (reward / added length; a zero added length counts as
      an infinite ratio) or ``"reward"`` (largest reward that fits).
    - ``granular``: the city-scale search (:mod:`solvers.heuristics._granular`: no dense matrix, insertion
      positions beside each node's ``neighbours`` nearest nodes, a lazy heap); ``None`` (default) uses it
      exactly when the instance has no dense matrix (above :data:`mssbcr.instance.DENSE_LIMIT` locations).
    - ``neighbours``: candidate-list size of the granular search.
    - ``polish``: granular path only, with ``improve``: ruin-and-recreate iterations after the construction
      (``city``'s move, seeded by ``seed``), the granular stand-in for the dense path's 2-opt + or-opt after
      every insertion. ``None`` (default): ``N // 10`` when the instance has no dense matrix, else 0 (so that
      ``granular=True`` on a small instance is the construction alone); 0: none.
    """

    improve: bool = True
    ratio: str = "reward_per_length"
    granular: bool | None = None
    neighbours: int = DEFAULT_K
    polish: int | None = None

    def __post_init__(self) -> None:
        check_bool("improve", self.improve)
        check_choice("ratio", self.ratio, RATIOS)
        if self.granular is not None:
            check_bool("granular", self.granular)
        check_int("neighbours", self.neighbours, 1)
        if self.polish is not None:
            check_int("polish", self.polish, 0)

    @classmethod
    def from_kwargs(cls, **params: Any) -> InsertionParams:
        return make_params(cls, "insertion", params)


def greedy_fill(
    instance: Instance,
    T: np.ndarray,
    cnt: np.ndarray,
    lens: np.ndarray,
    visited: np.ndarray,
    caps: np.ndarray,
    *,
    improve: bool = True,
    ratio: str = "reward_per_length",
    deadline: float | None = None,
) -> int:
    """Cost-benefit insertion into the given state (edited in place) until nothing fits or ``deadline``
    (a ``time.perf_counter()`` value) passes. Returns the number of insertions."""
    M = instance.num_agents
    D = instance.num_depots
    dist = instance.dist
    starts = np.asarray(instance.starts, dtype=np.int64)
    ends = np.asarray(instance.ends, dtype=np.int64)
    rewards = np.asarray(instance.rewards, dtype=np.float64)
    N = instance.num_nodes
    pos = np.zeros((M, N), dtype=np.int64)
    cost = np.full((M, N), np.inf)
    rbuf = np.empty(N + 2, dtype=np.int64)
    for j in range(M):
        ls.recompute_row_nb(dist, starts, ends, T, cnt, j, D, visited, pos, cost)
    total = 0
    while True:
        steps = ls.greedy_insert_nb(
            dist,
            starts,
            ends,
            caps,
            rewards,
            D,
            T,
            cnt,
            lens,
            visited,
            pos,
            cost,
            RATIOS[ratio],
            improve,
            STEPS_PER_CHECK,
            rbuf,
        )
        total += int(steps)
        if steps < STEPS_PER_CHECK or (deadline is not None and time.perf_counter() >= deadline):
            return total


def run(instance: Instance, *, time_limit: float | None, seed: int, **params: Any) -> Outcome:
    """Backend of ``method="insertion"`` (see the module docstring)."""
    clock = Deadline.after(time_limit)
    t0 = clock.start
    p = InsertionParams.from_kwargs(**params)
    deadline = clock.working().end if clock.limited else None
    if p.granular or (p.granular is None and not instance.dense):
        return _run_granular(instance, p, t0, deadline, seed)
    T, cnt, lens, visited = ls.empty_state(instance)
    caps = ls.caps_for(instance)
    steps = greedy_fill(instance, T, cnt, lens, visited, caps, improve=p.improve, ratio=p.ratio, deadline=deadline)
    solution = ls.state_to_solution(T, cnt, instance.num_depots)
    reward = float(np.asarray(instance.rewards)[visited].sum())
    return Outcome(
        solution=solution,
        status=Status.FEASIBLE,
        objective=reward,
        stats={
            "insertions": steps,
            "length": float(lens.sum()),
            "time_s": time.perf_counter() - t0,
            "stopped_by_time": bool(deadline is not None and time.perf_counter() >= deadline),
        },
    )


def _run_granular(instance: Instance, p: InsertionParams, t0: float, deadline: float | None, seed: int) -> Outcome:
    """``insertion`` at city scale (see :class:`InsertionParams` ``granular`` and ``polish``)."""
    from mssbcr.bounds import knapsack_bound

    from ._granular import Granular
    from .city import REGION, _search

    g = Granular(instance, p.neighbours, ratio=RATIOS[p.ratio], ls_moves=LS_MOVES if p.improve else 0)
    st = g.empty_state()
    steps, timed_out, rounds = g.fill(st, deadline, max_rounds=8 if p.improve else 1)
    construct_reward = st.reward()
    polish = (0 if instance.dense else instance.num_nodes // 10) if p.polish is None else p.polish
    done = 0
    if p.improve and polish and instance.num_nodes and not timed_out:
        done, _ = _search(g, st, seed, REGION, polish, deadline, t0, [])
    bound = knapsack_bound(instance)
    return Outcome(
        solution=st.to_solution(),
        status=Status.FEASIBLE,
        objective=st.reward(),
        bound=bound,
        stats={
            "insertions": steps,
            "rounds": rounds,
            "length": float(st.lens.sum()),
            "time_s": time.perf_counter() - t0,
            "stopped_by_time": bool(timed_out or (deadline is not None and time.perf_counter() >= deadline)),
            "granular": True,
            "construct_reward": construct_reward,
            "polish_iterations": done,
        },
    )
