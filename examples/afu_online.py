"""AFU online, used exactly like SB3's SAC, then evaluated.

python examples/afu_online.py                         # InvertedPendulum-v5, 20k env steps
python examples/afu_online.py --env Pendulum-v1 --steps 30000 --variant beta
"""

import argparse

import gymnasium as gym
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_offline import AFU

parser = argparse.ArgumentParser()
parser.add_argument("--env", default="InvertedPendulum-v5")
parser.add_argument("--steps", type=int, default=20_000)
parser.add_argument("--learning-starts", type=int, default=1_000)
parser.add_argument("--variant", default="alpha", choices=["alpha", "beta"])
parser.add_argument("--eval-episodes", type=int, default=10)
args = parser.parse_args()

model = AFU("MlpPolicy", args.env, variant=args.variant, learning_starts=args.learning_starts, seed=0)
model.learn(args.steps, progress_bar=True)
mean, std = evaluate_policy(model, gym.make(args.env), n_eval_episodes=args.eval_episodes, warn=False)
print(f"AFU-{args.variant} on {args.env} after {args.steps} steps: return {mean:.1f} +/- {std:.1f}")
