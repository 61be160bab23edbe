"""Each finished cell's curve in a run folder, in a few numbers: the mean evaluation return at the offline-to-online
switch (offline-to-online cells) and the highest offline one with its step (where the offline phase peaked), the mean,
lowest and highest after the switch (or over the whole run), the mean of the last ten evaluations, and the final one.
One JSON line per cell, in the folder's cell order.

    python scripts/curve_summary.py results/offline-to-online-LunarLanderContinuous-v3

The page (``sb3-offline report``) gives the IQMs over seeds; this is the seed-by-seed view beside it.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np


def curve_summary(folder: str) -> list[dict]:
    from sb3_offline.experiments.cell import Cell

    with open(os.path.join(folder, "experiment.json")) as f:
        cells = [Cell(**c) for c in json.load(f)["cells"]]
    rows = []
    for cell in cells:
        path = os.path.join(folder, "cells", cell.name, "evaluations.npz")
        if not os.path.isfile(path):
            continue
        evaluations = np.load(path)
        timesteps, returns = evaluations["timesteps"], evaluations["results"].mean(axis=1)
        row: dict = {"algo": cell.label, "seed": cell.seed,
                     "target": cell.dataset or cell.env}  # fmt: skip
        after = returns
        switch = cell.hyperparams.get("offline_steps", 0) if cell.protocol == "offline-to-online" else 0
        if switch:
            offline = int(np.sum(timesteps <= switch))
            if offline:
                row["at_switch"] = round(float(returns[offline - 1]), 1)
                best = int(np.argmax(returns[:offline]))  # the first of equal highs
                row.update(offline_best=round(float(returns[best]), 1), offline_best_step=int(timesteps[best]))
            after = returns[offline:]
        if len(after):
            row.update(mean=round(float(after.mean()), 1), min=round(float(after.min()), 1),
                       max=round(float(after.max()), 1))  # fmt: skip
        row.update(last10_mean=round(float(returns[-10:].mean()), 1), final=round(float(returns[-1]), 1))
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder")
    for row in curve_summary(parser.parse_args().folder):
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
