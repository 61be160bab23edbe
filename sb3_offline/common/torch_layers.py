"""Network building blocks: an ensemble of linear layers as one batched matmul, and an observation normalizer."""

from __future__ import annotations

import math

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class EnsembleLinear(nn.Module):
    """``n`` independent linear layers held as one weight [n, in, out] and bias [n, 1, out].

    Each member is initialised exactly as ``nn.Linear(in_features, out_features)`` would be: weight and bias
    uniform in ``±1/sqrt(in_features)`` (kaiming-uniform with a = sqrt(5), fan_in of one member).

    Input [B, in] (the same batch for every member) or [n, B, in]; output [n, B, out].
    """

    def __init__(self, n: int, in_features: int, out_features: int):
        super().__init__()
        self.n, self.in_features, self.out_features = n, in_features, out_features
        self.weight = nn.Parameter(th.empty(n, in_features, out_features))
        self.bias = nn.Parameter(th.empty(n, 1, out_features))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        bound = 1.0 / math.sqrt(self.in_features)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: th.Tensor) -> th.Tensor:
        if x.dim() == 2:
            # A shared input: one GEMM against all members' weights side by side.
            w = self.weight.permute(1, 0, 2).reshape(self.in_features, self.n * self.out_features)
            out = (x @ w).view(x.shape[0], self.n, self.out_features).transpose(0, 1)
            return out + self.bias
        return th.baddbmm(self.bias, x, self.weight)

    def extra_repr(self) -> str:
        return f"n={self.n}, in_features={self.in_features}, out_features={self.out_features}"


def _activation(activation_fn: type[nn.Module]) -> nn.Module:
    """The activation, in place where its backward reads its output rather than its input (a linear layer's backward
    does not need its own output): one allocation fewer per hidden activation."""
    return activation_fn(inplace=True) if activation_fn in (nn.ReLU, nn.ELU) else activation_fn()


class EnsembleLayerNorm(nn.Module):
    """``n`` independent LayerNorms over the last dimension, each with its own scale (1) and shift (0): input
    [n, B, dim] (member ``k`` on ``x[k]``); :meth:`member_forward` runs one member on [rows, dim]."""

    def __init__(self, n: int, dim: int, eps: float = 1e-5):
        super().__init__()
        self.n, self.dim, self.eps = n, dim, eps
        self.weight = nn.Parameter(th.ones(n, dim))
        self.bias = nn.Parameter(th.zeros(n, dim))

    def forward(self, x: th.Tensor) -> th.Tensor:
        return th.nn.functional.layer_norm(x, (self.dim,), eps=self.eps) * self.weight[:, None] + self.bias[:, None]

    def member_forward(self, j: int, x: th.Tensor) -> th.Tensor:
        return th.nn.functional.layer_norm(x, (self.dim,), self.weight[j], self.bias[j], self.eps)

    def extra_repr(self) -> str:
        return f"n={self.n}, dim={self.dim}, eps={self.eps}"


class EnsembleMLP(nn.Sequential):
    """``n`` MLPs ``in -> net_arch -> out`` as a stack of :class:`EnsembleLinear`; output [n, B, out].

    ``layer_norm``: a LayerNorm (each member its own, epsilon ``layer_norm_eps``) after each hidden activation, as
    ReBRAC's critic has."""

    def __init__(self, n: int, in_features: int, out_features: int, net_arch: list[int], activation_fn: type[nn.Module],
                 layer_norm: bool = False, layer_norm_eps: float = 1e-5):  # fmt: skip
        layers: list[nn.Module] = []
        sizes = [in_features, *net_arch]
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            layers += [EnsembleLinear(n, fan_in, fan_out), _activation(activation_fn)]
            if layer_norm:
                layers.append(EnsembleLayerNorm(n, fan_out, layer_norm_eps))
        layers.append(EnsembleLinear(n, sizes[-1], out_features))
        super().__init__(*layers)
        self.n = n

    def forward(self, x: th.Tensor) -> th.Tensor:
        batch = getattr(self, "replica_batch", None)  # seeds side by side (sb3_offline.common.replica_layers)
        if batch is None:
            return super().forward(x)
        # The rows reordered replica by replica once (when they come in several blocks: n sampled actions per
        # state), then every layer on [members x replicas, rows of one replica, features] with no view in between
        # (an in-place activation on a view's output would make autograd copy it back whole), one view out.
        k, rows = self.replicas, x.shape[-2]
        blocks = rows // (k * batch)
        if blocks > 1:
            x = replica_major(x, k, batch)
        x = (x.expand(self.n, *x.shape) if x.dim() == 2 else x).reshape(self.n * k, rows // k, x.shape[-1])
        for layer in self:
            # a ReplicaEnsembleLinear (every member of every replica on its own rows), else an activation or a norm
            x = layer.members_forward(x) if hasattr(layer, "members_forward") else layer(x)
        x = x.view(self.n, rows, x.shape[-1])
        return replica_major(x, k, batch, back=True) if blocks > 1 else x

    def weights_forward(self, j: int, x: th.Tensor) -> th.Tensor:
        """The network of the layers' ``j``-th weights alone on rows ``x`` [rows, in] -> [rows, out]: member ``j`` of an
        ordinary ensemble, or one replica's member of a stacked one (:class:`~.replica_layers.ReplicaEnsembleLinear`,
        index ``member * K + replica``)."""
        for layer in self:
            weight = getattr(layer, "weight", None)
            if isinstance(layer, EnsembleLayerNorm):
                x = layer.member_forward(j, x)
            else:
                x = th.addmm(layer.bias[j], x, weight[j]) if weight is not None and weight.dim() == 3 else layer(x)
        return x

    def member_forward(self, j: int, x: th.Tensor) -> th.Tensor:
        """Member ``j`` alone on its own rows ``x`` [rows, in] -> [rows, out] (same weights, no other member computed)."""
        for layer in self:
            if isinstance(layer, EnsembleLinear):
                x = th.addmm(layer.bias[j], x, layer.weight[j])
            else:  # an activation, or a layer with replicas side by side (its own member_forward)
                x = layer.member_forward(j, x) if hasattr(layer, "member_forward") else layer(x)
        return x


def replica_major(x: th.Tensor, replicas: int, batch: int, back: bool = False) -> th.Tensor:
    """Rows (dimension -2) in blocks ``[blocks, K, B]`` reordered replica by replica, ``[K, blocks, B]`` (``back``:
    the other way), so that a network can run every layer on each replica's rows as one contiguous group and copy
    its input and output once, instead of every layer's."""
    *lead, rows, features = x.shape
    blocks = rows // (replicas * batch)
    shape = (blocks, replicas) if not back else (replicas, blocks)
    return x.reshape(*lead, *shape, batch, features).transpose(-4, -3).reshape(*lead, rows, features)


class NormalizedFlattenExtractor(BaseFeaturesExtractor):
    """Flattens observations and applies ``(obs - mean) / std``; identity until statistics are set.

    The statistics are buffers of the policy, so they are saved with the model and applied in ``predict()``:
    a loaded model acts correctly in a bare env, and online data is normalized the same way as the dataset.
    """

    def __init__(self, observation_space: spaces.Space):
        dim = get_flattened_obs_dim(observation_space)
        super().__init__(observation_space, dim)
        self.register_buffer("obs_mean", th.zeros(dim))
        self.register_buffer("obs_std", th.ones(dim))

    def set_statistics(self, mean: np.ndarray, std: np.ndarray) -> None:
        self.obs_mean.copy_(th.as_tensor(mean, dtype=th.float32).flatten())
        self.obs_std.copy_(th.as_tensor(std, dtype=th.float32).flatten())

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return (observations.flatten(1) - self.obs_mean) / self.obs_std
