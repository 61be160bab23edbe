"""Offline-to-online curves over several seeds, as JSON: for each seed the score at the switch (the last offline
evaluation), the lowest online evaluation, the final one and the dip (how far the online phase fell below the
switch score), then their means. The Cal-QL and IQL docs pages' offline-to-online figures are printed by it.

    python scripts/offline_to_online.py --algo calql --dataset sb3-offline/pendulum/medium-replay-v0 \\
        --offline-steps 10000 --online-steps 10000 --eval-freq 1000 --seeds 0 1 2 --jobs 2

Each seed is one ``sb3-offline train`` run (see ``scripts/main_job.py``); everything else comes from the packaged
yml for the dataset, with ``-- -params key:value`` to override it. Scores are D4RL-normalized (0 = the dataset's
reference minimum, 100 = its reference maximum).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from main_job import run_seed  # noqa: E402


def summarize(curve: dict[int, float], offline_steps: int) -> dict[str, float]:
    """Score at the switch, lowest and final online score, and the dip below the switch score (>= 0)."""
    offline = [score for t, score in curve.items() if t <= offline_steps]
    online = [score for t, score in curve.items() if t > offline_steps]
    switch = offline[-1]
    lowest = min(online) if online else switch
    return {
        "at_switch": switch,
        "lowest_online": lowest,
        "final": online[-1] if online else switch,
        "dip": round(max(0.0, switch - lowest), 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", required=True)
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--offline-steps", type=int, required=True)
    parser.add_argument("--online-steps", type=int, required=True)
    parser.add_argument("--eval-freq", type=int, default=1000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("extra", nargs=argparse.REMAINDER, help="after --: more `sb3-offline train` arguments")
    args = parser.parse_args()
    extra = [a for a in args.extra if a != "--"]
    args.extra = [
        "--offline-steps", str(args.offline_steps), "--online-steps", str(args.online_steps),
        "--eval-freq", str(args.eval_freq), "--eval-episodes", str(args.eval_episodes), *extra,
    ]  # fmt: skip

    from sb3_offline.datasets import load_offline_data, normalized_score

    start = time.time()
    with contextlib.redirect_stdout(sys.stderr):
        data = load_offline_data(args.dataset)  # a recipe is built once, before the seeds start
    with tempfile.TemporaryDirectory() as tmp:
        with ThreadPoolExecutor(args.jobs) as pool:
            runs = dict(zip(args.seeds, pool.map(lambda s: run_seed(args, s, tmp), args.seeds)))
    for run in runs.values():
        curve = {int(t): round(float(normalized_score(data, r)), 1) for t, r in run.pop("curve").items()}
        run.update(summarize(curve, args.offline_steps), normalized_curve=curve)
    means = {
        key: round(float(np.mean([run[key] for run in runs.values()])), 1)
        for key in ("at_switch", "lowest_online", "final", "dip")
    }
    report = {
        "command": " ".join(["python scripts/offline_to_online.py", *sys.argv[1:]]),
        "algo": args.algo,
        "dataset": args.dataset,
        "offline_steps": args.offline_steps,
        "online_steps": args.online_steps,
        "mean": means,
        "seeds": runs,
        "total_seconds": round(time.time() - start, 1),
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
