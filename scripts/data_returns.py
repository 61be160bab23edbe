"""What a dataset's own episodes score: the level an offline algorithm is read against.

    python scripts/data_returns.py sb3-offline/lunarlander/medium-v0 sb3-offline/lunarlander/medium-replay-v0

prints one JSON line per dataset: its episodes, steps, the mean, median, lowest and highest episode return, and how
many episodes ended by termination (the rest were truncated), and how many of those ended on a positive reward
(``terminated_on_positive_reward``: on LunarLander the +100 of a landing, against the -100 of a crash). A recipe id that
is not on disk is built first.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def data_returns(dataset_id: str) -> dict:
    from sb3_offline.datasets import open_dataset

    dataset = open_dataset(dataset_id)
    returns, terminated, positive = [], 0, 0
    for episode in dataset.iterate_episodes():
        returns.append(float(np.sum(episode.rewards, dtype=np.float64)))
        terminated += bool(episode.terminations[-1])
        positive += bool(episode.terminations[-1]) and float(episode.rewards[-1]) > 0
    r = np.asarray(returns)
    return {"dataset": dataset_id, "episodes": len(r), "steps": int(dataset.total_steps),
            "mean": round(float(r.mean()), 1), "median": round(float(np.median(r)), 1),
            "min": round(float(r.min()), 1), "max": round(float(r.max()), 1), "terminated": terminated,
            "terminated_on_positive_reward": positive}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("datasets", nargs="+")
    for dataset_id in parser.parse_args().datasets:
        print(json.dumps(data_returns(dataset_id)), flush=True)


if __name__ == "__main__":
    main()
