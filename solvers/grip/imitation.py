"""Imitation warm start for GRIP (extension): teacher partitions as supervised labels for Stage II.

REINFORCE on GRIP's reward learns slowly on a CPU (see ``solvers/grip/weights/README.md``): after stages
III-IV almost every sampled assignment scores about the same, so the advantage carries little signal. This
module gives the policy a supervised start instead. A *teacher* (by default ``pyvrp`` with a short time
limit) solves instances of the training distribution; its partition becomes a node-to-agent label:

- a node the teacher visits is labelled with the agent that visits it;
- a node the teacher leaves out is labelled with the agent whose *start depot is nearest* (rule
  ``"nearest_start"``), or with the agent whose tour it is cheapest to insert into (``"nearest_tour"``).
  The faithful model has no "leave unassigned" output, so every node needs a label; Stage III's pruning
  then drops it again. With the ``unassigned`` model extension, ``"unassigned"`` labels it ``-1`` (the
  extra column).

What a perfect imitation would be worth: on 150 held-out instances of the training distribution
(``benchmarks/grip_imitation.py``, ``benchmarks/results/grip_imitation.md``), the partition of ``pyvrp``
(0.25 s) with the left-out nodes labelled ``"nearest_start"`` scores 1.059 of ``insertion`` after stages
III-IV.

The label file is JSON lines, one instance per line, ``{"M", "N", "seed", "assign", "visited",
"teacher_reward"}`` (``visited``: 1 where the teacher visits the node); the trainer's
``imitation_visited_only`` fits only the visited nodes (the ones whose label matters: in the same study,
putting the teacher's agent in for the teacher-visited nodes of the shipped policy lifts it from 1.0086 to
1.0538, putting the nearest-start rule in for the others leaves it at 1.0095);
the instance is ``mssbcr.generators.uniform(M, N, seed=seed)``, or another ``kind`` (row field, see
:func:`label_instance`), regenerated on load. Writing is resumable
(an existing file is extended up to ``count`` lines) and each line is flushed as it is written; a finished
file may be gzipped (``.jsonl.gz`` is read as well).

Command line (two processes on two cores give two files; pass both to ``mssbcr train --imitation-data``)::

    python -m solvers.grip.imitation --out runs/labels_0.jsonl --count 4000 --seed 0 --time-limit 0.25
"""

from __future__ import annotations

import argparse
import gzip
import json
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from mssbcr._atomic import atomic_write_text
from mssbcr.exceptions import InvalidParameterError
from mssbcr.generators import uniform
from mssbcr.instance import Instance, InstanceWarning
from mssbcr.solution import Solution

LABEL_RULES = ("nearest_start", "nearest_tour", "unassigned")
#: Instance kinds of a label file (row field ``kind``; rows without it are ``"uniform"``).
KINDS = ("uniform", "open", "shared")


def with_own_ends(base: Instance, ends: np.ndarray, name: str) -> Instance:
    """``base`` (one depot per agent, closed tours) with agent ``j`` ending at the point ``ends[j]`` instead.
    Suspicious-data warnings are silenced, as the generators do (an agent whose budget cannot reach its end
    depot is common here: it stays idle)."""
    M = base.num_agents
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InstanceWarning)
        return _own_ends(base, ends, name, M)


def _own_ends(base: Instance, ends: np.ndarray, name: str, M: int) -> Instance:
    return Instance(
        depots=np.vstack([base.depots, ends]),
        nodes=base.nodes,
        rewards=base.rewards,
        budgets=base.budgets,
        starts=np.arange(M),
        ends=M + np.arange(M),
        name=name,
    )


def label_instance(kind: str, M: int, N: int, seed: int) -> Instance:
    """The instance of a label row (regenerated from its fields).

    - ``"uniform"``: :func:`mssbcr.generators.uniform` (the paper's distribution, closed tours, own depots);
    - ``"open"``: the same with agent ``j`` ending at its own extra uniform point (start != end), drawn from
      ``default_rng([seed, 7])``;
    - ``"shared"``: TOP-like -- ``N`` uniform nodes with rewards ``U[0.05, 1]``, one start depot for all
      agents, the same end depot (with probability 1/2) or another uniform point, one budget ``U[0.1, 3]``
      for all (identical agents, as in the Chao benchmark), all from ``default_rng([seed, 8])``.
    """
    if kind == "uniform":
        return uniform(M, N, seed=seed)
    if kind == "open":
        ends = np.random.default_rng([seed, 7]).random((M, 2))
        return with_own_ends(uniform(M, N, seed=seed), ends, f"open_M{M}_N{N}_s{seed}")
    if kind == "shared":
        rng = np.random.default_rng([seed, 8])
        nodes = rng.random((N, 2))
        start = rng.random(2)
        end = start if rng.random() < 0.5 else rng.random(2)
        closed = bool((end == start).all())
        depots = start[None] if closed else np.vstack([start, end])
        budget = rng.uniform(0.1, 3.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", InstanceWarning)
            return Instance(
                depots=depots,
                nodes=nodes,
                rewards=rng.uniform(0.05, 1.0, size=N),
                budgets=np.full(M, budget),
                starts=np.zeros(M, dtype=np.int64),
                ends=np.full(M, 0 if closed else 1, dtype=np.int64),
                name=f"shared_M{M}_N{N}_s{seed}",
            )
    raise InvalidParameterError(f"kind must be one of {', '.join(map(repr, KINDS))}, got {kind!r}")


def teacher_assignment(instance: Instance, solution: Solution, rule: str = "nearest_start") -> np.ndarray:
    """The label ``(N,)`` int64 of ``solution`` on ``instance`` under ``rule`` (see the module docstring)."""
    if rule not in LABEL_RULES:
        raise InvalidParameterError(f"rule must be one of {', '.join(map(repr, LABEL_RULES))}, got {rule!r}")
    N, D = instance.num_nodes, instance.num_depots
    a = np.full(N, -1, dtype=np.int64)
    for j, tour in enumerate(solution.tours):
        for v in tour:
            a[v] = j
    left = np.flatnonzero(a < 0)
    if rule == "unassigned" or left.size == 0:
        return a
    dist = instance.dist
    starts = np.asarray(instance.starts)
    if rule == "nearest_start":
        a[left] = np.argmin(dist[starts][:, D + left], axis=0)
        return a
    for i in left:
        best, bj = np.inf, 0
        for j, tour in enumerate(solution.tours):
            route = [int(instance.starts[j]), *(D + v for v in tour), int(instance.ends[j])]
            c = min(
                dist[route[k], D + i] + dist[D + i, route[k + 1]] - dist[route[k], route[k + 1]]
                for k in range(len(route) - 1)
            )
            if c < best:
                best, bj = c, j
        a[i] = bj
    return a


def draw_sizes(
    rng: np.random.Generator, min_agents: int, max_agents: int, min_per_agent: int, max_nodes: int
) -> tuple[int, int, int]:
    """``(M, N, seed)`` of one training instance (the trainer's distribution)."""
    M = int(rng.integers(min_agents, max_agents + 1))
    N = int(rng.integers(min_per_agent * M, max_nodes + 1))
    return M, N, int(rng.integers(2**31 - 1))


def make_labels(
    out: str | Path,
    count: int,
    *,
    seed: int = 0,
    teacher: Callable[[Instance], Solution],
    rule: str = "nearest_start",
    sizes: tuple[int, int, int, int] = (5, 10, 5, 100),
    kind: str = "uniform",
    progress: bool = True,
) -> Path:
    """Write (or extend) the label file ``out`` to ``count`` instances; returns its path.

    Instance ``k`` of the file uses sizes drawn from ``default_rng([seed, k])``, so an extended file equals
    one written in one go. ``teacher`` solves one instance (e.g. ``solvers.compose.grip.teacher("pyvrp",
    0.25)``, what the command line passes); the labels are its partition."""
    from mssbcr.solution import evaluate

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = 0
    if out.is_file():
        lines = out.read_text().splitlines()
        good = []
        for line in lines:
            try:
                good.append(json.loads(line))
            except json.JSONDecodeError:
                break  # a truncated last line from an interrupted run
        done = len(good)
        if done != len(lines):
            atomic_write_text(out, "".join(json.dumps(g) + "\n" for g in good))
    bar = None
    if progress:
        from tqdm import tqdm

        name = getattr(teacher, "__name__", "teacher")
        bar = tqdm(total=count, initial=min(done, count), desc=f"labels ({name})", dynamic_ncols=True)
    with out.open("a") as f:
        for k in range(done, count):
            M, N, s = draw_sizes(np.random.default_rng([seed, k]), *sizes)
            inst = label_instance(kind, M, N, s)
            solution = teacher(inst)
            a = teacher_assignment(inst, solution, rule)
            visited = np.zeros(N, dtype=bool)
            for tour in solution.tours:
                visited[list(tour)] = True
            row = {
                **({} if kind == "uniform" else {"kind": kind}),
                "M": M,
                "N": N,
                "seed": s,
                "assign": a.tolist(),
                "visited": visited.astype(int).tolist(),
                "teacher_reward": evaluate(inst, solution).reward,
            }
            f.write(json.dumps(row) + "\n")
            f.flush()
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return out


def load_labels(
    paths: Sequence[str | Path], *, visited_only: bool = False
) -> tuple[list[Instance], list[np.ndarray], np.ndarray]:
    """``(instances, labels, teacher_rewards)`` from one or more label files.

    ``visited_only``: label the nodes the teacher left out ``-1`` (rows must have the ``visited`` field)."""
    insts, labels, rewards = [], [], []
    for p in paths:
        p = Path(p)
        if not p.is_file():
            raise InvalidParameterError(f"imitation data file {str(p)!r} does not exist")
        try:
            text = gzip.decompress(p.read_bytes()).decode() if p.suffix == ".gz" else p.read_text(encoding="utf-8")
        except (OSError, EOFError, UnicodeDecodeError) as exc:  # gzip.BadGzipFile is an OSError
            raise InvalidParameterError(f"imitation data {str(p)!r} is not a UTF-8 label file: {exc}") from None
        for n, line in enumerate(text.splitlines(), 1):
            try:
                row = json.loads(line)
                M, N, s, a = int(row["M"]), int(row["N"]), int(row["seed"]), np.asarray(row["assign"], np.int64)
                kind = row.get("kind", "uniform")
            except RecursionError:
                raise InvalidParameterError(f"imitation data {str(p)!r} line {n} is nested too deeply") from None
            except (json.JSONDecodeError, KeyError, TypeError, ValueError, OverflowError) as exc:
                raise InvalidParameterError(f"imitation data {str(p)!r} line {n} is not a label row: {exc}") from None
            if a.shape != (N,) or a.min(initial=0) < -1 or a.max(initial=-1) >= M:
                raise InvalidParameterError(f"imitation data {str(p)!r} line {n}: assign does not fit M={M}, N={N}")
            if visited_only:
                if "visited" not in row:
                    raise InvalidParameterError(
                        f"imitation data {str(p)!r} line {n} has no 'visited' field, needed by visited_only"
                    )
                vis = np.asarray(row["visited"], dtype=bool)
                if vis.shape != (N,):
                    raise InvalidParameterError(f"imitation data {str(p)!r} line {n}: visited does not fit N={N}")
                a = np.where(vis, a, -1)
            if kind not in KINDS:
                raise InvalidParameterError(f"imitation data {str(p)!r} line {n}: unknown kind {kind!r}")
            insts.append(label_instance(kind, M, N, s))
            labels.append(a)
            rewards.append(float(row.get("teacher_reward", np.nan)))
    if not insts:
        raise InvalidParameterError("imitation data holds no label rows")
    return insts, labels, np.asarray(rewards)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m solvers.grip.imitation``."""
    ap = argparse.ArgumentParser(description="Write teacher labels for GRIP's imitation warm start.")
    ap.add_argument("--out", required=True)
    ap.add_argument("--count", type=int, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--teacher", default="pyvrp")
    ap.add_argument("--time-limit", type=float, default=0.25)
    ap.add_argument("--rule", choices=LABEL_RULES, default="nearest_start")
    ap.add_argument(
        "--sizes",
        type=int,
        nargs=4,
        default=(5, 10, 5, 100),
        metavar=("MIN_AGENTS", "MAX_AGENTS", "MIN_PER_AGENT", "MAX_NODES"),
        help="the size distribution: M uniform in [MIN_AGENTS, MAX_AGENTS], N in [MIN_PER_AGENT * M, MAX_NODES]",
    )
    ap.add_argument("--kind", choices=KINDS, default="uniform", help="instance kind (see label_instance)")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    from solvers.compose.grip import teacher  # the teacher method by name, composed there

    a = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    make_labels(
        a.out,
        a.count,
        seed=a.seed,
        teacher=teacher(a.teacher, a.time_limit),
        rule=a.rule,
        sizes=tuple(a.sizes),
        kind=a.kind,
        progress=not a.no_progress,
    )
    print(f"{a.out}: {a.count} rows in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
