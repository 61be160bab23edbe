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
