"""What a trained model gives besides ``predict``: its values (:meth:`Inference.predict_value`) and its deterministic
policy as a file that plain PyTorch or ONNX Runtime runs without this package (:meth:`Inference.export`,
:func:`export_policy`). :class:`Inference` is one of :class:`~sb3_offline.common.offline_algorithm.OfflineAlgorithm`'s
bases, so every algorithm has both."""

from __future__ import annotations

import copy
import importlib.util
import os
import warnings
from pathlib import Path

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from torch import nn

from sb3_offline.files import atomic_path

# The formats of :func:`export_policy`, and the suffix a path without one gets.
EXPORT_FORMATS = {"torchscript": ".pt", "onnx": ".onnx"}
ONNX_OPSET = 17


class DeterministicPolicy(nn.Module):
    """``predict(observation, deterministic=True)`` as one module: a batch of raw observations ``[B, *obs_shape]``
    (the policy's own observation space: flat for a Dict env, channels first for images) to a batch of env actions.

    The policy's own forward runs unchanged (its features extractor normalizes the observations by the dataset's
    statistics, SB3's preprocessing scales images), then Box actions are rescaled from [-1, 1] to the action space's
    bounds as SB3's ``predict`` does (``low + (a + 1) (high - low) / 2`` for a squashing policy, a clip to the bounds
    otherwise); Discrete actions are int64 indices ``[B]``.
    """

    def __init__(self, policy: BasePolicy):
        super().__init__()
        self.policy = policy
        space = policy.action_space
        self.discrete = isinstance(space, spaces.Discrete)
        self.squash = bool(policy.squash_output)
        self.action_shape = tuple(space.shape)
        if not self.discrete:
            self.register_buffer("low", th.as_tensor(space.low, dtype=th.float32))
            self.register_buffer("high", th.as_tensor(space.high, dtype=th.float32))

    def forward(self, observation: th.Tensor) -> th.Tensor:
        actions = self.policy._predict(observation, deterministic=True)
        if self.discrete:
            return actions.reshape(-1).long()
        actions = actions.reshape(-1, *self.action_shape)
        if self.squash:
            return self.low + 0.5 * (actions + 1.0) * (self.high - self.low)
        return th.maximum(th.minimum(actions, self.high), self.low)


class _BatchOrSingle(nn.Module):
    """A traced :class:`DeterministicPolicy` that also takes one observation (no batch axis), as ``predict`` does."""

    def __init__(self, batched: nn.Module, observation_rank: int):
        super().__init__()
        self.batched = batched
        self.observation_rank = observation_rank

    def forward(self, observation: th.Tensor) -> th.Tensor:
        if observation.dim() == self.observation_rank:
            return self.batched(observation.unsqueeze(0)).squeeze(0)
        return self.batched(observation)


def export_policy(policy: BasePolicy, path: str | os.PathLike, format: str = "torchscript") -> Path:
    """Write ``policy``'s deterministic action (:class:`DeterministicPolicy`, on the CPU) to ``path``.

    :param format: ``"torchscript"``: load with ``torch.jit.load(path)``; it takes a batch ``[B, *obs_shape]`` or one
        observation. ``"onnx"``: run with ONNX Runtime, input ``"observation"`` ``[B, *obs_shape]`` of the observation
        space's dtype (float32 for Box observations), output ``"action"``.
    :return: the path written (``path``, with ``.pt`` / ``.onnx`` added when it has no suffix).
    """
    if format not in EXPORT_FORMATS:
        raise ValueError(f"format={format!r}: export writes {' or '.join(repr(f) for f in EXPORT_FORMATS)}")
    if format == "onnx" and importlib.util.find_spec("onnx") is None:
        raise ImportError('format="onnx" needs the onnx package: pip install "sb3-offline[onnx]"')
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder: give the path of the file to write (e.g. {path / 'policy'})")
    if not path.suffix:
        path = path.with_suffix(EXPORT_FORMATS[format])
    # A copy on the CPU, out of training mode and out of autograd: the model itself is left as it was.
    copied = copy.deepcopy(policy).to("cpu")
    copied.set_training_mode(False)
    copied.requires_grad_(False)
    module = DeterministicPolicy(copied).eval()
    space = copied.observation_space
    example = th.as_tensor(np.stack([space.sample() for _ in range(2)]))
    # written beside the path and moved over it whole, as the model zips are
    with atomic_path(path) as tmp, warnings.catch_warnings(), th.no_grad():
        # TorchScript (torch.jit) and the TorchScript-based ONNX exporter warn that they are deprecated in torch 2.9+
        # (torch.export is their successor); both still write files that torch.jit.load and ONNX Runtime run.
        warnings.simplefilter("ignore")
        if format == "onnx":
            th.onnx.export(module, (example,), tmp, input_names=["observation"], output_names=["action"],
                           dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}},
                           opset_version=ONNX_OPSET, dynamo=False)  # fmt: skip
        else:
            traced = th.jit.trace(module, example)
            th.jit.save(th.jit.script(_BatchOrSingle(traced, len(space.shape))), tmp)
    return path


def run_exported(path: str | os.PathLike, observations: np.ndarray) -> np.ndarray:
    """The actions a file written by :func:`export_policy` gives for a batch of observations: TorchScript through
    ``torch.jit.load``, ONNX through ONNX Runtime (a ``.onnx`` file)."""
    observations = np.asarray(observations)
    if Path(path).suffix == ".onnx":
        import onnxruntime

        session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        return session.run(None, {"observation": observations})[0]
    with th.no_grad():
        return th.jit.load(str(path)).forward(th.as_tensor(observations)).numpy()


def check_export(model, path: str | os.PathLike, n: int = 100, seed: int = 0) -> float | None:
    """The largest difference between the actions of the exported file at ``path`` and
    ``model.predict(obs, deterministic=True)`` on ``n`` observations drawn from the model's observation space (for
    Discrete actions: the number of observations where they differ); ``None`` for an ONNX file when ONNX Runtime is
    not installed."""
    if n == 0:
        return 0.0
    if Path(path).suffix == ".onnx" and importlib.util.find_spec("onnxruntime") is None:
        return None
    space = copy.deepcopy(model.policy.observation_space)  # seeded apart from the model's own
    space.seed(seed)
    observations = np.stack([space.sample() for _ in range(n)])
    got, want = run_exported(path, observations), model.predict(observations, deterministic=True)[0]
    if isinstance(model.action_space, spaces.Discrete):
        return float(np.sum(got.reshape(-1) != want.reshape(-1)))
    return float(np.max(np.abs(got.astype(np.float64) - want)))


def _as_batch(values: np.ndarray, vectorized: bool) -> np.ndarray:
    return values if vectorized else values[0]


class Inference:
    """:meth:`predict_value` and :meth:`export`, on the model's policy (one of
    :class:`~sb3_offline.common.offline_algorithm.OfflineAlgorithm`'s bases)."""

    def predict_value(self, observation: np.ndarray | dict[str, np.ndarray], action: np.ndarray | None = None) -> np.ndarray:
        """The model's value estimates for raw env observations (and actions), as ``predict`` takes them.

        - With ``action`` (env units for Box actions, indices for Discrete ones; one per observation): ``Q(s, a)``.
        - Without: ``V(s)`` where the algorithm learns a state value (IQL's V; AFU's ``min(V1, V2)``); otherwise, for
          Box actions, ``Q(s, pi(s))`` at the deterministic action ``predict(deterministic=True)`` takes; for
          Discrete actions, ``Q(s, .)``, one value per action.

        The Q estimate is the one the algorithm's own TD target uses: the minimum over the critic ensemble (SAC-N,
        EDAC, CQL, Cal-QL, IQL, AWAC, TD3+BC, ReBRAC; DiscreteIQL's twin Q), AFU's Q network (the other members of
        its critic are advantage networks), the Q network of the DQN-based discrete algorithms, the mean over the
        quantiles for DiscreteQRCQL, FQE's fitted critic. The offline estimators of :mod:`sb3_offline.ope` score
        with the same estimate. Values are in the critic's reward units (after ``reward_scale``, ``reward_bias`` and
        ``normalize_reward``).

        :param observation: one observation, or a batch of them (a dict one for Dict-observation models).
        :param action: one action per observation, or ``None``.
        :return: ``[B]`` for a batch (``[B, n_actions]`` for Discrete ``Q(s, .)``); ``()`` (or ``[n_actions]``) for
            one observation.
        :raises NotImplementedError: for an algorithm that learns no value (BC).
        """
        policy = self.policy
        if not getattr(policy, "has_values", True):
            raise NotImplementedError(f"{type(self).__name__} learns no Q or V function: predict_value needs a critic")
        policy.set_training_mode(False)
        obs, vectorized = policy.obs_to_tensor(self._flat_observation(observation))
        n = obs.shape[0]
        discrete = isinstance(self.action_space, spaces.Discrete)
        with th.no_grad():
            if action is not None:
                values = policy.q_estimate(obs, self._action_tensor(action, n, obs.device))
            elif discrete:
                return _as_batch(policy.q_values(obs).cpu().numpy(), vectorized)
            elif callable(getattr(policy, "value", None)):
                values = policy.value(obs)
            else:
                values = policy.q_estimate(obs, policy._predict(obs, deterministic=True).reshape(n, -1))
        return _as_batch(values.reshape(n).cpu().numpy(), vectorized)

    def _action_tensor(self, action: np.ndarray, n: int, device: th.device) -> th.Tensor:
        """``action`` as the critics take it, one per observation: scaled to [-1, 1] (Box), or an index column
        (Discrete)."""
        space = self.action_space
        action = np.asarray(action)
        per_row = () if isinstance(space, spaces.Discrete) else tuple(space.shape)
        if action.size != n * int(np.prod(per_row, dtype=np.int64)):
            raise ValueError(f"action of shape {action.shape} for {n} observation(s): give one action of shape "
                             f"{per_row} per observation")  # fmt: skip
        if isinstance(space, spaces.Discrete):
            indices = action.reshape(n)
            if not np.all(np.mod(indices, 1) == 0) or indices.min() < 0 or indices.max() >= space.n:
                raise ValueError(f"Discrete actions are indices in [0, {space.n - 1}], got {indices.tolist()[:5]}")
            return th.as_tensor(indices.astype(np.int64), device=device).reshape(n, 1)
        scaled = self.policy.scale_action(action.reshape(n, *per_row).astype(np.float32))
        return th.as_tensor(scaled, dtype=th.float32, device=device)

    def export(self, path: str | os.PathLike, format: str = "torchscript") -> Path:
        """Write the deterministic policy to a file that runs without this package: raw observations in, the actions
        ``predict(observation, deterministic=True)`` gives out (for Discrete actions: the greedy action of the
        algorithm's rule, e.g. the Q argmax, BCQ's restricted one, DiscreteIQL's most likely action). The
        observation normalization of the model (``normalize_observations``) and the rescaling of Box actions to the
        action space's bounds are inside the file; observations are those of the policy's space (a Dict
        observation flattened, as the model's dataset was; images channels first). It runs on the CPU.

        >>> model.export("policy.pt")  # doctest: +SKIP
        >>> policy = torch.jit.load("policy.pt")
        >>> action = policy(torch.as_tensor(obs, dtype=torch.float32))  # one observation, or a batch

        :param path: the file to write (``.pt`` / ``.onnx`` added when it has no suffix).
        :param format: ``"torchscript"`` (``torch.jit.load``) or ``"onnx"`` (ONNX Runtime: input ``"observation"``
            ``[B, *obs_shape]`` float32, output ``"action"``; exporting needs ``pip install "sb3-offline[onnx]"``).
        :return: the path written.
        """
        return export_policy(self.policy, path, format)
