"""Gradient updates per second of this project's TD3+BC, AWAC and BC against CORL's PyTorch versions, on the same
machine in the same run: HalfCheetah's shapes (obs 17, act 6), batch 256, CORL's networks on both sides, one torch
thread, each side's whole offline training loop (sampling, update, its own logging). The two sides alternate,
``--pairs`` times, and the ratio is given pair by pair (the machine is shared: absolute rates drift).

    python benchmarks/corl_updates.py --corl /path/to/CORL [--algos td3_bc awac bc rebrac] [--steps 1000] [--pairs 3]
        [--jax-python /path/to/jax-venv/bin/python] [--compile]

``--compile`` also times ours with ``torch_compile=True`` (the package's option: the gradient step compiled by
``torch.compile``), after 20 warm-up updates that hold its compilation, as ``ratio_compiled`` beside the eager ratio.

ReBRAC's reference is CORL's JAX code (the authors'): it runs in its own venv with jax, flax, optax and chex
(``python -m venv jx && jx/bin/pip install jax flax optax chex``), given by ``--jax-python``, timed over jitted epochs
of 1000 updates after one for compilation (``_corl_rebrac_updates.py``); without it ReBRAC's row has our rate only.

``--corl`` is a checkout of github.com/corl-team/CORL (read at eeeeef2): its scripts are imported from there as they
are, with empty stand-ins for the modules they import but do not use in the update (d4rl, gym, pyrallis, wandb).
Nothing of CORL's is in this repository. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np
import torch as th
from _corl import CORL_FILES, load_corl
from common import offline_model_updates, synthetic_data

from sb3_offline import AWAC, BC, TD3BC, ReBRAC

OURS = {
    "td3_bc": lambda data, **kw: TD3BC("MlpPolicy", None, dataset=data, offline_steps=10**9, seed=0, device="cpu", **kw),
    "awac": lambda data, **kw: AWAC("MlpPolicy", None, dataset=data, offline_steps=10**9, seed=0, device="cpu",
                                    awac_lambda=1 / 3, **kw),  # fmt: skip
    "bc": lambda data, **kw: BC("MlpPolicy", None, dataset=data, offline_steps=10**9, seed=0, device="cpu", **kw),
    "rebrac": lambda data, **kw: ReBRAC("MlpPolicy", None, dataset=data, offline_steps=10**9, seed=0, device="cpu",
                                        actor_bc_coef=0.001, critic_bc_coef=0.01, **kw),  # fmt: skip
}


def corl_trainer(module, algo: str, data) -> tuple:
    """CORL's buffer filled with ``data`` and its trainer, built as its ``train()`` builds them; returns
    ``(buffer, step)`` where ``step(batch)`` is one update."""
    obs_dim, act_dim = data.observations.shape[1], data.actions.shape[1]
    buffer = module.ReplayBuffer(obs_dim, act_dim, len(data), "cpu")
    buffer.load_d4rl_dataset({"observations": data.observations, "actions": data.actions, "rewards": data.rewards,
                              "next_observations": data.next_observations, "terminals": data.terminations})  # fmt: skip
    adam = th.optim.Adam
    if algo == "td3_bc":
        actor = module.Actor(obs_dim, act_dim, 1.0)
        c1, c2 = module.Critic(obs_dim, act_dim), module.Critic(obs_dim, act_dim)
        trainer = module.TD3_BC(max_action=1.0, actor=actor, actor_optimizer=adam(actor.parameters(), lr=3e-4),
                                critic_1=c1, critic_1_optimizer=adam(c1.parameters(), lr=3e-4), critic_2=c2,
                                critic_2_optimizer=adam(c2.parameters(), lr=3e-4), discount=0.99, tau=0.005,
                                policy_noise=0.2, noise_clip=0.5, policy_freq=2, alpha=2.5, device="cpu")  # fmt: skip
        return buffer, trainer.train
    if algo == "awac":
        kwargs = {"state_dim": obs_dim, "action_dim": act_dim, "hidden_dim": 256}
        actor, c1, c2 = module.Actor(**kwargs), module.Critic(**kwargs), module.Critic(**kwargs)
        trainer = module.AdvantageWeightedActorCritic(
            actor=actor, actor_optimizer=adam(actor.parameters(), lr=3e-4), critic_1=c1,
            critic_1_optimizer=adam(c1.parameters(), lr=3e-4), critic_2=c2,
            critic_2_optimizer=adam(c2.parameters(), lr=3e-4), gamma=0.99, tau=0.005, awac_lambda=1 / 3,
        )  # fmt: skip
        return buffer, trainer.update
    actor = module.Actor(obs_dim, act_dim, 1.0)
    trainer = module.BC(max_action=1.0, actor=actor, actor_optimizer=adam(actor.parameters(), lr=3e-4), device="cpu")
    return buffer, trainer.train


def corl_updates_per_second(module, algo: str, data, steps: int, warmup: int = 5) -> float:
    buffer, step = corl_trainer(module, algo, data)
    for _ in range(warmup):
        step(buffer.sample(256))
    start = time.perf_counter()
    for _ in range(steps):  # CORL's loop: sample, then the trainer's update (which logs with .item())
        step(buffer.sample(256))
    return steps / (time.perf_counter() - start)


def jax_rebrac_updates(python: str, corl: str, steps: int) -> float | None:
    """CORL's JAX ReBRAC's updates per second, run by ``python`` (a venv with jax and flax) in a subprocess."""
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_corl_rebrac_updates.py")
    out = subprocess.run([python, script, corl, str(steps)], capture_output=True, text=True, timeout=3600,
                         env={**os.environ, "PYTHONPATH": os.path.dirname(script)})  # fmt: skip
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if not lines:
        print(out.stderr[-2000:], file=sys.stderr)
        return None
    return float(json.loads(lines[-1])["updates_per_s"])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--corl", required=True, help="a checkout of github.com/corl-team/CORL")
    parser.add_argument("--algos", nargs="+", default=list(CORL_FILES), choices=list(CORL_FILES))
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--jax-python", default=os.environ.get("JAX_PYTHON"), help="a venv's python with jax and flax")
    parser.add_argument("--compile", action="store_true",
                        help="also time ours with torch_compile=True (its compilation in the warm-up, not the rate)")
    args = parser.parse_args()
    th.set_num_threads(1)
    np.random.seed(0)
    th.manual_seed(0)
    data = synthetic_data()
    results = []
    for algo in args.algos:
        module = load_corl(args.corl, algo) if algo != "rebrac" else None
        pairs = []
        for _ in range(args.pairs):
            ours = offline_model_updates(OURS[algo](data), args.steps)["updates_per_s"]
            if algo == "rebrac":
                corl = jax_rebrac_updates(args.jax_python, args.corl, max(args.steps, 1000)) if args.jax_python else None
            else:
                corl = corl_updates_per_second(module, algo, data, args.steps)
            pair = {"sb3_offline": ours, "corl": corl, "ratio": ours / corl if corl else None}
            if args.compile:  # after the eager side, before the next pair's CORL: A B A' B ...
                compiled = offline_model_updates(OURS[algo](data, torch_compile=True), args.steps, warmup=20)
                pair.update(sb3_offline_compiled=compiled["updates_per_s"],
                            ratio_compiled=compiled["updates_per_s"] / corl if corl else None)
            pairs.append(pair)
        ratios = [p["ratio"] for p in pairs if p["ratio"] is not None]
        compiled_ratios = [p["ratio_compiled"] for p in pairs if p.get("ratio_compiled") is not None]
        row = {"algo": algo, "threads": 1, "steps": args.steps, "pairs": pairs,
               "median_ratio": statistics.median(ratios) if ratios else None,
               **({"median_ratio_compiled": statistics.median(compiled_ratios)} if compiled_ratios else {})}  # fmt: skip
        results.append(row)
        print(json.dumps(row), flush=True)
    print(json.dumps({"benchmark": "corl_updates", "processor": _processor(), "results": results}, indent=2))


def _processor() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return "unknown"


if __name__ == "__main__":
    main()
