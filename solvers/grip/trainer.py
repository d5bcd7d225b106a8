"""GRIP training: S-sample batch REINFORCE with the shared baseline (eq. 20-22) on the ``uniform`` generator.

One step: draw ``batch_size`` instances (``M ~ U{min_agents..max_agents}``, ``N ~ U{5M..max_nodes}``, mixed in
one padded batch), encode them, sample ``S`` complete assignments per instance, score each with stages III-IV
(:mod:`solvers.grip.rollout`, numba), and step Adam on ``-mean(A * log P)``. Every random draw of step ``k``
comes from ``numpy.random.default_rng([seed, k])`` and a torch generator seeded from it, so a resumed run sees
the same data as an uninterrupted one.

Imitation warm start (extension, :mod:`solvers.grip.imitation`): with ``imitation_data`` (label files) the
first ``imitation_steps`` steps are supervised instead -- a batch of labelled instances, each under a random
one of the eight unit-square symmetries, and Adam at ``imitation_lr`` on the mean negative log-likelihood of
the teacher's agent per node (labels of ``-1`` train the "leave unassigned" column when the model has one,
and are ignored otherwise; ``imitation_visited_only`` makes the nodes the teacher leaves out ``-1``).
REINFORCE at ``lr`` (or ``objective``) follows for the remaining steps. ``imitation_steps=0`` (default) is the
paper's training.

Self-imitation (extension, ``objective="self_imitation"``): instead of the REINFORCE loss, each step scores
the greedy decoding and the ``samples`` sampled assignments of every instance with stages III-IV and raises
the per-node log-likelihood of the best of them (ties: the greedy one). Greedy decoding is what inference
uses; this trains its argmax towards the policy's own best-of-S sample, which best-of-S inference shows is
several percent better.

Round-based REINFORCE (extension, ``feedback`` models): the same shared-baseline loss, with each sample a
whole round-based decoding (:func:`~solvers.grip.policy.decode_rounds`, ``with_logp``: its log-likelihood
sums the log-probability of each node's choice in the round that committed it) and advantages relative to
the instance's mean sample reward. With ``rl_instances="labels"`` the instances come from the label files
(every kind and size), and ``imitation_mix`` adds a multiple of the supervised loss, so the policy
fine-tunes on its own decodings without drifting from its teacher.

``reinsert=False`` trains on the Stage III reward only (extension: without Stage IV in the reward the policy
cannot fall back on reinsertion and must learn a real partition); validation always runs the full pipeline.

Validation: greedy decoding on a fixed seeded set (``val_size`` instances from ``default_rng([val_seed])``,
independent of ``seed``); the curve records its mean R and the ratio to the ``insertion`` greedy on the
same set. The run directory holds ``args.json`` (the full configuration), ``curve.csv``, ``last.pt`` (every
``checkpoint_every_s`` seconds and at the end) and ``best.pt`` (best validation R). ``curve.csv`` also records
the cumulative seconds spent in the network (``net_s``: features, forward, sampling, backward, Adam step) and in
the numba rollouts (``rollout_s``: stages III-IV of ``batch_size x samples`` assignments per step).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mssbcr.exceptions import InvalidParameterError
from mssbcr.generators import uniform
from mssbcr.instance import Instance
from mssbcr.params import check_bool, check_choice, check_int, check_positive, make_params

from .baseline import SharedBaseline
from .checkpoint import load_checkpoint, save_checkpoint
from .features import collate
from .options import BASELINES, COMMIT_RULES, DEVICES, OBJECTIVES, RL_INSTANCES
from .policy import GripPolicy, ModelConfig, assignments_from, decode, decode_rounds
from .rollout import InstanceArrays, RolloutConfig, rollout_rewards

if TYPE_CHECKING:
    import torch

log = logging.getLogger(__name__)

CURVE_FIELDS = (
    "step",
    "elapsed_s",
    "instances_seen",
    "train_reward",
    "loss",
    "val_reward",
    "val_ratio_insertion",
    "net_s",
    "rollout_s",
    "lr",
)




@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run (written to ``args.json``).

    Paper defaults: ``samples`` S = 12, ``lr`` = 5e-5, ``alpha`` = 0.7, ``M in [5, 10]``, ``N in [5M, 100]``.
    ``steps``/``time_limit_s`` bound the run (whichever comes first; ``time_limit_s=None``: steps only).
    ``device``: ``"auto"`` = CUDA when present, else CPU.
    ``imitation_lr_final``: when set, the imitation learning rate decays geometrically from ``imitation_lr``
    at step 0 to this value at step ``imitation_steps``. ``imitation_tokens``: when > 0, each imitation batch
    holds instances of similar size (drawn around a random anchor in the size-sorted label set) and
    ``min(batch_size, max(4, imitation_tokens // N_anchor))`` of them, so a step costs about the same at every
    size; 0 = ``batch_size`` instances drawn uniformly. ``init_weights``: a checkpoint (a path or
    ``"shipped:NAME"``) whose tensors initialise every parameter of the same name and shape before step 0
    (e.g. the encoder of the shipped faithful model under a new head); ignored when resuming.
    ``rl_instances``: where the policy-gradient steps draw their instances (``"uniform"``: fresh ones of the
    ``M``/``N`` ranges; ``"labels"``: the label files' instances, in size-bucketed batches like the imitation
    steps'). ``imitation_mix``: add this multiple of a labelled batch's supervised loss to every
    policy-gradient step (0: none). A ``feedback`` model's policy-gradient steps sample round-based decodings.
    ``imitation_commit`` (``feedback`` models): how the teacher-forced commitments are drawn -- ``"uniform"``
    (a uniform random share of the teacher-visited nodes) or ``"mixed"`` (half the instances so, the other half
    grown from the depots: the share of each agent's nodes nearest its start depot, distances jittered by a
    log-normal factor, which is closer to what round-based decoding commits first).
    ``polish``: Stage III-IV's tour polish (:class:`~solvers.grip.rollout.RolloutConfig`) in the training and
    validation rollouts (0: none). ``baseline`` (REINFORCE): ``"shared"`` (the paper's: each instance's mean
    sample reward) or ``"greedy"`` (self-critical: the reward of the instance's greedy decoding, which is what
    one pass uses).
    """

    steps: int = 10000
    batch_size: int = 32
    samples: int = 12
    lr: float = 5e-5
    grad_clip: float = 1.0
    alpha: float = 0.7
    pruning: str = "intended"
    reoptimize: bool = False
    reinsert: bool = True
    polish: int = 0
    baseline: str = "shared"
    min_agents: int = 5
    max_agents: int = 10
    min_nodes_per_agent: int = 5
    max_nodes: int = 100
    val_size: int = 64
    val_seed: int = 20240601
    val_every: int = 50
    checkpoint_every_s: float = 180.0
    time_limit_s: float | None = None
    seed: int = 0
    device: str = "auto"
    threads: int = 1
    imitation_data: tuple[str, ...] = ()
    imitation_steps: int = 0
    imitation_lr: float = 5e-4
    imitation_visited_only: bool = False
    imitation_lr_final: float | None = None
    imitation_tokens: int = 0
    init_weights: str | None = None
    imitation_commit: str = "uniform"
    objective: str = "reinforce"
    rl_instances: str = "uniform"
    imitation_mix: float = 0.0
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)

    def __post_init__(self) -> None:
        ints = (
            "steps",
            "batch_size",
            "samples",
            "min_agents",
            "max_agents",
            "min_nodes_per_agent",
            "max_nodes",
            "val_size",
            "val_every",
            "seed",
            "threads",
            "val_seed",
            "imitation_steps",
        )
        for name in ints:
            lo = 0 if name in ("seed", "val_seed", "val_size", "imitation_steps") else 1
            check_int(name, getattr(self, name), lo)
        if self.samples < 2:
            raise InvalidParameterError(f"samples must be >= 2 for the shared baseline, got {self.samples}")
        if self.min_agents > self.max_agents:
            raise InvalidParameterError(f"min_agents must be <= max_agents ({self.max_agents}), got {self.min_agents}")
        if self.min_nodes_per_agent * self.max_agents > self.max_nodes:
            raise InvalidParameterError(
                f"max_nodes must be >= min_nodes_per_agent * max_agents "
                f"({self.min_nodes_per_agent * self.max_agents}), got {self.max_nodes}"
            )
        check_bool("imitation_visited_only", self.imitation_visited_only)
        if self.objective not in OBJECTIVES:
            raise InvalidParameterError(
                f"objective must be one of {', '.join(map(repr, OBJECTIVES))}, got {self.objective!r}"
            )
        if isinstance(self.imitation_data, str) or not all(isinstance(x, str) for x in self.imitation_data):
            raise InvalidParameterError(
                f"imitation_data must be a list of label file paths, got {self.imitation_data!r}"
            )
        object.__setattr__(self, "imitation_data", tuple(self.imitation_data))
        if self.imitation_steps and not self.imitation_data:
            raise InvalidParameterError(f"imitation_steps={self.imitation_steps} needs imitation_data (label files)")
        check_int("imitation_tokens", self.imitation_tokens, 0)
        check_choice("imitation_commit", self.imitation_commit, COMMIT_RULES)
        check_choice("rl_instances", self.rl_instances, RL_INSTANCES)
        check_choice("baseline", self.baseline, BASELINES)
        if self.baseline == "greedy" and self.objective != "reinforce":
            raise InvalidParameterError("baseline='greedy' is for objective='reinforce'")
        if isinstance(self.imitation_mix, bool) or not isinstance(self.imitation_mix, int | float) or not (
            math.isfinite(self.imitation_mix) and self.imitation_mix >= 0
        ):
            raise InvalidParameterError(f"imitation_mix must be a finite number >= 0, got {self.imitation_mix!r}")
        if (self.imitation_mix or self.rl_instances == "labels") and not self.imitation_data:
            raise InvalidParameterError(
                "imitation_mix > 0 and rl_instances='labels' need imitation_data (label files)"
            )
        if self.init_weights is not None and not isinstance(self.init_weights, str):
            raise InvalidParameterError(f"init_weights must be a checkpoint path or None, got {self.init_weights!r}")
        check_positive("imitation_lr_final", self.imitation_lr_final, none=True)
        for name in ("lr", "grad_clip", "checkpoint_every_s", "imitation_lr"):
            check_positive(name, getattr(self, name))
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise InvalidParameterError(f"time_limit_s must be > 0 or None, got {self.time_limit_s!r}")
        if self.device not in DEVICES:
            raise InvalidParameterError(f"device must be 'auto', 'cpu' or 'cuda', got {self.device!r}")
        _ = self.rollout  # validates alpha, pruning, reoptimize, reinsert, polish
        if isinstance(self.model, dict):  # as read from args.json / a checkpoint
            object.__setattr__(self, "model", ModelConfig.from_dict(self.model))
        elif not isinstance(self.model, ModelConfig):
            raise InvalidParameterError(f"model must be a ModelConfig or a dict of its fields, got {self.model!r}")
        if self.objective == "self_imitation" and self.model.feedback:
            raise InvalidParameterError("objective='self_imitation' is for models without feedback=True")

    @property
    def rollout(self) -> RolloutConfig:
        return RolloutConfig(alpha=self.alpha, pruning=self.pruning, reoptimize=self.reoptimize, reinsert=self.reinsert,
                             polish=self.polish)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["imitation_data"] = list(self.imitation_data)
        d["model"] = self.model.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        return make_params(cls, "train", d, what="training config")


def sample_instances(rng: np.random.Generator, cfg: TrainConfig, count: int) -> list[Instance]:
    """``count`` instances of the training distribution (M, N drawn per instance)."""
    out = []
    for _ in range(count):
        M = int(rng.integers(cfg.min_agents, cfg.max_agents + 1))
        N = int(rng.integers(cfg.min_nodes_per_agent * M, cfg.max_nodes + 1))
        out.append(uniform(M, N, seed=int(rng.integers(2**31 - 1))))
    return out


def validation_set(cfg: TrainConfig) -> list[Instance]:
    """The fixed validation instances (depend on ``val_seed`` and the size ranges only)."""
    return sample_instances(np.random.default_rng([cfg.val_seed]), cfg, cfg.val_size)


def resolve_device(device: str) -> str:
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise InvalidParameterError("device must be 'cpu' or 'auto' on a machine without CUDA, got 'cuda'")
    return device


def greedy_rewards(
    model: GripPolicy, instances: list[Instance], cfg: RolloutConfig, device: str, chunk: int = 64
) -> np.ndarray:
    """Reward of greedy decoding + stages III-IV per instance ``(len(instances),)``."""
    import torch

    out = []
    was_training = model.training
    model.eval()
    with torch.no_grad():
        for k in range(0, len(instances), chunk):
            part = instances[k : k + chunk]
            batch = collate(part, model.config.beta).to(device)
            assign = decode(model, batch).cpu().numpy()
            for b, inst in enumerate(part):
                arr = InstanceArrays.of(inst, model.config.beta)
                out.append(float(rollout_rewards(arr, assign[b, :, : inst.num_nodes], cfg)[0]))
    model.train(was_training)
    return np.asarray(out)


def insertion_rewards(instances: list[Instance]) -> np.ndarray | None:
    """The ``insertion`` greedy's reward per instance, or ``None`` when that method is not available."""
    import mssbcr

    try:
        return np.asarray([mssbcr.solve(inst, "insertion").evaluation.reward for inst in instances])
    except (mssbcr.UnknownMethodError, mssbcr.MissingDependencyError, ImportError) as exc:
        log.warning("validation ratio to 'insertion' unavailable: %s", exc)
        return None


@dataclass
class TrainState:
    """What a run carries from step to step: the step counter, the best validation reward, the time split
    (network vs rollouts) and the training rewards/losses since the last validation."""

    step: int = 0
    best: float = -math.inf
    net_s: float = 0.0
    roll_s: float = 0.0
    rewards: list[float] = dataclasses.field(default_factory=list)
    losses: list[float] = dataclasses.field(default_factory=list)

    def record(self, loss: float, reward: float | None = None) -> None:
        self.losses.append(loss)
        if reward is not None:
            self.rewards.append(reward)

    def drain(self) -> tuple[float, float]:
        """Mean training reward and loss since the last call (NaN when none), then forget them."""
        r = float(np.mean(self.rewards)) if self.rewards else math.nan
        loss = float(np.mean(self.losses)) if self.losses else math.nan
        self.rewards, self.losses = [], []
        return r, loss


class CurveWriter:
    """``curve.csv``: one row per validation, flushed as written; appends when resuming an existing curve."""

    def __init__(self, path: Path, append: bool) -> None:
        append = append and path.is_file()
        self._f = path.open("a" if append else "w", newline="")
        self._writer = csv.DictWriter(self._f, fieldnames=CURVE_FIELDS)
        if not append:
            self._writer.writeheader()
        self.rows: list[dict[str, Any]] = []

    def write(self, row: dict[str, Any]) -> None:
        self._writer.writerow(row)
        self._f.flush()
        self.rows.append(row)

    def close(self) -> None:
        self._f.close()


# ---------------------------------------------------------------------------------------------- losses
def imitation_loss(logp_all: torch.Tensor, labels: list[np.ndarray], unassigned_column: bool) -> torch.Tensor:
    """Mean NLL of the teacher's agent per node. ``logp_all``: ``(B, N, A)`` log-probabilities; ``labels[b]``
    the teacher's agent per node of instance ``b`` (``-1``: unvisited, the last column when the model has an
    "unassigned" column, ignored otherwise; ``-100``: ignored)."""
    import torch

    B, Nn, A = logp_all.shape
    target = np.full((B, Nn), -100, dtype=np.int64)
    for b, lab in enumerate(labels):
        lab = lab.copy()
        lab[lab == -1] = A - 1 if unassigned_column else -100
        lab[lab < 0] = -100
        target[b, : lab.shape[0]] = lab
    tgt = torch.as_tensor(target, device=logp_all.device)
    safe = torch.nan_to_num(logp_all, neginf=-1e9)
    return torch.nn.functional.nll_loss(safe.reshape(B * Nn, A), tgt.reshape(-1), ignore_index=-100)


def self_imitation_loss(rewards: np.ndarray, logp: torch.Tensor, node_mask: torch.Tensor) -> torch.Tensor:
    """Per-node NLL of the best candidate per instance (ties: the first, the greedy decoding).
    ``rewards``: ``(B, K)``; ``logp``: ``(B, K)`` log-likelihoods of the candidates; ``node_mask``: ``(B, N)``."""
    import torch

    best = torch.as_tensor(rewards.argmax(axis=1), device=logp.device)
    n_nodes = node_mask.sum(dim=1).clamp_min(1)
    return -(logp[torch.arange(len(rewards), device=logp.device), best] / n_nodes).mean()


def optimizer_step(model: GripPolicy, opt: Any, loss: torch.Tensor, grad_clip: float, what: str, step: int) -> float:
    """Backward, clip, Adam step; returns the loss value (a non-finite loss raises ``FloatingPointError``)."""
    import torch

    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    opt.step()
    lv = float(loss.detach())
    if not math.isfinite(lv):
        raise FloatingPointError(f"{what} loss is not finite at step {step}: {lv}")
    return lv


def _set_lr(opt: Any, lr: float) -> None:
    for g in opt.param_groups:
        g["lr"] = lr


# ---------------------------------------------------------------------------------------------- steps
def imitation_lr_at(cfg: TrainConfig, step: int) -> float:
    """The imitation learning rate at ``step`` (constant, or the geometric decay of ``imitation_lr_final``)."""
    if cfg.imitation_lr_final is None or not cfg.imitation_steps:
        return cfg.imitation_lr
    t = min(1.0, step / cfg.imitation_steps)
    return cfg.imitation_lr * (cfg.imitation_lr_final / cfg.imitation_lr) ** t


def imitation_indices(cfg: TrainConfig, sizes: np.ndarray, order: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The labelled instances of one imitation batch (see ``imitation_tokens``); ``sizes`` their N,
    ``order`` the size-sorted permutation."""
    if not cfg.imitation_tokens:
        return rng.integers(len(sizes), size=cfg.batch_size)
    anchor = int(rng.integers(len(order)))
    n = max(1, int(sizes[order[anchor]]))
    count = min(cfg.batch_size, max(4, cfg.imitation_tokens // n))
    lo = max(0, min(anchor - 2 * count, len(order) - 4 * count))
    window = order[lo : lo + 4 * count]
    return window[rng.integers(len(window), size=count)]


def commitments(
    labels: list[np.ndarray],
    n_max: int,
    rng: np.random.Generator,
    instances: list[Instance] | None = None,
    rule: str = "uniform",
) -> np.ndarray:
    """Teacher-forced commitments ``(B, n_max)`` for a ``feedback`` model; ``-1`` = not committed.

    Each instance draws ``q ~ U(0, 1)``. ``"uniform"``: each teacher-visited node (label >= 0) is committed to
    its teacher agent with probability ``q``. ``"mixed"`` (needs ``instances``): every other instance so; the
    rest commit, per agent, the share ``q`` of its teacher nodes nearest its start depot (distances times a
    log-normal jitter, sigma 0.5)."""
    out = np.full((len(labels), n_max), -1, dtype=np.int64)
    for b, lab in enumerate(labels):
        q = rng.random()
        if rule == "mixed" and b % 2 == 1 and instances is not None:
            inst = instances[b]
            vis = np.flatnonzero(lab >= 0)
            starts = np.asarray(inst.starts)[lab[vis]]
            key = inst.dist[starts, inst.num_depots + vis] * rng.lognormal(0.0, 0.5, size=vis.size)
            keep_idx = []
            for j in np.unique(lab[vis]):
                mine = lab[vis] == j
                keep_idx.extend(vis[mine][np.argsort(key[mine], kind="stable")[: round(q * mine.sum())]])
            keep = np.zeros(lab.shape[0], dtype=bool)
            keep[np.asarray(keep_idx, dtype=np.int64)] = True
        else:
            keep = (lab >= 0) & (rng.random(lab.shape[0]) < q)
        out[b, : lab.shape[0]] = np.where(keep, lab, -1)
    return out


def imitation_batch_loss(
    model: GripPolicy, cfg: TrainConfig, imit: tuple, rng: np.random.Generator, device: str
) -> torch.Tensor:
    """The supervised loss of one batch of labelled instances, each under a random unit-square symmetry.

    A ``feedback`` model is trained with teacher-forced commitments (:func:`commitments`): the loss is the
    NLL of the uncommitted nodes given the committed ones."""
    import torch

    insts_all, labels_all, _, sizes, order = imit
    idx = imitation_indices(cfg, sizes, order, rng)
    syms = rng.integers(8, size=len(idx))
    batch = collate([insts_all[i] for i in idx], model.config.beta, syms).to(device)
    labels = [labels_all[i] for i in idx]
    if model.config.feedback:
        picked = [insts_all[i] for i in idx]
        fixed = commitments(labels, batch.node_mask.shape[1], rng, picked, cfg.imitation_commit)
        logp = model(batch, torch.as_tensor(fixed, device=device))
        labels = [np.where(fixed[b, : lab.shape[0]] >= 0, -100, lab) for b, lab in enumerate(labels)]
    else:
        logp = model(batch)
    return imitation_loss(logp, labels, model.config.unassigned)


def imitation_step(
    model: GripPolicy, opt: Any, cfg: TrainConfig, imit: tuple, rng: np.random.Generator, device: str,
    state: TrainState,
) -> None:
    """One supervised step (:func:`imitation_batch_loss`) at the imitation learning rate."""
    ta = time.perf_counter()
    loss = imitation_batch_loss(model, cfg, imit, rng, device)
    _set_lr(opt, imitation_lr_at(cfg, state.step))
    lv = optimizer_step(model, opt, loss, cfg.grad_clip, "imitation", state.step)
    state.net_s += time.perf_counter() - ta
    state.record(lv)


def _rl_instances(cfg: TrainConfig, imit: tuple | None, rng: np.random.Generator) -> tuple[list[Instance], Any]:
    """The instances of one policy-gradient step and their symmetries (``None``: as generated)."""
    if cfg.rl_instances == "uniform" or imit is None:
        return sample_instances(rng, cfg, cfg.batch_size), None
    idx = imitation_indices(cfg, imit[3], imit[4], rng)
    return [imit[0][i] for i in idx], rng.integers(8, size=len(idx))


def _policy_samples(model: GripPolicy, batch: Any, cfg: TrainConfig, gen: Any) -> tuple[Any, Any]:
    """``(assign (B, S, N), logp (B, S))``: ``S`` sampled assignments and their log-likelihoods (independent
    per node for a faithful model; decoded in the model's rounds for a ``feedback`` model)."""
    if model.config.feedback:
        return decode_rounds(model, batch, model.config.rounds, False, cfg.samples, gen, with_logp=True)
    return assignments_from(model(batch), batch, cfg.samples, False, gen)


def reinforce_step(
    model: GripPolicy, opt: Any, cfg: TrainConfig, baseline: SharedBaseline, rng: np.random.Generator, device: str,
    state: TrainState, imit: tuple | None = None,
) -> None:
    """One policy-gradient step (REINFORCE with the shared baseline, or self-imitation).

    Instances: fresh ``uniform`` ones, or a batch of the label files' (``rl_instances="labels"``, each under a
    random symmetry). A ``feedback`` model samples whole round-based decodings (:func:`decode_rounds` with
    their log-likelihoods), and its advantages are relative to the instance's mean sample reward, so that
    instances of every size weigh alike. ``imitation_mix > 0`` adds that multiple of the supervised loss of a
    batch of labelled instances (:func:`imitation_batch_loss`), which keeps the policy near its teacher."""
    import torch

    _set_lr(opt, cfg.lr)
    gen = torch.Generator(device=device).manual_seed(int(rng.integers(2**62)))
    insts, syms = _rl_instances(cfg, imit, rng)
    ta = time.perf_counter()
    batch = collate(insts, model.config.beta, syms).to(device)
    if cfg.objective == "self_imitation":
        logp_all = model(batch)
        assign, logp = assignments_from(logp_all, batch, cfg.samples, False, gen)
        g_assign, g_logp = assignments_from(logp_all, batch, 1, True, None)
        assign = torch.cat([g_assign, assign], dim=1)  # the greedy decoding is candidate 0
        logp = torch.cat([g_logp, logp], dim=1)
    else:
        assign, logp = _policy_samples(model, batch, cfg, gen)
        if cfg.baseline == "greedy":
            with torch.no_grad():  # the greedy decoding, candidate S (its reward is the baseline)
                if model.config.feedback:
                    g_assign = decode_rounds(model, batch, model.config.rounds, True, 1, None)
                else:
                    g_assign = assignments_from(model(batch), batch, 1, True, None)[0]
            assign = torch.cat([assign, g_assign], dim=1)
    assign_np = assign.cpu().numpy()
    tb = time.perf_counter()
    rewards = np.empty((len(insts), assign_np.shape[1]))
    for b, inst in enumerate(insts):
        arr = InstanceArrays.of(inst, model.config.beta)
        rewards[b] = rollout_rewards(arr, assign_np[b, :, : inst.num_nodes], cfg.rollout)
    tc = time.perf_counter()
    if cfg.objective == "self_imitation":
        loss = self_imitation_loss(rewards, logp, batch.node_mask)
    else:
        r = torch.as_tensor(rewards, dtype=logp.dtype, device=device)
        g = r[:, -1:] if cfg.baseline == "greedy" else None  # self-critical: the greedy decoding's reward
        if g is not None:
            r = r[:, :-1]
        if model.config.feedback:  # rewards relative to the instance's mean sample reward
            scale = r.mean(dim=1, keepdim=True).clamp_min(1e-9)
            r, g = r / scale, None if g is None else g / scale
        loss = baseline.loss(r, logp, g)
    if cfg.imitation_mix and imit is not None:
        loss = loss + cfg.imitation_mix * imitation_batch_loss(model, cfg, imit, rng, device)
    lv = optimizer_step(model, opt, loss, cfg.grad_clip, "training", state.step)
    state.net_s += (tb - ta) + (time.perf_counter() - tc)
    state.roll_s += tc - tb
    state.record(lv, float(rewards.mean()))


# ---------------------------------------------------------------------------------------------- set-up
def init_from(model: GripPolicy, path: str, device: str) -> int:
    """Copy into ``model`` every tensor of checkpoint ``path`` with a matching name and shape; returns how many
    (an ``InvalidParameterError`` when none match)."""
    from .checkpoint import resolve_checkpoint

    blob = load_checkpoint(resolve_checkpoint(path), device)
    own = model.state_dict()
    take = {k: v for k, v in blob["state_dict"].items() if k in own and own[k].shape == v.shape}
    if not take:
        raise InvalidParameterError(f"init_weights {path!r} has no tensor that fits the model")
    model.load_state_dict(take, strict=False)
    log.info("init_weights: %d of %d tensors from %s", len(take), len(own), path)
    return len(take)


def _model_and_optimizer(cfg: TrainConfig, device: str, resume: str | Path | None) -> tuple[Any, Any, int]:
    """The policy and its Adam optimiser, restored from ``resume`` when given; returns (model, opt, step)."""
    import torch

    torch.manual_seed(cfg.seed)
    model = GripPolicy(cfg.model).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    if resume is None:
        if cfg.init_weights is not None:
            init_from(model, cfg.init_weights, device)
        return model, opt, 0
    blob = load_checkpoint(resume, device)
    if ModelConfig.from_dict(blob["model_config"]) != model.config:
        raise InvalidParameterError(
            f"resume checkpoint has model config {blob['model_config']}, the run has {model.config.to_dict()}"
        )
    model.load_state_dict(blob["state_dict"])
    if "optimizer" in blob:
        opt.load_state_dict(blob["optimizer"])
        _set_lr(opt, cfg.lr)
    return model, opt, int(blob["step"])


def _validation_insertion(cfg: TrainConfig, val: list[Instance], run_dir: Path) -> np.ndarray | None:
    """The ``insertion`` rewards of the validation set, cached in the run folder under a key of the set."""
    if not cfg.val_size:
        return None
    sizes = f"{cfg.min_agents}-{cfg.max_agents}_{cfg.min_nodes_per_agent}_{cfg.max_nodes}"
    path = run_dir / f"val_insertion_{cfg.val_seed}_{cfg.val_size}_{sizes}.json"
    cached = json.loads(path.read_text()) if path.is_file() else None
    if isinstance(cached, list) and len(cached) == len(val):
        return np.asarray(cached)
    ins = insertion_rewards(val)  # none yet, or written for another validation set size
    if ins is not None:
        path.write_text(json.dumps(ins.tolist()))
    return ins


class _Validator:
    """Greedy decoding on the fixed validation set: writes a curve row, keeps ``best.pt``."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, device: str, curve: CurveWriter,
                 on_validate: Callable[[dict[str, Any]], None] | None, bar: Any) -> None:
        self.cfg, self.device, self.curve, self.on_validate, self.bar = cfg, device, curve, on_validate, bar
        self.t0 = time.perf_counter()  # the run's clock; train() resets it once set-up is done
        self.val = validation_set(cfg)
        self.ins = _validation_insertion(cfg, self.val, run_dir)
        self.rollout = dataclasses.replace(cfg.rollout, reinsert=True)  # validation always measures GRIP-Full
        self.best_path = run_dir / "best.pt"

    def __call__(self, model: GripPolicy, opt: Any, state: TrainState) -> None:
        cfg, ins = self.cfg, self.ins
        vr = float(greedy_rewards(model, self.val, self.rollout, self.device).mean()) if cfg.val_size else math.nan
        ratio = vr / float(ins.mean()) if ins is not None and ins.mean() > 0 else math.nan
        train_reward, loss = state.drain()
        row = {
            "step": state.step,
            "elapsed_s": round(time.perf_counter() - self.t0, 2),
            "instances_seen": state.step * cfg.batch_size,
            "train_reward": train_reward,
            "loss": loss,
            "val_reward": vr,
            "val_ratio_insertion": ratio,
            "net_s": round(state.net_s, 2),
            "rollout_s": round(state.roll_s, 2),
            "lr": opt.param_groups[0]["lr"],
        }
        self.curve.write(row)
        if vr > state.best:
            state.best = vr
            save_checkpoint(self.best_path, model, step=state.step, train_config=cfg.to_dict(), metrics=row)
        if self.bar is not None:
            self.bar.set_postfix(val=f"{vr:.3f}", ratio=f"{ratio:.3f}")
        if self.on_validate is not None:
            self.on_validate(row)


def train(
    cfg: TrainConfig,
    run_dir: str | Path,
    *,
    resume: str | Path | None = None,
    progress: bool = True,
    on_validate: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run training; returns ``{"best_val_reward", "steps", "curve": [rows], "best_path", "last_path"}``.

    ``resume``: a checkpoint written by this function (model, optimizer and step are restored; ``cfg`` must
    have the same model configuration).
    """
    import torch

    torch.set_num_threads(cfg.threads)
    device = resolve_device(cfg.device)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "args.json").write_text(json.dumps({**cfg.to_dict(), "resolved_device": device}, indent=2))
    model, opt, start_step = _model_and_optimizer(cfg, device, resume)
    state = TrainState(step=start_step)
    best_path, last_path = run_dir / "best.pt", run_dir / "last.pt"
    if resume is not None and best_path.is_file():
        state.best = float(load_checkpoint(best_path).get("metrics", {}).get("val_reward", -math.inf))
    imit = None
    if cfg.imitation_steps > start_step or cfg.imitation_mix or cfg.rl_instances == "labels":
        from .imitation import load_labels

        imit = load_labels(cfg.imitation_data, visited_only=cfg.imitation_visited_only)
        sizes = np.asarray([inst.num_nodes for inst in imit[0]])
        imit = (*imit, sizes, np.argsort(sizes, kind="stable"))
        log.info("imitation warm start: %d labelled instances", len(imit[0]))
    curve = CurveWriter(run_dir / "curve.csv", append=resume is not None)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=start_step, desc="grip train", dynamic_ncols=True)
    validate = _Validator(cfg, run_dir, device, curve, on_validate, bar)  # computes the insertion baseline
    t0 = last_ckpt = validate.t0 = time.perf_counter()
    baseline = SharedBaseline()

    def checkpoint() -> None:
        save_checkpoint(last_path, model, step=state.step, train_config=cfg.to_dict(), optimizer=opt)

    try:
        if start_step == 0:
            validate(model, opt, state)
        model.train()
        while state.step < cfg.steps:
            if cfg.time_limit_s is not None and time.perf_counter() - t0 > cfg.time_limit_s:
                break
            rng = np.random.default_rng([cfg.seed, state.step])
            if state.step < cfg.imitation_steps:
                imitation_step(model, opt, cfg, imit, rng, device, state)
            else:
                reinforce_step(model, opt, cfg, baseline, rng, device, state, imit)
            state.step += 1
            if bar is not None:
                bar.update(1)
            if state.step % cfg.val_every == 0:
                validate(model, opt, state)
            if time.perf_counter() - last_ckpt > cfg.checkpoint_every_s:
                checkpoint()
                last_ckpt = time.perf_counter()
        if state.step % cfg.val_every != 0:
            validate(model, opt, state)
        checkpoint()
    finally:
        curve.close()
        if bar is not None:
            bar.close()
    return {
        "best_val_reward": state.best,
        "steps": state.step,
        "curve": curve.rows,
        "best_path": str(best_path),
        "last_path": str(last_path),
        "net_s": state.net_s,
        "rollout_s": state.roll_s,
    }
