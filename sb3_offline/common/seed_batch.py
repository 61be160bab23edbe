"""``SeedBatch``: ``K`` seeds of one algorithm and configuration, trained offline side by side by one update.

Each replica is first built as the ordinary model its seed gives (its own initial weights, its own replay-buffer
generators), so it starts exactly where a one-seed run starts. A *driver* then holds all ``K`` at once: its networks
are the replicas' networks stacked along a replica axis (:mod:`sb3_offline.common.replica_layers`), its optimizers
the same optimizers over the stacked parameters (Adam is elementwise, so each replica keeps its own moments), its
batches ``K`` batches side by side, each drawn by its replica's own generator, and it runs the algorithm's own
``_gradient_step``: the update is the one code path every model trains with, with the replica axis folded into the
rows. :meth:`SeedBatch.model` writes replica ``k``'s weights, optimizer state and counters back into its ordinary
model, which then saves, loads, predicts and trains on as the one-seed run would.

Nothing couples the replicas: losses are summed over them (``OfflineAlgorithm.replicas`` scales each batch mean by
``K``), per-replica scalars (temperatures, Lagrange multipliers, learned log-stds) are stacked and reach only their
rows, gradient norms are clipped replica by replica, and random draws come from each replica's own streams.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import torch as th
from stable_baselines3.common.type_aliases import MaybeCallback
from torch import nn

from sb3_offline.common.buffers import OfflineReplayBuffer, OfflineReplayBufferSamples
from sb3_offline.common.offline_algorithm import OfflineAlgorithm
from sb3_offline.common.replica_layers import ReplicaEnsembleLinear, ReplicaGenerators, ReplicaLinear
from sb3_offline.common.torch_layers import EnsembleLinear

# The model attributes that follow training and are copied back into each replica's model.
_COUNTERS = ("num_timesteps", "_total_timesteps", "_num_timesteps_at_start", "offline_steps_done", "_n_updates",
             "_current_progress_remaining", "_running_phase", "start_time")  # fmt: skip


class NotBatchable(ValueError):
    """Models that ``SeedBatch`` cannot stack (CNN policies, image observations): train them one by one."""


def _take(module: nn.Module | None, tensor: th.Tensor, k: int, name: str) -> th.Tensor:
    """Replica ``k``'s part of a stacked parameter (or of a tensor shaped like it: an optimizer moment), in the
    layout of the ordinary module's parameter ``name``."""
    if isinstance(module, ReplicaLinear):
        return tensor[k].t() if name == "weight" else tensor[k, 0]
    if isinstance(module, ReplicaEnsembleLinear):
        return tensor.view(module.n, module.replicas, *tensor.shape[1:])[:, k]
    return tensor[k]


def stack_modules(modules: Sequence[nn.Module], batch_size: int | None = None) -> nn.Module:
    """A copy of ``modules[0]`` whose ``nn.Linear`` and :class:`EnsembleLinear` layers hold all the modules' weights
    along a replica axis, and whose other parameters are stacked ``[K, ...]``; every submodule gets ``replicas = K``.
    Buffers (the observation statistics) must be equal in every module and are taken from the first.
    ``batch_size``: the rows of one replica in a block of a batch (see :mod:`.replica_layers`)."""
    k = len(modules)
    stacked = copy.deepcopy(modules[0])
    sources = [dict(m.named_modules()) for m in modules]
    for name, module in list(stacked.named_modules()):
        replicas = [source[name] for source in sources]
        for buffer_name, buffer in module.named_buffers(recurse=False):
            if any(not th.equal(buffer, r.get_buffer(buffer_name)) for r in replicas):
                raise ValueError(f"{name}.{buffer_name} differs between the replicas: they must share their data.")
        if isinstance(module, (nn.Linear, EnsembleLinear)):
            layer = (ReplicaLinear if isinstance(module, nn.Linear) else ReplicaEnsembleLinear).stack(replicas)
            parent_name, _, child = name.rpartition(".")
            setattr(stacked.get_submodule(parent_name) if parent_name else stacked, child, layer)
            continue
        if isinstance(module, (nn.modules.conv._ConvNd, nn.RNNBase, nn.modules.batchnorm._NormBase, nn.LayerNorm)):
            raise NotBatchable(f"{type(module).__name__} layers ({name}) cannot be stacked: batched seeds take MLP policies.")
        for param_name, param in list(module.named_parameters(recurse=False)):
            values = th.stack([r.get_parameter(param_name).detach() for r in replicas])
            setattr(module, param_name, nn.Parameter(values, requires_grad=param.requires_grad))
    for module in stacked.modules():
        module.replicas = k
        module.replica_batch = batch_size
    return stacked


def _optimizer_like(optimizer: th.optim.Optimizer, params: dict[int, th.Tensor]) -> th.optim.Optimizer:
    """A new optimizer of the same class, groups and settings over the stacked parameters (``params``: the stacked
    tensor of each original parameter's id)."""
    groups = [{**{k: v for k, v in g.items() if k != "params"}, "params": [params[id(p)] for p in g["params"]]}
              for g in optimizer.param_groups]  # fmt: skip
    return type(optimizer)(groups, **optimizer.defaults)


class ReplicaBuffer(OfflineReplayBuffer):
    """The replicas' replay buffers seen as one: a batch is each buffer's batch (drawn by its own generator, as
    :meth:`OfflineReplayBuffer.sample` draws it) side by side. ``generator`` gives each replica's noise its own
    stream (:class:`ReplicaGenerators`); anything else is the first buffer's (they hold the same data)."""

    def __init__(self, buffers: Sequence[OfflineReplayBuffer]):  # no buffer of its own: nothing of the base's to set up
        self.buffers = list(buffers)
        self.generator = ReplicaGenerators([b.generator for b in self.buffers])

    def __getattr__(self, name: str) -> Any:
        if name == "buffers":  # not set yet (copy, unpickling)
            raise AttributeError(name)
        return getattr(self.buffers[0], name)

    def sample(self, batch_size: int, env: Any = None) -> OfflineReplayBufferSamples:
        parts = [part for b in self.buffers for part in b._sample_parts(batch_size)[0]]
        return self.buffers[0].samples_from_rows(th.cat(parts))


class SeedBatch:
    """``K`` replicas of ``algorithm_class(policy, env, seed=s, **kwargs)``, one per seed, trained offline by one
    update (see the module's docstring).

    .. code-block:: python

        batch = SeedBatch(IQL, seeds=[0, 1, 2, 3, 4], dataset="sb3-offline/pendulum/medium-v0", offline_steps=10_000)
        batch.learn()
        models = batch.models()  # five IQL models, each as its one-seed run would have left it

    :param algorithm_class: any offline algorithm of the package (IQL, AFU, EDAC, SAC-N, CQL, Cal-QL, and the
        discrete DiscreteCQL, DiscreteQRCQL, DiscreteBCQ, DiscreteIQL).
    :param seeds: one seed per replica.
    :param policy: the policy, ``"MlpPolicy"`` (MLP networks: each layer gets a replica axis).
    :param env: optional (the offline phase needs none); the replicas share it for evaluation only.
    :param kwargs: the algorithm's own arguments, the same for every replica (``seed`` excluded).
    """

    def __init__(self, algorithm_class: type[OfflineAlgorithm], seeds: Sequence[int], policy: Any = "MlpPolicy",
                 env: Any = None, **kwargs: Any):  # fmt: skip
        if "seed" in kwargs:
            raise ValueError("SeedBatch takes seeds=[...], one per replica, not seed=")
        seeds = [int(s) for s in seeds]
        if len(seeds) < 1 or len(set(seeds)) != len(seeds):
            raise ValueError(f"seeds must be distinct, and at least one: {seeds}")
        self._setup([algorithm_class(policy, env, seed=s, **kwargs) for s in seeds])

    @classmethod
    def of_models(cls, models: Sequence[OfflineAlgorithm], resume: bool = False) -> SeedBatch:
        """A batch of models built already, one per seed, of one class and configuration: fresh (untrained), or with
        ``resume`` trained part way together and saved (a checkpoint of this batch's replicas, taken out with
        :meth:`model` at one step and loaded again): the batch goes on as if it never stopped, optimizer moments
        included."""
        batch = cls.__new__(cls)
        if len({type(m) for m in models}) != 1:
            raise ValueError("the models of a SeedBatch are of one class")
        if resume:
            if len({(m.num_timesteps, m.offline_steps_done) for m in models}) != 1:
                raise ValueError("SeedBatch.of_models(resume=True) takes replicas saved at one step")
        elif any(m.num_timesteps for m in models):
            raise ValueError("SeedBatch.of_models takes untrained models (resume=True: replicas of a batch saved part way)")
        batch._setup(list(models))
        if resume:
            batch._stack_optimizer_states()
        return batch

    def _setup(self, models: list[OfflineAlgorithm]) -> None:
        self.algorithm_class, self.seeds = type(models[0]), [m.seed for m in models]
        if len(set(self.seeds)) != len(self.seeds) or None in self.seeds:
            raise ValueError(f"the models of a SeedBatch have distinct seeds: {self.seeds}")
        self._models = models
        first = self._models[0]
        if first.online_steps:
            raise ValueError("SeedBatch trains the offline phase; online_steps must be 0 (train each model online after).")
        for model in self._models:
            if not isinstance(model.replay_buffer, OfflineReplayBuffer) or model.replay_buffer.n_offline == 0:
                raise ValueError("SeedBatch trains on a dataset: pass dataset=.")
            if model.replay_buffer.image_shape is not None:
                raise NotBatchable("SeedBatch takes flat observations (MLP policies), not images.")
        self._share_offline_rows()
        self.driver = self._make_driver()

    @property
    def replicas(self) -> int:
        return len(self._models)

    def _share_offline_rows(self) -> None:
        """One copy of the dataset's rows when every replica trains on the same ones (the same validation split)."""
        rows = self._models[0].replay_buffer.offline
        for model in self._models[1:]:
            if model.replay_buffer.offline.shape == rows.shape and th.equal(model.replay_buffer.offline, rows):
                model.replay_buffer.offline = rows

    def _tensor_variables(self, model: OfflineAlgorithm) -> list[str]:
        """The model's own per-replica tensors (learned temperatures, Lagrange multipliers): its saved torch variables
        that are floating tensors, the sampler state excluded."""
        names = model._get_torch_save_params()[1]
        return [n for n in names if n != "sampler_state" and isinstance(getattr(model, n, None), th.Tensor)
                and getattr(model, n).is_floating_point()]  # fmt: skip

    def _make_driver(self) -> OfflineAlgorithm:
        models, first = self._models, self._models[0]
        driver = copy.copy(first)
        driver.replicas = self.replicas
        driver.policy = stack_modules([m.policy for m in models], first.batch_size)
        # The ensemble parameters' members, for gradient clipping replica by replica (their replica axis is second).
        driver._replica_members = {id(p): module.n for module in driver.policy.modules()
                                   if isinstance(module, ReplicaEnsembleLinear) for p in module.parameters()}  # fmt: skip
        # Each original parameter (of the first replica) -> its stacked counterpart, for the optimizers.
        stacked = dict(driver.policy.named_parameters())
        params = {id(p): stacked[name] for name, p in first.policy.named_parameters()}
        self._variables = self._tensor_variables(first)
        for name in self._variables:
            value = th.stack([getattr(m, name).detach() for m in models])
            value.requires_grad_(getattr(first, name).requires_grad)
            setattr(driver, name, value)
            params[id(getattr(first, name))] = value
        # The optimizers: those held by the policy's modules, and the model's own (temperature, alpha').
        driver_modules = dict(driver.policy.named_modules())
        for name, module in first.policy.named_modules():
            if isinstance(getattr(module, "optimizer", None), th.optim.Optimizer):
                driver_modules[name].optimizer = _optimizer_like(module.optimizer, params)
        for attr, value in vars(first).items():
            if isinstance(value, th.optim.Optimizer):
                setattr(driver, attr, _optimizer_like(value, params))
        if hasattr(driver, "_create_aliases"):
            driver._create_aliases()
        driver.replay_buffer = ReplicaBuffer([m.replay_buffer for m in models])
        driver._step_fn = None
        driver._log_sums, driver._log_keys, driver._log_count = None, [], 0
        return driver

    def learn(self, total_timesteps: int | None = None, callback: MaybeCallback = None, progress_bar: bool = False,
              log_interval: int = 4, reset_num_timesteps: bool = True) -> SeedBatch:  # fmt: skip
        """The replicas' offline steps, all at once (``total_timesteps`` and ``reset_num_timesteps`` as in the
        algorithm's ``learn``). Callbacks see the driver: ``num_timesteps`` and the logger are the replicas' common
        ones; take a replica out with :meth:`model` to evaluate it."""
        self.driver.learn(total_timesteps, callback=callback, progress_bar=progress_bar, log_interval=log_interval,
                          reset_num_timesteps=reset_num_timesteps)  # fmt: skip
        return self

    def model(self, k: int) -> OfflineAlgorithm:
        """Replica ``k`` as an ordinary model of its class: the driver's weights, optimizer state, per-replica tensors
        and counters written into it (its replay-buffer generators are its own already)."""
        model, driver = self._models[k], self.driver
        stacked_modules = dict(driver.policy.named_modules())
        with th.no_grad():
            for name, param in model.policy.named_parameters():
                owner, _, leaf = name.rpartition(".")
                param.copy_(_take(stacked_modules[owner], driver.policy.get_parameter(name), k, leaf))
            for name in self._variables:
                getattr(model, name).copy_(getattr(driver, name)[k])
        self._copy_optimizer_states(k)
        for attr in _COUNTERS:
            if hasattr(driver, attr):
                setattr(model, attr, getattr(driver, attr))
        model.sampler_state = model._sampler_state()
        if not hasattr(model, "_logger") and hasattr(driver, "_logger"):  # callbacks on the replica log where it trained
            model._logger = driver._logger
        return model

    def models(self) -> list[OfflineAlgorithm]:
        """Every replica as an ordinary model (:meth:`model`), in the order of ``seeds``."""
        return [self.model(k) for k in range(self.replicas)]

    def _optimizer_pairs(self, model: OfflineAlgorithm):
        """(replica's optimizer, driver's optimizer, how to find each stacked parameter's module and name)."""
        driver = self.driver
        driver_modules = dict(driver.policy.named_modules())
        for name, module in model.policy.named_modules():
            if isinstance(getattr(module, "optimizer", None), th.optim.Optimizer):
                yield module.optimizer, driver_modules[name].optimizer
        for attr, value in vars(model).items():
            if isinstance(value, th.optim.Optimizer):
                yield value, getattr(driver, attr)

    def _owners(self) -> dict[int, tuple[nn.Module | None, str]]:
        """Each stacked tensor of the driver (by id) -> its module and its name there (``None`` for the model's own)."""
        driver = self.driver
        owners: dict[int, tuple[nn.Module | None, str]] = {}
        stacked_modules = dict(driver.policy.named_modules())
        for name, param in driver.policy.named_parameters():
            owner, _, leaf = name.rpartition(".")
            owners[id(param)] = (stacked_modules[owner], leaf)
        for name in self._variables:
            owners[id(getattr(driver, name))] = (None, name)
        return owners

    def _stack_optimizer_states(self) -> None:
        """The inverse of :meth:`_copy_optimizer_states`: every replica's optimizer state (moments, step counts and
        group settings) into the driver's optimizers, each replica's moments in its rows."""
        owners = self._owners()
        pairs = [list(self._optimizer_pairs(model)) for model in self._models]
        for i, (_, theirs) in enumerate(pairs[0]):
            for g, group_theirs in enumerate(theirs.param_groups):
                group_mine = pairs[0][i][0].param_groups[g]
                group_theirs.update({key: v.clone() if th.is_tensor(v) else v for key, v in group_mine.items()
                                     if key != "params"})  # fmt: skip
                for j, p_theirs in enumerate(group_theirs["params"]):
                    states = [pair[i][0].state.get(pair[i][0].param_groups[g]["params"][j]) for pair in pairs]
                    if not any(states):
                        continue
                    if not all(states):
                        raise ValueError("the replicas' optimizers were not all stepped: they were not saved together")
                    owner, leaf = owners[id(p_theirs)]
                    shape = pairs[0][i][0].param_groups[g]["params"][j].shape
                    stacked: dict[str, Any] = {}
                    for key, value in states[0].items():
                        if th.is_tensor(value) and value.shape == shape and key != "step":  # a moment, per replica
                            out = th.empty_like(p_theirs, memory_format=th.contiguous_format)
                            for k, state in enumerate(states):
                                _take(owner, out, k, leaf).copy_(state[key])
                            stacked[key] = out
                        else:  # the step count: one for all (they stepped together)
                            stacked[key] = value.clone() if th.is_tensor(value) else copy.deepcopy(value)
                    theirs.state[p_theirs] = stacked

    def _copy_optimizer_states(self, k: int) -> None:
        model = self._models[k]
        owners = self._owners()
        for mine, theirs in self._optimizer_pairs(model):
            for group_mine, group_theirs in zip(mine.param_groups, theirs.param_groups):
                # (a tensor learning rate, under torch_compile, cloned: each model keeps its own)
                group_mine.update({key: v.clone() if th.is_tensor(v) else v for key, v in group_theirs.items()
                                   if key != "params"})  # fmt: skip
                for p_mine, p_theirs in zip(group_mine["params"], group_theirs["params"]):
                    state = theirs.state.get(p_theirs)
                    if not state:
                        continue
                    owner, leaf = owners[id(p_theirs)]
                    mine.state[p_mine] = {
                        # (contiguous: a transposed view's clone keeps its strides, and fused Adam needs the param's)
                        key: _take(owner, value, k, leaf).clone(memory_format=th.contiguous_format)
                        if th.is_tensor(value) and value.shape == p_theirs.shape
                        else (value.clone() if th.is_tensor(value) else copy.deepcopy(value))
                        for key, value in state.items()
                    }  # fmt: skip


__all__ = ["NotBatchable", "ReplicaBuffer", "SeedBatch", "stack_modules"]
