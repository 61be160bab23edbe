"""``sb3-offline train`` as a function: :class:`TrainOptions` (RL Zoo's options, as the command's flags name them) in,
one run of :mod:`sb3_offline.run`'s path out, in a run folder of RL Zoo's layout (:mod:`sb3_offline.run.folder`).

Everything is checked before a dataset is read, a recipe built or a run folder made; Ctrl-C during the training
stops it and keeps the run (the model, a final evaluation, ``result.json``).
"""

from __future__ import annotations

import importlib
import os
import sys
import uuid
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack

from sb3_offline.common.callbacks import OnTimesteps, StatusLineCallback, status_interval
from sb3_offline.common.checks import VEC_NORMALIZE_FIX, check_hyperparameters
from sb3_offline.datasets.ids import DatasetRef, resolve
from sb3_offline.registry import algo_class, declaration, names
from sb3_offline.run import (
    evaluation_callback,
    finishing,
    hyperparams_for,
    make_env,
    seed_eval_env,
    summarize,
    train_and_evaluate,
)
from sb3_offline.run.folder import first_env, run_folder, spec_summary, write_run_file, write_zoo_files, yaml_safe
from sb3_offline.run.options import TrainOptions


class RunError(ValueError):
    """A run refused on its input (printed as one line by the command line)."""


def zoo_function(name: str, key: str):
    """One of RL Zoo's own helpers (``rl_zoo3.utils``), for the yml keys that RL Zoo defines: the [zoo] extra."""
    try:  # the [zoo] extra, and importing rl_zoo3 patches gymnasium's TimeLimit for the whole process: only when asked
        import rl_zoo3.utils
    except ImportError:
        raise RunError(f"the yml key {key!r} is RL Zoo's: install the [zoo] extra (pip install 'sb3-offline[zoo]')") from None
    return getattr(rl_zoo3.utils, name)


def zoo_keys(special: dict[str, Any], dataset: str | None) -> dict[str, Any]:
    """RL Zoo's env and run keys of a yml entry, applied as RL Zoo applies them, or refused with the reason.

    :return: ``n_envs``, ``env_wrapper`` / ``vec_env_wrapper`` (classes or None), ``callbacks``, ``frame_stack``,
        ``monitor_kwargs``, ``action_noise`` (a function of the number of actions, or None).
    """
    if special.get("normalize"):
        raise RunError(f"normalize: {special['normalize']!r}: {VEC_NORMALIZE_FIX}")
    n_envs = special.get("n_envs", 1)
    if not (isinstance(n_envs, int) and not isinstance(n_envs, bool) and n_envs >= 1):
        raise RunError(f"n_envs must be an int >= 1, not {n_envs!r}")
    frame_stack = special.get("frame_stack")
    if frame_stack and dataset is not None:
        raise RunError(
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
            raise RunError(f"noise_type {noise_type!r} / noise_std {noise_std!r}: use {' or '.join(kinds)} with a number")
        noise_cls = kinds[str(noise_type).strip()]
        out["action_noise"] = lambda n: noise_cls(np.zeros(n), noise_std * np.ones(n))
    return out


def check_device(device: str) -> None:
    """``--device``: ``auto``, or a torch device this machine has (``cpu``, ``cuda``, ``cuda:N``, ``mps``)."""
    if device == "auto":
        return
    try:
        kind = th.device(device).type
    except RuntimeError:
        raise RunError(f"--device {device}: not a torch device; use auto, cpu, cuda or cuda:N") from None
    if kind == "cuda" and not th.cuda.is_available():
        raise RunError(f"--device {device}: CUDA is not available on this machine (use --device cpu or auto)")


def check_model_path(path: str, option: str) -> None:
    if not (os.path.isfile(path) or os.path.isfile(path + ".zip")):
        raise RunError(f"{option} {path}: no such file")


def check_writable_folder(path: str, option: str) -> None:
    """Refuse a folder that cannot be made or written to (a file in the way, no permission), naming ``option``."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        raise RunError(f"{option} {path}: cannot be made ({e.strerror or e})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise RunError(f"{option} {path}: not writable")


def check_action_space(algo: str, env_id: str, action_space: Any) -> None:
    """Refuse an algorithm for actions it does not take (Discrete for a Box one, and the other way), naming those
    that do."""
    discrete = isinstance(action_space, spaces.Discrete)
    if (discrete and not declaration(algo).discrete) or (not discrete and not declaration(algo).box):
        kind = "Discrete" if discrete else "continuous (Box)"
        raise RunError(f"--algo {algo} does not act in {env_id}, whose actions are {kind} ({action_space}): the "
                       f"algorithms for them are {', '.join(names(discrete=True) if discrete else names(box=True))}")


def _schedule(options: TrainOptions, key: str, params: dict[str, Any], special: dict[str, Any]) -> int | None:
    """The command's offline and online steps over the yml's (``params``, updated), none offline without a dataset
    (a yml written for RL Zoo's train loop may name its own); returns ``n_timesteps`` (RL Zoo's ``-n``, or the
    yml's)."""
    if options.dataset is None and special.get("dataset"):  # a yml written for RL Zoo's train loop names its dataset
        options.dataset = special["dataset"]
    if options.offline_steps is not None:
        params["offline_steps"] = options.offline_steps
    if options.online_steps is not None:
        params["online_steps"] = options.online_steps
    if options.dataset is None:
        if params.get("offline_steps"):
            if options.offline_steps or "offline_steps" in (options.hyperparams or {}):
                raise RunError(f"offline_steps={params['offline_steps']} needs --dataset (offline steps train on a dataset)")
            if options.verbose:
                print(f"no --dataset: online only ({key}'s offline_steps={params['offline_steps']} is not used)")
        params["offline_steps"] = 0
        if "normalize_observations" not in (options.hyperparams or {}):  # the yml's: it takes a dataset's statistics
            params.pop("normalize_observations", None)
    n_timesteps = options.n_timesteps if options.n_timesteps is not None else special.get("n_timesteps")
    if options.dataset is None and n_timesteps is None and not params.get("online_steps") and not options.trained_agent:
        raise RunError(f"no --dataset and {key}'s online_steps is 0: give --online-steps N (or -n N) to train online")
    return n_timesteps


def _envs(
    options: TrainOptions, source: DatasetRef | None, zoo: dict[str, Any], env_kwargs: dict[str, Any]
) -> tuple[Any, Any]:
    """The training and evaluation envs (:func:`~sb3_offline.run.make_env`), vectorized as RL Zoo's keys ``zoo`` and
    ``--n-eval-envs`` ask, plain where they ask nothing."""
    eval_env_kwargs = env_kwargs if options.eval_env_kwargs is None else {**env_kwargs, **options.eval_env_kwargs}

    def one_env(eval_env: bool):
        kwargs = eval_env_kwargs if eval_env else env_kwargs
        try:
            return make_env(options.env, source, eval_env, kwargs, zoo["env_wrapper"], zoo["monitor_kwargs"])
        except TypeError as e:  # gym.make passes the kwargs to the env's constructor
            if not kwargs:
                raise
            flag = "--eval-env-kwargs" if eval_env and options.eval_env_kwargs is not None else "--env-kwargs"
            raise RunError(f"{flag} {kwargs}: {options.env or options.dataset} does not take them ({e})") from None

    def vectorized(env_fn, n: int):
        venv = DummyVecEnv([env_fn] * n)
        venv = zoo["vec_env_wrapper"](venv) if zoo["vec_env_wrapper"] is not None else venv
        return VecFrameStack(venv, zoo["frame_stack"]) if zoo["frame_stack"] else venv

    # SB3's EvalCallback needs a training env even when the run stays offline (it is never stepped then).
    plain = zoo["n_envs"] == 1 and zoo["vec_env_wrapper"] is None and not zoo["frame_stack"]
    env = one_env(False) if plain else vectorized(lambda: one_env(False), zoo["n_envs"])
    plain_eval = plain and options.n_eval_envs == 1
    eval_env = one_env(True) if plain_eval else vectorized(lambda: one_env(True), options.n_eval_envs)
    return env, eval_env


def train(options: TrainOptions) -> tuple[dict[str, Any], bool]:
    """One training run (see the module's docstring). Returns its ``result.json`` (with ``run_folder``) and whether
    Ctrl-C stopped the training (then ``result.json`` has ``interrupted_at``)."""
    if options.threads:
        th.set_num_threads(options.threads)
    for module in options.gym_packages:  # RL Zoo's --gym-packages: modules that register envs
        try:
            importlib.import_module(module)
        except ImportError as e:
            raise RunError(f"--gym-packages: cannot import {module!r} ({e}): install it, or check its name") from None
    cls = algo_class(options.algo, sb3=False)
    check_device(options.device)
    try:
        interval = status_interval(options.status_interval)
    except ValueError as e:
        raise RunError(str(e)) from None
    if options.dataset is None and options.env is None:
        raise RunError("give --dataset (offline, then online if configured) or --env (online only)")
    if options.trained_agent:
        check_model_path(options.trained_agent, "--trained-agent")
    # Everything is checked before the dataset is read or a recipe built; it is resolved once, here.
    source = resolve(options.dataset) if options.dataset else None
    env_id = options.env or source.env_id
    key, params, special = hyperparams_for(options.algo, options.dataset, env_id, options.hyperparams, options.conf_file)
    n_timesteps = _schedule(options, key, params, special)
    if source is None and options.dataset:  # the dataset a yml written for RL Zoo names (_schedule took it)
        source = resolve(options.dataset)
    check_hyperparameters(**params, n_timesteps=n_timesteps)
    env_kwargs = {**(special.get("env_kwargs") or {}), **(options.env_kwargs or {})}
    zoo = zoo_keys(special, options.dataset)
    data = source.load() if source is not None else None  # builds a recipe dataset on first use
    env_name = env_id.replace("/", "-")  # RL Zoo's layout: <log folder>/<algo>/<env>_<k>/<env>.zip

    env, eval_env = _envs(options, source, zoo, env_kwargs)
    check_action_space(options.algo, env_id, env.action_space)
    if zoo["action_noise"] is not None:
        params["action_noise"] = zoo["action_noise"](int(np.prod(env.action_space.shape)))
    if options.trained_agent:  # RL Zoo's -i: go on from the saved model (never its offline phase again)
        given = options.hyperparams or {}
        overrides = {k: v for k, v in params.items() if k in given and k not in ("policy_kwargs",)}
        schedule = {"offline_steps": options.offline_steps, "online_steps": options.online_steps}
        overrides.update({k: v for k, v in schedule.items() if v is not None})
        model = cls.load(options.trained_agent, env=env, device=options.device, dataset=data, seed=options.seed,
                         verbose=options.verbose, **overrides)  # fmt: skip
    else:
        policy = special.get("policy", "MlpPolicy")
        if isinstance(policy, str) and policy not in cls.policy_aliases:
            raise RunError(f"policy {policy!r} ({key}) is not one of {options.algo}'s: {', '.join(cls.policy_aliases)}")
        model = cls(policy, env, dataset=data, seed=options.seed, device=options.device, verbose=options.verbose, **params)
    if options.tensorboard_log:  # checked before the run folder is made: a refused run leaves none behind
        check_writable_folder(options.tensorboard_log, "-tb / --tensorboard-log")
    # The run folder is made once the model stands: a run refused on its input leaves no folder behind.
    folder = run_folder(options.log_folder, options.algo, env_name, f"_{uuid.uuid4()}" if options.uuid else "")
    model.tensorboard_log = os.path.join(options.tensorboard_log, env_name) if options.tensorboard_log else folder
    config = {
        "algo": options.algo,
        "dataset": options.dataset,
        "env": env_id,
        "env_spec": spec_summary(first_env(env)),
        "eval_env_spec": spec_summary(first_env(eval_env)),
        "hyperparams_key": key,
        "seed": options.seed,
        "n_timesteps": n_timesteps,
        "device": str(model.device),
        "trained_agent": options.trained_agent or None,
        "hyperparams": yaml_safe(params),
    }
    write_run_file(os.path.join(folder, "config.yml"), config)
    write_zoo_files(folder, env_name, options, params, special, env_kwargs, env_id, source)
    seed_eval_env(eval_env, options.seed)
    # Evaluations and checkpoints at multiples of num_timesteps, in both phases, whatever n_envs (see OnTimesteps).
    evaluation = evaluation_callback(eval_env, options.eval_episodes, log_path=folder, best_model_save_path=folder)
    callbacks = list(zoo["callbacks"])
    if options.save_freq > 0:
        callbacks.append(OnTimesteps(options.save_freq, CheckpointCallback(1, folder, name_prefix="rl_model")))
    # A bar where the output is a terminal; where it is not (a log file, CI, nohup: a bar shows only at the end), or
    # with --no-progress, a status line every `interval` seconds.
    bar = options.progress and sys.stdout.isatty()
    if not bar and interval > 0:
        callbacks.append(StatusLineCallback(interval, evaluation))
    options.training_started = True  # from here a ValueError is a failure of the run, not of its input: a traceback
    interrupted = train_and_evaluate(model, n_timesteps, evaluation, options.eval_freq, callbacks,
                                     progress_bar=bar, stop_on_interrupt=True)  # fmt: skip
    with finishing():  # a Ctrl-C now (a second one, or the first as training ends) waits for the files
        model.save(os.path.join(folder, env_name))
        if options.save_replay_buffer:  # RL Zoo's name and place
            model.save_replay_buffer(os.path.join(folder, "replay_buffer.pkl"))
        model_path = os.path.join(folder, env_name + ".zip")
        summary: dict[str, Any] = {"run_folder": folder, "model": model_path, "env": env_id,
                                   **summarize(model, evaluation, data)}  # fmt: skip
        if interrupted:
            summary["interrupted_at"] = model.num_timesteps
        write_run_file(os.path.join(folder, "result.json"), summary)
    return summary, interrupted
