"""CQL / Cal-QL gradient updates per second on HalfCheetah shapes (obs 17, act 6, batch 256, 3x256 actor and twin
critic, 10 sampled actions of each kind), torch threads 1 and 2, against d3rlpy's CQL and CalQL on the same machine
in the same run. Both sides use the Lagrangian conservative weight (d3rlpy's default: weight 5, threshold 10).

    python benchmarks/calql_updates.py [--steps 300] [--d3rlpy-steps 150] [--d3rlpy-python /path/to/venv/bin/python]

d3rlpy pins gymnasium 1.0.0, so it runs in its own venv (see iql_updates.py); without one, only this project's
figures are printed. Both sides are timed over their whole training loop. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os

import torch as th
from common import d3rlpy_updates, gemm_peak_gflops, offline_model_updates, synthetic_data

from sb3_offline import CQL, CalQL


def ours(cls, threads: int, steps: int, data) -> dict:
    th.set_num_threads(threads)
    model = cls("MlpPolicy", None, dataset=data, offline_steps=10**9, n_actions=10, cql_alpha=5.0, lagrange=True,
                target_action_gap=10.0, seed=0, device="cpu", policy_kwargs={"net_arch": [256, 256, 256]})  # fmt: skip
    return offline_model_updates(model, steps, warmup=10)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--d3rlpy-steps", type=int, default=150)
    parser.add_argument("--d3rlpy-python", default=os.environ.get("D3RLPY_PYTHON"))
    args = parser.parse_args()
    data = synthetic_data()
    results = []
    for threads in (1, 2):
        peak = gemm_peak_gflops(threads)
        for name, cls in (("cql", CQL), ("calql", CalQL)):
            row = {
                "threads": threads,
                "algo": name,
                "gemm_peak_gflops": peak,
                "sb3_offline": ours(cls, threads, args.steps, data),
            }
            mine = row["sb3_offline"]
            mine["fraction_of_peak"] = mine["flops_per_update"] * mine["updates_per_s"] / (peak * 1e9)
            if args.d3rlpy_python:
                row["d3rlpy"] = d3rlpy_updates(args.d3rlpy_python, name, threads, args.d3rlpy_steps)
                if "updates_per_s" in row["d3rlpy"]:
                    row["speedup_vs_d3rlpy"] = mine["updates_per_s"] / row["d3rlpy"]["updates_per_s"]
            results.append(row)
            print(json.dumps(row), flush=True)
    print(json.dumps({"benchmark": "calql_updates", "results": results}, indent=2))


if __name__ == "__main__":
    main()
