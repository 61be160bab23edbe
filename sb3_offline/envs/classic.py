"""Pendulum, MountainCarContinuous and a continuous-action CartPole, with their state adapters."""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv
from gymnasium.envs.classic_control.pendulum import PendulumEnv

from sb3_offline.envs.state import StateAdapter, register_adapter

CONTINUOUS_CARTPOLE_ID = "sb3-offline/ContinuousCartPole-v0"


def _box(low, high) -> spaces.Box:
    return spaces.Box(np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64), dtype=np.float64)


class ContinuousCartPoleEnv(CartPoleEnv):
    """Gymnasium's CartPole with one continuous action in [-1, 1]: the force is ``action * force_mag`` (10 N).

    The rest is CartPole's: the Euler step of the cart-pole equations (Barto, Sutton and Anderson, 1983) with
    gymnasium's constants, reward 1 per step, termination beyond |x| > 2.4 or |theta| > 12 degrees; registered with
    a 500-step limit.
    """

    def __init__(self, render_mode: str | None = None):
        super().__init__(render_mode=render_mode)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def step(self, action):
        assert self.state is not None, "call reset before step"
        force = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0)) * self.force_mag
        x, x_dot, theta, theta_dot = self.state
        cos, sin = math.cos(theta), math.sin(theta)
        temp = (force + self.polemass_length * theta_dot**2 * sin) / self.total_mass
        theta_acc = (self.gravity * sin - cos * temp) / (
            self.length * (4.0 / 3.0 - self.masspole * cos**2 / self.total_mass)
        )
        x_acc = temp - self.polemass_length * theta_acc * cos / self.total_mass
        if self.kinematics_integrator == "euler":
            x, x_dot = x + self.tau * x_dot, x_dot + self.tau * x_acc
            theta, theta_dot = theta + self.tau * theta_dot, theta_dot + self.tau * theta_acc
        else:  # semi-implicit Euler
            x_dot = x_dot + self.tau * x_acc
            x = x + self.tau * x_dot
            theta_dot = theta_dot + self.tau * theta_acc
            theta = theta + self.tau * theta_dot
        self.state = np.array((x, x_dot, theta, theta_dot), dtype=np.float64)
        terminated = bool(
            x < -self.x_threshold or x > self.x_threshold or theta < -self.theta_threshold_radians
            or theta > self.theta_threshold_radians
        )  # fmt: skip
        if self.render_mode == "human":
            self.render()
        return np.array(self.state, dtype=np.float32), 1.0, terminated, False, {}


class PendulumAdapter(StateAdapter):
    """Pendulum's state (theta, theta_dot); the observation is (cos theta, sin theta, theta_dot)."""

    env_class = PendulumEnv
    env_id = "Pendulum-v1"
    state_space = _box([-math.pi, -8.0], [math.pi, 8.0])

    def get_state(self, env) -> np.ndarray:
        return np.array(env.state, dtype=np.float64)

    def set_state(self, env, state) -> np.ndarray:
        env.state = np.array(state, dtype=np.float64)
        env.last_u = None
        return env._get_obs()


class MountainCarAdapter(StateAdapter):
    """MountainCarContinuous's state (position, velocity), which is its observation."""

    env_class = Continuous_MountainCarEnv
    env_id = "MountainCarContinuous-v0"
    state_space = _box([-1.2, -0.07], [0.6, 0.07])

    def get_state(self, env) -> np.ndarray:
        return np.array(env.state, dtype=np.float64)

    def set_state(self, env, state) -> np.ndarray:
        env.state = np.array(state, dtype=np.float64)
        return np.array(env.state, dtype=np.float32)


class CartPoleAdapter(StateAdapter):
    """CartPole's state (x, x_dot, theta, theta_dot), which is its observation (continuous or discrete actions)."""

    env_class = CartPoleEnv
    env_id = CONTINUOUS_CARTPOLE_ID  # CartPole-v1 is settable too, but its actions are discrete
    state_space = _box([-4.8, -8.0, -0.418, -8.0], [4.8, 8.0, 0.418, 8.0])

    def get_state(self, env) -> np.ndarray:
        return np.array(env.state, dtype=np.float64)

    def set_state(self, env, state) -> np.ndarray:
        env.state = np.array(state, dtype=np.float64)
        env.steps_beyond_terminated = None
        return np.array(env.state, dtype=np.float32)


for _adapter in (PendulumAdapter(), MountainCarAdapter(), CartPoleAdapter()):
    register_adapter(_adapter)

__all__ = ["CONTINUOUS_CARTPOLE_ID", "CartPoleAdapter", "ContinuousCartPoleEnv", "MountainCarAdapter", "PendulumAdapter"]
