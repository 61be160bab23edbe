"""Runs inside d3rlpy's own venv (it pins gymnasium 1.0.0): d3rlpy's updates per second on random HalfCheetah-shaped
data (obs 17, act 6, batch 256).

    python _d3rlpy_updates.py iql|cql|calql|discrete_cql THREADS STEPS [PRECISION]

IQL with its defaults (2x256); CQL and CalQL with 3x256 actor and critics, 10 sampled actions, d3rlpy's default
Lagrangian conservative weight (5, threshold 10). discrete_cql: DiscreteCQL with its defaults (alpha 1, batch 32,
target copy every 8,000 steps) and a 2x256 encoder, on LunarLander-shaped data (obs 8, 4 actions). Prints one JSON
line. Called by the benchmarks; imports nothing of this project.
"""

import json
import sys
import time

import d3rlpy
import numpy as np
import torch

algo, threads, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
precision = sys.argv[4] if len(sys.argv) > 4 else "highest"
torch.set_num_threads(threads)
torch.set_float32_matmul_precision(precision)
rng = np.random.default_rng(0)
n, obs_dim, act_dim = 100_000, 17, 6
if algo == "discrete_cql":
    obs_dim, n_actions = 8, 4
terminals = np.zeros(n)
timeouts = np.zeros(n)
timeouts[999::1000] = 1
if algo == "discrete_cql":
    actions = rng.integers(0, n_actions, n)
else:
    actions = rng.uniform(-1, 1, (n, act_dim)).astype(np.float32)
dataset = d3rlpy.dataset.MDPDataset(
    observations=rng.standard_normal((n, obs_dim)).astype(np.float32),
    actions=actions,
    rewards=rng.standard_normal(n).astype(np.float32),
    terminals=terminals,
    timeouts=timeouts,
)
if algo == "discrete_cql":
    encoder = d3rlpy.models.VectorEncoderFactory(hidden_units=[256, 256])
    config = d3rlpy.algos.DiscreteCQLConfig(batch_size=32, alpha=1.0, target_update_interval=8000,
                                            encoder_factory=encoder)  # fmt: skip
elif algo == "iql":
    config = d3rlpy.algos.IQLConfig(batch_size=256, expectile=0.7, weight_temp=3.0)
else:
    encoder = d3rlpy.models.VectorEncoderFactory(hidden_units=[256, 256, 256])
    cls = d3rlpy.algos.CalQLConfig if algo == "calql" else d3rlpy.algos.CQLConfig
    config = cls(batch_size=256, n_action_samples=10, actor_encoder_factory=encoder, critic_encoder_factory=encoder)
model = config.create(device="cpu:0")
model.build_with_dataset(dataset)
kwargs = dict(show_progress=False, save_interval=10**9, logger_adapter=d3rlpy.logging.NoopAdapterFactory())
model.fit(dataset, n_steps=20, n_steps_per_epoch=20, **kwargs)  # warm-up
start = time.perf_counter()
model.fit(dataset, n_steps=steps, n_steps_per_epoch=steps, **kwargs)
elapsed = time.perf_counter() - start
print(json.dumps({"library": "d3rlpy", "version": d3rlpy.__version__, "algo": algo, "threads": threads, "steps": steps,
                  "updates_per_s": steps / elapsed}))  # fmt: skip
