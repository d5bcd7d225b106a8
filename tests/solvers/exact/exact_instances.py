"""Tiny named instances shared by the exact-backend tests (built in code: each name says what it holds)."""

from __future__ import annotations

import itertools
import warnings

import numpy as np

from mssbcr import FEASIBILITY_TOL, Instance, InstanceWarning, generators


def _quiet(**kw) -> Instance:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InstanceWarning)
        return Instance(**kw)


def line_single_agent() -> Instance:
    """One agent at 0 on a line, nodes at 1, 2, 3 (rewards 1, 1, 5), budget 6: the optimum takes all (7)."""
    return _quiet(
        depots=[[0.0, 0.0]], nodes=[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], rewards=[1, 1, 5], budgets=[6.0],
        name="LineSingleAgentTakesAll",
    )


def line_budget_short() -> Instance:
    """As above with budget 5.9: the far node (reward 5) is out of reach, the optimum is 2."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InstanceWarning)
        return line_single_agent().replace(budgets=[5.9], name="LineBudgetJustShort")


def stranded_agent() -> Instance:
    """Agent 1 starts at (0,0) and must end at (10,0) with budget 3: it can only stay idle. Agent 0 serves."""
    return _quiet(
        depots=[[0.0, 0.0], [10.0, 0.0]], nodes=[[0.5, 0.0], [0.0, 0.5], [5.0, 5.0]], rewards=[1.0, 2.0, 9.0],
        budgets=[2.0, 3.0], starts=[0, 0], ends=[0, 1], name="StrandedAgentOnlyIdle",
    )


def random_instance(M: int, N: int, seed: int, *, open_paths: bool = False, shared_depot: bool = False,
                    non_metric: bool = False) -> Instance:
    """A seeded random instance: ``uniform`` rewards/points; optionally start != end, one shared depot (all
    agents interchangeable), or an explicit asymmetric, non-metric distance matrix."""
    rng = np.random.default_rng(seed)
    if shared_depot:
        D = 1
        starts = ends = np.zeros(M, dtype=int)
        budgets = np.full(M, rng.uniform(0.8, 2.0))
    elif open_paths:
        D = 2 * M
        starts = np.arange(M)
        ends = np.arange(M, 2 * M)
        budgets = rng.uniform(0.6, 2.2, size=M)
    else:
        D = M
        starts = ends = np.arange(M)
        budgets = rng.uniform(0.3, 2.0, size=M)
    depots = rng.random((D, 2))
    nodes = rng.random((N, 2))
    rewards = rng.uniform(0.0, 1.0, size=N)
    distances = None
    if non_metric:
        c = np.concatenate([depots, nodes])
        base = np.linalg.norm(c[:, None] - c[None], axis=-1)
        distances = base * rng.uniform(0.5, 1.5, size=base.shape)
        np.fill_diagonal(distances, 0.0)
    kind = "open" if open_paths else "shared" if shared_depot else "closed"
    return _quiet(
        depots=depots, nodes=nodes, rewards=rewards, budgets=budgets, starts=starts, ends=ends,
        distances=distances, name=f"rand_{kind}{'_nonmetric' if non_metric else ''}_M{M}_N{N}_s{seed}",
    )


def uniform(M: int, N: int, seed: int) -> Instance:
    return generators.uniform(M, N, seed=seed)


def naive_optimum(instance: Instance) -> float:
    """The optimum by plain enumeration: every assignment of nodes to agents (or none), every tour order.

    Independent of the brute-force backend's dynamic programmes; ``(M+1)^N`` assignments, so N <= 6."""
    N, M, D = instance.num_nodes, instance.num_agents, instance.num_depots
    d = instance.dist
    best_len: dict[tuple[int, frozenset], float] = {}

    def shortest(j: int, nodes: frozenset) -> float:
        key = (j, nodes)
        if key not in best_len:
            if not nodes:
                best_len[key] = 0.0
            else:
                s, e = int(instance.starts[j]), int(instance.ends[j])
                best = np.inf
                for perm in itertools.permutations(nodes):
                    locs = [s, *(D + i for i in perm), e]
                    best = min(best, sum(d[a, b] for a, b in itertools.pairwise(locs)))
                best_len[key] = best
        return best_len[key]

    best = 0.0
    for assign in itertools.product(range(M + 1), repeat=N):
        ok = True
        for j in range(M):
            sub = frozenset(i for i in range(N) if assign[i] == j)
            b = float(instance.budgets[j])
            if shortest(j, sub) > b + FEASIBILITY_TOL * max(1.0, b):
                ok = False
                break
        if ok:
            best = max(best, float(sum(instance.rewards[i] for i in range(N) if assign[i] < M)))
    return best
