"""GRIP's named choices, in one light module (no torch, no numba) that the trainer, the rollouts and the
``train`` command line all read."""

from __future__ import annotations

#: Stage III pruning scores (Algorithm 1): the intended rule (default), the paper's printed one, a ratio rule.
PRUNING_RULES = ("intended", "printed", "ratio")
#: Training objectives: the paper's S-sample REINFORCE, or self-imitation of the best candidate (extension).
OBJECTIVES = ("reinforce", "self_imitation")
#: Where training runs: CUDA when present (``auto``), or the named device.
DEVICES = ("auto", "cpu", "cuda")
