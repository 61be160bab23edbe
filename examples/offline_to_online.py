"""IQL offline, then online fine-tuning in the env, with one EvalCallback across both phases and a PNG of the
learning curve with the switch marked.

    python examples/offline_to_online.py                    # 20k offline + 10k online steps on Pendulum medium
    python examples/offline_to_online.py --offline-steps 500 --online-steps 500 --eval-freq 250 --out /tmp/curve.png
"""

import argparse
import os
import tempfile

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from stable_baselines3.common.callbacks import EvalCallback  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402

from sb3_offline import IQL, normalized_score  # noqa: E402

parser = argparse.ArgumentParser()
parser.add_argument("--dataset", default="sb3-offline/pendulum/medium-v0")
parser.add_argument("--env", default="Pendulum-v1")
parser.add_argument("--offline-steps", type=int, default=20_000)
parser.add_argument("--online-steps", type=int, default=10_000)
parser.add_argument("--eval-freq", type=int, default=2_000)
parser.add_argument("--out", default="iql_offline_to_online.png")
args = parser.parse_args()

log_dir = tempfile.mkdtemp(prefix="iql-o2o-")
model = IQL(
    "MlpPolicy", args.env, dataset=args.dataset, offline_steps=args.offline_steps, online_steps=args.online_steps, seed=0
)
eval_callback = EvalCallback(
    Monitor(gym.make(args.env)), eval_freq=args.eval_freq, n_eval_episodes=5, log_path=log_dir, warn=False
)
model.learn(callback=eval_callback, progress_bar=True)  # offline_steps gradient steps, then online_steps env steps

evaluations = np.load(os.path.join(log_dir, "evaluations.npz"))
steps, returns = evaluations["timesteps"], evaluations["results"].mean(axis=1)
scores = normalized_score(args.dataset, returns)
plt.figure(figsize=(6, 3.5))
plt.plot(steps, scores, marker="o")
plt.axvline(args.offline_steps, color="k", linestyle="--", label="offline -> online")
plt.xlabel("timesteps (gradient steps offline, env steps online)")
plt.ylabel("normalized score")
plt.title(f"IQL on {args.dataset}")
plt.legend()
plt.tight_layout()
plt.savefig(args.out, dpi=100)
print(f"final normalized score {scores[-1]:.1f}; learning curve saved to {args.out}")
