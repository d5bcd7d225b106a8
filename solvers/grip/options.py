"""GRIP's named choices, in one light module (no torch, no numba) that the trainer, the rollouts and the
``train`` command line all read."""

from __future__ import annotations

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
