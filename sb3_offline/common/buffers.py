"""A replay buffer that holds a dataset as torch tensors on the model's device, plus a FIFO online part."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import VecNormalize

from sb3_offline.datasets.layout import PackedLayout, is_image_observation
from sb3_offline.datasets.loading import OfflineData


class OfflineReplayBufferSamples(NamedTuple):
    """SB3's ``ReplayBufferSamples`` fields, in its order, plus per-transition extras.

    ``dones`` is 1 only for a termination (a time-limit truncation bootstraps), as in SB3.
    ``mc_returns`` is the Monte-Carlo discounted return-to-go of the episode from this transition
    (``-inf`` for online rows whose episode has not ended yet, so ``max(Q, mc)`` leaves Q alone).
    ``next_actions`` (with a buffer's ``next_actions=True``): the dataset's action at the next row of the episode,
    and ``has_next_action`` 1 where there is one (0 at an episode's last row and for online rows).
    """

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor | None = None
    mc_returns: th.Tensor | None = None
    next_actions: th.Tensor | None = None
    has_next_action: th.Tensor | None = None


def next_actions_of(actions: np.ndarray, episode_ends: np.ndarray) -> np.ndarray:
    """``[a_{t+1}, 1]`` for every row whose episode goes on, ``[0, 0]`` at each episode's last row: ``[n, |A| + 1]``."""
    out = np.zeros((len(actions), actions.shape[1] + 1), dtype=np.float32)
    out[:-1, :-1], out[:-1, -1] = actions[1:], 1.0
    last = np.asarray(episode_ends, dtype=np.int64) - 1
    out[last] = 0.0
    return out


def discounted_returns_to_go(
    rewards: np.ndarray, episode_ends: np.ndarray, gamma: float, sparse_reward: float | None = None
) -> np.ndarray:
    """``G_t = r_t + gamma * G_{t+1}`` within each episode (no bootstrap at the end, as Cal-QL computes it).

    Vectorised across episodes: they are padded into one [episodes, longest] matrix and swept backwards once.

    :param sparse_reward: Cal-QL's sparse-reward rule: an episode whose rewards all equal this value (it never
        succeeded) gets ``sparse_reward / (1 - gamma)`` at every step, as if it failed forever.
    """
    starts = np.r_[0, episode_ends[:-1]]
    lengths = episode_ends - starts
    n_eps, longest = len(lengths), int(lengths.max())
    col = np.arange(len(rewards)) - np.repeat(starts, lengths)
    row = np.repeat(np.arange(n_eps), lengths)
    padded = np.zeros((n_eps, longest + 1), dtype=np.float64)
    padded[row, col] = rewards
    for t in range(longest - 1, -1, -1):
        padded[:, t] += gamma * padded[:, t + 1]
    returns = padded[row, col]
    if sparse_reward is not None:
        failed = np.logical_and.reduceat(rewards == sparse_reward, starts) if len(rewards) else np.zeros(0, bool)
        returns[np.repeat(failed, lengths)] = sparse_reward / (1.0 - gamma)
    return returns.astype(np.float32)


BUFFER_STREAM = 0x5B3B  # the spawn key of the buffer's seeds: a stream of its own, apart from torch.manual_seed(seed)


def buffer_seeds(seed: int | None) -> tuple[int, int]:
    """The seeds of the buffer's batch and count generators: from ``seed`` through NumPy's ``SeedSequence`` with the
    buffer's own spawn key, so they never equal the stream that ``torch.manual_seed(seed)`` starts for the weights;
    ``seed=None`` draws fresh OS entropy."""
    sequence = np.random.SeedSequence(seed, spawn_key=(BUFFER_STREAM,))
    batches, counts = sequence.generate_state(2, dtype=np.uint64)
    return int(batches), int(counts)


def transform_rewards(rewards, scale: float, bias: float):
    """``rewards * scale + bias`` (the stored reward; a no-op at scale 1, bias 0)."""
    return rewards if (scale, bias) == (1.0, 0.0) else rewards * scale + bias


class OfflineReplayBuffer(ReplayBuffer):
    """Offline dataset + online FIFO, both torch tensors on ``device``; ``sample()`` never touches numpy.

    Transitions are stored packed, one row of [obs, next_obs, action, reward, terminated, truncated, mc_return]
    each (see :class:`sb3_offline.datasets.layout.PackedLayout`), so a batch is one ``torch.randint`` and one
    row gather per part. The offline part is the dataset as loaded (actions already in [-1, 1]); the online part
    is filled by SB3's ``collect_rollouts`` through :meth:`add` and holds up to ``buffer_size`` transitions.

    :param buffer_size: capacity of the online part (transitions, over all envs).
    :param offline_data: the dataset, or None for an online-only buffer.
    :param mixing_ratio: fraction of each batch drawn from the offline part once online data exists
        (Cal-QL: 0.5). ``None`` draws uniformly from the union of both parts (IQL and AFU fine-tuning).
    :param gamma: discount of the Monte-Carlo returns-to-go stored with every transition.
    :param seed: seed of the buffer's own generators (their state is saved with the model). They draw from a stream
        derived from ``seed`` (see :func:`buffer_seeds`), never the one ``torch.manual_seed(seed)`` gives the weight
        initialisation; ``None``: fresh entropy, so unseeded runs draw different batches.
    :param sparse_reward: Cal-QL's sparse-reward rule for the MC returns (see :func:`discounted_returns_to_go`), in
        the env's reward units (before ``reward_scale`` / ``reward_bias``).
    :param reward_scale: every stored reward, offline and online, is ``reward * reward_scale + reward_bias``;
        returns-to-go are computed from the stored rewards. Evaluation and episode statistics keep the env's rewards.
    :param reward_bias: see ``reward_scale``.
    :param complete_episodes: online rows become sampleable only once their episode ends, with its complete
        Monte-Carlo returns (the Cal-QL authors add whole trajectories); otherwise each row is sampleable at once and
        carries ``-inf`` until its episode ends.

    Image observations (``uint8``, ``[C, H, W]``) stay ``uint8``: the dataset's frames once each (``offline_frames``,
    the rows' observation columns index them), and two frames per online slot (``online_frames``
    ``[buffer_size, 2, C, H, W]``, the observation and the next one). A batch's observations come out as ``uint8``
    images, which SB3's policies scale by 1/255 (``preprocess_obs``).
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        offline_data: OfflineData | None = None,
        mixing_ratio: float | None = None,
        gamma: float = 0.99,
        seed: int | None = None,
        sparse_reward: float | None = None,
        reward_scale: float = 1.0,
        reward_bias: float = 0.0,
        complete_episodes: bool = False,
        next_actions: bool = False,
    ):
        if optimize_memory_usage:
            raise ValueError("optimize_memory_usage breaks episode boundaries of offline data; it is not supported.")
        if mixing_ratio is not None and not 0.0 <= mixing_ratio <= 1.0:
            raise ValueError(f"mixing_ratio must be in [0, 1] or None, not {mixing_ratio}")
        self._device = th.device("cpu")
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device=device, n_envs=n_envs)
        self.buffer_size = buffer_size
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.mixing_ratio = mixing_ratio
        self.gamma = gamma
        self.sparse_reward = sparse_reward
        self.reward_scale, self.reward_bias = float(reward_scale), float(reward_bias)
        self.complete_episodes = complete_episodes
        self.layout = PackedLayout.of(observation_space, action_space)
        self.width = self.layout.width
        # next_actions: each row also holds the dataset's next action in its episode and a flag that there is one
        # (0 at an episode's last row, and for online rows): ReBRAC's critic penalty needs them.
        self.next_actions = next_actions
        self.row_width = self.width + (self.layout.act_dim + 1 if next_actions else 0)
        self.image_shape: tuple[int, ...] | None = (
            tuple(observation_space.shape) if is_image_observation(observation_space) else None
        )
        self.offline_frames: th.Tensor | None = None
        self.online_frames: th.Tensor | None = None
        self.generator = th.Generator(device=self.device)
        self.count_generator = th.Generator()
        self.seed(seed)
        self.offline = th.empty((0, self.row_width), dtype=th.float32, device=self.device)
        self.online: th.Tensor | None = None
        self.n_added = 0
        self._episode_rows: list[list[int]] = [[] for _ in range(n_envs)]
        self._pending: list[list[np.ndarray]] = [[] for _ in range(n_envs)]  # complete_episodes: rows not yet added
        self._pending_frames: list[list[np.ndarray]] = [[] for _ in range(n_envs)]  # and their frames (images)
        if offline_data is not None:
            self.set_offline_data(offline_data)

    def seed(self, seed: int | None) -> None:
        """Seed both generators from ``seed``'s own stream (see :func:`buffer_seeds`); ``None``: fresh entropy."""
        batches, counts = buffer_seeds(seed)
        self.generator.manual_seed(batches)
        self.count_generator.manual_seed(counts)

    # --- device handling: SB3's load_replay_buffer assigns ``buffer.device`` ---
    @property
    def device(self) -> th.device:
        return self._device

    @device.setter
    def device(self, device: th.device | str) -> None:
        device = get_device(device)
        if device == self._device:
            return
        self._device = device
        for name in ("offline", "online", "offline_frames", "online_frames"):
            tensor = getattr(self, name, None)
            if tensor is not None:
                setattr(self, name, tensor.to(device))
        if hasattr(self, "generator"):
            state = self.generator.get_state()
            self.generator = th.Generator(device=device)
            if device.type == "cpu":
                self.generator.set_state(state)
            else:
                self.generator.manual_seed(int(th.randint(2**62, (1,), generator=self.count_generator)))

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["generator"] = self.generator.get_state()
        state["count_generator"] = self.count_generator.get_state()
        state["generator_device"] = str(self.generator.device)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        gen_state, count_state = state.pop("generator"), state.pop("count_generator")
        device = state.pop("generator_device")
        state = {"reward_scale": 1.0, "reward_bias": 0.0, "complete_episodes": False, "next_actions": False,
                 **state}  # older buffers  # fmt: skip
        state.setdefault("_pending", [[] for _ in range(state.get("n_envs", 1))])
        state.setdefault("_pending_frames", [[] for _ in range(state.get("n_envs", 1))])
        state = {"image_shape": None, "offline_frames": None, "online_frames": None, **state}
        self.__dict__.update(state)
        if "layout" not in state:  # a buffer pickled before the layout object
            self.layout = PackedLayout.of(self.observation_space, self.action_space)
        if "row_width" not in state:
            self.row_width = self.layout.width
        self.generator = th.Generator(device=device)
        self.generator.set_state(gen_state)
        self.count_generator = th.Generator()
        self.count_generator.set_state(count_state)

    # --- the offline part ---
    def set_offline_data(self, data: OfflineData) -> None:
        """Put a copy of a dataset in the offline part, rewards transformed and returns-to-go filled in; ``data``
        itself is left as it was, so one ``OfflineData`` can serve models with other discounts or reward settings."""
        if data.packed.shape[1] != self.width:
            raise ValueError(f"Dataset rows have {data.packed.shape[1]} columns, the buffer expects {self.width}.")
        if (data.frames is None) != (self.image_shape is None) or (
            data.frames is not None and tuple(data.frames.shape[1:]) != self.image_shape
        ):
            frames = "flat observations" if data.frames is None else f"image frames {data.frames.shape[1:]}"
            raise ValueError(f"Dataset has {frames}, the buffer expects {self.image_shape or 'flat observations'}.")
        # The frames are never written to: shared with the data (on the CPU) rather than copied.
        self.offline_frames = None if data.frames is None else th.from_numpy(data.frames).to(self.device)
        packed = data.packed.copy()
        columns = self.fields(packed)
        columns["rewards"][:] = transform_rewards(columns["rewards"], self.reward_scale, self.reward_bias)
        columns["mc_returns"][:] = self._returns_to_go(columns["rewards"], data.episode_ends)
        if self.next_actions:
            packed = np.concatenate([packed, next_actions_of(columns["actions"], data.episode_ends)], axis=1)
        self.offline = th.from_numpy(packed).to(self.device)

    def _returns_to_go(self, rewards: np.ndarray, episode_ends: np.ndarray) -> np.ndarray:
        sparse = self.sparse_reward
        if sparse is not None:  # in stored units, through the same float32 arithmetic as the rewards it is compared to
            sparse = float(transform_rewards(np.array([sparse], np.float32), self.reward_scale, self.reward_bias)[0])
        return discounted_returns_to_go(rewards, episode_ends, self.gamma, sparse)

    @property
    def n_offline(self) -> int:
        return len(self.offline)

    @property
    def n_online(self) -> int:
        return min(self.n_added, self.buffer_size)

    def size(self) -> int:
        return self.n_offline + self.n_online

    def fields(self, packed: th.Tensor) -> dict[str, th.Tensor]:
        return self.layout.fields(packed)

    # --- the online part, fed by SB3's collect_rollouts ---
    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if self.online is None:
            self.online = th.zeros((self.buffer_size, self.row_width), dtype=th.float32, device=self.device)
        n = len(reward)
        timeouts = np.array([bool(info.get("TimeLimit.truncated", False)) for info in infos])
        done = np.asarray(done, dtype=bool)
        terminated = done & ~timeouts if self.handle_timeout_termination else done
        rows = np.zeros((n, self.row_width), dtype=np.float32)
        cols = self.fields(rows)
        frames = None
        if self.image_shape is not None:  # the images go to the frame store; the columns get their slots in _write_rows
            frames = np.stack([np.asarray(obs), np.asarray(next_obs)], axis=1).astype(np.uint8, copy=False)
        else:
            cols["observations"][:] = np.asarray(obs).reshape(n, -1)
            cols["next_observations"][:] = np.asarray(next_obs).reshape(n, -1)
        cols["actions"][:] = np.asarray(action).reshape(n, -1)
        cols["rewards"][:] = transform_rewards(np.asarray(reward, dtype=np.float32), self.reward_scale, self.reward_bias)
        cols["terminations"][:] = terminated
        cols["truncations"][:] = done & ~terminated
        cols["mc_returns"][:] = -np.inf
        if self.complete_episodes:
            for env_idx in range(n):
                self._pending[env_idx].append(rows[env_idx])
                if frames is not None:
                    self._pending_frames[env_idx].append(frames[env_idx])
                if done[env_idx]:
                    self._add_episode(self._pending[env_idx], self._pending_frames[env_idx])
            return
        index = self._write_rows(rows, frames)
        for env_idx in range(n):
            episode = self._episode_rows[env_idx]
            episode.append(int(index[env_idx]))
            if done[env_idx]:
                self._close_episode(episode)
                episode.clear()

    def _add_episode(self, pending: list[np.ndarray], pending_frames: list[np.ndarray]) -> None:
        """Add an episode's held rows (and their frames) at once, each with its return-to-go; empties both lists."""
        episode = np.stack(pending)
        columns = self.fields(episode)
        columns["mc_returns"][:] = self._returns_to_go(columns["rewards"], np.array([len(episode)]))
        self._write_rows(episode, np.stack(pending_frames) if pending_frames else None)
        pending.clear()
        pending_frames.clear()

    def _write_rows(self, rows: np.ndarray, frames: np.ndarray | None = None) -> np.ndarray:
        """Add packed rows (and, for images, their frames ``[n, 2, C, H, W]``) to the online FIFO; returns the slots
        they took. Of more rows than the FIFO holds, the last ``buffer_size`` stay (one write per slot: duplicate
        indices in one write have no defined winner)."""
        n = len(rows)
        kept = rows[-self.buffer_size :]
        index = (self.pos + (n - len(kept)) + np.arange(len(kept))) % self.buffer_size
        slots = th.as_tensor(index, device=self.device)
        if frames is not None:
            self._reserve_frames(int(index.max()) + 1)
            self.online_frames[slots] = th.from_numpy(np.ascontiguousarray(frames[-self.buffer_size :])).to(self.device)
            cols = self.fields(kept)
            cols["observations"][:, 0] = 2 * index
            cols["next_observations"][:, 0] = 2 * index + 1
        self.online[slots] = th.from_numpy(np.ascontiguousarray(kept)).to(self.device)
        self.pos = (self.pos + n) % self.buffer_size
        self.n_added += n
        self.full = self.n_added >= self.buffer_size
        return index

    def _reserve_frames(self, slots: int) -> None:
        """Room for the frames of the first ``slots`` online slots: the store grows by doubling up to ``buffer_size``
        (images are large, and SB3's default buffer of a million slots would be gigabytes before the first one)."""
        held = 0 if self.online_frames is None else len(self.online_frames)
        if slots <= held:
            return
        grown = th.empty((min(self.buffer_size, max(slots, 2 * held, 1024)), 2, *self.image_shape), dtype=th.uint8,
                         device=self.device)  # fmt: skip
        if held:
            grown[:held] = self.online_frames
        self.online_frames = grown

    def end_unfinished_episodes(self) -> None:
        """The env is about to be reset mid-episode (a new ``learn()``, or the first after ``load()``): the rows of the
        interrupted episodes are added as episodes that end there (returns-to-go up to their last row, as at a time
        limit), so the next episode's rows never join them."""
        for pending, pending_frames in zip(self._pending, self._pending_frames):
            if pending:
                self._add_episode(pending, pending_frames)
        for rows in self._episode_rows:
            if rows:
                self._close_episode(rows)
                rows.clear()

    @property
    def n_pending(self) -> int:
        """Online transitions held until their episode ends (``complete_episodes``)."""
        return sum(len(rows) for rows in self._pending)

    def _close_episode(self, rows: list[int]) -> None:
        """Write the MC returns-to-go of an online episode that just ended."""
        index = th.as_tensor(rows, device=self.device)
        slices = self.layout.slices
        rewards = self.online[index, slices["rewards"].start].cpu().numpy()
        returns = self._returns_to_go(rewards, np.array([len(rows)]))
        self.online[index, slices["mc_returns"].start] = th.from_numpy(returns).to(self.device)

    # --- sampling ---
    def _offline_count(self, batch_size: int) -> int:
        if self.n_online == 0:
            return batch_size
        if self.n_offline == 0:
            return 0
        if self.mixing_ratio is not None:
            return int(round(self.mixing_ratio * batch_size))
        p = th.tensor(float(self.n_offline) / self.size())
        return int(th.binomial(th.tensor(float(batch_size)), p, generator=self.count_generator))

    def sample_packed(self, batch_size: int) -> th.Tensor:
        """``batch_size`` packed rows: ``mixing_ratio`` of them offline once online data exists (the offline ones
        first). For images, the observation columns index the frames of each part (see :meth:`sample`)."""
        return th.cat(self._sample_parts(batch_size)[0])

    def _sample_parts(self, batch_size: int) -> tuple[list[th.Tensor], list[th.Tensor | None]]:
        """The offline rows and the online rows of a batch (one part when the other has none), with each part's
        frame store (``None`` for flat observations)."""
        if self.size() == 0:
            raise RuntimeError("The replay buffer is empty: nothing to sample.")
        if self.online is None and self.n_offline > 0:  # the offline phase: one randint, one gather
            k = batch_size
        else:
            k = self._offline_count(batch_size)
        parts, stores = [], []
        if k > 0:
            idx = th.randint(self.n_offline, (k,), device=self.device, generator=self.generator)
            parts.append(self.offline.index_select(0, idx))
            stores.append(self.offline_frames)
        if k < batch_size:
            assert self.online is not None
            idx = th.randint(self.n_online, (batch_size - k,), device=self.device, generator=self.generator)
            parts.append(self.online.index_select(0, idx))
            stores.append(None if self.online_frames is None else self.online_frames.flatten(0, 1))
        return parts, stores

    def _images(self, parts: list[th.Tensor], stores: list[th.Tensor | None], field: str) -> th.Tensor:
        """The ``uint8`` images of a batch's ``observations`` or ``next_observations``: each part's frame indices
        looked up in its own store."""
        column = self.layout.slices[field].start
        images = [store.index_select(0, rows[:, column].long()) for rows, store in zip(parts, stores)]
        return images[0] if len(images) == 1 else th.cat(images)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> OfflineReplayBufferSamples:
        if env is not None:
            raise ValueError("VecNormalize is not supported: observation normalization belongs to the policy here.")
        parts, stores = self._sample_parts(batch_size)
        rows = parts[0] if len(parts) == 1 else th.cat(parts)
        if self.image_shape is None:
            return self.samples_from_rows(rows)
        images = self._images(parts, stores, "observations"), self._images(parts, stores, "next_observations")
        return self.samples_from_rows(rows, *images)

    def samples_from_rows(self, rows: th.Tensor, observations: th.Tensor | None = None,
                          next_observations: th.Tensor | None = None) -> OfflineReplayBufferSamples:  # fmt: skip
        """A batch's fields, views of its packed ``rows`` (the images given apart for image observations)."""
        c = self.layout.columns(rows)
        if observations is None:
            observations, next_observations = c["observations"], c["next_observations"]
        next_actions = has_next_action = None
        if self.next_actions:
            next_actions, has_next_action = rows[:, self.width : self.row_width - 1], rows[:, self.row_width - 1 :]
        return OfflineReplayBufferSamples(
            observations=observations,
            actions=c["actions"],
            next_observations=next_observations,
            dones=c["terminations"],
            rewards=c["rewards"],
            mc_returns=c["mc_returns"],
            next_actions=next_actions,
            has_next_action=has_next_action,
        )

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> OfflineReplayBufferSamples:
        raise NotImplementedError("OfflineReplayBuffer samples with sample(); it keeps no numpy arrays.")
