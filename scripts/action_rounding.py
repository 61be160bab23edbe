"""How much a SAC recipe's actions depend on the processor's matrix kernels, in float32 and in float64, and how
often rounding the float64 action to the recipe's grid (``action_grid_bits``) would move it.

    python scripts/action_rounding.py halfcheetah

Two forwards of the same checkpoint on the same observations stand in for two processors: one observation at a time
(as a collection acts) and all of them in one batch (other kernels, another summation order). Both use the same
noise. Prints JSON per recipe and kind (medium, expert): the dimensions whose float32 actions differ between the two
and by how much at most; the largest float64 difference; and, for the grid, the actions that the two put on another
grid point and the expected rate of that (the sum over actions of twice the float64 difference over the grid step,
per action).
"""

from __future__ import annotations

import argparse
import copy
import json
import os

import numpy as np
import torch as th


def _actions(actor, obs: th.Tensor, noise: th.Tensor, rows: bool) -> np.ndarray:
    """The squashed stochastic action of SB3's SAC actor for ``obs`` with ``noise``, row by row or batched."""
    from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN

    def forward(x: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        latent = actor.latent_pi(actor.features_extractor(x))
        return actor.mu(latent), th.clamp(actor.log_std(latent), LOG_STD_MIN, LOG_STD_MAX)

    with th.no_grad():
        if rows:
            parts = [forward(obs[i : i + 1]) for i in range(len(obs))]
            mean, log_std = th.cat([p[0] for p in parts]), th.cat([p[1] for p in parts])
        else:
            mean, log_std = forward(obs)
        return th.tanh(mean + log_std.exp() * noise.to(mean.dtype)).numpy()


def main() -> None:
    from stable_baselines3 import SAC

    from sb3_offline.datasets import open_dataset
    from sb3_offline.datasets.references import RECIPE_ENVS, pinned_folder

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("envs", nargs="+")
    parser.add_argument("--observations", type=int, default=5_000, help="observations per kind, spread over the data")
    args = parser.parse_args()
    th.set_num_threads(1)
    report = {}
    for env_key in args.envs:
        bits = RECIPE_ENVS[env_key].action_grid_bits or 16
        step = 2.0**-bits
        for kind in ("medium", "expert"):
            model = SAC.load(os.path.join(pinned_folder(env_key), f"{kind}.zip"), device="cpu")
            dataset = open_dataset(f"sb3-offline/{env_key}/{kind}-v0")
            obs = np.concatenate([ep.observations[:-1] for ep in dataset.iterate_episodes()])
            obs = obs[np.linspace(0, len(obs) - 1, min(args.observations, len(obs))).astype(int)]
            x = th.as_tensor(obs, dtype=th.float32)  # SB3 casts observations to float32
            noise = th.as_tensor(np.random.default_rng(0).standard_normal((len(obs), model.action_space.shape[0])))
            f32 = [_actions(model.actor, x, noise, rows) for rows in (True, False)]
            actor64 = copy.deepcopy(model.actor).double()
            f64 = [_actions(actor64, x.double(), noise, rows) for rows in (True, False)]
            gap64 = np.abs(f64[0] - f64[1])
            grid = [np.round(a / step) for a in f64]
            report[f"{env_key}/{kind}"] = {
                "actions": int(f32[0].size),
                "float32_differ_fraction": round(float(np.mean(f32[0] != f32[1])), 4),
                "float32_max_difference": float(np.abs(f32[0] - f32[1]).max()),
                "float64_max_difference": float(gap64.max()),
                "grid_bits": bits,
                "grid_moved": int(np.sum(grid[0] != grid[1])),
                "grid_move_rate_per_action": float(np.mean(np.minimum(1.0, 2.0 * gap64 / step))),
            }
            print(json.dumps({f"{env_key}/{kind}": report[f"{env_key}/{kind}"]}), flush=True)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
