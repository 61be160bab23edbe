"""AFU offline on a dataset, then online in the env, with one EvalCallback across both phases.

python examples/afu_offline_to_online.py         # Pendulum medium recipe: 20k offline + 10k online steps
python examples/afu_offline_to_online.py --bc-coef 0   # plain AFU offline too
python examples/afu_offline_to_online.py --offline-steps 500 --online-steps 500 --eval-freq 250
"""

import argparse
import os
import tempfile

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.monitor import Monitor

from sb3_offline import AFU, normalized_score

parser = argparse.ArgumentParser()
parser.add_argument("--dataset", default="sb3-offline/pendulum/medium-v0")
parser.add_argument("--env", default="Pendulum-v1")
parser.add_argument("--offline-steps", type=int, default=20_000)
parser.add_argument("--online-steps", type=int, default=10_000)
parser.add_argument("--eval-freq", type=int, default=2_000)
parser.add_argument("--bc-coef", type=float, default=1.0,
                    help="TD3+BC-style actor term, offline only; not part of AFU (0 = plain AFU). 1.0 is afu.yml's value "
                         "for the narrow Pendulum recipes; a broad dataset (the random recipe) needs none")  # fmt: skip
args = parser.parse_args()

log_dir = tempfile.mkdtemp(prefix="afu-o2o-")
model = AFU("MlpPolicy", args.env, dataset=args.dataset, offline_steps=args.offline_steps,
            online_steps=args.online_steps, bc_coef=args.bc_coef, seed=0)  # fmt: skip
callback = EvalCallback(Monitor(gym.make(args.env)), eval_freq=args.eval_freq, n_eval_episodes=5, log_path=log_dir, warn=False)
model.learn(callback=callback, progress_bar=True)
evaluations = np.load(os.path.join(log_dir, "evaluations.npz"))
scores = normalized_score(args.dataset, evaluations["results"].mean(axis=1))
for step, score in zip(evaluations["timesteps"], scores):
    phase = "offline" if step <= args.offline_steps else "online"
    print(f"step {step:>7} ({phase}): normalized score {score:.1f}")
