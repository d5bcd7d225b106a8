"""GRIP's training steps: the losses, a supervised (imitation) step and a policy-gradient (REINFORCE or
self-imitation) step, each on one batch (see :mod:`solvers.grip.trainer` for the run around them)."""

from __future__ import annotations

import logging
import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from mssbcr.instance import Instance

from .baseline import SharedBaseline
from .features import collate
from .policy import GripPolicy, assignments_from, decode_rounds
from .rollout import InstanceArrays, rollout_rewards
from .validation import TrainState, sample_instances

if TYPE_CHECKING:
    import torch

    from .trainer import TrainConfig

log = logging.getLogger(__name__)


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


def set_lr(opt: Any, lr: float) -> None:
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
    model: GripPolicy,
    opt: Any,
    cfg: TrainConfig,
    imit: tuple,
    rng: np.random.Generator,
    device: str,
    state: TrainState,
) -> None:
    """One supervised step (:func:`imitation_batch_loss`) at the imitation learning rate."""
    ta = time.perf_counter()
    loss = imitation_batch_loss(model, cfg, imit, rng, device)
    set_lr(opt, imitation_lr_at(cfg, state.step))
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
    model: GripPolicy,
    opt: Any,
    cfg: TrainConfig,
    baseline: SharedBaseline,
    rng: np.random.Generator,
    device: str,
    state: TrainState,
    imit: tuple | None = None,
) -> None:
    """One policy-gradient step (REINFORCE with the shared baseline, or self-imitation).

    Instances: fresh ``uniform`` ones, or a batch of the label files' (``rl_instances="labels"``, each under a
    random symmetry). A ``feedback`` model samples whole round-based decodings (:func:`decode_rounds` with
    their log-likelihoods), and its advantages are relative to the instance's mean sample reward, so that
    instances of every size weigh alike. ``imitation_mix > 0`` adds that multiple of the supervised loss of a
    batch of labelled instances (:func:`imitation_batch_loss`), which keeps the policy near its teacher."""
    import torch

    set_lr(opt, cfg.lr)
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
