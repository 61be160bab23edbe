"""Losses as pure functions of tensors, each tested alone against its formula (see ALGORITHMS.md)."""

from __future__ import annotations

import torch as th


def expectile_loss(diff: th.Tensor, expectile: float) -> th.Tensor:
    """IQL's asymmetric L2: ``mean |tau - 1(u < 0)| * u^2`` with ``u = diff`` (Kostrikov et al., 2021, eq. 5)."""
    weight = th.where(diff < 0, 1.0 - expectile, expectile)
    return (weight * diff.square()).mean()


def awr_weights(advantages: th.Tensor, beta: float, max_weight: float = 100.0, nonpositive: bool = False) -> th.Tensor:
    """Advantage-weighted regression weights ``min(exp(beta * A), max_weight)``, without gradient.

    ``nonpositive=True`` is the seed study's variant ``exp(beta * min(0, A))`` (weights at most 1).
    """
    advantages = advantages.detach()
    if nonpositive:
        advantages = advantages.clamp(max=0.0)
    return th.exp(beta * advantages).clamp(max=max_weight)


def ensemble_diversity_loss(action_grads: th.Tensor, eps: float = 1e-10) -> th.Tensor:
    """EDAC's diversity term (An et al., 2021, eq. 5) from the per-member action gradients ``[N, B, |A|]``.

    ``g_j = grad_a Q_j(s, a)`` at the dataset actions, ``g^_j = g_j / (||g_j|| + eps)``;
    ``L_div = mean_B sum_{i != j} <g^_i, g^_j> / (N - 1)``.
    """
    n = action_grads.shape[0]
    unit = action_grads / (action_grads.norm(dim=-1, keepdim=True) + eps)
    per_sample = unit.transpose(0, 1)  # [B, N, A]
    gram = per_sample @ per_sample.transpose(1, 2)  # [B, N, N]
    off_diagonal = gram.sum(dim=(1, 2)) - gram.diagonal(dim1=1, dim2=2).sum(dim=1)
    return off_diagonal.mean() / (n - 1)


def conservative_penalty(q_ood: th.Tensor, log_density: th.Tensor, q_data: th.Tensor, temperature: float = 1.0) -> th.Tensor:
    """CQL's conservative term per critic (Kumar et al., 2020, with importance sampling as in the authors' code).

    ``L_con = mean_B [T logsumexp_k ((Q(s, a_k) - log rho(a_k)) / T) - Q(s, a_data)]``

    :param q_ood: Q values at the sampled actions, all at the batch's states: [N, K, B] (N critics, K actions).
    :param log_density: ``log rho(a_k)`` of each sampled action under its proposal, broadcastable to [N, K, B].
    :param q_data: Q values at the dataset actions, [N, B].
    :returns: [N], one term per critic.
    """
    soft_max = temperature * th.logsumexp((q_ood - log_density) / temperature, dim=1)
    return (soft_max - q_data).mean(dim=-1)
