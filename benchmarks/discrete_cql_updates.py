"""DiscreteCQL gradient updates per second against d3rlpy's DiscreteCQL, on the same data and network, one torch
thread, side by side in one run.

    python benchmarks/discrete_cql_updates.py [--steps 3000] [--pairs 3] [--d3rlpy-python /path/to/d3rlpy-venv/bin/python]

Both sides: LunarLander-shaped random data (obs 8, 4 actions, 100k rows, 1000-step truncated episodes), a 2x256 ReLU
Q network with one output per action, batch 32, alpha 1.0, a hard target copy every 8,000 gradient steps (d3rlpy's
defaults; ours is SB3's ``QNetwork`` with ``net_arch=[256, 256]``), no gradient clipping (d3rlpy's default; ours
clips at 10 by default, as SB3's DQN). Each side is timed over its whole training loop
(sampling, update, bookkeeping), in pairs (ours, then d3rlpy's), and the ratio is given pair by pair. d3rlpy pins
gymnasium 1.0.0, so it runs in its own venv (``python -m venv d3 && d3/bin/pip install torch==2.13.0
d3rlpy==2.8.1``); without one, only this project's figures are printed. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics

import numpy as np
import torch as th
from common import d3rlpy_updates, offline_model_updates
from gymnasium import spaces

from sb3_offline.datasets.layout import PackedLayout
from sb3_offline.datasets.loading import OfflineData
from sb3_offline.discrete import DiscreteCQL

OBS_DIM, N_ACTIONS = 8, 4


def discrete_data(n: int = 100_000, episode_len: int = 1000, seed: int = 0) -> OfflineData:
    """Random transitions with LunarLander's shapes (obs 8, Discrete(4)), 1000-step truncated episodes."""
    rng = np.random.default_rng(seed)
    obs_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    act_space = spaces.Discrete(N_ACTIONS)
    packed = np.zeros((n, PackedLayout.of(obs_space, act_space).width), np.float32)
    data = OfflineData(packed=packed, episode_ends=np.arange(episode_len, n + 1, episode_len),
                       observation_space=obs_space, action_space=act_space, dataset_id=None)  # fmt: skip
    data.observations[:] = rng.standard_normal((n, OBS_DIM))
    data.next_observations[:] = rng.standard_normal((n, OBS_DIM))
    data.actions[:, 0] = rng.integers(0, N_ACTIONS, n)
    data.rewards[:] = rng.standard_normal(n)
    data.truncations[episode_len - 1 :: episode_len] = 1
    return data


def ours(steps: int, data: OfflineData) -> dict:
    th.set_num_threads(1)
    model = DiscreteCQL("MlpPolicy", None, dataset=data, offline_steps=10**9, batch_size=32, cql_alpha=1.0,
                        target_update_interval=8000, policy_kwargs={"net_arch": [256, 256]}, normalize_observations=False,
                        max_grad_norm=None, seed=0, device="cpu")  # fmt: skip
    return {"library": "sb3-offline", "threads": 1, "steps": steps, **offline_model_updates(model, steps, warmup=50)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--d3rlpy-steps", type=int, default=3000)
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--d3rlpy-python", default=os.environ.get("D3RLPY_PYTHON"))
    args = parser.parse_args()
    data = discrete_data()
    pairs = []
    for _ in range(args.pairs):
        pair = {"sb3_offline": ours(args.steps, data)}
        if args.d3rlpy_python:
            pair["d3rlpy"] = d3rlpy_updates(args.d3rlpy_python, "discrete_cql", 1, args.d3rlpy_steps)
            if "updates_per_s" in pair["d3rlpy"]:
                pair["speedup_vs_d3rlpy"] = pair["sb3_offline"]["updates_per_s"] / pair["d3rlpy"]["updates_per_s"]
        pairs.append(pair)
        print(json.dumps(pair), flush=True)
    out = {"benchmark": "discrete_cql_updates", "threads": 1, "batch_size": 32, "net_arch": [256, 256], "pairs": pairs,
           "sb3_offline_updates_per_s": statistics.median(p["sb3_offline"]["updates_per_s"] for p in pairs)}  # fmt: skip
    speedups = [p["speedup_vs_d3rlpy"] for p in pairs if "speedup_vs_d3rlpy" in p]
    if speedups:
        out["speedup_vs_d3rlpy_median"] = statistics.median(speedups)
        out["d3rlpy_updates_per_s"] = statistics.median(p["d3rlpy"]["updates_per_s"] for p in pairs)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
