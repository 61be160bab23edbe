"""The seed study's hyperparameters (its appendix, "Hyperparameters"), which ``sb3-offline experiment uniform`` and
``offline-to-online`` use by default: its two protocols with its settings.

Every algorithm: hidden size 256 (two layers), learning rate 3e-4, discount 0.99, batch 256, replay buffer 200,000,
target update rate 0.01. AFU: gradient reduction (``rho``) 0.5. IQL: expectile 0.9, inverse temperature 3.0. Cal-QL:
conservative factor 5, 4 random repetitions. DDPG's exploration noise (0.1) is left out: DDPG runs only under the
uniform protocol, where every action is drawn uniformly and the policy's noise never reaches the data.

What the study does not give stays as each algorithm has it (SB3's defaults for SAC / DDPG, this project's yml for
the offline-to-online algorithms on the dataset's env, e.g. Cal-QL's actor learning rate and mixing ratio); ``-params``
override both.

Its published numbers are here too (final IQMs, regrets), which the results page puts beside ours where the protocol
and env match, and :func:`study_ordering` holds its ordering by regret against ours.
"""

from __future__ import annotations

from typing import Any

from sb3_offline.experiments.metrics import MIN_RUNS_FOR_IQM
from sb3_offline.registry import DECLARATIONS

COMMON: dict[str, Any] = {
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "batch_size": 256,
    "buffer_size": 200_000,
    "tau": 0.01,
    "policy_kwargs": {"net_arch": [256, 256]},
}
# Each algorithm's own settings from the study are in its declaration (``study=``).
PER_ALGO: dict[str, dict[str, Any]] = {name: dict(a.study) for name, a in DECLARATIONS.items() if a.study}


def study_hyperparams(algo: str) -> dict[str, Any]:
    """The study's settings for ``algo`` (a fresh dict: safe to update)."""
    return {**COMMON, "policy_kwargs": dict(COMMON["policy_kwargs"]), **PER_ALGO.get(algo, {})}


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


def _spans(entries: dict[str, dict[str, Any]]) -> str:
    """What the entries' intervals are: rliable's 95 % intervals from 4 seeds on, below that the seeds' ranges."""
    fewest = min(len(e.get("seeds", [])) or int(e.get("runs", 0)) for e in entries.values())
    return "intervals" if fewest >= MIN_RUNS_FOR_IQM else "ranges"


def _pair_verdicts(entries: dict[str, dict[str, Any]], order: list[str], key: str) -> list[str]:
    """Each pair of ``order`` (the algorithms in ``entries``): the regret ``key`` separates it that way ("holds"), the
    other way ("is reversed"), or not (their 95 % intervals, or below 4 seeds their seeds' ranges, overlap)."""
    spans = _spans(entries)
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
                verdict = f"is not separated (the {spans} overlap)"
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
    words = "95 % intervals" if _spans(entries) == "intervals" else "seeds' ranges"
    lines = [
        f"The study's ordering by regret, lowest first: {' < '.join(study_order)}. Here{scale}: "
        f"{' < '.join(here)}{so_far}. Pair by pair, with the {words} of the regret: "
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
