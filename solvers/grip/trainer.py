"""GRIP training: S-sample batch REINFORCE with the shared baseline (eq. 20-22) on the ``uniform`` generator.

One step: draw ``batch_size`` instances (``M ~ U{min_agents..max_agents}``, ``N ~ U{5M..max_nodes}``, mixed in
one padded batch), encode them, sample ``S`` complete assignments per instance, score each with stages III-IV
(:mod:`solvers.grip.rollout`, numba), and step Adam on ``-mean(A * log P)``. Every random draw of step ``k``
comes from ``numpy.random.default_rng([seed, k])`` and a torch generator seeded from it, so a resumed run sees
the same data as an uninterrupted one.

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
        )
        for name in ints:
            v = getattr(self, name)
            lo = 0 if name in ("seed", "val_seed", "val_size") else 1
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
        for name in ("lr", "grad_clip", "checkpoint_every_s"):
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
        return dataclasses.asdict(self)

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
        if blob["model_config"] != model.config.to_dict():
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
    ins_path = run_dir / "val_insertion.json"
    ins = None
    if cfg.val_size:
        if ins_path.is_file():
            ins = np.asarray(json.loads(ins_path.read_text()))
        else:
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
            "lr": cfg.lr,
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

    step = start_step
    if start_step == 0:
        validate(0)
    model.train()
    try:
        while step < cfg.steps:
            if cfg.time_limit_s is not None and time.perf_counter() - t0 > cfg.time_limit_s:
                break
            rng = np.random.default_rng([cfg.seed, step])
            gen = torch.Generator(device=device).manual_seed(int(rng.integers(2**62)))
            insts = sample_instances(rng, cfg, cfg.batch_size)
            ta = time.perf_counter()
            batch = collate(insts, model.config.beta).to(device)
            logp_all = model(batch)
            assign, logp = assignments_from(logp_all, batch, cfg.samples, False, gen)
            assign_np = assign.cpu().numpy()
            tb = time.perf_counter()
            rewards = np.empty((len(insts), cfg.samples))
            for b, inst in enumerate(insts):
                arr = InstanceArrays.of(inst, model.config.beta)
                rewards[b] = rollout_rewards(arr, assign_np[b, :, : inst.num_nodes], rcfg)
            tc = time.perf_counter()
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
