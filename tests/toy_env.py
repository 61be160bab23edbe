"""A tiny env for the tests (importable by id: the dataset stores its entry point as a string)."""

import string

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy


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


class ToyGoalEnv(gym.Env):
    """A PointMaze-like goal-conditioned env: a point in the plane, pushed by 2-D actions, must reach a goal.

    Dict observations as in gymnasium-robotics: ``observation`` = [x, y, vx, vy], ``achieved_goal`` = [x, y],
    ``desired_goal`` = the goal; reward = -distance to the goal; terminates within 0.1 of it (registered with a
    50-step limit). ``info["success"]`` at reset and at every step.
    """

    observation_space = spaces.Dict(
        {
            "observation": spaces.Box(-np.inf, np.inf, (4,), np.float64),
            "achieved_goal": spaces.Box(-np.inf, np.inf, (2,), np.float64),
            "desired_goal": spaces.Box(-np.inf, np.inf, (2,), np.float64),
        }
    )
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = self.np_random.uniform(-1, 1, 2)
        self.vel = np.zeros(2)
        self.goal = self.np_random.uniform(-1, 1, 2)
        return self._obs(), {"success": False}

    def _obs(self):
        return {
            "observation": np.concatenate([self.pos, self.vel]),
            "achieved_goal": self.pos.copy(),
            "desired_goal": self.goal.copy(),
        }

    def step(self, action):
        self.vel = 0.5 * self.vel + 0.1 * np.clip(np.asarray(action, np.float64), -1, 1)
        self.pos = self.pos + self.vel
        distance = float(np.linalg.norm(self.pos - self.goal))
        success = distance < 0.1
        return self._obs(), -distance, success, False, {"success": success}


class StepCounter(gym.Wrapper):
    """Counts the steps of every env it wraps (a yml ``env_wrapper`` that tests can see at work)."""

    steps = 0

    def step(self, action):
        StepCounter.steps += 1
        return super().step(action)


class ToyChainEnv(gym.Env):
    """A chain with a known value: x starts in [0, 0.04], moves by ``0.1 + 0.05 a`` (a in [-1, 1]), pays ``1 - a^2``
    and terminates once x >= 0.95. The constant action 0 takes 10 steps (discounted return ``sum_{t<10} gamma^t``);
    the constant action 0.8 takes 7 steps at 0.36 each."""

    observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(0.0, 0.04))
        return np.array([self.x], np.float32), {}

    def step(self, action):
        a = float(np.clip(action[0], -1, 1))
        self.x += 0.1 + 0.05 * a
        return np.array([self.x], np.float32), 1.0 - a * a, self.x >= 0.95, False, {}


class ConstantPolicy(BasePolicy):
    """A fixed policy that always takes ``action`` (in [-1, 1]): a policy whose true value is known."""

    def __init__(self, observation_space, action_space, lr_schedule=None, action: float = 0.0, **kwargs):
        super().__init__(observation_space, action_space, squash_output=True, **kwargs)
        self.action = action

    def _predict(self, observation, deterministic=False):
        return th.full((observation.shape[0], *self.action_space.shape), self.action, device=observation.device)

    def forward(self, obs, deterministic=False):
        return self._predict(obs, deterministic)

    def _get_constructor_parameters(self):
        return {**super()._get_constructor_parameters(), "action": self.action}


class ToyGridEnv(gym.Env):
    """MiniGrid's observation layout without MiniGrid: ``Dict(direction Discrete(4), image Box(0, 255, (7, 7, 3),
    uint8), mission Text)``, actions Discrete(3) (turn left, turn right, forward), as ``MiniGrid-FourRooms-v0``.

    The agent walks a 5x5 room from a corner to the goal in the other corner (reward ``1 - 0.9 t / 30`` on reaching
    it, as MiniGrid pays). The image is a symbolic view: channel 0 holds the agent's cell (10) and the goal's (8).
    ``mission`` is the constant "get to the green goal square" unless ``missions`` gives several to draw from.
    """

    observation_space = spaces.Dict(
        {
            "direction": spaces.Discrete(4),
            "image": spaces.Box(0, 255, (7, 7, 3), np.uint8),
            "mission": spaces.Text(max_length=40, charset=string.ascii_lowercase + " "),
        }
    )
    action_space = spaces.Discrete(3)

    def __init__(self, missions=("get to the green goal square",)):
        self.missions = tuple(missions)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.dir, self.t = np.array([0, 0]), 0, 0
        self.mission = self.missions[int(self.np_random.integers(len(self.missions)))]
        return self._obs(), {}

    def _obs(self):
        image = np.zeros((7, 7, 3), np.uint8)
        image[4, 4, 0] = 8
        image[self.pos[0], self.pos[1], 0] = 10
        return {"direction": self.dir, "image": image, "mission": self.mission}

    def step(self, action):
        self.t += 1
        if action == 0:
            self.dir = (self.dir - 1) % 4
        elif action == 1:
            self.dir = (self.dir + 1) % 4
        else:
            move = [(0, 1), (1, 0), (0, -1), (-1, 0)][self.dir]
            self.pos = np.clip(self.pos + move, 0, 4)
        done = bool((self.pos == 4).all())
        return self._obs(), (1.0 - 0.9 * self.t / 30) if done else 0.0, done, False, {}


class ToyAtariEnv(gym.Env):
    """Atari's published observation layout without ALE: raw RGB frames ``Box(0, 255, (H, W, 3), uint8)`` (the
    Minari ``atari/*`` datasets: (210, 160, 3)) and Discrete actions (0 stay, 1 left, 2 right).

    A bright 4x4 square sits in a row of ``width // 4`` cells; the goal is the rightmost cell. The frame shows the
    square (red channel) and the goal (green channel); reward 1 on reaching the goal, which ends the episode, else 0.
    """

    action_space = spaces.Discrete(3)

    def __init__(self, shape=(44, 44, 3)):
        self.shape = tuple(shape)
        self.observation_space = spaces.Box(0, 255, self.shape, np.uint8)
        self.cells = self.shape[1] // 4

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.cell = int(self.np_random.integers(self.cells - 1))
        return self._obs(), {}

    def _obs(self):
        frame = np.zeros(self.shape, np.uint8)
        row = self.shape[0] // 2
        frame[row : row + 4, 4 * (self.cells - 1) : 4 * self.cells, 1] = 200
        frame[row : row + 4, 4 * self.cell : 4 * self.cell + 4, 0] = 255
        return frame

    def step(self, action):
        self.cell = int(np.clip(self.cell + (0, -1, 1)[int(action)], 0, self.cells - 1))
        done = self.cell == self.cells - 1
        return self._obs(), float(done), done, False, {}


class ToyReachEnv(gym.Env):
    """A 1-D reach towards a goal side: the observation is ``[x, g]``, x starts in [-0.5, 0.5], the goal side g is -1
    or +1 (drawn at reset, or ``reset(options={"goal": g})``), x moves by ``0.15 a`` (a clipped to [-1, 1], x to
    [-1, 1]) and each step pays ``g x``. Reaching the far edge of the wrong side, ``g x <= -0.95``, ends the episode
    with 2 more taken off (registered with a 25-step limit). The best policy heads for its goal at full speed; a
    policy that ignores g (a fixed push) does well on one side and badly on the other. ``discrete=True``
    (``ToyReachDiscrete-v0``): actions 0, 1, 2 move by -0.15, 0, +0.15."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def __init__(self, discrete: bool = False):
        self.discrete = discrete
        self.action_space = spaces.Discrete(3) if discrete else spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-0.5, 0.5))
        goal = (options or {}).get("goal")
        self.g = float(goal) if goal is not None else float(self.np_random.choice([-1.0, 1.0]))
        return self._obs(), {}

    def _obs(self):
        return np.array([self.x, self.g], np.float32)

    def step(self, action):
        a = float(action) - 1.0 if self.discrete else float(np.clip(np.asarray(action).reshape(-1)[0], -1, 1))
        self.x = float(np.clip(self.x + 0.15 * a, -1.0, 1.0))
        lost = self.g * self.x <= -0.95
        return self._obs(), self.g * self.x - 2.0 * lost, lost, False, {}
