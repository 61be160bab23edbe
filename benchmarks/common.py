"""Shared pieces of the benchmarks: synthetic HalfCheetah-shaped data and the machine's measured GEMM peak."""

from __future__ import annotations

import json
import os
import subprocess
import time

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_offline.datasets.layout import PackedLayout
from sb3_offline.datasets.loading import OfflineData

OBS_DIM, ACT_DIM = 17, 6


def synthetic_data(n: int = 100_000, episode_len: int = 1000, seed: int = 0) -> OfflineData:
    """Random transitions with HalfCheetah's shapes (obs 17, act 6), 1000-step truncated episodes."""
    rng = np.random.default_rng(seed)
    obs_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float64)
    act_space = spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)
    packed = np.zeros((n, PackedLayout.of(obs_space, act_space).width), np.float32)
    data = OfflineData(
        packed=packed,
        episode_ends=np.arange(episode_len, n + 1, episode_len),
        observation_space=obs_space,
        action_space=act_space,
        dataset_id=None,
    )
    data.observations[:] = rng.standard_normal((n, OBS_DIM))
    data.next_observations[:] = rng.standard_normal((n, OBS_DIM))
    data.actions[:] = rng.uniform(-1, 1, (n, ACT_DIM))
    data.rewards[:] = rng.standard_normal(n)
    data.truncations[episode_len - 1 :: episode_len] = 1
    return data


def gemm_peak_gflops(threads: int) -> float:
    """The best float32 matmul rate over square sizes 256..2048 at ``threads`` torch threads."""
    th.set_num_threads(threads)
    best = 0.0
    for n in (256, 512, 1024, 2048):
        a, b = th.randn(n, n), th.randn(n, n)
        for _ in range(3):
            a @ b
        reps = max(3, int(2e9 / (2 * n**3)))
        start = time.perf_counter()
        for _ in range(reps):
            a @ b
        best = max(best, 2 * n**3 * reps / (time.perf_counter() - start) / 1e9)
    return best


def count_flops(fn) -> int:
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops()


def d3rlpy_updates(python: str, algo: str, threads: int, steps: int, precision: str = "highest") -> dict:
    """d3rlpy's updates per second for ``algo``, run by ``python`` (a venv with d3rlpy) in a subprocess."""
    script = os.path.join(os.path.dirname(__file__), "_d3rlpy_updates.py")
    args = [python, script, algo, str(threads), str(steps), precision]
    out = subprocess.run(args, capture_output=True, text=True, timeout=3600)
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    return json.loads(lines[-1]) if lines else {"error": out.stderr[-500:]}


def offline_model_updates(model, steps: int, warmup: int = 5) -> dict:
    """Gradient updates per second of an sb3-offline ``model`` over its own offline training loop (``learn``), after
    ``warmup`` steps, and the FLOPs of one update (or why they could not be counted)."""
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    model.learn(warmup)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    rate = steps / (time.perf_counter() - start)
    batch = model.replay_buffer.sample(256)
    try:
        flops = count_flops(lambda: model._gradient_step(batch))
    except Exception as e:  # the counter may not follow a double backward (EDAC's diversity term)
        flops = f"not counted: {type(e).__name__}"
    return {"updates_per_s": rate, "flops_per_update": flops}


def sb3_sac_updates(n_critics: int, net_arch: list[int], steps: int, data: OfflineData) -> dict:
    """SB3's own SAC (``policy_kwargs=dict(n_critics=..., net_arch=...)``) on ``data`` copied into its replay buffer:
    gradient updates per second of ``SAC.train``."""
    import gymnasium as gym
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    class _Spaces(gym.Env):  # HalfCheetah's spaces without MuJoCo (never stepped)
        observation_space, action_space = data.observation_space, data.action_space

    sac = SAC("MlpPolicy", _Spaces(), buffer_size=len(data), seed=0, device="cpu",
              policy_kwargs={"n_critics": n_critics, "net_arch": net_arch})  # fmt: skip
    rb = sac.replay_buffer
    rb.observations[:, 0], rb.next_observations[:, 0] = data.observations, data.next_observations
    rb.actions[:, 0], rb.rewards[:, 0] = data.actions, data.rewards
    rb.dones[:, 0], rb.timeouts[:, 0] = data.truncations, data.truncations
    rb.full = True
    sac.set_logger(configure(None, []))
    sac.train(gradient_steps=5, batch_size=256)
    start = time.perf_counter()
    sac.train(gradient_steps=steps, batch_size=256)
    rate = steps / (time.perf_counter() - start)
    return {"updates_per_s": rate, "flops_per_update": count_flops(lambda: sac.train(gradient_steps=1, batch_size=256))}
