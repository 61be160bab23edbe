"""Discrete CQL (Kumar et al. 2020): Double DQN on the data plus a conservative penalty, as d3rlpy's
``DiscreteCQL`` (read from its source; ../shared/research/DISCRETE.md): ``cql_alpha * mean_s[logsumexp_a Q(s, a) -
Q(s, a_data)]``, which pushes down the values of the actions the data does not take. ``cql_alpha`` defaults to 1.0
(d3rlpy; the CQL authors' Atari runs use 4.0 on 1 % of the DQN replay data, 1.0 on 10 %). The rest is
:class:`~sb3_offline.discrete.base.DiscreteQLearning`'s."""

from __future__ import annotations

from typing import Any

import torch as th

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.discrete.base import DiscreteCnnPolicy, DiscreteQLearning, DiscreteQPolicy


class DiscreteCQL(DiscreteQLearning):
    """Discrete-action CQL on SB3's DQN network.

    :param cql_alpha: weight of the conservative penalty (0: offline Double DQN).

    Other parameters: :class:`~sb3_offline.discrete.base.DiscreteQLearning`'s.
    """

    # "MultiInputPolicy" is the same MLP policy: dict observations (MiniGrid's) are flattened
    policy_aliases = {"MlpPolicy": DiscreteQPolicy, "MultiInputPolicy": DiscreteQPolicy,  # noqa: RUF012
                      "CnnPolicy": DiscreteCnnPolicy}  # fmt: skip

    def __init__(self, policy: Any, env: Any, *args: Any, cql_alpha: float = 1.0, **kwargs: Any):
        if cql_alpha < 0:
            raise ValueError(f"cql_alpha must be >= 0, not {cql_alpha}")
        self.cql_alpha = cql_alpha
        super().__init__(policy, env, *args, **kwargs)

    def losses(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        q_all = self.policy.q_net(data.observations)
        q_data = q_all.gather(1, data.actions.long())
        penalty = (th.logsumexp(q_all, dim=1, keepdim=True) - q_data).mean()
        td = th.nn.functional.smooth_l1_loss(q_data, self.td_target(data))
        return {"loss/td": td, "loss/cql": self.cql_alpha * penalty, "train/cql_penalty": penalty.detach(),
                "train/q": q_data.detach().mean()}  # fmt: skip


MlpPolicy = DiscreteQPolicy
