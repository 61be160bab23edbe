"""Train on a goal-conditioned (dict-observation) dataset: PointMaze, laid out as D4RL/pointmaze's published datasets.

Needs gymnasium-robotics (``pip install -e ".[robotics]"``). Without ``--dataset``, it collects a small random-policy
dataset in ``PointMaze_UMaze-v3`` first, so it runs with no network:

    python examples/pointmaze_dict.py
    python examples/pointmaze_dict.py --dataset D4RL/pointmaze/umaze-v2 --download   # the published one (network)

The observations are flattened for the networks as ``observation`` then ``desired_goal`` (``achieved_goal`` is
dropped); ``MultiInputPolicy`` names the same policy as ``MlpPolicy``, and ``predict()`` takes the env's own dicts.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch as th
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_offline import IQL
from sb3_offline.datasets import collect_dataset, load_offline_data, recover_env
from sb3_offline.datasets.on_disk import dataset_exists

LOCAL_ID = "examples/pointmaze-umaze/random-v0"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", help=f"a dict-observation Minari dataset id (default: collect {LOCAL_ID})")
    parser.add_argument("--download", action="store_true", help="download --dataset from Minari's server if absent")
    parser.add_argument("--collect-steps", type=int, default=20_000, help="size of the collected dataset")
    parser.add_argument("--offline-steps", type=int, default=10_000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    try:
        import gymnasium_robotics  # noqa: F401  (registers PointMaze, AntMaze, ...)
    except ImportError:
        raise SystemExit('This example needs gymnasium-robotics: pip install -e ".[robotics]"') from None

    dataset = args.dataset or LOCAL_ID
    if args.dataset is None and not dataset_exists(LOCAL_ID):
        collect_dataset(LOCAL_ID, "PointMaze_UMaze-v3", "random", n_steps=args.collect_steps, seed=args.seed)
    data = load_offline_data(dataset, download=args.download)
    print(f"{dataset}: {len(data)} transitions, observations flattened as {' + '.join(data.observation_keys)} "
          f"-> {data.observation_space.shape[0]} columns")  # fmt: skip

    env = recover_env(dataset)  # the dataset's own env, with its dict observations
    model = IQL("MultiInputPolicy", env, dataset=data, offline_steps=args.offline_steps, batch_size=256, seed=args.seed)
    model.learn(progress_bar=True)

    obs, _ = env.reset(seed=args.seed)
    action, _ = model.predict(obs, deterministic=True)  # the env's own dict observation
    print(f"first action from the dict observation {sorted(obs)}: {np.round(action, 3).tolist()}")
    eval_env = Monitor(recover_env(dataset))
    returns, _ = evaluate_policy(model, eval_env, n_eval_episodes=args.eval_episodes, return_episode_rewards=True)
    print(f"mean return over {args.eval_episodes} episodes: {np.mean(returns):.2f}")


if __name__ == "__main__":
    main()
