"""Dict (goal-conditioned) observations as flat float32 rows: one order for datasets, envs, VecEnvs and ``predict``.

Published Minari datasets of goal-conditioned tasks (``D4RL/pointmaze``, ``D4RL/antmaze``, ``D4RL/kitchen``) have
``spaces.Dict`` observations with the keys ``observation``, ``achieved_goal`` and ``desired_goal``. The algorithms of
this project take flat Box observations, so a dict observation is flattened into one row, always in the order
:func:`flatten_keys` gives:

* when the space has an ``observation`` key: ``observation``, then ``desired_goal`` (when there is one). Every other
  key, ``achieved_goal`` included, is dropped: the policy sees where it is and where it must go (the convention of
  d3rlpy's ``GoalConcatWrapper`` and of the D4RL papers' AntMaze / PointMaze baselines);
* otherwise: every key, in the space's own order (``gymnasium.spaces.Dict`` sorts the keys of a plain ``dict``).

A sub-space that is itself a ``Dict`` (Kitchen's goals: one Box per task) is flattened as
``gymnasium.spaces.flatten_space`` / ``gymnasium.spaces.flatten`` do: its keys in its own order, each Box raveled.
Box leaves are raveled (MiniGrid's 7x7x3 symbolic view included), a Discrete leaf (MiniGrid's ``direction``) is
one-hot, as gymnasium flattens it, and a Text leaf (MiniGrid's ``mission``) is left out: SB3 has no text encoder, so a
dataset is refused when its missions differ (``load_offline_data``). The flat space is a float32 ``Box`` whose bounds
are those of the selected leaves.

The same order is used by :func:`~sb3_offline.datasets.load_offline_data` (which packs dataset observations that
way and records it as ``OfflineData.observation_keys``), by :class:`FlattenGoalObservation` (gymnasium envs), by
:class:`VecFlattenGoalObservation` (SB3 VecEnvs) and by the algorithms' ``predict``, so a model trained on a flattened
dataset sees exactly the columns it learned from.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

GOAL_OBSERVATION_KEYS = ("observation", "desired_goal")


def flatten_keys(space: spaces.Dict) -> tuple[str, ...]:
    """The top-level keys of a Dict observation space that a flat row holds, in the order they are concatenated.

    ``("observation", "desired_goal")`` (or ``("observation",)`` without a goal) when the space has an
    ``observation`` key, every other key dropped; otherwise every key in the space's own order.
    """
    if not isinstance(space, spaces.Dict):
        raise TypeError(f"flatten_keys takes a gymnasium.spaces.Dict, not {type(space).__name__}")
    if "observation" in space.spaces:
        return tuple(key for key in GOAL_OBSERVATION_KEYS if key in space.spaces)
    return tuple(space.spaces)


def _leaves(space: spaces.Space, path: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], spaces.Space]]:
    """The Box and Discrete leaves under ``space`` with their key paths, in gymnasium's flattening order; Text leaves
    (a MiniGrid mission) hold no column and are left out (see :func:`text_leaves`)."""
    if isinstance(space, (spaces.Box, spaces.Discrete)):
        return [(path, space)]
    if isinstance(space, spaces.Text):
        return []
    if isinstance(space, spaces.Dict):
        return [leaf for key, sub in space.spaces.items() for leaf in _leaves(sub, (*path, key))]
    where = "/".join(path) or "the observation"
    raise ValueError(
        f"{where} is a {type(space).__name__} space: only Box, Discrete and Text (and Dict of those) sub-spaces of a "
        "Dict observation can be flattened."
    )


def observation_leaves(space: spaces.Dict) -> list[tuple[tuple[str, ...], spaces.Space]]:
    """Every Box or Discrete leaf a flat row is made of, as ``(key path, space)``, in column order (see
    :func:`flatten_keys`)."""
    return [leaf for key in flatten_keys(space) for leaf in _leaves(space.spaces[key], (key,))]


def text_leaves(space: spaces.Dict) -> list[tuple[str, ...]]:
    """The key paths of the Text entries of a Dict space (MiniGrid's ``mission``), which a flat row leaves out."""

    def walk(sub: spaces.Space, path: tuple[str, ...]) -> list[tuple[str, ...]]:
        if isinstance(sub, spaces.Text):
            return [path]
        if isinstance(sub, spaces.Dict):
            return [p for key, s in sub.spaces.items() for p in walk(s, (*path, key))]
        return []

    return [p for key in flatten_keys(space) for p in walk(space.spaces[key], (key,))]


def leaf_width(leaf: spaces.Space) -> int:
    """The columns a leaf fills: a Box's entries, raveled; a Discrete's ``n`` (one-hot, as ``gymnasium.spaces.flatten``
    encodes it)."""
    if isinstance(leaf, spaces.Discrete):
        return int(leaf.n)
    return int(np.prod(leaf.shape, dtype=np.int64))


def leaf_rows(leaf: spaces.Space, values: Any, batched: bool = True) -> np.ndarray:
    """A leaf's values as float32 rows ``(n, width)`` (or one row ``(width,)`` when not ``batched``): a Box's raveled,
    a Discrete's one-hot."""
    values = np.asarray(values)
    if isinstance(leaf, spaces.Discrete):
        index = values.reshape(-1).astype(np.int64) - int(leaf.start)
        if index.size and (index.min() < 0 or index.max() >= leaf.n):
            raise ValueError(f"values outside {leaf}: {np.unique(index + int(leaf.start))[:5].tolist()}")
        rows = np.eye(int(leaf.n), dtype=np.float32)[index]
        return rows if batched else rows[0]
    return values.reshape(len(values), -1).astype(np.float32) if batched else values.reshape(-1).astype(np.float32)


def leaf_columns(space: spaces.Dict) -> list[tuple[tuple[str, ...], slice]]:
    """The key path of each leaf and the columns it fills in a flat row."""
    columns, start = [], 0
    for path, leaf in observation_leaves(space):
        width = leaf_width(leaf)
        columns.append((path, slice(start, start + width)))
        start += width
    return columns


def flat_observation_space(space: spaces.Space) -> spaces.Box:
    """The float32 Box of the flattened observations of a Dict space (a Box is returned as it is).

    The leaves' bounds concatenated in :func:`flatten_keys` order: for Box and Discrete leaves what
    ``gymnasium.spaces.flatten_space`` gives (a Discrete as ``n`` one-hot columns in [0, 1]); Text leaves hold none.
    """
    if not isinstance(space, spaces.Dict):
        return space
    leaves = observation_leaves(space)  # refuses other leaves with their key
    if not leaves:
        raise ValueError(f"{space} has no key to flatten.")
    parts = [spaces.flatten_space(leaf) for _, leaf in leaves]
    low = np.concatenate([p.low.astype(np.float32) for p in parts])
    high = np.concatenate([p.high.astype(np.float32) for p in parts])
    return spaces.Box(low, high, dtype=np.float32)


def _get(observation: Any, path: tuple[str, ...]) -> Any:
    for key in path:
        try:
            observation = observation[key]
        except (KeyError, TypeError, IndexError) as e:
            raise ValueError(f"The observation has no {'/'.join(path)!r} entry (a dict observation was expected).") from e
    return observation


def is_batched(space: spaces.Dict, observation: dict) -> bool:
    """Whether a dict observation holds one observation or a batch of them (a leading batch dimension on each
    leaf, as SB3 VecEnvs give them)."""
    path, leaf = observation_leaves(space)[0]
    ndim = np.ndim(_get(observation, path))
    shape = () if isinstance(leaf, spaces.Discrete) else leaf.shape
    if ndim == len(shape):
        return False
    if ndim == len(shape) + 1:
        return True
    raise ValueError(
        f"Observation entry {'/'.join(path)!r} has {ndim} dimensions; its space {leaf} expects {len(shape)} "
        f"(one observation) or {len(shape) + 1} (a batch)."
    )


def flatten_observation(space: spaces.Space, observation: Any) -> np.ndarray:
    """Flatten one dict observation into a float32 row, or a batch of them (dict of arrays with a leading batch
    dimension) into float32 rows ``(n, d)``, in the order of :func:`flatten_keys`.

    For one observation this equals ``gymnasium.spaces.flatten`` of each leaf, concatenated (a Discrete entry one-hot;
    a Text entry left out). A Box space's observation is returned as a float32 array, unchanged otherwise.
    """
    if not isinstance(space, spaces.Dict):
        return np.asarray(observation, dtype=np.float32)
    columns = leaf_columns(space)
    leaves = dict(observation_leaves(space))
    batched = is_batched(space, observation)
    first = np.asarray(_get(observation, columns[0][0]))
    n = len(first) if batched else None
    width = columns[-1][1].stop
    out = np.empty((n, width) if batched else (width,), dtype=np.float32)
    for path, cols in columns:
        out[..., cols] = leaf_rows(leaves[path], _get(observation, path), batched)
    return out


def dict_observation_space(env: Any) -> spaces.Dict | None:
    """The Dict observation space of an env (gymnasium env or SB3 VecEnv), also when it is already wrapped in one of
    the flattening wrappers of this module; ``None`` for a Box env."""
    if env is None:
        return None
    if isinstance(env.observation_space, spaces.Dict):
        return env.observation_space
    while isinstance(env, VecEnvWrapper):
        if isinstance(env, VecFlattenGoalObservation):
            return env.source_observation_space
        env = env.venv
    if isinstance(env, DummyVecEnv):  # envs in this process: look inside (a SubprocVecEnv's are not asked)
        env = env.envs[0] if env.envs else None
    if not isinstance(env, gym.Env):
        return None
    try:  # a FlattenGoalObservation somewhere in the wrapper chain
        found = env.get_wrapper_attr("source_observation_space")
    except AttributeError:
        return None
    return found if isinstance(found, spaces.Dict) else None


def flatten_dict_env(env: Any) -> Any:
    """Wrap a gymnasium env or SB3 VecEnv whose observations are a Dict so that they come flat (see the module
    docstring for the order); any other env is returned as it is."""
    if env is None or not isinstance(getattr(env, "observation_space", None), spaces.Dict):
        return env
    if isinstance(env, VecEnv):
        return VecFlattenGoalObservation(env)
    return FlattenGoalObservation(env)


class FlattenGoalObservation(gym.ObservationWrapper):
    """A gymnasium wrapper that flattens a Dict (goal-conditioned) observation into a float32 row.

    The row is ``observation`` then ``desired_goal`` when the env has an ``observation`` key (``achieved_goal`` is
    dropped), otherwise every key in the space's order (:func:`flatten_keys`): the order datasets are loaded in.
    The original space stays available as ``source_observation_space``.
    """

    def __init__(self, env: gym.Env):
        if not isinstance(env.observation_space, spaces.Dict):
            raise TypeError(f"FlattenGoalObservation needs a Dict observation space, not {env.observation_space}")
        super().__init__(env)
        self.source_observation_space: spaces.Dict = env.observation_space
        self.observation_keys = flatten_keys(env.observation_space)
        self.observation_space = flat_observation_space(env.observation_space)

    def observation(self, observation: dict) -> np.ndarray:
        return flatten_observation(self.source_observation_space, observation)


class VecFlattenGoalObservation(VecEnvWrapper):
    """The SB3 VecEnv counterpart of :class:`FlattenGoalObservation`: a dict of batched arrays becomes ``(n_envs, d)``
    float32 rows, in the same order. The ``terminal_observation`` of an episode's last step (in ``infos``, where SB3
    keeps the observation the auto-reset replaced) is flattened too, so off-policy algorithms store the right
    next-observation."""

    def __init__(self, venv: VecEnv):
        if not isinstance(venv.observation_space, spaces.Dict):
            raise TypeError(f"VecFlattenGoalObservation needs a Dict observation space, not {venv.observation_space}")
        self.source_observation_space: spaces.Dict = venv.observation_space
        self.observation_keys = flatten_keys(venv.observation_space)
        super().__init__(venv, observation_space=flat_observation_space(venv.observation_space))

    def reset(self) -> np.ndarray:
        return flatten_observation(self.source_observation_space, self.venv.reset())

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if isinstance(info.get("terminal_observation"), dict):
                info["terminal_observation"] = flatten_observation(self.source_observation_space, info["terminal_observation"])
        return flatten_observation(self.source_observation_space, observations), rewards, dones, infos
