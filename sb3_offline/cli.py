"""The ``sb3-offline`` command: RL-Zoo-style runs on Minari datasets (train, collect, evaluate, export, datasets,
experiment, plot, report); argument parsing and printing only."""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import re
import shlex
import sys
from typing import Any

import numpy as np
import stable_baselines3
from gymnasium import spaces
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_offline.common.checks import TrainingDivergedError
from sb3_offline.common.inference import EXPORT_FORMATS, check_export
from sb3_offline.datasets import collect_dataset, load_offline_data, make_dataset
from sb3_offline.datasets.checks import DatasetError
from sb3_offline.datasets.collect import check_can_write, check_dataset_id, check_reference_scores
from sb3_offline.datasets.ids import known_datasets, resolve
from sb3_offline.datasets.on_disk import dataset_exists, datasets_root
from sb3_offline.datasets.references import is_recipe_id, parse_recipe_id
from sb3_offline.experiments.cell import Cell, model_class, yml_offline_steps
from sb3_offline.experiments.integrity import check_same_cells
from sb3_offline.experiments.offline_to_online import SOURCE_FILE, folder_source, source_dataset_id
from sb3_offline.experiments.plan import plan, source_plan
from sb3_offline.experiments.plots import plot_run
from sb3_offline.experiments.report import folder_results, write_page
from sb3_offline.experiments.run_plot import is_train_run, plot_train_run
from sb3_offline.experiments.runner import run_experiment
from sb3_offline.experiments.scheduling import interrupts_end_workers
from sb3_offline.experiments.select import plot_selection, select_cells, selection_results, variant_label
from sb3_offline.experiments.store import DRAIN_FILE, LOCK_FILE
from sb3_offline.experiments.study import study_hyperparams
from sb3_offline.files import Drained, InUseError, exclusive_use
from sb3_offline.hyperparams import check_names, yml_dataset_ids
from sb3_offline.hyperparams.safe_eval import parse_kwargs
from sb3_offline.registry import DECLARATIONS, EVAL_SEED, SB3_ALGOS, algo_class, names
from sb3_offline.run import FixedStarts, hyperparams_for, make_env, normalized
from sb3_offline.run.train import TrainOptions, check_device, check_model_path, train

# RL Zoo's train options that belong to its Optuna search: `sb3-offline train` points to python -m sb3_offline.zoo.train.
ZOO_ONLY = ("-optimize", "--optimize-hyperparameters", "--trial-id", "--storage", "--study-name", "--n-trials",
            "-optimize-hyperparameters", "--sampler", "--pruner", "--n-startup-trials", "--n-evaluations")  # fmt: skip


# What `sb3-offline --help` says above the commands (plain text: argparse prints it as it is).
DESCRIPTION = """Offline and offline-to-online reinforcement learning for Stable-Baselines3, on Minari datasets.

'sb3-offline COMMAND --help' shows a command's options and their defaults."""
EPILOG = """examples:
  sb3-offline datasets
  sb3-offline train --algo iql --dataset sb3-offline/pendulum/medium-v0
  sb3-offline evaluate --algo iql --model logs/iql/Pendulum-v1_1/Pendulum-v1.zip -n 10
  sb3-offline export --algo iql --model logs/iql/Pendulum-v1_1/Pendulum-v1.zip -o policy.pt"""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions as written, and each option's default after its help (as argparse's
    ``ArgumentDefaultsHelpFormatter``), unless the help already says it or there is none to show (a flag that is off,
    an option that is unset by default)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        unset = default is None or default is argparse.SUPPRESS or (isinstance(default, (str, list, dict)) and not default)
        if "default" in text or action.required or unset or action.nargs == 0:  # (nargs 0: a flag, off unless given)
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return text + " (default: %(default)s)"
        return text


class _Parser(argparse.ArgumentParser):
    """argparse's parser with :class:`HelpFormatter`, for the commands too (``add_subparsers`` makes them of this
    class)."""

    def __init__(self, *args: Any, **kwargs: Any):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


class CLIError(ValueError):
    """A user error: printed as one line (a traceback with ``--verbose 2``), exit status 2."""
























def cmd_train(args: argparse.Namespace) -> int:
    """``sb3-offline train``: :func:`sb3_offline.run.train.train` with the command's options, and its summary."""
    options = TrainOptions.from_namespace(args)
    try:
        summary, interrupted = train(options)
    finally:
        args.training_started = options.training_started
    folder, mean, std = summary["run_folder"], summary["mean_return"], summary["std_return"]
    score = summary["normalized_score"]
    if interrupted:
        print(f"interrupted at step {summary['interrupted_at']}: the model is saved ({summary['model']}); "
              f"go on with -i {summary['model']}")  # fmt: skip
    print(f"{args.algo} on {options.dataset or summary['env']}: return {mean:.1f} +/- {std:.1f} over {args.eval_episodes} "
          "episodes", end="")  # fmt: skip
    print(f", normalized score {score:.1f}" if score is not None else "", end="")
    print(f"\nrun folder: {folder}")
    print(f"plot its evaluations: sb3-offline plot {folder}")
    return 130 if interrupted else 0


def cmd_collect(args: argparse.Namespace) -> int:
    # Everything is checked before the policy is loaded or a step is taken.
    if args.recipe:  # an existing recipe dataset is returned as it is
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
            check_model_path(args.policy, "--policy")
            name = args.policy_algo
            cls = algo_class(name) if name in DECLARATIONS else getattr(stable_baselines3, name.upper(), None)
            if cls is None:
                raise CLIError(f"--policy-algo {name!r}: not one of {', '.join(DECLARATIONS)} nor an SB3 algorithm")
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
    data = load_offline_data(ds)
    mean = float(data.episode_returns().mean())
    score = normalized(data, mean)
    own = f", its episodes' mean return {mean:.1f}" + (f" (normalized {score:.1f})" if score is not None else "")
    print(f"{ds.id}: {ds.total_steps} transitions, {ds.total_episodes} episodes{own}")
    return 0




def cmd_evaluate(args: argparse.Namespace) -> int:
    cls = algo_class(args.algo, sb3=False)
    check_device(args.device)
    check_model_path(args.model, "--model")
    model = cls.load(args.model, device=args.device)
    if args.env is None and not model.dataset:
        raise CLIError("give --env (the model does not name a dataset to recover it from)")
    source = resolve(model.dataset) if model.dataset else None  # resolved once: the env and the reference scores
    eval_env = make_env(args.env, source, eval_env=True)
    eval_env = FixedStarts(eval_env, args.n_episodes, args.seed)  # episode k resets with seed args.seed + k
    returns, lengths = evaluate_policy(
        model, eval_env, n_eval_episodes=args.n_episodes, deterministic=True, return_episode_rewards=True
    )
    mean = float(np.mean(returns))
    result = {"mean_return": mean, "std_return": float(np.std(returns)), "episode_lengths": [int(n) for n in lengths]}
    score = normalized(resolve(args.dataset) if args.dataset else source, mean)
    if score is not None:
        result["normalized_score"] = score
    print(json.dumps(result))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """``sb3-offline export``: the model's deterministic policy as a TorchScript or ONNX file, checked against
    ``predict(deterministic=True)`` on observations drawn from its observation space."""
    cls = algo_class(args.algo, sb3=False)
    check_model_path(args.model, "--model")
    model = cls.load(args.model, device="cpu")
    output = args.output or os.path.splitext(args.model)[0] + EXPORT_FORMATS[args.format]
    path = model.export(output, format=args.format)
    print(f"{path}: {args.format}, {model.observation_space.shape} observations -> {model.action_space} actions")
    difference = check_export(model, path, n=args.check)
    if difference is None:
        print("not checked: running an ONNX file needs onnxruntime (pip install 'sb3-offline[onnx]')")
    elif args.check and isinstance(model.action_space, spaces.Discrete):
        print(f"checked on {args.check} observations: the file's action differs from predict(deterministic=True)'s "
              f"on {difference:.0f}")  # fmt: skip
    elif args.check:
        print(f"checked on {args.check} observations: the largest difference to predict(deterministic=True) is "
              f"{difference:.3g}")  # fmt: skip
    loader = "torch.jit.load(path)" if args.format == "torchscript" else "onnxruntime.InferenceSession(path)"
    print(f"run it with {loader}: raw observations in, env actions out (see docs/guide/export.md)")
    return 0


def cmd_datasets(args: argparse.Namespace) -> int:
    """``sb3-offline datasets``: a table of this project's recipes, the datasets on disk, and the published ids the
    packaged yml files have settings for (known without a network: nothing is downloaded)."""
    rows = known_datasets()
    known = {row["id"] for row in rows}
    rows += [{"id": dataset_id, "source": "published", "env": None, "transitions": None, "episodes": None,
              "on_disk": dataset_exists(dataset_id)}
             for dataset_id in yml_dataset_ids() if dataset_id not in known and not is_recipe_id(dataset_id)]  # fmt: skip
    if args.source:
        rows = [row for row in rows if row["source"] in args.source]
    if args.on_disk:
        rows = [row for row in rows if row["on_disk"]]

    def cell(value: Any) -> str:
        return "-" if value is None else f"{value:,}" if isinstance(value, int) and not isinstance(value, bool) else str(value)

    header = ("id", "source", "env", "transitions", "episodes", "on disk")
    table = [header] + [(r["id"], r["source"], cell(r["env"]), cell(r["transitions"]), cell(r["episodes"]),
                         "yes" if r["on_disk"] else "no") for r in rows]  # fmt: skip
    widths = [max(len(line[k]) for line in table) for k in range(len(header))]
    for line in table:  # the counts right-aligned
        print("  ".join(t.rjust(w) if k in (3, 4) else t.ljust(w) for k, (t, w) in enumerate(zip(line, widths))).rstrip())
    print("\nrecipe: built on first use (by any command given its id, or sb3-offline collect --recipe --dataset-id ID);"
          f" sizes as the pinned reference built them\nlocal: on disk under {datasets_root()}\npublished: ids this "
          "package's yml files have settings for (minari list remote lists Minari's server, where it can be reached)")
    return 0


def _check_hyperparam_names(protocol: str, algos: list[str], hyperparams: dict[str, Any], ablations: list) -> None:
    """A misspelled -params or --ablate key, refused before anything runs (not at the first cell's build, perhaps
    hours later)."""
    for algo in algos:
        cls = model_class(Cell(protocol, algo, 0, 0))
        check_names(cls, hyperparams, "-params")
        for label, _, name, _ in (a for a in ablations if a[1] == algo):
            check_names(cls, [name], label if label.startswith("--") else f"--ablate {label}")


# What each protocol asks of an algorithm's declaration (sb3_offline.common.declaration.Algorithm), and in words.
PROTOCOL_NEEDS = {
    "offline": ({"offline": True}, "trains on a dataset"),
    "select": ({"offline": True, "box": True}, "trains offline, with Box actions"),
    "offline-to-online": ({"offline": True, "online": True}, "trains on a dataset, then online"),
    "uniform": ({"online": True}, "trains online"),
}


def _check_protocol(protocol: str, name: str) -> None:
    """Refuse one of this package's algorithms that ``protocol`` cannot train, naming those it can."""
    if protocol not in PROTOCOL_NEEDS or (name not in DECLARATIONS and protocol != "select"):
        return  # (SB3's sac / td3 / ddpg: the offline protocol refuses them with its own words; o2o's sac is SAC-N)
    needs, words = PROTOCOL_NEEDS[protocol]
    lacks = ["is SB3's"] if name not in DECLARATIONS else [
        LACKS[flag] for flag, value in needs.items() if getattr(DECLARATIONS[name], flag) != value]  # fmt: skip
    if lacks:
        raise CLIError(f"the {protocol} protocol {words}: {name!r} {' and '.join(lacks)}; it takes "
                       f"{', '.join(names(**needs))}")  # fmt: skip


# What an algorithm lacks for a protocol, by the declaration's flag it does not have
LACKS = {"offline": "does not train on a dataset", "online": "does not train online",
         "box": "acts on Discrete actions only", "discrete": "acts on Box actions only"}  # fmt: skip


def _check_experiment_args(args: argparse.Namespace) -> None:
    """The algorithms, ``--batch-seeds`` and ``--ablate`` of ``sb3-offline experiment``, refused before anything runs
    (``args.batch_seeds`` then says which algorithms train their seeds side by side)."""
    for name in args.algos:
        if name not in DECLARATIONS and name not in SB3_ALGOS:
            raise CLIError(f"unknown algorithm {name!r}; available: {', '.join([*DECLARATIONS, *SB3_ALGOS])}")
        _check_protocol(args.protocol, name)
    if args.protocol == "offline" and any(name in SB3_ALGOS for name in args.algos):  # o2o: sac is SAC-N 2
        raise CLIError("the offline protocol trains on a dataset: SB3's sac / td3 / ddpg cannot (use sacn for SAC-N)")
    batch_seeds = getattr(args, "batch_seeds", None)  # None: not given; []: every algorithm; else those named
    if batch_seeds and any(name not in args.algos for name in batch_seeds):
        raise CLIError(f"--batch-seeds {' '.join(n for n in batch_seeds if n not in args.algos)}: not among --algos "
                       f"({' '.join(args.algos)})")  # fmt: skip
    args.batch_seeds = False if batch_seeds is None else tuple(batch_seeds) or True
    ablations = args.ablate or []
    for label, algo, name, _ in ablations:  # checked before anything runs (the offline-to-online source runs included)
        if algo not in args.algos:
            raise CLIError(f"--ablate {label}: {algo} is not among --algos ({' '.join(args.algos)})")
        if name in ("offline_steps", "online_steps"):
            raise CLIError(f"--ablate {label}: the schedule is the experiment's; {name} cannot be ablated")
    if len({(algo, label) for label, algo, *_ in ablations}) < len(ablations):
        raise CLIError("--ablate: two changes of one algorithm have the same label; give each its own "
                       "(label=algo.key:value)")  # fmt: skip


def _experiment_targets(args: argparse.Namespace, hyperparams: dict[str, Any],
                        schedules: dict[tuple[str, str], tuple[int, int]]) -> tuple[list[str], str, tuple | None]:  # fmt: skip
    """What an experiment's cells train on (its datasets, or its env), the Cell field that names it, and the
    offline-to-online source runs to make first (``None``: none). Offline-to-online on given datasets fills
    ``schedules``; on source runs, ``args.steps`` and ``hyperparams["offline_steps"]`` are set."""
    build_source: tuple[Any, ...] | None = None
    if args.protocol == "offline-to-online" and args.datasets:  # given datasets: no source runs
        if args.env is not None:
            raise CLIError("give --env (the source runs' env) or --datasets (datasets of your own), not both")
        for target in args.datasets:
            for algo in args.algos:
                schedules[(algo, target)] = _o2o_schedule(algo, target, args, hyperparams)
        targets, key = args.datasets, "dataset"
    elif args.protocol == "offline-to-online":
        if args.env is None or args.offline_steps is None or args.online_steps is None:
            raise CLIError("give --env, --offline-steps and --online-steps (the source runs' env and the schedule), "
                           "or --datasets to train on datasets of your own")  # fmt: skip
        sources = tuple(args.sources)
        source_steps = args.source_steps or args.offline_steps
        dataset = source_dataset_id(args.env, sources, source_steps, args.eval_freq, args.eval_episodes)
        if not args.quiet:
            print(f"source dataset {dataset}: evaluation episodes of {', '.join(sources)} online runs", file=sys.stderr)
        build_source = (dataset, args.env, sources, source_steps, args.eval_freq, args.eval_episodes)
        targets, key, args.steps = [dataset], "dataset", args.offline_steps + args.online_steps
        hyperparams["offline_steps"] = args.offline_steps
    else:
        targets = args.datasets if args.protocol == "offline" else [args.env]
        key = "dataset" if args.protocol == "offline" else "env"
    return targets, key, build_source


def cmd_experiment(args: argparse.Namespace) -> int:
    """``sb3-offline experiment uniform | offline``: several seeds of several algorithms, resumable, in parallel."""
    _experiment_extras()
    _check_experiment_args(args)
    ablations = args.ablate or []
    hyperparams = dict(args.hyperparams or {})
    _check_hyperparam_names(args.protocol, args.algos, hyperparams, ablations)
    schedules: dict[tuple[str, str], tuple[int, int]] = {}
    targets, key, build_source = _experiment_targets(args, hyperparams, schedules)

    def algo_hyperparams(algo: str, target: str) -> dict[str, Any]:
        own = {**hyperparams, "offline_steps": schedules[(algo, target)][0]} if (algo, target) in schedules else hyperparams
        if args.protocol == "offline" or not args.study_hyperparams:
            return own
        return {**study_hyperparams(algo), **own}

    def steps(algo: str, target: str) -> int:
        if (algo, target) in schedules:
            return sum(schedules[(algo, target)])
        if args.protocol == "offline" and args.steps is None:
            return int(hyperparams["offline_steps"]) if "offline_steps" in hyperparams else yml_offline_steps(algo, target)
        return args.steps

    # Each --ablate item is one more setting of its algorithm, the rest unchanged: (label, hyperparams) per algorithm.
    settings = {algo: [("", {})] + [(lb, {n: v}) for lb, a, n, v in ablations if a == algo] for algo in args.algos}
    cells = [
        Cell(args.protocol, algo, seed, steps(algo, target), eval_freq=args.eval_freq,
             eval_episodes=args.eval_episodes, hyperparams={**algo_hyperparams(algo, target), **change},
             variant=label, **{key: target})  # fmt: skip
        for target in targets
        for seed in range(args.seeds)  # seed by seed: a run cut short has every algorithm's first seeds
        for algo in args.algos
        for label, change in settings[algo]
    ]
    name = args.env if args.protocol != "offline" and args.env else targets[0]
    folder = args.folder or os.path.join("experiments", f"{args.protocol}-{name.replace('/', '-')}")
    command = shlex.join(["sb3-offline", *args.argv]) if getattr(args, "argv", None) else None
    if args.plan:
        return print_plan(args, cells, folder)
    check_same_cells(folder, cells)  # before the source runs, which take as long as a cell
    made = not os.path.exists(folder)
    os.makedirs(folder, exist_ok=True)
    # the source runs inside the folder's lock too; SIGTERM raises, so that the lock goes whatever ends the command
    with contextlib.ExitStack() as stack:
        stack.callback(lambda: made and not os.listdir(folder) and os.rmdir(folder))  # refused: no empty folder left
        stack.enter_context(interrupts_end_workers())
        stack.enter_context(exclusive_use(os.path.join(folder, LOCK_FILE), f"the run folder {folder}"))
        with contextlib.suppress(FileNotFoundError):
            os.remove(os.path.join(folder, DRAIN_FILE))  # a request made to an earlier run
        if build_source is not None:
            folder_source(folder, *build_source, jobs=args.jobs)
            if os.path.exists(os.path.join(folder, DRAIN_FILE)):
                raise Drained(f"stopped as {os.path.join(folder, DRAIN_FILE)} asked, after the source runs; the "
                              "same command goes on")  # fmt: skip
        results = run_experiment(cells, folder, jobs=args.jobs, progress=not args.quiet, ray_address=args.ray_address,
                                 command=command, reference=args.reference_return,
                                 checkpoint_freq=args.checkpoint_freq,
                                 batch_seeds=getattr(args, "batch_seeds", False))  # fmt: skip
    _print_results(results, folder)
    return 0


def _print_results(results: dict[str, Any], folder: str) -> None:
    """An experiment's line per (algorithm, target): its final IQM and interval, normalized score and regret."""
    for name, entry in results.items():
        low, high = entry["final_iqm_low"], entry["final_iqm_high"]
        line = f"{name}: final IQM {entry['final_iqm']:.1f} [{low:.1f}, {high:.1f}] over {len(entry['seeds'])} seeds"
        if "final_normalized_iqm" in entry:
            line += f", normalized {entry['final_normalized_iqm'][0]:.1f}"
        print(line + f", regret {entry['study_regret']:.1f}")
    print(f"results: {os.path.join(folder, 'results.json')}")


def _experiment_extras() -> None:
    missing = [m for m in ("rliable", "matplotlib") if importlib.util.find_spec(m) is None]
    if missing:  # before the first cell, not after the last: the statistics and plots need them
        raise CLIError(f"sb3-offline experiment needs {' and '.join(missing)}: pip install 'sb3-offline[experiments]'")


def cmd_select(args: argparse.Namespace) -> int:
    """``sb3-offline experiment select``: the candidates, their true returns and every offline estimator, then how
    well each estimator picks (see :mod:`sb3_offline.experiments.select`)."""
    _experiment_extras()
    for name in args.algos:
        _check_protocol("select", name)
    grid = [(f"--grid {algo}.{key}", algo, key, None) for algo, keys in (args.grid or {}).items() for key in keys]
    _check_hyperparam_names("select", args.algos, dict(args.hyperparams or {}), grid)
    cells = [
        cell
        for dataset in args.datasets
        for cell in select_cells(dataset, args.algos, list(range(args.seeds)), args.steps, args.checkpoints, args.grid,
                                 args.validation_fraction, args.eval_episodes, args.fqe_steps, args.soft_opc_threshold,
                                 dict(args.hyperparams or {}))  # fmt: skip
    ]
    pool = sum(1 for c in cells if c.seed == 0 and c.dataset == args.datasets[0]) * args.checkpoints
    if pool < 2:  # a rank correlation of one candidate is NaN
        raise CLIError(f"the select protocol ranks a seed's candidates, and this command gives {pool} per seed (its "
                       "algorithms x settings x --checkpoints): give --checkpoints 2 or more, more --algos or a --grid")
    folder = args.folder or os.path.join("experiments", f"select-{args.datasets[0].replace('/', '-')}")
    if args.plan:
        return print_plan(args, cells, folder)
    command = shlex.join(["sb3-offline", *args.argv]) if getattr(args, "argv", None) else None
    run_experiment(cells, folder, jobs=args.jobs, progress=not args.quiet, ray_address=args.ray_address,
                   command=command, checkpoint_freq=args.checkpoint_freq)  # fmt: skip
    results = selection_results(folder)
    with open(os.path.join(folder, "selection.json"), "w") as f:
        json.dump(results, f, indent=2)
    plot_selection(folder, results)
    for dataset, entry in results.items():
        print(f"{dataset}: {entry['candidates_per_seed']} candidates per seed, {len(entry['seeds'])} seeds "
              f"(regret in {entry['unit']})")  # fmt: skip
        for name, metrics in entry["estimators"].items():
            rho, regret = metrics["spearman"]["mean"], metrics["regret@1"]["mean"]
            print(f"  {name}: Spearman {rho[0]:.2f} [{rho[1]:.2f}, {rho[2]:.2f}], regret@1 {regret[0]:.1f} "
                  f"[{regret[1]:.1f}, {regret[2]:.1f}]")  # fmt: skip
    print(f"results: {os.path.join(folder, 'selection.json')}")
    return 0


def _o2o_schedule(algo: str, dataset: str, args: argparse.Namespace, hyperparams: dict[str, Any]) -> tuple[int, int]:
    """The (offline, online) steps of an offline-to-online cell on a given dataset: ``--offline-steps`` /
    ``--online-steps``, else ``-params``, else the packaged yml's for the dataset (``sac`` is ``sacn``'s entry)."""
    _, params, _ = hyperparams_for(algo, dataset, resolve(dataset).env_id, name="sacn" if algo == "sac" else None)
    params.update({k: v for k, v in hyperparams.items() if k in ("offline_steps", "online_steps")})
    offline = args.offline_steps if args.offline_steps is not None else int(params.get("offline_steps", 0))
    online = args.online_steps if args.online_steps is not None else int(params.get("online_steps", 0))
    if offline + online == 0:
        raise CLIError(f"{algo} on {dataset}: the yml gives no offline_steps nor online_steps; give --offline-steps N")
    return offline, online


def print_plan(args: argparse.Namespace, cells: list, folder: str) -> int:
    """``--plan``: the cells and their measured estimate, nothing run (see :mod:`sb3_offline.experiments.plan`)."""
    out = plan(cells, folder, env_id=getattr(args, "env", None), batch_seeds=getattr(args, "batch_seeds", False))
    kept = os.path.join(folder, SOURCE_FILE)
    source_missing = args.protocol == "offline-to-online" and not args.datasets and not dataset_exists(cells[0].dataset)
    if source_missing and os.path.isfile(kept):
        print(f"source: played again from {kept} (no source runs)")
    elif source_missing:
        source_steps = args.source_steps or args.offline_steps
        out["source_runs"] = source_plan(args.env, tuple(args.sources), source_steps, args.eval_freq, args.eval_episodes)
        out["core_hours"] = round(out["core_hours"] + out["source_runs"]["core_hours"], 2)
    for row in out["cells"]:
        if row["done"]:
            took = row["seconds"]
            state = "done" + (f", took {took / 3600:.2f} core-hours" if took is not None else "")
        else:
            state = f"{row['seconds'] / 3600:.2f} core-hours"
        if "from_step" in row:
            state += f" from its checkpoint at step {row['from_step']}"
        if row.get("rate") == "finished cells":
            state += ", at the rate its finished cells took"
        print(f"{row['cell']}: {row['steps']} steps, {state}")
    for group, rates in out.get("side_by_side", {}).items():
        faster = ("batching pays" if rates["speedup"] >= 1.1 else "one by one is faster here"
                  if rates["speedup"] <= 0.9 else "about the same: within a short probe's noise")  # fmt: skip
        print(f"{group}: {rates['speedup']:.2f}x the per-seed speed of a seed trained alone ({faster})")
    if "source_runs" in out:
        print(f"source runs ({', '.join(out['source_runs']['sources'])}): {out['source_runs']['core_hours']} core-hours")
    jobs = args.jobs or os.cpu_count() or 1
    print(f"to run: {out['cells_to_run']} of {len(cells)} cells, about {out['core_hours']} core-hours "
          f"({out['core_hours'] / jobs:.2f} hours on {jobs} jobs), at this machine's rates (measured, or those its "
          f"finished cells took); no cell was trained")  # fmt: skip
    print(json.dumps(out))
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``sb3-offline plot RUN_FOLDER``: an experiment's curves, histograms and regret bars, with CSV beside each."""
    if is_train_run(args.run_folder):  # an `sb3-offline train` run: its evaluations (RL Zoo's plot_train needs episodes)
        print("\n".join(plot_train_run(args.run_folder)))
        return 0
    results = None
    if not os.path.isfile(os.path.join(args.run_folder, "results.json")):
        if not os.path.isfile(os.path.join(args.run_folder, "experiment.json")):
            raise CLIError(f"{args.run_folder} holds no experiment.json: give the folder of an `sb3-offline experiment` run")
        _, results, done = folder_results(args.run_folder)  # a run in progress (or drained): its finished cells
        if not done:
            raise CLIError(f"{args.run_folder}: no cell has finished yet, so there is nothing to plot")
    for path in plot_run(args.run_folder, results):
        print(path)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``sb3-offline report RUN_FOLDER... -o PAGE``: the results page (see :mod:`sb3_offline.experiments.report`)."""
    print(write_page(args.folders, args.output, figures=not args.no_figures))
    return 0


def parse_value(key: str, value: str) -> Any:
    """A ``-params`` value: a Python literal (or ``dict(...)`` / a named torch class), else a plain word as a string
    (``variant:beta``); anything else (``0.9x``, an unbalanced ``dict(``) is an error naming the key."""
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


class _ParseGrid(argparse.Action):
    """``--grid algo.key:v1,v2 ...`` -> ``{algo: {key: [v1, v2]}}`` (each value a Python literal or a plain word)."""

    def __call__(self, parser, namespace, values, option_string=None):
        out: dict[str, dict[str, list[Any]]] = {}
        for item in values:
            name, sep, listed = item.partition(":")
            algo, dot, key = name.partition(".")
            if not sep or not dot or not algo or not key or not listed:
                raise argparse.ArgumentError(self, f"{item!r}: write algo.key:value1,value2 (e.g. iql.expectile:0.7,0.9)")
            try:
                out.setdefault(algo, {})[key] = [parse_value(key, v) for v in listed.split(",")]
            except ValueError as e:
                raise argparse.ArgumentError(self, str(e)) from e
        setattr(namespace, self.dest, out)


class _ParseAblate(argparse.Action):
    """``--ablate [label=]algo.key:value ...`` -> ``[(label, algo, key, value)]``: one changed setting per item, the
    value whole (commas included, as in ``dict(...)``); the label names the variant (default ``key=value``)."""

    def __call__(self, parser, namespace, values, option_string=None):
        out = []
        for item in values:
            name, sep, value = item.partition(":")
            label, eq, name = name.rpartition("=") if "=" in name else ("", "", name)
            algo, dot, key = name.partition(".")
            if not sep or not dot or not algo or not key or not value or (eq and not label):
                raise argparse.ArgumentError(self, f"{item!r}: write [label=]algo.key:value (e.g. no-max-backup="
                                             "calql.max_target_backup:False)")  # fmt: skip
            if label and not re.fullmatch(r"[A-Za-z0-9][\w.\-]*", label):
                raise argparse.ArgumentError(self, f"{item!r}: a label is letters, digits, '_', '-' and '.'")
            try:
                parsed = parse_value(key, value)
            except ValueError as e:
                raise argparse.ArgumentError(self, str(e)) from e
            label = label or variant_label({key: parsed})
            if not re.fullmatch(r"[A-Za-z0-9][\w.\-=]*", label):  # it names the cells' folders
                raise argparse.ArgumentError(self, f"{item!r}: name this change (label=algo.key:value)")
            out.append((label, algo, key, parsed))
        setattr(namespace, self.dest, [*(getattr(namespace, self.dest, None) or []), *out])  # --ablate twice: both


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
    parser = _Parser(prog="sb3-offline", description=DESCRIPTION, epilog=EPILOG)
    sub = parser.add_subparsers(dest="command", required=True, title="commands", metavar="COMMAND")
    _train_parser(sub)
    _collect_parser(sub)
    _evaluate_parser(sub)
    _export_parser(sub)
    _datasets_parser(sub)
    _experiment_parser(sub)
    _plot_parser(sub)
    _report_parser(sub)
    return parser


def _train_parser(sub) -> None:
    """The options of ``sb3-offline train``."""
    train = sub.add_parser("train", help="train an algorithm on a dataset (then online, if configured)")
    train.add_argument("--algo", required=True, choices=list(DECLARATIONS), metavar="ALGO",
                       help=f"the algorithm: {', '.join(DECLARATIONS)}")  # fmt: skip
    train.add_argument("--dataset", help="Minari dataset id (recipe ids are built on first use); omit to train online")
    train.add_argument("--env", help="env id for online steps and evaluation (default: the dataset's eval env)")
    train.add_argument("-conf", "--conf-file", help="hyperparameter YAML (default: the packaged <algo>.yml)")
    train.add_argument("--seed", type=int, default=0, help="seed of the model, the batches and the online env")
    train.add_argument("--offline-steps", type=int, help="gradient steps on the dataset (default: the yml's)")
    train.add_argument("--online-steps", type=int, help="env steps after the offline phase (default: the yml's)")
    train.add_argument("-n", "--n-timesteps", type=int, help="offline + online steps (default: the configured schedule)")
    train.add_argument("--eval-freq", type=_count(0), default=5000,
                       help="evaluate every N steps (both phases); 0: only the final evaluation")  # fmt: skip
    train.add_argument("--eval-episodes", type=_count(1), default=10, help="episodes of each evaluation")
    train.add_argument("-f", "--log-folder", default="logs", help="runs go to LOG_FOLDER/<algo>/<env>_<k>/ (RL Zoo's)")
    train.add_argument("--device", default="auto", help="torch device: auto (CUDA if there is one), cpu, cuda, cuda:1, ...")
    train.add_argument("--threads", "--num-threads", type=_count(0), default=0, help="torch threads (0: torch's default)")
    train.add_argument("--verbose", type=int, default=0, help="1: progress messages, 2: also tracebacks on errors")
    train.add_argument("--no-progress", dest="progress", action="store_false", help="hide the progress bar")
    train.add_argument("-P", "--progress", dest="progress", action="store_true", default=True,
                       help="show the progress bar (the default; RL Zoo's flag, accepted)")  # fmt: skip
    train.add_argument("--status-interval", type=float, metavar="SECONDS",
                       help="without a bar (--no-progress, or output not a terminal): a status line every SECONDS "
                            "(default: $SB3_OFFLINE_STATUS_INTERVAL, else 30; 0: none)")  # fmt: skip
    train.add_argument("-params", "--hyperparams", nargs="+", action=_ParseHyperparams, help="overrides, e.g. beta:3.0")
    train.add_argument("-tb", "--tensorboard-log", default="", help="TensorBoard folder (default: the run folder)")
    train.add_argument("-i", "--trained-agent", default="", help="a saved model zip to go on training (RL Zoo's -i)")
    train.add_argument("--save-freq", type=int, default=-1, help="save a checkpoint every N steps (negative: none)")
    train.add_argument("--env-kwargs", nargs="+", action=_ParseHyperparams, help="env constructor kwargs, e.g. g:4.0")
    train.add_argument("--gym-packages", nargs="+", default=[], help="modules to import first (they register envs)")
    train.add_argument("--eval-env-kwargs", nargs="+", action=_ParseHyperparams,
                       help="kwargs of the evaluation env (default: --env-kwargs)")  # fmt: skip
    train.add_argument("--n-eval-envs", type=_count(1), default=1, help="envs of the evaluation (RL Zoo's)")
    train.add_argument("--save-replay-buffer", action="store_true", help="save the replay buffer too (RL Zoo's)")
    train.add_argument("-uuid", "--uuid", action="store_true", help="a unique run folder: <env>_<k>_<uuid4> (RL Zoo's)")
    train.set_defaults(func=cmd_train)


def _collect_parser(sub) -> None:
    """The options of ``sb3-offline collect``."""
    collect = sub.add_parser("collect", help="make a Minari dataset (a recipe, or a policy run in an env)")
    collect.add_argument("--dataset-id", required=True,
                         help="the id to write, namespace/name-vN (e.g. me/pendulum/sac-v0), or a recipe id with "
                         "--recipe")  # fmt: skip
    collect.add_argument("--recipe", action="store_true", help="build the recipe dataset of this id")
    collect.add_argument("--env", help="the env id to collect in (required without --recipe)")
    collect.add_argument("--policy", default="random", help="'random' or the path of a saved model zip")
    collect.add_argument("--policy-algo", default="sac", help="the algorithm of --policy (sac, td3, iql, ...)")
    collect.add_argument("--n-steps", type=int, help="transitions to collect (default: 10000 when --n-episodes is not given)")
    collect.add_argument("--n-episodes", type=int, help="whole episodes to collect, instead of --n-steps")
    collect.add_argument("--deterministic", action="store_true", help="the policy's deterministic actions")
    collect.add_argument("--seed", type=int, default=0, help="seed of the env's resets and the random policy")
    collect.add_argument("--ref-min-score", type=float,
                         help="the return normalized scores count as 0 (default: a random policy's, with "
                         "--ref-max-score)")  # fmt: skip
    collect.add_argument("--ref-max-score", type=float, help="the return normalized scores count as 100 (an expert's)")
    collect.add_argument("--overwrite", action="store_true", help="replace a dataset of this id")
    collect.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    collect.set_defaults(func=cmd_collect)


def _evaluate_parser(sub) -> None:
    """The options of ``sb3-offline evaluate``."""
    evaluate = sub.add_parser("evaluate", help="evaluate a saved model")
    evaluate.add_argument("--algo", required=True, choices=list(DECLARATIONS), metavar="ALGO",
                          help=f"the model's algorithm: {', '.join(DECLARATIONS)}")  # fmt: skip
    evaluate.add_argument("--model", required=True, help="path of the saved model zip")
    evaluate.add_argument("--env", help="env id to evaluate in (default: the model's dataset's evaluation env)")
    evaluate.add_argument("--dataset", help="dataset whose reference scores normalize the return")
    evaluate.add_argument("-n", "--n-episodes", type=_count(1), default=10, help="evaluation episodes (RL Zoo's -n)")
    evaluate.add_argument("--seed", type=int, default=EVAL_SEED,
                          help="episode k resets with seed SEED + k (default: %(default)s, the seeds of every evaluation "
                               "during training: the figure is the training's final one)")  # fmt: skip
    evaluate.add_argument("--device", default="auto", help="torch device: auto, cpu, cuda, ...")
    evaluate.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    evaluate.set_defaults(func=cmd_evaluate)


def _export_parser(sub) -> None:
    """The options of ``sb3-offline export``."""
    export = sub.add_parser("export", help="write a saved model's policy as a TorchScript or ONNX file")
    export.add_argument("--algo", required=True, choices=list(DECLARATIONS), metavar="ALGO",
                        help=f"the model's algorithm: {', '.join(DECLARATIONS)}")  # fmt: skip
    export.add_argument("--model", required=True, help="path of the saved model zip")
    export.add_argument("-o", "--output", help="the file to write (default: the model's path with .pt or .onnx)")
    export.add_argument("--format", choices=("torchscript", "onnx"), default="torchscript",
                        help="torchscript: torch.jit.load runs it; onnx: ONNX Runtime runs it (pip install "
                        "'sb3-offline[onnx]')")  # fmt: skip
    export.add_argument("--check", type=_count(0), default=100,
                        help="observations drawn from the observation space on which the file must give the actions "
                        "of predict(deterministic=True) (0: no check)")  # fmt: skip
    export.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    export.set_defaults(func=cmd_export)


def _datasets_parser(sub) -> None:
    """The options of ``sb3-offline datasets``."""
    datasets = sub.add_parser("datasets", help="list the datasets: recipes, those on disk, published ids with settings")
    datasets.add_argument("--source", nargs="+", choices=("recipe", "local", "published"),
                          help="only these sources (default: all)")  # fmt: skip
    datasets.add_argument("--on-disk", action="store_true", help="only the datasets on disk")
    datasets.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    datasets.set_defaults(func=cmd_datasets)


def _experiment_parser(sub) -> None:
    """The options of ``sb3-offline experiment (one subcommand per protocol)``."""
    experiment = sub.add_parser("experiment", help="several seeds of several algorithms (the seed study's protocols)")
    protocols = experiment.add_subparsers(dest="protocol", required=True)
    uniform = protocols.add_parser("uniform", help="off-policy from uniform (state, action) samples of a settable env")
    uniform.add_argument("--env", required=True, help="Pendulum-v1, MountainCarContinuous-v0, LunarLanderContinuous-v3, ...")
    offline = protocols.add_parser("offline", help="offline training on datasets: the D4RL-style table")
    offline.add_argument("--datasets", nargs="+", required=True, help="dataset ids, one table row block each")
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
    offline.add_argument("--batch-seeds", nargs="*", metavar="ALGO",
                         help="train the seeds of each (algorithm, dataset) side by side, one update for all "
                         "(SeedBatch; MLP policies; one checkpoint per group); with names, only those algorithms' "
                         "seeds, the others' one by one (--plan prints each group's speedup on this machine)")  # fmt: skip
    for protocol in (uniform, o2o):
        protocol.add_argument(
            "--study-hyperparams", action=argparse.BooleanOptionalAction, default=True,
            help="the seed study's settings (sb3_offline.experiments.study), under -params (default: on); "
            "--no-study-hyperparams: the algorithms' defaults (uniform) or this project's yml (offline-to-online)",
        )  # fmt: skip
    select = protocols.add_parser(
        "select", help="candidates (algorithms x a grid x seeds x checkpoints): each offline estimator against the truth"
    )
    select.add_argument("--datasets", nargs="+", required=True, help="dataset ids to select candidates on")
    select.add_argument("--steps", type=_count(1), required=True, help="offline gradient steps of every candidate run")
    select.add_argument("--checkpoints", type=_count(1), default=5, help="candidates per run, evenly spaced")
    select.add_argument("--grid", nargs="+", action=_ParseGrid, default={},
                        help="hyperparameter values per algorithm: iql.expectile:0.7,0.9 calql.cql_alpha:1,5")  # fmt: skip
    select.add_argument("--validation-fraction", type=float, default=0.2, help="held-out episodes, the same for all")
    select.add_argument("--fqe-steps", type=_count(0), default=0, help="fit FQE to every candidate (0: no FQE)")
    select.add_argument("--soft-opc-threshold", type=float, help="default: the data's 75th percentile of returns")
    for protocol in (uniform, offline, o2o):
        protocol.add_argument("--eval-freq", type=_count(1), default=1000, help="evaluate every N steps")
        protocol.add_argument("--reference-return", type=float, help="a fixed return of the env: the regret against it")
        protocol.add_argument(
            "--ablate", nargs="+", action=_ParseAblate, default=[],
            help="one more run of an algorithm per item, with one setting changed ([label=]algo.key:value, e.g. "
            "no-max-backup=calql.max_target_backup:False), beside the unchanged one",
        )  # fmt: skip
        protocol.set_defaults(func=cmd_experiment, command="experiment")
    select.set_defaults(func=cmd_select, command="experiment")
    for protocol in (uniform, offline, o2o, select):
        protocol.add_argument("--algos", nargs="+", required=True, help="algorithm names (sac, td3, ddpg too where the "
                              "protocol takes them)")  # fmt: skip
        protocol.add_argument("--seeds", type=_count(1), default=3, help="seeds 0 .. N-1")
        protocol.add_argument("--eval-episodes", type=_count(1), default=10, help="episodes of each evaluation")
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
        protocol.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")


def _plot_parser(sub) -> None:
    """The options of ``sb3-offline plot``."""
    plot = sub.add_parser("plot", help="plot an experiment's run folder, or a train run's evaluations (PNG, CSV beside)")
    plot.add_argument("run_folder", help="the folder of an 'sb3-offline experiment' run, or of an 'sb3-offline train' run")
    plot.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    plot.set_defaults(func=cmd_plot)


def _report_parser(sub) -> None:
    """The options of ``sb3-offline report``."""
    report = sub.add_parser("report", help="write the results page from run folders (or from results/, all of them)")
    report.add_argument("folders", nargs="+", help="run folders, or folders of run folders (results)")
    report.add_argument("-o", "--output", default="docs/results.md", help="the page to write")
    report.add_argument("--no-figures", action="store_true", help="tables only (no plots copied beside the page)")
    report.add_argument("--verbose", type=int, default=0, help="2: tracebacks on errors")
    report.set_defaults(func=cmd_report)


def _one_line(error: BaseException) -> str:
    text = error.args[0] if isinstance(error, KeyError) and error.args else str(error)
    return " ".join(line.strip() for line in str(text).splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    """Run a command; a user error (bad file, id, key or value) prints one line on stderr and returns 2, a diverged
    training returns 1; ``--verbose 2`` shows the traceback instead."""
    words = list(sys.argv[1:] if argv is None else argv)
    zoo_only = [w for w in words if w.split("=")[0] in ZOO_ONLY]
    if words[:1] == ["train"] and zoo_only:  # RL Zoo's hyperparameter search and its Optuna storage
        print(f"sb3-offline train: error: {zoo_only[0]} is RL Zoo's hyperparameter search: run it through RL Zoo's "
              f"train loop, which knows every sb3-offline algorithm: python -m sb3_offline.zoo.train "
              f"{' '.join(words[1:])} (docs/guide/zoo.md)", file=sys.stderr)  # fmt: skip
        return 2
    args = build_parser().parse_args(argv)
    args.argv = words  # the command, as typed (kept by `experiment`)
    if getattr(args, "command", None) == "collect" and not args.recipe and args.n_steps is None and args.n_episodes is None:
        args.n_steps = 10_000
    user_errors = (ValueError, KeyError, FileNotFoundError, FileExistsError, PermissionError, IsADirectoryError,
                   NotADirectoryError, InUseError)  # fmt: skip
    try:
        status = args.func(args)
        sys.stdout.flush()  # here, so that a reader gone away is caught below, not at the interpreter's exit
        return status
    except BrokenPipeError:  # the reader of stdout went away (`sb3-offline datasets | head`): end quietly, as cat does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # (the interpreter's last flush goes nowhere)
        return 141  # 128 + SIGPIPE
    except Drained as e:  # asked for: not an error, and not a finished run either (job scripts tell them apart)
        print(f"sb3-offline {args.command}: {e}", file=sys.stderr)
        return 3
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM to an experiment's driver (runner.Interrupted: "signal 15")
        if getattr(args, "verbose", 0) >= 2:
            raise
        how = str(e) or "Ctrl-C"
        goes_on = (" Its finished cells are kept (and running ones' checkpoints): the same command goes on from them."
                   if args.command == "experiment" else "")  # fmt: skip
        print(f"sb3-offline {args.command}: stopped by {how}.{goes_on}", file=sys.stderr)
        return 128 + int(how.split()[-1]) if how.startswith("signal ") else 130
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
