"""Shared fixtures: every test writes datasets under a temporary MINARI_DATASETS_PATH, never the user's."""

from __future__ import annotations

import os
import tempfile

import gymnasium as gym
import pytest
import torch

# One torch thread per test process, and for the processes tests start: two threads stall beside a busy core, and
# CI machines run the suite beside other work.
os.environ.setdefault("OMP_NUM_THREADS", "1")
torch.set_num_threads(1)

_ROOT = tempfile.mkdtemp(prefix="sb3-offline-tests-")
os.environ["MINARI_DATASETS_PATH"] = _ROOT
os.environ.setdefault("MPLBACKEND", "Agg")

PENDULUM_MEDIUM = "sb3-offline/pendulum/medium-v0"


gym.register("ToyWalk-v0", entry_point="toy_env:ToyEnv", max_episode_steps=12)
# A PointMaze-like goal env with Dict observations (observation, achieved_goal, desired_goal): see test_published.py.
gym.register("ToyGoal-v0", entry_point="toy_env:ToyGoalEnv", max_episode_steps=50)
gym.register("ToyChain-v0", entry_point="toy_env:ToyChainEnv", max_episode_steps=50)
# A reach towards a goal side that small networks learn in a few hundred steps: the fast learning checks (test_learning.py).
gym.register("ToyReach-v0", entry_point="toy_env:ToyReachEnv", max_episode_steps=25)
gym.register("ToyReachDiscrete-v0", entry_point="toy_env:ToyReachEnv", max_episode_steps=25, kwargs={"discrete": True})
# MiniGrid's Dict layout (direction, a 7x7x3 image, a mission text) with Discrete actions: see test_discrete.py.
gym.register("ToyGrid-v0", entry_point="toy_env:ToyGridEnv", max_episode_steps=30)
# Atari's frames (RGB uint8, [H, W, 3]) with Discrete actions: see test_discrete.py.
gym.register("ToyAtari-v0", entry_point="toy_env:ToyAtariEnv", max_episode_steps=30)


@pytest.fixture(scope="session")
def minari_root():
    return _ROOT


@pytest.fixture(scope="session")
def toy_dataset(minari_root):
    """A random-policy dataset of ToyWalk with terminations, truncations and a cut last episode."""
    from sb3_offline.datasets import collect_dataset

    return collect_dataset(
        "tests/toywalk/random-v0", "ToyWalk-v0", "random", n_steps=500, seed=3, ref_min_score=-5.0, ref_max_score=5.0
    )


@pytest.fixture(scope="session")
def pendulum_small(minari_root):
    """2,000 random Pendulum transitions: enough to run every code path quickly."""
    from sb3_offline.datasets import collect_dataset

    return collect_dataset("tests/pendulum/random-v0", "Pendulum-v1", "random", n_steps=2000, seed=0, ref_max_score=-150.0)


@pytest.fixture(scope="session")
def cartpole_random(minari_root):
    """1,000 random CartPole-v1 transitions (Discrete(2) actions)."""
    from sb3_offline.datasets import collect_dataset

    return collect_dataset("tests/cartpole/random-v0", "CartPole-v1", "random", n_steps=1000, seed=0)


@pytest.fixture(scope="session")
def pendulum_medium(minari_root):
    """The project's Pendulum medium recipe, collected from the pinned behaviour (about 20 s on 2 cores)."""
    from sb3_offline.datasets import make_dataset

    return make_dataset(PENDULUM_MEDIUM, verbose=0)


@pytest.fixture(scope="session")
def pendulum_random_recipe(pendulum_medium):
    """The project's Pendulum random recipe (after the medium one: it reuses the behaviour run's reference scores)."""
    from sb3_offline.datasets import make_dataset

    return make_dataset("sb3-offline/pendulum/random-v0", verbose=0)
