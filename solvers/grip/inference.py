"""GRIP's core: encode, assign (Stage I-II), prune and reinsert (Stage III-IV), exchange (Stage V).

This is the one algorithm behind ``method="grip"``; the method itself is the pipeline declared in
``solvers/compose/grip.py``, which adds ``refine`` on the best candidates (``refine_top``) and, in search
mode, ``refine`` and PyVRP after the start. The parameters are the fields of
:class:`solvers.grip.options.GripParams`, each documented there.

Two configurations, both greedy decoding (deterministic), Stage III pruning and Stage IV reinsertion:

- **the default, GRIP v2**: the shipped ``grip.pt``, a ``feedback`` model (see
  :class:`solvers.grip.policy.ModelConfig`: the assignment is decoded in rounds, each agent's committed nodes
  fed back, with a "leave unassigned" column), ``reoptimize=True`` (tours re-improved after every pruning
  removal and reinsertion), ``pruning="ratio"``, ``polish=10`` (the tours' iterated local search, with
  Stage IV again on the length it frees), ``exchange=True`` (Stage V) and ``empty_start=True``;
- **faithful** (``faithful=True``, which sets :data:`~solvers.grip.options.FAITHFUL_DEFAULTS`; explicit keywords
  win): the paper's architecture (``shipped:grip_faithful``, every node assigned independently, eq. 17) and
  pipeline (``reoptimize=False``, the *intended* pruning score, no polish, no Stage V, no empty start). Its
  weights were trained by an imitation warm start on PyVRP partitions instead of REINFORCE (a measured
  departure in training only, see ``solvers/grip/weights/README.md``).

The candidates are the greedy decoding (and with ``augment`` its seven symmetries), ``samples`` sampled
assignments and the empty start, in that order; the best is the answer, the next best distinct ones its
``Outcome.pool`` (for the pipeline's ``refine`` stage). ``unassigned_bias`` -1 was chosen on uniform seeds
7000+, away from the benchmarks' seeds (``benchmarks/results/grip_settings_sweep.md``).

Time: without a time limit every candidate is scored (deterministic). Under ``time_limit`` (a
:class:`mssbcr.Deadline`) sampling may use half of the working time (the limit less its reserve,
:func:`mssbcr.deadline.reserve`) and the candidates (greedy first, always scored) are scored in chunks until
it is used. In search mode the core is the start phase (:func:`solvers.grip.search.run_start`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, InvalidParameterError, Outcome, Solution, Status

from .candidates import Candidates, base_assignments
from .options import FAITHFUL_DEFAULTS, GripParams, resolve_device
from .rollout import InstanceArrays

#: At most this many (sample, node) entries are drawn (all candidates are drawn before scoring; 2**27
#: int64 entries are 1 GiB).
MAX_SAMPLED_ENTRIES = 2**27


def greedy_assignments(
    model: Any,
    instances: Sequence[Instance],
    *,
    symmetries: Sequence[int] | None = None,
    rounds: int | None = None,
    unassigned_bias: float = 0.0,
) -> list[np.ndarray]:
    """GRIP's decoding: the greedy assignment ``(N,)`` of ``model`` for each instance (``symmetries[b]`` of
    the unit square for instance ``b``; ``-1``: unassigned). The one decoding the runtime, search mode, the
    trainer's validation and the benchmarks use."""
    import torch

    from .features import collate
    from .policy import decode

    with torch.inference_mode():
        batch = collate(list(instances), model.config.beta, symmetries).to(next(model.parameters()).device)
        out = decode(model, batch, rounds=rounds, unassigned_bias=unassigned_bias)[:, 0].cpu().numpy()
    return [out[b, : inst.num_nodes] for b, inst in enumerate(instances)]


def policy_assignments(
    instance: Instance,
    p: GripParams,
    seed: int,
    *,
    symmetries: Sequence[int] = (0,),
    samples: int = 0,
    deadline: Deadline | None = None,
) -> tuple[np.ndarray, float, float]:
    """The policy's candidates for ``instance``: ``(assignments (C, N), beta, seconds)`` -- the greedy
    decodings on ``symmetries``, then up to ``samples`` sampled ones (drawing stops at ``deadline``), the
    model's ``beta`` and the seconds the greedy decodings took. Every evaluation of the network at run time
    goes through here."""
    from .numpy_forward import numpy_assignments, serves

    if serves(p.checkpoint, p.device, samples):  # the same greedy decodings in numpy: no torch import
        return numpy_assignments(instance, p.checkpoint, symmetries, p.rounds, p.unassigned_bias, p.threads)
    import torch

    from .checkpoint import load_policy
    from .features import collate
    from .policy import decode

    device = resolve_device(p.device)
    model = load_policy(p.checkpoint, device)
    beta = float(model.config.beta)
    N = instance.num_nodes
    parts = [np.empty((0, N), dtype=np.int64)]
    with torch_threads(p.threads):
        t = time.perf_counter()
        if symmetries:
            parts.append(
                np.stack(
                    greedy_assignments(
                        model,
                        [instance] * len(symmetries),
                        symmetries=symmetries,
                        rounds=p.rounds,
                        unassigned_bias=p.unassigned_bias,
                    )
                )
            )
        seconds = time.perf_counter() - t
        if samples:
            gen = torch.Generator(device=device).manual_seed(int(seed))
            end = None if deadline is None or not deadline.limited else deadline.end
            with torch.inference_mode():
                batch = collate([instance], beta, [0]).to(device)
                sampled = decode(
                    model,
                    batch,
                    greedy=False,
                    num_samples=samples,
                    generator=gen,
                    rounds=p.rounds,
                    deadline=end,
                    unassigned_bias=p.unassigned_bias,
                )
            parts.append(sampled[0, :, :N].cpu().numpy())
    return np.concatenate(parts, axis=0), beta, seconds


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


def run(instance: Instance, *, time_limit: float | Deadline | None, seed: int, **params: Any) -> Outcome:
    """GRIP's core on ``instance``: the best candidate, the next best distinct ones as ``Outcome.pool``
    (``refine_top - 1`` of them), or in search mode the start phase (:func:`solvers.grip.search.run_start`)."""
    deadline = Deadline.after(time_limit)
    p = GripParams.from_kwargs(**params)
    if p.search and not deadline.limited:
        raise InvalidParameterError("search=True needs a time_limit (search mode spends the whole limit), got None")
    M, N = instance.num_agents, instance.num_nodes
    if N == 0:
        stats = {"stages": p.stages, "pruning": p.pruning, "candidates": 0}
        return Outcome(solution=Solution.empty(M), status=Status.FEASIBLE, objective=0.0, stats=stats)
    if p.samples * N > MAX_SAMPLED_ENTRIES:
        raise InvalidParameterError(
            f"samples={p.samples} is too many for {N} nodes: the candidates would hold {p.samples * N:,} "
            f"assignments, at most {MAX_SAMPLED_ENTRIES:,} (samples <= {MAX_SAMPLED_ENTRIES // N:,} here)"
        )
    if p.search:
        from .search import run_start

        return run_start(instance, deadline, seed, p)
    return _one_pass(instance, deadline, seed, p)


def _one_pass(instance: Instance, deadline: Deadline, seed: int, p: GripParams) -> Outcome:
    work = deadline.working()
    N = instance.num_nodes
    empty, beta = -1, 1.0
    if p.learned:  # sampling (a decoding per sample for feedback models) may use half of the time
        assign, beta, _ = policy_assignments(
            instance, p, seed, symmetries=range(8) if p.augment else (0,), samples=p.samples, deadline=work.share(0.5)
        )
        if p.empty_start_for(N):
            assign = np.concatenate([assign, np.full((1, N), -1, dtype=assign.dtype)], axis=0)
            empty = assign.shape[0] - 1
    else:
        assign = base_assignments(instance, p, seed)
    t1 = deadline.elapsed()
    c = Candidates(InstanceArrays.of(instance, beta), assign)
    cfg = p.rollout
    if assign.shape[0] == 1 and not p.rescore:
        c.scores, c.configs = [0.0], [cfg]  # one candidate: its tours are its score
    else:
        c.score(cfg, work)
    if p.rescore and not p.reoptimize and not work.expired():  # the best once more with re-optimised tours
        c.rescore(p.rescore, dataclasses.replace(cfg, reoptimize=True), work)
    picks, sols, reward = c.best_and_pool(p.refine_top)
    stats = {
        "stages": p.stages,
        "pruning": p.pruning,
        "candidates": int(assign.shape[0]),
        "evaluated": len(c.scores),
        "chosen": picks[0],
        "empty_start_won": picks[0] == empty,
        "network_s": round(t1, 6),
        "rollout_s": round(deadline.elapsed() - t1, 6),
        "reward_before_refine": reward,
        "pool_candidates": picks,
    }
    return Outcome(sols[0], Status.FEASIBLE, objective=reward, stats=stats, pool=sols[1:])


def warm_up() -> None:
    """The core's warm-up: import torch, load the shipped weights (cached per process, see
    :func:`solvers.grip.checkpoint.load_policy`), run the network once and compile (or load from numba's
    cache) the rollouts, on a tiny instance. Without shipped weights only the rollouts are warmed (the weights
    of ``checkpoint=`` are loaded by the first call). The ``grip`` pipeline's warm-up
    (``solvers/compose/grip.py``) adds its stages'."""
    from solvers.routing.warmup import tiny_instance

    from .checkpoint import resolve_checkpoint

    inst = tiny_instance()
    if resolve_checkpoint(None).is_file():
        run(inst, time_limit=None, seed=0, samples=2, rescore=1)
    else:
        run(inst, time_limit=None, seed=0, stages="s3s4", samples=2, rescore=1)


__all__ = [
    "FAITHFUL_DEFAULTS",
    "MAX_SAMPLED_ENTRIES",
    "GripParams",
    "greedy_assignments",
    "policy_assignments",
    "run",
    "torch_threads",
    "warm_up",
]
