"""SAC-N / EDAC gradient updates per second on HalfCheetah shapes (obs 17, act 6, batch 256, 3x256), torch threads
1 and 2, N in {2, 10, 50}, against SB3's own SAC with ``policy_kwargs=dict(n_critics=N, net_arch=[256] * 3)`` on the
same data, all in one run; EDAC at N = 10 with its FLOPs per update against the measured GEMM peak; and the peak RSS
of SAC-N at N = 500. Prints JSON.

    python benchmarks/edac_updates.py [--steps 60] [--ns 2 10 50] [--skip-memory]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys

import numpy as np
import torch as th
from common import gemm_peak_gflops, offline_model_updates, sb3_sac_updates, synthetic_data

from sb3_offline import EDAC, SACN

ARCH = [256, 256, 256]


def ours(cls, n: int, steps: int, data) -> dict:
    model = cls("MlpPolicy", None, dataset=data, n_critics=n, offline_steps=10**9, seed=0, device="cpu",
                policy_kwargs={"net_arch": ARCH})  # fmt: skip
    return offline_model_updates(model, steps)


def peak_rss_sacn(n: int, steps: int) -> dict:
    """Runs in a subprocess: SAC-N with N critics trained a few steps; the process's peak RSS."""
    data = synthetic_data(100_000)
    ours(SACN, n, steps, data)
    return {"n_critics": n, "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--ns", type=int, nargs="+", default=[2, 10, 50])
    parser.add_argument("--skip-memory", action="store_true")
    parser.add_argument("--memory-child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_child:
        th.set_num_threads(2)
        print(json.dumps(peak_rss_sacn(args.memory_child, 3)))
        return
    data = synthetic_data(100_000)
    results = []
    for threads in (1, 2):
        th.set_num_threads(threads)
        peak = gemm_peak_gflops(threads)
        for n in args.ns:
            steps = max(5, args.steps * 10 // max(n, 10))
            row = {"threads": threads, "n_critics": n, "steps": steps, "sb3_sac": sb3_sac_updates(n, ARCH, steps, data),
                   "sacn": ours(SACN, n, steps, data)}  # fmt: skip
            row["speedup_sacn_vs_sb3"] = row["sacn"]["updates_per_s"] / row["sb3_sac"]["updates_per_s"]
            if n == 10:
                row["edac"] = edac = ours(EDAC, n, steps, data)
                row["edac_over_sacn_update_time"] = row["sacn"]["updates_per_s"] / edac["updates_per_s"]
                if isinstance(edac["flops_per_update"], int):
                    edac["fraction_of_peak"] = edac["flops_per_update"] * edac["updates_per_s"] / (peak * 1e9)
            row["gemm_peak_gflops"] = peak
            results.append(row)
            print(json.dumps(row), flush=True)
    summary = {"benchmark": "edac_updates", "results": results, "seed_edac_over_sac_epoch_time": 30.8 / 21.4}
    if not args.skip_memory:
        out = subprocess.run([sys.executable, __file__, "--memory-child", "500"], capture_output=True, text=True)
        lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
        summary["sacn_500_memory"] = json.loads(lines[-1]) if lines else {"error": out.stderr[-500:]}
    print(json.dumps(summary, indent=2, default=float))


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
