"""``mssbcr train``: the GRIP training subcommand (loaded through the ``mssbcr.commands`` entry point).

Example (the paper's configuration, CPU, one thread)::

    mssbcr train --run-dir runs/grip --steps 20000 --lr 5e-5
    mssbcr train --run-dir runs/grip --resume runs/grip/last.pt --steps 40000
"""

from __future__ import annotations

import argparse
import logging
from typing import Any

from .options import BASELINES, COMMIT_RULES, DEVICES, OBJECTIVES, PRUNING_RULES, RL_INSTANCES

log = logging.getLogger(__name__)


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``train`` subparser; its ``func(args) -> int`` runs :func:`solvers.grip.trainer.train`."""
    p = subparsers.add_parser(
        "train",
        help="train the GRIP policy (S-sample REINFORCE on the uniform generator)",
        description="Train GRIP. Defaults are the paper's (S=12, lr=5e-5, alpha=0.7, M in [5,10], N in [5M,100]).",
    )
    p.add_argument("--run-dir", default="runs/grip", help="output folder (args.json, curve.csv, *.pt)")
    p.add_argument("--config", help="JSON file of training config fields (command-line flags override it)")
    p.add_argument("--resume", help="checkpoint to resume from (model, optimizer and step)")
    p.add_argument("--steps", type=int)
    p.add_argument("--batch-size", type=int)
    p.add_argument("--samples", type=int, help="S, assignments sampled per instance")
    p.add_argument("--lr", type=float)
    p.add_argument("--alpha", type=float, help="pruning trade-off")
    p.add_argument("--pruning", choices=PRUNING_RULES)
    p.add_argument("--reoptimize", action="store_true", default=None, help="extension: re-improve tours")
    p.add_argument(
        "--no-reinsert",
        action="store_false",
        dest="reinsert",
        default=None,
        help="extension: train on the Stage III reward (validation still runs stages III-IV)",
    )
    p.add_argument("--polish", type=int, help="extension: kicks of the tours' iterated local search in rollouts")
    p.add_argument(
        "--baseline",
        choices=BASELINES,
        help="REINFORCE baseline: the S samples' mean (paper) or the greedy decoding's reward (self-critical)",
    )
    p.add_argument(
        "--imitation-data",
        nargs="+",
        help="extension: teacher label files (python -m solvers.grip.imitation) for a supervised warm start",
    )
    p.add_argument("--imitation-steps", type=int, help="supervised steps before REINFORCE (needs --imitation-data)")
    p.add_argument("--imitation-lr", type=float, help="Adam learning rate of the supervised steps")
    p.add_argument(
        "--imitation-visited-only",
        action="store_true",
        default=None,
        help="fit only the nodes the teacher visits (label rows need 'visited')",
    )
    p.add_argument(
        "--imitation-lr-final",
        type=float,
        help="decay the supervised learning rate geometrically to this value at --imitation-steps",
    )
    p.add_argument(
        "--imitation-tokens",
        type=int,
        help="batch instances of similar size, about this many nodes per batch (0: --batch-size uniform draws)",
    )
    p.add_argument(
        "--imitation-commit",
        choices=COMMIT_RULES,
        help="feedback models: teacher-forced commitments uniform, or half of them grown from the depots",
    )
    p.add_argument(
        "--init-weights",
        help="initialise the parameters that fit from this checkpoint (path or shipped:NAME) before step 0",
    )
    p.add_argument(
        "--objective",
        choices=OBJECTIVES,
        help="reinforce (paper) or self_imitation (extension: fit the best of greedy + S samples)",
    )
    p.add_argument(
        "--rl-instances",
        choices=RL_INSTANCES,
        help="policy-gradient steps on fresh uniform instances, or on the label files' instances",
    )
    p.add_argument(
        "--imitation-mix",
        type=float,
        help="add this multiple of a labelled batch's supervised loss to every policy-gradient step",
    )
    p.add_argument("--seed", type=int)
    p.add_argument("--device", choices=DEVICES)
    p.add_argument("--threads", type=int, help="torch CPU threads")
    p.add_argument("--val-size", type=int)
    p.add_argument("--val-every", type=int)
    p.add_argument("--checkpoint-every", type=float, dest="checkpoint_every_s", help="seconds")
    p.add_argument("--time-limit", type=float, dest="time_limit_s", help="stop after this many seconds")
    p.add_argument("--embed-dim", type=int)
    p.add_argument("--layers", type=int)
    p.add_argument("--heads", type=int)
    p.add_argument("--ff-hidden", type=int)
    p.add_argument("--c1", type=float)
    p.add_argument("--beta", type=float)
    p.add_argument("--unassigned", action="store_true", default=None, help="extension: leave-unassigned column")
    p.add_argument("--edge-bias", action="store_true", default=None, help="extension: node-agent geometry in eq. 16")
    p.add_argument(
        "--feedback",
        action="store_true",
        default=None,
        help="extension (GRIP v2): decode in rounds with each agent's committed nodes fed back (needs --unassigned)",
    )
    p.add_argument("--rounds", type=int, help="decoding rounds of a --feedback model")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_train)
    return p


_TRAIN_FIELDS = (
    "steps",
    "batch_size",
    "samples",
    "lr",
    "alpha",
    "pruning",
    "reoptimize",
    "reinsert",
    "polish",
    "baseline",
    "seed",
    "device",
    "threads",
    "val_size",
    "val_every",
    "checkpoint_every_s",
    "time_limit_s",
    "imitation_data",
    "imitation_steps",
    "imitation_lr",
    "imitation_visited_only",
    "imitation_lr_final",
    "imitation_tokens",
    "init_weights",
    "imitation_commit",
    "objective",
    "rl_instances",
    "imitation_mix",
)
_MODEL_FIELDS = (
    "embed_dim", "layers", "heads", "ff_hidden", "c1", "beta", "unassigned", "edge_bias", "feedback", "rounds"
)


def config_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~solvers.grip.trainer.TrainConfig` of the parsed arguments."""
    from mssbcr.exceptions import FormatError
    from mssbcr.io import _load_json

    from .policy import ModelConfig
    from .trainer import TrainConfig

    base: dict[str, Any] = {}
    if args.config:
        base = _load_json(args.config)  # FormatError naming the file: missing, not JSON, NaN, too deep, ...
        if not isinstance(base, dict):
            raise FormatError(f"{args.config}: expected a JSON object of training config fields, got "
                              f"{type(base).__name__}")
        base.pop("resolved_device", None)
        if not isinstance(base.get("model", {}), dict):
            raise FormatError(f"{args.config}: field 'model' must be an object of model config fields, got "
                              f"{type(base['model']).__name__}")
    for name in _TRAIN_FIELDS:
        v = getattr(args, name, None)
        if v is not None:
            base[name] = v
    model = dict(ModelConfig().to_dict(), **base.get("model", {}))
    for name in _MODEL_FIELDS:
        v = getattr(args, name, None)
        if v is not None:
            model[name] = v
    base["model"] = model
    return TrainConfig.from_dict(base)


#: The sentence ``mssbcr train`` gives when PyTorch cannot be imported (exit code 2, like a usage error).
NEEDS_TORCH = "mssbcr train needs PyTorch, which is not installed; install it with pip install 'mssbcr[grip]'"


def _require_torch() -> None:
    from mssbcr.cli import UsageError

    try:
        import torch  # noqa: F401
    except ImportError as exc:  # not installed, or a broken install (a missing shared library)
        detail = "" if isinstance(exc, ModuleNotFoundError) and exc.name == "torch" else f" ({exc})"
        raise UsageError(NEEDS_TORCH + detail) from None


def run_train(args: argparse.Namespace) -> int:
    _require_torch()  # before the trainer's own imports, which would raise ModuleNotFoundError
    from .trainer import train

    cfg = config_from_args(args)
    res = train(cfg, args.run_dir, resume=args.resume, progress=not args.no_progress)
    log.info("best validation reward %.4f after %d steps", res["best_val_reward"], res["steps"])
    print(
        f"best validation reward {res['best_val_reward']:.4f} after {res['steps']} steps; "
        f"best checkpoint {res['best_path']}; network {res['net_s']:.1f}s, rollouts {res['rollout_s']:.1f}s"
    )
    return 0
