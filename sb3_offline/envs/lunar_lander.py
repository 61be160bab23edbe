"""LunarLander(Continuous)'s state adapter (box2d: ``pip install -e ".[box2d]"``).

The state is the observation's six continuous entries, in their units: x, y (the helipad at 0), vx, vy, angle and
angular velocity. Setting it moves the whole body as one rigid piece: the lander's position, angle and velocities
are converted to physical units (the inverse of the observation's scaling), and each leg keeps its pose relative to
the lander and takes the velocity of the point where it is (``v + omega x r``). Then one zero-length physics step
updates the contacts, so the legs' ground contacts (the observation's last two entries) come from where the legs
are, not from the state given, and the reward shaping restarts from the new state (the next reward is the change
of shaping from it, as in an episode that reached it).

The seed study's box had contacts in it; here they are not a coordinate of the state but a consequence of the pose.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium.envs.box2d import lunar_lander as ll

from sb3_offline.envs.classic import _box
from sb3_offline.envs.state import StateAdapter, register_adapter

_HALF_W = ll.VIEWPORT_W / ll.SCALE / 2
_HALF_H = ll.VIEWPORT_H / ll.SCALE / 2


def observation(env) -> np.ndarray:
    """LunarLander's observation of its current state (the formula of its ``step``)."""
    pos, vel = env.lander.position, env.lander.linearVelocity
    return np.array(
        [
            (pos.x - _HALF_W) / _HALF_W,
            (pos.y - (env.helipad_y + ll.LEG_DOWN / ll.SCALE)) / _HALF_H,
            vel.x * _HALF_W / ll.FPS,
            vel.y * _HALF_H / ll.FPS,
            env.lander.angle,
            20.0 * env.lander.angularVelocity / ll.FPS,
            1.0 if env.legs[0].ground_contact else 0.0,
            1.0 if env.legs[1].ground_contact else 0.0,
        ],
        dtype=np.float32,
    )


def shaping(obs: np.ndarray) -> float:
    """LunarLander's reward shaping of an observation (distance, speed, tilt, leg contacts)."""
    s = obs.astype(np.float64)
    return float(
        -100 * np.sqrt(s[0] ** 2 + s[1] ** 2) - 100 * np.sqrt(s[2] ** 2 + s[3] ** 2) - 100 * abs(s[4]) + 10 * s[6] + 10 * s[7]
    )


class LunarLanderAdapter(StateAdapter):
    """See the module's docstring. The box is the seed study's: x, y in [-2.5, 2.5], vx, vy in [-10, 10], angle in
    [-2 pi, 2 pi], angular velocity in [-10, 10] (observation units)."""

    env_class = ll.LunarLander
    env_id = "LunarLanderContinuous-v3"
    state_space = _box([-2.5, -2.5, -10.0, -10.0, -2 * math.pi, -10.0], [2.5, 2.5, 10.0, 10.0, 2 * math.pi, 10.0])

    def get_state(self, env) -> np.ndarray:
        return observation(env)[:6].astype(np.float64)

    def set_state(self, env, state) -> np.ndarray:
        if env.lander is None:
            raise RuntimeError("call reset() before set_state(): the lander and its terrain are made by reset")
        x, y, vx, vy, angle, omega = (float(v) for v in state)
        lander = env.lander
        # Each leg's pose in the lander's frame, before the lander moves.
        legs = [(leg, lander.GetLocalPoint(leg.position), leg.angle - lander.angle) for leg in env.legs]
        position = (x * _HALF_W + _HALF_W, y * _HALF_H + env.helipad_y + ll.LEG_DOWN / ll.SCALE)
        lander.transform = (position, angle)
        lander.linearVelocity = (vx * ll.FPS / _HALF_W, vy * ll.FPS / _HALF_H)
        lander.angularVelocity = omega * ll.FPS / 20.0
        for leg, local, relative_angle in legs:
            leg.transform = (lander.GetWorldPoint(local), angle + relative_angle)
            leg.linearVelocity = lander.GetLinearVelocityFromWorldPoint(leg.position)
            leg.angularVelocity = lander.angularVelocity
        for body in (lander, *env.legs):
            body.awake = True
        env.game_over = False
        env.world.Step(0.0, 0, 0)  # no motion: only the contacts (legs touching the ground, or the body: game over)
        obs = observation(env)
        env.prev_shaping = shaping(obs)
        return obs


register_adapter(LunarLanderAdapter())
