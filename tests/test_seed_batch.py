"""Seeds side by side (sb3_offline.common.seed_batch): K replicas trained by one update are K one-seed runs."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from algorithms import named_settings
from stops import stop_after_checkpoint

from sb3_offline import IQL
from sb3_offline.common.replica_layers import ReplicaEnsembleLinear, ReplicaGenerators, ReplicaLinear
from sb3_offline.common.seed_batch import SeedBatch
from sb3_offline.common.torch_layers import EnsembleLinear
from sb3_offline.discrete import DiscreteCQL, DiscreteIQL, DiscreteQRCQL

# Every algorithm declared seeds-side-by-side, and its variants (afu-variant, cql-lagrange, ...).
ALGORITHMS = named_settings(seed_batch=True, box=True)


def _kwargs(dataset, steps: int, **extra):
    return {"dataset": dataset.id, "offline_steps": steps, "batch_size": 16, "policy_kwargs": {"net_arch": [16, 16]},
            **extra}  # fmt: skip


def _max_difference(a, b) -> float:
    return max(float((p - q).detach().abs().max()) for p, q in zip(a.policy.parameters(), b.policy.parameters()))


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_batched_replicas_reproduce_separate_seeded_runs(name, pendulum_small):
    """The same initial weights, the same batches and the same policy noise as each seed's own run: after 100 Adam
    steps every replica's weights equal its one-seed run's to float rounding (bmm and mm sum in other orders), and its
    counters and temperature are the run's."""
    cls, extra = ALGORITHMS[name]
    kwargs = _kwargs(pendulum_small, 100, **extra)
    models = SeedBatch(cls, [0, 1], **kwargs).learn().models()
    for seed, model in zip([0, 1], models):
        alone = cls("MlpPolicy", None, seed=seed, **kwargs).learn()
        assert model.num_timesteps == alone.num_timesteps == 100 and model._n_updates == alone._n_updates
        tolerance = 1e-5 if name != "edac" else 2e-3  # EDAC: its double backward's rounding, amplified by Adam
        assert _max_difference(model, alone) < tolerance
        if hasattr(alone, "log_ent_coef"):
            assert abs(float(model.log_ent_coef.detach() - alone.log_ent_coef.detach())) < 1e-5
        if getattr(alone, "log_alpha_prime", None) is not None:  # each replica's own Lagrange multiplier
            assert abs(float(model.log_alpha_prime.detach() - alone.log_alpha_prime.detach())) < 1e-5
        assert th.equal(model.replay_buffer.generator.get_state(), alone.replay_buffer.generator.get_state())


DISCRETE = {name: cls for name, (cls, _) in named_settings(seed_batch=True, discrete=True).items()}


@pytest.mark.parametrize("name", list(DISCRETE))
def test_discrete_replicas_reproduce_separate_runs_with_their_own_gradient_clipping(name, cartpole_random):
    """The DQN family clips the gradients' norm: each replica by its own norm. With a bound every step hits (0.05),
    and hard target copies every 20 steps, each replica ends at its one-seed run's weights after 100 steps."""
    cls = DISCRETE[name]
    kwargs = {"dataset": cartpole_random.id, "offline_steps": 100, "batch_size": 16,
              "policy_kwargs": {"net_arch": [16, 16]}}  # fmt: skip
    if cls is DiscreteIQL:  # Polyak-averaged target, no clipping
        kwargs["tau"] = 0.05
    else:
        kwargs.update(max_grad_norm=0.05, target_update_interval=20)
    if cls is DiscreteQRCQL:
        kwargs["policy_kwargs"]["n_quantiles"] = 5
    batch = SeedBatch(cls, [0, 1, 2], **kwargs)
    models = batch.learn().models()
    for seed, model in zip([0, 1, 2], models):
        alone = cls("MlpPolicy", None, seed=seed, **kwargs).learn()
        assert _max_difference(model, alone) < 1e-5
        obs = np.asarray(cartpole_random.sample_episodes(1)[0].observations[:8], np.float32)
        np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], alone.predict(obs, deterministic=True)[0])
    assert _max_difference(models[0], models[1]) > 1e-3


@pytest.mark.parametrize("name", ["edac", "sacn"])
def test_replicas_follow_their_runs_to_rounding_with_sgd(name, pendulum_small):
    """With plain SGD (no division by sqrt(v) + eps, which turns a near-zero gradient's rounding into a step of up to
    2 lr), EDAC's replicas stay within 1e-6 of their runs too."""
    cls, extra = ALGORITHMS[name]
    kwargs = _kwargs(pendulum_small, 100, **extra)
    kwargs["policy_kwargs"] = {**kwargs["policy_kwargs"], "optimizer_class": th.optim.SGD, "optimizer_kwargs": {}}
    models = SeedBatch(cls, [3, 4], **kwargs).learn().models()
    for seed, model in zip([3, 4], models):
        assert _max_difference(model, cls("MlpPolicy", None, seed=seed, **kwargs).learn()) < 1e-6


@pytest.mark.parametrize("name", ["iql", "calql", "edac"])
def test_one_replica_s_data_changes_no_other_replica(name, pendulum_small):
    """Replica 1 trains on other rewards: replicas 0 and 2 end bit for bit as they do beside an unchanged replica 1."""
    cls, extra = ALGORITHMS[name]
    kwargs = _kwargs(pendulum_small, 60, **extra)
    plain = SeedBatch(cls, [0, 1, 2], **kwargs).learn().models()
    batch = SeedBatch(cls, [0, 1, 2], **kwargs)
    buffer = batch.model(1).replay_buffer
    buffer.offline = buffer.offline.clone()
    buffer.offline[:, buffer.layout.slices["rewards"]] += 1.0
    changed = batch.learn().models()
    for k in (0, 2):
        for p, q in zip(plain[k].policy.parameters(), changed[k].policy.parameters()):
            assert th.equal(p, q)
    assert _max_difference(plain[1], changed[1]) > 1e-4


def test_a_replica_taken_out_saves_loads_and_continues_as_its_one_seed_run(pendulum_small, tmp_path):
    """100 batched steps, replica 1 taken out, saved, loaded and trained 50 more: the one-seed run of 150 steps."""
    kwargs = _kwargs(pendulum_small, 150)
    batch = SeedBatch(IQL, [5, 6], **kwargs).learn(100)
    model = batch.model(1)
    assert model.num_timesteps == 100 and model.offline_steps_done == 100
    model.save(tmp_path / "replica.zip")
    loaded = IQL.load(tmp_path / "replica.zip", dataset=pendulum_small.id)
    loaded.learn()
    alone = IQL("MlpPolicy", None, seed=6, **kwargs).learn()
    assert loaded.num_timesteps == 150 and _max_difference(loaded, alone) < 1e-5
    obs = np.zeros((4, 3), np.float32)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], alone.predict(obs, deterministic=True)[0],
                               atol=1e-5)  # fmt: skip
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    mean, _ = evaluate_policy(batch.model(0), Monitor(gym.make("Pendulum-v1")), n_eval_episodes=1)
    assert np.isfinite(mean)


def test_replica_layers_keep_each_replica_s_rows_apart():
    """Row r belongs to replica (r // B) % K, also in blocks (n sampled actions per state): every output row is its
    own replica's layer applied to it."""
    th.manual_seed(0)
    k, b, n = 3, 4, 2
    linears = [th.nn.Linear(5, 2) for _ in range(k)]
    layer = ReplicaLinear.stack(linears)
    layer.replica_batch = b
    x = th.randn(n, k * b, 5)
    expected = th.stack([th.cat([linears[r](x[i, r * b : (r + 1) * b]) for r in range(k)]) for i in range(n)])
    th.testing.assert_close(layer(x), expected)
    th.testing.assert_close(layer(x.reshape(n * k * b, 5)), expected.reshape(n * k * b, 2))
    ensembles = [EnsembleLinear(2, 5, 3) for _ in range(k)]
    stacked = ReplicaEnsembleLinear.stack(ensembles)
    stacked.replica_batch = b
    flat = x.reshape(n * k * b, 5)
    out = stacked(flat)  # [members, rows, out]
    for row in range(n * k * b):
        r = (row // b) % k
        th.testing.assert_close(out[:, row], ensembles[r](flat[row : row + 1])[:, 0])
    gens = ReplicaGenerators([th.Generator().manual_seed(s) for s in (1, 2, 3)])
    draw = gens.randn((n, k * b, 2))
    th.testing.assert_close(draw[:, b : 2 * b], th.randn((n, b, 2), generator=th.Generator().manual_seed(2)))


def test_gradient_clipping_per_replica_is_each_replica_s_own_clip_grad_norm():
    """Linear and ensemble layers stacked: each replica's clipped gradients are what clip_grad_norm_ gives it alone."""
    from sb3_offline.common.replica_layers import clip_grad_norm_per_replica

    th.manual_seed(0)
    k = 3
    alone = [(th.nn.Linear(4, 3), EnsembleLinear(2, 3, 2)) for _ in range(k)]
    linear = ReplicaLinear.stack([a for a, _ in alone])
    ensemble = ReplicaEnsembleLinear.stack([e for _, e in alone])
    for m in (linear, ensemble):
        m.replica_batch = 5
    x = th.randn(k * 5, 4)
    scale = th.tensor([1.0, 30.0, 0.01]).repeat_interleave(5).view(-1, 1, 1)  # norms far above and below the bound
    (ensemble(linear(x)).square() * scale.transpose(0, 1)).sum().backward()
    for r, (a, e) in enumerate(alone):
        xr = x[r * 5 : (r + 1) * 5]
        (e(a(xr)).square() * scale[r * 5 : (r + 1) * 5].transpose(0, 1)).sum().backward()
        th.nn.utils.clip_grad_norm_([*a.parameters(), *e.parameters()], 1.0)
    members = {id(p): ensemble.n for p in ensemble.parameters()}
    norms = clip_grad_norm_per_replica([*linear.parameters(), *ensemble.parameters()], 1.0, k, members)
    assert norms[1] > 1.0 > norms[2]
    for r, (a, e) in enumerate(alone):
        th.testing.assert_close(linear.weight.grad[r], a.weight.grad.t())
        th.testing.assert_close(ensemble.weight.grad.view(2, k, 3, 2)[:, r], e.weight.grad)
        th.testing.assert_close(ensemble.bias.grad.view(2, k, 1, 2)[:, r], e.bias.grad)


def test_what_seed_batch_refuses(pendulum_small, cartpole_random):
    kwargs = _kwargs(pendulum_small, 10)
    with pytest.raises(ValueError, match="seeds=\\[...\\], one per replica"):
        SeedBatch(IQL, [0, 1], seed=0, **kwargs)
    with pytest.raises(ValueError, match="distinct"):
        SeedBatch(IQL, [1, 1], **kwargs)
    with pytest.raises(ValueError, match="online_steps must be 0"):
        SeedBatch(IQL, [0, 1], env="Pendulum-v1", online_steps=10, **kwargs)


def test_batch_seeds_with_names_batches_only_those_algorithms(pendulum_small, tmp_path, capsys):
    """``--batch-seeds iql``: IQL's seeds train side by side, SAC-N's one by one in the same run; a name not among
    ``--algos`` is refused before anything runs."""
    import json

    from sb3_offline.cli import main

    folder = tmp_path / "run"
    argv = ["experiment", "offline", "--datasets", pendulum_small.id, "--algos", "iql", "sacn", "--seeds", "2",
            "--steps", "20", "--eval-freq", "20", "--eval-episodes", "1", "-f", str(folder), "--jobs", "0", "--quiet",
            "-params", "batch_size:16", "policy_kwargs:dict(net_arch=[16])"]  # fmt: skip
    assert main([*argv, "--batch-seeds", "cql"]) == 2
    assert "--batch-seeds cql: not among --algos (iql sacn)" in capsys.readouterr().err and not folder.exists()
    assert main([*argv, "--batch-seeds", "iql"]) == 0
    batched = {}
    for algo in ("iql", "sacn"):
        for seed in (0, 1):
            name = f"{algo}__{pendulum_small.id.replace('/', '-')}__seed{seed}"
            batched[algo, seed] = json.loads((folder / "cells" / name / "result.json").read_text()).get("batched_with")
    assert batched == {("iql", 0): [0, 1], ("iql", 1): [0, 1], ("sacn", 0): None, ("sacn", 1): None}


@pytest.mark.parametrize("algo, fixture", [("iql", "pendulum_small"), ("discrete_cql", "cartpole_random")])
def test_the_runner_trains_the_seeds_of_a_cell_side_by_side(algo, fixture, request, tmp_path):
    """``run_experiment(batch_seeds=True)`` (the CLI's ``--batch-seeds``): the same per-cell files as the cells trained
    one by one, the same evaluations (to float rounding), and each result names the seeds it trained with."""
    import json

    from sb3_offline.experiments.cell import Cell
    from sb3_offline.experiments.runner import run_experiment

    dataset = request.getfixturevalue(fixture)
    cells = [Cell("offline", algo, seed, 40, dataset=dataset.id, eval_freq=20, eval_episodes=1,
                  hyperparams={"batch_size": 16, "policy_kwargs": {"net_arch": [16, 16]}}) for seed in (0, 1)]  # fmt: skip
    together = run_experiment(cells, str(tmp_path / "together"), jobs=0, progress=False, batch_seeds=True)
    alone = run_experiment(cells, str(tmp_path / "alone"), jobs=0, progress=False)
    for cell in cells:
        files = sorted(p.name for p in (tmp_path / "together" / "cells" / cell.name).iterdir())
        assert files == ["evaluations.npz", "model.zip", "result.json"]
        result = json.loads((tmp_path / "together" / "cells" / cell.name / "result.json").read_text())
        assert result["batched_with"] == [0, 1] and result["timesteps"] == 40
        a, b = (np.load(tmp_path / run / "cells" / cell.name / "evaluations.npz") for run in ("together", "alone"))
        np.testing.assert_array_equal(a["timesteps"], [20, 40])
        np.testing.assert_allclose(a["results"], b["results"], rtol=1e-3)
    assert together.keys() == alone.keys()


def test_ray_trains_the_seeds_of_a_cell_side_by_side_too(pendulum_small, tmp_path):
    """``--batch-seeds --ray-address``: one Ray task per group, the same files and evaluations as the local groups."""
    pytest.importorskip("ray")
    import json

    from sb3_offline.experiments.cell import Cell
    from sb3_offline.experiments.runner import run_experiment

    cells = [Cell("offline", algo, seed, 40, dataset=pendulum_small.id, eval_freq=20, eval_episodes=1,
                  hyperparams={"batch_size": 16, "policy_kwargs": {"net_arch": [16, 16]}})
             for algo in ("iql", "afu") for seed in (0, 1)]  # fmt: skip
    on_ray = run_experiment(cells, str(tmp_path / "ray"), jobs=2, progress=False, batch_seeds=True, ray_address="local")
    local = run_experiment(cells, str(tmp_path / "local"), jobs=0, progress=False, batch_seeds=True)
    assert on_ray.keys() == local.keys()
    for cell in cells:
        result = json.loads((tmp_path / "ray" / "cells" / cell.name / "result.json").read_text())
        assert result["batched_with"] == [0, 1]
        a, b = (np.load(tmp_path / run / "cells" / cell.name / "evaluations.npz") for run in ("ray", "local"))
        np.testing.assert_array_equal(a["results"], b["results"])


def test_the_runner_trains_cells_seed_batch_cannot_stack_one_by_one(minari_root, tmp_path):
    """``--batch-seeds`` on image observations (CnnPolicy): SeedBatch refuses to stack them (NotBatchable), and the
    runner trains those cells one by one instead of stopping the experiment."""
    import json

    from sb3_offline.common.seed_batch import NotBatchable
    from sb3_offline.datasets import collect_dataset
    from sb3_offline.experiments.cell import Cell
    from sb3_offline.experiments.runner import run_experiment

    data = collect_dataset("tests/toyatari/batch-v0", "ToyAtari-v0", "random", n_steps=120, seed=0)
    kwargs = {"dataset": data.id, "offline_steps": 2, "batch_size": 4}
    with pytest.raises(NotBatchable, match="flat observations"):
        SeedBatch(DiscreteCQL, [0, 1], policy="CnnPolicy", **kwargs)
    cells = [Cell("offline", "discrete_cql", seed, 4, dataset=data.id, eval_freq=0, eval_episodes=1,
                  hyperparams={"policy": "CnnPolicy", "batch_size": 4}) for seed in (0, 1)]  # fmt: skip
    run_experiment(cells, str(tmp_path / "run"), jobs=0, progress=False, batch_seeds=True)
    for cell in cells:
        result = json.loads((tmp_path / "run" / "cells" / cell.name / "result.json").read_text())
        assert result["timesteps"] == 4 and "batched_with" not in result


@pytest.mark.parametrize("algo, fixture", [("iql", "pendulum_small"), ("discrete_cql", "cartpole_random"),
                                           ("calql", "pendulum_small")])  # fmt: skip
def test_a_group_stopped_after_a_checkpoint_resumes_to_the_same_evaluations(algo, fixture, request, tmp_path,
                                                                            monkeypatch):  # fmt: skip
    """Seeds side by side keep one checkpoint for the group; a group stopped after one goes on from it to the very
    evaluations (bit for bit) and weights of a group that never stopped. (The same under SIGKILL of the driver:
    ``test_a_batched_group_killed_mid_run_resumes_to_the_same_evaluations``.)"""
    import io
    import os

    from sb3_offline.experiments.cell import Cell, model_class
    from sb3_offline.experiments.training import train_cells_together

    th.set_num_threads(1)
    dataset = request.getfixturevalue(fixture)
    cells = [Cell("offline", algo, seed, 60, dataset=dataset.id, eval_freq=20, eval_episodes=1,
                  hyperparams={"batch_size": 16, "policy_kwargs": {"net_arch": [16, 16]}}) for seed in (0, 1, 2)]  # fmt: skip
    whole = train_cells_together(cells)

    saved: list[int] = []
    Stopped = stop_after_checkpoint(monkeypatch, group=True, step=30, saved=saved)
    folder = str(tmp_path / "group")
    with pytest.raises(Stopped):
        train_cells_together(cells, folder, 15)
    assert saved == [15, 30] and sorted(os.listdir(folder)) == ["latest.json", "step-30"]
    assert sorted(os.listdir(os.path.join(folder, "step-30"))) == ["replay_buffers.pkl", "replica-0", "replica-1",
                                                                   "replica-2"]  # fmt: skip
    resumed = train_cells_together(cells, folder, 15)
    assert saved == [15, 30, 45]  # none at the last step
    for a, b in zip(whole, resumed):
        assert b["result"]["resumed_from"] == 30 and a["result"]["resumed_from"] is None
        x, y = np.load(io.BytesIO(a["evaluations"])), np.load(io.BytesIO(b["evaluations"]))
        assert x["timesteps"].tolist() == y["timesteps"].tolist() == [20, 40, 60]
        np.testing.assert_array_equal(x["results"], y["results"])
        p, q = (model_class(cells[0]).load(io.BytesIO(o["model"])) for o in (a, b))
        for u, v in zip(p.policy.parameters(), q.policy.parameters()):
            assert th.equal(u, v)


def test_seed_batch_resumes_only_replicas_saved_together(pendulum_small):
    kwargs = _kwargs(pendulum_small, 20)
    models = SeedBatch(IQL, [0, 1], **kwargs).learn(10).models()
    with pytest.raises(ValueError, match="untrained models"):
        SeedBatch.of_models(models)
    other = IQL("MlpPolicy", None, seed=2, **kwargs)
    with pytest.raises(ValueError, match="saved at one step"):
        SeedBatch.of_models([*models, other], resume=True)
