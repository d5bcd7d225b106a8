"""Backend of ``method="grip"``: encode, assign (Stage I-II), prune and reinsert (Stage III-IV).

Two configurations, both greedy decoding (deterministic), Stage III pruning and Stage IV reinsertion:

- **the default, GRIP v2**: the shipped ``grip.pt``, a ``feedback`` model (see
  :class:`solvers.grip.policy.ModelConfig`: the assignment is decoded in rounds, each agent's committed nodes
  fed back, with a "leave unassigned" column), ``reoptimize=True`` (tours re-improved after every pruning
  removal and reinsertion), ``pruning="ratio"``, ``polish=10`` (the tours' iterated local search, with
  Stage IV again on the length it frees), ``exchange=True`` (Stage V) and ``empty_start=True``;
- **faithful** (``faithful=True``, which sets :data:`FAITHFUL_DEFAULTS`; explicit keywords win): the paper's
  architecture (``shipped:grip_faithful``, every node assigned independently, eq. 17) and pipeline
  (``reoptimize=False``, the *intended* pruning score, no polish, no Stage V, no empty start). Its weights
  were trained by an imitation warm start on PyVRP partitions instead of REINFORCE (a measured departure in
  training only, see ``solvers/grip/weights/README.md``).

Options:

- ``stages``: ``"full"`` (I-IV), ``"s1s2s3"`` (no reinsertion), ``"s3s4"`` and ``"s3"`` (no learned
  assignment), for the ablation of the paper's Table 3. Without Stage I-II the assignment is
  ``base_assignment``: ``"random"`` (default: every node to an agent uniformly at random from ``seed``, the
  assignment without any guidance, which is how we read the paper's GRIP-S3), ``"nearest"`` (the agent with
  the nearest start depot) or ``"none"`` (every node unassigned: with ``"s3s4"`` this is Stage IV alone,
  Algorithm 2 from empty tours).
- ``pruning``: ``"intended"``, ``"printed"`` or ``"ratio"`` (default; see :mod:`solvers.grip.rollout`);
  ``alpha`` the trade-off of the first two.
- ``polish``: extension -- kicks of the iterated local search on every tour (before pruning, after it, and
  after Stage IV, which then runs again on the length freed; see :mod:`solvers.grip.rollout`); default 10,
  0 = off.
- ``exchange``: extension -- Stage V after Stage IV: relocate, swap and 1-for-k moves that bring unvisited
  nodes into the tours where they still fit (see :mod:`solvers.grip.rollout`); on by default, off in the faithful
  configuration and for search mode's many candidates.
- ``empty_start``: extension -- also run Stages III-V from empty tours (no node assigned: Stage IV builds the
  tours, Stage V exchanges) and keep the better of that and the learned candidates (ties: the learned
  one; ``stats["empty_start_won"]`` says which), at N <= :data:`EMPTY_START_MAX_NODES` (above, it costs about
  as much as the rest of the pass); on by default, off in the faithful configuration. It is not learned:
  the ``grip_one_pass`` benchmark reports the policy's candidate alone too (``v2-no-empty``).
- ``reoptimize``: extension (on by default; off in the faithful configuration) -- 2-opt + or-opt after every
  pruning removal and reinsertion.
- ``samples``: K sampled assignments in addition to the greedy one, the best kept (ties: the greedy one);
  sampling uses a torch generator seeded from ``seed``.
- ``rescore``: extension -- re-run the ``rescore`` best candidates with ``reoptimize`` on and keep the better
  (a cheap way to most of ``reoptimize``'s gain when many candidates are scored).
- ``augment``: greedy decoding on the eight symmetries of the unit square (coordinates transformed in the
  features only; routing uses the true distances), the best kept.
- ``refine_top``: extension -- pass the ``refine_top`` best candidates through the ``refine`` local search
  (the remaining time split evenly) and keep the best; 0 (default) = off. To refine only the final answer,
  use ``mssbcr.solve(..., refine=True)``, which works for every method.
- ``checkpoint``: another checkpoint file (weights-only load); ``None`` = the shipped weights;
  ``"shipped:NAME"`` = another file shipped in ``solvers/grip/weights/`` (e.g. ``"shipped:grip_edge"``, see
  :func:`solvers.grip.checkpoint.shipped_names`). Weights are loaded once per process (see
  :func:`solvers.grip.checkpoint.load_policy`).
- ``rounds``: decoding rounds of a ``feedback`` checkpoint (GRIP v2, see :class:`solvers.grip.policy.ModelConfig`);
  ``None`` = the checkpoint's own (12), or one round per 20 nodes when that is more
  (:func:`solvers.grip.policy.default_rounds`); ignored by faithful checkpoints, which decode every node
  independently.
- ``unassigned_bias``: extension -- added to a ``feedback`` checkpoint's "leave unassigned" logit while
  decoding: negative commits more nodes to agents and leaves fewer to Stage IV. Default -1, chosen on
  uniform seeds 7000+, away from the benchmarks' seeds (``benchmarks/results/grip_settings_sweep.md``: against
  0 it adds 0.25-0.45 % at N <= 100, 0.1-1.2 % at three of the four larger sizes and -0.6 % at ⟨5,200⟩);
  0 = the policy as trained.
- ``device``: ``"cpu"``, ``"cuda"`` or ``"auto"``.
- ``threads``: torch's intra-op threads while the network runs (restored afterwards); ``None`` (default)
  leaves torch's setting. Search mode sets 1: its other phases are single-threaded, and on a shared machine
  an oversubscribed thread pool made the forward pass 10x slower in our measurements.
- ``search``: extension -- search mode (needs a ``time_limit``, which it spends whole): GRIP's decodings,
  ``refine`` on the best few, then PyVRP warm-started from the best (see :mod:`solvers.grip.search`); with it
  ``augment``, ``samples``, ``rescore`` and ``refine_top`` default to
  :data:`solvers.grip.search.SEARCH_DEFAULTS`. ``start="insertion"`` runs the same search from the
  ``insertion`` heuristic instead of GRIP (the ablation of the learned start).

Time: without a time limit every candidate is scored (deterministic). Under ``time_limit`` the candidates
(greedy first) are scored in chunks of :data:`CHUNK` until 90 % of the limit is used (50 % with ``refine_top``,
which gets the rest); the greedy decoding is always scored.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Instance, InvalidParameterError, Outcome, Solution, Status
from mssbcr.metrics import meets
from mssbcr.params import check_bool, check_int, make_params

from .rollout import V2_POLISH, InstanceArrays, RolloutConfig, rollout_rewards, rollout_tours

STAGES = {
    "full": (True, True),
    "s1s2s3": (True, False),
    "s3s4": (False, True),
    "s3": (False, False),
}
BASE_ASSIGNMENTS = ("random", "nearest", "none")
#: Starting solutions of search mode (``start=``).
START_SOLUTIONS = ("grip", "insertion")

#: ``empty_start`` runs at most at this many nodes.
EMPTY_START_MAX_NODES = 500

#: Candidate assignments scored per compiled call between two checks of the time limit.
CHUNK = 8

#: At most this many (sample, node) entries are drawn (all candidates are drawn before scoring; 2**27
#: int64 entries are 1 GiB).
MAX_SAMPLED_ENTRIES = 2**27


@dataclass(frozen=True)
class GripParams:
    """Parameters of ``method="grip"`` (see the module docstring)."""

    checkpoint: str | None = None
    stages: str = "full"
    pruning: str = "ratio"
    alpha: float = 0.7
    reoptimize: bool = True
    polish: int = V2_POLISH
    exchange: bool = True
    empty_start: bool = True
    samples: int = 0
    rescore: int = 0
    augment: bool = False
    refine_top: int = 0
    base_assignment: str = "random"
    device: str = "cpu"
    threads: int | None = None
    search: bool = False
    start: str = "grip"
    rounds: int | None = None
    unassigned_bias: float = -1.0
    faithful: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.checkpoint, os.PathLike):
            object.__setattr__(self, "checkpoint", os.fspath(self.checkpoint))
        if self.checkpoint is not None and not isinstance(self.checkpoint, str):
            raise InvalidParameterError(
                f"checkpoint must be a file path, 'shipped:NAME' or None, got {self.checkpoint!r}"
            )
        if not isinstance(self.stages, str) or self.stages not in STAGES:
            raise InvalidParameterError(f"stages must be one of {', '.join(map(repr, STAGES))}, got {self.stages!r}")
        if self.base_assignment not in BASE_ASSIGNMENTS:
            raise InvalidParameterError(
                f"base_assignment must be one of {', '.join(map(repr, BASE_ASSIGNMENTS))}, got {self.base_assignment!r}"
            )
        for name in ("samples", "rescore", "refine_top"):
            check_int(name, getattr(self, name), 0, 2**63 - 1)  # torch takes counts as int64
        check_bool("augment", self.augment)
        check_bool("empty_start", self.empty_start)
        if self.device not in ("cpu", "cuda", "auto"):
            raise InvalidParameterError(f"device must be 'cpu', 'cuda' or 'auto', got {self.device!r}")
        check_int("threads", self.threads, 1, 4096, none=True)
        check_bool("faithful", self.faithful)
        check_int("rounds", self.rounds, 1, 1000, none=True)
        b = self.unassigned_bias
        if isinstance(b, bool) or not isinstance(b, int | float) or not math.isfinite(b):
            raise InvalidParameterError(f"unassigned_bias must be a finite number, got {b!r}")
        check_bool("search", self.search)
        if not isinstance(self.start, str) or self.start not in START_SOLUTIONS:
            raise InvalidParameterError(
                f"start must be one of {', '.join(map(repr, START_SOLUTIONS))}, got {self.start!r}"
            )
        if self.start != "grip" and not self.search:
            raise InvalidParameterError(f"start={self.start!r} is a search-mode option: pass search=True with it")
        _ = self.rollout  # validates alpha, pruning, reoptimize, polish, exchange

    @property
    def rollout(self) -> RolloutConfig:
        return RolloutConfig(
            alpha=self.alpha,
            pruning=self.pruning,
            reoptimize=self.reoptimize,
            reinsert=STAGES[self.stages][1],
            polish=self.polish,
            exchange=self.exchange if STAGES[self.stages][1] else False,
        )

    def empty_start_for(self, num_nodes: int) -> bool:
        """Whether a decoding at ``num_nodes`` nodes also scores the empty start (see ``empty_start``)."""
        return self.empty_start and STAGES[self.stages][1] and num_nodes <= EMPTY_START_MAX_NODES

    @property
    def learned(self) -> bool:
        return STAGES[self.stages][0]

    @classmethod
    def from_kwargs(cls, **params: Any) -> GripParams:
        if params.get("faithful") is True:
            params = {**FAITHFUL_DEFAULTS, **params}
        if params.get("search") is True:
            from .search import SEARCH_DEFAULTS

            params = {**SEARCH_DEFAULTS, **params}
        return make_params(cls, "grip", params)


#: What ``faithful=True`` sets (explicit keywords win): the paper's model and pipeline.
FAITHFUL_DEFAULTS: dict[str, Any] = {
    "checkpoint": "shipped:grip_faithful", "reoptimize": False, "pruning": "intended", "polish": 0,
    "exchange": False, "empty_start": False, "unassigned_bias": 0.0,
}


def _learned_candidates(
    instance: Instance, p: GripParams, seed: int, deadline: float | None = None
) -> tuple[np.ndarray, float]:
    """Candidate assignments ``(C, N)`` from the policy (greedy first, then augmented greedy, then samples)
    and the model's ``beta``."""
    import torch

    from .checkpoint import load_policy
    from .features import collate
    from .policy import decode
    from .trainer import resolve_device

    device = resolve_device(p.device)
    model = load_policy(p.checkpoint, device)
    syms = list(range(8)) if p.augment else [0]
    N = instance.num_nodes
    with torch_threads(p.threads), torch.inference_mode():
        batch = collate([instance] * len(syms), model.config.beta, syms).to(device)
        greedy = decode(model, batch, rounds=p.rounds, unassigned_bias=p.unassigned_bias)  # (len(syms), 1, N)
        cands = [greedy[:, 0, :N].cpu().numpy()]
        if p.samples:
            gen = torch.Generator(device=device).manual_seed(int(seed))
            sampled = decode(
                model, _first(batch), greedy=False, num_samples=p.samples, generator=gen, rounds=p.rounds,
                deadline=deadline, unassigned_bias=p.unassigned_bias,
            )
            cands.append(sampled[0, :, :N].cpu().numpy())
    return np.concatenate(cands, axis=0), float(model.config.beta)


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch intra-op threads (``None``: as set), restoring the setting after."""
    if n is None:
        yield
        return
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _first(batch: Any) -> Any:
    from .features import Batch

    return Batch(batch.nodes[:1], batch.node_mask[:1], batch.agents[:1], batch.agent_mask[:1], batch.sizes[:1])


def _base_candidates(instance: Instance, p: GripParams, seed: int) -> np.ndarray:
    """Unlearned assignments ``(1 + samples, N)``: random (seeded) or nearest start depot; or ``(1, N)``
    all unassigned (``"none"``)."""
    M, N = instance.num_agents, instance.num_nodes
    rng = np.random.default_rng(seed)
    if p.base_assignment == "none":
        return np.full((1, N), -1, dtype=np.int64)
    if p.base_assignment == "nearest":
        d = instance.dist[np.asarray(instance.starts)][:, instance.num_depots :]  # (M, N)
        first = d.argmin(axis=0)[None, :]
    else:
        first = rng.integers(0, M, size=(1, N))
    if p.samples:
        return np.concatenate([first, rng.integers(0, M, size=(p.samples, N))], axis=0)
    return first


def run(instance: Instance, *, time_limit: float | None, seed: int, **params: Any) -> Outcome:
    """Solve ``instance`` with GRIP (see the module docstring for ``params``)."""
    t0 = time.perf_counter()
    p = GripParams.from_kwargs(**params)
    if p.search and time_limit is None:
        raise InvalidParameterError("search=True needs a time_limit (search mode spends the whole limit), got None")
    M, N = instance.num_agents, instance.num_nodes
    stats: dict[str, Any] = {"stages": p.stages, "pruning": p.pruning, "candidates": 0}
    if N == 0:
        return Outcome(solution=Solution.empty(M), status=Status.FEASIBLE, objective=0.0, stats=stats)
    if p.samples * N > MAX_SAMPLED_ENTRIES:
        raise InvalidParameterError(
            f"samples={p.samples} is too many for {N} nodes: the candidates would hold {p.samples * N:,} "
            f"assignments, at most {MAX_SAMPLED_ENTRIES:,} (samples <= {MAX_SAMPLED_ENTRIES // N:,} here)"
        )
    if p.search:
        from .search import run_search

        return run_search(instance, time_limit=time_limit, seed=seed, p=p, t0=t0)
    if p.learned:
        # sampling (a decoding per sample for feedback models) may use half of the scoring phase's share
        share = None if time_limit is None else t0 + 0.5 * (0.5 if p.refine_top else 0.9) * time_limit
        cands, beta = _learned_candidates(instance, p, seed, deadline=share)
        if p.empty_start_for(N):
            cands = np.concatenate([cands, np.full((1, N), -1, dtype=cands.dtype)], axis=0)
            empty = cands.shape[0] - 1
        else:
            empty = -1
    else:
        cands = _base_candidates(instance, p, seed)
        empty = -1
        beta = 1.0
    t1 = time.perf_counter()
    arr = InstanceArrays.of(instance, beta)
    cfg = p.rollout
    share = None if time_limit is None else (0.5 if p.refine_top else 0.9) * time_limit
    if cands.shape[0] == 1 and not p.rescore:
        flat = np.zeros(1)
    else:
        # score the candidates in chunks; under a time limit stop when its share for this phase is used
        scores = []
        for k in range(0, cands.shape[0], CHUNK):
            scores.append(rollout_rewards(arr, cands[k : k + CHUNK], cfg))
            if share is not None and time.perf_counter() - t0 > share:
                break
        flat = np.concatenate(scores)
    evaluated = int(flat.shape[0])
    known = [(float(v), cfg) for v in flat]  # best known score of each candidate and the config giving it
    if p.rescore and not p.reoptimize and (share is None or time.perf_counter() - t0 < share):
        # extension: the top candidates once more with re-optimised tours
        top = np.argsort(-flat, kind="stable")[: p.rescore]
        cfg_re = dataclasses.replace(cfg, reoptimize=True)
        again = rollout_rewards(arr, cands[top], cfg_re)
        for k, i in enumerate(top):
            if again[k] > known[i][0]:
                known[i] = (float(again[k]), cfg_re)
    # ties (up to the order the rewards were summed in): the earlier candidate, so the greedy decoding first
    top = max(v for v, _ in known)
    best = min(i for i in range(evaluated) if meets(known[i][0], top, 1e-9))
    order = [best, *(i for i in sorted(range(evaluated), key=lambda i: (-known[i][0], i)) if i != best)]
    tours, _, reward = rollout_tours(arr, cands[best], known[best][1])
    t2 = time.perf_counter()
    stats.update(
        candidates=int(cands.shape[0]),
        evaluated=evaluated,
        chosen=best,
        empty_start_won=best == empty,
        network_s=round(t1 - t0, 6),
        rollout_s=round(t2 - t1, 6),
        reward_before_refine=reward,
    )
    solution = Solution(tours)
    if p.refine_top:
        from mssbcr import registry

        run_refine = registry.get("refine").load()
        picks = order[: p.refine_top]
        for rank, i in enumerate(picks):
            remaining = None
            if time_limit is not None:
                left = time_limit - (time.perf_counter() - t0)
                if rank and left <= 0:
                    break
                remaining = max(left / (len(picks) - rank), 1e-3)
            start = solution if rank == 0 else Solution(rollout_tours(arr, cands[i], known[i][1])[0])
            ref = run_refine(instance, time_limit=remaining, seed=seed, initial=start)
            if ref.solution is not None and ref.objective is not None and ref.objective > reward:
                solution, reward = ref.solution, float(ref.objective)
                stats["chosen"] = i
        stats["refine_s"] = round(time.perf_counter() - t2, 6)
    return Outcome(solution=solution, status=Status.FEASIBLE, objective=float(reward), stats=stats)


def warm_up() -> None:
    """``MethodSpec.warmup`` of ``grip``: import torch, load the shipped weights (cached per process, see
    :func:`solvers.grip.checkpoint.load_policy`), run the network once and compile (or load from numba's cache)
    the rollouts, on a tiny instance; then the ``refine`` warm-up, which ``refine_top`` uses. Without shipped
    weights only the rollouts are warmed (the weights of ``checkpoint=`` are loaded by the first call). With the
    ``references`` extra installed, also the ``pyvrp`` warm-up, which search mode uses."""
    from solvers.heuristics.warmup import refine, tiny_instance

    from .checkpoint import resolve_checkpoint

    inst = tiny_instance()
    if resolve_checkpoint(None).is_file():
        run(inst, time_limit=None, seed=0, samples=2, rescore=1)
    else:
        run(inst, time_limit=None, seed=0, stages="s3s4", samples=2, rescore=1)
    refine()
    from mssbcr import registry

    pyvrp_spec = registry.get("pyvrp")
    if pyvrp_spec.available:
        pyvrp_spec.warm_up()
