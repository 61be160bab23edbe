"""EDAC trained offline on the HalfCheetah medium recipe (built on first use from the pinned behaviour, about two
minutes), then evaluated in the env with its normalized score.

    python examples/edac_halfcheetah.py                                   # 10 critics, eta 1, 100k gradient steps
    python examples/edac_halfcheetah.py --dataset sb3-offline/pendulum/medium-v0 --steps 2000 --net-arch 256 256

The paper trains for 3M steps (edac.yml); 100k steps on a CPU take a few hours, so pass --steps to fit your machine.
"""

import argparse

from stable_baselines3.common.evaluation import evaluate_policy

from sb3_offline import EDAC, normalized_score
from sb3_offline.datasets import recover_env

parser = argparse.ArgumentParser()
parser.add_argument("--dataset", default="sb3-offline/halfcheetah/medium-v0")
parser.add_argument("--steps", type=int, default=100_000)
parser.add_argument("--n-critics", type=int, default=10)
parser.add_argument("--eta", type=float, default=1.0)
parser.add_argument("--net-arch", type=int, nargs="+", default=[256, 256, 256])
parser.add_argument("--eval-episodes", type=int, default=10)
args = parser.parse_args()

model = EDAC(
    "MlpPolicy",
    None,  # the spaces come from the dataset
    dataset=args.dataset,
    n_critics=args.n_critics,
    eta=args.eta,
    offline_steps=args.steps,
    policy_kwargs={"net_arch": args.net_arch},
    seed=0,
)
model.learn(progress_bar=True)

env = recover_env(args.dataset)
mean, std = evaluate_policy(model, env, n_eval_episodes=args.eval_episodes, warn=False)
print(f"EDAC on {args.dataset}: return {mean:.1f} +/- {std:.1f}, normalized score {normalized_score(args.dataset, mean):.1f}")
