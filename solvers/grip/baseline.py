"""The S-sample shared baseline of GRIP's REINFORCE (eq. 20-22).

For each instance ``g`` the policy draws ``S`` complete assignments ``pi_s``; each is scored by stages III-IV,
``Psi(pi_s | g)``. The baseline of a sample is the mean score of the ``S`` samples of the *same* instance, so
the advantage ``A_s = Psi_s - mean_k Psi_k`` (eq. 20) needs no critic network and no rollout of a frozen
policy (as in POMO's shared baseline).
"""

from __future__ import annotations

import torch


class SharedBaseline:
    """``advantage(rewards (B, S)) -> (B, S)``: reward minus the per-instance mean over its ``S`` samples.

    ``loss(rewards (B, S), logp (B, S)) -> scalar``: ``-mean_{b,s} A_{b,s} * log P(pi_s | g_b)``, eq. (21)
    averaged over the batch and the samples (the sum over ``s`` in eq. (21) differs by the constant
    ``S``, which Adam's scale invariance makes immaterial). Advantages carry no gradient.

    ``reference (B, 1)``, when given, replaces the mean as each instance's baseline (the self-critical
    extension, ``TrainConfig.baseline="greedy"``: the reward of the instance's greedy decoding).
    """

    def advantage(self, rewards: torch.Tensor, reference: torch.Tensor | None = None) -> torch.Tensor:
        if rewards.dim() != 2:
            raise ValueError(f"rewards must be (B, S), got shape {tuple(rewards.shape)}")
        return rewards - (rewards.mean(dim=1, keepdim=True) if reference is None else reference)

    def loss(self, rewards: torch.Tensor, logp: torch.Tensor, reference: torch.Tensor | None = None) -> torch.Tensor:
        adv = self.advantage(rewards, reference).detach()
        return -(adv * logp).mean()
