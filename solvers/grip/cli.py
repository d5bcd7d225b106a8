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


#: The plain flags of ``mssbcr train``: ``(flag, type, help)`` (``None`` help: the field speaks for itself).
_FLAGS: tuple[tuple[str, type, str | None], ...] = (
    ("--steps", int, None),
    ("--batch-size", int, None),
    ("--samples", int, "S, assignments sampled per instance"),
    ("--lr", float, None),
    ("--alpha", float, "pruning trade-off"),
    ("--polish", int, "extension: kicks of the tours' iterated local search in rollouts"),
    ("--imitation-steps", int, "supervised steps before REINFORCE (needs --imitation-data)"),
    ("--imitation-lr", float, "Adam learning rate of the supervised steps"),
    (
        "--imitation-lr-final",
        float,
        "decay the supervised learning rate geometrically to this value at --imitation-steps",
    ),
    (
        "--imitation-tokens",
        int,
        "batch instances of similar size, about this many nodes per batch (0: --batch-size uniform draws)",
    ),
    (
        "--init-weights",
        str,
        "initialise the parameters that fit from this checkpoint (path or shipped:NAME) before step 0",
    ),
    ("--imitation-mix", float, "add this multiple of a labelled batch's supervised loss to every policy-gradient step"),
    ("--seed", int, None),
    ("--threads", int, "torch CPU threads"),
    ("--val-size", int, None),
    ("--val-every", int, None),
    ("--embed-dim", int, None),
    ("--layers", int, None),
    ("--heads", int, None),
    ("--ff-hidden", int, None),
    ("--c1", float, None),
    ("--beta", float, None),
    ("--rounds", int, "decoding rounds of a --feedback model"),
)
#: The choice flags: ``(flag, choices, help)``.
_CHOICES: tuple[tuple[str, tuple[str, ...], str | None], ...] = (
    ("--pruning", PRUNING_RULES, None),
    (
        "--baseline",
        BASELINES,
        "REINFORCE baseline: the S samples' mean (paper) or the greedy decoding's reward (self-critical)",
    ),
    (
        "--imitation-commit",
        COMMIT_RULES,
        "feedback models: teacher-forced commitments uniform, or half of them grown from the depots",
    ),
    ("--objective", OBJECTIVES, "reinforce (paper) or self_imitation (extension: fit the best of greedy + S samples)"),
    (
        "--rl-instances",
        RL_INSTANCES,
        "policy-gradient steps on fresh uniform instances, or on the label files' instances",
    ),
    ("--device", DEVICES, None),
)
#: The switches (``store_true``, unset: the config's value): ``(flag, help)``.
_SWITCHES: tuple[tuple[str, str], ...] = (
    ("--reoptimize", "extension: re-improve tours"),
    ("--imitation-visited-only", "fit only the nodes the teacher visits (label rows need 'visited')"),
    ("--unassigned", "extension: leave-unassigned column"),
    ("--edge-bias", "extension: node-agent geometry in eq. 16"),
    (
        "--feedback",
        "extension (GRIP v2): decode in rounds with each agent's committed nodes fed back (needs --unassigned)",
    ),
)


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
    for flag, kind, text in _FLAGS:
        p.add_argument(flag, type=kind, help=text)
    for flag, choices, text in _CHOICES:
        p.add_argument(flag, choices=choices, help=text)
    for flag, text in _SWITCHES:
        p.add_argument(flag, action="store_true", default=None, help=text)
    p.add_argument(
        "--no-reinsert",
        action="store_false",
        dest="reinsert",
        default=None,
        help="extension: train on the Stage III reward (validation still runs stages III-IV)",
    )
    p.add_argument(
        "--imitation-data",
        nargs="+",
        help="extension: teacher label files (python -m solvers.grip.imitation) for a supervised warm start",
    )
    p.add_argument("--checkpoint-every", type=float, dest="checkpoint_every_s", help="seconds")
    p.add_argument("--time-limit", type=float, dest="time_limit_s", help="stop after this many seconds")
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
    "embed_dim",
    "layers",
    "heads",
    "ff_hidden",
    "c1",
    "beta",
    "unassigned",
    "edge_bias",
    "feedback",
    "rounds",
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
            raise FormatError(
                f"{args.config}: expected a JSON object of training config fields, got {type(base).__name__}"
            )
        base.pop("resolved_device", None)
        if not isinstance(base.get("model", {}), dict):
            raise FormatError(
                f"{args.config}: field 'model' must be an object of model config fields, got "
                f"{type(base['model']).__name__}"
            )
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
    from solvers.compose.grip import insertion_rewards  # the validation's reference method, composed there

    from .trainer import train

    cfg = config_from_args(args)
    res = train(cfg, args.run_dir, resume=args.resume, progress=not args.no_progress, reference=insertion_rewards)
    log.info("best validation reward %.4f after %d steps", res["best_val_reward"], res["steps"])
    print(
        f"best validation reward {res['best_val_reward']:.4f} after {res['steps']} steps; "
        f"best checkpoint {res['best_path']}; network {res['net_s']:.1f}s, rollouts {res['rollout_s']:.1f}s"
    )
    return 0
