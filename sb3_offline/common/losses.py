"""Losses as pure functions of tensors, each tested alone against its formula (the formulas: docs/modules/<algorithm>.md)."""

from __future__ import annotations

import math

import torch as th

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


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


def conservative_penalty(
    q_ood: th.Tensor,
    log_density: th.Tensor,
    q_data: th.Tensor,
    temperature: float = 1.0,
    clip_min: float = -math.inf,
    clip_max: float = math.inf,
) -> th.Tensor:
    """CQL's conservative term per critic (Kumar et al., 2020, with importance sampling as in the authors' code).

    ``L_con = mean_B [T logsumexp_k ((Q(s, a_k) - log rho(a_k)) / T) - Q(s, a_data)]``

    :param q_ood: Q values at the sampled actions, all at the batch's states: [N, K, B] (N critics, K actions).
    :param log_density: ``log rho(a_k)`` of each sampled action under its proposal, broadcastable to [N, K, B].
    :param q_data: Q values at the dataset actions, [N, B].
    :param clip_min: each row's difference is clipped to ``[clip_min, clip_max]`` before the mean (the references'
        ``cql_clip_diff_min`` / ``cql_clip_diff_max``; no clipping by default).
    :returns: [N], one term per critic.
    """
    soft_max = temperature * th.logsumexp((q_ood - log_density) / temperature, dim=1)
    diff = soft_max - q_data
    if clip_min > -math.inf or clip_max < math.inf:
        diff = diff.clamp(clip_min, clip_max)
    return diff.mean(dim=-1)


def afu_upsilon(values: th.Tensor, advantages: th.Tensor, target: th.Tensor, rho: float) -> th.Tensor:
    """AFU's Upsilon: ``V_i(s)`` in value; its gradient scaled by ``1 - rho`` where ``I_i = 1[V_i + A_i < y]``.

    ``Upsilon_i = (1 - rho I_i) V_i + rho I_i sg(V_i)`` (the official code's indicator, with the target ``y``).
    """
    indicator = (values + advantages < target).detach().to(values.dtype)
    return values - rho * indicator * (values - values.detach())


def afu_z_loss(upsilon: th.Tensor, advantages: th.Tensor, target: th.Tensor) -> th.Tensor:
    """AFU's value-advantage loss ``mean Z(Upsilon - y, A)``, ``Z(x, A) = (x + A)^2`` if ``x >= 0`` else ``x^2 + A^2``.

    The branch is chosen without gradient. Nothing here assumes ``A <= 0``.
    """
    x = upsilon - target
    above = (x >= 0).detach()
    return th.where(above, (x + advantages).square(), x.square() + advantages.square()).mean()


def normalized_bc_loss(q_pi: th.Tensor, actions_pi: th.Tensor, actions: th.Tensor, coef: float,
                       replicas: int = 1) -> th.Tensor:  # fmt: skip
    """A behaviour-cloning term for an actor that maximises Q, scaled like TD3+BC (Fujimoto & Gu, 2021):
    ``coef * sg(mean_B |Q(s, a~)|) * mean_{B, |A|} (a~ - a)^2`` (the squared error averaged over the batch and the
    action dimensions, as TD3+BC's ``mse_loss``). ``coef`` is TD3+BC's ``1 / alpha`` (their alpha 2.5 is ``coef`` 0.4):
    the actor's ``-mean Q`` and this term then weigh the same whatever the scale of the returns.

    ``replicas``: the batch holds that many replicas' rows (seeds side by side), each with its own scale; the result
    is the mean of their terms."""
    if replicas == 1:
        return coef * q_pi.detach().abs().mean() * (actions_pi - actions).square().mean()
    scale = q_pi.detach().abs().reshape(replicas, -1).mean(dim=1)
    return coef * (scale * (actions_pi - actions).square().reshape(replicas, -1).mean(dim=1)).mean()


def q_normalized_actor_loss(q_pi: th.Tensor, actions_pi: th.Tensor, actions: th.Tensor, q_weight: float,
                            bc_weight: float, bc_sum_dims: bool = False, replicas: int = 1,
                            normalize: bool = True) -> th.Tensor:  # fmt: skip
    """An actor that maximises Q, with Q's scale divided out, held near the data by a squared error:
    ``-q_weight * mean_B Q(s, a~) / sg(mean_B |Q(s, a~)|) + bc_weight * mean_B err`` with
    ``err = mean_{|A|} (a~ - a)^2`` (or its sum over the action dimensions with ``bc_sum_dims``).

    TD3+BC (Fujimoto & Gu, 2021): ``q_weight = alpha`` (2.5), ``bc_weight = 1``, the mean over dimensions (their
    ``mse_loss``). ReBRAC (Tarasov et al., 2023): ``q_weight = 1``, ``bc_weight = beta_actor``, the sum over dimensions.

    ``replicas``: the batch holds that many replicas' rows (seeds side by side), each with its own Q scale; the
    result is the mean of their losses. ``normalize=False``: Q's scale is not divided out (ReBRAC's
    ``normalize_q: false``)."""
    error = (actions_pi - actions).square()
    error = error.sum(dim=-1) if bc_sum_dims else error.mean(dim=-1)
    q = q_pi.reshape(replicas, -1)
    scale = q.detach().abs().mean(dim=1, keepdim=True) if normalize else th.ones_like(q[:, :1])
    losses = -q_weight * (q / scale).mean(dim=1) + bc_weight * error.reshape(replicas, -1).mean(dim=1)
    return losses.mean()


def gaussian_log_prob(actions: th.Tensor, mean: th.Tensor, log_std: th.Tensor) -> th.Tensor:
    """``log N(actions; mean, exp(log_std)^2)`` of a diagonal Gaussian, summed over the action dimensions: [B, 1]."""
    z = (actions - mean) * th.exp(-log_std)
    return (-0.5 * z.square() - log_std - _HALF_LOG_2PI).sum(dim=-1, keepdim=True)


def afu_beta_projection(
    grad_q: th.Tensor, actions: th.Tensor, mu: th.Tensor, q_values: th.Tensor, min_values: th.Tensor
) -> th.Tensor:
    """AFU-beta's correction of the actor's ``grad_a Q(s, a~)`` ``[B, |A|]``: where it points away from ``mu(s)``
    (``<grad, mu - a~> < 0``) and ``Q(s, a~) < min_i V_i(s)``, its component along ``mu - a~`` is removed; elsewhere
    it is returned unchanged. All inputs are values (no gradient flows through this)."""
    direction = mu - actions
    dot = (grad_q * direction).sum(dim=-1, keepdim=True)
    mask = (dot < 0) & (q_values < min_values)
    along = dot / direction.square().sum(dim=-1, keepdim=True).clamp_min(1e-12) * direction
    return th.where(mask, grad_q - along, grad_q)
