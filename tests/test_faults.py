"""User errors and interrupts of the command line, each checked before any work (or kept when it comes mid-run)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from sb3_offline.cli import main

TINY = ["-params", "policy_kwargs:dict(net_arch=[16])", "batch_size:32"]


def _uniform(tmp_path, *extra):
    return ["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac", "--steps", "30", "--eval-episodes", "1",
            "-f", str(tmp_path / "run"), "--jobs", "0", "--quiet", *TINY, *extra]  # fmt: skip


@pytest.mark.parametrize("argv,option", [
    (["train", "--algo", "iql", "--env", "Pendulum-v1", "--eval-episodes", "0"], "--eval-episodes"),
    (["train", "--algo", "iql", "--env", "Pendulum-v1", "--threads", "-3"], "--threads"),
    (["evaluate", "--algo", "iql", "--model", "m.zip", "--n-episodes", "-2"], "-n/--n-episodes"),
    (["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac", "--steps", "10", "--seeds", "0"], "--seeds"),
    (["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac", "--steps", "10", "--seeds", "-1"], "--seeds"),
    (["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac", "--steps", "10", "--eval-episodes", "-2"],
     "--eval-episodes"),
])  # fmt: skip
def test_counts_that_cannot_be_are_refused_by_the_parser(argv, option, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_:
        main([*argv, "-f", str(tmp_path / "f")] if argv[0] != "evaluate" else argv)
    assert exit_.value.code == 2
    assert f"argument {option}" in capsys.readouterr().err
    assert not (tmp_path / "f").exists()


def test_an_experiment_shorter_than_its_eval_freq_is_evaluated_at_its_end(tmp_path):
    import numpy as np

    assert main(_uniform(tmp_path, "--eval-freq", "1000")) == 0
    evaluations = np.load(tmp_path / "run" / "cells" / "sac__Pendulum-v1__seed0" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [30]


def test_an_experiment_without_its_extra_is_refused_before_the_first_cell(tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "rliable" else real(name, *a))
    assert main(_uniform(tmp_path)) == 2
    assert "pip install 'sb3-offline[experiments]'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_plan_measures_and_runs_nothing(tmp_path, capsys):
    assert main(_uniform(tmp_path, "--plan", "--seeds", "2")) == 0
    out = capsys.readouterr().out
    plan = json.loads(out.strip().splitlines()[-1])
    assert [c["cell"] for c in plan["cells"]] == ["sac__Pendulum-v1__seed0", "sac__Pendulum-v1__seed1"]
    assert plan["cells_to_run"] == 2 and plan["rates"]["uniform/sac/Pendulum-v1"]["online"] > 0
    assert all(c["seconds"] > 0 and not c["done"] for c in plan["cells"])
    assert "no cell was trained" in out and not (tmp_path / "run" / "cells").exists()


def _stub_measurements(monkeypatch, measured: list, rates: dict[str, float] | None = None) -> None:
    """``plan``'s measurements replaced by ``rates``, each probe's name (and the probe) recorded in ``measured``."""
    from sb3_offline.experiments import plan as planning

    def measure(probe, steps=100, warmup=20):
        measured.append(probe)
        return dict(rates or {"offline": 0.5, "evaluation": 0.001})

    monkeypatch.setattr(planning, "measure_rates", measure)
    monkeypatch.setattr(planning, "measure_batched_rate",
                        lambda group, steps=100: measured.append(group) or (0.25, 0.5))  # fmt: skip
    monkeypatch.setattr(planning, "_envs", lambda probe: (None, type("E", (), {"spec": None})()))


def _finished(folder: str, cell, **result) -> None:
    from sb3_offline.experiments.training import this_processor

    os.makedirs(os.path.join(folder, "cells", cell.name))
    with open(os.path.join(folder, "cells", cell.name, "result.json"), "w") as f:
        json.dump({"processor": this_processor(), **result}, f)


def test_a_plan_takes_the_folder_s_finished_cells_rate_and_counts_from_each_checkpoint(tmp_path, monkeypatch):
    """A cell still to run costs its steps after its newest checkpoint: at the CPU time a step of the folder's
    finished cells of its label, on its target and trained the same way (alone or side by side), when there are any
    (nothing measured), else at the measured rates (its phases and its evaluations after the checkpoint's step). A
    finished cell shows what it took."""
    from sb3_offline.experiments import plan as planning
    from sb3_offline.experiments.cell import Cell

    folder = str(tmp_path)
    cell = lambda algo, seed, data="x", **kw: Cell("offline", algo, seed, 1000, dataset=f"d/{data}-v0", eval_freq=100, **kw)  # noqa: E731
    _finished(folder, cell("calql", 0), timesteps=1000, cpu_seconds=200.0, seconds=900.0)
    _finished(folder, cell("iql", 0), timesteps=500, seconds=50.0)  # a cell cut at 500 steps by an older command
    _finished(folder, cell("edac", 0), timesteps=1000, cpu_seconds=100.0, batched_with=[0, 1, 2])
    # finished on another processor, and before processors were recorded: their rates are not this machine's
    _finished(folder, cell("afu", 2), timesteps=1000, cpu_seconds=10.0, processor="Another CPU (avx2)")
    _finished(folder, cell("afu", 3), timesteps=1000, cpu_seconds=10.0, processor=None)
    for name, step in [("calql__d-x-v0__seed1", 400), ("afu__d-x-v0__seed0", 250)]:
        os.makedirs(os.path.join(folder, "checkpoints", name, f"step-{step}"))
        open(os.path.join(folder, "checkpoints", name, f"step-{step}", "state.pkl"), "w").close()
        with open(os.path.join(folder, "checkpoints", name, "latest.json"), "w") as f:
            json.dump({"step": f"step-{step}"}, f)
    measured: list = []
    _stub_measurements(monkeypatch, measured)
    cells = [cell("calql", 0), cell("calql", 1), cell("calql", 0, "y"), cell("iql", 0), cell("iql", 1),
             cell("iql", 1, variant="slow"), cell("afu", 0), cell("afu", 1), cell("afu", 2), cell("afu", 3),
             cell("edac", 0), cell("edac", 3)]  # fmt: skip
    out = planning.plan(cells, folder)
    rows = {row["cell"]: row for row in out["cells"]}
    assert rows["calql__d-x-v0__seed0"] == {"cell": "calql__d-x-v0__seed0", "steps": 1000, "done": True, "seconds": 200.0}
    assert rows["iql__d-x-v0__seed0"]["seconds"] == 50.0  # wall time: it recorded no CPU time
    # 600 steps after the checkpoint at the finished seed's 0.2 s a step (its CPU time, not its wall time)
    assert rows["calql__d-x-v0__seed1"]["seconds"] == pytest.approx(120.0)
    assert rows["calql__d-x-v0__seed1"]["from_step"] == 400 and rows["calql__d-x-v0__seed1"]["rate"] == "finished cells"
    assert rows["iql__d-x-v0__seed1"]["seconds"] == pytest.approx(100.0)  # 0.1 s a step: 50 s over its 500 steps
    # measured: Cal-QL on another dataset, IQL's variant "slow" (another label), AFU (no finished cell: once, for
    # both seeds), and EDAC seed 3, which trains alone where the finished seed trained in a group of 3
    assert [p.name for p in measured] == ["calql__d-y-v0__seed0", "iql[slow]__d-x-v0__seed1", "afu__d-x-v0__seed0",
                                          "edac__d-x-v0__seed3"]  # fmt: skip
    # AFU seed 0 from its checkpoint at 250: 750 steps and the evaluations at 300 to 1000 (8, of 10 episodes of up to
    # 1000 steps); seed 1 whole: 1000 steps and 10 evaluations (none at step 0)
    assert rows["afu__d-x-v0__seed0"]["seconds"] == pytest.approx(750 * 0.5 + 8 * 10 * 1000 * 0.001)
    assert rows["afu__d-x-v0__seed1"]["seconds"] == pytest.approx(1000 * 0.5 + 10 * 10 * 1000 * 0.001)
    assert rows["afu__d-x-v0__seed1"]["rate"] == "measured"
    from sb3_offline.experiments.training import this_processor

    assert out["processor"] == this_processor()
    assert out["cells_to_run"] == 7
    assert out["core_hours"] == round((120 + 600 + 100 + 600 + 455 + 600 + 600) / 3600, 2)
    # with --batch-seeds, EDAC seeds 1 to 3 would go side by side: a group of 3, the finished group's rate
    before = len(measured)
    out = planning.plan([cell("edac", s) for s in range(4)], folder, batch_seeds=True)
    assert len(measured) == before  # nothing measured: the group's rate is the finished group's
    rows = {row["cell"]: row for row in out["cells"]}
    assert rows["edac__d-x-v0__seed3"] == {"cell": "edac__d-x-v0__seed3", "steps": 1000, "done": False,
                                           "seconds": 100.0, "rate": "finished cells"}  # fmt: skip


def test_a_plan_counts_the_evaluations_the_runner_makes():
    """One every eval_freq steps and a last one at the end when it falls between them, none at step 0; after a
    checkpoint, only those past its step (a checkpoint's step has had its own)."""
    from sb3_offline.experiments.cell import Cell
    from sb3_offline.experiments.plan import cell_seconds

    cell = Cell("offline", "iql", 0, 1050, dataset="d/x-v0", eval_freq=100, eval_episodes=1)
    evaluations = lambda start: cell_seconds(cell, {"offline": 0.0, "evaluation": 1.0}, 1, start)  # noqa: E731
    assert [evaluations(start) for start in (0, 430, 1000, 1050)] == [11, 7, 1, 0]
    whole = Cell("offline-to-online", "iql", 0, 1000, dataset="d/x-v0", eval_freq=100, eval_episodes=1,
                 hyperparams={"offline_steps": 600})  # fmt: skip
    rates = {"offline": 1.0, "online": 10.0, "evaluation": 0.0}
    assert cell_seconds(whole, rates, 1) == 600 + 4000 and cell_seconds(whole, rates, 1, 800) == 2000


def test_a_plan_times_an_unmade_source_on_the_model_its_cells_will_train(tmp_path, monkeypatch):
    """Before the offline-to-online source is made, a cell is timed online in the env on the model it will train:
    the yml's entry for its env and its own hyperparameters, not the algorithm's class defaults (Cal-QL's default
    3 x 256 critics and 10 sampled actions cost 3x the Pendulum entry's 2 x 256 and 4); SAC is SAC-N."""
    from sb3_offline.experiments.cell import Cell
    from sb3_offline.experiments.plan import online_probe
    from sb3_offline.experiments.training import _build, _envs

    dataset = "experiments/pendulum/sac-afu-400-eval2x200-seed0-v0"
    cell = Cell("offline-to-online", "calql", 0, 400, dataset=dataset, hyperparams={"offline_steps": 200, "cql_alpha": 5.0})
    probe = online_probe(cell, "Pendulum-v1")
    assert probe.protocol == "uniform" and probe.env == "Pendulum-v1" and probe.dataset is None
    train_env, _ = _envs(probe)
    model = _build(probe, train_env, "Pendulum-v1")
    assert model.n_actions == 4 and model.cql_alpha == 5.0  # the Pendulum-v1 entry's 4, the cell's own 5.0
    assert [m.out_features for m in model.policy.critic.q_net if hasattr(m, "out_features")] == [256, 256, 1]
    sac = online_probe(Cell("offline-to-online", "sac", 0, 400, dataset=dataset, hyperparams={"offline_steps": 200}),
                       "Pendulum-v1")  # fmt: skip
    assert sac.algo == "sacn" and sac.hyperparams["n_critics"] == 2
    # and plan() measures that probe, not the cell's algorithm as the uniform protocol's defaults would build it
    from sb3_offline.experiments import plan as planning

    measured: list = []
    monkeypatch.setattr(planning, "measure_rates", lambda probe, steps=100: measured.append(probe) or
                        {"online": 0.1, "evaluation": 0.001})  # fmt: skip
    out = planning.plan([cell], str(tmp_path), env_id="Pendulum-v1")
    assert [p.protocol for p in measured] == ["uniform"] and measured[0].hyperparams["n_actions"] == 4
    # both phases at the online rate, and one evaluation (at the end: eval_freq 1000) of 10 episodes of 200 steps
    assert out["cells"][0]["seconds"] == pytest.approx(400 * 0.1 + 10 * 200 * 0.001)


def test_a_plan_with_batch_seeds_times_the_groups_side_by_side(tmp_path, pendulum_small, capsys):
    """``--plan --batch-seeds``: each group of seeds is timed as it will train (SeedBatch), and its cells cost their
    share of the group's steps; without the flag, each seed is timed alone."""
    argv = ["experiment", "offline", "--datasets", pendulum_small.id, "--algos", "iql", "--seeds", "3", "--steps", "200",
            "--eval-freq", "100", "--eval-episodes", "1", "-f", str(tmp_path / "run"), "--plan",
            "-params", "batch_size:16", "policy_kwargs:dict(net_arch=[16])"]  # fmt: skip
    assert main([*argv, "--batch-seeds"]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    together = json.loads(printed[-1])
    key = f"offline/iql/{pendulum_small.id}/3 seeds side by side"
    speedup = together["side_by_side"][key]["speedup"]
    assert f"{key}: {speedup:.2f}x the per-seed speed of a seed trained alone (" in printed[-3]
    assert together["rates"][key]["offline"] > 0 and not (tmp_path / "run" / "cells").exists()
    evaluation = together["rates"][f"offline/iql/{pendulum_small.id}"]["evaluation"]
    for cell in together["cells"]:  # 200 steps at the group's per-seed rate, and 2 evaluations of up to 200 steps
        assert cell["seconds"] == pytest.approx(200 * together["rates"][key]["offline"] + 2 * 200 * evaluation, abs=0.1)
    # the group's rate a seed beside the one of a seed alone, and their ratio
    side = together["side_by_side"][key]  # (a seed alone timed in the same rounds as the group)
    assert side["side_by_side"] == together["rates"][key]["offline"] and side["alone"] > 0
    assert side["speedup"] == round(side["alone"] / side["side_by_side"], 2)
    assert main(argv) == 0
    alone = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert key not in alone["rates"] and "side_by_side" not in alone and alone["cells_to_run"] == 3
    assert main([*argv, "--algos", "iql", "sacn", "--batch-seeds", "sacn"]) == 0  # IQL's seeds alone, SAC-N's grouped
    named = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert list(named["side_by_side"]) == [f"offline/sacn/{pendulum_small.id}/3 seeds side by side"]


@pytest.mark.parametrize("content,problem", [("default: {beta: [1, 2\n", "line 2"),
                                             ("default: !!python/object/apply:os.system ['true']\n", "line 1")])
def test_a_yaml_file_that_is_not_plain_yaml_is_one_line(tmp_path, capsys, content, problem):
    conf = tmp_path / "iql.yml"
    conf.write_text(content)
    argv = ["train", "--algo", "iql", "--env", "Pendulum-v1", "-conf", str(conf), "-f", str(tmp_path / "logs")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"{conf}, {problem}" in err and "not a plain YAML" in err
    assert not (tmp_path / "logs").exists()


def test_a_device_that_is_not_a_device_is_one_line_and_leaves_no_run_folder(tmp_path, capsys):
    argv = ["train", "--algo", "iql", "--env", "Pendulum-v1", "--online-steps", "10", "--device", "gpu",
            "-f", str(tmp_path / "logs")]  # fmt: skip
    assert main(argv) == 2
    assert "--device gpu: not a torch device" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


def test_a_run_refused_on_its_input_leaves_no_run_folder(tmp_path, pendulum_small, capsys):
    argv = ["train", "--algo", "iql", "--dataset", pendulum_small.id, "--env", "MountainCarContinuous-v0",
            "--offline-steps", "10", "-f", str(tmp_path / "logs")]  # fmt: skip
    assert main(argv) == 2
    assert "does not match dataset" in capsys.readouterr().err
    assert not (tmp_path / "logs" / "iql").exists() or not os.listdir(tmp_path / "logs" / "iql")


def test_rl_zoo_s_search_options_point_to_the_zoo_entry(capsys):
    assert main(["train", "--algo", "iql", "--env", "Pendulum-v1", "-optimize", "--n-trials", "3"]) == 2
    err = capsys.readouterr().err
    assert "python -m sb3_offline.zoo.train --algo iql --env Pendulum-v1 -optimize --n-trials 3" in err


def test_rl_zoo_s_run_options_work_in_train(tmp_path, pendulum_small):
    argv = ["train", "--algo", "iql", "--dataset", pendulum_small.id, "--offline-steps", "20", "--online-steps", "0",
            "--eval-freq", "10", "--eval-episodes", "1", "--n-eval-envs", "2", "--save-replay-buffer", "-uuid",
            "--eval-env-kwargs", "g:9.0", "-f", str(tmp_path / "logs"), "--no-progress", *TINY]  # fmt: skip
    assert main(argv) == 0
    (run,) = os.listdir(tmp_path / "logs" / "iql")
    assert run.startswith("Pendulum-v1_1_") and len(run) == len("Pendulum-v1_1_") + 36  # RL Zoo's -uuid
    assert os.path.isfile(tmp_path / "logs" / "iql" / run / "replay_buffer.pkl")


def test_ctrl_c_keeps_the_run(tmp_path, pendulum_small):
    """SIGINT mid-training: rc 130, the model saved, a final evaluation in result.json (as RL Zoo saves on Ctrl-C)."""
    argv = [sys.executable, "-m", "sb3_offline.cli", "train", "--algo", "iql", "--dataset", pendulum_small.id,
            "--offline-steps", "100000", "--online-steps", "0", "--eval-freq", "50", "--eval-episodes", "1",
            "--threads", "1", "--no-progress", "-f", str(tmp_path / "logs"), *TINY]  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    # Ctrl-C as a terminal gives it: a suite started in the background (`pytest ... &` from a script) runs with SIGINT
    # ignored, and a child inherits that, so the child's SIGINT is set back to the default before it starts.
    process = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    npz = tmp_path / "logs" / "iql" / "Pendulum-v1_1" / "evaluations.npz"
    deadline = time.time() + 900  # a loaded CI machine may take minutes to import and reach the first evaluation
    while not npz.exists() and process.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    if not npz.exists():  # interrupted before training began, the test would check nothing
        process.kill()
        pytest.fail(f"no evaluation after {time.time() - deadline + 900:.0f} s: {process.communicate()[1][-2000:]}")
    process.send_signal(signal.SIGINT)
    try:
        out, err = process.communicate(timeout=300)
    finally:  # never leave a 100k-step training behind a failed test
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    run = tmp_path / "logs" / "iql" / "Pendulum-v1_1"
    result = json.load(open(run / "result.json"))
    assert 0 < result["interrupted_at"] < 100000 and result["timesteps"] == result["interrupted_at"]
    assert (run / "Pendulum-v1.zip").is_file() and "interrupted at step" in out and "Traceback" not in err


def test_normalize_observations_without_a_dataset_is_refused():
    from sb3_offline import AFU

    with pytest.raises(ValueError, match="normalize_observations=True takes the statistics from a dataset"):
        AFU("MlpPolicy", "Pendulum-v1", normalize_observations=True)


def test_vec_normalize_on_an_online_only_model_says_why_without_a_dataset():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_offline import AFU

    with pytest.raises(ValueError, match="replay buffer keeps raw rows") as error:
        AFU("MlpPolicy", VecNormalize(make_vec_env("Pendulum-v1", n_envs=1)))
    assert "the dataset's rows" not in str(error.value)


def test_record_video_runs_rl_zoo_s_own_with_our_algorithms():
    pytest.importorskip("rl_zoo3")
    done = subprocess.run([sys.executable, "-m", "sb3_offline.zoo.record_video", "--help"], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "iql" in done.stdout and "calql" in done.stdout  # --algo's choices: RL Zoo's, with ours registered


def test_offline_to_online_on_datasets_of_one_s_own(tmp_path, pendulum_small):
    import numpy as np

    folder = tmp_path / "run"
    argv = ["experiment", "offline-to-online", "--datasets", pendulum_small.id, "--algos", "iql", "--seeds", "1",
            "--offline-steps", "20", "--online-steps", "20", "--eval-freq", "20", "--eval-episodes", "1",
            "--no-study-hyperparams", "-f", str(folder), "--jobs", "0", "--quiet", *TINY]  # fmt: skip
    assert main(argv) == 0
    cell = json.load(open(folder / "cells" / f"iql__{pendulum_small.id.replace('/', '-')}__seed0" / "result.json"))
    assert cell["cell"]["hyperparams"]["offline_steps"] == 20 and cell["timesteps"] == 40
    assert cell["dataset_fingerprint"]["dataset"] == pendulum_small.id
    evaluations = np.load(folder / "cells" / f"iql__{pendulum_small.id.replace('/', '-')}__seed0" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [20, 40]
    assert main(["experiment", "offline-to-online", "--datasets", pendulum_small.id, "--env", "Pendulum-v1",
                 "--algos", "iql", "-f", str(folder)]) == 2  # fmt: skip


def test_an_error_raised_while_a_ctrl_c_is_handled_counts_as_the_ctrl_c():
    """A Ctrl-C inside ``torch.save`` (an evaluation saving its best model) surfaces as the zip writer's RuntimeError
    with the KeyboardInterrupt as its context: the run stops there as for a Ctrl-C; other errors are errors."""
    from sb3_offline.run import _from_interrupt

    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos") from None
    except RuntimeError as error:
        chained = error
    chained.__context__ = KeyboardInterrupt()
    assert _from_interrupt(chained) and _from_interrupt(KeyboardInterrupt())
    assert not _from_interrupt(RuntimeError("a real error")) and not _from_interrupt(ValueError())


def test_the_plan_times_a_probe_by_cpu_time_not_the_wall_clock():
    """A probe that waits (as one beside a busy core is descheduled) costs the plan no more than its CPU time."""
    import time

    from sb3_offline.experiments.plan import _timed_learn

    class Waiting:
        def learn(self, steps, reset_num_timesteps=False):
            time.sleep(0.2)

    assert _timed_learn(Waiting(), 10) < 0.005  # the wall clock would say 0.02 a step


def test_a_processor_is_its_model_name_and_widest_vector_extension(tmp_path):
    from sb3_offline.experiments.training import this_processor

    intel = tmp_path / "intel"
    core = "model name\t: Intel(R) Xeon(R) Gold 6230\nflags\t\t: fpu sse4_2 avx avx2 fma\n"
    intel.write_text(f"processor\t: 0\n{core}processor\t: 1\n{core}")
    assert this_processor(str(intel)) == "Intel(R) Xeon(R) Gold 6230 (avx2)"
    arm = tmp_path / "arm"
    arm.write_text("processor\t: 0\nFeatures\t: fp asimd evtstrm aes\nModel\t\t: Raspberry Pi 4 Model B Rev 1.4\n")
    assert this_processor(str(arm)) == "Raspberry Pi 4 Model B Rev 1.4 (asimd)"
    assert this_processor(str(tmp_path / "none")) != ""  # no /proc/cpuinfo (macOS, Windows): the platform's name
