"""``OfflineReplayBuffer.sample(256)`` against SB3's ``ReplayBuffer.sample(256)`` on the same 1M transitions
(obs 17, act 6), CPU, torch threads 1. Prints JSON.

    python benchmarks/sample.py [--transitions 1000000] [--reps 5000]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch as th
from common import synthetic_data
from stable_baselines3.common.buffers import ReplayBuffer

from sb3_offline.common.buffers import OfflineReplayBuffer


def rate(fn, reps: int) -> float:
    for _ in range(100):
        fn()
    start = time.perf_counter()
    for _ in range(reps):
        fn()
    return reps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--transitions", type=int, default=1_000_000)
    parser.add_argument("--reps", type=int, default=5000)
    args = parser.parse_args()
    th.set_num_threads(1)
    data = synthetic_data(args.transitions)
    ours = OfflineReplayBuffer(1, data.observation_space, data.action_space, "cpu", offline_data=data, seed=0)
    sb3 = ReplayBuffer(args.transitions, data.observation_space, data.action_space, "cpu")
    # SB3's arrays filled in bulk (its add() is per transition), the same rows as ours.
    sb3.observations[:, 0] = data.observations
    sb3.next_observations[:, 0] = data.next_observations
    sb3.actions[:, 0] = data.actions
    sb3.rewards[:, 0] = data.rewards
    sb3.dones[:, 0] = np.maximum(data.terminations, data.truncations)
    sb3.timeouts[:, 0] = data.truncations
    sb3.full = True
    results = {}
    for _ in range(2):  # interleaved, best of two
        for name, fn in (("sb3", lambda: sb3.sample(256)), ("sb3_offline", lambda: ours.sample(256))):
            results[name] = max(results.get(name, 0.0), rate(fn, args.reps))
    print(
        json.dumps(
            {
                "benchmark": "sample",
                "transitions": args.transitions,
                "batch_size": 256,
                "sb3_samples_per_s": results["sb3"],
                "sb3_offline_samples_per_s": results["sb3_offline"],
                "speedup": results["sb3_offline"] / results["sb3"],
                "target_speedup_min": 5.0,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
