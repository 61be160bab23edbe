"""Make a Minari dataset from your own SB3 model, with reference scores, then train IQL on it.

python examples/dataset_from_sb3_model.py                         # SAC 5k steps on Pendulum, 20k transitions
python examples/dataset_from_sb3_model.py --sac-steps 300 --n-steps 1000 --iql-steps 200

The behaviour's own deterministic return is the expert reference and a random policy's the random one. A behaviour
trained too briefly can return less than the random policy: its reference would make normalized scores run
backwards (a return worse than random scoring above 100), so the dataset then gets no reference scores.
"""

import argparse

from stable_baselines3 import SAC

from sb3_offline import IQL, collect_dataset, load_offline_data, normalized_score
from sb3_offline.datasets.collect import mean_return

parser = argparse.ArgumentParser(formatter_class=argparse.ArgumentDefaultsHelpFormatter)
parser.add_argument("--env", default="Pendulum-v1", help="the env to train the behaviour and collect in")
parser.add_argument("--dataset-id", default="my-project/pendulum/sac-v0", help="the dataset to write (replaced)")
parser.add_argument("--sac-steps", type=int, default=5_000, help="env steps of the SAC behaviour")
parser.add_argument("--n-steps", type=int, default=20_000, help="transitions to collect")
parser.add_argument("--iql-steps", type=int, default=5_000, help="IQL's gradient steps on the dataset")
args = parser.parse_args()

print(f"training SAC on {args.env} for {args.sac_steps} steps")
sac = SAC("MlpPolicy", args.env, seed=0).learn(args.sac_steps, progress_bar=True)

env = sac.get_env().envs[0]
expert_return, random_return = mean_return(env, sac, n_episodes=5), mean_return(env, "random", n_episodes=10)
references = {"ref_min_score": random_return, "ref_max_score": expert_return}
if expert_return <= random_return:
    print(f"warning: the SAC returns {expert_return:.1f}, below a random policy's {random_return:.1f}: too few "
          "--sac-steps for an expert reference; the dataset gets no reference scores (no normalized score)")  # fmt: skip
    references = {}
print(f"collecting {args.n_steps} transitions with the SAC")
dataset = collect_dataset(
    args.dataset_id, args.env, sac, n_steps=args.n_steps, deterministic=False, seed=0, overwrite=True, **references
)
data = load_offline_data(dataset)
mean = data.episode_returns().mean()
score = f" (normalized {normalized_score(data, mean):.1f})" if references else ""
print(f"{dataset.id}: {len(data)} transitions in {data.n_episodes} episodes, mean episode return {mean:.1f}{score}")

model = IQL("MlpPolicy", None, dataset=dataset, offline_steps=args.iql_steps, seed=0).learn(progress_bar=True)
print(f"IQL trained {model.num_timesteps} gradient steps on {dataset.id}")
