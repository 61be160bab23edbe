"""Runs inside d3rlpy's own venv (it pins gymnasium 1.0.0): IQL updates per second on random HalfCheetah-shaped data.

Prints one JSON line. Called by iql_updates.py; not imported by anything.
"""

import json
import sys
import time

import d3rlpy
import numpy as np
import torch

threads, steps = int(sys.argv[1]), int(sys.argv[2])
precision = sys.argv[3] if len(sys.argv) > 3 else "highest"
torch.set_num_threads(threads)
torch.set_float32_matmul_precision(precision)
rng = np.random.default_rng(0)
n, obs_dim, act_dim = 100_000, 17, 6
terminals = np.zeros(n)
timeouts = np.zeros(n)
timeouts[999::1000] = 1
dataset = d3rlpy.dataset.MDPDataset(
    observations=rng.standard_normal((n, obs_dim)).astype(np.float32),
    actions=rng.uniform(-1, 1, (n, act_dim)).astype(np.float32),
    rewards=rng.standard_normal(n).astype(np.float32),
    terminals=terminals,
    timeouts=timeouts,
)
iql = d3rlpy.algos.IQLConfig(batch_size=256, expectile=0.7, weight_temp=3.0).create(device="cpu:0")
iql.build_with_dataset(dataset)
kwargs = dict(show_progress=False, save_interval=10**9, logger_adapter=d3rlpy.logging.NoopAdapterFactory())
iql.fit(dataset, n_steps=50, n_steps_per_epoch=50, **kwargs)  # warm-up
start = time.perf_counter()
iql.fit(dataset, n_steps=steps, n_steps_per_epoch=steps, **kwargs)
elapsed = time.perf_counter() - start
print(
    json.dumps(
        {
            "library": "d3rlpy",
            "version": d3rlpy.__version__,
            "threads": threads,
            "steps": steps,
            "updates_per_s": steps / elapsed,
        }
    )
)
