"""How often the uniform protocol's transitions leave the observation space, per env.

    python scripts/uniform_bounds.py --transitions 100000

draws transitions exactly as the protocol does (:class:`sb3_offline.experiments.uniform.UniformTransitions`: a state
uniform in the env's state box, a uniform action, one step) and prints one JSON line per env: the share of drawn
observations and of next observations outside the observation space's bounds, and the largest excess per
dimension, and the share of the transitions leaving it that are terminal (a terminal transition's next
observation enters no TD target). CartPole's box is the observation space's own (|x| <= 4.8, |theta| <= 0.418 rad):
a state near its edge with a velocity pointing out steps beyond it, so the next observation of such a transition
lies outside the space (gymnasium's env checker warns; the transition is stored as it is).
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import sb3_offline.envs  # noqa: F401 - registers the continuous CartPole
from sb3_offline.envs import CONTINUOUS_CARTPOLE_ID
from sb3_offline.experiments.uniform import UNIFORM_OBSERVATION, UniformTransitions

ENVS = ("Pendulum-v1", "MountainCarContinuous-v0", CONTINUOUS_CARTPOLE_ID, "LunarLanderContinuous-v3")


def outside(space: gym.spaces.Box, rows: np.ndarray) -> tuple[float, list[float]]:
    over = np.maximum(rows - space.high, space.low - rows)  # > 0 where a value is out of its bound
    over = np.where(np.isfinite(over), over, 0.0)
    return float((over > 0).any(axis=1).mean()), [round(float(v), 4) for v in np.maximum(over.max(axis=0), 0.0)]


def measure(env_id: str, transitions: int, seed: int) -> dict:
    env = UniformTransitions(gym.make(env_id).unwrapped)
    env.reset(seed=seed)
    observations, next_observations, ends = [], [], []
    for _ in range(transitions):
        next_obs, _, terminated, _, info = env.step(None)
        observations.append(info[UNIFORM_OBSERVATION])
        next_observations.append(next_obs)
        ends.append(terminated)
    space = env.observation_space
    share, excess = outside(space, np.asarray(observations, dtype=np.float64))
    next_rows = np.asarray(next_observations, dtype=np.float64)
    next_share, next_excess = outside(space, next_rows)
    over = np.where(np.isfinite(space.high), np.maximum(next_rows - space.high, space.low - next_rows), 0.0)
    out = (over > 0).any(axis=1)
    terminal = round(float(np.asarray(ends)[out].mean()), 4) if out.any() else None
    return {"env": env_id, "transitions": transitions, "observations_outside": round(share, 4),
            "next_observations_outside": round(next_share, 4), "of_those_terminal": terminal,
            "largest_excess_next": next_excess}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--transitions", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    args = parser.parse_args()
    for env_id in args.envs:
        try:
            print(json.dumps(measure(env_id, args.transitions, args.seed)))
        except gym.error.DependencyNotInstalled as e:  # LunarLander without box2d
            print(json.dumps({"env": env_id, "skipped": str(e)}))


if __name__ == "__main__":
    main()
