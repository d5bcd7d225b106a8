"""GRIP's training runs measured: the training and validation instances, the greedy decoding's reward on the
validation set, the run's state between validations and ``curve.csv``."""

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

from mssbcr.generators import uniform
from mssbcr.instance import Instance

from .checkpoint import save_checkpoint
from .policy import GripPolicy
from .rollout import InstanceArrays, RolloutConfig, rollout_rewards

if TYPE_CHECKING:
    from .trainer import TrainConfig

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


def greedy_rewards(
    model: GripPolicy, instances: list[Instance], cfg: RolloutConfig, device: str, chunk: int = 64
) -> np.ndarray:
    """Reward of greedy decoding + stages III-IV per instance ``(len(instances),)``."""
    from .inference import greedy_assignments

    out = []
    was_training = model.training
    model.eval()
    for k in range(0, len(instances), chunk):
        part = instances[k : k + chunk]
        for inst, assign in zip(part, greedy_assignments(model, part), strict=True):
            arr = InstanceArrays.of(inst, model.config.beta)
            out.append(float(rollout_rewards(arr, assign[None], cfg)[0]))
    model.train(was_training)
    return np.asarray(out)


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


#: The validation set's reference rewards (``val_ratio_insertion`` divides by their mean), or ``None``:
#: ``solvers.compose.grip.insertion_rewards`` is what ``mssbcr train`` passes.
Reference = Callable[[list[Instance]], np.ndarray | None]


def reference_rewards(
    cfg: TrainConfig, val: list[Instance], run_dir: Path, reference: Reference | None
) -> np.ndarray | None:
    """The ``reference`` rewards of the validation set, cached in the run folder under a key of the set."""
    if not cfg.val_size or reference is None:
        return None
    sizes = f"{cfg.min_agents}-{cfg.max_agents}_{cfg.min_nodes_per_agent}_{cfg.max_nodes}"
    path = run_dir / f"val_insertion_{cfg.val_seed}_{cfg.val_size}_{sizes}.json"
    cached = json.loads(path.read_text()) if path.is_file() else None
    if isinstance(cached, list) and len(cached) == len(val):
        return np.asarray(cached)
    ins = reference(val)  # none yet, or written for another validation set size
    if ins is None:
        log.warning("validation ratio to the reference unavailable")
    else:
        path.write_text(json.dumps(ins.tolist()))
    return ins


class Validator:
    """Greedy decoding on the fixed validation set: writes a curve row, keeps ``best.pt``."""

    def __init__(
        self,
        cfg: TrainConfig,
        run_dir: Path,
        device: str,
        curve: CurveWriter,
        on_validate: Callable[[dict[str, Any]], None] | None,
        bar: Any,
        reference: Reference | None = None,
    ) -> None:
        self.cfg, self.device, self.curve, self.on_validate, self.bar = cfg, device, curve, on_validate, bar
        self.t0 = time.perf_counter()  # the run's clock; train() resets it once set-up is done
        self.val = validation_set(cfg)
        self.ins = reference_rewards(cfg, self.val, run_dir, reference)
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
