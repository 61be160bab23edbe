"""IQL trained purely offline on a dataset the project builds itself, then evaluated in the env.

python examples/iql_offline.py                      # Pendulum medium recipe, 20k gradient steps (~2 min + build)
python examples/iql_offline.py --steps 2000 --dataset my/pendulum/data-v0
"""

import argparse

from stable_baselines3.common.evaluation import evaluate_policy

from sb3_offline import IQL, normalized_score
from sb3_offline.datasets import recover_env

parser = argparse.ArgumentParser()
parser.add_argument("--dataset", default="sb3-offline/pendulum/medium-v0")
parser.add_argument("--steps", type=int, default=20_000)
parser.add_argument("--eval-episodes", type=int, default=10)
args = parser.parse_args()

# No env: the spaces come from the dataset, which is built on first use if it is one of the recipes.
model = IQL("MlpPolicy", None, dataset=args.dataset, offline_steps=args.steps, seed=0)
model.learn(progress_bar=True)

env = recover_env(args.dataset)  # the evaluation env stored with the dataset
mean, std = evaluate_policy(model, env, n_eval_episodes=args.eval_episodes, warn=False)
print(f"IQL on {args.dataset}: return {mean:.1f} +/- {std:.1f}, normalized score {normalized_score(args.dataset, mean):.1f}")
