"""Write the results page from experiment run folders: every number comes from their results.json.

    python scripts/results_table.py RUN_FOLDER [RUN_FOLDER ...] -o docs/results.md

Each run folder is one `sb3-offline experiment ...` (its command is in its experiment.json and goes into the page).
The curves and Pendulum grids of the uniform and offline-to-online folders (``sb3-offline plot``) are copied into
``figures/results/`` beside the page and shown under their tables (``--no-figures``: tables only).
The seed study's own numbers (IQM, recomputed from its result files; ALGORITHMS.md, "The seed study's protocols") are
put beside ours where the protocol and env match.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import sys

# The seed study (seed 001): off-policy from uniform samples, 200k steps, 5 seeds, final IQM.
STUDY_UNIFORM = {
    "sb3-offline/ContinuousCartPole-v0": {"afu": 498.0, "sac": 500.0, "ddpg": 497.4},
    "MountainCarContinuous-v0": {"afu": 92.4, "sac": 93.9, "ddpg": 93.4},
    "Pendulum-v1": {"afu": -134.0, "sac": -138.4, "ddpg": -133.7},
    "LunarLanderContinuous-v3": {"afu": -518.5, "sac": -500.9, "ddpg": -391.0},
}
# Offline-to-online on LunarLander, 200k + 200k steps, 5 seeds: final IQM and the study's regret.
STUDY_O2O_LUNAR = {
    "afu": (269.9, 92.7e3),
    "sac": (263.7, 245.4e3),
    "calql": (-63.2, 547.4e3),
    "iql": (-298.5, 923.6e3),
}


def _interval(entry: dict) -> str:
    return f"{entry['final_iqm']:.1f} [{entry['final_iqm_low']:.1f}, {entry['final_iqm_high']:.1f}]"


def _scale(cells: list[dict]) -> str:
    first = cells[0]
    seeds = len({c["seed"] for c in cells})
    schedule = f"{first['steps']} steps"
    if first["protocol"] == "offline-to-online":
        offline = first["hyperparams"].get("offline_steps", 0)
        schedule = f"{offline} offline + {first['steps'] - offline} online steps"
    return (f"{schedule}, {seeds} seeds, {first['eval_episodes']} evaluation episodes every {first['eval_freq']} steps; "
            f"{_settings(cells)}")  # fmt: skip


def _settings(cells: list[dict]) -> str:
    """Which hyperparameters the cells ran with."""
    from sb3_offline.experiments.study import study_hyperparams

    protocol = cells[0]["protocol"]
    if protocol == "offline":
        return "hyperparameters: the packaged yml's for each dataset"
    if all(all(c["hyperparams"].get(k) == v for k, v in study_hyperparams(c["algo"]).items()) for c in cells):
        return "hyperparameters: the study's (sb3_offline.experiments.study)"
    if protocol == "uniform" and all(not c["hyperparams"] for c in cells):
        return "hyperparameters: each algorithm's defaults"
    return "hyperparameters: see the command"


def _times(folder: str, cells: list[dict]) -> str:
    """The cells' summed training time, and the wall time when timing.json covers every cell."""
    seconds = 0.0
    for entry in os.listdir(os.path.join(folder, "cells")):
        path = os.path.join(folder, "cells", entry, "result.json")
        if os.path.isfile(path):
            with open(path) as f:
                seconds += json.load(f)["seconds"]
    text = f"Time: {seconds / 60:.1f} min of training over the {len(cells)} cells"
    timing = os.path.join(folder, "timing.json")
    if os.path.isfile(timing):
        with open(timing) as f:
            runs = json.load(f)
        if sum(r["cells_run"] for r in runs) == len(cells):
            how = sorted({"in one process" if r["jobs"] == 0 else f"{r['jobs']} cells at once" for r in runs})
            wall = sum(r["wall_seconds"] for r in runs)
            text += f", {wall / 60:.1f} min wall ({', '.join(how)})"
    return text + "."


def _offline_pivot(results: dict) -> list[str]:
    """The D4RL-style table: a row per dataset, a column per algorithm, the final normalized IQM [95 % CI]; then the
    same for the returns."""
    algos = list(dict.fromkeys(e["algo"] for e in results.values()))
    targets = list(dict.fromkeys(e["target"] for e in results.values()))
    by = {(e["target"], e["algo"]): e for e in results.values()}
    lines = []
    for title, value in (
        ("Normalized score (100: the dataset's expert reference, 0: its random one), final IQM [95 % CI]",
         lambda e: "{:.1f} [{:.1f}, {:.1f}]".format(*e["final_normalized_iqm"]) if e.get("final_normalized_iqm") else ""),
        ("Return, final IQM [95 % CI]", _interval),
    ):  # fmt: skip
        lines += [f"{title}:", "", "| dataset | " + " | ".join(algos) + " |", "|" + "---|" * (len(algos) + 1)]
        for target in targets:
            row = [value(by[(target, a)]) if (target, a) in by else "" for a in algos]
            lines.append(f"| {target} | " + " | ".join(row) + " |")
        lines.append("")
    return lines


def _figures(folder: str, figures_dir: str, page_dir: str) -> list[str]:
    """Draw the run folder's plots (``sb3-offline plot``) and copy its curves and Pendulum grids beside the page."""
    from sb3_offline.experiments.plots import plot_run

    os.makedirs(figures_dir, exist_ok=True)
    lines = []
    prefix = os.path.basename(os.path.normpath(folder))
    for path in plot_run(folder):
        name = os.path.basename(path)
        if name.endswith(".png") and name.startswith(("curves-", "grid-")):
            target = os.path.join(figures_dir, f"{prefix}-{name}")
            shutil.copyfile(path, target)
            lines += [f"![{prefix}: {name[:-4]}]({os.path.relpath(target, page_dir)})", ""]
    return lines


def section(folder: str, figures_dir: str | None = None, page_dir: str = ".") -> list[str]:
    with open(os.path.join(folder, "experiment.json")) as f:
        experiment = json.load(f)
    with open(os.path.join(folder, "results.json")) as f:
        results = json.load(f)
    cells = experiment["cells"]
    protocol = cells[0]["protocol"]
    targets = sorted({e["target"] for e in results.values()})
    lines = [f"## {protocol}: {', '.join(targets) if len(targets) <= 2 else f'{len(targets)} datasets'}", ""]
    lines += [f"Scale: {_scale(cells)}. {_times(folder, cells)}", ""]
    if experiment.get("command"):
        lines += ["```bash", experiment["command"], "```", ""]
    if protocol == "offline":
        from sb3_offline.experiments.runner import yml_offline_steps

        budgets = []
        for c in cells:
            try:
                budgets.append(yml_offline_steps(c["algo"], c["dataset"]))
            except ValueError:  # no yml budget for this (algorithm, dataset): the command had to give one
                pass
        budgets = sorted(set(budgets))
        if budgets and budgets != sorted({c["steps"] for c in cells}):
            lines += [f"The packaged yml's own budgets for these cells are {budgets[0]}-{budgets[-1]} offline steps "
                      "(`experiment offline` without `--steps` runs them).", ""]  # fmt: skip
        return lines + _offline_pivot(results)
    study = STUDY_UNIFORM if protocol == "uniform" else {}
    header = "| target | algo | final IQM [95 % CI] | regret (the study's definition) |"
    if study:
        header += " the study (200k steps, 5 seeds) |"
    lines += [header, "|" + "---|" * (header.count("|") - 1)]
    for entry in results.values():
        row = f"| {entry['target']} | {entry['algo']} | {_interval(entry)} | {entry['study_regret']:.0f} |"
        if study:
            theirs = study.get(entry["target"], {}).get(entry["algo"])
            row += f" {theirs} |" if theirs is not None else " |"
        lines.append(row)
    lines.append("")
    if figures_dir is not None:
        lines += _figures(folder, figures_dir, page_dir)
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+")
    parser.add_argument("-o", "--output", default="docs/results.md")
    parser.add_argument("--no-figures", action="store_true", help="tables only (no plots copied beside the page)")
    args = parser.parse_args()
    page_dir = os.path.dirname(os.path.abspath(args.output))
    figures_dir = None if args.no_figures else os.path.join(page_dir, "figures", "results")
    lines = [
        "# Results",
        "",
        "Generated by `scripts/results_table.py` from the run folders of `sb3-offline experiment`; nothing here is typed",
        "by hand. Regenerate with:",
        "",
        "```bash",
        shlex.join(["python", "scripts/results_table.py", *args.folders, "-o", args.output]
                   + (["--no-figures"] if args.no_figures else [])),
        "```",
        "",
        "Final IQM: the interquartile mean over seeds of the last evaluation (each the mean return of its episodes),",
        "with rliable's stratified-bootstrap 95 % interval. The study's regret: the sum over the evaluation points of",
        "the algorithm's best Q3 minus its IQM (lower is better).",
        "",
    ]
    for folder in args.folders:
        lines += section(folder, figures_dir, page_dir)
    lines += [
        "## The seed study's offline-to-online numbers (LunarLander, 200k offline + 200k online, 5 seeds)",
        "",
        "| algo | final IQM | regret |",
        "|---|---|---|",
        *[f"| {algo} | {iqm} | {regret / 1000:.1f}k |" for algo, (iqm, regret) in STUDY_O2O_LUNAR.items()],
        "",
        "Source: ALGORITHMS.md (\"The seed study's protocols\"), recomputed from the study's result files.",
        "",
    ]
    with open(args.output, "w") as f:
        f.write("\n".join(lines))
    print(f"wrote {args.output} from {len(args.folders)} run folder(s)", file=sys.stderr)


if __name__ == "__main__":
    main()
