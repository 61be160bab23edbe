"""Make a Minari dataset from your own SB3 model, with reference scores, then train IQL on it.

python examples/dataset_from_sb3_model.py                         # SAC 5k steps on Pendulum, 20k transitions
python examples/dataset_from_sb3_model.py --sac-steps 300 --n-steps 1000 --iql-steps 200
"""

import argparse

from stable_baselines3 import SAC

from sb3_offline import IQL, collect_dataset, load_offline_data, normalized_score
from sb3_offline.datasets.collect import mean_return

parser = argparse.ArgumentParser()
parser.add_argument("--env", default="Pendulum-v1")
parser.add_argument("--dataset-id", default="my-project/pendulum/sac-v0")
parser.add_argument("--sac-steps", type=int, default=5_000)
parser.add_argument("--n-steps", type=int, default=20_000)
parser.add_argument("--iql-steps", type=int, default=5_000)
args = parser.parse_args()

sac = SAC("MlpPolicy", args.env, seed=0).learn(args.sac_steps)

# The behaviour policy's own deterministic return serves as the expert reference; the random reference is
# computed by collect_dataset (a random policy's mean return).
expert_return = mean_return(sac.get_env().envs[0], sac, n_episodes=5)
dataset = collect_dataset(
    args.dataset_id,
    args.env,
    sac,
    n_steps=args.n_steps,
    deterministic=False,
    seed=0,
    ref_max_score=expert_return,
    overwrite=True,
)
data = load_offline_data(dataset)
print(
    f"{dataset.id}: {len(data)} transitions in {data.n_episodes} episodes, "
    f"mean episode return {data.episode_returns().mean():.1f} "
    f"(normalized {normalized_score(data, data.episode_returns().mean()):.1f})"
)

model = IQL("MlpPolicy", None, dataset=dataset, offline_steps=args.iql_steps, seed=0).learn()
print(f"IQL trained {model.num_timesteps} gradient steps on {dataset.id}")
