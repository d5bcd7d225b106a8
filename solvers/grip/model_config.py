"""The architecture of a GRIP policy (:class:`ModelConfig`, saved in every checkpoint) and its default
decoding rounds: light (no torch), so that the numpy forward (:mod:`solvers.grip.numpy_forward`) and the
checkpoint reader need no torch. :mod:`solvers.grip.policy` re-exports both."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from mssbcr.exceptions import InvalidParameterError
from mssbcr.params import check_bool, check_int, check_positive, make_params


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of :class:`GripPolicy` (saved in every checkpoint).

    - ``embed_dim`` d, ``heads`` K, ``layers`` L of the encoder; ``ff_hidden``: 0 = the single linear FC of
      eq. (14) (faithful), > 0 = a two-layer ReLU MLP of that width (extension).
    - ``c1``: the tanh clipping constant C1 of eq. (16).
    - ``beta``: the potential scale of eq. (5), ``phi = beta * r``.
    - ``unassigned``: add a "leave unassigned" column to the softmax (extension; off = faithful).
    - ``edge_bias``: extension (off = faithful) -- add a learned function of the node-agent geometry inside
      the tanh of eq. (16): ``u_ij = C1 tanh(h_i . f_j + g(z_ij))`` with ``z_ij = [d(s_j, i) / B_j,
      d(i, e_j) / B_j, (d(s_j, i) + d(i, e_j)) / B_j, B_j]`` (normalised coordinates, ratios capped at 10,
      ``B_j`` floored at 0.01) and ``g`` a 4-32-1 ReLU MLP. The faithful head can only express proximity
      through dot products of embeddings; ``z`` gives it reachability under the budget directly.
    - ``feedback``: extension (GRIP v2; off = faithful) -- the assignment is decoded in ``rounds`` rounds
      instead of independently per node. Each round the head sees what earlier rounds committed: per agent
      the mean embedding of its committed nodes, their count and an estimate of their tour length against
      the budget; per node-agent pair the distance to the nearest committed node of that agent (or its
      depots) over the budget (see :class:`FeedbackHead`). The most confident nodes are committed first, so a
      region that went to one agent pulls its neighbours with it and a full agent stops taking nodes.
      Needs ``unassigned`` (the "leave unassigned" column is how a node stays out of every full agent).
    - ``rounds``: the number of decoding rounds of a ``feedback`` model (ignored otherwise).
    """

    embed_dim: int = 128
    heads: int = 8
    layers: int = 3
    ff_hidden: int = 0
    c1: float = 10.0
    beta: float = 1.0
    unassigned: bool = False
    edge_bias: bool = False
    feedback: bool = False
    rounds: int = 6

    def __post_init__(self) -> None:
        for name in ("embed_dim", "heads", "layers"):
            check_int(name, getattr(self, name), 1)
        if self.embed_dim % self.heads:
            raise InvalidParameterError(f"embed_dim must be divisible by heads ({self.heads}), got {self.embed_dim}")
        check_int("ff_hidden", self.ff_hidden, 0)
        for name in ("c1", "beta"):
            check_positive(name, getattr(self, name))
        for name in ("unassigned", "edge_bias", "feedback"):
            check_bool(name, getattr(self, name))
        check_int("rounds", self.rounds, 1, 1000)
        if self.feedback and not self.unassigned:
            raise InvalidParameterError("feedback=True needs unassigned=True (the column a node stays out by)")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelConfig:
        return make_params(cls, "grip", d, what="model config")


#: A ``feedback`` model decodes an instance of ``N`` nodes in ``max(model rounds, ceil(N / ROUND_NODES))``
#: rounds unless told otherwise: a round commits about ``N / R`` nodes before the agents' states are fed back,
#: and on large instances the checkpoint's 12 rounds commit too many at once. On uniform seeds 7000+
#: (``benchmarks/results/grip_settings_sweep.md``, 25 instances per size) one pass at ⟨20,1000⟩ is 1.044 x
#: ``insertion`` with 12 rounds and 1.065 with these 50 (1.065 with 64), at ⟨10,500⟩ 1.073 with 12 and 1.081
#: with these 25; 50 rounds keep the one pass at ⟨20,1000⟩ within half a second. Training decodes in the
#: checkpoint's rounds.
ROUND_NODES = 20


def default_rounds(model_rounds: int, num_nodes: int) -> int:
    """Decoding rounds of a ``feedback`` model with ``model_rounds`` on an instance of ``num_nodes`` nodes."""
    return max(int(model_rounds), math.ceil(num_nodes / ROUND_NODES))
