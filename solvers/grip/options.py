"""GRIP's named choices and the parameters of ``method="grip"``, in one light module (no torch, no numba at
import) that the runtime, the trainer, the rollouts and the ``train`` command line all read.

A new GRIP option is one field of :class:`GripParams` (documented on the field), its check in
``__post_init__`` if a type is not enough, and the code that reads it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from mssbcr.exceptions import InvalidParameterError
from mssbcr.params import check_bool, check_int, make_params

if TYPE_CHECKING:
    from .rollout import RolloutConfig

#: Stage III pruning scores (Algorithm 1): the intended rule (default), the paper's printed one, a ratio rule.
PRUNING_RULES = ("intended", "printed", "ratio")
#: Training objectives: the paper's S-sample REINFORCE, or self-imitation of the best candidate (extension).
OBJECTIVES = ("reinforce", "self_imitation")
#: Where training runs: CUDA when present (``auto``), or the named device.
DEVICES = ("auto", "cpu", "cuda")
#: How a ``feedback`` model's teacher-forced commitments are drawn (``TrainConfig.imitation_commit``).
COMMIT_RULES = ("uniform", "mixed")
#: Where policy-gradient steps draw their instances (``TrainConfig.rl_instances``): fresh ``uniform`` ones,
#: or the instances of the label files (every kind and size the labels hold).
RL_INSTANCES = ("uniform", "labels")
#: The REINFORCE baseline of each sample (``TrainConfig.baseline``): the mean reward of the instance's ``S``
#: samples (the paper's shared baseline), or the reward of the instance's greedy decoding (self-critical).
BASELINES = ("shared", "greedy")

#: ``stages=``: which of Stage I-II (learned assignment) and Stage IV (reinsertion) run (Stage III always does).
STAGES = {
    "full": (True, True),
    "s1s2s3": (True, False),
    "s3s4": (False, True),
    "s3": (False, False),
}
#: ``base_assignment=``: the assignment without Stage I-II.
BASE_ASSIGNMENTS = ("random", "nearest", "none")
#: Starting solutions of search mode (``start=``).
START_SOLUTIONS = ("grip", "insertion")
#: GRIP v2's polish (kicks per tour): one pass's default, and what search mode scores its first candidate with.
V2_POLISH = 10
#: ``empty_start`` runs at most at this many nodes.
EMPTY_START_MAX_NODES = 500


def resolve_device(device: str) -> str:
    """``"auto"`` as ``"cuda"`` when torch sees a GPU, else ``"cpu"``; ``"cuda"`` without one is an error."""
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise InvalidParameterError("device must be 'cpu' or 'auto' on a machine without CUDA, got 'cuda'")
    return device


@dataclass(frozen=True)
class GripParams:
    """Parameters of ``method="grip"`` (the module docstring of :mod:`solvers.grip.inference` describes the
    two configurations, GRIP v2 and ``faithful=True``, and how time is spent)."""

    checkpoint: str | None = None
    """Another checkpoint file (weights-only load); ``None``: the shipped weights; ``"shipped:NAME"``: another
    file shipped in ``solvers/grip/weights/`` (:func:`solvers.grip.checkpoint.shipped_names`)."""
    stages: str = "full"
    """``"full"`` (I-IV), ``"s1s2s3"`` (no reinsertion), ``"s3s4"`` and ``"s3"`` (no learned assignment: the
    assignment is ``base_assignment``), for the ablation of the paper's Table 3."""
    pruning: str = "ratio"
    """Stage III's pruning score: ``"intended"``, ``"printed"`` or ``"ratio"`` (:mod:`solvers.grip.rollout`)."""
    alpha: float = 0.7
    """The trade-off of the ``"intended"`` and ``"printed"`` pruning scores."""
    reoptimize: bool = True
    """Extension: 2-opt + or-opt after every pruning removal and reinsertion."""
    polish: int = V2_POLISH
    """Extension: kicks of the iterated local search on every tour (before pruning, after it and after
    Stage IV, which then runs again on the length freed); 0: off."""
    exchange: bool = True
    """Extension: Stage V after Stage IV (relocate, swap and 1-for-k moves that bring unvisited nodes in)."""
    empty_start: bool = True
    """Extension: also run Stages III-V from empty tours and keep the better candidate (ties: the learned one;
    ``stats["empty_start_won"]``), at N <= :data:`EMPTY_START_MAX_NODES`."""
    samples: int = 0
    """K sampled assignments in addition to the greedy one, the best kept (ties: the greedy one); sampling
    uses a torch generator seeded from ``seed``."""
    rescore: int = 0
    """Extension: re-run the ``rescore`` best candidates with ``reoptimize`` on and keep the better."""
    augment: bool = False
    """Greedy decoding on the eight symmetries of the unit square (features only; routing uses the true
    distances), the best kept."""
    refine_top: int = 0
    """Extension: the ``refine`` local search on the ``refine_top`` best distinct candidates (a stage of the
    ``grip`` pipeline, ``solvers/compose/grip.py``); 0: off."""
    base_assignment: str = "random"
    """The assignment without Stage I-II: ``"random"`` (uniform, seeded), ``"nearest"`` (nearest start depot)
    or ``"none"`` (every node unassigned: with ``"s3s4"``, Stage IV alone from empty tours)."""
    device: str = "cpu"
    """Where the network runs: ``"cpu"``, ``"cuda"`` or ``"auto"``."""
    threads: int | None = None
    """Torch's intra-op threads while the network runs (restored afterwards); ``None``: torch's setting."""
    search: bool = False
    """Extension: search mode (needs a ``time_limit``, which it spends whole): GRIP's decodings, ``refine`` on
    the best few, then PyVRP from the best (:mod:`solvers.grip.search`, ``solvers/compose/grip.py``); the
    sampling options then default to :data:`SEARCH_DEFAULTS`."""
    start: str = "grip"
    """Search mode's start: ``"grip"``, or ``"insertion"`` (the ablation of the learned start)."""
    rounds: int | None = None
    """Decoding rounds of a ``feedback`` checkpoint; ``None``: the checkpoint's own, or one round per 20 nodes
    when that is more (:func:`solvers.grip.policy.default_rounds`); ignored by faithful checkpoints."""
    unassigned_bias: float = -1.0
    """Extension: added to a ``feedback`` checkpoint's "leave unassigned" logit while decoding (negative
    commits more nodes to agents); 0: the policy as trained."""
    faithful: bool = False
    """The paper's model and pipeline: sets :data:`FAITHFUL_DEFAULTS` (explicit keywords win)."""
    cell_agents: int = 3
    """City scale (instances above :data:`mssbcr.instance.DENSE_LIMIT` locations): agents per cell of the
    decomposition GRIP runs on (``solvers/compose/cells.py``); ignored on smaller instances."""
    city_iterations: int | None = None
    """City scale: ``city``'s ruin-and-recreate iterations from the cells' merged answer; ``None``: ``N // 2``
    (``solvers.compose.cells.ONE_PASS_ITERATIONS``) outside search mode, until the deadline in it; ignored on
    smaller instances."""
    workers: int | None = None
    """City scale: processes solving the cells side by side (forked from this one, so nothing is imported or
    compiled again); ``None``: the cores this process may use, or 1 inside a worker process (a batch's, a Dask
    worker) or while other non-daemon threads run; the answer does not depend on it. Ignored on smaller instances."""

    def __post_init__(self) -> None:
        if isinstance(self.checkpoint, os.PathLike):
            object.__setattr__(self, "checkpoint", os.fspath(self.checkpoint))
        if self.checkpoint is not None and not isinstance(self.checkpoint, str):
            raise InvalidParameterError(
                f"checkpoint must be a file path, 'shipped:NAME' or None, got {self.checkpoint!r}"
            )
        if not isinstance(self.stages, str) or self.stages not in STAGES:
            raise InvalidParameterError(f"stages must be one of {', '.join(map(repr, STAGES))}, got {self.stages!r}")
        if self.base_assignment not in BASE_ASSIGNMENTS:
            raise InvalidParameterError(
                f"base_assignment must be one of {', '.join(map(repr, BASE_ASSIGNMENTS))}, got {self.base_assignment!r}"
            )
        for name in ("samples", "rescore", "refine_top"):
            check_int(name, getattr(self, name), 0, 2**63 - 1)  # torch takes counts as int64
        check_bool("augment", self.augment)
        check_bool("empty_start", self.empty_start)
        if self.device not in DEVICES:
            raise InvalidParameterError(f"device must be 'cpu', 'cuda' or 'auto', got {self.device!r}")
        check_int("threads", self.threads, 1, 4096, none=True)
        check_bool("faithful", self.faithful)
        check_int("rounds", self.rounds, 1, 1000, none=True)
        check_int("cell_agents", self.cell_agents, 1, 10_000)
        check_int("city_iterations", self.city_iterations, 0, 2**63 - 1, none=True)
        check_int("workers", self.workers, 1, 4096, none=True)
        b = self.unassigned_bias
        if isinstance(b, bool) or not isinstance(b, int | float) or not math.isfinite(b):
            raise InvalidParameterError(f"unassigned_bias must be a finite number, got {b!r}")
        check_bool("search", self.search)
        if not isinstance(self.start, str) or self.start not in START_SOLUTIONS:
            raise InvalidParameterError(
                f"start must be one of {', '.join(map(repr, START_SOLUTIONS))}, got {self.start!r}"
            )
        if self.start != "grip" and not self.search:
            raise InvalidParameterError(f"start={self.start!r} is a search-mode option: pass search=True with it")
        _ = self.rollout  # validates alpha, pruning, reoptimize, polish, exchange

    @property
    def rollout(self) -> RolloutConfig:
        """The Stage III-V configuration of these parameters."""
        from .rollout import RolloutConfig

        reinsert = STAGES[self.stages][1]
        return RolloutConfig.of(self, reinsert=reinsert, exchange=self.exchange if reinsert else False)

    def empty_start_for(self, num_nodes: int) -> bool:
        """Whether a decoding at ``num_nodes`` nodes also scores the empty start (see ``empty_start``)."""
        return self.empty_start and STAGES[self.stages][1] and num_nodes <= EMPTY_START_MAX_NODES

    @property
    def learned(self) -> bool:
        """Whether Stage I-II (the policy) gives the assignment."""
        return STAGES[self.stages][0]

    @classmethod
    def from_kwargs(cls, **params: Any) -> GripParams:
        """The validated parameters of a call; ``faithful`` and ``search`` defaults first, explicit keywords win."""
        if params.get("faithful") is True:
            params = {**FAITHFUL_DEFAULTS, **params}
        if params.get("search") is True:
            params = {**SEARCH_DEFAULTS, **params}
        return make_params(cls, "grip", params)


#: What ``faithful=True`` sets (explicit keywords win): the paper's model and pipeline.
FAITHFUL_DEFAULTS: dict[str, Any] = {
    "checkpoint": "shipped:grip_faithful",
    "reoptimize": False,
    "pruning": "intended",
    "polish": 0,
    "exchange": False,
    "empty_start": False,
    "unassigned_bias": 0.0,
}

#: What ``search=True`` sets unless the call names the keyword itself.
SEARCH_DEFAULTS: dict[str, Any] = {
    "augment": True,
    "samples": 64,
    "rescore": 4,
    "refine_top": 3,
    "threads": 1,
    "reoptimize": False,  # many candidates: plain rollouts, the best few re-scored with re-optimised tours
    "polish": 0,  # ... and polished ones (the first candidate is scored as one pass scores it)
    "exchange": False,
}
