"""Tiny named instances shared by the exact-backend tests (built in code: each name says what it holds)."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np

from mssbcr import FEASIBILITY_TOL, Instance, generators, read_instance


def line_single_agent() -> Instance:
    """One agent at 0 on a line, nodes at 1, 2, 3 (rewards 1, 1, 5), budget 6: the optimum takes all (7)."""
    return Instance(
        depots=[[0.0, 0.0]],
        nodes=[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]],
        rewards=[1, 1, 5],
        budgets=[6.0],
        name="LineSingleAgentTakesAll",
    )


def line_budget_short() -> Instance:
    """As above with budget 5.9: the far node (reward 5) is out of reach, the optimum is 2."""
    return line_single_agent().replace(budgets=[5.9], name="LineBudgetJustShort")


def stranded_agent() -> Instance:
    """Agent 1 starts at (0,0) and must end at (10,0) with budget 3: it can only stay idle. Agent 0 serves."""
    return Instance(
        depots=[[0.0, 0.0], [10.0, 0.0]],
        nodes=[[0.5, 0.0], [0.0, 0.5], [5.0, 5.0]],
        rewards=[1.0, 2.0, 9.0],
        budgets=[2.0, 3.0],
        starts=[0, 0],
        ends=[0, 1],
        name="StrandedAgentOnlyIdle",
    )


def random_instance(
    M: int, N: int, seed: int, *, open_paths: bool = False, shared_depot: bool = False, non_metric: bool = False
) -> Instance:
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
    return Instance(
        depots=depots,
        nodes=nodes,
        rewards=rewards,
        budgets=budgets,
        starts=starts,
        ends=ends,
        distances=distances,
        name=f"rand_{kind}{'_nonmetric' if non_metric else ''}_M{M}_N{N}_s{seed}",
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


def rounding_trap() -> Instance:
    """One agent, two nodes, every distance 1.0, budget 3 - 2e-6: the full tour (length 3) is over budget in
    floats by 2e-6, yet distances rounded down at 1e6 units per budget accept it. The optimum is 1."""
    d = np.ones((3, 3)) - np.eye(3)
    return Instance(
        depots=[[0.0, 0.0]],
        nodes=[[1.0, 0.0], [0.5, 0.8]],
        rewards=[1.0, 1.0],
        budgets=[3.0 - 2e-6],
        distances=d,
        name="RoundingTrapTourJustOverBudget",
    )


def hinted_tolerance_trap() -> Instance:
    """As :func:`rounding_trap` with the budget 5e-8 short: within a MILP solver's 1e-7 row tolerance, but
    over the checker's budget (tolerance 1e-9 relative). The optimum is 1."""
    return rounding_trap().replace(budgets=[3.0 - 5e-8], name="ToleranceTrapTourJustOverBudget")


TINY = [
    ("line_single_agent", line_single_agent),
    ("line_budget_short", line_budget_short),
    ("stranded_agent", stranded_agent),
    ("rounding_trap", rounding_trap),
    ("tolerance_trap", hinted_tolerance_trap),
    ("closed_M2_N7", lambda: random_instance(2, 7, 20)),
    ("closed_M3_N8", lambda: random_instance(3, 8, 21)),
    ("open_M2_N8", lambda: random_instance(2, 8, 22, open_paths=True)),
    ("open_M3_N7", lambda: random_instance(3, 7, 23, open_paths=True)),
    ("shared_depot_M3_N8", lambda: random_instance(3, 8, 24, shared_depot=True)),
    ("shared_depot_M2_N8", lambda: random_instance(2, 8, 25, shared_depot=True)),
    ("nonmetric_M2_N7", lambda: random_instance(2, 7, 26, non_metric=True)),
    ("open_nonmetric_M2_N7", lambda: random_instance(2, 7, 27, open_paths=True, non_metric=True)),
    ("single_agent_N8", lambda: random_instance(1, 8, 28)),
    ("uniform_M3_N8", lambda: uniform(3, 8, 29)),
    ("uniform_M4_N8", lambda: uniform(4, 8, 30)),
]


DATA = Path(__file__).resolve().parents[2] / "data"


#: tests/data/NonMetric*.json: explicit matrices that break the triangle inequality (the optima are stored in
#: tests/data/NonMetricExactOptima.json; the conformance suite checks every exact backend against them)
NONMETRIC_FILES = [
    (name.removesuffix(".json"), lambda name=name: read_instance(DATA / name))
    for name in sorted(json.loads((DATA / "NonMetricExactOptima.json").read_text())["optima"])
]


def pricing_graph(rng, n: int, metric: bool):
    """A random local graph of a pricing call on ``n`` vertices (the kernels' :class:`~solvers.exact._pricing.Graph`):
    Euclidean, or (not ``metric``) scaled arc by arc, asymmetric and without the triangle inequality; the
    lower bounds are its shortest paths, the prizes in ``[-0.3, 1)``."""
    from solvers.exact._pricing import Graph

    pts = rng.random((n + 1, 2))
    D = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    if not metric:
        D = D * rng.uniform(0.3, 2.0, D.shape)  # asymmetric, no triangle inequality
    full = D.copy()
    for k in range(n + 1):
        full = np.minimum(full, full[:, [k]] + full[[k], :])
    cc = D[1:, 1:].copy()
    np.fill_diagonal(cc, np.inf)
    sp = np.ascontiguousarray(full[1:, 1:])
    np.fill_diagonal(sp, 0.0)
    c = np.ascontiguousarray
    return Graph(c(D[0, 1:]), c(cc), c(D[1:, 0]), sp, c(full[1:, 0]), c(full[0, 1:]), rng.uniform(-0.3, 1.0, n))
