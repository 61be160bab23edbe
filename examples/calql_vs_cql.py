"""Cal-QL against CQL, offline then online on the same data, the same seed and the same budget, with both learning
curves (normalized score) in one PNG and the switch marked.

    python examples/calql_vs_cql.py          # Pendulum medium-replay recipe: 20k offline + 10k online steps each
    python examples/calql_vs_cql.py --offline-steps 500 --online-steps 500 --eval-freq 250 --out /tmp/calql.png

Online, every batch is half dataset, half online data for both (mixing_ratio=0.5); Cal-QL keeps its calibration,
with Monte-Carlo returns of online episodes computed when they end.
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

from sb3_offline import CQL, CalQL, normalized_score  # noqa: E402

parser = argparse.ArgumentParser()
parser.add_argument("--dataset", default="sb3-offline/pendulum/medium-replay-v0")
parser.add_argument("--env", default="Pendulum-v1")
parser.add_argument("--offline-steps", type=int, default=20_000)
parser.add_argument("--online-steps", type=int, default=10_000)
parser.add_argument("--eval-freq", type=int, default=2_000)
parser.add_argument("--out", default="calql_vs_cql.png")
args = parser.parse_args()

plt.figure(figsize=(6, 3.5))
for cls in (CalQL, CQL):
    log_dir = tempfile.mkdtemp(prefix=f"{cls.__name__.lower()}-")
    model = cls(
        "MlpPolicy",
        args.env,
        dataset=args.dataset,
        offline_steps=args.offline_steps,
        online_steps=args.online_steps,
        cql_alpha=5.0,  # the seed study's values
        n_actions=4,
        mixing_ratio=0.5,
        normalize_observations=True,
        policy_kwargs={"net_arch": [256, 256]},
        seed=0,
    )
    callback = EvalCallback(
        Monitor(gym.make(args.env)), eval_freq=args.eval_freq, n_eval_episodes=5, log_path=log_dir, warn=False
    )
    model.learn(callback=callback, progress_bar=True)
    evaluations = np.load(os.path.join(log_dir, "evaluations.npz"))
    scores = normalized_score(args.dataset, evaluations["results"].mean(axis=1))
    plt.plot(evaluations["timesteps"], scores, marker="o", label=cls.__name__)
    print(f"{cls.__name__}: normalized score {scores[-1]:.1f} at the end (offline end: see the curve)")

plt.axvline(args.offline_steps, color="k", linestyle="--", label="offline -> online")
plt.xlabel("timesteps (gradient steps offline, env steps online)")
plt.ylabel("normalized score")
plt.title(f"Cal-QL vs CQL on {args.dataset}")
plt.legend()
plt.tight_layout()
plt.savefig(args.out, dpi=100)
print(f"learning curves saved to {args.out}")
