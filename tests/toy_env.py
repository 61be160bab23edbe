"""A tiny env for the tests (importable by id: the dataset stores its entry point as a string)."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ToyEnv(gym.Env):
    """1-D walk with asymmetric action bounds [-3, 1]; terminates past +/-2, truncated at 12 steps by TimeLimit.

    obs = [position, step / 10]; reward = position. Small, fast, and it exercises both kinds of episode end.
    """

    observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = spaces.Box(np.array([-3.0], np.float32), np.array([1.0], np.float32))

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = float(self.np_random.uniform(-0.5, 0.5)), 0
        return self._obs(), {}

    def _obs(self):
        return np.array([self.pos, self.t / 10], dtype=np.float32)

    def step(self, action):
        self.pos += 0.5 * float(np.clip(action[0], -3, 1))
        self.t += 1
        return self._obs(), self.pos, abs(self.pos) > 2.0, False, {}
