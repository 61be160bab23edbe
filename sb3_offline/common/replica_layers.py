"""Seeds as an axis: the pieces that let one update train ``K`` independent replicas of a model at once.

A batch of ``K`` replicas is folded into the rows: rows ``k * B .. (k + 1) * B - 1`` of every batch tensor belong to
replica ``k``, and a tensor of several such blocks (``n`` sampled actions per state, flattened to ``n * K * B``
rows) repeats that order block by block: row ``r`` belongs to replica ``(r // B) % K``. Each network's weights get a
replica axis (:class:`ReplicaLinear` for ``nn.Linear``, :class:`ReplicaEnsembleLinear` for
:class:`~sb3_offline.common.torch_layers.EnsembleLinear`), so a row only ever meets its own replica's weights, and a
per-replica scalar (a temperature, a learned log-std) reaches its rows through :func:`per_row`. A loss that is a mean
over the rows of the folded batch is the mean of the replicas' own losses; the update multiplies it by ``K`` before
the backward (``OfflineAlgorithm.replicas``), so each replica's gradient is the one its own run would have, and
nothing couples them: every optimizer here (Adam) is elementwise.

Each replica draws from its own random streams (:class:`ReplicaGenerators`): replica ``k``'s rows of any draw are
what its generator would have drawn alone, in the same order, so a batched replica follows its one-seed run.
With ``K = 1`` none of this is used: the models and their update are the ordinary ones.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
from torch import nn

from sb3_offline.common.torch_layers import EnsembleLinear


class ReplicaGenerators:
    """``K`` torch generators, one per replica: a draw of ``[..., K * B, d]`` values is the concatenation, along the
    rows (dimension -2), of each generator's own ``[..., B, d]`` draw."""

    def __init__(self, generators: Sequence[th.Generator]):
        self.generators = list(generators)

    def __len__(self) -> int:
        return len(self.generators)

    @property
    def device(self) -> th.device:
        return self.generators[0].device

    def _split(self, shape: Sequence[int]) -> tuple[int, ...]:
        shape = tuple(shape)
        if len(shape) < 2 or shape[-2] % len(self):
            raise ValueError(f"a draw of shape {shape} does not split into {len(self)} replicas' rows (dimension -2)")
        return (*shape[:-2], shape[-2] // len(self), shape[-1])

    def randn(self, shape: Sequence[int], **kwargs) -> th.Tensor:
        part = self._split(shape)
        return th.cat([th.randn(part, generator=g, **kwargs) for g in self.generators], dim=-2)

    def rand(self, shape: Sequence[int], **kwargs) -> th.Tensor:
        part = self._split(shape)
        return th.cat([th.rand(part, generator=g, **kwargs) for g in self.generators], dim=-2)


def randn(shape: Sequence[int], generator: th.Generator | ReplicaGenerators | None, **kwargs) -> th.Tensor:
    """``torch.randn`` from one generator, or each replica's rows from its own (:class:`ReplicaGenerators`)."""
    if isinstance(generator, ReplicaGenerators):
        return generator.randn(shape, **kwargs)
    return th.randn(tuple(shape), generator=generator, **kwargs)


def rand(shape: Sequence[int], generator: th.Generator | ReplicaGenerators | None, **kwargs) -> th.Tensor:
    """``torch.rand`` from one generator, or each replica's rows from its own (:class:`ReplicaGenerators`)."""
    if isinstance(generator, ReplicaGenerators):
        return generator.rand(shape, **kwargs)
    return th.rand(tuple(shape), generator=generator, **kwargs)


def per_row(value: th.Tensor, rows: int, replicas: int) -> th.Tensor:
    """A per-replica value ``[K, *shape]`` repeated for each replica's rows: ``[rows, *shape]`` (a scalar per replica
    as ``[rows, 1]``). With one replica the value is returned as it is, to broadcast as before."""
    if replicas == 1:
        return value
    if value.shape[0] != replicas or rows % replicas:
        raise ValueError(f"a per-replica value of shape {tuple(value.shape)} for {rows} rows of {replicas} replicas")
    shape = value.shape[1:] or (1,)
    value = value.reshape(replicas, 1, *shape)
    return value.expand(replicas, rows // replicas, *shape).reshape(rows, *shape)


def clip_grad_norm_per_replica(params: Sequence[th.Tensor], max_norm: float, replicas: int,
                                members: dict[int, int]) -> th.Tensor:  # fmt: skip
    """``torch.nn.utils.clip_grad_norm_`` for each replica on its own: each replica's gradients (its slice of every
    stacked parameter) scaled by ``min(1, max_norm / (norm_k + 1e-6))``, ``norm_k`` the L2 norm of its own slices.
    ``members``: the ensemble members ``n`` of a :class:`ReplicaEnsembleLinear` parameter (by ``id``; its replica is
    the second axis of ``[n, K, ...]``); every other parameter has the replica axis first. Returns the ``K`` norms."""
    grads = [(p.grad.view(members.get(id(p), 1), replicas, -1)) for p in params if p.grad is not None]
    if not grads:
        return th.zeros(replicas)
    norms = th.stack([g.square().sum(dim=(0, 2)) for g in grads]).sum(dim=0).sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(1, replicas, 1))
    return norms


def _per_replica(x: th.Tensor, weight: th.Tensor, bias: th.Tensor, batch: int | None) -> th.Tensor:
    """Rows ``[..., rows, in]`` (replica ``(r // batch) % K`` for row ``r``) through weights ``[K, in, out]``."""
    *lead, rows, features = x.shape
    k, out_features = weight.shape[0], weight.shape[2]
    b = batch or rows // k
    if not lead and rows == k * b:  # [K * B, in] -> [K, B, in]: views only
        return th.baddbmm(bias, x.view(k, b, features), weight).view(rows, out_features)
    blocks = x.reshape(-1, k, b, features).transpose(0, 1)  # [K, blocks, B, in]
    out = th.baddbmm(bias, blocks.reshape(k, -1, features), weight)
    return out.view(k, -1, b, out_features).transpose(0, 1).reshape(*lead, rows, out_features)


class ReplicaLinear(nn.Module):
    """``K`` independent ``nn.Linear(in, out)`` layers as one weight ``[K, in, out]`` and bias ``[K, 1, out]``; an
    input ``[..., rows, in]`` gives ``[..., rows, out]``, each replica's rows (blocks of ``replica_batch``, see the
    module's docstring) through its own layer."""

    replica_batch: int | None = None  # B, the rows of one replica in a block (None: one block of K * B rows)

    def __init__(self, replicas: int, in_features: int, out_features: int):
        super().__init__()
        self.replicas, self.in_features, self.out_features = replicas, in_features, out_features
        self.weight = nn.Parameter(th.empty(replicas, in_features, out_features))
        self.bias = nn.Parameter(th.empty(replicas, 1, out_features))

    @classmethod
    def stack(cls, layers: Sequence[nn.Linear]) -> ReplicaLinear:
        """The layers' weights side by side (each ``nn.Linear``'s ``[out, in]`` weight transposed)."""
        first = layers[0]
        out = cls(len(layers), first.in_features, first.out_features).to(first.weight.device)
        with th.no_grad():
            out.weight.copy_(th.stack([layer.weight.t() for layer in layers]))
            out.bias.copy_(th.stack([layer.bias for layer in layers]).unsqueeze(1))
        return out

    def unstack_into(self, k: int, layer: nn.Linear) -> None:
        with th.no_grad():
            layer.weight.copy_(self.weight[k].t())
            layer.bias.copy_(self.bias[k, 0])

    def forward(self, x: th.Tensor) -> th.Tensor:
        return _per_replica(x, self.weight, self.bias, self.replica_batch)

    def extra_repr(self) -> str:
        return f"replicas={self.replicas}, in_features={self.in_features}, out_features={self.out_features}"


class ReplicaEnsembleLinear(nn.Module):
    """``K`` replicas of an :class:`EnsembleLinear` of ``n`` members: weight ``[n * K, in, out]``, member-major
    (member ``j`` of replica ``k`` at ``j * K + k``), so an input ``[n, K * B, in]`` is ``[n * K, B, in]`` without a
    copy. Input ``[rows, in]`` (shared by the members) or ``[n, rows, in]``; output ``[n, rows, out]``."""

    replica_batch: int | None = None

    def __init__(self, replicas: int, n: int, in_features: int, out_features: int):
        super().__init__()
        self.replicas, self.n, self.in_features, self.out_features = replicas, n, in_features, out_features
        self.weight = nn.Parameter(th.empty(n * replicas, in_features, out_features))
        self.bias = nn.Parameter(th.empty(n * replicas, 1, out_features))

    @classmethod
    def stack(cls, layers: Sequence[EnsembleLinear]) -> ReplicaEnsembleLinear:
        first = layers[0]
        out = cls(len(layers), first.n, first.in_features, first.out_features).to(first.weight.device)
        with th.no_grad():
            out.weight.copy_(th.stack([layer.weight for layer in layers], dim=1).flatten(0, 1))
            out.bias.copy_(th.stack([layer.bias for layer in layers], dim=1).flatten(0, 1))
        return out

    def unstack_into(self, k: int, layer: EnsembleLinear) -> None:
        with th.no_grad():
            layer.weight.copy_(self.weight.view(self.n, self.replicas, *self.weight.shape[1:])[:, k])
            layer.bias.copy_(self.bias.view(self.n, self.replicas, *self.bias.shape[1:])[:, k])

    def forward(self, x: th.Tensor) -> th.Tensor:
        if x.dim() == 2:
            x = x.expand(self.n, *x.shape)
        n, rows, features = x.shape
        k, b = self.replicas, self.replica_batch or rows // self.replicas
        if rows == k * b:  # [n, K * B, in] is [n * K, B, in]
            return th.baddbmm(self.bias, x.reshape(n * k, b, features), self.weight).view(n, rows, self.out_features)
        members = x.reshape(n, -1, k, b, features).transpose(1, 2).reshape(n * k, -1, features)  # [n K, blocks B, in]
        out = th.baddbmm(self.bias, members, self.weight).view(n, k, -1, b, self.out_features)
        return out.transpose(1, 2).reshape(n, rows, self.out_features)

    def members_forward(self, x: th.Tensor) -> th.Tensor:
        """Every (member, replica) on its own rows: ``[n * K, rows, in]`` -> ``[n * K, rows, out]`` (the layout
        ``EnsembleMLP`` runs its stacked layers in)."""
        return th.baddbmm(self.bias, x, self.weight)

    def member_forward(self, j: int, x: th.Tensor) -> th.Tensor:
        """Member ``j`` of every replica on rows ``x`` ``[rows, in]`` (as ``EnsembleLinear``'s member ``j`` alone)."""
        k = self.replicas
        return _per_replica(x, self.weight[j * k : (j + 1) * k], self.bias[j * k : (j + 1) * k], self.replica_batch)

    def extra_repr(self) -> str:
        return f"replicas={self.replicas}, n={self.n}, in_features={self.in_features}, out_features={self.out_features}"
