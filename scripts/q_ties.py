"""How close the discrete recipes' DQN behaviours come to a tie: per recipe, the episodes with a step where the two
best float32 Q-values are at most one ulp apart (an argmax there depends on the processor's matrix kernels).

    python scripts/q_ties.py acrobot lunarlander cartpole

prints JSON: per recipe and kind (medium, expert), the episodes, those with such a step, and the smallest gap.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np
import torch as th


def main() -> None:
    from stable_baselines3 import DQN

    from sb3_offline.datasets import open_dataset
    from sb3_offline.datasets.references import pinned_folder

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("envs", nargs="+")
    args = parser.parse_args()
    th.set_num_threads(1)
    report = {}
    for env_key in args.envs:
        for kind in ("medium", "expert"):
            model = DQN.load(os.path.join(pinned_folder(env_key), f"{kind}.zip"), device="cpu")
            dataset = open_dataset(f"sb3-offline/{env_key}/{kind}-v0")
            close, smallest = 0, np.inf
            for episode in dataset.iterate_episodes():
                with th.no_grad():
                    q = model.q_net(th.as_tensor(episode.observations[:-1], dtype=th.float32)).numpy()
                top = np.sort(q, axis=1)[:, -2:]
                gap = top[:, 1] - top[:, 0]
                close += bool(np.any(gap <= np.spacing(np.abs(top[:, 1]))))
                smallest = min(smallest, float(gap.min()))
            report[f"{env_key}/{kind}"] = {"episodes": dataset.total_episodes, "with_a_one_ulp_step": close,
                                           "smallest_gap": smallest}  # fmt: skip
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
