"""CORL's JAX ReBRAC (algorithms/offline/rebrac.py), its updates per second on HalfCheetah-shaped random data (obs 17,
act 6, batch 1024, 3x256, LayerNorm in the critics), as its ``train()`` runs them: ``update_td3`` and
``update_td3_no_targets`` alternating inside one jitted ``fori_loop`` over an epoch of updates. Run by
``corl_updates.py --jax-python`` in a venv with jax, flax, optax and chex; one XLA CPU thread. Prints one JSON line.

    python _corl_rebrac_updates.py CORL_CHECKOUT STEPS
"""

from __future__ import annotations

import json
import os
import sys
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
if hasattr(os, "sched_setaffinity"):  # and one core, as the torch side's one thread: XLA keeps threads of its own
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

from _corl import load_corl  # noqa: E402


def main() -> None:
    import jax
    import jax.numpy as jnp
    import numpy as np
    import optax

    if not hasattr(jax, "tree_map"):  # CORL calls jax.tree_map, which JAX 0.6 removed for jax.tree.map
        jax.tree_map = jax.tree.map
    path, steps = sys.argv[1], int(sys.argv[2])
    rebrac = load_corl(path, "rebrac", stand_ins=("d4rl", "gym", "pyrallis", "wandb", "tqdm", "tqdm.auto"))
    rng = np.random.default_rng(0)
    n, obs_dim, act_dim, epoch = 100_000, 17, 6, 1000
    buffer = rebrac.ReplayBuffer()
    buffer.data = {"states": jnp.asarray(rng.standard_normal((n, obs_dim)), jnp.float32),
                   "actions": jnp.asarray(rng.uniform(-1, 1, (n, act_dim)), jnp.float32),
                   "rewards": jnp.asarray(rng.standard_normal(n), jnp.float32),
                   "next_states": jnp.asarray(rng.standard_normal((n, obs_dim)), jnp.float32),
                   "next_actions": jnp.asarray(rng.uniform(-1, 1, (n, act_dim)), jnp.float32),
                   "dones": jnp.zeros(n, jnp.float32)}  # fmt: skip
    key, actor_key, critic_key = jax.random.split(jax.random.PRNGKey(0), 3)
    state, action = buffer.data["states"][:1], buffer.data["actions"][:1]
    actor_module = rebrac.DetActor(action_dim=act_dim, hidden_dim=256, layernorm=False, n_hiddens=3)
    critic_module = rebrac.EnsembleCritic(hidden_dim=256, num_critics=2, layernorm=True, n_hiddens=3)
    actor = rebrac.ActorTrainState.create(apply_fn=actor_module.apply, params=actor_module.init(actor_key, state),
                                          target_params=actor_module.init(actor_key, state), tx=optax.adam(1e-3))  # fmt: skip
    critic = rebrac.CriticTrainState.create(
        apply_fn=critic_module.apply, params=critic_module.init(critic_key, state, action),
        target_params=critic_module.init(critic_key, state, action), tx=optax.adam(1e-3),
    )  # fmt: skip
    settings = dict(gamma=0.99, actor_bc_coef=0.001, critic_bc_coef=0.01, tau=0.005, policy_noise=0.2, noise_clip=0.5)
    delayed = jnp.equal(jnp.arange(epoch) % 2, 0).astype(int)
    metric_names = ["critic_loss", "q_min", "actor_loss", "batch_entropy", "bc_mse_policy", "bc_mse_random", "action_mse"]

    def one_update(i, carry):
        key, batch_key = jax.random.split(carry["key"])
        batch = buffer.sample_batch(batch_key, batch_size=1024)
        common = dict(key=key, actor=carry["actor"], critic=carry["critic"], batch=batch, metrics=carry["metrics"])
        full = lambda: rebrac.update_td3(**common, **settings, normalize_q=True)  # noqa: E731
        critic_only = lambda: rebrac.update_td3_no_targets(**common, **settings)  # noqa: E731
        key, new_actor, new_critic, metrics = jax.lax.cond(delayed[i], full, critic_only)
        return {**carry, "key": key, "actor": new_actor, "critic": new_critic, "metrics": metrics}

    run_epoch = jax.jit(lambda carry: jax.lax.fori_loop(0, epoch, one_update, carry))
    carry = {"key": key, "actor": actor, "critic": critic, "metrics": rebrac.Metrics.create(metric_names)}
    carry = jax.block_until_ready(run_epoch(carry))  # compilation, and a first epoch
    epochs = max(1, steps // epoch)
    start = time.perf_counter()
    for _ in range(epochs):
        carry = run_epoch({**carry, "metrics": rebrac.Metrics.create(metric_names)})
    jax.block_until_ready(carry)
    print(json.dumps({"updates_per_s": epochs * epoch / (time.perf_counter() - start), "steps": epochs * epoch,
                      "jax": jax.__version__, "backend": jax.default_backend()}))  # fmt: skip


if __name__ == "__main__":
    main()
