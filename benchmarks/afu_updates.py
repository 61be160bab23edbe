"""AFU gradient updates per second on HalfCheetah shapes (obs 17, act 6, batch 256, 2x256), torch threads 1 and 2,
side by side in one run with SB3's own SAC (2x256, twin Q) on the same data: AFU has more networks (Q, 2 V, 2 A
against 2 Q) and must still reach SAC's rate. Both are timed over their training loops. Prints JSON.

    python benchmarks/afu_updates.py [--steps 400] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json

import torch as th
from common import gemm_peak_gflops, offline_model_updates, sb3_sac_updates, synthetic_data

from sb3_offline import AFU

ARCH = [256, 256]


def ours(variant: str, steps: int, data) -> dict:
    model = AFU("MlpPolicy", None, dataset=data, variant=variant, offline_steps=10**9, seed=0, device="cpu",
                policy_kwargs={"net_arch": ARCH})  # fmt: skip
    return offline_model_updates(model, steps)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--rounds", type=int, default=3, help="interleaved repetitions; the best of each is kept")
    args = parser.parse_args()
    data = synthetic_data(100_000)
    results = []
    for threads in (1, 2):
        th.set_num_threads(threads)
        peak = gemm_peak_gflops(threads)
        best: dict[str, dict] = {}
        for _ in range(args.rounds):  # interleaved, so drift on a shared machine hits both sides alike
            runs = {"sb3_sac": sb3_sac_updates(2, ARCH, args.steps, data), "afu_alpha": ours("alpha", args.steps, data),
                    "afu_beta": ours("beta", args.steps, data)}  # fmt: skip
            for key, run in runs.items():
                if key not in best or run["updates_per_s"] > best[key]["updates_per_s"]:
                    best[key] = run
        row = {"threads": threads, "steps": args.steps, "gemm_peak_gflops": peak, **best}
        for key in ("afu_alpha", "afu_beta"):
            row[f"{key}_vs_sb3_sac"] = best[key]["updates_per_s"] / best["sb3_sac"]["updates_per_s"]
            row[f"{key}_flops_vs_sb3_sac"] = best[key]["flops_per_update"] / best["sb3_sac"]["flops_per_update"]
        results.append(row)
        print(json.dumps(row), flush=True)
    print(json.dumps({"benchmark": "afu_updates", "results": results}, indent=2))


if __name__ == "__main__":
    main()
