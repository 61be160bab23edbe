"""``sb3-offline train | collect | evaluate``: RL-Zoo-style runs on Minari datasets."""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from sb3_offline.registry import ALGOS, SB3_ALGOS, algo_class
from sb3_offline.run import dataset_env, make_env

if TYPE_CHECKING:
    import gymnasium as gym

class CLIError(ValueError):
    """A user error: printed as one line (a traceback with ``--verbose 2``), exit status 2."""


def run_folder(log_folder: str, algo: str, name: str) -> str:
    """``LOGDIR/<algo>/<name>_<k>`` with ``k`` one more than the largest already there (RL Zoo's layout).

    Race-free: a folder another process created first is skipped, so runs started at once get different folders."""
    base = os.path.join(log_folder, algo)
    os.makedirs(base, exist_ok=True)
    # Not RL Zoo's get_latest_run_id: importing rl_zoo3 patches gymnasium's TimeLimit for the whole process.
    taken = [d[len(name) + 1 :] for d in os.listdir(base) if d.startswith(name + "_")]
    k = max([int(t) for t in taken if t.isdigit()], default=0) + 1
    while True:
        path = os.path.join(base, f"{name}_{k}")
        try:
            os.makedirs(path)
            return path
        except FileExistsError:
            k += 1


def write_run_file(path: str, content: Any) -> None:
    """``config.yml`` / ``result.json`` of a run folder, written atomically (whole or not at all)."""
    from sb3_offline.files import atomic_open

    with atomic_open(path, "w") as f:
        if path.endswith(".json"):
            json.dump(content, f, indent=2)
        else:
            yaml.safe_dump(content, f, sort_keys=False)


def _yaml_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _yaml_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_yaml_safe(v) for v in value]
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)  # a schedule, an action noise...


def _env_id_of(dataset: str) -> str | None:
    """The env id of a dataset, without building a recipe that is not on disk yet."""
    from sb3_offline.datasets.ids import open_dataset
    from sb3_offline.datasets.loading import dataset_exists
    from sb3_offline.datasets.recipes import RECIPE_ENVS, is_recipe_id, parse_recipe_id

    if is_recipe_id(dataset) and not dataset_exists(dataset):
        return RECIPE_ENVS[parse_recipe_id(dataset)[0]].env_id
    env = open_dataset(dataset, build=False).recover_environment(eval_env=True)
    env.close()
    return env.spec.id if env.spec is not None else None


def zoo_function(name: str, key: str):
    """One of RL Zoo's own helpers (``rl_zoo3.utils``), for the yml keys that RL Zoo defines: the [zoo] extra."""
    try:
        import rl_zoo3.utils
    except ImportError:
        raise CLIError(f"the yml key {key!r} is RL Zoo's: install the [zoo] extra (pip install 'sb3-offline[zoo]')") from None
    return getattr(rl_zoo3.utils, name)


def zoo_keys(special: dict[str, Any], dataset: str | None) -> dict[str, Any]:
    """RL Zoo's env and run keys of a yml entry, applied as RL Zoo applies them, or refused with the reason.

    :return: ``n_envs``, ``env_wrapper`` / ``vec_env_wrapper`` (classes or None), ``callbacks``, ``frame_stack``,
        ``monitor_kwargs``, ``action_noise`` (a function of the number of actions, or None).
    """
    import numpy as np
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    from sb3_offline.common.checks import VEC_NORMALIZE_FIX

    if special.get("normalize"):
        raise CLIError(f"normalize: {special['normalize']!r}: {VEC_NORMALIZE_FIX}")
    n_envs = special.get("n_envs", 1)
    if not (isinstance(n_envs, int) and not isinstance(n_envs, bool) and n_envs >= 1):
        raise CLIError(f"n_envs must be an int >= 1, not {n_envs!r}")
    frame_stack = special.get("frame_stack")
    if frame_stack and dataset is not None:
        raise CLIError(
            f"frame_stack: {frame_stack}: a dataset's rows are single observations, so a model trained on them "
            "cannot act on stacked frames. Stack the frames in the env the dataset is collected in, or drop frame_stack."
        )
    out: dict[str, Any] = {"n_envs": n_envs, "frame_stack": frame_stack, "monitor_kwargs": special.get("monitor_kwargs")}
    for key in ("env_wrapper", "vec_env_wrapper"):
        out[key] = zoo_function("get_wrapper_class", key)(special, key) if special.get(key) else None
    out["callbacks"] = zoo_function("get_callback_list", "callback")(special) if special.get("callback") else []
    noise_type, noise_std = special.get("noise_type"), special.get("noise_std")
    out["action_noise"] = None
    if noise_type is not None:
        kinds = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}
        if str(noise_type).strip() not in kinds or not isinstance(noise_std, (int, float)):
            raise CLIError(f"noise_type {noise_type!r} / noise_std {noise_std!r}: use {' or '.join(kinds)} with a number")
        noise_cls = kinds[str(noise_type).strip()]
        out["action_noise"] = lambda n: noise_cls(np.zeros(n), noise_std * np.ones(n))
    return out


def _spec_summary(env: gym.Env) -> dict[str, Any]:
    spec = env.unwrapped.spec if env.spec is None else env.spec
    return {"id": spec.id, "kwargs": _yaml_safe(dict(spec.kwargs)), "max_episode_steps": spec.max_episode_steps}


def check_device(device: str) -> None:
    """``--device``: ``auto``, or a torch device this machine has (``cpu``, ``cuda``, ``cuda:N``, ``mps``)."""
    import torch as th

    if device == "auto":
        return
    try:
        kind = th.device(device).type
    except RuntimeError:
        raise CLIError(f"--device {device}: not a torch device; use auto, cpu, cuda or cuda:N") from None
    if kind == "cuda" and not th.cuda.is_available():
        raise CLIError(f"--device {device}: CUDA is not available on this machine (use --device cpu or auto)")


def cmd_train(args: argparse.Namespace) -> int:
    """``sb3-offline train``: RL Zoo's options read into one run of :mod:`sb3_offline.run`'s path, in a run folder of
    RL Zoo's layout. Ctrl-C stops the training and keeps the run (its model, a final evaluation and result.json)."""
    import importlib

    import torch as th
    from stable_baselines3.common.callbacks import CheckpointCallback

    from sb3_offline.common.callbacks import OnTimesteps
    from sb3_offline.common.checks import check_hyperparameters
    from sb3_offline.datasets.ids import load_offline_data
    from sb3_offline.run import evaluation_callback, hyperparams_for, seed_eval_env, summarize, train_and_evaluate

    if args.threads:
        th.set_num_threads(args.threads)
    for module in args.gym_packages:  # RL Zoo's --gym-packages: modules that register envs
        importlib.import_module(module)
    cls = algo_class(args.algo, sb3=False)
    check_device(args.device)
    if args.dataset is None and args.env is None:
        raise CLIError("give --dataset (offline, then online if configured) or --env (online only)")
    if args.trained_agent:
        _check_model_file(args.trained_agent, "--trained-agent")
    # Everything is checked before the dataset is read or a recipe built.
    env_id = args.env or _env_id_of(args.dataset)
    key, params, special = hyperparams_for(args.algo, args.dataset, env_id, args.hyperparams, args.conf_file)
    if args.dataset is None and special.get("dataset"):  # a yml written for RL Zoo's train loop names its dataset
        args.dataset = special["dataset"]
    if args.offline_steps is not None:
        params["offline_steps"] = args.offline_steps
    if args.online_steps is not None:
        params["online_steps"] = args.online_steps
    if args.dataset is None:
        if params.get("offline_steps"):
            if args.offline_steps or "offline_steps" in (args.hyperparams or {}):
                raise CLIError(f"offline_steps={params['offline_steps']} needs --dataset (offline steps train on a dataset)")
            if args.verbose:
                print(f"no --dataset: online only ({key}'s offline_steps={params['offline_steps']} is not used)")
        params["offline_steps"] = 0
    n_timesteps = args.n_timesteps if args.n_timesteps is not None else special.get("n_timesteps")
    if args.dataset is None and n_timesteps is None and not params.get("online_steps") and not args.trained_agent:
        raise CLIError(f"no --dataset and {key}'s online_steps is 0: give --online-steps N (or -n N) to train online")
    check_hyperparameters(**params, n_timesteps=n_timesteps)
    env_kwargs = {**(special.get("env_kwargs") or {}), **(args.env_kwargs or {})}
    zoo = zoo_keys(special, args.dataset)
    data = load_offline_data(args.dataset) if args.dataset else None  # builds a recipe dataset on first use
    env_name = env_id.replace("/", "-")  # RL Zoo's layout: <log folder>/<algo>/<env>_<k>/<env>.zip

    def one_env(eval_env: bool):
        return make_env(args.env, args.dataset, eval_env, env_kwargs, zoo["env_wrapper"], zoo["monitor_kwargs"])

    def vectorized(env_fn, n: int):
        from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack

        venv = DummyVecEnv([env_fn] * n)
        venv = zoo["vec_env_wrapper"](venv) if zoo["vec_env_wrapper"] is not None else venv
        return VecFrameStack(venv, zoo["frame_stack"]) if zoo["frame_stack"] else venv

    # SB3's EvalCallback needs a training env even when the run stays offline (it is never stepped then).
    plain = zoo["n_envs"] == 1 and zoo["vec_env_wrapper"] is None and not zoo["frame_stack"]
    env = one_env(False) if plain else vectorized(lambda: one_env(False), zoo["n_envs"])
    eval_env = one_env(True) if plain else vectorized(lambda: one_env(True), 1)
    if zoo["action_noise"] is not None:
        params["action_noise"] = zoo["action_noise"](int(np.prod(env.action_space.shape)))
    if args.trained_agent:  # RL Zoo's -i: go on from the saved model (never its offline phase again)
        overrides = {k: v for k, v in params.items() if k in (args.hyperparams or {}) and k not in ("policy_kwargs",)}
        overrides.update({k: getattr(args, k) for k in ("offline_steps", "online_steps") if getattr(args, k) is not None})
        model = cls.load(args.trained_agent, env=env, device=args.device, dataset=data, seed=args.seed,
                         verbose=args.verbose, **overrides)  # fmt: skip
    else:
        policy = special.get("policy", "MlpPolicy")
        model = cls(policy, env, dataset=data, seed=args.seed, device=args.device, verbose=args.verbose, **params)
    # The run folder is made once the model stands: a run refused on its input leaves no folder behind.
    folder = run_folder(args.log_folder, args.algo, env_name)
    model.tensorboard_log = os.path.join(args.tensorboard_log, env_name) if args.tensorboard_log else folder
    config = {
        "algo": args.algo,
        "dataset": args.dataset,
        "env": env_id,
        "env_spec": _spec_summary(_first_env(env)),
        "eval_env_spec": _spec_summary(_first_env(eval_env)),
        "hyperparams_key": key,
        "seed": args.seed,
        "n_timesteps": n_timesteps,
        "device": str(model.device),
        "trained_agent": args.trained_agent or None,
        "hyperparams": _yaml_safe(params),
    }
    write_run_file(os.path.join(folder, "config.yml"), config)
    write_zoo_files(folder, env_name, args, params, special, env_kwargs, env_id)
    seed_eval_env(eval_env, args.seed)
    # Evaluations and checkpoints at multiples of num_timesteps, in both phases, whatever n_envs (see OnTimesteps).
    evaluation = evaluation_callback(eval_env, args.eval_episodes, log_path=folder, best_model_save_path=folder)
    callbacks = list(zoo["callbacks"])
    if args.save_freq > 0:
        callbacks.append(OnTimesteps(args.save_freq, CheckpointCallback(1, folder, name_prefix="rl_model")))
    args.training_started = True  # from here a ValueError is a failure of the run, not of its input: a traceback
    interrupted = train_and_evaluate(model, n_timesteps, evaluation, args.eval_freq, callbacks,
                                     progress_bar=args.progress, stop_on_interrupt=True)  # fmt: skip
    model.save(os.path.join(folder, env_name))
    summary: dict[str, Any] = {"run_folder": folder, **summarize(model, evaluation, data)}
    if interrupted:
        summary["interrupted_at"] = model.num_timesteps
    write_run_file(os.path.join(folder, "result.json"), summary)
    mean, std, score = summary["mean_return"], summary["std_return"], summary["normalized_score"]
    if interrupted:
        model_path = os.path.join(folder, env_name + ".zip")
        print(f"interrupted at step {model.num_timesteps}: the model is saved ({model_path}); go on with -i {model_path}")
    print(
        f"{args.algo} on {args.dataset or env_id}: return {mean:.1f} +/- {std:.1f} over {args.eval_episodes} episodes", end=""
    )
    print(f", normalized score {score:.1f}" if score is not None else "", end="")
    print(f"\nrun folder: {folder}")
    return 130 if interrupted else 0


def _first_env(env: Any) -> Any:
    return env.envs[0] if hasattr(env, "envs") else env


def write_zoo_files(
    folder: str, env_name: str, args: argparse.Namespace, params: dict, special: dict, env_kwargs: dict, env_id: str
) -> None:
    """RL Zoo's ``<run>/<env>/config.yml`` (the hyperparameters) and ``args.yml`` (the command's arguments), so that
    RL Zoo's ``enjoy`` and ``plots`` read a run of ``sb3-offline train`` as one of their own."""
    zoo_dir = os.path.join(folder, env_name)
    os.makedirs(zoo_dir, exist_ok=True)
    hyperparams = {**params, **special, "dataset": args.dataset}
    hyperparams.pop("action_noise", None)
    if args.env is None and args.dataset is not None:  # the dataset's env: its kwargs and step limit, for `enjoy`
        env_kwargs = {**dataset_env(args.dataset)[1], **env_kwargs}
    if env_kwargs:
        hyperparams["env_kwargs"] = env_kwargs
    write_run_file(os.path.join(zoo_dir, "config.yml"), _yaml_safe(dict(sorted(hyperparams.items()))))
    arguments = {k: v for k, v in sorted(vars(args).items()) if k not in ("func", "training_started", "argv")}
    arguments.update(env=env_id, env_kwargs=env_kwargs or None)
    write_run_file(os.path.join(zoo_dir, "args.yml"), _yaml_safe(arguments))


def cmd_collect(args: argparse.Namespace) -> int:
    from sb3_offline.datasets import collect_dataset, make_dataset
    from sb3_offline.datasets.collect import check_can_write, check_reference_scores

    # Everything is checked before the policy is loaded or a step is taken.
    if args.recipe:  # an existing recipe dataset is returned as it is
        from sb3_offline.datasets.collect import check_dataset_id
        from sb3_offline.datasets.recipes import parse_recipe_id

        parse_recipe_id(args.dataset_id)
        check_dataset_id(args.dataset_id)
        ds = make_dataset(args.dataset_id, seed=args.seed, overwrite=args.overwrite)
    else:
        check_can_write(args.dataset_id, args.overwrite)
        if not args.env:
            raise CLIError("give --env (or --recipe for one of the project's recipe datasets)")
        check_reference_scores(args.ref_min_score, args.ref_max_score)
        policy: Any = "random"
        if args.policy and args.policy != "random":
            import stable_baselines3

            _check_model_file(args.policy, "--policy")
            name = args.policy_algo
            cls = algo_class(name) if name in ALGOS else getattr(stable_baselines3, name.upper(), None)
            if cls is None:
                raise CLIError(f"--policy-algo {name!r}: not one of {', '.join(ALGOS)} nor an SB3 algorithm")
            policy = cls.load(args.policy, device="cpu")
        ds = collect_dataset(
            args.dataset_id,
            args.env,
            policy,
            n_steps=args.n_steps,
            n_episodes=args.n_episodes,
            deterministic=args.deterministic,
            seed=args.seed,
            ref_min_score=args.ref_min_score,
            ref_max_score=args.ref_max_score,
            overwrite=args.overwrite,
        )
    print(f"{ds.id}: {ds.total_steps} transitions, {ds.total_episodes} episodes")
    return 0


def _check_model_file(path: str, option: str) -> None:
    if not (os.path.isfile(path) or os.path.isfile(path + ".zip")):
        raise CLIError(f"{option} {path}: no such file")


def cmd_evaluate(args: argparse.Namespace) -> int:
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_offline.run import normalized, seed_eval_env

    cls = algo_class(args.algo, sb3=False)
    check_device(args.device)
    _check_model_file(args.model, "--model")
    model = cls.load(args.model, device=args.device)
    if args.env is None and not model.dataset:
        raise CLIError("give --env (the model does not name a dataset to recover it from)")
    eval_env = make_env(args.env, model.dataset, eval_env=True)
    seed_eval_env(eval_env, args.seed)
    returns, lengths = evaluate_policy(
        model, eval_env, n_eval_episodes=args.n_episodes, deterministic=True, return_episode_rewards=True
    )
    mean = float(np.mean(returns))
    result = {"mean_return": mean, "std_return": float(np.std(returns)), "episode_lengths": [int(n) for n in lengths]}
    score = normalized(args.dataset or model.dataset or None, mean)
    if score is not None:
        result["normalized_score"] = score
    print(json.dumps(result))
    return 0


def cmd_experiment(args: argparse.Namespace) -> int:
    """``sb3-offline experiment uniform | offline``: several seeds of several algorithms, resumable, in parallel."""
    import importlib.util

    from sb3_offline.experiments.runner import Cell, run_experiment

    missing = [m for m in ("rliable", "matplotlib") if importlib.util.find_spec(m) is None]
    if missing:  # before the first cell, not after the last: the statistics and plots need them
        raise CLIError(f"sb3-offline experiment needs {' and '.join(missing)}: pip install 'sb3-offline[experiments]'")
    for name in args.algos:
        if name not in ALGOS and name not in SB3_ALGOS:
            raise CLIError(f"unknown algorithm {name!r}; available: {', '.join([*ALGOS, *SB3_ALGOS])}")
    if args.protocol == "offline" and any(name in SB3_ALGOS for name in args.algos):  # o2o: sac is SAC-N 2
        raise CLIError("the offline protocol trains on a dataset: SB3's sac / td3 / ddpg cannot (use sacn for SAC-N)")
    hyperparams = dict(args.hyperparams or {})
    schedules: dict[tuple[str, str], tuple[int, int]] = {}
    if args.protocol == "offline-to-online" and args.datasets:  # given datasets: no source runs
        if args.env is not None:
            raise CLIError("give --env (the source runs' env) or --datasets (datasets of your own), not both")
        for target in args.datasets:
            for algo in args.algos:
                schedules[(algo, target)] = _o2o_schedule(algo, target, args, hyperparams)
        targets, key = args.datasets, "dataset"
    elif args.protocol == "offline-to-online":
        from sb3_offline.experiments.offline_to_online import source_dataset, source_dataset_id

        if args.env is None or args.offline_steps is None or args.online_steps is None:
            raise CLIError("give --env, --offline-steps and --online-steps (the source runs' env and the schedule), "
                           "or --datasets to train on datasets of your own")  # fmt: skip

        sources = tuple(args.sources)
        source_steps = args.source_steps or args.offline_steps
        dataset = source_dataset_id(args.env, sources, source_steps, args.eval_freq, args.eval_episodes)
        if not args.quiet:
            print(f"source dataset {dataset}: evaluation episodes of {', '.join(sources)} online runs", file=sys.stderr)
        if not args.plan:
            source_dataset(dataset, args.env, sources, source_steps, args.eval_freq, args.eval_episodes, jobs=args.jobs)
        targets, key, args.steps = [dataset], "dataset", args.offline_steps + args.online_steps
        hyperparams["offline_steps"] = args.offline_steps
    else:
        targets = args.datasets if args.protocol == "offline" else [args.env]
        key = "dataset" if args.protocol == "offline" else "env"
    from sb3_offline.experiments.study import study_hyperparams

    def algo_hyperparams(algo: str, target: str) -> dict[str, Any]:
        own = {**hyperparams, "offline_steps": schedules[(algo, target)][0]} if (algo, target) in schedules else hyperparams
        if args.protocol == "offline" or not args.study_hyperparams:
            return own
        return {**study_hyperparams(algo), **own}

    def steps(algo: str, target: str) -> int:
        if (algo, target) in schedules:
            return sum(schedules[(algo, target)])
        if args.protocol == "offline" and args.steps is None:
            from sb3_offline.experiments.runner import yml_offline_steps

            return int(hyperparams["offline_steps"]) if "offline_steps" in hyperparams else yml_offline_steps(algo, target)
        return args.steps

    cells = [
        Cell(args.protocol, algo, seed, steps(algo, target), eval_freq=args.eval_freq,
             eval_episodes=args.eval_episodes, hyperparams=algo_hyperparams(algo, target), **{key: target})  # fmt: skip
        for target in targets
        for seed in range(args.seeds)  # seed by seed: a run cut short has every algorithm's first seeds
        for algo in args.algos
    ]
    name = args.env if args.protocol != "offline" and args.env else targets[0]
    folder = args.folder or os.path.join("experiments", f"{args.protocol}-{name.replace('/', '-')}")
    import shlex

    command = shlex.join(["sb3-offline", *args.argv]) if getattr(args, "argv", None) else None
    if args.plan:
        return print_plan(args, cells, folder)
    results = run_experiment(cells, folder, jobs=args.jobs, progress=not args.quiet, ray_address=args.ray_address,
                             command=command, reference=args.reference_return,
                             checkpoint_freq=args.checkpoint_freq)  # fmt: skip
    for name, entry in results.items():
        low, high = entry["final_iqm_low"], entry["final_iqm_high"]
        line = f"{name}: final IQM {entry['final_iqm']:.1f} [{low:.1f}, {high:.1f}] over {len(entry['seeds'])} seeds"
        if "final_normalized_iqm" in entry:
            line += f", normalized {entry['final_normalized_iqm'][0]:.1f}"
        print(line + f", regret {entry['study_regret']:.1f}")
    print(f"results: {os.path.join(folder, 'results.json')}")
    return 0


def _o2o_schedule(algo: str, dataset: str, args: argparse.Namespace, hyperparams: dict[str, Any]) -> tuple[int, int]:
    """The (offline, online) steps of an offline-to-online cell on a given dataset: ``--offline-steps`` /
    ``--online-steps``, else ``-params``, else the packaged yml's for the dataset (``sac`` is ``sacn``'s entry)."""
    from sb3_offline.run import hyperparams_for

    _, params, _ = hyperparams_for(algo, dataset, _env_id_of(dataset), name="sacn" if algo == "sac" else None)
    params.update({k: v for k, v in hyperparams.items() if k in ("offline_steps", "online_steps")})
    offline = args.offline_steps if args.offline_steps is not None else int(params.get("offline_steps", 0))
    online = args.online_steps if args.online_steps is not None else int(params.get("online_steps", 0))
    if offline + online == 0:
        raise CLIError(f"{algo} on {dataset}: the yml gives no offline_steps nor online_steps; give --offline-steps N")
    return offline, online


def print_plan(args: argparse.Namespace, cells: list, folder: str) -> int:
    """``--plan``: the cells and their measured estimate, nothing run (see :mod:`sb3_offline.experiments.plan`)."""
    from sb3_offline.datasets.loading import dataset_exists
    from sb3_offline.experiments.plan import plan, source_plan

    out = plan(cells, folder, env_id=getattr(args, "env", None))
    if args.protocol == "offline-to-online" and not args.datasets and not dataset_exists(cells[0].dataset):
        source_steps = args.source_steps or args.offline_steps
        out["source_runs"] = source_plan(args.env, tuple(args.sources), source_steps, args.eval_freq, args.eval_episodes)
        out["core_hours"] = round(out["core_hours"] + out["source_runs"]["core_hours"], 2)
    for row in out["cells"]:
        state = "done" if row["done"] else f"{row['seconds'] / 3600:.2f} core-hours"
        print(f"{row['cell']}: {row['steps']} steps, {state}")
    if "source_runs" in out:
        print(f"source runs ({', '.join(out['source_runs']['sources'])}): {out['source_runs']['core_hours']} core-hours")
    jobs = args.jobs or os.cpu_count() or 1
    print(f"to run: {out['cells_to_run']} of {len(cells)} cells, about {out['core_hours']} core-hours "
          f"({out['core_hours'] / jobs:.2f} hours on {jobs} jobs), measured on this machine; nothing was run")  # fmt: skip
    print(json.dumps(out))
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``sb3-offline plot RUN_FOLDER``: an experiment's curves, histograms and regret bars, with CSV beside each."""
    from sb3_offline.experiments.plots import plot_run

    if not os.path.isfile(os.path.join(args.run_folder, "results.json")):
        raise CLIError(f"{args.run_folder} holds no results.json: give the folder of an `sb3-offline experiment` run")
    for path in plot_run(args.run_folder):
        print(path)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``sb3-offline report RUN_FOLDER... -o PAGE``: the results page (see :mod:`sb3_offline.experiments.report`)."""
    from sb3_offline.experiments.report import write_page

    print(write_page(args.folders, args.output, figures=not args.no_figures))
    return 0


def parse_value(key: str, value: str) -> Any:
    """A ``-params`` value: a Python literal (or ``dict(...)`` / a named torch class), else a plain word as a string
    (``variant:beta``); anything else (``0.9x``, an unbalanced ``dict(``) is an error naming the key."""
    from sb3_offline.hyperparams.safe_eval import parse_kwargs

    try:
        return parse_kwargs(f"dict(v={value})", name=key)["v"]
    except ValueError:
        if key.endswith("_kwargs") or not re.fullmatch(r"[A-Za-z_][\w.\-]*", value):
            raise ValueError(f"{key}: {value!r} is neither a Python literal nor a plain word") from None
        return value


class _ParseHyperparams(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        out = {}
        for item in values:
            key, sep, value = item.partition(":")
            if not sep or not key:
                raise argparse.ArgumentError(self, f"{item!r}: write key:value (e.g. beta:3.0)")
            try:
                out[key] = parse_value(key, value)
            except ValueError as e:
                raise argparse.ArgumentError(self, str(e)) from e
        setattr(namespace, self.dest, out)


def _count(minimum: int):
    """An argparse type: an int of at least ``minimum``, else the option's own error (no traceback)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} is below {minimum}")
        return value

    parse.__name__ = f"int >= {minimum}"
    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-offline", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser("train", help="train an algorithm on a dataset (then online, if configured)")
    train.add_argument("--algo", required=True, choices=list(ALGOS))
    train.add_argument("--dataset", help="Minari dataset id (recipe ids are built on first use); omit to train online")
    train.add_argument("--env", help="env id for online steps and evaluation (default: the dataset's eval env)")
    train.add_argument("-conf", "--conf-file", help="hyperparameter YAML (default: the packaged <algo>.yml)")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--offline-steps", type=int)
    train.add_argument("--online-steps", type=int)
    train.add_argument("-n", "--n-timesteps", type=int, help="offline + online steps (default: the configured schedule)")
    train.add_argument("--eval-freq", type=int, default=5000, help="evaluate every N steps (both phases)")
    train.add_argument("--eval-episodes", type=_count(1), default=10)
    train.add_argument("-f", "--log-folder", default="logs")
    train.add_argument("--device", default="auto")
    train.add_argument("--threads", "--num-threads", type=_count(0), default=0, help="torch threads (0: torch's default)")
    train.add_argument("--verbose", type=int, default=0, help="1: progress messages, 2: also tracebacks on errors")
    train.add_argument("--no-progress", dest="progress", action="store_false", help="hide the progress bar")
    train.add_argument("-P", "--progress", dest="progress", action="store_true", default=True,
                       help="show the progress bar (the default; RL Zoo's flag, accepted)")  # fmt: skip
    train.add_argument("-params", "--hyperparams", nargs="+", action=_ParseHyperparams, help="overrides, e.g. beta:3.0")
    train.add_argument("-tb", "--tensorboard-log", default="", help="TensorBoard folder (default: the run folder)")
    train.add_argument("-i", "--trained-agent", default="", help="a saved model zip to go on training (RL Zoo's -i)")
    train.add_argument("--save-freq", type=int, default=-1, help="save a checkpoint every N steps (negative: none)")
    train.add_argument("--env-kwargs", nargs="+", action=_ParseHyperparams, help="env constructor kwargs, e.g. g:4.0")
    train.add_argument("--gym-packages", nargs="+", default=[], help="modules to import first (they register envs)")
    train.set_defaults(func=cmd_train)

    collect = sub.add_parser("collect", help="make a Minari dataset (a recipe, or a policy run in an env)")
    collect.add_argument("--dataset-id", required=True)
    collect.add_argument("--recipe", action="store_true", help="build the recipe dataset of this id")
    collect.add_argument("--env")
    collect.add_argument("--policy", default="random", help="'random' or the path of a saved model zip")
    collect.add_argument("--policy-algo", default="sac", help="the algorithm of --policy (sac, td3, iql, ...)")
    collect.add_argument("--n-steps", type=int)
    collect.add_argument("--n-episodes", type=int)
    collect.add_argument("--deterministic", action="store_true")
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument("--ref-min-score", type=float)
    collect.add_argument("--ref-max-score", type=float)
    collect.add_argument("--overwrite", action="store_true")
    collect.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    collect.set_defaults(func=cmd_collect)

    evaluate = sub.add_parser("evaluate", help="evaluate a saved model")
    evaluate.add_argument("--algo", required=True, choices=list(ALGOS))
    evaluate.add_argument("--model", required=True, help="path of the saved model zip")
    evaluate.add_argument("--env")
    evaluate.add_argument("--dataset", help="dataset whose reference scores normalize the return")
    evaluate.add_argument("--n-episodes", type=_count(1), default=10)
    evaluate.add_argument("--seed", type=int, default=0, help="seed of the evaluation episodes")
    evaluate.add_argument("--device", default="auto")
    evaluate.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    evaluate.set_defaults(func=cmd_evaluate)

    experiment = sub.add_parser("experiment", help="several seeds of several algorithms (the seed study's protocols)")
    protocols = experiment.add_subparsers(dest="protocol", required=True)
    uniform = protocols.add_parser("uniform", help="off-policy from uniform (state, action) samples of a settable env")
    uniform.add_argument("--env", required=True, help="Pendulum-v1, MountainCarContinuous-v0, LunarLanderContinuous-v3, ...")
    offline = protocols.add_parser("offline", help="offline training on datasets: the D4RL-style table")
    offline.add_argument("--datasets", nargs="+", required=True)
    o2o = protocols.add_parser("offline-to-online", help="offline on the evaluation episodes of online runs, then online")
    o2o.add_argument("--env", help="the env of the source runs, whose evaluation episodes make the dataset")
    o2o.add_argument("--datasets", nargs="+", help="datasets of your own instead of source runs (the yml's schedule)")
    o2o.add_argument("--offline-steps", type=_count(0), help="offline steps (with --datasets: default the yml's)")
    o2o.add_argument("--online-steps", type=_count(0), help="online steps (with --datasets: default the yml's)")
    o2o.add_argument("--sources", nargs="+", default=["sac", "afu"], help="the online runs whose evaluations make the data")
    o2o.add_argument("--source-steps", type=int, help="env steps of each source run (default: --offline-steps)")
    uniform.add_argument("--steps", type=_count(1), required=True, help="env steps, one gradient step each")
    offline.add_argument(
        "--steps", type=_count(1), help="offline gradient steps of every cell (default: each algorithm's yml for the dataset)"
    )
    for protocol in (uniform, o2o):
        protocol.add_argument(
            "--study-hyperparams", action=argparse.BooleanOptionalAction, default=True,
            help="the seed study's settings (sb3_offline.experiments.study), under -params (default: on); "
            "--no-study-hyperparams: the algorithms' defaults (uniform) or this project's yml (offline-to-online)",
        )  # fmt: skip
    for protocol in (uniform, offline, o2o):
        protocol.add_argument("--algos", nargs="+", required=True)
        protocol.add_argument("--seeds", type=_count(1), default=3, help="seeds 0 .. N-1")
        protocol.add_argument("--eval-freq", type=_count(1), default=1000)
        protocol.add_argument("--eval-episodes", type=_count(1), default=10)
        protocol.add_argument("-f", "--folder", help="the run folder (default: experiments/<protocol>-<target>)")
        protocol.add_argument("--jobs", type=_count(0), help="cells at once (default: the cores; 0: in this process)")
        protocol.add_argument("--ray-address", help="run the cells on Ray: auto (this machine's cluster), ray://..., or local")
        protocol.add_argument("-params", "--hyperparams", nargs="+", action=_ParseHyperparams, help="for every algorithm")
        protocol.add_argument("--quiet", action="store_true", help="no progress lines")
        protocol.add_argument(
            "--checkpoint-freq", type=_count(0), default=5000,
            help="save each running cell every N timesteps (model, buffer, evaluations, random states) into "
            "<folder>/checkpoints/, and resume from there when the same command runs again (0: never)",
        )  # fmt: skip
        protocol.add_argument("--plan", action="store_true",
                              help="print the cells and their core-hours, measured on this machine; run nothing")  # fmt: skip
        protocol.add_argument("--reference-return", type=float, help="a fixed return of the env: the regret against it")
        protocol.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
        protocol.set_defaults(func=cmd_experiment, command="experiment")

    plot = sub.add_parser("plot", help="plot an experiment's run folder (PNG, with CSV beside each)")
    plot.add_argument("run_folder")
    plot.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    plot.set_defaults(func=cmd_plot)

    report = sub.add_parser("report", help="write the results page from run folders (or from results/, all of them)")
    report.add_argument("folders", nargs="+", help="run folders, or folders of run folders (results)")
    report.add_argument("-o", "--output", default="docs/results.md")
    report.add_argument("--no-figures", action="store_true", help="tables only (no plots copied beside the page)")
    report.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    report.set_defaults(func=cmd_report)
    return parser


def _one_line(error: BaseException) -> str:
    text = error.args[0] if isinstance(error, KeyError) and error.args else str(error)
    return " ".join(line.strip() for line in str(text).splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    """Run a command; a user error (bad file, id, key or value) prints one line on stderr and returns 2, a diverged
    training returns 1; ``--verbose 2`` shows the traceback instead."""
    from sb3_offline.common.checks import TrainingDivergedError
    from sb3_offline.datasets.loading import DatasetError

    args = build_parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command, as typed (kept by `experiment`)
    if getattr(args, "command", None) == "collect" and not args.recipe and args.n_steps is None and args.n_episodes is None:
        args.n_steps = 10_000
    user_errors = (ValueError, KeyError, FileNotFoundError, FileExistsError, PermissionError, IsADirectoryError)
    try:
        return args.func(args)
    except (*user_errors, TrainingDivergedError) as e:
        library_error = isinstance(e, (ValueError, KeyError)) and not isinstance(
            e, (CLIError, DatasetError, TrainingDivergedError)
        )
        if getattr(args, "verbose", 0) >= 2 or (library_error and getattr(args, "training_started", False)):
            raise
        print(f"sb3-offline {args.command}: error: {_one_line(e)} (--verbose 2 shows the traceback)", file=sys.stderr)
        return 1 if isinstance(e, TrainingDivergedError) else 2


if __name__ == "__main__":
    sys.exit(main())
