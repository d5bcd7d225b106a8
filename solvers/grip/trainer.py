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

from mssbcr._atomic import atomic_write_text
from mssbcr.exceptions import InvalidParameterError
from mssbcr.params import check_bool, check_choice, check_int, check_positive, make_params

from .baseline import SharedBaseline
from .checkpoint import load_checkpoint, save_checkpoint
from .options import BASELINES, COMMIT_RULES, DEVICES, OBJECTIVES, RL_INSTANCES, resolve_device
from .policy import GripPolicy, ModelConfig
from .rollout import RolloutConfig
from .steps import commitments, imitation_indices, imitation_lr_at, imitation_step, reinforce_step, set_lr
from .validation import (
    CURVE_FIELDS,
    CurveWriter,
    Reference,
    TrainState,
    Validator,
    greedy_rewards,
    sample_instances,
    validation_set,
)

log = logging.getLogger(__name__)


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
        if (
            isinstance(self.imitation_mix, bool)
            or not isinstance(self.imitation_mix, int | float)
            or not (math.isfinite(self.imitation_mix) and self.imitation_mix >= 0)
        ):
            raise InvalidParameterError(f"imitation_mix must be a finite number >= 0, got {self.imitation_mix!r}")
        if (self.imitation_mix or self.rl_instances == "labels") and not self.imitation_data:
            raise InvalidParameterError("imitation_mix > 0 and rl_instances='labels' need imitation_data (label files)")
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
        return RolloutConfig.of(self, reinsert=self.reinsert)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["imitation_data"] = list(self.imitation_data)
        d["model"] = self.model.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        return make_params(cls, "train", d, what="training config")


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
        set_lr(opt, cfg.lr)
    return model, opt, int(blob["step"])


def _labels(cfg: TrainConfig, start_step: int) -> tuple | None:
    """The label files' ``(instances, labels, rewards, sizes, order by size)`` when the run uses them."""
    if not (cfg.imitation_steps > start_step or cfg.imitation_mix or cfg.rl_instances == "labels"):
        return None
    from .imitation import load_labels

    imit = load_labels(cfg.imitation_data, visited_only=cfg.imitation_visited_only)
    sizes = np.asarray([inst.num_nodes for inst in imit[0]])
    log.info("imitation warm start: %d labelled instances", len(imit[0]))
    return (*imit, sizes, np.argsort(sizes, kind="stable"))


def _steps(
    cfg: TrainConfig,
    model: Any,
    opt: Any,
    state: TrainState,
    imit: tuple | None,
    device: str,
    validate: Validator,
    checkpoint: Callable[[], None],
    bar: Any,
) -> None:
    """The training loop: steps until ``cfg.steps`` or ``cfg.time_limit_s``, validating and checkpointing."""
    t0 = last_ckpt = validate.t0 = time.perf_counter()
    baseline = SharedBaseline()
    if state.step == 0:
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


def train(
    cfg: TrainConfig,
    run_dir: str | Path,
    *,
    resume: str | Path | None = None,
    progress: bool = True,
    on_validate: Callable[[dict[str, Any]], None] | None = None,
    reference: Reference | None = None,
) -> dict[str, Any]:
    """Run training; returns ``{"best_val_reward", "steps", "curve": [rows], "best_path", "last_path"}``.

    ``resume``: a checkpoint written by this function (model, optimizer and step are restored; ``cfg`` must
    have the same model configuration). ``reference``: the validation set's reference rewards for the curve's
    ``val_ratio_insertion`` (``mssbcr train`` passes ``solvers.compose.grip.insertion_rewards``; ``None``: NaN).
    """
    from .inference import torch_threads

    with torch_threads(cfg.threads):  # restored after: training leaves the caller's torch setting alone
        return _train(cfg, run_dir, resume, progress, on_validate, reference)


def _train(
    cfg: TrainConfig,
    run_dir: str | Path,
    resume: str | Path | None,
    progress: bool,
    on_validate: Callable[[dict[str, Any]], None] | None,
    reference: Reference | None,
) -> dict[str, Any]:
    """:func:`train`'s body, under ``cfg.threads`` torch threads."""
    device = resolve_device(cfg.device)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "args.json", json.dumps({**cfg.to_dict(), "resolved_device": device}, indent=2))
    model, opt, start_step = _model_and_optimizer(cfg, device, resume)
    state = TrainState(step=start_step)
    best_path, last_path = run_dir / "best.pt", run_dir / "last.pt"
    if resume is not None and best_path.is_file():
        state.best = float(load_checkpoint(best_path).get("metrics", {}).get("val_reward", -math.inf))
    imit = _labels(cfg, start_step)
    curve = CurveWriter(run_dir / "curve.csv", append=resume is not None)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=start_step, desc="grip train", dynamic_ncols=True)

    def checkpoint() -> None:
        save_checkpoint(last_path, model, step=state.step, train_config=cfg.to_dict(), optimizer=opt)

    try:
        validate = Validator(cfg, run_dir, device, curve, on_validate, bar, reference)  # the reference rewards
        _steps(cfg, model, opt, state, imit, device, validate, checkpoint, bar)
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


__all__ = [
    "CURVE_FIELDS",
    "TrainConfig",
    "commitments",
    "greedy_rewards",
    "imitation_indices",
    "imitation_lr_at",
    "init_from",
    "resolve_device",
    "sample_instances",
    "train",
    "validation_set",
]
