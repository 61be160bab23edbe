"""torch_compile=True gives the same training as eager, without recompiling when learning rates change."""

import pytest
import torch as th
from stable_baselines3.common.logger import configure

from sb3_offline import IQL


def test_compiled_update_matches_eager_and_never_recompiles(pendulum_small):
    import torch._dynamo

    def run(compiled):
        model = IQL(
            "MlpPolicy",
            None,
            dataset=pendulum_small.id,
            offline_steps=40,
            seed=0,
            batch_size=32,
            policy_kwargs={"net_arch": [32, 32]},
            torch_compile=compiled,
        )
        model.set_logger(configure(None, []))
        model.learn(5)  # compiles (and settles) at the first updates
        torch._dynamo.config.error_on_recompile = compiled
        try:
            model.learn(reset_num_timesteps=False)  # the actor's cosine learning rate changes at every step
        finally:
            torch._dynamo.config.error_on_recompile = False
        return model

    eager, compiled = run(False), run(True)
    assert isinstance(compiled.policy.optimizer.param_groups[1]["lr"], th.Tensor)
    actor_lr = eager.policy.optimizer.param_groups[1]["lr"]
    assert compiled.policy.optimizer.param_groups[1]["lr"].item() == pytest.approx(actor_lr)
    for key, value in eager.policy.state_dict().items():
        th.testing.assert_close(compiled.policy.state_dict()[key], value, atol=1e-4, rtol=1e-4)


def test_compiled_seeds_side_by_side_match_eager(pendulum_small):
    """torch_compile=True on a SeedBatch compiles the batched update (all replicas in one graph), and gives the eager
    batched training."""
    from sb3_offline import SeedBatch

    kwargs = {"dataset": pendulum_small.id, "offline_steps": 30, "batch_size": 16,
              "policy_kwargs": {"net_arch": [16, 16]}}  # fmt: skip
    eager = SeedBatch(IQL, [0, 1], **kwargs).learn()
    # (a mode by name goes to torch.compile: "reduce-overhead" is CUDA graphs on a GPU, torch's default on a CPU)
    compiled = SeedBatch(IQL, [0, 1], torch_compile="reduce-overhead", **kwargs).learn()
    assert compiled.driver._step_fn is not None and compiled.driver._step_fn != compiled.driver._gradient_step
    for a, b in zip(eager.models(), compiled.models()):
        for key, value in a.policy.state_dict().items():
            th.testing.assert_close(b.policy.state_dict()[key], value, atol=1e-5, rtol=1e-5)


def test_torch_compile_takes_a_mode_by_name_and_refuses_others(pendulum_small):
    with pytest.raises(ValueError, match="torch.compile's modes"):
        IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=1, torch_compile="fast")


def test_every_model_compiled_in_one_process_compiles_its_own_step(pendulum_small):
    # Dynamo gives one code object at most recompile_limit (8) compiled graphs: when every model's step shared its
    # class's code, the ninth model compiled in a process ran eagerly (a lower limit does not show it: the frames the
    # step calls then compile on their own).
    from torch._dynamo.utils import counters

    added = []
    for seed in range(10):
        before = counters["stats"]["unique_graphs"]
        model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=3, seed=seed, batch_size=16,
                    policy_kwargs={"net_arch": [8]}, torch_compile=True)  # fmt: skip
        model.set_logger(configure(None, []))
        model.learn(3)
        added.append(counters["stats"]["unique_graphs"] - before)
    assert all(n > 0 for n in added), added
