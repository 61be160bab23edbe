"""The README's main job over several seeds, as JSON: each seed's final score, their mean and spread, and the
dataset's own behaviour score beside them.

    python scripts/main_job.py                       # iql on sb3-offline/pendulum/medium-v0, seeds 0 1 2
    python scripts/main_job.py --algo iql --dataset sb3-offline/pendulum/medium-v0 --seeds 0 1 2 --jobs 2

Each seed is one ``sb3-offline train`` process, the README's command with ``--seed``; by default one at a time
with torch's default threads, so each run's seconds are the README command's time. ``--jobs N`` runs N at once
with one torch thread each (faster in all, but the float rounding, and so the scores, differ a little). The dataset
is built first, once. The figures in the README are printed by this script.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def run_seed(args: argparse.Namespace, seed: int, log_folder: str) -> dict:
    command = [sys.executable, "-m", "sb3_offline.cli", "train", "--algo", args.algo, "--dataset", args.dataset,
               "--seed", str(seed), "--no-progress", "-f", log_folder, *args.extra]  # fmt: skip
    env = dict(os.environ)
    if args.jobs > 1:  # several at once: one torch thread each (two multi-threaded torch processes stall each other)
        command += ["--threads", "1"]
        env["OMP_NUM_THREADS"] = "1"
    start = time.time()
    out = subprocess.run(command, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise RuntimeError(f"seed {seed} failed ({out.returncode}): {out.stderr[-2000:]}")
    folder = out.stdout.strip().splitlines()[-1].removeprefix("run folder: ")
    with open(os.path.join(folder, "result.json")) as f:
        result = json.load(f)
    evaluations = np.load(os.path.join(folder, "evaluations.npz"))
    return {
        "seconds": round(time.time() - start, 1),
        "mean_return": round(result["mean_return"], 1),
        "normalized_score": round(result["normalized_score"], 1),
        "curve": {int(t): round(float(np.mean(r)), 1) for t, r in zip(evaluations["timesteps"], evaluations["results"])},
        "dataset_sha256": result["dataset_fingerprint"]["sha256"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="iql")
    parser.add_argument("--dataset", default="sb3-offline/pendulum/medium-v0")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--jobs", type=int, default=1, help="seeds at once (default 1: each run as the README's)")
    parser.add_argument("-f", "--log-folder", help="keep the run folders here (default: a temporary folder)")
    parser.add_argument("extra", nargs=argparse.REMAINDER, help="after --: more `sb3-offline train` arguments")
    args = parser.parse_args()
    args.extra = [a for a in args.extra if a != "--"]

    from sb3_offline.datasets import load_offline_data, normalized_score

    start = time.time()
    with contextlib.redirect_stdout(sys.stderr):  # a recipe's build log: stdout is the report
        data = load_offline_data(args.dataset)  # builds a recipe once, before the seeds start
    build_seconds = time.time() - start
    behaviour = float(data.episode_returns().mean())
    with tempfile.TemporaryDirectory() as tmp:
        log_folder = args.log_folder or tmp
        with ThreadPoolExecutor(args.jobs) as pool:
            runs = dict(zip(args.seeds, pool.map(lambda s: run_seed(args, s, log_folder), args.seeds)))
    scores = np.array([run["normalized_score"] for run in runs.values()])
    report = {
        "command": f"sb3-offline train --algo {args.algo} --dataset {args.dataset} --seed SEED {' '.join(args.extra)}".strip(),
        "dataset": args.dataset,
        "dataset_sha256": data.metadata.get("sb3_offline_fingerprint", {}).get("sha256"),
        "behaviour": data.metadata.get("sb3_offline_behaviour"),
        "dataset_build_seconds": round(build_seconds, 1),
        "dataset_mean_return": round(behaviour, 1),
        "dataset_normalized_score": round(float(normalized_score(data, behaviour)), 1),
        "seeds": runs,
        "normalized_score_mean": round(float(scores.mean()), 1),
        "normalized_score_std": round(float(scores.std()), 1),
        "normalized_score_min": float(scores.min()),
        "normalized_score_max": float(scores.max()),
        "total_seconds": round(time.time() - start, 1),
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
