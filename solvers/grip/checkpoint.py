"""Checkpoints: save, weights-only load, and a per-process cache of loaded policies.

A checkpoint is a ``torch.save`` of a plain dict (tensors, numbers, strings, lists, dicts only, so that
``torch.load(..., weights_only=True)`` can read it without unpickling arbitrary objects)::

    {"format": "mssbcr-grip/1", "model_config": {...}, "train_config": {...}, "step": int,
     "state_dict": {...}, "optimizer": {...} (optional), "metrics": {...} (optional)}

The configuration that made a checkpoint is also written as ``args.json`` beside it (by the trainer).
"""

from __future__ import annotations

import pickle
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mssbcr._atomic import atomic_writer
from mssbcr.exceptions import FormatError, InvalidParameterError

if TYPE_CHECKING:  # torch is imported only where a torch policy is built (the numpy forward needs none)
    from .numpy_forward import NumpyPolicy
    from .policy import GripPolicy

#: ``load_policy(..., device=NUMPY)``: the numpy forward of :mod:`solvers.grip.numpy_forward` (no torch).
NUMPY = "numpy"

FORMAT = "mssbcr-grip/1"

#: The weights shipped inside the package (``checkpoint=None``).
SHIPPED = Path(__file__).resolve().parent / "weights" / "grip.pt"

#: Prefix of a shipped checkpoint named instead of given by path: ``checkpoint="shipped:grip_edge"`` is
#: ``weights/grip_edge.pt`` (or ``weights/ablation/grip_edge.pt``) inside the package.
SHIPPED_PREFIX = "shipped:"


def shipped_names() -> list[str]:
    """The names ``shipped:NAME`` accepts (every ``.pt`` in ``weights/`` and ``weights/ablation/``)."""
    root = SHIPPED.parent
    return sorted({p.stem for p in [*root.glob("*.pt"), *root.glob("ablation/*.pt")]})


def resolve_checkpoint(path: str | Path | None) -> Path:
    """The file of ``checkpoint=``: ``None`` = the shipped ``grip.pt``; ``"shipped:NAME"`` = a shipped file by
    name; anything else = a path."""
    if path is None:
        return SHIPPED
    if isinstance(path, str) and path.startswith(SHIPPED_PREFIX):
        name = path[len(SHIPPED_PREFIX) :]
        if name and "/" not in name:
            for cand in (SHIPPED.parent / f"{name}.pt", SHIPPED.parent / "ablation" / f"{name}.pt"):
                if cand.is_file():
                    return cand
        raise InvalidParameterError(
            f"checkpoint {path!r} names no shipped weights; choose from "
            f"{', '.join(SHIPPED_PREFIX + n for n in shipped_names())}"
        )
    return Path(path)


_CACHE: dict[tuple[str, str], Any] = {}
_LOCK = threading.Lock()


def save_checkpoint(
    path: str | Path,
    model: GripPolicy,
    *,
    step: int = 0,
    train_config: dict[str, Any] | None = None,
    optimizer: Any = None,
    metrics: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint atomically (:mod:`mssbcr._atomic`: temp file, fsync, rename); returns its path."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    blob: dict[str, Any] = {
        "format": FORMAT,
        "model_config": model.config.to_dict(),
        "train_config": dict(train_config or {}),
        "step": int(step),
        "state_dict": state,
        "metrics": dict(metrics or {}),
    }
    if optimizer is not None:
        blob["optimizer"] = optimizer.state_dict()
    with atomic_writer(path, "wb") as fh:
        torch.save(blob, fh)
    return path


def load_checkpoint(path: str | Path, device: str = "cpu") -> dict[str, Any]:
    """Read a checkpoint dict with ``weights_only=True``; :class:`FormatError` if it is not one of ours."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise InvalidParameterError(f"checkpoint must be an existing file, got {str(path)!r}")
    try:
        blob = torch.load(path, map_location=device, weights_only=True)
    except (RuntimeError, OSError, EOFError, ValueError, pickle.UnpicklingError) as exc:  # unreadable file
        # torch's own message runs to a paragraph about weights_only; its first line is the cause
        text = " ".join(str(exc).split())
        first = text.split(". ")[0].rstrip(".") if text else type(exc).__name__
        raise FormatError(f"checkpoint {str(path)!r} is not a readable GRIP checkpoint ({first[:160]})") from exc
    return check_format(path, blob)


def check_format(path: Path, blob: Any) -> dict[str, Any]:
    """``blob`` if it is a checkpoint dict of :data:`FORMAT`, else :class:`FormatError` naming ``path``."""
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise FormatError(f"checkpoint {str(path)!r} must have format {FORMAT!r}, got {got!r}")
    return blob


def policy_from_checkpoint(blob: dict[str, Any], device: str = "cpu") -> GripPolicy:
    """A :class:`GripPolicy` in eval mode with the checkpoint's configuration and weights."""
    from .policy import GripPolicy, ModelConfig

    model = GripPolicy(ModelConfig.from_dict(blob["model_config"]))
    model.load_state_dict(blob["state_dict"])
    model.to(device)
    model.eval()
    return model


def load_policy(path: str | Path | None = None, device: str = "cpu") -> GripPolicy | NumpyPolicy:
    """The policy of ``path`` (``None`` = the shipped weights, ``"shipped:NAME"`` = other shipped weights, see
    :func:`resolve_checkpoint`), loaded once per process and device; ``device=NUMPY`` gives the
    :class:`~solvers.grip.numpy_forward.NumpyPolicy` of the same weights, read without torch.

    The cache is keyed by the resolved path and the device; a Dask worker solving many instances reads
    the file once. Treat the returned model as read-only (it is shared).
    """
    p = resolve_checkpoint(path)
    if path is None and not p.is_file():
        raise InvalidParameterError(
            f"no shipped GRIP weights at {str(p)!r}; pass checkpoint= or train with `mssbcr train`"
        )
    key = (str(p.resolve()), str(device))
    with _LOCK:
        model = _CACHE.get(key)
        if model is None:
            if device == NUMPY:
                from .numpy_forward import NumpyPolicy, read_checkpoint

                model = NumpyPolicy.of(read_checkpoint(p))
            else:
                model = policy_from_checkpoint(load_checkpoint(p, device), device)
            _CACHE[key] = model
    return model


def clear_cache() -> None:
    """Forget every loaded policy (tests; after overwriting a checkpoint file)."""
    with _LOCK:
        _CACHE.clear()
