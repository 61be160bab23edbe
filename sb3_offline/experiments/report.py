"""``sb3-offline report``: the results page from experiment run folders; every number comes from their cells' files.

    sb3-offline report RUN_FOLDER [RUN_FOLDER ...] -o docs/results.md
    sb3-offline report results -o docs/results.md        # every run folder in the results store

Each run folder is one `sb3-offline experiment ...` (its command is in its experiment.json and goes into the page).
A folder whose experiment is not finished is reported from its finished cells, and says how many of its cells those
are; its statistics are computed here from the cells (as ``results.json`` would have them).
The curves and Pendulum grids of the uniform and offline-to-online folders (``sb3-offline plot``) are copied into
``figures/<page name>/`` beside the page (``figures/results/`` for ``results.md``) and shown under their tables
(``--no-figures``: tables only). From 4 seeds per algorithm a section also has rliable's aggregates, performance
profiles and probabilities of improvement of the final scores, in its text and as figures
(:mod:`~sb3_offline.experiments.aggregates`).
The seed study's own numbers (IQM, recomputed from its result files; ALGORITHMS.md, "The seed study's protocols") are
put beside ours where the protocol and env match.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import sys
from typing import Any

from sb3_offline.datasets.references import reference_returns
from sb3_offline.experiments.aggregates import folder_aggregates, improvement_sentence
from sb3_offline.experiments.cell import Cell, finished, yml_offline_steps
from sb3_offline.experiments.cell_records import data_levels, moved_arguments_lines, off_reference_lines, times
from sb3_offline.experiments.metrics import AGGREGATE_METRICS, MIN_RUNS_FOR_IQM
from sb3_offline.experiments.page_figures import remove_unshown, section_figures, selection_figures
from sb3_offline.experiments.runner import collect_results
from sb3_offline.experiments.select import selection_results
from sb3_offline.experiments.study import STUDY_O2O_LUNAR, STUDY_UNIFORM, study_hyperparams, study_ordering

# A fixed return per env for the regret against one level that every algorithm shares (the study's own regret takes
# each algorithm's best Q3, so a curve that stays flat scores well): Gymnasium's LunarLander docstring counts an
# episode "a solution if it scores at least 200 points". Used on the page where the experiment gave no
# ``--reference-return`` of its own.
SOLVED_RETURN = {"LunarLanderContinuous-v3": 200.0}


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown table's lines: its header, the rule under it, a line per row (an empty cell as ``|  |``)."""
    return [_row(header), "|" + "---|" * len(header), *map(_row, rows)]


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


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
    protocol = cells[0]["protocol"]
    if protocol == "offline":
        return "hyperparameters: the packaged yml's for each dataset"
    if all(all(c["hyperparams"].get(k) == v for k, v in study_hyperparams(c["algo"]).items()) for c in cells):
        return "hyperparameters: the study's (sb3_offline.experiments.study)"
    if protocol == "uniform" and all(not c["hyperparams"] for c in cells):
        return "hyperparameters: each algorithm's defaults"
    return "hyperparameters: see the command"


def _offline_pivot(results: dict) -> list[str]:
    """The D4RL-style table: a row per dataset, a column per algorithm, the final normalized IQM [95 % CI]; then the
    same for the returns."""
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
        rows = []
        for target in targets:
            row = [value(by[(target, a)]) if (target, a) in by else "" for a in algos]
            if with_data:
                returns = data[target]
                row.insert(0, f"{sum(returns) / len(returns):.1f} ({len(returns)} episodes)" if returns else "")
            rows.append([target, *row])
        header = ["dataset", *(["the data (mean episode return)"] if with_data else []), *algos]
        lines += [f"{title}:", "", *_table(header, rows), ""]
    if any(r for r in data.values()):
        lines += ["The data's column: the mean return of the dataset's own episodes, from the recipe's pinned reference "
                  "(`sb3_offline/datasets/pinned/<env>/reference.json`, the bytes every machine builds; "
                  "`python scripts/data_returns.py <dataset>` prints the same from the dataset).", ""]  # fmt: skip
    return lines


def folder_results(folder: str) -> tuple[dict[str, Any], dict[str, Any], int]:
    """A run folder's ``experiment.json``, the statistics of its finished cells (:func:`collect_results`, with the
    experiment's reference return) and how many cells those are."""
    experiment, done = _finished_cells(folder)
    return experiment, collect_results(done, folder, page_reference(experiment)), len(done)


def _finished_cells(folder: str) -> tuple[dict[str, Any], list[Any]]:
    """A run folder's ``experiment.json`` and its finished cells, without their statistics."""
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
    """A run folder's section of the page: its heading, scale, time and command, then its protocol's tables."""
    experiment, results, finished_cells = folder_results(folder)
    cells = experiment["cells"]
    protocol = cells[0]["protocol"]
    targets = sorted({c.get("dataset") or c.get("env") for c in cells})
    name = os.path.basename(os.path.normpath(folder))
    lines = [f"## {protocol}: {', '.join(targets) if len(targets) <= 2 else f'{len(targets)} datasets'} ({name})", ""]
    progress = "" if finished_cells == len(cells) else (
        f" **In progress: {finished_cells} of its {len(cells)} cells have finished; the numbers below are theirs.**")
    lines += [f"Scale: {_scale(cells)}. {times(folder, cells)}{progress}", ""]
    lines += off_reference_lines(folder, cells) + moved_arguments_lines(folder, cells)
    if experiment.get("command"):
        lines += ["```bash", experiment["command"], "```", ""]
    if not results:
        return lines + ["No cell has finished yet.", ""]
    if protocol == "select":
        return lines + _selection(folder, figures_dir, page_dir, shown)
    aggregates = folder_aggregates(folder, results)  # (none below 4 seeds: the tables' means and ranges say it all)
    if protocol == "offline":
        lines += _offline_section(folder, cells, results, finished_cells, aggregates)
    else:
        lines += _runs_section(folder, experiment, results, finished_cells, aggregates)
    if figures_dir is not None:
        lines += section_figures(folder, figures_dir, page_dir, results, regret=protocol == "offline-to-online",
                                 shown=shown, aggregates=aggregates)  # fmt: skip
    return lines


def aggregate_lines(aggregates: dict[str, Any]) -> list[str]:
    """The page's text of a run folder's rliable aggregates (:func:`~sb3_offline.experiments.aggregates.folder_aggregates`):
    per group a table of each algorithm's seeds, median, IQM, mean and optimality gap with their intervals, then the
    probability of improvement of each pair, in words."""
    lines = []
    fmt = "{:.1f} [{:.1f}, {:.1f}]".format
    for group in aggregates.values():
        unit = "normalized score" if group["normalized"] else "final return"
        n = len(group["targets"])
        targets = group["targets"][0] if n == 1 else f"the {n} datasets as rliable's tasks"
        header = ["algo", "seeds", *AGGREGATE_METRICS[:-1], f"{AGGREGATE_METRICS[-1]} (below {group['gamma']:g})"]
        rows = [[algo, str(len(scores)), *map(fmt, points, *intervals)]
                for algo, scores in group["scores"].items() for points, intervals in [group["aggregates"][algo]]]  # fmt: skip
        left = (f"; left out, with fewer than {MIN_RUNS_FOR_IQM} seeds: {', '.join(group['left_out'])}"
                if group["left_out"] else "")  # fmt: skip
        one = " (one task: rliable's median, of the tasks' means, is the mean)" if n == 1 else ""
        lines += [f"rliable's aggregates of each seed's {unit} ({targets}), with stratified-bootstrap 95 % intervals{one}; "
                  f"the optimality gap is the mean shortfall below {group['gamma']:g} ({group['gamma_source']}){left}:", "",
                  *_table(header, rows), ""]  # fmt: skip
        if group["improvement"]:
            said = [improvement_sentence(x, y, p) for (x, y), p in group["improvement"].items()]
            lines += [f"Probability of improvement (rliable: the chance that a seed of the first beats a seed of the second "
                      f"on its {unit}, 95 % interval): {'; '.join(said)}.", ""]  # fmt: skip
    return lines


def _offline_section(folder: str, cells: list[dict], results: dict[str, Any], finished_cells: int,
                     aggregates: dict[str, Any]) -> list[str]:  # fmt: skip
    """An offline experiment's tables (:func:`_offline_pivot`), after the packaged yml's budgets where the cells ran
    others, rliable's aggregates (:func:`aggregate_lines`) and the folder's reading."""
    lines = []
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
    return lines + _offline_pivot(results) + aggregate_lines(aggregates) + reading(folder, finished_cells)


def _runs_section(folder: str, experiment: dict[str, Any], results: dict[str, Any], finished_cells: int,
                  aggregates: dict[str, Any]) -> list[str]:  # fmt: skip
    """A uniform or offline-to-online experiment: its table (:func:`_runs_table`, beside the seed study's numbers
    where the protocol and env match), the data's levels, what its regrets sum, the study's ordering, rliable's
    aggregates (:func:`aggregate_lines`) and the folder's reading."""
    cells = experiment["cells"]
    protocol = cells[0]["protocol"]
    targets = sorted({c.get("dataset") or c.get("env") for c in cells})
    study: dict[str, dict[str, Any]] = STUDY_UNIFORM if protocol == "uniform" else {}
    label = "the study (200k steps, 5 seeds)"
    if protocol == "offline-to-online":  # the study's LunarLander headline: its final IQM and regret
        label = "the study (200k + 200k steps, 5 seeds): final IQM, regret"
        lunar = {a: f"{iqm}, {regret / 1000:.1f}k" for a, (iqm, regret) in STUDY_O2O_LUNAR.items()}
        study = {t: lunar for t in targets if "lunarlander" in t.lower()}
    references = sorted({e["reference"] for e in results.values() if "reference_regret" in e})
    lines = [STATISTIC_NOTE, "", *_runs_table(results, protocol == "offline-to-online", references, study, label), ""]
    if protocol == "offline-to-online":
        levels = data_levels(folder, cells)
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
    return lines + aggregate_lines(aggregates) + reading(folder, finished_cells)


def _runs_table(results: dict[str, Any], switch: bool, references: list[float], study: dict[str, dict[str, Any]],
                label: str) -> list[str]:  # fmt: skip
    """A row per entry: its seeds, the IQM at the switch (``switch``: the offline phase's last evaluation), the final
    IQM and normalized score, the study's regret, the regret against the fixed return(s) ``references``, and the
    seed study's own number (``study[target][algo]``, under ``label``)."""
    normalized = any(e.get("final_normalized_iqm") for e in results.values())
    header = ["target", "algo", "seeds", *(["at the switch"] if switch else []), "final",
              *(["normalized final"] if normalized else []), "regret (the study's definition)"]  # fmt: skip
    if references:
        header.append(f"regret against {references[0]:g}" if len(references) == 1 else "regret against the env's fixed return")
    if study:
        header.append(label)
    rows = []
    for entry in results.values():
        row = [entry["target"], entry["algo"], _seeds(entry), *([_at_switch(entry)] if switch else []), _interval(entry)]
        if normalized:
            score = entry.get("final_normalized_iqm")
            row.append("{:.1f} [{:.1f}, {:.1f}]".format(*score) if score else "")
        row.append(_regret(entry))
        if references:
            value = _regret(entry, "reference_regret") if "reference_regret" in entry else ""
            if value and len(references) > 1:
                value += " (against {:g})".format(entry["reference"])
            row.append(value)
        if study:
            theirs = study.get(entry["target"], {}).get(entry["algo"])
            row.append(f"{theirs}" if theirs is not None else "")
        rows.append(row)
    return _table(header, rows)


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


def _selection(folder: str, figures_dir: str | None, page_dir: str, shown: set[str] | None = None) -> list[str]:
    """A select experiment: per dataset, each estimator's rank correlation, regrets and error against the truth, the
    pick of each with no online episode beside the bandit's after k, and the two figures."""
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
        header = ["estimator", "Spearman", f"regret@1 ({unit})", "regret@3", "absolute error (discounted return)",
                  f"pick's true {unit}"]  # fmt: skip
        rows = [[name, fmt(*metrics["spearman"]["mean"]), fmt(*metrics["regret@1"]["mean"]),
                 fmt(*metrics["regret@3"]["mean"]),
                 fmt(*metrics["absolute_error"]["mean"]) if "absolute_error" in metrics else "",
                 fmt(*entry["picks"][name])] for name, metrics in entry["estimators"].items()]  # fmt: skip
        lines += [f"### {dataset} ({entry['candidates_per_seed']} candidates per seed, {len(entry['seeds'])} seeds)", "",
                  *_table(header, rows)]  # fmt: skip
        by = entry.get("by_algorithm", {})
        if len(by) > 1:
            rows = [[name, *(f"{by[a][name]['spearman'][0]:.2f} / {by[a][name]['regret@1'][0]:.1f}" for a in by)]
                    for name in entry["estimators"]]  # fmt: skip
            lines += ["", "Within each algorithm's own candidates (its grid x checkpoints, per seed): Spearman / regret@1.",
                      "", *_table(["estimator", *by], rows)]  # fmt: skip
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
        lines += selection_figures(folder, results, figures_dir, page_dir, shown)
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
        *_table(["algo", "final IQM", "regret"],
                [[algo, f"{iqm}", f"{regret / 1000:.1f}k"] for algo, (iqm, regret) in STUDY_O2O_LUNAR.items()]),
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
        removed = remove_unshown(figures_dir, shown, prefixes, whole)
        if removed:
            print(f"removed {len(removed)} image(s) the page no longer shows: {', '.join(removed)}", file=sys.stderr)
    print(f"wrote {output} from {len(folders)} run folder(s)", file=sys.stderr)
    return output


