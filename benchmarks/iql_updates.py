"""IQL gradient updates per second (obs 17, act 6, batch 256, 2x256), torch threads 1 and 2, against d3rlpy's IQL
on the same machine in the same run, and the fraction of the measured GEMM peak that an update reaches.

    python benchmarks/iql_updates.py [--steps 2000] [--d3rlpy-python /path/to/d3rlpy-venv/bin/python]
        [--matmul-precision highest|high|medium]

``--matmul-precision medium`` sets ``torch.set_float32_matmul_precision("medium")`` on both sides: on CPUs with AMX
(bf16) it runs float32 matmuls in bf16, the CPU counterpart of TF32 on GPUs; the GEMM peak is then measured with it.

d3rlpy pins gymnasium 1.0.0, so it runs in its own venv (`python -m venv d3 && d3/bin/pip install torch==2.13.0
d3rlpy==2.8.1`); without one, only this project's figures are printed. Both sides are timed over their whole
training loop (sampling, update, bookkeeping). Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import torch as th
from common import count_flops, d3rlpy_updates, gemm_peak_gflops, synthetic_data
from stable_baselines3.common.logger import configure

from sb3_offline import IQL


def ours(threads: int, steps: int, data, compiled: bool = False) -> dict:
    th.set_num_threads(threads)
    model = IQL(
        "MlpPolicy", None, dataset=data, offline_steps=10**9, batch_size=256, seed=0, device="cpu", torch_compile=compiled
    )
    model.set_logger(configure(None, []))
    model.learn(50)  # warm-up (and compilation)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    rate = steps / (time.perf_counter() - start)
    batch = model.replay_buffer.sample(256)
    flops = count_flops(lambda: model._gradient_step(batch))  # eager, so every op is seen
    name = "sb3-offline (torch_compile=True)" if compiled else "sb3-offline"
    return {"library": name, "threads": threads, "steps": steps, "updates_per_s": rate, "flops_per_update": flops}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--d3rlpy-steps", type=int, default=500)
    parser.add_argument("--d3rlpy-python", default=os.environ.get("D3RLPY_PYTHON"))
    parser.add_argument("--matmul-precision", default="highest", choices=["highest", "high", "medium"])
    args = parser.parse_args()
    th.set_float32_matmul_precision(args.matmul_precision)
    data = synthetic_data()
    results = []
    for threads in (1, 2):
        peak = gemm_peak_gflops(threads)
        row = {"threads": threads, "matmul_precision": args.matmul_precision, "gemm_peak_gflops": peak}
        if args.d3rlpy_python:
            row["d3rlpy"] = d3rlpy_updates(args.d3rlpy_python, "iql", threads, args.d3rlpy_steps, args.matmul_precision)
        for key, compiled in (("sb3_offline", False), ("sb3_offline_compiled", True)):
            mine = ours(threads, args.steps, data, compiled)
            # FLOPs as counted in eager mode (the compiled step does the same arithmetic).
            mine["fraction_of_peak"] = mine["flops_per_update"] * mine["updates_per_s"] / (peak * 1e9)
            row[key] = mine
            if "updates_per_s" in row.get("d3rlpy", {}):
                speedup = mine["updates_per_s"] / row["d3rlpy"]["updates_per_s"]
                row[f"speedup_vs_d3rlpy{'_compiled' if compiled else ''}"] = speedup
        results.append(row)
        print(json.dumps(row), flush=True)
    print(json.dumps({"benchmark": "iql_updates", "results": results}, indent=2))


if __name__ == "__main__":
    main()
