"""``sb3-offline report``: the results page from experiment run folders; every number comes from their cells' files.

    sb3-offline report RUN_FOLDER [RUN_FOLDER ...] -o docs/results.md
    sb3-offline report results -o docs/results.md        # every run folder in the results store

Each run folder is one `sb3-offline experiment ...` (its command is in its experiment.json and goes into the page).
A folder whose experiment is not finished is reported from its finished cells, and says how many of its cells those
are; its statistics are computed here from the cells (as ``results.json`` would have them).
The curves and Pendulum grids of the uniform and offline-to-online folders (``sb3-offline plot``) are copied into
``figures/<page name>/`` beside the page (``figures/results/`` for ``results.md``) and shown under their tables
(``--no-figures``: tables only).
The seed study's own numbers (IQM, recomputed from its result files; ALGORITHMS.md, "The seed study's protocols") are
put beside ours where the protocol and env match.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import sys
from typing import Any

# The seed study (seed 001): off-policy from uniform samples, 200k steps, 5 seeds, final IQM.
STUDY_UNIFORM = {
    "sb3-offline/ContinuousCartPole-v0": {"afu": 498.0, "sac": 500.0, "ddpg": 497.4},
    "MountainCarContinuous-v0": {"afu": 92.4, "sac": 93.9, "ddpg": 93.4},
    "Pendulum-v1": {"afu": -134.0, "sac": -138.4, "ddpg": -133.7},
    "LunarLanderContinuous-v3": {"afu": -518.5, "sac": -500.9, "ddpg": -391.0},
}
# A fixed return per env for the regret against one level that every algorithm shares (the study's own regret takes
# each algorithm's best Q3, so a curve that stays flat scores well): Gymnasium's LunarLander docstring counts an
# episode "a solution if it scores at least 200 points". Used on the page where the experiment gave no
# ``--reference-return`` of its own.
SOLVED_RETURN = {"LunarLanderContinuous-v3": 200.0}
# Offline-to-online on LunarLander, 200k + 200k steps, 5 seeds: final IQM and the study's regret.
STUDY_O2O_LUNAR = {
    "afu": (269.9, 92.7e3),
    "sac": (263.7, 245.4e3),
    "calql": (-63.2, 547.4e3),
    "iql": (-298.5, 923.6e3),
}


def _interval(entry: dict) -> str:
    return f"{entry['final_iqm']:.1f} [{entry['final_iqm_low']:.1f}, {entry['final_iqm_high']:.1f}]"


def _seeds(entry: dict) -> str:
    """A row's own seed count and what its numbers are: ``5 (IQM [95 % CI])`` or ``3 (mean [range])``."""
    n = len(entry.get("seeds", [])) or entry.get("runs", 0)
    return f"{n} (IQM [95 % CI])" if entry.get("statistic", "IQM") == "IQM" and n >= 4 else f"{n} (mean [range])"


# What a table's numbers are (each row says which, with its own seed count: _seeds)
STATISTIC_NOTE = ("From 4 seeds on a number is the IQM over the seeds with rliable's stratified-bootstrap 95 % "
                  "interval; below 4 it is the mean of the seeds with their lowest and highest value (with 3 seeds "
                  "the IQM trims nothing and a bootstrap's interval is their range).")  # fmt: skip


def _budget_sentence(budgets: list[int]) -> str:
    """What the packaged yml would have run, for an offline table that ran other budgets (sorted, distinct)."""
    if len(budgets) == 1:
        return (f"The packaged yml's own budget for these cells is {budgets[0]} offline steps (`experiment offline` "
                "without `--steps` runs it).")  # fmt: skip
    return (f"The packaged yml's own budgets for these cells are {budgets[0]}-{budgets[-1]} offline steps "
            "(`experiment offline` without `--steps` runs them).")  # fmt: skip


def _at_switch(entry: dict) -> str:
    """The IQM [interval] of an offline-to-online entry's last evaluation of its offline phase (at the switch, or the
    last before it, whose step is then named)."""
    switch = entry.get("regret_from_timestep")
    before = [k for k, t in enumerate(entry["timesteps"]) if switch is not None and t <= switch]
    if not before:
        return ""
    k = before[-1]
    at = "" if entry["timesteps"][k] == switch else f" (step {entry['timesteps'][k]:,})"
    return f"{entry['iqm'][k]:.1f} [{entry['iqm_low'][k]:.1f}, {entry['iqm_high'][k]:.1f}]{at}"


def _scale(cells: list[dict]) -> str:
    first = cells[0]
    seeds = len({c["seed"] for c in cells})
    schedule = f"{first['steps']} steps"
    if first["protocol"] == "select":
        runs = len({(c["algo"], c.get("variant", "")) for c in cells})
        fqe = first.get("options", {}).get("fqe_steps", 0)
        return (f"{runs} runs (algorithms x grid) per seed, {first['steps']} offline steps each, a candidate every "
                f"{first['eval_freq']} steps ({runs * (first['steps'] // first['eval_freq'])} candidates per seed), "
                f"{seeds} seeds, {first['eval_episodes']} evaluation episodes per candidate (the truth), "
                f"FQE {fqe} steps per candidate; hyperparameters: the packaged yml's, the grid on top")  # fmt: skip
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
    """The cells' summed training time, and the wall time when timing.json covers every cell. Core-hours are the
    cells' CPU time (``cpu_seconds``) where they recorded it, and their wall time where they did not (older cells:
    on a shared machine that counts the time other work took); split into the offline and the online phase where
    every cell kept the switch's CPU time (``offline_cpu_seconds``)."""
    seconds = cpu = offline = 0.0
    without_cpu = finished = split = 0
    cells_dir = os.path.join(folder, "cells")
    for entry in os.listdir(cells_dir) if os.path.isdir(cells_dir) else []:
        path = os.path.join(folder, "cells", entry, "result.json")
        if os.path.isfile(path):
            with open(path) as f:
                result = json.load(f)
            finished += 1
            seconds += result["seconds"]
            cpu += result.get("cpu_seconds", result["seconds"])
            without_cpu += "cpu_seconds" not in result
            if result.get("offline_cpu_seconds") is not None:  # (counted only where every cell has cpu_seconds)
                offline += float(result["offline_cpu_seconds"])
                split += 1
    if without_cpu == finished:
        text = f"Time: {seconds / 60:.1f} min of training ({seconds / 3600:.2f} core-hours) over its finished cells"
    else:
        text = (f"Time: {cpu / 3600:.2f} core-hours of training (CPU time) over its finished cells, "
                f"{seconds / 60:.1f} min of their wall time")  # fmt: skip
        if without_cpu:
            text += f" ({without_cpu} of the {finished} cells predate CPU time: their wall time counts)"
        elif split == finished:  # offline-to-online cells that kept the switch's CPU time
            text += f" ({offline / 3600:.2f} of the core-hours offline, {(cpu - offline) / 3600:.2f} online)"
    timing = os.path.join(folder, "timing.json")
    if os.path.isfile(timing):
        with open(timing) as f:
            runs = json.load(f)
        if sum(r["cells_run"] for r in runs) == len(cells):
            how = sorted({"in one process" if r["jobs"] == 0 else f"{r['jobs']} cells at once" for r in runs})
            wall = sum(r["wall_seconds"] for r in runs)
            text += f", {wall / 60:.1f} min wall ({', '.join(how)})"
    return text + "."


def off_reference(folder: str, cells: list[dict]) -> dict[str, dict[str, list[str]]]:
    """For each pinned recipe dataset that finished ``cells`` of ``folder`` were trained on other bytes of than its
    pinned reference (each ``result.json``'s ``dataset_fingerprint``): their sha256 and the cells that have it. A
    cell on data from a behaviour trained locally (``make_dataset(..., train_behaviour=True)``) is not counted: that
    is other data by choice, and its fingerprint says so."""
    from sb3_offline.datasets.recipes import reference_sha256
    from sb3_offline.experiments.runner import Cell

    off: dict[str, dict[str, list[str]]] = {}
    for cell in cells:
        path = os.path.join(folder, "cells", Cell(**cell).name, "result.json")
        if not os.path.isfile(path):
            continue
        with open(path) as f:
            fingerprint = json.load(f).get("dataset_fingerprint") or {}
        dataset, sha = fingerprint.get("dataset"), fingerprint.get("sha256")
        local = fingerprint.get("behaviour") == "trained locally"
        reference = reference_sha256(dataset) if dataset and sha and not local else None
        if reference is not None and sha != reference:
            off.setdefault(dataset, {}).setdefault(sha, []).append(Cell(**cell).name)
    return off


def _off_reference_lines(folder: str, cells: list[dict]) -> list[str]:
    """The section's warning, one paragraph per dataset, for cells on other bytes than its pinned reference
    (:func:`off_reference`); none when there are none."""
    from sb3_offline.datasets.recipes import reference_sha256

    lines = [f"**Not the published data:** {_count(sum(map(len, shas.values())), 'of its cells was', 'of its cells were')} "
             f"trained on bytes of `{d}` (sha256 {', '.join(s[:16] + '...' for s in sorted(shas))}) other than its "
             f"pinned reference's ({str(reference_sha256(d))[:16]}...), which a build of `{d}` writes today: their "
             f"numbers are of other data under that name. Rebuild the dataset (`sb3-offline collect --recipe "
             f"--dataset-id {d} --overwrite`), remove those cells ({', '.join(sorted(sum(shas.values(), [])))}) and "
             "run the command again."
             for d, shas in sorted(off_reference(folder, cells).items())]  # fmt: skip
    return [*lines, ""] if lines else []


def moved_arguments(folder: str, cells: list[dict]) -> dict[str, list[str]]:
    """The finished ``cells`` of ``folder`` whose model arguments as their ``result.json`` records them
    (``model_arguments``) are not what their settings give now, each with the keys that differ: a packaged yml entry
    they read has changed since they trained, and the command refuses them (the same comparison,
    :func:`~sb3_offline.experiments.runner.recorded_arguments`). Cells that recorded none are not counted."""
    from sb3_offline.experiments.runner import Cell, differing_arguments, recorded_arguments

    moved: dict[str, list[str]] = {}
    for cell in map(lambda c: Cell(**c), cells):
        path = os.path.join(folder, "cells", cell.name, "result.json")
        if not os.path.isfile(path):
            continue
        with open(path) as f:
            recorded = recorded_arguments(cell, json.load(f))
        if recorded is not None and (differ := differing_arguments(*recorded)):
            moved[cell.name] = differ
    return moved


def _moved_arguments_lines(folder: str, cells: list[dict]) -> list[str]:
    """The section's note on cells trained under an earlier yml entry (:func:`moved_arguments`); none when there are
    none."""
    moved = moved_arguments(folder, cells)
    if not moved:
        return []
    keys = sorted({k for differ in moved.values() for k in differ})
    return [f"**Trained under an earlier yml entry:** {_count(len(moved), 'of its cells was', 'of its cells were')} "
            f"trained with other model arguments ({', '.join(f'`{k}`' for k in keys)}) than the packaged yml gives "
            f"{'it' if len(moved) == 1 else 'them'} now ({', '.join(sorted(moved))}). Their numbers are of the "
            "arguments each `result.json` records (`model_arguments`); the command, run again, refuses them "
            "(`git log -p sb3_offline/hyperparams` shows the change).", ""]  # fmt: skip


def _count(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def _data_levels(folder: str, cells: list[dict]) -> list[str]:
    """Each dataset's own level, as the experiment's finished ``cells`` recorded it (``dataset_fingerprint``: its
    episodes and their mean return), one sentence per dataset."""
    from sb3_offline.experiments.runner import Cell

    levels: dict[str, dict[str, Any]] = {}
    for cell in cells:
        path = os.path.join(folder, "cells", Cell(**cell).name, "result.json")
        if os.path.isfile(path):
            with open(path) as f:
                fingerprint = json.load(f).get("dataset_fingerprint") or {}
            try:
                levels.setdefault(fingerprint["dataset"], {"episodes": int(fingerprint["n_episodes"]),
                                                           "steps": int(fingerprint["total_steps"]),
                                                           "mean": float(fingerprint["mean_return"])})  # fmt: skip
            except (KeyError, TypeError, ValueError):  # an older record, or none
                continue
    return [f"The data, `{d}`: {p['episodes']:,} episodes, {p['steps']:,} steps, mean episode return {p['mean']:.1f} "
            f"(each cell's `dataset_fingerprint`; where the dataset is on disk, `python scripts/data_returns.py {d}` "
            "prints it too)." for d, p in sorted(levels.items()) if p["mean"] == p["mean"]]  # fmt: skip


def _offline_pivot(results: dict) -> list[str]:
    """The D4RL-style table: a row per dataset, a column per algorithm, the final normalized IQM [95 % CI]; then the
    same for the returns."""
    from sb3_offline.datasets.recipes import reference_returns

    algos = list(dict.fromkeys(e["algo"] for e in results.values()))
    targets = list(dict.fromkeys(e["target"] for e in results.values()))
    by = {(e["target"], e["algo"]): e for e in results.values()}
    data = {t: reference_returns(t) for t in targets}
    lines = []
    for title, value, with_data in (
        ("Normalized score (100: the dataset's expert reference, 0: its random one), final",
         lambda e: "{:.1f} [{:.1f}, {:.1f}]".format(*e["final_normalized_iqm"]) if e.get("final_normalized_iqm") else "",
         False),
        ("Return, final", _interval, any(r for r in data.values())),
    ):  # fmt: skip
        shown = value
        value = lambda e, shown=shown: (shown(e) if flattened(e) else "not flattened") + f" · {_seeds(e)}"  # noqa: E731
        head = "| dataset | " + ("the data (mean episode return) | " if with_data else "") + " | ".join(algos) + " |"
        lines += [f"{title}:", "", head, "|" + "---|" * (len(algos) + 1 + with_data)]
        for target in targets:
            row = [value(by[(target, a)]) if (target, a) in by else "" for a in algos]
            if with_data:
                returns = data[target]
                row.insert(0, f"{sum(returns) / len(returns):.1f} ({len(returns)} episodes)" if returns else "")
            lines.append(f"| {target} | " + " | ".join(row) + " |")
        lines.append("")
    if any(r for r in data.values()):
        lines += ["The data's column: the mean return of the dataset's own episodes, from the recipe's pinned reference "
                  "(`sb3_offline/datasets/pinned/<env>/reference.json`, the bytes every machine builds; "
                  "`python scripts/data_returns.py <dataset>` prints the same from the dataset).", ""]  # fmt: skip
    return lines


def _link(prefix: str, name: str, target: str, page_dir: str, shown: set[str] | None) -> list[str]:
    """The page's line for the image ``target`` (a path with ``/`` on every system), noted in ``shown``."""
    if shown is not None:
        shown.add(os.path.normcase(os.path.abspath(target)))
    return [f"![{prefix}: {name[:-4]}]({os.path.relpath(target, page_dir).replace(os.sep, '/')})", ""]


def _figures(folder: str, figures_dir: str, page_dir: str, results: dict[str, Any], regret: bool = False,
             shown: set[str] | None = None) -> list[str]:  # fmt: skip
    """Draw the run folder's plots (``sb3-offline plot``) and copy its curves and Pendulum grids (and with ``regret``
    its regret bars) beside the page. A Pendulum grid needs its cell's model, which the results store leaves out: one
    that cannot be drawn here and was drawn before from the entry's current first cell stays (the PNG records its
    source, :func:`~sb3_offline.experiments.plots.grid_source`; one drawn before sources were recorded stays too)."""
    from sb3_offline.experiments.plots import grid_name, grid_source, plot_run, png_source

    os.makedirs(figures_dir, exist_ok=True)
    lines = []
    prefix = os.path.basename(os.path.normpath(folder))
    drawn = {os.path.basename(p): p for p in plot_run(folder, results)}
    kept = []
    for entry in results.values():
        name = f"{grid_name(entry)}.png"
        existing = os.path.join(figures_dir, f"{prefix}-{name}")
        if name not in drawn and os.path.isfile(existing) and png_source(existing) in (None, grid_source(folder, entry)):
            kept.append(name)
    for name in _in_figure_order([*drawn, *kept], results):
        if name.endswith(".png") and name.startswith(("curves-", "grid-", *(("regret-",) if regret else ()))):
            target = os.path.join(figures_dir, f"{prefix}-{name}")
            if name in drawn:
                shutil.copyfile(drawn[name], target)
            lines += _link(prefix, name, target, page_dir, shown)
    return lines


_FIGURE_ORDER = ("curves-", "regret-", "grid-")


def _in_figure_order(names: list[str], results: dict[str, Any]) -> list[str]:
    """A section's images in the page's order: the curves, the regret bars, then the Pendulum grids in the table's
    order (those drawn here and those kept from before alike); others last, each kind as it came."""
    from sb3_offline.experiments.plots import grid_name

    row = {f"{grid_name(entry)}.png": i for i, entry in enumerate(results.values())}

    def rank(name: str) -> tuple[int, int]:
        kind = next((i for i, k in enumerate(_FIGURE_ORDER) if name.startswith(k)), len(_FIGURE_ORDER))
        return kind, row.get(name, -1)

    return sorted(names, key=rank)


def folder_results(folder: str) -> tuple[dict[str, Any], dict[str, Any], int]:
    """A run folder's ``experiment.json``, the statistics of its finished cells (:func:`collect_results`, with the
    experiment's reference return) and how many cells those are."""
    from sb3_offline.experiments.runner import collect_results

    experiment, done = _finished_cells(folder)
    return experiment, collect_results(done, folder, page_reference(experiment)), len(done)


def _finished_cells(folder: str) -> tuple[dict[str, Any], list[Any]]:
    """A run folder's ``experiment.json`` and its finished cells, without their statistics."""
    from sb3_offline.experiments.runner import Cell, finished

    with open(os.path.join(folder, "experiment.json")) as f:
        experiment = json.load(f)
    return experiment, [c for c in (Cell(**c) for c in experiment["cells"]) if finished(folder, c)]


def page_reference(experiment: dict[str, Any]) -> float | dict[str, float] | None:
    """The fixed return the page's regret is also taken against: the experiment's own (``--reference-return``), else,
    offline-to-online, :data:`SOLVED_RETURN` per evaluation env (each entry takes its own env's, if any)."""
    if experiment.get("reference") is not None or experiment["cells"][0]["protocol"] != "offline-to-online":
        return experiment.get("reference")
    return SOLVED_RETURN


def flattened(entry: dict[str, Any]) -> bool:
    """The page's rule for a curve that has flattened: the IQM over the last fifth of the evaluation points (at least
    two) lies within the 95 % interval of the final IQM."""
    iqm = entry["iqm"]
    tail = iqm[-max(2, len(iqm) // 5) :]
    return len(iqm) >= 2 and entry["final_iqm_low"] <= sum(tail) / len(tail) <= entry["final_iqm_high"]


def section(folder: str, figures_dir: str | None = None, page_dir: str = ".", shown: set[str] | None = None) -> list[str]:
    experiment, results, finished_cells = folder_results(folder)
    cells = experiment["cells"]
    protocol = cells[0]["protocol"]
    targets = sorted({c.get("dataset") or c.get("env") for c in cells})
    name = os.path.basename(os.path.normpath(folder))
    lines = [f"## {protocol}: {', '.join(targets) if len(targets) <= 2 else f'{len(targets)} datasets'} ({name})", ""]
    progress = "" if finished_cells == len(cells) else (
        f" **In progress: {finished_cells} of its {len(cells)} cells have finished; the numbers below are theirs.**")
    lines += [f"Scale: {_scale(cells)}. {_times(folder, cells)}{progress}", ""]
    lines += _off_reference_lines(folder, cells) + _moved_arguments_lines(folder, cells)
    if experiment.get("command"):
        lines += ["```bash", experiment["command"], "```", ""]
    if not results:
        return lines + ["No cell has finished yet.", ""]
    if protocol == "select":
        return lines + _selection(folder, figures_dir, page_dir, shown)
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
            lines += [_budget_sentence(budgets), ""]
        lines += ["A cell of the table shows a number only where the curve has flattened: the curve's value (IQM or "
                  "mean) over the last fifth of the evaluation points lies within the final value's interval. Each "
                  f"cell names its own seeds. {STATISTIC_NOTE}", ""]  # fmt: skip
        lines += _offline_pivot(results) + reading(folder, finished_cells)
        return lines + (_figures(folder, figures_dir, page_dir, results, shown=shown) if figures_dir is not None else [])
    study: dict[str, dict[str, Any]] = STUDY_UNIFORM if protocol == "uniform" else {}
    label = "the study (200k steps, 5 seeds)"
    if protocol == "offline-to-online":  # the study's LunarLander headline: its final IQM and regret
        label = "the study (200k + 200k steps, 5 seeds): final IQM, regret"
        lunar = {a: f"{iqm}, {regret / 1000:.1f}k" for a, (iqm, regret) in STUDY_O2O_LUNAR.items()}
        study = {t: lunar for t in targets if "lunarlander" in t.lower()}
    normalized = any(e.get("final_normalized_iqm") for e in results.values())
    switch = protocol == "offline-to-online"  # the offline phase's last evaluation, beside the final one
    header = "| target | algo | seeds |" + (" at the switch |" if switch else "") + " final |"
    if normalized:
        header += " normalized final |"
    header += " regret (the study's definition) |"
    references = sorted({e["reference"] for e in results.values() if "reference_regret" in e})
    if references:
        header += (f" regret against {references[0]:g} |" if len(references) == 1
                   else " regret against the env's fixed return |")  # fmt: skip
    if study:
        header += f" {label} |"
    lines += [STATISTIC_NOTE, "", header, "|" + "---|" * (header.count("|") - 1)]
    for entry in results.values():
        row = f"| {entry['target']} | {entry['algo']} | {_seeds(entry)} |" + (f" {_at_switch(entry)} |" if switch else "")
        row += f" {_interval(entry)} |"
        if normalized:
            score = entry.get("final_normalized_iqm")
            row += " {:.1f} [{:.1f}, {:.1f}] |".format(*score) if score else " |"
        row += f" {_regret(entry)} |"
        if references:
            value = _regret(entry, "reference_regret") if "reference_regret" in entry else ""
            if value and len(references) > 1:
                value += " (against {:g})".format(entry["reference"])
            row += f" {value} |"
        if study:
            theirs = study.get(entry["target"], {}).get(entry["algo"])
            row += f" {theirs} |" if theirs is not None else " |"
        lines.append(row)
    lines.append("")
    if protocol == "offline-to-online":
        levels = _data_levels(folder, cells)
        lines += [" ".join(levels), ""] if levels else []
    if references:
        fixed = f"{references[0]:g}" if len(references) == 1 else "the env's fixed return"
        source = ("the experiment's `--reference-return`" if experiment.get("reference") is not None
                  else "Gymnasium's LunarLander docstring counts an episode scoring at least 200 as a solution")  # fmt: skip
        lines += [f"The study's regret sums, over the online evaluation points, each algorithm's own best Q3 minus its "
                  f"IQM, so a curve that stays low and flat scores well. The regret against {fixed} ({source}) sums "
                  f"{fixed} minus the IQM over the same points: one level for every algorithm.", ""]  # fmt: skip
    if protocol == "offline-to-online" and study:
        lines += study_ordering(results, finished_cells < len(cells))
    lines += reading(folder, finished_cells)
    if figures_dir is not None:
        lines += _figures(folder, figures_dir, page_dir, results, regret=protocol == "offline-to-online", shown=shown)
    return lines


NOTES_FILE = "NOTES.md"
_WRITTEN_AT = re.compile(r"^<!--\s*written at (\d+) cells\s*-->\s*$")


def reading(folder: str, finished_cells: int) -> list[str]:
    """The run folder's hand-written reading of its numbers (``NOTES.md``: what the generated figures above show, and
    why), under its own heading. Its first line ``<!-- written at N cells -->`` records how many cells had finished
    when it was written; when more have since, the page says that its figures may have moved."""
    path = os.path.join(folder, NOTES_FILE)
    if not os.path.isfile(path):
        return []
    with open(path) as f:
        text = f.read().strip().splitlines()
    written = _WRITTEN_AT.match(text[0]) if text else None
    body = "\n".join(text[1:] if written else text).strip()
    head = f"What the numbers say (written by hand, `{os.path.basename(os.path.normpath(folder))}/{NOTES_FILE}`"
    if written and int(written.group(1)) != finished_cells:
        head += f"; written at {written.group(1)} finished cells, {finished_cells} now: its figures may have moved"
    return [f"**{head}):**", "", body, ""]


def _regret(entry: dict[str, Any], key: str = "study_regret") -> str:
    if f"{key}_low" not in entry:
        return f"{entry[key]:.0f}"
    return f"{entry[key]:.0f} [{entry[f'{key}_low']:.0f}, {entry[f'{key}_high']:.0f}]"


def _pair_verdicts(entries: dict[str, dict[str, Any]], order: list[str], key: str) -> list[str]:
    """Each pair of ``order`` (the algorithms in ``entries``): the regret ``key`` separates it that way ("holds"), the
    other way ("is reversed"), or not (the 95 % intervals overlap)."""
    present = [a for a in order if a in entries]
    verdicts = []
    for i, a in enumerate(present):
        for b in present[i + 1 :]:
            x, y = entries[a], entries[b]
            if min(len(x.get("seeds", [])), len(y.get("seeds", []))) < 2:
                verdict = "is not judged yet (one seed has no interval)"
            elif x[f"{key}_high"] < y[f"{key}_low"]:
                verdict = "holds"
            elif y[f"{key}_high"] < x[f"{key}_low"]:
                verdict = "is reversed"
            else:
                verdict = "is not separated (the intervals overlap)"
            verdicts.append(f"{a} < {b} {verdict}")
    return verdicts


def study_ordering(results: dict[str, Any], in_progress: bool = False) -> list[str]:
    """Whether the seed study's ordering by regret (AFU < SAC < Cal-QL < IQL on LunarLander) holds here: each pair of
    the algorithms here, in the study's order, as separated the study's way, the other way, or not separated (the 95 %
    intervals of the regret overlap). Then the same by the regret against a fixed return, where the entries have
    one."""
    entries = {e["algo"]: e for e in results.values() if e["algo"] in STUDY_O2O_LUNAR and "study_regret_low" in e
               and "lunarlander" in str(e.get("target", "")).lower()}  # fmt: skip
    if len(entries) < 2:
        return []
    study_order = sorted(STUDY_O2O_LUNAR, key=lambda a: STUDY_O2O_LUNAR[a][1])
    here = sorted(entries, key=lambda a: entries[a]["study_regret"])
    seeds = sorted({len(e.get("seeds", [])) for e in entries.values()} - {0})
    scale = ("" if not seeds else f" ({seeds[0]} seed{'s' if seeds != [1] else ''})" if len(seeds) == 1
             else f" ({seeds[0]} to {seeds[-1]} seeds an algorithm)")  # fmt: skip
    so_far = " so far" if in_progress else ""
    lines = [
        f"The study's ordering by regret, lowest first: {' < '.join(study_order)}. Here{scale}: "
        f"{' < '.join(here)}{so_far}. Pair by pair, with the 95 % intervals of the regret: "
        f"{'; '.join(_pair_verdicts(entries, study_order, 'study_regret'))}. Each regret sums over its own run's "
        "evaluation points, so the order compares across the two, the magnitudes do not.",
        "",
    ]
    if all("reference_regret_low" in e for e in entries.values()):
        reference = next(iter(entries.values()))["reference"]
        fixed = sorted(entries, key=lambda a: entries[a]["reference_regret"])
        lines += [
            f"By the regret against {reference:g}, lowest first here: {' < '.join(fixed)}{so_far}. The study's order "
            f"pair by pair, by it: {'; '.join(_pair_verdicts(entries, study_order, 'reference_regret'))}.",
            "",
        ]
    return lines


def _selection(folder: str, figures_dir: str | None, page_dir: str, shown: set[str] | None = None) -> list[str]:
    """A select experiment: per dataset, each estimator's rank correlation, regrets and error against the truth, the
    pick of each with no online episode beside the bandit's after k, and the two figures."""
    from sb3_offline.experiments.select import plot_selection, selection_results

    results = selection_results(folder)
    lines = [
        "Each seed's candidates form one pool; per pool, Spearman's rank correlation of the estimate with the true "
        "return, regret@k (the best candidate's true score minus the best of the estimator's top k), the absolute "
        "error against the mean discounted return (estimates in return units), and the true score of the estimator's "
        "pick; mean over the seeds [bootstrap 95 % interval, rliable]. Lower TD error, advantage sum and action "
        "difference rank higher.",
        "",
    ]
    fmt = "{:.2f} [{:.2f}, {:.2f}]".format
    for dataset, entry in results.items():
        unit = entry["unit"]
        lines += [f"### {dataset} ({entry['candidates_per_seed']} candidates per seed, {len(entry['seeds'])} seeds)", "",
                  f"| estimator | Spearman | regret@1 ({unit}) | regret@3 | absolute error (discounted return) | "
                  f"pick's true {unit} |", "|---|---|---|---|---|---|"]  # fmt: skip
        for name, metrics in entry["estimators"].items():
            error = fmt(*metrics["absolute_error"]["mean"]) if "absolute_error" in metrics else ""
            lines.append(f"| {name} | {fmt(*metrics['spearman']['mean'])} | {fmt(*metrics['regret@1']['mean'])} | "
                         f"{fmt(*metrics['regret@3']['mean'])} | {error} | {fmt(*entry['picks'][name])} |")  # fmt: skip
        by = entry.get("by_algorithm", {})
        if len(by) > 1:
            lines += ["", "Within each algorithm's own candidates (its grid x checkpoints, per seed): Spearman / regret@1.",
                      "", "| estimator | " + " | ".join(by) + " |", "|---|" + "---|" * len(by)]  # fmt: skip
            for name in entry["estimators"]:
                cells = [f"{by[a][name]['spearman'][0]:.2f} / {by[a][name]['regret@1'][0]:.1f}" for a in by]
                lines.append(f"| {name} | " + " | ".join(cells) + " |")
        bandit = entry["bandit"]
        at = {k: bandit["mean"][k - 1] for k in (1, 5, 10, 20, 50, 100, 200) if k <= len(bandit["mean"])}
        best_pick = max(v[0] for v in entry["picks"].values())
        needed = next((k for k, v in zip(bandit["pulls"], bandit["mean"]) if v >= best_pick), None)
        lines += ["", f"Best candidate {fmt(*entry['best'])}, average candidate {fmt(*entry['average'])}. "
                  "Unifloral's UCB bandit over each pool, true score of its pick after k online episodes: "
                  + ", ".join(f"k = {k}: {v:.2f}" for k, v in at.items()) + ". "
                  + (f"It matches the best offline pick ({best_pick:.2f}) from k = {needed}." if needed else
                     f"It never reaches the best offline pick ({best_pick:.2f}) within {len(bandit['mean'])} episodes."),
                  ""]  # fmt: skip
    if figures_dir is not None:
        os.makedirs(figures_dir, exist_ok=True)
        prefix = os.path.basename(os.path.normpath(folder))
        for path in plot_selection(folder, results):
            name = os.path.basename(path)
            if name.endswith(".png"):
                target = os.path.join(figures_dir, f"{prefix}-{name}")
                shutil.copyfile(path, target)
                lines += _link(prefix, name, target, page_dir, shown)
    return lines


def run_folders(paths: list[str]) -> list[str]:
    """The run folders in ``paths``: each path that holds an ``experiment.json``, or the folders one level below it
    that do (``results/``), in name order."""
    out = []
    for path in paths:
        if os.path.isfile(os.path.join(path, "experiment.json")):
            out.append(path)
            continue
        below = sorted(e for e in os.listdir(path) if os.path.isfile(os.path.join(path, e, "experiment.json")))
        if not below:
            raise FileNotFoundError(
                f"{path} holds no experiment.json, nor folders that do: give `sb3-offline experiment` run folders"
            )
        out += [os.path.join(path, e) for e in below]
    return out


# The page's order of sections: the seed study's headline, the offline tables, the uniform protocol, the other
# offline-to-online studies, policy selection (then anything else); by folder name within each.
_PAGE_ORDER = ("headline", "offline", "uniform", "offline-to-online", "select")


def page_rank(experiment: dict[str, Any]) -> int:
    """Where a run folder's section goes on the page (:data:`_PAGE_ORDER`), from its ``experiment.json``."""
    cells = experiment.get("cells") or [{}]
    protocol = cells[0].get("protocol", "")
    headline = protocol == "offline-to-online" and any(
        "lunarlandercontinuous" in str(c.get("dataset") or c.get("env") or "").lower() for c in cells)  # fmt: skip
    kind = "headline" if headline else protocol
    return _PAGE_ORDER.index(kind) if kind in _PAGE_ORDER else len(_PAGE_ORDER)


def _in_page_order(folders: list[str]) -> list[str]:
    def rank(folder: str) -> tuple[int, str]:
        with open(os.path.join(folder, "experiment.json")) as f:
            return page_rank(json.load(f)), os.path.basename(os.path.normpath(folder))

    return sorted(folders, key=rank)


def write_page(paths: list[str], output: str = "docs/results.md", figures: bool = True) -> str:
    """Write the results page of the run folders in ``paths`` (see :func:`run_folders`) to ``output``: the seed
    study's headline first, then the offline tables, the uniform protocol, the other offline-to-online studies and
    policy selection (:func:`page_rank`). With ``figures``, its figures go to ``figures/<page name>/`` beside it
    (``figures/results/`` for ``results.md``; each page owns its own), and the images there that the page no longer
    shows are removed (of the run folders given; of every folder where ``paths`` are whole stores, such as
    ``results``); with ``figures=False`` nothing there is touched."""
    folders = _in_page_order(run_folders(paths))
    page_dir = os.path.dirname(os.path.abspath(output))
    # each page owns its figures folder, named after it: two pages beside each other keep each other's images
    page_name = os.path.splitext(os.path.basename(output))[0]
    figures_dir = os.path.join(page_dir, "figures", page_name) if figures else None
    lines = [
        "# Results",
        "",
        "Generated by `sb3-offline report` from the run folders of `sb3-offline experiment`; nothing here is typed",
        "by hand. Regenerate with:",
        "",
        "```bash",
        shlex.join(["sb3-offline", "report", *paths, "-o", output] + ([] if figures else ["--no-figures"])),
        "```",
        "",
        "Final: the last evaluation of each seed (the mean return of its episodes), summed up over the seeds as the IQM",
        "with rliable's stratified-bootstrap 95 % interval from 4 seeds on, and below 4 as the mean with the seeds'",
        "range; every row names its own seeds. The study's regret: the sum over the evaluation points of",
        "the algorithm's best Q3 minus its IQM (lower is better; below 4 seeds, the mean of each seed's own).",
        "Core-hours: the cells' own CPU time, summed (one",
        "torch thread per cell); cells that predate its record count their wall time, which on this shared machine",
        "also counts the other work that ran beside them.",
        "",
        "The seed study's headline (offline-to-online on LunarLander) comes first, then the offline tables, the uniform",
        "protocol, the other offline-to-online studies and policy selection.",
        "",
    ]
    started = []  # run folders without a finished cell yet: named, with no section of their own
    shown: set[str] = set()  # the images the page links to
    for folder in folders:
        if not _finished_cells(folder)[1]:  # (cheap: the statistics are computed once, in section)
            started.append(os.path.basename(os.path.normpath(folder)))
            continue
        lines += section(folder, figures_dir, page_dir, shown)
    if started:
        lines += [f"Started, with no cell finished yet: {', '.join(started)}.", ""]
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
    os.makedirs(page_dir, exist_ok=True)
    with open(output, "w") as f:
        f.write("\n".join(lines))
    if figures_dir is not None:
        # a page of whole stores owns its figures folder; a page of some run folders only those folders' images
        whole = not any(os.path.isfile(os.path.join(p, "experiment.json")) for p in paths)
        prefixes = [os.path.basename(os.path.normpath(f)) for f in folders]
        removed = _remove_unshown(figures_dir, shown, prefixes, whole)
        if removed:
            print(f"removed {len(removed)} image(s) the page no longer shows: {', '.join(removed)}", file=sys.stderr)
    print(f"wrote {output} from {len(folders)} run folder(s)", file=sys.stderr)
    return output


_FIGURE_KINDS = "(?:curves|grid|regret|budget|select)"  # a run folder's images: <folder>-<kind>-<entry>.png


def _remove_unshown(figures_dir: str, shown: set[str], prefixes: list[str], whole: bool) -> list[str]:
    """Remove the PNG images in the page's figures folder that the page does not show (``shown``: their absolute
    paths): those of the run folders named by ``prefixes`` (a run folder's images are named after it), and with
    ``whole`` (the page is of whole stores) every other one too (a run folder that went). Returns their names."""
    removed = []
    for name in sorted(os.listdir(figures_dir)) if os.path.isdir(figures_dir) else []:
        path = os.path.join(figures_dir, name)
        owned = any(re.match(rf"{re.escape(prefix)}-{_FIGURE_KINDS}-", name) for prefix in prefixes)
        if name.endswith(".png") and (owned or whole) and os.path.normcase(os.path.abspath(path)) not in shown:
            os.remove(path)
            removed.append(name)
    return removed
