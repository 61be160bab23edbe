"""Draw the curves of ``scripts/offline_to_online.py`` reports side by side: for each report, the mean normalized
score over its seeds with the min-max band, and the switch to online marked.

    python scripts/plot_offline_to_online.py before.json:"before" after.json:"after" --title "IQL, Pendulum" \\
        --out docs/_static/iql_pendulum.png

Needs matplotlib (``pip install -e ".[plot]"``).
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("reports", nargs="+", help="REPORT.json[:label]")
    parser.add_argument("--title", default="")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    switch = None
    for item in args.reports:
        path, _, label = item.partition(":")
        with open(path) as f:
            report = json.load(f)
        switch = report["offline_steps"]
        curves = [run["normalized_curve"] for run in report["seeds"].values()]
        steps = sorted(int(t) for t in curves[0])
        scores = np.array([[curve[str(t)] for t in steps] for curve in curves])
        mean = scores.mean(axis=0)
        line = ax.plot(steps, mean, label=f"{label or path} (final {mean[-1]:.1f}, dip {report['mean']['dip']:.1f})")
        ax.fill_between(steps, scores.min(axis=0), scores.max(axis=0), alpha=0.2, color=line[0].get_color())
    if switch is not None:
        ax.axvline(switch, color="grey", linestyle="--", linewidth=1)
        ax.text(switch, ax.get_ylim()[1], " online", va="top", color="grey")
    ax.set_xlabel("timesteps (offline gradient steps, then env steps)")
    ax.set_ylabel("normalized score")
    ax.set_title(args.title)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
