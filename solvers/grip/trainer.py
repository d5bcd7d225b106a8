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
from typing import Any

import numpy as np

from mssbcr.exceptions import InvalidParameterError
from mssbcr.generators import uniform
from mssbcr.instance import Instance

from .baseline import SharedBaseline
from .checkpoint import load_checkpoint, save_checkpoint
from .features import collate
from .policy import GripPolicy, ModelConfig, assignments_from
from .rollout import InstanceArrays, RolloutConfig, rollout_rewards

log = logging.getLogger(__name__)

OBJECTIVES = ("reinforce", "self_imitation")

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
    objective: str = "reinforce"
    model: dict[str, Any] = dataclasses.field(default_factory=lambda: ModelConfig().to_dict())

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
            v = getattr(self, name)
            lo = 0 if name in ("seed", "val_seed", "val_size", "imitation_steps") else 1
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise InvalidParameterError(f"{name} must be an integer >= {lo}, got {v!r}")
        if self.samples < 2:
            raise InvalidParameterError(f"samples must be >= 2 for the shared baseline, got {self.samples}")
        if self.min_agents > self.max_agents:
            raise InvalidParameterError(f"min_agents must be <= max_agents ({self.max_agents}), got {self.min_agents}")
        if self.min_nodes_per_agent * self.max_agents > self.max_nodes:
            raise InvalidParameterError(
                f"max_nodes must be >= min_nodes_per_agent * max_agents "
                f"({self.min_nodes_per_agent * self.max_agents}), got {self.max_nodes}"
            )
        if not isinstance(self.imitation_visited_only, bool):
            raise InvalidParameterError(f"imitation_visited_only must be a bool, got {self.imitation_visited_only!r}")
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
        for name in ("lr", "grad_clip", "checkpoint_every_s", "imitation_lr"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise InvalidParameterError(f"{name} must be a finite number > 0, got {v!r}")
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise InvalidParameterError(f"time_limit_s must be > 0 or None, got {self.time_limit_s!r}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise InvalidParameterError(f"device must be 'auto', 'cpu' or 'cuda', got {self.device!r}")
        _ = self.rollout  # validates alpha, pruning, reoptimize, reinsert
        ModelConfig.from_dict(self.model)

    @property
    def rollout(self) -> RolloutConfig:
        return RolloutConfig(alpha=self.alpha, pruning=self.pruning, reoptimize=self.reoptimize, reinsert=self.reinsert)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["imitation_data"] = list(self.imitation_data)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise InvalidParameterError(f"unknown training config field(s): {', '.join(unknown)}")
        return cls(**d)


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
            assign, _ = assignments_from(model(batch), batch, 1, True, None)
            assign = assign.cpu().numpy()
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
    torch.manual_seed(cfg.seed)
    model = GripPolicy(ModelConfig.from_dict(cfg.model)).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    start_step = 0
    if resume is not None:
        blob = load_checkpoint(resume, device)
        if ModelConfig.from_dict(blob["model_config"]) != model.config:
            raise InvalidParameterError(
                f"resume checkpoint has model config {blob['model_config']}, the run has {model.config.to_dict()}"
            )
        model.load_state_dict(blob["state_dict"])
        if "optimizer" in blob:
            opt.load_state_dict(blob["optimizer"])
            for g in opt.param_groups:
                g["lr"] = cfg.lr
        start_step = int(blob["step"])
    baseline = SharedBaseline()
    rcfg = cfg.rollout
    val_cfg = dataclasses.replace(rcfg, reinsert=True)  # validation always measures GRIP-Full
    val = validation_set(cfg)
    sizes = f"{cfg.min_agents}-{cfg.max_agents}_{cfg.min_nodes_per_agent}_{cfg.max_nodes}"
    val_key = f"{cfg.val_seed}_{cfg.val_size}_{sizes}"
    ins_path = run_dir / f"val_insertion_{val_key}.json"  # the insertion rewards of this validation set
    ins = None
    if cfg.val_size:
        cached = json.loads(ins_path.read_text()) if ins_path.is_file() else None
        if isinstance(cached, list) and len(cached) == len(val):
            ins = np.asarray(cached)
        else:  # none yet, or written for another validation set size
            ins = insertion_rewards(val)
            if ins is not None:
                ins_path.write_text(json.dumps(ins.tolist()))
    curve_path = run_dir / "curve.csv"
    new_curve = not (resume is not None and curve_path.is_file())
    curve_f = curve_path.open("w" if new_curve else "a", newline="")
    writer = csv.DictWriter(curve_f, fieldnames=CURVE_FIELDS)
    if new_curve:
        writer.writeheader()
    rows: list[dict[str, Any]] = []
    best = -math.inf
    best_path, last_path = run_dir / "best.pt", run_dir / "last.pt"
    if resume is not None and best_path.is_file():
        best = float(load_checkpoint(best_path).get("metrics", {}).get("val_reward", -math.inf))
    t0 = time.perf_counter()
    last_ckpt = t0
    net_s = roll_s = 0.0
    acc_r: list[float] = []
    acc_l: list[float] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=start_step, desc="grip train", dynamic_ncols=True)

    def validate(step: int) -> None:
        nonlocal best, acc_r, acc_l
        vr = float(greedy_rewards(model, val, val_cfg, device).mean()) if cfg.val_size else math.nan
        ratio = vr / float(ins.mean()) if ins is not None and ins.mean() > 0 else math.nan
        row = {
            "step": step,
            "elapsed_s": round(time.perf_counter() - t0, 2),
            "instances_seen": step * cfg.batch_size,
            "train_reward": float(np.mean(acc_r)) if acc_r else math.nan,
            "loss": float(np.mean(acc_l)) if acc_l else math.nan,
            "val_reward": vr,
            "val_ratio_insertion": ratio,
            "net_s": round(net_s, 2),
            "rollout_s": round(roll_s, 2),
            "lr": opt.param_groups[0]["lr"],
        }
        writer.writerow(row)
        curve_f.flush()
        rows.append(row)
        acc_r, acc_l = [], []
        if vr > best:
            best = vr
            save_checkpoint(best_path, model, step=step, train_config=cfg.to_dict(), metrics=row)
        if bar is not None:
            bar.set_postfix(val=f"{vr:.3f}", ratio=f"{ratio:.3f}")
        if on_validate is not None:
            on_validate(row)

    imit = None
    if cfg.imitation_steps > start_step:
        from .imitation import load_labels

        imit = load_labels(cfg.imitation_data, visited_only=cfg.imitation_visited_only)
        log.info("imitation warm start: %d labelled instances", len(imit[0]))
    n_agents_col = model.config.unassigned

    def imitation_loss(rng: np.random.Generator) -> torch.Tensor:
        insts_all, labels_all, _ = imit
        idx = rng.integers(len(insts_all), size=cfg.batch_size)
        insts = [insts_all[i] for i in idx]
        syms = rng.integers(8, size=cfg.batch_size)
        batch = collate(insts, model.config.beta, syms).to(device)
        logp_all = model(batch)  # (B, N, A)
        B, Nn, A = logp_all.shape
        target = np.full((B, Nn), -100, dtype=np.int64)
        for b, i in enumerate(idx):
            lab = labels_all[i].copy()
            if n_agents_col:
                lab[lab < 0] = A - 1
            else:
                lab[lab < 0] = -100
            target[b, : lab.shape[0]] = lab
        tgt = torch.as_tensor(target, device=device)
        safe = torch.nan_to_num(logp_all, neginf=-1e9)
        loss = torch.nn.functional.nll_loss(safe.reshape(B * Nn, A), tgt.reshape(-1), ignore_index=-100)
        return loss

    def reinforce_step(rng: np.random.Generator) -> float:
        nonlocal net_s, roll_s
        gen = torch.Generator(device=device).manual_seed(int(rng.integers(2**62)))
        insts = sample_instances(rng, cfg, cfg.batch_size)
        ta = time.perf_counter()
        batch = collate(insts, model.config.beta).to(device)
        logp_all = model(batch)
        assign, logp = assignments_from(logp_all, batch, cfg.samples, False, gen)
        if cfg.objective == "self_imitation":
            g_assign, g_logp = assignments_from(logp_all, batch, 1, True, None)
            assign = torch.cat([g_assign, assign], dim=1)  # the greedy decoding is candidate 0
            logp = torch.cat([g_logp, logp], dim=1)
        assign_np = assign.cpu().numpy()
        tb = time.perf_counter()
        rewards = np.empty((len(insts), assign_np.shape[1]))
        for b, inst in enumerate(insts):
            arr = InstanceArrays.of(inst, model.config.beta)
            rewards[b] = rollout_rewards(arr, assign_np[b, :, : inst.num_nodes], rcfg)
        tc = time.perf_counter()
        if cfg.objective == "self_imitation":
            # raise the likelihood of the best candidate (ties: the greedy one), per node
            best = torch.as_tensor(rewards.argmax(axis=1), device=device)
            n_nodes = batch.node_mask.sum(dim=1).clamp_min(1)
            loss = -(logp[torch.arange(len(insts), device=device), best] / n_nodes).mean()
        else:
            loss = baseline.loss(torch.as_tensor(rewards, dtype=logp.dtype, device=device), logp)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        td = time.perf_counter()
        net_s += (tb - ta) + (td - tc)
        roll_s += tc - tb
        lv = float(loss.detach())
        if not math.isfinite(lv):
            raise FloatingPointError(f"training loss is not finite at step {step}: {lv}")
        acc_r.append(float(rewards.mean()))
        acc_l.append(lv)
        return lv

    step = start_step
    if start_step == 0:
        validate(0)
    model.train()
    try:
        while step < cfg.steps:
            if cfg.time_limit_s is not None and time.perf_counter() - t0 > cfg.time_limit_s:
                break
            rng = np.random.default_rng([cfg.seed, step])
            if step < cfg.imitation_steps:
                ta = time.perf_counter()
                for g in opt.param_groups:
                    g["lr"] = cfg.imitation_lr
                loss = imitation_loss(rng)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                opt.step()
                net_s += time.perf_counter() - ta
                lv = float(loss.detach())
                if not math.isfinite(lv):
                    raise FloatingPointError(f"imitation loss is not finite at step {step}: {lv}")
                acc_l.append(lv)
            else:
                for g in opt.param_groups:
                    g["lr"] = cfg.lr
                reinforce_step(rng)
            step += 1
            if bar is not None:
                bar.update(1)
            if step % cfg.val_every == 0:
                validate(step)
            if time.perf_counter() - last_ckpt > cfg.checkpoint_every_s:
                save_checkpoint(last_path, model, step=step, train_config=cfg.to_dict(), optimizer=opt)
                last_ckpt = time.perf_counter()
        if step % cfg.val_every != 0:
            validate(step)
        save_checkpoint(last_path, model, step=step, train_config=cfg.to_dict(), optimizer=opt)
    finally:
        curve_f.close()
        if bar is not None:
            bar.close()
    return {
        "best_val_reward": best,
        "steps": step,
        "curve": rows,
        "best_path": str(best_path),
        "last_path": str(last_path),
        "net_s": net_s,
        "rollout_s": roll_s,
    }

